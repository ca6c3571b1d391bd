//! The simulated world: the true state, one tick at a time.
//!
//! Each tick the world publishes the state and goal, collects every agent's decision until
//! all are in or the tick's hard end (its period, `--tick-ms`) passes, checks what the
//! agents want to execute against the true state, applies what is safe, and then, with
//! probability `--disturb` per variable, sets a variable to a random value — the
//! exogenous events that make a universal plan worth having.
//!
//! Injected process faults tell the world which agents cannot decide ([`Presence`]):
//! their silence is recorded as `down`, not as a deadline miss, until they are back.
//!
//! Clients ([`super::client`]) may set a new goal or report observed values at any time;
//! both are checked on arrival and take effect at the start of the next tick, before it
//! is published, so that every agent and the centralized check see the same query. When
//! no next tick will come (the last of `--ticks N` is under way), a change is refused.
//!
//! Safety is judged here, not trusted: an operator runs only if it is the deciding agent's
//! own, its precondition holds in the true state, it does not interfere with an operator
//! already accepted this tick, and — when it mentions a shared variable — it comes from a
//! coordinated decision (SPEC §5). Anything else is counted as unsafe and not applied.

use super::client::{Change, Inbox, Request};
use super::faults::Presence;
use super::supervise::Agents;
use super::Event;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};
use uplan_agent::wire::{
    self, Body, Counters, Decision, Envelope, LogOnce, Mode, Peer, Reject, Sent, Tag, PROTOCOL,
};
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::{Domain, OpId, VarId};
use uplan_compiler::eval::Evaluator;
use uplan_compiler::query::{apply, Answer, CostModel, Query};
use zenoh::pubsub::Publisher;

/// A decision as the world received it.
#[derive(Clone, Debug)]
pub struct Received {
    pub decision: Decision,
    /// From publishing the tick to receiving this, µs.
    pub arrival_us: u64,
}

/// An operator that was not applied, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unsafe {
    pub agent: usize,
    pub op: OpId,
    pub why: &'static str,
}

/// Everything that happened in one tick.
pub struct TickReport {
    pub tick: u64,
    /// The true state before acting.
    pub state: Vec<u16>,
    pub decisions: Vec<Option<Received>>,
    /// Agents that an injected fault kept from deciding in this tick.
    pub excused: Vec<bool>,
    pub executed: Vec<OpId>,
    pub unsafe_ops: Vec<Unsafe>,
    /// Every agent decided, coordinated, with every child's table of this tick.
    pub coordinated: bool,
    /// The joint plan's cost (SPEC §2 units) when coordinated and reachable.
    pub cost: Option<u64>,
    /// The joint plan: the union of the parts' actions, by level, when coordinated.
    pub plan: Option<Vec<Vec<OpId>>>,
    pub central: Answer,
    pub disturbed: Vec<(VarId, u16)>,
    /// From publishing the tick to the last decision in, µs (`None`: some never came).
    pub latency_us: Option<u64>,
    /// The goal of this tick, and whether a client set it since the last tick.
    pub goal: Vec<Option<u16>>,
    pub goal_changed: bool,
    /// Values that clients observed, written into the state before this tick.
    pub observed: Vec<(VarId, u16)>,
    /// Changes sent as plain puts since the last tick and refused: (key, error).
    pub client_rejected: Vec<(&'static str, String)>,
}

/// Which of the agents' operators may run in `state`; the rest are unsafe.
pub fn check(
    domain: &Domain,
    state: &[u16],
    decisions: &[Option<&Decision>],
) -> (Vec<OpId>, Vec<Unsafe>) {
    let mut ok: Vec<OpId> = Vec::new();
    let mut bad = Vec::new();
    for (agent, d) in decisions.iter().enumerate() {
        let Some(d) = d else { continue };
        for &o in &d.ops {
            let o = o as usize;
            let op = &domain.operators[o];
            let why = if op.agent != Some(agent) {
                Some("not the agent's own operator")
            } else if !op.applicable(state) {
                Some("precondition false in the true state")
            } else if d.mode != Mode::Coordinated && !domain.is_private(o) {
                Some("shared operator outside a coordinated decision")
            } else if ok.contains(&o) {
                Some("executed twice")
            } else if ok.iter().any(|&k| op.interferes(&domain.operators[k])) {
                Some("interferes with another operator of this tick")
            } else {
                None
            };
            match why {
                None => ok.push(o),
                Some(why) => bad.push(Unsafe { agent, op: o, why }),
            }
        }
    }
    (ok, bad)
}

pub struct World<'a> {
    pub dist: &'a Distribution,
    /// Of the run id and the plan fingerprint: what every envelope of this run carries.
    tag: Tag,
    pub state: Vec<u16>,
    pub goal: Vec<Option<u16>>,
    pub tick_ms: u64,
    pub deadline_ms: u64,
    pub disturb: f64,
    /// The world's own sends and drops.
    pub counters: Counters,
    /// Per agent: the counters of its last decision, and that message's size.
    pub reported: Vec<Option<(Counters, u64)>>,
    /// Agents whose liveliness token is present.
    pub alive: Vec<bool>,
    /// The tick in which each agent's token was last seen coming up (`None`: down).
    up_since: Vec<Option<u64>>,
    pub presence: Vec<Presence>,
    /// The last reports of agent processes that were replaced by new ones.
    pub retired: Counters,
    logged: LogOnce,
    pub tick_pub: Publisher<'static>,
    /// The client API's per-tick records.
    pub client_pub: Publisher<'static>,
    /// The last tick published: a change arriving now applies from the one after.
    published: Option<u64>,
    /// The run's last tick (`--ticks N`: N - 1); `None` runs until interrupted.
    last_tick: Option<u64>,
    /// The clients' changes, checked, until a tick applies them.
    pub inbox: Inbox,
    central: Evaluator<'a>,
    model: CostModel,
    rng: StdRng,
}

