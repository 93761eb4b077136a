//! The samples exchanged by the process set, one type per topic.
//!
//! Conventions for every type here:
//! - `#[repr(C)]`, `Copy`, fixed size, no pointers: they live in iceoryx2 shared memory.
//! - Fixed-capacity arrays with a `count`; entries past `count` are ignored by readers and
//!   zero when written by our publishers.
//! - Enumerations are stored as a `u8` code with a typed accessor (`mode()`, `state()`...)
//!   that returns `None` for a code this version does not know, so a reader never
//!   reinterprets an unknown byte as an enum value.
//! - Right wheel first: index [`RIGHT`] = 0, [`LEFT`] = 1, as in eq. (3) of the paper.

use crate::assert_layout;
use crate::{Cia402State, NmtState};

/// Index of the right wheel / right drive in every per-wheel array.
pub const RIGHT: usize = 0;
/// Index of the left wheel / left drive in every per-wheel array.
pub const LEFT: usize = 1;

/// Beams a [`LaserScan`] can hold: 270 deg at 0.25 deg plus the closing beam.
pub const LASER_MAX_BEAMS: usize = 1081;
/// Landmarks a [`LandmarkMap`] can hold.
pub const MAP_MAX_LANDMARKS: usize = 256;
/// Points a [`Path`] can hold.
pub const PATH_MAX_POINTS: usize = 2048;
/// Cells an [`OccupancyGrid`] can hold (for example 256 x 256, or 400 x 160).
pub const GRID_MAX_CELLS: usize = 65_536;

sample! {
    /// The header that starts every sample.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct Header {
        /// Sequence number of this sample on its topic, starting at 0, +1 per sample.
        pub seq: u64,
        /// `CLOCK_MONOTONIC` in ns when the sample was made (`agv_ipc::clock::monotonic_ns` of the transport).
        pub stamp_ns: u64,
        /// Stamp of the sensor sample this one was derived from (equal to `stamp_ns` for a
        /// sensor sample). `stamp_ns - origin_ns` is the latency of the chain so far.
        pub origin_ns: u64,
    }
}
assert_layout!(Header, size = 24, align = 8, { seq: 0, stamp_ns: 8, origin_ns: 16 });

sample! {
    /// One wheel's encoder and drive state at one SYNC.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct WheelState {
        /// Wheel angle in rad, unwrapped (continuous across encoder counter overflow), after
        /// the gear ratio: the angle of the wheel, not of the motor shaft.
        pub position_rad: f64,
        /// Wheel angular velocity in rad/s (positive drives the vehicle forward).
        pub velocity_rad_s: f64,
        /// Raw CiA 402 statusword (0x6041).
        pub statusword: u16,
        /// [`Cia402State`] code decoded from the statusword.
        pub state: u8,
        /// 1 when the drive is in fault, silent past its heartbeat deadline, or its TPDO missed
        /// this SYNC; 0 otherwise.
        pub fault: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 4],
    }
}
assert_layout!(WheelState, size = 24, align = 8, {
    position_rad: 0, velocity_rad_s: 8, statusword: 16, state: 18, fault: 19
});

impl WheelState {
    /// The decoded drive state, `None` for an unknown code.
    pub fn state(&self) -> Option<Cia402State> {
        Cia402State::from_code(self.state)
    }
}

sample! {
    /// Both wheels' encoders at one SYNC: published by can-driver once per control period.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct WheelOdometry {
        /// Common header; `origin_ns` is the time the SYNC was sent.
        pub header: Header,
        /// Counter of the SYNC these positions answer (CiA 301 SYNC counter, or a running count).
        pub sync_counter: u32,
        /// Explicit padding, always zero.
        pub _reserved: u32,
        /// Right and left wheel, indexed by [`RIGHT`] and [`LEFT`].
        pub wheels: [WheelState; 2],
    }
}
assert_layout!(WheelOdometry, size = 80, align = 8, {
    header: 0, sync_counter: 24, wheels: 32
});

