//! The simulator's loop on a UDP socket: servo-udp-sim's generic [`servo_udp_sim::run`] (on
//! each deadline of its own timer, one EGM cycle apart: read what came in, end the cycle, send
//! the next `EgmRobot`, read replies until shortly before the next deadline) driving this
//! crate's [`Controller`] through [`SimController`]. Ending a cycle counts it on time or late,
//! checks the comm timeout, moves the set point and the arm. So a reply counts as on time
//! exactly when it was read before the next message left. When EGM stops, one last message
//! (mciState STOPPED) is sent and the loop ends.
//!
//! Real time: everything is allocated before the first cycle; the loop itself, and every
//! method of the [`SimController`] here, must never allocate, block or panic.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use servo_egm::WriteError;
use servo_rt::Wake;
use servo_udp_sim::{Ended, ReplyTiming, SimController};

pub use servo_udp_sim::{LATE_SEND_NS, POLL_MARGIN_NS, RunOptions};

use crate::controller::{Controller, Mode, ReplyOutcome, Reported, SimConfig, Stop};
use crate::motion::{CorrFrame, Frame};
use crate::summary::{End, LateCauses, SimSummary};

/// The loop's errors (writing `EgmRobot`, the socket, the timer).
pub type RunError = servo_udp_sim::RunError<WriteError>;

/// An arm model (the PUMA 560 of valii-sim, [`crate::puma`], or [`IdealArm`]): it follows the
/// set point and reports its pose.
pub trait ArmModel {
    /// A cycle ended at `now_ns`: the arm moved `dt_s` towards its set point, which is now
    /// `setpoint` (base frame, mm). Returns what the next `EgmRobot` reports.
    fn cycle(&mut self, setpoint: &Frame, dt_s: f64, now_ns: u64) -> Reported;
}

/// An arm whose actual pose is its set point at once, with no joints.
#[derive(Debug, Clone, Copy, Default)]
pub struct IdealArm;

impl ArmModel for IdealArm {
    fn cycle(&mut self, setpoint: &Frame, _dt_s: f64, _now_ns: u64) -> Reported {
        Reported {
            actual: *setpoint,
            joints: None,
        }
    }
}

/// The controller and its arm, as the generic loop drives them.
struct Egm<'a> {
    ctl: Controller,
    arm: &'a mut dyn ArmModel,
    cycle_s: f64,
    /// Late cycles whose own message left late.
    late_sent_late: u64,
}

impl Egm<'_> {
    fn move_arm(&mut self, dt_s: f64, now_ns: u64) {
        let r = self.arm.cycle(&self.ctl.setpoint(), dt_s, now_ns);
        self.ctl.set_reported(r);
    }
}

impl SimController for Egm<'_> {
    type Stop = Stop;
    type WriteError = WriteError;
    const MESSAGE: &'static str = "EgmRobot";

    fn start(&mut self, t0_ns: u64) {
        self.move_arm(0.0, t0_ns);
    }

    fn on_reply(&mut self, datagram: &[u8], now_ns: u64) -> ReplyTiming {
        match self.ctl.on_reply(datagram, now_ns) {
            ReplyOutcome::OnTime { latency_ns } => ReplyTiming::OnTime { latency_ns },
            ReplyOutcome::Late { latency_ns, .. } => ReplyTiming::Late { latency_ns },
            _ => ReplyTiming::Other,
        }
    }

    fn end_cycle(&mut self, wake: &Wake, sent_late: bool) -> Option<Stop> {
        let mut stopped = None;
        if let Some(o) = self.ctl.end_cycle(wake.scheduled_ns) {
            if !o.on_time && sent_late {
                self.late_sent_late += 1;
            }
            stopped = o.stopped;
        }
        self.move_arm(self.cycle_s, wake.scheduled_ns);
        stopped
    }

    fn begin_cycle(&mut self, wake: &Wake, out: &mut [u8]) -> Result<Option<usize>, WriteError> {
        self.ctl.begin_cycle(wake.scheduled_ns, out)
    }

    /// After EGM stopped: its last message. (At the other ends the message is written, so
    /// the last seqno counts it, and not sent.)
    fn last_message(
        &mut self,
        wake: &Wake,
        why: &Ended<Stop>,
        out: &mut [u8],
    ) -> Result<Option<usize>, WriteError> {
        let n = self.ctl.begin_cycle(wake.scheduled_ns, out)?;
        Ok(n.filter(|_| matches!(why, Ended::Protocol(_))))
    }

    fn sent(&mut self, sent_ns: u64, _wake: &Wake) {
        self.ctl.mark_sent(sent_ns);
    }
}

