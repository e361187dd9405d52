//! The DDCMP link state machine, the same for both ends: start-up (STRT / STACK / ACK), message
//! numbering with piggy-backed acknowledgement (RESP), NAK with reasons, the REP timer, and link
//! restart. Sans I/O: bytes come in through [`Ddcmp::receive`], bytes go out through a
//! [`FrameSink`], time is passed in as CLOCK_MONOTONIC nanoseconds.
//!
//! Unacknowledged data messages are kept in a small fixed ring and retransmitted after a NAK or
//! a REP that shows them lost. Explicit ACKs are delayed (profile `ack_delay_ms`) so that in
//! steady state every acknowledgement rides on the next data message and costs no wire time.
//!
//! Runs in the control loop: never allocates after construction, never blocks, never panics.

use crate::decoder::{Decoded, Decoder, DecoderCounters};

use crate::error::LinkError;
use crate::frame::{self, Control, ControlKind, MAX_DATA, MAX_FRAME, NakReason, QSYNC, SELECT};

/// Where a link end puts the messages it sends.
pub trait FrameSink {
    /// Queues one complete message for the wire.
    fn send(&mut self, now_ns: u64, frame: &[u8]) -> Result<(), LinkError>;
}

/// Link state (DDCMP: halted, STRT sent, STACK sent, running).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinkState {
    #[default]
    Halted,
    /// STRT sent, waiting for STACK.
    IStart,
    /// STACK sent, waiting for ACK or data.
    AStart,
    Running,
}

/// Link timers and address, taken from the ALTER profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdcmpConfig {
    pub address: u8,
    pub rep_timeout_ns: u64,
    pub start_retry_ns: u64,
    pub ack_delay_ns: u64,
    /// NAK the first data message that arrives out of sequence (a message before it was lost
    /// without trace, e.g. its SOH destroyed), so the sender retransmits at once instead of
    /// after its REP timer. DDCMP's receiver only drops such a message and waits for REP; any
    /// NAK makes a DDCMP sender retransmit what is unacknowledged, so a conforming peer
    /// recovers either way. One NAK per gap: the next one only after an in-sequence message.
    pub nak_on_gap: bool,
}

impl DdcmpConfig {
    pub fn from_profile(p: &servo_config::link::AlterProfile) -> Self {
        Self {
            address: p.address,
            rep_timeout_ns: ms_to_ns(p.rep_timeout_s * 1000.0),
            start_retry_ns: ms_to_ns(p.start_retry_ms),
            ack_delay_ns: ms_to_ns(p.ack_delay_ms),
            nak_on_gap: false,
        }
    }
}

pub(crate) fn ms_to_ns(ms: f64) -> u64 {
    if ms.is_finite() && ms > 0.0 {
        (ms * 1e6) as u64
    } else {
        0
    }
}

/// What the link tells the layer above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEvent<'a> {
    /// The link reached the running state.
    Up,
    /// The peer restarted a running link (a STRT while running): sequence numbers are reset and
    /// the start-up handshake runs again.
    Restarted,
    /// An in-sequence data message.
    Data(&'a [u8]),
}

/// Link counters (decoder counters included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub decoder: DecoderCounters,
    pub data_sent: u64,
    pub data_received: u64,
    pub acks_sent: u64,
    pub naks_sent: u64,
    pub naks_received: u64,
    pub reps_sent: u64,
    pub retransmits: u64,
    pub duplicates: u64,
    pub out_of_sequence: u64,
    pub link_restarts: u64,
    /// Messages refused because the retransmission window was full.
    pub tx_ring_overflows: u64,
}

impl LinkCounters {
    /// Header and data CRC failures.
    pub fn crc_errors(&self) -> u64 {
        self.decoder.header_crc_errors + self.decoder.data_crc_errors
    }
}

const RING: usize = 8;

#[derive(Clone, Copy)]
struct Slot {
    num: u8,
    len: u16,
    data: [u8; MAX_DATA],
}

/// One end of a DDCMP link.
pub struct Ddcmp {
    decoder: Decoder,
    core: Core,
}

struct Core {
    cfg: DdcmpConfig,
    state: LinkState,
    /// Number of the last in-sequence message received (R).
    r: u8,
    /// Number of the last message sent (N).
    n: u8,
    /// Highest number acknowledged by the peer (A).
    a: u8,
    ack_pending_since: Option<u64>,
    /// A NAK has been sent for the current gap in the received numbers ([`DdcmpConfig::nak_on_gap`]).
    gap_naked: bool,
    last_start_tx: u64,
    rep_timer_from: u64,
    ring: Box<[Slot]>,
    tx: Box<[u8]>,
    counters: LinkCounters,
}

