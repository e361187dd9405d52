//! `servo simulate`: one controller (or all four with `--compare`) on a scenario and a model;
//! the metrics of the issue as text or JSON, the time series as CSV, plots as PNG or SVG.
//!
//! JSON: `{"metrics": {...}, "controller", "scenario", "model", "vision_ticks", "units"}`; the
//! metrics are `overshoot_pct, settling_time_s, rise_time_s, steady_state_error` for a step,
//! `rms_error, max_error, steady_state_error` for ramp and sine (after a 4 s transient), and for
//! step6 / moving6 one such object under "translation" (mm) and one under "rotation" (degrees).
//! With `--compare`, `{"runs": [one object per controller]}`. Non-finite values print as null.

/// `println!` that ends quietly when stdout is closed (`servo ... | head`), instead of panicking.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if writeln!(std::io::stdout().lock(), $($arg)*).is_err() {
            return Ok(ExitCode::SUCCESS);
        }
    }};
}

use std::{path::PathBuf, process::ExitCode};

use anyhow::{Context, bail};
use clap::Args;
use plotters::prelude::*;
use servo_config::{SystemConfig, control::ControllerKind};
use servo_control::sim::{
    Scenario, StepMetrics, TrackingMetrics,
    run::{Metrics, ModelKind, RunOutput, RunSpec, run as run_spec},
};

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// p, pole-placement, smith or tracking (ours).
    #[arg(long, default_value = "pole-placement")]
    controller: String,
    /// Run all four controllers (JSON "runs", one plot with all).
    #[arg(long)]
    compare: bool,
    /// Gain of the proportional controller, per vision period; default the configuration's.
    #[arg(long)]
    gain: Option<f64>,
    /// Smith predictor parameters; default a = N - 1, b = 1 and the configuration's k.
    #[arg(long)]
    smith_a: Option<f64>,
    #[arg(long)]
    smith_b: Option<f64>,
    #[arg(long)]
    smith_k: Option<f64>,
    /// step, ramp, sine, step6 or moving6.
    #[arg(long, default_value = "step")]
    scenario: String,
    /// design (single-rate, section 4.2) or multirate (six coordinates at the 28 ms tick).
    #[arg(long, default_value = "design")]
    model: String,
    /// Vision period in 28 ms ticks (8 in the paper).
    #[arg(long, default_value_t = 8)]
    vision_ticks: u32,
    /// Multi-rate model: no pose noise.
    #[arg(long)]
    no_noise: bool,
    /// Multi-rate model: exact intrinsics and hand-eye transform.
    #[arg(long)]
    no_model_errors: bool,
    /// Pose noise, standard deviation per camera axis in mm ("0.1,0.1,0.3").
    #[arg(long, value_delimiter = ',', num_args = 3)]
    noise_mm: Option<Vec<f64>>,
    /// Pose noise, standard deviation of the rotation per axis in degrees (0.05).
    #[arg(long)]
    noise_deg: Option<f64>,
    /// Seed of the pose noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
    /// Write the time series as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Plot to a .png or .svg file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Configuration file (control section); the embedded one if absent.
    #[arg(long)]
    config: Option<PathBuf>,
}

fn controller(name: &str) -> anyhow::Result<ControllerKind> {
    Ok(match name {
        "p" | "P" | "proportional" => ControllerKind::P,
        "pole-placement" | "pp" => ControllerKind::PolePlacement,
        "smith" => ControllerKind::Smith,
        "tracking" | "ours" => ControllerKind::Tracking,
        other => {
            bail!("--controller: expected p, pole-placement, smith or tracking, got {other:?}")
        }
    })
}

fn name(c: ControllerKind) -> &'static str {
    match c {
        ControllerKind::P => "p",
        ControllerKind::PolePlacement => "pole-placement",
        ControllerKind::Smith => "smith",
        ControllerKind::Tracking => "tracking",
    }
}

