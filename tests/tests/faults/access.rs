//! Access control: a run whose router requires Zenoh user/password authentication
//! (`--zenoh-config`, the `auth_usrpwd` feature), with an access-control policy that
//! lets an authenticated *observer* watch but not publish on the protocol keys.
//!
//! One configuration file serves the router and the agents: the router checks clients
//! against the dictionary file, the agents present the user and password, and the
//! policy (allow by default, deny publishing to the `observers` subject) only ever
//! matches the observer's link at the router.
//!
//! The attacker is the strongest there is without credentials: it knows the run id and
//! the plan's fingerprint, and sends the world's `Stop` — which, if it got through, would
//! end every agent at once.
//!
//! The same `--zenoh-config` also reaches Zenoh's other interceptors: the last test cuts
//! every parent-to-child link with downsampling to 0 Hz.

use crate::hostile::{client, free_port, run_id, wait_ticks};
use crate::scenarios::{check, Dom, TICK_MS};
use crate::serial;
use std::time::Duration;
use uplan_agent::keys;
use uplan_agent::wire::{encode, Body, Envelope, Peer, Tag, PROTOCOL};
use uplan_compiler::distribute::Part;
use uplan_tests::domain;
use uplan_tests::invariants::Expect;
use uplan_tests::launch::Launch;
use zenoh::qos::CongestionControl;

const CONFIG: &str = r#"{
  transport: { auth: { usrpwd: { user: "uplan", password: "agents-secret", dictionary_file: "USERS" } } },
  access_control: {
    enabled: true,
    default_permission: "allow",
    rules: [{
      id: "no-publishing",
      messages: ["put", "delete", "liveliness_token", "declare_queryable", "reply"],
      flows: ["ingress"],
      permission: "deny",
      key_exprs: ["uplan/**"],
    }],
    subjects: [{ id: "observers", usernames: ["observer"] }],
    policies: [{ rules: ["no-publishing"], subjects: ["observers"] }],
  },
}"#;

#[test]
fn without_credentials_a_client_can_neither_join_nor_inject() {
    let _g = serial();
    let port = free_port();
    let port_s = port.to_string();
    let dir = uplan_tests::Scratch::new("access-config");
    let users = dir.file("users.txt", "uplan:agents-secret\nobserver:watch-only\n");
    let config = dir.file("zenoh.json5", CONFIG.replace("USERS", &users));
    let dom = domain("rovers.dom");
    let mut l = Launch::start(
        "access",
        &[
            dom.to_str().unwrap(),
            "-n",
            "3",
            "--goal",
            "sent-r1=t",
            "--ticks",
            "14",
            "--tick-ms",
            TICK_MS,
            "--port",
            &port_s,
            "--zenoh-config",
            &config,
        ],
        &[],
    );
    wait_ticks(&mut l, 2);
    let run = run_id(&l);
    let fp = Part::read(&l.out.join("parts/0.part")).unwrap().fingerprint;
    let stop = encode(&Envelope {
        protocol: PROTOCOL,
        tag: Tag::new(&run, &fp),
        tick: 3,
        sender: Peer::World,
        body: Body::Stop,
    });
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let open = |extra: Vec<(&'static str, String)>| async move {
            let extra: Vec<(&str, &str)> = extra.iter().map(|(k, v)| (*k, v.as_str())).collect();
            tokio::time::timeout(Duration::from_secs(5), client(port, &extra))
                .await
                .expect("open is bounded")
        };
        let creds = |user: &str, pw: &str| {
            vec![
                ("transport/auth/usrpwd/user", format!("{user:?}")),
                ("transport/auth/usrpwd/password", format!("{pw:?}")),
            ]
        };
        // No credentials, or the wrong ones: the router refuses the link.
        for extra in [vec![], creds("uplan", "guess"), creds("mallory", "x")] {
            let what = format!("{extra:?}");
            match open(extra).await {
                Err(e) => eprintln!("refused ({what}): {e}"),
                Ok(z) => {
                    // Had it joined, this would end the run.
                    let _ = z.put(keys::tick(&run), stop.clone()).await;
                    panic!("a client with {what} joined the run");
                }
            }
        }
        // The observer joins and sees decisions, but what it publishes goes nowhere.
        let z = open(creds("observer", "watch-only"))
            .await
            .expect("the observer joins");
        let sub = z.declare_subscriber(keys::decision(&run)).await.unwrap();
        let seen = tokio::time::timeout(Duration::from_secs(3), sub.recv_async()).await;
        assert!(
            seen.is_ok_and(|s| s.is_ok()),
            "the observer saw no decision"
        );
        for _ in 0..3 {
            z.put(keys::tick(&run), stop.clone())
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap();
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), z.close()).await;
    });
    let st = l.wait(Duration::from_secs(30));
    assert!(st.success(), "{}", l.stderr());
    let s = l.summary();
    // The run went on to its end, every decision coordinated, nothing foreign received.
    assert_eq!(s["ticks"], 14, "{s}");
    assert_eq!(s["coordinated"], s["agent_ticks"], "{s}");
    for k in ["dropped_malformed", "dropped_foreign", "dropped_stale"] {
        assert_eq!(s[k], 0, "{k}: {s}");
    }
    for i in 0..2 {
        let log = std::fs::read_to_string(l.out.join(format!("logs/{i}.log"))).unwrap();
        assert!(log.contains("leaving (Stopped)"), "agent {i}: {log}");
        assert!(log.contains("tick 13 "), "agent {i} stopped early: {log}");
    }
    l.assert_nothing_left();
}

/// Zenoh's own interceptors, through `--zenoh-config`, are a second way to fail links:
/// here downsampling to 0 Hz drops every choice (in each parent's session, on the way
/// out). The root stays coordinated, the other agents fall back every tick, nothing is
/// missing or unsafe.
#[test]
fn zenoh_downsampling_to_zero_is_a_lost_link() {
    let _g = serial();
    let dir = uplan_tests::Scratch::new("downsampling-config");
    let config = dir.file(
        "zenoh.json5",
        r#"{ downsampling: [{ messages: ["put"], flows: ["egress"],
             rules: [{ key_expr: "uplan/*/choice/*", freq: 0.0 }] }] }"#,
    );
    let dom = domain("satellites.dom");
    // The satellites scenarios' problem.
    let mut args = vec![dom.to_str().unwrap()];
    args.extend_from_slice(Dom::Satellites.problem());
    args.extend(["--ticks", "8", "--tick-ms", TICK_MS]);
    args.extend(["--zenoh-config", &config]);
    let mut l = Launch::start("downsampling", &args, &[]);
    let st = l.wait(Duration::from_secs(30));
    assert!(st.success(), "{}", l.stderr());
    let expect = Expect {
        ticks: 8,
        may_be_down: vec![],
        clean_until: 0,
        heal: vec![],
    };
    check(&l, dom.to_str().unwrap(), &expect);
    let s = l.summary();
    // The root, whichever agent the compiler made it, needs no choice from anyone.
    let root = s["root"].as_str().expect("summary.json names the root");
    for x in l.jsonl("decisions.jsonl") {
        let want = if x["agent"] == root {
            "coordinated"
        } else {
            "fallback"
        };
        assert_eq!(x["mode"], want, "{x}");
    }
    l.assert_nothing_left();
}
