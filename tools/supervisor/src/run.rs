//! One run of a system: the [`Supervisor`]'s processes, the [`FaultPlan`], the command channel
//! and the [`Monitor`] in one loop, every 20 ms, until the scenario's end (`servo demo`), an
//! operator's stop, Ctrl-C or SIGTERM, or the exit of control or the simulator. What the run saw
//! comes back as a [`Run`], for [`crate::report`] to turn into the run report.

use std::{
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

use anyhow::Context;
use servo_config::SystemConfig;
use servo_messages::{CommandKind, StatusV1, TextV1};
use servo_report::LatencyMetric;
use servo_scenario::Scenario;

use crate::{
    arming::ArmingSender,
    commands::{CommandServer, Incoming},
    live::LiveStatus,
    monitor::{Monitor, Observed},
    plan::{Action, FaultPlan},
    procs::Role,
    supervisor::{Exit, Supervisor},
};

/// `servo demo` runs the scenario to its end; `servo up` runs until it is stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Demo,
    Up,
}

/// What a run does besides supervising.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Sample each process's resident memory this often, seconds (0: never).
    pub memory_every_s: f64,
    /// Where the run shares its newest status with an in-process viewer (the live page).
    pub live: Option<Arc<LiveStatus>>,
}

/// One resident-memory sample of a process.
#[derive(Debug, Clone, Copy)]
pub struct MemorySample {
    pub role: Role,
    pub pid: u32,
    pub t_s: f64,
    pub rss_kib: u64,
}

/// One action carried out on a process during the run, planned or asked for.
#[derive(Debug, Clone, Copy)]
pub struct Done {
    /// Run seconds.
    pub t_s: f64,
    pub action: Action,
}

/// What a run saw, for its report.
#[derive(Debug)]
pub struct Run {
    /// The configuration every process read (resolved: out folder, finite duration).
    pub cfg: SystemConfig,
    /// The run's folder, absolute.
    pub out: PathBuf,
    pub scenario: Scenario,
    pub seen: Observed,
    /// Every action carried out, in order.
    pub done: Vec<Done>,
    /// Times vision was started again (after exits, planned, asked for).
    pub vision_restarts: u32,
    pub memory: Vec<MemorySample>,
    /// Wall time of the run, seconds.
    pub duration_s: f64,
    /// Why the run ended early, when control or the simulator exited, or camera or vision
    /// could not start or be kept up.
    pub failure: Option<Exit>,
    /// That process's own last error line (from its log), when it had one.
    pub failure_line: Option<String>,
    /// What the run was asked: a demo to the scenario's end, or `servo up` until stopped.
    pub mode: Mode,
}

impl Run {
    /// The times vision was SIGKILLed, run seconds.
    pub fn kill_times(&self) -> Vec<f64> {
        self.done
            .iter()
            .filter(|d| matches!(d.action, Action::Kill(Role::Vision)))
            .map(|d| d.t_s)
            .collect()
    }

    /// The first good pose after `t_s`, run seconds.
    pub fn poses_back_after(&self, t_s: f64) -> Option<f64> {
        self.seen
            .ok_pose_times
            .iter()
            .find(|t| **t > t_s + 0.001)
            .copied()
    }

    /// The run's vision faults for [`crate::tracking::outages`]: each kill, stop (with its
    /// SIGCONT) and restart of vision and each kill or restart of the camera, with when poses
    /// came back (after the SIGCONT of a stop).
    pub fn vision_faults(&self) -> Vec<crate::tracking::FaultTimes> {
        let mut out = Vec::new();
        for (i, d) in self.done.iter().enumerate() {
            let role = d.action.role();
            if !matches!(role, Role::Vision | Role::Camera) || matches!(d.action, Action::Cont(_)) {
                continue;
            }
            let kind = match role {
                Role::Camera => format!("{}-camera", d.action.label()),
                _ => d.action.label().to_string(),
            };
            // A stop lasts until its SIGCONT; poses come back after that.
            let cont_s = matches!(d.action, Action::Stop(_))
                .then(|| {
                    self.done[i + 1..]
                        .iter()
                        .find(|c| c.action == Action::Cont(role))
                        .map(|c| c.t_s)
                })
                .flatten();
            let back_s = match (d.action, cont_s) {
                (Action::Stop(_), None) => None,
                (_, Some(c)) => self.poses_back_after(c),
                _ => self.poses_back_after(d.t_s),
            };
            out.push(crate::tracking::FaultTimes {
                kind,
                at_s: d.t_s,
                cont_s,
                back_s,
            });
        }
        out
    }

