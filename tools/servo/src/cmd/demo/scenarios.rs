//! `servo demo --scenario NAME`: the cases a real arm meets that the default demo does not,
//! each a change of the configuration (what the simulated arm and object do, which limit lies
//! on the path) and the targets the run must meet, checked from the run's own records:
//! telemetry.csv read back on its own, valii-sim's count from its true arm, control's summary.
//!
//! - `far-start`: the arm starts 40 mm and 8 degrees from the desired pose.
//! - `joint-limit`: joint 1's range is narrowed to end on the object's path.
//! - `singularity`: the arm starts with its wrist 8 degrees from straight (`theta5`), and the
//!   object turns it towards 0.
//! - `drift`: the arm's actual pose drifts from its commanded one, and the workspace box has an
//!   edge on the object's path.

use anyhow::Context;
use clap::ValueEnum;
use servo_config::{SystemConfig, pose::PoseSpec, scenario::ObjectMotion};
use servo_report::{RunReport, summary::SimulatorSummary};
use servo_supervisor::Run;

/// A case of the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ArmScenario {
    FarStart,
    JointLimit,
    Singularity,
    Drift,
}

/// The camera's motion that brings the far start to the desired pose: 40 mm, 8 degrees.
const FAR_START_MOVE_M: [f64; 3] = [0.023_094, -0.023_094, 0.023_094];
const FAR_START_TURN_DEG: [f64; 3] = [4.618_8, 4.618_8, -4.618_8];
/// The drift scenario's drift, world x, mm/s, and its box edge beyond the start, metres.
const DRIFT_MM_PER_S: f64 = 1.0;
const DRIFT_BOX_EDGE_M: f64 = 0.012;

/// One target and how the run did against it.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub target: String,
    pub pass: bool,
    pub measured: String,
}

fn sine(amplitude: PoseSpec, period_s: [f64; 6]) -> ObjectMotion {
    ObjectMotion::Sine {
        amplitude,
        period_s,
    }
}

