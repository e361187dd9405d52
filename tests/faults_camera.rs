//! Camera faults during `servo demo`: frames that are black, saturated, of the wrong size or
//! show part of the target, a camera that delivers nothing, and the camera process killed.
//! Frame faults are injected by the synthetic camera (`SERVO_CAMERA_FAULT`, `..._AT_S`,
//! `..._FOR_S`, set in the environment of `servo demo`, which its camera inherits) for 2 s of
//! run time from 3 s.
//!
//! Pass rules:
//! - bad frames: vision rejects them with the reason (`rejected_frames` in report.json, the
//!   reason in vision.log); control holds (HOLDING ticks about the fault's length, less the
//!   pose timeout), misses no reply and never exceeds the per-tick limit; fresh poses are used
//!   again after the fault; the run ends normally;
//! - no frames: the same, with nothing to reject;
//! - the camera SIGKILLed: the supervisor restarts it, control misses no reply and holds at
//!   most while no pose arrives, poses are used again, the run ends normally.

#[path = "faults_common.rs"]
mod faults_common;

use std::{path::Path, process::Command, time::Duration};

use faults_common::{RunningDemo, no_panic_in_logs, telemetry};
use servo_integration::{
    ONE_AT_A_TIME, binary, config_file, control_summary, report, run_with_timeout,
    tolerant_miss_policy,
};
use servo_report::{ControlSummary, EndedBy, RunReport};

/// `servo_messages::telemetry_flags::NEW_POSE`, as the CSV stores it.
const NEW_POSE: u32 = 1;
const FAULT_FOR_S: f64 = 2.0;

/// What control and the report say about a run that should have held and resumed.
fn held_and_resumed(out: &Path) -> (RunReport, ControlSummary) {
    no_panic_in_logs(out);
    let r = report(out);
    assert!(r.failure.is_none(), "{:?}", r.failure);
    assert_eq!(r.alter_ended_by, Some(EndedBy::Host), "{r:?}");
    // No reply missed through the fault: only the machine's own misses on a busy machine.
    faults_common::misses_only_the_machines(&r);
    assert_eq!(r.reply_failures, Some(0), "{r:?}");
    assert!(
        r.within_step_limits(),
        "a correction above the per-tick limit: {r:?}"
    );
    let c = control_summary(out);
    // Fresh poses were used again over the last second of the run.
    let tel = telemetry(out);
    let last = &tel[tel.len().saturating_sub(36)..];
    let fresh = last.iter().filter(|r| r.flags & NEW_POSE != 0).count();
    assert!(
        fresh >= 10,
        "{fresh} of the last {} ticks used a fresh pose",
        last.len()
    );
    (r, c)
}

