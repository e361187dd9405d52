//! The input-to-motion delay (`simulator.alter_delay_ms`): corrections that arrived in time,
//! held until they are due to reach the arm. A fixed ring; when it is full the oldest comes
//! out at once (the caller applies it).
//!
//! It only holds counts and their due times: it never applies them, never judges them and
//! never looks at ALTER's state. Runs in the simulator's tick: no allocation after
//! [`DelayLine::new`], no blocking, no panic.

/// Corrections the delay can hold (a second of 28 ms ticks).
const SLOTS: usize = 64;

/// Corrections received and not yet applied: when each is due, and its counts.
#[derive(Debug, Clone)]
pub(crate) struct DelayLine {
    slots: [(u64, [i16; 6]); SLOTS],
    head: usize,
    len: usize,
    delay_ns: u64,
}

impl DelayLine {
    /// A delay of `delay_ns` (0: corrections go to the arm at once, the line is unused).
    pub(crate) fn new(delay_ns: u64) -> Self {
        Self {
            slots: [(0, [0; 6]); SLOTS],
            head: 0,
            len: 0,
            delay_ns,
        }
    }

    /// No delay: a correction is applied the tick it is judged on time.
    pub(crate) fn is_direct(&self) -> bool {
        self.delay_ns == 0
    }

    /// The oldest correction, taken out when the line is full (to make room for one more).
    pub(crate) fn make_room(&mut self) -> Option<[i16; 6]> {
        if self.len < SLOTS {
            return None;
        }
        self.pop()
    }

    /// Holds `counts`, judged at `t`, until `t` plus the delay. The caller has made room
    /// ([`DelayLine::make_room`]); if it has not, the oldest is lost.
    pub(crate) fn push(&mut self, t: u64, counts: &[i16; 6]) {
        if self.len == SLOTS {
            let _ = self.pop();
        }
        self.slots[(self.head + self.len) % SLOTS] = (t + self.delay_ns, *counts);
        self.len += 1;
    }

    /// The oldest correction if it is due by `t`.
    pub(crate) fn pop_due(&mut self, t: u64) -> Option<[i16; 6]> {
        if self.len == 0 || self.slots[self.head].0 > t {
            return None;
        }
        self.pop()
    }

    /// Forgets every correction still held (ALTER ended: they never reach the arm).
    pub(crate) fn clear(&mut self) {
        self.len = 0;
    }

    fn pop(&mut self) -> Option<[i16; 6]> {
        if self.len == 0 {
            return None;
        }
        let (_, counts) = self.slots[self.head];
        self.head = (self.head + 1) % SLOTS;
        self.len -= 1;
        Some(counts)
    }
}
