//! The `uplan` command line as a user meets it: the paper's worked example, JSON output,
//! query batches, and bad input of every kind the issue lists — each a clear message and
//! the documented exit status (SPEC §3), never a panic.

use serde_json::Value;
use std::process::Output;
use uplan_tests::{domain, text, uplan, Scratch};

/// Assert exit status 2 and a message containing every one of `needles`.
fn invalid(o: Output, needles: &[&str]) {
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "stdout: {out}\nstderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

const PAPER: &str = "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
                     (make-op :name do[b->a] :prec (at=b) :post (at=a))\n";

#[test]
fn papers_worked_example() {
    let d = domain("paper.dom");
    let d = d.to_str().unwrap();
    let o = uplan(
        &[
            "plan", d, "-n", "2", "--state", "at=a", "--goal", "at=b", "--json",
        ],
        "",
    );
    assert!(o.status.success(), "{:?}", text(&o));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "plan");
    assert_eq!(v["cost"], 1);
    assert_eq!(v["levels"], serde_json::json!([["do[a->b]"], []]));
    // Human-readable form says the same.
    let o = uplan(
        &["plan", d, "-n", "2", "--state", "at=a", "--goal", "at=b"],
        "",
    );
    assert!(text(&o).0.contains("level 0: do[a->b]"));
    // Both engines agree.
    let o = uplan(
        &[
            "plan", d, "-n", "2", "--state", "at=a", "--goal", "at=b", "--json", "--engine",
            "search",
        ],
        "",
    );
    let w: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v, w);
}

#[test]
fn compile_then_plan_from_the_file() {
    let s = Scratch::new("cli-compile");
    let dom = s.file("paper.dom", PAPER);
    let unp = s.path("paper.unp");
    let unp = unp.to_str().unwrap();
    let o = uplan(&["compile", &dom, "-n", "3", "-o", unp], "");
    assert!(o.status.success(), "{:?}", text(&o));
    let o = uplan(&["stats", unp, "--json"], "");
    let st: Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["nodes", "edges", "clauses", "max_separator", "compile_ms"] {
        assert!(st[k].is_number(), "stats lacks {k}: {st}");
    }
    assert_eq!(st["levels"], 3);
    // A plan file is known by its extension in any case.
    let upper = s.path("PAPER.UNP");
    std::fs::copy(unp, &upper).unwrap();
    let o = uplan(&["stats", upper.to_str().unwrap(), "--json"], "");
    let up: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(up["nodes"], st["nodes"], "{:?}", text(&o));
    let queries = "{\"state\": {\"at\": \"b\"}, \"goal\": {\"at\": \"a\"}}\n\
                   {\"state\": {\"at\": \"b\"}, \"goal\": {\"at\": \"q\"}}\n\
                   not json\n\
                   {\"state\": {}, \"goal\": {}}\n\
                   {\"state\": {\"at\": \"a\"}, \"goal\": {}}\n";
    let o = uplan(&["plan", unp, "--queries", "-"], queries);
    // Some lines were malformed: exit 2, but every line got its answer, in order.
    assert_eq!(o.status.code(), Some(2));
    let lines: Vec<Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5);
    assert_eq!(lines[0]["status"], "plan");
    assert_eq!(lines[0]["levels"].as_array().unwrap().len(), 3);
    assert_eq!(lines[1]["status"], "error");
    assert!(lines[1]["error"]
        .as_str()
        .unwrap()
        .contains("unknown value 'q'"));
    assert_eq!(lines[2]["status"], "error");
    assert_eq!(lines[3]["status"], "error");
    assert!(lines[3]["error"].as_str().unwrap().contains("missing at"));
    assert_eq!(lines[4]["cost"], 0);
    // A wrong -n or --semantics for a compiled file is refused.
    invalid(
        uplan(&["stats", unp, "-n", "2"], ""),
        &["compiled for -n 3"],
    );
    let semantics = "compiled with --semantics forall, not sequential";
    for args in [
        vec!["stats", unp],
        vec!["plan", unp, "--state", "at=a", "--goal", "at=b"],
        vec!["run", unp, "--goals", "at=b", "--ticks", "1"],
    ] {
        let o = uplan(
            &[args.as_slice(), &["--semantics", "sequential"]].concat(),
            "",
        );
        invalid(o, &[semantics]);
    }
}

