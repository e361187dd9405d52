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
//!
//! This file only starts and joins them: the VAL II link is `servo_control::valii_link` (beside
//! `rsi_link` and `egm_link`), the real-time thread `servo_control::rt_thread`, the IPC thread
//! `servo_control::ipc_thread`, the summary `servo_control::summary`.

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
    ControlCore,
    arming::ArmRequest,
    ipc_thread::{self, IpcParts},
    rt_loop::{RtCounters, RtMetrics},
    rt_thread::{self, RtThreadParts, StartPose},
    summary::{RunFacts, control_summary},
};
use servo_geometry::Transform;
use servo_latency::{LatencyLogBuilder, MetricSpec};
use servo_messages::{ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1};
use servo_report::LatencyMetric;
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

fn run(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = SystemConfig::load(args.config.as_deref())?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(&cfg.logging.out_dir));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let robot = cfg.link.robot;
    // RSI and EGM listen on `link.rsi.listen` / `link.egm.listen`: no serial port.
    let udp = robot.is_udp();
    let port = match (&args.port, cfg.link.port.serial()) {
        (Some(p), _) => p.clone(),
        (None, Some(p)) => p.display().to_string(),
        (None, None) if udp => String::new(),
        (None, None) => bail!(
            "link.port is \"{}\": start the control process through `servo up` or `servo demo`, or pass --port PATH",
            cfg.link.port
        ),
    };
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
                ipc_thread::run(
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
    let known = match start_rx.recv_timeout(Duration::from_secs_f64(args.robot_state_wait_s + 5.0))
    {
        Ok(Some(pose)) => Some(pose),
        // The IPC thread ended before the start pose: it could not open its services or
        // create its publishers (a publisher already there: another control on them).
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            return Err(match ipc.join() {
                Ok(Err(e)) => e.context("the IPC thread"),
                _ => anyhow::anyhow!("the IPC thread ended before the start pose"),
            });
        }
        _ => None,
    };
    let from_where = !udp && cfg.link.profile.start == AlterStart::TerminalCommand;
    let start_known = known.is_some() || from_where || udp;
    let start = match known {
        // RSI and EGM: the first request's RIst / feedBack is the start pose (read in the
        // real-time thread).
        _ if udp => StartPose::FirstRequest,
        // Read from the controller once the link is up (in the real-time thread).
        _ if from_where => StartPose::FromWhere,
        Some((w_h_g0, at_ns)) => StartPose::Known { w_h_g0, at_ns },
        // On a real port nothing may rest on a guessed start pose.
        None if cfg.real_port() => bail!(
            "no arm pose on {prefix}/robot_state within {:.0} s: on a real VAL II the start pose must be read before ALTER; set link.profile.start = \"terminal-command\" so control reads it with WHERE. Refusing to start ALTER",
            args.robot_state_wait_s + 5.0
        ),
        None => {
            eprintln!(
                "servo-control: warning: no arm pose on {prefix}/robot_state; assuming the gripper axes are the world axes"
            );
            StartPose::Known {
                w_h_g0: Transform::identity(),
                at_ns: 0,
            }
        }
    };

    let epoch_ns = servo_scenario::epoch_ns(monotonic_ns());

    let parts = RtThreadParts {
        cfg: cfg.clone(),
        port: port.clone(),
        start,
        tap,
        core,
        poses: pose_out,
        telemetry: tele_tx,
        latency: sink,
        metrics,
        counters: Arc::clone(&counters),
        stop: Arc::clone(&stop),
        arm_request: rt_arm,
        epoch_ns,
        arm_readings: arm_tx,
        link_counters: link_tx,
    };
    let (report_tx, report_rx) = mpsc::channel();
    let rt = thread::Builder::new()
        .name("control-rt".into())
        .stack_size(1 << 20)
        .spawn(move || rt_thread::run(parts, report_tx))
        .context("starting the real-time thread")?;
    let rt_state = match report_rx
        .recv()
        .context("the real-time thread died at start")?
    {
        Ok(r) => {
            eprintln!("servo-control: real-time: {}", r.summary());
            servo_report::RtState {
                mlocked: r.mlocked,
                sched_fifo: r.sched_fifo,
                cpu: r.cpu,
            }
        }
        Err(e) => {
            stop.store(true, Ordering::Relaxed);
            ipc_stop.store(true, Ordering::Relaxed);
            let _ = rt.join();
            let _ = ipc.join();
            return Err(e.into());
        }
    };
    if udp {
        eprintln!(
            "servo-control: {} at {} ms, controller {:?}",
            robot.label(),
            cfg.tick_ms(),
            cfg.control.controller
        );
    } else {
        eprintln!(
            "servo-control: link on {} at {} baud, controller {:?}",
            port, cfg.link.profile.baud, cfg.control.controller
        );
    }

    let started = Instant::now();
    let end = rt
        .join()
        .map_err(|_| anyhow::anyhow!("the real-time thread panicked"))?;
    ipc_stop.store(true, Ordering::Relaxed);
    let _ = ipc.join();
    let summary = logger.finish()?;
    let Some(end) = end else {
        bail!("the real-time thread ended before its loop ran");
    };
    let control_summary = control_summary(
        &end,
        &counters,
        &summary,
        &RunFacts {
            stopped: stop.load(Ordering::Relaxed),
            duration_s: started.elapsed().as_secs_f64(),
            from_where,
            start_known,
            where_period_s: cfg.link.where_period_s,
            rt: rt_state,
        },
    );
    servo_report::write_json(&out_dir.join("control-summary.json"), &control_summary)
        .with_context(|| format!("writing {}", out_dir.join("control-summary.json").display()))?;
    eprintln!(
        "servo-control: ALTER ended ({:?}); {} requests, {} replies, {} missed; summary in {}",
        end.alter,
        control_summary.requests,
        control_summary.replies,
        control_summary.missed_replies,
        out_dir.join("control-summary.json").display()
    );
    Ok(ExitCode::SUCCESS)
}
