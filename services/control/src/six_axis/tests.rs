//! Unit tests of [`super`] (six_axis).

use servo_alloc_count::{Counting, allocations};
use servo_geometry::transform;

use super::*;

/// Counts the allocations of the current thread (other tests run in parallel).
#[global_allocator]
static GLOBAL: Counting = Counting;

fn config(kind: ControllerKind) -> ControlSection {
    ControlSection {
        controller: kind,
        vision_ticks: 1,
        ..ControlSection::default()
    }
}

/// The gripper, and the object seen at the desired pose shifted by `dx` along the camera x.
fn scene(core: &ControlCore, dx: f64) -> (Transform, Transform) {
    let w_h_g = transform([0.4, 0.0, 0.5], [std::f64::consts::PI, 0.0, 0.0]);
    let shift = transform([dx, 0.0, 0.0], [0.0; 3]);
    let w_h_o = w_h_g * core.hand_eye() * shift * core.desired();
    (w_h_g, w_h_o)
}

fn run(core: &mut ControlCore, ticks: usize, dx: f64) -> (Transform, Vec<WorldCorrection>) {
    let (mut w_h_g, w_h_o) = scene(core, dx);
    let mut out = Vec::with_capacity(ticks);
    for j in 0..ticks {
        let now = j as f64 * core.tick_s();
        let c_h_o = (w_h_g * core.hand_eye()).inverse() * w_h_o;
        core.on_pose(&c_h_o, &w_h_g, now, now);
        let c = core.tick(now, &w_h_g);
        w_h_g = c.apply(&w_h_g);
        out.push(c);
    }
    (w_h_g, out)
}

/// How far from the desired pose (m, rad) the camera is after 400 ticks of `cfg` with the
/// object 20 mm off at the start.
fn distance_after_a_run(cfg: &ControlSection) -> (f64, f64) {
    let mut core = ControlCore::new(cfg, 0.028).unwrap();
    let (_, w_h_o) = scene(&core, 0.02);
    let (w_h_g, _) = run(&mut core, 400, 0.02);
    let c_h_o = (w_h_g * core.hand_eye()).inverse() * w_h_o;
    servo_geometry::distance(&c_h_o, core.desired())
}

#[test]
fn every_controller_reaches_the_desired_pose() {
    for kind in [
        ControllerKind::P,
        ControllerKind::PolePlacement,
        ControllerKind::Smith,
        ControllerKind::Tracking,
    ] {
        let (dt, dr) = distance_after_a_run(&config(kind));
        assert!(dt < 1e-4 && dr < 1e-4, "{kind:?}: {dt} m {dr} rad");
    }
}

#[test]
fn on_pose_and_tick_do_not_allocate() {
    let configs = [
        config(ControllerKind::P),
        config(ControllerKind::PolePlacement),
        config(ControllerKind::Smith),
        config(ControllerKind::Tracking),
        adaptive(ControllerKind::P),
        adaptive(ControllerKind::Tracking),
    ];
    for (cfg, tick_s) in configs
        .iter()
        .map(|c| (c, 0.028))
        .chain([(&configs[5], 0.004)])
    {
        let kind = cfg.controller;
        let mut core = ControlCore::new(cfg, tick_s).unwrap();
        let (w_h_g, w_h_o) = scene(&core, 0.01);
        let c_h_o = (w_h_g * core.hand_eye()).inverse() * w_h_o;
        let before = allocations();
        for j in 0..50 {
            let now = j as f64 * 0.028;
            core.on_pose(&c_h_o, &w_h_g, now, now);
            let _ = core.tick(now, &w_h_g);
            if j == 20 {
                core.hold();
            }
            if (25..28).contains(&j) {
                let _ = core.no_fresh_pose(now);
            }
            if j == 30 {
                core.set_desired(&transform([0.0, 0.0, 0.5], [0.0; 3]));
            }
        }
        core.reset();
        assert_eq!(allocations(), before, "{kind:?} allocated");
    }
}

