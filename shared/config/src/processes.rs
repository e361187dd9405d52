//! Which processes run, pinned to which cores, at which real-time priority, and what to do when
//! the operating system refuses a real-time request.

use serde::{Deserialize, Serialize};

use crate::{Issue, Validate, validate::range_i64};

pub use servo_rt::OnRefused;

/// One process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessSection {
    /// Start this process (`servo up`, `servo demo`).
    pub enabled: bool,
    /// Core to pin the process (its real-time thread, for control) to; none = not pinned.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority 1..99; none = the normal scheduler.
    pub priority: Option<i32>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) at start.
    pub lock_memory: bool,
    /// What to do when a real-time request is refused.
    pub on_refused: OnRefused,
}

impl Default for ProcessSection {
    fn default() -> Self {
        Self {
            enabled: true,
            cpu: None,
            priority: None,
            lock_memory: false,
            on_refused: OnRefused::Degrade,
        }
    }
}

impl ProcessSection {
    /// The real-time steps this section asks for; `.apply()` them on the thread to set up.
    pub fn rt_setup(&self) -> servo_rt::RtSetup {
        servo_rt::RtSetup::requested(self.lock_memory, self.cpu, self.priority, self.on_refused)
    }

    fn rt(cpu: usize, priority: i32) -> Self {
        Self {
            cpu: Some(cpu),
            priority: Some(priority),
            lock_memory: true,
            ..Self::default()
        }
    }
}

impl Validate for ProcessSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        if let Some(p) = self.priority {
            range_i64(issues, &format!("{key}.priority"), p as i64, 1, 99);
        }
        if let Some(c) = self.cpu {
            range_i64(issues, &format!("{key}.cpu"), c as i64, 0, 1023);
        }
    }
}

/// The processes of the system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Processes {
    pub camera: ProcessSection,
    pub vision: ProcessSection,
    pub control: ProcessSection,
    pub simulator: ProcessSection,
    /// The supervisor (`servo up`, `servo demo`) with its live page and recorder: kept off the
    /// real-time core. The processes it starts pin themselves.
    pub supervisor: ProcessSection,
    /// Supervisor: restarts of camera or vision allowed within `restart_window_s`.
    pub max_restarts: u32,
    /// Supervisor: the window over which restarts are counted, seconds.
    pub restart_window_s: f64,
    /// Supervisor: first restart delay, doubled on each restart in the window, seconds.
    pub restart_backoff_s: f64,
}

impl Default for Processes {
    fn default() -> Self {
        Self {
            camera: ProcessSection {
                cpu: Some(0),
                ..ProcessSection::default()
            },
            vision: ProcessSection {
                cpu: Some(0),
                ..ProcessSection::default()
            },
            control: ProcessSection::rt(1, 80),
            simulator: ProcessSection::rt(0, 70),
            supervisor: ProcessSection {
                cpu: Some(0),
                ..ProcessSection::default()
            },
            max_restarts: 50,
            restart_window_s: 60.0,
            restart_backoff_s: 0.05,
        }
    }
}

impl Validate for Processes {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        self.camera.validate(&format!("{key}.camera"), issues);
        self.vision.validate(&format!("{key}.vision"), issues);
        self.control.validate(&format!("{key}.control"), issues);
        self.simulator.validate(&format!("{key}.simulator"), issues);
        self.supervisor
            .validate(&format!("{key}.supervisor"), issues);
        crate::validate::positive_f64(
            issues,
            &format!("{key}.restart_window_s"),
            self.restart_window_s,
            "seconds",
        );
        crate::validate::range_f64(
            issues,
            &format!("{key}.restart_backoff_s"),
            self.restart_backoff_s,
            0.0,
            60.0,
            "seconds",
        );
    }
}
