//! The fault scenarios: what each injects, into which run, and what it may cost.
//!
//! Three agent trees: `rovers` (r1 over r2), `satellites` (s1 over s2 and s3) and a
//! four-rover chain from `uplan gen` (a1 over a0 and a2, a2 over a3), so that faults hit
//! roots, leaves and a middle agent. Disturbances keep the agents busy, so operators —
//! shared ones too — are executed while faults strike.

use serde_json::Value;
use std::path::Path;
use std::time::Duration;
use uplan_compiler::domain::Domain;
use uplan_tests::domain;
use uplan_tests::invariants::{self, Expect, Row};
use uplan_tests::launch::Launch;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dom {
    Rovers,
    Satellites,
    Chain4,
}

impl Dom {
    /// The domain file (`uplan gen`'s is written into `dir`).
    pub fn file(self, dir: &Path) -> String {
        let f = match self {
            Dom::Rovers => domain("rovers.dom"),
            Dom::Satellites => domain("satellites.dom"),
            Dom::Chain4 => uplan_tests::generated(&dir.join("chain4.dom"), "rovers", 4, "chain"),
        };
        f.display().to_string()
    }

    /// The launch arguments that pose its problem: levels, goal and disturbances.
    pub fn problem(self) -> &'static [&'static str] {
        match self {
            Dom::Rovers => &[
                "-n",
                "4",
                "--goal",
                "sent-r1=t,sent-r2=t",
                "--disturb",
                "0.5",
            ],
            Dom::Satellites => &[
                "-n",
                "3",
                "--goal",
                "image-s1=sent,image-s2=sent,image-s3=taken",
                "--disturb",
                "0.5",
            ],
            Dom::Chain4 => &[
                "-n",
                "2",
                "--goal",
                "sample-a0=sent,sample-a1=sent,sample-a2=sent,sample-a3=sent",
                "--disturb",
                "0.3",
            ],
        }
    }
}

pub struct Scenario {
    pub name: &'static str,
    pub about: &'static str,
    pub dom: Dom,
    pub faults: &'static str,
    pub ticks: u64,
    pub lease_ms: Option<u64>,
    /// Ticks at which every fault has ended (see `launch::faults` in the coordinator).
    pub heal: &'static [u64],
    /// Agents that a process fault may keep from deciding, from a tick on.
    pub down: &'static [(&'static str, u64)],
    /// A scenario's own promise, beyond the common ones.
    pub extra: Option<fn(&Launch, &Domain)>,
}

/// The tick period of every scenario, and each agent's deadline (half of it).
pub const TICK_MS: &str = "100";

/// What a scenario has unless it says otherwise: Zenoh's own lease, no agent kept down, no
/// promise of its own. Every scenario names the other fields itself (`..PLAIN` fills in
/// only these three).
const PLAIN: Scenario = Scenario {
    name: "",
    about: "",
    dom: Dom::Rovers,
    faults: "",
    ticks: 0,
    lease_ms: None,
    heal: &[],
    down: &[],
    extra: None,
};

