//! Versioned service names: the only place a topic's name is spelled.
//!
//! A process opens a topic by its sample type ([`Topic`]); it never writes a name. When a
//! sample's layout changes, bump the contract's version literal (`contract_version!`), from
//! which [`VERSION`], [`PREFIX`], every service name and every sample's type name are built,
//! so that old and new processes refuse to connect instead of misreading each other.
//!
//! The `topics!` table below is the one list of topics: [`ALL`] and [`for_each_topic`] are
//! generated from it, and whatever handles every topic (the launcher's topic ages, the demo's
//! recorder, the live view, the MCAP and JSON writers) iterates them or is checked against
//! them.

use core::fmt::Debug;

use crate::ZeroCopySend;
use crate::bench::*;
use crate::map_save::*;
use crate::rig::*;
use crate::samples::*;

/// Version of the shared-memory contract, the `v1` of every service name.
pub const VERSION: u32 = contract_version!();

/// The prefix every service name of this contract starts with.
pub const PREFIX: &str = concat!("agv/v", contract_version!(), "/");

/// Who publishes a topic, and so who may read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TopicKind {
    /// The vehicle's own data: its drivers, estimator, planner, controller, operators.
    Vehicle,
    /// The test rig's ([`crate::rig`]): evaluation only, never read by navigation.
    Rig,
    /// The latency benchmark's ([`crate::bench`]).
    Bench,
}

/// Something done once per topic of the contract, generic over its sample type: the way a
/// tool handles "every topic" without its own list of them ([`for_each_topic`]).
pub trait TopicVisitor {
    /// Called once for each topic `T`.
    fn visit<T: Topic>(&mut self);
}

/// A sample type and the topic it travels on.
pub trait Topic: ZeroCopySend + Copy + Debug + Default + 'static {
    /// Full iceoryx2 service name, `agv/v1/...`.
    const SERVICE: &'static str;
    /// Samples a late subscriber receives on connecting (the last `HISTORY` samples).
    const HISTORY: usize;
    /// Samples a subscriber's queue holds before the oldest is overwritten.
    const BUFFER: usize;
    /// Who publishes the topic.
    const KIND: TopicKind;
    /// The sample's header.
    fn header(&self) -> &Header;
    /// The sample's header, mutably.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! topics {
    ($($(#[$meta:meta])* $konst:ident => $ty:ty, $name:literal, $kind:ident, history = $h:expr, buffer = $b:expr;)*) => {
        $(
            $(#[$meta])*
            pub const $konst: &str = concat!("agv/v", contract_version!(), "/", $name);

            impl Topic for $ty {
                const SERVICE: &'static str = $konst;
                const HISTORY: usize = $h;
                const BUFFER: usize = $b;
                const KIND: TopicKind = TopicKind::$kind;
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

        /// Calls `visitor.visit::<T>()` once for every topic of the contract, in the order
        /// of [`ALL`].
        pub fn for_each_topic(visitor: &mut impl TopicVisitor) {
            $(visitor.visit::<$ty>();)*
        }
    };
}

topics! {
    /// Both wheels' encoders once per SYNC, from can-driver.
    WHEEL_ODOMETRY => WheelOdometry, "wheel_odometry", Vehicle, history = 0, buffer = 16;
    /// Laser scans, from laser-driver.
    LASER_SCAN => LaserScan, "laser_scan", Vehicle, history = 0, buffer = 4;
    /// NAV200 reference poses, from nav200-reader.
    NAV_POSE => NavPose, "nav_pose", Vehicle, history = 0, buffer = 8;
    /// The estimator's pose, once per odometry sample.
    POSE_ESTIMATE => PoseEstimate, "pose_estimate", Vehicle, history = 1, buffer = 16;
    /// A pose given to the estimator (operator, `agv`, fleet manager). No history: a
    /// restarted estimator must never take an old one.
    INITIAL_POSE => InitialPose, "initial_pose", Vehicle, history = 0, buffer = 2;
    /// The estimator's landmark map, after each laser update.
    LANDMARK_MAP => LandmarkMap, "landmark_map", Vehicle, history = 1, buffer = 2;
    /// A request to the estimator to save its landmark map now (`agv map save`). No
    /// history: a restarted estimator must not act on an old one.
    MAP_SAVE_REQUEST => MapSaveRequest, "map_save_request", Vehicle, history = 0, buffer = 4;
    /// The estimator's answer to each MapSaveRequest.
    MAP_SAVE_RESULT => MapSaveResult, "map_save_result", Vehicle, history = 0, buffer = 4;
    /// Navigation goals, from the operator or `agv demo`.
    GOAL => Goal, "goal", Vehicle, history = 1, buffer = 4;
    /// The planner's path, on every (re)plan.
    PATH => Path, "path", Vehicle, history = 1, buffer = 2;
    /// Wheel-speed commands, from the controller to can-driver.
    WHEEL_COMMAND => WheelCommand, "wheel_command", Vehicle, history = 0, buffer = 16;
    /// can-driver's receipt of each wheel command (latency of the control chain).
    COMMAND_RECEIPT => CommandReceipt, "command_receipt", Bench, history = 0, buffer = 64;
    /// The CAN bus and drives, from can-driver.
    DRIVE_STATUS => DriveStatus, "drive_status", Vehicle, history = 1, buffer = 4;
    /// The protective field's state, from can-driver (on every change and judged scan).
    SAFETY_FIELD => SafetyField, "safety_field", Vehicle, history = 1, buffer = 8;
    /// The planner's grid, for viewers.
    OCCUPANCY_GRID => OccupancyGrid, "occupancy_grid", Vehicle, history = 1, buffer = 1;
    /// The simulator's ground truth: evaluation only, never read by navigation.
    GROUND_TRUTH => GroundTruth, "ground_truth", Rig, history = 0, buffer = 16;
    /// The simulator's walkers (moving obstacles), with each ground truth: evaluation only.
    WALKER_TRUTH => WalkerTruth, "walker_truth", Rig, history = 0, buffer = 16;
    /// The simulator's faults of its emulated hardware (start, end, wheels commanded 0):
    /// the fault campaign's evaluation only.
    RIG_FAULT => RigFault, "rig_fault", Rig, history = 4, buffer = 16;
    /// The user-space virtual CAN bus; one instance per bus name (`agv/v1/can_bus/NAME`).
    CAN_BUS => CanBusFrame, "can_bus", Rig, history = 0, buffer = 256;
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

    #[test]
    fn every_topic_is_visited_once_in_the_order_of_all() {
        struct Names(Vec<&'static str>, usize);
        impl TopicVisitor for Names {
            fn visit<T: Topic>(&mut self) {
                self.0.push(T::SERVICE);
                if T::KIND == TopicKind::Rig {
                    self.1 += 1;
                }
            }
        }
        let mut names = Names(Vec::new(), 0);
        for_each_topic(&mut names);
        assert_eq!(names.0, ALL);
        assert_eq!(
            names.1, 4,
            "ground truth, walkers, rig faults, the user-space CAN bus"
        );
    }

    #[test]
    fn type_names_carry_the_version() {
        let name = unsafe { <crate::rig::GroundTruth as ZeroCopySend>::type_name() };
        assert_eq!(name, format!("agv::v{VERSION}::GroundTruth"));
        let name = unsafe { <LaserScan as ZeroCopySend>::type_name() };
        assert_eq!(name, "agv::v1::LaserScan");
    }
}
