//! Supervision of the agent processes: start them, watch them, and make sure that none
//! outlives the run.
//!
//! Three layers, so that no exit path leaves an agent behind:
//! - the normal end: the world publishes `Stop`, closes the agents' standard input, waits
//!   a moment, then kills whatever is left ([`Agents::stop`]);
//! - every other exit of the coordinator — an error, a panic, a signal handled by the
//!   launch loop — drops [`Agents`], which kills each child by its pid and reaps it;
//! - if the coordinator itself dies without unwinding (SIGKILL), each agent sees its
//!   standard input close and the coordinator's liveliness token go, and leaves.
//!
//! Agents run in their own process group, so a Ctrl-C in the terminal reaches only the
//! coordinator, which then stops them in order instead of all dying at once.
//!
//! Process faults (`--faults kill=..., restart=..., stop=...`) act here, by pid: SIGKILL
//! (and reap), a new process with the same part and arguments (its log goes on in the
//! same file), SIGSTOP and SIGCONT. Each agent's peak resident memory (`VmHWM`) is read
//! from `/proc` just before a process of it is killed or stopped, for `summary.json`.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

struct Supervised {
    name: String,
    child: Child,
    /// Held open: the agent leaves when it closes.
    stdin: Option<ChildStdin>,
    log: PathBuf,
    exited: Option<ExitStatus>,
    /// How it was started, to start it again.
    bin: PathBuf,
    part: PathBuf,
    args: Vec<String>,
    /// The highest VmHWM of its processes so far, KiB.
    peak_kib: Option<u64>,
    /// Stopped with SIGSTOP and not continued yet.
    stopped: bool,
}

/// The agent processes of a run.
pub struct Agents {
    list: Vec<Supervised>,
}

/// How to start one agent.
pub struct Spawn<'a> {
    pub name: &'a str,
    pub part: &'a Path,
    pub log: &'a Path,
}

/// `VmHWM` of a process, in KiB: the most memory it has held resident at any moment.
pub fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn start(
    bin: &Path,
    name: &str,
    part: &Path,
    args: &[String],
    log: File,
) -> Result<(Child, Option<ChildStdin>), String> {
    let mut child = Command::new(bin)
        .arg("--part")
        .arg(part)
        .args(args)
        .arg("--exit-on-stdin-eof")
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(log)
        .process_group(0)
        .spawn()
        .map_err(|e| {
            let hint = if e.kind() == std::io::ErrorKind::NotFound {
                "; build it with `cargo build --release -p uplan-agent` (it is looked for \
                 next to uplan, then on the PATH), or name it with UPLAN_AGENT=PATH"
            } else {
                ""
            };
            let name = uplan_agent::faults::show(name);
            format!(
                "cannot start agent '{name}' ({}): {e}{hint}",
                uplan_compiler::error::path(bin)
            )
        })?;
    let stdin = child.stdin.take();
    Ok((child, stdin))
}

/// Where the agent binary is: `$UPLAN_AGENT`, else next to this executable (cargo puts
/// workspace binaries side by side), else on the PATH.
pub fn agent_binary() -> PathBuf {
    if let Some(p) = std::env::var_os("UPLAN_AGENT") {
        return PathBuf::from(p);
    }
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        let p = dir.join("uplan-agent");
        if p.exists() {
            return p;
        }
    }
    PathBuf::from("uplan-agent")
}

impl Agents {
    pub fn new() -> Agents {
        Agents { list: Vec::new() }
    }

    /// Start one agent with `args` after its own. Its standard error goes to its log.
    pub fn spawn(&mut self, bin: &Path, s: Spawn, args: &[String]) -> Result<u32, String> {
        let log = File::create(s.log)
            .map_err(|e| format!("{}: {e}", uplan_compiler::error::path(s.log)))?;
        let (child, stdin) = start(bin, s.name, s.part, args, log)?;
        let pid = child.id();
        self.list.push(Supervised {
            name: s.name.to_string(),
            stdin,
            child,
            log: s.log.to_path_buf(),
            exited: None,
            bin: bin.to_path_buf(),
            part: s.part.to_path_buf(),
            args: args.to_vec(),
            peak_kib: None,
            stopped: false,
        });
        Ok(pid)
    }

    /// Is agent `i`'s process running (not exited, not reaped)?
    pub fn running(&mut self, i: usize) -> bool {
        let s = &mut self.list[i];
        if s.exited.is_none() {
            if let Ok(Some(st)) = s.child.try_wait() {
                s.exited = Some(st);
            }
        }
        s.exited.is_none()
    }

    /// SIGKILL agent `i` and reap it. Its exit is not reported as a surprise.
    pub fn kill(&mut self, i: usize) {
        if !self.running(i) {
            return;
        }
        self.note_peak(i);
        let s = &mut self.list[i];
        let _ = s.child.kill();
        s.exited = s.child.wait().ok();
        s.stdin = None;
        s.stopped = false;
    }

