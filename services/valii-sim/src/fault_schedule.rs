//! The fault schedule (`simulator.faults`) and what it has injected: at ALTER tick indices a
//! stall, a link restart, a NAK (the next message from the host is damaged on arrival, so the
//! link's own NAK answers it), a silent line (nothing sent arrives), the port gone (the binary
//! closes the pseudo-terminal and opens a new one). Message and byte faults are in
//! [`crate::wire`]; [`FaultCounters`] counts them all.
//!
//! It decides which fault starts and counts down the ones under way; it never judges a reply,
//! never sends and never changes ALTER's state (a restart it schedules, the controller
//! carries out). Runs in the simulator's tick: no allocation after [`FaultSchedule::new`], no
//! blocking, no panic.

use servo_config::simulator::FaultSection;
use servo_link::frame::{DATA_OVERHEAD, ENQ, HEADER_LEN, MAX_DATA, SOH};

use crate::wire::{MessageFaults, WireTx};

/// Faults injected so far, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultCounters {
    pub corrupted_bytes: u64,
    pub dropped_bytes: u64,
    pub messages: MessageFaults,
    /// Messages from the host damaged on arrival (each draws the link's NAK).
    pub naks_forced: u64,
    /// Silent periods started, and the ticks they lasted.
    pub silences: u64,
    pub silent_ticks: u64,
    /// Times the port disappeared, ticks it was gone, times it came back.
    pub hangups: u64,
    pub port_gone_ticks: u64,
    pub reconnects: u64,
    pub stalls: u64,
    pub restarts: u64,
}

impl FaultCounters {
    /// Every fault injected so far, of any kind.
    pub fn total(&self) -> u64 {
        self.corrupted_bytes
            + self.dropped_bytes
            + self.messages.truncated
            + self.messages.duplicated
            + self.messages.reordered
            + self.messages.silenced
            + self.naks_forced
            + self.silent_ticks
            + self.port_gone_ticks
            + self.stalls
            + self.restarts
            + self.reconnects
    }
}

/// What the schedule does at an ALTER tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum AtTick {
    /// The tick runs (some faults may have started; none stops it).
    Run,
    /// The link is to restart (STRT from this end): the tick does nothing more.
    Restart,
    /// The controller stalls this tick: no judgement, no request.
    Stalled,
}

/// The schedule and the faults under way.
#[derive(Debug, Clone)]
pub(crate) struct FaultSchedule {
    plan: FaultSection,
    /// ALTER ticks since ALTER first started (never reset): the schedule's clock.
    next_index: u32,
    stall_left: u32,
    silent_left: u32,
    port_gone_left: u32,
    port_gone: bool,
    rx_frames: RxFrames,
    counters: FaultCounters,
}

impl FaultSchedule {
    pub(crate) fn new(plan: &FaultSection) -> Self {
        Self {
            plan: plan.clone(),
            next_index: 0,
            stall_left: 0,
            silent_left: 0,
            port_gone_left: 0,
            port_gone: false,
            rx_frames: RxFrames::default(),
            counters: FaultCounters::default(),
        }
    }

    /// Faults injected so far, the wire's own (bytes and messages) from `tx`.
    pub(crate) fn counters(&self, tx: &WireTx) -> FaultCounters {
        let mut f = self.counters;
        f.corrupted_bytes = tx.corrupted_bytes;
        f.dropped_bytes = tx.dropped_bytes;
        f.messages = tx.message_faults;
        f
    }

    /// A stall is under way: the controller neither judges nor sends.
    pub(crate) fn stalled(&self) -> bool {
        self.stall_left > 0
    }

    pub(crate) fn port_gone(&self) -> bool {
        self.port_gone
    }

    /// Damages the next data message from the host on arrival.
    pub(crate) fn force_nak(&mut self) {
        self.rx_frames.armed = true;
    }

    /// A byte from the host as it arrives (perhaps damaged, to force a NAK).
    pub(crate) fn arriving(&mut self, b: u8) -> u8 {
        let (b, damaged) = self.rx_frames.pass(b);
        if damaged {
            self.counters.naks_forced += 1;
        }
        b
    }

