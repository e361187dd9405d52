//! The logger: owns the histograms, drains the real-time rings, writes one HdrHistogram
//! interval log per metric and keeps the totals for the summary.
//!
//! Not for the real-time thread: it allocates (at build), writes files and may block on them.
//! Run it on its own thread ([`Logger::spawn`]) or call [`Logger::poll`] from a non-real-time
//! loop.

use std::{
    io::Write,
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    thread::JoinHandle,
    time::{Duration, SystemTime, UNIX_EPOCH},
};

use hdrhistogram::{
    Histogram,
    serialization::{V2DeflateSerializer, interval_log::IntervalLogWriterBuilder},
};
use servo_rotate::{Policy, RotatingFile};
use servo_rt::monotonic_ns;

use crate::{LatencyError, MetricId, MetricSpec, MetricSummary, Sample, SampleSink, Summary};

/// The legend line HdrHistogram's Java `HistogramLogWriter` writes before the intervals.
pub const LEGEND: &str =
    "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"";

/// Declares metrics and sinks, then builds the [`Logger`].
#[derive(Debug)]
pub struct LatencyLogBuilder {
    dir: Option<PathBuf>,
    interval: Duration,
    ring_capacity: usize,
    comment: Option<String>,
    rotate: Policy,
    specs: Vec<(MetricSpec, Option<PathBuf>)>,
    rings: Vec<(rtrb::Consumer<Sample>, Arc<AtomicU64>)>,
}

impl Default for LatencyLogBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyLogBuilder {
    /// No files (summary only), 1 s intervals, rings of 16384 samples.
    pub fn new() -> Self {
        Self {
            dir: None,
            interval: Duration::from_secs(1),
            ring_capacity: 16384,
            comment: None,
            rotate: Policy::UNLIMITED,
            specs: Vec::new(),
            rings: Vec::new(),
        }
    }

    /// Rotate the logs under `policy` (never, by default): a log past its size goes on in a new
    /// file with the same header, so every file reads on its own and the interval times stay
    /// relative to the one base time.
    pub fn rotate(mut self, policy: Policy) -> Self {
        self.rotate = policy;
        self
    }

    /// Write `<dir>/<metric>.hlog` for each metric (the folder is created).
    pub fn write_to(mut self, dir: impl Into<PathBuf>) -> Self {
        self.dir = Some(dir.into());
        self
    }

    /// The interval of the logs.
    pub fn interval(mut self, interval: Duration) -> Self {
        self.interval = interval.max(Duration::from_millis(1));
        self
    }

    /// Samples each sink's ring holds (the logger drains them every few milliseconds).
    pub fn ring_capacity(mut self, samples: usize) -> Self {
        self.ring_capacity = samples.max(16);
        self
    }

    /// A comment line written at the top of every log (what ran, on which machine).
    pub fn comment(mut self, text: impl Into<String>) -> Self {
        self.comment = Some(text.into());
        self
    }

    /// Declare a metric logged to `<dir>/<name>.hlog` (if a folder is set).
    pub fn metric(&mut self, spec: MetricSpec) -> Result<MetricId, LatencyError> {
        self.add(spec, None)
    }

    /// Declare a metric logged to `path` exactly.
    pub fn metric_to(
        &mut self,
        spec: MetricSpec,
        path: impl Into<PathBuf>,
    ) -> Result<MetricId, LatencyError> {
        self.add(spec, Some(path.into()))
    }

    fn add(&mut self, spec: MetricSpec, path: Option<PathBuf>) -> Result<MetricId, LatencyError> {
        spec.histogram()?;
        if self.specs.iter().any(|(s, _)| s.name == spec.name) {
            return Err(LatencyError::DuplicateMetric { metric: spec.name });
        }
        let id = MetricId(self.specs.len() as u16);
        self.specs.push((spec, path));
        Ok(id)
    }

    /// A sink for one producing thread.
    pub fn sink(&mut self) -> SampleSink {
        let (producer, consumer) = rtrb::RingBuffer::new(self.ring_capacity);
        let dropped = Arc::new(AtomicU64::new(0));
        self.rings.push((consumer, dropped.clone()));
        SampleSink::new(producer, dropped)
    }

