//! What a run shares in-process with a viewer on its own threads (the live page): the newest
//! status, as the command channel would answer it, the run's epoch and, once over, why the run
//! ended. The run loop writes it every turn; readers copy it out. No command, so no audit line,
//! is needed to watch a run.

use std::sync::Mutex;

use servo_messages::StatusV1;

/// One look at the run.
#[derive(Debug, Clone, Default)]
pub struct LiveSnapshot {
    pub status: StatusV1,
    /// The run's epoch (`SERVO_EPOCH_NS`), CLOCK_MONOTONIC ns; 0 before the processes start.
    pub epoch_ns: u64,
    /// Why the run ended (the scenario's end, an operator's stop, a signal, control or the
    /// simulator exiting); `None` while it runs.
    pub ended: Option<String>,
}

/// The cell the run loop writes and viewers read.
#[derive(Debug, Default)]
pub struct LiveStatus {
    inner: Mutex<LiveSnapshot>,
}

impl LiveStatus {
    pub fn new() -> Self {
        Self::default()
    }

    /// The newest snapshot.
    pub fn get(&self) -> LiveSnapshot {
        self.inner.lock().map(|s| s.clone()).unwrap_or_default()
    }

    pub(crate) fn set(&self, status: StatusV1, epoch_ns: u64) {
        if let Ok(mut s) = self.inner.lock() {
            s.status = status;
            s.epoch_ns = epoch_ns;
        }
    }

    pub(crate) fn end(&self, why: String) {
        if let Ok(mut s) = self.inner.lock() {
            s.ended = Some(why);
        }
    }
}
