//! Listening ports on 127.0.0.1 that stay free until they are bound: for the agents'
//! direct links, and for a router whose port is chosen before it opens.
//!
//! `uplan launch` picks each parent agent's port before the agent starts; the agent binds
//! it a moment later, and a restarted agent binds it again, so that its children find it
//! where they knock. The port must stay free all that time. A port the kernel hands out
//! for a bind to port 0 comes from the *ephemeral range*, the same range from which every
//! outgoing TCP connection takes its source port, and a run of K agents opens about 2K
//! connections (to the router, to the parents) while its parents are starting: in one
//! sweep of `bench scaling` that took an agent's chosen port twice in 74 runs (K = 32 and
//! K = 64: "Address already in use", the agent never joined). A port *below* the
//! ephemeral range is never given to an outgoing connection, so only a process that asks
//! for that very port can take it; each port is still checked free when it is chosen, and
//! the search starts at a random place, so that two launches at once rarely meet.
//! `bench scaling` and the fault tests take the port they give `uplan launch --port` from
//! here too: the launch opens its router on it only after compiling.

use std::hash::{BuildHasher, Hasher};
use std::net::TcpListener;

/// Where Linux says the ephemeral range is.
const RANGE_FILE: &str = "/proc/sys/net/ipv4/ip_local_port_range";
/// Linux's default ephemeral range, when the file cannot be read.
const DEFAULT_RANGE: (u16, u16) = (32768, 60999);
/// How many ports below the ephemeral range to choose from.
const SPAN: u16 = 12288;
/// Ports below this are left alone (well-known and registered services).
const LOWEST: u16 = 10000;

/// `"32768\t60999\n"` as `(32768, 60999)`.
fn parse_range(text: &str) -> Option<(u16, u16)> {
    let mut it = text.split_whitespace().map(|w| w.parse::<u16>().ok());
    match (it.next()??, it.next()??) {
        (lo, hi) if lo <= hi => Some((lo, hi)),
        _ => None,
    }
}

/// The ports to choose from for an ephemeral range starting at `ephemeral_lo`: up to
/// [`SPAN`] ports just below it, none below [`LOWEST`]. Empty when the range starts too low
/// to leave room.
fn candidates(ephemeral_lo: u16) -> std::ops::Range<u16> {
    let lo = ephemeral_lo.saturating_sub(SPAN).max(LOWEST);
    lo..ephemeral_lo.max(lo)
}

/// `count` distinct ports of 127.0.0.1, each free when chosen and outside the ephemeral
/// range. Falls back to ports the kernel chooses (in that range) only when the range leaves
/// no room below it.
pub fn listen_ports(count: usize) -> Result<Vec<u16>, String> {
    let (ephemeral_lo, _) = std::fs::read_to_string(RANGE_FILE)
        .ok()
        .and_then(|t| parse_range(&t))
        .unwrap_or(DEFAULT_RANGE);
    let range = candidates(ephemeral_lo);
    let span = range.len();
    if span == 0 {
        return (0..count).map(|_| kernel_port()).collect();
    }
    // A random start without a random-number crate: std seeds every RandomState afresh.
    let start = std::collections::hash_map::RandomState::new()
        .build_hasher()
        .finish() as usize
        % span;
    let mut ports = Vec::with_capacity(count);
    for i in 0..span {
        if ports.len() == count {
            break;
        }
        let port = range.start + ((start + i) % span) as u16;
        if TcpListener::bind(("127.0.0.1", port)).is_ok() {
            ports.push(port);
        }
    }
    if ports.len() < count {
        return Err(format!(
            "only {} of the {count} listening ports needed are free on 127.0.0.1 in {}..{}",
            ports.len(),
            range.start,
            range.end
        ));
    }
    Ok(ports)
}

/// A port the kernel chooses, from the ephemeral range.
fn kernel_port() -> Result<u16, String> {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free TCP port on 127.0.0.1: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ephemeral_range_is_read_as_linux_writes_it() {
        assert_eq!(parse_range("32768\t60999\n"), Some((32768, 60999)));
        assert_eq!(parse_range("1024 65535"), Some((1024, 65535)));
        assert_eq!(parse_range("60999 32768"), None);
        assert_eq!(parse_range("32768"), None);
        assert_eq!(parse_range("many ports"), None);
    }

    #[test]
    fn candidates_lie_below_the_ephemeral_range_and_above_the_services() {
        assert_eq!(candidates(32768), 20480..32768);
        assert_eq!(candidates(15000), 10000..15000);
        assert!(candidates(10000).is_empty());
        assert!(candidates(1024).is_empty());
    }

    #[test]
    fn chosen_ports_are_distinct_free_and_outside_the_ephemeral_range() {
        let ports = listen_ports(64).unwrap();
        assert_eq!(ports.len(), 64);
        let mut distinct = ports.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), 64, "{ports:?}");
        let (lo, hi) = std::fs::read_to_string(RANGE_FILE)
            .ok()
            .and_then(|t| parse_range(&t))
            .unwrap_or(DEFAULT_RANGE);
        if !candidates(lo).is_empty() {
            assert!(
                ports.iter().all(|p| !(lo..=hi).contains(p)),
                "{ports:?} against {lo}..={hi}"
            );
        }
        // Free: each one binds (they were only checked, never held).
        for p in ports {
            assert!(TcpListener::bind(("127.0.0.1", p)).is_ok(), "port {p}");
        }
    }
}
