//! `uplan launch` as a user starts it, for the distributed and fault tests: the real
//! binaries, output to files in a scratch directory, and every wait bounded.
//!
//! A run that overstays is killed by pid, and so is every agent it started (their pids
//! are in `agents.json`), so a failing test leaves nothing behind.

use crate::{bin, Scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Is `pid` a live (non-zombie) process?
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name in parentheses, which may hold spaces.
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}

pub fn agent_pids(dir: &Path) -> Vec<(String, u32)> {
    let Ok(text) = std::fs::read_to_string(dir.join("agents.json")) else {
        return Vec::new();
    };
    let v: Value = serde_json::from_str(&text).expect("agents.json is JSON");
    v.as_object()
        .unwrap()
        .iter()
        .map(|(k, p)| (k.clone(), p.as_u64().unwrap() as u32))
        .collect()
}

pub fn kill(pid: u32, sig: &str) {
    let _ = Command::new("kill").args([sig, &pid.to_string()]).status();
}

/// Agents still alive a moment after the run ended (they may take a few ms to leave).
/// Whatever is found is killed, so the next test starts clean.
pub fn leftovers(dir: &Path) -> Vec<(String, u32)> {
    let until = Instant::now() + Duration::from_secs(3);
    loop {
        let left: Vec<(String, u32)> = agent_pids(dir)
            .into_iter()
            .filter(|&(_, p)| alive(p))
            .collect();
        if left.is_empty() || Instant::now() > until {
            for (_, p) in &left {
                kill(*p, "-KILL");
            }
            return left;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A started `uplan launch`, with its output going to files in the scratch dir.
pub struct Launch {
    pub child: Child,
    pub out: PathBuf,
    pub scratch: Scratch,
}

impl Launch {
    pub fn start(tag: &str, args: &[&str], env: &[(&str, &str)]) -> Launch {
        let scratch = Scratch::new(tag);
        let stdout = std::fs::File::create(scratch.path("stdout")).unwrap();
        Launch::start_in(scratch, args, env, stdout.into())
    }

    /// As [`Launch::start`], with `stdout` as the run's standard output (a pipe, a full
    /// device) rather than a file.
    pub fn start_with_stdout(tag: &str, args: &[&str], stdout: Stdio) -> Launch {
        Launch::start_in(Scratch::new(tag), args, &[], stdout)
    }

    fn start_in(scratch: Scratch, args: &[&str], env: &[(&str, &str)], stdout: Stdio) -> Launch {
        let out = scratch.path("run");
        let stderr = std::fs::File::create(scratch.path("stderr")).unwrap();
        // Build both binaries before starting the clock.
        bin("uplan-agent");
        let mut cmd = Command::new(bin("uplan"));
        cmd.arg("launch").args(args).arg("--out").arg(&out);
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .expect("start uplan launch");
        Launch {
            child,
            out,
            scratch,
        }
    }

    /// Wait for the end, at most `limit`; past it, kill everything and fail.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let until = Instant::now() + limit;
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                return st;
            }
            if Instant::now() > until {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let left = leftovers(&self.out);
                panic!(
                    "uplan launch ran past {limit:?}; agents left: {left:?}\n{}",
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait for the end, at most `limit`, and check that the exit status is `code`; the
    /// run's standard error.
    pub fn wait_code(&mut self, code: i32, limit: Duration) -> String {
        let st = self.wait(limit);
        let err = self.stderr();
        assert_eq!(st.code(), Some(code), "{err}");
        err
    }

    /// Poll `ready` every 20 ms until it gives a value; fail if the run ends first or
    /// `limit` passes.
    pub fn wait_for<T>(
        &mut self,
        what: &str,
        limit: Duration,
        mut ready: impl FnMut(&Launch) -> Option<T>,
    ) -> T {
        let until = Instant::now() + limit;
        loop {
            if let Some(v) = ready(self) {
                return v;
            }
            assert!(Instant::now() < until, "no {what}: {}", self.stderr());
            assert!(
                self.child.try_wait().unwrap().is_none(),
                "ended before {what}: {}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait until `n` ticks are written.
    pub fn wait_ticks(&mut self, n: usize, limit: Duration) {
        self.wait_for("ticks", limit, |l| (l.ticks_written() >= n).then_some(()))
    }

    pub fn stdout(&self) -> String {
        std::fs::read_to_string(self.scratch.path("stdout")).unwrap_or_default()
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(self.scratch.path("stderr")).unwrap_or_default()
    }

    pub fn jsonl(&self, name: &str) -> Vec<Value> {
        std::fs::read_to_string(self.out.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}\n{}", self.stderr()))
            .lines()
            .map(|l| serde_json::from_str(l).expect("a JSON line"))
            .collect()
    }

    /// Ticks written so far: whole lines of world.jsonl (the last may be half-written).
    pub fn ticks_written(&self) -> usize {
        std::fs::read(self.out.join("world.jsonl"))
            .map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count())
    }

    pub fn summary(&self) -> Value {
        let text = std::fs::read_to_string(self.out.join("summary.json")).expect("summary.json");
        serde_json::from_str(&text).unwrap()
    }

    /// Send `uplan launch` the signal `sig` (as `kill` spells it, e.g. "-INT"), wait up to
    /// `limit` for it to end, and check that it exits with `code` and leaves no process
    /// behind.
    pub fn stop_by_signal(&mut self, sig: &str, code: i32, limit: Duration) {
        kill(self.child.id(), sig);
        self.wait_code(code, limit);
        self.assert_nothing_left();
    }

    pub fn assert_nothing_left(&self) {
        let pids = agent_pids(&self.out);
        assert!(!pids.is_empty(), "no agents.json: {}", self.stderr());
        let left = leftovers(&self.out);
        assert!(left.is_empty(), "agents left running: {left:?}");
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        leftovers(&self.out);
    }
}