#[test]
fn the_tracking_parameters_are_the_same_per_second_at_another_tick() {
    let t = servo_config::control::TrackingSection::default();
    assert_eq!(
        tracking_for_tick(&t, 0.028),
        t,
        "the VAL II's tick: unchanged"
    );
    let f = tracking_for_tick(&t, 0.004);
    // Seven 4 ms ticks leave what one 28 ms tick leaves of the error.
    let left_28 = 1.0 - t.feedback_per_tick;
    let left_4 = (1.0 - f.feedback_per_tick).powi(7);
    assert!((left_28 - left_4).abs() < 1e-12, "{left_28} {left_4}");
    assert_eq!(
        f.pending_ticks, 2,
        "8 ms of arm lag hides two 4 ms corrections"
    );
    assert!((f.lead_s - 0.012).abs() < 1e-12);
    assert_eq!(tracking_for_tick(&t, 0.012).pending_ticks, 1);
}

#[test]
fn hold_ramps_down_and_resume_ramps_up_without_a_jump() {
    let mut cfg = config(ControllerKind::Tracking);
    cfg.hold_ramp_s = 0.2;
    let mut core = ControlCore::new(&cfg, 0.028).unwrap();
    // A moving object: the correction is not zero while tracking.
    let (w_h_g, w_h_o0) = scene(&core, 0.0);
    let mut g = w_h_g;
    let mut size = Vec::new();
    for j in 0..200 {
        let now = j as f64 * 0.028;
        let w_h_o = transform([0.02 * now, 0.0, 0.0], [0.0; 3]) * w_h_o0;
        if !(60..120).contains(&j) {
            let c_h_o = (g * core.hand_eye()).inverse() * w_h_o;
            core.on_pose(&c_h_o, &g, now, now);
        } else if j == 60 {
            core.hold();
        }
        let c = core.tick(now, &g);
        size.push(c.translation.norm());
        g = c.apply(&g);
    }
    // Tracking 0.02 m/s: 0.56 mm per tick.
    assert!((size[59] - 0.00056).abs() < 5e-5, "{}", size[59]);
    // Hold: down to zero over 0.2 s (about 7 ticks), never up.
    for j in 60..68 {
        assert!(
            size[j] <= size[j - 1] + 1e-9,
            "tick {j}: {} > {}",
            size[j],
            size[j - 1]
        );
    }
    assert!(size[68..120].iter().all(|&v| v == 0.0));
    // Resume: the catch-up starts at a seventh of its size and grows tick by tick.
    let peak = size[120..150].iter().cloned().fold(0.0, f64::max);
    assert!(
        size[120] <= peak / 5.0,
        "first tick {} of peak {peak}",
        size[120]
    );
    for j in 121..123 {
        assert!(size[j] >= size[j - 1], "tick {j}");
    }
    assert!(!core.status().holding);
}

/// Our controller on an object moving at 20 mm/s along x, with no poses from tick 60 to
/// `until` (exclusive); the loop's pose timeout of 0.3 s. Per tick: the correction's size,
/// whether the core coasted, and the gripper's distance to where it should be.
fn outage(cfg: &ControlSection, until: usize, ticks: usize) -> Vec<(f64, bool, f64)> {
    let mut core = ControlCore::new(cfg, 0.028).unwrap();
    let (w_h_g, w_h_o0) = scene(&core, 0.0);
    let object = |now: f64| transform([0.02 * now, 0.0, 0.0], [0.0; 3]) * w_h_o0;
    let mut g = w_h_g;
    let mut last_pose = 0.0;
    let mut out = Vec::new();
    for j in 0..ticks {
        let now = j as f64 * 0.028;
        if !(60..until).contains(&j) {
            let c_h_o = (g * core.hand_eye()).inverse() * object(now);
            core.on_pose(&c_h_o, &g, now, now);
            last_pose = now;
        }
        let coasting = now - last_pose > 0.3 && core.no_fresh_pose(now);
        let c = core.tick(now, &g);
        g = c.apply(&g);
        // Where the gripper should be: the camera at the desired pose on the object.
        let want = object(now + 0.028) * core.desired().inverse() * core.hand_eye().inverse();
        out.push((
            c.translation.norm(),
            coasting,
            servo_geometry::distance(&g, &want).0,
        ));
    }
    out
}

