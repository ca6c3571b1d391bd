//! The wire format: every message is one CBOR [`Envelope`] (serde + ciborium).
//!
//! An envelope names the run and the plan (one 64-bit [`Tag`] of both), the tick and the
//! sender (SPEC §5). Receivers decode with [`decode`], which never panics: bytes that are
//! not an envelope of this protocol version, or that are larger than [`MAX_MESSAGE`], are
//! *malformed*; an envelope of another run or another plan is *foreign*. Whether a message
//! is *stale* (an old tick, a duplicate) depends on the receiver's state and is decided
//! there. All three are dropped and counted ([`Counters`]), never trusted.
//!
//! ## Encoding (protocol 5)
//!
//! An envelope is a CBOR array `[protocol, tag, tick, sender, body]`: `sender` is `null`
//! for the world and the agent's index otherwise; `body` is a one-entry map from a
//! one-letter kind to its fields (`k` tick, `t` table, `c` choice, `d` decision), fields
//! named by one letter too, or the string `s` for stop. A table of `E` entries travels as
//! `{"t": {"c": h'costs'}}` inside the array, the costs a byte string holding their CBOR
//! sequence ([`costs`]): 19 to 24 bytes of envelope around them, where protocol 2 (maps
//! keyed by field names, the run id and the hexadecimal fingerprint in full) spent about
//! 110. Tables are the traffic that the DPOP bound measures (docs/scaling.md), and with
//! small tables the envelope *was* the volume. Protocol 3 sent the same integers as a
//! CBOR array, which ciborium decodes one element at a time, far slower. A decision's
//! fields are one letter too and its [`Counters`] one positional array (protocol 5;
//! protocol 4 spelled out the counters' names, some 300 bytes a decision).
//!
//! The run and the plan are one tag rather than two strings: a receiver only ever asks
//! "is this of my run and my plan?", and both are fixed for a run's lifetime, so 64 bits
//! of a hash of both answer it (a false match needs a coincidence of about 2^-64;
//! keeping hostile senders out is the router's job, not the tag's — docs/faults.md). The
//! run id stays readable in every key expression.

use serde::{Deserialize, Serialize};

pub mod costs;

/// Bumped on any incompatible change of [`Envelope`] or [`Body`].
pub const PROTOCOL: u32 = 5;

/// Larger messages are refused before decoding: no honest message comes near it (the
/// largest is a table of one `u64` per entry, and parts have at most 65535 entries), and it
/// bounds what a hostile sender can make a receiver allocate.
pub const MAX_MESSAGE: usize = 1 << 20;

/// The run and the plan fingerprint a message belongs to, as one number: FNV-1a (64 bit)
/// of `run`, a 0xff separator (no run id or hexadecimal fingerprint contains it) and
/// `fp`. FNV is fixed by its definition, so every build — and any other implementation —
/// computes the same tag.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tag(pub u64);

impl Tag {
    pub fn new(run: &str, fp: &str) -> Tag {
        let bytes = run.bytes().chain([0xff]).chain(fp.bytes());
        Tag(bytes.fold(FNV_OFFSET, fnv))
    }
}

/// Who sent a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Peer {
    /// The coordinator's simulated world.
    World,
    /// An agent, by its index in the domain (= its part's index).
    Agent(u32),
}

/// The envelope that every message travels in.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    pub protocol: u32,
    /// The run and the distribution's fingerprint: other runs, and parts of another
    /// compile, never mix.
    pub tag: Tag,
    pub tick: u64,
    pub sender: Peer,
    pub body: Body,
}

/// How an agent came to its decision for a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// From the joint drill-down of this tick: the whole tree took part.
    #[serde(rename = "c")]
    Coordinated,
    /// Local, after the deadline passed without a coordinated choice: private operators
    /// only (SPEC §5).
    #[serde(rename = "f")]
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

