//! One configuration of `bench scaling`: generate, compile ([`super::probe`]), run the real
//! `uplan launch` with K agent processes, and measure.
//!
//! Messages and bytes by kind — ticks, tables (and their cost payload), choices, decisions
//! — are what each sender counted (`summary.json`), not what a listener saw: a passive
//! client receiving every message would cost the router one more delivery of each and
//! this process a decode, on the same 2 cores, and so slow down the latency it measures
//! (by 15–20 % at K = 16, measured). The one passive client here subscribes to the
//! world's ticks alone — one message per tick — to know when each tick starts, for the
//! CPU accounting. The agents' peak resident memory is `summary.json`'s
//! `agent_peak_rss_kib` when the launch writes it, else sampled here from `/proc/PID/status`
//! (`VmHWM`) for the pids in `agents.json` while they run.
//!
//! The tables of a tick ([`recompute_tables`]) are recomputed from the parts the run wrote
//! and the tick's state in `world.jsonl`. What the agents counted is checked against the
//! recomputation: one table per tree edge per tick, whose costs take the same bytes, and
//! whose contents — tick, sender and every cost — hash to the same digest. The DPOP lower
//! bound of the tick comes from the same tables spread out to one cost per separator
//! instance, DPOP's table: for every agent-tree edge, that table in the wire's encoding
//! (the byte string's header and each cost as a CBOR integer). A part sends one cost per
//! *entry*, and instances whose DNNFs merged share one, so what is sent can be below it.

use super::probe::{self, Failure, Sizes};
use super::{Config, Record, Status};
use crate::launch::Links;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use uplan_agent::wire::{self, Body, Peer};
use uplan_compiler::distribute::{tables_up, Part, PartEvaluator};
use uplan_compiler::query::Query;

/// What every configuration shares.
pub struct Env {
    pub exe: PathBuf,
    pub ticks: u64,
    pub tick_ms: Option<u64>,
    pub seed: u64,
    pub tries: usize,
    pub budget: Duration,
    pub memory_kib: u64,
    pub links: Links,
}

/// Per tick, as the senders counted (means over the run's ticks; `tick_*` includes the
/// final `Stop`).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Wire {
    /// Ticks whose `Tick` the passive client saw (the CPU accounting's clock).
    pub observed_ticks: u64,
    pub tick_messages: f64,
    pub tick_bytes: f64,
    pub tables: f64,
    pub table_bytes: f64,
    /// The costs inside the tables (their byte strings, headers included).
    pub table_payload_bytes: f64,
    pub choices: f64,
    pub choice_bytes: f64,
    pub decisions: f64,
    pub decision_bytes: f64,
    /// The agents sent one table per tree edge per tick, and those tables are the ones
    /// recomputed from the parts for each tick's state: costs adding up to the same
    /// bytes, and the same digest of every (tick, sender, costs).
    pub tables_as_recomputed: bool,
}

