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

/// The default with `link.robot = "kuka-rsi"`; `extra` goes into `[link]`, or at the end when
/// it is a table of its own.
fn rsi(extra: &str) -> String {
    let (inline, table) = if extra.starts_with('[') {
        ("", extra)
    } else {
        (extra, "")
    };
    let mut t = replace(
        "[link]\nport = \"sim\"\n",
        &format!("[link]\nport = \"sim\"\nrobot = \"kuka-rsi\"\n{inline}"),
    );
    t.push('\n');
    t.push_str(table);
    t
}

#[test]
fn the_robot_defaults_to_the_valii_and_kuka_rsi_takes_its_cycle_as_the_tick() {
    let cfg = SystemConfig::embedded();
    assert_eq!(cfg.link.robot, link::Robot::Valii);
    assert_eq!(cfg.tick_ms(), cfg.link.profile.tick_ms);
    assert_eq!(cfg.tick_safety(), cfg.safety);
    let cfg = SystemConfig::from_toml_str(&rsi(""), "t").expect("valid");
    assert_eq!(cfg.link.robot, link::Robot::KukaRsi);
    assert_eq!(cfg.tick_ms(), 4.0);
    assert_eq!(cfg.link.rsi.ipoc_step(), 4);
    // 2 mm per 28 ms is 71 mm/s: 0.286 mm per 4 ms, not 2 mm (500 mm/s).
    let s = cfg.tick_safety();
    assert!((s.max_step_mm - 2.0 * 4.0 / 28.0).abs() < 1e-12);
    assert!((s.max_step_deg - 0.5 * 4.0 / 28.0).abs() < 1e-12);
    assert!((s.max_step_mm / 4e-3 - cfg.safety.max_step_mm / 28e-3).abs() < 1e-9);
    // The same acceleration: the change of the step scales with the tick squared.
    let r2 = (4.0f64 / 28.0).powi(2);
    assert!((s.max_step_change_mm - cfg.safety.max_step_change_mm * r2).abs() < 1e-12);
    assert_eq!(s.max_total_mm, cfg.safety.max_total_mm);
    let t = cfg.to_toml();
    assert_eq!(SystemConfig::from_toml_str(&t, "printed").unwrap(), cfg);
}

#[test]
fn every_rsi_key_is_validated_and_named() {
    for (extra, key) in [
        ("robot2 = 1\n", "link.robot2"),
        ("[link.rsi]\nlisten = \"localhost\"\n", "link.rsi.listen"),
        ("[link.rsi]\ncycle_ms = 8\n", "link.rsi.cycle_ms"),
        ("[link.rsi]\nsen_type = \"Im Free\"\n", "link.rsi.sen_type"),
        ("[link.rsi]\nsen_type = \"\"\n", "link.rsi.sen_type"),
        ("[link.rsi]\ntimeout = 0\n", "link.rsi.timeout"),
        ("[link.rsi]\nipoc_step = 2000000\n", "link.rsi.ipoc_step"),
        ("[link.rsi]\nmax_mm_per_s = 0.0\n", "link.rsi.max_mm_per_s"),
        (
            "[link.rsi]\nmax_deg_per_s = -1.0\n",
            "link.rsi.max_deg_per_s",
        ),
        // The safety layer's 71 mm/s must be within the controller's rate limit.
        ("[link.rsi]\nmax_mm_per_s = 50.0\n", "safety.max_step_mm"),
        ("[link.rsi]\nmax_deg_per_s = 10.0\n", "safety.max_step_deg"),
    ] {
        let keys = if key == "link.robot2" {
            let e = SystemConfig::from_toml_str(&rsi(extra), "t").unwrap_err();
            assert!(e.to_string().contains("robot2"), "{e}");
            continue;
        } else {
            keys_of(&rsi(extra))
        };
        assert_eq!(keys, vec![key.to_string()], "{extra}");
    }
    // The paper's designs are per 28 ms sample: refused on RSI.
    let text = rsi("").replacen(
        "controller = \"tracking\"",
        "controller = \"pole-placement\"",
        1,
    );
    assert_eq!(keys_of(&text), vec!["control.controller".to_string()]);
    let e = SystemConfig::from_toml_str(&rsi("[link.rsi]\nframe = \"world\"\n"), "t").unwrap_err();
    assert_eq!(e.keys(), vec!["link.rsi.frame".to_string()]);
    let e = SystemConfig::from_toml_str(&replace("[link]\n", "[link]\nrobot = \"abb\"\n"), "t")
        .unwrap_err();
    assert_eq!(e.keys(), vec!["link.robot".to_string()]);
    let cfg = SystemConfig::from_toml_str(
        &rsi("[link.rsi]\ncycle_ms = 12\nframe = \"tool\"\nlisten = \"0.0.0.0:49152\"\n"),
        "t",
    )
    .expect("valid");
    assert_eq!(cfg.tick_ms(), 12.0);
    assert_eq!(cfg.link.rsi.frame, link::RsiFrame::Tool);
}

/// The default with `link.robot = "abb-egm"` and `table` at the end.
fn egm(table: &str) -> String {
    let mut t = replace(
        "[link]\nport = \"sim\"\n",
        "[link]\nport = \"sim\"\nrobot = \"abb-egm\"\n",
    );
    t.push('\n');
    t.push_str(table);
    t
}

