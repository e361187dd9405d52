//! `egm-sim`: the simulated ABB EGM controller as a process. A thin shell around
//! [`egm_sim::run`]: reads the command line, runs the cycle until `--duration`, SIGINT/SIGTERM
//! or EGM's stop, prints the JSON summary on stdout and writes it to `--summary FILE`. Exit
//! status: 0 after a clean end (including EGMRunPose done on `--cond-time-s`), 2 when EGM
//! stopped on the comm timeout, 1 on an error.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Result, bail};
use clap::Parser;
use egm_sim::{
    ArmModel, CorrFrame, Follow, Frame, IdealArm, Mode, PathMove, RunOptions, SimConfig, puma::Puma,
};
use nalgebra::{Quaternion, UnitQuaternion};

/// A simulated ABB IRC5 controller running EGM over UDP.
#[derive(Debug, Parser)]
#[command(name = "egm-sim", version, about, args_override_self = true)]
struct Args {
    /// The host (the sensor) to send to, ADDR:PORT: the UCdevice's Remote Address and Port.
    #[arg(long)]
    to: Option<String>,
    /// The controller's own address.
    #[arg(long, default_value = "0.0.0.0:0")]
    bind: SocketAddr,
    /// `pose`: position guidance (EGMActPose, EGMRunPose; EgmSensor); `path-correction`:
    /// EGMActMove, EGMMoveL (EgmSensorPathCorr).
    #[arg(long, default_value = "pose", value_parser = ["pose", "path-correction"])]
    mode: String,
    /// The cycle, ms (`\SampleRate`; default 4 for pose, 48 for path correction).
    #[arg(long)]
    cycle_ms: Option<u32>,
    /// The correction frame of the targets (`\CorrFrame`): base or tool (the start pose's).
    #[arg(long, default_value = "base", value_parser = ["base", "tool"])]
    frame: String,
    /// EGMSetupUC's `\CommTimeout`, seconds: no message for this long stops EGM.
    #[arg(long, default_value_t = 1.0)]
    comm_timeout_s: f64,
    /// `\LpFilter`, Hz: the bandwidth of the first-order low-pass on the target (0: none).
    #[arg(long, default_value_t = 20.0)]
    lp_filter_hz: f64,
    /// `\PosCorrGain`: 0 (no correction) to 1 (all of it).
    #[arg(long, default_value_t = 1.0)]
    pos_corr_gain: f64,
    /// `\RampInTime`, seconds: the correction ramps in from 0 over this time.
    #[arg(long, default_value_t = 0.05)]
    ramp_in_s: f64,
    /// The set point's speed limit, mm/s (the role of `\MaxSpeedDeviation`).
    #[arg(long, default_value_t = 250.0)]
    max_mm_per_s: f64,
    /// The set point's rotation speed limit, degrees/s.
    #[arg(long, default_value_t = 25.0)]
    max_deg_per_s: f64,
    /// The convergence range (EGMActPose's egm_minmax), mm per position axis.
    #[arg(long, default_value_t = 1.0)]
    convergence_mm: f64,
    /// The convergence range of the orientation, degrees.
    #[arg(long, default_value_t = 0.1)]
    convergence_deg: f64,
    /// `EGMRunPose \CondTime`, seconds: EGMRunPose ends once converged this long (default:
    /// never, as `\CondTime:=2000000` does).
    #[arg(long)]
    cond_time_s: Option<f64>,
    /// Start pose X,Y,Z (mm), quaternion W,X,Y,Z (without --system-config).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "500,0,800,0,1,0,0"
    )]
    start_pose: Vec<f64>,
    /// First seqno.
    #[arg(long, default_value_t = 0)]
    seqno_start: u32,
    /// Path correction: the programmed EGMMoveL from the start, X,Y,Z mm.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "0,0,0"
    )]
    path_move: Vec<f64>,
    /// Path correction: the move's duration, seconds.
    #[arg(long, default_value_t = 10.0)]
    path_duration_s: f64,
    /// `--duration`, `--summary`, `--fifo`, `--system-config`, `--to-stdin`.
    #[command(flatten)]
    common: servo_udp_sim::cli::SimArgs,
}

fn main() {
    servo_udp_sim::cli::main_of("egm-sim", run)
}

