//! Distributed runs as a user starts them: `uplan launch` with real `uplan-agent`
//! processes over a real Zenoh router on 127.0.0.1 (SPEC §5).
//!
//! Every wait is bounded; a run that overstays is killed by pid, and so is every agent it
//! started (see `uplan_tests::launch`), so a failing test leaves nothing behind.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use uplan_tests::launch::{agent_pids, alive, kill, Launch};
use uplan_tests::{bin, domain, Scratch};

/// A fault-free run: every decision coordinated, every tick's joint cost equal to the
/// centralized evaluation of the same compiled plan, nothing unsafe.
fn fault_free(tag: &str, dom: &str, args: &[&str], ticks: usize, agents: usize) -> Launch {
    fault_free_at(tag, &domain(dom), args, ticks, agents)
}

/// [`fault_free`] of a domain file anywhere.
fn fault_free_at(tag: &str, d: &Path, args: &[&str], ticks: usize, agents: usize) -> Launch {
    let ticks_s = ticks.to_string();
    let mut all = vec![d.to_str().unwrap()];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--ticks", &ticks_s, "--tick-ms", "250"]);
    let mut l = Launch::start(tag, &all, &[]);
    let st = l.wait(Duration::from_secs(60));
    assert!(st.success(), "{st}\n{}\n{}", l.stdout(), l.stderr());
    let world = l.jsonl("world.jsonl");
    assert_eq!(world.len(), ticks);
    for w in &world {
        assert_eq!(w["coordinated"], true, "{w}");
        assert_eq!(w["cost"], w["centralized_cost"], "{w}");
        let want = if w["centralized_cost"].is_null() {
            "unreachable"
        } else {
            "plan"
        };
        assert_eq!(w["status"], want, "{w}");
        assert_eq!(w["unsafe"], Value::Array(vec![]), "{w}");
    }
    let decisions = l.jsonl("decisions.jsonl");
    assert_eq!(decisions.len(), ticks * agents);
    for d in &decisions {
        assert_eq!(d["mode"], "coordinated", "{d}");
        assert!(d["latency_us"].as_u64().is_some(), "{d}");
    }
    let s = l.summary();
    assert_eq!(s["ticks"], ticks as u64);
    assert_eq!(s["coordinated"], (ticks * agents) as u64);
    for k in [
        "fallback",
        "missing",
        "deadline_misses",
        "unsafe_actions",
        "cost_mismatches",
    ] {
        assert_eq!(s[k], 0, "{k}: {s}");
    }
    for k in ["dropped_malformed", "dropped_foreign", "dropped_stale"] {
        assert_eq!(s[k], 0, "{k}: {s}");
    }
    assert!(s["messages_sent"].as_u64().unwrap() > 0 && s["bytes_sent"].as_u64().unwrap() > 0);
    assert!(s["latency_us_p99"].as_u64().is_some());
    // One compact line per tick on stdout, naming every agent.
    let out = l.stdout();
    assert_eq!(
        out.lines().filter(|x| x.starts_with("tick ")).count(),
        ticks,
        "{out}"
    );
    l.assert_nothing_left();
    l
}

/// The world starts where the goal is reachable within n levels; it must get there.
fn reaches_goal(l: &Launch, by_tick: u64) {
    let world = l.jsonl("world.jsonl");
    assert_eq!(world[0]["centralized_status"], "plan", "{}", world[0]);
    let s = l.summary();
    assert_eq!(s["goal_reached"], true, "{s}");
    assert!(s["goal_reached_at"].as_u64().unwrap() <= by_tick, "{s}");
}

/// Levels, state and goal of the two rovers' runs: r1 sends its sample over the shared
/// channel while r2 takes one.
const ROVERS: &[&str] = &[
    "-n",
    "3",
    "--state",
    "pos-r1=ridge,sample-r1=t,sent-r1=f,pos-r2=ridge,sample-r2=f,sent-r2=f,channel=free",
    "--goal",
    "sent-r1=t,sample-r2=t",
];

