//! A metric: its name (also its log file's name), unit, and histogram bounds.

use hdrhistogram::Histogram;

use crate::LatencyError;

/// Index of a metric in its logger; what [`crate::SampleSink::record`] takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MetricId(pub u16);

/// What is measured and its histogram's range.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetricSpec {
    /// File-name-safe name, `wake_latency_ns`; the log is `<dir>/<name>.hlog`.
    pub name: String,
    /// Unit of the recorded values (shown in summaries and log headers), `ns`.
    pub unit: String,
    /// Lowest discernible value (>= 1).
    pub low: u64,
    /// Highest trackable value; larger samples are clamped to it and counted.
    pub high: u64,
    /// Significant decimal digits, 1..=5.
    pub sigfig: u8,
}

impl MetricSpec {
    /// A latency in nanoseconds, 1 ns to 100 s at 3 significant digits.
    pub fn latency_ns(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            unit: "ns".into(),
            low: 1,
            high: 100_000_000_000,
            sigfig: 3,
        }
    }

    /// A preallocated histogram for this metric (`Histogram::new_with_bounds`; recording into
    /// it never allocates).
    pub fn histogram(&self) -> Result<Histogram<u64>, LatencyError> {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
            || self.name.starts_with('.')
        {
            return Err(LatencyError::BadName {
                metric: self.name.clone(),
            });
        }
        let mut h = Histogram::new_with_bounds(self.low, self.high, self.sigfig).map_err(|e| {
            LatencyError::BadBounds {
                metric: self.name.clone(),
                low: self.low,
                high: self.high,
                sigfig: self.sigfig,
                reason: format!("{e:?}"),
            }
        })?;
        h.auto(false);
        Ok(h)
    }
}
