//! `servo-vision`: the vision process. Waits on the frame event, takes the newest frame (never a
//! queue of stale ones), finds the dots and estimates the pose *in place in the shared-memory
//! sample the camera wrote*, and publishes a pose sample on `<prefix>/poses` with its timestamps
//! and status; a rejected frame is published as such, with its reason. Then the frame's dots on
//! `<prefix>/dots` (in grid order, or a rejected frame's blobs), for the live page and recordings.
//!
//! It can be killed and restarted at any time (`servo restart vision`): the control process
//! holds the arm while no poses come and resumes without a jump.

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
use servo_config::{SystemConfig, vision::EstimatorKind};
use servo_messages::{DotsV1, PoseSampleV1, PoseStatus, PoseV1, estimator_id, ipc, pixel_format};
use servo_models::CameraModel;
use servo_rt::monotonic_ns;
use servo_vision::{GrayImage, Rejection, Tracker};

#[derive(Debug, Parser)]
#[command(
    name = "servo-vision",
    about = "The vision process: frames in, pose samples out."
)]
struct Args {
    /// System configuration (the embedded default when absent).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Stop after this many frames (tests).
    #[arg(long)]
    frames: Option<u64>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("servo-vision: error: {e:#}");
            servo_rt::exit::code_for_error()
        }
    }
}

fn status_of(r: &Rejection) -> PoseStatus {
    match r {
        Rejection::TooFewDots { .. } | Rejection::TooManyCandidates { .. } => {
            PoseStatus::TooFewDots
        }
        Rejection::AmbiguousGrid { .. }
        | Rejection::GridSize { .. }
        | Rejection::AmbiguousOrientation { .. } => PoseStatus::AmbiguousGrid,
        Rejection::CutByBorder { .. } => PoseStatus::CutByBorder,
        Rejection::PoseFailed { .. } | Rejection::Reprojection { .. } => {
            PoseStatus::EstimationFailed
        }
        Rejection::ImageSize { .. } => PoseStatus::BadFrame,
    }
}

fn estimator_code(k: EstimatorKind) -> u32 {
    match k {
        EstimatorKind::Tsai => estimator_id::TSAI,
        EstimatorKind::HeuringMurray => estimator_id::HEURING_MURRAY,
        EstimatorKind::Ippe => estimator_id::IPPE,
        EstimatorKind::Default => estimator_id::DEFAULT,
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let cfg = SystemConfig::load(args.config.as_deref())?;
    // With `on_refused = "stop"` a refusal is an error here; with "degrade" it is reported.
    let report = cfg.processes.vision.rt_setup().apply()?;
    report.note_if_incomplete("servo-vision");
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing signal handlers")?;
    }
    let camera = match &cfg.camera.intrinsics_file {
        Some(p) => CameraModel::read_yaml(std::path::Path::new(p))?,
        None => CameraModel::from_spec(&cfg.camera.intrinsics)?,
    };
    let mut tracker = Tracker::new(camera, cfg.target.clone(), &cfg.vision);
    if cfg.camera.field_only {
        tracker.set_field_only(true);
    }

    let prefix = cfg.system.service_prefix.as_str();
    let node = ipc::node("vision")?;
    let frames = ipc::frames(&node, prefix)?;
    let sub = frames
        .subscriber_builder()
        .create()
        .map_err(|e| ipc::IpcError::new(prefix, "frame subscriber", e))?;
    let frame_events = ipc::listener(&node, prefix, ipc::names::FRAMES)?;
    // One publisher per service: a second vision on a running system is refused here.
    let pose_pub = ipc::publisher(&ipc::poses(&node, prefix)?)?;
    let pose_events = ipc::notifier(&node, prefix, ipc::names::POSES)?;
    // The dots of each frame, for the live page and the recorder (control never reads them).
    let dots_pub = ipc::publisher(&ipc::dots(&node, prefix)?)?;
    let mut dots = DotsV1::default();
    let pid = std::process::id();
    eprintln!(
        "servo-vision: {:?} estimator on {prefix}/frames -> {prefix}/poses ({})",
        cfg.vision.estimator,
        report.summary()
    );

    let mut sequence = 0u64;
    let mut frames_seen = 0u64;
    let mut rejected = 0u64;
    let mut skipped = 0u64;
    // Set up: a failure from here on is a crash (restarted), before it a start failure.
    servo_rt::exit::started();
    while !stop.load(Ordering::Relaxed) {
        if args.frames.is_some_and(|n| frames_seen >= n) {
            break;
        }
        ipc::wait(&frame_events, Duration::from_millis(100))?;
        // The newest frame; older ones still queued are dropped unread.
        let mut newest = None;
        while let Some(s) = sub
            .receive()
            .map_err(|e| ipc::IpcError::new(prefix, "frame receive", e))?
        {
            if newest.is_some() {
                skipped += 1;
            }
            newest = Some(s);
        }
        let Some(frame) = newest else { continue };
        let receive_ns = monotonic_ns();
        if frames_seen == 0 {
            // Show where the frame is read from: the camera's shared-memory segment itself.
            let at = servo_messages::shm::mapping_of(frame.payload().as_ptr());
            eprintln!(
                "servo-vision: first frame read in place at {}",
                at.as_deref().unwrap_or("an anonymous mapping")
            );
        }
        frames_seen += 1;
        let h = *frame.user_header();
        let mut sample = PoseSampleV1 {
            sequence,
            frame_sequence: h.sequence,
            capture_ns: h.capture_ns,
            frame_publish_ns: h.publish_ns,
            frame_receive_ns: receive_ns,
            estimator: estimator_code(cfg.vision.estimator),
            source_id: pid,
            ..Default::default()
        };
        let image = if h.pixel_format == pixel_format::GRAY8 {
            GrayImage::new(
                frame.payload(),
                h.width as usize,
                h.height as usize,
                h.stride as usize,
            )
            .ok()
        } else {
            None
        };
        dots.frame_sequence = h.sequence;
        dots.capture_ns = h.capture_ns;
        dots.count = 0;
        dots.ordered = 0;
        match image {
            None => sample.set_status(PoseStatus::BadFrame),
            Some(img) => match tracker.process(img) {
                Ok(est) => {
                    sample.c_h_o = PoseV1::from(&est.c_h_o);
                    sample.dots_used = est.dots_used;
                    sample.reprojection_rms_px = est.rms_px;
                    sample.estimator = estimator_code(est.estimator);
                    sample.set_status(PoseStatus::Ok);
                    dots.set_points(tracker.dots().iter().copied());
                    dots.ordered = 1;
                }
                Err(r) => {
                    rejected += 1;
                    sample.set_status(status_of(&r));
                    dots.set_points(tracker.blobs().iter().map(|b| [b.x, b.y]));
                    if rejected.is_power_of_two() {
                        eprintln!(
                            "servo-vision: frame {} rejected: {r} ({rejected} so far)",
                            h.sequence
                        );
                    }
                }
            },
        }
        drop(frame);
        sample.publish_ns = monotonic_ns();
        pose_pub
            .send_copy(sample)
            .map_err(|e| ipc::IpcError::new(prefix, "pose send", e))?;
        pose_events
            .notify()
            .map_err(|e| ipc::IpcError::new(prefix, "pose notify", e))?;
        // After the pose: a viewer's sample never delays control's.
        dots_pub
            .send_copy(dots)
            .map_err(|e| ipc::IpcError::new(prefix, "dots send", e))?;
        sequence += 1;
    }
    eprintln!(
        "servo-vision: {frames_seen} frames, {sequence} samples, {rejected} rejected, {skipped} stale frames skipped"
    );
    Ok(())
}
