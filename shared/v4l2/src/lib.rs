//! V4L2 capture for the camera process.
//!
//! - [`driver`]: the [`driver::CaptureDriver`] trait the camera process captures through, and
//!   what a device says about itself (formats, sizes, rates, controls).
//! - [`device`]: the real driver, the `v4l` crate's mmap streaming on `/dev/videoN` (or a
//!   `/dev/v4l/by-id` name).
//! - [`fake`]: a driver that paces itself by its own clock, for tests and benchmarks: gaps in
//!   the sequence, timestamp flags, sizes, a device that disappears.
//! - [`timing`]: the buffer's timestamp corrected to the middle of the exposure, and the dropped
//!   frames counted from the sequence numbers.
//! - [`convert`]: GREY, Y16 and YUYV into 8-bit grey, in the one copy into the frame sample.

pub mod convert;
pub mod device;
pub mod driver;
pub mod fake;
pub mod timing;

pub use driver::{CameraError, CaptureDriver, Negotiated, PixelFormat, RawFrame, Request};
