//! `servo-camera`: the camera process. Takes frames from the configured source and publishes them
//! on `<prefix>/frames`: it loans a shared-memory sample, the source writes the image straight
//! into it, and the vision process reads it in place. The synthetic source also publishes the
//! ground truth on `<prefix>/truth` for scoring.
//!
//! The synthetic camera and an image folder are paced by an absolute-deadline timer at the
//! configured frame rate; a V4L2 camera and the OpenCV source wait on their own frames. A frame
//! that cannot be produced is skipped, never queued. A live camera that fails ends the process
//! with the reason and a non-zero status.

use std::{
    path::PathBuf,
    process::ExitCode,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::Duration,
};

use anyhow::Context;
use clap::Parser;
use servo_camera::{
    fault::{self, FaultWindow, FrameFault},
    replay::{FrameSource, ImageFolder},
    robot_track::RobotTrack,
    synthetic::SyntheticCamera,
    v4l2_source::V4l2Source,
    video_source::{VideoKind, VideoRequest, VideoSource},
};
use servo_config::{SystemConfig, camera::SourceKind};
use servo_messages::{FrameHeaderV2, PoseV1, TruthV1, field, ipc, pixel_format};
use servo_rt::{PeriodicTimer, monotonic_ns};

#[derive(Debug, Parser)]
#[command(
    name = "servo-camera",
    about = "The camera process: frames into shared memory."
)]
struct Args {
    /// System configuration (the embedded default when absent).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Folder of the run (keeps the synthetic world across restarts); $SERVO_RUN_DIR otherwise.
    #[arg(long, env = "SERVO_RUN_DIR")]
    run_dir: Option<PathBuf>,
    /// Stop after this many frames (tests).
    #[arg(long)]
    frames: Option<u64>,
    /// With `camera.source = "images"`: decode every image into memory before the first frame
    /// (a frame is then a copy from memory, not a file read and decode).
    #[arg(long, env = "SERVO_CAMERA_PRELOAD")]
    preload: bool,
    /// Inject a fault (tests): black, saturated, wrong-size, partial or nothing (no frames).
    #[arg(long, env = "SERVO_CAMERA_FAULT")]
    fault: Option<FrameFault>,
    /// When the fault starts, seconds of run time.
    #[arg(long, env = "SERVO_CAMERA_FAULT_AT_S", default_value_t = 0.0)]
    fault_at_s: f64,
    /// How long the fault lasts, seconds.
    #[arg(long, env = "SERVO_CAMERA_FAULT_FOR_S", default_value_t = f64::INFINITY)]
    fault_for_s: f64,
}

/// The most memory `--preload` may take.
const PRELOAD_MAX_BYTES: usize = 8 << 30;

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("servo-camera: error: {e:#}");
            servo_rt::exit::code_for_error()
        }
    }
}

enum Source {
    Synthetic(Box<SyntheticCamera>),
    /// An image folder, paced by the timer.
    Replay(Box<dyn FrameSource>),
    /// OpenCV: paced by the device, the pipeline or the file's positions.
    Video(Box<VideoSource>),
    /// Paced and stamped by the driver.
    V4l2(Box<V4l2Source>),
}

impl Source {
    /// Whether the source waits for its own frames (the process's timer is not used).
    fn paces_itself(&self) -> bool {
        matches!(self, Source::Video(_) | Source::V4l2(_))
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let cfg = SystemConfig::load(args.config.as_deref())?;
    let fault_window = args
        .fault
        .map(|f| FaultWindow::new(f, args.fault_at_s, args.fault_for_s))
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let mut faulty_frames = 0u64;
    // With `on_refused = "stop"` a refusal is an error here; with "degrade" it is reported.
    let report = cfg.processes.camera.rt_setup().apply()?;
    report.note_if_incomplete("servo-camera");
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing signal handlers")?;
    }

