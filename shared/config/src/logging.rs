//! Where logs, histograms and telemetry go, and how large and old they may grow.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    validate::{range_f64, range_i64},
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggingSection {
    /// Folder for `.hlog`, `telemetry.csv` and `report.json`.
    pub out_dir: String,
    /// Interval of the HdrHistogram interval logs, seconds.
    pub hlog_interval_s: f64,
    /// Write one CSV telemetry row per tick (`telemetry.csv`). Was `telemetry` before 0.2.
    pub telemetry_csv: bool,
    /// tracing filter (`info`, `servo_control=debug`, ...).
    pub level: String,
    /// Size and age limits of everything a run writes as it goes.
    pub rotate: RotateSection,
}

impl Default for LoggingSection {
    fn default() -> Self {
        Self {
            out_dir: "out".into(),
            hlog_interval_s: 1.0,
            telemetry_csv: true,
            level: "info".into(),
            rotate: RotateSection::default(),
        }
    }
}

/// Rotation of `telemetry.csv`, the `.hlog` files, the processes' `.log` files and `audit.log`:
/// a file past `max_file_mb` is renamed `<stem>.<n>.<ext>` and a new one started; of the renamed
/// files the newest `keep_files` are kept, none older than `max_age_days`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotateSection {
    pub max_file_mb: f64,
    pub keep_files: u32,
    pub max_age_days: f64,
}

impl Default for RotateSection {
    fn default() -> Self {
        Self {
            max_file_mb: 64.0,
            keep_files: 16,
            max_age_days: 14.0,
        }
    }
}

impl RotateSection {
    /// As the rotation crate takes it.
    pub fn policy(&self) -> servo_rotate::Policy {
        servo_rotate::Policy {
            max_file_bytes: (self.max_file_mb * 1e6) as u64,
            keep_files: self.keep_files as usize,
            max_age: std::time::Duration::from_secs_f64(self.max_age_days * 86_400.0),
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
        let r = &self.rotate;
        range_f64(
            issues,
            &format!("{key}.rotate.max_file_mb"),
            r.max_file_mb,
            0.001,
            1e6,
            "MB",
        );
        range_i64(
            issues,
            &format!("{key}.rotate.keep_files"),
            i64::from(r.keep_files),
            0,
            100_000,
        );
        range_f64(
            issues,
            &format!("{key}.rotate.max_age_days"),
            r.max_age_days,
            0.0,
            36_500.0,
            "days",
        );
    }
}
