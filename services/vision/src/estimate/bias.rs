//! The perspective bias of dot centroids (Heikkila, IEEE PAMI 22(10), 2000): the centre of the
//! image of a circle is not the image of its centre. Given a pose, the image of each dot is an
//! exact conic (the dual conic C* = H Q* H^T, H = [r1 r2 t]); its centre minus the projected
//! dot centre is the bias, subtracted from the measured centroid. No allocation, no panic.

use nalgebra::{Isometry3, Matrix3, Vector3};

/// Ellipse centre minus projected centre, normalised image coordinates, of a circle of
/// `radius` at object point `c` (z = 0) seen at `pose`. Zero when the dot is not in front.
pub fn centroid_bias(pose: &Isometry3<f64>, c: [f64; 2], radius: f64) -> [f64; 2] {
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let h = Matrix3::from_columns(&[
        m.column(0).into_owned(),
        m.column(1).into_owned(),
        pose.translation.vector,
    ]);
    let (x0, y0, r2) = (c[0], c[1], radius * radius);
    let q = Matrix3::new(
        x0 * x0 - r2,
        x0 * y0,
        x0,
        x0 * y0,
        y0 * y0 - r2,
        y0,
        x0,
        y0,
        1.0,
    );
    let cs = h * q * h.transpose();
    let p = h * Vector3::new(x0, y0, 1.0);
    if cs[(2, 2)].abs() < 1e-300 || p.z <= 0.0 {
        return [0.0, 0.0];
    }
    let e = [cs[(0, 2)] / cs[(2, 2)], cs[(1, 2)] / cs[(2, 2)]];
    [e[0] - p.x / p.z, e[1] - p.y / p.z]
}

/// Subtracts the bias at `pose` from each measured point (`measured` -> `out`).
pub fn correct(
    pose: &Isometry3<f64>,
    object: &[[f64; 2]],
    measured: &[[f64; 2]],
    radius: f64,
    out: &mut [[f64; 2]],
) {
    for ((o, m), d) in object.iter().zip(measured).zip(out.iter_mut()) {
        let b = centroid_bias(pose, *o, radius);
        *d = [m[0] - b[0], m[1] - b[1]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Translation3, UnitQuaternion};

    /// The area centroid of the projected disc, by dense sampling, against the closed form.
    #[test]
    fn matches_the_centroid_of_the_projected_disc() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.05, -0.03, 0.45),
            UnitQuaternion::from_euler_angles(0.6, -0.3, 0.2),
        );
        let (c, rad) = ([0.06, -0.04], 0.012);
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        // Sample the disc in polar coordinates; weight by the Jacobian of the projection.
        let n = 400;
        for i in 0..n {
            for j in 0..n {
                let rr = rad * ((i as f64 + 0.5) / n as f64);
                let a = std::f64::consts::TAU * (j as f64 + 0.5) / n as f64;
                let p = pose * Point3::new(c[0] + rr * a.cos(), c[1] + rr * a.sin(), 0.0);
                // Image area element of a plane patch: dA_img = (n . t) / z^3 dA_obj.
                let nrm = pose.rotation * Vector3::z();
                let t = pose.translation.vector;
                let wgt = rr * nrm.dot(&t).abs() / p.z.powi(3);
                sx += wgt * p.x / p.z;
                sy += wgt * p.y / p.z;
                sw += wgt;
            }
        }
        let centroid = [sx / sw, sy / sw];
        let q = pose * Point3::new(c[0], c[1], 0.0);
        let b = centroid_bias(&pose, c, rad);
        let predicted = [q.x / q.z + b[0], q.y / q.z + b[1]];
        let err =
            ((centroid[0] - predicted[0]).powi(2) + (centroid[1] - predicted[1]).powi(2)).sqrt();
        let bias = (b[0] * b[0] + b[1] * b[1]).sqrt();
        assert!(bias > 1e-5, "the bias is noticeable here: {bias}");
        assert!(err < bias * 0.01, "err {err} bias {bias}");
    }
}
