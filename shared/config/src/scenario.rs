//! A run's program: steps of the desired pose, and the object's own motion in the world.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    pose::PoseSpec,
    validate::{finite_all, positive_f64, range_f64},
};

/// The object's motion, world frame, relative to where it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ObjectMotion {
    /// Does not move.
    Still,
    /// Jumps to each offset at its time.
    Steps {
        times_s: Vec<f64>,
        offsets: Vec<PoseSpec>,
    },
    /// Moves at a constant velocity.
    ConstantVelocity {
        velocity_m_s: [f64; 3],
        angular_velocity_deg_s: [f64; 3],
    },
    /// A smooth path: per-axis sines, amplitude and period (translation in metres, rotation
    /// in degrees); changes direction every half period.
    Sine {
        amplitude: PoseSpec,
        period_s: [f64; 6],
    },
}

/// A step of the desired pose at a time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesiredStep {
    pub at_s: f64,
    /// Added to the configured desired pose (`control.desired`): translation, then rotation.
    pub offset: PoseSpec,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioSection {
    /// Length of the run, seconds (`servo demo` ends by itself after it).
    pub duration_s: f64,
    /// Where the object starts relative to the camera's start pose (C_H_O at t = 0).
    pub object_start: PoseSpec,
    /// Steps of the desired pose.
    pub desired_steps: Vec<DesiredStep>,
    /// The object's motion starts at this time.
    pub motion_start_s: f64,
    pub motion: ObjectMotion,
}

impl Default for ScenarioSection {
    fn default() -> Self {
        Self {
            duration_s: 60.0,
            object_start: PoseSpec::new([0.0, 0.0, 0.6], [0.0, 0.0, 0.0]),
            desired_steps: Vec::new(),
            motion_start_s: 0.0,
            motion: ObjectMotion::Still,
        }
    }
}

impl Validate for ScenarioSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        positive_f64(
            issues,
            &format!("{key}.duration_s"),
            self.duration_s,
            "seconds",
        );
        self.object_start
            .validate(&format!("{key}.object_start"), issues);
        for (i, s) in self.desired_steps.iter().enumerate() {
            range_f64(
                issues,
                &format!("{key}.desired_steps[{i}].at_s"),
                s.at_s,
                0.0,
                1e6,
                "seconds",
            );
            s.offset
                .validate(&format!("{key}.desired_steps[{i}].offset"), issues);
        }
        range_f64(
            issues,
            &format!("{key}.motion_start_s"),
            self.motion_start_s,
            0.0,
            1e6,
            "seconds",
        );
        let m = format!("{key}.motion");
        match &self.motion {
            ObjectMotion::Still => {}
            ObjectMotion::Steps { times_s, offsets } => {
                if times_s.len() != offsets.len() {
                    issues.push(Issue::new(
                        format!("{m}.offsets"),
                        format!(
                            "expected one offset per time ({}), got {}",
                            times_s.len(),
                            offsets.len()
                        ),
                    ));
                }
                finite_all(issues, &format!("{m}.times_s"), times_s);
            }
            ObjectMotion::ConstantVelocity {
                velocity_m_s,
                angular_velocity_deg_s,
            } => {
                finite_all(issues, &format!("{m}.velocity_m_s"), velocity_m_s);
                finite_all(
                    issues,
                    &format!("{m}.angular_velocity_deg_s"),
                    angular_velocity_deg_s,
                );
            }
            ObjectMotion::Sine {
                amplitude,
                period_s,
            } => {
                amplitude.validate(&format!("{m}.amplitude"), issues);
                for (i, p) in period_s.iter().enumerate() {
                    positive_f64(issues, &format!("{m}.period_s[{i}]"), *p, "seconds");
                }
            }
        }
    }
}