    let mut source = match cfg.camera.source {
        SourceKind::Synthetic => Source::Synthetic(Box::new(SyntheticCamera::new(
            &cfg,
            args.run_dir.as_deref(),
        )?)),
        SourceKind::Video => {
            let (width, height) = servo_camera::intrinsics_size(&cfg)?;
            let v = VideoSource::open(&VideoRequest {
                path: cfg.camera.path.clone().unwrap_or_default(),
                width,
                height,
                frame_rate_hz: cfg.camera.frame_rate_hz,
                readout_ns: (cfg.camera.readout_ms * 1e6) as u64,
            })?;
            eprintln!(
                "servo-camera: {}: {:?} at {:.2} Hz ({})",
                cfg.camera.path.as_deref().unwrap_or_default(),
                v.kind(),
                v.rate_hz(),
                match v.kind() {
                    VideoKind::File => "paced by its positions, looping",
                    VideoKind::Device => "paced and stamped by the device",
                    VideoKind::Pipeline => "paced by the pipeline, stamped by its positions",
                }
            );
            Source::Video(Box::new(v))
        }
        SourceKind::Images => {
            let dir = cfg.camera.path.as_deref().unwrap_or_default();
            let mut folder = ImageFolder::open(dir, true)?;
            if args.preload {
                let t0 = std::time::Instant::now();
                folder.preload(PRELOAD_MAX_BYTES)?;
                eprintln!(
                    "servo-camera: {} images of {dir} decoded into memory in {:.2} s",
                    folder.len(),
                    t0.elapsed().as_secs_f64()
                );
            }
            Source::Replay(Box::new(folder))
        }
        SourceKind::V4l2 => {
            let src = V4l2Source::open(&cfg)?;
            let n = src.negotiated();
            eprintln!(
                "servo-camera: {}: {}x{} {} (stride {}) at {:.2} Hz, exposure {}",
                cfg.camera.path.as_deref().unwrap_or_default(),
                n.width,
                n.height,
                n.format,
                n.stride,
                n.frame_rate_hz,
                n.exposure_us
                    .map_or("the device's own".into(), |us| format!("{us} us"))
            );
            Source::V4l2(Box::new(src))
        }
    };
    let (width, height) = match &source {
        Source::Synthetic(s) => s.frame_size(),
        Source::Replay(r) => r.size(),
        Source::Video(v) => v.size(),
        Source::V4l2(v) => {
            let n = v.negotiated();
            (n.width as usize, n.height as usize)
        }
    };
    let frame_bytes = width * height;
    // Interlaced or not, a frame holds every line; vision picks its field.
    let field_flag = field::FULL;

