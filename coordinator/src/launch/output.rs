//! What a run leaves in its output directory, and the line per tick on stdout.
//!
//! - `world.jsonl`: per tick, the true state before acting, the goal, what was executed
//!   (and refused as unsafe), the joint plan and its cost next to the centralized
//!   evaluation's, and the disturbances.
//! - `decisions.jsonl`: per agent per tick, its operators, mode, cost and latency. The
//!   mode is `coordinated` or `fallback` for a decision that reached the world within the
//!   tick, `down` for none from an agent that an injected fault kept from deciding (killed,
//!   stopped, or started again and not back yet), and `missing` for none otherwise.
//! - `summary.json`: the totals (see [`Stats::summary`]).
//!
//! Lines are flushed every tick, so an interrupted run leaves whole lines (they are the
//! record as the run goes, so they are appended in place; `summary.json` is written whole,
//! at the end). A tick goes into both records or into neither ([`append_tick`]). The same tick,
//! the world line with the agents' lines under `decisions`, is the record that the client
//! API publishes.

use super::faults::Recovery;
use super::world::{TickReport, World};
use serde_json::{json, Map, Value};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use uplan_agent::wire::Mode;
use uplan_compiler::domain::{Domain, OpId};
use uplan_compiler::query::{Answer, CostModel};

/// The live records of a run, as they are named in its directory: the world's ticks and
/// the agents' decisions.
const WORLD: &str = "world.jsonl";
const DECISIONS: &str = "decisions.jsonl";
pub const RECORDS: [&str; 2] = [WORLD, DECISIONS];

pub struct Outputs {
    world: Record,
    decisions: Record,
}

/// A live record (`world.jsonl`, `decisions.jsonl`), appended to a tick at a time in
/// whole lines: a write that fails part way — a full disk takes what fits — is cut back
/// to the last whole tick, so that the record never ends in half a line.
struct Record {
    path: PathBuf,
    file: File,
    /// The bytes of the whole ticks written.
    len: u64,
}

impl Record {
    fn create(path: &Path) -> Result<Record, String> {
        let file = File::create(path)
            .map_err(|e| format!("{}: {e}", uplan_compiler::error::path(path)))?;
        Ok(Record {
            path: path.to_path_buf(),
            file,
            len: 0,
        })
    }

    /// Append `lines` (each ending in a newline) whole, or not at all.
    fn append(&mut self, lines: &str) -> Result<(), String> {
        match self.file.write_all(lines.as_bytes()) {
            Ok(()) => {
                self.len += lines.len() as u64;
                Ok(())
            }
            Err(e) => {
                let kept = match self.cut(self.len) {
                    Ok(()) => "its last tick left out".to_string(),
                    Err(c) => format!("and could not be cut back to its last whole tick: {c}"),
                };
                Err(format!(
                    "{}: {e} ({kept})",
                    uplan_compiler::error::path(&self.path)
                ))
            }
        }
    }

    /// Cut the record back to its first `len` bytes, the end of a whole tick.
    fn cut(&mut self, len: u64) -> std::io::Result<()> {
        // Writes go on from the file's offset, so the cut must move it back too.
        self.file.set_len(len)?;
        std::io::Seek::seek(&mut self.file, std::io::SeekFrom::Start(len))?;
        self.len = len;
        Ok(())
    }
}

/// Append one tick's lines to both records, or to neither: when the second write fails
/// (a full disk), the first record loses the tick again, so that `world.jsonl` and
/// `decisions.jsonl` always hold the same ticks.
fn append_tick(
    first: &mut Record,
    first_lines: &str,
    second: &mut Record,
    second_lines: &str,
) -> Result<(), String> {
    let before = first.len;
    first.append(first_lines)?;
    second
        .append(second_lines)
        .map_err(|e| match first.cut(before) {
            Ok(()) => format!(
                "{e}; the tick is left out of {} too",
                uplan_compiler::error::path(&first.path)
            ),
            Err(c) => format!(
                "{e}; {} could not be cut back to the same tick: {c}",
                uplan_compiler::error::path(&first.path)
            ),
        })
}

