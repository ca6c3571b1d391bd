//! `uplan bench scaling`: distributed runs across agent counts, measured with real agent
//! processes over Zenoh on this host, and the generated page `docs/scaling.md`.
//!
//! For every family × coupling × n × K it
//!
//! 1. generates the domain with [`crate::gen`] (`uplan gen FAMILY --agents K --coupling C`);
//! 2. compiles it in a child process (`uplan bench scaling-compile`, [`probe`]) under a
//!    time budget (60 s) and a memory cap, so that a configuration that explodes is a
//!    measured limit rather than a hung or killed benchmark; the child reports the sizes
//!    of [`Distribution`](uplan_compiler::distribute::Distribution) — total and per-agent
//!    DNNF nodes, agent-tree depth, separator widths, table entries per tree edge — and
//!    times the centralized evaluation of the same plan;
//! 3. runs the real `uplan launch` binary (this executable) for T ticks, one `uplan-agent`
//!    process per agent, and listens on its Zenoh router with a passive client that
//!    decodes every protocol message ([`runner`]): messages and bytes per tick by kind, on
//!    the wire; it samples the agents' peak resident memory from `/proc` while they run;
//! 4. reads `summary.json` and `world.jsonl`: every tick coordinated, its cost equal to the
//!    centralized evaluation, decision latencies, totals.
//!
//! In the same run it measures the Zenoh round-trip time between two processes on this
//! host ([`rtt`]), so that latencies are reported as ratios to it. The DPOP lower bound of
//! a tick is computed from the parts that the run wrote: DPOP's table of every agent-tree
//! edge for that tick's state — one cost per separator instance — CBOR-encoded
//! ([`runner::recompute_tables`]).
//!
//! A configuration that does not compile within the budget ends its series: larger K of
//! the same coupling and n are not tried, and the page's *limits* section says why.

mod figures;
mod probe;
mod report;
mod rtt;
mod runner;
mod saved;

use crate::gen::Coupling;
use crate::launch::Links;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use uplan_compiler::dtree::GroupSplit;
use uplan_compiler::{names, Error, Result};

pub use probe::{compile_probe, CompileArgs};
pub use rtt::{rtt_echo, RttEchoArgs};

/// The help text's examples.
pub const EXAMPLES: &str = "Examples:\n  \
    uplan bench scaling --quick\n  \
    uplan bench scaling --agents 1,2,4,8 --coupling chain -n 1..2 --ticks 10 --json\n  \
    uplan bench scaling --out docs      # regenerates docs/scaling.md and docs/img/scaling-*";

