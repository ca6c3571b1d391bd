//! # uplan-agent
//!
//! The agent process of a distributed run (SPEC §5) and its wire protocol. Each agent holds
//! one [`Part`](uplan_compiler::distribute::Part) of a distributed universal(n) plan — the
//! DNNF of its own subtree of the agent-aligned partition — and takes part in evaluating
//! the whole plan with the others, as the paper's *Future Work* asks: "the evaluation
//! routine needs to be distributed in such a way that momentary communication losses do
//! not fatally impact execution".
//!
//! ## Protocol
//!
//! Processes talk over Eclipse Zenoh through one router (the coordinator, `uplan launch`).
//! Tables and choices, the traffic of tree edges, go on a direct peer link between parent
//! and child ([`run::Links::Direct`], what `uplan launch` starts by default) or through the
//! router too (`--links router`: the agents are plain clients). Keys ([`keys`]), for a run `R`:
//!
//! | key | from → to | bodies |
//! |---|---|---|
//! | `uplan/R/tick` | world → all | `Tick`, `Stop` |
//! | `uplan/R/table/A` | children → agent `A` | `Table` |
//! | `uplan/R/choice/A` | parent → agent `A` | `Choice` |
//! | `uplan/R/decision` | agents → world | `Decision` |
//! | `uplan/R/alive/A` | liveliness of agent `A` | — |
//! | `uplan/R/world` | liveliness of the coordinator | — |
//!
//! The world also serves programs outside the run under `uplan/R/client/...`: per-tick
//! records, goal changes and observations, JSON by name (docs/python.md); agents never
//! use those keys.
//!
//! One tick (the evaluation of the paper's *Evaluating DNNF*, cut along the agent tree,
//! DPOP style):
//!
//! 1. The world publishes `Tick { deadline_ms, state, goal }`. The state is the true one;
//!    it is what every agent observes.
//! 2. **Up.** Each agent computes the min cost of every entry of its part (one per
//!    instance of its separator with its parent) from its own leaves and its children's
//!    tables, once every live child's table for the tick is in, and sends it up as a
//!    `Table`. Leaves start at once.
//! 3. **Down.** The root's table has one entry: it decides (idle if that cost is
//!    infinite: unreachable), drills down in its part, and sends each child the entry it
//!    chose as a `Choice`. Each child drills down from its entry in turn.
//! 4. Every agent executes its own level-0 operators of the joint model and reports a
//!    `Decision` (operators, mode, cost, latency, message counters) to the world.
//!
//! **Deadlines and fallback.** A tick's deadline is `deadline_ms` after an agent receives
//! it. An agent still without its choice then decides alone: it evaluates its part from the
//! last entry its parent chose (or its cheapest one), and executes only *private*
//! operators — those that mention no shared variable — whose precondition holds in the
//! observed state and that are compatible with each other. Shared operators run only in
//! coordinated decisions. A parent does not wait for a child whose liveliness token is gone:
//! the child's last table stands in for it.
//!
//! **Robustness.** Every message is a CBOR [`wire::Envelope`] with the protocol version,
//! a tag of the run id and the plan fingerprint ([`wire::Tag`]), the tick and the
//! sender. Anything malformed, foreign (another run or plan, an unexpected sender, a tick
//! further ahead than the world's clock allows) or stale (an old tick, a second copy) is
//! dropped and counted, never trusted, never a crash ([`machine`]); the first of each
//! kind is logged. Protocol messages are published with blocking congestion control, so
//! Zenoh never drops them to relieve congestion. Before acting, an agent checks each
//! operator's precondition against what it observes (`Counters::withheld`). A well-formed message for the current tick from someone who
//! knows the run and the fingerprint cannot be told from an honest one: keeping such
//! clients out is the router's job (user/password authentication and access control
//! through `--zenoh-config`; see docs/faults.md).
//!
//! **Failures** ([`faults`] names them for tests). A lost or late message costs a
//! fallback, never a missing decision. A dead agent's token goes within milliseconds, a
//! hung one's within the Zenoh lease (`--lease-ms`); its parent then decides without it.
//! An agent whose link comes back (a restarted router, a stop that ended) reconnects,
//! declares its subscriptions and token again ([`run`]), and resynchronises on the next
//! `Tick`; a restarted agent does the same from scratch. An agent leaves when the world
//! says `Stop`, when the coordinator's token has been gone for `--world-timeout-ms`, or
//! when its standard input (a pipe the coordinator holds) closes — so no agent outlives
//! its run.