pub fn assignment(d: &Domain, values: impl IntoIterator<Item = (usize, u16)>) -> Value {
    let mut m = Map::new();
    for (v, x) in values {
        let var = &d.variables[v];
        m.insert(
            var.name.clone(),
            Value::from(var.values[x as usize].as_str()),
        );
    }
    Value::Object(m)
}

pub fn state_value(d: &Domain, s: &[u16]) -> Value {
    assignment(d, s.iter().copied().enumerate())
}

pub fn goal_value(d: &Domain, g: &[Option<u16>]) -> Value {
    assignment(
        d,
        g.iter().enumerate().filter_map(|(v, x)| x.map(|x| (v, x))),
    )
}

fn names(d: &Domain, ops: impl IntoIterator<Item = OpId>) -> Vec<&str> {
    ops.into_iter()
        .map(|o| d.operators[o].name.as_str())
        .collect()
}

/// A line on stdout, or why it could not be written (a reader gone, `uplan launch ... |
/// head -1`; a full disk). The caller ends the run in order on an error, as on an
/// interrupt, rather than abort it half-way: see `Ctx::launch`.
pub fn say(line: &str) -> Result<(), String> {
    crate::sink::println(line).map_err(|e| e.to_string())
}

/// Running totals over the ticks.
#[derive(Default)]
pub struct Stats {
    pub ticks: u64,
    pub coordinated: u64,
    pub fallback: u64,
    pub missing: u64,
    pub down: u64,
    /// Per tick: every agent decided, coordinated, on this tick's tables.
    pub coordinated_ticks: Vec<bool>,
    pub unsafe_actions: u64,
    pub latencies: Vec<u64>,
    pub tick_latencies: Vec<u64>,
    /// Coordinated ticks whose joint cost differs from the centralized evaluation.
    pub cost_mismatches: u64,
    /// Coordinated ticks whose executed operators are not their joint plan's first
    /// level: some agent left out an operator of its own that the joint plan takes now.
    pub plan_mismatches: u64,
    pub goal_reached_at: Option<u64>,
}

/// The nearest-rank percentile.
pub fn percentile(v: &[u64], p: u32) -> Option<u64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    Some(s[percentile_rank(s.len(), p) - 1])
}

/// The 1-based rank, in ascending order, of the nearest-rank `p`th percentile of `len`
/// values (`len` ≥ 1): for p = 99 it is `len` itself below 100 values, the slowest.
pub fn percentile_rank(len: usize, p: u32) -> usize {
    (p as usize * len).div_ceil(100).max(1)
}

impl Stats {
    fn add(&mut self, r: &TickReport, central: Option<u64>) {
        self.ticks += 1;
        self.coordinated_ticks.push(r.coordinated);
        for (d, &excused) in r.decisions.iter().zip(&r.excused) {
            match d {
                Some(d) => {
                    match d.decision.mode {
                        Mode::Coordinated => self.coordinated += 1,
                        Mode::Fallback => self.fallback += 1,
                    }
                    self.latencies.push(d.decision.latency_us);
                }
                None if excused => self.down += 1,
                None => self.missing += 1,
            }
        }
        self.unsafe_actions += r.unsafe_ops.len() as u64;
        self.tick_latencies.extend(r.latency_us);
        if r.coordinated && r.cost != central {
            self.cost_mismatches += 1;
        }
        if let Some(first) = r
            .plan
            .as_ref()
            .and_then(|p| p.first())
            .filter(|_| r.coordinated)
        {
            let mut executed = r.executed.clone();
            executed.sort_unstable();
            if &executed != first {
                self.plan_mismatches += 1;
            }
        }
    }

