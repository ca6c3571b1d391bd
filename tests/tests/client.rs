//! The Python client (`agent/python/uplan_client.py`, on PyPI's `eclipse-zenoh`) against
//! a real run: `uplan launch` with two agent processes and its embedded router, steered
//! by `tests/python/check_client.py`. The record files must tell the same story the
//! client saw.
//!
//! - A run of `--ticks 0` (until interrupted), steered, then ended with SIGINT as a user
//!   would.
//! - A run of `--ticks 3` whose agents join late: changes before the first tick and
//!   during the last are refused, and the end is said.
//! - A run interrupted with a goal accepted for a tick that never comes: the summary
//!   lists it.
//!
//! One run at a time: each is two agents, a router and Python, on a small machine.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use uplan_tests::launch::Launch;
use uplan_tests::{domain, python_env, root, serial, Scratch};

const STATE: &str =
    "pos-r1=ridge,sample-r1=t,sent-r1=f,pos-r2=crater,sample-r2=t,sent-r2=f,channel=free";

/// `check_client.py ENDPOINT MODE`, its stdout read line by line as it comes.
struct Script {
    child: Child,
    lines: mpsc::Receiver<String>,
    stderr: std::thread::JoinHandle<String>,
}

impl Script {
    fn start(python: &std::path::Path, endpoint: &str, mode: &str) -> Script {
        let mut child = Command::new(python)
            .arg(root().join("tests/python/check_client.py"))
            .args([endpoint, mode])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run python");
        let (tx, lines) = mpsc::channel();
        let out = BufReader::new(child.stdout.take().unwrap());
        std::thread::spawn(move || {
            for line in out.lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut err = child.stderr.take().unwrap();
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut err, &mut s);
            s
        });
        Script {
            child,
            lines,
            stderr,
        }
    }

    /// The next line of findings, within `limit` (the script bounds its own waits; this
    /// bounds the script).
    fn line(&mut self, l: &Launch, limit: Duration) -> Value {
        match self.lines.recv_timeout(limit) {
            Ok(line) => serde_json::from_str(&line).expect("a JSON line"),
            Err(_) => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let err = std::mem::replace(&mut self.stderr, std::thread::spawn(String::new));
                panic!(
                    "check_client.py said nothing within {limit:?}: {}\nlaunch: {}",
                    err.join().unwrap_or_default(),
                    l.stderr()
                );
            }
        }
    }

    /// Wait for the script's end, at most `limit`, and check that it succeeded.
    fn finish(mut self, l: &Launch, limit: Duration) {
        let until = Instant::now() + limit;
        while self.child.try_wait().unwrap().is_none() {
            if Instant::now() > until {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("check_client.py ran past {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let status = self.child.wait().unwrap();
        let err = self.stderr.join().unwrap_or_default();
        assert!(status.success(), "{err}\nlaunch: {}", l.stderr());
    }
}

/// The router endpoint from the run's first line (`... router tcp/127.0.0.1:P, ...`).
fn endpoint(l: &mut Launch) -> String {
    l.wait_for("first line", Duration::from_secs(60), |l| {
        let out = l.stdout();
        let rest = &out[out.find("router tcp/")? + "router ".len()..];
        Some(rest[..rest.find(',')?].to_string())
    })
}

/// The run every client test steers: rovers at n = 5 from [`STATE`], goal pos-r1=ridge,
/// with `rest` (its ticks, faults) and the environment `env`.
fn launch_rovers(tag: &str, rest: &[&str], env: &[(&str, &str)]) -> Launch {
    let dom = domain("rovers.dom");
    let mut args = vec![
        dom.to_str().unwrap(),
        "-n",
        "5",
        "--state",
        STATE,
        "--goal",
        "pos-r1=ridge",
    ];
    args.extend_from_slice(rest);
    Launch::start(tag, &args, env)
}

#[test]
fn python_client_watches_sets_goals_and_observes() {
    let Some(python) = python_env() else { return };
    let _g = serial();
    let mut l = launch_rovers("client", &["--ticks", "0", "--tick-ms", "100"], &[]);
    let ep = endpoint(&mut l);
    let mut script = Script::start(&python, &ep, "steer");
    let found = script.line(&l, Duration::from_secs(120));
    script.finish(&l, Duration::from_secs(10));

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

/// A run of `--ticks 3`: a change during the last tick would be promised a tick that never
/// runs, so it is refused — with a reply, or for a put on stderr and in that tick's
/// record — and the clients are told when the run ends. Its agents start four seconds
/// late (a wrapper sleeps, then becomes the agent, keeping its pid), so that changes sent
/// before the first tick are refused too, the put among them listed in the first record.
/// r2 is killed at the start of the last tick, so that a record holds an agent that did
/// not decide: its line has every field, `stale_children` too.
#[test]
fn no_change_is_promised_past_the_last_tick_and_the_end_is_said() {
    let Some(python) = python_env() else { return };
    let _g = serial();
    let scratch = Scratch::new("client-late-agents");
    let wrapper = scratch.agent_wrapper("late-agent.sh", "sleep 4\nexec {agent} \"$@\"");
    let mut l = launch_rovers(
        "client-ends",
        &["--ticks", "3", "--tick-ms", "2000", "--faults", "kill=r2@2"],
        &[("UPLAN_AGENT", &wrapper)],
    );
    let ep = endpoint(&mut l);
    let mut script = Script::start(&python, &ep, "ends");
    let found = script.line(&l, Duration::from_secs(120));
    script.finish(&l, Duration::from_secs(10));
    l.wait_code(0, Duration::from_secs(30));
    l.assert_nothing_left();
    assert_eq!(
        found["after_last"],
        "goal: the run ends with tick 2; nothing applies after it"
    );

    let summary = l.summary();
    assert_eq!(summary["ticks"], 3);
    assert_eq!(summary["goal"], json!({"pos-r1": "ridge"}));
    assert_eq!(summary["client_unapplied"], json!([]));
    // The put during the last tick is in that tick's record, so not here.
    assert_eq!(summary["client_rejected_unreported"], json!([]));
    let err = l.stderr();
    // The put before the first tick and the one during the last, each said once.
    assert!(
        err.contains("refused a client's observation: the run has not started")
            && err.matches("refused a client's observation").count() == 2,
        "{err}"
    );
    let world = l.jsonl("world.jsonl");
    assert_eq!(world.len(), 3);
    assert_eq!(world[0]["client_rejected"][0]["key"], "observation");
    assert_eq!(
        world[2]["client_rejected"],
        json!([{"key": "observation",
                "error": "observation: the run ends with tick 2; nothing applies after it"}])
    );
    // Neither the refused goals nor the refused observations left a trace.
    assert!(world.iter().all(|w| w["goal_set_by_client"] == false
        && w["observed"] == json!({})
        && w["goal"] == json!({"pos-r1": "ridge"})));
    // Every decision line has every field, the killed agent's too.
    let decisions = l.jsonl("decisions.jsonl");
    assert_eq!(decisions.len(), 6);
    assert!(decisions.iter().all(|d| d["stale_children"].is_array()));
    assert_eq!(decisions[5]["agent"], "r2");
    assert_eq!(decisions[5]["mode"], "down");
}

/// An interrupt can always come between a change's acknowledgement and the tick it was
/// promised: the change is then not lost silently but listed in `summary.json`, and the
/// clients are told the run ended.
#[test]
fn an_interrupt_leaves_accepted_changes_listed_in_the_summary() {
    let Some(python) = python_env() else { return };
    let _g = serial();
    let mut l = launch_rovers(
        "client-interrupted",
        &["--ticks", "0", "--tick-ms", "5000"],
        &[],
    );
    let ep = endpoint(&mut l);
    let mut script = Script::start(&python, &ep, "interrupted");
    let pending = script.line(&l, Duration::from_secs(120));
    let from = pending["pending"]
        .as_u64()
        .expect("the tick the goal applies from");
    l.stop_by_signal("-INT", 130, Duration::from_secs(30));
    let found = script.line(&l, Duration::from_secs(60));
    script.finish(&l, Duration::from_secs(10));

    let summary = l.summary();
    assert_eq!(summary["interrupted"], true);
    // Recorded: the ticks before the one under way at the interrupt (from − 1), and
    // perhaps that one; never the promised tick.
    let ticks = summary["ticks"]
        .as_u64()
        .expect("summary.json counts the ticks");
    assert!(
        (from - 1..=from).contains(&ticks),
        "{ticks} ticks recorded; the promised tick {from} never ran"
    );
    // The client was told the end the summary records.
    assert_eq!(
        found["end"],
        format!(
            "run '{}' ended at tick {} (interrupted)",
            summary["run"].as_str().unwrap(),
            ticks - 1
        )
    );
    assert_eq!(
        summary["client_unapplied"],
        json!([{"key": "goal", "change": {"sent-r1": "t"}, "applies_from_tick": from,
                "acknowledged": true}])
    );
    assert_eq!(summary["goal"], json!({"pos-r1": "ridge"}));
}

/// The Python client's command line refuses, as `uplan` does, what a dict would quietly
/// settle: a variable named twice (in one word or across words), and an assignment of
/// nothing. Before connecting: no run is needed, and none is reached.
#[test]
fn the_command_line_refuses_a_repeated_or_an_empty_assignment() {
    let Some(python) = python_env() else { return };
    let client = root().join("agent/python/uplan_client.py");
    let cases: [(&[&str], &str); 6] = [
        (
            &["goal", "pos-r1=base,pos-r1=ridge"],
            "goal: variable 'pos-r1' given twice",
        ),
        (
            &["goal", "pos-r1=base", "pos-r1=ridge"],
            "goal: variable 'pos-r1' given twice",
        ),
        (
            &["observe", "pos-r2=base, pos-r2 =base"],
            "observe: variable 'pos-r2' given twice",
        ),
        (&["goal", ""], "goal: no V=C given"),
        (&["observe", " , "], "observe: no V=C given"),
        (&["goal", "=base"], "goal: '=base' is not V=C"),
    ];
    for (args, needle) in cases {
        let out = Command::new(&python)
            .arg(&client)
            .args(["--connect", "tcp/127.0.0.1:1", "--timeout", "1"])
            .args(args)
            .output()
            .expect("run python");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("cannot connect"), "{args:?}: {err}");
    }
}