pub mod endpoints;
pub mod faults;
pub mod keys;
pub mod machine;
pub mod outbox;
pub mod ports;
pub mod run;
pub mod wire;

/// `text` without the source locations that Zenoh's errors end in (` at
/// /root/.cargo/registry/src/.../zenoh-config-1.10.2/src/lib.rs:1507.`): they say where
/// in Zenoh the error was made, which tells a user nothing and names a build machine's
/// paths. What every user-facing error that may carry a Zenoh error goes through, in the
/// agent and in the coordinator. Only ` at /...FILE.rs:LINE` goes; any other ` at /...`
/// stays.
pub fn without_source_locations(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(" at /") {
        let path = i + " at ".len();
        let end = rest[path..]
            .find(char::is_whitespace)
            .map_or(rest.len(), |j| path + j);
        // What closes a bracket around the location (`...tcp.rs:61.]`) stays.
        let kept = match source_location_len(&rest[path..end]) {
            Some(len) => {
                out.push_str(&rest[..i]);
                path + len
            }
            None => {
                out.push_str(&rest[..end]);
                end
            }
        };
        rest = &rest[kept..];
    }
    out.push_str(rest);
    out
}

/// How long the `/.../FILE.rs:LINE` that `token` starts with is, with the full stop that
/// may end its sentence, when what follows only closes brackets (`]`, `)`, `}`) or a
/// quoted string (`"`, as in a debug dump: `msg: "... at /z/endpoint.rs:615.",`), and
/// perhaps a comma after that.
fn source_location_len(token: &str) -> Option<usize> {
    let body = token
        .strip_suffix(',')
        .unwrap_or(token)
        .trim_end_matches([']', ')', '}', '"']);
    let location = body.strip_suffix('.').unwrap_or(body);
    let (file, line) = location.rsplit_once(':')?;
    let is_location =
        file.ends_with(".rs") && !line.is_empty() && line.bytes().all(|b| b.is_ascii_digit());
    is_location.then_some(body.len())
}

/// A Zenoh configuration error as a user reads it. Zenoh 1.10 shows what JSON5 said of a
/// configuration file, or of a value inserted into one, as a debug dump: `JSON error:
/// Message { msg: "unknown field `foo`, ...", location: Some(Location { line: 1, column:
/// 3 }) }` (or `Json5Err(Message { ... })`); each such dump becomes `line 1, column 3:
/// unknown field `foo`, ...`. Source locations go too ([`without_source_locations`]).
/// What the file's own syntax errors say (a pest report with a caret) stays as it is.
pub fn zenoh_config_error(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("Message { msg: \"") {
        let Some((readable, len)) = json5_message(&rest[i..]) else {
            out.push_str(&rest[..i + 1]);
            rest = &rest[i + 1..];
            continue;
        };
        // What wrapped the dump goes with it.
        let mut head = &rest[..i];
        let mut tail = &rest[i + len..];
        if let (Some(h), Some(t)) = (head.strip_suffix("Json5Err("), tail.strip_prefix(')')) {
            (head, tail) = (h, t);
        }
        out.push_str(head.strip_suffix("JSON error: ").unwrap_or(head));
        out.push_str(&readable);
        rest = tail;
    }
    out.push_str(rest);
    without_source_locations(&out)
}

/// `Message { msg: "M", location: Some(Location { line: L, column: C }) }` (or
/// `location: None`) at the start of `text`, as `line L, column C: M` (or `M`), and how
/// long the dump was; `None` if `text` does not start with one.
fn json5_message(text: &str) -> Option<(String, usize)> {
    let body = text.strip_prefix("Message { msg: \"")?;
    // The message, a Rust debug string: escapes up to the closing quote.
    let mut msg = String::new();
    let mut chars = body.char_indices();
    let end = loop {
        match chars.next()? {
            (i, '"') => break i + 1,
            (_, '\\') => match chars.next()?.1 {
                'n' => msg.push('\n'),
                't' => msg.push('\t'),
                'r' => msg.push('\r'),
                '0' => msg.push('\0'),
                'u' => {
                    let hex: String = chars
                        .by_ref()
                        .map(|(_, c)| c)
                        .skip_while(|&c| c == '{')
                        .take_while(|&c| c != '}')
                        .collect();
                    msg.push(char::from_u32(u32::from_str_radix(&hex, 16).ok()?)?);
                }
                c => msg.push(c),
            },
            (_, c) => msg.push(c),
        }
    };
    let after = body[end..].strip_prefix(", location: ")?;
    let (place, after) = if let Some(a) = after.strip_prefix("None") {
        (None, a)
    } else {
        let a = after.strip_prefix("Some(Location { line: ")?;
        let (line, a) = a.split_once(", column: ")?;
        let (column, a) = a.split_once(" })")?;
        let number = |s: &str| s.parse::<u64>().ok();
        (Some((number(line)?, number(column)?)), a)
    };
    let after = after.strip_prefix(" }")?;
    let msg = msg.trim_end().to_string();
    let readable = match place {
        Some((line, column)) => format!("line {line}, column {column}: {msg}"),
        None => msg,
    };
    Some((readable, text.len() - after.len()))
}

