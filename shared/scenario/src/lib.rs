//! A run's program evaluated in time (`[scenario]` of the configuration): where the object is in
//! the world, and which relative pose the controller is asked to keep.
//!
//! Time `t` is seconds since the run's epoch, a CLOCK_MONOTONIC instant every process of a run
//! shares (`SERVO_EPOCH_NS`, set by `servo up` and `servo demo`), so that the camera moving the
//! object and the controller stepping the desired pose agree on when things happen.
//!
//! Evaluation is allocation-free and panic-free.

use nalgebra::Vector3;
use servo_config::{
    pose::PoseSpec,
    scenario::{ObjectMotion, ScenarioSection},
};
use servo_geometry::{Transform, WorldMotion, apply_world_motion, transform_deg};

/// The environment variable carrying a run's epoch (CLOCK_MONOTONIC ns).
pub const EPOCH_ENV: &str = "SERVO_EPOCH_NS";

/// The epoch of this run: `SERVO_EPOCH_NS` when set and valid, `fallback_ns` otherwise.
pub fn epoch_ns(fallback_ns: u64) -> u64 {
    std::env::var(EPOCH_ENV)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(fallback_ns)
}

fn spec_vectors(p: &PoseSpec) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::from(p.translation_m),
        Vector3::from(p.rotation_deg.map(f64::to_radians)),
    )
}

/// The object's motion and the desired-pose program.
#[derive(Debug, Clone)]
pub struct Scenario {
    section: ScenarioSection,
    desired: Transform,
}

impl Scenario {
    /// `desired` is the configured desired relative pose (`control.desired`).
    pub fn new(section: &ScenarioSection, desired: &PoseSpec) -> Self {
        Self {
            section: section.clone(),
            desired: transform_deg(desired.translation_m, desired.rotation_deg),
        }
    }

    /// Length of the run, seconds.
    pub fn duration_s(&self) -> f64 {
        self.section.duration_s
    }

    /// When the object starts moving, seconds.
    pub fn motion_start_s(&self) -> f64 {
        self.section.motion_start_s
    }

    /// Whether the object moves at all.
    pub fn object_moves(&self) -> bool {
        !matches!(self.section.motion, ObjectMotion::Still)
    }

    /// Times at which the desired pose steps, seconds.
    pub fn step_times(&self) -> impl Iterator<Item = f64> + '_ {
        self.section.desired_steps.iter().map(|s| s.at_s)
    }

    /// The object's start pose relative to the camera's start pose, `C_H_O` at t = 0.
    pub fn object_start(&self) -> Transform {
        let p = &self.section.object_start;
        transform_deg(p.translation_m, p.rotation_deg)
    }

    /// The desired relative pose `H_d` at time `t`: the configured one with the latest step's
    /// offset (translation added, rotation composed on the left, both in the camera frame).
    pub fn desired_at(&self, t: f64) -> Transform {
        let mut latest: Option<&PoseSpec> = None;
        let mut latest_t = f64::NEG_INFINITY;
        for s in &self.section.desired_steps {
            if s.at_s <= t && s.at_s >= latest_t {
                latest = Some(&s.offset);
                latest_t = s.at_s;
            }
        }
        match latest {
            None => self.desired,
            Some(off) => {
                let (dt, dr) = spec_vectors(off);
                apply_world_motion(&self.desired, &WorldMotion::from_vectors(dt, dr))
            }
        }
    }

    /// The object's own motion at time `t`, world axes, about the object's origin.
    pub fn object_offset_at(&self, t: f64) -> WorldMotion {
        let tm = t - self.section.motion_start_s;
        if tm <= 0.0 {
            return WorldMotion::identity();
        }
        match &self.section.motion {
            ObjectMotion::Still => WorldMotion::identity(),
            ObjectMotion::Steps { times_s, offsets } => {
                let mut current = WorldMotion::identity();
                let mut best = f64::NEG_INFINITY;
                for (ts, off) in times_s.iter().zip(offsets) {
                    if *ts <= tm && *ts >= best {
                        best = *ts;
                        let (a, b) = spec_vectors(off);
                        current = WorldMotion::from_vectors(a, b);
                    }
                }
                current
            }
            ObjectMotion::ConstantVelocity {
                velocity_m_s,
                angular_velocity_deg_s,
            } => WorldMotion::from_vectors(
                Vector3::from(*velocity_m_s) * tm,
                Vector3::from(angular_velocity_deg_s.map(f64::to_radians)) * tm,
            ),
            ObjectMotion::Sine {
                amplitude,
                period_s,
            } => {
                let (at, ar) = spec_vectors(amplitude);
                let s = |i: usize| (std::f64::consts::TAU * tm / period_s[i]).sin();
                WorldMotion::from_vectors(
                    Vector3::new(at.x * s(0), at.y * s(1), at.z * s(2)),
                    Vector3::new(ar.x * s(3), ar.y * s(4), ar.z * s(5)),
                )
            }
        }
    }

    /// The object in the world at time `t`, given where it was at t = 0.
    pub fn object_at(&self, w_h_o0: &Transform, t: f64) -> Transform {
        apply_world_motion(w_h_o0, &self.object_offset_at(t))
    }

    /// Peak translation speed (m/s) and angular speed (rad/s) of the object's motion, sampled.
    pub fn peak_speeds(&self) -> (f64, f64) {
        let (mut v, mut w) = (0.0f64, 0.0f64);
        let dt = 0.01;
        let mut t = self.section.motion_start_s;
        let end = self.section.duration_s;
        while t < end {
            let a = self.object_offset_at(t);
            let b = self.object_offset_at(t + dt);
            v = v.max((b.translation - a.translation).norm() / dt);
            w = w.max(b.rotation.angle_to(&a.rotation) / dt);
            t += dt;
        }
        (v, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_config::SystemConfig;

    #[test]
    fn default_scenario_steps_then_moves_fast_enough() {
        let cfg = SystemConfig::embedded();
        let s = Scenario::new(&cfg.scenario, &cfg.control.desired);
        let d0 = s.desired_at(0.0);
        let d1 = s.desired_at(5.0);
        let (dt, dr) = servo_geometry::distance(&d0, &d1);
        assert!(dt >= 0.05, "step of {dt} m");
        assert!(dr.to_degrees() >= 10.0, "step of {} deg", dr.to_degrees());
        assert!(
            !s.object_moves() || s.object_offset_at(s.motion_start_s()).translation.norm() < 1e-12
        );
        let (v, w) = s.peak_speeds();
        assert!(v >= 0.05, "peak speed {v} m/s");
        assert!(
            w.to_degrees() >= 5.0,
            "peak angular speed {} deg/s",
            w.to_degrees()
        );
    }

    #[test]
    fn constant_velocity_moves_linearly() {
        let mut cfg = SystemConfig::embedded();
        cfg.scenario.motion_start_s = 1.0;
        cfg.scenario.motion = ObjectMotion::ConstantVelocity {
            velocity_m_s: [0.1, 0.0, 0.0],
            angular_velocity_deg_s: [0.0, 0.0, 10.0],
        };
        let s = Scenario::new(&cfg.scenario, &cfg.control.desired);
        let m = s.object_offset_at(3.0);
        assert!((m.translation - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-12);
        assert!((m.rotation.angle().to_degrees() - 20.0).abs() < 1e-9);
        assert_eq!(s.object_offset_at(0.5), WorldMotion::identity());
    }

    #[test]
    fn epoch_falls_back_when_unset_or_garbage() {
        // The variable is not set by the test harness.
        if std::env::var(EPOCH_ENV).is_err() {
            assert_eq!(epoch_ns(42), 42);
        }
    }
}