#[test]
fn rovers_without_faults() {
    let l = fault_free("rovers", "rovers.dom", ROVERS, 4, 2);
    reaches_goal(&l, 3);
    // The shared channel was used in a coordinated tick.
    let world = l.jsonl("world.jsonl");
    assert!(world[0]["executed"]
        .as_array()
        .unwrap()
        .contains(&Value::from("acquire-channel[r1]")));
}

/// One operator per level for the whole team (`--semantics sequential`, compiled with the
/// acting tree across the two agents): the agents still agree with the centralized plan
/// every tick, and the world never executes two operators in one tick.
#[test]
fn rovers_one_operator_per_tick_without_faults() {
    let mut args = ROVERS.to_vec();
    args.extend_from_slice(&["--semantics", "sequential"]);
    let l = fault_free("rovers-sequential", "rovers.dom", &args, 4, 2);
    reaches_goal(&l, 3);
    let world = l.jsonl("world.jsonl");
    let executed: Vec<usize> = world
        .iter()
        .map(|w| w["executed"].as_array().unwrap().len())
        .collect();
    assert_eq!(executed[..3], [1, 1, 1], "{world:?}");
}

#[test]
fn workshop2_without_faults() {
    let l = fault_free(
        "workshop2",
        "workshop2.dom",
        &[
            "-n",
            "4",
            "--state",
            "tool=rack,at-robot1=rack,part-robot1=rough,at-robot2=bay,part-robot2=machined",
            "--goal",
            "part-robot1=machined,part-robot2=inspected",
        ],
        5,
        2,
    );
    reaches_goal(&l, 4);
}

/// Levels, state and goal of the three satellites' runs: s2 sends its image while s1 and
/// s3 take theirs.
const SATELLITES: &[&str] = &[
    "-n", "3",
    "--state", "downlink=idle,point-s1=target,image-s1=none,point-s2=earth,image-s2=taken,point-s3=target,image-s3=none",
    "--goal", "image-s2=sent,image-s1=taken,image-s3=taken",
];

#[test]
fn satellites_without_faults() {
    let l = fault_free("satellites", "satellites.dom", SATELLITES, 4, 3);
    reaches_goal(&l, 3);
}

/// `--links router`: the same fault-free guarantees, with tables and choices through the
/// router rather than on the default direct links.
#[test]
fn satellites_through_the_router_without_faults() {
    let args = [SATELLITES, &["--links", "router"]].concat();
    let l = fault_free("satellites-router", "satellites.dom", &args, 4, 3);
    reaches_goal(&l, 3);
}

/// `RUST_LOG=...,uplan_timeline=trace` writes one event per message into the logs: the
/// world's published ticks to the launch's standard error, each agent's received and sent
/// messages to its log, so that a tick can be followed hop by hop on the host's one clock.
/// Every tick is there for every agent, and no agent receives a tick before the world
/// published it.
#[test]
fn the_timeline_follows_every_tick_through_every_agent() {
    let d = domain("rovers.dom");
    let mut args = vec![d.to_str().unwrap()];
    args.extend_from_slice(ROVERS);
    args.extend_from_slice(&["--ticks", "3", "--tick-ms", "250"]);
    let env = [("RUST_LOG", "info,zenoh=warn,uplan_timeline=trace")];
    let mut l = Launch::start("timeline", &args, &env);
    let st = l.wait(Duration::from_secs(60));
    assert!(st.success(), "{st}\n{}", l.stderr());
    // The time stamp of the first line holding `what` (RFC 3339, UTC, fixed width: they
    // compare as strings).
    let stamp = |log: &str, what: &str| -> Option<String> {
        let line = log
            .lines()
            .find(|l| l.contains("uplan_timeline") && l.ends_with(what))?;
        Some(line.split_whitespace().next()?.to_string())
    };
    let world = l.stderr();
    for tick in 0..3 {
        let published = stamp(&world, &format!("publishing tick tick={tick}"))
            .unwrap_or_else(|| panic!("tick {tick} not published in:\n{world}"));
        for agent in 0..2 {
            let log = std::fs::read_to_string(l.out.join(format!("logs/{agent}.log"))).unwrap();
            let got = stamp(&log, &format!("received Tick tick={tick} from=World"))
                .unwrap_or_else(|| panic!("agent {agent}, tick {tick}:\n{log}"));
            assert!(
                published <= got,
                "agent {agent} got tick {tick} at {got}, sent {published}"
            );
            assert!(
                stamp(&log, &format!("sent a decision tick={tick}")).is_some(),
                "agent {agent}, tick {tick}:\n{log}"
            );
        }
    }
    // Agent 1 is agent 0's child: a table up and a choice down, every tick.
    let log = std::fs::read_to_string(l.out.join("logs/1.log")).unwrap();
    for tick in 0..3 {
        assert!(
            stamp(&log, &format!("sent a table tick={tick} to=0")).is_some(),
            "{log}"
        );
        assert!(
            stamp(&log, &format!("received Choice tick={tick} from=Agent(0)")).is_some(),
            "{log}"
        );
    }
}

