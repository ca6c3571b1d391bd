//! The one controlled test of "latency grows with depth, not with K": the same
//! configuration (coupling, n, K) run with a balanced agent tree and with a flat one
//! (`--agent-tree flat`: every agent but the root a child of the root, depth 2 at any K).
//! K, the domain and the host are the same, only depth differs; if each level of the tree
//! cost its round trip, the flat tree would save about one RTT per level it removes.

use super::Scaling;
use crate::scaling::probe::Sizes;
use crate::scaling::rtt::pct;
use crate::scaling::runner::Measured;
use crate::scaling::{Derived, Record};
use std::fmt::Write as _;
use uplan_compiler::dtree::GroupSplit;

/// One run of a pair, with what it measured (a pair is only made of runs that ran).
#[derive(Clone, Copy)]
pub(in crate::scaling) struct Side<'a> {
    pub record: &'a Record,
    pub sizes: &'a Sizes,
    pub run: &'a Measured,
    pub derived: &'a Derived,
}

impl<'a> Side<'a> {
    fn of(r: &'a Record) -> Option<Side<'a>> {
        if r.status != "ran" {
            return None;
        }
        Some(Side {
            record: r,
            sizes: r.sizes.as_ref()?,
            run: r.run.as_ref()?,
            derived: r.derived.as_ref()?,
        })
    }

    fn p50(&self) -> f64 {
        self.run.tick_latency_us_p50
    }
}

/// A balanced run and the flat run of the same configuration.
#[derive(Clone, Copy)]
pub(in crate::scaling) struct Pair<'a> {
    pub balanced: Side<'a>,
    pub flat: Side<'a>,
}

impl Pair<'_> {
    pub fn shallower(&self) -> bool {
        self.flat.sizes.depth < self.balanced.sizes.depth
    }

    /// What the flat tree would save if every level cost one round trip (a tick crosses
    /// it up and down): the levels removed × the balanced run's RTT.
    fn saving_by_depth(&self) -> f64 {
        let removed = self
            .balanced
            .sizes
            .depth
            .saturating_sub(self.flat.sizes.depth);
        removed as f64 * self.balanced.derived.rtt_us
    }
}

/// The balanced run of `flat`'s configuration, if there was one.
fn balanced_of<'a>(runs: &'a [Record], flat: &Record) -> Option<&'a Record> {
    let c = &flat.config;
    runs.iter().find(|b| {
        let d = &b.config;
        d.agent_tree == GroupSplit::Balanced
            && (&d.family, &d.coupling, d.levels, d.agents)
                == (&c.family, &c.coupling, c.levels, c.agents)
    })
}

/// Configurations that ran with a flat tree and not with the balanced one, and why the
/// balanced one did not.
fn flat_only(runs: &[Record]) -> Vec<String> {
    runs.iter()
        .filter(|r| r.config.agent_tree == GroupSplit::Flat && r.status == "ran")
        .filter_map(|flat| {
            let (c, balanced) = (&flat.config, balanced_of(runs, flat)?);
            (balanced.status != "ran").then(|| {
                format!(
                    "{} n = {} K = {} (balanced: {})",
                    c.coupling, c.levels, c.agents, balanced.status
                )
            })
        })
        .collect()
}

/// Every configuration that ran with both trees (the figure's points too).
pub(in crate::scaling) fn pairs(s: &Scaling) -> Vec<Pair<'_>> {
    s.runs
        .iter()
        .filter(|r| r.config.agent_tree == GroupSplit::Flat)
        .filter_map(|flat| {
            let balanced = Side::of(balanced_of(&s.runs, flat)?)?;
            Some(Pair {
                balanced,
                flat: Side::of(flat)?,
            })
        })
        .collect()
}

