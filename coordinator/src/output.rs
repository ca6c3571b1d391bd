//! What `uplan` prints: answers and statistics, as text for people and JSON for scripts
//! (SPEC §3, §4).

use serde::de::{Deserialize, Deserializer, Error as _, MapAccess, Visitor};
use serde_json::value::RawValue;
use serde_json::{json, Value};
use std::collections::HashSet;
use std::marker::PhantomData;
use uplan_compiler::domain::Domain;
use uplan_compiler::names;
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

/// `n` and its noun, in the singular for one: "1 level", "2 levels".
pub fn counted(n: impl Into<u64>, noun: &str) -> String {
    match n.into() {
        1 => format!("1 {noun}"),
        n => format!("{n} {noun}s"),
    }
}

/// [`counted`] of the count at `key` of a JSON report (0 where it has none).
pub fn counted_at(report: &Value, key: &str, noun: &str) -> String {
    counted(report[key].as_u64().unwrap_or(0), noun)
}

pub fn answer_text(plan: &UniversalPlan, a: &Answer) -> String {
    let levels = counted(plan.levels(), "level");
    match a {
        Answer::Unreachable => format!("unreachable: no plan of {levels} reaches the goal\n"),
        Answer::Plan(p) => {
            let mut s = format!("plan of cost {} in {levels}:\n", p.cost);
            for (i, ops) in p.levels(plan.levels()).into_iter().enumerate() {
                // For a terminal: control characters in a name are shown escaped.
                let names: Vec<_> = ops
                    .into_iter()
                    .map(|o| names::quote(&plan.domain.operators[o].name))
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

/// One line of `--queries`: `{"state": {"V": "C", ...}, "goal": {"V": "C", ...}}`, both
/// fields required (`{}` is the empty goal). A field or a variable given twice is refused,
/// as `--state V=C,V=D` is: JSON would keep the last one without a word.
pub fn parse_query_line(domain: &Domain, line: &str) -> Result<Query, Error> {
    let bad = |e: serde_json::Error| Error::Query(format!("not a JSON query: {e}"));
    let fields = serde_json::from_str::<Members<&RawValue>>(line).map_err(bad)?;
    if let Some((k, _)) = fields.0.iter().find(|(k, _)| k != "state" && k != "goal") {
        return Err(Error::Query(format!(
            "unknown field '{}' (expected state and goal)",
            uplan_compiler::error::escape_controls(k)
        )));
    }
    let pairs = |field: &str| -> Result<Vec<(String, String)>, Error> {
        let Some((_, raw)) = fields.0.iter().find(|(k, _)| k == field) else {
            return Err(Error::Query(format!(
                "missing '{field}'{}",
                if field == "goal" {
                    " ({} is the empty goal)"
                } else {
                    ""
                }
            )));
        };
        if !raw.get().starts_with('{') {
            return Err(Error::Query(format!("'{field}' must be an object")));
        }
        // Where `raw` starts in `line`, which it borrows from: a position in the error
        // of parsing it alone is one in the line once this is added.
        let offset = raw.get().as_ptr() as usize - line.as_ptr() as usize;
        let members = serde_json::from_str::<Members<Value>>(raw.get())
            .map_err(|e| Error::Query(format!("{field}: {}", in_line(&e, offset))))?;
        members
            .0
            .into_iter()
            .map(|(k, v)| match v {
                Value::String(s) => Ok((k, s)),
                _ => Err(Error::Query(format!(
                    "{field}: the value of '{}' must be a string",
                    uplan_compiler::error::escape_controls(&k)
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

/// `e`, from parsing the part of a one-line text that starts at byte `offset`, with its
/// column counted in the whole line.
fn in_line(e: &serde_json::Error, offset: usize) -> String {
    let said = e.to_string();
    let at = format!(" at line {} column {}", e.line(), e.column());
    match said.strip_suffix(&at) {
        Some(what) if e.line() == 1 => {
            format!("{what} at line 1 column {}", offset + e.column())
        }
        _ => said,
    }
}

/// A JSON object's members in the order given, each key at most once.
struct Members<V>(Vec<(String, V)>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Members<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit<V>(PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for Visit<V> {
            type Value = Members<V>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Members<V>, A::Error> {
                let (mut seen, mut out) = (HashSet::new(), Vec::new());
                while let Some(k) = map.next_key::<String>()? {
                    if !seen.insert(k.clone()) {
                        return Err(A::Error::custom(format!("'{k}' given twice")));
                    }
                    out.push((k, map.next_value()?));
                }
                Ok(Members(out))
            }
        }
        d.deserialize_map(Visit(PhantomData))
    }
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
        "domain        {} ({}, {})\n\
         levels        {} ({})\n\
         nodes         {}\n\
         edges         {}\n\
         clauses       {} over {} CNF variables\n\
         max separator {} (max context {}, widest node 2^{} instances)\n\
         cache entries {}\n\
         compile       {:.1} ms, best of {} dtrees{} (try {}{})\n\
         peak memory   {}\n",
        names::quote(plan.domain.name.as_deref().unwrap_or("-")),
        counted(plan.domain.variables.len() as u64, "variable"),
        counted(plan.domain.operators.len() as u64, "operator"),
        plan.levels(),
        plan.semantics().name(),
        s.nodes,
        s.edges,
        s.clauses,
        s.cnf_vars,
        counted(s.max_separator as u64, "variable"),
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

#[cfg(test)]
mod tests {
    use super::parse_query_line;
    use uplan_compiler::parse::parse_domain;

    fn error(line: &str) -> String {
        let d = parse_domain(
            "two.dom",
            "(make-op :name go :prec (x=a) :post (x=b y=b))\n(make-op :name back :post (y=a))",
        )
        .unwrap();
        match parse_query_line(&d, line) {
            Ok(q) => panic!("{line} was accepted: {q:?}"),
            Err(e) => e.to_string(),
        }
    }

    /// One of a thing is singular ("plan of cost 1 in 1 levels" was not English).
    #[test]
    fn answers_and_statistics_count_in_english() {
        let d = parse_domain("one.dom", "(make-op :name go :prec (x=a) :post (x=b))").unwrap();
        let plan = uplan_compiler::universal::UniversalPlan::compile(
            d,
            1,
            Default::default(),
            &Default::default(),
        )
        .unwrap();
        let q =
            parse_query_line(&plan.domain, r#"{"state": {"x": "a"}, "goal": {"x": "b"}}"#).unwrap();
        let text = super::answer_text(&plan, &plan.evaluator().evaluate(&q));
        assert!(text.starts_with("plan of cost 1 in 1 level:\n"), "{text}");
        let stats = super::stats_text(&plan);
        assert!(stats.contains("(1 variable, 1 operator)"), "{stats}");
        assert_eq!(super::counted(2u64, "level"), "2 levels");
        assert_eq!(super::counted(0u64, "level"), "0 levels");
    }

    #[test]
    fn a_well_formed_line_is_a_query() {
        let d = parse_domain("one.dom", "(make-op :name go :prec (x=a) :post (x=b))").unwrap();
        let q = parse_query_line(&d, r#"{"goal": {}, "state": {"x": "b"}}"#).unwrap();
        assert!(q.goal.iter().all(Option::is_none), "{q:?}");
        assert!(parse_query_line(&d, r#"{"state": {"x": "a"}, "goal": {"x": "b"}}"#).is_ok());
    }

    /// JSON keeps the last of two equal keys without a word; a query must not.
    #[test]
    fn a_key_given_twice_is_refused() {
        let e = error(r#"{"state": {"x": "a", "y": "a", "x": "b"}, "goal": {}}"#);
        assert!(e.contains("state: 'x' given twice"), "{e}");
        let e = error(r#"{"state": {"x": "a", "y": "a"}, "goal": {"y": "a", "y": "b"}}"#);
        assert!(e.contains("goal: 'y' given twice"), "{e}");
        let e =
            error(r#"{"state": {"x": "a", "y": "a"}, "state": {"x": "b", "y": "a"}, "goal": {}}"#);
        assert!(e.contains("'state' given twice"), "{e}");
        // The column is the line's, not the object's: the end of the second "x".
        let line = r#"{"state": {"x": "a", "y": "a", "x": "b"}, "goal": {}}"#;
        let column = line.find(r#""x": "b""#).unwrap() + r#""x""#.len();
        let e = error(line);
        assert!(e.ends_with(&format!("at line 1 column {column}")), "{e}");
    }

    #[test]
    fn both_fields_are_required() {
        let e = error(r#"{"state": {"x": "a", "y": "a"}}"#);
        assert!(e.contains("missing 'goal' ({} is the empty goal)"), "{e}");
        let e = error(r#"{"goal": {}}"#);
        assert!(e.contains("missing 'state'"), "{e}");
    }

    #[test]
    fn shapes_that_are_not_queries() {
        let cases = [
            (
                "[1, 2]",
                "not a JSON query: invalid type: sequence, expected a JSON object",
            ),
            ("not json", "not a JSON query"),
            (r#"{"state": [], "goal": {}}"#, "'state' must be an object"),
            (
                r#"{"state": {"x": 1, "y": "a"}, "goal": {}}"#,
                "the value of 'x' must be a string",
            ),
            (
                r#"{"state": {"x\u001b[2J": 1}, "goal": {}}"#,
                r"the value of 'x\u{1b}[2J' must be a string",
            ),
            (
                r#"{"state": {"x": "a", "y": "a"}, "goal": {}, "why": 1}"#,
                "unknown field 'why'",
            ),
            (
                r#"{"state": {"x": "a", "y": "a"}, "goal": {}, "w\u0007y": 1}"#,
                r"unknown field 'w\u{7}y'",
            ),
            (
                r#"{"state": {"x": "a", "y": "q"}, "goal": {}}"#,
                "unknown value 'q'",
            ),
        ];
        for (line, want) in cases {
            let e = error(line);
            assert!(e.contains(want), "{line}: {e}");
        }
    }
}
