//! Unit tests of [`super`] (object_motion).

use super::*;
use servo_geometry::transform;

#[test]
fn constant_velocity_is_learned_exactly() {
    let mut f = KinematicFilter::new(1e-3, 0.1, 0.5, 2.0, 8.0);
    for k in 1..200 {
        f.predict(0.1);
        f.update(0.05 * k as f64 * 0.1);
    }
    assert!((f.x[1] - 0.05).abs() < 1e-4, "{:?}", f.x);
    assert!(f.x[2].abs() < 1e-3, "{:?}", f.x);
}

#[test]
fn a_step_is_a_jump_not_a_velocity() {
    let mut f = KinematicFilter::new(1e-3, 0.1, 0.5, 2.0, 8.0);
    for _ in 0..20 {
        f.predict(0.1);
        f.update(0.0);
    }
    f.predict(0.1);
    assert!(f.update(0.05));
    assert_eq!(f.x[0], 0.05);
    assert!(f.x[1].abs() < 1e-6);
}

#[test]
fn rotating_object_is_predicted() {
    let mut tr = ObjectTracker::new(1e-4, 1e-4, 0.5, 0.5, 8.0);
    let w = Vector3::new(0.1, -0.2, 0.05);
    let v = Vector3::new(0.03, 0.0, -0.01);
    let pose = |t: f64| {
        Transform::from_parts(
            (v * t).into(),
            from_vector(&(w * t)) * transform([0.0; 3], [0.3, 0.0, 0.0]).rotation,
        )
    };
    for k in 0..60 {
        let t = k as f64 * 0.05;
        tr.update(&pose(t), t);
    }
    let want = pose(3.5);
    let got = tr.predict(3.5);
    let (dt, dr) = servo_geometry::distance(&want, &got);
    assert!(dt < 1e-4 && dr < 1e-4, "{dt} {dr}");
}

/// Deterministic Gaussian noise of standard deviation `r`.
pub(super) fn gaussian(r: f64) -> impl FnMut() -> f64 {
    let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
    move || {
        let mut u = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        r * (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

#[test]
fn the_coasting_estimate_extrapolates_an_accelerating_object_across_a_second() {
    // The default path's largest acceleration, 37 mm/s^2, from 20 mm/s; a pose every 28 ms
    // with 0.3 mm of noise, as the embedded configuration's filters expect.
    let (r, dt) = (3e-4, 0.028);
    let mut noise = gaussian(r);
    let mut tr = ObjectTracker::new(r, 0.05f64.to_radians(), 0.5, 10f64.to_radians(), 8.0)
        .with_shrink_sigmas(1.0, 3.0);
    let x = |t: f64| 0.02 * t + 0.5 * 0.037 * t * t;
    let at = |p: f64| {
        Transform::from_parts(Vector3::new(p, 0.0, 0.0).into(), UnitQuaternion::identity())
    };
    let mut t = 0.0;
    for k in 0..120 {
        t = k as f64 * dt;
        tr.update(&at(x(t) + noise()), t);
    }
    // One second without samples.
    let coast = (tr.predict_coast(t + 1.0).translation.x - x(t + 1.0)).abs();
    let tick = (tr.predict(t + 1.0).translation.x - x(t + 1.0)).abs();
    eprintln!("1 s ahead: coasting estimate {coast} m off, tick-level {tick} m");
    assert!(coast < 3e-3, "the coasting estimate is {coast} m off");
    assert!(
        tick > 2.0 * coast,
        "the tick-level estimate ({tick} m off) extrapolates as well as the coasting one ({coast})"
    );
}

#[test]
fn an_object_at_rest_is_averaged_and_a_moving_one_followed() {
    // Stiff enough to follow a manoeuvring object: alone, its estimate keeps most of the
    // measurement noise; the rest hypothesis averages it away. Deterministic noise.
    let (r, dt) = (3e-4, 0.224);
    let mut noise = gaussian(r);
    let mut tr = ObjectTracker::new(r, 1e-3, 0.5, 0.5, 8.0).with_shrink_sigmas(1.0, 1.0);
    let at = |p: f64| {
        Transform::from_parts(Vector3::new(p, 0.0, 0.0).into(), UnitQuaternion::identity())
    };
    let (mut kin, mut out, mut n) = (0.0, 0.0, 0.0);
    for k in 0..400 {
        let t = k as f64 * dt;
        tr.update(&at(noise()), t);
        if k > 50 {
            kin += tr.pos[0].x[0].powi(2);
            out += tr.predict(t + 0.4).translation.x.powi(2);
            n += 1.0;
        }
    }
    let (kin, out) = ((kin / n).sqrt() / r, (out / n).sqrt() / r);
    assert!(
        kin > 0.5,
        "the kinematic filter alone is not this quiet: {kin}"
    );
    assert!(
        out < 0.45,
        "at rest the prediction is averaged: {out} (kinematic {kin})"
    );
    // Then the object moves at 20 mm/s: the prediction follows, extrapolated.
    let t0 = 400.0 * dt;
    for k in 0..40 {
        let t = t0 + k as f64 * dt;
        tr.update(&at(0.02 * (t - t0) + noise()), t);
    }
    let t = t0 + 39.0 * dt;
    let ahead = tr.predict(t + 0.4).translation.x;
    assert!((ahead - 0.02 * (t + 0.4 - t0)).abs() < 2e-3, "{ahead}");
}
