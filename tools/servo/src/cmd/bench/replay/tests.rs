//! Unit tests of the replay bench's parsing, counting and summary.

use super::*;

#[test]
fn sizes_parse_and_bad_ones_are_named() {
    assert_eq!(parse_frame_size("640x480"), Ok((640, 480)));
    assert_eq!(parse_frame_size("2048X2048"), Ok((2048, 2048)));
    assert!(parse_frame_size("640").unwrap_err().contains("\"640\""));
    assert!(parse_frame_size("8x8").unwrap_err().contains("16 to 16384"));
    assert!(parse_frame_size("ax480").is_err());
}

#[test]
fn the_closing_lines_give_their_counts() {
    assert_eq!(
        numbers_in("servo-camera: 2000 frames published, 3 overruns"),
        vec![2000, 3]
    );
    assert_eq!(
        numbers_in("servo-vision: 1999 frames, 1999 samples, 0 rejected, 1 stale frames skipped"),
        vec![1999, 1999, 0, 1]
    );
}

#[test]
fn intrinsics_scale_with_the_width_and_pass_validation() {
    let k = intrinsics_for((2048, 2048));
    assert_eq!((k.fx, k.cx, k.cy), (2560.0, 1023.5, 1023.5));
    let mut cfg = SystemConfig::load(None).unwrap();
    cfg.camera.intrinsics = k;
    let text = cfg.to_toml();
    SystemConfig::from_toml_str(&text, "test").unwrap();
}

#[test]
fn pose_samples_give_latency_and_rate() {
    // 11 frames 2 ms apart, one pose each; vision 100 us, capture to pose 600 us.
    let seen: Vec<PoseSampleV1> = (0..11u64)
        .map(|k| {
            let t = 1_000_000_000 + k * 2_000_000;
            PoseSampleV1 {
                frame_sequence: k,
                capture_ns: t,
                frame_publish_ns: t + 450_000,
                frame_receive_ns: t + 500_000,
                publish_ns: t + 600_000,
                ..Default::default()
            }
        })
        .collect();
    let r = summarise(&seen).unwrap();
    assert_eq!(r.poses_seen, 11);
    assert!((r.vision_p50_us - 100.0).abs() < 0.5, "{r:?}");
    assert!((r.capture_to_pose_p99_us - 600.0).abs() < 1.0, "{r:?}");
    assert!((r.transport_p50_us - 50.0).abs() < 0.5, "{r:?}");
    assert!((r.camera_p99_us - 450.0).abs() < 0.5, "{r:?}");
    assert!((r.achieved_fps - 500.0).abs() < 1e-6, "{r:?}");
    assert_eq!(summarise(&[]).unwrap().achieved_fps, 0.0);
}
