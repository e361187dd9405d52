//! A scripted VAL II and camera for driving `RtLoop` on a virtual clock, without processes
//! (shared by `rt_loop_safety.rs` and `rt_loop_link.rs`).
//!
//! The fake link delivers a request every 28 ms and does what the [`Setup`] says: flags a
//! request late (the controller applied nothing of the reply before it), fails a reply, answers
//! a WHERE with the real arm's pose, sets the operator's arming request before a request, ends
//! ALTER with a code, loses the link, or goes silent. The camera publishes the object's pose as
//! seen from the real arm (which follows the replies the link accepted), with outages, outliers
//! and bad frames. Every reply the loop wrote is kept, with the telemetry rows and counters.
//!
//! The fake can also keep the loop's thread off its core for a span ([`Setup::hog`]: a task
//! of higher priority on its core): a wait that ends inside it ends at its end.
//!
//! The fake runs on the loop's thread and allocates nothing while it runs (everything is
//! preallocated), so the allocation count ([`Run::allocations`]) is the loop's. It is counted
//! by `servo_alloc_count::allocations_in`, which sees allocations only through the
//! [`Counting`] global allocator installed below: every test binary that includes this module
//! gets real counts (and must not install a global allocator of its own); without `Counting`
//! installed, `allocations_in` — and so `Run::allocations` — is always 0.
#![allow(dead_code)]

use std::cell::{Cell, RefCell};
use std::rc::Rc;
use std::sync::{
    Arc,
    atomic::{AtomicBool, Ordering},
};

use servo_alloc_count::{Counting, allocations_in};
use servo_config::SystemConfig;
use servo_control::{
    ControlCore, WorldCorrection,
    arm_guard::ArmMargins,
    arm_pose::DriftStats,
    arming::ArmRequest,
    rt_loop::{AlterLink, ArmAnswer, LinkInput, RtCounters, RtLoop, RtMetrics, RtParts},
};
use servo_geometry::{Transform, transform};
use servo_latency::{LatencyLogBuilder, MetricSpec};
use servo_messages::{
    ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1, PoseStatus, PoseV1,
};
use servo_report::AlterEnd;

/// Counts the allocations of the current thread (the loop runs on the test's own thread), for
/// [`Run::allocations`]; installed here so that every binary using the harness counts.
#[global_allocator]
static GLOBAL: Counting = Counting;

pub const MS: u64 = 1_000_000;
pub const TICK: u64 = 28 * MS;
/// The loop's handling of a request, on the virtual clock.
pub const HANDLING: u64 = MS / 20;
/// The first request's arrival.
pub const FIRST: u64 = 1_000 * MS;
/// A pose's capture before the request it is used for.
pub const CAPTURE_BEFORE: u64 = 10 * MS;
/// A reply lands at the next tick and the arm follows it this late.
pub const ARM_LAG: u64 = 8 * MS;

/// The embedded configuration's hand-eye transform and desired pose.
pub const HAND_EYE_M: [f64; 3] = [0.0, 0.0, 0.05];
pub const DESIRED_M: [f64; 3] = [0.0, 0.0, 0.6];

/// How the link ends once the scripted requests are over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// ALTER ended by the controller with this code (0: cleanly).
    Code(u16),
    /// The link went down.
    Lost,
    /// Nothing more ever comes.
    Silent,
}

/// What the run is made of.
pub struct Setup {
    pub cfg: SystemConfig,
    pub requests: u64,
    /// The start pose given to the loop (its model of the arm).
    pub start: Transform,
    /// The real arm starts this far (world, metres) from `start`: the drift a reading shows.
    pub drift_m: [f64; 3],
    /// The object's world pose at a time (virtual seconds); `None`: no camera at all.
    pub object: Option<Box<dyn Fn(f64) -> Transform>>,
    /// No pose captured inside these spans (virtual ns).
    pub outages: Vec<(u64, u64)>,
    /// The pose published before request `k` is the true one times this (camera frame).
    pub outliers: Vec<(u64, Transform)>,
    /// The sample published before request `k` is a rejected frame.
    pub bad_frames: Vec<u64>,
    /// A pose before every `publish_every`-th request only (1: every request).
    pub publish_every: u64,
    pub armed: bool,
    /// Before request `k` the operator arms (true) or disarms (false).
    pub arm_commands: Vec<(u64, bool)>,
    /// Request `k` says the reply before it missed its cycle; the controller applied nothing.
    pub late: Vec<u64>,
    /// The reply to request `k` cannot be written.
    pub reply_fails: Vec<u64>,
    /// WHERE is answered this many requests after it was asked; `None`: never.
    pub where_after: Option<u64>,
    /// The link cannot send WHERE at these asks (0-based count of asks).
    pub ask_fails: Vec<u64>,
    /// An answer nobody asked for comes with request `k`.
    pub unasked_answer_at: Option<u64>,
    pub end: End,
    /// The stop flag is set while the reply to request `k` is written.
    pub stop_at: Option<u64>,
    /// Terminal text comes before request `k`.
    pub other_before: Vec<u64>,
    /// The wire tick of the first request.
    pub first_tick: u16,
    /// The loop's thread cannot run inside this span (virtual ns, end excluded): a wait that
    /// ends inside it ends at its end; `None`: always runs.
    pub hog: Option<(u64, u64)>,
}

