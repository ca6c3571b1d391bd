//! `uplan launch`: a distributed run on one host (SPEC §5).
//!
//! The coordinator compiles the domain into one part per agent, starts an embedded Zenoh
//! router on 127.0.0.1 ([`router`]), starts one `uplan-agent` process per agent
//! ([`supervise`]), waits until every agent's liveliness token is up, and then runs the
//! simulated world ([`world`]) for `--ticks` ticks, writing what happened ([`output`]).
//! The protocol between world and agents is documented in the `uplan_agent` crate.
//!
//! A `.unp` input is a monolithic plan; a distribution needs the agent-aligned partition,
//! so the parts are compiled anew from the domain the file holds, for its levels,
//! semantics and seed. The centralized check uses the whole plan of that same compile.
//!
//! Every exit path — the end of the run, an error, SIGINT, SIGTERM or SIGHUP, a failed
//! write to standard output — stops every agent process that was started; see
//! [`supervise`] for how. A signal or a failed write ends the run in order, its record
//! complete.
//!
//! `--faults` injects failures ([`faults`]; the language is in `uplan_agent::faults`):
//! message faults travel to the agents with their arguments, process faults are carried
//! out here at the start of their tick, and the record shows what they did.
//!
//! Programs outside the run watch it and steer it through the client API ([`client`]):
//! per-tick records, new goals, observed values — JSON by name over the same router.

mod client;
mod faults;
mod output;
mod router;
mod rundir;
mod supervise;
mod world;

pub use output::percentile_rank;
pub use router::declare_tick_publisher;

use crate::input;
use clap::Args;
use faults::{Action, Schedule};
use output::{Outputs, Stats};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use router::{Net, NetConfig};
use rundir::{log_file, part_file, refuse_inputs_among, run_files, PIDS, SUMMARY};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;
use supervise::{Agents, Spawn};
use tokio::sync::{mpsc, watch};
use uplan_agent::faults::Spec;
use uplan_agent::ports::listen_ports;
use uplan_agent::wire::Body;
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::Domain;
use uplan_compiler::dtree::GroupSplit;
use uplan_compiler::names;
use uplan_compiler::query::Query;
use uplan_compiler::{Error, Result};
use world::World;

