//! Rigid transforms on nalgebra, axis-angle in both directions, and the paper's chain from an
//! estimated object pose to a gripper motion (Vargas et al. 1999, equations 2 to 6 and the way
//! back of section 4.1).
//!
//! Notation as in the paper: `a_h_b` is the homogeneous transform of frame B expressed in frame
//! A (`X_a = a_h_b * X_b`); W world (robot base), G gripper, C camera, O object. Transforms are
//! [`Transform`] = `nalgebra::Isometry3<f64>`.
//!
//! Everything here is allocation-free, never panics and may be called from the control loop.

pub mod axis_angle;
pub mod chain;

pub use axis_angle::{from_vector, to_vector};
pub use chain::*;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A rigid transform `a_h_b`.
pub type Transform = Isometry3<f64>;

/// A transform from a translation (metres) and an axis-angle rotation vector (radians).
pub fn transform(translation: [f64; 3], rotation_vector: [f64; 3]) -> Transform {
    Isometry3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        from_vector(&Vector3::from(rotation_vector)),
    )
}

/// A transform from a translation (metres) and a rotation vector in degrees, as configuration
/// files write it.
pub fn transform_deg(translation: [f64; 3], rotation_deg: [f64; 3]) -> Transform {
    let r = rotation_deg.map(f64::to_radians);
    transform(translation, r)
}

/// The translation (metres) and rotation vector (radians) of a transform.
pub fn parts(h: &Transform) -> ([f64; 3], [f64; 3]) {
    let t = h.translation.vector;
    let r = to_vector(&h.rotation);
    ([t.x, t.y, t.z], [r.x, r.y, r.z])
}

/// Angle of a rotation, radians, in [0, pi].
pub fn rotation_angle(q: &UnitQuaternion<f64>) -> f64 {
    to_vector(q).norm()
}

/// Distance between two transforms: translation (metres) and rotation angle (radians) of
/// `a^-1 b`.
pub fn distance(a: &Transform, b: &Transform) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), rotation_angle(&d.rotation))
}
