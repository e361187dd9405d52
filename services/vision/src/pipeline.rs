//! The one stateful entry point the vision process calls per frame: [`Tracker::process`] takes
//! a borrowed grey frame and returns the object pose in the camera frame, or why not.
//!
//! Per frame: find the dots (tracking windows around the previous frame's dots when tracking,
//! falling back to the full frame when a dot is lost or the pose does not fit), order them into
//! the grid, undistort, estimate, correct the centroids' perspective bias and estimate again
//! from there, check the reprojection RMS. Field-only mode processes the even field of an
//! interlaced frame with the field camera (half the lines, fy and cy halved).
//!
//! Runs in the vision loop: all buffers are made in [`Tracker::new`]; in steady state a frame
//! does not allocate (except inside OpenCV for the `ippe` estimator), never blocks and never
//! panics.

use nalgebra::Isometry3;
use servo_config::{target::TargetSpec, vision::VisionSection};
use servo_models::CameraModel;

use crate::{
    Blob, ExtractParams, Extractor, GrayImage, GridFinder, Rejection,
    estimate::{self, EstimatorKind, Observations, PoseEstimator, bias},
};

/// One frame's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    /// The object pose in the camera frame, X_cam = R X_obj + t (metres).
    pub c_h_o: Isometry3<f64>,
    /// Reprojection RMS of the dots, pixels.
    pub rms_px: f64,
    /// Dots used.
    pub dots_used: u32,
    /// The estimator that produced the pose.
    pub estimator: EstimatorKind,
    /// The dots were found by tracking windows rather than a full-frame search.
    pub tracked: bool,
}

/// Counters since the tracker was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerStats {
    pub frames: u64,
    pub full_frame_searches: u64,
    pub tracked_frames: u64,
    /// Tracking lost a dot or its pose did not fit, so the full frame was searched.
    pub fallbacks: u64,
    pub rejected: u64,
}

/// Dot finding, grid ordering and pose estimation with its state and buffers.
#[derive(Debug)]
pub struct Tracker {
    frame_camera: CameraModel,
    camera: CameraModel,
    target: TargetSpec,
    cfg: VisionSection,
    field_only: bool,
    max_rms_px: f64,
    extractor: Extractor,
    grid: GridFinder,
    estimator: Box<dyn PoseEstimator>,
    object: Vec<[f64; 2]>,
    pixels: Vec<[f64; 2]>,
    /// Each dot's displacement over the last tracked frame (the windows' constant-velocity
    /// prediction); zero after a full-frame search.
    motion: Vec<[f64; 2]>,
    /// This frame's dots while tracking, kept apart until every dot is found.
    found: Vec<([f64; 2], f64)>,
    areas: Vec<f64>,
    normalized: Vec<[f64; 2]>,
    corrected: Vec<[f64; 2]>,
    last_pose: Option<Isometry3<f64>>,
    have_track: bool,
    stats: TrackerStats,
}

impl Tracker {
    /// A tracker for frames of `camera`, the target and the vision settings.
    pub fn new(camera: CameraModel, target: TargetSpec, cfg: &VisionSection) -> Self {
        let n = target.dot_count();
        let mut object = Vec::with_capacity(n);
        for r in 0..target.rows {
            for c in 0..target.cols {
                let p = target.dot_position(r, c);
                object.push([p[0], p[1]]);
            }
        }
        Self {
            frame_camera: camera,
            camera,
            extractor: Extractor::new(ExtractParams {
                min_contrast: cfg.min_contrast,
                ..ExtractParams::new(target.polarity)
            }),
            grid: GridFinder::new(target.rows, target.cols),
            estimator: estimate::make(cfg.estimator, cfg.heuring_murray_iterations),
            target,
            cfg: cfg.clone(),
            field_only: false,
            max_rms_px: cfg.max_reprojection_rms_px,
            object,
            pixels: vec![[0.0; 2]; n],
            motion: vec![[0.0; 2]; n],
            found: vec![([0.0; 2], 0.0); n],
            areas: vec![0.0; n],
            normalized: vec![[0.0; 2]; n],
            corrected: vec![[0.0; 2]; n],
            last_pose: None,
            have_track: false,
            stats: TrackerStats::default(),
        }
    }

