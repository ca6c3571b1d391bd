//! The edges of what `uplan` reads: count options of 0 or past their ceiling, options
//! that do not apply, bad Zenoh configurations, paths and names with odd characters —
//! each a clear message and the documented exit status (SPEC §3), never a panic. Names
//! that hold a list's separators are written with a backslash escape, in `--state` and in
//! `--faults`. Where outputs go and what an interrupted or failed run leaves of them is
//! `outputs.rs`; standard streams that fail, `streams.rs`.

use std::path::Path;
use std::time::Duration;
use uplan_tests::launch::Launch;
use uplan_tests::{domain, status, text, uplan, Scratch};

#[test]
fn compile_takes_a_domain_never_a_plan_file() {
    let s = Scratch::new("compile-unp");
    let unp = s.path("paper-2.unp");
    let unp = unp.to_str().unwrap();
    let paper = domain("paper.dom");
    status(
        &uplan(
            &["compile", paper.to_str().unwrap(), "-n", "2", "-o", unp],
            "",
        ),
        0,
        &[],
    );
    let x = s.path("x.unp");
    for args in [
        vec!["compile", unp],
        vec!["compile", unp, "-o", x.to_str().unwrap()],
    ] {
        status(
            &uplan(&args, ""),
            2,
            &["compile needs a domain file, not a plan file (.unp"],
        );
    }
    assert!(!x.exists());
    // A plan file under another name is read as one by what it begins with: `plan`
    // answers from it (it said "a domain needs -n LEVELS", and with -n "not valid
    // UTF-8"), and `compile` refuses it. Its first bytes alone, without the whole tag,
    // are read as a domain, and refused as one.
    let bin = s.path("paper-2.bin");
    std::fs::copy(unp, &bin).unwrap();
    let bin = bin.to_str().unwrap();
    let o = uplan(&["plan", bin, "--state", "at=a", "--goal", "at=b"], "");
    status(&o, 0, &[]);
    assert!(
        text(&o).0.starts_with("plan of cost 1 in 2 levels"),
        "{:?}",
        text(&o)
    );
    status(
        &uplan(&["compile", bin, "-n", "2"], ""),
        2,
        &["compile needs a domain file, not a plan file"],
    );
    let bytes = std::fs::read(unp).unwrap();
    let head = s.path("head.bin");
    std::fs::write(&head, &bytes[..30]).unwrap();
    let head = head.to_str().unwrap();
    status(
        &uplan(
            &["plan", head, "-n", "2", "--state", "at=a", "--goal", "at=b"],
            "",
        ),
        2,
        &["head.bin:1:1: not valid UTF-8"],
    );
    let help = text(&uplan(&["compile", "--help"], "")).0;
    let input = help.lines().find(|l| l.contains("<INPUT>  ")).unwrap_or("");
    assert!(input.contains("not a .unp"), "{help}");
}

#[test]
fn counts_of_zero_are_refused() {
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let rovers = domain("rovers.dom").to_str().unwrap().to_string();
    for args in [
        vec!["bench", "eval", paper, "-n", "2", "--queries", "0"],
        vec!["bench", "eval", paper, "-n", "2", "--tries", "0"],
        vec!["bench", "report", "--queries", "0"],
        vec!["bench", "table1", "--tries", "0"],
        vec!["bench", "agents", "--tries", "0"],
        vec!["bench", "coverage", "--tries", "0"],
        vec!["bench", "coverage", "--ticks", "0"],
        vec!["run", paper, "-n", "1", "--goals", "at=b", "--ticks", "0"],
        vec!["bench", "scaling", "--tries", "0"],
        vec!["compile", paper, "-n", "2", "--tries", "0"],
        // Accepted, it failed after the agents had started, with exit status 1.
        vec![
            "launch",
            &rovers,
            "-n",
            "2",
            "--goal",
            "sent-r1=t",
            "--join-timeout-ms",
            "0",
        ],
    ] {
        let o = uplan(&args, "");
        status(&o, 2, &["invalid value '0'", "must be at least 1"]);
    }
    let o = uplan(&["bench", "scaling", "--pings", "5"], "");
    status(&o, 2, &["--pings", "must be at least 10"]);
}