/// The section, or nothing when no configuration ran with both trees.
pub(super) fn comparison(s: &Scaling) -> String {
    let pairs = pairs(s);
    if pairs.is_empty() {
        return String::new();
    }
    let shallower: Vec<&Pair> = pairs.iter().filter(|p| p.shallower()).collect();
    let median =
        |f: &dyn Fn(&Pair) -> f64| pct(&mut shallower.iter().map(|p| f(p)).collect::<Vec<_>>(), 50);
    let lower = shallower
        .iter()
        .filter(|p| p.flat.p50() < p.balanced.p50())
        .count();
    let ratio = median(&|p| p.flat.p50() / p.balanced.p50());
    let saved = median(&|p| p.balanced.p50() - p.flat.p50());
    let predicted = median(&|p| p.saving_by_depth());
    let nodes = |side: &Side| side.sizes.total_nodes;
    let smaller = pairs
        .iter()
        .filter(|p| nodes(&p.flat) < nodes(&p.balanced))
        .count();
    let larger = pairs
        .iter()
        .filter(|p| nodes(&p.flat) > nodes(&p.balanced))
        .count();
    let mut t = String::from(
        "\n**Depth at equal K: a balanced against a flat agent tree.** The runs above change \
         K and depth together. `--agent-tree flat` peels one agent at a time off the top of \
         the dtree, so every agent but the root is a child of the root: depth 2 at any K, \
         with the same domain, query, K and host. ",
    );
    if shallower.is_empty() {
        t += "No pair ran where the flat tree was the shallower one.\n";
    } else {
        writeln!(
            t,
            "Of {} configurations where the flat tree is shallower, its tick latency p50 is \
             lower in **{lower}**; flat ÷ balanced has a median of **{ratio:.2}**. The median \
             time saved is {saved:.0} µs per tick, where a round trip per level removed would \
             save {predicted:.0} µs. {}",
            shallower.len(),
            verdict(ratio, saved, predicted)
        )
        .unwrap();
    }
    writeln!(
        t,
        "\nThe shape also changes what is compiled. Of {} pairs, the flat tree's parts hold \
         fewer DNNF nodes in **{smaller}** and more in {larger}. {}",
        pairs.len(),
        match flat_only(&s.runs).as_slice() {
            [] => "No configuration ran flat that did not also run balanced.".to_string(),
            only => format!(
                "These ran flat and not balanced: {}; the flat series go on where the balanced \
                 ones stop.",
                only.join(", ")
            ),
        }
    )
    .unwrap();
    t += "\n| coupling | n | K | depth balanced, flat | tick latency p50 µs balanced, flat | \
          flat ÷ balanced | p99 µs balanced, flat | saved µs, measured | saved µs, one RTT per \
          level | nodes balanced, flat | max sep balanced, flat | compile ms balanced, flat | \
          B/tick tables balanced, flat |\n|";
    t += &"---|".repeat(13);
    t.push('\n');
    for p in &pairs {
        let (b, f) = (&p.balanced, &p.flat);
        let c = &b.record.config;
        let (pb, pf) = (b.p50(), f.p50());
        writeln!(
            t,
            "| {} | {} | {} | {}, {} | {pb:.0}, {pf:.0} | {:.2} | {:.0}, {:.0} | {:.0} | \
             {:.0} | {}, {} | {}, {} | {:.0}, {:.0} | {:.0}, {:.0} |",
            c.coupling,
            c.levels,
            c.agents,
            b.sizes.depth,
            f.sizes.depth,
            pf / pb,
            b.run.tick_latency_us_p99,
            f.run.tick_latency_us_p99,
            pb - pf,
            p.saving_by_depth(),
            b.sizes.total_nodes,
            f.sizes.total_nodes,
            b.sizes.max_separator,
            f.sizes.max_separator,
            b.sizes.compile_ms,
            f.sizes.compile_ms,
            b.run.wire.table_bytes,
            f.run.wire.table_bytes,
        )
        .unwrap();
    }
    t
}

/// What the medians say, in words: whether the levels removed bought their round trips.
fn verdict(ratio: f64, saved: f64, predicted: f64) -> &'static str {
    if (0.9..=1.1).contains(&ratio) && saved < predicted / 2.0 {
        "At equal K, removing levels barely moves the latency: on this host K, not depth, \
         sets it."
    } else if saved >= predicted / 2.0 {
        "The levels removed bought back at least half their round trips: depth counts here."
    } else {
        "The flat tree changes the latency, but by less than half the round trips of the \
         levels it removes."
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(k: usize, tree: GroupSplit, status: &str) -> Record {
        Record {
            config: crate::scaling::Config {
                family: "rovers".into(),
                coupling: "chain".into(),
                agents: k,
                levels: 4,
                agent_tree: tree,
            },
            status: status.into(),
            reason: None,
            sizes: None,
            run: None,
            derived: None,
        }
    }

    #[test]
    fn flat_runs_where_the_balanced_did_not_are_named() {
        use GroupSplit::{Balanced, Flat};
        let runs = [
            record(8, Balanced, "ran"),
            record(16, Balanced, "compile-timeout"),
            record(32, Balanced, "skipped"),
            record(8, Flat, "ran"),
            record(16, Flat, "ran"),
            record(32, Flat, "compile-timeout"),
        ];
        assert_eq!(
            flat_only(&runs),
            ["chain n = 4 K = 16 (balanced: compile-timeout)"]
        );
    }

    #[test]
    fn verdicts() {
        assert!(verdict(1.02, 50.0, 1000.0).contains("not depth"));
        assert!(verdict(0.6, 900.0, 1000.0).contains("depth counts"));
        assert!(verdict(0.8, 300.0, 1000.0).contains("less than half"));
    }
}
