//! `report.json`: the supervisor's report of a run (`servo demo`, `servo up`, `servo soak`). Its
//! keys are documented for outside readers (docs/CLOSED_LOOP.md) and stay as they are; inside
//! the project it is built and read only through [`RunReport`].
//!
//! Figures that come from the control process's summary are `None` when control wrote none (it
//! crashed or never started). Keys missing from a file (an older report) read as their
//! defaults, so tools keep reading reports of earlier releases.

use serde::{Deserialize, Serialize};

use crate::misses::{Attribution, MissCounts};
use crate::summary::{
    ArmPose, Coasting, ControlSummary, EndedBy, Holds, HostLinkCounters, LatencyMetric,
    LatencyStats, RtState,
};

/// Percentiles of one latency, microseconds (`None` where nothing was measured).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LatencyUs {
    pub p50: Option<f64>,
    pub p99: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p999: Option<f64>,
    pub max: Option<f64>,
    pub count: Option<u64>,
}

impl LatencyUs {
    /// From a control-summary metric in nanoseconds.
    pub fn from_ns_stats(s: Option<&LatencyStats>) -> Self {
        match s {
            Some(s) => Self {
                p50: Some(s.p50 as f64 * 1e-3),
                p99: Some(s.p99 as f64 * 1e-3),
                p999: Some(s.p999 as f64 * 1e-3),
                max: Some(s.max as f64 * 1e-3),
                count: Some(s.count),
            },
            None => Self::default(),
        }
    }
}

/// The run's latencies, microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LatencyReport {
    pub reply: LatencyUs,
    pub tick_jitter: LatencyUs,
    pub pose_age: LatencyUs,
    pub vision: LatencyUs,
    pub frame_transport: LatencyUs,
    /// Capture to frame published, from the pose samples.
    pub camera_readout: Option<LatencyUs>,
    /// Frame received to pose published, from the pose samples.
    pub vision_processing: Option<LatencyUs>,
}

impl LatencyReport {
    /// The percentiles of one of control's metrics.
    pub fn of(&self, m: LatencyMetric) -> LatencyUs {
        match m {
            LatencyMetric::Reply => self.reply,
            LatencyMetric::TickJitter => self.tick_jitter,
            LatencyMetric::PoseAge => self.pose_age,
            LatencyMetric::Vision => self.vision,
            LatencyMetric::FrameTransport => self.frame_transport,
        }
    }

    fn of_mut(&mut self, m: LatencyMetric) -> &mut LatencyUs {
        match m {
            LatencyMetric::Reply => &mut self.reply,
            LatencyMetric::TickJitter => &mut self.tick_jitter,
            LatencyMetric::PoseAge => &mut self.pose_age,
            LatencyMetric::Vision => &mut self.vision,
            LatencyMetric::FrameTransport => &mut self.frame_transport,
        }
    }
}

/// Tracking error of the true relative pose against the desired one: over the whole scenario
/// after convergence (`from_s` to the end), the worst second of that, and each phase.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Tracking {
    pub rms_mm: f64,
    pub max_mm: f64,
    pub rms_deg: f64,
    pub max_deg: f64,
    pub samples: usize,
    pub from_s: f64,
    /// What the window is, in words.
    pub window: String,
    /// When the error settled after the desired pose's last step (run seconds): the first
    /// instant from which it stays within the convergence band for a second. `None`: never.
    pub converged_s: Option<f64>,
    /// The worst second after convergence (the one-second window of the largest translation
    /// RMS).
    pub worst_second: Option<TrackingWindow>,
    /// The scenario's phases: the step's settling, the converged still part, the start of the
    /// object's motion and the motion after it.
    pub phases: Vec<TrackingWindow>,
}

/// The tracking error over one window of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackingWindow {
    /// What the window is: "step settling", "still", "motion start", "motion", "worst second".
    pub name: String,
    pub from_s: f64,
    pub to_s: f64,
    pub samples: usize,
    pub rms_mm: f64,
    pub max_mm: f64,
    pub rms_deg: f64,
    pub max_deg: f64,
}