/// A negative number given as an option's value reaches that option's own check: clap
/// had read `-0.1` as an unknown flag `-0` ("unexpected argument '-0' found").
#[test]
fn negative_values_meet_their_options_check() {
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let run = ["run", paper, "-n", "1", "--goals", "at=b"];
    for (args, needles) in [
        (
            [&run[..], &["--disturb", "-0.1"]].concat(),
            &["--disturb must be a probability between 0 and 1, not -0.1"][..],
        ),
        (
            [&run[..], &["--ticks", "-1"]].concat(),
            &["invalid value '-1' for '--ticks <TICKS>'"],
        ),
        (
            vec!["gen", "rovers", "--agents", "-1"],
            &["invalid value '-1' for '--agents <AGENTS>'"],
        ),
        (
            vec!["bench", "scaling", "--agents", "-2"],
            &["invalid value '-2' for '--agents"],
        ),
    ] {
        let o = uplan(&args, "");
        status(&o, 2, needles);
        assert!(!text(&o).1.contains("unexpected argument"), "{args:?}");
    }
}

/// Counts beyond their ceiling are refused, naming the option, the value and the limit,
/// before anything is allocated for them (a billion tries or a hundred trillion queries
/// was an out-of-memory abort, exit status 134).
#[test]
fn counts_above_their_ceiling_are_refused() {
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let rovers = domain("rovers.dom");
    let rovers = rovers.to_str().unwrap();
    let plan = [
        "plan", paper, "-n", "2", "--state", "at=a", "--goal", "at=b",
    ];
    let huge = "1000000000";
    let cases = vec![
        [&plan[..], &["--tries", huge]].concat(),
        vec!["compile", paper, "-n", "2", "--tries", huge],
        vec!["bench", "eval", paper, "-n", "2", "--tries", huge],
        vec!["bench", "table1", "--tries", huge],
        vec!["bench", "agents", "--tries", huge],
        vec!["bench", "coverage", "--tries", huge],
        vec!["bench", "scaling", "--tries", huge],
        vec![
            "launch",
            rovers,
            "-n",
            "2",
            "--goal",
            "sent-r1=t",
            "--tries",
            huge,
        ],
    ];
    for c in &cases {
        let o = uplan(c, "");
        status(
            &o,
            2,
            &[
                &format!("invalid value '{huge}' for '--tries"),
                "must be at most 1000000",
            ],
        );
    }
    for args in [
        vec![
            "bench",
            "eval",
            paper,
            "-n",
            "2",
            "--queries",
            "99999999999999",
            "--search-budget",
            "1",
        ],
        vec!["bench", "report", "--queries", "1000001"],
    ] {
        let o = uplan(&args, "");
        status(&o, 2, &["for '--queries", "must be at most 1000000"]);
    }
    // The ceiling itself is allowed: it is the user's to ask for.
    let o = uplan(
        &[
            "bench",
            "eval",
            paper,
            "-n",
            "1",
            "--queries",
            "1000000",
            "--search-budget",
            "0",
        ],
        "",
    );
    status(&o, 0, &[]);
    for help in [vec!["plan", "--help"], vec!["bench", "eval", "--help"]] {
        let (out, _) = text(&uplan(&help, ""));
        assert!(out.contains("1 to 1000000"), "{help:?}: {out}");
    }
}

