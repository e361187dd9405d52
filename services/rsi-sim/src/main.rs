//! `rsi-sim`: the simulated KUKA RSI controller as a process. A thin shell around
//! [`rsi_sim::run`]: reads the command line (and the ETHERNET object's configuration file with
//! `--config`), runs the cycle until `--duration`, SIGINT/SIGTERM or RSI's stop, prints the
//! JSON summary on stdout and writes it to `--summary FILE`. Exit status: 0 after a clean end,
//! 2 when RSI stopped (Timeout reached), 1 on an error.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Parser;
use rsi_sim::{
    CorrFrame, CorrMode, EthernetConfig, Holdon, RunOptions, SendSet, SimConfig, Target, puma::Puma,
};
use servo_rsi::{Joints, KorrKind, Pose, RateLimit, RsiCycle, SenConfig};

/// A simulated KUKA RSI controller over UDP.
#[derive(Debug, Parser)]
#[command(name = "rsi-sim", version, about)]
struct Args {
    /// The host (RSI PC side) to send to, ADDR:PORT (default: the --config file's IP_NUMBER
    /// and PORT).
    #[arg(long)]
    to: Option<String>,
    /// The controller's own address.
    #[arg(long, default_value = "0.0.0.0:0")]
    bind: SocketAddr,
    /// The ETHERNET object's configuration file (IP_NUMBER, PORT, SENTYPE, SEND, RECEIVE,
    /// HOLDON); the options below override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// RSI cycle: 4 or 12 ms.
    #[arg(long, default_value_t = 4)]
    cycle_ms: u32,
    /// The ETHERNET object's Timeout: late cycles in a row that stop RSI.
    #[arg(long, default_value_t = 100)]
    timeout: u32,
    /// HOLDON: 0, a missing value is 0; 1, it keeps the last value (default: the file's, else 1).
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..=1))]
    holdon: Option<u8>,
    /// Corrections are the offset from the start pose (absolute, RSI_ON(#ABSOLUTE)) or added
    /// to the pose so far (relative).
    #[arg(long, default_value = "absolute", value_parser = ["absolute", "relative"])]
    mode: String,
    /// Frame of Cartesian corrections.
    #[arg(long, default_value = "base", value_parser = ["base", "tool"])]
    frame: String,
    /// Correction kind (default: the file's RECEIVE tags, else cartesian).
    #[arg(long, value_parser = ["cartesian", "joint"])]
    korr: Option<String>,
    /// The Sen Type replies must carry (default: the file's SENTYPE, else ImFree).
    #[arg(long)]
    sen_type: Option<String>,
    /// The correction element's name (default: the file's, else RKorr / AKorr).
    #[arg(long)]
    element: Option<String>,
    /// Rate limit of translation corrections, mm/s per axis.
    #[arg(long, default_value_t = 250.0)]
    max_mm_per_s: f64,
    /// Rate limit of rotation (and joint) corrections, degrees/s per axis.
    #[arg(long, default_value_t = 25.0)]
    max_deg_per_s: f64,
    /// Bound on the total translation correction, mm per axis (POSCORR's limits).
    #[arg(long)]
    max_offset_mm: Option<f64>,
    /// Bound on the total rotation (and joint) correction, degrees per axis.
    #[arg(long)]
    max_offset_deg: Option<f64>,
    /// Start pose X,Y,Z,A,B,C (mm, degrees).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "500,0,800,180,0,180"
    )]
    start_pose: Vec<f64>,
    /// Start joints A1..A6 (degrees), for joint corrections.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "0,-90,90,0,90,0"
    )]
    start_joints: Vec<f64>,
    /// First IPOC (default: CLOCK_MONOTONIC in ms, on the cycle's grid).
    #[arg(long)]
    ipoc_start: Option<u64>,
    /// IPOC step per cycle (default: the cycle in ms).
    #[arg(long)]
    ipoc_step: Option<u64>,
    /// Decimals of the values sent (the ETHERNET object's Precision).
    #[arg(long, default_value_t = 4)]
    precision: u8,
    /// `--duration`, `--summary`, `--fifo`, `--system-config`, `--to-stdin`.
    #[command(flatten)]
    common: servo_udp_sim::cli::SimArgs,
}

fn six(v: &[f64], what: &str) -> Result<[f64; 6]> {
    v.try_into()
        .map_err(|_| anyhow::anyhow!("{what} needs 6 values, got {}", v.len()))
}

fn main() {
    servo_udp_sim::cli::main_of("rsi-sim", run)
}

