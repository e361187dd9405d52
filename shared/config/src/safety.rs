//! Limits the control process enforces on every correction before it reaches the arm.

use serde::{Deserialize, Serialize};

use crate::{Issue, Validate, validate::positive_f64};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// Largest translation per tick, millimetres.
    pub max_step_mm: f64,
    /// Largest rotation per tick, degrees.
    pub max_step_deg: f64,
    /// Largest accumulated translation from the start of ALTER, millimetres (per axis).
    pub max_total_mm: f64,
    /// Largest accumulated rotation from the start of ALTER, degrees.
    pub max_total_deg: f64,
    /// Workspace box for the gripper position, world frame, metres: [min x, min y, min z].
    pub workspace_min_m: [f64; 3],
    /// [max x, max y, max z].
    pub workspace_max_m: [f64; 3],
    /// After this long without a fresh pose the arm decelerates to hold, seconds.
    pub pose_timeout_s: f64,
    /// Time to decelerate to hold, seconds.
    pub hold_deceleration_s: f64,
    /// A pose that jumps more than this from the prediction is rejected, millimetres.
    pub outlier_mm: f64,
    /// Likewise in rotation, degrees.
    pub outlier_deg: f64,
}

impl Default for SafetySection {
    fn default() -> Self {
        Self {
            max_step_mm: 2.0,
            max_step_deg: 0.5,
            max_total_mm: 200.0,
            max_total_deg: 30.0,
            workspace_min_m: [-0.9, -0.9, -0.5],
            workspace_max_m: [0.9, 0.9, 1.2],
            pose_timeout_s: 0.3,
            hold_deceleration_s: 0.2,
            outlier_mm: 60.0,
            outlier_deg: 15.0,
        }
    }
}

impl Validate for SafetySection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        for (name, v, unit) in [
            ("max_step_mm", self.max_step_mm, "millimetres"),
            ("max_step_deg", self.max_step_deg, "degrees"),
            ("max_total_mm", self.max_total_mm, "millimetres"),
            ("max_total_deg", self.max_total_deg, "degrees"),
            ("pose_timeout_s", self.pose_timeout_s, "seconds"),
            ("hold_deceleration_s", self.hold_deceleration_s, "seconds"),
            ("outlier_mm", self.outlier_mm, "millimetres"),
            ("outlier_deg", self.outlier_deg, "degrees"),
        ] {
            positive_f64(issues, &format!("{key}.{name}"), v, unit);
        }
        for i in 0..3 {
            if self.workspace_min_m[i].partial_cmp(&self.workspace_max_m[i])
                != Some(std::cmp::Ordering::Less)
            {
                issues.push(Issue::new(
                    format!("{key}.workspace_max_m[{i}]"),
                    format!(
                        "expected a maximum above the minimum {}, got {}",
                        self.workspace_min_m[i], self.workspace_max_m[i]
                    ),
                ));
            }
        }
    }
}
