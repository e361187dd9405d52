//! The simulator's loop on a UDP socket: servo-udp-sim's generic [`servo_udp_sim::run`] (on
//! each deadline of its own timer, one RSI cycle apart: read what came in, end the cycle on
//! time or late, send the next `<Rob>`, read replies until shortly before the next deadline)
//! driving this crate's [`Controller`] through [`SimController`]. So a reply counts as on time
//! exactly when it was read before the next message left. When RSI stops, nothing more is
//! sent.
//!
//! Real time: everything is allocated before the first cycle; the loop itself, and every
//! method of the [`SimController`] here, must never allocate, block or panic.

use std::sync::atomic::AtomicBool;

use servo_rsi::WriteError;
use servo_rt::{Wake, monotonic_ns};
use servo_udp_sim::{Ended, ReplyTiming, SimController};

pub use servo_udp_sim::{POLL_MARGIN_NS, RunOptions};

use crate::arm::{CorrFrame, CorrMode, Target};
use crate::controller::{Controller, Holdon, ReplyOutcome, Reported, SimConfig};
use crate::summary::{End, SimSummary};

/// One cycle as the loop saw it, given to the observer after the cycle ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleRecord {
    pub ipoc: u64,
    /// The cycle's deadline (CLOCK_MONOTONIC ns).
    pub deadline_ns: u64,
    /// When its `<Rob>` left.
    pub sent_ns: u64,
    /// When its on-time reply was read.
    pub reply_ns: Option<u64>,
    /// When the next cycle's send was decided (the end of this cycle's window).
    pub closed_ns: u64,
    pub on_time: bool,
}

/// The loop's errors (writing `<Rob>`, the socket, the timer).
pub type RunError = servo_udp_sim::RunError<WriteError>;

/// An arm model outside the controller (the PUMA 560 of valii-sim, [`crate::puma`]): it
/// follows the correction RSI lets through and reports its pose in `<Rob>`.
pub trait ArmModel {
    /// A cycle ended at `now_ns`: the arm moved `dt_s` towards its set point, which is now
    /// the start pose corrected by `total` (the correction in force after HOLDON and limits,
    /// as the ideal arm's [`crate::Arm::total`]). Returns what the next `<Rob>` reports.
    fn cycle(&mut self, total: &[f64; 6], dt_s: f64, now_ns: u64) -> Reported;
}

/// The controller, its arm and the observer, as the generic loop drives them.
struct Rsi<'a, 'b> {
    ctl: Controller,
    arm: Option<&'a mut dyn ArmModel>,
    on_cycle: &'b mut dyn FnMut(&CycleRecord),
    current: Option<CycleRecord>,
    reply_ns: Option<u64>,
    cycle_s: f64,
}

impl Rsi<'_, '_> {
    fn move_arm(&mut self, dt_s: f64, now_ns: u64) {
        if let Some(a) = self.arm.as_deref_mut() {
            let r = a.cycle(&self.ctl.arm().total(), dt_s, now_ns);
            self.ctl.set_reported(r);
        }
    }
}

impl SimController for Rsi<'_, '_> {
    type Stop = End;
    type WriteError = WriteError;
    const MESSAGE: &'static str = "<Rob>";

    fn start(&mut self, t0_ns: u64) {
        self.move_arm(0.0, t0_ns);
    }

    fn on_reply(&mut self, datagram: &[u8], now_ns: u64) -> ReplyTiming {
        match self.ctl.on_reply(datagram, now_ns) {
            ReplyOutcome::OnTime { latency_ns } => {
                self.reply_ns = Some(now_ns);
                ReplyTiming::OnTime { latency_ns }
            }
            ReplyOutcome::WrongIpoc {
                latency_ns: Some(latency_ns),
                ..
            } => ReplyTiming::Late { latency_ns },
            _ => ReplyTiming::Other,
        }
    }

    fn end_cycle(&mut self, wake: &Wake, _sent_late: bool) -> Option<End> {
        let mut rec = self.current.take()?;
        let outcome = self.ctl.end_cycle();
        rec.closed_ns = monotonic_ns();
        self.move_arm(self.cycle_s, wake.scheduled_ns);
        rec.reply_ns = self.reply_ns.take();
        let o = outcome?;
        rec.on_time = o.on_time;
        (self.on_cycle)(&rec);
        o.stopped.map(|s| End::Timeout {
            consecutive_late: s.consecutive_late,
            timeout: s.timeout,
            ipoc: s.ipoc,
            cycle: s.cycle,
        })
    }

