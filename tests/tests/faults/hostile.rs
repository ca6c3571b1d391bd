//! A foreign Zenoh client on the protocol keys of a live run: garbage, envelopes of
//! another run or plan, stale and far-future ticks, a replayed Stop, oversized messages and
//! tables, and a flood. Everything is dropped and counted, each kind is logged once per
//! agent, and the agents keep deciding on time — coordinated, at the cost the centralized
//! evaluation gives.
//!
//! The client knows the run id and the plan's fingerprint (an eavesdropper on an open
//! router would), so its well-tagged messages reach the agents' state machines. What it
//! does not send is a well-formed message for the current tick: that is indistinguishable
//! from an honest one without authentication, which is what `access` is for.

use crate::scenarios::{check, Dom, TICK_MS};
use crate::serial;
use serde_json::Value;
use std::time::{Duration, Instant};
use uplan_agent::keys;
use uplan_agent::wire::{encode, Body, Envelope, Peer, Tag, MAX_MESSAGE, PROTOCOL};
use uplan_compiler::distribute::Part;
use uplan_tests::domain;
use uplan_tests::invariants::Expect;
use uplan_tests::launch::Launch;
use zenoh::qos::CongestionControl;

/// A port for `uplan launch --port`, free until the launch binds it (below the ephemeral
/// range, so no outgoing connection of a test running beside takes it).
pub fn free_port() -> u16 {
    uplan_agent::ports::listen_ports(1).expect("a free port")[0]
}

/// A Zenoh client of the router at `port`, with `extra` JSON5 settings.
pub async fn client(port: u16, extra: &[(&str, &str)]) -> zenoh::Result<zenoh::Session> {
    let mut c = zenoh::Config::default();
    let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
    for (k, v) in [
        ("mode", "\"client\""),
        ("connect/endpoints", endpoint.as_str()),
        ("scouting/multicast/enabled", "false"),
    ]
    .iter()
    .chain(extra)
    {
        c.insert_json5(k, v).unwrap();
    }
    zenoh::open(c).await
}

/// Wait until the run has written `n` ticks.
pub fn wait_ticks(l: &mut Launch, n: usize) {
    l.wait_ticks(n, Duration::from_secs(30));
}

/// The run id, from the first line of `uplan launch`'s output.
pub fn run_id(l: &Launch) -> String {
    let out = l.stdout();
    let first = out.lines().next().unwrap_or("");
    first
        .strip_prefix("run ")
        .and_then(|r| r.split(':').next())
        .unwrap_or_else(|| panic!("no run id in {out}"))
        .to_string()
}

fn envelope(run: &str, fp: &str, tick: u64, sender: Peer, body: Body) -> Vec<u8> {
    encode(&Envelope {
        protocol: PROTOCOL,
        tag: Tag::new(run, fp),
        tick,
        sender,
        body,
    })
}

#[test]
fn a_foreign_client_is_dropped_counted_and_ignored() {
    let _g = serial();
    foreign_client_run();
}