impl Setup {
    /// The embedded configuration without WHERE and without the scripted desired steps, no
    /// camera, automatic arming, ALTER ended cleanly after `requests`.
    pub fn new(requests: u64) -> Self {
        let mut cfg = SystemConfig::embedded();
        cfg.link.where_period_s = 0.0;
        cfg.scenario.desired_steps.clear();
        Self {
            cfg,
            requests,
            start: Transform::identity(),
            drift_m: [0.0; 3],
            object: None,
            outages: Vec::new(),
            outliers: Vec::new(),
            bad_frames: Vec::new(),
            publish_every: 1,
            armed: true,
            arm_commands: Vec::new(),
            late: Vec::new(),
            reply_fails: Vec::new(),
            where_after: None,
            ask_fails: Vec::new(),
            unasked_answer_at: None,
            end: End::Code(0),
            stop_at: None,
            other_before: Vec::new(),
            first_tick: 0,
            hog: None,
        }
    }

    /// With a camera on an object whose world pose is `object(t)`.
    pub fn seeing(requests: u64, object: impl Fn(f64) -> Transform + 'static) -> Self {
        let mut s = Self::new(requests);
        s.object = Some(Box::new(object));
        s
    }
}

/// The object where the camera on the gripper at `gripper` sees it at the desired pose, moved
/// by `offset` in the world.
pub fn object_for(gripper: Transform, offset: Transform) -> Transform {
    offset * gripper * transform(HAND_EYE_M, [0.0; 3]) * transform(DESIRED_M, [0.0; 3])
}

/// The object seen at the desired pose from the identity, still until `from_s`, then moving
/// at `speed` m/s along world x.
pub fn moving_x(from_s: f64, speed: f64) -> impl Fn(f64) -> Transform {
    move |t| {
        object_for(
            Transform::identity(),
            transform([speed * (t - from_s).max(0.0), 0.0, 0.0], [0.0; 3]),
        )
    }
}

/// The arm as the fake controller moves it: set points and when each takes effect.
struct Arm {
    points: Vec<(u64, Transform)>,
}

impl Arm {
    fn at(&self, t: u64) -> Transform {
        self.points
            .iter()
            .rev()
            .find(|(at, _)| *at <= t)
            .map_or(self.points[0].1, |(_, p)| *p)
    }
    fn last(&self) -> Transform {
        self.points[self.points.len() - 1].1
    }
}

struct Fake {
    setup: Setup,
    clock: Rc<Cell<u64>>,
    next: u64,
    current: u64,
    arm: Arm,
    g_h_c: Transform,
    input: triple_buffer::Input<PoseSampleV1>,
    sequence: u64,
    arm_request: Arc<ArmRequest>,
    stop: Arc<AtomicBool>,
    other_given: u64,
    /// The reply to the last request was written (a late flag takes it back at the arm).
    last_written: bool,
    /// The replies the loop wrote: request index, wire tick, what was sent.
    replies: Rc<RefCell<Vec<(u64, u16, WorldCorrection)>>>,
    end_alters: Rc<Cell<u32>>,
    missed_told: Rc<Cell<u32>>,
    asks: Rc<Cell<u64>>,
    /// A WHERE in flight: the request index whose handling returns the answer, and the
    /// start of the cycle it reports.
    pending: Option<(u64, u64)>,
    /// Each answer given: request index it came with, the cycle start it reports, the pose.
    answers: Rc<RefCell<Vec<(u64, u64, Transform)>>>,
    req_wire: u64,
    ask_wire: u64,
}

impl Fake {
    fn arrival(&self, k: u64) -> u64 {
        FIRST + k * TICK
    }

