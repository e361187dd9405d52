//! The operator's commands to a running system, all through the supervisor's command channel
//! (`<prefix>/commands`, see `servo_supervisor::commands`): `servo status`, `servo restart vision`,
//! `servo stop`, `servo arm`, `servo disarm`. They work the same under `servo up`, `servo demo`
//! and the shipped systemd unit (which runs `servo up`): nothing is read from files.

use std::{path::PathBuf, process::ExitCode, time::Duration};

use anyhow::bail;
use clap::Args;
use servo_config::SystemConfig;
use servo_messages::{CommandKind, CommandReplyV1};
use servo_supervisor::{SystemStatus, commands};

#[derive(Debug, Args)]
pub struct RestartArgs {
    /// The process to restart: only `vision` may be restarted while the arm servos.
    pub process: String,
    /// The configuration of the running system (for its service prefix).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub remote: super::remote::RemoteArgs,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The configuration of the running system (for its service prefix).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub remote: super::remote::RemoteArgs,
}

#[derive(Debug, Args)]
pub struct CommandArgs {
    /// The configuration of the running system (for its service prefix).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub remote: super::remote::RemoteArgs,
}

/// How long a command waits for the supervisor's answer.
const ANSWER_WITHIN: Duration = Duration::from_secs(10);

fn ask(config: Option<&std::path::Path>, kind: CommandKind) -> anyhow::Result<CommandReplyV1> {
    let cfg = SystemConfig::load(config)?;
    let who = format!("servo {}", kind.word().replace('-', " "));
    commands::send(&cfg.system.service_prefix, kind, &who, ANSWER_WITHIN)
}

/// Prints the answer; exit code 0 only when the command was carried out.
fn told(kind: CommandKind, r: &CommandReplyV1) -> ExitCode {
    let verdict = if r.accepted == 1 { "done" } else { "refused" };
    println!("servo {}: {verdict}: {}", kind.word(), r.message.as_str());
    if r.accepted == 1 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

pub fn restart(a: RestartArgs) -> anyhow::Result<ExitCode> {
    if a.process != "vision" {
        bail!(
            "servo restart: {:?} cannot be restarted while the arm servos; only `vision` can",
            a.process
        );
    }
    command(a.config.as_deref(), &a.remote, CommandKind::RestartVision)
}

/// One command, to the local system or, with `--remote`, to a cell through its bridge.
fn command(
    config: Option<&std::path::Path>,
    remote: &super::remote::RemoteArgs,
    kind: CommandKind,
) -> anyhow::Result<ExitCode> {
    if !remote.remote.is_empty() {
        return super::remote::command(remote, kind);
    }
    let r = ask(config, kind)?;
    Ok(told(kind, &r))
}

pub fn stop(a: CommandArgs) -> anyhow::Result<ExitCode> {
    command(a.config.as_deref(), &a.remote, CommandKind::Stop)
}

pub fn arm(a: CommandArgs) -> anyhow::Result<ExitCode> {
    command(a.config.as_deref(), &a.remote, CommandKind::Arm)
}

pub fn disarm(a: CommandArgs) -> anyhow::Result<ExitCode> {
    command(a.config.as_deref(), &a.remote, CommandKind::Disarm)
}

pub fn status(a: StatusArgs) -> anyhow::Result<ExitCode> {
    if !a.remote.remote.is_empty() {
        return super::remote::status(&a.remote, a.json);
    }
    let r = match ask(a.config.as_deref(), CommandKind::Status) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("servo status: no running system: {e:#}");
            return Ok(ExitCode::from(1));
        }
    };
    let s = SystemStatus::from(&r.status);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(ExitCode::SUCCESS);
    }
    print!("{s}");
    Ok(ExitCode::SUCCESS)
}
