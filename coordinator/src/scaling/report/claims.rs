//! The claims of `docs/scaling.md`, each checked against the runs: DNNF size against K
//! for independent agents, decision latency against 3 × depth × RTT, latency against the
//! depth of the agent tree, and message volume against the DPOP bound.

use super::{direct_links, least_squares, ran, Scaling};
use crate::scaling::rtt::pct;
use crate::scaling::runner::CLOCK_TICK_US;
use crate::scaling::Status;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The section "What the runs show".
pub(super) fn claims(s: &Scaling) -> String {
    let mut t = String::from("## What the runs show\n\n");
    t += "**Independent agents (coupling none): DNNF size against K.** ";
    let none: Vec<_> = s.fits.iter().filter(|f| f.coupling == "none").collect();
    if none.is_empty() {
        t += "Not measured in this run.\n\n";
    }
    for f in &none {
        writeln!(
            t,
            "At n = {}, over K = 1..{} ({} points): total nodes ≈ **{:.1} · K {} {:.1}**, R² = {:.4}, \
             the largest residual {:.1} % of its total; nodes per agent stay between {:.0} and {:.0} \
             ({:.2}×).",
            f.levels,
            f.max_agents,
            f.points,
            f.slope,
            if f.intercept < 0.0 { "−" } else { "+" },
            f.intercept.abs(),
            f.r2,
            100.0 * f.max_rel_residual,
            f.per_agent_min,
            f.per_agent_max,
            f.per_agent_spread
        )
        .unwrap();
    }
    t += "\n**Decision latency against 3 × depth × RTT (chain and star, K ≤ 16).** ";
    let mut within = 0;
    let mut within_p50 = 0;
    // Runs over the bound: at the median, and at p99 alone.
    let (mut over_p50, mut over_p99): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    let mut total = 0;
    let mut worst: Option<(f64, String)> = None;
    // Against the sweep's pooled round trip, and the range of the runs' own.
    let (mut pooled, mut pooled_p50) = (0, 0);
    let mut own: Vec<f64> = Vec::new();
    for r in ran(s, "chain").chain(ran(s, "star")) {
        let Some(d) = &r.derived else { continue };
        if r.config.agents > 16 {
            continue;
        }
        total += 1;
        within += d.latency_within_bound as usize;
        if let Some(m) = &r.run {
            pooled += (m.tick_latency_us_p99 <= d.pooled_latency_bound_us) as usize;
            pooled_p50 += (m.tick_latency_us_p50 <= d.pooled_latency_bound_us) as usize;
            own.extend(m.rtt_p50_us);
            let cpu =
                m.agent_cpu_us_per_tick.unwrap_or(0.0) + m.launch_cpu_us_per_tick.unwrap_or(0.0);
            let table = r
                .sizes
                .as_ref()
                .and_then(|z| z.edge_entries.iter().max().copied())
                .unwrap_or(0);
            let over = format!(
                "{} K = {} n = {} ({:.1} ms of CPU per tick, tables up to {table} entries)",
                r.config.coupling,
                r.config.agents,
                r.config.levels,
                cpu / 1000.0
            );
            if m.tick_latency_us_p50 <= d.latency_bound_us {
                within_p50 += 1;
                if !d.latency_within_bound {
                    over_p99.push(over);
                }
            } else {
                over_p50.push(over);
            }
        }
        let tag = format!(
            "{} K = {} n = {}",
            r.config.coupling, r.config.agents, r.config.levels
        );
        if worst
            .as_ref()
            .is_none_or(|w| d.latency_p99_per_depth_rtt > w.0)
        {
            worst = Some((d.latency_p99_per_depth_rtt, tag));
        }
    }
    match worst {
        Some((w, tag)) => writeln!(
            t,
            "The tick latency p99 (from the world publishing the tick to the last decision in) \
             is within the bound in **{within} of {total}** runs, the median tick (p50) in \
             **{within_p50} of {total}**; the largest p99 ÷ (depth × RTT) is {w:.2} ({tag}). \
             {} {} A tick crosses the tree twice (tables up, choices down), each \
             agent-to-agent message {}, so its floor is about (2·depth − 1) round \
             trips; the rest is evaluation and scheduling of K processes on {} cores.{}",
            yardstick(&own, total, pooled, pooled_p50),
            tail(s.ticks),
            if direct_links(s) {
                "on one direct link"
            } else {
                "through the router"
            },
            s.cores,
            over_list(&over_p50, &over_p99, s.cores)
        )
        .unwrap(),
        None => t += "No chain or star run with K ≤ 16 ran.\n",
    }
    t += "\n**Does latency follow the depth of the agent tree, or K?** The agent tree is \
          balanced (depth ≈ log₂ K + 1). Per depth, the runs' median tick latency";
    let mut rows = String::new();
    for coupling in ["none", "chain", "star"] {
        let mut by_depth: Vec<(usize, Vec<usize>, Vec<f64>)> = Vec::new();
        for r in ran(s, coupling) {
            let (Some(z), Some(m)) = (&r.sizes, &r.run) else {
                continue;
            };
            match by_depth.iter_mut().find(|e| e.0 == z.depth) {
                Some(e) => {
                    e.1.push(r.config.agents);
                    e.2.push(m.tick_latency_us_p50);
                }
                None => {
                    by_depth.push((z.depth, vec![r.config.agents], vec![m.tick_latency_us_p50]))
                }
            }
        }
        by_depth.sort_by_key(|e| e.0);
        for (depth, mut ks, mut lat) in by_depth {
            ks.sort_unstable();
            ks.dedup();
            let p50 = crate::scaling::rtt::pct(&mut lat, 50);
            let ks: Vec<String> = ks.iter().map(|k| k.to_string()).collect();
            writeln!(
                rows,
                "| {coupling} | {depth} | {} | {p50:.0} | {:.1} |",
                ks.join(", "),
                p50 / s.rtt.p50_us
            )
            .unwrap();
        }
    }
    match rows.is_empty() {
        true => t += ": no run ran.\n",
        false => {
            t += ":\n\n| coupling | depth | K | tick latency p50 µs | p50 ÷ RTT |\n\
                  |---|---|---|---|---|\n";
            t += &rows;
        }
    }
    t += &latency_fits(s);
    t += "\n**Message volume against the DPOP lower bound.** ";
    let (mut env_bytes, mut env_msgs) = (0.0, 0.0);
    for m in s.runs.iter().filter_map(|r| r.run.as_ref()) {
        env_bytes += m.wire.table_bytes - m.wire.table_payload_bytes;
        env_msgs += m.wire.tables;
    }
    let envelope = env_bytes / f64::max(env_msgs, 1.0);
    let mut exact = 0;
    let mut tables_ok = 0;
    let mut edged = 0;
    let mut single = 0;
    let (mut merged, mut payload, mut bound) = (0, 0.0, 0.0);
    for r in &s.runs {
        let (Some(d), Some(m)) = (&r.derived, &r.run) else {
            continue;
        };
        if let Some(tb) = d.tables_per_bound {
            edged += 1;
            exact += m.wire.tables_as_recomputed as usize;
            tables_ok += (tb <= 1.5) as usize;
            let one = r
                .sizes
                .as_ref()
                .is_some_and(|z| z.edge_entries.iter().all(|&e| e == 1));
            single += (one && tb > 1.5) as usize;
            merged += (m.wire.table_payload_bytes < m.dpop_bound_bytes_per_tick) as usize;
            payload += m.wire.table_payload_bytes;
            bound += m.dpop_bound_bytes_per_tick;
        }
    }
    writeln!(
        t,
        "The bound of a tick is the sum over agent-tree edges of DPOP's table for that tick — \
         one cost per separator instance that the parent reached — each cost CBOR-encoded as \
         the wire encodes it. A child sends less: one cost per *entry*, and separator instances \
         that compile to one DNNF node share an entry, since they cost the same for every \
         query (node merging, carried across the agents' boundary). Of {edged} runs with a tree \
         edge, the costs that the agents sent are the tables recomputed from the parts to the \
         byte in **{exact}** (one table per edge per tick, same digest); they are below the \
         bound in **{merged}**, and all runs' costs together take {:.0} % of it. Whole table \
         messages, envelope included, are within 1.5 × the bound in **{tables_ok}**. The \
         envelope (protocol version, one tag of run and plan, tick, sender, body kind) takes \
         {envelope:.0} bytes per table message here, where protocol 2's maps took about 110. \
         Where tables are small the envelope is still the volume: {single} of the runs over \
         1.5 × have one-entry tables only (coupling none: an empty separator), whose costs take \
         2 bytes per edge — no message that names its run, plan, tick and sender comes within \
         1.5 × of that. Choices (one per edge), the world's tick and the agents' decisions come \
         on top (*B/tick all*).",
        100.0 * payload / f64::max(bound, 1.0)
    )
    .unwrap();
    t
}