impl<'a> World<'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        dist: &'a Distribution,
        run: &str,
        query: Query,
        ticks: u64,
        tick_ms: u64,
        deadline_ms: u64,
        disturb: f64,
        seed: u64,
        tick_pub: Publisher<'static>,
        client_pub: Publisher<'static>,
        inbox: Inbox,
    ) -> World<'a> {
        let n = dist.parts.len();
        World {
            tag: Tag::new(run, &dist.fingerprint()),
            dist,
            state: query.state,
            goal: query.goal,
            tick_ms,
            deadline_ms,
            disturb,
            counters: Counters::default(),
            reported: vec![None; n],
            alive: vec![true; n],
            up_since: vec![Some(0); n],
            presence: vec![Presence::Up; n],
            retired: Counters::default(),
            logged: LogOnce::default(),
            tick_pub,
            client_pub,
            published: None,
            last_tick: ticks.checked_sub(1),
            inbox,
            central: dist.plan.evaluator(),
            model: dist.plan.cost_model(),
            // Its own stream, so that --disturb does not change the random initial state.
            rng: StdRng::seed_from_u64(seed ^ 0x5eed_d157_0b5e_u64),
        }
    }

    pub fn domain(&self) -> &Domain {
        &self.dist.plan.domain
    }

    pub fn cost_model(&self) -> CostModel {
        self.model
    }

    pub async fn publish(&mut self, tick: u64, body: Body) {
        let what = body.kind();
        let bytes = wire::encode(&Envelope {
            protocol: PROTOCOL,
            tag: self.tag,
            tick,
            sender: Peer::World,
            body,
        });
        let len = bytes.len() as u64;
        tracing::trace!(target: uplan_agent::run::TIMELINE, tick, "publishing {what}");
        match self.tick_pub.put(bytes).await {
            Ok(()) => self.counters.sent(Sent::Other, len),
            Err(e) => tracing::warn!("publishing tick {tick}: {e}"),
        }
    }

    /// Run tick `t`. `None` when interrupted by `shutdown`.
    pub async fn tick(
        &mut self,
        t: u64,
        events: &mut mpsc::UnboundedReceiver<Event>,
        shutdown: &mut watch::Receiver<Option<i32>>,
        agents: &mut Agents,
    ) -> Result<Option<TickReport>, String> {
        let n = self.dist.parts.len();
        self.drain(t, events);
        let (goal_changed, observed) = self.apply_client_changes();
        let query = Query {
            state: self.state.clone(),
            goal: self.goal.clone(),
        };
        let central = self.central.evaluate(&query);
        let excused: Vec<bool> = (0..n)
            .map(|a| self.presence[a].excused(t, self.up_since[a]))
            .collect();
        let start = Instant::now();
        let hard_end = tokio::time::Instant::from_std(start + Duration::from_millis(self.tick_ms));
        self.publish(
            t,
            Body::Tick {
                deadline_ms: self.deadline_ms as u32,
                state: self.state.clone(),
                goal: self.goal.clone(),
            },
        )
        .await;
        self.published = Some(t);
        let mut got: Vec<Option<Received>> = vec![None; n];
        let mut poll = tokio::time::interval(Duration::from_millis(50));
        poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        // Excused agents may still decide (a restarted one that was quick), but the tick
        // does not wait for them.
        while (0..n).any(|a| got[a].is_none() && !excused[a]) {
            tokio::select! {
                ev = events.recv() => match ev {
                    Some(ev) => self.on_event(t, ev, start, &mut got),
                    None => return Err("the event channel closed".into()),
                },
                _ = tokio::time::sleep_until(hard_end) => break,
                _ = shutdown.changed() => return Ok(None),
                _ = poll.tick() => report_exits(agents, t),
            }
        }
        let latency_us = got
            .iter()
            .map(|r| r.as_ref().map(|r| r.arrival_us))
            .collect::<Option<Vec<u64>>>()
            .map(|v| v.into_iter().max().unwrap_or(0));

        let decisions: Vec<Option<&Decision>> = got
            .iter()
            .map(|r| r.as_ref().map(|r| &r.decision))
            .collect();
        let (executed, unsafe_ops) = check(self.domain(), &self.state, &decisions);
        let coordinated = decisions
            .iter()
            .all(|d| d.is_some_and(|d| d.mode == Mode::Coordinated && d.stale_children.is_empty()));
        let root = decisions[self.dist.root];
        let cost = root
            .filter(|_| coordinated)
            .and_then(|d| d.cost)
            .map(|c| self.model.split(c).0);
        let plan = coordinated.then(|| {
            let mut levels = vec![Vec::new(); self.dist.plan.levels() as usize];
            for d in decisions.iter().flatten() {
                for &(l, o) in &d.actions {
                    levels[l as usize].push(o as usize);
                }
            }
            for l in &mut levels {
                l.sort_unstable();
                l.dedup();
            }
            levels
        });
        let state_before = self.state.clone();
        apply(
            &self.dist.plan.domain,
            &mut self.state,
            executed.iter().copied(),
        );
        let mut disturbed = Vec::new();
        if self.disturb > 0.0 {
            for v in 0..self.state.len() {
                if self.rng.gen_bool(self.disturb) {
                    let k = self.dist.plan.domain.variables[v].values.len();
                    let x = self.rng.gen_range(0..k) as u16;
                    if x != self.state[v] {
                        self.state[v] = x;
                        disturbed.push((v, x));
                    }
                }
            }
        }
        // Keep a fixed rate: the next tick starts one period after this one did. Events
        // are still taken in meanwhile, so that an agent whose token comes back now counts
        // as back in this tick; a decision arriving now comes after the world has acted,
        // and is stale.
        let mut late: Vec<Option<Received>> = vec![None; n];
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(hard_end) => break,
                _ = shutdown.changed() => break,
                ev = events.recv() => match ev {
                    Some(ev @ Event::Decision(_)) => self.on_event(t + 1, ev, start, &mut late),
                    Some(ev) => self.on_event(t, ev, start, &mut late),
                    None => break,
                },
            }
        }
        // Listed, not yet taken: that is for the record's writer, once the tick is in.
        let client_rejected = self.inbox.rejected().to_vec();
        Ok(Some(TickReport {
            tick: t,
            state: state_before,
            decisions: got,
            excused,
            executed,
            unsafe_ops,
            coordinated,
            cost,
            plan,
            central,
            disturbed,
            latency_us,
            goal: query.goal,
            goal_changed,
            observed,
            client_rejected,
        }))
    }

    /// Apply the clients' changes that arrived since the last tick, in order: the last
    /// goal wins; observations overwrite the state. Returns whether the goal was set, and
    /// the observed values (the last of each variable).
    fn apply_client_changes(&mut self) -> (bool, Vec<(VarId, u16)>) {
        let mut goal_changed = false;
        let mut observed: Vec<(VarId, u16)> = Vec::new();
        for change in self.inbox.start_tick() {
            match change {
                Change::Goal(g) => {
                    self.goal = g;
                    goal_changed = true;
                }
                Change::Observation(values) => {
                    for (v, x) in values {
                        self.state[v] = x;
                        observed.retain(|&(w, _)| w != v);
                        observed.push((v, x));
                    }
                }
            }
        }
        observed.sort_unstable();
        (goal_changed, observed)
    }

    /// A client's change: checked now, applied at the start of the next tick — or
    /// refused, when no tick will come to apply it.
    pub fn on_client(&mut self, r: Request) {
        let from = self.published.map_or(0, |t| t + 1);
        let answer = self
            .inbox
            .receive(&self.dist.plan.domain, &r, from, self.last_tick);
        self.inbox.answer(r, answer);
    }

    /// Refuse every change still on its way (the run's loop has ended after recording
    /// tick `last`), so that none goes unanswered.
    pub fn refuse_late_changes(
        &mut self,
        last: Option<u64>,
        events: &mut mpsc::UnboundedReceiver<Event>,
    ) {
        self.inbox.end(last);
        while let Ok(ev) = events.try_recv() {
            if let Event::Client(r) = ev {
                self.on_client(r);
            }
        }
    }

    /// Publish a tick's record to the clients.
    pub async fn publish_record(&self, record: String) {
        if let Err(e) = self.client_pub.put(record).await {
            tracing::warn!("publishing a record to the clients: {e}");
        }
    }

    fn on_event(&mut self, t: u64, ev: Event, start: Instant, got: &mut [Option<Received>]) {
        match ev {
            Event::Decision(bytes) => {
                self.on_decision(t, &bytes, start, got);
                self.logged.check(&self.counters, |why| {
                    tracing::warn!(
                        "dropped a {} message on the decision key (tick {t}); further ones \
                         are only counted",
                        why.name()
                    )
                });
            }
            Event::Client(r) => self.on_client(r),
            Event::Alive(a, up) => {
                if a < self.alive.len() && self.alive[a] != up {
                    self.alive[a] = up;
                    self.up_since[a] = up.then_some(t);
                    let name = uplan_agent::faults::show(&self.dist.parts[a].name);
                    let what = if up { "joined" } else { "left the run" };
                    crate::sink::eprintln(format_args!(
                        "uplan: launch: agent '{name}' {what} (tick {t})"
                    ));
                }
            }
        }
    }

    /// Take in whatever arrived between ticks: late decisions (stale now) and
    /// liveliness changes, which decide who is expected in tick `t`.
    fn drain(&mut self, t: u64, events: &mut mpsc::UnboundedReceiver<Event>) {
        let mut none: Vec<Option<Received>> = vec![None; self.alive.len()];
        while let Ok(ev) = events.try_recv() {
            self.on_event(t, ev, Instant::now(), &mut none);
        }
    }

    /// Agent `a`'s process was killed: it is down, and its token is as good as gone.
    pub fn killed(&mut self, a: usize) {
        self.presence[a] = Presence::Down;
        self.alive[a] = false;
        self.up_since[a] = None;
    }

    /// Agent `a` was started again at tick `t`: the old process's counters are kept,
    /// and the new one is expected once its token is up.
    pub fn restarted(&mut self, a: usize, t: u64) {
        self.killed(a);
        if let Some((c, bytes)) = self.reported[a].take() {
            self.retired.add(&c);
            self.retired.sent(Sent::Decision, bytes);
        }
        self.presence[a] = Presence::Rejoining { since: t };
    }

    pub fn stopped(&mut self, a: usize) {
        self.presence[a] = Presence::Down;
    }

    /// Agent `a` was continued at tick `t`. If its link outlived the stop it is back at
    /// once; if not, once it has reconnected — either way not before the next tick.
    pub fn resumed(&mut self, a: usize, t: u64) {
        self.presence[a] = Presence::Rejoining { since: t };
    }

    /// The router was restarted at tick `t`: every agent has to reconnect.
    pub fn router_restarted(&mut self, t: u64) {
        for a in 0..self.alive.len() {
            self.alive[a] = false;
            self.up_since[a] = None;
            if self.presence[a] == Presence::Up {
                self.presence[a] = Presence::Rejoining { since: t };
            }
        }
    }

    fn on_decision(&mut self, t: u64, bytes: &[u8], start: Instant, got: &mut [Option<Received>]) {
        let e = match wire::decode(bytes, self.tag) {
            Ok(e) => e,
            Err(why) => return self.counters.count(why),
        };
        let (Body::Decision(d), Peer::Agent(a)) = (e.body, e.sender) else {
            return self.counters.count(Reject::Foreign);
        };
        let a = a as usize;
        if a >= got.len() || e.tick > t {
            return self.counters.count(Reject::Foreign);
        }
        if e.tick < t || got[a].is_some() {
            return self.counters.count(Reject::Stale);
        }
        if !well_formed(&d, a, self.dist) {
            return self.counters.count(Reject::Malformed);
        }
        self.reported[a] = Some((d.counters, bytes.len() as u64));
        got[a] = Some(Received {
            decision: *d,
            arrival_us: start.elapsed().as_micros() as u64,
        });
    }

    /// Messages and bytes sent, and drops, by everyone: the world's own, plus each agent's
    /// last report and the decision message that carried it.
    pub fn totals(&self) -> Counters {
        let mut c = self.counters;
        c.add(&self.retired);
        for (r, bytes) in self.reported.iter().flatten() {
            c.add(r);
            c.sent(Sent::Decision, *bytes);
        }
        c
    }
}

