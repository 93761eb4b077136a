//! can-driver: the SYNC clock of the vehicle and the CANopen master of its two wheel drives.
//!
//! One WaitSet waits on the CAN interface, the WheelCommand and LaserScan topics and the
//! SYNC interval ([`agv_can_driver::EventLoop`]); [`agv_can_driver::Core`] does the rest. A WheelCommand goes to the drives'
//! RPDOs as soon as it arrives; without a fresh one the drives are commanded zero velocity.
//! Every LaserScan is judged by the protective field at once, and a stop goes to the drives
//! with it; the field's state is published on `safety_field` after every scan and change.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;

use agv_can_driver::logging::{log_scheduling, log_started, log_stopped};
use agv_can_driver::{Core, EventLoop, LoopError, Params, Ports, Timing, open_transport};
use agv_ipc::shutdown_requested;
use clap::Parser;
use tracing::error;

/// The CANopen master of the wheel drives.
#[derive(Debug, Parser)]
#[command(name = "can-driver", version, about)]
struct Args {
    /// The vehicle configuration (`[control]` and `[devices.can]` are used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// Busy-poll for new frames and commands up to this many µs before sleeping (0: always
    /// sleep). Spinning saves the CPU's wake-up latency at the price of CPU time.
    #[arg(long, default_value_t = 0)]
    spin_us: u64,
    /// Wake this many µs before each SYNC and spin until its time (0: sleep until it, with
    /// nanosecond resolution). The SYNC period's jitter is then the spin's instead of the
    /// CPU's wake-up latency, as long as the wake-up takes less than the lead; costs the lead
    /// in CPU time every period.
    #[arg(long, default_value_t = 0)]
    sync_lead_us: u64,
    /// Run the loop SCHED_FIFO at this priority (1-99; 0: normal scheduling), where the
    /// machine permits it (CAP_SYS_NICE or RLIMIT_RTPRIO); else it runs on at normal
    /// scheduling, and says so. A SYNC timer woken on a busy CPU then runs at once instead
    /// of after another process's time slice (the SYNC's millisecond outliers).
    #[arg(long, default_value_t = 0)]
    sync_priority: u8,
}

fn main() -> ExitCode {
    // Install the SIGTERM / SIGINT latch first: a stop requested during start-up is then a
    // controlled stop too, not the default action (killed).
    let _ = shutdown_requested();
    let args = Args::parse();
    agv_runtime::init_logging("can-driver");
    let config = match agv_runtime::load_config(&args.config, "can-driver") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let core = match Params::from_config(&config).and_then(Core::new) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("can-driver: configuration error: {e}");
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    let interface = &config.devices.can.interface;
    let ports = match Ports::open("can-driver") {
        Ok(p) => p,
        Err(e) => {
            eprintln!("can-driver: {e}");
            return ExitCode::from(1);
        }
    };
    // The CAN interface may not be up yet (the vehicle is still booting): retried.
    let Some(transport) = open_transport(interface, shutdown_requested) else {
        return ExitCode::SUCCESS;
    };
    log_scheduling(
        args.sync_priority,
        &agv_runtime::set_fifo_priority(args.sync_priority),
    );
    log_started(interface, core.params());
    let mut event_loop = EventLoop::new(core, transport.as_ref(), &ports);
    let timing = Timing {
        spin_us: args.spin_us,
        sync_lead_us: args.sync_lead_us,
    };
    let code = match event_loop.run(timing) {
        Ok(()) => ExitCode::SUCCESS,
        Err(LoopError::Wait(e)) => {
            error!(%e, "WaitSet failed");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("can-driver: {e}");
            ExitCode::from(1)
        }
    };
    // Whatever ended the loop, the wheels are brought to rest before the process exits.
    event_loop.controlled_stop();
    log_stopped(&transport.stats());
    code
}
