//! `servo rt-check`: is this machine fit for the hard-real-time deployment of the configured
//! system? One line per item, PASS / WARN / FAIL with what to change; exit code 0 only when
//! nothing FAILs. It reads only, unless `--fix` is given: then it writes the fixes it knows
//! (governor, idle states, SMT, serial IRQ affinity, FTDI latency timer, clocksource) and checks
//! again. `--root` points it at another /sys + /proc tree (tests use a fake one).

mod checks;
mod sys;

use std::{path::PathBuf, process::ExitCode};

use anyhow::Context;
use clap::Args;
use servo_config::SystemConfig;

pub use checks::{Status, Target};
pub use sys::Sys;

#[derive(Debug, Args)]
pub struct RtCheckArgs {
    /// The system configuration [default: the embedded one].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The serial port to check [default: the configuration's link.port].
    #[arg(long, value_name = "PATH")]
    pub serial: Option<PathBuf>,
    /// Write the fixes for the items that can be fixed at run time, then check again.
    #[arg(long)]
    pub fix: bool,
    /// One JSON object: the findings and the counts.
    #[arg(long)]
    pub json: bool,
    /// Read /sys and /proc under this folder instead of / (for tests and for another root).
    #[arg(long, default_value = "/", hide = true)]
    pub root: PathBuf,
}

/// What the configuration asks of the machine.
pub fn target(cfg: &SystemConfig, serial: Option<PathBuf>) -> Target {
    let port = serial.or_else(|| cfg.link.port.serial().map(PathBuf::from));
    let i = &cfg.camera.intrinsics;
    // Frames of up to 4 bytes a pixel, a ring of 16 of them, plus room for iceoryx2's own.
    let shm_bytes = i.width as u64 * i.height as u64 * 4 * 16 + (16 << 20);
    Target {
        cpu: cfg.processes.control.cpu.unwrap_or(1),
        priority: cfg.processes.control.priority.unwrap_or(80),
        serial: port,
        shm_bytes,
        stop_on_refused: cfg.processes.control.on_refused
            == servo_config::processes::OnRefused::Stop,
    }
}

pub fn run(args: RtCheckArgs) -> anyhow::Result<ExitCode> {
    let cfg = SystemConfig::load(args.config.as_deref()).context("loading the configuration")?;
    let t = target(&cfg, args.serial.clone());
    let sys = Sys::new(&args.root);
    let mut findings = checks::all(&sys, &t);
    let mut fixed = Vec::new();
    if args.fix {
        for f in findings.iter().filter(|f| f.status != Status::Pass) {
            if let Some(fix) = &f.fix {
                for (path, value) in &fix.writes {
                    match sys.write(path, value) {
                        Ok(()) => fixed.push(format!("{}: wrote {value} to {path}", f.item)),
                        Err(e) => fixed.push(format!("{}: could not fix: {e}", f.item)),
                    }
                }
            }
        }
        findings = checks::all(&sys, &t);
    }
    let count = |s: Status| findings.iter().filter(|f| f.status == s).count();
    let (fail, warn, pass) = (
        count(Status::Fail),
        count(Status::Warn),
        count(Status::Pass),
    );
    if args.json {
        let v = serde_json::json!({
            "control_cpu": t.cpu,
            "priority": t.priority,
            "serial": t.serial.as_ref().map(|p| p.display().to_string()),
            "findings": findings,
            "fixed": fixed,
            "fail": fail, "warn": warn, "pass": pass,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "servo rt-check: control core {}, SCHED_FIFO {}, link {}",
            t.cpu,
            t.priority,
            t.serial
                .as_ref()
                .map_or("simulated".into(), |p| p.display().to_string())
        );
        for line in &fixed {
            println!("fixed  {line}");
        }
        for f in &findings {
            println!("{:<5} {:<18} {}", f.status.to_string(), f.item, f.detail);
        }
        println!("{fail} FAIL, {warn} WARN, {pass} PASS");
    }
    Ok(if fail == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
