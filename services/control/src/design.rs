//! Controller design on the single-rate model of the paper's section 4.2: the plant
//! `z^-1 G'_robot(z)`, pole placement by the Sylvester system `A P + B Q = D`, the Smith
//! predictor of equation (8), the proportional controller, and the closed-loop poles of any of
//! them. Design-time code: allocates, never runs in the control loop.
//!
//! Conventions: a [`Plant`] is `B(z)/A(z)` in descending powers of z; a [`TransferFunction`]
//! (a controller) is in powers of z^-1, `(q0 + q1 z^-1 + ...) / (1 + p1 z^-1 + ...)`. The closed
//! loop's characteristic polynomial is `A(z) P(z) + B(z) Q(z)` with the controller written in
//! powers of z over its own order (`P = z^d + p1 z^(d-1) + ...`), so its roots include any
//! poles at the origin and any pole the controller cancels.

use nalgebra::{Complex, DMatrix, DVector};

use crate::{ControlError, poly};

/// A plant `B(z) / A(z)`, coefficients in descending powers of z.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    pub numerator: Vec<f64>,
    pub denominator: Vec<f64>,
}

impl Plant {
    /// The paper's loop for a vision period of `n` ticks: the single-rate robot model
    /// `G'(z) = ((n-1) z + 1) / (z (z - 1))` (`(7z + 1)/(z(z-1))` for the paper's n = 8) times
    /// one vision sample of delay: `((n-1) z + 1) / (z^2 (z - 1))`.
    ///
    /// Each controller output is an increment per 28 ms tick, repeated on the n ticks of a vision
    /// period; the arm completes an increment one tick after it is sent, so n - 1 of the n land
    /// before the next image and one after it.
    pub fn paper(vision_ticks: u32) -> Self {
        let n = vision_ticks.max(1) as f64;
        Self {
            numerator: vec![n - 1.0, 1.0],
            denominator: vec![1.0, -1.0, 0.0, 0.0],
        }
    }

    /// Checks the coefficients and returns the trimmed (B, A) with A monic.
    fn normalised(&self) -> Result<(Vec<f64>, Vec<f64>), ControlError> {
        for &v in self.numerator.iter().chain(&self.denominator) {
            if !v.is_finite() {
                return Err(ControlError::NotFinite {
                    what: "plant coefficient",
                    value: v,
                });
            }
        }
        let a = poly::trim(&self.denominator);
        let b = poly::trim(&self.numerator);
        if a.is_empty() || a[0] == 0.0 {
            return Err(ControlError::BadPolynomial {
                which: "plant denominator A",
                reason: "it is zero".into(),
            });
        }
        if b.is_empty() || b.iter().all(|&x| x == 0.0) {
            return Err(ControlError::BadPolynomial {
                which: "plant numerator B",
                reason: "it is zero".into(),
            });
        }
        let lead = a[0];
        Ok((
            b.iter().map(|x| x / lead).collect(),
            a.iter().map(|x| x / lead).collect(),
        ))
    }

    /// The plant as a transfer function in powers of z^-1.
    pub fn to_z_inverse(&self) -> Result<TransferFunction, ControlError> {
        let (b, a) = self.normalised()?;
        let (n, m) = (a.len() - 1, b.len() - 1);
        if m > n {
            return Err(ControlError::NotStrictlyProper {
                num_degree: m,
                den_degree: n,
            });
        }
        let mut num = vec![0.0; n - m];
        num.extend_from_slice(&b);
        Ok(TransferFunction {
            numerator: num,
            denominator: a,
        })
    }
}

/// A controller in powers of z^-1, denominator normalised to a leading 1.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    pub numerator: Vec<f64>,
    pub denominator: Vec<f64>,
}

impl TransferFunction {
    /// The controller order d = max(deg num, deg den) in z^-1.
    pub fn order(&self) -> usize {
        (self.numerator.len().max(self.denominator.len())).saturating_sub(1)
    }

    /// (Q(z), P(z)) in descending powers of z over the controller's order.
    fn in_z(&self) -> (Vec<f64>, Vec<f64>) {
        let d = self.order();
        let mut q = self.numerator.clone();
        q.resize(d + 1, 0.0);
        let mut p = self.denominator.clone();
        p.resize(d + 1, 0.0);
        (q, p)
    }
}

/// A designed controller with the closed-loop poles it gives on its plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub controller: TransferFunction,
    /// Roots of `A P + B Q`, sorted by descending real part then imaginary part.
    pub closed_loop_poles: Vec<Complex<f64>>,
}

/// The proportional controller `k`.
pub fn proportional(k: f64) -> TransferFunction {
    TransferFunction {
        numerator: vec![k],
        denominator: vec![1.0],
    }
}

