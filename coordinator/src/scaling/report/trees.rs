//! The one controlled test of "latency grows with depth, not with K": the same
//! configuration (coupling, n, K) run with a balanced agent tree and with a flat one
//! (`--agent-tree flat`: every agent but the root a child of the root, depth 2 at any K).
//! K, the domain and the host are the same, only depth differs; if each level of the tree
//! cost its round trip, the flat tree would save about one RTT per level it removes.

use super::Scaling;
use crate::scaling::Record;
use std::fmt::Write as _;
use uplan_compiler::dtree::GroupSplit;

/// A balanced run and the flat run of the same configuration.
#[derive(Clone, Copy)]
pub(in crate::scaling) struct Pair<'a> {
    pub balanced: &'a Record,
    pub flat: &'a Record,
}

impl Pair<'_> {
    pub fn depths(&self) -> (usize, usize) {
        (depth(self.balanced), depth(self.flat))
    }

    fn p50s(&self) -> (f64, f64) {
        (p50(self.balanced), p50(self.flat))
    }

    /// What the flat tree would save if every level cost one round trip (a tick crosses
    /// it up and down): the levels removed × the balanced run's RTT.
    fn saving_by_depth(&self) -> f64 {
        let (b, f) = self.depths();
        let rtt = self.balanced.derived.as_ref().map_or(0.0, |d| d.rtt_us);
        b.saturating_sub(f) as f64 * rtt
    }
}

fn depth(r: &Record) -> usize {
    r.sizes.as_ref().map_or(0, |z| z.depth)
}

fn p50(r: &Record) -> f64 {
    r.run.as_ref().map_or(0.0, |m| m.tick_latency_us_p50)
}

fn p99(r: &Record) -> f64 {
    r.run.as_ref().map_or(0.0, |m| m.tick_latency_us_p99)
}

fn table_bytes(r: &Record) -> f64 {
    r.run.as_ref().map_or(0.0, |m| m.wire.table_bytes)
}

fn nodes(r: &Record) -> usize {
    r.sizes.as_ref().map_or(0, |z| z.total_nodes)
}

fn compile_ms(r: &Record) -> f64 {
    r.sizes.as_ref().map_or(0.0, |z| z.compile_ms)
}

fn max_separator(r: &Record) -> usize {
    r.sizes.as_ref().map_or(0, |z| z.max_separator)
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
    let ran = |r: &&Record| r.status == "ran" && r.run.is_some() && r.sizes.is_some();
    s.runs
        .iter()
        .filter(|r| r.config.agent_tree == GroupSplit::Flat)
        .filter(ran)
        .filter_map(|flat| {
            let balanced = balanced_of(&s.runs, flat).filter(|b| ran(b))?;
            Some(Pair { balanced, flat })
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// The section, or nothing when no configuration ran with both trees.
pub(super) fn comparison(s: &Scaling) -> String {
    let pairs = pairs(s);
    if pairs.is_empty() {
        return String::new();
    }
    let shallower: Vec<&Pair> = pairs
        .iter()
        .filter(|p| p.depths().1 < p.depths().0)
        .collect();
    let ratios: Vec<f64> = shallower.iter().map(|p| p.p50s().1 / p.p50s().0).collect();
    let lower = ratios.iter().filter(|&&r| r < 1.0).count();
    let saved = median(shallower.iter().map(|p| p.p50s().0 - p.p50s().1).collect());
    let predicted = median(shallower.iter().map(|p| p.saving_by_depth()).collect());
    let ratio = median(ratios.clone());
    let smaller = pairs
        .iter()
        .filter(|p| nodes(p.flat) < nodes(p.balanced))
        .count();
    let larger = pairs
        .iter()
        .filter(|p| nodes(p.flat) > nodes(p.balanced))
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
        let c = &p.balanced.config;
        let ((db, df), (pb, pf)) = (p.depths(), p.p50s());
        writeln!(
            t,
            "| {} | {} | {} | {db}, {df} | {pb:.0}, {pf:.0} | {:.2} | {:.0}, {:.0} | {:.0} | \
             {:.0} | {}, {} | {}, {} | {:.0}, {:.0} | {:.0}, {:.0} |",
            c.coupling,
            c.levels,
            c.agents,
            pf / pb,
            p99(p.balanced),
            p99(p.flat),
            pb - pf,
            p.saving_by_depth(),
            nodes(p.balanced),
            nodes(p.flat),
            max_separator(p.balanced),
            max_separator(p.flat),
            compile_ms(p.balanced),
            compile_ms(p.flat),
            table_bytes(p.balanced),
            table_bytes(p.flat),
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
    fn medians_and_verdicts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(verdict(1.02, 50.0, 1000.0).contains("not depth"));
        assert!(verdict(0.6, 900.0, 1000.0).contains("depth counts"));
        assert!(verdict(0.8, 300.0, 1000.0).contains("less than half"));
    }
}
