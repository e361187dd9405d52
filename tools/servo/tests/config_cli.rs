//! `servo config default` and `servo config check` as a user runs them.

use std::process::Command;

fn servo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_servo"))
}

#[test]
fn default_prints_a_configuration_that_checks() {
    let o = servo().args(["config", "default"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("[link.profile]") && text.contains("reconstructed"));
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("servo.toml");
    std::fs::write(&p, &text).unwrap();
    let o = servo().args(["config", "check"]).arg(&p).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resolved = String::from_utf8(o.stdout).unwrap();
    assert!(resolved.contains("valid") && resolved.contains("service_prefix = \"servo\""));
}

#[test]
fn broken_files_name_their_key_and_exit_1() {
    let default =
        String::from_utf8(servo().args(["config", "default"]).output().unwrap().stdout).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for (from, to, key) in [
        (
            "priority = 80",
            "priority = 120",
            "processes.control.priority",
        ),
        ("fx = 800.0", "fx = \"wide\"", "camera.intrinsics.fx"),
        ("[safety]\n", "[safety]\nmax_speed = 3\n", "max_speed"),
        (
            "controller = \"tracking\"",
            "controller = \"pid\"",
            "control.controller",
        ),
        ("spacing_m = 0.04", "spacing_m = -0.04", "target.spacing_m"),
    ] {
        assert!(default.contains(from), "fixture {from:?}");
        let p = dir.path().join("broken.toml");
        std::fs::write(&p, default.replacen(from, to, 1)).unwrap();
        let o = servo().args(["config", "check"]).arg(&p).output().unwrap();
        assert_eq!(o.status.code(), Some(1), "{from} -> {to}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(key),
            "error for {to:?} does not name {key}: {err}"
        );
        assert!(err.contains("broken.toml"), "{err}");
    }
    let o = servo()
        .args(["config", "check", "/nonexistent.toml"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent.toml"));
}

#[test]
fn bad_command_line_values_name_the_flag() {
    let o = servo()
        .args(["demo", "--duration", "soon"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--duration"));
    let o = servo().args(["demo", "--duration", "-5"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--duration"));
}
