//! `servo link --robot kuka-rsi`: servo-rsi's UDP host alone against a KUKA RSI controller (or
//! `rsi-sim`), listening where the controller's ETHERNET object sends (`--port udp:ADDR:PORT`,
//! else `link.rsi.listen`), answering every `<Rob>` with one constant correction (absolute RKorr
//! X Y Z in mm, A B C in degrees) and its IPOC echoed, and printing the counters once a second:
//! the check of network and configuration before servoing a real arm. `--sim` starts `rsi-sim`
//! sending to this host. `--check` fails the run on any cycle the controller counted late
//! (its `Delay`), an unreadable datagram, or a reply p99 (request read to reply sent) of 0.5 ms
//! or more.

use std::{
    net::SocketAddr,
    process::{Child, Command, ExitCode, Stdio},
};

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use servo_config::SystemConfig;
use servo_rsi::{HostConfig, UdpHost};
use servo_rt::monotonic_ns;

/// The reply time `--check` allows at p99.
const CHECK_P99_NS: u64 = 500_000;

/// What the command is asked.
#[derive(Debug)]
pub struct RsiRun<'a> {
    pub port: Option<&'a str>,
    pub sim: bool,
    pub correction: [f64; 6],
    pub duration_s: Option<f64>,
    pub check: bool,
    pub quiet: bool,
    /// Normal priority (otherwise `[processes.control]`'s core, SCHED_FIFO and locked memory,
    /// as control's real-time thread runs).
    pub no_rt: bool,
}

/// `udp:ADDR:PORT` (or a bare `ADDR:PORT`) as a socket address.
pub fn parse_port(p: &str) -> Result<SocketAddr> {
    let addr = p.strip_prefix("udp:").unwrap_or(p);
    addr.parse()
        .with_context(|| format!("--port {p:?}: expected udp:ADDR:PORT, e.g. udp:0.0.0.0:49152"))
}

/// A `rsi-sim` sending to us.
struct SimChild(Child);

impl SimChild {
    fn spawn(to: SocketAddr, cfg: &SystemConfig, duration_s: Option<f64>) -> Result<Self> {
        let exe = std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.join("rsi-sim")))
            .filter(|p| p.exists())
            .unwrap_or_else(|| "rsi-sim".into());
        let mut cmd = Command::new(&exe);
        cmd.args(["--to", &to.to_string()])
            .args(["--cycle-ms", &cfg.link.rsi.cycle_ms.to_string()])
            .args(["--timeout", &cfg.link.rsi.timeout.to_string()])
            .args(["--sen-type", &cfg.link.rsi.sen_type])
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        if let Some(d) = duration_s {
            cmd.args(["--duration", &(d + 5.0).to_string()]);
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        Ok(Self(child))
    }

    /// Stops it (SIGTERM) and prints what it said.
    fn finish(mut self) {
        // SAFETY: kill(2) on our own child, not yet reaped.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let mut err = String::new();
        if let Some(e) = self.0.stderr.as_mut() {
            let _ = std::io::Read::read_to_string(e, &mut err);
        }
        let _ = self.0.wait();
        for l in err.lines() {
            println!("{l}");
        }
    }
}

