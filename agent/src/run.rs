//! The agent process: load the part, join Zenoh, and drive the [`Agent`] state machine
//! with the messages and timers of a run.
//!
//! **Where messages are handled.** A protocol message (tick, table, choice) is decoded and
//! handled in its subscription's callback, on the Zenoh thread that received it, and the
//! machine's answers are sent from there: a Zenoh `put` only queues the message, and the
//! [`Outbox`] sees to it that no put waits for the thread it is made on (Zenoh's own
//! ping-pong example answers from its callback too). Handing each message to a task
//! of our own instead woke a second thread per message, and on a host where K agents
//! share two cores that wake-up waited for a core: in a trace of rovers star K = 16,
//! n = 2 it was 352 µs at the median between the callback and the task, on every hop of
//! a tick's way up and down the tree (docs/design.md, *Handled where it arrives*).
//! The machine sits behind a mutex that the callbacks, the deadline thread and the main
//! task share. The deadline timer is a plain thread parked until the current tick's
//! deadline (`watch_deadlines`), and a callback that sets a new deadline unparks it;
//! the main task keeps the rest of what is not a message — liveliness, the end of
//! standard input, signals. The timer was a branch of the main task's `select!`, and the
//! tokio runtime's two wake-ups per tick (a new deadline, then the deadline itself, which
//! fires even for a tick decided long before) cost about a quarter of an idle agent's
//! CPU per tick (docs/design.md, *A thread for the deadline*).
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
//!
//! **Direct links** ([`Links::Direct`], what `uplan launch` gives its agents unless told
//! `--links router`). An agent started without `--listen` or `--parent` is a Zenoh client
//! and a table reaches its parent through the router: two TCP links, and the router's
//! CPU, per hop of the agent tree. With direct links the agent is
//! a Zenoh *peer*: a parent listens on its own endpoint and each child connects to it
//! (and every agent still to the router, for ticks, decisions and liveliness). Gossip
//! never connects a peer to another (its autoconnect names routers only), so no peer
//! mesh forms: the links are exactly the agent tree's edges. Zenoh 1.10
//! routers do not relay between two peers (peers are expected to reach each other), so a
//! table or choice travels only on its tree edge: while that link is down (the other end
//! stopped, killed, not yet started) the messages are lost and the deadline decides, as
//! for any lost message, and the child's liveliness token is gone from its parent for
//! that time too, which is the truth. A child's connect to its parent is retried, like a
//! client's to the router.

use crate::faults::inject::Injector;
use crate::faults::Spec;
use crate::keys;
use crate::machine::{Agent, Channel, Out};
use crate::outbox::{self, Outbox};
use crate::wire::{self, Body, Envelope, LogOnce, Peer, Reject, Sent, Tag, PROTOCOL};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, Weak};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tracing::{debug, info, trace, warn};
use uplan_compiler::distribute::Part;
use zenoh::pubsub::Publisher;
use zenoh::sample::SampleKind;

/// The tracing target of one event per message received and sent, with its tick, at
/// `trace` level: `RUST_LOG=info,zenoh=warn,uplan_timeline=trace uplan launch ...` writes
/// them into every agent's log, and the world's into the launch's standard error, each
/// timestamped by the one clock of the host, so that a tick's way through the processes
/// can be followed hop by hop (docs/design.md, *Handled where it arrives*).
pub const TIMELINE: &str = "uplan_timeline";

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
    /// Through the router only, or also on direct links along the agent tree.
    pub links: Links,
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

/// What reaches the agent's main task. Protocol messages do not: their callbacks handle
/// them (see the module doc).
#[derive(Debug)]
enum Event {
    Alive(usize, bool),
    World(bool),
    StdinClosed,
    /// The state machine asked to stop (the world's `Stop`).
    Stopped,
    /// A callback found the state machine poisoned by a panic.
    Panicked,
}

/// Why the agent stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    Stopped,
    WorldGone,
    StdinClosed,
    Signal,
}

