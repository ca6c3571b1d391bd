//! The Zenoh round-trip time between two processes on this host: the yardstick of
//! `bench scaling`'s latencies.
//!
//! The benchmark opens a Zenoh router in-process on 127.0.0.1 (configured as `uplan
//! launch`'s embedded router: multicast scouting off, no scouting delay) and starts
//! `uplan bench rtt-echo --connect ENDPOINT`, a client that republishes every ping as a
//! pong. Pings go one at a time, on a publisher of the world's ticks
//! ([`crate::launch::declare_tick_publisher`]: express, blocking congestion control,
//! interactive-high priority), and the echo answers as an agent
//! does: from the callback that received the ping, on a publisher of the agents' QoS
//! (`uplan_agent::outbox::declare_publisher`: the same but not express); each round trip
//! is timed.
//!
//! Pings go back to back (the hot path) and paced [`GAP`] apart, as ticks meet the
//! processes: idle. The paced direct p50 is the yardstick of the latency bound.
//!
//! Two paths are timed: *direct* — the router's own session to the echo client and back,
//! one TCP link each way, like the world's tick to an agent — and *via the router* — a
//! second client session to the echo client through the router, two links each way, the
//! path of a table from one agent to another with `--links router`. With direct links (the
//! default) a table takes one link, like the first path.

use serde::{Deserialize, Serialize};
use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use uplan_compiler::{Error, Result};
use zenoh::Wait;

const PING: &str = "uplan-rtt/ping";
const PONG: &str = "uplan-rtt/pong";

/// `uplan bench rtt-echo` (hidden): answer every ping with a pong until standard input
/// closes.
#[derive(clap::Args, Debug, Clone)]
pub struct RttEchoArgs {
    /// The router's endpoint, e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_parser = uplan_agent::endpoints::endpoint)]
    pub connect: String,
}

/// Round-trip times, µs.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Rtt {
    /// Round trips timed per path and pacing, in each of the two measurements.
    pub pings: usize,
    /// The gap between paced pings, ms.
    pub gap_ms: u64,
    /// The yardstick: paced, direct (router session ↔ client process).
    pub p50_us: f64,
    pub p99_us: f64,
    /// Paced, via the router (client ↔ router ↔ client process).
    pub via_router_p50_us: f64,
    pub via_router_p99_us: f64,
    /// Back to back (each ping as soon as the last pong is in): the hot path.
    pub hot_p50_us: f64,
    pub hot_via_router_p50_us: f64,
    /// The paced direct p50 before and after the runs.
    pub before_p50_us: f64,
    pub after_p50_us: f64,
}

impl Rtt {
    /// Both measurements together: the percentiles of all samples.
    pub fn pooled(a: Samples, b: Samples) -> Rtt {
        let all = |f: fn(&Samples) -> &Vec<f64>| [f(&a).clone(), f(&b).clone()].concat();
        Rtt {
            pings: a.paced_direct.len(),
            gap_ms: GAP.as_millis() as u64,
            p50_us: pct(&mut all(|s| &s.paced_direct), 50),
            p99_us: pct(&mut all(|s| &s.paced_direct), 99),
            via_router_p50_us: pct(&mut all(|s| &s.paced_via), 50),
            via_router_p99_us: pct(&mut all(|s| &s.paced_via), 99),
            hot_p50_us: pct(&mut all(|s| &s.hot_direct), 50),
            hot_via_router_p50_us: pct(&mut all(|s| &s.hot_via), 50),
            before_p50_us: pct(&mut a.paced_direct.clone(), 50),
            after_p50_us: pct(&mut b.paced_direct.clone(), 50),
        }
    }
}

/// The gap between paced pings. Ticks are at least 200 ms apart and every process of a
/// run sleeps in between, so a tick's first messages meet idle processes; pings this far
/// apart do too (back-to-back pings measured about 100 µs here, pings 20 ms or more apart
/// about 250 µs, and longer gaps changed little).
pub const GAP: Duration = Duration::from_millis(20);

/// Raw round trips of one measurement, µs.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    pub hot_direct: Vec<f64>,
    pub hot_via: Vec<f64>,
    pub paced_direct: Vec<f64>,
    pub paced_via: Vec<f64>,
}

/// The nearest-rank `p`th percentile (0 for no samples), ranked as summary.json's are.
pub fn pct(v: &mut [f64], p: u32) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[crate::launch::percentile_rank(v.len(), p) - 1]
}