/// `uplan launch`.
#[derive(Args, Debug)]
pub struct LaunchArgs {
    /// A domain with :agent declarations (.dom), or a compiled plan (.unp) whose domain is
    /// distributed anew.
    pub input: PathBuf,
    /// Levels of the plan (required for a domain).
    #[arg(short = 'n', long = "levels")]
    pub levels: Option<u32>,
    /// forall (default) or sequential.
    #[arg(long, value_name = "forall|sequential")]
    pub semantics: Option<String>,
    /// The initial true state, every variable, as V=C,... (default: random, from --seed);
    /// in a name, `\,` is a comma and `\\` a backslash.
    #[arg(long)]
    pub state: Option<String>,
    /// The goal, any variables, as V=C,... (escaped as --state).
    #[arg(long)]
    pub goal: String,
    /// How many ticks to run; 0 runs until interrupted (SIGINT, SIGTERM, SIGHUP), for a
    /// run that clients steer (docs/python.md).
    #[arg(long, default_value_t = 10)]
    pub ticks: u64,
    /// The tick period in ms: the world waits this long for the decisions of a tick. 2 to
    /// 86400000 (a day): a tick needs room for a deadline of at least 1 ms before its end.
    #[arg(long, default_value_t = 200, value_parser = crate::between::<u64>(2, MAX_TICK_MS))]
    pub tick_ms: u64,
    /// Each agent's deadline for a coordinated decision, in ms after it receives the tick:
    /// 1 to --tick-ms - 1 (default: half the tick period).
    #[arg(long, value_parser = crate::at_least::<u64>(1))]
    pub deadline_ms: Option<u64>,
    /// Seeds the random initial state, the disturbances and the partitioning.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Each tick, each variable takes a random value with this probability.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    pub disturb: f64,
    /// Output directory (default: runs/RUN-ID).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// A JSON5 Zenoh configuration for the router and the agents; mode, listen and connect
    /// endpoints and scouting are set by uplan.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// The router's TCP port on 127.0.0.1 (default, or 0: a free one, chosen below the
    /// ephemeral range as the agents' ports are).
    #[arg(long)]
    pub port: Option<u16>,
    /// How long to wait for every agent to join, in ms (1 to 86400000, a day).
    #[arg(long, default_value_t = 10_000, value_parser = crate::between::<u64>(1, MAX_TICK_MS))]
    pub join_timeout_ms: u64,
    /// Dtrees to try when compiling, 1 to 1000000; the smallest distribution is kept.
    #[arg(long, default_value_t = 4, value_parser = crate::between::<usize>(1, crate::MAX_TRIES))]
    pub tries: usize,
    /// The agent tree's shape: balanced, from a min-cut bisection of the agents (about
    /// log2 K + 1 deep), or flat, one root with every other agent its child (2 deep; each
    /// edge carries all its child shares with the rest). docs/design.md, *Agent tree shape*
    #[arg(long, value_name = "balanced|flat", default_value = "balanced")]
    pub agent_tree: GroupSplit,
    /// Inject faults, e.g. 'drop=0.3', 'delay=20ms:r1>r2@5..9', 'dup=0.1', 'reorder=0.1',
    /// 'kill=r1@3', 'restart=r1@6', 'stop=r2@4..6', 'router-restart@8', several joined
    /// by commas. In an agent's name, a backslash goes before each , = : @ < > and \
    /// ('kill=a\,b@3' kills agent a,b). Random ones are seeded by --seed. See
    /// docs/faults.md.
    #[arg(long, value_name = "SPEC")]
    pub faults: Option<String>,
    /// The Zenoh link lease in ms, for the router and the agents: a hung agent is noticed
    /// (its liveliness token goes) within about this long. Zenoh sends a keep-alive every
    /// quarter lease on an idle link. Default: the --zenoh-config file's, else Zenoh's
    /// own, 10 s, which a starved process on a crowded host does not exceed by accident.
    /// At least 10. `summary.json` says which the run had.
    #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u64).range(MIN_LEASE_MS..))]
    pub lease_ms: Option<u64>,
    /// How tables and choices travel between agents: on direct Zenoh peer links along the
    /// agent tree, one TCP link per hop, or through the router, two (docs/design.md,
    /// *Direct links*).
    #[arg(long, value_enum, default_value_t = Links::Direct)]
    pub links: Links,
}

/// `--links`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Links {
    Router,
    Direct,
}

impl Links {
    /// As written on the command line and in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Links::Router => "router",
            Links::Direct => "direct",
        }
    }
}

/// Each agent's own `uplan-agent` flags for `links`: with direct links, every agent with
/// children listens on a free port of 127.0.0.1 outside the ephemeral range ([`listen_ports`])
/// and every child connects to its parent's.
/// A restarted agent gets the same flags, so its children find it at the same place.
fn agent_links(links: Links, dist: &Distribution) -> Result<Vec<Vec<String>>, String> {
    let parts = &dist.parts;
    if links == Links::Router {
        return Ok(vec![Vec::new(); parts.len()]);
    }
    let parents: Vec<usize> = (0..parts.len())
        .filter(|&i| !parts[i].children.is_empty())
        .collect();
    let mut listen = vec![None; parts.len()];
    for (&i, port) in parents.iter().zip(listen_ports(parents.len())?) {
        listen[i] = Some(format!("tcp/127.0.0.1:{port}"));
    }
    Ok(parts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut own = Vec::new();
            if let Some(l) = &listen[i] {
                own.extend(["--listen".to_string(), l.clone()]);
            }
            if let Some(up) = p.parent.and_then(|up| listen[up].clone()) {
                own.extend(["--parent".to_string(), up]);
            }
            own
        })
        .collect())
}

/// What the Zenoh callbacks hand to the launch loop.
pub enum Event {
    Decision(Vec<u8>),
    Alive(usize, bool),
    Client(client::Request),
}

fn failure(msg: impl Into<String>) -> Error {
    Error::io("launch", std::io::Error::other(msg.into()))
}

/// A run id: unique enough on one host, and valid as a key chunk and a file name.
fn run_id() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let mix = (now.subsec_nanos() as u64) ^ ((std::process::id() as u64) << 20);
    format!("{}-{:06x}", now.as_secs(), mix & 0xff_ffff)
}