    /// Allocate the histograms, create the logs and write their headers.
    pub fn build(self) -> Result<Logger, LatencyError> {
        let now_mono = monotonic_ns();
        let wall = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_secs_f64();
        if let Some(dir) = &self.dir {
            std::fs::create_dir_all(dir).map_err(|source| LatencyError::Io {
                path: dir.clone(),
                action: "create folder",
                source,
            })?;
        }
        let mut metrics = Vec::with_capacity(self.specs.len());
        for (spec, path) in self.specs {
            let path = path.or_else(|| {
                self.dir
                    .as_ref()
                    .map(|d| d.join(format!("{}.hlog", spec.name)))
            });
            let file = match &path {
                Some(p) => Some(create_log(
                    p,
                    &spec,
                    self.comment.as_deref(),
                    wall,
                    self.rotate,
                )?),
                None => None,
            };
            metrics.push(MetricState {
                interval: spec.histogram()?,
                total: spec.histogram()?,
                spec,
                path,
                file,
                clamped: 0,
            });
        }
        Ok(Logger {
            metrics,
            rings: self.rings,
            interval_ns: self.interval.as_nanos() as u64,
            base_ns: now_mono,
            interval_start_ns: now_mono,
            unknown: 0,
            line: Vec::with_capacity(4096),
            serializer: V2DeflateSerializer::new(),
        })
    }
}

fn create_log(
    path: &Path,
    spec: &MetricSpec,
    comment: Option<&str>,
    wall_s: f64,
    rotate: Policy,
) -> Result<RotatingFile, LatencyError> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|source| LatencyError::Io {
            path: parent.to_path_buf(),
            action: "create folder",
            source,
        })?;
    }
    // The header every file of the log starts with.
    let mut header = Vec::new();
    let _ = writeln!(
        header,
        "#[Logged with servo-latency {}]",
        env!("CARGO_PKG_VERSION")
    );
    if let Some(c) = comment {
        for l in c.lines() {
            let _ = writeln!(header, "#[{l}]");
        }
    }
    let _ = writeln!(header, "#[Metric: {}, values in {}]", spec.name, spec.unit);
    let _ = writeln!(header, "#[Histogram log format version 1.3]");
    let _ = writeln!(header, "#[StartTime: {wall_s:.3} (seconds since epoch)]");
    let _ = writeln!(header, "#[BaseTime: {wall_s:.3} (seconds since epoch)]");
    let _ = writeln!(header, "{LEGEND}");
    let mut w = RotatingFile::create(path, header, rotate).map_err(|source| LatencyError::Io {
        path: path.to_path_buf(),
        action: "create",
        source,
    })?;
    w.flush().map_err(|source| LatencyError::Io {
        path: path.to_path_buf(),
        action: "write",
        source,
    })?;
    Ok(w)
}

#[derive(Debug)]
struct MetricState {
    spec: MetricSpec,
    path: Option<PathBuf>,
    file: Option<RotatingFile>,
    interval: Histogram<u64>,
    total: Histogram<u64>,
    clamped: u64,
}

/// What one closed interval held, per metric (for a live line).
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalStats {
    /// Seconds since the logger was built.
    pub start_s: f64,
    pub duration_s: f64,
    pub metrics: Vec<MetricSummary>,
    /// Samples dropped so far (all sinks).
    pub dropped: u64,
}

/// Owns the histograms and the logs.
pub struct Logger {
    metrics: Vec<MetricState>,
    rings: Vec<(rtrb::Consumer<Sample>, Arc<AtomicU64>)>,
    interval_ns: u64,
    base_ns: u64,
    interval_start_ns: u64,
    unknown: u64,
    line: Vec<u8>,
    serializer: V2DeflateSerializer,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger")
            .field(
                "metrics",
                &self
                    .metrics
                    .iter()
                    .map(|m| &m.spec.name)
                    .collect::<Vec<_>>(),
            )
            .field("sinks", &self.rings.len())
            .field("interval_ns", &self.interval_ns)
            .finish()
    }
}

impl Logger {
    /// Move every queued sample into the histograms; returns how many.
    pub fn drain(&mut self) -> usize {
        let mut n = 0;
        for (ring, _) in &mut self.rings {
            while let Ok(s) = ring.pop() {
                n += 1;
                match self.metrics.get_mut(s.metric.0 as usize) {
                    Some(m) => {
                        let v = if s.value > m.spec.high {
                            m.clamped += 1;
                            m.spec.high
                        } else {
                            s.value
                        };
                        m.interval.saturating_record(v);
                        m.total.saturating_record(v);
                    }
                    None => self.unknown += 1,
                }
            }
        }
        n
    }

    /// Samples dropped so far: rings full, unknown metrics.
    pub fn dropped(&self) -> u64 {
        self.rings
            .iter()
            .map(|(_, d)| d.load(Ordering::Relaxed))
            .sum::<u64>()
            + self.unknown
    }

