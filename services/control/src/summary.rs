//! `control-summary.json`: what the control process writes at its end, from the real-time
//! thread's counters, the latency logger's summary and what the run left ([`RtEnd`]). Built once,
//! on the main thread, after the real-time thread has been joined.

use std::sync::atomic::{AtomicU64, Ordering};

use servo_report::{AlterEnd, ControlSummary, EndedBy, LatencyMetric};

use crate::rt_loop::RtCounters;
use crate::rt_thread::RtEnd;

/// What the main thread knows of the run besides the counters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunFacts {
    /// The process was told to stop (SIGTERM, SIGINT): the host ended ALTER.
    pub stopped: bool,
    /// From the loop's start to its end, seconds.
    pub duration_s: f64,
    /// The start pose was read with `WHERE`.
    pub from_where: bool,
    /// The start pose was known (read, published by a simulator, or the UDP robot's first
    /// request), not assumed.
    pub start_known: bool,
    /// `link.where_period_s`.
    pub where_period_s: f64,
    /// What took effect of the real-time setup.
    pub rt: servo_report::RtState,
}

/// The summary of a run whose loop ran.
pub fn control_summary(
    end: &RtEnd,
    c: &RtCounters,
    latency: &servo_latency::Summary,
    r: &RunFacts,
) -> ControlSummary {
    let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
    servo_report::ControlSummary {
        alter_end_code: end.alter.code(),
        alter_ended_by: if r.stopped {
            EndedBy::Host
        } else if end.alter == AlterEnd::Clean {
            EndedBy::Controller
        } else {
            EndedBy::Error
        },
        duration_s: r.duration_s,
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
        latency_samples_dropped: latency.dropped,
        latency_ns: latency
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
            min_joint_margin_deg: end.margins.map(|m| m.min_joint_margin_deg),
            min_abs_theta5_deg: end.margins.map(|m| m.min_abs_theta5_deg),
        },
        arm_pose: servo_report::ArmPose {
            source: if r.from_where || end.drift.readings > 0 {
                servo_report::ArmPoseSource::Controller
            } else if r.start_known {
                servo_report::ArmPoseSource::Simulator
            } else {
                servo_report::ArmPoseSource::None
            },
            readings: u64::from(r.start_known) + end.drift.readings,
            drift_mm_max: (end.drift.readings > 0).then_some(end.drift.max_m * 1e3),
            drift_deg_max: (end.drift.readings > 0).then_some(end.drift.max_rad.to_degrees()),
            drift_mm_per_s_max: (end.drift.readings > 0).then_some(end.drift.max_rate_m_s * 1e3),
            unanswered: end.unanswered,
            tool_mismatches: end.drift.tool_mismatches,
            period_s: r.where_period_s,
        },
        rt: r.rt,
        link: end.link,
    }
}
