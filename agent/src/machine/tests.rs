//! The state machines of all agents of a distribution, wired together in memory.

use super::*;
use crate::wire::{Tag, PROTOCOL};
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::Semantics;
use uplan_compiler::parse::parse_domain;
use uplan_compiler::query::{Answer, Query};

fn dist(name: &str, levels: u32) -> Distribution {
    let path = format!("{}/../domains/{name}", env!("CARGO_MANIFEST_DIR"));
    let d = parse_domain(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
    let opts = CompileOptions {
        tries: 1,
        ..Default::default()
    };
    Distribution::compile(d, levels, Semantics::Forall, &opts).unwrap()
}

fn env(tick: u64, sender: Peer, body: Body) -> Envelope {
    Envelope {
        protocol: PROTOCOL,
        tag: Tag::new("r", "f"),
        tick,
        sender,
        body,
    }
}

fn tick_msg(tick: u64, q: &Query) -> Envelope {
    env(
        tick,
        Peer::World,
        Body::Tick {
            deadline_ms: 50,
            state: q.state.clone(),
            goal: q.goal.clone(),
        },
    )
}

/// Deliver everything until quiet, dropping messages that `drop` selects. Returns the
/// decisions by agent.
fn run_tick(
    agents: &mut [Agent],
    tick: u64,
    q: &Query,
    now: Instant,
    drop: impl Fn(usize, &Out) -> bool,
) -> Vec<Option<Decision>> {
    let mut queue: Vec<(usize, Out)> = Vec::new();
    for (i, a) in agents.iter_mut().enumerate() {
        queue.extend(
            a.handle(tick_msg(tick, q), Channel::Tick, now)
                .into_iter()
                .map(|o| (i, o)),
        );
    }
    let mut decisions = vec![None; agents.len()];
    while let Some((from, out)) = queue.pop() {
        if drop(from, &out) {
            continue;
        }
        let sender = Peer::Agent(from as u32);
        let (to, msg, ch) = match out {
            Out::Table { to, tick, costs } => {
                (to, env(tick, sender, Body::Table { costs }), Channel::Table)
            }
            Out::Choice { to, tick, entry } => (
                to,
                env(tick, sender, Body::Choice { entry }),
                Channel::Choice,
            ),
            Out::Decision { decision, .. } => {
                decisions[from] = Some(*decision);
                continue;
            }
            Out::Exit => unreachable!(),
        };
        queue.extend(agents[to].handle(msg, ch, now).into_iter().map(|o| (to, o)));
    }
    decisions
}

fn queries(d: &Distribution) -> Vec<Query> {
    let dom = &d.plan.domain;
    let mut out = Vec::new();
    // A deterministic sweep of states and goals, small but varied.
    for s in 0..12u16 {
        let state: Vec<u16> = dom
            .variables
            .iter()
            .enumerate()
            .map(|(v, x)| ((s as usize * 7 + v * 3) % x.values.len()) as u16)
            .collect();
        let goal: Vec<Option<u16>> = dom
            .variables
            .iter()
            .enumerate()
            .map(|(v, x)| {
                (v + s as usize)
                    .is_multiple_of(3)
                    .then(|| ((s as usize + v) % x.values.len()) as u16)
            })
            .collect();
        out.push(Query { state, goal });
    }
    out
}

#[test]
fn coordinated_ticks_match_the_centralized_evaluation() {
    for (name, n) in [
        ("rovers.dom", 3),
        ("workshop2.dom", 3),
        ("satellites.dom", 2),
    ] {
        let d = dist(name, n);
        let mut agents: Vec<Agent> = d.parts.iter().map(Agent::new).collect();
        let mut central = d.plan.evaluator();
        let t0 = Instant::now();
        for (tick, q) in queries(&d).iter().enumerate() {
            let decisions = run_tick(&mut agents, tick as u64, q, t0, |_, _| false);
            for dec in &decisions {
                assert_eq!(dec.as_ref().unwrap().mode, Mode::Coordinated, "{name}");
            }
            let root = decisions[d.root].as_ref().unwrap();
            match central.evaluate(q) {
                Answer::Plan(p) => assert_eq!(root.cost, Some(p.combined), "{name} {q:?}"),
                Answer::Unreachable => assert_eq!(root.cost, None, "{name} {q:?}"),
            }
            // The executed operators are each agent's own.
            for (a, dec) in decisions.iter().enumerate() {
                for &o in &dec.as_ref().unwrap().ops {
                    assert_eq!(d.plan.domain.operators[o as usize].agent, Some(a));
                }
            }
        }
        assert_eq!(
            agents
                .iter()
                .map(|a| a.counters)
                .fold(Counters::default(), |mut x, c| {
                    x.add(&c);
                    x
                }),
            Counters::default()
        );
    }
}

#[test]
fn a_lost_choice_means_fallback_with_private_applicable_operators_only() {
    let d = dist("rovers.dom", 3);
    let dom = &d.plan.domain;
    let mut agents: Vec<Agent> = d.parts.iter().map(Agent::new).collect();
    let t0 = Instant::now();
    let qs = queries(&d);
    // One good tick, so the children know a last entry.
    run_tick(&mut agents, 0, &qs[0], t0, |_, _| false);
    for (tick, q) in qs.iter().enumerate().skip(1) {
        let now = t0 + Duration::from_secs(tick as u64);
        let decisions = run_tick(&mut agents, tick as u64, q, now, |_, o| {
            matches!(o, Out::Choice { .. })
        });
        for (a, agent) in agents.iter_mut().enumerate() {
            if a == d.root {
                assert_eq!(decisions[a].as_ref().unwrap().mode, Mode::Coordinated);
                continue;
            }
            assert!(decisions[a].is_none(), "decided without a choice");
            assert!(
                agent
                    .on_deadline(now + Duration::from_millis(10))
                    .is_empty(),
                "before the deadline"
            );
            let out = agent.on_deadline(now + Duration::from_millis(50));
            let [Out::Decision { decision, .. }] = out.as_slice() else {
                panic!("{out:?}")
            };
            assert_eq!(decision.mode, Mode::Fallback);
            let mut seen: Vec<usize> = Vec::new();
            for &o in &decision.ops {
                let o = o as usize;
                assert!(dom.is_private(o), "{} is shared", dom.operators[o].name);
                assert!(dom.operators[o].applicable(&q.state));
                assert!(seen
                    .iter()
                    .all(|&k| !dom.operators[o].interferes(&dom.operators[k])));
                seen.push(o);
            }
            // Decided once: the timer does nothing more.
            assert!(agent.on_deadline(now + Duration::from_secs(1)).is_empty());
        }
    }
}

#[test]
fn a_dead_child_does_not_hold_up_its_parent() {
    let d = dist("satellites.dom", 2);
    let mut agents: Vec<Agent> = d.parts.iter().map(Agent::new).collect();
    let t0 = Instant::now();
    let qs = queries(&d);
    run_tick(&mut agents, 0, &qs[0], t0, |_, _| false);
    let root = d.root;
    let child = d.parts[root].children[0];
    agents[root].child_liveliness(child, false, t0);
    // The dead child's table is lost; the root decides anyway, standing in its old table.
    let from_child = |from: usize, o: &Out| from == child && matches!(o, Out::Table { .. });
    let decisions = run_tick(&mut agents, 1, &qs[1], t0, from_child);
    let r = decisions[root].as_ref().unwrap();
    assert_eq!(r.mode, Mode::Coordinated);
    assert_eq!(r.stale_children, vec![child as u32]);
    // A live child that stays silent holds its parent up to the deadline, then the
    // parent falls back.
    agents[root].child_liveliness(child, true, t0);
    let decisions = run_tick(&mut agents, 2, &qs[2], t0, from_child);
    assert!(decisions[root].is_none());
    assert!(agents[root]
        .on_deadline(t0 + Duration::from_millis(49))
        .is_empty());
    let out = agents[root].on_deadline(t0 + Duration::from_millis(50));
    let [Out::Decision { decision, .. }] = out.as_slice() else {
        panic!("{out:?}")
    };
    assert_eq!(decision.mode, Mode::Fallback);
}

#[test]
fn a_choice_after_the_deadline_comes_too_late() {
    let d = dist("rovers.dom", 3);
    let leaf = d.parts.iter().position(|p| p.parent.is_some()).unwrap();
    let parent = d.parts[leaf].parent.unwrap();
    let mut a = Agent::new(&d.parts[leaf]);
    let t0 = Instant::now();
    a.handle(tick_msg(0, &queries(&d)[0]), Channel::Tick, t0);
    let choice = env(
        0,
        Peer::Agent(parent as u32),
        Body::Choice { entry: Some(0) },
    );
    // The timer has not fired yet, but the deadline (50 ms) is past: fallback, not a late
    // coordinated decision; the choice itself is then stale.
    let out = a.handle(choice, Channel::Choice, t0 + Duration::from_millis(51));
    let [Out::Decision { decision, .. }] = out.as_slice() else {
        panic!("{out:?}")
    };
    assert_eq!(decision.mode, Mode::Fallback);
    assert_eq!(a.counters.stale, 1);
}

#[test]
fn hostile_and_stale_messages_are_counted_not_trusted() {
    let d = dist("workshop2.dom", 2);
    let root = d.root;
    let leaf = d.parts.iter().position(|p| p.parent.is_some()).unwrap();
    let mut a = Agent::new(&d.parts[leaf]);
    let q = &queries(&d)[0];
    let t0 = Instant::now();
    let out = a.handle(tick_msg(5, q), Channel::Tick, t0);
    assert!(
        matches!(out.as_slice(), [Out::Table { tick: 5, .. }]),
        "{out:?}"
    );
    // The same tick again, an older one: stale.
    assert!(a.handle(tick_msg(5, q), Channel::Tick, t0).is_empty());
    assert!(a.handle(tick_msg(4, q), Channel::Tick, t0).is_empty());
    assert_eq!(a.counters.stale, 2);
    // A tick from an agent, a choice from a non-parent, a table on the choice channel.
    let fake_world = env(6, Peer::Agent(root as u32), Body::Stop);
    assert!(a.handle(fake_world, Channel::Tick, t0).is_empty());
    let not_parent = env(5, Peer::Agent(leaf as u32), Body::Choice { entry: Some(0) });
    assert!(a.handle(not_parent, Channel::Choice, t0).is_empty());
    let wrong_channel = env(5, Peer::Agent(root as u32), Body::Table { costs: vec![1] });
    assert!(a.handle(wrong_channel, Channel::Choice, t0).is_empty());
    assert_eq!(a.counters.foreign, 3);
    // Out-of-range content: malformed.
    let bad_entry = env(
        5,
        Peer::Agent(root as u32),
        Body::Choice {
            entry: Some(u32::MAX),
        },
    );
    assert!(a.handle(bad_entry, Channel::Choice, t0).is_empty());
    let mut bad_state = tick_msg(6, q);
    if let Body::Tick { state, .. } = &mut bad_state.body {
        state[0] = u16::MAX;
    }
    assert!(a.handle(bad_state, Channel::Tick, t0).is_empty());
    assert_eq!(a.counters.malformed, 2);
    // The real choice still works, once.
    let ok = env(5, Peer::Agent(root as u32), Body::Choice { entry: Some(0) });
    let out = a.handle(ok.clone(), Channel::Choice, t0);
    assert!(
        matches!(out.last(), Some(Out::Decision { tick: 5, .. })),
        "{out:?}"
    );
    assert!(a.handle(ok, Channel::Choice, t0).is_empty());
    assert_eq!(a.counters.stale, 3);
    // A choice for the next tick arriving before its tick is kept, then used.
    let early = env(7, Peer::Agent(root as u32), Body::Choice { entry: Some(0) });
    assert!(a.handle(early, Channel::Choice, t0).is_empty());
    let out = a.handle(tick_msg(7, q), Channel::Tick, t0);
    assert!(
        matches!(out.last(), Some(Out::Decision { tick: 7, .. })),
        "{out:?}"
    );
    // Far-future ticks are not kept.
    let future = env(
        100,
        Peer::Agent(root as u32),
        Body::Choice { entry: Some(0) },
    );
    assert!(a.handle(future, Channel::Choice, t0).is_empty());
    assert_eq!(a.counters.foreign, 4);
}

#[test]
fn a_forged_far_future_tick_is_refused_once_the_period_is_known() {
    let d = dist("workshop2.dom", 2);
    let leaf = d.parts.iter().position(|p| p.parent.is_some()).unwrap();
    let mut a = Agent::new(&d.parts[leaf]).with_period(Duration::from_millis(100));
    let q = &queries(&d)[0];
    let t0 = Instant::now();
    assert!(!a.handle(tick_msg(5, q), Channel::Tick, t0).is_empty());
    // Ten milliseconds later the world cannot be at tick 1000, nor at 8.
    let ms = |m: u64| t0 + Duration::from_millis(m);
    assert!(a
        .handle(tick_msg(1000, q), Channel::Tick, ms(10))
        .is_empty());
    assert!(a.handle(tick_msg(8, q), Channel::Tick, ms(10)).is_empty());
    assert_eq!(a.counters.foreign, 2);
    assert_eq!(a.current_tick(), Some(5));
    // The honest next tick, and a jump after a long stall (a stop, a lost link), pass.
    assert!(!a.handle(tick_msg(6, q), Channel::Tick, ms(100)).is_empty());
    assert!(!a
        .handle(tick_msg(50, q), Channel::Tick, ms(4500))
        .is_empty());
    assert_eq!(a.current_tick(), Some(50));
    // After a stall an old tick comes in late; the next honest one is far ahead of it.
    assert!(!a
        .handle(tick_msg(51, q), Channel::Tick, ms(9000))
        .is_empty());
    assert!(!a
        .handle(tick_msg(94, q), Channel::Tick, ms(9050))
        .is_empty());
}

/// A leaf agent of `d` that knows the world ticks every 100 ms, a query for its ticks,
/// and the instant `m` ms after the start.
fn leaf_of_100ms_ticks(d: &Distribution) -> (Agent<'_>, Query, impl Fn(u64) -> Instant) {
    let leaf = d.parts.iter().position(|p| p.parent.is_some()).unwrap();
    let a = Agent::new(&d.parts[leaf]).with_period(Duration::from_millis(100));
    let t0 = Instant::now();
    (a, queries(d)[0].clone(), move |m| {
        t0 + Duration::from_millis(m)
    })
}

/// An agent stopped from the run's start sees, when continued, a burst of buffered old
/// ticks and then the world's next ones: the first it accepts is late, so the world's next
/// tick, a little under a period after the burst, is ahead of what that late tick allows.
/// The freshest tick of the burst is the reference, and the next tick passes (it was
/// refused as foreign, and the agent missed its decision).
#[test]
fn after_a_burst_of_late_ticks_the_next_honest_tick_passes() {
    let d = dist("workshop2.dom", 2);
    let (mut a, q, ms) = leaf_of_100ms_ticks(&d);
    let q = &q;
    for (t, at) in [(2, 0), (3, 1), (4, 2), (5, 95), (6, 190)] {
        a.handle(tick_msg(t, q), Channel::Tick, ms(at));
        assert_eq!(a.current_tick(), Some(t));
    }
    assert_eq!(a.counters.foreign, 0);
    // And a forged tick far ahead of the freshest is still refused.
    assert!(a.handle(tick_msg(60, q), Channel::Tick, ms(200)).is_empty());
    assert_eq!(a.counters.foreign, 1);
    assert_eq!(a.current_tick(), Some(6));
}

/// A cut link to the world (the coordinator's token went and came back, as when the
/// agent's lease ran out while it was stopped) loses ticks, and a buffered old one may come
/// first: the next tick is far ahead of it, and honest. For two periods every tick is
/// taken; then the bound holds again, from the freshest.
#[test]
fn a_cut_link_to_the_world_takes_the_next_ticks_as_they_come() {
    let d = dist("workshop2.dom", 2);
    let (mut a, q, ms) = leaf_of_100ms_ticks(&d);
    let q = &q;
    a.world_link_changed(ms(0));
    for (t, at) in [(0, 0), (5, 95), (6, 195)] {
        a.handle(tick_msg(t, q), Channel::Tick, ms(at));
        assert_eq!(a.current_tick(), Some(t));
    }
    assert_eq!(a.counters.foreign, 0);
    // (Tick 6's deadline has passed: the handling decides it, then refuses tick 60.)
    a.handle(tick_msg(60, q), Channel::Tick, ms(250));
    assert_eq!(a.counters.foreign, 1);
    assert_eq!(a.current_tick(), Some(6));
    // Without the cut, tick 5 after the late tick 0 is refused (and confirmed later).
    let (mut b, _, _) = leaf_of_100ms_ticks(&d);
    for (t, at, now_at) in [(0, 0, 0), (5, 95, 0), (6, 195, 6)] {
        b.handle(tick_msg(t, q), Channel::Tick, ms(at));
        assert_eq!(b.current_tick(), Some(now_at), "after tick {t}");
    }
    assert_eq!(b.counters.foreign, 1);
}

/// A parent knows each child's table length from its part: a forged table of another
/// length is malformed even when it comes first, and the honest ones after it still count.
#[test]
fn a_table_of_the_wrong_length_is_malformed_even_first() {
    let d = dist("workshop2.dom", 2);
    let root = &d.parts[d.root];
    let (child, entries) = (root.children[0], root.child_entries[0] as usize);
    assert_eq!(entries, d.parts[child].entries());
    let q = &queries(&d)[0];
    let t0 = Instant::now();
    let table = |t, n| {
        let costs = vec![0; n];
        env(t, Peer::Agent(child as u32), Body::Table { costs })
    };
    let mut a = Agent::new(root);
    for t in 1..4 {
        a.handle(tick_msg(t, q), Channel::Tick, t0);
        assert!(a
            .handle(table(t, entries + 1), Channel::Table, t0)
            .is_empty());
        assert!(a.handle(table(t, 0), Channel::Table, t0).is_empty());
        assert_eq!(a.counters.malformed, 2 * t);
        a.handle(table(t, entries), Channel::Table, t0);
        assert_eq!(a.counters.malformed, 2 * t, "tick {t}: the honest table");
    }
}

/// A replayed `Stop` of an earlier tick would end every agent mid-run; only the world's
/// Stop — of the tick it was in, or the next — ends one. Before any tick, any Stop does.
#[test]
fn a_stop_older_than_the_current_tick_is_stale() {
    let d = dist("workshop2.dom", 2);
    let leaf = d.parts.iter().position(|p| p.parent.is_some()).unwrap();
    let mut a = Agent::new(&d.parts[leaf]);
    let q = &queries(&d)[0];
    let t0 = Instant::now();
    let stop = |t| env(t, Peer::World, Body::Stop);
    assert!(!a.handle(tick_msg(15, q), Channel::Tick, t0).is_empty());
    assert!(a.handle(stop(0), Channel::Tick, t0).is_empty());
    assert!(a.handle(stop(14), Channel::Tick, t0).is_empty());
    assert_eq!(a.counters.stale, 2);
    assert_eq!(a.handle(stop(15), Channel::Tick, t0), [Out::Exit]);
    assert_eq!(a.handle(stop(16), Channel::Tick, t0), [Out::Exit]);
    let mut fresh = Agent::new(&d.parts[leaf]);
    assert_eq!(fresh.handle(stop(0), Channel::Tick, t0), [Out::Exit]);
}

/// A gone child's older table stands in for it, though the state has moved on since.
/// Every operator's precondition is still checked against the current state, in its
/// owner's part, so nothing inapplicable is chosen — and the last check before acting
/// (`Counters::withheld`) has nothing to withhold.
#[test]
fn stand_in_tables_never_make_an_agent_act_on_a_false_precondition() {
    let mut withheld = 0;
    for (name, n) in [
        ("rovers.dom", 3),
        ("satellites.dom", 2),
        ("workshop2.dom", 3),
    ] {
        let d = dist(name, n);
        let dom = &d.plan.domain;
        let qs = queries(&d);
        for (i, old) in qs.iter().enumerate() {
            for new in qs.iter().skip(i + 1) {
                let mut agents: Vec<Agent> = d.parts.iter().map(Agent::new).collect();
                let t0 = Instant::now();
                run_tick(&mut agents, 0, old, t0, |_, _| false);
                let child = d.parts[d.root].children[0];
                agents[d.root].child_liveliness(child, false, t0);
                let gone = |from: usize, _: &Out| from == child;
                let decisions = run_tick(&mut agents, 1, new, t0, gone);
                for (a, dec) in decisions.iter().enumerate() {
                    let Some(dec) = dec else { continue };
                    for &o in &dec.ops {
                        assert!(
                            dom.operators[o as usize].applicable(&new.state),
                            "{name}: agent {a} executes {}",
                            dom.operators[o as usize].name
                        );
                    }
                }
                withheld += agents.iter().map(|a| a.counters.withheld).sum::<u64>();
            }
        }
    }
    assert_eq!(withheld, 0);
}

/// A decision's latency runs to when it is made, after its evaluation, not to when the
/// message that allowed it arrived: every message here arrives at the tick's instant, the
/// root decides with the clock 5 ms past it and reports 5 ms, its children decide on its
/// choice at 7 ms and report 7 ms. (It was the arrival time, so an agent that decides
/// on the tick itself — a lone one — always reported 0 µs.)
#[test]
fn decision_latency_runs_to_when_the_decision_is_made() {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::OnceLock;
    static T0: OnceLock<Instant> = OnceLock::new();
    static OFFSET_US: AtomicU64 = AtomicU64::new(0);
    fn clock() -> Instant {
        T0.get().copied().unwrap() + Duration::from_micros(OFFSET_US.load(Ordering::SeqCst))
    }
    let t0 = *T0.get_or_init(Instant::now);
    let d = dist("rovers.dom", 2);
    let mut agents: Vec<Agent> = d
        .parts
        .iter()
        .map(|p| Agent::new(p).with_clock(clock))
        .collect();
    let q = &queries(&d)[0];
    let leaves: Vec<usize> = (0..d.parts.len())
        .filter(|&i| d.parts[i].children.is_empty())
        .collect();
    assert!(!leaves.is_empty() && leaves.len() < d.parts.len());
    // The leaves send their tables on the tick; the root decides once every one is in.
    let mut tables = Vec::new();
    for &i in &leaves {
        for out in agents[i].handle(tick_msg(0, q), Channel::Tick, t0) {
            match out {
                Out::Table { to, tick, costs } => tables.push((i, to, tick, costs)),
                Out::Decision { .. } => panic!("a leaf decides on its parent's choice"),
                _ => {}
            }
        }
    }
    let root = d.root;
    assert!(agents[root]
        .handle(tick_msg(0, q), Channel::Tick, t0)
        .iter()
        .all(|o| !matches!(o, Out::Decision { .. })));
    OFFSET_US.store(5_000, Ordering::SeqCst);
    let mut root_latency = None;
    let mut choices = Vec::new();
    for (from, to, tick, costs) in tables {
        assert_eq!(to, root, "rovers' agent tree is one level deep");
        let msg = env(tick, Peer::Agent(from as u32), Body::Table { costs });
        for out in agents[root].handle(msg, Channel::Table, t0) {
            match out {
                Out::Decision { decision, .. } => root_latency = Some(decision.latency_us),
                Out::Choice { to, tick, entry } => choices.push((to, tick, entry)),
                _ => {}
            }
        }
    }
    assert_eq!(root_latency, Some(5_000));
    OFFSET_US.store(7_000, Ordering::SeqCst);
    for (to, tick, entry) in choices {
        let msg = env(tick, Peer::Agent(root as u32), Body::Choice { entry });
        let latency = agents[to]
            .handle(msg, Channel::Choice, t0)
            .into_iter()
            .find_map(|o| match o {
                Out::Decision { decision, .. } => Some(decision.latency_us),
                _ => None,
            });
        assert_eq!(latency, Some(7_000));
    }
}