/// The value after `flag` in a process's command line.
fn flag_of(pid: u32, flag: &str) -> Option<String> {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let args: Vec<String> = cmdline
        .split(|&b| b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    let at = args.iter().position(|a| a == flag)?;
    args.get(at + 1).cloned()
}

/// The remote ports of a process's established TCP connections on 127.0.0.1: its socket
/// inodes (from /proc/PID/fd) looked up in /proc/net/tcp.
fn connected_ports(pid: u32) -> Vec<u16> {
    let inodes: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
                .filter_map(|l| {
                    let l = l.to_string_lossy().into_owned();
                    Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_string())
                })
                .collect()
        })
        .unwrap_or_default();
    let tcp = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
    tcp.lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            // local, remote, state ("01": established), ..., inode (field 9).
            let (remote, state, inode) = (f.get(2)?, f.get(3)?, f.get(9)?);
            let port = u16::from_str_radix(remote.split(':').nth(1)?, 16).ok()?;
            (*state == "01" && inodes.iter().any(|i| i == inode)).then_some(port)
        })
        .collect()
}

fn port_of(endpoint: &str) -> u16 {
    endpoint.rsplit(':').next().unwrap().parse().unwrap()
}

/// `uplan gen rovers` with four agents in a chain: a1 the root, a2 the parent of a3 — a
/// tree of depth 3 (checked where it matters, from the launch header).
fn chain4(tag: &str) -> (Scratch, PathBuf) {
    let s = Scratch::new(tag);
    let dom = uplan_tests::generated(&s.path("chain4.dom"), "rovers", 4, "chain");
    (s, dom)
}

/// `uplan launch DOM -n LEVELS --goal GOAL`, then `rest`, started with `env`.
fn launch(
    tag: &str,
    dom: &Path,
    levels: &str,
    goal: &str,
    rest: &[&str],
    env: &[(&str, &str)],
) -> Launch {
    let mut args = vec![dom.to_str().unwrap(), "-n", levels, "--goal", goal];
    args.extend_from_slice(rest);
    Launch::start(tag, &args, env)
}

/// The ticks of a run that the test ends long before they are up: 1000 of 100 ms.
const LONG: &[&str] = &["--ticks", "1000", "--tick-ms", "100"];

/// A [`LONG`] run of `dom` at `levels`, once its second tick is in; end it with
/// `stop_by_signal("-INT", 130, ...)`.
fn long_run(tag: &str, dom: &Path, levels: &str, extra: &[&str], env: &[(&str, &str)]) -> Launch {
    let rest = [LONG, extra].concat();
    let mut l = launch(tag, dom, levels, "pos-a0=crater", &rest, env);
    l.wait_ticks(2, Duration::from_secs(30));
    l
}

/// `--agent-tree flat`: the chain of four agents, whose balanced tree is 3 deep, runs as a
/// root and three children, with the same fault-free guarantees.
#[test]
fn a_flat_agent_tree_runs_without_faults() {
    let (_s, dom) = chain4("flat-dom");
    let args = ["-n", "2", "--goal", "pos-a0=crater", "--agent-tree", "flat"];
    let l = fault_free_at("flat", &dom, &args, 4, 4);
    let s = l.summary();
    assert_eq!(
        (&s["agent_tree"], &s["depth"]),
        (&"flat".into(), &2.into()),
        "{s}"
    );
    let world = l.jsonl("world.jsonl");
    assert_eq!(world[0]["centralized_status"], "plan", "{}", world[0]);
}

