//! Zenoh key expressions of a run. Agents are named by index, not by name: agent names are
//! any symbol of the domain language and may hold characters that key expressions reserve
//! (`*`, `$`, `?`, `#`, `/`).

/// Is `run` usable as one chunk of a key expression (and as a file name)?
pub fn valid_run_id(run: &str) -> bool {
    !run.is_empty()
        && run.len() <= 64
        && run
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
        && !run.starts_with('.')
}

/// World → all agents: `Tick` and `Stop`.
pub fn tick(run: &str) -> String {
    format!("uplan/{run}/tick")
}

/// Child → parent `to`: tables.
pub fn table(run: &str, to: usize) -> String {
    format!("uplan/{run}/table/{to}")
}

/// Parent → child `to`: choices.
pub fn choice(run: &str, to: usize) -> String {
    format!("uplan/{run}/choice/{to}")
}

/// Agents → world: decisions.
pub fn decision(run: &str) -> String {
    format!("uplan/{run}/decision")
}

/// Liveliness token of agent `agent`.
pub fn alive(run: &str, agent: usize) -> String {
    format!("uplan/{run}/alive/{agent}")
}

/// Liveliness tokens of every agent.
pub fn alive_all(run: &str) -> String {
    format!("uplan/{run}/alive/*")
}

/// The agent index at the end of a liveliness key, if it is one of this run's.
pub fn alive_agent(run: &str, key: &str) -> Option<usize> {
    key.strip_prefix(&format!("uplan/{run}/alive/"))?
        .parse()
        .ok()
}

/// Liveliness token of the coordinator: agents leave when it goes.
pub fn world(run: &str) -> String {
    format!("uplan/{run}/world")
}

/// The client API of a run (JSON, by name; see the coordinator's `launch::client` and
/// docs/python.md): `info` (queryable), `decisions` (the world publishes one record per
/// tick), `goal` and `observation` (queryable for an acknowledged change, subscriber for a
/// fire-and-forget one), `end` (the world publishes once, after the last record, when the
/// run ends). Every reply is on the run's own key, never on a query's wildcard.
pub fn client(run: &str, what: &str) -> String {
    format!("uplan/{run}/client/{what}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        assert_eq!(alive_agent("r1", &alive("r1", 12)), Some(12));
        assert_eq!(alive_agent("r1", &alive("r2", 12)), None);
        assert_eq!(alive_agent("r1", "uplan/r1/alive/x"), None);
        assert_eq!(client("r1", "goal"), "uplan/r1/client/goal");
        assert_eq!(client("r1", "end"), "uplan/r1/client/end");
        assert!(valid_run_id("1712-ab_c.d"));
        assert!(
            !valid_run_id("a/b") && !valid_run_id("*") && !valid_run_id("") && !valid_run_id("..")
        );
    }
}
