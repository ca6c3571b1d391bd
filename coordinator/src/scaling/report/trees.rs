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
struct Pair<'a> {
    balanced: &'a Record,
    flat: &'a Record,
}

impl Pair<'_> {
    fn depths(&self) -> (usize, usize) {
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

fn pairs(s: &Scaling) -> Vec<Pair<'_>> {
    let ran = |r: &&Record| r.status == "ran" && r.run.is_some() && r.sizes.is_some();
    s.runs
        .iter()
        .filter(|r| r.config.agent_tree == GroupSplit::Flat)
        .filter(ran)
        .filter_map(|flat| {
            let c = &flat.config;
            let balanced = s.runs.iter().filter(ran).find(|b| {
                let d = &b.config;
                d.agent_tree == GroupSplit::Balanced
                    && (&d.family, &d.coupling, d.levels, d.agents)
                        == (&c.family, &c.coupling, c.levels, c.agents)
            })?;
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
    t += "\n| coupling | n | K | depth balanced, flat | tick latency p50 µs balanced, flat | \
          flat ÷ balanced | p99 µs balanced, flat | saved µs, measured | saved µs, one RTT per \
          level | B/tick tables balanced, flat |\n|";
    t += &"---|".repeat(10);
    t.push('\n');
    for p in &pairs {
        let c = &p.balanced.config;
        let ((db, df), (pb, pf)) = (p.depths(), p.p50s());
        writeln!(
            t,
            "| {} | {} | {} | {db}, {df} | {pb:.0}, {pf:.0} | {:.2} | {:.0}, {:.0} | {:.0} | \
             {:.0} | {:.0}, {:.0} |",
            c.coupling,
            c.levels,
            c.agents,
            pf / pb,
            p99(p.balanced),
            p99(p.flat),
            pb - pf,
            p.saving_by_depth(),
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

    #[test]
    fn medians_and_verdicts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(verdict(1.02, 50.0, 1000.0).contains("not depth"));
        assert!(verdict(0.6, 900.0, 1000.0).contains("depth counts"));
        assert!(verdict(0.8, 300.0, 1000.0).contains("less than half"));
    }
}
