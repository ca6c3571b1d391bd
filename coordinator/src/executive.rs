//! `uplan run`: the executive loop of the paper's Figure 3, on one machine.
//!
//! The planner hands the executive a sequence of subgoals; the executive evaluates the
//! universal(n) plan against the current situation and subgoal every tick and performs the
//! level-0 actions of the plan it returns. When the subgoal holds, the executive signals
//! success and takes the next one (the sequence cycles). When no n-level plan exists, it
//! sends a **failure signal**: "the subgoals cannot be reached within n steps" (paper,
//! Introduction). Here the simulated planner keeps the subgoal, so the executive signals
//! again on every tick until the world — through a disturbance — comes back within reach.
//!
//! One tick, in order:
//!
//! 1. **evaluate** the plan on (state, current goal) — timed;
//! 2. **act**: apply the level-0 actions, or signal failure when there is no plan;
//! 3. **disturb**: every variable, with probability P, gets a uniformly random value;
//! 4. **observe**: when the current goal holds, it is achieved and the next one is current.
//!
//! The disturbances draw the same random numbers whatever the plan does (two draws at most
//! per variable per tick, in variable order), so runs with different n, or with different
//! plan files, meet the same disturbances: their failure counts are comparable.
//!
//! `bench coverage` ([`measure`]) measures the paper's Figure 1 with this loop.

mod measure;
mod plot;
mod report;

pub use measure::{coverage, CoverageArgs};

use crate::input::load;
use crate::output::counted_at;
use crate::SourceArgs;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Instant;
use uplan_compiler::domain::{Domain, OpId, ValueId};
use uplan_compiler::names;
use uplan_compiler::query::{apply, parse_assignments, Query, INFINITE};
use uplan_compiler::universal::UniversalPlan;
use uplan_compiler::{Error, Result};

/// Options of `uplan run`.
#[derive(clap::Args, Clone, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    /// The subgoal sequence, cycled: goals separated by ';', each V=C,V=C,... (in a name,
    /// `\,` is a comma, `\;` a semicolon and `\\` a backslash).
    #[arg(long, value_name = "V=C,...;V=C,...")]
    pub goals: String,
    /// The initial state, every variable as V=C,... (default: each variable's first value;
    /// escaped as --goals).
    #[arg(long, value_name = "V=C,...")]
    pub state: Option<String>,
    /// How many ticks to run, at least 1.
    #[arg(long, default_value_t = 1000, value_parser = crate::at_least::<u64>(1))]
    pub ticks: u64,
    /// Per tick, the probability that a variable gets a uniformly random value.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    pub disturb: f64,
    /// Seed of the disturbances (--seed is the partitioning's).
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub disturb_seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also write DIR/run.json (the summary) and DIR/trace.jsonl (one line per tick).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// What the executive is asked to do.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The subgoals, each a partial assignment by value index.
    pub goals: Vec<Vec<Option<ValueId>>>,
    pub initial: Vec<ValueId>,
    pub ticks: u64,
    pub disturb: f64,
    pub seed: u64,
}

/// One tick, for traces.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tick {
    pub tick: u64,
    /// Index of the goal that was current when the tick began.
    pub goal: usize,
    pub state: Vec<ValueId>,
    /// The level-0 actions performed, or `None` for a failure signal.
    pub acted: Option<Vec<OpId>>,
    /// Variables whose value a disturbance changed.
    pub disturbed: Vec<usize>,
    /// Did the goal hold at the end of the tick?
    pub achieved: bool,
}

/// What a run measured. Its size does not grow with the ticks: `--ticks` may be as
/// large as a soak test wants.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub ticks: u64,
    pub failures: u64,
    /// Achievements of each goal.
    pub achieved: Vec<u64>,
    /// Ticks each achievement took, from the tick its goal became current.
    pub durations: Durations,
    pub actions: u64,
    /// Variable changes made by disturbances.
    pub disturbances: u64,
    /// Evaluation time of each tick, nanoseconds.
    pub eval_ns: EvalTimes,
    pub final_state: Vec<ValueId>,
}

