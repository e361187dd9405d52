//! The system's processes together: the simulated controller when the configuration's port is
//! `sim` (valii-sim, or rsi-sim for `link.robot = "kuka-rsi"`, egm-sim for `"abb-egm"`),
//! control, the camera and vision, each started with the resolved configuration.
//!
//! Camera and vision are restarted with back-off when they exit (within the configured window
//! and count); control and the simulator are never restarted behind the user's back: their exit
//! ends the run. [`Supervisor::stop`] ends ALTER first (SIGTERM to control), then stops the rest.

use std::{
    path::{Path, PathBuf},
    time::Duration,
};

use anyhow::Context;
use servo_config::SystemConfig;
use servo_messages::ProcessStatusV1;
use servo_scenario::EPOCH_ENV;

use crate::{
    plan::{Action, SimFaults},
    procs::{Proc, Role, binary},
};

pub use crate::backend::{SIM_SUMMARY_FILE, SIM_TICKS_FILE};

/// Control's end-of-run counters, beside the run's other files.
pub const CONTROL_SUMMARY_FILE: &str = "control-summary.json";
/// What the camera process writes into the run's own folder (`<out>/run`) when it exits.
pub const CAMERA_SUMMARY_FILE: &str = "camera-summary.json";

/// Why the processes cannot go on: one that is never restarted exited, or one that is could not
/// start or could not be kept up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Exit {
    /// Control exited: ALTER is over.
    Control(String),
    /// The simulated controller exited (RSI's and EGM's after they stopped, with the reason
    /// their summary gives). `what`: "VAL II", "RSI controller", "EGM controller".
    Simulator { what: &'static str, how: String },
    /// Camera or vision could not start ([`servo_rt::exit::CANNOT_START`]: its configuration,
    /// a device or a file): starting it again would fail the same way, so it is not.
    CannotStart { role: Role, how: String },
    /// Camera or vision exited more often than `[processes]` allows in its window.
    NotKeptUp {
        role: Role,
        how: String,
        restarts: usize,
    },
}

impl Exit {
    /// How the process ended ("exit code 1", "signal 9").
    pub fn how(&self) -> &str {
        match self {
            Exit::Control(h)
            | Exit::Simulator { how: h, .. }
            | Exit::CannotStart { how: h, .. }
            | Exit::NotKeptUp { how: h, .. } => h,
        }
    }

    /// The process that ended the run.
    pub fn role(&self) -> Role {
        match self {
            Exit::Control(_) => Role::Control,
            Exit::Simulator { .. } => Role::Simulator,
            Exit::CannotStart { role, .. } | Exit::NotKeptUp { role, .. } => *role,
        }
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Control(e) => write!(f, "control exited ({e})"),
            Exit::Simulator { what, how } => write!(f, "the simulated {what} exited ({how})"),
            Exit::CannotStart { role, how } => {
                write!(f, "{} could not start ({how}); not restarted", role.name())
            }
            Exit::NotKeptUp {
                role,
                how,
                restarts,
            } => write!(
                f,
                "{} could not be kept up: it exited {restarts} times in the restart window (last: {how})",
                role.name()
            ),
        }
    }
}

/// Restart limits of camera and vision, from `[processes]`.
#[derive(Debug, Clone, Copy)]
struct RestartPolicy {
    backoff_s: f64,
    window_s: f64,
    max: u32,
}

/// The running processes of one system.
#[derive(Debug)]
pub struct Supervisor {
    simulator: Option<Proc>,
    control: Proc,
    camera: Proc,
    vision: Proc,
    /// `servo-bridge`, when `bridge.enabled`.
    bridge: Option<Proc>,
    policy: RestartPolicy,
    out: PathBuf,
    /// The serial port control talks on (the simulator's pseudo-terminal, or the VAL II's).
    pub port: String,
    /// CLOCK_MONOTONIC at the run's start, ns: every process's run time counts from it.
    pub epoch_ns: u64,
    /// The controller on the other end (valii-sim, rsi-sim or egm-sim when simulated).
    robot: servo_config::link::Robot,
}

