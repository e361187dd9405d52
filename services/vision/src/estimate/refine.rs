//! The default estimator: a planar homography (or the previous pose while tracking) refined by
//! Levenberg-Marquardt on the reprojection error in pixels. Fast (a 6 x 6 system per
//! iteration), accurate, and well-behaved at the centred, fronto-parallel poses servoing lives
//! at. No allocation, no panic.

use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};

use super::{EstimatorKind, Observations, PoseEstimator, linalg};
use crate::Rejection;

/// Homography start + Levenberg-Marquardt.
#[derive(Debug, Clone, Copy)]
pub struct GaussNewton {
    /// Most iterations of the refinement.
    pub max_iterations: u32,
}

impl Default for GaussNewton {
    fn default() -> Self {
        Self { max_iterations: 20 }
    }
}

impl PoseEstimator for GaussNewton {
    fn kind(&self) -> EstimatorKind {
        EstimatorKind::Default
    }

    fn estimate(
        &mut self,
        obs: &Observations<'_>,
        seed: Option<&Isometry3<f64>>,
    ) -> Result<Isometry3<f64>, Rejection> {
        let fail = |reason| Rejection::PoseFailed {
            estimator: "default",
            reason,
        };
        let start = match seed {
            Some(s) if obs.rms_px(s) < 50.0 => *s,
            _ => {
                let h = linalg::homography(obs.object, obs.image)
                    .ok_or(fail("degenerate homography"))?;
                linalg::pose_from_homography(&h).ok_or(fail("degenerate homography"))?
            }
        };
        refine(obs, &start, self.max_iterations).ok_or(fail("refinement diverged"))
    }
}

/// Sum of squared pixel residuals.
fn cost(obs: &Observations<'_>, pose: &Isometry3<f64>) -> f64 {
    let r = obs.rms_px(pose);
    r * r * obs.object.len() as f64
}

/// Levenberg-Marquardt on the reprojection error, from `start`. `None` if the start or the
/// result is not in front of the camera.
pub fn refine(
    obs: &Observations<'_>,
    start: &Isometry3<f64>,
    max_iterations: u32,
) -> Option<Isometry3<f64>> {
    let mut pose = *start;
    let mut c = cost(obs, &pose);
    if !c.is_finite() || obs.object.len() < 3 {
        return None;
    }
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SMatrix::<f64, 6, 1>::zeros();
        let r = pose.rotation.to_rotation_matrix();
        for (o, m) in obs.object.iter().zip(obs.image) {
            let y = r * Vector3::new(o[0], o[1], 0.0);
            let q = y + pose.translation.vector;
            let iz = 1.0 / q.z;
            let (px, py) = (q.x * iz, q.y * iz);
            let dx = Vector3::new(iz, 0.0, -q.x * iz * iz) * obs.fx;
            let dy = Vector3::new(0.0, iz, -q.y * iz * iz) * obs.fy;
            // d(w x Y)/dw = -[Y]x
            let neg_skew = Matrix3::new(0.0, y.z, -y.y, -y.z, 0.0, y.x, y.y, -y.x, 0.0);
            let jw_x = neg_skew.transpose() * dx;
            let jw_y = neg_skew.transpose() * dy;
            let jx = SMatrix::<f64, 6, 1>::from_column_slice(&[
                jw_x.x, jw_x.y, jw_x.z, dx.x, dx.y, dx.z,
            ]);
            let jy = SMatrix::<f64, 6, 1>::from_column_slice(&[
                jw_y.x, jw_y.y, jw_y.z, dy.x, dy.y, dy.z,
            ]);
            let (ex, ey) = ((px - m[0]) * obs.fx, (py - m[1]) * obs.fy);
            jtj += jx * jx.transpose() + jy * jy.transpose();
            jtr += jx * ex + jy * ey;
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] *= 1.0 + lambda;
            }
            let Some(delta) = linalg::solve6(&a, &(-jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let w = Vector3::new(delta[0], delta[1], delta[2]);
            let dt = Vector3::new(delta[3], delta[4], delta[5]);
            let rot = UnitQuaternion::from_scaled_axis(w) * pose.rotation;
            let cand = Isometry3::from_parts(Translation3::from(pose.translation.vector + dt), rot);
            let cc = cost(obs, &cand);
            if cc.is_finite() && cc <= c {
                let small = delta.norm() < 1e-12;
                pose = cand;
                c = cc;
                lambda = (lambda * 0.1).max(1e-9);
                improved = true;
                if small {
                    return Some(pose);
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (pose.translation.vector.z > 0.0).then_some(pose)
}
