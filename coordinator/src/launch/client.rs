//! The client API of a run: what a program outside the run — a Python script on
//! `eclipse-zenoh`, a dashboard, a real robot's sensor bridge — sees and changes.
//!
//! The agents' own protocol (`uplan_agent::wire`) is CBOR by index and tied to one
//! compile's fingerprint; a client should need neither. So the client API is JSON, and
//! everything in it is named as in the domain file: variables, values, operators, agents.
//! Keys, for a run `R` (`uplan_agent::keys::client`):
//!
//! | key | kind | payload |
//! |---|---|---|
//! | `uplan/R/client/info` | queryable | reply: the run, its agents, variables and operators |
//! | `uplan/R/client/decisions` | the world publishes | one record per tick, after it acted |
//! | `uplan/R/client/goal` | queryable, subscriber | `{"V": "C", ...}`: the new goal |
//! | `uplan/R/client/observation` | queryable, subscriber | `{"V": "C", ...}`: observed values |
//!
//! **Goal.** A new goal replaces the old one as a whole (any subset of the variables; `{}`
//! is the empty goal, which always holds) from the next tick the world publishes.
//! **Observation.** Observed values overwrite the world's true state before the next tick
//! is published: the client is the sensor of a world the simulation does not model. Both
//! are checked when they arrive, by name, and applied whole or not at all. Sent as a
//! query (`get` with the JSON as payload) the client gets a reply, `{"status": "ok",
//! "applies_from_tick": T}` or an error reply `{"status": "error", "error": "..."}` that
//! names what was wrong. Sent as a plain `put`, there is no one to tell: a rejected one
//! is listed in the next tick's record (`client_rejected`) and on stderr.
//!
//! A record on `decisions` is the line of `world.jsonl` for that tick (state, goal,
//! executed operators, joint plan, costs, what was observed) plus every agent's decision
//! (`decisions`, the lines of `decisions.jsonl`). docs/python.md shows the whole exchange
//! from Python.

use serde_json::{json, Map, Value};
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::{Domain, VarId};

/// What a client asks to change.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Goal,
    Observation,
}

impl Kind {
    pub fn key(self) -> &'static str {
        match self {
            Kind::Goal => "goal",
            Kind::Observation => "observation",
        }
    }
}

/// A change that arrived, and the query to answer when it was one.
pub struct Request {
    pub kind: Kind,
    pub payload: Vec<u8>,
    pub query: Option<zenoh::query::Query>,
}

/// A checked change, ready to apply at the start of a tick.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Change {
    Goal(Vec<Option<u16>>),
    Observation(Vec<(VarId, u16)>),
}

/// Parse a client's `{"V": "C", ...}` against the domain: every variable and value must
/// be declared, each variable named once (JSON objects may repeat a key; the later would
/// silently win).
pub fn assignment(d: &Domain, payload: &[u8]) -> Result<Vec<(VarId, u16)>, String> {
    let text = std::str::from_utf8(payload).map_err(|_| "the payload is not UTF-8".to_string())?;
    // serde_json keeps the last of repeated keys: read the pairs in order instead, so that
    // a repeat is refused rather than half-applied.
    let pairs: Vec<(String, Value)> = serde_json::from_str::<Pairs>(text)
        .map_err(|e| format!("the payload is not a JSON object of variable names: {e}"))?
        .0;
    let mut out: Vec<(VarId, u16)> = Vec::with_capacity(pairs.len());
    for (raw, value) in pairs {
        // Quoted back as every message quotes input: control characters escaped.
        let name = uplan_compiler::error::escape_controls(&raw);
        let Some(v) = d.var_by_name(&raw) else {
            let known: Vec<&str> = d.variables.iter().map(|v| v.name.as_str()).collect();
            return Err(format!(
                "unknown variable '{name}' (the domain has: {})",
                known.join(", ")
            ));
        };
        let var = &d.variables[v];
        let Some(c) = value.as_str() else {
            return Err(format!(
                "the value of '{name}' must be a string (one of: {}), not {value}",
                var.values.join(", ")
            ));
        };
        let Some(x) = var.values.iter().position(|x| x == c) else {
            return Err(format!(
                "'{name}' has no value '{}' (its values: {})",
                uplan_compiler::error::escape_controls(c),
                var.values.join(", ")
            ));
        };
        if out.iter().any(|&(w, _)| w == v) {
            return Err(format!("'{name}' is named twice"));
        }
        out.push((v, x as u16));
    }
    Ok(out)
}

/// A JSON object as its key–value pairs in order, repeats kept.
struct Pairs(Vec<(String, Value)>);

impl<'de> serde::Deserialize<'de> for Pairs {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Pairs, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Pairs;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object such as {\"V\": \"C\"}")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Pairs, A::Error> {
                let mut v = Vec::new();
                while let Some(kv) = m.next_entry::<String, Value>()? {
                    v.push(kv);
                }
                Ok(Pairs(v))
            }
        }
        d.deserialize_map(Visit)
    }
}

