//! `servo bench replay`: the vision process fed from a replayed image sequence at a given frame
//! rate and image size, per (rate, size): frames sent by the camera, processed by vision,
//! dropped, vision latency and the rate achieved.
//!
//! For each size it renders a short sequence of the configured target (servo-models' renderer,
//! the configured noise and blur; the target circles a few millimetres and tilts a little from
//! image to image, so the looped sequence is continuous and vision stays in tracking mode) into
//! PNG files under `--out`. For each rate it writes a copy of the configuration (`camera.source =
//! "images"`, the intrinsics of that size, its own service prefix), starts `servo-vision` and
//! then `servo-camera --preload --frames N` as `servo demo` starts them (the binaries next to
//! `servo`, the configured cores), and listens to the pose samples itself:
//!
//! - sent: frames the camera published (its closing line); processed: frames vision took (its
//!   closing line); dropped = sent - processed (stale frames vision skipped, and frames the
//!   camera overwrote before vision looked);
//! - vision latency: frame received to pose published, and capture to pose published (the
//!   replayed frame's capture time is when the camera woke for it), from the pose samples;
//! - achieved rate: frames between the first and last pose seen over their publish times.
//!
//! Not real-time code: it allocates and blocks freely.

use std::{
    path::{Path, PathBuf},
    process::{Child, Command, ExitCode, Stdio},
    time::{Duration, Instant},
};

use anyhow::{Context, bail};
use clap::Args;
use hdrhistogram::Histogram;
use serde::Serialize;
use servo_config::{
    SystemConfig,
    camera::{IntrinsicsSpec, SourceKind},
};
use servo_messages::{PoseSampleV1, ipc as sipc};
use servo_models::{CameraModel, Renderer};

use servo_supervisor::binary;

mod run;
pub use run::*;
#[cfg(test)]
mod tests;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Frame rates, frames per second, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "25,100,250,500")]
    pub fps: Vec<f64>,
    /// Image sizes WIDTHxHEIGHT, comma separated.
    #[arg(long, value_delimiter = ',', value_parser = parse_frame_size,
          default_value = "640x480,1280x1024,2048x2048")]
    pub size: Vec<(u32, u32)>,
    /// Length of each run, seconds (the camera sends fps x this many frames).
    #[arg(long, default_value_t = 4.0)]
    pub duration_s: f64,
    /// Distinct images in the replayed sequence (looped).
    #[arg(long, default_value_t = 20)]
    pub images: usize,
    /// Let the camera read and decode each image file per frame instead of decoding them all
    /// before the run.
    #[arg(long)]
    pub no_preload: bool,
    /// Core of the camera process [default: the configuration's].
    #[arg(long)]
    pub camera_cpu: Option<usize>,
    /// Core of the vision process [default: the configuration's].
    #[arg(long)]
    pub vision_cpu: Option<usize>,
    /// Run camera and vision SCHED_FIFO at this priority, memory locked [default: the
    /// configuration's, normal scheduling].
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub priority: Option<i32>,
    /// The configuration to start from [default: the embedded one].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Folder for the images, each run's configuration and the processes' logs.
    #[arg(long, default_value = "out/bench-replay")]
    pub out: PathBuf,
    /// Print a JSON list instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One replay run at one rate and size.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayRow {
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    pub preload: bool,
    /// SCHED_FIFO priority of camera and vision, if any.
    pub priority: Option<i32>,
    /// Frames the camera published.
    pub sent: u64,
    /// Frames the vision process took.
    pub processed: u64,
    /// `sent - processed`.
    pub dropped: u64,
    /// Of the dropped, the stale frames vision saw queued and skipped.
    pub stale_skipped: u64,
    /// Frames vision rejected (no pose found).
    pub rejected: u64,
    /// Camera periods that ended before the frame was out (its timer's overruns).
    pub camera_overruns: u64,
    /// The camera could not send its frames in twice the run's length (plus 30 s for
    /// preloading) and was stopped: `sent` is what it managed.
    pub camera_stopped_early: bool,
    /// Pose samples this command received (it may miss some when descheduled; the latencies are
    /// from these).
    pub poses_seen: u64,
    pub vision_p50_us: f64,
    pub vision_p99_us: f64,
    pub vision_max_us: f64,
    pub capture_to_pose_p50_us: f64,
    pub capture_to_pose_p99_us: f64,
    pub transport_p50_us: f64,
    /// The camera's own time: wake-up for the frame to published (the copy into the loan).
    pub camera_p50_us: f64,
    pub camera_p99_us: f64,
    /// Frames per second the camera achieved (first to last pose seen).
    pub achieved_fps: f64,
    /// The first (up to 10) frame numbers without a pose among those seen.
    pub first_missing: Vec<u64>,
}

/// Parses `640x480`.
pub fn parse_frame_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("image size {s:?}: expected WIDTHxHEIGHT, e.g. 640x480");
    let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(16..=16384).contains(&w) || !(16..=16384).contains(&h) {
        return Err(format!(
            "image size {s:?}: width and height must be 16 to 16384 pixels"
        ));
    }
    Ok((w, h))
}