    /// Field-only mode: process the even field (lines 0, 2, ...) of each frame with the field
    /// camera. Forgets the track.
    pub fn set_field_only(&mut self, on: bool) {
        self.field_only = on;
        self.camera = if on {
            self.frame_camera.field_only()
        } else {
            self.frame_camera
        };
        self.reset();
    }

    /// Uses a custom estimator (for comparisons such as the linear Tsai solution).
    pub fn set_estimator_boxed(&mut self, estimator: Box<dyn PoseEstimator>) {
        self.cfg.estimator = estimator.kind();
        self.estimator = estimator;
    }

    /// Changes the reprojection RMS limit (pixels; `vision.max_reprojection_rms_px`).
    pub fn set_max_rms_px(&mut self, limit: f64) {
        self.max_rms_px = limit;
    }

    /// Forgets the previous frame: the next frame is searched in full.
    pub fn reset(&mut self) {
        self.have_track = false;
        self.last_pose = None;
    }

    /// The camera the processed images are seen with (the field camera in field-only mode).
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    pub fn target(&self) -> &TargetSpec {
        &self.target
    }

    /// The dot centres of the last successful frame, pixels of the processed image, row-major
    /// (dot (row, col) at `row * cols + col`).
    pub fn dots(&self) -> &[[f64; 2]] {
        &self.pixels
    }

    /// The blobs of the last full-frame search (for drawing and diagnosis).
    pub fn blobs(&self) -> &[Blob] {
        self.extractor.blobs()
    }

    pub fn stats(&self) -> TrackerStats {
        self.stats
    }

    /// Finds the target in one frame and estimates its pose.
    pub fn process(&mut self, frame: GrayImage<'_>) -> Result<PoseEstimate, Rejection> {
        self.stats.frames += 1;
        let r = self.process_inner(frame);
        match r {
            Ok(_) => self.have_track = true,
            Err(_) => {
                self.stats.rejected += 1;
                self.reset();
            }
        }
        r
    }

    fn process_inner(&mut self, frame: GrayImage<'_>) -> Result<PoseEstimate, Rejection> {
        let img = if self.field_only {
            frame.field(0)
        } else {
            frame
        };
        if img.width() != self.camera.width as usize || img.height() != self.camera.height as usize
        {
            return Err(Rejection::ImageSize {
                width: frame.width() as u32,
                height: frame.height() as u32,
                expected_width: self.frame_camera.width,
                expected_height: self.frame_camera.height,
            });
        }
        if self.cfg.tracking && self.have_track && self.track(&img) {
            match self.solve(true) {
                Ok(e) if e.rms_px <= self.max_rms_px => {
                    self.stats.tracked_frames += 1;
                    return Ok(e);
                }
                _ => self.stats.fallbacks += 1,
            }
        } else if self.cfg.tracking && self.have_track {
            self.stats.fallbacks += 1;
        }
        self.stats.full_frame_searches += 1;
        self.search(&img)?;
        let e = self.solve(false)?;
        if e.rms_px > self.max_rms_px {
            return Err(Rejection::Reprojection {
                rms_px: e.rms_px,
                limit_px: self.max_rms_px,
            });
        }
        Ok(e)
    }

    /// Tracking-mode extraction alone (for benches and diagnosis): searches the windows around
    /// the last dots and updates them. False when there is no track or a dot is lost.
    pub fn extract_tracked(&mut self, frame: GrayImage<'_>) -> bool {
        let img = if self.field_only {
            frame.field(0)
        } else {
            frame
        };
        self.have_track && self.track(&img)
    }

