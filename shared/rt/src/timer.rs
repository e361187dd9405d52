//! The periodic timer of every real-time loop: sleeps to absolute CLOCK_MONOTONIC deadlines
//! (`next += period`, `clock_nanosleep(TIMER_ABSTIME)`), so errors never accumulate.
//!
//! When the loop overruns (the next deadline has already passed when it calls [`wait`]), the
//! timer skips to the first deadline still in the future and counts the skipped periods as
//! overruns: it never returns at once to catch up (no burst).
//!
//! In the loop: [`PeriodicTimer::wait`] never allocates, never panics and blocks only in
//! `clock_nanosleep`.
//!
//! [`wait`]: PeriodicTimer::wait

use std::time::Duration;

use crate::{RtError, RtStep, clock::timespec_from_ns, monotonic_ns};

/// One wake-up of [`PeriodicTimer::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The deadline slept to, CLOCK_MONOTONIC ns.
    pub scheduled_ns: u64,
    /// When the thread ran again, CLOCK_MONOTONIC ns.
    pub woke_ns: u64,
    /// `woke_ns - scheduled_ns`: the wake-up latency.
    pub latency_ns: u64,
    /// Periods skipped before this deadline because the loop overran (0 normally).
    pub missed: u32,
}

/// A periodic timer on absolute deadlines.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    period_ns: u64,
    next_ns: u64,
    overruns: u64,
    wakes: u64,
}

const MAX_PERIOD_NS: u128 = 3_600_000_000_000;

impl PeriodicTimer {
    /// A timer whose first deadline is one period from now.
    pub fn new(period: Duration) -> Result<Self, RtError> {
        Self::starting_at(monotonic_ns(), period)
    }

    /// A timer whose first deadline is `start_ns + period` (CLOCK_MONOTONIC ns): for loops that
    /// must keep a phase, such as one tick after a request arrived.
    pub fn starting_at(start_ns: u64, period: Duration) -> Result<Self, RtError> {
        let p = period.as_nanos();
        if p == 0 || p > MAX_PERIOD_NS {
            return Err(RtError::BadPeriod { period_ns: p });
        }
        let period_ns = p as u64;
        Ok(Self {
            period_ns,
            next_ns: start_ns + period_ns,
            overruns: 0,
            wakes: 0,
        })
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline the next [`wait`](Self::wait) sleeps to (before any skip), ns.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_ns
    }

    /// Periods skipped so far because the loop overran.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Wake-ups so far.
    pub fn wakes(&self) -> u64 {
        self.wakes
    }

    /// Sleep to the next deadline that is still in the future and return when the thread runs
    /// again. Retries on EINTR. Never allocates, never panics.
    pub fn wait(&mut self) -> Result<Wake, RtError> {
        let now = monotonic_ns();
        let mut missed = 0u64;
        if self.next_ns <= now {
            missed = (now - self.next_ns) / self.period_ns + 1;
            self.next_ns += missed * self.period_ns;
        }
        let scheduled = self.next_ns;
        sleep_until_ns(scheduled)?;
        let woke = monotonic_ns();
        self.next_ns = scheduled + self.period_ns;
        self.overruns += missed;
        self.wakes += 1;
        Ok(Wake {
            scheduled_ns: scheduled,
            woke_ns: woke,
            latency_ns: woke.saturating_sub(scheduled),
            missed: missed.min(u32::MAX as u64) as u32,
        })
    }
}

/// Sleep until the absolute CLOCK_MONOTONIC time `deadline_ns`; retries on EINTR. Returns at
/// once when the deadline has passed. Never allocates or panics.
pub fn sleep_until_ns(deadline_ns: u64) -> Result<(), RtError> {
    let ts = timespec_from_ns(deadline_ns);
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with
        // TIMER_ABSTIME. clock_nanosleep returns the error number, it does not set errno.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            e => return Err(RtError::from_errno(RtStep::Sleep, e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn deadlines_are_exact_multiples_of_the_period() {
        let start = monotonic_ns();
        let mut t = PeriodicTimer::starting_at(start, Duration::from_millis(2)).expect("timer");
        for k in 1..=20u64 {
            let w = t.wait().expect("wait");
            // On a loaded box a wake may be late enough to skip periods; the deadline still
            // lies on the grid.
            assert_eq!(
                (w.scheduled_ns - start) % (2 * MS),
                0,
                "deadline off the grid"
            );
            assert!(w.scheduled_ns >= start + k * 2 * MS);
            assert!(w.woke_ns >= w.scheduled_ns, "woke before the deadline");
            assert_eq!(w.latency_ns, w.woke_ns - w.scheduled_ns);
        }
        assert_eq!(t.wakes(), 20);
    }

    #[test]
    fn an_overrun_skips_to_the_next_future_deadline_and_counts_the_misses() {
        let start = monotonic_ns();
        let mut t = PeriodicTimer::starting_at(start, Duration::from_millis(1)).expect("timer");
        t.wait().expect("first wait");
        // Work for 5.5 periods past the first deadline (busy, not sleep: it is the loop's work).
        let busy_until = start + MS + 5 * MS + MS / 2;
        while monotonic_ns() < busy_until {}
        let before = monotonic_ns();
        let w = t.wait().expect("wait after overrun");
        assert!(
            w.missed >= 5,
            "missed {} periods, expected at least 5",
            w.missed
        );
        assert!(
            w.scheduled_ns > before,
            "no burst: the deadline must be in the future, not a past one"
        );
        assert_eq!(w.scheduled_ns, start + (2 + w.missed as u64) * MS);
        assert_eq!(t.overruns(), w.missed as u64);
        // The next one is back on the grid, one period later.
        assert_eq!(t.next_deadline_ns(), w.scheduled_ns + MS);
    }

    #[test]
    fn zero_and_huge_periods_are_rejected() {
        assert!(matches!(
            PeriodicTimer::new(Duration::ZERO),
            Err(RtError::BadPeriod { period_ns: 0 })
        ));
        assert!(matches!(
            PeriodicTimer::new(Duration::from_secs(7200)),
            Err(RtError::BadPeriod { .. })
        ));
    }

    #[test]
    fn sleep_until_a_past_deadline_returns_at_once() {
        sleep_until_ns(1).expect("past deadline");
    }
}
