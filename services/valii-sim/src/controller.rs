//! The simulated VAL II controller: the controller's end of the DDCMP link, the ALTER state
//! machine (timing master, deadline, miss policy, limits, ALT_ERR), the terminal channel
//! (`WHERE`, `STATUS`, `ALTER`, `ALTOFF`, `HELP`) and the arm, driven by a clock the caller
//! passes in (CLOCK_MONOTONIC ns in the binary, any counter in tests).
//!
//! Protocol: see docs/ALTER.md. At tick k (time t_k) the controller first judges the reply to
//! request k-1: it must have arrived completely by t_k - margin (arrival as the wire model
//! computes it); then it advances the path, then it sends ALT_REQ k. Late replies are
//! discarded and counted, never applied to a later tick.
//!
//! [`Valii`] only orchestrates; each job has a room of its own: ALTER's state and judgement
//! (`alter_state`), the counters and the watch of the host's limits (`counters`), the fault
//! schedule (`fault_schedule`; message and byte faults are in [`crate::wire`]; each is
//! counted, [`FaultCounters`]), the terminal channel (`terminal`), the tick records
//! (`records`) and the input-to-motion delay (`delay_line`). A tick is named steps: integrate
//! the arm, apply the delayed corrections due, judge the previous reply, advance the path,
//! count the faults under way down, then (ALTER on) start the faults due and stall, restart
//! or send the next request.
//!
//! Runs in the simulator's tick: no allocation after [`Valii::new`], no blocking, no panic.

use nalgebra::Vector3;
use servo_arm::{AlterLimits, Arm, Refusal};
use servo_config::link::{AlterFrame, AlterProfile, AlterStart, MissPolicy, TimingMaster};
use servo_config::{safety::SafetySection, simulator::SimulatorSection};
use servo_kinematics::IkError;
use servo_link::alter::{self, AltData, AppMsg};
use servo_link::{Ddcmp, DdcmpConfig, LinkEvent, LinkState, Units};
use servo_report::{Outcome, SimTick};

use crate::alter_state::{AlterState, Arrival, Judgement};
use crate::counters::LimitWatch;
use crate::delay_line::DelayLine;
use crate::fault_schedule::{AtTick, FaultSchedule};
use crate::records::{self, TickRecords, Totals};
use crate::terminal::{Effect, Facts, Terminal};
use crate::wire::{TxFaults, WireTx};

pub use crate::alter_state::AlterPhase;
pub use crate::counters::SimCounters;
pub use crate::fault_schedule::FaultCounters;

/// Simulator settings the core needs (from the profile and the simulator section).
#[derive(Debug, Clone)]
pub struct SimSettings {
    pub profile: AlterProfile,
    pub sim: SimulatorSection,
    /// The host's own limits (`safety`): the simulator only watches them, counting the ticks
    /// its true arm spends past them, so that a run can show the host kept to them.
    pub watched: SafetySection,
    /// Seed of the fault generator.
    pub seed: u64,
}

#[derive(Debug, Clone, Copy)]
enum Incoming {
    Up,
    Restarted,
    Data(AltData),
    Off,
    BadAlter,
    Terminal,
}

/// Link events one byte from the host can bring (more are dropped).
const MAX_IN: usize = 16;

/// The simulated controller.
pub struct Valii {
    profile: AlterProfile,
    units: Units,
    limits: AlterLimits,
    model_wire_time: bool,
    arm_step_ms: f64,
    byte_ns: u64,
    ddcmp: Ddcmp,
    tx: WireTx,
    /// When the last byte from the host arrived (wire model).
    rx_free: u64,
    /// Wall time of the read being fed ([`Valii::on_bytes`]).
    read_now: u64,
    incoming: [Option<Incoming>; MAX_IN],
    arm: Arm,
    /// The host's own limits, watched ([`SimSettings::watched`]).
    watch: LimitWatch,
    alter: AlterState,
    faults: FaultSchedule,
    terminal: Terminal,
    records: TickRecords,
    delay: DelayLine,
    counters: SimCounters,
}