/// Does latency follow K or depth? Least-squares fits of the tick latency p50 against
/// both, per coupling, and the CPU time of the largest run.
fn latency_fits(s: &Scaling) -> String {
    let mut rows = String::new();
    for coupling in ["none", "chain", "star"] {
        let pts: Vec<(f64, f64, f64)> = ran(s, coupling)
            .filter_map(|r| {
                let (z, m) = (r.sizes.as_ref()?, r.run.as_ref()?);
                Some((
                    r.config.agents as f64,
                    z.depth as f64,
                    m.tick_latency_us_p50,
                ))
            })
            .collect();
        if pts.len() < 3 {
            continue;
        }
        let by_k: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.2)).collect();
        let by_d: Vec<(f64, f64)> = pts.iter().map(|p| (p.1, p.2)).collect();
        let (sk, _, rk) = least_squares(&by_k);
        let (sd, _, rd) = least_squares(&by_d);
        writeln!(
            rows,
            "| {coupling} | {} | {sk:.0} | {rk:.3} | {sd:.0} | {rd:.3} |",
            pts.len()
        )
        .unwrap();
    }
    let mut t = match rows.is_empty() {
        true => "\nNo coupling ran at three configurations or more: no least-squares lines of \
                 the tick latency against K and depth.\n"
            .to_string(),
        false => format!(
            "\nLeast-squares lines of the tick latency p50 (all n) against K and against \
             depth:\n\n\
             | coupling | runs | µs per agent | R² against K | µs per level | R² against depth |\n\
             |---|---|---|---|---|---|\n{rows}"
        ),
    };
    t += &cpu_bound(s);
    let biggest = s
        .runs
        .iter()
        .filter(|r| r.status == Status::Ran)
        .max_by_key(|r| (r.config.agents, std::cmp::Reverse(r.config.levels)));
    if let Some(r) = biggest {
        let m = r.run.as_ref().expect("ran");
        if let (Some(a), Some(l)) = (m.agent_cpu_us_per_tick, m.launch_cpu_us_per_tick) {
            writeln!(
                t,
                "\nWhat the latency pays for at the largest K: at {} K = {} n = {}, the agent \
                 processes used {:.1} ms of CPU per tick together ({:.2} ms each) and the launch \
                 process (world and router) {:.1} ms; spread over {} cores that is {:.1} ms, \
                 against a tick latency p50 of {:.1} ms. Once K processes outnumber the cores, \
                 a tick waits for CPU, not for the network, and latency grows with K.",
                r.config.coupling,
                r.config.agents,
                r.config.levels,
                a / 1000.0,
                a / 1000.0 / r.config.agents as f64,
                l / 1000.0,
                s.cores,
                (a + l) / 1000.0 / s.cores as f64,
                m.tick_latency_us_p50 / 1000.0
            )
            .unwrap();
        }
    }
    t
}

