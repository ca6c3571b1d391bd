//! Faults you can name: the `--faults SPEC` language of `uplan launch` and `uplan-agent`.
//!
//! A spec is a comma-separated list of items. Message faults act on what one agent sends
//! another (tables up, choices down), in the sending agent's Zenoh path ([`inject`]);
//! process faults are carried out by the coordinator at the start of a tick.
//!
//! ```text
//! drop=P      [:LINK] [@TICKS]   lose a message with probability P
//! dup=P       [:LINK] [@TICKS]   send a second copy with probability P
//! reorder=P   [:LINK] [@TICKS]   hold a message back until the next one on its link has
//!                                gone, so the two arrive swapped
//! delay=D[..D][:LINK] [@TICKS]   send after D (or uniformly between the two bounds)
//! kill=AGENT@T                   SIGKILL the agent at the start of tick T
//! restart=AGENT@T                start the agent again at tick T (killing it first if
//!                                it runs): it rejoins and resynchronises
//! stop=AGENT@T1..T2              SIGSTOP at the start of T1, SIGCONT at the start of T2+1
//! router-restart@T               close the Zenoh router and open it again at tick T
//! ```
//!
//! - `LINK` is `A>B` (what A sends B) or `A<>B` (both ways); A and B must be parent and
//!   child in the agent tree. Without a link, a message fault acts on every link.
//! - `TICKS` is `T` (one tick), `T1..T2` (inclusive) or `T1..` (to the end of the run);
//!   without it, the fault lasts the whole run. A message is faulted by the tick it
//!   belongs to, so a fault window is exact in ticks however slow the run is. A window
//!   may end after the run's last tick (any tick up to 18446744073709551615): the fault
//!   then lasts to the end.
//! - `P` is a probability in [0, 1]; `D` is a duration with a unit: `20ms`, `1.5s`, `500us`.
//! - Message faults may overlap, and then compose: each item draws for itself, so a
//!   message is lost if any drop says so, and overlapping delays add up. Process faults
//!   of one agent may not contradict each other: two of its stops may not overlap (one
//!   window says it), nor may it be killed or restarted within its stop (end the stop
//!   first), nor stopped while it is killed. Such a spec is refused, naming both items.
//! - Agents are named as in the domain. A backslash takes the next character literally
//!   (`uplan_compiler::names`), so a name that holds one of the spec's separators
//!   `,` `=` `:` `@` `<` `>`, or a backslash, is written with a backslash before it:
//!   `kill=a\,b@3` kills agent `a,b`, `drop=1:p\>q>r` drops what `p>q` sends `r`, and
//!   `stop=back\\slash@2..4` stops `back\slash`. An unescaped separator in a name is
//!   refused, and messages quote names escaped, as they are typed.
//!
//! Each agent draws its message faults from its own random stream, seeded from `--seed`
//! and its index, in the order it sends: the same run replays the same faults.
//!
//! The world's own links (ticks to the agents, decisions to the world) stand for each
//! agent's sensors and actuators, not for the network between agents, and are not
//! faulted; process faults and a router restart cut them as a real failure would.

pub mod inject;

use std::fmt;
use std::time::Duration;
use uplan_compiler::names;

/// The characters a spec splits at, which an agent name writes escaped.
const SEPARATORS: &[char] = &[',', '=', ':', '@', '<', '>'];

/// An agent's name as a spec writes it, for messages about faults.
pub fn show(name: &str) -> std::borrow::Cow<'_, str> {
    names::show(name, SEPARATORS)
}

/// The kinds of message fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MessageKind {
    Drop,
    Dup,
    Reorder,
    Delay,
}

impl MessageKind {
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Drop => "drop",
            MessageKind::Dup => "dup",
            MessageKind::Reorder => "reorder",
            MessageKind::Delay => "delay",
        }
    }
}

/// An inclusive range of ticks; `to: None` runs to the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ticks {
    pub from: u64,
    pub to: Option<u64>,
}

impl Ticks {
    pub const ALL: Ticks = Ticks { from: 0, to: None };

