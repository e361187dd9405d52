//! `servo calib hand-eye --robot-poses FILE --camera-poses FILE --out HAND_EYE.yaml`: the
//! camera-to-gripper transform G_H_C from pairs (gripper pose in the base frame, target pose in
//! the camera frame) with OpenCV's calibrateHandEye: Tsai and Lenz's method by default, or any
//! other OpenCV offers (`--method all` prints them all). The residual of each pair is how far
//! its estimate of the (fixed) target in the base frame, B_H_G * G_H_C * C_H_O, lies from the
//! mean of all pairs.
//!
//! Pose files: one pose a line, `tx ty tz rx ry rz` (metres; rotation as an axis-angle vector
//! in radians, OpenCV's rvec), separated by spaces or commas; `#` starts a comment.

use std::{
    path::{Path, PathBuf},
    process::ExitCode,
};

use anyhow::{Context, bail};
use clap::Args;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::{calib3d, core::Mat, core::Vector, prelude::*};

#[derive(Debug, Args)]
pub struct HandEyeArgs {
    /// Gripper poses in the robot base frame (B_H_G), one a line.
    #[arg(long)]
    pub robot_poses: PathBuf,
    /// Target poses in the camera frame (C_H_O), one a line, in the same order.
    #[arg(long)]
    pub camera_poses: PathBuf,
    /// Where to write the result (OpenCV YAML, plus the configuration line).
    #[arg(long)]
    pub out: PathBuf,
    /// tsai, park, horaud, andreff, daniilidis, or all (the others are printed, tsai written
    /// unless one is named).
    #[arg(long, default_value = "tsai")]
    pub method: String,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// First gather this many pairs from the running system (robot state and vision poses)
    /// and write them to --robot-poses and --camera-poses.
    #[arg(long, value_name = "N")]
    pub collect: Option<usize>,
    /// The system configuration (its service prefix) for --collect [default: the embedded one].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// --collect: give up after this many seconds.
    #[arg(long, default_value_t = 600.0)]
    pub timeout_s: f64,
    /// --collect: the arm must have moved this far since the last pair, mm ...
    #[arg(long, default_value_t = 20.0)]
    pub min_move_mm: f64,
    /// ... or turned this far, degrees.
    #[arg(long, default_value_t = 5.0)]
    pub min_turn_deg: f64,
}

const METHODS: [(&str, calib3d::HandEyeCalibrationMethod); 5] = [
    (
        "tsai",
        calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_TSAI,
    ),
    (
        "park",
        calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_PARK,
    ),
    (
        "horaud",
        calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_HORAUD,
    ),
    (
        "andreff",
        calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_ANDREFF,
    ),
    (
        "daniilidis",
        calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_DANIILIDIS,
    ),
];

/// One method's answer.
#[derive(Debug, Clone)]
pub struct HandEye {
    pub method: &'static str,
    pub g_h_c: Isometry3<f64>,
    /// Per pair: translation (mm) and rotation (degrees) residual.
    pub residuals: Vec<(f64, f64)>,
}

