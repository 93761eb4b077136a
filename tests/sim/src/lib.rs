//! The pure core of the vehicle simulator of the HIL rig: the physics of the vehicle and what
//! its emulated devices measure in a world.
//!
//! The simulator is the hardware (DESIGN.md): a separate process owns a world and emulates
//! the LMS151, the NAV200 and the two CiA 402 drives over their real protocols. This crate is
//! what that process computes, with no clock, thread or socket (but [`rig`], the process's
//! loop): time and inputs are
//! arguments, and every noise comes from a seeded deterministic generator, one independent
//! stream per noise source, so a world's seed fixes a run bit for bit.
//!
//! The world itself (the file, its geometry, the footprint's clearance, the given map) is
//! agv-world's, a product crate the demo's report reads too; its modules are re-exported here
//! ([`world`], [`geometry`], [`export`]) so that a user of the simulator names one crate.
//!
//! - [`raycast`]: rays, the LMS151 scan ([`raycast::Lidar`]), the NAV200's line of sight;
//!   walkers (the world's moving obstacles) where they are at each beam's time.
//! - [`nav200`]: the NAV200's noisy pose.
//! - [`vehicle`]: the drives (lag, acceleration limit, timeout), slip, encoders, the true
//!   pose integrated with agv-model's exact arc, the collision check.
//! - [`rng`]: the generator.
//! - [`fault`]: the simulator's faults of its hardware (a silent drive, a dropped scanner
//!   connection, NAV200 garbage) and their schedule.
//! - [`rig`]: the one part with threads, sockets and a clock: the simulator process's loop
//!   around the rest ([`rig::run`]), which `src/main.rs` calls.
//!
//! The vehicle model itself (eqs. 1-6 and their inverse, the footprint) is agv-model's; this
//! crate only calls it.
//!
//! [`Sim`] bundles one world, its vehicle and its two sensors:
//!
//! ```
//! use agv_model::Twist;
//! use agv_sim::{Nav200Reading, Sim, World};
//!
//! let mut sim = Sim::new(World::paper_hall().unwrap());
//! for _ in 0..100 {
//!     // What the CAN emulation does on each RPDO; then 10 ms of physics.
//!     sim.vehicle.command_twist(Twist { v: 0.3, omega: 0.0 });
//!     sim.step(0.01).unwrap();
//! }
//! assert!((sim.pose().x - 1.65 - 0.27).abs() < 0.05); // 1 s at 0.3 m/s, less the motor lag
//! let scan = sim.scan(); // 541 beams, 0 = no echo
//! assert_eq!(scan.ranges.len(), 541);
//! let counts = sim.vehicle.encoder_counts(); // position actual (0x6064) of each drive
//! assert!(counts.right > 0);
//! assert!(matches!(sim.measure_nav200(), Nav200Reading::Position { .. }));
//! ```

#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod fault;
pub mod nav200;
pub mod raycast;
pub mod rig;
pub mod rng;
pub mod vehicle;

pub use agv_world::{
    Circle, ExportError, Layer, ObjectId, ObjectKind, OccupancyGrid, Polygon, Shape, Vec2, Walker,
    World, WorldError, export, export_map, geometry, walker, world,
};
pub use nav200::{Nav200, Nav200Reading};
pub use raycast::{Hit, Lidar, Scan, cast, cast_at, visible_reflectors};
pub use vehicle::{Drive, EncoderCounts, Side, StepError, Vehicle, clearance};

use agv_model::Pose2;

/// One simulated world with its vehicle and sensors.
#[derive(Debug, Clone)]
pub struct Sim {
    /// The world.
    pub world: World,
    /// The true vehicle.
    pub vehicle: Vehicle,
    /// The laser scanner.
    pub lidar: Lidar,
    /// The NAV200.
    pub nav200: Nav200,
}

impl Sim {
    /// The world's vehicle at its start pose, at rest, time 0, with the sensors seeded by the
    /// world.
    pub fn new(world: World) -> Self {
        Self {
            vehicle: Vehicle::new(&world),
            lidar: Lidar::new(&world),
            nav200: Nav200::new(&world),
            world,
        }
    }

    /// Advances the vehicle by `dt` seconds, then fires the walkers' start triggers
    /// (`start_when_within_m`) that the vehicle's new true position sets off, recording the
    /// vehicle's time in [`Walker::triggered_at`].
    pub fn step(&mut self, dt: f64) -> Result<(), StepError> {
        let stepped = self.vehicle.step(&self.world, dt);
        self.fire_walker_triggers();
        stepped
    }

    /// Fires the start triggers the vehicle's true position sets off now; true when one did.
    pub fn fire_walker_triggers(&mut self) -> bool {
        let (pose, t) = (self.vehicle.pose(), self.vehicle.time());
        let at = geometry::Vec2::new(pose.x, pose.y);
        let mut fired = false;
        for w in &mut self.world.walkers {
            if w.trigger_fires(at, t) {
                w.triggered_at = Some(t);
                fired = true;
            }
        }
        fired
    }

    /// One scan from the vehicle's current true pose, at the vehicle's time (the walkers
    /// where they are then).
    pub fn scan(&mut self) -> Scan {
        self.lidar
            .scan_at(&self.world, self.vehicle.time(), self.vehicle.pose())
    }

    /// One NAV200 measurement from the vehicle's current true pose.
    pub fn measure_nav200(&mut self) -> Nav200Reading {
        self.nav200.measure(&self.world, self.vehicle.pose())
    }

    /// The vehicle's true pose.
    pub fn pose(&self) -> Pose2 {
        self.vehicle.pose()
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn sim(within: f64) -> Sim {
        let text = format!(
            "seed = 1\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 5.0\ny = 0.0\n[[walker]]\nradius = 0.2\npath = [[2.0, 0.0], [2.0, -3.0]]\nspeed = 1.0\nstart_when_within_m = {within}\n"
        );
        Sim::new(World::parse(&text, std::path::Path::new("w.toml")).unwrap())
    }

    #[test]
    fn a_walker_starts_when_the_vehicle_comes_within_its_distance() {
        // The vehicle at rest 2 m from the walker's first waypoint.
        let mut far = sim(1.5);
        for _ in 0..10 {
            far.step(0.01).unwrap();
        }
        assert_eq!(far.world.walkers[0].triggered_at, None);
        let mut near = sim(2.5);
        near.step(0.01).unwrap();
        let t = near.world.walkers[0].triggered_at.expect("fired");
        assert!((t - 0.01).abs() < 1e-9, "{t}");
        near.step(0.01).unwrap();
        assert_eq!(near.world.walkers[0].triggered_at, Some(t), "fires once");
        let w = &near.world.walkers[0];
        assert!(w.position(t + 1.0).dist(geometry::Vec2::new(2.0, -1.0)) < 1e-9);
    }
}