    pub fn contains(&self, t: u64) -> bool {
        t >= self.from && self.to.is_none_or(|to| t <= to)
    }

    /// The first tick after the range, if it ends. A range to `u64::MAX`, the last tick
    /// there is, never does: `to + 1` would wrap to tick 0.
    pub fn end(&self) -> Option<u64> {
        self.to.and_then(|t| t.checked_add(1))
    }
}

/// Messages from `from` to `to`, and back too when `both`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Link<A> {
    pub from: A,
    pub to: A,
    pub both: bool,
}

impl<A: PartialEq> Link<A> {
    pub fn matches(&self, from: &A, to: &A) -> bool {
        (self.from == *from && self.to == *to)
            || (self.both && self.from == *to && self.to == *from)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct MessageFault<A> {
    pub kind: MessageKind,
    /// The probability per message (1 for a delay).
    pub p: f64,
    /// A delay's bounds (zero otherwise).
    pub delay: (Duration, Duration),
    /// `None`: every link.
    pub link: Option<Link<A>>,
    pub ticks: Ticks,
}

impl<A: PartialEq> MessageFault<A> {
    pub fn applies(&self, from: &A, to: &A, tick: u64) -> bool {
        self.ticks.contains(tick) && self.link.as_ref().is_none_or(|l| l.matches(from, to))
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ProcessFault<A> {
    Kill { agent: A, at: u64 },
    Restart { agent: A, at: u64 },
    Stop { agent: A, from: u64, to: u64 },
    RouterRestart { at: u64 },
}

/// A parsed `--faults` spec, with agents named (`A = String`) or resolved to their
/// indices (`A = usize`).
#[derive(Clone, Debug, PartialEq)]
pub struct Spec<A> {
    pub messages: Vec<MessageFault<A>>,
    pub processes: Vec<ProcessFault<A>>,
    /// Each item as typed, for messages about it: `typed.messages[i]` is the item of
    /// `messages[i]`, `typed.processes[i]` that of `processes[i]`.
    pub typed: Typed,
}

/// The items of a spec as typed, trimmed, in the order of [`Spec`]'s two lists.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Typed {
    pub messages: Vec<String>,
    pub processes: Vec<String>,
}

impl<A> Default for Spec<A> {
    fn default() -> Self {
        Spec {
            messages: Vec::new(),
            processes: Vec::new(),
            typed: Typed::default(),
        }
    }
}

impl<A> Spec<A> {
    pub fn is_empty(&self) -> bool {
        self.messages.is_empty() && self.processes.is_empty()
    }

    /// Message fault `i` as typed, quoted for a message (control characters escaped).
    fn typed_message(&self, i: usize) -> String {
        names::quote(self.typed.messages.get(i).map_or("", String::as_str)).into_owned()
    }

    /// Process fault `i` as typed, quoted for a message.
    fn typed_process(&self, i: usize) -> String {
        names::quote(self.typed.processes.get(i).map_or("", String::as_str)).into_owned()
    }
}

/// A spec that does not parse or names what does not exist.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpecError(pub String);

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "--faults: {}", self.0)
    }
}

impl std::error::Error for SpecError {}

const SYNTAX: &str = "expected drop=P, dup=P, reorder=P, delay=D (each optionally :A>B or \
                      :A<>B, and @T, @T1..T2 or @T1..), kill=A@T, restart=A@T, \
                      stop=A@T1..T2 or router-restart@T";

fn err<T>(item: &str, why: impl fmt::Display) -> Result<T, SpecError> {
    Err(SpecError(format!("'{}': {why}", names::quote(item))))
}

fn tick(item: &str, s: &str) -> Result<u64, SpecError> {
    names::unescape(names::trim(s))
        .parse::<u64>()
        .or_else(|_| err(item, format!("'{}' is not a tick number", names::quote(s))))
}

