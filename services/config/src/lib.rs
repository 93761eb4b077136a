//! The one configuration schema of the AGV process set.
//!
//! One TOML file describes the vehicle: its geometry, the control and estimation parameters
//! (Table 1 of Pratama et al. as defaults), the planner, the start pose, and the devices.
//! Every process, the launcher and `agv config check` load it through [`load`], so a file
//! that one accepts, all accept.
//!
//! Loading is strict, because a typo on a vehicle is a silent disaster: an unknown key is an
//! error (not ignored), a wrong type is an error, an out-of-range value is an error. Every
//! error is one line naming the file, the line when known, and the dotted key:
//!
//! ```text
//! deploy/config/vehicle.toml:14: controller.k2: must be > 0 (got -6)
//! ```
//!
//! Missing keys take their defaults, except `schema_version`, which every file must state so
//! that a future schema can refuse an old file instead of misreading it.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod diag;
pub mod fleet;
pub mod safety;

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use diag::{line_of, one_line};

/// The schema version this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// Exit code of a process whose configuration is invalid (as for a usage error).
pub const EXIT_BAD_CONFIG: i32 = 2;

/// The whole configuration of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Version of this schema the file was written for; must be [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Geometry and limits of the vehicle.
    #[serde(default)]
    pub vehicle: Vehicle,
    /// Timing of the control loop and its watchdogs.
    #[serde(default)]
    pub control: Control,
    /// The backstepping tracking controller (section 6 of the paper).
    #[serde(default)]
    pub controller: Controller,
    /// The EKF-SLAM estimator (section 4).
    #[serde(default)]
    pub estimator: Estimator,
    /// The D* Lite planner (section 5).
    #[serde(default)]
    pub planner: Planner,
    /// Initial pose of the vehicle in the world frame (Table 1).
    #[serde(default)]
    pub start: Pose,
    /// The devices and how to reach them.
    #[serde(default)]
    pub devices: Devices,
    /// The VDA 5050 fleet adapter; absent: none runs.
    #[serde(default)]
    pub fleet: Option<fleet::Fleet>,
    /// The protective field on the raw scan, applied by can-driver.
    #[serde(default)]
    pub safety: safety::Safety,
    /// The live view: a Foxglove WebSocket server on the vehicle's topics (`live-view`).
    #[serde(default)]
    pub live_view: LiveView,
}

/// The live view (`live-view`): a Foxglove WebSocket server (`foxglove.websocket.v1` and `foxglove.sdk.v1`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LiveView {
    /// Whether live-view serves (false: it exits at once, successfully).
    pub enabled: bool,
    /// `IP:PORT` it listens on (default `127.0.0.1:8765`, loopback only; port 0: any free
    /// port, logged).
    pub address: String,
}

impl Default for LiveView {
    fn default() -> Self {
        LiveView {
            enabled: true,
            address: "127.0.0.1:8765".into(),
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            vehicle: Vehicle::default(),
            control: Control::default(),
            controller: Controller::default(),
            estimator: Estimator::default(),
            planner: Planner::default(),
            start: Pose::default(),
            devices: Devices::default(),
            fleet: None,
            safety: safety::Safety::default(),
            live_view: LiveView::default(),
        }
    }
}

/// Geometry and limits of the differential-drive vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicle {
    /// Wheel radius r in m (Table 1: 0.09).
    pub wheel_radius_m: f64,
    /// Half track b in m: the distance from the vehicle's centre to each wheel, as in
    /// eqs. (3) and (6) (Table 1: 0.3). Eq. (12) calls b "the distance between the left and
    /// right wheels", which contradicts eq. (3); eq. (3) is the kinematics, so b is the half
    /// track everywhere in this stack.
    pub half_track_m: f64,
    /// Length of the body in m, along x (100 cm).
    pub length_m: f64,
    /// Width of the body in m, along y (60 cm).
    pub width_m: f64,
    /// Distance in m from the centre of the body back to the wheel axle (0: the axle is at
    /// the centre of the rectangle, as on the paper's vehicle).
    pub axle_offset_m: f64,
    /// Largest wheel speed either drive may be commanded, rad/s.
    pub max_wheel_speed_rad_s: f64,
    /// Largest wheel acceleration commanded, rad/s^2. can-driver also writes it to each
    /// drive's ramps (0x6083 profile acceleration, 0x6084 profile deceleration, 0x6085 quick
    /// stop deceleration) in the drive's acceleration unit, the velocity unit per second
    /// (`devices.can.velocity_unit` per s: counts/s^2 or motor rpm/s).
    pub max_wheel_accel_rad_s2: f64,
    /// Distance D in m from the vehicle's centre forward to the laser scanner (eq. (8)).
    pub laser_offset_m: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Self {
            wheel_radius_m: 0.09,
            half_track_m: 0.3,
            length_m: 1.0,
            width_m: 0.6,
            axle_offset_m: 0.0,
            max_wheel_speed_rad_s: 8.0,
            max_wheel_accel_rad_s2: 8.0,
            laser_offset_m: 0.35,
        }
    }
}

/// Timing of the control loop and its watchdogs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// Control period in s: can-driver sends SYNC at this period (10 ms).
    pub period_s: f64,
    /// can-driver commands zero velocity when no fresh WheelCommand arrived for this long.
    pub command_timeout_s: f64,
    /// The controller stops when its newest PoseEstimate is older than this.
    pub pose_timeout_s: f64,
}

impl Default for Control {
    fn default() -> Self {
        Self {
            period_s: 0.01,
            command_timeout_s: 0.05,
            pose_timeout_s: 0.05,
        }
    }
}

/// Gains and limits of the backstepping controller (eqs. 35-41).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Controller {
    /// k1 of eq. (40) (Table 1: 0.7), 1/s.
    pub k1: f64,
    /// k2 of eq. (40) (Table 1: 6), 1/m^2.
    pub k2: f64,
    /// k3 of eq. (40) (Table 1: 0.5), 1/s.
    pub k3: f64,
    /// Reference speed V_r along the path, m/s (eq. 35).
    pub reference_speed_m_s: f64,
    /// Goal reached within this distance, m.
    pub goal_position_tolerance_m: f64,
    /// Goal reached within this heading error, rad.
    pub goal_heading_tolerance_rad: f64,
    /// Stop on a pose whose position standard deviation (the square root of the largest
    /// eigenvalue of its covariance's x-y block) exceeds this, m. The goal also asks for 2
    /// of them within `goal_position_tolerance_m`.
    pub max_position_sigma_m: f64,
    /// On a `Degraded` pose (the estimator's integrity in doubt) the reference's forward
    /// speed is capped at this, m/s; a `Lost` pose stops the vehicle.
    pub degraded_speed_m_s: f64,
}

