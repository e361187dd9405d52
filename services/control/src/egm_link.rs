//! ABB EGM as the real-time loop's link ([`AlterLink`]): `servo-egm`'s [`UdpHost`] listening
//! where the controller's UCdevice sends, in position guidance (`EGMRunPose`).
//!
//! - **Requests.** Every `EgmRobot` is a request; its tick is the number of EGM cycles since
//!   the first one (the header seqno's growth), so it advances by one per cycle and jumps over
//!   cycles never seen. EGM reports no late replies: a target that comes late is simply used a
//!   cycle later, so no request says the previous reply missed (the reply latency histogram and
//!   the simulator's count say how often that happened).
//! - **Replies.** Each `EgmSensor` carries an absolute pose target: the start pose (the first
//!   request's feedBack) with every correction so far applied, position in mm and orientation
//!   as a quaternion, in the configured correction frame (BASE: base coordinates; TOOL: the
//!   start pose's frame, `start⁻¹ · target`). The controller keeps the last target while none
//!   comes, so a late reply loses nothing.
//! - **Path correction** (`link.egm.mode = "path-correction"`, every 48 ms): the robot runs
//!   its RAPID path (`EGMMoveL`) and each reply is an `EgmSensorPathCorr`: the translation
//!   corrected so far, in mm along the start pose's axes (the sensor frame of `EGMActMove`).
//!   Rotations cannot be corrected this way: [`AlterLink::reply`] sends and returns the
//!   translation only, so that control's model holds what the arm does. The path's own motion
//!   reaches control through the feedBack readings, as any drift does.
//! - **The arm's pose.** Every `EgmRobot` carries the actual pose (feedBack, in base
//!   coordinates whatever the correction frame): after an ask
//!   (every `link.where_period_s`, [`crate::arm_pose::WherePoll::in_requests`]) the next
//!   request's pose is handed to the loop as a reading, with feedBack's joints.
//! - **The end.** When a request says mciState STOPPED or ERROR after EGM ran, EGM is over:
//!   cleanly (code 0) while RAPID still runs (EGMStop, `\CondTime` reached), code 1 when RAPID
//!   stopped too (the comm timeout's `ERR_UDPUC_COMM`, or an error).
//! - **Counters** ([`LinkCountersV1`]): requests and replies are the host's; `duplicates`
//!   repeated seqnos, `out_of_sequence` older seqnos and gaps, `protocol_errors` unreadable
//!   datagrams and socket errors, `alter_ends` the stops seen.
//!
//! Real time: after [`EgmLink::bind`] the real-time thread must never allocate, block (but
//! the receive with its deadline) or panic, and nothing here does: the host's buffers and its
//! prost messages are made once (servo-egm's `tests/no_alloc.rs`, and the test below).

use nalgebra::Vector3;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use servo_config::link::{EgmFrame, EgmMode};
use servo_egm::udp_host::link::{
    LinkState, Polled, first_request, host_link_counters, listen_addr,
};
use servo_egm::{DriverError, MciState, PathCorr, PoseTarget, RapidExecState, Request, UdpHost};
use servo_geometry::Transform;
use servo_messages::LinkCountersV1;

use crate::{
    WorldCorrection,
    rt_loop::{AlterLink, ArmAnswer, LinkInput},
};

/// EGM's position (mm) and quaternion (w x y z) as a transform (metres); `None` for a zero
/// quaternion.
pub fn egm_to_transform(pos: &[f64; 3], q: &[f64; 4]) -> Option<Transform> {
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    let n = quat.norm();
    if !(n.is_finite() && n > 1e-9) {
        return None;
    }
    Some(Transform::from_parts(
        Translation3::new(pos[0] * 1e-3, pos[1] * 1e-3, pos[2] * 1e-3),
        UnitQuaternion::from_quaternion(quat),
    ))
}