pub fn run(a: HandEyeArgs) -> anyhow::Result<ExitCode> {
    if let Some(n) = a.collect {
        let cfg = servo_config::SystemConfig::load(a.config.as_deref())
            .context("loading the configuration")?;
        let pairs = super::collect::collect(&super::collect::CollectOptions {
            pairs: n,
            prefix: cfg.system.service_prefix.clone(),
            timeout: std::time::Duration::from_secs_f64(a.timeout_s.max(0.1)),
            max_skew_ns: 20_000_000,
            still_mm: 0.2,
            min_move_mm: a.min_move_mm,
            min_turn_deg: a.min_turn_deg,
        })?;
        super::collect::write_pairs(&pairs, &a.robot_poses, &a.camera_poses)?;
    }
    let robot = read_poses(&a.robot_poses)?;
    let camera = read_poses(&a.camera_poses)?;
    if robot.len() != camera.len() {
        bail!(
            "{} has {} poses but {} has {}: they must be pairs, in the same order",
            a.robot_poses.display(),
            robot.len(),
            a.camera_poses.display(),
            camera.len()
        );
    }
    if robot.len() < 3 {
        bail!(
            "{} pairs: hand-eye calibration needs at least 3 (better 10, with rotations about different axes)",
            robot.len()
        );
    }
    let chosen: Vec<_> = match a.method.as_str() {
        "all" => METHODS.to_vec(),
        m => vec![*METHODS.iter().find(|(n, _)| *n == m).with_context(|| {
            format!("--method {m}: expected tsai, park, horaud, andreff, daniilidis or all")
        })?],
    };
    let mut results = Vec::new();
    for (name, method) in chosen {
        results.push(solve(name, method, &robot, &camera)?);
    }
    let written = results
        .iter()
        .find(|r| r.method == "tsai")
        .unwrap_or(&results[0]);
    write_yaml(&a.out, written)?;
    if a.json {
        let v: Vec<_> = results
            .iter()
            .map(|r| {
                let (t, rv) = (r.g_h_c.translation.vector, r.g_h_c.rotation.scaled_axis());
                serde_json::json!({
                    "method": r.method,
                    "translation_m": [t.x, t.y, t.z],
                    "rotation_deg": [rv.x.to_degrees(), rv.y.to_degrees(), rv.z.to_degrees()],
                    "residual_mm": r.residuals.iter().map(|x| x.0).collect::<Vec<_>>(),
                    "residual_deg": r.residuals.iter().map(|x| x.1).collect::<Vec<_>>(),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"pairs": robot.len(), "results": v, "out": a.out.display().to_string(), "written": written.method})
            )?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!("servo calib hand-eye: {} pairs", robot.len());
    for r in &results {
        println!("{}: {}", r.method, config_line(&r.g_h_c));
        for (i, (mm, deg)) in r.residuals.iter().enumerate() {
            println!("  pair {:>3}: {mm:>8.3} mm {deg:>7.3} deg", i + 1);
        }
        let rms = |f: fn(&(f64, f64)) -> f64| {
            (r.residuals.iter().map(|x| f(x).powi(2)).sum::<f64>() / r.residuals.len() as f64)
                .sqrt()
        };
        println!(
            "  rms      {:>8.3} mm {:>7.3} deg",
            rms(|x| x.0),
            rms(|x| x.1)
        );
    }
    println!("written ({}): {}", written.method, a.out.display());
    Ok(ExitCode::SUCCESS)
}

/// `[control] hand_eye = {...}` for the configuration file.
fn config_line(x: &Isometry3<f64>) -> String {
    let (t, r) = (x.translation.vector, x.rotation.scaled_axis());
    format!(
        "hand_eye = {{ translation_m = [{:.6}, {:.6}, {:.6}], rotation_deg = [{:.4}, {:.4}, {:.4}] }}",
        t.x,
        t.y,
        t.z,
        r.x.to_degrees(),
        r.y.to_degrees(),
        r.z.to_degrees()
    )
}

pub fn read_poses(path: &Path) -> anyhow::Result<Vec<Isometry3<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>().map_err(|_| {
                    anyhow::anyhow!("{}:{}: `{s}` is not a number", path.display(), i + 1)
                })
            })
            .collect::<Result<_, _>>()?;
        if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
            bail!(
                "{}:{}: expected 6 finite numbers `tx ty tz rx ry rz`, found {}",
                path.display(),
                i + 1,
                v.len()
            );
        }
        out.push(Isometry3::from_parts(
            Translation3::new(v[0], v[1], v[2]),
            UnitQuaternion::from_scaled_axis(Vector3::new(v[3], v[4], v[5])),
        ));
    }
    Ok(out)
}

