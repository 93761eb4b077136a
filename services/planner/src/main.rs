//! planner: the D* Lite planner as a process, a thin loop around [`agv_planner::Node`]
//! (the loop, its ports and counters: [`agv_planner::process`]).
//!
//! It holds the given map (`planner.map`, a ROS map_server YAML; a relative path is relative
//! to the working directory, as the launcher's profiles expect; with no map, an all-unknown
//! grid of [`agv_planner::DEFAULT_UNKNOWN_EXTENT_M`] square around `[start]`, planned through
//! as free: the paper's partially known environment).

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;

use agv_planner::{NodeParams, grid_from_config, process};
use agv_runtime::LoopError;
use clap::Parser;
use tracing::error;

/// The D* Lite path planner.
#[derive(Debug, Parser)]
#[command(name = "planner", version, about)]
struct Args {
    /// The vehicle configuration (`[vehicle]`, `[planner]` and `[start]` are used). A relative
    /// `planner.map` is relative to the working directory.
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("planner");
    let config = match agv_runtime::load_config(&args.config, "planner") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let (grid, source) = match grid_from_config(&config) {
        Ok(g) => g,
        Err(e) => return agv_runtime::config_error("planner", &args.config, "planner.map", e),
    };
    match process::run(grid, &source, NodeParams::from_config(&config)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(LoopError::Wait(e)) => {
            error!(%e, "WaitSet failed");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("planner: {e}");
            ExitCode::from(1)
        }
    }
}
