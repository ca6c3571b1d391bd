//! The agent's protocol state machine, free of any transport: messages and timer events in,
//! messages out. [`crate::run`] drives it over Zenoh; tests drive it directly.
//!
//! Per tick (see the crate docs for the whole protocol):
//!
//! 1. `Tick` from the world: a new tick starts; the observed state and goal are stored and
//!    the deadline is set `deadline_ms` after *receipt* (agents share no clock). A tick
//!    numbered further ahead than the world's period allows is refused
//!    ([`Agent::with_period`]).
//! 2. Once every child has sent its `Table` for this tick — or is gone (its liveliness
//!    token was deleted) and sent one earlier, which stands in for it — the agent computes
//!    its own table and sends it to its parent. A leaf does this at once.
//! 3. The root then decides from its single entry; any other agent decides when its
//!    parent's `Choice` arrives. Deciding drills down in the part, sends each child its
//!    `Choice`, and reports a `Coordinated` decision.
//! 4. At the deadline, an agent that has not decided falls back (SPEC §5): it evaluates its
//!    part — with the best tables it has — from the last entry its parent chose, or its
//!    cheapest one, and executes only private operators whose precondition holds in the
//!    observed state and that do not interfere with each other.
//! 5. Either way, an operator whose precondition is false in the observed state is never
//!    executed (`Counters::withheld`: none ever is, by construction; the check is the
//!    last line of defence).
//!
//! Messages for the next tick may overtake that tick's `Tick` (ordering holds per link,
//! not across them), so a few are kept until it arrives. Everything else that does not fit
//! — wrong sender, old tick, second copy, out-of-range content — is dropped and counted.

use crate::wire::{Body, Counters, Decision, Envelope, Mode, Peer, Reject};
use std::time::{Duration, Instant};
use uplan_compiler::distribute::{Part, PartDecision, PartEvaluator, PartId};
use uplan_compiler::domain::OpId;
use uplan_compiler::query::INFINITE;

/// The subscription a message arrived on; a body must match its channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// `uplan/<run>/tick`: `Tick` and `Stop` from the world.
    Tick,
    /// `uplan/<run>/table/<me>`: tables from children.
    Table,
    /// `uplan/<run>/choice/<me>`: the choice from the parent.
    Choice,
}

/// What the agent wants sent.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Out {
    Table {
        to: PartId,
        tick: u64,
        costs: Vec<u64>,
    },
    Choice {
        to: PartId,
        tick: u64,
        entry: Option<u32>,
    },
    /// For the world; the runtime fills in the counters just before sending. Boxed: a
    /// decision with its counters is several times the size of the other variants.
    Decision { tick: u64, decision: Box<Decision> },
    /// The world said `Stop`.
    Exit,
}

struct Child {
    id: PartId,
    alive: bool,
    /// The length of its table, from the part ([`Part::child_entries`]): a table of
    /// another length is malformed.
    entries: usize,
    /// The last table received, of any tick: the stand-in when the child is gone.
    last: Option<Vec<u64>>,
    /// This tick's table.
    now: Option<Vec<u64>>,
}

struct Current {
    tick: u64,
    start: Instant,
    deadline: Instant,
    state: Vec<u16>,
    goal: Vec<Option<u16>>,
    table: Option<Vec<u64>>,
    stale_children: Vec<u32>,
    /// The parent's choice; it can only arrive after our table went up, but is kept
    /// rather than assumed.
    choice: Option<Option<u32>>,
    decided: bool,
}

/// How many early messages are kept: a table from each child and a choice, for two ticks.
fn early_limit(children: usize) -> usize {
    2 * (children + 1) + 2
}

pub struct Agent<'p> {
    part: &'p Part,
    eval: PartEvaluator<'p>,
    children: Vec<Child>,
    cur: Option<Current>,
    early: Vec<Envelope>,
    /// The last entry the parent chose (SPEC §5's "last known separator values").
    last_entry: Option<u32>,
    /// The world's tick period, when known: it bounds how far ahead an honest tick can be.
    period: Option<Duration>,
    /// The reference for that bound: the accepted tick, and when it came, that puts the
    /// world furthest along (its number plus the periods since).
    reference: Option<(u64, Instant)>,
    /// The last tick refused as too far ahead, and when it came.
    pending: Option<(u64, Instant)>,
    /// Until when ticks are taken without that bound: just after the link to the world
    /// went or came back ([`Agent::world_link_changed`]).
    unbounded_until: Option<Instant>,
    pub counters: Counters,
    /// The time when a decision is made, for its latency: after the evaluation, which
    /// the instant that a message arrived (the `now` of [`Agent::handle`]) comes before.
    clock: fn() -> Instant,
}