sample! {
    /// One laser scan, as published by laser-driver.
    ///
    /// Beam `i` (`i < count`) points at `start_angle_rad + i * angle_step_rad` in the scanner
    /// frame (REP-103: 0 rad straight ahead, counter-clockwise positive). SICK's own angle is
    /// this plus 90 deg.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct LaserScan {
        /// Common header; `origin_ns` is the time the telegram was received.
        pub header: Header,
        /// Scan counter of the device.
        pub scan_counter: u32,
        /// Telegram counter of the device.
        pub telegram_counter: u32,
        /// Device time of the scan, µs since the device started (wraps at 2^32).
        pub device_time_us: u32,
        /// Device time at transmission, µs since the device started (wraps at 2^32).
        pub transmit_time_us: u32,
        /// Angle of the first beam in rad.
        pub start_angle_rad: f64,
        /// Angle between consecutive beams in rad.
        pub angle_step_rad: f64,
        /// Time of one revolution in s (1 / scan frequency).
        pub scan_period_s: f32,
        /// Smallest valid range in m; shorter readings are invalid.
        pub range_min_m: f32,
        /// Largest valid range in m; longer readings are invalid.
        pub range_max_m: f32,
        /// Number of valid beams in `ranges` and `intensities`.
        pub count: u32,
        /// Ranges in m; 0.0 marks a beam with no echo.
        pub ranges: [f32; LASER_MAX_BEAMS],
        /// Echo intensities (RSSI), device units; 0 where the device sent none.
        pub intensities: [u16; LASER_MAX_BEAMS],
        /// Explicit padding, always zero.
        pub _reserved: [u8; 2],
    }
}
assert_layout!(LaserScan, size = 6560, align = 8, {
    header: 0, scan_counter: 24, device_time_us: 32, start_angle_rad: 40,
    angle_step_rad: 48, scan_period_s: 56, count: 68, ranges: 72, intensities: 4396
});

impl Default for LaserScan {
    fn default() -> Self {
        Self {
            header: Header::default(),
            scan_counter: 0,
            telegram_counter: 0,
            device_time_us: 0,
            transmit_time_us: 0,
            start_angle_rad: 0.0,
            angle_step_rad: 0.0,
            scan_period_s: 0.0,
            range_min_m: 0.0,
            range_max_m: 0.0,
            count: 0,
            ranges: [0.0; LASER_MAX_BEAMS],
            intensities: [0; LASER_MAX_BEAMS],
            _reserved: [0; 2],
        }
    }
}

impl LaserScan {
    /// The valid ranges (`count` clamped to the capacity).
    pub fn ranges(&self) -> &[f32] {
        &self.ranges[..(self.count as usize).min(LASER_MAX_BEAMS)]
    }

    /// The valid intensities (`count` clamped to the capacity).
    pub fn intensities(&self) -> &[u16] {
        &self.intensities[..(self.count as usize).min(LASER_MAX_BEAMS)]
    }

    /// Angle of beam `i` in rad, in the scanner frame.
    pub fn angle(&self, i: usize) -> f64 {
        self.start_angle_rad + i as f64 * self.angle_step_rad
    }
}

sample! {
    /// An absolute pose from the NAV200 reflector positioning system.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct NavPose {
        /// Common header; `origin_ns` is the time the reply was received.
        pub header: Header,
        /// x in m, world frame.
        pub x: f64,
        /// y in m, world frame.
        pub y: f64,
        /// Heading in rad, world frame, in (-pi, pi].
        pub theta: f64,
        /// Quality reported by the device (0-100; 0xFE / 0xFF mean no fix).
        pub quality: u8,
        /// Number of reflectors the device used.
        pub reflectors: u8,
        /// 1 when the device reported a position, 0 on an error reply or timeout.
        pub valid: u8,
        /// NAV200 error class of the last error reply (0 when valid).
        pub error_class: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 4],
    }
}
assert_layout!(NavPose, size = 56, align = 8, {
    header: 0, x: 24, y: 32, theta: 40, quality: 48, reflectors: 49, valid: 50
});

code_enum! {
    /// What the estimator's pose is based on.
    PoseStatus {
        /// No estimate yet: before the first odometry sample (reason `NoOdometry`), or no
        /// usable start pose after a restart (reason `AwaitingPose`: no recent checkpoint,
        /// waiting for an [`InitialPose`] or a NAV200 fix). x, y, theta mean nothing: do not
        /// plan or move on it.
        Initialising = 0,
        /// Encoders and landmarks: the normal state.
        Tracking = 1,
        /// Encoders only: no landmark update within the estimator's window.
        DeadReckoning = 2,
        /// The filter rejected its inputs (covariance lost positive definiteness).
        Diverged = 3,
        /// Encoders and landmarks, but the estimator's integrity checks found the estimate
        /// doubtful ([`PoseEstimate::reason`] says which): usable with care (slow down).
        Degraded = 4,
        /// The estimator does not trust its pose ([`PoseEstimate::reason`] says why): do not
        /// move on it.
        Lost = 5,
    }
}

