//! Standard streams that fail: a standard output that cannot be written is exit status 1
//! for every command (and `launch` stops in order, its record whole), a standard error
//! that cannot be written leaves the exit status as the outcome set it, and help and
//! version that cannot be written are exit status 1 too (SPEC §3).

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::process::{Command, Output, Stdio};
use std::time::Duration;
use uplan_tests::launch::Launch;
use uplan_tests::{bin, domain, status, text, uplan, Scratch};

/// The write end of a pipe whose read end is closed already: every write is EPIPE.
fn closed_pipe() -> Stdio {
    let mut reader = Command::new("true")
        .stdin(Stdio::piped())
        .spawn()
        .expect("start true");
    let w = reader.stdin.take().unwrap();
    reader.wait().expect("wait for true");
    Stdio::from(w)
}

/// Run `uplan args` with `stdout` as its standard output.
fn with_stdout(args: &[&str], stdout: Stdio) -> Output {
    Command::new(bin("uplan"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::piped())
        .output()
        .expect("run uplan")
}

#[test]
fn a_failed_write_to_standard_output_is_exit_status_1() {
    let s = Scratch::new("stdout");
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let robot = domain("robot.dom");
    let robot = robot.to_str().unwrap();
    let sat = domain("satellites.dom");
    let sat = sat.to_str().unwrap();
    let unp = s.path("p.unp");
    let unp = unp.to_str().unwrap();
    status(
        &uplan(&["compile", paper, "-n", "2", "-o", unp], ""),
        0,
        &[],
    );
    let out = s.path("again.unp");
    let cases: Vec<Vec<&str>> = vec![
        vec!["stats", unp],
        vec!["stats", unp, "--json"],
        vec!["stats", sat, "-n", "2", "--agents"],
        vec!["stats", sat, "-n", "2", "--agents", "--json"],
        vec![
            "plan", paper, "-n", "2", "--state", "at=a", "--goal", "at=b",
        ],
        vec!["plan", unp, "--state", "at=a", "--goal", "at=b", "--json"],
        vec!["compile", paper, "-n", "2", "-o", out.to_str().unwrap()],
        vec![
            "compile",
            paper,
            "-n",
            "2",
            "-o",
            out.to_str().unwrap(),
            "--json",
        ],
        vec![
            "run", robot, "-n", "2", "--goals", "loc=site", "--ticks", "5",
        ],
        vec![
            "run", robot, "-n", "2", "--goals", "loc=site", "--ticks", "5", "--json",
        ],
        vec![
            "bench",
            "eval",
            unp,
            "--queries",
            "2",
            "--search-budget",
            "0.1",
        ],
        vec![
            "bench",
            "eval",
            unp,
            "--queries",
            "2",
            "--search-budget",
            "0.1",
            "--json",
        ],
        vec!["export", "cnf", unp],
        vec!["gen", "rovers", "--agents", "2"],
    ];
    for args in &cases {
        // A reader that is gone (`uplan ... | true`), and a full disk (`> /dev/full`,
        // opened for writing only: the device is never replaced).
        let full = File::options().write(true).open("/dev/full");
        let outs = [Some(closed_pipe()), full.ok().map(Stdio::from)];
        for (stdout, what) in outs.into_iter().zip(["Broken pipe", "No space left"]) {
            let Some(stdout) = stdout else { continue };
            let o = with_stdout(args, stdout);
            status(&o, 1, &["uplan: standard output: ", what]);
            assert!(
                !text(&o).1.contains("backtrace"),
                "{args:?}: {}",
                text(&o).1
            );
        }
    }
}

/// A standard error that cannot be written does not turn an error into a panic (exit
/// status 101): the status is still the one the error sets, and a command that succeeds
/// still succeeds, its warnings lost.
#[test]
fn a_full_standard_error_keeps_the_exit_status() {
    let Ok(full) = File::options().write(true).open("/dev/full") else {
        return;
    };
    let run = |args: &[&str]| {
        Command::new(bin("uplan"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(full.try_clone().unwrap())
            .status()
            .expect("run uplan")
            .code()
    };
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    // Invalid input: exit 2, its message lost.
    let bad = [
        "plan", paper, "-n", "2", "--state", "at=zz", "--goal", "at=b",
    ];
    assert_eq!(run(&bad), Some(2));
    // A batch with a bad line: each bad line is reported on standard error, then exit 2.
    let s = Scratch::new("full-stderr");
    let queries = s.file("q.jsonl", "{\"state\": {\"at\": \"zz\"}, \"goal\": {}}\n");
    assert_eq!(
        run(&["plan", paper, "-n", "2", "--queries", &queries]),
        Some(2)
    );
    // An unreadable file: exit 1.
    assert_eq!(run(&["stats", "/nonexistent/x.unp"]), Some(1));
    // Success, with progress on standard error: exit 0.
    let out = s.path("coverage");
    let coverage = [
        "bench", "coverage", paper, "--goals", "at=b", "--max-n", "1",
    ];
    let mut args = coverage.to_vec();
    args.extend(["--ticks", "1", "--out", out.to_str().unwrap()]);
    assert_eq!(run(&args), Some(0));
    assert!(out.join("coverage.md").exists());
}

/// `uplan launch`'s line per tick fails as any write to standard output does: the run
/// stops in order (every agent stopped, `summary.json` written and saying why), exit
/// status 1. At the header (`> /dev/full`), and mid-run (`| head -1`).
#[test]
fn launch_stops_in_order_when_standard_output_fails() {
    let rovers = domain("rovers.dom");
    let args = [
        rovers.to_str().unwrap(),
        "-n",
        "3",
        "--goal",
        "sent-r1=t",
        "--ticks",
        "50",
        "--tick-ms",
        "100",
    ];
    let check = |l: &mut Launch, what: &str| {
        let err = l.wait_code(1, Duration::from_secs(30));
        assert!(err.contains("uplan: launch: standard output: "), "{err}");
        assert!(
            err.contains(what) && err.contains("stopped the run"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        l.assert_nothing_left();
        let s = l.summary();
        assert_eq!(s["interrupted"], true, "{s}");
        assert!(s["stdout_error"].as_str().unwrap().contains(what), "{s}");
        // Every tick run is in the record, whole.
        assert_eq!(
            l.jsonl("world.jsonl").len() as u64,
            s["ticks"].as_u64().unwrap()
        );
        s["ticks"].as_u64().unwrap()
    };
    if let Ok(full) = File::options().write(true).open("/dev/full") {
        let mut l = Launch::start_with_stdout("launch-full", &args, full.into());
        assert_eq!(check(&mut l, "No space left"), 0);
    }
    // A reader that takes the header and the first tick's line, then goes.
    let mut l = Launch::start_with_stdout("launch-head", &args, Stdio::piped());
    let mut lines = BufReader::new(l.child.stdout.take().unwrap()).lines();
    for _ in 0..2 {
        lines.next().expect("a line").expect("a line");
    }
    drop(lines);
    let ticks = check(&mut l, "Broken pipe");
    assert!((1..50).contains(&ticks), "{ticks}");
}

/// Help and version that cannot be written are exit status 1, as any other output; clap
/// alone would exit 0 having written nothing. clap's usage errors are still 2.
#[test]
fn help_and_version_that_cannot_be_written_are_exit_status_1() {
    let full = || Stdio::from(File::create("/dev/full").expect("open /dev/full"));
    for args in [
        vec!["plan", "--help"],
        vec!["--help"],
        vec!["launch", "-h"],
        vec!["--version"],
        vec!["help", "plan"],
    ] {
        for stdout in [full(), closed_pipe()] {
            let o = with_stdout(&args, stdout);
            status(&o, 1, &["uplan: standard output: "]);
        }
        let o = with_stdout(&args, Stdio::piped());
        status(&o, 0, &[]);
        assert!(!o.stdout.is_empty(), "{args:?}");
    }
    let o = with_stdout(&["plan", "--bogus"], full());
    status(&o, 2, &["unexpected argument '--bogus'"]);
    let o = with_stdout(&[], full());
    status(&o, 2, &["Usage:"]);
}
