//! estimator: the EKF-SLAM of the vehicle as a process, a thin loop around
//! [`agv_estimator::Node`] (whose documentation gives every rule). Its start (the checkpoint,
//! `estimator.checkpoint_path`, read once and judged by the node; the landmark map,
//! `estimator.map_file`, unreadable or malformed: a configuration error, exit 2) is
//! [`agv_estimator::startup`]; the loop (ports, WaitSet dispatch, checkpoint writer, the map
//! saved to `estimator.save_map_file` on a clean stop) is [`agv_estimator::process`].

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;

use agv_estimator::{process, startup};
use agv_ipc::clock::monotonic_ns;
use agv_runtime::SpinArgs;
use clap::Parser;
use tracing::error;

/// The EKF-SLAM estimator.
#[derive(Debug, Parser)]
#[command(name = "estimator", version, about)]
struct Args {
    /// The vehicle configuration (`[vehicle]`, `[control]`, `[estimator]` and `[start]` are
    /// used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    #[command(flatten)]
    spin: SpinArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("estimator");
    let config = match agv_runtime::load_config(&args.config, "estimator") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let started = match startup::start(&config, monotonic_ns()) {
        Ok(s) => s,
        Err(e) => return agv_runtime::config_error("estimator", &args.config, e.key(), e),
    };
    let strategy = args.spin.strategy(started.node.params().control_period_s);
    let (ckpt, save_map) = (&started.checkpoint_path, &started.save_map);
    match process::run(started.node, ckpt, save_map, strategy) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            error!(%e, "estimator failed");
            ExitCode::from(1)
        }
    }
}