impl std::fmt::Debug for Valii {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Valii")
            .field("phase", &self.alter.phase)
            .field("link", &self.ddcmp.state())
            .finish_non_exhaustive()
    }
}

fn ns(ms: f64) -> u64 {
    if ms.is_finite() && ms > 0.0 {
        (ms * 1e6) as u64
    } else {
        0
    }
}

impl Valii {
    pub fn new(s: &SimSettings) -> Result<Self, IkError> {
        let p = &s.profile;
        let f = &s.sim.faults;
        let mut arm = Arm::new(s.sim.start_joints_deg, s.sim.move_m, s.sim.move_duration_s)?;
        arm.set_drift(s.sim.drift_mm_per_s.map(|v| v * 1e-3));
        Ok(Self {
            units: Units::from_profile(p),
            limits: AlterLimits {
                max_step_m: p.max_step_mm * 1e-3,
                max_step_rad: p.max_step_deg.to_radians(),
                max_total_m: p.max_total_mm * 1e-3,
                max_total_rad: p.max_total_deg.to_radians(),
            },
            model_wire_time: s.sim.model_wire_time,
            arm_step_ms: s.sim.arm_step_ms,
            byte_ns: servo_link::wire::byte_time_ns(p.baud, 1),
            ddcmp: Ddcmp::new(DdcmpConfig::from_profile(p)),
            tx: WireTx::new(
                p.baud,
                s.sim.model_wire_time,
                TxFaults {
                    corrupt_p: f.corrupt_byte_probability,
                    drop_p: f.drop_byte_probability,
                    delay_ns: ns(f.delay_ms),
                    truncate_p: f.truncate_message_probability,
                    duplicate_p: f.duplicate_message_probability,
                    reorder_p: f.reorder_message_probability,
                },
                s.seed,
            ),
            rx_free: 0,
            read_now: 0,
            incoming: [None; MAX_IN],
            arm,
            watch: LimitWatch::new(&s.watched),
            alter: AlterState::new(ns(p.tick_ms), ns(p.deadline_margin_ms)),
            faults: FaultSchedule::new(f),
            terminal: Terminal::new(),
            records: TickRecords::new(),
            delay: DelayLine::new(ns(s.sim.alter_delay_ms)),
            counters: SimCounters::default(),
            profile: p.clone(),
        })
    }

    /// Starts the link (STRT) at `now`.
    pub fn start(&mut self, now: u64) {
        let _ = self.ddcmp.start(now, &mut self.tx);
    }

    pub fn phase(&self) -> AlterPhase {
        self.alter.phase
    }
    pub fn link_state(&self) -> LinkState {
        self.ddcmp.state()
    }
    pub fn counters(&self) -> SimCounters {
        self.counters
    }
    pub fn link_counters(&self) -> servo_link::LinkCounters {
        self.ddcmp.counters()
    }
    /// Faults injected so far.
    pub fn fault_counters(&self) -> FaultCounters {
        self.faults.counters(&self.tx)
    }
    /// False while an injected fault has taken the port away: the binary closes its line then,
    /// and opens a new one (and calls [`Valii::reconnect`]) when this is true again.
    pub fn port_present(&self) -> bool {
        !self.faults.port_gone()
    }
    /// Damages the next data message from the host on arrival, so the link NAKs it (what
    /// `simulator.faults.nak_at_ticks` does at its ticks).
    pub fn force_nak(&mut self) {
        self.faults.force_nak();
    }
    /// The port is back (a new line): forget what was in flight and restart the link (STRT).
    pub fn reconnect(&mut self, now: u64) {
        self.faults.reconnected(&mut self.tx);
        self.restart_link(now);
    }
    pub fn arm(&self) -> &Arm {
        &self.arm
    }
    /// A joint calibration fault from now on: the arm's servos aim `offset_rad` away from the
    /// controller's joint set point ([`Arm::set_joint_offset`]); what the arm then does (its
    /// pose, WHERE, the counts of ticks past the host's limits) follows from the joints it
    /// integrates.
    pub fn set_joint_offset(&mut self, offset_rad: [f64; 6]) {
        self.arm.set_joint_offset(offset_rad);
    }
    pub fn tick_number(&self) -> u16 {
        self.alter.tick_no
    }
    pub fn consecutive_misses(&self) -> u16 {
        self.alter.misses
    }
    pub fn wire(&self) -> &WireTx {
        &self.tx
    }
    /// Tick records lost because the binary did not take them in time.
    pub fn records_dropped(&self) -> u64 {
        self.records.dropped()
    }

