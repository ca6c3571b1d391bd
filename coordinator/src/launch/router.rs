//! The embedded Zenoh router: one session in `router` mode, listening on 127.0.0.1. The
//! agents are its clients, so links stay O(agents) rather than a peer mesh, and the world
//! publishes and subscribes on the router's own session.

use std::path::Path;
use zenoh::Config;

pub struct Router {
    pub session: zenoh::Session,
    /// What the agents connect to, e.g. `tcp/127.0.0.1:41234`.
    pub endpoint: String,
}

/// The router's configuration: the user's file (if any) as the base; mode, listen
/// endpoint and scouting are always ours. Multicast scouting is off (one host, nothing to
/// discover), and so is the scouting delay, which otherwise holds a router's open for
/// about half a second (ZENOH-NOTES).
fn config(base: Option<&Path>, port: u16) -> Result<Config, String> {
    let mut c = match base {
        Some(p) => Config::from_file(p)
            .map_err(|e| format!("{}: bad Zenoh configuration: {e}", p.display()))?,
        None => Config::default(),
    };
    for (k, v) in [
        ("mode", "\"router\"".to_string()),
        ("listen/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/delay", "0".to_string()),
    ] {
        c.insert_json5(k, &v)
            .map_err(|e| format!("Zenoh configuration {k}={v}: {e}"))?;
    }
    Ok(c)
}

/// A port that was free a moment ago. Zenoh is then asked to listen on it; the short race
/// with other processes is covered by retrying in [`open`].
fn free_port() -> Result<u16, String> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free TCP port on 127.0.0.1: {e}"))
}

/// Open the router on `port`, or on a free port.
pub async fn open(base: Option<&Path>, port: Option<u16>) -> Result<Router, String> {
    // A given port is tried once; a free one up to three times.
    let attempts = if port.is_some() { 1 } else { 3 };
    let mut last = String::new();
    for _ in 0..attempts {
        let p = match port {
            Some(p) => p,
            None => free_port()?,
        };
        match zenoh::open(config(base, p)?).await {
            Ok(session) => {
                return Ok(Router {
                    session,
                    endpoint: format!("tcp/127.0.0.1:{p}"),
                })
            }
            Err(e) => last = format!("cannot start the Zenoh router on 127.0.0.1:{p}: {e}"),
        }
    }
    Err(last)
}