/// The distribution to run, from a domain or from the domain inside a `.unp`.
fn distribution(a: &LaunchArgs) -> Result<Distribution> {
    let given = CompileOptions {
        seed: a.seed,
        tries: a.tries,
        ..Default::default()
    };
    let sem = input::semantics(&a.semantics)?;
    let (domain, levels, semantics, mut opts) =
        input::to_distribute(&a.input, a.levels, sem, given, "launch")?;
    opts.dtree.group_split = a.agent_tree;
    Distribution::compile(domain, levels, semantics, &opts)
}

/// The initial state and goal; a missing state is drawn at random from `seed`.
fn query(d: &Domain, state: Option<&str>, goal: &str, seed: u64) -> Result<Query> {
    let random;
    let state = match state {
        Some(s) => s,
        None => {
            let mut rng = StdRng::seed_from_u64(seed);
            random = names::assignments(d.variables.iter().map(|v| {
                let c = &v.values[rng.gen_range(0..v.values.len())];
                (v.name.as_str(), c.as_str())
            }));
            &random
        }
    };
    Query::parse(d, state, goal)
}

/// The longest tick `--tick-ms` may ask for, a day. Well short of what the wire allows
/// for the deadline within it (32 bits of ms, 49 days), which so always fits.
pub const MAX_TICK_MS: u64 = 86_400_000;

/// The shortest link lease a run takes, ms (`--lease-ms`, or its `--zenoh-config` file's).
pub const MIN_LEASE_MS: u64 = 10;

pub fn run(a: LaunchArgs) -> Result<ExitCode> {
    // --tick-ms is 2..=MAX_TICK_MS and --deadline-ms at least 1 (their parsers), so the
    // default deadline, half the tick, always fits: only a given one can be too long.
    let deadline_ms = a.deadline_ms.unwrap_or(a.tick_ms.div_ceil(2));
    if deadline_ms >= a.tick_ms {
        return Err(Error::Invalid(format!(
            "--deadline-ms {deadline_ms} must be less than --tick-ms ({}): between 1 and {}",
            a.tick_ms,
            a.tick_ms - 1
        )));
    }
    if !(0.0..=1.0).contains(&a.disturb) {
        return Err(Error::Invalid(
            "--disturb must be a probability in [0, 1]".into(),
        ));
    }
    // The run's record must not land on an input: what it always writes is checked before
    // any work; each agent's part and log, and an earlier run's record there, once the
    // agents are known, before anything is written or removed ([`rundir::prepare`]).
    // (Without --out the directory is new, named by the run id.)
    if let Some(out) = &a.out {
        refuse_inputs_among(&a, &run_files(out, &[]))?;
    }
    // Found before anything is started: a Zenoh configuration that cannot be read is an
    // environment problem (exit status 1, as for any input file), a bad one invalid input.
    if let Some(p) = &a.zenoh_config {
        let shown = uplan_compiler::error::path(p);
        std::fs::read(p).map_err(|e| Error::io(&shown, e))?;
    }
    // What the router is made with (the option, the file's, or Zenoh's default), from the
    // router's own configuration, which refuses a bad file: known now, for summary.json,
    // so that a file changed or gone during the run cannot fail its end.
    let lease_ms =
        router::lease_ms(a.zenoh_config.as_deref(), a.lease_ms).map_err(Error::Invalid)?;
    // The file's lease is held to --lease-ms's floor (which clap holds the option to):
    // below it the agents' links expire between keep-alives and they join and leave all
    // run long.
    if let (Some(p), true) = (&a.zenoh_config, lease_ms < MIN_LEASE_MS) {
        return Err(Error::Invalid(format!(
            "{}: transport/link/tx/lease is {lease_ms} ms; a run's lease is at least \
             {MIN_LEASE_MS} ms (as --lease-ms)",
            uplan_compiler::error::path(p)
        )));
    }
    if let Some(dir) = &a.out {
        crate::sink::refuse_non_directories("--out", dir, &rundir::SUBDIRECTORIES)?;
    }
    let dist = distribution(&a)?;
    let schedule = fault_schedule(&a, &dist)?;
    let q = query(&dist.plan.domain, a.state.as_deref(), &a.goal, a.seed)?;
    let run = run_id();
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&run));
    let agents: Vec<usize> = dist.parts.iter().map(|p| p.agent).collect();
    rundir::prepare(&a, &dir, &agents)?;
    let mut part_files = Vec::new();
    for p in &dist.parts {
        let f = part_file(&dir, p.agent);
        p.write(&f)?;
        part_files.push(f);
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| failure(format!("cannot start the runtime: {e}")))?;
    let ctx = Ctx {
        a: &a,
        dist: &dist,
        run,
        dir,
        part_files,
        deadline_ms,
        lease_ms,
        schedule,
    };
    rt.block_on(ctx.launch(q)).map_err(failure)
}