/// With `--links direct` every child holds a TCP link to its parent's listening port and
/// to no other agent's: the links are the agent tree's edges, not a peer mesh.
#[test]
fn direct_links_are_the_agent_tree_edges() {
    // In a tree of depth 3 a mesh would show as a link from a grandchild to the root
    // (leaves listen nowhere, so siblings cannot link).
    let (_s, dom) = chain4("direct-edges-dom");
    let mut l = long_run("direct-edges", &dom, "2", &["--links", "direct"], &[]);
    let pids = agent_pids(&l.out);
    assert_eq!(pids.len(), 4);
    let listening: Vec<u16> = pids
        .iter()
        .filter_map(|&(_, p)| flag_of(p, "--listen"))
        .map(|e| port_of(&e))
        .collect();
    assert!(
        listening.len() >= 2,
        "a chain of depth 3 has two parents or more"
    );
    let mut edges = 0;
    for &(ref name, pid) in &pids {
        let to_agents: Vec<u16> = connected_ports(pid)
            .into_iter()
            .filter(|p| listening.contains(p))
            .collect();
        match flag_of(pid, "--parent") {
            Some(parent) => {
                edges += 1;
                assert_eq!(to_agents, vec![port_of(&parent)], "{name}");
            }
            None => assert!(to_agents.is_empty(), "{name}: {to_agents:?}"),
        }
    }
    assert_eq!(edges, pids.len() - 1, "a tree of {} agents", pids.len());
    l.stop_by_signal("-INT", 130, Duration::from_secs(15));
}

/// The names of a process's threads, from /proc/PID/task/*/comm.
fn thread_names(pid: u32) -> Vec<String> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    let mut names: Vec<String> = tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .map(|n| n.trim_end().to_string())
        .collect();
    names.sort();
    names
}

/// Zenoh's pools are threads named after them (`rx-0`, `tx-0`, ...). Agents run all of
/// Zenoh on the `app` pool, one worker (`uplan_agent::run::ZENOH_RUNTIME`) unless the
/// environment's `ZENOH_RUNTIME` says otherwise, and then the user's setting wins. The
/// router's process keeps Zenoh's own pools either way.
#[test]
fn agents_run_zenoh_on_one_thread_unless_the_environment_says_otherwise() {
    assert!(
        std::env::var_os("ZENOH_RUNTIME").is_none(),
        "this test needs ZENOH_RUNTIME unset in its own environment"
    );
    let (_s, dom) = chain4("zenoh-threads-dom");
    let pools = |names: &[String]| -> Vec<String> {
        names
            .iter()
            .filter(|n| {
                ["rx-", "tx-", "acc-", "net-", "app-"]
                    .iter()
                    .any(|p| n.starts_with(p))
            })
            .cloned()
            .collect()
    };
    for (tag, env, want_rx) in [
        ("zenoh-threads-default", vec![], false),
        (
            "zenoh-threads-user",
            vec![("ZENOH_RUNTIME", "(rx: (worker_threads: 2))")],
            true,
        ),
    ] {
        let mut l = long_run(tag, &dom, "1", &[], &env);
        let procs = agent_pids(&l.out);
        assert_eq!(procs.len(), 4);
        let router = pools(&thread_names(l.child.id()));
        assert!(
            router.iter().any(|n| n == "rx-0") && router.iter().any(|n| n == "tx-0"),
            "{tag}: uplan launch has {router:?}"
        );
        for (name, pid) in &procs {
            let pools = pools(&thread_names(*pid));
            assert!(!pools.is_empty(), "{tag}: {name} shows no Zenoh thread");
            if want_rx {
                assert!(
                    pools.iter().any(|n| n == "rx-0") && pools.iter().any(|n| n == "rx-1"),
                    "{tag}: {name} has {pools:?}"
                );
            } else {
                // The app pool may also hold threads that Zenoh blocks on (`app-1`, ...).
                assert!(
                    pools.iter().all(|n| n.starts_with("app-")),
                    "{tag}: {name} has {pools:?}"
                );
            }
        }
        l.stop_by_signal("-INT", 130, Duration::from_secs(15));
    }
}

