//! `servo link`: runs the ALTER host driver alone against a VAL II (or `valii-sim`), answering
//! every request with one constant correction and printing the counters once a second: the
//! check of cable and link before servoing a real arm, and the driver-vs-simulator soak
//! (`--duration-s 600 --check`). `--robot kuka-rsi` does the same for KUKA RSI over UDP
//! ([`rsi`]), `--robot abb-egm` for ABB EGM over UDP ([`egm`]), both through [`udp`]'s one
//! command for UDP robots.

pub mod egm;
pub mod rsi;
pub mod udp;
mod valii;

use valii::SimChild;

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use hdrhistogram::Histogram;
use servo_config::SystemConfig;
use servo_config::link::TimingMaster;
use servo_link::{Correction, Event, HostDriver, monotonic_ns};

#[derive(Debug, Args)]
pub struct LinkArgs {
    /// The controller: `valii` (ALTER over RS-232), `kuka-rsi` (XML over UDP) or `abb-egm`
    /// (protobuf over UDP); for those two `--port udp:ADDR:PORT` is where this host listens,
    /// `link.rsi.listen` / `link.egm.listen` by default.
    #[arg(long, default_value = "valii", value_parser = ["valii", "kuka-rsi", "abb-egm"])]
    pub robot: String,
    /// Serial port or pseudo-terminal of the VAL II (valii-sim prints `pty <path>`); with
    /// `--robot kuka-rsi` or `abb-egm`, `udp:ADDR:PORT` to listen on.
    #[arg(long)]
    pub port: Option<String>,
    /// Start `valii-sim --pty` (next to this executable, or on PATH) and use its pty: the
    /// one-command driver-vs-simulator soak. Its exit report is printed at the end.
    #[arg(long, conflicts_with = "port")]
    pub sim: bool,
    /// Extra argument for the simulator started by `--sim` (repeat: `--sim-arg=--max-misses=1000`).
    #[arg(long, allow_hyphen_values = true)]
    pub sim_arg: Vec<String>,
    /// Line speed (default: the profile's).
    #[arg(long)]
    pub baud: Option<u32>,
    /// Constant correction dx,dy,dz,rx,ry,rz in mm and degrees (rotation as an axis-angle
    /// vector), sent with every reply.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_values_t = [0.0; 6])]
    pub correction: Vec<f64>,
    /// System configuration file (the embedded default otherwise).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Stop after this many seconds (ALT_OFF first); run until Ctrl-C otherwise.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Send this terminal command once the link is up and print the answer (e.g. WHERE).
    #[arg(long)]
    pub terminal: Vec<String>,
    /// Exit non-zero unless: no missed reply, no CRC error, p99 of |request period - tick|
    /// under 1 ms (the soak target).
    #[arg(long)]
    pub check: bool,
    /// Do not print counters every second.
    #[arg(long)]
    pub quiet: bool,
    /// Run at normal priority (by default the driver takes `[processes.control]`: its core,
    /// SCHED_FIFO priority and locked memory, as the control process's real-time thread does).
    #[arg(long)]
    pub no_rt: bool,
    /// Record every byte on the line, both ways, with monotonic timestamps, into this pcapng
    /// file (Wireshark opens it; docs/ALTER.md, "Captures").
    #[arg(long)]
    pub dump: Option<std::path::PathBuf>,
    /// Replay a capture against the host's protocol core instead of opening a line: every
    /// controller byte fed at its time, every request answered with the captured correction,
    /// the replies compared with the captured ones.
    #[arg(long, conflicts_with_all = ["port", "sim", "dump"])]
    pub replay: Option<std::path::PathBuf>,
    /// With --replay: print `{"requests", "replies", "mismatches", ...}` as JSON.
    #[arg(long, requires = "replay")]
    pub json: bool,
}