impl<'p> Agent<'p> {
    pub fn new(part: &'p Part) -> Self {
        Agent {
            part,
            eval: PartEvaluator::new(part),
            // Assumed alive until their liveliness token says otherwise: the coordinator
            // starts the first tick only once every agent has joined.
            children: part
                .children
                .iter()
                .zip(&part.child_entries)
                .map(|(&id, &entries)| Child {
                    id,
                    alive: true,
                    entries: entries as usize,
                    last: None,
                    now: None,
                })
                .collect(),
            cur: None,
            early: Vec::new(),
            last_entry: None,
            period: None,
            reference: None,
            pending: None,
            unbounded_until: None,
            counters: Counters::default(),
            clock: Instant::now,
        }
    }

    /// The same agent with `clock` telling the time of its decisions (tests).
    #[cfg(test)]
    fn with_clock(self, clock: fn() -> Instant) -> Self {
        Agent { clock, ..self }
    }

    /// Know the world's tick period. The world starts a tick at most once a period, so a
    /// `Tick` numbered further ahead than the time since an earlier one allows cannot be
    /// honest; without this, one forged far-future tick would make every real tick after
    /// it look stale. The reference is not simply the last tick: after a stall (SIGSTOP, a
    /// lost link) old ticks arrive late, in a burst, and the time since one of those says
    /// nothing about how far the world has gone. It is the accepted tick that puts the
    /// world furthest along — its number plus the periods since it came — so a late tick
    /// never pulls the estimate back, and the freshest tick of a burst moves it forward:
    /// an agent stopped from tick 0 accepted the buffered tick 2 as its first, and then
    /// refused the honest tick 5, which came a little less than a period after the burst.
    /// Should the reference itself be late, honest ticks could look too far ahead for
    /// ever; so a refused tick is remembered, and a later one that is plausible from it —
    /// an honest world, ticking on — makes it the new reference. A single forged tick is
    /// never confirmed.
    pub fn with_period(mut self, period: Duration) -> Self {
        self.period = Some(period).filter(|p| !p.is_zero());
        self
    }

    /// The coordinator's liveliness token went, or came back: the link to the world was
    /// cut (a lease that ran out while this process was stopped or starved, a router
    /// restart). The ticks in between are lost, and one from before may still come in late,
    /// so neither the reference nor the next tick says where the world is: for two periods
    /// every tick is taken, and the freshest of them becomes the reference. (An agent
    /// stopped for ticks 0 to 3 got the buffered tick 0 and then the world's tick 5, which
    /// tick 0 made look forged: it missed tick 5.) A forger gains nothing new: two forged
    /// ticks in a row pass the bound anyway (the second confirms the first).
    pub fn world_link_changed(&mut self, now: Instant) {
        if let Some(p) = self.period {
            self.unbounded_until = Some(now + 2 * p);
            self.pending = None;
        }
    }