/// The tracking error through each vision outage of the run, beside the run's steady state
/// (`report.json`'s `outages`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Outages {
    /// Per vision fault (a kill, stop or restart of vision, a kill of the camera: the demo's
    /// `--kill-vision` and `--stop-vision`, the soak's faults, `servo restart vision`), in time
    /// order.
    pub faults: Vec<OutageWindow>,
    /// The steady state beside them: the tracking after convergence with every fault's window
    /// left out (`name` "steady state"; `from_s`, `to_s` the span it was taken from).
    pub steady_state: TrackingWindow,
}

/// The tracking error of one vision fault's window: from the fault to 1 s after poses came
/// back (after the SIGCONT of a stop), or to the run's end when they never did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OutageWindow {
    /// "kill", "stop", "restart" (vision) or "kill-camera".
    pub kind: String,
    /// The fault, run seconds.
    pub at_s: f64,
    /// A stop's SIGCONT, run seconds (`None` for the other kinds).
    pub cont_s: Option<f64>,
    /// The first good pose after the fault (after the SIGCONT of a stop), run seconds; `None`:
    /// none came.
    pub poses_back_s: Option<f64>,
    /// The end of the window, run seconds.
    pub to_s: f64,
    /// Ground-truth error samples in the window.
    pub samples: usize,
    /// The largest tracking error in the window, millimetres and degrees.
    pub max_mm: f64,
    pub max_deg: f64,
    pub rms_mm: f64,
    pub rms_deg: f64,
}

/// Every missed reply with its cause, when the simulator recorded the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Misses {
    pub by_cause: MissCounts,
    pub ticks: Vec<Attribution>,
}

/// What the safety layer was set to and what it did (`report.json`'s `safety`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SafetyReport {
    pub ramp_in_s: f64,
    pub max_step_change_mm: f64,
    pub max_step_change_deg: f64,
    pub holds: Holds,
    pub min_joint_margin_deg: Option<f64>,
    pub min_abs_theta5_deg: Option<f64>,
    /// Ticks armed, and ticks whose correction's change was limited.
    pub armed_ticks: u64,
    pub change_limited_ticks: u64,
    /// Coasting through vision outages: ticks, coasts and the longest (control's summary).
    pub coasting: Coasting,
}

/// `report.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunReport {
    pub duration_s: f64,
    pub alter_ticks: Option<u64>,
    pub replies: Option<u64>,
    pub missed_replies: Option<u64>,
    /// The same count as `missed_replies` (an older name, kept for outside readers).
    pub late_replies: Option<u64>,
    pub misses: Option<Misses>,
    pub reply_failures: Option<u64>,
    pub pose_samples: u64,
    pub poses_used: Option<u64>,
    pub rejected_frames: u64,
    pub vision_restarts: u32,
    pub vision_kills: usize,
    /// Seconds from each SIGKILL of vision to its next pose (`None`: none came).
    pub poses_back_after_kill_s: Vec<Option<f64>>,
    pub max_step_mm: f64,
    pub max_step_deg: f64,
    pub step_limit_mm: f64,
    pub step_limit_deg: f64,
    pub latency_us: LatencyReport,
    pub tracking: Tracking,
    /// The tracking error through each vision fault, beside the steady state (`None` without
    /// ground truth, a real camera).
    pub outages: Option<Outages>,
    pub rt: Option<RtState>,
    pub link: Option<HostLinkCounters>,
    /// The controller of the run (`control.controller`).
    pub controller: String,
    pub alter_ended_by: Option<EndedBy>,
    /// How ALTER ended, control's code: 0 clean, the VAL II's ALT_ERR code (1 deadline, 2
    /// workspace or joint limit, 3 protocol, 4 link lost), 65535 the link lost for good.
    pub alter_end_code: Option<u16>,
    /// Why the run did not do what it was asked, in the operator's words (the summary's first
    /// line says the same); `None` when it did.
    pub failure: Option<String>,
    /// Arming and the safety layer (`None` without a control summary).
    pub safety: Option<SafetyReport>,
    /// The arm's pose readings (`None` without a control summary).
    pub arm_pose: Option<ArmPose>,
    /// The camera's frames and the frames its driver dropped (`None` without its summary).
    pub camera: Option<crate::CameraSummary>,
    /// With `link.robot = "kuka-rsi"` on the simulator: what `rsi-sim` counted (its summary,
    /// `rsi-sim-summary.json`); absent for the VAL II.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rsi_controller: Option<RsiControllerSummary>,
    /// With `link.robot = "abb-egm"` on the simulator: what `egm-sim` counted (its summary,
    /// `egm-sim-summary.json`); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub egm_controller: Option<EgmControllerSummary>,
}