#[test]
fn unreachable_goals_are_answers_not_errors() {
    let s = Scratch::new("cli-unreach");
    let dom = s.file("one-way.dom", "(make-op :name go :prec (x=a) :post (x=b))");
    let o = uplan(
        &[
            "plan", &dom, "-n", "2", "--state", "x=b", "--goal", "x=a", "--json",
        ],
        "",
    );
    assert_eq!(o.status.code(), Some(0));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v, serde_json::json!({"status": "unreachable"}));
}

#[test]
fn bad_domains_name_file_line_and_column() {
    let s = Scratch::new("cli-bad-domain");
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "unbalanced.dom",
            "(make-op :name o\n  :post (x=a)\n",
            &["unbalanced.dom:1:1:", "never closed"],
        ),
        (
            "extra.dom",
            "(make-op :name o :post (x=a)))\n",
            &["extra.dom:1:30:", "unexpected ')'"],
        ),
        (
            "keyword.dom",
            "(make-op :name o\n :effect (x=a))",
            &["keyword.dom:2:2:", "unknown keyword ':effect'"],
        ),
        (
            "noeq.dom",
            "(make-op :name o :post (xa))",
            &["noeq.dom:1:25:", "no '='"],
        ),
        (
            "undeclared.dom",
            "(make-var :name x :values (a b))\n(make-op :name o :post (x=c))",
            &[
                "undeclared.dom:2:25:",
                "value 'c' is not declared for variable 'x'",
            ],
        ),
        (
            "dupop.dom",
            "(make-op :name o :post (x=a))\n(make-op :name o :post (x=b))",
            &["dupop.dom:2:1:", "operator 'o' defined twice"],
        ),
        (
            "dupvar.dom",
            "(make-var :name x :values (a))\n(make-var :name x :values (b))",
            &["dupvar.dom:2:1:", "variable 'x' declared twice"],
        ),
        (
            "emptypost.dom",
            "(make-op :name o :prec (x=a) :post ())",
            &["emptypost.dom:1:30:", "non-empty :post"],
        ),
        // Deep enough to overflow the main thread's stack if the tree were that deep.
        (
            "deep.dom",
            &format!("{}{}", "(".repeat(200_000), ")".repeat(200_000)),
            &["deep.dom:1:257:", "more than 256 deep"],
        ),
        (
            "cost.dom",
            "(make-op :name a :prec (x=1) :post (y=1) :cost 9223372036854775807)\n",
            &["cost.dom:1:48:", "at most 4611686018427387902"],
        ),
        (
            "eqname.dom",
            "(make-var :name x=y :values (1 2))\n(make-op :name a :post (x=y=1))\n",
            &["eqname.dom:1:17:", "variable name 'x=y' contains '='"],
        ),
        (
            "nul.dom",
            "(make-op :name a :post (x=1)\0)\n",
            &["nul.dom:1:29:", "found '\\u{0}'"],
        ),
    ];
    for (name, body, needles) in cases {
        let path = s.file(name, body);
        invalid(
            uplan(
                &[
                    "compile",
                    &path,
                    "-n",
                    "1",
                    "-o",
                    &s.path("x.unp").to_string_lossy(),
                ],
                "",
            ),
            needles,
        );
        assert!(
            !s.path("x.unp").exists(),
            "{name}: a plan was written for a bad domain"
        );
    }
    invalid(
        uplan(&["stats", domain("paper.dom").to_str().unwrap()], ""),
        &["needs -n"],
    );
    invalid(
        uplan(
            &["stats", domain("paper.dom").to_str().unwrap(), "-n", "0"],
            "",
        ),
        &["at least 1"],
    );
    // Every cost is 1: what is too large is -n, and the message says how large it may be.
    invalid(
        uplan(
            &[
                "stats",
                domain("paper.dom").to_str().unwrap(),
                "-n",
                "4294967295",
            ],
            "",
        ),
        &["-n 4294967295 is too large", "-n may be at most 1664510"],
    );
}

