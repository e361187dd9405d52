//! Measures the RSI host over UDP loopback: the simulator (`rsi_sim::run`, its own thread and
//! timer) at 4 ms against servo-rsi's `UdpHost` on another thread, for `--seconds`, then
//! prints the host's reply times, the late cycles, and the cause of each late one. With
//! `--cyclictest`, runs `cyclictest -q -m -t1 -p80 -i1000 -D<seconds>` over the same window
//! and prints its figures beside ours.
//!
//! ```text
//! cargo run --release -p rsi-sim --example loopback_latency -- --seconds 60 --cyclictest
//! ```
//!
//! Times, all CLOCK_MONOTONIC on the one machine: the simulator's send; the request's arrival
//! in the host's socket (the kernel's stamp); the host thread reading it; the host's reply
//! sent; the simulator reading the reply. A late cycle is put down to:
//! - ours: the host's processing (read to reply sent) took more than `--budget-us`;
//! - machine, host woke late: the request waited in the socket longest, or was superseded by
//!   the next one before the host thread read it;
//! - transport, request late: the request spent longest between send and arrival;
//! - transport or simulator, reply late: the reply left the host before the deadline but was
//!   not read by the simulator before its next send.
//!
//! A measuring command, not a test: nothing is asserted.

use std::collections::HashMap;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hdrhistogram::Histogram;
use rsi_sim::{CorrFrame, CorrMode, CycleRecord, Holdon, RunOptions, SendSet, SimConfig, Target};
use servo_rsi::{HostConfig, Pose, RateLimit, RsiCycle, SenConfig, UdpHost};

#[derive(Debug, Clone, Copy)]
struct HostRec {
    ipoc: u64,
    arrival_ns: Option<u64>,
    read_ns: u64,
    sent_ns: u64,
}

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn flag(name: &str) -> bool {
    std::env::args().any(|a| a == name)
}

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("bounds")
}

fn line(name: &str, h: &Histogram<u64>) {
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    println!(
        "  {name:<50} n {:>6}  p50 {:>8.1}  p99 {:>8.1}  p99.9 {:>8.1}  max {:>8.1} us",
        h.len(),
        us(0.5),
        us(0.99),
        us(0.999),
        h.max() as f64 / 1000.0
    );
}

/// The protocol's own cost per cycle, without sockets: `on_datagram` and `reply` on a recorded
/// `<Rob>`, 20 000 times (after the run, on this thread).
fn protocol_cost(cycle: RsiCycle) -> Histogram<u64> {
    let mut host = servo_rsi::RsiHost::new(HostConfig::cartesian(cycle)).expect("host");
    let mut msg = [0u8; 1024];
    let mut out = [0u8; 1024];
    let mut h = hist();
    for k in 0..20_000u64 {
        let rob = servo_rsi::RobMsg {
            ipoc: 4 * k,
            rist: Pose::from_array([500.0, 0.0, 800.0, 180.0, 0.0, 180.0]),
            rsol: Some(Pose::from_array([500.0, 0.0, 800.0, 180.0, 0.0, 180.0])),
            aipos: None,
            delay: Some(0),
        };
        let n = servo_rsi::write_rob(&rob, 4, &mut msg).expect("write");
        let t0 = servo_rt::monotonic_ns();
        let ok = host.on_datagram(t0, &msg[..n]).is_ok()
            && host
                .reply(&[0.01, 0.0, 0.0, 0.0, 0.0, 0.0], &mut out)
                .is_ok();
        let t1 = servo_rt::monotonic_ns();
        if ok {
            h.saturating_record((t1 - t0).max(1));
        }
    }
    h
}