/// What a run measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Measured {
    pub tick_ms: u64,
    pub ticks: u64,
    /// Ticks in which every agent decided coordinated, with every child's fresh table.
    pub coordinated_ticks: u64,
    /// Coordinated ticks whose joint cost equals the centralized evaluation's.
    pub cost_matches: u64,
    /// Ticks whose centralized answer is a plan (not unreachable).
    pub plan_ticks: u64,
    pub goal_reached_at: Option<u64>,
    /// The launch compiled the distribution the probe measured (same fingerprint).
    pub same_plan: bool,
    /// From publishing a tick to the last decision in, at the world, µs.
    pub tick_latency_us_p50: f64,
    pub tick_latency_us_p99: f64,
    /// From an agent receiving the tick to its decision, µs.
    pub agent_latency_us_p50: f64,
    pub agent_latency_us_p99: f64,
    /// `summary.json`'s totals (everyone's sends, the final `Stop` included) per tick.
    pub messages_per_tick: f64,
    pub bytes_per_tick: f64,
    pub wire: Wire,
    /// Σ over tree edges of DPOP's table for the edge — one cost per separator instance —
    /// as the wire encodes it: the byte string's header and each cost (mean over the
    /// ticks).
    pub dpop_bound_bytes_per_tick: f64,
    /// Σ over tree edges of the table the child sends (one cost per entry), recomputed and
    /// encoded the same way: what the agents' cost payloads must add up to. Results from
    /// before entries merged have none; there the two were one.
    #[serde(default)]
    pub recomputed_table_bytes_per_tick: Option<f64>,
    /// Σ over tree edges of instances × 9 bytes (every cost at its widest, a u64).
    pub dpop_fixed_width_bytes_per_tick: f64,
    /// Peak resident memory of each agent process, KiB, by agent index.
    pub agent_rss_kib: Vec<u64>,
    /// `summary` (the launch reported it), `proc` (sampled here) or `unavailable`.
    pub rss_source: String,
    pub launch_rss_kib: Option<u64>,
    /// CPU time a tick costs all agent processes together, and the launch (world and
    /// router), µs: measured over the ticks at 10 ms resolution, less the CPU the same
    /// processes use while idle between ticks (`None`: too little to measure).
    pub agent_cpu_us_per_tick: Option<f64>,
    pub launch_cpu_us_per_tick: Option<f64>,
    /// From starting `uplan launch` to the first tick on the wire (compile, start, join).
    pub startup_ms: Option<f64>,
    pub wall_s: f64,
    /// The yardstick measured again right after this run ([`super::rtt::measure_paced`],
    /// [`super::RUN_PINGS`] pings): the paced direct round trip p50, µs. Absent in results
    /// saved before runs measured their own.
    #[serde(default)]
    pub rtt_p50_us: Option<f64>,
    /// Messages that the agents held back by the link delay (`summary.json`'s
    /// `injected_delayed`): with `--link-delay`, every table and every choice.
    #[serde(default)]
    pub delayed_messages: u64,
}

fn failed(config: Config, status: Status, reason: String, sizes: Option<Sizes>) -> Record {
    Record {
        config,
        status,
        reason: Some(reason),
        sizes,
        run: None,
        derived: None,
    }
}

/// Run one configuration in `dir`.
pub async fn configuration(
    env: &Env,
    config: Config,
    coupling: crate::gen::Coupling,
    dir: &Path,
) -> Record {
    let _ = std::fs::remove_dir_all(dir);
    if let Err(e) = std::fs::create_dir_all(dir) {
        return failed(
            config,
            Status::RunFailed,
            format!("{}: {e}", uplan_compiler::error::path(dir)),
            None,
        );
    }
    let domain = dir.join("domain.dom");
    if let Err(e) = probe::write_domain(&domain, &config.family, config.agents, coupling, env.seed)
    {
        return failed(config, Status::CompileError, e.to_string(), None);
    }
    let budget_s = env.budget.as_secs_f64();
    let sizes = match probe::probe(env, &domain, config.levels, config.agent_tree).await {
        Ok(s) => s,
        Err(Failure::Timeout) => {
            let why = format!("did not compile within {budget_s} s");
            return failed(config, Status::CompileTimeout, why, None);
        }
        Err(Failure::Memory(kib)) => {
            let why = format!("compiling took more than {} MiB", kib / 1024);
            return failed(config, Status::CompileMemory, why, None);
        }
        Err(Failure::Error(e)) => return failed(config, Status::CompileError, e, None),
    };
    match launch(env, &config, &sizes, dir).await {
        Ok(m) => Record {
            config,
            status: Status::Ran,
            reason: None,
            sizes: Some(sizes),
            run: Some(m),
            derived: None,
        },
        Err(e) => failed(config, Status::RunFailed, e, Some(sizes)),
    }
}

/// Is `pid` a live `uplan-agent` (not a zombie, not a reused pid)?
fn live_agent(pid: u32) -> bool {
    let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let running = stat
        .rsplit_once(')')
        .is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X']));
    running && String::from_utf8_lossy(&cmd).contains("uplan-agent")
}

fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .args([sig, &pid.to_string()])
        .stderr(Stdio::null())
        .status();
}

/// The agents' pids from `agents.json`, by agent index (the file maps names to pids).
fn agent_pids(run: &Path, names: &[String]) -> Option<Vec<u32>> {
    let text = std::fs::read_to_string(run.join("agents.json")).ok()?;
    let v: Value = serde_json::from_str(&text).ok()?;
    names
        .iter()
        .map(|n| v[n].as_u64().map(|p| p as u32))
        .collect()
}

/// Is a TCP socket of this host listening on `port`? Read from /proc/net/tcp, without
/// connecting to it.
fn listening(port: u16) -> bool {
    let want = format!(":{port:04X}");
    std::fs::read_to_string("/proc/net/tcp").is_ok_and(|t| {
        t.lines().skip(1).any(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            f.len() > 3 && f[1].ends_with(&want) && f[3] == "0A"
        })
    })
}

/// When the passive client saw each tick's `Tick`.
#[derive(Default)]
struct Seen {
    ticks: BTreeMap<u64, Instant>,
}

impl Seen {
    fn add(&mut self, key: &str, bytes: &[u8], fp: &str) {
        let mut chunks = key.split('/');
        let (Some("uplan"), Some(run)) = (chunks.next(), chunks.next()) else {
            return;
        };
        if let Ok(e) = wire::decode(bytes, wire::Tag::new(run, fp)) {
            if matches!(e.body, Body::Tick { .. }) && e.sender == Peer::World {
                self.ticks.entry(e.tick).or_insert_with(Instant::now);
            }
        }
    }

    /// How many ticks' `Tick` messages were seen (of the first `ticks`).
    fn observed(&self, ticks: u64) -> u64 {
        self.ticks.range(..ticks).count() as u64
    }
}

/// Means per tick of what the senders counted (`summary.json`).
fn wire_of(summary: &Value, observed_ticks: u64) -> Wire {
    let ticks = summary["ticks"].as_u64().unwrap_or(0).max(1) as f64;
    let per = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN) / ticks;
    Wire {
        observed_ticks,
        tick_messages: per("tick_messages"),
        tick_bytes: per("tick_bytes"),
        tables: per("table_messages"),
        table_bytes: per("table_bytes"),
        table_payload_bytes: per("table_payload_bytes"),
        choices: per("choice_messages"),
        choice_bytes: per("choice_bytes"),
        decisions: per("decision_messages"),
        decision_bytes: per("decision_bytes"),
        tables_as_recomputed: false,
    }
}

/// /proc's clock tick, µs: it counts CPU time in ticks of 10 ms (USER_HZ = 100 on Linux).
pub(crate) const CLOCK_TICK_US: u64 = 10_000;