    /// `summary.json`. Counts are of *agent-ticks* (one agent in one tick) unless named
    /// otherwise; every agent-tick is exactly one of `coordinated`, `fallback`, `down`
    /// and `missing`:
    ///
    /// - `coordinated`, `fallback`: a decision of that mode reached the world in the tick.
    /// - `down`: no decision, from an agent that an injected process fault kept from
    ///   deciding (killed; stopped; started again, continued, or cut off by a router
    ///   restart, until the first tick that starts with its liveliness token up).
    /// - `missing`: no decision otherwise. `deadline_misses` is this number: an agent
    ///   that was up decided nothing in time, not even a fallback.
    /// - `coordinated_ticks`: ticks in which every agent decided coordinated on fresh
    ///   tables; `recovery` lists, for every tick at which a fault ended with none other
    ///   active (`healed_at`), the first such tick at or after it and before the next
    ///   fault (`coordinated_at`, null if none) and the next fault's tick (`next_fault`);
    ///   `recovery_ticks_max` is the slowest, leaving out those the next fault cut short.
    /// - `unsafe_actions`: operators refused by the world's check (see `world`).
    /// - `cost_mismatches`, `plan_mismatches`: coordinated ticks whose joint cost is not
    ///   the centralized evaluation's, and whose executed operators are not the joint
    ///   plan's first level. Both are 0 in a run without faults (SPEC §5).
    /// - `messages_sent`, `bytes_sent`: every protocol message, by every process;
    ///   `tick_*`, `table_*` (with `table_payload_bytes`, the cost arrays alone, and
    ///   `table_digest`, see `wire::table_digest`), `choice_*`, `decision_*`: the same by
    ///   kind, as each sender counted them.
    /// - `dropped_*`: messages received and dropped, by every process; `injected_*`:
    ///   what `--faults` did to messages; `withheld_ops`: see `Counters::withheld`.
    /// - `goal`, `goal_reached_at`: the last goal (a client may have set it) and the first
    ///   tick, since it was set, at whose start it held.
    /// - `client_unapplied`: the clients' changes that were accepted (`key`, `change`,
    ///   `applies_from_tick`, `acknowledged`) but that no recorded tick ran with, because
    ///   the run was interrupted first. Those that the interrupted tick had taken are in
    ///   `goal` and `final_state`; those still waiting for the next tick are not.
    /// - `client_rejected_unreported`: puts refused after the last record (`key`,
    ///   `error`), which no record's `client_rejected` lists.
    pub fn summary(&self, w: &World, recovery: &[Recovery], extra: Map<String, Value>) -> Value {
        let c = w.totals();
        let d = w.domain();
        let worst = recovery
            .iter()
            .filter(|r| !r.cut_short())
            .map(|r| r.ticks())
            .try_fold(0, |m, t| t.map(|t| m.max(t)));
        let mut v = json!({
            "ticks": self.ticks,
            "agent_ticks": self.ticks * w.alive.len() as u64,
            "coordinated": self.coordinated,
            "fallback": self.fallback,
            "down": self.down,
            "missing": self.missing,
            "deadline_misses": self.missing,
            "coordinated_ticks": self.coordinated_ticks.iter().filter(|&&c| c).count(),
            "recovery": recovery.iter().map(|r| json!({
                "healed_at": r.healed_at,
                "coordinated_at": r.coordinated_at,
                "next_fault": r.next_fault,
                "ticks": r.ticks(),
            })).collect::<Vec<_>>(),
            // The slowest recovery; null when some heal point was never followed by a
            // coordinated tick before the run's end (one that the next fault cut short
            // does not count), and 0 when there was nothing to recover from.
            "recovery_ticks_max": worst,
            "unsafe_actions": self.unsafe_actions,
            "latency_us_p50": percentile(&self.latencies, 50),
            "latency_us_p99": percentile(&self.latencies, 99),
            "latency_us_max": self.latencies.iter().max(),
            "tick_latency_us_p50": percentile(&self.tick_latencies, 50),
            "tick_latency_us_p99": percentile(&self.tick_latencies, 99),
            "messages_sent": c.sent_messages,
            "bytes_sent": c.sent_bytes,
            // By kind, as each sender counted them (the world's own sends are its ticks
            // and the final stop).
            "tick_messages": w.counters.sent_messages,
            "tick_bytes": w.counters.sent_bytes,
            "table_messages": c.sent_tables,
            "table_bytes": c.sent_table_bytes,
            "table_payload_bytes": c.sent_table_payload,
            "table_digest": c.sent_table_digest,
            "choice_messages": c.sent_choices,
            "choice_bytes": c.sent_choice_bytes,
            "decision_messages": c.sent_decisions,
            "decision_bytes": c.sent_decision_bytes,
            "dropped_malformed": c.malformed,
            "dropped_foreign": c.foreign,
            "dropped_stale": c.stale,
            "withheld_ops": c.withheld,
            "injected_dropped": c.fault_dropped,
            "injected_duplicated": c.fault_duplicated,
            "injected_delayed": c.fault_delayed,
            "injected_reordered": c.fault_reordered,
            "cost_mismatches": self.cost_mismatches,
            "goal_reached_at": self.goal_reached_at,
            "goal_reached": w.goal.iter().zip(&w.state).all(|(g, s)| g.is_none_or(|g| g == *s)),
            "final_state": state_value(d, &w.state),
            "goal": goal_value(d, &w.goal),
        });
        // Beside the rest, since one more key would pass `json!`'s recursion limit.
        v["plan_mismatches"] = self.plan_mismatches.into();
        let (unapplied, unreported) = w.inbox.leftovers(d);
        v["client_unapplied"] = unapplied;
        v["client_rejected_unreported"] = unreported;
        v.as_object_mut().unwrap().extend(extra);
        v
    }
}