    /// Per action on vision or the camera after which poses should come back (a kill, a
    /// continue, a restart): its time and the time of the first good pose after it (NaN when
    /// none came).
    pub fn recoveries(&self) -> Vec<(f64, f64)> {
        self.done
            .iter()
            .filter(|d| matches!(d.action.role(), Role::Vision | Role::Camera))
            .filter(|d| d.action.starts_recovery())
            .map(|d| (d.t_s, self.poses_back_after(d.t_s).unwrap_or(f64::NAN)))
            .collect()
    }
}

/// Resident set size of a process, KiB, from /proc.
fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

/// Writes the resolved configuration every process reads into `out`; returns it and its path.
fn resolve(mut cfg: SystemConfig, out: &Path) -> anyhow::Result<(SystemConfig, PathBuf)> {
    cfg.logging.out_dir = out.display().to_string();
    if !cfg.scenario.duration_s.is_finite() {
        cfg.scenario.duration_s = 1e9;
    }
    let path = out.join("config.toml");
    std::fs::write(&path, cfg.to_toml()).with_context(|| format!("writing {}", path.display()))?;
    Ok((cfg, path))
}

/// How often the supervisor keeps the run's files within their size and age limits, seconds.
const ROTATE_EVERY_S: f64 = 10.0;

/// The loop's state between two turns.
struct Turn {
    out: PathBuf,
    arming: ArmingSender,
    /// A good pose this recent (seconds) means the target is in view.
    in_view_s: f64,
    ramp_in_s: f64,
    rotate: servo_rotate::Policy,
    rotate_next_s: f64,
    sup: Supervisor,
    monitor: Monitor,
    commands: CommandServer,
    done: Vec<Done>,
    memory: Vec<MemorySample>,
    memory_next_s: f64,
    last_progress: String,
    stop_asked: bool,
}

impl Turn {
    fn status(&self, t_s: f64) -> StatusV1 {
        let seen = &self.monitor.seen;
        StatusV1 {
            t_s,
            tick: seen.last_tick,
            pose_samples: seen.pose_samples,
            missed_replies: seen.missed_replies,
            rejected_frames: seen.rejected_frames,
            control: self.sup.status_of(Role::Control),
            camera: self.sup.status_of(Role::Camera),
            vision: self.sup.status_of(Role::Vision),
            simulator: self.sup.status_of(Role::Simulator),
            bridge: self.sup.status_of(Role::Bridge),
            supervisor_pid: std::process::id(),
            holding: u32::from(seen.holding_now),
            armed: u32::from(seen.armed_now),
            last_second: TextV1::new(&self.last_progress),
        }
    }

