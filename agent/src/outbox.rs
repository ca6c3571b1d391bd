//! The agent's send path: one Zenoh publisher per destination key, and — only when the
//! run injects message faults — the [`Injector`] in front of them.
//!
//! Publishers use blocking congestion control, so Zenoh never drops a protocol message to
//! relieve congestion (ZENOH-NOTES: the default `Drop` policy lost most of a burst), and
//! the highest interactive priority. A delayed message waits in the sender thread (below)
//! until it is due, so that a slow link never holds up the agent's decisions: the thread
//! sleeps until the earliest message due, which keeps a delay to within a thread's
//! wake-up of what was asked, where a timer of the tokio runtime rounded it up to its
//! next millisecond and then woke a worker for it.
//!
//! **Sending from Zenoh's own thread.** The agent answers a message from the Zenoh
//! callback that received it ([`crate::run`]); a `put` is synchronous (it queues the
//! message for the link; its future is a ready one). But an agent runs one Zenoh thread
//! ([`crate::run::ZENOH_RUNTIME`]), the thread that also drains the queue, which holds
//! two batches of 64 KiB per priority: a put that finds no free batch waits for that
//! thread, which is itself, until Zenoh closes the link (5 s). Two rules keep every put
//! made there from waiting:
//! - Messages are not *express*. An express message takes a batch of its own, so a
//!   parent answering three children through the router (three choices and a decision on
//!   one link, in one callback) waited for itself on its first tick. Without express,
//!   what one callback sends shares the link's current batch, and the queue takes it whole
//!   as soon as the callback returns: no later than express would have sent it, since the
//!   queue runs on the very thread the callback holds.
//! - A message larger than [`INLINE_MAX`], or any message while an earlier one is still
//!   on its way from elsewhere (a large or a delayed one), goes to a sender thread of its
//!   own, in order. A put that fragments a message holds the link's queue until the
//!   queue has taken every fragment; a put from the Zenoh thread meanwhile would block on
//!   it, and hold up the queue it waits for.
//!
//! So the Zenoh thread only ever adds at most one table, some choices and a decision to a
//! batch that the link drains every tick.

use crate::faults::inject::{Injector, Send};
use crate::wire::{Counters, Sent};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::Instant;
use tracing::warn;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// The largest message put from the thread that sends it: a quarter of a batch, so that
/// what one callback adds to a link stays well inside the batch being filled.
pub const INLINE_MAX: usize = 16 * 1024;

pub struct Outbox {
    name: String,
    pubs: HashMap<String, Arc<Publisher<'static>>>,
    inject: Option<Injector>,
    /// The sender thread's queue (see the module doc).
    queue: mpsc::Sender<Queued>,
    /// Messages handed to the sender thread, or waiting for their delay, and not yet put.
    in_flight: Arc<AtomicUsize>,
}

/// A message for the sender thread (its publisher and bytes), to be put when it is due.
struct Queued<T = (Arc<Publisher<'static>>, Vec<u8>)> {
    item: T,
    due: Instant,
}

/// A delayed message in the sender thread's heap: the earliest due first, and of two due
/// at once the one queued first.
struct Held<T>(Queued<T>, u64);

impl<T> Held<T> {
    fn key(&self) -> (Instant, u64) {
        (self.0.due, self.1)
    }
}

impl<T> PartialEq for Held<T> {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}

impl<T> Eq for Held<T> {}

impl<T> PartialOrd for Held<T> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Held<T> {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key().cmp(&other.key())
    }
}

