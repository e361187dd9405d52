//! A running system's status as the operator's tools and the tests read it: asked over the
//! command channel (never from a file), so it is the same under `servo up`, `servo demo` and
//! the systemd unit. [`SystemStatus`] is also what `servo status --json` prints.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use servo_messages::{CommandKind, ProcessStatusV1, StatusV1};

/// One process of the system.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessState {
    /// `control`, `camera`, `vision`, `valii-sim`, `supervisor`, and `bridge` where enabled.
    pub name: String,
    /// `None` while it is down (or, for the simulator, on a real VAL II).
    pub pid: Option<u32>,
    pub restarts: u32,
}

/// What a running system reports of itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SystemStatus {
    /// Seconds since the run's start.
    pub t_s: f64,
    /// The last ALTER tick seen in telemetry.
    pub tick: u64,
    pub pose_samples: u64,
    pub missed_replies: u64,
    pub rejected_frames: u64,
    /// Control holds (no fresh pose).
    pub holding: bool,
    /// Control's corrections reach the arm.
    pub armed: bool,
    /// The last second's progress line.
    pub last_second: String,
    pub processes: Vec<ProcessState>,
}

/// The operator's table: one line of counters, one row per process, the last second.
impl std::fmt::Display for SystemStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "running {:.1} s | ALTER tick {} | pose samples {} | missed replies {} | rejected frames {}{}",
            self.t_s,
            self.tick,
            self.pose_samples,
            self.missed_replies,
            self.rejected_frames,
            if self.holding { " | HOLDING" } else { "" }
        )?;
        writeln!(f, "{:<11} {:>8} {:>9}", "process", "pid", "restarts")?;
        for p in &self.processes {
            let pid = p.pid.map_or("-".to_string(), |p| p.to_string());
            writeln!(f, "{:<11} {pid:>8} {:>9}", p.name, p.restarts)?;
        }
        writeln!(f, "last second: {}", self.last_second)
    }
}

impl From<&StatusV1> for SystemStatus {
    fn from(s: &StatusV1) -> Self {
        let p = |name: &str, p: ProcessStatusV1| ProcessState {
            name: name.into(),
            pid: (p.pid != 0).then_some(p.pid),
            restarts: p.restarts,
        };
        let mut processes = vec![
            p("control", s.control),
            p("camera", s.camera),
            p("vision", s.vision),
            p("simulator", s.simulator),
            p(
                "supervisor",
                ProcessStatusV1 {
                    pid: s.supervisor_pid,
                    restarts: 0,
                },
            ),
        ];
        // Only where one is enabled: a cell without a bridge has none to be down.
        if s.bridge != ProcessStatusV1::default() {
            processes.push(p("bridge", s.bridge));
        }
        Self {
            t_s: s.t_s,
            tick: s.tick,
            pose_samples: s.pose_samples,
            missed_replies: s.missed_replies,
            rejected_frames: s.rejected_frames,
            holding: s.holding != 0,
            armed: s.armed != 0,
            last_second: s.last_second.as_str().to_string(),
            processes,
        }
    }
}

impl SystemStatus {
    /// The pid of process `name`, while it runs.
    pub fn pid_of(&self, name: &str) -> Option<u32> {
        self.processes
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| p.pid)
    }
}

/// Asks the supervisor of `prefix` for its status, waiting up to `timeout`.
pub fn query(prefix: &str, who: &str, timeout: Duration) -> anyhow::Result<SystemStatus> {
    let r = crate::commands::send(prefix, CommandKind::Status, who, timeout)?;
    Ok(SystemStatus::from(&r.status))
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_messages::TextV1;

    #[test]
    fn a_process_that_is_down_has_no_pid() {
        let s = StatusV1 {
            tick: 7,
            control: ProcessStatusV1 {
                pid: 40,
                restarts: 0,
            },
            vision: ProcessStatusV1 {
                pid: 0,
                restarts: 2,
            },
            supervisor_pid: 39,
            holding: 1,
            last_second: TextV1::new("t=1"),
            ..StatusV1::default()
        };
        let st = SystemStatus::from(&s);
        assert_eq!(st.pid_of("control"), Some(40));
        assert_eq!(st.pid_of("vision"), None);
        assert_eq!(st.pid_of("supervisor"), Some(39));
        assert_eq!(st.processes[2].restarts, 2);
        assert!(st.holding);
        let back: SystemStatus =
            serde_json::from_str(&serde_json::to_string(&st).unwrap()).unwrap();
        assert_eq!(back, st);
    }
}
