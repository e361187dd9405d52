//! The checks of `servo soak`: every missed reply attributed to its cause and none to the host
//! or to nothing; ALTER to the end; no correction over the per-tick limit; poses back within a
//! second of every vision fault; every process's memory flat; every histogram log and the
//! telemetry readable to the end.

use servo_report::{RunReport, soak::SoakCheckKind};
use servo_supervisor::{FaultPlan, Role, Run};

use super::TICK_S;

/// Time from the supervisor's start to the first ALTER request, at most, seconds.
const STARTUP_S: f64 = 3.0;
/// Fewer memory samples of a process than this and its flatness is not judged (a failure).
const MEMORY_MIN_SAMPLES: usize = 6;

/// One check's verdict.
#[derive(Debug)]
pub struct Check {
    pub kind: SoakCheckKind,
    pub pass: bool,
    pub detail: String,
    /// The figures behind it.
    pub value: serde_json::Value,
}

/// Every check of a soak `run` (its `report`, its `plan`); memory is judged from `warmup_s`.
pub fn all(
    run: &Run,
    rep: &RunReport,
    plan: &FaultPlan,
    warmup_s: f64,
) -> anyhow::Result<Vec<Check>> {
    let out = &run.out;
    let stall_len = plan.simulator.stall_ticks;
    let mut checks = Vec::new();

    // 1. Missed replies, each attributed to its cause from the simulator's record of the run
    //    and the host's telemetry: the host late, the transport (pseudo-terminal, kernel
    //    workers) late, either of the two (the evidence cannot tell), the simulator late, a
    //    link error (a fault injected in the tick or just before it). What fails: a miss the
    //    host's own handling caused (the request read to the reply written took most of the
    //    host's part), and what the records cannot explain. A host-late miss from the thread
    //    kept off its core (woken late past its own deadline: this machine's scheduling, which
    //    `servo jitter` and cyclictest measure) is reported, with its delay, and does not fail.
    let stalls = &plan.simulator.stall_at;
    let by = rep.misses_by_cause();
    let missed = rep.missed_replies.unwrap_or(0);
    let ticks: Vec<&servo_report::Attribution> = rep.misses.iter().flat_map(|m| &m.ticks).collect();
    let failing: Vec<&&servo_report::Attribution> = ticks
        .iter()
        .filter(|m| m.host_handling_late() || m.cause == servo_report::MissCause::Unexplained)
        .collect();
    let scheduled: Vec<&&servo_report::Attribution> = ticks
        .iter()
        .filter(|m| m.cause == servo_report::MissCause::HostLate && !m.host_handling_late())
        .collect();
    checks.push(Check {
        kind: SoakCheckKind::MissedReplies,
        pass: by.is_some() && failing.is_empty(),
        detail: match by {
            Some(c) => {
                // The misses that fail the soak, and the host's scheduling delays, each with
                // its evidence, so a reader can see why.
                let list = |v: &[&&servo_report::Attribution]| {
                    v.iter()
                        .take(10)
                        .map(|m| m.explain())
                        .collect::<Vec<_>>()
                        .join("; ")
                };
                format!(
                    "{missed} missed: host late {} ({} of them the thread kept off its core), transport late {}, host or transport {}, simulator late {}, link error {}, unexplained {}{}{}",
                    c.host_late,
                    scheduled.len(),
                    c.transport_late,
                    c.host_or_transport,
                    c.simulator_late,
                    c.link_error,
                    c.unexplained,
                    if failing.is_empty() {
                        String::new()
                    } else {
                        format!("; failing: {}", list(&failing))
                    },
                    if scheduled.is_empty() {
                        String::new()
                    } else {
                        format!("; scheduling: {}", list(&scheduled))
                    }
                )
            }
            None => format!("{missed} missed, not attributed (no simulator record of the run)"),
        },
        value: serde_json::json!({
            "missed": missed, "by_cause": by, "late_ticks": run.seen.late_ticks,
            "stall_ticks": stalls,
        }),
    });

    // 2. ALTER ran to the end and was ended by the host, with requests all the way: a link
    //    that dies quietly while both ends wait is not "to the end" (the stalled ticks are
    //    the simulator's, not missing requests).
    let by_host = rep.alter_ended_by == Some(servo_report::EndedBy::Host);
    let ended = rep
        .alter_ended_by
        .map_or("nobody (no control summary)".to_string(), |e| {
            format!("{e:?}").to_lowercase()
        });
    let ticks = rep.alter_ticks.unwrap_or(0);
    let run_s = rep.duration_s;
    let expected =
        (run_s - STARTUP_S).max(0.0) / TICK_S - (stalls.len() as u64 * stall_len as u64) as f64;
    let covered = ticks as f64 >= 0.97 * expected;
    checks.push(Check {
        kind: SoakCheckKind::AlterToTheEnd,
        pass: rep.failure.is_none() && by_host && covered,
        detail: format!(
            "ended by {ended}, failure {}, {ticks} requests for about {expected:.0} ticks of the run",
            rep.failure.as_deref().unwrap_or("none")
        ),
        value: serde_json::json!({"ended_by": ended, "requests": ticks, "expected": expected}),
    });

    // 3. The per-tick limit held.
    let (mm, lim_mm) = (rep.max_step_mm, rep.step_limit_mm);
    let (deg, lim_deg) = (rep.max_step_deg, rep.step_limit_deg);
    checks.push(Check {
        kind: SoakCheckKind::PerTickLimit,
        pass: mm <= lim_mm * (1.0 + 1e-6) && deg <= lim_deg * (1.0 + 1e-6),
        detail: format!(
            "largest correction {mm:.3} mm / {deg:.3} deg, limit {lim_mm} mm / {lim_deg} deg"
        ),
        value: serde_json::json!({"mm": mm, "deg": deg}),
    });

    // 4. Poses back within 1 s of every vision fault (after SIGCONT for a stop).
    let gaps: Vec<f64> = run.recoveries().iter().map(|(t, b)| b - t).collect();
    let worst = gaps.iter().copied().fold(
        0.0,
        |a: f64, g| if g.is_nan() { f64::INFINITY } else { a.max(g) },
    );
    checks.push(Check {
        kind: SoakCheckKind::PosesBackWithin1S,
        pass: worst <= 1.0,
        detail: format!("{} vision faults, slowest return {worst:.2} s", gaps.len()),
        value: serde_json::json!(gaps),
    });

    // 5. Memory flat: per process role, the median resident size of the last quarter against
    //    the first quarter's (after the warm-up); vision's samples span its restarts.
    let mut grew = Vec::new();
    let mut details = Vec::new();
    for role in [Role::Control, Role::Camera, Role::Vision, Role::Simulator] {
        let name = role.name();
        let v: Vec<u64> = run
            .memory
            .iter()
            .filter(|m| m.role == role && m.t_s >= warmup_s)
            .map(|m| m.rss_kib)
            .collect();
        if v.len() < MEMORY_MIN_SAMPLES {
            details.push(format!("{name}: {} samples", v.len()));
            continue;
        }
        let q = v.len() / 4;
        let (first, last) = (median(&v[..q]), median(&v[v.len() - q..]));
        let growth = last as i64 - first as i64;
        let allowed = (first as f64 * 0.05).max(2048.0) as i64;
        if growth > allowed {
            grew.push(name);
        }
        details.push(format!("{name} {first} -> {last} KiB"));
    }
    checks.push(Check {
        kind: SoakCheckKind::MemoryFlat,
        pass: grew.is_empty() && !details.iter().any(|d| d.ends_with(" samples")),
        detail: format!(
            "{}{}",
            details.join(", "),
            if grew.is_empty() {
                String::new()
            } else {
                format!("; grew: {}", grew.join(", "))
            }
        ),
        value: serde_json::json!(grew),
    });

    // 6. Every histogram log and the telemetry readable to the end.
    let mut bad = Vec::new();
    let mut logs = 0;
    for e in std::fs::read_dir(out)? {
        let p = e?.path();
        if p.extension().and_then(|x| x.to_str()) != Some("hlog") {
            continue;
        }
        logs += 1;
        match servo_latency::read_log(&p) {
            Ok(l) if !l.intervals.is_empty() && l.truncated_line.is_none() => {}
            Ok(l) => bad.push(format!(
                "{}: {} intervals, truncated line {:?}",
                p.display(),
                l.intervals.len(),
                l.truncated_line
            )),
            Err(e) => bad.push(format!("{e}")),
        }
    }
    let telemetry = out.join("telemetry.csv");
    // Every row of every file it rotated into, each checked against the columns.
    let rows = match servo_report::read_telemetry(&telemetry) {
        Ok(r) => r.len() as u64,
        Err(e) => {
            bad.push(e.to_string());
            0
        }
    };
    let ticks = rep.alter_ticks.unwrap_or(0);
    if rows + 2 < ticks * 9 / 10 {
        bad.push(format!("telemetry.csv has {rows} rows for {ticks} ticks"));
    }
    checks.push(Check {
        kind: SoakCheckKind::LogsIntact,
        pass: bad.is_empty() && logs > 0,
        detail: if bad.is_empty() {
            format!(
                "{logs} histogram logs read to the end, telemetry.csv {rows} rows for {ticks} ticks"
            )
        } else {
            bad.join("; ")
        },
        value: serde_json::json!({"hlogs": logs, "telemetry_rows": rows}),
    });
    Ok(checks)
}

fn median(v: &[u64]) -> u64 {
    let mut s = v.to_vec();
    s.sort_unstable();
    s[s.len() / 2]
}