/// Per-process message accounting, reported to the world with every decision. On the
/// wire it is one array of its numbers in the order declared here ([`CountersWire`]):
/// field names made a decision ten times the size of its content.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "CountersWire", into = "CountersWire")]
pub struct Counters {
    pub sent_messages: u64,
    pub sent_bytes: u64,
    /// Of those, tables (messages, bytes, and the bytes of their cost arrays alone —
    /// what the DPOP bound counts, [`costs_len`]), choices and decisions.
    pub sent_tables: u64,
    pub sent_table_bytes: u64,
    pub sent_table_payload: u64,
    /// The wrapping sum of [`table_digest`] over the tables sent: with no faults, what
    /// anyone who recomputes every tick's tables from the parts must find too.
    pub sent_table_digest: u64,
    pub sent_choices: u64,
    pub sent_choice_bytes: u64,
    pub sent_decisions: u64,
    pub sent_decision_bytes: u64,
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

/// [`Counters`] as it travels: its fields, positionally.
pub type CountersWire = [u64; 18];

/// Both conversions from one list of the fields, destructured, so that a field added to
/// [`Counters`] and not here fails to compile rather than being left off the wire.
macro_rules! counters_wire {
    ($($field:ident),* $(,)?) => {
        impl From<Counters> for CountersWire {
            fn from(c: Counters) -> CountersWire {
                let Counters { $($field),* } = c;
                [$($field),*]
            }
        }

        impl From<CountersWire> for Counters {
            fn from(w: CountersWire) -> Counters {
                let [$($field),*] = w;
                Counters { $($field),* }
            }
        }
    };
}

counters_wire!(
    sent_messages,
    sent_bytes,
    sent_tables,
    sent_table_bytes,
    sent_table_payload,
    sent_table_digest,
    sent_choices,
    sent_choice_bytes,
    sent_decisions,
    sent_decision_bytes,
    malformed,
    foreign,
    stale,
    withheld,
    fault_dropped,
    fault_duplicated,
    fault_delayed,
    fault_reordered,
);

impl Counters {
    /// Add `o`'s counts. They come from other processes' decisions, which a forger can
    /// fill with anything: a sum stops at `u64::MAX` rather than wrapping (or panicking,
    /// with overflow checks), and the digest wraps as it is defined to.
    pub fn add(&mut self, o: &Counters) {
        let mut sum = CountersWire::from(*self);
        for (x, y) in sum.iter_mut().zip(CountersWire::from(*o)) {
            *x = x.saturating_add(y);
        }
        let digest = self.sent_table_digest.wrapping_add(o.sent_table_digest);
        *self = Counters {
            sent_table_digest: digest,
            ..sum.into()
        };
    }

    /// One message of `bytes` went out.
    pub fn sent(&mut self, what: Sent, bytes: u64) {
        self.sent_messages += 1;
        self.sent_bytes += bytes;
        match what {
            Sent::Table { payload, digest } => {
                self.sent_tables += 1;
                self.sent_table_bytes += bytes;
                self.sent_table_payload += payload;
                self.sent_table_digest = self.sent_table_digest.wrapping_add(digest);
            }
            Sent::Choice => {
                self.sent_choices += 1;
                self.sent_choice_bytes += bytes;
            }
            Sent::Decision => {
                self.sent_decisions += 1;
                self.sent_decision_bytes += bytes;
            }
            Sent::Other => {}
        }
    }

    pub fn count(&mut self, why: Reject) {
        match why {
            Reject::Malformed => self.malformed += 1,
            Reject::Foreign => self.foreign += 1,
            Reject::Stale => self.stale += 1,
        }
    }
}

/// What a sent message was, for [`Counters::sent`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sent {
    /// A table whose cost array takes `payload` bytes ([`costs_len`]), with its
    /// [`table_digest`].
    Table {
        payload: u64,
        digest: u64,
    },
    Choice,
    Decision,
    /// Ticks and stops.
    Other,
}

impl Sent {
    pub fn of(e: &Envelope) -> Sent {
        match (&e.body, e.sender) {
            (Body::Table { costs }, Peer::Agent(from)) => Sent::Table {
                payload: costs_len(costs),
                digest: table_digest(e.tick, from, costs),
            },
            (Body::Table { .. }, Peer::World) => Sent::Other,
            (Body::Choice { .. }, _) => Sent::Choice,
            (Body::Decision(_), _) => Sent::Decision,
            (Body::Tick { .. } | Body::Stop, _) => Sent::Other,
        }
    }

    /// A word for logs.
    pub fn name(self) -> &'static str {
        match self {
            Sent::Table { .. } => "table",
            Sent::Choice => "choice",
            Sent::Decision => "decision",
            Sent::Other => "other",
        }
    }
}

