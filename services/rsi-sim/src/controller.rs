//! The simulated RSI controller, sans I/O: one cycle is [`Controller::begin_cycle`] (write the
//! `<Rob>` message for this IPOC), [`Controller::mark_sent`], any number of
//! [`Controller::on_reply`] as datagrams come in, then [`Controller::end_cycle`] at the next
//! cycle's send, which decides on time or late and moves the arm.
//!
//! What is modelled, after the ETHERNET and correction objects of an RSI context:
//! - A reply is on time when it reaches the controller before the next cycle's `<Rob>` is sent
//!   and echoes the current IPOC (and has the configured `Sen Type`). Anything else is late:
//!   no reply, a reply with another IPOC, or one the controller cannot read.
//! - Each late cycle adds one to the late-packet counter sent back as `<Delay D>`
//!   (`DEF_Delay`); when the late cycles in a row reach `Timeout`, RSI stops: no more
//!   messages. An on-time reply sets the count in a row back to 0.
//! - HOLDON: a value the controller did not get this cycle (late reply, or the attribute
//!   missing from an on-time one) is 0 with HOLDON=0 and the last value with HOLDON=1.
//! - The correction passes a rate limiter, per component, per cycle (from mm/s and deg/s, as
//!   LIMIT objects after the ETHERNET outputs would), then optional bounds on the total
//!   correction (POSCORR's LowerLim/UpperLim, symmetric here), then moves the [`Arm`].
//!
//! IPOC starts at a configured value and grows by the configured step each cycle (a cycle's
//! length in ms by default) whether or not the cycle's reply came.

use servo_rsi::{
    ParseError, RateLimit, RobMsg, RsiCycle, SenConfig, TickLimit, WriteError, parse_sen, write_rob,
};

use crate::arm::{Arm, CorrMode, Target};

/// HOLDON of the ETHERNET object's RECEIVE elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Holdon {
    /// HOLDON=0: a missing value is 0.
    Zero,
    /// HOLDON=1: a missing value keeps the last one.
    Last,
}

/// The simulated controller's setup.
#[derive(Debug, Clone)]
pub struct SimConfig {
    pub cycle: RsiCycle,
    pub ipoc_start: u64,
    pub ipoc_step: u64,
    /// The ETHERNET object's `Timeout`: late cycles in a row that stop RSI.
    pub timeout: u32,
    pub holdon: Holdon,
    pub mode: CorrMode,
    pub target: Target,
    /// Rate limit of the correction.
    pub limit: RateLimit,
    /// Bounds on the total correction: |X|, |Y|, |Z| <= mm, |A|, |B|, |C| <= deg (joint
    /// corrections use `deg` for every axis).
    pub bounds: Option<(f64, f64)>,
    /// Type and correction element the replies must use.
    pub sen: SenConfig,
    /// Decimals of the values sent (the ETHERNET object's `Precision`).
    pub precision: u8,
    /// Which optional elements `<Rob>` carries (the ETHERNET file's SEND list).
    pub send: SendSet,
}

/// The optional elements of `<Rob>`: `DEF_RSol`, `DEF_AIPos` (only when joints are simulated),
/// `DEF_Delay`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SendSet {
    pub rsol: bool,
    pub aipos: bool,
    pub delay: bool,
}

impl Default for SendSet {
    fn default() -> Self {
        Self {
            rsol: true,
            aipos: true,
            delay: true,
        }
    }
}

/// How one datagram from the host was taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplyOutcome {
    /// The current cycle's reply: arrived `latency_ns` after its message was sent.
    OnTime { latency_ns: u64 },
    /// A reply with another IPOC than the current one; `late_by` is set when it answers one
    /// of the last cycles (its latency from that cycle's send).
    WrongIpoc {
        got: u64,
        expected: u64,
        latency_ns: Option<u64>,
    },
    /// A second reply to the current cycle.
    Duplicate,
    /// Not a readable `<Sen>` of the configured Type.
    Invalid(ParseError),
    /// No cycle is waiting (before the first send, or after RSI stopped).
    Unsolicited,
}

/// Why RSI stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeoutStop {
    /// Late cycles in a row when it stopped (= the Timeout).
    pub consecutive_late: u64,
    pub timeout: u32,
    /// The IPOC of the last cycle sent.
    pub ipoc: u64,
    /// Cycles run.
    pub cycle: u64,
}

