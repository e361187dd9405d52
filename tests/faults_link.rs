//! Link faults injected by the simulated VAL II (`[simulator.faults]`) during `servo demo`.
//!
//! Pass rules:
//! - bytes corrupted and dropped at a low probability: the run completes and ALTER is ended by
//!   the host at the end, never by an error; every damaged message is answered by a NAK and a
//!   retransmission (counted in valii-sim.log); replies are missed only for damaged requests;
//!   no correction above the per-tick limit; the logs and histograms are readable; no panic;
//! - a controller stall and then a STRT in the middle of ALTER: the stall is survived, the
//!   restart ends ALTER (the profile cannot resume it), the control process ends it safely and
//!   `servo demo` reports it loudly and fails; nothing panics.

#[path = "faults_common.rs"]
mod faults_common;

use std::{process::Command, time::Duration};

use faults_common::{attributed_misses, fault_misses, no_panic_in_logs, telemetry};
use servo_integration::{
    ONE_AT_A_TIME, binary, config_file, control_summary, report, run_with_timeout, sim_summary,
    tolerant_miss_policy,
};
use servo_report::{AlterEnd, EndedBy};

fn demo(
    tag: &str,
    seconds: &str,
    faults: &'static str,
) -> (std::process::Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    // The miss policy is what these tests do not test (`tolerant_miss_policy`).
    let cfg = config_file(dir.path(), tag, |t| {
        let t = tolerant_miss_policy(t);
        format!("{t}\n[simulator.faults]\n{faults}\n")
    });
    let out = dir.path().join("out");
    let o = run_with_timeout(
        Command::new(binary("servo"))
            .args(["demo", "--duration", seconds, "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(120),
    );
    (o, dir)
}

#[test]
fn corrupted_and_dropped_bytes_are_counted_and_survived() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let seconds = 15.0;
    let (o, dir) = demo(
        "link-noise",
        "15",
        "corrupt_byte_probability = 0.001\ndrop_byte_probability = 0.0005",
    );
    let out = dir.path().join("out");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "servo demo failed:\n{stderr}");
    no_panic_in_logs(&out);
    let r = report(&out);
    eprintln!("{r:#?}");
    assert!(r.failure.is_none(), "{:?}", r.failure);
    assert_eq!(
        r.alter_ended_by,
        Some(EndedBy::Host),
        "ALTER ended by {:?}",
        r.alter_ended_by
    );
    let ticks = r.alter_ticks.unwrap();
    assert!(ticks as f64 >= seconds / 0.028 * 0.8, "{ticks} ticks");
    assert_eq!(r.reply_failures, Some(0));
    assert!(
        r.within_step_limits(),
        "a correction above the per-tick limit: {r:?}"
    );

    let sim = sim_summary(&out);
    eprintln!("valii-sim counters: {sim:?}");
    let naks = sim.link.naks_received;
    let retransmits = sim.link.retransmits;
    // About 18 + 8 bytes per tick leave the simulator: ~0.04 damaged messages a tick.
    assert!(naks > 0, "no NAK for damaged messages: {sim:?}");
    assert!(
        retransmits >= naks,
        "NAKs not answered by retransmissions: {sim:?}"
    );
    // A damaged request costs at most its own reply: the misses the faults explain (by tick:
    // a fault in the tick or just before it) are no more than the damage the link counted.
    // Misses the scheduler caused on a busy machine are attributed elsewhere and not judged.
    let a = attributed_misses(&r);
    let by_fault = fault_misses(&a);
    eprintln!("misses by cause: {:?}", r.misses_by_cause());
    assert!(
        by_fault <= naks + sim.link.restarts + 2,
        "{by_fault} missed replies at faults for {naks} NAKs: {a:?}"
    );
    assert!(
        (by_fault as f64) < 0.1 * ticks as f64,
        "{by_fault} missed replies at faults in {ticks} ticks"
    );

    // The logs of the run are whole.
    let tel = telemetry(&out);
    assert!(
        tel.len() as u64 + 5 >= ticks,
        "{} telemetry rows",
        tel.len()
    );
    for m in servo_report::LatencyMetric::ALL {
        let h = m.name();
        let log = servo_latency::read_log(&out.join(format!("{h}.hlog")))
            .unwrap_or_else(|e| panic!("{h}.hlog: {e}"));
        assert!(log.total(None).is_some(), "{h}.hlog has no interval");
    }
}

#[test]
fn a_stall_then_a_restart_in_the_middle_of_alter_ends_it_safely() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (o, dir) = demo(
        "link-restart",
        "20",
        "stall_at_ticks = [80]\nstall_ticks = 2\nrestart_at_ticks = [150]",
    );
    let out = dir.path().join("out");
    let stderr = String::from_utf8_lossy(&o.stderr);
    no_panic_in_logs(&out);
    // The supervisor does not restart control behind the user's back: it says so and fails.
    assert!(
        !o.status.success(),
        "servo demo must fail when ALTER is lost:\n{stderr}"
    );
    assert!(stderr.contains("CONTROL EXITED"), "{stderr}");
    let sim = sim_summary(&out);
    eprintln!("valii-sim counters: {sim:?}");
    assert_eq!(sim.alter.stalled, 2, "{sim:?}");
    assert_eq!(sim.link.restarts, 1, "{sim:?}");
    // The stall costs at most the replies of the ticks around it (by tick: the misses a
    // fault explains); ALTER went on past it to the restart.
    let r = report(&out);
    let ticks = r.alter_ticks.unwrap();
    assert!(
        (140..=160).contains(&ticks),
        "{ticks} ALTER ticks before the restart"
    );
    let a = attributed_misses(&r);
    // The stall's own misses are the link errors around it; a miss the scheduler made beside
    // it is attributed to the machine and not judged.
    let stall: Vec<_> = a
        .iter()
        .filter(|m| (78..=84).contains(&m.index) && m.cause == servo_report::MissCause::LinkError)
        .collect();
    assert!(
        stall.len() <= 3,
        "{} missed at the stall: {stall:?}",
        stall.len()
    );
    // Control ended ALTER as lost, not cleanly, and wrote its summary.
    let c = control_summary(&out);
    assert_ne!(c.alter_end(), AlterEnd::Clean, "{c:?}");
    assert!(r.within_step_limits(), "{r:?}");
}
