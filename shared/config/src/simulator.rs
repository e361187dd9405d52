//! The simulated VAL II and PUMA 560 (`valii-sim`): where the arm starts, its nominal path, the
//! arm model, and the faults it can inject for testing hosts.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    validate::{finite_all, range_f64},
};

/// Faults the simulator injects on the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSection {
    /// Probability that a byte sent is corrupted (one bit flipped).
    pub corrupt_byte_probability: f64,
    /// Probability that a byte sent is dropped.
    pub drop_byte_probability: f64,
    /// Extra delay of every byte sent, milliseconds.
    pub delay_ms: f64,
    /// Ticks, counted from the start of ALTER, at which the controller stalls...
    pub stall_at_ticks: Vec<u32>,
    /// ...for this many ticks.
    pub stall_ticks: u32,
    /// Ticks at which the link is restarted (a STRT sent in the middle of ALTER).
    pub restart_at_ticks: Vec<u32>,
    /// Seed of the fault generator (the same seed gives the same faults).
    pub seed: u64,
    /// Probability that a message sent is cut short (its tail never leaves).
    pub truncate_message_probability: f64,
    /// Probability that a data message sent is sent twice.
    pub duplicate_message_probability: f64,
    /// Probability that a data message sent is held back and sent after the next one.
    pub reorder_message_probability: f64,
    /// ALTER ticks at which the controller sends a NAK (as for a damaged message from the host).
    pub nak_at_ticks: Vec<u32>,
    /// ALTER ticks at which the controller's line goes silent (nothing it sends arrives)...
    pub silent_at_ticks: Vec<u32>,
    /// ...for this many ticks.
    pub silent_ticks: u32,
    /// ALTER ticks at which the port disappears (the simulator closes its pseudo-terminal, the
    /// host's descriptor is hung up as a USB adapter's is when unplugged)...
    pub hangup_at_ticks: Vec<u32>,
    /// ...and comes back this many ticks later (a new pseudo-terminal, a new STRT).
    pub hangup_ticks: u32,
}

impl Default for FaultSection {
    fn default() -> Self {
        Self {
            corrupt_byte_probability: 0.0,
            drop_byte_probability: 0.0,
            delay_ms: 0.0,
            stall_at_ticks: Vec::new(),
            stall_ticks: 0,
            restart_at_ticks: Vec::new(),
            seed: 1,
            truncate_message_probability: 0.0,
            duplicate_message_probability: 0.0,
            reorder_message_probability: 0.0,
            nak_at_ticks: Vec::new(),
            silent_at_ticks: Vec::new(),
            silent_ticks: 0,
            hangup_at_ticks: Vec::new(),
            hangup_ticks: 0,
        }
    }
}

impl Validate for FaultSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_f64(
            issues,
            &format!("{key}.corrupt_byte_probability"),
            self.corrupt_byte_probability,
            0.0,
            1.0,
            "",
        );
        range_f64(
            issues,
            &format!("{key}.drop_byte_probability"),
            self.drop_byte_probability,
            0.0,
            1.0,
            "",
        );
        for (name, v) in [
            (
                "truncate_message_probability",
                self.truncate_message_probability,
            ),
            (
                "duplicate_message_probability",
                self.duplicate_message_probability,
            ),
            (
                "reorder_message_probability",
                self.reorder_message_probability,
            ),
        ] {
            range_f64(issues, &format!("{key}.{name}"), v, 0.0, 1.0, "");
        }
        range_f64(
            issues,
            &format!("{key}.delay_ms"),
            self.delay_ms,
            0.0,
            10_000.0,
            "milliseconds",
        );
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulatorSection {
    /// Joint angles the arm starts at, degrees (the nominal table-top pose by default).
    pub start_joints_deg: [f64; 6],
    /// Nominal path: a straight move of this many metres (world frame) over `move_duration_s`;
    /// zero = stationary.
    pub move_m: [f64; 3],
    pub move_duration_s: f64,
    /// Integration step of the arm model inside a tick, milliseconds.
    pub arm_step_ms: f64,
    /// Model the time bytes take on the wire (10 bit times per byte at 8N1).
    pub model_wire_time: bool,
    /// Drift of the arm's actual pose from its commanded one, world axes, millimetres per
    /// second (an encoder slip, a calibration error): zero by default.
    pub drift_mm_per_s: [f64; 3],
    /// Dead time from a correction's arrival to the arm starting to follow it, beyond the
    /// paper's model (a correction is applied at the next tick), milliseconds. 0 by default;
    /// 100 is the pessimistic case of Tate's identification (Corke 1996, section 6.1).
    pub alter_delay_ms: f64,
    pub faults: FaultSection,
}

impl Default for SimulatorSection {
    fn default() -> Self {
        Self {
            start_joints_deg: [0.0, 45.0, 180.0, 0.0, 45.0, 0.0],
            move_m: [0.0; 3],
            move_duration_s: 10.0,
            arm_step_ms: 1.0,
            model_wire_time: true,
            drift_mm_per_s: [0.0; 3],
            alter_delay_ms: 0.0,
            faults: FaultSection::default(),
        }
    }
}

impl Validate for SimulatorSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        finite_all(
            issues,
            &format!("{key}.start_joints_deg"),
            &self.start_joints_deg,
        );
        finite_all(issues, &format!("{key}.move_m"), &self.move_m);
        range_f64(
            issues,
            &format!("{key}.move_duration_s"),
            self.move_duration_s,
            0.01,
            1e6,
            "seconds",
        );
        range_f64(
            issues,
            &format!("{key}.arm_step_ms"),
            self.arm_step_ms,
            0.01,
            1.0,
            "milliseconds",
        );
        finite_all(
            issues,
            &format!("{key}.drift_mm_per_s"),
            &self.drift_mm_per_s,
        );
        range_f64(
            issues,
            &format!("{key}.alter_delay_ms"),
            self.alter_delay_ms,
            0.0,
            1000.0,
            "milliseconds",
        );
        self.faults.validate(&format!("{key}.faults"), issues);
    }
}
