//! The live page's [`Sink`]: turns the samples into the messages every open page gets (a frame
//! with its overlay about 15 times a second, the state ten times a second) and keeps what a page
//! opened late starts from. Runs on the tap thread; the server only forwards.

use std::{collections::VecDeque, sync::Arc};

use axum::body::Bytes;

use servo_messages::{
    ControlTelemetryV1, DotsV1, FrameHeaderV2, PoseSampleV1, PoseStatus, RobotStateV1, TruthV1,
    telemetry_flags as tf,
};
use servo_models::CameraModel;
use servo_scenario::Scenario;
use servo_supervisor::{LiveStatus, SystemStatus};

use crate::{
    frame::{Gray, Overlay, project_axes},
    hub::{FrameOut, Hub, Outgoing},
    state::{AlterState, Counters, Limits, Link, Newest, Point, State, Window},
    tap::Sink,
};

/// How the page sink is set up.
#[derive(Debug, Clone)]
pub struct PageSetup {
    pub camera: CameraModel,
    /// Length of the drawn target axes, metres.
    pub axis_m: f64,
    pub limits: Limits,
    pub scenario: Scenario,
    pub system: String,
    pub frames_per_s: f64,
    /// Frames are averaged down by this factor for the page.
    pub downscale: usize,
    pub jpeg_quality: i32,
}

struct Pending {
    header: FrameHeaderV2,
    gray: Gray,
    taken_ns: u64,
}

/// Wait at most this long for vision's dots of a frame before sending it with older ones.
const WAIT_FOR_DOTS_NS: u64 = 40_000_000;

pub struct PageSink {
    hub: Arc<Hub>,
    live: Arc<LiveStatus>,
    setup: PageSetup,
    next_frame_ns: u64,
    next_state_ns: u64,
    pending: Option<Pending>,
    poses: VecDeque<PoseSampleV1>,
    dots: VecDeque<DotsV1>,
    fresh: Vec<Point>,
    counters: Counters,
    link: Link,
    newest: Newest,
    last_flags: u32,
    /// Flags of any tick since the last state message (a one-tick CLIP still shows).
    recent_flags: u32,
    last_telemetry_ns: u64,
    last_truth: Option<(f64, f64)>,
    total: [f64; 6],
    reply: Window,
    pose_age: Window,
    vision: Window,
    image: Window,
}

