//! The real-time side: a wait-free SPSC ring of `(metric, value)` samples.
//!
//! In the loop: [`SampleSink::record`] never allocates, locks, blocks or panics. When the ring
//! is full (the logger fell behind) the sample is dropped and counted.

use std::sync::{
    Arc,
    atomic::{AtomicU64, Ordering},
};

use crate::MetricId;

/// One sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    pub metric: MetricId,
    pub value: u64,
}

/// The producer end a real-time thread owns (one per producing thread).
#[derive(Debug)]
pub struct SampleSink {
    producer: rtrb::Producer<Sample>,
    dropped: Arc<AtomicU64>,
}

impl SampleSink {
    pub(crate) fn new(producer: rtrb::Producer<Sample>, dropped: Arc<AtomicU64>) -> Self {
        Self { producer, dropped }
    }

    /// Record `value` for `metric`. Wait-free; never allocates or panics. A sample that finds
    /// the ring full is dropped and counted (the logger also counts samples of unknown metrics
    /// as dropped).
    #[inline]
    pub fn record(&mut self, metric: MetricId, value: u64) {
        if self.producer.push(Sample { metric, value }).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Samples dropped so far by this sink.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}
