//! The simulated EGM controller, sans I/O: one cycle is [`Controller::begin_cycle`] (write the
//! `EgmRobot` message), [`Controller::mark_sent`], any number of [`Controller::on_reply`] as
//! datagrams come in, then [`Controller::end_cycle`] at the next cycle's send, which decides on
//! time or late, applies the comm timeout, and moves the set point ([`crate::motion`]).
//!
//! What is modelled, after `EGMSetupUC`, `EGMActPose` and `EGMRunPose` (or, for path
//! correction, `EGMActMove` and `EGMMoveL`):
//! - every cycle an `EgmRobot`: header seqno (one more each message) and tm (ms), feedBack (the
//!   arm's actual pose in base coordinates, and its joints), planned (the set point, likewise),
//!   MOTORS_ON, mciState RUNNING (STOPPED once EGM stopped), mciConvergenceMet, and
//!   RAPID_RUNNING (RAPID_STOPPED after a comm timeout: `ERR_UDPUC_COMM` unhandled);
//! - EGM has no echo: the newest readable `EgmSensor` is the target, whenever it came. Our
//!   host's replies name the request they answer (its seqno), so a reply is on time when it
//!   answers this cycle's message and came before the next one was sent, and late otherwise;
//!   replies whose seqno names no recent message (another sensor's own counter) are
//!   "unpaired" and still used;
//! - until `\CommTimeout` passes without a readable message, the robot keeps the last target;
//!   when it passes, EGM stops: the set point stays where it is (the motion stops), one last
//!   message says mciState STOPPED and RAPID_STOPPED, and nothing more is sent;
//! - with `\CondTime`, EGMRunPose ends once the pose has stayed converged that long;
//! - path correction (`EgmSensorPathCorr`, a cycle of about 48 ms): the nominal path is a
//!   straight move from the start pose; the correction (mm, in the start pose's tool frame as
//!   the sensor frame) offsets it, through the same filter and limits. A message of the
//!   other mode's kind is counted and not used.

use servo_egm::{
    CartesianPose, Header, Inbound, Joints, MciState, MessageType, Motion, MotorState, ParseError,
    RapidExecState, RobotMsg, RobotWriter, WriteError, parse_inbound,
};

use crate::motion::{CorrFrame, Follow, Frame, converged};

/// Position guidance (EGMRunPose) or path correction (EGMMoveL).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Pose,
    PathCorr,
}

/// The nominal path of path correction: a straight move of `move_mm` over `seconds`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathMove {
    pub move_mm: [f64; 3],
    pub seconds: f64,
}

/// The simulated controller's setup.
#[derive(Debug, Clone)]
pub struct SimConfig {
    pub cycle_ms: u32,
    pub mode: Mode,
    pub frame: CorrFrame,
    pub start: Frame,
    /// `EGMSetupUC \CommTimeout`.
    pub comm_timeout_ns: u64,
    pub follow: Follow,
    /// The convergence range (`egm_minmax` of EGMActPose): mm per axis, degrees.
    pub convergence_mm: f64,
    pub convergence_deg: f64,
    /// `EGMRunPose \CondTime`: end once converged this long (`None`: run on).
    pub cond_time_s: Option<f64>,
    pub seqno_start: u32,
    pub path: PathMove,
}

/// How one datagram from the host was taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplyOutcome {
    /// This cycle's reply, `latency_ns` after its message was sent.
    OnTime { latency_ns: u64 },
    /// A reply to an earlier message of the last few; used if it is the newest target.
    Late { seqno: u32, latency_ns: u64 },
    /// A readable message naming no recent message; used.
    Unpaired,
    /// A second reply to this cycle's message (used: it is the newest).
    Duplicate,
    /// A message of the other mode's kind (`EgmSensorPathCorr` in position guidance, or the
    /// reverse): not used.
    WrongKind,
    /// A pose target whose quaternion is zero, or without a pose: not used.
    NoTarget,
    /// Not a readable sensor message.
    Invalid(ParseError),
    /// Nothing is waiting (before the first send, or after EGM stopped).
    Unsolicited,
}