fn ticks(item: &str, s: &str) -> Result<Ticks, SpecError> {
    let r = match names::split_once(s, "..") {
        None => {
            let t = tick(item, s)?;
            Ticks {
                from: t,
                to: Some(t),
            }
        }
        Some((a, "")) => Ticks {
            from: tick(item, a)?,
            to: None,
        },
        Some((a, b)) => Ticks {
            from: tick(item, a)?,
            to: Some(tick(item, b)?),
        },
    };
    if r.to.is_some_and(|to| to < r.from) {
        return err(item, "a tick range must not end before it starts");
    }
    Ok(r)
}

fn probability(item: &str, s: &str) -> Result<f64, SpecError> {
    match names::unescape(names::trim(s)).parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => err(
            item,
            format!("'{}' is not a probability in [0, 1]", names::quote(s)),
        ),
    }
}

/// `20ms`, `1.5s`, `500us`. A unit is required: a bare number would be ambiguous.
pub fn duration(s: &str) -> Result<Duration, String> {
    let s = s.trim();
    let (num, scale) = if let Some(n) = s.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = s.strip_suffix("us") {
        (n, 1e-6)
    } else if let Some(n) = s.strip_suffix('s') {
        (n, 1.0)
    } else {
        return Err(format!(
            "'{}' needs a unit: ms, s or us (for example 20ms)",
            names::quote(s)
        ));
    };
    match num.trim().parse::<f64>() {
        // An hour bounds the arithmetic; no run waits that long for a message.
        Ok(x) if x.is_finite() && (0.0..=3600.0).contains(&(x * scale)) => {
            Ok(Duration::from_secs_f64(x * scale))
        }
        _ => Err(format!(
            "'{}' is not a duration between 0 and 1 hour",
            names::quote(s)
        )),
    }
}

/// An agent's name, unescaped. A separator in it must be escaped even where the spec
/// would not split at it (`kill=a:b@1`): one rule is easier to follow than a rule per
/// position.
fn agent_name(item: &str, s: &str) -> Result<String, SpecError> {
    let s = names::trim(s);
    if s.is_empty() {
        return err(item, "an agent name is missing");
    }
    if names::contains(s, SEPARATORS) {
        return err(
            item,
            format!(
                "'{}' is not an agent name: write it '{}' (a backslash before each , = : @ \
                 < > and \\ of a name)",
                names::quote(s),
                show(&names::unescape(s))
            ),
        );
    }
    Ok(names::unescape(s).into_owned())
}

fn link(item: &str, s: &str) -> Result<Link<String>, SpecError> {
    let (a, b, both) = if let Some((a, b)) = names::split_once(s, "<>") {
        (a, b, true)
    } else if let Some((a, b)) = names::split_once(s, ">") {
        (a, b, false)
    } else {
        return err(
            item,
            format!("'{}' is not a link: write A>B or A<>B", names::quote(s)),
        );
    };
    let (from, to) = (agent_name(item, a)?, agent_name(item, b)?);
    if from == to {
        return err(item, "a link joins two different agents");
    }
    Ok(Link { from, to, both })
}

/// One message fault: `VALUE[:LINK][@TICKS]` after `kind=`.
fn message(item: &str, kind: MessageKind, rest: &str) -> Result<MessageFault<String>, SpecError> {
    let (rest, window) = match names::rsplit_once(rest, "@") {
        Some((r, w)) => (r, ticks(item, w)?),
        None => (rest, Ticks::ALL),
    };
    let (value, link) = match names::split_once(rest, ":") {
        Some((v, l)) => (v, Some(link(item, l)?)),
        None => (rest, None),
    };
    let (p, delay) = match kind {
        MessageKind::Delay => {
            let d = |s: &str| duration(&names::unescape(s)).or_else(|e| err(item, e));
            let (lo, hi) = match names::split_once(value, "..") {
                Some((a, b)) => (d(a)?, d(b)?),
                None => (d(value)?, d(value)?),
            };
            if hi < lo {
                return err(item, "a delay range must not end below its start");
            }
            (1.0, (lo, hi))
        }
        _ => (probability(item, value)?, (Duration::ZERO, Duration::ZERO)),
    };
    Ok(MessageFault {
        kind,
        p,
        delay,
        link,
        ticks: window,
    })
}

