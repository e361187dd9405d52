//! `servo soak`, shortened to half a minute: the simulated system under every kind of vision
//! fault and link stalls, corruption, duplicated messages and forced NAKs, then its own checks. Asserts the checks that must
//! hold on any machine (ALTER to the end, the per-tick limit, poses back within a second of
//! each fault, memory flat, logs readable) and that every missed reply is attributed to a cause
//! (none unexplained). ALTER ended early fails the test, whatever the cause.

use std::{process::Command, time::Duration};

use servo_integration::{ONE_AT_A_TIME, binary, config_file, run_with_timeout};
use servo_report::soak::{SoakCheck, SoakCheckKind, SoakReport};

#[test]
fn a_short_soak_passes_its_checks() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    // The miss policy widened to 25 ticks (0.7 s): under a CPU hog the kernel workers that carry
    // the pseudo-terminal's bytes run at normal priority and have held a reply for many ticks
    // in a row (docs/RELIABILITY.md); this test is about the faults, not the policy.
    let cfg = config_file(dir.path(), "soak", |t| {
        t.replacen(
            "max_consecutive_misses = 3",
            "max_consecutive_misses = 25",
            1,
        )
    });
    let out = dir.path().join("out");
    let o = run_with_timeout(
        Command::new(binary("servo"))
            .args([
                "soak",
                "--duration",
                "30s",
                "--quiet-edge",
                "5s",
                "--every",
                "4s",
                "--stall-every",
                "6s",
                "--corrupt",
                "1e-4",
                "--duplicate",
                "5e-3",
                "--nak-every",
                "6s",
                "--seed",
                "3",
                "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(240),
    );
    let text = String::from_utf8_lossy(&o.stdout);
    let soak: SoakReport = servo_report::read_json(&out.join("soak.json")).unwrap_or_else(|e| {
        panic!(
            "no soak.json ({e}); stdout:\n{text}\nstderr:\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    let check = |kind: SoakCheckKind| -> &SoakCheck {
        soak.check(kind)
            .unwrap_or_else(|| panic!("no check {kind:?}: {soak:?}"))
    };
    let by = servo_integration::misses_by_cause(&soak.report);
    assert_eq!(
        by.unexplained,
        0,
        "{}",
        check(SoakCheckKind::MissedReplies).detail
    );
    // ALTER ran to the end of the soak: an early end fails the test, whoever's misses ended
    // it (the miss policy is widened to 0.7 s above, so only a real fault of the system does).
    let alter = check(SoakCheckKind::AlterToTheEnd);
    assert!(
        alter.pass,
        "ALTER did not run to the end: {} (missed replies: {}; failure {:?})\n{text}",
        alter.detail,
        check(SoakCheckKind::MissedReplies).detail,
        soak.report.failure
    );
    let f = &soak.faults;
    assert!(
        f.vision_kills + f.vision_stops + f.vision_restarts >= 4,
        "{f:?}"
    );
    assert!(f.stalls >= 2, "{f:?}");
    assert!(f.forced_naks >= 2, "{f:?}");
    // The host saw the link faults: NAKs received, duplicates dropped.
    let link = soak.report.link.expect("the host's link counters");
    assert!(link.naks_received >= 1, "{link:?}");
    assert!(link.duplicates >= 1, "{link:?}");
    for kind in &SoakCheckKind::ALL[1..] {
        let c = check(*kind);
        assert!(c.pass, "{}: {}\n{text}", kind.name(), c.detail);
    }
    let missed = check(SoakCheckKind::MissedReplies);
    let ticks = soak.report.alter_ticks.unwrap_or(0);
    assert!(ticks > 900, "{ticks} ticks in 30 s");
    let host_missed = soak.report.missed_replies.unwrap_or(0);
    // The host learns of a miss from the next request: the last tick's may never reach it.
    assert!(
        by.total().abs_diff(host_missed) <= 1,
        "{} attributed, the host counted {host_missed}: {}",
        by.total(),
        missed.detail
    );
    // No miss of the host's own handling (one of the thread kept off its core by the machine
    // is a notice, with its measured delay), and then the soak passed.
    let own = servo_integration::misses_of_the_code(&soak.report);
    assert!(own.is_empty(), "{own:?}: {}", missed.detail);
    assert_eq!(o.status.code(), Some(0), "{text}");
}
