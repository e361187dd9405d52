//! The run's tracking figures from the ground-truth error of every frame: the whole scenario
//! after convergence, the worst second of it, and each phase (the desired step's settling, the
//! converged still part, the first seconds of the object's motion, the motion after them).
//!
//! Convergence: after the desired pose's last step (or the run's start without one), the
//! first instant from which the error stays within [`BAND_MM`] and [`BAND_DEG`] for
//! [`BAND_HOLD_S`]. Figures "after convergence" run from there to the end, so the transient of
//! the motion's start and every later excursion count; the old figure (from 3 s after the
//! motion starts) is the "motion" phase.
//!
//! Outages ([`outages`]): per vision fault, the error from the fault to [`AFTER_BACK_S`] after
//! poses came back, and beside them the steady state, the figures after convergence with every
//! fault's window left out.

use servo_report::{OutageWindow, Outages, Tracking, TrackingWindow};
use servo_scenario::Scenario;

use crate::monitor::ErrorSample;

/// The convergence band: translation, millimetres.
pub const BAND_MM: f64 = 2.0;
/// The convergence band: rotation, degrees.
pub const BAND_DEG: f64 = 0.2;
/// How long the error must stay in the band, seconds.
pub const BAND_HOLD_S: f64 = 1.0;
/// The part of the motion's start counted apart ("motion start"), seconds.
pub const MOTION_START_S: f64 = 3.0;

/// An outage's window ends this long after poses came back, seconds.
pub const AFTER_BACK_S: f64 = 1.0;

/// One vision fault of a run, as [`outages`] takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultTimes {
    /// "kill", "stop", "restart", "kill-camera".
    pub kind: String,
    /// The fault, run seconds.
    pub at_s: f64,
    /// A stop's SIGCONT.
    pub cont_s: Option<f64>,
    /// The first good pose after the fault (after the SIGCONT of a stop).
    pub back_s: Option<f64>,
}

/// Per fault, the error from the fault to [`AFTER_BACK_S`] after poses came back (to `end_s`
/// when they never did); and the steady state: the samples from `from_s` (convergence) to
/// `end_s` outside every fault's window.
pub fn outages(errors: &[ErrorSample], faults: &[FaultTimes], from_s: f64, end_s: f64) -> Outages {
    let windows: Vec<(f64, f64)> = faults
        .iter()
        .map(|f| {
            let to = f.back_s.map_or(end_s, |b| (b + AFTER_BACK_S).min(end_s));
            (f.at_s, to)
        })
        .collect();
    let faults = faults
        .iter()
        .zip(&windows)
        .map(|(f, &(from, to))| {
            let w = window(&f.kind, errors, from, to);
            OutageWindow {
                kind: f.kind.clone(),
                at_s: f.at_s,
                cont_s: f.cont_s,
                poses_back_s: f.back_s,
                to_s: to,
                samples: w.samples,
                max_mm: w.max_mm,
                max_deg: w.max_deg,
                rms_mm: w.rms_mm,
                rms_deg: w.rms_deg,
            }
        })
        .collect();
    let steady: Vec<ErrorSample> = errors
        .iter()
        .filter(|e| !windows.iter().any(|&(a, b)| e.t_s >= a && e.t_s < b))
        .copied()
        .collect();
    Outages {
        faults,
        steady_state: window("steady state", &steady, from_s, end_s),
    }
}

/// The figures of `errors` (in time order) between `from_s` (included) and `to_s`.
pub fn window(name: &str, errors: &[ErrorSample], from_s: f64, to_s: f64) -> TrackingWindow {
    let sel: Vec<&ErrorSample> = errors
        .iter()
        .filter(|e| e.t_s >= from_s && e.t_s < to_s)
        .collect();
    let n = sel.len().max(1) as f64;
    let rms =
        |f: fn(&ErrorSample) -> f64| (sel.iter().map(|e| f(e).powi(2)).sum::<f64>() / n).sqrt();
    let max = |f: fn(&ErrorSample) -> f64| sel.iter().map(|e| f(e)).fold(0.0, f64::max);
    TrackingWindow {
        name: name.to_string(),
        from_s,
        to_s,
        samples: sel.len(),
        rms_mm: rms(|e| e.mm),
        max_mm: max(|e| e.mm),
        rms_deg: rms(|e| e.deg),
        max_deg: max(|e| e.deg),
    }
}

