//! The scaling command's own parts: its options, the command line it records, the
//! levels and agent counts it takes.

use super::*;
use clap::Parser;
use uplan_compiler::dtree::GroupSplit;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: ScalingArgs,
}

/// `bench scaling` with `options`, as the command line parses them.
fn parsed(options: &[&str]) -> Result<ScalingArgs, clap::Error> {
    let mut all = vec!["scaling"];
    all.extend_from_slice(options);
    Cli::try_parse_from(all).map(|c| c.args)
}

/// The recorded command holds every option that changes the measurement when it is
/// not the default: the pings set the RTT yardstick, the budget and the cap decide
/// what compiles.
#[test]
fn the_recorded_command_holds_every_option_that_measures_otherwise() {
    let line = |options: &[&str]| {
        let a = parsed(options).unwrap();
        super::command_line(&a, &[1, 2], &[1], 5)
    };
    assert_eq!(
        line(&[]),
        "uplan bench scaling --agents 1,2 -n 1 --ticks 5 --coupling none,chain,star \
         --links direct"
    );
    assert_eq!(
        line(&[
            "--pings",
            "50",
            "--compile-budget",
            "0.5",
            "--compile-memory",
            "512",
            "--seed",
            "3"
        ]),
        "uplan bench scaling --agents 1,2 -n 1 --ticks 5 --pings 50 --coupling \
         none,chain,star --seed 3 --compile-budget 0.5 --compile-memory 512 --links direct"
    );
    // --quick sets the pings itself, and cannot be given them.
    assert!(!line(&["--quick"]).contains("--pings"));
    assert!(
        line(&["--compile-budget", "60", "--compile-memory", "4096"])
            .ends_with("--coupling none,chain,star --links direct")
    );
}

/// `--from-json` draws what was measured: every option that measures is refused with
/// it (exit status 2, naming both), where it was ignored.
#[test]
fn from_json_refuses_the_options_that_measure() {
    let from = ["--from-json", "a.json", "--out", "docs"];
    assert!(parsed(&from).is_ok());
    for option in [
        &["--quick"][..],
        &["--agents", "1"],
        &["--coupling", "none"],
        &["--agent-tree", "flat"],
        &["-n", "2"],
        &["--family", "rovers"],
        &["--ticks", "5"],
        &["--tick-ms", "50"],
        &["--json"],
        &["--seed", "1"],
        &["--links", "router"],
        &["--tries", "1"],
        &["--compile-budget", "1"],
        &["--compile-memory", "1"],
        &["--keep-runs", "runs"],
        &["--pings", "10"],
        &["--link-delay", "2ms"],
    ] {
        let mut all = from.to_vec();
        all.extend_from_slice(option);
        let e = parsed(&all)
            .err()
            .unwrap_or_else(|| panic!("{option:?} accepted"));
        assert_eq!(
            e.kind(),
            clap::error::ErrorKind::ArgumentConflict,
            "{option:?}"
        );
        assert_eq!(e.exit_code(), 2);
        let text = e.to_string();
        let named = if option[0] == "-n" {
            "--levels"
        } else {
            option[0]
        };
        assert!(
            text.contains(&format!(
                "'--from-json <FILE>' cannot be used with '{named}"
            )),
            "{text}"
        );
    }
}

#[test]
fn link_delays_need_a_unit_and_are_written_back_as_given() {
    assert_eq!(parse_link_delay("0"), Ok(0));
    assert_eq!(parse_link_delay("2ms"), Ok(2000));
    assert_eq!(parse_link_delay("500us"), Ok(500));
    assert_eq!(parse_link_delay("1.5s"), Ok(1_500_000));
    assert!(parse_link_delay("2").unwrap_err().contains("needs a unit"));
    assert!(parse_link_delay("-1ms").is_err());
    assert_eq!(delay_name(2000), "2ms");
    assert_eq!(delay_name(500), "500us");
    assert_eq!(delay_name(1500), "1500us");
    let mut c = Config {
        family: "rovers".into(),
        coupling: "star".into(),
        agents: 4,
        levels: 1,
        agent_tree: GroupSplit::Balanced,
        link_delay_us: 0,
    };
    assert_eq!(c.label(), "star");
    c.link_delay_us = 2000;
    assert_eq!(c.label(), "star (links +2ms)");
    c.agent_tree = GroupSplit::Flat;
    assert_eq!(c.label(), "star (flat, links +2ms)");
}

#[test]
fn reasons_lose_source_locations_and_log_paths() {
    let why = "uplan launch: exit status: 1: agent 'a9' exited: cannot join Zenoh at \
               tcp/127.0.0.1:1: Unable to connect!  at /root/x/orchestrator.rs:447. \
               (log: /tmp/r/logs/9.log)";
    assert_eq!(
        super::short_reason(why),
        "uplan launch: exit status: 1: agent 'a9' exited: cannot join Zenoh at \
         tcp/127.0.0.1:1: Unable to connect!"
    );
}

/// `--agents` outside 1..=256 is refused with the value and the limit, before any
/// work (the sweep would otherwise start measuring).
#[test]
fn agent_counts_outside_their_limits_are_refused() {
    for (agents, k) in [("1,300", 300), ("0,2", 0)] {
        let a = parsed(&["--agents", agents]).unwrap();
        let e = super::run(&a).unwrap_err();
        assert!(e.is_invalid_input(), "{e}");
        assert_eq!(
            e.to_string(),
            format!("--agents {k}: each K must be between 1 and 256 (as for uplan gen)")
        );
    }
}

#[test]
fn levels_lists_and_ranges() {
    assert_eq!(parse_levels("2"), Ok(vec![2]));
    assert_eq!(parse_levels("1..3"), Ok(vec![1, 2, 3]));
    assert_eq!(parse_levels("3,1,1..2"), Ok(vec![1, 2, 3]));
    assert_eq!(parse_levels("999..=1000").unwrap().len(), 2);
    assert!(parse_levels("0").is_err());
    assert!(parse_levels("3..1").is_err());
    // Above the ceiling, refused with the option and the limit, before anything is
    // listed: 1..4000000000 once took 16 GB.
    for (levels, n) in [
        ("1..1001", 1001),
        ("2,1001", 1001),
        ("1..4000000000", 4_000_000_000u32),
    ] {
        let e = parse_levels(levels).unwrap_err();
        assert_eq!(
            e,
            format!(
                "-n '{levels}': level {n} is too large; levels are at most 1000, each a \
                 series of compiles and runs of its own"
            )
        );
    }
    assert!(parse_levels("x").is_err());
    assert!(parse_levels("").is_err());
}

/// A status reads in the page as it is saved in the JSON: `Status::name` and serde's
/// names are one list.
#[test]
fn a_status_is_named_as_it_is_saved() {
    for s in super::Status::ALL {
        assert_eq!(serde_json::to_value(s).unwrap(), s.name(), "{s:?}");
    }
}
