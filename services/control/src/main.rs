//! `servo-control`: the isolated real-time control process. It owns the 28 ms ALTER cadence.
//!
//! Threads:
//! - `control-rt` (SCHED_FIFO, pinned to the control core, memory locked): [`RtLoop`], the only
//!   thread that touches the serial line. No allocation, lock or blocking call but its link read.
//! - `control-ipc`: iceoryx2. Waits on the pose event, drains the subscriber and writes the newest
//!   sample into the wait-free triple buffer the RT thread reads; publishes the RT thread's
//!   telemetry records and writes `telemetry.csv`.
//! - the latency logger (servo-latency): drains the RT thread's samples into preallocated
//!   histograms and writes one HdrHistogram interval log per metric.
//! - main: start-up, signals (SIGTERM, SIGINT end ALTER and flush everything), and at the end
//!   `control-summary.json`.

use std::{
    path::PathBuf,
    process::ExitCode,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
        mpsc,
    },
    thread,
    time::{Duration, Instant},
};

use anyhow::{Context, bail};
use clap::Parser;
use servo_config::{SystemConfig, control::Arming, link::AlterStart};
use servo_control::{
    ControlCore, WorldCorrection,
    alter_wire::{AlterWire, StepBounds},
    arming::ArmRequest,
    egm_link::EgmLink,
    rsi_link::RsiLink,
    rt_loop::{AlterLink, ArmAnswer, LinkInput, RtCounters, RtLoop, RtMetrics, RtParts},
};
use servo_geometry::Transform;
use servo_latency::{LatencyLogBuilder, MetricSpec};
use servo_link::{Event, alter::STATUS_PREV_MISSED, driver::HostDriver};
use servo_messages::{ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1, ipc};
use servo_report::{AlterEnd, EndedBy, LatencyMetric};
use servo_rt::monotonic_ns;

