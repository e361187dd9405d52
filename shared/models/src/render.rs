//! The World-To-Screen renderer: the dot-grid target as a camera at pose `C_H_O` sees it
//! (X_cam = R X_obj + t), with perspective, OpenCV distortion, anti-aliased dots (analytic
//! coverage of each projected dot's edge), Gaussian blur, uneven light (vignetting), Gaussian
//! sensor noise and, optionally, the two fields of an interlaced frame taken at different poses.
//!
//! It renders into a borrowed `&mut [u8]` (width, height, stride), so the synthetic camera can
//! draw straight into a shared-memory loan. All buffers are made in [`Renderer::new`]; a frame
//! does not allocate (unless the frame size changes), never blocks and never panics. Only pixels
//! near the dots are shaded; the rest is a cheap background fill. The noise comes from a seeded
//! generator, so a sequence of frames is repeatable.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};
use servo_config::{
    camera::SyntheticSection,
    target::{Polarity, TargetSpec},
};

use crate::{CameraModel, ModelError};

/// Length of the precomputed table of Gaussian noise samples.
const NOISE_LEN: usize = 1 << 17;

/// What a frame contained.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RenderStats {
    /// Dots whose image lies at least partly in the frame.
    pub dots_visible: u32,
    /// Of those, dots cut by the frame border.
    pub dots_cut: u32,
}