#[test]
fn abb_egm_takes_its_cycle_as_the_tick_and_every_egm_key_is_validated() {
    let cfg = SystemConfig::from_toml_str(&egm(""), "t").expect("valid");
    assert_eq!(cfg.link.robot, link::Robot::AbbEgm);
    assert_eq!(cfg.link.robot.name(), "abb-egm");
    assert_eq!(cfg.tick_ms(), 4.0);
    assert_eq!(cfg.link.egm.comm_timeout_s, 1.0);
    let s = cfg.tick_safety();
    assert!((s.max_step_mm - 2.0 * 4.0 / 28.0).abs() < 1e-12);
    for (table, key) in [
        ("[link.egm]\nlisten = \"localhost\"\n", "link.egm.listen"),
        ("[link.egm]\ncycle_ms = 6\n", "link.egm.cycle_ms"),
        ("[link.egm]\ncycle_ms = 52\n", "link.egm.cycle_ms"),
        (
            "[link.egm]\ncomm_timeout_s = 0.0\n",
            "link.egm.comm_timeout_s",
        ),
        ("[link.egm]\nlp_filter_hz = -1.0\n", "link.egm.lp_filter_hz"),
        (
            "[link.egm]\nconvergence_mm = 0.0\n",
            "link.egm.convergence_mm",
        ),
        (
            "[link.egm]\nconvergence_deg = -0.1\n",
            "link.egm.convergence_deg",
        ),
        (
            "[link.egm]\nmax_deg_per_s = 0.0\n",
            "link.egm.max_deg_per_s",
        ),
        // The safety layer's 71 mm/s must be within the controller's speed limit.
        ("[link.egm]\nmax_mm_per_s = 50.0\n", "safety.max_step_mm"),
        // Path correction runs at 48 ms.
        (
            "[link.egm]\nmode = \"path-correction\"\n",
            "link.egm.cycle_ms",
        ),
        (
            "[link.egm]\nmode = \"path-correction\"\ncycle_ms = 48\npath_move_mm = [0.0, 1e9, 0.0]\n",
            "link.egm.path_move_mm",
        ),
        (
            "[link.egm]\npath_duration_s = -1.0\n",
            "link.egm.path_duration_s",
        ),
    ] {
        assert_eq!(keys_of(&egm(table)), vec![key.to_string()], "{table}");
    }
    let text = egm("").replacen(
        "controller = \"tracking\"",
        "controller = \"pole-placement\"",
        1,
    );
    assert_eq!(keys_of(&text), vec!["control.controller".to_string()]);
    let e = SystemConfig::from_toml_str(&egm("[link.egm]\nframe = \"wobj\"\n"), "t").unwrap_err();
    assert_eq!(e.keys(), vec!["link.egm.frame".to_string()]);
    let cfg = SystemConfig::from_toml_str(
        &egm("[link.egm]\ncycle_ms = 8\nframe = \"tool\"\ncomm_timeout_s = 0.5\n"),
        "t",
    )
    .expect("valid");
    assert_eq!(cfg.tick_ms(), 8.0);
    assert_eq!(cfg.link.egm.frame, link::EgmFrame::Tool);
    let t = cfg.to_toml();
    assert_eq!(SystemConfig::from_toml_str(&t, "printed").unwrap(), cfg);
    let cfg = SystemConfig::from_toml_str(
        &egm("[link.egm]\nmode = \"path-correction\"\ncycle_ms = 48\npath_move_mm = [0.0, 40.0, 0.0]\npath_duration_s = 10.0\n"),
        "t",
    )
    .expect("valid");
    assert_eq!(cfg.tick_ms(), 48.0);
    assert_eq!(cfg.link.egm.mode, link::EgmMode::PathCorrection);
    // The per-tick limits follow the tick: the same speed, 48 ms of it.
    assert!((cfg.tick_safety().max_step_mm - 2.0 * 48.0 / 28.0).abs() < 1e-12);
}

#[test]
fn the_port_is_the_simulator_a_serial_device_or_udp_and_must_fit_the_robot() {
    use link::{LinkSection, Port};
    // The link section alone, read and checked.
    let port = |text: &str| -> Result<Port, String> {
        let l: LinkSection = toml::from_str(text).map_err(|e| e.to_string())?;
        let mut issues = Vec::new();
        l.validate("link", &mut issues);
        match issues.first() {
            Some(i) => Err(format!("{}: {}", i.key, i.message)),
            None => Ok(l.port),
        }
    };
    assert_eq!(port("port = \"sim\""), Ok(Port::Simulator));
    assert_eq!(
        port("port = \"/dev/ttyUSB0\""),
        Ok(Port::Serial("/dev/ttyUSB0".into()))
    );
    assert_eq!(port("port = \"udp\"\nrobot = \"kuka-rsi\""), Ok(Port::Udp));
    // It writes back as it was read.
    let l: LinkSection = toml::from_str("port = \"/dev/ttyS1\"").expect("valid");
    let text = toml::to_string(&l).expect("serialises");
    assert!(text.contains("port = \"/dev/ttyS1\""), "{text}");
    for (text, expected) in [
        ("port = \"\"", "got an empty string"),
        (
            "port = \"/dev/ttyS0\"\nrobot = \"abb-egm\"",
            "link.port: ABB EGM is reached over UDP (link.egm.listen)",
        ),
        (
            "port = \"udp\"",
            "link.port: the VAL II is reached over a serial line",
        ),
    ] {
        let e = port(text).expect_err(text);
        assert!(e.contains(expected), "{text}: {e}");
    }
}
