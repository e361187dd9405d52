//! `servo demo` and `servo up`: thin commands over `servo_supervisor`.
//!
//! `servo demo` is the main job: the embedded configuration's simulated system (valii-sim over a
//! pseudo-terminal, the synthetic camera, vision, real-time control) running the configured
//! scenario to its end, then the report, its plots and a summary on the terminal. `servo up`
//! runs the configured system until Ctrl-C, SIGTERM or `servo stop`.

use std::{
    path::{Path, PathBuf},
    process::ExitCode,
};

use anyhow::bail;
use clap::Args;
use servo_config::SystemConfig;
use servo_report::{LatencyMetric, RunReport};
use servo_scenario::Scenario;
use servo_supervisor::{Fault, FaultPlan, Mode, Planned, Run, RunOptions, SimFaults};

use crate::plots;

pub mod scenarios;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Length of the run, seconds (the scenario's own length by default).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Folder for report.json, the .hlog files, telemetry.csv and the plots.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Another configuration than the embedded one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// SIGKILL the vision process this many times, evenly spread over the moving phase, to
    /// show that the arm keeps servoing.
    #[arg(long, default_value_t = 0)]
    pub kill_vision: u32,
    /// SIGSTOP the vision process at AT seconds of the run and SIGCONT it SECONDS later
    /// (`--stop-vision 14:1`; repeatable). report.json's `outages` gives the tracking error
    /// through each vision fault beside the run's steady state.
    #[arg(long, value_name = "AT:SECONDS", value_parser = parse_stop)]
    pub stop_vision: Vec<(f64, f64)>,
    /// A case of the arm, with its targets checked at the end (the run fails on a missed one):
    /// far-start, joint-limit, singularity or drift.
    #[arg(long, value_enum)]
    pub scenario: Option<scenarios::ArmScenario>,
    /// The robot controller simulated (sets `link.robot`): `valii` (valii-sim, ALTER at 28 ms),
    /// `kuka-rsi` (rsi-sim, RSI over UDP loopback at `link.rsi.cycle_ms`) or `abb-egm`
    /// (egm-sim, EGM position guidance over UDP loopback at `link.egm.cycle_ms`).
    #[arg(long, value_parser = robot_name)]
    pub robot: Option<servo_config::link::Robot>,
    #[command(flatten)]
    pub live: super::live::LiveArgs,
}

#[derive(Debug, Args)]
pub struct UpArgs {
    /// The system configuration (the embedded simulated system by default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Folder for logs and histograms (`logging.out_dir` by default).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub live: super::live::LiveArgs,
}

/// `--robot NAME`: one of the configuration's robot names.
fn robot_name(s: &str) -> Result<servo_config::link::Robot, String> {
    servo_config::link::Robot::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = servo_config::link::Robot::ALL
            .iter()
            .map(|r| r.name())
            .collect();
        format!("expected one of {}", names.join(", "))
    })
}

pub fn demo(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = SystemConfig::load(a.config.as_deref())?;
    if let Some(s) = a.scenario {
        s.apply(&mut cfg);
    }
    if let Some(r) = a.robot {
        cfg.link.robot = r;
        // The checks across sections apply to the robot chosen.
        cfg = SystemConfig::from_toml_str(
            &cfg.to_toml(),
            &format!("the configuration with --robot {}", r.name()),
        )?;
    }
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration: expected a positive number of seconds, got {d}");
        }
        cfg.scenario.duration_s = d;
    }
    let scenario = Scenario::new(&cfg.scenario, &cfg.control.desired);
    let duration = cfg.scenario.duration_s;
    // The planned SIGKILLs of vision, spread over the moving phase, and the SIGSTOPs asked.
    let from_s = scenario.motion_start_s().min(duration * 0.3);
    let mut planned = FaultPlan::spread(Fault::Kill, a.kill_vision, from_s, duration - 3.0)
        .planned()
        .to_vec();
    for &(at_s, hold_s) in &a.stop_vision {
        if at_s + hold_s >= duration {
            bail!(
                "--stop-vision {at_s}:{hold_s}: the SIGCONT at {:.1} s comes after the run's end at {duration:.0} s",
                at_s + hold_s
            );
        }
        planned.push(Planned {
            at_s,
            fault: Fault::Stop,
            hold_s,
        });
    }
    let plan = FaultPlan::new(planned, SimFaults::default());
    let live = a.live.start(&cfg, false)?;
    let options = RunOptions {
        live: Some(live.live()),
        ..RunOptions::default()
    };
    let result = run_and_report(cfg, &a.out, Mode::Demo, plan, &options);
    live.stop();
    let (report, run) = result?;
    let mut code = exit_code(&report);
    if let Some(s) = a.scenario {
        println!("servo: scenario {}", s.name());
        for c in s.check(&run, &report)? {
            println!(
                "  {} {}: {}",
                if c.pass { "PASS" } else { "FAIL" },
                c.target,
                c.measured
            );
            if !c.pass {
                code = ExitCode::FAILURE;
            }
        }
    }
    Ok(code)
}