/// Is a tick waiting for the network or for CPU? Per K, the tick latency p50 against the
/// CPU time that every process of the run (agents, world and router) spent per tick,
/// spread over the cores: near 1, the cores were busy for the whole of a tick, and a
/// round trip's wait was other processes' work. Nothing when no run measured its CPU.
fn cpu_bound(s: &Scaling) -> String {
    let points: Vec<(usize, f64, f64, u64)> = s
        .runs
        .iter()
        .filter(|r| r.status == Status::Ran)
        .filter_map(|r| {
            let m = r.run.as_ref()?;
            let cpu = m.agent_cpu_us_per_tick? + m.launch_cpu_us_per_tick?;
            Some((r.config.agents, m.tick_latency_us_p50, cpu, m.ticks))
        })
        .collect();
    cpu_table(&points, s.cores)
}

/// [`cpu_bound`]'s table from (K, tick latency p50 µs, CPU µs per tick of all processes,
/// ticks) per run.
fn cpu_table(points: &[(usize, f64, f64, u64)], cores: usize) -> String {
    // Per K: the ratios, and the rounding's shares of the CPU (see the page's words). A
    // process's reading is cut down to a clock tick at both ends of the window, uniformly:
    // off by the difference of two uniform errors, a standard deviation of tick ÷ √6.
    let mut by_k: BTreeMap<usize, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for &(k, latency, cpu, ticks) in points {
        if cpu <= 0.0 || ticks == 0 {
            continue;
        }
        let sd = CLOCK_TICK_US as f64 / 6f64.sqrt() * ((k + 1) as f64).sqrt() / ticks as f64;
        let (ratios, roundings) = by_k.entry(k).or_default();
        ratios.push(latency / (cpu / cores.max(1) as f64));
        roundings.push(sd / cpu);
    }
    if by_k.is_empty() {
        return String::new();
    }
    let mut t = format!(
        "\nWhere a tick's time goes: the tick latency p50 ÷ the CPU time per tick of every \
         process of the run (agents, world and router; *CPU ms/tick* below) spread over the \
         {} cores. Near 1, the cores were busy for nearly all of the tick, and what a round \
         trip would have waited for was other processes' work; near the number of cores or \
         above, the tick waited with cores idle, for the network or for wake-ups. The CPU \
         per tick also holds some work after the tick's last decision (the world's log, the \
         deadline thread's wake-up at the deadline), so the ratio reads a little low. /proc \
         counts CPU in 10 ms clock ticks, so each process's reading is off by up to one at \
         either end; *rounding* is the standard deviation that leaves in the CPU per tick \
         (10 ms ÷ √6 per process, K + 1 processes, over the run's ticks), as a share of it.\n\n\
         | K | runs | latency ÷ (CPU ÷ cores): median | min | max | rounding, median |\n\
         |---|---|---|---|---|---|\n",
        cores
    );
    for (k, (mut v, mut w)) in by_k {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(0.0, f64::max);
        writeln!(
            t,
            "| {k} | {} | {:.2} | {lo:.2} | {hi:.2} | {:.1} % |",
            v.len(),
            pct(&mut v, 50),
            100.0 * pct(&mut w, 50)
        )
        .unwrap();
    }
    t
}

