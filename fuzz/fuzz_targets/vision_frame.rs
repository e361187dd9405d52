//! A frame as the vision process receives it: a header's width, height and stride (any
//! values, as a broken or hostile camera process could send) over a payload of any bytes,
//! checked by `GrayImage::new` and then run through the tracker (extraction, grid, pose):
//! never panics, never reads outside the payload.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_config::SystemConfig;
use servo_models::CameraModel;
use servo_vision::{GrayImage, Tracker};
use std::sync::OnceLock;

fn setup() -> &'static (SystemConfig, CameraModel) {
    static S: OnceLock<(SystemConfig, CameraModel)> = OnceLock::new();
    S.get_or_init(|| {
        let cfg = SystemConfig::embedded();
        let camera = CameraModel::from_spec(&cfg.camera.intrinsics).expect("embedded intrinsics");
        (cfg, camera)
    })
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 12 {
        return;
    }
    let w = u32::from_le_bytes(data[0..4].try_into().unwrap()) as usize;
    let h = u32::from_le_bytes(data[4..8].try_into().unwrap()) as usize;
    let stride = u32::from_le_bytes(data[8..12].try_into().unwrap()) as usize;
    let payload = &data[12..];
    let Ok(img) = GrayImage::new(payload, w, h, stride) else {
        return;
    };
    assert!(img.stride() * (img.height() - 1) + img.width() <= payload.len());
    let (cfg, camera) = setup();
    let mut tracker = Tracker::new(*camera, cfg.target.clone(), &cfg.vision);
    let _ = tracker.process(img);
    // Twice: the second frame takes the tracking path when the first found the grid.
    let _ = tracker.process(img);
    let _ = img.field(1);
});
