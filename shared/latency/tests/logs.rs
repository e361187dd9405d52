//! The logger writes interval logs that the reader (and HdrHistogram's tools) read back; the
//! reader reads a log written by an independent implementation (Python's hdrhistogram) with
//! hand-checked percentiles, and tolerates a truncated last line.

use std::{path::Path, time::Duration};

use servo_latency::{LatencyError, LatencyLogBuilder, MetricSpec, read_log, reader::parse_log};

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/python-hdrh.hlog"
);

#[test]
fn logged_samples_read_back_with_the_same_counts_and_percentiles() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut b = LatencyLogBuilder::new()
        .write_to(dir.path())
        .interval(Duration::from_millis(50))
        .comment("test run");
    let wake = b.metric(MetricSpec::latency_ns("wake_ns")).expect("metric");
    let cycle = b
        .metric(MetricSpec::latency_ns("cycle_ns"))
        .expect("metric");
    let mut sink = b.sink();
    let mut logger = b.build().expect("build");

    let mut closed = 0;
    for v in 1..=3000u64 {
        sink.record(wake, v);
        sink.record(cycle, 10 * v);
        if v % 1000 == 0 {
            // Three intervals: force each one closed by polling at a time past its end.
            let t = servo_rt::monotonic_ns() + 60_000_000 * (v / 1000);
            if let Some(stats) = logger.poll_at(t).expect("poll") {
                closed += 1;
                assert_eq!(stats.metrics[0].count, 1000);
            }
        }
    }
    assert_eq!(closed, 3);
    let summary = logger.finish().expect("finish");
    assert_eq!(summary.dropped, 0);
    let s = summary.metric("wake_ns").expect("wake summary");
    assert_eq!((s.count, s.min, s.max, s.p50), (3000, 1, 3001, 1500));

    let log = read_log(&dir.path().join("wake_ns.hlog")).expect("read our log");
    assert!(log.start_time_s.is_some() && log.base_time_s.is_some());
    assert!(
        log.intervals.len() >= 3,
        "{} intervals",
        log.intervals.len()
    );
    assert_eq!(log.truncated_line, None);
    let total = log.total(None).expect("total");
    assert_eq!(total.len(), 3000);
    assert_eq!(total.value_at_quantile(0.5), 1500);
    assert_eq!(total.max(), 3001); // 3000 is in a bucket 2 wide
    let cycle_log = read_log(&dir.path().join("cycle_ns.hlog")).expect("read");
    assert_eq!(cycle_log.total(None).expect("total").len(), 3000);
    let text = std::fs::read_to_string(dir.path().join("wake_ns.hlog")).expect("text");
    assert!(text.contains("#[test run]"));
    assert!(text.contains(
        "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\""
    ));
    assert!(
        text.lines().filter(|l| l.contains(",HISTFAA")).count() >= 3,
        "compressed V2 payloads (HISTFAA...)"
    );
}

#[test]
fn a_log_from_another_implementation_reads_with_hand_checked_percentiles() {
    let log = read_log(Path::new(FIXTURE)).expect("read the Python-written log");
    assert_eq!(log.intervals.len(), 3);
    assert_eq!(log.base_time_s, Some(1765584000.0));
    assert_eq!(log.tags(), vec![None, Some("B".to_string())]);
    let t = log.total(None).expect("untagged total");
    assert_eq!(t.len(), 1010);
    assert_eq!(t.min(), 1);
    assert_eq!(t.value_at_quantile(0.5), 505);
    assert_eq!(t.value_at_quantile(0.99), 1000);
    assert_eq!(t.value_at_quantile(0.999), 5003);
    assert_eq!(t.max(), 5003);
    let b = log.total(Some("B")).expect("tag B");
    assert_eq!((b.len(), b.min(), b.max()), (3, 42, 42));
}

#[test]
fn a_truncated_last_line_is_skipped_and_reported() {
    let text = std::fs::read_to_string(FIXTURE).expect("fixture");
    let cut = &text[..text.len() - 20]; // inside the last payload, no newline
    let log = parse_log(cut.as_bytes(), "cut.hlog").expect("a truncated last line is tolerated");
    assert_eq!(log.intervals.len(), 2);
    assert_eq!(log.truncated_line, Some(8));
}

