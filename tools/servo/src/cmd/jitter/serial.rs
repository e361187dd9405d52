//! `servo jitter --serial PATH`: the period of the requests a VAL II (or valii-sim) sends on a
//! live link, and its jitter, measured without answering them (a passive listener; put it on
//! a tap of the line, or on the port before the host starts).
//!
//! Every DDCMP data message carrying an `ALT_REQ` is timestamped on CLOCK_MONOTONIC when the
//! read that completed it returns (so the USB adapter's latency timer is part of the figure,
//! as it is for the control process). Periods and their deviation from the profile's tick go
//! into two HdrHistograms; ticks skipped in the request numbering are counted. Other messages
//! (STRT, control messages) are counted and, when no request arrives at all, their period is
//! reported instead.

use std::{io::Read, path::Path, process::ExitCode, time::Duration};

use anyhow::Context;
use servo_config::SystemConfig;
use servo_latency::MetricSummary;
use servo_link::{
    alter::{self, AppMsg},
    decoder::{Decoded, Decoder},
};
use servo_rt::monotonic_ns;

use super::JitterArgs;

/// What a listening run saw.
#[derive(Debug, Clone)]
pub struct SerialResult {
    pub period: MetricSummary,
    pub deviation: MetricSummary,
    pub requests: u64,
    pub other_messages: u64,
    pub skipped_ticks: u64,
    pub tick_ms: f64,
    pub bad_frames: u64,
}

pub fn run(path: &Path, args: &JitterArgs, cfg: &SystemConfig) -> anyhow::Result<ExitCode> {
    let baud = args.baud.unwrap_or(cfg.link.profile.baud);
    let tick_ns = (cfg.link.profile.tick_ms * 1e6) as u64;
    let r = listen(path, baud, tick_ns, args, cfg)?;
    if args.json {
        let us = |ns: f64| (ns / 1000.0 * 1000.0).round() / 1000.0;
        let v = serde_json::json!({
            "port": path.display().to_string(),
            "tick_ms": r.tick_ms,
            "requests": r.requests,
            "periods": r.period.count,
            "period_min_us": us(r.period.min as f64),
            "period_avg_us": us(r.period.mean),
            "period_p50_us": us(r.period.p50 as f64),
            "period_p99_us": us(r.period.p99 as f64),
            "period_max_us": us(r.period.max as f64),
            "jitter_p50_us": us(r.deviation.p50 as f64),
            "jitter_p99_us": us(r.deviation.p99 as f64),
            "jitter_p999_us": us(r.deviation.p999 as f64),
            "jitter_max_us": us(r.deviation.max as f64),
            "skipped_ticks": r.skipped_ticks,
            "other_messages": r.other_messages,
            "bad_frames": r.bad_frames,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let p = &r.period;
        let d = &r.deviation;
        println!(
            "servo jitter --serial {}: {} requests, {} periods (tick {} ms), {} skipped ticks, {} other messages, {} bad frames",
            path.display(),
            r.requests,
            p.count,
            r.tick_ms,
            r.skipped_ticks,
            r.other_messages,
            r.bad_frames
        );
        let first = if r.requests == 0 {
            "control period"
        } else {
            "period"
        };
        super::print_periods([(first, p), ("|period - tick|", d)]);
        if r.requests == 0 {
            println!(
                "no ALT_REQ seen: is the VAL II running the ALTER program, and the link started by a host?"
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Listen on `path` for `args.duration_s`.
pub fn listen(
    path: &Path,
    baud: u32,
    tick_ns: u64,
    args: &JitterArgs,
    cfg: &SystemConfig,
) -> anyhow::Result<SerialResult> {
    let mut port = serialport::new(path.to_string_lossy(), baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(Duration::from_millis(20))
        .open_native()
        .with_context(|| format!("--serial {}: opening at {baud} baud", path.display()))?;

    let super::PeriodLog {
        period,
        deviation,
        mut sink,
        mut logger,
    } = super::period_log(
        args,
        format!(
            "servo jitter --serial {} at {baud} baud, tick {} ms",
            path.display(),
            tick_ns as f64 / 1e6
        ),
    )?;
    super::place_listener(args, cfg)?;

    let mut decoder = Decoder::new();
    let mut buf = [0u8; 512];
    let end = monotonic_ns() + (args.duration_s * 1e9) as u64;
    let (mut requests, mut others, mut skipped) = (0u64, 0u64, 0u64);
    let mut last_req: Option<(u64, u16)> = None;
    let mut last_other: Option<u64> = None;
    let mut other_periods = 0u64;
    while monotonic_ns() < end {
        let n = match port.read(&mut buf) {
            Ok(n) => n,
            Err(e)
                if e.kind() == std::io::ErrorKind::TimedOut
                    || e.kind() == std::io::ErrorKind::WouldBlock =>
            {
                0
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => 0,
            Err(e) => {
                return Err(e).with_context(|| format!("--serial {}: reading", path.display()));
            }
        };
        let t = monotonic_ns();
        decoder.feed(&buf[..n], |d| match d {
            Decoded::Data { payload, .. } => match alter::decode(payload) {
                Ok(AppMsg::Req(req)) => {
                    requests += 1;
                    if let Some((t0, tick0)) = last_req {
                        let dt = t - t0;
                        let gap = req.tick.wrapping_sub(tick0);
                        if gap > 1 {
                            skipped += (gap - 1) as u64;
                        }
                        // A period spanning skipped ticks is divided evenly among them.
                        let per = dt / gap.max(1) as u64;
                        sink.record(period, per);
                        sink.record(deviation, per.abs_diff(tick_ns));
                    }
                    last_req = Some((t, req.tick));
                }
                _ => others += 1,
            },
            Decoded::Control(_) => {
                others += 1;
                if requests == 0 {
                    if let Some(t0) = last_other {
                        other_periods += 1;
                        sink.record(period, t - t0);
                        sink.record(deviation, (t - t0).abs_diff(tick_ns));
                    }
                    last_other = Some(t);
                }
            }
            _ => {}
        });
        logger.poll()?;
    }
    let _ = servo_rt::set_normal();
    let c = decoder.counters();
    let (period_s, deviation_s) = super::finish_periods(logger)?;
    if requests > 0 && other_periods > 0 {
        eprintln!(
            "servo jitter: {other_periods} periods between control messages were recorded before the first request"
        );
    }
    Ok(SerialResult {
        period: period_s,
        deviation: deviation_s,
        requests,
        other_messages: others,
        skipped_ticks: skipped,
        tick_ms: tick_ns as f64 / 1e6,
        bad_frames: c.header_crc_errors + c.data_crc_errors + c.too_long + c.header_format,
    })
}