impl Default for Controller {
    fn default() -> Self {
        Self {
            k1: 0.7,
            k2: 6.0,
            k3: 0.5,
            reference_speed_m_s: 0.3,
            goal_position_tolerance_m: 0.03,
            goal_heading_tolerance_rad: 0.05,
            max_position_sigma_m: 0.1,
            degraded_speed_m_s: 0.15,
        }
    }
}

/// Parameters of the EKF-SLAM estimator (eqs. 9-34).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Estimator {
    /// sigma_rho_rho of R, eq. (25): the variance of a range observation, m^2 (Table 1: 0.002).
    pub sigma_rho_rho: f64,
    /// Range-proportional range noise: the range variance of R is
    /// `sigma_rho_rho + (range_sigma_per_m * range)^2`, m of std per m of range (0: R
    /// constant, the paper's).
    pub range_sigma_per_m: f64,
    /// sigma_alpha_alpha of R, eq. (25): the variance of a bearing observation, rad^2
    /// (Table 1: 0.001).
    pub sigma_alpha_alpha: f64,
    /// k_r of eq. (18): variance of the right wheel's increment per rad turned, rad.
    pub kr: f64,
    /// k_l of eq. (18): variance of the left wheel's increment per rad turned, rad.
    pub kl: f64,
    /// Velocity random walk added to eq. (18)'s wheel noise: variance of the distance
    /// travelled per second of prediction, m^2/s (0: the paper's model alone).
    pub velocity_noise_m2_s: f64,
    /// Yaw-rate random walk: variance of the heading change per second, rad^2/s (0: none).
    pub yaw_rate_noise_rad2_s: f64,
    /// Chi-square threshold of the Mahalanobis gate for data association (2 degrees of
    /// freedom; 9.21 keeps 99 % of true matches).
    pub gate_chi2: f64,
    /// An observation farther than this (chi-square) from every landmark starts a new one;
    /// between `gate_chi2` and this it is ambiguous and ignored.
    pub new_landmark_chi2: f64,
    /// Sightings after which a tentative landmark is confirmed.
    pub confirm_sightings: u32,
    /// A landmark first seen with an identity (a barcode, a reflector number) is confirmed
    /// at once instead of after `confirm_sightings` (laser spikes have none: no effect on
    /// them).
    pub confirm_identified_at_once: bool,
    /// A tentative landmark not seen again within this time is removed, s.
    pub tentative_timeout_s: f64,
    /// Landmarks the state may hold; new ones are refused beyond it.
    pub max_landmarks: u32,
    /// Range jump between neighbouring beams that marks a spike landmark, m (section 4.1).
    pub spike_threshold_m: f64,
    /// Radius of the landmark poles, m: the laser measures the range to a pole's surface,
    /// the landmark is its centre (0: landmarks at the surface).
    pub pole_radius_m: f64,
    /// Landmarks are only extracted within this range, m.
    pub max_landmark_range_m: f64,
    /// Fuse NAV200 poses as absolute measurements (otherwise they are only a reference).
    pub fuse_nav200: bool,
    /// Standard deviation of a fused NAV200 position fix, m, in x and in y (SICK: typically
    /// +-15 mm, up to 25 mm).
    pub nav200_sigma_xy_m: f64,
    /// Standard deviation of a fused NAV200 heading, rad (SICK: +-0.1 deg).
    pub nav200_sigma_theta_rad: f64,
    /// Where the estimator keeps its checkpoint (pose, covariance, map, wheel positions), so
    /// that a restart continues from where the vehicle is; empty: `agv-estimator-<domain>.ckpt`
    /// in the temporary directory (`default` for the default IPC domain).
    pub checkpoint_path: String,
    /// The checkpoint is written at most this often, s (0.25: 4 Hz).
    pub checkpoint_period_s: f64,
    /// `"slam"`: map and localise at once (EKF-SLAM); `"localize"`: localise on the fixed
    /// map of `map_file` (the state is the pose only: no mapping, an update costs O(1) in the
    /// map's size).
    pub mode: EstimatorMode,
    /// A landmark map file (the estimator's own format, or MRCLAM's
    /// `Landmark_Groundtruth.dat` layout) to start from: required in `localize` mode; in
    /// `slam` mode, optional, the map to go on mapping from. Empty: none.
    pub map_file: String,
    /// Where the estimator writes its map (the confirmed landmarks) on a clean stop
    /// (SIGTERM/SIGINT), in `slam` mode. Empty: not written.
    pub save_map_file: String,
    /// A checkpoint older than this at start is refused, s.
    pub checkpoint_max_age_s: f64,
    /// Without a usable checkpoint, start from the first valid NAV200 fix (otherwise wait
    /// for an InitialPose).
    pub initialise_from_nav200: bool,
    /// Window of the integrity checks (innovations, association rate, landmarks seen, scan
    /// skew), s.
    pub integrity_window_s: f64,
    /// Mean normalised innovation squared of the associations over the window (2 degrees of
    /// freedom: 2 when consistent) above which the pose is Degraded.
    pub nis_degraded: f64,
    /// ... above which it is Lost.
    pub nis_lost: f64,
    /// Fraction of the extracted observations associated over the window below which the
    /// pose is Degraded.
    pub min_association_rate: f64,
    /// Mean landmarks associated per scan over the window below which the pose is Degraded.
    pub min_landmarks_per_scan: f64,
    /// |scan stamp - filter time| above which a scan is late, s; a quarter of the window's
    /// scans late makes the pose Degraded.
    pub max_scan_skew_s: f64,
    /// Position standard deviation (largest axis) above which the pose is Degraded, m.
    pub degraded_position_sigma_m: f64,
    /// ... above which it is Lost, m.
    pub lost_position_sigma_m: f64,
    /// Without any landmark association during this much driving the pose is Lost, s (time
    /// at rest does not count: standing still, the estimate does not get worse).
    pub lost_after_s: f64,
}

