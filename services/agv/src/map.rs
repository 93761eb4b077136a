//! `agv map save`: the running estimator writes its landmark map now (to its
//! `estimator.save_map_file`, as on a clean stop); the logic is `agv_launcher::map_save`'s.

use std::process::ExitCode;

use clap::{Args, Subcommand};

use crate::output::{EXIT_BAD_INPUT, EXIT_FAILURE};

/// `agv map`.
#[derive(Debug, Subcommand)]
pub enum MapCommand {
    /// Ask the running estimator to write its confirmed landmarks now, to the file of its
    /// `estimator.save_map_file`, in the map format `estimator.map_file` and `agv demo --map`
    /// read. Prints the file and the landmarks written.
    Save(SaveArgs),
}

/// `agv map save`.
#[derive(Debug, Args)]
pub struct SaveArgs {
    /// Give up waiting for the estimator's answer after this long, s (above 0, at most
    /// 3600).
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    timeout: f64,
    /// IPC domain of the process set (default: the default domain, or AGV_IPC_DOMAIN).
    #[arg(long, env = "AGV_IPC_DOMAIN")]
    domain: Option<String>,
}

/// Runs `agv map`.
pub fn run(command: &MapCommand) -> ExitCode {
    match command {
        MapCommand::Save(args) => save(args),
    }
}

fn save(args: &SaveArgs) -> ExitCode {
    match agv_launcher::map_save::save_map(args.domain.as_deref(), args.timeout) {
        Ok(saved) => {
            println!(
                "the estimator wrote {} landmarks to {}{}",
                saved.landmarks,
                saved.path,
                if saved.path_cut {
                    "... (the path's first 256 bytes)"
                } else {
                    ""
                }
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("agv map save: {e}");
            let bad_input = matches!(
                e,
                agv_launcher::LaunchError::MapSave(agv_launcher::MapSaveProblem::BadTimeout { .. })
            );
            ExitCode::from(if bad_input {
                EXIT_BAD_INPUT
            } else {
                EXIT_FAILURE
            })
        }
    }
}