/// Disturbances and a random start vary the states; without message faults every tick
/// still matches the centralized evaluation.
#[test]
fn disturbed_random_states_still_match() {
    let l = fault_free(
        "disturbed",
        "satellites.dom",
        &[
            "-n",
            "2",
            "--goal",
            "image-s1=sent,image-s3=taken",
            "--seed",
            "7",
            "--disturb",
            "0.3",
        ],
        8,
        3,
    );
    let world = l.jsonl("world.jsonl");
    let disturbed = world
        .iter()
        .filter(|w| !w["disturbed"].as_object().unwrap().is_empty())
        .count();
    assert!(disturbed > 0, "no disturbance in 8 ticks at P=0.3");
}

#[test]
fn sigint_mid_run_stops_every_agent() {
    let mut l = launch("sigint", &domain("rovers.dom"), "3", "sent-r1=t", LONG, &[]);
    // Wait for two ticks, so the agents are surely up and working.
    l.wait_ticks(2, Duration::from_secs(30));
    let pids = agent_pids(&l.out);
    assert_eq!(pids.len(), 2);
    assert!(pids.iter().all(|&(_, p)| alive(p)));
    l.stop_by_signal("-INT", 130, Duration::from_secs(15));
    let s = l.summary();
    assert_eq!(s["interrupted"], true);
    assert!(s["ticks"].as_u64().unwrap() >= 2);
}

/// SIGTERM, and SIGHUP (the terminal of a `--ticks 0` run closed), end a run as SIGINT
/// does: every agent stopped, the record whole; exit status 128 + the signal. (SIGHUP
/// killed the launch, which left no `summary.json`.)
#[test]
fn sigterm_and_sighup_mid_run_stop_every_agent() {
    let dom = domain("workshop2.dom");
    for (sig, code) in [("-TERM", 143), ("-HUP", 129)] {
        let mut l = launch("sigterm", &dom, "2", "part-robot1=machined", LONG, &[]);
        l.wait_ticks(1, Duration::from_secs(30));
        l.stop_by_signal(sig, code, Duration::from_secs(15));
        assert_eq!(l.summary()["interrupted"], true, "{sig}");
    }
}

/// Even a coordinator that dies without cleaning up (SIGKILL) leaves no agent behind:
/// each sees its standard input close, and the coordinator's liveliness token go.
#[test]
fn agents_leave_when_the_coordinator_is_killed() {
    let dom = domain("rovers.dom");
    let mut l = launch("sigkill", &dom, "2", "sent-r2=t", LONG, &[]);
    l.wait_ticks(1, Duration::from_secs(30));
    kill(l.child.id(), "-KILL");
    l.wait(Duration::from_secs(5));
    l.assert_nothing_left();
    for i in 0..2 {
        let log = std::fs::read_to_string(l.out.join("logs").join(format!("{i}.log"))).unwrap();
        assert!(
            log.contains("leaving"),
            "agent {i} did not leave on its own: {log}"
        );
    }
}

/// An agent whose log cannot be written (its standard error is a full disk) still plans:
/// the log is its own business. It panicked ("failed printing to stderr", in a Zenoh
/// thread) at its first line, and left the run.
#[test]
fn an_agent_whose_log_cannot_be_written_still_plans() {
    let s = Scratch::new("agent-full-log");
    let wrapper = s.agent_wrapper("full-log-agent.sh", "exec {agent} \"$@\" 2>/dev/full");
    let mut l = launch(
        "fulllog",
        &domain("rovers.dom"),
        "3",
        "sent-r1=t",
        &["--ticks", "5"],
        &[("UPLAN_AGENT", &wrapper)],
    );
    let err = l.wait_code(0, Duration::from_secs(60));
    assert!(!err.contains("left the run"), "{err}");
    let summary = l.summary();
    assert_eq!(summary["missing"], 0, "{summary}");
    assert_eq!(summary["coordinated"], 10, "{summary}");
    l.assert_nothing_left();
}

