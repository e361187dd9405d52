//! `servo bench transport` end to end: the peer process is started, both transports carry
//! frames, the JSON has the fields. Small and few frames: a check that it works, not a
//! measurement (speed is measured by the command itself, docs/PERFORMANCE.md).

use std::process::Command;

/// One row of `servo bench transport --json`, as its readers see it.
#[derive(Debug, serde::Deserialize)]
struct TransportRow {
    transport: String,
    wait: String,
    bytes: u64,
    count: u64,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
}

fn rows(stdout: &[u8]) -> Vec<TransportRow> {
    serde_json::from_slice(stdout).unwrap_or_else(|e| {
        panic!(
            "not the rows' JSON ({e}): {}",
            String::from_utf8_lossy(stdout)
        )
    })
}

#[test]
fn transport_json_lists_both_transports_for_each_size() {
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args([
            "bench",
            "transport",
            "--json",
            "--sizes",
            "64K,1M",
            "--count",
            "20",
        ])
        .args(["--warmup", "2", "--gap-us", "200"])
        .output()
        .expect("run servo");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "servo bench transport failed: {stderr}"
    );
    let rows = rows(&out.stdout);
    assert_eq!(rows.len(), 4, "{rows:?}");
    for t in ["iceoryx2", "unix-socket"] {
        for bytes in [65536u64, 1 << 20] {
            let r = rows
                .iter()
                .find(|r| r.transport == t && r.bytes == bytes)
                .unwrap_or_else(|| panic!("no row for {t} at {bytes}: {rows:?}"));
            assert_eq!(r.count, 20, "{r:?}");
            assert!(
                r.p50_us > 0.0 && r.p50_us <= r.p99_us && r.p99_us <= r.max_us,
                "{r:?}"
            );
        }
    }
}

#[test]
fn a_bad_size_is_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["bench", "transport", "--sizes", "64Q"])
        .output()
        .expect("run servo");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("64Q"), "{stderr}");
}

#[test]
fn spin_wait_rows_carry_the_mode() {
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["bench", "transport", "--json", "--sizes", "64K"])
        .args(["--count", "20", "--warmup", "2", "--gap-us", "200"])
        .args(["--wait", "event,spin"])
        .output()
        .expect("run servo");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "servo bench transport failed: {stderr}"
    );
    let rows = rows(&out.stdout);
    assert_eq!(rows.len(), 4, "{rows:?}");
    for t in ["iceoryx2", "unix-socket"] {
        for w in ["event", "spin"] {
            let r = rows
                .iter()
                .find(|r| r.transport == t && r.wait == w)
                .unwrap_or_else(|| panic!("no row for {t}, {w} wait: {rows:?}"));
            assert_eq!((r.bytes, r.count), (65536, 20));
        }
    }
}

#[test]
fn budget_draws_the_picture_beside_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.json");
    let lat = |p50: f64, p99: f64| serde_json::json!({"p50": p50, "p99": p99});
    let r = serde_json::json!({"latency_us": {
        "camera_readout": lat(580.0, 640.0), "frame_transport": lat(40.0, 180.0),
        "vision_processing": lat(140.0, 320.0), "vision": lat(770.0, 1080.0),
        "pose_age": lat(6000.0, 10700.0), "reply": lat(30.0, 150.0)}});
    std::fs::write(&report, r.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["bench", "budget", "--report"])
        .arg(&report)
        .output()
        .expect("run servo");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The embedded configuration: 28 ms tick, 2 ms margin, 38400 baud.
    assert!(stdout.contains("tick 28 ms, deadline 26 ms"), "{stdout}");
    assert!(stdout.contains("4.688"), "{stdout}");
    assert!(
        std::fs::metadata(dir.path().join("budget.png"))
            .unwrap()
            .len()
            > 1000
    );
}

#[test]
fn summary_without_criterion_results_says_what_to_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["bench", "summary", "--dir"])
        .arg(dir.path())
        .output()
        .expect("run servo");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cargo bench -p servo-benches"), "{stderr}");
}