/// When the error settles after `after_s`: the first sample from which every sample of the next
/// [`BAND_HOLD_S`] is in the band (and the run goes on that long).
pub fn converged_s(errors: &[ErrorSample], after_s: f64) -> Option<f64> {
    let end = errors.last()?.t_s;
    let mut start: Option<f64> = None;
    for e in errors.iter().filter(|e| e.t_s >= after_s) {
        if e.mm <= BAND_MM && e.deg <= BAND_DEG {
            let s = *start.get_or_insert(e.t_s);
            if e.t_s - s >= BAND_HOLD_S {
                return Some(s);
            }
        } else {
            start = None;
        }
    }
    start.filter(|s| end - s >= BAND_HOLD_S)
}

/// The one-second window after `from_s` with the largest translation RMS (windows start at
/// every sample).
pub fn worst_second(errors: &[ErrorSample], from_s: f64, end_s: f64) -> Option<TrackingWindow> {
    let sel: Vec<&ErrorSample> = errors.iter().filter(|e| e.t_s >= from_s).collect();
    let mut best: Option<(f64, f64)> = None;
    let (mut j, mut sum) = (0usize, 0.0f64);
    for i in 0..sel.len() {
        if sel[i].t_s + 1.0 > end_s + 1e-9 {
            break;
        }
        while j < sel.len() && sel[j].t_s < sel[i].t_s + 1.0 {
            sum += sel[j].mm * sel[j].mm;
            j += 1;
        }
        let ms = sum / (j - i) as f64;
        if best.is_none_or(|(b, _)| ms > b) {
            best = Some((ms, sel[i].t_s));
        }
        sum -= sel[i].mm * sel[i].mm;
    }
    best.map(|(_, t)| window("worst second", errors, t, t + 1.0))
}