/// One cycle's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutcome {
    pub ipoc: u64,
    pub on_time: bool,
    pub consecutive_late: u64,
    /// Whether the rate limiter or the bounds changed the correction this cycle.
    pub limited: bool,
    /// RSI stopped at the end of this cycle.
    pub stopped: Option<TimeoutStop>,
}

/// The controller's counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimCounters {
    /// Cycles ended (each sent one `<Rob>`).
    pub cycles: u64,
    pub on_time: u64,
    /// Late cycles: the value sent as `Delay D`.
    pub late: u64,
    pub consecutive_late: u64,
    pub max_consecutive_late: u64,
    /// Late cycles that had no reply at all (of `late`; the rest had a wrong or unreadable one).
    pub no_reply: u64,
    pub wrong_ipoc: u64,
    pub duplicate: u64,
    pub invalid: u64,
    pub unsolicited: u64,
    /// Cycles whose correction the rate limiter or the bounds changed.
    pub limited: u64,
}

#[derive(Debug, Clone, Copy)]
struct Waiting {
    ipoc: u64,
    sent_ns: u64,
    reply: Option<[Option<f64>; 6]>,
    bad_reply: bool,
}

const RECENT: usize = 16;

/// The simulated controller.
#[derive(Debug, Clone)]
pub struct Controller {
    cfg: SimConfig,
    tick: TickLimit,
    ipoc: u64,
    waiting: Option<Waiting>,
    /// IPOC and send time of the last cycles, to time late replies.
    recent: [(u64, u64); RECENT],
    arm: Arm,
    /// The correction values of the last cycle after HOLDON (the limiter's input).
    last_values: [f64; 6],
    /// What the arm got last (absolute: the offset; relative: the step).
    applied: [f64; 6],
    counters: SimCounters,
    stopped: Option<TimeoutStop>,
    /// The pose an outside arm model reports (`RIst`, `RSol`, `AIPos`), in place of the ideal
    /// arm's ([`Controller::set_reported`]).
    reported: Option<Reported>,
}

/// What `<Rob>` reports of the arm when an outside model moves it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reported {
    /// The actual pose.
    pub rist: servo_rsi::Pose,
    /// The set point.
    pub rsol: servo_rsi::Pose,
    pub joints: Option<servo_rsi::Joints>,
}

