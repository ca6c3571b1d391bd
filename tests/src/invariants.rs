//! The promises of a distributed run, checked from its record alone (`world.jsonl`,
//! `decisions.jsonl`, `summary.json`) against the domain — not by trusting the
//! coordinator's own verdicts, which are checked against these too.
//!
//! - **Complete:** every tick is in `world.jsonl` once, in order, and every agent has
//!   exactly one line per tick in `decisions.jsonl`.
//! - **No deadline misses:** every agent decided every tick — coordinated or fallback —
//!   unless an injected fault kept it from deciding (`down`), and then only an agent
//!   that the scenario's faults name, from the tick they strike it.
//! - **Safe:** every executed operator is its agent's own, applicable in the true state
//!   before the tick, none interferes with another of the same tick, and a shared one
//!   comes from a coordinated decision of that tick. The world's next state is exactly
//!   the executed operators' effects plus the recorded disturbances.
//! - **Free when nothing fails:** before the first fault, every tick is coordinated,
//!   costs what the centralized evaluation does, and executes its joint plan's first
//!   level whole.
//! - **Recovers:** within 2 ticks after every heal point, a tick is fully coordinated.

use serde_json::Value;
use std::collections::HashSet;
use uplan_compiler::domain::Domain;

/// What a scenario allows and promises.
pub struct Expect<'a> {
    pub ticks: u64,
    /// Agents that may be `down`, each from a tick on.
    pub may_be_down: Vec<(&'a str, u64)>,
    /// Ticks before this one had no fault.
    pub clean_until: u64,
    /// Ticks at which every fault has ended; each must be followed, within 2 ticks, by a
    /// coordinated tick.
    pub heal: Vec<u64>,
}

/// The numbers of one run, from its decisions.
#[derive(Clone, Debug, Default)]
pub struct Row {
    pub ticks: u64,
    pub agent_ticks: u64,
    pub coordinated: u64,
    pub fallback: u64,
    pub down: u64,
    pub missing: u64,
    pub unsafe_actions: u64,
    pub coordinated_ticks: u64,
    /// Ticks to recover after each heal point.
    pub recovery: Vec<u64>,
    /// Every decision's latency (receipt of the tick to decision), sorted, µs.
    pub latencies_us: Vec<u64>,
}

/// The median of sorted values.
pub fn p50(sorted: &[u64]) -> u64 {
    sorted
        .get(sorted.len().saturating_sub(1) / 2)
        .copied()
        .unwrap_or(0)
}

fn state(d: &Domain, v: &Value) -> Vec<u16> {
    d.variables
        .iter()
        .map(|var| {
            let x = v[&var.name]
                .as_str()
                .unwrap_or_else(|| panic!("{} in {v}", var.name));
            var.values.iter().position(|c| c == x).unwrap() as u16
        })
        .collect()
}

fn ops(d: &Domain, v: &Value) -> Vec<usize> {
    v.as_array()
        .unwrap_or_else(|| panic!("an operator list: {v}"))
        .iter()
        .map(|o| d.op_by_name(o.as_str().unwrap()).unwrap())
        .collect()
}

