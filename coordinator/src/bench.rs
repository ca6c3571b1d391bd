//! `uplan bench`: measurements that hold on a shared, noisy machine because each one is a
//! ratio against a baseline measured in the same run.
//!
//! * `bench eval` times the DNNF evaluator against the online search baseline on the same
//!   random queries, and checks on the way that both find the same optimal cost.
//! * `bench table1` compiles the paper's Table 1 domains for n = 1..4, with and without
//!   leaf omission, and writes the comparison with the paper's node counts.

use crate::input::{load, read_domain};
use crate::output::peak_rss_kib;
use crate::SourceArgs;
use clap::Subcommand;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::domain::{Domain, Semantics};
use uplan_compiler::eval::Evaluator;
use uplan_compiler::prune;
use uplan_compiler::query::{Answer, Query};
use uplan_compiler::universal::UniversalPlan;
use uplan_compiler::{Error, Result};

/// The defaults of the page commands' options, which a page's quoted command leaves out.
const QUERIES: usize = 200;
const REPORT_SEARCH_BUDGET: f64 = 5.0;
const PAGE_TRIES: usize = 4;
const DOMAINS: &str = "domains";

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Time K random queries with the DNNF evaluator and with online search.
    #[command(
        after_help = "Example:\n  cargo run --release -p uplan -- bench eval domains/3blocks.dom -n 4"
    )]
    Eval {
        #[command(flatten)]
        source: SourceArgs,
        /// How many random queries (1 to 1000000).
        #[arg(long = "queries", default_value_t = QUERIES, value_parser = crate::between::<usize>(1, crate::MAX_QUERIES))]
        count: usize,
        /// Seed of the random queries.
        #[arg(long, default_value_t = 1)]
        query_seed: u64,
        /// Seconds the search baseline may take at most (it answers a prefix of the queries).
        #[arg(long, default_value_t = 10.0, value_parser = crate::seconds(0.0, true))]
        search_budget: f64,
        /// Print the measurements as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The page docs/performance.md: `bench eval` on every Table 1 domain, n = 1..4
    /// (`--out docs/performance.md` regenerates it).
    Report {
        /// The folder with the Table 1 domains (robot.dom, ..., 3blocks.dom).
        #[arg(long, default_value = DOMAINS)]
        domains: PathBuf,
        /// Where to write the page (standard output when absent).
        #[arg(long)]
        out: Option<PathBuf>,
        /// How many random queries per row (1 to 1000000).
        #[arg(long = "queries", default_value_t = QUERIES, value_parser = crate::between::<usize>(1, crate::MAX_QUERIES))]
        count: usize,
        /// Seconds the search baseline may take per row.
        #[arg(long, default_value_t = REPORT_SEARCH_BUDGET, value_parser = crate::seconds(0.0, true))]
        search_budget: f64,
    },
    /// Regenerate docs/coverage.md: state-space coverage and failure signals against n
    /// (the paper's Figure 1).
    Coverage(crate::executive::CoverageArgs),
    /// Distributed runs across agent counts: docs/scaling.md and its plots.
    #[command(after_help = crate::scaling::EXAMPLES)]
    Scaling(crate::scaling::ScalingArgs),
    /// Compile one scaling configuration and print its sizes (used by `bench scaling`).
    #[command(hide = true, name = "scaling-compile")]
    ScalingCompile(crate::scaling::CompileArgs),
    /// Answer Zenoh pings (used by `bench scaling` to measure the round trip).
    #[command(hide = true, name = "rtt-echo")]
    RttEcho(crate::scaling::RttEchoArgs),
    /// The page docs/agents.md: aligned versus unaligned partitions (`--out
    /// docs/agents.md` regenerates it).
    Agents {
        /// The folder with rovers.dom, workshop2.dom and satellites.dom.
        #[arg(long, default_value = DOMAINS)]
        domains: PathBuf,
        /// Where to write the page (standard output when absent).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Dtrees to try per compilation (1 to 1000000).
        #[arg(long, default_value_t = PAGE_TRIES, value_parser = crate::between::<usize>(1, crate::MAX_TRIES))]
        tries: usize,
        /// Seed of the partitioning.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// The comparison with the paper's Table 1 (`--out docs/table1.md` regenerates
    /// docs/table1.md).
    Table1 {
        /// The folder with robot.dom, refuel.dom, coffee.dom, wkshop.dom, 3blocks-star.dom
        /// and 3blocks.dom.
        #[arg(long, default_value = DOMAINS)]
        domains: PathBuf,
        /// Where to write the Markdown table (standard output when absent).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Dtrees to try per compilation (1 to 1000000).
        #[arg(long, default_value_t = PAGE_TRIES, value_parser = crate::between::<usize>(1, crate::MAX_TRIES))]
        tries: usize,
        /// Seed of the partitioning.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

pub fn run(cmd: BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Coverage(args) => crate::executive::coverage(&args),
        BenchCommand::Scaling(args) => crate::scaling::run(&args),
        BenchCommand::ScalingCompile(args) => crate::scaling::compile_probe(&args),
        BenchCommand::RttEcho(args) => crate::scaling::rtt_echo(&args),
        BenchCommand::Eval {
            source,
            count,
            query_seed,
            search_budget,
            json,
        } => {
            let plan = load(&source)?;
            let r = bench_eval(
                &plan,
                count,
                query_seed,
                Duration::from_secs_f64(search_budget),
            );
            if json {
                crate::sink::println(&r)?;
            } else {
                crate::sink::print(eval_text(&r))?;
            }
            Ok(agreement(r["mismatches"].as_u64().unwrap_or(u64::MAX)))
        }
        BenchCommand::Report {
            domains,
            out,
            count,
            search_budget,
        } => {
            refuse_overwriting(&out, &domains, PAPER.iter().map(|p| p.0))?;
            let command = typed(
                "uplan bench report",
                &[
                    ("--domains", shown(&domains), DOMAINS.into()),
                    ("--queries", count.to_string(), QUERIES.to_string()),
                    (
                        "--search-budget",
                        search_budget.to_string(),
                        REPORT_SEARCH_BUDGET.to_string(),
                    ),
                ],
                &out,
            );
            let (text, mismatches) = report(
                &command,
                &domains,
                count,
                Duration::from_secs_f64(search_budget),
            )?;
            // The page is written either way: it shows where the engines disagreed.
            emit(out, &text)?;
            Ok(agreement(mismatches))
        }
        BenchCommand::Agents {
            domains,
            out,
            tries,
            seed,
        } => {
            let names = ["rovers.dom", "workshop2.dom", "satellites.dom"];
            refuse_overwriting(&out, &domains, names)?;
            let command = typed_with_tries("uplan bench agents", &domains, tries, seed, &out);
            let text = crate::alignment::report(&command, &domains, &names, tries, seed)?;
            emit(out, &text)?;
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Table1 {
            domains,
            out,
            tries,
            seed,
        } => {
            refuse_overwriting(&out, &domains, PAPER.iter().map(|p| p.0))?;
            let command = typed_with_tries("uplan bench table1", &domains, tries, seed, &out);
            let text = table1(&command, &domains, tries, seed)?;
            emit(out, &text)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A word as a POSIX shell would need it typed: as it is when it is plain, else quoted.
pub fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=,".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The command that made a page, as it would be typed, for the page to quote: `base`,
/// each option whose value is not its default, and `--out` when the page was written.
fn typed(base: &str, options: &[(&str, String, String)], out: &Option<PathBuf>) -> String {
    let mut c = base.to_string();
    for (name, value, default) in options {
        if value != default {
            write!(c, " {name} {}", shell_word(value)).unwrap();
        }
    }
    if let Some(out) = out {
        write!(c, " --out {}", shell_word(&out.display().to_string())).unwrap();
    }
    c
}

/// [`typed`] for the pages of `--domains`, `--tries` and `--seed` (agents, table1).
fn typed_with_tries(
    base: &str,
    domains: &Path,
    tries: usize,
    seed: u64,
    out: &Option<PathBuf>,
) -> String {
    let options = [
        ("--domains", shown(domains), DOMAINS.into()),
        ("--tries", tries.to_string(), PAGE_TRIES.to_string()),
        ("--seed", seed.to_string(), "0".into()),
    ];
    typed(base, &options, out)
}

fn shown(path: &Path) -> String {
    path.display().to_string()
}

/// Exit status 1, said on standard error, when the two engines gave different optimal
/// costs for `mismatches` queries: a bug in one of them.
fn agreement(mismatches: u64) -> ExitCode {
    if mismatches == 0 {
        return ExitCode::SUCCESS;
    }
    crate::sink::eprintln(format_args!(
        "uplan: the engines disagree on {mismatches} queries; this is a bug"
    ));
    ExitCode::from(1)
}

/// Random queries, uniformly: a uniform complete state, and a goal that names each
/// variable with probability ½, with a uniform value.
pub fn random_queries(domain: &Domain, count: usize, seed: u64) -> Vec<Query> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| Query::random(domain, 0.5, &mut rng))
        .collect()
}

fn bench_eval(
    plan: &UniversalPlan,
    count: usize,
    seed: u64,
    budget: Duration,
) -> serde_json::Value {
    let queries = random_queries(&plan.domain, count, seed);
    let mut eval = plan.evaluator();
    // Warm up, and keep the answers for the agreement check.
    let dnnf_answers: Vec<u64> = queries
        .iter()
        .map(|q| match eval.evaluate(q) {
            Answer::Plan(p) => p.combined,
            Answer::Unreachable => u64::MAX,
        })
        .collect();
    let dnnf_ns = evaluator_ns(&mut eval, &queries, Duration::from_millis(300));

    // Search time varies with the query, so each one is timed: a real-time executive is
    // bounded by the slowest answer, not the mean.
    let search = plan.search();
    let start = Instant::now();
    let mut searched = 0usize;
    let mut mismatches = 0usize;
    let mut each: Vec<f64> = Vec::with_capacity(queries.len());
    for (q, &want) in queries.iter().zip(&dnnf_answers) {
        // The answer is made and dropped inside the timer, as the evaluator's are.
        let t = Instant::now();
        let got = match search.answer(q) {
            Answer::Plan(p) => p.combined,
            Answer::Unreachable => u64::MAX,
        };
        each.push(t.elapsed().as_nanos() as f64);
        if got != want {
            mismatches += 1;
        }
        searched += 1;
        if start.elapsed() > budget {
            break;
        }
    }
    // The mean of the same timings as the p99 and the maximum, never above the maximum.
    let search_ns = each.iter().sum::<f64>() / searched as f64;
    each.sort_by(f64::total_cmp);
    let search_p99 = each[((each.len() as f64 * 0.99) as usize).min(each.len() - 1)];
    let search_max = *each.last().unwrap();
    let edges = plan.stats.edges.max(1);
    json!({
        "domain": plan.domain.name,
        "levels": plan.levels(),
        "semantics": plan.semantics().name(),
        "nodes": plan.stats.nodes,
        "edges": plan.stats.edges,
        "queries": queries.len(),
        "reachable": dnnf_answers.iter().filter(|&&c| c != u64::MAX).count(),
        "searched": searched,
        "dnnf_ns_per_query": dnnf_ns,
        "search_ns_per_query": search_ns,
        "dnnf_ns_per_edge": dnnf_ns / edges as f64,
        "search_p99_ns": search_p99,
        "search_max_ns": search_max,
        "speedup": search_ns / dnnf_ns,
        "speedup_p99": search_p99 / dnnf_ns,
        "mismatches": mismatches,
        "release_build": !cfg!(debug_assertions),
        "peak_rss_kib": peak_rss_kib(),
    })
}

/// `bench eval`'s result for people.
fn eval_text(r: &serde_json::Value) -> String {
    let mut s = String::new();
    if r["release_build"] == false {
        s.push_str("note: a debug build; measure with cargo run --release\n");
    }
    writeln!(
        s,
        "{} n={} ({}): {} nodes, {} edges; {} queries ({} reachable)",
        r["domain"].as_str().unwrap_or("-"),
        r["levels"],
        r["semantics"].as_str().unwrap_or(""),
        r["nodes"],
        r["edges"],
        r["queries"],
        r["reachable"]
    )
    .unwrap();
    writeln!(
        s,
        "  dnnf    {:>12.0} ns/query  ({:.2} ns/edge)",
        r["dnnf_ns_per_query"].as_f64().unwrap_or(0.0),
        r["dnnf_ns_per_edge"].as_f64().unwrap_or(0.0)
    )
    .unwrap();
    writeln!(
        s,
        "  search  {:>12.0} ns/query  (p99 {:.0} ns, max {:.0} ns, over {} queries)",
        r["search_ns_per_query"].as_f64().unwrap_or(0.0),
        r["search_p99_ns"].as_f64().unwrap_or(0.0),
        r["search_max_ns"].as_f64().unwrap_or(0.0),
        r["searched"]
    )
    .unwrap();
    writeln!(
        s,
        "  speed-up {:.1}x on the mean, {:.1}x on the p99 search; engines disagree on {} queries",
        r["speedup"].as_f64().unwrap_or(0.0),
        r["speedup_p99"].as_f64().unwrap_or(0.0),
        r["mismatches"]
    )
    .unwrap();
    s
}

/// The page, and how many queries the engines disagreed on over all its rows.
fn report(command: &str, dir: &Path, count: usize, budget: Duration) -> Result<(String, u64)> {
    let mut t = format!(
        "# Evaluation speed, measured\n\n\
         Generated by `{command}` (a release build; each row times the DNNF evaluator and the \
         Dijkstra search baseline on the same uniformly random queries, in the same run). Do \
         not edit by hand.\n\n",
    );
    if cfg!(debug_assertions) {
        t.push_str("**Warning: measured with a debug build.**\n\n");
    }
    t.push_str(
        "| domain | n | nodes | edges | reachable | dnnf ns/query | ns/edge | search ns/query | search p99 ns | speed-up (mean) | speed-up (p99) | disagree |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut pruned_rows = String::new();
    let mut mismatches = 0;
    for (file, name, ..) in PAPER {
        let domain = read_domain(&dir.join(file))?;
        for n in 1..=4u32 {
            let mut plan = UniversalPlan::compile(
                domain.clone(),
                n,
                Semantics::Forall,
                &CompileOptions::default(),
            )?;
            let r = bench_eval(&plan, count, 1, budget);
            mismatches += r["mismatches"].as_u64().unwrap_or(1);
            let f = |k: &str| r[k].as_f64().unwrap_or(0.0);
            writeln!(
                t,
                "| {name} | {n} | {} | {} | {}/{} | {:.0} | {:.2} | {:.0} | {:.0} | {:.1}x | {:.1}x | {} |",
                r["nodes"], r["edges"], r["reachable"], r["queries"],
                f("dnnf_ns_per_query"), f("dnnf_ns_per_edge"), f("search_ns_per_query"),
                f("search_p99_ns"), f("speedup"), f("speedup_p99"), r["mismatches"]
            )
            .unwrap();
            // The same plan with what no query selects removed, timed afresh against the
            // same queries (and a fresh search baseline, in the same run).
            let t0 = Instant::now();
            prune::prune_unselected(&mut plan)?;
            let prune_s = t0.elapsed().as_secs_f64();
            let p = bench_eval(&plan, count, 1, budget);
            mismatches += p["mismatches"].as_u64().unwrap_or(1);
            let g = |k: &str| p[k].as_f64().unwrap_or(0.0);
            writeln!(
                pruned_rows,
                "| {name} | {n} | {} → {} | {} → {} | {:.1} | {:.0} | {:.1}x | {:.1}x | {} |",
                r["nodes"],
                p["nodes"],
                r["edges"],
                p["edges"],
                prune_s,
                g("dnnf_ns_per_query"),
                g("speedup"),
                g("speedup_p99"),
                p["mismatches"]
            )
            .unwrap();
        }
    }
    t.push_str(
        "\n## With `--prune-unselected`\n\n\
         The same plans after removing every node and OR edge that no query's drill-down takes \
         (the paper's *Future Work*; `compiler/src/prune.rs`), found by running all \
         states × partial goals. Every answer is unchanged (tested exhaustively); the speed-up \
         is measured again in the same way.\n\n\
         | domain | n | nodes | edges | pruning s | dnnf ns/query | speed-up (mean) | speed-up (p99) | disagree |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    t.push_str(&pruned_rows);
    t.push_str(PERFORMANCE_NOTES);
    Ok((t, mismatches))
}

const PERFORMANCE_NOTES: &str = "
## Reading the numbers

- The evaluator's time is the same for every query: one pass over the edges (gates
  grouped by height, kind and arity; docs/design.md, *Evaluation*), then a drill-down. The search baseline's time depends on the query: it stops at the first goal
  state it pops, so easy queries are fast, and unreachable ones explore every (level,
  state) pair. A real-time executive is bounded by its slowest answer, hence the p99 column.
- Uniformly random states ignore the domains' physical invariants (in 3blocks all but 13
  of the 216 states are no real arrangement of blocks, and a quarter of them allow no move
  at all); search is cheap on them. The ratio is a property of the query mix as much as of
  the engines.
- `disagree` counts queries on which the two engines' optimal combined costs differ; it
  must be 0 (the command fails otherwise).
- Pruning removes up to about a third of the edges at n = 3, 4 (never-selected later-level
  actions, as the paper's Future Work predicts) and the query time follows the edges. It
  does not close the gap to a 100× speed-up on 3blocks: at 1–3 ns per edge, 5000 edges
  are 5–15 µs, while search answers these random queries in tens of µs on the mean.
- The machine is shared: compare the ratios within a row, not times across runs.
";

/// The paper's Table 1: domain file, name, vars, ops, nodes for n = 1..4.
const PAPER: [(&str, &str, usize, usize, [usize; 4]); 6] = [
    ("robot.dom", "Robot", 3, 4, [40, 59, 89, 115]),
    ("refuel.dom", "Refuel", 4, 7, [58, 82, 163, 282]),
    ("coffee.dom", "Coffee", 4, 8, [73, 208, 568, 1102]),
    ("wkshop.dom", "Wkshop", 5, 9, [94, 239, 428, 718]),
    (
        "3blocks-star.dom",
        "3blocks*",
        6,
        12,
        [226, 1156, 1960, 2799],
    ),
    ("3blocks.dom", "3blocks", 6, 18, [491, 1898, 3006, 4155]),
];

fn table1(command: &str, dir: &Path, tries: usize, seed: u64) -> Result<String> {
    let mut rows = String::new();
    let mut summary = Vec::new();
    for (file, name, vars, ops, paper) in PAPER {
        let domain = read_domain(&dir.join(file))?;
        if domain.variables.len() != vars || domain.operators.len() != ops {
            return Err(Error::Invalid(format!(
                "{file}: Table 1 needs {vars} variables and {ops} operators, found {} and {}",
                domain.variables.len(),
                domain.operators.len()
            )));
        }
        for n in 1..=4u32 {
            let mut cells = Vec::new();
            for keep in [false, true] {
                let opts = CompileOptions {
                    keep_zero_leaves: keep,
                    tries,
                    seed,
                    ..Default::default()
                };
                let p = UniversalPlan::compile(domain.clone(), n, Semantics::Forall, &opts)?;
                cells.push(p.stats);
            }
            let (omit, keep) = (&cells[0], &cells[1]);
            let ratio = omit.nodes as f64 / paper[n as usize - 1] as f64;
            summary.push((name, n, ratio));
            writeln!(
                rows,
                "| {name} | {vars} | {ops} | {n} | {} | **{}** | {} | {:.2} | {} | {} | {:.0}% | {} | {:.1} |",
                paper[n as usize - 1],
                omit.nodes,
                omit.edges,
                ratio,
                keep.nodes,
                keep.edges,
                100.0 * (1.0 - omit.nodes as f64 / keep.nodes as f64),
                omit.max_separator,
                omit.compile_ms,
            )
            .unwrap();
        }
    }
    let mut text = String::new();
    writeln!(text, "# The paper's Table 1, measured\n").unwrap();
    writeln!(
        text,
        "Generated by `{command}` (tries = {tries}, seed = {seed}, forall semantics, release \
         build recommended). Do not edit by hand.\n"
    )
    .unwrap();
    writeln!(
        text,
        "*paper* is the node count in Barrett's Table 1. *nodes* and *edges* are ours with \
         leaf omission (the default, as in the paper); *kept* columns are with \
         `--keep-zero-leaves`. *ratio* is ours ÷ paper. *saved* is the node saving of leaf \
         omission. Nodes count every node of the DAG, literal leaves and constants included.\n"
    )
    .unwrap();
    writeln!(text, "| domain | vars | ops | n | paper | nodes | edges | ratio | kept nodes | kept edges | saved | max sep | compile ms |").unwrap();
    writeln!(
        text,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    .unwrap();
    text.push_str(&rows);
    let at_n4: Vec<String> = summary
        .iter()
        .filter(|(name, n, _)| *n == 4 && name.starts_with("3blocks"))
        .map(|(name, _, r)| format!("{name}: {r:.2}"))
        .collect();
    writeln!(
        text,
        "\nRatio to the paper at n = 4 on the block worlds — {}.\n",
        at_n4.join(", ")
    )
    .unwrap();
    text.push_str(TABLE1_NOTES);
    Ok(text)
}

const TABLE1_NOTES: &str = "## Reading the numbers

- **Only the block worlds are the paper's domains.** Robot, Refuel, Coffee and Wkshop are not
  defined in the paper; ours are stand-ins with the same numbers of variables and operators
  (see their files in `domains/`), so their rows compare orders of magnitude, not nodes.
- **The encoding differs in detail.** We add SPEC §2's exclusion clauses (interfering actions
  never share a level), which the paper's listed encoding does not have; on the block worlds,
  where every pair of moves interferes, they prune hard. Frame clauses are the CNF expansion
  of the paper's persistence disjunct.
- **The dtree is randomised.** Compiled size depends strongly on the partition; we compile
  several dtrees and keep the smallest DNNF (`--tries`), which the paper did not do.
- **What is counted.** The paper does not say whether its count includes literal leaves and
  constants; ours does. Node merging (the unique table) makes every literal a single node.
";

/// Refuse an `--out` that is one of the domain files `dir/names` a report reads.
fn refuse_overwriting<'a>(
    out: &Option<PathBuf>,
    dir: &Path,
    names: impl IntoIterator<Item = &'a str>,
) -> Result<()> {
    let Some(out) = out else { return Ok(()) };
    let inputs: Vec<PathBuf> = names.into_iter().map(|n| dir.join(n)).collect();
    let inputs: Vec<(&str, &Path)> = inputs.iter().map(|p| ("the domain", p.as_path())).collect();
    crate::sink::refuse_same_files(&inputs, &[("--out", out)])
}

/// Write a report to `out`, or to standard output.
fn emit(out: Option<PathBuf>, text: &str) -> Result<()> {
    match out {
        Some(path) => crate::sink::write(&path, text.as_bytes()),
        None => crate::sink::print(text),
    }
}

/// Mean ns per query of `eval` over `queries`, repeated for at least `min` and three
/// rounds. The measured loop allocates nothing: propagate and drill down into reused
/// buffers, with the answers folded into a sink so that none is optimised away.
pub fn evaluator_ns(eval: &mut Evaluator, queries: &[Query], min: Duration) -> f64 {
    let mut rounds = 0u64;
    let start = Instant::now();
    let mut sink = 0u64;
    while start.elapsed() < min || rounds < 3 {
        for q in queries {
            let c = eval.propagate(q);
            if c != u64::MAX {
                eval.drill_down();
                sink = sink.wrapping_add(eval.actions().len() as u64);
            }
            sink = sink.wrapping_add(c);
        }
        rounds += 1;
    }
    std::hint::black_box(sink);
    start.elapsed().as_nanos() as f64 / (rounds as f64 * queries.len() as f64)
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;
    use uplan_compiler::parse::parse_domain;

    /// A page quotes the command that made it: the options that were not their defaults,
    /// quoted where a shell needs it, and `--out` only when it was written there. (Every
    /// page said `--out docs/X.md` whatever had been typed.)
    #[test]
    fn a_page_quotes_the_command_as_typed() {
        let out = Some(PathBuf::from("docs/agents.md"));
        let defaults =
            super::typed_with_tries("uplan bench agents", "domains".as_ref(), 4, 0, &out);
        assert_eq!(defaults, "uplan bench agents --out docs/agents.md");
        let changed =
            super::typed_with_tries("uplan bench agents", "my domains".as_ref(), 2, 9, &None);
        assert_eq!(
            changed,
            "uplan bench agents --domains 'my domains' --tries 2 --seed 9"
        );
        let quoted = [("--domains", "it's".to_string(), "domains".to_string())];
        assert_eq!(
            super::typed("uplan bench report", &quoted, &None),
            r"uplan bench report --domains 'it'\''s'"
        );
        assert_eq!(super::shell_word(""), "''");
    }

    /// What the page's notes say of 3blocks' states, counted: of the 216, 13 are real
    /// arrangements of three blocks (every block on the table or on another, no cycle, at
    /// most one block on each, clear exactly when nothing is on it) and 54, a quarter,
    /// allow no move.
    #[test]
    fn the_notes_on_3blocks_states_hold() {
        let text = include_str!("../../domains/3blocks.dom");
        let d = parse_domain("3blocks.dom", text).unwrap();
        let var = |name: &str| d.variables.iter().position(|v| v.name == name).unwrap();
        let blocks = ["A", "B", "C"];
        let pos: Vec<usize> = blocks.iter().map(|b| var(&format!("pos-{b}"))).collect();
        let clear: Vec<usize> = blocks.iter().map(|b| var(&format!("clear-{b}"))).collect();
        // What block `b` sits on: None for the table, else the other block's index.
        let on = |s: &[u16], b: usize| -> Option<usize> {
            let value = &d.variables[pos[b]].values[s[pos[b]] as usize];
            blocks.iter().position(|x| x == value)
        };
        let sizes: Vec<u16> = d.variables.iter().map(|v| v.values.len() as u16).collect();
        let (mut states, mut real, mut stuck) = (0, 0, 0);
        let mut s = vec![0u16; sizes.len()];
        loop {
            states += 1;
            let grounded = (0..3).all(|b| {
                let mut at = Some(b);
                (0..3).any(|_| {
                    at = at.and_then(|x| on(&s, x));
                    at.is_none()
                })
            });
            let clear_right = (0..3).all(|b| {
                let is_clear = d.variables[clear[b]].values[s[clear[b]] as usize] == "t";
                is_clear == (0..3).all(|x| on(&s, x) != Some(b))
            });
            let stacked = (0..3).all(|b| (0..3).filter(|&x| on(&s, x) == Some(b)).count() <= 1);
            real += usize::from(grounded && clear_right && stacked);
            stuck += usize::from(d.operators.iter().all(|o| !o.applicable(&s)));
            let Some(v) = (0..s.len()).find(|&v| s[v] + 1 < sizes[v]) else {
                break;
            };
            s[v] += 1;
            s[..v].iter_mut().for_each(|x| *x = 0);
        }
        assert_eq!((states, real, stuck), (216, 13, 54));
        assert!(super::PERFORMANCE_NOTES.contains("all but 13\n  of the 216 states"));
        assert!(super::PERFORMANCE_NOTES.contains("a quarter of them allow no move"));
    }
}
