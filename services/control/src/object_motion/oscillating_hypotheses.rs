//! Unit tests of [`super`] (object_motion).

use super::*;

/// The prediction error 0.25 to 0.48 s ahead (the paper's vision period and delay) of a
/// tracker with the oscillators `om` on the path `x`, a sample every 224 ms with 0.3 mm of
/// noise (deterministic): RMS and max in mm after 6 s, and the constant-acceleration
/// model's mean probability.
fn errors(om: &[f64], x: &dyn Fn(f64) -> f64) -> (f64, f64, f64) {
    let mut tr = ObjectTracker::new(3e-4, 1e-3, 0.5, 0.5, 8.0)
        .with_shrink_sigmas(1.0, 3.0)
        .with_motion_models(om, 0.003, 0.01, 0.02, 0.0);
    let mut noise = tests::gaussian(3e-4);
    let at = |p: f64| {
        Transform::from_parts(Vector3::new(p, 0.0, 0.0).into(), UnitQuaternion::identity())
    };
    let (mut s, mut n, mut mx, mut ca, mut k) = (0.0, 0.0, 0.0f64, 0.0, 0.0);
    for i in 0..120 {
        let t = i as f64 * 0.224;
        tr.update(&at(x(t) + noise()), t);
        if t > 6.0 {
            for h in [0.252, 0.35, 0.476] {
                let e = tr.predict(t + h).translation.x - x(t + h);
                s += e * e;
                n += 1.0;
                mx = mx.max(e.abs());
            }
            ca += tr.ca_probabilities().0[0];
            k += 1.0;
        }
    }
    ((s / n).sqrt() * 1e3, mx * 1e3, ca / k)
}

const GRID: [f64; 4] = [1.2, 1.7, 2.4, 3.4];

#[test]
fn a_sine_between_the_grids_frequencies_is_predicted_better() {
    // Measured (deterministic noise): 1.45 rad/s 2.1 mm against 4.5 mm, the oscillators
    // at 0.89 of the probability; 2.1 rad/s 6.3 mm against 9.0 mm, at 0.42.
    for (w, ratio, ca) in [(1.45, 0.6, 0.3), (2.1, 0.75, 0.7)] {
        let sine = move |t: f64| 0.03 * (w * t).sin();
        let (with, without) = (errors(&GRID, &sine), errors(&[], &sine));
        eprintln!("{w} rad/s: with {with:?}, without {without:?}");
        assert!(
            with.0 < ratio * without.0,
            "{w} rad/s: {with:?} against {without:?}"
        );
        assert!(with.2 < ca, "the oscillators' share: {with:?}");
    }
}

#[test]
fn below_their_period_the_oscillators_are_left_alone_and_restart_above_it() {
    let mut tr = ObjectTracker::new(3e-4, 1e-3, 0.5, 0.5, 8.0)
        .with_shrink_sigmas(1.0, 3.0)
        .with_motion_models(&GRID, 0.003, 0.01, 0.02, 0.1);
    let x = |t: f64| 0.03 * (1.45 * t).sin();
    let at = |p: f64| {
        Transform::from_parts(Vector3::new(p, 0.0, 0.0).into(), UnitQuaternion::identity())
    };
    tr.update(&at(x(0.0)), 0.0);
    let fresh = tr.pos_models;
    // A pose per 28 ms tick: no work, and the estimate is the constant-acceleration one.
    for k in 1..100 {
        let t = k as f64 * 0.028;
        tr.update(&at(x(t)), t);
    }
    assert_eq!(tr.pos_models, fresh);
    assert!(tr.models_stale);
    // Then one per 224 ms: they restart from that estimate and win the sine.
    let t0 = 99.0 * 0.028;
    for k in 1..80 {
        let t = t0 + k as f64 * 0.224;
        tr.update(&at(x(t)), t);
    }
    assert!(!tr.models_stale);
    assert!(
        tr.ca_probabilities().0[0] < 0.3,
        "{:?}",
        tr.ca_probabilities()
    );
}

#[test]
fn rest_a_ramp_and_a_slow_sine_are_predicted_no_worse() {
    let paths: [(&str, &dyn Fn(f64) -> f64); 3] = [
        ("rest", &|_| 0.0),
        ("ramp", &|t| 0.05 * t),
        ("slow sine", &|t| 0.03 * (0.6 * t).sin()),
    ];
    for (name, x) in paths {
        let (with, without) = (errors(&GRID, x), errors(&[], x));
        eprintln!("{name}: with {with:?}, without {without:?}");
        assert!(
            with.0 < 1.1 * without.0 + 0.05,
            "{name}: {with:?} against {without:?}"
        );
    }
}
