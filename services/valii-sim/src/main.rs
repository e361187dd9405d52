//! `valii-sim`: the simulated VAL II controller and PUMA 560 as a process. A thin shell around
//! [`valii_sim::Valii`]: opens the pseudo-terminal (`--pty`, first stdout line `pty <path>`) or
//! a serial port, runs the 28 ms trajectory cycle on absolute deadlines (SCHED_FIFO when allowed),
//! moves bytes between the port and the core, publishes `RobotStateV1` every tick, and on exit
//! prints its tick wake-up latency (p50, p99, max), the ALTER and link counters and the faults
//! it injected (`faults:` line), and writes them as `servo_report::SimulatorSummary` JSON
//! (`--summary FILE`); `--ticks-csv FILE` records every ALTER tick. When a fault takes the port away it closes the line (the host's
//! descriptor is hung up) and later opens a new one, printing `pty <path>` again.

use std::io::Write;
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::Parser;
use hdrhistogram::Histogram;
use servo_config::SystemConfig;
use servo_config::link::{AlterFrame, AlterStart, MissPolicy, TimingMaster};
use servo_link::monotonic_ns;
use valii_sim::{SimSettings, Valii};

/// The simulated VAL II controller and PUMA 560 arm on a pseudo-terminal or serial port.
#[derive(Debug, Parser)]
#[command(name = "valii-sim", version, about)]
struct Args {
    /// Open a pseudo-terminal; its path is printed as the first line: `pty <path>`.
    #[arg(long, conflicts_with = "port")]
    pty: bool,
    /// Use this serial port instead (null-modem cable to the host).
    #[arg(long)]
    port: Option<String>,
    /// Line speed (default: the profile's).
    #[arg(long)]
    baud: Option<u32>,
    /// System configuration file (the embedded default otherwise).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Stop after this many seconds (ALTER ended cleanly first).
    #[arg(long)]
    duration_s: Option<f64>,
    /// When ALTER starts: link-up or terminal-command.
    #[arg(long, value_parser = ["link-up", "terminal-command"])]
    start: Option<String>,
    /// Who keeps the 28 ms clock: controller or host.
    #[arg(long, value_parser = ["controller", "host"])]
    timing_master: Option<String>,
    /// Correction frame: world or tool.
    #[arg(long, value_parser = ["world", "tool"])]
    frame: Option<String>,
    /// Cumulative corrections (true) or not (false).
    #[arg(long)]
    cumulative: Option<bool>,
    /// Deadline margin, milliseconds.
    #[arg(long)]
    margin_ms: Option<f64>,
    /// What a missed cycle does: hold or zero.
    #[arg(long, value_parser = ["hold", "zero"])]
    miss_policy: Option<String>,
    /// Consecutive misses that end ALTER.
    #[arg(long)]
    max_misses: Option<u32>,
    /// Nominal path: a straight move of dx,dy,dz millimetres (world frame) once ALTER starts.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    move_mm: Vec<f64>,
    /// Duration of the straight move, seconds.
    #[arg(long)]
    move_duration_s: Option<f64>,
    /// Do not model time on the wire.
    #[arg(long)]
    no_wire_model: bool,
    /// Probability that a byte sent is corrupted.
    #[arg(long)]
    corrupt: Option<f64>,
    /// Probability that a byte sent is dropped.
    #[arg(long)]
    drop: Option<f64>,
    /// Extra delay of every byte sent, milliseconds.
    #[arg(long)]
    delay_ms: Option<f64>,
    /// ALTER ticks at which the controller stalls (comma separated).
    #[arg(long, value_delimiter = ',')]
    stall_at: Vec<u32>,
    /// Ticks each stall lasts.
    #[arg(long)]
    stall_ticks: Option<u32>,
    /// ALTER ticks at which the link is restarted (comma separated).
    #[arg(long, value_delimiter = ',')]
    restart_at: Vec<u32>,
    /// Probability that a message sent is cut short.
    #[arg(long)]
    truncate: Option<f64>,
    /// Probability that a data message sent is sent twice.
    #[arg(long)]
    duplicate: Option<f64>,
    /// Probability that a data message sent is held back and sent after the next one.
    #[arg(long)]
    reorder: Option<f64>,
    /// ALTER ticks at which the next message from the host is damaged on arrival, so the
    /// controller NAKs it (comma separated).
    #[arg(long, value_delimiter = ',')]
    nak_at: Vec<u32>,
    /// ALTER ticks at which the line goes silent: nothing sent arrives (comma separated).
    #[arg(long, value_delimiter = ',')]
    silent_at: Vec<u32>,
    /// Ticks each silence lasts.
    #[arg(long)]
    silent_ticks: Option<u32>,
    /// ALTER ticks at which the port disappears: the line is closed, the host's side hung up
    /// (comma separated).
    #[arg(long, value_delimiter = ',')]
    hangup_at: Vec<u32>,
    /// Ticks until the port comes back (a new pseudo-terminal, or the same serial port reopened).
    #[arg(long)]
    hangup_ticks: Option<u32>,
    /// Seed of the fault generator (default: `simulator.faults.seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Joint angles the arm starts at, degrees, J1..J6 (default: `simulator.start_joints_deg`).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "J1,..,J6"
    )]
    start_pose: Vec<f64>,
    /// The arm's actual pose drifts from its commanded one at this rate, world axes, mm/s
    /// (default: `simulator.drift_mm_per_s`).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "X,Y,Z"
    )]
    drift_mm_per_s: Vec<f64>,
    /// Dead time from a correction's arrival to the arm following it, beyond the paper's
    /// one-tick model, milliseconds (default: `simulator.alter_delay_ms`; 100 is pessimistic).
    #[arg(long)]
    alter_delay_ms: Option<f64>,
    /// Do not publish the robot state over iceoryx2.
    #[arg(long)]
    no_ipc: bool,
    /// Fail when the robot-state service cannot be opened (default: a notice, and no publishing).
    #[arg(long, conflicts_with = "no_ipc")]
    require_ipc: bool,
    /// Do not ask for SCHED_FIFO, memory locking or pinning.
    #[arg(long)]
    no_rt: bool,
    /// Write a record of every ALTER tick here (CSV, `servo_report::SimTick`): the tick's
    /// wake-up lateness, when the request left, when the reply arrived, the outcome and the
    /// faults injected.
    #[arg(long)]
    ticks_csv: Option<PathBuf>,
    /// Write the end-of-run counters here as JSON (`servo_report::SimulatorSummary`), besides
    /// printing them.
    #[arg(long)]
    summary: Option<PathBuf>,
}

