//! Percentile summaries of histograms: what a process prints on exit and a tool prints per log.

use std::fmt;

use hdrhistogram::Histogram;

/// One metric over some time.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricSummary {
    pub name: String,
    pub unit: String,
    pub count: u64,
    pub min: u64,
    pub mean: f64,
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
    /// Samples above the histogram's range, recorded as its highest value.
    pub clamped: u64,
}

impl MetricSummary {
    /// The summary of `h` (all zero when it is empty).
    pub fn from_histogram(name: &str, unit: &str, h: &Histogram<u64>) -> Self {
        let empty = h.is_empty();
        let q = |x: f64| if empty { 0 } else { h.value_at_quantile(x) };
        Self {
            name: name.to_string(),
            unit: unit.to_string(),
            count: h.len(),
            min: if empty { 0 } else { h.min() },
            mean: h.mean(),
            p50: q(0.5),
            p99: q(0.99),
            p999: q(0.999),
            max: if empty { 0 } else { h.max() },
            clamped: 0,
        }
    }
}

/// All metrics of a logger, with the samples dropped on the way.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Summary {
    pub metrics: Vec<MetricSummary>,
    /// Samples lost because a ring was full or named an unknown metric.
    pub dropped: u64,
    /// The interval logs written.
    pub files: Vec<std::path::PathBuf>,
}

impl Summary {
    /// The summary of the metric called `name`.
    pub fn metric(&self, name: &str) -> Option<&MetricSummary> {
        self.metrics.iter().find(|m| m.name == name)
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<24} {:>4} {:>10} {:>10} {:>12} {:>10} {:>10} {:>10} {:>10}",
            "metric", "unit", "count", "min", "mean", "p50", "p99", "p99.9", "max"
        )?;
        for m in &self.metrics {
            writeln!(
                f,
                "{:<24} {:>4} {:>10} {:>10} {:>12.1} {:>10} {:>10} {:>10} {:>10}{}",
                m.name,
                m.unit,
                m.count,
                m.min,
                m.mean,
                m.p50,
                m.p99,
                m.p999,
                m.max,
                if m.clamped > 0 {
                    format!("  ({} clamped)", m.clamped)
                } else {
                    String::new()
                }
            )?;
        }
        if self.dropped > 0 {
            writeln!(f, "dropped samples: {}", self.dropped)?;
        }
        Ok(())
    }
}
