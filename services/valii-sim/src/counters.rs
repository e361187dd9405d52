//! What the simulator counts about a run ([`SimCounters`]), and the watch of the true arm
//! against the host's own limits (`safety`), counted tick by tick so that a run can show the
//! host kept to them.
//!
//! It only counts: it never refuses a correction, never ends ALTER and never moves the arm
//! (the arm's own joint ranges are the controller's refusal, elsewhere). Runs in the
//! simulator's tick: no allocation after [`LimitWatch::new`], no blocking, no panic.

use servo_arm::Arm;
use servo_config::safety::SafetySection;

/// Counters the simulator reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimCounters {
    pub ticks: u64,
    pub requests: u64,
    /// Replies applied on time.
    pub applied: u64,
    /// Ticks whose reply did not arrive in time (late ones included).
    pub missed: u64,
    /// Replies that arrived after their deadline (discarded).
    pub late: u64,
    pub clipped: u64,
    pub duplicates: u64,
    pub protocol_errors: u64,
    pub alter_starts: u64,
    pub alter_ends: u64,
    pub alt_err_sent: u64,
    pub stalled_ticks: u64,
    pub terminal_commands: u64,
    /// ALT_DATA received while ALTER was not on (ignored).
    pub after_end: u64,
    /// Corrections refused because the set point had no joint solution inside the PUMA 560's
    /// ranges (each ends ALTER, as the controller does).
    pub joint_limit_violations: u64,
    /// Smallest `|theta5|` of the arm's true joints over the run, millidegrees (an integer, so
    /// the counters stay `Eq`; `None` before the first tick).
    pub min_abs_theta5_mdeg: Option<u64>,
    /// ALTER ticks at which the true joints were outside the host's `safety.joint_limits_deg`.
    pub ticks_past_joint_limits: u64,
    /// ALTER ticks at which the true `|theta5|` was below `safety.wrist_singularity_deg`.
    pub ticks_in_singularity: u64,
    /// ALTER ticks at which the true position was outside the host's workspace box.
    pub ticks_outside_workspace: u64,
}

impl SimCounters {
    /// The arm's true `|theta5|` this tick, into the run's smallest.
    pub(crate) fn note_theta5(&mut self, arm: &Arm) {
        let theta5_mdeg = (arm.joints()[4].to_degrees().abs() * 1e3) as u64;
        self.min_abs_theta5_mdeg = Some(
            self.min_abs_theta5_mdeg
                .map_or(theta5_mdeg, |m| m.min(theta5_mdeg)),
        );
    }
}

/// The host's limits the simulator watches (never enforces).
#[derive(Debug, Clone)]
pub(crate) struct LimitWatch {
    watched: SafetySection,
}

impl LimitWatch {
    pub(crate) fn new(watched: &SafetySection) -> Self {
        Self {
            watched: watched.clone(),
        }
    }

    /// Counts the ticks the true arm spends past the host's limits: its joints as the servos
    /// integrated them ([`Arm::joints`]) and its pose, their forward kinematics; never an
    /// inverse kinematics of the pose (the host's guard uses one).
    pub(crate) fn count(&self, arm: &Arm, c: &mut SimCounters) {
        let q = arm.joints();
        let w = &self.watched;
        let past_joint = q
            .iter()
            .zip(w.joint_limits_deg.iter())
            .any(|(q, [lo, hi])| {
                let d = q.to_degrees();
                d < *lo || d > *hi
            });
        if past_joint {
            c.ticks_past_joint_limits += 1;
        }
        if q[4].to_degrees().abs() < w.wrist_singularity_deg {
            c.ticks_in_singularity += 1;
        }
        let p = arm.measured().translation.vector;
        if (0..3).any(|i| p[i] < w.workspace_min_m[i] || p[i] > w.workspace_max_m[i]) {
            c.ticks_outside_workspace += 1;
        }
    }
}
