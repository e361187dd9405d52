//! The system configuration parser on arbitrary text: never panics; an error names its
//! origin; a configuration it accepts prints back to TOML that parses to the same thing.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_config::SystemConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match SystemConfig::from_toml_str(text, "fuzz.toml") {
        Ok(cfg) => {
            let again = SystemConfig::from_toml_str(&cfg.to_toml(), "printed")
                .expect("a configuration that was accepted prints to one that is accepted");
            assert_eq!(again.to_toml(), cfg.to_toml());
        }
        Err(e) => assert!(e.to_string().contains("fuzz.toml"), "{e}"),
    }
});