pub fn run(a: SimulateArgs) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::parse(&a.scenario).with_context(|| {
        format!(
            "--scenario: expected step, ramp, sine, step6 or moving6, got {:?}",
            a.scenario
        )
    })?;
    let model = match a.model.as_str() {
        "design" => ModelKind::Design,
        "multirate" | "multi-rate" => ModelKind::MultiRate,
        other => bail!("--model: expected design or multirate, got {other:?}"),
    };
    if a.vision_ticks == 0 || a.vision_ticks > 1000 {
        bail!("--vision-ticks: expected 1 to 1000, got {}", a.vision_ticks);
    }
    for (what, v) in [
        ("--gain", a.gain),
        ("--smith-a", a.smith_a),
        ("--smith-b", a.smith_b),
        ("--smith-k", a.smith_k),
        ("--noise-deg", a.noise_deg),
    ] {
        if let Some(v) = v
            && !v.is_finite()
        {
            bail!("{what}: expected a finite number, got {v}");
        }
    }
    if let Some(n) = &a.noise_mm
        && n.iter().any(|v| !(v.is_finite() && *v >= 0.0))
    {
        bail!("--noise-mm: expected three standard deviations >= 0, got {n:?}");
    }
    let cfg = SystemConfig::load(a.config.as_deref())?;
    let kinds = if a.compare {
        vec![
            ControllerKind::P,
            ControllerKind::PolePlacement,
            ControllerKind::Smith,
            ControllerKind::Tracking,
        ]
    } else {
        vec![controller(&a.controller)?]
    };
    let mut runs = Vec::new();
    for &k in &kinds {
        let mut spec = RunSpec::new(k, scenario, model, a.vision_ticks);
        spec.config = cfg.control.clone();
        spec.gain = a.gain;
        spec.smith_a = a.smith_a;
        spec.smith_b = a.smith_b;
        spec.smith_k = a.smith_k;
        spec.noise = !a.no_noise;
        spec.model_errors = !a.no_model_errors;
        spec.pose_noise_m = a
            .noise_mm
            .as_ref()
            .map(|n| [n[0] * 1e-3, n[1] * 1e-3, n[2] * 1e-3]);
        spec.pose_noise_deg = a.noise_deg;
        spec.seed = a.seed;
        let out = run_spec(&spec)
            .with_context(|| format!("simulating {} on {}", name(k), scenario.name()))?;
        runs.push((k, out));
    }
    let docs: Vec<serde_json::Value> = runs
        .iter()
        .map(|(k, o)| run_json(*k, scenario, model, a.vision_ticks, o))
        .collect();
    if a.json {
        let v = if a.compare {
            serde_json::json!({ "runs": docs })
        } else {
            docs[0].clone()
        };
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for (k, o) in &runs {
            print_text(*k, scenario, model, a.vision_ticks, o)?;
        }
    }
    if let Some(path) = &a.csv {
        write_csv(path, &runs).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.plot {
        let title = format!(
            "{} on the {} model, vision period {} ticks",
            scenario.name(),
            a.model,
            a.vision_ticks
        );
        plot(path, &title, scenario, &runs)
            .with_context(|| format!("plotting {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn step_json(m: &StepMetrics) -> serde_json::Value {
    serde_json::json!({
        "overshoot_pct": m.overshoot_pct,
        "settling_time_s": m.settling_time_s,
        "rise_time_s": m.rise_time_s,
        "steady_state_error": m.steady_state_error,
    })
}

fn tracking_json(m: &TrackingMetrics) -> serde_json::Value {
    serde_json::json!({
        "rms_error": m.rms_error,
        "max_error": m.max_error,
        "steady_state_error": m.steady_state_error,
    })
}

fn metrics_json(m: &Metrics) -> serde_json::Value {
    match m {
        Metrics::Step(s) => step_json(s),
        Metrics::Tracking(t) => tracking_json(t),
        Metrics::Step6 {
            translation,
            rotation,
        } => {
            serde_json::json!({"translation": step_json(translation), "rotation": step_json(rotation)})
        }
        Metrics::Moving6 {
            translation,
            rotation,
        } => {
            serde_json::json!({"translation": tracking_json(translation), "rotation": tracking_json(rotation)})
        }
    }
}

fn run_json(
    k: ControllerKind,
    sc: Scenario,
    model: ModelKind,
    n: u32,
    o: &RunOutput,
) -> serde_json::Value {
    let units = if sc.is_six() {
        serde_json::json!({"translation": "mm", "rotation": "deg"})
    } else {
        serde_json::json!(o.unit)
    };
    serde_json::json!({
        "metrics": metrics_json(&o.metrics),
        "controller": name(k),
        "scenario": sc.name(),
        "model": if model == ModelKind::Design { "design" } else { "multirate" },
        "vision_ticks": n,
        "units": units,
    })
}

fn print_text(
    k: ControllerKind,
    sc: Scenario,
    model: ModelKind,
    n: u32,
    o: &RunOutput,
) -> anyhow::Result<ExitCode> {
    let model = if model == ModelKind::Design {
        "design"
    } else {
        "multirate"
    };
    let u = if o.unit == "1" { "" } else { o.unit };
    let step = |m: &StepMetrics, u: &str| {
        format!(
            "overshoot {:.2} %, settling (2 %) {:.3} s, rise (10-90 %) {:.3} s, steady-state error {:.4} {u}",
            m.overshoot_pct, m.settling_time_s, m.rise_time_s, m.steady_state_error
        )
    };
    let track = |m: &TrackingMetrics, u: &str| {
        format!(
            "RMS {:.4} {u}, max {:.4} {u}, steady-state {:.4} {u}",
            m.rms_error, m.max_error, m.steady_state_error
        )
    };
    let text = match &o.metrics {
        Metrics::Step(m) => step(m, u),
        Metrics::Tracking(m) => track(m, u),
        Metrics::Step6 {
            translation,
            rotation,
        } => format!(
            "translation: {}\n    rotation: {}",
            step(translation, "mm"),
            step(rotation, "deg")
        ),
        Metrics::Moving6 {
            translation,
            rotation,
        } => format!(
            "translation: {}\n    rotation: {}",
            track(translation, "mm"),
            track(rotation, "deg")
        ),
    };
    outln!(
        "{} / {} / {model} / N = {n}:\n    {text}",
        name(k),
        sc.name()
    );
    Ok(ExitCode::SUCCESS)
}

fn write_csv(path: &std::path::Path, runs: &[(ControllerKind, RunOutput)]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let prefix = runs.len() > 1;
    let mut header = Vec::new();
    let mut cols: Vec<&[f64]> = Vec::new();
    for (i, (k, o)) in runs.iter().enumerate() {
        for (j, (n, v)) in o.series.columns.iter().enumerate() {
            if j == 0 && i > 0 {
                continue; // one time column
            }
            header.push(if prefix && j > 0 {
                format!("{}_{n}", name(*k))
            } else {
                n.clone()
            });
            cols.push(v);
        }
    }
    writeln!(f, "{}", header.join(","))?;
    let rows = cols.iter().map(|c| c.len()).min().unwrap_or(0);
    for r in 0..rows {
        let line: Vec<String> = cols.iter().map(|c| format!("{}", c[r])).collect();
        writeln!(f, "{}", line.join(","))?;
    }
    f.flush()?;
    Ok(())
}

/// One panel: a y label and named series of (t, y).
struct Panel {
    y_label: String,
    series: Vec<(String, Vec<(f64, f64)>)>,
}

fn xy(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

fn panels(sc: Scenario, runs: &[(ControllerKind, RunOutput)]) -> Vec<Panel> {
    let single = runs.len() == 1;
    let label = |k: ControllerKind, what: &str| {
        if single {
            what.to_string()
        } else {
            format!("{} {what}", name(k))
        }
    };
    let mut top = Panel {
        y_label: String::new(),
        series: Vec::new(),
    };
    let mut bottom = Panel {
        y_label: String::new(),
        series: Vec::new(),
    };
    for (k, o) in runs {
        let s = &o.series;
        let Some(t) = s.get("t_s") else { continue };
        let get = |n: &str| s.get(n).map(|v| xy(t, v));
        if let (Some(y), Some(r)) = (get("output"), get("reference")) {
            // Design model, one coordinate.
            if sc.is_step() {
                top.y_label = "response (unit step)".into();
                top.series.push((label(*k, "output"), y));
                if single || *k == ControllerKind::P {
                    top.series.push(("reference".into(), r));
                }
            } else {
                top.y_label = "error (units of the reference)".into();
                if let Some(e) = get("error") {
                    top.series.push((label(*k, "error"), e));
                }
            }
            continue;
        }
        match sc {
            Scenario::Step => {
                top.y_label = "response along x (1 = the 50 mm step)".into();
                if let Some(y) = get("response_x") {
                    top.series.push((label(*k, "x"), y));
                }
            }
            Scenario::Ramp | Scenario::Sine => {
                top.y_label = "tracking error along x, mm".into();
                if let Some(y) = get("error_x_mm") {
                    top.series.push((label(*k, "x"), y));
                }
            }
            Scenario::Step6 if single => {
                top.y_label = "translation error, mm".into();
                bottom.y_label = "rotation error, degrees".into();
                for a in ["x", "y", "z"] {
                    if let Some(y) = get(&format!("error_{a}_mm")) {
                        top.series.push((a.to_string(), y));
                    }
                    if let Some(y) = get(&format!("error_r{a}_deg")) {
                        bottom.series.push((format!("r{a}"), y));
                    }
                }
            }
            Scenario::Step6 => {
                top.y_label = "translation response (1 = the step)".into();
                bottom.y_label = "rotation response (1 = the step)".into();
                if let Some(y) = get("response_translation") {
                    top.series.push((name(*k).to_string(), y));
                }
                if let Some(y) = get("response_rotation") {
                    bottom.series.push((name(*k).to_string(), y));
                }
            }
            Scenario::Moving6 => {
                top.y_label = "translation error |e|, mm".into();
                bottom.y_label = "rotation error |e|, degrees".into();
                let norm = |p: &str| -> Option<Vec<(f64, f64)>> {
                    let (x, y, z) = (
                        s.get(&format!("error_{p}x_{}", unit(p)))?,
                        s.get(&format!("error_{p}y_{}", unit(p)))?,
                        s.get(&format!("error_{p}z_{}", unit(p)))?,
                    );
                    Some(
                        t.iter()
                            .enumerate()
                            .map(|(i, &t)| (t, (x[i] * x[i] + y[i] * y[i] + z[i] * z[i]).sqrt()))
                            .collect(),
                    )
                };
                if let Some(v) = norm("") {
                    top.series.push((label(*k, "|e|"), v));
                }
                if let Some(v) = norm("r") {
                    bottom.series.push((label(*k, "|e|"), v));
                }
            }
        }
    }
    let mut out = vec![top];
    if !bottom.series.is_empty() {
        out.push(bottom);
    }
    out
}

fn unit(prefix: &str) -> &'static str {
    if prefix.is_empty() { "mm" } else { "deg" }
}

fn plot(
    path: &std::path::Path,
    title: &str,
    sc: Scenario,
    runs: &[(ControllerKind, RunOutput)],
) -> anyhow::Result<()> {
    let ps = panels(sc, runs);
    let size = (1100, if ps.len() > 1 { 800 } else { 500 });
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root, title, &ps)?;
            root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw(&root, title, &ps)?;
            root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        _ => bail!(
            "--plot: expected a .png or .svg file, got {}",
            path.display()
        ),
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    ps: &[Panel],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{e:?}");
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
    let areas = root.split_evenly((ps.len(), 1));
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(90, 90, 90),
    ];
    for (area, p) in areas.iter().zip(ps) {
        let pts = p.series.iter().flat_map(|(_, v)| v.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts.filter(|(x, y)| x.is_finite() && y.is_finite()) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0.is_nan() || x1.is_nan() || x0 >= x1 {
            continue;
        }
        let pad = ((y1 - y0) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time, s")
            .y_desc(p.y_label.as_str())
            .draw()
            .map_err(err)?;
        for (i, (label, v)) in p.series.iter().enumerate() {
            let c = colors[i % colors.len()];
            chart
                .draw_series(LineSeries::new(v.iter().copied(), c.stroke_width(2)))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}