fn process(item: &str, kind: &str, rest: &str) -> Result<ProcessFault<String>, SpecError> {
    let Some((who, when)) = names::rsplit_once(rest, "@") else {
        return err(item, format!("{kind} needs a tick: {kind}=AGENT@TICK"));
    };
    let agent = agent_name(item, who)?;
    Ok(match kind {
        "kill" => ProcessFault::Kill {
            agent,
            at: tick(item, when)?,
        },
        "restart" => ProcessFault::Restart {
            agent,
            at: tick(item, when)?,
        },
        _ => {
            let w = ticks(item, when)?;
            let Some(to) = w.to.filter(|_| names::split_once(when, "..").is_some()) else {
                return err(item, "stop needs a closed range: stop=AGENT@T1..T2");
            };
            ProcessFault::Stop {
                agent,
                from: w.from,
                to,
            }
        }
    })
}

/// Process faults of one agent that contradict each other are refused, naming both
/// items as typed:
///
/// - two stops whose windows share a tick: the first to end would continue the agent
///   while the other says it is stopped (`stop=a@1..1,stop=a@1..3` stopped `a` twice at
///   tick 1 and continued it at 2). One window says the same unambiguously. Windows that
///   only touch (`stop=a@1..2,stop=a@3..4`) are fine: the continue and the stop of tick 3
///   come in that order, at its start;
/// - a kill or restart within a stop's window: the process the stop holds is gone, and
///   the stop's SIGCONT would go to none (a kill) or to a new process that was never
///   stopped (a restart), which decides while the window says it is stopped. Ending the
///   stop first says it: at the tick after the window, the continue comes first;
/// - a stop of an agent that is killed then (and not restarted since): there is no
///   process to stop, and none to continue;
/// - a kill of an agent that is killed then (and not restarted since): there is no
///   process to kill, and the run would report a kill that did nothing.
///
/// (Message faults may overlap: they compose, see [`inject`].)
fn refuse_conflicts(processes: &[ProcessFault<String>], typed: &[String]) -> Result<(), SpecError> {
    for (j, later) in processes.iter().enumerate() {
        for (i, earlier) in processes[..j].iter().enumerate() {
            conflict((earlier, &typed[i]), (later, &typed[j]))?;
        }
    }
    for (j, p) in processes.iter().enumerate() {
        let ProcessFault::Kill { agent, at: when } = p else {
            continue;
        };
        // Before this kill: at an earlier tick, or earlier in the spec within its tick.
        let before = |at: u64, i: usize| at < *when || (at == *when && i < j);
        if let Some((at, i)) = killed_before(processes, agent, before) {
            return Err(SpecError(format!(
                "'{}' and '{}': agent '{}' is killed at tick {when} while it is killed since \
                 tick {at}: there is no process to kill; restart it before tick {when}, or \
                 leave the second kill out",
                names::quote(&typed[i]),
                names::quote(&typed[j]),
                show(agent)
            )));
        }
    }
    for (j, p) in processes.iter().enumerate() {
        let ProcessFault::Stop { agent, from, .. } = p else {
            continue;
        };
        if let Some((_, i)) = killed_before(processes, agent, |at, _| at < *from) {
            let (first, second) = (&typed[i.min(j)], &typed[i.max(j)]);
            return Err(SpecError(format!(
                "'{}' and '{}': agent '{}' is stopped at tick {from} while it is killed: \
                 there is no process to stop; restart it before tick {from}, or leave the \
                 stop out",
                names::quote(first),
                names::quote(second),
                show(agent)
            )));
        }
    }
    Ok(())
}

/// Is `agent` killed (and not restarted since) at the last of its kills and restarts for
/// which `before(tick, index in the spec)` holds? Then that kill's tick and index. Within
/// a tick the spec's order is the schedule's.
fn killed_before(
    processes: &[ProcessFault<String>],
    agent: &str,
    before: impl Fn(u64, usize) -> bool,
) -> Option<(u64, usize)> {
    let last = processes
        .iter()
        .enumerate()
        .filter_map(|(i, q)| match q {
            ProcessFault::Kill { agent: b, at } | ProcessFault::Restart { agent: b, at }
                if b == agent && before(*at, i) =>
            {
                Some((*at, i))
            }
            _ => None,
        })
        .max()?;
    matches!(processes[last.1], ProcessFault::Kill { .. }).then_some(last)
}