    /// The loop woke at wall time `now` for the tick it is about to run ([`Valii::tick`] takes
    /// the scheduled time): the wake-up lateness goes into the tick's record.
    pub fn woke(&mut self, now: u64) {
        self.records.woke(now);
    }

    /// Everything taken with [`Valii::take_output`] has been written to the port at `now`: the
    /// open request has left if the wire model had delivered it.
    pub fn output_written(&mut self, now: u64) {
        self.records.written(now);
    }

    /// The oldest finished tick record not yet taken.
    pub fn take_tick_record(&mut self) -> Option<SimTick> {
        self.records.take()
    }

    /// Closes the records still open (the end of the run): the last judged tick, and an
    /// outstanding request as [`Outcome::Ended`].
    pub fn finish_records(&mut self) {
        let now = self.totals();
        self.records.finish(now);
    }

    /// Fault and link-event totals so far (what a record's span counts).
    fn totals(&self) -> Totals {
        Totals::new(self.fault_counters().total(), &self.ddcmp.counters())
    }

    /// Judges the open record, if any.
    fn close_record(&mut self, outcome: Outcome) {
        if self.records.is_open() {
            let now = self.totals();
            self.records.close(outcome, now);
        }
    }

    /// Bytes the wire has delivered by `now`, to be written to the port.
    pub fn take_output(&mut self, now: u64, out: &mut [u8]) -> usize {
        self.tx.take_ready(now, out)
    }

    /// The earliest time something is due other than the next tick.
    pub fn next_wakeup(&self) -> u64 {
        self.tx
            .next_ready()
            .unwrap_or(u64::MAX)
            .min(self.ddcmp.next_timer())
            .min(self.terminal.due().unwrap_or(u64::MAX))
    }

    /// Runs the terminal commands whose bytes are in by `now`.
    fn run_due_commands(&mut self, now: u64) {
        if let Some(due) = self.terminal.take_due(now) {
            self.run_commands(due);
        }
    }

    /// Link timers, and terminal output when the line has room.
    pub fn service(&mut self, now: u64) {
        self.run_due_commands(now);
        let _ = self.ddcmp.poll_timers(now, &mut self.tx);
        if self.ddcmp.is_running()
            && let Some(code) = self.alter.pending_err.take()
        {
            self.send_err(now, code);
        }
        self.flush_terminal(now);
    }

    /// Sends queued terminal text in the line's idle time: while ALTER is on, only as much as
    /// is on the wire before the next tick's request (terminal output never delays ALTER).
    fn flush_terminal(&mut self, now: u64) {
        let a = &self.alter;
        let gap_end = ((a.is_on() || a.start_pending) && self.model_wire_time)
            .then(|| a.last_tick.map_or(now, |t| t + a.tick_ns()));
        self.terminal
            .flush(now, gap_end, self.byte_ns, &mut self.ddcmp, &mut self.tx);
    }

    /// Terminal text queued and not yet sent.
    pub fn terminal_backlog(&self) -> usize {
        self.terminal.backlog()
    }

    /// Bytes read from the port at `now`. With the wire model each byte arrives one byte time
    /// after the previous one (at the earliest when it was read).
    pub fn on_bytes(&mut self, now: u64, bytes: &[u8]) {
        if self.faults.port_gone() {
            return;
        }
        self.read_now = now;
        for &b in bytes {
            let b = self.faults.arriving(b);
            let arrival = if self.model_wire_time {
                now.max(self.rx_free) + self.byte_ns
            } else {
                now
            };
            self.rx_free = arrival;
            self.feed(arrival, std::slice::from_ref(&b));
        }
    }

