//! What `servo link --robot kuka-rsi` and `--robot abb-egm` share, once: the UDP host alone
//! against the controller (or its simulator, `--sim`), listening on `--port udp:ADDR:PORT` or
//! the configured address, answering every request, printing the counters once a second, and
//! `--check`'s verdict. A protocol implements [`UdpRobot`] (its host and reply, its counters'
//! names, its simulator's arguments and its own checks); [`run`] is the command.
//!
//! The loop answers each request as control's real-time thread would: it must not allocate
//! per request (only on errors and the once-a-second print), and waits only in the receive.

use std::fmt::Display;
use std::net::SocketAddr;
use std::process::{Child, Command, ExitCode, Stdio};

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use servo_config::SystemConfig;
use servo_rt::monotonic_ns;

/// The reply time `--check` allows at p99.
pub const CHECK_P99_NS: u64 = 500_000;

/// How long without a request before the run fails.
const SILENT_NS: u64 = 10_000_000_000;

/// What the command is asked.
#[derive(Debug)]
pub struct UdpRun<'a> {
    pub port: Option<&'a str>,
    pub sim: bool,
    /// X, Y, Z (mm), A, B, C (degrees).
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

/// What one receive brought.
#[derive(Debug)]
pub enum Served {
    /// A request came at `received_ns`; `reply` says how answering it went.
    Request {
        received_ns: u64,
        reply: Result<(), String>,
    },
    /// A request came with nothing to answer it with (counted as an error, said once).
    Unanswerable {
        received_ns: u64,
        why: String,
    },
    Idle,
    /// The receive failed (a datagram that did not parse, the socket).
    Error(String),
}

/// [`Served`] of a receive's result, `answer` replying to a request.
pub fn served<R, E: Display>(
    got: Result<Option<R>, E>,
    answer: impl FnOnce(R) -> Served,
) -> Served {
    match got {
        Ok(Some(r)) => answer(r),
        Ok(None) => Served::Idle,
        Err(e) => Served::Error(e.to_string()),
    }
}

/// The counters printed, with the protocol's names.
#[derive(Debug, Clone, Copy)]
pub struct Counts {
    /// Requests, replies, gaps, superseded requests.
    pub exchange: servo_rsi::udp_host::ExchangeCounts,
    /// The protocol's own count of trouble (`controller late`, `not running`), and what the
    /// final line adds after it (` (Delay)`).
    pub flag: (&'static str, &'static str, u64),
    /// What has the gaps: `IPOC` or `seqno`.
    pub gaps: &'static str,
    pub unreadable: u64,
}

/// What differs between the UDP robots' link commands.
pub trait UdpRobot: Sized {
    /// The simulator's executable, `rsi-sim`, `egm-sim`.
    const SIM: &'static str;
    /// Its summary (stdout, when read), as the run's report reads it.
    type Summary: serde::de::DeserializeOwned;
    /// `[link.*] listen`'s key, e.g. `link.rsi.listen`.
    const LISTEN_KEY: &'static str;

