//! `servo rt-check` against fake /sys + /proc trees (`--root`): a machine fit for the
//! deployment passes, an unfit one fails with what to change, and `--fix` writes the fixes it
//! knows and nothing else.

use std::{fs, path::Path, process::Command};

fn put(root: &Path, rel: &str, content: &str) {
    let p = root.join(rel);
    fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
    fs::write(p, content).expect("write");
}

/// A 4-core PREEMPT_RT machine set up as docs/DEPLOY.md says, an FTDI adapter on ttyUSB0.
/// A /proc/PID/stat line with scheduling policy `policy` (field 41).
fn stat(pid: u32, comm: &str, policy: u32) -> String {
    let mut f = vec!["I".to_string()];
    f.extend(std::iter::repeat_n("0".to_string(), 37));
    f.push(policy.to_string());
    f.extend(std::iter::repeat_n("0".to_string(), 11));
    format!("{pid} ({comm}) {}\n", f.join(" "))
}

fn good_machine(root: &Path) {
    put(root, "sys/kernel/realtime", "1\n");
    put(root, "proc/sys/kernel/osrelease", "6.12.0-rt5-amd64\n");
    put(
        root,
        "proc/sys/kernel/version",
        "#1 SMP PREEMPT_RT Debian 6.12.9-1\n",
    );
    put(root, "sys/devices/system/cpu/online", "0-3\n");
    put(
        root,
        "proc/cmdline",
        "BOOT_IMAGE=/vmlinuz root=/dev/sda1 isolcpus=managed_irq,domain,1 nohz_full=1 rcu_nocbs=1 irqaffinity=0,2-3 quiet\n",
    );
    put(root, "proc/sys/kernel/sched_rt_runtime_us", "950000\n");
    put(
        root,
        "proc/self/status",
        "Name:\tservo\nCapEff:\t0000000000000000\n",
    );
    put(
        root,
        "proc/self/limits",
        "Limit                     Soft Limit           Hard Limit           Units\nMax locked memory         unlimited            unlimited            bytes\nMax realtime priority     99                   99\n",
    );
    put(
        root,
        "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor",
        "performance\n",
    );
    for (i, name, lat, dis) in [(0, "POLL", 0, 0), (1, "C1", 2, 0), (2, "C6", 133, 1)] {
        put(
            root,
            &format!("sys/devices/system/cpu/cpu1/cpuidle/state{i}/name"),
            name,
        );
        put(
            root,
            &format!("sys/devices/system/cpu/cpu1/cpuidle/state{i}/latency"),
            &lat.to_string(),
        );
        put(
            root,
            &format!("sys/devices/system/cpu/cpu1/cpuidle/state{i}/disable"),
            &dis.to_string(),
        );
    }
    put(
        root,
        "sys/devices/system/cpu/cpu1/topology/thread_siblings_list",
        "1\n",
    );
    put(root, "dev/ttyUSB0", "");
    put(root, "sys/class/tty/ttyUSB0/dev", "188:0\n");
    put(
        root,
        "sys/bus/usb-serial/devices/ttyUSB0/latency_timer",
        "1\n",
    );
    put(
        root,
        "proc/interrupts",
        "           CPU0       CPU1\n  0:         20          0   IO-APIC   2-edge      timer\n 30:       1000        200   PCI-MSI 327680-edge      xhci_hcd\n",
    );
    put(root, "proc/irq/30/smp_affinity_list", "1\n");
    put(
        root,
        "proc/mounts",
        "sysfs /sys sysfs rw 0 0\ntmpfs /dev/shm tmpfs rw,nosuid,nodev,size=262144k 0 0\n",
    );
    put(
        root,
        "sys/devices/system/clocksource/clocksource0/current_clocksource",
        "tsc\n",
    );
    put(
        root,
        "sys/devices/system/clocksource/clocksource0/available_clocksource",
        "tsc hpet acpi_pm\n",
    );
    // Unbound kernel workers raised to SCHED_FIFO; a normal task stays normal.
    put(
        root,
        "proc/61/stat",
        &stat(61, "kworker/u8:2-events_unbound", 1),
    );
    put(root, "proc/62/stat", &stat(62, "bash", 0));
    // The configuration of a real arm: stop when a real-time step is refused.
    let cfg =
        servo_config::DEFAULT_TOML.replacen("on_refused = \"degrade\"", "on_refused = \"stop\"", 1);
    assert!(cfg.contains("on_refused = \"stop\""));
    put(root, "servo.toml", &cfg);
}

