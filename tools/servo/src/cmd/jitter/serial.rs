//! `servo jitter --serial PATH`: the period of the requests a VAL II (or valii-sim) sends on a
//! live link, and its jitter, without answering them.

use std::{path::Path, process::ExitCode};

use servo_config::SystemConfig;

use super::JitterArgs;

pub fn run(path: &Path, _args: &JitterArgs, _cfg: &SystemConfig) -> anyhow::Result<ExitCode> {
    anyhow::bail!(
        "--serial {}: measuring a live link is not available in this build yet",
        path.display()
    )
}