/// The Smith predictor of equation (8):
/// `k (1 - z^-1) / ((1 + ak) + (bk - 1) z^-1 - ak z^-2 - bk z^-3)`, normalised by `1 + ak`.
/// It equals `k / (1 + k G0(z) (1 - z^-2))` with the delay-free model
/// `G0 = (a + b z^-1) / (1 - z^-1)`.
pub fn smith(a: f64, b: f64, k: f64) -> Result<TransferFunction, ControlError> {
    for (what, v) in [("smith a", a), ("smith b", b), ("smith k", k)] {
        if !v.is_finite() {
            return Err(ControlError::NotFinite { what, value: v });
        }
    }
    let d0 = 1.0 + a * k;
    if d0.abs() < 1e-12 {
        return Err(ControlError::OutOfRange {
            what: "smith 1 + a k",
            value: d0,
            expected: "non-zero",
        });
    }
    Ok(TransferFunction {
        numerator: vec![k / d0, -k / d0],
        denominator: vec![1.0, (b * k - 1.0) / d0, -a * k / d0, -b * k / d0],
    })
}

/// The characteristic polynomial `A P + B Q` (descending powers of z, monic).
pub fn characteristic(plant: &Plant, c: &TransferFunction) -> Result<Vec<f64>, ControlError> {
    let (b, a) = plant.normalised()?;
    let (q, p) = c.in_z();
    if p[0] == 0.0 {
        return Err(ControlError::BadPolynomial {
            which: "controller denominator",
            reason: "the coefficient of z^0 must be non-zero".into(),
        });
    }
    let ch = poly::add(&poly::mul(&a, &p), &poly::mul(&b, &q));
    let lead = ch[0];
    Ok(ch.iter().map(|x| x / lead).collect())
}

/// The closed-loop poles of a controller on a plant: the roots of `A P + B Q`.
pub fn closed_loop_poles(
    plant: &Plant,
    c: &TransferFunction,
) -> Result<Vec<Complex<f64>>, ControlError> {
    poly::roots(&characteristic(plant, c)?)
}

/// Pole placement: the controller `Q/P` with `A P + B Q = D`, `D` monic with the given roots.
///
/// For a plant of order n (deg A = n > deg B) and `d >= 2n - 1` poles, P is monic of degree
/// `d - n` and Q has degree `n - 1`: `d` unknowns, `d` equations (the coefficients of
/// `z^(d-1) .. z^0`), a Sylvester system solved by LU. The paper's loop (n = 3) with five poles
/// gives the second-order controller of equation (7).
pub fn pole_placement(plant: &Plant, poles: &[Complex<f64>]) -> Result<Design, ControlError> {
    let (b, a) = plant.normalised()?;
    let n = a.len() - 1;
    let m = b.len() - 1;
    if m >= n {
        return Err(ControlError::NotStrictlyProper {
            num_degree: m,
            den_degree: n,
        });
    }
    check_conjugates(poles)?;
    let d = poles.len();
    if n == 0 || d < 2 * n - 1 {
        return Err(ControlError::PoleCount {
            plant_order: n,
            min: 2 * n.max(1) - 1,
            got: d,
        });
    }
    let np = d - n;
    let nq = n - 1;
    let target = poly::from_roots(poles); // degree d, monic
    // Unknowns x = [p1..p_np, q0..q_nq]. Coefficient of z^k in A z^j is a[n - (k - j)].
    let coef = |poly: &[f64], shift: usize, k: usize| -> f64 {
        let deg = poly.len() - 1 + shift;
        if k > deg || k < shift {
            0.0
        } else {
            poly[deg - k]
        }
    };
    let mut mat = DMatrix::<f64>::zeros(d, d);
    let mut rhs = DVector::<f64>::zeros(d);
    for row in 0..d {
        let k = d - 1 - row; // power of z
        rhs[row] = target[d - k] - coef(&a, np, k);
        for i in 1..=np {
            mat[(row, i - 1)] = coef(&a, np - i, k);
        }
        for j in 0..=nq {
            mat[(row, np + j)] = coef(&b, nq - j, k);
        }
    }
    let lu = mat.lu();
    let x = lu.solve(&rhs).ok_or(ControlError::SingularSylvester)?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err(ControlError::SingularSylvester);
    }
    let mut den = vec![1.0];
    den.extend(x.iter().take(np));
    let mut num = vec![0.0; np - nq];
    num.extend(x.iter().skip(np));
    let controller = TransferFunction {
        numerator: num,
        denominator: den,
    };
    // A numerically singular system can still "solve": check that the result gives D.
    let got = characteristic(plant, &controller)?;
    let scale = target.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    if got.len() != target.len()
        || got
            .iter()
            .zip(&target)
            .any(|(g, t)| (g - t).abs() > 1e-9 * scale)
    {
        return Err(ControlError::SingularSylvester);
    }
    let closed_loop_poles = closed_loop_poles(plant, &controller)?;
    Ok(Design {
        controller,
        closed_loop_poles,
    })
}