/// Why EGM stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// No readable message for `\CommTimeout`.
    CommTimeout {
        silent_ns: u64,
        cycle: u64,
        seqno: u32,
    },
    /// Converged for `\CondTime`: EGMRunPose is done.
    Converged { cycle: u64 },
}

/// One cycle's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutcome {
    pub seqno: u32,
    pub on_time: bool,
    /// The speed limit cut the set point's step.
    pub limited: bool,
    pub converged: bool,
    pub stopped: Option<Stop>,
}

/// The controller's counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimCounters {
    /// Cycles ended (each sent one `EgmRobot`).
    pub cycles: u64,
    pub on_time: u64,
    /// Cycles without their reply in time.
    pub late: u64,
    /// Late cycles with no readable message at all in their window.
    pub no_reply: u64,
    /// Replies that came after their cycle's window.
    pub late_replies: u64,
    pub unpaired: u64,
    pub duplicate: u64,
    pub wrong_kind: u64,
    pub no_target: u64,
    pub invalid: u64,
    pub unsolicited: u64,
    /// Cycles whose set point the speed limit cut.
    pub limited: u64,
    /// Cycles that ended with the pose converged on the target.
    pub converged: u64,
    pub max_consecutive_late: u64,
    pub consecutive_late: u64,
}

const RECENT: usize = 16;

#[derive(Debug, Clone, Copy)]
struct Waiting {
    seqno: u32,
    sent_ns: u64,
    answered: bool,
    any: bool,
}

/// What an outside arm model reports: the actual pose (base frame) and joints, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reported {
    pub actual: Frame,
    pub joints: Option<[f64; 6]>,
}

/// The simulated controller.
#[derive(Debug)]
pub struct Controller {
    cfg: SimConfig,
    writer: RobotWriter,
    seqno: u32,
    waiting: Option<Waiting>,
    /// Seqno and send time of the last messages, to time late replies.
    recent: [(u32, u64, bool); RECENT],
    /// The newest pose target (base frame), and the seqno of the newest message used.
    target: Option<Frame>,
    newest: Option<u32>,
    /// The path correction in force (mm, the start pose's tool frame).
    path_corr: [f64; 3],
    setpoint: Frame,
    actual: Frame,
    joints: Option<[f64; 6]>,
    first_sent_ns: Option<u64>,
    last_rx_ns: Option<u64>,
    converged_since_ns: Option<u64>,
    is_converged: bool,
    t_s: f64,
    counters: SimCounters,
    stopped: Option<Stop>,
    final_sent: bool,
}

