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

fn json<T: serde::de::DeserializeOwned>(args: &[&str]) -> T {
    let (ok, out, err) = servo(args);
    assert!(ok, "servo {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("servo {args:?}: not JSON ({e}): {out}"))
}

/// `servo design ... --json`, the fields these tests read.
#[derive(Debug, serde::Deserialize)]
struct DesignJson {
    numerator: Vec<f64>,
    denominator: Vec<f64>,
    #[serde(default)]
    closed_loop_poles: Vec<[f64; 2]>,
}

/// The step metrics of `servo simulate --json`.
#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
struct StepJson {
    overshoot_pct: f64,
    settling_time_s: f64,
    rise_time_s: f64,
    steady_state_error: f64,
}

/// The tracking metrics of `servo simulate --json`.
#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
struct TrackingJson {
    rms_error: f64,
    max_error: f64,
    steady_state_error: f64,
}

#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
struct Simulated<M> {
    metrics: M,
}

#[derive(Debug, serde::Deserialize)]
struct Step6 {
    translation: StepJson,
    rotation: StepJson,
}

#[derive(Debug, serde::Deserialize)]
struct Units6 {
    translation: String,
}

#[derive(Debug, serde::Deserialize)]
struct Simulated6 {
    metrics: Step6,
    units: Units6,
}

#[test]
fn design_pole_placement_json() {
    let v: DesignJson = json(&[
        "design",
        "pole-placement",
        "--poles",
        "0.15, 0.36+0.15i, 0.36-0.15i, 0.17+0.175i, 0.17-0.175i",
        "--json",
    ]);
    assert_eq!(v.numerator.len(), 3);
    assert_eq!(v.denominator[0], 1.0);
    let poles = &v.closed_loop_poles;
    assert_eq!(poles.len(), 5);
    let has = |re: f64, im: f64| {
        poles
            .iter()
            .any(|p| (p[0] - re).abs() < 1e-9 && (p[1] - im).abs() < 1e-9)
    };
    assert!(
        has(0.15, 0.0)
            && has(0.36, 0.15)
            && has(0.36, -0.15)
            && has(0.17, 0.175)
            && has(0.17, -0.175),
        "{v:?}"
    );
    // Another plant.
    let v: DesignJson = json(&[
        "design",
        "pole-placement",
        "--plant",
        "0.5 / z^2 - 1.5z + 0.5",
        "--poles",
        "0.2, 0.3, 0.4",
        "--json",
    ]);
    assert_eq!(v.closed_loop_poles.len(), 3);
}

#[test]
fn design_smith_json() {
    let v: DesignJson = json(&[
        "design", "smith", "--a", "7", "--b", "1", "--k", "0.08", "--json",
    ]);
    let d = 1.0 + 7.0 * 0.08;
    assert!((v.numerator[0] - 0.08 / d).abs() < 1e-12);
    let den = &v.denominator;
    let want = [1.0, (0.08 - 1.0) / d, -0.56 / d, -0.08 / d];
    for (g, w) in den.iter().zip(want) {
        assert!((g - w).abs() < 1e-12, "{den:?}");
    }
}

#[test]
fn simulate_json_shapes() {
    // Each shape reads into its struct: every metric present, and a number.
    let _: Simulated<StepJson> = json(&[
        "simulate",
        "--controller",
        "pole-placement",
        "--scenario",
        "step",
        "--model",
        "design",
        "--json",
    ]);
    let _: Simulated<TrackingJson> = json(&[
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
    let v: Simulated6 = json(&[
        "simulate",
        "--controller",
        "smith",
        "--scenario",
        "step6",
        "--model",
        "multirate",
        "--json",
    ]);
    assert!(v.metrics.translation.settling_time_s.is_finite(), "{v:?}");
    assert!(v.metrics.rotation.overshoot_pct.is_finite(), "{v:?}");
    assert_eq!(v.units.translation, "mm");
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
