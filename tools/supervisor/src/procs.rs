//! Child processes: start, watch, restart with backoff, stop in order.

use std::{
    io::{BufRead, BufReader},
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

use anyhow::{Context, bail};

/// The directory of the running `servo` binary, where the other binaries are.
pub fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the servo binary")?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

/// A binary next to `servo`.
pub fn binary(name: &str) -> anyhow::Result<PathBuf> {
    let p = bin_dir()?.join(name);
    if !p.exists() {
        bail!(
            "{} not found next to servo: build the workspace's binaries (cargo build --release --workspace --bins)",
            p.display()
        );
    }
    Ok(p)
}

/// Which process a child is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Simulator,
    Control,
    Camera,
    Vision,
    /// `servo-bridge` (`bridge.enabled`): restarted like camera and vision, never needed.
    Bridge,
}

impl Role {
    /// Every process, in the order reports list them.
    pub const ALL: [Role; 5] = [
        Role::Control,
        Role::Camera,
        Role::Vision,
        Role::Simulator,
        Role::Bridge,
    ];

    /// The role's name; the simulator's process is named after its robot
    /// (`servo_config::link::Robot::simulator`: valii-sim, rsi-sim, egm-sim).
    pub fn name(self) -> &'static str {
        match self {
            Role::Simulator => "simulator",
            Role::Control => "control",
            Role::Camera => "camera",
            Role::Vision => "vision",
            Role::Bridge => "bridge",
        }
    }
}

/// One supervised process.
#[derive(Debug)]
pub struct Proc {
    pub role: Role,
    program: PathBuf,
    args: Vec<String>,
    env: Vec<(String, String)>,
    log: PathBuf,
    pub child: Option<Child>,
    pub restarts: u32,
    restart_times: Vec<Instant>,
    next_start: Option<Instant>,
    pub last_exit: Option<String>,
    /// The last exit was [`servo_rt::exit::CANNOT_START`]: the process could not start (its
    /// configuration), and starting it again would fail the same way.
    pub could_not_start: bool,
    /// Its stdin is a pipe ([`Proc::pipe_stdin`]), written by [`Proc::write_line`].
    stdin_piped: bool,
    stdin: Option<std::process::ChildStdin>,
}

