//! The desk's live page of several cells (`servo view --remote ENDPOINT`): one Zenoh session to
//! the cells' bridges (or their router), what each publishes gathered into one view, and a
//! page that shows every cell side by side, each named by its `system.name` and
//! `system.service_prefix`: up or down, armed, its tick, tracking error and its last seconds,
//! telemetry rate and age, missed replies, processes and restarts, link counters, and its
//! frames when its bridge forwards them.
//!
//! - [`cells`]: what is known of each cell, and the page's snapshot of it.
//! - [`watch`]: Zenoh into [`cells::Cells`] (subscriptions, and a thread asking for status).
//! - [`server`]: HTTP (axum), with the live page's access rules.
//!
//! Nothing here runs on a cell: the desk is a Zenoh peer like `servo status --remote`, and a
//! cell that goes away stays on the page, marked down, until it is back.

pub mod cells;
pub mod server;
pub mod watch;

use std::{
    net::SocketAddr,
    sync::{Arc, Mutex},
};

use anyhow::Context;
use servo_remote::Desk;
use servo_view::{access::Access, server::Server};

/// What the desk watches and where it serves its page.
#[derive(Debug, Clone)]
pub struct DeskSetup {
    /// Bridges or routers (`tcp/HOST:PORT`, `tls/HOST:PORT`).
    pub endpoints: Vec<String>,
    /// A Zenoh configuration file to start from (TLS certificates, credentials).
    pub zenoh_config: Option<String>,
    /// Where the page is served.
    pub listen: SocketAddr,
    /// The page's token (empty: one is generated and printed).
    pub token: String,
    /// Only these cells (key name, `system.name` or prefix); every cell when empty.
    pub only: Vec<String>,
}

/// The running desk; [`Running::stop`] ends it.
#[derive(Debug)]
pub struct Running {
    server: Server,
    _watch: watch::Watch,
    /// Where the page is served.
    pub addr: SocketAddr,
    /// The page's URL with its token.
    pub url: String,
    /// The page is open to this machine only.
    pub loopback: bool,
}

/// Connects, starts watching and serves the page.
pub fn start(setup: &DeskSetup) -> anyhow::Result<Running> {
    let listener = std::net::TcpListener::bind(setup.listen)
        .with_context(|| format!("the desk's page cannot listen on {}", setup.listen))?;
    let addr = listener.local_addr().context("the page's address")?;
    let access = Access::new(addr, &setup.token);
    let desk = Arc::new(Desk::watch(
        &setup.endpoints,
        setup.zenoh_config.as_deref(),
    )?);
    let cells = Arc::new(Mutex::new(cells::Cells::new(setup.only.clone())));
    let watch = watch::start(desk.clone(), cells.clone())?;
    let url = access.url(addr);
    let loopback = access.loopback();
    let server = server::start(listener, cells, desk, &setup.endpoints, access)?;
    Ok(Running {
        server,
        _watch: watch,
        addr,
        url,
        loopback,
    })
}

impl Running {
    /// Stops the page, then the subscriptions.
    pub fn stop(self) {
        self.server.stop();
    }
}