impl Controller {
    pub fn new(cfg: SimConfig) -> Self {
        let tick = cfg.limit.per_tick(cfg.cycle.period());
        Self {
            tick,
            ipoc: cfg.ipoc_start,
            waiting: None,
            recent: [(u64::MAX, 0); RECENT],
            arm: Arm::new(cfg.target, cfg.mode),
            last_values: [0.0; 6],
            applied: [0.0; 6],
            counters: SimCounters::default(),
            stopped: None,
            reported: None,
            cfg,
        }
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    pub fn counters(&self) -> SimCounters {
        self.counters
    }

    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    pub fn stopped(&self) -> Option<TimeoutStop> {
        self.stopped
    }

    /// An outside arm model's pose, reported from the next `<Rob>` on.
    pub fn set_reported(&mut self, r: Reported) {
        self.reported = Some(r);
    }

    /// The IPOC the next (or current) message carries.
    pub fn ipoc(&self) -> u64 {
        self.ipoc
    }

    /// Writes this cycle's `<Rob>` into `out`. `Ok(None)` once RSI has stopped.
    pub fn begin_cycle(&mut self, out: &mut [u8]) -> Result<Option<usize>, WriteError> {
        if self.stopped.is_some() {
            return Ok(None);
        }
        let pose = self.arm.pose();
        let (rist, rsol, joints) = match self.reported {
            Some(r) => (r.rist, r.rsol, r.joints),
            None => (pose, pose, self.arm.joints()),
        };
        let msg = RobMsg {
            ipoc: self.ipoc,
            rist,
            rsol: self.cfg.send.rsol.then_some(rsol),
            aipos: joints.filter(|_| self.cfg.send.aipos),
            delay: self.cfg.send.delay.then_some(self.counters.late),
        };
        let n = write_rob(&msg, self.cfg.precision, out)?;
        self.waiting = Some(Waiting {
            ipoc: self.ipoc,
            sent_ns: 0,
            reply: None,
            bad_reply: false,
        });
        Ok(Some(n))
    }

    /// The message of this cycle left at `now_ns`.
    pub fn mark_sent(&mut self, now_ns: u64) {
        if let Some(w) = &mut self.waiting {
            w.sent_ns = now_ns;
            let slot = (w.ipoc / self.cfg.ipoc_step.max(1)) as usize % RECENT;
            self.recent[slot] = (w.ipoc, now_ns);
        }
    }

    /// A datagram from the host arrived at `now_ns`.
    pub fn on_reply(&mut self, datagram: &[u8], now_ns: u64) -> ReplyOutcome {
        let Some(w) = &mut self.waiting else {
            self.counters.unsolicited += 1;
            return ReplyOutcome::Unsolicited;
        };
        let msg = match parse_sen(&self.cfg.sen, datagram) {
            Ok(m) => m,
            Err(e) => {
                self.counters.invalid += 1;
                w.bad_reply = true;
                return ReplyOutcome::Invalid(e);
            }
        };
        if msg.ipoc != w.ipoc {
            self.counters.wrong_ipoc += 1;
            w.bad_reply = true;
            let slot = (msg.ipoc / self.cfg.ipoc_step.max(1)) as usize % RECENT;
            let (ipoc, sent) = self.recent[slot];
            return ReplyOutcome::WrongIpoc {
                got: msg.ipoc,
                expected: w.ipoc,
                latency_ns: (ipoc == msg.ipoc).then(|| now_ns.saturating_sub(sent)),
            };
        }
        if w.reply.is_some() {
            self.counters.duplicate += 1;
            return ReplyOutcome::Duplicate;
        }
        w.reply = Some(msg.korr);
        ReplyOutcome::OnTime {
            latency_ns: now_ns.saturating_sub(w.sent_ns),
        }
    }

    fn bound(&self, v: &mut [f64; 6]) -> bool {
        let Some((mm, deg)) = self.cfg.bounds else {
            return false;
        };
        let joints = matches!(self.cfg.target, Target::Joints { .. });
        let mut changed = false;
        for (i, x) in v.iter_mut().enumerate() {
            let b = if i < 3 && !joints { mm } else { deg };
            let c = x.clamp(-b, b);
            changed |= c != *x;
            *x = c;
        }
        changed
    }

    /// Ends the current cycle (the next one's send is due): on time or late, HOLDON, limits,
    /// the arm moved, IPOC advanced; RSI stops when the late cycles in a row reach the Timeout.
    /// `None` when no cycle was waiting.
    pub fn end_cycle(&mut self) -> Option<CycleOutcome> {
        let w = self.waiting.take()?;
        self.counters.cycles += 1;
        let hold = |i: usize, last: &[f64; 6]| match self.cfg.holdon {
            Holdon::Zero => 0.0,
            Holdon::Last => last[i],
        };
        let mut values = [0.0; 6];
        let on_time = w.reply.is_some();
        match w.reply {
            Some(k) => {
                self.counters.on_time += 1;
                self.counters.consecutive_late = 0;
                for (i, v) in values.iter_mut().enumerate() {
                    *v = k[i].unwrap_or_else(|| hold(i, &self.last_values));
                }
            }
            None => {
                self.counters.late += 1;
                if !w.bad_reply {
                    self.counters.no_reply += 1;
                }
                self.counters.consecutive_late += 1;
                self.counters.max_consecutive_late = self
                    .counters
                    .max_consecutive_late
                    .max(self.counters.consecutive_late);
                for (i, v) in values.iter_mut().enumerate() {
                    *v = hold(i, &self.last_values);
                }
            }
        }
        self.last_values = values;
        let (mut next, rate_limited) = match self.cfg.mode {
            CorrMode::Absolute => {
                let n = self.tick.clamp_step(&self.applied, &values);
                (n, n != values)
            }
            CorrMode::Relative => {
                let n = self.tick.clamp(&values);
                (n, n != values)
            }
        };
        let bounded = match self.cfg.mode {
            CorrMode::Absolute => self.bound(&mut next),
            CorrMode::Relative => {
                // Bound the total: cut the step so the sum stays inside.
                let total = self.arm.total();
                let mut sum = [0.0; 6];
                for i in 0..6 {
                    sum[i] = total[i] + next[i];
                }
                let changed = self.bound(&mut sum);
                for i in 0..6 {
                    next[i] = sum[i] - total[i];
                }
                changed
            }
        };
        let limited = rate_limited || bounded;
        if limited {
            self.counters.limited += 1;
        }
        self.applied = next;
        self.arm.apply(&next);
        let ipoc = w.ipoc;
        self.ipoc = w.ipoc + self.cfg.ipoc_step;
        if self.counters.consecutive_late >= self.cfg.timeout as u64 {
            self.stopped = Some(TimeoutStop {
                consecutive_late: self.counters.consecutive_late,
                timeout: self.cfg.timeout,
                ipoc,
                cycle: self.counters.cycles,
            });
        }
        Some(CycleOutcome {
            ipoc,
            on_time,
            consecutive_late: self.counters.consecutive_late,
            limited,
            stopped: self.stopped,
        })
    }
}

#[cfg(test)]
mod tests {
    use servo_rsi::{KorrKind, Pose, parse_rob, write_sen};

