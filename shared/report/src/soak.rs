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

/// Which check of the soak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SoakCheckKind {
    /// Every missed reply attributed to a cause, none the host's own handling.
    MissedReplies,
    /// ALTER ran to the soak's end.
    AlterToTheEnd,
    /// No correction past the per-tick limit.
    PerTickLimit,
    /// Poses came back within 1 s of each vision fault.
    PosesBackWithin1S,
    /// No process's resident memory grew.
    MemoryFlat,
    /// Every log readable, none showing a panic.
    LogsIntact,
}

impl SoakCheckKind {
    /// Every check, in the order the soak runs and prints them.
    pub const ALL: [SoakCheckKind; 6] = [
        Self::MissedReplies,
        Self::AlterToTheEnd,
        Self::PerTickLimit,
        Self::PosesBackWithin1S,
        Self::MemoryFlat,
        Self::LogsIntact,
    ];

    /// Its name in the soak's output.
    pub fn name(self) -> &'static str {
        match self {
            Self::MissedReplies => "missed replies",
            Self::AlterToTheEnd => "alter to the end",
            Self::PerTickLimit => "per-tick limit",
            Self::PosesBackWithin1S => "poses back within 1 s",
            Self::MemoryFlat => "memory flat",
            Self::LogsIntact => "logs intact",
        }
    }
}

/// One check of the soak and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakCheck {
    pub kind: SoakCheckKind,
    /// [`SoakCheckKind::name`], for a reader of the file.
    pub name: String,
    pub pass: bool,
    /// The verdict in words.
    pub detail: String,
    /// The figures behind it, for a reader who wants them (free-form per check).
    pub value: serde_json::Value,
}

impl SoakReport {
    /// The check of that kind, when it ran.
    pub fn check(&self, kind: SoakCheckKind) -> Option<&SoakCheck> {
        self.checks.iter().find(|c| c.kind == kind)
    }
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