fn run() -> Result<i32> {
    let a = Args::parse();
    let mode = if a.mode == "pose" {
        Mode::Pose
    } else {
        Mode::PathCorr
    };
    let cycle_ms = a.cycle_ms.unwrap_or(match mode {
        Mode::Pose => servo_egm::CYCLE_MS,
        Mode::PathCorr => 48,
    });
    if cycle_ms == 0 || cycle_ms % 4 != 0 || cycle_ms > 1000 {
        bail!("--cycle-ms {cycle_ms}: EGM's sample rate is a multiple of 4 ms (4 to 1000)");
    }
    for (name, v, ok) in [
        ("--comm-timeout-s", a.comm_timeout_s, a.comm_timeout_s > 0.0),
        ("--lp-filter-hz", a.lp_filter_hz, a.lp_filter_hz >= 0.0),
        (
            "--pos-corr-gain",
            a.pos_corr_gain,
            (0.0..=1.0).contains(&a.pos_corr_gain),
        ),
        ("--ramp-in-s", a.ramp_in_s, a.ramp_in_s >= 0.0),
        ("--max-mm-per-s", a.max_mm_per_s, a.max_mm_per_s > 0.0),
        ("--max-deg-per-s", a.max_deg_per_s, a.max_deg_per_s > 0.0),
        ("--convergence-mm", a.convergence_mm, a.convergence_mm > 0.0),
        (
            "--convergence-deg",
            a.convergence_deg,
            a.convergence_deg > 0.0,
        ),
        (
            "--path-duration-s",
            a.path_duration_s,
            a.path_duration_s >= 0.0,
        ),
    ] {
        if !(v.is_finite() && ok) {
            bail!("{name} {v} is out of range");
        }
    }
    let mut puma = match &a.common.system_config {
        Some(p) => Some(Puma::from_arm(servo_udp_sim::cli::system_puma(
            p, "egm-sim",
        )?)),
        None => None,
    };
    let start = match &puma {
        Some(p) => p.pose(),
        None => {
            let v: [f64; 7] = a.start_pose.as_slice().try_into().map_err(|_| {
                anyhow::anyhow!("--start-pose needs 7 values, got {}", a.start_pose.len())
            })?;
            let q = Quaternion::new(v[3], v[4], v[5], v[6]);
            if q.norm().is_nan() || q.norm() <= 1e-9 {
                bail!("--start-pose: the quaternion W,X,Y,Z is zero");
            }
            Frame::new([v[0], v[1], v[2]], UnitQuaternion::from_quaternion(q))
        }
    };
    let mut ideal = IdealArm;
    let arm: &mut dyn ArmModel = match puma.as_mut() {
        Some(p) => p,
        None => &mut ideal,
    };
    let to: SocketAddr = match &a.to {
        _ if a.common.to_stdin => servo_udp_sim::cli::host_from_stdin(|| {
            arm.cycle(&start, 0.0, servo_rt::monotonic_ns());
        })?,
        Some(t) => servo_udp_sim::cli::resolve(t)?,
        None => bail!("--to ADDR:PORT (or --to-stdin) is needed"),
    };
    let path_move: [f64; 3] =
        a.path_move.as_slice().try_into().map_err(|_| {
            anyhow::anyhow!("--path-move needs 3 values, got {}", a.path_move.len())
        })?;
    let cfg = SimConfig {
        cycle_ms,
        mode,
        frame: if a.frame == "tool" {
            CorrFrame::Tool
        } else {
            CorrFrame::Base
        },
        start,
        comm_timeout_ns: (a.comm_timeout_s * 1e9) as u64,
        follow: Follow {
            lp_filter_hz: a.lp_filter_hz,
            pos_corr_gain: a.pos_corr_gain,
            ramp_in_s: a.ramp_in_s,
            max_mm_per_s: a.max_mm_per_s,
            max_deg_per_s: a.max_deg_per_s,
        },
        convergence_mm: a.convergence_mm,
        convergence_deg: a.convergence_deg,
        cond_time_s: a.cond_time_s,
        seqno_start: a.seqno_start,
        path: PathMove {
            move_mm: path_move,
            seconds: a.path_duration_s,
        },
    };
    let stop = servo_udp_sim::cli::prepare("egm-sim", a.common.fifo)?;
    let opts = RunOptions {
        bind: a.bind,
        to,
        duration: a.common.duration.map(Duration::from_secs_f64),
    };
    eprintln!(
        "egm-sim: {} at {cycle_ms} ms to {to}, CommTimeout {:.3} s, LpFilter {} Hz, PosCorrGain {}, frame {}",
        a.mode, a.comm_timeout_s, a.lp_filter_hz, a.pos_corr_gain, a.frame
    );
    let summary = egm_sim::run(cfg, &opts, &stop, arm)?;
    servo_udp_sim::cli::finish(
        "egm-sim",
        &summary,
        &summary.run,
        puma.as_ref().map(Puma::refused),
        a.common.summary.as_deref(),
    )
}