/// The sender thread's loop: `put` each message of `queued` when it is due, in order of
/// due time and, at equal times, of queueing; until the outbox is gone (the channel
/// closes) and nothing is held.
fn sender<T>(queued: mpsc::Receiver<Queued<T>>, mut put: impl FnMut(T)) {
    let mut held: BinaryHeap<Reverse<Held<T>>> = BinaryHeap::new();
    let mut open = true;
    for seq in 0.. {
        let now = Instant::now();
        while held.peek().is_some_and(|Reverse(h)| h.0.due <= now) {
            put(held.pop().expect("peeked").0 .0.item);
        }
        let next = match (held.peek(), open) {
            (None, false) => return,
            (None, true) => queued.recv().map_err(|_| RecvTimeoutError::Disconnected),
            (Some(Reverse(h)), true) => queued.recv_timeout(h.0.due - now),
            // The outbox is gone: what is held still goes, when it is due.
            (Some(Reverse(h)), false) => {
                std::thread::sleep(h.0.due - now);
                continue;
            }
        };
        match next {
            Ok(q) => held.push(Reverse(Held(q, seq))),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => open = false,
        }
    }
}

impl Outbox {
    /// Declare a publisher for every key in `keys`, and start the sender thread.
    pub async fn declare(
        session: &zenoh::Session,
        name: &str,
        keys: Vec<String>,
        inject: Option<Injector>,
    ) -> Result<Outbox, String> {
        let mut pubs = HashMap::new();
        for key in keys {
            let p = declare_publisher(session, key.clone())
                .await
                .map_err(|e| format!("{name}: publisher {key}: {e}"))?;
            pubs.insert(key, Arc::new(p));
        }
        let (queue, queued) = mpsc::channel::<Queued>();
        let in_flight = Arc::new(AtomicUsize::new(0));
        {
            let (who, in_flight) = (name.to_string(), in_flight.clone());
            std::thread::Builder::new()
                .name("uplan-sender".into())
                .spawn(move || {
                    sender(queued, |(publisher, bytes)| {
                        if let Err(e) = publisher.put(bytes).wait() {
                            let key = publisher.key_expr();
                            warn!("{who}: send on {key} failed: {e}");
                        }
                        in_flight.fetch_sub(1, Ordering::SeqCst);
                    })
                })
                .map_err(|e| format!("{name}: cannot start the sender thread: {e}"))?;
        }
        Ok(Outbox {
            name: name.to_string(),
            pubs,
            inject,
            queue,
            in_flight,
        })
    }

    /// Every publisher but the one on `except`, to wait for their subscribers (see
    /// [`all_matched`]) without holding the outbox.
    pub fn publishers_but(&self, except: &str) -> Vec<Arc<Publisher<'static>>> {
        let others = self.pubs.iter().filter(|(key, _)| key.as_str() != except);
        others.map(|(_, p)| p.clone()).collect()
    }

    /// Send `bytes` on `key`. `to` names the destination agent of a table or a choice —
    /// the messages that faults may touch; a decision for the world has none.
    pub fn send(
        &mut self,
        key: &str,
        to: Option<usize>,
        tick: u64,
        bytes: Vec<u8>,
        what: Sent,
        c: &mut Counters,
    ) {
        let Some(p) = self.pubs.get(key).cloned() else {
            warn!("{}: no publisher for {key}", self.name);
            return;
        };
        let sends = match (&mut self.inject, to) {
            (Some(inj), Some(to)) => inj.outgoing(to, tick, bytes, c),
            // The fault-free path: straight out.
            _ => return self.put(p, bytes, what, c),
        };
        if sends.iter().all(|s| s.after.is_zero()) {
            for s in sends {
                self.put(p.clone(), s.bytes, what, c);
            }
            return;
        }
        // Counted now: the message is on its way, it just takes longer.
        for s in &sends {
            c.sent(what, s.bytes.len() as u64);
        }
        // In flight from now: until they are put, every other message queues behind
        // them (module doc). In order: a reordered message released by this one is due
        // with it, and queued after it.
        let start = Instant::now();
        for Send { after, bytes } in sends {
            self.in_flight.fetch_add(1, Ordering::SeqCst);
            let queued = Queued {
                item: (p.clone(), bytes),
                due: start + after,
            };
            if self.queue.send(queued).is_err() {
                // The sender thread is gone, and with it the agent's sends.
                self.in_flight.fetch_sub(1, Ordering::SeqCst);
            }
        }
    }

    /// Put `bytes` now, or hand them to the sender thread (module doc).
    fn put(&mut self, p: Arc<Publisher<'static>>, bytes: Vec<u8>, what: Sent, c: &mut Counters) {
        let len = bytes.len() as u64;
        if bytes.len() > INLINE_MAX || self.in_flight.load(Ordering::SeqCst) > 0 {
            // Counted before it is queued: the sender thread may put it and count it off
            // at once.
            self.in_flight.fetch_add(1, Ordering::SeqCst);
            let queued = Queued {
                item: (p, bytes),
                due: Instant::now(),
            };
            match self.queue.send(queued) {
                Ok(()) => c.sent(what, len),
                Err(_) => {
                    self.in_flight.fetch_sub(1, Ordering::SeqCst);
                    warn!(
                        "{}: the sender thread is gone; a message is lost",
                        self.name
                    );
                }
            }
            return;
        }
        match p.put(bytes).wait() {
            Ok(()) => c.sent(what, len),
            Err(e) => warn!("{}: send on {} failed: {e}", self.name, p.key_expr()),
        }
    }
}

