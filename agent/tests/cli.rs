//! `uplan-agent`'s command line, as a user types it.

use std::process::Command;

/// A bad endpoint in `--connect`, `--listen` or `--parent` is a usage error (exit status
/// 2) that names the option and the value and says the form, before anything is read or
/// opened: Zenoh's own refusal was a debug dump with a path into Zenoh's source
/// (`Json5Err(Message { msg: "... at /root/.cargo/registry/.../endpoint.rs:615.", ...`).
#[test]
fn a_bad_endpoint_is_refused_naming_the_option() {
    for (option, value) in [
        ("--connect", "bogus"),
        ("--listen", "bogus"),
        ("--parent", "bogus"),
        ("--connect", "tcp/127.0.0.1:notaport"),
        ("--parent", "udp/127.0.0.1:7447"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_uplan-agent"))
            .args(["--part", "/nonexistent/0.part", "--run", "x", option, value])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{option} {value}: {err}");
        assert!(
            err.contains(&format!("invalid value '{value}' for '{option} <"))
                && err.contains("write tcp/HOST:PORT, for example tcp/127.0.0.1:7447"),
            "{option} {value}: {err}"
        );
        for dump in ["Json5Err", ".rs:", "/nonexistent"] {
            assert!(!err.contains(dump), "{option} {value}: {err}");
        }
    }
}