pub fn run(cfg: &SystemConfig, a: &RsiRun<'_>) -> Result<ExitCode> {
    let r = &cfg.link.rsi;
    let listen = match (a.port, a.sim) {
        (Some(p), _) => parse_port(p)?,
        (None, true) => "127.0.0.1:0".parse().expect("a literal address"),
        (None, false) => r
            .listen
            .parse()
            .with_context(|| format!("link.rsi.listen {:?}", r.listen))?,
    };
    let mut host = UdpHost::bind(
        listen,
        HostConfig::cartesian_of(&r.sen_type, r.cycle_ms, r.ipoc_step())?,
    )?;
    let local = host.local_addr()?;
    println!(
        "servo link: RSI host on udp:{local}, {} ms cycle, Sen Type {:?}, correction {:?} (mm, deg)",
        r.cycle_ms, r.sen_type, a.correction
    );
    let sim = if a.sim {
        let to = if local.ip().is_unspecified() {
            SocketAddr::from(([127, 0, 0, 1], local.port()))
        } else {
            local
        };
        Some(SimChild::spawn(to, cfg, a.duration_s)?)
    } else {
        None
    };
    // After the simulator started, so that it does not inherit the real-time placement.
    if !a.no_rt {
        match cfg.processes.control.rt_setup().apply() {
            Ok(r) => eprintln!("servo link: real-time setup: {}", r.summary()),
            Err(e) => {
                eprintln!("servo link: notice: real-time setup refused ({e}); running without it")
            }
        }
    }
    let stop = crate::cmd::stop_flag()?;
    let mut reply_ns = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let start = monotonic_ns();
    let end = a.duration_s.map(|d| start + (d * 1e9) as u64);
    let mut next_print = start + 1_000_000_000;
    let mut errors = 0u64;
    let silent_ns = 10_000_000_000u64;
    let mut last_request = start;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let now = monotonic_ns();
        if end.is_some_and(|e| now >= e) {
            break;
        }
        if now - last_request > silent_ns {
            if let Some(s) = sim {
                s.finish();
            }
            bail!(
                "no request on udp:{local} for {} s: is the controller's ETHERNET object sending here (IP_NUMBER, PORT)?",
                silent_ns / 1_000_000_000
            );
        }
        match host.recv(now + 100_000_000) {
            Ok(Some(req)) => {
                last_request = req.received_ns;
                match host.reply(&a.correction) {
                    Ok(_) => {
                        let took = monotonic_ns().saturating_sub(req.received_ns).max(1);
                        let _ = reply_ns.record(took);
                    }
                    Err(e) => {
                        errors += 1;
                        eprintln!("servo link: reply: {e}");
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                errors += 1;
                eprintln!("servo link: {e}");
            }
        }
        if !a.quiet && monotonic_ns() >= next_print {
            next_print += 1_000_000_000;
            let c = host.host_counters();
            println!(
                "requests {} replies {} controller late {} gaps {} superseded {} | reply p50 {:.1} us p99 {:.1} us",
                c.requests,
                c.replies,
                c.controller_late_since_start(),
                c.ipoc_gaps,
                c.superseded,
                reply_ns.value_at_quantile(0.5) as f64 * 1e-3,
                reply_ns.value_at_quantile(0.99) as f64 * 1e-3
            );
        }
    }
    let c = host.host_counters();
    let d = host.counters();
    let p99 = reply_ns.value_at_quantile(0.99);
    println!(
        "servo link: {} requests, {} replies, controller late {} (Delay), IPOC gaps {}, superseded {}, unreadable {}, errors {errors}; reply p50 {:.1} us p99 {:.1} us max {:.1} us",
        c.requests,
        c.replies,
        c.controller_late_since_start(),
        c.ipoc_gaps,
        c.superseded,
        d.parse_errors,
        reply_ns.value_at_quantile(0.5) as f64 * 1e-3,
        p99 as f64 * 1e-3,
        reply_ns.max() as f64 * 1e-3
    );
    if let Some(s) = sim {
        s.finish();
    }
    if a.check {
        let mut failed = Vec::new();
        if c.requests == 0 {
            failed.push("no request came".to_string());
        }
        if c.controller_late_since_start() > 0 {
            failed.push(format!(
                "{} cycles the controller counted late",
                c.controller_late_since_start()
            ));
        }
        if d.parse_errors > 0 || errors > 0 {
            failed.push(format!(
                "{} unreadable datagrams, {errors} errors",
                d.parse_errors
            ));
        }
        if p99 >= CHECK_P99_NS {
            failed.push(format!(
                "reply p99 {:.1} us, not under {} us",
                p99 as f64 * 1e-3,
                CHECK_P99_NS / 1000
            ));
        }
        if !failed.is_empty() {
            println!("CHECK FAILED: {}", failed.join("; "));
            return Ok(ExitCode::FAILURE);
        }
        println!("CHECK PASSED");
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_name_udp_addresses() {
        assert_eq!(
            parse_port("udp:127.0.0.1:49152").unwrap(),
            "127.0.0.1:49152".parse().unwrap()
        );
        assert_eq!(
            parse_port("0.0.0.0:6008").unwrap(),
            "0.0.0.0:6008".parse().unwrap()
        );
        let e = parse_port("udp:localhost").unwrap_err().to_string();
        assert!(e.contains("udp:ADDR:PORT"), "{e}");
    }
}
