//! `servo design pole-placement` and `servo design smith`: the paper's controllers designed on
//! the single-rate model of section 4.2, with the closed-loop poles they give.
//!
//! JSON: `{"numerator": [q0, q1, ...], "denominator": [1, p1, ...], "closed_loop_poles":
//! [[re, im], ...]}`, coefficients in powers of z^-1, poles the roots of `A P + B Q` (see
//! `servo_control::design`), sorted by descending real, then imaginary part.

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

use anyhow::Context;
use clap::{Args, Subcommand};
use servo_config::SystemConfig;
use servo_control::design::{self, Design, Plant, TransferFunction};

#[derive(Debug, Subcommand)]
pub enum DesignCmd {
    /// Pole placement: solve A P + B Q = D for the controller Q/P (equation 7 for the paper).
    PolePlacement(PolePlacementArgs),
    /// The Smith predictor of equation (8).
    Smith(SmithArgs),
}

#[derive(Debug, Args)]
pub struct Common {
    /// The plant B/A in powers of z, "7z + 1 / z^3 - z^2" or "7, 1 / 1, -1, 0, 0"; default the
    /// paper's loop z^-1 G'(z) = ((N-1) z + 1) / (z^2 (z - 1)) for N = --vision-ticks.
    #[arg(long)]
    plant: Option<String>,
    /// Vision period in 28 ms ticks for the default plant (8 in the paper).
    #[arg(long, default_value_t = 8)]
    vision_ticks: u32,
    /// Print JSON.
    #[arg(long)]
    json: bool,
    /// Configuration file for the defaults (poles, Smith parameters); the embedded one if absent.
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct PolePlacementArgs {
    /// Closed-loop poles, comma-separated: "0.15, 0.36+0.15i, 0.36-0.15i, ..."; default the
    /// configuration's (the paper's five).
    #[arg(long)]
    poles: Option<String>,
    #[command(flatten)]
    common: Common,
}

#[derive(Debug, Args)]
pub struct SmithArgs {
    /// The delay-free model's numerator G0 = (a + b z^-1) / (1 - z^-1); default the
    /// configuration's (7).
    #[arg(long)]
    a: Option<f64>,
    /// Default the configuration's (1).
    #[arg(long)]
    b: Option<f64>,
    /// The proportional gain; default the configuration's (0.08).
    #[arg(long)]
    k: Option<f64>,
    #[command(flatten)]
    common: Common,
}

pub fn run(cmd: DesignCmd) -> anyhow::Result<ExitCode> {
    let (design, common) = match cmd {
        DesignCmd::PolePlacement(a) => {
            let cfg = SystemConfig::load(a.common.config.as_deref())?;
            let plant = plant(&a.common)?;
            let poles = match &a.poles {
                Some(text) => design::parse_pole_list(text).context("--poles")?,
                None => design::parse_poles(&cfg.control.poles).context("control.poles")?,
            };
            (
                design::pole_placement(&plant, &poles).context("pole placement")?,
                a.common,
            )
        }
        DesignCmd::Smith(a) => {
            let cfg = SystemConfig::load(a.common.config.as_deref())?;
            let plant = plant(&a.common)?;
            let c = &cfg.control;
            let tf = design::smith(
                a.a.unwrap_or(c.smith_a),
                a.b.unwrap_or(c.smith_b),
                a.k.unwrap_or(c.smith_k),
            )
            .context("Smith predictor")?;
            let closed_loop_poles =
                design::closed_loop_poles(&plant, &tf).context("closed-loop poles")?;
            (
                Design {
                    controller: tf,
                    closed_loop_poles,
                },
                a.common,
            )
        }
    };
    if common.json {
        outln!("{}", serde_json::to_string_pretty(&to_json(&design))?);
    } else {
        return print_text(&design);
    }
    Ok(ExitCode::SUCCESS)
}

fn plant(c: &Common) -> anyhow::Result<Plant> {
    match &c.plant {
        Some(text) => Ok(design::parse_plant(text).context("--plant")?),
        None => {
            anyhow::ensure!(c.vision_ticks >= 1, "--vision-ticks must be at least 1");
            Ok(Plant::paper(c.vision_ticks))
        }
    }
}

/// The JSON shape of a design.
pub fn to_json(d: &Design) -> serde_json::Value {
    serde_json::json!({
        "numerator": d.controller.numerator,
        "denominator": d.controller.denominator,
        "closed_loop_poles": d.closed_loop_poles.iter().map(|p| [p.re, p.im]).collect::<Vec<_>>(),
    })
}

fn poly_text(c: &[f64]) -> String {
    c.iter()
        .enumerate()
        .map(|(i, v)| {
            if i == 0 {
                format!("{v:.9}")
            } else {
                format!("{v:+.9} z^-{i}")
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn print_text(d: &Design) -> anyhow::Result<ExitCode> {
    let TransferFunction {
        numerator,
        denominator,
    } = &d.controller;
    outln!(
        "C(z) = ({}) / ({})",
        poly_text(numerator),
        poly_text(denominator)
    );
    outln!("closed-loop poles (roots of A P + B Q):");
    for p in &d.closed_loop_poles {
        outln!("  {:+.12} {:+.12}i   |p| = {:.6}", p.re, p.im, p.norm());
    }
    Ok(ExitCode::SUCCESS)
}
