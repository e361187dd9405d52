//! `servo view --remote ENDPOINT [--cell NAME]... [--listen ADDR]`: the live page of several
//! cells on one desk, each through its bridge (servo-desk). It serves until Ctrl-C (or
//! `--duration-s`); cells that come and go while it runs appear, are marked down, and come
//! back on their own.

use std::{
    net::SocketAddr,
    process::ExitCode,
    sync::atomic::Ordering,
    time::{Duration, Instant},
};

use clap::Args;
use servo_desk::DeskSetup;

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// The cells' bridges or a Zenoh router (`tcp/HOST:PORT`; repeatable).
    #[arg(long, value_name = "ENDPOINT", required = true)]
    pub remote: Vec<String>,
    /// Only these cells (key name, `system.name` or `system.service_prefix`; repeatable).
    #[arg(long, value_name = "NAME")]
    pub cell: Vec<String>,
    /// Where the page is served: loopback by default; anywhere else every request needs the
    /// token.
    #[arg(long, default_value = "127.0.0.1:8090")]
    pub listen: SocketAddr,
    /// The page's token (default: one generated and printed with the URL).
    #[arg(
        long,
        env = "SERVO_VIEW_TOKEN",
        hide_env_values = true,
        default_value = ""
    )]
    pub token: String,
    /// A Zenoh configuration file to start from (TLS certificates, credentials).
    #[arg(long)]
    pub zenoh_config: Option<String>,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
}

pub fn run(a: ViewArgs) -> anyhow::Result<ExitCode> {
    let stop = super::stop_flag()?;
    let running = servo_desk::start(&DeskSetup {
        endpoints: a.remote.clone(),
        zenoh_config: a.zenoh_config.clone(),
        listen: a.listen,
        token: a.token.clone(),
        only: a.cell.clone(),
    })?;
    eprintln!(
        "servo view: the cells at {} on {} ({})",
        a.remote.join(", "),
        running.url,
        if running.loopback {
            "loopback: viewing is open to this machine, the buttons need the token"
        } else {
            "NOT loopback: every request needs the token"
        }
    );
    let until = a
        .duration_s
        .map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        std::thread::sleep(Duration::from_millis(100));
    }
    running.stop();
    Ok(ExitCode::SUCCESS)
}