code_enum! {
    /// Why a [`PoseEstimate`] has its [`PoseStatus`] (the worst finding of the estimator's
    /// integrity checks; `Nominal` with `Tracking`).
    PoseReason {
        /// Nothing to report.
        Nominal = 0,
        /// No odometry yet (or none within its deadline): the pose is not propagated.
        NoOdometry = 1,
        /// No usable start pose (no recent checkpoint, no NAV200 fix): waiting for an
        /// [`InitialPose`].
        AwaitingPose = 2,
        /// No landmark associated within the estimator's window.
        NoLandmarkUpdate = 3,
        /// The landmark innovations are too large for their covariance (mean normalised
        /// innovation squared over the window above its bound).
        Innovation = 4,
        /// Too few of the extracted landmark observations were associated over the window.
        AssociationRate = 5,
        /// Too few landmarks associated per scan over the window.
        FewLandmarks = 6,
        /// Scans reach the filter too far from the odometry's time.
        ScanSkew = 7,
        /// The position uncertainty exceeds its bound.
        Covariance = 8,
        /// The filter diverged.
        Diverged = 9,
    }
}

sample! {
    /// The estimator's pose of the vehicle, published once per WheelOdometry.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct PoseEstimate {
        /// Common header; `origin_ns` is carried from the WheelOdometry that caused it.
        pub header: Header,
        /// x in m, world frame.
        pub x: f64,
        /// y in m, world frame.
        pub y: f64,
        /// Heading in rad, world frame, in (-pi, pi].
        pub theta: f64,
        /// Covariance of (x, y, theta), row-major, m^2 / m rad / rad^2.
        pub covariance: [f64; 9],
        /// Forward velocity in m/s from the last odometry increment.
        pub v: f64,
        /// Angular velocity in rad/s from the last odometry increment.
        pub omega: f64,
        /// Landmarks in the filter's state.
        pub landmark_count: u32,
        /// [`PoseStatus`] code.
        pub status: u8,
        /// [`PoseReason`] code: why the status is what it is (0 = none).
        pub reason: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 2],
    }
}
assert_layout!(PoseEstimate, size = 144, align = 8, {
    header: 0, x: 24, y: 32, theta: 40, covariance: 48, v: 120, omega: 128,
    landmark_count: 136, status: 140, reason: 141
});

impl PoseEstimate {
    /// The status, `None` for an unknown code.
    pub fn status(&self) -> Option<PoseStatus> {
        PoseStatus::from_code(self.status)
    }

    /// The reason of the status, `None` for an unknown code.
    pub fn reason(&self) -> Option<PoseReason> {
        PoseReason::from_code(self.reason)
    }
}

sample! {
    /// A pose given to the estimator from outside (an operator, `agv`, a fleet manager's
    /// `initPosition`): the estimator starts again there, with this covariance and an empty map.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct InitialPose {
        /// Common header.
        pub header: Header,
        /// x in m, world frame.
        pub x: f64,
        /// y in m, world frame.
        pub y: f64,
        /// Heading in rad, world frame.
        pub theta: f64,
        /// Covariance of (x, y, theta), row-major, m^2 / m rad / rad^2; all zero: the
        /// estimator's own initial covariance.
        pub covariance: [f64; 9],
        /// Identity chosen by the sender.
        pub pose_id: u32,
        /// Explicit padding, always zero.
        pub _reserved: u32,
    }
}
assert_layout!(InitialPose, size = 128, align = 8, {
    header: 0, x: 24, y: 32, theta: 40, covariance: 48, pose_id: 120
});

sample! {
    /// One landmark of the map.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct Landmark {
        /// Identity, stable for the landmark's life in the filter.
        pub id: u32,
        /// Times the landmark was observed.
        pub sightings: u32,
        /// x in m, world frame.
        pub x: f64,
        /// y in m, world frame.
        pub y: f64,
        /// Covariance of (x, y), row-major, m^2.
        pub covariance: [f64; 4],
    }
}
assert_layout!(Landmark, size = 56, align = 8, { id: 0, sightings: 4, x: 8, y: 16, covariance: 24 });

