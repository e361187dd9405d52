//! Why a frame gave no pose ([`Rejection`]), and bad image views ([`ImageError`]).
//!
//! Rejections are small `Copy` values with structured fields, so the vision loop can count and
//! publish them without allocating; [`Rejection::code`] is the stable name used in JSON.

use thiserror::Error;

/// A borrowed image whose geometry does not add up.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ImageError {
    #[error("image view: {message} (width {width}, height {height}, stride {stride}, {len} bytes)")]
    Geometry {
        width: usize,
        height: usize,
        stride: usize,
        len: usize,
        message: &'static str,
    },
    #[error("OpenCV Mat: expected an 8-bit single-channel image (CV_8UC1), got type {typ}")]
    MatType { typ: i32 },
    #[error("OpenCV Mat: {message}")]
    Mat { message: String },
}

/// Why the target was not found with confidence in a frame. Never a guess.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Rejection {
    /// Fewer dot-like blobs forming a grid than the target has.
    #[error("too few dots: found {found} in a grid, the target has {expected}")]
    TooFewDots { found: u32, expected: u32 },
    /// So many blobs that the frame is not a view of the target (or is all noise).
    #[error("too many candidate blobs: {found} (limit {limit})")]
    TooManyCandidates { found: u32, limit: u32 },
    /// The grid found is larger than the target, or two grids fit.
    #[error("ambiguous grid: {found} grid-like dots where the target has {expected}")]
    AmbiguousGrid { found: u32, expected: u32 },
    /// A grid was found but with other dimensions than the target's.
    #[error("grid of {rows} x {cols} dots found, the target is {expected_rows} x {expected_cols}")]
    GridSize {
        rows: u32,
        cols: u32,
        expected_rows: u32,
        expected_cols: u32,
    },
    /// Part of the target lies outside the image.
    #[error("target cut by the image border: {found} of {expected} dots inside")]
    CutByBorder { found: u32, expected: u32 },
    /// The in-plane rotation is too close to 45 degrees to say which dot is (0, 0).
    #[error(
        "ambiguous orientation: the grid is rotated {angle_deg:.1} degrees in the image (limit +-45)"
    )]
    AmbiguousOrientation { angle_deg: f32 },
    /// The estimator found no pose (degenerate configuration).
    #[error("estimator {estimator} failed: {reason}")]
    PoseFailed {
        estimator: &'static str,
        reason: &'static str,
    },
    /// The pose does not explain the dots.
    #[error("reprojection RMS {rms_px:.2} px above the limit {limit_px:.2} px")]
    Reprojection { rms_px: f64, limit_px: f64 },
    /// The frame is not the size of the camera.
    #[error("frame is {width} x {height}, the camera is {expected_width} x {expected_height}")]
    ImageSize {
        width: u32,
        height: u32,
        expected_width: u32,
        expected_height: u32,
    },
}

impl Rejection {
    /// A stable kebab-case name for logs and JSON.
    pub fn code(&self) -> &'static str {
        match self {
            Rejection::TooFewDots { .. } => "too-few-dots",
            Rejection::TooManyCandidates { .. } => "too-many-candidates",
            Rejection::AmbiguousGrid { .. } => "ambiguous-grid",
            Rejection::GridSize { .. } => "grid-size",
            Rejection::CutByBorder { .. } => "cut-by-border",
            Rejection::AmbiguousOrientation { .. } => "ambiguous-orientation",
            Rejection::PoseFailed { .. } => "pose-failed",
            Rejection::Reprojection { .. } => "reprojection",
            Rejection::ImageSize { .. } => "image-size",
        }
    }
}
