//! live-view: the vehicle's topics live in Foxglove, a thin loop around
//! [`agv_live_view::Converter`].
//!
//! It starts the server ([`agv_live_view::server`]: the `foxglove` crate's WebSocket server
//! on a loopback port of its own, its tasks on one tokio worker thread, behind
//! [`agv_live_view::front`] on `live_view.address`, default `127.0.0.1:8765`, `--address`
//! overrides it, which accepts the protocol under both its names, `foxglove.websocket.v1`
//! and `foxglove.sdk.v1`), advertises the recording's channels ([`agv_live_view::channels`])
//! and runs the loop ([`agv_live_view::process`]: the 13 topics polled 50 times a second). The process
//! runs at niceness 10 (`--niceness`), below the control chain. With
//! `live_view.enabled = false` it exits at once (status 0). SIGTERM or SIGINT stop it.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use agv_live_view::server::Server;
use agv_live_view::{Converter, process};
use agv_report::safety::FieldGeometry;
use agv_runtime::LoopError;
use clap::Parser;
use tracing::{error, info, warn};

/// The live view: a Foxglove WebSocket server on the vehicle's topics.
#[derive(Debug, Parser)]
#[command(name = "live-view", version, about)]
struct Args {
    /// The vehicle configuration (`[live_view]`, `[vehicle]` and `[safety]` are used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// `IP:PORT` to listen on, instead of `live_view.address` (port 0: any free port).
    #[arg(long)]
    address: Option<SocketAddr>,
    /// When the address's port is taken (another process set on this machine), listen on
    /// any free port instead of failing (the port is logged). For the simulator's profile.
    #[arg(long)]
    any_port_if_busy: bool,
    /// Niceness of the process (0-19; 10 by default): the control chain's processes, at 0,
    /// take the CPU first when it is short.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(i32).range(0..=19))]
    niceness: i32,
    /// Look at the topics this often (Hz, 0.1 to 1000; 0: 1000). Samples queue between
    /// the looks (the topics' buffers hold 80 ms or more of each) and are all forwarded at
    /// the next one: a viewer needs no sub-millisecond latency. The subscribers poll: no
    /// publisher notifies this process, and it never wakes at the moments the control chain
    /// runs because a sample of the chain was published.
    #[arg(long, default_value_t = 50.0)]
    max_wake_hz: f64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("live-view");
    let config = match agv_runtime::load_config(&args.config, "live-view") {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !config.live_view.enabled {
        info!("live view disabled (live_view.enabled = false)");
        return ExitCode::SUCCESS;
    }
    let address = match args.address {
        Some(a) => a,
        None => match config.live_view.address.parse::<SocketAddr>() {
            Ok(a) => a,
            Err(e) => {
                let key = "live_view.address";
                return agv_runtime::config_error("live-view", &args.config, key, e);
            }
        },
    };
    // Below the control chain, before any thread is started (each inherits it).
    if let Err(e) = agv_runtime::set_niceness(args.niceness) {
        let niceness = args.niceness;
        warn!(niceness, error = %e, "cannot lower the priority; running at the default");
    }
    let server = match Server::start(address, args.any_port_if_busy) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("live-view: {e}");
            return ExitCode::from(1);
        }
    };
    let field = FieldGeometry::from_config(&config);
    let conv = Converter::new(config.vehicle.laser_offset_m, field);
    match process::run(server, conv, args.max_wake_hz) {
        Ok(()) => ExitCode::SUCCESS,
        Err(LoopError::Wait(e)) => {
            error!(%e, "WaitSet failed");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("live-view: {e}");
            ExitCode::from(1)
        }
    }
}
