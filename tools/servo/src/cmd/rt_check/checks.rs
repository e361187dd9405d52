//! The items of `servo rt-check`, each a function of the machine ([`Sys`]) and what the
//! configuration asks for ([`Target`]), returning PASS / WARN / FAIL with what to change and,
//! where a file write fixes it, the fix.

use super::sys::{Sys, cmdline_value, has_capability, limit, parse_cpu_list};

mod limits;
pub use limits::*;
mod cpu;
pub use cpu::*;
mod devices;
pub use devices::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Status {
    Pass,
    Warn,
    Fail,
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Status::Pass => "PASS",
            Status::Warn => "WARN",
            Status::Fail => "FAIL",
        })
    }
}

/// File writes that fix an item (`--fix`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Fix {
    pub writes: Vec<(String, String)>,
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Finding {
    pub item: &'static str,
    pub status: Status,
    /// What was found and, unless PASS, what to change.
    pub detail: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fix: Option<Fix>,
}

fn finding(item: &'static str, status: Status, detail: impl Into<String>) -> Finding {
    Finding {
        item,
        status,
        detail: detail.into(),
        fix: None,
    }
}

/// What the deployment needs, from the configuration.
#[derive(Debug, Clone)]
pub struct Target {
    pub cpu: usize,
    pub priority: i32,
    /// The serial port (`/dev/ttyUSB0`), `None` for the simulated link.
    pub serial: Option<std::path::PathBuf>,
    /// Bytes of shared memory the frames need.
    pub shm_bytes: u64,
    /// `processes.control.on_refused` is "stop".
    pub stop_on_refused: bool,
}

/// Every item, in the order of the printout.
pub fn all(sys: &Sys, t: &Target) -> Vec<Finding> {
    let mut v = vec![kernel(sys), online(sys, t)];
    v.extend(isolation(sys, t));
    v.push(rt_throttling(sys));
    v.push(rtprio(sys, t));
    v.push(memlock(sys));
    v.push(governor(sys, t));
    v.push(idle_states(sys, t));
    v.push(smt(sys, t));
    v.extend(serial(sys, t));
    v.push(tty_workers(sys));
    v.push(shm(sys, t));
    v.push(clocksource(sys));
    v.push(on_refused(t));
    v
}

/// A real arm should not run with real-time steps refused.
pub fn on_refused(t: &Target) -> Finding {
    match (t.serial.is_some(), t.stop_on_refused) {
        (_, true) => finding(
            "on_refused",
            Status::Pass,
            "processes.control.on_refused = \"stop\": control exits when a real-time step is refused",
        ),
        (false, false) => finding(
            "on_refused",
            Status::Pass,
            "\"degrade\" with the simulated link",
        ),
        (true, false) => finding(
            "on_refused",
            Status::Warn,
            "processes.control.on_refused = \"degrade\" with a real serial port: a refused SCHED_FIFO or mlockall only gets a log line and the arm runs degraded; set \"stop\" for the arm",
        ),
    }
}

pub fn kernel(sys: &Sys) -> Finding {
    let release = sys.read("/proc/sys/kernel/osrelease").unwrap_or_default();
    let version = sys.read("/proc/sys/kernel/version").unwrap_or_default();
    if sys.read("/sys/kernel/realtime").as_deref() == Some("1") || version.contains("PREEMPT_RT") {
        return finding("kernel", Status::Pass, format!("PREEMPT_RT ({release})"));
    }
    let kind = if version.contains("PREEMPT_DYNAMIC") {
        "PREEMPT_DYNAMIC"
    } else if version.contains("PREEMPT") {
        "PREEMPT"
    } else {
        "not preemptible"
    };
    finding(
        "kernel",
        Status::Fail,
        format!(
            "{release} is {kind}, not PREEMPT_RT: install a PREEMPT_RT kernel (Debian: linux-image-rt-amd64; mainline >= 6.12 with CONFIG_PREEMPT_RT=y)"
        ),
    )
}

pub fn online(sys: &Sys, t: &Target) -> Finding {
    match sys
        .read("/sys/devices/system/cpu/online")
        .as_deref()
        .and_then(parse_cpu_list)
    {
        Some(cpus) if cpus.contains(&t.cpu) => finding(
            "control core",
            Status::Pass,
            format!("core {} is online ({} cores)", t.cpu, cpus.len()),
        ),
        Some(cpus) => finding(
            "control core",
            Status::Fail,
            format!(
                "core {} is not online (online: {cpus:?}): change processes.control.cpu",
                t.cpu
            ),
        ),
        None => finding(
            "control core",
            Status::Warn,
            "cannot read /sys/devices/system/cpu/online",
        ),
    }
}