/// The ticks each achievement took: their count, sum and maximum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Durations {
    pub count: u64,
    pub sum: u64,
    pub max: Option<u64>,
}

impl Durations {
    fn push(&mut self, ticks: u64) {
        self.count += 1;
        self.sum = self.sum.saturating_add(ticks);
        self.max = self.max.max(Some(ticks));
    }
}

/// The evaluation times of a run's ticks: the exact count, mean and maximum, and the
/// quantiles from a histogram of three significant digits (0.1 %), in memory that grows
/// with the logarithm of the range, not with the ticks. (Keeping every time made a
/// billion-tick run need 24 GB.)
#[derive(Clone, Debug, PartialEq)]
pub struct EvalTimes {
    histogram: hdrhistogram::Histogram<u64>,
    sum: u128,
    max: u64,
}

impl Default for EvalTimes {
    fn default() -> Self {
        EvalTimes {
            histogram: hdrhistogram::Histogram::new(3).expect("3 significant digits are valid"),
            sum: 0,
            max: 0,
        }
    }
}

impl EvalTimes {
    pub fn record(&mut self, ns: u64) {
        // The histogram grows its range to take the value (`saturating_record` would clamp
        // it to the range so far instead); only past its largest range is one clamped.
        if self.histogram.record(ns).is_err() {
            self.histogram.saturating_record(ns);
        }
        self.sum += u128::from(ns);
        self.max = self.max.max(ns);
    }

    pub fn len(&self) -> u64 {
        self.histogram.len()
    }

    pub fn max(&self) -> u64 {
        self.max
    }
}

impl Outcome {
    pub fn goals_achieved(&self) -> u64 {
        self.achieved.iter().sum()
    }

    pub fn failures_per_1000(&self) -> f64 {
        1000.0 * self.failures as f64 / self.ticks.max(1) as f64
    }

    /// Mean ticks per achieved goal; `None` when none was achieved.
    pub fn ticks_per_goal(&self) -> Option<f64> {
        let d = &self.durations;
        (d.count > 0).then(|| d.sum as f64 / d.count as f64)
    }

    pub fn mean_eval_ns(&self) -> f64 {
        self.eval_ns.sum as f64 / self.eval_ns.len().max(1) as f64
    }

    /// The q-quantile of the evaluation times (0 < q ≤ 1), to 0.1 %; 0 for no ticks.
    pub fn eval_quantile_ns(&self, q: f64) -> u64 {
        match self.eval_ns.len() {
            0 => 0,
            // The histogram reports its bucket's highest value; the maximum is exact.
            _ => self
                .eval_ns
                .histogram
                .value_at_quantile(q)
                .min(self.eval_ns.max),
        }
    }
}

/// Run the executive loop of `plan` on `s`, calling `on_tick` after every tick.
pub fn simulate(plan: &UniversalPlan, s: &Scenario, on_tick: impl FnMut(&Tick)) -> Outcome {
    simulate_until(plan, s, on_tick, || false)
}

