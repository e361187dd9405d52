//! KUKA RSI as the real-time loop's link ([`AlterLink`]): `servo-rsi`'s [`UdpHost`] listening
//! where the controller's ETHERNET object sends.
//!
//! - **Requests.** Every `<Rob>` is a request; its tick is the number of RSI cycles since the
//!   first one (IPOC's growth over its step), so it advances by one per cycle and jumps over
//!   cycles never seen. The request says the previous reply missed its cycle when the
//!   controller's late-packet counter (`Delay D`) grew by more than the cycles we did not
//!   answer at all (never seen, or superseded by a newer one before we read them).
//! - **Replies.** RSI runs `RSI_ON(#ABSOLUTE)`: each `<Sen>` carries the whole correction from
//!   the start pose, `RKorr` X Y Z in mm and A B C in degrees (KUKA's Z-Y'-X'' angles), in the
//!   configured frame (BASE: translation in base coordinates, rotation on the left; TOOL: along
//!   the start pose's axes, rotation on the right). A late reply is not applied and, with
//!   HOLDON=1, the controller keeps the correction before it: [`AlterLink::last_missed`] takes
//!   the model back to it.
//! - **The arm's pose.** Every `<Rob>` carries the actual pose, `RIst`: after an ask (every
//!   `link.where_period_s`, [`crate::arm_pose::WherePoll::in_requests`]) the next request's
//!   `RIst` is handed to the loop as a reading, with `AIPos` as the joints when sent.
//! - **Counters** ([`LinkCountersV1`]): requests and replies are the host's; `late_replies` is
//!   what the controller counted late while we ran (its `Delay`), `missed_reported` the requests
//!   that said our previous reply missed; `duplicates` repeated IPOCs, `out_of_sequence` older
//!   IPOCs and gaps, `protocol_errors` unreadable datagrams.
//!
//! Real time: after [`RsiLink::new`] nothing allocates, blocks (but the receive with its
//! deadline) or panics.

use nalgebra::{Rotation3, Translation3, UnitQuaternion};
use servo_config::link::RsiFrame;
use servo_geometry::Transform;
use servo_messages::LinkCountersV1;
use servo_rsi::udp_host::link::{
    LinkState, Polled, first_request, host_link_counters, listen_addr,
};
use servo_rsi::{HostConfig, Pose, Request, UdpHost};

use crate::{
    WorldCorrection,
    rt_loop::{AlterLink, ArmAnswer, LinkInput},
};

/// A pose of RSI's (mm, degrees, Z-Y'-X'') as a transform (metres).
pub fn pose_to_transform(p: &Pose) -> Transform {
    let [a, b, c] = [p.a, p.b, p.c].map(f64::to_radians);
    // nalgebra's from_euler_angles(roll, pitch, yaw) is Rz(yaw) Ry(pitch) Rx(roll); KUKA's
    // A, B, C is Rz(A) Ry(B) Rx(C).
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(c, b, a));
    Transform::from_parts(Translation3::new(p.x * 1e-3, p.y * 1e-3, p.z * 1e-3), r)
}

/// A transform as RSI's X Y Z (mm) A B C (degrees).
pub fn transform_to_korr(h: &Transform) -> [f64; 6] {
    let (roll, pitch, yaw) = h.rotation.euler_angles();
    let t = h.translation.vector * 1e3;
    [
        t.x,
        t.y,
        t.z,
        yaw.to_degrees(),
        pitch.to_degrees(),
        roll.to_degrees(),
    ]
}

/// The absolute correction that takes `start` to `target` in `frame`.
pub fn korr_between(start: &Transform, target: &Transform, frame: RsiFrame) -> [f64; 6] {
    match frame {
        RsiFrame::Base => {
            let t = target.translation.vector - start.translation.vector;
            let r = target.rotation * start.rotation.inverse();
            transform_to_korr(&Transform::from_parts(Translation3::from(t), r))
        }
        RsiFrame::Tool => transform_to_korr(&(start.inverse() * target)),
    }
}

/// The host's end of RSI, as the loop's link.
#[derive(Debug)]
pub struct RsiLink {
    host: UdpHost,
    frame: RsiFrame,
    ipoc_step: u64,
    /// The pose corrections are relative to (the first request's `RIst`).
    start: Transform,
    /// Where the corrections sent so far put the arm, and where it was before the last one.
    target: Transform,
    before: Transform,
    first_ipoc: Option<u64>,
    last_delay: Option<u64>,
    /// Fresh requests superseded before the last poll (they were never answered).
    superseded_seen: u64,
    /// The newest request's `RIst` and `AIPos`, the requests and the asks for the pose.
    arm: LinkState<Transform>,
    missed_reported: u64,
}

