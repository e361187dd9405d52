//! What runs in the loop never allocates: `PeriodicTimer::wait` and `monotonic_ns`, counted by
//! a counting global allocator.

use std::{
    alloc::{GlobalAlloc, Layout, System},
    cell::Cell,
    time::Duration,
};

use servo_rt::{PeriodicTimer, monotonic_ns};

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
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn wait_and_the_clock_do_not_allocate() {
    let mut timer = PeriodicTimer::new(Duration::from_micros(500)).expect("timer");
    let before = ALLOCS.with(|c| c.get());
    let mut sum = 0u64;
    for _ in 0..50 {
        let w = timer.wait().expect("wait");
        sum = sum.wrapping_add(w.latency_ns).wrapping_add(monotonic_ns());
    }
    let n = ALLOCS.with(|c| c.get()) - before;
    assert_eq!(n, 0, "the loop allocated {n} times");
    assert!(sum > 0);
    assert_eq!(timer.wakes(), 50);
}
