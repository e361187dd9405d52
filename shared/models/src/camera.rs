//! The camera model: pinhole intrinsics (fx, fy, cx, cy in pixels) with OpenCV's distortion model
//! (k1, k2, p1, p2, k3), pixel centres at integer coordinates as in OpenCV.
//!
//! Projection and undistortion are allocation-free and never panic; they may run in the vision
//! loop. The field-only variants describe one field of an interlaced frame (every other line).

use nalgebra::{Matrix2, Point3, Vector2};
use servo_config::camera::IntrinsicsSpec;

use crate::ModelError;

/// Pinhole camera with OpenCV's five-coefficient distortion model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// k1, k2, p1, p2, k3 (OpenCV order).
    pub distortion: [f64; 5],
}

impl CameraModel {
    /// A camera from the configuration's intrinsics, checked.
    pub fn from_spec(spec: &IntrinsicsSpec) -> Result<Self, ModelError> {
        Self::new(
            spec.width,
            spec.height,
            [spec.fx, spec.fy, spec.cx, spec.cy],
            spec.distortion,
        )
    }

    /// A camera from its parts, checked: sizes non-zero, focal lengths positive, all finite.
    pub fn new(
        width: u32,
        height: u32,
        fx_fy_cx_cy: [f64; 4],
        distortion: [f64; 5],
    ) -> Result<Self, ModelError> {
        let [fx, fy, cx, cy] = fx_fy_cx_cy;
        let bad = |key, message: String| Err(ModelError::BadIntrinsics { key, message });
        if width == 0 || height == 0 {
            return bad(
                "image_width/image_height",
                format!("expected a non-empty image, got {width} x {height}"),
            );
        }
        for (key, v) in [("fx", fx), ("fy", fy)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(
                    key,
                    format!("expected a positive focal length in pixels, got {v}"),
                );
            }
        }
        for (key, v) in [("cx", cx), ("cy", cy)] {
            if !v.is_finite() {
                return bad(key, format!("expected a finite principal point, got {v}"));
            }
        }
        if distortion.iter().any(|d| !d.is_finite()) {
            return bad(
                "distortion",
                format!("expected finite coefficients, got {distortion:?}"),
            );
        }
        Ok(Self {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            distortion,
        })
    }

    /// True when all distortion coefficients are zero.
    pub fn is_distortion_free(&self) -> bool {
        self.distortion.iter().all(|d| *d == 0.0)
    }

    /// The camera of the even field of an interlaced frame (lines 0, 2, 4, ...): half the
    /// height, fy and cy halved.
    pub fn field_only(&self) -> Self {
        self.field(0)
    }

    /// The camera of one field: `parity` 0 keeps lines 0, 2, ..., 1 keeps lines 1, 3, ...
    /// Field row j is frame row 2j + parity, so fy' = fy / 2 and cy' = (cy - parity) / 2.
    pub fn field(&self, parity: u32) -> Self {
        let p = (parity & 1) as f64;
        let height = if parity & 1 == 0 {
            self.height.div_ceil(2)
        } else {
            self.height / 2
        };
        Self {
            height: height.max(1),
            fy: self.fy / 2.0,
            cy: (self.cy - p) / 2.0,
            ..*self
        }
    }

    /// The true camera of a synthetic source whose intrinsics differ from the told ones by a
    /// relative focal-length error and a principal-point offset (`camera.synthetic.focal_error`,
    /// `principal_point_error_px`).
    pub fn with_errors(&self, focal_error: f64, principal_point_error_px: [f64; 2]) -> Self {
        Self {
            fx: self.fx * (1.0 + focal_error),
            fy: self.fy * (1.0 + focal_error),
            cx: self.cx + principal_point_error_px[0],
            cy: self.cy + principal_point_error_px[1],
            ..*self
        }
    }

    /// The 3 x 3 camera matrix, row major.
    pub fn camera_matrix(&self) -> [[f64; 3]; 3] {
        [
            [self.fx, 0.0, self.cx],
            [0.0, self.fy, self.cy],
            [0.0, 0.0, 1.0],
        ]
    }

    /// Applies the distortion to undistorted normalised coordinates (x = X/Z, y = Y/Z).
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> [f64; 2] {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        [
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        ]
    }

    /// The distortion and its Jacobian d(distorted)/d(undistorted) at (x, y).
    #[inline]
    pub fn distort_with_jacobian(&self, x: f64, y: f64) -> ([f64; 2], Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2); // d radial / d r2
        let d = [
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        ];
        let j = Matrix2::new(
            radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x,
        );
        (d, j)
    }

    /// Undistorted normalised coordinates to pixels (distortion applied).
    #[inline]
    pub fn normalized_to_pixel(&self, x: f64, y: f64) -> [f64; 2] {
        let [xd, yd] = self.distort(x, y);
        [self.fx * xd + self.cx, self.fy * yd + self.cy]
    }

    /// Projects a camera-frame point (metres) to pixels; `None` when it is not in front of the
    /// camera (z <= 0).
    #[inline]
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        if p.z.is_nan() || p.z <= 0.0 {
            return None;
        }
        Some(self.normalized_to_pixel(p.x / p.z, p.y / p.z))
    }

    /// Pixels to undistorted normalised coordinates (Newton's method on the distortion).
    #[inline]
    pub fn pixel_to_normalized(&self, u: f64, v: f64) -> [f64; 2] {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        self.undistort_normalized(xd, yd, [xd, yd])
    }

    /// Distorted normalised coordinates to undistorted ones, starting Newton's method from
    /// `guess` (the distorted point itself, or a neighbour's solution).
    #[inline]
    pub fn undistort_normalized(&self, xd: f64, yd: f64, guess: [f64; 2]) -> [f64; 2] {
        if self.is_distortion_free() {
            return [xd, yd];
        }
        let mut p = Vector2::new(guess[0], guess[1]);
        for _ in 0..20 {
            let (d, j) = self.distort_with_jacobian(p.x, p.y);
            let r = Vector2::new(d[0] - xd, d[1] - yd);
            if r.norm_squared() < 1e-26 {
                break;
            }
            let step = match j.try_inverse() {
                Some(ji) => ji * r,
                None => r,
            };
            p -= step;
            if !(p.x.is_finite() && p.y.is_finite()) {
                return [xd, yd];
            }
        }
        [p.x, p.y]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> CameraModel {
        CameraModel::new(
            640,
            480,
            [810.0, 790.0, 321.0, 238.0],
            [-0.25, 0.12, 0.001, -0.0015, -0.02],
        )
        .unwrap()
    }

    #[test]
    fn pixel_round_trip_with_distortion() {
        let c = cam();
        for u in (0..640).step_by(37) {
            for v in (0..480).step_by(29) {
                let [x, y] = c.pixel_to_normalized(u as f64, v as f64);
                let [u2, v2] = c.normalized_to_pixel(x, y);
                assert!(
                    (u2 - u as f64).abs() < 1e-9 && (v2 - v as f64).abs() < 1e-9,
                    "{u},{v} -> {u2},{v2}"
                );
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = cam();
        let (x, y, h) = (0.21, -0.17, 1e-6);
        let (_, j) = c.distort_with_jacobian(x, y);
        let dx = c.distort(x + h, y);
        let mx = c.distort(x - h, y);
        let dy = c.distort(x, y + h);
        let my = c.distort(x, y - h);
        let num = Matrix2::new(
            (dx[0] - mx[0]) / (2.0 * h),
            (dy[0] - my[0]) / (2.0 * h),
            (dx[1] - mx[1]) / (2.0 * h),
            (dy[1] - my[1]) / (2.0 * h),
        );
        assert!((num - j).abs().max() < 1e-7, "{num} vs {j}");
    }

    #[test]
    fn projection_behind_camera_is_none() {
        assert!(cam().project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(cam().project(&Point3::new(0.0, 0.0, 0.0)).is_none());
        let [u, v] = cam().project(&Point3::new(0.0, 0.0, 1.0)).unwrap();
        assert_eq!([u, v], [321.0, 238.0]);
    }

    #[test]
    fn field_camera_matches_every_other_line() {
        let c = cam();
        let p = Point3::new(0.05, -0.03, 0.7);
        let [_, v] = c.project(&p).unwrap();
        let [_, v0] = c.field(0).project(&p).unwrap();
        let [_, v1] = c.field(1).project(&p).unwrap();
        assert!((2.0 * v0 - v).abs() < 1e-9);
        assert!((2.0 * v1 + 1.0 - v).abs() < 1e-9);
        assert_eq!(c.field_only().height, 240);
        assert_eq!(c.field_only().fy, 395.0);
    }

    #[test]
    fn errors_of_a_synthetic_camera() {
        let c = cam().with_errors(0.01, [1.5, -2.0]);
        assert!((c.fx - 818.1).abs() < 1e-9 && (c.fy - 797.9).abs() < 1e-9);
        assert_eq!((c.cx, c.cy, c.distortion), (322.5, 236.0, cam().distortion));
    }

    #[test]
    fn bad_intrinsics_name_the_key() {
        let e = CameraModel::new(640, 480, [-1.0, 800.0, 320.0, 240.0], [0.0; 5]).unwrap_err();
        assert!(e.to_string().contains("`fx`"), "{e}");
        let e = CameraModel::new(640, 480, [800.0, 800.0, f64::NAN, 240.0], [0.0; 5]).unwrap_err();
        assert!(e.to_string().contains("`cx`"), "{e}");
    }
}