impl Default for Estimator {
    fn default() -> Self {
        Self {
            sigma_rho_rho: 0.002,
            range_sigma_per_m: 0.0,
            sigma_alpha_alpha: 0.001,
            kr: 0.0005,
            kl: 0.0005,
            velocity_noise_m2_s: 0.0,
            yaw_rate_noise_rad2_s: 0.0,
            gate_chi2: 9.21,
            new_landmark_chi2: 25.0,
            confirm_sightings: 3,
            confirm_identified_at_once: false,
            tentative_timeout_s: 2.0,
            max_landmarks: 200,
            spike_threshold_m: 0.5,
            pole_radius_m: 0.05,
            max_landmark_range_m: 10.0,
            fuse_nav200: false,
            nav200_sigma_xy_m: 0.02,
            nav200_sigma_theta_rad: 0.1 * std::f64::consts::PI / 180.0,
            checkpoint_path: String::new(),
            checkpoint_period_s: 0.25,
            mode: EstimatorMode::Slam,
            map_file: String::new(),
            save_map_file: String::new(),
            checkpoint_max_age_s: 30.0,
            initialise_from_nav200: false,
            integrity_window_s: 2.0,
            nis_degraded: 6.0,
            nis_lost: 20.0,
            min_association_rate: 0.2,
            min_landmarks_per_scan: 1.0,
            max_scan_skew_s: 0.1,
            degraded_position_sigma_m: 0.05,
            lost_position_sigma_m: 0.1,
            lost_after_s: 5.0,
        }
    }
}

/// Parameters of the D* Lite planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Planner {
    /// Grid cell edge, m (the paper: 40 cm).
    pub resolution_m: f64,
    /// The given map (ROS map_server YAML); empty for none (everything unknown).
    pub map: String,
    /// Laser hits beyond this range are not marked in the grid, m.
    pub max_obstacle_range_m: f64,
    /// Extra clearance added around the footprint when inflating obstacles, m.
    pub clearance_m: f64,
    /// While there is no path (NoPath, InvalidEndpoints), the planner plans again this often
    /// even when nothing it is told changed, s.
    pub retry_period_s: f64,
    /// An obstacle cell only the laser put there (not the given map) that no echo hit for
    /// this long is forgotten, s.
    pub laser_decay_s: f64,
    /// A goal without a path for this long fails (Path status `GoalFailed`), s.
    pub give_up_s: f64,
    /// A laser echo's cell becomes an obstacle for the planner only once echoes have hit it
    /// for this long, s (0: at the first echo). Something that passes through the route (a
    /// person walking across) is then the protective field's to stop for, not a replan; it
    /// needs `safety.enabled`.
    pub laser_confirm_s: f64,
}

impl Default for Planner {
    fn default() -> Self {
        Self {
            resolution_m: 0.4,
            map: String::new(),
            max_obstacle_range_m: 8.0,
            clearance_m: 0.0,
            retry_period_s: 1.0,
            laser_decay_s: 10.0,
            give_up_s: 60.0,
            laser_confirm_s: 0.0,
        }
    }
}

/// A pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pose {
    /// x in m.
    pub x: f64,
    /// y in m.
    pub y: f64,
    /// Heading in rad.
    pub theta: f64,
}

impl Default for Pose {
    /// Table 1: X_A(0) = 1.65 m, Y_A(0) = -2 m, theta_A(0) = 0 rad.
    fn default() -> Self {
        Self {
            x: 1.65,
            y: -2.0,
            theta: 0.0,
        }
    }
}

/// The devices of the vehicle.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Devices {
    /// The SICK LMS151 laser scanner.
    pub laser: Laser,
    /// The SICK NAV200 positioning system.
    pub nav200: Nav200,
    /// The CAN bus and the two wheel drives.
    pub can: Can,
}

/// What the estimator estimates (`estimator.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum EstimatorMode {
    /// EKF-SLAM: the pose and the landmark map.
    #[default]
    #[serde(rename = "slam")]
    Slam,
    /// EKF localisation on the fixed map of `estimator.map_file`: the pose only.
    #[serde(rename = "localize")]
    Localize,
}

/// SICK telegram dialect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ColaDialect {
    /// CoLa-A: ASCII (port 2111 by default).
    #[serde(rename = "cola-a")]
    ColaA,
    /// CoLa-B: binary (port 2112 by default).
    #[serde(rename = "cola-b")]
    ColaB,
}

/// The laser scanner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Laser {
    /// `host:port` of the scanner.
    pub address: String,
    /// Telegram dialect spoken on that port.
    pub dialect: ColaDialect,
    /// Scan frequency to configure, Hz (25 or 50 for the LMS151).
    pub frequency_hz: f64,
    /// Angular resolution to configure, deg (0.25 or 0.5).
    pub resolution_deg: f64,
    /// Give up a connection attempt after this long, s.
    pub connect_timeout_s: f64,
    /// First reconnection delay, s; doubles up to `reconnect_max_s`.
    pub reconnect_min_s: f64,
    /// Longest reconnection delay, s.
    pub reconnect_max_s: f64,
}

impl Default for Laser {
    fn default() -> Self {
        Self {
            address: "127.0.0.1:2112".to_string(),
            dialect: ColaDialect::ColaB,
            frequency_hz: 25.0,
            resolution_deg: 0.5,
            connect_timeout_s: 2.0,
            reconnect_min_s: 0.2,
            reconnect_max_s: 5.0,
        }
    }
}

/// Serial parity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Parity {
    /// No parity bit.
    None,
    /// Even parity (the NAV200's default).
    Even,
    /// Odd parity.
    Odd,
}

/// Byte order of multi-byte NAV200 fields (not documented by SICK's public sources).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ByteOrder {
    /// Least significant byte first (what the only public driver does on x86).
    Little,
    /// Most significant byte first.
    Big,
}

/// The NAV200 on its serial port.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Nav200 {
    /// Serial device (`/dev/ttyUSB0`, or the simulator's pty link).
    pub port: String,
    /// Baud rate.
    pub baud: u32,
    /// Data bits (7 or 8).
    pub data_bits: u8,
    /// Parity.
    pub parity: Parity,
    /// Stop bits (1 or 2).
    pub stop_bits: u8,
    /// Byte order of the frame's multi-byte fields.
    pub byte_order: ByteOrder,
    /// Period of the PP position requests, s (the device needs about 135 ms).
    pub poll_period_s: f64,
    /// A reply not complete within this time is a timeout, s.
    pub reply_timeout_s: f64,
    /// How long before the middle of a request/reply exchange the device measured the pose
    /// it answers with, s: a NavPose's `origin_ns` is that middle minus this (0: the middle;
    /// the real device's figure is not known).
    pub measurement_age_s: f64,
}