fn check_conjugates(poles: &[Complex<f64>]) -> Result<(), ControlError> {
    for (i, p) in poles.iter().enumerate() {
        if !(p.re.is_finite() && p.im.is_finite()) {
            return Err(ControlError::NotFinite {
                what: "pole",
                value: if p.re.is_finite() { p.im } else { p.re },
            });
        }
        if p.im == 0.0 {
            continue;
        }
        let count = |q: Complex<f64>| {
            poles
                .iter()
                .filter(|r| (**r - q).norm() <= 1e-12 * (1.0 + q.norm()))
                .count()
        };
        if count(*p) != count(p.conj()) {
            return Err(ControlError::UnpairedPole {
                index: i,
                re: p.re,
                im: p.im,
            });
        }
    }
    Ok(())
}

/// Parses poles written as "re", "re+imi", "re-imi" (a list of strings).
pub fn parse_poles<S: AsRef<str>>(items: &[S]) -> Result<Vec<Complex<f64>>, ControlError> {
    items
        .iter()
        .enumerate()
        .map(|(index, s)| {
            servo_config::control::parse_complex(s.as_ref())
                .map(|(re, im)| Complex::new(re, im))
                .map_err(|reason| ControlError::BadPole {
                    index,
                    text: s.as_ref().to_string(),
                    reason,
                })
        })
        .collect()
}

/// Parses a comma-separated pole list, "0.15, 0.36+0.15i, 0.36-0.15i".
pub fn parse_pole_list(text: &str) -> Result<Vec<Complex<f64>>, ControlError> {
    let items: Vec<&str> = text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    parse_poles(&items)
}

/// Parses a plant "B / A": each side either a coefficient list in descending powers of z
/// ("7, 1 / 1, -1, 0, 0") or a sum of terms in z ("7z + 1 / z^3 - z^2").
pub fn parse_plant(text: &str) -> Result<Plant, ControlError> {
    let Some((b, a)) = text.split_once('/') else {
        return Err(ControlError::BadPolynomial {
            which: "plant",
            reason: format!("expected \"B / A\", got {text:?}"),
        });
    };
    Ok(Plant {
        numerator: parse_polynomial(b, "plant numerator B")?,
        denominator: parse_polynomial(a, "plant denominator A")?,
    })
}