/// Check a request's payload.
pub fn check(d: &Domain, kind: Kind, payload: &[u8]) -> Result<Change, String> {
    let a = assignment(d, payload)?;
    Ok(match kind {
        Kind::Goal => {
            let mut goal = vec![None; d.variables.len()];
            for (v, x) in a {
                goal[v] = Some(x);
            }
            Change::Goal(goal)
        }
        Kind::Observation if a.is_empty() => {
            return Err("an observation must name at least one variable".into())
        }
        Kind::Observation => Change::Observation(a),
    })
}

/// The reply to `uplan/R/client/info`: what a client needs to name things.
pub fn info(dist: &Distribution, run: &str, ticks: u64, tick_ms: u64) -> String {
    let d = &dist.plan.domain;
    let variables: Map<String, Value> = d
        .variables
        .iter()
        .map(|v| (v.name.clone(), json!(v.values)))
        .collect();
    let operators: Vec<Value> = d
        .operators
        .iter()
        .map(|o| json!({"name": o.name, "agent": o.agent.map(|a| &d.agents[a])}))
        .collect();
    json!({
        "run": run,
        "fingerprint": dist.fingerprint(),
        "levels": dist.plan.levels(),
        "ticks": ticks,
        "tick_ms": tick_ms,
        "agents": d.agents,
        "root": dist.parts[dist.root].name,
        "variables": variables,
        "operators": operators,
    })
    .to_string()
}

/// Answer a change sent as a query, without waiting on the reply. The reply goes on
/// `key`, the run's own (`uplan/R/client/goal`, say), not on the query's key expression,
/// which may be a wildcard that other runs answer too: a client takes only the replies on
/// its run's key.
pub fn reply(query: zenoh::query::Query, key: String, answer: Result<u64, String>) {
    tokio::spawn(async move {
        let sent = match answer {
            Ok(t) => {
                let ok = json!({"status": "ok", "applies_from_tick": t}).to_string();
                query.reply(key, ok).await
            }
            Err(e) => {
                let err = json!({"status": "error", "error": e}).to_string();
                query.reply_err(err).await
            }
        };
        if let Err(e) = sent {
            tracing::warn!("replying to a client: {e}");
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use uplan_compiler::parse::parse_domain;

    fn rovers() -> Domain {
        let path = format!("{}/../domains/rovers.dom", env!("CARGO_MANIFEST_DIR"));
        parse_domain(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
    }

    #[test]
    fn goals_and_observations_by_name() {
        let d = rovers();
        let v = d.var_by_name("pos-r1").unwrap();
        let crater = d.variables[v].values.iter().position(|x| x == "crater");
        let Change::Goal(g) = check(&d, Kind::Goal, br#"{"pos-r1": "crater"}"#).unwrap() else {
            panic!()
        };
        assert_eq!(g[v], crater.map(|x| x as u16));
        assert_eq!(g.iter().filter(|x| x.is_some()).count(), 1);
        assert_eq!(
            check(&d, Kind::Goal, b"{}"),
            Ok(Change::Goal(vec![None; d.variables.len()]))
        );
        assert_eq!(
            check(&d, Kind::Observation, br#"{"pos-r1": "crater"}"#),
            Ok(Change::Observation(vec![(v, crater.unwrap() as u16)]))
        );
    }

    #[test]
    fn bad_requests_say_what_is_wrong() {
        let d = rovers();
        let err = |kind, p: &str| check(&d, kind, p.as_bytes()).unwrap_err();
        assert!(err(Kind::Goal, r#"{"nope": "t"}"#).contains("unknown variable 'nope'"));
        let e = err(Kind::Goal, r#"{"pos-r1": "moon"}"#);
        assert!(
            e.contains("'pos-r1' has no value 'moon'") && e.contains("crater"),
            "{e}"
        );
        assert!(err(Kind::Goal, r#"{"pos-r1": 3}"#).contains("must be a string"));
        // Input quoted back has its control characters escaped.
        let e = err(Kind::Goal, r#"{"x\u001b[2J": "t"}"#);
        assert!(e.contains(r"unknown variable 'x\u{1b}[2J'"), "{e}");
        let e = err(Kind::Goal, r#"{"pos-r1": "\u0007"}"#);
        assert!(e.contains(r"has no value '\u{7}'"), "{e}");
        assert!(err(Kind::Goal, "pos-r1=base").contains("not a JSON object"));
        assert!(err(Kind::Goal, "[1]").contains("not a JSON object"));
        assert!(err(Kind::Goal, r#"{"pos-r1": "base", "pos-r1": "ridge"}"#).contains("twice"));
        assert!(err(Kind::Observation, "{}").contains("at least one"));
        assert!(check(&d, Kind::Goal, &[0xff, 0xfe]).is_err());
    }
}
