//! The agent's send path: one Zenoh publisher per destination key, and — only when the
//! run injects message faults — the [`Injector`] in front of them.
//!
//! Publishers use blocking congestion control, so Zenoh never drops a protocol message to
//! relieve congestion (ZENOH-NOTES: the default `Drop` policy lost most of a burst), the
//! highest interactive priority, and express delivery (no batching delay). A delayed
//! message is sent from a task of its own, so that a slow link never holds up the agent's
//! decisions.

use crate::faults::inject::{Injector, Send};
use crate::wire::{Counters, Sent};
use std::collections::HashMap;
use std::sync::Arc;
use tracing::warn;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};

pub struct Outbox {
    name: String,
    pubs: HashMap<String, Arc<Publisher<'static>>>,
    inject: Option<Injector>,
}

impl Outbox {
    /// Declare a publisher for every key in `keys`.
    pub async fn declare(
        session: &zenoh::Session,
        name: &str,
        keys: Vec<String>,
        inject: Option<Injector>,
    ) -> Result<Outbox, String> {
        let mut pubs = HashMap::new();
        for key in keys {
            let p = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Block)
                .priority(Priority::InteractiveHigh)
                .express(true)
                .await
                .map_err(|e| format!("{name}: publisher {key}: {e}"))?;
            pubs.insert(key, Arc::new(p));
        }
        Ok(Outbox {
            name: name.to_string(),
            pubs,
            inject,
        })
    }

    /// Whether every publisher but the one on `except` has a subscriber to reach.
    pub async fn all_matched(&self, except: &str) -> bool {
        for (key, p) in &self.pubs {
            if key != except && !p.matching_status().await.is_ok_and(|m| m.matching()) {
                return false;
            }
        }
        true
    }

    /// Send `bytes` on `key`. `to` names the destination agent of a table or a choice —
    /// the messages that faults may touch; a decision for the world has none.
    pub async fn send(
        &mut self,
        key: &str,
        to: Option<usize>,
        tick: u64,
        bytes: Vec<u8>,
        what: Sent,
        c: &mut Counters,
    ) {
        let Some(p) = self.pubs.get(key) else {
            warn!("{}: no publisher for {key}", self.name);
            return;
        };
        let sends = match (&mut self.inject, to) {
            (Some(inj), Some(to)) => inj.outgoing(to, tick, bytes, c),
            // The fault-free path: straight out.
            _ => return put(&self.name, p, key, bytes, what, c).await,
        };
        if sends.iter().all(|s| s.after.is_zero()) {
            for s in sends {
                put(&self.name, p, key, s.bytes, what, c).await;
            }
            return;
        }
        // Counted now: the message is on its way, it just takes longer.
        for s in &sends {
            c.sent(what, s.bytes.len() as u64);
        }
        let (p, name, key) = (p.clone(), self.name.clone(), key.to_string());
        let start = tokio::time::Instant::now();
        tokio::spawn(async move {
            // In order: a reordered message released by this one must still come after it.
            for Send { after, bytes } in sends {
                tokio::time::sleep_until(start + after).await;
                if let Err(e) = p.put(bytes).await {
                    warn!("{name}: delayed send on {key} failed: {e}");
                }
            }
        });
    }
}

async fn put(
    name: &str,
    p: &Publisher<'static>,
    key: &str,
    bytes: Vec<u8>,
    what: Sent,
    c: &mut Counters,
) {
    let len = bytes.len() as u64;
    match p.put(bytes).await {
        Ok(()) => c.sent(what, len),
        Err(e) => warn!("{name}: send on {key} failed: {e}"),
    }
}
