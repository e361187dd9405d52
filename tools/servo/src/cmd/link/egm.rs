//! `servo link --robot abb-egm`: servo-egm's UDP host alone against an ABB controller running
//! EGM position guidance (or `egm-sim`), listening where the controller's UCdevice sends
//! (`--port udp:ADDR:PORT`, else `link.egm.listen`), answering every `EgmRobot` with one
//! constant pose target (the first request's feedBack pose with `--correction` applied:
//! X Y Z in mm added in base coordinates, A B C in degrees as Rz(A) Ry(B) Rx(C) on the left),
//! and printing the counters once a second: the check of network and configuration before
//! servoing a real arm. `--sim` starts `egm-sim` sending to this host. `--check` fails the run
//! on an unreadable datagram, a request whose mciState is not RUNNING, a reply p99 (request
//! read to reply sent) of 0.5 ms or more, and, with `--sim`, any cycle egm-sim counted late
//! (EGM itself reports none).

use std::{
    net::SocketAddr,
    process::{Child, Command, ExitCode, Stdio},
};

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use nalgebra::{Rotation3, Translation3, UnitQuaternion};
use servo_config::SystemConfig;
use servo_control::egm_link::{egm_to_transform, transform_to_target};
use servo_egm::{PoseTarget, UdpHost};
use servo_rt::monotonic_ns;

use super::rsi::parse_port;

/// The reply time `--check` allows at p99.
const CHECK_P99_NS: u64 = 500_000;

/// What the command is asked.
#[derive(Debug)]
pub struct EgmRun<'a> {
    pub port: Option<&'a str>,
    pub sim: bool,
    /// X, Y, Z (mm), A, B, C (degrees) from the start pose.
    pub correction: [f64; 6],
    pub duration_s: Option<f64>,
    pub check: bool,
    pub quiet: bool,
    /// Normal priority (otherwise `[processes.control]`'s placement).
    pub no_rt: bool,
}

/// An `egm-sim` sending to us; its summary (stdout) is read at the end.
struct SimChild(Child);

impl SimChild {
    fn spawn(to: SocketAddr, cfg: &SystemConfig, duration_s: Option<f64>) -> Result<Self> {
        let exe = std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.join("egm-sim")))
            .filter(|p| p.exists())
            .unwrap_or_else(|| "egm-sim".into());
        let e = &cfg.link.egm;
        let mut cmd = Command::new(&exe);
        cmd.args(["--to", &to.to_string()])
            .args(["--cycle-ms", &e.cycle_ms.to_string()])
            .args(["--comm-timeout-s", &e.comm_timeout_s.to_string()])
            .args(["--lp-filter-hz", &e.lp_filter_hz.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(d) = duration_s {
            cmd.args(["--duration", &(d + 5.0).to_string()]);
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        Ok(Self(child))
    }

    /// Stops it (SIGTERM), prints what it said, and returns the cycles it counted late.
    fn finish(mut self) -> Option<u64> {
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
        let s: serde_json::Value = serde_json::from_str(&out).ok()?;
        println!(
            "egm-sim: {} cycles, {} on time, {} late ({} replies after their window, {} cycles without any); reply p99 {} us on its clock",
            s["cycles"],
            s["on_time"],
            s["late"],
            s["late_causes"]["reply_after_window"],
            s["late_causes"]["no_reply_in_window"],
            s["reply_latency"]["p99_us"]
        );
        s["late"].as_u64()
    }
}

/// The start pose `(pos, quaternion)` with `c` applied.
fn target_of(pos: &[f64; 3], q: &[f64; 4], c: &[f64; 6]) -> Option<PoseTarget> {
    let h = egm_to_transform(pos, q)?;
    let [a, b, cc] = [c[3], c[4], c[5]].map(f64::to_radians);
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(cc, b, a));
    let t = h.translation.vector + nalgebra::Vector3::new(c[0], c[1], c[2]) * 1e-3;
    Some(transform_to_target(&servo_geometry::Transform::from_parts(
        Translation3::from(t),
        r * h.rotation,
    )))
}

pub fn run(cfg: &SystemConfig, a: &EgmRun<'_>) -> Result<ExitCode> {
    let e = &cfg.link.egm;
    let listen = match (a.port, a.sim) {
        (Some(p), _) => parse_port(p)?,
        (None, true) => "127.0.0.1:0".parse().expect("a literal address"),
        (None, false) => e
            .listen
            .parse()
            .with_context(|| format!("link.egm.listen {:?}", e.listen))?,
    };
    let mut host = UdpHost::bind(listen)?;
    let local = host.local_addr()?;
    println!(
        "servo link: EGM host on udp:{local}, {} ms cycle, correction {:?} (mm, deg) from the first feedBack pose",
        e.cycle_ms, a.correction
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
    let mut target: Option<PoseTarget> = None;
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
                "no EgmRobot on udp:{local} for {} s: is EGMRunPose running, and the UCdevice's remote address and port this address?",
                silent_ns / 1_000_000_000
            );
        }
        match host.recv(now + 100_000_000) {
            Ok(Some(req)) => {
                last_request = req.received_ns;
                if target.is_none() {
                    target = req
                        .robot
                        .feedback_pose()
                        .and_then(|(p, q)| target_of(p, q, &a.correction));
                }
                let Some(t) = target else {
                    errors += 1;
                    eprintln!(
                        "servo link: EgmRobot {} has no feedBack pose: nothing to answer with",
                        req.seqno
                    );
                    continue;
                };
                match host.reply_pose(&t, None) {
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
                "requests {} replies {} not running {} gaps {} superseded {} | reply p50 {:.1} us p99 {:.1} us",
                c.requests,
                c.replies,
                c.not_running,
                c.seq_gaps,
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
        "servo link: {} requests, {} replies, not running {}, seqno gaps {}, superseded {}, unreadable {}, errors {errors}; reply p50 {:.1} us p99 {:.1} us max {:.1} us",
        c.requests,
        c.replies,
        c.not_running,
        c.seq_gaps,
        c.superseded,
        d.parse_errors,
        reply_ns.value_at_quantile(0.5) as f64 * 1e-3,
        p99 as f64 * 1e-3,
        reply_ns.max() as f64 * 1e-3
    );
    let sim_late = sim.and_then(SimChild::finish);
    if a.check {
        let mut failed = Vec::new();
        if c.requests == 0 {
            failed.push("no request came".to_string());
        }
        if c.not_running > 0 {
            failed.push(format!(
                "{} requests with mciState not RUNNING",
                c.not_running
            ));
        }
        if let Some(l) = sim_late.filter(|&l| l > 0) {
            failed.push(format!("{l} cycles egm-sim counted late"));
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
    fn the_target_is_the_start_pose_with_the_correction() {
        // Tool down (180 degrees about x); 1 mm along x and 90 degrees about the base's z.
        let t = target_of(
            &[500.0, 0.0, 800.0],
            &[0.0, 1.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 90.0, 0.0, 0.0],
        )
        .unwrap();
        assert!((t.pos_mm[0] - 501.0).abs() < 1e-9 && t.pos_mm[2] == 800.0);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            t.orient[0],
            t.orient[1],
            t.orient[2],
            t.orient[3],
        ));
        let want = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        assert!(q.angle_to(&want) < 1e-9);
        assert!(target_of(&[0.0; 3], &[0.0; 4], &[0.0; 6]).is_none());
    }
}
