//! The control process's real-time thread (`control-rt`), from its start to the end of ALTER:
//! the real-time setup (memory locked, pinned, SCHED_FIFO, from `processes.control`), then the
//! link opened (the VAL II's port with [`crate::valii_link`], or RSI's / EGM's UDP socket), the
//! arm's start pose, one [`StartReport`] to the main thread, and [`RtLoop::run`] until ALTER
//! ends or the process is stopped. What the run leaves is an [`RtEnd`].
//!
//! Before the loop this thread may allocate and wait (opening the link, `WHERE`, RSI's and EGM's
//! first request); once [`RtLoop::run`] has started it allocates nothing, takes no lock shared
//! with another thread and blocks on nothing but its link (see [`crate::rt_loop`]).

use std::{
    sync::{Arc, atomic::AtomicBool, mpsc},
    time::Duration,
};

use servo_config::{SystemConfig, link::Robot};
use servo_geometry::Transform;
use servo_link::driver::HostDriver;
use servo_messages::{ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1};
use servo_report::{AlterEnd, HostLinkCounters};
use servo_rt::{RtError, RtReport, monotonic_ns};

use crate::{
    ControlCore,
    arm_guard::ArmMargins,
    arm_pose::DriftStats,
    arming::ArmRequest,
    egm_link::EgmLink,
    rsi_link::RsiLink,
    rt_loop::{AlterLink, RtCounters, RtLoop, RtMetrics, RtParts},
    valii_link::{ValiiLink, read_start_pose},
};

/// Where the loop's start pose comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StartPose {
    /// Known before the thread starts (a simulator's `robot_state`, or assumed), with its time.
    Known { w_h_g0: Transform, at_ns: u64 },
    /// Read from the VAL II with `WHERE` once the link is up, then ALTER started by the terminal
    /// command (`link.profile.start = "terminal-command"`).
    FromWhere,
    /// RSI's `RIst` / EGM's feedBack in the controller's first request.
    FirstRequest,
}

/// Why the real-time thread did not start the loop.
#[derive(Debug, thiserror::Error)]
pub enum RtStartError {
    /// A real-time step was refused and `processes.control.on_refused = "stop"`, or a step is
    /// impossible (a bad priority).
    #[error("real-time setup refused and processes.control.on_refused = \"stop\": {0}")]
    Setup(#[from] RtError),
    /// The VAL II's serial port (or the simulator's pseudo-terminal) could not be opened.
    #[error("opening the ALTER link on {port}: {reason}")]
    OpenLink { port: String, reason: String },
    /// No start pose: `WHERE` unanswered or the VAL TOOL not the configured one.
    #[error("{0}")]
    StartPose(String),
    /// RSI's or EGM's socket could not be bound, or no first request came.
    #[error("{0}")]
    Udp(String),
}

/// What the thread tells the main thread once, before the loop runs: what took effect of the
/// real-time setup, or why it will not run.
pub type StartReport = Result<RtReport, RtStartError>;

/// What the run leaves for `control-summary.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct RtEnd {
    /// How ALTER ended.
    pub alter: AlterEnd,
    /// The host link's counters.
    pub link: HostLinkCounters,
    /// The arm guard's smallest margins, when it ran.
    pub margins: Option<ArmMargins>,
    /// What the readings of the arm's pose found.
    pub drift: DriftStats,
    /// `WHERE`s asked and never answered.
    pub unanswered: u64,
}

/// Everything the thread is handed, made by the main thread before it starts.
#[allow(missing_debug_implementations)]
pub struct RtThreadParts {
    pub cfg: SystemConfig,
    /// The VAL II's port (ignored for RSI and EGM).
    pub port: String,
    pub start: StartPose,
    /// The line's bytes into a capture (`link.dump`), VAL II only.
    pub tap: Option<servo_link::capture::Tap>,
    pub core: ControlCore,
    pub poses: triple_buffer::Output<PoseSampleV1>,
    pub telemetry: rtrb::Producer<ControlTelemetryV1>,
    pub latency: servo_latency::SampleSink,
    pub metrics: RtMetrics,
    pub counters: Arc<RtCounters>,
    pub stop: Arc<AtomicBool>,
    pub arm_request: Arc<ArmRequest>,
    pub epoch_ns: u64,
    pub arm_readings: rtrb::Producer<ArmReadingV1>,
    pub link_counters: rtrb::Producer<LinkCountersV1>,
}

