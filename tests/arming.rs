//! A session as on a real arm, against the simulated VAL II: control reads the arm's start pose
//! with WHERE on the terminal channel, starts ALTER itself (`start = "terminal-command"`), and
//! runs disarmed (`control.arming = "operator"`) until `servo arm`: zero corrections before, a
//! correction faded in after, whose change from tick to tick never passes
//! `safety.max_step_change_*`. Judged from control's telemetry, read on its own; and the line
//! captured under `link.dump` replays against the host core.

#[path = "faults_common.rs"]
mod faults_common;

use std::{process::Command, time::Duration};

use faults_common::{RunningDemo, telemetry};
use servo_integration::{
    ONE_AT_A_TIME, binary, config_file, run_with_timeout, tolerant_miss_policy,
};
use servo_report::ArmPoseSource;

#[test]
fn disarmed_until_armed_then_faded_in_within_the_change_limit() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_file(dir.path(), "arming", |t| {
        tolerant_miss_policy(t)
            .replacen("start = \"link-up\"", "start = \"terminal-command\"", 1)
            .replacen("[control]\n", "[control]\narming = \"operator\"\n", 1)
            .replacen("[link]\n", "[link]\ndump = \"line.pcapng\"\n", 1)
    });
    let out = dir.path().join("out");
    let demo = RunningDemo::start(&cfg, "arming", "20", &out);
    // Running, poses flowing, still disarmed.
    let s = demo
        .status_when(Duration::from_secs(60), |s| {
            s.tick > 100 && s.pose_samples > 50
        })
        .expect("the system did not come up within 60 s");
    assert!(!s.armed, "armed before `servo arm`: {s:?}");
    let o = run_with_timeout(
        Command::new(binary("servo"))
            .args(["arm", "--config"])
            .arg(&cfg),
        Duration::from_secs(30),
    );
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "servo arm: {said}");
    demo.status_when(Duration::from_secs(30), |s| s.armed)
        .expect("control did not report armed");
    let o = demo.wait(Duration::from_secs(90));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "servo demo failed:\n{stderr}");

    let rows = telemetry(&out);
    let first = rows
        .iter()
        .position(|r| r.armed())
        .expect("no armed tick in telemetry");
    assert!(first > 100, "armed at row {first}, before `servo arm`");
    for r in &rows[..first] {
        let (t, w) = r.correction();
        assert!(
            t.iter().chain(w.iter()).all(|v| *v == 0.0),
            "a correction while disarmed, tick {}: {t:?} {w:?}",
            r.tick
        );
    }
    // The change between two ticks' corrections: the safety layer's limit (0.5 mm, 0.125
    // degree by default), with the wire's quantisation (0.01 mm, 0.01 degree) as slack.
    let cfg_text = servo_config::SystemConfig::from_file(&cfg).unwrap();
    let (max_mm, max_deg) = (
        cfg_text.safety.max_step_change_mm,
        cfg_text.safety.max_step_change_deg,
    );
    let mut moved = 0.0f64;
    for pair in rows[first - 1..].windows(2) {
        let ((t0, w0), (t1, w1)) = (pair[0].correction(), pair[1].correction());
        let dt = (0..3).map(|i| (t1[i] - t0[i]).powi(2)).sum::<f64>().sqrt() * 1e3;
        let dw = (0..3)
            .map(|i| (w1[i] - w0[i]).powi(2))
            .sum::<f64>()
            .sqrt()
            .to_degrees();
        // What telemetry holds is what was sent, in the wire's counts: their rounding is kept
        // inside the limit too.
        assert!(
            dt <= max_mm + 1e-6 && dw <= max_deg + 1e-6,
            "tick {}: the correction changed by {dt:.4} mm / {dw:.4} deg",
            pair[1].tick
        );
        moved += (0..3).map(|i| t1[i].powi(2)).sum::<f64>().sqrt();
    }
    assert!(
        moved > 0.001,
        "armed, yet the arm was hardly corrected ({moved} m)"
    );

    let r = servo_integration::report(&out);
    let pose = r.arm_pose.expect("arm_pose in report.json");
    // The start pose, then one reading a second while ALTER ran (20 s), each against control's
    // own sum of its corrections: within a tick's correction (a reply the controller did not
    // apply shows as that much drift, until the next reading), with none injected.
    assert_eq!(pose.source, ArmPoseSource::Controller, "{pose:?}");
    assert!(pose.readings >= 10, "{pose:?}");
    assert!(
        pose.drift_mm_max.is_some_and(|d| d <= 2.1) && pose.unanswered <= 1,
        "{pose:?}"
    );
    assert_eq!(pose.tool_mismatches, 0, "{pose:?}");
    let safety = r.safety.expect("safety in report.json");
    assert!(safety.armed_ticks > 0 && safety.armed_ticks < rows.len() as u64);
    assert!(
        safety.min_abs_theta5_deg.is_some_and(|d| d >= 5.0),
        "{safety:?}"
    );
    let sim = servo_integration::sim_summary(&out);
    assert_eq!(sim.arm.joint_limit_violations, 0);
    assert!(sim.alter.starts >= 1, "{sim:?}");
    // WHERE, then ALTER: control started ALTER itself on the terminal channel.
    assert!(sim.alter.terminal_commands >= 2, "{sim:?}");

    // `link.dump`: control captured the line; the capture replays against the host core reply
    // for reply, and holds about as many replies as telemetry has rows.
    let capture = servo_link::capture::read(&out.join("line.pcapng")).expect("the capture");
    let profile = servo_config::SystemConfig::from_file(&cfg)
        .unwrap()
        .link
        .profile;
    let replayed = servo_link::replay::replay(&capture, &profile);
    assert_eq!(replayed.mismatches, 0, "{replayed:?}");
    assert!(
        replayed.captured_replies + 5 >= rows.len() as u64,
        "{} replies captured, {} telemetry rows",
        replayed.captured_replies,
        rows.len()
    );
}