    fn begin_cycle(&mut self, _wake: &Wake, out: &mut [u8]) -> Result<Option<usize>, WriteError> {
        self.ctl.begin_cycle(out)
    }

    fn sent(&mut self, sent_ns: u64, wake: &Wake) {
        self.ctl.mark_sent(sent_ns);
        self.current = Some(CycleRecord {
            ipoc: self.ctl.ipoc(),
            deadline_ns: wake.scheduled_ns,
            sent_ns,
            reply_ns: None,
            closed_ns: 0,
            on_time: false,
        });
    }
}

/// Runs the simulated controller until `--duration`, `stop`, or RSI's stop. `on_cycle` sees
/// every cycle as it ends.
pub fn run(
    cfg: SimConfig,
    opts: &RunOptions,
    stop: &AtomicBool,
    on_cycle: &mut dyn FnMut(&CycleRecord),
) -> Result<SimSummary, RunError> {
    run_with_arm(cfg, opts, stop, on_cycle, None)
}

/// [`run`] with an outside arm model moved by the corrections and reporting its pose.
pub fn run_with_arm(
    cfg: SimConfig,
    opts: &RunOptions,
    stop: &AtomicBool,
    on_cycle: &mut dyn FnMut(&CycleRecord),
    arm: Option<&mut dyn ArmModel>,
) -> Result<SimSummary, RunError> {
    let start_pose = match cfg.target {
        Target::Cartesian { start, .. } => start,
        Target::Joints { .. } => servo_rsi::Pose::default(),
    };
    let mut sim = Rsi {
        ctl: Controller::new(cfg.clone()),
        arm,
        on_cycle,
        current: None,
        reply_ns: None,
        cycle_s: cfg.cycle.ms() as f64 * 1e-3,
    };
    let first_ipoc = sim.ctl.ipoc();
    let stats = servo_udp_sim::run(&mut sim, cfg.cycle.period(), opts, stop)?;
    let end = match stats.end {
        Ended::Protocol(e) => e,
        Ended::Signal => End::Signal,
        Ended::Duration { seconds } => End::Duration { seconds },
    };
    let lp = sim;
    let c = lp.ctl.counters();
    let stopped = matches!(end, End::Timeout { .. });
    let message = stats.end.message(c.cycles, |e| match *e {
        End::Timeout {
            consecutive_late,
            timeout,
            ipoc,
            cycle,
        } => format!(
            "RSI stopped: {consecutive_late} late replies in a row reached the ETHERNET \
             object's Timeout {timeout} (cycle {cycle}, last IPOC {ipoc}); no more messages sent"
        ),
        _ => String::new(),
    });
    let arm = lp.ctl.arm();
    Ok(SimSummary {
        cycle_ms: cfg.cycle.ms(),
        timeout: cfg.timeout,
        holdon: match cfg.holdon {
            Holdon::Zero => 0,
            Holdon::Last => 1,
        },
        mode: match cfg.mode {
            CorrMode::Absolute => "absolute",
            CorrMode::Relative => "relative",
        }
        .into(),
        frame: match cfg.target {
            Target::Cartesian {
                frame: CorrFrame::Base,
                ..
            } => "base",
            Target::Cartesian {
                frame: CorrFrame::Tool,
                ..
            } => "tool",
            Target::Joints { .. } => "joints",
        }
        .into(),
        cycles: c.cycles,
        on_time: c.on_time,
        late: c.late,
        no_reply: c.no_reply,
        wrong_ipoc: c.wrong_ipoc,
        duplicate: c.duplicate,
        invalid: c.invalid,
        unsolicited: c.unsolicited,
        limited_cycles: c.limited,
        max_consecutive_late: c.max_consecutive_late,
        run: servo_udp_sim::RunEnd {
            stopped,
            end,
            message,
            timing: stats.timing,
        },
        first_ipoc,
        last_ipoc: lp.ctl.ipoc().saturating_sub(cfg.ipoc_step),
        start_pose: start_pose.to_array(),
        final_pose: arm.pose().to_array(),
        final_joints: arm.joints().map(|j| j.0),
        final_correction: arm.total(),
    })
}
