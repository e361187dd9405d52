//! Unit tests of [`super`] (the simulated EGM controller).

use nalgebra::UnitQuaternion;
use servo_egm::{PathCorr, PoseTarget, SensorWriter, parse_robot};

use super::*;

fn cfg(mode: Mode, frame: CorrFrame) -> SimConfig {
    SimConfig {
        cycle_ms: 4,
        mode,
        frame,
        start: Frame::new(
            [500.0, 0.0, 800.0],
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        ),
        comm_timeout_ns: 40_000_000,
        follow: Follow {
            lp_filter_hz: 0.0,
            pos_corr_gain: 1.0,
            ramp_in_s: 0.0,
            // 0.2 mm and 0.02 degree a cycle.
            max_mm_per_s: 50.0,
            max_deg_per_s: 5.0,
        },
        convergence_mm: 0.01,
        convergence_deg: 0.01,
        cond_time_s: None,
        seqno_start: 100,
        path: PathMove {
            move_mm: [0.0; 3],
            seconds: 0.0,
        },
    }
}

/// One cycle at `t`; the host answers the message with `target` (absolute, correction
/// frame) when given. Returns the outcome and the message the controller sent.
fn cycle(c: &mut Controller, target: Option<[f64; 3]>, t: &mut u64) -> (CycleOutcome, RobotMsg) {
    let mut buf = [0u8; 1024];
    let n = c.begin_cycle(*t, &mut buf).unwrap().expect("running");
    let robot = parse_robot(&buf[..n]).unwrap();
    c.mark_sent(*t);
    if let Some(p) = target {
        let q = robot.feedback.unwrap().cartesian.unwrap().orient.unwrap();
        let mut out = [0u8; 512];
        let seqno = robot.header.seqno.unwrap();
        let m = SensorWriter::new()
            .pose_target(
                seqno,
                0,
                &PoseTarget {
                    pos_mm: p,
                    orient: q,
                },
                None,
                &mut out,
            )
            .unwrap();
        assert_eq!(
            c.on_reply(&out[..m], *t + 300_000),
            ReplyOutcome::OnTime {
                latency_ns: 300_000
            }
        );
    }
    *t += 4_000_000;
    let o = c.end_cycle(*t).unwrap();
    let a = c.setpoint();
    c.set_reported(Reported {
        actual: a,
        joints: Some([1.0; 6]),
    });
    (o, robot)
}

#[test]
fn the_robot_message_carries_seqno_tm_pose_and_states() {
    let mut c = Controller::new(cfg(Mode::Pose, CorrFrame::Base));
    let mut t = 1_000_000_000;
    let (_, r0) = cycle(&mut c, None, &mut t);
    let (_, r1) = cycle(&mut c, None, &mut t);
    assert_eq!((r0.header.seqno, r1.header.seqno), (Some(100), Some(101)));
    assert_eq!((r0.header.tm, r1.header.tm), (Some(0), Some(4)));
    assert_eq!(
        r0.feedback.unwrap().cartesian.unwrap().pos,
        Some([500.0, 0.0, 800.0])
    );
    assert_eq!(r1.feedback.unwrap().joints.unwrap().as_slice(), &[1.0; 6]);
    assert_eq!(r0.motor_state, Some(MotorState::On));
    assert_eq!(r0.mci_state, Some(MciState::Running));
    assert_eq!(r0.rapid_exec_state, Some(RapidExecState::Running));
    assert_eq!(
        r1.mci_convergence_met,
        Some(true),
        "at the start, no target: converged"
    );
}

