//! Reading (and, for `--fix`, writing) the machine's /sys and /proc under a root folder, so the
//! checks run against a fake tree in tests; CPU list parsing (`1-3,5`).

use std::path::{Path, PathBuf};

/// The machine seen through a root folder (`/` normally).
#[derive(Debug, Clone)]
pub struct Sys {
    root: PathBuf,
}

impl Sys {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// `rel` (an absolute path like `/proc/cmdline`) under the root.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel.trim_start_matches('/'))
    }

    /// The trimmed content of a file, or `None` when it does not exist or cannot be read.
    pub fn read(&self, rel: &str) -> Option<String> {
        std::fs::read_to_string(self.path(rel))
            .ok()
            .map(|s| s.trim().to_string())
    }

    pub fn exists(&self, rel: &str) -> bool {
        self.path(rel).exists()
    }

    /// Write `value` to a sysfs/procfs file (for `--fix`).
    pub fn write(&self, rel: &str, value: &str) -> Result<(), String> {
        std::fs::write(self.path(rel), value)
            .map_err(|e| format!("writing {value:?} to {rel}: {e}"))
    }

    /// Entries of a folder, sorted (empty when it does not exist).
    pub fn list(&self, rel: &str) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.path(rel))
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    /// Where a device node's symlink points, under the root (`/dev/serial/by-id/...`).
    pub fn canonical_name(&self, dev: &Path) -> Option<String> {
        let p = if dev.is_absolute() {
            self.path(&dev.to_string_lossy())
        } else {
            dev.to_path_buf()
        };
        let real = std::fs::canonicalize(&p).unwrap_or(p);
        real.file_name().map(|n| n.to_string_lossy().into_owned())
    }
}

/// Parse a CPU list: `1`, `0-3`, `1,3-5`; tolerates the flags of `isolcpus=`
/// (`managed_irq,domain,1-3`) by skipping non-numeric items. `None` when nothing numeric.
pub fn parse_cpu_list(s: &str) -> Option<Vec<usize>> {
    let mut cpus = Vec::new();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let item = item.split(':').next().unwrap_or(item); // 0-7:2/4 group syntax: take the range
        if let Some((a, b)) = item.split_once('-') {
            if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>())
                && a <= b
                && b - a < 8192
            {
                cpus.extend(a..=b);
            }
        } else if let Ok(c) = item.parse() {
            cpus.push(c);
        }
    }
    (!cpus.is_empty()).then_some(cpus)
}

/// The value of `key=` on a kernel command line (last one wins, as in the kernel).
pub fn cmdline_value<'a>(cmdline: &'a str, key: &str) -> Option<&'a str> {
    cmdline
        .split_whitespace()
        .filter_map(|w| w.strip_prefix(key)?.strip_prefix('='))
        .next_back()
}

/// A hexadecimal capability mask line of /proc/self/status (`CapEff:\t000001ffffffffff`).
pub fn has_capability(status: &str, bit: u32) -> bool {
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .is_some_and(|mask| mask & (1 << bit) != 0)
}

/// Soft limit of a row of /proc/self/limits (`Max realtime priority  0  0`): `None` unknown,
/// `Some(u64::MAX)` unlimited.
pub fn limit(limits: &str, row: &str) -> Option<u64> {
    let rest = limits.lines().find_map(|l| l.strip_prefix(row))?;
    let soft = rest.split_whitespace().next()?;
    if soft == "unlimited" {
        Some(u64::MAX)
    } else {
        soft.parse().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists() {
        assert_eq!(parse_cpu_list("1"), Some(vec![1]));
        assert_eq!(parse_cpu_list("0-2,5"), Some(vec![0, 1, 2, 5]));
        assert_eq!(parse_cpu_list("managed_irq,domain,1-2"), Some(vec![1, 2]));
        assert_eq!(parse_cpu_list("nohz,"), None);
    }

    #[test]
    fn cmdline_values() {
        let c = "BOOT_IMAGE=/vmlinuz root=/dev/sda1 isolcpus=1 nohz_full=1-3 quiet";
        assert_eq!(cmdline_value(c, "isolcpus"), Some("1"));
        assert_eq!(cmdline_value(c, "nohz_full"), Some("1-3"));
        assert_eq!(cmdline_value(c, "rcu_nocbs"), None);
    }

    #[test]
    fn limits_and_caps() {
        let l = "Limit                     Soft Limit           Hard Limit           Units\nMax locked memory         8388608              8388608              bytes\nMax realtime priority     unlimited            unlimited\n";
        assert_eq!(limit(l, "Max locked memory"), Some(8388608));
        assert_eq!(limit(l, "Max realtime priority"), Some(u64::MAX));
        assert!(has_capability("CapEff:\t0000000000800000\n", 23));
        assert!(!has_capability("CapEff:\t0000000000000000\n", 23));
    }
}