impl std::fmt::Debug for Ddcmp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ddcmp")
            .field("state", &self.core.state)
            .field("r", &self.core.r)
            .field("n", &self.core.n)
            .field("a", &self.core.a)
            .finish_non_exhaustive()
    }
}

/// `x` is at or before `y` in modulo-256 order (within half the window).
fn seq_le(x: u8, y: u8) -> bool {
    y.wrapping_sub(x) < 128
}

impl Ddcmp {
    pub fn new(cfg: DdcmpConfig) -> Self {
        Self {
            decoder: Decoder::new(),
            core: Core::new(cfg),
        }
    }

    pub fn state(&self) -> LinkState {
        self.core.state
    }

    pub fn is_running(&self) -> bool {
        self.core.state == LinkState::Running
    }

    pub fn counters(&self) -> LinkCounters {
        let mut c = self.core.counters;
        c.decoder = self.decoder.counters();
        c
    }

    /// Starts (or restarts) the link: sends STRT and waits for STACK.
    pub fn start(&mut self, now: u64, sink: &mut impl FrameSink) -> Result<(), LinkError> {
        self.decoder.reset();
        self.core.start(now, sink)
    }

    /// Sends one data message (1..=512 bytes), acknowledging what was received so far.
    pub fn send_data(
        &mut self,
        now: u64,
        data: &[u8],
        sink: &mut impl FrameSink,
    ) -> Result<(), LinkError> {
        self.core.send_data(now, data, sink)
    }

    /// Timers: STRT / STACK retries, the delayed ACK, the REP timer.
    pub fn poll_timers(&mut self, now: u64, sink: &mut impl FrameSink) -> Result<(), LinkError> {
        self.core.poll_timers(now, sink)
    }

    /// The earliest time [`Ddcmp::poll_timers`] has something to do.
    pub fn next_timer(&self) -> u64 {
        self.core.next_timer()
    }

    /// Feeds received bytes; `on` gets each link event. It must copy what it keeps: a data
    /// payload borrows the decoder's buffer. Every message is handled even when sending a
    /// response fails; the first such error is returned.
    pub fn receive(
        &mut self,
        now: u64,
        bytes: &[u8],
        sink: &mut impl FrameSink,
        mut on: impl FnMut(LinkEvent<'_>),
    ) -> Result<(), LinkError> {
        let core = &mut self.core;
        let mut result = Ok(());
        self.decoder.feed(bytes, |d| {
            let r = core.handle(now, d, sink, &mut on);
            if result.is_ok() {
                result = r;
            }
        });
        result
    }
}

impl Core {
    fn new(cfg: DdcmpConfig) -> Self {
        Self {
            cfg,
            state: LinkState::Halted,
            r: 0,
            n: 0,
            a: 0,
            ack_pending_since: None,
            gap_naked: false,
            last_start_tx: 0,
            rep_timer_from: 0,
            ring: vec![
                Slot {
                    num: 0,
                    len: 0,
                    data: [0; MAX_DATA]
                };
                RING
            ]
            .into_boxed_slice(),
            tx: vec![0u8; MAX_FRAME].into_boxed_slice(),
            counters: LinkCounters::default(),
        }
    }

    fn reset_numbers(&mut self) {
        self.r = 0;
        self.n = 0;
        self.a = 0;
        self.ack_pending_since = None;
        self.gap_naked = false;
        for s in self.ring.iter_mut() {
            s.len = 0;
        }
    }

    fn start(&mut self, now: u64, sink: &mut impl FrameSink) -> Result<(), LinkError> {
        if self.state == LinkState::Running {
            self.counters.link_restarts += 1;
        }
        self.reset_numbers();
        self.state = LinkState::IStart;
        self.last_start_tx = now;
        sink.send(now, &frame::strt(self.cfg.address))
    }

    fn control(
        &mut self,
        now: u64,
        kind: ControlKind,
        subtype: u8,
        num: u8,
        sink: &mut impl FrameSink,
    ) -> Result<(), LinkError> {
        let flags = match kind {
            ControlKind::Strt | ControlKind::Stack => QSYNC | SELECT,
            _ => 0,
        };
        let resp = match kind {
            ControlKind::Strt | ControlKind::Stack => 0,
            _ => self.r,
        };
        let b = frame::control_bytes(&Control {
            kind,
            subtype,
            flags,
            resp,
            num,
            addr: self.cfg.address,
        });
        match kind {
            ControlKind::Ack => {
                self.counters.acks_sent += 1;
                self.ack_pending_since = None;
            }
            ControlKind::Nak => {
                self.counters.naks_sent += 1;
                self.ack_pending_since = None;
            }
            ControlKind::Rep => self.counters.reps_sent += 1,
            _ => {}
        }
        sink.send(now, &b)
    }