fn mat3(r: &Matrix3<f64>) -> opencv::Result<Mat> {
    Mat::from_slice_2d(&[
        [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
        [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
        [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
    ])
}

fn vec3(t: &Vector3<f64>) -> opencv::Result<Mat> {
    Mat::from_slice_2d(&[[t.x], [t.y], [t.z]])
}

pub fn solve(
    name: &'static str,
    method: calib3d::HandEyeCalibrationMethod,
    robot: &[Isometry3<f64>],
    camera: &[Isometry3<f64>],
) -> anyhow::Result<HandEye> {
    let (mut rg, mut tg, mut rc, mut tc) = (
        Vector::<Mat>::new(),
        Vector::<Mat>::new(),
        Vector::<Mat>::new(),
        Vector::<Mat>::new(),
    );
    for (b_h_g, c_h_o) in robot.iter().zip(camera) {
        rg.push(mat3(b_h_g.rotation.to_rotation_matrix().matrix())?);
        tg.push(vec3(&b_h_g.translation.vector)?);
        rc.push(mat3(c_h_o.rotation.to_rotation_matrix().matrix())?);
        tc.push(vec3(&c_h_o.translation.vector)?);
    }
    let (mut r, mut t) = (Mat::default(), Mat::default());
    calib3d::calibrate_hand_eye(&rg, &tg, &rc, &tc, &mut r, &mut t, method)
        .with_context(|| format!("OpenCV calibrateHandEye ({name})"))?;
    let at = |m: &Mat, i: i32, j: i32| -> anyhow::Result<f64> { Ok(*m.at_2d::<f64>(i, j)?) };
    let mut rm = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            rm[(i, j)] = at(&r, i as i32, j as i32)?;
        }
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rm));
    let g_h_c = Isometry3::from_parts(
        Translation3::new(at(&t, 0, 0)?, at(&t, 1, 0)?, at(&t, 2, 0)?),
        rot,
    );
    Ok(HandEye {
        method: name,
        g_h_c,
        residuals: residuals(robot, camera, &g_h_c),
    })
}

/// Per pair: distance of its B_H_O from the mean, mm and degrees.
pub fn residuals(
    robot: &[Isometry3<f64>],
    camera: &[Isometry3<f64>],
    g_h_c: &Isometry3<f64>,
) -> Vec<(f64, f64)> {
    let b_h_o: Vec<Isometry3<f64>> = robot
        .iter()
        .zip(camera)
        .map(|(b, c)| b * g_h_c * c)
        .collect();
    let n = b_h_o.len() as f64;
    let t_mean = b_h_o
        .iter()
        .map(|x| x.translation.vector)
        .sum::<Vector3<f64>>()
        / n;
    let q0 = b_h_o[0].rotation;
    let mut q_sum = nalgebra::Vector4::zeros();
    for x in &b_h_o {
        let q = if x.rotation.coords.dot(&q0.coords) < 0.0 {
            -x.rotation.coords
        } else {
            x.rotation.coords
        };
        q_sum += q;
    }
    let q_mean = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q_sum));
    b_h_o
        .iter()
        .map(|x| {
            (
                (x.translation.vector - t_mean).norm() * 1000.0,
                x.rotation.angle_to(&q_mean).to_degrees(),
            )
        })
        .collect()
}

fn write_yaml(path: &Path, r: &HandEye) -> anyhow::Result<()> {
    let m = r.g_h_c.rotation.to_rotation_matrix();
    let t = r.g_h_c.translation.vector;
    let rows: Vec<String> = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| format!("{:.12e}", m[(i, j)]))
        .collect();
    let text = format!(
        "%YAML:1.0\n---\n# The camera frame in the gripper frame (G_H_C): X_gripper = R X_camera + t.\n# For the configuration: [control] {}\nmethod: {}\nrotation_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]\ntranslation: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ {:.12e}, {:.12e}, {:.12e} ]\n",
        config_line(&r.g_h_c),
        r.method,
        rows.join(", "),
        t.x,
        t.y,
        t.z
    );
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
