//! The fault-injection suite: real `uplan launch` runs, real agent processes over a real
//! Zenoh router, with faults injected by `--faults` ([`scenarios`]), by a foreign Zenoh
//! client ([`hostile`]), by a client without credentials and by Zenoh's own
//! interceptors ([`access`]).
//!
//! Every scenario's record is checked by `uplan_tests::invariants`: complete, no deadline
//! misses, nothing unsafe, free when nothing fails, coordinated again within 2 ticks of
//! each fault's end.
//!
//! The runs are real-time (100 ms ticks, 50 ms deadlines), so they take turns: a lock
//! keeps two of them from competing for the CPU. The whole suite takes about a minute.
//!
//! By hand:
//!
//! - `cargo test --release -p uplan-tests --test faults -- --ignored faults_doc` runs
//!   every scenario, measures the overhead, and writes `docs/faults.md`;
//! - `... -- --ignored soak` runs long mixed-fault runs (`UPLAN_SOAK_TICKS`, default 600).

mod access;
mod hostile;
mod scenarios;

use scenarios::{by_name, run, Scenario, ALL};
use serde_json::Value;
use std::fmt::Write as _;
use uplan_tests::invariants::p50;
use uplan_tests::root;
pub use uplan_tests::serial;

fn scenario(name: &str) {
    let _g = serial();
    run(by_name(name), 11, &[]);
}

#[test]
fn no_faults() {
    scenario("none");
}
#[test]
fn drop_all() {
    scenario("drop-all");
}
#[test]
fn drop_30() {
    scenario("drop-30");
}
#[test]
fn delay_15ms() {
    scenario("delay-15ms");
}
#[test]
fn delay_60ms() {
    scenario("delay-60ms");
}
#[test]
fn jitter() {
    scenario("jitter");
}
#[test]
fn dup() {
    scenario("dup");
}
#[test]
fn reorder() {
    scenario("reorder");
}
#[test]
fn one_link() {
    scenario("one-link");
}
#[test]
fn link_both_ways() {
    scenario("link-both-ways");
}
#[test]
fn kill_restart() {
    scenario("kill-restart");
}
#[test]
fn crash_root() {
    scenario("crash-root");
}
#[test]
fn kill_leaf() {
    scenario("kill-leaf");
}
#[test]
fn stop() {
    scenario("stop");
}
/// Continued, r2 got the buffered tick 0 and then the world's tick 5, which tick 0 made
/// look forged: it missed tick 5 in about half the runs.
#[test]
fn stop_from_start() {
    scenario("stop-from-start");
}
#[test]
fn router_restart() {
    scenario("router-restart");
}
#[test]
fn mix() {
    scenario("mix");
}

/// Direct links are the default, so the scenarios above run on them. With `--links
/// router` tables and choices go through the router instead, which then carries every
/// message: the same invariants must hold when an agent is killed and restarted, stopped,
/// when the router itself restarts (and takes the tree's edges with it), and when
/// messages are lost.
fn through_the_router(name: &str) {
    let _g = serial();
    run(by_name(name), 11, &["--links", "router"]);
}
#[test]
fn router_links_no_faults() {
    through_the_router("none");
}
#[test]
fn router_links_kill_restart() {
    through_the_router("kill-restart");
}
#[test]
fn router_links_stop() {
    through_the_router("stop");
}
#[test]
fn router_links_router_restart() {
    through_the_router("router-restart");
}
#[test]
fn router_links_drop_30() {
    through_the_router("drop-30");
}