/// [`simulate`], stopping before a tick when `stop` says so; the outcome then counts the
/// ticks that ran.
pub fn simulate_until(
    plan: &UniversalPlan,
    s: &Scenario,
    mut on_tick: impl FnMut(&Tick),
    stop: impl Fn() -> bool,
) -> Outcome {
    let domain = &plan.domain;
    assert!(!s.goals.is_empty(), "a run needs at least one goal");
    let mut rng = StdRng::seed_from_u64(s.seed);
    let mut eval = plan.evaluator();
    let mut query = Query {
        state: s.initial.clone(),
        goal: s.goals[0].clone(),
    };
    let mut out = Outcome {
        ticks: s.ticks,
        failures: 0,
        achieved: vec![0; s.goals.len()],
        durations: Durations::default(),
        actions: 0,
        disturbances: 0,
        eval_ns: EvalTimes::default(),
        final_state: Vec::new(),
    };
    let mut current = 0usize;
    let mut since = 0u64;
    let mut level0: Vec<OpId> = Vec::new();
    for tick in 0..s.ticks {
        if stop() {
            out.ticks = tick;
            break;
        }
        let before = query.state.clone();
        // 1. evaluate
        let t = Instant::now();
        let cost = eval.propagate(&query);
        if cost != INFINITE {
            eval.drill_down();
        }
        out.eval_ns.record(t.elapsed().as_nanos() as u64);
        // 2. act
        let acted = if cost == INFINITE {
            out.failures += 1;
            None
        } else {
            level0.clear();
            level0.extend(eval.actions().iter().filter(|a| a.0 == 0).map(|a| a.1));
            apply(domain, &mut query.state, level0.iter().copied());
            out.actions += level0.len() as u64;
            Some(level0.clone())
        };
        // 3. disturb
        let mut disturbed = Vec::new();
        if s.disturb > 0.0 {
            for (v, var) in domain.variables.iter().enumerate() {
                if rng.gen_bool(s.disturb) {
                    let c = rng.gen_range(0..var.values.len()) as ValueId;
                    if query.state[v] != c {
                        query.state[v] = c;
                        disturbed.push(v);
                    }
                }
            }
        }
        out.disturbances += disturbed.len() as u64;
        // 4. observe
        since += 1;
        let achieved = query.goal_holds(&query.state);
        let record = Tick {
            tick,
            goal: current,
            state: before,
            acted,
            disturbed,
            achieved,
        };
        if achieved {
            out.achieved[current] += 1;
            out.durations.push(since);
            since = 0;
            current = (current + 1) % s.goals.len();
            query.goal.clone_from(&s.goals[current]);
        }
        on_tick(&record);
    }
    out.final_state = query.state;
    out
}

/// Parse `V=C,...;V=C,...` into goals, with the backslash escape of `--state`
/// ([`parse_assignments`]; `\;` is a `;` that separates no goals). Empty goals (`;;`) are
/// refused: they always hold.
pub fn parse_goals(domain: &Domain, text: &str) -> Result<Vec<Vec<Option<ValueId>>>> {
    let state = first_values(domain);
    let state_names: Vec<(&str, &str)> = state
        .iter()
        .enumerate()
        .map(|(v, &c)| {
            let var = &domain.variables[v];
            (var.name.as_str(), var.values[c as usize].as_str())
        })
        .collect();
    let parts = names::split(text, ';').map_err(|e| Error::Query(format!("--goals: {e}")))?;
    let parts: Vec<&str> = parts.into_iter().map(names::trim).collect();
    let mut goals = Vec::new();
    for (i, part) in parts.iter().enumerate() {
        if part.is_empty() {
            if i + 1 == parts.len() && i > 0 {
                continue; // a trailing ';'
            }
            return Err(Error::Query(format!(
                "--goals: goal {} is empty (goals are separated by ';')",
                i + 1
            )));
        }
        let pairs = parse_assignments(&format!("--goals: goal {}", i + 1), part)?;
        let pairs = pairs.iter().map(|(v, c)| (v.as_str(), c.as_str()));
        let q =
            Query::from_list_names(domain, state_names.iter().copied(), pairs).map_err(|e| {
                let e = e.to_string();
                let e = e.strip_prefix("goal: ").unwrap_or(&e);
                Error::Query(format!("--goals: goal {}: {e}", i + 1))
            })?;
        goals.push(q.goal);
    }
    Ok(goals)
}

/// Each variable's first value: the default initial state.
pub fn first_values(domain: &Domain) -> Vec<ValueId> {
    vec![0; domain.variables.len()]
}

/// Render a partial assignment as `V=C,...`, escaped as `--goals` reads it.
pub fn show_goal(domain: &Domain, goal: &[Option<ValueId>]) -> String {
    names::assignments(goal.iter().enumerate().filter_map(|(v, c)| {
        let var = &domain.variables[v];
        c.map(|c| (var.name.as_str(), var.values[c as usize].as_str()))
    }))
}

fn show_state(domain: &Domain, state: &[ValueId]) -> Value {
    let m: serde_json::Map<String, Value> = state
        .iter()
        .enumerate()
        .map(|(v, &c)| {
            let var = &domain.variables[v];
            (var.name.clone(), json!(var.values[c as usize]))
        })
        .collect();
    Value::Object(m)
}

