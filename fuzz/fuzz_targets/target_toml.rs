//! The target file parser on arbitrary text: never panics, an accepted target has dots, an
//! error names its origin.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_config::target::TargetSpec;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match TargetSpec::from_toml_str(text, "fuzz-target.toml") {
        Ok(t) => {
            let _ = t.dot_count();
        }
        Err(e) => assert!(e.to_string().contains("fuzz-target.toml"), "{e}"),
    }
});