    /// One command: its preconditions, what it does, the answer.
    fn answer(&mut self, cmd: &Incoming, t_s: f64) -> anyhow::Result<(bool, String)> {
        let who = cmd.command.who.as_str();
        Ok(match cmd.kind {
            Some(CommandKind::Status) => (true, "running".to_string()),
            Some(CommandKind::RestartVision) => {
                eprintln!("servo: restarting vision on request ({who})");
                self.act(Action::Restart(Role::Vision), t_s)?;
                let pid = self.sup.pid(Role::Vision).unwrap_or(0);
                (true, format!("vision restarted (pid {pid})"))
            }
            Some(CommandKind::Stop) => {
                eprintln!("servo: stop on request ({who})");
                self.stop_asked = true;
                (true, "ending ALTER and stopping".to_string())
            }
            Some(CommandKind::Arm) => {
                let seen = &self.monitor.seen;
                let in_view = seen
                    .last_ok_pose_s
                    .is_some_and(|p| t_s - p <= self.in_view_s);
                if self.sup.pid(Role::Control).is_none() {
                    (false, "control is not running".to_string())
                } else if seen.ticks == 0 {
                    (
                        false,
                        "ALTER has not started: no request from the controller yet".to_string(),
                    )
                } else if !in_view {
                    (
                        false,
                        format!(
                            "the target is not in view: no good pose in the last {:.1} s",
                            self.in_view_s
                        ),
                    )
                } else {
                    eprintln!("servo: arming on request ({who})");
                    self.arming.send(true)?;
                    (
                        true,
                        format!(
                            "armed: the correction fades in over {:.1} s",
                            self.ramp_in_s
                        ),
                    )
                }
            }
            Some(CommandKind::Disarm) => {
                eprintln!("servo: disarming on request ({who})");
                self.arming.send(false)?;
                (
                    true,
                    format!(
                        "disarmed: the correction fades out over {:.1} s, then zero corrections",
                        self.ramp_in_s
                    ),
                )
            }
            None => (false, format!("unknown command code {}", cmd.command.kind)),
        })
    }

    fn act(&mut self, a: Action, t_s: f64) -> anyhow::Result<()> {
        self.sup.apply(a)?;
        self.done.push(Done { t_s, action: a });
        Ok(())
    }

    /// Keeps what the run writes within `logging.rotate`: the processes' logs and the audit log
    /// (appended to through their own descriptors) are copied and truncated when full; the
    /// files control rotates itself are pruned by age.
    fn keep_files_in_bounds(&mut self, t_s: f64) {
        if t_s < self.rotate_next_s {
            return;
        }
        self.rotate_next_s = t_s + ROTATE_EVERY_S;
        let appended = Role::ALL
            .iter()
            .map(|r| self.sup.log_of(*r))
            .chain([self.out.join("audit.log")]);
        for path in appended {
            if let Err(e) = servo_rotate::copy_truncate(&path, &self.rotate) {
                eprintln!("servo: rotating {}: {e}", path.display());
            }
        }
        let rotated_by_control = LatencyMetric::ALL
            .iter()
            .map(|m| self.out.join(format!("{}.hlog", m.name())))
            .chain([self.out.join("telemetry.csv")]);
        for path in rotated_by_control {
            if let Err(e) = servo_rotate::prune(&path, &self.rotate) {
                eprintln!("servo: pruning {}: {e}", path.display());
            }
        }
    }

    fn sample_memory(&mut self, t_s: f64, every_s: f64) {
        if every_s <= 0.0 || t_s < self.memory_next_s {
            return;
        }
        self.memory_next_s = t_s + every_s;
        for role in [Role::Control, Role::Camera, Role::Vision, Role::Simulator] {
            if let Some(pid) = self.sup.pid(role)
                && let Some(rss_kib) = rss_kib(pid)
            {
                self.memory.push(MemorySample {
                    role,
                    pid,
                    t_s,
                    rss_kib,
                });
            }
        }
    }
}

