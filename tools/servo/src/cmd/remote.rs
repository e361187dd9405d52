//! `servo status --remote ENDPOINT [--cell NAME]`: a cell on another machine (or in another
//! iceoryx2 domain) through its bridge, shown as `servo status` shows a local one; with
//! `--telemetry-s N` it also takes the cell's telemetry for N seconds and prints how old each
//! record was on arrival. `servo arm | disarm | stop | restart vision --remote ...`: the same
//! commands, carried out only where the cell's `bridge.allow_commands` is true.

use std::{
    process::ExitCode,
    time::{Duration, Instant},
};

use clap::Args;
use servo_messages::ControlTelemetryV1;
use servo_remote::{
    CellInfo, Desk,
    desk::next,
    records::{host_name, monotonic_ns, unix_ns},
};
use servo_supervisor::SystemStatus;

#[derive(Debug, Args)]
pub struct RemoteArgs {
    /// A cell's bridge or a Zenoh router to ask (`tcp/HOST:PORT`; repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub remote: Vec<String>,
    /// The cell (its key name, `system.name` or `system.service_prefix`); needed when several
    /// are up.
    #[arg(long, requires = "remote")]
    pub cell: Option<String>,
    /// A Zenoh configuration file to start from (TLS certificates, credentials).
    #[arg(long, requires = "remote")]
    pub zenoh_config: Option<String>,
    /// How long to wait for the cells to answer, seconds.
    #[arg(long, default_value_t = 5.0, requires = "remote")]
    pub wait_s: f64,
    /// Also take the cell's telemetry for this many seconds and print its age on arrival.
    #[arg(long, default_value_t = 0.0, requires = "remote")]
    pub telemetry_s: f64,
}

/// The age of telemetry records on arrival, milliseconds, sorted.
#[derive(Debug, Default, serde::Serialize)]
pub struct Ages {
    pub records: usize,
    pub seconds: f64,
    /// From control's reply (its `reply_ns`): the whole path, control to here. Only on the
    /// cell's own machine (one CLOCK_MONOTONIC).
    pub from_control_ms: Vec<f64>,
    /// From the bridge's send (wall clocks: as good as their synchronisation across machines).
    pub from_bridge_ms: Vec<f64>,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Telemetry of `cell` for `seconds`.
fn ages(desk: &Desk, info: &CellInfo, seconds: f64) -> anyhow::Result<Ages> {
    let stream = desk.subscribe(&info.cell, "telemetry")?;
    let same_host = info.host == host_name();
    let mut a = Ages {
        seconds,
        ..Ages::default()
    };
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < until {
        let Some(s) = next::<ControlTelemetryV1>(&stream, Duration::from_millis(200))? else {
            continue;
        };
        let (mono, unix) = (monotonic_ns(), unix_ns());
        a.records += 1;
        if same_host && s.data.reply_ns > 0 {
            a.from_control_ms
                .push(mono.saturating_sub(s.data.reply_ns) as f64 * 1e-6);
        }
        a.from_bridge_ms
            .push(unix.saturating_sub(s.unix_ns) as f64 * 1e-6);
    }
    a.from_control_ms.sort_by(f64::total_cmp);
    a.from_bridge_ms.sort_by(f64::total_cmp);
    Ok(a)
}

fn print_ages(a: &Ages) {
    println!(
        "telemetry: {} records in {:.1} s ({:.1}/s)",
        a.records,
        a.seconds,
        a.records as f64 / a.seconds.max(1e-9)
    );
    for (what, v) in [
        ("from control's reply", &a.from_control_ms),
        ("from the bridge's send", &a.from_bridge_ms),
    ] {
        if !v.is_empty() {
            println!(
                "  age {what:<23} p50 {:7.2} ms  p99 {:7.2} ms  max {:7.2} ms",
                percentile(v, 0.5),
                percentile(v, 0.99),
                v[v.len() - 1]
            );
        }
    }
}

fn print_cell(info: &CellInfo, s: &SystemStatus) {
    println!(
        "cell {}: {} (prefix {}) on {}, {}, {}",
        info.cell,
        info.name,
        info.service_prefix,
        info.host,
        info.robot,
        if info.allow_commands {
            "commands allowed"
        } else {
            "read-only"
        }
    );
    print!("{s}");
}

/// `servo status --remote`.
pub fn status(a: &RemoteArgs, json: bool) -> anyhow::Result<ExitCode> {
    let wait = Duration::from_secs_f64(a.wait_s.max(0.1));
    let desk = Desk::connect(&a.remote, a.zenoh_config.as_deref())?;
    let cells = match &a.cell {
        Some(_) => vec![desk.pick_cell(a.cell.as_deref(), wait)?],
        None => desk.cells(wait)?,
    };
    if cells.is_empty() {
        eprintln!(
            "servo status: no cell answers at {:?} within {:.0} s (is its bridge enabled and running?)",
            a.remote, a.wait_s
        );
        return Ok(ExitCode::from(1));
    }
    let mut out = Vec::new();
    let mut failed = false;
    for c in &cells {
        let info = desk.info(c, wait);
        let status = desk.status(c, wait);
        match (info, status) {
            (Ok(info), Ok(status)) => {
                let telemetry = if a.telemetry_s > 0.0 {
                    Some(ages(&desk, &info, a.telemetry_s)?)
                } else {
                    None
                };
                if !json {
                    print_cell(&info, &status);
                    if let Some(t) = &telemetry {
                        print_ages(t);
                    }
                }
                out.push(serde_json::json!({
                    "info": info, "status": status, "telemetry": telemetry
                }));
            }
            (Err(e), _) | (_, Err(e)) => {
                failed = true;
                eprintln!("servo status: cell {c}: {e:#}");
                out.push(serde_json::json!({"cell": c, "error": format!("{e:#}")}));
            }
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// `servo arm | disarm | stop | restart vision --remote`.
pub fn command(a: &RemoteArgs, kind: servo_messages::CommandKind) -> anyhow::Result<ExitCode> {
    let wait = Duration::from_secs_f64(a.wait_s.max(0.1));
    let desk = Desk::connect(&a.remote, a.zenoh_config.as_deref())?;
    let cell = desk.pick_cell(a.cell.as_deref(), wait)?;
    let (accepted, message) = match desk.command(&cell, kind.word(), wait) {
        Ok(r) => (r.accepted, r.message),
        Err(e) => (false, format!("{e:#}")),
    };
    println!(
        "servo {} (cell {cell}): {}: {message}",
        kind.word(),
        if accepted { "done" } else { "refused" }
    );
    Ok(if accepted {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_sorted_ages() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 51.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert!(percentile(&[], 0.5).is_nan());
    }
}