/// Bytes of a table's costs on the wire: the byte string's header and each cost.
pub fn costs_len(costs: &[u64]) -> u64 {
    let sequence = costs::sequence_len(costs);
    costs::uint_len(sequence) + sequence
}

/// A digest of a table's tick, sender and costs — FNV-1a's step taken a whole 64-bit word
/// at a time, one multiply per cost, since it runs on every table an agent sends: a
/// check that the tables sent are the ones a recomputation finds, without anyone
/// listening to them. (Not a defence against forgery; nothing here is.)
pub fn table_digest(tick: u64, from: u32, costs: &[u64]) -> u64 {
    let words = [tick, from as u64, costs.len() as u64];
    let step = |h: u64, w: u64| (h ^ w).wrapping_mul(FNV_PRIME);
    costs
        .iter()
        .copied()
        .fold(words.into_iter().fold(FNV_OFFSET, step), step)
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

fn fnv(h: u64, b: u8) -> u64 {
    (h ^ b as u64).wrapping_mul(FNV_PRIME)
}

/// An agent's decision for one tick, as reported to the world.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Decision {
    #[serde(rename = "m")]
    pub mode: Mode,
    /// The level-0 operators this agent executes now.
    #[serde(rename = "o")]
    pub ops: Vec<u32>,
    /// Every (level, operator) that this part's share of the joint model takes. With no
    /// faults, the union over all agents is the joint plan.
    #[serde(rename = "a")]
    pub actions: Vec<(u32, u32)>,
    /// The entry the agent decided from (`None`: idle).
    #[serde(rename = "e")]
    pub entry: Option<u32>,
    /// The combined cost of that entry (`None`: idle or unreachable). The root's is the
    /// joint plan's cost.
    #[serde(rename = "c")]
    pub cost: Option<u64>,
    /// From receiving the tick to deciding, in µs.
    #[serde(rename = "l")]
    pub latency_us: u64,
    /// Children whose table for this tick was replaced by an older one (they were gone).
    #[serde(rename = "s")]
    pub stale_children: Vec<u32>,
    /// This agent's accounting up to, not including, this message.
    #[serde(rename = "n")]
    pub counters: Counters,
}

/// What a message says. On the wire each kind and field is one letter (module docs).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Body {
    /// World → all: a new tick. The state is the true one: it is what the agents observe.
    #[serde(rename = "k")]
    Tick {
        #[serde(rename = "d")]
        deadline_ms: u32,
        #[serde(rename = "s")]
        state: Vec<u16>,
        #[serde(rename = "g")]
        goal: Vec<Option<u16>>,
    },
    /// Child → parent: the min cost of each of the child's entries (u64::MAX: infinite).
    #[serde(rename = "t")]
    Table {
        #[serde(rename = "c", with = "costs")]
        costs: Vec<u64>,
    },
    /// Parent → child: the entry chosen for the child (`None`: stay idle).
    #[serde(rename = "c")]
    Choice {
        #[serde(rename = "e")]
        entry: Option<u32>,
    },
    /// Agent → world. Boxed: with its counters it is several times the other bodies.
    #[serde(rename = "d")]
    Decision(Box<Decision>),
    /// World → all: the run is over; exit.
    #[serde(rename = "s")]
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

/// The envelope as it travels: an array, not a map (module docs).
#[derive(Serialize)]
struct Out<'a>(u32, u64, u64, Option<u32>, &'a Body);

#[derive(Deserialize)]
struct In(u32, u64, u64, Option<u32>, Body);

fn sender(p: Peer) -> Option<u32> {
    match p {
        Peer::World => None,
        Peer::Agent(a) => Some(a),
    }
}

/// Encode an envelope.
pub fn encode(e: &Envelope) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    let wire = Out(e.protocol, e.tag.0, e.tick, sender(e.sender), &e.body);
    ciborium::into_writer(&wire, &mut out).expect("in-memory CBOR of plain data");
    out
}

