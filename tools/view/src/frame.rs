//! A camera frame as the page and the recording show it: copied out of the shared-memory
//! sample (downscaled for the page), encoded as JPEG, and the geometry drawn over it: the dots
//! vision found in their order, the target's axes projected with the measured pose, the
//! reprojection RMS.

use anyhow::{Context, bail};
use nalgebra::Point3;
use opencv::core::{Mat, Vector};
use serde::Serialize;
use servo_geometry::Transform;
use servo_models::CameraModel;

/// An 8-bit grey image, rows packed.
#[derive(Debug, Clone)]
pub struct Gray {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl Gray {
    /// Copies `payload` (`height` rows `stride` bytes apart), averaging `factor` x `factor`
    /// blocks (1: a plain copy).
    pub fn from_frame(
        payload: &[u8],
        width: usize,
        height: usize,
        stride: usize,
        factor: usize,
    ) -> anyhow::Result<Self> {
        if factor == 0 || width < factor || height < factor || stride < width {
            bail!("frame {width}x{height} (stride {stride}) cannot be downscaled by {factor}");
        }
        if payload.len() < stride * (height - 1) + width {
            bail!(
                "frame {width}x{height} (stride {stride}) needs {} bytes, the sample has {}",
                stride * (height - 1) + width,
                payload.len()
            );
        }
        let (w, h) = (width / factor, height / factor);
        let mut data = Vec::with_capacity(w * h);
        let n = (factor * factor) as u32;
        for y in 0..h {
            for x in 0..w {
                let mut sum = 0u32;
                for dy in 0..factor {
                    let row = (y * factor + dy) * stride + x * factor;
                    sum += payload[row..row + factor]
                        .iter()
                        .map(|v| u32::from(*v))
                        .sum::<u32>();
                }
                data.push((sum / n) as u8);
            }
        }
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    /// The image as JPEG of `quality` (1 to 100).
    pub fn jpeg(&self, quality: i32) -> anyhow::Result<Vec<u8>> {
        let m = Mat::new_rows_cols_with_data(self.height as i32, self.width as i32, &self.data)
            .context("wrapping the frame for the JPEG encoder")?;
        let mut out = Vector::<u8>::new();
        let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, quality]);
        let ok = opencv::imgcodecs::imencode(".jpg", &m, &mut out, &params)
            .context("encoding the frame as JPEG")?;
        if !ok {
            bail!(
                "the JPEG encoder refused a {}x{} frame",
                self.width,
                self.height
            );
        }
        Ok(out.as_slice().to_vec())
    }
}

/// The target's axes in the image, pixels of the full frame: origin and the ends of x, y, z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Axes {
    pub o: [f64; 2],
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub z: [f64; 2],
}

/// The object frame's axes, `length_m` long, projected through `camera` with `c_h_o`; `None`
/// when a point falls behind the camera.
pub fn project_axes(camera: &CameraModel, c_h_o: &Transform, length_m: f64) -> Option<Axes> {
    let p = |x: f64, y: f64, z: f64| camera.project(&(c_h_o * Point3::new(x, y, z)));
    Some(Axes {
        o: p(0.0, 0.0, 0.0)?,
        x: p(length_m, 0.0, 0.0)?,
        y: p(0.0, length_m, 0.0)?,
        // Towards the camera: the target's z points away from it.
        z: p(0.0, 0.0, -length_m)?,
    })
}

/// What is drawn over one frame; pixel coordinates are the full frame's.
#[derive(Debug, Clone, Serialize)]
pub struct Overlay {
    pub frame: u64,
    /// Full-frame size.
    pub width: u32,
    pub height: u32,
    /// The frame the dots and pose come from (the same frame, unless vision has not answered
    /// for it yet).
    pub vision_frame: Option<u64>,
    /// The dots, in grid order when `ordered`.
    pub dots: Vec<[f32; 2]>,
    pub ordered: bool,
    pub axes: Option<Axes>,
    pub rms_px: Option<f64>,
    /// The pose's status: `ok` or why the frame was rejected.
    pub status: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downscaling_averages_blocks_and_honours_the_stride() {
        // 4x2 image with stride 6 (2 padding bytes a row).
        let px = [10, 20, 30, 40, 0, 0, 50, 60, 70, 80, 0, 0];
        let g = Gray::from_frame(&px, 4, 2, 6, 2).unwrap();
        assert_eq!((g.width, g.height), (2, 1));
        assert_eq!(g.data, vec![35, 55]);
        let e = Gray::from_frame(&px[..8], 4, 2, 6, 1).unwrap_err();
        assert!(e.to_string().contains("needs 10 bytes"), "{e}");
    }

    #[test]
    fn a_frame_encodes_as_jpeg() {
        let g = Gray {
            width: 32,
            height: 16,
            data: (0..512).map(|i| (i % 256) as u8).collect(),
        };
        let j = g.jpeg(80).unwrap();
        assert_eq!(&j[..2], &[0xff, 0xd8], "JPEG start-of-image marker");
    }

    #[test]
    fn axes_start_at_the_projected_origin() {
        let cam = CameraModel::from_spec(&servo_config::camera::IntrinsicsSpec::default()).unwrap();
        let c_h_o = servo_geometry::transform([0.0, 0.0, 0.6], [0.0, 0.0, 0.0]);
        let a = project_axes(&cam, &c_h_o, 0.08).unwrap();
        assert!((a.o[0] - cam.cx).abs() < 1e-6 && (a.o[1] - cam.cy).abs() < 1e-6);
        assert!(a.x[0] > a.o[0], "x points right in the image");
        assert!(a.y[1] > a.o[1], "y points down in the image");
        let behind = servo_geometry::transform([0.0, 0.0, -0.6], [0.0, 0.0, 0.0]);
        assert!(project_axes(&cam, &behind, 0.08).is_none());
    }
}