/// The simulated EGM controller's own count of a run: the part of `egm-sim`'s summary
/// (`egm_sim::SimSummary`, which converts into it) a run's report carries, and the type every
/// reader of that summary reads it with: a field missing or renamed is an error, not a default
/// (egm-sim's tests read what it writes through it). Its replies are timed on its own clock.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EgmControllerSummary {
    pub cycle_ms: u32,
    /// "pose" (position guidance) or "path-correction".
    pub mode: String,
    /// EGMSetupUC's `\CommTimeout`, seconds.
    pub comm_timeout_s: f64,
    pub cycles: u64,
    pub on_time: u64,
    /// Cycles without their reply before the next message left.
    pub late: u64,
    pub no_reply: u64,
    /// Replies that came after their cycle's window.
    pub late_replies: u64,
    pub max_consecutive_late: u64,
    /// Cycles whose set point the controller's speed limit cut.
    pub limited_cycles: u64,
    /// Cycles that ended with mciConvergenceMet.
    pub converged_cycles: u64,
    /// Messages of the other mode's kind (not used by the controller).
    pub wrong_kind: u64,
    /// What each late cycle is put down to.
    pub late_causes: EgmLateCauses,
    /// EGM stopped on the comm timeout.
    pub stopped: bool,
    pub message: String,
    /// Send to on-time reply, on the simulator's clock.
    pub reply_latency: SimPercentiles,
}

/// `egm_sim::LateCauses`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EgmLateCauses {
    pub reply_after_window: u64,
    pub no_reply_in_window: u64,
    pub simulator_sent_late: u64,
}

/// The simulated RSI controller's own count of a run: the part of `rsi-sim`'s summary
/// (`rsi_sim::SimSummary`, which converts into it) a run's report carries, and the type every
/// reader of that summary reads it with: a field missing or renamed is an error, not a default
/// (rsi-sim's tests read what it writes through it). Its replies are timed on its own clock.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RsiControllerSummary {
    pub cycle_ms: u32,
    /// The ETHERNET object's Timeout: late cycles in a row that stop RSI.
    pub timeout: u32,
    pub cycles: u64,
    pub on_time: u64,
    /// Cycles the controller counted late (its `Delay`): no reply, a wrong IPOC, unreadable.
    pub late: u64,
    pub no_reply: u64,
    pub max_consecutive_late: u64,
    /// Cycles whose correction the controller's rate limit cut.
    pub limited_cycles: u64,
    /// RSI stopped: the late cycles in a row reached the Timeout.
    pub stopped: bool,
    pub message: String,
    /// Send to on-time reply, on the simulator's clock.
    pub reply_latency: SimPercentiles,
}

/// Percentiles of a latency in microseconds, as `rsi-sim` and `egm-sim` write them (both
/// simulators' summaries use this type).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimPercentiles {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl SimPercentiles {
    /// From a histogram of nanoseconds (all zero when it is empty).
    pub fn from_ns(h: &hdrhistogram::Histogram<u64>) -> Self {
        if h.is_empty() {
            return Self::default();
        }
        let us = |v: u64| v as f64 / 1000.0;
        Self {
            count: h.len(),
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        }
    }
}