fn check_probability(p: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&p) {
        return Err(Error::Invalid(format!(
            "--disturb must be a probability between 0 and 1, not {p}"
        )));
    }
    Ok(())
}

/// The scenario that `args` describe, for `plan`.
pub fn scenario(plan: &UniversalPlan, args: &RunArgs) -> Result<Scenario> {
    check_probability(args.disturb)?;
    let domain = &plan.domain;
    let goals = parse_goals(domain, &args.goals)?;
    let initial = match &args.state {
        None => first_values(domain),
        Some(s) => Query::parse(domain, s, "")?.state,
    };
    Ok(Scenario {
        goals,
        initial,
        ticks: args.ticks,
        disturb: args.disturb,
        seed: args.disturb_seed,
    })
}

/// The summary of a run as JSON.
pub fn summary(plan: &UniversalPlan, s: &Scenario, o: &Outcome) -> Value {
    let domain = &plan.domain;
    let per_goal: Vec<Value> = s
        .goals
        .iter()
        .zip(&o.achieved)
        .map(|(g, &k)| json!({"goal": show_goal(domain, g), "achieved": k}))
        .collect();
    json!({
        "domain": domain.name,
        "levels": plan.levels(),
        "semantics": plan.semantics().name(),
        "nodes": plan.stats.nodes,
        "edges": plan.stats.edges,
        "ticks": o.ticks,
        "disturb": s.disturb,
        "disturb_seed": s.seed,
        "initial": show_state(domain, &s.initial),
        "goals": per_goal,
        "failures": o.failures,
        "failures_per_1000_ticks": o.failures_per_1000(),
        "goals_achieved": o.goals_achieved(),
        "ticks_per_goal": o.ticks_per_goal(),
        "max_ticks_per_goal": o.durations.max,
        "actions": o.actions,
        "disturbances": o.disturbances,
        "eval_ns_mean": o.mean_eval_ns(),
        "eval_ns_p50": o.eval_quantile_ns(0.5),
        "eval_ns_p99": o.eval_quantile_ns(0.99),
        "eval_ns_max": o.eval_ns.max(),
        "final_state": show_state(domain, &o.final_state),
        "release_build": !cfg!(debug_assertions),
    })
}

/// `uplan run`'s summary for people.
fn summary_text(r: &Value) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    if r["release_build"] == false {
        s.push_str("note: a debug build; time with cargo run --release\n");
    }
    if r["interrupted"] == true {
        let ticks = counted_at(r, "ticks", "tick");
        let _ = writeln!(s, "interrupted: stopped after {ticks}");
    }
    let f = |k: &str| r[k].as_f64().unwrap_or(0.0);
    let _ = writeln!(
        s,
        "{} n={} ({}, {}): {}, disturbance {} per variable per tick (seed {})",
        r["domain"].as_str().unwrap_or("-"),
        r["levels"],
        r["semantics"].as_str().unwrap_or(""),
        counted_at(r, "edges", "edge"),
        counted_at(r, "ticks", "tick"),
        r["disturb"],
        r["disturb_seed"]
    );
    let goals = r["goals"].as_array().cloned().unwrap_or_default();
    for (i, g) in goals.iter().enumerate() {
        let _ = writeln!(
            s,
            "  goal {}: {}  — achieved {}",
            i + 1,
            g["goal"].as_str().unwrap_or(""),
            counted_at(g, "achieved", "time")
        );
    }
    let _ = match r["ticks_per_goal"].as_f64() {
        Some(t) => writeln!(
            s,
            "  goals achieved: {}, {:.2} ticks per goal (longest {})",
            r["goals_achieved"], t, r["max_ticks_per_goal"]
        ),
        None => writeln!(s, "  goals achieved: 0"),
    };
    let _ = writeln!(
        s,
        "  failure signals: {} ({:.1} per 1000 ticks); {}; {}",
        r["failures"],
        f("failures_per_1000_ticks"),
        counted_at(r, "actions", "action"),
        counted_at(r, "disturbances", "disturbed value")
    );
    let _ = writeln!(
        s,
        "  evaluation per tick: mean {:.0} ns, p50 {} ns, p99 {} ns, max {} ns",
        f("eval_ns_mean"),
        r["eval_ns_p50"],
        r["eval_ns_p99"],
        r["eval_ns_max"]
    );
    s
}

