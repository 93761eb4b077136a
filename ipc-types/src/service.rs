//! Versioned service names: the only place a topic's name is spelled.
//!
//! A process opens a topic by its sample type ([`Topic`]); it never writes a name. When a
//! sample's layout changes, bump [`VERSION`] here and the `type_name` of the sample, so that
//! old and new processes refuse to connect instead of misreading each other.

use core::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;

use crate::samples::*;

/// Version of the shared-memory contract, the `v1` of every service name.
pub const VERSION: u32 = 1;

/// The prefix every service name of this contract starts with.
pub const PREFIX: &str = "agv/v1/";

/// A sample type and the topic it travels on.
pub trait Topic: ZeroCopySend + Copy + Debug + Default + 'static {
    /// Full iceoryx2 service name, `agv/v1/...`.
    const SERVICE: &'static str;
    /// Samples a late subscriber receives on connecting (the last `HISTORY` samples).
    const HISTORY: usize;
    /// Samples a subscriber's queue holds before the oldest is overwritten.
    const BUFFER: usize;
    /// The sample's header.
    fn header(&self) -> &Header;
    /// The sample's header, mutably.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! topics {
    ($($(#[$meta:meta])* $konst:ident => $ty:ty, $name:literal, history = $h:expr, buffer = $b:expr;)*) => {
        $(
            $(#[$meta])*
            pub const $konst: &str = concat!("agv/v1/", $name);

            impl Topic for $ty {
                const SERVICE: &'static str = $konst;
                const HISTORY: usize = $h;
                const BUFFER: usize = $b;
                fn header(&self) -> &Header {
                    &self.header
                }
                fn header_mut(&mut self) -> &mut Header {
                    &mut self.header
                }
            }
        )*

        /// Every service name of the contract, for tools that list or record them all.
        pub const ALL: &[&str] = &[$($konst),*];
    };
}

topics! {
    /// Both wheels' encoders once per SYNC, from can-driver.
    WHEEL_ODOMETRY => WheelOdometry, "wheel_odometry", history = 0, buffer = 16;
    /// Laser scans, from laser-driver.
    LASER_SCAN => LaserScan, "laser_scan", history = 0, buffer = 4;
    /// NAV200 reference poses, from nav200-reader.
    NAV_POSE => NavPose, "nav_pose", history = 0, buffer = 8;
    /// The estimator's pose, once per odometry sample.
    POSE_ESTIMATE => PoseEstimate, "pose_estimate", history = 1, buffer = 16;
    /// A pose given to the estimator (operator, `agv`, fleet manager). No history: a
    /// restarted estimator must never take an old one.
    INITIAL_POSE => InitialPose, "initial_pose", history = 0, buffer = 2;
    /// The estimator's landmark map, after each laser update.
    LANDMARK_MAP => LandmarkMap, "landmark_map", history = 1, buffer = 2;
    /// Navigation goals, from the operator or `agv demo`.
    GOAL => Goal, "goal", history = 1, buffer = 4;
    /// The planner's path, on every (re)plan.
    PATH => Path, "path", history = 1, buffer = 2;
    /// Wheel-speed commands, from the controller to can-driver.
    WHEEL_COMMAND => WheelCommand, "wheel_command", history = 0, buffer = 16;
    /// can-driver's receipt of each wheel command (latency of the control chain).
    COMMAND_RECEIPT => CommandReceipt, "command_receipt", history = 0, buffer = 64;
    /// The CAN bus and drives, from can-driver.
    DRIVE_STATUS => DriveStatus, "drive_status", history = 1, buffer = 4;
    /// The protective field's state, from can-driver (on every change and judged scan).
    SAFETY_FIELD => SafetyField, "safety_field", history = 1, buffer = 8;
    /// The planner's grid, for viewers.
    OCCUPANCY_GRID => OccupancyGrid, "occupancy_grid", history = 1, buffer = 1;
    /// The simulator's ground truth: evaluation only, never read by navigation.
    GROUND_TRUTH => GroundTruth, "ground_truth", history = 0, buffer = 16;
    /// The simulator's walkers (moving obstacles), with each ground truth: evaluation only.
    WALKER_TRUTH => WalkerTruth, "walker_truth", history = 0, buffer = 16;
    /// The simulator's faults of its emulated hardware (start, end, wheels commanded 0):
    /// the fault campaign's evaluation only.
    RIG_FAULT => RigFault, "rig_fault", history = 4, buffer = 16;
    /// The user-space virtual CAN bus; one instance per bus name (`agv/v1/can_bus/NAME`).
    CAN_BUS => CanBusFrame, "can_bus", history = 0, buffer = 256;
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn names_are_versioned_and_unique() {
        let mut seen = std::collections::HashSet::new();
        for name in ALL {
            assert!(name.starts_with(PREFIX), "{name}");
            assert!(seen.insert(*name), "duplicate service name {name}");
        }
        assert_eq!(PREFIX, format!("agv/v{VERSION}/"));
        assert_eq!(<LaserScan as Topic>::SERVICE, "agv/v1/laser_scan");
    }
}
