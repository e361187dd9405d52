//! The per-tick records (`servo_report::SimTick`, the rows of `valii-sim-ticks.csv`): the open
//! record of the outstanding request, the last judged one (held one tick for a reply that
//! arrives after its judgement), and a small ring of finished records the binary takes.
//!
//! It only writes down what the controller did: it never judges a reply, never sends, never
//! changes ALTER's state. Runs in the simulator's tick: no allocation after
//! [`TickRecords::new`], no blocking, no panic; when the binary does not take the records in
//! time the oldest are dropped and counted.

use servo_link::LinkCounters;
use servo_report::{Outcome, SimTick};

/// Finished records the ring holds.
const RING: usize = 16;

/// Fault and link-event totals so far: a record's counts are what they grew by in its span.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Totals {
    pub faults: u64,
    pub link_events: u64,
}

impl Totals {
    /// `faults` injected so far, and every link event that means a message was damaged, lost
    /// or sent again.
    pub(crate) fn new(faults: u64, l: &LinkCounters) -> Self {
        Self {
            faults,
            link_events: l.crc_errors()
                + l.decoder.resyncs
                + l.naks_sent
                + l.naks_received
                + l.retransmits
                + l.reps_sent
                + l.out_of_sequence
                + l.link_restarts,
        }
    }
}

/// A record begun at the tick scheduled at `t` (ALTER tick `index`), the loop having woken at
/// `wall`: no request, outcome [`Outcome::Ended`] until judged.
pub(crate) fn begun(index: u32, t: u64, wall: u64, deadline_ns: u64) -> SimTick {
    SimTick {
        index,
        wire_tick: None,
        scheduled_ns: t,
        woke_late_ns: wall.saturating_sub(t),
        request_due_ns: None,
        request_left_ns: None,
        reply_read_ns: None,
        reply_arrival_ns: None,
        deadline_ns,
        judged_ns: None,
        outcome: Outcome::Ended,
        faults: 0,
        link_events: 0,
    }
}

/// The tick records.
#[derive(Debug, Clone)]
pub(crate) struct TickRecords {
    /// The record of the outstanding request's tick, until it is judged.
    open: Option<SimTick>,
    /// The last tick judged, kept one tick for a reply that arrives after its judgement.
    judged: Option<SimTick>,
    /// Finished records for the binary to write.
    ring: [Option<SimTick>; RING],
    head: usize,
    len: usize,
    /// Records lost because the binary did not take them in time.
    dropped: u64,
    /// Wall time of the loop's wake-up for the current tick.
    wall_now: u64,
    /// Totals when the open record began.
    base: Totals,
}

impl TickRecords {
    pub(crate) fn new() -> Self {
        Self {
            open: None,
            judged: None,
            ring: [None; RING],
            head: 0,
            len: 0,
            dropped: 0,
            wall_now: 0,
            base: Totals::default(),
        }
    }

    /// Records lost because the binary did not take them in time.
    pub(crate) fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Wall time of the loop's wake-up for the tick about to run.
    pub(crate) fn woke(&mut self, now: u64) {
        self.wall_now = now;
    }

    pub(crate) fn wall_now(&self) -> u64 {
        self.wall_now
    }

    /// A request is outstanding (its record not judged yet).
    pub(crate) fn is_open(&self) -> bool {
        self.open.is_some()
    }

    /// The record of the request just sent (replaces any open one).
    pub(crate) fn open(&mut self, r: SimTick) {
        self.open = Some(r);
    }

    /// The binary wrote everything taken so far at `now`: the open request has left if the
    /// wire model had delivered it.
    pub(crate) fn written(&mut self, now: u64) {
        if let Some(r) = self.open.as_mut()
            && r.request_left_ns.is_none()
            && r.request_due_ns.is_some_and(|d| d <= now)
        {
            r.request_left_ns = Some(now);
        }
    }

    /// The reply to `wire_tick` was read at `read` and arrived at `arrival` (its first copy
    /// only), in the open record or the one judged last.
    pub(crate) fn reply_seen(&mut self, wire_tick: u16, read: u64, arrival: u64) {
        for r in [self.open.as_mut(), self.judged.as_mut()]
            .into_iter()
            .flatten()
        {
            if r.wire_tick == Some(wire_tick) && r.reply_read_ns.is_none() {
                r.reply_read_ns = Some(read);
                r.reply_arrival_ns = Some(arrival);
            }
        }
    }

    /// Judges the open record: it becomes the held judged one, the previous held one goes to
    /// the ring. `now` is the totals at the judgement.
    pub(crate) fn close(&mut self, outcome: Outcome, now: Totals) {
        let Some(mut r) = self.open.take() else {
            return;
        };
        r.outcome = outcome;
        r.judged_ns = Some(self.wall_now.max(r.scheduled_ns));
        // Spans follow each other: what happened since the last judgement is this tick's.
        r.faults = now.faults.saturating_sub(self.base.faults) as u32;
        r.link_events = now.link_events.saturating_sub(self.base.link_events) as u32;
        self.base = now;
        if let Some(prev) = self.judged.replace(r) {
            self.push(prev);
        }
    }

    /// A stalled tick's record `r`, finished at once (after the held judged one); the next
    /// span starts from `now`.
    pub(crate) fn stalled(&mut self, r: SimTick, now: Totals) {
        if let Some(prev) = self.judged.take() {
            self.push(prev);
        }
        self.push(r);
        self.base = now;
    }

    /// Closes the records still open (the end of the run): the last judged tick, and an
    /// outstanding request as [`Outcome::Ended`].
    pub(crate) fn finish(&mut self, now: Totals) {
        if let Some(r) = self.judged.take() {
            self.push(r);
        }
        if self.open.is_some() {
            self.close(Outcome::Ended, now);
            if let Some(r) = self.judged.take() {
                self.push(r);
            }
        }
    }

    /// The oldest finished record not yet taken.
    pub(crate) fn take(&mut self) -> Option<SimTick> {
        if self.len == 0 {
            return None;
        }
        let r = self.ring[self.head].take();
        self.head = (self.head + 1) % RING;
        self.len -= 1;
        r
    }

    fn push(&mut self, r: SimTick) {
        if self.len == RING {
            self.head = (self.head + 1) % RING;
            self.len -= 1;
            self.dropped += 1;
        }
        let i = (self.head + self.len) % RING;
        self.ring[i] = Some(r);
        self.len += 1;
    }
}