/// A publisher with the agents' QoS (module doc): blocking congestion control, the
/// highest interactive priority, not express.
pub async fn declare_publisher(
    session: &zenoh::Session,
    key: String,
) -> zenoh::Result<Publisher<'static>> {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::InteractiveHigh)
        .express(false)
        .await
}

/// Whether every one of `pubs` has a subscriber to reach.
pub async fn all_matched(pubs: &[Arc<Publisher<'static>>]) -> bool {
    for p in pubs {
        if !p.matching_status().await.is_ok_and(|m| m.matching()) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// Messages go out by due time, then in the order queued; the thread ends only once
    /// the channel is closed and what it held has gone, and no message goes early.
    #[test]
    fn the_sender_puts_each_message_when_it_is_due() {
        let (queue, queued) = mpsc::channel();
        let start = Instant::now();
        let ms = |m: u64| start + Duration::from_millis(m);
        for (item, due) in [
            (1, ms(30)),
            (2, ms(10)),
            (3, ms(10)),
            (4, ms(0)),
            (5, ms(20)),
        ] {
            queue.send(Queued { item, due }).unwrap();
        }
        drop(queue);
        let mut out = Vec::new();
        sender(queued, |i| out.push((i, Instant::now())));
        let order: Vec<u32> = out.iter().map(|&(i, _)| i).collect();
        assert_eq!(order, [4, 2, 3, 5, 1]);
        let due = [(1, 30), (2, 10), (3, 10), (4, 0), (5, 20)];
        for &(i, at) in &out {
            let want = due.iter().find(|d| d.0 == i).unwrap().1;
            assert!(at >= ms(want), "message {i} went before its {want} ms");
        }
    }

    /// A message queued after the thread has begun to wait for a later one still goes at
    /// its own time, before it.
    #[test]
    fn a_message_due_sooner_overtakes_one_held() {
        let (queue, queued) = mpsc::channel();
        let later = Instant::now() + Duration::from_millis(500);
        queue
            .send(Queued {
                item: "held",
                due: later,
            })
            .unwrap();
        let t = std::thread::spawn(move || {
            let mut out = Vec::new();
            sender(queued, |i| out.push(i));
            out
        });
        std::thread::sleep(Duration::from_millis(20));
        let now = Instant::now();
        queue
            .send(Queued {
                item: "now",
                due: now,
            })
            .unwrap();
        drop(queue);
        let out = t.join().unwrap();
        // Only a host that stalled this thread past `later` could see them the other way.
        if now < later {
            assert_eq!(out, ["now", "held"]);
        } else {
            assert_eq!(out.len(), 2);
        }
    }
}
