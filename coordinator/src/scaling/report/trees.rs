//! The one controlled test of "latency grows with depth, not with K": the same
//! configuration (coupling, n, K) run with a balanced agent tree and with a flat one
//! (`--agent-tree flat`: every agent but the root a child of the root, depth 2 at any K).
//! K, the domain and the host are the same, only depth differs; if each level of the tree
//! cost its round trip, the flat tree would save about one RTT per level it removes.

use super::regression::{regression, Regression};
use super::Scaling;
use crate::scaling::probe::Sizes;
use crate::scaling::rtt::pct;
use crate::scaling::runner::Measured;
use crate::scaling::{Derived, Record, Status};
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
    pub(super) fn of(r: &'a Record) -> Option<Side<'a>> {
        if r.status != Status::Ran {
            return None;
        }
        Some(Side {
            record: r,
            sizes: r.sizes.as_ref()?,
            run: r.run.as_ref()?,
            derived: r.derived.as_ref()?,
        })
    }

    pub(super) fn p50(&self) -> f64 {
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
    pub(super) fn saving_by_depth(&self) -> f64 {
        let removed = self
            .balanced
            .sizes
            .depth
            .saturating_sub(self.flat.sizes.depth);
        removed as f64 * self.balanced.derived.rtt_us
    }

    /// The cells that both tables of pairs begin with, from `| coupling` to the saving by
    /// depth, without the closing bar: the configuration, the depths, and the latencies
    /// of both trees with what the flat one saved.
    pub(super) fn latency_cells(&self) -> String {
        let (b, f) = (&self.balanced, &self.flat);
        let c = &b.record.config;
        let (pb, pf) = (b.p50(), f.p50());
        format!(
            "| {} | {} | {} | {}, {} | {pb:.0}, {pf:.0} | {:.2} | {:.0}, {:.0} | {:.0} | {:.0}",
            c.coupling,
            c.levels,
            c.agents,
            b.sizes.depth,
            f.sizes.depth,
            pf / pb,
            b.run.tick_latency_us_p99,
            f.run.tick_latency_us_p99,
            pb - pf,
            self.saving_by_depth()
        )
    }
}

/// The balanced run of `flat`'s configuration, if there was one.
pub(super) fn balanced_of<'a>(runs: &'a [Record], flat: &Record) -> Option<&'a Record> {
    let c = &flat.config;
    runs.iter().find(|b| {
        let d = &b.config;
        d.agent_tree == GroupSplit::Balanced
            && (&d.family, &d.coupling, d.levels, d.agents, d.link_delay_us)
                == (&c.family, &c.coupling, c.levels, c.agents, c.link_delay_us)
    })
}