    use super::*;
    use crate::arm::CorrFrame;

    fn cfg(holdon: Holdon, timeout: u32) -> SimConfig {
        SimConfig {
            cycle: RsiCycle::Ms4,
            ipoc_start: 1000,
            ipoc_step: 4,
            timeout,
            holdon,
            mode: CorrMode::Absolute,
            target: Target::Cartesian {
                start: Pose::from_array([500.0, 0.0, 800.0, 10.0, 20.0, 30.0]),
                frame: CorrFrame::Base,
            },
            // 0.1 mm and 0.01 degree a tick.
            limit: RateLimit {
                mm_per_s: 25.0,
                deg_per_s: 2.5,
            },
            bounds: None,
            sen: SenConfig::imfree_cartesian(),
            precision: 4,
            send: SendSet::default(),
        }
    }

    /// One cycle; the host answers with `korr` when `reply` is set. Returns the outcome and
    /// the message the controller sent.
    fn cycle(c: &mut Controller, reply: Option<[f64; 6]>, t: &mut u64) -> (CycleOutcome, RobMsg) {
        let mut buf = [0u8; 1024];
        let n = c.begin_cycle(&mut buf).unwrap().expect("running");
        let rob = parse_rob(&buf[..n]).unwrap();
        c.mark_sent(*t);
        if let Some(k) = reply {
            let mut out = [0u8; 512];
            let m = write_sen(&c.config().sen, rob.ipoc, &k, &mut out).unwrap();
            let r = c.on_reply(&out[..m], *t + 300_000);
            assert_eq!(
                r,
                ReplyOutcome::OnTime {
                    latency_ns: 300_000
                }
            );
        }
        *t += 4_000_000;
        (c.end_cycle().unwrap(), rob)
    }

    #[test]
    fn ipoc_steps_by_the_cycle_and_delay_counts_late_cycles() {
        let mut c = Controller::new(cfg(Holdon::Last, 100));
        let mut t = 0;
        let k = Some([0.0; 6]);
        let (_, r0) = cycle(&mut c, k, &mut t);
        let (_, r1) = cycle(&mut c, None, &mut t);
        let (_, r2) = cycle(&mut c, None, &mut t);
        let (_, r3) = cycle(&mut c, k, &mut t);
        assert_eq!(
            [r0.ipoc, r1.ipoc, r2.ipoc, r3.ipoc],
            [1000, 1004, 1008, 1012]
        );
        assert_eq!(
            [r0.delay, r1.delay, r2.delay, r3.delay],
            [Some(0), Some(0), Some(1), Some(2)]
        );
        let n = c.counters();
        assert_eq!((n.on_time, n.late, n.no_reply), (2, 2, 2));
        assert_eq!((n.consecutive_late, n.max_consecutive_late), (0, 2));
    }

    #[test]
    fn timeout_late_cycles_in_a_row_stop_rsi_and_an_on_time_reply_resets_the_count() {
        let mut c = Controller::new(cfg(Holdon::Last, 5));
        let mut t = 0;
        for _ in 0..4 {
            assert!(cycle(&mut c, None, &mut t).0.stopped.is_none());
        }
        cycle(&mut c, Some([0.0; 6]), &mut t);
        for _ in 0..4 {
            assert!(cycle(&mut c, None, &mut t).0.stopped.is_none());
        }
        let (o, _) = cycle(&mut c, None, &mut t);
        let s = o.stopped.expect("stopped at the fifth late cycle in a row");
        assert_eq!((s.consecutive_late, s.timeout, s.cycle), (5, 5, 10));
        assert_eq!(c.counters().late, 9);
        let mut buf = [0u8; 1024];
        assert_eq!(
            c.begin_cycle(&mut buf).unwrap(),
            None,
            "nothing sent after the stop"
        );
        assert_eq!(c.end_cycle(), None);
    }