    fn nak(
        &mut self,
        now: u64,
        reason: NakReason,
        sink: &mut impl FrameSink,
    ) -> Result<(), LinkError> {
        if self.state != LinkState::Running {
            return Ok(());
        }
        self.control(now, ControlKind::Nak, reason as u8, 0, sink)
    }

    fn send_data(
        &mut self,
        now: u64,
        data: &[u8],
        sink: &mut impl FrameSink,
    ) -> Result<(), LinkError> {
        if self.state != LinkState::Running {
            return Err(LinkError::NotRunning);
        }
        let num = self.n.wrapping_add(1);
        // Keep a copy for retransmission. A full window refuses the message: giving the oldest
        // up would leave a hole the receiver waits on for ever (it takes messages in order
        // only), and every later message would be dropped as out of sequence.
        let idx = num as usize % RING;
        if self.ring[idx].len != 0 {
            self.counters.tx_ring_overflows += 1;
            return Err(LinkError::WindowFull {
                outstanding: self.n.wrapping_sub(self.a),
            });
        }
        let len = frame::encode_data(&mut self.tx, 0, self.r, num, self.cfg.address, data)?;
        let slot = &mut self.ring[idx];
        slot.num = num;
        slot.len = data.len() as u16;
        slot.data[..data.len()].copy_from_slice(data);
        if self.a == self.n {
            self.rep_timer_from = now;
        }
        self.n = num;
        self.ack_pending_since = None;
        self.counters.data_sent += 1;
        sink.send(now, &self.tx[..len])
    }

    fn process_ack(&mut self, resp: u8) {
        // Only numbers we have sent can be acknowledged.
        if !seq_le(resp, self.n) || !seq_le(self.a, resp) {
            return;
        }
        while self.a != resp {
            self.a = self.a.wrapping_add(1);
            let idx = self.a as usize % RING;
            if self.ring[idx].num == self.a {
                self.ring[idx].len = 0;
            }
        }
    }

    fn retransmit(&mut self, now: u64, sink: &mut impl FrameSink) -> Result<(), LinkError> {
        let mut num = self.a;
        while num != self.n {
            num = num.wrapping_add(1);
            let idx = num as usize % RING;
            let slot = self.ring[idx];
            if slot.num != num || slot.len == 0 {
                continue;
            }
            let len = frame::encode_data(
                &mut self.tx,
                0,
                self.r,
                num,
                self.cfg.address,
                &slot.data[..slot.len as usize],
            )?;
            self.counters.retransmits += 1;
            self.ack_pending_since = None;
            sink.send(now, &self.tx[..len])?;
        }
        self.rep_timer_from = now;
        Ok(())
    }

    fn poll_timers(&mut self, now: u64, sink: &mut impl FrameSink) -> Result<(), LinkError> {
        match self.state {
            LinkState::Halted => Ok(()),
            LinkState::IStart | LinkState::AStart => {
                if now.saturating_sub(self.last_start_tx) >= self.cfg.start_retry_ns {
                    self.last_start_tx = now;
                    let b = if self.state == LinkState::IStart {
                        frame::strt(self.cfg.address)
                    } else {
                        frame::stack(self.cfg.address)
                    };
                    sink.send(now, &b)?;
                }
                Ok(())
            }
            LinkState::Running => {
                if let Some(since) = self.ack_pending_since
                    && now.saturating_sub(since) >= self.cfg.ack_delay_ns
                {
                    self.control(now, ControlKind::Ack, 0, 0, sink)?;
                }
                if self.a != self.n
                    && now.saturating_sub(self.rep_timer_from) >= self.cfg.rep_timeout_ns
                {
                    self.rep_timer_from = now;
                    let n = self.n;
                    self.control(now, ControlKind::Rep, 0, n, sink)?;
                }
                Ok(())
            }
        }
    }

    fn next_timer(&self) -> u64 {
        match self.state {
            LinkState::Halted => u64::MAX,
            LinkState::IStart | LinkState::AStart => {
                self.last_start_tx.saturating_add(self.cfg.start_retry_ns)
            }
            LinkState::Running => {
                let mut t = u64::MAX;
                if let Some(since) = self.ack_pending_since {
                    t = t.min(since.saturating_add(self.cfg.ack_delay_ns));
                }
                if self.a != self.n {
                    t = t.min(self.rep_timer_from.saturating_add(self.cfg.rep_timeout_ns));
                }
                t
            }
        }
    }