#[derive(Debug, Parser)]
#[command(
    name = "servo-control",
    about = "The real-time control process: owns the ALTER link."
)]
struct Args {
    /// System configuration (the embedded default when absent).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Serial port of the VAL II (overrides `link.port`).
    #[arg(long)]
    port: Option<String>,
    /// Folder for the histogram logs, telemetry and summary (overrides `logging.out_dir`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// How long to wait for the arm's pose on `<prefix>/robot_state` before starting, seconds.
    #[arg(long, default_value_t = 5.0)]
    robot_state_wait_s: f64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("servo-control: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The host driver, seen by the RT loop.
struct DriverLink {
    driver: HostDriver,
    /// Terminal text received since the last WHERE was asked (fixed, made before the loop).
    term: Box<[u8]>,
    term_len: usize,
    where_answer: servo_config::link::WhereAnswer,
    /// The profile's frame and mode, and the controller's commanded set point.
    wire: AlterWire,
    /// The per-tick limits and the change limit (what is sent never rounds past them).
    bounds: StepBounds,
}

impl DriverLink {
    fn new(driver: HostDriver, cfg: &servo_config::SystemConfig, start: &Transform) -> Self {
        let (profile, s) = (&cfg.link.profile, &cfg.safety);
        let bounds = StepBounds {
            max_step_m: profile.max_step_mm.min(s.max_step_mm) * 1e-3,
            max_step_rad: profile.max_step_deg.min(s.max_step_deg).to_radians(),
            max_change_m: s.max_step_change_mm * 1e-3,
            max_change_rad: s.max_step_change_deg.to_radians(),
        };
        Self {
            driver,
            term: vec![0u8; 2048].into_boxed_slice(),
            term_len: 0,
            where_answer: profile.where_answer,
            wire: AlterWire::new(profile, start),
            bounds,
        }
    }

    /// Moves the driver's terminal text into `term`; when full, the older half goes. True when
    /// any came.
    fn drain_terminal(&mut self) -> bool {
        let mut any = false;
        loop {
            if self.term_len == self.term.len() {
                let half = self.term.len() / 2;
                self.term.copy_within(half.., 0);
                self.term_len -= half;
            }
            let n = self.driver.read_terminal(&mut self.term[self.term_len..]);
            if n == 0 {
                return any;
            }
            any = true;
            self.term_len += n;
        }
    }
}

impl AlterLink for DriverLink {
    fn poll(&mut self, deadline_ns: u64) -> LinkInput {
        match self.driver.poll(deadline_ns) {
            Ok(Event::Request {
                tick,
                status,
                received_ns,
                ..
            }) => LinkInput::Request {
                tick,
                received_ns,
                late: status & STATUS_PREV_MISSED != 0,
            },
            Ok(Event::AlterEnded { code }) => LinkInput::AlterEnded { code },
            Ok(Event::LinkRestarted) => LinkInput::LinkLost,
            Ok(Event::Idle) => LinkInput::Idle,
            Ok(_) => LinkInput::Other,
            Err(_) => LinkInput::LinkLost,
        }
    }

    fn reply(&mut self, tick: u16, c: &WorldCorrection) -> Option<WorldCorrection> {
        let counts = self.wire.counts_within(c, &self.bounds)?;
        let q = self.driver.reply_counts(tick, &counts).ok()?;
        Some(self.wire.sent(&q.counts))
    }

    fn ask_arm_pose(&mut self) -> bool {
        self.term_len = 0;
        self.driver
            .send_terminal(servo_control::arm_pose::COMMAND)
            .is_ok()
    }

    fn arm_answer(&mut self) -> Option<ArmAnswer> {
        // Parsed only when text came: most ticks bring none.
        if !self.drain_terminal() {
            return None;
        }
        let r = servo_link::where_answer::parse(&self.term[..self.term_len], self.where_answer)?;
        self.term_len = 0;
        Some(ArmAnswer::Where(r))
    }

    fn last_missed(&mut self) {
        self.wire.last_missed();
    }

    fn counters(&self) -> LinkCountersV1 {
        host_link_counters(&self.driver.counters()).live(0)
    }

    fn end_alter(&mut self) {
        let _ = self.driver.end_alter();
        // Give the line the time to carry ALT_OFF out before the port closes.
        let until = monotonic_ns() + 100_000_000;
        while monotonic_ns() < until {
            if self.driver.poll(until).is_err() {
                break;
            }
        }
    }
}

/// With `link.profile.start = "terminal-command"`: waits for the link, asks `WHERE` on the
/// terminal channel and turns the joint angles of the answer into the gripper's pose with the
/// PUMA 560's forward kinematics. Before ALTER starts, so it may allocate and wait.
fn read_start_pose(
    driver: &mut HostDriver,
    profile: &servo_config::link::AlterProfile,
    within: Duration,
) -> anyhow::Result<(Transform, u64)> {
    let until = monotonic_ns() + within.as_nanos() as u64;
    let mut asked = false;
    let mut asked_ns = 0;
    let mut text: Vec<u8> = Vec::with_capacity(1024);
    let mut chunk = [0u8; 256];
    while monotonic_ns() < until {
        let event = driver
            .poll((monotonic_ns() + 20_000_000).min(until))
            .map_err(|e| anyhow::anyhow!("the link, waiting for the answer to WHERE: {e}"))?;
        let up =
            matches!(event, Event::LinkUp) || driver.state().link == servo_link::LinkState::Running;
        if up && !asked {
            driver
                .send_terminal(b"WHERE\r")
                .map_err(|e| anyhow::anyhow!("sending WHERE: {e}"))?;
            asked = true;
            asked_ns = monotonic_ns();
        }
        loop {
            let n = driver.read_terminal(&mut chunk);
            if n == 0 {
                break;
            }
            text.extend_from_slice(&chunk[..n]);
        }
        if let Some(r) = servo_link::where_answer::parse(&text, profile.where_answer) {
            let q = r.joints_deg.map(f64::to_radians);
            let tool = servo_geometry::transform_deg(
                profile.tool.translation_m,
                profile.tool.rotation_deg,
            );
            let pose = servo_kinematics::fk(&q) * tool;
            if !servo_control::arm_pose::location_matches(&r.location, &pose) {
                let p = pose.translation.vector * 1e3;
                bail!(
                    "the VAL TOOL in force is not link.profile.tool ({:?}): WHERE printed X Y Z = {:.1} {:.1} {:.1} mm, but the forward kinematics of its joints {:?} degrees times that TOOL give {:.1} {:.1} {:.1} mm. Set link.profile.tool to the TOOL the VAL program uses (and control.hand_eye to that frame), ALTER not started",
                    profile.tool,
                    r.location[0],
                    r.location[1],
                    r.location[2],
                    r.joints_deg,
                    p.x,
                    p.y,
                    p.z
                );
            }
            eprintln!(
                "servo-control: the arm's start pose from WHERE: joints {:?} degrees",
                r.joints_deg
            );
            return Ok((pose, asked_ns));
        }
    }
    bail!(
        "no answer to WHERE within {:.0} s ({}; received {:?}): the start pose is unknown, ALTER not started",
        within.as_secs_f64(),
        if asked {
            "asked"
        } else {
            "the link never came up"
        },
        String::from_utf8_lossy(&text)
    )
}

fn run(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = SystemConfig::load(args.config.as_deref())?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(&cfg.logging.out_dir));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let port = args.port.clone().unwrap_or_else(|| cfg.link.port.clone());
    let robot = cfg.link.robot;
    // RSI and EGM listen on `link.rsi.listen` / `link.egm.listen`: no serial port.
    let udp = robot != servo_config::link::Robot::Valii;
    if port == "sim" && !udp {
        bail!(
            "link.port is \"sim\": start the control process through `servo up` or `servo demo`, or pass --port PATH"
        );
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing signal handlers")?;
    }
    let prefix = cfg.system.service_prefix.clone();
    // No deep idle states while the loop runs (as cyclictest does); refused without root.
    let _cpu_latency = match servo_rt::CpuLatencyGuard::hold(0) {
        Ok(g) => Some(g),
        Err(e) => {
            eprintln!(
                "servo-control: notice: cannot hold /dev/cpu_dma_latency at 0 ({e}); idle states stay enabled"
            );
            None
        }
    };
    // The backend's tick: the VAL II's 28 ms, or RSI's or EGM's cycle.
    let tick_s = cfg.tick_ms() * 1e-3;
    let core = ControlCore::new(&cfg.control, tick_s).context("building the controller")?;

    // Latency histograms, one interval log per metric.
    let mut lb = LatencyLogBuilder::new()
        .write_to(&out_dir)
        .interval(Duration::from_secs_f64(cfg.logging.hlog_interval_s))
        .ring_capacity(1 << 16)
        .rotate(cfg.logging.rotate.policy())
        .comment(format!(
            "servo-control {} on {}",
            env!("CARGO_PKG_VERSION"),
            cfg.system.name
        ));
    let metrics = RtMetrics {
        reply: lb.metric(MetricSpec::latency_ns(LatencyMetric::Reply.name()))?,
        tick_jitter: lb.metric(MetricSpec::latency_ns(LatencyMetric::TickJitter.name()))?,
        pose_age: lb.metric(MetricSpec::latency_ns(LatencyMetric::PoseAge.name()))?,
        vision: lb.metric(MetricSpec::latency_ns(LatencyMetric::Vision.name()))?,
        frame_transport: lb.metric(MetricSpec::latency_ns(LatencyMetric::FrameTransport.name()))?,
    };
    let sink = lb.sink();
    let logger = lb.build()?.spawn()?;

    // The wait-free paths into and out of the RT thread.
    let (pose_in, pose_out) = triple_buffer::triple_buffer(&PoseSampleV1::default());
    let (tele_tx, tele_rx) = rtrb::RingBuffer::<ControlTelemetryV1>::new(4096);
    let (arm_tx, arm_rx) = rtrb::RingBuffer::<ArmReadingV1>::new(64);
    let (link_tx, link_rx) = rtrb::RingBuffer::<LinkCountersV1>::new(8);
    let counters = Arc::new(RtCounters::default());

    // The IPC thread: it also gives the arm's start pose when valii-sim publishes it.
    let (start_tx, start_rx) = mpsc::channel::<Option<(Transform, u64)>>();
    let ipc_stop = Arc::new(AtomicBool::new(false));
    // The line's bytes into a capture, when `link.dump` asks for one: the RT thread records
    // through a wait-free ring, the IPC thread writes the file.
    let dump_path = cfg.link.dump.as_ref().map(|d| {
        let p = PathBuf::from(d);
        if p.is_relative() { out_dir.join(p) } else { p }
    });
    let (tap, tap_rx) = match &dump_path {
        Some(_) => {
            let (t, r) = servo_link::capture::tap(1 << 16);
            (Some(t), Some(r))
        }
        None => (None, None),
    };
    let capture = dump_path.zip(tap_rx);
    // Control starts disarmed unless its configuration arms it as ALTER starts.
    let arm_request = Arc::new(ArmRequest::new(cfg.control.arming == Arming::Automatic));
    let rt_arm = Arc::clone(&arm_request);
    let ipc = {
        let prefix = prefix.clone();
        let arm_request = Arc::clone(&arm_request);
        let ipc_stop = Arc::clone(&ipc_stop);
        let csv_path = cfg
            .logging
            .telemetry_csv
            .then(|| (out_dir.join("telemetry.csv"), cfg.logging.rotate.policy()));
        let wait = Duration::from_secs_f64(args.robot_state_wait_s);
        thread::Builder::new()
            .name("control-ipc".into())
            .spawn(move || {
                ipc_thread(
                    IpcParts {
                        prefix,
                        pose_in,
                        tele_rx,
                        arm_rx,
                        link_rx,
                        csv_path,
                        start_tx,
                        robot_wait: wait,
                        arm_request,
                        capture,
                    },
                    &ipc_stop,
                )
            })
            .context("starting the IPC thread")?
    };
    let (w_h_g0, start_pose_ns) =
        match start_rx.recv_timeout(Duration::from_secs_f64(args.robot_state_wait_s + 5.0)) {
            Ok(Some((h, t))) => (Some(h), t),
            // The IPC thread ended before the start pose: it could not open its services or
            // create its publishers (a publisher already there: another control on them).
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(match ipc.join() {
                    Ok(Err(e)) => e.context("the IPC thread"),
                    _ => anyhow::anyhow!("the IPC thread ended before the start pose"),
                });
            }
            _ => (None, 0),
        };
    let from_where = !udp && cfg.link.profile.start == AlterStart::TerminalCommand;
    let start_known = w_h_g0.is_some() || from_where || udp;
    let w_h_g0 = match w_h_g0 {
        // RSI and EGM: the first request's RIst / feedBack is the start pose (read in the
        // real-time thread).
        _ if udp => Transform::identity(),
        Some(h) => h,
        // Read from the controller once the link is up (in the real-time thread, below).
        None if from_where => Transform::identity(),
        // On a real port nothing may rest on a guessed start pose.
        None if cfg.real_port() => bail!(
            "no arm pose on {prefix}/robot_state within {:.0} s: on a real VAL II the start pose must be read before ALTER; set link.profile.start = \"terminal-command\" so control reads it with WHERE. Refusing to start ALTER",
            args.robot_state_wait_s + 5.0
        ),
        None => {
            eprintln!(
                "servo-control: warning: no arm pose on {prefix}/robot_state; assuming the gripper axes are the world axes"
            );
            Transform::identity()
        }
    };