impl Default for Nav200 {
    fn default() -> Self {
        Self {
            port: "/dev/ttyUSB0".to_string(),
            baud: 19_200,
            data_bits: 8,
            parity: Parity::Even,
            stop_bits: 1,
            byte_order: ByteOrder::Little,
            poll_period_s: 0.15,
            reply_timeout_s: 0.3,
            measurement_age_s: 0.0,
        }
    }
}

/// Unit of the drives' target and actual velocity objects (0x60FF, 0x606C), which CiA 402
/// leaves to the vendor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityUnit {
    /// Encoder counts per second at the motor.
    CountsPerSecond,
    /// Motor revolutions per minute.
    MotorRpm,
}

/// One wheel drive. A drive's table, when given, must state every key: right and left
/// differ in their defaults, so a half-written table is refused rather than completed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// CANopen node id, 1..=127.
    pub node_id: u8,
    /// Motor encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Motor revolutions per wheel revolution.
    pub gear_ratio: f64,
    /// True when a positive motor velocity drives the vehicle backwards (the drive is
    /// mounted mirrored, as the left one usually is).
    pub inverted: bool,
}

/// The CAN bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Can {
    /// Interface: a SocketCAN name (`can0`, `vcan0`), or `user:NAME` for the user-space
    /// virtual bus over shared memory (for machines whose kernel has no CAN).
    pub interface: String,
    /// Bit rate the interface is set up with, bit/s (deploy/ sets it; can-driver checks).
    pub bitrate: u32,
    /// Heartbeat period the drives are configured to produce, s.
    pub heartbeat_period_s: f64,
    /// A drive silent for this many heartbeat periods is in fault.
    pub heartbeat_misses: u32,
    /// Unit of the velocity objects.
    pub velocity_unit: VelocityUnit,
    /// Timeout of an SDO transfer, s.
    pub sdo_timeout_s: f64,
    /// Tries per start-up SDO request before the start-up pauses for 1 s (a request that
    /// times out is sent again, not the whole list).
    pub sdo_tries: u32,
    /// can-driver's own CANopen node id: it produces its heartbeat (COB-ID 0x700 + id),
    /// which the drives watch (0x1016). Must differ from both drives.
    pub master_node_id: u8,
    /// can-driver's heartbeat producer period, s.
    pub master_heartbeat_period_s: f64,
    /// Consumer heartbeat time configured on each drive (0x1016 sub 1), s: a drive that
    /// hears no heartbeat of the master for this long reacts with `abort_connection`.
    /// 0 disables the drives' watch (not advised). Default 3 master periods.
    pub consumer_heartbeat_s: f64,
    /// RPDO deadline (event timer 0x1400 sub 5) configured on each drive, s: a drive that
    /// receives no command RPDO for this long reacts as to a lost master. 0 disables it.
    pub rpdo_timeout_s: f64,
    /// What a drive does when it loses the master (0x6007 abort connection option code).
    pub abort_connection: AbortConnection,
    /// What can-driver sends a drive whose heartbeat it lost, after target velocity 0.
    pub loss_reaction: LossReaction,
    /// A controlled stop (SIGTERM, shutdown) waits at most this long for the wheels to
    /// come to rest before the power stage goes off; past it the drives are quick-stopped
    /// instead, s.
    pub stop_timeout_s: f64,
    /// A wheel turning slower than this counts as at rest, rad/s (at the wheel).
    pub at_rest_rad_s: f64,
    /// The right wheel's drive.
    pub right: Drive,
    /// The left wheel's drive.
    pub left: Drive,
}

/// The drives' reaction to a lost master (CiA 402 object 0x6007, abort connection option
/// code).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AbortConnection {
    /// 0: no action (the drive keeps its last target; not advised).
    None,
    /// 1: fault signal (the drive enters Fault; power stage off after its fault reaction).
    Fault,
    /// 2: disable voltage command (the motor coasts).
    DisableVoltage,
    /// 3: quick stop command (the drive brakes on its quick stop ramp).
    QuickStop,
}

impl AbortConnection {
    /// The value written to 0x6007.
    pub fn code(self) -> i16 {
        match self {
            AbortConnection::None => 0,
            AbortConnection::Fault => 1,
            AbortConnection::DisableVoltage => 2,
            AbortConnection::QuickStop => 3,
        }
    }
}

/// How can-driver stops a drive whose heartbeat it lost, once target velocity 0 was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LossReaction {
    /// Controlword 0x0002 (quick stop) in every RPDO until the drive is heard again.
    QuickStop,
    /// NMT stop to the drive (a CiA 402 drive then applies its 0x6007 reaction), with
    /// target velocity 0 in every RPDO until it is heard again.
    NmtStop,
}

impl Default for Can {
    fn default() -> Self {
        let drive = |node_id, inverted| Drive {
            node_id,
            counts_per_rev: 4096,
            gear_ratio: 20.0,
            inverted,
        };
        Self {
            interface: "can0".to_string(),
            bitrate: 500_000,
            heartbeat_period_s: 0.1,
            heartbeat_misses: 3,
            velocity_unit: VelocityUnit::CountsPerSecond,
            sdo_timeout_s: 0.1,
            sdo_tries: 3,
            master_node_id: 127,
            master_heartbeat_period_s: 0.1,
            consumer_heartbeat_s: 0.3,
            rpdo_timeout_s: 0.25,
            abort_connection: AbortConnection::QuickStop,
            loss_reaction: LossReaction::QuickStop,
            stop_timeout_s: 1.0,
            at_rest_rad_s: 0.05,
            right: drive(1, false),
            left: drive(2, true),
        }
    }
}

/// A configuration that could not be loaded: which file, where, which key, what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// Dotted key (`devices.can.right.node_id`), empty for file-level errors.
    pub key: String,
    /// What is wrong, in one line.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if !self.key.is_empty() {
            write!(f, ": {}", self.key)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Reads, parses and validates the configuration file at `path`.
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: path.to_path_buf(),
        line: None,
        key: String::new(),
        message: format!("cannot read: {e}"),
    })?;
    parse(&text, path)
}