pub fn isolation(sys: &Sys, t: &Target) -> Vec<Finding> {
    let cmdline = sys.read("/proc/cmdline").unwrap_or_default();
    let c = t.cpu;
    let mut out = Vec::new();
    for (key, item, missing_status, why) in [
        (
            "isolcpus",
            "isolcpus",
            Status::Fail,
            "the scheduler puts other tasks on it",
        ),
        (
            "nohz_full",
            "nohz_full",
            Status::Warn,
            "the scheduler tick interrupts it every ms",
        ),
        (
            "rcu_nocbs",
            "rcu_nocbs",
            Status::Warn,
            "RCU callbacks run on it",
        ),
    ] {
        let listed = cmdline_value(&cmdline, key).and_then(parse_cpu_list);
        out.push(match listed {
            Some(cpus) if cpus.contains(&c) => finding(item, Status::Pass, format!("core {c} in {key}={}", cmdline_value(&cmdline, key).unwrap_or(""))),
            Some(cpus) => finding(
                item,
                missing_status,
                format!("{key} lists {cpus:?} but not the control core {c}: {why}; set {key}={c} on the kernel command line"),
            ),
            None => finding(item, missing_status, format!("no {key}= on the kernel command line: {why}; add {key}={c}")),
        });
    }
    let irq = cmdline_value(&cmdline, "irqaffinity").and_then(parse_cpu_list);
    out.push(match irq {
        Some(cpus) if !cpus.contains(&c) => finding("irqaffinity", Status::Pass, format!("interrupts default to {cpus:?}, not core {c}")),
        Some(_) => finding("irqaffinity", Status::Warn, format!("irqaffinity= includes the control core {c}: leave it out")),
        None => finding(
            "irqaffinity",
            Status::Warn,
            format!("no irqaffinity= on the kernel command line: device interrupts may land on core {c}; add irqaffinity=<the other cores>"),
        ),
    });
    out
}

/// The kernel's unbound workers (`kworker/u*`) carry a tty's received bytes (serial port and
/// pseudo-terminal alike) from the flip buffer to the reading process. At SCHED_OTHER they
/// wait behind every normal task: on the 2-core development VM under a load of 2 to 3, a
/// pseudo-terminal's one-way latency had p99 0.7 to 0.9 ms with them at SCHED_OTHER and
/// 0.22 ms with them at SCHED_FIFO 1 (docs/ALTER.md). No file write fixes it (new workers start
/// at SCHED_OTHER), so it is a warning with the command.
pub fn tty_workers(sys: &Sys) -> Finding {
    let (mut normal, mut rt) = (0usize, 0usize);
    for e in sys.list("/proc") {
        if !e.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Some(stat) = sys.read(&format!("/proc/{e}/stat")) else {
            continue;
        };
        // `pid (comm) state ...`: the name may hold spaces; the policy is field 41.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        if !stat[open + 1..close].starts_with("kworker/u") {
            continue;
        }
        match stat[close + 1..]
            .split_whitespace()
            .nth(38)
            .and_then(|p| p.parse::<u32>().ok())
        {
            Some(0) | Some(3) | Some(5) => normal += 1,
            Some(_) => rt += 1,
            None => {}
        }
    }
    match (normal, rt) {
        (0, 0) => finding(
            "tty workers",
            Status::Pass,
            "no unbound kernel worker seen in /proc",
        ),
        (0, n) => finding(
            "tty workers",
            Status::Pass,
            format!("{n} unbound kernel workers, all real-time"),
        ),
        (n, r) => finding(
            "tty workers",
            Status::Warn,
            format!(
                "{n} unbound kernel workers (kworker/u*) at SCHED_OTHER ({r} real-time): they carry the serial port's received bytes to the driver and wait behind normal tasks under load (pty p99 0.7-0.9 ms against 0.22 ms at SCHED_FIFO 1 here); \
                 run `for p in $(pgrep kworker/u); do chrt -f -p 1 $p; done` after boot and again when workers are added, or keep other load off the machine"
            ),
        ),
    }
}

pub fn rt_throttling(sys: &Sys) -> Finding {
    match sys
        .read("/proc/sys/kernel/sched_rt_runtime_us")
        .and_then(|s| s.parse::<i64>().ok())
    {
        Some(-1) => finding(
            "rt throttling",
            Status::Pass,
            "off (sched_rt_runtime_us = -1)",
        ),
        Some(v) => finding(
            "rt throttling",
            Status::Pass,
            format!(
                "real-time tasks may use {} ms of each second (a runaway loop cannot hang the machine)",
                v / 1000
            ),
        ),
        None => finding(
            "rt throttling",
            Status::Warn,
            "cannot read /proc/sys/kernel/sched_rt_runtime_us",
        ),
    }
}