impl Supervisor {
    /// Starts the system of `cfg` (already resolved and written to `cfg_path`), logs in `out`:
    /// the simulator first when the port is `sim` (told `sim_faults`), then control, then the
    /// camera and vision where enabled.
    pub fn start(
        cfg: &SystemConfig,
        cfg_path: &Path,
        out: &Path,
        sim_faults: &SimFaults,
    ) -> anyhow::Result<Self> {
        let cfg_arg = cfg_path.display().to_string();
        let log = |n: &str| out.join(format!("{n}.log"));
        let world = out.join("run");
        let _ = std::fs::remove_dir_all(&world);
        std::fs::create_dir_all(&world).with_context(|| format!("creating {}", world.display()))?;
        let base_env = vec![("SERVO_RUN_DIR".to_string(), world.display().to_string())];

        let robot = cfg.link.robot;
        let backend = crate::backend::backend(robot);
        let udp = robot.is_udp();
        let (mut simulator, port) = if cfg.link.port == servo_config::link::Port::Simulator {
            let name = robot.simulator();
            let p = Proc::new(
                Role::Simulator,
                binary(name)?,
                backend.simulator_args(cfg, &cfg_arg, out, sim_faults),
                base_env.clone(),
                log(name),
            );
            let (p, port) = backend.start_simulator(p)?;
            (Some(p), port)
        } else if udp {
            // The controller sends to the address control announces (below).
            (None, String::new())
        } else {
            (None, cfg.link.port.to_string())
        };
        let epoch_ns = servo_rt::monotonic_ns();
        let mut env = base_env;
        env.push((EPOCH_ENV.to_string(), epoch_ns.to_string()));

        let mut control_args = vec!["--config".into(), cfg_arg.clone()];
        if !udp {
            control_args.extend(["--port".into(), port.clone()]);
        }
        control_args.extend(["--out".into(), out.display().to_string()]);
        let mut control = Proc::new(
            Role::Control,
            binary("servo-control")?,
            control_args,
            env.clone(),
            log("control"),
        );
        let port = if udp {
            // Control's first line says where it listens (`rsi udp ADDR:PORT`, `egm udp
            // ADDR:PORT`), once its real-time thread is ready; the simulated controller starts
            // sending there.
            let what = robot.protocol();
            let line = control.start_reading_first_line(Duration::from_secs(60))?;
            let addr = line
                .strip_prefix(&format!("{what} udp "))
                .with_context(|| {
                    format!("control's first line was {line:?}, expected `{what} udp ADDR:PORT`")
                })?
                .to_string();
            if let Some(sim) = simulator.as_mut() {
                sim.write_line(&addr)?;
            }
            format!("udp:{addr}")
        } else {
            control.start()?;
            port
        };
        let service = |role: Role, bin: &str| -> anyhow::Result<Proc> {
            Ok(Proc::new(
                role,
                binary(bin)?,
                vec!["--config".into(), cfg_arg.clone()],
                env.clone(),
                log(role.name()),
            ))
        };
        let mut camera = service(Role::Camera, "servo-camera")?;
        let mut vision = service(Role::Vision, "servo-vision")?;
        if cfg.processes.camera.enabled {
            camera.start()?;
        }
        if cfg.processes.vision.enabled {
            vision.start()?;
        }
        let bridge = if cfg.bridge.enabled {
            let mut b = service(Role::Bridge, "servo-bridge")?;
            b.start()?;
            Some(b)
        } else {
            None
        };
        Ok(Self {
            simulator,
            control,
            camera,
            vision,
            bridge,
            policy: RestartPolicy {
                backoff_s: cfg.processes.restart_backoff_s,
                window_s: cfg.processes.restart_window_s,
                max: cfg.processes.max_restarts,
            },
            out: out.to_path_buf(),
            port,
            epoch_ns,
            robot,
        })
    }

    /// The log file of a process.
    pub fn log_of(&self, role: Role) -> PathBuf {
        let name = match role {
            Role::Simulator => self.robot.simulator(),
            r => r.name(),
        };
        self.out.join(format!("{name}.log"))
    }

    fn proc_mut(&mut self, role: Role) -> Option<&mut Proc> {
        match role {
            Role::Simulator => self.simulator.as_mut(),
            Role::Control => Some(&mut self.control),
            Role::Camera => Some(&mut self.camera),
            Role::Vision => Some(&mut self.vision),
            Role::Bridge => self.bridge.as_mut(),
        }
    }

    fn proc(&self, role: Role) -> Option<&Proc> {
        match role {
            Role::Simulator => self.simulator.as_ref(),
            Role::Control => Some(&self.control),
            Role::Camera => Some(&self.camera),
            Role::Vision => Some(&self.vision),
            Role::Bridge => self.bridge.as_ref(),
        }
    }

