//! Errors of the latency crate: which file, which line, what was wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    /// A metric's bounds are not what HdrHistogram accepts.
    #[error(
        "metric `{metric}`: invalid histogram bounds low={low} high={high} sigfig={sigfig}: {reason}"
    )]
    BadBounds {
        metric: String,
        low: u64,
        high: u64,
        sigfig: u8,
        reason: String,
    },
    /// Two metrics with one name would write one file.
    #[error("metric `{metric}` is declared twice")]
    DuplicateMetric { metric: String },
    /// A metric name that cannot be a file name.
    #[error("metric name `{metric}` is not a plain file name (letters, digits, `_`, `-`, `.`)")]
    BadName { metric: String },
    #[error("{path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        source: std::io::Error,
    },
    /// A histogram could not be encoded.
    #[error("metric `{metric}`: cannot encode the interval histogram: {message}")]
    Encode { metric: String, message: String },
    /// A line of an interval log that is not a comment, the legend or an interval.
    #[error("{origin}:{line}: {message}")]
    Malformed {
        origin: String,
        line: usize,
        message: String,
    },
    /// The logger thread panicked.
    #[error("the latency logger thread panicked")]
    LoggerPanicked,
}