/// Refuse `later` if it contradicts `earlier` (each with its item as typed).
fn conflict(
    (earlier, earlier_typed): (&ProcessFault<String>, &str),
    (later, later_typed): (&ProcessFault<String>, &str),
) -> Result<(), SpecError> {
    use ProcessFault::{Kill, Restart, Stop};
    match (earlier, later) {
        (
            Stop {
                agent: a,
                from: f1,
                to: t1,
            },
            Stop {
                agent: b,
                from: f2,
                to: t2,
            },
        ) if a == b && f1 <= t2 && f2 <= t1 => {
            let a = show(a);
            err(
                later_typed,
                format!(
                    "it overlaps '{}' (both stop agent '{a}' in tick {}): the first to end \
                     would continue '{a}' while the other says it is stopped; write one \
                     window, stop={a}@{}..{}",
                    names::quote(earlier_typed),
                    f1.max(f2),
                    f1.min(f2),
                    t1.max(t2)
                ),
            )
        }
        (Stop { agent, from, to }, Kill { agent: b, at } | Restart { agent: b, at })
        | (Kill { agent: b, at } | Restart { agent: b, at }, Stop { agent, from, to })
            if agent == b && (from..=to).contains(&at) =>
        {
            let a = show(agent);
            let killed = matches!(earlier, Kill { .. }) || matches!(later, Kill { .. });
            let (what, then) = if killed {
                ("killed", "no process to continue")
            } else {
                (
                    "restarted",
                    "a new process that was never stopped, and decides while the stop says \
                     it is stopped",
                )
            };
            Err(SpecError(format!(
                "'{}' and '{}': agent '{a}' is {what} at tick {at}, within its stop: the \
                 stop's SIGCONT would find {then}; end the stop before tick {at}, or strike \
                 after tick {to}",
                names::quote(earlier_typed),
                names::quote(later_typed),
            )))
        }
        _ => Ok(()),
    }
}

impl Spec<String> {
    /// Parse a spec; agents stay names until [`Spec::resolve`].
    pub fn parse(text: &str) -> Result<Spec<String>, SpecError> {
        let mut spec = Spec::default();
        if text.trim().is_empty() || text.trim() == "none" {
            return Ok(spec);
        }
        for item in names::split(text, ',').map_err(SpecError)? {
            let item = names::trim(item);
            if item.is_empty() {
                return Err(SpecError(format!(
                    "an empty item in '{}'",
                    names::quote(text)
                )));
            }
            // Keywords and numbers are read unescaped too: the escape means the same
            // everywhere in the spec, though only a name needs it.
            let router = names::split_once(item, "@")
                .filter(|(kind, _)| names::unescape(names::trim(kind)) == "router-restart");
            if let Some((_, at)) = router {
                spec.processes.push(ProcessFault::RouterRestart {
                    at: tick(item, at)?,
                });
                spec.typed.processes.push(item.to_string());
                continue;
            }
            let Some((kind, rest)) = names::split_once(item, "=") else {
                return err(item, SYNTAX);
            };
            let kind = names::unescape(names::trim(kind));
            let m = match &*kind {
                "drop" => Some(MessageKind::Drop),
                "dup" => Some(MessageKind::Dup),
                "reorder" => Some(MessageKind::Reorder),
                "delay" => Some(MessageKind::Delay),
                _ => None,
            };
            match (m, &*kind) {
                (Some(k), _) => {
                    spec.messages.push(message(item, k, rest)?);
                    spec.typed.messages.push(item.to_string());
                }
                (None, k @ ("kill" | "restart" | "stop")) => {
                    spec.processes.push(process(item, k, rest)?);
                    spec.typed.processes.push(item.to_string());
                }
                (None, k) => {
                    return err(
                        item,
                        format!("unknown fault '{}'; {SYNTAX}", names::quote(k)),
                    )
                }
            }
        }
        refuse_conflicts(&spec.processes, &spec.typed.processes)?;
        Ok(spec)
    }

