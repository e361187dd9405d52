//! `servo grab` against a running demo: it saves the newest frames of `<prefix>/frames` as
//! PNGs of the camera's size, while the system runs on.

#[path = "faults_common.rs"]
mod faults_common;

use std::{process::Command, time::Duration};

use faults_common::RunningDemo;
use servo_integration::{
    ONE_AT_A_TIME, binary, config_file, run_with_timeout, tolerant_miss_policy,
};

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    if bytes.len() < 24 || &bytes[..8] != b"\x89PNG\r\n\x1a\n" || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    Some((be(16), be(20)))
}

#[test]
fn frames_of_a_running_system_are_saved_as_pngs() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_file(dir.path(), "grab", tolerant_miss_policy);
    let out = dir.path().join("out");
    let demo = RunningDemo::start(&cfg, "grab", "15", &out);
    demo.status_when(Duration::from_secs(60), |s| s.pose_samples > 10)
        .expect("the system did not come up within 60 s");
    let frames = dir.path().join("frames");
    let o = run_with_timeout(
        Command::new(binary("servo"))
            .args(["grab", "--count", "3", "--every", "0.3", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&frames),
        Duration::from_secs(60),
    );
    assert!(
        o.status.success(),
        "servo grab: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    for k in 0..3 {
        let p = frames.join(format!("frame-{k:04}.png"));
        let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(png_size(&bytes), Some((640, 480)), "{}", p.display());
    }
    let o = demo.wait(Duration::from_secs(90));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