/// Parses and validates configuration `text`; `path` is named in errors.
pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
    let err = |line, key: String, message: String| ConfigError {
        file: path.to_path_buf(),
        line,
        key,
        message,
    };
    let de = toml::Deserializer::parse(text).map_err(|e| {
        err(
            e.span().map(|s| line_of(text, s.start)),
            String::new(),
            one_line(e.message()),
        )
    })?;
    let config: Config = serde_path_to_error::deserialize(de).map_err(|e| {
        let mut key = e.path().to_string();
        if key == "." {
            key.clear();
        }
        let inner = e.into_inner();
        let message = one_line(inner.message());
        // serde names an unknown key in the message; put it in the key path.
        if let Some(name) = message
            .strip_prefix("unknown field `")
            .and_then(|m| m.split('`').next())
        {
            if key.is_empty() {
                key = name.to_string();
            } else if !key.ends_with(name) {
                key = format!("{key}.{name}");
            }
        }
        let line = inner
            .span()
            .map(|s| line_of(text, s.start))
            .or_else(|| locate(text, &key));
        err(line, key, message)
    })?;
    if let Err((key, message)) = validate(&config) {
        return Err(err(locate(text, &key), key, message));
    }
    Ok(config)
}

/// Best-effort line of a dotted key in the text: the `key =` line under its `[table]`.
fn locate(text: &str, key: &str) -> Option<usize> {
    if key.is_empty() {
        return None;
    }
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t, l),
        None => ("", key),
    };
    let mut current = String::new();
    let mut table_line = None;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if let Some(h) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = h.trim().to_string();
            if current == key {
                table_line = Some(i + 1);
            }
            continue;
        }
        if let Some((k, _)) = line.split_once('=') {
            let k = k.trim();
            let full = if current.is_empty() {
                k.to_string()
            } else {
                format!("{current}.{k}")
            };
            if full == key || (current == table && k == leaf) {
                return Some(i + 1);
            }
        }
    }
    table_line
}

type Invalid = (String, String);

fn check(ok: bool, key: &str, message: impl FnOnce() -> String) -> Result<(), Invalid> {
    if ok {
        Ok(())
    } else {
        Err((key.to_string(), message()))
    }
}

fn positive(v: f64, key: &str) -> Result<(), Invalid> {
    check(v.is_finite() && v > 0.0, key, || {
        format!("must be > 0 (got {v})")
    })
}

fn non_negative(v: f64, key: &str) -> Result<(), Invalid> {
    check(v.is_finite() && v >= 0.0, key, || {
        format!("must be >= 0 (got {v})")
    })
}

fn finite(v: f64, key: &str) -> Result<(), Invalid> {
    check(v.is_finite(), key, || {
        format!("must be a finite number (got {v})")
    })
}

fn within(v: f64, lo: f64, hi: f64, key: &str) -> Result<(), Invalid> {
    check(v.is_finite() && v >= lo && v <= hi, key, || {
        format!("must be within [{lo}, {hi}] (got {v})")
    })
}

