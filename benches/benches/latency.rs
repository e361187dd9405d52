//! What the real-time side of the latency logging costs: `SampleSink::record` (one push into
//! the SPSC ring), the logger's drain per sample (into the preallocated histograms), and
//! `monotonic_ns`. `cargo bench -p servo-benches --bench latency`.

use std::{hint::black_box, time::Duration};

use criterion::{Criterion, criterion_group, criterion_main};
use servo_latency::{LatencyLogBuilder, MetricSpec};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("latency");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));

    // record + drain in batches of 1024 (the ring's size), so the ring never fills.
    let mut b = LatencyLogBuilder::new().ring_capacity(1024);
    let m = b.metric(MetricSpec::latency_ns("bench")).expect("metric");
    let mut sink = b.sink();
    let mut logger = b.build().expect("logger");
    g.bench_function("record 1024 samples", |bch| {
        bch.iter(|| {
            for v in 0..1024u64 {
                sink.record(m, black_box(v * 997 + 20_000));
            }
            logger.drain();
        })
    });
    g.bench_function("monotonic_ns", |bch| {
        bch.iter(|| black_box(servo_rt::monotonic_ns()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