    /// When a thread asleep until `t` really runs: at the hog's end if `t` is inside it.
    fn runs_at(&self, t: u64) -> u64 {
        match self.setup.hog {
            Some((a, b)) if t >= a && t < b => b,
            _ => t,
        }
    }

    fn publish(&mut self, k: u64) {
        let Some(object) = &self.setup.object else {
            return;
        };
        let capture = self.arrival(k) - CAPTURE_BEFORE;
        if !k.is_multiple_of(self.setup.publish_every.max(1))
            || self
                .setup
                .outages
                .iter()
                .any(|&(a, b)| capture >= a && capture < b)
        {
            return;
        }
        let w_h_o = object(capture as f64 * 1e-9);
        let mut c_h_o = (self.arm.at(capture) * self.g_h_c).inverse() * w_h_o;
        if let Some((_, d)) = self.setup.outliers.iter().find(|(j, _)| *j == k) {
            c_h_o *= *d;
        }
        let status = if self.setup.bad_frames.contains(&k) {
            PoseStatus::BadFrame.wire()
        } else {
            PoseStatus::Ok.wire()
        };
        self.sequence += 1;
        self.input.write(PoseSampleV1 {
            sequence: self.sequence,
            frame_sequence: self.sequence,
            capture_ns: capture,
            frame_publish_ns: capture + MS,
            frame_receive_ns: capture + MS,
            publish_ns: capture + 2 * MS,
            c_h_o: PoseV1::from(&c_h_o),
            status,
            source_id: 1,
            ..PoseSampleV1::default()
        });
    }
}

impl AlterLink for Fake {
    fn poll(&mut self, deadline_ns: u64) -> LinkInput {
        let now = self.clock.get();
        if self.next == self.setup.requests {
            return match self.setup.end {
                End::Code(code) => LinkInput::AlterEnded { code },
                End::Lost => LinkInput::LinkLost,
                End::Silent => {
                    self.clock.set(self.runs_at(now.max(deadline_ns)));
                    LinkInput::Idle
                }
            };
        }
        let k = self.next;
        if self.setup.other_before.contains(&k) && self.other_given <= k {
            self.other_given = k + 1;
            return LinkInput::Other;
        }
        let arrival = self.arrival(k);
        // Asleep until the request or the deadline, whichever first; woken when the thread
        // may run.
        let woke = self.runs_at(now.max(arrival.min(deadline_ns)));
        self.clock.set(woke);
        if arrival > woke {
            return LinkInput::Idle;
        }
        self.next += 1;
        self.current = arrival;
        for &(j, armed) in &self.setup.arm_commands {
            if j == k {
                self.arm_request.set(armed);
            }
        }
        let late = self.setup.late.contains(&k);
        if late && self.last_written {
            // The controller applied nothing of the last reply.
            let n = self.arm.points.len();
            self.arm.points[n - 1].1 = self.arm.points[n - 2].1;
        }
        self.publish(k);
        LinkInput::Request {
            tick: self.setup.first_tick.wrapping_add(k as u16),
            received_ns: woke,
            late,
        }
    }

    fn reply(&mut self, tick: u16, c: &WorldCorrection) -> Option<WorldCorrection> {
        self.clock.set(self.clock.get() + HANDLING);
        let k = self.next - 1;
        if self.setup.stop_at == Some(k) {
            self.stop.store(true, Ordering::Relaxed);
        }
        self.last_written = false;
        if self.setup.reply_fails.contains(&k) {
            return None;
        }
        self.last_written = true;
        self.replies.borrow_mut().push((k, tick, *c));
        let next = c.apply(&self.arm.last());
        self.arm.points.push((self.current + TICK + ARM_LAG, next));
        Some(*c)
    }

    fn end_alter(&mut self) {
        self.end_alters.set(self.end_alters.get() + 1);
    }

    fn ask_arm_pose(&mut self) -> bool {
        let n = self.asks.get();
        self.asks.set(n + 1);
        if self.setup.ask_fails.contains(&n) {
            return false;
        }
        if let Some(after) = self.setup.where_after {
            // The controller reports the arm at the start of the cycle during which the
            // command's last byte arrived (after the reply's).
            let off_the_line = self.clock.get() + self.ask_wire;
            let cycle0 = FIRST - self.req_wire;
            let j = (off_the_line - cycle0) / TICK;
            self.pending = Some((self.next - 1 + after, cycle0 + j * TICK));
        }
        true
    }