#[test]
fn a_broken_line_before_the_end_is_an_error_naming_the_line() {
    let text = std::fs::read_to_string(FIXTURE).expect("fixture");
    let broken = text.replacen(
        "1.000000,1.000000,0.000000,HISTFAAAACJ4nJNpmSzMwMDAzAAB",
        "1.000000,1.000000,0.000000,HISTFAAAACJ4nJN",
        1,
    );
    match parse_log(broken.as_bytes(), "broken.hlog") {
        Err(LatencyError::Malformed {
            origin,
            line,
            message,
        }) => {
            assert_eq!((origin.as_str(), line), ("broken.hlog", 7));
            assert!(message.contains("histogram payload"), "{message}");
        }
        other => panic!("expected Malformed, got {other:?}"),
    }
    let err = parse_log(b"1.0,2.0,HISTFAAA\n3.0,1.0,0.0,x\n", "short.hlog").unwrap_err();
    assert!(
        err.to_string()
            .starts_with("short.hlog:1: expected `start,length,max,histogram`"),
        "{err}"
    );
}

#[test]
fn a_full_ring_drops_and_counts_instead_of_blocking() {
    let mut b = LatencyLogBuilder::new().ring_capacity(16);
    let m = b.metric(MetricSpec::latency_ns("x")).expect("metric");
    let mut sink = b.sink();
    let logger = b.build().expect("build");
    for v in 0..100 {
        sink.record(m, v);
    }
    assert_eq!(sink.dropped(), 84);
    let s = logger.finish().expect("finish");
    assert_eq!(s.dropped, 84);
    assert_eq!(s.metric("x").expect("x").count, 16);
}

#[test]
fn values_above_the_range_are_clamped_and_counted() {
    let mut b = LatencyLogBuilder::new();
    let m = b
        .metric(MetricSpec {
            name: "small".into(),
            unit: "us".into(),
            low: 1,
            high: 1000,
            sigfig: 3,
        })
        .expect("metric");
    let mut sink = b.sink();
    let logger = b.build().expect("build");
    sink.record(m, 5);
    sink.record(m, 1_000_000);
    let s = logger.finish().expect("finish");
    let x = s.metric("small").expect("small");
    assert_eq!((x.count, x.clamped), (2, 1));
    assert!(x.max >= 1000 && x.max < 1100, "max {}", x.max);
}

#[test]
fn bad_metric_declarations_are_errors() {
    let mut b = LatencyLogBuilder::new();
    b.metric(MetricSpec::latency_ns("a")).expect("first");
    assert!(matches!(
        b.metric(MetricSpec::latency_ns("a")),
        Err(LatencyError::DuplicateMetric { .. })
    ));
    assert!(matches!(
        b.metric(MetricSpec::latency_ns("../etc")),
        Err(LatencyError::BadName { .. })
    ));
    let bad = MetricSpec {
        name: "z".into(),
        unit: "ns".into(),
        low: 10,
        high: 5,
        sigfig: 3,
    };
    let e = b.metric(bad).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("metric `z`: invalid histogram bounds low=10 high=5"),
        "{e}"
    );
}

#[test]
fn the_logger_thread_flushes_each_interval_and_summarises_on_finish() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("sub").join("wake.hlog");
    let mut b = LatencyLogBuilder::new().interval(Duration::from_millis(20));
    let m = b
        .metric_to(MetricSpec::latency_ns("wake"), &path)
        .expect("metric");
    let mut sink = b.sink();
    let handle = b.build().expect("build").spawn().expect("spawn");
    for v in 1..=500 {
        sink.record(m, v);
    }
    // While the logger runs, the log fills interval by interval (read while it is written).
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        let log = read_log(&path).expect("readable while written");
        if log.total(None).is_some_and(|t| t.len() == 500) {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the 500 samples never reached the log"
        );
        std::thread::yield_now();
    }
    let s = handle.finish().expect("finish");
    assert_eq!(s.metric("wake").expect("wake").count, 500);
    assert_eq!(s.files, vec![path]);
}
