//! The host's end of the ALTER link, sans I/O: bytes in, events out, replies queued as bytes for
//! the port. [`crate::driver::HostDriver`] wraps it around a serial port; tests can drive it
//! directly.
//!
//! Runs in the control loop: every buffer is allocated in [`HostLink::new`]; afterwards nothing
//! allocates, blocks or panics. Terminal text that the caller does not read is dropped (and
//! counted) when its fixed buffer is full.

use servo_config::link::{AlterProfile, TimingMaster};

use crate::alter::{self, AltData, AppMsg, STATUS_CLIPPED, STATUS_ENDING, STATUS_PREV_MISSED};
use crate::correction::{Correction, Quantised, Units};
use crate::ddcmp::{Ddcmp, DdcmpConfig, LinkCounters, LinkEvent, LinkState, ms_to_ns};
use crate::error::LinkError;
use crate::frame::MAX_DATA;
use crate::txbuf::TxBuf;
use crate::wire;

/// What [`HostLink::poll_event`] (and the driver's `poll`) reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// Nothing happened before the deadline.
    Idle,
    /// The DDCMP link came up.
    LinkUp,
    /// The controller restarted the link (or we did); ALTER, if it was on, is over.
    LinkRestarted,
    /// An ALTER request: reply with [`HostLink::reply`] for this `tick`.
    Request {
        tick: u16,
        /// `ALT_REQ` status bits (`alter::STATUS_*`).
        status: u8,
        /// Consecutive misses the controller counts.
        misses: u16,
        /// CLOCK_MONOTONIC ns when the request's bytes were read.
        received_ns: u64,
    },
    /// ALTER ended: `code` 0 when it ended cleanly (a request with the ending bit), otherwise the
    /// `ALT_ERR` code (1 deadline, 2 limit, 3 protocol, 4 link lost).
    AlterEnded { code: u16 },
    /// Terminal text arrived; read it with [`HostLink::read_terminal`].
    Terminal,
}

/// ALTER as the host sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AlterState {
    /// No request seen yet.
    #[default]
    Off,
    On,
    Ended {
        code: u16,
    },
}

/// Link and ALTER state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverState {
    pub link: LinkState,
    pub alter: AlterState,
}

/// Driver counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverCounters {
    pub requests: u64,
    pub replies: u64,
    /// Replies sent for a tick that was no longer the newest request, or later after the request
    /// than the wire-time budget allows (see docs/ALTER.md).
    pub late_replies: u64,
    /// Requests whose status said the previous reply was late or missing (the controller's view).
    pub missed_reported: u64,
    /// Requests whose status said the previous correction was clipped.
    pub clipped_reported: u64,
    /// Corrections that saturated the i16 range when quantised.
    pub saturated: u64,
    pub naks_sent: u64,
    pub naks_received: u64,
    pub crc_errors: u64,
    pub resyncs: u64,
    pub link_restarts: u64,
    pub alter_ends: u64,
    /// Messages on the ALTER channel that could not be decoded or were unexpected.
    pub protocol_errors: u64,
    pub terminal_dropped: u64,
    pub events_dropped: u64,
    /// All link-level counters.
    pub link: LinkCounters,
}

const EVENTS: usize = 32;
const TERM: usize = 4096;

/// The host's protocol logic.
pub struct HostLink {
    ddcmp: Ddcmp,
    tx: TxBuf,
    units: Units,
    timing_master: TimingMaster,
    /// Longest time after reading a request at which the reply can still arrive in time.
    reply_budget_ns: u64,
    events: [Event; EVENTS],
    ev_head: usize,
    ev_len: usize,
    term: Box<[u8]>,
    term_len: usize,
    last_req: Option<(u16, u64)>,
    own_tick: u16,
    alter: AlterState,
    counters: DriverCounters,
    scratch: [u8; MAX_DATA],
}

impl std::fmt::Debug for HostLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HostLink")
            .field("ddcmp", &self.ddcmp)
            .field("alter", &self.alter)
            .finish_non_exhaustive()
    }
}