    fn feed(&mut self, t: u64, bytes: &[u8]) {
        let Self {
            ddcmp,
            tx,
            incoming,
            terminal,
            counters,
            ..
        } = self;
        let mut k = 0;
        let mut push = |i: Incoming| {
            if k < MAX_IN {
                incoming[k] = Some(i);
                k += 1;
            }
        };
        let _ = ddcmp.receive(t, bytes, tx, |ev| match ev {
            LinkEvent::Up => push(Incoming::Up),
            LinkEvent::Restarted => push(Incoming::Restarted),
            LinkEvent::Data(p) => match alter::decode(p) {
                Ok(AppMsg::Data(d)) => push(Incoming::Data(d)),
                Ok(AppMsg::Off) => push(Incoming::Off),
                Ok(AppMsg::Terminal(text)) => {
                    terminal.push_text(text);
                    push(Incoming::Terminal)
                }
                Ok(AppMsg::Req(_) | AppMsg::Err { .. }) | Err(_) => {
                    counters.protocol_errors += 1;
                    push(Incoming::BadAlter)
                }
            },
        });
        for i in 0..k {
            if let Some(ev) = self.incoming[i].take() {
                self.handle(t, ev);
            }
        }
    }

    fn handle(&mut self, t: u64, ev: Incoming) {
        match ev {
            Incoming::Up => {
                if let Some(code) = self.alter.pending_err.take() {
                    self.send_err(t, code);
                }
                if self.profile.start == AlterStart::LinkUp && !self.alter.is_on() {
                    self.alter.start_pending = true;
                }
            }
            Incoming::Restarted => self.link_lost(),
            Incoming::Data(d) => self.on_alt_data(t, d),
            Incoming::Off => {
                if self.alter.is_on() {
                    self.end_clean(t);
                }
            }
            Incoming::BadAlter => {
                if self.alter.is_on() {
                    self.end_error(t, alter::ERR_PROTOCOL);
                }
            }
            Incoming::Terminal => {
                if self.terminal.arrived(t, self.read_now) {
                    self.run_commands(t);
                }
            }
        }
    }

    fn on_alt_data(&mut self, t: u64, d: AltData) {
        if !self.alter.is_on() {
            self.counters.after_end += 1;
            return;
        }
        if self.profile.timing_master == TimingMaster::Host {
            self.alter.host_correction(t, d.counts);
            return;
        }
        self.records.reply_seen(d.tick, self.read_now, t);
        match self.alter.reply(t, d.tick, d.counts) {
            Arrival::OnTime => {}
            Arrival::Duplicate => self.counters.duplicates += 1,
            Arrival::Late => self.counters.late += 1,
        }
    }

    /// Sends one application message; false if the link refused it (down, or the window full).
    fn send_app(&mut self, t: u64, data: &[u8]) -> bool {
        self.ddcmp.send_data(t, data, &mut self.tx).is_ok()
    }

    /// Sends ALT_ERR, or keeps it until it can go: the link is down (sent when it is up again)
    /// or the retransmission window is full (sent as soon as an acknowledgement makes room,
    /// from [`Valii::service`]). The host must hear how ALTER ended.
    fn send_err(&mut self, t: u64, code: u16) {
        if self.ddcmp.is_running() && self.send_app(t, &alter::encode_err(code)) {
            self.counters.alt_err_sent += 1;
        } else {
            self.alter.pending_err = Some(code);
        }
    }

    fn mode(&self) -> u8 {
        let mut m = 0;
        if self.profile.cumulative {
            m |= alter::MODE_CUMULATIVE;
        }
        if self.profile.frame == AlterFrame::World {
            m |= alter::MODE_WORLD;
        }
        m
    }

    fn begin(&mut self) {
        self.alter.begin();
        self.counters.alter_starts += 1;
        self.arm.set_path_running(true);
    }

    fn finish(&mut self, code: u16) {
        self.close_record(Outcome::Ended);
        self.alter.finish(code);
        self.counters.alter_ends += 1;
        // Corrections still in the delay line never reach the arm.
        self.delay.clear();
        self.arm.freeze();
    }