/// `uplan bench scaling` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct ScalingArgs {
    /// Agent counts K, comma-separated, from 1 to 256 (as `uplan gen --agents`).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1,2,4,8,16,32,64,128,256"
    )]
    pub agents: Vec<usize>,
    /// Couplings, comma-separated: none, chain, star (see `uplan gen`).
    #[arg(long, value_delimiter = ',', default_value = "none,chain,star")]
    pub coupling: Vec<String>,
    /// Agent-tree shapes, comma-separated: balanced, flat (as `uplan launch --agent-tree`).
    /// With both, the page compares them at equal K; its other sections use balanced.
    #[arg(long, value_delimiter = ',', default_value = "balanced")]
    pub agent_tree: Vec<GroupSplit>,
    /// Levels: a list (1,2) or a range (1..3), from 1 to 1000.
    #[arg(short = 'n', long = "levels", default_value = "1..4")]
    pub levels: String,
    /// The `uplan gen` family.
    #[arg(long, default_value = "rovers")]
    pub family: String,
    /// Ticks per run; a p99 of fewer than 100 ticks is their slowest.
    #[arg(long, default_value_t = 100)]
    pub ticks: u64,
    /// Tick period in ms, 2 to 86400000 as for `uplan launch` (default: max(50, 8·K),
    /// generous for K processes on few cores, plus 8 · depth · D with a link delay D).
    #[arg(long, value_parser = crate::between::<u64>(2, crate::launch::MAX_TICK_MS))]
    pub tick_ms: Option<u64>,
    /// A CI-sized subset: K in {1, 2, 4}, n = 2, 5 ticks, 100 pings (replaces --agents,
    /// -n, --ticks and --pings, which it cannot be given with).
    #[arg(long, conflicts_with_all = ["agents", "levels", "ticks", "pings"])]
    pub quick: bool,
    /// Print the whole result as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Regenerate DIR/scaling.md and DIR/img/scaling-*.{svg,png}.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Seeds the generated domains, the compiles and the initial states.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// How tables and choices travel between agents (as `uplan launch --links`).
    #[arg(long, value_enum, default_value_t = Links::Direct)]
    pub links: Links,
    /// Dtrees to try per compile (as `uplan launch --tries`: 1 to 1000000).
    #[arg(long, default_value_t = 4, value_parser = crate::between::<usize>(1, crate::MAX_TRIES))]
    pub tries: usize,
    /// Seconds one configuration may take to compile (the smallest compiles take about
    /// 0.2 s, most of it starting the child; the budget is checked every 50 ms).
    #[arg(long, default_value_t = COMPILE_BUDGET_S, value_name = "S", value_parser = crate::seconds(0.0, false))]
    pub compile_budget: f64,
    /// Resident memory one compile may take, in MiB (the child of a small compile peaks at
    /// about 8).
    #[arg(long, default_value_t = COMPILE_MEMORY_MIB, value_name = "MIB", value_parser = crate::at_least::<u64>(1))]
    pub compile_memory: u64,
    /// Keep every run's directory under DIR (default: a temporary directory, removed).
    #[arg(long, value_name = "DIR")]
    pub keep_runs: Option<PathBuf>,
    /// Write the page and figures from a result saved with --json, without measuring.
    /// Several files, comma-separated, are one page: the first one's runs are read as the
    /// sweep, and the runs of the others join them (say, a sweep with `--link-delay`). It
    /// draws what was measured, so it takes no option that measures, nor --json.
    #[arg(long, value_name = "FILE", requires = "out", value_delimiter = ',',
          conflicts_with_all = MEASURING)]
    pub from_json: Vec<PathBuf>,
    /// Ping-pongs per path and pacing for the round-trip measurement (before and after);
    /// at least 10.
    #[arg(long, default_value_t = PINGS, value_parser = crate::at_least::<usize>(10))]
    pub pings: usize,
    /// Delays, comma-separated, that every message between two agents (tables up, choices
    /// down) waits before it is sent, as on a slower network: `0`, or a duration such as
    /// `2ms` (`uplan launch --faults delay=D`). Each delay is a series of its own; the page
    /// compares the delayed runs in *Slow links* and reads the undelayed ones everywhere else.
    #[arg(long, value_delimiter = ',', default_value = "0", value_parser = parse_link_delay, value_name = "D")]
    pub link_delay: Vec<u64>,
}

/// The options of a sweep that measures (what it measures, and whether it prints or keeps
/// it), which `--from-json` refuses: it draws what was measured already, and ignored them.
const MEASURING: [&str; 17] = [
    "agents",
    "coupling",
    "agent_tree",
    "levels",
    "family",
    "ticks",
    "tick_ms",
    "quick",
    "json",
    "seed",
    "links",
    "tries",
    "compile_budget",
    "compile_memory",
    "keep_runs",
    "pings",
    "link_delay",
];

/// Defaults of options that change what is measured, left out of the recorded command
/// when they hold ([`command_line`]).
const PINGS: usize = 200;
const COMPILE_BUDGET_S: f64 = 60.0;
const COMPILE_MEMORY_MIB: u64 = 4096;