    fn arm_answer(&mut self) -> Option<ArmAnswer> {
        let k = self.next - 1;
        if self.setup.unasked_answer_at == Some(k) {
            return Some(ArmAnswer::Pose {
                w_h_g: transform([0.01, 0.0, 0.0], [0.0; 3]),
                joints_deg: [0.0; 6],
            });
        }
        match self.pending {
            Some((at, t)) if at <= k => {
                self.pending = None;
                let w_h_g = self.arm.at(t);
                self.answers.borrow_mut().push((k, t, w_h_g));
                Some(ArmAnswer::Pose {
                    w_h_g,
                    joints_deg: [0.0; 6],
                })
            }
            _ => None,
        }
    }

    fn last_missed(&mut self) {
        self.missed_told.set(self.missed_told.get() + 1);
    }
}

/// What a run left.
pub struct Run {
    pub end: AlterEnd,
    pub rows: Vec<ControlTelemetryV1>,
    /// The replies the loop wrote (request index, wire tick, correction).
    pub replies: Vec<(u64, u16, WorldCorrection)>,
    pub counters: Arc<RtCounters>,
    /// Allocations on the loop's thread while `RtLoop::run` ran; 0 in a test binary without
    /// `servo_alloc_count::Counting` as its global allocator (this module installs it).
    pub allocations: u64,
    pub end_alters: u32,
    pub missed_told: u32,
    pub asks: u64,
    pub answers: Vec<(u64, u64, Transform)>,
    pub arm_readings: Vec<ArmReadingV1>,
    pub unanswered: u64,
    pub drift: DriftStats,
    pub margins: Option<ArmMargins>,
    /// The model's set point at the end, and the real arm's.
    pub model: Transform,
    pub arm: Transform,
    /// The virtual clock when the loop returned.
    pub ended_ns: u64,
}

impl Run {
    pub fn count(&self, c: impl Fn(&RtCounters) -> &std::sync::atomic::AtomicU64) -> u64 {
        c(&self.counters).load(Ordering::Relaxed)
    }
    /// The rows with all of `flags`.
    pub fn flagged(&self, flags: u32) -> Vec<usize> {
        (0..self.rows.len())
            .filter(|&k| self.rows[k].flags & flags == flags)
            .collect()
    }
}