    let epoch_ns = servo_scenario::epoch_ns(monotonic_ns());

    // The RT thread.
    let rt_cfg = cfg.clone();
    let rt_counters = Arc::clone(&counters);
    let rt_stop = Arc::clone(&stop);
    let port = port.clone();
    let (report_tx, report_rx) = mpsc::channel();
    let rt = thread::Builder::new()
        .name("control-rt".into())
        .stack_size(1 << 20)
        .spawn(move || {
            let report = rt_cfg.processes.control.rt_setup().apply();
            // `apply` already fails on a refusal when `on_refused = "stop"`.
            if report.is_err() {
                let _ = report_tx.send((report, Ok(())));
                return None;
            }
            if udp {
                return run_udp(UdpStart {
                    cfg: &rt_cfg,
                    report,
                    report_tx,
                    core,
                    pose_out,
                    tele_tx,
                    sink,
                    metrics,
                    counters: rt_counters,
                    stop: rt_stop,
                    arm_request: rt_arm,
                    epoch_ns,
                    arm_tx,
                    link_tx,
                });
            }
            // Open the link only once memory is locked and the thread is real-time: ALTER starts
            // as soon as the link is up, and the first request must find us ready.
            let mut driver = match HostDriver::open(&port, &rt_cfg.link.profile) {
                Ok(d) => d,
                Err(e) => {
                    let _ = report_tx.send((
                        report,
                        Err(format!("opening the ALTER link on {port}: {e}")),
                    ));
                    return None;
                }
            };
            if let Some(t) = tap {
                driver.set_tap(t);
            }
            // The start pose from the controller itself, when the profile starts ALTER by a
            // terminal command: WHERE first, then ALTER.
            let mut w_h_g0 = w_h_g0;
            let mut start_pose_ns = start_pose_ns;
            if from_where {
                match read_start_pose(&mut driver, &rt_cfg.link.profile, Duration::from_secs(10)) {
                    Ok((h, t)) => (w_h_g0, start_pose_ns) = (h, t),
                    Err(e) => {
                        let _ = report_tx.send((report, Err(format!("{e:#}"))));
                        return None;
                    }
                }
            }
            let _ = report_tx.send((report, Ok(())));
            let parts = RtParts {
                link: DriverLink::new(driver, &rt_cfg, &w_h_g0),
                core,
                poses: pose_out,
                telemetry: tele_tx,
                latency: sink,
                metrics,
                counters: rt_counters,
                stop: rt_stop,
                w_h_g0,
                arm_request: rt_arm,
                epoch_ns,
                arm_readings: arm_tx,
                link_counters: link_tx,
                start_pose_ns,
            };
            let mut lp = RtLoop::new(&rt_cfg, parts);
            if from_where && lp.link_mut().driver.send_terminal(b"ALTER\r").is_err() {
                eprintln!("servo-control: the ALTER command could not be sent");
            }
            let code = lp.run(monotonic_ns);
            Some((
                code,
                host_link_counters(&lp.link().driver.counters()),
                lp.arm_margins(),
                lp.drift(),
                lp.unanswered(),
            ))
        })
        .context("starting the real-time thread")?;
    let report = report_rx
        .recv()
        .context("the real-time thread died at start")?;
    let (mlocked, fifo, cpu) = match &report.0 {
        Ok(r) => {
            eprintln!("servo-control: real-time: {}", r.summary());
            (r.mlocked, r.sched_fifo, r.cpu)
        }
        Err(e) => {
            eprintln!("servo-control: real-time setup failed: {e}");
            (false, false, None)
        }
    };
    let link_ok = report.1.is_ok();
    if let Err(e) = &report.1 {
        stop.store(true, Ordering::Relaxed);
        ipc_stop.store(true, Ordering::Relaxed);
        let _ = rt.join();
        let _ = ipc.join();
        bail!("{e}");
    }
    if udp {
        eprintln!(
            "servo-control: {} at {} ms, controller {:?}",
            match robot {
                servo_config::link::Robot::AbbEgm => "ABB EGM",
                _ => "KUKA RSI",
            },
            cfg.tick_ms(),
            cfg.control.controller
        );
    } else {
        eprintln!(
            "servo-control: link on {} at {} baud, controller {:?}",
            args.port.as_deref().unwrap_or(&cfg.link.port),
            cfg.link.profile.baud,
            cfg.control.controller
        );
    }

