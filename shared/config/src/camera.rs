//! The camera: the intrinsics vision and control are told, where frames come from, and for the
//! synthetic source how the true camera differs from what the others are told.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    pose::PoseSpec,
    validate::{finite_all, positive_f64, range_f64},
};

/// Pinhole intrinsics with OpenCV's distortion model (k1, k2, p1, p2, k3), pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsSpec {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl Default for IntrinsicsSpec {
    /// A 640 x 480 camera with an 8 mm lens on a 1/3" sensor, roughly the paper's Pulnix.
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 800.0,
            fy: 800.0,
            cx: 319.5,
            cy: 239.5,
            distortion: [0.0; 5],
        }
    }
}

impl Validate for IntrinsicsSpec {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(16..=16384).contains(&v) {
                issues.push(Issue::new(
                    format!("{key}.{name}"),
                    format!("expected 16 to 16384 pixels, got {v}"),
                ));
            }
        }
        positive_f64(issues, &format!("{key}.fx"), self.fx, "pixels");
        positive_f64(issues, &format!("{key}.fy"), self.fy, "pixels");
        range_f64(
            issues,
            &format!("{key}.cx"),
            self.cx,
            0.0,
            self.width as f64,
            "pixels",
        );
        range_f64(
            issues,
            &format!("{key}.cy"),
            self.cy,
            0.0,
            self.height as f64,
            "pixels",
        );
        finite_all(issues, &format!("{key}.distortion"), &self.distortion);
    }
}

/// Where frames come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// Rendered from the simulated arm's pose and the scenario's object motion.
    Synthetic,
    /// OpenCV VideoCapture: a V4L2 device (`/dev/video0`) or a video file.
    Video,
    /// A folder of images replayed at `frame_rate_hz`.
    Images,
    /// A V4L2 device (`camera.path`, `/dev/videoN` or a `/dev/v4l/by-id` name), mmap
    /// streaming, stamped by the driver.
    V4l2,
}

/// V4L2's own settings (`[camera.v4l2]`); the device, the size and the rate are
/// `camera.path`, `camera.intrinsics` and `camera.frame_rate_hz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct V4l2Section {
    /// `GREY` (Y8), `Y16`, `YUYV`, or `MJPG` (decoded on the CPU, with a warning).
    pub pixel_format: V4l2PixelFormat,
    /// Manual exposure, microseconds (absent: the device's own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exposure_us: Option<u32>,
    /// Gain, in the device's units (absent: the device's own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain: Option<i64>,
    /// Driver buffers (at least 2).
    pub buffers: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum V4l2PixelFormat {
    #[serde(rename = "GREY", alias = "Y8")]
    Grey,
    #[serde(rename = "Y16")]
    Y16,
    #[serde(rename = "YUYV")]
    Yuyv,
    #[serde(rename = "MJPG")]
    Mjpeg,
}

impl Default for V4l2Section {
    fn default() -> Self {
        Self {
            pixel_format: V4l2PixelFormat::Grey,
            exposure_us: None,
            gain: None,
            buffers: 4,
        }
    }
}

fn default_readout_ms() -> f64 {
    0.5
}

/// How the synthetic camera differs from the camera vision is told about, and how it degrades
/// the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticSection {
    /// Relative error of the true focal lengths against the told ones (0.01 = 1 %).
    pub focal_error: f64,
    /// Error of the true principal point against the told one, pixels.
    pub principal_point_error_px: [f64; 2],
    /// True hand-eye transform relative to the told one (an error on G_H_C).
    pub hand_eye_error: PoseSpec,
    /// Gaussian sensor noise, grey levels (0..255) standard deviation.
    pub noise_sigma: f64,
    /// Gaussian blur (optics), pixels standard deviation; 0 = none.
    pub blur_sigma_px: f64,
    /// Uneven light: brightness falls off by this fraction from the centre to the corners.
    pub vignetting: f64,
    /// Background and dot grey levels.
    pub background_level: u8,
    pub dot_level: u8,
    /// Seed of the noise generator (runs are repeatable).
    pub seed: u64,
}

