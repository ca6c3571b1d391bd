//! SAS+ input end to end: Fast Downward's `output.sas` through the `uplan` binary.
//!
//! The hand-written fixture (`tests/fixtures/hand.sas`) checks the default query, explicit
//! queries and the errors. The reference check runs Fast Downward itself: its translator
//! turns the small PDDL tasks in `tests/fixtures/pddl/` into `output.sas`, its optimal
//! search (`astar(lmcut())`) gives the optimal plan, and `uplan plan TASK.sas -n N
//! --semantics sequential` with N at least that plan's length must find a plan of the same
//! cost. Fast Downward comes from PyPI into a venv made by `tests/fixtures/setup-fd.sh`
//! (`target/pyenv`, or `$UPLAN_FD_VENV`); without it the check is skipped with a note,
//! except under CI (`$CI` set), where it fails.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use uplan_compiler::sas::{self, SasTask};
use uplan_tests::{root, uplan, Scratch};

fn fixture(name: &str) -> String {
    root()
        .join("tests/fixtures")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

fn stdout(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn json(text: &str) -> Value {
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

#[test]
fn a_sas_task_answers_its_own_query_by_default() {
    let hand = fixture("hand.sas");
    let out = uplan(&["plan", &hand, "-n", "3", "--json"], "");
    assert!(out.status.success(), "{}", stderr(&out));
    let a = json(&stdout(&out));
    assert_eq!(a["status"], "plan");
    assert_eq!(a["cost"], 6);
    assert_eq!(
        a["levels"],
        json(r#"[["pick_key_room1"], ["open_door"], ["move_room1_room2"]]"#)
    );
    // Too few levels: the task's goal is unreachable, which is an answer (status 0).
    let out = uplan(&["plan", &hand, "-n", "2", "--json"], "");
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(json(&stdout(&out))["status"], "unreachable");
}

#[test]
fn explicit_queries_replace_the_tasks_own() {
    let hand = fixture("hand.sas");
    let state = "var0=at_room1,var1=holding_key,var2=open_door";
    let out = uplan(
        &[
            "plan",
            &hand,
            "-n",
            "3",
            "--state",
            state,
            "--goal",
            "var0=at_room2",
            "--json",
        ],
        "",
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let a = json(&stdout(&out));
    assert_eq!(a["cost"], 2);
    assert_eq!(a["levels"], json(r#"[["move_room1_room2"], [], []]"#));

    let line = r#"{"state": {"var0": "at_room2", "var1": "none", "var2": "not_open_door"}, "goal": {"var2": "not_open_door"}}"#;
    let out = uplan(&["plan", &hand, "-n", "3", "--queries", "-"], line);
    assert!(out.status.success(), "{}", stderr(&out));
    let a = json(&stdout(&out));
    assert_eq!(
        (a["status"].clone(), a["cost"].clone()),
        ("plan".into(), 0.into())
    );

    // A compiled plan file keeps no task, so it still needs a query.
    let dir = Scratch::new("sas-unp");
    let unp = dir.path("hand.unp").to_string_lossy().into_owned();
    let out = uplan(&["compile", &hand, "-n", "3", "-o", &unp], "");
    assert!(out.status.success(), "{}", stderr(&out));
    let out = uplan(&["plan", &unp], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--state"), "{}", stderr(&out));
}

#[test]
fn sas_errors_exit_2_naming_file_line_and_column() {
    let text = std::fs::read_to_string(fixture("hand.sas")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let dir = Scratch::new("sas-errors");
    let mut conditional = lines.clone();
    conditional[50] = "1 2 0 0 0 1";
    let mut axioms = lines.clone();
    *axioms.last_mut().unwrap() = "1\nbegin_rule\n0\n0 1 0\nend_rule";
    let cases = [
        (
            "truncated.sas",
            lines[..74].join("\n"),
            ":74:4: ",
            "truncated",
        ),
        (
            "conditional.sas",
            conditional.join("\n"),
            ":51:1: ",
            "conditional effect",
        ),
        (
            "axioms.sas",
            axioms.join("\n"),
            ":92:1: ",
            "axioms are not supported",
        ),
    ];
    for (name, body, at, what) in cases {
        let path = dir.file(name, body);
        for args in [
            vec!["plan", &path, "-n", "2"],
            vec!["stats", &path, "-n", "2"],
        ] {
            let out = uplan(&args, "");
            let err = stderr(&out);
            assert_eq!(out.status.code(), Some(2), "{name}: {err}");
            assert!(err.contains(&format!("{path}{at}")), "{name}: {err}");
            assert!(err.contains(what), "{name}: {err}");
            assert!(!err.contains("panicked"), "{name}: {err}");
        }
    }
}

/// Fast Downward's venv, or why there is none.
fn fd_venv() -> Result<PathBuf, String> {
    let venv = match std::env::var_os("UPLAN_FD_VENV") {
        Some(v) => root().join(v),
        None => root().join("target/pyenv"),
    };
    if venv.join("bin/python").exists() {
        Ok(venv)
    } else {
        Err(format!(
            "Fast Downward is not installed: {} has no bin/python; run tests/fixtures/setup-fd.sh \
             (or point UPLAN_FD_VENV at a venv with up-fast-downward and fast-downward-translate)",
            venv.display()
        ))
    }
}

/// The search binary that `up-fast-downward` ships.
fn downward(python: &Path) -> PathBuf {
    let out = Command::new(python)
        .args([
            "-c",
            "import importlib.util, os\n\
             spec = importlib.util.find_spec('up_fast_downward')\n\
             print(os.path.join(spec.submodule_search_locations[0], 'downward', 'builds', \
             'release', 'bin', 'downward'))",
        ])
        .output()
        .expect("run the venv's python");
    assert!(
        out.status.success(),
        "up_fast_downward not importable: {}",
        stderr(&out)
    );
    PathBuf::from(stdout(&out).trim())
}

/// Fast Downward's optimal plan: its operator names, in order, and its cost.
struct FdPlan {
    ops: Vec<String>,
    cost: u64,
}

fn fd_optimal(downward: &Path, sas_file: &Path, dir: &Path) -> FdPlan {
    let out = Command::new(downward)
        .args(["--search", "astar(lmcut())"])
        .current_dir(dir)
        .stdin(std::fs::File::open(sas_file).unwrap())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("run Fast Downward's search");
    let log = stdout(&out);
    assert!(
        out.status.success() && log.contains("Solution found"),
        "Fast Downward found no plan:\n{log}\n{}",
        stderr(&out)
    );
    let field = |key: &str| -> u64 {
        let line = log
            .lines()
            .find(|l| l.contains(key))
            .unwrap_or_else(|| panic!("no '{key}' in:\n{log}"));
        let rest = &line[line.find(key).unwrap() + key.len()..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    let plan = std::fs::read_to_string(dir.join("sas_plan")).expect("Fast Downward's sas_plan");
    let ops: Vec<String> = plan
        .lines()
        .filter(|l| l.starts_with('('))
        .map(|l| sas::symbol(l.trim().trim_start_matches('(').trim_end_matches(')')))
        .collect();
    assert_eq!(
        ops.len() as u64,
        field("Plan length:"),
        "sas_plan vs the log"
    );
    FdPlan {
        ops,
        cost: field("Plan cost:"),
    }
}

/// Run `ops` (names, in order) from the task's initial state; return the cost, or why not.
fn simulate(task: &SasTask, ops: &[String]) -> Result<u64, String> {
    let d = &task.domain;
    let mut state = task.initial.clone();
    let mut cost = 0;
    for name in ops {
        let o = d.op_by_name(name).ok_or(format!("no operator '{name}'"))?;
        let op = &d.operators[o];
        if !op.applicable(&state) {
            return Err(format!("'{name}' is not applicable"));
        }
        for a in &op.post {
            state[a.var] = a.value;
        }
        cost += op.cost;
    }
    match task.goal.iter().all(|g| state[g.var] == g.value) {
        true => Ok(cost),
        false => Err("the goal does not hold at the end".into()),
    }
}

/// The small PDDL tasks: (domain, problem, how many levels beyond the optimal length to try).
const TASKS: [(&str, &str, u32); 5] = [
    ("blocksworld-domain.pddl", "blocksworld-3.pddl", 1),
    ("blocksworld-domain.pddl", "blocksworld-4.pddl", 0),
    ("gripper-domain.pddl", "gripper-2.pddl", 1),
    ("gripper-domain.pddl", "gripper-3.pddl", 0),
    ("gripper-domain.pddl", "gripper-3-all.pddl", 0),
];

#[test]
fn optimal_costs_equal_fast_downwards() {
    let venv = match fd_venv() {
        Ok(v) => v,
        Err(why) if std::env::var_os("CI").is_some_and(|v| !v.is_empty()) => {
            panic!("{why} (CI is set, so this check may not be skipped)")
        }
        Err(why) => {
            eprintln!("SKIPPED optimal_costs_equal_fast_downwards: {why}");
            return;
        }
    };
    let python = venv.join("bin/python");
    let downward = downward(&python);
    let pddl = root().join("tests/fixtures/pddl");
    let mut report = Vec::new();
    for (domain, problem, extra) in TASKS {
        let dir = Scratch::new(problem.trim_end_matches(".pddl"));
        let sas_file = dir.path("output.sas");
        let out = Command::new(&python)
            .args(["-m", "fast_downward.translate"])
            .arg(pddl.join(domain))
            .arg(pddl.join(problem))
            .arg("--sas-file")
            .arg(&sas_file)
            .current_dir(&dir.0)
            .output()
            .expect("run Fast Downward's translator");
        assert!(
            out.status.success(),
            "translate {problem}: {}",
            stderr(&out)
        );
        let fd = fd_optimal(&downward, &sas_file, &dir.0);

        // Our import of the same file runs Fast Downward's plan at Fast Downward's cost.
        let text = std::fs::read_to_string(&sas_file).unwrap();
        let task = sas::parse_sas("output.sas", &text).expect("parse the translator's output");
        assert_eq!(
            simulate(&task, &fd.ops),
            Ok(fd.cost),
            "{problem}: FD's plan in our domain"
        );

        let len = fd.ops.len() as u32;
        for n in len..=len + extra {
            let sas_path = sas_file.to_string_lossy();
            let n_text = n.to_string();
            let args = [
                "plan",
                &sas_path,
                "-n",
                &n_text,
                "--semantics",
                "sequential",
                "--tries",
                "1",
                "--json",
            ];
            let out = uplan(&args, "");
            assert!(out.status.success(), "{problem} -n {n}: {}", stderr(&out));
            let a = json(&stdout(&out));
            assert_eq!(a["status"], "plan", "{problem} -n {n}: {a}");
            let levels = a["levels"].as_array().unwrap();
            assert_eq!(levels.len(), n as usize, "{problem} -n {n}: {a}");
            let ops: Vec<String> = levels
                .iter()
                .flat_map(|l| l.as_array().unwrap())
                .map(|o| o.as_str().unwrap().to_string())
                .collect();
            let cost = a["cost"].as_u64().unwrap();
            assert_eq!(
                simulate(&task, &ops),
                Ok(cost),
                "{problem} -n {n}: our plan {a}"
            );
            assert_eq!(
                cost, fd.cost,
                "{problem} -n {n}: our cost vs Fast Downward's"
            );
            report.push(format!(
                "{problem}: n={n} uplan cost {cost}, Fast Downward astar(lmcut()) cost {} (length {len})",
                fd.cost
            ));
        }
    }
    eprintln!("{}", report.join("\n"));
}
