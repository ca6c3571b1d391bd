//! Where outputs go, and that nothing a user gave is lost or half-written (SPEC §3, the
//! brief): an output path that is an input is refused before any work, an output goes
//! into a FIFO or through a link as a shell's `>` would, an `--out` that is a file and an
//! `-o` that is a directory or has nowhere to go are refused, an interrupted `run` keeps
//! its record whole, a launch whose record cannot grow ends it in whole lines, and a
//! launch into an earlier run's directory leaves no file of that run's record beside its
//! own.

use std::fs::File;
use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;
use uplan_tests::{bin, domain, status, text, uplan, Scratch};

/// The type of the file at `p` itself, not of what a link points at.
fn file_type(p: &Path) -> std::fs::FileType {
    std::fs::symlink_metadata(p).unwrap().file_type()
}

#[test]
fn an_output_that_is_an_input_is_refused_before_any_work() {
    let s = Scratch::new("same-file");
    let original = std::fs::read(domain("paper.dom")).unwrap();
    let io = s.file("io.dom", &original);
    let dotted = s.path(".").join("io.dom");
    let dotted = dotted.to_str().unwrap();
    let hard = s.path("hard.dom");
    std::fs::hard_link(&io, &hard).unwrap();
    let link = s.path("link.dom");
    std::os::unix::fs::symlink("io.dom", &link).unwrap();
    let out = s.path("out.nnf");
    let out = out.to_str().unwrap();
    let refused = |args: &[&str], needles: &[&str]| {
        let o = uplan(args, "");
        status(&o, 2, needles);
        assert_eq!(
            std::fs::read(&io).unwrap(),
            original,
            "{args:?} changed the domain"
        );
    };
    let same = "is the same file as the input";
    for o in [
        io.as_str(),
        dotted,
        hard.to_str().unwrap(),
        link.to_str().unwrap(),
    ] {
        refused(&["compile", &io, "-n", "2", "-o", o], &["-o", same]);
        refused(&["export", "cnf", &io, "-n", "2", "-o", o], &["-o", same]);
        refused(
            &["export", "nnf", &io, "-n", "2", "--labels", o],
            &["--labels", same],
        );
        refused(&["export", "dot", &io, "-n", "2", "-o", o], &["-o", same]);
    }
    // Two outputs in one file: one would be lost. Refused before either is written.
    refused(
        &["export", "nnf", &io, "-n", "2", "-o", out, "--labels", out],
        &[
            "--labels ",
            "out.nnf is the same file as -o ",
            "another output",
        ],
    );
    assert!(!Path::new(out).exists());
    // run --out DIR writes DIR/run.json and DIR/trace.jsonl.
    let dir = s.path("run");
    std::fs::create_dir(&dir).unwrap();
    let input = dir.join("run.json");
    std::fs::write(&input, &original).unwrap();
    let o = uplan(
        &[
            "run",
            input.to_str().unwrap(),
            "-n",
            "2",
            "--goals",
            "at=b",
            "--out",
            dir.to_str().unwrap(),
        ],
        "",
    );
    status(&o, 2, &["--out", same]);
    assert_eq!(std::fs::read(&input).unwrap(), original);
    assert!(!dir.join("trace.jsonl").exists());
    // launch --out DIR writes its record, and each agent's part and log, into DIR: an
    // input there is refused before any agent starts, the domain before it is compiled.
    let (rovers_dom, rovers) = (
        domain("rovers.dom"),
        std::fs::read(domain("rovers.dom")).unwrap(),
    );
    let dir = s.path("launch");
    std::fs::create_dir_all(dir.join("logs")).unwrap();
    let out = dir.to_str().unwrap();
    for (input, config) in [
        ("world.jsonl", None),
        ("logs/1.log", None),
        ("summary.json", Some("summary.json")),
    ] {
        let at = dir.join(input);
        std::fs::write(&at, &rovers).unwrap();
        let given = at.to_str().unwrap();
        let mut args = vec!["launch", "-n", "1", "--goal", "sent-r1=t", "--ticks", "1"];
        match config {
            None => args.extend([given, "--out", out]),
            Some(_) => args.extend([
                rovers_dom.to_str().unwrap(),
                "--zenoh-config",
                given,
                "--out",
                out,
            ]),
        }
        let o = uplan(&args, "");
        let other = if config.is_some() {
            "--zenoh-config"
        } else {
            "the input"
        };
        status(
            &o,
            2,
            &["--out", "is the same file as", other, "would lose an input"],
        );
        assert_eq!(std::fs::read(&at).unwrap(), rovers, "{input}");
        assert!(!dir.join("parts").exists(), "{input}: nothing was written");
        std::fs::remove_file(&at).unwrap();
    }
    // A report's --out that is one of the domains it reads.
    let domains = s.path("domains");
    std::fs::create_dir(&domains).unwrap();
    let robot = domains.join("robot.dom");
    std::fs::copy(domain("robot.dom"), &robot).unwrap();
    let d = domains.to_str().unwrap();
    for cmd in ["table1", "report"] {
        let o = uplan(
            &[
                "bench",
                cmd,
                "--domains",
                d,
                "--out",
                robot.to_str().unwrap(),
            ],
            "",
        );
        status(&o, 2, &["--out", "is the same file as the domain"]);
    }
    assert_eq!(
        std::fs::read(&robot).unwrap(),
        std::fs::read(domain("robot.dom")).unwrap()
    );
}