sample! {
    /// The estimator's landmark map, published after each laser update.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct LandmarkMap {
        /// Common header; `origin_ns` is carried from the LaserScan that caused it.
        pub header: Header,
        /// Number of valid entries in `landmarks`.
        pub count: u32,
        /// Observations of this scan associated with a landmark.
        pub associated: u16,
        /// Observations of this scan that started a new (tentative) landmark.
        pub added: u16,
        /// The landmarks.
        pub landmarks: [Landmark; MAP_MAX_LANDMARKS],
    }
}
assert_layout!(LandmarkMap, size = 14368, align = 8, {
    header: 0, count: 24, associated: 28, added: 30, landmarks: 32
});

impl Default for LandmarkMap {
    fn default() -> Self {
        Self {
            header: Header::default(),
            count: 0,
            associated: 0,
            added: 0,
            landmarks: [Landmark::default(); MAP_MAX_LANDMARKS],
        }
    }
}

impl LandmarkMap {
    /// The valid landmarks (`count` clamped to the capacity).
    pub fn landmarks(&self) -> &[Landmark] {
        &self.landmarks[..(self.count as usize).min(MAP_MAX_LANDMARKS)]
    }
}

sample! {
    /// A navigation goal.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct Goal {
        /// Common header.
        pub header: Header,
        /// Goal x in m, world frame.
        pub x: f64,
        /// Goal y in m, world frame.
        pub y: f64,
        /// Goal heading in rad, world frame.
        pub theta: f64,
        /// Position tolerance in m: the goal is reached within this distance.
        pub position_tolerance_m: f64,
        /// Heading tolerance in rad.
        pub heading_tolerance_rad: f64,
        /// Identity chosen by the sender; a new id is a new goal.
        pub goal_id: u32,
        /// [`GoalCommand`] code: 0 drive to this goal; 1 cancel the goal in force (x, y, theta
        /// and the tolerances then mean nothing): the planner drops it and publishes an `Empty`
        /// path, the controller goes Idle and the vehicle stops.
        pub command: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 3],
    }
}
assert_layout!(Goal, size = 72, align = 8, {
    header: 0, x: 24, y: 32, theta: 40, position_tolerance_m: 48, heading_tolerance_rad: 56,
    goal_id: 64, command: 68
});

code_enum! {
    /// What a [`Goal`] sample asks for.
    GoalCommand {
        /// Drive to the goal.
        Go = 0,
        /// Cancel the goal in force: stop where the vehicle is.
        Cancel = 1,
    }
}

impl Goal {
    /// The command, `None` for an unknown code.
    pub fn command(&self) -> Option<GoalCommand> {
        GoalCommand::from_code(self.command)
    }

    /// A cancel of the goal in force, sent with `goal_id` (the sender's id for the cancel).
    pub fn cancel(goal_id: u32) -> Goal {
        Goal {
            goal_id,
            command: GoalCommand::Cancel.code(),
            ..Goal::default()
        }
    }
}

code_enum! {
    /// Outcome of a (re)plan.
    PathStatus {
        /// No plan (no goal yet, or the goal was cancelled).
        Empty = 0,
        /// A path from the vehicle to the goal.
        Valid = 1,
        /// The goal cannot be reached on the current grid.
        NoPath = 2,
        /// A valid path longer than [`PATH_MAX_POINTS`]; only its first points are here.
        Truncated = 3,
        /// The start or goal lies outside the grid or inside an obstacle.
        InvalidEndpoints = 4,
        /// The planner gave up on the goal: no path for `planner.give_up_s` (the Paths
        /// before this one say why: `NoPath` or `InvalidEndpoints`). It plans for it no more;
        /// a new `goal_id` is needed.
        GoalFailed = 5,
    }
}

sample! {
    /// One point of a [`Path`], world frame, m.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct PathPoint {
        /// x in m.
        pub x: f64,
        /// y in m.
        pub y: f64,
    }
}
assert_layout!(PathPoint, size = 16, align = 8, { x: 0, y: 8 });