/// The `--faults` spec, checked against the distribution: invalid input (exit 2) before
/// anything is started.
fn fault_schedule(a: &LaunchArgs, dist: &Distribution) -> Result<Schedule> {
    let text = a.faults.as_deref().unwrap_or("");
    let names = &dist.plan.domain.agents;
    let parents: Vec<Option<usize>> = dist.parts.iter().map(|p| p.parent).collect();
    let spec = Spec::parse(text)
        .and_then(|s| s.resolve(names))
        .and_then(|s| s.check_links(&parents, names).map(|()| s))
        // A run of --ticks 0 goes on until interrupted: any tick may come.
        .and_then(|s| match a.ticks {
            0 => Ok(s),
            t => s.check_ticks(t).map(|()| s),
        })
        .map_err(|e| Error::Invalid(e.to_string()))?;
    Ok(Schedule { spec })
}

struct Ctx<'a> {
    a: &'a LaunchArgs,
    dist: &'a Distribution,
    run: String,
    dir: PathBuf,
    part_files: Vec<PathBuf>,
    deadline_ms: u64,
    lease_ms: u64,
    schedule: Schedule,
}

/// How waiting for the agents ended, when it did not fail.
enum Joined {
    All,
    Interrupted(i32),
}

impl Ctx<'_> {
    async fn launch(&self, q: Query) -> std::result::Result<ExitCode, String> {
        let (a, dist, run) = (self.a, self.dist, self.run.as_str());
        let n = dist.parts.len();
        // Signals first: from here on, SIGINT, SIGTERM and SIGHUP (the terminal that started
        // a `--ticks 0` run closed) end the run in order.
        let (sd_tx, mut shutdown) = watch::channel(None::<i32>);
        let mut sigint = signal(tokio::signal::unix::SignalKind::interrupt())?;
        let mut sigterm = signal(tokio::signal::unix::SignalKind::terminate())?;
        let mut sighup = signal(tokio::signal::unix::SignalKind::hangup())?;
        tokio::spawn(async move {
            let code = tokio::select! {
                _ = sigint.recv() => 130,
                _ = sigterm.recv() => 143,
                _ = sighup.recv() => 129,
            };
            let _ = sd_tx.send(Some(code));
        });

        let (tx, mut events) = mpsc::unbounded_channel::<Event>();
        let info = client::info(dist, run, a.ticks, a.tick_ms);
        let net_config = NetConfig {
            base: a.zenoh_config.as_deref(),
            // 0 is what a bind takes for "any port", so it asks for the default's free
            // one: a router told to listen on port 0 has no port its agents could know.
            port: a.port.filter(|&p| p != 0),
            lease_ms: a.lease_ms,
            run,
            info: &info,
        };
        let mut net = Net::open(&net_config, &tx).await?;
        let tick_pub = net.tick_pub.take().expect("a fresh net");
        let client_pub = net.client_pub.take().expect("a fresh net");
        let endpoint = net.router.endpoint.clone();

        let mut agents = Agents::new();
        let bin = supervise::agent_binary();
        let mut args = vec![
            "--run".to_string(),
            run.to_string(),
            "--fingerprint".into(),
            dist.fingerprint(),
            "--connect".into(),
            endpoint.clone(),
            "--world-timeout-ms".into(),
            a.join_timeout_ms.to_string(),
            "--tick-ms".into(),
            a.tick_ms.to_string(),
        ];
        if let Some(l) = a.lease_ms {
            args.extend(["--lease-ms".into(), l.to_string()]);
        }
        if let Some(c) = &a.zenoh_config {
            args.push("--zenoh-config".into());
            args.push(c.display().to_string());
        }
        // Only message faults matter to the agents, but the whole spec is passed: it is
        // what the user wrote, and each agent resolves it against the same domain.
        if let Some(f) = a
            .faults
            .as_deref()
            .filter(|_| !self.schedule.spec.messages.is_empty())
        {
            args.extend([
                "--faults".into(),
                f.to_string(),
                "--seed".into(),
                a.seed.to_string(),
            ]);
        }
        let links = agent_links(a.links, dist)?;
        for ((p, f), own) in dist.parts.iter().zip(&self.part_files).zip(&links) {
            let log = log_file(&self.dir, p.agent);
            agents.spawn(
                &bin,
                Spawn {
                    name: &p.name,
                    part: f,
                    log: &log,
                },
                &[args.as_slice(), own].concat(),
            )?;
        }
        self.write_pids(&agents)?;
        // A standard output that fails ends the run as an interrupt does: in order, with
        // its record whole; the exit status is then 1, as for any failed write.
        let mut stdout_error = output::say(&self.header(&endpoint)).err();
        // What clients sent while the agents were joining: refused, and the refused puts
        // listed in the first record.
        let mut inbox = client::Inbox::default();
        let joined = match stdout_error {
            None => {
                self.wait_joined(&mut agents, &mut events, &mut shutdown, &mut inbox)
                    .await?
            }
            // No tick will run: the orderly end below stops the agents, joined or not.
            Some(_) => Joined::All,
        };
        let mut world = World::new(
            dist,
            run,
            q,
            a.ticks,
            a.tick_ms,
            self.deadline_ms,
            a.disturb,
            a.seed,
            tick_pub,
            client_pub,
            inbox,
        );
        let mut out = Outputs::create(&self.dir)?;
        let mut stats = Stats::default();
        let mut interrupted = match joined {
            Joined::All => None,
            Joined::Interrupted(c) => Some(c),
        };
        // A tick that the record cannot take (a full disk) ends the run as an interrupt
        // does, with the record whole up to the tick before.
        let mut record_error: Option<String> = None;
        let mut t = 0;
        while interrupted.is_none()
            && stdout_error.is_none()
            && record_error.is_none()
            && (a.ticks == 0 || t < a.ticks)
        {
            // The signal may have been seen inside the last tick, so look at the value,
            // not only for a change.
            interrupted = *shutdown.borrow();
            if interrupted.is_some() {
                break;
            }
            net = self
                .inject(t, net, &net_config, &tx, &mut world, &mut agents)
                .await?;
            match world
                .tick(t, &mut events, &mut shutdown, &mut agents)
                .await?
            {
                Some(report) => match out.tick(&world, &report, &mut stats) {
                    Ok((record, line)) => {
                        world.inbox.tick_recorded();
                        stdout_error = output::say(&line).err();
                        world.publish_record(record).await;
                    }
                    Err(e) => record_error = Some(e),
                },
                None => interrupted = *shutdown.borrow(),
            }
            t += 1;
        }
        if interrupted.is_none() {
            interrupted = *shutdown.borrow();
        }
        // The orderly end: Stop, then give the agents a moment before killing them. Their
        // peak memory is read first, while every one still runs.
        let peak: Map<String, Value> = agents
            .peak_rss()
            .into_iter()
            .map(|(n, k)| (n, json!(k)))
            .collect();
        world.publish(t, Body::Stop).await;
        agents.stop(Duration::from_secs(1)).await;
        // No tick will run: the clients' changes are no longer taken, and those already on
        // their way are refused, each with its answer (or, for a put, in the summary).
        // Then the clients are told the run has ended, after its last record.
        let last = stats.ticks.checked_sub(1);
        let cut = interrupted.is_some() || stdout_error.is_some() || record_error.is_some();
        net.undeclare_changes();
        world.refuse_late_changes(last, &mut events);
        net.publish_end(
            json!({"run": run, "ticks": stats.ticks, "last_tick": last, "interrupted": cut}),
        )
        .await;

        let mut extra = Map::new();
        extra.insert("run".into(), json!(run));
        extra.insert("fingerprint".into(), json!(dist.fingerprint()));
        extra.insert("agents".into(), json!(dist.plan.domain.agents));
        extra.insert("root".into(), json!(dist.parts[dist.root].name));
        extra.insert("agent_tree".into(), json!(a.agent_tree.name()));
        extra.insert("depth".into(), json!(dist.depth()));
        extra.insert("levels".into(), json!(dist.plan.levels()));
        extra.insert("semantics".into(), json!(dist.plan.semantics().name()));
        extra.insert("tick_ms".into(), json!(a.tick_ms));
        extra.insert("deadline_ms".into(), json!(self.deadline_ms));
        extra.insert("disturb".into(), json!(a.disturb));
        extra.insert("router".into(), json!(endpoint));
        extra.insert("links".into(), json!(a.links.name()));
        // Cut short, by a signal or by a failed write to standard output or to the
        // record (which say).
        extra.insert("interrupted".into(), json!(cut));
        extra.insert("stdout_error".into(), json!(stdout_error));
        extra.insert("record_error".into(), json!(record_error));
        extra.insert("faults".into(), json!(a.faults.as_deref().unwrap_or("")));
        extra.insert("seed".into(), json!(a.seed));
        extra.insert("lease_ms".into(), json!(self.lease_ms));
        extra.insert("agent_peak_rss_kib".into(), Value::Object(peak));
        let recovery = faults::recovery(&self.schedule, &stats.coordinated_ticks);
        let summary = stats.summary(&world, &recovery, extra);
        let written = write_json(&self.dir.join(SUMMARY), &summary);
        // What ended the run early, if a write did: the error, and when it came.
        let stopped = match stats.ticks {
            0 => "stopped the run before its first tick".to_string(),
            t => format!(
                "stopped the run after {}",
                crate::output::counted(t, "tick")
            ),
        };
        let record_in = format!(
            ", its record is in {}",
            uplan_compiler::error::path(&self.dir)
        );
        let failed = match (record_error, written, stdout_error) {
            (Some(e), Ok(()), _) => Some(format!("{e}; {stopped}{record_in}")),
            (Some(e), Err(s), _) => Some(format!("{e}; {stopped} (and {s}){record_in}")),
            (None, Err(s), _) => Some(s),
            (None, Ok(()), Some(e)) => Some(format!("{e}; {stopped}{record_in}")),
            (None, Ok(()), None) => output::say(&output::final_line(&summary, n, &self.dir))
                .err()
                .map(|e| format!("{e}; at the end of the run{record_in}")),
        };
        drop(world);
        net.close().await;
        if let Some(e) = failed {
            return Err(e);
        }
        Ok(match interrupted {
            Some(code) => ExitCode::from(code as u8),
            None => ExitCode::SUCCESS,
        })
    }

    /// `agents.json`: the pid of every agent's current process.
    fn write_pids(&self, agents: &Agents) -> std::result::Result<(), String> {
        let pids: Map<String, Value> = agents
            .pids()
            .into_iter()
            .map(|(n, p)| (n, Value::from(p)))
            .collect();
        write_json(&self.dir.join(PIDS), &Value::Object(pids))
    }

    /// Carry out the process faults of tick `t`, before it is published.
    async fn inject(
        &self,
        t: u64,
        mut net: Net,
        config: &NetConfig<'_>,
        tx: &mpsc::UnboundedSender<Event>,
        world: &mut World<'_>,
        agents: &mut Agents,
    ) -> std::result::Result<Net, String> {
        for action in self.schedule.actions(t) {
            // Named as `--faults` names them.
            let name = |i: usize| uplan_agent::faults::show(&self.dist.parts[i].name);
            let what = match action {
                Action::Kill(i) => {
                    agents.kill(i);
                    world.killed(i);
                    format!("killed agent '{}'", name(i))
                }
                Action::Restart(i) => {
                    let pid = agents.restart(i, &format!("restarted at tick {t}"))?;
                    world.restarted(i, t);
                    self.write_pids(agents)?;
                    format!("restarted agent '{}' (pid {pid})", name(i))
                }
                Action::Stop(i) => {
                    agents.pause(i, true);
                    world.stopped(i);
                    format!("stopped agent '{}' (SIGSTOP)", name(i))
                }
                Action::Cont(i) => {
                    agents.pause(i, false);
                    world.resumed(i, t);
                    format!("continued agent '{}' (SIGCONT)", name(i))
                }
                Action::RouterRestart => {
                    net = net.restart(config, tx).await?;
                    world.tick_pub = net.tick_pub.take().expect("a fresh net");
                    world.client_pub = net.client_pub.take().expect("a fresh net");
                    world.router_restarted(t);
                    "restarted the Zenoh router".to_string()
                }
            };
            crate::sink::eprintln(format_args!("uplan: launch: fault at tick {t}: {what}"));
        }
        Ok(net)
    }

    /// Wait until every agent's liveliness token is up. An agent that exits first, or is
    /// not up in time, ends the run (the caller's [`Agents`] guard kills the rest).
    async fn wait_joined(
        &self,
        agents: &mut Agents,
        events: &mut mpsc::UnboundedReceiver<Event>,
        shutdown: &mut watch::Receiver<Option<i32>>,
        inbox: &mut client::Inbox,
    ) -> std::result::Result<Joined, String> {
        let n = self.dist.parts.len();
        let mut joined = vec![false; n];
        let until = tokio::time::Instant::now() + Duration::from_millis(self.a.join_timeout_ms);
        let mut poll = tokio::time::interval(Duration::from_millis(20));
        while joined.iter().any(|j| !j) {
            tokio::select! {
                ev = events.recv() => match ev {
                    Some(Event::Alive(i, up)) if i < n => joined[i] = up,
                    // Nothing to apply a change to yet; say so rather than keep it.
                    Some(Event::Client(r)) => {
                        let e = format!(
                            "{}: the run has not started: the agents are still joining; try again",
                            r.kind.key()
                        );
                        inbox.answer(r, Err(e));
                    }
                    Some(_) => {}
                    None => return Err("the event channel closed".into()),
                },
                _ = poll.tick() => {
                    if let Some((i, name, st)) = agents.newly_exited().into_iter().next() {
                        return Err(format!(
                            "agent '{}' exited ({st}) before joining the run: {}",
                            uplan_agent::faults::show(&name),
                            agents.last_words(i)
                        ));
                    }
                }
                _ = tokio::time::sleep_until(until) => {
                    let missing: Vec<usize> = (0..n).filter(|&i| !joined[i]).collect();
                    let names: Vec<String> = missing.iter().map(|&i| format!("'{}'", uplan_agent::faults::show(&self.dist.parts[i].name))).collect();
                    return Err(format!(
                        "{} {} did not join within {} ms (log: {})",
                        if names.len() == 1 { "agent" } else { "agents" },
                        names.join(", "),
                        self.a.join_timeout_ms,
                        uplan_compiler::error::path(agents.log(missing[0]))
                    ));
                }
                _ = shutdown.changed() => {
                    return Ok(Joined::Interrupted(shutdown.borrow().unwrap_or(130)));
                }
            }
        }
        Ok(Joined::All)
    }

    fn header(&self, endpoint: &str) -> String {
        // Names as `--faults` writes them, so that `,` and `<` in one read unambiguously.
        let name = |i: usize| uplan_agent::faults::show(&self.dist.parts[i].name);
        let tree: Vec<String> = (0..self.dist.parts.len())
            .map(|i| match self.dist.parts[i].parent {
                None => format!("{} (root)", name(i)),
                Some(up) => format!("{} < {}", name(i), name(up)),
            })
            .collect();
        format!(
            "run {}: {} [{}], {}, goal {}, router {endpoint}, output {}",
            self.run,
            crate::output::counted(self.dist.parts.len() as u64, "agent"),
            tree.join(", "),
            crate::output::counted(self.dist.plan.levels(), "level"),
            self.a.goal,
            uplan_compiler::error::path(&self.dir)
        )
    }
}

/// `summary.json`, `agents.json`: written whole ([`crate::sink::write`]), so that a reader
/// (a test killing agents by their pids, say) never sees half of one.
fn write_json(path: &Path, v: &Value) -> std::result::Result<(), String> {
    let text = serde_json::to_string_pretty(v).expect("JSON of plain values");
    crate::sink::write(path, (text + "\n").as_bytes()).map_err(|e| e.to_string())
}

fn signal(
    kind: tokio::signal::unix::SignalKind,
) -> std::result::Result<tokio::signal::unix::Signal, String> {
    tokio::signal::unix::signal(kind).map_err(|e| format!("signal handler: {e}"))
}
