//! Vision speed (issue 3): the renderer, full-frame extraction, tracking-mode extraction, each estimator, and
//! the whole per-frame path, at 640 x 480 and 1280 x 1024, with OpenCV's findCirclesGrid +
//! solvePnP (IPPE) on the same images as the baseline.
//!
//!     cargo bench -p servo-benches --bench vision
//!
//! Targets: full-frame extraction + pose at 640 x 480 under 1 ms median and at least 10 times
//! faster than the baseline; tracking mode under 0.2 ms.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use servo_config::{target::TargetSpec, vision::VisionSection};
use servo_vision::{
    EstimatorKind, ExtractParams, Extractor, GrayImage, GridFinder, Observations, PoseEstimator,
    Tracker, baseline,
    estimate::{self, heuring_murray::HeuringMurray, refine::GaussNewton, tsai::Tsai},
    scene::{camera, pose, renderer},
};

fn bench(c: &mut Criterion) {
    let target = TargetSpec::default();
    for width in [640u32, 1280] {
        let cam = camera(width);
        let (w, h) = (cam.width as usize, cam.height as usize);
        // The target at 0.6 m (640 x 480) or 0.9 m (1280 x 1024), tilted 20 degrees, mild noise.
        let dist = if width == 640 { 0.6 } else { 0.9 };
        let truth = pose(dist, 20.0, 30.0, 10.0, [0.01, -0.005]);
        let img = renderer(cam, &target, 2.0, 0.8, 1).render_to_vec(&truth);
        let g = GrayImage::packed(&img, w, h).expect("image");
        let res = format!("{w}x{h}");
        let mut group = c.benchmark_group(format!("vision/{res}"));

        // The World-To-Screen renderer (the synthetic camera), into a reused buffer.
        let mut rend = renderer(cam, &target, 2.0, 0.8, 2);
        let mut frame = vec![0u8; w * h];
        group.bench_function("render", |b| {
            b.iter(|| black_box(rend.render(&truth, &mut frame, w, h, w).expect("render")))
        });

        // Extraction alone: threshold, components, centres, grid order.
        let mut ex = Extractor::new(ExtractParams::new(target.polarity));
        let mut grid = GridFinder::new(target.rows, target.cols);
        group.bench_function("extract_full", |b| {
            b.iter(|| {
                let blobs = ex.extract(&g).expect("blobs");
                black_box(grid.find(blobs, w, h).expect("grid").len())
            })
        });

        // The whole per-frame path, full-frame search (tracking off) and tracking mode.
        let full_cfg = VisionSection {
            tracking: false,
            ..Default::default()
        };
        let mut full = Tracker::new(cam, target.clone(), &full_cfg);
        group.bench_function("frame_full_default", |b| {
            b.iter(|| black_box(full.process(g).expect("pose").rms_px))
        });
        let mut tracked = Tracker::new(cam, target.clone(), &VisionSection::default());
        tracked.process(g).expect("pose");
        group.bench_function("frame_tracked_default", |b| {
            b.iter(|| {
                let e = tracked.process(g).expect("pose");
                debug_assert!(e.tracked);
                black_box(e.rms_px)
            })
        });
        let mut tracked_hm = Tracker::new(
            cam,
            target.clone(),
            &VisionSection {
                estimator: EstimatorKind::HeuringMurray,
                ..Default::default()
            },
        );
        tracked_hm.process(g).expect("pose");
        group.bench_function("frame_tracked_heuring_murray", |b| {
            b.iter(|| black_box(tracked_hm.process(g).expect("pose").rms_px))
        });
        // Tracking-mode extraction alone: the windows around the previous dots.
        group.bench_function("extract_tracked", |b| {
            b.iter(|| black_box(tracked.extract_tracked(g)))
        });

        // Estimators on the frame's dots (undistorted, normalised).
        let dots = tracked.dots().to_vec();
        let object: Vec<[f64; 2]> = (0..target.rows)
            .flat_map(|r| (0..target.cols).map(move |c| (r, c)))
            .map(|(r, c)| {
                let p = target.dot_position(r, c);
                [p[0], p[1]]
            })
            .collect();
        let image: Vec<[f64; 2]> = dots
            .iter()
            .map(|d| cam.pixel_to_normalized(d[0], d[1]))
            .collect();
        let obs = Observations {
            object: &object,
            image: &image,
            fx: cam.fx,
            fy: cam.fy,
        };
        let seed = GaussNewton::default().estimate(&obs, None).expect("pose");
        let mut ests: Vec<(&str, Box<dyn PoseEstimator>, bool)> = vec![
            ("estimate_tsai", Box::new(Tsai::default()), false),
            ("estimate_tsai_linear", Box::new(Tsai::linear()), false),
            (
                "estimate_heuring_murray_from_tsai",
                Box::new(HeuringMurray::new(4)),
                false,
            ),
            (
                "estimate_heuring_murray_from_previous",
                Box::new(HeuringMurray::new(4)),
                true,
            ),
            (
                "estimate_ippe",
                estimate::make(EstimatorKind::Ippe, 4),
                false,
            ),
            ("estimate_default", Box::new(GaussNewton::default()), false),
            (
                "estimate_default_from_previous",
                Box::new(GaussNewton::default()),
                true,
            ),
        ];
        for (name, e, seeded) in ests.iter_mut() {
            let s = if *seeded { Some(&seed) } else { None };
            group.bench_function(*name, |b| {
                b.iter(|| black_box(e.estimate(&obs, s).expect("pose")))
            });
        }

        // The OpenCV baseline on the same image.
        let mat = baseline::image_mat(&g).expect("mat");
        group.bench_function("opencv_find_circles_grid_solve_pnp_ippe", |b| {
            b.iter(|| {
                let centres = baseline::find_circles_grid_mat(&mat, target.rows, target.cols)
                    .expect("opencv")
                    .expect("grid");
                black_box(baseline::solve_pnp_ippe(&cam, &object, &centres).expect("opencv"))
            })
        });
        group.finish();
    }
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! { name = benches; config = config(); targets = bench }
criterion_main!(benches);
