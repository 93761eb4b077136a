//! What `agv-sim` is asked to run ([`RunOptions`], its command line) and the world it loads
//! from them ([`RunOptions::load_world`]).

use std::path::PathBuf;

use crate::fault::{Fault, Origin};
use crate::{World, WorldError};

/// The simulator's run: the `agv-sim` options other than a subcommand.
#[derive(Debug, Clone, clap::Args)]
pub struct RunOptions {
    /// The world file (walls, obstacles, poles, reflectors, start, goal, noise).
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    pub world: PathBuf,
    /// Seed of every noise source (default: the world's).
    #[arg(long, env = "AGV_SIM_SEED")]
    pub seed: Option<u64>,
    /// The vehicle configuration: the CAN interface and node ids of the drives, their
    /// velocity unit, the NAV200's link. The simulator's own by default (the user-space CAN
    /// bus `user:sim`), so that `agv-sim --world FILE` alone runs.
    #[arg(long, default_value = DEFAULT_CONFIG)]
    pub config: PathBuf,
    /// The CAN interface of the drives (default: the configuration's `devices.can.interface`).
    #[arg(long)]
    pub can: Option<String>,
    /// Address of the LMS151's CoLa-B port (default: the configuration's
    /// `devices.laser.address` when its dialect is CoLa-B, else none).
    #[arg(long)]
    pub laser_cola_b: Option<String>,
    /// Address of the LMS151's CoLa-A port (default: the configuration's
    /// `devices.laser.address` when its dialect is CoLa-A, else none).
    #[arg(long)]
    pub laser_cola_a: Option<String>,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Ignore the world's slip (encoder odometry then equals truth within quantisation).
    #[arg(long)]
    pub no_slip: bool,
    /// Faults of the emulated hardware, `KIND[:ARG]@T[+D]`, comma separated or repeated:
    /// `drive-silent:right|left|both@T+D`, `scanner-drop@T`, `nav200-garbage@T+D`
    /// (`agv demo --fault` passes its simulator faults in AGV_SIM_FAULTS).
    #[arg(
        long = "fault",
        env = "AGV_SIM_FAULTS",
        value_delimiter = ',',
        value_name = "FAULT"
    )]
    pub faults: Vec<Fault>,
    /// What the fault times count from: the first goal seen on the bus, or the start.
    #[arg(long, value_enum, default_value_t = FaultOrigin::Goal)]
    pub fault_origin: FaultOrigin,
}

/// The configuration `agv-sim` runs with when none is given: the simulator's.
pub const DEFAULT_CONFIG: &str = "deploy/config/sim.toml";

/// `--fault-origin`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FaultOrigin {
    /// The first goal the simulator sees on the bus (what `agv demo --fault` times mean).
    Goal,
    /// The simulator's start (sim time 0).
    Start,
}

impl FaultOrigin {
    /// The schedule's origin.
    pub fn origin(self) -> Origin {
        match self {
            Self::Goal => Origin::FirstGoal,
            Self::Start => Origin::Start,
        }
    }
}

impl RunOptions {
    /// The world file with the seed and slip of the options.
    pub fn load_world(&self) -> Result<World, WorldError> {
        let mut world = World::load(&self.world)?;
        if let Some(seed) = self.seed {
            world.seed = seed;
        }
        if self.no_slip {
            world.slip = crate::world::Slip::default();
        }
        Ok(world)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunOptions,
    }

    #[test]
    fn the_defaults_are_the_simulators_and_the_origin_is_the_first_goal() {
        let opts = Cli::parse_from(["agv-sim"]).run;
        assert_eq!(opts.config, PathBuf::from(DEFAULT_CONFIG));
        assert_eq!(opts.fault_origin.origin(), Origin::FirstGoal);
        let opts = Cli::parse_from(["agv-sim", "--fault-origin", "start"]).run;
        assert_eq!(opts.fault_origin.origin(), Origin::Start);
    }

    #[test]
    fn a_world_that_cannot_be_read_is_an_error_naming_it() {
        let opts = Cli::parse_from(["agv-sim", "--world", "/nonexistent/world.toml"]).run;
        let e = opts.load_world().expect_err("no such file");
        assert!(e.to_string().contains("/nonexistent/world.toml"), "{e}");
    }
}
