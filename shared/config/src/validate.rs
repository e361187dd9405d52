//! Range checks shared by the sections.

use crate::Issue;

/// A section that can check its own values; `key` is its dotted path.
pub trait Validate {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>);
}

/// `value` must lie in `[lo, hi]` and be finite.
pub fn range_f64(issues: &mut Vec<Issue>, key: &str, value: f64, lo: f64, hi: f64, unit: &str) {
    if !value.is_finite() || value < lo || value > hi {
        issues.push(Issue::new(
            key,
            format!("expected a number from {lo} to {hi} {unit}, got {value}"),
        ));
    }
}

/// `value` must be finite and strictly positive.
pub fn positive_f64(issues: &mut Vec<Issue>, key: &str, value: f64, unit: &str) {
    if !value.is_finite() || value <= 0.0 {
        issues.push(Issue::new(
            key,
            format!("expected a positive number of {unit}, got {value}"),
        ));
    }
}

/// An integer in `[lo, hi]`.
pub fn range_i64(issues: &mut Vec<Issue>, key: &str, value: i64, lo: i64, hi: i64) {
    if value < lo || value > hi {
        issues.push(Issue::new(
            key,
            format!("expected an integer from {lo} to {hi}, got {value}"),
        ));
    }
}

/// Every element finite.
pub fn finite_all(issues: &mut Vec<Issue>, key: &str, values: &[f64]) {
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        issues.push(Issue::new(
            format!("{key}[{i}]"),
            format!("expected a finite number, got {v}"),
        ));
    }
}