    let started = Instant::now();
    let end = rt
        .join()
        .map_err(|_| anyhow::anyhow!("the real-time thread panicked"))?;
    ipc_stop.store(true, Ordering::Relaxed);
    let _ = ipc.join();
    let summary = logger.finish()?;
    let code = match end {
        None if !link_ok => bail!("the ALTER link could not be opened"),
        None => bail!("real-time setup refused and processes.control.on_refused = \"stop\""),
        Some(c) => c,
    };
    let (code, link, margins, drift, unanswered) = code;
    let c = &counters;
    let get = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    let control_summary = servo_report::ControlSummary {
        alter_end_code: code.code(),
        alter_ended_by: if stop.load(Ordering::Relaxed) {
            EndedBy::Host
        } else if code == AlterEnd::Clean {
            EndedBy::Controller
        } else {
            EndedBy::Error
        },
        duration_s: started.elapsed().as_secs_f64(),
        requests: get(&c.requests),
        replies: get(&c.replies),
        reply_failures: get(&c.reply_failures),
        missed_replies: get(&c.missed_replies),
        poses_used: get(&c.poses_used),
        rejected_frames: get(&c.poses_rejected_frames),
        outliers: get(&c.outliers),
        clipped_ticks: get(&c.clipped),
        holding_ticks: get(&c.holding_ticks),
        coasting: servo_report::Coasting {
            ticks: get(&c.coasting_ticks),
            coasts: get(&c.coasts),
            longest_s: get(&c.longest_coast_us) as f64 * 1e-6,
        },
        telemetry_dropped: get(&c.telemetry_dropped),
        link_silent: get(&c.link_silent) != 0,
        max_step_mm: get(&c.max_step_um) as f64 * 1e-3,
        max_step_deg: (get(&c.max_step_urad) as f64 * 1e-6).to_degrees(),
        latency_samples_dropped: summary.dropped,
        latency_ns: summary
            .metrics
            .iter()
            .filter_map(|m| {
                let s = servo_report::LatencyStats {
                    count: m.count,
                    min: m.min,
                    mean: m.mean,
                    p50: m.p50,
                    p99: m.p99,
                    p999: m.p999,
                    max: m.max,
                    clamped: m.clamped,
                };
                Some((LatencyMetric::from_name(&m.name)?, s))
            })
            .collect(),
        safety: servo_report::SafetyCounters {
            armed_ticks: get(&c.armed_ticks),
            change_limited_ticks: get(&c.change_limited),
            holds: servo_report::Holds {
                workspace: get(&c.cut_workspace),
                orientation: get(&c.cut_orientation),
                joint_limit: get(&c.cut_joint_limit),
                singularity: get(&c.cut_singularity),
                pose_timeout: get(&c.holding_ticks),
                outlier: get(&c.outliers),
            },
            min_joint_margin_deg: margins.map(|m| m.min_joint_margin_deg),
            min_abs_theta5_deg: margins.map(|m| m.min_abs_theta5_deg),
        },
        arm_pose: servo_report::ArmPose {
            source: if from_where || drift.readings > 0 {
                servo_report::ArmPoseSource::Controller
            } else if start_known {
                servo_report::ArmPoseSource::Simulator
            } else {
                servo_report::ArmPoseSource::None
            },
            readings: u64::from(start_known) + drift.readings,
            drift_mm_max: (drift.readings > 0).then_some(drift.max_m * 1e3),
            drift_deg_max: (drift.readings > 0).then_some(drift.max_rad.to_degrees()),
            drift_mm_per_s_max: (drift.readings > 0).then_some(drift.max_rate_m_s * 1e3),
            unanswered,
            tool_mismatches: drift.tool_mismatches,
            period_s: cfg.link.where_period_s,
        },
        rt: servo_report::RtState {
            mlocked,
            sched_fifo: fifo,
            cpu,
        },
        link,
    };
    servo_report::write_json(&out_dir.join("control-summary.json"), &control_summary)
        .with_context(|| format!("writing {}", out_dir.join("control-summary.json").display()))?;
    eprintln!(
        "servo-control: ALTER ended ({code:?}); {} requests, {} replies, {} missed; summary in {}",
        get(&c.requests),
        get(&c.replies),
        get(&c.missed_replies),
        out_dir.join("control-summary.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The VAL II host driver's counters, as `control-summary.json` has them.
fn host_link_counters(link: &servo_link::DriverCounters) -> servo_report::HostLinkCounters {
    servo_report::HostLinkCounters {
        requests: link.requests,
        replies: link.replies,
        late_replies: link.late_replies,
        missed_reported: link.missed_reported,
        clipped_reported: link.clipped_reported,
        saturated: link.saturated,
        naks_sent: link.naks_sent,
        naks_received: link.naks_received,
        crc_errors: link.crc_errors,
        resyncs: link.resyncs,
        link_restarts: link.link_restarts,
        alter_ends: link.alter_ends,
        protocol_errors: link.protocol_errors,
        terminal_dropped: link.terminal_dropped,
        events_dropped: link.events_dropped,
        retransmits: link.link.retransmits,
        reps_sent: link.link.reps_sent,
        duplicates: link.link.duplicates,
        out_of_sequence: link.link.out_of_sequence,
        acks_sent: link.link.acks_sent,
        data_sent: link.link.data_sent,
        data_received: link.link.data_received,
    }
}

/// What the real-time thread hands the loop on a UDP link (RSI or EGM).
struct UdpStart<'a> {
    cfg: &'a SystemConfig,
    report: Result<servo_rt::RtReport, servo_rt::RtError>,
    report_tx: mpsc::Sender<(
        Result<servo_rt::RtReport, servo_rt::RtError>,
        Result<(), String>,
    )>,
    core: ControlCore,
    pose_out: triple_buffer::Output<PoseSampleV1>,
    tele_tx: rtrb::Producer<ControlTelemetryV1>,
    sink: servo_latency::SampleSink,
    metrics: RtMetrics,
    counters: Arc<RtCounters>,
    stop: Arc<AtomicBool>,
    arm_request: Arc<ArmRequest>,
    epoch_ns: u64,
    arm_tx: rtrb::Producer<ArmReadingV1>,
    link_tx: rtrb::Producer<LinkCountersV1>,
}

/// What the real-time thread returns.
type RtEnd = Option<(
    AlterEnd,
    servo_report::HostLinkCounters,
    Option<servo_control::arm_guard::ArmMargins>,
    servo_control::arm_pose::DriftStats,
    u64,
)>;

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

/// KUKA RSI or ABB EGM on the real-time thread: listen on `link.rsi.listen` /
/// `link.egm.listen` ([`announce`]), take the first request's pose (RSI's `RIst`, EGM's
/// feedBack) as the start pose, then run the loop until the controller stops or we are
/// stopped.
fn run_udp(s: UdpStart<'_>) -> RtEnd {
    let fail = |s: UdpStart<'_>, e: anyhow::Error| {
        let _ = s.report_tx.send((s.report, Err(format!("{e:#}"))));
        None
    };
    match s.cfg.link.robot {
        servo_config::link::Robot::AbbEgm => {
            let mut link = match EgmLink::bind(&s.cfg.link.egm) {
                Ok(l) => l,
                Err(e) => return fail(s, e),
            };
            announce("egm", link.local_addr());
            match link.start(monotonic_ns() + 30_000_000_000) {
                Ok(p) => run_on(s, link, p, EgmLink::summary_counters),
                Err(e) => fail(s, e),
            }
        }
        _ => {
            let mut link = match RsiLink::bind(&s.cfg.link.rsi) {
                Ok(l) => l,
                Err(e) => return fail(s, e),
            };
            announce("rsi", link.local_addr());
            match link.start(monotonic_ns() + 30_000_000_000) {
                Ok(p) => run_on(s, link, p, RsiLink::summary_counters),
                Err(e) => fail(s, e),
            }
        }
    }
}

/// The loop on a started UDP link, from the start pose `(w_h_g0, start_pose_ns)`.
fn run_on<L: servo_control::rt_loop::AlterLink>(
    s: UdpStart<'_>,
    link: L,
    (w_h_g0, start_pose_ns): (Transform, u64),
    counters: fn(&L) -> servo_report::HostLinkCounters,
) -> RtEnd {
    let _ = s.report_tx.send((s.report, Ok(())));
    let parts = RtParts {
        link,
        core: s.core,
        poses: s.pose_out,
        telemetry: s.tele_tx,
        latency: s.sink,
        metrics: s.metrics,
        counters: s.counters,
        stop: s.stop,
        w_h_g0,
        arm_request: s.arm_request,
        epoch_ns: s.epoch_ns,
        arm_readings: s.arm_tx,
        link_counters: s.link_tx,
        start_pose_ns,
    };
    let mut lp = RtLoop::new(s.cfg, parts);
    let code = lp.run(monotonic_ns);
    Some((
        code,
        counters(lp.link()),
        lp.arm_margins(),
        lp.drift(),
        lp.unanswered(),
    ))
}

/// What the IPC thread is handed.
struct IpcParts {
    prefix: String,
    pose_in: triple_buffer::Input<PoseSampleV1>,
    tele_rx: rtrb::Consumer<ControlTelemetryV1>,
    /// The controller's readings of the arm's pose, from the RT thread.
    arm_rx: rtrb::Consumer<ArmReadingV1>,
    /// The link's counters, from the RT thread.
    link_rx: rtrb::Consumer<LinkCountersV1>,
    /// `telemetry.csv` and its rotation, when written.
    csv_path: Option<(PathBuf, servo_rotate::Policy)>,
    /// The start pose from `robot_state`, with its time.
    start_tx: mpsc::Sender<Option<(Transform, u64)>>,
    robot_wait: Duration,
    arm_request: Arc<ArmRequest>,
    /// The capture file and the ring the driver records the line's bytes into.
    capture: Option<(PathBuf, rtrb::Consumer<servo_link::capture::Chunk>)>,
}

fn ipc_thread(parts: IpcParts, stop: &AtomicBool) -> anyhow::Result<()> {
    let IpcParts {
        prefix,
        mut pose_in,
        mut tele_rx,
        mut arm_rx,
        mut link_rx,
        csv_path,
        start_tx,
        robot_wait,
        arm_request,
        capture,
    } = parts;
    let prefix = prefix.as_str();
    let run = || -> anyhow::Result<()> {
        let node = ipc::node("control")?;
        let poses = ipc::poses(&node, prefix)?;
        let sub = poses
            .subscriber_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "pose subscriber", e))?;
        let listener = ipc::listener(&node, prefix, ipc::names::POSES)?;
        // One publisher per service: a second control on a running system is refused here.
        let tele_pub = ipc::publisher(&ipc::telemetry(&node, prefix)?)?;
        let robot = ipc::robot_state(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "robot-state subscriber", e))?;
        let _ = ipc::events(&node, prefix, ipc::names::TELEMETRY)?;
        let arm_pub = ipc::publisher(&ipc::arm_pose(&node, prefix)?)?;
        let link_pub = ipc::publisher(&ipc::link_counters(&node, prefix)?)?;
        // The operator's `servo arm` / `servo disarm`, through the supervisor.
        let arming = ipc::arming(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "arming subscriber", e))?;

        // The arm's start pose, when a simulator publishes it.
        let until = Instant::now() + robot_wait;
        let mut start = None;
        while start.is_none() && Instant::now() < until && !stop.load(Ordering::Relaxed) {
            if let Some(s) = robot
                .receive()
                .map_err(|e| ipc::IpcError::new(prefix, "robot-state receive", e))?
            {
                start = Some((s.measured.to_transform(), s.time_ns));
            } else {
                std::thread::park_timeout(Duration::from_millis(5));
            }
        }
        let _ = start_tx.send(start);
        drop(robot);

        let mut csv = match &csv_path {
            // Columns: `servo_report::TelemetryRow`, the one definition its readers share.
            Some((p, rotate)) => Some(
                servo_report::TelemetryWriter::create(p, *rotate)
                    .with_context(|| format!("creating {}", p.display()))?,
            ),
            None => None,
        };
        let mut dump = match capture {
            Some((path, rx)) => {
                let file = std::fs::File::create(&path)
                    .with_context(|| format!("creating the capture {}", path.display()))?;
                let w = servo_link::capture::CaptureWriter::new(
                    std::io::BufWriter::new(file),
                    &path.display().to_string(),
                )?;
                Some((w, rx))
            }
            None => None,
        };
        let mut last_flush = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            // Wake on a pose event, or every 4 ms to serve telemetry: a record leaves within
            // 4 ms of its tick (remote desks have 20 ms in all, docs/SCALE.md).
            ipc::wait(&listener, Duration::from_millis(4))?;
            let mut newest = None;
            while let Some(s) = sub
                .receive()
                .map_err(|e| ipc::IpcError::new(prefix, "pose receive", e))?
            {
                newest = Some(*s);
            }
            if let Some(s) = newest {
                pose_in.write(s);
            }
            while let Some(a) = arming
                .receive()
                .map_err(|e| ipc::IpcError::new(prefix, "arming receive", e))?
            {
                let armed = a.armed != 0;
                if armed != arm_request.armed() {
                    eprintln!(
                        "servo-control: {} (request {})",
                        if armed { "arming" } else { "disarming" },
                        a.sequence
                    );
                }
                arm_request.set(armed);
            }
            while let Ok(r) = arm_rx.pop() {
                let _ = arm_pub.send_copy(r);
            }
            while let Ok(l) = link_rx.pop() {
                let _ = link_pub.send_copy(l);
            }
            while let Ok(t) = tele_rx.pop() {
                let _ = tele_pub.send_copy(t);
                if let Some(f) = csv.as_mut() {
                    f.write(&t)?;
                }
            }
            if let Some((w, rx)) = dump.as_mut() {
                w.drain(rx)?;
            }
            if last_flush.elapsed() > Duration::from_millis(500) {
                if let Some(f) = csv.as_mut() {
                    f.flush()?;
                }
                if let Some((w, _)) = dump.as_mut() {
                    std::io::Write::flush(w.get_mut())?;
                }
                last_flush = Instant::now();
            }
        }
        while let Ok(t) = tele_rx.pop() {
            if let Some(f) = csv.as_mut() {
                f.write(&t)?;
            }
        }
        if let Some(f) = csv.as_mut() {
            f.flush()?;
        }
        if let Some((mut w, mut rx)) = dump {
            // The RT thread was joined before this thread was told to stop: everything it
            // recorded is in the ring.
            w.drain(&mut rx)?;
            std::io::Write::flush(w.get_mut())?;
        }
        Ok(())
    };
    let r = run();
    if let Err(e) = &r {
        eprintln!("servo-control: IPC thread: {e:#}");
    }
    r
}
