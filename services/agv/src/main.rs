//! `agv`: the one command-line front end of the AGV stack.
//!
//! Each subcommand is a thin shell over library code; errors are one line on stderr, and the
//! exit code says what kind of failure it was (2: bad input or configuration).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// The AGV stack's command-line front end.
#[derive(Debug, Parser)]
#[command(name = "agv", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check and show vehicle configuration files.
    #[command(subcommand)]
    Config(ConfigCommand),
    /// Run the whole vehicle against the simulator and report (not available yet).
    Demo,
}

#[derive(Debug, Subcommand)]
enum ConfigCommand {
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Config(ConfigCommand::Check { file, print }) => config_check(&file, print),
        Command::Demo => {
            eprintln!(
                "agv demo: not available yet: it needs the simulator and the process set, \
                 which are still being built (see the open issues)"
            );
            ExitCode::from(1)
        }
    }
}

fn config_check(file: &std::path::Path, print: bool) -> ExitCode {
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
