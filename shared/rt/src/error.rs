//! Why a real-time step failed: which step, the error number, and what to change on the
//! machine. Refusals (the system said no: permissions, limits) are separated from failures
//! (bad arguments, unexpected errors) so the caller can degrade on the former.

use std::fmt;

/// The real-time steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtStep {
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    LockMemory,
    /// mallopt(M_TRIM_THRESHOLD, -1) / mallopt(M_MMAP_MAX, 0).
    Mallopt,
    /// Touching the stack so its pages are resident.
    PrefaultStack,
    /// sched_setaffinity through core_affinity.
    PinCpu,
    /// pthread_setschedparam(SCHED_FIFO).
    SetFifo,
    /// clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME).
    Sleep,
    /// Holding /dev/cpu_dma_latency (PM QoS).
    CpuLatency,
}

impl fmt::Display for RtStep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RtStep::LockMemory => "mlockall",
            RtStep::Mallopt => "mallopt",
            RtStep::PrefaultStack => "stack prefault",
            RtStep::PinCpu => "CPU pinning",
            RtStep::SetFifo => "SCHED_FIFO",
            RtStep::Sleep => "clock_nanosleep",
            RtStep::CpuLatency => "PM QoS cpu latency",
        })
    }
}

/// A real-time step that did not happen.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RtError {
    /// The system refused it: permissions or resource limits. Fix the machine or run degraded.
    #[error("{step} refused: {hint} ({})", os(*errno))]
    Refused {
        step: RtStep,
        errno: i32,
        hint: String,
    },
    /// The system call failed for another reason.
    #[error("{step} failed: {}", os(*errno))]
    Failed { step: RtStep, errno: i32 },
    /// The requested core is not one this process may run on.
    #[error(
        "CPU pinning refused: core {cpu} is not available to this process (available: {available:?})"
    )]
    NoSuchCpu { cpu: usize, available: Vec<usize> },
    /// The priority is outside what SCHED_FIFO accepts.
    #[error("SCHED_FIFO priority {priority} is outside {min}..={max}")]
    BadPriority { priority: i32, min: i32, max: i32 },
    /// The stack to prefault is larger than what is left of this thread's stack.
    #[error(
        "stack prefault of {requested} bytes does not fit: {available} bytes left on this thread's stack"
    )]
    StackTooSmall { requested: usize, available: usize },
    /// A timer period of zero or beyond what the clock can represent.
    #[error("timer period {period_ns} ns is invalid (expected 1 ns to 1 hour)")]
    BadPeriod { period_ns: u128 },
}

impl RtError {
    /// True when the system refused (permissions, limits, cores): the case a process may run
    /// degraded in. False for programming errors (bad priority, bad period).
    pub fn is_refusal(&self) -> bool {
        matches!(
            self,
            RtError::Refused { .. } | RtError::NoSuchCpu { .. } | RtError::StackTooSmall { .. }
        )
    }

    /// The error for `errno` returned by `step`, with the hint of what to change when it is a
    /// refusal.
    pub fn from_errno(step: RtStep, errno: i32) -> Self {
        let hint = match (step, errno) {
            (RtStep::LockMemory, libc::EPERM) => Some("needs CAP_IPC_LOCK or a memlock limit (LimitMEMLOCK=infinity, ulimit -l unlimited)".to_string()),
            (RtStep::LockMemory, libc::ENOMEM) => Some(format!(
                "memlock limit too small ({}); set LimitMEMLOCK=infinity or `ulimit -l unlimited`",
                memlock_limit()
            )),
            (RtStep::LockMemory, libc::EAGAIN) => Some("some memory could not be locked (memlock limit or memory pressure)".to_string()),
            (RtStep::SetFifo, libc::EPERM) => Some(format!(
                "needs CAP_SYS_NICE / rtprio limit ({}; set LimitRTPRIO=99 or an rtprio line in /etc/security/limits.conf)",
                rtprio_limit()
            )),
            (RtStep::PinCpu, libc::EPERM) => Some("needs CAP_SYS_NICE to change another thread's affinity".to_string()),
            (RtStep::PinCpu, libc::EINVAL) => Some("the core is outside this process's cpuset (cgroup or taskset)".to_string()),
            _ => None,
        };
        match hint {
            Some(hint) => RtError::Refused { step, errno, hint },
            None => RtError::Failed { step, errno },
        }
    }
}

fn os(errno: i32) -> String {
    format!(
        "errno {errno}: {}",
        std::io::Error::from_raw_os_error(errno)
    )
}

fn rlimit(resource: libc::__rlimit_resource_t) -> Option<(u64, u64)> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `r` is a valid, writable rlimit.
    let rc = unsafe { libc::getrlimit(resource, &mut r) };
    (rc == 0).then_some((r.rlim_cur, r.rlim_max))
}

fn show_limit(v: u64, scale: u64, unit: &str) -> String {
    if v == libc::RLIM_INFINITY {
        "unlimited".into()
    } else {
        format!("{}{unit}", v / scale)
    }
}

/// The memlock limit, as `ulimit -l` shows it.
pub(crate) fn memlock_limit() -> String {
    match rlimit(libc::RLIMIT_MEMLOCK) {
        Some((cur, max)) => format!(
            "RLIMIT_MEMLOCK {} (hard {})",
            show_limit(cur, 1024, " KiB"),
            show_limit(max, 1024, " KiB")
        ),
        None => "RLIMIT_MEMLOCK unknown".into(),
    }
}

/// The rtprio limit, as `ulimit -r` shows it.
pub(crate) fn rtprio_limit() -> String {
    match rlimit(libc::RLIMIT_RTPRIO) {
        Some((cur, max)) => format!(
            "RLIMIT_RTPRIO {} (hard {})",
            show_limit(cur, 1, ""),
            show_limit(max, 1, "")
        ),
        None => "RLIMIT_RTPRIO unknown".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eperm_on_fifo_is_a_refusal_naming_the_capability() {
        let e = RtError::from_errno(RtStep::SetFifo, libc::EPERM);
        assert!(e.is_refusal());
        let s = e.to_string();
        assert!(
            s.starts_with("SCHED_FIFO refused: needs CAP_SYS_NICE / rtprio limit"),
            "{s}"
        );
        assert!(s.contains("RLIMIT_RTPRIO"), "{s}");
        assert!(s.contains("errno 1"), "{s}");
    }

    #[test]
    fn enomem_on_mlock_names_the_limit() {
        let s = RtError::from_errno(RtStep::LockMemory, libc::ENOMEM).to_string();
        assert!(s.contains("memlock limit too small"), "{s}");
        assert!(s.contains("RLIMIT_MEMLOCK"), "{s}");
    }

    #[test]
    fn unexpected_errno_is_a_failure_not_a_refusal() {
        let e = RtError::from_errno(RtStep::Sleep, libc::EFAULT);
        assert!(!e.is_refusal());
        assert!(
            e.to_string()
                .starts_with("clock_nanosleep failed: errno 14"),
            "{e}"
        );
    }
}
