//! `servo pose`: find the dot target in one image and print its pose in the camera frame.
//!
//! `--json` prints one object: `method`, `dots`, `rvec` (axis-angle, radians), `tvec` (metres)
//! of the object in the camera frame (X_cam = R X_obj + t, as OpenCV), `reprojection_rms_px`
//! and `micros` (extraction plus estimation, buffers warm, file reading excluded). A rejected
//! frame exits with code 2 and says why (in JSON too: `rejected`, `reason`, `message`).
//! `--draw OUT.png` writes the image with the dots, their order and the target's axes.

use std::{path::PathBuf, process::ExitCode, time::Instant};

use anyhow::{Context, bail};
use clap::Args;
use nalgebra::Point3;
use opencv::{
    core::{Mat, Point, Scalar, Vector},
    imgcodecs, imgproc,
    prelude::*,
};
use servo_config::{target::TargetSpec, vision::VisionSection};
use servo_models::CameraModel;
use servo_vision::{GrayImage, PoseEstimate, Rejection, Tracker, estimate};

#[derive(Debug, Args)]
pub struct PoseArgs {
    /// The image (any format OpenCV reads; converted to grey).
    #[arg(long)]
    image: PathBuf,
    /// OpenCV camera YAML (image_width, image_height, camera_matrix, distortion_coefficients).
    #[arg(long)]
    camera: PathBuf,
    /// The target file (rows, cols, spacing_m, dot_diameter_m, polarity).
    #[arg(long)]
    target: PathBuf,
    /// Estimator: tsai, heuring-murray, ippe or default.
    #[arg(long, default_value = "default", value_parser = ["tsai", "heuring-murray", "ippe", "default"])]
    method: String,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// Write the image with the dots, their order and the projected target axes.
    #[arg(long, value_name = "OUT.png")]
    draw: Option<PathBuf>,
    /// Use only the even field (every other line) of an interlaced image.
    #[arg(long)]
    field_only: bool,
}

pub fn run(a: PoseArgs) -> anyhow::Result<ExitCode> {
    let (result, micros) = analyse(&a)?;
    let code = if result.is_ok() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    };
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&json(&a.method, &result, micros))?
        );
        return Ok(code);
    }
    match result {
        Ok(e) => {
            let rvec = e.c_h_o.rotation.scaled_axis();
            let t = e.c_h_o.translation.vector;
            println!("method      {}", a.method);
            println!("dots        {}", e.dots_used);
            println!(
                "rvec        [{:.6}, {:.6}, {:.6}] rad ({:.3} deg)",
                rvec.x,
                rvec.y,
                rvec.z,
                rvec.norm().to_degrees()
            );
            println!("tvec        [{:.5}, {:.5}, {:.5}] m", t.x, t.y, t.z);
            println!("rms         {:.3} px", e.rms_px);
            println!("time        {micros:.0} us (extraction + estimation)");
        }
        Err(r) => println!("rejected: {r} ({})", r.code()),
    }
    Ok(code)
}

/// Reads the files, finds the target and estimates; the time covers extraction and estimation
/// only. Errors are bad input (unreadable files, sizes that do not match).
fn analyse(a: &PoseArgs) -> anyhow::Result<(Result<PoseEstimate, Rejection>, f64)> {
    let kind =
        estimate::parse_name(&a.method).with_context(|| format!("unknown method {}", a.method))?;
    let camera = CameraModel::read_yaml(&a.camera)?;
    let target = TargetSpec::from_file(&a.target)?;
    if !a.image.is_file() {
        bail!("image {}: no such file", a.image.display());
    }
    let mat = imgcodecs::imread(&a.image, imgcodecs::IMREAD_GRAYSCALE)
        .with_context(|| format!("image {}", a.image.display()))?;
    if mat.empty() {
        bail!(
            "image {}: OpenCV could not read it as an image",
            a.image.display()
        );
    }
    let img = GrayImage::from_mat(&mat).with_context(|| format!("image {}", a.image.display()))?;
    if (img.width(), img.height()) != (camera.width as usize, camera.height as usize) {
        bail!(
            "image {} is {} x {}, but the camera file {} is for {} x {}",
            a.image.display(),
            img.width(),
            img.height(),
            a.camera.display(),
            camera.width,
            camera.height
        );
    }
    let cfg = VisionSection {
        estimator: kind,
        tracking: false,
        ..Default::default()
    };
    let mut tracker = Tracker::new(camera, target.clone(), &cfg);
    tracker.set_field_only(a.field_only);
    // The RMS limit is set for 640 px wide frames; a photograph from a larger sensor with an
    // ordinary calibration gets it scaled with its width.
    let scale = (camera.width as f64 / 640.0).max(1.0);
    tracker.set_max_rms_px(cfg.max_reprojection_rms_px * scale);
    // A first pass sizes the buffers; the timed pass is the steady-state cost.
    let _ = tracker.process(img);
    tracker.reset();
    let t0 = Instant::now();
    let result = tracker.process(img);
    let micros = t0.elapsed().as_secs_f64() * 1e6;
    if let Some(out) = &a.draw {
        draw(
            &mat,
            &tracker,
            &target,
            result.as_ref().ok(),
            a.field_only,
            out,
        )?;
    }
    Ok((result, micros))
}

