//! Dot extraction and pose estimation settings of the vision process.

use serde::{Deserialize, Serialize};

use crate::{Issue, Validate, validate::range_i64};

/// The pose estimators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    Tsai,
    HeuringMurray,
    Ippe,
    /// The estimator judged best for servoing (see docs/VISION.md).
    Default,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionSection {
    pub estimator: EstimatorKind,
    /// Iterations of the Heuring-Murray method (the paper stops at 4).
    pub heuring_murray_iterations: u32,
    /// Search windows around predicted dots instead of the full frame, when tracking.
    pub tracking: bool,
    /// Correct the perspective bias of dot centroids.
    pub correct_centroid_bias: bool,
}

impl Default for VisionSection {
    fn default() -> Self {
        Self {
            estimator: EstimatorKind::Default,
            heuring_murray_iterations: 4,
            tracking: true,
            correct_centroid_bias: true,
        }
    }
}

impl Validate for VisionSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_i64(
            issues,
            &format!("{key}.heuring_murray_iterations"),
            self.heuring_murray_iterations as i64,
            1,
            100,
        );
    }
}