    /// Start agent `i` again as it was first started, killing it first if it runs. The
    /// log goes on in the same file, after a line that says why.
    pub fn restart(&mut self, i: usize, why: &str) -> Result<u32, String> {
        self.kill(i);
        let s = &mut self.list[i];
        let mut log = File::options()
            .append(true)
            .open(&s.log)
            .map_err(|e| format!("{}: {e}", uplan_compiler::error::path(&s.log)))?;
        use std::io::Write;
        let _ = writeln!(log, "--- uplan launch: {why} ---");
        let (child, stdin) = start(&s.bin, &s.name, &s.part, &s.args, log)?;
        s.child = child;
        s.stdin = stdin;
        s.exited = None;
        Ok(s.child.id())
    }

    /// SIGSTOP (`true`) or SIGCONT (`false`) agent `i`.
    pub fn pause(&mut self, i: usize, stop: bool) {
        if !self.running(i) {
            return;
        }
        if stop {
            self.note_peak(i);
        }
        let s = &mut self.list[i];
        let sig = if stop { libc::SIGSTOP } else { libc::SIGCONT };
        // SAFETY: kill(2) on the pid of a child we have not reaped: it cannot name another
        // process.
        unsafe {
            libc::kill(s.child.id() as libc::pid_t, sig);
        }
        s.stopped = stop;
    }

    /// Remember agent `i`'s peak resident memory so far.
    fn note_peak(&mut self, i: usize) {
        let s = &mut self.list[i];
        if let Some(k) = peak_rss_kib(s.child.id()) {
            s.peak_kib = Some(s.peak_kib.map_or(k, |p| p.max(k)));
        }
    }

    /// Every agent's peak resident memory in KiB (the highest over its processes), read
    /// now for those still running. `None` where /proc could not tell.
    pub fn peak_rss(&mut self) -> Vec<(String, Option<u64>)> {
        for i in 0..self.list.len() {
            if self.running(i) {
                self.note_peak(i);
            }
        }
        self.list
            .iter()
            .map(|s| (s.name.clone(), s.peak_kib))
            .collect()
    }

    pub fn pids(&self) -> Vec<(String, u32)> {
        self.list
            .iter()
            .map(|s| (s.name.clone(), s.child.id()))
            .collect()
    }

    /// Agents that exited since the last call: (index, name, status).
    pub fn newly_exited(&mut self) -> Vec<(usize, String, ExitStatus)> {
        let mut out = Vec::new();
        for (i, s) in self.list.iter_mut().enumerate() {
            if s.exited.is_none() {
                if let Ok(Some(st)) = s.child.try_wait() {
                    s.exited = Some(st);
                    out.push((i, s.name.clone(), st));
                }
            }
        }
        out
    }

    /// The last non-empty line of an agent's log: usually why it failed.
    pub fn last_words(&self, i: usize) -> String {
        let log = &self.list[i].log;
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let line = text
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            // Not an empty reason ("before joining the run:  (log: ...)").
            .unwrap_or("its log is empty");
        format!(
            "{} (log: {})",
            uplan_agent::without_source_locations(line.trim()),
            uplan_compiler::error::path(log)
        )
    }

    pub fn log(&self, i: usize) -> &Path {
        &self.list[i].log
    }

    /// The orderly end, after the world has published `Stop`: give the agents `grace` to
    /// leave on their own, then close their standard input and give them `grace` again,
    /// then kill whatever is left.
    pub async fn stop(&mut self, grace: Duration) {
        // A stopped agent cannot leave on its own; let it.
        for i in 0..self.list.len() {
            if self.list[i].stopped {
                self.pause(i, false);
            }
        }
        if !self.wait_all(grace).await {
            for s in &mut self.list {
                s.stdin = None;
            }
            if !self.wait_all(grace).await {
                self.kill_all();
            }
        }
    }

    /// Did every agent exit within `grace`?
    async fn wait_all(&mut self, grace: Duration) -> bool {
        let until = Instant::now() + grace;
        loop {
            self.newly_exited();
            if self.list.iter().all(|s| s.exited.is_some()) {
                return true;
            }
            if Instant::now() >= until {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Kill (SIGKILL, by pid) and reap every agent still running.
    pub fn kill_all(&mut self) {
        for s in &mut self.list {
            if s.exited.is_none() {
                if let Ok(Some(st)) = s.child.try_wait() {
                    s.exited = Some(st);
                    continue;
                }
                let _ = s.child.kill();
                s.exited = s.child.wait().ok();
            }
        }
    }
}

impl Drop for Agents {
    fn drop(&mut self) {
        self.kill_all();
    }
}