pub fn run(a: LinkArgs) -> Result<ExitCode> {
    let cfg = SystemConfig::load(a.config.as_deref())?;
    if let Some(path) = &a.replay {
        return replay(path, &cfg, a.json);
    }
    if a.robot == "abb-egm" || a.robot == "kuka-rsi" {
        let korr: [f64; 6] = a.correction.as_slice().try_into().map_err(|_| {
            anyhow::anyhow!(
                "--correction: expected 6 values, got {}",
                a.correction.len()
            )
        })?;
        let run = udp::UdpRun {
            port: a.port.as_deref(),
            sim: a.sim,
            correction: korr,
            duration_s: a.duration_s,
            check: a.check,
            quiet: a.quiet,
            no_rt: a.no_rt,
        };
        return if a.robot == "abb-egm" {
            udp::run::<egm::Egm>(&cfg, &run)
        } else {
            udp::run::<rsi::Rsi>(&cfg, &run)
        };
    }
    if a.port.is_none() && !a.sim {
        anyhow::bail!("--port: the VAL II's serial port (or --sim) is needed");
    }
    let baud = a.baud.unwrap_or(cfg.link.profile.baud);
    let sim = if a.sim {
        Some(SimChild::spawn(
            baud,
            a.config.as_deref(),
            a.duration_s,
            &a.sim_arg,
        )?)
    } else {
        None
    };
    let port = match (&sim, &a.port) {
        (Some(s), _) => s.path.clone(),
        (None, Some(p)) => p.clone(),
        (None, None) => anyhow::bail!("give --port PATH or --sim"),
    };
    let code = drive(&a, &cfg, &port);
    if let Some(s) = sim {
        s.finish();
    }
    code
}

/// `servo link --replay FILE`: exit 0 only without a mismatch.
fn replay(path: &std::path::Path, cfg: &SystemConfig, json: bool) -> Result<ExitCode> {
    let capture = servo_link::capture::read(path)?;
    let r = servo_link::replay::replay(&capture, &cfg.link.profile);
    if json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "servo link --replay {}: {} requests, {} replies ({} in the capture), {} mismatches{}",
            path.display(),
            r.requests,
            r.replies,
            r.captured_replies,
            r.mismatches,
            r.first_mismatch
                .as_deref()
                .map(|m| format!("; first: {m}"))
                .unwrap_or_default()
        );
    }
    Ok(if r.mismatches == 0 && r.requests > 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The capture of `--dump`: the ring the driver records into and the file it is drained to.
struct Dump {
    rx: rtrb::Consumer<servo_link::capture::Chunk>,
    writer: servo_link::capture::CaptureWriter<std::io::BufWriter<std::fs::File>>,
}

impl Dump {
    fn start(path: &std::path::Path, d: &mut HostDriver) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("creating the capture {}", path.display()))?;
        let writer = servo_link::capture::CaptureWriter::new(
            std::io::BufWriter::new(file),
            &path.display().to_string(),
        )?;
        let (tap, rx) = servo_link::capture::tap(1 << 16);
        d.set_tap(tap);
        Ok(Self { rx, writer })
    }
}

