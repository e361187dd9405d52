//! Pose estimators behind one trait, [`PoseEstimator`]: the object pose in the camera frame
//! (X_cam = R X_obj + t) from dot centres in undistorted normalised image coordinates and their
//! object-plane positions.
//!
//! - [`tsai::Tsai`]: Tsai's radial alignment constraint for coplanar points, solved with the
//!   origin moved to a corner dot (so a centred target does not make it singular).
//! - [`heuring_murray::HeuringMurray`]: the incremental small-rotation method of the paper,
//!   iterated, seeded by the previous pose or by Tsai.
//! - [`ippe::Ippe`]: OpenCV's IPPE followed by `solvePnPRefineLM`.
//! - [`refine::GaussNewton`] (the default): homography initialisation (or the previous pose)
//!   and Levenberg-Marquardt on the reprojection error in pixels.
//!
//! [`bias`] corrects the perspective bias of dot centroids (Heikkila 2000) given a pose.
//! Except for IPPE (OpenCV allocates), nothing here allocates or panics; all are fit for the
//! vision loop.

pub mod bias;
pub mod heuring_murray;
pub mod ippe;
pub mod linalg;
pub mod refine;
pub mod tsai;

use nalgebra::{Isometry3, Point3};
pub use servo_config::vision::EstimatorKind;

use crate::Rejection;

/// Point correspondences: object-plane positions (metres, z = 0) and undistorted normalised
/// image coordinates (x = X/Z, y = Y/Z), in the same order; `fx`, `fy` scale residuals to pixels.
#[derive(Debug, Clone, Copy)]
pub struct Observations<'a> {
    pub object: &'a [[f64; 2]],
    pub image: &'a [[f64; 2]],
    pub fx: f64,
    pub fy: f64,
}

impl Observations<'_> {
    /// RMS reprojection error of `pose`, pixels (in the undistorted image).
    pub fn rms_px(&self, pose: &Isometry3<f64>) -> f64 {
        let mut s = 0.0;
        for (o, m) in self.object.iter().zip(self.image) {
            let q = pose * Point3::new(o[0], o[1], 0.0);
            if q.z <= 0.0 {
                return f64::INFINITY;
            }
            let (ex, ey) = ((q.x / q.z - m[0]) * self.fx, (q.y / q.z - m[1]) * self.fy);
            s += ex * ex + ey * ey;
        }
        (s / self.object.len().max(1) as f64).sqrt()
    }
}

/// One pose estimator.
pub trait PoseEstimator: std::fmt::Debug + Send {
    /// Which estimator this is.
    fn kind(&self) -> EstimatorKind;
    /// The pose of the object in the camera frame. `seed` is the previous frame's pose when
    /// tracking (estimators that iterate start from it).
    fn estimate(
        &mut self,
        obs: &Observations<'_>,
        seed: Option<&Isometry3<f64>>,
    ) -> Result<Isometry3<f64>, Rejection>;
}

/// The stable name of an estimator, as `--method` and JSON spell it.
pub fn name(kind: EstimatorKind) -> &'static str {
    match kind {
        EstimatorKind::Tsai => "tsai",
        EstimatorKind::HeuringMurray => "heuring-murray",
        EstimatorKind::Ippe => "ippe",
        EstimatorKind::Default => "default",
    }
}

/// Parses an estimator name (`tsai`, `heuring-murray`, `ippe`, `default`).
pub fn parse_name(s: &str) -> Option<EstimatorKind> {
    [
        EstimatorKind::Tsai,
        EstimatorKind::HeuringMurray,
        EstimatorKind::Ippe,
        EstimatorKind::Default,
    ]
    .into_iter()
    .find(|k| name(*k) == s)
}

/// Builds an estimator.
pub fn make(kind: EstimatorKind, heuring_murray_iterations: u32) -> Box<dyn PoseEstimator> {
    match kind {
        EstimatorKind::Tsai => Box::new(tsai::Tsai::default()),
        EstimatorKind::HeuringMurray => Box::new(heuring_murray::HeuringMurray::new(
            heuring_murray_iterations,
        )),
        EstimatorKind::Ippe => Box::new(ippe::Ippe),
        EstimatorKind::Default => Box::new(refine::GaussNewton::default()),
    }
}