fn settings(args: &Args) -> Result<(SystemConfig, SimSettings)> {
    let cfg = SystemConfig::load(args.config.as_deref())?;
    let mut p = cfg.link.profile.clone();
    let mut sim = cfg.simulator.clone();
    if let Some(b) = args.baud {
        p.baud = b;
    }
    if let Some(s) = &args.start {
        p.start = if s == "link-up" {
            AlterStart::LinkUp
        } else {
            AlterStart::TerminalCommand
        };
    }
    if let Some(s) = &args.timing_master {
        p.timing_master = if s == "host" {
            TimingMaster::Host
        } else {
            TimingMaster::Controller
        };
    }
    if let Some(s) = &args.frame {
        p.frame = if s == "tool" {
            AlterFrame::Tool
        } else {
            AlterFrame::World
        };
    }
    if let Some(c) = args.cumulative {
        p.cumulative = c;
    }
    if let Some(m) = args.margin_ms {
        p.deadline_margin_ms = m;
    }
    if let Some(m) = &args.miss_policy {
        p.miss_policy = if m == "zero" {
            MissPolicy::Zero
        } else {
            MissPolicy::Hold
        };
    }
    if let Some(m) = args.max_misses {
        p.max_consecutive_misses = m;
    }
    if !args.move_mm.is_empty() {
        let m: [f64; 3] = args
            .move_mm
            .clone()
            .try_into()
            .map_err(|_| anyhow::anyhow!("--move-mm needs 3 numbers (dx,dy,dz)"))?;
        sim.move_m = m.map(|v| v * 1e-3);
    }
    if !args.start_pose.is_empty() {
        sim.start_joints_deg = args.start_pose.clone().try_into().map_err(|_| {
            anyhow::anyhow!("--start-pose needs 6 joint angles in degrees (J1,..,J6)")
        })?;
    }
    if !args.drift_mm_per_s.is_empty() {
        sim.drift_mm_per_s = args
            .drift_mm_per_s
            .clone()
            .try_into()
            .map_err(|_| anyhow::anyhow!("--drift-mm-per-s needs 3 numbers (x,y,z mm/s)"))?;
    }
    if let Some(d) = args.alter_delay_ms {
        sim.alter_delay_ms = d;
    }
    if let Some(d) = args.move_duration_s {
        sim.move_duration_s = d;
    }
    if args.no_wire_model {
        sim.model_wire_time = false;
    }
    let f = &mut sim.faults;
    if let Some(x) = args.corrupt {
        f.corrupt_byte_probability = x;
    }
    if let Some(x) = args.drop {
        f.drop_byte_probability = x;
    }
    if let Some(x) = args.delay_ms {
        f.delay_ms = x;
    }
    if !args.stall_at.is_empty() {
        f.stall_at_ticks = args.stall_at.clone();
    }
    if let Some(x) = args.stall_ticks {
        f.stall_ticks = x;
    }
    if !args.restart_at.is_empty() {
        f.restart_at_ticks = args.restart_at.clone();
    }
    if let Some(x) = args.truncate {
        f.truncate_message_probability = x;
    }
    if let Some(x) = args.duplicate {
        f.duplicate_message_probability = x;
    }
    if let Some(x) = args.reorder {
        f.reorder_message_probability = x;
    }
    if !args.nak_at.is_empty() {
        f.nak_at_ticks = args.nak_at.clone();
    }
    if !args.silent_at.is_empty() {
        f.silent_at_ticks = args.silent_at.clone();
    }
    if let Some(x) = args.silent_ticks {
        f.silent_ticks = x;
    }
    if !args.hangup_at.is_empty() {
        f.hangup_at_ticks = args.hangup_at.clone();
    }
    if let Some(x) = args.hangup_ticks {
        f.hangup_ticks = x;
    }
    // Flags go through the same validation as the file.
    let mut check = cfg.clone();
    check.link.profile = p.clone();
    check.simulator = sim.clone();
    let text = check.to_toml();
    SystemConfig::from_toml_str(&text, "command line")
        .context("invalid setting on the command line")?;
    if p.tool != servo_config::pose::PoseSpec::default() {
        bail!(
            "link.profile.tool: valii-sim models VAL's TOOL NULL only (WHERE prints the wrist centre); got {:?}",
            p.tool
        );
    }
    let seed = args.seed.unwrap_or(sim.faults.seed);
    let watched = cfg.safety.clone();
    Ok((
        cfg,
        SimSettings {
            profile: p,
            sim,
            watched,
            seed,
        },
    ))
}

