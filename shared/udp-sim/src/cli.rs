//! The simulators' command lines share these steps: the system's PUMA 560 publishing its
//! state, the host's address from `--to` or from stdin, the signals and SCHED_FIFO, and the
//! end (the JSON summary printed and written, the exit status). Not real-time: before and
//! after the loop.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::{PumaArm, RunEnd};

/// The options every simulator of a UDP robot takes.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// End cleanly after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write the JSON summary here at exit.
    #[arg(long)]
    pub summary: Option<std::path::PathBuf>,
    /// Run the cycle under SCHED_FIFO at this priority (refusal is reported, not fatal).
    #[arg(long)]
    pub fifo: Option<i32>,
    /// The system's TOML (as `servo demo` writes it): the arm is then valii-sim's PUMA 560,
    /// starting at `simulator.start_joints_deg`, its state published on
    /// `<system.service_prefix>/robot_state`; the start pose is its pose.
    #[arg(long)]
    pub system_config: Option<std::path::PathBuf>,
    /// Read the host's ADDR:PORT as the first line of stdin before the first cycle (the
    /// supervisor tells it once control listens); the arm's state is published meanwhile.
    #[arg(long, conflicts_with = "to")]
    pub to_stdin: bool,
}

/// Runs `run` as the process `name`: exits with its status, or 1 after printing its error.
pub fn main_of(name: &str, run: fn() -> Result<i32>) -> ! {
    match run() {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            std::process::exit(1);
        }
    }
}

/// valii-sim's PUMA 560 at the system's start joints (the system's TOML at `path`), its state
/// published on `<system.service_prefix>/robot_state` by the iceoryx2 node `node`.
pub fn system_puma(path: &Path, node: &str) -> Result<PumaArm> {
    let sys = servo_config::SystemConfig::from_file(path)?;
    let node = servo_messages::ipc::node(node)?;
    let svc = servo_messages::ipc::robot_state(&node, &sys.system.service_prefix)?;
    // One publisher per service: refused when another simulator publishes on it.
    let publ = servo_messages::ipc::publisher(&svc)?;
    let publish = Box::new(move |s: &servo_messages::RobotStateV1| {
        // The node and service live as long as the publisher.
        let _ = (&node, &svc);
        let _ = publ.send_copy(*s);
    });
    PumaArm::new(
        sys.simulator.start_joints_deg,
        sys.simulator.arm_step_ms * 1e-3,
        publish,
    )
    .map_err(|e| anyhow::anyhow!("simulator.start_joints_deg: {e}"))
}

/// `--to ADDR:PORT` (a name is resolved), its first address.
pub fn resolve(to: &str) -> Result<SocketAddr> {
    to.to_socket_addrs()
        .with_context(|| format!("--to {to}"))?
        .next()
        .with_context(|| format!("--to {to}: no address"))
}

/// The host's address from the first line of stdin; `idle` runs every 10 ms while it is
/// awaited (the arm's state is published meanwhile).
pub fn host_from_stdin(mut idle: impl FnMut()) -> Result<SocketAddr> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::stdin().read_line(&mut line);
        let _ = tx.send(line);
    });
    loop {
        idle();
        match rx.recv_timeout(Duration::from_millis(10)) {
            Ok(line) => {
                let t = line.trim();
                return t
                    .parse()
                    .with_context(|| format!("--to-stdin: expected ADDR:PORT, got {t:?}"));
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(_) => bail!("--to-stdin: stdin closed before the host's address came"),
        }
    }
}

/// The stop flag SIGINT and SIGTERM set, and the process under SCHED_FIFO at `fifo` when
/// asked (a refusal is reported, not fatal).
pub fn prepare(name: &str, fifo: Option<i32>) -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    if let Some(p) = fifo
        && let Err(e) = servo_rt::set_fifo(p)
    {
        eprintln!("{name}: SCHED_FIFO {p} refused, running at normal priority: {e}");
    }
    Ok(stop)
}

/// The end of a run: the set points the PUMA `refused` (when it ran) said, the `summary`
/// printed as JSON and written to `path`, its `run`'s message on stderr; returns the exit
/// status (2 when the protocol stopped the run).
pub fn finish<T: Serialize, E>(
    name: &str,
    summary: &T,
    run: &RunEnd<E>,
    refused: Option<u64>,
    path: Option<&Path>,
) -> Result<i32> {
    if let Some(r) = refused
        && r > 0
    {
        eprintln!("{name}: {r} set points without a joint solution refused");
    }
    let json = serde_json::to_string_pretty(summary)?;
    if let Some(p) = path {
        std::fs::write(p, &json).with_context(|| format!("writing {}", p.display()))?;
    }
    println!("{json}");
    eprintln!("{name}: {}", run.message);
    Ok(if run.stopped { 2 } else { 0 })
}

/// Reads a simulator's summary file.
pub fn read_summary<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}
