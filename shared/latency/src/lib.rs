//! Latency measurement for the real-time processes and the tools that read it back.
//!
//! - [`SampleSink`]: what a real-time thread holds. [`SampleSink::record`] pushes a
//!   `(metric, value)` pair into a wait-free SPSC ring (rtrb); it never allocates, locks, blocks
//!   or panics, and counts a dropped sample when the ring is full.
//! - [`Logger`]: owns one preallocated HdrHistogram per metric (`new_with_bounds`), drains the
//!   rings, and every interval appends an interval histogram to the metric's own interval log
//!   (`<dir>/<metric>.hlog`, HdrHistogram's V2 compressed format, which its Java tools read),
//!   flushed after each interval so a killed process leaves a log readable up to its last
//!   complete interval. [`Logger::finish`] gives the [`Summary`] (count, min, mean, p50, p99,
//!   p99.9, max per metric). Run it on a thread of its own with [`Logger::spawn`] or poll it from
//!   a loop of yours with [`Logger::poll`].
//! - [`read_log`]: reads interval logs, ours or any HdrHistogram tool's, tolerating a truncated
//!   last line.
//! - [`hgrm`]: HdrHistogram's `.hgrm` percentile-distribution text, as Java's
//!   `outputPercentileDistribution` writes it.

pub mod error;
pub mod hgrm;
pub mod logger;
pub mod metric;
pub mod reader;
pub mod sink;
pub mod summary;

pub use error::LatencyError;
pub use logger::{IntervalStats, LatencyLogBuilder, Logger, LoggerHandle};
pub use metric::{MetricId, MetricSpec};
pub use reader::{IntervalLog, LoggedInterval, read_log};
pub use sink::{Sample, SampleSink};
pub use summary::{MetricSummary, Summary};