impl Controller {
    pub fn new(cfg: SimConfig) -> Self {
        Self {
            writer: RobotWriter::new(),
            seqno: cfg.seqno_start,
            waiting: None,
            recent: [(0, 0, false); RECENT],
            target: None,
            newest: None,
            path_corr: [0.0; 3],
            setpoint: cfg.start,
            actual: cfg.start,
            joints: None,
            first_sent_ns: None,
            last_rx_ns: None,
            converged_since_ns: None,
            is_converged: false,
            t_s: 0.0,
            counters: SimCounters::default(),
            stopped: None,
            final_sent: false,
            cfg,
        }
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    pub fn counters(&self) -> SimCounters {
        self.counters
    }

    pub fn stopped(&self) -> Option<Stop> {
        self.stopped
    }

    /// The seqno the next (or current) message carries.
    pub fn seqno(&self) -> u32 {
        self.seqno
    }

    /// The set point (base frame).
    pub fn setpoint(&self) -> Frame {
        self.setpoint
    }

    /// The arm's actual pose (base frame).
    pub fn actual(&self) -> Frame {
        self.actual
    }

    /// An outside arm model's pose and joints, reported from the next message on.
    pub fn set_reported(&mut self, r: Reported) {
        self.actual = r.actual;
        self.joints = r.joints;
    }

    /// The target in force (base frame): the sensor's newest, or the path with its correction.
    pub fn target(&self) -> Frame {
        match self.cfg.mode {
            Mode::Pose => self.target.unwrap_or(self.cfg.start),
            Mode::PathCorr => {
                let s = if self.cfg.path.seconds > 0.0 {
                    (self.t_s / self.cfg.path.seconds).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let start = &self.cfg.start;
                let nominal = nalgebra::Vector3::from(self.cfg.path.move_mm) * s;
                let corr = start.r * nalgebra::Vector3::from(self.path_corr);
                Frame {
                    p: start.p + nominal + corr,
                    r: start.r,
                }
            }
        }
    }

    fn pose(f: &Frame) -> CartesianPose {
        CartesianPose {
            pos: Some(f.pos()),
            orient: Some(f.quaternion()),
            euler: None,
        }
    }

    /// Writes this cycle's `EgmRobot` at `now_ns` into `out`. After EGM stopped, one last
    /// message (mciState STOPPED) and then `Ok(None)`.
    pub fn begin_cycle(
        &mut self,
        now_ns: u64,
        out: &mut [u8],
    ) -> Result<Option<usize>, WriteError> {
        if self.stopped.is_some() {
            if self.final_sent {
                return Ok(None);
            }
            self.final_sent = true;
        }
        let t0 = *self.first_sent_ns.get_or_insert(now_ns);
        let tm = (now_ns.saturating_sub(t0) / 1_000_000) as u32;
        let comm_timeout = matches!(self.stopped, Some(Stop::CommTimeout { .. }));
        let msg = RobotMsg {
            header: Header {
                seqno: Some(self.seqno),
                tm: Some(tm),
                mtype: MessageType::Data,
            },
            feedback: Some(Motion {
                joints: self.joints.and_then(|j| Joints::from_slice(&j)),
                cartesian: Some(Self::pose(&self.actual)),
                time: None,
            }),
            planned: Some(Motion {
                joints: None,
                cartesian: Some(Self::pose(&self.setpoint)),
                time: None,
            }),
            motor_state: Some(MotorState::On),
            mci_state: Some(if self.stopped.is_some() {
                MciState::Stopped
            } else {
                MciState::Running
            }),
            mci_convergence_met: Some(self.is_converged),
            rapid_exec_state: Some(if comm_timeout {
                RapidExecState::Stopped
            } else {
                RapidExecState::Running
            }),
            utilization_rate: None,
        };
        let n = self.writer.write(&msg, out)?;
        if self.stopped.is_none() {
            self.waiting = Some(Waiting {
                seqno: self.seqno,
                sent_ns: now_ns,
                answered: false,
                any: false,
            });
        }
        Ok(Some(n))
    }

    /// The message of this cycle left at `now_ns`.
    pub fn mark_sent(&mut self, now_ns: u64) {
        if let Some(w) = &mut self.waiting {
            w.sent_ns = now_ns;
            self.recent[w.seqno as usize % RECENT] = (w.seqno, now_ns, true);
        }
    }

    /// Whether `seqno` is not older than the target in force (wrapping).
    fn newer(&self, seqno: Option<u32>) -> bool {
        match (self.newest, seqno) {
            (Some(have), Some(s)) => s.wrapping_sub(have) < 1 << 31,
            _ => true,
        }
    }

    /// A datagram from the host arrived at `now_ns`.
    pub fn on_reply(&mut self, datagram: &[u8], now_ns: u64) -> ReplyOutcome {
        let Some(mut w) = self.waiting else {
            self.counters.unsolicited += 1;
            return ReplyOutcome::Unsolicited;
        };
        let msg = match parse_inbound(datagram) {
            Ok(m) => m,
            Err(e) => {
                self.counters.invalid += 1;
                return ReplyOutcome::Invalid(e);
            }
        };
        let seqno = msg.header().seqno;
        let fresh = self.newer(seqno);
        match (self.cfg.mode, &msg) {
            (Mode::Pose, Inbound::Correction(s)) => {
                let Some(f) = s
                    .planned
                    .and_then(|p| p.cartesian)
                    .and_then(|c| Frame::from_egm(&c.pos?, &c.orient?))
                else {
                    self.counters.no_target += 1;
                    return ReplyOutcome::NoTarget;
                };
                if fresh {
                    self.target = Some(match self.cfg.frame {
                        CorrFrame::Base => f,
                        CorrFrame::Tool => self.cfg.start.compose(&f),
                    });
                }
            }
            (Mode::PathCorr, Inbound::PathCorrection(p)) => {
                if let Some(c) = p.path_corr
                    && fresh
                {
                    self.path_corr = c.pos_mm;
                }
            }
            _ => {
                self.counters.wrong_kind += 1;
                return ReplyOutcome::WrongKind;
            }
        }
        if fresh && seqno.is_some() {
            self.newest = seqno;
        }
        // Communication: a readable message of the right kind, whatever it answers.
        self.last_rx_ns = Some(now_ns);
        w.any = true;
        let outcome = match seqno {
            Some(s) if s == w.seqno => {
                if w.answered {
                    self.counters.duplicate += 1;
                    ReplyOutcome::Duplicate
                } else {
                    w.answered = true;
                    ReplyOutcome::OnTime {
                        latency_ns: now_ns.saturating_sub(w.sent_ns),
                    }
                }
            }
            Some(s) => match self.recent[s as usize % RECENT] {
                (r, sent, true) if r == s => {
                    self.counters.late_replies += 1;
                    ReplyOutcome::Late {
                        seqno: s,
                        latency_ns: now_ns.saturating_sub(sent),
                    }
                }
                _ => {
                    self.counters.unpaired += 1;
                    ReplyOutcome::Unpaired
                }
            },
            None => {
                self.counters.unpaired += 1;
                ReplyOutcome::Unpaired
            }
        };
        self.waiting = Some(w);
        outcome
    }

    /// Ends the current cycle at `now_ns` (the next one's send is due): on time or late, the
    /// comm timeout, the set point moved, convergence, the seqno advanced. `None` when no
    /// cycle was waiting.
    pub fn end_cycle(&mut self, now_ns: u64) -> Option<CycleOutcome> {
        let w = self.waiting.take()?;
        let c = &mut self.counters;
        c.cycles += 1;
        if w.answered {
            c.on_time += 1;
            c.consecutive_late = 0;
        } else {
            c.late += 1;
            c.consecutive_late += 1;
            c.max_consecutive_late = c.max_consecutive_late.max(c.consecutive_late);
            if !w.any {
                c.no_reply += 1;
            }
        }
        let dt = f64::from(self.cfg.cycle_ms) * 1e-3;
        self.t_s += dt;
        let since = self.last_rx_ns.or(self.first_sent_ns).unwrap_or(now_ns);
        let silent_ns = now_ns.saturating_sub(since);
        let mut limited = false;
        if silent_ns >= self.cfg.comm_timeout_ns {
            // EGM stops: the set point stays where it is.
            self.stopped = Some(Stop::CommTimeout {
                silent_ns,
                cycle: self.counters.cycles,
                seqno: w.seqno,
            });
        } else {
            let target = self.target();
            let (sp, l) =
                self.cfg
                    .follow
                    .step(&self.cfg.start, &self.setpoint, &target, self.t_s, dt);
            self.setpoint = sp;
            limited = l;
            if l {
                self.counters.limited += 1;
            }
        }
        // Converged: the actual pose (as the arm last reported it) near the target.
        let target = self.target();
        self.is_converged = converged(
            &self.actual,
            &target,
            self.cfg.convergence_mm,
            self.cfg.convergence_deg,
        );
        if self.is_converged {
            self.counters.converged += 1;
            let since = *self.converged_since_ns.get_or_insert(now_ns);
            if let Some(ct) = self.cfg.cond_time_s
                && self.stopped.is_none()
                && now_ns.saturating_sub(since) as f64 * 1e-9 >= ct
            {
                self.stopped = Some(Stop::Converged {
                    cycle: self.counters.cycles,
                });
            }
        } else {
            self.converged_since_ns = None;
        }
        self.seqno = w.seqno.wrapping_add(1);
        Some(CycleOutcome {
            seqno: w.seqno,
            on_time: w.answered,
            limited,
            converged: self.is_converged,
            stopped: self.stopped,
        })
    }
}

#[cfg(test)]
mod tests;