impl HostLink {
    pub fn new(profile: &AlterProfile) -> Self {
        let tick = ms_to_ns(profile.tick_ms);
        let margin = ms_to_ns(profile.deadline_margin_ms);
        let budget = tick
            .saturating_sub(margin)
            .saturating_sub(wire::exchange_ns(profile.baud));
        Self {
            // The host NAKs a gap at once: a request lost without trace would otherwise wait
            // for the controller's REP timer (3 s in the profile), far past the miss policy.
            ddcmp: Ddcmp::new(DdcmpConfig {
                nak_on_gap: true,
                ..DdcmpConfig::from_profile(profile)
            }),
            tx: TxBuf::with_capacity(8192),
            units: Units::from_profile(profile),
            timing_master: profile.timing_master,
            reply_budget_ns: budget,
            events: [Event::Idle; EVENTS],
            ev_head: 0,
            ev_len: 0,
            term: vec![0u8; TERM].into_boxed_slice(),
            term_len: 0,
            last_req: None,
            own_tick: 0,
            alter: AlterState::Off,
            counters: DriverCounters::default(),
            scratch: [0u8; MAX_DATA],
        }
    }

    /// Sends STRT: the link comes up when the controller answers.
    pub fn start(&mut self, now: u64) -> Result<(), LinkError> {
        self.ddcmp.start(now, &mut self.tx)
    }

    /// Bytes to write to the port; call [`HostLink::consume_tx`] with what was written.
    pub fn tx_pending(&self) -> &[u8] {
        self.tx.pending()
    }

    pub fn consume_tx(&mut self, n: usize) {
        self.tx.consume(n);
    }

    pub fn state(&self) -> DriverState {
        DriverState {
            link: self.ddcmp.state(),
            alter: self.alter,
        }
    }

    pub fn counters(&self) -> DriverCounters {
        let mut c = self.counters;
        let l = self.ddcmp.counters();
        c.link = l;
        c.naks_sent = l.naks_sent;
        c.naks_received = l.naks_received;
        c.crc_errors = l.crc_errors();
        c.resyncs = l.decoder.resyncs;
        c.link_restarts = l.link_restarts;
        c
    }

    /// The earliest time the link's timers need [`HostLink::poll_timers`].
    pub fn next_timer(&self) -> u64 {
        self.ddcmp.next_timer()
    }

    pub fn poll_timers(&mut self, now: u64) -> Result<(), LinkError> {
        self.ddcmp.poll_timers(now, &mut self.tx)
    }

    /// The next queued event, if any.
    pub fn poll_event(&mut self) -> Option<Event> {
        if self.ev_len == 0 {
            return None;
        }
        let e = self.events[self.ev_head];
        self.ev_head = (self.ev_head + 1) % EVENTS;
        self.ev_len -= 1;
        Some(e)
    }

    /// Copies received terminal text into `out`; returns the number of bytes copied.
    pub fn read_terminal(&mut self, out: &mut [u8]) -> usize {
        let n = self.term_len.min(out.len());
        out[..n].copy_from_slice(&self.term[..n]);
        self.term.copy_within(n..self.term_len, 0);
        self.term_len -= n;
        n
    }

