//! `servo design` and `servo simulate` print the JSON shapes of the control issue, and refuse bad
//! input with a message naming it.

use std::process::Command;

fn servo(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(args)
        .output()
        .expect("run servo");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(args: &[&str]) -> serde_json::Value {
    let (ok, out, err) = servo(args);
    assert!(ok, "servo {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("servo {args:?}: not JSON ({e}): {out}"))
}

#[test]
fn design_pole_placement_json() {
    let v = json(&[
        "design",
        "pole-placement",
        "--poles",
        "0.15, 0.36+0.15i, 0.36-0.15i, 0.17+0.175i, 0.17-0.175i",
        "--json",
    ]);
    assert_eq!(v["numerator"].as_array().unwrap().len(), 3);
    assert_eq!(v["denominator"][0], 1.0);
    let poles = v["closed_loop_poles"].as_array().unwrap();
    assert_eq!(poles.len(), 5);
    let has = |re: f64, im: f64| {
        poles.iter().any(|p| {
            (p[0].as_f64().unwrap() - re).abs() < 1e-9 && (p[1].as_f64().unwrap() - im).abs() < 1e-9
        })
    };
    assert!(
        has(0.15, 0.0)
            && has(0.36, 0.15)
            && has(0.36, -0.15)
            && has(0.17, 0.175)
            && has(0.17, -0.175),
        "{v}"
    );
    // Another plant.
    let v = json(&[
        "design",
        "pole-placement",
        "--plant",
        "0.5 / z^2 - 1.5z + 0.5",
        "--poles",
        "0.2, 0.3, 0.4",
        "--json",
    ]);
    assert_eq!(v["closed_loop_poles"].as_array().unwrap().len(), 3);
}

#[test]
fn design_smith_json() {
    let v = json(&[
        "design", "smith", "--a", "7", "--b", "1", "--k", "0.08", "--json",
    ]);
    let d = 1.0 + 7.0 * 0.08;
    let num = v["numerator"].as_array().unwrap();
    assert!((num[0].as_f64().unwrap() - 0.08 / d).abs() < 1e-12);
    let den: Vec<f64> = v["denominator"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let want = [1.0, (0.08 - 1.0) / d, -0.56 / d, -0.08 / d];
    for (g, w) in den.iter().zip(want) {
        assert!((g - w).abs() < 1e-12, "{den:?}");
    }
}

#[test]
fn simulate_json_shapes() {
    let v = json(&[
        "simulate",
        "--controller",
        "pole-placement",
        "--scenario",
        "step",
        "--model",
        "design",
        "--json",
    ]);
    for k in [
        "overshoot_pct",
        "settling_time_s",
        "rise_time_s",
        "steady_state_error",
    ] {
        assert!(v["metrics"][k].is_number(), "{k}: {v}");
    }
    let v = json(&[
        "simulate",
        "--controller",
        "tracking",
        "--scenario",
        "sine",
        "--model",
        "multirate",
        "--vision-ticks",
        "4",
        "--json",
    ]);
    for k in ["rms_error", "max_error", "steady_state_error"] {
        assert!(v["metrics"][k].is_number(), "{k}: {v}");
    }
    let v = json(&[
        "simulate",
        "--controller",
        "smith",
        "--scenario",
        "step6",
        "--model",
        "multirate",
        "--json",
    ]);
    assert!(
        v["metrics"]["translation"]["settling_time_s"].is_number(),
        "{v}"
    );
    assert!(v["metrics"]["rotation"]["overshoot_pct"].is_number(), "{v}");
    assert_eq!(v["units"]["translation"], "mm");
}

#[test]
fn simulate_writes_csv_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("run.csv");
    let png = dir.path().join("run.png");
    let svg = dir.path().join("run.svg");
    let (ok, _, err) = servo(&[
        "simulate",
        "--compare",
        "--scenario",
        "step6",
        "--model",
        "multirate",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.lines().next().unwrap().starts_with("t_s,"));
    assert!(text.lines().count() > 300);
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    let (ok, _, err) = servo(&[
        "simulate",
        "--scenario",
        "ramp",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
}

#[test]
fn bad_input_is_named() {
    for (args, needle) in [
        (
            vec!["design", "pole-placement", "--poles", "0.1, x"],
            "pole 1",
        ),
        (
            vec!["design", "pole-placement", "--poles", "0.1, 0.2"],
            "needs at least 5",
        ),
        (
            vec!["design", "pole-placement", "--plant", "7q / z"],
            "plant",
        ),
        (vec!["simulate", "--scenario", "zigzag"], "--scenario"),
        (vec!["simulate", "--controller", "pid"], "--controller"),
        (
            vec!["simulate", "--model", "design", "--scenario", "step6"],
            "multi-rate",
        ),
        (vec!["simulate", "--plot", "out.gif"], ".png or .svg"),
    ] {
        let (ok, _, err) = servo(&args);
        assert!(!ok, "servo {args:?} should fail");
        assert!(
            err.contains(needle),
            "servo {args:?}: {err:?} does not say {needle:?}"
        );
    }
}