/// Zenoh's thread pools as an agent runs them, unless `ZENOH_RUNTIME` says otherwise:
/// every pool handed over to one `app` worker. By default Zenoh 1.10 starts six worker
/// threads per process (rx 2, tx, app, acc, net), and one message crosses several of
/// them, each hop a wake-up; with K agents on two cores those wake-ups are much of what a
/// tick costs (a profile of chain K = 8 shows mostly the kernel's wake-up path and idle
/// halts). The router (`uplan launch`) keeps Zenoh's pools: it carries every agent's
/// traffic, and with its transmission on the one thread that also receives, a flood from
/// a foreign client left it unable to push to the agents ("Unable to push non droppable
/// network message ... Closing transport", the fault suite's hostile test). Measured in
/// docs/design.md (*One Zenoh thread per agent*).
pub const ZENOH_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), \
    tx: (handover: app), net: (handover: app), app: (worker_threads: 1))";

/// Sets `ZENOH_RUNTIME` to [`ZENOH_RUNTIME`] when the environment does not set it. Call it
/// first thing in `main`, before any thread is started: Zenoh reads the variable once,
/// when it first starts a runtime, and changing the environment is only sound while the
/// process has one thread.
pub fn default_zenoh_runtime() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME);
    }
}

/// How an agent reaches its parent and children.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Links {
    /// A Zenoh client of the router: everything goes through it.
    Router,
    /// A Zenoh peer with direct links on the agent tree's edges (see the module doc).
    Direct {
        /// Where this agent's children connect (when it has any).
        listen: Option<String>,
        /// The parent's endpoint (when it has one).
        parent: Option<String>,
    },
}

/// The Zenoh configuration of an agent: the user's file (if any), joined to the router at
/// `connect` (a client, or a peer with [`Links::Direct`]), without multicast scouting
/// (everything is on one host, and scouting only slows the open down), with a short
/// reconnection period (the default waits a second before its second try, five ticks of
/// a fast run), and with the link lease `lease_ms` when given. A peer's open waits at most
/// `link_wait` for its parent.
pub fn agent_config(
    base: Option<&std::path::Path>,
    connect: &[String],
    links: &Links,
    lease_ms: Option<u64>,
    link_wait: Duration,
) -> Result<zenoh::Config, String> {
    let mut c = match base {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| {
            format!(
                "{}: bad Zenoh configuration: {}",
                uplan_compiler::error::path(p),
                crate::zenoh_config_error(&e.to_string())
            )
        })?,
        None => zenoh::Config::default(),
    };
    let list = |eps: &mut dyn Iterator<Item = &String>| {
        let quoted: Vec<String> = eps.map(|e| format!("{e:?}")).collect();
        format!("[{}]", quoted.join(","))
    };
    let retry = |max_ms: u32| {
        format!("{{period_init_ms: 20, period_max_ms: {max_ms}, period_increase_factor: 2}}")
    };
    let mut set = vec![("scouting/multicast/enabled", "false".to_string())];
    match links {
        Links::Router => {
            set.push(("connect/retry", retry(200)));
            set.push(("mode", "\"client\"".to_string()));
            set.push(("connect/endpoints", list(&mut connect.iter())));
        }
        Links::Direct { listen, parent } => {
            // A child whose parent was killed keeps knocking on the parent's port; a
            // refused connect on loopback costs nothing, and a restarted parent is found
            // within 50 ms rather than 200 (recovery is due within 2 ticks).
            set.push(("connect/retry", retry(50)));
            set.push(("mode", "\"peer\"".to_string()));
            set.push((
                "connect/endpoints",
                list(&mut connect.iter().chain(parent.iter())),
            ));
            set.push(("listen/endpoints", list(&mut listen.iter())));
            // No peer mesh: gossip (which Zenoh needs to tell a peer's regions apart)
            // stays on, but a peer it tells of is never connected to, so the links are
            // only those named here. No scouting delay: the open would wait that long for
            // each named peer's declarations, and an agent restarted while its child is
            // knocking waited the whole of it now and then (seen in the kill-restart
            // scenario); the agent waits for its links itself ([`direct_links_ready`]).
            set.push((
                "scouting/gossip/autoconnect",
                "{peer: [\"router\"]}".to_string(),
            ));
            set.push(("scouting/delay", "0".to_string()));
            // A peer's open waits for every connect endpoint, by default for ever; a
            // parent that never comes must not keep its child from joining, so the open
            // waits `link_wait` at most. The connect goes on being retried after it.
            set.push(("connect/timeout_ms", link_wait.as_millis().to_string()));
        }
    }
    if let Some(l) = lease_ms {
        set.push(("transport/link/tx/lease", l.to_string()));
    }
    for (k, v) in set {
        c.insert_json5(k, &v).map_err(|e| {
            format!(
                "Zenoh configuration {k}={v}: {}",
                crate::zenoh_config_error(&e.to_string())
            )
        })?;
    }
    Ok(c)
}