/// The run under attack, its checks passed; its summary.
pub fn foreign_client_run() -> Value {
    let port = free_port();
    let port_s = port.to_string();
    let dom = domain("rovers.dom");
    // The rovers scenarios' problem.
    let mut args = vec![dom.to_str().unwrap()];
    args.extend_from_slice(Dom::Rovers.problem());
    args.extend(["--seed", "11", "--ticks", "24", "--tick-ms", TICK_MS]);
    args.extend(["--port", &port_s]);
    let mut l = Launch::start("hostile", &args, &[]);
    wait_ticks(&mut l, 3);
    let run = run_id(&l);
    let part = Part::read(&l.out.join("parts/0.part")).unwrap();
    let fp = part.fingerprint.clone();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sent = rt.block_on(async {
        let z = client(port, &[]).await.unwrap();
        let put = |key: String, bytes: Vec<u8>| {
            let z = z.clone();
            async move {
                z.put(key, bytes)
                    .congestion_control(CongestionControl::Block)
                    .await
                    .unwrap()
            }
        };
        let (tick_key, table0, choice1, decision) = (
            keys::tick(&run),
            keys::table(&run, 0),
            keys::choice(&run, 1),
            keys::decision(&run),
        );
        let all = [&tick_key, &table0, &choice1, &decision];
        let stop = |t| envelope(&run, &fp, t, Peer::World, Body::Stop);
        let mut n = 0;
        for key in all {
            // Garbage, truncated CBOR, an oversized payload: malformed.
            put(key.clone(), b"\xff\x00 not CBOR".to_vec()).await;
            let e = stop(3);
            put(key.clone(), e[..e.len() / 2].to_vec()).await;
            put(key.clone(), vec![0x80; MAX_MESSAGE + 1]).await;
            // Another run, another plan: foreign.
            put(
                key.clone(),
                envelope("other-run", &fp, 3, Peer::World, Body::Stop),
            )
            .await;
            put(
                key.clone(),
                envelope(&run, "0123", 3, Peer::World, Body::Stop),
            )
            .await;
            n += 5;
        }
        let table = |t, costs| envelope(&run, &fp, t, Peer::Agent(1), Body::Table { costs });
        let tick = |t| {
            let b = Body::Tick {
                deadline_ms: 50,
                state: vec![0; part.domain.variables.len()],
                goal: vec![None; part.domain.variables.len()],
            };
            envelope(&run, &fp, t, Peer::World, b)
        };
        // A stale tick and a far-future one, well tagged: stale and foreign.
        put(tick_key.clone(), tick(0)).await;
        put(tick_key.clone(), tick(1_000_000)).await;
        // A replayed Stop of an old tick: stale, and the run goes on to its end.
        put(tick_key.clone(), stop(1)).await;
        // A stale table, a far-future one, an oversized one, from r2 to r1.
        put(table0.clone(), table(1, vec![0; 3])).await;
        put(table0.clone(), table(1_000_000, vec![0; 3])).await;
        put(table0.clone(), table(2, vec![7; 70_000])).await;
        // A Stop from an agent, a choice from the wrong agent: foreign.
        put(
            tick_key.clone(),
            envelope(&run, &fp, 2, Peer::Agent(1), Body::Stop),
        )
        .await;
        let wrong = Body::Choice { entry: Some(0) };
        put(
            choice1.clone(),
            envelope(&run, &fp, 2, Peer::Agent(1), wrong),
        )
        .await;
        n += 8;
        // A flood of junk on every key, as fast as the client can.
        let junk = b"\xa1junk".to_vec();
        let started = Instant::now();
        for i in 0..20_000 {
            let key = all[i % all.len()].clone();
            z.put(key, junk.clone())
                .congestion_control(CongestionControl::Drop)
                .await
                .unwrap();
        }
        eprintln!("flood of 20000 in {:?}", started.elapsed());
        let _ = tokio::time::timeout(Duration::from_secs(2), z.close()).await;
        n + 20_000
    });
    let st = l.wait(Duration::from_secs(40));
    assert!(st.success(), "{}", l.stderr());
    eprintln!("{}\n{}", l.stdout(), l.stderr());
    let s = l.summary();
    eprintln!("sent {sent}: {s}");
    // No deadline misses, nothing unsafe, and — since nothing well-formed was forged —
    // every tick coordinated at the centralized cost.
    let expect = Expect {
        ticks: 24,
        may_be_down: vec![],
        clean_until: 24,
        heal: vec![],
    };
    check(&l, dom.to_str().unwrap(), &expect);
    // Counted: the careful messages reach both agents (tick key), one agent (table,
    // choice) or the world (decision): at least 6 + 3 + 3 + 3 malformed; 4 + 2 + 2 + 2,
    // then 2 (far-future tick) + 1 (far-future table) + 2 (Stop from an agent) + 1
    // (choice from a non-parent) foreign; 2 + 2 (the old Stop) + 1 stale. The flood adds
    // what got through.
    let (m, f, st) = (
        s["dropped_malformed"].as_u64().unwrap(),
        s["dropped_foreign"].as_u64().unwrap(),
        s["dropped_stale"].as_u64().unwrap(),
    );
    assert!(m >= 15, "malformed {m}: {s}");
    assert!(f >= 16, "foreign {f}: {s}");
    assert!(st >= 5, "stale {st}: {s}");
    assert!(m > 1000, "the flood got through to be counted: {s}");
    // Logged once per kind, not once per message.
    for i in 0..2 {
        let log = std::fs::read_to_string(l.out.join(format!("logs/{i}.log"))).unwrap();
        for kind in ["malformed", "foreign", "stale"] {
            let lines = log.matches(&format!("dropped a {kind} message")).count();
            assert!(lines <= 1, "agent {i} logged {lines} {kind} drops");
        }
        assert_eq!(log.matches("dropped a malformed message").count(), 1);
    }
    l.assert_nothing_left();
    s
}