impl RsiLink {
    /// Binds `listen` for the controller's cycle `cycle_ms`, replies of Type `sen_type`. Not
    /// real-time: before the loop.
    pub fn bind(cfg: &servo_config::link::RsiSection) -> anyhow::Result<Self> {
        let listen = listen_addr("link.rsi.listen", &cfg.listen).map_err(anyhow::Error::msg)?;
        let host = HostConfig::cartesian_of(&cfg.sen_type, cfg.cycle_ms, cfg.ipoc_step())?;
        let host = UdpHost::bind(listen, host)?;
        Ok(Self {
            host,
            frame: cfg.frame,
            ipoc_step: cfg.ipoc_step(),
            start: Transform::identity(),
            target: Transform::identity(),
            before: Transform::identity(),
            first_ipoc: None,
            last_delay: None,
            superseded_seen: 0,
            arm: LinkState::new(Transform::identity()),
            missed_reported: 0,
        })
    }

    /// The address listened on (the port chosen when 0 was asked).
    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.host.local_addr()
    }

    /// Waits for the controller's first request until `deadline_ns`, answers it with no
    /// correction, and takes its `RIst` as the start pose: returns it and when it came.
    pub fn start(&mut self, deadline_ns: u64) -> anyhow::Result<(Transform, u64)> {
        let Some(r) = first_request(&mut self.host, deadline_ns)? else {
            anyhow::bail!(
                "no <Rob> from the RSI controller on {} before the deadline: is RSI_MOVECORR running, and the ETHERNET object's IP_NUMBER and PORT this address?",
                self.local_addr().map(|a| a.to_string()).unwrap_or_default()
            )
        };
        self.take(&r);
        self.first_ipoc = Some(r.rob.ipoc);
        self.start = self.arm.pose;
        self.target = self.arm.pose;
        self.before = self.arm.pose;
        self.host.reply(&[0.0; 6])?;
        Ok((self.arm.pose, r.received_ns))
    }

    /// Takes a fresh request in: the newest pose; returns whether it says our previous reply
    /// missed its cycle.
    fn take(&mut self, r: &Request) -> bool {
        self.arm.take(
            Some(pose_to_transform(&r.rob.rist)),
            r.rob.aipos.map(|j| j.0),
        );
        // Cycles we never answered at all: never seen, or superseded before we read them.
        let gap = match r.sequence {
            servo_rsi::Sequence::Gap { missed } => missed,
            _ => 0,
        };
        let superseded = self.host.host_counters().exchange.superseded;
        let unanswered = gap + superseded.saturating_sub(self.superseded_seen);
        self.superseded_seen = superseded;
        let late = match (r.rob.delay, self.last_delay) {
            (Some(d), Some(p)) => d.saturating_sub(p) > unanswered,
            _ => false,
        };
        if let Some(d) = r.rob.delay {
            self.last_delay = Some(d);
        }
        late
    }

    /// The host's counters, for `control-summary.json`.
    pub fn summary_counters(&self) -> servo_report::HostLinkCounters {
        let c = self.host.host_counters();
        servo_report::HostLinkCounters {
            late_replies: c.controller_late_since_start(),
            missed_reported: self.missed_reported,
            ..host_link_counters(self.host.counters(), c.exchange, self.arm.io_errors)
        }
    }
}

impl AlterLink for RsiLink {
    fn poll(&mut self, deadline_ns: u64) -> LinkInput {
        let r = match self.arm.poll(&mut self.host, deadline_ns) {
            Polled::Request(r) => r,
            Polled::Idle => return LinkInput::Idle,
            Polled::Unreadable => return LinkInput::Other,
            Polled::Lost => return LinkInput::LinkLost,
        };
        let late = self.take(&r);
        if late {
            self.missed_reported += 1;
        }
        let first = *self.first_ipoc.get_or_insert(r.rob.ipoc);
        let cycles = r.rob.ipoc.saturating_sub(first) / self.ipoc_step.max(1);
        LinkInput::Request {
            tick: (cycles % 65_536) as u16,
            received_ns: r.received_ns,
            late,
        }
    }

    fn reply(&mut self, _tick: u16, c: &WorldCorrection) -> Option<WorldCorrection> {
        let next = c.apply(&self.target);
        let korr = korr_between(&self.start, &next, self.frame);
        self.host.reply(&korr).ok()?;
        self.before = self.target;
        self.target = next;
        Some(*c)
    }

    fn end_alter(&mut self) {
        // RSI ends on the controller's side (RSI_OFF, or its Timeout once we stop answering).
    }

    fn last_missed(&mut self) {
        self.target = self.before;
    }