    /// The configured address to listen on.
    fn listen(cfg: &SystemConfig) -> &str;
    /// The host bound on `addr`.
    fn bind(cfg: &SystemConfig, addr: SocketAddr, a: &UdpRun<'_>) -> Result<Self>;
    fn local_addr(&self) -> std::io::Result<SocketAddr>;
    /// The line saying what listens where.
    fn banner(&self, cfg: &SystemConfig, local: SocketAddr, a: &UdpRun<'_>) -> String;
    /// The failure when no request comes: what is awaited and what to look at.
    fn silence() -> (&'static str, &'static str);
    /// The simulator's arguments besides `--to` and `--duration`, and whether its summary
    /// (stdout) is read.
    fn sim_args(cfg: &SystemConfig) -> (Vec<String>, bool);
    /// Waits for a request until `deadline_ns` and answers it.
    fn serve(&mut self, deadline_ns: u64) -> Served;
    fn counts(&self) -> Counts;
    /// Says what the simulator's summary (when read) tells.
    fn sim_summary(_summary: &Self::Summary) {}
    /// The protocol's own failures of `--check`, with the simulator's summary when read.
    fn check(&self, sim: Option<&Self::Summary>, failed: &mut Vec<String>);
}

/// The simulator sending to us.
struct SimChild(Child);

impl SimChild {
    fn spawn<R: UdpRobot>(
        to: SocketAddr,
        cfg: &SystemConfig,
        duration_s: Option<f64>,
    ) -> Result<Self> {
        let exe = std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.join(R::SIM)))
            .filter(|p| p.exists())
            .unwrap_or_else(|| R::SIM.into());
        let (args, summary) = R::sim_args(cfg);
        let mut cmd = Command::new(&exe);
        cmd.args(["--to", &to.to_string()])
            .args(args)
            .stdout(if summary {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .stderr(Stdio::piped());
        if let Some(d) = duration_s {
            cmd.args(["--duration", &(d + 5.0).to_string()]);
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        Ok(Self(child))
    }

    /// Stops it (SIGTERM), prints what it said, and returns its summary when read.
    fn finish<R: UdpRobot>(mut self) -> Option<R::Summary> {
        // SAFETY: kill(2) on our own child, not yet reaped.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let (mut out, mut err) = (String::new(), String::new());
        if let Some(o) = self.0.stdout.as_mut() {
            let _ = std::io::Read::read_to_string(o, &mut out);
        }
        if let Some(e) = self.0.stderr.as_mut() {
            let _ = std::io::Read::read_to_string(e, &mut err);
        }
        let _ = self.0.wait();
        for l in err.lines() {
            println!("{l}");
        }
        let summary = match serde_json::from_str(&out) {
            Ok(s) => s,
            Err(e) => {
                if !out.is_empty() {
                    println!("{}: its summary could not be read: {e}", R::SIM);
                }
                return None;
            }
        };
        R::sim_summary(&summary);
        Some(summary)
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 * 1e-3
}

/// The command for robot `R`.
pub fn run<R: UdpRobot>(cfg: &SystemConfig, a: &UdpRun<'_>) -> Result<ExitCode> {
    let listen = match (a.port, a.sim) {
        (Some(p), _) => parse_port(p)?,
        (None, true) => "127.0.0.1:0".parse().expect("a literal address"),
        (None, false) => R::listen(cfg)
            .parse()
            .with_context(|| format!("{} {:?}", R::LISTEN_KEY, R::listen(cfg)))?,
    };
    let mut host = R::bind(cfg, listen, a)?;
    let local = host.local_addr()?;
    println!("{}", host.banner(cfg, local, a));
    let sim = if a.sim {
        let to = if local.ip().is_unspecified() {
            SocketAddr::from(([127, 0, 0, 1], local.port()))
        } else {
            local
        };
        Some(SimChild::spawn::<R>(to, cfg, a.duration_s)?)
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
    let mut last_request = start;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let now = monotonic_ns();
        if end.is_some_and(|e| now >= e) {
            break;
        }
        if now - last_request > SILENT_NS {
            if let Some(s) = sim {
                s.finish::<R>();
            }
            let (what, hint) = R::silence();
            bail!(
                "no {what} on udp:{local} for {} s: {hint}",
                SILENT_NS / 1_000_000_000
            );
        }
        match host.serve(now + 100_000_000) {
            Served::Request { received_ns, reply } => {
                last_request = received_ns;
                match reply {
                    Ok(()) => {
                        let took = monotonic_ns().saturating_sub(received_ns).max(1);
                        let _ = reply_ns.record(took);
                    }
                    Err(e) => {
                        errors += 1;
                        eprintln!("servo link: reply: {e}");
                    }
                }
            }
            Served::Unanswerable { received_ns, why } => {
                last_request = received_ns;
                errors += 1;
                eprintln!("servo link: {why}");
                continue;
            }
            Served::Idle => {}
            Served::Error(e) => {
                errors += 1;
                eprintln!("servo link: {e}");
            }
        }
        if !a.quiet && monotonic_ns() >= next_print {
            next_print += 1_000_000_000;
            let c = host.counts().exchange;
            println!(
                "requests {} replies {} {} {} gaps {} superseded {} | reply p50 {:.1} us p99 {:.1} us",
                c.requests,
                c.replies,
                host.counts().flag.0,
                host.counts().flag.2,
                c.gaps,
                c.superseded,
                us(reply_ns.value_at_quantile(0.5)),
                us(reply_ns.value_at_quantile(0.99))
            );
        }
    }
    let c = host.counts();
    let p99 = reply_ns.value_at_quantile(0.99);
    println!(
        "servo link: {} requests, {} replies, {} {}{}, {} gaps {}, superseded {}, unreadable {}, errors {errors}; reply p50 {:.1} us p99 {:.1} us max {:.1} us",
        c.exchange.requests,
        c.exchange.replies,
        c.flag.0,
        c.flag.2,
        c.flag.1,
        c.gaps,
        c.exchange.gaps,
        c.exchange.superseded,
        c.unreadable,
        us(reply_ns.value_at_quantile(0.5)),
        us(p99),
        us(reply_ns.max())
    );
    let summary = sim.and_then(SimChild::finish::<R>);
    if a.check {
        let mut failed = Vec::new();
        if c.exchange.requests == 0 {
            failed.push("no request came".to_string());
        }
        host.check(summary.as_ref(), &mut failed);
        if c.unreadable > 0 || errors > 0 {
            failed.push(format!(
                "{} unreadable datagrams, {errors} errors",
                c.unreadable
            ));
        }
        if p99 >= CHECK_P99_NS {
            failed.push(format!(
                "reply p99 {:.1} us, not under {} us",
                us(p99),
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