pub const ALL: &[Scenario] = &[
    Scenario {
        name: "none",
        about: "no faults: the baseline",
        dom: Dom::Rovers,
        faults: "",
        ticks: 16,
        heal: &[],
        ..PLAIN
    },
    Scenario {
        name: "drop-all",
        about: "every agent-to-agent message lost for 5 ticks",
        dom: Dom::Rovers,
        faults: "drop=1@5..9",
        ticks: 16,
        heal: &[10],
        extra: Some(all_fallback_in_5_to_9),
        ..PLAIN
    },
    Scenario {
        name: "drop-30",
        about: "30 % of messages lost for 10 ticks",
        dom: Dom::Satellites,
        faults: "drop=0.3@4..13",
        ticks: 18,
        heal: &[14],
        ..PLAIN
    },
    Scenario {
        name: "delay-15ms",
        about: "15 ms per message: two hops fit the 50 ms deadline",
        dom: Dom::Satellites,
        faults: "delay=15ms@4..13",
        ticks: 18,
        heal: &[14],
        ..PLAIN
    },
    Scenario {
        name: "delay-60ms",
        about: "60 ms per message: choices come after the deadline",
        dom: Dom::Satellites,
        faults: "delay=60ms@4..13",
        ticks: 18,
        heal: &[14],
        ..PLAIN
    },
    Scenario {
        name: "jitter",
        about: "1-30 ms of random delay on a three-level tree",
        dom: Dom::Chain4,
        faults: "delay=1ms..30ms@4..13",
        ticks: 18,
        heal: &[14],
        ..PLAIN
    },
    Scenario {
        name: "dup",
        about: "half the messages sent twice",
        dom: Dom::Rovers,
        faults: "dup=0.5@4..13",
        ticks: 16,
        heal: &[14],
        extra: Some(dup_is_harmless),
        ..PLAIN
    },
    Scenario {
        name: "reorder",
        about: "30 % of messages overtaken by the next on their link",
        dom: Dom::Satellites,
        faults: "reorder=0.3@4..13",
        ticks: 18,
        heal: &[14],
        ..PLAIN
    },
    Scenario {
        name: "one-link",
        about: "s1's choices to s2 lost; s1 and s3 stay coordinated",
        dom: Dom::Satellites,
        faults: "drop=1:s1>s2@4..9",
        ticks: 14,
        heal: &[10],
        extra: Some(only_s2_falls_back),
        ..PLAIN
    },
    Scenario {
        name: "link-both-ways",
        about: "half the messages between a2 and a3 lost",
        dom: Dom::Chain4,
        faults: "drop=0.5:a2<>a3@4..9",
        ticks: 14,
        heal: &[10],
        ..PLAIN
    },
    Scenario {
        name: "kill-restart",
        about: "the middle agent a2 killed, started again 4 ticks later",
        dom: Dom::Chain4,
        faults: "kill=a2@5,restart=a2@9",
        ticks: 14,
        heal: &[9],
        down: &[("a2", 5)],
        ..PLAIN
    },
    Scenario {
        name: "crash-root",
        about: "the root a1 killed and started again at once",
        dom: Dom::Chain4,
        faults: "restart=a1@6",
        ticks: 12,
        heal: &[6],
        down: &[("a1", 6)],
        ..PLAIN
    },
    Scenario {
        name: "kill-leaf",
        about: "the leaf a3 killed for good: its parent decides without it",
        dom: Dom::Chain4,
        faults: "kill=a3@6",
        ticks: 12,
        heal: &[],
        down: &[("a3", 6)],
        extra: Some(parent_stops_waiting_for_a3),
        ..PLAIN
    },
    Scenario {
        name: "stop",
        about: "s2 hung (SIGSTOP) for 6 ticks, lease 250 ms",
        dom: Dom::Satellites,
        faults: "stop=s2@4..9",
        ticks: 14,
        lease_ms: Some(250),
        heal: &[10],
        down: &[("s2", 4)],
        extra: Some(hung_s2_is_detected),
    },
    Scenario {
        name: "stop-from-start",
        about: "r2 hung from tick 0 to 3, lease 250 ms: its link cut, an old tick late",
        dom: Dom::Rovers,
        faults: "stop=r2@0..3",
        ticks: 10,
        lease_ms: Some(250),
        heal: &[4],
        down: &[("r2", 0)],
        extra: None,
    },
    Scenario {
        name: "router-restart",
        about: "the Zenoh router closed and opened again",
        dom: Dom::Rovers,
        faults: "router-restart@8",
        ticks: 14,
        heal: &[8],
        down: &[("r1", 8), ("r2", 8)],
        ..PLAIN
    },
    Scenario {
        name: "mix",
        about: "message faults, a restart, a stop and a router restart in one run",
        dom: Dom::Chain4,
        faults: "drop=0.2@2..6,dup=0.2@2..6,reorder=0.1@2..6,delay=1ms..10ms@2..6,\
                 restart=a0@9,stop=a3@12..14,router-restart@19",
        ticks: 24,
        lease_ms: Some(250),
        heal: &[7, 9, 15, 19],
        down: &[
            ("a0", 9),
            ("a3", 12),
            ("a0", 19),
            ("a1", 19),
            ("a2", 19),
            ("a3", 19),
        ],
        ..PLAIN
    },
];

pub fn by_name(name: &str) -> &'static Scenario {
    ALL.iter().find(|s| s.name == name).expect("a scenario")
}

/// One run of a scenario, its invariants checked.
pub struct Outcome {
    pub row: Row,
    pub summary: Value,
}

/// The first tick any fault of `spec` touches (the scenarios name their windows).
fn first_fault(s: &Scenario) -> u64 {
    s.faults
        .split(',')
        .filter_map(|item| item.rsplit_once('@'))
        .filter_map(|(_, w)| w.split("..").next()?.parse().ok())
        .min()
        .unwrap_or(s.ticks)
}

