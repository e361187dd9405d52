//! What `egm-sim` writes at exit (`--summary FILE`, and on stdout): counters, why it ended, the
//! late cycles' causes, the replies' latency on the simulator's clock, and the final pose.
//! Readers (the tests, the supervisor's report) compile against these types or read the JSON.

use serde::{Deserialize, Serialize};

/// Percentiles of a latency, microseconds: the type the run's report reads them with.
pub use servo_udp_sim::Percentiles;

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum End {
    /// `--duration` reached.
    Duration { seconds: f64 },
    /// SIGINT or SIGTERM.
    Signal,
    /// EGM stopped: no readable message for the comm timeout.
    CommTimeout {
        /// How long the sensor had been silent.
        silent_s: f64,
        cycle: u64,
        /// Seqno of the last cycle before the stop.
        seqno: u32,
    },
    /// EGMRunPose ended: converged for `\CondTime`.
    Converged { cycle: u64 },
}

/// What each late cycle is put down to (a cycle may count under `simulator_sent_late` and
/// one of the others).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LateCauses {
    /// Its reply came, after the next message had left (host or transport slow).
    pub reply_after_window: u64,
    /// Nothing readable at all came in its window (the host skipped or stopped).
    pub no_reply_in_window: u64,
    /// Its own message left more than 1 ms after its deadline (the simulator woke late).
    pub simulator_sent_late: u64,
}

/// The simulator's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSummary {
    pub cycle_ms: u32,
    /// "pose" or "path-correction".
    pub mode: String,
    /// "base" or "tool".
    pub frame: String,
    pub comm_timeout_s: f64,
    pub lp_filter_hz: f64,
    pub pos_corr_gain: f64,
    /// Cycles run (each sent one `EgmRobot`).
    pub cycles: u64,
    pub on_time: u64,
    /// Cycles without their reply in time.
    pub late: u64,
    /// Late cycles with nothing readable in their window.
    pub no_reply: u64,
    /// Replies that came after their window.
    pub late_replies: u64,
    /// Readable messages naming no recent message (used all the same).
    pub unpaired: u64,
    pub duplicate: u64,
    /// Messages of the other mode's kind.
    pub wrong_kind: u64,
    /// Pose targets without a usable pose.
    pub no_target: u64,
    pub invalid: u64,
    pub unsolicited: u64,
    /// Cycles whose set point the speed limit cut.
    pub limited_cycles: u64,
    /// Cycles that ended converged on the target.
    pub converged_cycles: u64,
    pub max_consecutive_late: u64,
    pub late_causes: LateCauses,
    /// Messages that left more than 1 ms after their deadline.
    pub sent_late: u64,
    /// Whether the protocol stopped the run, how it ended, its message, and the loop's timing.
    #[serde(flatten)]
    pub run: servo_udp_sim::RunEnd<End>,
    pub first_seqno: u32,
    pub last_seqno: u32,
    /// X Y Z (mm), quaternion w x y z; base frame.
    pub start_pose: [f64; 7],
    pub final_pose: [f64; 7],
    pub final_setpoint: [f64; 7],
}

impl SimSummary {
    /// Reads a summary file.
    pub fn read(path: &std::path::Path) -> anyhow::Result<Self> {
        servo_udp_sim::cli::read_summary(path)
    }
}

/// The part of the summary a run's report carries, field by field: the report reads the
/// summary file with this type, so a field renamed here fails the test below rather than
/// reading as a default.
impl From<&SimSummary> for servo_report::EgmControllerSummary {
    fn from(s: &SimSummary) -> Self {
        Self {
            cycle_ms: s.cycle_ms,
            mode: s.mode.clone(),
            comm_timeout_s: s.comm_timeout_s,
            cycles: s.cycles,
            on_time: s.on_time,
            late: s.late,
            no_reply: s.no_reply,
            late_replies: s.late_replies,
            max_consecutive_late: s.max_consecutive_late,
            limited_cycles: s.limited_cycles,
            converged_cycles: s.converged_cycles,
            wrong_kind: s.wrong_kind,
            late_causes: servo_report::EgmLateCauses {
                reply_after_window: s.late_causes.reply_after_window,
                no_reply_in_window: s.late_causes.no_reply_in_window,
                simulator_sent_late: s.late_causes.simulator_sent_late,
            },
            stopped: s.run.stopped,
            message: s.run.message.clone(),
            reply_latency: s.run.timing.reply_latency,
        }
    }
}