#[test]
fn targets_are_followed_at_the_speed_limit_and_convergence_is_reported() {
    let mut c = Controller::new(cfg(Mode::Pose, CorrFrame::Base));
    let mut t = 0;
    let goal = [501.0, 0.0, 800.0];
    let mut xs = vec![];
    for _ in 0..8 {
        let (_, r) = cycle(&mut c, Some(goal), &mut t);
        xs.push(r.feedback.unwrap().cartesian.unwrap().pos.unwrap()[0]);
    }
    for w in xs.windows(2) {
        assert!(w[1] - w[0] <= 0.2 + 1e-9, "{xs:?}");
    }
    assert!((c.setpoint().p.x - 501.0).abs() < 1e-9);
    let (o, _) = cycle(&mut c, Some(goal), &mut t);
    assert!(o.converged);
    let (_, r) = cycle(&mut c, Some(goal), &mut t);
    assert_eq!(r.mci_convergence_met, Some(true));
    assert_eq!(c.counters().limited, 5, "1 mm at 0.2 mm a cycle");
}

#[test]
fn the_comm_timeout_keeps_the_last_target_then_stops_egm_and_the_motion() {
    let mut c = Controller::new(cfg(Mode::Pose, CorrFrame::Base));
    let mut t = 0;
    cycle(&mut c, Some([500.5, 0.0, 800.0]), &mut t);
    // Silent from here: the robot goes on to the last target while the timeout runs.
    for _ in 0..5 {
        let (o, _) = cycle(&mut c, None, &mut t);
        assert!(o.stopped.is_none());
    }
    assert!((c.setpoint().p.x - 500.5).abs() < 1e-9);
    let mut n = 5;
    let stop = loop {
        let (o, _) = cycle(&mut c, None, &mut t);
        n += 1;
        if let Some(s) = o.stopped {
            break s;
        }
        assert!(n < 20);
    };
    // The last message was read at 0.3 ms: 40 ms later is within the eleventh cycle.
    assert!(
        matches!(stop, Stop::CommTimeout { cycle: 11, .. }),
        "{stop:?}"
    );
    let mut buf = [0u8; 1024];
    let n = c
        .begin_cycle(t, &mut buf)
        .unwrap()
        .expect("the last message");
    let r = parse_robot(&buf[..n]).unwrap();
    assert_eq!(r.mci_state, Some(MciState::Stopped));
    assert_eq!(r.rapid_exec_state, Some(RapidExecState::Stopped));
    assert_eq!(
        c.begin_cycle(t, &mut buf).unwrap(),
        None,
        "nothing after it"
    );
    assert_eq!(c.end_cycle(t), None);
    let k = c.counters();
    assert_eq!((k.on_time, k.late, k.no_reply), (1, 10, 10));
}

#[test]
fn late_unpaired_wrong_kind_and_bad_replies_are_told_apart() {
    let mut c = Controller::new(cfg(Mode::Pose, CorrFrame::Tool));
    let mut buf = [0u8; 1024];
    let mut out = [0u8; 512];
    let mut w = SensorWriter::new();
    // In the tool frame, the start pose is the identity.
    let here = PoseTarget {
        pos_mm: [0.0; 3],
        orient: [1.0, 0.0, 0.0, 0.0],
    };
    c.begin_cycle(0, &mut buf).unwrap();
    c.mark_sent(0);
    c.end_cycle(4_000_000);
    c.begin_cycle(4_000_000, &mut buf).unwrap();
    c.mark_sent(4_000_000);
    // The reply to message 100, 5 ms after it left.
    let m = w.pose_target(100, 0, &here, None, &mut out).unwrap();
    assert_eq!(
        c.on_reply(&out[..m], 5_000_000),
        ReplyOutcome::Late {
            seqno: 100,
            latency_ns: 5_000_000
        }
    );
    let m = w.pose_target(7, 0, &here, None, &mut out).unwrap();
    assert_eq!(c.on_reply(&out[..m], 5_000_001), ReplyOutcome::Unpaired);
    let m = w
        .path_correction(
            101,
            0,
            &PathCorr {
                pos_mm: [1.0, 0.0, 0.0],
                age_ms: 0,
            },
            &mut out,
        )
        .unwrap();
    assert_eq!(c.on_reply(&out[..m], 5_000_002), ReplyOutcome::WrongKind);
    assert!(matches!(
        c.on_reply(&[0x0a, 0x09], 5_000_003),
        ReplyOutcome::Invalid(_)
    ));
    // 2 mm along the tool's x: the start is turned about x, so x stays x.
    let two = PoseTarget {
        pos_mm: [2.0, 0.0, 0.0],
        orient: [1.0, 0.0, 0.0, 0.0],
    };
    let m = w.pose_target(101, 0, &two, None, &mut out).unwrap();
    assert!(matches!(
        c.on_reply(&out[..m], 5_000_004),
        ReplyOutcome::OnTime { .. }
    ));
    assert_eq!(c.on_reply(&out[..m], 5_000_005), ReplyOutcome::Duplicate);
    assert!((c.target().p - nalgebra::Vector3::new(502.0, 0.0, 800.0)).norm() < 1e-9);
    let o = c.end_cycle(8_000_000).unwrap();
    assert!(o.on_time);
    let k = c.counters();
    assert_eq!(
        (
            k.late_replies,
            k.unpaired,
            k.wrong_kind,
            k.invalid,
            k.duplicate
        ),
        (1, 1, 1, 1, 1)
    );
    assert_eq!((k.on_time, k.late, k.no_reply), (1, 1, 1));
}

