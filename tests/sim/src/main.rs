//! agv-sim: the hardware of the HIL rig, over the real protocols.
//!
//! `agv-sim --world FILE` runs the world in real time: the vehicle's physics at 1 kHz, two
//! CiA 402 drives on the CAN interface of the configuration, an LMS151 on TCP (at the
//! configuration's `devices.laser.address` in its dialect, 127.0.0.1:2112 CoLa-B in the
//! simulator's; the other dialect only with `--laser-cola-a/-b`) streaming ray-cast scans at
//! the world's scan rate, and
//! the ground truth on its own topic (for the evaluation only), and the world's walkers (moving
//! obstacles) on theirs with it. Any client can talk to it:
//! our drivers, can-utils, a third-party CoLa client.
//!
//! Without `--config` it runs on the simulator's configuration (`deploy/config/sim.toml`:
//! the drives on the user-space CAN bus `user:sim`). The LMS151 measures from power-up, as
//! the device does; the NAV200's pty link is removed when the simulator ends.
//!
//! Hardware faults for the fault campaign (`--fault`, or `AGV_SIM_FAULTS` from `agv demo
//! --fault`; see `agv_sim::fault`): a drive's CAN transceiver cut, the LMS151's client
//! connection closed, NAV200 garbage; timed from the first goal on the bus (the simulator is
//! the rig: it reads the goal only for that) or from its start, each start, end and "both
//! wheels commanded 0 at the drives" published on `agv/v1/rig_fault` and logged.
//!
//! `agv-sim export-map WORLD --out DIR` writes the given map (known objects only) in ROS
//! map_server format for the planner.

use std::path::PathBuf;
use std::process::ExitCode;

use agv_sim::World;
use agv_sim::rig::RunOptions;
use clap::{Parser, Subcommand};

/// The vehicle simulator.
#[derive(Debug, Parser)]
#[command(
    name = "agv-sim",
    version,
    about,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    #[command(flatten)]
    run: RunOptions,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Write the world's given map (known objects only) in ROS map_server format.
    ExportMap {
        /// The world file.
        world: PathBuf,
        /// Output directory.
        #[arg(long, default_value = ".")]
        out: PathBuf,
        /// Cell size, m.
        #[arg(long, default_value_t = 0.1)]
        resolution: f64,
        /// Base name of the YAML and PGM files.
        #[arg(long, default_value = "map")]
        name: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    agv_runtime::init_logging("agv-sim");
    match cli.command {
        Some(Cmd::ExportMap {
            world,
            out,
            resolution,
            name,
        }) => export(&world, &out, resolution, &name),
        None => run(&cli.run),
    }
}

fn export(world: &std::path::Path, out: &std::path::Path, resolution: f64, name: &str) -> ExitCode {
    let world = match World::load(world) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("agv-sim export-map: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("agv-sim export-map: cannot create {}: {e}", out.display());
        return ExitCode::from(1);
    }
    match agv_sim::export_map(&world, resolution, out, name) {
        Ok((yaml, pgm)) => {
            println!("{}", yaml.display());
            println!("{}", pgm.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("agv-sim export-map: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(opts: &RunOptions) -> ExitCode {
    let world = match opts.load_world() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            return ExitCode::from(2);
        }
    };
    let config = match agv_runtime::load_config(&opts.config, "agv-sim") {
        Ok(c) => c,
        Err(code) => return code,
    };
    match agv_sim::rig::run(world, &config, opts) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agv-sim: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