    fn handle(
        &mut self,
        now: u64,
        d: Decoded<'_>,
        sink: &mut impl FrameSink,
        on: &mut impl FnMut(LinkEvent<'_>),
    ) -> Result<(), LinkError> {
        match d {
            Decoded::Garbage { .. } => Ok(()),
            Decoded::HeaderCrcError { first } => {
                if first == frame::SOH {
                    self.nak(now, NakReason::HeaderCrc, sink)
                } else {
                    Ok(())
                }
            }
            Decoded::DataCrcError { .. } => self.nak(now, NakReason::DataCrc, sink),
            Decoded::TooLong { .. } => self.nak(now, NakReason::MessageTooLong, sink),
            Decoded::HeaderFormat { .. } => self.nak(now, NakReason::HeaderFormat, sink),
            Decoded::Control(c) => self.on_control(now, c, sink, on),
            Decoded::Data { header, payload } => {
                match self.state {
                    LinkState::Halted | LinkState::IStart => return Ok(()),
                    LinkState::AStart => {
                        self.state = LinkState::Running;
                        self.emit(now, LinkEvent::Up, sink, on)?;
                    }
                    LinkState::Running => {}
                }
                self.process_ack(header.resp);
                let expected = self.r.wrapping_add(1);
                if header.num == expected {
                    self.r = expected;
                    self.gap_naked = false;
                    self.counters.data_received += 1;
                    if self.ack_pending_since.is_none() {
                        self.ack_pending_since = Some(now);
                    }
                    self.emit(now, LinkEvent::Data(payload), sink, on)
                } else if seq_le(header.num, self.r) {
                    self.counters.duplicates += 1;
                    self.control(now, ControlKind::Ack, 0, 0, sink)
                } else {
                    self.counters.out_of_sequence += 1;
                    if self.cfg.nak_on_gap && !self.gap_naked {
                        self.gap_naked = true;
                        self.nak(now, NakReason::RepResponse, sink)
                    } else {
                        Ok(())
                    }
                }
            }
        }
    }

    fn emit(
        &mut self,
        now: u64,
        ev: LinkEvent<'_>,
        sink: &mut impl FrameSink,
        on: &mut impl FnMut(LinkEvent<'_>),
    ) -> Result<(), LinkError> {
        let _ = (now, sink);
        on(ev);
        Ok(())
    }

    fn on_control(
        &mut self,
        now: u64,
        c: Control,
        sink: &mut impl FrameSink,
        on: &mut impl FnMut(LinkEvent<'_>),
    ) -> Result<(), LinkError> {
        match (c.kind, self.state) {
            (ControlKind::Strt, LinkState::Running) => {
                // A STRT while running is a protocol error: the peer restarted. Start again.
                self.counters.link_restarts += 1;
                self.reset_numbers();
                self.state = LinkState::AStart;
                self.last_start_tx = now;
                self.emit(now, LinkEvent::Restarted, sink, on)?;
                sink.send(now, &frame::stack(self.cfg.address))
            }
            (ControlKind::Strt, _) => {
                self.reset_numbers();
                self.state = LinkState::AStart;
                self.last_start_tx = now;
                sink.send(now, &frame::stack(self.cfg.address))
            }
            (ControlKind::Stack, LinkState::IStart | LinkState::AStart) => {
                self.state = LinkState::Running;
                self.control(now, ControlKind::Ack, 0, 0, sink)?;
                self.emit(now, LinkEvent::Up, sink, on)
            }
            (ControlKind::Stack, LinkState::Running) => {
                self.control(now, ControlKind::Ack, 0, 0, sink)
            }
            (ControlKind::Ack, LinkState::AStart) => {
                if c.resp == 0 {
                    self.state = LinkState::Running;
                    self.emit(now, LinkEvent::Up, sink, on)
                } else {
                    Ok(())
                }
            }
            (ControlKind::Ack, LinkState::Running) => {
                self.process_ack(c.resp);
                if self.a == self.n {
                    self.rep_timer_from = now;
                }
                Ok(())
            }
            (ControlKind::Nak, LinkState::Running) => {
                self.counters.naks_received += 1;
                self.process_ack(c.resp);
                self.retransmit(now, sink)
            }
            (ControlKind::Rep, LinkState::Running) => {
                if c.num == self.r {
                    self.control(now, ControlKind::Ack, 0, 0, sink)
                } else {
                    self.nak(now, NakReason::RepResponse, sink)
                }
            }
            _ => Ok(()),
        }
    }
}