/// Checks every value's range and the relations between values.
fn validate(c: &Config) -> Result<(), Invalid> {
    check(c.schema_version == SCHEMA_VERSION, "schema_version", || {
        format!(
            "this build reads schema {SCHEMA_VERSION}, the file says {}",
            c.schema_version
        )
    })?;
    if let Some(f) = &c.fleet {
        fleet::validate(f)?;
    }
    safety::validate(&c.safety, &c.vehicle)?;
    check(
        c.live_view.address.parse::<std::net::SocketAddr>().is_ok(),
        "live_view.address",
        || {
            format!(
                "must be IP:PORT, e.g. 127.0.0.1:8765 (got {:?})",
                c.live_view.address
            )
        },
    )?;
    let v = &c.vehicle;
    within(v.wheel_radius_m, 0.01, 1.0, "vehicle.wheel_radius_m")?;
    within(v.half_track_m, 0.05, 2.0, "vehicle.half_track_m")?;
    positive(v.length_m, "vehicle.length_m")?;
    positive(v.width_m, "vehicle.width_m")?;
    finite(v.axle_offset_m, "vehicle.axle_offset_m")?;
    positive(v.max_wheel_speed_rad_s, "vehicle.max_wheel_speed_rad_s")?;
    positive(v.max_wheel_accel_rad_s2, "vehicle.max_wheel_accel_rad_s2")?;
    finite(v.laser_offset_m, "vehicle.laser_offset_m")?;

    let t = &c.control;
    within(t.period_s, 0.001, 0.1, "control.period_s")?;
    check(
        t.command_timeout_s.is_finite() && t.command_timeout_s >= 2.0 * t.period_s,
        "control.command_timeout_s",
        || {
            format!(
                "must be at least two control periods ({} s) (got {})",
                2.0 * t.period_s,
                t.command_timeout_s
            )
        },
    )?;
    check(
        t.pose_timeout_s.is_finite() && t.pose_timeout_s >= 2.0 * t.period_s,
        "control.pose_timeout_s",
        || {
            format!(
                "must be at least two control periods ({} s) (got {})",
                2.0 * t.period_s,
                t.pose_timeout_s
            )
        },
    )?;

    let k = &c.controller;
    positive(k.k1, "controller.k1")?;
    positive(k.k2, "controller.k2")?;
    positive(k.k3, "controller.k3")?;
    positive(k.reference_speed_m_s, "controller.reference_speed_m_s")?;
    check(
        k.reference_speed_m_s <= v.max_wheel_speed_rad_s * v.wheel_radius_m,
        "controller.reference_speed_m_s",
        || {
            format!(
                "{} m/s needs more than vehicle.max_wheel_speed_rad_s allows ({} m/s)",
                k.reference_speed_m_s,
                v.max_wheel_speed_rad_s * v.wheel_radius_m
            )
        },
    )?;
    positive(
        k.goal_position_tolerance_m,
        "controller.goal_position_tolerance_m",
    )?;
    within(
        k.goal_heading_tolerance_rad,
        1e-6,
        std::f64::consts::PI,
        "controller.goal_heading_tolerance_rad",
    )?;
    positive(k.max_position_sigma_m, "controller.max_position_sigma_m")?;
    positive(k.degraded_speed_m_s, "controller.degraded_speed_m_s")?;

    let e = &c.estimator;
    positive(e.sigma_rho_rho, "estimator.sigma_rho_rho")?;
    non_negative(e.range_sigma_per_m, "estimator.range_sigma_per_m")?;
    positive(e.sigma_alpha_alpha, "estimator.sigma_alpha_alpha")?;
    non_negative(e.kr, "estimator.kr")?;
    non_negative(e.kl, "estimator.kl")?;
    non_negative(e.velocity_noise_m2_s, "estimator.velocity_noise_m2_s")?;
    non_negative(e.yaw_rate_noise_rad2_s, "estimator.yaw_rate_noise_rad2_s")?;
    positive(e.gate_chi2, "estimator.gate_chi2")?;
    check(
        e.new_landmark_chi2.is_finite() && e.new_landmark_chi2 >= e.gate_chi2,
        "estimator.new_landmark_chi2",
        || {
            format!(
                "must be >= estimator.gate_chi2 ({}) (got {})",
                e.gate_chi2, e.new_landmark_chi2
            )
        },
    )?;
    check(
        e.confirm_sightings >= 1,
        "estimator.confirm_sightings",
        || "must be >= 1 (got 0)".to_string(),
    )?;
    positive(e.tentative_timeout_s, "estimator.tentative_timeout_s")?;
    check(
        (1..=256).contains(&e.max_landmarks),
        "estimator.max_landmarks",
        || {
            format!(
                "must be within [1, 256] (the LandmarkMap's capacity) (got {})",
                e.max_landmarks
            )
        },
    )?;
    positive(e.spike_threshold_m, "estimator.spike_threshold_m")?;
    within(e.pole_radius_m, 0.0, 1.0, "estimator.pole_radius_m")?;
    positive(e.max_landmark_range_m, "estimator.max_landmark_range_m")?;
    positive(e.nav200_sigma_xy_m, "estimator.nav200_sigma_xy_m")?;
    positive(e.nav200_sigma_theta_rad, "estimator.nav200_sigma_theta_rad")?;
    positive(e.checkpoint_period_s, "estimator.checkpoint_period_s")?;
    check(
        e.mode != EstimatorMode::Localize || !e.map_file.trim().is_empty(),
        "estimator.map_file",
        || "must name a map file when estimator.mode = \"localize\" (got none)".to_string(),
    )?;
    check(
        e.mode != EstimatorMode::Localize || e.save_map_file.is_empty(),
        "estimator.save_map_file",
        || {
            format!(
                "must be empty when estimator.mode = \"localize\" (the map is not changed) (got \"{}\")",
                e.save_map_file
            )
        },
    )?;
    positive(e.checkpoint_max_age_s, "estimator.checkpoint_max_age_s")?;
    positive(e.integrity_window_s, "estimator.integrity_window_s")?;
    positive(e.nis_degraded, "estimator.nis_degraded")?;
    check(
        e.nis_lost.is_finite() && e.nis_lost >= e.nis_degraded,
        "estimator.nis_lost",
        || {
            format!(
                "must be >= estimator.nis_degraded ({}) (got {})",
                e.nis_degraded, e.nis_lost
            )
        },
    )?;
    within(
        e.min_association_rate,
        0.0,
        1.0,
        "estimator.min_association_rate",
    )?;
    non_negative(e.min_landmarks_per_scan, "estimator.min_landmarks_per_scan")?;
    positive(e.max_scan_skew_s, "estimator.max_scan_skew_s")?;
    positive(
        e.degraded_position_sigma_m,
        "estimator.degraded_position_sigma_m",
    )?;
    check(
        e.lost_position_sigma_m.is_finite()
            && e.lost_position_sigma_m >= e.degraded_position_sigma_m,
        "estimator.lost_position_sigma_m",
        || {
            format!(
                "must be >= estimator.degraded_position_sigma_m ({}) (got {})",
                e.degraded_position_sigma_m, e.lost_position_sigma_m
            )
        },
    )?;
    positive(e.lost_after_s, "estimator.lost_after_s")?;

    let p = &c.planner;
    within(p.resolution_m, 0.01, 5.0, "planner.resolution_m")?;
    positive(p.max_obstacle_range_m, "planner.max_obstacle_range_m")?;
    non_negative(p.clearance_m, "planner.clearance_m")?;
    within(p.retry_period_s, 0.05, 60.0, "planner.retry_period_s")?;
    positive(p.laser_decay_s, "planner.laser_decay_s")?;
    within(
        p.laser_confirm_s,
        0.0,
        p.laser_decay_s,
        "planner.laser_confirm_s",
    )?;
    check(
        p.laser_confirm_s == 0.0 || c.safety.enabled,
        "planner.laser_confirm_s",
        || {
            format!(
                "{} s needs safety.enabled = true: without the protective field nothing \
                 would stop for an obstacle the planner has not confirmed yet (set it to 0 or \
                 enable [safety])",
                p.laser_confirm_s
            )
        },
    )?;
    check(
        p.give_up_s.is_finite() && p.give_up_s >= p.retry_period_s,
        "planner.give_up_s",
        || {
            format!(
                "must be >= planner.retry_period_s ({}) (got {})",
                p.retry_period_s, p.give_up_s
            )
        },
    )?;

    finite(c.start.x, "start.x")?;
    finite(c.start.y, "start.y")?;
    finite(c.start.theta, "start.theta")?;

    let l = &c.devices.laser;
    check(host_port(&l.address), "devices.laser.address", || {
        format!("must be host:port (got {:?})", l.address)
    })?;
    check(
        l.frequency_hz == 25.0 || l.frequency_hz == 50.0,
        "devices.laser.frequency_hz",
        || format!("the LMS151 scans at 25 or 50 Hz (got {})", l.frequency_hz),
    )?;
    check(
        l.resolution_deg == 0.25 || l.resolution_deg == 0.5,
        "devices.laser.resolution_deg",
        || {
            format!(
                "the LMS151 resolves 0.25 or 0.5 deg (got {})",
                l.resolution_deg
            )
        },
    )?;
    positive(l.connect_timeout_s, "devices.laser.connect_timeout_s")?;
    positive(l.reconnect_min_s, "devices.laser.reconnect_min_s")?;
    check(
        l.reconnect_max_s.is_finite() && l.reconnect_max_s >= l.reconnect_min_s,
        "devices.laser.reconnect_max_s",
        || {
            format!(
                "must be >= devices.laser.reconnect_min_s ({}) (got {})",
                l.reconnect_min_s, l.reconnect_max_s
            )
        },
    )?;

    let n = &c.devices.nav200;
    check(!n.port.is_empty(), "devices.nav200.port", || {
        "must name a serial device".to_string()
    })?;
    check(
        [1200, 2400, 4800, 9600, 19_200, 38_400, 57_600, 115_200].contains(&n.baud),
        "devices.nav200.baud",
        || format!("must be a standard rate 1200..115200 (got {})", n.baud),
    )?;
    check(
        n.data_bits == 7 || n.data_bits == 8,
        "devices.nav200.data_bits",
        || format!("must be 7 or 8 (got {})", n.data_bits),
    )?;
    check(
        n.stop_bits == 1 || n.stop_bits == 2,
        "devices.nav200.stop_bits",
        || format!("must be 1 or 2 (got {})", n.stop_bits),
    )?;
    positive(n.poll_period_s, "devices.nav200.poll_period_s")?;
    positive(n.reply_timeout_s, "devices.nav200.reply_timeout_s")?;
    within(
        n.measurement_age_s,
        0.0,
        1.0,
        "devices.nav200.measurement_age_s",
    )?;

    let b = &c.devices.can;
    check(
        valid_can_interface(&b.interface),
        "devices.can.interface",
        || {
            format!(
                "must be a network interface name (can0, vcan0) or user:NAME (got {:?})",
                b.interface
            )
        },
    )?;
    check(
        [
            10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000,
        ]
        .contains(&b.bitrate),
        "devices.can.bitrate",
        || format!("must be a CiA 301 bit rate (10k..1M) (got {})", b.bitrate),
    )?;
    positive(b.heartbeat_period_s, "devices.can.heartbeat_period_s")?;
    check(
        b.heartbeat_period_s * 1000.0 <= f64::from(u16::MAX),
        "devices.can.heartbeat_period_s",
        || {
            format!(
                "the producer time (0x1017) is a u16 in ms: at most 65.535 s (got {})",
                b.heartbeat_period_s
            )
        },
    )?;
    check(
        b.heartbeat_misses >= 1,
        "devices.can.heartbeat_misses",
        || "must be >= 1 (got 0)".to_string(),
    )?;
    positive(b.sdo_timeout_s, "devices.can.sdo_timeout_s")?;
    check(
        (1..=10).contains(&b.sdo_tries),
        "devices.can.sdo_tries",
        || format!("must be within [1, 10] (got {})", b.sdo_tries),
    )?;
    check(
        (1..=127).contains(&b.master_node_id),
        "devices.can.master_node_id",
        || format!("must be within [1, 127] (got {})", b.master_node_id),
    )?;
    check(
        b.master_node_id != b.right.node_id && b.master_node_id != b.left.node_id,
        "devices.can.master_node_id",
        || format!("{} is a drive's node id", b.master_node_id),
    )?;
    positive(
        b.master_heartbeat_period_s,
        "devices.can.master_heartbeat_period_s",
    )?;
    non_negative(b.consumer_heartbeat_s, "devices.can.consumer_heartbeat_s")?;
    check(
        b.consumer_heartbeat_s == 0.0
            || (b.consumer_heartbeat_s > b.master_heartbeat_period_s
                && b.consumer_heartbeat_s * 1000.0 <= f64::from(u16::MAX)),
        "devices.can.consumer_heartbeat_s",
        || {
            format!(
                "must be 0 (off) or longer than master_heartbeat_period_s ({} s) and at most \
                 65.535 s (0x1016 holds ms in 16 bits) (got {})",
                b.master_heartbeat_period_s, b.consumer_heartbeat_s
            )
        },
    )?;
    non_negative(b.rpdo_timeout_s, "devices.can.rpdo_timeout_s")?;
    check(
        b.rpdo_timeout_s == 0.0
            || (b.rpdo_timeout_s > c.control.period_s
                && b.rpdo_timeout_s * 1000.0 <= f64::from(u16::MAX)),
        "devices.can.rpdo_timeout_s",
        || {
            format!(
                "must be 0 (off) or longer than control.period_s ({} s) and at most 65.535 s \
                 (got {})",
                c.control.period_s, b.rpdo_timeout_s
            )
        },
    )?;
    positive(b.stop_timeout_s, "devices.can.stop_timeout_s")?;
    positive(b.at_rest_rad_s, "devices.can.at_rest_rad_s")?;
    for (name, d) in [("right", &b.right), ("left", &b.left)] {
        check(
            (1..=127).contains(&d.node_id),
            &format!("devices.can.{name}.node_id"),
            || format!("must be within [1, 127] (got {})", d.node_id),
        )?;
        check(
            d.counts_per_rev > 0,
            &format!("devices.can.{name}.counts_per_rev"),
            || "must be > 0 (got 0)".to_string(),
        )?;
        positive(d.gear_ratio, &format!("devices.can.{name}.gear_ratio"))?;
    }
    check(
        b.right.node_id != b.left.node_id,
        "devices.can.left.node_id",
        || format!("both drives have node id {}", b.left.node_id),
    )?;
    Ok(())
}