/// Which round trip the latency bounds used: `own` holds the runs' own RTTs (of `total`
/// runs counted), `pooled` and `pooled_p50` how many were within with the sweep's instead.
fn yardstick(own: &[f64], total: usize, pooled: usize, pooled_p50: usize) -> String {
    if own.is_empty() {
        return "The bound uses the sweep's pooled RTT.".to_string();
    }
    let lo = own.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = own.iter().copied().fold(0.0, f64::max);
    let which = if own.len() == total {
        "Each run's bound uses".to_string()
    } else {
        // A run whose own measurement failed keeps the sweep's.
        format!(
            "{} of the {total} runs' bounds use (the others the sweep's pooled RTT)",
            own.len()
        )
    };
    format!(
        "{which} the RTT measured right after that run (the p50 of {} paced pings, from \
         {lo:.0} to {hi:.0} µs over these runs): the host as the run found it. Against the \
         sweep's pooled RTT instead, p99 is within in {pooled} and p50 in {pooled_p50}.",
        crate::scaling::RUN_PINGS
    )
}

/// The runs over the latency bound, each with the CPU its ticks took and its largest table.
fn over_list(over_p50: &[String], over_p99: &[String], cores: usize) -> String {
    if over_p50.is_empty() && over_p99.is_empty() {
        return String::new();
    }
    let mut t = String::new();
    if !over_p50.is_empty() {
        t += &format!(" The median is over the bound in: {}.", over_p50.join("; "));
    }
    if !over_p99.is_empty() {
        t += &format!(
            " The p99{} is over the bound in: {}.",
            if over_p50.is_empty() { "" } else { " alone" },
            over_p99.join("; ")
        );
    }
    t + &format!(
        " Each comes with the CPU time that the agents and the launch used per tick \
         together, to set against the bound's wall time on {cores} cores, and with the \
         largest table on a tree edge: where K processes outnumber the cores, or a table has \
         thousands of entries to evaluate, encode and decode, the host's CPU, not the \
         network, sets the latency."
    )
}

