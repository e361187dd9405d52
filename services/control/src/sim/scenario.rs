//! The scenarios: what the object does (and so what the loop must follow).
//!
//! One-coordinate scenarios, on the design model in its own units and on the multi-rate model
//! along world x in metres: `step` (1, or 50 mm), `ramp` (1 per second, or 50 mm/s), `sine`
//! (amplitude 1, or 30 mm, period 4 s). Six-coordinate scenarios on the multi-rate model:
//! `step6`, a step of (40, -30, 50) mm and (6, -4, 8) degrees; `moving6`, a constant velocity of
//! (30, -20, 10) mm/s and (1.5, -1, 2) deg/s plus sines of (20, 20, 10) mm at 0.2 Hz and
//! (3, 3, 3) degrees at 0.15 Hz. Every scenario starts at t = 0 from rest at the desired pose.

use std::f64::consts::TAU;

use nalgebra::Vector3;

/// A scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    Step,
    Ramp,
    Sine,
    Step6,
    Moving6,
}

/// Sine period of the one-coordinate `sine` scenario, seconds.
pub const SINE_PERIOD_S: f64 = 4.0;

impl Scenario {
    /// From its command-line name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "step" => Self::Step,
            "ramp" => Self::Ramp,
            "sine" => Self::Sine,
            "step6" => Self::Step6,
            "moving6" => Self::Moving6,
            _ => return None,
        })
    }

    /// Its command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Step => "step",
            Self::Ramp => "ramp",
            Self::Sine => "sine",
            Self::Step6 => "step6",
            Self::Moving6 => "moving6",
        }
    }

    /// Whether it is a step (metrics of a step response) or a tracking scenario.
    pub fn is_step(self) -> bool {
        matches!(self, Self::Step | Self::Step6)
    }

    /// Whether it moves all six coordinates.
    pub fn is_six(self) -> bool {
        matches!(self, Self::Step6 | Self::Moving6)
    }

    /// Simulated duration, seconds.
    pub fn duration_s(self) -> f64 {
        match self {
            Self::Step | Self::Step6 => 10.0,
            _ => 16.0,
        }
    }

    /// The transient cut for tracking metrics: samples before this time are not counted.
    pub fn transient_s(self) -> f64 {
        4.0
    }

    /// The reference of a one-coordinate scenario in unit scale at time t (0 before t = 0).
    pub fn unit_reference(self, t: f64) -> f64 {
        if t < 0.0 {
            return 0.0;
        }
        match self {
            Self::Step | Self::Step6 => 1.0,
            Self::Ramp | Self::Moving6 => t,
            Self::Sine => (TAU * t / SINE_PERIOD_S).sin(),
        }
    }

    /// The object's displacement from its initial pose at time t, world axes: translation (m)
    /// and rotation vector (rad, applied as `R(t) = exp(w) R0`).
    pub fn object_offset(self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        if t < 0.0 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let deg = |x: f64, y: f64, z: f64| Vector3::new(x, y, z).map(f64::to_radians);
        match self {
            Self::Step | Self::Ramp | Self::Sine => (
                Vector3::new(
                    self.one_coordinate_scale_m() * self.unit_reference(t),
                    0.0,
                    0.0,
                ),
                Vector3::zeros(),
            ),
            Self::Step6 => (Vector3::new(0.04, -0.03, 0.05), deg(6.0, -4.0, 8.0)),
            Self::Moving6 => {
                let s = (TAU * 0.2 * t).sin();
                let c = (TAU * 0.2 * t).cos() - 1.0;
                let r = (TAU * 0.15 * t).sin();
                (
                    Vector3::new(
                        0.030 * t + 0.020 * s,
                        -0.020 * t + 0.020 * c,
                        0.010 * t + 0.010 * s,
                    ),
                    deg(1.5 * t + 3.0 * r, 3.0 * r - t, 2.0 * t - 3.0 * r),
                )
            }
        }
    }

    /// The metres that one unit of a one-coordinate scenario is on the multi-rate model:
    /// 50 mm (step), 50 mm/s (ramp), 30 mm (sine amplitude).
    pub fn one_coordinate_scale_m(self) -> f64 {
        match self {
            Self::Sine => 0.03,
            _ => 0.05,
        }
    }
}