/// `launch`'s tick and deadline: each refusal names the option at fault and its real
/// limits. A short tick was blamed on the --deadline-ms the user never gave, and a long
/// one on it too, for a 32-bit cap that no message mentioned.
#[test]
fn launch_tick_and_deadline_limits_name_the_option_at_fault() {
    let rovers = domain("rovers.dom");
    let rovers = rovers.to_str().unwrap();
    let launch = |extra: &[&str]| {
        let mut args = vec!["launch", rovers, "-n", "2", "--goal", "sent-r1=t"];
        args.extend(extra);
        uplan(&args, "")
    };
    for (extra, needles) in [
        (
            vec!["--tick-ms", "1"],
            vec!["invalid value '1' for '--tick-ms", "must be at least 2"],
        ),
        (
            vec!["--tick-ms", "0"],
            vec!["invalid value '0' for '--tick-ms", "must be at least 2"],
        ),
        (
            vec!["--tick-ms", "99999999999"],
            vec![
                "invalid value '99999999999' for '--tick-ms",
                "must be at most 86400000",
            ],
        ),
        (
            vec!["--deadline-ms", "0"],
            vec!["invalid value '0' for '--deadline-ms", "must be at least 1"],
        ),
        (
            vec!["--tick-ms", "100", "--deadline-ms", "100"],
            vec!["--deadline-ms 100 must be less than --tick-ms (100): between 1 and 99"],
        ),
    ] {
        let o = launch(&extra);
        status(&o, 2, &needles);
        let err = text(&o).1;
        if extra.len() == 2 && extra[0] == "--tick-ms" {
            assert!(!err.contains("deadline"), "{extra:?}: {err}");
        }
    }
}

/// Limits below what an option allows are refused, naming the option, the value and the
/// limit, never raised to it in silence; so are options that `--quick` replaces.
#[test]
fn limits_below_their_floor_are_refused_not_raised() {
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    for (args, needles) in [
        (
            vec!["bench", "scaling", "--compile-budget", "0"],
            vec!["invalid value '0'", "--compile-budget", "more than 0 s"],
        ),
        (
            vec!["bench", "scaling", "--compile-budget=-1"],
            vec!["invalid value '-1'", "--compile-budget", "more than 0 s"],
        ),
        (
            vec!["bench", "scaling", "--compile-budget", "inf"],
            vec!["invalid value 'inf'", "--compile-budget", "finite"],
        ),
        (
            vec!["bench", "scaling", "--compile-budget", "1e300"],
            vec![
                "invalid value '1e300'",
                "--compile-budget",
                "at most 1000000000 s",
            ],
        ),
        (
            vec!["bench", "scaling", "--compile-memory", "0"],
            vec!["invalid value '0'", "--compile-memory", "at least 1"],
        ),
        (
            vec!["bench", "scaling", "--tick-ms", "1"],
            vec!["invalid value '1'", "--tick-ms", "at least 2"],
        ),
        (
            vec!["bench", "eval", paper, "-n", "2", "--search-budget=-1"],
            vec!["invalid value '-1'", "--search-budget", "at least 0 s"],
        ),
        (
            vec!["bench", "scaling", "--quick", "--ticks", "50"],
            vec!["'--quick' cannot be used with '--ticks"],
        ),
        (
            vec!["bench", "scaling", "--quick", "--pings", "500"],
            vec!["'--quick' cannot be used with '--pings"],
        ),
    ] {
        status(&uplan(&args, ""), 2, &needles);
    }
    // A small budget is honoured, not refused: the run goes on to its next check.
    let o = uplan(
        &[
            "bench",
            "scaling",
            "--compile-budget",
            "0.5",
            "--compile-memory",
            "16",
            "--family",
            "nope",
        ],
        "",
    );
    status(&o, 2, &["unknown domain family 'nope'"]);
}

