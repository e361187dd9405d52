//! `servo-bridge`: one cell seen from other machines over Zenoh.
//!
//! With `--config`, it is the cell's bridge: one more reader of the cell's iceoryx2 services
//! (the live page's tap, in its own thread of its own process), publishing telemetry, poses,
//! link counters and the arm's state under `servo/cells/<cell>/` (see `servo_remote::keys`),
//! and, when `bridge.frames_hz` > 0, downscaled JPEG frames of its own (never the raw frame
//! service). It answers `info` and `status`, and commands only with `bridge.allow_commands`,
//! through the supervisor's command channel (and so its audit log). The supervisor starts and
//! restarts it; the arm never waits for it, and its death costs the cell nothing.
//!
//! With `--router`, it is a Zenoh router of our own, for cells and desks that meet through one
//! (`bridge.mode = "client"`).
//!
//! It writes to stderr (the supervisor's `bridge.log`); at its end, the CPU time it used: the
//! cost of being watched.

mod queries;
mod streams;

use std::{
    path::PathBuf,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

use anyhow::Context;
use clap::Parser;
use servo_config::SystemConfig;
use servo_remote::{
    CellInfo, keys,
    session::{self, Role},
};
use zenoh::Wait;

#[derive(Debug, Parser)]
#[command(
    name = "servo-bridge",
    about = "A cell seen from other machines over Zenoh"
)]
struct Args {
    /// The cell's configuration (its [system] names the cell, [bridge] the rest).
    #[arg(long, conflicts_with = "router")]
    config: Option<PathBuf>,
    /// Be a Zenoh router instead, listening on --listen.
    #[arg(long)]
    router: bool,
    /// Where the router listens (repeatable; with --router).
    #[arg(long, requires = "router")]
    listen: Vec<String>,
    /// End after this many seconds (0: at SIGTERM or SIGINT).
    #[arg(long, default_value_t = 0.0)]
    duration_s: f64,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("servo-bridge: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(a: Args) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let start = Instant::now();
    if a.router {
        if a.listen.is_empty() {
            anyhow::bail!("--router needs --listen tcp/IP:PORT");
        }
        let s = session::open(&Role::Router { listen: &a.listen })?;
        eprintln!(
            "servo-bridge: router {} listening on {:?}",
            s.zid(),
            a.listen
        );
        wait(&stop, a.duration_s);
        let _ = s.close().wait();
    } else {
        let cfg = SystemConfig::load(a.config.as_deref())?;
        cell(&cfg, &stop, a.duration_s)?;
    }
    let cpu = cpu_seconds();
    let wall = start.elapsed().as_secs_f64();
    eprintln!(
        "servo-bridge: {cpu:.2} s of CPU in {wall:.1} s ({:.2} % of one core)",
        100.0 * cpu / wall.max(1e-9)
    );
    Ok(())
}

fn wait(stop: &AtomicBool, duration_s: f64) {
    let until = (duration_s > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration_s));
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        std::thread::park_timeout(Duration::from_millis(50));
    }
}

/// The cell's bridge until `stop` (or `duration_s`).
fn cell(cfg: &SystemConfig, stop: &Arc<AtomicBool>, duration_s: f64) -> anyhow::Result<()> {
    let b = &cfg.bridge;
    let name = b.cell_name(&cfg.system.name, &cfg.system.service_prefix);
    let info = CellInfo {
        cell: name.clone(),
        name: cfg.system.name.clone(),
        service_prefix: cfg.system.service_prefix.clone(),
        host: servo_remote::records::host_name(),
        robot: cfg.link.robot.name().to_string(),
        bridge_pid: std::process::id(),
        allow_commands: b.allow_commands,
        frames_hz: b.frames_hz,
    };
    let s = session::open(&Role::Bridge(b))?;
    let sink = streams::ZenohSink::new(&s, &name, b)?;
    // The streams first, the token last: a desk that sees the cell finds everything declared.
    let tap_stop = Arc::new(AtomicBool::new(false));
    let tap = servo_view::tap::spawn(
        cfg.system.service_prefix.clone(),
        vec![Box::new(sink)],
        Arc::clone(&tap_stop),
    )
    .context("reading the cell's services")?;
    let answers = queries::Answers::declare(&s, info, b.allow_commands)?;
    let _token = s
        .liveliness()
        .declare_token(keys::alive(&name))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys::alive(&name)))?;
    eprintln!(
        "servo-bridge: cell {name} ({}) on {:?}, {}",
        cfg.system.service_prefix,
        b.listen,
        if b.allow_commands {
            "commands allowed"
        } else {
            "read-only"
        }
    );
    let until = (duration_s > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration_s));
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        if !answers.serve(&cfg.system.service_prefix) {
            std::thread::park_timeout(Duration::from_millis(5));
        }
    }
    tap_stop.store(true, Ordering::Relaxed);
    let _ = tap.join();
    let _ = s.close().wait();
    Ok(())
}

/// User and system CPU time of this process so far, seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: as above; RUSAGE_SELF always exists.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}
