//! What the test rig publishes: the simulator's ground truth, its walkers and the faults it
//! does to its emulated hardware (evaluation only: no navigation process may subscribe to
//! them), and the frames of the user-space virtual CAN bus (for machines whose kernel has no
//! CAN).

use crate::{Header, assert_layout};

sample! {
    /// The simulator's true state of the vehicle. For evaluation only: no navigation process
    /// may subscribe to it.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct GroundTruth {
        /// Common header.
        pub header: Header,
        /// Simulated time in s since the simulator started.
        pub sim_time_s: f64,
        /// True x in m, world frame.
        pub x: f64,
        /// True y in m, world frame.
        pub y: f64,
        /// True heading in rad, world frame.
        pub theta: f64,
        /// True forward velocity in m/s.
        pub v: f64,
        /// True angular velocity in rad/s.
        pub omega: f64,
        /// True wheel angles in rad (right, left), before slip.
        pub wheel_angle_rad: [f64; 2],
        /// 1 while the vehicle touches an obstacle.
        pub collision: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 7],
    }
}
assert_layout!(GroundTruth, size = 96, align = 8, {
    header: 0, sim_time_s: 24, x: 32, y: 40, theta: 48, v: 56, omega: 64, wheel_angle_rad: 72,
    collision: 88
});

/// Walkers a [`WalkerTruth`] can hold.
pub const TRUTH_MAX_WALKERS: usize = 8;

sample! {
    /// One walker (a moving obstacle of the simulator's world) in [`WalkerTruth`].
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct WalkerState {
        /// True x of the walker's position in m, world frame.
        pub x: f64,
        /// True y in m, world frame.
        pub y: f64,
        /// Velocity along x in m/s, world frame (0 while it stands).
        pub vx: f64,
        /// Velocity along y in m/s, world frame.
        pub vy: f64,
        /// Radius of a circle about (x, y) that holds its footprint, m (the footprint itself is
        /// the world file's).
        pub radius_m: f64,
        /// 1 while it walks, 0 while it stands (before its start, after its last waypoint).
        pub walking: u8,
        /// 1 when it starts by distance (the world file's `start_when_within_m`), 0 when it
        /// starts at its start time.
        pub triggered: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 2],
        /// When it starts (started) walking, s of simulated time: its start time, or, starting by
        /// distance, the time the vehicle came that close (infinite until then).
        pub start_s: f32,
    }
}
assert_layout!(WalkerState, size = 48, align = 8, {
    x: 0, y: 8, vx: 16, vy: 24, radius_m: 32, walking: 40, triggered: 41, start_s: 44
});

sample! {
    /// The simulator's walkers (moving obstacles), published with each [`GroundTruth`] at the
    /// same simulated time: evaluation only, like the ground truth, never read by navigation.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct WalkerTruth {
        /// Common header.
        pub header: Header,
        /// Simulated time in s since the simulator started (that of the [`GroundTruth`] it goes
        /// with).
        pub sim_time_s: f64,
        /// Number of valid entries in `walkers` (the world's walkers, in the world file's order).
        pub count: u32,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 4],
        /// The walkers.
        pub walkers: [WalkerState; TRUTH_MAX_WALKERS],
    }
}
assert_layout!(WalkerTruth, size = 424, align = 8, {
    header: 0, sim_time_s: 24, count: 32, walkers: 40
});

impl WalkerTruth {
    /// The valid walkers (`count` clamped to the capacity).
    pub fn walkers(&self) -> &[WalkerState] {
        &self.walkers[..(self.count as usize).min(TRUTH_MAX_WALKERS)]
    }
}

code_enum! {
    /// A fault the simulator does to its emulated hardware ([`RigFault`]).
    RigFaultKind {
        /// A drive's CAN transceiver cut: it sends and hears nothing, its own state machine
        /// running on.
        DriveSilent = 1,
        /// The LMS151 closed its client's TCP connection.
        ScannerDrop = 2,
        /// The NAV200 answers with random bytes.
        Nav200Garbage = 3,
    }
}

code_enum! {
    /// What a [`RigFault`] sample reports.
    RigFaultPhase {
        /// The fault began at `sim_time_s`.
        Started = 1,
        /// The fault ended at `sim_time_s` (the link is back).
        Ended = 2,
        /// Drive silent: at `sim_time_s` both emulated drives command their motors 0 (the
        /// target each drive acts on: the RPDO's 0x60FF it heard, its own command timeout or
        /// its quick stop), `after_s` after the fault began.
        WheelsCommandedZero = 3,
    }
}

sample! {
    /// A fault of the simulator's emulated hardware, at its start, its end and (drive silent)
    /// when both wheels were commanded 0 at the drives. The rig's own topic, for the fault
    /// campaign's evaluation: no navigation process reads it.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct RigFault {
        /// Common header; `stamp_ns` is when the simulator did or saw it.
        pub header: Header,
        /// Simulated time of the event in s since the simulator started.
        pub sim_time_s: f64,
        /// From the fault's start to this event, s (0 for `Started`).
        pub after_s: f64,
        /// The fault's planned duration, s (0: a one-off event, such as a dropped connection).
        pub duration_s: f64,
        /// Per drive (right, left), from the fault's start to that drive commanding its motor
        /// 0, s; NaN while it has not (or the fault is not a drive's).
        pub drive_zero_after_s: [f64; 2],
        /// Index of the fault in the simulator's schedule (the order it was given in).
        pub index: u32,
        /// [`RigFaultKind`] code.
        pub kind: u8,
        /// [`RigFaultPhase`] code.
        pub phase: u8,
        /// Drive silent: the silent drives, bit 0 right, bit 1 left; 0 otherwise.
        pub drives: u8,
        /// Explicit padding, always zero.
        pub _reserved: u8,
    }
}
assert_layout!(RigFault, size = 72, align = 8, {
    header: 0, sim_time_s: 24, after_s: 32, duration_s: 40, drive_zero_after_s: 48,
    index: 64, kind: 68, phase: 69, drives: 70
});

impl RigFault {
    /// The kind, or `None` for a code this version does not know.
    pub fn kind(&self) -> Option<RigFaultKind> {
        RigFaultKind::from_code(self.kind)
    }

    /// The phase, or `None` for a code this version does not know.
    pub fn phase(&self) -> Option<RigFaultPhase> {
        RigFaultPhase::from_code(self.phase)
    }
}

sample! {
    /// One frame on the user-space virtual CAN bus (for machines whose kernel has no CAN).
    ///
    /// Every endpoint publishes the frames it sends and receives everyone else's; `sender`
    /// lets an endpoint skip its own, as a SocketCAN socket does.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct CanBusFrame {
        /// Common header.
        pub header: Header,
        /// Identity of the sending endpoint.
        pub sender: u64,
        /// SocketCAN id word: id plus the EFF (0x80000000), RTR (0x40000000) and ERR
        /// (0x20000000) flags.
        pub id_word: u32,
        /// Data length code, 0..=8.
        pub len: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 3],
        /// Data bytes; those past `len` are zero.
        pub data: [u8; 8],
    }
}
assert_layout!(CanBusFrame, size = 48, align = 8, {
    header: 0, sender: 24, id_word: 32, len: 36, data: 40
});
