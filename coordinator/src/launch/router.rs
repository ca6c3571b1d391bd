//! The embedded Zenoh router: one session in `router` mode, listening on 127.0.0.1. The
//! agents are its clients, so links stay O(agents) rather than a peer mesh, and the world
//! publishes and subscribes on the router's own session ([`Net`]).
//!
//! `--faults router-restart@T` closes that session and opens a new one on the same port:
//! every agent loses its link, reconnects by itself, and declares its subscriptions and
//! token again; the world declares its own again on the new session.
//!
//! The router's session also serves the client API ([`super::client`]): the `info`
//! queryable, the `decisions` publisher, and the `goal` and `observation` keys.

use super::client::{Kind, Request};
use super::Event;
use std::path::Path;
use std::time::Duration;
use tokio::sync::mpsc;
use uplan_agent::keys;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::Queryable;
use zenoh::sample::SampleKind;
use zenoh::Config;

pub struct Router {
    pub session: zenoh::Session,
    /// What the agents connect to, e.g. `tcp/127.0.0.1:41234`.
    pub endpoint: String,
}

/// The world's tick publisher, and the only statement of its QoS: the RTT probe
/// (`bench scaling`) pings with it too, so that its yardstick travels as a tick does.
/// Blocking, so that no tick is dropped to relieve congestion; the highest interactive
/// priority; express, since a tick is the one message the world sends at a time and
/// batching could only hold it back.
pub fn declare_tick_publisher(
    session: &zenoh::Session,
    key: String,
) -> impl zenoh::Resolve<zenoh::Result<Publisher<'static>>> + '_ {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::InteractiveHigh)
        .express(true)
}

/// The router's configuration: the user's file (if any) as the base; mode, listen
/// endpoint and scouting are always ours. Multicast scouting is off (one host, nothing to
/// discover), and so is the scouting delay, which otherwise holds a router's open for
/// about half a second (ZENOH-NOTES).
fn config(base: Option<&Path>, port: u16, lease_ms: Option<u64>) -> Result<Config, String> {
    let mut c = match base {
        Some(p) => Config::from_file(p).map_err(|e| {
            format!(
                "{}: bad Zenoh configuration: {}",
                uplan_compiler::error::path(p),
                uplan_agent::zenoh_config_error(&e.to_string())
            )
        })?,
        None => Config::default(),
    };
    for (k, v) in [
        ("mode", "\"router\"".to_string()),
        ("listen/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/delay", "0".to_string()),
    ]
    .into_iter()
    .chain(lease_ms.map(|l| ("transport/link/tx/lease", l.to_string())))
    {
        c.insert_json5(k, &v).map_err(|e| {
            format!(
                "Zenoh configuration {k}={v}: {}",
                uplan_agent::zenoh_config_error(&e.to_string())
            )
        })?;
    }
    Ok(c)
}

/// The link lease the router and the agents run with, ms: `--lease-ms`, else the user's
/// configuration file's, else Zenoh's default — as the router's configuration has it,
/// so that `summary.json` says what the run used rather than what the default is.
pub fn lease_ms(base: Option<&Path>, lease_ms: Option<u64>) -> Result<u64, String> {
    let c = config(base, 0, lease_ms)?;
    c.get_json("transport/link/tx/lease")
        .ok()
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| "the Zenoh configuration has no link lease".to_string())
}

