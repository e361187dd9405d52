//! The embedded default is valid; broken files are rejected with the key named.

use super::*;

#[test]
fn embedded_default_is_valid_and_round_trips() {
    let cfg = SystemConfig::from_toml_str(DEFAULT_TOML, "embedded").expect("valid");
    assert_eq!(cfg.target.rows, 5);
    // The reconstructed profile's line speed, and the simulated installation's (see the
    // comment in config/default.toml).
    assert_eq!(link::AlterProfile::default().baud, 19200);
    assert_eq!(cfg.link.profile.baud, 38400);
    assert!(cfg.link.profile.provenance.contains("reconstructed"));
    let again =
        SystemConfig::from_toml_str(&cfg.to_toml(), "printed").expect("printed config is valid");
    assert_eq!(cfg, again);
}

fn replace(from: &str, to: &str) -> String {
    assert!(
        DEFAULT_TOML.contains(from),
        "test fixture: {from:?} not in the default"
    );
    DEFAULT_TOML.replacen(from, to, 1)
}

fn keys_of(text: &str) -> Vec<String> {
    SystemConfig::from_toml_str(text, "test")
        .expect_err("must be rejected")
        .keys()
}

#[test]
fn unknown_key_is_named() {
    let text = replace(
        "[processes.control]\n",
        "[processes.control]\npriorty = 80\n",
    );
    let err = SystemConfig::from_toml_str(&text, "broken.toml").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("broken.toml"), "{msg}");
    assert!(msg.contains("priorty"), "{msg}");
    assert!(msg.contains("processes.control"), "{msg}");
}

#[test]
fn bad_type_is_named_with_line() {
    let text = replace("baud = 38400", "baud = \"fast\"");
    let err = SystemConfig::from_toml_str(&text, "t").unwrap_err();
    assert_eq!(err.keys(), vec!["link.profile.baud".to_string()]);
    match err {
        ConfigError::Parse { line: Some(l), .. } => {
            assert_eq!(
                text.lines().nth(l - 1).map(|s| s.trim()),
                Some("baud = \"fast\"")
            )
        }
        other => panic!("expected a parse error with a line, got {other:?}"),
    }
}

#[test]
fn out_of_range_values_are_named() {
    assert_eq!(
        keys_of(&replace("priority = 80", "priority = 120")),
        vec!["processes.control.priority"]
    );
    assert_eq!(
        keys_of(&replace("fx = 800.0", "fx = -1.0")),
        vec!["camera.intrinsics.fx"]
    );
    assert_eq!(
        keys_of(&replace("dot_diameter_m = 0.02", "dot_diameter_m = 0.05")),
        vec!["target.dot_diameter_m"]
    );
    assert_eq!(
        keys_of(&replace("max_step_mm = 2.0", "max_step_mm = 0.0")),
        vec!["safety.max_step_mm"]
    );
    assert_eq!(
        keys_of(&replace("frame_rate_hz = 100.0", "frame_rate_hz = 0.0")),
        vec!["camera.frame_rate_hz"]
    );
}

#[test]
fn bad_enum_value_is_named() {
    let err = SystemConfig::from_toml_str(
        &replace("controller = \"tracking\"", "controller = \"pid\""),
        "t",
    )
    .unwrap_err();
    assert_eq!(err.keys(), vec!["control.controller".to_string()]);
    assert!(err.to_string().contains("pid"), "{err}");
}

#[test]
fn several_invalid_values_are_all_reported() {
    let text = replace("priority = 80", "priority = 0").replacen("fy = 800.0", "fy = 0.0", 1);
    let keys = keys_of(&text);
    assert!(
        keys.contains(&"processes.control.priority".to_string()),
        "{keys:?}"
    );
    assert!(
        keys.contains(&"camera.intrinsics.fy".to_string()),
        "{keys:?}"
    );
}