impl Proc {
    /// The process's name: its program's (`servo-control`, `rsi-sim`).
    pub fn name(&self) -> std::borrow::Cow<'_, str> {
        self.program
            .file_name()
            .map_or_else(|| self.role.name().into(), |n| n.to_string_lossy())
    }

    pub fn new(
        role: Role,
        program: PathBuf,
        args: Vec<String>,
        env: Vec<(String, String)>,
        log: PathBuf,
    ) -> Self {
        Self {
            role,
            program,
            args,
            env,
            log,
            child: None,
            restarts: 0,
            restart_times: Vec::new(),
            next_start: None,
            last_exit: None,
            could_not_start: false,
            stdin_piped: false,
            stdin: None,
        }
    }

    /// Starts it with its stdin a pipe (rsi-sim's `--to-stdin`).
    pub fn pipe_stdin(mut self) -> Self {
        self.stdin_piped = true;
        self
    }

    /// Writes one line to its stdin (when piped).
    pub fn write_line(&mut self, line: &str) -> anyhow::Result<()> {
        use std::io::Write;
        let name = self.name().into_owned();
        let s = self
            .stdin
            .as_mut()
            .with_context(|| format!("{name}'s stdin is not a pipe"))?;
        writeln!(s, "{line}")?;
        s.flush()?;
        Ok(())
    }

    /// The process's own last error line in its log (its `error:` line, else its last line),
    /// to show on the terminal when it could not start or ended the run.
    pub fn last_error_line(&self) -> Option<String> {
        last_error_line(&self.log)
    }

    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Starts the process, its stderr appended to its log file.
    pub fn start(&mut self) -> anyhow::Result<()> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args)
            .stdin(if self.stdin_piped {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .stdout(Stdio::null())
            .stderr(log);
        for (k, v) in &self.env {
            cmd.env(k, v);
        }
        let mut child = cmd
            .spawn()
            .with_context(|| format!("starting {}", self.program.display()))?;
        self.stdin = child.stdin.take();
        self.child = Some(child);
        self.next_start = None;
        Ok(())
    }

    /// Starts a process whose first stdout line is read (valii-sim's `pty <path>`).
    pub fn start_reading_first_line(&mut self, timeout: Duration) -> anyhow::Result<String> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)?;
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log);
        for (k, v) in &self.env {
            cmd.env(k, v);
        }
        let mut child = cmd
            .spawn()
            .with_context(|| format!("starting {}", self.program.display()))?;
        let stdout = child.stdout.take().context("no stdout")?;
        let (tx, rx) = std::sync::mpsc::channel();
        let mut rest = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)?;
        std::thread::spawn(move || {
            use std::io::Write;
            let mut r = BufReader::new(stdout);
            let mut line = String::new();
            let _ = r.read_line(&mut line);
            let _ = tx.send(line);
            // The rest of its output goes to its log, so the child never blocks on a full pipe.
            let mut next = String::new();
            while r.read_line(&mut next).map(|n| n > 0).unwrap_or(false) {
                let _ = rest.write_all(next.as_bytes());
                next.clear();
            }
        });
        self.child = Some(child);
        let line = rx
            .recv_timeout(timeout)
            .with_context(|| format!("{} printed nothing within {timeout:?}", self.name()))?;
        Ok(line.trim().to_string())
    }

    /// Reaps the child if it exited; returns its exit description.
    pub fn poll_exit(&mut self) -> Option<String> {
        let child = self.child.as_mut()?;
        match child.try_wait() {
            Ok(Some(status)) => {
                self.child = None;
                self.could_not_start =
                    status.code() == Some(i32::from(servo_rt::exit::CANNOT_START));
                let s = describe(status);
                self.last_exit = Some(s.clone());
                Some(s)
            }
            _ => None,
        }
    }

    /// Schedules a restart with exponential backoff; false when the restart window is exhausted.
    pub fn schedule_restart(&mut self, backoff_s: f64, window_s: f64, max: u32) -> bool {
        let now = Instant::now();
        self.restart_times
            .retain(|t| now.duration_since(*t).as_secs_f64() < window_s);
        if self.restart_times.len() as u32 >= max {
            return false;
        }
        let delay = backoff_s * 2f64.powi(self.restart_times.len().min(10) as i32);
        self.restart_times.push(now);
        self.next_start = Some(now + Duration::from_secs_f64(delay.min(5.0)));
        true
    }

    /// Starts the process if a scheduled restart is due.
    pub fn restart_if_due(&mut self) -> anyhow::Result<bool> {
        match self.next_start {
            Some(t) if Instant::now() >= t && self.child.is_none() => {
                self.start()?;
                self.restarts += 1;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    pub fn signal(&self, sig: i32) {
        if let Some(pid) = self.pid() {
            // SAFETY: plain kill(2) on our own child.
            unsafe { libc::kill(pid as i32, sig) };
        }
    }

    /// SIGTERM, then SIGKILL after `grace`; waits for the exit.
    pub fn stop(&mut self, grace: Duration) {
        let Some(child) = self.child.as_mut() else {
            return;
        };
        // SAFETY: plain kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let until = Instant::now() + grace;
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                self.last_exit = Some(describe(status));
                break;
            }
            if Instant::now() >= until {
                let _ = child.kill();
                let _ = child.wait();
                self.last_exit = Some("killed after the grace period".into());
                break;
            }
            std::thread::park_timeout(Duration::from_millis(10));
        }
        self.child = None;
    }
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".into(),
    }
}

/// The last line of `log` that says `error`, else its last non-empty line (a bounded read of
/// the file's end: logs are rotated, but may be large).
pub fn last_error_line(log: &Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(log).ok()?;
    let len = f.metadata().ok()?.len();
    let from = len.saturating_sub(64 * 1024);
    f.seek(SeekFrom::Start(from)).ok()?;
    let mut tail = Vec::new();
    f.read_to_end(&mut tail).ok()?;
    let text = String::from_utf8_lossy(&tail);
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines
        .iter()
        .rev()
        .find(|l| l.contains("error"))
        .or(lines.last())
        .map(|l| (*l).to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_error_line_is_the_process_own_words() {
        let dir = std::env::temp_dir().join(format!("servo-procs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("camera.log");
        std::fs::write(
            &log,
            "servo-camera: starting\nservo-camera: error: video.mp4 is 320x240, the intrinsics say 640x480\n\n",
        )
        .unwrap();
        assert_eq!(
            last_error_line(&log).as_deref(),
            Some("servo-camera: error: video.mp4 is 320x240, the intrinsics say 640x480")
        );
        std::fs::write(&log, "a\nlast words\n").unwrap();
        assert_eq!(last_error_line(&log).as_deref(), Some("last words"));
        assert_eq!(last_error_line(&dir.join("none.log")), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
