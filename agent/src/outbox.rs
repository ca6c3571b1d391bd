//! The agent's send path: one Zenoh publisher per destination key, and — only when the
//! run injects message faults — the [`Injector`] in front of them.
//!
//! Publishers use blocking congestion control, so Zenoh never drops a protocol message to
//! relieve congestion (ZENOH-NOTES: the default `Drop` policy lost most of a burst), and
//! the highest interactive priority. A delayed message waits in a task of its own, so
//! that a slow link never holds up the agent's decisions.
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
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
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
    /// Where delayed messages wait: the agent's runtime, whichever thread sends.
    runtime: tokio::runtime::Handle,
    /// The sender thread's queue (see the module doc).
    queue: mpsc::Sender<Queued>,
    /// Messages handed to the sender thread, or waiting for their delay, and not yet put.
    in_flight: Arc<AtomicUsize>,
}

/// A message for the sender thread.
struct Queued {
    publisher: Arc<Publisher<'static>>,
    bytes: Vec<u8>,
}

impl Outbox {
    /// Declare a publisher for every key in `keys`. Call it from the runtime that is to
    /// hold delayed messages.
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
                    // Ends when the outbox (and every delayed message's task) is gone.
                    for Queued { publisher, bytes } in queued {
                        if let Err(e) = publisher.put(bytes).wait() {
                            let key = publisher.key_expr();
                            warn!("{who}: send on {key} failed: {e}");
                        }
                        in_flight.fetch_sub(1, Ordering::SeqCst);
                    }
                })
                .map_err(|e| format!("{name}: cannot start the sender thread: {e}"))?;
        }
        Ok(Outbox {
            name: name.to_string(),
            pubs,
            inject,
            runtime: tokio::runtime::Handle::current(),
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
        // them (module doc), which also keeps them in order.
        self.in_flight.fetch_add(sends.len(), Ordering::SeqCst);
        let (queue, in_flight) = (self.queue.clone(), self.in_flight.clone());
        let start = tokio::time::Instant::now();
        self.runtime.spawn(async move {
            // In order: a reordered message released by this one must still come after it.
            for Send { after, bytes } in sends {
                tokio::time::sleep_until(start + after).await;
                let publisher = p.clone();
                if queue.send(Queued { publisher, bytes }).is_err() {
                    // The sender thread is gone, and with it the agent's sends.
                    in_flight.fetch_sub(1, Ordering::SeqCst);
                }
            }
        });
    }

    /// Put `bytes` now, or hand them to the sender thread (module doc).
    fn put(&mut self, p: Arc<Publisher<'static>>, bytes: Vec<u8>, what: Sent, c: &mut Counters) {
        let len = bytes.len() as u64;
        if bytes.len() > INLINE_MAX || self.in_flight.load(Ordering::SeqCst) > 0 {
            // Counted before it is queued: the sender thread may put it and count it off
            // at once.
            self.in_flight.fetch_add(1, Ordering::SeqCst);
            let queued = Queued {
                publisher: p,
                bytes,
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
