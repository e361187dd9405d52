//! Zenoh sessions from our own settings: a cell's bridge from `[bridge]`, a desk tool from the
//! endpoints it is given, a router of our own. Multicast scouting is off unless a Zenoh
//! configuration file turns it on: a session talks to the endpoints it is told, and nothing
//! else joins by surprise.

use anyhow::Context;
use servo_config::bridge::{BridgeMode, BridgeSection, endpoint_problem};
use zenoh::{Config, Session, Wait};

/// Who opens the session.
#[derive(Debug, Clone)]
pub enum Role<'a> {
    /// A cell's bridge, from its `[bridge]` section.
    Bridge(&'a BridgeSection),
    /// A desk tool connecting to these endpoints (a cell's bridge, or a router).
    Desk {
        connect: &'a [String],
        /// A Zenoh configuration file to start from (TLS certificates, credentials).
        zenoh_config: Option<&'a str>,
        /// Endpoints that do not answer at the start are retried instead of failing the
        /// session (a desk that runs for hours, `servo view`); a lost one is retried either way.
        wait: bool,
    },
    /// A router listening on these endpoints.
    Router { listen: &'a [String] },
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

fn set(c: &mut Config, key: &str, value: &str) -> anyhow::Result<()> {
    c.insert_json5(key, value)
        .map_err(|e| anyhow::anyhow!("Zenoh configuration {key} = {value}: {e}"))
}

fn check_endpoints(what: &str, v: &[String]) -> anyhow::Result<()> {
    for e in v {
        if let Some(p) = endpoint_problem(e) {
            anyhow::bail!("{what}: {p}");
        }
    }
    Ok(())
}

/// The Zenoh configuration of `role` (not opened yet).
pub fn config(role: &Role<'_>) -> anyhow::Result<Config> {
    let file = match role {
        Role::Bridge(b) => (!b.zenoh_config.is_empty()).then_some(b.zenoh_config.as_str()),
        Role::Desk { zenoh_config, .. } => *zenoh_config,
        Role::Router { .. } => None,
    };
    let mut c = match file {
        Some(path) => Config::from_file(path)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("the Zenoh configuration file {path}"))?,
        None => {
            let mut c = Config::default();
            set(&mut c, "scouting/multicast/enabled", "false")?;
            c
        }
    };
    match role {
        Role::Bridge(b) => {
            check_endpoints("bridge.listen", &b.listen)?;
            check_endpoints("bridge.connect", &b.connect)?;
            set(&mut c, "mode", &format!("{:?}", b.mode.zenoh_name()))?;
            if !b.listen.is_empty() {
                set(&mut c, "listen/endpoints", &json_list(&b.listen))?;
            }
            if !b.connect.is_empty() {
                set(&mut c, "connect/endpoints", &json_list(&b.connect))?;
            }
            if b.mode == BridgeMode::Client {
                // A router that is down at the start, or goes away, is waited for (the
                // session retries) instead of ending the bridge.
                set(&mut c, "connect/exit_on_failure", "false")?;
            }
        }
        Role::Desk { connect, wait, .. } => {
            check_endpoints("--remote", connect)?;
            set(&mut c, "mode", "\"peer\"")?;
            set(&mut c, "listen/endpoints", "[]")?;
            set(&mut c, "connect/endpoints", &json_list(connect))?;
            if *wait {
                set(&mut c, "connect/exit_on_failure", "false")?;
            }
        }
        Role::Router { listen } => {
            check_endpoints("--listen", listen)?;
            set(&mut c, "mode", "\"router\"")?;
            set(&mut c, "listen/endpoints", &json_list(listen))?;
        }
    }
    Ok(c)
}

/// Opens the session of `role`.
pub fn open(role: &Role<'_>) -> anyhow::Result<Session> {
    let c = config(role)?;
    zenoh::open(c).wait().map_err(|e| {
        anyhow::anyhow!(
            "Zenoh session ({}): {e}",
            match role {
                Role::Bridge(b) => format!("bridge listening on {:?}", b.listen),
                Role::Desk { connect, .. } => format!("connecting to {connect:?}"),
                Role::Router { listen } => format!("router on {listen:?}"),
            }
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_endpoint_is_named_before_anything_opens() {
        let b = BridgeSection {
            listen: vec!["udp/1.2.3.4:5".into()],
            ..BridgeSection::default()
        };
        let e = config(&Role::Bridge(&b)).unwrap_err().to_string();
        assert!(e.contains("bridge.listen") && e.contains("udp"), "{e}");
        let e = config(&Role::Desk {
            connect: &["127.0.0.1:7447".into()],
            zenoh_config: None,
            wait: false,
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("--remote"), "{e}");
    }

    #[test]
    fn a_missing_zenoh_file_is_named() {
        let e = config(&Role::Desk {
            connect: &[],
            zenoh_config: Some("/nonexistent/zenoh.json5"),
            wait: false,
        })
        .unwrap_err();
        assert!(
            format!("{e:#}").contains("/nonexistent/zenoh.json5"),
            "{e:#}"
        );
    }
}