/// The camera's count of the frames it made faulty (`servo-camera: fault <name>: N frames`).
fn faulty_frames(out: &Path, name: &str) -> u64 {
    let log = std::fs::read_to_string(out.join("camera.log")).unwrap();
    let prefix = format!("servo-camera: fault {name}: ");
    log.lines()
        .find_map(|l| {
            l.strip_prefix(&prefix)?
                .strip_suffix(" frames")?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("camera.log has no `{prefix}N frames` line:\n{log}"))
}

/// `servo demo` for 8 s with the camera fault `name` from 3 s for 2 s.
fn demo_with_fault(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let tag = format!("cam-{name}");
    let cfg = config_file(dir.path(), &tag, tolerant_miss_policy);
    let out = dir.path().join("out");
    let o = run_with_timeout(
        Command::new(binary("servo"))
            .args(["demo", "--duration", "8", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out)
            .env("SERVO_CAMERA_FAULT", name)
            .env("SERVO_CAMERA_FAULT_AT_S", "3")
            .env("SERVO_CAMERA_FAULT_FOR_S", FAULT_FOR_S.to_string()),
        Duration::from_secs(120),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "servo demo failed:\n{stderr}");
    (dir, out)
}

/// A bad-frame fault: rejected with `reason`, held, resumed.
fn bad_frames(name: &str, reason: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (_dir, out) = demo_with_fault(name);
    let (r, c) = held_and_resumed(&out);
    let faulty = faulty_frames(&out, name);
    let rejected = r.rejected_frames;
    let holding = c.holding_ticks;
    eprintln!("{name}: {faulty} faulty frames, {rejected} rejected, {holding} HOLDING ticks");
    // 2 s at 100 frames/s; a loaded box renders fewer.
    assert!(faulty >= 50, "{faulty} faulty frames");
    // Vision may skip a stale frame unread, never accept a faulty one as a pose; and it
    // rejects nothing much else.
    assert!(
        rejected * 2 >= faulty && rejected <= faulty + 20,
        "{rejected} rejected for {faulty} faulty frames"
    );
    let vision = std::fs::read_to_string(out.join("vision.log")).unwrap();
    assert!(
        vision.contains(reason),
        "vision.log does not give the reason {reason:?}:\n{vision}"
    );
    held_for_the_fault(holding);
}

/// Control held for about the fault's length: the fault less the pose timeout (0.3 s), plus
/// up to a second to resume.
fn held_for_the_fault(holding: u64) {
    let fault_ticks = FAULT_FOR_S / 0.028;
    assert!(
        holding as f64 >= (FAULT_FOR_S - 0.3) / 0.028 * 0.7 && holding as f64 <= fault_ticks + 36.0,
        "{holding} HOLDING ticks for a fault of {fault_ticks:.0} ticks"
    );
}

#[test]
fn black_frames_are_rejected_and_control_holds() {
    bad_frames("black", "too few dots");
}

#[test]
fn saturated_frames_are_rejected_and_control_holds() {
    bad_frames("saturated", "too few dots");
}

#[test]
fn frames_of_the_wrong_size_are_rejected_and_control_holds() {
    bad_frames("wrong-size", "frame is 320 x 240, the camera is 640 x 480");
}

#[test]
fn frames_showing_part_of_the_target_are_rejected_and_control_holds() {
    bad_frames("partial", "too few dots");
}

#[test]
fn a_camera_that_delivers_nothing_makes_control_hold() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (_dir, out) = demo_with_fault("nothing");
    let (r, c) = held_and_resumed(&out);
    let withheld = faulty_frames(&out, "nothing");
    let holding = c.holding_ticks;
    eprintln!("nothing: {withheld} frames withheld, {holding} HOLDING ticks");
    assert!(withheld >= 50, "{withheld} frames withheld");
    assert!(r.rejected_frames <= 5, "{r:?}");
    held_for_the_fault(holding);
}

#[test]
fn the_camera_killed_is_restarted_and_control_holds_meanwhile() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let tag = "cam-kill";
    let cfg = config_file(dir.path(), tag, tolerant_miss_policy);
    let out = dir.path().join("out");
    let mut demo = RunningDemo::start(&cfg, tag, "10", &out);
    let s = demo
        .status_when(Duration::from_secs(60), |v| {
            v.tick >= 80 && RunningDemo::pid_of(v, "camera").is_some() && v.pose_samples > 100
        })
        .expect("the system did not start servoing within 60 s");
    let camera = RunningDemo::pid_of(&s, "camera").unwrap();
    let samples = s.pose_samples;
    demo.signal(camera, libc::SIGKILL);
    // A new camera, and poses from it.
    demo.status_when(Duration::from_secs(30), |v| {
        RunningDemo::pid_of(v, "camera").is_some_and(|p| p != camera)
            && v.pose_samples > samples + 100
    })
    .expect("no poses from a restarted camera within 30 s");
    let o = demo.wait(Duration::from_secs(90));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "servo demo failed:\n{stderr}");
    assert!(stderr.contains("camera exited"), "{stderr}");
    let (_r, c) = held_and_resumed(&out);
    eprintln!("camera killed: {} HOLDING ticks", c.holding_ticks);
    let log = std::fs::read_to_string(out.join("camera.log")).unwrap();
    assert_eq!(
        log.matches("frames at").count(),
        2,
        "camera.log shows two starts:\n{log}"
    );
}

#[test]
fn bad_camera_fault_values_are_refused_by_name() {
    for (args, named) in [
        (&["--fault", "dark"][..], "dark"),
        (
            &["--fault", "black", "--fault-for-s=-1"][..],
            "--fault-for-s",
        ),
        (
            &["--fault", "black", "--fault-at-s", "NaN"][..],
            "--fault-at-s",
        ),
    ] {
        let o = run_with_timeout(
            Command::new(binary("servo-camera")).args(args),
            Duration::from_secs(20),
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} accepted");
        assert!(stderr.contains(named), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}