/// `uplan run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    if let Some(dir) = &args.out {
        crate::sink::refuse_non_directory("--out", dir)?;
        let (trace, summary) = (dir.join("trace.jsonl"), dir.join("run.json"));
        crate::sink::refuse_same_files(
            &[("the input", &args.source.input)],
            &[("--out", &trace), ("--out", &summary)],
        )?;
    }
    let plan = load(&args.source)?;
    let s = scenario(&plan, args)?;
    // An interrupt ends the run between two ticks, with its record whole: the trace of
    // the ticks that ran and a summary that says so, as `launch` keeps its record. Killed
    // mid-write instead, the temporary trace would stay behind.
    let interrupt = crate::interrupt::catch()?;
    let stop = || interrupt.load(Ordering::Relaxed) != 0;
    // The trace and its summary are replaced together, once both are complete.
    let mut batch = crate::sink::Batch::default();
    let outcome =
        match &args.out {
            None => simulate_until(&plan, &s, |_| {}, stop),
            Some(dir) => {
                std::fs::create_dir_all(dir)
                    .map_err(|e| Error::io(dir.display().to_string(), e))?;
                let mut outcome = None;
                let domain = &plan.domain;
                batch.write_with(&dir.join("trace.jsonl"), |w| {
                let mut failed: Option<std::io::Error> = None;
                outcome = Some(simulate_until(&plan, &s, |t| {
                    if failed.is_some() {
                        return;
                    }
                    let line = json!({
                        "tick": t.tick,
                        "goal": t.goal,
                        "state": show_state(domain, &t.state),
                        "status": if t.acted.is_some() { "plan" } else { "failure" },
                        "actions": t.acted.as_ref().map(|a| a.iter()
                            .map(|&o| domain.operators[o].name.as_str()).collect::<Vec<_>>()),
                        "disturbed": t.disturbed.iter()
                            .map(|&v| domain.variables[v].name.as_str()).collect::<Vec<_>>(),
                        "achieved": t.achieved,
                    });
                    if let Err(e) = writeln!(w, "{line}") {
                        failed = Some(e);
                    }
                }, stop));
                failed.map_or(Ok(()), Err)
            })?;
                outcome.expect("the trace was written")
            }
        };
    let mut r = summary(&plan, &s, &outcome);
    let signal = interrupt.load(Ordering::Relaxed);
    r["interrupted"] = (signal != 0).into();
    if let Some(dir) = &args.out {
        batch.write(&dir.join("run.json"), format!("{r:#}\n").as_bytes())?;
    }
    batch.commit()?;
    if args.json {
        crate::sink::println(r)?;
    } else {
        crate::sink::print(summary_text(&r))?;
    }
    // 128 + the signal, as a shell reports a process that the signal ended.
    Ok(match signal {
        0 => ExitCode::SUCCESS,
        sig => ExitCode::from((128 + sig) as u8),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use uplan_compiler::parse::parse_domain;

    pub(crate) fn compile(text: &str, n: u32) -> UniversalPlan {
        let d = parse_domain("t.dom", text).unwrap();
        UniversalPlan::compile(d, n, Default::default(), &Default::default()).unwrap()
    }

    pub(crate) const PAPER: &str = "(make-op :name do[a->b] :prec (at=a) :post (at=b))
                                    (make-op :name do[b->a] :prec (at=b) :post (at=a))";

    fn scen(plan: &UniversalPlan, goals: &str, ticks: u64, p: f64, seed: u64) -> Scenario {
        Scenario {
            goals: parse_goals(&plan.domain, goals).unwrap(),
            initial: first_values(&plan.domain),
            ticks,
            disturb: p,
            seed,
        }
    }

    /// The histogram's quantiles against sorting every time (the old, exact way, whose
    /// memory grew with the ticks): within its 0.1 %, over six orders of magnitude, with
    /// the count, mean and maximum exact.
    #[test]
    fn evaluation_quantiles_agree_with_sorting_every_time() {
        let mut rng = StdRng::seed_from_u64(7);
        let times: Vec<u64> = (0..20_000)
            .map(|_| 10f64.powf(rng.gen_range(1.0..7.0)) as u64)
            .collect();
        let mut o = Outcome {
            ticks: times.len() as u64,
            failures: 0,
            achieved: vec![],
            durations: Durations::default(),
            actions: 0,
            disturbances: 0,
            eval_ns: EvalTimes::default(),
            final_state: vec![],
        };
        assert_eq!((o.eval_quantile_ns(0.5), o.mean_eval_ns()), (0, 0.0));
        for &t in &times {
            o.eval_ns.record(t);
        }
        let mut sorted = times.clone();
        sorted.sort_unstable();
        for q in [0.001, 0.01, 0.5, 0.9, 0.99, 1.0] {
            let exact = sorted[((sorted.len() as f64 * q) as usize).min(sorted.len() - 1)];
            let got = o.eval_quantile_ns(q);
            assert!(
                got.abs_diff(exact) as f64 <= exact as f64 * 1e-3 + 1.0,
                "q {q}: {got} vs {exact}"
            );
        }
        assert_eq!(o.eval_ns.len(), times.len() as u64);
        assert_eq!(o.eval_ns.max(), *sorted.last().unwrap());
        let mean = times.iter().sum::<u64>() as f64 / times.len() as f64;
        assert_eq!(o.mean_eval_ns(), mean);
    }

    #[test]
    fn alternating_goals_in_the_paper_domain_take_one_tick_each() {
        // at starts at a; do[a->b] and do[b->a] each reach the other goal in one level.
        let plan = compile(PAPER, 1);
        let o = simulate(&plan, &scen(&plan, "at=b;at=a", 100, 0.0, 1), |_| {});
        assert_eq!(o.failures, 0);
        assert_eq!(o.achieved, vec![50, 50]);
        assert_eq!(o.ticks_per_goal(), Some(1.0));
        assert_eq!(
            o.durations,
            Durations {
                count: 100,
                sum: 100,
                max: Some(1)
            }
        );
        assert_eq!(o.actions, 100);
        assert_eq!(o.eval_ns.len(), 100);
    }

    #[test]
    fn no_failure_without_disturbance_on_a_reachable_cycle() {
        // x: a -> b -> c -> a, one step each; from a, the goals c then a are 2 and 1 steps
        // away, within n = 2.
        let plan = compile(
            "(make-op :name ab :prec (x=a) :post (x=b))
             (make-op :name bc :prec (x=b) :post (x=c))
             (make-op :name ca :prec (x=c) :post (x=a))",
            2,
        );
        let o = simulate(&plan, &scen(&plan, "x=c;x=a", 30, 0.0, 7), |_| {});
        assert_eq!(o.failures, 0);
        // Each round trip a -> c -> a takes 2 + 1 ticks.
        assert_eq!(o.achieved, vec![10, 10]);
        assert_eq!(o.ticks_per_goal(), Some(1.5));
    }

    #[test]
    fn an_unreachable_goal_signals_failure_every_tick() {
        // A one-way switch: from x=b nothing leads back to x=a.
        let plan = compile("(make-op :name go :prec (x=a) :post (x=b))", 3);
        let mut s = scen(&plan, "x=a", 25, 0.0, 1);
        s.initial = vec![plan.domain.value_by_name(0, "b").unwrap()];
        let o = simulate(&plan, &s, |_| {});
        assert_eq!(o.failures, 25);
        assert_eq!(o.goals_achieved(), 0);
        assert_eq!(o.failures_per_1000(), 1000.0);
        assert_eq!(o.ticks_per_goal(), None);
    }

    #[test]
    fn a_universal_plan_never_fails_under_disturbance() {
        // In the paper domain every goal is within 1 level of every state (M = 1).
        let plan = compile(PAPER, 1);
        let o = simulate(&plan, &scen(&plan, "at=b;at=a", 2000, 0.5, 3), |_| {});
        assert_eq!(o.failures, 0);
        assert!(o.disturbances > 0);
    }

    #[test]
    fn runs_are_deterministic_for_a_seed() {
        let plan = compile(
            "(make-op :name ab :prec (x=a) :post (x=b))
             (make-op :name bc :prec (x=b y=a) :post (x=c))
             (make-op :name flip :prec (y=b) :post (y=a))",
            2,
        );
        let trace = |seed| {
            let mut t = Vec::new();
            let o = simulate(&plan, &scen(&plan, "x=c;x=b", 500, 0.2, seed), |k| {
                t.push(k.clone())
            });
            (t, o.failures, o.achieved, o.disturbances)
        };
        assert_eq!(trace(5), trace(5));
        assert_ne!(trace(5).0, trace(6).0);
    }

    #[test]
    fn disturbances_do_not_depend_on_the_plan() {
        // Same seed, different n: the same variables are disturbed at the same ticks
        // whenever the states agree; with one variable and P = 1 every tick redraws it, so
        // the observed states (after disturbance) are the same sequence.
        let s = |p: &UniversalPlan| scen(p, "at=b", 200, 1.0, 11);
        let states = |n| {
            let plan = compile(PAPER, n);
            let mut v = Vec::new();
            simulate(&plan, &s(&plan), |t| v.push(t.state.clone()));
            v
        };
        assert_eq!(states(1)[1..], states(3)[1..]);
    }

    #[test]
    fn the_command_line_parses() {
        use clap::{CommandFactory, Parser};
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            args: RunArgs,
        }
        Cli::command().debug_assert();
        let a = Cli::try_parse_from([
            "run",
            "d.dom",
            "-n",
            "3",
            "--goals",
            "x=a;x=b",
            "--disturb",
            "0.1",
            "--disturb-seed",
            "9",
            "--seed",
            "4",
            "--ticks",
            "50",
            "--json",
        ])
        .unwrap()
        .args;
        assert_eq!(
            (a.source.levels, a.source.seed, a.disturb_seed),
            (Some(3), Some(4), 9)
        );
        assert_eq!((a.ticks, a.disturb, a.json), (50, 0.1, true));
        assert!(Cli::try_parse_from(["run", "d.dom", "-n", "3"]).is_err());
    }

    #[test]
    fn goals_are_checked() {
        let plan = compile(PAPER, 1);
        let d = &plan.domain;
        assert_eq!(parse_goals(d, "at=b;at=a;").unwrap().len(), 2);
        let e = |g| parse_goals(d, g).unwrap_err().to_string();
        assert!(e("at=b;;at=a").contains("goal 2 is empty"));
        assert!(e("at=c").contains("unknown value 'c'"));
        assert!(e("at=a;where=b").contains("goal 2"));
        assert!(e("at").contains("not V=C"));
        assert!(check_probability(1.5).is_err());
        assert_eq!(show_goal(d, &parse_goals(d, "at=b").unwrap()[0]), "at=b");
    }

    #[test]
    fn goals_name_values_with_separators_escaped() {
        let d = parse_domain(
            "t.dom",
            r"(make-var :name at :values (a a,b c\e))(make-var :name lit :values (f t))",
        )
        .unwrap();
        let goals = parse_goals(&d, r"at=a\,b,lit=t; at=c\\e").unwrap();
        assert_eq!(goals, [vec![Some(1), Some(1)], vec![Some(2), None]]);
        assert_eq!(show_goal(&d, &goals[0]), r"at=a\,b,lit=t");
        assert_eq!(
            parse_goals(&d, &show_goal(&d, &goals[1])).unwrap()[0],
            goals[1]
        );
        let e = |g| parse_goals(&d, g).unwrap_err().to_string();
        assert_eq!(e("at=a,b"), "--goals: goal 1: 'b' is not V=C");
        // No symbol holds `;` (it starts a comment), but `\;` splits no goals.
        assert_eq!(
            e(r"lit=t;at=a\;b"),
            r"--goals: goal 2: unknown value 'a\;b' for variable 'at' (values: a a\,b c\\e)"
        );
        assert!(e(r"at=a\").starts_with(r"--goals: a lone '\' at character 5"));
    }
}
