//! fleet-adapter: the VDA 5050 2.1 interface of the vehicle, a thin main around
//! [`agv_fleet_adapter::adapter`] (the loop) and [`agv_fleet_adapter::Core`] (the protocol).
//!
//! The loop, every 10 ms, takes the broker's events (from the MQTT thread, which reconnects
//! with back-off), the newest PoseEstimate and every Path, SafetyField and WheelCommand,
//! hands each to the core with the time, publishes what it returns (MQTT while connected; the
//! Goal and the InitialPose on the shared memory always) and ticks it. On SIGTERM/SIGINT it
//! publishes `OFFLINE` and disconnects cleanly; if it dies, the broker publishes the last will
//! `CONNECTIONBROKEN`.
//!
//! The broker is `fleet.broker`, or `--broker` / `AGV_FLEET_BROKER` (how `agv run --broker`
//! reaches it through the launcher).

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;

use agv_config::fleet::split_broker;
use clap::Parser;
use tracing::error;

/// The VDA 5050 fleet adapter.
#[derive(Debug, Parser)]
#[command(name = "fleet-adapter", version, about)]
struct Args {
    /// The vehicle configuration (`[fleet]` is required; `[vehicle]` and `[controller]` are
    /// used for the factsheet and the goals).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// The broker, `host:port`, instead of `fleet.broker`.
    #[arg(long, env = "AGV_FLEET_BROKER")]
    broker: Option<String>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("fleet-adapter");
    let config = match agv_runtime::load_config(&args.config, "fleet-adapter") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let Some(mut fleet) = config.fleet.clone() else {
        eprintln!(
            "fleet-adapter: configuration error: {}: no [fleet] table (the broker and the vehicle's VDA 5050 identity)",
            args.config.display()
        );
        return ExitCode::from(agv_config::EXIT_BAD_CONFIG as u8);
    };
    if let Some(b) = args.broker.filter(|b| !b.is_empty()) {
        if let Err(e) = split_broker(&b) {
            eprintln!("fleet-adapter: --broker / AGV_FLEET_BROKER: {e}");
            return ExitCode::from(agv_config::EXIT_BAD_CONFIG as u8);
        }
        fleet.broker = b;
    }
    match agv_fleet_adapter::adapter::run(&config, &fleet) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            error!("{e}");
            eprintln!("fleet-adapter: {e}");
            ExitCode::from(1)
        }
    }
}