/// Open the router on `port`, or on a free port.
pub async fn open(
    base: Option<&Path>,
    port: Option<u16>,
    lease_ms: Option<u64>,
) -> Result<Router, String> {
    // A given port is tried once; a free one up to three times.
    let attempts = if port.is_some() { 1 } else { 3 };
    let mut last = String::new();
    for _ in 0..attempts {
        let p = match port {
            Some(p) => p,
            // Free a moment ago; the short race with other processes is covered by
            // retrying.
            None => uplan_agent::ports::listen_ports(1)?[0],
        };
        // A port in use is found here first: Zenoh would log a WARN naming its own source
        // files before returning the same error. (std binds with SO_REUSEADDR, so a port
        // that the router held a moment ago, as on a router restart, is free here.)
        if let Err(e) = std::net::TcpListener::bind(("127.0.0.1", p)) {
            last = format!("cannot start the Zenoh router on 127.0.0.1:{p}: {e}");
            continue;
        }
        match zenoh::open(config(base, p, lease_ms)?).await {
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

/// The router and what the world declares on it.
pub struct Net {
    pub router: Router,
    pub tick_pub: Option<Publisher<'static>>,
    /// The client API's per-tick records.
    pub client_pub: Option<Publisher<'static>>,
    token: LivelinessToken,
    subs: Vec<Subscriber<()>>,
    queryables: Vec<Queryable<()>>,
    /// The client API's `goal` and `observation` keys, undeclared when the run's loop
    /// ends: from then on no change can be taken.
    changes: Vec<(Queryable<()>, Subscriber<()>)>,
    /// The run id, for the client API's keys.
    run: String,
}

/// How the router is opened, to open it again the same way.
pub struct NetConfig<'a> {
    pub base: Option<&'a Path>,
    pub port: Option<u16>,
    pub lease_ms: Option<u64>,
    pub run: &'a str,
    /// The reply to the client API's `info` query.
    pub info: &'a str,
}

impl Net {
    /// Open the router and declare the world's token (agents leave when it is gone for
    /// long), its subscriptions to decisions and to the agents' tokens, the tick
    /// publisher, and the client API.
    pub async fn open(c: &NetConfig<'_>, tx: &mpsc::UnboundedSender<Event>) -> Result<Net, String> {
        let router = open(c.base, c.port, c.lease_ms).await?;
        let session = &router.session;
        let run = c.run;
        let zerr = |what: &str, e: zenoh::Error| format!("Zenoh {what}: {e}");
        let token = session
            .liveliness()
            .declare_token(keys::world(run))
            .await
            .map_err(|e| zerr("liveliness token", e))?;
        let decisions = {
            let tx = tx.clone();
            session
                .declare_subscriber(keys::decision(run))
                .callback(move |s| {
                    tracing::trace!(target: uplan_agent::run::TIMELINE, "received a decision");
                    let _ = tx.send(Event::Decision(s.payload().to_bytes().into_owned()));
                })
                .await
                .map_err(|e| zerr("subscriber", e))?
        };
        let alive = {
            let (tx, run) = (tx.clone(), run.to_string());
            session
                .liveliness()
                .declare_subscriber(keys::alive_all(&run))
                .history(true)
                .callback(move |s| {
                    if let Some(i) = keys::alive_agent(&run, s.key_expr().as_str()) {
                        let _ = tx.send(Event::Alive(i, s.kind() == SampleKind::Put));
                    }
                })
                .await
                .map_err(|e| zerr("liveliness subscriber", e))?
        };
        let tick_pub = declare_tick_publisher(session, keys::tick(run))
            .await
            .map_err(|e| zerr("publisher", e))?;

        let client_pub = session
            .declare_publisher(keys::client(run, "decisions"))
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| zerr("publisher", e))?;
        let info = c.info.to_string();
        let info_key = keys::client(run, "info");
        let queryables = vec![session
            .declare_queryable(info_key.clone())
            .callback(move |q| {
                let info = info.clone();
                let key = info_key.clone();
                tokio::spawn(async move {
                    // On the run's own key, whatever the query asked for (most ask
                    // `uplan/*/client/info`): a reply on the query's wildcard would look the
                    // same from every run, and a client could not tell two runs apart.
                    if let Err(e) = q.reply(key, info).await {
                        tracing::warn!("replying to a client's info query: {e}");
                    }
                });
            })
            .await
            .map_err(|e| zerr("queryable", e))?];
        let subs = vec![decisions, alive];
        let mut changes = Vec::new();
        // Changes come as queries (acknowledged) or as puts (fire and forget); both go to
        // the world, which checks them against the domain.
        for kind in [Kind::Goal, Kind::Observation] {
            let key = keys::client(run, kind.key());
            let (tx_q, reply_key) = (tx.clone(), key.clone());
            let queryable = session
                .declare_queryable(&key)
                .callback(move |q| {
                    let payload = q.payload().map(|p| p.to_bytes().into_owned());
                    let _ = tx_q.send(Event::Client(Request {
                        kind,
                        payload: payload.unwrap_or_default(),
                        query: Some((q, reply_key.clone())),
                    }));
                })
                .await
                .map_err(|e| zerr("queryable", e))?;
            let tx_p = tx.clone();
            let subscriber = session
                .declare_subscriber(&key)
                .callback(move |s| {
                    let _ = tx_p.send(Event::Client(Request {
                        kind,
                        payload: s.payload().to_bytes().into_owned(),
                        query: None,
                    }));
                })
                .await
                .map_err(|e| zerr("subscriber", e))?;
            changes.push((queryable, subscriber));
        }
        Ok(Net {
            router,
            tick_pub: Some(tick_pub),
            client_pub: Some(client_pub),
            token,
            subs,
            queryables,
            changes,
            run: run.to_string(),
        })
    }

    /// Stop taking the clients' changes: the run will not apply any more.
    pub fn undeclare_changes(&mut self) {
        self.changes.clear();
    }

    /// Tell the clients that the run has ended: `end` on `uplan/R/client/end`, with the
    /// records' QoS, so that it comes after the last record.
    pub async fn publish_end(&self, end: serde_json::Value) {
        let sent = self
            .router
            .session
            .put(keys::client(&self.run, "end"), end.to_string())
            .congestion_control(CongestionControl::Block)
            .await;
        if let Err(e) = sent {
            tracing::warn!("telling the clients that the run ended: {e}");
        }
    }

    /// The port the router listens on.
    pub fn port(&self) -> Option<u16> {
        self.router.endpoint.rsplit(':').next()?.parse().ok()
    }

    /// Undeclare everything and close the router, bounded in time.
    pub async fn close(self) {
        let Net {
            router,
            tick_pub,
            client_pub,
            token,
            subs,
            queryables,
            changes,
            run: _,
        } = self;
        drop((tick_pub, client_pub, token, subs, queryables, changes));
        let _ = tokio::time::timeout(Duration::from_secs(2), router.session.close()).await;
    }

    /// Close the router and open it again on the same port. The port can take a moment
    /// to be free again, so opening is retried for up to a second.
    pub async fn restart(
        self,
        c: &NetConfig<'_>,
        tx: &mpsc::UnboundedSender<Event>,
    ) -> Result<Net, String> {
        let port = self.port();
        self.close().await;
        let c = NetConfig { port, ..*c };
        let mut last = String::new();
        for _ in 0..20 {
            match Net::open(&c, tx).await {
                Ok(n) => return Ok(n),
                Err(e) => last = e,
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        Err(format!("router restart: {last}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lease_is_the_option_then_the_file_then_zenoh_default() {
        let scratch = crate::sink::Dir::new("lease");
        let dir = scratch.0.clone();
        let file = dir.join("zenoh.json5");
        std::fs::write(&file, "{ transport: { link: { tx: { lease: 2500 } } } }").unwrap();
        let got = [
            lease_ms(None, None),
            lease_ms(Some(&file), None),
            lease_ms(Some(&file), Some(300)),
            lease_ms(None, Some(300)),
        ];
        assert_eq!(got, [Ok(10_000), Ok(2500), Ok(300), Ok(300)]);
    }
}