impl Outputs {
    pub fn create(dir: &Path) -> Result<Outputs, String> {
        Ok(Outputs {
            world: Record::create(&dir.join(WORLD))?,
            decisions: Record::create(&dir.join(DECISIONS))?,
        })
    }

    /// Write one tick's lines and count it in `stats`; a tick that cannot be written is
    /// neither in the records nor in `stats`. Returns the tick's record for the
    /// clients and its line for stdout.
    pub fn tick(
        &mut self,
        w: &World,
        r: &TickReport,
        stats: &mut Stats,
    ) -> Result<(String, String), String> {
        let d = w.domain();
        let model: CostModel = w.cost_model();
        let split = |c: Option<u64>| c.map(|c| model.split(c).0);
        let (central_status, central) = match &r.central {
            Answer::Plan(p) => ("plan", Some(p.cost)),
            Answer::Unreachable => ("unreachable", None),
        };
        let goal_holds = r
            .goal
            .iter()
            .zip(&r.state)
            .all(|(g, s)| g.is_none_or(|g| g == *s));
        let status = match (r.coordinated, r.cost) {
            (true, Some(_)) => "plan",
            (true, None) => "unreachable",
            (false, _) => "degraded",
        };
        let mut line = json!({
            "tick": r.tick,
            "state": state_value(d, &r.state),
            "goal": goal_value(d, &r.goal),
            "goal_set_by_client": r.goal_changed,
            "observed": assignment(d, r.observed.iter().copied()),
            "client_rejected": r.client_rejected.iter().map(|(key, error)| json!({
                "key": key, "error": error,
            })).collect::<Vec<_>>(),
            "goal_holds": goal_holds,
            "executed": names(d, r.executed.iter().copied()),
            "unsafe": r.unsafe_ops.iter().map(|u| json!({
                "agent": d.agents[u.agent], "op": d.operators[u.op].name, "why": u.why,
            })).collect::<Vec<_>>(),
            "status": status,
            "coordinated": r.coordinated,
            "cost": r.cost,
            "centralized_status": central_status,
            "centralized_cost": central,
            "plan": r.plan.as_ref().map(|ls| ls.iter().map(|l| names(d, l.iter().copied())).collect::<Vec<_>>()),
            "disturbed": assignment(d, r.disturbed.iter().copied()),
            "latency_us": r.latency_us,
        });
        let mut lines = Vec::with_capacity(r.decisions.len());
        let mut text = String::new();
        for (a, got) in r.decisions.iter().enumerate() {
            let line = match got {
                Some(g) => json!({
                    "tick": r.tick,
                    "agent": d.agents[a],
                    "ops": names(d, g.decision.ops.iter().map(|&o| o as usize)),
                    "mode": g.decision.mode.name(),
                    "cost": split(g.decision.cost),
                    "entry": g.decision.entry,
                    "latency_us": g.decision.latency_us,
                    "stale_children": g.decision.stale_children.iter().map(|&c| d.agents[c as usize].as_str()).collect::<Vec<_>>(),
                }),
                // Every field as in a decision, so that a reader need not ask which kind
                // of line it has: no decision, no children stood in for.
                None => json!({
                    "tick": r.tick, "agent": d.agents[a], "ops": [],
                    "mode": if r.excused[a] { "down" } else { "missing" },
                    "cost": null, "entry": null, "latency_us": null, "stale_children": [],
                }),
            };
            text += &line.to_string();
            text.push('\n');
            lines.push(line);
        }
        append_tick(
            &mut self.world,
            &format!("{line}\n"),
            &mut self.decisions,
            &text,
        )?;
        // Counted once recorded: a tick that did not fit is in none of `stats`' totals
        // (the world did act in it, and its messages were counted as they came).
        // A new goal is a new task: when it is first reached is counted afresh.
        if r.goal_changed {
            stats.goal_reached_at = None;
        }
        if goal_holds && stats.goal_reached_at.is_none() {
            stats.goal_reached_at = Some(r.tick);
        }
        stats.add(r, central);
        line["decisions"] = Value::Array(lines);
        Ok((line.to_string(), tick_line(w, r, central)))
    }
}

