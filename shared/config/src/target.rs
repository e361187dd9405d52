//! The dot-grid target file: `rows`, `cols`, `spacing_m`, `dot_diameter_m`, `polarity`.
//!
//! Object frame: origin at the centre of the grid, X along a row (increasing column), Y along a
//! column (increasing row), Z = X x Y, pointing away from a camera that faces the target.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{ConfigError, Issue, Validate, validate::positive_f64};

/// Dark dots on a light background, or the reverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    Dark,
    Light,
}

/// A planar grid of circular dots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    pub rows: u32,
    pub cols: u32,
    /// Distance between neighbouring dot centres, metres.
    pub spacing_m: f64,
    /// Dot diameter, metres.
    pub dot_diameter_m: f64,
    pub polarity: Polarity,
}

impl Default for TargetSpec {
    /// The paper's target: 5 x 5 black dots.
    fn default() -> Self {
        Self {
            rows: 5,
            cols: 5,
            spacing_m: 0.04,
            dot_diameter_m: 0.02,
            polarity: Polarity::Dark,
        }
    }
}

impl TargetSpec {
    /// Reads and validates a target file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates a target file's text.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let de = toml::Deserializer::parse(text)
            .map_err(|e| ConfigError::parse(origin, "", &e, text))?;
        let t: TargetSpec = serde_path_to_error::deserialize(de)
            .map_err(|e| ConfigError::parse(origin, &e.path().to_string(), e.inner(), text))?;
        let mut issues = Vec::new();
        t.validate("", &mut issues);
        for i in &mut issues {
            i.key = i.key.trim_start_matches('.').to_string();
        }
        if issues.is_empty() {
            Ok(t)
        } else {
            Err(ConfigError::Invalid {
                origin: origin.into(),
                issues,
            })
        }
    }

    /// Number of dots.
    pub fn dot_count(&self) -> usize {
        (self.rows * self.cols) as usize
    }

    /// Centre of dot (row, col) in the object frame, metres (z = 0).
    pub fn dot_position(&self, row: u32, col: u32) -> [f64; 3] {
        let x = (col as f64 - (self.cols as f64 - 1.0) / 2.0) * self.spacing_m;
        let y = (row as f64 - (self.rows as f64 - 1.0) / 2.0) * self.spacing_m;
        [x, y, 0.0]
    }
}

impl Validate for TargetSpec {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        for (name, v) in [("rows", self.rows), ("cols", self.cols)] {
            if !(2..=64).contains(&v) {
                issues.push(Issue::new(
                    format!("{key}.{name}"),
                    format!("expected 2 to 64 dots, got {v}"),
                ));
            }
        }
        if self.rows * self.cols < 4 {
            issues.push(Issue::new(
                format!("{key}.rows"),
                "expected at least 4 dots in all",
            ));
        }
        positive_f64(
            issues,
            &format!("{key}.spacing_m"),
            self.spacing_m,
            "metres",
        );
        positive_f64(
            issues,
            &format!("{key}.dot_diameter_m"),
            self.dot_diameter_m,
            "metres",
        );
        if self.dot_diameter_m >= self.spacing_m {
            issues.push(Issue::new(
                format!("{key}.dot_diameter_m"),
                format!(
                    "expected a diameter smaller than spacing_m ({}), got {}",
                    self.spacing_m, self.dot_diameter_m
                ),
            ));
        }
    }
}