pub fn up(a: UpArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = SystemConfig::load(a.config.as_deref())?;
    cfg.scenario.duration_s = f64::INFINITY;
    let out = a.out.unwrap_or_else(|| PathBuf::from(&cfg.logging.out_dir));
    let live = a.live.start(&cfg, true)?;
    let options = RunOptions {
        live: Some(live.live()),
        ..RunOptions::default()
    };
    let result = run_and_report(cfg, &out, Mode::Up, FaultPlan::default(), &options);
    live.stop();
    let (report, _) = result?;
    Ok(exit_code(&report))
}

/// 0 when the run did what it was asked (`report.failure` is `None`).
pub(crate) fn exit_code(report: &RunReport) -> ExitCode {
    if report.failure.is_none() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// One run, its report written and drawn and summed up on the terminal.
pub(crate) fn run_and_report(
    cfg: SystemConfig,
    out: &Path,
    mode: Mode,
    plan: FaultPlan,
    options: &RunOptions,
) -> anyhow::Result<(RunReport, Run)> {
    let run = servo_supervisor::run(cfg, out, mode, plan, options)?;
    let report = servo_supervisor::report::build(&run);
    servo_supervisor::report::write(&run, &report)?;
    draw(&run, &report);
    print_summary(&run, &report);
    Ok((report, run))
}

/// tracking.png, latency.png and budget.png; a plot that cannot be drawn is reported, not fatal.
fn draw(run: &Run, report: &RunReport) {
    let s = &run.scenario;
    let marks: Vec<(f64, &str)> = s
        .step_times()
        .map(|t| (t, "step"))
        .chain(
            s.object_moves()
                .then_some((s.motion_start_s(), "object moves")),
        )
        .chain(run.done.iter().map(|d| (d.t_s, d.action.label())))
        .collect();
    if let Err(e) = plots::tracking(&run.out.join("tracking.png"), &run.seen.errors, &marks) {
        eprintln!("servo: tracking.png not drawn: {e:#}");
    }
    let logs: Vec<_> = LatencyMetric::ALL
        .iter()
        .filter_map(|m| {
            // The log and the files it rotated into, as one histogram.
            let path = run.out.join(format!("{}.hlog", m.name()));
            let h = servo_rotate::segments(&path)
                .ok()?
                .iter()
                .filter_map(|p| servo_latency::read_log(p).ok()?.total(None))
                .reduce(|mut all, h| {
                    let _ = all.add(&h);
                    all
                })?;
            Some((m.name().to_string(), h))
        })
        .collect();
    if let Err(e) = plots::latency(&run.out.join("latency.png"), &logs) {
        eprintln!("servo: latency.png not drawn: {e:#}");
    }
    let source = run.out.join("report.json").display().to_string();
    if let Err(e) =
        super::bench::draw_budget(report, &run.cfg, &source, &run.out.join("budget.png"))
    {
        eprintln!("servo: budget.png not drawn: {e:#}");
    }
}

fn print_summary(run: &Run, report: &RunReport) {
    let opt = |v: Option<u64>| v.map_or("-".to_string(), |v| v.to_string());
    match &report.failure {
        Some(why) => println!("servo: FAILED: {why}"),
        None => println!("servo: summary"),
    }
    println!(
        "  ALTER ticks {} | missed replies {} | pose samples {} | rejected frames {} | vision restarts {}",
        opt(report.alter_ticks),
        opt(report.missed_replies),
        report.pose_samples,
        report.rejected_frames,
        report.vision_restarts
    );
    if let Some(c) = report.misses_by_cause() {
        println!("  missed replies by cause: {c}");
        // The evidence of the first few, so that a reader sees what decided them.
        let ticks = report.misses.as_ref().map_or(&[][..], |m| &m.ticks[..]);
        for m in ticks.iter().take(5) {
            println!("    {}", m.explain());
        }
        if ticks.len() > 5 {
            println!("    ... {} more in report.json's misses", ticks.len() - 5);
        }
    }
    let t = &report.tracking;
    if t.samples == 0 {
        println!(
            "  tracking: no samples after {:.0} s (the run ended before the error could be judged)",
            t.from_s
        );
    } else {
        let settled = t.converged_s.map_or("never settled".to_string(), |c| {
            format!("converged at {c:.1} s")
        });
        println!(
            "  tracking after convergence ({settled}, to the end): RMS {:.2} mm {:.3} deg, max {:.2} mm {:.3} deg",
            t.rms_mm, t.rms_deg, t.max_mm, t.max_deg
        );
        if let Some(w) = &t.worst_second {
            println!(
                "  worst second ({:.1} to {:.1} s): RMS {:.2} mm {:.3} deg, max {:.2} mm {:.3} deg",
                w.from_s, w.to_s, w.rms_mm, w.rms_deg, w.max_mm, w.max_deg
            );
        }
        for p in &t.phases {
            println!(
                "  {:13} ({:5.1} to {:5.1} s): RMS {:6.2} mm {:.3} deg, max {:6.2} mm {:.3} deg",
                p.name, p.from_s, p.to_s, p.rms_mm, p.rms_deg, p.max_mm, p.max_deg
            );
        }
    }
    print_outages(report);
    if let Some(c) = report.safety.map(|s| s.coasting).filter(|c| c.ticks > 0) {
        println!(
            "  coasting through vision outages: {} ticks in {} coasts, longest {:.2} s",
            c.ticks, c.coasts, c.longest_s
        );
    }
    for m in LatencyMetric::ALL {
        let v = report.latency_us.of(m);
        println!(
            "  {:15} p50 {:>9} us  p99 {:>9} us  max {:>9} us",
            m.name(),
            fmt_us(v.p50),
            fmt_us(v.p99),
            fmt_us(v.max)
        );
    }
    println!(
        "  files: {}/{{report.json, telemetry.csv, tracking.png, latency.png, budget.png, *.hlog}}",
        run.out.display()
    );
}

/// `AT:SECONDS` of `--stop-vision`: when (run seconds, at least 0) and for how long (more than 0).
fn parse_stop(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("expected AT:SECONDS such as 14:1 (stop at 14 s for 1 s), got {s:?}");
    let (at, hold) = s.split_once(':').ok_or_else(bad)?;
    let at: f64 = at.trim().parse().map_err(|_| bad())?;
    let hold: f64 = hold.trim().parse().map_err(|_| bad())?;
    if !(at.is_finite() && at >= 0.0 && hold.is_finite() && hold > 0.0) {
        return Err(bad());
    }
    Ok((at, hold))
}

/// The tracking error through each vision fault, beside the steady state.
fn print_outages(report: &RunReport) {
    let Some(o) = report.outages.as_ref().filter(|o| !o.faults.is_empty()) else {
        return;
    };
    let s = &o.steady_state;
    println!(
        "  steady state (after convergence, outside the faults' windows): RMS {:.2} mm {:.3} deg, max {:.2} mm {:.3} deg",
        s.rms_mm, s.rms_deg, s.max_mm, s.max_deg
    );
    for f in &o.faults {
        let back = f.poses_back_s.map_or("poses never back".to_string(), |b| {
            format!("poses back at {b:.2} s")
        });
        let cont = f
            .cont_s
            .map_or(String::new(), |c| format!(", SIGCONT at {c:.1} s"));
        let ratio = if s.samples > 0 && s.max_mm > 0.0 {
            format!(" ({:.1}x the steady max)", f.max_mm / s.max_mm)
        } else {
            String::new()
        };
        println!(
            "  vision {} at {:.1} s{cont}, {back}: largest error to {:.1} s {:.2} mm {:.3} deg{ratio}",
            f.kind, f.at_s, f.to_s, f.max_mm, f.max_deg
        );
    }
}

fn fmt_us(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.1}"))
}
