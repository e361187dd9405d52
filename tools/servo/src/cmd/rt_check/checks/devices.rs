//! The serial line, its interrupts, the shared-memory file system and the clock source.

use super::*;

pub fn serial(sys: &Sys, t: &Target) -> Vec<Finding> {
    let Some(dev) = &t.serial else {
        return vec![finding(
            "serial port",
            Status::Pass,
            "simulated link (pseudo-terminal): no serial hardware to check",
        )];
    };
    let on_root = if dev.is_absolute() {
        sys.path(&dev.to_string_lossy())
    } else {
        dev.clone()
    };
    if !on_root.exists() {
        return vec![finding(
            "serial port",
            Status::Fail,
            format!(
                "{}: no such device (check the cable and link.port)",
                dev.display()
            ),
        )];
    }
    let Some(name) = sys.canonical_name(dev) else {
        return vec![finding(
            "serial port",
            Status::Fail,
            format!("{}: no such device", dev.display()),
        )];
    };
    let mut out = Vec::new();
    if !sys.exists(&format!("/sys/class/tty/{name}")) {
        out.push(finding(
            "serial port",
            Status::Fail,
            format!(
                "{} ({name}) is not a tty the kernel knows (/sys/class/tty/{name})",
                dev.display()
            ),
        ));
        return out;
    }
    out.push(finding(
        "serial port",
        Status::Pass,
        format!("{} is {name}", dev.display()),
    ));
    if name.starts_with("ttyUSB") {
        let rel = format!("/sys/bus/usb-serial/devices/{name}/latency_timer");
        out.push(match sys.read(&rel).and_then(|v| v.parse::<u32>().ok()) {
            Some(ms) if ms <= 1 => finding("usb latency timer", Status::Pass, format!("{name}: {ms} ms")),
            Some(ms) => Finding {
                item: "usb latency timer",
                status: if ms > 4 { Status::Fail } else { Status::Warn },
                detail: format!("{name}: latency_timer {ms} ms holds every reply that long (of a 28 ms tick); set 1 (--fix, or a udev rule: deploy/99-servo-ftdi.rules)"),
                fix: Some(Fix { writes: vec![(rel, "1".into())] }),
            },
            None => finding("usb latency timer", Status::Pass, format!("{name}: no latency_timer (not an FTDI adapter)")),
        });
        out.push(usb_irq(sys, t));
    } else {
        out.push(tty_irq(sys, t, &name));
    }
    out
}

pub(super) fn irq_finding(sys: &Sys, t: &Target, irq: &str, what: &str) -> Finding {
    let rel = format!("/proc/irq/{irq}/smp_affinity_list");
    match sys.read(&rel).as_deref().and_then(parse_cpu_list) {
        Some(cpus) if cpus == [t.cpu] => finding(
            "serial irq",
            Status::Pass,
            format!(
                "{what} (irq {irq}) is handled on the control core {}",
                t.cpu
            ),
        ),
        Some(cpus) => Finding {
            item: "serial irq",
            status: Status::Warn,
            detail: format!(
                "{what} (irq {irq}) is handled on {cpus:?}: put it on the control core {} next to its reader (--fix)",
                t.cpu
            ),
            fix: Some(Fix {
                writes: vec![(rel, t.cpu.to_string())],
            }),
        },
        None => finding(
            "serial irq",
            Status::Warn,
            format!("{what}: cannot read {rel}"),
        ),
    }
}

pub(super) fn tty_irq(sys: &Sys, t: &Target, name: &str) -> Finding {
    match sys.read(&format!("/sys/class/tty/{name}/irq")) {
        Some(irq) if irq != "0" => irq_finding(sys, t, &irq, name),
        _ => finding(
            "serial irq",
            Status::Warn,
            format!("{name}: its interrupt is not shown in /sys/class/tty/{name}/irq"),
        ),
    }
}