/// The tracking figures of a run of `scenario` whose ground-truth errors are `errors`, ending
/// at `end_s`.
pub fn tracking(errors: &[ErrorSample], scenario: &Scenario, end_s: f64) -> Tracking {
    let end_s = errors.last().map_or(end_s, |e| e.t_s.max(end_s) + 1e-9);
    let last_step = scenario.step_times().fold(0.0, f64::max);
    let converged = converged_s(errors, last_step);
    let moves = scenario.object_moves();
    let motion_s = scenario.motion_start_s();
    // Without convergence the figures start where they used to: 3 s after the motion starts
    // (or after the last step when the object does not move).
    let from_s = converged.unwrap_or(if moves {
        motion_s + MOTION_START_S
    } else {
        last_step + MOTION_START_S
    });
    let all = window("after convergence", errors, from_s, end_s);
    let mut phases = Vec::new();
    if let Some(c) = converged {
        phases.push(window("step settling", errors, last_step, c));
    }
    if moves {
        if from_s < motion_s {
            phases.push(window("still", errors, from_s, motion_s));
        }
        phases.push(window(
            "motion start",
            errors,
            motion_s.max(from_s),
            motion_s + MOTION_START_S,
        ));
        phases.push(window("motion", errors, motion_s + MOTION_START_S, end_s));
    } else {
        phases.push(window("still", errors, from_s, end_s));
    }
    phases.retain(|p| p.samples > 0);
    Tracking {
        rms_mm: all.rms_mm,
        max_mm: all.max_mm,
        rms_deg: all.rms_deg,
        max_deg: all.max_deg,
        samples: all.samples,
        from_s,
        window: match converged {
            Some(_) => format!(
                "true relative pose (camera ground truth) against the desired pose, from convergence after the last step (within {BAND_MM} mm and {BAND_DEG} degree for {BAND_HOLD_S} s) to the end"
            ),
            None => format!(
                "true relative pose against the desired pose; the error never settled within {BAND_MM} mm and {BAND_DEG} degree after the last step, so from {from_s:.0} s to the end"
            ),
        },
        converged_s: converged,
        worst_second: worst_second(errors, from_s, end_s),
        phases,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(f: impl Fn(f64) -> f64) -> Vec<ErrorSample> {
        (0..6000)
            .map(|k| {
                let t = k as f64 * 0.01;
                ErrorSample {
                    t_s: t,
                    mm: f(t),
                    deg: f(t) * 0.1,
                }
            })
            .collect()
    }

    #[test]
    fn convergence_is_the_first_second_inside_the_band_after_the_step() {
        // 50 mm at the step (2 s), decaying to 0.5 mm; a 6 mm excursion at 41 s.
        let e = series(|t| {
            if t < 2.0 {
                0.5
            } else {
                0.5 + 50.0 * (-(t - 2.0) / 0.3).exp()
                    + if (41.0..41.5).contains(&t) { 5.5 } else { 0.0 }
            }
        });
        let c = converged_s(&e, 2.0).unwrap();
        // 0.5 + 50 exp(-x/0.3) <= 2 (and 0.2 degree, the same curve a tenth) from x = 1.05 s.
        assert!((c - 3.06).abs() < 0.02, "{c}");
        let w = worst_second(&e, c, 60.0).unwrap();
        assert!(w.from_s > 40.4 && w.from_s <= 41.0, "{w:?}");
        assert!((w.max_mm - 6.0).abs() < 1e-9);
    }

    #[test]
    fn each_outage_is_measured_to_a_second_after_poses_return_and_left_out_of_the_steady_state() {
        // 1 mm everywhere; a stop at 20 s (SIGCONT at 21 s, poses back at 21.1 s) costs up to
        // 6 mm; a kill at 40 s whose poses never came back 3 mm from there on.
        let e = series(|t| {
            if (20.0..21.5).contains(&t) {
                6.0 - (t - 20.0)
            } else if t >= 40.0 {
                3.0
            } else {
                1.0
            }
        });
        let faults = [
            FaultTimes {
                kind: "stop".into(),
                at_s: 20.0,
                cont_s: Some(21.0),
                back_s: Some(21.1),
            },
            FaultTimes {
                kind: "kill".into(),
                at_s: 40.0,
                cont_s: None,
                back_s: None,
            },
        ];
        let o = outages(&e, &faults, 5.0, 60.0);
        assert_eq!(o.faults.len(), 2);
        let stop = &o.faults[0];
        assert_eq!((stop.kind.as_str(), stop.to_s), ("stop", 22.1));
        assert!(stop.max_mm > 5.98 && stop.max_mm <= 6.0, "{stop:?}");
        let kill = &o.faults[1];
        assert_eq!((kill.to_s, kill.poses_back_s), (60.0, None));
        assert!((kill.max_mm - 3.0).abs() < 1e-9, "{kill:?}");
        // The steady state: 1 mm, from convergence, the windows left out.
        let s = &o.steady_state;
        assert!(
            (s.max_mm - 1.0).abs() < 1e-9 && (s.rms_mm - 1.0).abs() < 1e-9,
            "{s:?}"
        );
        // 5 to 60 s at 100 a second, less the stop's 2.1 s and the kill's 20 s.
        assert!(s.samples.abs_diff(5500 - 210 - 2000) <= 2, "{s:?}");
    }

    #[test]
    fn an_error_that_never_settles_has_no_convergence() {
        let e = series(|_| 3.0);
        assert_eq!(converged_s(&e, 2.0), None);
        // Inside the band only in the run's last half second: not a second, not converged.
        let e = series(|t| if t > 59.5 { 0.1 } else { 3.0 });
        assert_eq!(converged_s(&e, 2.0), None);
    }
}