fn drive(a: &LinkArgs, cfg: &SystemConfig, port: &str) -> Result<ExitCode> {
    let profile = cfg.link.profile.clone();
    let baud = a.baud.unwrap_or(profile.baud);
    let v: [f64; 6] = a
        .correction
        .clone()
        .try_into()
        .map_err(|_| anyhow::anyhow!("--correction needs 6 numbers"))?;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        anyhow::bail!("--correction component {} is not a finite number", i + 1);
    }
    let correction = Correction::from_mm_deg(v);
    let mut d = HostDriver::open_with_baud(port, baud, &profile)
        .with_context(|| format!("opening {port}"))?;
    let mut dump = match &a.dump {
        Some(p) => Some(Dump::start(p, &mut d)?),
        None => None,
    };
    if !a.no_rt {
        match cfg.processes.control.rt_setup().apply() {
            Ok(r) => eprintln!("servo link: real-time setup: {}", r.summary()),
            Err(e) => {
                eprintln!("servo link: notice: real-time setup refused ({e}); running without it")
            }
        }
    }
    let tick_ns = (profile.tick_ms * 1e6) as u64;
    let mut dev = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
    let start = monotonic_ns();
    let end = a.duration_s.map(|s| start + (s * 1e9) as u64);
    let mut next_print = start + 1_000_000_000;
    let mut last: Option<(u16, u64)> = None;
    let mut terminal_sent = false;
    let mut term = [0u8; 4096];
    let mut ended_off = false;
    let mut alter_ends = Vec::new();
    // Host-timed profile: the host streams ALT_DATA on its own clock once the link is up.
    let host_timed = profile.timing_master == TimingMaster::Host;
    let mut next_send: Option<u64> = None;
    println!(
        "servo link: {} at {} baud, correction {:?} (mm, deg)",
        port, baud, v
    );
    loop {
        let now = monotonic_ns();
        if let Some(e) = end
            && now >= e
            && !ended_off
        {
            let _ = d.end_alter();
            ended_off = true;
        }
        if ended_off && now >= end.unwrap_or(0) + 200_000_000 {
            break;
        }
        if let Some(t) = next_send
            && now >= t
            && !ended_off
        {
            let tick = d.next_own_tick();
            d.reply(tick, &correction)?;
            let mut n = t + tick_ns;
            while n <= now {
                n += tick_ns;
            }
            next_send = Some(n);
        }
        let deadline = next_send.unwrap_or(u64::MAX).min(next_print).min(
            end.map(|e| if ended_off { e + 200_000_000 } else { e })
                .unwrap_or(u64::MAX),
        );
        match d.poll(deadline)? {
            Event::Request {
                tick, received_ns, ..
            } => {
                // Once ALT_OFF is out, a request still on its way is left unanswered.
                if !ended_off {
                    d.reply(tick, &correction)?;
                }
                if let Some((t, at)) = last
                    && tick == t.wrapping_add(1)
                {
                    let period = received_ns.saturating_sub(at);
                    let _ = dev.record(period.abs_diff(tick_ns).max(1));
                }
                last = Some((tick, received_ns));
            }
            Event::LinkUp => {
                println!("link up");
                if host_timed {
                    next_send = Some(monotonic_ns() + tick_ns);
                }
                if !terminal_sent {
                    for cmd in &a.terminal {
                        d.send_terminal(format!("{cmd}\r").as_bytes())?;
                    }
                    terminal_sent = true;
                }
            }
            Event::LinkRestarted => {
                println!("link restarted");
                last = None;
            }
            Event::AlterEnded { code } => {
                println!("ALTER ended, code {code}");
                alter_ends.push(code);
                last = None;
            }
            Event::Terminal => {
                let n = d.read_terminal(&mut term);
                print!("{}", String::from_utf8_lossy(&term[..n]));
            }
            Event::Idle => {}
        }
        if let Some(dump) = dump.as_mut() {
            dump.writer.drain(&mut dump.rx)?;
        }
        if monotonic_ns() >= next_print {
            next_print += 1_000_000_000;
            if !a.quiet {
                let c = d.counters();
                println!(
                    "t={:.0}s requests {} replies {} late {} missed {} naks {}/{} crc {} resyncs {} restarts {}",
                    (monotonic_ns() - start) as f64 * 1e-9,
                    c.requests,
                    c.replies,
                    c.late_replies,
                    c.missed_reported,
                    c.naks_sent,
                    c.naks_received,
                    c.crc_errors,
                    c.resyncs,
                    c.link_restarts
                );
            }
        }
    }
    if let Some(mut dump) = dump {
        dump.writer.drain(&mut dump.rx)?;
        std::io::Write::flush(dump.writer.get_mut())?;
        println!(
            "capture: {} chunks in {}{}",
            dump.writer.chunks,
            a.dump
                .as_deref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            match d.tap_dropped() {
                0 => String::new(),
                n => format!(", {n} chunks lost to a full ring"),
            }
        );
    }
    let c = d.counters();
    let us = |v: u64| v as f64 / 1000.0;
    println!(
        "summary: {:.1} s, requests {} replies {} late {} missed {} crc_errors {} naks {}/{} resyncs {} restarts {} alter_ends {:?}",
        (monotonic_ns() - start) as f64 * 1e-9,
        c.requests,
        c.replies,
        c.late_replies,
        c.missed_reported,
        c.crc_errors,
        c.naks_sent,
        c.naks_received,
        c.resyncs,
        c.link_restarts,
        alter_ends
    );
    println!(
        "request period deviation from {} ms: p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us over {} periods",
        profile.tick_ms,
        us(dev.value_at_quantile(0.5)),
        us(dev.value_at_quantile(0.99)),
        us(dev.value_at_quantile(0.999)),
        us(dev.max()),
        dev.len()
    );
    if a.check {
        let ok = c.missed_reported == 0
            && c.crc_errors == 0
            && !dev.is_empty()
            && dev.value_at_quantile(0.99) < 1_000_000;
        println!("check: {}", if ok { "PASS" } else { "FAIL" });
        return Ok(if ok {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
    Ok(ExitCode::SUCCESS)
}
