//! `agv config`: check and show vehicle configuration files.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub(crate) enum ConfigCommand {
    /// Validate a configuration file: prints `ok` or one error line naming the file, the
    /// line and the key, and exits 2 on error.
    Check {
        /// The vehicle configuration (TOML).
        file: PathBuf,
        /// Also print the effective configuration, defaults filled in, as JSON.
        #[arg(long)]
        print: bool,
    },
}

/// Runs one `agv config` subcommand.
pub(crate) fn run(command: &ConfigCommand) -> ExitCode {
    match command {
        ConfigCommand::Check { file, print } => check(file, *print),
    }
}

fn check(file: &Path, print: bool) -> ExitCode {
    match agv_config::load(file) {
        Ok(config) => {
            if print {
                match serde_json::to_string_pretty(&config) {
                    Ok(json) => println!("{json}"),
                    Err(e) => {
                        eprintln!("agv config check: cannot print the configuration: {e}");
                        return ExitCode::from(1);
                    }
                }
            } else {
                println!("ok: {} (schema {})", file.display(), config.schema_version);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("agv config check: {e}");
            ExitCode::from(agv_config::EXIT_BAD_CONFIG as u8)
        }
    }
}
