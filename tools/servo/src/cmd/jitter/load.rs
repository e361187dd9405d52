//! The load `servo jitter --load` puts on the other cores while it measures: busy loops, memory
//! traffic or system calls, one thread per core.

use super::*;

/// The cores other than `cpu` this process may use.
pub(super) fn other_cores(cpu: Option<usize>) -> Vec<usize> {
    let all: Vec<usize> =
        (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect();
    let others: Vec<usize> = all.iter().copied().filter(|c| Some(*c) != cpu).collect();
    if others.is_empty() { all } else { others }
}

/// Background load threads; stopped and joined on drop.
pub(super) struct Load {
    pub(super) kind: LoadKind,
    pub(super) stop: Arc<AtomicBool>,
    pub(super) threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    pub(super) fn start(kind: LoadKind, n: usize, cores: &[usize]) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::with_capacity(n);
        for i in 0..n {
            let stop = stop.clone();
            let core = cores.get(i % cores.len().max(1)).copied();
            threads.push(
                std::thread::Builder::new()
                    .name(format!("load-{i}"))
                    .spawn(move || {
                        if let Some(c) = core {
                            let _ = servo_rt::pin_to_cpu(c);
                        }
                        load_loop(kind, &stop);
                    })
                    .context("starting a load thread")?,
            );
        }
        Ok(Self {
            kind,
            stop,
            threads,
        })
    }

    pub(super) fn threads(&self) -> usize {
        self.threads.len()
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

pub(super) fn load_loop(kind: LoadKind, stop: &AtomicBool) {
    let mut buf = if matches!(kind, LoadKind::Memory | LoadKind::Mixed) {
        vec![0u8; 64 << 20]
    } else {
        Vec::new()
    };
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut phase = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let k = match kind {
            LoadKind::Mixed => {
                [LoadKind::Cpu, LoadKind::Memory, LoadKind::Syscall][(phase % 3) as usize]
            }
            k => k,
        };
        let until = monotonic_ns() + 10_000_000;
        while monotonic_ns() < until {
            match k {
                LoadKind::Cpu | LoadKind::Mixed => {
                    for _ in 0..1000 {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                    }
                }
                LoadKind::Memory => {
                    for i in (0..buf.len()).step_by(64).take(16384) {
                        let j = (i + (x as usize & 0xfff_ffc0)) % buf.len();
                        buf[j] = buf[j].wrapping_add(1);
                    }
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                }
                LoadKind::Syscall => {
                    for _ in 0..100 {
                        let _ = std::hint::black_box(std::fs::metadata("/"));
                    }
                }
            }
        }
        phase += 1;
    }
    std::hint::black_box((x, &buf));
}