/// A transform as EGM's pose target (mm, quaternion w x y z).
pub fn transform_to_target(h: &Transform) -> PoseTarget {
    let t = h.translation.vector * 1e3;
    let q = h.rotation.quaternion();
    PoseTarget {
        pos_mm: [t.x, t.y, t.z],
        orient: [q.w, q.i, q.j, q.k],
    }
}

/// Path correction's offset for `target` (the start pose moved by the corrections so far):
/// its translation from `start`, mm along the start pose's axes. The age is 0: the offset is
/// the loop's newest, made for this cycle.
pub fn path_correction(start: &Transform, target: &Transform) -> PathCorr {
    let d: Vector3<f64> =
        start.rotation.inverse() * (target.translation.vector - start.translation.vector) * 1e3;
    PathCorr {
        pos_mm: [d.x, d.y, d.z],
        age_ms: 0,
    }
}

/// The host's end of EGM, as the loop's link.
#[derive(Debug)]
pub struct EgmLink {
    host: UdpHost,
    mode: EgmMode,
    frame: EgmFrame,
    /// The pose targets are relative to (the first request's feedBack).
    start: Transform,
    /// Where the targets sent so far put the arm.
    target: Transform,
    first_seqno: Option<u32>,
    /// The newest request's feedBack pose and joints, the requests and the asks for the pose.
    arm: LinkState<Transform>,
    running_seen: bool,
    ended: bool,
    stops: u64,
}

impl EgmLink {
    /// Binds `link.egm.listen`. Not real-time: before the loop.
    pub fn bind(cfg: &servo_config::link::EgmSection) -> anyhow::Result<Self> {
        let listen = listen_addr("link.egm.listen", &cfg.listen).map_err(anyhow::Error::msg)?;
        Ok(Self {
            host: UdpHost::bind(listen)?,
            mode: cfg.mode,
            frame: cfg.frame,
            start: Transform::identity(),
            target: Transform::identity(),
            first_seqno: None,
            arm: LinkState::new(Transform::identity()),
            running_seen: false,
            ended: false,
            stops: 0,
        })
    }

    /// The address listened on (the port chosen when 0 was asked).
    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.host.local_addr()
    }

    fn send(&mut self, target: &Transform) -> Result<u32, DriverError> {
        if self.mode == EgmMode::PathCorrection {
            return self
                .host
                .reply_path_corr(&path_correction(&self.start, target));
        }
        let in_frame = match self.frame {
            EgmFrame::Base => *target,
            EgmFrame::Tool => self.start.inverse() * target,
        };
        self.host.reply_pose(&transform_to_target(&in_frame), None)
    }

    /// Waits for the controller's first request until `deadline_ns`, takes its feedBack pose as
    /// the start pose and answers it with that pose: returns it and when it came.
    pub fn start(&mut self, deadline_ns: u64) -> anyhow::Result<(Transform, u64)> {
        let Some(r) = first_request(&mut self.host, deadline_ns)? else {
            anyhow::bail!(
                "no EgmRobot from the EGM controller on {} before the deadline: is EGMRunPose running, and the UCdevice's remote address and port this address?",
                self.local_addr().map(|a| a.to_string()).unwrap_or_default()
            )
        };
        let Some((p, q)) = r.robot.feedback_pose() else {
            anyhow::bail!(
                "the first EgmRobot (seqno {}) has no feedBack cartesian pos and orient: is EGM set up with \\Pose (EGMSetupUC) and EGMActPose?",
                r.seqno
            );
        };
        let start = egm_to_transform(p, q).ok_or_else(|| {
            anyhow::anyhow!("the first EgmRobot's feedBack orientation is a zero quaternion")
        })?;
        self.start = start;
        self.take(&r);
        self.first_seqno = Some(r.seqno);
        self.target = start;
        self.send(&start)?;
        Ok((start, r.received_ns))
    }

    /// Takes a fresh request in: the newest pose and joints.
    fn take(&mut self, r: &Request) {
        self.arm.take(
            r.robot
                .feedback_pose()
                .and_then(|(p, q)| egm_to_transform(p, q)),
            r.robot.feedback_joints().map(|j| j.six()),
        );
    }

    /// The host's counters, for `control-summary.json`.
    pub fn summary_counters(&self) -> servo_report::HostLinkCounters {
        servo_report::HostLinkCounters {
            alter_ends: self.stops,
            ..host_link_counters(
                self.host.counters(),
                self.host.host_counters().exchange,
                self.arm.io_errors,
            )
        }
    }
}

