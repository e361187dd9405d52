//! One replay run: the camera and vision processes started on the rendered images, the pose samples
//! listened to, and their summary.

use super::*;

/// One run: the configuration, the two processes and the pose listener.
pub(super) struct Run<'a> {
    pub(super) args: &'a ReplayArgs,
    pub(super) base: &'a SystemConfig,
    pub(super) size: (u32, u32),
    pub(super) fps: f64,
    pub(super) dir: &'a Path,
    pub(super) camera_bin: &'a Path,
    pub(super) vision_bin: &'a Path,
}

/// A child process killed when dropped (after an error).
pub(super) struct Kid(Child);

impl Drop for Kid {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl Run<'_> {
    pub(super) fn go(&self) -> anyhow::Result<ReplayRow> {
        let a = self.args;
        let (w, h) = self.size;
        let name = format!("{w}x{h}-{}fps", self.fps);
        let mut cfg = self.base.clone();
        cfg.system.service_prefix = format!("bench-replay-{}", std::process::id());
        cfg.camera.source = SourceKind::Images;
        cfg.camera.path = Some(self.dir.display().to_string());
        cfg.camera.frame_rate_hz = self.fps;
        cfg.camera.intrinsics = intrinsics_for(self.size);
        cfg.camera.intrinsics_file = None;
        cfg.camera.field_only = false;
        if let Some(c) = a.camera_cpu {
            cfg.processes.camera.cpu = Some(c);
        }
        if let Some(c) = a.vision_cpu {
            cfg.processes.vision.cpu = Some(c);
        }
        if let Some(p) = a.priority {
            for proc in [&mut cfg.processes.camera, &mut cfg.processes.vision] {
                proc.priority = Some(p);
                proc.lock_memory = true;
            }
        }
        let cfg_path = a.out.join(format!("{name}.toml"));
        let text = cfg.to_toml();
        SystemConfig::from_toml_str(&text, &cfg_path.display().to_string())?;
        std::fs::write(&cfg_path, text)?;
        let prefix = cfg.system.service_prefix.as_str();

        let node = sipc::node("bench-replay")?;
        let poses = sipc::poses(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(|e| sipc::IpcError::new(prefix, "cannot create pose subscriber", e))?;
        let pose_events = sipc::listener(&node, prefix, sipc::names::POSES)?;

        let vision_log = a.out.join(format!("{name}-vision.log"));
        let mut vision = Kid(spawn(self.vision_bin, &cfg_path, &[], &vision_log)?);
        wait_for_line(
            &mut vision.0,
            &vision_log,
            "estimator on",
            Duration::from_secs(20),
        )
        .context("servo-vision did not start")?;
        let frames = (self.fps * a.duration_s).round().max(1.0) as u64;
        let camera_log = a.out.join(format!("{name}-camera.log"));
        let mut extra = vec!["--frames".to_string(), frames.to_string()];
        if !a.no_preload {
            extra.push("--preload".into());
        }
        let mut camera = Kid(spawn(self.camera_bin, &cfg_path, &extra, &camera_log)?);

        let mut seen: Vec<PoseSampleV1> = Vec::with_capacity(frames as usize + 16);
        let drain = |seen: &mut Vec<PoseSampleV1>| -> anyhow::Result<()> {
            while let Some(s) = poses
                .receive()
                .map_err(|e| sipc::IpcError::new(prefix, "cannot receive a pose", e))?
            {
                seen.push(*s);
            }
            Ok(())
        };
        // Generous: decoding large images before the first frame takes seconds on this box. A
        // camera still running then (one that cannot keep the rate) is stopped and counted.
        let camera_deadline = Instant::now() + Duration::from_secs_f64(a.duration_s * 2.0 + 30.0);
        let mut stopped_early = false;
        let camera_status = loop {
            sipc::wait(&pose_events, Duration::from_millis(50))?;
            drain(&mut seen)?;
            if let Some(st) = camera.0.try_wait()? {
                break st;
            }
            if Instant::now() > camera_deadline && !stopped_early {
                eprintln!(
                    "servo bench: servo-camera had not sent {frames} frames after {:.0} s; stopping it",
                    a.duration_s * 2.0 + 30.0
                );
                // SAFETY: plain kill(2) on our own child.
                unsafe { libc::kill(camera.0.id() as i32, libc::SIGTERM) };
                stopped_early = true;
            }
            if let Some(st) = vision.0.try_wait()? {
                bail!("servo-vision exited early ({st}; {})", vision_log.display());
            }
        };
        if !camera_status.success() {
            bail!(
                "servo-camera failed ({camera_status}): {}",
                last_lines(&camera_log)
            );
        }
        // The last frames' poses: until none came for 300 ms.
        let mut quiet_since = Instant::now();
        while quiet_since.elapsed() < Duration::from_millis(300) {
            let before = seen.len();
            sipc::wait(&pose_events, Duration::from_millis(50))?;
            drain(&mut seen)?;
            if seen.len() > before {
                quiet_since = Instant::now();
            }
        }
        // SAFETY: plain kill(2) on our own child.
        unsafe { libc::kill(vision.0.id() as i32, libc::SIGTERM) };
        let vision_status = vision.0.wait()?;
        let cam = read_counts(&camera_log, "frames published,")
            .with_context(|| format!("no closing line in {}", camera_log.display()))?;
        let vis = read_counts(&vision_log, "stale frames skipped").with_context(|| {
            format!(
                "no closing line in {} ({vision_status})",
                vision_log.display()
            )
        })?;
        let mut row = summarise(&seen)?;
        row.fps = self.fps;
        row.width = w;
        row.height = h;
        row.preload = !a.no_preload;
        row.camera_stopped_early = stopped_early;
        row.priority = cfg.processes.vision.priority;
        row.sent = cam.first().copied().unwrap_or(0);
        row.camera_overruns = cam.get(1).copied().unwrap_or(0);
        row.processed = vis.first().copied().unwrap_or(0);
        row.rejected = vis.get(2).copied().unwrap_or(0);
        row.stale_skipped = vis.get(3).copied().unwrap_or(0);
        row.dropped = row.sent.saturating_sub(row.processed);
        Ok(row)
    }
}

pub(super) fn spawn(bin: &Path, cfg: &Path, extra: &[String], log: &Path) -> anyhow::Result<Child> {
    let log_file =
        std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    Command::new(bin)
        .arg("--config")
        .arg(cfg)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file)
        .spawn()
        .with_context(|| format!("cannot start {}", bin.display()))
}