    /// The histogram of everything recorded for `metric` so far.
    pub fn total(&self, metric: MetricId) -> Option<&Histogram<u64>> {
        self.metrics.get(metric.0 as usize).map(|m| &m.total)
    }

    /// The logs this logger writes.
    pub fn paths(&self) -> Vec<PathBuf> {
        self.metrics.iter().filter_map(|m| m.path.clone()).collect()
    }

    /// Drain, and when the interval is over, write it to every log (flushed) and return it.
    pub fn poll(&mut self) -> Result<Option<IntervalStats>, LatencyError> {
        self.poll_at(monotonic_ns())
    }

    /// [`poll`](Self::poll) at a given CLOCK_MONOTONIC time (ns).
    pub fn poll_at(&mut self, now_ns: u64) -> Result<Option<IntervalStats>, LatencyError> {
        self.drain();
        if now_ns.saturating_sub(self.interval_start_ns) < self.interval_ns {
            return Ok(None);
        }
        self.close_interval(now_ns).map(Some)
    }

    fn close_interval(&mut self, now_ns: u64) -> Result<IntervalStats, LatencyError> {
        let start = Duration::from_nanos(self.interval_start_ns - self.base_ns);
        let duration = Duration::from_nanos(now_ns.saturating_sub(self.interval_start_ns));
        let mut stats = Vec::with_capacity(self.metrics.len());
        for m in &mut self.metrics {
            stats.push(MetricSummary::from_histogram(
                &m.spec.name,
                &m.spec.unit,
                &m.interval,
            ));
            if let (Some(file), Some(path)) = (&mut m.file, &m.path) {
                self.line.clear();
                IntervalLogWriterBuilder::new()
                    .begin_log_with(&mut self.line, &mut self.serializer)
                    .and_then(|mut w| {
                        w.write_histogram(&m.interval, start, duration, None)
                            .map_err(|e| std::io::Error::other(e.to_string()))
                    })
                    .map_err(|e| LatencyError::Encode {
                        metric: m.spec.name.clone(),
                        message: e.to_string(),
                    })?;
                file.write_all(&self.line)
                    .and_then(|_| file.flush())
                    .and_then(|_| file.end_record())
                    .map_err(|source| LatencyError::Io {
                        path: path.clone(),
                        action: "write",
                        source,
                    })?;
            }
            m.interval.reset();
        }
        self.interval_start_ns = now_ns;
        Ok(IntervalStats {
            start_s: start.as_secs_f64(),
            duration_s: duration.as_secs_f64(),
            metrics: stats,
            dropped: self.dropped(),
        })
    }

    /// Drain, write the last (partial) interval, close the logs and summarise.
    pub fn finish(mut self) -> Result<Summary, LatencyError> {
        self.drain();
        let now = monotonic_ns();
        if now > self.interval_start_ns {
            self.close_interval(now)?;
        }
        let dropped = self.dropped();
        let metrics = self
            .metrics
            .iter()
            .map(|m| MetricSummary {
                clamped: m.clamped,
                ..MetricSummary::from_histogram(&m.spec.name, &m.spec.unit, &m.total)
            })
            .collect();
        Ok(Summary {
            metrics,
            dropped,
            files: self.paths(),
        })
    }

    /// Run the logger on a thread of its own (`latency-logger`), draining every 5 ms.
    pub fn spawn(mut self) -> Result<LoggerHandle, LatencyError> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("latency-logger".into())
            .spawn(move || {
                while !flag.load(Ordering::Acquire) {
                    self.poll()?;
                    std::thread::park_timeout(Duration::from_millis(5));
                }
                self.finish()
            })
            .map_err(|source| LatencyError::Io {
                path: PathBuf::from("<thread>"),
                action: "spawn the logger thread",
                source,
            })?;
        Ok(LoggerHandle {
            stop,
            thread: Some(thread),
        })
    }
}

/// A logger running on its own thread; [`finish`](Self::finish) stops it and summarises.
#[derive(Debug)]
pub struct LoggerHandle {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<Summary, LatencyError>>>,
}

impl LoggerHandle {
    /// Stop the logger: it drains, writes the last interval and returns the summary.
    pub fn finish(mut self) -> Result<Summary, LatencyError> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Result<Summary, LatencyError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => {
                t.thread().unpark();
                t.join().map_err(|_| LatencyError::LoggerPanicked)?
            }
            None => Ok(Summary::default()),
        }
    }
}

impl Drop for LoggerHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.stop_and_join();
        }
    }
}
