//! Tracking mode (windows around the previous dots, full-frame fallback) and field-only mode
//! on rendered sequences.

use servo_config::{target::TargetSpec, vision::VisionSection};
use servo_vision::{
    GrayImage, Rejection, Tracker,
    scene::{camera, pose, pose_error, renderer},
};

#[test]
fn tracks_a_moving_target_and_falls_back_when_it_jumps() {
    let target = TargetSpec::default();
    let cam = camera(640);
    let mut tracker = Tracker::new(cam, target.clone(), &VisionSection::default());
    let mut r = renderer(cam, &target, 2.0, 0.8, 21);
    for k in 0..30 {
        let s = k as f64;
        // About 3 px and 0.5 degree per frame.
        let truth = pose(
            0.6 + 0.002 * s,
            10.0 + 0.5 * s,
            30.0,
            -5.0 + 0.3 * s,
            [0.002 * s, -0.001 * s],
        );
        let img = r.render_to_vec(&truth);
        let est = tracker
            .process(GrayImage::packed(&img, 640, 480).unwrap())
            .unwrap();
        assert_eq!(est.tracked, k > 0, "frame {k}");
        let (dr, dt) = pose_error(&est.c_h_o, &truth);
        assert!(dr < 0.05 && dt < 0.5, "frame {k}: {dr} deg, {dt} mm");
    }
    let st = tracker.stats();
    assert_eq!(
        (
            st.frames,
            st.tracked_frames,
            st.full_frame_searches,
            st.fallbacks
        ),
        (30, 29, 1, 0)
    );
    // A jump of a whole spacing: a dot is lost, the full frame is searched, the pose is right.
    let truth = pose(0.6, 20.0, 30.0, 0.0, [0.06, 0.03]);
    let img = r.render_to_vec(&truth);
    let est = tracker
        .process(GrayImage::packed(&img, 640, 480).unwrap())
        .unwrap();
    assert!(!est.tracked);
    assert!(pose_error(&est.c_h_o, &truth).0 < 0.05);
    assert_eq!(tracker.stats().fallbacks, 1);
    // The target leaves: a rejection, and the track is forgotten.
    let blank = vec![220u8; 640 * 480];
    let e = tracker
        .process(GrayImage::packed(&blank, 640, 480).unwrap())
        .unwrap_err();
    assert!(matches!(e, Rejection::TooFewDots { .. }), "{e}");
    let est = tracker
        .process(GrayImage::packed(&img, 640, 480).unwrap())
        .unwrap();
    assert!(!est.tracked);
}

#[test]
fn tracking_rejects_nothing_it_would_not_find_in_full() {
    // A target drifting out of the image: tracking must not keep a pose once dots are cut.
    let target = TargetSpec::default();
    let cam = camera(640);
    let mut tracker = Tracker::new(cam, target.clone(), &VisionSection::default());
    let mut r = renderer(cam, &target, 2.0, 0.8, 22);
    let mut rejected = false;
    for k in 0..40 {
        let truth = pose(0.6, 0.0, 0.0, 0.0, [0.005 * k as f64, 0.0]);
        let img = r.render_to_vec(&truth);
        match tracker.process(GrayImage::packed(&img, 640, 480).unwrap()) {
            Ok(est) => {
                assert!(!rejected, "frame {k}: a pose after the target left");
                assert!(pose_error(&est.c_h_o, &truth).0 < 0.05, "frame {k}");
                let rightmost = tracker.dots().iter().map(|d| d[0]).fold(0.0, f64::max);
                assert!(
                    rightmost < 640.0 - 8.0,
                    "frame {k}: a dot at {rightmost} is cut"
                );
            }
            Err(_) => rejected = true,
        }
    }
    assert!(rejected);
}

#[test]
fn field_only_mode_uses_every_other_line() {
    let target = TargetSpec::default();
    let cam = camera(640);
    let mut tracker = Tracker::new(cam, target.clone(), &VisionSection::default());
    tracker.set_field_only(true);
    assert_eq!(tracker.camera().height, 240);
    let mut r = renderer(cam, &target, 2.0, 0.8, 23);
    let mut frame = vec![0u8; 640 * 480];
    for k in 0..6 {
        let truth = pose(0.55, 15.0, 60.0 * k as f64, 10.0, [0.0, 0.005]);
        // The odd field sees the target 8 mm further on (motion between fields): it must not
        // matter, only the even field is used.
        let odd = pose(0.55, 15.0, 60.0 * k as f64, 10.0, [0.008, 0.005]);
        r.render_interlaced(&truth, &odd, &mut frame, 640, 480, 640)
            .unwrap();
        let est = tracker
            .process(GrayImage::packed(&frame, 640, 480).unwrap())
            .unwrap();
        let (dr, dt) = pose_error(&est.c_h_o, &truth);
        assert!(dr < 0.1 && dt < 0.5, "frame {k}: {dr} deg, {dt} mm");
    }
    // The wrong frame size is refused, naming both sizes.
    let small = vec![0u8; 320 * 240];
    let e = tracker
        .process(GrayImage::packed(&small, 320, 240).unwrap())
        .unwrap_err();
    assert!(e.to_string().contains("640 x 480"), "{e}");
}

#[test]
fn windows_follow_a_target_moving_faster_than_their_margin() {
    // About 20 px per frame, more than a window allows around the last position (about
    // 13 px here); the constant-velocity prediction keeps tracking it.
    let target = TargetSpec::default();
    let cam = camera(640);
    let mut tracker = Tracker::new(cam, target.clone(), &VisionSection::default());
    let mut r = renderer(cam, &target, 2.0, 0.8, 24);
    for k in 0..10 {
        let truth = pose(0.6, 15.0, 30.0, 0.0, [-0.08 + 0.015 * k as f64, 0.0]);
        let img = r.render_to_vec(&truth);
        let est = tracker
            .process(GrayImage::packed(&img, 640, 480).unwrap())
            .unwrap();
        assert!(pose_error(&est.c_h_o, &truth).0 < 0.05, "frame {k}");
        // Frame 1 has no velocity yet and falls back to the full frame.
        if k >= 2 {
            assert!(est.tracked, "frame {k}");
        }
    }
}