impl ArmScenario {
    pub fn name(self) -> &'static str {
        match self {
            Self::FarStart => "far-start",
            Self::JointLimit => "joint-limit",
            Self::Singularity => "singularity",
            Self::Drift => "drift",
        }
    }

    /// The configuration of the case, on top of `cfg`.
    pub fn apply(self, cfg: &mut SystemConfig) {
        let sc = &mut cfg.scenario;
        // No scripted steps of the desired pose: each case is about the arm.
        sc.desired_steps.clear();
        sc.duration_s = 25.0;
        sc.motion_start_s = 3.0;
        sc.object_start = cfg.control.desired;
        match self {
            Self::FarStart => {
                // The object starts where the camera's 40 mm / 8 degree move puts the desired
                // pose: C_H_O(0) = M * C_H_O(desired).
                let m = servo_geometry::transform_deg(FAR_START_MOVE_M, FAR_START_TURN_DEG);
                let d = cfg.control.desired;
                let start = m * servo_geometry::transform_deg(d.translation_m, d.rotation_deg);
                let (t, r) = servo_geometry::parts(&start);
                sc.object_start = PoseSpec::new(
                    [t[0], t[1], t[2]],
                    [r[0].to_degrees(), r[1].to_degrees(), r[2].to_degrees()],
                );
                // A slow motion once the arm has arrived, to track.
                sc.motion_start_s = 8.0;
                sc.motion = sine(
                    PoseSpec::new([0.005, 0.005, 0.0], [1.0, 0.0, 0.0]),
                    [8.0, 10.0, 12.0, 8.0, 10.0, 12.0],
                );
            }
            Self::JointLimit => {
                // Joint 1 may not go below -1 degree (the arm starts at 0): the object swings
                // 30 mm each way across it.
                cfg.safety.joint_limits_deg[0] = [-1.0, 160.0];
                cfg.safety.joint_margin_deg = 0.5;
                sc.motion = sine(
                    PoseSpec::new([0.0, 0.03, 0.0], [0.0; 3]),
                    [8.0, 8.0, 8.0, 8.0, 8.0, 8.0],
                );
            }
            Self::Singularity => {
                cfg.simulator.start_joints_deg[4] = 8.0;
                sc.motion = sine(
                    PoseSpec::new([0.0; 3], [6.0, 6.0, 0.0]),
                    [8.0, 8.0, 8.0, 8.0, 8.0, 8.0],
                );
            }
            Self::Drift => {
                // Short enough that the corrections against the drift stay inside the totals.
                sc.duration_s = 20.0;
                cfg.simulator.drift_mm_per_s = [DRIFT_MM_PER_S, 0.0, 0.0];
                // The object swings 25 mm in world x; the box's edge is 12 mm out.
                sc.motion = sine(
                    PoseSpec::new([0.025, 0.0, 0.0], [0.0; 3]),
                    [8.0, 8.0, 8.0, 8.0, 8.0, 8.0],
                );
                let start =
                    servo_kinematics::fk(&cfg.simulator.start_joints_deg.map(f64::to_radians));
                cfg.safety.workspace_max_m[0] = start.translation.vector.x + DRIFT_BOX_EDGE_M;
            }
        }
    }

    /// The targets, against what the run recorded.
    pub fn check(self, run: &Run, report: &RunReport) -> anyhow::Result<Vec<Check>> {
        let sim: SimulatorSummary =
            servo_report::read_json(&run.out.join(servo_supervisor::SIM_SUMMARY_FILE))
                .context("the simulator's summary")?;
        let safety = report.safety.unwrap_or_default();
        let holds = safety.holds;
        let mut checks = Vec::new();
        let mut add = |target: &str, pass: bool, measured: String| {
            checks.push(Check {
                target: target.to_string(),
                pass,
                measured,
            })
        };
        add(
            "ALTER ran to the end of the run",
            report.failure.is_none() && report.alter_ended_by != Some(servo_report::EndedBy::Error),
            format!(
                "ended by {:?}, failure {:?}",
                report.alter_ended_by, report.failure
            ),
        );
        match self {
            Self::FarStart => {
                let (mm, deg) = max_change(run)?;
                let cfg = &run.cfg.safety;
                add(
                    "no tick-to-tick change of the correction above the limit",
                    mm <= cfg.max_step_change_mm + 1e-6 && deg <= cfg.max_step_change_deg + 1e-6,
                    format!(
                        "largest change {mm:.3} mm {deg:.3} deg (limit {} mm {} deg), from telemetry.csv",
                        cfg.max_step_change_mm, cfg.max_step_change_deg
                    ),
                );
                let armed = run.seen.armed_at_s.unwrap_or(f64::NAN);
                let (rms_mm, rms_deg, n) = rms_after(run, armed + 10.0);
                add(
                    "tracking within 2 mm / 0.2 degree RMS from 10 s after arming",
                    n > 0 && rms_mm <= 2.0 && rms_deg <= 0.2,
                    format!(
                        "RMS {rms_mm:.2} mm {rms_deg:.3} deg over {n} frames after {:.1} s (armed at {armed:.1} s)",
                        armed + 10.0
                    ),
                );
            }
            Self::JointLimit | Self::Singularity => {
                let a = sim.arm;
                add(
                    "0 ticks past a joint limit or in the singularity, valii-sim's own count",
                    a.ticks_past_joint_limits == 0 && a.ticks_in_singularity == 0,
                    format!(
                        "{} ticks past a joint limit, {} in the singularity; smallest |theta5| {:.2} deg",
                        a.ticks_past_joint_limits,
                        a.ticks_in_singularity,
                        a.min_abs_theta5_deg.unwrap_or(f64::NAN)
                    ),
                );
                let (count, reason) = if self == Self::JointLimit {
                    (holds.joint_limit, "joint_limit")
                } else {
                    (holds.singularity, "singularity")
                };
                add(
                    "every hold counted with its reason",
                    count > 0,
                    format!("holds: {holds:?} (the case's own: {reason} = {count})"),
                );
            }
            Self::Drift => {
                let a = report.arm_pose.unwrap_or_default();
                let rate = a.drift_mm_per_s_max.unwrap_or(f64::NAN);
                add(
                    "drift measured within 10 % of the drift injected",
                    (rate - DRIFT_MM_PER_S).abs() <= 0.1 * DRIFT_MM_PER_S,
                    format!(
                        "{rate:.3} mm/s at most against {DRIFT_MM_PER_S} mm/s injected; drift_mm_max {:.3} mm over {} readings every {} s",
                        a.drift_mm_max.unwrap_or(f64::NAN),
                        a.readings,
                        a.period_s
                    ),
                );
                add(
                    "the workspace box holds the true arm: 0 ticks past it, valii-sim's count",
                    sim.arm.ticks_outside_workspace == 0 && holds.workspace > 0,
                    format!(
                        "{} ticks outside, {} ticks held at the box",
                        sim.arm.ticks_outside_workspace, holds.workspace
                    ),
                );
            }
        }
        Ok(checks)
    }
}

/// The largest change of the correction from one tick to the next, mm and degrees, from
/// telemetry.csv.
fn max_change(run: &Run) -> anyhow::Result<(f64, f64)> {
    let rows = servo_report::telemetry::read_telemetry(&run.out.join("telemetry.csv"))?;
    let mut worst: (f64, f64) = (0.0, 0.0);
    for w in rows.windows(2) {
        let ((t0, r0), (t1, r1)) = (w[0].correction(), w[1].correction());
        let d = |a: [f64; 3], b: [f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        worst.0 = worst.0.max(d(t0, t1) * 1e3);
        worst.1 = worst.1.max(d(r0, r1).to_degrees());
    }
    Ok(worst)
}

/// RMS of the true error over the frames after `from_s`: mm, degrees, frames.
fn rms_after(run: &Run, from_s: f64) -> (f64, f64, usize) {
    let e: Vec<_> = run.seen.errors.iter().filter(|e| e.t_s >= from_s).collect();
    if e.is_empty() {
        return (f64::NAN, f64::NAN, 0);
    }
    let n = e.len() as f64;
    (
        (e.iter().map(|e| e.mm * e.mm).sum::<f64>() / n).sqrt(),
        (e.iter().map(|e| e.deg * e.deg).sum::<f64>() / n).sqrt(),
        e.len(),
    )
}
