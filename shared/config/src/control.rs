//! The control law of the control process and the pose chain it works on: the desired relative
//! pose, the hand-eye transform it is told, the vision period.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    pose::PoseSpec,
    validate::{positive_f64, range_f64, range_i64},
};

/// The controllers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Proportional, the paper's baseline.
    P,
    /// The paper's pole-placement controller, equation (7).
    PolePlacement,
    /// The paper's Smith predictor, equation (8).
    Smith,
    /// Ours: target-motion estimation with velocity feedforward and delay prediction.
    Tracking,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSection {
    pub controller: ControllerKind,
    /// Gain of the proportional controller.
    pub gain: f64,
    /// Closed-loop poles of the pole-placement design, "re+imi" strings.
    pub poles: Vec<String>,
    /// Smith predictor parameters of equation (8).
    pub smith_a: f64,
    pub smith_b: f64,
    pub smith_k: f64,
    /// Vision period in arm ticks (8 in the paper); the controller steps once per vision sample.
    pub vision_ticks: u32,
    /// Desired pose of the object in the camera frame, H_d (C_H_O wanted).
    pub desired: PoseSpec,
    /// The hand-eye transform the controller is told, G_H_C (camera in the gripper frame).
    pub hand_eye: PoseSpec,
}

impl Default for ControlSection {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Tracking,
            gain: 0.3,
            poles: [
                "0.15",
                "0.36+0.15i",
                "0.36-0.15i",
                "0.17+0.175i",
                "0.17-0.175i",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            smith_a: 7.0,
            smith_b: 1.0,
            smith_k: 0.08,
            vision_ticks: 8,
            desired: PoseSpec::new([0.0, 0.0, 0.6], [0.0, 0.0, 0.0]),
            hand_eye: PoseSpec::new([0.0, 0.0, 0.05], [0.0, 0.0, 0.0]),
        }
    }
}

impl Validate for ControlSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_f64(issues, &format!("{key}.gain"), self.gain, 0.0, 10.0, "");
        positive_f64(issues, &format!("{key}.smith_k"), self.smith_k, "");
        range_i64(
            issues,
            &format!("{key}.vision_ticks"),
            self.vision_ticks as i64,
            1,
            1000,
        );
        self.desired.validate(&format!("{key}.desired"), issues);
        self.hand_eye.validate(&format!("{key}.hand_eye"), issues);
        if self.desired.translation_m[2] <= 0.0 {
            issues.push(Issue::new(
                format!("{key}.desired.translation_m"),
                "expected the object in front of the camera (z > 0)",
            ));
        }
    }
}