/// `--seed`, `--tries` and `--keep-zero-leaves` shape a compile: with a plan file, which
/// is compiled already, each is refused by name rather than ignored (before, `uplan stats
/// p.unp --tries 9` answered as if it had not been given). `--prune-unselected` still
/// applies, and a domain still takes all of them.
#[test]
fn compile_options_with_a_plan_file_are_refused() {
    let s = Scratch::new("unp-options");
    let paper = domain("paper.dom");
    let plan = s.path("p.unp");
    let plan = plan.to_str().unwrap();
    status(
        &uplan(
            &["compile", paper.to_str().unwrap(), "-n", "2", "-o", plan],
            "",
        ),
        0,
        &[],
    );
    let query = ["--state", "at=a", "--goal", "at=b"];
    for option in [
        &["--seed", "3"][..],
        &["--tries", "9"],
        &["--keep-zero-leaves"],
    ] {
        for cmd in [
            &["stats", plan][..],
            &["plan", plan],
            &["export", "nnf", plan],
        ] {
            let mut args = cmd.to_vec();
            args.extend(option);
            if cmd[0] == "plan" {
                args.extend(query);
            }
            let o = uplan(&args, "");
            status(
                &o,
                2,
                &[&format!("{} shapes a compile", option[0]), "p.unp"],
            );
        }
        let mut args = vec!["stats", paper.to_str().unwrap(), "-n", "2"];
        args.extend(option);
        status(&uplan(&args, ""), 0, &[]);
    }
    status(&uplan(&["stats", plan, "--prune-unselected"], ""), 0, &[]);
}

#[test]
fn export_options_belong_to_their_format() {
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let base = ["-n", "2"];
    for (format, extra, arg) in [
        ("cnf", vec!["--state", "at=a", "--goal", "at=b"], "--state"),
        ("nnf", vec!["--state", "at=a", "--goal", "at=b"], "--state"),
        ("cnf", vec!["--labels", "l.json"], "--labels"),
        ("dot", vec!["--labels", "l.json"], "--labels"),
    ] {
        let mut args = vec!["export", format, paper];
        args.extend(base);
        args.extend(&extra);
        let o = uplan(&args, "");
        status(&o, 2, &[&format!("unexpected argument '{arg}'")]);
        let help = text(&uplan(&["export", format, "--help"], "")).0;
        assert!(!help.contains(arg), "{format}: {help}");
    }
    let o = uplan(
        &[
            "export", "dot", paper, "-n", "2", "--state", "at=a", "--goal", "at=b",
        ],
        "",
    );
    status(&o, 0, &[]);
    assert!(text(&o).0.contains("digraph"), "{:?}", text(&o));
}