/// Runs the system of `cfg` in `out` to the end `mode` sets, carrying out `plan`.
pub fn run(
    cfg: SystemConfig,
    out: &Path,
    mode: Mode,
    mut plan: FaultPlan,
    options: &RunOptions,
) -> anyhow::Result<Run> {
    crate::keep_off_rt_core(&cfg);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    // One system per prefix, held until the run ends: before anything is written or started.
    let _prefix_lock = crate::prefix_lock::take(&cfg.system.service_prefix, &out)?;
    let duration = cfg.scenario.duration_s;
    let (cfg, cfg_path) = resolve(cfg, &out)?;
    let prefix = cfg.system.service_prefix.clone();
    // Dead nodes of an earlier run (a crash, a SIGKILL) leave shared memory behind.
    {
        let node = servo_messages::ipc::node("supervisor-cleanup")?;
        let _ = node.try_cleanup_dead_nodes();
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }
    // The command channel: `servo status`, `servo restart vision`, `servo stop`, `servo arm`.
    let commands = CommandServer::open(&prefix, &out.join("audit.log"))?;
    let sup = Supervisor::start(&cfg, &cfg_path, &out, &plan.simulator)?;
    let scenario = Scenario::new(&cfg.scenario, &cfg.control.desired);
    let monitor = Monitor::new(&prefix, scenario.clone(), sup.epoch_ns)?;
    eprintln!(
        "servo: {} on {}; logs and histograms in {} (Ctrl-C ends ALTER and stops)",
        if mode == Mode::Demo { "demo" } else { "up" },
        sup.port,
        out.display()
    );
    let epoch_ns = sup.epoch_ns;
    let mut turn = Turn {
        out: out.clone(),
        arming: ArmingSender::open(&prefix)?,
        in_view_s: cfg.safety.pose_timeout_s.max(0.5),
        ramp_in_s: cfg.safety.ramp_in_s,
        rotate: cfg.logging.rotate.policy(),
        rotate_next_s: ROTATE_EVERY_S,
        sup,
        monitor,
        commands,
        done: Vec::new(),
        memory: Vec::new(),
        memory_next_s: 0.0,
        last_progress: String::new(),
        stop_asked: false,
    };
    let started = Instant::now();
    let mut last_line = Instant::now();
    let mut failure = None;
    let mut failure_line = None;
    let ended = loop {
        std::thread::park_timeout(Duration::from_millis(20));
        turn.monitor.drain();
        let t = servo_rt::monotonic_ns().saturating_sub(epoch_ns) as f64 * 1e-9;
        if stop.load(Ordering::Relaxed) {
            break "stopped by a signal (Ctrl-C or SIGTERM)".to_string();
        }
        if turn.stop_asked {
            break "stopped by the operator".to_string();
        }
        if t >= duration {
            break format!("the run's {duration:.0} s are over");
        }
        if let Some(e) = turn.sup.watch()? {
            let line = turn.sup.last_error_line(e.role());
            eprintln!(
                "servo: {}: stopping; see {}",
                e.to_string().to_uppercase(),
                turn.sup.log_of(e.role()).display()
            );
            if let (Some(l), false) = (&line, e.how() == "exit code 0") {
                eprintln!("servo: {} said: {l}", e.role().name());
            }
            let why = e.to_string();
            failure = Some(e);
            failure_line = line;
            break why;
        }
        while let Some(cmd) = turn.commands.receive()? {
            let (accepted, message) = turn.answer(&cmd, t)?;
            let status = turn.status(t);
            turn.commands.answer(cmd, accepted, &message, status)?;
        }
        let due: Vec<Action> = plan.due(t).collect();
        for a in due {
            turn.act(a, t)?;
        }
        if let Some(live) = &options.live {
            live.set(turn.status(t), epoch_ns);
        }
        turn.sample_memory(t, options.memory_every_s);
        turn.keep_files_in_bounds(t);
        if last_line.elapsed() >= Duration::from_secs(1) {
            last_line = Instant::now();
            let line = turn.monitor.progress(t);
            println!("{line}");
            turn.last_progress = line;
        }
    };
    if let Some(live) = &options.live {
        live.end(ended);
    }
    // The run is over here. What the camera sees while the processes stop is not tracking: RSI's
    // and EGM's simulators stop first and the arm with them, while the object goes on moving
    // (a 12 s EGM demo once counted 0.46 s of it, 22 mm).
    let ended_s = servo_rt::monotonic_ns().saturating_sub(epoch_ns) as f64 * 1e-9;
    turn.sup.stop();
    turn.monitor.drain();
    turn.monitor.seen.errors.retain(|e| e.t_s <= ended_s);
    Ok(Run {
        out,
        scenario,
        vision_restarts: turn.sup.vision_restarts(),
        seen: std::mem::take(&mut turn.monitor.seen),
        done: turn.done,
        memory: turn.memory,
        duration_s: started.elapsed().as_secs_f64(),
        failure,
        failure_line,
        mode,
        cfg,
    })
}
