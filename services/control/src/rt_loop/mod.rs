//! The real-time thread of the control process: it owns the ALTER link and answers every request
//! before its deadline.
//!
//! Per request: fold in the controller's newest reading of the arm's pose, if one came
//! ([`crate::arm_pose`]), take the newest pose sample from the lock-free handoff (written by the IPC
//! thread), pass it through the outlier gate, feed it to the control core with the gripper's pose
//! at the image's capture time, coast and then hold when poses stop (the core's
//! `no_fresh_pose`), step the core, bound the correction with the safety layer (coasting
//! included), reply, record the latencies, and push a telemetry record.
//!
//! It must never allocate, lock, block on anything but the link's own read with a deadline, or
//! panic: every buffer is made in [`RtLoop::new`], samples leave through wait-free SPSC rings
//! (`rtrb`, [`SampleSink`]) that drop and count when full, and the pose arrives through a
//! wait-free triple buffer. iceoryx2, logging and files are other threads' work.

mod request;

use std::sync::{
    Arc,
    atomic::{AtomicBool, AtomicU64, Ordering},
};

use servo_config::SystemConfig;
use servo_geometry::Transform;
use servo_latency::{MetricId, SampleSink};
use servo_link::where_answer::WhereReading;
use servo_messages::{ArmReadingV1, ControlTelemetryV1, LinkCountersV1, PoseSampleV1, PoseV1};
use servo_report::AlterEnd;
use servo_scenario::Scenario;

use crate::{
    ControlCore, WorldCorrection,
    arm_guard::{ArmGuard, ArmMargins},
    arm_pose::{self, DriftStats, WherePoll},
    arming::{ArmRequest, Fade},
    safety::{PoseGate, SafetyLimits},
};

/// What the link reported, as the loop needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkInput {
    /// Nothing before the deadline.
    Idle,
    /// An ALTER request for `tick`; `late` when the controller flags the previous reply as late
    /// or missing.
    Request {
        tick: u16,
        received_ns: u64,
        late: bool,
    },
    /// ALTER is over (`code` 0: ended cleanly).
    AlterEnded { code: u16 },
    /// The link went down or was restarted; ALTER is over.
    LinkLost,
    /// Anything else (link up, terminal text).
    Other,
}

/// The controller's report of the arm's pose, as the link hands it to the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmAnswer {
    /// The VAL II's answer to `WHERE`: the joints (the pose is their kinematics times the
    /// configured TOOL) and the location it printed.
    Where(WhereReading),
    /// The gripper's pose itself, `W_H_G` (KUKA RSI's `RIst`), and the joints when the
    /// controller sends them (zeros otherwise).
    Pose {
        w_h_g: Transform,
        joints_deg: [f64; 6],
    },
}

/// The controller's side, as the loop sees it: a driver that never allocates (the VAL II's
/// ALTER over serial, or KUKA RSI over UDP).
pub trait AlterLink {
    /// Waits for the next event until `deadline_ns` (CLOCK_MONOTONIC).
    fn poll(&mut self, deadline_ns: u64) -> LinkInput;
    /// Sends the correction for `tick`. Returns the world motion the controller will make of
    /// what was sent (the correction in the profile's units), or `None` when it could not be
    /// written.
    fn reply(&mut self, tick: u16, c: &WorldCorrection) -> Option<WorldCorrection>;
    /// Ends ALTER.
    fn end_alter(&mut self);
    /// Asks the controller for the arm's pose (WHERE on the terminal channel); false when it
    /// could not be sent.
    fn ask_arm_pose(&mut self) -> bool;
    /// The answer to the last ask, once it is complete (each answer is given once).
    fn arm_answer(&mut self) -> Option<ArmAnswer>;
    /// The controller said the last reply missed its cycle (it applied nothing).
    fn last_missed(&mut self);
    /// The link's counters so far (a copy: no allocation).
    fn counters(&self) -> LinkCountersV1 {
        LinkCountersV1::default()
    }
}