    #[test]
    fn wrong_ipoc_duplicate_and_foreign_replies_are_not_on_time() {
        let mut c = Controller::new(cfg(Holdon::Last, 100));
        let mut buf = [0u8; 1024];
        let mut out = [0u8; 512];
        let sen = c.config().sen.clone();
        c.begin_cycle(&mut buf).unwrap();
        c.mark_sent(10);
        c.end_cycle();
        c.begin_cycle(&mut buf).unwrap();
        c.mark_sent(4_000_010);
        // The reply to the previous cycle, 5 ms after it was sent.
        let m = write_sen(&sen, 1000, &[0.0; 6], &mut out).unwrap();
        assert_eq!(
            c.on_reply(&out[..m], 5_000_010),
            ReplyOutcome::WrongIpoc {
                got: 1000,
                expected: 1004,
                latency_ns: Some(5_000_000)
            }
        );
        let other = SenConfig::new("Other", KorrKind::Cartesian).unwrap();
        let m = write_sen(&other, 1004, &[0.0; 6], &mut out).unwrap();
        assert!(matches!(
            c.on_reply(&out[..m], 5_000_020),
            ReplyOutcome::Invalid(ParseError::WrongSenType { .. })
        ));
        let o = c.end_cycle().unwrap();
        assert!(!o.on_time);
        let n = c.counters();
        assert_eq!((n.late, n.no_reply, n.wrong_ipoc, n.invalid), (2, 1, 1, 1));
        c.begin_cycle(&mut buf).unwrap();
        let m = write_sen(&sen, 1008, &[0.0; 6], &mut out).unwrap();
        assert!(matches!(
            c.on_reply(&out[..m], 0),
            ReplyOutcome::OnTime { .. }
        ));
        assert_eq!(c.on_reply(&out[..m], 0), ReplyOutcome::Duplicate);
    }

    #[test]
    fn corrections_are_rate_limited_and_holdon_decides_a_late_cycle() {
        for holdon in [Holdon::Last, Holdon::Zero] {
            let mut c = Controller::new(cfg(holdon, 100));
            let mut t = 0;
            let k = [1.0, -0.25, 0.0, 0.05, 0.0, 0.0];
            let mut last_x = 500.0;
            for i in 0..12 {
                let (o, rob) = cycle(&mut c, Some(k), &mut t);
                assert!(
                    rob.rist.x - last_x <= 0.1 + 1e-9,
                    "cycle {i}: limited to 0.1 mm"
                );
                last_x = rob.rist.x;
                assert_eq!(o.limited, i < 10, "cycle {i}");
            }
            let p = c.arm().pose();
            assert!((p.x - 501.0).abs() < 1e-9 && (p.y + 0.25).abs() < 1e-9);
            // Three late cycles: HOLDON=1 stays, HOLDON=0 heads back to the start at the limit.
            for _ in 0..3 {
                cycle(&mut c, None, &mut t);
            }
            let p = c.arm().pose();
            match holdon {
                Holdon::Last => assert!((p.x - 501.0).abs() < 1e-9),
                Holdon::Zero => assert!((p.x - 500.7).abs() < 1e-9, "x {}", p.x),
            }
        }
    }

    #[test]
    fn a_missing_attribute_follows_holdon_and_bounds_hold_the_total() {
        let mut cf = cfg(Holdon::Last, 100);
        cf.bounds = Some((0.35, 1.0));
        cf.mode = CorrMode::Relative;
        let mut c = Controller::new(cf);
        let mut t = 0;
        for _ in 0..10 {
            cycle(&mut c, Some([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]), &mut t);
        }
        assert!(
            (c.arm().pose().x - 500.35).abs() < 1e-9,
            "bounded at 0.35 mm"
        );
        // A reply with only Y: X is held (HOLDON=1 keeps 0.1 a step, bounded), Y moves.
        let mut buf = [0u8; 1024];
        c.begin_cycle(&mut buf).unwrap();
        c.mark_sent(t);
        let ipoc = c.ipoc();
        let msg = format!("<Sen Type=\"ImFree\"><RKorr Y=\"0.05\"/><IPOC>{ipoc}</IPOC></Sen>");
        assert!(matches!(
            c.on_reply(msg.as_bytes(), t + 1),
            ReplyOutcome::OnTime { .. }
        ));
        c.end_cycle();
        let p = c.arm().pose();
        assert!((p.x - 500.35).abs() < 1e-9 && (p.y - 0.05).abs() < 1e-9);
    }
}