/// Waits until the process's log holds `needle` (or the process exits, or `timeout`).
pub(super) fn wait_for_line(
    child: &mut Child,
    log: &Path,
    needle: &str,
    timeout: Duration,
) -> anyhow::Result<()> {
    let start = Instant::now();
    loop {
        if std::fs::read_to_string(log).is_ok_and(|t| t.contains(needle)) {
            return Ok(());
        }
        if let Some(st) = child.try_wait()? {
            bail!("it exited ({st}): {}", last_lines(log));
        }
        if start.elapsed() > timeout {
            bail!("no {needle:?} in {} within {timeout:?}", log.display());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub(super) fn last_lines(log: &Path) -> String {
    let t = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = t.lines().collect();
    lines[lines.len().saturating_sub(3)..].join(" | ")
}

/// The numbers of the last line of `log` that contains `marker`, in order.
pub fn read_counts(log: &Path, marker: &str) -> Option<Vec<u64>> {
    let t = std::fs::read_to_string(log).ok()?;
    t.lines().rev().find(|l| l.contains(marker)).map(numbers_in)
}

/// The unsigned integers in a line, in order (`servo-camera: 2000 frames published, 3 overruns`
/// gives 2000 and 3).
pub fn numbers_in(line: &str) -> Vec<u64> {
    line.split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .filter_map(|w| w.parse().ok())
        .collect()
}

/// Latencies and rate of the pose samples seen.
pub fn summarise(seen: &[PoseSampleV1]) -> anyhow::Result<ReplayRow> {
    let mut vis = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
    let mut cap = vis.clone();
    let mut tr = vis.clone();
    let mut camera = vis.clone();
    for s in seen {
        vis.record(s.publish_ns.saturating_sub(s.frame_receive_ns).max(1))?;
        cap.record(s.publish_ns.saturating_sub(s.capture_ns).max(1))?;
        tr.record(s.frame_receive_ns.saturating_sub(s.frame_publish_ns).max(1))?;
        camera.record(s.frame_publish_ns.saturating_sub(s.capture_ns).max(1))?;
    }
    let us = |h: &Histogram<u64>, q: f64| {
        if h.is_empty() {
            0.0
        } else {
            h.value_at_quantile(q) as f64 / 1e3
        }
    };
    let achieved_fps = match (seen.first(), seen.last()) {
        (Some(a), Some(b)) if b.frame_publish_ns > a.frame_publish_ns => {
            (b.frame_sequence.saturating_sub(a.frame_sequence)) as f64
                / ((b.frame_publish_ns - a.frame_publish_ns) as f64 * 1e-9)
        }
        _ => 0.0,
    };
    let mut first_missing = Vec::new();
    for pair in seen.windows(2) {
        let (a, b) = (pair[0].frame_sequence, pair[1].frame_sequence);
        first_missing.extend((a + 1..b).take(10 - first_missing.len()));
        if first_missing.len() >= 10 {
            break;
        }
    }
    Ok(ReplayRow {
        first_missing,
        poses_seen: seen.len() as u64,
        vision_p50_us: us(&vis, 0.5),
        vision_p99_us: us(&vis, 0.99),
        vision_max_us: if vis.is_empty() {
            0.0
        } else {
            vis.max() as f64 / 1e3
        },
        capture_to_pose_p50_us: us(&cap, 0.5),
        capture_to_pose_p99_us: us(&cap, 0.99),
        transport_p50_us: us(&tr, 0.5),
        camera_p50_us: us(&camera, 0.5),
        camera_p99_us: us(&camera, 0.99),
        achieved_fps,
        ..Default::default()
    })
}