/// Counters the loop keeps for the other threads (relaxed atomics: wait-free).
#[derive(Debug, Default)]
pub struct RtCounters {
    pub requests: AtomicU64,
    pub replies: AtomicU64,
    pub reply_failures: AtomicU64,
    /// Requests whose status said the previous reply was late or missing.
    pub missed_replies: AtomicU64,
    pub poses_used: AtomicU64,
    pub poses_rejected_frames: AtomicU64,
    pub outliers: AtomicU64,
    pub clipped: AtomicU64,
    /// Ticks past the pose timeout (coasting or holding).
    pub holding_ticks: AtomicU64,
    /// Of those, ticks coasting along the estimated target motion; the coasts, and the longest
    /// (microseconds, from its first coasting tick to one tick after its last).
    pub coasting_ticks: AtomicU64,
    pub coasts: AtomicU64,
    pub longest_coast_us: AtomicU64,
    pub telemetry_dropped: AtomicU64,
    /// Largest correction sent, micrometres and micro-radians.
    pub max_step_um: AtomicU64,
    pub max_step_urad: AtomicU64,
    /// 1 when the link was declared lost because no request came for the silence limit.
    pub link_silent: AtomicU64,
    /// Ticks with some share of the correction armed.
    pub armed_ticks: AtomicU64,
    /// Ticks whose correction's change from the last tick was limited.
    pub change_limited: AtomicU64,
    /// Ticks whose correction was cut, per reason.
    pub cut_workspace: AtomicU64,
    pub cut_orientation: AtomicU64,
    pub cut_joint_limit: AtomicU64,
    pub cut_singularity: AtomicU64,
    /// Readings of the arm's pose arrived during ALTER that were dropped: the ring to the IPC
    /// thread was full.
    pub arm_readings_dropped: AtomicU64,
}

/// The metrics the loop records (ids in the latency logger).
#[derive(Debug, Clone, Copy)]
pub struct RtMetrics {
    /// Request fully received to reply written.
    pub reply: MetricId,
    /// Deviation of the request period from the tick.
    pub tick_jitter: MetricId,
    /// Capture of the image to its use in a tick.
    pub pose_age: MetricId,
    /// Capture to pose published by vision.
    pub vision: MetricId,
    /// Frame published by the camera to received by vision.
    pub frame_transport: MetricId,
}

const HISTORY: usize = 512;

/// The arm's lag behind its set point, `tau1 + tau2` of `G_arm(s)`, nanoseconds.
const ARM_LAG_NS: u64 = (crate::six_axis::ARM_LAG_S * 1e9) as u64;

/// The loop's state.
pub struct RtLoop<L: AlterLink> {
    link: L,
    core: ControlCore,
    limits: SafetyLimits,
    guard: ArmGuard,
    arm_request: Arc<ArmRequest>,
    fade: Fade,
    gate: PoseGate,
    poses: triple_buffer::Output<PoseSampleV1>,
    telemetry: rtrb::Producer<ControlTelemetryV1>,
    latency: SampleSink,
    metrics: RtMetrics,
    counters: Arc<RtCounters>,
    stop: Arc<AtomicBool>,
    scenario: Scenario,
    epoch_ns: u64,
    tick_ns: u64,
    /// Time the request spends on the wire: the tick began this long before it was received.
    request_wire_ns: u64,
    pose_timeout_ns: u64,
    w_h_g: Transform,
    history: [(u64, Transform); HISTORY],
    history_next: usize,
    /// The (source, sequence) of the last pose sample taken (none yet: `None`).
    last_sample: Option<(u32, u64)>,
    last_pose_ns: u64,
    /// The request of the current coast's first tick (0: not coasting).
    /// When the coast under way began (`None`: not coasting).
    coast_from_ns: Option<u64>,
    /// When the last request came (`None`: none yet).
    last_request_ns: Option<u64>,
    last_error: [f64; 6],
    last_desired_step: f64,
    /// The wire's 16-bit tick of the last request, and the count since the start it unwraps to
    /// (the telemetry's tick, so an hour of 28 ms ticks does not wrap at 65536).
    last_wire_tick: Option<u16>,
    tick_count: u64,
    /// No request for this long once ALTER has begun and the link counts as lost: two of the
    /// profile's REP periods and a second (the protocol's own recovery gets its chance first),
    /// at least ten ticks.
    silence_limit_ns: u64,
    /// The controller's readings of the arm's pose: when to ask, the drift they show.
    where_poll: WherePoll,
    drift: DriftStats,
    where_period_s: f64,
    /// The VAL TOOL in force (`link.profile.tool`): a reading is the joints' kinematics times it.
    tool: Transform,
    arm_readings: rtrb::Producer<ArmReadingV1>,
    /// The link's counters, to the IPC thread every `link_counters_every` ticks.
    link_counters: rtrb::Producer<LinkCountersV1>,
    link_counters_every: u64,
    /// The last reply's entry in the history and the set point before it, until the next
    /// request says whether the controller applied it.
    last_step: Option<(usize, Transform)>,
    /// With the `hold` miss policy a missed reply moves nothing: the model takes it back.
    undo_missed: bool,
    /// The wait that returned the request being handled: [`WaitEvidence`].
    wait: WaitEvidence,
}

