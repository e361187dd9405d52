//! What the real-time loop does with one request from the controller ([`RtLoop::run`] calls
//! `on_request` for each), in named steps: count it, follow the program, take the newest pose,
//! coast or hold, arm, bound the correction, reply, advance the gripper model, publish.
//!
//! On the real-time thread: never allocates, locks, blocks or panics (see [`super`]).

use std::sync::atomic::Ordering;

use servo_messages::{ControlTelemetryV1, PoseV1, telemetry_flags};

use super::{ARM_LAG_NS, AlterLink, HISTORY, RtLoop, unwrap_tick};
use crate::{WorldCorrection, arm_guard::ArmLimit, safety::GateVerdict};

impl<L: AlterLink> RtLoop<L> {
    /// One request, in the order its steps must run: count it (and take a missed reply back out
    /// of the model), follow the program's desired pose, take the newest pose sample, coast or
    /// hold without one, arm, bound the law's correction, reply, advance the model, publish.
    pub(super) fn on_request(
        &mut self,
        tick: u16,
        received_ns: u64,
        late: bool,
        now_ns: &impl Fn() -> u64,
    ) {
        let mut flags = self.count_request(tick, received_ns, late);
        let now_s = received_ns.saturating_sub(self.epoch_ns) as f64 * 1e-9;
        self.follow_program(now_s);
        let pose_capture_ns = self.take_pose(received_ns, now_s, &mut flags);
        self.coast_or_hold(received_ns, now_s, &mut flags);
        let share = self.arm_share(&mut flags);
        let out = self.bounded_correction(received_ns, now_s, share, &mut flags);
        let reply = self.reply(tick, received_ns, &out, now_ns);
        self.advance_model(&reply);
        self.publish(received_ns, pose_capture_ns, flags, &reply);
    }

    /// The request's tick, its period and whether the controller missed the last reply (then
    /// the model takes that reply back out); the telemetry flags it starts.
    fn count_request(&mut self, tick: u16, received_ns: u64, late: bool) -> u32 {
        self.tick_count = unwrap_tick(self.last_wire_tick, self.tick_count, tick);
        self.last_wire_tick = Some(tick);
        let reading = self.take_arm_reading();
        let c = &self.counters;
        c.requests.fetch_add(1, Ordering::Relaxed);
        if late {
            c.missed_replies.fetch_add(1, Ordering::Relaxed);
            // The controller applied nothing of the last reply: neither does the model.
            if let Some((i, before)) = self.last_step.take()
                && self.undo_missed
            {
                self.history[i].1 = before;
                self.w_h_g = before;
                self.link.last_missed();
            }
        }
        self.last_step = None;
        if let Some(last) = self.last_request_ns {
            let period = received_ns.saturating_sub(last);
            self.latency.record(
                self.metrics.tick_jitter,
                period.abs_diff(self.tick_ns).max(1),
            );
        }
        self.last_request_ns = Some(received_ns);
        let mut flags = if late { telemetry_flags::LATE } else { 0u32 };
        if reading {
            flags |= telemetry_flags::ARM_READING;
        }
        flags
    }

    /// The desired pose of the run's program, set in the core when the program steps.
    fn follow_program(&mut self, now_s: f64) {
        let step = self
            .scenario
            .step_times()
            .filter(|t| *t <= now_s)
            .fold(f64::NEG_INFINITY, f64::max);
        if step != self.last_desired_step {
            self.last_desired_step = step;
            let h_d = self.scenario.desired_at(now_s);
            self.core.set_desired(&h_d);
        }
    }

