//! CPU wake-up latency limit through PM QoS (`/dev/cpu_dma_latency`): while the guard lives,
//! no core enters an idle state whose exit takes longer than the limit (0 = poll, never
//! sleep). What cyclictest does by default; a real-time process holds it for its whole run.
//! Called before the loop; may allocate.

use std::{fs::File, io::Write, path::Path};

use crate::{RtError, RtStep};

/// The PM QoS request; released when dropped (the kernel drops it with the file).
#[derive(Debug)]
pub struct CpuLatencyGuard {
    _file: File,
    /// The limit held, microseconds.
    pub max_us: i32,
}

/// The PM QoS device.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

impl CpuLatencyGuard {
    /// Hold the wake-up latency of every core at or below `max_us` microseconds.
    pub fn hold(max_us: i32) -> Result<Self, RtError> {
        Self::hold_at(Path::new(CPU_DMA_LATENCY), max_us)
    }

    /// As [`hold`](Self::hold) with another device path (tests).
    pub fn hold_at(path: &Path, max_us: i32) -> Result<Self, RtError> {
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| refusal(&e))?;
        file.write_all(&max_us.max(0).to_ne_bytes())
            .map_err(|e| refusal(&e))?;
        Ok(Self {
            _file: file,
            max_us: max_us.max(0),
        })
    }
}

fn refusal(e: &std::io::Error) -> RtError {
    let errno = e.raw_os_error().unwrap_or(libc::EIO);
    match errno {
        libc::EACCES | libc::EPERM => RtError::Refused {
            step: RtStep::CpuLatency,
            errno,
            hint: format!(
                "{CPU_DMA_LATENCY} is writable by root only (or a udev rule giving the servo group write access)"
            ),
        },
        libc::ENOENT => RtError::Refused {
            step: RtStep::CpuLatency,
            errno,
            hint: format!("no {CPU_DMA_LATENCY} on this kernel (CONFIG_CPU_IDLE off?)"),
        },
        _ => RtError::Failed {
            step: RtStep::CpuLatency,
            errno,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_or_is_refused_clearly() {
        match CpuLatencyGuard::hold(0) {
            Ok(g) => assert_eq!(g.max_us, 0),
            Err(e) => {
                assert!(e.is_refusal(), "{e}");
                eprintln!("PM QoS refused here: {e} (test continues degraded)");
            }
        }
    }

    #[test]
    fn writes_the_limit_as_a_binary_i32() {
        let dir = std::env::temp_dir().join(format!("servo-rt-pmqos-{}", std::process::id()));
        std::fs::write(&dir, b"").expect("create");
        let g = CpuLatencyGuard::hold_at(&dir, 25).expect("hold");
        assert_eq!(std::fs::read(&dir).expect("read"), 25i32.to_ne_bytes());
        drop(g);
        let _ = std::fs::remove_file(&dir);
    }

    #[test]
    fn a_missing_device_is_a_refusal_naming_it() {
        let e = CpuLatencyGuard::hold_at(Path::new("/nonexistent/cpu_dma_latency"), 0).unwrap_err();
        assert!(e.is_refusal());
        assert!(
            e.to_string()
                .starts_with("PM QoS cpu latency refused: no /dev/cpu_dma_latency"),
            "{e}"
        );
    }
}