/// The real-time thread's own evidence of when it could read a request, as cyclictest measures
/// a thread's wake-up: it was not listening from `deaf_from_ns` to `from_ns` (handling the
/// event before, or woken late past its previous wait's deadline), then waited from `from_ns`
/// until its own timer deadline `until_ns`. Copied into the request's telemetry.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WaitEvidence {
    pub deaf_from_ns: u64,
    pub from_ns: u64,
    pub until_ns: u64,
}

/// Waits longer than this are cut so the stop flag and the link's silence are looked at.
const IDLE_WAIT_NS: u64 = 50_000_000;

/// The deadline of the loop's next wait, begun at `now` (CLOCK_MONOTONIC ns), given when the
/// last request came (`None`: none yet) and the tick: until `lead` before the next request is due,
/// then in slices until two ticks past it, so that a thread kept off its core around a
/// request's arrival wakes late past a deadline of its own and the delay is measured; waits of
/// [`IDLE_WAIT_NS`] otherwise (before ALTER, a silent link).
pub fn wait_deadline(now: u64, last_request_ns: Option<u64>, tick_ns: u64) -> u64 {
    let Some(last_request_ns) = last_request_ns.filter(|_| tick_ns > 0) else {
        return now + IDLE_WAIT_NS;
    };
    let expected = last_request_ns + tick_ns;
    let lead = (tick_ns / 4).min(3_000_000);
    let slice = (tick_ns / 8).clamp(100_000, 1_000_000);
    let wake = expected - lead;
    if now < wake {
        wake.min(now + IDLE_WAIT_NS)
    } else if now < expected + 2 * tick_ns {
        now + slice
    } else {
        now + IDLE_WAIT_NS
    }
}

impl<L: AlterLink> std::fmt::Debug for RtLoop<L> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RtLoop")
            .field("tick_ns", &self.tick_ns)
            .finish_non_exhaustive()
    }
}

/// Everything the loop is made of (built on a non-real-time thread).
#[allow(missing_debug_implementations)]
pub struct RtParts<L: AlterLink> {
    pub link: L,
    pub core: ControlCore,
    pub poses: triple_buffer::Output<PoseSampleV1>,
    pub telemetry: rtrb::Producer<ControlTelemetryV1>,
    pub latency: SampleSink,
    pub metrics: RtMetrics,
    pub counters: Arc<RtCounters>,
    pub stop: Arc<AtomicBool>,
    /// The gripper's pose when ALTER starts, `W_H_G`.
    pub w_h_g0: Transform,
    /// The operator's arming request (set by the IPC thread).
    pub arm_request: Arc<ArmRequest>,
    /// The run's epoch (desired-pose steps are timed from it).
    pub epoch_ns: u64,
    /// The controller's readings of the arm's pose, to the IPC thread.
    pub arm_readings: rtrb::Producer<ArmReadingV1>,
    /// The link's counters, about once a second, to the IPC thread.
    pub link_counters: rtrb::Producer<LinkCountersV1>,
    /// When the arm was at `w_h_g0`, CLOCK_MONOTONIC ns (0: unknown).
    pub start_pose_ns: u64,
}

/// The count of ticks since the start for wire tick `tick`, given the previous wire tick and its
/// count: the 16-bit wire tick advances modulo 65536.
fn unwrap_tick(prev: Option<u16>, prev_count: u64, tick: u16) -> u64 {
    match prev {
        Some(p) => prev_count + tick.wrapping_sub(p) as u64,
        None => tick as u64,
    }
}