    /// The newest pose sample, when it is new: through the outlier gate into the core, with the
    /// gripper's pose at its capture. Its capture time when the core took it (else 0).
    fn take_pose(&mut self, received_ns: u64, now_s: f64, flags: &mut u32) -> u64 {
        let s = *self.poses.read();
        if Some((s.source_id, s.sequence)) == self.last_sample || s.publish_ns == 0 {
            return 0;
        }
        self.last_sample = Some((s.source_id, s.sequence));
        let c = &self.counters;
        if !s.is_ok() {
            c.poses_rejected_frames.fetch_add(1, Ordering::Relaxed);
            return 0;
        }
        let c_h_o = s.c_h_o.to_transform();
        match self.gate.check(&c_h_o, s.capture_ns) {
            GateVerdict::Accept => {}
            GateVerdict::Outlier => {
                *flags |= telemetry_flags::OUTLIER;
                c.outliers.fetch_add(1, Ordering::Relaxed);
                return 0;
            }
            GateVerdict::Confirming => return 0,
        }
        let w_h_g_cap = self.pose_at(s.capture_ns);
        let cap_s = s.capture_ns.saturating_sub(self.epoch_ns) as f64 * 1e-9;
        if !self.core.on_pose(&c_h_o, &w_h_g_cap, cap_s, now_s) {
            return 0;
        }
        *flags |= telemetry_flags::NEW_POSE;
        self.last_pose_ns = s.capture_ns;
        c.poses_used.fetch_add(1, Ordering::Relaxed);
        let err = servo_geometry::camera_motion(&c_h_o, self.core.desired());
        let (t, r) = servo_geometry::parts(&err);
        self.last_error = [t[0], t[1], t[2], r[0], r[1], r[2]];
        self.latency.record(
            self.metrics.pose_age,
            received_ns.saturating_sub(s.capture_ns).max(1),
        );
        self.latency.record(
            self.metrics.vision,
            s.publish_ns.saturating_sub(s.capture_ns).max(1),
        );
        self.latency.record(
            self.metrics.frame_transport,
            s.frame_receive_ns.saturating_sub(s.frame_publish_ns).max(1),
        );
        s.capture_ns
    }

    /// No fresh pose for the timeout: coast along the estimated motion while the core allows,
    /// then hold. Either way what it asks goes through the limits after.
    fn coast_or_hold(&mut self, received_ns: u64, now_s: f64, flags: &mut u32) {
        let c = &self.counters;
        let mut coasting = false;
        if received_ns.saturating_sub(self.last_pose_ns) > self.pose_timeout_ns {
            *flags |= telemetry_flags::HOLDING;
            c.holding_ticks.fetch_add(1, Ordering::Relaxed);
            coasting = self.core.no_fresh_pose(now_s);
        }
        if !coasting {
            self.coast_from_ns = None;
            return;
        }
        *flags |= telemetry_flags::COASTING;
        c.coasting_ticks.fetch_add(1, Ordering::Relaxed);
        let from = *self.coast_from_ns.get_or_insert_with(|| {
            c.coasts.fetch_add(1, Ordering::Relaxed);
            received_ns
        });
        let us = (received_ns.saturating_sub(from) + self.tick_ns) / 1000;
        c.longest_coast_us.fetch_max(us, Ordering::Relaxed);
    }

    /// Arming: the share of the law's correction that reaches the arm. The law starts from the
    /// present when the share rises from zero.
    fn arm_share(&mut self, flags: &mut u32) -> f64 {
        let fade = self.fade.step(self.arm_request.armed());
        if fade.started {
            self.core.reset();
        }
        if fade.share > 0.0 {
            *flags |= telemetry_flags::ARMED;
            self.counters.armed_ticks.fetch_add(1, Ordering::Relaxed);
        }
        fade.share
    }

    /// The law's correction times the arming share, through the step, change and box limits
    /// and the arm's own joint, singularity and orientation limits.
    fn bounded_correction(
        &mut self,
        received_ns: u64,
        now_s: f64,
        share: f64,
        flags: &mut u32,
    ) -> WorldCorrection {
        let c = &self.counters;
        let arm_now = self.pose_at(received_ns);
        let raw = self.core.tick(now_s, &arm_now);
        let asked = WorldCorrection {
            translation: raw.translation * share,
            rotation: raw.rotation * share,
        };
        let (out, limited) = self.limits.limit(&asked, &self.w_h_g);
        if limited.any() {
            *flags |= telemetry_flags::CLIPPED;
            c.clipped.fetch_add(1, Ordering::Relaxed);
        }
        if limited.change_limited {
            c.change_limited.fetch_add(1, Ordering::Relaxed);
        }
        if limited.workspace_clipped {
            c.cut_workspace.fetch_add(1, Ordering::Relaxed);
        }
        let (out, arm_limit) = self.guard.bound(&out, &self.w_h_g);
        if let Some(why) = arm_limit {
            // What is sent is what the next tick's change is measured from.
            self.limits.sent(&out);
            *flags |= telemetry_flags::ARM_LIMIT;
            let counter = match why {
                ArmLimit::JointLimit => &c.cut_joint_limit,
                ArmLimit::Singularity => &c.cut_singularity,
                ArmLimit::Orientation => &c.cut_orientation,
            };
            counter.fetch_add(1, Ordering::Relaxed);
        }
        out
    }