/// A polynomial as a coefficient list or a sum of `c z^k` terms, descending powers of z.
pub fn parse_polynomial(text: &str, which: &'static str) -> Result<Vec<f64>, ControlError> {
    let s: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    let bad = |reason: String| ControlError::BadPolynomial { which, reason };
    if s.is_empty() {
        return Err(bad("empty".into()));
    }
    if !s.contains('z') {
        return s
            .split(',')
            .map(|c| {
                c.parse::<f64>()
                    .map_err(|_| bad(format!("{c:?} is not a number in {text:?}")))
            })
            .collect::<Result<Vec<_>, _>>()
            .and_then(|v| {
                if v.iter().all(|x| x.is_finite()) {
                    Ok(v)
                } else {
                    Err(bad("non-finite coefficient".into()))
                }
            });
    }
    // Split into signed terms.
    let mut terms: Vec<String> = Vec::new();
    let mut cur = String::new();
    for (i, ch) in s.chars().enumerate() {
        if (ch == '+' || ch == '-') && i > 0 && !cur.ends_with(['e', 'E', '^']) {
            terms.push(std::mem::take(&mut cur));
        }
        cur.push(ch);
    }
    terms.push(cur);
    let mut coeffs: Vec<(usize, f64)> = Vec::new();
    for t in &terms {
        let (c, power) = match t.split_once('z') {
            None => (t.as_str(), 0usize),
            Some((c, rest)) => {
                let power = if rest.is_empty() {
                    1
                } else {
                    rest.strip_prefix('^')
                        .and_then(|p| p.parse::<usize>().ok())
                        .ok_or_else(|| bad(format!("bad power in term {t:?}")))?
                };
                (c.strip_suffix('*').unwrap_or(c), power)
            }
        };
        let c = match c {
            "" | "+" => 1.0,
            "-" => -1.0,
            other => other
                .parse::<f64>()
                .map_err(|_| bad(format!("bad coefficient in term {t:?}")))?,
        };
        if power > 32 {
            return Err(bad(format!("power {power} too large")));
        }
        coeffs.push((power, c));
    }
    let deg = coeffs.iter().map(|(p, _)| *p).max().unwrap_or(0);
    let mut out = vec![0.0; deg + 1];
    for (p, c) in coeffs {
        out[deg - p] += c;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_poles() -> Vec<Complex<f64>> {
        parse_pole_list("0.15, 0.36+0.15i, 0.36-0.15i, 0.17+0.175i, 0.17-0.175i").unwrap()
    }

    #[test]
    fn paper_pole_placement_is_second_order_and_places_the_poles() {
        let d = pole_placement(&Plant::paper(8), &paper_poles()).unwrap();
        assert_eq!(d.controller.numerator.len(), 3);
        assert_eq!(d.controller.denominator.len(), 3);
        let mut want = paper_poles();
        poly::sort_roots(&mut want);
        assert_eq!(d.closed_loop_poles.len(), 5);
        for (g, w) in d.closed_loop_poles.iter().zip(&want) {
            assert!((g - w).norm() < 1e-9, "{g} vs {w}");
        }
    }

    #[test]
    fn held_out_designs_place_their_poles() {
        let plants = [
            Plant {
                numerator: vec![1.0, 0.5],
                denominator: vec![1.0, -1.5, 0.7],
            },
            Plant::paper(1),
            Plant::paper(4),
            parse_plant("0.2z + 0.1 / z^3 - 1.2z^2 + 0.3z").unwrap(),
        ];
        let poles = parse_pole_list("0.5, 0.2+0.3i, 0.2-0.3i, 0.1, -0.1, 0.3").unwrap();
        for plant in &plants {
            let n = poly::degree(&plant.denominator);
            for count in (2 * n - 1)..=poles.len().min(2 * n + 1) {
                // Keep conjugate pairs together.
                let take = if count >= 2
                    && poles[..count].iter().filter(|p| p.im != 0.0).count() % 2 == 1
                {
                    count + 1
                } else {
                    count
                };
                if take > poles.len() {
                    continue;
                }
                let d = pole_placement(plant, &poles[..take]).unwrap();
                let mut want = poles[..take].to_vec();
                poly::sort_roots(&mut want);
                for (g, w) in d.closed_loop_poles.iter().zip(&want) {
                    assert!((g - w).norm() < 1e-9, "{plant:?}: {g} vs {w}");
                }
            }
        }
    }

    #[test]
    fn smith_is_the_predictor_around_the_delay_free_model() {
        let (a, b, k) = (7.0, 1.0, 0.08);
        let c = smith(a, b, k).unwrap();
        // Closed loop: the integrator is cancelled, the other pole is (1 - k)/(1 + 7k).
        let poles = closed_loop_poles(&Plant::paper(8), &c).unwrap();
        assert!((poles[0] - Complex::new(1.0, 0.0)).norm() < 1e-9);
        assert!((poles[1] - Complex::new((1.0 - k) / (1.0 + a * k), 0.0)).norm() < 1e-9);
        assert!(poles[2..].iter().all(|p| p.norm() < 1e-6), "{poles:?}");
        // k / (1 + k G0 (1 - z^-2)) on a few points of the unit circle.
        for w in [0.1f64, 0.7, 2.0] {
            let zi = Complex::new(w.cos(), -w.sin()); // z^-1
            let g0 = (a + b * zi) / (1.0 - zi);
            let want = k / (1.0 + k * g0 * (1.0 - zi * zi));
            let ev = |p: &[f64]| {
                p.iter()
                    .rev()
                    .fold(Complex::new(0.0, 0.0), |acc, &c| acc * zi + c)
            };
            let got = ev(&c.numerator) / ev(&c.denominator);
            assert!((got - want).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_designs_are_errors() {
        let p = Plant::paper(8);
        assert!(matches!(
            pole_placement(&p, &paper_poles()[..3]),
            Err(ControlError::PoleCount { .. })
        ));
        let unpaired = parse_pole_list("0.1, 0.2+0.1i, 0.3, 0.1, 0.2").unwrap();
        assert!(matches!(
            pole_placement(&p, &unpaired),
            Err(ControlError::UnpairedPole { index: 1, .. })
        ));
        // Common factor (z - 1) in A and B.
        let common = Plant {
            numerator: vec![1.0, -1.0],
            denominator: vec![1.0, -1.0, 0.0],
        };
        assert!(matches!(
            pole_placement(&common, &paper_poles()[..3]),
            Err(ControlError::SingularSylvester)
        ));
        assert!(parse_plant("7z+1").is_err());
        assert!(parse_plant("7q+1 / z").is_err());
        assert!(parse_pole_list("0.1, x").is_err());
    }

    #[test]
    fn plants_parse_both_ways() {
        let a = parse_plant("7z+1 / z^3 - z^2").unwrap();
        let b = parse_plant("7, 1 / 1, -1, 0, 0").unwrap();
        assert_eq!(a, b);
        assert_eq!(a, Plant::paper(8));
    }
}