fn zerr(what: &str) -> impl Fn(zenoh::Error) -> Error + '_ {
    move |e| Error::io("zenoh", std::io::Error::other(format!("{what}: {e}")))
}

/// The echo process.
pub fn rtt_echo(a: &RttEchoArgs) -> Result<ExitCode> {
    // Zenoh needs the multi-thread scheduler; one worker is enough for an echo.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| Error::io("tokio runtime", e))?;
    rt.block_on(async {
        let config = client_config(&a.connect)?;
        let session = zenoh::open(config).await.map_err(zerr("open"))?;
        let pong = uplan_agent::outbox::declare_publisher(&session, PONG.to_string())
            .await
            .map_err(zerr("publisher"))?;
        let sub = session
            .declare_subscriber(PING)
            .callback(move |s| {
                let _ = pong.put(s.payload().clone()).wait();
            })
            .await
            .map_err(zerr("subscriber"))?;
        // Until standard input closes.
        tokio::task::spawn_blocking(|| {
            let mut sink = Vec::new();
            let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut sink);
        })
        .await
        .map_err(|e| Error::io("stdin", std::io::Error::other(e.to_string())))?;
        drop(sub);
        let _ = tokio::time::timeout(Duration::from_millis(500), session.close()).await;
        Ok(ExitCode::SUCCESS)
    })
}

/// A client of the router at `endpoint`, configured as the agents are: no multicast
/// scouting (one host, nothing to discover).
pub fn client_config(endpoint: &str) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"client\"".to_string()),
        ("connect/endpoints", format!("[{endpoint:?}]")),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        c.insert_json5(k, &v).map_err(|e| {
            Error::Invalid(format!(
                "Zenoh configuration {k}: {}",
                uplan_agent::zenoh_config_error(&e.to_string())
            ))
        })?;
    }
    Ok(c)
}

/// Open a router on a free port of 127.0.0.1, as `uplan launch` does.
async fn router() -> Result<(zenoh::Session, String)> {
    let mut last = String::new();
    for _ in 0..3 {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .map_err(|e| Error::io("127.0.0.1", e))?;
        let mut c = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"router\"".to_string()),
            ("listen/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
            ("scouting/multicast/enabled", "false".to_string()),
            ("scouting/delay", "0".to_string()),
        ] {
            c.insert_json5(k, &v)
                .map_err(|e| Error::Invalid(format!("Zenoh configuration {k}: {e}")))?;
        }
        match zenoh::open(c).await {
            Ok(s) => return Ok((s, format!("tcp/127.0.0.1:{port}"))),
            Err(e) => last = e.to_string(),
        }
    }
    Err(Error::io(
        "zenoh",
        std::io::Error::other(format!("cannot open a router: {last}")),
    ))
}