impl<L: AlterLink> RtLoop<L> {
    pub fn new(cfg: &SystemConfig, parts: RtParts<L>) -> Self {
        // The backend's tick, and the safety limits per tick of it (the same speeds).
        let tick_ms = cfg.tick_ms();
        let tick_ns = (tick_ms * 1e6) as u64;
        let safety = cfg.tick_safety();
        // RSI and EGM: UDP, absolute corrections or targets.
        let udp = cfg.link.robot.is_udp();
        Self {
            link: parts.link,
            core: parts.core,
            limits: SafetyLimits::new(&safety),
            guard: ArmGuard::new(&safety, &parts.w_h_g0),
            arm_request: parts.arm_request,
            fade: Fade::new(safety.ramp_in_s, tick_ms * 1e-3),
            gate: PoseGate::new(&safety),
            poses: parts.poses,
            telemetry: parts.telemetry,
            latency: parts.latency,
            metrics: parts.metrics,
            counters: parts.counters,
            stop: parts.stop,
            scenario: Scenario::new(&cfg.scenario, &cfg.control.desired),
            epoch_ns: parts.epoch_ns,
            tick_ns,
            // A UDP datagram's transit is some microseconds: the tick began when it came.
            request_wire_ns: if udp {
                0
            } else {
                servo_link::wire::byte_time_ns(
                    cfg.link.profile.baud,
                    servo_link::wire::REQ_FRAME_BYTES,
                )
            },
            pose_timeout_ns: (cfg.safety.pose_timeout_s * 1e9) as u64,
            w_h_g: parts.w_h_g0,
            history: [(0, parts.w_h_g0); HISTORY],
            history_next: 0,
            last_sample: None,
            last_pose_ns: 0,
            coast_from_ns: None,
            last_request_ns: None,
            last_error: [0.0; 6],
            last_desired_step: f64::NEG_INFINITY,
            last_wire_tick: None,
            tick_count: 0,
            silence_limit_ns: cfg.link.silence_limit_ns(),
            where_poll: if udp {
                WherePoll::in_requests(cfg.link.where_period_s, tick_ms)
            } else {
                WherePoll::new(
                    cfg.link.where_period_s,
                    cfg.link.profile.baud,
                    cfg.link.profile.tick_ms,
                )
            },
            drift: DriftStats::since(parts.start_pose_ns),
            where_period_s: cfg.link.where_period_s,
            tool: servo_geometry::transform_deg(
                cfg.link.profile.tool.translation_m,
                cfg.link.profile.tool.rotation_deg,
            ),
            arm_readings: parts.arm_readings,
            link_counters: parts.link_counters,
            link_counters_every: (1e9 / tick_ns.max(1) as f64).ceil().max(1.0) as u64,
            last_step: None,
            undo_missed: cfg.link.missed_reply_is_dropped(),
            wait: WaitEvidence::default(),
        }
    }

    /// The readings of the arm's pose taken during ALTER, and the drift they showed.
    pub fn drift(&self) -> DriftStats {
        self.drift
    }

    /// WHERE asked during ALTER and not answered in time.
    pub fn unanswered(&self) -> u64 {
        self.where_poll.unanswered
    }

    /// Folds in the controller's answer to WHERE, if one is complete: the drift between it and
    /// the pose modelled for its tick, and the model moved onto it. True when one was.
    fn take_arm_reading(&mut self) -> bool {
        let Some(r) = self.link.arm_answer() else {
            return false;
        };
        let Some(asked) = self.where_poll.answered() else {
            // An answer nobody here asked for (the start's, arriving late): nothing to stamp.
            return false;
        };
        let (reading, joints_deg) = match r {
            ArmAnswer::Where(r) => {
                let q = r.joints_deg.map(f64::to_radians);
                let reading = servo_kinematics::fk(&q) * self.tool;
                if !arm_pose::location_matches(&r.location, &reading) {
                    self.drift.tool_mismatches += 1;
                }
                (reading, r.joints_deg)
            }
            ArmAnswer::Pose { w_h_g, joints_deg } => (w_h_g, joints_deg),
        };
        let model = self.pose_at(asked.tick_start_ns);
        let d = arm_pose::drift(&model, &reading);
        self.drift.add(asked.tick_start_ns, &d);
        // The model may be this far off by the next reading: the workspace box keeps the
        // drift of one reading's interval (and half again) in hand.
        self.limits
            .set_workspace_margin(self.drift.last_rate_m_s * self.where_period_s * 1.5);
        // Everything modelled moves by the same amount: the history (for the poses of earlier
        // images) and the set point corrections go on from.
        arm_pose::rebase(&mut self.history, &mut self.w_h_g, &d.motion);
        let sample = ArmReadingV1 {
            tick: asked.tick,
            time_ns: asked.tick_start_ns,
            w_h_g: PoseV1::from(&reading),
            joints_deg,
            drift: [d.m, d.rad],
        };
        if self.arm_readings.push(sample).is_err() {
            self.counters
                .arm_readings_dropped
                .fetch_add(1, Ordering::Relaxed);
        }
        true
    }

    /// The link, to read its counters once the loop has ended.
    pub fn link(&self) -> &L {
        &self.link
    }

    /// The link, to start ALTER on it before the loop runs.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The gripper's set point as the loop models it (start pose plus the corrections sent).
    pub fn gripper_pose(&self) -> Transform {
        self.w_h_g
    }

    /// The smallest joint-limit margin and `|theta5|` of the set points sent; `None` when the
    /// start pose had no joint solution and the arm's limits were not checked.
    pub fn arm_margins(&self) -> Option<ArmMargins> {
        self.guard.active().then(|| self.guard.margins_seen())
    }

