//! The run report (`report.json`, a [`RunReport`]) built from what a [`Run`] saw and the
//! processes' own typed summaries, and the ground truth of every frame (`truth.csv`).

use anyhow::Context;
use servo_report::{ControlSummary, Misses, RunReport, SafetyReport};

use crate::{
    misses::attribute_run, monitor::percentiles_us, run::Run, supervisor::CONTROL_SUMMARY_FILE,
};

/// The report of `run`. Control's figures are missing (`None`) when it wrote no summary.
pub fn build(run: &Run) -> RunReport {
    let cfg = &run.cfg;
    let ctl = match servo_report::read_json::<ControlSummary>(&run.out.join(CONTROL_SUMMARY_FILE)) {
        Ok(c) => Some(c),
        Err(e) => {
            eprintln!("servo: no control summary: {e}");
            None
        }
    };
    let tracking =
        crate::tracking::tracking(&run.seen.errors, &run.scenario, run.cfg.scenario.duration_s);
    let kills = run.kill_times();
    // Through each vision fault, beside the steady state: only with the camera's ground truth.
    let outages = (!run.seen.errors.is_empty()).then(|| {
        let end_s = run
            .seen
            .errors
            .last()
            .map_or(run.cfg.scenario.duration_s, |e| e.t_s + 1e-9);
        crate::tracking::outages(
            &run.seen.errors,
            &run.vision_faults(),
            tracking.from_s,
            end_s,
        )
    });
    let misses = match attribute_run(&run.out, cfg) {
        Ok(Some((ticks, by_cause))) => Some(Misses { by_cause, ticks }),
        Ok(None) => None,
        Err(e) => {
            eprintln!("servo: missed replies not attributed: {e:#}");
            None
        }
    };
    let mut report = RunReport {
        duration_s: run.duration_s,
        misses,
        pose_samples: run.seen.pose_samples,
        rejected_frames: run.seen.rejected_frames,
        vision_restarts: run.vision_restarts,
        vision_kills: kills.len(),
        poses_back_after_kill_s: kills
            .iter()
            .map(|k| run.poses_back_after(*k).map(|t| t - k))
            .collect(),
        max_step_mm: run.seen.max_step_m * 1e3,
        max_step_deg: run.seen.max_step_rad.to_degrees(),
        // Per tick of the backend's tick (the same speeds as `[safety]` states at 28 ms).
        step_limit_mm: cfg.tick_safety().max_step_mm,
        step_limit_deg: cfg.tick_safety().max_step_deg,
        tracking,
        outages,
        controller: format!("{:?}", cfg.control.controller),
        safety: Some(SafetyReport {
            ramp_in_s: cfg.safety.ramp_in_s,
            max_step_change_mm: cfg.tick_safety().max_step_change_mm,
            max_step_change_deg: cfg.tick_safety().max_step_change_deg,
            ..SafetyReport::default()
        }),
        ..RunReport::default()
    };
    report.take_control(ctl.as_ref());
    // The camera writes it into the run's own folder (`SERVO_RUN_DIR`, `<out>/run`).
    report.camera = servo_report::read_json(
        &run.out
            .join("run")
            .join(crate::supervisor::CAMERA_SUMMARY_FILE),
    )
    .ok();
    crate::backend::backend(cfg.link.robot).take_summary(&run.out, &mut report);
    report.latency_us.camera_readout = percentiles_us(&run.seen.camera_ns);
    report.latency_us.vision_processing = percentiles_us(&run.seen.vision_processing_ns);
    report.failure = crate::verdict::failure(run, &report);
    report
}

/// Writes `report.json` and `truth.csv` into the run's folder.
pub fn write(run: &Run, report: &RunReport) -> anyhow::Result<()> {
    let path = run.out.join("report.json");
    servo_report::write_json(&path, report)
        .with_context(|| format!("writing {}", path.display()))?;
    // The ground truth of every frame, for scoring with other tools.
    let mut truth = String::from(
        "t_s,cx_m,cy_m,cz_m,crx_rad,cry_rad,crz_rad,gx_m,gy_m,gz_m,grx_rad,gry_rad,grz_rad\n",
    );
    for r in &run.seen.truth_rows {
        let cells: Vec<String> = r.iter().map(|v| format!("{v:.9}")).collect();
        truth.push_str(&cells.join(","));
        truth.push('\n');
    }
    let path = run.out.join("truth.csv");
    std::fs::write(&path, truth).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
