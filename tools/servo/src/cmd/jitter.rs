//! `servo jitter`: what the real-time core will see, measured the way cyclictest measures it.
//!
//! A thread pinned to `--cpu`, SCHED_FIFO at `--priority`, memory locked, wakes on absolute
//! CLOCK_MONOTONIC deadlines every `--interval-us` ([`servo_rt::PeriodicTimer`]) for
//! `--duration-s` and records its wake-up latency (woke - deadline) through the wait-free sink
//! into a preallocated HdrHistogram ([`servo_latency`]). A line per second, a final table,
//! `--json`, `--hlog FILE`; `--load` runs a background load on the other cores meanwhile.
//!
//! `--serial PATH` measures a live ALTER link instead: see [`serial`]; `--udp ADDR:PORT` a
//! live KUKA RSI link, or ABB EGM link with `link.robot = "abb-egm"`: see [`udp`].

mod report;
mod serial;
mod udp;

use report::{live_line, print_periods};
pub use report::{table, to_json};

use std::{
    path::PathBuf,
    process::ExitCode,
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::Duration,
};

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use servo_config::{SystemConfig, processes::OnRefused};
use servo_latency::{IntervalStats, LatencyLogBuilder, MetricSpec, MetricSummary};
use servo_rt::{PeriodicTimer, RtReport, RtSetup, monotonic_ns};

mod load;
use load::*;

#[derive(Debug, Args)]
pub struct JitterArgs {
    /// Core of the measuring thread [default: the configuration's control core].
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority of the measuring thread [default: the configuration's control
    /// priority].
    #[arg(long)]
    pub priority: Option<i32>,
    /// Period of the wake-ups, microseconds.
    #[arg(long, default_value_t = 1000)]
    pub interval_us: u64,
    /// How long to measure, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub duration_s: f64,
    /// Print one JSON object (min_us, avg_us, p50_us, p99_us, p999_us, max_us, samples,
    /// overruns, ...) on stdout instead of the table; live lines go to stderr.
    #[arg(long)]
    pub json: bool,
    /// Write the wake-up latencies (ns) as an HdrHistogram interval log, one interval a second.
    #[arg(long, value_name = "FILE")]
    pub hlog: Option<PathBuf>,
    /// Run a background load on the other cores while measuring.
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "mixed", value_name = "KIND")]
    pub load: Option<LoadKind>,
    /// Load threads [default: one per core other than --cpu].
    #[arg(long, requires = "load")]
    pub load_threads: Option<usize>,
    /// No live line.
    #[arg(long, short)]
    pub quiet: bool,
    /// Let the cores enter deep idle states while measuring (cyclictest's --laptop); by
    /// default /dev/cpu_dma_latency is held at 0 as cyclictest and the control process do.
    #[arg(long)]
    pub allow_idle: bool,
    /// Give up instead of measuring degraded when mlockall, pinning or SCHED_FIFO is refused.
    #[arg(long)]
    pub strict: bool,
    /// The system configuration [default: the embedded one].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Measure the request period of a live ALTER link on this serial port (or pty) instead,
    /// without answering.
    #[arg(long, value_name = "PATH")]
    pub serial: Option<PathBuf>,
    /// Baud rate for --serial [default: the configuration's link profile].
    #[arg(long, requires = "serial")]
    pub baud: Option<u32>,
    /// Measure the request period of a live KUKA RSI link instead (ABB EGM with `link.robot =
    /// "abb-egm"`): listen on this UDP address (where the ETHERNET object or the UCdevice
    /// sends), answering each request (a zero correction; the first pose) so that the
    /// controller keeps running.
    #[arg(long, value_name = "ADDR:PORT", conflicts_with = "serial")]
    pub udp: Option<String>,
}

/// Background loads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LoadKind {
    /// Arithmetic in registers: keeps the cores busy, not the caches.
    Cpu,
    /// Streams through 64 MiB per thread: evicts the caches, loads the memory bus.
    Memory,
    /// System calls (stat) in a loop: kernel entries and exits, locks.
    Syscall,
    /// All three, in turn, 10 ms each.
    Mixed,
}