    /// The reply on the link, then a WHERE asked in the gap the reply leaves when one is due.
    fn reply(
        &mut self,
        tick: u16,
        received_ns: u64,
        out: &WorldCorrection,
        now_ns: &impl Fn() -> u64,
    ) -> Reply {
        let c = &self.counters;
        let sent = self.link.reply(tick, out);
        let reply_ns = now_ns();
        if sent.is_some() {
            c.replies.fetch_add(1, Ordering::Relaxed);
        } else {
            c.reply_failures.fetch_add(1, Ordering::Relaxed);
        }
        let tick_start_ns = received_ns.saturating_sub(self.request_wire_ns);
        if sent.is_some()
            && self
                .where_poll
                .after_reply(reply_ns, self.tick_count, tick_start_ns, received_ns)
                .is_some()
            && !self.link.ask_arm_pose()
        {
            self.where_poll.not_sent();
        }
        self.latency.record(
            self.metrics.reply,
            reply_ns.saturating_sub(received_ns).max(1),
        );
        // The model adds what the controller will make of the counts sent.
        let applied = sent.unwrap_or_default();
        c.max_step_um
            .fetch_max((applied.translation.norm() * 1e6) as u64, Ordering::Relaxed);
        c.max_step_urad
            .fetch_max((applied.rotation.norm() * 1e6) as u64, Ordering::Relaxed);
        Reply {
            sent: sent.is_some(),
            applied,
            reply_ns,
            tick_start_ns,
        }
    }

    /// The gripper model after the reply: this tick's correction is applied when the next tick
    /// begins, and the arm follows it with its lag.
    fn advance_model(&mut self, reply: &Reply) {
        let before = self.w_h_g;
        self.w_h_g = reply.applied.apply(&self.w_h_g);
        self.history[self.history_next] =
            (reply.tick_start_ns + self.tick_ns + ARM_LAG_NS, self.w_h_g);
        if reply.sent {
            self.last_step = Some((self.history_next, before));
        }
        self.history_next = (self.history_next + 1) % HISTORY;
    }

    /// The tick's telemetry record, and the link's counters every few ticks (full rings drop
    /// and count; nothing here waits).
    fn publish(&mut self, received_ns: u64, pose_capture_ns: u64, flags: u32, reply: &Reply) {
        let c = &self.counters;
        let v = reply.applied.as_vector();
        let record = ControlTelemetryV1 {
            tick: self.tick_count,
            request_ns: received_ns,
            reply_ns: reply.reply_ns,
            pose_capture_ns,
            error: self.last_error,
            correction: [v[0], v[1], v[2], v[3], v[4], v[5]],
            w_h_g: PoseV1::from(&self.w_h_g),
            flags,
            poses_used: c.poses_used.load(Ordering::Relaxed) as u32,
            arm_drift: self.drift.last,
            deaf_from_ns: self.wait.deaf_from_ns,
            wait_from_ns: self.wait.from_ns,
            wait_until_ns: self.wait.until_ns,
        };
        if self.telemetry.push(record).is_err() {
            c.telemetry_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if self.tick_count.is_multiple_of(self.link_counters_every) {
            let mut lc = self.link.counters();
            lc.tick = self.tick_count;
            // A full queue (the IPC thread stalled) drops this copy; the next one has the totals.
            let _ = self.link_counters.push(lc);
        }
    }
}

/// What one reply did.
struct Reply {
    /// The link took the reply.
    sent: bool,
    /// What the controller will make of the counts sent (zero when none went).
    applied: WorldCorrection,
    /// When the reply was written.
    reply_ns: u64,
    /// When the request's tick began (its reception less its time on the wire).
    tick_start_ns: u64,
}
