//! What the supervisor watches from outside the processes: control telemetry, pose samples and
//! the synthetic camera's ground truth, through the same iceoryx2 services anyone can open.
//! It computes the progress line and the tracking error (the true relative pose against the
//! desired one), never touches the control loop.

use iceoryx2::{node::Node, port::subscriber::Subscriber};

type Ipc = iceoryx2::service::ipc::Service;
use servo_messages::{ControlTelemetryV1, PoseSampleV1, TruthV1, ipc, telemetry_flags};
use servo_scenario::Scenario;

/// One tracking-error sample.
#[derive(Debug, Clone, Copy)]
pub struct ErrorSample {
    pub t_s: f64,
    pub mm: f64,
    pub deg: f64,
}

/// Counters and series gathered over a run.
#[derive(Debug, Default)]
pub struct Observed {
    pub ticks: u64,
    pub last_tick: u64,
    pub pose_samples: u64,
    pub rejected_frames: u64,
    pub errors: Vec<ErrorSample>,
    /// When control's corrections first reached the arm (the first armed tick), run seconds.
    pub armed_at_s: Option<f64>,
    /// Largest correction seen in telemetry: translation (m) and rotation (rad).
    pub max_step_m: f64,
    pub max_step_rad: f64,
    /// Times of pose samples that were ok (run seconds), to find gaps.
    pub ok_pose_times: Vec<f64>,
    /// Reply latencies of the last second, ns.
    pub recent_reply_ns: Vec<u64>,
    pub recent_poses: u64,
    pub holding_ticks: u64,
    /// The newest telemetry sample said control holds.
    pub holding_now: bool,
    /// The newest telemetry sample said control is armed.
    pub armed_now: bool,
    /// Run time of the newest good pose sample, seconds (the target in view).
    pub last_ok_pose_s: Option<f64>,
    /// Requests whose status said the previous reply was late or missing.
    pub missed_replies: u64,
    /// Their ticks (the first 100 000), to tell them from injected link faults.
    pub late_ticks: Vec<u64>,
    /// Per pose sample: capture to frame published (the camera's render or readout), ns.
    pub camera_ns: Vec<u64>,
    /// Per pose sample: frame received by vision to pose published (extraction and pose), ns.
    pub vision_processing_ns: Vec<u64>,
    /// Ground-truth rows: t, true C_H_O (t, r), the gripper pose rendered from (t, r).
    pub truth_rows: Vec<[f64; 13]>,
    /// The newest measured pose error from telemetry (mm, degrees): what control sees, with a
    /// real camera too.
    pub measured_error: Option<(f64, f64)>,
}

pub struct Monitor {
    _node: Node<Ipc>,
    telemetry: Subscriber<Ipc, ControlTelemetryV1, ()>,
    poses: Subscriber<Ipc, PoseSampleV1, ()>,
    truth: Subscriber<Ipc, TruthV1, ()>,
    scenario: Scenario,
    epoch_ns: u64,
    pub seen: Observed,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Monitor")
            .field("seen", &self.seen.ticks)
            .finish_non_exhaustive()
    }
}

impl Monitor {
    pub fn new(prefix: &str, scenario: Scenario, epoch_ns: u64) -> anyhow::Result<Self> {
        let node = ipc::node("supervisor")?;
        let e = |what| move |err| ipc::IpcError::new(prefix, what, err);
        let telemetry = ipc::telemetry(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("telemetry subscriber"))?;
        let poses = ipc::poses(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("pose subscriber"))?;
        let truth = ipc::truth(&node, prefix)?
            .subscriber_builder()
            .create()
            .map_err(e("truth subscriber"))?;
        Ok(Self {
            _node: node,
            telemetry,
            poses,
            truth,
            scenario,
            epoch_ns,
            seen: Observed::default(),
        })
    }

    fn t(&self, ns: u64) -> f64 {
        ns.saturating_sub(self.epoch_ns) as f64 * 1e-9
    }

