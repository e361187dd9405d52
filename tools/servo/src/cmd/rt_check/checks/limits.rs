//! The limits a real-time process needs: the RTPRIO and MEMLOCK resource limits (or the
//! capabilities that stand for them).

use super::*;

pub(super) const CAP_IPC_LOCK: u32 = 14;
pub(super) const CAP_SYS_NICE: u32 = 23;

pub fn rtprio(sys: &Sys, t: &Target) -> Finding {
    let status = sys.read("/proc/self/status").unwrap_or_default();
    if has_capability(&status, CAP_SYS_NICE) {
        return finding(
            "rtprio limit",
            Status::Pass,
            format!("CAP_SYS_NICE: SCHED_FIFO {} allowed", t.priority),
        );
    }
    match sys
        .read("/proc/self/limits")
        .as_deref()
        .and_then(|l| limit(l, "Max realtime priority"))
    {
        Some(v) if v >= t.priority as u64 => finding(
            "rtprio limit",
            Status::Pass,
            format!("RLIMIT_RTPRIO {} >= {}", show(v), t.priority),
        ),
        Some(v) => finding(
            "rtprio limit",
            Status::Fail,
            format!(
                "RLIMIT_RTPRIO {} < priority {}: SCHED_FIFO will be refused; LimitRTPRIO=99 in the unit, or `@servo - rtprio 99` in /etc/security/limits.conf",
                show(v),
                t.priority
            ),
        ),
        None => finding(
            "rtprio limit",
            Status::Warn,
            "cannot read /proc/self/limits",
        ),
    }
}

pub fn memlock(sys: &Sys) -> Finding {
    let status = sys.read("/proc/self/status").unwrap_or_default();
    if has_capability(&status, CAP_IPC_LOCK) {
        return finding(
            "memlock limit",
            Status::Pass,
            "CAP_IPC_LOCK: mlockall allowed",
        );
    }
    match sys
        .read("/proc/self/limits")
        .as_deref()
        .and_then(|l| limit(l, "Max locked memory"))
    {
        Some(u64::MAX) => finding("memlock limit", Status::Pass, "RLIMIT_MEMLOCK unlimited"),
        Some(v) => finding(
            "memlock limit",
            Status::Fail,
            format!(
                "RLIMIT_MEMLOCK {} KiB: mlockall of the control process will fail; LimitMEMLOCK=infinity in the unit, or `@servo - memlock unlimited` in /etc/security/limits.conf",
                v / 1024
            ),
        ),
        None => finding(
            "memlock limit",
            Status::Warn,
            "cannot read /proc/self/limits",
        ),
    }
}

pub(super) fn show(v: u64) -> String {
    if v == u64::MAX {
        "unlimited".into()
    } else {
        v.to_string()
    }
}