/// `tick   3  cost 7 (centralized 7)  r1: drive[r1,base,ridge]  r2 [fallback]: -`
fn tick_line(w: &World, r: &TickReport, central: Option<u64>) -> String {
    let d = w.domain();
    let show = |c: Option<u64>| c.map_or("-".to_string(), |c| c.to_string());
    let mut s = format!("tick {:>3}  ", r.tick);
    if r.coordinated {
        s += &format!("cost {} (centralized {})", show(r.cost), show(central));
    } else {
        s += &format!("degraded (centralized {})", show(central));
    }
    for (a, got) in r.decisions.iter().enumerate() {
        let tag = match got {
            None if r.excused[a] => " [down]",
            None => " [missing]",
            Some(g) if g.decision.mode == Mode::Fallback => " [fallback]",
            Some(_) => "",
        };
        let ops: Vec<String> = got
            .iter()
            .flat_map(|g| g.decision.ops.iter())
            .map(|&o| {
                let o = o as usize;
                let refused = r.unsafe_ops.iter().any(|u| u.agent == a && u.op == o);
                // A name is shown with its control characters escaped, as on every
                // line meant for a terminal.
                let name = uplan_compiler::names::quote(&d.operators[o].name);
                format!("{}{name}", if refused { "!" } else { "" })
            })
            .collect();
        let ops = if ops.is_empty() {
            "-".to_string()
        } else {
            ops.join(" ")
        };
        // As `--faults` writes the name: a `:` in it is not the one that ends it.
        s += &format!("  {}{tag}: {ops}", uplan_agent::faults::show(&d.agents[a]));
    }
    if !r.disturbed.is_empty() {
        let dist: Vec<String> = r
            .disturbed
            .iter()
            .map(|&(v, x)| d.show(uplan_compiler::domain::Assignment { var: v, value: x }))
            .collect();
        s += &format!("  ~ {}", dist.join(" "));
    }
    s
}

/// The launch's last line on stdout, from its summary.
pub fn final_line(s: &Value, agents: usize, dir: &Path) -> String {
    let g = |k: &str| s[k].to_string();
    let reached = match s["goal_reached_at"].as_u64() {
        Some(t) => format!("goal reached at tick {t}"),
        None if s["goal_reached"].as_bool() == Some(true) => {
            "goal reached after the last tick".into()
        }
        None => "goal not reached".into(),
    };
    // Never expected, so said only when it happened.
    let mismatches = match (s["cost_mismatches"].as_u64(), s["plan_mismatches"].as_u64()) {
        (Some(0), Some(0)) => String::new(),
        _ => format!(
            ", {} costing other than centralized, {} not executed as planned",
            g("cost_mismatches"),
            g("plan_mismatches")
        ),
    };
    use crate::output::{counted, counted_at};
    format!(
        "{}: {} x {}: {} coordinated, {} fallback, {} down, {} missing, {} unsafe{mismatches}; {reached}; \
         decision latency p50 {} µs, p99 {} µs; {} messages, {} bytes; wrote {}",
        if s["interrupted"].as_bool() == Some(true) { "interrupted" } else { "done" },
        counted_at(s, "ticks", "tick"),
        counted(agents as u64, "agent"),
        g("coordinated"),
        g("fallback"),
        // Every agent-tick is one of the four: the line adds up to ticks x agents.
        g("down"),
        g("missing"),
        g("unsafe_actions"),
        g("latency_us_p50"),
        g("latency_us_p99"),
        g("messages_sent"),
        g("bytes_sent"),
        uplan_compiler::error::path(dir)
    )
}

