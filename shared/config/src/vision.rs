//! Dot extraction and pose estimation settings of the vision process.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    validate::{range_f64, range_i64},
};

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
    /// A pose whose dots reproject with a larger RMS than this is rejected, pixels.
    pub max_reprojection_rms_px: f64,
    /// Least grey-level difference between a dot and its background.
    pub min_contrast: u8,
}

impl Default for VisionSection {
    fn default() -> Self {
        Self {
            estimator: EstimatorKind::Default,
            heuring_murray_iterations: 4,
            tracking: true,
            correct_centroid_bias: true,
            max_reprojection_rms_px: 2.0,
            min_contrast: 40,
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
        range_f64(
            issues,
            &format!("{key}.max_reprojection_rms_px"),
            self.max_reprojection_rms_px,
            0.01,
            100.0,
            "pixels",
        );
        range_i64(
            issues,
            &format!("{key}.min_contrast"),
            self.min_contrast as i64,
            4,
            250,
        );
    }
}
