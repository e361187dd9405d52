//! CLOCK_MONOTONIC in nanoseconds: the time base of every timestamp on the link, the same one
//! every process uses (`servo_rt::monotonic_ns`, re-exported so link users need no other crate).
//!
//! Safe in the control loop: one vDSO call, no allocation, never panics.

pub use servo_rt::monotonic_ns;