sample! {
    /// A planned path s1 ... sj (section 5.2 of the paper), published on every (re)plan.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Path {
        /// Common header; `origin_ns` is carried from the sample that caused the replan.
        pub header: Header,
        /// Identity of this plan, +1 per (re)plan.
        pub plan_id: u32,
        /// Goal this plan leads to ([`Goal::goal_id`]).
        pub goal_id: u32,
        /// Cost of the path in m (grid cost times resolution).
        pub cost_m: f64,
        /// Vertex expansions the search needed.
        pub expansions: u64,
        /// Number of valid entries in `points`.
        pub count: u32,
        /// [`PathStatus`] code.
        pub status: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 3],
        /// Goal heading in rad, world frame, to reach at the last point.
        pub goal_theta: f64,
        /// The points, from the vehicle to the goal.
        pub points: [PathPoint; PATH_MAX_POINTS],
    }
}
assert_layout!(Path, size = 32832, align = 8, {
    header: 0, plan_id: 24, goal_id: 28, cost_m: 32, expansions: 40, count: 48, status: 52,
    goal_theta: 56, points: 64
});

impl Default for Path {
    fn default() -> Self {
        Self {
            header: Header::default(),
            plan_id: 0,
            goal_id: 0,
            cost_m: 0.0,
            expansions: 0,
            count: 0,
            status: PathStatus::Empty.code(),
            _reserved: [0; 3],
            goal_theta: 0.0,
            points: [PathPoint::default(); PATH_MAX_POINTS],
        }
    }
}

impl Path {
    /// The valid points (`count` clamped to the capacity).
    pub fn points(&self) -> &[PathPoint] {
        &self.points[..(self.count as usize).min(PATH_MAX_POINTS)]
    }

    /// The status, `None` for an unknown code.
    pub fn status(&self) -> Option<PathStatus> {
        PathStatus::from_code(self.status)
    }
}

code_enum! {
    /// What can-driver must do with a [`WheelCommand`].
    CommandMode {
        /// Decelerate to zero velocity and hold (the default: a zeroed sample is safe).
        Stop = 0,
        /// Follow the wheel speeds.
        Run = 1,
        /// CiA 402 quick stop: the drives' fastest controlled stop.
        QuickStop = 2,
    }
}

code_enum! {
    /// The controller's state, carried in every [`WheelCommand`].
    TrackingState {
        /// No path to follow.
        Idle = 0,
        /// Following the path.
        Tracking = 1,
        /// At the goal within its tolerances.
        GoalReached = 2,
        /// Pose or path older than its deadline: stopped.
        Stale = 3,
        /// Held by the protective field (can-driver's [`SafetyField`] in a protective stop):
        /// stopped, the reference held, resuming from rest on the release.
        Held = 4,
    }
}

sample! {
    /// A wheel-speed command from the controller to can-driver.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct WheelCommand {
        /// Common header; `origin_ns` is carried from the WheelOdometry at the head of the chain.
        pub header: Header,
        /// Wheel angular velocities in rad/s, indexed by [`RIGHT`] and [`LEFT`].
        pub wheel_speed_rad_s: [f64; 2],
        /// Commanded forward velocity V_A in m/s.
        pub v: f64,
        /// Commanded angular velocity omega_A in rad/s.
        pub omega: f64,
        /// Tracking error e1 (along the heading) in m, eq. (36).
        pub e1: f64,
        /// Tracking error e2 (across the heading) in m, eq. (36).
        pub e2: f64,
        /// Tracking error e3 (heading) in rad, eq. (36).
        pub e3: f64,
        /// Plan being followed ([`Path::plan_id`]).
        pub plan_id: u32,
        /// [`CommandMode`] code.
        pub mode: u8,
        /// [`TrackingState`] code.
        pub tracking: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 2],
    }
}
assert_layout!(WheelCommand, size = 88, align = 8, {
    header: 0, wheel_speed_rad_s: 24, v: 40, omega: 48, e1: 56, e2: 64, e3: 72, plan_id: 80,
    mode: 84, tracking: 85
});

impl WheelCommand {
    /// The mode, `None` for an unknown code (can-driver treats that as stop).
    pub fn mode(&self) -> Option<CommandMode> {
        CommandMode::from_code(self.mode)
    }

    /// The controller's state, `None` for an unknown code.
    pub fn tracking(&self) -> Option<TrackingState> {
        TrackingState::from_code(self.tracking)
    }
}

code_enum! {
    /// Error state of the CAN controller (ISO 11898 fault confinement).
    BusState {
        /// Error active: normal operation.
        ErrorActive = 0,
        /// An error counter passed the warning limit (96).
        ErrorWarning = 1,
        /// An error counter passed 127: the controller only sends passive error flags.
        ErrorPassive = 2,
        /// The transmit error counter passed 255: the controller is off the bus.
        BusOff = 3,
        /// The transport does not report controller state.
        Unknown = 255,
    }
}

