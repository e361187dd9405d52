//! Apply a process's real-time configuration (`[processes.<name>]`: cpu, priority,
//! lock_memory, on_refused) in the right order and report what took effect.
//!
//! Runs once at start, before the loop: it may allocate (the report, error texts). Order:
//! mlockall + mallopt, stack prefault, pinning, SCHED_FIFO (last, so the setup itself does not
//! run at real-time priority on a shared core).

use serde::{Deserialize, Serialize};

use crate::{
    RtError, lock_memory, memory::DEFAULT_PREFAULT_BYTES, pin_to_cpu, prefault_stack, set_fifo,
};

/// What a process does when mlockall, pinning or SCHED_FIFO is refused (the configuration's
/// `processes.<name>.on_refused`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnRefused {
    /// Report it and run without it (the simulated default).
    Degrade,
    /// Report it and exit with an error (a real arm).
    Stop,
}

/// What to apply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSetup {
    /// mlockall + mallopt.
    pub lock_memory: bool,
    /// Stack bytes to prefault (0 = none).
    pub prefault_stack_bytes: usize,
    /// Core to pin the calling thread to.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority of the calling thread.
    pub priority: Option<i32>,
    /// Stop at the first refusal, or note it and go on.
    pub on_refused: OnRefused,
}

/// What took effect. `refusals` has one line per step the system refused (empty when all
/// took effect); under `on_refused = "degrade"` the process runs without those steps.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport {
    pub mlocked: bool,
    pub sched_fifo: bool,
    pub cpu: Option<usize>,
    pub refusals: Vec<String>,
}

impl RtReport {
    /// True when every requested step took effect.
    pub fn complete(&self) -> bool {
        self.refusals.is_empty()
    }

    /// Says on stderr, as process `who`, what did not take effect, when anything did not.
    pub fn note_if_incomplete(&self, who: &str) {
        if !self.complete() {
            eprintln!("{who}: real-time setup incomplete: {}", self.summary());
        }
    }

    /// One line for the log: `mlocked=yes fifo=no cpu=1 (refused: ...)`.
    pub fn summary(&self) -> String {
        let yn = |b: bool| if b { "yes" } else { "no" };
        let cpu = self.cpu.map_or("-".to_string(), |c| c.to_string());
        let mut s = format!(
            "mlocked={} sched_fifo={} cpu={cpu}",
            yn(self.mlocked),
            yn(self.sched_fifo)
        );
        if !self.refusals.is_empty() {
            s.push_str(&format!(" (degraded: {})", self.refusals.join("; ")));
        }
        s
    }
}

impl RtSetup {
    /// The steps a process asks for, with the default stack prefault when any real-time step is
    /// requested.
    pub fn requested(
        lock_memory: bool,
        cpu: Option<usize>,
        priority: Option<i32>,
        on_refused: OnRefused,
    ) -> Self {
        let any_rt = lock_memory || priority.is_some();
        Self {
            lock_memory,
            prefault_stack_bytes: if any_rt { DEFAULT_PREFAULT_BYTES } else { 0 },
            cpu,
            priority,
            on_refused,
        }
    }

    /// Apply the steps to the calling thread (and, for memory, the process).
    ///
    /// A refusal (permissions, limits, an unavailable core) is returned as an error under
    /// `on_refused = "stop"` and noted in [`RtReport::refusals`] under `"degrade"`. Errors that
    /// are not refusals (an invalid priority) are always returned.
    pub fn apply(&self) -> Result<RtReport, RtError> {
        let mut report = RtReport::default();
        if self.lock_memory {
            report.mlocked = self.step(lock_memory(), &mut report)?;
        }
        if self.prefault_stack_bytes > 0 {
            self.step(prefault_stack(self.prefault_stack_bytes), &mut report)?;
        }
        if let Some(cpu) = self.cpu
            && self.step(pin_to_cpu(cpu), &mut report)?
        {
            report.cpu = Some(cpu);
        }
        if let Some(p) = self.priority {
            report.sched_fifo = self.step(set_fifo(p), &mut report)?;
        }
        Ok(report)
    }

    fn step(&self, r: Result<(), RtError>, report: &mut RtReport) -> Result<bool, RtError> {
        match r {
            Ok(()) => Ok(true),
            Err(e) if e.is_refusal() && self.on_refused == OnRefused::Degrade => {
                report.refusals.push(e.to_string());
                Ok(false)
            }
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(setup: RtSetup) -> Result<RtReport, RtError> {
        setup.apply()
    }

    fn section(cpu: Option<usize>, priority: Option<i32>, on_refused: OnRefused) -> RtSetup {
        RtSetup::requested(false, cpu, priority, on_refused)
    }

    #[test]
    fn degrade_notes_a_missing_core_and_goes_on() {
        let r = std::thread::spawn(|| apply(section(Some(4000), None, OnRefused::Degrade)))
            .join()
            .expect("thread");
        let report = r.expect("degrade never fails on a refusal");
        assert_eq!(report.cpu, None);
        assert_eq!(report.refusals.len(), 1);
        assert!(
            report.refusals[0].contains("core 4000"),
            "{:?}",
            report.refusals
        );
        assert!(
            report.summary().contains("degraded: CPU pinning refused"),
            "{}",
            report.summary()
        );
    }

    #[test]
    fn stop_returns_the_refusal() {
        let r = std::thread::spawn(|| apply(section(Some(4000), None, OnRefused::Stop)))
            .join()
            .expect("thread");
        assert!(
            matches!(r, Err(RtError::NoSuchCpu { cpu: 4000, .. })),
            "{r:?}"
        );
    }

    #[test]
    fn a_bad_priority_is_an_error_even_when_degrading() {
        let r = std::thread::spawn(|| apply(section(None, Some(150), OnRefused::Degrade)))
            .join()
            .expect("thread");
        assert!(
            matches!(r, Err(RtError::BadPriority { priority: 150, .. })),
            "{r:?}"
        );
    }

    #[test]
    fn fifo_and_pinning_take_effect_or_are_reported() {
        let r = std::thread::spawn(|| {
            let r = apply(section(Some(0), Some(20), OnRefused::Degrade));
            (r, crate::sched::fifo_priority())
        })
        .join()
        .expect("thread");
        let (report, prio) = (r.0.expect("degrade"), r.1);
        assert_eq!(report.cpu, Some(0));
        if report.sched_fifo {
            assert_eq!(prio, Some(20));
        } else {
            assert_eq!(report.refusals.len(), 1, "{:?}", report.refusals);
            eprintln!(
                "SCHED_FIFO refused here: {} (test continues degraded)",
                report.refusals[0]
            );
        }
    }
}