#[test]
fn path_correction_offsets_the_programmed_path() {
    let mut cf = cfg(Mode::PathCorr, CorrFrame::Base);
    cf.cycle_ms = 48;
    cf.comm_timeout_ns = 1_000_000_000;
    cf.follow.max_mm_per_s = 1e9;
    cf.path = PathMove {
        move_mm: [0.0, 96.0, 0.0],
        seconds: 0.96,
    };
    let mut c = Controller::new(cf);
    let mut buf = [0u8; 1024];
    let mut out = [0u8; 512];
    let mut w = SensorWriter::new();
    let mut t = 0;
    for k in 0..10u32 {
        c.begin_cycle(t, &mut buf).unwrap();
        c.mark_sent(t);
        let corr = PathCorr {
            pos_mm: [0.0, 0.0, 1.0],
            age_ms: 10,
        };
        let m = w.path_correction(100 + k, 0, &corr, &mut out).unwrap();
        let r = c.on_reply(&out[..m], t + 1000);
        assert!(matches!(r, ReplyOutcome::OnTime { .. }), "{r:?}");
        t += 48_000_000;
        c.end_cycle(t).unwrap();
    }
    // Half the move (10 of 20 cycles), and the correction along the start tool's z,
    // which is the base's -z (the tool is turned 180 degrees about x).
    let p = c.setpoint().p;
    assert!(
        (p - nalgebra::Vector3::new(500.0, 48.0, 799.0)).norm() < 1e-9,
        "{p:?}"
    );
    // A pose target is the other mode's kind.
    let m = w
        .pose_target(
            200,
            0,
            &PoseTarget {
                pos_mm: [0.0; 3],
                orient: [1.0, 0.0, 0.0, 0.0],
            },
            None,
            &mut out,
        )
        .unwrap();
    c.begin_cycle(t, &mut buf).unwrap();
    assert_eq!(c.on_reply(&out[..m], t), ReplyOutcome::WrongKind);
}

#[test]
fn cond_time_ends_egm_run_pose_once_converged_long_enough() {
    let mut cf = cfg(Mode::Pose, CorrFrame::Base);
    cf.cond_time_s = Some(0.02);
    let mut c = Controller::new(cf);
    let mut t = 0;
    let mut n = 0;
    loop {
        let (o, _) = cycle(&mut c, Some([500.0, 0.0, 800.0]), &mut t);
        n += 1;
        if let Some(s) = o.stopped {
            assert!(matches!(s, Stop::Converged { .. }));
            break;
        }
        assert!(n < 20, "never ended");
    }
    assert!(n >= 5, "20 ms of convergence is 5 cycles, ended after {n}");
}