/// The thread's body: set up, open, report once on `started`, run. `None` when the loop did not
/// run (the reason went on `started`).
pub fn run(p: RtThreadParts, started: mpsc::Sender<StartReport>) -> Option<RtEnd> {
    let report = match p.cfg.processes.control.rt_setup().apply() {
        Ok(r) => r,
        // `apply` fails on a refusal only when `on_refused = "stop"`.
        Err(e) => {
            let _ = started.send(Err(e.into()));
            return None;
        }
    };
    let fail = |started: mpsc::Sender<StartReport>, e: RtStartError| {
        let _ = started.send(Err(e));
        None
    };
    let udp = |e: anyhow::Error| RtStartError::Udp(format!("{e:#}"));
    match p.cfg.link.robot {
        Robot::Valii => run_valii(p, report, started),
        Robot::AbbEgm => {
            let mut link = match EgmLink::bind(&p.cfg.link.egm) {
                Ok(l) => l,
                Err(e) => return fail(started, udp(e)),
            };
            announce(Robot::AbbEgm.protocol(), link.local_addr());
            match link.start(monotonic_ns() + 30_000_000_000) {
                Ok(pose) => {
                    let _ = started.send(Ok(report));
                    Some(run_loop(p, link, pose, EgmLink::summary_counters))
                }
                Err(e) => fail(started, udp(e)),
            }
        }
        Robot::KukaRsi => {
            let mut link = match RsiLink::bind(&p.cfg.link.rsi) {
                Ok(l) => l,
                Err(e) => return fail(started, udp(e)),
            };
            announce(Robot::KukaRsi.protocol(), link.local_addr());
            match link.start(monotonic_ns() + 30_000_000_000) {
                Ok(pose) => {
                    let _ = started.send(Ok(report));
                    Some(run_loop(p, link, pose, RsiLink::summary_counters))
                }
                Err(e) => fail(started, udp(e)),
            }
        }
    }
}

/// The VAL II: open the port only once memory is locked and the thread is real-time (ALTER
/// starts as soon as the link is up, and the first request must find us ready), read the start
/// pose with `WHERE` when the profile asks, then run.
fn run_valii(
    mut p: RtThreadParts,
    report: RtReport,
    started: mpsc::Sender<StartReport>,
) -> Option<RtEnd> {
    let mut driver = match HostDriver::open(&p.port, &p.cfg.link.profile) {
        Ok(d) => d,
        Err(e) => {
            let _ = started.send(Err(RtStartError::OpenLink {
                port: p.port.clone(),
                reason: e.to_string(),
            }));
            return None;
        }
    };
    if let Some(t) = p.tap.take() {
        driver.set_tap(t);
    }
    let from_where = p.start == StartPose::FromWhere;
    let (w_h_g0, at_ns) = match p.start {
        StartPose::Known { w_h_g0, at_ns } => (w_h_g0, at_ns),
        StartPose::FromWhere => {
            match read_start_pose(&mut driver, &p.cfg.link.profile, Duration::from_secs(10)) {
                Ok(pose) => pose,
                Err(e) => {
                    let _ = started.send(Err(RtStartError::StartPose(format!("{e:#}"))));
                    return None;
                }
            }
        }
        StartPose::FirstRequest => (Transform::identity(), 0),
    };
    let _ = started.send(Ok(report));
    let link = ValiiLink::new(driver, &p.cfg, &w_h_g0);
    let cfg = p.cfg.clone();
    let mut lp = RtLoop::new(&cfg, parts(p, link, (w_h_g0, at_ns)));
    if from_where && !lp.link_mut().send_alter_command() {
        eprintln!("servo-control: the ALTER command could not be sent");
    }
    let alter = lp.run(monotonic_ns);
    Some(end(&lp, alter, lp.link().host_counters()))
}

/// The loop on a started UDP link, from the start pose `(w_h_g0, at_ns)`.
fn run_loop<L: AlterLink>(
    p: RtThreadParts,
    link: L,
    start: (Transform, u64),
    counters: fn(&L) -> HostLinkCounters,
) -> RtEnd {
    let cfg = p.cfg.clone();
    let mut lp = RtLoop::new(&cfg, parts(p, link, start));
    let alter = lp.run(monotonic_ns);
    end(&lp, alter, counters(lp.link()))
}

fn parts<L: AlterLink>(p: RtThreadParts, link: L, (w_h_g0, at_ns): (Transform, u64)) -> RtParts<L> {
    RtParts {
        link,
        core: p.core,
        poses: p.poses,
        telemetry: p.telemetry,
        latency: p.latency,
        metrics: p.metrics,
        counters: p.counters,
        stop: p.stop,
        w_h_g0,
        arm_request: p.arm_request,
        epoch_ns: p.epoch_ns,
        arm_readings: p.arm_readings,
        link_counters: p.link_counters,
        start_pose_ns: at_ns,
    }
}

fn end<L: AlterLink>(lp: &RtLoop<L>, alter: AlterEnd, link: HostLinkCounters) -> RtEnd {
    RtEnd {
        alter,
        link,
        margins: lp.arm_margins(),
        drift: lp.drift(),
        unanswered: lp.unanswered(),
    }
}

/// Tells the supervisor where the host listens: the first line on stdout, `rsi udp ADDR:PORT`
/// or `egm udp ADDR:PORT`, for it to tell its simulator.
fn announce(what: &str, addr: std::io::Result<std::net::SocketAddr>) {
    match addr {
        Ok(a) => {
            use std::io::Write;
            let mut out = std::io::stdout();
            let _ = writeln!(out, "{what} udp {a}");
            let _ = out.flush();
            eprintln!("servo-control: {what} host listening on udp {a}");
        }
        Err(e) => eprintln!("servo-control: {what} host: no local address ({e})"),
    }
}