/// The intrinsics of the replayed camera at `(w, h)`: the default 640 x 480 camera's field of
/// view scaled to the width, principal point in the middle, no distortion.
pub fn intrinsics_for((w, h): (u32, u32)) -> IntrinsicsSpec {
    let f = 800.0 * f64::from(w) / 640.0;
    IntrinsicsSpec {
        width: w,
        height: h,
        fx: f,
        fy: f,
        cx: (f64::from(w) - 1.0) / 2.0,
        cy: (f64::from(h) - 1.0) / 2.0,
        distortion: [0.0; 5],
    }
}

/// The target's pose in image `k` of `n`: 0.6 m away, circling 5 mm, tilting 3 degrees.
fn pose_of(k: usize, n: usize) -> nalgebra::Isometry3<f64> {
    let a = std::f64::consts::TAU * k as f64 / n.max(1) as f64;
    servo_vision::scene::pose(
        0.6,
        3.0 * a.sin(),
        20.0,
        5.0,
        [0.005 * a.cos(), 0.005 * a.sin()],
    )
}

/// Renders the sequence of one size into `dir` (PNG files), replacing what was there.
fn render_images(cfg: &SystemConfig, size: (u32, u32), n: usize, dir: &Path) -> anyhow::Result<()> {
    use opencv::prelude::MatTraitConst;
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let camera = CameraModel::from_spec(&intrinsics_for(size))?;
    let mut renderer = Renderer::new(camera, cfg.target.clone(), &cfg.camera.synthetic);
    for k in 0..n {
        let img = renderer.render_to_vec(&pose_of(k, n));
        let m = opencv::core::Mat::new_rows_cols_with_data(size.1 as i32, size.0 as i32, &img)?
            .try_clone()?;
        let p = dir.join(format!("frame-{k:04}.png"));
        let ok = opencv::imgcodecs::imwrite(
            p.display().to_string().as_str(),
            &m,
            &opencv::core::Vector::new(),
        )?;
        if !ok {
            bail!("OpenCV could not write {}", p.display());
        }
    }
    Ok(())
}

pub fn replay(a: ReplayArgs) -> anyhow::Result<ExitCode> {
    if a.images == 0 {
        bail!("--images must be at least 1");
    }
    if a.duration_s.is_nan() || a.duration_s <= 0.0 {
        bail!("--duration-s must be positive, got {}", a.duration_s);
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let base = SystemConfig::load(a.config.as_deref())?;
    let (camera_bin, vision_bin) = (binary("servo-camera")?, binary("servo-vision")?);
    let mut rows = Vec::new();
    for &size in &a.size {
        let dir = a.out.join(format!("images-{}x{}", size.0, size.1));
        let t0 = Instant::now();
        render_images(&base, size, a.images, &dir)?;
        eprintln!(
            "servo bench: {} images of {}x{} rendered into {} in {:.1} s",
            a.images,
            size.0,
            size.1,
            dir.display(),
            t0.elapsed().as_secs_f64()
        );
        for &fps in &a.fps {
            let run = Run {
                args: &a,
                base: &base,
                size,
                fps,
                dir: &dir,
                camera_bin: &camera_bin,
                vision_bin: &vision_bin,
            };
            let row = run
                .go()
                .with_context(|| format!("replay of {}x{} at {fps} frames/s", size.0, size.1))?;
            if !a.json {
                eprintln!(
                    "servo bench: {}x{} at {fps} frames/s: {} sent, {} processed, {} dropped",
                    size.0, size.1, row.sent, row.processed, row.dropped
                );
            }
            rows.push(row);
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", table(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

/// The table of `servo bench replay`.
pub fn table(rows: &[ReplayRow]) -> String {
    let mut s = format!(
        "{:>5} {:>9} {:>7} {:>6} {:>9} {:>7} {:>5} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8}\n",
        "fps",
        "size",
        "preload",
        "sent",
        "processed",
        "dropped",
        "stale",
        "rejected",
        "overruns",
        "cam_p50",
        "vis_p50",
        "vis_p99",
        "cap_p99",
        "achieved"
    );
    for r in rows {
        s += &format!(
            "{:>5} {:>9} {:>7} {:>6} {:>9} {:>7} {:>5} {:>8} {:>8} {:>8.0} {:>8.0} {:>9.0} {:>9.0} {:>8.1}\n",
            r.fps,
            format!("{}x{}", r.width, r.height),
            if r.preload { "yes" } else { "no" },
            r.sent,
            r.processed,
            r.dropped,
            r.stale_skipped,
            r.rejected,
            r.camera_overruns,
            r.camera_p50_us,
            r.vision_p50_us,
            r.vision_p99_us,
            r.capture_to_pose_p99_us,
            r.achieved_fps
        );
    }
    s += "cam = capture -> frame published, vis = frame received -> pose published, \
          cap = capture -> pose published (us)\n";
    s
}
