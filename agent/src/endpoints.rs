//! Zenoh endpoints as the agent's options take them: checked before they reach Zenoh,
//! whose own refusal comes out of its configuration as a debug dump with paths into its
//! source.

/// `text` if it is an endpoint this build of Zenoh can use: `tcp/HOST:PORT`, optionally
/// followed by Zenoh's `?metadata` and `#config` (the workspace enables `transport_tcp`
/// only). The value parser of every endpoint option (`uplan-agent --connect`, `--listen`,
/// `--parent`, `uplan bench rtt-echo --connect`), so that a bad one is a usage error
/// naming the option and the value: Zenoh's own refusal comes out of its configuration
/// as a debug dump (`Json5Err(Message { msg: "Endpoints must be ...", location: ... })`)
/// and a syntactically valid one with a bad port only as a failed connect, later.
pub fn endpoint(text: &str) -> Result<String, String> {
    const FORM: &str = "write tcp/HOST:PORT, for example tcp/127.0.0.1:7447";
    let ep: zenoh::config::EndPoint = text
        .parse()
        .map_err(|_| format!("not a Zenoh endpoint: {FORM}"))?;
    let protocol = ep.protocol();
    if protocol.as_str() != "tcp" {
        return Err(format!(
            "Zenoh speaks TCP only here, not {}: {FORM}",
            protocol.as_str()
        ));
    }
    let address = ep.address();
    match address.as_str().rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => {
            Ok(text.to_string())
        }
        _ => Err(format!(
            "'{}' is not HOST:PORT with a port of 0 to 65535: {FORM}",
            address.as_str()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Endpoints Zenoh's TCP link takes pass as given; anything else is refused with a
    /// message that says the form, never Zenoh's debug dump.
    #[test]
    fn endpoints_are_tcp_host_and_port() {
        for good in [
            "tcp/127.0.0.1:7447",
            "tcp/localhost:0",
            "tcp/[::1]:65535",
            "tcp/127.0.0.1:7447#iface=lo",
        ] {
            assert_eq!(endpoint(good).as_deref(), Ok(good));
        }
        for (bad, why) in [
            ("bogus", "not a Zenoh endpoint"),
            ("", "not a Zenoh endpoint"),
            ("tcp/", "not a Zenoh endpoint"),
            ("udp/127.0.0.1:7447", "TCP only here, not udp"),
            ("tcp/127.0.0.1", "'127.0.0.1' is not HOST:PORT"),
            ("tcp/127.0.0.1:notaport", "with a port of 0 to 65535"),
            ("tcp/127.0.0.1:65536", "with a port of 0 to 65535"),
            ("tcp/:7447", "':7447' is not HOST:PORT"),
        ] {
            let e = endpoint(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
            assert!(
                e.ends_with("write tcp/HOST:PORT, for example tcp/127.0.0.1:7447"),
                "{bad}: {e}"
            );
            assert!(!e.contains(".rs:") && !e.contains("Json5Err"), "{bad}: {e}");
        }
    }
}