/// The same machine, wrong in every way the check knows.
fn bad_machine(root: &Path) {
    good_machine(root);
    fs::remove_file(root.join("sys/kernel/realtime")).expect("rm");
    put(root, "servo.toml", servo_config::DEFAULT_TOML);
    put(
        root,
        "proc/sys/kernel/version",
        "#1 SMP PREEMPT_DYNAMIC Debian 6.12.9-1\n",
    );
    put(
        root,
        "proc/cmdline",
        "BOOT_IMAGE=/vmlinuz root=/dev/sda1 nohz_full=2 quiet\n",
    );
    put(
        root,
        "proc/self/limits",
        "Limit                     Soft Limit           Hard Limit           Units\nMax locked memory         65536                65536                bytes\nMax realtime priority     0                    0\n",
    );
    put(
        root,
        "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor",
        "powersave\n",
    );
    put(
        root,
        "sys/devices/system/cpu/cpu1/cpuidle/state2/disable",
        "0\n",
    );
    put(
        root,
        "sys/devices/system/cpu/cpu1/topology/thread_siblings_list",
        "1,3\n",
    );
    put(root, "sys/devices/system/cpu/smt/control", "on\n");
    put(
        root,
        "sys/bus/usb-serial/devices/ttyUSB0/latency_timer",
        "16\n",
    );
    put(root, "proc/irq/30/smp_affinity_list", "0-3\n");
    put(root, "proc/63/stat", &stat(63, "kworker/u8:0-flush-8:0", 0));
    put(
        root,
        "proc/mounts",
        "tmpfs /dev/shm tmpfs rw,nosuid,nodev,size=16384k 0 0\n",
    );
    put(
        root,
        "sys/devices/system/clocksource/clocksource0/current_clocksource",
        "hpet\n",
    );
}

/// `servo rt-check --json`, as its readers see it (the fields this test reads).
#[derive(Debug, serde::Deserialize)]
struct RtCheckJson {
    findings: Vec<FindingJson>,
    fixed: Vec<String>,
    pass: usize,
}

#[derive(Debug, serde::Deserialize)]
struct FindingJson {
    item: String,
    status: String,
    detail: String,
}

fn rt_check(root: &Path, extra: &[&str]) -> (i32, RtCheckJson) {
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["rt-check", "--json", "--serial", "/dev/ttyUSB0", "--config"])
        .arg(root.join("servo.toml"))
        .arg("--root")
        .arg(root)
        .args(extra)
        .output()
        .expect("run servo rt-check");
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "json: {e}: {} / {}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.code().expect("exit code"), v)
}

fn status<'a>(v: &'a RtCheckJson, item: &str) -> (&'a str, &'a str) {
    let f = v
        .findings
        .iter()
        .find(|f| f.item == item)
        .unwrap_or_else(|| panic!("no item {item} in {v:?}"));
    (f.status.as_str(), f.detail.as_str())
}

#[test]
fn a_fit_machine_passes_every_item() {
    let dir = tempfile::tempdir().expect("tempdir");
    good_machine(dir.path());
    let (code, v) = rt_check(dir.path(), &[]);
    let not_pass: Vec<_> = v.findings.iter().filter(|f| f.status != "PASS").collect();
    assert!(not_pass.is_empty(), "{not_pass:#?}");
    assert_eq!(code, 0);
    assert_eq!(v.pass, v.findings.len());
}