#[test]
fn input_that_is_not_utf8_text_is_invalid_input() {
    let s = Scratch::new("cli-not-utf8");
    let out = s.path("x.unp");
    let out = out.to_str().unwrap();
    // A domain file (either language) is named at its first bad byte, columns counted in
    // characters as the parser counts them; nothing is written.
    let dom = s.file(
        "latin1.dom",
        b"(make-op :name caf\xc3\xa9\n  :post (x=\xe9))\n",
    );
    invalid(
        uplan(&["compile", &dom, "-n", "1", "-o", out], ""),
        &["latin1.dom:2:12:", "not valid UTF-8"],
    );
    assert!(!s.path("x.unp").exists(), "a plan was written");
    // A byte-order mark first is not text: the domain after it compiles.
    let bom = s.file("bom.dom", format!("\u{feff}{PAPER}"));
    let o = uplan(&["compile", &bom, "-n", "1", "-o", out], "");
    assert!(o.status.success(), "{:?}", text(&o));
    std::fs::remove_file(out).unwrap();
    let sas = s.file("bad.sas", b"begin_version\n3\xff\nend_version\n");
    invalid(
        uplan(&["compile", &sas, "-n", "1", "-o", out], ""),
        &["bad.sas:2:2:", "not valid UTF-8"],
    );
    // A query line that is not UTF-8 is one malformed query: the lines around it, the
    // first after a byte-order mark and ending in CR LF, are still answered, in order.
    let queries = s.file(
        "queries.jsonl",
        b"\xef\xbb\xbf{\"state\": {\"at\": \"a\"}, \"goal\": {\"at\": \"b\"}}\r\n\
          {\"state\": {\"at\": \"\xff\"}, \"goal\": {}}\n\
          {\"state\": {\"at\": \"b\"}, \"goal\": {}}\n",
    );
    let paper = domain("paper.dom");
    let o = uplan(
        &[
            "plan",
            paper.to_str().unwrap(),
            "-n",
            "1",
            "--queries",
            &queries,
        ],
        "",
    );
    let (stdout, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    assert_eq!(lines[0]["cost"], 1);
    assert_eq!(lines[1]["status"], "error");
    assert!(lines[1]["error"].as_str().unwrap().contains("not UTF-8"));
    assert_eq!(lines[2]["cost"], 0);
    assert!(stderr.contains("queries.jsonl:2:"), "{stderr}");
}

#[test]
fn bad_queries_on_the_command_line() {
    let d = domain("paper.dom");
    let d = d.to_str().unwrap();
    let s = Scratch::new("cli-bad-query");
    let two = s.file("two.dom", "(make-op :name o :prec (x=a) :post (y=b))");
    invalid(
        uplan(
            &["plan", &two, "-n", "1", "--state", "x=a", "--goal", "y=b"],
            "",
        ),
        &["state", "missing y"],
    );
    invalid(
        uplan(
            &["plan", d, "-n", "1", "--state", "at=a", "--goal", "at=zz"],
            "",
        ),
        &["goal", "unknown value 'zz'"],
    );
    invalid(
        uplan(
            &["plan", d, "-n", "1", "--state", "at=a", "--goal", "where=b"],
            "",
        ),
        &["unknown variable 'where'"],
    );
}

#[test]
fn corrupt_truncated_and_foreign_plan_files() {
    let s = Scratch::new("cli-bad-unp");
    let dom = s.file("paper.dom", PAPER);
    let good = s.path("good.unp");
    let o = uplan(
        &["compile", &dom, "-n", "2", "-o", good.to_str().unwrap()],
        "",
    );
    assert!(o.status.success());
    let bytes = std::fs::read(&good).unwrap();

    let truncated = s.file("truncated.unp", &bytes[..bytes.len() / 2]);
    invalid(
        uplan(&["stats", &truncated], ""),
        &["truncated.unp", "truncated"],
    );

    // Foreign files, whatever their first bytes read as in CBOR.
    for (name, content) in [
        ("zip.unp", &b"PK\x03\x04 this is a zip file, not a plan"[..]),
        ("json.unp", b"{\"magic\":\"x\"}\n"),
        ("png.unp", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"),
    ] {
        let foreign = s.file(name, content);
        invalid(
            uplan(&["stats", &foreign], ""),
            &[name, "not a uplan plan file"],
        );
    }

    let empty = s.file("empty.unp", b"");
    invalid(uplan(&["stats", &empty], ""), &["empty file"]);

    // Alter the domain inside: the checksum no longer matches.
    let needle = b"do[a->b]";
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .unwrap();
    let mut altered = bytes.clone();
    altered[at + 3] = b'x';
    let altered = s.file("altered.unp", &altered);
    invalid(
        uplan(&["stats", &altered], ""),
        &["corrupt", "checksum mismatch"],
    );

    // A newer format version is refused by name, however large.
    let value: ciborium::Value = ciborium::from_reader(bytes.as_slice()).unwrap();
    for v in [99, u64::MAX] {
        let newer = s.file("newer.unp", encode_with_version(value.clone(), v));
        invalid(
            uplan(&["stats", &newer], ""),
            &["newer uplan", &format!("version {v};")],
        );
    }
}

/// Re-encode a plan file with another format version, and seal it again as design.md
/// describes: the last four bytes are the CRC-32 of all before them, big-endian.
fn encode_with_version(mut v: ciborium::Value, version: u64) -> Vec<u8> {
    if let ciborium::Value::Map(fields) = &mut v {
        for (k, val) in fields.iter_mut() {
            if k.as_text() == Some("version") {
                *val = ciborium::Value::Integer(version.into());
            }
        }
    }
    let mut out = Vec::new();
    ciborium::into_writer(&v, &mut out).unwrap();
    let body = out.len() - 4;
    assert!(
        out[..body].ends_with(b"\x68checksum\x44"),
        "the checksum comes last"
    );
    let crc = crc32fast::hash(&out[..body]);
    out[body..].copy_from_slice(&crc.to_be_bytes());
    out
}

#[test]
fn pruned_plans_answer_the_same_and_say_so() {
    let s = Scratch::new("cli-prune");
    let dom = s.file("paper.dom", PAPER);
    let unp = s.path("paper.unp");
    let unp = unp.to_str().unwrap();
    let o = uplan(
        &["compile", &dom, "-n", "3", "--prune-unselected", "-o", unp],
        "",
    );
    assert!(o.status.success(), "{:?}", text(&o));
    let o = uplan(&["stats", unp, "--json"], "");
    let st: Value = serde_json::from_slice(&o.stdout).unwrap();
    let pruned = &st["pruned"];
    // 2 states × 3 partial goals.
    assert_eq!(pruned["queries"], 6, "{st}");
    assert!(
        st["nodes"].as_u64() < pruned["nodes_before"].as_u64(),
        "{st}"
    );
    let ask = |file: &str| {
        let o = uplan(
            &[
                "plan", file, "-n", "3", "--state", "at=a", "--goal", "at=b", "--json",
            ],
            "",
        );
        assert!(o.status.success(), "{:?}", text(&o));
        serde_json::from_slice::<Value>(&o.stdout).unwrap()
    };
    assert_eq!(ask(unp), ask(&dom));
    // An unpruned plan says so too.
    let o = uplan(&["stats", &dom, "-n", "3", "--json"], "");
    let st: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(st["pruned"].is_null(), "{st}");
    // Too many queries to run them all: refused as invalid input, naming the domain,
    // before the compile (which can take minutes; it was refused only after it), and
    // nothing written.
    let wide: String = (0..16)
        .map(|i| format!("(make-op :name o{i} :prec (v{i}=a) :post (v{i}=b))\n"))
        .collect();
    let wide = s.file("wide.dom", &wide);
    let out = s.path("wide.unp");
    invalid(
        uplan(
            &[
                "compile",
                &wide,
                "-n",
                "1",
                "--prune-unselected",
                "-o",
                out.to_str().unwrap(),
            ],
            "",
        ),
        &["wide.dom: pruning runs every query"],
    );
    assert!(!out.exists());
    // The same for a plan file compiled without it, naming that file.
    let o = uplan(
        &["compile", &wide, "-n", "1", "-o", out.to_str().unwrap()],
        "",
    );
    assert!(o.status.success(), "{:?}", text(&o));
    invalid(
        uplan(&["stats", out.to_str().unwrap(), "--prune-unselected"], ""),
        &["wide.unp: pruning runs every query"],
    );
}

/// `uplan stats --agents` of a plan file distributes the domain it holds, for its levels,
/// semantics and seed, as `launch` does: the same parts as from the domain. (It said
/// "--agents needs a domain and -n", or with -n read the plan file as a domain.) Another
/// -n, or a compile option, is refused as for any plan file.
#[test]
fn stats_per_agent_of_a_plan_file_distributes_its_domain() {
    let s = Scratch::new("cli-agents-unp");
    let d = domain("satellites.dom");
    let d = d.to_str().unwrap();
    let unp = s.path("sat.unp");
    let unp = unp.to_str().unwrap();
    let o = uplan(&["compile", d, "-n", "2", "--seed", "3", "-o", unp], "");
    assert!(o.status.success(), "{:?}", text(&o));
    let json = |args: &[&str]| -> Value {
        let o = uplan(&[&["stats"], args, &["--agents", "--json"]].concat(), "");
        assert!(o.status.success(), "{args:?}: {:?}", text(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let from_domain = json(&[d, "-n", "2", "--seed", "3"]);
    for args in [vec![unp], vec![unp, "-n", "2"]] {
        let from_file = json(&args);
        for key in ["agents", "total_nodes", "aligned", "table_entries_sent"] {
            assert_eq!(from_file[key], from_domain[key], "{args:?} {key}");
        }
    }
    invalid(
        uplan(&["stats", unp, "-n", "3", "--agents"], ""),
        &["compiled for -n 2, not -n 3"],
    );
    invalid(
        uplan(&["stats", unp, "--seed", "1", "--agents"], ""),
        &["--seed shapes a compile"],
    );
    // --tries shapes the parts, compiled anew, as it does for `launch` of a plan file
    // (it was refused here and taken there).
    let one_try = json(&[d, "-n", "2", "--seed", "3", "--tries", "1"]);
    let from_file = json(&[unp, "--tries", "1"]);
    for key in ["agents", "total_nodes", "aligned", "table_entries_sent"] {
        assert_eq!(from_file[key], one_try[key], "--tries 1 {key}");
    }
    // And it is taken, not ignored: here one try finds larger parts than the default's.
    assert_ne!(
        one_try["total_nodes"], from_domain["total_nodes"],
        "--tries 1 and the default give the same parts, so the check above shows nothing"
    );
}

/// `uplan stats --agents` reports every agent's part, and the aligned dtree's DPOP tables
/// are the parts' separator instances. The unaligned comparison compiles the domain
/// whole, as `uplan compile` would, so it runs only when asked: without the flag the
/// monolithic compiler is never entered (it logs each dtree it compiles at debug level).
#[test]
fn stats_per_agent_compares_with_the_unaligned_dtree_only_when_asked() {
    let d = domain("satellites.dom");
    let d = d.to_str().unwrap();
    let run = |extra: &[&str]| {
        let o = std::process::Command::new(uplan_tests::bin("uplan"))
            .args(["stats", d, "-n", "2", "--agents", "--json"])
            .args(extra)
            .env("RUST_LOG", "uplan_compiler=debug")
            .output()
            .expect("run uplan stats");
        assert!(o.status.success(), "{:?}", text(&o));
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        (v, text(&o).1)
    };
    let (v, log) = run(&[]);
    let parts = v["parts"].as_array().unwrap();
    assert_eq!(parts.len(), 3, "{v}");
    assert_eq!(v["agents"], 3);
    let nodes: u64 = parts.iter().map(|p| p["nodes"].as_u64().unwrap()).sum();
    assert_eq!(v["total_nodes"].as_u64(), Some(nodes));
    // Counted twice, independently: by conditioning on the aligned dtree's cut edges,
    // and as the separator instances of the parts that have a parent. What they send is
    // no more: instances whose DNNFs merged share an entry.
    let sum = |key: &str| -> u64 {
        parts
            .iter()
            .filter(|p| !p["parent"].is_null())
            .map(|p| p[key].as_u64().unwrap())
            .sum()
    };
    assert_eq!(
        v["aligned"]["table_entries"].as_u64(),
        Some(sum("separator_instances")),
        "{v}"
    );
    assert_eq!(v["table_entries_sent"].as_u64(), Some(sum("table_entries")));
    assert!(sum("table_entries") <= sum("separator_instances"), "{v}");
    assert_eq!(
        v["aligned"]["cut_edges"].as_u64(),
        Some(parts.len() as u64 - 1)
    );
    assert!(v.get("unaligned").is_none(), "{v}");
    assert!(!log.contains("compiled a dtree"), "{log}");

    let (w, log) = run(&["--compare-unaligned"]);
    assert_eq!(w["parts"], v["parts"]);
    assert_eq!(w["aligned"], v["aligned"]);
    // Every one of the default four tries is compiled to keep the smallest, or abandoned
    // once it has made 4 times the nodes of the cheapest (the race of `compile::tries`).
    assert_eq!(
        log.matches("compiled a dtree").count() + log.matches("abandoned a dtree").count(),
        4,
        "{log}"
    );
    assert!(log.matches("compiled a dtree").count() >= 1, "{log}");
    let u = &w["unaligned"];
    assert!(u["cut_edges"].as_u64().unwrap() > w["aligned"]["cut_edges"].as_u64().unwrap());
    assert!(
        u["table_entries"].as_u64().unwrap() > w["aligned"]["table_entries"].as_u64().unwrap(),
        "{w}"
    );

    // The text form says how to get the comparison; the flag needs --agents.
    let o = uplan(&["stats", d, "-n", "2", "--agents"], "");
    assert!(text(&o).0.contains("--compare-unaligned"), "{:?}", text(&o));
    invalid(
        uplan(&["stats", d, "-n", "2", "--compare-unaligned"], ""),
        &["--agents"],
    );
    // A domain without agents is named, as launch names it.
    let paper = domain("paper.dom");
    invalid(
        uplan(
            &["stats", paper.to_str().unwrap(), "-n", "2", "--agents"],
            "",
        ),
        &["paper.dom: stats --agents needs a domain whose variables or operators have :agent"],
    );

    // --agent-tree flat: a chain of four agents, 3 deep balanced, as a root and three
    // children.
    let scratch = Scratch::new("cli-agent-tree");
    let chain = uplan_tests::generated(&scratch.path("chain4.dom"), "rovers", 4, "chain");
    let chain = chain.to_str().unwrap();
    let depth = |tree: &str| {
        let o = uplan(
            &["stats", chain, "-n", "2", "--agents", "--agent-tree", tree],
            "",
        );
        let (out, err) = text(&o);
        assert!(o.status.success(), "{err}");
        out.lines().next().unwrap_or("").to_string()
    };
    assert_eq!(depth("balanced"), "4 agents, agent tree depth 3");
    assert_eq!(depth("flat"), "4 agents, agent tree depth 2");
    invalid(
        uplan(
            &["stats", d, "-n", "2", "--agents", "--agent-tree", "wide"],
            "",
        ),
        &[
            "--agent-tree",
            "unknown agent tree 'wide' (expected balanced or flat)",
        ],
    );
}

/// SPEC §3: with --json a single query prints its answer line, an error one included; and
/// a batch refuses what JSON alone would let through (a missing goal, a key given twice).
#[test]
fn bad_queries_get_error_lines() {
    let d = domain("paper.dom");
    let d = d.to_str().unwrap();
    let o = uplan(
        &[
            "plan", d, "-n", "2", "--state", "at=z", "--goal", "at=b", "--json",
        ],
        "",
    );
    assert_eq!(o.status.code(), Some(2), "{:?}", text(&o));
    let line: Value = serde_json::from_slice(&o.stdout).expect("one JSON line");
    assert_eq!(line["status"], "error");
    assert!(
        line["error"]
            .as_str()
            .unwrap()
            .contains("unknown value 'z'"),
        "{line}"
    );
    invalid(o, &["unknown value 'z'"]);

    let queries = "{\"state\": {\"at\": \"a\"}}\n\
                   {\"state\": {\"at\": \"a\", \"at\": \"b\"}, \"goal\": {\"at\": \"b\"}}\n\
                   {\"state\": {\"at\": \"a\"}, \"goal\": {\"at\": \"b\"}}\n";
    let o = uplan(&["plan", d, "-n", "2", "--queries", "-"], queries);
    assert_eq!(o.status.code(), Some(2), "{:?}", text(&o));
    let lines: Vec<Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    let error = |i: usize| lines[i]["error"].as_str().unwrap_or("").to_string();
    assert!(error(0).contains("missing 'goal'"), "{}", lines[0]);
    assert!(error(1).contains("'at' given twice"), "{}", lines[1]);
    assert_eq!(lines[2]["status"], "plan");
}

/// `bench eval`'s search mean, p99 and maximum come from the same per-query timings, so
/// the mean is never above the maximum (it was the loop's whole time, which a single
/// query's showed: mean 14 µs, max 12 µs), and the engines agree (exit status 0).
#[test]
fn bench_eval_timings_are_of_the_same_queries() {
    let d = domain("paper.dom");
    for queries in ["1", "7"] {
        let args = ["bench", "eval", d.to_str().unwrap(), "-n", "2", "--json"];
        let o = uplan(&[&args[..], &["--queries", queries]].concat(), "");
        assert_eq!(o.status.code(), Some(0), "{:?}", text(&o));
        let r: Value = serde_json::from_slice(&o.stdout).unwrap();
        let f = |k: &str| r[k].as_f64().unwrap();
        assert!(f("search_ns_per_query") <= f("search_max_ns"), "{r}");
        assert!(f("search_p99_ns") <= f("search_max_ns"), "{r}");
        assert_eq!(r["mismatches"], 0, "{r}");
    }
}