/// What a run measured.
#[derive(Debug, Clone)]
pub struct JitterResult {
    pub latency: MetricSummary,
    pub overruns: u64,
    pub dropped: u64,
    pub rt: RtReport,
    pub mlocked: bool,
    /// The PM QoS wake-up latency limit held, us (None: not held).
    pub pm_qos_us: Option<i32>,
    pub cpu: Option<usize>,
    pub priority: Option<i32>,
    pub interval_us: u64,
    pub duration_s: f64,
    pub load: Option<(LoadKind, usize)>,
    pub hlog: Option<PathBuf>,
}

pub fn run(args: JitterArgs) -> anyhow::Result<ExitCode> {
    let cfg = SystemConfig::load(args.config.as_deref()).context("loading the configuration")?;
    if let Some(path) = &args.serial {
        return serial::run(path, &args, &cfg);
    }
    if let Some(addr) = &args.udp {
        return udp::run(addr, &args, &cfg);
    }
    if args.interval_us == 0 || args.interval_us > 10_000_000 {
        bail!(
            "--interval-us {}: expected 1 to 10000000 microseconds",
            args.interval_us
        );
    }
    if !(args.duration_s > 0.0 && args.duration_s <= 86_400.0) {
        bail!(
            "--duration-s {}: expected more than 0 and at most 86400 seconds",
            args.duration_s
        );
    }
    let cpu = args.cpu.or(cfg.processes.control.cpu);
    let priority = args
        .priority
        .or(cfg.processes.control.priority)
        .or(Some(80));
    let json = args.json;
    let quiet = args.quiet;
    let result = measure(&args, cpu, priority, |s| {
        if !quiet {
            let line = live_line(s);
            if json {
                eprintln!("{line}")
            } else {
                println!("{line}")
            }
        }
    })?;
    if json {
        println!("{}", serde_json::to_string_pretty(&to_json(&result))?);
    } else {
        print!("{}", table(&result));
    }
    Ok(ExitCode::SUCCESS)
}

