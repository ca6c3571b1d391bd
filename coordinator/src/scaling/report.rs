//! The results of `bench scaling` as numbers and words: the linear fits of DNNF size
//! against K, the limits found, the text table, and the page `docs/scaling.md` (whose
//! claims, each checked against the runs, are in [`claims()`]).

use super::{Record, Scaling, Status};
use crate::launch::Links;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use uplan_compiler::dtree::GroupSplit;

mod claims;
pub(super) mod regression;
mod slow;
pub(super) mod trees;
use claims::claims;

/// Least-squares fit of total DNNF nodes against K for one coupling and n.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fit {
    pub coupling: String,
    pub levels: u32,
    pub points: usize,
    pub max_agents: usize,
    /// total nodes ≈ slope · K + intercept.
    pub slope: f64,
    pub intercept: f64,
    pub r2: f64,
    /// The largest |residual| ÷ the measured total.
    pub max_rel_residual: f64,
    /// Total nodes ÷ K: the smallest and the largest over K, and their ratio.
    pub per_agent_min: f64,
    pub per_agent_max: f64,
    pub per_agent_spread: f64,
}

/// How far one coupling and n went.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Limit {
    pub coupling: String,
    pub levels: u32,
    /// The largest K that compiled within the budget, and that also ran.
    pub largest_compiled: Option<usize>,
    pub largest_ran: Option<usize>,
    /// The first K that did not compile or run: K, status, reason.
    pub first_failure: Option<(usize, Status, String)>,
    pub largest_tried: usize,
}

