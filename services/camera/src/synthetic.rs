//! The synthetic camera: the paper's World-To-Screen module, live.
//!
//! The truth differs from what vision and control are told, by the configured errors (the
//! paper's error sources): the true intrinsics (focal length and principal point errors) and
//! the true hand-eye transform `G_H_C` (an error composed on the told one). The object starts at
//! `scenario.object_start` relative to the camera's first pose and then moves on its own.
//!
//! Rendering writes into a borrowed buffer and does not allocate per frame.

use std::path::{Path, PathBuf};

use servo_config::SystemConfig;
use servo_geometry::{Transform, relative_pose, transform_deg};
use servo_models::{CameraModel, render::Renderer};
use servo_scenario::Scenario;

use crate::CameraError;

/// What a synthetic frame showed.
#[derive(Debug, Clone, Copy)]
pub struct FrameTruth {
    /// The true object in the true camera frame.
    pub c_h_o: Transform,
    /// The object in the world.
    pub w_h_o: Transform,
    /// The gripper pose the frame was rendered from.
    pub w_h_g: Transform,
    /// Dots at least partly inside the frame.
    pub dots_visible: u32,
}

/// The camera as it really is: the told intrinsics with the configured errors.
pub fn true_camera(cfg: &SystemConfig) -> Result<CameraModel, CameraError> {
    let told = &cfg.camera.intrinsics;
    let e = &cfg.camera.synthetic;
    let f = 1.0 + e.focal_error;
    let cam = CameraModel::new(
        told.width,
        told.height,
        [
            told.fx * f,
            told.fy * f,
            told.cx + e.principal_point_error_px[0],
            told.cy + e.principal_point_error_px[1],
        ],
        told.distortion,
    )?;
    Ok(cam)
}

/// The hand-eye transform as it really is: the told one with the configured error.
pub fn true_hand_eye(cfg: &SystemConfig) -> Transform {
    let told = &cfg.control.hand_eye;
    let err = &cfg.camera.synthetic.hand_eye_error;
    transform_deg(told.translation_m, told.rotation_deg)
        * transform_deg(err.translation_m, err.rotation_deg)
}

/// The synthetic camera.
#[derive(Debug)]
pub struct SyntheticCamera {
    renderer: Renderer,
    scenario: Scenario,
    g_h_c: Transform,
    w_h_o0: Option<Transform>,
    width: usize,
    height: usize,
    persist: Option<PathBuf>,
    /// Interlaced frames: the time between the two fields, seconds.
    interlaced: Option<f64>,
}

impl SyntheticCamera {
    /// `run_dir`, when given, keeps the object's world start pose across restarts of the camera
    /// process (a restarted camera must not move the object).
    pub fn new(cfg: &SystemConfig, run_dir: Option<&Path>) -> Result<Self, CameraError> {
        // An interlaced camera: both fields in one frame, the odd one half a frame later; the
        // vision process uses one field (`camera.field_only`), as the paper did against blur.
        let cam = true_camera(cfg)?;
        let interlaced = cfg
            .camera
            .field_only
            .then_some(0.5 / cfg.camera.frame_rate_hz);
        let (width, height) = (cam.width as usize, cam.height as usize);
        let renderer = Renderer::new(cam, cfg.target.clone(), &cfg.camera.synthetic);
        let persist = run_dir.map(|d| d.join("world-object.txt"));
        let w_h_o0 = persist.as_deref().and_then(read_pose);
        Ok(Self {
            renderer,
            scenario: Scenario::new(&cfg.scenario, &cfg.control.desired),
            g_h_c: true_hand_eye(cfg),
            w_h_o0,
            width,
            height,
            persist,
            interlaced,
        })
    }

    /// Size of the frames this camera produces.
    pub fn frame_size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The object's start pose in the world, once known.
    pub fn world_object_start(&self) -> Option<Transform> {
        self.w_h_o0
    }

    /// Renders the frame seen from gripper pose `w_h_g` at run time `t_s` into `out`.
    pub fn render(
        &mut self,
        w_h_g: &Transform,
        t_s: f64,
        out: &mut [u8],
        stride: usize,
    ) -> Result<FrameTruth, CameraError> {
        let w_h_c = w_h_g * self.g_h_c;
        let w_h_o0 = match self.w_h_o0 {
            Some(h) => h,
            None => {
                let h = w_h_c * self.scenario.object_start();
                if let Some(p) = &self.persist {
                    write_pose(p, &h);
                }
                self.w_h_o0 = Some(h);
                h
            }
        };
        let w_h_o = self.scenario.object_at(&w_h_o0, t_s);
        let c_h_o = relative_pose(&w_h_c, &w_h_o);
        let stats = match self.interlaced {
            None => self
                .renderer
                .render(&c_h_o, out, self.width, self.height, stride)?,
            Some(dt) => {
                let odd = relative_pose(&w_h_c, &self.scenario.object_at(&w_h_o0, t_s + dt));
                self.renderer.render_interlaced(
                    &c_h_o,
                    &odd,
                    out,
                    self.width,
                    self.height,
                    stride,
                )?
            }
        };
        Ok(FrameTruth {
            c_h_o,
            w_h_o,
            w_h_g: *w_h_g,
            dots_visible: stats.dots_visible,
        })
    }
}

fn read_pose(path: &Path) -> Option<Transform> {
    let text = std::fs::read_to_string(path).ok()?;
    let v: Vec<f64> = text
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect();
    (v.len() == 6).then(|| servo_geometry::transform([v[0], v[1], v[2]], [v[3], v[4], v[5]]))
}

fn write_pose(path: &Path, h: &Transform) {
    let (t, r) = servo_geometry::parts(h);
    let text = format!("{} {} {} {} {} {}\n", t[0], t[1], t[2], r[0], r[1], r[2]);
    // Best effort: without it a restarted camera re-anchors the object, which the run's
    // report then shows as a step.
    let tmp = path.with_extension("tmp");
    if std::fs::write(&tmp, text).is_ok() {
        let _ = std::fs::rename(&tmp, path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_the_target_at_the_configured_start_and_remembers_the_world() {
        let cfg = SystemConfig::embedded();
        let dir = std::env::temp_dir().join(format!("servo-camera-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut cam = SyntheticCamera::new(&cfg, Some(&dir)).unwrap();
        let (w, h) = cam.frame_size();
        let mut buf = vec![0u8; w * h];
        let w_h_g = servo_geometry::transform([0.5, 0.1, 0.4], [3.0, 0.0, 0.0]);
        let truth = cam.render(&w_h_g, 0.0, &mut buf, w).unwrap();
        assert_eq!(truth.dots_visible, 25);
        // At t = 0 the true relative pose is the configured start.
        let (dt, dr) = servo_geometry::distance(
            &truth.c_h_o,
            &Scenario::new(&cfg.scenario, &cfg.control.desired).object_start(),
        );
        assert!(dt < 1e-9 && dr < 1e-9);
        // Dark dots on a light background.
        let dark = buf.iter().filter(|&&p| p < 100).count();
        assert!(dark > 1000 && dark < w * h / 4, "{dark} dark pixels");

        // A restarted camera finds the same world.
        let again = SyntheticCamera::new(&cfg, Some(&dir)).unwrap();
        let (dt, _) = servo_geometry::distance(&again.world_object_start().unwrap(), &truth.w_h_o);
        assert!(dt < 1e-9);
        std::fs::remove_dir_all(&dir).ok();
    }
}
