//! `uplan export` checked by outside tools: the c2d `.nnf` export loads in the `nnf`
//! package from PyPI, is decomposable there, and its min-cost answers (computed by that
//! package's algebraic model counting) equal `uplan plan`'s on random queries.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::process::Command;
use uplan_compiler::parse::parse_domain;
use uplan_tests::{domain, python_env, root, uplan, Scratch};

/// The standard output of `uplan ARGS`, which must succeed.
fn output(args: &[&str]) -> String {
    let o = uplan(args, "");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Random JSON-lines queries for a domain file.
fn queries(dom: &std::path::Path, count: usize, seed: u64) -> String {
    let d = parse_domain("q", &std::fs::read_to_string(dom).unwrap()).unwrap();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut out = String::new();
    for _ in 0..count {
        let mut state = serde_json::Map::new();
        let mut goal = serde_json::Map::new();
        for v in &d.variables {
            let c = &v.values[rng.gen_range(0..v.values.len())];
            state.insert(v.name.clone(), c.clone().into());
            if rng.gen_bool(0.4) {
                let g = &v.values[rng.gen_range(0..v.values.len())];
                goal.insert(v.name.clone(), g.clone().into());
            }
        }
        out.push_str(&serde_json::json!({"state": state, "goal": goal}).to_string());
        out.push('\n');
    }
    out
}

#[test]
fn nnf_export_passes_the_nnf_package() {
    let Some(python) = python_env() else { return };
    let s = Scratch::new("export-nnf");
    // Rovers under `sequential`: two agents, so an acting tree, whose nodes stay leaves
    // with --keep-zero-leaves and which the labels mark as priced at zero.
    for (name, n, keep, semantics) in [
        ("paper.dom", 2, false, "forall"),
        ("robot.dom", 3, false, "forall"),
        ("coffee.dom", 2, true, "forall"),
        ("3blocks.dom", 2, false, "forall"),
        ("rovers.dom", 2, true, "sequential"),
    ] {
        let dom = domain(name);
        let d = dom.to_str().unwrap();
        let nnf = s.path("x.nnf");
        let labels = s.path("x.json");
        let n = n.to_string();
        let mut args = vec![
            "export",
            "nnf",
            d,
            "-n",
            &n,
            "-o",
            nnf.to_str().unwrap(),
            "--labels",
            labels.to_str().unwrap(),
            "--semantics",
            semantics,
        ];
        if keep {
            args.push("--keep-zero-leaves");
        }
        output(&args);
        let qs = queries(&dom, 40, 7);
        let qfile = s.file("q.jsonl", &qs);
        let mut args = vec![
            "plan",
            d,
            "-n",
            &n,
            "--queries",
            &qfile,
            "--semantics",
            semantics,
        ];
        if keep {
            args.push("--keep-zero-leaves");
        }
        let afile = s.file("a.jsonl", output(&args));
        let out = Command::new(&python)
            .arg(root().join("tests/python/check_nnf.py"))
            .args([
                nnf.to_str().unwrap(),
                labels.to_str().unwrap(),
                &qfile,
                &afile,
            ])
            .output()
            .expect("run python");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{name}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(text.contains("40 passed, 0 failed"), "{name}: {text}");
    }
}

#[test]
fn dimacs_export_is_well_formed() {
    let dom = domain("3blocks.dom");
    let text = output(&["export", "cnf", dom.to_str().unwrap(), "-n", "2"]);
    let header: Vec<usize> = text
        .lines()
        .find(|l| l.starts_with("p cnf "))
        .unwrap()
        .split_whitespace()
        .skip(2)
        .map(|t| t.parse().unwrap())
        .collect();
    let named = text.lines().filter(|l| l.starts_with("c var ")).count();
    assert_eq!(named, header[0], "every boolean variable is named");
    let clauses: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('c') && !l.starts_with('p'))
        .collect();
    assert_eq!(clauses.len(), header[1]);
    for c in clauses {
        let lits: Vec<i64> = c.split_whitespace().map(|t| t.parse().unwrap()).collect();
        assert_eq!(lits.last(), Some(&0));
        assert!(lits[..lits.len() - 1]
            .iter()
            .all(|&l| l != 0 && l.unsigned_abs() as usize <= header[0]));
    }
}

#[test]
fn dot_export_draws_the_chosen_branch() {
    let dom = domain("paper.dom");
    let text = output(&[
        "export",
        "dot",
        dom.to_str().unwrap(),
        "-n",
        "2",
        "--state",
        "at=a",
        "--goal",
        "at=b",
    ]);
    assert!(text.starts_with("digraph"));
    // The taken action is on the bold path with cost 1 (+ tie-break 1 for level 0).
    assert!(
        text.lines()
            .any(|l| l.contains("do[a->b]@0=t\\n1+1") && l.contains("penwidth")),
        "{text}"
    );
    assert!(!text
        .lines()
        .any(|l| l.contains("do[b->a]@0=t") && l.contains("penwidth")));
}

/// Names that end in a backslash or hold a quote or an ESC still give DOT that Graphviz
/// reads, one statement a line, and that shows the names. Checked with `dot` itself where
/// it is installed (the unit tests check the quoting everywhere).
#[test]
fn dot_export_of_odd_names_parses_in_graphviz() {
    let s = Scratch::new("export-dot-odd");
    let dom = s.file(
        "odd.dom",
        "(make-op :name o\"p\x1b :prec (x=0) :post (x=a\\))\n",
    );
    let o = uplan(
        &[
            "export", "dot", &dom, "-n", "1", "--state", "x=0", "--goal", r"x=a\\",
        ],
        "",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains(r#"label="x@1=a\\\n0+0""#), "{text}");
    assert!(text.contains(r#"label="o\"p\\u{1b}@0=t\n"#), "{text}");
    assert!(!text.contains('\x1b'));
    let Ok(mut dot) = Command::new("dot")
        .arg("-Tplain")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
    else {
        eprintln!("no Graphviz `dot`: checked the quoting only");
        return;
    };
    use std::io::Write;
    dot.stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let out = dot.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // `-Tplain` writes the labels back, quoted its own way: `x@1=a\` then the cost.
    let plain = String::from_utf8_lossy(&out.stdout);
    assert!(plain.contains(r#""x@1=a\\\n0+0""#), "{plain}");
}