/// Runs the simulated controller until `--duration`, `stop`, or EGM's stop, the arm following
/// the set point.
pub fn run(
    cfg: SimConfig,
    opts: &RunOptions,
    stop: &AtomicBool,
    arm: &mut dyn ArmModel,
) -> Result<SimSummary, RunError> {
    let mut sim = Egm {
        ctl: Controller::new(cfg.clone()),
        arm,
        cycle_s: f64::from(cfg.cycle_ms) * 1e-3,
        late_sent_late: 0,
    };
    let first_seqno = sim.ctl.seqno();
    let period = Duration::from_millis(u64::from(cfg.cycle_ms));
    let stats = servo_udp_sim::run(&mut sim, period, opts, stop)?;
    let end = match stats.end {
        Ended::Protocol(Stop::CommTimeout {
            silent_ns,
            cycle,
            seqno,
        }) => End::CommTimeout {
            silent_s: silent_ns as f64 * 1e-9,
            cycle,
            seqno,
        },
        Ended::Protocol(Stop::Converged { cycle }) => End::Converged { cycle },
        Ended::Signal => End::Signal,
        Ended::Duration { seconds } => End::Duration { seconds },
    };
    let (lp, sent_late, late_sent_late) = (&sim, stats.sent_late, sim.late_sent_late);
    let c = lp.ctl.counters();
    let stopped = matches!(end, End::CommTimeout { .. });
    let message = stats.end.message(c.cycles, |_| match end {
        End::CommTimeout {
            silent_s,
            cycle,
            seqno,
        } => format!(
            "EGM stopped: no message from the sensor for {silent_s:.3} s, past EGMSetupUC's \\CommTimeout {:.3} s (cycle {cycle}, seqno {seqno}); the motion stopped, mciState STOPPED",
            cfg.comm_timeout_ns as f64 * 1e-9
        ),
        End::Converged { cycle } => format!(
            "EGMRunPose done: converged for \\CondTime {:.3} s (cycle {cycle})",
            cfg.cond_time_s.unwrap_or(0.0)
        ),
        End::Duration { .. } | End::Signal => String::new(),
    });
    let pose7 = |f: &Frame| {
        let [x, y, z] = f.pos();
        let [w, i, j, k] = f.quaternion();
        [x, y, z, w, i, j, k]
    };
    Ok(SimSummary {
        cycle_ms: cfg.cycle_ms,
        mode: match cfg.mode {
            Mode::Pose => "pose",
            Mode::PathCorr => "path-correction",
        }
        .into(),
        frame: match cfg.frame {
            CorrFrame::Base => "base",
            CorrFrame::Tool => "tool",
        }
        .into(),
        comm_timeout_s: cfg.comm_timeout_ns as f64 * 1e-9,
        lp_filter_hz: cfg.follow.lp_filter_hz,
        pos_corr_gain: cfg.follow.pos_corr_gain,
        cycles: c.cycles,
        on_time: c.on_time,
        late: c.late,
        no_reply: c.no_reply,
        late_replies: c.late_replies,
        unpaired: c.unpaired,
        duplicate: c.duplicate,
        wrong_kind: c.wrong_kind,
        no_target: c.no_target,
        invalid: c.invalid,
        unsolicited: c.unsolicited,
        limited_cycles: c.limited,
        converged_cycles: c.converged,
        max_consecutive_late: c.max_consecutive_late,
        late_causes: LateCauses {
            reply_after_window: c.late_replies,
            no_reply_in_window: c.no_reply,
            simulator_sent_late: late_sent_late,
        },
        sent_late,
        run: servo_udp_sim::RunEnd {
            stopped,
            end,
            message,
            timing: stats.timing,
        },
        first_seqno,
        last_seqno: lp.ctl.seqno().wrapping_sub(1),
        start_pose: pose7(&cfg.start),
        final_pose: pose7(&lp.ctl.actual()),
        final_setpoint: pose7(&lp.ctl.setpoint()),
    })
}