sample! {
    /// One drive as seen by can-driver.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct DriveInfo {
        /// Age of the last heartbeat in s (negative: none received yet).
        pub heartbeat_age_s: f64,
        /// EMCY messages received from this drive.
        pub emcy_count: u32,
        /// SYNCs this drive's TPDOs did not answer.
        pub missed_tpdo: u32,
        /// SDO transfers to this drive that were aborted or timed out.
        pub sdo_errors: u32,
        /// Error code of the last EMCY (CiA 301; 0 = error reset / no error).
        pub last_emcy_code: u16,
        /// Raw CiA 402 statusword.
        pub statusword: u16,
        /// CANopen node id.
        pub node_id: u8,
        /// [`NmtState`] code from its last heartbeat.
        pub nmt_state: u8,
        /// [`Cia402State`] code.
        pub cia402_state: u8,
        /// Error register (0x1001) from the last EMCY.
        pub error_register: u8,
        /// 1 while the drive is considered faulty (fault state, heartbeat lost, EMCY pending).
        pub fault: u8,
        /// The supervision objects the drive refused at start-up (an SDO abort), a mask:
        /// 1 = 0x1016 consumer heartbeat, 2 = 0x6007 abort connection option, 4 = 0x1400 sub 5
        /// RPDO deadline. 0: the drive watches the master as configured.
        pub supervision_refused: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 10],
    }
}
assert_layout!(DriveInfo, size = 40, align = 8, {
    heartbeat_age_s: 0, emcy_count: 8, missed_tpdo: 12, sdo_errors: 16, last_emcy_code: 20,
    statusword: 22, node_id: 24, nmt_state: 25, cia402_state: 26, error_register: 27, fault: 28,
    supervision_refused: 29
});

impl DriveInfo {
    /// NMT state, `None` for an unknown code.
    pub fn nmt_state(&self) -> Option<NmtState> {
        NmtState::from_code(self.nmt_state)
    }

    /// CiA 402 state, `None` for an unknown code.
    pub fn cia402_state(&self) -> Option<Cia402State> {
        Cia402State::from_code(self.cia402_state)
    }
}

sample! {
    /// The CAN bus and both drives, published by can-driver.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct DriveStatus {
        /// Common header.
        pub header: Header,
        /// Right and left drive, indexed by [`RIGHT`] and [`LEFT`].
        pub drives: [DriveInfo; 2],
        /// Error frames received from the bus.
        pub error_frames: u32,
        /// Frames the transport failed to send.
        pub tx_failures: u32,
        /// Transmit error counter of the controller, when the transport reports it.
        pub tx_error_counter: u8,
        /// Receive error counter of the controller, when the transport reports it.
        pub rx_error_counter: u8,
        /// [`BusState`] code.
        pub bus_state: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 5],
    }
}
assert_layout!(DriveStatus, size = 120, align = 8, {
    header: 0, drives: 24, error_frames: 104, tx_failures: 108, tx_error_counter: 112,
    rx_error_counter: 113, bus_state: 114
});

impl DriveStatus {
    /// Bus state, `None` for an unknown code.
    pub fn bus_state(&self) -> Option<BusState> {
        BusState::from_code(self.bus_state)
    }
}

/// Cell value of an [`OccupancyGrid`]: not known from the map nor seen by the laser.
pub const CELL_UNKNOWN: u8 = 255;
/// Cell value of an [`OccupancyGrid`]: free.
pub const CELL_FREE: u8 = 0;
/// Cell value of an [`OccupancyGrid`]: occupied (or inside the footprint inflation).
pub const CELL_OCCUPIED: u8 = 100;

sample! {
    /// The planner's grid, for viewers and recordings (not on any control path).
    ///
    /// Cell (col, row) covers x in `origin_x + col * resolution_m` ... `+ resolution_m`,
    /// likewise y with row; it is stored at `cells[row * width + col]`.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct OccupancyGrid {
        /// Common header.
        pub header: Header,
        /// Cell edge in m.
        pub resolution_m: f64,
        /// World x of the grid's corner (col 0 starts here), m.
        pub origin_x: f64,
        /// World y of the grid's corner (row 0 starts here), m.
        pub origin_y: f64,
        /// Columns.
        pub width: u32,
        /// Rows; `width * height <= GRID_MAX_CELLS`.
        pub height: u32,
        /// Cells: [`CELL_FREE`], [`CELL_OCCUPIED`], [`CELL_UNKNOWN`].
        pub cells: [u8; GRID_MAX_CELLS],
    }
}
assert_layout!(OccupancyGrid, size = 65592, align = 8, {
    header: 0, resolution_m: 24, origin_x: 32, origin_y: 40, width: 48, height: 52, cells: 56
});

