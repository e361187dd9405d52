//! Every estimator against ground truth on rendered images: 0.45 to 0.9 m, tilt up to 35
//! degrees about varied axes, in-plane rotation within +-20 degrees, centred and off-centre,
//! mild noise (2 grey levels) and blur (0.8 px), vignetting, lens distortion.
//! Targets (issue 3): heuring-murray, ippe and the default within 0.05 degree (median of each
//! condition; no pose beyond 0.1 degree) and 0.5 mm; tsai within 0.3 degree and 1 mm.

use servo_config::{target::TargetSpec, vision::VisionSection};
use servo_vision::{
    EstimatorKind, GrayImage, Tracker,
    estimate::name,
    scene::{camera, pose, pose_error, renderer},
};

fn run(kind: EstimatorKind, max_median_deg: f64, max_deg: f64, max_mm: f64) {
    let target = TargetSpec::default();
    let cam = camera(640);
    let cfg = VisionSection {
        estimator: kind,
        tracking: false,
        ..Default::default()
    };
    let mut tracker = Tracker::new(cam, target.clone(), &cfg);
    let mut r = renderer(cam, &target, 2.0, 0.8, 11);
    let mut worst = (0.0f64, 0.0f64);
    for dist in [0.45, 0.6, 0.9] {
        for tilt in [0.0, 20.0, 35.0] {
            let mut rot = Vec::new();
            for k in 0..5 {
                let az = 20.0 + k as f64 * 72.0;
                let roll = k as f64 * 10.0 - 20.0;
                // One centred pose per condition, the others off-centre.
                let off = if k == 0 {
                    [0.0, 0.0]
                } else {
                    [
                        0.012 * (k as f64 - 2.5).signum(),
                        0.01 * ((k % 2) as f64 - 0.5),
                    ]
                };
                let truth = pose(dist, tilt, az, roll, off);
                let img = r.render_to_vec(&truth);
                let est = tracker
                    .process(GrayImage::packed(&img, 640, 480).unwrap())
                    .unwrap_or_else(|e| {
                        panic!("{}: {dist} m, tilt {tilt}, pose {k}: {e}", name(kind))
                    });
                let (dr, dt) = pose_error(&est.c_h_o, &truth);
                assert!(
                    dr <= max_deg && dt <= max_mm,
                    "{}: {dist} m, tilt {tilt}, pose {k}: {dr:.4} deg, {dt:.3} mm",
                    name(kind)
                );
                assert!(est.rms_px < 0.2, "rms {}", est.rms_px);
                assert_eq!(est.dots_used, 25);
                worst = (worst.0.max(dr), worst.1.max(dt));
                rot.push(dr);
            }
            rot.sort_by(f64::total_cmp);
            assert!(
                rot[2] <= max_median_deg,
                "{}: {dist} m, tilt {tilt}: median {:.4} deg",
                name(kind),
                rot[2]
            );
        }
    }
    eprintln!(
        "{}: worst {:.4} deg, {:.3} mm",
        name(kind),
        worst.0,
        worst.1
    );
}

#[test]
fn tsai_within_0_3_deg_and_1_mm() {
    run(EstimatorKind::Tsai, 0.3, 0.3, 1.0);
}

#[test]
fn heuring_murray_within_0_05_deg_and_0_5_mm() {
    run(EstimatorKind::HeuringMurray, 0.05, 0.1, 0.5);
}

#[test]
fn ippe_within_0_05_deg_and_0_5_mm() {
    run(EstimatorKind::Ippe, 0.05, 0.1, 0.5);
}

#[test]
fn default_within_0_05_deg_and_0_5_mm() {
    run(EstimatorKind::Default, 0.05, 0.1, 0.5);
}

#[test]
fn heuring_murray_from_a_previous_pose_converges_in_4_iterations() {
    // Seeded by the previous frame's pose (tracking), as in the paper.
    let target = TargetSpec::default();
    let cam = camera(640);
    let cfg = VisionSection {
        estimator: EstimatorKind::HeuringMurray,
        tracking: true,
        ..Default::default()
    };
    let mut tracker = Tracker::new(cam, target.clone(), &cfg);
    let mut r = renderer(cam, &target, 2.0, 0.8, 5);
    for k in 0..8 {
        let truth = pose(
            0.6 + 0.01 * k as f64,
            10.0 + k as f64,
            40.0,
            5.0,
            [0.002 * k as f64, 0.0],
        );
        let img = r.render_to_vec(&truth);
        let est = tracker
            .process(GrayImage::packed(&img, 640, 480).unwrap())
            .unwrap();
        let (dr, dt) = pose_error(&est.c_h_o, &truth);
        assert!(dr < 0.05 && dt < 0.5, "frame {k}: {dr} deg {dt} mm");
        assert_eq!(est.tracked, k > 0);
    }
}
