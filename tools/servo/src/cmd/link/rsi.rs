//! `servo link --robot kuka-rsi`: servo-rsi's UDP host alone against a KUKA RSI controller (or
//! `rsi-sim`), listening where the controller's ETHERNET object sends (`--port udp:ADDR:PORT`,
//! else `link.rsi.listen`), answering every `<Rob>` with one constant correction (absolute RKorr
//! X Y Z in mm, A B C in degrees) and its IPOC echoed, and printing the counters once a second:
//! the check of network and configuration before servoing a real arm. `--sim` starts `rsi-sim`
//! sending to this host. `--check` fails the run on any cycle the controller counted late
//! (its `Delay`), an unreadable datagram, or a reply p99 (request read to reply sent) of 0.5 ms
//! or more. The command itself is [`super::udp`]'s; this is RSI's part of it.

use std::net::SocketAddr;

use anyhow::Result;
use servo_config::SystemConfig;
use servo_rsi::{HostConfig, UdpHost};

use super::udp::{Counts, Served, UdpRobot, UdpRun, served};

/// The RSI host, answering with one correction.
#[derive(Debug)]
pub struct Rsi {
    host: UdpHost,
    correction: [f64; 6],
}

impl UdpRobot for Rsi {
    const SIM: &'static str = "rsi-sim";
    type Summary = servo_report::RsiControllerSummary;
    const LISTEN_KEY: &'static str = "link.rsi.listen";

    fn listen(cfg: &SystemConfig) -> &str {
        &cfg.link.rsi.listen
    }

    fn bind(cfg: &SystemConfig, addr: SocketAddr, a: &UdpRun<'_>) -> Result<Self> {
        let r = &cfg.link.rsi;
        let config = HostConfig::cartesian_of(&r.sen_type, r.cycle_ms, r.ipoc_step())?;
        Ok(Self {
            host: UdpHost::bind(addr, config)?,
            correction: a.correction,
        })
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.host.local_addr()
    }

    fn banner(&self, cfg: &SystemConfig, local: SocketAddr, a: &UdpRun<'_>) -> String {
        let r = &cfg.link.rsi;
        format!(
            "servo link: RSI host on udp:{local}, {} ms cycle, Sen Type {:?}, correction {:?} (mm, deg)",
            r.cycle_ms, r.sen_type, a.correction
        )
    }

    fn silence() -> (&'static str, &'static str) {
        (
            "request",
            "is the controller's ETHERNET object sending here (IP_NUMBER, PORT)?",
        )
    }

    fn sim_args(cfg: &SystemConfig) -> (Vec<String>, bool) {
        let r = &cfg.link.rsi;
        let args = [
            ("--cycle-ms", r.cycle_ms.to_string()),
            ("--timeout", r.timeout.to_string()),
            ("--sen-type", r.sen_type.clone()),
        ];
        (
            args.into_iter().flat_map(|(k, v)| [k.into(), v]).collect(),
            false,
        )
    }

    fn serve(&mut self, deadline_ns: u64) -> Served {
        let got = self.host.recv(deadline_ns);
        served(got, |req| Served::Request {
            received_ns: req.received_ns,
            reply: self
                .host
                .reply(&self.correction)
                .map(drop)
                .map_err(|e| e.to_string()),
        })
    }

    fn counts(&self) -> Counts {
        let c = self.host.host_counters();
        Counts {
            exchange: c.exchange,
            flag: (
                "controller late",
                " (Delay)",
                c.controller_late_since_start(),
            ),
            gaps: "IPOC",
            unreadable: self.host.counters().parse_errors,
        }
    }

    fn check(&self, _sim: Option<&Self::Summary>, failed: &mut Vec<String>) {
        let late = self.host.host_counters().controller_late_since_start();
        if late > 0 {
            failed.push(format!("{late} cycles the controller counted late"));
        }
    }
}
