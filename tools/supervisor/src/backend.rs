//! What differs per robot in a run the supervisor starts, in one place: its simulator's arguments
//! and the files it writes, how control says where it listens, why the simulator stopped, and
//! its summary in the run's report. One [`RobotBackend`] per robot ([`backend`]); what depends
//! only on the configuration (the tick, the silence limit, the names) is on
//! `servo_config::link::{Robot, LinkSection}`. A third robot adds one impl here (docs/ROBOTS.md).

use std::{path::Path, time::Duration};

use anyhow::Context;

use servo_config::{
    SystemConfig,
    link::{EgmFrame, EgmMode, Robot, RsiFrame},
};
use servo_report::{EgmControllerSummary, RsiControllerSummary, RunReport};

use crate::{plan::SimFaults, procs::Proc};

/// The simulated VAL II's per-tick record, beside the run's other files.
pub const SIM_TICKS_FILE: &str = "valii-sim-ticks.csv";
/// The simulated VAL II's end-of-run counters, beside the run's other files.
pub const SIM_SUMMARY_FILE: &str = "valii-sim-summary.json";
/// The simulated RSI controller's end-of-run summary (`link.robot = "kuka-rsi"`).
pub const RSI_SIM_SUMMARY_FILE: &str = "rsi-sim-summary.json";
/// The simulated EGM controller's end-of-run summary (`link.robot = "abb-egm"`).
pub const EGM_SIM_SUMMARY_FILE: &str = "egm-sim-summary.json";

/// One robot as the supervisor runs it.
pub trait RobotBackend: Sync {
    /// The robot.
    fn robot(&self) -> Robot;

    /// Its simulator in the operator's words: "VAL II", "RSI controller".
    fn simulated(&self) -> &'static str;

    /// The simulator's arguments for the run in `out`, the resolved configuration at `cfg_arg`.
    fn simulator_args(
        &self,
        cfg: &SystemConfig,
        cfg_arg: &str,
        out: &Path,
        faults: &SimFaults,
    ) -> Vec<String>;

    /// Starts the simulator `p`; the port control is to use (empty for UDP robots: control
    /// announces its address, which is written to the simulator's stdin).
    fn start_simulator(&self, p: Proc) -> anyhow::Result<(Proc, String)> {
        let mut p = p.pipe_stdin();
        p.start()?;
        Ok((p, String::new()))
    }

    /// The simulated controller stops before control when the run ends, as the KRL program's
    /// RSI_OFF or the RAPID program's EGMStop would: its summary then counts only the cycles
    /// control was there to answer.
    fn simulator_stops_first(&self) -> bool {
        true
    }

    /// The simulator exited (`how`): with the reason its summary gives, when it wrote one.
    fn simulator_exit(&self, out: &Path, how: String) -> String {
        let _ = out;
        how
    }

    /// Its simulator's summary into the run's report, when it wrote one.
    fn take_summary(&self, out: &Path, report: &mut RunReport) {
        let _ = (out, report);
    }
}

/// The backend of `robot`.
pub fn backend(robot: Robot) -> &'static dyn RobotBackend {
    match robot {
        Robot::Valii => &Valii,
        Robot::KukaRsi => &KukaRsi,
        Robot::AbbEgm => &AbbEgm,
    }
}

/// The VAL II, simulated by valii-sim on a pseudo-terminal.
struct Valii;

impl RobotBackend for Valii {
    fn robot(&self) -> Robot {
        Robot::Valii
    }

    fn simulated(&self) -> &'static str {
        "VAL II"
    }

    fn simulator_args(
        &self,
        _cfg: &SystemConfig,
        cfg_arg: &str,
        out: &Path,
        faults: &SimFaults,
    ) -> Vec<String> {
        let mut args = vec![
            "--pty".into(),
            "--config".into(),
            cfg_arg.into(),
            "--ticks-csv".into(),
            out.join(SIM_TICKS_FILE).display().to_string(),
            "--summary".into(),
            out.join(SIM_SUMMARY_FILE).display().to_string(),
        ];
        args.extend(faults.args());
        args
    }

    /// valii-sim's first line is `pty PATH`: the pseudo-terminal control opens.
    fn start_simulator(&self, mut p: Proc) -> anyhow::Result<(Proc, String)> {
        let line = p.start_reading_first_line(Duration::from_secs(20))?;
        let path = line
            .strip_prefix("pty ")
            .with_context(|| format!("valii-sim's first line was {line:?}, expected `pty <path>`"))?
            .to_string();
        Ok((p, path))
    }

    /// ALTER ends with control (ALT_OFF), then the simulator stops.
    fn simulator_stops_first(&self) -> bool {
        false
    }
}

/// The arguments both UDP simulators take first: the configuration, stdin for the host's
/// address, a loopback port of their own.
fn udp_args(cfg_arg: &str) -> Vec<String> {
    vec![
        "--to-stdin".into(),
        "--system-config".into(),
        cfg_arg.into(),
        "--bind".into(),
        "127.0.0.1:0".into(),
    ]
}

/// The arguments both UDP simulators take last: the controller's speed limits (mm/s, deg/s),
/// where the summary goes, and `--fifo PRIORITY` when `processes.simulator.priority` is set.
fn udp_tail_args(cfg: &SystemConfig, (mm_s, deg_s): (f64, f64), summary: &Path) -> Vec<String> {
    let mut args = vec![
        "--max-mm-per-s".into(),
        mm_s.to_string(),
        "--max-deg-per-s".into(),
        deg_s.to_string(),
        "--summary".into(),
        summary.display().to_string(),
    ];
    if let Some(p) = cfg.processes.simulator.priority {
        args.extend(["--fifo".into(), p.to_string()]);
    }
    args
}

