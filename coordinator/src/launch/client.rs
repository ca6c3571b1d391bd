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
//! | `uplan/R/client/end` | the world publishes, once | `{"run", "ticks", "last_tick", "interrupted"}`, after the last record |
//!
//! **Goal.** A new goal replaces the old one as a whole (any subset of the variables; `{}`
//! is the empty goal, which always holds) from the next tick the world publishes.
//! **Observation.** Observed values overwrite the world's true state before the next tick
//! is published: the client is the sensor of a world the simulation does not model. Both
//! are checked when they arrive, by name, and applied whole or not at all. Sent as a
//! query (`get` with the JSON as payload) the client gets a reply, `{"status": "ok",
//! "applies_from_tick": T}` or an error reply `{"status": "error", "error": "..."}` that
//! names what was wrong, quoting at most [`ECHO_CHARS`] characters of what the client
//! sent. Sent as a plain `put`, there is no one to tell: a rejected one is listed in the
//! next tick's record (`client_rejected`) and on stderr.
//! Every reply goes on the run's own key, so that a client querying `uplan/*/client/info`
//! tells two runs apart. A change that no tick will apply — the agents are still joining,
//! the last tick of `--ticks N` is under way, the run has ended — is refused rather than
//! promised a tick ([`Inbox`]); what an interrupt keeps from applying is listed in
//! `summary.json`.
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

/// A change that arrived, and when it was a query, the query and the key to answer on:
/// the run's own, whatever key the query asked for.
pub struct Request {
    pub kind: Kind,
    pub payload: Vec<u8>,
    pub query: Option<(zenoh::query::Query, String)>,
}

/// A checked change, ready to apply at the start of a tick.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Change {
    Goal(Vec<Option<u16>>),
    Observation(Vec<(VarId, u16)>),
}

/// A change the world accepted, and what the client was told.
#[derive(Clone, Debug)]
pub struct Accepted {
    pub kind: Kind,
    pub change: Change,
    /// The tick it was said to apply from.
    pub from: u64,
    /// Sent as a query (it got a reply), not as a put.
    pub acknowledged: bool,
}

/// The clients' changes, from their arrival to the tick that applies them, and the puts
/// refused on the way: what the world owes the clients, so that no change is lost
/// silently. A change is refused, not accepted, when no tick will apply it — it comes
/// while the last tick of a `--ticks N` run is under way, or after the run's loop ended —
/// and what an interrupt leaves unapplied is listed in `summary.json`.
#[derive(Default)]
pub struct Inbox {
    /// Accepted, in arrival order, for the next tick.
    pending: Vec<Accepted>,
    /// Applied at the start of the tick under way: no recorded tick ran with them unless
    /// it completes.
    in_tick: Vec<Accepted>,
    /// Puts refused that no record has listed yet: (key, error).
    rejected: Vec<(&'static str, String)>,
    /// Set when the run's loop has ended: the last tick recorded (`None`: none was).
    ended: Option<Option<u64>>,
}

impl Inbox {
    /// Check the change `r`, which arrived when `from` is the next tick to be published,
    /// in a run whose last tick is `last` (`None`: until interrupted). Accepted, it is
    /// kept for that tick, which it is said to apply from.
    pub fn receive(
        &mut self,
        d: &Domain,
        r: &Request,
        from: u64,
        last: Option<u64>,
    ) -> Result<u64, String> {
        let key = r.kind.key();
        match (self.ended, last) {
            (Some(Some(t)), _) => {
                return Err(format!(
                    "{key}: the run has ended with tick {t}; nothing applies after it"
                ))
            }
            (Some(None), _) => {
                return Err(format!(
                    "{key}: the run ended before its first tick; nothing applies"
                ))
            }
            // Answering "applies from tick N" would promise a tick that never runs.
            (None, Some(last)) if from > last => {
                return Err(format!(
                    "{key}: the run ends with tick {last}; nothing applies after it"
                ))
            }
            _ => {}
        }
        let change = check(d, r.kind, &r.payload).map_err(|e| format!("{key}: {e}"))?;
        self.pending.push(Accepted {
            kind: r.kind,
            change,
            from,
            acknowledged: r.query.is_some(),
        });
        Ok(from)
    }

