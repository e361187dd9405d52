//! `RtLoop` driven by a scripted fake link on a virtual clock, without processes: the link
//! delivers a request every 28 ms and can keep the loop's thread off its core for a span (a
//! task of higher priority on its core), and the tests read the telemetry the loop wrote.
//!
//! What is checked here: the loop's own evidence of when it could read each request (its wait
//! deadlines, `ControlTelemetryV1::wait_until_ns` and friends) — it waits until shortly before
//! a request is due and then in slices, so a thread kept off its core wakes late past a deadline
//! of its own and the delay is in the record; every request is answered once; ALTER's end ends
//! the loop.
//!
//! With a camera (`Camera`: poses of a moving object published into the loop's triple buffer
//! before each request, from the arm the link's replies moved, and none during an outage): the
//! loop coasts through a vision outage along the object's motion (telemetry flag COASTING) for
//! at most `control.coast_s`, then slows to a hold; poses back blend in; every correction stays
//! inside the per-tick and step-change limits; and it does all that without allocating.

use std::cell::Cell;
use std::rc::Rc;
use std::sync::{Arc, atomic::AtomicBool};

use std::sync::atomic::Ordering;

use servo_alloc_count::{Counting, allocations_in};
use servo_config::SystemConfig;
use servo_control::{
    ControlCore, WorldCorrection,
    arming::ArmRequest,
    rt_loop::{AlterLink, ArmAnswer, LinkInput, RtCounters, RtLoop, RtMetrics, RtParts},
};
use servo_geometry::{Transform, transform};
use servo_latency::{LatencyLogBuilder, MetricSpec};
use servo_messages::{
    ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1, PoseStatus, PoseV1,
    telemetry_flags,
};
use servo_report::AlterEnd;

/// Counts the allocations of the current thread (the loop runs on the test's own thread).
#[global_allocator]
static GLOBAL: Counting = Counting;

const MS: u64 = 1_000_000;
const TICK: u64 = 28 * MS;
/// The loop's handling of a request, on the virtual clock.
const HANDLING: u64 = MS / 20;

/// A VAL II on a virtual clock: request `k` arrives at `first + k * TICK`; the thread cannot
/// run during `hog` (it wakes at the hog's end when its wait ended inside it).
struct FakeLink {
    clock: Rc<Cell<u64>>,
    first: u64,
    requests: u64,
    next: u64,
    hog: Option<(u64, u64)>,
    replies: Rc<Cell<u64>>,
    camera: Option<Camera>,
    /// When the request being answered arrived.
    current: u64,
}

/// The camera and vision together, as the loop sees them: before each request, the pose of
/// the object captured [`CAPTURE_BEFORE`] before it, in the camera on the arm as the link's
/// replies moved it (an ideal arm: a reply lands at the next tick, plus the arm's lag); none
/// while `outage` lasts.
struct Camera {
    input: triple_buffer::Input<PoseSampleV1>,
    g_h_c: Transform,
    /// The object's world pose at a time (virtual seconds).
    object: fn(f64) -> Transform,
    outage: (u64, u64),
    /// The arm's set points and when each takes effect (preallocated: the loop's thread must
    /// not allocate, and the fake runs on it).
    arm: Vec<(u64, Transform)>,
    sequence: u64,
}

/// A pose's capture before the request it is used for.
const CAPTURE_BEFORE: u64 = 10 * MS;
/// A reply lands at the next tick and the arm follows it this late.
const ARM_LAG: u64 = 8 * MS;

impl Camera {
    fn arm_at(&self, t: u64) -> Transform {
        self.arm
            .iter()
            .rev()
            .find(|(at, _)| *at <= t)
            .map_or(self.arm[0].1, |(_, p)| *p)
    }

    fn publish(&mut self, capture: u64) {
        if capture >= self.outage.0 && capture < self.outage.1 {
            return;
        }
        let w_h_o = (self.object)(capture as f64 * 1e-9);
        let c_h_o = (self.arm_at(capture) * self.g_h_c).inverse() * w_h_o;
        self.sequence += 1;
        self.input.write(PoseSampleV1 {
            sequence: self.sequence,
            frame_sequence: self.sequence,
            capture_ns: capture,
            frame_publish_ns: capture + MS,
            frame_receive_ns: capture + MS,
            publish_ns: capture + 2 * MS,
            c_h_o: PoseV1::from(&c_h_o),
            status: PoseStatus::Ok.wire(),
            source_id: 1,
            ..PoseSampleV1::default()
        });
    }
}

