//! The `valii-sim --pty` child of `servo link --sim` (ALTER over a pseudo-terminal): started
//! with the line speed and the configuration, its pty path read from its first line, its
//! report printed when it is stopped.

use anyhow::{Context, Result};

/// A `valii-sim --pty` child process.
pub struct SimChild {
    child: std::process::Child,
    pub path: String,
}

impl SimChild {
    pub fn spawn(
        baud: u32,
        config: Option<&std::path::Path>,
        duration_s: Option<f64>,
        extra: &[String],
    ) -> Result<Self> {
        use std::io::BufRead;
        let exe = std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.join("valii-sim")))
            .filter(|p| p.exists())
            .unwrap_or_else(|| "valii-sim".into());
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(["--pty", "--baud", &baud.to_string()])
            .stdout(std::process::Stdio::piped());
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        if let Some(d) = duration_s {
            cmd.args(["--duration-s", &(d + 10.0).to_string()]);
        }
        cmd.args(extra);
        let mut child = cmd
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        let mut line = String::new();
        let out = child.stdout.as_mut().context("valii-sim stdout")?;
        std::io::BufReader::new(out).read_line(&mut line)?;
        let path = line
            .strip_prefix("pty ")
            .map(|p| p.trim().to_string())
            .with_context(|| format!("valii-sim printed {line:?}, expected `pty <path>`"))?;
        Ok(Self { child, path })
    }

    /// Stops the simulator (SIGTERM) and prints its report.
    pub fn finish(mut self) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let mut rest = String::new();
        if let Some(out) = self.child.stdout.as_mut() {
            let _ = std::io::Read::read_to_string(out, &mut rest);
        }
        let _ = self.child.wait();
        for l in rest.lines() {
            println!("valii-sim: {l}");
        }
    }
}
