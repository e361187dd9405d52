//! Errors of the model crate: bad intrinsics, unreadable camera files, bad render buffers.

use thiserror::Error;

/// What went wrong building a camera model, reading or writing its file, or rendering.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// An intrinsic parameter is out of range.
    #[error("camera parameter `{key}`: {message}")]
    BadIntrinsics { key: &'static str, message: String },
    /// The camera YAML could not be opened, read or written.
    #[error("camera file {path}: {message}")]
    CameraFile { path: String, message: String },
    /// A key of the camera YAML is missing or has the wrong shape.
    #[error("camera file {path}: key `{key}`: {message}")]
    CameraFileKey {
        path: String,
        key: &'static str,
        message: String,
    },
    /// The output buffer does not fit the width, height and stride given.
    #[error(
        "render buffer: {message} (width {width}, height {height}, stride {stride}, len {len})"
    )]
    BadBuffer {
        width: usize,
        height: usize,
        stride: usize,
        len: usize,
        message: &'static str,
    },
}