impl RunReport {
    /// The fields that come from control's summary (the safety settings, set before, are kept).
    pub fn take_control(&mut self, c: Option<&ControlSummary>) {
        let Some(c) = c else {
            return;
        };
        self.alter_ticks = Some(c.requests);
        self.replies = Some(c.replies);
        self.missed_replies = Some(c.missed_replies);
        self.late_replies = Some(c.missed_replies);
        self.reply_failures = Some(c.reply_failures);
        self.poses_used = Some(c.poses_used);
        self.rt = Some(c.rt);
        self.link = Some(c.link);
        self.alter_ended_by = Some(c.alter_ended_by);
        self.alter_end_code = Some(c.alter_end_code);
        for m in LatencyMetric::ALL {
            *self.latency_us.of_mut(m) = LatencyUs::from_ns_stats(c.latency_ns.get(&m));
        }
        let s = &c.safety;
        let limits = self.safety.unwrap_or_default();
        self.safety = Some(SafetyReport {
            holds: s.holds,
            min_joint_margin_deg: s.min_joint_margin_deg,
            min_abs_theta5_deg: s.min_abs_theta5_deg,
            armed_ticks: s.armed_ticks,
            change_limited_ticks: s.change_limited_ticks,
            coasting: c.coasting,
            ..limits
        });
        self.arm_pose = Some(c.arm_pose);
    }

    /// No correction above the per-tick limits.
    pub fn within_step_limits(&self) -> bool {
        self.max_step_mm <= self.step_limit_mm + 1e-6
            && self.max_step_deg <= self.step_limit_deg + 1e-6
    }

    /// Misses by cause (zero when the run was not attributed).
    pub fn misses_by_cause(&self) -> Option<MissCounts> {
        self.misses.as_ref().map(|m| m.by_cause)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_keys_are_kept() {
        use serde::de::IgnoredAny;
        let mut r = RunReport {
            poses_back_after_kill_s: vec![Some(0.3), None],
            ..Default::default()
        };
        r.latency_us.camera_readout = Some(LatencyUs {
            p50: Some(1.0),
            ..Default::default()
        });
        let text = serde_json::to_string(&r).unwrap();
        // The documented keys, as an outside reader takes them: each must be there (an
        // `IgnoredAny` field is required), whatever its value.
        #[derive(serde::Deserialize)]
        #[allow(dead_code)]
        struct Documented {
            duration_s: IgnoredAny,
            alter_ticks: IgnoredAny,
            replies: IgnoredAny,
            missed_replies: IgnoredAny,
            late_replies: IgnoredAny,
            reply_failures: IgnoredAny,
            pose_samples: IgnoredAny,
            poses_used: IgnoredAny,
            rejected_frames: IgnoredAny,
            vision_restarts: IgnoredAny,
            vision_kills: IgnoredAny,
            poses_back_after_kill_s: Vec<Option<f64>>,
            max_step_mm: IgnoredAny,
            max_step_deg: IgnoredAny,
            step_limit_mm: IgnoredAny,
            step_limit_deg: IgnoredAny,
            latency_us: IgnoredAny,
            tracking: IgnoredAny,
            rt: IgnoredAny,
            link: IgnoredAny,
            controller: IgnoredAny,
            alter_ended_by: IgnoredAny,
            failure: IgnoredAny,
            safety: IgnoredAny,
            arm_pose: IgnoredAny,
            camera: IgnoredAny,
        }
        let d: Documented = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("report.json lost a documented key: {e}"));
        // A vision kill with no pose after it is null, as before.
        assert_eq!(d.poses_back_after_kill_s, [Some(0.3), None]);
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let back: RunReport = serde_json::from_value(v).unwrap();
        assert_eq!(back, r);
    }
}