/// One configuration.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Config {
    pub family: String,
    pub coupling: String,
    pub agents: usize,
    pub levels: u32,
    /// The agent tree's shape; results saved before the option existed ran balanced.
    #[serde(default)]
    pub agent_tree: GroupSplit,
    /// `--link-delay` of this run, µs: what every message between two agents waited
    /// before it was sent (0 in results saved before the option existed).
    #[serde(default)]
    pub link_delay_us: u64,
}

impl Config {
    /// The coupling, and the agent tree and the link delay when they are not the default.
    pub fn label(&self) -> String {
        let mut notes = Vec::new();
        if self.agent_tree != GroupSplit::Balanced {
            notes.push(self.agent_tree.name().to_string());
        }
        if self.link_delay_us > 0 {
            notes.push(format!("links +{}", delay_name(self.link_delay_us)));
        }
        match notes.is_empty() {
            true => self.coupling.clone(),
            false => format!("{} ({})", self.coupling, notes.join(", ")),
        }
    }
}

/// `--link-delay`'s items: `0`, or a duration with its unit, in µs.
fn parse_link_delay(s: &str) -> std::result::Result<u64, String> {
    if s.trim() == "0" {
        return Ok(0);
    }
    let d = uplan_agent::faults::duration(s).map_err(|e| format!("--link-delay: {e}"))?;
    u64::try_from(d.as_micros())
        .map_err(|_| format!("--link-delay: '{}' is too long", names::quote(s)))
}

/// A delay as `--link-delay` and `--faults` write it: `2ms`, `500us`.
pub fn delay_name(us: u64) -> String {
    if us.is_multiple_of(1000) {
        format!("{}ms", us / 1000)
    } else {
        format!("{us}us")
    }
}

/// What happened to one configuration, with everything measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    #[serde(flatten)]
    pub config: Config,
    pub status: Status,
    /// Why, when not `ran`.
    pub reason: Option<String>,
    pub sizes: Option<probe::Sizes>,
    pub run: Option<runner::Measured>,
    /// Ratios against this run's round-trip time and DPOP bound.
    pub derived: Option<Derived>,
}

/// How the measurement of one configuration ended; saved by these names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// Compiled and launched: the record has its sizes and its run.
    Ran,
    /// The compile overstayed the budget (`--compile-budget`).
    CompileTimeout,
    /// The compile's resident memory passed the budget (`--compile-memory`).
    CompileMemory,
    /// The generator or the compiler refused the configuration.
    CompileError,
    /// It compiled, but the launch failed or overstayed; the record has its sizes.
    RunFailed,
    /// Not tried: a smaller K of its series failed already.
    Skipped,
}