/// Run the measurement; `on_interval` sees each second's figures.
pub fn measure(
    args: &JitterArgs,
    cpu: Option<usize>,
    priority: Option<i32>,
    mut on_interval: impl FnMut(&IntervalStats),
) -> anyhow::Result<JitterResult> {
    let on_refused = if args.strict {
        OnRefused::Stop
    } else {
        OnRefused::Degrade
    };
    // mlockall first (process-wide), before the threads and buffers the run needs.
    let mlocked = match servo_rt::lock_memory() {
        Ok(()) => true,
        Err(e) if e.is_refusal() && !args.strict => {
            eprintln!("servo jitter: {e} (measuring degraded)");
            false
        }
        Err(e) => return Err(e.into()),
    };

    let pm_qos = if args.allow_idle {
        None
    } else {
        match servo_rt::CpuLatencyGuard::hold(0) {
            Ok(g) => Some(g),
            Err(e) if e.is_refusal() && !args.strict => {
                eprintln!("servo jitter: {e} (measuring with idle states allowed)");
                None
            }
            Err(e) => return Err(e.into()),
        }
    };
    let mut builder = LatencyLogBuilder::new()
        .interval(Duration::from_secs(1))
        .comment(format!(
            "servo jitter: interval {} us, cpu {}, SCHED_FIFO {}, load {}",
            args.interval_us,
            cpu.map_or("-".into(), |c| c.to_string()),
            priority.map_or("-".into(), |p| p.to_string()),
            args.load
                .map_or("none".into(), |l| format!("{l:?}").to_lowercase())
        ));
    let spec = MetricSpec::latency_ns("wake_latency_ns");
    let metric = match &args.hlog {
        Some(p) => builder.metric_to(spec, p)?,
        None => builder.metric(spec)?,
    };
    let mut sink = builder.sink();
    let mut logger = builder.build()?;

    let load = match args.load {
        Some(kind) => {
            let others = other_cores(cpu);
            let n = args.load_threads.unwrap_or(others.len().max(1));
            Some(Load::start(kind, n, &others)?)
        }
        None => None,
    };

    let period = Duration::from_micros(args.interval_us);
    let duration_ns = (args.duration_s * 1e9) as u64;
    let overruns = Arc::new(AtomicU64::new(0));
    let overruns_rt = overruns.clone();
    let setup = RtSetup {
        lock_memory: false,
        prefault_stack_bytes: 256 * 1024,
        cpu,
        priority,
        on_refused,
    };
    let rt = std::thread::Builder::new()
        .name("jitter-rt".into())
        .stack_size(1024 * 1024)
        .spawn(move || -> Result<RtReport, servo_rt::RtError> {
            let report = setup.apply()?;
            let end = monotonic_ns() + duration_ns;
            let mut timer = PeriodicTimer::new(period)?;
            // The loop: no allocation, no lock, no system call but the sleep.
            loop {
                let w = timer.wait()?;
                if w.scheduled_ns > end {
                    break;
                }
                sink.record(metric, w.latency_ns);
                overruns_rt.store(timer.overruns(), Ordering::Relaxed);
            }
            // Back to normal before the thread ends (the pinning goes with it).
            let _ = servo_rt::set_normal();
            Ok(report)
        })
        .context("starting the measuring thread")?;

    while !rt.is_finished() {
        if let Some(stats) = logger.poll()? {
            on_interval(&stats);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let report = rt
        .join()
        .map_err(|_| anyhow::anyhow!("the measuring thread panicked"))??;
    let load_desc = load.as_ref().map(|l| (l.kind, l.threads()));
    drop(load);
    let summary = logger.finish()?;
    let pm_qos_us = pm_qos.as_ref().map(|g| g.max_us);
    drop(pm_qos);
    if mlocked {
        let _ = servo_rt::unlock_memory();
    }
    for r in &report.refusals {
        eprintln!("servo jitter: {r} (measured degraded)");
    }
    let latency = summary
        .metrics
        .into_iter()
        .next()
        .context("no latency metric")?;
    Ok(JitterResult {
        latency,
        overruns: overruns.load(Ordering::Relaxed),
        dropped: summary.dropped,
        cpu: report.cpu,
        priority: if report.sched_fifo { priority } else { None },
        rt: report,
        mlocked,
        pm_qos_us,
        interval_us: args.interval_us,
        duration_s: args.duration_s,
        load: load_desc,
        hlog: args.hlog.clone(),
    })
}

/// The two metrics of a listening run (`--serial`, `--udp`): the request period (written to
/// `--hlog` when given) and its deviation from the tick.
struct PeriodLog {
    period: servo_latency::MetricId,
    deviation: servo_latency::MetricId,
    sink: servo_latency::SampleSink,
    logger: servo_latency::Logger,
}

/// Ends a [`PeriodLog`]'s logger: the period's and the deviation's summaries, in that order.
fn finish_periods(logger: servo_latency::Logger) -> anyhow::Result<(MetricSummary, MetricSummary)> {
    let mut metrics = logger.finish()?.metrics.into_iter();
    let period = metrics.next().context("period metric")?;
    let deviation = metrics.next().context("deviation metric")?;
    Ok((period, deviation))
}

fn period_log(args: &JitterArgs, comment: String) -> anyhow::Result<PeriodLog> {
    let mut builder = LatencyLogBuilder::new()
        .interval(Duration::from_secs(1))
        .comment(comment);
    let spec = MetricSpec::latency_ns("request_period_ns");
    let period = match &args.hlog {
        Some(p) => builder.metric_to(spec, p)?,
        None => builder.metric(spec)?,
    };
    let deviation = builder.metric(MetricSpec::latency_ns("request_jitter_ns"))?;
    let sink = builder.sink();
    let logger = builder.build()?;
    Ok(PeriodLog {
        period,
        deviation,
        sink,
        logger,
    })
}

/// A listener's timestamps are only as good as the thread taking them: it takes the control
/// core and priority (`--cpu`, `--priority` override; refusals degrade it unless `--strict`).
fn place_listener(args: &JitterArgs, cfg: &SystemConfig) -> anyhow::Result<()> {
    let rt = RtSetup {
        lock_memory: false,
        prefault_stack_bytes: 0,
        cpu: args.cpu.or(cfg.processes.control.cpu),
        priority: args.priority.or(cfg.processes.control.priority),
        on_refused: if args.strict {
            OnRefused::Stop
        } else {
            OnRefused::Degrade
        },
    }
    .apply()?;
    for r in &rt.refusals {
        eprintln!("servo jitter: {r} (timestamps degraded)");
    }
    Ok(())
}
