//! The agent process: load the part, join Zenoh, and drive the [`Agent`] state machine
//! with the messages and timers of a run.
//!
//! Everything that arrives — Zenoh samples (from Zenoh's own threads, through callbacks),
//! liveliness changes, the end of standard input — becomes an [`Event`] on one channel, so
//! the state machine runs on one task and needs no locks. Samples are decoded in the
//! callback, on Zenoh's threads: junk costs the agent's own task one counter increment,
//! not a decode. Sends happen on the agent's task, in the order the machine asks for
//! them, through the [`Outbox`] (where injected message faults act).
//!
//! Every kind of dropped message (malformed, foreign, stale) is logged the first time it
//! happens and counted always; the counts reach the world with every decision.
//!
//! **Losing the router.** With `--lease-ms`, the Zenoh link lease is that short: a hung
//! agent (SIGSTOP) is dropped by the router, and its liveliness token with it, within one
//! lease. A client whose link closes reconnects by itself (Zenoh retries at once, then
//! every `connect/retry` period, which we make short) and declares its subscriptions and
//! its token again. So an agent whose router restarts, or that wakes from a stop, is back
//! as soon as the link is: it then resynchronises on the next `Tick`, like a fresh one.
//! The coordinator's token going away therefore does not end the agent at once: it
//! leaves if the token is not back within `--world-timeout-ms` (or when its standard
//! input closes, which is how `uplan launch` ends its agents when it dies).

use crate::faults::inject::Injector;
use crate::faults::Spec;
use crate::keys;
use crate::machine::{Agent, Channel, Out};
use crate::outbox::Outbox;
use crate::wire::{self, Body, Envelope, LogOnce, Peer, Reject, Sent, Tag, PROTOCOL};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};
use uplan_compiler::distribute::Part;
use zenoh::sample::SampleKind;

/// Test hook: an agent of this name exits with status 1 right after loading its part.
pub const ENV_FAIL_AT_START: &str = "UPLAN_AGENT_FAIL_AT_START";
/// Test hook: an agent of this name loads its part, then sleeps without ever joining.
pub const ENV_NEVER_JOIN: &str = "UPLAN_AGENT_NEVER_JOIN";

/// How an agent is started (see `uplan-agent --help`).
#[derive(Clone, Debug)]
pub struct Options {
    pub part: PathBuf,
    pub run: String,
    /// When given, the part must carry this fingerprint.
    pub fingerprint: Option<String>,
    /// Zenoh endpoints of the router, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// A JSON5 Zenoh configuration to start from.
    pub zenoh_config: Option<PathBuf>,
    /// Leave when standard input closes (the coordinator holds its other end).
    pub exit_on_stdin_eof: bool,
    /// Leave if the coordinator's liveliness token is not seen within this time, or is
    /// gone for this long.
    pub world_timeout: Duration,
    /// A `--faults` spec: the message faults this agent injects into what it sends.
    pub faults: Option<String>,
    /// Seeds this agent's fault stream (with its index).
    pub seed: u64,
    /// The Zenoh link lease in ms (Zenoh's default, 10 s, when `None`).
    pub lease_ms: Option<u64>,
    /// The world's tick period in ms, when known (see [`Agent::with_period`]).
    pub tick_ms: Option<u64>,
}

#[derive(Debug)]
enum Event {
    Msg(Channel, Box<Result<Envelope, Reject>>),
    Alive(usize, bool),
    World(bool),
    StdinClosed,
}

/// Why the agent stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    Stopped,
    WorldGone,
    StdinClosed,
    Signal,
}

