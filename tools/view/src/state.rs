//! What the page is sent, as typed messages: the state of the run ten times a second (flags,
//! processes, counters, live latency percentiles, the newest figures) with the plot points
//! since the last one, and the history of points a page opened late starts from.

use std::collections::VecDeque;

use serde::Serialize;
use servo_supervisor::status::ProcessState;

/// One plot point per ALTER tick: `[tick, t_s, measured mm, measured deg, true mm, true deg,
/// step mm, step deg, total mm, total deg]` (true: null without ground truth).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point(
    pub u64,
    pub f64,
    pub f64,
    pub f64,
    pub Option<f64>,
    pub Option<f64>,
    pub f64,
    pub f64,
    pub f64,
    pub f64,
);

/// The plot points of the last minute or so.
#[derive(Debug, Default)]
pub struct Series {
    points: VecDeque<Point>,
}

/// Points kept for a page opened late: 80 s of ticks.
const KEEP_POINTS: usize = 3000;

impl Series {
    pub fn push(&mut self, p: Point) {
        if self.points.len() == KEEP_POINTS {
            self.points.pop_front();
        }
        self.points.push_back(p);
    }

    pub fn all(&self) -> Vec<Point> {
        self.points.iter().copied().collect()
    }
}

/// The safety limits the corrections are drawn against.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    pub step_mm: f64,
    pub step_deg: f64,
    pub total_mm: f64,
    pub total_deg: f64,
}

/// Percentiles of one latency over the last seconds, milliseconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencyRow {
    pub name: &'static str,
    pub what: &'static str,
    pub p50: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
    pub count: u64,
}

/// A latency's samples of the last [`WINDOW_NS`].
#[derive(Debug)]
pub struct Window {
    pub name: &'static str,
    pub what: &'static str,
    samples: VecDeque<(u64, u64)>,
}

/// The span the live percentiles cover.
pub const WINDOW_NS: u64 = 5_000_000_000;

impl Window {
    pub fn new(name: &'static str, what: &'static str) -> Self {
        Self {
            name,
            what,
            samples: VecDeque::new(),
        }
    }

    /// One sample of `value_ns`, taken at `at_ns`.
    pub fn add(&mut self, at_ns: u64, value_ns: u64) {
        self.samples.push_back((at_ns, value_ns));
        while self
            .samples
            .front()
            .is_some_and(|(t, _)| at_ns.saturating_sub(*t) > WINDOW_NS)
        {
            self.samples.pop_front();
        }
    }

    pub fn row(&self, now_ns: u64) -> LatencyRow {
        let v: Vec<u64> = self
            .samples
            .iter()
            .filter(|(t, _)| now_ns.saturating_sub(*t) <= WINDOW_NS)
            .map(|(_, v)| *v)
            .collect();
        let p = servo_supervisor::monitor::percentiles_us(&v);
        let ms = |x: Option<f64>| x.map(|us| us * 1e-3);
        LatencyRow {
            name: self.name,
            what: self.what,
            p50: ms(p.as_ref().and_then(|p| p.p50)),
            p99: ms(p.as_ref().and_then(|p| p.p99)),
            max: ms(p.as_ref().and_then(|p| p.max)),
            count: v.len() as u64,
        }
    }
}

/// Counters since the start of the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Counters {
    pub ticks: u64,
    pub missed_replies: u64,
    pub pose_samples: u64,
    pub rejected_frames: u64,
    pub hold_ticks: u64,
    pub clip_ticks: u64,
    pub outlier_ticks: u64,
    pub arm_limit_ticks: u64,
    /// Frames the camera's driver dropped (the newest frame header's count, V4L2 only).
    pub camera_dropped: u32,
}

/// The link as it can be seen from outside control: the supervisor's count of late replies and,
/// with the simulated VAL II, its own view of ALTER.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Link {
    pub missed_replies: u64,
    /// The newest request said the previous reply was late.
    pub late_now: bool,
    /// The simulator's ALTER state and consecutive misses (None on a real VAL II).
    pub sim_alter_on: Option<bool>,
    pub sim_consecutive_misses: Option<u32>,
    /// The host's own counters of the ALTER link (control's `<prefix>/link`, about once a
    /// second; None until the first).
    pub host: Option<servo_messages::LinkCountersV1>,
}

/// The newest figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Newest {
    pub err_mm: Option<f64>,
    pub err_deg: Option<f64>,
    pub true_mm: Option<f64>,
    pub true_deg: Option<f64>,
    pub step_mm: Option<f64>,
    pub step_deg: Option<f64>,
    pub total_mm: Option<f64>,
    pub total_deg: Option<f64>,
    pub rms_px: Option<f64>,
    /// The newest sample's status (`None`: no sample yet).
    pub pose_status: Option<servo_messages::PoseStatus>,
    pub dots_used: u32,
}

/// ALTER as the page shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlterState {
    /// No request yet.
    NotStarted,
    /// Requests are coming.
    Running,
    /// Requests stopped coming, ALTER not known to be over.
    Silent,
    /// ALTER is over.
    Ended,
}

/// The state message, ten times a second.
#[derive(Debug, Clone, Serialize)]
pub struct State {
    pub kind: &'static str,
    pub t_s: f64,
    /// Pages connected to the server now.
    pub pages: u32,
    pub system: String,
    /// In the operator's words: `running`, `not started`, `ended: why`, `no request for 1.2 s`.
    pub alter: String,
    /// What [`State::alter`] says, for the page to colour it.
    pub alter_state: AlterState,
    pub armed: bool,
    pub hold: bool,
    pub hold_reason: String,
    pub clip: bool,
    pub outlier: bool,
    pub arm_limit: bool,
    /// `up`, `restarting`, `down`.
    pub vision: String,
    pub vision_restarts: u32,
    /// Ground truth is published (a synthetic camera): the true error is beside the measured.
    pub truth: bool,
    pub processes: Vec<ProcessState>,
    pub counters: Counters,
    pub link: Link,
    pub latency_ms: Vec<LatencyRow>,
    pub limits: Limits,
    pub newest: Newest,
    /// Plot points since the previous state message.
    pub points: Vec<Point>,
}

/// The first message of a page: every point kept.
#[derive(Debug, Clone, Serialize)]
pub struct History {
    pub kind: &'static str,
    pub points: Vec<Point>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_is_a_json_array_with_null_for_no_truth() {
        let p = Point(3, 0.5, 1.0, 0.1, None, None, 0.2, 0.01, 3.0, 0.3);
        let text = serde_json::to_string(&p).unwrap();
        assert_eq!(text, "[3,0.5,1.0,0.1,null,null,0.2,0.01,3.0,0.3]");
    }

    #[test]
    fn a_window_keeps_five_seconds() {
        let mut w = Window::new("reply", "request to reply");
        for i in 0..100u64 {
            w.add(i * 100_000_000, 1_000_000 + i);
        }
        let r = w.row(99 * 100_000_000);
        assert_eq!(
            r.count, 51,
            "the samples of the last 5 s, both ends included"
        );
        assert!(r.p50.is_some_and(|v| (v - 1.0).abs() < 0.01));
    }
}