/// `cat FIFO` in the background, killed if it is still waiting when `uplan` is done.
struct Reader(std::process::Child);

impl Reader {
    fn start(fifo: &Path) -> Reader {
        Reader(
            Command::new("cat")
                .arg(fifo)
                .stdout(Stdio::piped())
                .spawn()
                .expect("start cat"),
        )
    }

    /// What it read, once the writer has closed the FIFO.
    fn finish(mut self) -> Vec<u8> {
        use std::io::Read;
        let mut bytes = Vec::new();
        self.0
            .stdout
            .take()
            .unwrap()
            .read_to_end(&mut bytes)
            .unwrap();
        bytes
    }
}

impl Drop for Reader {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

fn mkfifo(path: &Path) {
    let st = Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("run mkfifo");
    assert!(st.success());
}

#[test]
fn outputs_go_into_fifos_and_through_links() {
    let s = Scratch::new("fifo-link");
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();

    // A FIFO is written into, and stays a FIFO.
    let fifo = s.path("ff");
    mkfifo(&fifo);
    let reader = Reader::start(&fifo);
    let o = uplan(
        &["compile", paper, "-n", "2", "-o", fifo.to_str().unwrap()],
        "",
    );
    status(&o, 0, &[]);
    // Checked before reading: a FIFO replaced by a file would leave `cat` waiting for
    // ever (dropping the reader ends it).
    assert!(file_type(&fifo).is_fifo());
    let bytes = reader.finish();
    let got = s.file("got.unp", &bytes);
    status(&uplan(&["stats", &got], ""), 0, &[]);

    // A FIFO whose reader goes away: the write error is exit status 1. The domain is
    // far larger than a pipe's buffer, so the writer is still writing when it goes.
    let gone = Command::new("sh")
        .args(["-c", ": < \"$0\"", fifo.to_str().unwrap()])
        .spawn()
        .expect("start sh");
    let gone = Reader(gone);
    let o = uplan(
        &[
            "gen",
            "rovers",
            "--agents",
            "256",
            "-o",
            fifo.to_str().unwrap(),
        ],
        "",
    );
    drop(gone);
    status(&o, 1, &["ff: Broken pipe"]);
    assert!(file_type(&fifo).is_fifo());

    // A symbolic link: what it points at is written (atomically), the link stays.
    let target = s.path("target.unp");
    status(
        &uplan(
            &["compile", paper, "-n", "2", "-o", target.to_str().unwrap()],
            "",
        ),
        0,
        &[],
    );
    let link = s.path("link.unp");
    std::os::unix::fs::symlink("target.unp", &link).unwrap();
    let robot = domain("robot.dom");
    let o = uplan(
        &[
            "compile",
            robot.to_str().unwrap(),
            "-n",
            "2",
            "-o",
            link.to_str().unwrap(),
        ],
        "",
    );
    status(&o, 0, &[]);
    assert!(file_type(&link).is_symlink());
    let o = uplan(&["stats", target.to_str().unwrap()], "");
    assert!(text(&o).0.contains("robot"), "{:?}", text(&o));

    // A write that fails half-way (the file size limit; SIGXFSZ ignored so that the write
    // reports EFBIG) leaves the file that was there whole, and no temporary file.
    let before = std::fs::read(&target).unwrap();
    let o = Command::new("sh")
        .args([
            "-c",
            "trap '' XFSZ; ulimit -f 1; exec \"$0\" compile \"$1\" -n 3 -o \"$2\"",
            bin("uplan").to_str().unwrap(),
            robot.to_str().unwrap(),
            target.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    status(&o, 1, &["target.unp"]);
    assert_eq!(std::fs::read(&target).unwrap(), before);
    let left: Vec<_> = std::fs::read_dir(&s.0)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A `uplan run` in the background, killed and reaped if a check fails before it ends.
struct Running(std::process::Child);

impl Drop for Running {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// `uplan run --out DIR`, interrupted by SIGINT, SIGTERM or SIGHUP, stops between two ticks and
/// keeps its record whole: the trace of the ticks that ran, a summary that says it was
/// interrupted, and no temporary file (before, the half-written trace stayed behind as
/// `.trace.jsonl.tmpPID`); exit status 128 + the signal.
#[test]
fn an_interrupted_run_keeps_its_record_whole() {
    use std::time::Instant;
    let robot = domain("robot.dom");
    for (sig, code) in [("-INT", 130), ("-TERM", 143), ("-HUP", 129)] {
        let s = Scratch::new("run-interrupted");
        let dir = s.path("out");
        let mut run = Running(
            Command::new(bin("uplan"))
                .args(["run", robot.to_str().unwrap(), "-n", "2"])
                .args(["--goals", "loc=site;loc=dock", "--ticks", "100000000"])
                .arg("--out")
                .arg(&dir)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        // Interrupted once the trace is being written, not before the run began.
        let names = || -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(&dir)
                .map(|d| {
                    d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                        .collect()
                })
                .unwrap_or_default();
            v.sort();
            v
        };
        let until = Instant::now() + Duration::from_secs(60);
        while !names().iter().any(|n| n.starts_with(".trace.jsonl.tmp")) {
            assert!(Instant::now() < until, "the trace never started");
            assert!(run.0.try_wait().unwrap().is_none(), "the run ended early");
            std::thread::sleep(Duration::from_millis(20));
        }
        uplan_tests::launch::kill(run.0.id(), sig);
        let until = Instant::now() + Duration::from_secs(30);
        let status = loop {
            if let Some(st) = run.0.try_wait().unwrap() {
                break st;
            }
            assert!(Instant::now() < until, "{sig}: the run did not stop");
            std::thread::sleep(Duration::from_millis(20));
        };
        assert_eq!(status.code(), Some(code), "{sig}");
        assert_eq!(names(), ["run.json", "trace.jsonl"], "{sig}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
        assert_eq!(summary["interrupted"], true, "{sig}");
        let trace = std::fs::read_to_string(dir.join("trace.jsonl")).unwrap();
        assert!(trace.ends_with('\n'), "{sig}: the last line is whole");
        let ticks = summary["ticks"].as_u64().unwrap();
        assert!(ticks > 0, "{sig}");
        assert_eq!(trace.lines().count() as u64, ticks, "{sig}");
    }
}

/// A record that cannot grow — a full disk, here a cap on file size (RLIMIT_FSIZE, which
/// fails a write past it the way ENOSPC does: what fits is written) — ends the launch
/// with exit status 1 and leaves `world.jsonl` and `decisions.jsonl` in whole lines, every
/// one of them a tick's JSON, the last tick that did not fit left out of both; no agent
/// is left, and `summary.json` (small enough to fit) counts the ticks recorded and says
/// why the run stopped, and lists every client's put that the run refused, in a record or
/// in `summary.json`. (Before, `world.jsonl` ended in the half of a line that fitted;
/// then the run ended without a summary; then the refusals of the tick that did not fit
/// were in neither.)
#[test]
fn a_record_that_cannot_grow_ends_in_whole_lines() {
    use std::os::unix::process::CommandExt;
    let s = Scratch::new("record-full");
    let dir = s.path("run");
    uplan_tests::bin("uplan-agent");
    let mut cmd = Command::new(bin("uplan"));
    cmd.args(["launch", domain("rovers.dom").to_str().unwrap(), "-n", "2"])
        .args(["--goal", "sent-r1=t", "--ticks", "200", "--tick-ms", "20"])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(File::create(s.path("stderr")).unwrap());
    // 16 KiB holds the parts (about 11 KiB each) and some 40 ticks of world.jsonl.
    let cap = 16 * 1024;
    unsafe {
        cmd.pre_exec(move || {
            // SAFETY: between fork and exec only async-signal-safe calls: setrlimit, signal.
            let limit = libc::rlimit {
                rlim_cur: cap,
                rlim_max: cap,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // A write past the cap then fails with EFBIG instead of killing the writer.
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    let port = uplan_agent::ports::listen_ports(1).unwrap()[0];
    cmd.args(["--port", &port.to_string()]);
    let mut run = Running(cmd.spawn().unwrap());
    // A client puts a goal that is not JSON every other tick. Each is refused, and each
    // refusal must be listed in a record or in the summary, even in the tick whose record
    // could not be written (that tick's were once lost).
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let client = refused_puts_until(port, done.clone());
    let until = std::time::Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = run.0.try_wait().unwrap() {
            break st;
        }
        assert!(std::time::Instant::now() < until, "the launch did not end");
        std::thread::sleep(Duration::from_millis(20));
    };
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let puts = client.join().unwrap();
    let left = uplan_tests::launch::leftovers(&dir);
    let err = std::fs::read_to_string(s.path("stderr")).unwrap();
    assert!(left.is_empty(), "agents left running: {left:?}");
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("world.jsonl"), "{err}");
    for file in ["world.jsonl", "decisions.jsonl"] {
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        assert!(!text.is_empty() && text.ends_with('\n'), "{file}: {text:?}");
        for line in text.lines() {
            serde_json::from_str::<serde_json::Value>(line)
                .unwrap_or_else(|e| panic!("{file}: {e}: {line}"));
        }
    }
    let world = std::fs::read_to_string(dir.join("world.jsonl")).unwrap();
    assert!(
        world.len() < cap as usize && world.lines().count() < 200,
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let ticks = world.lines().count() as u64;
    assert_eq!(summary["ticks"], ticks, "{summary}");
    assert_eq!(summary["interrupted"], true, "{summary}");
    assert!(
        summary["record_error"]
            .as_str()
            .is_some_and(|e| e.contains("world.jsonl")),
        "{summary}"
    );
    let decisions = std::fs::read_to_string(dir.join("decisions.jsonl")).unwrap();
    assert_eq!(decisions.lines().count() as u64, 2 * ticks, "{err}");
    assert!(
        err.contains(&format!("stopped the run after {ticks} ticks")),
        "{err}"
    );
    let refusals = err.matches("refused a client's goal").count();
    let listed: usize = world
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .chain([summary["client_rejected_unreported"].clone()])
        .map(|v| {
            let list = if v.is_array() {
                &v
            } else {
                &v["client_rejected"]
            };
            list.as_array().map_or(0, Vec::len)
        })
        .sum();
    assert!(refusals > 0 && puts > 0, "{puts} puts: {err}");
    assert_eq!(listed, refusals, "{summary}\n{err}");
}

/// Put a goal that is not JSON on every run's goal key of the router at `port`, every
/// 40 ms, until `done`; the count of puts.
fn refused_puts_until(
    port: u16,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<usize> {
    std::thread::spawn(move || {
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(async {
            let mut c = zenoh::Config::default();
            let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
            c.insert_json5("mode", "\"client\"").unwrap();
            c.insert_json5("connect/endpoints", &endpoint).unwrap();
            c.insert_json5("scouting/multicast/enabled", "false")
                .unwrap();
            let stop = || done.load(std::sync::atomic::Ordering::Relaxed);
            // The router comes up after the compile: try until it does, or the run ends.
            let session = loop {
                match zenoh::open(c.clone()).await {
                    Ok(s) => break s,
                    Err(_) if !stop() => tokio::time::sleep(Duration::from_millis(20)).await,
                    Err(_) => return 0,
                }
            };
            let mut puts = 0;
            while !stop() {
                if session.put("uplan/*/client/goal", "not json").await.is_ok() {
                    puts += 1;
                }
                tokio::time::sleep(Duration::from_millis(40)).await;
            }
            let _ = session.close().await;
            puts
        })
    })
}

/// An `--out` that exists as a regular file is refused before any work, saying that it
/// must be a directory, not "File exists" after the run; the file is left as it was.
#[test]
fn an_out_that_is_a_file_is_refused_as_not_a_directory() {
    let s = Scratch::new("out-file");
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let rovers = domain("rovers.dom");
    let rovers = rovers.to_str().unwrap();
    let file = s.file("results", "keep me");
    for args in [
        vec!["run", paper, "-n", "2", "--goals", "at=b", "--out", &file],
        vec![
            "launch",
            rovers,
            "-n",
            "2",
            "--goal",
            "sent-r1=t",
            "--out",
            &file,
        ],
        vec![
            "bench", "coverage", paper, "--goals", "at=b", "--out", &file,
        ],
        vec!["bench", "scaling", "--quick", "--out", &file],
    ] {
        let o = uplan(&args, "");
        status(&o, 2, &[&format!("--out {file}: not a directory")]);
        assert_eq!(
            std::fs::read_to_string(&file).unwrap(),
            "keep me",
            "{args:?}"
        );
    }
    // So is an --out of launch whose parts/ is a file, before the compile, not after it.
    let with_file = s.path("with-file");
    std::fs::create_dir_all(&with_file).unwrap();
    std::fs::write(with_file.join("parts"), "keep me").unwrap();
    let args = ["launch", rovers, "-n", "2", "--goal", "sent-r1=t", "--out"];
    let o = uplan(&[&args[..], &[with_file.to_str().unwrap()]].concat(), "");
    status(&o, 2, &["parts is not a directory"]);
    assert_eq!(
        std::fs::read_to_string(with_file.join("parts")).unwrap(),
        "keep me"
    );
    assert!(!with_file.join("logs").exists(), "nothing made");
    // A directory still passes, and so does one that is yet to be made.
    let dir = s.path("new");
    let o = uplan(
        &[
            "run",
            paper,
            "-n",
            "2",
            "--goals",
            "at=b",
            "--ticks",
            "3",
            "--out",
            dir.to_str().unwrap(),
        ],
        "",
    );
    status(&o, 0, &[]);
    assert!(dir.join("trace.jsonl").is_file());
}

/// An `-o` that cannot be written as a file is refused before the compile — before the
/// domain is even read, so a broken one is not what the error is about — and an export's
/// `.nnf` and labels are written together or not at all.
#[test]
fn an_output_file_that_cannot_be_one_is_refused_before_the_compile() {
    let s = Scratch::new("out-unwritable");
    let broken = s.file("broken.dom", "(make-var :name x");
    let dir = s.path("dir");
    std::fs::create_dir(&dir).unwrap();
    let dir = dir.to_str().unwrap();
    let missing = s.path("missing/x.unp");
    let missing = missing.to_str().unwrap();
    let slash = format!("{}/", s.path("new").display());
    for (out, code, why) in [
        (
            dir,
            2,
            format!("-o {dir}: a directory; -o names a file to write"),
        ),
        (
            &slash,
            2,
            format!("-o {slash}: names a directory (it ends in '/')"),
        ),
        (missing, 1, format!("{missing}: No such file or directory")),
    ] {
        let o = uplan(&["compile", &broken, "-n", "1", "-o", out], "");
        status(&o, code, &[&why]);
        assert!(!text(&o).1.contains("broken.dom"), "{}", text(&o).1);
    }
    let paper = domain("paper.dom");
    let nnf = s.path("p.nnf");
    let nnf = nnf.to_str().unwrap();
    let labels = s.path("missing/labels.json");
    let export = [
        "export",
        "nnf",
        paper.to_str().unwrap(),
        "-n",
        "1",
        "-o",
        nnf,
    ];
    let o = uplan(
        &[&export[..], &["--labels", labels.to_str().unwrap()]].concat(),
        "",
    );
    status(&o, 1, &["labels.json: No such file or directory"]);
    assert!(!Path::new(nnf).exists(), "the .nnf went without its labels");
    let labels = s.path("labels.json");
    let o = uplan(
        &[&export[..], &["--labels", labels.to_str().unwrap()]].concat(),
        "",
    );
    status(&o, 0, &[]);
    assert!(Path::new(nnf).is_file() && labels.is_file());
    // The default output keeps the domain file's name byte for byte, in the current
    // directory, and the line that names it escapes what a terminal would act on.
    use std::os::unix::ffi::OsStrExt;
    let name = std::ffi::OsStr::from_bytes(b"\xff\x1b.dom");
    std::fs::copy(&paper, s.path("x").with_file_name(name)).unwrap();
    let o = Command::new(bin("uplan"))
        .current_dir(&s.0)
        .args([
            std::ffi::OsStr::new("compile"),
            name,
            "-n".as_ref(),
            "1".as_ref(),
        ])
        .output()
        .unwrap();
    status(&o, 0, &[]);
    let out = text(&o).0;
    assert!(
        out.contains("-1.unp (11 nodes") && !out.contains('\x1b'),
        "{out}"
    );
    let made = std::ffi::OsStr::from_bytes(b"\xff\x1b-1.unp");
    assert!(
        s.0.join(made).is_file(),
        "{:?}",
        std::fs::read_dir(&s.0).unwrap().collect::<Vec<_>>()
    );
}

/// The smallest sweep of `bench scaling` (a few seconds: one run of one agent and one
/// tick, two round-trip measurements of 10 pings), with `extra` options after it.
fn tiny_sweep<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "bench",
        "scaling",
        "--agents",
        "1",
        "-n",
        "1",
        "--ticks",
        "1",
        "--coupling",
        "none",
        "--pings",
        "10",
    ];
    args.extend_from_slice(extra);
    args
}

/// `bench scaling` and `bench coverage` write their figures into `--out DIR`'s `img`: a
/// DIR/img that exists as a file is refused (exit status 2), and a DIR that cannot be made
/// (under a regular file) is an I/O error (exit status 1), both before anything is
/// measured, not once the measurements are in and then lost. `--from-json` likewise.
#[test]
fn an_out_whose_figures_cannot_go_in_is_refused_before_any_work() {
    let s = Scratch::new("out-img");
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let saved = uplan_tests::root().join("docs/scaling.json");
    let saved = saved.to_str().unwrap();
    let file = s.file("file", "keep me");
    let under_file = format!("{file}/sub");
    let dir = s.path("out");
    std::fs::create_dir(&dir).unwrap();
    let img = s.file("out/img", "keep me too");
    let dir = dir.to_str().unwrap();
    for out in [dir, under_file.as_str()] {
        let (code, needles) = match out == dir {
            true => (2, vec![format!("--out {dir}: {img} is not a directory")]),
            false => (1, vec![format!("--out {out}: cannot make {out}/img: ")]),
        };
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        for args in [
            tiny_sweep(&["--json", "--out", out]),
            vec!["bench", "scaling", "--from-json", saved, "--out", out],
            vec![
                "bench", "coverage", paper, "--goals", "at=b", "--json", "--out", out,
            ],
        ] {
            let o = uplan_tests::uplan_within(&args, Duration::from_secs(120));
            status(&o, code, &needles);
            let (stdout, stderr) = text(&o);
            assert!(stdout.is_empty(), "{args:?}: {stdout}");
            // Nothing was measured: neither command said it was measuring.
            for progress in ["uplan: scaling: ", "coverage: "] {
                assert!(!stderr.contains(progress), "{args:?}: {stderr}");
            }
        }
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    assert_eq!(std::fs::read_to_string(&img).unwrap(), "keep me too");
}

/// `bench coverage` of several domains checks every domain's goals and state count before
/// it measures the first: a bad goal, or too many states, in the second domain is refused
/// (exit status 2, naming it) with nothing measured and no `--out` made. It was refused
/// only once the first domain's measurements were in, and lost them.
#[test]
fn coverage_checks_every_domain_before_measuring_any() {
    let s = Scratch::new("coverage-late");
    let robot = domain("robot.dom");
    let robot = robot.to_str().unwrap();
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let wide: String = (0..20)
        .map(|i| format!("(make-op :name o{i} :prec (v{i}=a) :post (v{i}=b))\n"))
        .collect();
    let wide = s.file("wide.dom", &wide);
    let out = s.path("out");
    let out = out.to_str().unwrap();
    for (second, goal, needle) in [
        (
            paper,
            "at=zz",
            "paper.dom: --goals: goal 1: unknown value 'zz'",
        ),
        (wide.as_str(), "v0=b", "1048576 complete states"),
    ] {
        let args = [
            "bench", "coverage", robot, second, "--goals", "loc=site", "--goals", goal, "--max-n",
            "2", "--ticks", "10", "--out", out,
        ];
        let o = uplan_tests::uplan_within(&args, Duration::from_secs(120));
        status(&o, 2, &[needle]);
        let (_, stderr) = text(&o);
        assert!(!stderr.contains("coverage: "), "{second}: {stderr}");
        assert!(!Path::new(out).exists(), "{second}: {out} was made");
    }
}

/// With `--json`, what `bench scaling` and `bench coverage` measured is printed before
/// the pages are written: a page that cannot be written (here its path is a directory) is
/// exit status 1 after the JSON is out, not instead of it.
#[test]
fn the_measurements_are_printed_before_the_pages_are_written() {
    let s = Scratch::new("json-first");
    bin("uplan-agent");
    let paper = domain("paper.dom");
    let paper = paper.to_str().unwrap();
    let out = s.path("out");
    for page in ["scaling.md", "coverage.md"] {
        std::fs::create_dir_all(out.join(page)).unwrap();
    }
    let out = out.to_str().unwrap();
    for (args, page, items) in [
        (tiny_sweep(&["--json", "--out", out]), "scaling.md", "runs"),
        (
            vec![
                "bench", "coverage", paper, "--goals", "at=b", "--max-n", "1", "--ticks", "10",
                "--json", "--out", out,
            ],
            "coverage.md",
            "domains",
        ),
    ] {
        let o = uplan_tests::uplan_within(&args, Duration::from_secs(120));
        status(&o, 1, &[&format!("{out}/{page}: ")]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("{args:?}: no JSON on standard output: {e}"));
        assert_eq!(v[items].as_array().map(Vec::len), Some(1), "{v}");
    }
}

/// A launch into a directory that holds an earlier run's record removes that record
/// before it writes anything, so that what it leaves is its own even when it fails: here
/// the router's port is taken, and the old `summary.json`, `world.jsonl` and `agents.json`
/// (whose pids a reader would signal) and the part of an agent this run does not have are
/// gone, the new parts there, and the user's other files untouched. An input named like a
/// file of the earlier record is refused first (exit status 2) and kept.
#[test]
fn a_launch_clears_an_earlier_run_first() {
    let s = Scratch::new("earlier-run");
    let out = s.path("out");
    for sub in ["parts", "logs"] {
        std::fs::create_dir_all(out.join(sub)).unwrap();
    }
    let earlier = ["summary.json", "world.jsonl", "agents.json", "parts/9.part"];
    for f in earlier {
        std::fs::write(out.join(f), "{}").unwrap();
    }
    std::fs::write(out.join("notes.txt"), "keep").unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let rovers = domain("rovers.dom");
    let launch = |input: &Path| {
        let mut args = vec!["launch", input.to_str().unwrap(), "-n", "2", "--goal"];
        args.extend(["sent-r1=t", "--ticks", "2", "--port", &port]);
        uplan(
            &[args.as_slice(), &["--out", out.to_str().unwrap()]].concat(),
            "",
        )
    };

    // The domain is where the earlier run's log of agent 9 is.
    let input = out.join("logs/9.log");
    std::fs::copy(&rovers, &input).unwrap();
    let o = launch(&input);
    status(
        &o,
        2,
        &["9.log is the same file as the input", "lose an input"],
    );
    assert!(
        out.join("summary.json").is_file(),
        "refused, nothing removed"
    );

    let o = launch(&rovers);
    let (_, err) = text(&o);
    status(&o, 1, &["cannot start the Zenoh router"]);
    // Said once, by uplan, without Zenoh's source locations.
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.trim_end()
            .ends_with("Address already in use (os error 98)")
            && !err.contains(".rs:"),
        "{err}"
    );
    for f in earlier.iter().chain(&["logs/9.log"]) {
        assert!(!out.join(f).exists(), "{f} of the earlier run is left");
    }
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "keep"
    );
    assert!(out.join("parts/0.part").is_file() && out.join("parts/1.part").is_file());
    drop(taken);
}
