//! `RtLoop` on the scripted fake link (`common`) on a virtual clock, without processes: the
//! link delivers a request every 28 ms and can keep the loop's thread off its core for a span
//! (`Setup::hog`: a task of higher priority on its core), and the tests read the telemetry the
//! loop wrote.
//!
//! What is checked here: the loop's own evidence of when it could read each request (its wait
//! deadlines, `ControlTelemetryV1::wait_until_ns` and friends) — it waits until shortly before
//! a request is due and then in slices, so a thread kept off its core wakes late past a deadline
//! of its own and the delay is in the record; every request is answered once; ALTER's end ends
//! the loop.
//!
//! With a camera (poses of a moving object published into the loop's triple buffer before each
//! request, from the arm the link's replies moved, and none during an outage): the loop coasts
//! through a vision outage along the object's motion (telemetry flag COASTING) for at most
//! `control.coast_s`, then slows to a hold; poses back blend in; every correction stays inside
//! the per-tick and step-change limits; and it does all that without allocating (`common`
//! installs the counting allocator).

mod common;

use common::*;
use servo_config::SystemConfig;
use servo_geometry::{Transform, transform};
use servo_messages::{ControlTelemetryV1, telemetry_flags};
use servo_report::AlterEnd;

/// `requests` requests, the first at [`FIRST`], without a camera and disarmed, the thread kept
/// off its core during `hog` (virtual ns).
fn run_blind(requests: u64, hog: Option<(u64, u64)>) -> Run {
    let mut s = Setup::new(requests);
    s.armed = false;
    s.hog = hog;
    run(s)
}

/// The same, armed, with poses of [`moving_object`] (from the camera on the arm at its start)
/// except during `outage` (virtual ns).
fn run_seeing(requests: u64, outage: (u64, u64)) -> Run {
    let mut s = Setup::seeing(requests, moving_object());
    s.outages.push(outage);
    run(s)
}

#[test]
fn every_request_is_answered_and_the_loop_listens_in_slices_when_one_is_due() {
    let r = run_blind(20, None);
    assert_eq!(r.end, AlterEnd::Clean);
    assert_eq!((r.rows.len(), r.replies.len()), (20, 20));
    for (k, t) in r.rows.iter().enumerate().skip(1) {
        // Read the moment it arrived, inside a wait that began at most a slice (1 ms) before
        // it and had not yet reached its deadline; not listening only while handling the
        // request before.
        assert_eq!(t.request_ns, FIRST + k as u64 * TICK, "{k}");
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
    let due = FIRST + 5 * TICK;
    let r = run_blind(10, Some((due - 2 * MS, due + 40 * MS)));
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
    assert_eq!(v.request_ns, FIRST + 7 * TICK);
    assert!(v.wait_until_ns >= v.request_ns, "{v:?}");
}

/// The object where the camera on the arm at its start (the identity) sees it at the desired
/// pose, still until 3 s, then moving at 20 mm/s along world x.
fn moving_object() -> impl Fn(f64) -> Transform {
    moving_x(3.0, 0.02)
}

/// The harness's hand-eye transform and desired pose (translations along the camera's axis,
/// no rotation: the object 0.05 + 0.6 m in front of the gripper) are the embedded
/// configuration's.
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
    let object = moving_object();
    rows.iter()
        .map(|r| {
            let size = sizes(&r.correction).0;
            let landed = (r.request_ns + TICK + ARM_LAG) as f64 * 1e-9;
            let c_h_o = (r.w_h_g.to_transform() * g_h_c).inverse() * object(landed);
            (r.flags, size, servo_geometry::distance(&c_h_o, &h_d).0)
        })
        .collect()
}

const COASTING: u32 = telemetry_flags::COASTING;
const HOLDING: u32 = telemetry_flags::HOLDING;

#[test]
fn through_a_short_vision_outage_the_loop_coasts_along_the_object_and_blends_back_in() {
    // No poses captured from 6 s to 6.8 s; 10 s in all.
    let r = run_seeing(322, (6_000 * MS, 6_800 * MS));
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
    assert_eq!(r.count(|c| &c.coasting_ticks), coasting.len() as u64);
    assert_eq!(r.count(|c| &c.coasts), 1);
    let longest_us = r.count(|c| &c.longest_coast_us);
    assert_eq!(
        longest_us,
        coasting.len() as u64 * TICK / 1000,
        "{longest_us} us"
    );
}

#[test]
fn a_long_vision_outage_coasts_for_coast_s_then_slows_to_a_hold_within_the_limits() {
    // No poses from 6 s to 9 s; 12 s in all. The embedded coast_s is 1.2 s.
    let r = run_seeing(393, (6_000 * MS, 9_000 * MS));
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
    assert_eq!(r.count(|c| &c.coasts), 1);
    assert_eq!(r.count(|c| &c.longest_coast_us), ticks as u64 * TICK / 1000);
}
