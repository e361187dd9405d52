//! What egm-sim writes at exit reads back, field for field, as the run's report reads it
//! (`servo_report`'s controller summary): a field renamed on one side fails here.

use egm_sim::summary::*;

#[test]
fn what_egm_sim_writes_reads_back_as_the_reports_summary() {
    let p = |n: u64| servo_udp_sim::Percentiles {
        count: n,
        p50_us: 10.0 + n as f64,
        p99_us: 20.0 + n as f64,
        p999_us: 30.0 + n as f64,
        max_us: 40.0 + n as f64,
    };
    let s = SimSummary {
        cycle_ms: 4,
        mode: "pose".into(),
        frame: "base".into(),
        comm_timeout_s: 1.0,
        lp_filter_hz: 20.0,
        pos_corr_gain: 1.0,
        cycles: 1000,
        on_time: 990,
        late: 10,
        no_reply: 3,
        late_replies: 2,
        unpaired: 1,
        duplicate: 4,
        wrong_kind: 5,
        no_target: 6,
        invalid: 7,
        unsolicited: 8,
        limited_cycles: 9,
        converged_cycles: 11,
        max_consecutive_late: 12,
        late_causes: LateCauses {
            reply_after_window: 13,
            no_reply_in_window: 14,
            simulator_sent_late: 15,
        },
        sent_late: 16,
        run: servo_udp_sim::RunEnd {
            stopped: true,
            end: End::CommTimeout {
                silent_s: 1.0,
                cycle: 1000,
                seqno: 999,
            },
            message: "EGM stopped".into(),
            timing: servo_udp_sim::LoopTiming {
                reply_latency: p(1),
                late_reply_latency: p(2),
                wake_latency: p(3),
                timer_overruns: 17,
                send_errors: 18,
            },
        },
        first_seqno: 1,
        last_seqno: 1000,
        start_pose: [1.0; 7],
        final_pose: [2.0; 7],
        final_setpoint: [3.0; 7],
    };
    let json = serde_json::to_string(&s).expect("serialises");
    let read: servo_report::EgmControllerSummary =
        serde_json::from_str(&json).expect("the report's type reads it");
    assert_eq!(read, servo_report::EgmControllerSummary::from(&s));
}
