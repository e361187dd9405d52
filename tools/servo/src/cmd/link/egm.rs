//! `servo link --robot abb-egm`: servo-egm's UDP host alone against an ABB controller running
//! EGM position guidance (or `egm-sim`), listening where the controller's UCdevice sends
//! (`--port udp:ADDR:PORT`, else `link.egm.listen`), answering every `EgmRobot` with one
//! constant pose target (the first request's feedBack pose with `--correction` applied:
//! X Y Z in mm added in base coordinates, A B C in degrees as Rz(A) Ry(B) Rx(C) on the left),
//! and printing the counters once a second: the check of network and configuration before
//! servoing a real arm. `--sim` starts `egm-sim` sending to this host. `--check` fails the run
//! on an unreadable datagram, a request whose mciState is not RUNNING, a reply p99 (request
//! read to reply sent) of 0.5 ms or more, and, with `--sim`, any cycle egm-sim counted late
//! (EGM itself reports none). The command itself is [`super::udp`]'s; this is EGM's part of it.

use std::net::SocketAddr;

use anyhow::Result;
use nalgebra::{Rotation3, Translation3, UnitQuaternion};
use servo_config::SystemConfig;
use servo_control::egm_link::{egm_to_transform, transform_to_target};
use servo_egm::{PoseTarget, UdpHost};

use super::udp::{Counts, Served, UdpRobot, UdpRun, served};

/// The EGM host, answering with one pose target (made from the first feedBack pose).
#[derive(Debug)]
pub struct Egm {
    host: UdpHost,
    correction: [f64; 6],
    target: Option<PoseTarget>,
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

impl UdpRobot for Egm {
    const SIM: &'static str = "egm-sim";
    type Summary = servo_report::EgmControllerSummary;
    const LISTEN_KEY: &'static str = "link.egm.listen";

    fn listen(cfg: &SystemConfig) -> &str {
        &cfg.link.egm.listen
    }

    fn bind(_cfg: &SystemConfig, addr: SocketAddr, a: &UdpRun<'_>) -> Result<Self> {
        Ok(Self {
            host: UdpHost::bind(addr)?,
            correction: a.correction,
            target: None,
        })
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.host.local_addr()
    }

    fn banner(&self, cfg: &SystemConfig, local: SocketAddr, a: &UdpRun<'_>) -> String {
        format!(
            "servo link: EGM host on udp:{local}, {} ms cycle, correction {:?} (mm, deg) from the first feedBack pose",
            cfg.link.egm.cycle_ms, a.correction
        )
    }

    fn silence() -> (&'static str, &'static str) {
        (
            "EgmRobot",
            "is EGMRunPose running, and the UCdevice's remote address and port this address?",
        )
    }

    fn sim_args(cfg: &SystemConfig) -> (Vec<String>, bool) {
        let e = &cfg.link.egm;
        let args = [
            ("--cycle-ms", e.cycle_ms.to_string()),
            ("--comm-timeout-s", e.comm_timeout_s.to_string()),
            ("--lp-filter-hz", e.lp_filter_hz.to_string()),
        ];
        (
            args.into_iter().flat_map(|(k, v)| [k.into(), v]).collect(),
            true,
        )
    }

    fn serve(&mut self, deadline_ns: u64) -> Served {
        let got = self.host.recv(deadline_ns);
        served(got, |req| {
            if self.target.is_none() {
                self.target = req
                    .robot
                    .feedback_pose()
                    .and_then(|(p, q)| target_of(p, q, &self.correction));
            }
            let Some(t) = self.target else {
                return Served::Unanswerable {
                    received_ns: req.received_ns,
                    why: format!(
                        "EgmRobot {} has no feedBack pose: nothing to answer with",
                        req.seqno
                    ),
                };
            };
            Served::Request {
                received_ns: req.received_ns,
                reply: self
                    .host
                    .reply_pose(&t, None)
                    .map(drop)
                    .map_err(|e| e.to_string()),
            }
        })
    }

    fn counts(&self) -> Counts {
        let c = self.host.host_counters();
        Counts {
            unreadable: self.host.counters().parse_errors,
            gaps: "seqno",
            flag: ("not running", "", c.not_running),
            exchange: c.exchange,
        }
    }

    fn sim_summary(s: &Self::Summary) {
        println!(
            "egm-sim: {} cycles, {} on time, {} late ({} replies after their window, {} cycles without any); reply p99 {} us on its clock",
            s.cycles,
            s.on_time,
            s.late,
            s.late_causes.reply_after_window,
            s.late_causes.no_reply_in_window,
            s.reply_latency.p99_us
        );
    }

    fn check(&self, sim: Option<&Self::Summary>, failed: &mut Vec<String>) {
        let c = self.host.host_counters();
        if c.not_running > 0 {
            failed.push(format!(
                "{} requests with mciState not RUNNING",
                c.not_running
            ));
        }
        if let Some(l) = sim.map(|s| s.late).filter(|&l| l > 0) {
            failed.push(format!("{l} cycles egm-sim counted late"));
        }
    }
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