impl Default for SyntheticSection {
    fn default() -> Self {
        Self {
            focal_error: 0.0,
            principal_point_error_px: [0.0, 0.0],
            hand_eye_error: PoseSpec::default(),
            noise_sigma: 2.0,
            blur_sigma_px: 0.7,
            vignetting: 0.2,
            background_level: 220,
            dot_level: 30,
            seed: 1,
        }
    }
}

impl Validate for SyntheticSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_f64(
            issues,
            &format!("{key}.focal_error"),
            self.focal_error,
            -0.5,
            0.5,
            "(relative)",
        );
        finite_all(
            issues,
            &format!("{key}.principal_point_error_px"),
            &self.principal_point_error_px,
        );
        self.hand_eye_error
            .validate(&format!("{key}.hand_eye_error"), issues);
        range_f64(
            issues,
            &format!("{key}.noise_sigma"),
            self.noise_sigma,
            0.0,
            64.0,
            "grey levels",
        );
        range_f64(
            issues,
            &format!("{key}.blur_sigma_px"),
            self.blur_sigma_px,
            0.0,
            10.0,
            "pixels",
        );
        range_f64(
            issues,
            &format!("{key}.vignetting"),
            self.vignetting,
            0.0,
            0.9,
            "(fraction)",
        );
        if self.background_level.abs_diff(self.dot_level) < 20 {
            issues.push(Issue::new(
                format!("{key}.dot_level"),
                "expected dot and background levels at least 20 grey levels apart",
            ));
        }
    }
}

/// The camera section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Intrinsics as vision is told them (inline); `intrinsics_file` overrides.
    #[serde(default)]
    pub intrinsics: IntrinsicsSpec,
    /// An OpenCV camera YAML (`image_width`, `camera_matrix`, ...), read instead of `intrinsics`.
    #[serde(default)]
    pub intrinsics_file: Option<String>,
    /// Where frames come from.
    pub source: SourceKind,
    /// Device or file for `video`, folder for `images`.
    #[serde(default)]
    pub path: Option<String>,
    /// Frame rate of the synthetic and replayed sources, frames per second.
    pub frame_rate_hz: f64,
    /// Use one field of an interlaced frame (every other line).
    #[serde(default)]
    pub field_only: bool,
    /// Time from the middle of the exposure to the frame being complete, milliseconds: the
    /// readout (a V4L2 buffer stamped at the end of the frame is moved back by it and half the
    /// exposure). The synthetic camera renders ahead by its own measured rendering time, so that
    /// its frames leave this long after their capture.
    #[serde(default = "default_readout_ms")]
    pub readout_ms: f64,
    /// The synthetic source.
    #[serde(default)]
    pub synthetic: SyntheticSection,
    /// The V4L2 source.
    #[serde(default)]
    pub v4l2: V4l2Section,
}

impl Validate for CameraSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        self.intrinsics
            .validate(&format!("{key}.intrinsics"), issues);
        range_f64(
            issues,
            &format!("{key}.frame_rate_hz"),
            self.frame_rate_hz,
            0.1,
            2000.0,
            "frames per second",
        );
        range_f64(
            issues,
            &format!("{key}.readout_ms"),
            self.readout_ms,
            0.0,
            1000.0,
            "milliseconds",
        );
        if self.v4l2.buffers < 2 || self.v4l2.buffers > 32 {
            issues.push(Issue::new(
                format!("{key}.v4l2.buffers"),
                format!("expected 2 to 32 buffers, got {}", self.v4l2.buffers),
            ));
        }
        if matches!(
            self.source,
            SourceKind::Video | SourceKind::Images | SourceKind::V4l2
        ) && self.path.is_none()
        {
            issues.push(Issue::new(
                format!("{key}.path"),
                "expected a device, file or folder for this source",
            ));
        }
        self.synthetic.validate(&format!("{key}.synthetic"), issues);
    }
}
