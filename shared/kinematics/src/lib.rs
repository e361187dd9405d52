//! PUMA 560 kinematics: standard Denavit-Hartenberg parameters (Corke and Armstrong-Helouvry,
//! 1994), joint limits (Wang and Chen, 1991), forward kinematics, and the closed-form inverse
//! (spherical wrist: arm left/right, elbow up/down, wrist flip), choosing the solution nearest
//! the current joints that respects the limits.
//!
//! The tool point is the wrist centre (d5 = d6 = 0, no tool transform). Used in the simulator's
//! tick and control's real-time safety check: no allocation, no panic; an unreachable pose is an
//! error value.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// d, a, alpha per joint (metres, radians).
pub const DH: [(f64, f64, f64); 6] = [
    (0.672, 0.0, PI / 2.0),
    (0.0, 0.4318, 0.0),
    (0.15005, 0.0203, -PI / 2.0),
    (0.4318, 0.0, PI / 2.0),
    (0.0, 0.0, -PI / 2.0),
    (0.0, 0.0, 0.0),
];

/// Joint limits, degrees.
pub const LIMITS_DEG: [(f64, f64); 6] = [
    (-160.0, 160.0),
    (-45.0, 225.0),
    (-225.0, 45.0),
    (-110.0, 170.0),
    (-100.0, 100.0),
    (-266.0, 266.0),
];

/// Why a pose has no joint solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IkError {
    #[error("pose outside the reachable workspace")]
    Unreachable,
    #[error("every solution passes a joint limit (joint {joint})")]
    JointLimit { joint: usize },
}

fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> nalgebra::Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    nalgebra::Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Forward kinematics: base to wrist-centre frame, joints in radians.
pub fn fk(q: &[f64; 6]) -> Isometry3<f64> {
    let mut t = nalgebra::Matrix4::identity();
    for i in 0..6 {
        let (d, a, alpha) = DH[i];
        t *= dh(q[i], d, a, alpha);
    }
    to_iso(&t)
}