/// `how` a simulator exited, with the message of its summary `file` in `out` when it wrote one.
fn with_reason<S: serde::de::DeserializeOwned>(
    out: &Path,
    file: &str,
    how: String,
    message: impl Fn(&S) -> &str,
) -> String {
    match servo_report::read_json::<S>(&out.join(file)) {
        Ok(s) => format!("{how}: {}", message(&s)),
        Err(_) => how,
    }
}

/// KUKA RSI, simulated by rsi-sim over UDP loopback.
struct KukaRsi;

impl RobotBackend for KukaRsi {
    fn robot(&self) -> Robot {
        Robot::KukaRsi
    }

    fn simulated(&self) -> &'static str {
        "RSI controller"
    }

    fn simulator_args(
        &self,
        cfg: &SystemConfig,
        cfg_arg: &str,
        out: &Path,
        _faults: &SimFaults,
    ) -> Vec<String> {
        let r = &cfg.link.rsi;
        let mut args = udp_args(cfg_arg);
        args.extend([
            "--cycle-ms".into(),
            r.cycle_ms.to_string(),
            "--timeout".into(),
            r.timeout.to_string(),
            "--holdon".into(),
            "1".into(),
            "--mode".into(),
            "absolute".into(),
            "--frame".into(),
            match r.frame {
                RsiFrame::Base => "base".into(),
                RsiFrame::Tool => "tool".into(),
            },
            "--sen-type".into(),
            r.sen_type.clone(),
            "--ipoc-step".into(),
            r.ipoc_step().to_string(),
        ]);
        args.extend(udp_tail_args(
            cfg,
            (r.max_mm_per_s, r.max_deg_per_s),
            &out.join(RSI_SIM_SUMMARY_FILE),
        ));
        args
    }

    /// Its summary says why (RSI stopped: the late cycles in a row and the Timeout).
    fn simulator_exit(&self, out: &Path, how: String) -> String {
        with_reason(
            out,
            RSI_SIM_SUMMARY_FILE,
            how,
            |s: &RsiControllerSummary| &s.message,
        )
    }

    fn take_summary(&self, out: &Path, report: &mut RunReport) {
        report.rsi_controller = servo_report::read_json(&out.join(RSI_SIM_SUMMARY_FILE)).ok();
    }
}

/// ABB EGM, simulated by egm-sim over UDP loopback.
struct AbbEgm;

impl RobotBackend for AbbEgm {
    fn robot(&self) -> Robot {
        Robot::AbbEgm
    }

    fn simulated(&self) -> &'static str {
        "EGM controller"
    }

    fn simulator_args(
        &self,
        cfg: &SystemConfig,
        cfg_arg: &str,
        out: &Path,
        _faults: &SimFaults,
    ) -> Vec<String> {
        let e = &cfg.link.egm;
        let mut args = udp_args(cfg_arg);
        args.extend([
            "--mode".into(),
            e.mode.name().into(),
            "--cycle-ms".into(),
            e.cycle_ms.to_string(),
            "--frame".into(),
            match e.frame {
                EgmFrame::Base => "base".into(),
                EgmFrame::Tool => "tool".into(),
            },
            "--comm-timeout-s".into(),
            e.comm_timeout_s.to_string(),
            "--lp-filter-hz".into(),
            e.lp_filter_hz.to_string(),
            "--convergence-mm".into(),
            e.convergence_mm.to_string(),
            "--convergence-deg".into(),
            e.convergence_deg.to_string(),
        ]);
        if e.mode == EgmMode::PathCorrection {
            let [x, y, z] = e.path_move_mm;
            args.extend([
                "--path-move".into(),
                format!("{x},{y},{z}"),
                "--path-duration-s".into(),
                e.path_duration_s.to_string(),
            ]);
        }
        args.extend(udp_tail_args(
            cfg,
            (e.max_mm_per_s, e.max_deg_per_s),
            &out.join(EGM_SIM_SUMMARY_FILE),
        ));
        args
    }

    /// Its summary says why (EGM stopped: the comm timeout).
    fn simulator_exit(&self, out: &Path, how: String) -> String {
        with_reason(
            out,
            EGM_SIM_SUMMARY_FILE,
            how,
            |s: &EgmControllerSummary| &s.message,
        )
    }

    fn take_summary(&self, out: &Path, report: &mut RunReport) {
        report.egm_controller = servo_report::read_json(&out.join(EGM_SIM_SUMMARY_FILE)).ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_robot_has_its_backend_and_its_simulator_writes_its_summary_where_it_is_read() {
        let cfg = SystemConfig::embedded();
        let out = Path::new("/run/x");
        for robot in Robot::ALL {
            let b = backend(robot);
            assert_eq!(b.robot(), robot);
            let args = b.simulator_args(&cfg, "cfg.toml", out, &SimFaults::default());
            let summary = args
                .iter()
                .position(|a| a == "--summary")
                .map(|i| args[i + 1].clone())
                .expect("--summary");
            let expected = match robot {
                Robot::Valii => SIM_SUMMARY_FILE,
                Robot::KukaRsi => RSI_SIM_SUMMARY_FILE,
                Robot::AbbEgm => EGM_SIM_SUMMARY_FILE,
            };
            assert_eq!(summary, out.join(expected).display().to_string());
            assert!(expected.starts_with(robot.simulator()), "{expected}");
        }
    }
}