impl FakeLink {
    fn arrival(&self, k: u64) -> u64 {
        self.first + k * TICK
    }
    /// When a thread asleep until `t` really runs.
    fn runs_at(&self, t: u64) -> u64 {
        match self.hog {
            Some((a, b)) if t >= a && t < b => b,
            _ => t,
        }
    }
}

impl AlterLink for FakeLink {
    fn poll(&mut self, deadline_ns: u64) -> LinkInput {
        if self.next == self.requests {
            return LinkInput::AlterEnded { code: 0 };
        }
        let now = self.clock.get();
        let arrival = self.arrival(self.next);
        // Asleep until the request or the deadline, whichever first; woken when the thread
        // may run.
        let woke = self.runs_at(now.max(arrival.min(deadline_ns)));
        self.clock.set(woke);
        if arrival <= woke {
            let tick = self.next as u16;
            self.next += 1;
            self.current = arrival;
            if let Some(cam) = &mut self.camera {
                cam.publish(arrival - CAPTURE_BEFORE);
            }
            LinkInput::Request {
                tick,
                received_ns: woke,
                late: false,
            }
        } else {
            LinkInput::Idle
        }
    }
    fn reply(&mut self, _tick: u16, c: &WorldCorrection) -> Option<WorldCorrection> {
        self.clock.set(self.clock.get() + HANDLING);
        self.replies.set(self.replies.get() + 1);
        if let Some(cam) = &mut self.camera {
            let next = c.apply(&cam.arm[cam.arm.len() - 1].1);
            cam.arm.push((self.current + TICK + ARM_LAG, next));
        }
        Some(*c)
    }
    fn end_alter(&mut self) {}
    fn ask_arm_pose(&mut self) -> bool {
        true
    }
    fn arm_answer(&mut self) -> Option<ArmAnswer> {
        None
    }
    fn last_missed(&mut self) {}
}

struct Run {
    end: AlterEnd,
    rows: Vec<ControlTelemetryV1>,
    replies: u64,
    counters: Arc<RtCounters>,
    /// Allocations on the loop's thread while it ran.
    allocations: u64,
}

/// The embedded configuration's loop over `requests` requests, the first at 1 s, with the
/// thread kept off its core during `hog` (virtual ns).
fn run(requests: u64, hog: Option<(u64, u64)>) -> Run {
    run_with(requests, hog, None)
}

/// The same, armed, with poses of an object moving as `object` (from the camera on the arm
/// at its start) except during `outage` (virtual ns).
fn run_seeing(requests: u64, object: fn(f64) -> Transform, outage: (u64, u64)) -> Run {
    run_with(requests, None, Some((object, outage)))
}

/// The object's motion and the outage (virtual ns) of a [`Camera`].
type CameraSetup = (fn(f64) -> Transform, (u64, u64));

