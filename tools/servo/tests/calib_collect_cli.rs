//! `servo calib hand-eye --collect` against a running "system" that this test plays: it
//! publishes the arm's pose (the arm holding still at stations, then moving on) and pose samples
//! of the target on iceoryx2 under a prefix of its own; the command gathers the pairs, writes
//! them and recovers the hand-eye transform they were made with. The arm's pose comes as the
//! simulator gives it (`robot_state`, every 4 ms), or as control reads it from a real VAL II
//! (`arm_pose`, its WHERE readings, every 200 ms here).

use std::{process::Command, time::Duration};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use servo_messages::{ArmReadingV1, PoseSampleV1, PoseStatus, PoseV1, RobotStateV1, ipc};
use servo_rt::{PeriodicTimer, monotonic_ns};

fn iso(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2])),
    )
}

fn wire(x: &Isometry3<f64>) -> PoseV1 {
    let (t, r) = (x.translation.vector, x.rotation.scaled_axis());
    PoseV1 {
        translation: [t.x, t.y, t.z],
        rotation: [r.x, r.y, r.z],
    }
}

/// Where the arm's pose comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ArmSource {
    Simulator,
    Controller,
}

#[test]
fn collects_pairs_from_the_simulators_robot_state_and_calibrates() {
    collects_and_calibrates(ArmSource::Simulator);
}

#[test]
fn collects_pairs_from_the_controllers_where_readings_and_calibrates() {
    collects_and_calibrates(ArmSource::Controller);
}

fn collects_and_calibrates(source: ArmSource) {
    let prefix = format!("calibtest{}{:?}", std::process::id(), source);
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = dir.path().join("system.toml");
    std::fs::write(
        &cfg,
        servo_config::DEFAULT_TOML.replacen(
            "service_prefix = \"servo\"",
            &format!("service_prefix = \"{prefix}\""),
            1,
        ),
    )
    .expect("config");

    let g_h_c = iso([0.01, -0.02, 0.05], [0.05, -0.1, 0.2]);
    let b_h_o = iso([0.6, 0.1, -0.2], [3.0, 0.1, 0.0]);
    let stations = [
        iso([0.5, 0.0, 0.3], [3.1, 0.0, 0.0]),
        iso([0.55, 0.05, 0.32], [2.9, 0.3, 0.1]),
        iso([0.45, -0.05, 0.28], [3.0, -0.3, 0.2]),
        iso([0.6, 0.1, 0.35], [2.8, 0.1, -0.3]),
        iso([0.5, -0.1, 0.3], [3.1, 0.4, 0.3]),
        iso([0.52, 0.02, 0.25], [2.7, -0.2, -0.2]),
    ];

    let node = ipc::node("calib-test-system").expect("node");
    let robot = ipc::robot_state(&node, &prefix)
        .expect("service")
        .publisher_builder()
        .create()
        .expect("publisher");
    let readings = ipc::arm_pose(&node, &prefix)
        .expect("service")
        .publisher_builder()
        .create()
        .expect("publisher");
    let poses = ipc::poses(&node, &prefix)
        .expect("service")
        .publisher_builder()
        .create()
        .expect("publisher");

    let (rp, cp, out) = (
        dir.path().join("robot.txt"),
        dir.path().join("camera.txt"),
        dir.path().join("he.yaml"),
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args([
            "calib",
            "hand-eye",
            "--json",
            "--collect",
            "6",
            "--timeout-s",
            "60",
            "--config",
        ])
        .arg(&cfg)
        .arg("--robot-poses")
        .arg(&rp)
        .arg("--camera-poses")
        .arg(&cp)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start servo calib hand-eye --collect");

    // Visit the stations in turn (100 ms each, a robot state every 4 ms, a pose every 20 ms; with
    // the controller's readings 1 s each and a reading every 200 ms), round and round, until the
    // command has its pairs (or a generous deadline passes).
    let dwell_ticks = if source == ArmSource::Simulator {
        25
    } else {
        250
    };
    let mut timer = PeriodicTimer::new(Duration::from_millis(4)).expect("timer");
    let deadline = monotonic_ns() + 60_000_000_000;
    let (mut tick, mut seq) = (0u64, 0u64);
    let status = loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            break s;
        }
        assert!(
            monotonic_ns() < deadline,
            "the command did not finish in 60 s"
        );
        let w = timer.wait().expect("wait");
        let station = &stations[((tick / dwell_ticks) % stations.len() as u64) as usize];
        match source {
            ArmSource::Simulator => robot
                .send_copy(RobotStateV1 {
                    tick,
                    time_ns: w.woke_ns,
                    commanded: wire(station),
                    measured: wire(station),
                    alter_on: 0,
                    consecutive_misses: 0,
                })
                .map(|_| ())
                .expect("send robot state"),
            ArmSource::Controller if tick % 50 == 0 => readings
                .send_copy(ArmReadingV1 {
                    tick,
                    time_ns: w.woke_ns,
                    w_h_g: wire(station),
                    ..Default::default()
                })
                .map(|_| ())
                .expect("send arm reading"),
            ArmSource::Controller => {}
        }
        if tick % 5 == 2 {
            let c_h_o = (station * g_h_c).inverse() * b_h_o;
            let now = monotonic_ns();
            poses
                .send_copy(PoseSampleV1 {
                    sequence: seq,
                    frame_sequence: seq,
                    capture_ns: now - 1_000_000,
                    publish_ns: now,
                    c_h_o: wire(&c_h_o),
                    status: PoseStatus::Ok.wire(),
                    ..Default::default()
                })
                .expect("send pose");
            seq += 1;
        }
        tick += 1;
    };
    let output = child.wait_with_output().expect("output");
    assert!(
        status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    /// `servo calib hand-eye --json`, the fields this test reads.
    #[derive(Debug, serde::Deserialize)]
    struct HandEyeJson {
        pairs: u64,
        results: Vec<HandEyeResult>,
    }
    #[derive(Debug, serde::Deserialize)]
    struct HandEyeResult {
        translation_m: [f64; 3],
    }
    let v: HandEyeJson = serde_json::from_slice(&output.stdout).unwrap_or_else(|e| {
        panic!(
            "not the JSON ({e}): {}",
            String::from_utf8_lossy(&output.stdout)
        )
    });
    assert_eq!(v.pairs, 6, "{v:?}");
    let t = v.results[0].translation_m;
    let dt = ((t[0] - 0.01).powi(2) + (t[1] + 0.02).powi(2) + (t[2] - 0.05).powi(2)).sqrt();
    assert!(dt < 1e-3, "translation off by {dt} m: {v:?}");
    assert_eq!(
        std::fs::read_to_string(&rp)
            .expect("robot poses written")
            .lines()
            .filter(|l| !l.starts_with('#'))
            .count(),
        6
    );
}