/// Does agent `a`'s decision `d` name only what exists: operators, levels, and — among the
/// children it stood in for — its own children in the agent tree? The record names them,
/// so nothing else may get that far.
fn well_formed(d: &Decision, a: usize, dist: &Distribution) -> bool {
    let ops = dist.plan.domain.operators.len();
    let levels = dist.plan.levels();
    d.ops.iter().all(|&o| (o as usize) < ops)
        && d.actions
            .iter()
            .all(|&(l, o)| l < levels && (o as usize) < ops)
        && d.stale_children
            .iter()
            .all(|&c| dist.parts[a].children.contains(&(c as usize)))
}

/// Say once on stderr when an agent process ends during the run; the run goes on.
pub fn report_exits(agents: &mut Agents, t: u64) {
    for (i, name, status) in agents.newly_exited() {
        crate::sink::eprintln(format_args!(
            "uplan: launch: agent '{}' exited ({status}) during tick {t}: {}",
            uplan_agent::faults::show(&name),
            agents.last_words(i)
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uplan_compiler::parse::parse_domain;

    fn decision(mode: Mode, ops: &[usize]) -> Decision {
        Decision {
            mode,
            ops: ops.iter().map(|&o| o as u32).collect(),
            actions: Vec::new(),
            entry: None,
            cost: None,
            latency_us: 0,
            stale_children: Vec::new(),
            counters: Counters::default(),
        }
    }

    /// A decision names operators, levels and children that the run's record then names
    /// by index: anything out of range is refused, not written.
    #[test]
    fn a_decision_naming_what_does_not_exist_is_malformed() {
        use uplan_compiler::compile::CompileOptions;
        use uplan_compiler::domain::Semantics;
        let path = format!("{}/../domains/workshop2.dom", env!("CARGO_MANIFEST_DIR"));
        let d = parse_domain(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
        let opts = CompileOptions {
            tries: 1,
            ..Default::default()
        };
        let dist = Distribution::compile(d, 2, Semantics::Forall, &opts).unwrap();
        let root = dist.root;
        let child = dist.parts[root].children[0];
        let ops = dist.plan.domain.operators.len();
        let ok = decision(Mode::Coordinated, &[0]);
        assert!(well_formed(&ok, root, &dist));
        let with = |f: &dyn Fn(&mut Decision)| {
            let mut d = ok.clone();
            f(&mut d);
            d
        };
        let stood_in = with(&|d| d.stale_children = vec![child as u32]);
        assert!(well_formed(&stood_in, root, &dist));
        // Not a child of the root's child, nor an agent at all.
        assert!(!well_formed(&stood_in, child, &dist));
        let no_agent = with(&|d| d.stale_children = vec![99]);
        assert!(!well_formed(&no_agent, root, &dist));
        let no_op = with(&|d| d.ops = vec![ops as u32]);
        assert!(!well_formed(&no_op, root, &dist));
        let no_level = with(&|d| d.actions = vec![(2, 0)]);
        assert!(!well_formed(&no_level, root, &dist));
        assert!(well_formed(
            &with(&|d| d.actions = vec![(1, 0)]),
            root,
            &dist
        ));
    }

    #[test]
    fn unsafe_operators_are_caught() {
        let path = format!("{}/../domains/rovers.dom", env!("CARGO_MANIFEST_DIR"));
        let d = parse_domain(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
        let op = |n: &str| d.op_by_name(n).unwrap();
        let r1 = d.agents.iter().position(|a| a == "r1").unwrap();
        let r2 = d.agents.iter().position(|a| a == "r2").unwrap();
        // pos-r1=base sample-r1=f sent-r1=f pos-r2=base sample-r2=f sent-r2=f channel=free
        let q = Query::parse(
            &d,
            "pos-r1=base,sample-r1=f,sent-r1=f,pos-r2=base,sample-r2=f,sent-r2=f,channel=free",
            "",
        )
        .unwrap();
        let mut ds = vec![None, None];
        let d1 = decision(
            Mode::Coordinated,
            &[op("drive[r1,base,ridge]"), op("acquire-channel[r1]")],
        );
        let d2 = decision(
            Mode::Coordinated,
            &[op("acquire-channel[r2]"), op("sample[r2]")],
        );
        ds[r1] = Some(&d1);
        ds[r2] = Some(&d2);
        let (ok, bad) = check(&d, &q.state, &ds);
        assert_eq!(
            ok,
            vec![op("drive[r1,base,ridge]"), op("acquire-channel[r1]")]
        );
        let whys: Vec<&str> = bad.iter().map(|u| u.why).collect();
        assert_eq!(
            whys,
            vec![
                "interferes with another operator of this tick",
                "precondition false in the true state"
            ]
        );
        // Shared operators need a coordinated decision; another agent's operator never runs.
        let f1 = decision(
            Mode::Fallback,
            &[op("acquire-channel[r1]"), op("drive[r1,base,ridge]")],
        );
        let f2 = decision(Mode::Coordinated, &[op("drive[r1,base,ridge]")]);
        ds[r1] = Some(&f1);
        ds[r2] = Some(&f2);
        let (ok, bad) = check(&d, &q.state, &ds);
        assert_eq!(ok, vec![op("drive[r1,base,ridge]")]);
        assert_eq!(bad[0].why, "shared operator outside a coordinated decision");
        assert_eq!(bad[1].why, "not the agent's own operator");
    }
}
