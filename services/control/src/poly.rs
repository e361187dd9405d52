//! Real polynomials in descending powers of z (`[a0, a1, ..., an]` is `a0 z^n + ... + an`):
//! products, sums, construction from roots, and roots (companion-matrix eigenvalues polished by
//! Newton's method). Design-time code: allocates freely, never runs in the control loop.

use nalgebra::{Complex, DMatrix};

use crate::ControlError;

/// The product of two polynomials.
pub fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// The sum of two polynomials, aligned at the constant term.
pub fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let n = a.len().max(b.len());
    let mut out = vec![0.0; n];
    for (i, x) in a.iter().enumerate() {
        out[n - a.len() + i] += x;
    }
    for (i, x) in b.iter().enumerate() {
        out[n - b.len() + i] += x;
    }
    out
}

/// Drops leading zero coefficients (keeps at least one).
pub fn trim(a: &[f64]) -> Vec<f64> {
    let first = a
        .iter()
        .position(|&x| x != 0.0)
        .unwrap_or(a.len().saturating_sub(1));
    a[first.min(a.len())..].to_vec()
}

/// The degree of a trimmed polynomial.
pub fn degree(a: &[f64]) -> usize {
    trim(a).len().saturating_sub(1)
}

/// The monic polynomial with the given roots; complex roots must come in conjugate pairs (the
/// imaginary part of the result is dropped, it is zero up to rounding for such a list).
pub fn from_roots(roots: &[Complex<f64>]) -> Vec<f64> {
    let mut c = vec![Complex::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
        for (i, x) in c.iter().enumerate() {
            next[i] += *x;
            next[i + 1] -= *x * r;
        }
        c = next;
    }
    c.iter().map(|x| x.re).collect()
}

/// The value of a polynomial at a complex point (Horner).
pub fn eval(a: &[f64], z: Complex<f64>) -> Complex<f64> {
    a.iter().fold(Complex::new(0.0, 0.0), |acc, &c| acc * z + c)
}

fn eval_with_derivative(a: &[f64], z: Complex<f64>) -> (Complex<f64>, Complex<f64>) {
    let zero = Complex::new(0.0, 0.0);
    a.iter()
        .fold((zero, zero), |(p, d), &c| (p * z + c, d * z + p))
}

/// The roots of a polynomial (leading zeros ignored), sorted by descending real part, then
/// descending imaginary part. Roots at the origin (trailing zero coefficients) are exact zeros.
pub fn roots(a: &[f64]) -> Result<Vec<Complex<f64>>, ControlError> {
    let a = trim(a);
    if a.iter().any(|x| !x.is_finite()) {
        return Err(ControlError::BadPolynomial {
            which: "polynomial",
            reason: "non-finite coefficient".into(),
        });
    }
    let zeros_at_origin = a
        .iter()
        .rev()
        .take_while(|&&x| x == 0.0)
        .count()
        .min(a.len() - 1);
    let core = &a[..a.len() - zeros_at_origin];
    let n = core.len() - 1;
    let mut out: Vec<Complex<f64>> = vec![Complex::new(0.0, 0.0); zeros_at_origin];
    if n > 0 {
        let lead = core[0];
        let mut m = DMatrix::<f64>::zeros(n, n);
        for j in 0..n {
            m[(0, j)] = -core[j + 1] / lead;
        }
        for i in 1..n {
            m[(i, i - 1)] = 1.0;
        }
        let eig = m.complex_eigenvalues();
        for z0 in eig.iter() {
            // Newton polishing on the original polynomial.
            let mut z = *z0;
            for _ in 0..20 {
                let (p, d) = eval_with_derivative(core, z);
                if d.norm() == 0.0 {
                    break;
                }
                let step = p / d;
                z -= step;
                if step.norm() <= 1e-16 * z.norm().max(1.0) {
                    break;
                }
            }
            if !(z.re.is_finite() && z.im.is_finite()) {
                return Err(ControlError::RootsFailed { degree: n });
            }
            // Newton from a real start stays real; keep genuinely real roots real.
            if z.im.abs() < 1e-13 * z.norm().max(1.0) {
                z.im = 0.0;
            }
            out.push(z);
        }
    }
    sort_roots(&mut out);
    Ok(out)
}

/// Sorts by descending real part, then descending imaginary part.
pub fn sort_roots(r: &mut [Complex<f64>]) {
    r.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_sums_and_roots_agree() {
        assert_eq!(mul(&[1.0, -1.0], &[1.0, 1.0]), vec![1.0, 0.0, -1.0]);
        assert_eq!(add(&[1.0, 0.0, 0.0], &[2.0, 3.0]), vec![1.0, 2.0, 3.0]);
        let want = [
            Complex::new(0.5, 0.25),
            Complex::new(0.5, -0.25),
            Complex::new(-0.2, 0.0),
            Complex::new(0.0, 0.0),
        ];
        let p = from_roots(&want);
        let got = roots(&p).unwrap();
        assert_eq!(got.len(), 4);
        let mut want = want.to_vec();
        sort_roots(&mut want);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).norm() < 1e-12, "{g} vs {w}");
        }
    }

    #[test]
    fn non_finite_coefficients_are_refused() {
        assert!(roots(&[1.0, f64::NAN]).is_err());
    }
}
