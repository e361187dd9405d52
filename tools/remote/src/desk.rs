//! The desk side: a session connected to one or more cells' bridges (or to a router), and what
//! a desk asks of them: which cells are up, a cell's info and status, its streams, its
//! commands. Every question has a deadline; a session just opened may not know of a cell yet,
//! so a question with no answer is asked again until then.

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::de::DeserializeOwned;
use servo_supervisor::status::SystemStatus;
use zenoh::{Session, Wait, handlers::FifoChannelHandler, pubsub::Subscriber, sample::Sample};

use crate::{
    keys,
    records::{CellInfo, CommandAnswer, Sent},
    session::{self, Role},
};

/// One question's own wait before it is asked again.
const ASK_EVERY: Duration = Duration::from_millis(400);

/// A question the cell's bridge answered with a refusal (a command on a read-only cell, a
/// status the supervisor could not give): an answer, not a lost connection.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    pub key: String,
    pub why: String,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.why)
    }
}

impl std::error::Error for Refused {}

/// A desk's session.
pub struct Desk {
    session: Session,
    endpoints: Vec<String>,
}

impl std::fmt::Debug for Desk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Desk")
            .field("endpoints", &self.endpoints)
            .finish()
    }
}

/// A subscription to one stream of one cell.
pub type Stream = Subscriber<FifoChannelHandler<Sample>>;

impl Desk {
    /// Connects to `endpoints` (`tcp/HOST:PORT` of a bridge or a router); one that does not
    /// answer fails the connection.
    pub fn connect(endpoints: &[String], zenoh_config: Option<&str>) -> anyhow::Result<Self> {
        Self::open(endpoints, zenoh_config, false)
    }

    /// As [`Desk::connect`], but endpoints that do not answer yet are retried in the
    /// background (a desk that runs for hours: `servo view`).
    pub fn watch(endpoints: &[String], zenoh_config: Option<&str>) -> anyhow::Result<Self> {
        Self::open(endpoints, zenoh_config, true)
    }

    fn open(endpoints: &[String], zenoh_config: Option<&str>, wait: bool) -> anyhow::Result<Self> {
        let session = session::open(&Role::Desk {
            connect: endpoints,
            zenoh_config,
            wait,
        })?;
        Ok(Self {
            session,
            endpoints: endpoints.to_vec(),
        })
    }

    /// The session (for what this type does not wrap).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The cells whose bridge is up, sorted; waits up to `timeout` for the first one.
    pub fn cells(&self, timeout: Duration) -> anyhow::Result<Vec<String>> {
        let until = Instant::now() + timeout;
        loop {
            let replies = self
                .session
                .liveliness()
                .get(keys::every_alive())
                .timeout(ASK_EVERY)
                .wait()
                .map_err(|e| anyhow::anyhow!("listing the cells: {e}"))?;
            let mut cells: Vec<String> = Vec::new();
            while let Ok(r) = replies.recv() {
                if let Ok(s) = r.result()
                    && let Some(c) = keys::cell_of(s.key_expr().as_str())
                    && !cells.iter().any(|x| x == c)
                {
                    cells.push(c.to_string());
                }
            }
            if !cells.is_empty() || Instant::now() >= until {
                cells.sort();
                return Ok(cells);
            }
        }
    }

    /// The one cell up, or the one named `wanted` (its key name, `system.name` or prefix).
    pub fn pick_cell(&self, wanted: Option<&str>, timeout: Duration) -> anyhow::Result<String> {
        let cells = self.cells(timeout)?;
        match wanted {
            None => match cells.as_slice() {
                [one] => Ok(one.clone()),
                [] => bail!(
                    "no cell answers at {:?} within {:.0} s (is its bridge enabled and running?)",
                    self.endpoints,
                    timeout.as_secs_f64()
                ),
                many => bail!(
                    "several cells are up ({}): name one with --cell",
                    many.join(", ")
                ),
            },
            Some(w) => {
                if cells.iter().any(|c| c == w) {
                    return Ok(w.to_string());
                }
                for c in &cells {
                    if let Ok(i) = self.info(c, timeout)
                        && (i.name == w || i.service_prefix == w)
                    {
                        return Ok(c.clone());
                    }
                }
                bail!(
                    "no cell {w:?} at {:?}; up: {}",
                    self.endpoints,
                    if cells.is_empty() {
                        "none".to_string()
                    } else {
                        cells.join(", ")
                    }
                )
            }
        }
    }

    /// Asks `key` until an answer comes or `timeout` passes; the answer as JSON.
    fn ask<T: DeserializeOwned>(&self, key: &str, timeout: Duration) -> anyhow::Result<T> {
        let until = Instant::now() + timeout;
        loop {
            let replies = self
                .session
                .get(key)
                .timeout(ASK_EVERY)
                .wait()
                .map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
            // The first answer is the one: a cell has one bridge.
            if let Ok(r) = replies.recv() {
                match r.into_result() {
                    Ok(s) => {
                        return serde_json::from_slice(&s.payload().to_bytes())
                            .with_context(|| format!("{key}: an answer this version cannot read"));
                    }
                    Err(e) => {
                        return Err(Refused {
                            key: key.to_string(),
                            why: e
                                .payload()
                                .try_to_string()
                                .map(|s| s.to_string())
                                .unwrap_or_else(|_| "refused".into()),
                        }
                        .into());
                    }
                }
            }
            if Instant::now() >= until {
                bail!("{key}: no answer within {:.1} s", timeout.as_secs_f64());
            }
        }
    }

    /// What the cell's bridge says of the cell.
    pub fn info(&self, cell: &str, timeout: Duration) -> anyhow::Result<CellInfo> {
        self.ask(&keys::of(cell, "info"), timeout)
    }

    /// The cell's status, as `servo status` shows a local one.
    pub fn status(&self, cell: &str, timeout: Duration) -> anyhow::Result<SystemStatus> {
        self.ask(&keys::of(cell, "status"), timeout)
    }

    /// Sends command `kind` (one of [`keys::COMMANDS`]) to the cell.
    pub fn command(
        &self,
        cell: &str,
        kind: &str,
        timeout: Duration,
    ) -> anyhow::Result<CommandAnswer> {
        if !keys::COMMANDS.contains(&kind) {
            bail!("no command {kind:?}: one of {}", keys::COMMANDS.join(", "));
        }
        self.ask(&keys::command(cell, kind), timeout)
    }

    /// Subscribes to stream `leaf` (one of [`keys::STREAMS`]) of `cell`.
    pub fn subscribe(&self, cell: &str, leaf: &str) -> anyhow::Result<Stream> {
        let key = keys::of(cell, leaf);
        self.session
            .declare_subscriber(&key)
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))
    }
}

/// The next record of `stream` within `timeout`, decoded (`None` when none came).
pub fn next<T: DeserializeOwned>(
    stream: &Stream,
    timeout: Duration,
) -> anyhow::Result<Option<Sent<T>>> {
    match stream.recv_timeout(timeout) {
        Ok(Some(s)) => Sent::from_json(s.key_expr().as_str(), &s.payload().to_bytes()).map(Some),
        Ok(None) => Ok(None),
        Err(e) => bail!("{}: {e}", stream.key_expr()),
    }
}
