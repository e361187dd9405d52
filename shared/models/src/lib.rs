//! The models every process shares: the camera ([`CameraModel`], pinhole intrinsics with
//! OpenCV's distortion, read from and written to OpenCV's camera YAML), the dot-grid target
//! (re-exported [`TargetSpec`] from the configuration) and the World-To-Screen renderer
//! ([`Renderer`]) that the synthetic camera and the vision tests use.

pub mod camera;
pub mod error;
pub mod render;
pub mod yaml;

pub use camera::CameraModel;
pub use error::ModelError;
pub use render::{RenderStats, Renderer};
pub use servo_config::target::{Polarity, TargetSpec};