pub fn run(s: &Scenario, seed: u64, extra_args: &[&str]) -> Outcome {
    let scratch = uplan_tests::Scratch::new(&format!("faults-dom-{}", s.name));
    let dom_file = s.dom.file(&scratch.0);
    let ticks = s.ticks.to_string();
    let seed = seed.to_string();
    let lease = s.lease_ms.map(|l| l.to_string());
    let mut all = vec![dom_file.as_str()];
    all.extend_from_slice(s.dom.problem());
    all.extend(["--ticks", &ticks, "--tick-ms", TICK_MS, "--seed", &seed]);
    if !s.faults.is_empty() {
        all.extend(["--faults", s.faults]);
    }
    if let Some(l) = &lease {
        all.extend(["--lease-ms", l]);
    }
    all.extend_from_slice(extra_args);
    let mut l = Launch::start(&format!("faults-{}", s.name), &all, &[]);
    // Bounded: the ticks, plus compile, join and a margin for a slow machine.
    let st = l.wait(Duration::from_millis(s.ticks * 100 + 30_000));
    assert!(st.success(), "{}: {st}\n{}", s.name, l.stderr());
    // Shown only if a check below fails; the run directory is kept then too.
    eprintln!("--- {} ---\n{}\n{}", s.name, l.stdout(), l.stderr());
    let expect = Expect {
        ticks: s.ticks,
        may_be_down: s.down.to_vec(),
        clean_until: first_fault(s),
        heal: s.heal.to_vec(),
    };
    let (d, row) = check(&l, &dom_file, &expect);
    if let Some(f) = s.extra {
        f(&l, &d);
    }
    l.assert_nothing_left();
    Outcome {
        row,
        summary: l.summary(),
    }
}

/// The record of the ended run `l` of `dom_file` checked by `uplan_tests::invariants`
/// against `expect`: the domain it ran, and its row.
pub fn check(l: &Launch, dom_file: &str, expect: &Expect) -> (Domain, Row) {
    let text = std::fs::read_to_string(dom_file).unwrap();
    let d = uplan_compiler::parse::parse_domain(dom_file, &text).unwrap();
    let row = invariants::check(
        &d,
        &l.jsonl("world.jsonl"),
        &l.jsonl("decisions.jsonl"),
        &l.summary(),
        expect,
    );
    (d, row)
}

fn lines_of<'a>(ds: &'a [Value], agent: &'a str) -> impl Iterator<Item = &'a Value> {
    ds.iter().filter(move |x| x["agent"] == agent)
}

fn all_fallback_in_5_to_9(l: &Launch, _: &Domain) {
    for x in l.jsonl("decisions.jsonl") {
        let t = x["tick"].as_u64().unwrap();
        if (5..=9).contains(&t) {
            assert_eq!(x["mode"], "fallback", "{x}");
        }
    }
    let s = l.summary();
    assert!(s["injected_dropped"].as_u64().unwrap() >= 5, "{s}");
}

fn dup_is_harmless(l: &Launch, _: &Domain) {
    let s = l.summary();
    assert!(s["injected_duplicated"].as_u64().unwrap() > 0, "{s}");
    // Every copy is counted stale by its receiver, and nothing else changes.
    assert_eq!(s["dropped_stale"], s["injected_duplicated"], "{s}");
    assert_eq!(s["coordinated"], s["agent_ticks"], "{s}");
}

fn only_s2_falls_back(l: &Launch, _: &Domain) {
    for x in l.jsonl("decisions.jsonl") {
        let t = x["tick"].as_u64().unwrap();
        let want = if (4..=9).contains(&t) && x["agent"] == "s2" {
            "fallback"
        } else {
            "coordinated"
        };
        assert_eq!(x["mode"], want, "{x}");
    }
}

fn parent_stops_waiting_for_a3(l: &Launch, _: &Domain) {
    let ds = l.jsonl("decisions.jsonl");
    for x in lines_of(&ds, "a2").filter(|x| x["tick"].as_u64().unwrap() >= 7) {
        assert_eq!(x["mode"], "coordinated", "{x}");
        assert_eq!(x["stale_children"], serde_json::json!(["a3"]), "{x}");
    }
}

fn hung_s2_is_detected(l: &Launch, _: &Domain) {
    // Within a lease (250 ms, under 3 ticks) of the stop at tick 4, s1 stops waiting for
    // s2 and is coordinated again with s2's last table standing in.
    let ds = l.jsonl("decisions.jsonl");
    let detected = lines_of(&ds, "s1").any(|x| {
        (5..=8).contains(&x["tick"].as_u64().unwrap())
            && x["mode"] == "coordinated"
            && x["stale_children"] == serde_json::json!(["s2"])
    });
    assert!(
        detected,
        "s1 waited on the hung s2 throughout: {}",
        l.stderr()
    );
}