impl std::fmt::Debug for PageSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PageSink")
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl PageSink {
    pub fn new(hub: Arc<Hub>, live: Arc<LiveStatus>, setup: PageSetup) -> Self {
        Self {
            hub,
            live,
            setup,
            next_frame_ns: 0,
            next_state_ns: 0,
            pending: None,
            poses: VecDeque::new(),
            dots: VecDeque::new(),
            fresh: Vec::new(),
            counters: Counters::default(),
            link: Link::default(),
            newest: Newest::default(),
            last_flags: 0,
            recent_flags: 0,
            last_telemetry_ns: 0,
            last_truth: None,
            total: [0.0; 6],
            reply: Window::new("reply", "request received to reply written (control)"),
            pose_age: Window::new("pose_age", "capture to the request that used the pose"),
            vision: Window::new("vision", "capture to pose published (camera and vision)"),
            image: Window::new("image", "capture to sent to the page (this server)"),
        }
    }

    fn send(&self, m: Outgoing) {
        // No page open: nothing to do.
        let _ = self.hub.tx.send(m);
    }

    fn emit_frame(&mut self, p: Pending, now_ns: u64) {
        let seq = p.header.sequence;
        let dots = self
            .dots
            .iter()
            .rev()
            .find(|d| d.frame_sequence == seq)
            .or(self.dots.back());
        let pose = self
            .poses
            .iter()
            .rev()
            .find(|s| s.frame_sequence == seq)
            .or(self.poses.back());
        let axes = pose.filter(|s| s.is_ok()).and_then(|s| {
            project_axes(
                &self.setup.camera,
                &s.c_h_o.to_transform(),
                self.setup.axis_m,
            )
        });
        let overlay = Overlay {
            frame: seq,
            width: p.header.width,
            height: p.header.height,
            vision_frame: dots.map(|d| d.frame_sequence),
            dots: dots.map(|d| d.points().to_vec()).unwrap_or_default(),
            ordered: dots.is_some_and(|d| d.ordered == 1),
            axes,
            rms_px: pose.filter(|s| s.is_ok()).map(|s| s.reprojection_rms_px),
            status: pose.map_or("no pose yet", |s| s.status().name()).into(),
        };
        let jpeg = match p.gray.jpeg(self.setup.jpeg_quality) {
            Ok(j) => j,
            Err(e) => {
                eprintln!("servo: live view: frame {seq}: {e:#}");
                return;
            }
        };
        let out = FrameOut {
            capture_ns: p.header.capture_ns,
            meta: serde_json::to_string(&overlay).unwrap_or_default().into(),
            jpeg: Bytes::from(jpeg),
        };
        self.image
            .add(now_ns, now_ns.saturating_sub(p.header.capture_ns));
        if let Ok(mut f) = self.hub.last_frame.lock() {
            *f = Some(out.clone());
        }
        self.send(Outgoing::Frame(out));
    }

    fn state(&mut self, now_ns: u64) -> State {
        let snap = self.live.get();
        let st = SystemStatus::from(&snap.status);
        let vision = st.processes.iter().find(|p| p.name == "vision");
        let vision_up = vision.is_some_and(|p| p.pid.is_some());
        let control_up = st.pid_of("control").is_some();
        let fresh_telemetry = self.last_telemetry_ns > 0
            && now_ns.saturating_sub(self.last_telemetry_ns) < 500_000_000;
        let (alter_state, alter) = match (&snap.ended, fresh_telemetry, self.counters.ticks) {
            (Some(why), _, _) => (AlterState::Ended, format!("ended: {why}")),
            (None, true, _) => (AlterState::Running, "running".into()),
            (None, false, 0) if snap.epoch_ns == 0 || control_up => {
                (AlterState::NotStarted, "not started".into())
            }
            (None, false, 0) => (
                AlterState::NotStarted,
                "not started: control is not running".into(),
            ),
            (None, false, _) if self.link.sim_alter_on == Some(false) => (
                AlterState::Ended,
                "ended: the simulated VAL II ended ALTER".into(),
            ),
            (None, false, _) => (
                AlterState::Silent,
                format!(
                    "no request for {:.1} s",
                    now_ns.saturating_sub(self.last_telemetry_ns) as f64 * 1e-9
                ),
            ),
        };
        let f = self.last_flags;
        let any = std::mem::take(&mut self.recent_flags) | f;
        let hold = f & tf::HOLDING != 0;
        let hold_reason = if !hold {
            String::new()
        } else if !vision_up {
            "vision is restarting: no poses".into()
        } else if let Some(why) = self.newest.pose_status.filter(|s| *s != PoseStatus::Ok) {
            format!("frames rejected: {}", why.name())
        } else {
            "no fresh pose within safety.pose_timeout_s".into()
        };
        self.counters.pose_samples = st.pose_samples;
        self.counters.rejected_frames = st.rejected_frames;
        self.link.missed_replies = self.counters.missed_replies;
        State {
            kind: "state",
            t_s: st.t_s,
            pages: self.hub.pages.load(std::sync::atomic::Ordering::Relaxed),
            system: self.setup.system.clone(),
            alter_state,
            alter,
            armed: f & tf::ARMED != 0,
            hold,
            hold_reason,
            clip: any & tf::CLIPPED != 0,
            outlier: any & tf::OUTLIER != 0,
            arm_limit: any & tf::ARM_LIMIT != 0,
            vision: if vision_up {
                "up".into()
            } else if snap.ended.is_some() {
                "down".into()
            } else {
                "restarting".into()
            },
            vision_restarts: vision.map_or(0, |p| p.restarts),
            truth: self.last_truth.is_some(),
            processes: st.processes,
            counters: self.counters,
            link: self.link,
            latency_ms: [&self.reply, &self.pose_age, &self.vision, &self.image]
                .iter()
                .map(|w| w.row(now_ns))
                .collect(),
            limits: self.setup.limits,
            newest: self.newest.clone(),
            points: std::mem::take(&mut self.fresh),
        }
    }
}