/// The `--json` line of a result: the pose, or why the frame was rejected.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum PoseJson {
    Pose {
        method: String,
        dots: u32,
        /// Rotation vector of C_H_O, radians.
        rvec: [f64; 3],
        /// Translation of C_H_O, metres.
        tvec: [f64; 3],
        reprojection_rms_px: f64,
        micros: f64,
    },
    Rejected {
        method: String,
        rejected: bool,
        /// The rejection's code (`too-few-dots`, ...).
        reason: String,
        message: String,
        micros: f64,
    },
}

fn json(method: &str, result: &Result<PoseEstimate, Rejection>, micros: f64) -> PoseJson {
    match result {
        Ok(e) => {
            let r = e.c_h_o.rotation.scaled_axis();
            let t = e.c_h_o.translation.vector;
            PoseJson::Pose {
                method: method.into(),
                dots: e.dots_used,
                rvec: [r.x, r.y, r.z],
                tvec: [t.x, t.y, t.z],
                reprojection_rms_px: e.rms_px,
                micros,
            }
        }
        Err(r) => PoseJson::Rejected {
            method: method.into(),
            rejected: true,
            reason: r.code().to_string(),
            message: r.to_string(),
            micros,
        },
    }
}

/// The image in colour with the blobs (yellow), the ordered dots (green, numbered) and the
/// target axes X (red), Y (green), Z (blue) from the pose.
fn draw(
    grey: &Mat,
    tracker: &Tracker,
    target: &TargetSpec,
    est: Option<&PoseEstimate>,
    field_only: bool,
    out: &PathBuf,
) -> anyhow::Result<()> {
    let mut img = Mat::default();
    imgproc::cvt_color(grey, &mut img, imgproc::COLOR_GRAY2BGR, 0)?;
    // Coordinates of the processed image to those of the file (field-only halves rows).
    let ys = if field_only { 2.0 } else { 1.0 };
    let pt = |p: [f64; 2]| Point::new(p[0].round() as i32, (p[1] * ys).round() as i32);
    for b in tracker.blobs() {
        let r = (b.area as f64 / std::f64::consts::PI).sqrt().max(2.0) as i32;
        imgproc::circle(
            &mut img,
            pt([b.x, b.y]),
            r + 2,
            Scalar::new(0.0, 220.0, 255.0, 0.0),
            1,
            imgproc::LINE_AA,
            0,
        )?;
    }
    if let Some(e) = est {
        let dots = tracker.dots();
        for (k, d) in dots.iter().enumerate() {
            imgproc::circle(
                &mut img,
                pt(*d),
                3,
                Scalar::new(0.0, 255.0, 0.0, 0.0),
                -1,
                imgproc::LINE_AA,
                0,
            )?;
            if k + 1 < dots.len() {
                imgproc::line(
                    &mut img,
                    pt(*d),
                    pt(dots[k + 1]),
                    Scalar::new(0.0, 160.0, 0.0, 0.0),
                    1,
                    imgproc::LINE_AA,
                    0,
                )?;
            }
            let p = pt(*d);
            imgproc::put_text(
                &mut img,
                &k.to_string(),
                Point::new(p.x + 5, p.y - 5),
                imgproc::FONT_HERSHEY_SIMPLEX,
                0.4,
                Scalar::new(255.0, 80.0, 0.0, 0.0),
                1,
                imgproc::LINE_AA,
                false,
            )?;
        }
        let cam = tracker.camera();
        let len = target.spacing_m * (target.cols.min(target.rows) as f64 - 1.0) / 2.0;
        let proj = |x: f64, y: f64, z: f64| cam.project(&(e.c_h_o * Point3::new(x, y, z)));
        if let Some(o) = proj(0.0, 0.0, 0.0) {
            for (axis, colour) in [
                ((len, 0.0, 0.0), Scalar::new(0.0, 0.0, 255.0, 0.0)),
                ((0.0, len, 0.0), Scalar::new(0.0, 255.0, 0.0, 0.0)),
                ((0.0, 0.0, -len), Scalar::new(255.0, 0.0, 0.0, 0.0)),
            ] {
                if let Some(p) = proj(axis.0, axis.1, axis.2) {
                    imgproc::line(&mut img, pt(o), pt(p), colour, 2, imgproc::LINE_AA, 0)?;
                }
            }
        }
    }
    let ok = imgcodecs::imwrite(out, &img, &Vector::new())
        .with_context(|| format!("writing {}", out.display()))?;
    if !ok {
        bail!(
            "writing {}: OpenCV refused (unknown extension?)",
            out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_vision::scene::{camera, pose, renderer};

    fn write_scene(dir: &std::path::Path, truth: Option<&nalgebra::Isometry3<f64>>) -> PoseArgs {
        let cam = camera(640);
        let target = TargetSpec::default();
        let img = match truth {
            Some(p) => renderer(cam, &target, 2.0, 0.8, 3).render_to_vec(p),
            None => vec![200u8; 640 * 480],
        };
        let m = Mat::new_rows_cols_with_data(480, 640, &img)
            .unwrap()
            .try_clone()
            .unwrap();
        assert!(imgcodecs::imwrite(dir.join("i.png"), &m, &Vector::new()).unwrap());
        cam.write_yaml(&dir.join("c.yaml")).unwrap();
        std::fs::write(
            dir.join("t.toml"),
            "rows = 5\ncols = 5\nspacing_m = 0.04\ndot_diameter_m = 0.02\npolarity = \"dark\"\n",
        )
        .unwrap();
        PoseArgs {
            image: dir.join("i.png"),
            camera: dir.join("c.yaml"),
            target: dir.join("t.toml"),
            method: "default".into(),
            json: true,
            draw: Some(dir.join("d.png")),
            field_only: false,
        }
    }

    #[test]
    fn every_method_gives_the_pose_as_json() {
        let dir = tempfile::tempdir().unwrap();
        let truth = pose(0.6, 20.0, 30.0, 10.0, [0.01, 0.0]);
        let mut a = write_scene(dir.path(), Some(&truth));
        for m in ["tsai", "heuring-murray", "ippe", "default"] {
            a.method = m.into();
            let (r, micros) = analyse(&a).unwrap();
            let PoseJson::Pose {
                method,
                dots,
                rvec: rv,
                tvec: t,
                reprojection_rms_px,
                micros,
            } = json(m, &r, micros)
            else {
                panic!("{m}: rejected");
            };
            assert_eq!((method.as_str(), dots), (m, 25));
            let tt = truth.translation.vector;
            let tr = truth.rotation.scaled_axis();
            assert!(
                (t[0] - tt.x).abs() < 5e-4 && (t[2] - tt.z).abs() < 5e-4,
                "{m}: {t:?}"
            );
            assert!(
                (rv[0] - tr.x).abs() < 2e-3 && (rv[2] - tr.z).abs() < 2e-3,
                "{m}: {rv:?}"
            );
            assert!(reprojection_rms_px < 0.2);
            assert!(micros > 0.0);
        }
        assert!(dir.path().join("d.png").is_file());
    }

    #[test]
    fn a_rejected_frame_says_why_and_bad_input_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let a = write_scene(dir.path(), None);
        let (r, micros) = analyse(&a).unwrap();
        let PoseJson::Rejected {
            rejected, reason, ..
        } = json("default", &r, micros)
        else {
            panic!("a frame without dots gave a pose");
        };
        assert!(rejected);
        assert_eq!(reason, "too-few-dots");
        let mut b = write_scene(dir.path(), None);
        b.camera = dir.path().join("missing.yaml");
        let e = analyse(&b).unwrap_err().to_string();
        assert!(e.contains("missing.yaml"), "{e}");
        let mut c = write_scene(dir.path(), None);
        std::fs::write(dir.path().join("t.toml"), "rows = 5\ncols = 5\n").unwrap();
        c.target = dir.path().join("t.toml");
        assert!(analyse(&c).is_err());
    }
}
