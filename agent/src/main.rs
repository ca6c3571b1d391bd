//! `uplan-agent`: one agent of a distributed run. `uplan launch` starts one per agent; it
//! can also be started by hand against a running coordinator.

use clap::Parser;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use uplan_agent::endpoints::endpoint;
use uplan_agent::run::{run, Links, Options};

#[derive(Parser)]
#[command(
    name = "uplan-agent",
    version,
    about = "One agent of a distributed uplan run: evaluates its part of the plan with the \
             other agents over Zenoh and executes its own operators"
)]
struct Cli {
    /// The agent's part of the distributed plan (written by `uplan launch`).
    #[arg(long)]
    part: PathBuf,
    /// The run id: only messages of this run are accepted.
    #[arg(long)]
    run: String,
    /// Refuse a part that is not of this plan fingerprint.
    #[arg(long)]
    fingerprint: Option<String>,
    /// Zenoh endpoint of the router, tcp/HOST:PORT (repeatable).
    #[arg(long, default_value = "tcp/127.0.0.1:7447", value_parser = endpoint)]
    connect: Vec<String>,
    /// Be a Zenoh peer with direct links on the agent tree, listening here for this
    /// agent's children (as `uplan launch` starts agents unless told `--links router`);
    /// tcp/HOST:PORT.
    #[arg(long, value_name = "ENDPOINT", value_parser = endpoint)]
    listen: Option<String>,
    /// Be a Zenoh peer with a direct link to the parent agent listening here;
    /// tcp/HOST:PORT.
    #[arg(long, value_name = "ENDPOINT", value_parser = endpoint)]
    parent: Option<String>,
    /// A JSON5 Zenoh configuration to start from (mode and connect are set from the flags).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Leave when standard input reaches its end (used by `uplan launch`).
    #[arg(long)]
    exit_on_stdin_eof: bool,
    /// Leave if the coordinator is not seen within this many milliseconds, or is gone
    /// for that long.
    #[arg(long, default_value_t = 10_000)]
    world_timeout_ms: u64,
    /// Inject these message faults into what this agent sends (the `uplan launch
    /// --faults` language, names escaped as there; process faults in it are the
    /// coordinator's and ignored here).
    #[arg(long, value_name = "SPEC")]
    faults: Option<String>,
    /// Seeds the fault stream (mixed with the agent's index).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The Zenoh link lease in ms: how long a hung agent goes unnoticed (Zenoh's default
    /// is 10 s).
    #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u64).range(10..))]
    lease_ms: Option<u64>,
    /// The world's tick period in ms; ticks numbered implausibly far ahead are refused.
    #[arg(long, value_name = "MS")]
    tick_ms: Option<u64>,
}

fn main() -> ExitCode {
    uplan_agent::run::default_zenoh_runtime();
    let cli = Cli::parse();
    let direct = cli.listen.is_some() || cli.parent.is_some();
    // A peer opened without a scouting delay (direct links, see `agent_config`) always
    // has Zenoh warn that the delay elapsed first; the agent waits for its links itself.
    let filter = if direct {
        "info,zenoh=warn,zenoh::net::runtime::orchestrator=error"
    } else {
        "info,zenoh=warn"
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(filter)),
        )
        .with_writer(std::io::stderr)
        // A log line that cannot be written (a full disk under the run's logs) is lost,
        // and the agent plans on: tracing-subscriber would say so with `eprintln!`, which
        // panics when standard error fails, and the agent would leave the run.
        .log_internal_errors(false)
        // Under `uplan launch` standard error is a log file: no colour codes there.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let opts = Options {
        part: cli.part,
        run: cli.run,
        fingerprint: cli.fingerprint,
        connect: cli.connect,
        links: if direct {
            Links::Direct {
                listen: cli.listen,
                parent: cli.parent,
            }
        } else {
            Links::Router
        },
        zenoh_config: cli.zenoh_config,
        exit_on_stdin_eof: cli.exit_on_stdin_eof,
        world_timeout: Duration::from_millis(cli.world_timeout_ms),
        faults: cli.faults,
        seed: cli.seed,
        lease_ms: cli.lease_ms,
        tick_ms: cli.tick_ms,
    };
    // Zenoh runs its own runtimes; two workers keep ours from starving on a busy host.
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            let _ = writeln!(
                std::io::stderr(),
                "uplan-agent: cannot start the runtime: {e}"
            );
            return ExitCode::from(1);
        }
    };
    match rt.block_on(run(opts)) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            let _ = writeln!(
                std::io::stderr(),
                "uplan-agent: {}",
                uplan_agent::without_source_locations(&e)
            );
            ExitCode::from(1)
        }
    }
}