/// Ping `pings` times from `session` (after a warm-up), one at a time.
async fn ping_pong(session: &zenoh::Session, pings: usize, gap: Duration) -> Result<Vec<f64>> {
    let (tx, mut rx) = mpsc::unbounded_channel::<u64>();
    let _sub = session
        .declare_subscriber(PONG)
        .callback(move |s| {
            let b = s.payload().to_bytes();
            if b.len() == 8 {
                let _ = tx.send(u64::from_le_bytes(b[..8].try_into().unwrap()));
            }
        })
        .await
        .map_err(zerr("subscriber"))?;
    let ping = crate::launch::declare_tick_publisher(session, PING.to_string())
        .await
        .map_err(zerr("publisher"))?;
    // Until the echo answers (its subscription has to reach this session first).
    let until = Instant::now() + Duration::from_secs(20);
    let mut seq = 0u64;
    'up: loop {
        if Instant::now() > until {
            return Err(Error::io(
                "zenoh",
                std::io::Error::other("the echo process did not answer within 20 s"),
            ));
        }
        seq += 1;
        ping.put(seq.to_le_bytes().to_vec())
            .await
            .map_err(zerr("put"))?;
        let wait = tokio::time::sleep(Duration::from_millis(50));
        tokio::pin!(wait);
        loop {
            tokio::select! {
                got = rx.recv() => if got == Some(seq) { break 'up },
                _ = &mut wait => break,
            }
        }
    }
    let mut out = Vec::with_capacity(pings);
    for i in 0..pings + pings / 5 {
        if !gap.is_zero() {
            tokio::time::sleep(gap).await;
        }
        seq += 1;
        let t = Instant::now();
        ping.put(seq.to_le_bytes().to_vec())
            .await
            .map_err(zerr("put"))?;
        let answered = tokio::time::timeout(Duration::from_secs(1), async {
            while let Some(s) = rx.recv().await {
                if s == seq {
                    return true;
                }
            }
            false
        })
        .await
        .unwrap_or(false);
        // The first fifth warms up; a lost ping is not a round trip.
        if answered && i >= pings / 5 {
            out.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    Ok(out)
}

/// Measure both paths, back to back and paced, with a fresh router and echo process.
pub async fn measure(exe: &Path, pings: usize) -> Result<Samples> {
    with_echo(exe, |router, endpoint| async move {
        let hot_direct = ping_pong(&router, pings, Duration::ZERO).await?;
        let paced_direct = ping_pong(&router, pings, GAP).await?;
        let config = client_config(&endpoint)?;
        let client = zenoh::open(config).await.map_err(zerr("open"))?;
        let hot_via = ping_pong(&client, pings, Duration::ZERO).await;
        let paced_via = ping_pong(&client, pings, GAP).await;
        let _ = tokio::time::timeout(Duration::from_millis(500), client.close()).await;
        Ok(Samples {
            hot_direct,
            hot_via: hot_via?,
            paced_direct,
            paced_via: paced_via?,
        })
    })
    .await
}

/// The yardstick alone — paced, direct — with a fresh router and echo process: what
/// `bench scaling` measures right after each run's ticks, so that a run's bound is set
/// by the host as that run found it.
pub async fn measure_paced(exe: &Path, pings: usize) -> Result<Vec<f64>> {
    with_echo(exe, |router, _| async move {
        ping_pong(&router, pings, GAP).await
    })
    .await
}

/// Open a router, start the echo process connected to it, run `f` with the router's
/// session and endpoint, then stop the echo (by closing its standard input; killed if it
/// does not leave within 2 s) and close the router, whatever `f` returned.
async fn with_echo<T, F, Fut>(exe: &Path, f: F) -> Result<T>
where
    F: FnOnce(zenoh::Session, String) -> Fut,
    Fut: std::future::Future<Output = Result<T>>,
{
    let (router, endpoint) = router().await?;
    let mut echo = Command::new(exe);
    // The echo stands for an agent, so it runs Zenoh's pools as an agent does.
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        echo.env("ZENOH_RUNTIME", uplan_agent::run::ZENOH_RUNTIME);
    }
    let mut echo = echo
        .args(["bench", "rtt-echo", "--connect", &endpoint])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| Error::io(exe.display().to_string(), e))?;
    let result = f(router.clone(), endpoint).await;
    drop(echo.stdin.take());
    let until = Instant::now() + Duration::from_secs(2);
    while echo.try_wait().ok().flatten().is_none() && Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    if echo.try_wait().ok().flatten().is_none() {
        let _ = echo.kill();
    }
    let _ = echo.wait();
    let _ = tokio::time::timeout(Duration::from_millis(500), router.close()).await;
    result
}

#[cfg(test)]
mod tests {
    use super::{pct, RttEchoArgs};

    /// A bad `--connect` is a usage error that names the option and the value, not
    /// Zenoh's debug dump of its configuration error.
    #[test]
    fn the_echo_refuses_a_bad_endpoint_by_name() {
        use clap::Parser;
        #[derive(Parser, Debug)]
        struct Cli {
            #[command(flatten)]
            args: RttEchoArgs,
        }
        let e = Cli::try_parse_from(["rtt-echo", "--connect", "bogus"]).unwrap_err();
        assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation);
        let e = e.to_string();
        assert!(
            e.contains("'bogus' for '--connect <CONNECT>'") && e.contains("tcp/HOST:PORT"),
            "{e}"
        );
        assert!(!e.contains("Json5Err"), "{e}");
        let a = Cli::try_parse_from(["rtt-echo", "--connect", "tcp/127.0.0.1:7447"]).unwrap();
        assert_eq!(a.args.connect, "tcp/127.0.0.1:7447");
    }

    #[test]
    fn nearest_rank() {
        assert_eq!(pct(&mut [], 50), 0.0);
        assert_eq!(pct(&mut [3.0, 1.0, 2.0], 50), 2.0);
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(pct(&mut v, 99), 99.0);
    }
}