/// Configurations that ran with a flat tree and not with the balanced one, and why the
/// balanced one did not.
fn flat_only(runs: &[Record]) -> Vec<String> {
    runs.iter()
        .filter(|r| r.config.agent_tree == GroupSplit::Flat && r.status == Status::Ran)
        .filter_map(|flat| {
            let (c, balanced) = (&flat.config, balanced_of(runs, flat)?);
            (balanced.status != Status::Ran).then(|| {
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
    t += &level_cost(s);
    writeln!(
        t,
        "\nThe shape also changes what is compiled. Of {}, the flat tree's parts hold \
         fewer DNNF nodes in **{smaller}** and more in {larger}. {}",
        crate::output::counted(pairs.len() as u64, "pair"),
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
        writeln!(
            t,
            "{} | {}, {} | {}, {} | {:.0}, {:.0} | {:.0}, {:.0} |",
            p.latency_cells(),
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

/// Every run of both trees, per coupling, fitted at once: what one more level costs at
/// equal K and n, against what one more agent costs at equal depth and n (module
/// [`super::regression`]). Nothing when no coupling has runs enough to fit.
fn level_cost(s: &Scaling) -> String {
    let rtt = s.rtt.p50_us;
    let fits = joint_fits(&s.runs);
    if fits.is_empty() {
        return String::new();
    }
    let mut t = format!(
        "\nThe balanced runs alone cannot part depth from K, which rise together; with the flat \
         runs beside them they can. Least squares of the tick latency p50 of every run of a \
         coupling, both trees and every n, on K, depth and n at once, each coefficient ± two \
         standard errors (*a level ÷ RTT* divides by the sweep's RTT, {rtt:.0} µs):\n\n\
         | coupling | runs | µs per agent | µs per level | a level ÷ RTT | µs per step of n | R² |\n\
         |---|---|---|---|---|---|---|\n{}\n",
        fit_rows(&fits, rtt)
    );
    t += &level_words(&fits, rtt);
    t
}

/// Per coupling, the least-squares fit of the tick latency p50 of `runs` that ran on K,
/// depth and n at once; couplings without runs enough to fit are left out.
pub(super) fn joint_fits(runs: &[Record]) -> Vec<(&'static str, Regression<3>)> {
    let mut fits = Vec::new();
    for coupling in ["none", "chain", "star"] {
        let points: Vec<([f64; 3], f64)> = runs
            .iter()
            .filter(|r| r.config.coupling == coupling)
            .filter_map(Side::of)
            .map(|side| {
                let c = &side.record.config;
                (
                    [
                        c.agents as f64,
                        side.sizes.depth as f64,
                        f64::from(c.levels),
                    ],
                    side.p50(),
                )
            })
            .collect();
        if let Some(f) = regression(&points) {
            fits.push((coupling, f));
        }
    }
    fits
}

/// The rows of a table of [`joint_fits`]: coupling, runs, µs per agent, per level, a level
/// ÷ `rtt`, per step of n (± two standard errors), R².
pub(super) fn fit_rows(fits: &[(&str, Regression<3>)], rtt: f64) -> String {
    let mut rows = String::new();
    for (coupling, f) in fits {
        let [(k, ke), (d, de), (n, ne)] = [0, 1, 2].map(|j| (f.slopes[j], 2.0 * f.slope_errors[j]));
        writeln!(
            rows,
            "| {coupling} | {} | {k:.0} ± {ke:.0} | {d:.0} ± {de:.0} | {:.2} ± {:.2} | \
             {n:.0} ± {ne:.0} | {:.3} |",
            f.points,
            d / rtt,
            de / rtt,
            f.r2
        )
        .unwrap();
    }
    rows
}

/// The fits of [`level_cost`] in words: for each coupling, whether one more level at equal
/// K costs less than, about, or more than one round trip (two standard errors either
/// side), whether it can be told from nothing, and what one more agent costs.
pub(super) fn level_words(fits: &[(&str, Regression<3>)], rtt: f64) -> String {
    let mut t = String::new();
    for (coupling, f) in fits {
        let (d, de) = (f.slopes[1], 2.0 * f.slope_errors[1]);
        let level = if d + de < rtt {
            "less than one round trip"
        } else if d - de > rtt {
            "more than one round trip"
        } else {
            "about one round trip"
        };
        let nothing = if d - de <= 0.0 && 0.0 <= d + de {
            ", and the runs cannot tell it from nothing"
        } else {
            ""
        };
        writeln!(
            t,
            "- {coupling}: a level at equal K and n costs {d:.0} ± {de:.0} µs, {level}{nothing}; \
             an agent at equal depth and n costs {:.0} ± {:.0} µs.",
            f.slopes[0],
            2.0 * f.slope_errors[0]
        )
        .unwrap();
    }
    t += "\nA flat root receives the tables of K − 1 children, so in the flat runs part of what \
          K costs is that one agent's fan-in; it is not a level, and the fit counts it in K.\n";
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

    fn record(k: usize, tree: GroupSplit, status: Status) -> Record {
        Record {
            config: crate::scaling::Config {
                family: "rovers".into(),
                coupling: "chain".into(),
                agents: k,
                levels: 4,
                agent_tree: tree,
                link_delay_us: 0,
            },
            status,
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
            record(8, Balanced, Status::Ran),
            record(16, Balanced, Status::CompileTimeout),
            record(32, Balanced, Status::Skipped),
            record(8, Flat, Status::Ran),
            record(16, Flat, Status::Ran),
            record(32, Flat, Status::CompileTimeout),
        ];
        assert_eq!(
            flat_only(&runs),
            ["chain n = 4 K = 16 (balanced: compile-timeout)"]
        );
    }

    fn fit(per_agent: f64, per_level: f64, error: f64) -> Regression<3> {
        Regression {
            intercept: 0.0,
            slopes: [per_agent, per_level, 0.0],
            slope_errors: [1.0, error, 1.0],
            r2: 0.99,
            points: 50,
        }
    }

    /// The words follow the interval, two standard errors either side, against the RTT
    /// and against zero; the numbers here are picked so each case is on one side.
    #[test]
    fn a_level_is_put_against_a_round_trip_and_against_nothing() {
        let words = level_words(
            &[
                ("none", fit(190.0, -64.0, 33.0)),
                ("chain", fit(220.0, 150.0, 20.0)),
                ("star", fit(230.0, 330.0, 30.0)),
                ("extra", fit(230.0, 500.0, 30.0)),
            ],
            350.0,
        );
        let lines: Vec<&str> = words.lines().collect();
        assert_eq!(
            lines[0],
            "- none: a level at equal K and n costs -64 ± 66 µs, less than one round trip, and \
             the runs cannot tell it from nothing; an agent at equal depth and n costs 190 ± 2 µs."
        );
        assert!(
            lines[1].contains("150 ± 40 µs, less than one round trip;"),
            "{words}"
        );
        assert!(lines[2].contains("about one round trip;"), "{words}");
        assert!(lines[3].contains("more than one round trip;"), "{words}");
    }

    #[test]
    fn verdicts() {
        assert!(verdict(1.02, 50.0, 1000.0).contains("not depth"));
        assert!(verdict(0.6, 900.0, 1000.0).contains("depth counts"));
        assert!(verdict(0.8, 300.0, 1000.0).contains("less than half"));
    }
}