impl AlterLink for EgmLink {
    fn poll(&mut self, deadline_ns: u64) -> LinkInput {
        if self.ended {
            return LinkInput::Idle;
        }
        let r = match self.arm.poll(&mut self.host, deadline_ns) {
            Polled::Request(r) => r,
            Polled::Idle => return LinkInput::Idle,
            Polled::Unreadable => return LinkInput::Other,
            Polled::Lost => return LinkInput::LinkLost,
        };
        self.take(&r);
        match r.robot.mci_state {
            Some(MciState::Running) => self.running_seen = true,
            Some(MciState::Stopped | MciState::Error) if self.running_seen => {
                self.ended = true;
                self.stops += 1;
                let clean = r.robot.mci_state == Some(MciState::Stopped)
                    && r.robot.rapid_exec_state != Some(RapidExecState::Stopped);
                return LinkInput::AlterEnded {
                    code: u16::from(!clean),
                };
            }
            _ => {}
        }
        let first = *self.first_seqno.get_or_insert(r.seqno);
        LinkInput::Request {
            tick: (r.seqno.wrapping_sub(first) % 65_536) as u16,
            received_ns: r.received_ns,
            late: false,
        }
    }

    fn reply(&mut self, _tick: u16, c: &WorldCorrection) -> Option<WorldCorrection> {
        let c = match self.mode {
            EgmMode::Pose => *c,
            // Path correction moves the path, it cannot turn the tool.
            EgmMode::PathCorrection => WorldCorrection {
                translation: c.translation,
                rotation: Vector3::zeros(),
            },
        };
        let next = c.apply(&self.target);
        self.send(&next).ok()?;
        self.target = next;
        Some(c)
    }

    fn end_alter(&mut self) {
        // EGM ends on the controller's side (EGMStop, or its comm timeout once we stop
        // answering).
    }

    fn arm_answer(&mut self) -> Option<ArmAnswer> {
        self.arm
            .answer()
            .map(|(w_h_g, joints_deg)| ArmAnswer::Pose { w_h_g, joints_deg })
    }

    fn ask_arm_pose(&mut self) -> bool {
        self.arm.ask()
    }

    fn last_missed(&mut self) {
        // Never asked: EGM keeps the newest target, and a late one is used a cycle later.
    }