    /// Ends ALTER cleanly: a last request with the ending bit, no reply expected.
    pub fn end_clean(&mut self, t: u64) {
        if !self.alter.is_on() {
            return;
        }
        let req = self.alter.ending_request(self.mode());
        if self.ddcmp.is_running() {
            let _ = self.send_app(t, &req.encode());
        }
        self.finish(0);
    }

    fn end_error(&mut self, t: u64, code: u16) {
        self.finish(code);
        self.send_err(t, code);
    }

    fn link_lost(&mut self) {
        if self.alter.is_on() {
            self.finish(alter::ERR_LINK_LOST);
            self.alter.pending_err = Some(alter::ERR_LINK_LOST);
        }
    }

    /// Restarts the link from this end (a STRT in the middle of ALTER).
    pub fn restart_link(&mut self, now: u64) {
        self.link_lost();
        let _ = self.ddcmp.start(now, &mut self.tx);
    }

    /// A correction that arrived in time for the tick at `t`: applied now, or after the
    /// input-to-motion delay.
    fn deliver(&mut self, t: u64, counts: &[i16; 6]) {
        if self.delay.is_direct() {
            self.apply_counts(t, counts);
            return;
        }
        // Full, the oldest is applied at once.
        if let Some(oldest) = self.delay.make_room() {
            self.apply_counts(t, &oldest);
        }
        self.delay.push(t, counts);
    }

    /// Applies the delayed corrections due by `t`.
    fn apply_due(&mut self, t: u64) {
        while self.alter.is_on() {
            let Some(counts) = self.delay.pop_due(t) else {
                break;
            };
            self.apply_counts(t, &counts);
        }
    }

    fn apply_counts(&mut self, t: u64, counts: &[i16; 6]) {
        let v = self.units.to_mm_deg(counts);
        let dp = Vector3::new(v[0], v[1], v[2]) * 1e-3;
        let dr = Vector3::new(v[3].to_radians(), v[4].to_radians(), v[5].to_radians());
        match self.arm.apply(
            dp,
            dr,
            self.profile.cumulative,
            self.profile.frame,
            &self.limits,
        ) {
            Ok(clipped) => {
                self.counters.applied += 1;
                if clipped {
                    self.counters.clipped += 1;
                    self.alter.clipped();
                }
            }
            Err(r) => {
                if matches!(r, Refusal::Kinematics(IkError::JointLimit { .. })) {
                    self.counters.joint_limit_violations += 1;
                }
                self.end_error(t, alter::ERR_LIMIT)
            }
        }
    }

    fn miss(&mut self, t: u64) {
        if self.profile.miss_policy == MissPolicy::Zero && !self.profile.cumulative {
            // Back to the nominal path: a zero correction replaces the last one.
            let _ = self.arm.apply(
                Vector3::zeros(),
                Vector3::zeros(),
                false,
                self.profile.frame,
                &self.limits,
            );
        }
        self.counters.missed += 1;
        if self.alter.missed(self.profile.max_consecutive_misses) {
            self.end_error(t, alter::ERR_DEADLINE);
        }
    }

    /// One trajectory cycle starting at `t` (the scheduled tick time).
    pub fn tick(&mut self, t: u64) {
        // A command complete before this cycle began reports the arm as it was before it.
        self.run_due_commands(t);
        self.counters.ticks += 1;
        let dt_s = self.integrate_arm(t);
        if self.alter.is_on() {
            self.watch.count(&self.arm, &mut self.counters);
            self.apply_due(t);
        }
        self.judge_reply(t);
        self.alter.judged();
        self.advance_path(t, dt_s);
        self.alter.last_tick = Some(t);
        // Silent line and missing port count down on every tick, ALTER on or not.
        self.faults.count_down(&mut self.tx);
        if !self.alter.is_on() {
            return;
        }
        match self.faults.alter_tick(&mut self.tx) {
            (_, AtTick::Restart) => self.restart_link(t),
            (index, AtTick::Stalled) => self.stalled(t, index),
            (index, AtTick::Run) => self.send_request(t, index),
        }
    }