fn main() -> anyhow::Result<()> {
    let seconds: f64 = arg("--seconds", 60.0);
    let cycle_ms: u32 = arg("--cycle-ms", 4);
    let budget_us: u64 = arg("--budget-us", 500);
    let fifo: i32 = arg("--fifo", 70);
    let cycle = RsiCycle::from_ms(cycle_ms)?;

    if let Err(e) = servo_rt::lock_memory() {
        println!("mlockall refused: {e}");
    }
    let cyclic = if flag("--cyclictest") {
        let secs = seconds.ceil() as u64 + 2;
        match Command::new("cyclictest")
            .args(["-q", "-m", "-t1", "-p80", "-i1000", &format!("-D{secs}")])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
        {
            Ok(c) => Some(c),
            Err(e) => {
                println!("cyclictest not started: {e}");
                None
            }
        }
    } else {
        None
    };

    let mut host = UdpHost::bind("127.0.0.1:0".parse()?, HostConfig::cartesian(cycle))?;
    host.set_kernel_stamps(true);
    let to = host.local_addr()?;
    let n_max = (seconds * 1000.0 / cycle_ms as f64) as usize + 1000;
    let done = Arc::new(AtomicBool::new(false));

    let host_done = Arc::clone(&done);
    let host_thread = std::thread::Builder::new()
        .name("rsi-host".into())
        .spawn(move || {
            let fifo_ok = servo_rt::set_fifo(fifo).is_ok();
            let mut recs = Vec::with_capacity(n_max);
            let korr = [0.01, 0.0, 0.0, 0.0, 0.0, 0.0];
            while !host_done.load(Ordering::Relaxed) {
                let deadline = servo_rt::monotonic_ns() + 200_000_000;
                let Ok(Some(req)) = host.recv(deadline) else {
                    continue;
                };
                let offset = servo_rt::clock::realtime_minus_monotonic_ns();
                let arrival_ns = host
                    .last_arrival()
                    .and_then(|a| u64::try_from(a.kernel_realtime_ns as i128 - offset).ok())
                    .filter(|&a| a <= req.received_ns);
                if host.reply(&korr).is_ok() {
                    let sent_ns = servo_rt::monotonic_ns();
                    if recs.len() < recs.capacity() {
                        recs.push(HostRec {
                            ipoc: req.rob.ipoc,
                            arrival_ns,
                            read_ns: req.received_ns,
                            sent_ns,
                        });
                    }
                }
            }
            (recs, host.host_counters(), fifo_ok)
        })?;

    let sim_done = Arc::clone(&done);
    let sim_thread = std::thread::Builder::new()
        .name("rsi-sim".into())
        .spawn(move || {
            let fifo_ok = servo_rt::set_fifo(fifo + 1).is_ok();
            let cfg = SimConfig {
                cycle,
                ipoc_start: 1000,
                ipoc_step: cycle.ipoc_step_ms(),
                timeout: u32::MAX,
                holdon: Holdon::Last,
                mode: CorrMode::Absolute,
                target: Target::Cartesian {
                    start: Pose::from_array([500.0, 0.0, 800.0, 180.0, 0.0, 180.0]),
                    frame: CorrFrame::Base,
                },
                limit: RateLimit {
                    mm_per_s: 250.0,
                    deg_per_s: 25.0,
                },
                bounds: None,
                sen: SenConfig::imfree_cartesian(),
                precision: 4,
                send: SendSet::default(),
            };
            let opts = RunOptions {
                bind: "127.0.0.1:0".parse().expect("addr"),
                to,
                duration: Some(Duration::from_secs_f64(seconds)),
            };
            let mut recs: Vec<CycleRecord> = Vec::with_capacity(n_max);
            let stop = AtomicBool::new(false);
            let s = rsi_sim::run(cfg, &opts, &stop, &mut |r| {
                if recs.len() < recs.capacity() {
                    recs.push(*r);
                }
            });
            sim_done.store(true, Ordering::Relaxed);
            (s, recs, fifo_ok)
        })?;

    let (summary, sim_recs, sim_fifo) = sim_thread.join().expect("sim thread");
    let protocol = protocol_cost(cycle);
    let summary = summary?;
    let (host_recs, counters, host_fifo) = host_thread.join().expect("host thread");

    let by_ipoc: HashMap<u64, HostRec> = host_recs.iter().map(|r| (r.ipoc, *r)).collect();
    let mut processing = hist();
    let mut arrival_to_sent = hist();
    let mut request_transit = hist();
    let mut round_trip = hist();
    let (mut ours, mut woke_late, mut superseded, mut req_late, mut reply_late) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    let mut late_lines = Vec::new();
    for c in &sim_recs {
        let h = by_ipoc.get(&c.ipoc);
        if let Some(h) = h {
            processing.saturating_record(h.sent_ns.saturating_sub(h.read_ns).max(1));
            if let Some(a) = h.arrival_ns {
                arrival_to_sent.saturating_record(h.sent_ns.saturating_sub(a).max(1));
                request_transit.saturating_record(a.saturating_sub(c.sent_ns).max(1));
            }
        }
        if let Some(r) = c.reply_ns {
            round_trip.saturating_record(r.saturating_sub(c.sent_ns).max(1));
        }
        if c.on_time {
            continue;
        }
        let cause = match h {
            None => {
                superseded += 1;
                "machine: host woke late (request superseded before it was read)".to_string()
            }
            Some(h) => {
                let proc_ns = h.sent_ns.saturating_sub(h.read_ns);
                let arrival = h.arrival_ns.unwrap_or(h.read_ns);
                let wait_ns = h.read_ns.saturating_sub(arrival);
                let transit_ns = arrival.saturating_sub(c.sent_ns);
                let detail = format!(
                    "transit {:.0} us, in socket {:.0} us, processing {:.0} us, window {:.0} us",
                    transit_ns as f64 / 1e3,
                    wait_ns as f64 / 1e3,
                    proc_ns as f64 / 1e3,
                    c.closed_ns.saturating_sub(c.sent_ns) as f64 / 1e3
                );
                if proc_ns > budget_us * 1000 {
                    ours += 1;
                    format!("ours: processing over {budget_us} us ({detail})")
                } else if h.sent_ns < c.closed_ns {
                    reply_late += 1;
                    format!("transport or simulator: reply left in time, read late ({detail})")
                } else if wait_ns >= transit_ns {
                    woke_late += 1;
                    format!("machine: host woke late ({detail})")
                } else {
                    req_late += 1;
                    format!("transport: request arrived late ({detail})")
                }
            }
        };
        late_lines.push(format!("  IPOC {}: {cause}", c.ipoc));
    }

    println!(
        "RSI host over UDP loopback, {} ms cycle, {seconds} s",
        cycle.ms()
    );
    println!(
        "SCHED_FIFO: simulator {}, host {} (priorities {}, {})",
        if sim_fifo { "yes" } else { "refused" },
        if host_fifo { "yes" } else { "refused" },
        fifo + 1,
        fifo
    );
    println!(
        "cycles {}  on time {}  late {}  max late in a row {}",
        summary.cycles, summary.on_time, summary.late, summary.max_consecutive_late
    );
    println!("host side:");
    line("our processing (read -> reply sent)", &processing);
    line(
        "our reply time (kernel arrival -> reply sent)",
        &arrival_to_sent,
    );
    line(
        "request transit (sim send -> kernel arrival)",
        &request_transit,
    );
    line(
        "of it, the protocol alone (parse + reply, no I/O)",
        &protocol,
    );
    println!("simulator side:");
    line("round trip (send -> on-time reply read)", &round_trip);
    let w = summary.run.timing.wake_latency;
    println!(
        "  {:<50} n {:>6}  p50 {:>8.1}  p99 {:>8.1}  p99.9 {:>8.1}  max {:>8.1} us",
        "simulator wake-up lateness", w.count, w.p50_us, w.p99_us, w.p999_us, w.max_us
    );
    println!(
        "late cycles by cause: ours {ours}, machine (host woke late) {woke_late}, machine \
         (superseded) {superseded}, transport (request) {req_late}, transport or simulator \
         (reply) {reply_late}"
    );
    println!(
        "host counters: requests {}, superseded {}, ipoc_missed {}, controller Delay {}",
        counters.exchange.requests,
        counters.exchange.superseded,
        counters.exchange.missed,
        counters.controller_delay
    );
    for l in late_lines.iter().take(50) {
        println!("{l}");
    }
    if late_lines.len() > 50 {
        println!("  ... {} more", late_lines.len() - 50);
    }
    if let Some(c) = cyclic {
        let out = c.wait_with_output()?;
        let text = String::from_utf8_lossy(&out.stdout);
        let err = String::from_utf8_lossy(&out.stderr);
        match text.lines().rev().find(|l| l.contains("Max:")) {
            Some(l) => println!("cyclictest (same window): {}", l.trim()),
            None => println!(
                "cyclictest gave no summary (status {}): {}",
                out.status,
                err.trim()
            ),
        }
    }
    Ok(())
}
