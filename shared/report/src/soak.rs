//! `soak.json`: what `servo soak` planned, what it checked, and the run's report.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::run_report::RunReport;

/// The faults the soak planned.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SoakFaults {
    pub vision_kills: u64,
    pub vision_stops: u64,
    pub vision_restarts: u64,
    /// Vision faults per kind (`kill`, `stop`, `restart`, and any kind added later).
    #[serde(default)]
    pub vision_by_kind: BTreeMap<String, u64>,
    pub stalls: u64,
    pub stall_ticks: u32,
    pub corrupt_per_byte: f64,
    pub duplicate_per_message: f64,
    pub forced_naks: u64,
}

/// One check of the soak and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakCheck {
    pub name: String,
    pub pass: bool,
    /// The verdict in words.
    pub detail: String,
    /// The figures behind it, for a reader who wants them (free-form per check).
    pub value: serde_json::Value,
}

/// One resident-memory sample: (run seconds, pid, KiB).
pub type MemoryPoint = (f64, u32, u64);

/// `soak.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakReport {
    pub pass: bool,
    pub duration_s: f64,
    pub seed: u64,
    pub faults: SoakFaults,
    pub checks: Vec<SoakCheck>,
    /// Per process role.
    pub memory_kib: BTreeMap<String, Vec<MemoryPoint>>,
    pub report: RunReport,
}