    /// The arm's servos run from the last tick to `t`; the time step, s.
    fn integrate_arm(&mut self, t: u64) -> f64 {
        let dt_s = match self.alter.last_tick {
            Some(prev) => (t.saturating_sub(prev)) as f64 * 1e-9,
            None => self.alter.tick_ns() as f64 * 1e-9,
        };
        self.arm.integrate(dt_s, self.arm_step_ms * 1e-3);
        self.counters.note_theta5(&self.arm);
        dt_s
    }

    /// Judges the previous request's reply (host-timed: the host's latest correction), unless
    /// a stall is under way.
    fn judge_reply(&mut self, t: u64) {
        if !self.alter.is_on() || self.faults.stalled() {
            return;
        }
        let deadline = self.alter.judged_by(t);
        match self.alter.judge(self.profile.timing_master, deadline) {
            Judgement::Nothing => {}
            Judgement::Applied(counts) => {
                self.close_record(Outcome::Applied);
                self.deliver(t, &counts);
            }
            Judgement::Missed => {
                self.close_record(Outcome::Missed);
                self.miss(t);
            }
            Judgement::HostApplied(counts) => self.deliver(t, &counts),
            Judgement::HostMissed => self.miss(t),
        }
    }

    /// The nominal path advances by `dt_s` (past the arm's reach, ALTER ends); a pending
    /// start begins ALTER once the link runs.
    fn advance_path(&mut self, t: u64, dt_s: f64) {
        if self.alter.is_on() && self.arm.advance_path(dt_s, self.profile.frame).is_err() {
            self.end_error(t, alter::ERR_LIMIT);
        }
        if self.alter.start_pending && self.ddcmp.is_running() && !self.alter.is_on() {
            self.begin();
        }
    }

    /// A stalled ALTER tick (`index`): no request; its record is finished at once.
    fn stalled(&mut self, t: u64, index: u32) {
        self.counters.stalled_ticks += 1;
        let mut r = records::begun(
            index,
            t,
            self.records.wall_now(),
            self.alter.deadline_after(t),
        );
        r.outcome = Outcome::Stalled;
        r.faults = 1;
        let now = self.totals();
        self.records.stalled(r, now);
    }

    /// Controller-timed: ALT_REQ for the next tick, and its record opened.
    fn send_request(&mut self, t: u64, index: u32) {
        if self.profile.timing_master != TimingMaster::Controller || !self.ddcmp.is_running() {
            return;
        }
        let req = self.alter.next_request(self.mode(), self.arm.moving());
        // Refused when the window is full of messages the host has not acknowledged (or the
        // link is down): the request never leaves, and the record says so (no due time).
        let sent = self.ddcmp.send_data(t, &req.encode(), &mut self.tx).is_ok();
        self.counters.requests += 1;
        let mut r = records::begun(
            index,
            t,
            self.records.wall_now(),
            self.alter.deadline_after(t),
        );
        r.wire_tick = Some(req.tick);
        r.request_due_ns = sent.then(|| self.tx.free_at().max(t));
        self.records.open(r);
    }

    fn run_commands(&mut self, t: u64) {
        while let Some(line) = self.terminal.next_line() {
            let text = line.text();
            if text.is_empty() {
                continue;
            }
            self.counters.terminal_commands += 1;
            self.command(t, text);
        }
    }

    /// Runs one command at `t`: its reply formatted, what it asks done, then the reply queued.
    fn command(&mut self, t: u64, text: &str) {
        let c = self.counters;
        let link = self.ddcmp.counters();
        let facts = Facts {
            arm: &self.arm,
            phase: self.alter.phase,
            tick_no: self.alter.tick_no,
            requests: c.requests,
            applied: c.applied,
            missed: c.missed,
            late: c.late,
            clipped: c.clipped,
            consecutive: self.alter.misses,
            link_restarts: link.link_restarts,
            crc_errors: link.crc_errors(),
        };
        match self.terminal.command(text, &facts) {
            Effect::None => {}
            Effect::Start => self.alter.start_pending = true,
            Effect::Stop => self.end_clean(t),
        }
        self.terminal.queue_reply();
        self.flush_terminal(t);
    }
}
