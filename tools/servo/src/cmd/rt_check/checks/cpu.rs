//! The cores' own settings: the frequency governor, the idle states' exit latency, SMT siblings.

use super::*;

pub fn governor(sys: &Sys, t: &Target) -> Finding {
    let rel = format!(
        "/sys/devices/system/cpu/cpu{}/cpufreq/scaling_governor",
        t.cpu
    );
    match sys.read(&rel) {
        None => finding(
            "cpu governor",
            Status::Pass,
            format!(
                "core {}: no frequency scaling exposed (fixed clock or VM)",
                t.cpu
            ),
        ),
        Some(g) if g == "performance" => finding(
            "cpu governor",
            Status::Pass,
            format!("core {}: performance", t.cpu),
        ),
        Some(g) => Finding {
            item: "cpu governor",
            status: Status::Warn,
            detail: format!(
                "core {}: governor {g}: frequency changes stall the core; set performance (--fix)",
                t.cpu
            ),
            fix: Some(Fix {
                writes: vec![(rel, "performance".into())],
            }),
        },
    }
}

/// Idle states deeper than this exit latency cost the loop at every wake-up.
pub(super) const MAX_IDLE_EXIT_US: u64 = 10;

pub fn idle_states(sys: &Sys, t: &Target) -> Finding {
    let base = format!("/sys/devices/system/cpu/cpu{}/cpuidle", t.cpu);
    let states: Vec<String> = sys
        .list(&base)
        .into_iter()
        .filter(|s| s.starts_with("state"))
        .collect();
    if states.is_empty() {
        return finding(
            "idle states",
            Status::Pass,
            format!("core {}: no cpuidle states exposed", t.cpu),
        );
    }
    let mut deep = Vec::new();
    let mut writes = Vec::new();
    for s in &states {
        let latency: u64 = sys
            .read(&format!("{base}/{s}/latency"))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        let disabled = sys.read(&format!("{base}/{s}/disable")).as_deref() == Some("1");
        if latency > MAX_IDLE_EXIT_US && !disabled {
            let name = sys
                .read(&format!("{base}/{s}/name"))
                .unwrap_or_else(|| s.clone());
            deep.push(format!("{name} ({latency} us)"));
            writes.push((format!("{base}/{s}/disable"), "1".into()));
        }
    }
    if deep.is_empty() {
        finding(
            "idle states",
            Status::Pass,
            format!(
                "core {}: no enabled state exits slower than {MAX_IDLE_EXIT_US} us",
                t.cpu
            ),
        )
    } else {
        Finding {
            item: "idle states",
            status: Status::Warn,
            detail: format!(
                "core {}: deep idle states enabled: {}; disable them (--fix) or boot with processor.max_cstate=1 intel_idle.max_cstate=0",
                t.cpu,
                deep.join(", ")
            ),
            fix: Some(Fix { writes }),
        }
    }
}

pub fn smt(sys: &Sys, t: &Target) -> Finding {
    let siblings = sys
        .read(&format!(
            "/sys/devices/system/cpu/cpu{}/topology/thread_siblings_list",
            t.cpu
        ))
        .as_deref()
        .and_then(parse_cpu_list)
        .unwrap_or_else(|| vec![t.cpu]);
    let others: Vec<usize> = siblings.into_iter().filter(|&c| c != t.cpu).collect();
    if others.is_empty() {
        return finding(
            "smt",
            Status::Pass,
            format!("core {} has no SMT sibling", t.cpu),
        );
    }
    let mut f = finding(
        "smt",
        Status::Warn,
        format!(
            "core {} shares its physical core with {others:?}: whatever runs there slows the loop; turn SMT off (--fix, or nosmt on the kernel command line) or isolate the sibling too",
            t.cpu
        ),
    );
    if sys.exists("/sys/devices/system/cpu/smt/control") {
        f.fix = Some(Fix {
            writes: vec![("/sys/devices/system/cpu/smt/control".into(), "off".into())],
        });
    }
    f
}
