//! The supervisor as a library: what `servo up`, `servo demo` and `servo soak` run, and what the
//! operator's commands talk to.
//!
//! - [`procs`]: one child process: start, watch, restart with back-off, stop.
//! - [`Supervisor`]: the system's processes together: the simulated VAL II (or none, on a real
//!   one), control, camera and vision; camera and vision restarted when they exit, control and
//!   the simulator never restarted behind the user's back.
//! - [`FaultPlan`]: the faults a run carries out on purpose (`servo demo --kill-vision`,
//!   `servo soak`), unit-tested without processes.
//! - [`monitor`]: what the supervisor sees of the run through the same iceoryx2 services
//!   anyone can open.
//! - [`commands`]: the command channel `<prefix>/commands`, and its audit log.
//! - [`run`]: one run: the processes, the plan, the commands and the monitor in one loop.
//! - [`prefix_lock`]: one system per service prefix, the running one named to a second.
//! - [`report`]: the typed run report (`report.json`) built from what the run saw.
//! - [`live`]: the newest status shared in-process with a viewer (the live page).
//! - [`tracking`]: the tracking figures: after convergence, the worst second, each phase.
//! - [`verdict`]: whether a run did what it was asked, and why not, in the operator's words.
//!
//! None of this is in the control process: the real-time thread never waits on the supervisor.

pub mod arming;
pub mod backend;
pub mod commands;
pub mod live;
pub mod misses;
pub mod monitor;
pub mod plan;
pub mod prefix_lock;
pub mod procs;
pub mod report;
pub mod run;
pub mod status;
mod supervisor;
pub mod tracking;
pub mod verdict;

pub use live::{LiveSnapshot, LiveStatus};
pub use plan::{Action, Fault, FaultPlan, Planned, SimFaults};
pub use procs::{Role, binary};
pub use run::{Mode, Run, RunOptions, run};

/// Pins the calling thread (and so the threads it starts after: the live page's server, the
/// recorder, the tap) where `processes.supervisor` says, off the real-time core. A refusal is
/// printed, never fatal: the supervisor is not real-time.
pub fn keep_off_rt_core(cfg: &servo_config::SystemConfig) {
    match cfg.processes.supervisor.rt_setup().apply() {
        Ok(r) if !r.complete() => eprintln!("servo: supervisor placement: {}", r.summary()),
        Ok(_) => {}
        Err(e) => eprintln!("servo: supervisor placement: {e}"),
    }
}
pub use status::SystemStatus;
pub use supervisor::{Exit, SIM_SUMMARY_FILE, Supervisor};
