//! The serial ALTER link: the port, and the protocol profile.
//!
//! The VAL II's interface document is not public: every field of [`AlterProfile`] marked
//! "reconstructed" is a choice made to fit what is documented (see docs/ALTER.md), and a user
//! holding the real manual changes it here, not in code.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    pose::PoseSpec,
    validate::{positive_f64, range_f64, range_i64},
};

/// Who keeps the 28 ms clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimingMaster {
    /// The controller sends ALT_REQ every tick and the host answers (reconstructed default).
    Controller,
    /// The host streams ALT_DATA on its own clock.
    Host,
}

/// When ALTER begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlterStart {
    /// As soon as the DDCMP link is up (the ALTER program taken as running).
    LinkUp,
    /// When the host sends a command on the terminal channel.
    TerminalCommand,
}

/// Frame in which corrections are interpreted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlterFrame {
    World,
    Tool,
}

/// What the controller does in a cycle whose reply is late or missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissPolicy {
    /// No new increment: cumulative keeps its total, non-cumulative keeps the last correction
    /// (reconstructed default: no snap back).
    Hold,
    /// Non-cumulative corrections fall back to zero (the arm returns to the nominal path);
    /// cumulative ones keep their total, as with `hold`.
    Zero,
}

/// The ALTER protocol profile. Reconstructed: every default here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlterProfile {
    /// Free text that says where the profile comes from; the default says "reconstructed".
    pub provenance: String,
    /// Line speed, 8N1 (reconstructed: 19200).
    pub baud: u32,
    /// Trajectory cycle, milliseconds (documented: 28).
    pub tick_ms: f64,
    /// The reply must be complete this long before the next tick (reconstructed: 2 ms).
    pub deadline_margin_ms: f64,
    /// Consecutive missed replies that end ALTER (reconstructed: 3).
    pub max_consecutive_misses: u32,
    /// What a missed cycle does to the correction (reconstructed: hold).
    pub miss_policy: MissPolicy,
    /// Translation unit of ALT_DATA, millimetres per count (reconstructed: 0.01).
    pub translation_unit_mm: f64,
    /// Rotation unit of ALT_DATA, degrees per count (reconstructed: 0.01).
    pub rotation_unit_deg: f64,
    /// Per-cycle limits applied by the controller (reconstructed: 2 mm, 0.5 degree).
    pub max_step_mm: f64,
    pub max_step_deg: f64,
    /// Accumulated limits (reconstructed: 50 mm, 10 degrees).
    pub max_total_mm: f64,
    pub max_total_deg: f64,
    /// Cumulative (each correction adds) or not (each replaces the previous).
    pub cumulative: bool,
    pub frame: AlterFrame,
    pub timing_master: TimingMaster,
    pub start: AlterStart,
    /// DDCMP REP timer, seconds (DDCMP retransmits only after seconds).
    pub rep_timeout_s: f64,
    /// DDCMP station address (1 on point-to-point).
    pub address: u8,
    /// STRT / STACK repeat interval while the link starts, milliseconds (reconstructed: 250).
    pub start_retry_ms: f64,
    /// Longest wait before an explicit DDCMP ACK when no data message carries it, milliseconds
    /// (reconstructed: 50, longer than a tick so that acknowledgements ride on the next message).
    pub ack_delay_ms: f64,
    /// The layout of the controller's answer to `WHERE` (reconstructed; pin it with a capture).
    pub where_answer: WhereAnswer,
    /// The VAL TOOL transform in force on the controller (flange to tool point): WHERE prints
    /// the location of the tool point, and that frame is the gripper frame `G` of
    /// `control.hand_eye`. NULL (the identity) by default.
    pub tool: PoseSpec,
}

/// How the answer to `WHERE` is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WhereAnswer {
    /// A header line `X/JT1 Y/JT2 Z/JT3 O/JT4 A/JT5 T/JT6`, a line of X Y Z (mm) O A T
    /// (degrees), a line of the six joint angles (degrees).
    HeaderLocationJoints,
}

impl Default for AlterProfile {
    fn default() -> Self {
        Self {
            provenance:
                "reconstructed: the Unimation interface document is not public; see docs/ALTER.md"
                    .into(),
            baud: 19200,
            tick_ms: 28.0,
            deadline_margin_ms: 2.0,
            max_consecutive_misses: 3,
            miss_policy: MissPolicy::Hold,
            translation_unit_mm: 0.01,
            rotation_unit_deg: 0.01,
            max_step_mm: 2.0,
            max_step_deg: 0.5,
            max_total_mm: 50.0,
            max_total_deg: 10.0,
            cumulative: true,
            frame: AlterFrame::World,
            timing_master: TimingMaster::Controller,
            start: AlterStart::LinkUp,
            rep_timeout_s: 3.0,
            address: 1,
            start_retry_ms: 250.0,
            ack_delay_ms: 50.0,
            where_answer: WhereAnswer::HeaderLocationJoints,
            tool: PoseSpec::default(),
        }
    }
}

impl Validate for AlterProfile {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_i64(
            issues,
            &format!("{key}.baud"),
            self.baud as i64,
            300,
            12_000_000,
        );
        range_f64(
            issues,
            &format!("{key}.tick_ms"),
            self.tick_ms,
            0.25,
            1000.0,
            "milliseconds",
        );
        range_f64(
            issues,
            &format!("{key}.deadline_margin_ms"),
            self.deadline_margin_ms,
            0.0,
            self.tick_ms,
            "milliseconds",
        );
        range_i64(
            issues,
            &format!("{key}.max_consecutive_misses"),
            self.max_consecutive_misses as i64,
            1,
            1000,
        );
        for (name, v) in [
            ("translation_unit_mm", self.translation_unit_mm),
            ("rotation_unit_deg", self.rotation_unit_deg),
            ("max_step_mm", self.max_step_mm),
            ("max_step_deg", self.max_step_deg),
            ("max_total_mm", self.max_total_mm),
            ("max_total_deg", self.max_total_deg),
            ("rep_timeout_s", self.rep_timeout_s),
            ("start_retry_ms", self.start_retry_ms),
            ("ack_delay_ms", self.ack_delay_ms),
        ] {
            positive_f64(issues, &format!("{key}.{name}"), v, "");
        }
        self.tool.validate(&format!("{key}.tool"), issues);
    }
}

/// The link section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    /// Serial port of the VAL II; "sim" means a `valii-sim` over a pseudo-terminal.
    pub port: String,
    pub profile: AlterProfile,
    /// Record every byte of the line, both ways, into this pcapng file (a relative path is in
    /// the run's folder), as `servo link --dump` does; none by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dump: Option<String>,
    /// While ALTER runs, read the arm's pose with WHERE this often, seconds, in the gaps
    /// between replies (0: only the start pose, when the profile starts by a terminal command).
    pub where_period_s: f64,
}

impl Default for LinkSection {
    fn default() -> Self {
        Self {
            port: "sim".into(),
            profile: AlterProfile::default(),
            dump: None,
            where_period_s: 1.0,
        }
    }
}

impl Validate for LinkSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        if self.port.is_empty() {
            issues.push(Issue::new(
                format!("{key}.port"),
                "expected a serial port path or \"sim\"",
            ));
        }
        self.profile.validate(&format!("{key}.profile"), issues);
        if !(self.where_period_s == 0.0 || (0.1..=3600.0).contains(&self.where_period_s)) {
            issues.push(Issue::new(
                format!("{key}.where_period_s"),
                format!(
                    "expected 0 (off) or 0.1 to 3600 seconds, got {}",
                    self.where_period_s
                ),
            ));
        }
    }
}
