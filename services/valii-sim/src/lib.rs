//! valii-sim: a stand-in for the VAL II controller and the PUMA 560 arm, for running and testing
//! the whole system without the robot.
//!
//! The core ([`controller::Valii`]: link, ALTER state machine, wire model, terminal, arm) is
//! driven by a clock the caller passes in, so tests run it without real time; the binary
//! (`src/main.rs`) is a thin shell that adds the pseudo-terminal or serial port, the
//! absolute-deadline 28 ms loop and the iceoryx2 robot-state publisher.

mod alter_state;
pub mod controller;
mod counters;
mod delay_line;
mod fault_schedule;
pub mod pty;
mod records;
mod terminal;
pub mod wire;

pub use controller::{AlterPhase, FaultCounters, SimCounters, SimSettings, Valii};
/// The PUMA 560's kinematics (now shared with control).
pub use servo_kinematics as kinematics;
