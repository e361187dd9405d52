//! `servo calib intrinsics --images GLOB --target TARGET.toml --out CAMERA.yaml`: the dots of
//! every image found by servo-vision's extraction and grid ordering, then OpenCV's
//! calibrateCamera (k1, k2, p1, p2, k3). Prints the reprojection RMS per image and in total;
//! images where the grid is not found are rejected by name, with the reason.
//! `--compare-opencv` runs OpenCV's own pipeline (findCirclesGrid + calibrateCamera) on the
//! same images and prints both.

use std::{path::PathBuf, process::ExitCode};

use anyhow::{Context, bail};
use clap::Args;
use opencv::{
    calib3d,
    core::{Mat, Point2f, Point3f, Size, Vector},
    imgcodecs,
    prelude::*,
};
use servo_config::target::TargetSpec;
use servo_models::CameraModel;
use servo_vision::{ExtractParams, Extractor, GrayImage, GridFinder};

#[derive(Debug, Args)]
pub struct IntrinsicsArgs {
    /// Images of the dot grid (a glob: `calib/*.png`; quote it).
    #[arg(long)]
    pub images: String,
    /// The target file (rows, cols, spacing_m, dot_diameter_m, polarity).
    #[arg(long)]
    pub target: PathBuf,
    /// Where to write the OpenCV camera YAML.
    #[arg(long)]
    pub out: PathBuf,
    /// Also calibrate with OpenCV's own dot finder (findCirclesGrid) and print both.
    #[arg(long)]
    pub compare_opencv: bool,
    /// Keep k3 at 0 (few or frontal images).
    #[arg(long)]
    pub fix_k3: bool,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One calibration's result.
#[derive(Debug, Clone)]
pub struct Calibration {
    pub camera: CameraModel,
    pub rms_px: f64,
    pub per_image: Vec<(String, f64)>,
}

pub fn run(a: IntrinsicsArgs) -> anyhow::Result<ExitCode> {
    let target = TargetSpec::from_file(&a.target)?;
    let mut paths: Vec<PathBuf> = glob::glob(&a.images)
        .with_context(|| format!("--images {}: not a valid pattern", a.images))?
        .filter_map(Result::ok)
        .collect();
    paths.sort();
    if paths.is_empty() {
        bail!("--images {}: matches no file", a.images);
    }
    let mut size: Option<(u32, u32)> = None;
    let mut views: Vec<(String, Vec<[f64; 2]>)> = Vec::new();
    let mut cv_views: Vec<(String, Vec<[f64; 2]>)> = Vec::new();
    let mut rejected: Vec<(String, String)> = Vec::new();
    let mut extractor = Extractor::new(ExtractParams::new(target.polarity));
    let mut grid = GridFinder::new(target.rows, target.cols);
    for p in &paths {
        let name = p.display().to_string();
        let mat = imgcodecs::imread(&name, imgcodecs::IMREAD_GRAYSCALE)
            .with_context(|| format!("reading {name}"))?;
        if mat.empty() {
            rejected.push((name, "OpenCV cannot read it as an image".into()));
            continue;
        }
        let img = GrayImage::from_mat(&mat).with_context(|| format!("image {name}"))?;
        let wh = (img.width() as u32, img.height() as u32);
        match size {
            None => size = Some(wh),
            Some(s) if s != wh => {
                rejected.push((
                    name,
                    format!("{} x {}, the first image is {} x {}", wh.0, wh.1, s.0, s.1),
                ));
                continue;
            }
            _ => {}
        }
        if a.compare_opencv
            && let Ok(Some(c)) =
                servo_vision::baseline::find_circles_grid_mat(&mat, target.rows, target.cols)
        {
            cv_views.push((name.clone(), c));
        }
        let blobs = match extractor.extract(&img) {
            Ok(b) => b,
            Err(n) => {
                rejected.push((name, format!("{n} dot candidates, too many to be the grid")));
                continue;
            }
        };
        match grid.find(blobs, img.width(), img.height()) {
            Ok(order) => {
                let pts = order
                    .iter()
                    .map(|&i| [blobs[i as usize].x, blobs[i as usize].y])
                    .collect();
                views.push((name, pts));
            }
            Err(r) => rejected.push((name, format!("grid not found: {r}"))),
        }
    }
    let (w, h) = size.context("no readable image")?;
    if views.len() < 3 {
        for (n, why) in &rejected {
            eprintln!("rejected {n}: {why}");
        }
        bail!(
            "{} images with the grid found; calibration needs at least 3 (better 10 to 20, tilted differently)",
            views.len()
        );
    }
    let ours = calibrate(&views, &target, w, h, a.fix_k3)?;
    let theirs = if a.compare_opencv && cv_views.len() >= 3 {
        Some(calibrate(&cv_views, &target, w, h, a.fix_k3)?)
    } else {
        None
    };
    ours.camera
        .write_yaml(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;

    if a.json {
        let cam = |c: &Calibration| {
            serde_json::json!({
                "fx": c.camera.fx, "fy": c.camera.fy, "cx": c.camera.cx, "cy": c.camera.cy,
                "distortion": c.camera.distortion, "rms_px": c.rms_px,
                "images": c.per_image.iter().map(|(n, r)| serde_json::json!({"image": n, "rms_px": r})).collect::<Vec<_>>(),
            })
        };
        let mut v = serde_json::json!({
            "width": w, "height": h,
            "ours": cam(&ours),
            "rejected": rejected.iter().map(|(n, why)| serde_json::json!({"image": n, "reason": why})).collect::<Vec<_>>(),
            "out": a.out.display().to_string(),
        });
        if let Some(t) = &theirs {
            v["opencv"] = cam(t);
            v["focal_difference_percent"] = serde_json::json!([
                100.0 * (ours.camera.fx / t.camera.fx - 1.0),
                100.0 * (ours.camera.fy / t.camera.fy - 1.0)
            ]);
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "servo calib intrinsics: {} images used, {} rejected, {w} x {h}",
            views.len(),
            rejected.len()
        );
        for (n, r) in &ours.per_image {
            println!("  {r:>8.3} px  {n}");
        }
        for (n, why) in &rejected {
            println!("  rejected     {n}: {why}");
        }
        print_camera("ours (servo-vision dots)", &ours);
        if let Some(t) = &theirs {
            print_camera("OpenCV findCirclesGrid ", t);
            println!(
                "focal lengths differ by {:+.3} % (fx), {:+.3} % (fy)",
                100.0 * (ours.camera.fx / t.camera.fx - 1.0),
                100.0 * (ours.camera.fy / t.camera.fy - 1.0)
            );
        } else if a.compare_opencv {
            println!(
                "OpenCV's findCirclesGrid found the grid in {} images: too few to compare",
                cv_views.len()
            );
        }
        println!("written: {}", a.out.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn print_camera(label: &str, c: &Calibration) {
    let d = &c.camera.distortion;
    println!(
        "{label}: fx {:.2} fy {:.2} cx {:.2} cy {:.2}  k1 {:.5} k2 {:.5} p1 {:.6} p2 {:.6} k3 {:.5}  RMS {:.3} px",
        c.camera.fx, c.camera.fy, c.camera.cx, c.camera.cy, d[0], d[1], d[2], d[3], d[4], c.rms_px
    );
}

/// calibrateCamera over `views` (pixels in the target's row-major dot order).
pub fn calibrate(
    views: &[(String, Vec<[f64; 2]>)],
    target: &TargetSpec,
    w: u32,
    h: u32,
    fix_k3: bool,
) -> anyhow::Result<Calibration> {
    let object: Vector<Point3f> = (0..target.rows)
        .flat_map(|r| (0..target.cols).map(move |c| (r, c)))
        .map(|(r, c)| {
            let p = target.dot_position(r, c);
            Point3f::new(p[0] as f32, p[1] as f32, p[2] as f32)
        })
        .collect();
    let mut objs: Vector<Vector<Point3f>> = Vector::new();
    let mut imgs: Vector<Vector<Point2f>> = Vector::new();
    for (_, pts) in views {
        objs.push(object.clone());
        imgs.push(
            pts.iter()
                .map(|p| Point2f::new(p[0] as f32, p[1] as f32))
                .collect(),
        );
    }
    let mut k = Mat::default();
    let mut d = Mat::default();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let flags = if fix_k3 { calib3d::CALIB_FIX_K3 } else { 0 };
    let criteria = opencv::core::TermCriteria::new(
        opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
        100,
        f64::EPSILON,
    )?;
    let rms = calib3d::calibrate_camera(
        &objs,
        &imgs,
        Size::new(w as i32, h as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
        flags,
        criteria,
    )
    .context("OpenCV calibrateCamera")?;
    let mut per_image = Vec::with_capacity(views.len());
    for (i, (name, pts)) in views.iter().enumerate() {
        let mut proj: Vector<Point2f> = Vector::new();
        calib3d::project_points_def(&object, &rvecs.get(i)?, &tvecs.get(i)?, &k, &d, &mut proj)?;
        let se: f64 = proj
            .iter()
            .zip(pts)
            .map(|(p, q)| (p.x as f64 - q[0]).powi(2) + (p.y as f64 - q[1]).powi(2))
            .sum();
        per_image.push((name.clone(), (se / pts.len() as f64).sqrt()));
    }
    let kv = |r: i32, c: i32| -> anyhow::Result<f64> { Ok(*k.at_2d::<f64>(r, c)?) };
    let dist = d.data_typed::<f64>()?;
    let mut dd = [0.0; 5];
    for (o, v) in dd.iter_mut().zip(dist) {
        *o = *v;
    }
    let camera = CameraModel::new(w, h, [kv(0, 0)?, kv(1, 1)?, kv(0, 2)?, kv(1, 2)?], dd)
        .context("the calibrated camera")?;
    Ok(Calibration {
        camera,
        rms_px: rms,
        per_image,
    })
}
