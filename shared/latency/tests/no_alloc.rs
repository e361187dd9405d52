//! The real-time side never allocates: `SampleSink::record` (and the logger's drain into its
//! preallocated histograms) counted by a counting global allocator.

use std::{
    alloc::{GlobalAlloc, Layout, System},
    cell::Cell,
};

use servo_latency::{LatencyLogBuilder, MetricSpec};

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.with(|c| c.get());
    f();
    ALLOCS.with(|c| c.get()) - before
}

#[test]
fn record_and_drain_do_not_allocate() {
    let mut b = LatencyLogBuilder::new().ring_capacity(1024);
    let a = b.metric(MetricSpec::latency_ns("a")).expect("metric");
    let c = b.metric(MetricSpec::latency_ns("c")).expect("metric");
    let mut sink = b.sink();
    let mut logger = b.build().expect("build");
    let n = allocations_in(|| {
        for v in 0..2000u64 {
            sink.record(a, v * 977);
            sink.record(c, v);
        }
    });
    assert_eq!(n, 0, "SampleSink::record allocated {n} times");
    assert_eq!(sink.dropped(), 4000 - 1024);
    let n = allocations_in(|| {
        logger.drain();
    });
    assert_eq!(n, 0, "Logger::drain allocated {n} times");
    assert_eq!(
        logger.total(a).expect("a").len() + logger.total(c).expect("c").len(),
        1024
    );
}