impl Default for OccupancyGrid {
    fn default() -> Self {
        Self {
            header: Header::default(),
            resolution_m: 0.0,
            origin_x: 0.0,
            origin_y: 0.0,
            width: 0,
            height: 0,
            cells: [CELL_UNKNOWN; GRID_MAX_CELLS],
        }
    }
}

impl OccupancyGrid {
    /// The valid cells (`width * height`, clamped to the capacity).
    pub fn cells(&self) -> &[u8] {
        let n = (self.width as usize)
            .saturating_mul(self.height as usize)
            .min(GRID_MAX_CELLS);
        &self.cells[..n]
    }
}

code_enum! {
    /// State of the protective field, the software safety function last before the drives.
    FieldState {
        /// Nothing in any field: the command passes unchanged.
        Clear = 0,
        /// A beam in the warning field: the forward speed is limited to
        /// [`SafetyField::speed_limit_m_s`].
        Warning = 1,
        /// Protective stop: the wheels are ramped to zero and held.
        ProtectiveStop = 2,
    }
}

code_enum! {
    /// Why the protective field is in its state.
    FieldReason {
        /// Every valid beam is outside both fields.
        Clear = 0,
        /// A valid beam lies inside the protective field.
        BeamInProtectiveField = 1,
        /// A valid beam lies inside the warning field (and none in the protective field).
        BeamInWarningField = 2,
        /// The last scan is older than `safety.max_scan_age_s` (while moving: a stop).
        ScanStale = 3,
        /// No scan has arrived since can-driver started (while moving: a stop).
        NoScanYet = 4,
        /// The fields are clear again, but the stop is held until they have been clear for
        /// `safety.release_s`.
        Releasing = 5,
    }
}

code_enum! {
    /// Which protective field shape was applied.
    FieldShape {
        /// The forward (or reverse) field, its length growing with the speed.
        Travel = 0,
        /// The field for turning on the spot: a circle around the footprint.
        TurnOnSpot = 1,
    }
}

sample! {
    /// The protective field's state, from can-driver: published on every state change and
    /// after every scan it judged.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct SafetyField {
        /// Common header; `origin_ns` is the origin stamp of the scan this state was judged on
        /// (0 before the first scan).
        pub header: Header,
        /// Range of the closest beam in m, scanner frame (see [`SafetyField::closest_beam`]).
        pub closest_range_m: f64,
        /// Angle of the closest beam in rad, scanner frame.
        pub closest_angle_rad: f64,
        /// x of the closest beam's point in m, vehicle frame (REP-103, x forward).
        pub closest_x_m: f64,
        /// y of the closest beam's point in m, vehicle frame.
        pub closest_y_m: f64,
        /// Forward-speed limit in force in m/s: 0 in a protective stop, the warning field's
        /// limit in a warning, -1 when no limit is in force (clear).
        pub speed_limit_m_s: f64,
        /// Length of the protective field beyond the footprint in m, in the direction of travel,
        /// for the speed it was sized for.
        pub protective_length_m: f64,
        /// Length of the warning field beyond the footprint in m.
        pub warning_length_m: f64,
        /// The speed the fields were sized for in m/s (the larger of commanded and measured).
        pub sized_speed_m_s: f64,
        /// Age of the judged scan when it was judged, in s (-1 before the first scan).
        pub scan_age_s: f64,
        /// Total time spent in a protective stop since can-driver started, in s.
        pub held_s: f64,
        /// Sequence number of the judged scan ([`Header::seq`] of the LaserScan).
        pub scan_seq: u64,
        /// Protective stops since can-driver started (entries into `ProtectiveStop`).
        pub protective_stops: u32,
        /// Warning slowdowns since can-driver started (entries into `Warning`).
        pub warning_slowdowns: u32,
        /// Index of the closest beam in the scan: in a stop or warning, the closest beam inside
        /// that field; when clear, the closest valid beam; `u32::MAX` when the scan had none.
        pub closest_beam: u32,
        /// Valid beams of the judged scan inside the protective field.
        pub beams_in_protective: u16,
        /// Valid beams of the judged scan inside the warning field (outside the protective).
        pub beams_in_warning: u16,
        /// [`FieldState`] code.
        pub state: u8,
        /// [`FieldReason`] code.
        pub reason: u8,
        /// [`FieldShape`] code of the protective field applied.
        pub shape: u8,
        /// Explicit padding, always zero.
        pub _reserved: [u8; 5],
    }
}
assert_layout!(SafetyField, size = 136, align = 8, {
    header: 0, closest_range_m: 24, closest_angle_rad: 32, closest_x_m: 40, closest_y_m: 48,
    speed_limit_m_s: 56, protective_length_m: 64, warning_length_m: 72, sized_speed_m_s: 80,
    scan_age_s: 88, held_s: 96, scan_seq: 104, protective_stops: 112, warning_slowdowns: 116,
    closest_beam: 120, beams_in_protective: 124, beams_in_warning: 126, state: 128,
    reason: 129, shape: 130
});

