//! What rsi-sim writes at exit reads back, field for field, as the run's report reads it
//! (`servo_report`'s controller summary): a field renamed on one side fails here.

use rsi_sim::summary::*;

#[test]
fn what_rsi_sim_writes_reads_back_as_the_reports_summary() {
    let p = |n: u64| Percentiles {
        count: n,
        p50_us: 10.0 + n as f64,
        p99_us: 20.0 + n as f64,
        p999_us: 30.0 + n as f64,
        max_us: 40.0 + n as f64,
    };
    let s = SimSummary {
        cycle_ms: 4,
        timeout: 100,
        holdon: 1,
        mode: "absolute".into(),
        frame: "base".into(),
        cycles: 1000,
        on_time: 990,
        late: 10,
        no_reply: 3,
        wrong_ipoc: 1,
        duplicate: 2,
        invalid: 4,
        unsolicited: 5,
        limited_cycles: 6,
        max_consecutive_late: 7,
        run: servo_udp_sim::RunEnd {
            stopped: true,
            end: End::Timeout {
                consecutive_late: 100,
                timeout: 100,
                ipoc: 4000,
                cycle: 1000,
            },
            message: "RSI stopped".into(),
            timing: servo_udp_sim::LoopTiming {
                reply_latency: p(1),
                late_reply_latency: p(2),
                wake_latency: p(3),
                timer_overruns: 8,
                send_errors: 9,
            },
        },
        first_ipoc: 4,
        last_ipoc: 4000,
        start_pose: [1.0; 6],
        final_pose: [2.0; 6],
        final_joints: None,
        final_correction: [3.0; 6],
    };
    let json = serde_json::to_string(&s).expect("serialises");
    let read: servo_report::RsiControllerSummary =
        serde_json::from_str(&json).expect("the report's type reads it");
    assert_eq!(read, servo_report::RsiControllerSummary::from(&s));
}
