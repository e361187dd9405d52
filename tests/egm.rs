//! The closed loop on ABB EGM: `servo demo --robot abb-egm` (egm-sim over UDP loopback at 4 ms,
//! position guidance, driving valii-sim's PUMA 560), and control frozen (SIGSTOP) past the comm
//! timeout. Short on purpose (about 25 s for the file): the RSI file covers the shared paths.
//!
//! Pass rules:
//! - the demo tracks: poses used, tracking RMS bounded (generously: a noisy 2-core VM), no
//!   correction above the per-tick limit (the VAL II's speed at the 4 ms tick), EGM ran to the
//!   end with few late cycles, the arm's pose read from feedBack;
//! - path correction at 48 ms (`link.egm.mode = "path-correction"`), the programmed path
//!   moving the camera 56 mm sideways while the object moves (translation only: path
//!   correction cannot turn the tool): the demo tracks, every reply a path correction, none
//!   with a rotation;
//! - control stopped for 0.6 s with `link.egm.comm_timeout_s = 0.3`: egm-sim's comm timeout
//!   fires, EGM and the motion stop, egm-sim exits with status 2, the supervisor reports it and
//!   the demo fails, with EGM's reason in report.json.

#[path = "faults_common.rs"]
mod faults_common;

use std::{process::Command, time::Duration};

use faults_common::{RunningDemo, no_panic_in_logs};
use servo_integration::{ONE_AT_A_TIME, binary, config_file, report, run_with_timeout};

const TICK_S: f64 = 0.004;

/// `servo demo --robot abb-egm` for `seconds` on `cfg` into `out`, which must end normally, with
/// no panic in any log; its report.
fn demo(cfg: &std::path::Path, out: &std::path::Path, seconds: f64) -> servo_report::RunReport {
    let o = run_with_timeout(
        Command::new(binary("servo"))
            .args([
                "demo",
                "--robot",
                "abb-egm",
                "--duration",
                &seconds.to_string(),
            ])
            .arg("--config")
            .arg(cfg)
            .arg("--out")
            .arg(out),
        Duration::from_secs(120),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "servo demo failed:\n{stderr}");
    no_panic_in_logs(out);
    let text = std::fs::read_to_string(out.join("egm-sim.log")).unwrap_or_default();
    assert!(!text.contains("panicked"), "egm-sim.log:\n{text}");
    let r = report(out);
    assert!(r.failure.is_none(), "{:?}", r.failure);
    r
}

#[test]
fn the_demo_tracks_at_a_4_ms_tick() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    // The object moving from 5 s (not 12) so that 12 s leave 4 s of tracking to judge (from
    // 3 s after it starts); --robot sets EGM.
    let cfg = config_file(dir.path(), "egm-demo", |t| {
        t.replacen("motion_start_s = 12.0", "motion_start_s = 5.0", 1)
    });
    let seconds = 12.0;
    let r = demo(&cfg, &dir.path().join("out"), seconds);

    // The tick is EGM's: some 3000 cycles in 12 s.
    let ticks = r.alter_ticks.unwrap();
    assert!(ticks as f64 >= seconds / TICK_S * 0.7, "{ticks} ticks");
    assert_eq!(r.reply_failures, Some(0));
    assert!(
        r.poses_used.unwrap() > 300,
        "poses used: {:?}",
        r.poses_used
    );
    assert!(r.tracking.samples > 150, "{:?}", r.tracking);
    assert!(
        r.tracking.rms_mm < 3.0 && r.tracking.rms_deg < 0.4,
        "tracking {:?}",
        r.tracking
    );
    // The per-tick limit at 4 ms is the VAL II's speed.
    assert!(
        (r.step_limit_mm - 2.0 * 4.0 / 28.0).abs() < 1e-9,
        "{}",
        r.step_limit_mm
    );
    assert!(r.within_step_limits(), "above the per-tick limit: {r:?}");

    // The controller's own count: EGM ran to the end, every cycle's reply counted.
    let egm = r.egm_controller.clone().expect("egm-sim's summary");
    assert!(!egm.stopped, "{}", egm.message);
    assert!(
        egm.late as f64 <= (egm.cycles as f64 * 0.01).max(10.0),
        "{} late of {} cycles",
        egm.late,
        egm.cycles
    );
    assert_eq!(
        egm.late,
        egm.late_causes.reply_after_window + egm.late_causes.no_reply_in_window,
        "every late cycle put down to a cause: {egm:?}"
    );
    assert!(egm.converged_cycles > 0, "{egm:?}");
    let link = r.link.expect("the host's link counters");
    assert!(
        link.requests >= ticks && link.protocol_errors == 0,
        "{link:?}"
    );
    // The arm's pose comes in every request (feedBack): read once a second.
    let arm = r.arm_pose.expect("arm pose");
    assert!(arm.readings >= 8, "{arm:?}");
    assert!(arm.drift_mm_max.unwrap() < 2.0, "{arm:?}");
}

