//! `servo jitter --udp ADDR:PORT`: the period of the requests a KUKA RSI controller (or
//! `rsi-sim`) sends over UDP, and its jitter; with `link.robot = "abb-egm"`, those of an ABB
//! EGM controller (or `egm-sim`). RSI stops when its requests go unanswered for the ETHERNET
//! object's Timeout, EGM after its comm timeout, so this listener answers each request: each
//! `<Rob>` with a zero correction and its IPOC echoed (servo-rsi's `UdpHost`, as `servo link
//! --robot kuka-rsi` does), each `EgmRobot` with the first one's feedBack pose as the target
//! (servo-egm's `UdpHost`): run it with the arm still. Each request is stamped on
//! CLOCK_MONOTONIC when its read returns; periods and their deviation from the cycle
//! (`link.rsi.cycle_ms`, `link.egm.cycle_ms`) go into two HdrHistograms; cycles missing from
//! the IPOC (seqno) sequence are counted.

use std::{net::SocketAddr, process::ExitCode};

use anyhow::Context;
use servo_config::SystemConfig;
use servo_config::link::Robot;
use servo_rsi::HostConfig;
use servo_rt::monotonic_ns;

use super::JitterArgs;

/// The host of the controller measured (one, made once: the size difference does not matter).
#[allow(clippy::large_enum_variant)]
enum Listener {
    Rsi(servo_rsi::UdpHost),
    /// With the target every reply holds (the first feedBack pose).
    Egm(servo_egm::UdpHost, Option<servo_egm::PoseTarget>),
}

impl Listener {
    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        match self {
            Self::Rsi(h) => h.local_addr(),
            Self::Egm(h, _) => h.local_addr(),
        }
    }

    /// The next request, answered: when it came and its place in the sequence (IPOC, seqno).
    fn next(&mut self, deadline_ns: u64) -> Result<Option<(u64, u64)>, String> {
        match self {
            Self::Rsi(h) => match h.recv(deadline_ns) {
                Ok(Some(req)) => {
                    let _ = h.reply(&[0.0; 6]);
                    Ok(Some((req.received_ns, req.rob.ipoc)))
                }
                Ok(None) => Ok(None),
                Err(e) => Err(e.to_string()),
            },
            Self::Egm(h, target) => match h.recv(deadline_ns) {
                Ok(Some(req)) => {
                    if target.is_none() {
                        *target = req
                            .robot
                            .feedback_pose()
                            .map(|(p, q)| servo_egm::PoseTarget {
                                pos_mm: *p,
                                orient: *q,
                            });
                    }
                    if let Some(t) = target {
                        let _ = h.reply_pose(t, None);
                    }
                    Ok(Some((req.received_ns, u64::from(req.seqno))))
                }
                Ok(None) => Ok(None),
                Err(e) => Err(e.to_string()),
            },
        }
    }

    /// The controller's own count of late replies (RSI's `Delay`; EGM has none).
    fn controller_late(&self) -> Option<u64> {
        match self {
            Self::Rsi(h) => Some(h.host_counters().controller_late_since_start()),
            Self::Egm(..) => None,
        }
    }
}

pub fn run(addr: &str, args: &JitterArgs, cfg: &SystemConfig) -> anyhow::Result<ExitCode> {
    let listen: SocketAddr = addr
        .strip_prefix("udp:")
        .unwrap_or(addr)
        .parse()
        .with_context(|| format!("--udp {addr:?}: expected ADDR:PORT, e.g. 0.0.0.0:49152"))?;
    let egm = cfg.link.robot == Robot::AbbEgm;
    let r = &cfg.link.rsi;
    let (mut host, cycle_ms, step, what) = if egm {
        let h = servo_egm::UdpHost::bind(listen)?;
        (Listener::Egm(h, None), cfg.link.egm.cycle_ms, 1, "EGM")
    } else {
        let config = HostConfig::cartesian_of(&r.sen_type, r.cycle_ms, r.ipoc_step())?;
        let h = servo_rsi::UdpHost::bind(listen, config)?;
        (Listener::Rsi(h), r.cycle_ms, r.ipoc_step().max(1), "RSI")
    };
    let tick_ns = u64::from(cycle_ms) * 1_000_000;
    eprintln!(
        "servo jitter: listening on udp:{} for {what} requests ({cycle_ms} ms cycle), answering each{}",
        host.local_addr()?,
        if egm {
            " with the first pose as the target"
        } else {
            " with a zero correction"
        }
    );
    let super::PeriodLog {
        period,
        deviation,
        mut sink,
        mut logger,
    } = super::period_log(
        args,
        format!("servo jitter --udp {addr}, {what}, cycle {cycle_ms} ms"),
    )?;
    super::place_listener(args, cfg)?;
    let end = monotonic_ns() + (args.duration_s * 1e9) as u64;
    let mut last: Option<(u64, u64)> = None;
    let (mut requests, mut skipped, mut errors) = (0u64, 0u64, 0u64);
    while monotonic_ns() < end {
        match host.next(monotonic_ns() + 50_000_000) {
            Ok(Some((t, seq))) => {
                requests += 1;
                if let Some((t0, seq0)) = last {
                    // EGM's seqno wraps at 2^32.
                    let d = if egm {
                        u64::from((seq as u32).wrapping_sub(seq0 as u32))
                    } else {
                        seq.saturating_sub(seq0)
                    };
                    let cycles = (d / step).max(1);
                    skipped += cycles - 1;
                    let per = t.saturating_sub(t0) / cycles;
                    sink.record(period, per);
                    sink.record(deviation, per.abs_diff(tick_ns));
                }
                last = Some((t, seq));
            }
            Ok(None) => {}
            Err(e) => {
                errors += 1;
                if errors <= 3 {
                    eprintln!("servo jitter: {e}");
                }
            }
        }
        logger.poll()?;
    }
    let _ = servo_rt::set_normal();
    let late = host.controller_late();
    let (p, d) = super::finish_periods(logger)?;
    let us = |ns: f64| (ns / 1000.0 * 1000.0).round() / 1000.0;
    if args.json {
        let v = serde_json::json!({
            "udp": addr,
            "robot": what,
            "cycle_ms": cycle_ms,
            "requests": requests,
            "periods": p.count,
            "period_min_us": us(p.min as f64),
            "period_avg_us": us(p.mean),
            "period_p50_us": us(p.p50 as f64),
            "period_p99_us": us(p.p99 as f64),
            "period_max_us": us(p.max as f64),
            "jitter_p50_us": us(d.p50 as f64),
            "jitter_p99_us": us(d.p99 as f64),
            "jitter_p999_us": us(d.p999 as f64),
            "jitter_max_us": us(d.max as f64),
            "skipped_cycles": skipped,
            "controller_late": late,
            "errors": errors,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "servo jitter --udp {addr}: {what}, {requests} requests, {} periods (cycle {cycle_ms} ms), {skipped} skipped cycles, {}, {errors} errors",
            p.count,
            match late {
                Some(l) => format!("{l} counted late by the controller"),
                None => "no late count from the controller (EGM keeps none)".to_string(),
            }
        );
        super::print_periods([("period", &p), ("|period - cycle|", &d)]);
        if requests == 0 && egm {
            println!(
                "no EGM request came: is EGMRunPose running, and the UCdevice's remote address and port this address?"
            );
        } else if requests == 0 {
            println!(
                "no RSI request came: is the controller's ETHERNET object sending here (IP_NUMBER, PORT)?"
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
