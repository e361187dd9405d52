//! `servo grab --count N --every S --out DIR`: saves frames of a running system, whichever
//! source its camera process has (a V4L2 camera, a video, an image folder, the synthetic
//! camera), as 8-bit grey PNGs for `servo calib intrinsics`: the newest frame on
//! `<prefix>/frames` every `S` seconds, `N` of them. Another subscriber of the frame service: the
//! system runs on untouched.

use std::{path::PathBuf, process::ExitCode, time::Duration};

use anyhow::{Context, bail};
use clap::Args;
use opencv::prelude::*;
use servo_config::SystemConfig;
use servo_messages::{ipc, pixel_format};

#[derive(Debug, Args)]
pub struct GrabArgs {
    /// Frames to save.
    #[arg(long, default_value_t = 20)]
    pub count: u32,
    /// Seconds between two frames saved (move the target between them).
    #[arg(long, default_value_t = 1.0)]
    pub every: f64,
    /// Folder for frame-NNNN.png (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The running system's configuration (its `system.service_prefix`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Give up when no frame came for this long, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub timeout_s: f64,
}

pub fn run(a: GrabArgs) -> anyhow::Result<ExitCode> {
    if !(a.every.is_finite() && a.every >= 0.0) {
        bail!("--every: expected 0 or more seconds, got {}", a.every);
    }
    let cfg = SystemConfig::load(a.config.as_deref())?;
    let prefix = cfg.system.service_prefix.as_str();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let node = ipc::node("grab")?;
    let sub = ipc::frames(&node, prefix)?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc::IpcError::new(prefix, "frame subscriber", e))?;
    let events = ipc::listener(&node, prefix, ipc::names::FRAMES)?;
    let mut saved = 0u32;
    let mut last_frame = std::time::Instant::now();
    let mut next_save = std::time::Instant::now();
    while saved < a.count {
        ipc::wait(&events, Duration::from_millis(50))?;
        let mut newest = None;
        while let Some(s) = sub
            .receive()
            .map_err(|e| ipc::IpcError::new(prefix, "frame receive", e))?
        {
            newest = Some(s);
        }
        let Some(s) = newest else {
            if last_frame.elapsed().as_secs_f64() > a.timeout_s {
                bail!(
                    "no frame on {prefix}/frames for {:.0} s ({saved} of {} saved): is the system running (`servo status`)?",
                    a.timeout_s,
                    a.count
                );
            }
            continue;
        };
        last_frame = std::time::Instant::now();
        if std::time::Instant::now() < next_save {
            continue;
        }
        let h = *s.user_header();
        if h.pixel_format != pixel_format::GRAY8 {
            bail!(
                "frame {}: pixel format {} is not 8-bit grey",
                h.sequence,
                h.pixel_format
            );
        }
        let (w, hgt, stride) = (h.width as usize, h.height as usize, h.stride as usize);
        let data = s.payload();
        if stride < w || data.len() < stride * hgt {
            bail!(
                "frame {}: {} bytes for {w}x{hgt} with stride {stride}",
                h.sequence,
                data.len()
            );
        }
        let mut img = Vec::with_capacity(w * hgt);
        for row in 0..hgt {
            img.extend_from_slice(&data[row * stride..row * stride + w]);
        }
        let m =
            opencv::core::Mat::new_rows_cols_with_data(hgt as i32, w as i32, &img)?.try_clone()?;
        let p = a.out.join(format!("frame-{saved:04}.png"));
        if !opencv::imgcodecs::imwrite(
            p.display().to_string().as_str(),
            &m,
            &opencv::core::Vector::new(),
        )? {
            bail!("OpenCV could not write {}", p.display());
        }
        println!("{} (frame {}, {w}x{hgt})", p.display(), h.sequence);
        saved += 1;
        next_save = std::time::Instant::now() + Duration::from_secs_f64(a.every);
    }
    Ok(ExitCode::SUCCESS)
}