#[test]
fn the_demo_tracks_by_path_correction_at_48_ms() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    // A translation-only scenario (path correction moves the path, it cannot turn the tool),
    // the object moving from 5 s; the RAPID path moves the camera 56 mm along y over the whole run (4 mm/s), so that
    // the tracking judged from 8 s is judged against it.
    let cfg = config_file(dir.path(), "egm-path", |t| {
        let mut t = t
            .replacen("motion_start_s = 12.0", "motion_start_s = 5.0", 1)
            .replacen(
                "rotation_deg = [6.0, -6.0, 6.0]",
                "rotation_deg = [0.0, 0.0, 0.0]",
                1,
            )
            .replacen(
                "rotation_deg = [8.0, 2.0, 2.0]",
                "rotation_deg = [0.0, 0.0, 0.0]",
                1,
            );
        t.push_str(
            "\n[link.egm]\nmode = \"path-correction\"\ncycle_ms = 48\npath_move_mm = [0.0, 56.0, 0.0]\npath_duration_s = 14.0\n",
        );
        t
    });
    assert!(
        !std::fs::read_to_string(&cfg)
            .unwrap()
            .contains("rotation_deg = [8.0"),
        "the test's edit of [scenario] no longer matches config/default.toml"
    );
    let out = dir.path().join("out");
    let r = demo(&cfg, &out, 14.0);
    // The tick is path correction's: some 290 cycles in 14 s.
    let ticks = r.alter_ticks.unwrap();
    assert!(ticks as f64 >= 14.0 / 0.048 * 0.7, "{ticks} ticks");
    assert!(
        (r.step_limit_mm - 2.0 * 48.0 / 28.0).abs() < 1e-9,
        "{}",
        r.step_limit_mm
    );
    assert!(r.within_step_limits(), "above the per-tick limit: {r:?}");
    let egm = r.egm_controller.clone().expect("egm-sim's summary");
    assert_eq!((egm.mode.as_str(), egm.cycle_ms), ("path-correction", 48));
    assert!(!egm.stopped, "{}", egm.message);
    assert_eq!(egm.wrong_kind, 0, "a reply of the wrong kind: {egm:?}");
    assert!(
        egm.late as f64 <= (egm.cycles as f64 * 0.02).max(5.0),
        "{} late of {} cycles",
        egm.late,
        egm.cycles
    );
    // Tracking in translation: the path's motion taken out by the corrections (uncorrected, it
    // alone would leave 32 to 56 mm in the judged window); no rotation was sent, none needed.
    assert!(r.tracking.samples > 50, "{:?}", r.tracking);
    assert!(
        r.tracking.rms_mm < 3.0 && r.tracking.rms_deg < 0.3,
        "tracking {:?}",
        r.tracking
    );
    let rows = servo_report::read_telemetry(&out.join("telemetry.csv")).expect("telemetry.csv");
    assert!(rows.len() as u64 >= ticks / 2, "{} rows", rows.len());
    assert!(
        rows.iter()
            .all(|t| [t.drx_rad, t.dry_rad, t.drz_rad] == [0.0; 3]),
        "a rotation in a path correction"
    );
}

#[test]
fn control_stopped_past_the_comm_timeout_stops_egm_and_the_run() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_file(dir.path(), "egm-timeout", |t| {
        let mut t = t.replacen(
            "[link]\nport = \"sim\"\n",
            "[link]\nport = \"sim\"\nrobot = \"abb-egm\"\n",
            1,
        );
        t.push_str("\n[link.egm]\ncomm_timeout_s = 0.3\n");
        t
    });
    let out = dir.path().join("out");
    let mut demo = RunningDemo::start(&cfg, "egm-timeout", "20", &out);
    let s = demo
        .status_when(Duration::from_secs(60), |v| {
            v.tick >= 500 && RunningDemo::pid_of(v, "control").is_some()
        })
        .expect("the system did not start servoing within 60 s");
    let control = RunningDemo::pid_of(&s, "control").unwrap();
    // 0.6 s is twice the comm timeout.
    demo.signal(control, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(600));
    demo.signal(control, libc::SIGCONT);
    let o = demo.wait(Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "the demo went on after EGM stopped:\n{stderr}"
    );
    assert!(
        stderr.contains("THE SIMULATED EGM CONTROLLER EXITED"),
        "{stderr}"
    );
    no_panic_in_logs(&out);
    let r = report(&out);
    let failure = r.failure.clone().expect("a failure");
    assert!(
        failure.contains("exit code 2") && failure.contains("EGM stopped"),
        "{failure}"
    );
    let egm = r.egm_controller.expect("egm-sim's summary");
    assert!(egm.stopped, "{egm:?}");
    // 0.3 s of silence at 4 ms is 75 cycles (fewer if a stall made egm-sim's timer skip
    // some): all late, none answered in its window.
    assert!(egm.max_consecutive_late >= 40, "{egm:?}");
    assert!(egm.late_causes.no_reply_in_window >= 40, "{egm:?}");
    let log = std::fs::read_to_string(out.join("egm-sim.log")).unwrap();
    assert!(
        log.contains("CommTimeout 0.300 s") && log.contains("the motion stopped"),
        "{log}"
    );
}
