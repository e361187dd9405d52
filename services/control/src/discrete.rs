//! The general discrete controller of the paper's equation (5), one per coordinate:
//!
//! `u_k = a1 u_{k-1} + ... + an u_{k-n} + b0 x_k + ... + bm x_{k-m}`,
//!
//! the difference equation of `C(z) = (b0 + b1 z^-1 + ...) / (1 + p1 z^-1 + ...)` with
//! `a_i = -p_i`. The state (past inputs and outputs) lives in fixed-capacity arrays.
//!
//! Runs in the control loop: [`DiscreteController::step`], [`DiscreteController::reset`] never
//! allocate, block or panic. Construction validates the coefficients once.

use crate::{ControlError, design::TransferFunction};

/// The largest numerator or denominator order a controller may have.
pub const MAX_ORDER: usize = 8;

/// A difference equation with its state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteController {
    /// `b0..bm`, numerator in powers of z^-1.
    b: [f64; MAX_ORDER + 1],
    /// `a1..an` of equation (5) at indices 1..=n (`a[0]` unused), `a_i = -p_i`.
    a: [f64; MAX_ORDER + 1],
    nb: usize,
    na: usize,
    /// `x_k, x_{k-1}, ...`
    x: [f64; MAX_ORDER + 1],
    /// `u_{k-1}, u_{k-2}, ...` at indices 1..
    u: [f64; MAX_ORDER + 1],
}

impl DiscreteController {
    /// From a transfer function in powers of z^-1 (the denominator is normalised by its first
    /// coefficient).
    pub fn new(tf: &TransferFunction) -> Result<Self, ControlError> {
        Self::from_coefficients(&tf.numerator, &tf.denominator)
    }

    /// From numerator and denominator coefficients in powers of z^-1.
    pub fn from_coefficients(num: &[f64], den: &[f64]) -> Result<Self, ControlError> {
        if num.is_empty() {
            return Err(ControlError::BadPolynomial {
                which: "controller numerator",
                reason: "no coefficients".into(),
            });
        }
        if den.is_empty() || den[0] == 0.0 {
            return Err(ControlError::BadPolynomial {
                which: "controller denominator",
                reason: "the coefficient of z^0 must be non-zero".into(),
            });
        }
        for &v in num.iter().chain(den) {
            if !v.is_finite() {
                return Err(ControlError::NotFinite {
                    what: "controller coefficient",
                    value: v,
                });
            }
        }
        if num.len() > MAX_ORDER + 1 {
            return Err(ControlError::OrderTooHigh {
                which: "controller numerator",
                order: num.len() - 1,
                max: MAX_ORDER,
            });
        }
        if den.len() > MAX_ORDER + 1 {
            return Err(ControlError::OrderTooHigh {
                which: "controller denominator",
                order: den.len() - 1,
                max: MAX_ORDER,
            });
        }
        let mut c = Self {
            b: [0.0; MAX_ORDER + 1],
            a: [0.0; MAX_ORDER + 1],
            nb: num.len(),
            na: den.len() - 1,
            x: [0.0; MAX_ORDER + 1],
            u: [0.0; MAX_ORDER + 1],
        };
        let d0 = den[0];
        for (i, v) in num.iter().enumerate() {
            c.b[i] = v / d0;
        }
        for (i, v) in den.iter().enumerate().skip(1) {
            c.a[i] = -v / d0;
        }
        Ok(c)
    }

    /// A pure gain, `u_k = k x_k`.
    pub fn proportional(k: f64) -> Result<Self, ControlError> {
        Self::from_coefficients(&[k], &[1.0])
    }

    /// One step of equation (5): takes `x_k`, returns `u_k`.
    pub fn step(&mut self, x: f64) -> f64 {
        // Shift the input history and insert x_k.
        for i in (1..self.nb).rev() {
            self.x[i] = self.x[i - 1];
        }
        self.x[0] = x;
        let mut u = 0.0;
        for i in 0..self.nb {
            u += self.b[i] * self.x[i];
        }
        for i in 1..=self.na {
            u += self.a[i] * self.u[i];
        }
        for i in (2..=self.na).rev() {
            self.u[i] = self.u[i - 1];
        }
        if self.na >= 1 {
            self.u[1] = u;
        }
        u
    }

    /// Forgets the past (all inputs and outputs zero).
    pub fn reset(&mut self) {
        self.x = [0.0; MAX_ORDER + 1];
        self.u = [0.0; MAX_ORDER + 1];
    }

    /// The numerator `b0..bm`.
    pub fn numerator(&self) -> &[f64] {
        &self.b[..self.nb]
    }

    /// The coefficients `a1..an` of equation (5).
    pub fn feedback(&self) -> &[f64] {
        &self.a[1..=self.na]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impulse_response_matches_the_transfer_function() {
        // C = (1 + 0.5 z^-1) / (1 - 0.5 z^-1): h = 1, 1, 0.5, 0.25, ...
        let mut c = DiscreteController::from_coefficients(&[1.0, 0.5], &[1.0, -0.5]).unwrap();
        let h: Vec<f64> = (0..5)
            .map(|k| c.step(if k == 0 { 1.0 } else { 0.0 }))
            .collect();
        assert_eq!(h, vec![1.0, 1.0, 0.5, 0.25, 0.125]);
        c.reset();
        assert_eq!(c.step(0.0), 0.0);
        assert_eq!(c.feedback(), &[0.5]);
    }

    #[test]
    fn bad_coefficients_are_refused() {
        assert!(DiscreteController::from_coefficients(&[1.0], &[0.0, 1.0]).is_err());
        assert!(DiscreteController::from_coefficients(&[], &[1.0]).is_err());
        assert!(DiscreteController::from_coefficients(&[f64::NAN], &[1.0]).is_err());
        assert!(matches!(
            DiscreteController::from_coefficients(&[1.0; 12], &[1.0]),
            Err(ControlError::OrderTooHigh { .. })
        ));
    }

    #[test]
    fn proportional_is_a_gain() {
        let mut c = DiscreteController::proportional(0.25).unwrap();
        assert_eq!(c.step(4.0), 1.0);
        assert_eq!(c.step(-2.0), -0.5);
    }
}
