//! The camera YAML reader (OpenCV FileStorage in memory) on arbitrary text: never panics, an
//! error names the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_models::CameraModel;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // FileStorage reads a string that starts with "%YAML" (or "<?xml", "{") as content.
    match CameraModel::from_yaml_str(text, "fuzz-camera.yaml") {
        Ok(m) => {
            let _ = format!("{m:?}");
        }
        Err(e) => assert!(e.to_string().contains("fuzz-camera.yaml"), "{e}"),
    }
});
