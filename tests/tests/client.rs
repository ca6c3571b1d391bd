//! The Python client (`agent/python/uplan_client.py`, on PyPI's `eclipse-zenoh`) against
//! a real run: `uplan launch` with two agent processes and its embedded router, run with
//! `--ticks 0` (until interrupted), steered by `tests/python/check_client.py`, then ended
//! with SIGINT as a user would. The record files must tell the same story the client saw.

use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use uplan_tests::launch::Launch;
use uplan_tests::{domain, python_env, root};

/// The router endpoint from the run's first line (`... router tcp/127.0.0.1:P, ...`).
fn endpoint(l: &mut Launch) -> String {
    l.wait_for("first line", Duration::from_secs(60), |l| {
        let out = l.stdout();
        let rest = &out[out.find("router tcp/")? + "router ".len()..];
        Some(rest[..rest.find(',')?].to_string())
    })
}

#[test]
fn python_client_watches_sets_goals_and_observes() {
    let Some(python) = python_env() else { return };
    let dom = domain("rovers.dom");
    let mut l = Launch::start(
        "client",
        &[
            dom.to_str().unwrap(),
            "-n",
            "5",
            "--ticks",
            "0",
            "--tick-ms",
            "100",
            "--state",
            "pos-r1=ridge,sample-r1=t,sent-r1=f,pos-r2=crater,sample-r2=t,sent-r2=f,channel=free",
            "--goal",
            "pos-r1=ridge",
        ],
        &[],
    );
    let ep = endpoint(&mut l);
    let mut script = Command::new(&python)
        .arg(root().join("tests/python/check_client.py"))
        .arg(&ep)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run python");
    // The script bounds its own waits; this bounds the script.
    let until = Instant::now() + Duration::from_secs(120);
    while script.try_wait().unwrap().is_none() {
        if Instant::now() > until {
            let _ = script.kill();
            panic!("check_client.py ran past 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = script.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}\nlaunch: {}",
        String::from_utf8_lossy(&out.stderr),
        l.stderr()
    );
    let found: Value = serde_json::from_str(text.trim()).expect("one JSON line");

    // A run of --ticks 0 goes on until interrupted, and ends in order.
    l.stop_by_signal("-INT", 130, Duration::from_secs(30));
    let summary = l.summary();
    assert_eq!(summary["interrupted"], true);
    assert_eq!(summary["unsafe_actions"], 0);
    assert_eq!(summary["cost_mismatches"], 0);
    assert_eq!(
        summary["goal"],
        serde_json::json!({"sent-r1": "t", "sent-r2": "t"})
    );

    // world.jsonl holds what the client was told, tick by tick.
    let world = l.jsonl("world.jsonl");
    let at = |t: &Value| &world[t.as_u64().unwrap() as usize];
    let set = at(&found["goal_from_tick"]);
    assert_eq!(set["goal_set_by_client"], true);
    assert_eq!(
        world[set["tick"].as_u64().unwrap() as usize - 1]["goal"],
        serde_json::json!({"pos-r1": "ridge"})
    );
    assert_eq!(at(&found["goal_reached_at"])["goal_holds"], true);
    let obs = at(&found["observed_at"]);
    assert_eq!(obs["observed"], serde_json::json!({"sent-r1": "f"}));
    assert_eq!(obs["state"]["sent-r1"], "f");
    // Refused changes left no trace in the state or the goal.
    let changed: Vec<u64> = world
        .iter()
        .filter(|w| w["goal_set_by_client"] == true)
        .map(|w| w["tick"].as_u64().unwrap())
        .collect();
    assert_eq!(changed, vec![found["goal_from_tick"].as_u64().unwrap()]);
    let observed = world
        .iter()
        .filter(|w| w["observed"].as_object().is_some_and(|o| !o.is_empty()))
        .count();
    assert_eq!(observed, 2, "the acknowledged and the put observation");
}
