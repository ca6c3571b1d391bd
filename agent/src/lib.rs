//! # uplan-agent
//!
//! The agent process of a distributed run (SPEC §5) and its wire protocol. Each agent holds
//! one [`Part`](uplan_compiler::distribute::Part) of a distributed universal(n) plan — the
//! DNNF of its own subtree of the agent-aligned partition — and takes part in evaluating
//! the whole plan with the others, as the paper's *Future Work* asks: "the evaluation
//! routine needs to be distributed in such a way that momentary communication losses do
//! not fatally impact execution".
//!
//! ## Protocol
//!
//! Processes talk over Eclipse Zenoh through one router (the coordinator, `uplan launch`).
//! Tables and choices, the traffic of tree edges, go on a direct peer link between parent
//! and child ([`run::Links::Direct`], what `uplan launch` starts by default) or through the
//! router too (`--links router`: the agents are plain clients). Keys ([`keys`]), for a run `R`:
//!
//! | key | from → to | bodies |
//! |---|---|---|
//! | `uplan/R/tick` | world → all | `Tick`, `Stop` |
//! | `uplan/R/table/A` | children → agent `A` | `Table` |
//! | `uplan/R/choice/A` | parent → agent `A` | `Choice` |
//! | `uplan/R/decision` | agents → world | `Decision` |
//! | `uplan/R/alive/A` | liveliness of agent `A` | — |
//! | `uplan/R/world` | liveliness of the coordinator | — |
//!
//! The world also serves programs outside the run under `uplan/R/client/...`: per-tick
//! records, goal changes and observations, JSON by name (docs/python.md); agents never
//! use those keys.
//!
//! One tick (the evaluation of the paper's *Evaluating DNNF*, cut along the agent tree,
//! DPOP style):
//!
//! 1. The world publishes `Tick { deadline_ms, state, goal }`. The state is the true one;
//!    it is what every agent observes.
//! 2. **Up.** Each agent computes the min cost of every entry of its part (one per
//!    instance of its separator with its parent) from its own leaves and its children's
//!    tables, once every live child's table for the tick is in, and sends it up as a
//!    `Table`. Leaves start at once.
//! 3. **Down.** The root's table has one entry: it decides (idle if that cost is
//!    infinite: unreachable), drills down in its part, and sends each child the entry it
//!    chose as a `Choice`. Each child drills down from its entry in turn.
//! 4. Every agent executes its own level-0 operators of the joint model and reports a
//!    `Decision` (operators, mode, cost, latency, message counters) to the world.
//!
//! **Deadlines and fallback.** A tick's deadline is `deadline_ms` after an agent receives
//! it. An agent still without its choice then decides alone: it evaluates its part from the
//! last entry its parent chose (or its cheapest one), and executes only *private*
//! operators — those that mention no shared variable — whose precondition holds in the
//! observed state and that are compatible with each other. Shared operators run only in
//! coordinated decisions. A parent does not wait for a child whose liveliness token is gone:
//! the child's last table stands in for it.
//!
//! **Robustness.** Every message is a CBOR [`wire::Envelope`] with the protocol version,
//! a tag of the run id and the plan fingerprint ([`wire::Tag`]), the tick and the
//! sender. Anything malformed, foreign (another run or plan, an unexpected sender, a tick
//! further ahead than the world's clock allows) or stale (an old tick, a second copy) is
//! dropped and counted, never trusted, never a crash ([`machine`]); the first of each
//! kind is logged. Protocol messages are published with blocking congestion control, so
//! Zenoh never drops them to relieve congestion. Before acting, an agent checks each
//! operator's precondition against what it observes (`Counters::withheld`). A well-formed message for the current tick from someone who
//! knows the run and the fingerprint cannot be told from an honest one: keeping such
//! clients out is the router's job (user/password authentication and access control
//! through `--zenoh-config`; see docs/faults.md).
//!
//! **Failures** ([`faults`] names them for tests). A lost or late message costs a
//! fallback, never a missing decision. A dead agent's token goes within milliseconds, a
//! hung one's within the Zenoh lease (`--lease-ms`); its parent then decides without it.
//! An agent whose link comes back (a restarted router, a stop that ended) reconnects,
//! declares its subscriptions and token again ([`run`]), and resynchronises on the next
//! `Tick`; a restarted agent does the same from scratch. An agent leaves when the world
//! says `Stop`, when the coordinator's token has been gone for `--world-timeout-ms`, or
//! when its standard input (a pipe the coordinator holds) closes — so no agent outlives
//! its run.

pub mod faults;
pub mod keys;
pub mod machine;
pub mod outbox;
pub mod ports;
pub mod run;
pub mod wire;
