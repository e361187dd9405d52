//! `servo bench budget`: the latency budget of a `servo demo` run as a picture (`budget.png`),
//! from its `report.json` (`latency_us`) and its configuration (tick, deadline margin, baud):
//!
//! - the pose path from the capture: camera (capture to published), frame transport, vision
//!   (received to pose published), each starting where the one before ends at p50; then the
//!   measured capture-to-pose and the pose's age when a tick used it, from the capture;
//! - the ALTER link from the request's first byte: the request on the wire, the control
//!   process's request-to-reply time, the reply on the wire (8N1 at the configured baud);
//!
//! against the tick and the reply deadline. Also printed as a table.
//!
//! Not real-time code: it allocates and blocks freely.

use std::{path::PathBuf, process::ExitCode};

use anyhow::bail;
use clap::Args;
use servo_report::{LatencyUs, RunReport};

use super::tick::{REPLY_WIRE_BYTES, REQUEST_WIRE_BYTES, wire_us};
use crate::plots::{self, BudgetBar};

#[derive(Debug, Args)]
pub struct BudgetArgs {
    /// A `servo demo` run's report.json.
    #[arg(long, default_value = "out/demo/report.json")]
    pub report: PathBuf,
    /// The run's configuration [default: config.toml beside the report, else the embedded one].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The picture to write [default: budget.png beside the report].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The bars of the budget from `latency_us` of a report (stages missing there are left out).
pub fn bars(report: &RunReport, baud: u32) -> Vec<BudgetBar> {
    let l = &report.latency_us;
    // p50 and p99 of a stage, ms (none where the run did not measure it).
    let ms = |v: Option<LatencyUs>| -> Option<(f64, f64)> {
        let v = v?;
        Some((v.p50? / 1e3, v.p99? / 1e3))
    };
    let mut out = Vec::new();
    let mut push = |label: &str, start: f64, (p50, p99): (f64, f64), link: bool| {
        out.push(BudgetBar {
            label: label.to_string(),
            start_ms: start,
            p50_ms: p50,
            p99_ms: p99,
            link,
        });
        start + p50
    };
    let mut t = 0.0;
    for (v, label) in [
        (l.camera_readout, "camera: capture -> published"),
        (Some(l.frame_transport), "frame transport -> vision"),
        (l.vision_processing, "vision: frame -> pose published"),
    ] {
        if let Some(v) = ms(v) {
            t = push(label, t, v, false);
        }
    }
    if let Some(v) = ms(Some(l.vision)) {
        push("capture -> pose published", 0.0, v, false);
    }
    if let Some(v) = ms(Some(l.pose_age)) {
        push("pose age: capture -> used by a tick", 0.0, v, false);
    }
    let (req, rep) = (
        wire_us(REQUEST_WIRE_BYTES, baud) / 1e3,
        wire_us(REPLY_WIRE_BYTES, baud) / 1e3,
    );
    let mut t = push(
        &format!("request on the wire ({REQUEST_WIRE_BYTES} B)"),
        0.0,
        (req, req),
        true,
    );
    if let Some(v) = ms(Some(l.reply)) {
        t = push("control: request -> reply written", t, v, true);
    }
    push(
        &format!("reply on the wire ({REPLY_WIRE_BYTES} B)"),
        t,
        (rep, rep),
        true,
    );
    out
}

/// Draws the budget of a run's `report` (named `source` in the title) with its configuration
/// into `out` (what `servo demo` writes as `budget.png`); returns the bars and the deadline.
pub fn draw(
    report: &RunReport,
    cfg: &servo_config::SystemConfig,
    source: &str,
    out: &std::path::Path,
) -> anyhow::Result<(Vec<BudgetBar>, f64)> {
    let p = &cfg.link.profile;
    let deadline = p.tick_ms - p.deadline_margin_ms;
    let bars = bars(report, p.baud);
    let title = format!(
        "latency budget: {} ms tick, {} baud (from {source})",
        p.tick_ms, p.baud
    );
    plots::budget(out, &title, &bars, p.tick_ms, deadline)?;
    Ok((bars, deadline))
}

pub fn budget(a: BudgetArgs) -> anyhow::Result<ExitCode> {
    let report: RunReport = servo_report::read_json(&a.report)?;
    if report.latency_us == servo_report::LatencyReport::default() {
        bail!(
            "{}: no latency_us (not a servo demo report?)",
            a.report.display()
        );
    }
    let dir = a.report.parent().map(PathBuf::from).unwrap_or_default();
    let beside = dir.join("config.toml");
    let cfg_path = a.config.or_else(|| beside.exists().then_some(beside));
    let cfg = servo_config::SystemConfig::load(cfg_path.as_deref())?;
    let out = a.out.unwrap_or_else(|| dir.join("budget.png"));
    let source = a.report.display().to_string();
    let (bars, deadline) = draw(&report, &cfg, &source, &out)?;
    let p = &cfg.link.profile;
    println!(
        "{:<40} {:>9} {:>9} {:>9}",
        "stage", "start_ms", "p50_ms", "p99_ms"
    );
    for b in &bars {
        println!(
            "{:<40} {:>9.3} {:>9.3} {:>9.3}",
            b.label, b.start_ms, b.p50_ms, b.p99_ms
        );
    }
    println!(
        "tick {} ms, deadline {deadline} ms after the request; picture: {}",
        p.tick_ms,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report() -> RunReport {
        from(serde_json::json!({"latency_us": {
            "camera_readout": {"p50": 580.0, "p99": 640.0},
            "frame_transport": {"p50": 40.0, "p99": 180.0},
            "vision_processing": {"p50": 140.0, "p99": 320.0},
            "vision": {"p50": 770.0, "p99": 1080.0},
            "pose_age": {"p50": 6000.0, "p99": 10700.0},
            "reply": {"p50": 30.0, "p99": 150.0},
        }}))
    }

    fn from(v: serde_json::Value) -> RunReport {
        serde_json::from_value(v).expect("a report")
    }

    #[test]
    fn stages_follow_each_other_at_p50_and_the_wire_is_timed_at_the_baud() {
        let b = bars(&report(), 38400);
        let labels: Vec<&str> = b.iter().map(|x| x.label.as_str()).collect();
        assert_eq!(b.len(), 8, "{labels:?}");
        assert_eq!((b[1].start_ms, b[2].start_ms), (0.58, 0.62));
        assert_eq!((b[2].p50_ms, b[2].p99_ms), (0.14, 0.32));
        assert_eq!(b[4].start_ms, 0.0);
        // 18 bytes at 38400 baud: 4.6875 ms; the reply is written 0.03 ms after it arrives.
        assert!((b[5].p50_ms - 4.6875).abs() < 1e-9 && b[5].link);
        assert!((b[6].start_ms - 4.6875).abs() < 1e-9);
        assert!((b[7].start_ms - 4.7175).abs() < 1e-9);
        assert!((b[7].p99_ms - 26.0 * 10.0 / 38400.0 * 1e3).abs() < 1e-6);
    }

    #[test]
    fn missing_stages_are_left_out() {
        let b = bars(
            &from(serde_json::json!({"latency_us": {"reply": {"p50": 30.0}}})),
            38400,
        );
        // Only the two wire bars: a reply without p99 is not drawn.
        assert_eq!(b.len(), 2, "{b:?}");
    }

    #[test]
    fn the_picture_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("budget.png");
        plots::budget(&p, "test", &bars(&report(), 38400), 28.0, 26.0).unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 1000);
    }
}