/// A spec that does not parse, names an agent that does not exist, or a link that
/// carries no messages is invalid input: exit status 2, a message that says what is
/// wrong, and nothing started.
#[test]
fn bad_fault_specs_are_refused_before_anything_starts() {
    let s = uplan_tests::Scratch::new("faults-bad");
    let dom = uplan_tests::domain("satellites.dom");
    let out = s.path("run");
    for (faults, needle) in [
        ("drop=2", "'2' is not a probability in [0, 1]"),
        ("delay=20", "needs a unit"),
        (
            "kill=nobody@3",
            "no agent 'nobody' in this domain (agents: s1, s2, s3)",
        ),
        (
            "drop=1:s2>s3",
            "'drop=1:s2>s3': agents 's2' and 's3' exchange no messages",
        ),
        ("stop=s2@5", "stop needs a closed range"),
        (
            "stop=s2@1..1,stop=s2@1..3",
            "'stop=s2@1..3': it overlaps 'stop=s2@1..1'",
        ),
        (
            "stop=s2@2..4,restart=s2@3",
            "agent 's2' is restarted at tick 3, within its stop",
        ),
        ("explode=s1@1", "unknown fault 'explode'"),
    ] {
        let o = std::process::Command::new(uplan_tests::bin("uplan"))
            .arg("launch")
            .arg(&dom)
            .args([
                "-n",
                "2",
                "--goal",
                "image-s1=taken",
                "--faults",
                faults,
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{faults}: {err}");
        assert!(
            err.contains("--faults") && err.contains(needle),
            "{faults}: {err}"
        );
        assert!(!out.join("agents.json").exists(), "{faults} started agents");
    }
}

/// The same seed replays the same message faults: what was dropped, duplicated, delayed
/// and reordered is counted the same in two runs (timing may move a fallback, but not
/// the injector's draws, which follow the messages sent).
#[test]
fn a_seed_replays_its_faults() {
    let _g = serial();
    let s = by_name("drop-all");
    let spec = Scenario {
        faults: "drop=0.3@3..10,dup=0.3@3..10",
        heal: &[11],
        extra: None,
        ..*s
    };
    let a = run(&spec, 5, &[]).summary;
    let b = run(&spec, 5, &[]).summary;
    for k in ["injected_dropped", "injected_duplicated"] {
        assert_eq!(a[k], b[k], "{k}");
    }
}

/// Decision latencies without the fault machinery, and with it armed but idle (an
/// injector drawing for every message, a 250 ms lease with its keep-alives), from
/// interleaved runs, so that both see the same machine.
pub fn overhead(pairs: usize) -> Overhead {
    let base = by_name("none");
    let armed = Scenario {
        faults: "drop=0,dup=0,reorder=0,delay=0ms",
        lease_ms: Some(250),
        ..*base
    };
    let mut o = Overhead::default();
    for _ in 0..pairs {
        let a = run(base, 3, &[]);
        let b = run(&armed, 3, &[]);
        o.off.extend(&a.row.latencies_us);
        o.on.extend(&b.row.latencies_us);
        o.off_runs.push(p50(&a.row.latencies_us));
        o.on_runs.push(p50(&b.row.latencies_us));
        // Nothing fails, so nothing differs: the same ticks, states and costs.
        assert_eq!(b.summary["coordinated"], b.summary["agent_ticks"]);
        for k in [
            "final_state",
            "cost_mismatches",
            "goal_reached_at",
            "messages_sent",
        ] {
            assert_eq!(a.summary[k], b.summary[k], "{k}");
        }
    }
    o.off.sort_unstable();
    o.on.sort_unstable();
    o
}

/// Decision latencies in µs: pooled and sorted, and each run's p50.
#[derive(Default)]
pub struct Overhead {
    pub off: Vec<u64>,
    pub on: Vec<u64>,
    pub off_runs: Vec<u64>,
    pub on_runs: Vec<u64>,
}

/// The fault machinery costs nothing when nothing fails: the same messages (checked in
/// [`overhead`]) and no slower decisions. The pooled p50s of these sub-millisecond
/// latencies differ by up to ±15 % between identical runs on a shared machine (and a
/// guard of 10 % failed on noise alone: 682 against 767 µs), so this one allows 25 % or
/// 100 µs, whichever is more: it catches a fault layer that sleeps, blocks or copies per
/// message, not a few percent. docs/faults.md has the careful measurement.
#[test]
fn idle_fault_machinery_costs_nothing() {
    let _g = serial();
    let o = overhead(3);
    let (a, b) = (p50(&o.off), p50(&o.on));
    assert!(b <= a + (a / 4).max(100), "p50 {a} µs without, {b} µs with");
}

fn pct(part: &Value, whole: &Value) -> String {
    let (p, w) = (part.as_f64().unwrap_or(0.0), whole.as_f64().unwrap_or(1.0));
    format!("{:.0}", 100.0 * p / w.max(1.0))
}

/// The columns *ticks* to *unsafe* of a run's row, from its summary.
fn counts(v: &Value) -> String {
    [
        v["ticks"].to_string(),
        pct(&v["coordinated"], &v["agent_ticks"]),
        pct(&v["fallback"], &v["agent_ticks"]),
        pct(&v["down"], &v["agent_ticks"]),
        pct(&v["coordinated_ticks"], &v["ticks"]),
        v["deadline_misses"].to_string(),
        v["unsafe_actions"].to_string(),
    ]
    .join(" | ")
}

/// The column *dropped m/f/s* of a run's row.
fn dropped(v: &Value) -> String {
    format!(
        "{}/{}/{}",
        v["dropped_malformed"], v["dropped_foreign"], v["dropped_stale"]
    )
}

/// Writes docs/faults.md: every scenario once, and the overhead.
#[test]
#[ignore = "by hand: writes docs/faults.md"]
fn faults_doc() {
    let _g = serial();
    let mut doc = String::from(DOC_HEAD);
    for s in ALL {
        let o = run(s, 11, &[]);
        let v = &o.summary;
        let rec = if o.row.recovery.is_empty() {
            "–".to_string()
        } else {
            o.row
                .recovery
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let faults = if s.faults.is_empty() { "–" } else { s.faults };
        let _ = writeln!(
            doc,
            "| {} | `{}` | {} | {} | {} | {} | {}/{}/{}/{} |",
            s.name,
            faults.replace(',', ", "),
            s.about,
            counts(v),
            rec,
            dropped(v),
            v["injected_dropped"],
            v["injected_duplicated"],
            v["injected_delayed"],
            v["injected_reordered"],
        );
    }
    let v = hostile::foreign_client_run();
    let _ = writeln!(
        doc,
        "| hostile | a foreign Zenoh client | garbage, other runs and plans, stale and \
         far-future ticks, oversized messages and tables, a flood of 20 000 | {} | – | {} | \
         0/0/0/0 |",
        counts(&v),
        dropped(&v),
    );
    let o = overhead(5);
    let (a, b) = (p50(&o.off), p50(&o.on));
    let at = |v: &[u64], p: usize| v[(v.len() * p).div_ceil(100).max(1) - 1];
    let spread = |v: &[u64]| {
        let (lo, hi) = (*v.iter().min().unwrap(), *v.iter().max().unwrap());
        100.0 * (hi - lo) as f64 / lo as f64
    };
    let _ = write!(
        doc,
        "\n## What the machinery costs when nothing fails\n\n\
         Five interleaved pairs of 16-tick `rovers` runs in one session: without `--faults`, \
         and armed but idle with `--faults drop=0,dup=0,reorder=0,delay=0ms --lease-ms 250` \
         (an injector drawing for every message sent, a short lease with its keep-alives). \
         Decision latency from receiving a tick to deciding, all agents:\n\n\
         | | decisions | p50 µs | p90 µs | p50 of each run, µs |\n|---|---|---|---|---|\n\
         | without | {} | {a} | {} | {:?} |\n| armed, idle | {} | {b} | {} | {:?} |\n\n\
         Armed minus without, at p50: {:+.1} %. For scale, the per-run p50s of the runs \
         without faults span {:.0} % among themselves. Both give the same ticks, states, \
         costs and message counts (checked).\n",
        o.off.len(),
        at(&o.off, 90),
        o.off_runs,
        o.on.len(),
        at(&o.on, 90),
        o.on_runs,
        100.0 * (b as f64 - a as f64) / a as f64,
        spread(&o.off_runs),
    );
    doc.push_str(DOC_TAIL);
    std::fs::write(root().join("docs/faults.md"), doc).unwrap();
}

/// Long mixed-fault runs, by hand.
#[test]
#[ignore = "by hand: minutes of real time"]
fn soak() {
    let _g = serial();
    let ticks: u64 = std::env::var("UPLAN_SOAK_TICKS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(600);
    let s = Scenario {
        name: "soak",
        about: "random message faults all along",
        faults: "drop=0.1,dup=0.1,reorder=0.05,delay=0ms..20ms",
        ticks,
        heal: &[],
        extra: None,
        ..*by_name("jitter")
    };
    let o = run(&s, 1, &[]);
    eprintln!("soak: {:?}", o.row);
}

const DOC_HEAD: &str = "# Fault tolerance, measured

Generated by `cargo test --release -p uplan-tests --test faults -- --ignored faults_doc`. \
Do not edit by hand.

Each row is one `uplan launch` run with real agent processes over real Zenoh (an \
embedded router, and direct links between parent and child agents, the default), \
100 ms ticks and a 50 ms deadline per agent, faults injected with `--faults` (the \
language is in `uplan_agent::faults`; process faults strike at the start of their tick). \
Every row passed the suite's checks (`uplan_tests::invariants`): every tick in \
`world.jsonl` and `decisions.jsonl`, no deadline misses, no unsafe actions, the fault-free \
ticks before the first fault equal to the centralized evaluation, and a fully \
coordinated tick within 2 ticks after every fault ends.

Columns, over agent-ticks (one agent in one tick) unless said otherwise:

- *coord.*, *fallback*: decided in that mode, in time; *down*: kept from deciding by an \
injected process fault (killed, stopped, or restarted and not back yet);
- *coord. ticks*: ticks in which every agent decided coordinated on fresh tables;
- *misses*: agents that were up and decided nothing in the tick — always 0;
- *unsafe*: operators the world refused (false precondition, interference, shared \
outside a coordinated decision) — always 0;
- *recovery*: ticks from each fault's end to the next fully coordinated tick;
- *dropped*: malformed/foreign/stale messages received and dropped; *injected*: \
messages dropped/duplicated/delayed/reordered by `--faults`.

| scenario | faults | what | ticks | coord. % | fallback % | down % | coord. ticks % | misses | unsafe | recovery | dropped m/f/s | injected d/u/l/r |
|---|---|---|---|---|---|---|---|---|---|---|---|---|
";

const DOC_TAIL: &str = "
## Naming faults

`uplan launch ... --faults SPEC --seed S`, items joined by commas:

```text
drop=P      [:LINK] [@TICKS]   lose a message with probability P
dup=P       [:LINK] [@TICKS]   send a second copy with probability P
reorder=P   [:LINK] [@TICKS]   hold a message back until the next one on its link has gone
delay=D[..D][:LINK] [@TICKS]   send after D, or uniformly between two bounds (20ms, 1.5s, 500us)
kill=AGENT@T                   SIGKILL the agent at the start of tick T
restart=AGENT@T                start it again at tick T (killing it first if it runs)
stop=AGENT@T1..T2              SIGSTOP at the start of T1, SIGCONT at the start of T2+1
router-restart@T               close the Zenoh router and open it again at tick T
```

`LINK` is `A>B` (what A sends B) or `A<>B`, between a parent and its child; `TICKS` is \
`T`, `T1..T2` (inclusive) or `T1..`; without them a fault acts on every link, all run long. \
A window may end after the run's last tick, at any tick up to 18446744073709551615: the \
fault then lasts to the end. Message faults may overlap, and then compose: each item draws \
for itself, and overlapping delays add up; two stops of one agent may not overlap, nor may \
it be killed or restarted within its stop, or stopped or killed while it is killed. \
Agents are named as in the domain; a backslash takes the next character literally, so \
a name's `,` `=` `:` `@` `<` `>` and `\\` are each written with a backslash before it \
(`kill=a\\,b@3` kills agent `a,b`). A bad spec — an unescaped separator in a name, a lone \
`\\` at the end — is refused with exit status 2 before anything starts. Each agent draws its \
message faults from its own stream, seeded by `--seed` and its index, so a run replays. \
`--lease-ms` (default: the `--zenoh-config` file's, else Zenoh's, 10 s; `summary.json` \
says which) is the Zenoh link lease of the router and the agents: how long a hung agent \
goes unnoticed.

## What summary.json counts

Every agent-tick is exactly one of `coordinated`, `fallback` (a decision of that mode \
reached the world within the tick), `down` (none, from an agent that an injected process \
fault kept from deciding — killed; stopped; restarted, continued or cut off by a router \
restart, until the first tick that starts with its token up since an earlier tick) and \
`missing` (none otherwise). `deadline_misses` is `missing`. `coordinated_ticks` counts the \
ticks in which every agent decided coordinated on fresh tables; `recovery` lists, for every \
tick at which a fault ended with none other active (`healed_at`), the first such tick at \
or after it and before the next fault (`coordinated_at`, null if none) and that fault's \
tick (`next_fault`), and `recovery_ticks_max` the slowest of them, leaving out those the \
next fault cut short (null: one never recovered). `dropped_malformed`, `dropped_foreign`, \
`dropped_stale` count what every process received and dropped; `injected_*` what \
`--faults` did; `withheld_ops` coordinated operators not executed because their \
precondition was false (none ever is). `agent_peak_rss_kib` is each agent's peak resident \
memory (VmHWM, the highest over its processes).

## Hostile clients and access control

The `hostile` row is a foreign Zenoh client that knows the run id and the plan's \
fingerprint: all it sends is dropped and counted, each kind logged once per process, and \
every tick stays coordinated at the centralized cost. What no check can tell from an honest \
message is a well-formed one for the current tick — a forged `Stop` from the world would \
end every agent. That is the router's to refuse: with `--zenoh-config` naming \
`transport/auth/usrpwd` (user, password, and a dictionary file for the router) a client \
without the right credentials cannot open a session at all, and an `access_control` \
policy can let an authenticated observer subscribe but deny it publishing on `uplan/**` \
(the suite's `access` test does both, and sends the forged `Stop` from the observer). \
The same file reaches Zenoh's other interceptors, in the router and every agent: \
`downsampling` a key to 0 Hz is a lost link (the suite drops every choice that way), and \
`low_pass_filter` refuses messages above a size before they travel. \
User/password authentication needs zenoh's `auth_usrpwd` feature, which the workspace \
enables (no new crates; switching it on rebuilt the zenoh crates in about 3 minutes on \
two cores). TLS (`transport_tls`) is not enabled: it pulls in rustls and its certificate \
stack.

## Reading the numbers

- Message faults act only between agents; ticks and decisions (the agents' sensors \
and actuators) are not faulted. A lost table or choice costs one tick of fallback, never \
a missing decision: each agent decides alone at its deadline.
- A killed agent's parent stops waiting as soon as the agent's liveliness token goes \
(a few ms after SIGKILL) and decides with the child's last table standing in; a hung \
one (SIGSTOP) is noticed after one Zenoh lease (`--lease-ms`), fallbacks until then.
- A restarted agent, or one continued after a stop, is back as soon as its Zenoh link \
and token are: it waits for the next tick and needs no other resynchronisation. It is \
`down` in the tick it comes back in.
- After a router restart every agent reconnects by itself (20 ms retry period) and \
declares its subscriptions and token again; the world does the same on the new router.
";
