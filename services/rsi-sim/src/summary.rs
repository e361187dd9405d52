//! What `rsi-sim` writes at exit (`--summary FILE`, and on stdout): counters, why it ended,
//! the replies' latency on the simulator's clock, and the final pose. Readers (the tests, the
//! latency example) compile against these types.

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
    /// RSI stopped: the late cycles in a row reached the ETHERNET object's Timeout.
    Timeout {
        consecutive_late: u64,
        timeout: u32,
        /// IPOC of the last message sent.
        ipoc: u64,
        /// Cycles run.
        cycle: u64,
    },
}

/// The simulator's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSummary {
    pub cycle_ms: u32,
    pub timeout: u32,
    /// 0 or 1.
    pub holdon: u8,
    /// "absolute" or "relative".
    pub mode: String,
    /// "base", "tool" or "joints".
    pub frame: String,
    /// Cycles run (each sent one `<Rob>`).
    pub cycles: u64,
    pub on_time: u64,
    /// Late cycles: the last `Delay D` sent plus the last cycle's, if late.
    pub late: u64,
    /// Late cycles with no reply at all.
    pub no_reply: u64,
    pub wrong_ipoc: u64,
    pub duplicate: u64,
    pub invalid: u64,
    pub unsolicited: u64,
    /// Cycles whose correction the rate limit or the bounds changed.
    pub limited_cycles: u64,
    pub max_consecutive_late: u64,
    /// Whether the protocol stopped the run, how it ended, its message, and the loop's timing.
    #[serde(flatten)]
    pub run: servo_udp_sim::RunEnd<End>,
    pub first_ipoc: u64,
    pub last_ipoc: u64,
    /// X Y Z A B C.
    pub start_pose: [f64; 6],
    pub final_pose: [f64; 6],
    /// A1..A6 when joint corrections are simulated.
    pub final_joints: Option<[f64; 6]>,
    /// The total correction at the end (absolute: the offset; relative: the sum of steps).
    pub final_correction: [f64; 6],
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
impl From<&SimSummary> for servo_report::RsiControllerSummary {
    fn from(s: &SimSummary) -> Self {
        Self {
            cycle_ms: s.cycle_ms,
            timeout: s.timeout,
            cycles: s.cycles,
            on_time: s.on_time,
            late: s.late,
            no_reply: s.no_reply,
            max_consecutive_late: s.max_consecutive_late,
            limited_cycles: s.limited_cycles,
            stopped: s.run.stopped,
            message: s.run.message.clone(),
            reply_latency: s.run.timing.reply_latency,
        }
    }
}