pub fn run(setup: Setup) -> Run {
    let cfg = setup.cfg.clone();
    let requests = setup.requests;
    let dir = tempfile::tempdir().unwrap();
    let mut lb = LatencyLogBuilder::new().write_to(dir.path());
    let metrics = RtMetrics {
        reply: lb.metric(MetricSpec::latency_ns("reply")).unwrap(),
        tick_jitter: lb.metric(MetricSpec::latency_ns("tick_jitter")).unwrap(),
        pose_age: lb.metric(MetricSpec::latency_ns("pose_age")).unwrap(),
        vision: lb.metric(MetricSpec::latency_ns("vision")).unwrap(),
        frame_transport: lb
            .metric(MetricSpec::latency_ns("frame_transport"))
            .unwrap(),
    };
    let (pose_in, poses) = triple_buffer::triple_buffer(&PoseSampleV1::default());
    let g_h_c = transform(
        cfg.control.hand_eye.translation_m,
        cfg.control.hand_eye.rotation_deg.map(f64::to_radians),
    );
    let mut points = Vec::with_capacity(requests as usize + 2);
    points.push((0, transform(setup.drift_m, [0.0; 3]) * setup.start));
    let (telemetry, mut tele_rx) = rtrb::RingBuffer::<ControlTelemetryV1>::new(4096);
    let (arm_readings, mut arm_rx) = rtrb::RingBuffer::<ArmReadingV1>::new(64);
    let (link_counters, _link_rx) = rtrb::RingBuffer::<LinkCountersV1>::new(8);
    let clock = Rc::new(Cell::new(900 * MS));
    let replies = Rc::new(RefCell::new(Vec::with_capacity(requests as usize + 2)));
    let answers = Rc::new(RefCell::new(Vec::with_capacity(requests as usize + 2)));
    let (end_alters, missed_told, asks) = (
        Rc::new(Cell::new(0)),
        Rc::new(Cell::new(0)),
        Rc::new(Cell::new(0)),
    );
    let arm_request = Arc::new(ArmRequest::new(setup.armed));
    let stop = Arc::new(AtomicBool::new(false));
    let baud = cfg.link.profile.baud;
    let start = setup.start;
    let link = Fake {
        setup,
        clock: clock.clone(),
        next: 0,
        current: 0,
        arm: Arm { points },
        g_h_c,
        input: pose_in,
        sequence: 0,
        arm_request: arm_request.clone(),
        stop: stop.clone(),
        other_given: 0,
        last_written: false,
        replies: replies.clone(),
        end_alters: end_alters.clone(),
        missed_told: missed_told.clone(),
        asks: asks.clone(),
        pending: None,
        answers: answers.clone(),
        req_wire: servo_link::wire::byte_time_ns(baud, servo_link::wire::REQ_FRAME_BYTES),
        ask_wire: servo_link::wire::byte_time_ns(baud, servo_link::wire::DATA_FRAME_BYTES)
            + servo_link::wire::byte_time_ns(
                baud,
                servo_link::frame::DATA_OVERHEAD + 1 + servo_control::arm_pose::COMMAND.len(),
            ),
    };
    let counters = Arc::new(RtCounters::default());
    let parts = RtParts {
        link,
        core: ControlCore::new(&cfg.control, cfg.tick_ms() * 1e-3).unwrap(),
        poses,
        telemetry,
        latency: lb.sink(),
        metrics,
        counters: counters.clone(),
        stop,
        w_h_g0: start,
        arm_request,
        epoch_ns: 0,
        arm_readings,
        link_counters,
        start_pose_ns: 0,
    };
    let mut lp = RtLoop::new(&cfg, parts);
    let mut end = AlterEnd::Clean;
    let allocations = allocations_in(|| end = lp.run(|| clock.get()));
    let mut rows = Vec::new();
    while let Ok(r) = tele_rx.pop() {
        rows.push(r);
    }
    let mut readings = Vec::new();
    while let Ok(r) = arm_rx.pop() {
        readings.push(r);
    }
    let arm = lp.link().arm.last();
    Run {
        end,
        rows,
        replies: replies.take(),
        counters,
        allocations,
        end_alters: end_alters.get(),
        missed_told: missed_told.get(),
        asks: asks.get(),
        answers: answers.take(),
        arm_readings: readings,
        unanswered: lp.unanswered(),
        drift: lp.drift(),
        margins: lp.arm_margins(),
        model: lp.gripper_pose(),
        arm,
        ended_ns: clock.get(),
    }
}

/// Translation and rotation sizes of a correction (m, rad).
pub fn sizes(c: &[f64; 6]) -> (f64, f64) {
    (
        (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt(),
        (c[3] * c[3] + c[4] * c[4] + c[5] * c[5]).sqrt(),
    )
}

/// The change between two corrections (m, rad).
pub fn change(a: &[f64; 6], b: &[f64; 6]) -> (f64, f64) {
    let d = [
        b[0] - a[0],
        b[1] - a[1],
        b[2] - a[2],
        b[3] - a[3],
        b[4] - a[4],
        b[5] - a[5],
    ];
    sizes(&d)
}

/// Every correction within the embedded limits: 2 mm and 0.5 degree a tick, changing by at
/// most 0.5 mm and 0.125 degree a tick (the change from the previous row's correction).
pub fn within_the_limits(rows: &[ControlTelemetryV1]) {
    let mut last = [0.0; 6];
    for r in rows {
        let (t, a) = sizes(&r.correction);
        let (dt, da) = change(&last, &r.correction);
        assert!(t <= 0.002 + 1e-9, "tick {}: {t} m", r.tick);
        assert!(a <= 0.5f64.to_radians() + 1e-9, "tick {}: {a} rad", r.tick);
        assert!(dt <= 0.0005 + 1e-9, "tick {}: changed by {dt} m", r.tick);
        assert!(
            da <= 0.125f64.to_radians() + 1e-9,
            "tick {}: changed by {da} rad",
            r.tick
        );
        last = r.correction;
    }
}

/// The replies the loop wrote are the telemetry's corrections, tick by tick.
pub fn replies_match_rows(r: &Run) {
    for (k, tick, c) in &r.replies {
        let row = &r.rows[*k as usize];
        let v = c.as_vector();
        for i in 0..6 {
            assert_eq!(v[i], row.correction[i], "request {k} (wire tick {tick})");
        }
    }
}

/// The translation from `a` to `b` (m).
pub fn moved(a: &PoseV1, b: &PoseV1) -> [f64; 3] {
    let (a, b) = (a.to_transform(), b.to_transform());
    let d = b.translation.vector - a.translation.vector;
    [d.x, d.y, d.z]
}

pub fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}
