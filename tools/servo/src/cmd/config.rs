//! `servo config default` and `servo config check FILE`.

use std::{path::PathBuf, process::ExitCode};

use clap::Subcommand;
use servo_config::{DEFAULT_TOML, SystemConfig};

#[derive(Debug, Subcommand)]
pub enum ConfigCmd {
    /// Print the embedded configuration of the simulated system.
    Default,
    /// Validate a configuration file; print the resolved configuration, or every error (exit 1).
    Check {
        /// The TOML file to check.
        file: PathBuf,
    },
}

pub fn run(cmd: ConfigCmd) -> anyhow::Result<ExitCode> {
    match cmd {
        ConfigCmd::Default => {
            print!("{DEFAULT_TOML}");
            Ok(ExitCode::SUCCESS)
        }
        ConfigCmd::Check { file } => match SystemConfig::from_file(&file) {
            Ok(cfg) => {
                println!(
                    "# {}: valid; the resolved configuration, every default filled in:",
                    file.display()
                );
                print!("{}", cfg.to_toml());
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => {
                eprintln!("servo config check: {e}");
                Ok(ExitCode::from(1))
            }
        },
    }
}
