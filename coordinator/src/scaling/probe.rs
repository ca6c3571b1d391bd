//! Compiling one configuration in a child process (`uplan bench scaling-compile`), under a
//! time budget and a memory cap.
//!
//! The child compiles the domain exactly as `uplan launch` does (same seed, tries, agent tree and
//! semantics, so the same distribution: the fingerprints are compared afterwards), prints
//! the sizes of every part, times the centralized evaluation of the whole plan, and picks
//! the run's initial state and goal ([`walk`]). The parent ([`probe`]) kills it by its pid
//! when it overruns the budget or the cap; that outcome is a measured limit.

use super::runner::Env;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::{Domain, Semantics};
use uplan_compiler::dtree::{DtreeOptions, GroupSplit};
use uplan_compiler::names;
use uplan_compiler::query::{apply, Query};
use uplan_compiler::{Error, Result};

/// `uplan bench scaling-compile` (hidden): compile for `bench scaling` and print JSON.
#[derive(clap::Args, Debug, Clone)]
pub struct CompileArgs {
    /// A domain with :agent declarations.
    pub domain: PathBuf,
    #[arg(short = 'n', long = "levels")]
    pub levels: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 4, value_parser = crate::between::<usize>(1, crate::MAX_TRIES))]
    pub tries: usize,
    #[arg(long, default_value = "balanced")]
    pub agent_tree: GroupSplit,
}

/// Sizes of one compiled distribution, and the query its run starts from.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Sizes {
    /// Wall time of `Distribution::compile` (every try, and the whole plan).
    pub compile_ms: f64,
    pub fingerprint: String,
    /// Depth of the agent tree (one agent: 1).
    pub depth: usize,
    /// DNNF nodes and edges summed over the parts, and per part (by agent).
    pub total_nodes: usize,
    pub total_edges: usize,
    pub part_nodes: Vec<usize>,
    /// Nodes of the whole plan compiled from the same dtree (the centralized one).
    pub whole_nodes: usize,
    /// The widest separator of an agent-tree edge (variables).
    pub max_separator: usize,
    /// Table entries of every agent-tree edge (the child's entries), in agent order.
    pub edge_entries: Vec<usize>,
    /// Separator instances of every agent-tree edge (DPOP's table rows; the entries merge
    /// those whose DNNFs are one node), in agent order. Empty in results from before.
    #[serde(default)]
    pub edge_instances: Vec<usize>,
    /// The centralized evaluation of one query (propagate and drill down), ns.
    pub central_ns_per_query: f64,
    /// The run's initial state and goal, as `V=C,...`.
    pub state: String,
    pub goal: String,
    /// Peak resident memory of the compiling process, KiB.
    pub peak_rss_kib: Option<u64>,
}

/// How a probe ended when it did not produce sizes.
pub enum Failure {
    Timeout,
    Memory(u64),
    Error(String),
}

/// The child: compile, measure, print one JSON line.
pub fn compile_probe(a: &CompileArgs) -> Result<ExitCode> {
    let domain = crate::input::read_domain(&a.domain)?;
    let opts = CompileOptions {
        seed: a.seed,
        tries: a.tries,
        dtree: DtreeOptions {
            group_split: a.agent_tree,
            ..Default::default()
        },
        ..Default::default()
    };
    let start = Instant::now();
    let dist = Distribution::compile(domain, a.levels, Semantics::Forall, &opts)?;
    let compile_ms = start.elapsed().as_secs_f64() * 1e3;
    let (state, goal) = walk(&dist.plan.domain, a.levels, a.seed);
    let q = Query::parse(&dist.plan.domain, &state, &goal)?;
    // The agent-tree edges, by their child.
    let edges: Vec<_> = dist.parts.iter().filter(|p| p.parent.is_some()).collect();
    let sizes = Sizes {
        compile_ms,
        fingerprint: dist.fingerprint(),
        depth: dist.depth(),
        total_nodes: dist.parts.iter().map(|p| p.dnnf.node_count()).sum(),
        total_edges: dist.parts.iter().map(|p| p.dnnf.edge_count()).sum(),
        part_nodes: dist.parts.iter().map(|p| p.dnnf.node_count()).collect(),
        whole_nodes: dist.plan.stats.nodes,
        max_separator: dist
            .parts
            .iter()
            .map(|p| p.separator.len())
            .max()
            .unwrap_or(0),
        edge_entries: edges.iter().map(|p| p.entries()).collect(),
        edge_instances: edges.iter().map(|p| p.instances()).collect(),
        central_ns_per_query: central_ns(&dist, &q),
        state,
        goal,
        peak_rss_kib: crate::output::peak_rss_kib(),
    };
    crate::sink::println(serde_json::to_string(&sizes).expect("plain data"))?;
    Ok(ExitCode::SUCCESS)
}

/// The centralized evaluation time of one query with the whole plan: the run's query and
/// random ones, repeated for at least 200 ms (the evaluator's time hardly depends on the
/// query: one pass over the edges, then a drill-down).
fn central_ns(dist: &Distribution, first: &Query) -> f64 {
    let mut queries = crate::bench::random_queries(&dist.plan.domain, 31, 7);
    queries.push(first.clone());
    let mut eval = dist.plan.evaluator();
    crate::bench::evaluator_ns(&mut eval, &queries, Duration::from_millis(200))
}