/// Check every invariant; panics with the first broken one.
pub fn check(d: &Domain, world: &[Value], decisions: &[Value], summary: &Value, e: &Expect) -> Row {
    let n = d.agents.len() as u64;
    assert_eq!(world.len() as u64, e.ticks, "world.jsonl has every tick");
    for (t, w) in world.iter().enumerate() {
        assert_eq!(w["tick"], t as u64, "world.jsonl in order");
    }
    assert_eq!(
        decisions.len() as u64,
        e.ticks * n,
        "one decision line per agent per tick"
    );
    let mut seen = HashSet::new();
    let mut row = Row {
        ticks: e.ticks,
        agent_ticks: e.ticks * n,
        ..Row::default()
    };
    let mut latencies = Vec::new();
    // by_tick[t][a]: agent a's line of tick t.
    let mut by_tick: Vec<Vec<Option<&Value>>> = vec![vec![None; n as usize]; e.ticks as usize];
    for x in decisions {
        let t = x["tick"].as_u64().unwrap();
        let name = x["agent"].as_str().unwrap();
        let a = d.agents.iter().position(|g| g == name).unwrap();
        assert!(seen.insert((t, a)), "two lines for {name} in tick {t}");
        by_tick[t as usize][a] = Some(x);
        match x["mode"].as_str().unwrap() {
            "coordinated" => row.coordinated += 1,
            "fallback" => row.fallback += 1,
            "down" => {
                row.down += 1;
                assert!(
                    e.may_be_down
                        .iter()
                        .any(|&(g, from)| g == name && t >= from),
                    "{name} down in tick {t}, but no fault of this scenario strikes it then"
                );
            }
            "missing" => panic!("deadline miss: {name} decided nothing in tick {t}: {x}"),
            m => panic!("unknown mode {m}"),
        }
        latencies.extend(x["latency_us"].as_u64());
    }
    latencies.sort_unstable();
    row.latencies_us = latencies;

    for (t, w) in world.iter().enumerate() {
        let s = state(d, &w["state"]);
        let done = ops(d, &w["executed"]);
        assert_eq!(w["unsafe"], Value::Array(vec![]), "tick {t}: {w}");
        for (i, &o) in done.iter().enumerate() {
            let op = &d.operators[o];
            let owner = op.agent.expect("an owned operator");
            let line = by_tick[t][owner].unwrap();
            assert!(
                ops(d, &line["ops"]).contains(&o),
                "tick {t}: {} executed but {} did not decide it",
                op.name,
                d.agents[owner]
            );
            assert!(op.applicable(&s), "tick {t}: {} is not applicable", op.name);
            for &k in &done[..i] {
                assert!(
                    !op.interferes(&d.operators[k]),
                    "tick {t}: {} and {} interfere",
                    op.name,
                    d.operators[k].name
                );
            }
            if !d.is_private(o) {
                assert_eq!(
                    line["mode"], "coordinated",
                    "tick {t}: shared {} outside a coordinated decision",
                    op.name
                );
            }
        }
        if let Some(next) = world.get(t + 1) {
            let mut s = s;
            for &o in &done {
                for a in &d.operators[o].post {
                    s[a.var] = a.value;
                }
            }
            for (var, x) in w["disturbed"].as_object().unwrap() {
                let v = d.var_by_name(var).unwrap();
                s[v] = d.variables[v].values.iter().position(|c| c == x).unwrap() as u16;
            }
            assert_eq!(
                s,
                state(d, &next["state"]),
                "tick {t} -> {}: the world moved by itself",
                t + 1
            );
        }
        if w["coordinated"] == true {
            row.coordinated_ticks += 1;
        }
        if (t as u64) < e.clean_until {
            assert_eq!(w["coordinated"], true, "tick {t} before any fault: {w}");
            assert_eq!(
                w["cost"], w["centralized_cost"],
                "tick {t} before any fault: {w}"
            );
            // What was executed is the joint plan's first level, every operator of it:
            // each by its own agent, none left to an agent that never heard of it.
            if let Some(first) = w["plan"].get(0) {
                let (mut planned, mut done) = (ops(d, first), done);
                planned.sort_unstable();
                done.sort_unstable();
                assert_eq!(
                    done, planned,
                    "tick {t}: executed is not the plan's level 0: {w}"
                );
            }
        }
    }
    for &h in &e.heal {
        let until = (h + 2).min(e.ticks - 1);
        let at = (h..=until).find(|&t| world[t as usize]["coordinated"] == true);
        let Some(at) = at else {
            panic!("not coordinated within 2 ticks after the fault ended at tick {h}");
        };
        row.recovery.push(at - h);
    }

    // The coordinator's summary says the same.
    for (k, v) in [
        ("ticks", row.ticks),
        ("agent_ticks", row.agent_ticks),
        ("coordinated", row.coordinated),
        ("fallback", row.fallback),
        ("down", row.down),
        ("missing", 0),
        ("deadline_misses", 0),
        ("unsafe_actions", 0),
        ("withheld_ops", 0),
        ("coordinated_ticks", row.coordinated_ticks),
    ] {
        assert_eq!(summary[k], v, "summary.json {k}: {summary}");
    }
    let healed: Vec<u64> = summary["recovery"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["healed_at"].as_u64().unwrap())
        .collect();
    assert_eq!(healed, e.heal, "summary.json heal points");
    let rss = summary["agent_peak_rss_kib"].as_object().unwrap();
    assert_eq!(rss.len() as u64, n, "peak memory of every agent");
    for (a, k) in rss {
        assert!(k.as_u64().is_some_and(|k| k > 1000), "{a}: {k}");
    }
    row
}