/// An agent program that exits at once, saying nothing, is named with its empty log.
#[test]
fn an_agent_that_says_nothing_is_said_to() {
    let mut l = launch(
        "silent",
        &domain("rovers.dom"),
        "3",
        "sent-r1=t",
        &["--ticks", "5"],
        &[("UPLAN_AGENT", "/bin/false")],
    );
    let err = l.wait_code(1, Duration::from_secs(30));
    assert!(
        err.contains("before joining the run: its log is empty (log: "),
        "{err}"
    );
    l.assert_nothing_left();
}

#[test]
fn an_agent_that_fails_at_start_ends_the_run() {
    let mut l = launch(
        "failstart",
        &domain("rovers.dom"),
        "3",
        "sent-r1=t",
        &["--ticks", "5"],
        &[("UPLAN_AGENT_FAIL_AT_START", "r2")],
    );
    let err = l.wait_code(1, Duration::from_secs(30));
    assert!(
        err.contains("agent 'r2' exited") && err.contains("before joining"),
        "{err}"
    );
    assert!(
        err.contains("failing at start"),
        "the agent's own words: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    l.assert_nothing_left();
}

#[test]
fn an_agent_that_never_joins_ends_the_run() {
    let mut l = launch(
        "neverjoin",
        &domain("satellites.dom"),
        "2",
        "image-s1=taken",
        &["--join-timeout-ms", "2000"],
        &[("UPLAN_AGENT_NEVER_JOIN", "s3")],
    );
    let started = Instant::now();
    let err = l.wait_code(1, Duration::from_secs(30));
    assert!(
        err.contains("agent 's3' did not join within 2000 ms"),
        "{err}"
    );
    assert!(started.elapsed() >= Duration::from_millis(2000));
    // The sleeper was alive until the coordinator killed it; now nothing is.
    l.assert_nothing_left();
}

/// With direct links the children of an agent that never joins wait for it only so long
/// (the open, then the links): they join in time, and the coordinator names it alone.
#[test]
fn a_parent_that_never_joins_on_direct_links_is_named_alone() {
    let (_s, dom) = chain4("neverjoin-direct-dom");
    let mut l = launch(
        "neverjoin-direct",
        &dom,
        "2",
        "pos-a0=crater",
        &["--join-timeout-ms", "2000", "--links", "direct"],
        &[("UPLAN_AGENT_NEVER_JOIN", "a2")],
    );
    let err = l.wait_code(1, Duration::from_secs(30));
    // a2 must be a parent for the test to say anything.
    let said = format!("{}{err}", l.stdout());
    assert!(said.contains("a3 < a2"), "a2 is a3's parent: {said}");
    assert!(
        err.contains("agent 'a2' did not join within 2000 ms"),
        "{err}"
    );
    for other in ["'a0'", "'a1'", "'a3'"] {
        assert!(!err.contains(other), "{other} joined late: {err}");
    }
    l.assert_nothing_left();
}

#[test]
fn a_corrupt_part_is_refused_by_the_agent() {
    let s = Scratch::new("corrupt-part");
    let part = s.file("0.part", b"\xa3this is not a part");
    let o = Command::new(bin("uplan-agent"))
        .args([
            "--part",
            &part,
            "--run",
            "x1",
            "--connect",
            "tcp/127.0.0.1:9",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("0.part") && err.contains("part file"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn launch_refuses_bad_input_before_starting_anything() {
    let s = Scratch::new("launch-bad");
    let paper = domain("paper.dom");
    let rovers = domain("rovers.dom");
    let out = s.path("run");
    let out = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![paper.to_str().unwrap(), "-n", "2", "--goal", "at=b"],
            ":agent",
        ),
        (vec![rovers.to_str().unwrap(), "--goal", "sent-r1=t"], "-n"),
        (
            vec![rovers.to_str().unwrap(), "-n", "2", "--goal", "nope=t"],
            "unknown variable 'nope'",
        ),
        (
            vec![
                rovers.to_str().unwrap(),
                "-n",
                "2",
                "--goal",
                "sent-r1=t",
                "--disturb",
                "2",
            ],
            "--disturb",
        ),
        (
            vec![
                rovers.to_str().unwrap(),
                "-n",
                "2",
                "--goal",
                "sent-r1=t",
                "--state",
                "pos-r1=base",
            ],
            "missing",
        ),
    ];
    // A configuration file that cannot be read is not invalid input but a failure to
    // read (exit status 1, docs/design.md); one that says nothing valid is invalid.
    let missing_config = s.path("none.json5");
    let bad_config = s.file("bad.json5", "{ mode: 7 }");
    // A lease below --lease-ms's floor: the agents' links would expire all run long.
    let short_lease = s.file(
        "lease.json5",
        "{ transport: { link: { tx: { lease: 5 } } } }",
    );
    let mut cases: Vec<(Vec<&str>, &str, i32)> =
        cases.into_iter().map(|(a, n)| (a, n, 2)).collect();
    for (config, needle, code) in [
        (missing_config.to_str().unwrap(), "No such file", 1),
        (bad_config.as_str(), "bad Zenoh configuration", 2),
        (
            short_lease.as_str(),
            "transport/link/tx/lease is 5 ms; a run's lease is at least 10 ms",
            2,
        ),
    ] {
        cases.push((
            vec![
                rovers.to_str().unwrap(),
                "-n",
                "2",
                "--goal",
                "sent-r1=t",
                "--zenoh-config",
                config,
            ],
            needle,
            code,
        ));
    }
    for (args, needle, code) in cases {
        let o = Command::new(bin("uplan"))
            .arg("launch")
            .args(&args)
            .args(["--out", out])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(
            !Path::new(out).join("agents.json").exists(),
            "{args:?} started agents"
        );
    }
}

/// A compiled plan file is distributed anew from the domain it holds (and the run's
/// summary says which link lease it ran with: its Zenoh configuration's).
#[test]
fn launch_from_a_plan_file() {
    let s = Scratch::new("launch-unp");
    let unp = s.path("w.unp");
    let o = Command::new(bin("uplan"))
        .args([
            "compile",
            domain("workshop2.dom").to_str().unwrap(),
            "-n",
            "3",
            "-o",
            unp.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // With a Zenoh configuration that sets the link lease, which the summary reports.
    let config = s.file(
        "lease.json5",
        "{ transport: { link: { tx: { lease: 3000 } } } }",
    );
    let mut l = Launch::start(
        "launch-unp-run",
        &[
            unp.to_str().unwrap(),
            "--goal",
            "part-robot2=machined",
            "--ticks",
            "3",
            "--tick-ms",
            "250",
            "--zenoh-config",
            &config,
        ],
        &[],
    );
    let st = l.wait(Duration::from_secs(60));
    assert!(st.success(), "{}", l.stderr());
    for w in l.jsonl("world.jsonl") {
        assert_eq!(w["cost"], w["centralized_cost"], "{w}");
    }
    assert_eq!(l.summary()["levels"], 3);
    assert_eq!(l.summary()["semantics"], "forall");
    assert_eq!(l.summary()["lease_ms"], 3000);
    l.assert_nothing_left();
    // The file holds one compile: another -n or --semantics is refused before any agent
    // starts, not run as a plan the file does not hold.
    for (other, needle) in [
        (["-n", "2"], "compiled for -n 3, not -n 2"),
        (
            ["--semantics", "sequential"],
            "compiled with --semantics forall, not sequential",
        ),
    ] {
        let out = s.path("refused");
        let mut args = vec!["launch", unp.to_str().unwrap(), "--goal"];
        args.extend(["part-robot2=machined", "--out", out.to_str().unwrap()]);
        let o = uplan_tests::uplan(&[args.as_slice(), &other].concat(), "");
        uplan_tests::status(&o, 2, &[needle]);
        assert!(
            !out.join("agents.json").exists(),
            "{other:?} started agents"
        );
    }
}