    /// Takes in everything published since the last call.
    pub fn drain(&mut self) {
        while let Ok(Some(s)) = self.telemetry.receive() {
            let s = *s;
            self.seen.ticks += 1;
            self.seen.last_tick = s.tick;
            let c = s.correction;
            self.seen.max_step_m = self
                .seen
                .max_step_m
                .max((c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt());
            self.seen.max_step_rad = self
                .seen
                .max_step_rad
                .max((c[3] * c[3] + c[4] * c[4] + c[5] * c[5]).sqrt());
            self.seen
                .recent_reply_ns
                .push(s.reply_ns.saturating_sub(s.request_ns));
            // As a distance from the desired pose of the pose's capture, the same figure as the
            // true error.
            let desired = self.scenario.desired_at(self.t(s.pose_capture_ns));
            let (dt, dr) = servo_geometry::error_distance(&s.error, &desired);
            self.seen.measured_error = Some((dt * 1e3, dr.to_degrees()));
            self.seen.holding_now = s.flags & telemetry_flags::HOLDING != 0;
            self.seen.armed_now = s.flags & telemetry_flags::ARMED != 0;
            if self.seen.armed_now && self.seen.armed_at_s.is_none() {
                self.seen.armed_at_s = Some(self.t(s.request_ns));
            }
            if self.seen.holding_now {
                self.seen.holding_ticks += 1;
            }
            if s.flags & telemetry_flags::LATE != 0 {
                self.seen.missed_replies += 1;
                if self.seen.late_ticks.len() < 100_000 {
                    self.seen.late_ticks.push(s.tick);
                }
            }
        }
        while let Ok(Some(s)) = self.poses.receive() {
            self.seen.pose_samples += 1;
            self.seen
                .camera_ns
                .push(s.frame_publish_ns.saturating_sub(s.capture_ns));
            self.seen
                .vision_processing_ns
                .push(s.publish_ns.saturating_sub(s.frame_receive_ns));
            if s.is_ok() {
                self.seen.recent_poses += 1;
                let t = self.t(s.capture_ns);
                self.seen.ok_pose_times.push(t);
                self.seen.last_ok_pose_s = Some(t);
            } else {
                self.seen.rejected_frames += 1;
            }
        }
        while let Ok(Some(s)) = self.truth.receive() {
            let t = self.t(s.capture_ns);
            let (c, g) = (s.c_h_o, s.w_h_g);
            self.seen.truth_rows.push([
                t,
                c.translation[0],
                c.translation[1],
                c.translation[2],
                c.rotation[0],
                c.rotation[1],
                c.rotation[2],
                g.translation[0],
                g.translation[1],
                g.translation[2],
                g.rotation[0],
                g.rotation[1],
                g.rotation[2],
            ]);
            let (dt, dr) =
                servo_geometry::distance(&self.scenario.desired_at(t), &s.c_h_o.to_transform());
            self.seen.errors.push(ErrorSample {
                t_s: t,
                mm: dt * 1e3,
                deg: dr.to_degrees(),
            });
        }
    }

    /// The progress line of the last second, and resets the per-second figures.
    pub fn progress(&mut self, t_s: f64) -> String {
        let missed = self.seen.missed_replies;
        let r = std::mem::take(&mut self.seen.recent_reply_ns);
        let p99 = percentiles_us(&r).and_then(|l| l.p99).unwrap_or(0.0) * 1e-3;
        let poses = std::mem::take(&mut self.seen.recent_poses);
        let error = error_field(self.seen.errors.last(), self.seen.measured_error);
        format!(
            "t={t_s:6.1}s tick={:6} poses={poses:3}/s {error} reply_p99={p99:.3} ms missed={missed}",
            self.seen.last_tick
        )
    }
}

/// The progress line's error: the true one where the synthetic camera publishes its ground
/// truth; otherwise (a real camera) the measured one from telemetry, labelled as such.
pub fn error_field(truth: Option<&ErrorSample>, measured: Option<(f64, f64)>) -> String {
    match (truth, measured) {
        (Some(e), _) => format!("error={:6.2} mm {:5.2} deg", e.mm, e.deg),
        (None, Some((mm, deg))) => format!("measured_error={mm:6.2} mm {deg:5.2} deg"),
        (None, None) => "error=     - mm     - deg".to_string(),
    }
}

/// p50, p99 and max of nanosecond samples, in microseconds.
pub fn percentiles_us(v: &[u64]) -> Option<servo_report::LatencyUs> {
    if v.is_empty() {
        return None;
    }
    // 3 significant digits from 1 ns to 100 s, as the control process's histograms.
    let mut h = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3).ok()?;
    for &x in v {
        h.saturating_record(x.max(1));
    }
    let us = |ns: u64| Some(ns as f64 * 1e-3);
    Some(servo_report::LatencyUs {
        p50: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: None,
        max: us(h.max()),
        count: Some(h.len()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_ground_truth_the_line_shows_the_measured_error_labelled() {
        let truth = ErrorSample {
            t_s: 1.0,
            mm: 1.5,
            deg: 0.25,
        };
        assert_eq!(
            error_field(Some(&truth), Some((9.0, 9.0))),
            "error=  1.50 mm  0.25 deg"
        );
        assert_eq!(
            error_field(None, Some((2.0, 0.5))),
            "measured_error=  2.00 mm  0.50 deg"
        );
        assert!(
            error_field(None, None).contains('-'),
            "no figure is not 0 mm"
        );
    }
}
