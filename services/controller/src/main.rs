//! controller: the backstepping tracking controller as a process, a thin loop around
//! [`agv_controller::Node`] (whose module documentation gives the rules); the loop itself,
//! its ports and counters are [`agv_controller::process`].

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use agv_controller::{Node, params_from_config, process};
use agv_ipc::clock::monotonic_ns;
use agv_runtime::SpinArgs;
use clap::Parser;
use tracing::error;

/// The trajectory tracking controller.
#[derive(Debug, Parser)]
#[command(name = "controller", version, about)]
struct Args {
    /// The vehicle configuration (`[vehicle]`, `[control]` and `[controller]` are used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    #[command(flatten)]
    spin: SpinArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("controller");
    let config = match agv_runtime::load_config(&args.config, "controller") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let params = params_from_config(&config);
    let node = match Node::new(params, monotonic_ns()) {
        Ok(n) => n,
        Err(e) => {
            eprintln!(
                "controller: configuration error: {}: {e}",
                args.config.display()
            );
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    let deadline = Duration::from_secs_f64(params.pose_timeout_s);
    let strategy = args.spin.strategy(config.control.period_s);
    match process::run(node, deadline, strategy) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            error!("{e}");
            eprintln!("controller: {e}");
            ExitCode::from(1)
        }
    }
}