    /// Handles bytes read from the port at `now`.
    pub fn on_bytes(&mut self, now: u64, bytes: &[u8]) -> Result<(), LinkError> {
        let Self {
            ddcmp,
            tx,
            events,
            ev_head,
            ev_len,
            term,
            term_len,
            last_req,
            alter,
            counters,
            ..
        } = self;
        let mut push = |e: Event, counters: &mut DriverCounters| {
            if *ev_len == EVENTS {
                counters.events_dropped += 1;
                return;
            }
            events[(*ev_head + *ev_len) % EVENTS] = e;
            *ev_len += 1;
        };
        ddcmp.receive(now, bytes, tx, |ev| match ev {
            LinkEvent::Up => push(Event::LinkUp, counters),
            LinkEvent::Restarted => {
                if *alter == AlterState::On {
                    *alter = AlterState::Ended {
                        code: alter::ERR_LINK_LOST,
                    };
                    counters.alter_ends += 1;
                }
                *last_req = None;
                push(Event::LinkRestarted, counters)
            }
            LinkEvent::Data(payload) => match alter::decode(payload) {
                Ok(AppMsg::Req(r)) => {
                    counters.requests += 1;
                    if r.status & STATUS_PREV_MISSED != 0 {
                        counters.missed_reported += 1;
                    }
                    if r.status & STATUS_CLIPPED != 0 {
                        counters.clipped_reported += 1;
                    }
                    if r.status & STATUS_ENDING != 0 {
                        *last_req = None;
                        if *alter != (AlterState::Ended { code: 0 }) {
                            counters.alter_ends += 1;
                        }
                        *alter = AlterState::Ended { code: 0 };
                        push(Event::AlterEnded { code: 0 }, counters);
                    } else {
                        *alter = AlterState::On;
                        *last_req = Some((r.tick, now));
                        push(
                            Event::Request {
                                tick: r.tick,
                                status: r.status,
                                misses: r.misses,
                                received_ns: now,
                            },
                            counters,
                        );
                    }
                }
                Ok(AppMsg::Err { code }) => {
                    *last_req = None;
                    counters.alter_ends += 1;
                    *alter = AlterState::Ended { code };
                    push(Event::AlterEnded { code }, counters);
                }
                Ok(AppMsg::Terminal(text)) => {
                    let n = text.len().min(TERM - *term_len);
                    term[*term_len..*term_len + n].copy_from_slice(&text[..n]);
                    *term_len += n;
                    counters.terminal_dropped += (text.len() - n) as u64;
                    push(Event::Terminal, counters);
                }
                Ok(AppMsg::Data(_) | AppMsg::Off) | Err(_) => counters.protocol_errors += 1,
            },
        })
    }

    /// Queues the reply (ALT_DATA) for `tick`. In host-timed mode `tick` is only echoed.
    pub fn reply(&mut self, now: u64, tick: u16, c: &Correction) -> Result<Quantised, LinkError> {
        let q = self.units.quantise(c)?;
        self.reply_quantised(now, tick, q)
    }

    /// Queues the reply for `tick` with counts the caller quantised itself.
    pub fn reply_counts(
        &mut self,
        now: u64,
        tick: u16,
        counts: &[i16; 6],
    ) -> Result<Quantised, LinkError> {
        self.reply_quantised(
            now,
            tick,
            Quantised {
                counts: *counts,
                saturated: false,
            },
        )
    }

    fn reply_quantised(
        &mut self,
        now: u64,
        tick: u16,
        q: Quantised,
    ) -> Result<Quantised, LinkError> {
        let msg = AltData {
            tick,
            counts: q.counts,
        }
        .encode();
        self.ddcmp.send_data(now, &msg, &mut self.tx)?;
        self.counters.replies += 1;
        if q.saturated {
            self.counters.saturated += 1;
        }
        if self.timing_master == TimingMaster::Controller {
            match self.last_req {
                Some((t, rx)) if t == tick && now.saturating_sub(rx) <= self.reply_budget_ns => {}
                _ => self.counters.late_replies += 1,
            }
        }
        self.own_tick = tick.wrapping_add(1);
        Ok(q)
    }

    /// The tick number to use in host-timed mode (one more than the last reply).
    pub fn next_own_tick(&self) -> u16 {
        self.own_tick
    }

    /// Queues ALT_OFF: asks the controller to end ALTER.
    pub fn end_alter(&mut self, now: u64) -> Result<(), LinkError> {
        self.ddcmp
            .send_data(now, &alter::encode_off(), &mut self.tx)
    }

    /// Queues terminal text (channel 0), at most 511 bytes per call.
    pub fn send_terminal(&mut self, now: u64, text: &[u8]) -> Result<(), LinkError> {
        let n = text.len().min(MAX_DATA - 1);
        self.scratch[0] = alter::CHANNEL_TERMINAL;
        self.scratch[1..1 + n].copy_from_slice(&text[..n]);
        self.ddcmp
            .send_data(now, &self.scratch[..1 + n], &mut self.tx)
    }
}