#[test]
fn an_unfit_machine_fails_and_says_what_to_change() {
    let dir = tempfile::tempdir().expect("tempdir");
    bad_machine(dir.path());
    let (code, v) = rt_check(dir.path(), &[]);
    assert_eq!(code, 1, "FAILs give exit code 1");
    for (item, want, says) in [
        ("kernel", "FAIL", "not PREEMPT_RT"),
        ("isolcpus", "FAIL", "add isolcpus=1"),
        ("nohz_full", "WARN", "lists [2] but not the control core 1"),
        ("rcu_nocbs", "WARN", "add rcu_nocbs=1"),
        ("irqaffinity", "WARN", "no irqaffinity="),
        ("rtprio limit", "FAIL", "RLIMIT_RTPRIO 0 < priority 80"),
        ("memlock limit", "FAIL", "RLIMIT_MEMLOCK 64 KiB"),
        ("cpu governor", "WARN", "governor powersave"),
        ("idle states", "WARN", "C6 (133 us)"),
        ("smt", "WARN", "shares its physical core with [3]"),
        ("usb latency timer", "FAIL", "latency_timer 16 ms"),
        ("serial irq", "WARN", "irq 30) is handled on [0, 1, 2, 3]"),
        (
            "tty workers",
            "WARN",
            "1 unbound kernel workers (kworker/u*) at SCHED_OTHER (1 real-time)",
        ),
        ("shared memory", "FAIL", "/dev/shm 16 MiB < 35 MiB"),
        ("clocksource", "WARN", "hpet"),
        ("on_refused", "WARN", "set \"stop\" for the arm"),
    ] {
        let (s, d) = status(&v, item);
        assert_eq!(s, want, "{item}: {d}");
        assert!(d.contains(says), "{item}: {d:?} should say {says:?}");
    }
    // Reads only: nothing changed.
    assert_eq!(
        fs::read_to_string(
            dir.path()
                .join("sys/bus/usb-serial/devices/ttyUSB0/latency_timer")
        )
        .expect("read"),
        "16\n"
    );
}

#[test]
fn fix_writes_the_fixable_items_and_checks_again() {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = dir.path();
    bad_machine(root);
    let (code, v) = rt_check(root, &["--fix"]);
    let read = |rel: &str| {
        fs::read_to_string(root.join(rel))
            .expect("read")
            .trim()
            .to_string()
    };
    assert_eq!(
        read("sys/bus/usb-serial/devices/ttyUSB0/latency_timer"),
        "1"
    );
    assert_eq!(
        read("sys/devices/system/cpu/cpu1/cpufreq/scaling_governor"),
        "performance"
    );
    assert_eq!(
        read("sys/devices/system/cpu/cpu1/cpuidle/state2/disable"),
        "1"
    );
    assert_eq!(
        read("sys/devices/system/cpu/cpu1/cpuidle/state1/disable"),
        "0",
        "shallow states stay"
    );
    assert_eq!(read("sys/devices/system/cpu/smt/control"), "off");
    assert_eq!(read("proc/irq/30/smp_affinity_list"), "1");
    assert_eq!(
        read("sys/devices/system/clocksource/clocksource0/current_clocksource"),
        "tsc"
    );
    for item in [
        "usb latency timer",
        "cpu governor",
        "idle states",
        "serial irq",
        "clocksource",
    ] {
        assert_eq!(status(&v, item).0, "PASS", "{item} after --fix");
    }
    // What needs a reboot or a limit is left and still fails.
    assert_eq!(status(&v, "kernel").0, "FAIL");
    assert_eq!(code, 1);
    assert!(v.fixed.len() >= 6, "{:?}", v.fixed);
}

#[test]
fn a_missing_serial_device_fails_by_name() {
    let dir = tempfile::tempdir().expect("tempdir");
    good_machine(dir.path());
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["rt-check", "--serial", "/dev/ttyUSB7", "--root"])
        .arg(dir.path())
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.lines()
            .any(|l| l.starts_with("FAIL  serial port")
                && l.contains("/dev/ttyUSB7: no such device")),
        "{text}"
    );
    assert!(
        text.trim_end().ends_with("PASS"),
        "a count line ends the output: {text}"
    );
}
