//! A rigid transform as a configuration file writes it: translation in metres and rotation as an
//! axis-angle vector in degrees (direction = axis, length = angle), the same convention as
//! OpenCV's `rvec` but in degrees so that a person can read it.

use serde::{Deserialize, Serialize};

use crate::{Issue, validate::finite_all};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation, metres.
    pub translation_m: [f64; 3],
    /// Axis-angle rotation vector, degrees.
    pub rotation_deg: [f64; 3],
}

impl PoseSpec {
    pub fn new(translation_m: [f64; 3], rotation_deg: [f64; 3]) -> Self {
        Self {
            translation_m,
            rotation_deg,
        }
    }

    pub fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        finite_all(issues, &format!("{key}.translation_m"), &self.translation_m);
        finite_all(issues, &format!("{key}.rotation_deg"), &self.rotation_deg);
        let angle = self.rotation_deg.iter().map(|v| v * v).sum::<f64>().sqrt();
        if angle > 180.0 + 1e-9 {
            issues.push(Issue::new(
                format!("{key}.rotation_deg"),
                format!("expected a rotation of at most 180 degrees, got {angle:.3}"),
            ));
        }
    }
}