/// A pixel rectangle, half-open: x0 <= x < x1, y0 <= y < y1.
#[derive(Debug, Clone, Copy, Default)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }
    fn union(&self, o: &Rect) -> Rect {
        if self.is_empty() {
            return *o;
        }
        Rect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

/// Renders the target; see the module documentation.
#[derive(Debug)]
pub struct Renderer {
    camera: CameraModel,
    target: TargetSpec,
    opts: SyntheticSection,
    background: f32,
    dot: f32,
    kernel: Vec<f32>,
    cov: Vec<f32>,
    tmp: Vec<f32>,
    col_gain: Vec<f32>,
    noise: Vec<f32>,
    /// Per visible dot: its clipped box, object-plane centre and projected centre.
    boxes: Vec<(Rect, [f64; 2], [f64; 2])>,
    rng: StdRng,
}

impl Renderer {
    /// A renderer for `camera` (the true camera, as the synthetic source sees the world), the
    /// target and the synthetic options (noise, blur, vignetting, grey levels, seed). Dark
    /// targets get the darker of the two grey levels for their dots, light targets the brighter.
    pub fn new(camera: CameraModel, target: TargetSpec, opts: &SyntheticSection) -> Self {
        let (lo, hi) = {
            let (a, b) = (opts.background_level as f32, opts.dot_level as f32);
            (a.min(b), a.max(b))
        };
        let (background, dot) = match target.polarity {
            Polarity::Dark => (hi, lo),
            Polarity::Light => (lo, hi),
        };
        let sigma = opts.blur_sigma_px.max(0.0);
        let kernel = if sigma > 0.05 {
            let r = (3.0 * sigma).ceil() as i32;
            let mut k: Vec<f32> = (-r..=r)
                .map(|i| (-(i as f64).powi(2) / (2.0 * sigma * sigma)).exp() as f32)
                .collect();
            let s: f32 = k.iter().sum();
            k.iter_mut().for_each(|v| *v /= s);
            k
        } else {
            vec![1.0]
        };
        let mut rng = StdRng::seed_from_u64(opts.seed);
        let noise = match Normal::new(0.0f32, opts.noise_sigma.max(0.0) as f32) {
            Ok(n) if opts.noise_sigma > 0.0 => (0..NOISE_LEN).map(|_| n.sample(&mut rng)).collect(),
            _ => vec![0.0; NOISE_LEN],
        };
        let n = (camera.width * camera.height) as usize;
        let n_dots = target.dot_count();
        Self {
            camera,
            target,
            opts: opts.clone(),
            background,
            dot,
            kernel,
            cov: Vec::with_capacity(n),
            tmp: Vec::with_capacity(n),
            col_gain: Vec::with_capacity(camera.width as usize),
            noise,
            boxes: Vec::with_capacity(n_dots),
            rng,
        }
    }

    /// The camera this renderer draws for.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The target it draws.
    pub fn target(&self) -> &TargetSpec {
        &self.target
    }

    /// Renders one progressive frame at pose `c_h_o` into `out` (row r starts at `r * stride`).
    pub fn render(
        &mut self,
        c_h_o: &Isometry3<f64>,
        out: &mut [u8],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<RenderStats, ModelError> {
        check_buffer(out.len(), width, height, stride)?;
        let cam = self.camera;
        Ok(self.render_with(&cam, c_h_o, out, width, height, stride, 1, 0))
    }

    /// Renders an interlaced frame: the even lines (0, 2, ...) at pose `even`, the odd lines at
    /// pose `odd` (the pose half a frame period later), as an interlaced camera captures a
    /// moving scene.
    pub fn render_interlaced(
        &mut self,
        even: &Isometry3<f64>,
        odd: &Isometry3<f64>,
        out: &mut [u8],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<RenderStats, ModelError> {
        check_buffer(out.len(), width, height, stride)?;
        let (c0, c1) = (self.camera.field(0), self.camera.field(1));
        let a = self.render_with(&c0, even, out, width, height.div_ceil(2), 2 * stride, 2, 0);
        let mut b = RenderStats::default();
        if height >= 2 {
            b = self.render_with(
                &c1,
                odd,
                &mut out[stride..],
                width,
                height / 2,
                2 * stride,
                2,
                1,
            );
        }
        Ok(RenderStats {
            dots_visible: a.dots_visible.max(b.dots_visible),
            dots_cut: a.dots_cut.max(b.dots_cut),
        })
    }

    /// Renders a frame of the camera's size into a new buffer (tests and tools).
    pub fn render_to_vec(&mut self, c_h_o: &Isometry3<f64>) -> Vec<u8> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let mut v = vec![0u8; w * h];
        let cam = self.camera;
        self.render_with(&cam, c_h_o, &mut v, w, h, w, 1, 0);
        v
    }

    /// The renderer proper. `row_scale`, `row_offset` map a buffer row to a frame row (for the
    /// vignetting of a field).
    #[allow(clippy::too_many_arguments)]
    fn render_with(
        &mut self,
        cam: &CameraModel,
        pose: &Isometry3<f64>,
        out: &mut [u8],
        width: usize,
        height: usize,
        stride: usize,
        row_scale: usize,
        row_offset: usize,
    ) -> RenderStats {
        let mut stats = RenderStats::default();
        let rot = pose.rotation.to_rotation_matrix();
        let r = rot.matrix();
        let t = pose.translation.vector;
        // Object plane (z = 0) to normalised image: M [X Y 1]^T ~ [x y 1]^T.
        let m = Matrix3::from_columns(&[r.column(0).into_owned(), r.column(1).into_owned(), t]);
        let minv = m.try_inverse();
        let radius = self.target.dot_diameter_m / 2.0;
        let margin = (self.kernel.len() / 2) as i32 + 2;
        let (wi, hi) = (width as i32, height as i32);

        // 1. The box of each dot's image.
        self.boxes.clear();
        let mut union = Rect::default();
        if minv.is_some() {
            for row in 0..self.target.rows {
                for col in 0..self.target.cols {
                    let c = self.target.dot_position(row, col);
                    let mut b = Rect {
                        x0: i32::MAX,
                        y0: i32::MAX,
                        x1: i32::MIN,
                        y1: i32::MIN,
                    };
                    let mut ok = true;
                    for k in 0..24 {
                        let a = k as f64 * std::f64::consts::TAU / 24.0;
                        let p = Point3::new(c[0] + radius * a.cos(), c[1] + radius * a.sin(), 0.0);
                        let q = pose * p;
                        match cam.project(&q) {
                            Some([u, v]) if q.z > 1e-6 && u.abs() < 1e6 && v.abs() < 1e6 => {
                                b.x0 = b.x0.min(u.floor() as i32);
                                b.y0 = b.y0.min(v.floor() as i32);
                                b.x1 = b.x1.max(u.ceil() as i32 + 1);
                                b.y1 = b.y1.max(v.ceil() as i32 + 1);
                            }
                            _ => ok = false,
                        }
                    }
                    let Some(pc) = cam.project(&(pose * Point3::new(c[0], c[1], 0.0))) else {
                        continue;
                    };
                    if !ok {
                        continue;
                    }
                    let full = Rect {
                        x0: b.x0 - margin,
                        y0: b.y0 - margin,
                        x1: b.x1 + margin,
                        y1: b.y1 + margin,
                    };
                    let clipped = Rect {
                        x0: full.x0.max(0),
                        y0: full.y0.max(0),
                        x1: full.x1.min(wi),
                        y1: full.y1.min(hi),
                    };
                    if clipped.is_empty() {
                        continue;
                    }
                    stats.dots_visible += 1;
                    if b.x0 < 0 || b.y0 < 0 || b.x1 > wi || b.y1 > hi {
                        stats.dots_cut += 1;
                    }
                    self.boxes.push((clipped, [c[0], c[1]], pc));
                    union = union.union(&clipped);
                }
            }
        }

        // 2. Coverage of the dots in the union box, then blur.
        let (uw, uh) = (
            (union.x1 - union.x0).max(0) as usize,
            (union.y1 - union.y0).max(0) as usize,
        );
        self.cov.clear();
        self.cov.resize(uw * uh, 0.0);
        if let (Some(minv), false) = (minv, union.is_empty()) {
            for &(b, c, pc) in &self.boxes {
                shade_dot(cam, &minv, c, radius, pc, &b, &union, uw, &mut self.cov);
            }
            if self.kernel.len() > 1 {
                blur(&self.kernel, &mut self.cov, &mut self.tmp, uw, uh);
            }
        }

        // 3. Compose: background, dots, vignetting, noise.
        if self.col_gain.len() != width {
            self.col_gain.resize(width, 0.0);
        }
        let frame_w = width as f64;
        let frame_h = (height * row_scale) as f64;
        let (mx, my) = ((frame_w - 1.0) / 2.0, (frame_h - 1.0) / 2.0);
        let r2max = (mx * mx + my * my).max(1.0);
        let vig = self.opts.vignetting;
        for (u, g) in self.col_gain.iter_mut().enumerate() {
            let dx = u as f64 - mx;
            *g = (1.0 - vig * dx * dx / r2max) as f32;
        }
        let (bg, dl) = (self.background, self.dot - self.background);
        for v in 0..height {
            let fy = (v * row_scale + row_offset) as f64 - my;
            let rg = (-vig * fy * fy / r2max) as f32;
            let off = self
                .rng
                .random_range(0..NOISE_LEN - width.min(NOISE_LEN - 1));
            let noise = &self.noise[off..off + width.min(NOISE_LEN - off)];
            let line = &mut out[v * stride..v * stride + width];
            let in_union = !union.is_empty() && (v as i32) >= union.y0 && (v as i32) < union.y1;
            if in_union {
                let crow = &self.cov[(v as i32 - union.y0) as usize * uw..][..uw];
                let (x0, x1) = (union.x0 as usize, union.x1 as usize);
                for u in 0..x0 {
                    line[u] = quant(bg * (self.col_gain[u] + rg) + noise[u]);
                }
                for u in x0..x1 {
                    let base = bg + dl * crow[u - x0];
                    line[u] = quant(base * (self.col_gain[u] + rg) + noise[u]);
                }
                for u in x1..width {
                    line[u] = quant(bg * (self.col_gain[u] + rg) + noise[u]);
                }
            } else {
                for ((o, g), n) in line.iter_mut().zip(&self.col_gain).zip(noise) {
                    *o = quant(bg * (g + rg) + n);
                }
            }
        }
        stats
    }
}

#[inline]
fn quant(v: f32) -> u8 {
    (v + 0.5).clamp(0.0, 255.0) as u8
}

fn check_buffer(len: usize, width: usize, height: usize, stride: usize) -> Result<(), ModelError> {
    let bad = |message| {
        Err(ModelError::BadBuffer {
            width,
            height,
            stride,
            len,
            message,
        })
    };
    if width == 0 || height == 0 {
        return bad("empty image");
    }
    if stride < width {
        return bad("stride smaller than width");
    }
    match stride
        .checked_mul(height - 1)
        .and_then(|n| n.checked_add(width))
    {
        Some(n) if n <= len => Ok(()),
        _ => bad("buffer too short"),
    }
}

/// Pixel to object-plane point (metres), or `None` when the ray misses the plane.
#[inline]
fn pixel_to_plane(
    cam: &CameraModel,
    minv: &Matrix3<f64>,
    u: f64,
    v: f64,
    guess: &mut [f64; 2],
) -> Option<[f64; 2]> {
    let xd = (u - cam.cx) / cam.fx;
    let yd = (v - cam.cy) / cam.fy;
    let n = cam.undistort_normalized(xd, yd, *guess);
    *guess = n;
    let h = minv * Vector3::new(n[0], n[1], 1.0);
    if h.z <= 1e-12 {
        return None;
    }
    Some([h.x / h.z, h.y / h.z])
}

/// Writes the coverage of one dot (object centre `c`, radius `radius`) into the union buffer.
#[allow(clippy::too_many_arguments)]
fn shade_dot(
    cam: &CameraModel,
    minv: &Matrix3<f64>,
    c: [f64; 2],
    radius: f64,
    pc: [f64; 2],
    b: &Rect,
    union: &Rect,
    uw: usize,
    cov: &mut [f32],
) {
    // Jacobian of the object-plane point with respect to the pixel, at the dot's centre.
    let mut g = [(pc[0] - cam.cx) / cam.fx, (pc[1] - cam.cy) / cam.fy];
    let (Some(p0), Some(pu), Some(pv)) = (
        pixel_to_plane(cam, minv, pc[0], pc[1], &mut g),
        pixel_to_plane(cam, minv, pc[0] + 1.0, pc[1], &mut g.clone()),
        pixel_to_plane(cam, minv, pc[0], pc[1] + 1.0, &mut g.clone()),
    ) else {
        return;
    };
    let j = [
        [pu[0] - p0[0], pv[0] - p0[0]],
        [pu[1] - p0[1], pv[1] - p0[1]],
    ];
    for v in b.y0..b.y1 {
        let mut guess = [
            (b.x0 as f64 - cam.cx) / cam.fx,
            (v as f64 - cam.cy) / cam.fy,
        ];
        let crow = &mut cov[(v - union.y0) as usize * uw..][..uw];
        for u in b.x0..b.x1 {
            let Some(p) = pixel_to_plane(cam, minv, u as f64, v as f64, &mut guess) else {
                continue;
            };
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            let d = (dx * dx + dy * dy).sqrt();
            let a = if d < 1e-12 {
                1.0
            } else {
                let (nx, ny) = (dx / d, dy / d);
                let gu = j[0][0] * nx + j[1][0] * ny;
                let gv = j[0][1] * nx + j[1][1] * ny;
                let grad = (gu * gu + gv * gv).sqrt().max(1e-15);
                (0.5 - (d - radius) / grad).clamp(0.0, 1.0)
            };
            let o = &mut crow[(u - union.x0) as usize];
            *o = o.max(a as f32);
        }
    }
}

/// Separable Gaussian blur of `img` (w x h) in place, zero outside.
fn blur(kernel: &[f32], img: &mut [f32], tmp: &mut Vec<f32>, w: usize, h: usize) {
    let r = kernel.len() / 2;
    tmp.clear();
    tmp.resize(w * h, 0.0);
    for y in 0..h {
        let src = &img[y * w..(y + 1) * w];
        let dst = &mut tmp[y * w..(y + 1) * w];
        for x in 0..w {
            let lo = x.saturating_sub(r);
            let hi = (x + r + 1).min(w);
            let mut s = 0.0;
            for (xx, s_val) in src.iter().enumerate().take(hi).skip(lo) {
                s += s_val * kernel[xx + r - x];
            }
            dst[x] = s;
        }
    }
    img.iter_mut().for_each(|v| *v = 0.0);
    for y in 0..h {
        let lo = y.saturating_sub(r);
        let hi = (y + r + 1).min(h);
        for yy in lo..hi {
            let k = kernel[yy + r - y];
            let (src, dst) = (&tmp[yy * w..(yy + 1) * w], &mut img[y * w..(y + 1) * w]);
            for (d, s) in dst.iter_mut().zip(src) {
                *d += k * s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn setup(noise: f64, blur: f64) -> Renderer {
        let cam = CameraModel::new(
            640,
            480,
            [800.0, 800.0, 319.5, 239.5],
            [-0.2, 0.05, 0.0, 0.0, 0.0],
        )
        .unwrap();
        let opts = SyntheticSection {
            noise_sigma: noise,
            blur_sigma_px: blur,
            vignetting: 0.0,
            ..Default::default()
        };
        Renderer::new(cam, TargetSpec::default(), &opts)
    }

    fn pose(tilt_deg: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.01, -0.02, z),
            UnitQuaternion::from_euler_angles(
                tilt_deg.to_radians(),
                0.3 * tilt_deg.to_radians(),
                0.1,
            ),
        )
    }

    /// Weighted centroid of darkness in a window: the image of a dot's centre, up to the
    /// (small) perspective bias.
    fn centroid(img: &[u8], w: usize, c: [f64; 2], half: i32, bg: f64) -> [f64; 2] {
        let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for v in (c[1] as i32 - half)..=(c[1] as i32 + half) {
            for u in (c[0] as i32 - half)..=(c[0] as i32 + half) {
                let wgt = (bg - img[v as usize * w + u as usize] as f64).max(0.0);
                s += wgt;
                sx += wgt * u as f64;
                sy += wgt * v as f64;
            }
        }
        [sx / s, sy / s]
    }

    #[test]
    fn dots_land_where_the_camera_projects_them() {
        let mut r = setup(0.0, 0.8);
        let p = pose(20.0, 0.6);
        let img = r.render_to_vec(&p);
        let cam = *r.camera();
        for (row, col) in [(0, 0), (2, 2), (4, 1), (3, 4)] {
            let c = r.target().dot_position(row, col);
            let pc = cam.project(&(p * Point3::new(c[0], c[1], 0.0))).unwrap();
            let m = centroid(&img, 640, pc, 20, 220.0);
            let err = ((m[0] - pc[0]).powi(2) + (m[1] - pc[1]).powi(2)).sqrt();
            assert!(err < 0.2, "dot ({row},{col}) at {m:?}, projected {pc:?}");
        }
        // The background is the background level, a dot's middle the dot level.
        assert_eq!(img[5], 220);
        let c = cam.project(&(p * Point3::new(0.0, 0.0, 0.0))).unwrap();
        assert_eq!(img[c[1].round() as usize * 640 + c[0].round() as usize], 30);
    }

    #[test]
    fn same_seed_same_frames_and_noise_has_its_sigma() {
        let p = pose(10.0, 0.7);
        let (mut a, mut b) = (setup(3.0, 0.7), setup(3.0, 0.7));
        let (fa, fb) = (a.render_to_vec(&p), b.render_to_vec(&p));
        assert_eq!(fa, fb);
        assert_ne!(
            fa,
            a.render_to_vec(&p),
            "the noise changes from frame to frame"
        );
        let bg: Vec<f64> = fa[..640 * 10].iter().map(|v| *v as f64).collect();
        let mean = bg.iter().sum::<f64>() / bg.len() as f64;
        let sd = (bg.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / bg.len() as f64).sqrt();
        assert!(
            (mean - 220.0).abs() < 0.3 && (sd - 3.0).abs() < 0.3,
            "mean {mean} sd {sd}"
        );
    }

    #[test]
    fn renders_into_a_strided_buffer_and_checks_it() {
        let mut r = setup(0.0, 0.0);
        let p = pose(0.0, 0.6);
        let full = r.render_to_vec(&p);
        let mut strided = vec![7u8; 700 * 480];
        let s = r.render(&p, &mut strided, 640, 480, 700).unwrap();
        assert_eq!(
            s,
            RenderStats {
                dots_visible: 25,
                dots_cut: 0
            }
        );
        for v in 0..480 {
            assert_eq!(
                &strided[v * 700..v * 700 + 640],
                &full[v * 640..(v + 1) * 640]
            );
            assert!(
                strided[v * 700 + 640..v * 700 + 700]
                    .iter()
                    .all(|x| *x == 7)
            );
        }
        let e = r
            .render(&p, &mut strided[..1000], 640, 480, 700)
            .unwrap_err();
        assert!(e.to_string().contains("buffer too short"), "{e}");
    }

    #[test]
    fn interlaced_fields_are_the_field_cameras_images() {
        let mut r = setup(0.0, 0.0);
        let (p0, p1) = (pose(5.0, 0.6), pose(5.0, 0.62));
        let mut frame = vec![0u8; 640 * 480];
        r.render_interlaced(&p0, &p1, &mut frame, 640, 480, 640)
            .unwrap();
        let mut f = Renderer::new(r.camera().field(1), r.target().clone(), &r.opts.clone());
        let mut odd = vec![0u8; 640 * 240];
        f.render_with(&r.camera().field(1), &p1, &mut odd, 640, 240, 640, 2, 1);
        for j in 0..240 {
            assert_eq!(
                &frame[(2 * j + 1) * 640..(2 * j + 2) * 640],
                &odd[j * 640..(j + 1) * 640]
            );
        }
    }

    #[test]
    fn a_target_behind_the_camera_renders_background_only() {
        let mut r = setup(0.0, 0.7);
        let img = r.render_to_vec(&pose(0.0, -0.6));
        assert!(img.iter().all(|v| *v == 220));
    }
}