    /// Where the arm really was at `t_ns`: the history holds each set point with the time it
    /// takes effect at the arm (the correction of a tick is applied at the next tick, and the
    /// arm follows with its lag), so the newest entry at or before `t_ns` is the arm's pose.
    fn pose_at(&self, t_ns: u64) -> Transform {
        let mut best = self.history[(self.history_next + HISTORY - 1) % HISTORY];
        for k in 1..=HISTORY {
            let e = self.history[(self.history_next + HISTORY - k) % HISTORY];
            best = e;
            if e.0 <= t_ns {
                break;
            }
        }
        best.1
    }

    /// Runs until `stop` is set or ALTER ends; ends ALTER on the way out. Returns how ALTER
    /// ended (clean also when `stop` ended it).
    pub fn run(&mut self, now_ns: impl Fn() -> u64) -> AlterEnd {
        let mut end = AlterEnd::Clean;
        // When the thread last stopped listening to the link (`None`: not yet).
        let mut deaf_from = None;
        while !self.stop.load(Ordering::Relaxed) {
            let from = now_ns();
            let deadline = wait_deadline(from, self.last_request_ns, self.tick_ns);
            let input = self.link.poll(deadline);
            let woke = now_ns();
            match input {
                LinkInput::Request {
                    tick,
                    received_ns,
                    late,
                } => {
                    self.wait = WaitEvidence {
                        deaf_from_ns: deaf_from.unwrap_or(from),
                        from_ns: from,
                        until_ns: deadline,
                    };
                    // Deaf from the read (or from the deadline, when that read came late).
                    deaf_from = Some(received_ns.min(deadline));
                    self.on_request(tick, received_ns, late, &now_ns);
                    continue;
                }
                _ => deaf_from = Some(woke.min(deadline)),
            }
            match input {
                LinkInput::Request { .. } => {}
                LinkInput::AlterEnded { code } => {
                    end = AlterEnd::from_code(code);
                    break;
                }
                LinkInput::LinkLost => {
                    end = AlterEnd::Lost;
                    break;
                }
                LinkInput::Idle | LinkInput::Other => {
                    // A line that stays silent after ALTER began (a dead peer, a link that
                    // cannot recover) is a lost link: report it rather than wait for ever.
                    if self
                        .last_request_ns
                        .is_some_and(|t| now_ns().saturating_sub(t) > self.silence_limit_ns)
                    {
                        self.counters.link_silent.store(1, Ordering::Relaxed);
                        end = AlterEnd::Lost;
                        break;
                    }
                }
            }
        }
        self.link.end_alter();
        end
    }
}

#[cfg(test)]
mod tests {
    use super::{IDLE_WAIT_NS, unwrap_tick, wait_deadline};

    const MS: u64 = 1_000_000;

    #[test]
    fn the_loop_wakes_on_its_own_deadline_before_the_request_is_due_then_in_slices() {
        let tick = 28 * MS;
        // Before the first request: long waits.
        assert_eq!(wait_deadline(5 * MS, None, tick), 5 * MS + IDLE_WAIT_NS);
        // The last request at 100 ms: the next is due at 128 ms; wake 3 ms before it.
        assert_eq!(wait_deadline(101 * MS, Some(100 * MS), tick), 125 * MS);
        // From there on, 1 ms slices until two ticks past it.
        assert_eq!(wait_deadline(125 * MS, Some(100 * MS), tick), 126 * MS);
        assert_eq!(wait_deadline(150 * MS, Some(100 * MS), tick), 151 * MS);
        // A silent link: long waits again.
        assert_eq!(
            wait_deadline(190 * MS, Some(100 * MS), tick),
            190 * MS + IDLE_WAIT_NS
        );
        // A 4 ms tick (RSI): a quarter of it ahead, slices of half a millisecond.
        assert_eq!(wait_deadline(MS, Some(MS), 4 * MS), 4 * MS);
        assert_eq!(wait_deadline(4 * MS, Some(MS), 4 * MS), 4 * MS + MS / 2);
    }

    #[test]
    fn the_wire_tick_is_unwrapped_past_65535() {
        let mut prev = None;
        let mut count = 0;
        for k in 0..200_000u64 {
            let wire = (k % 65_536) as u16;
            count = unwrap_tick(prev, count, wire);
            prev = Some(wire);
            assert_eq!(count, k);
        }
        // A repeated request (a retransmission) keeps its count.
        assert_eq!(unwrap_tick(Some(7), 65_543, 7), 65_543);
    }
}