#[test]
fn target_file_parses_and_rejects() {
    let t = target::TargetSpec::from_toml_str(
        "rows = 6\ncols = 6\nspacing_m = 0.03\ndot_diameter_m = 0.015\npolarity = \"light\"\n",
        "t.toml",
    )
    .unwrap();
    assert_eq!(t.dot_count(), 36);
    assert_eq!(t.dot_position(0, 0), [-0.075, -0.075, 0.0]);
    let err = target::TargetSpec::from_toml_str(
        "rows = 1\ncols = 5\nspacing_m = 0.04\ndot_diameter_m = 0.02\npolarity = \"dark\"\n",
        "t.toml",
    )
    .unwrap_err();
    assert_eq!(err.keys(), vec!["rows".to_string()]);
    let err = target::TargetSpec::from_toml_str(
        "rows = 5\ncols = 5\nspacing_m = 0.04\ndot_diameter_m = 0.02\npolarity = \"grey\"\n",
        "t.toml",
    )
    .unwrap_err();
    assert_eq!(err.keys(), vec!["polarity".to_string()]);
}

#[test]
fn missing_file_is_an_io_error_naming_the_path() {
    let err = SystemConfig::from_file(std::path::Path::new("/nonexistent/servo.toml")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/servo.toml"));
}

#[test]
fn the_real_arm_template_is_valid_and_says_what_a_real_arm_needs() {
    let cfg = SystemConfig::from_toml_str(REAL_TOML, "real template").expect("valid");
    assert!(cfg.real_port());
    assert_eq!(cfg.link.profile.baud, 19200);
    assert_eq!(cfg.processes.control.on_refused, processes::OnRefused::Stop);
    assert_eq!(cfg.control.arming, control::Arming::Operator);
    assert_eq!(cfg.link.profile.start, link::AlterStart::TerminalCommand);
    assert!(cfg.scenario.desired_steps.is_empty());
    assert_eq!(cfg.camera.source, camera::SourceKind::V4l2);
    assert_eq!(cfg.camera.v4l2.exposure_us, Some(1000));
}

#[test]
fn a_real_port_with_a_scripted_desired_step_is_refused_unless_allowed() {
    let text = replace("port = \"sim\"", "port = \"/dev/ttyUSB0\"");
    assert_eq!(keys_of(&text), ["scenario.desired_steps"]);
    let allowed = text.replacen(
        "[control]\n",
        "[control]\nallow_scripted_desired = true\n",
        1,
    );
    SystemConfig::from_toml_str(&allowed, "test").expect("allowed on purpose");
}

#[test]
fn safety_totals_beyond_the_profiles_are_refused() {
    let text = replace(
        "max_total_mm = 200.0\nmax_total_deg = 30.0\nworkspace",
        "max_total_mm = 250.0\nmax_total_deg = 30.0\nworkspace",
    );
    assert_eq!(keys_of(&text), ["safety.max_total_mm"]);
}

#[test]
fn a_renamed_key_still_works_and_both_names_are_refused() {
    let old = replace("telemetry_csv = true", "telemetry = false");
    let cfg = SystemConfig::from_toml_str(&old, "old.toml").expect("the old name works");
    assert!(!cfg.logging.telemetry_csv);
    let both = replace(
        "telemetry_csv = true",
        "telemetry_csv = true\ntelemetry = false",
    );
    assert_eq!(keys_of(&both), ["logging.telemetry"]);
}

#[test]
fn the_live_page_and_the_recording_are_checked_key_by_key() {
    let cfg = SystemConfig::embedded();
    assert_eq!(cfg.view.addr, "127.0.0.1:8080");
    assert!(cfg.view.token.is_empty(), "generated per run by default");
    assert_eq!(cfg.record.image_rate_hz, 20.0);
    assert_eq!(
        keys_of(&replace(
            "addr = \"127.0.0.1:8080\"",
            "addr = \"localhost:80\""
        )),
        vec!["view.addr"]
    );
    assert_eq!(
        keys_of(&replace("token = \"\"", "token = \"short\"")),
        vec!["view.token"]
    );
    assert_eq!(
        keys_of(&replace("image_rate_hz = 20.0", "image_rate_hz = 0.0")),
        vec!["record.image_rate_hz"]
    );
    assert_eq!(
        keys_of(&replace("jpeg_quality = 80", "jpeg_quality = 101")),
        vec!["record.jpeg_quality"]
    );
}
