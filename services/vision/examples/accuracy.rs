//! Prints the accuracy table of docs/VISION.md: each estimator's pose error against ground
//! truth on rendered 640 x 480 images (12 poses per row: azimuth of the tilt axis every 30
//! degrees, in-plane rotation within +-20 degrees, small offsets), by noise, tilt and
//! distance: rotation error median / max, translation error max. Also the linear Tsai
//! solution, the default without the centroid-bias correction, and OpenCV's findCirclesGrid +
//! solvePnP (IPPE) on the same images.
//!
//!     cargo run --release -p servo-vision --example accuracy

use servo_config::{target::TargetSpec, vision::VisionSection};
use servo_vision::{
    EstimatorKind, GrayImage, Tracker, baseline,
    estimate::tsai::Tsai,
    scene::{camera, pose, pose_error, renderer},
};

const METHODS: [&str; 7] = [
    "tsai",
    "tsai-linear",
    "heuring-murray",
    "ippe",
    "default",
    "default-no-bias",
    "opencv",
];

fn tracker(method: &str, cam: servo_models::CameraModel, target: &TargetSpec) -> Tracker {
    let kind = match method {
        "tsai" | "tsai-linear" => EstimatorKind::Tsai,
        "heuring-murray" => EstimatorKind::HeuringMurray,
        "ippe" => EstimatorKind::Ippe,
        _ => EstimatorKind::Default,
    };
    let cfg = VisionSection {
        estimator: kind,
        tracking: false,
        correct_centroid_bias: method != "default-no-bias",
        ..Default::default()
    };
    let mut t = Tracker::new(cam, target.clone(), &cfg);
    if method == "tsai-linear" {
        t.set_estimator_boxed(Box::new(Tsai::linear()));
    }
    t
}

fn main() {
    let target = TargetSpec::default();
    let cam = camera(640);
    let mut object = Vec::new();
    for r in 0..target.rows {
        for c in 0..target.cols {
            let p = target.dot_position(r, c);
            object.push([p[0], p[1]]);
        }
    }
    // One row per condition, one column per method: rotation median / max (degrees), then
    // the largest translation error (mm); "(n rej)" counts frames without a pose.
    print!("| noise (grey) | tilt (deg) | distance (m) |");
    for m in METHODS {
        print!(" {m} |");
    }
    println!();
    println!("|---|---|---|{}", "---|".repeat(METHODS.len()));
    let mut rows: Vec<String> = Vec::new();
    for noise in [0.0, 2.0, 5.0] {
        for tilt in [0.0, 20.0, 35.0] {
            for dist in [0.45, 0.6, 0.9] {
                let mut r = renderer(cam, &target, noise, 0.8, 7);
                let scenes: Vec<_> = (0..12)
                    .map(|k| {
                        let az = k as f64 * 30.0;
                        let roll = (k as f64 * 17.0) % 40.0 - 20.0;
                        let off = [
                            0.01 * ((k % 3) as f64 - 1.0),
                            0.008 * ((k % 2) as f64 * 2.0 - 1.0),
                        ];
                        let truth = pose(dist, tilt, az, roll, off);
                        (truth, r.render_to_vec(&truth))
                    })
                    .collect();
                let mut line = format!("| {noise} | {tilt} | {dist} |");
                for m in METHODS {
                    let mut t = tracker(m, cam, &target);
                    let (mut er, mut et, mut rej) = (Vec::new(), Vec::new(), 0);
                    for (truth, img) in &scenes {
                        let g = GrayImage::packed(img, 640, 480).expect("image");
                        let est = if m == "opencv" {
                            opencv_pose(&g, &cam, &target, &object, truth)
                        } else {
                            t.process(g).ok().map(|e| e.c_h_o)
                        };
                        match est {
                            Some(p) => {
                                let (a, b) = pose_error(&p, truth);
                                er.push(a);
                                et.push(b);
                            }
                            None => rej += 1,
                        }
                    }
                    let stat = |v: &mut Vec<f64>| {
                        v.sort_by(f64::total_cmp);
                        if v.is_empty() {
                            (f64::NAN, f64::NAN)
                        } else {
                            (v[v.len() / 2], v[v.len() - 1])
                        }
                    };
                    let (rm, rx) = stat(&mut er);
                    let (_, tx) = stat(&mut et);
                    let rej = if rej > 0 {
                        format!(" ({rej} rej)")
                    } else {
                        String::new()
                    };
                    line += &format!(" {rm:.4} / {rx:.4}° · {tx:.3} mm{rej} |");
                }
                rows.push(line);
            }
        }
    }
    for line in &rows {
        println!("{line}");
    }
}

/// OpenCV's pipeline; its centres are matched to the nearest true dot (its own ordering may
/// start at another corner), so only its accuracy is measured here.
fn opencv_pose(
    g: &GrayImage<'_>,
    cam: &servo_models::CameraModel,
    target: &TargetSpec,
    object: &[[f64; 2]],
    truth: &nalgebra::Isometry3<f64>,
) -> Option<nalgebra::Isometry3<f64>> {
    let centres = baseline::find_circles_grid(g, target.rows, target.cols).ok()??;
    let proj: Vec<[f64; 2]> = object
        .iter()
        .filter_map(|o| cam.project(&(truth * nalgebra::Point3::new(o[0], o[1], 0.0))))
        .collect();
    let mut ordered = vec![[0.0; 2]; object.len()];
    for c in &centres {
        let k = (0..proj.len()).min_by(|&a, &b| {
            let da = (proj[a][0] - c[0]).powi(2) + (proj[a][1] - c[1]).powi(2);
            let db = (proj[b][0] - c[0]).powi(2) + (proj[b][1] - c[1]).powi(2);
            da.total_cmp(&db)
        })?;
        ordered[k] = *c;
    }
    baseline::solve_pnp_ippe(cam, object, &ordered).ok()?
}
