//! Where logs, histograms and telemetry go.

use serde::{Deserialize, Serialize};

use crate::{Issue, Validate, validate::range_f64};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggingSection {
    /// Folder for `.hlog`, `telemetry.csv` and `report.json`.
    pub out_dir: String,
    /// Interval of the HdrHistogram interval logs, seconds.
    pub hlog_interval_s: f64,
    /// Write one telemetry row per tick.
    pub telemetry: bool,
    /// tracing filter (`info`, `servo_control=debug`, ...).
    pub level: String,
}

impl Default for LoggingSection {
    fn default() -> Self {
        Self {
            out_dir: "out".into(),
            hlog_interval_s: 1.0,
            telemetry: true,
            level: "info".into(),
        }
    }
}

impl Validate for LoggingSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        if self.out_dir.is_empty() {
            issues.push(Issue::new(
                format!("{key}.out_dir"),
                "expected a folder path",
            ));
        }
        range_f64(
            issues,
            &format!("{key}.hlog_interval_s"),
            self.hlog_interval_s,
            0.01,
            3600.0,
            "seconds",
        );
    }
}