impl Status {
    /// Every status, in declaration order.
    #[cfg(test)]
    pub const ALL: [Status; 6] = [
        Status::Ran,
        Status::CompileTimeout,
        Status::CompileMemory,
        Status::CompileError,
        Status::RunFailed,
        Status::Skipped,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Status::Ran => "ran",
            Status::CompileTimeout => "compile-timeout",
            Status::CompileMemory => "compile-memory",
            Status::CompileError => "compile-error",
            Status::RunFailed => "run-failed",
            Status::Skipped => "skipped",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Ratios of a run that ran.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Derived {
    /// The round trip this run's ratios use, µs: its own ([`runner::Measured::rtt_p50_us`])
    /// when measured, else the sweep's pooled p50. (`--from-json` works every `Derived`
    /// out again; the defaults only let results saved before this field parse.)
    #[serde(default)]
    pub rtt_us: f64,
    /// 3 × agent-tree depth × that round trip, µs.
    pub latency_bound_us: f64,
    /// The same bound with the sweep's pooled round trip, µs.
    #[serde(default)]
    pub pooled_latency_bound_us: f64,
    /// Tick latency p50 and p99 ÷ (depth × RTT p50).
    pub latency_p50_per_depth_rtt: f64,
    pub latency_p99_per_depth_rtt: f64,
    /// Tick latency p99 within 3 × depth × RTT.
    pub latency_within_bound: bool,
    /// Tick latency p50 ÷ the centralized evaluation of one query.
    pub latency_per_central_eval: f64,
    /// Measured bytes per tick ÷ the DPOP bound: table messages, every agent-to-agent
    /// message, everything (world included). `None` with no tree edge. (The tables' cost
    /// arrays alone equal the bound: `Wire::tables_as_recomputed`.)
    pub tables_per_bound: Option<f64>,
    pub agent_to_agent_per_bound: Option<f64>,
    pub total_per_bound: Option<f64>,
}

/// The whole result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Scaling {
    pub command: String,
    pub cores: usize,
    pub release_build: bool,
    pub ticks: u64,
    pub seed: u64,
    pub tries: usize,
    pub compile_budget_s: f64,
    pub compile_memory_mib: u64,
    pub rtt: rtt::Rtt,
    pub runs: Vec<Record>,
    pub fits: Vec<report::Fit>,
    pub limits: Vec<report::Limit>,
    pub wall_s: f64,
    /// The agents' wire protocol ([`uplan_agent::wire::PROTOCOL`]); absent in results
    /// saved before it was recorded (protocol 3 and earlier).
    #[serde(default)]
    pub protocol: Option<u32>,
    /// `--links`; absent in results saved before it existed (all through the router).
    #[serde(default)]
    pub links: Option<Links>,
}

/// The most levels `-n` may ask for, and the largest n. Each level is a series of its own,
/// a compile and a run at every K, so this bounds how long a sweep can take, as
/// `MAX_TRIES` bounds a compile: a typo of a few more zeros is refused, not run for years
/// (nor, as `-n 1..4000000000` was, listed first in 16 GB). The commands that compile take
/// any n that the domain's costs allow (`-n 1664510` for `domains/paper.dom`); a sweep
/// goes nowhere near that.
pub const MAX_LEVELS: u32 = 1000;

/// Parse `-n`: `2`, `1,3` or `1..3`, levels from 1 to [`MAX_LEVELS`].
pub fn parse_levels(s: &str) -> std::result::Result<Vec<u32>, String> {
    let bad = || {
        format!(
            "-n '{}': expected N, N,M,... or A..B with levels of at least 1",
            names::quote(s)
        )
    };
    let too_many = |n: u32| {
        format!(
            "-n '{}': level {n} is too large; levels are at most {MAX_LEVELS}, each a \
             series of compiles and runs of its own",
            names::quote(s)
        )
    };
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (a, b) = match part.split_once("..") {
            Some((a, b)) => (a.trim(), b.trim().trim_start_matches('=')),
            None => (part, part),
        };
        let (a, b): (u32, u32) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        if a == 0 || b < a {
            return Err(bad());
        }
        if b > MAX_LEVELS {
            return Err(too_many(b));
        }
        out.extend(a..=b);
    }
    if out.is_empty() {
        return Err(bad());
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// The command line that reproduces this run, as the page quotes it: every option that
/// changes what is measured, when it is not the default.
fn command_line(a: &ScalingArgs, agents: &[usize], levels: &[u32], ticks: u64) -> String {
    let mut s = String::from("uplan bench scaling");
    if a.quick {
        s += " --quick";
    } else {
        let k: Vec<String> = agents.iter().map(|k| k.to_string()).collect();
        s += &format!(" --agents {}", k.join(","));
        let n: Vec<String> = levels.iter().map(|n| n.to_string()).collect();
        s += &format!(" -n {} --ticks {ticks}", n.join(","));
        // The round trip's pings set the yardstick every latency is put against.
        if a.pings != PINGS {
            s += &format!(" --pings {}", a.pings);
        }
    }
    s += &format!(" --coupling {}", a.coupling.join(","));
    if a.agent_tree != [GroupSplit::Balanced] {
        let t: Vec<&str> = a.agent_tree.iter().map(|t| t.name()).collect();
        s += &format!(" --agent-tree {}", t.join(","));
    }
    if a.family != "rovers" {
        s += &format!(" --family {}", a.family);
    }
    if let Some(t) = a.tick_ms {
        s += &format!(" --tick-ms {t}");
    }
    if a.seed != 0 {
        s += &format!(" --seed {}", a.seed);
    }
    if a.tries != 4 {
        s += &format!(" --tries {}", a.tries);
    }
    // The budget and the cap decide which configurations compile, and where a series
    // stops.
    if a.compile_budget != COMPILE_BUDGET_S {
        s += &format!(" --compile-budget {}", a.compile_budget);
    }
    if a.compile_memory != COMPILE_MEMORY_MIB {
        s += &format!(" --compile-memory {}", a.compile_memory);
    }
    if a.link_delay != [0] {
        let d: Vec<String> = a.link_delay.iter().map(|&d| delay_name(d)).collect();
        s += &format!(" --link-delay {}", d.join(","));
    }
    // Always written: the default changed once (router, then direct), and a stored
    // command must say which it ran with.
    s += &format!(" --links {}", a.links.name());
    if let Some(o) = &a.out {
        s += &format!(" --out {}", o.display());
    }
    s
}

/// A failure's reason, short: without source locations and log paths of a temporary
/// directory.
pub fn short_reason(why: &str) -> String {
    let mut s = why.to_string();
    while let Some(i) = s.find(" (log: ") {
        let end = s[i..].find(')').map_or(s.len(), |j| i + j + 1);
        s.replace_range(i..end, "");
    }
    uplan_agent::without_source_locations(&s).trim().to_string()
}

/// A scratch directory for the runs, removed at the end unless `--keep-runs`.
struct Scratch {
    dir: PathBuf,
    keep: bool,
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !self.keep {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// `uplan bench scaling`.
pub fn run(a: &ScalingArgs) -> Result<ExitCode> {
    if let Some(dir) = &a.out {
        crate::sink::refuse_non_directory("--out", dir)?;
    }
    if let (false, Some(dir)) = (a.from_json.is_empty(), &a.out) {
        let inputs: Vec<(&str, &Path)> = a
            .from_json
            .iter()
            .map(|f| ("--from-json", f.as_path()))
            .collect();
        crate::sink::refuse_same_files(&inputs, &[("--out", &dir.join("scaling.md"))])?;
        let result = saved::from_json(&a.from_json, dir)?;
        make_out_dirs(dir)?;
        write_docs(dir, &result)?;
        return Ok(ExitCode::SUCCESS);
    }
    let started = Instant::now();
    let (agents, levels, ticks) = if a.quick {
        (vec![1, 2, 4], vec![2], 5)
    } else {
        let mut k = a.agents.clone();
        k.sort_unstable();
        k.dedup();
        (k, parse_levels(&a.levels).map_err(Error::Invalid)?, a.ticks)
    };
    // An empty list cannot come through the command line; it is refused all the same.
    let outside = |k: usize| k == 0 || k > crate::gen::MAX_AGENTS;
    if let Some(k) = agents
        .iter()
        .copied()
        .find(|&k| outside(k))
        .or(agents.is_empty().then_some(0))
    {
        return Err(Error::Invalid(format!(
            "--agents {k}: each K must be between 1 and {} (as for uplan gen)",
            crate::gen::MAX_AGENTS
        )));
    }
    if ticks == 0 {
        return Err(Error::Invalid("--ticks must be at least 1".into()));
    }
    let couplings: Vec<Coupling> = a
        .coupling
        .iter()
        .map(|c| c.parse().map_err(Error::Invalid))
        .collect::<Result<_>>()?;
    if !crate::gen::FAMILIES.contains(&a.family.as_str()) {
        return Err(Error::Invalid(format!(
            "unknown domain family '{}' (expected one of: {})",
            names::quote(&a.family),
            crate::gen::FAMILIES.join(", ")
        )));
    }
    // Made now: a directory that cannot be made would otherwise lose the whole sweep.
    if let Some(dir) = &a.out {
        make_out_dirs(dir)?;
    }
    let exe = std::env::current_exe().map_err(|e| Error::io("the uplan executable", e))?;
    let scratch = match &a.keep_runs {
        Some(d) => Scratch {
            dir: d.clone(),
            keep: true,
        },
        None => Scratch {
            dir: std::env::temp_dir().join(format!("uplan-scaling-{}", std::process::id())),
            keep: false,
        },
    };
    std::fs::create_dir_all(&scratch.dir)
        .map_err(|e| Error::io(scratch.dir.display().to_string(), e))?;

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Error::io("tokio runtime", e))?;
    let env = runner::Env {
        exe: exe.clone(),
        ticks,
        tick_ms: a.tick_ms,
        seed: a.seed,
        tries: a.tries,
        budget: std::time::Duration::from_secs_f64(a.compile_budget),
        // No real cap is this large; saturating rather than wrapping keeps it none.
        memory_kib: a.compile_memory.saturating_mul(1024),
        links: a.links,
    };
    let pings = if a.quick { QUICK_PINGS } else { a.pings };
    say(&format!(
        "measuring the Zenoh round trip ({pings} pings per path)"
    ));
    let rtt_before = rt.block_on(rtt::measure(&exe, pings))?;
    let mut trees = a.agent_tree.clone();
    trees.sort_by_key(|&t| t != GroupSplit::Balanced);
    trees.dedup();
    let mut delays = a.link_delay.clone();
    delays.sort_unstable();
    delays.dedup();
    // One series per delay, coupling, tree and n, in that order; K grows within it.
    let mut series = Vec::new();
    for &d in &delays {
        for &c in &couplings {
            for &t in &trees {
                series.extend(levels.iter().map(|&n| (d, c, t, n)));
            }
        }
    }
    let mut runs = Vec::new();
    for (delay, coupling, tree, n) in series {
        let mut stop: Option<String> = None;
        for &k in &agents {
            let config = Config {
                family: a.family.clone(),
                coupling: coupling.name().to_string(),
                agents: k,
                levels: n,
                agent_tree: tree,
                link_delay_us: delay,
            };
            let record = match &stop {
                Some(why) => Record {
                    config,
                    status: Status::Skipped,
                    reason: Some(why.clone()),
                    sizes: None,
                    run: None,
                    derived: None,
                },
                None => {
                    let dir = scratch.dir.join(format!(
                        "{}-{}-{}-d{delay}-n{n}-k{k}",
                        a.family,
                        coupling,
                        tree.name()
                    ));
                    let mut r = rt.block_on(runner::configuration(&env, config, coupling, &dir));
                    r.reason = r.reason.as_deref().map(short_reason);
                    say(&runner::line(&r));
                    if r.status != Status::Ran {
                        stop = Some(format!("K = {k}: {}", r.status));
                    }
                    r
                }
            };
            runs.push(record);
        }
    }
    let rtt_after = rt.block_on(rtt::measure(&exe, pings))?;
    let rtt = rtt::Rtt::pooled(rtt_before, rtt_after);
    let mut result = Scaling {
        command: command_line(a, &agents, &levels, ticks),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        release_build: !cfg!(debug_assertions),
        ticks,
        seed: a.seed,
        tries: a.tries,
        compile_budget_s: a.compile_budget,
        compile_memory_mib: a.compile_memory,
        rtt,
        runs,
        fits: Vec::new(),
        limits: Vec::new(),
        wall_s: started.elapsed().as_secs_f64(),
        protocol: Some(uplan_agent::wire::PROTOCOL),
        links: Some(a.links),
    };
    result.work_out();
    // Printed first: pages that cannot be written must not lose what was measured.
    let printed = if a.json {
        let v: Value = serde_json::to_value(&result).expect("plain data");
        crate::sink::println(v)
    } else {
        crate::sink::print(report::table(&result))
    };
    crate::sink::both(printed, || match &a.out {
        Some(dir) => write_docs(dir, &result),
        None => Ok(()),
    })?;
    Ok(ExitCode::SUCCESS)
}

/// `--quick`'s pings per path for the round trip measured before and after the sweep.
const QUICK_PINGS: usize = 100;

/// Pings of the round trip measured after each run: about 1.5 s of pinging (the first
/// fifth warms up), a small price next to a run's compile and ticks.
pub const RUN_PINGS: usize = 60;

/// Progress on standard error (standard output is the result).
fn say(line: &str) {
    crate::sink::eprintln(format_args!("uplan: scaling: {line}"));
}

fn derive(r: &Record, rtt: &rtt::Rtt) -> Option<Derived> {
    let (s, m) = (r.sizes.as_ref()?, r.run.as_ref()?);
    let depth = s.depth as f64;
    // A delayed link adds its delay to every agent-to-agent message, twice a round trip.
    let delay_us = 2.0 * r.config.link_delay_us as f64;
    let rtt_us = m.rtt_p50_us.unwrap_or(rtt.p50_us) + delay_us;
    let unit = depth * rtt_us;
    let bound = m.dpop_bound_bytes_per_tick;
    let per = |x: f64| (bound > 0.0).then(|| x / bound);
    Some(Derived {
        rtt_us,
        latency_bound_us: 3.0 * unit,
        pooled_latency_bound_us: 3.0 * depth * (rtt.p50_us + delay_us),
        latency_p50_per_depth_rtt: m.tick_latency_us_p50 / unit,
        latency_p99_per_depth_rtt: m.tick_latency_us_p99 / unit,
        latency_within_bound: m.tick_latency_us_p99 <= 3.0 * unit,
        latency_per_central_eval: m.tick_latency_us_p50 * 1000.0 / s.central_ns_per_query.max(1.0),
        tables_per_bound: per(m.wire.table_bytes),
        agent_to_agent_per_bound: per(m.wire.table_bytes + m.wire.choice_bytes),
        total_per_bound: per(m.bytes_per_tick),
    })
}

impl Scaling {
    /// Work out what follows from the runs: each one's ratios, then the fits and limits,
    /// which describe the undelayed runs of the default tree (a flat one is compared on
    /// its own, a delayed one in *Slow links*). Worked out again for saved results too, so
    /// that one saved by an older version gets the fields it lacks, and one edited by hand
    /// cannot say what its runs do not.
    fn work_out(&mut self) {
        for r in &mut self.runs {
            r.derived = derive(r, &self.rtt);
        }
        let balanced = self.undelayed().balanced();
        self.fits = report::fits(&balanced.runs);
        self.limits = report::limits(&balanced.runs);
    }

    /// The result with its undelayed runs alone (`--link-delay 0`): what every section of
    /// the page but *Slow links* describes.
    pub fn undelayed(&self) -> Scaling {
        let mut s = self.clone();
        s.runs.retain(|r| r.config.link_delay_us == 0);
        s
    }

    /// The result with its balanced-tree runs alone: what every section of the page but
    /// the comparison of agent trees describes.
    pub fn balanced(&self) -> Scaling {
        let mut s = self.clone();
        s.runs
            .retain(|r| r.config.agent_tree == GroupSplit::Balanced);
        s
    }
}

/// Make `--out DIR` and `DIR/img` for [`write_docs`], before any work.
fn make_out_dirs(dir: &Path) -> Result<()> {
    crate::sink::make_directories("--out", dir, &["img"])
}

/// Write `dir/scaling.md` and the figures into `dir/img/` (made already), all replaced
/// together.
fn write_docs(dir: &Path, s: &Scaling) -> Result<()> {
    let img = dir.join("img");
    let mut batch = crate::sink::Batch::default();
    let figures = figures::draw_all(&img, s, &mut batch)?;
    let text = report::markdown(s, dir, &figures);
    batch.write(&dir.join("scaling.md"), text.as_bytes())?;
    batch.commit()
}

#[cfg(test)]
mod tests;