#[cfg(test)]
mod tests {
    use super::percentile;

    #[test]
    fn nearest_rank_percentiles() {
        assert_eq!(percentile(&[], 50), None);
        assert_eq!(percentile(&[5], 99), Some(5));
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(percentile(&v, 50), Some(50));
        assert_eq!(percentile(&v, 99), Some(99));
        assert_eq!(percentile(&[3, 1, 2], 50), Some(2));
    }

    /// The last line counts every kind of agent-tick, so that its counts add up to
    /// ticks × agents (it left out `down`: "42 coordinated, 13 fallback, 0 missing" of 60).
    #[test]
    fn the_last_line_counts_every_agent_tick() {
        let s = serde_json::json!({
            "ticks": 3, "coordinated": 3, "fallback": 1, "down": 2, "missing": 0,
            "unsafe_actions": 0, "cost_mismatches": 0, "plan_mismatches": 0,
            "goal_reached_at": 1, "latency_us_p50": 10, "latency_us_p99": 20,
            "messages_sent": 5, "bytes_sent": 100,
        });
        let line = super::final_line(&s, 2, std::path::Path::new("runs/r"));
        assert!(
            line.starts_with(
                "done: 3 ticks x 2 agents: 3 coordinated, 1 fallback, 2 down, 0 missing, 0 unsafe;"
            ),
            "{line}"
        );
        let mut one = s.clone();
        one["ticks"] = 1.into();
        let line = super::final_line(&one, 1, std::path::Path::new("runs/r"));
        assert!(line.starts_with("done: 1 tick x 1 agent: "), "{line}");
    }

    /// When the second record cannot take a tick (a full disk), the first loses it
    /// again: `world.jsonl` and `decisions.jsonl` hold the same ticks, and the next
    /// write goes on from the end of the last whole one. (Before, `world.jsonl` kept the
    /// tick that `decisions.jsonl` could not take.)
    #[test]
    fn a_tick_goes_into_both_records_or_neither() {
        use super::{append_tick, Record};
        let d = crate::sink::Dir::new("records-both");
        let (w, x) = (d.0.join("world.jsonl"), d.0.join("decisions.jsonl"));
        let mut world = Record::create(&w).unwrap();
        let mut decisions = Record::create(&x).unwrap();
        append_tick(&mut world, "{\"tick\":0}\n", &mut decisions, "{\"d\":0}\n").unwrap();
        // A handle that cannot write stands for a disk that takes no more.
        let mut full = Record {
            path: x.clone(),
            file: std::fs::File::open(&x).unwrap(),
            len: decisions.len,
        };
        let e = append_tick(&mut world, "{\"tick\":1}\n", &mut full, "{\"d\":1}\n").unwrap_err();
        assert!(
            e.contains("decisions.jsonl")
                && e.contains("the tick is left out of")
                && e.contains("world.jsonl too"),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&w).unwrap(), "{\"tick\":0}\n");
        assert_eq!(std::fs::read_to_string(&x).unwrap(), "{\"d\":0}\n");
        append_tick(&mut world, "{\"tick\":1}\n", &mut decisions, "{\"d\":1}\n").unwrap();
        assert_eq!(
            std::fs::read_to_string(&w).unwrap(),
            "{\"tick\":0}\n{\"tick\":1}\n"
        );
        assert_eq!(
            std::fs::read_to_string(&x).unwrap(),
            "{\"d\":0}\n{\"d\":1}\n"
        );
    }
}