/// A small deterministic generator (splitmix64), so the walk does not depend on `rand`'s
/// stream across versions.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// The run's query: a random state s₀, then `levels` levels of random non-interfering
/// applicable actions (each applicable one taken with probability ¾); the goal is every
/// variable that the walk changed, at its final value. So an n-level plan exists at tick 0
/// and the agents have something to coordinate; later ticks follow the plan to the goal.
pub fn walk(d: &Domain, levels: u32, seed: u64) -> (String, String) {
    let mut rng = Mix(seed ^ 0x5ca1_ab1e);
    let s0: Vec<u16> = d
        .variables
        .iter()
        .map(|v| rng.below(v.values.len()) as u16)
        .collect();
    let mut s = s0.clone();
    for _ in 0..levels {
        let mut order: Vec<usize> = (0..d.operators.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let mut chosen: Vec<usize> = Vec::new();
        for o in order {
            let op = &d.operators[o];
            if op.applicable(&s)
                && rng.below(4) != 0
                && chosen.iter().all(|&c| !op.interferes(&d.operators[c]))
            {
                chosen.push(o);
            }
        }
        apply(d, &mut s, chosen.iter().copied());
    }
    let pair = |v: usize, x: u16| {
        let var = &d.variables[v];
        (var.name.as_str(), var.values[x as usize].as_str())
    };
    let mut goal: Vec<(&str, &str)> = (0..s.len())
        .filter(|&v| s[v] != s0[v])
        .map(|v| pair(v, s[v]))
        .collect();
    if goal.is_empty() {
        // Nothing was applicable: the goal that already holds.
        goal.push(pair(0, s0[0]));
    }
    let state = s0.iter().enumerate().map(|(v, &x)| pair(v, x));
    (names::assignments(state), names::assignments(goal))
}

/// Resident (VmRSS) or peak resident (VmHWM) memory of a process, KiB.
pub fn proc_kib(pid: u32, field: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The parent: run the child for `domain` under the budget and memory cap of `env`.
pub async fn probe(
    env: &Env,
    domain: &Path,
    levels: u32,
    agent_tree: GroupSplit,
) -> std::result::Result<Sizes, Failure> {
    let (exe, budget, memory_kib) = (&env.exe, env.budget, env.memory_kib);
    let mut child = Command::new(exe)
        .args(["bench", "scaling-compile"])
        .arg(domain)
        .args(["-n", &levels.to_string()])
        .args(["--seed", &env.seed.to_string()])
        .args(["--tries", &env.tries.to_string()])
        .args(["--agent-tree", agent_tree.name()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            Failure::Error(format!(
                "cannot start {}: {e}",
                uplan_compiler::error::path(exe)
            ))
        })?;
    let pid = child.id();
    // Read both pipes on threads, so that a chatty child never blocks on a full pipe.
    let take = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut r) = r {
                let _ = r.read_to_string(&mut s);
            }
            s
        })
    };
    let out = take(
        child
            .stdout
            .take()
            .map(|r| Box::new(r) as Box<dyn Read + Send>),
    );
    let err = take(
        child
            .stderr
            .take()
            .map(|r| Box::new(r) as Box<dyn Read + Send>),
    );
    let start = Instant::now();
    let mut peak = 0u64;
    let failure = loop {
        match child.try_wait() {
            Ok(Some(_)) => break None,
            Ok(None) => {}
            Err(e) => break Some(Failure::Error(format!("waiting for the compile: {e}"))),
        }
        peak = peak.max(proc_kib(pid, "VmRSS:").unwrap_or(0));
        if peak > memory_kib {
            break Some(Failure::Memory(peak));
        }
        if start.elapsed() > budget {
            break Some(Failure::Timeout);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    if let Some(f) = failure {
        let _ = child.kill();
        let _ = child.wait();
        return Err(f);
    }
    let status = child.wait().map_err(|e| Failure::Error(e.to_string()))?;
    let (out, err) = (
        out.join().unwrap_or_default(),
        err.join().unwrap_or_default(),
    );
    if !status.success() {
        let why = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        return Err(Failure::Error(format!("{status}: {}", why.trim())));
    }
    serde_json::from_str(out.trim())
        .map_err(|e| Failure::Error(format!("the compile's report is not JSON: {e}")))
}

/// A generated domain, checked to parse (the generator's own check) and written to `path`.
pub fn write_domain(
    path: &Path,
    family: &str,
    agents: usize,
    coupling: crate::gen::Coupling,
    seed: u64,
) -> Result<()> {
    let text = crate::gen::generate(family, agents, coupling, seed).map_err(Error::Invalid)?;
    crate::sink::write(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::walk;
    use crate::gen::{generate, Coupling};
    use uplan_compiler::parse::parse_domain;
    use uplan_compiler::query::Query;

    #[test]
    fn the_walk_gives_a_parseable_reachable_query() {
        let text = generate("rovers", 3, Coupling::Chain, 0).unwrap();
        let d = parse_domain("g.dom", &text).unwrap();
        let (s, g) = walk(&d, 2, 0);
        let q = Query::parse(&d, &s, &g).unwrap();
        assert!(q.goal.iter().any(Option::is_some));
        let plan = uplan_compiler::universal::UniversalPlan::compile(
            d,
            2,
            Default::default(),
            &Default::default(),
        )
        .unwrap();
        let answer = plan.evaluator().evaluate(&q);
        assert!(matches!(answer, uplan_compiler::query::Answer::Plan(_)));
        // Deterministic.
        assert_eq!(walk(&plan.domain, 2, 0), (s, g));
    }
}