/// CPU time (user + system) of a process so far, µs, in whole [`CLOCK_TICK_US`].
fn cpu_us(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (u, s): (u64, u64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((u + s) * CLOCK_TICK_US)
}

/// One sample of the CPU time used so far.
#[derive(Clone, Copy)]
struct CpuSample {
    at: Instant,
    /// Ticks seen so far, the latest tick, and whether its deadline has passed.
    observed: u64,
    latest: u64,
    done: bool,
    agents: u64,
    launch: u64,
}

/// CPU used by the ticks themselves. Between the first and the last tick seen, the
/// processes also spend CPU while idle (Zenoh keep-alives, timers), more the longer the
/// tick period; that background rate is measured between samples taken after a tick's
/// deadline (by which every agent has decided) and before the next tick, and taken off.
#[derive(Default)]
struct CpuWindow {
    first: Option<CpuSample>,
    last: Option<CpuSample>,
    prev: Option<CpuSample>,
    /// Idle wall time (µs) and the CPU used in it by the agents and the launch.
    idle: (f64, f64, f64),
}

impl CpuWindow {
    fn sample(&mut self, seen: &Seen, ticks: u64, deadline: Duration, agents: &[u32], launch: u32) {
        let observed = seen.observed(ticks);
        let Some((&latest, &at)) = seen.ticks.range(..ticks).next_back() else {
            return;
        };
        let a: Option<u64> = agents.iter().map(|&p| cpu_us(p)).sum();
        let (Some(a), Some(l)) = (a, cpu_us(launch)) else {
            return;
        };
        let now = CpuSample {
            at: Instant::now(),
            observed,
            latest,
            done: at.elapsed() > deadline,
            agents: a,
            launch: l,
        };
        if let Some(p) = self.prev {
            if p.done && now.done && p.latest == now.latest {
                self.idle.0 += now.at.duration_since(p.at).as_secs_f64() * 1e6;
                self.idle.1 += now.agents.saturating_sub(p.agents) as f64;
                self.idle.2 += now.launch.saturating_sub(p.launch) as f64;
            }
        }
        self.prev = Some(now);
        self.first.get_or_insert(now);
        if self.last.is_none_or(|x| observed > x.observed) {
            self.last = Some(now);
        }
    }

    /// The tick work of (all agents, the launch) per tick, µs, with the background rate
    /// taken off; `None` below three clock ticks in all, too few to tell.
    fn per_tick(&self) -> (Option<f64>, Option<f64>) {
        let (Some(f), Some(l)) = (self.first, self.last) else {
            return (None, None);
        };
        let n = l.observed.saturating_sub(f.observed) as f64;
        let wall = l.at.duration_since(f.at).as_secs_f64() * 1e6;
        let (idle_t, idle_a, idle_l) = self.idle;
        let rate = |c: f64| if idle_t > 0.0 { c / idle_t } else { 0.0 };
        let work = |d: u64, idle: f64| {
            let w = d as f64 - rate(idle) * wall;
            (n > 0.0 && d >= 3 * CLOCK_TICK_US && w > 0.0).then(|| w / n)
        };
        (
            work(l.agents.saturating_sub(f.agents), idle_a),
            work(l.launch.saturating_sub(f.launch), idle_l),
        )
    }
}

/// A passive client on the launch's router, or `None` while it is not up yet. It listens
/// to the world's ticks only (module docs): the protocol's other messages, and the client
/// API's records (`uplan/R/client/...`, which then never travel), are not delivered to it.
async fn observe(
    endpoint: &str,
    tx: mpsc::UnboundedSender<(String, Vec<u8>)>,
) -> Option<(zenoh::Session, Vec<zenoh::pubsub::Subscriber<()>>)> {
    let config = super::rtt::client_config(endpoint).ok()?;
    let session = tokio::time::timeout(Duration::from_secs(2), zenoh::open(config))
        .await
        .ok()?
        .ok()?;
    let mut subs = Vec::new();
    for key in ["uplan/*/tick"] {
        let tx = tx.clone();
        let sub = session
            .declare_subscriber(key)
            .callback(move |s| {
                let _ = tx.send((
                    s.key_expr().as_str().to_string(),
                    s.payload().to_bytes().into_owned(),
                ));
            })
            .await
            .ok()?;
        subs.push(sub);
    }
    Some((session, subs))
}

/// Start `uplan launch`, watch it, and read what it wrote.
async fn launch(env: &Env, c: &Config, sizes: &Sizes, dir: &Path) -> Result<Measured, String> {
    let k = c.agents as u64;
    // Ten times the slowest tick latency measured at any K (K = 64: ~45 ms of 512), and short
    // enough that a run's 100 ticks, the fewest whose p99 is not their slowest, stay cheap.
    // A delayed link adds its delay twice per level (a table up, a choice down); the
    // period leaves room for four times that, so that the deadline, half a period, is not
    // what a delayed tick measures.
    let delayed_ms = (8 * sizes.depth as u64 * c.link_delay_us).div_ceil(1000);
    let tick_ms = env.tick_ms.unwrap_or((8 * k).max(50) + delayed_ms);
    let join_ms = 10_000 + 500 * k;
    // The launch opens its router on this port only after compiling, seconds later:
    // outside the ephemeral range, no outgoing connection takes it in the meantime.
    let port = uplan_agent::ports::listen_ports(1)?[0];
    let run = dir.join("run");
    let file = |name: &str| std::fs::File::create(dir.join(name)).map_err(|e| e.to_string());
    let started = Instant::now();
    let mut child: Child = Command::new(&env.exe)
        .arg("launch")
        .arg(dir.join("domain.dom"))
        .args(["-n", &c.levels.to_string()])
        .args(["--state", &sizes.state, "--goal", &sizes.goal])
        .args(["--ticks", &env.ticks.to_string()])
        .args(["--tick-ms", &tick_ms.to_string()])
        .args(["--seed", &env.seed.to_string()])
        .args(["--tries", &env.tries.to_string()])
        .args(["--port", &port.to_string()])
        .args(["--join-timeout-ms", &join_ms.to_string()])
        .args(["--links", env.links.name()])
        .args(["--agent-tree", c.agent_tree.name()])
        .args(match c.link_delay_us {
            0 => Vec::new(),
            d => vec![
                "--faults".to_string(),
                format!("delay={}", super::delay_name(d)),
            ],
        })
        .arg("--out")
        .arg(&run)
        .stdin(Stdio::null())
        .stdout(file("launch.out")?)
        .stderr(file("launch.err")?)
        .spawn()
        .map_err(|e| {
            format!(
                "cannot start {}: {e}",
                uplan_compiler::error::path(&env.exe)
            )
        })?;
    let names: Vec<String> = (0..c.agents).map(|i| format!("a{i}")).collect();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let (tx, mut rx) = mpsc::unbounded_channel();
    let mut observer = None;
    let mut seen = Seen::default();
    // `uplan launch`'s default deadline: by then every agent of the tick has decided.
    let decided_within = Duration::from_millis(tick_ms.div_ceil(2));
    let mut pids: Option<Vec<u32>> = None;
    let mut hwm: Vec<u64> = vec![0; c.agents];
    let mut launch_hwm = None;
    let mut cpu = CpuWindow::default();
    let deadline = started
        + env.budget
        + Duration::from_millis(join_ms + env.ticks * tick_ms)
        + Duration::from_secs(30);
    let status = loop {
        if let Ok(Some(st)) = child.try_wait() {
            break Some(st);
        }
        if Instant::now() > deadline {
            break None;
        }
        // Connect once the router listens (the agents are started after it, and must join
        // before the first tick); a connection attempt before would only fail noisily.
        if observer.is_none() && listening(port) {
            observer = observe(&endpoint, tx.clone()).await;
        }
        while let Ok((key, bytes)) = rx.try_recv() {
            seen.add(&key, &bytes, &sizes.fingerprint);
        }
        if pids.is_none() {
            pids = agent_pids(&run, &names);
        }
        for (i, &p) in pids.iter().flatten().enumerate() {
            hwm[i] = hwm[i].max(probe::proc_kib(p, "VmHWM:").unwrap_or(0));
        }
        launch_hwm = probe::proc_kib(child.id(), "VmHWM:").or(launch_hwm);
        if let Some(p) = &pids {
            cpu.sample(&seen, env.ticks, decided_within, p, child.id());
        }
        // 50 ms either way: before the router listens this loop reads /proc/net/tcp,
        // which at 10 ms took a tenth of a core from the compile running beside it (perf),
        // and the agents join long before the first tick, so connecting later costs none.
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    if status.is_none() {
        // Overstayed: SIGTERM stops its agents in order; then kill it and any agent left.
        signal(child.id(), "-TERM");
        let until = Instant::now() + Duration::from_secs(5);
        while child.try_wait().ok().flatten().is_none() && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let _ = child.kill();
        let _ = child.wait();
        for &p in pids.iter().flatten() {
            if live_agent(p) {
                signal(p, "-KILL");
            }
        }
        return Err(format!(
            "the launch did not end within {:.0} s",
            started.elapsed().as_secs_f64()
        ));
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    while let Ok((key, bytes)) = rx.try_recv() {
        seen.add(&key, &bytes, &sizes.fingerprint);
    }
    if let Some((session, sub)) = observer {
        drop(sub);
        let _ = tokio::time::timeout(Duration::from_millis(500), session.close()).await;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let status = status.expect("ended");
    if !status.success() {
        let err = std::fs::read_to_string(dir.join("launch.err")).unwrap_or_default();
        let why = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        return Err(format!("uplan launch: {status}: {}", why.trim()));
    }
    let summary: Value = std::fs::read_to_string(run.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or("the launch wrote no readable summary.json")?;
    let world = std::fs::read_to_string(run.join("world.jsonl")).map_err(|e| e.to_string())?;
    let lines: Vec<Value> = world
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mut wire = wire_of(&summary, seen.observed(env.ticks));
    let parts = read_parts(&run, c.agents)?;
    let tables = recompute_tables(&parts, &lines)?;
    let edges = parts.iter().filter(|p| p.parent.is_some()).count() as u64;
    let ticks = summary["ticks"].as_u64().unwrap_or(0);
    let counted = |k: &str| summary[k].as_u64();
    wire.tables_as_recomputed = tables.sent.len() as u64 == ticks
        && counted("table_messages") == Some(edges * ticks)
        && counted("table_payload_bytes") == Some(tables.sent.iter().sum())
        && counted("table_digest") == Some(tables.digest);
    let mean = |x: &[u64]| x.iter().sum::<u64>() as f64 / x.len().max(1) as f64;
    let f = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN);
    let per_tick = |x: f64| x / ticks.max(1) as f64;
    let (agent_rss_kib, rss_source) = match summary["agent_peak_rss_kib"].as_object() {
        Some(m) => (
            names
                .iter()
                .map(|n| m.get(n).and_then(Value::as_u64).unwrap_or(0))
                .collect(),
            "summary",
        ),
        None if hwm.iter().all(|&h| h > 0) => (hwm, "proc"),
        None => (Vec::new(), "unavailable"),
    };
    let is = |l: &Value, k: &str| l[k].as_bool() == Some(true);
    Ok(Measured {
        tick_ms,
        ticks,
        coordinated_ticks: lines.iter().filter(|l| is(l, "coordinated")).count() as u64,
        cost_matches: lines
            .iter()
            .filter(|l| is(l, "coordinated") && l["cost"] == l["centralized_cost"])
            .count() as u64,
        plan_ticks: lines
            .iter()
            .filter(|l| l["centralized_status"] == "plan")
            .count() as u64,
        goal_reached_at: summary["goal_reached_at"].as_u64(),
        same_plan: summary["fingerprint"].as_str() == Some(sizes.fingerprint.as_str()),
        tick_latency_us_p50: f("tick_latency_us_p50"),
        tick_latency_us_p99: f("tick_latency_us_p99"),
        agent_latency_us_p50: f("latency_us_p50"),
        agent_latency_us_p99: f("latency_us_p99"),
        messages_per_tick: per_tick(f("messages_sent")),
        bytes_per_tick: per_tick(f("bytes_sent")),
        wire,
        dpop_bound_bytes_per_tick: mean(&tables.dpop_bound),
        recomputed_table_bytes_per_tick: Some(mean(&tables.sent)),
        dpop_fixed_width_bytes_per_tick: 9.0 * sizes.edge_instances.iter().sum::<usize>() as f64,
        agent_rss_kib,
        rss_source: rss_source.into(),
        launch_rss_kib: launch_hwm,
        agent_cpu_us_per_tick: cpu.per_tick().0,
        launch_cpu_us_per_tick: cpu.per_tick().1,
        startup_ms: seen
            .ticks
            .values()
            .next()
            .map(|t| t.duration_since(started).as_secs_f64() * 1e3),
        wall_s,
        delayed_messages: counted("injected_delayed").unwrap_or(0),
        // The run's own yardstick, once everything of it has stopped: the host as this
        // run found it. A failed measurement leaves the sweep's in its place.
        rtt_p50_us: super::rtt::measure_paced(&env.exe, super::RUN_PINGS)
            .await
            .ok()
            .filter(|v| !v.is_empty())
            .map(|mut v| super::rtt::pct(&mut v, 50)),
    })
}

/// The parts the launch wrote, by agent index.
fn read_parts(run: &Path, agents: usize) -> Result<Vec<Part>, String> {
    (0..agents)
        .map(|a| {
            Part::read(&run.join("parts").join(format!("{a}.part"))).map_err(|e| e.to_string())
        })
        .collect()
}

/// The tables of every tick of a run, recomputed.
#[derive(Debug, Default)]
pub struct Recomputed {
    /// Per tick: the encoded costs of the tables the parts send, summed over tree edges.
    pub sent: Vec<u64>,
    /// Per tick: the DPOP bound, the same tables with one cost per separator instance.
    pub dpop_bound: Vec<u64>,
    /// The wrapping sum of every sent table's [`wire::table_digest`], to set against the
    /// agents' own.
    pub digest: u64,
}

/// Recompute every tick's tables from `parts` and the states of `world.jsonl`.
pub fn recompute_tables(parts: &[Part], world: &[Value]) -> Result<Recomputed, String> {
    let mut out = Recomputed::default();
    let Some(first) = parts.first() else {
        return Ok(out);
    };
    let d = &first.domain;
    let root = parts
        .iter()
        .position(|p| p.parent.is_none())
        .ok_or("no root part")?;
    let mut evals: Vec<PartEvaluator> = parts.iter().map(PartEvaluator::new).collect();
    for line in world {
        let tick = line["tick"]
            .as_u64()
            .ok_or("world.jsonl: a line without a tick")?;
        let pairs = |k: &str| -> Vec<(String, String)> {
            line[k]
                .as_object()
                .map(|m| {
                    m.iter()
                        .map(|(v, x)| (v.clone(), x.as_str().unwrap_or("").to_string()))
                        .collect()
                })
                .unwrap_or_default()
        };
        let (s, g) = (pairs("state"), pairs("goal"));
        let q = Query::from_names(
            d,
            s.iter().map(|(a, b)| (a.as_str(), b.as_str())),
            g.iter().map(|(a, b)| (a.as_str(), b.as_str())),
        )
        .map_err(|e| format!("world.jsonl tick {tick}: {e}"))?;
        let tables = tables_up(parts, root, &mut evals, &q);
        let (mut sent, mut bound) = (0, 0);
        for (p, t) in tables.iter().enumerate() {
            if parts[p].parent.is_some() {
                sent += wire::costs_len(t);
                bound += wire::costs_len(&parts[p].instance_costs(t));
                let d = wire::table_digest(tick, p as u32, t);
                out.digest = out.digest.wrapping_add(d);
            }
        }
        out.sent.push(sent);
        out.dpop_bound.push(bound);
    }
    Ok(out)
}

/// The progress line of a finished configuration.
pub fn line(r: &Record) -> String {
    let c = &r.config;
    let head = format!("{} {} n={} K={}", c.family, c.label(), c.levels, c.agents);
    match (&r.sizes, &r.run) {
        (Some(s), Some(m)) => format!(
            "{head}: {} nodes, depth {}, compile {:.0} ms; {}/{} ticks coordinated, tick latency \
             p50 {:.0} µs p99 {:.0} µs; {:.0} B/tick ({:.0} B of tables, bound {:.0} B)",
            s.total_nodes,
            s.depth,
            s.compile_ms,
            m.coordinated_ticks,
            m.ticks,
            m.tick_latency_us_p50,
            m.tick_latency_us_p99,
            m.bytes_per_tick,
            m.wire.table_bytes,
            m.dpop_bound_bytes_per_tick
        ),
        _ => format!(
            "{head}: {} ({})",
            r.status,
            r.reason.clone().unwrap_or_default()
        ),
    }
}