    /// Name agents by index. Every name must be one of `agents`.
    pub fn resolve(&self, agents: &[String]) -> Result<Spec<usize>, SpecError> {
        let idx = |n: &String| {
            agents.iter().position(|a| a == n).ok_or_else(|| {
                let all: Vec<_> = agents.iter().map(|a| show(a)).collect();
                SpecError(format!(
                    "no agent '{}' in this domain (agents: {})",
                    show(n),
                    all.join(", ")
                ))
            })
        };
        let mut messages = Vec::new();
        for m in &self.messages {
            let link = match &m.link {
                Some(l) => Some(Link {
                    from: idx(&l.from)?,
                    to: idx(&l.to)?,
                    both: l.both,
                }),
                None => None,
            };
            messages.push(MessageFault {
                kind: m.kind,
                p: m.p,
                delay: m.delay,
                link,
                ticks: m.ticks,
            });
        }
        let mut processes = Vec::new();
        for p in &self.processes {
            processes.push(match p {
                ProcessFault::Kill { agent, at } => ProcessFault::Kill {
                    agent: idx(agent)?,
                    at: *at,
                },
                ProcessFault::Restart { agent, at } => ProcessFault::Restart {
                    agent: idx(agent)?,
                    at: *at,
                },
                ProcessFault::Stop { agent, from, to } => ProcessFault::Stop {
                    agent: idx(agent)?,
                    from: *from,
                    to: *to,
                },
                ProcessFault::RouterRestart { at } => ProcessFault::RouterRestart { at: *at },
            });
        }
        Ok(Spec {
            messages,
            processes,
            typed: self.typed.clone(),
        })
    }
}

impl Spec<usize> {
    /// Every link must join a parent and its child (`parent[i]` is agent i's parent):
    /// messages travel on no other.
    pub fn check_links(&self, parent: &[Option<usize>], names: &[String]) -> Result<(), SpecError> {
        for (i, m) in self.messages.iter().enumerate() {
            if let Some(l) = &m.link {
                let (a, b) = (l.from, l.to);
                if parent[a] != Some(b) && parent[b] != Some(a) {
                    let (a, b) = (show(&names[a]), show(&names[b]));
                    return Err(SpecError(format!(
                        "'{}': agents '{a}' and '{b}' exchange no messages: only a parent \
                         and its child do",
                        self.typed_message(i)
                    )));
                }
            }
        }
        Ok(())
    }

    /// Every fault must strike within a run of `ticks` ticks (0 to `ticks` − 1): one
    /// that starts after the last tick would be accepted and never happen.
    pub fn check_ticks(&self, ticks: u64) -> Result<(), SpecError> {
        let last = ticks.saturating_sub(1);
        let late = |typed: String, at: u64| {
            Err(SpecError(format!(
                "'{typed}' strikes at tick {at}, after the run's last tick, {last} (--ticks \
                 {ticks}): it would never happen"
            )))
        };
        for (i, m) in self.messages.iter().enumerate() {
            if m.ticks.from > last {
                return late(self.typed_message(i), m.ticks.from);
            }
        }
        for (i, p) in self.processes.iter().enumerate() {
            let at = match *p {
                ProcessFault::Kill { at, .. }
                | ProcessFault::Restart { at, .. }
                | ProcessFault::RouterRestart { at } => at,
                ProcessFault::Stop { from, .. } => from,
            };
            if at > last {
                return late(self.typed_process(i), at);
            }
        }
        Ok(())
    }

    /// Message faults that can touch what agent `me` sends.
    pub fn sent_by(&self, me: usize) -> Vec<MessageFault<usize>> {
        self.messages
            .iter()
            .filter(|m| {
                m.link
                    .as_ref()
                    .is_none_or(|l| l.from == me || (l.both && l.to == me))
            })
            .cloned()
            .collect()
    }
}

#[cfg(test)]
mod tests;
