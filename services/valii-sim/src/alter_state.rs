//! ALTER's state machine as the controller runs it (docs/ALTER.md): the phase, the tick
//! numbering, the outstanding request and the reply to it, the deadline, the consecutive
//! misses and the status bits the next request carries; and the judgement of a reply at the
//! next tick.
//!
//! It only decides: it never sends, never moves the arm and never writes a record (the
//! controller does, from what it returns). Runs in the simulator's tick: no allocation, no
//! blocking, no panic.

use servo_config::link::TimingMaster;
use servo_link::alter::{self, AltReq};

/// ALTER as the controller runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlterPhase {
    /// Not started (waiting for the link or for the terminal command).
    Off,
    On,
    /// Ended: 0 cleanly, otherwise the ALT_ERR code.
    Ended {
        code: u16,
    },
}

/// What a reply (ALT_DATA) that arrived while ALTER was on is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arrival {
    /// On time for the outstanding request: kept for the judgement.
    OnTime,
    /// A second copy of the reply already kept.
    Duplicate,
    /// After its deadline, or for an older request: discarded.
    Late,
}

/// The judgement of the previous tick's reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Judgement {
    /// Nothing to judge (no request outstanding; host-timed: the host has not started).
    Nothing,
    /// The reply to the outstanding request came on time: these counts go to the arm.
    Applied([i16; 6]),
    /// The outstanding request had no reply in time.
    Missed,
    /// Host-timed: the host's latest correction came in time.
    HostApplied([i16; 6]),
    /// Host-timed: no correction in time since the host started streaming.
    HostMissed,
}

/// The ALTER state machine's state.
#[derive(Debug, Clone)]
pub(crate) struct AlterState {
    pub phase: AlterPhase,
    /// ALTER is to start at the next tick once the link runs.
    pub start_pending: bool,
    /// ALT_ERR waiting to be sent (the link down, or its window full).
    pub pending_err: Option<u16>,
    /// Tick number of the last request sent.
    pub tick_no: u16,
    /// When the last tick ran (`None` before the first).
    pub last_tick: Option<u64>,
    /// Consecutive ticks without a reply in time.
    pub misses: u16,
    requested: Option<u16>,
    reply: Option<(u16, [i16; 6], u64)>,
    latest_host: Option<([i16; 6], u64)>,
    /// Host-timed mode: the host has started streaming (misses count from then on).
    host_streaming: bool,
    status_next: u8,
    tick_ns: u64,
    margin_ns: u64,
}

impl AlterState {
    /// Off, ticks of `tick_ns`, replies due `margin_ns` before the next tick.
    pub(crate) fn new(tick_ns: u64, margin_ns: u64) -> Self {
        Self {
            phase: AlterPhase::Off,
            start_pending: false,
            pending_err: None,
            tick_no: 0,
            last_tick: None,
            misses: 0,
            requested: None,
            reply: None,
            latest_host: None,
            host_streaming: false,
            status_next: 0,
            tick_ns,
            margin_ns,
        }
    }

    pub(crate) fn is_on(&self) -> bool {
        self.phase == AlterPhase::On
    }

    pub(crate) fn tick_ns(&self) -> u64 {
        self.tick_ns
    }

    /// The deadline of the reply to a request sent at `t`.
    pub(crate) fn deadline_after(&self, t: u64) -> u64 {
        t + self.tick_ns - self.margin_ns
    }

    /// The time replies judged at `t` must have arrived by.
    pub(crate) fn judged_by(&self, t: u64) -> u64 {
        t.saturating_sub(self.margin_ns)
    }

    /// ALTER starts: no request, no reply, no misses.
    pub(crate) fn begin(&mut self) {
        self.phase = AlterPhase::On;
        self.start_pending = false;
        self.misses = 0;
        self.status_next = 0;
        self.requested = None;
        self.reply = None;
        self.latest_host = None;
        self.host_streaming = false;
    }

    /// ALTER ends with `code` (0: cleanly).
    pub(crate) fn finish(&mut self, code: u16) {
        self.phase = AlterPhase::Ended { code };
        self.requested = None;
        self.reply = None;
    }

    /// The reply to request `tick` arrived completely at `t` (controller-timed).
    pub(crate) fn reply(&mut self, t: u64, tick: u16, counts: [i16; 6]) -> Arrival {
        // Only the outstanding request's deadline is known exactly.
        let deadline = self
            .last_tick
            .filter(|_| self.requested == Some(tick))
            .map(|last| last + self.tick_ns - self.margin_ns);
        match deadline {
            Some(deadline) if t <= deadline => {
                if self.reply.is_some_and(|r| r.0 == tick) {
                    Arrival::Duplicate
                } else {
                    self.reply = Some((tick, counts, t));
                    Arrival::OnTime
                }
            }
            _ => Arrival::Late,
        }
    }

    /// The host's correction arrived completely at `t` (host-timed): the latest one counts.
    pub(crate) fn host_correction(&mut self, t: u64, counts: [i16; 6]) {
        self.latest_host = Some((counts, t));
        self.host_streaming = true;
    }

    /// Judges the previous tick's reply at the tick that must have it by `deadline`; an
    /// applied one clears the consecutive misses.
    pub(crate) fn judge(&mut self, master: TimingMaster, deadline: u64) -> Judgement {
        match master {
            TimingMaster::Controller => {
                let Some(k) = self.requested else {
                    return Judgement::Nothing;
                };
                match self.reply.take() {
                    Some((tick, counts, at)) if tick == k && at <= deadline => {
                        self.misses = 0;
                        Judgement::Applied(counts)
                    }
                    _ => Judgement::Missed,
                }
            }
            TimingMaster::Host => match self.latest_host.take() {
                Some((counts, at)) if at <= deadline => {
                    self.misses = 0;
                    Judgement::HostApplied(counts)
                }
                other => {
                    self.latest_host = other;
                    if self.host_streaming {
                        Judgement::HostMissed
                    } else {
                        Judgement::Nothing
                    }
                }
            },
        }
    }

    /// The tick is judged: no request outstanding until the next one is sent.
    pub(crate) fn judged(&mut self) {
        self.requested = None;
        self.reply = None;
    }

    /// A miss: true when it is one too many (ALTER ends with ALT_ERR deadline).
    pub(crate) fn missed(&mut self, max_consecutive: u32) -> bool {
        self.misses = self.misses.saturating_add(1);
        self.status_next |= alter::STATUS_PREV_MISSED;
        u32::from(self.misses) >= max_consecutive
    }

    /// A correction was clipped to the limits (the next request says so).
    pub(crate) fn clipped(&mut self) {
        self.status_next |= alter::STATUS_CLIPPED;
    }

    /// The next request (tick number advanced, status bits consumed): it is outstanding from
    /// now on, whether or not the link takes it.
    pub(crate) fn next_request(&mut self, mode: u8, moving: bool) -> AltReq {
        self.tick_no = self.tick_no.wrapping_add(1);
        let mut status = self.status_next;
        if moving {
            status |= alter::STATUS_MOTION;
        }
        self.status_next = 0;
        self.requested = Some(self.tick_no);
        AltReq {
            tick: self.tick_no,
            mode,
            status,
            misses: self.misses,
        }
    }

    /// The last request, with the ending bit (no reply expected).
    pub(crate) fn ending_request(&self, mode: u8) -> AltReq {
        AltReq {
            tick: self.tick_no,
            mode,
            status: self.status_next | alter::STATUS_ENDING,
            misses: self.misses,
        }
    }
}
