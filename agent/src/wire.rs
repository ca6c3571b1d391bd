//! The wire format: every message is one CBOR [`Envelope`] (serde + ciborium).
//!
//! An envelope names the run, the plan's fingerprint, the tick and the sender (SPEC §5).
//! Receivers decode with [`decode`], which never panics: bytes that are not an envelope of
//! this protocol version, or that are larger than [`MAX_MESSAGE`], are *malformed*; an
//! envelope of another run or another plan is *foreign*. Whether a message is *stale* (an
//! old tick, a duplicate) depends on the receiver's state and is decided there. All three
//! are dropped and counted ([`Counters`]), never trusted.

use serde::{Deserialize, Serialize};

/// Bumped on any incompatible change of [`Envelope`] or [`Body`].
pub const PROTOCOL: u32 = 2;

/// Larger messages are refused before decoding: no honest message comes near it (the
/// largest is a table of one `u64` per entry, and parts have at most 65535 entries), and it
/// bounds what a hostile sender can make a receiver allocate.
pub const MAX_MESSAGE: usize = 1 << 20;

/// Who sent a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Peer {
    /// The coordinator's simulated world.
    World,
    /// An agent, by its index in the domain (= its part's index).
    Agent(u32),
}

/// The envelope that every message travels in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub protocol: u32,
    pub run: String,
    /// The distribution's fingerprint: parts of another compile never mix.
    pub fp: String,
    pub tick: u64,
    pub sender: Peer,
    pub body: Body,
}

/// How an agent came to its decision for a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// From the joint drill-down of this tick: the whole tree took part.
    Coordinated,
    /// Local, after the deadline passed without a coordinated choice: private operators
    /// only (SPEC §5).
    Fallback,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Coordinated => "coordinated",
            Mode::Fallback => "fallback",
        }
    }
}

/// Per-process message accounting, reported to the world with every decision.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    pub sent_messages: u64,
    pub sent_bytes: u64,
    /// Could not be decoded, too large, or inconsistent with the plan (a table of the
    /// wrong length, a value out of range).
    pub malformed: u64,
    /// Another run, another plan, an unknown or unexpected sender.
    pub foreign: u64,
    /// An old tick, or a second copy of something already received.
    pub stale: u64,
    /// Operators of a coordinated decision that the agent did not execute because their
    /// precondition is false in the observed state. Expected to stay 0: an operator's
    /// precondition clauses live in its owner's part, which always sees the current
    /// state, even when a gone child's older table stands in. The check is the last line
    /// of defence, should a stand-in or a forged choice ever lead the model astray.
    pub withheld: u64,
    /// Injected faults (`--faults`): messages this agent lost, sent twice, sent late,
    /// and held back to be overtaken.
    pub fault_dropped: u64,
    pub fault_duplicated: u64,
    pub fault_delayed: u64,
    pub fault_reordered: u64,
}

impl Counters {
    pub fn add(&mut self, o: &Counters) {
        self.sent_messages += o.sent_messages;
        self.sent_bytes += o.sent_bytes;
        self.malformed += o.malformed;
        self.foreign += o.foreign;
        self.stale += o.stale;
        self.withheld += o.withheld;
        self.fault_dropped += o.fault_dropped;
        self.fault_duplicated += o.fault_duplicated;
        self.fault_delayed += o.fault_delayed;
        self.fault_reordered += o.fault_reordered;
    }

    pub fn count(&mut self, why: Reject) {
        match why {
            Reject::Malformed => self.malformed += 1,
            Reject::Foreign => self.foreign += 1,
            Reject::Stale => self.stale += 1,
        }
    }
}

/// An agent's decision for one tick, as reported to the world.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Decision {
    pub mode: Mode,
    /// The level-0 operators this agent executes now.
    pub ops: Vec<u32>,
    /// Every (level, operator) that this part's share of the joint model takes. With no
    /// faults, the union over all agents is the joint plan.
    pub actions: Vec<(u32, u32)>,
    /// The entry the agent decided from (`None`: idle).
    pub entry: Option<u32>,
    /// The combined cost of that entry (`None`: idle or unreachable). The root's is the
    /// joint plan's cost.
    pub cost: Option<u64>,
    /// From receiving the tick to deciding, in µs.
    pub latency_us: u64,
    /// Children whose table for this tick was replaced by an older one (they were gone).
    pub stale_children: Vec<u32>,
    /// This agent's accounting up to, not including, this message.
    pub counters: Counters,
}

