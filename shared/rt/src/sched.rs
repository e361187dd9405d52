//! Scheduling of the calling thread: SCHED_FIFO at a priority, back to the normal scheduler,
//! and pinning to one core. Called before the loop; may allocate (error messages).

use crate::{RtError, RtStep};

/// Put the calling thread under SCHED_FIFO at `priority` (1..=99 on Linux).
///
/// Refused (EPERM) without CAP_SYS_NICE or an RLIMIT_RTPRIO at least `priority`; the error says
/// so and shows the current limit.
pub fn set_fifo(priority: i32) -> Result<(), RtError> {
    // SAFETY: plain calls without pointers.
    let (min, max) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if priority < min || priority > max {
        return Err(RtError::BadPriority { priority, min, max });
    }
    set_policy(libc::SCHED_FIFO, priority)
}

/// Put the calling thread back under the normal scheduler (SCHED_OTHER).
pub fn set_normal() -> Result<(), RtError> {
    set_policy(libc::SCHED_OTHER, 0)
}

fn set_policy(policy: i32, priority: i32) -> Result<(), RtError> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pthread_self() is the calling thread.
    // pthread_setschedparam returns the error number (it does not set errno).
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy, &param) };
    if rc != 0 {
        return Err(RtError::from_errno(RtStep::SetFifo, rc));
    }
    Ok(())
}

/// The calling thread's SCHED_FIFO priority, or `None` under another policy.
pub fn fifo_priority() -> Option<i32> {
    let mut policy = 0;
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid out-pointers for the calling thread.
    let rc = unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    (rc == 0 && policy == libc::SCHED_FIFO).then_some(param.sched_priority)
}

/// Pin the calling thread to core `cpu` (through core_affinity).
///
/// Fails with [`RtError::NoSuchCpu`] naming the cores this process may use when `cpu` is not
/// one of them (no such core, or outside the cpuset).
pub fn pin_to_cpu(cpu: usize) -> Result<(), RtError> {
    let available: Vec<usize> = core_affinity::get_core_ids()
        .unwrap_or_default()
        .iter()
        .map(|c| c.id)
        .collect();
    // core_affinity's CPU_SET panics beyond the cpu_set_t.
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(RtError::NoSuchCpu { cpu, available });
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: cpu }) {
        return Ok(());
    }
    let errno = crate::memory::errno();
    if available.contains(&cpu) && errno != 0 {
        return Err(RtError::from_errno(RtStep::PinCpu, errno));
    }
    Err(RtError::NoSuchCpu { cpu, available })
}

/// The core the calling thread runs on now (`sched_getcpu`).
pub fn current_cpu() -> Option<usize> {
    // SAFETY: plain call.
    let c = unsafe { libc::sched_getcpu() };
    (c >= 0).then_some(c as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_is_applied_or_refused_clearly() {
        let r = std::thread::spawn(|| {
            let r = set_fifo(10);
            let now = fifo_priority();
            (r, now)
        })
        .join()
        .expect("thread");
        match r {
            (Ok(()), now) => assert_eq!(
                now,
                Some(10),
                "SCHED_FIFO accepted but the thread is not at priority 10"
            ),
            (Err(e), now) => {
                assert!(e.is_refusal(), "{e}");
                assert!(
                    e.to_string().contains("needs CAP_SYS_NICE / rtprio limit"),
                    "{e}"
                );
                assert_eq!(now, None);
                eprintln!("SCHED_FIFO refused here: {e} (test continues degraded)");
            }
        }
    }

    #[test]
    fn fifo_then_normal_leaves_the_thread_normal() {
        std::thread::spawn(|| {
            if set_fifo(5).is_ok() {
                set_normal().expect("back to SCHED_OTHER");
            }
            assert_eq!(fifo_priority(), None);
        })
        .join()
        .expect("thread");
    }

    #[test]
    fn out_of_range_priority_is_rejected_before_the_call() {
        for p in [0, 100, -3] {
            match set_fifo(p) {
                Err(RtError::BadPriority { priority, min, max }) => {
                    assert_eq!((priority, min, max), (p, 1, 99))
                }
                other => panic!("priority {p}: expected BadPriority, got {other:?}"),
            }
        }
    }

    #[test]
    fn pin_to_an_available_core_moves_the_thread_there() {
        let cores = core_affinity::get_core_ids().expect("core ids");
        let last = cores.last().expect("at least one core").id;
        std::thread::spawn(move || {
            pin_to_cpu(last).expect("pin to an available core");
            assert_eq!(current_cpu(), Some(last));
        })
        .join()
        .expect("thread");
    }

    #[test]
    fn pin_to_a_missing_core_names_the_available_ones() {
        for missing in [1000, 4000] {
            let e = std::thread::spawn(move || pin_to_cpu(missing))
                .join()
                .expect("thread")
                .unwrap_err();
            match &e {
                RtError::NoSuchCpu { cpu, available } => {
                    assert_eq!(*cpu, missing);
                    assert!(!available.is_empty());
                }
                other => panic!("expected NoSuchCpu, got {other:?}"),
            }
            assert!(
                e.to_string()
                    .contains(&format!("core {missing} is not available")),
                "{e}"
            );
        }
    }
}
