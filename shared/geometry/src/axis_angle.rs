//! Axis-angle rotation vectors `w = theta k` (unit axis k, angle theta in [0, pi]), both ways,
//! exact near theta = 0 and theta = pi.
//!
//! Going through the unit quaternion q = (cos(theta/2), sin(theta/2) k) avoids the ill-conditioned
//! arccos((trace - 1) / 2) of the matrix formula: near 0 the vector part is used with a series
//! for theta / sin(theta/2), near pi the quaternion's vector part is well conditioned and the
//! scalar part is the small one.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// The rotation vector of a rotation (quaternion), theta in [0, pi].
pub fn to_vector(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (mut w, mut v) = (q.w, q.imag());
    // q and -q are the same rotation; take the one with w >= 0 so that theta <= pi.
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let s = v.norm();
    // theta = 2 atan2(s, w); w = v * theta / s.
    let factor = if s < 1e-6 {
        // 2 atan(s/w)/s = (2/w) (1 - s^2/(3 w^2) + ...), w ~ 1 here.
        (2.0 / w) * (1.0 - s * s / (3.0 * w * w))
    } else {
        2.0 * s.atan2(w) / s
    };
    v * factor
}

/// The rotation vector of a rotation matrix.
pub fn matrix_to_vector(r: &Rotation3<f64>) -> Vector3<f64> {
    to_vector(&UnitQuaternion::from_rotation_matrix(r))
}

/// The rotation of a rotation vector (any length; angles past pi wrap).
pub fn from_vector(w: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta = w.norm();
    let half = 0.5 * theta;
    // sin(theta/2)/theta, with its series near 0.
    let k = if theta < 1e-6 {
        0.5 - theta * theta / 48.0
    } else {
        half.sin() / theta
    };
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
        half.cos(),
        w.x * k,
        w.y * k,
        w.z * k,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn vec3() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
    }

    proptest! {
        #[test]
        fn round_trip_any_angle_below_pi(axis in vec3(), angle in 0.0..(PI - 1e-9)) {
            prop_assume!(axis.norm() > 1e-3);
            let w = axis.normalize() * angle;
            let back = to_vector(&from_vector(&w));
            prop_assert!((back - w).norm() < 1e-12, "{w} -> {back}");
        }

        #[test]
        fn round_trip_tiny_angles(axis in vec3(), exp in -15.0..-3.0f64) {
            prop_assume!(axis.norm() > 1e-3);
            let w = axis.normalize() * 10f64.powf(exp);
            let back = to_vector(&from_vector(&w));
            prop_assert!((back - w).norm() <= 1e-15 + 1e-12 * w.norm(), "{w} -> {back}");
        }

        #[test]
        fn agrees_with_nalgebra_matrix(axis in vec3(), angle in 0.0..3.1f64) {
            prop_assume!(axis.norm() > 1e-3);
            let w = axis.normalize() * angle;
            let r = Rotation3::new(w);
            let q = from_vector(&w);
            prop_assert!((q.to_rotation_matrix().matrix() - r.matrix()).abs().max() < 1e-12);
            prop_assert!((matrix_to_vector(&r) - w).norm() < 1e-9);
        }

        #[test]
        fn near_pi_gives_angle_pi_and_the_axis_up_to_sign(axis in vec3(), eps in 0.0..1e-7f64) {
            prop_assume!(axis.norm() > 1e-3);
            let k = axis.normalize();
            let w = k * (PI - eps);
            let back = to_vector(&from_vector(&w));
            prop_assert!((back.norm() - (PI - eps)).abs() < 1e-12);
            // The same rotation either way round.
            let same = (from_vector(&back).inverse() * from_vector(&w)).angle();
            prop_assert!(same < 1e-9);
        }
    }

    #[test]
    fn exact_pi_about_each_axis() {
        for k in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, 1.0, 0.0).normalize(),
        ] {
            let back = to_vector(&from_vector(&(k * PI)));
            assert!((back.norm() - PI).abs() < 1e-12);
            assert!(back.normalize().cross(&k).norm() < 1e-12, "{back} vs {k}");
        }
    }

    #[test]
    fn identity_is_zero() {
        assert_eq!(to_vector(&UnitQuaternion::identity()), Vector3::zeros());
        assert_eq!(from_vector(&Vector3::zeros()), UnitQuaternion::identity());
    }

    #[test]
    fn past_pi_wraps_to_the_short_way() {
        let w = Vector3::z() * (PI + 0.5);
        let back = to_vector(&from_vector(&w));
        assert!((back - Vector3::z() * -(PI - 0.5)).norm() < 1e-12, "{back}");
    }
}
