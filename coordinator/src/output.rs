//! What `uplan` prints: answers and statistics, as text for people and JSON for scripts
//! (SPEC §3, §4).

use serde_json::{json, Map, Value};
use uplan_compiler::domain::Domain;
use uplan_compiler::query::{Answer, Query};
use uplan_compiler::universal::UniversalPlan;
use uplan_compiler::Error;

/// `{"status": "plan", "cost": K, "levels": [[...], ...]}` or `{"status": "unreachable"}`.
pub fn answer_value(plan: &UniversalPlan, a: &Answer) -> Value {
    match a {
        Answer::Unreachable => json!({"status": "unreachable"}),
        Answer::Plan(p) => {
            let levels: Vec<Vec<&str>> = p
                .levels(plan.levels())
                .into_iter()
                .map(|ops| {
                    ops.into_iter()
                        .map(|o| plan.domain.operators[o].name.as_str())
                        .collect()
                })
                .collect();
            json!({"status": "plan", "cost": p.cost, "levels": levels})
        }
    }
}

pub fn answer_json(plan: &UniversalPlan, a: &Answer) -> String {
    answer_value(plan, a).to_string()
}

pub fn error_json(e: &Error) -> String {
    json!({"status": "error", "error": e.to_string()}).to_string()
}

pub fn answer_text(plan: &UniversalPlan, a: &Answer) -> String {
    match a {
        Answer::Unreachable => format!(
            "unreachable: no plan of {} levels reaches the goal\n",
            plan.levels()
        ),
        Answer::Plan(p) => {
            let mut s = format!("plan of cost {} in {} levels:\n", p.cost, plan.levels());
            for (i, ops) in p.levels(plan.levels()).into_iter().enumerate() {
                let names: Vec<&str> = ops
                    .into_iter()
                    .map(|o| plan.domain.operators[o].name.as_str())
                    .collect();
                let shown = if names.is_empty() {
                    "-".to_string()
                } else {
                    names.join(" ")
                };
                s.push_str(&format!("  level {i}: {shown}\n"));
            }
            s
        }
    }
}

/// One line of `--queries`: `{"state": {"V": "C", ...}, "goal": {"V": "C", ...}}`.
pub fn parse_query_line(domain: &Domain, line: &str) -> Result<Query, Error> {
    let v: Value =
        serde_json::from_str(line).map_err(|e| Error::Query(format!("not a JSON query: {e}")))?;
    let Value::Object(obj) = v else {
        return Err(Error::Query("a query must be a JSON object".into()));
    };
    if let Some(k) = obj.keys().find(|k| *k != "state" && *k != "goal") {
        return Err(Error::Query(format!(
            "unknown field '{k}' (expected state and goal)"
        )));
    }
    let pairs = |field: &str| -> Result<Vec<(String, String)>, Error> {
        let empty = Map::new();
        let m = match obj.get(field) {
            None if field == "goal" => &empty,
            None => return Err(Error::Query(format!("missing '{field}'"))),
            Some(Value::Object(m)) => m,
            Some(_) => return Err(Error::Query(format!("'{field}' must be an object"))),
        };
        m.iter()
            .map(|(k, v)| match v {
                Value::String(s) => Ok((k.clone(), s.clone())),
                _ => Err(Error::Query(format!(
                    "{field}: the value of '{k}' must be a string"
                ))),
            })
            .collect()
    };
    let s = pairs("state")?;
    let g = pairs("goal")?;
    Query::from_names(
        domain,
        s.iter().map(|(a, b)| (a.as_str(), b.as_str())),
        g.iter().map(|(a, b)| (a.as_str(), b.as_str())),
    )
}

/// Peak resident memory of this process in KiB, where the OS tells it.
pub fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

pub fn stats_value(plan: &UniversalPlan) -> Value {
    let s = &plan.stats;
    json!({
        "domain": plan.domain.name,
        "variables": plan.domain.variables.len(),
        "operators": plan.domain.operators.len(),
        "levels": plan.levels(),
        "semantics": plan.semantics().name(),
        "keep_zero_leaves": plan.keep_zero_leaves,
        "nodes": s.nodes,
        "edges": s.edges,
        "clauses": s.clauses,
        "cnf_vars": s.cnf_vars,
        "max_separator": s.max_separator,
        "max_context": s.max_context,
        "log2_max_instances": s.log2_max_instances,
        "cache_entries": s.cache_entries,
        "nodes_made": s.nodes_made,
        "tries": s.tries,
        "chosen_try": s.chosen_try,
        "aligned_tries": s.aligned_tries,
        "abandoned_tries": s.abandoned_tries,
        "chosen_aligned": s.chosen_aligned,
        "seed": plan.seed,
        "compile_ms": s.compile_ms,
        "pruned": s.pruned,
        "peak_rss_kib": peak_rss_kib(),
        "fingerprint": plan.fingerprint(),
    })
}

pub fn stats_json(plan: &UniversalPlan) -> String {
    stats_value(plan).to_string()
}

pub fn stats_text(plan: &UniversalPlan) -> String {
    let s = &plan.stats;
    format!(
        "domain        {} ({} variables, {} operators)\n\
         levels        {} ({})\n\
         nodes         {}\n\
         edges         {}\n\
         clauses       {} over {} CNF variables\n\
         max separator {} variables (max context {}, widest node 2^{} instances)\n\
         cache entries {}\n\
         compile       {:.1} ms, best of {} dtrees{} (try {}{})\n\
         peak memory   {}\n",
        plan.domain.name.as_deref().unwrap_or("-"),
        plan.domain.variables.len(),
        plan.domain.operators.len(),
        plan.levels(),
        plan.semantics().name(),
        s.nodes,
        s.edges,
        s.clauses,
        s.cnf_vars,
        s.max_separator,
        s.max_context,
        s.log2_max_instances,
        s.cache_entries,
        s.compile_ms,
        s.tries,
        match (s.aligned_tries, s.abandoned_tries) {
            (0, 0) => String::new(),
            (a, 0) => format!(", {a} agent-aligned"),
            (0, x) => format!(", {x} abandoned"),
            (a, x) => format!(", {a} agent-aligned, {x} abandoned"),
        },
        s.chosen_try,
        if s.chosen_aligned {
            ", agent-aligned"
        } else {
            ""
        },
        peak_rss_kib().map_or("-".into(), |k| format!("{:.1} MiB", k as f64 / 1024.0)),
    )
}
