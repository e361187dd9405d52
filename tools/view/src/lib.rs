//! The operator's live view of a running system, in a browser, and the run's recording: both
//! inside the supervisor process (`servo up`, `servo demo --view`, `servo soak --view`), both
//! fed by one thread that reads iceoryx2 ([`tap`]); the control process and its real-time
//! thread are untouched.
//!
//! - [`tap`]: the reading thread and the [`tap::Sink`]s it feeds.
//! - [`page_sink`]: the page's sink: frames with their overlay, the state ten times a second.
//! - [`frame`], [`state`]: what a frame and a state message hold.
//! - [`hub`]: what the tap thread and the server share.
//! - [`server`]: HTTP and WebSocket (axum), the buttons through the command channel.
//! - [`access`]: loopback by default, the token off loopback and for every button.
//! - [`record`], [`foxglove`]: `--record FILE.mcap`, for Foxglove or Lichtblick;
//!   [`summary`]: `servo report FILE.mcap`.
//!
//! A failed bind is a warning: the run goes on without its page.

pub mod access;
pub mod foxglove;
pub mod frame;
pub mod hub;
pub mod page_sink;
pub mod record;
pub mod server;
pub mod state;
pub mod summary;
pub mod tap;

use std::{
    net::SocketAddr,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
};

use anyhow::Context;
use servo_config::SystemConfig;
use servo_models::CameraModel;
use servo_scenario::Scenario;
use servo_supervisor::LiveStatus;

use crate::{
    access::Access,
    hub::Hub,
    page_sink::{PageSetup, PageSink},
    server::Server,
    state::Limits,
};

/// Frames sent to the pages per second.
pub const PAGE_FRAMES_PER_S: f64 = 15.0;

/// The live view (and recording) of one run, stopped by [`Running::stop`].
#[derive(Debug)]
pub struct Running {
    live: Arc<LiveStatus>,
    stop: Arc<AtomicBool>,
    tap: Option<JoinHandle<()>>,
    server: Option<Server>,
    /// Where the page is served, when it is.
    pub addr: Option<SocketAddr>,
    /// The page's URL with its token.
    pub url: Option<String>,
}

/// How the page's camera model is made: the file, or the inline intrinsics.
fn camera_of(cfg: &SystemConfig) -> anyhow::Result<CameraModel> {
    let cam = match &cfg.camera.intrinsics_file {
        Some(p) => CameraModel::read_yaml(std::path::Path::new(p))?,
        None => CameraModel::from_spec(&cfg.camera.intrinsics)?,
    };
    Ok(if cfg.camera.field_only {
        cam.field_only()
    } else {
        cam
    })
}

/// Binds the page's address; a failure is printed as a warning and gives `None`.
fn bind(addr: SocketAddr) -> Option<std::net::TcpListener> {
    match std::net::TcpListener::bind(addr) {
        Ok(l) => Some(l),
        Err(e) => {
            eprintln!(
                "servo: warning: no live view: cannot listen on {addr}: {e} (the run goes on without it; `--view 127.0.0.1:0` takes a free port)"
            );
            None
        }
    }
}

/// Starts what the run shows and records: the page on `view` (when given and it binds) and
/// the `sinks` given (the recorder). Returns the handle whose [`LiveStatus`] the run writes.
pub fn start(
    cfg: &SystemConfig,
    view: Option<SocketAddr>,
    mut sinks: Vec<Box<dyn tap::Sink>>,
) -> anyhow::Result<Running> {
    let live = Arc::new(LiveStatus::new());
    let stop = Arc::new(AtomicBool::new(false));
    let prefix = cfg.system.service_prefix.clone();
    let mut server = None;
    let (mut addr, mut url) = (None, None);
    if let Some(listener) = view.and_then(bind) {
        let bound = listener.local_addr().context("the live view's address")?;
        let access = Access::new(bound, &cfg.view.token);
        let hub = Hub::new();
        let s = &cfg.safety;
        let setup = PageSetup {
            camera: camera_of(cfg)?,
            axis_m: cfg.target.spacing_m * 2.0,
            limits: Limits {
                step_mm: s.max_step_mm,
                step_deg: s.max_step_deg,
                total_mm: s.max_total_mm,
                total_deg: s.max_total_deg,
            },
            scenario: Scenario::new(&cfg.scenario, &cfg.control.desired),
            system: cfg.system.name.clone(),
            frames_per_s: PAGE_FRAMES_PER_S,
            downscale: if cfg.camera.intrinsics.width > 400 {
                2
            } else {
                1
            },
            jpeg_quality: 75,
        };
        sinks.push(Box::new(PageSink::new(hub.clone(), live.clone(), setup)));
        let u = access.url(bound);
        let where_ = if access.loopback() {
            "loopback: viewing is open to this machine, the buttons need the token"
        } else if bound.ip().is_unspecified() {
            "every address of this host, NOT loopback only: every request needs the token"
        } else {
            "NOT loopback: every request needs the token"
        };
        eprintln!(
            "servo: live view on {u} ({where_}; the token was {})",
            if access.generated {
                "generated for this run"
            } else {
                "view.token"
            }
        );
        server = Some(Server::start(listener, hub, access, prefix.clone())?);
        addr = Some(bound);
        url = Some(u);
    }
    let tap = if sinks.is_empty() {
        None
    } else {
        Some(tap::spawn(prefix, sinks, stop.clone())?)
    };
    Ok(Running {
        live,
        stop,
        tap,
        server,
        addr,
        url,
    })
}

impl Running {
    /// What the run writes its status into.
    pub fn live(&self) -> Arc<LiveStatus> {
        self.live.clone()
    }

    /// Stops the page and the tap (the recorder finishes its file).
    pub fn stop(mut self) {
        if let Some(s) = self.server.take() {
            s.stop();
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.tap.take() {
            let _ = t.join();
        }
    }
}