    pub fn part(&self) -> &'p Part {
        self.part
    }

    /// The deadline of the current tick while it is undecided.
    pub fn deadline(&self) -> Option<Instant> {
        self.cur.as_ref().filter(|c| !c.decided).map(|c| c.deadline)
    }

    pub fn current_tick(&self) -> Option<u64> {
        self.cur.as_ref().map(|c| c.tick)
    }

    fn reject(&mut self, why: Reject) -> Vec<Out> {
        self.counters.count(why);
        Vec::new()
    }

    /// A decoded envelope of this run and plan, received on `channel`.
    pub fn handle(&mut self, e: Envelope, channel: Channel, now: Instant) -> Vec<Out> {
        // A message and the deadline may be ready together; the deadline wins, so that no
        // coordinated decision is ever made late.
        let mut out = self.on_deadline(now);
        out.extend(self.route(e, channel, now));
        out
    }

    fn route(&mut self, e: Envelope, channel: Channel, now: Instant) -> Vec<Out> {
        match (channel, &e.body, e.sender) {
            // The world sends Stop with the tick it would have started next, or the one
            // it was in when interrupted: never an older one. An older Stop is a replay.
            (Channel::Tick, Body::Stop, Peer::World)
                if self.cur.as_ref().is_some_and(|c| e.tick < c.tick) =>
            {
                self.reject(Reject::Stale)
            }
            (Channel::Tick, Body::Stop, Peer::World) => vec![Out::Exit],
            (Channel::Tick, Body::Tick { .. }, Peer::World) => self.on_tick(e, now),
            (Channel::Table, Body::Table { .. }, Peer::Agent(c))
                if self.part.children.contains(&(c as usize)) =>
            {
                self.on_early_or(e, now, Self::on_table)
            }
            (Channel::Choice, Body::Choice { .. }, Peer::Agent(p))
                if self.part.parent == Some(p as usize) =>
            {
                self.on_early_or(e, now, Self::on_choice)
            }
            _ => self.reject(Reject::Foreign),
        }
    }

    /// Route a table or choice: keep it if its tick has not started yet, drop it if its
    /// tick is over, else hand it to `f`.
    fn on_early_or(
        &mut self,
        e: Envelope,
        now: Instant,
        f: fn(&mut Self, Envelope, Instant) -> Vec<Out>,
    ) -> Vec<Out> {
        let cur = self.cur.as_ref().map(|c| c.tick);
        match cur {
            Some(t) if e.tick < t => self.reject(Reject::Stale),
            Some(t) if e.tick == t => f(self, e, now),
            // A tick not started here yet. Far-future ticks cannot be honest.
            Some(t) if e.tick > t + 2 => self.reject(Reject::Foreign),
            _ => {
                if self.early.len() >= early_limit(self.children.len()) {
                    return self.reject(Reject::Stale);
                }
                self.early.push(e);
                Vec::new()
            }
        }
    }

    fn on_tick(&mut self, e: Envelope, now: Instant) -> Vec<Out> {
        let Body::Tick {
            deadline_ms,
            state,
            goal,
        } = e.body
        else {
            unreachable!("routed by handle")
        };
        if self.cur.as_ref().is_some_and(|c| e.tick <= c.tick) {
            return self.reject(Reject::Stale);
        }
        // How far along the world is, judged by tick `t0` that came at `at`: t0 plus the
        // whole periods since.
        let along = |(t0, at): (u64, Instant), p: Duration| {
            t0 as u128 + now.saturating_duration_since(at).as_nanos() / p.as_nanos()
        };
        let bounded = self.unbounded_until.is_none_or(|until| now >= until);
        if let (true, Some(p), Some(reference)) = (bounded, self.period, self.reference) {
            // Two ticks of slack for scheduling and for receipt times that differ.
            let plausible = |r: (u64, Instant)| e.tick as u128 <= along(r, p) + 2;
            if !plausible(reference) {
                match self.pending {
                    Some(r) if e.tick > r.0 && plausible(r) => self.reference = self.pending.take(),
                    _ => {
                        self.pending = Some((e.tick, now));
                        return self.reject(Reject::Foreign);
                    }
                }
            }
        }
        let vars = &self.part.domain.variables;
        let in_range = |v: usize, x: u16| (x as usize) < vars[v].values.len();
        if deadline_ms == 0
            || state.len() != vars.len()
            || goal.len() != vars.len()
            || !state.iter().enumerate().all(|(v, &x)| in_range(v, x))
            || !goal
                .iter()
                .enumerate()
                .all(|(v, g)| g.is_none_or(|x| in_range(v, x)))
        {
            return self.reject(Reject::Malformed);
        }
        // Accepted: the reference moves to it if it puts the world further along.
        match (self.period, self.reference) {
            (Some(p), Some(r)) if e.tick as u128 > along(r, p) => {
                self.reference = Some((e.tick, now))
            }
            (_, None) => self.reference = Some((e.tick, now)),
            _ => {}
        }
        // A previous tick still undecided is abandoned: the world has moved on.
        self.cur = Some(Current {
            tick: e.tick,
            start: now,
            deadline: now + Duration::from_millis(deadline_ms as u64),
            state,
            goal,
            table: None,
            stale_children: Vec::new(),
            choice: None,
            decided: false,
        });
        for c in &mut self.children {
            c.now = None;
        }
        let mut out = Vec::new();
        for e in std::mem::take(&mut self.early) {
            match e.tick.cmp(&self.cur.as_ref().unwrap().tick) {
                std::cmp::Ordering::Less => self.counters.count(Reject::Stale),
                std::cmp::Ordering::Equal => {
                    let ch = if matches!(e.body, Body::Table { .. }) {
                        Channel::Table
                    } else {
                        Channel::Choice
                    };
                    out.extend(self.handle(e, ch, now));
                }
                // Kept only while plausibly honest (see on_early_or), so that junk cannot
                // hold the buffer's places.
                std::cmp::Ordering::Greater if e.tick <= self.cur.as_ref().unwrap().tick + 2 => {
                    self.early.push(e)
                }
                std::cmp::Ordering::Greater => self.counters.count(Reject::Foreign),
            }
        }
        out.extend(self.progress(now));
        out
    }

    fn on_table(&mut self, e: Envelope, now: Instant) -> Vec<Out> {
        let (Body::Table { costs }, Peer::Agent(from)) = (e.body, e.sender) else {
            unreachable!("routed by handle")
        };
        let cur = self.cur.as_ref().expect("tick checked");
        let late = cur.table.is_some() || cur.decided;
        let Some(i) = self.children.iter().position(|c| c.id == from as usize) else {
            return self.reject(Reject::Foreign);
        };
        let child = &self.children[i];
        if costs.len() != child.entries {
            return self.reject(Reject::Malformed);
        }
        if child.now.is_some() || late {
            return self.reject(Reject::Stale);
        }
        let child = &mut self.children[i];
        child.last = Some(costs.clone());
        child.now = Some(costs);
        self.progress(now)
    }

    fn on_choice(&mut self, e: Envelope, now: Instant) -> Vec<Out> {
        let Body::Choice { entry } = e.body else {
            unreachable!("routed by handle")
        };
        if entry.is_some_and(|k| k as usize >= self.part.entries()) {
            return self.reject(Reject::Malformed);
        }
        let cur = self.cur.as_mut().expect("tick checked");
        if cur.decided || cur.choice.is_some() {
            return self.reject(Reject::Stale);
        }
        cur.choice = Some(entry);
        self.progress(now)
    }

    /// A child's liveliness token appeared or went away.
    pub fn child_liveliness(&mut self, child: PartId, alive: bool, now: Instant) -> Vec<Out> {
        let mut out = self.on_deadline(now);
        if let Some(c) = self.children.iter_mut().find(|c| c.id == child) {
            if c.alive != alive {
                c.alive = alive;
                out.extend(self.progress(now));
            }
        }
        out
    }

    /// Compute this tick's table from each child's current table or, where `stand_in`
    /// allows it, its last one. A child with neither is left out (priced infinite).
    fn compute_table(&mut self, stand_in: impl Fn(&Child) -> bool) -> Vec<u64> {
        let cur = self.cur.as_mut().expect("a tick");
        let mut stale = Vec::new();
        let tables: Vec<(PartId, &[u64])> = self
            .children
            .iter()
            .filter_map(|c| match (&c.now, &c.last) {
                (Some(t), _) => Some((c.id, t.as_slice())),
                (None, Some(t)) if stand_in(c) => {
                    stale.push(c.id as u32);
                    Some((c.id, t.as_slice()))
                }
                _ => None,
            })
            .collect();
        let table = self.eval.table(&cur.state, &cur.goal, &tables);
        cur.stale_children = stale;
        cur.table = Some(table.clone());
        table
    }

    /// Move the current tick on as far as the messages received allow.
    fn progress(&mut self, now: Instant) -> Vec<Out> {
        let Some(cur) = self.cur.as_ref().filter(|c| !c.decided) else {
            return Vec::new();
        };
        let tick = cur.tick;
        let mut out = Vec::new();
        if cur.table.is_none() {
            let ready = self
                .children
                .iter()
                .all(|c| c.now.is_some() || (!c.alive && c.last.is_some()));
            if !ready {
                return out;
            }
            let costs = self.compute_table(|c| !c.alive);
            if let Some(to) = self.part.parent {
                out.push(Out::Table { to, tick, costs });
            }
        }
        let cur = self.cur.as_ref().unwrap();
        let entry = match self.part.parent {
            None => Some(cur.table.as_ref().unwrap()[0] != INFINITE).map(|ok| ok.then_some(0)),
            Some(_) => cur.choice,
        };
        if let Some(entry) = entry {
            if entry.is_some() {
                self.last_entry = entry;
            }
            let d = self.eval.decide(entry);
            out.extend(self.finish(d, entry, Mode::Coordinated, now));
        }
        out
    }

    /// The deadline timer fired.
    pub fn on_deadline(&mut self, now: Instant) -> Vec<Out> {
        let Some(cur) = self.cur.as_ref().filter(|c| !c.decided) else {
            return Vec::new();
        };
        if now < cur.deadline {
            return Vec::new();
        }
        let table = match &cur.table {
            Some(t) => t.clone(),
            // Every child that sent anything stands in with its latest table.
            None => self.compute_table(|_| true),
        };
        let finite = |k: u32| table.get(k as usize).is_some_and(|&c| c != INFINITE);
        let entry = match self.part.parent {
            None => Some(0),
            Some(_) => self.last_entry.filter(|&k| finite(k)).or_else(|| {
                (0..table.len() as u32)
                    .filter(|&k| finite(k))
                    .min_by_key(|&k| table[k as usize])
            }),
        }
        .filter(|&k| finite(k));
        let d = self.eval.decide(entry);
        self.finish(d, entry, Mode::Fallback, now)
    }

    /// Report a decision; in a coordinated one, send the children their choices first.
    fn finish(
        &mut self,
        d: PartDecision,
        entry: Option<u32>,
        mode: Mode,
        now: Instant,
    ) -> Vec<Out> {
        let cur = self.cur.as_mut().expect("a tick");
        cur.decided = true;
        let tick = cur.tick;
        let mut out = Vec::new();
        let ops: Vec<OpId> = match mode {
            Mode::Coordinated => {
                for &(to, entry) in &d.children {
                    out.push(Out::Choice { to, tick, entry });
                }
                // With every table fresh this keeps everything; see `Counters::withheld`.
                let dom = &self.part.domain;
                let (ok, bad): (Vec<OpId>, Vec<OpId>) = d
                    .own_level0
                    .iter()
                    .partition(|&&o| dom.operators[o].applicable(&cur.state));
                self.counters.withheld += bad.len() as u64;
                ok
            }
            Mode::Fallback => {
                // SPEC §5: private operators only, applicable in what we observe, and
                // pairwise compatible under the plan's semantics.
                let dom = &self.part.domain;
                let sem = self.part.encoding.semantics;
                let mut ops: Vec<OpId> = Vec::new();
                for &o in &d.own_level0 {
                    let op = &dom.operators[o];
                    if dom.is_private(o)
                        && op.applicable(&cur.state)
                        && ops.iter().all(|&k| sem.compatible(op, &dom.operators[k]))
                    {
                        ops.push(o);
                    }
                }
                ops
            }
        };
        let decision = Decision {
            mode,
            ops: ops.iter().map(|&o| o as u32).collect(),
            actions: d.actions.iter().map(|&(l, o)| (l, o as u32)).collect(),
            entry,
            cost: (d.cost != INFINITE).then_some(d.cost),
            // Made now, the table and the drill-down done: the latency a decision pays
            // includes its own evaluation. Never before the message that allowed it.
            latency_us: (self.clock)()
                .max(now)
                .saturating_duration_since(cur.start)
                .as_micros() as u64,
            stale_children: cur.stale_children.clone(),
            counters: Counters::default(),
        };
        out.push(Out::Decision {
            tick,
            decision: Box::new(decision),
        });
        out
    }
}

#[cfg(test)]
mod tests;