    let prefix = cfg.system.service_prefix.as_str();
    let node = ipc::node("camera")?;
    let frames = ipc::frames(&node, prefix)?;
    // One publisher per service: a second camera on a running system is refused here.
    let publisher = ipc::frame_publisher(&frames, frame_bytes)?;
    let notifier = ipc::notifier(&node, prefix, ipc::names::FRAMES)?;
    let truth_pub = ipc::publisher(&ipc::truth(&node, prefix)?)?;
    let robot_sub = ipc::robot_state(&node, prefix)?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc::IpcError::new(prefix, "cannot create robot-state subscriber", e))?;

    let start_ns = monotonic_ns();
    let epoch_ns = servo_scenario::epoch_ns(start_ns);
    let period = Duration::from_secs_f64(1.0 / cfg.camera.frame_rate_hz);
    let mut timer = PeriodicTimer::new(period)?;
    let mut track = RobotTrack::default();
    let readout_ns = (cfg.camera.readout_ms * 1e6) as u64;
    let max_lead_ns = (period.as_nanos() as u64) * 8 / 10;
    let mut render_lead_ns = 3_000_000u64.min(max_lead_ns);
    let mut sequence = 0u64;
    let mut waiting_noted = false;
    let pid = std::process::id();
    eprintln!(
        "servo-camera: {width}x{height} {} frames at {} Hz on {prefix}/frames ({})",
        if cfg.camera.field_only {
            "field"
        } else {
            "full"
        },
        cfg.camera.frame_rate_hz,
        report.summary()
    );

    // Set up: a failure from here on is a crash (restarted), before it a start failure.
    servo_rt::exit::started();
    while !stop.load(Ordering::Relaxed) {
        if args.frames.is_some_and(|n| sequence >= n) {
            break;
        }
        // The V4L2 and OpenCV sources wait on their own frames; the others on the timer.
        if !source.paces_itself() {
            timer.wait()?;
        }
        let woke_ns = monotonic_ns();
        // The synthetic camera renders ahead: it takes the exposure a measured rendering time
        // after waking, so that the frame leaves `readout_ms` after its capture (a real camera
        // captures at once and spends the readout).
        let capture_ns = match source {
            Source::Synthetic(_) => (woke_ns + render_lead_ns)
                .saturating_sub(readout_ns)
                .max(woke_ns),
            Source::Replay(_) | Source::Video(_) | Source::V4l2(_) => woke_ns,
        };
        while let Some(s) = robot_sub
            .receive()
            .map_err(|e| ipc::IpcError::new(prefix, "robot-state receive", e))?
        {
            track.push(*s);
        }
        let mut sample = publisher
            .loan_slice(frame_bytes)
            .map_err(|e| ipc::IpcError::new(prefix, "cannot loan a frame", e))?;
        let mut truth = None;
        let mut capture_ns = capture_ns;
        let produced = match &mut source {
            // A failed, unplugged or silent camera ends the process with the reason: the
            // supervisor (or systemd) restarts it, and control holds meanwhile.
            Source::V4l2(v) => {
                let c = v.next_into(sample.payload_mut())?;
                capture_ns = c.capture_ns;
                if c.dropped_before > 0 {
                    eprintln!(
                        "servo-camera: the driver dropped {} frames before frame {}",
                        c.dropped_before, c.sequence
                    );
                }
                true
            }
            Source::Video(v) => {
                let f = v.next_into(sample.payload_mut(), width)?;
                capture_ns = f.capture_ns;
                true
            }
            Source::Synthetic(cam) => match track.pose_at(capture_ns) {
                None => {
                    if !waiting_noted {
                        eprintln!(
                            "servo-camera: waiting for the arm's pose on {prefix}/robot_state"
                        );
                        waiting_noted = true;
                    }
                    false
                }
                Some(w_h_g) => {
                    let t_s = capture_ns.saturating_sub(epoch_ns) as f64 * 1e-9;
                    truth = Some(cam.render(&w_h_g, t_s, sample.payload_mut(), width)?);
                    true
                }
            },
            Source::Replay(src) => match src.next_into(sample.payload_mut(), width) {
                Ok(true) => true,
                Ok(false) => break,
                Err(e) => {
                    eprintln!("servo-camera: skipping a frame: {e}");
                    false
                }
            },
        };
        if !produced {
            continue;
        }
        let mut size = fault::FrameSize {
            width,
            height,
            stride: width,
        };
        if let Some(win) = &fault_window
            && win.active(capture_ns.saturating_sub(epoch_ns) as f64 * 1e-9)
        {
            faulty_frames += 1;
            match fault::apply(win.fault, sample.payload_mut(), width, height) {
                Some(s) => size = s,
                None => continue,
            }
        }
        if matches!(source, Source::Synthetic(_)) {
            // Learn the rendering time (slow to forget the slow frames), then hold the frame
            // until its readout is over.
            let took = monotonic_ns().saturating_sub(woke_ns);
            render_lead_ns = ((render_lead_ns * 15 + took * 3 / 2) / 16)
                .max(took)
                .min(max_lead_ns);
            let due = capture_ns + readout_ns;
            if monotonic_ns() < due {
                servo_rt::timer::sleep_until_ns(due)?;
            }
        }
        *sample.user_header_mut() = FrameHeaderV2 {
            sequence,
            capture_ns,
            publish_ns: monotonic_ns(),
            width: size.width as u32,
            height: size.height as u32,
            stride: size.stride as u32,
            pixel_format: pixel_format::GRAY8,
            field: field_flag,
            source_id: pid,
            dropped: match &source {
                Source::V4l2(v) => u32::try_from(v.counts().dropped).unwrap_or(u32::MAX),
                _ => 0,
            },
        };
        sample
            .send()
            .map_err(|e| ipc::IpcError::new(prefix, "cannot send a frame", e))?;
        notifier
            .notify()
            .map_err(|e| ipc::IpcError::new(prefix, "cannot notify", e))?;
        if let Some(t) = truth {
            let msg = TruthV1 {
                frame_sequence: sequence,
                capture_ns,
                c_h_o: PoseV1::from(&t.c_h_o),
                w_h_o: PoseV1::from(&t.w_h_o),
                w_h_g: PoseV1::from(&t.w_h_g),
            };
            truth_pub
                .send_copy(msg)
                .map_err(|e| ipc::IpcError::new(prefix, "cannot send truth", e))?;
        }
        sequence += 1;
    }
    eprintln!(
        "servo-camera: {sequence} frames published, {} overruns",
        timer.overruns()
    );
    let (dropped, out_of_order) = match &source {
        Source::V4l2(v) => {
            let c = v.counts();
            eprintln!(
                "servo-camera: V4L2: {} frames, {} dropped by the driver, {} out of order",
                c.frames, c.dropped, c.out_of_order
            );
            (c.dropped, c.out_of_order)
        }
        Source::Video(v) => {
            eprintln!(
                "servo-camera: OpenCV source: {} loops of the file, {} times behind its rate",
                v.loops(),
                v.reanchored()
            );
            (0, 0)
        }
        _ => (0, 0),
    };
    if let Some(dir) = &args.run_dir {
        let summary = servo_report::CameraSummary {
            source: format!("{:?}", cfg.camera.source).to_lowercase(),
            frames: sequence,
            dropped,
            out_of_order,
        };
        let p = dir.join("camera-summary.json");
        if let Err(e) = servo_report::write_json(&p, &summary) {
            eprintln!("servo-camera: cannot write {}: {e}", p.display());
        }
    }
    if let Some(win) = &fault_window {
        eprintln!(
            "servo-camera: fault {}: {faulty_frames} frames",
            win.fault.name()
        );
    }
    Ok(())
}