fn series(runs: &[Record]) -> Vec<(String, u32)> {
    let mut keys: Vec<(String, u32)> = Vec::new();
    for r in runs {
        let k = (r.config.coupling.clone(), r.config.levels);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys
}

/// A least-squares line through `points`: (slope, intercept, R²).
pub fn least_squares(points: &[(f64, f64)]) -> (f64, f64, f64) {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let syy: f64 = points.iter().map(|p| (p.1 - my).powi(2)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let intercept = my - slope * mx;
    let res: f64 = points
        .iter()
        .map(|p| (p.1 - slope * p.0 - intercept).powi(2))
        .sum();
    let r2 = if syy > 0.0 { 1.0 - res / syy } else { 1.0 };
    (slope, intercept, r2)
}

/// Fits of total nodes against K, for every coupling and n with at least two compiled K.
pub fn fits(runs: &[Record]) -> Vec<Fit> {
    let mut out = Vec::new();
    for (coupling, levels) in series(runs) {
        let points: Vec<(f64, f64)> = runs
            .iter()
            .filter(|r| r.config.coupling == coupling && r.config.levels == levels)
            .filter_map(|r| {
                r.sizes
                    .as_ref()
                    .map(|s| (r.config.agents as f64, s.total_nodes as f64))
            })
            .collect();
        if points.len() < 2 {
            continue;
        }
        let (slope, intercept, r2) = least_squares(&points);
        let per: Vec<f64> = points.iter().map(|p| p.1 / p.0).collect();
        let lo = per.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = per.iter().copied().fold(0.0, f64::max);
        out.push(Fit {
            coupling,
            levels,
            points: points.len(),
            max_agents: points.iter().map(|p| p.0 as usize).max().unwrap_or(0),
            slope,
            intercept,
            r2,
            max_rel_residual: points
                .iter()
                .map(|p| ((p.1 - slope * p.0 - intercept) / p.1).abs())
                .fold(0.0, f64::max),
            per_agent_min: lo,
            per_agent_max: hi,
            per_agent_spread: hi / lo,
        });
    }
    out
}

/// The limits of every coupling and n.
pub fn limits(runs: &[Record]) -> Vec<Limit> {
    series(runs)
        .into_iter()
        .map(|(coupling, levels)| {
            let rs: Vec<&Record> = runs
                .iter()
                .filter(|r| r.config.coupling == coupling && r.config.levels == levels)
                .collect();
            let first_failure = rs
                .iter()
                .find(|r| r.status != Status::Ran && r.status != Status::Skipped)
                .map(|r| {
                    (
                        r.config.agents,
                        r.status,
                        r.reason.clone().unwrap_or_default(),
                    )
                });
            Limit {
                largest_compiled: rs
                    .iter()
                    .filter(|r| r.sizes.is_some())
                    .map(|r| r.config.agents)
                    .max(),
                largest_ran: rs
                    .iter()
                    .filter(|r| r.status == Status::Ran)
                    .map(|r| r.config.agents)
                    .max(),
                first_failure,
                largest_tried: rs
                    .iter()
                    .filter(|r| r.status != Status::Skipped)
                    .map(|r| r.config.agents)
                    .max()
                    .unwrap_or(0),
                coupling,
                levels,
            }
        })
        .collect()
}

fn mib(kib: f64) -> String {
    format!("{:.1}", kib / 1024.0)
}

fn ratio(x: Option<f64>) -> String {
    x.map_or("-".into(), |x| format!("{x:.2}"))
}

fn opt(x: Option<f64>, scale: f64) -> String {
    x.map_or("-".into(), |x| format!("{:.1}", x / scale))
}

/// Sizes: one row per configuration, failures included (Markdown).
fn size_rows(s: &Scaling) -> String {
    let mut t = String::from(
        "| coupling | n | K | status | depth | nodes | nodes/agent | max sep | \
         instances/edge (mean, max) | entries/edge (mean, max) | compile ms | central eval µs |\n|",
    );
    t += &"---|".repeat(12);
    t.push('\n');
    for r in &s.runs {
        let c = &r.config;
        let status = match &r.reason {
            Some(why) => format!("**{}**: {why}", r.status),
            None => r.status.to_string(),
        };
        let Some(z) = &r.sizes else {
            writeln!(
                t,
                "| {} | {} | {} | {status} | | | | | | | | |",
                c.label(),
                c.levels,
                c.agents
            )
            .unwrap();
            continue;
        };
        let mean_max = |e: &[usize]| match e.iter().max() {
            None => "-".to_string(),
            Some(max) => format!(
                "{:.1}, {max}",
                e.iter().sum::<usize>() as f64 / e.len() as f64
            ),
        };
        let (instances, entries) = (mean_max(&z.edge_instances), mean_max(&z.edge_entries));
        writeln!(
            t,
            "| {} | {} | {} | {status} | {} | {} | {:.1} | {} | {instances} | {entries} | {:.0} | \
             {:.1} |",
            c.label(),
            c.levels,
            c.agents,
            z.depth,
            z.total_nodes,
            z.total_nodes as f64 / c.agents as f64,
            z.max_separator,
            z.compile_ms,
            z.central_ns_per_query / 1000.0,
        )
        .unwrap();
    }
    t
}

/// Runs: one row per configuration that ran (Markdown).
fn run_rows(s: &Scaling) -> String {
    let mut t = String::from(
        "| coupling | n | K | depth | tick latency p50 / p99 µs | bound 3·D·RTT µs (RTT) | p99 ÷ D·RTT | \
         CPU ms/tick agents, launch | B/tick all | B/tick tables | DPOP bound B | tables ÷ bound | \
         envelope B/table | agent RSS MiB (mean, max) | ticks ok |\n|",
    );
    t += &"---|".repeat(15);
    t.push('\n');
    for r in &s.runs {
        let c = &r.config;
        let (Some(z), Some(m), Some(d)) = (&r.sizes, &r.run, &r.derived) else {
            continue;
        };
        let rss = &m.agent_rss_kib;
        let rss = match rss.iter().max() {
            None => "unavailable".to_string(),
            Some(&max) => format!(
                "{}, {}",
                mib(rss.iter().sum::<u64>() as f64 / rss.len() as f64),
                mib(max as f64)
            ),
        };
        let envelope = match m.wire.tables {
            0.0 => "-".to_string(),
            n => format!(
                "{:.0}",
                (m.wire.table_bytes - m.wire.table_payload_bytes) / n
            ),
        };
        writeln!(
            t,
            "| {} | {} | {} | {} | {:.0} / {:.0} | {:.0} ({:.0}) | {:.2} | {}, {} | {:.0} | {:.0} | {:.0} | \
             {} | {envelope} | {rss} | {}/{} |",
            c.label(),
            c.levels,
            c.agents,
            z.depth,
            m.tick_latency_us_p50,
            m.tick_latency_us_p99,
            d.latency_bound_us,
            d.rtt_us,
            d.latency_p99_per_depth_rtt,
            opt(m.agent_cpu_us_per_tick, 1000.0),
            opt(m.launch_cpu_us_per_tick, 1000.0),
            m.bytes_per_tick,
            m.wire.table_bytes,
            m.dpop_bound_bytes_per_tick,
            ratio(d.tables_per_bound),
            m.cost_matches,
            m.ticks,
        )
        .unwrap();
    }
    t
}

fn rows(s: &Scaling) -> String {
    format!("{}\n{}", size_rows(s), run_rows(s))
}

/// The text output of the command: the same table.
pub fn table(s: &Scaling) -> String {
    format!(
        "Zenoh round trip p50 {:.0} µs (p99 {:.0} µs) direct, {:.0} µs via the router, pings {} ms \
         apart; back to back {:.0} µs and {:.0} µs\n\n{}",
        s.rtt.p50_us,
        s.rtt.p99_us,
        s.rtt.via_router_p50_us,
        s.rtt.gap_ms,
        s.rtt.hot_p50_us,
        s.rtt.hot_via_router_p50_us,
        rows(s)
    )
}

fn ran<'a>(s: &'a Scaling, coupling: &str) -> impl Iterator<Item = &'a Record> + 'a {
    let coupling = coupling.to_string();
    s.runs
        .iter()
        .filter(move |r| r.config.coupling == coupling && r.status == Status::Ran)
}

/// Whether the runs linked parent and child directly (`--links direct`); results saved
/// before the option existed went through the router.
fn direct_links(s: &Scaling) -> bool {
    s.links == Some(Links::Direct)
}

/// How many ticks each run took, in the header's words: the undelayed runs' count, and the
/// delayed runs' where a merged page holds a sweep of another length (`--from-json a,b`).
fn ticks_per_run(all: &Scaling) -> String {
    let counts = |delayed: bool| -> std::collections::BTreeSet<u64> {
        all.runs
            .iter()
            .filter(|r| (r.config.link_delay_us > 0) == delayed)
            .filter_map(|r| Some(r.run.as_ref()?.ticks))
            .collect()
    };
    let words = |set: &std::collections::BTreeSet<u64>| {
        set.iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(" or ")
    };
    let (plain, slow) = (counts(false), counts(true));
    // A page of delayed runs alone reads as one sweep; so does one where no run ran.
    let head = if plain.is_empty() { &slow } else { &plain };
    if head.is_empty() {
        return format!("{} ticks per run", all.ticks);
    }
    match slow.is_empty() || slow == *head {
        true => format!("{} ticks per run", words(head)),
        false => format!(
            "{} ticks per run, {} with a link delay",
            words(head),
            words(&slow)
        ),
    }
}

/// The page written into `out` (`--out` as given), with the figures that were drawn
/// (`Err`: why none were). Every section but the comparison of agent trees reads the
/// balanced runs alone, and every section but *Slow links* the undelayed ones.
pub fn markdown(
    all: &Scaling,
    out: &std::path::Path,
    figures: &Result<super::figures::Figures, String>,
) -> String {
    let plain = &all.undelayed();
    let s = &plain.balanced();
    let mut t = String::new();
    writeln!(t, "# Scaling across agent counts, measured\n").unwrap();
    writeln!(
        t,
        "Generated by `{}` ({}, seed {}, tries {}, {} cores, {} build, {}, {}, \
         {:.0} s in all). Do not edit by hand; the figures in `{}/scaling-*` come from the same run.\n",
        s.command,
        ticks_per_run(all),
        s.seed,
        s.tries,
        s.cores,
        if s.release_build { "release" } else { "**debug**" },
        s.protocol.map_or("wire protocol 3 or earlier (not recorded)".to_string(), |p| {
            format!("wire protocol {p}")
        }),
        if direct_links(s) {
            "direct links between agents"
        } else {
            "agents linked through the router"
        },
        s.wall_s,
        out.join("img").display()
    )
    .unwrap();
    writeln!(
        t,
        "Every configuration is a domain of `uplan gen` compiled into one part per agent and run by \
         `uplan launch`: K `uplan-agent` processes on this host, one embedded Zenoh router. \
         The yardstick measured in the same run is the **Zenoh round trip between two processes**, \
         RTT: p50 **{:.0} µs** (p99 {:.0} µs; {:.0} µs before the runs, {:.0} µs after) from the \
         router's session to a client process and back, with pings {} ms apart — ticks, too, find \
         every process idle — and {:.0} µs (p99 {:.0} µs) from one client to another through the \
         router, two links each way. {} Back to back, the same round trips take {:.0} µs and \
         {:.0} µs: a hot path that no tick sees.\n",
        s.rtt.p50_us,
        s.rtt.p99_us,
        s.rtt.before_p50_us,
        s.rtt.after_p50_us,
        s.rtt.gap_ms,
        s.rtt.via_router_p50_us,
        s.rtt.via_router_p99_us,
        if direct_links(s) {
            "Here agents were linked directly: a table takes one link from child to parent, as \
             the first round trip does."
        } else {
            "That second one is the path of a table between two agents here: they were linked \
             through the router."
        },
        s.rtt.hot_p50_us,
        s.rtt.hot_via_router_p50_us
    )
    .unwrap();
    t += &claims(s);
    t += &trees::comparison(plain);
    t += &slow::section(all);
    t += "\n## Every configuration\n\n";
    t += COLUMNS;
    t += "\n### Sizes\n\n";
    t += &size_rows(s);
    t += "\n### Runs\n\n";
    match s.runs.iter().any(|r| r.derived.is_some()) {
        true => t += &run_rows(s),
        false => t += "No configuration ran.\n",
    }
    t += &limits_text(s);
    match figures {
        Ok(fs) => {
            t += "\n## Figures\n\n";
            for (stem, caption) in &fs.drawn {
                writeln!(
                    t,
                    "![{caption}](img/{stem}.svg)\n\n*{caption}* ([PNG](img/{stem}.png))\n"
                )
                .unwrap();
            }
            for line in &fs.left_out {
                writeln!(t, "{line}\n").unwrap();
            }
        }
        Err(why) => writeln!(t, "\n## Figures\n\nNot drawn: {why}\n").unwrap(),
    }
    t += METHOD;
    t
}

/// What a failure says bounds its series: a name, and what it means.
fn bound_of(status: Status, why: &str) -> (&'static str, &'static str) {
    match status {
        Status::CompileTimeout => ("compile time", ""),
        Status::CompileMemory => ("compile memory", ""),
        Status::CompileError if why.contains("entry points") => (
            "table size",
            "a part would need more than 65535 entries (its table to its parent)",
        ),
        Status::CompileError => ("the compiler refused it", ""),
        // Before a run's listening ports were chosen outside the ephemeral range, an
        // outgoing connection could take one: a port clash, not a limit of Zenoh.
        _ if why.contains("Address already in use") => (
            "a port clash",
            "a listening port was taken before its agent bound it",
        ),
        _ if why.contains("join") => ("Zenoh sessions", "agents could not join the router"),
        _ if why.contains("did not end") => ("time", "the run overstayed"),
        _ => ("the run failed", ""),
    }
}

/// A bound as the limits table shows it: its name, and what it means when that says more.
fn bound_text(status: Status, why: &str) -> String {
    match bound_of(status, why) {
        (name, "") => name.to_string(),
        (name, meaning) => format!("{name}: {meaning}"),
    }
}

fn limits_text(s: &Scaling) -> String {
    let mut t = format!(
        "\n## Where the limits are\n\nBudget: {} s and {} MiB for a compile (the launch then \
         compiles again); K agent processes on {} cores. A series stops at its first failure. \
         The middle columns describe the largest K that ran.\n\n\
         | coupling | n | largest K compiled | largest K run | compile s | nodes | max entries/edge | \
         max sep | agent RSS max MiB | launch RSS MiB | tick latency p50 ms | first failure | bound |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        s.compile_budget_s, s.compile_memory_mib, s.cores
    );
    for l in &s.limits {
        let show = |k: Option<usize>| k.map_or("-".into(), |k| k.to_string());
        let (fail, bound) = match &l.first_failure {
            Some((k, status, why)) => (
                format!("K = {k}: {status} ({why})"),
                bound_text(*status, why),
            ),
            None => (
                format!("none up to K = {}", l.largest_tried),
                "not reached".to_string(),
            ),
        };
        let best = s.runs.iter().find(|r| {
            r.config.coupling == l.coupling
                && r.config.levels == l.levels
                && Some(r.config.agents) == l.largest_ran
        });
        let cells = match best.and_then(|r| Some((r.sizes.as_ref()?, r.run.as_ref()?))) {
            Some((z, m)) => format!(
                "{:.1} | {} | {} | {} | {} | {} | {:.1}",
                z.compile_ms / 1000.0,
                z.total_nodes,
                z.edge_entries
                    .iter()
                    .max()
                    .map_or("-".into(), |e| e.to_string()),
                z.max_separator,
                m.agent_rss_kib
                    .iter()
                    .max()
                    .map_or("-".into(), |&k| mib(k as f64)),
                m.launch_rss_kib.map_or("-".into(), |k| mib(k as f64)),
                m.tick_latency_us_p50 / 1000.0
            ),
            None => "| | | | | |".to_string(),
        };
        writeln!(
            t,
            "| {} | {} | {} | {} | {cells} | {fail} | {bound} |",
            l.coupling,
            l.levels,
            show(l.largest_compiled),
            show(l.largest_ran)
        )
        .unwrap();
    }
    t += &limits_summary(s);
    t
}

/// The limits table in words: which bounds were met, which were not.
fn limits_summary(s: &Scaling) -> String {
    let mut met: Vec<(String, Vec<String>)> = Vec::new();
    for l in &s.limits {
        let Some((k, status, why)) = &l.first_failure else {
            continue;
        };
        let bound = bound_of(*status, why).0.to_string();
        let at = format!("{} n = {} at K = {k}", l.coupling, l.levels);
        match met.iter_mut().find(|(b, _)| *b == bound) {
            Some((_, v)) => v.push(at),
            None => met.push((bound, vec![at])),
        }
    }
    let runs: Vec<&super::runner::Measured> =
        s.runs.iter().filter_map(|r| r.run.as_ref()).collect();
    let agent_rss = runs
        .iter()
        .flat_map(|m| m.agent_rss_kib.iter().copied())
        .max();
    // The launch's peak, and the compile probe's peak in that same run: the launch
    // compiles the distribution before it starts the agents, so the two are close when
    // the compile is what takes the memory.
    let launch_rss = s
        .runs
        .iter()
        .filter_map(|r| Some((r.run.as_ref()?.launch_rss_kib?, r.sizes.as_ref())))
        .max_by_key(|&(k, _)| k);
    let most = s
        .runs
        .iter()
        .filter(|r| r.status == Status::Ran)
        .map(|r| r.config.agents)
        .max()
        .unwrap_or(0);
    let mut t = String::from(
        "
",
    );
    if met.is_empty() {
        t += "No series met a bound within the agent counts tried. ";
    } else {
        let parts: Vec<String> = met
            .iter()
            .map(|(b, v)| format!("**{b}** ({})", v.join("; ")))
            .collect();
        t += &format!("The bounds met: {}. ", parts.join(", "));
    }
    let not_met: Vec<&str> = ["compile memory", "Zenoh sessions"]
        .into_iter()
        .filter(|b| !met.iter().any(|(m, _)| m == b))
        .collect();
    if !not_met.is_empty() {
        t += &format!(
            "Not met: {} — up to K = {most} agent processes joined one router in every run, the \
             largest agent used {} MiB and the largest launch (world, router, the whole plan) \
             {} MiB{}. ",
            not_met.join(", "),
            agent_rss.map_or("-".into(), |k| mib(k as f64)),
            launch_rss.map_or("-".into(), |(k, _)| mib(k as f64)),
            match launch_rss.and_then(|(_, z)| z?.peak_rss_kib) {
                Some(k) => format!(
                    ", where compiling the same distribution alone peaked at {} MiB: the \
                     launch compiles it before it starts the agents",
                    mib(k as f64)
                ),
                None => String::new(),
            },
        );
    }
    t += &separator_widths(s);
    t
}

/// The widest agent-tree edge separator of each coupling and n, over the K that compiled
/// with the balanced tree: what the coupling makes the agents share.
fn separator_widths(s: &Scaling) -> String {
    let mut couplings: Vec<String> = Vec::new();
    let mut levels: Vec<u32> = Vec::new();
    for r in &s.runs {
        if !couplings.contains(&r.config.coupling) {
            couplings.push(r.config.coupling.clone());
        }
        if !levels.contains(&r.config.levels) {
            levels.push(r.config.levels);
        }
    }
    levels.sort_unstable();
    let mut per_coupling = Vec::new();
    for c in &couplings {
        let mut per_n = Vec::new();
        for &n in &levels {
            let widths: Vec<usize> = s
                .runs
                .iter()
                .filter(|r| {
                    r.config.coupling == *c
                        && r.config.levels == n
                        && r.config.agents >= 2
                        && r.config.agent_tree == GroupSplit::Balanced
                })
                .filter_map(|r| Some(r.sizes.as_ref()?.max_separator))
                .collect();
            let (Some(lo), Some(hi)) = (widths.iter().min(), widths.iter().max()) else {
                continue;
            };
            per_n.push(match lo == hi {
                true => format!("n = {n}: {lo}"),
                false => format!("n = {n}: {lo} to {hi}"),
            });
        }
        if !per_n.is_empty() {
            per_coupling.push(format!("{c}, {}", per_n.join(", ")));
        }
    }
    format!(
        "Compile time and table size grow with the width of the separators between agents \
         (*max sep*), which the coupling and n set. Over the K ≥ 2 that compiled (balanced \
         tree), the widest edge separator, in variables: {}. Independent agents share \
         nothing; a chain passes one agent's shared state to the next, and a middle segment \
         of the balanced tree meets the rest at both its ends; the star's spokes meet the \
         hub's resource through one node of its write tree per level (docs/design.md, \
         *Write trees*).\n",
        per_coupling.join("; ")
    )
}

const COLUMNS: &str = "*nodes*: DNNF nodes summed over the agents' parts; *max sep*: the widest \
separator of an agent-tree edge, in variables; *instances/edge*: the separator instances of the \
tree edges that the parent reached, the rows of DPOP's table; *entries/edge*: the entries of \
the table each child sends, one per distinct DNNF among its instances; *central eval*: one \
evaluation of the same plan, centralized, in this process; *tick latency*: from the world publishing a tick to the last agent's decision \
arriving (summary.json's `tick_latency_us_*`); *CPU ms/tick*: user + system time of all agent \
processes together, and of the launch process (world and router), per tick, sampled from \
/proc at 10 ms resolution over the ticks, less what the same processes use while idle between \
ticks (\"-\": too little to tell); *B/tick all*: every message of the run \
(summary.json's `bytes_sent` ÷ ticks: ticks, tables, choices, decisions, the final Stop); *B/tick \
tables*: table messages, as the agents counted them; *DPOP bound*: see above; *envelope*: \
the bytes of a table message around its costs; *agent RSS*: peak resident memory (VmHWM) \
per agent process; *ticks ok*: ticks coordinated with the joint cost equal to the centralized \
evaluation's.\n";

const METHOD: &str = "## How it is measured

- Domains: `uplan gen FAMILY --agents K --coupling C --seed S`. The run's query comes from a
  random state and a random n-level walk of non-interfering actions; the goal is what the walk
  changed, so tick 0 has an n-level plan that makes the agents coordinate.
- Compile: a child process compiles the distribution as `uplan launch` does (same seed and
  tries; the fingerprints are compared) and is killed at the time budget or the memory cap.
- Run: the real `uplan launch` with `--tick-ms max(50, 8·K)` (K processes share the cores; the
  agents' deadline is half the tick), K `uplan-agent` processes, one embedded router. Messages
  and bytes by kind are what each sender counted (summary.json): a listener to every message
  would cost the router a delivery and this process a decode of each, on the same cores, and
  slow down what it measures. A passive Zenoh client receives the world's ticks alone, to time
  the CPU accounting.
- Memory: summary.json's `agent_peak_rss_kib` when the launch writes it, else VmHWM sampled from
  /proc every 50 ms while the agents run.
- Round trip: before and after all runs (the pooled RTT above), and again right after each run
  (60 paced pings, the *RTT* in a run's bound column): a shared host's load comes and goes, and
  a run's bound should see the host as that run did.
- No test asserts a time. `tests/tests/scaling.rs` runs `--quick` and asserts the structural
  claims: every tick coordinated at the centralized cost, linear size for independent agents,
  the tables' costs equal to the recomputed tables and no more than the DPOP bound, with at
  most 24 bytes of envelope each.
";

#[cfg(test)]
mod tests {
    use super::bound_of;
    use crate::scaling::Status;

    #[test]
    fn a_failure_is_put_down_to_what_stopped_it() {
        let clash = "uplan launch: agent 'a41' exited before joining the run: cannot join \
                     Zenoh: Can not create a new TCP listener: Address already in use (os error 98)";
        assert_eq!(bound_of(Status::RunFailed, clash).0, "a port clash");
        let join = "uplan launch: agent a9 did not join within 42000 ms (log: logs/a9.log)";
        assert_eq!(bound_of(Status::RunFailed, join).0, "Zenoh sessions");
        let table = "uplan: a part needs more than 65535 entry points";
        assert_eq!(bound_of(Status::CompileError, table).0, "table size");
        assert_eq!(bound_of(Status::CompileTimeout, "").0, "compile time");
    }
}
