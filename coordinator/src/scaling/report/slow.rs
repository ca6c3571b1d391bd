//! *Slow links*: the runs of `--link-delay D`, where every message between two agents
//! (tables up, choices down) waits D before it is sent, as on a network slower than this
//! host's loopback.
//!
//! On two cores the undelayed runs are paced by the host: each agent costs about as much
//! CPU per tick as a loopback round trip takes, so K processes, not the levels of the
//! agent tree, set a tick's latency. A tick's messages between agents, though, follow
//! the tree: tables go up one level per hop and choices come down one level per hop, so
//! the protocol's critical path is (depth − 1) agent-to-agent round trips, plus the
//! world's tick out and the decisions in. With a delay that makes those round trips
//! longer than the CPU a tick needs, the same fit as the comparison of agent trees (K,
//! depth and n at once, [`super::trees::joint_fits`]) tells what a level costs when the
//! network, not the host, is the bottleneck: about one delayed round trip, RTT + 2D.

use super::regression::Regression;
use super::trees::{self, Pair};
use super::Scaling;
use crate::scaling::delay_name;
use crate::scaling::rtt::pct;
use crate::scaling::Record;
use std::fmt::Write as _;

/// The section, or nothing when no run was delayed.
pub(super) fn section(all: &Scaling) -> String {
    let mut delays: Vec<u64> = all
        .runs
        .iter()
        .map(|r| r.config.link_delay_us)
        .filter(|&d| d > 0)
        .collect();
    delays.sort_unstable();
    delays.dedup();
    let mut t = String::new();
    for d in delays {
        let mut s = all.clone();
        s.runs.retain(|r| r.config.link_delay_us == d);
        t += &one_delay(&s, d);
    }
    t
}

/// The delayed runs of one delay `d` (µs).
fn one_delay(s: &Scaling, d: u64) -> String {
    let ran: Vec<&Record> = s.runs.iter().filter(|r| r.derived.is_some()).collect();
    let name = delay_name(d);
    let mut t = format!(
        "\n**Slow links: the same protocol when the network sets the pace.** Above, a round \
         trip between two processes takes {:.0} µs and an agent about as much CPU per tick, so \
         on {} cores the host, not the network, paces a tick. These runs hold every message \
         between two agents — tables up, choices down — for {name} before it is sent \
         (`--link-delay {name}`, the agents' fault `uplan launch --faults delay={name}`), as a \
         slower network would; the world's ticks and the agents' decisions are not held. A \
         round trip between agents is then RTT + 2 · {name}, and a tick's floor is (depth − 1) \
         of those plus one RTT, for the tick out and the decisions in. ",
        s.rtt.p50_us, s.cores
    );
    if ran.is_empty() {
        t += "None of them ran.\n";
        return t;
    }
    let mut yardsticks: Vec<f64> = ran
        .iter()
        .filter_map(|r| Some(r.derived.as_ref()?.rtt_us))
        .collect();
    let rtt = pct(&mut yardsticks, 50);
    let within = |p99: bool| {
        ran.iter()
            .filter(|r| {
                let (m, x) = (r.run.as_ref().unwrap(), r.derived.as_ref().unwrap());
                let latency = if p99 {
                    m.tick_latency_us_p99
                } else {
                    m.tick_latency_us_p50
                };
                latency <= x.latency_bound_us
            })
            .count()
    };
    writeln!(
        t,
        "That round trip is {rtt:.0} µs at the median of these runs (each run's bound uses the \
         RTT measured right after it, plus 2 · {name}). Of {} runs ({} ticks each), the tick \
         latency p99 is within 3 × depth × (RTT + 2 · {name}) in **{}**, and p50 in **{}**.",
        ran.len(),
        ran.iter()
            .filter_map(|r| Some(r.run.as_ref()?.ticks))
            .max()
            .unwrap_or(0),
        within(true),
        within(false)
    )
    .unwrap();
    let fits = trees::joint_fits(&s.runs);
    if !fits.is_empty() {
        writeln!(
            t,
            "\nLeast squares of the tick latency p50 on K, depth and n at once, as for the \
             undelayed runs above, both trees and every n, each coefficient ± two standard \
             errors (*a level ÷ RTT* divides by RTT + 2 · {name}, {rtt:.0} µs):\n\n\
             | coupling | runs | µs per agent | µs per level | a level ÷ RTT | µs per step of n | R² |\n\
             |---|---|---|---|---|---|---|\n{}",
            trees::fit_rows(&fits, rtt)
        )
        .unwrap();
        t += &trees::level_words(&fits, rtt);
        t += &levels_in_agents(&fits);
    }
    t += &pair_rows(&trees::pairs(s));
    t
}

/// What one more level costs, counted in agents: the claim "latency grows with depth, not
/// with K" in one number per coupling.
fn levels_in_agents(fits: &[(&str, Regression<3>)]) -> String {
    let ratios: Vec<f64> = fits
        .iter()
        .filter(|(_, f)| f.slopes[0] > 0.0)
        .map(|(_, f)| f.slopes[1] / f.slopes[0])
        .collect();
    let (Some(lo), Some(hi)) = (
        ratios.iter().copied().reduce(f64::min),
        ratios.iter().copied().reduce(f64::max),
    ) else {
        return String::new();
    };
    let verdict = if lo >= 4.0 {
        "with links this slow, the depth of the agent tree, not K, sets the latency"
    } else {
        "K still counts for about as much as depth"
    };
    let (lo, hi) = (format!("{lo:.0}"), format!("{hi:.0}"));
    let many = if lo == hi {
        lo
    } else {
        format!("{lo} to {hi}")
    };
    format!("\nOne more level costs as much as {many} more agents: {verdict}.\n")
}

/// The balanced and the flat run of each delayed configuration side by side.
fn pair_rows(pairs: &[Pair]) -> String {
    if pairs.is_empty() {
        return String::new();
    }
    let mut t = String::from(
        "\n| coupling | n | K | depth balanced, flat | tick latency p50 µs balanced, flat | \
         flat ÷ balanced | p99 µs balanced, flat | saved µs, measured | saved µs, one delayed \
         round trip per level |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for p in pairs {
        writeln!(t, "{} |", p.latency_cells()).unwrap();
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fit(per_agent: f64, per_level: f64) -> Regression<3> {
        Regression {
            intercept: 0.0,
            slopes: [per_agent, per_level, 0.0],
            slope_errors: [1.0; 3],
            r2: 0.99,
            points: 28,
        }
    }

    #[test]
    fn a_level_is_counted_in_agents() {
        let t = levels_in_agents(&[("none", fit(271.0, 3430.0)), ("star", fit(243.0, 3735.0))]);
        assert_eq!(
            t,
            "\nOne more level costs as much as 13 to 15 more agents: with links this slow, the \
             depth of the agent tree, not K, sets the latency.\n"
        );
        let t = levels_in_agents(&[("none", fit(200.0, 300.0)), ("star", fit(100.0, 300.0))]);
        assert!(t.contains("2 to 3 more agents: K still counts"), "{t}");
        let t = levels_in_agents(&[("chain", fit(100.0, 500.0))]);
        assert!(t.contains("as much as 5 more agents: with links"), "{t}");
        assert_eq!(levels_in_agents(&[("none", fit(-5.0, 300.0))]), "");
    }
}