    /// The port is back (a new line): nothing of the old one is in flight.
    pub(crate) fn reconnected(&mut self, tx: &mut WireTx) {
        self.counters.reconnects += 1;
        tx.discard_held();
        self.rx_frames = RxFrames::default();
    }

    /// Every tick, ALTER on or not: the silent line and the missing port count down.
    pub(crate) fn count_down(&mut self, tx: &mut WireTx) {
        if self.silent_left > 0 {
            self.silent_left -= 1;
        }
        if self.port_gone_left > 0 {
            self.port_gone_left -= 1;
            if self.port_gone_left == 0 {
                self.port_gone = false;
            }
        }
        if self.port_gone {
            self.counters.port_gone_ticks += 1;
        }
        if self.silent_left > 0 {
            self.counters.silent_ticks += 1;
        }
        tx.silent = self.silent_left > 0 || self.port_gone;
    }

    /// An ALTER tick: its index (the schedule's clock), and the faults due at it started.
    pub(crate) fn alter_tick(&mut self, tx: &mut WireTx) -> (u32, AtTick) {
        let idx = self.next_index;
        self.next_index += 1;
        let plan = &self.plan;
        if plan.restart_at_ticks.contains(&idx) {
            self.counters.restarts += 1;
            return (idx, AtTick::Restart);
        }
        if plan.stall_at_ticks.contains(&idx) {
            self.counters.stalls += 1;
            self.stall_left = plan.stall_ticks;
        }
        if plan.nak_at_ticks.contains(&idx) {
            self.rx_frames.armed = true;
        }
        if plan.silent_at_ticks.contains(&idx) && plan.silent_ticks > 0 {
            self.counters.silences += 1;
            self.counters.silent_ticks += 1;
            self.silent_left = plan.silent_ticks;
            tx.silent = true;
        }
        if plan.hangup_at_ticks.contains(&idx) && !self.port_gone {
            self.counters.hangups += 1;
            self.counters.port_gone_ticks += 1;
            self.port_gone = true;
            self.port_gone_left = plan.hangup_ticks.max(1);
            tx.silent = true;
            tx.discard_held();
        }
        if self.stall_left > 0 {
            self.stall_left -= 1;
            return (idx, AtTick::Stalled);
        }
        (idx, AtTick::Run)
    }
}

/// Finds the message boundaries of the bytes from the host, to damage the last byte (the data
/// CRC) of the next data message when a NAK is to be forced. A header counts only when its CRC
/// is good, so damage on the line (or garbage) never puts it out of step for long.
#[derive(Debug, Clone, Copy, Default)]
struct RxFrames {
    pos: usize,
    total: usize,
    header: [u8; HEADER_LEN],
    damage: bool,
    armed: bool,
}

impl RxFrames {
    /// The byte as it arrives; true in the second value when a message was damaged.
    fn pass(&mut self, b: u8) -> (u8, bool) {
        if self.pos == 0 && b != SOH && b != ENQ {
            return (b, false);
        }
        if self.pos < HEADER_LEN {
            self.header[self.pos] = b;
            self.pos += 1;
            if self.pos < HEADER_LEN {
                return (b, false);
            }
            let h = &self.header;
            let good = servo_link::crc::crc16(&h[..6]).to_le_bytes() == [h[6], h[7]];
            let count = h[1] as usize | ((h[2] as usize & 0x3F) << 8);
            if !good || h[0] == ENQ || count == 0 || count > MAX_DATA {
                self.pos = 0;
                return (b, false);
            }
            self.total = DATA_OVERHEAD + count;
            self.damage = self.armed;
            return (b, false);
        }
        self.pos += 1;
        if self.pos < self.total {
            return (b, false);
        }
        self.pos = 0;
        if self.damage {
            self.damage = false;
            self.armed = false;
            return (b ^ 0x01, true);
        }
        (b, false)
    }
}
