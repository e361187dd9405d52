//! The host's hot path does not allocate: after construction, a thousand cycles (the
//! controller's `EgmRobot` written and read, the request classified, the `EgmSensor` reply
//! written and read back by the controller's side) and a hundred over UDP loopback through
//! [`UdpHost`] run with zero allocations under a counting global allocator. And the reasons
//! for the crate's own reader and for its reused prost messages: prost's decoding of
//! `EgmRobot` allocates; its encoding into a slice does not.

use std::net::UdpSocket;

use prost::Message;
use servo_alloc_count::{Counting, allocations_in};
use servo_egm::{
    CartesianPose, EgmHost, Header, Joints, MciState, MessageType, Motion, PathCorr, PoseTarget,
    RobotMsg, RobotWriter, UdpHost, msg, parse_inbound, parse_robot, parse_sensor,
};

#[global_allocator]
static A: Counting = Counting;

fn robot(seqno: u32, with_joints: bool) -> RobotMsg {
    let m = Motion {
        joints: if with_joints {
            Joints::from_slice(&[0.0, -90.0, 90.0, 0.0, 90.0, 0.0])
        } else {
            None
        },
        cartesian: Some(CartesianPose {
            pos: Some([500.0, 0.0, 800.0]),
            orient: Some([0.0, 0.0, 1.0, 0.0]),
            euler: None,
        }),
        time: None,
    };
    RobotMsg {
        header: Header {
            seqno: Some(seqno),
            tm: Some(4 * seqno),
            mtype: MessageType::Data,
        },
        feedback: Some(m),
        planned: Some(m),
        mci_state: Some(MciState::Running),
        mci_convergence_met: Some(false),
        ..Default::default()
    }
}

const T: PoseTarget = PoseTarget {
    pos_mm: [500.0, 0.0, 800.0],
    orient: [0.0, 0.0, 1.0, 0.0],
};

#[test]
fn host_cycles_do_not_allocate() {
    let mut host = EgmHost::new();
    let mut w = RobotWriter::new();
    let mut to_host = [0u8; 1024];
    let mut to_ctl = [0u8; 1024];
    let mut cycle = |k: u32, host: &mut EgmHost| {
        // Joints in some messages and not in others: the writer keeps its vectors.
        let n = w
            .write(&robot(k, !k.is_multiple_of(3)), &mut to_host)
            .unwrap();
        let req = host.on_datagram(u64::from(k), &to_host[..n]).unwrap();
        assert_eq!(
            parse_robot(&to_host[..n]).unwrap().header.seqno,
            Some(req.seqno)
        );
        let speed = [0.1 * k as f64, 0.0, 0.0, 0.0, 0.0, 0.0];
        let (seqno, m) = if k.is_multiple_of(2) {
            host.reply_pose(&T, Some(&speed), &mut to_ctl).unwrap()
        } else if k.is_multiple_of(5) {
            let c = PathCorr {
                pos_mm: [0.1, 0.0, 0.0],
                age_ms: 12,
            };
            host.reply_path_corr(&c, &mut to_ctl).unwrap()
        } else {
            host.reply_pose(&T, None, &mut to_ctl).unwrap()
        };
        assert_eq!(
            parse_inbound(&to_ctl[..m]).unwrap().header().seqno,
            Some(seqno)
        );
    };
    cycle(0, &mut host);
    cycle(1, &mut host);
    cycle(2, &mut host);
    let n = allocations_in(|| {
        for k in 3..1003 {
            cycle(k, &mut host);
        }
    });
    assert_eq!(n, 0, "allocations in 1000 host cycles");
    assert_eq!(host.counters().exchange.replies, 1003);
}

#[test]
fn udp_host_recv_and_reply_do_not_allocate() {
    let mut host = UdpHost::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = host.local_addr().unwrap();
    let ctl = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut w = RobotWriter::new();
    let mut out = vec![0u8; 1024];
    let mut back = vec![0u8; 1024];
    let mut cycle = |k: u32, host: &mut UdpHost| {
        let n = w.write(&robot(k, true), &mut out).unwrap();
        ctl.send_to(&out[..n], addr).unwrap();
        let deadline = servo_rt::monotonic_ns() + 2_000_000_000;
        let req = host.recv(deadline).unwrap().expect("request within 2 s");
        assert_eq!(req.seqno, k);
        host.reply_pose(&T, None).unwrap();
        let (m, _) = ctl.recv_from(&mut back).unwrap();
        assert_eq!(parse_sensor(&back[..m]).unwrap().header.seqno, Some(k));
    };
    cycle(0, &mut host);
    let n = allocations_in(|| {
        for k in 1..101 {
            cycle(k, &mut host);
        }
        // A deadline reached with nothing to read does not allocate either.
        assert!(
            host.recv(servo_rt::monotonic_ns() + 1_000_000)
                .unwrap()
                .is_none()
        );
    });
    assert_eq!(n, 0, "allocations in 100 UDP cycles");
    assert_eq!(host.counters().sent, 101);
}

/// Pins the reason for `servo_egm::wire`: prost's decoding of an `EgmRobot` with joints
/// allocates (its repeated fields are `Vec`s, its sub-messages boxed in `Option`s of owned
/// values). If a prost release stops allocating here, it could replace the reader.
#[test]
fn prost_decoding_allocates_and_encoding_into_a_slice_does_not() {
    let mut buf = [0u8; 1024];
    let n = RobotWriter::new().write(&robot(1, true), &mut buf).unwrap();
    let mut decoded = None;
    let allocs = allocations_in(|| {
        decoded = Some(msg::EgmRobot::decode(&buf[..n]).unwrap());
    });
    assert!(decoded.unwrap().feed_back.is_some());
    assert!(allocs > 0, "prost's decoding no longer allocates");
    // A message without Vec fields (a pose target without speedRef), encoded into a slice.
    let m = msg::EgmSensor {
        header: Some(msg::EgmHeader::correction(1, 4)),
        planned: Some(msg::EgmPlanned {
            cartesian: Some(msg::EgmPose::new(
                [1.0, 2.0, 3.0],
                msg::EgmQuaternion::from_wxyz(1.0, 0.0, 0.0, 0.0),
            )),
            ..Default::default()
        }),
        speed_ref: None,
    };
    let mut out = [0u8; 256];
    let allocs = allocations_in(|| {
        let mut s = &mut out[..];
        m.encode(&mut s).unwrap();
    });
    assert_eq!(allocs, 0, "prost's encoding into a slice allocated");
}