#[test]
fn through_an_outage_the_tracking_core_coasts_for_coast_s_then_slows_to_a_hold() {
    let cfg = ControlSection {
        coast_s: 1.0,
        ..config(ControllerKind::Tracking)
    };
    // No poses from tick 60 (1.68 s) on: the pose timeout passes at tick 70.
    let run = outage(&cfg, usize::MAX, 200);
    let coasting: Vec<usize> = (0..200).filter(|&j| run[j].1).collect();
    // Coasting from the first tick past the timeout for 1 s (36 ticks), then held.
    assert_eq!(coasting.first(), Some(&70), "{coasting:?}");
    assert_eq!(coasting.len(), 36, "{coasting:?}");
    assert!(coasting.windows(2).all(|w| w[1] == w[0] + 1));
    // While coasting the gripper goes on at the object's 0.56 mm a tick and stays on it.
    for &j in &coasting {
        assert!((run[j].0 - 0.00056).abs() < 2e-5, "tick {j}: {}", run[j].0);
        assert!(run[j].2 < 3e-4, "tick {j}: {} m off", run[j].2);
    }
    // Then it slows to zero over the hold ramp (0.2 s, about 7 ticks), by at most a quarter
    // of the coasting speed a tick (the smoothstep's steepest tick takes 0.21 of it; the
    // feedback on the growing lag adds a little): well inside the step-change limit
    // (0.5 mm a tick), and stays there.
    let end = coasting[35] + 1;
    for j in end..end + 8 {
        assert!(run[j].0 <= run[j - 1].0 + 1e-12, "tick {j}");
        let slowed = run[j - 1].0 - run[j].0;
        assert!(slowed <= 0.25 * 0.00056, "tick {j}: slowed by {slowed} m");
    }
    assert!(run[end + 8..].iter().all(|r| r.0 == 0.0 && !r.1));
}

#[test]
fn poses_back_during_a_coast_blend_in_without_a_jump() {
    let cfg = ControlSection {
        coast_s: 1.0,
        ..config(ControllerKind::Tracking)
    };
    // Poses back at tick 90, 0.5 s into the coast.
    let run = outage(&cfg, 90, 200);
    assert!(run[70..90].iter().all(|r| r.1) && !run[90].1);
    // The correction barely changes from tick to tick across the return, and the gripper
    // is on the object throughout.
    for j in 61..200 {
        assert!((run[j].0 - run[j - 1].0).abs() < 5e-5, "tick {j}");
        assert!(run[j].2 < 3e-4, "tick {j}: {} m off", run[j].2);
    }
}

#[test]
fn a_coast_ends_where_the_target_has_moved_coast_max_mm() {
    let cfg = ControlSection {
        coast_s: 5.0,
        coast_max_mm: 10.0,
        ..config(ControllerKind::Tracking)
    };
    let run = outage(&cfg, usize::MAX, 300);
    let coasting: Vec<usize> = (0..300).filter(|&j| run[j].1).collect();
    // At 20 mm/s the target is 10 mm from the last pose (tick 59) 0.5 s later; the check
    // looks 0.156 s ahead (the next tick, the lead and half the hold ramp), so the coast
    // ends 0.34 s after the last pose, a few ticks into it, long before coast_s.
    let (first, last) = (coasting[0], *coasting.last().unwrap());
    let ahead = last as f64 * 0.028 + 0.028 + 0.028 + 0.1 - 59.0 * 0.028;
    assert!(
        (0.02 * ahead - 0.010).abs() < 0.02 * 0.028 + 1e-9,
        "coasted ticks {first} to {last}"
    );
    // The gripper stopped within the distance of the last pose's target.
    let travel: f64 = run[59..].iter().map(|r| r.0).sum();
    assert!(travel < 0.010 + 0.0006, "travelled {travel} m");
}

