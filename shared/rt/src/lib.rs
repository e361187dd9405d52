//! What a real-time process needs from the operating system, and nothing else: the monotonic
//! clock, locked memory, a prefaulted stack, CPU pinning, SCHED_FIFO, and a periodic timer on
//! absolute deadlines that counts overruns and skips missed periods instead of bursting.
//!
//! Every step returns `Result<(), RtError>`; a refusal by the system (EPERM, a too small
//! RLIMIT_MEMLOCK, a core that is not ours) is an [`RtError`] naming the step and what to change,
//! and the caller decides to stop or to go on degraded ([`RtSetup::apply`] does that from the
//! configuration's `on_refused`).
//!
//! Order at start (see `docs/DEPLOY.md`): [`lock_memory`], create everything the loop needs,
//! [`prefault_stack`], [`pin_to_cpu`], [`set_fifo`], hold a [`CpuLatencyGuard`] (no deep idle
//! states while the process runs, as cyclictest does), then loop on [`PeriodicTimer::wait`].
//! [`monotonic_ns`] and [`PeriodicTimer::wait`] are safe in the loop: they never allocate, lock
//! or panic.

pub mod clock;
pub mod error;
pub mod exit;
pub mod fd;
pub mod memory;
pub mod pm_qos;
pub mod sched;
pub mod setup;
pub mod timer;

pub use clock::monotonic_ns;
pub use error::{RtError, RtStep};
pub use memory::{lock_memory, prefault_stack, unlock_memory};
pub use pm_qos::CpuLatencyGuard;
pub use sched::{pin_to_cpu, set_fifo, set_normal};
pub use setup::{OnRefused, RtReport, RtSetup};
pub use timer::{PeriodicTimer, Wake};
