//! Message faults in an agent's send path.
//!
//! [`Injector::outgoing`] takes one encoded message for another agent and says what goes
//! on the wire, and when: nothing (dropped), the message, two copies, the message later,
//! or — for a reordered one — nothing now and the held message after the next one on the
//! same link. An agent without message faults has no injector at all, so the fault-free
//! path pays nothing.
//!
//! Draws come from one SplitMix64 stream per agent, in send order, one per matching
//! probabilistic item: a run with the same seed and the same messages replays the same
//! faults. (SplitMix64 is tiny, fast and fully specified, so a replay does not depend on
//! a random-number crate's version.)

use super::{MessageFault, MessageKind};
use crate::wire::Counters;
use std::collections::HashMap;
use std::time::Duration;

/// Steele, Lea and Flood's SplitMix64.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The seed of agent `me`'s stream: distinct agents get unrelated streams.
pub fn agent_seed(seed: u64, me: usize) -> u64 {
    SplitMix64::new(seed ^ (me as u64 + 1).wrapping_mul(0xd1b5_4a32_d192_ed03)).next_u64()
}

/// One send: the bytes, after `after`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Send {
    pub after: Duration,
    pub bytes: Vec<u8>,
}

pub struct Injector {
    me: usize,
    faults: Vec<MessageFault<usize>>,
    rng: SplitMix64,
    /// A reordered message per destination, waiting for the next one.
    held: HashMap<usize, Vec<u8>>,
}

impl Injector {
    /// The injector of agent `me`, or `None` when no fault can touch its sends.
    pub fn new(faults: Vec<MessageFault<usize>>, me: usize, seed: u64) -> Option<Injector> {
        (!faults.is_empty()).then(|| Injector {
            me,
            faults,
            rng: SplitMix64::new(agent_seed(seed, me)),
            held: HashMap::new(),
        })
    }

    /// What to send for `bytes`, a message of tick `tick` for agent `to`. Counts what it
    /// does to the message in `c`.
    pub fn outgoing(
        &mut self,
        to: usize,
        tick: u64,
        bytes: Vec<u8>,
        c: &mut Counters,
    ) -> Vec<Send> {
        let (mut drop, mut dup, mut hold) = (false, false, false);
        let mut delay = Duration::ZERO;
        for f in &self.faults {
            if !f.applies(&self.me, &to, tick) {
                continue;
            }
            match f.kind {
                MessageKind::Delay => {
                    let (lo, hi) = f.delay;
                    let span = (hi - lo).as_secs_f64();
                    delay += lo + Duration::from_secs_f64(span * self.rng.unit());
                }
                k => {
                    let hit = self.rng.unit() < f.p;
                    match k {
                        MessageKind::Drop => drop |= hit,
                        MessageKind::Dup => dup |= hit,
                        _ => hold |= hit,
                    }
                }
            }
        }
        // A held message goes right after whatever this one becomes, dropped or not.
        let released = self.held.remove(&to);
        let mut out = Vec::new();
        if drop {
            c.fault_dropped += 1;
        } else if hold && released.is_none() {
            // Only one message is held per link: holding a second would turn a swap into a
            // loss.
            c.fault_reordered += 1;
            self.held.insert(to, bytes);
        } else {
            if !delay.is_zero() {
                c.fault_delayed += 1;
            }
            if dup {
                c.fault_duplicated += 1;
                out.push(Send {
                    after: delay,
                    bytes: bytes.clone(),
                });
            }
            out.push(Send {
                after: delay,
                bytes,
            });
        }
        if let Some(bytes) = released {
            out.push(Send {
                after: delay,
                bytes,
            });
        }
        out
    }
}