    fn ask_arm_pose(&mut self) -> bool {
        self.arm.ask()
    }

    fn arm_answer(&mut self) -> Option<ArmAnswer> {
        let (w_h_g, joints_deg) = self.arm.answer()?;
        Some(ArmAnswer::Pose { w_h_g, joints_deg })
    }

    fn counters(&self) -> LinkCountersV1 {
        self.summary_counters().live(0)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    #[test]
    fn kuka_angles_and_frames_round_trip() {
        let p = Pose::from_array([500.0, -20.0, 800.0, 30.0, -10.0, 170.0]);
        let h = pose_to_transform(&p);
        let back = transform_to_korr(&h);
        for (a, b) in back.iter().zip(p.to_array()) {
            assert!((a - b).abs() < 1e-9, "{back:?}");
        }
        // A world-frame correction of 1 mm along x and 1 degree about z.
        let c = WorldCorrection {
            translation: Vector3::new(0.001, 0.0, 0.0),
            rotation: Vector3::new(0.0, 0.0, 1f64.to_radians()),
        };
        let next = c.apply(&h);
        let k = korr_between(&h, &next, RsiFrame::Base);
        assert!((k[0] - 1.0).abs() < 1e-9 && k[1].abs() < 1e-9 && k[2].abs() < 1e-9);
        assert!((k[3] - 1.0).abs() < 1e-9 && k[4].abs() < 1e-9 && k[5].abs() < 1e-9);
        // In the tool frame the same motion is along and about the tool's own axes.
        let k = korr_between(&h, &next, RsiFrame::Tool);
        let t = h.rotation.inverse() * Vector3::new(1.0, 0.0, 0.0);
        assert!((k[0] - t.x).abs() < 1e-9 && (k[1] - t.y).abs() < 1e-9);
    }

    /// A controller of the test's own on a plain socket: `<Rob>` with `delay`.
    fn rob(
        sock: &std::net::UdpSocket,
        to: std::net::SocketAddr,
        ipoc: u64,
        delay: u64,
        buf: &mut [u8],
    ) {
        let m = servo_rsi::RobMsg {
            ipoc,
            rist: Pose::from_array([500.0, 0.0, 800.0, 180.0, 0.0, 180.0]),
            delay: Some(delay),
            ..Default::default()
        };
        let n = servo_rsi::write_rob(&m, 4, buf).unwrap();
        sock.send_to(&buf[..n], to).unwrap();
    }

    #[test]
    fn requests_replies_and_late_cycles_without_allocating() {
        use servo_alloc_count::allocations;
        let cfg = servo_config::link::RsiSection::default();
        let mut link = RsiLink::bind(&cfg).unwrap();
        let to = link.local_addr().unwrap();
        let ctl = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        ctl.set_read_timeout(Some(std::time::Duration::from_secs(1)))
            .unwrap();
        let mut buf = [0u8; 1024];
        rob(&ctl, to, 1000, 0, &mut buf);
        let (start, _) = link
            .start(servo_rt::monotonic_ns() + 1_000_000_000)
            .unwrap();
        assert!((start.translation.vector.x - 0.5).abs() < 1e-9);
        let _ = ctl.recv(&mut buf).unwrap();
        let step = WorldCorrection {
            translation: Vector3::new(0.0001, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let before = allocations();
        let mut delay = 0;
        let mut late_seen = 0;
        for k in 1..=100u64 {
            // Cycle 50's reply is "late": the controller's Delay grows by one at the next.
            if k == 51 {
                delay += 1;
            }
            rob(&ctl, to, 1000 + 4 * k, delay, &mut buf);
            match link.poll(servo_rt::monotonic_ns() + 1_000_000_000) {
                LinkInput::Request { tick, late, .. } => {
                    assert_eq!(u64::from(tick), k);
                    late_seen += u64::from(late);
                    if late {
                        link.last_missed();
                    }
                }
                other => panic!("{other:?}"),
            }
            assert!(link.reply(k as u16, &step).is_some());
            let _ = ctl.recv(&mut buf).unwrap();
        }
        assert_eq!(allocations(), before, "the RSI link allocated");
        assert_eq!(late_seen, 1);
        // 100 steps of 0.1 mm, one of them taken back: 9.9 mm in the last reply.
        let n = ctl.recv_from(&mut buf);
        assert!(n.is_err(), "one reply per request");
        let c = link.summary_counters();
        assert_eq!(
            (c.requests, c.replies, c.late_replies, c.missed_reported),
            (101, 101, 1, 1)
        );
        let k = korr_between(&link.start, &link.target, RsiFrame::Base);
        assert!((k[0] - 9.9).abs() < 1e-6, "{k:?}");
    }
}
