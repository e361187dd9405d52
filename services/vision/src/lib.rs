//! The vision library: find the dot-grid target in a grey frame and estimate its pose in the
//! camera frame. The vision process wraps [`Tracker`]; `servo pose` and the benches use it
//! offline.
//!
//! - [`image`]: borrowed grey frames ([`GrayImage`]), from shared memory or an OpenCV `Mat`.
//! - [`extract`]: local threshold, connected components, shape filters, sub-pixel centres.
//! - [`grid`]: ordering the dots into (row, col), rejecting what is not certain.
//! - [`estimate`]: the pose estimators behind [`PoseEstimator`] and the centroid-bias correction.
//! - [`pipeline`]: the per-frame entry point with tracking windows and field-only mode.

pub mod baseline;
pub mod error;
pub mod estimate;
pub mod extract;
pub mod grid;
pub mod image;
pub mod pipeline;
pub mod scene;

pub use error::{ImageError, Rejection};
pub use estimate::{EstimatorKind, Observations, PoseEstimator};
pub use extract::{Blob, ExtractParams, Extractor};
pub use grid::GridFinder;
pub use image::GrayImage;
pub use pipeline::{PoseEstimate, Tracker, TrackerStats};