    fn counters(&self) -> LinkCountersV1 {
        self.summary_counters().live(0)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use servo_egm::{CartesianPose, Header, MessageType, Motion, RobotMsg, RobotWriter};

    use super::*;

    #[test]
    fn egm_poses_and_transforms_round_trip() {
        let h = Transform::from_parts(
            Translation3::new(0.5, -0.02, 0.8),
            UnitQuaternion::from_euler_angles(3.0, -0.2, 0.5),
        );
        let t = transform_to_target(&h);
        let back = egm_to_transform(&t.pos_mm, &t.orient).unwrap();
        assert!((back.translation.vector - h.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&h.rotation) < 1e-12);
        assert!(egm_to_transform(&[0.0; 3], &[0.0; 4]).is_none());
    }

    /// A controller of the test's own on a plain socket.
    fn robot(
        w: &mut RobotWriter,
        sock: &std::net::UdpSocket,
        to: std::net::SocketAddr,
        seqno: u32,
        mci: MciState,
        buf: &mut [u8],
    ) {
        let m = RobotMsg {
            header: Header {
                seqno: Some(seqno),
                tm: Some(4 * seqno),
                mtype: MessageType::Data,
            },
            feedback: Some(Motion {
                joints: servo_egm::Joints::from_slice(&[0.0, -90.0, 90.0, 0.0, 90.0, 0.0]),
                cartesian: Some(CartesianPose {
                    pos: Some([500.0, 0.0, 800.0]),
                    orient: Some([0.0, 1.0, 0.0, 0.0]),
                    euler: None,
                }),
                time: None,
            }),
            mci_state: Some(mci),
            rapid_exec_state: Some(RapidExecState::Stopped),
            ..Default::default()
        };
        let n = w.write(&m, buf).unwrap();
        sock.send_to(&buf[..n], to).unwrap();
    }

    /// The link bound on loopback, its address, and the test's controller socket (reads time
    /// out after a second).
    fn bound(
        cfg: &servo_config::link::EgmSection,
    ) -> (EgmLink, std::net::SocketAddr, std::net::UdpSocket) {
        let link = EgmLink::bind(cfg).unwrap();
        let to = link.local_addr().unwrap();
        let ctl = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        ctl.set_read_timeout(Some(std::time::Duration::from_secs(1)))
            .unwrap();
        (link, to, ctl)
    }

    fn run(frame: EgmFrame) -> Vec<PoseTarget> {
        use servo_alloc_count::allocations;
        let cfg = servo_config::link::EgmSection {
            frame,
            ..Default::default()
        };
        let (mut link, to, ctl) = bound(&cfg);
        let mut w = RobotWriter::new();
        let mut buf = [0u8; 1024];
        let mut targets = vec![];
        let read = |ctl: &std::net::UdpSocket, targets: &mut Vec<PoseTarget>| {
            let mut b = [0u8; 1024];
            let n = ctl.recv(&mut b).unwrap();
            let s = servo_egm::parse_sensor(&b[..n]).unwrap();
            let c = s.planned.unwrap().cartesian.unwrap();
            targets.push(PoseTarget {
                pos_mm: c.pos.unwrap(),
                orient: c.orient.unwrap(),
            });
        };
        robot(&mut w, &ctl, to, 7, MciState::Running, &mut buf);
        let (start, _) = link
            .start(servo_rt::monotonic_ns() + 1_000_000_000)
            .unwrap();
        assert!((start.translation.vector.x - 0.5).abs() < 1e-9);
        read(&ctl, &mut targets);
        let step = WorldCorrection {
            translation: Vector3::new(0.0001, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let mut got = [0u8; 1024];
        let before = allocations();
        for k in 1..=100u32 {
            robot(&mut w, &ctl, to, 7 + k, MciState::Running, &mut buf);
            match link.poll(servo_rt::monotonic_ns() + 1_000_000_000) {
                LinkInput::Request { tick, late, .. } => {
                    assert_eq!(u32::from(tick), k);
                    assert!(!late);
                }
                other => panic!("{other:?}"),
            }
            assert!(link.reply(k as u16, &step).is_some());
            let _ = ctl.recv(&mut got).unwrap();
        }
        assert_eq!(allocations(), before, "the EGM link allocated");
        robot(&mut w, &ctl, to, 108, MciState::Running, &mut buf);
        link.poll(servo_rt::monotonic_ns() + 1_000_000_000);
        link.reply(101, &step).unwrap();
        read(&ctl, &mut targets);
        // EGM stopped with RAPID stopped: the end, not clean.
        robot(&mut w, &ctl, to, 109, MciState::Stopped, &mut buf);
        assert_eq!(
            link.poll(servo_rt::monotonic_ns() + 1_000_000_000),
            LinkInput::AlterEnded { code: 1 }
        );
        let c = link.summary_counters();
        assert_eq!((c.requests, c.replies, c.alter_ends), (103, 102, 1));
        targets
    }

    #[test]
    fn requests_and_absolute_targets_without_allocating_and_the_stop() {
        // 101 steps of 0.1 mm along the base's x.
        let t = run(EgmFrame::Base);
        assert_eq!(t[0].pos_mm, [500.0, 0.0, 800.0]);
        assert!((t[1].pos_mm[0] - 510.1).abs() < 1e-6, "{:?}", t[1]);
        // In the tool frame (turned 180 degrees about x) the start is the origin, and the
        // base's x is the tool's x.
        let t = run(EgmFrame::Tool);
        assert!(t[0].pos_mm.iter().all(|v| v.abs() < 1e-9), "{:?}", t[0]);
        assert!((t[0].orient[0].abs() - 1.0).abs() < 1e-9);
        assert!((t[1].pos_mm[0] - 10.1).abs() < 1e-6, "{:?}", t[1]);
    }

    /// The start pose of [`robot`]: (500, 0, 800) mm, turned 180 degrees about x.
    fn start_pose() -> Transform {
        egm_to_transform(&[500.0, 0.0, 800.0], &[0.0, 1.0, 0.0, 0.0]).unwrap()
    }

    #[test]
    fn the_path_offset_is_the_translation_along_the_start_pose_axes() {
        let s = start_pose();
        let moved = WorldCorrection {
            translation: Vector3::new(0.001, 0.002, 0.003),
            rotation: Vector3::zeros(),
        }
        .apply(&s);
        let c = path_correction(&s, &moved);
        // Turned about x: the base's y and z are the tool's -y and -z.
        for (got, want) in c.pos_mm.iter().zip([1.0, -2.0, -3.0]) {
            assert!((got - want).abs() < 1e-9, "{:?}", c.pos_mm);
        }
        assert_eq!(path_correction(&s, &s).pos_mm, [0.0; 3]);
    }

    #[test]
    fn path_correction_sends_translation_only_and_says_so() {
        use servo_egm::{Inbound, parse_inbound};
        let cfg = servo_config::link::EgmSection {
            mode: EgmMode::PathCorrection,
            cycle_ms: servo_config::link::EGM_PATH_CORRECTION_MS,
            ..Default::default()
        };
        let (mut link, to, ctl) = bound(&cfg);
        let mut w = RobotWriter::new();
        let mut buf = [0u8; 1024];
        let read = |ctl: &std::net::UdpSocket| {
            let mut b = [0u8; 1024];
            let n = ctl.recv(&mut b).unwrap();
            match parse_inbound(&b[..n]).unwrap() {
                Inbound::PathCorrection(p) => p.path_corr.expect("a correction"),
                other => panic!("not a path correction: {other:?}"),
            }
        };
        robot(&mut w, &ctl, to, 1, MciState::Running, &mut buf);
        link.start(servo_rt::monotonic_ns() + 1_000_000_000)
            .unwrap();
        assert_eq!(read(&ctl).pos_mm, [0.0; 3], "the start: no offset");
        let step = WorldCorrection {
            translation: Vector3::new(0.0, 0.0005, 0.0),
            rotation: Vector3::new(0.0, 0.0, 0.01),
        };
        for k in 2..=5u32 {
            robot(&mut w, &ctl, to, k, MciState::Running, &mut buf);
            assert!(matches!(
                link.poll(servo_rt::monotonic_ns() + 1_000_000_000),
                LinkInput::Request { .. }
            ));
            let sent = link.reply(k as u16, &step).unwrap();
            assert_eq!(sent.translation, step.translation);
            assert_eq!(
                sent.rotation,
                Vector3::zeros(),
                "no rotation in path correction"
            );
            let c = read(&ctl);
            let want = -0.5 * f64::from(k - 1);
            assert!((c.pos_mm[1] - want).abs() < 1e-9, "{k}: {:?}", c.pos_mm);
            assert!(c.pos_mm[0].abs() < 1e-9 && c.pos_mm[2].abs() < 1e-9);
        }
    }
}