impl SafetyField {
    /// The field state, `None` for an unknown code (a reader treats that as a stop).
    pub fn state(&self) -> Option<FieldState> {
        FieldState::from_code(self.state)
    }

    /// The reason, `None` for an unknown code.
    pub fn reason(&self) -> Option<FieldReason> {
        FieldReason::from_code(self.reason)
    }

    /// The protective field shape, `None` for an unknown code.
    pub fn shape(&self) -> Option<FieldShape> {
        FieldShape::from_code(self.shape)
    }

    /// True unless the state is `Clear` or `Warning`: a stop, or a code this version does
    /// not know.
    pub fn holds(&self) -> bool {
        !matches!(self.state(), Some(FieldState::Clear | FieldState::Warning))
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn code_enums_round_trip_and_reject_unknown_codes() {
        for s in Cia402State::ALL {
            assert_eq!(Cia402State::from_code(s.code()), Some(s));
        }
        for s in NmtState::ALL {
            assert_eq!(NmtState::from_code(s.code()), Some(s));
        }
        assert_eq!(Cia402State::from_code(42), None);
        assert_eq!(NmtState::from_code(0x06), None);
        assert_eq!(NmtState::from_code(crate::NMT_NO_HEARTBEAT), None);
        assert_eq!(CommandMode::from_code(3), None);
    }

    #[test]
    fn zeroed_command_means_stop() {
        let cmd = WheelCommand::default();
        assert_eq!(cmd.mode(), Some(CommandMode::Stop));
        assert_eq!(cmd.wheel_speed_rad_s, [0.0, 0.0]);
    }

    #[test]
    fn accessors_clamp_a_corrupt_count() {
        let mut scan = LaserScan {
            count: 5,
            ..LaserScan::default()
        };
        assert_eq!(scan.ranges().len(), 5);
        scan.count = u32::MAX;
        assert_eq!(scan.ranges().len(), LASER_MAX_BEAMS);
        assert_eq!(scan.intensities().len(), LASER_MAX_BEAMS);
        let mut grid = OccupancyGrid {
            width: 10,
            height: 3,
            ..OccupancyGrid::default()
        };
        assert_eq!(grid.cells().len(), 30);
        grid.width = u32::MAX;
        grid.height = u32::MAX;
        assert_eq!(grid.cells().len(), GRID_MAX_CELLS);
    }

    #[test]
    fn safety_field_codes_round_trip_and_an_unknown_state_holds() {
        for s in FieldState::ALL {
            assert_eq!(FieldState::from_code(s.code()), Some(*s));
        }
        for r in FieldReason::ALL {
            assert_eq!(FieldReason::from_code(r.code()), Some(*r));
        }
        let mut field = SafetyField::default();
        assert_eq!(field.state(), Some(FieldState::Clear));
        assert!(!field.holds());
        field.state = FieldState::ProtectiveStop.code();
        assert!(field.holds());
        field.state = 42;
        assert_eq!(field.state(), None);
        assert!(field.holds());
    }

    #[test]
    fn beam_angles_follow_start_and_step() {
        let scan = LaserScan {
            start_angle_rad: -2.0,
            angle_step_rad: 0.5,
            ..LaserScan::default()
        };
        assert_eq!(scan.angle(0), -2.0);
        assert_eq!(scan.angle(4), 0.0);
    }
}