#[cfg(test)]
mod tests {
    use super::without_source_locations as strip;
    use super::zenoh_config_error;

    /// What Zenoh 1.10 says of configuration files and values, as captured from
    /// `uplan launch --zenoh-config` and `uplan-agent --connect bogus` before this was
    /// cleaned up.
    #[test]
    fn zenoh_configuration_errors_read_as_messages() {
        let registry = "/root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f";
        assert_eq!(
            zenoh_config_error(&format!(
                "JSON error: Message {{ msg: \"Endpoints must be of the form \
                 <protocol>/<address>[?<metadata>][#<config>]: bogus at {registry}/\
                 zenoh-protocol-1.10.2/src/core/endpoint.rs:615.\", location: Some(Location \
                 {{ line: 1, column: 26 }}) }}"
            )),
            "line 1, column 26: Endpoints must be of the form \
             <protocol>/<address>[?<metadata>][#<config>]: bogus"
        );
        assert_eq!(
            zenoh_config_error(
                "Zenoh configuration connect/endpoints=[\"a\\\"b\"]: Json5Err(Message { msg: \
                 \"unknown field `foo`, expected `id`\\n\\u{e9}\", location: None })"
            ),
            "Zenoh configuration connect/endpoints=[\"a\\\"b\"]: unknown field `foo`, \
             expected `id`\n\u{e9}"
        );
        // Anything else stays, a syntax error's report too.
        for kept in [
            " --> 1:9\n  |\n1 | { mode: \"x\" \n  |         ^---\n  |\n  = expected boolean",
            "Message { msg: \"unterminated",
            "Message { msg: \"x\", location: Some(Location { line: a, column: 1 }) }",
            "",
        ] {
            assert_eq!(zenoh_config_error(kept), kept);
        }
    }

    #[test]
    fn zenoh_source_locations_are_stripped_and_nothing_else() {
        assert_eq!(
            strip(
                "/x.json5: bad Zenoh configuration: No such file or directory (os error 2) at \
                 /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-config-1.10.2/\
                 src/lib.rs:1507."
            ),
            "/x.json5: bad Zenoh configuration: No such file or directory (os error 2)"
        );
        // Mid-text, and more than one.
        assert_eq!(
            strip("a at /z/a.rs:1. b at /z/b.rs:22 (log: /tmp/l)"),
            "a b (log: /tmp/l)"
        );
        // Multi-line (a JSON5 syntax error): the lines stay.
        assert_eq!(
            strip(" --> 1:1\n  |\n  = expected value at /r/lib.rs:1486."),
            " --> 1:1\n  |\n  = expected value"
        );
        // Inside brackets, as Zenoh nests the error of a link: the brackets stay.
        assert_eq!(
            strip("listener: [127.0.0.1:9: Address in use (os error 98) at /z/tcp.rs:61.] at /z/u.rs:338."),
            "listener: [127.0.0.1:9: Address in use (os error 98)]"
        );
        assert_eq!(strip("(x at /z/a.rs:1)"), "(x)");
        // Inside a debug dump's quoted string, before the next field.
        assert_eq!(
            strip(r#"Message { msg: "bogus at /z/endpoint.rs:615.", location: None }"#),
            r#"Message { msg: "bogus", location: None }"#
        );
        assert_eq!(strip(r#"{ msg: "x at /z/a.rs:1" }"#), r#"{ msg: "x" }"#);
        // Anything else after " at /" is kept.
        for kept in [
            "cannot join Zenoh at tcp/127.0.0.1:1",
            "wrote it at /tmp/x.json5",
            "at /a/b.rs:line",
            "at /a/b.rs:12:5",
            "at /a/b.rs:12]x",
            "",
        ] {
            assert_eq!(strip(kept), kept);
        }
    }
}