/// What a run's p99 is of its ticks: below 100 ticks, the slowest one.
fn tail(ticks: u64) -> String {
    let ticks = ticks.max(1) as usize;
    match ticks - crate::launch::percentile_rank(ticks, 99) {
        0 => format!("With {ticks} ticks per run a run's p99 is its slowest tick."),
        1 => format!("A run's p99 over its {ticks} ticks leaves out the slowest one."),
        out => format!("A run's p99 over its {ticks} ticks leaves out the slowest {out}."),
    }
}

#[cfg(test)]
mod tests {
    use super::{cpu_table, over_list, tail, yardstick};

    /// Worked by hand: at K = 2, 1000 µs of latency against 2000 µs of CPU on 2 cores is
    /// 1.00; the rounding is 10 ms ÷ √6 × √3 ÷ 100 ticks = 70.7 µs of 2000, 3.5 %, and at
    /// K = 8 it is × √9 ÷ 100 = 122.5 µs of 1000, 12.2 %. The median of three is the middle
    /// one; a run without CPU or ticks is left out.
    #[test]
    fn a_tick_is_put_against_its_cpu_over_the_cores() {
        assert_eq!(cpu_table(&[], 2), "");
        assert_eq!(cpu_table(&[(2, 1.0, 0.0, 100), (2, 1.0, 5.0, 0)], 2), "");
        let t = cpu_table(
            &[
                (8, 900.0, 1000.0, 100),
                (2, 1000.0, 2000.0, 100),
                (8, 1000.0, 1000.0, 100),
                (8, 1200.0, 1000.0, 100),
            ],
            2,
        );
        let rows: Vec<&str> = t
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| K"))
            .collect();
        assert_eq!(
            rows,
            [
                "| 2 | 1 | 1.00 | 1.00 | 1.00 | 3.5 % |",
                "| 8 | 3 | 2.00 | 1.80 | 2.40 | 12.2 % |"
            ],
            "{t}"
        );
    }

    #[test]
    fn the_page_names_the_runs_over_the_latency_bound() {
        assert_eq!(over_list(&[], &[], 2), "");
        let a = || vec!["chain K = 16 n = 1 (9.0 ms of CPU per tick)".to_string()];
        let p99 = over_list(&[], &a(), 2);
        assert!(
            p99.starts_with(" The p99 is over the bound in: chain K = 16 n = 1"),
            "{p99}"
        );
        assert!(!p99.contains("median"), "{p99}");
        let both = over_list(&a(), &a(), 2);
        assert!(
            both.starts_with(" The median is over the bound in: chain"),
            "{both}"
        );
        assert!(
            both.contains(" The p99 alone is over the bound in: chain"),
            "{both}"
        );
        assert!(both.contains("wall time on 2 cores"), "{both}");
    }

    #[test]
    fn the_page_says_when_a_p99_is_the_slowest_tick() {
        assert_eq!(
            tail(20),
            "With 20 ticks per run a run's p99 is its slowest tick."
        );
        assert_eq!(
            tail(99),
            "With 99 ticks per run a run's p99 is its slowest tick."
        );
        assert_eq!(
            tail(100),
            "A run's p99 over its 100 ticks leaves out the slowest one."
        );
        assert_eq!(
            tail(300),
            "A run's p99 over its 300 ticks leaves out the slowest 3."
        );
    }

    #[test]
    fn the_page_says_which_round_trip_each_bound_used() {
        assert_eq!(
            yardstick(&[], 3, 1, 2),
            "The bound uses the sweep's pooled RTT."
        );
        let all = yardstick(&[480.0, 520.0, 500.0], 3, 1, 2);
        assert!(all.starts_with("Each run's bound uses the RTT"), "{all}");
        assert!(all.contains("from 480 to 520 µs"), "{all}");
        assert!(all.contains("p99 is within in 1 and p50 in 2"), "{all}");
        let some = yardstick(&[480.0, 520.0], 3, 1, 2);
        assert!(
            some.starts_with("2 of the 3 runs' bounds use (the others the sweep's pooled RTT)"),
            "{some}"
        );
    }
}