#[test]
fn the_papers_controllers_hold_at_once() {
    let mut core = ControlCore::new(&config(ControllerKind::PolePlacement), 0.028).unwrap();
    let (w_h_g, w_h_o) = scene(&core, 0.01);
    let c_h_o = (w_h_g * core.hand_eye()).inverse() * w_h_o;
    core.on_pose(&c_h_o, &w_h_g, 0.0, 0.0);
    assert!(!core.no_fresh_pose(0.5));
    assert!(core.status().holding && !core.status().coasting);
    // Ours before its first pose has nothing to coast on.
    let mut core = ControlCore::new(&config(ControllerKind::Tracking), 0.028).unwrap();
    assert!(!core.no_fresh_pose(0.5));
    assert!(core.status().holding);
    // And with coast_s = 0 ours holds at once too.
    let cfg = ControlSection {
        coast_s: 0.0,
        ..config(ControllerKind::Tracking)
    };
    let run = outage(&cfg, usize::MAX, 100);
    assert!(run.iter().all(|r| !r.1));
    assert!(run[70 + 8..].iter().all(|r| r.0 == 0.0));
}

/// FNV-1a of the bits of every correction of a run: the gripper starts 20 mm off the
/// desired pose and the object moves (20, -10, 0) mm/s and turns 0.1 rad/s about z, a pose
/// every tick.
fn corrections_hash(cfg: &ControlSection) -> u64 {
    corrections_hash_at(cfg, 0.028)
}