/// True for a `HOST:PORT` address: a non-empty host and a port 1-65535 (what the laser's
/// address and the fleet's broker take).
pub fn host_port(s: &str) -> bool {
    match s.rsplit_once(':') {
        Some((host, port)) => !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0),
        None => false,
    }
}

fn valid_can_interface(s: &str) -> bool {
    if let Some(name) = s.strip_prefix("user:") {
        return !name.is_empty()
            && name.len() <= 32
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    }
    // Linux IFNAMSIZ is 16 including the terminating NUL.
    !s.is_empty()
        && s.len() < 16
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
}

#[cfg(test)]
mod test {
    use super::*;

    fn p(text: &str) -> Result<Config, ConfigError> {
        parse(text, Path::new("vehicle.toml"))
    }

    #[test]
    fn defaults_are_table_1_of_the_paper() {
        let c = p("schema_version = 1\n").unwrap();
        assert_eq!(c.vehicle.wheel_radius_m, 0.09);
        assert_eq!(c.vehicle.half_track_m, 0.3);
        assert_eq!(
            (c.controller.k1, c.controller.k2, c.controller.k3),
            (0.7, 6.0, 0.5)
        );
        assert_eq!(c.estimator.sigma_rho_rho, 0.002);
        assert_eq!(c.estimator.sigma_alpha_alpha, 0.001);
        assert_eq!((c.start.x, c.start.y, c.start.theta), (1.65, -2.0, 0.0));
        assert_eq!(c.planner.resolution_m, 0.4);
        assert_eq!(c.control.period_s, 0.01);
        assert_eq!(c, Config::default());
    }