enum Line {
    Pty(valii_sim::pty::Pty),
    Port(serialport::TTYPort),
}

impl Line {
    fn fd(&self) -> i32 {
        match self {
            Line::Pty(p) => p.master.as_raw_fd(),
            Line::Port(p) => p.as_raw_fd(),
        }
    }
}

/// Opens the line: a new pseudo-terminal (its path printed as `pty <path>`) or the serial port.
fn open_line(args: &Args, baud: u32) -> Result<Line> {
    if args.pty {
        let pty = valii_sim::pty::open_pty().context("cannot open a pseudo-terminal")?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "pty {}", pty.path)?;
        out.flush()?;
        Ok(Line::Pty(pty))
    } else if let Some(port) = &args.port {
        let p = serialport::new(port, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .open_native()
            .with_context(|| format!("cannot open serial port {port} at {baud} baud"))?;
        let fd = p.as_raw_fd();
        // SAFETY: valid descriptor owned by `p`.
        unsafe {
            let fl = libc::fcntl(fd, libc::F_GETFL);
            libc::fcntl(fd, libc::F_SETFL, fl | libc::O_NONBLOCK);
        }
        Ok(Line::Port(p))
    } else {
        bail!("give --pty or --port PATH");
    }
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("valii-sim: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<()> {
    let args = Args::parse();
    let (cfg, s) = settings(&args)?;
    let mut line = Some(open_line(&args, s.profile.baud)?);
    let mut fd = line.as_ref().map_or(-1, Line::fd);

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }

    // The robot state is for the synthetic camera: without iceoryx2 the link still works, so a
    // failure here is a notice, not the end (`--require-ipc` makes it an error).
    let publisher = if args.no_ipc {
        None
    } else {
        let open = || -> Result<_> {
            let node = servo_messages::ipc::node("valii-sim")?;
            let svc = servo_messages::ipc::robot_state(&node, &cfg.system.service_prefix)?;
            // One publisher per service: refused when another simulator publishes on it.
            let publ = servo_messages::ipc::publisher(&svc)?;
            Ok((node, svc, publ))
        };
        match open() {
            Ok(p) => Some(p),
            Err(e) if !args.require_ipc => {
                eprintln!("valii-sim: notice: not publishing the robot state: {e:#}");
                None
            }
            Err(e) => return Err(e),
        }
    };

    let mut sim = Valii::new(&s).map_err(|e| anyhow::anyhow!("simulator.start_joints_deg: {e}"))?;
    let mut ticks_out = match &args.ticks_csv {
        Some(p) => Some(
            servo_report::SimTickWriter::create(p)
                .with_context(|| format!("--ticks-csv: cannot create {}", p.display()))?,
        ),
        None => None,
    };
    if !args.no_rt {
        match cfg.processes.simulator.rt_setup().apply() {
            Ok(r) if !r.complete() => eprintln!(
                "valii-sim: notice: running without {}",
                r.refusals.join(", ")
            ),
            Ok(_) => {}
            Err(e) => {
                eprintln!("valii-sim: notice: real-time setup refused ({e}); running without it")
            }
        }
    }
    // The loop sleeps in ppoll: without this the kernel may add 50 us of timer slack.
    // SAFETY: prctl with an integer argument.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
    let tick_ns = (s.profile.tick_ms * 1e6) as u64;
    let mut hist = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).context("histogram")?;
    let mut overruns = 0u64;
    let mut out = vec![0u8; 8192];
    let mut out_len = 0usize;
    let mut rx = [0u8; 1024];
    let t0 = monotonic_ns();
    sim.start(t0);
    let mut next_tick = t0 + tick_ns;
    let end_at = args.duration_s.map(|d| t0 + (d * 1e9) as u64);
    let mut ending: Option<u64> = None;
    loop {
        let now = monotonic_ns();
        if now >= next_tick {
            let _ = hist.record((now - next_tick).max(1));
            sim.woke(now);
            sim.tick(next_tick);
            if let Some((_, _, publ)) = &publisher {
                let arm = sim.arm();
                let state = servo_messages::RobotStateV1 {
                    tick: sim.counters().ticks,
                    time_ns: next_tick,
                    commanded: servo_messages::PoseV1::from(&arm.commanded()),
                    measured: servo_messages::PoseV1::from(&arm.measured()),
                    alter_on: u32::from(sim.phase() == valii_sim::AlterPhase::On),
                    consecutive_misses: u32::from(sim.consecutive_misses()),
                };
                let _ = publ.send_copy(state);
            }
            next_tick += tick_ns;
            while next_tick <= now {
                next_tick += tick_ns;
                overruns += 1;
            }
        }
        // A fault took the port away, or gave it back.
        if !sim.port_present() && line.is_some() {
            line = None;
            fd = -1;
            out_len = 0;
        } else if sim.port_present() && line.is_none() {
            line = Some(open_line(&args, s.profile.baud)?);
            fd = line.as_ref().map_or(-1, Line::fd);
            sim.reconnect(now);
        }
        sim.service(now);
        if line.is_none() {
            // Nothing reaches a missing port: what the wire delivers is lost.
            let _ = sim.take_output(now, &mut out);
            out_len = 0;
        }
        if out_len < out.len() {
            out_len += sim.take_output(now, &mut out[out_len..]);
        }
        if out_len > 0 {
            // SAFETY: valid buffer and descriptor.
            let n = unsafe { libc::write(fd, out.as_ptr().cast(), out_len) };
            if n > 0 {
                out.copy_within(n as usize..out_len, 0);
                out_len -= n as usize;
                sim.output_written(monotonic_ns());
            }
        }
        if let Some(w) = ticks_out.as_mut() {
            while let Some(r) = sim.take_tick_record() {
                w.write(&r).context("--ticks-csv: write")?;
            }
        }
        let stopping = stop.load(Ordering::Relaxed) || end_at.is_some_and(|e| now >= e);
        if stopping && ending.is_none() {
            sim.end_clean(now);
            ending = Some(now + 100_000_000);
        }
        if let Some(e) = ending
            && now >= e
        {
            break;
        }
        let wake = next_tick
            .min(sim.next_wakeup())
            .min(ending.unwrap_or(u64::MAX));
        let now = monotonic_ns();
        if wake > now {
            let wait = wake - now;
            let ts = libc::timespec {
                tv_sec: (wait / 1_000_000_000) as libc::time_t,
                tv_nsec: (wait % 1_000_000_000) as libc::c_long,
            };
            let mut pfd = libc::pollfd {
                fd,
                events: libc::POLLIN,
                revents: 0,
            };
            if out_len > 0 {
                pfd.events |= libc::POLLOUT;
            }
            // SAFETY: one valid pollfd and timespec.
            let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
            if r > 0 && pfd.revents & libc::POLLIN != 0 {
                // SAFETY: valid buffer and descriptor.
                let n = unsafe { libc::read(fd, rx.as_mut_ptr().cast(), rx.len()) };
                if n > 0 {
                    sim.on_bytes(monotonic_ns(), &rx[..n as usize]);
                }
            }
        }
    }
    sim.finish_records();
    if let Some(w) = ticks_out.as_mut() {
        while let Some(r) = sim.take_tick_record() {
            w.write(&r).context("--ticks-csv: write")?;
        }
        w.flush().context("--ticks-csv: flush")?;
        if sim.records_dropped() > 0 {
            eprintln!(
                "valii-sim: warning: {} tick records dropped (the loop fell behind)",
                sim.records_dropped()
            );
        }
    }
    let c = sim.counters();
    let l = sim.link_counters();
    let us = |v: u64| v as f64 / 1000.0;
    let mut o = std::io::stdout().lock();
    writeln!(
        o,
        "tick wake-up latency: p50 {:.1} us, p99 {:.1} us, max {:.1} us over {} ticks ({} overruns)",
        us(hist.value_at_quantile(0.5)),
        us(hist.value_at_quantile(0.99)),
        us(hist.max()),
        hist.len(),
        overruns
    )?;
    writeln!(
        o,
        "alter: starts {} ends {} requests {} applied {} missed {} late {} clipped {} alt_err {} stalled {}",
        c.alter_starts,
        c.alter_ends,
        c.requests,
        c.applied,
        c.missed,
        c.late,
        c.clipped,
        c.alt_err_sent,
        c.stalled_ticks
    )?;
    writeln!(
        o,
        "link: crc_errors {} resyncs {} naks_sent {} naks_received {} retransmits {} restarts {} duplicates {} out_of_sequence {} reps_sent {} acks_sent {}",
        l.crc_errors(),
        l.decoder.resyncs,
        l.naks_sent,
        l.naks_received,
        l.retransmits,
        l.link_restarts,
        l.duplicates,
        l.out_of_sequence,
        l.reps_sent,
        l.acks_sent
    )?;
    let f = sim.fault_counters();
    writeln!(
        o,
        "faults: corrupted_bytes {} dropped_bytes {} truncated {} duplicated {} reordered {} silenced_messages {} naks_forced {} silences {} silent_ticks {} hangups {} port_gone_ticks {} reconnects {} stalls {} restarts {}",
        f.corrupted_bytes,
        f.dropped_bytes,
        f.messages.truncated,
        f.messages.duplicated,
        f.messages.reordered,
        f.messages.silenced,
        f.naks_forced,
        f.silences,
        f.silent_ticks,
        f.hangups,
        f.port_gone_ticks,
        f.reconnects,
        f.stalls,
        f.restarts
    )?;
    o.flush()?;
    if let Some(p) = &args.summary {
        let summary = servo_report::SimulatorSummary {
            wake_up: servo_report::summary::WakeUp {
                p50_us: us(hist.value_at_quantile(0.5)),
                p99_us: us(hist.value_at_quantile(0.99)),
                max_us: us(hist.max()),
                ticks: hist.len(),
                overruns,
            },
            alter: servo_report::summary::SimAlterCounters {
                starts: c.alter_starts,
                ends: c.alter_ends,
                requests: c.requests,
                applied: c.applied,
                missed: c.missed,
                late: c.late,
                clipped: c.clipped,
                alt_err: c.alt_err_sent,
                stalled: c.stalled_ticks,
                terminal_commands: c.terminal_commands,
            },
            link: servo_report::summary::SimLinkCounters {
                crc_errors: l.crc_errors(),
                resyncs: l.decoder.resyncs,
                naks_sent: l.naks_sent,
                naks_received: l.naks_received,
                retransmits: l.retransmits,
                restarts: l.link_restarts,
                duplicates: l.duplicates,
                out_of_sequence: l.out_of_sequence,
                reps_sent: l.reps_sent,
                acks_sent: l.acks_sent,
            },
            faults: servo_report::summary::SimFaultCounters {
                corrupted_bytes: f.corrupted_bytes,
                dropped_bytes: f.dropped_bytes,
                truncated: f.messages.truncated,
                duplicated: f.messages.duplicated,
                reordered: f.messages.reordered,
                silenced_messages: f.messages.silenced,
                naks_forced: f.naks_forced,
                silences: f.silences,
                silent_ticks: f.silent_ticks,
                hangups: f.hangups,
                port_gone_ticks: f.port_gone_ticks,
                reconnects: f.reconnects,
                stalls: f.stalls,
                restarts: f.restarts,
            },
            tick_records_dropped: sim.records_dropped(),
            arm: servo_report::summary::SimArmCounters {
                joint_limit_violations: c.joint_limit_violations,
                min_abs_theta5_deg: c.min_abs_theta5_mdeg.map(|m| m as f64 * 1e-3),
                ticks_past_joint_limits: c.ticks_past_joint_limits,
                ticks_in_singularity: c.ticks_in_singularity,
                ticks_outside_workspace: c.ticks_outside_workspace,
            },
        };
        servo_report::write_json(p, &summary)
            .with_context(|| format!("--summary: writing {}", p.display()))?;
    }
    drop(line);
    Ok(())
}
