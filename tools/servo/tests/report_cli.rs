//! `servo report` end to end, against logs written by another implementation (Python's
//! hdrhistogram) and by `servo jitter`, checked against hand-computed figures and against the
//! `.hgrm` text an independent HdrHistogram port (hdr-histogram-js) prints for the same logs.

use std::{path::PathBuf, process::Command};

fn servo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_servo"))
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn python_log() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/latency/tests/fixtures/python-hdrh.hlog")
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("run servo report");
    assert!(
        out.status.success(),
        "servo report failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// One line of `servo report --json`, as its readers see it.
#[derive(Debug, serde::Deserialize)]
struct ReportJson {
    file: String,
    tag: Option<String>,
    count: u64,
    min: u64,
    p50: u64,
    p99: u64,
    p999: u64,
    max: u64,
}

fn parse(line: &str) -> ReportJson {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not a report line ({e}): {line}"))
}

#[test]
fn json_has_the_hand_checked_figures_one_object_per_log() {
    let out = run_ok(
        servo()
            .args(["report", "--json"])
            .arg(python_log())
            .arg(fixture("servo-jitter.hlog")),
    );
    let lines: Vec<ReportJson> = out.lines().map(parse).collect();
    assert_eq!(lines.len(), 2);
    let p = &lines[0];
    assert!(p.file.ends_with("python-hdrh.hlog"), "{p:?}");
    for (k, got, want) in [
        ("count", p.count, 1010),
        ("min", p.min, 1),
        ("p50", p.p50, 505),
        ("p99", p.p99, 1000),
        ("p999", p.p999, 5003),
        ("max", p.max, 5003),
    ] {
        assert_eq!(got, want, "{k} in {p:?}");
    }
    // The jitter log: what hdr-histogram-js reports for it.
    let j = &lines[1];
    for (k, got, want) in [
        ("count", j.count, 1999),
        ("min", j.min, 12760),
        ("p50", j.p50, 22303),
        ("p99", j.p99, 63647),
        ("p999", j.p999, 255615),
        ("max", j.max, 262911),
    ] {
        assert_eq!(got, want, "{k} in {j:?}");
    }
}

#[test]
fn hgrm_is_byte_for_byte_what_an_independent_hdrhistogram_prints() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (log, ratio, golden) in [
        (python_log(), "1", "python-hdrh.js.hgrm"),
        (
            fixture("servo-jitter.hlog"),
            "1000",
            "servo-jitter.js-1000.hgrm",
        ),
    ] {
        let out = dir.path().join(golden);
        run_ok(
            servo()
                .args(["report", "--json", "--unit-ratio", ratio, "--hgrm"])
                .arg(&out)
                .arg(&log),
        );
        let ours = std::fs::read_to_string(&out).expect("hgrm written");
        let theirs = std::fs::read_to_string(fixture(golden)).expect("golden");
        assert_eq!(ours, theirs, "{golden} differs");
    }
    // To stdout with `-`, nothing else on it.
    let out = run_ok(servo().args(["report", "--hgrm", "-"]).arg(python_log()));
    assert_eq!(
        out,
        std::fs::read_to_string(fixture("python-hdrh.js.hgrm")).expect("golden")
    );
}

#[test]
fn table_per_log_and_over_time() {
    let out = run_ok(servo().arg("report").arg(python_log()));
    assert!(
        out.contains("python-hdrh.hlog: 2 intervals, 2.0 s"),
        "{out}"
    );
    let rows: Vec<&str> = out.lines().collect();
    let totals: Vec<&str> = rows[2].split_whitespace().collect();
    assert_eq!(
        totals,
        [
            "1010", "1.0", "545.1", "505.0", "909.0", "1000.0", "5003.0", "5003.0"
        ]
    );
    // Over time: the second interval is 10 samples at 5000 (5003 at this resolution).
    assert!(
        rows.iter().any(|r| r.split_whitespace().collect::<Vec<_>>()
            == ["1.000", "10", "5003.0", "5003.0", "5003.0", "5003.0"]),
        "{out}"
    );
}

#[test]
fn tags_are_chosen_or_named() {
    let out = run_ok(
        servo()
            .args(["report", "--json", "--tag", "B"])
            .arg(python_log()),
    );
    let v = parse(out.trim());
    assert_eq!((v.count, v.min, v.tag.as_deref()), (3, 42, Some("B")));
    let out = servo()
        .args(["report", "--tag", "nope"])
        .arg(python_log())
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no intervals tagged `nope` (tags: <untagged>, B)"),
        "{err}"
    );
}

#[test]
fn a_truncated_log_is_read_up_to_its_last_complete_interval() {
    let dir = tempfile::tempdir().expect("tempdir");
    let text = std::fs::read_to_string(fixture("servo-jitter.hlog")).expect("fixture");
    let cut = dir.path().join("cut.hlog");
    std::fs::write(&cut, &text[..text.len() - 30]).expect("write");
    let out = servo()
        .args(["report", "--json"])
        .arg(&cut)
        .output()
        .expect("run");
    assert!(out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("is incomplete"),
        "a notice on stderr"
    );
    let v = parse(String::from_utf8_lossy(&out.stdout).trim());
    assert_eq!(
        v.count,
        964 + 1003,
        "the last interval (32 samples) was cut"
    );
}

#[test]
fn plot_writes_svg_and_png_and_names_a_bad_extension() {
    let dir = tempfile::tempdir().expect("tempdir");
    for name in ["p.svg", "p.png"] {
        let p = dir.path().join(name);
        run_ok(
            servo()
                .args(["report", "--unit-ratio", "1000", "--plot"])
                .arg(&p)
                .arg(fixture("servo-jitter.hlog"))
                .arg(python_log()),
        );
        let len = std::fs::metadata(&p).expect("plot written").len();
        assert!(len > 1000, "{name}: {len} bytes");
    }
    let out = servo()
        .args(["report", "--plot", "x.gif"])
        .arg(python_log())
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected a .png or .svg"));
}

#[test]
fn a_missing_file_is_named() {
    let out = servo()
        .args(["report", "/nonexistent/x.hlog"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/x.hlog: read"), "{err}");
}