fn to_iso(t: &nalgebra::Matrix4<f64>) -> Isometry3<f64> {
    let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
    let rot = Rotation3::from_matrix_unchecked(r);
    Isometry3::from_parts(
        Translation3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

fn within_limits(q: &[f64; 6]) -> Option<usize> {
    (0..6).find(|&i| {
        let (lo, hi) = LIMITS_DEG[i];
        let d = q[i].to_degrees();
        d < lo - 1e-9 || d > hi + 1e-9
    })
}

/// Brings angle `x` to the value 2*pi*k away that is nearest `near`.
fn nearest(x: f64, near: f64) -> f64 {
    let k = ((near - x) / (2.0 * PI)).round();
    x + 2.0 * PI * k
}

/// Candidate wraps of `x` (nearest to `near` first) inside joint `j`'s limits.
fn wrap_into_limits(x: f64, near: f64, j: usize) -> Option<f64> {
    let (lo, hi) = LIMITS_DEG[j];
    let base = nearest(x, near);
    let mut best: Option<f64> = None;
    for k in -2..=2 {
        let v = base + 2.0 * PI * k as f64;
        let d = v.to_degrees();
        if d >= lo - 1e-9
            && d <= hi + 1e-9
            && best.is_none_or(|b| (v - near).abs() < (b - near).abs())
        {
            best = Some(v);
        }
    }
    best
}

/// `a - b` as an angle in (-pi, pi].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = a - b;
    d.sin().atan2(d.cos())
}

/// Closed-form inverse kinematics; returns the solution nearest `current` inside the limits.
pub fn ik(pose: &Isometry3<f64>, current: &[f64; 6]) -> Result<[f64; 6], IkError> {
    let (d1, a2, d3, a3, d4) = (DH[0].0, DH[1].1, DH[2].0, DH[2].1, DH[3].0);
    let p = pose.translation.vector;
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let (px, py, pz) = (p.x, p.y, p.z - d1);
    let rho2 = px * px + py * py;
    if rho2 < d3 * d3 {
        return Err(IkError::Unreachable);
    }
    let rho = rho2.sqrt();
    let phi = py.atan2(px);
    let l3 = (a3 * a3 + d4 * d4).sqrt();
    let beta = d4.atan2(a3);
    let mut best: Option<([f64; 6], f64)> = None;
    let mut limit_joint = None;
    let mut any = false;
    for arm in [1.0f64, -1.0] {
        let delta = (d3 / rho).asin();
        let t1 = if arm > 0.0 {
            phi + delta
        } else {
            phi + PI - delta
        };
        let (s1, c1) = t1.sin_cos();
        let x = px * c1 + py * s1;
        let y = pz;
        let cg = (x * x + y * y - a2 * a2 - l3 * l3) / (2.0 * a2 * l3);
        if !(-1.0..=1.0).contains(&cg) {
            continue;
        }
        for elbow in [1.0f64, -1.0] {
            let g = elbow * cg.acos();
            let t2 = y.atan2(x) - (l3 * g.sin()).atan2(a2 + l3 * g.cos());
            let t3 = g - beta;
            // Orientation of frame 3.
            let mut q = [t1, t2, t3, 0.0, 0.0, 0.0];
            let mut t = nalgebra::Matrix4::identity();
            for i in 0..3 {
                let (d, a, alpha) = DH[i];
                t *= dh(q[i], d, a, alpha);
            }
            let r03: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
            let r36 = r03.transpose() * r;
            for flip in [1.0f64, -1.0] {
                let s5 = flip * (r36[(0, 2)].powi(2) + r36[(1, 2)].powi(2)).sqrt();
                let t5 = s5.atan2(r36[(2, 2)]);
                let (t4, t6) = if s5.abs() < 1e-9 {
                    let t4 = current[3];
                    (t4, r36[(1, 0)].atan2(r36[(0, 0)]) - t4)
                } else {
                    (
                        (-r36[(1, 2)] / s5).atan2(-r36[(0, 2)] / s5),
                        (-r36[(2, 1)] / s5).atan2(r36[(2, 0)] / s5),
                    )
                };
                q[3] = t4;
                q[4] = t5;
                q[5] = t6;
                any = true;
                let mut cand = [0.0; 6];
                let mut ok = true;
                for j in 0..6 {
                    match wrap_into_limits(q[j], current[j], j) {
                        Some(v) => cand[j] = v,
                        None => {
                            ok = false;
                            limit_joint.get_or_insert(j + 1);
                            break;
                        }
                    }
                }
                if !ok || within_limits(&cand).is_some() {
                    continue;
                }
                let cost: f64 = (0..6)
                    .map(|j| {
                        angle_diff(cand[j], current[j]).powi(2) * if j < 3 { 4.0 } else { 1.0 }
                    })
                    .sum();
                if best.is_none_or(|(_, c)| cost < c) {
                    best = Some((cand, cost));
                }
            }
        }
    }
    match best {
        Some((q, _)) => Ok(q),
        None if any => Err(IkError::JointLimit {
            joint: limit_joint.unwrap_or(0),
        }),
        None => Err(IkError::Unreachable),
    }
}

/// VAL II orientation angles O, A, T (degrees) of a rotation, as Z-Y-Z Euler angles:
/// `R = Rz(O) * Ry(A) * Rz(T)` (see docs/ALTER.md for the convention and its caveat).
pub fn oat_deg(r: &UnitQuaternion<f64>) -> [f64; 3] {
    let m = r.to_rotation_matrix().into_inner();
    let sa = (m[(0, 2)].powi(2) + m[(1, 2)].powi(2)).sqrt();
    let a = sa.atan2(m[(2, 2)]);
    let (o, t) = if sa < 1e-9 {
        (0.0, m[(1, 0)].atan2(m[(0, 0)]))
    } else {
        (m[(1, 2)].atan2(m[(0, 2)]), m[(2, 1)].atan2(-m[(2, 0)]))
    };
    [o.to_degrees(), a.to_degrees(), t.to_degrees()]
}

/// The rotation for VAL II angles O, A, T in degrees.
pub fn from_oat_deg(oat: [f64; 3]) -> UnitQuaternion<f64> {
    let z = Vector3::z_axis();
    let y = Vector3::y_axis();
    UnitQuaternion::from_axis_angle(&z, oat[0].to_radians())
        * UnitQuaternion::from_axis_angle(&y, oat[1].to_radians())
        * UnitQuaternion::from_axis_angle(&z, oat[2].to_radians())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(q: [f64; 6]) -> [f64; 6] {
        q.map(f64::to_radians)
    }

    #[test]
    fn ik_inverts_fk_near_the_nominal_pose() {
        let qn = deg([0.0, 45.0, 180.0, 0.0, 45.0, 0.0]);
        for q in [
            qn,
            deg([10.0, 30.0, 170.0, 20.0, 40.0, -30.0]),
            deg([-40.0, 60.0, 150.0, -10.0, -60.0, 90.0]),
        ] {
            let pose = fk(&q);
            let sol = ik(&pose, &q).unwrap();
            for j in 0..6 {
                assert!(
                    angle_diff(sol[j], q[j]).abs() < 1e-6,
                    "joint {j}: {} vs {}",
                    sol[j],
                    q[j]
                );
            }
            let back = fk(&sol);
            assert!((back.translation.vector - pose.translation.vector).norm() < 1e-9);
        }
    }

    #[test]
    fn far_pose_is_unreachable() {
        let qn = deg([0.0, 45.0, 180.0, 0.0, 45.0, 0.0]);
        let mut pose = fk(&qn);
        pose.translation.vector.x += 2.0;
        assert_eq!(ik(&pose, &qn), Err(IkError::Unreachable));
    }

    #[test]
    fn oat_round_trip() {
        let r = from_oat_deg([30.0, 60.0, -45.0]);
        let oat = oat_deg(&r);
        assert!(
            (oat[0] - 30.0).abs() < 1e-9
                && (oat[1] - 60.0).abs() < 1e-9
                && (oat[2] + 45.0).abs() < 1e-9,
            "{oat:?}"
        );
    }
}