#[test]
fn zenoh_configurations_unreadable_or_bad() {
    let s = Scratch::new("zenoh-config");
    let rovers = domain("rovers.dom");
    let rovers = rovers.to_str().unwrap();
    let launch = |config: &str| {
        uplan(
            &[
                "launch",
                rovers,
                "-n",
                "5",
                "--ticks",
                "2",
                "--goal",
                "sent-r1=t",
                "--zenoh-config",
                config,
            ],
            "",
        )
    };
    let missing = s.path("missing.json5");
    let o = launch(missing.to_str().unwrap());
    status(&o, 1, &["missing.json5", "No such file or directory"]);
    let bad = s.file("bad.json5", "{bad");
    let unreadable = text(&o).1;
    let o = launch(&bad);
    status(&o, 2, &["bad.json5: bad Zenoh configuration"]);
    // What Zenoh says of a value: the message and its place, not a debug dump.
    let endpoint = s.file("endpoint.json5", r#"{ connect: { endpoints: ["bogus"] } }"#);
    let dumped = launch(&endpoint);
    status(
        &dumped,
        2,
        &[
            "endpoint.json5: bad Zenoh configuration: line 1, column 26: Endpoints must be \
           of the form <protocol>/<address>[?<metadata>][#<config>]: bogus\n",
        ],
    );
    for err in [unreadable, text(&o).1, text(&dumped).1] {
        assert!(!err.contains(".rs:"), "a source location: {err}");
        assert!(!err.contains("Message {"), "a debug dump: {err}");
    }
}

/// Two agents whose names hold a list's separators: `a,b` and `r\1`.
const ODD_AGENTS: &str = r"(make-var :name p :values (f t) :agent a,b)
(make-var :name q :values (f t) :agent r\1)
(make-op :name set-p :prec (p=f) :post (p=t))
(make-op :name set-q :prec (q=f) :post (q=t))
";

#[test]
fn a_value_with_a_comma_is_named_with_a_backslash() {
    let s = Scratch::new("names-plan");
    let dom = s.file(
        "comma.dom",
        r"(make-var :name x :values (a,b c\d))
          (make-op :name go[a,b->c\d] :prec (x=a,b) :post (x=c\d))",
    );
    let plan = |state: &str, goal: &str| {
        let args = [
            "plan", &dom, "-n", "1", "--state", state, "--goal", goal, "--json",
        ];
        uplan(&args, "")
    };
    let o = plan(r"x=a\,b", r"x=c\\d");
    status(&o, 0, &[]);
    let answer: serde_json::Value = serde_json::from_str(&text(&o).0).expect("a JSON answer");
    assert_eq!(
        answer,
        serde_json::json!({"status": "plan", "cost": 1, "levels": [[r"go[a,b->c\d]"]]})
    );
    // Unescaped, the comma separates; a message shows a name as it is typed.
    status(&plan("x=a,b", r"x=c\\d"), 2, &["state: 'b' is not V=C"]);
    status(
        &plan(r"x=a\,b", r"x=a\,c"),
        2,
        &[r"goal: unknown value 'a\,c' for variable 'x' (values: a\,b c\\d)"],
    );
    status(
        &plan(r"x=a\,b", r"x=c\"),
        2,
        &[r"goal: a lone '\' at character 4 escapes nothing"],
    );
}

#[test]
fn a_fault_names_an_agent_with_a_comma_escaped() {
    let s = Scratch::new("names-faults");
    let dom = s.file("odd.dom", ODD_AGENTS);
    let args = |faults: &'static str| {
        let mut a = vec![dom.as_str(), "-n", "1", "--ticks", "3", "--tick-ms", "100"];
        a.extend([
            "--state", "p=f,q=f", "--goal", "p=t,q=t", "--faults", faults,
        ]);
        a
    };
    // Refused before anything starts: the unescaped comma ends the item, and `r1` is no
    // agent (the message names the agents as a spec writes them).
    let refused = |faults, needle| {
        let mut a = vec!["launch"];
        a.extend(args(faults));
        status(&uplan(&a, ""), 2, &[needle]);
    };
    refused("kill=a,b@2", "'kill=a': kill needs a tick");
    refused(
        r"kill=r1@2",
        r"no agent 'r1' in this domain (agents: a\,b, r\\1)",
    );
    let mut l = Launch::start("names-launch", &args(r"kill=a\,b@2"), &[]);
    let st = l.wait(Duration::from_secs(60));
    assert!(st.success(), "{st}\n{}", l.stderr());
    let summary = l.summary();
    assert_eq!(summary["agents"], serde_json::json!(["a,b", r"r\1"]));
    // Agent a,b was killed at the start of the last tick, and down in it.
    assert_eq!(summary["down"], 1, "{summary}");
    assert!(
        l.stderr().contains(r"fault at tick 2: killed agent 'a\,b'"),
        "{}",
        l.stderr()
    );
    // The header and the tick lines name agents as a spec writes them, too.
    let out = l.stdout();
    assert!(
        out.contains(r"2 agents [a\,b (root), r\\1 < a\,b]"),
        "{out}"
    );
    assert!(out.contains(r"  a\,b: "), "{out}");
    // And so do the agents' own logs.
    let logs: String = std::fs::read_dir(l.out.join("logs"))
        .unwrap()
        .map(|e| std::fs::read_to_string(e.unwrap().path()).unwrap_or_default())
        .collect();
    assert!(logs.contains(r"a\,b: joined run"), "{logs}");
    assert!(logs.contains(r"r\\1: joined run"), "{logs}");
    l.assert_nothing_left();
}

/// A path that holds a control character is named in a message with it escaped, so that
/// an ESC in a file name cannot reach the terminal: an input that is missing or does not
/// parse, and the -o, --queries, --out and --zenoh-config paths.
#[test]
fn paths_in_messages_show_their_control_characters_escaped() {
    let s = Scratch::new("control-paths");
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let rovers = domain("rovers.dom");
    let rovers = rovers.to_str().unwrap();
    let missing = s.path("no\x1b[31mpe.dom");
    let missing = missing.to_str().unwrap();
    let bad = s.file("bad\x07.dom", "(\n");
    let out = s.path("dir\x1b").join("x.cnf");
    let queries = s.path("q\x1b.jsonl");
    // Under a regular file: no directory can be made there.
    let run_out = Path::new(&s.file("file", "")).join("out\x1b");
    let zenoh = s.path("z\x1b.json5");
    let query = ["--state", "at=a", "--goal", "at=b"];
    for (args, code, needle) in [
        (vec!["plan", missing, "-n", "1"], 1, r"no\u{1b}[31mpe.dom: "),
        (vec!["plan", &bad, "-n", "1"], 2, r"bad\u{7}.dom:1:1: "),
        (
            vec![
                "export",
                "cnf",
                paper,
                "-n",
                "1",
                "-o",
                out.to_str().unwrap(),
            ],
            1,
            r"dir\u{1b}/x.cnf: ",
        ),
        (
            vec![
                "plan",
                paper,
                "-n",
                "1",
                "--queries",
                queries.to_str().unwrap(),
            ],
            1,
            r"q\u{1b}.jsonl: ",
        ),
        (
            vec![
                "run",
                paper,
                "-n",
                "1",
                "--goals",
                "at=b",
                "--out",
                run_out.to_str().unwrap(),
            ],
            1,
            r"file/out\u{1b}: ",
        ),
        (
            vec![
                "launch",
                rovers,
                "-n",
                "2",
                "--goal",
                "sent-r1=t",
                "--zenoh-config",
                zenoh.to_str().unwrap(),
            ],
            1,
            r"z\u{1b}.json5: ",
        ),
    ] {
        let mut args = args;
        if args[0] == "plan" && !args.contains(&"--queries") {
            args.extend(query);
        }
        let o = uplan(&args, "");
        status(&o, code, &[needle]);
        let err = text(&o).1;
        assert!(!err.contains(['\x1b', '\x07']), "{args:?}: {err}");
    }
}

/// Names that hold a control character are shown with it escaped in the text meant for a
/// terminal — a plan's operators, `stats`' domain name — and as they are in JSON, where
/// the escape is JSON's own.
#[test]
fn names_in_text_output_show_their_control_characters_escaped() {
    let s = Scratch::new("control-names");
    let dom = s.file(
        "esc.dom",
        "(domain d\x1b[2J)\n(make-op :name go\x1b[31m :prec (x=a) :post (x=b))\n",
    );
    let o = uplan(
        &["plan", &dom, "-n", "1", "--state", "x=a", "--goal", "x=b"],
        "",
    );
    status(&o, 0, &[]);
    let out = text(&o).0;
    assert!(out.contains(r"level 0: go\u{1b}[31m"), "{out}");
    assert!(!out.contains('\x1b'), "{out}");
    let o = uplan(&["stats", &dom, "-n", "1"], "");
    status(&o, 0, &[]);
    let out = text(&o).0;
    assert!(out.contains(r"d\u{1b}[2J (1 variable,"), "{out}");
    let o = uplan(
        &[
            "plan", &dom, "-n", "1", "--state", "x=a", "--goal", "x=b", "--json",
        ],
        "",
    );
    let answer: serde_json::Value = serde_json::from_str(&text(&o).0).unwrap();
    assert_eq!(answer["levels"][0][0], "go\x1b[31m");
    assert!(!text(&o).0.contains('\x1b'), "JSON escapes it");
}

/// clap's own usage errors quote a bad value as typed and, on a terminal (here forced by
/// CLICOLOR_FORCE), wrote an ESC in it raw among its colours. With a control character
/// in an argument the message is plain, that ESC left out; otherwise clap's colours stay.
#[test]
fn usage_errors_never_echo_a_typed_escape() {
    let paper = domain("paper.dom");
    let run = |levels: &str| {
        let o = std::process::Command::new(uplan_tests::bin("uplan"))
            .args(["plan", paper.to_str().unwrap(), "-n", levels])
            .env("CLICOLOR_FORCE", "1")
            .output()
            .expect("run uplan");
        assert_eq!(o.status.code(), Some(2));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = run("1\x1b[31m");
    assert!(err.contains("invalid value '1' for '--levels"), "{err:?}");
    assert!(!err.contains('\x1b'), "{err:?}");
    let err = run("x");
    assert!(err.contains('\x1b'), "clap's colours: {err:?}");
}

/// `launch --port 0` picks a free port as the default does; it listened on port 0, which
/// no agent could reach, and failed after the join timeout.
#[test]
fn launch_port_0_picks_a_free_port() {
    let rovers = domain("rovers.dom");
    let args = [
        rovers.to_str().unwrap(),
        "-n",
        "2",
        "--goal",
        "sent-r1=t",
        "--ticks",
        "3",
        "--port",
        "0",
    ];
    let mut l = Launch::start("port-0", &args, &[]);
    let st = l.wait(Duration::from_secs(60));
    assert!(st.success(), "{st}\n{}", l.stderr());
    let out = l.stdout();
    assert!(out.contains("router tcp/127.0.0.1:"), "{out}");
    assert!(!out.contains("router tcp/127.0.0.1:0,"), "{out}");
    let help = text(&uplan(&["launch", "--help"], "")).0;
    assert!(help.contains("default, or 0: a free one"), "{help}");
}

/// A `--port` that another process listens on is exit status 1 with one line that says
/// so, not Zenoh's WARN beside it naming its own source files (`.../tcp.rs:61`).
#[test]
fn launch_on_a_port_in_use_says_so_alone() {
    let s = Scratch::new("port-in-use");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let rovers = domain("rovers.dom");
    let out = s.path("run");
    let o = uplan(
        &[
            "launch",
            rovers.to_str().unwrap(),
            "-n",
            "2",
            "--goal",
            "sent-r1=t",
            "--ticks",
            "2",
            "--port",
            &port,
            "--out",
            out.to_str().unwrap(),
        ],
        "",
    );
    status(
        &o,
        1,
        &[&format!(
            "uplan: launch: cannot start the Zenoh router on 127.0.0.1:{port}: Address already in use"
        )],
    );
    let err = text(&o).1;
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!err.contains("WARN") && !err.contains(".rs:"), "{err}");
    drop(taken);
}

/// One of a thing is singular in every text summary: `run`'s ticks, edges and goals
/// achieved, as `plan`'s levels and `stats`' variables are.
#[test]
fn run_text_counts_in_english() {
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let run = |ticks: &str| {
        let o = uplan(
            &["run", paper, "-n", "1", "--goals", "at=b", "--ticks", ticks],
            "",
        );
        status(&o, 0, &[]);
        text(&o).0
    };
    let one = run("1");
    assert!(one.contains("edges): 1 tick, disturbance"), "{one}");
    assert!(one.contains("at=b  — achieved 1 time\n"), "{one}");
    let two = run("2");
    assert!(two.contains("edges): 2 ticks, disturbance"), "{two}");
    assert!(two.contains("at=b  — achieved 2 times\n"), "{two}");
}