fn run_with(requests: u64, hog: Option<(u64, u64)>, camera: Option<CameraSetup>) -> Run {
    let mut cfg = SystemConfig::embedded();
    // No WHERE polling: the fake answers none.
    cfg.link.where_period_s = 0.0;
    // The desired pose stays: no scripted step.
    cfg.scenario.desired_steps.clear();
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
    let camera = camera.map(|(object, outage)| {
        let mut arm = Vec::with_capacity(requests as usize + 2);
        arm.push((0, Transform::identity()));
        Camera {
            input: pose_in,
            g_h_c,
            object,
            outage,
            arm,
            sequence: 0,
        }
    });
    let armed = camera.is_some();
    let (telemetry, mut tele_rx) = rtrb::RingBuffer::<ControlTelemetryV1>::new(4096);
    let (arm_readings, _arm_rx) = rtrb::RingBuffer::<ArmReadingV1>::new(8);
    let (link_counters, _link_rx) = rtrb::RingBuffer::<LinkCountersV1>::new(8);
    let clock = Rc::new(Cell::new(900 * MS));
    let replies = Rc::new(Cell::new(0));
    let link = FakeLink {
        clock: clock.clone(),
        first: 1_000 * MS,
        requests,
        next: 0,
        hog,
        replies: replies.clone(),
        camera,
        current: 0,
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
        stop: Arc::new(AtomicBool::new(false)),
        w_h_g0: Transform::identity(),
        arm_request: Arc::new(ArmRequest::new(armed)),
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
    Run {
        end,
        rows,
        replies: replies.get(),
        counters,
        allocations,
    }
}

#[test]
fn every_request_is_answered_and_the_loop_listens_in_slices_when_one_is_due() {
    let r = run(20, None);
    assert_eq!(r.end, AlterEnd::Clean);
    assert_eq!((r.rows.len(), r.replies), (20, 20));
    for (k, t) in r.rows.iter().enumerate().skip(1) {
        // Read the moment it arrived, inside a wait that began at most a slice (1 ms) before
        // it and had not yet reached its deadline; not listening only while handling the
        // request before.
        assert_eq!(t.request_ns, 1_000 * MS + k as u64 * TICK, "{k}");
        assert!(
            t.wait_from_ns <= t.request_ns && t.request_ns - t.wait_from_ns <= MS,
            "{t:?}"
        );
        assert!(t.wait_until_ns >= t.request_ns, "{t:?}");
        assert!(t.wait_from_ns - t.deaf_from_ns <= HANDLING, "{t:?}");
    }
}

#[test]
fn a_thread_kept_off_its_core_wakes_late_past_its_own_deadline_and_records_it() {
    // Kept off its core from 2 ms before request 5 is due to 40 ms after it.
    let due = 1_000 * MS + 5 * TICK;
    let r = run(10, Some((due - 2 * MS, due + 40 * MS)));
    assert_eq!(r.end, AlterEnd::Clean);
    assert_eq!(r.rows.len(), 10);
    let t = &r.rows[5];
    // Read at the hog's end, from a wait whose deadline (before the request was due) had
    // passed long before: the host's delay is measured, at least the 40 ms the request sat.
    assert_eq!(t.request_ns, due + 40 * MS);
    assert!(t.wait_until_ns <= due, "{t:?}");
    assert!(t.request_ns - t.wait_until_ns >= 40 * MS, "{t:?}");
    // Request 6 arrived during the hog too: read just after request 5 was handled, the thread
    // not listening since request 5's deadline.
    let u = &r.rows[6];
    assert_eq!(u.request_ns, due + 40 * MS + HANDLING);
    assert_eq!(u.deaf_from_ns, t.wait_until_ns, "{u:?}");
    // Request 7 is on time again: read at once, from a slice.
    let v = &r.rows[7];
    assert_eq!(v.request_ns, 1_000 * MS + 7 * TICK);
    assert!(v.wait_until_ns >= v.request_ns, "{v:?}");
}

/// The embedded configuration's hand-eye transform and desired pose (translations along the
/// camera's axis, no rotation): the object 0.05 + 0.6 m in front of the gripper.
const HAND_EYE_M: [f64; 3] = [0.0, 0.0, 0.05];
const DESIRED_M: [f64; 3] = [0.0, 0.0, 0.6];

/// The object where the camera on the arm at its start (the identity) sees it at the desired
/// pose, still until 3 s, then moving at 20 mm/s along world x.
fn moving_object(t: f64) -> Transform {
    transform([0.02 * (t - 3.0).max(0.0), 0.0, 0.0], [0.0; 3])
        * transform(HAND_EYE_M, [0.0; 3])
        * transform(DESIRED_M, [0.0; 3])
}

fn the_embedded_poses_are_the_tests() {
    let c = SystemConfig::embedded().control;
    assert_eq!(
        (c.hand_eye.translation_m, c.hand_eye.rotation_deg),
        (HAND_EYE_M, [0.0; 3])
    );
    assert_eq!(
        (c.desired.translation_m, c.desired.rotation_deg),
        (DESIRED_M, [0.0; 3])
    );
}

/// Per row: its flags, the correction's size (m) and how far the camera is from the desired
/// pose on the object once that correction has landed (m).
fn tracked(rows: &[ControlTelemetryV1]) -> Vec<(u32, f64, f64)> {
    the_embedded_poses_are_the_tests();
    let g_h_c = transform(HAND_EYE_M, [0.0; 3]);
    let h_d = transform(DESIRED_M, [0.0; 3]);
    rows.iter()
        .map(|r| {
            let c = r.correction;
            let size = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            let landed = (r.request_ns + TICK + ARM_LAG) as f64 * 1e-9;
            let c_h_o = (r.w_h_g.to_transform() * g_h_c).inverse() * moving_object(landed);
            (r.flags, size, servo_geometry::distance(&c_h_o, &h_d).0)
        })
        .collect()
}

/// Every correction within the embedded limits: 2 mm a tick, changing by 0.5 mm a tick.
fn within_the_limits(rows: &[ControlTelemetryV1]) {
    for w in rows.windows(2) {
        let (a, b) = (w[0].correction, w[1].correction);
        let step = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        let change = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
        assert!(step <= 0.002 + 1e-9, "tick {}: {step} m", w[1].tick);
        assert!(
            change <= 0.0005 + 1e-9,
            "tick {}: changed by {change} m",
            w[1].tick
        );
    }
}

const COASTING: u32 = telemetry_flags::COASTING;
const HOLDING: u32 = telemetry_flags::HOLDING;

#[test]
fn through_a_short_vision_outage_the_loop_coasts_along_the_object_and_blends_back_in() {
    // No poses captured from 6 s to 6.8 s; 10 s in all.
    let r = run_seeing(322, moving_object, (6_000 * MS, 6_800 * MS));
    assert_eq!(r.end, AlterEnd::Clean);
    assert_eq!(r.allocations, 0, "the loop allocated");
    let t = tracked(&r.rows);
    let coasting: Vec<usize> = (0..t.len()).filter(|&k| t[k].0 & COASTING != 0).collect();
    // From the pose timeout (0.3 s) after the last pose to the first one back (and the gate's
    // second, agreeing pose): about 0.55 s, every coasting tick past the timeout (HOLDING).
    assert!(
        (17..=23).contains(&coasting.len()),
        "{} coasting ticks",
        coasting.len()
    );
    assert!(coasting.windows(2).all(|w| w[1] == w[0] + 1));
    // (Held only at the start: the gate's first pose waits for a second that agrees.)
    assert!(
        t[10..]
            .iter()
            .all(|f| f.0 & HOLDING == 0 || f.0 & COASTING != 0),
        "held"
    );
    let first = &r.rows[coasting[0]];
    assert!(
        (first.request_ns as f64 * 1e-9 - 6.29).abs() < 0.03,
        "coasting from {} ns",
        first.request_ns
    );
    // On the object all along, where holding would have left it 16 mm behind; the per-tick
    // increments at the object's 0.56 mm.
    for &k in &coasting {
        assert!((t[k].1 - 0.00056).abs() < 5e-5, "tick {k}: {} m", t[k].1);
    }
    let worst = t[150..].iter().map(|f| f.2).fold(0.0, f64::max);
    assert!(worst < 0.5e-3, "{worst} m off the object");
    within_the_limits(&r.rows);
    let c = &r.counters;
    assert_eq!(
        c.coasting_ticks.load(Ordering::Relaxed),
        coasting.len() as u64
    );
    assert_eq!(c.coasts.load(Ordering::Relaxed), 1);
    let longest_us = c.longest_coast_us.load(Ordering::Relaxed);
    assert_eq!(
        longest_us,
        coasting.len() as u64 * TICK / 1000,
        "{longest_us} us"
    );
}

#[test]
fn a_long_vision_outage_coasts_for_coast_s_then_slows_to_a_hold_within_the_limits() {
    // No poses from 6 s to 9 s; 12 s in all. The embedded coast_s is 1.2 s.
    let r = run_seeing(393, moving_object, (6_000 * MS, 9_000 * MS));
    assert_eq!(r.end, AlterEnd::Clean);
    assert_eq!(r.allocations, 0, "the loop allocated");
    let coast_s = SystemConfig::embedded().control.coast_s;
    let t = tracked(&r.rows);
    let coasting: Vec<usize> = (0..t.len()).filter(|&k| t[k].0 & COASTING != 0).collect();
    let ticks = (coast_s / 0.028).floor() as usize + 1;
    assert_eq!(coasting.len(), ticks, "{coasting:?}");
    let end = coasting[ticks - 1] + 1;
    // Still on the object at the coast's end; then held: the correction slows to zero over
    // the hold ramp (0.2 s) and stays there, HOLDING without COASTING, until poses are back.
    assert!(
        t[end - 1].2 < 0.5e-3,
        "{} m off at the coast's end",
        t[end - 1].2
    );
    for k in end..end + 8 {
        assert!(t[k].1 <= t[k - 1].1 + 1e-12, "tick {k}");
        assert_eq!(t[k].0 & (HOLDING | COASTING), HOLDING, "tick {k}");
    }
    let back = r
        .rows
        .iter()
        .position(|row| row.request_ns > 9_000 * MS && row.flags & HOLDING == 0)
        .expect("poses never came back");
    assert!(t[end + 8..back].iter().all(|f| f.1 == 0.0));
    // Back on the object within 2 s of the poses' return, through the limits.
    let worst = t[back + 72..].iter().map(|f| f.2).fold(0.0, f64::max);
    assert!(worst < 0.5e-3, "{worst} m off the object after the return");
    within_the_limits(&r.rows);
    let c = &r.counters;
    assert_eq!(c.coasts.load(Ordering::Relaxed), 1);
    assert_eq!(
        c.longest_coast_us.load(Ordering::Relaxed),
        ticks as u64 * TICK / 1000
    );
}