/// The Zenoh configuration of an agent: the user's file (if any), made a client of the
/// router at `connect`, without multicast scouting (everything is on one host, and
/// scouting only slows the open down), with a short reconnection period (the default
/// waits a second before its second try, five ticks of a fast run), and with the link
/// lease `lease_ms` when given.
pub fn client_config(
    base: Option<&std::path::Path>,
    connect: &[String],
    lease_ms: Option<u64>,
) -> Result<zenoh::Config, String> {
    let mut c = match base {
        Some(p) => zenoh::Config::from_file(p)
            .map_err(|e| format!("{}: bad Zenoh configuration: {e}", p.display()))?,
        None => zenoh::Config::default(),
    };
    let endpoints = format!(
        "[{}]",
        connect
            .iter()
            .map(|e| format!("{e:?}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    let mut set = vec![
        ("mode", "\"client\"".to_string()),
        ("connect/endpoints", endpoints),
        ("scouting/multicast/enabled", "false".to_string()),
        (
            "connect/retry",
            "{period_init_ms: 20, period_max_ms: 200, period_increase_factor: 2}".to_string(),
        ),
    ];
    if let Some(l) = lease_ms {
        set.push(("transport/link/tx/lease", l.to_string()));
    }
    for (k, v) in set {
        c.insert_json5(k, &v)
            .map_err(|e| format!("Zenoh configuration {k}={v}: {e}"))?;
    }
    Ok(c)
}

/// Run an agent until the run ends. Errors are for the log and the exit status.
pub async fn run(opts: Options) -> Result<Exit, String> {
    if !keys::valid_run_id(&opts.run) {
        return Err(format!("'{}' is not a valid run id", opts.run));
    }
    let part = Part::read(&opts.part).map_err(|e| e.to_string())?;
    if let Some(fp) = &opts.fingerprint {
        if &part.fingerprint != fp {
            return Err(format!(
                "{}: the part is of plan {}, not of this run's plan {fp}",
                opts.part.display(),
                part.fingerprint
            ));
        }
    }
    let name = part.name.clone();
    if std::env::var(ENV_FAIL_AT_START).is_ok_and(|v| v == name) {
        return Err(format!(
            "{name}: failing at start, as {ENV_FAIL_AT_START} asks"
        ));
    }
    if std::env::var(ENV_NEVER_JOIN).is_ok_and(|v| v == name) {
        warn!("{name}: never joining, as {ENV_NEVER_JOIN} asks");
        loop {
            tokio::time::sleep(Duration::from_secs(3600)).await;
        }
    }
    let me = part.agent;
    let run = opts.run.clone();
    let fp = part.fingerprint.clone();
    let tag = Tag::new(&run, &fp);
    // The spec was checked by whoever started us; a bad one is still refused here, in
    // case an agent is started by hand.
    let inject = match &opts.faults {
        Some(text) => {
            let spec = Spec::parse(text)
                .and_then(|s| s.resolve(&part.domain.agents))
                .map_err(|e| format!("{name}: {e}"))?;
            Injector::new(spec.sent_by(me), me, opts.seed)
        }
        None => None,
    };
    if inject.is_some() {
        info!(
            "{name}: injecting message faults '{}' (seed {})",
            opts.faults.as_deref().unwrap_or(""),
            opts.seed
        );
    }
    let config = client_config(opts.zenoh_config.as_deref(), &opts.connect, opts.lease_ms)?;
    let session = zenoh::open(config).await.map_err(|e| {
        format!(
            "{name}: cannot join Zenoh at {}: {e}",
            opts.connect.join(",")
        )
    })?;
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();

    // Subscriptions first, the liveliness token last: once the coordinator sees the
    // token, nothing addressed to this agent can be missed.
    let zerr = |what: &str, e: zenoh::Error| format!("{name}: {what}: {e}");
    let mut subs = Vec::new();
    for (key, ch) in [
        (keys::tick(&run), Channel::Tick),
        (keys::table(&run, me), Channel::Table),
        (keys::choice(&run, me), Channel::Choice),
    ] {
        let tx = tx.clone();
        let s = session
            .declare_subscriber(key)
            .callback(move |s| {
                // Contiguous payloads (all small ones) decode without a copy.
                let bytes = s.payload().to_bytes();
                let e = wire::decode(&bytes, tag);
                let _ = tx.send(Event::Msg(ch, Box::new(e)));
            })
            .await
            .map_err(|e| zerr("subscribe", e))?;
        subs.push(s);
    }
    let alive_sub = {
        let tx = tx.clone();
        let run = run.clone();
        session
            .liveliness()
            .declare_subscriber(keys::alive_all(&run))
            .history(true)
            .callback(move |s| {
                if let Some(a) = keys::alive_agent(&run, s.key_expr().as_str()) {
                    let _ = tx.send(Event::Alive(a, s.kind() == SampleKind::Put));
                }
            })
            .await
            .map_err(|e| zerr("liveliness", e))?
    };
    let world_sub = {
        let tx = tx.clone();
        session
            .liveliness()
            .declare_subscriber(keys::world(&run))
            .history(true)
            .callback(move |s| {
                let _ = tx.send(Event::World(s.kind() == SampleKind::Put));
            })
            .await
            .map_err(|e| zerr("liveliness", e))?
    };
    let mut targets: Vec<String> = part
        .children
        .iter()
        .map(|&c| keys::choice(&run, c))
        .collect();
    targets.extend(part.parent.map(|p| keys::table(&run, p)));
    targets.push(keys::decision(&run));
    let mut outbox = Outbox::declare(&session, &name, targets, inject).await?;
    let token = session
        .liveliness()
        .declare_token(keys::alive(&run, me))
        .await
        .map_err(|e| zerr("liveliness token", e))?;
    info!(
        "{name}: joined run {run} (part {me}, parent {:?}, children {:?})",
        part.parent, part.children
    );

    if opts.exit_on_stdin_eof {
        let tx = tx.clone();
        std::thread::spawn(move || {
            use std::io::Read;
            let mut buf = [0u8; 256];
            let mut stdin = std::io::stdin();
            while matches!(stdin.read(&mut buf), Ok(n) if n > 0) {}
            let _ = tx.send(Event::StdinClosed);
        });
    }
    drop(tx);

    let mut agent = Agent::new(&part);
    if let Some(ms) = opts.tick_ms {
        agent = agent.with_period(Duration::from_millis(ms));
    }
    let mut sigterm = signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut sigint = signal(tokio::signal::unix::SignalKind::interrupt())?;
    // Until the coordinator is first seen, and whenever its token is gone: the time by
    // which it must be back.
    let mut world_wait = Some(tokio::time::Instant::now() + opts.world_timeout);
    let mut world_seen = false;
    let mut logged = LogOnce::default();
    let exit = loop {
        let deadline = agent.deadline().map(tokio::time::Instant::from_std);
        let mut channel = None;
        let outs = tokio::select! {
            ev = rx.recv() => match ev {
                Some(Event::Msg(ch, e)) => {
                    channel = Some(ch);
                    match *e {
                        Ok(e) => agent.handle(e, ch, Instant::now()),
                        Err(why) => {
                            agent.counters.count(why);
                            Vec::new()
                        }
                    }
                }
                Some(Event::Alive(a, alive)) => {
                    if a != me {
                        debug!("{name}: agent {a} alive={alive}");
                    }
                    agent.child_liveliness(a, alive, Instant::now())
                }
                Some(Event::World(true)) => { world_seen = true; world_wait = None; Vec::new() }
                Some(Event::World(false)) => {
                    warn!("{name}: the coordinator's token is gone; waiting up to {:?} for it", opts.world_timeout);
                    world_wait = Some(tokio::time::Instant::now() + opts.world_timeout);
                    Vec::new()
                }
                Some(Event::StdinClosed) => break Exit::StdinClosed,
                None => break Exit::WorldGone,
            },
            _ = sleep_until(deadline) => agent.on_deadline(Instant::now()),
            _ = sigterm.recv() => break Exit::Signal,
            _ = sigint.recv() => break Exit::Signal,
            _ = sleep_until(world_wait) => {
                if !world_seen {
                    return Err(format!("{name}: no coordinator for run {run} within {:?}", opts.world_timeout));
                }
                break Exit::WorldGone;
            }
        };
        logged.check(&agent.counters, |why| {
            let msg = format!(
                "{name}: dropped a {} message on {:?} (tick {:?}); further ones are only counted",
                why.name(),
                channel.unwrap_or(Channel::Tick),
                agent.current_tick()
            );
            if why == Reject::Stale {
                info!("{msg}")
            } else {
                warn!("{msg}")
            }
        });
        let mut stop = false;
        for out in outs {
            let (key, to, tick, body) = match out {
                Out::Exit => {
                    stop = true;
                    continue;
                }
                Out::Table { to, tick, costs } => {
                    (keys::table(&run, to), Some(to), tick, Body::Table { costs })
                }
                Out::Choice { to, tick, entry } => (
                    keys::choice(&run, to),
                    Some(to),
                    tick,
                    Body::Choice { entry },
                ),
                Out::Decision { tick, mut decision } => {
                    info!(
                        "{name}: tick {tick} {} ops {:?} entry {:?} cost {:?} in {} µs",
                        decision.mode.name(),
                        decision
                            .ops
                            .iter()
                            .map(|&o| &part.domain.operators[o as usize].name)
                            .collect::<Vec<_>>(),
                        decision.entry,
                        decision.cost,
                        decision.latency_us
                    );
                    decision.counters = agent.counters;
                    (keys::decision(&run), None, tick, Body::Decision(decision))
                }
            };
            let e = Envelope {
                protocol: PROTOCOL,
                tag,
                tick,
                sender: Peer::Agent(me as u32),
                body,
            };
            let (what, bytes) = (Sent::of(&e), wire::encode(&e));
            outbox
                .send(&key, to, tick, bytes, what, &mut agent.counters)
                .await;
        }
        if stop {
            break Exit::Stopped;
        }
    };
    info!("{name}: leaving ({exit:?}); counters {:?}", agent.counters);
    drop(token);
    drop((subs, alive_sub, world_sub, outbox));
    // A graceful close tells the router at once. The wait is bounded, and short when the
    // coordinator is gone, since then the router is most likely gone with it.
    let grace = if exit == Exit::Stopped { 1000 } else { 200 };
    let _ = tokio::time::timeout(Duration::from_millis(grace), session.close()).await;
    Ok(exit)
}

fn signal(kind: tokio::signal::unix::SignalKind) -> Result<tokio::signal::unix::Signal, String> {
    tokio::signal::unix::signal(kind).map_err(|e| format!("signal handler: {e}"))
}

async fn sleep_until(t: Option<tokio::time::Instant>) {
    match t {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}