pub(super) fn usb_irq(sys: &Sys, t: &Target) -> Finding {
    let interrupts = sys.read("/proc/interrupts").unwrap_or_default();
    let irq = interrupts
        .lines()
        .find(|l| l.contains("xhci_hcd") || l.contains("ehci_hcd"))
        .and_then(|l| l.split(':').next())
        .map(|s| s.trim().to_string());
    match irq {
        Some(irq) => irq_finding(sys, t, &irq, "the USB host controller"),
        None => finding(
            "serial irq",
            Status::Warn,
            "no xhci/ehci interrupt in /proc/interrupts for the USB adapter",
        ),
    }
}

pub fn shm(sys: &Sys, t: &Target) -> Finding {
    let mounts = sys.read("/proc/mounts").unwrap_or_default();
    let line = mounts
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some("/dev/shm"));
    let Some(line) = line else {
        return finding(
            "shared memory",
            Status::Fail,
            "/dev/shm is not mounted: iceoryx2 needs it (mount -t tmpfs tmpfs /dev/shm)",
        );
    };
    let size = line
        .split_whitespace()
        .nth(3)
        .and_then(|opts| opts.split(',').find_map(|o| o.strip_prefix("size=")))
        .and_then(parse_size)
        .or_else(|| statvfs_bytes(&sys.path("/dev/shm")));
    let need = t.shm_bytes;
    match size {
        Some(s) if s >= need => finding(
            "shared memory",
            Status::Pass,
            format!(
                "/dev/shm {} MiB >= {} MiB the frames need",
                s >> 20,
                need.div_ceil(1 << 20)
            ),
        ),
        Some(s) => finding(
            "shared memory",
            Status::Fail,
            format!(
                "/dev/shm {} MiB < {} MiB the frames need: mount -o remount,size={}M /dev/shm",
                s >> 20,
                need.div_ceil(1 << 20),
                (need >> 20) * 2
            ),
        ),
        None => finding(
            "shared memory",
            Status::Warn,
            "cannot tell the size of /dev/shm",
        ),
    }
}

pub(super) fn parse_size(s: &str) -> Option<u64> {
    let (num, mult) = match s.chars().last()? {
        'k' | 'K' => (&s[..s.len() - 1], 1u64 << 10),
        'm' | 'M' => (&s[..s.len() - 1], 1 << 20),
        'g' | 'G' => (&s[..s.len() - 1], 1 << 30),
        _ => (s, 1),
    };
    num.parse::<u64>().ok().map(|n| n * mult)
}

pub(super) fn statvfs_bytes(path: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    // SAFETY: `c` is a valid NUL-terminated path, `st` a valid out-pointer.
    unsafe {
        let mut st: libc::statvfs = std::mem::zeroed();
        (libc::statvfs(c.as_ptr(), &mut st) == 0).then(|| st.f_blocks as u64 * st.f_frsize as u64)
    }
}

pub fn clocksource(sys: &Sys) -> Finding {
    let base = "/sys/devices/system/clocksource/clocksource0";
    let current = sys.read(&format!("{base}/current_clocksource"));
    let available = sys
        .read(&format!("{base}/available_clocksource"))
        .unwrap_or_default();
    match current.as_deref() {
        Some("tsc") => finding(
            "clocksource",
            Status::Pass,
            "tsc (clock_gettime in the vDSO, no system call)",
        ),
        Some(c @ ("kvm-clock" | "hyperv_clocksource_tsc_page" | "arch_sys_counter")) => finding(
            "clocksource",
            Status::Pass,
            format!("{c} (read in the vDSO)"),
        ),
        Some(c) => {
            let mut f = finding(
                "clocksource",
                Status::Warn,
                format!("{c}: every clock read is a slow hardware access; use tsc"),
            );
            if available.split_whitespace().any(|a| a == "tsc") {
                f.detail.push_str(" (--fix)");
                f.fix = Some(Fix {
                    writes: vec![(format!("{base}/current_clocksource"), "tsc".into())],
                });
            } else {
                f.detail
                    .push_str(" (not offered here: check tsc=reliable on the kernel command line)");
            }
            f
        }
        None => finding(
            "clocksource",
            Status::Warn,
            "cannot read the current clocksource",
        ),
    }
}