fn corrections_hash_at(cfg: &ControlSection, tick_s: f64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for c in run_corrections(cfg, tick_s) {
        for v in c.iter() {
            for b in v.to_bits().to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

/// The corrections of that run.
fn run_corrections(cfg: &ControlSection, tick_s: f64) -> Vec<Vector6<f64>> {
    let mut core = ControlCore::new(cfg, tick_s).unwrap();
    let (w_h_g0, w_h_o0) = scene(&core, 0.02);
    let mut g = w_h_g0;
    let mut out = Vec::with_capacity(300);
    for j in 0..300 {
        let now = j as f64 * tick_s;
        let w_h_o = transform([0.02 * now, -0.01 * now, 0.0], [0.0, 0.0, 0.1 * now]) * w_h_o0;
        let c_h_o = (g * core.hand_eye()).inverse() * w_h_o;
        core.on_pose(&c_h_o, &g, now, now);
        let c = core.tick(now, &g);
        g = c.apply(&g);
        out.push(c.as_vector());
    }
    out
}

/// `kind` with its adaptive gain on (the sections' defaults).
fn adaptive(kind: ControllerKind) -> ControlSection {
    let mut c = config(kind);
    c.adaptive_gain.enabled = kind == ControllerKind::P;
    c.tracking.adaptive_gain.enabled = kind == ControllerKind::Tracking;
    c
}

#[test]
fn with_the_adaptive_gains_off_the_corrections_are_bit_identical_to_before() {
    // Recorded from the code before the adaptive gain (80aa083f, x86_64 Linux, release):
    // the paper's controllers do not use the tracker, so their runs are pinned bit for bit.
    for (kind, n, before) in [
        (ControllerKind::P, 1, 0xdf0f_889a_b20b_487a_u64),
        (ControllerKind::P, 8, 0x645f_2135_0454_2632),
        (ControllerKind::PolePlacement, 1, 0xe55f_256a_59b9_9edf),
        (ControllerKind::PolePlacement, 8, 0xcc9f_179b_aa98_054b),
        (ControllerKind::Smith, 8, 0xae88_7514_4408_3ec0),
    ] {
        let mut cfg = ControlSection {
            vision_ticks: n,
            ..config(kind)
        };
        assert_eq!(corrections_hash(&cfg), before, "{kind:?} at N = {n}");
        // Off, the sections' values are not read.
        cfg.adaptive_gain.at_zero = 5.0;
        cfg.tracking.adaptive_gain.at_zero = 1.0;
        assert_eq!(corrections_hash(&cfg), before, "{kind:?} at N = {n}");
    }
    // Ours: its estimator changes with its own work, so it is pinned against itself. Off,
    // the values are not read; on, with a constant lambda equal to `feedback_per_tick` (at
    // the VAL II's tick and at RSI's 4 ms), it is the fixed gain bit for bit, so the option
    // only touches the feedback's factor.
    let off = config(ControllerKind::Tracking);
    let mut other = off.clone();
    other.tracking.adaptive_gain.at_zero = 0.2;
    other.tracking.adaptive_gain.slope_at_zero = 7.0;
    assert_eq!(corrections_hash(&other), corrections_hash(&off));
    let mut constant = off.clone();
    let a = off.tracking.feedback_per_tick;
    constant.tracking.adaptive_gain = servo_config::control::TrackingAdaptiveGainSection {
        enabled: true,
        at_zero: a,
        at_infinity: a,
        slope_at_zero: 0.0,
    };
    for tick_s in [0.028, 0.004] {
        assert_eq!(
            corrections_hash_at(&constant, tick_s),
            corrections_hash_at(&off, tick_s),
            "tick {tick_s}"
        );
    }
    // And the proportional controller with a constant lambda equal to `gain`.
    for n in [1, 8] {
        let mut p = ControlSection {
            vision_ticks: n,
            ..config(ControllerKind::P)
        };
        let fixed = run_corrections(&p, 0.028);
        p.adaptive_gain = servo_config::control::AdaptiveGainSection {
            enabled: true,
            at_zero: p.gain,
            at_infinity: p.gain,
            slope_at_zero: 0.0,
        };
        assert!(matches!(
            ControlCore::new(&p, 0.028).unwrap().law(),
            Law::AdaptiveProportional { .. }
        ));
        // Equal as numbers (the difference equation adds 0.0 to its product, which can
        // only turn a -0.0 into 0.0).
        assert_eq!(run_corrections(&p, 0.028), fixed, "N = {n}");
    }
}

#[test]
fn the_adaptive_proportional_gain_is_lambda_of_the_errors_size() {
    let mut cfg = adaptive(ControllerKind::P);
    cfg.vision_ticks = 8;
    let g = crate::adaptive_gain::AdaptiveGain::from_parameters(cfg.adaptive_gain.parameters())
        .unwrap()
        .unwrap();
    for dx in [0.001, 0.02, 0.1] {
        let mut core = ControlCore::new(&cfg, 0.028).unwrap();
        let (w_h_g, w_h_o) = scene(&core, dx);
        let c_h_o = (w_h_g * core.hand_eye()).inverse() * w_h_o;
        core.on_pose(&c_h_o, &w_h_g, 0.0, 0.0);
        let c = core.tick(0.0, &w_h_g);
        // A pure translation of dx: |e| = dx in mm, u = lambda / 8 of it a tick.
        let want = g.value(dx * 1e3) / 8.0 * dx;
        assert!(
            (c.translation.norm() - want).abs() < 1e-12,
            "{dx}: {} vs {want}",
            c.translation.norm()
        );
    }
    // A large error is corrected at a smaller share than a small one.
    let share = |dx: f64| {
        let mut core = ControlCore::new(&cfg, 0.028).unwrap();
        let (w_h_g, w_h_o) = scene(&core, dx);
        let c_h_o = (w_h_g * core.hand_eye()).inverse() * w_h_o;
        core.on_pose(&c_h_o, &w_h_g, 0.0, 0.0);
        core.tick(0.0, &w_h_g).translation.norm() / dx
    };
    assert!(share(0.1) < share(0.001));
    // And it reaches the desired pose, as the fixed gain does.
    let (dt, dr) = distance_after_a_run(&cfg);
    assert!(dt < 1e-4 && dr < 1e-4, "{dt} m {dr} rad");
}

#[test]
fn the_adaptive_tracking_feedback_is_lambda_of_the_residuals_size() {
    let cfg = adaptive(ControllerKind::Tracking);
    let g = crate::adaptive_gain::AdaptiveGain::from_parameters(
        cfg.tracking.adaptive_gain.parameters(),
    )
    .unwrap()
    .unwrap();
    let law = |tick_s: f64| match ControlCore::new(&cfg, tick_s).unwrap().law() {
        Law::Tracking(t) => *t,
        other => panic!("{other:?}"),
    };
    let at_28 = law(0.028);
    assert_eq!(at_28.tick_ratio, 1.0);
    for size in [0.0, 1.0, 10.0, 100.0] {
        let fb = Vector6::new(size * 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(at_28.feedback(&fb, 0.65), g.value(size));
        // At 4 ms the same rate per second: seven ticks leave what one 28 ms tick leaves.
        let at_4 = law(0.004);
        let left = (1.0 - at_4.feedback(&fb, 0.65)).powi(7);
        assert!((left - (1.0 - g.value(size))).abs() < 1e-12, "{size} mm");
    }
    // A rotation counts by its arc at the object (0.65 m from the gripper by default).
    let fb = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.01, 0.0);
    assert!((at_28.feedback(&fb, 0.65) - g.value(6.5)).abs() < 1e-15);
    // The core reaches the desired pose with it.
    let (dt, dr) = distance_after_a_run(&cfg);
    assert!(dt < 1e-4 && dr < 1e-4, "{dt} m {dr} rad");
}

#[test]
fn bad_adaptive_gains_are_refused_by_name() {
    let mut p = adaptive(ControllerKind::P);
    p.adaptive_gain.slope_at_zero = -1.0;
    let e = ControlCore::new(&p, 0.028).unwrap_err();
    assert!(e.to_string().contains("slope_at_zero"), "{e}");
    let mut t = adaptive(ControllerKind::Tracking);
    t.tracking.adaptive_gain.at_infinity = 0.0;
    let e = ControlCore::new(&t, 0.028).unwrap_err();
    assert!(e.to_string().contains("at_infinity"), "{e}");
}

/// The lever follows the desired pose: `|G_H_C H_d|`.
#[test]
fn the_lever_is_the_objects_distance_from_the_gripper() {
    let mut core = ControlCore::new(&adaptive(ControllerKind::P), 0.028).unwrap();
    assert!((core.lever_m - 0.65).abs() < 1e-12);
    core.set_desired(&transform([0.0, 0.0, 0.7], [0.0; 3]));
    assert!((core.lever_m - 0.75).abs() < 1e-12);
}

#[test]
fn non_finite_inputs_are_refused_without_panic() {
    let mut core = ControlCore::new(&config(ControllerKind::PolePlacement), 0.028).unwrap();
    let bad = Transform::from_parts(
        nalgebra::Translation3::new(f64::NAN, 0.0, 0.0),
        nalgebra::UnitQuaternion::identity(),
    );
    assert!(!core.on_pose(&bad, &Transform::identity(), 0.0, 0.0));
    assert_eq!(core.status().refused, 1);
    let c = core.tick(f64::NAN, &Transform::identity());
    assert_eq!(c, WorldCorrection::zero());
    assert!(ControlCore::new(&config(ControllerKind::P), 0.0).is_err());
}

#[test]
fn a_desired_step_moves_the_gripper_by_the_step() {
    let mut core = ControlCore::new(&config(ControllerKind::Tracking), 0.028).unwrap();
    let (w_h_g0, w_h_o) = scene(&core, 0.0);
    let (g1, _) = run(&mut core, 50, 0.0);
    assert!(servo_geometry::distance(&g1, &w_h_g0).0 < 1e-6);
    // Ask for the object 0.1 m further away: the camera backs off along its z by 0.1 m.
    let d = transform([0.0, 0.0, 0.7], [0.0; 3]);
    core.set_desired(&d);
    let mut g = g1;
    for j in 50..300 {
        let now = j as f64 * 0.028;
        let c_h_o = (g * core.hand_eye()).inverse() * w_h_o;
        core.on_pose(&c_h_o, &g, now, now);
        g = core.tick(now, &g).apply(&g);
    }
    let c_h_o = (g * core.hand_eye()).inverse() * w_h_o;
    let (dt, dr) = servo_geometry::distance(&c_h_o, &d);
    assert!(dt < 1e-4 && dr < 1e-4, "{dt} {dr}");
}