    /// Full-frame search: extraction and grid ordering into `pixels`.
    fn search(&mut self, img: &GrayImage<'_>) -> Result<(), Rejection> {
        let limit = self.extractor.params().max_candidates as u32;
        let blobs = self
            .extractor
            .extract(img)
            .map_err(|found| Rejection::TooManyCandidates { found, limit })?;
        let order = self.grid.find(blobs, img.width(), img.height())?;
        // The displacement from the previous frame's dots, when there were any, predicts the
        // next frame's windows.
        let moved = self.have_track;
        for (k, &b) in order.iter().enumerate() {
            let b = &blobs[b as usize];
            self.motion[k] = if moved {
                [b.x - self.pixels[k][0], b.y - self.pixels[k][1]]
            } else {
                [0.0, 0.0]
            };
            self.pixels[k] = [b.x, b.y];
            self.areas[k] = b.area as f64;
        }
        Ok(())
    }

    /// Tracking: each dot searched in a window around its position predicted at constant
    /// velocity from the last two frames. False when a dot is lost.
    fn track(&mut self, img: &GrayImage<'_>) -> bool {
        let (rows, cols) = (self.target.rows as usize, self.target.cols as usize);
        for r in 0..rows {
            for c in 0..cols {
                let k = r * cols + c;
                let p = self.pixels[k];
                // Distance to the nearest grid neighbour.
                let mut sp = f64::MAX;
                for (dr, dc) in [(0i64, 1i64), (0, -1), (1, 0), (-1, 0)] {
                    let (nr, nc) = (r as i64 + dr, c as i64 + dc);
                    if nr >= 0 && nc >= 0 && (nr as usize) < rows && (nc as usize) < cols {
                        let q = self.pixels[nr as usize * cols + nc as usize];
                        sp = sp.min(((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt());
                    }
                }
                let rad = (self.areas[k] / std::f64::consts::PI).sqrt();
                let half = (0.5 * sp).min(1.6 * rad + 6.0).max(rad + 3.0);
                let m = self.motion[k];
                let (px, py) = (p[0] + m[0], p[1] + m[1]);
                match self
                    .extractor
                    .extract_window(img, px, py, half, self.areas[k])
                {
                    Some(b) => self.found[k] = ([b.x, b.y], b.area as f64),
                    None => return false,
                }
            }
        }
        for k in 0..self.found.len() {
            let (q, a) = self.found[k];
            self.motion[k] = [q[0] - self.pixels[k][0], q[1] - self.pixels[k][1]];
            self.pixels[k] = q;
            self.areas[k] = a;
        }
        true
    }

    /// Undistorts `pixels`, estimates, corrects the centroid bias and re-estimates.
    fn solve(&mut self, tracked: bool) -> Result<PoseEstimate, Rejection> {
        for (p, n) in self.pixels.iter().zip(self.normalized.iter_mut()) {
            *n = self.camera.pixel_to_normalized(p[0], p[1]);
        }
        let (fx, fy) = (self.camera.fx, self.camera.fy);
        let obs = Observations {
            object: &self.object,
            image: &self.normalized,
            fx,
            fy,
        };
        let seed = if tracked { self.last_pose } else { None };
        let mut pose = self.estimator.estimate(&obs, seed.as_ref())?;
        let rms = if self.cfg.correct_centroid_bias {
            let radius = self.target.dot_diameter_m / 2.0;
            bias::correct(
                &pose,
                &self.object,
                &self.normalized,
                radius,
                &mut self.corrected,
            );
            let obs2 = Observations {
                object: &self.object,
                image: &self.corrected,
                fx,
                fy,
            };
            pose = self.estimator.estimate(&obs2, Some(&pose))?;
            obs2.rms_px(&pose)
        } else {
            obs.rms_px(&pose)
        };
        self.last_pose = Some(pose);
        Ok(PoseEstimate {
            c_h_o: pose,
            rms_px: rms,
            dots_used: self.object.len() as u32,
            estimator: self.estimator.kind(),
            tracked,
        })
    }
}