/// Decode and authenticate-by-tag: the envelope must be of this protocol, this run and
/// this plan (`tag`). Never panics, whatever the bytes.
pub fn decode(bytes: &[u8], tag: Tag) -> Result<Envelope, Reject> {
    if bytes.len() > MAX_MESSAGE {
        return Err(Reject::Malformed);
    }
    let In(protocol, t, tick, from, body) =
        ciborium::from_reader(bytes).map_err(|_| Reject::Malformed)?;
    if protocol != PROTOCOL {
        return Err(Reject::Malformed);
    }
    if t != tag.0 {
        return Err(Reject::Foreign);
    }
    Ok(Envelope {
        protocol,
        tag,
        tick,
        sender: from.map_or(Peer::World, Peer::Agent),
        body,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(body: Body) -> Envelope {
        Envelope {
            protocol: PROTOCOL,
            tag: Tag::new("r", "f"),
            tick: 3,
            sender: Peer::Agent(1),
            body,
        }
    }

    /// A forged decision's counters near `u64::MAX` stop the world's totals there; the
    /// digest wraps, as its definition says.
    #[test]
    fn counters_add_up_without_wrapping() {
        let big = Counters::from([u64::MAX - 1; 18]);
        let one = Counters::from([2; 18]);
        let mut sum = Counters::default();
        sum.add(&big);
        sum.add(&one);
        let mut want = Counters::from([u64::MAX; 18]);
        want.sent_table_digest = 0;
        assert_eq!(sum, want);
        let mut small = one;
        small.add(&one);
        assert_eq!(small, Counters::from([4; 18]));
    }

    #[test]
    fn round_trip_and_tags() {
        let e = env(Body::Table {
            costs: vec![0, 7, u64::MAX],
        });
        let b = encode(&e);
        assert_eq!(decode(&b, Tag::new("r", "f")), Ok(e));
        assert_eq!(decode(&b, Tag::new("other", "f")), Err(Reject::Foreign));
        assert_eq!(decode(&b, Tag::new("r", "other")), Err(Reject::Foreign));
    }

    const RF: Tag = Tag(0x8821_d019_5f70_f028);

    #[test]
    fn the_tag_is_fnv1a_of_run_and_fingerprint() {
        // FNV-1a 64 of the bytes "r", 0xff, "f", computed apart from this code (a few
        // lines of Python from the definition): other implementations must agree, so
        // the value is pinned.
        assert_eq!(Tag::new("r", "f"), RF);
        // The separator keeps ("ab", "c") and ("a", "bc") apart.
        assert_ne!(Tag::new("ab", "c"), Tag::new("a", "bc"));
    }

    #[test]
    fn a_table_costs_its_cost_array_and_at_most_24_bytes_more() {
        for (tick, sender, entries) in [(0, 0, 1), (3, 7, 8), (70_000, 63, 3025)] {
            let costs: Vec<u64> = (0..entries).map(|i| i * 3).collect();
            let e = Envelope {
                protocol: PROTOCOL,
                tag: RF,
                tick,
                sender: Peer::Agent(sender),
                body: Body::Table {
                    costs: costs.clone(),
                },
            };
            let over = encode(&e).len() as u64 - costs_len(&costs);
            assert!((19..=24).contains(&over), "{over} bytes around {entries}");
        }
    }

    #[test]
    fn costs_len_is_what_ciborium_writes() {
        let table = |costs: Vec<u64>| {
            encode(&Envelope {
                protocol: PROTOCOL,
                tag: RF,
                tick: 0,
                sender: Peer::World,
                body: Body::Table { costs },
            })
            .len() as u64
        };
        let empty = table(vec![]);
        for v in [0u64, 23, 24, 255, 256, 65535, 65536, 1 << 32, u64::MAX] {
            assert_eq!(table(vec![v]) - empty, costs_len(&[v]) - 1, "{v}");
        }
        // 72 bytes of costs: the byte string's header grows by a byte.
        let costs: Vec<u64> = (0..24).map(|i| i * 1000).collect();
        assert_eq!(table(costs.clone()) - empty + 1, costs_len(&costs));
    }

    #[test]
    fn a_table_digest_changes_with_its_tick_sender_and_every_cost() {
        let d = table_digest(4, 2, &[0, 7, u64::MAX]);
        assert_ne!(d, table_digest(5, 2, &[0, 7, u64::MAX]));
        assert_ne!(d, table_digest(4, 3, &[0, 7, u64::MAX]));
        assert_ne!(d, table_digest(4, 2, &[7, 0, u64::MAX]));
        assert_ne!(d, table_digest(4, 2, &[0, 7]));
        // Counted as sent: the digests add up, whoever counts.
        let mut c = Counters::default();
        let e = |tick, from, costs: Vec<u64>| Envelope {
            protocol: PROTOCOL,
            tag: RF,
            tick,
            sender: Peer::Agent(from),
            body: Body::Table { costs },
        };
        c.sent(Sent::of(&e(4, 2, vec![0, 7, u64::MAX])), 30);
        c.sent(Sent::of(&e(4, 1, vec![3])), 20);
        let want = d.wrapping_add(table_digest(4, 1, &[3]));
        assert_eq!((c.sent_tables, c.sent_table_digest), (2, want));
    }

    #[test]
    fn a_decision_is_a_few_dozen_bytes() {
        let counters = Counters {
            sent_messages: 3000,
            sent_bytes: 250_000,
            sent_tables: 1000,
            sent_table_bytes: 60_000,
            sent_table_payload: 40_000,
            sent_table_digest: u64::MAX / 3,
            stale: 2,
            ..Counters::default()
        };
        let e = Envelope {
            protocol: PROTOCOL,
            tag: RF,
            tick: 1000,
            sender: Peer::Agent(7),
            body: Body::Decision(Box::new(Decision {
                mode: Mode::Coordinated,
                ops: vec![3],
                actions: vec![(0, 3), (1, 12)],
                entry: Some(300),
                cost: Some(4_000_017),
                latency_us: 2500,
                stale_children: vec![],
                counters,
            })),
        };
        let bytes = encode(&e);
        // 97 bytes: about a third of what names took, big counters and digest included.
        assert!(bytes.len() <= 100, "{} bytes", bytes.len());
        assert_eq!(decode(&bytes, RF), Ok(e));
    }

    #[test]
    fn a_cost_array_is_malformed() {
        // Protocol 3's table: the costs as a CBOR array, not a byte string.
        #[derive(Serialize)]
        enum V3 {
            #[serde(rename = "t")]
            Table {
                #[serde(rename = "c")]
                costs: Vec<u64>,
            },
        }
        let mut b = Vec::new();
        let v3 = (
            PROTOCOL,
            RF.0,
            1u64,
            Some(1u32),
            V3::Table { costs: vec![0, 7] },
        );
        ciborium::into_writer(&v3, &mut b).unwrap();
        assert_eq!(decode(&b, RF), Err(Reject::Malformed));
    }

    #[test]
    fn protocol_2_envelopes_are_malformed() {
        // What protocol 2 sent: a map keyed by field names.
        #[derive(Serialize)]
        struct V2 {
            protocol: u32,
            run: String,
            fp: String,
            tick: u64,
        }
        let mut b = Vec::new();
        let v2 = V2 {
            protocol: 2,
            run: "r".into(),
            fp: "f".into(),
            tick: 1,
        };
        ciborium::into_writer(&v2, &mut b).unwrap();
        assert_eq!(decode(&b, RF), Err(Reject::Malformed));
    }

    #[test]
    fn garbage_is_malformed_never_a_panic() {
        let good = encode(&env(Body::Choice { entry: Some(2) }));
        assert_eq!(decode(&[], RF), Err(Reject::Malformed));
        assert_eq!(decode(b"hello", RF), Err(Reject::Malformed));
        for cut in 0..good.len() {
            assert_eq!(decode(&good[..cut], RF), Err(Reject::Malformed));
        }
        // Every single-byte corruption decodes to something or is refused; none panics.
        for i in 0..good.len() {
            for x in [0x00u8, 0xff, 0x1b, 0x9f, 0xbf] {
                let mut b = good.clone();
                b[i] = x;
                let _ = decode(&b, RF);
            }
        }
        let mut big = good.clone();
        big.resize(MAX_MESSAGE + 1, 0);
        assert_eq!(decode(&big, RF), Err(Reject::Malformed));
        let mut old = env(Body::Stop);
        old.protocol = 0;
        assert_eq!(decode(&encode(&old), RF), Err(Reject::Malformed));
    }
}
