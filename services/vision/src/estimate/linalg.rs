//! Small fixed-size linear algebra for the estimators: nearest rotation, pose from a plane
//! homography, and the homography itself (normalised DLT). Stack only, no allocation, no panic.

use nalgebra::{
    Isometry3, Matrix3, Rotation3, SMatrix, SymmetricEigen, Translation3, UnitQuaternion, Vector3,
};

/// The rotation nearest (Frobenius) to `m`.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Rotation3::identity();
    };
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    Rotation3::from_matrix_unchecked(r)
}

/// An isometry from a rotation matrix (made orthonormal) and a translation.
pub fn isometry(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    let rot = nearest_rotation(r);
    Isometry3::from_parts(
        Translation3::from(*t),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The homography H with `[x y 1]^T ~ H [X Y 1]^T` from object-plane points to normalised image
/// points (normalised DLT, smallest eigenvector of A^T A). `None` with fewer than 4 points or a
/// degenerate configuration.
pub fn homography(object: &[[f64; 2]], image: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = object.len().min(image.len());
    if n < 4 {
        return None;
    }
    let norm = |pts: &[[f64; 2]]| {
        let (mut mx, mut my) = (0.0, 0.0);
        for p in &pts[..n] {
            mx += p[0];
            my += p[1];
        }
        mx /= n as f64;
        my /= n as f64;
        let mut d = 0.0;
        for p in &pts[..n] {
            d += ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt();
        }
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 * n as f64 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let (to, ti) = (norm(object), norm(image));
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for k in 0..n {
        let o = to * Vector3::new(object[k][0], object[k][1], 1.0);
        let m = ti * Vector3::new(image[k][0], image[k][1], 1.0);
        let (x, y) = (m.x, m.y);
        let r1 = [o.x, o.y, 1.0, 0.0, 0.0, 0.0, -x * o.x, -x * o.y, -x];
        let r2 = [0.0, 0.0, 0.0, o.x, o.y, 1.0, -y * o.x, -y * o.y, -y];
        for i in 0..9 {
            for j in 0..9 {
                ata[(i, j)] += r1[i] * r1[j] + r2[i] * r2[j];
            }
        }
    }
    let eig = SymmetricEigen::new(ata);
    let (mut kmin, mut vmin) = (0, f64::MAX);
    for (k, v) in eig.eigenvalues.iter().enumerate() {
        if *v < vmin {
            vmin = *v;
            kmin = k;
        }
    }
    let h = eig.eigenvectors.column(kmin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = ti.try_inverse()? * hn * to;
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// The pose from a homography of the object plane (z = 0) into normalised image coordinates.
pub fn pose_from_homography(h: &Matrix3<f64>) -> Option<Isometry3<f64>> {
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let l = (h1.norm() + h2.norm()) / 2.0;
    if l.is_nan() || l <= 1e-300 {
        return None;
    }
    let s = if h3.z < 0.0 { -1.0 / l } else { 1.0 / l };
    let (r1, r2, t) = (h1 * s, h2 * s, h3 * s);
    let r3 = r1.cross(&r2);
    Some(isometry(&Matrix3::from_columns(&[r1, r2, r3]), &t))
}

/// Solves the symmetric positive-definite 6 x 6 system `a x = b`.
pub fn solve6(a: &SMatrix<f64, 6, 6>, b: &SMatrix<f64, 6, 1>) -> Option<SMatrix<f64, 6, 1>> {
    a.cholesky().map(|c| c.solve(b)).or_else(|| a.lu().solve(b))
}