/// What a message says.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Body {
    /// World → all: a new tick. The state is the true one: it is what the agents observe.
    Tick {
        deadline_ms: u32,
        state: Vec<u16>,
        goal: Vec<Option<u16>>,
    },
    /// Child → parent: the min cost of each of the child's entries (u64::MAX: infinite).
    Table { costs: Vec<u64> },
    /// Parent → child: the entry chosen for the child (`None`: stay idle).
    Choice { entry: Option<u32> },
    /// Agent → world.
    Decision(Decision),
    /// World → all: the run is over; exit.
    Stop,
}

impl Body {
    pub fn kind(&self) -> &'static str {
        match self {
            Body::Tick { .. } => "tick",
            Body::Table { .. } => "table",
            Body::Choice { .. } => "choice",
            Body::Decision(_) => "decision",
            Body::Stop => "stop",
        }
    }
}

/// Why a received message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reject {
    Malformed,
    Foreign,
    Stale,
}

impl Reject {
    pub const ALL: [Reject; 3] = [Reject::Malformed, Reject::Foreign, Reject::Stale];

    pub fn name(self) -> &'static str {
        match self {
            Reject::Malformed => "malformed",
            Reject::Foreign => "foreign",
            Reject::Stale => "stale",
        }
    }
}

impl Counters {
    /// How many messages were dropped for `why`.
    pub fn dropped(&self, why: Reject) -> u64 {
        match why {
            Reject::Malformed => self.malformed,
            Reject::Foreign => self.foreign,
            Reject::Stale => self.stale,
        }
    }
}

/// Logs the first drop of each kind, and only that: a flood of junk must not become a
/// flood of log lines, yet the first of each kind is what someone debugging needs.
#[derive(Clone, Copy, Debug, Default)]
pub struct LogOnce([bool; 3]);

impl LogOnce {
    /// Call `f` for each kind that `c` counts and that was not reported before.
    pub fn check(&mut self, c: &Counters, mut f: impl FnMut(Reject)) {
        for (i, why) in Reject::ALL.into_iter().enumerate() {
            if !self.0[i] && c.dropped(why) > 0 {
                self.0[i] = true;
                f(why);
            }
        }
    }
}

/// Encode an envelope.
pub fn encode(e: &Envelope) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    ciborium::into_writer(e, &mut out).expect("in-memory CBOR of plain data");
    out
}

/// Decode and authenticate-by-tag: the envelope must be of this protocol, this run and
/// this plan. Never panics, whatever the bytes.
pub fn decode(bytes: &[u8], run: &str, fp: &str) -> Result<Envelope, Reject> {
    if bytes.len() > MAX_MESSAGE {
        return Err(Reject::Malformed);
    }
    let e: Envelope = ciborium::from_reader(bytes).map_err(|_| Reject::Malformed)?;
    if e.protocol != PROTOCOL {
        return Err(Reject::Malformed);
    }
    if e.run != run || e.fp != fp {
        return Err(Reject::Foreign);
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(body: Body) -> Envelope {
        Envelope {
            protocol: PROTOCOL,
            run: "r".into(),
            fp: "f".into(),
            tick: 3,
            sender: Peer::Agent(1),
            body,
        }
    }

    #[test]
    fn round_trip_and_tags() {
        let e = env(Body::Table {
            costs: vec![0, 7, u64::MAX],
        });
        let b = encode(&e);
        assert_eq!(decode(&b, "r", "f"), Ok(e));
        assert_eq!(decode(&b, "other", "f"), Err(Reject::Foreign));
        assert_eq!(decode(&b, "r", "other"), Err(Reject::Foreign));
    }

    #[test]
    fn garbage_is_malformed_never_a_panic() {
        let good = encode(&env(Body::Choice { entry: Some(2) }));
        assert_eq!(decode(&[], "r", "f"), Err(Reject::Malformed));
        assert_eq!(decode(b"hello", "r", "f"), Err(Reject::Malformed));
        for cut in 0..good.len() {
            assert_eq!(decode(&good[..cut], "r", "f"), Err(Reject::Malformed));
        }
        // Every single-byte corruption decodes to something or is refused; none panics.
        for i in 0..good.len() {
            for x in [0x00u8, 0xff, 0x1b, 0x9f, 0xbf] {
                let mut b = good.clone();
                b[i] = x;
                let _ = decode(&b, "r", "f");
            }
        }
        let mut big = good.clone();
        big.resize(MAX_MESSAGE + 1, 0);
        assert_eq!(decode(&big, "r", "f"), Err(Reject::Malformed));
        let mut old = env(Body::Stop);
        old.protocol = 0;
        assert_eq!(decode(&encode(&old), "r", "f"), Err(Reject::Malformed));
    }
}