/// How long an agent with [`Links::Direct`] waits for its links before it joins anyway.
const LINK_WAIT: Duration = Duration::from_secs(3);

/// Wait until `links` peers are connected and every publisher but the world's decisions
/// has a subscriber, so that the first tick's tables and choices are not lost on a link
/// still being set up (a peer's table travels on its tree edge only). False at `until`.
async fn direct_links_ready(
    session: &zenoh::Session,
    pubs: &[Arc<Publisher<'static>>],
    links: usize,
    until: tokio::time::Instant,
) -> bool {
    loop {
        let peers = session.info().peers_zid().await.count();
        if peers >= links && outbox::all_matched(pubs).await {
            return true;
        }
        if tokio::time::Instant::now() >= until {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// The state machine and its send path, shared by the message callbacks (on Zenoh's
/// threads), the deadline thread and the agent's main task (liveliness, signals).
struct Core {
    state: Mutex<State>,
    run: String,
    tag: Tag,
    /// The deadline thread ([`watch_deadlines`]), unparked when a message gives the
    /// current tick a deadline.
    watcher: OnceLock<std::thread::Thread>,
    events: mpsc::UnboundedSender<Event>,
}

struct State {
    agent: Agent<'static>,
    outbox: Outbox,
    logged: LogOnce,
}

impl Core {
    /// The state. A panic while it was held is a bug that the main task reports (the
    /// callback's [`Event::Panicked`]); until then the state is used as it was left.
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// A decoded message (or why it was refused), in the callback of its subscription:
    /// handled and answered on the thread that received it, so that no other thread has
    /// to be woken on a tick's critical path.
    fn on_message(&self, channel: Channel, e: Result<Envelope, Reject>) {
        let mut state = match self.state.lock() {
            Ok(state) => state,
            Err(_) => {
                let _ = self.events.send(Event::Panicked);
                return;
            }
        };
        let before = state.agent.deadline();
        let outs = match e {
            Ok(e) => state.agent.handle(e, channel, Instant::now()),
            Err(why) => {
                state.agent.counters.count(why);
                Vec::new()
            }
        };
        let State { agent, logged, .. } = &mut *state;
        logged.check(&agent.counters, |why| {
            // Not the channel: a message kept for its tick is dropped, if at all, when that
            // tick arrives, on the tick channel's callback.
            let at = agent
                .current_tick()
                .map_or("before the first tick".into(), |t| format!("at tick {t}"));
            let msg = format!(
                "{}: dropped a {} message {at}; further ones are only counted",
                agent.part().name,
                why.name(),
            );
            if why == Reject::Stale {
                info!("{msg}")
            } else {
                warn!("{msg}")
            }
        });
        self.send(&mut state, outs);
        // Only a new deadline needs the deadline thread; one that went (the tick was
        // decided) just makes it find nothing to do when it wakes.
        let after = state.agent.deadline();
        // Unlocked first, so that the thread does not wake into a lock still held.
        drop(state);
        if after.is_some() && after != before {
            if let Some(t) = self.watcher.get() {
                t.unpark();
            }
        }
    }

    /// Let the state machine act on something the main task or the deadline thread saw,
    /// and send what it says.
    fn act(&self, f: impl FnOnce(&mut Agent<'static>) -> Vec<Out>) {
        let mut state = self.lock();
        let outs = f(&mut state.agent);
        self.send(&mut state, outs);
    }

    /// Send what the state machine asked for, in its order.
    fn send(&self, state: &mut State, outs: Vec<Out>) {
        let State { agent, outbox, .. } = state;
        let part = agent.part();
        let me = part.agent;
        for out in outs {
            let (key, to, tick, body) = match out {
                Out::Exit => {
                    let _ = self.events.send(Event::Stopped);
                    continue;
                }
                Out::Table { to, tick, costs } => (
                    keys::table(&self.run, to),
                    Some(to),
                    tick,
                    Body::Table { costs },
                ),
                Out::Choice { to, tick, entry } => (
                    keys::choice(&self.run, to),
                    Some(to),
                    tick,
                    Body::Choice { entry },
                ),
                Out::Decision { tick, mut decision } => {
                    decision.counters = agent.counters;
                    (
                        keys::decision(&self.run),
                        None,
                        tick,
                        Body::Decision(decision),
                    )
                }
            };
            let e = Envelope {
                protocol: PROTOCOL,
                tag: self.tag,
                tick,
                sender: Peer::Agent(me as u32),
                body,
            };
            let (what, bytes) = (Sent::of(&e), wire::encode(&e));
            outbox.send(&key, to, tick, bytes, what, &mut agent.counters);
            trace!(target: TIMELINE, tick, to, "sent a {}", what.name());
            // Logged once it is on its way: the log line is a write to a file, and the
            // world's tick waits for the last decision.
            if let Body::Decision(d) = &e.body {
                info!(
                    "{}: tick {tick} {} ops {:?} entry {:?} cost {:?} in {} µs",
                    part.name,
                    d.mode.name(),
                    d.ops
                        .iter()
                        .map(|&o| &part.domain.operators[o as usize].name)
                        .collect::<Vec<_>>(),
                    d.entry,
                    d.cost,
                    d.latency_us
                );
            }
        }
    }
}

/// Run an agent until the run ends. Errors are for the log and the exit status.
pub async fn run(opts: Options) -> Result<Exit, String> {
    if !keys::valid_run_id(&opts.run) {
        return Err(format!(
            "'{}' is not a valid run id",
            uplan_compiler::names::quote(&opts.run)
        ));
    }
    let part = Part::read(&opts.part).map_err(|e| e.to_string())?;
    if let Some(fp) = &opts.fingerprint {
        if &part.fingerprint != fp {
            return Err(format!(
                "{}: the part is of plan {}, not of this run's plan {fp}",
                uplan_compiler::error::path(&opts.part),
                part.fingerprint
            ));
        }
    }
    // For messages: the name as `--faults` writes it, as launch's own messages name agents.
    let name = crate::faults::show(&part.name).into_owned();
    if std::env::var(ENV_FAIL_AT_START).is_ok_and(|v| v == part.name) {
        return Err(format!(
            "{name}: failing at start, as {ENV_FAIL_AT_START} asks"
        ));
    }
    if std::env::var(ENV_NEVER_JOIN).is_ok_and(|v| v == part.name) {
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
    // With direct links: how long the open and then the wait for the links may take in
    // all — half the time the coordinator gives everyone to join, so that a neighbour
    // that never comes does not make this agent miss the join too.
    let link_wait = (opts.world_timeout / 2).min(LINK_WAIT);
    let links_due = tokio::time::Instant::now() + link_wait;
    let config = agent_config(
        opts.zenoh_config.as_deref(),
        &opts.connect,
        &opts.links,
        opts.lease_ms,
        link_wait,
    )?;
    let session = zenoh::open(config).await.map_err(|e| {
        format!(
            "{name}: cannot join Zenoh at {}: {e}",
            opts.connect.join(",")
        )
    })?;
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();

    // The state machine and its publishers first: a message may arrive as soon as its
    // subscription is declared, and is handled in the subscription's callback.
    // The callbacks hold the machine for as long as Zenoh holds them, so it borrows a
    // part that lives as long as the process.
    let part: &'static Part = Box::leak(Box::new(part));
    let mut agent = Agent::new(part);
    if let Some(ms) = opts.tick_ms {
        agent = agent.with_period(Duration::from_millis(ms));
    }
    let mut targets: Vec<String> = part
        .children
        .iter()
        .map(|&c| keys::choice(&run, c))
        .collect();
    targets.extend(part.parent.map(|p| keys::table(&run, p)));
    targets.push(keys::decision(&run));
    let outbox = Outbox::declare(&session, &name, targets, inject).await?;
    let core = Arc::new(Core {
        state: Mutex::new(State {
            agent,
            outbox,
            logged: LogOnce::default(),
        }),
        run: run.clone(),
        tag,
        watcher: OnceLock::new(),
        events: tx.clone(),
    });
    // Before any subscription: the first tick's deadline must find the thread there.
    let watcher = {
        let weak = Arc::downgrade(&core);
        std::thread::Builder::new()
            .name("uplan-deadline".into())
            .spawn(move || watch_deadlines(weak))
            .map_err(|e| format!("{name}: cannot start the deadline thread: {e}"))?
    };
    let _ = core.watcher.set(watcher.thread().clone());

    // Subscriptions next, the liveliness token last: once the coordinator sees the
    // token, nothing addressed to this agent can be missed.
    let zerr = |what: &str, e: zenoh::Error| format!("{name}: {what}: {e}");
    let mut subs = Vec::new();
    for (key, ch) in [
        (keys::tick(&run), Channel::Tick),
        (keys::table(&run, me), Channel::Table),
        (keys::choice(&run, me), Channel::Choice),
    ] {
        let core = core.clone();
        let s = session
            .declare_subscriber(key)
            .callback(move |s| {
                // Contiguous payloads (all small ones) decode without a copy.
                let bytes = s.payload().to_bytes();
                let e = wire::decode(&bytes, tag);
                if let Ok(e) = &e {
                    trace!(target: TIMELINE, tick = e.tick, from = ?e.sender, "received {ch:?}");
                }
                core.on_message(ch, e);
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
    if let Links::Direct { .. } = opts.links {
        let links = part.children.len() + usize::from(part.parent.is_some());
        let pubs = core.lock().outbox.publishers_but(&keys::decision(&run));
        if !direct_links_ready(&session, &pubs, links, links_due).await {
            warn!(
                "{name}: joining without all {links} direct links after {} ms; what they \
                 carry is lost until they are up",
                link_wait.as_millis()
            );
        }
    }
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

    let mut sigterm = signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut sigint = signal(tokio::signal::unix::SignalKind::interrupt())?;
    // Until the coordinator is first seen, and whenever its token is gone: the time by
    // which it must be back.
    let mut world_wait = Some(tokio::time::Instant::now() + opts.world_timeout);
    let mut world_seen = false;
    let exit = loop {
        tokio::select! {
            ev = rx.recv() => match ev {
                Some(Event::Alive(a, alive)) => {
                    if a != me {
                        debug!("{name}: agent {a} alive={alive}");
                    }
                    core.act(|agent| agent.child_liveliness(a, alive, Instant::now()));
                }
                Some(Event::World(true)) => {
                    // Back after it was gone: a link that was cut (Agent::world_link_changed).
                    if world_seen && world_wait.is_some() {
                        core.act(|agent| { agent.world_link_changed(Instant::now()); Vec::new() });
                    }
                    world_seen = true;
                    world_wait = None;
                }
                Some(Event::World(false)) => {
                    warn!("{name}: the coordinator's token is gone; waiting up to {:?} for it", opts.world_timeout);
                    world_wait = Some(tokio::time::Instant::now() + opts.world_timeout);
                    core.act(|agent| { agent.world_link_changed(Instant::now()); Vec::new() });
                }
                Some(Event::Stopped) => break Exit::Stopped,
                Some(Event::Panicked) => return Err(format!("{name}: the state machine panicked")),
                Some(Event::StdinClosed) => break Exit::StdinClosed,
                None => break Exit::WorldGone,
            },
            _ = sigterm.recv() => break Exit::Signal,
            _ = sigint.recv() => break Exit::Signal,
            _ = sleep_until(world_wait) => {
                if !world_seen {
                    return Err(format!("{name}: no coordinator for run {run} within {:?}", opts.world_timeout));
                }
                break Exit::WorldGone;
            }
        }
    };
    // No callback may act after this: the subscriptions go first.
    drop(subs);
    info!(
        "{name}: leaving ({exit:?}); counters {:?}",
        core.lock().agent.counters
    );
    drop(token);
    drop((alive_sub, world_sub, core));
    // The last strong reference is gone, or goes with the deadline thread's own.
    watcher.thread().unpark();
    let _ = watcher.join();
    // A graceful close tells the router at once. The wait is bounded, and short when the
    // coordinator is gone, since then the router is most likely gone with it.
    let grace = if exit == Exit::Stopped { 1000 } else { 200 };
    let _ = tokio::time::timeout(Duration::from_millis(grace), session.close()).await;
    Ok(exit)
}

/// The deadline timer: park until the current tick's deadline, then let the machine act
/// on it ([`Agent::on_deadline`], which decides alone with what has arrived). A message
/// that gives a tick its deadline unparks the thread ([`Core::on_message`]); a tick
/// decided in time leaves the thread to wake at the old deadline, find nothing, and park
/// again. A parked thread costs nothing, and either wake-up is one futex return, where
/// a task of the runtime took its I/O driver, its timer wheel and a poll of the whole
/// `select!` (docs/design.md, *A thread for the deadline*).
///
/// The thread holds only a weak reference between wake-ups, and ends once the agent has
/// let go of its core and unparked it. If the machine panics here, the main task is told,
/// as it is for a panic in a callback.
fn watch_deadlines(core: Weak<Core>) {
    let watch = || loop {
        let Some(c) = core.upgrade() else { return };
        let now = Instant::now();
        let deadline = c.lock().agent.deadline();
        let wait = match deadline {
            Some(d) if d <= now => {
                c.act(|agent| agent.on_deadline(now));
                continue;
            }
            Some(d) => Some(d - now),
            None => None,
        };
        drop(c);
        match wait {
            Some(w) => std::thread::park_timeout(w),
            None => std::thread::park(),
        }
    };
    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(watch)).is_err() {
        if let Some(c) = core.upgrade() {
            let _ = c.events.send(Event::Panicked);
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn get(c: &zenoh::Config, key: &str) -> String {
        c.get_json(key).unwrap()
    }

    #[test]
    fn router_links_make_a_client_of_the_router_only() {
        let router = vec!["tcp/127.0.0.1:7447".to_string()];
        let c = agent_config(None, &router, &Links::Router, Some(500), LINK_WAIT).unwrap();
        assert_eq!(get(&c, "mode"), "\"client\"");
        assert_eq!(get(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
        assert_eq!(get(&c, "transport/link/tx/lease"), "500");
    }

    #[test]
    fn direct_links_make_a_peer_on_its_tree_edges_only() {
        let router = vec!["tcp/127.0.0.1:7447".to_string()];
        let links = Links::Direct {
            listen: Some("tcp/127.0.0.1:7001".into()),
            parent: Some("tcp/127.0.0.1:7000".into()),
        };
        let c = agent_config(None, &router, &links, None, Duration::from_millis(1500)).unwrap();
        assert_eq!(get(&c, "mode"), "\"peer\"");
        assert_eq!(
            get(&c, "connect/endpoints"),
            "[\"tcp/127.0.0.1:7447\",\"tcp/127.0.0.1:7000\"]"
        );
        assert_eq!(get(&c, "listen/endpoints"), "[\"tcp/127.0.0.1:7001\"]");
        // The open waits for the parent no longer than it is told to.
        assert_eq!(get(&c, "connect/timeout_ms"), "1500");
        // Gossip may tell of other peers but never connects to them: no mesh.
        assert_eq!(
            get(&c, "scouting/gossip/autoconnect"),
            "{\"peer\":[\"router\"]}"
        );
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");

        // A leaf listens nowhere; a root connects to the router only.
        let leaf = Links::Direct {
            listen: None,
            parent: Some("tcp/127.0.0.1:7000".into()),
        };
        let c = agent_config(None, &router, &leaf, None, LINK_WAIT).unwrap();
        assert_eq!(get(&c, "listen/endpoints"), "[]");
        let root = Links::Direct {
            listen: Some("tcp/127.0.0.1:7000".into()),
            parent: None,
        };
        let c = agent_config(None, &router, &root, None, LINK_WAIT).unwrap();
        assert_eq!(get(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
    }
}
