//! The vision process frozen (SIGSTOP) for longer than `safety.pose_timeout_s` and then
//! resumed (SIGCONT), during `servo demo`.
//!
//! Pass rule: the control process never misses a reply; once poses stop it holds (telemetry
//! flag HOLDING) within the timeout plus a few ticks; after SIGCONT fresh poses are used again
//! within a second; no correction ever exceeds the per-tick limit (no jump on resuming).

#[path = "faults_common.rs"]
mod faults_common;

use std::time::Duration;

use faults_common::{RunningDemo, no_panic_in_logs, telemetry};
use servo_integration::{ONE_AT_A_TIME, config_file, report, tolerant_miss_policy};
use servo_messages_flags::{HOLDING, NEW_POSE};

/// `servo_messages::telemetry_flags`, as the CSV stores them.
mod servo_messages_flags {
    pub const NEW_POSE: u32 = 1;
    pub const HOLDING: u32 = 2;
}

#[test]
fn vision_stopped_past_the_pose_timeout_holds_then_resumes() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let tag = "vision-stop";
    let cfg = config_file(dir.path(), tag, tolerant_miss_policy);
    let timeout_s = 0.3; // safety.pose_timeout_s of the embedded configuration
    let out = dir.path().join("out");
    let mut demo = RunningDemo::start(&cfg, tag, "16", &out);

    // Running and servoing: past the desired step at 2 s.
    let s = demo
        .status_when(Duration::from_secs(60), |v| {
            v.tick >= 120 && RunningDemo::pid_of(v, "vision").is_some() && v.pose_samples > 100
        })
        .expect("the system did not start servoing within 60 s");
    let vision = RunningDemo::pid_of(&s, "vision").unwrap();
    demo.signal(vision, libc::SIGSTOP);
    let stopped_at = s.tick;
    // Frozen for at least 1.1 s of ALTER ticks (about four pose timeouts).
    let ticks = (1.1 / 0.028) as u64;
    let s = demo
        .status_when(Duration::from_secs(30), |v| {
            v.tick >= stopped_at + ticks + 36
        })
        .expect("ALTER ticks stopped while vision was frozen");
    demo.signal(vision, libc::SIGCONT);
    let resumed_at = s.tick;
    let o = demo.wait(Duration::from_secs(90));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "servo demo failed:\n{stderr}");
    no_panic_in_logs(&out);

    let r = report(&out);
    // No reply missed through the fault: only the machine's own misses on a busy machine.
    faults_common::misses_only_the_machines(&r);
    assert_eq!(r.reply_failures, Some(0), "{r:?}");
    assert!(
        r.within_step_limits(),
        "a correction above the per-tick limit: {r:?}"
    );

    let rows: Vec<(u64, u32)> = telemetry(&out).iter().map(|r| (r.tick, r.flags)).collect();
    // The status tick is the supervisor's latest sight (up to a second old): search from the
    // stop onwards for the first HOLDING tick.
    let first_hold = rows
        .iter()
        .find(|(t, f)| *t >= stopped_at && f & HOLDING != 0)
        .map(|(t, _)| *t)
        .expect("control never held while vision was stopped");
    let held: usize = rows
        .iter()
        .filter(|(t, f)| *t >= first_hold && *t <= resumed_at && f & HOLDING != 0)
        .count();
    assert!(
        held as f64 >= (1.1 - timeout_s - 0.3) / 0.028,
        "only {held} HOLDING ticks while vision was frozen for 1.1 s"
    );
    // Fresh poses again soon after SIGCONT (the status tick may lag the SIGCONT by up to 1 s).
    let back = rows
        .iter()
        .find(|(t, f)| *t > first_hold && f & NEW_POSE != 0 && f & HOLDING == 0)
        .map(|(t, _)| *t)
        .expect("poses never came back after SIGCONT");
    let back_s = back.saturating_sub(resumed_at) as f64 * 0.028;
    assert!(back_s < 1.0, "poses back {back_s:.2} s after SIGCONT");
    eprintln!(
        "held from tick {first_hold} ({} ticks after SIGSTOP at ~{stopped_at}), {held} HOLDING ticks, \
         poses back at tick {back} (SIGCONT at ~{resumed_at})",
        first_hold.saturating_sub(stopped_at)
    );
}
