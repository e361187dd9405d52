//! OpenCV's IPPE for planar targets (`SOLVEPNP_IPPE`) followed by `solvePnPRefineLM`, on the
//! undistorted normalised points (identity camera matrix, no distortion). OpenCV allocates its
//! matrices per call: fine for offline use and comparison, not the default for the loop.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use opencv::{
    calib3d,
    core::{Mat, Point2d, Point3d, TermCriteria, TermCriteria_Type, Vector},
    prelude::*,
};

use super::{EstimatorKind, Observations, PoseEstimator};
use crate::Rejection;

/// IPPE + LM through OpenCV.
#[derive(Debug, Default)]
pub struct Ippe;

impl PoseEstimator for Ippe {
    fn kind(&self) -> EstimatorKind {
        EstimatorKind::Ippe
    }

    fn estimate(
        &mut self,
        obs: &Observations<'_>,
        _seed: Option<&Isometry3<f64>>,
    ) -> Result<Isometry3<f64>, Rejection> {
        solve(obs).map_err(|reason| Rejection::PoseFailed {
            estimator: "ippe",
            reason,
        })
    }
}

fn solve(obs: &Observations<'_>) -> Result<Isometry3<f64>, &'static str> {
    if obs.object.len() < 4 {
        return Err("fewer than 4 points");
    }
    let object: Vector<Point3d> = obs
        .object
        .iter()
        .map(|o| Point3d::new(o[0], o[1], 0.0))
        .collect();
    let image: Vector<Point2d> = obs.image.iter().map(|m| Point2d::new(m[0], m[1])).collect();
    let k = Mat::from_slice_2d(&[[1.0f64, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        .map_err(|_| "opencv")?;
    let d = Mat::default();
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    let ok = calib3d::solve_pnp(
        &object,
        &image,
        &k,
        &d,
        &mut rvec,
        &mut tvec,
        false,
        calib3d::SOLVEPNP_IPPE,
    )
    .map_err(|_| "solvePnP (IPPE) failed")?;
    if !ok {
        return Err("solvePnP (IPPE) found no pose");
    }
    let crit = TermCriteria::new(
        TermCriteria_Type::EPS as i32 + TermCriteria_Type::COUNT as i32,
        20,
        f64::EPSILON,
    )
    .map_err(|_| "opencv")?;
    calib3d::solve_pnp_refine_lm(&object, &image, &k, &d, &mut rvec, &mut tvec, crit)
        .map_err(|_| "solvePnPRefineLM failed")?;
    let r = mat3(&rvec)?;
    let t = mat3(&tvec)?;
    if t.z <= 0.0 {
        return Err("target behind the camera");
    }
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(r),
    ))
}

fn mat3(m: &Mat) -> Result<Vector3<f64>, &'static str> {
    let mut d = Mat::default();
    m.convert_to(&mut d, opencv::core::CV_64F, 1.0, 0.0)
        .map_err(|_| "opencv")?;
    let s = d.data_typed::<f64>().map_err(|_| "opencv")?;
    if s.len() != 3 {
        return Err("unexpected rvec/tvec shape");
    }
    Ok(Vector3::new(s[0], s[1], s[2]))
}