    #[test]
    fn live_view_address_must_be_ip_and_port() {
        let c = p("schema_version = 1\n").unwrap();
        assert_eq!(c.live_view.address, "127.0.0.1:8765");
        assert!(c.live_view.enabled);
        let c = p("schema_version = 1\n[live_view]\naddress = \"0.0.0.0:0\"\n").unwrap();
        assert_eq!(c.live_view.address, "0.0.0.0:0");
        for bad in ["localhost:8765", "127.0.0.1", "127.0.0.1:70000"] {
            let text = format!("schema_version = 1\n[live_view]\naddress = \"{bad}\"\n");
            let e = p(&text).unwrap_err();
            assert_eq!(e.key, "live_view.address", "{bad}");
            assert!(e.to_string().contains(bad), "{e}");
        }
    }

    #[test]
    fn estimator_mode_and_map_files_are_checked_together() {
        let c = p("schema_version = 1\n").unwrap();
        assert_eq!(c.estimator.mode, EstimatorMode::Slam);
        let c = p("schema_version = 1\n[estimator]\nmode = \"localize\"\nmap_file = \"m.map\"\n")
            .unwrap();
        assert_eq!(c.estimator.mode, EstimatorMode::Localize);
        let c =
            p("schema_version = 1\n[estimator]\nmap_file = \"m.map\"\nsave_map_file = \"n.map\"\n")
                .unwrap();
        assert_eq!(c.estimator.save_map_file, "n.map");
        let e = p("schema_version = 1\n[estimator]\nmode = \"localize\"\n").unwrap_err();
        assert_eq!(e.key, "estimator.map_file");
        assert!(e.message.contains("localize"), "{e}");
        let e = p("schema_version = 1\n[estimator]\nmode = \"localize\"\nmap_file = \"m\"\nsave_map_file = \"n\"\n")
            .unwrap_err();
        assert_eq!(e.key, "estimator.save_map_file");
        let e = p("schema_version = 1\n[estimator]\nmode = \"mapping\"\n").unwrap_err();
        assert_eq!(e.key, "estimator.mode");
        assert!(e.message.contains("localize"), "{e}");
    }

    #[test]
    fn the_shipped_vehicle_file_is_valid() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config/vehicle.toml");
        load(&path).unwrap();
    }

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let e = p("schema_version = 1\n[vehicle]\nwheel_radus_m = 0.1\n").unwrap_err();
        assert_eq!(e.key, "vehicle.wheel_radus_m");
        assert_eq!(e.line, Some(3));
        let s = e.to_string();
        assert!(
            s.starts_with("vehicle.toml:3: vehicle.wheel_radus_m: unknown field"),
            "{s}"
        );
        assert!(!s.contains('\n'), "{s}");
    }

    #[test]
    fn wrong_type_names_the_key() {
        let e = p("schema_version = 1\n\n[controller]\nk1 = \"fast\"\n").unwrap_err();
        assert_eq!(e.key, "controller.k1");
        assert_eq!(e.line, Some(4));
        assert!(e.message.contains("invalid type"), "{e}");
        let e = p("schema_version = 1\n[devices.laser]\ndialect = \"cola-c\"\n").unwrap_err();
        assert_eq!(e.key, "devices.laser.dialect");
        assert!(e.message.contains("cola-a"), "{e}");
    }

    #[test]
    fn out_of_range_names_the_key_and_value() {
        let e = p("schema_version = 1\n[controller]\nk2 = -6\n").unwrap_err();
        assert_eq!(e.key, "controller.k2");
        assert_eq!(e.line, Some(3));
        assert_eq!(e.message, "must be > 0 (got -6)");
        let drive = |id| {
            format!("node_id = {id}\ncounts_per_rev = 4096\ngear_ratio = 20.0\ninverted = true\n")
        };
        let text = format!("schema_version = 1\n[devices.can.left]\n{}", drive(1));
        let e = p(&text).unwrap_err();
        assert_eq!(e.key, "devices.can.left.node_id");
        assert_eq!(e.line, Some(3));
        let e = p("schema_version = 1\n[devices.can.left]\nnode_id = 3\n").unwrap_err();
        assert!(e.message.contains("missing field `counts_per_rev`"), "{e}");
        assert_eq!(e.key, "devices.can.left");
        let text = format!("schema_version = 1\n[devices.can.right]\n{}", drive(200));
        let e = p(&text).unwrap_err();
        assert_eq!(e.key, "devices.can.right.node_id");
        assert!(e.message.contains("[1, 127]"), "{e}");
        let e = p("schema_version = 1\n[devices.can.right]\nnode_id = 300\n").unwrap_err();
        assert_eq!(e.key, "devices.can.right.node_id");
        assert_eq!(e.line, Some(3));
    }

    #[test]
    fn a_laser_confirmation_time_needs_the_protective_field() {
        let c = p("schema_version = 1\n[planner]\nlaser_confirm_s = 1.0\n").unwrap();
        assert_eq!(c.planner.laser_confirm_s, 1.0);
        let e =
            p("schema_version = 1\n[planner]\nlaser_confirm_s = 1.0\n[safety]\nenabled = false\n")
                .unwrap_err();
        assert_eq!(e.key, "planner.laser_confirm_s");
        assert!(e.message.contains("safety.enabled"), "{e}");
        let e = p("schema_version = 1\n[planner]\nlaser_confirm_s = 20.0\n").unwrap_err();
        assert!(e.message.contains("[0, 10]"), "{e}");
        let off = p("schema_version = 1\n[safety]\nenabled = false\n").unwrap();
        assert_eq!(off.planner.laser_confirm_s, 0.0);
    }

    #[test]
    fn missing_schema_version_and_syntax_errors_are_reported() {
        let e = p("[vehicle]\n").unwrap_err();
        assert!(e.message.contains("schema_version"), "{e}");
        let e = p("schema_version = 2\n").unwrap_err();
        assert_eq!(e.key, "schema_version");
        let e = p("schema_version = 1\n[vehicle\n").unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(!e.to_string().contains('\n'));
    }

    #[test]
    fn interfaces_and_addresses() {
        assert!(valid_can_interface("can0"));
        assert!(valid_can_interface("vcan0"));
        assert!(valid_can_interface("user:sim"));
        assert!(!valid_can_interface("user:"));
        assert!(!valid_can_interface("a-very-long-interface-name"));
        assert!(host_port("127.0.0.1:2112"));
        assert!(host_port("lms151.local:2111"));
        assert!(!host_port("127.0.0.1"));
        assert!(!host_port("127.0.0.1:0"));
    }
}
