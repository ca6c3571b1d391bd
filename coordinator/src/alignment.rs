//! Per-agent statistics of a distributed compile, and the measured effect of aligning
//! the dtree with the agents (`uplan stats --agents`, `uplan bench agents`).

use crate::input::{need_agents, read_domain, recompile_source};
use crate::SourceArgs;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;
use uplan_compiler::compile::{compile, CompileOptions};
use uplan_compiler::distribute::{aligned_volume, unaligned_volume, Distribution};
use uplan_compiler::domain::{Domain, Semantics};
use uplan_compiler::dtree::GroupSplit;
use uplan_compiler::encode::encode;
use uplan_compiler::Result;

/// Compile `domain` per agent and report its parts and the aligned dtree's volume; with
/// `compare_unaligned`, also compile it whole on dtrees that ignore the agents (the
/// monolithic compiler's free min-cut, without its agent-aligned tries) and report the
/// volume of the dtree that keeps.
///
/// The comparison is asked for, not given by default: the free min-cut can take minutes
/// where the aligned one takes seconds (rovers star K = 8, n = 3: 170 s against 6 s
/// here), and it compiles its tries to keep the smallest.
pub fn agent_stats(
    domain: Domain,
    levels: u32,
    sem: Semantics,
    opts: &CompileOptions,
    compare_unaligned: bool,
) -> Result<Value> {
    let dist = Distribution::compile(domain.clone(), levels, sem, opts)?;
    let aligned_v = aligned_volume(&dist);
    let parts: Vec<Value> = dist
        .parts
        .iter()
        .map(|p| {
            json!({
                "agent": p.name,
                "parent": p.parent.map(|q| dist.parts[q].name.clone()),
                "children": p.children.iter().map(|&c| dist.parts[c].name.clone()).collect::<Vec<_>>(),
                "nodes": p.dnnf.node_count(),
                "edges": p.dnnf.edge_count(),
                "separator_width": p.separator.len(),
                "separator_instances": p.instances(),
                "table_entries": p.entries(),
            })
        })
        .collect();
    let mut v = json!({
        "domain": domain.name,
        "levels": levels,
        "agents": dist.parts.len(),
        "agent_tree_depth": dist.depth(),
        "parts": parts,
        "total_nodes": dist.parts.iter().map(|p| p.dnnf.node_count()).sum::<usize>(),
        "aligned": aligned_v,
        // What the parts send: one cost per entry, instances whose DNNFs merged sharing one.
        "table_entries_sent": dist
            .parts
            .iter()
            .filter(|p| p.parent.is_some())
            .map(|p| p.entries())
            .sum::<usize>(),
    });
    if compare_unaligned {
        let unaligned = compile(&encode(&domain, levels, sem), opts).dtree;
        v["unaligned"] = json!(unaligned_volume(&dist, &unaligned));
    }
    Ok(v)
}

pub fn agent_stats_text(v: &Value) -> String {
    let mut s = format!(
        "{}, agent tree depth {}\n{:<12} {:<12} {:>7} {:>7} {:>9} {:>9} {:>8}\n",
        crate::output::counted_at(v, "agents", "agent"),
        v["agent_tree_depth"],
        "agent",
        "parent",
        "nodes",
        "edges",
        "sep vars",
        "instances",
        "entries"
    );
    for p in v["parts"].as_array().into_iter().flatten() {
        writeln!(
            s,
            "{:<12} {:<12} {:>7} {:>7} {:>9} {:>9} {:>8}",
            p["agent"].as_str().unwrap_or(""),
            p["parent"].as_str().unwrap_or("-"),
            p["nodes"].to_string(),
            p["edges"].to_string(),
            p["separator_width"].to_string(),
            p["separator_instances"].to_string(),
            p["table_entries"].to_string()
        )
        .unwrap();
    }
    for k in ["aligned", "unaligned"] {
        if v[k].is_null() {
            continue;
        }
        writeln!(
            s,
            "{k:>9} dtree: {} cross-agent edges, {} separator instances per tick (DPOP's table \
             entries)",
            v[k]["cut_edges"], v[k]["table_entries"]
        )
        .unwrap();
    }
    writeln!(
        s,
        "{:>9} sent: {} table entries per tick (instances whose DNNFs merged share one)",
        "", v["table_entries_sent"]
    )
    .unwrap();
    if v["unaligned"].is_null() {
        s.push_str("(--compare-unaligned also compiles the domain whole and compares)\n");
    }
    s
}

/// `uplan stats --agents [--compare-unaligned]`.
pub fn stats(
    a: &SourceArgs,
    json_out: bool,
    compare_unaligned: bool,
    agent_tree: GroupSplit,
) -> Result<()> {
    let (domain, n, semantics, mut opts) = recompile_source(a)?;
    opts.dtree.group_split = agent_tree;
    let v = agent_stats(domain, n, semantics, &opts, compare_unaligned)?;
    if json_out {
        crate::sink::println(v)
    } else {
        crate::sink::print(agent_stats_text(&v))
    }
}

/// `uplan bench agents`: docs/agents.md.
pub fn report(
    command: &str,
    dir: &Path,
    domains: &[&str],
    tries: usize,
    seed: u64,
) -> Result<String> {
    let mut t = format!(
        "# Agent-aligned partitioning, measured\n\n\
         Generated by `{command}`. Do not edit by hand.\n\n\
         For each multi-agent domain, the dtree is built twice: *aligned* keeps every agent's \
         clauses whole at the top (what `uplan launch` runs), *unaligned* is the monolithic \
         compiler's free min-cut, its nodes shared out to the agent that owns most of their \
         clauses. A dtree edge between nodes of different agents is a network link; per tick \
         it carries one cost per context instance of its lower end (DPOP's table). *entries* \
         sums those over the cut edges: DPOP's table entries per tick. *sent* is what the \
         aligned parts send: one cost per distinct DNNF among a child's instances (and per \
         value of the child's own level-0 actions among them), since instances that compile \
         to the same node cost the same for every query.\n\n\
         | domain | n | agents | depth | aligned cut edges | aligned entries | aligned sent | unaligned cut edges | unaligned entries | saving |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for name in domains {
        let path = dir.join(name);
        let domain = read_domain(&path)?;
        need_agents(&path, &domain, "bench agents")?;
        for n in 1..=3 {
            let opts = CompileOptions {
                tries,
                seed,
                ..Default::default()
            };
            let v = agent_stats(domain.clone(), n, Semantics::Forall, &opts, true)?;
            let (a, u) = (&v["aligned"], &v["unaligned"]);
            let ae = a["table_entries"].as_f64().unwrap_or(0.0);
            let ue = u["table_entries"].as_f64().unwrap_or(0.0);
            writeln!(
                t,
                "| {name} | {n} | {} | {} | {} | {} | {} | {} | {} | {:.0}% |",
                v["agents"],
                v["agent_tree_depth"],
                a["cut_edges"],
                a["table_entries"],
                v["table_entries_sent"],
                u["cut_edges"],
                u["table_entries"],
                if ue > 0.0 {
                    100.0 * (1.0 - ae / ue)
                } else {
                    0.0
                }
            )
            .unwrap();
        }
    }
    Ok(t)
}