    /// Tell the client what became of `r`: a reply on the run's own key to a query; for
    /// a refused put, which has no one to tell, a line on stderr and an entry in the next
    /// record's `client_rejected` (or, when no record comes, in `summary.json`).
    pub fn answer(&mut self, r: Request, answer: Result<u64, String>) {
        match r.query {
            Some((q, key)) => reply(q, key, answer),
            None => {
                if let Err(e) = answer {
                    crate::sink::eprintln(format_args!("uplan: launch: refused a client's {e}"));
                    self.rejected.push((r.kind.key(), e));
                }
            }
        }
    }

    /// The changes for the tick that starts now, in arrival order.
    pub fn start_tick(&mut self) -> Vec<Change> {
        self.in_tick = std::mem::take(&mut self.pending);
        self.in_tick.iter().map(|a| a.change.clone()).collect()
    }

    /// The refused puts that no record lists yet, for the record of the tick under way.
    pub fn rejected(&self) -> &[(&'static str, String)] {
        &self.rejected
    }

    /// The tick is in the record: its changes are applied, and [`Inbox::rejected`] is
    /// listed there. Until then both stay, for `summary.json` should the record fail.
    pub fn tick_recorded(&mut self) {
        self.in_tick.clear();
        self.rejected.clear();
    }

    /// The run's loop has ended after recording tick `last`: every change from now on
    /// is refused.
    pub fn end(&mut self, last: Option<u64>) {
        self.ended = Some(last);
    }

    /// For `summary.json`: `client_unapplied`, the accepted changes that no recorded tick
    /// ran with (the run was interrupted first), and `client_rejected_unreported`, the
    /// refused puts that no record lists.
    pub fn leftovers(&self, d: &Domain) -> (Value, Value) {
        let unapplied = self
            .in_tick
            .iter()
            .chain(&self.pending)
            .map(|a| {
                let change = match &a.change {
                    Change::Goal(g) => super::output::goal_value(d, g),
                    Change::Observation(o) => super::output::assignment(d, o.iter().copied()),
                };
                json!({
                    "key": a.kind.key(),
                    "change": change,
                    "applies_from_tick": a.from,
                    "acknowledged": a.acknowledged,
                })
            })
            .collect();
        let rejected = self
            .rejected
            .iter()
            .map(|(key, error)| json!({"key": key, "error": error}))
            .collect();
        (Value::Array(unapplied), Value::Array(rejected))
    }
}

/// How much of a client's text an error quotes back, in characters: enough to recognise
/// a name or a value, while a payload of megabytes makes a reply (and a line on stderr)
/// of no more than a line.
pub const ECHO_CHARS: usize = 64;

/// A client's text as an error quotes it: its first [`ECHO_CHARS`] characters (then `…`),
/// control characters escaped, as every message quotes input.
pub fn echo(text: &str) -> String {
    let mut chars = text.char_indices();
    match chars.nth(ECHO_CHARS) {
        None => uplan_compiler::error::escape_controls(text).into_owned(),
        Some((cut, _)) => format!("{}…", uplan_compiler::error::escape_controls(&text[..cut])),
    }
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
        let name = echo(&raw);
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
                "the value of '{name}' must be a string (one of: {}), not {}",
                var.values.join(", "),
                echo(&value.to_string())
            ));
        };
        let Some(x) = var.values.iter().position(|x| x == c) else {
            return Err(format!(
                "'{name}' has no value '{}' (its values: {})",
                echo(c),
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

/// A JSON object as its key–value pairs in order, repeats kept. Anything else is refused
/// by its type alone: serde_json's own refusal of a string quotes the whole string.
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
            fn visit_str<E: serde::de::Error>(self, _: &str) -> Result<Pairs, E> {
                Err(E::invalid_type(
                    serde::de::Unexpected::Other("a string"),
                    &self,
                ))
            }
        }
        // `deserialize_any`, not `deserialize_map`: for a non-object the latter builds its
        // error itself, string and all, without asking the visitor.
        d.deserialize_any(Visit)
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

    /// Whatever the client sends, the error quotes at most `ECHO_CHARS` characters of it.
    #[test]
    fn a_huge_payload_makes_a_short_error() {
        let d = rovers();
        let long = "x".repeat(100_000);
        let payloads = [
            format!(r#"{{"{long}": "t"}}"#),
            format!(r#"{{"pos-r1": "{long}"}}"#),
            format!(r#"{{"pos-r1": ["{long}"]}}"#),
            format!(r#""{long}""#),
            format!(r#"["{long}"]"#),
        ];
        for p in &payloads {
            let e = check(&d, Kind::Goal, p.as_bytes()).unwrap_err();
            assert!(
                e.len() < 300,
                "{} bytes: {}",
                e.len(),
                e.chars().take(300).collect::<String>()
            );
            assert!(!e.contains(&"x".repeat(ECHO_CHARS + 1)), "{e}");
        }
        let e = check(&d, Kind::Goal, payloads[0].as_bytes()).unwrap_err();
        assert!(
            e.starts_with(&format!("unknown variable '{}…'", "x".repeat(ECHO_CHARS))),
            "{e}"
        );
        let e = check(&d, Kind::Goal, payloads[3].as_bytes()).unwrap_err();
        assert!(
            e.contains("invalid type: a string, expected an object"),
            "{e}"
        );
        // Cut on a character, not a byte; short text is quoted whole.
        assert_eq!(
            echo(&"é".repeat(70)),
            format!("{}…", "é".repeat(ECHO_CHARS))
        );
        assert_eq!(echo(&"é".repeat(ECHO_CHARS)), "é".repeat(ECHO_CHARS));
        assert_eq!(echo("a\u{7}"), r"a\u{7}");
    }

    fn put(kind: Kind, payload: &str) -> Request {
        Request {
            kind,
            payload: payload.as_bytes().to_vec(),
            query: None,
        }
    }

    /// A change is promised only a tick that will run: in a run of `--ticks 3` (last tick
    /// 2), one that comes while tick 2 is under way is refused, and so is every one after
    /// the run's loop ended. What an interrupt kept from its tick is left over, for the
    /// summary, with the refused puts that no record listed.
    #[test]
    fn no_change_is_promised_a_tick_that_never_runs() {
        let d = rovers();
        let goal = put(Kind::Goal, r#"{"sent-r1": "t"}"#);
        let mut inbox = Inbox::default();
        assert_eq!(inbox.receive(&d, &goal, 2, Some(2)), Ok(2));
        let e = inbox.receive(&d, &goal, 3, Some(2)).unwrap_err();
        assert_eq!(
            e,
            "goal: the run ends with tick 2; nothing applies after it"
        );
        // Until interrupted: every next tick may come.
        assert_eq!(inbox.receive(&d, &goal, 1000, None), Ok(1000));
        // The tick that took the first two was interrupted; nothing was recorded.
        assert_eq!(inbox.start_tick().len(), 2);
        let obs = put(Kind::Observation, r#"{"pos-r2": "base"}"#);
        assert_eq!(inbox.receive(&d, &obs, 3, None), Ok(3));
        inbox.answer(put(Kind::Goal, "{}"), Err("goal: refused".into()));
        inbox.end(Some(1));
        let e = inbox.receive(&d, &obs, 3, None).unwrap_err();
        assert_eq!(
            e,
            "observation: the run has ended with tick 1; nothing applies after it"
        );
        let (unapplied, unreported) = inbox.leftovers(&d);
        let from: Vec<&Value> = unapplied
            .as_array()
            .unwrap()
            .iter()
            .map(|u| &u["applies_from_tick"])
            .collect();
        assert_eq!(from, [&json!(2), &json!(1000), &json!(3)]);
        assert_eq!(
            unapplied[0],
            json!({"key": "goal", "change": {"sent-r1": "t"}, "applies_from_tick": 2,
                   "acknowledged": false})
        );
        assert_eq!(unapplied[2]["change"], json!({"pos-r2": "base"}));
        assert_eq!(
            unreported,
            json!([{"key": "goal", "error": "goal: refused"}])
        );
        // A recorded tick applied its changes and listed the refused puts.
        let mut inbox = Inbox::default();
        inbox.receive(&d, &goal, 0, Some(2)).unwrap();
        inbox.answer(put(Kind::Goal, "{}"), Err("goal: refused".into()));
        inbox.start_tick();
        assert_eq!(inbox.rejected(), [("goal", "goal: refused".into())]);
        // A tick that is not in the record (it could not be written) leaves both.
        let (unapplied, unreported) = inbox.leftovers(&d);
        assert_eq!(unapplied.as_array().map(Vec::len), Some(1));
        assert_eq!(
            unreported,
            json!([{"key": "goal", "error": "goal: refused"}])
        );
        inbox.tick_recorded();
        assert_eq!(inbox.leftovers(&d), (json!([]), json!([])));
        inbox.end(None);
        assert!(inbox
            .receive(&d, &goal, 0, Some(2))
            .unwrap_err()
            .contains("ended before its first tick"));
    }
}
