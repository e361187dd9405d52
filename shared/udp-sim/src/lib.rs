//! What the simulators of the UDP robots (KUKA RSI's `rsi-sim`, ABB EGM's `egm-sim`) share,
//! once:
//!
//! - [`run`]: the UDP loop of a simulated controller, generic over [`SimController`] (what a
//!   protocol's controller does at each cycle's deadline and with each reply): the socket, the
//!   periodic timer, the receive loop with the kernel's arrival stamps, the latency
//!   histograms and their percentiles ([`LoopTiming`]), how the run ends ([`Ended`]).
//! - [`arm`]: [`PumaArm`], the PUMA 560 the simulators move and publish each cycle.
//! - [`cli`]: the command line's shared steps (the system's PUMA, the host's address from
//!   stdin, signals and SCHED_FIFO, the summary written and printed, the exit status).
//!
//! Real time: the loop and the arm run every cycle (4 ms for EGM and RSI's fast cycle) and
//! must never allocate, block (but on the timer and the socket's wait up to a deadline) or
//! panic; everything is allocated before the first cycle (`tests/no_alloc.rs` of the sims).

pub mod arm;
pub mod cli;
pub mod run;

pub use arm::PumaArm;
pub use run::{
    Ended, LATE_SEND_NS, LoopTiming, POLL_MARGIN_NS, Percentiles, ReplyTiming, RunEnd, RunError,
    RunOptions, RunStats, SimController, run,
};