fn norm3(v: &[f64]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl Sink for PageSink {
    fn telemetry(&mut self, s: &ControlTelemetryV1) {
        let c = &self.counters;
        let f = s.flags;
        self.counters = Counters {
            ticks: c.ticks + 1,
            missed_replies: c.missed_replies + u64::from(f & tf::LATE != 0),
            hold_ticks: c.hold_ticks + u64::from(f & tf::HOLDING != 0),
            clip_ticks: c.clip_ticks + u64::from(f & tf::CLIPPED != 0),
            outlier_ticks: c.outlier_ticks + u64::from(f & tf::OUTLIER != 0),
            arm_limit_ticks: c.arm_limit_ticks + u64::from(f & tf::ARM_LIMIT != 0),
            ..*c
        };
        self.last_flags = f;
        self.recent_flags |= f;
        self.link.late_now = f & tf::LATE != 0;
        self.last_telemetry_ns = servo_rt::monotonic_ns();
        for (t, c) in self.total.iter_mut().zip(s.correction) {
            *t += c;
        }
        self.reply
            .add(s.reply_ns, s.reply_ns.saturating_sub(s.request_ns));
        if s.pose_capture_ns > 0 {
            self.pose_age
                .add(s.request_ns, s.request_ns.saturating_sub(s.pose_capture_ns));
        }
        // The distance from the desired pose (of the pose's capture), as the true error is.
        let epoch = self.live.get().epoch_ns;
        let cap_t = s.pose_capture_ns.saturating_sub(epoch) as f64 * 1e-9;
        let (dt, dr) =
            servo_geometry::error_distance(&s.error, &self.setup.scenario.desired_at(cap_t));
        let (err_mm, err_deg) = (dt * 1e3, dr.to_degrees());
        let (step_mm, step_deg) = (
            norm3(&s.correction[..3]) * 1e3,
            norm3(&s.correction[3..]).to_degrees(),
        );
        let (total_mm, total_deg) = (
            norm3(&self.total[..3]) * 1e3,
            norm3(&self.total[3..]).to_degrees(),
        );
        let t = s.request_ns.saturating_sub(epoch) as f64 * 1e-9;
        let truth = self.last_truth;
        self.fresh.push(Point(
            s.tick,
            t,
            err_mm,
            err_deg,
            truth.map(|t| t.0),
            truth.map(|t| t.1),
            step_mm,
            step_deg,
            total_mm,
            total_deg,
        ));
        if let Ok(mut series) = self.hub.series.lock() {
            series.push(*self.fresh.last().expect("just pushed"));
        }
        let n = &mut self.newest;
        n.err_mm = Some(err_mm);
        n.err_deg = Some(err_deg);
        n.true_mm = truth.map(|t| t.0);
        n.true_deg = truth.map(|t| t.1);
        n.step_mm = Some(step_mm);
        n.step_deg = Some(step_deg);
        n.total_mm = Some(total_mm);
        n.total_deg = Some(total_deg);
    }

    fn pose(&mut self, s: &PoseSampleV1) {
        if self.poses.len() == 32 {
            self.poses.pop_front();
        }
        self.poses.push_back(*s);
        self.vision
            .add(s.publish_ns, s.publish_ns.saturating_sub(s.capture_ns));
        self.newest.pose_status = Some(s.status());
        self.newest.dots_used = s.dots_used;
        self.newest.rms_px = s.is_ok().then_some(s.reprojection_rms_px);
    }

    fn dots(&mut self, s: &DotsV1) {
        if self.dots.len() == 16 {
            self.dots.pop_front();
        }
        self.dots.push_back(*s);
    }

    fn truth(&mut self, s: &TruthV1) {
        let epoch = self.live.get().epoch_ns;
        let t = s.capture_ns.saturating_sub(epoch) as f64 * 1e-9;
        let (dt, dr) =
            servo_geometry::distance(&self.setup.scenario.desired_at(t), &s.c_h_o.to_transform());
        self.last_truth = Some((dt * 1e3, dr.to_degrees()));
    }

    fn robot(&mut self, s: &RobotStateV1) {
        self.link.sim_alter_on = Some(s.alter_on == 1);
        self.link.sim_consecutive_misses = Some(s.consecutive_misses);
    }

    fn link(&mut self, s: &servo_messages::LinkCountersV1) {
        self.link.host = Some(*s);
    }

    fn wants_frame(&self, now_ns: u64) -> bool {
        self.pending.is_none() && now_ns >= self.next_frame_ns
    }

    fn frame(&mut self, h: &FrameHeaderV2, payload: &[u8], now_ns: u64) {
        self.counters.camera_dropped = h.dropped;
        let period = (1e9 / self.setup.frames_per_s) as u64;
        self.next_frame_ns = self.next_frame_ns.max(now_ns.saturating_sub(period)) + period;
        match Gray::from_frame(
            payload,
            h.width as usize,
            h.height as usize,
            h.stride as usize,
            self.setup.downscale,
        ) {
            Ok(gray) => {
                self.pending = Some(Pending {
                    header: *h,
                    gray,
                    taken_ns: now_ns,
                })
            }
            Err(e) => eprintln!("servo: live view: frame {}: {e:#}", h.sequence),
        }
    }

    fn busy(&self) -> bool {
        self.pending.is_some()
    }

    fn turn(&mut self, now_ns: u64) {
        if let Some(p) = &self.pending {
            let seq = p.header.sequence;
            let answered = self.dots.iter().any(|d| d.frame_sequence >= seq);
            if answered || now_ns.saturating_sub(p.taken_ns) > WAIT_FOR_DOTS_NS {
                let p = self.pending.take().expect("checked");
                self.emit_frame(p, now_ns);
            }
        }
        if now_ns >= self.next_state_ns {
            self.next_state_ns = now_ns + 100_000_000;
            let s = self.state(now_ns);
            let text: Arc<str> = serde_json::to_string(&s).unwrap_or_default().into();
            if let Ok(mut l) = self.hub.last_state.lock() {
                *l = Some(text.clone());
            }
            self.send(Outgoing::Text(text));
        }
    }
}