fn run() -> Result<i32> {
    let a = Args::parse();
    let file = match &a.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Some(EthernetConfig::parse(&text).with_context(|| format!("in {}", p.display()))?)
        }
        None => None,
    };
    if file.as_ref().is_some_and(|f| f.only_send) {
        bail!("ONLYSEND=TRUE (no replies expected) is not simulated");
    }
    // The PUMA 560 and its state on iceoryx2, with the system's configuration.
    let mut puma = match &a.common.system_config {
        Some(p) => Some(Puma::from_arm(
            servo_udp_sim::cli::system_puma(p, "rsi-sim")?,
            if a.frame == "tool" {
                CorrFrame::Tool
            } else {
                CorrFrame::Base
            },
        )),
        None => None,
    };
    let to: SocketAddr = match (&a.to, &file) {
        _ if a.common.to_stdin => servo_udp_sim::cli::host_from_stdin(|| {
            if let Some(p) = puma.as_mut() {
                rsi_sim::ArmModel::cycle(p, &[0.0; 6], 0.0, servo_rt::monotonic_ns());
            }
        })?,
        (Some(t), _) => servo_udp_sim::cli::resolve(t)?,
        (
            None,
            Some(EthernetConfig {
                ip: Some(ip),
                port: Some(port),
                ..
            }),
        ) => SocketAddr::new(*ip, *port),
        _ => bail!("--to ADDR:PORT is needed (or a --config file with IP_NUMBER and PORT)"),
    };
    let cycle = RsiCycle::from_ms(a.cycle_ms)?;
    let kind = match a.korr.as_deref() {
        Some("joint") => KorrKind::Joint,
        Some(_) => KorrKind::Cartesian,
        None => file
            .as_ref()
            .and_then(|f| f.korr.as_ref().map(|k| k.1))
            .unwrap_or(KorrKind::Cartesian),
    };
    let sen_type = a
        .sen_type
        .clone()
        .or_else(|| file.as_ref().map(|f| f.sen_type.clone()))
        .unwrap_or_else(|| "ImFree".into());
    let element = a
        .element
        .clone()
        .or_else(|| {
            file.as_ref()
                .and_then(|f| f.korr.as_ref().map(|k| k.0.clone()))
        })
        .unwrap_or_else(|| kind.default_element().to_string());
    let sen = SenConfig::new(&sen_type, kind)?.with_element(&element)?;
    let holdon = match a.holdon {
        Some(0) => Holdon::Zero,
        Some(_) => Holdon::Last,
        None => file.as_ref().and_then(|f| f.holdon).unwrap_or(Holdon::Last),
    };
    let frame = if a.frame == "tool" {
        CorrFrame::Tool
    } else {
        CorrFrame::Base
    };
    let target = match kind {
        KorrKind::Cartesian => Target::Cartesian {
            start: match &puma {
                Some(p) => p.pose(),
                None => Pose::from_array(six(&a.start_pose, "--start-pose")?),
            },
            frame,
        },
        KorrKind::Joint => Target::Joints {
            start: Joints(six(&a.start_joints, "--start-joints")?),
        },
    };
    let bounds = match (a.max_offset_mm, a.max_offset_deg) {
        (None, None) => None,
        (mm, deg) => Some((mm.unwrap_or(f64::INFINITY), deg.unwrap_or(f64::INFINITY))),
    };
    let ipoc_step = a.ipoc_step.unwrap_or(cycle.ipoc_step_ms());
    if ipoc_step == 0 {
        bail!("--ipoc-step must be positive");
    }
    let ipoc_start = a
        .ipoc_start
        .unwrap_or_else(|| servo_rt::monotonic_ns() / 1_000_000 / ipoc_step * ipoc_step);
    let send = match &file {
        Some(f) => SendSet {
            rsol: f.send_rsol,
            aipos: f.send_aipos,
            delay: f.send_delay,
        },
        None => SendSet::default(),
    };
    if a.max_mm_per_s <= 0.0 || a.max_deg_per_s <= 0.0 {
        bail!("--max-mm-per-s and --max-deg-per-s must be positive");
    }
    let cfg = SimConfig {
        cycle,
        ipoc_start,
        ipoc_step,
        timeout: a.timeout.max(1),
        holdon,
        mode: if a.mode == "relative" {
            CorrMode::Relative
        } else {
            CorrMode::Absolute
        },
        target,
        limit: RateLimit {
            mm_per_s: a.max_mm_per_s,
            deg_per_s: a.max_deg_per_s,
        },
        bounds,
        sen,
        precision: a.precision.min(9),
        send,
    };
    let stop = servo_udp_sim::cli::prepare("rsi-sim", a.common.fifo)?;
    let opts = RunOptions {
        bind: a.bind,
        to,
        duration: a.common.duration.map(Duration::from_secs_f64),
    };
    eprintln!(
        "rsi-sim: {} ms cycle to {to}, Timeout {}, HOLDON {}, Sen Type {:?}, <{}>",
        cycle.ms(),
        cfg.timeout,
        if holdon == Holdon::Last { 1 } else { 0 },
        cfg.sen.sen_type(),
        cfg.sen.element()
    );
    let summary = rsi_sim::run_with_arm(
        cfg,
        &opts,
        &stop,
        &mut |_| {},
        puma.as_mut().map(|p| p as &mut dyn rsi_sim::ArmModel),
    )?;
    servo_udp_sim::cli::finish(
        "rsi-sim",
        &summary,
        &summary.run,
        puma.as_ref().map(Puma::refused),
        a.common.summary.as_deref(),
    )
}