    /// Reaps exited processes and restarts camera, vision and the bridge when their back-off
    /// is over.
    /// `Some` when control or the simulator exited: the run cannot go on.
    pub fn watch(&mut self) -> anyhow::Result<Option<Exit>> {
        if let Some(e) = self.control.poll_exit() {
            return Ok(Some(Exit::Control(e)));
        }
        if let Some(e) = self.simulator.as_mut().and_then(Proc::poll_exit) {
            let backend = crate::backend::backend(self.robot);
            return Ok(Some(Exit::Simulator {
                what: backend.simulated(),
                how: backend.simulator_exit(&self.out, e),
            }));
        }
        let RestartPolicy {
            backoff_s,
            window_s,
            max,
        } = self.policy;
        for p in [&mut self.camera, &mut self.vision]
            .into_iter()
            .chain(self.bridge.as_mut())
        {
            if let Some(e) = p.poll_exit() {
                let needed = p.role != Role::Bridge;
                if p.could_not_start && needed {
                    return Ok(Some(Exit::CannotStart {
                        role: p.role,
                        how: e,
                    }));
                }
                let ok = p.schedule_restart(backoff_s, window_s, max);
                eprintln!(
                    "servo: {} exited ({e}); {}",
                    p.role.name(),
                    if ok {
                        "restarting"
                    } else {
                        "too many restarts in the window: leaving it down"
                    }
                );
                if !ok && needed {
                    return Ok(Some(Exit::NotKeptUp {
                        role: p.role,
                        how: e,
                        restarts: max as usize,
                    }));
                }
            }
            p.restart_if_due()?;
        }
        Ok(None)
    }

    /// Carries out one action (a planned fault, or an operator's restart).
    pub fn apply(&mut self, a: Action) -> anyhow::Result<()> {
        let role = a.role();
        let Some(p) = self.proc_mut(role) else {
            return Ok(());
        };
        eprintln!("servo: {} {} (pid {:?})", a.label(), role.name(), p.pid());
        match a {
            Action::Kill(_) => p.signal(libc::SIGKILL),
            Action::Stop(_) => p.signal(libc::SIGSTOP),
            Action::Cont(_) => p.signal(libc::SIGCONT),
            Action::Restart(_) => {
                p.stop(Duration::from_secs(2));
                p.start()?;
                p.restarts += 1;
            }
        }
        Ok(())
    }

    /// A process's own last error line in its log.
    pub fn last_error_line(&self, role: Role) -> Option<String> {
        self.proc(role).and_then(Proc::last_error_line)
    }

    /// A process's pid (none while it is down).
    pub fn pid(&self, role: Role) -> Option<u32> {
        self.proc(role).and_then(Proc::pid)
    }

    /// A process as the status reports it: pid (0 while down) and restarts.
    pub fn status_of(&self, role: Role) -> ProcessStatusV1 {
        self.proc(role)
            .map(|p| ProcessStatusV1 {
                pid: p.pid().unwrap_or(0),
                restarts: p.restarts,
            })
            .unwrap_or_default()
    }

    /// Times vision was started again, after an exit or on purpose.
    pub fn vision_restarts(&self) -> u32 {
        self.vision.restarts
    }

    /// Ends the run: control first (it ends ALTER), then vision (continued first, should a
    /// planned stop be on), the camera and the simulator.
    ///
    /// With RSI and EGM the simulated controller stops first, as the KRL program's RSI_OFF or
    /// the RAPID program's EGMStop would: its summary then counts only the cycles control was
    /// there to answer.
    pub fn stop(&mut self) {
        if crate::backend::backend(self.robot).simulator_stops_first()
            && let Some(s) = self.simulator.as_mut()
        {
            s.stop(Duration::from_secs(5));
        }
        self.control.stop(Duration::from_secs(5));
        self.vision.signal(libc::SIGCONT);
        self.vision.stop(Duration::from_secs(2));
        self.camera.stop(Duration::from_secs(2));
        if let Some(b) = self.bridge.as_mut() {
            b.stop(Duration::from_secs(2));
        }
        if let Some(s) = self.simulator.as_mut() {
            s.stop(Duration::from_secs(5));
        }
    }
}
