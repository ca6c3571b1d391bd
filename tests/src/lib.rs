//! Shared helpers for the end-to-end tests: the real `uplan` binaries, built on demand,
//! and scratch directories that clean up after themselves.

pub mod invariants;
pub mod launch;
pub mod random_domain;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Once;
use uplan_compiler::distribute::PartDecision;
use uplan_compiler::domain::{Domain, OpId};
use uplan_compiler::parse::parse_domain;

static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Take the CPU for one real-time run (a test binary's runs that time their ticks go one
/// at a time); a failed run before us does not poison it.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A bundled domain file.
pub fn domain(name: &str) -> PathBuf {
    root().join("domains").join(name)
}

/// The target directory and profile this test binary was built in, read off its own path
/// (`target/<profile>/deps/<test>`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf()
}

static BUILD: Once = Once::new();

/// Path to a workspace binary (`uplan`, `uplan-agent`), built first with the same profile
/// as the tests so it is never stale.
pub fn bin(name: &str) -> PathBuf {
    BUILD.call_once(|| {
        let status = cargo(&["build", "--bins", "--workspace"])
            .status()
            .expect("run cargo build");
        assert!(status.success(), "cargo build of the binaries failed");
    });
    profile_dir().join(name)
}

/// `cargo ARGS` in the workspace, in the profile this test binary was built in, so that it
/// reuses that build.
pub fn cargo(args: &[&str]) -> Command {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(root()).args(args);
    if profile_dir().file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    cmd
}

/// Run `uplan` with `args` and standard input `stdin`.
pub fn uplan(args: &[&str], stdin: &str) -> Output {
    use std::io::Write;
    let mut child = Command::new(bin("uplan"))
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start uplan");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .expect("write stdin");
    child.wait_with_output().expect("wait for uplan")
}

/// Run `uplan` with `args`, standard input closed, for at most `limit`: past it, the run and
/// what it started (its process group: a launch, its agents) are killed by the group's id
/// and the test fails, so that a run that hangs neither hangs the suite nor stays behind.
pub fn uplan_within(args: &[&str], limit: std::time::Duration) -> Output {
    use std::os::unix::process::CommandExt;
    let scratch = Scratch::new("uplan-within");
    let (out, err) = (scratch.path("stdout"), scratch.path("stderr"));
    let file = |p: &Path| std::fs::File::create(p).expect("create an output file");
    let mut child = Command::new(bin("uplan"))
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(file(&out))
        .stderr(file(&err))
        .process_group(0)
        .spawn()
        .expect("start uplan");
    let until = std::time::Instant::now() + limit;
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait for uplan") {
            break st;
        }
        if std::time::Instant::now() > until {
            let group = format!("-{}", child.id());
            let _ = Command::new("kill").args(["-KILL", "--", &group]).status();
            let _ = child.wait();
            panic!("uplan {args:?} ran past {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let read = |p: &Path| std::fs::read(p).expect("read an output file");
    Output {
        status,
        stdout: read(&out),
        stderr: read(&err),
    }
}

/// A finished command's standard output and standard error, as text.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Assert exit status `code` and a message on standard error containing every needle,
/// and no panic.
pub fn status(o: &Output, code: i32, needles: &[&str]) {
    let (out, err) = text(o);
    assert_eq!(o.status.code(), Some(code), "stdout: {out}\nstderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// The text of `uplan gen FAMILY --agents K --coupling C`.
fn generated_text(family: &str, agents: usize, coupling: &str) -> String {
    let k = agents.to_string();
    let o = uplan(&["gen", family, "--agents", &k, "--coupling", coupling], "");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).expect("a generated domain is UTF-8")
}

/// `uplan gen FAMILY --agents K --coupling C` written to `file` (kept if it exists).
pub fn generated(file: &Path, family: &str, agents: usize, coupling: &str) -> PathBuf {
    if !file.exists() {
        std::fs::write(file, generated_text(family, agents, coupling)).expect("write domain");
    }
    file.to_path_buf()
}

/// The domain of `uplan gen FAMILY --agents K --coupling C`, parsed; named after them.
pub fn generated_domain(family: &str, agents: usize, coupling: &str) -> Domain {
    let what = format!("{family} K={agents} {coupling}");
    parse_domain(&what, &generated_text(family, agents, coupling))
        .unwrap_or_else(|e| panic!("{what}: {e}"))
}

/// The joint plan that the parts' decisions make up: every part's actions, sorted (an
/// action that two parts decided appears twice).
pub fn joint_plan(decisions: &[PartDecision]) -> Vec<(u32, OpId)> {
    let mut joint: Vec<(u32, OpId)> = decisions.iter().flat_map(|p| p.actions.clone()).collect();
    joint.sort_unstable();
    joint
}

/// What agent `a` executes of a joint plan: its own operators at level 0.
pub fn own_level0(d: &Domain, joint: &[(u32, OpId)], a: usize) -> Vec<OpId> {
    joint
        .iter()
        .filter(|&&(l, o)| l == 0 && d.operators[o].agent == Some(a))
        .map(|&(_, o)| o)
        .collect()
}

/// A fresh directory under the system temp dir, removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!(
            "uplan-test-{tag}-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create scratch dir");
        Scratch(dir)
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Write `text` to `name` and return its path as a string.
    pub fn file(&self, name: &str, text: impl AsRef<[u8]>) -> String {
        let p = self.path(name);
        std::fs::write(&p, text).expect("write scratch file");
        p.to_string_lossy().into_owned()
    }

    /// A shell script `name` that runs `uplan-agent` with its arguments as `line` says
    /// (`{agent}` is the agent program): for `UPLAN_AGENT`, to start agents late or with
    /// their standard error elsewhere. Its path, as a string.
    pub fn agent_wrapper(&self, name: &str, line: &str) -> String {
        let agent = format!("'{}'", bin("uplan-agent").display());
        let path = self.file(
            name,
            format!("#!/bin/sh\n{}\n", line.replace("{agent}", &agent)),
        );
        std::fs::set_permissions(&path, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .expect("make the wrapper executable");
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        // What a failed test leaves is what explains it.
        if std::thread::panicking() {
            eprintln!("kept {} for inspection", self.0.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The Python environment with the outside tools (`tests/python/setup.sh` makes it), or
/// `None` outside CI when it is missing. On CI (`CI` set) a missing environment fails the
/// test: a check against an outside tool must not pass by being skipped.
pub fn python_env() -> Option<PathBuf> {
    let venv = std::env::var_os("UPLAN_PYENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/pyenv"));
    let python = venv.join("bin/python");
    if python.exists() {
        return Some(python);
    }
    if std::env::var_os("CI").is_some() {
        panic!(
            "no Python environment at {}: run tests/python/setup.sh",
            venv.display()
        );
    }
    eprintln!(
        "skipping: no Python environment at {} (run tests/python/setup.sh)",
        venv.display()
    );
    None
}
