//! can-driver: the CANopen master of the two wheel drives, as pure logic.
//!
//! [`Core`] takes frames, wheel commands and ticks with their times and returns the frames to
//! send and the samples to publish. Around it: [`event_loop`] (the WaitSet over the CAN
//! interface and the topics, the SYNC ticks, the controlled stop), [`sync_clock`] (the SYNC
//! grid and how the loop waits for it), [`ports`] (the topics, the CAN interface opened with
//! retries) and [`logging`] (the line of each [`Event`], the start and stop lines). The binary
//! (`src/main.rs`) only parses the options and wires these together.
//!
//! Per drive: start-up SDOs while pre-operational (heartbeat producer, PDO mapping, target
//! velocity 0, profile velocity mode, the ramps: profile acceleration 0x6083, profile
//! deceleration 0x6084, quick stop deceleration 0x6085 and quick stop option code 0x605A =
//! 6, which a drive may not refuse (it is then not started: the protective field's braking
//! distance would not hold), then the drive's watch of the master: consumer
//! heartbeat 0x1016, abort connection option 0x6007, RPDO deadline 0x1400 sub 5, each of
//! which a drive may refuse), NMT start, then the CiA 402 state machine to Operation
//! Enabled. Each start-up request is tried up to `sdo_tries` times. A drive that reboots
//! (boot-up heartbeat) or comes back after silence is configured again from the start.
//!
//! Every control period ([`Core::on_tick`]): the master's own heartbeat when due, both
//! RPDOs (controlword + target velocity), then SYNC. The TPDOs that answer the SYNC complete
//! one [`WheelOdometry`] with both wheels of that SYNC, returned by [`Core::on_frame`] as
//! soon as the last TPDO arrives; a TPDO that does not arrive by the next tick is counted,
//! its wheel flagged, and the odometry published anyway (once per SYNC).
//!
//! Safety:
//! - The target velocity is zero unless a `Run` command newer than the command timeout
//!   exists and both drives are alive, in Operation Enabled and without fault. Liveness and
//!   the drives' states are judged for both drives before any RPDO of the cycle is built, so
//!   the cycle that sees a fault sends target 0 to every drive.
//! - A drive silent for `heartbeat_misses` heartbeat periods is lost: in that cycle every
//!   drive gets target 0, and from the next cycle on the lost drive gets the configured loss
//!   reaction (controlword 0x0002 quick stop in every RPDO, or NMT stop plus target 0), for
//!   as long as it stays silent: it may still listen.
//! - A power-stage-off controlword (0x0000, 0x0006, 0x0007, a fault reset) is never sent to
//!   a drive in Operation Enabled or Quick Stop Active whose wheel is not at rest, nor to a
//!   drive whose state is not known yet (no TPDO since its start-up): quick stop (0x0002) is
//!   sent instead ([`Event::Guarded`]).
//! - A stop ([`Core::begin_stop`], on SIGTERM) commands target 0, waits for the wheels to
//!   rest (at most `stop_timeout_s`), and only then sends shutdown (0x0006); wheels still
//!   turning at the bound get quick stop instead.
//! - The protective field ([`agv_safety`], `[safety]`) is applied last, to the wheel speeds
//!   of every RPDO: every LaserScan ([`Core::on_scan`]) is judged against the fields sized
//!   for the command sent and the measured wheel speeds, and every tick checks that scans
//!   still arrive. A protective stop sends target 0 to both drives at once (the RPDOs go out
//!   with the scan, not at the next tick), the drive's profile deceleration doing the ramp;
//!   a warning scales both wheel speeds so that the forward speed is at most the limit,
//!   keeping the curvature. The state is a [`SafetyField`], returned on every scan and on
//!   every change.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod event_loop;
pub mod logging;
pub mod ports;
pub mod sync_clock;

use core::fmt;

use agv_can::BusError;
use agv_canopen::cia402::quick_stop_option;
use agv_canopen::cia402::{DriveMaster, DriveMasterConfig, DriveTarget, controlword};
use agv_canopen::drive::{
    BrakeObject, Braking, DriveConfig, DriveFeedback, Supervision, SupervisionObject,
};
use agv_canopen::encoder::{Unwrapper, VelocityUnit, WheelScale};
use agv_canopen::nmt::{Heartbeat, HeartbeatEvent, HeartbeatMonitor, Liveness, NmtCommand};
use agv_canopen::sdo::{AbortCode, SdoRequestKind, SdoSequence, SdoTransferError, SequenceAction};
use agv_canopen::sync::SyncProducer;
use agv_canopen::{Frame, Message, NodeId};
use agv_ipc_types::{
    BusState, Cia402State, CommandMode, DriveInfo, DriveStatus, LEFT, LaserScan, NmtState, RIGHT,
    SafetyField, WheelCommand, WheelOdometry, WheelState,
};
use agv_model::{DiffDrive, Twist, Wheels};
use agv_safety::{Decision, Monitor, Motion};

pub use crate::event_loop::{EventLoop, LoopError};
pub use crate::ports::{Ports, PortsError, open_transport};
pub use crate::sync_clock::{SyncClock, Timing};

/// One drive's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveParams {
    /// CANopen node id.
    pub node: NodeId,
    /// Encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Motor revolutions per wheel revolution.
    pub gear_ratio: f64,
    /// A positive motor velocity drives the vehicle backwards.
    pub inverted: bool,
}

/// What the master sends a drive whose heartbeat it lost, after target velocity 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossReaction {
    /// Controlword 0x0002 (quick stop) with target 0 in every RPDO while it is silent.
    QuickStop,
    /// NMT stop (repeated every heartbeat period), and target 0 in every RPDO.
    NmtStop,
}

/// The driver's settings (from the vehicle configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// SYNC period, s.
    pub period_s: f64,
    /// Zero velocity when no fresh command arrived for this long, s.
    pub command_timeout_s: f64,
    /// Heartbeat period the drives are configured to produce, s.
    pub heartbeat_period_s: f64,
    /// Silent for this many heartbeat periods = fault.
    pub heartbeat_misses: u32,
    /// SDO timeout, s.
    pub sdo_timeout_s: f64,
    /// Tries per start-up SDO request.
    pub sdo_tries: u8,
    /// Unit of 0x60FF / 0x606C.
    pub velocity_unit: VelocityUnit,
    /// The master's own node id (its heartbeat).
    pub master_node: NodeId,
    /// The master's heartbeat period, s.
    pub master_heartbeat_period_s: f64,
    /// Consumer heartbeat time configured on the drives (0x1016), s; 0 = not configured.
    pub consumer_heartbeat_s: f64,
    /// RPDO deadline configured on the drives (0x1400 sub 5), s; 0 = not configured.
    pub rpdo_timeout_s: f64,
    /// 0x6007 value written to the drives.
    pub abort_connection: i16,
    /// What a lost drive is sent.
    pub loss_reaction: LossReaction,
    /// A stop waits at most this long for the wheels to rest, s.
    pub stop_timeout_s: f64,
    /// Slower than this a wheel is at rest, rad/s.
    pub at_rest_rad_s: f64,
    /// Profile acceleration written to 0x6083, wheel rad/s^2 (`vehicle.max_wheel_accel_rad_s2`:
    /// what the controller's commands assume).
    pub profile_acceleration_rad_s2: f64,
    /// Profile deceleration 0x6084 and quick stop deceleration 0x6085, wheel rad/s^2
    /// (`vehicle.max_wheel_accel_rad_s2`): a protective stop (target 0) and a quick stop
    /// brake at it. Must be at least `safety.deceleration_m_s2 / wheel_radius_m`, the
    /// braking the protective field is sized for.
    pub brake_deceleration_rad_s2: f64,
    /// Right and left drive.
    pub drives: [DriveParams; 2],
    /// Wheel radius and half track (the forward speed of a wheel command).
    pub wheels: DiffDrive,
    /// The protective field; `None` when `[safety] enabled = false`.
    pub safety: Option<agv_safety::Params>,
}

impl Params {
    /// The driver's settings from the vehicle configuration.
    pub fn from_config(c: &agv_config::Config) -> Result<Self, ParamsError> {
        let can = &c.devices.can;
        let drive = |d: &agv_config::Drive,
                     which: &'static str|
         -> Result<DriveParams, ParamsError> {
            Ok(DriveParams {
                node: NodeId::new(d.node_id).map_err(|_| ParamsError::NodeId(which, d.node_id))?,
                counts_per_rev: d.counts_per_rev,
                gear_ratio: d.gear_ratio,
                inverted: d.inverted,
            })
        };
        Ok(Self {
            period_s: c.control.period_s,
            command_timeout_s: c.control.command_timeout_s,
            heartbeat_period_s: can.heartbeat_period_s,
            heartbeat_misses: can.heartbeat_misses,
            sdo_timeout_s: can.sdo_timeout_s,
            sdo_tries: u8::try_from(can.sdo_tries).unwrap_or(u8::MAX),
            velocity_unit: match can.velocity_unit {
                agv_config::VelocityUnit::CountsPerSecond => VelocityUnit::CountsPerSecond,
                agv_config::VelocityUnit::MotorRpm => VelocityUnit::MotorRpm,
            },
            master_node: NodeId::new(can.master_node_id)
                .map_err(|_| ParamsError::NodeId("master", can.master_node_id))?,
            master_heartbeat_period_s: can.master_heartbeat_period_s,
            consumer_heartbeat_s: can.consumer_heartbeat_s,
            rpdo_timeout_s: can.rpdo_timeout_s,
            abort_connection: can.abort_connection.code(),
            loss_reaction: match can.loss_reaction {
                agv_config::LossReaction::QuickStop => LossReaction::QuickStop,
                agv_config::LossReaction::NmtStop => LossReaction::NmtStop,
            },
            stop_timeout_s: can.stop_timeout_s,
            at_rest_rad_s: can.at_rest_rad_s,
            profile_acceleration_rad_s2: c.vehicle.max_wheel_accel_rad_s2,
            brake_deceleration_rad_s2: c.vehicle.max_wheel_accel_rad_s2,
            drives: [drive(&can.right, "right")?, drive(&can.left, "left")?],
            wheels: DiffDrive {
                wheel_radius: c.vehicle.wheel_radius_m,
                half_track: c.vehicle.half_track_m,
            },
            safety: c.safety.enabled.then(|| agv_safety::Params::from_config(c)),
        })
    }
}

/// Settings the driver cannot work with.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamsError {
    /// A node id outside 1..=127.
    NodeId(&'static str, u8),
    /// Counts per revolution or gear ratio unusable (which drive, why).
    Scale(&'static str, agv_canopen::encoder::ScaleError),
    /// The heartbeat period or miss count is unusable.
    Heartbeat(agv_canopen::nmt::HeartbeatConfigError),
    /// The drive's start-up SDO list cannot be built (which drive, why).
    Startup(&'static str, StartupError),
    /// The SYNC counter's overflow value is unusable.
    Sync(agv_canopen::sync::SyncError),
    /// The drives brake more gently than the protective field assumes: the vehicle would
    /// stop beyond the field.
    BrakingBelowField {
        /// The drives' deceleration at the wheel, rad/s^2.
        deceleration_rad_s2: f64,
        /// What the field is sized for at the wheel, rad/s^2.
        needed_rad_s2: f64,
        /// `safety.deceleration_m_s2`, m/s^2.
        field_deceleration_m_s2: f64,
        /// The wheel radius, m.
        wheel_radius_m: f64,
    },
    /// A ramp cannot be written to the drive: 0x6083..0x6085 cannot hold it.
    RampUnrepresentable {
        /// Which drive.
        drive: &'static str,
        /// Which ramp (profile acceleration, profile deceleration, quick stop deceleration).
        ramp: &'static str,
        /// The ramp at the wheel, rad/s^2.
        rad_s2: f64,
        /// The drive's velocity units per wheel rad/s.
        units_per_wheel_rad_s: f64,
    },
}

/// Why a drive's start-up SDO list cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartupError {
    /// The drive's own configuration (PDO mapping, heartbeat) is refused.
    Config(agv_canopen::drive::DriveConfigError),
    /// The list has no room for the braking or supervision objects.
    ListFull(agv_canopen::sdo::SdoListFull),
}

impl fmt::Display for StartupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StartupError::Config(e) => write!(f, "{e}"),
            StartupError::ListFull(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for StartupError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StartupError::Config(e) => Some(e),
            StartupError::ListFull(e) => Some(e),
        }
    }
}

impl From<agv_canopen::drive::DriveConfigError> for StartupError {
    fn from(e: agv_canopen::drive::DriveConfigError) -> Self {
        StartupError::Config(e)
    }
}

impl From<agv_canopen::sdo::SdoListFull> for StartupError {
    fn from(e: agv_canopen::sdo::SdoListFull) -> Self {
        StartupError::ListFull(e)
    }
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamsError::NodeId(w, id) => write!(f, "{w} drive: node id {id} outside 1..=127"),
            ParamsError::Scale(w, e) => write!(f, "{w} drive: {e}"),
            ParamsError::Heartbeat(e) => write!(f, "heartbeat: {e}"),
            ParamsError::Startup(w, e) => write!(f, "{w} drive: start-up list: {e}"),
            ParamsError::Sync(e) => write!(f, "SYNC: {e}"),
            ParamsError::BrakingBelowField {
                deceleration_rad_s2,
                needed_rad_s2,
                field_deceleration_m_s2,
                wheel_radius_m,
            } => write!(
                f,
                "braking: the drives' deceleration {deceleration_rad_s2} rad/s^2 at the wheel is \
                 below the {needed_rad_s2:.3} rad/s^2 the protective field is sized for \
                 (safety.deceleration_m_s2 {field_deceleration_m_s2} m/s^2 / wheel radius \
                 {wheel_radius_m} m): the vehicle would stop beyond the field"
            ),
            ParamsError::RampUnrepresentable {
                drive,
                ramp,
                rad_s2,
                units_per_wheel_rad_s,
            } => write!(
                f,
                "braking: {drive} drive: {ramp} {rad_s2} rad/s^2 at the wheel is not a value \
                 0x6083..0x6085 can hold ({units_per_wheel_rad_s} units per wheel rad/s)"
            ),
        }
    }
}

impl std::error::Error for ParamsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ParamsError::Scale(_, e) => Some(e),
            ParamsError::Heartbeat(e) => Some(e),
            ParamsError::Startup(_, e) => Some(e),
            ParamsError::Sync(e) => Some(e),
            ParamsError::NodeId(..)
            | ParamsError::BrakingBelowField { .. }
            | ParamsError::RampUnrepresentable { .. } => None,
        }
    }
}

/// Why the wheels were commanded to stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopCause {
    /// No heartbeat for this long.
    HeartbeatLost {
        /// Seconds since the last heartbeat (NaN: none was ever heard).
        silent_s: f64,
    },
    /// An EMCY with this error code.
    Emergency(u16),
    /// The drive left Operation Enabled without being told to (its statusword).
    LeftOperationEnabled {
        /// The state it is in now.
        state: Cia402State,
        /// Its statusword.
        statusword: u16,
    },
}

impl fmt::Display for StopCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopCause::HeartbeatLost { silent_s } if silent_s.is_finite() => {
                write!(f, "heartbeat lost (silent for {silent_s:.3} s)")
            }
            StopCause::HeartbeatLost { .. } => f.write_str("heartbeat lost (never heard)"),
            StopCause::Emergency(code) => write!(f, "EMCY 0x{code:04X}"),
            StopCause::LeftOperationEnabled { state, statusword } => write!(
                f,
                "left Operation Enabled by itself (now {state}, statusword 0x{statusword:04X})"
            ),
        }
    }
}

/// Node ids of the drives a frame went to (0 = none), for log lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Nodes(pub [u8; 2]);

impl fmt::Display for Nodes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            [0, 0] => f.write_str("no drive"),
            [a, 0] | [0, a] => write!(f, "node {a}"),
            [a, b] => write!(f, "nodes {a} and {b}"),
        }
    }
}

/// Something worth a log line (state changes, faults, what was sent); the binary drains
/// them. Every event that names frames describes frames already handed out to be sent.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A drive's start-up configuration began (boot, reboot or return after silence).
    Configuring(NodeId),
    /// A drive is configured and operational.
    Operational(NodeId),
    /// A drive reached Operation Enabled.
    Enabled(NodeId),
    /// A drive went silent past its heartbeat deadline; in this cycle target velocity 0 was
    /// sent to `zeroed`, the lost drive's RPDO with `controlword`.
    Lost {
        /// The silent drive.
        node: NodeId,
        /// How long it has been silent, s (NaN: never heard).
        silent_s: f64,
        /// The drives sent target 0 in this cycle.
        zeroed: Nodes,
        /// The controlword of the lost drive's RPDO.
        controlword: u16,
    },
    /// The loss reaction went to a lost drive for the first time (and goes every cycle, or
    /// every heartbeat period for NMT stop, while it stays silent).
    LossReaction {
        /// The silent drive.
        node: NodeId,
        /// What was sent.
        reaction: LossReaction,
    },
    /// A drive faulted or left Operation Enabled: target 0 went to `zeroed` in this cycle.
    Stopping {
        /// The drive.
        node: NodeId,
        /// Why.
        cause: StopCause,
        /// The drives sent target 0.
        zeroed: Nodes,
    },
    /// A controlword that would switch the power stage off with the wheel turning was
    /// replaced by quick stop (reported once per episode).
    Guarded {
        /// The drive.
        node: NodeId,
        /// The word the state machine asked for.
        wanted: u16,
        /// The word sent.
        sent: u16,
        /// The wheel's speed, rad/s (NaN: unknown).
        wheel_rad_s: f64,
    },
    /// A controlled stop began: target velocity 0 went to `zeroed` in this cycle.
    StopBegun {
        /// The drives sent target 0.
        zeroed: Nodes,
    },
    /// A controlled stop ended: `controlword` went to `nodes`.
    Stopped {
        /// True when every wheel was at rest (then shutdown 0x0006 was sent); false when
        /// the bound passed first (then quick stop 0x0002 was sent).
        at_rest: bool,
        /// Seconds from the stop request.
        after_s: f64,
        /// The fastest wheel at that moment, rad/s (NaN: no feedback).
        max_wheel_rad_s: f64,
        /// The controlword sent.
        controlword: u16,
        /// The drives it went to.
        nodes: Nodes,
    },
    /// A start-up SDO request got no answer in time and was sent again.
    SdoRetry {
        /// The drive.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Sub-index.
        subindex: u8,
    },
    /// An SDO transfer of the start-up failed after its tries (start-up resumes in 1 s).
    SdoFailed(NodeId, String),
    /// A drive refused a supervision object: it does not watch the master that way.
    SupervisionRefused {
        /// The drive.
        node: NodeId,
        /// The object.
        object: SupervisionObject,
        /// The drive's abort code.
        code: AbortCode,
    },
    /// A drive refused one of its ramps (0x6083, 0x6084, 0x6085, 0x605A): it is not started
    /// (its braking distance could be longer than the protective field), and start-up tries
    /// that write again every second (reported once until the drive takes it).
    BrakeRefused {
        /// The drive.
        node: NodeId,
        /// The object.
        object: BrakeObject,
        /// The value written (acceleration units, or the option code).
        value: u32,
        /// The drive's abort code.
        code: AbortCode,
    },
    /// EMCY received (code 0 = error reset).
    Emergency(NodeId, u16),
    /// The drive master reports a stuck transition.
    Stuck(NodeId, String),
    /// The protective field changed state (clear, warning, protective stop); the RPDOs with
    /// the new targets went out with it.
    Field(SafetyField),
    /// The CAN controller reported a bus problem.
    Bus(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Start-up SDOs in progress.
    Configuring,
    /// A start-up SDO failed; resume at the given time.
    RetryAt(f64),
    /// NMT start sent, PDOs running.
    Running,
    /// Silent past the heartbeat deadline.
    Lost,
}

/// The loss reaction's progress for a lost drive.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Loss {
    /// Cycles since the loss (0: the cycle that found it).
    cycles: u32,
    /// When the last NMT stop went out (NMT stop reaction).
    nmt_stop_s: Option<f64>,
}

struct DriveCtx {
    params: DriveParams,
    config: DriveConfig,
    scale: WheelScale,
    master: DriveMaster,
    heartbeat: HeartbeatMonitor,
    unwrapper: Unwrapper,
    sdo: SdoSequence,
    phase: Phase,
    feedback: DriveFeedback,
    got_tpdo: [bool; 2],
    info: DriveInfo,
    emcy_fault: bool,
    enabled_reported: bool,
    stuck_reported: bool,
    guard_reported: bool,
    /// A refused ramp was reported (until the drive is configured).
    brake_refused_reported: bool,
    /// In Operation Enabled at the last cycle.
    was_enabled: bool,
    loss: Option<Loss>,
    /// The controlword of the last RPDO sent (what the drive was told).
    last_sent_cw: Option<u16>,
    /// When the drive was configured (its heartbeat producer set): from then on a heartbeat
    /// is due, even if none was ever heard (its boot-up may have gone unseen).
    running_since_s: Option<f64>,
}

impl DriveCtx {
    fn sign(&self) -> f64 {
        if self.params.inverted { -1.0 } else { 1.0 }
    }

    fn healthy(&self) -> bool {
        self.phase == Phase::Running
            && !self.emcy_fault
            && self.master.state() == Cia402State::OperationEnabled
    }

    /// The state the drive's latest statusword reports.
    fn observed_state(&self) -> Cia402State {
        self.feedback
            .statusword
            .map_or(Cia402State::Unknown, Cia402State::from_statusword)
    }

    /// The wheel's speed from the latest TPDO, rad/s (at the wheel, unsigned).
    fn wheel_speed(&self) -> Option<f64> {
        self.feedback
            .velocity
            .map(|v| self.scale.wheel_rad_s(v).abs())
    }

    fn restart(&mut self, events: &mut Vec<Event>) {
        self.phase = Phase::Configuring;
        self.sdo.restart();
        self.master.reset();
        self.unwrapper.reset();
        self.feedback = DriveFeedback::default();
        self.enabled_reported = false;
        self.was_enabled = false;
        self.loss = None;
        self.last_sent_cw = None;
        self.running_since_s = None;
        if events.len() < 256 {
            events.push(Event::Configuring(self.params.node));
        }
    }
}

/// What a tick produced.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickOutput {
    /// The previous SYNC's odometry, if its TPDOs did not all arrive (published anyway).
    pub odometry: Option<WheelOdometry>,
    /// Drive status, every 10 ticks and whenever a drive's state changes.
    pub status: Option<DriveStatus>,
    /// The protective field's state, when it changed in this tick (no scan for too long).
    pub field: Option<SafetyField>,
}

/// The pending odometry of the last SYNC.
#[derive(Debug, Clone, Copy)]
struct Pending {
    counter: u32,
    origin_ns: u64,
}

/// A controlled stop in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stop {
    since_s: f64,
    /// The first cycle of the stop went out (and was reported).
    begun: bool,
    /// The last word, once decided: 0x0006 (at rest) or 0x0002 (bound passed).
    decided: Option<u16>,
}

/// The CANopen master of both drives.
pub struct Core {
    params: Params,
    drives: [DriveCtx; 2],
    sync: SyncProducer,
    sync_count: u32,
    pending: Option<Pending>,
    command: Option<(WheelCommand, f64)>,
    status: DriveStatus,
    ticks: u64,
    status_dirty: bool,
    events: Vec<Event>,
    started: bool,
    heartbeat_due_s: f64,
    stop: Option<Stop>,
    /// Every drive healthy at the last cycle (for the Stopping event).
    were_healthy: [bool; 2],
    /// The protective field (None: disabled).
    field: Option<Monitor>,
}

impl fmt::Debug for Core {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Core")
            .field("sync_count", &self.sync_count)
            .field("status", &self.status)
            .finish()
    }
}

fn ms(s: f64) -> u16 {
    (s * 1000.0).round().clamp(0.0, 65_535.0) as u16
}

/// A controlword that keeps the power stage on with the motor under control: enable
/// operation (with or without halt) or quick stop.
fn keeps_control(cw: u16) -> bool {
    let low = cw & 0x008F;
    low == controlword::ENABLE_OPERATION || (cw & 0x0086) == controlword::QUICK_STOP
}

impl Core {
    /// A master for the two drives of `params`.
    pub fn new(params: Params) -> Result<Self, ParamsError> {
        if let Some(s) = params.safety {
            let needed = s.safety.deceleration_m_s2 / params.wheels.wheel_radius;
            if params.brake_deceleration_rad_s2.is_nan()
                || params.brake_deceleration_rad_s2 < needed
            {
                return Err(ParamsError::BrakingBelowField {
                    deceleration_rad_s2: params.brake_deceleration_rad_s2,
                    needed_rad_s2: needed,
                    field_deceleration_m_s2: s.safety.deceleration_m_s2,
                    wheel_radius_m: params.wheels.wheel_radius,
                });
            }
        }
        let hb_ms = ms(params.heartbeat_period_s).max(1);
        let supervision = Supervision {
            master: params.master_node,
            consumer_heartbeat_ms: ms(params.consumer_heartbeat_s),
            abort_connection: Some(params.abort_connection),
            rpdo_deadline_ms: ms(params.rpdo_timeout_s),
        };
        let make = |d: DriveParams, which: &'static str| -> Result<DriveCtx, ParamsError> {
            let scale = WheelScale::new(
                f64::from(d.counts_per_rev),
                d.gear_ratio,
                params.velocity_unit,
            )
            .map_err(|e| ParamsError::Scale(which, e))?;
            let mut config = DriveConfig::new(d.node);
            config.heartbeat_ms = hb_ms;
            let startup = |e: StartupError| ParamsError::Startup(which, e);
            let mut requests = config.startup_requests().map_err(|e| startup(e.into()))?;
            let brake = |ramp: &'static str, rad_s2: f64| {
                scale
                    .acceleration_units(rad_s2)
                    .ok_or(ParamsError::RampUnrepresentable {
                        drive: which,
                        ramp,
                        rad_s2,
                        units_per_wheel_rad_s: scale.units_per_wheel_rad_s(),
                    })
            };
            let braking = Braking {
                profile_acceleration: brake(
                    "profile acceleration",
                    params.profile_acceleration_rad_s2,
                )?,
                profile_deceleration: brake(
                    "profile deceleration",
                    params.brake_deceleration_rad_s2,
                )?,
                quick_stop_deceleration: brake(
                    "quick stop deceleration",
                    params.brake_deceleration_rad_s2,
                )?,
                quick_stop_option: quick_stop_option::QUICK_STOP_RAMP_STAY,
            };
            requests
                .extend_from(&braking.requests(d.node).map_err(|e| startup(e.into()))?)
                .map_err(|e| startup(e.into()))?;
            let supervision_from = requests.len();
            let watch = supervision
                .requests(d.node, &config.pdos)
                .map_err(|e| startup(e.into()))?;
            requests
                .extend_from(&watch)
                .map_err(|e| startup(e.into()))?;
            let mut sdo = SdoSequence::new(requests, params.sdo_timeout_s)
                .with_tries(params.sdo_tries.max(1));
            for i in supervision_from..requests.len() {
                sdo.set_optional(i);
            }
            let heartbeat = HeartbeatMonitor::with_factor(
                params.heartbeat_period_s,
                f64::from(params.heartbeat_misses.max(1)),
            )
            .map_err(ParamsError::Heartbeat)?;
            Ok(DriveCtx {
                params: d,
                config,
                scale,
                master: DriveMaster::new(d.node, DriveMasterConfig::default()),
                heartbeat,
                unwrapper: Unwrapper::default(),
                sdo,
                phase: Phase::Configuring,
                feedback: DriveFeedback::default(),
                got_tpdo: [false; 2],
                info: DriveInfo {
                    heartbeat_age_s: -1.0,
                    node_id: d.node.get(),
                    nmt_state: agv_ipc_types::NMT_NO_HEARTBEAT,
                    cia402_state: Cia402State::Unknown.code(),
                    ..DriveInfo::default()
                },
                emcy_fault: false,
                enabled_reported: false,
                stuck_reported: false,
                guard_reported: false,
                brake_refused_reported: false,
                was_enabled: false,
                loss: None,
                last_sent_cw: None,
                running_since_s: None,
            })
        };
        let drives = [
            make(params.drives[RIGHT], "right")?,
            make(params.drives[LEFT], "left")?,
        ];
        let sync = SyncProducer::new(240).map_err(ParamsError::Sync)?;
        Ok(Self {
            params,
            drives,
            sync,
            sync_count: 0,
            pending: None,
            command: None,
            status: DriveStatus {
                bus_state: BusState::ErrorActive.code(),
                ..DriveStatus::default()
            },
            ticks: 0,
            status_dirty: true,
            events: Vec::with_capacity(32),
            started: false,
            heartbeat_due_s: f64::NEG_INFINITY,
            stop: None,
            were_healthy: [false; 2],
            field: params.safety.map(Monitor::new),
        })
    }

    /// The settings.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Takes the events since the last call (for logging outside the cycle).
    pub fn drain_events(&mut self) -> impl Iterator<Item = Event> + '_ {
        self.events.drain(..)
    }

    /// True once both drives are in Operation Enabled.
    pub fn ready(&self) -> bool {
        self.drives.iter().all(DriveCtx::healthy)
    }

    /// The latest status.
    pub fn status(&self) -> &DriveStatus {
        &self.status
    }

    fn push_event(&mut self, e: Event) {
        // Bounded: a flood of events (a babbling bus) must not grow memory.
        if self.events.len() < 256 {
            self.events.push(e);
        }
    }

    /// Takes one frame from the bus. Returns the odometry of the last SYNC once its last
    /// TPDO arrived.
    pub fn on_frame(
        &mut self,
        now_s: f64,
        frame: &Frame,
        out: &mut Vec<Frame>,
    ) -> Option<WheelOdometry> {
        let msg = Message::parse(frame).ok();
        let mut complete = false;
        for i in 0..2 {
            let node = self.drives[i].params.node;
            match msg {
                Some(Message::Heartbeat(hb)) if hb.node == node => {
                    self.on_heartbeat(i, now_s, hb.state, out);
                }
                Some(Message::Emergency(e)) if e.node == node => {
                    let d = &mut self.drives[i];
                    d.info.emcy_count = d.info.emcy_count.wrapping_add(1);
                    d.info.last_emcy_code = e.error_code;
                    d.info.error_register = e.error_register;
                    d.emcy_fault = e.error_code != 0;
                    self.status_dirty = true;
                    self.push_event(Event::Emergency(node, e.error_code));
                }
                Some(Message::SdoResponse(r)) if r.node == node => {
                    let d = &mut self.drives[i];
                    if d.phase == Phase::Configuring {
                        match d.sdo.on_frame(frame) {
                            Err(e) => self.startup_failed(i, now_s, e),
                            Ok(_) => self.advance_startup(i, now_s, out),
                        }
                    }
                }
                _ => {
                    let d = &mut self.drives[i];
                    if let Ok(Some(src)) = d.config.pdos.decode_feedback(frame, &mut d.feedback) {
                        let k = match src {
                            agv_canopen::drive::FeedbackSource::Tpdo1 => 0,
                            agv_canopen::drive::FeedbackSource::Tpdo2 => 1,
                        };
                        d.got_tpdo[k] = true;
                        if let Some(p) = d.feedback.position {
                            d.unwrapper.update(p);
                        }
                        complete = true;
                    }
                }
            }
        }
        if complete
            && self.pending.is_some()
            && self.drives.iter().all(|d| d.got_tpdo == [true, true])
        {
            return self.finish_odometry();
        }
        None
    }

    fn on_heartbeat(&mut self, i: usize, now_s: f64, state: NmtState, out: &mut Vec<Frame>) {
        let d = &mut self.drives[i];
        let event = d.heartbeat.on_heartbeat(now_s, state);
        d.info.nmt_state = state.code();
        let node = d.params.node;
        let lost = d.phase == Phase::Lost;
        if matches!(event, HeartbeatEvent::Changed { .. }) {
            self.status_dirty = true;
        }
        let rebooted = state == NmtState::BootUp;
        if rebooted || lost {
            self.drives[i].restart(&mut self.events);
            self.advance_startup(i, now_s, out);
        } else if self.drives[i].phase == Phase::Running && state != NmtState::Operational {
            // Someone else changed its NMT state: start it again.
            out.push(NmtCommand::start(node).emit());
        }
    }

    /// Sends the next start-up SDO, or NMT start when the list is done.
    fn advance_startup(&mut self, i: usize, now_s: f64, out: &mut Vec<Frame>) {
        let d = &mut self.drives[i];
        if d.phase != Phase::Configuring {
            return;
        }
        let retries = d.sdo.retries();
        let polled = d.sdo.poll(now_s);
        let node = d.params.node;
        if d.sdo.retries() != retries
            && let Some(r) = d.sdo.in_flight()
        {
            let (index, subindex) = (r.index, r.subindex);
            self.push_event(Event::SdoRetry {
                node,
                index,
                subindex,
            });
        }
        let d = &mut self.drives[i];
        match polled {
            Ok(SequenceAction::Send(f)) => out.push(f),
            Ok(SequenceAction::Wait) => {}
            Ok(SequenceAction::Done) => {
                out.push(d.config.nmt_start().emit());
                d.phase = Phase::Running;
                d.running_since_s = Some(now_s);
                d.master.set_target(DriveTarget::Operational);
                let rpdo1 = d.config.pdos.rpdo1_communication_index();
                let mut mask = 0u8;
                let mut refused = [None; 3];
                for (k, (req, code)) in d.sdo.refused().take(3).enumerate() {
                    if let Some(o) = SupervisionObject::of(&req, rpdo1) {
                        mask |= o.bit();
                        if let Some(slot) = refused.get_mut(k) {
                            *slot = Some((o, code));
                        }
                    }
                }
                d.info.supervision_refused = mask;
                d.brake_refused_reported = false;
                self.status_dirty = true;
                for (object, code) in refused.into_iter().flatten() {
                    self.push_event(Event::SupervisionRefused { node, object, code });
                }
                self.push_event(Event::Operational(node));
            }
            Err(e) => self.startup_failed(i, now_s, e),
        }
    }

    /// A start-up transfer of drive `i` failed for good: start-up resumes at that request in
    /// 1 s. A refused ramp is its own event (once until the drive takes it): the drive is
    /// not started while it brakes at a rate nobody chose.
    fn startup_failed(&mut self, i: usize, now_s: f64, e: SdoTransferError) {
        let d = &mut self.drives[i];
        d.info.sdo_errors = d.info.sdo_errors.wrapping_add(1);
        d.phase = Phase::RetryAt(now_s + 1.0);
        let node = d.params.node;
        if let SdoTransferError::Aborted {
            index,
            subindex,
            code,
            ..
        } = e
            && let Some(object) = BrakeObject::of(index, subindex)
        {
            if !d.brake_refused_reported {
                d.brake_refused_reported = true;
                let value = match d.sdo.current().map(|r| r.kind) {
                    Some(SdoRequestKind::Download(v)) => v.to_u32(),
                    _ => 0,
                };
                self.push_event(Event::BrakeRefused {
                    node,
                    object,
                    value,
                    code,
                });
            }
            return;
        }
        self.push_event(Event::SdoFailed(node, e.to_string()));
    }

    /// Reports a bus problem from the CAN controller.
    pub fn on_bus_error(&mut self, e: &BusError) {
        self.status.error_frames = self.status.error_frames.wrapping_add(1);
        let state = if e.bus_off {
            BusState::BusOff
        } else if e.error_passive {
            BusState::ErrorPassive
        } else if e.error_warning {
            BusState::ErrorWarning
        } else if e.error_active || e.restarted {
            BusState::ErrorActive
        } else {
            BusState::from_code(self.status.bus_state).unwrap_or(BusState::Unknown)
        };
        self.status.bus_state = state.code();
        if let Some(t) = e.tx_error_counter {
            self.status.tx_error_counter = t;
        }
        if let Some(r) = e.rx_error_counter {
            self.status.rx_error_counter = r;
        }
        self.status_dirty = true;
        self.push_event(Event::Bus(e.to_string()));
    }

    /// Counts a frame the transport failed to send.
    pub fn on_send_failure(&mut self) {
        self.status.tx_failures = self.status.tx_failures.wrapping_add(1);
    }

    /// A wheel command arrived: the RPDOs go out at once (when both drives are enabled).
    ///
    /// `age_s` is how old the command's information is: now minus its `header.origin_ns`
    /// (the odometry sample at the head of the chain). The command counts as made at
    /// `now_s - age_s`, so a command that arrives late (a starved estimator or controller)
    /// is as stale as it is old and never moves the wheels past the command timeout.
    /// Ignored once a stop began.
    pub fn on_command(&mut self, now_s: f64, age_s: f64, cmd: &WheelCommand, out: &mut Vec<Frame>) {
        if self.stop.is_some() {
            return;
        }
        let age_s = if age_s.is_finite() {
            age_s.max(0.0)
        } else {
            f64::INFINITY
        };
        self.command = Some((*cmd, now_s - age_s));
        // At once only while both drives are enabled and healthy; otherwise the next cycle's
        // state machine decides what each drive is sent (a drive that stopped by itself is
        // not re-enabled by a command).
        self.send_targets(now_s, out);
    }

    /// Begins a controlled stop at `now_s`: from now on target 0 to every drive; once every
    /// wheel is at rest (or `stop_timeout_s` passed) the last word goes out and
    /// [`Core::stop_done`] turns true. Keep calling [`Core::on_tick`] every period until
    /// then; commands are ignored.
    pub fn begin_stop(&mut self, now_s: f64) {
        if self.stop.is_none() {
            self.command = None;
            self.stop = Some(Stop {
                since_s: now_s,
                begun: false,
                decided: None,
            });
        }
    }

    /// True once a controlled stop sent its last word (or there was nothing to stop).
    pub fn stop_done(&self) -> bool {
        self.stop.is_some_and(|s| s.decided.is_some())
    }

    /// Target velocity of drive `i` in drive units: zero unless it is safe to move.
    fn target_units(&self, i: usize, now_s: f64) -> i32 {
        let w = self.wheel_targets(now_s)[i];
        let d = &self.drives[i];
        d.scale.target_velocity(w * d.sign())
    }

    /// The wheel speeds to send now, rad/s (right, left; positive rolls the vehicle
    /// forward): the command's, zero unless it is safe to move, and last the protective
    /// field's decision: zero in a protective stop, scaled to the forward-speed limit in a
    /// warning (both wheels by one factor: the curvature is kept).
    fn wheel_targets(&self, now_s: f64) -> [f64; 2] {
        let Some((cmd, at)) = self.command else {
            return [0.0; 2];
        };
        let fresh = now_s - at <= self.params.command_timeout_s;
        let run = cmd.mode() == Some(CommandMode::Run);
        if !(fresh && run && self.stop.is_none() && self.drives.iter().all(DriveCtx::healthy)) {
            return [0.0; 2];
        }
        let w = cmd.wheel_speed_rad_s;
        if !(w[RIGHT].is_finite() && w[LEFT].is_finite()) {
            return [0.0; 2];
        }
        match self.field.as_ref().map(Monitor::decision) {
            None | Some(Decision::Clear) => w,
            Some(Decision::ProtectiveStop) => [0.0; 2],
            Some(Decision::Warning { limit_m_s }) => {
                let v = self.twist(w).v.abs();
                if v > limit_m_s && v > 0.0 {
                    let k = limit_m_s / v;
                    [w[RIGHT] * k, w[LEFT] * k]
                } else {
                    w
                }
            }
        }
    }

    fn twist(&self, w: [f64; 2]) -> Twist {
        self.params.wheels.twist(Wheels {
            right: w[RIGHT],
            left: w[LEFT],
        })
    }

    /// The motion the protective field is sized for: the wheel speeds sent and those the
    /// drives measure (a drive without feedback yet counts as standing).
    fn motion(&self, now_s: f64) -> Motion {
        let sent = self.wheel_targets(now_s);
        let mut measured = [0.0; 2];
        for (i, d) in self.drives.iter().enumerate() {
            if let Some(v) = d.feedback.velocity {
                let w = d.sign() * d.scale.wheel_rad_s(v);
                if w.is_finite() {
                    measured[i] = w;
                }
            }
        }
        let rest = self.params.at_rest_rad_s;
        let moving = sent.iter().chain(measured.iter()).any(|w| w.abs() > rest);
        Motion {
            commanded: self.twist(sent),
            measured: self.twist(measured),
            moving,
        }
    }

    /// A laser scan arrived at `now_s`; `age_s` is how old it is (now minus its
    /// `header.origin_ns`). The protective field judges it; when its decision changed, the
    /// RPDOs with the new targets go out at once (when both drives are enabled). Returns the
    /// field's state to publish (`None` when the field is disabled).
    pub fn on_scan(
        &mut self,
        now_s: f64,
        age_s: f64,
        scan: &LaserScan,
        out: &mut Vec<Frame>,
    ) -> Option<SafetyField> {
        let motion = self.motion(now_s);
        let field = self.field.as_mut()?;
        let before = field.state();
        let sample = *field.on_scan(now_s, age_s, scan, motion);
        if sample.state() != Some(before) {
            self.push_event(Event::Field(sample));
            self.send_targets(now_s, out);
        }
        Some(sample)
    }

    /// The RPDOs with the current targets, at once (only while both drives are enabled and
    /// healthy: otherwise the next cycle's state machine decides what each drive is sent).
    fn send_targets(&mut self, now_s: f64, out: &mut Vec<Frame>) {
        if !self.ready() {
            return;
        }
        for i in 0..2 {
            // The word of the last cycle (already guarded), with the new target.
            let Some(cw) = self.drives[i].last_sent_cw else {
                continue;
            };
            let v = self.target_units(i, now_s);
            if let Ok(f) = self.drives[i].config.pdos.command_frame(cw, v) {
                out.push(f);
            }
        }
    }

    /// The protective field's state (`None` when disabled).
    pub fn field(&self) -> Option<&SafetyField> {
        self.field.as_ref().map(Monitor::sample)
    }

    /// `cw` unless it would switch off the power stage of drive `i` while its wheel turns
    /// (or its speed is unknown) in Operation Enabled or Quick Stop Active, or in a state not
    /// known yet (no TPDO since its start-up: a drive that kept turning while can-driver
    /// restarted, with no watch of the master of its own): then quick stop, which brakes a
    /// drive in Operation Enabled and leaves the other states without torque.
    fn guard(&mut self, i: usize, cw: u16) -> u16 {
        let at_rest = self.params.at_rest_rad_s;
        let d = &mut self.drives[i];
        let state = d.observed_state();
        let speed = d.wheel_speed();
        let turning = speed.is_none_or(|w| w > at_rest);
        let powered = matches!(
            state,
            Cia402State::OperationEnabled | Cia402State::QuickStopActive | Cia402State::Unknown
        );
        let allowed = match state {
            Cia402State::QuickStopActive => (cw & 0x0086) == controlword::QUICK_STOP,
            _ => keeps_control(cw),
        };
        if !(powered && turning) || allowed {
            if !(powered && turning) {
                d.guard_reported = false;
            }
            return cw;
        }
        let node = d.params.node;
        if !d.guard_reported {
            d.guard_reported = true;
            self.push_event(Event::Guarded {
                node,
                wanted: cw,
                sent: controlword::QUICK_STOP,
                wheel_rad_s: speed.unwrap_or(f64::NAN),
            });
        }
        controlword::QUICK_STOP
    }

    /// One control period at `now_s` (`now_ns` on the stamping clock): finishes the last
    /// SYNC's odometry if incomplete, the master's heartbeat when due, runs the start-up and
    /// the state machines, sends both RPDOs and then SYNC.
    pub fn on_tick(&mut self, now_s: f64, now_ns: u64, out: &mut Vec<Frame>) -> TickOutput {
        let mut output = TickOutput::default();
        if !self.started {
            self.started = true;
            // Whatever state the drives are in, bring them to pre-operational and configure.
            for i in 0..2 {
                let node = self.drives[i].params.node;
                out.push(
                    NmtCommand::new(
                        agv_canopen::NmtCommandSpecifier::EnterPreOperational,
                        agv_canopen::nmt::NmtTarget::Node(node),
                    )
                    .emit(),
                );
                self.push_event(Event::Configuring(node));
            }
        }
        if self.pending.is_some() {
            output.odometry = self.finish_odometry();
        }
        // The master's heartbeat: the drives' consumer heartbeat (0x1016) watches it.
        if now_s >= self.heartbeat_due_s {
            out.push(
                Heartbeat {
                    node: self.params.master_node,
                    state: NmtState::Operational,
                }
                .emit(),
            );
            let next = self.heartbeat_due_s + self.params.master_heartbeat_period_s;
            self.heartbeat_due_s = if next > now_s {
                next
            } else {
                now_s + self.params.master_heartbeat_period_s
            };
        }
        let quick_stop = self
            .command
            .is_some_and(|(c, _)| c.mode() == Some(CommandMode::QuickStop));
        // 0. The protective field: no scan for too long while moving is a stop, judged
        //    before any RPDO of this cycle.
        let motion = self.motion(now_s);
        if let Some(field) = self.field.as_mut() {
            let before = field.state();
            if let Some(sample) = field.on_tick(now_s, motion).copied() {
                output.field = Some(sample);
                if sample.state() != Some(before) {
                    self.push_event(Event::Field(sample));
                }
            }
        }
        // 1. Liveness and start-up of both drives, before any RPDO of this cycle.
        let mut lost_now = [None; 2];
        for (i, lost) in lost_now.iter_mut().enumerate() {
            // A configured drive never heard is as silent as one that stopped.
            let live = match self.drives[i].heartbeat.check(now_s) {
                Liveness::NeverHeard
                    if self.drives[i]
                        .running_since_s
                        .is_some_and(|t| now_s - t > self.drives[i].heartbeat.deadline_s()) =>
                {
                    Liveness::Silent { since_s: f64::NAN }
                }
                l => l,
            };
            {
                let d = &mut self.drives[i];
                d.info.heartbeat_age_s = d.heartbeat.last_heartbeat_s().map_or(-1.0, |t| now_s - t);
            }
            if let Liveness::Silent { .. } = live
                && self.drives[i].phase != Phase::Lost
            {
                let d = &mut self.drives[i];
                let was_running = d.phase == Phase::Running;
                d.phase = Phase::Lost;
                d.loss = Some(Loss {
                    cycles: 0,
                    nmt_stop_s: None,
                });
                d.info.nmt_state = agv_ipc_types::NMT_NO_HEARTBEAT;
                self.status_dirty = true;
                let silent_s = d
                    .heartbeat
                    .last_heartbeat_s()
                    .map_or(f64::NAN, |t| now_s - t);
                // A drive lost during its start-up was never given a target: nothing to stop.
                if was_running {
                    *lost = Some(silent_s);
                } else {
                    d.loss = None;
                    let node = d.params.node;
                    self.push_event(Event::Lost {
                        node,
                        silent_s,
                        zeroed: Nodes::default(),
                        controlword: 0,
                    });
                }
            }
            match self.drives[i].phase {
                Phase::RetryAt(t) if now_s >= t => {
                    self.drives[i].phase = Phase::Configuring;
                    self.drives[i].sdo.resume();
                    self.advance_startup(i, now_s, out);
                }
                Phase::Configuring => self.advance_startup(i, now_s, out),
                _ => {}
            }
        }
        // 2. The state machines: each running drive's next controlword, from its statusword.
        let mut words = [None; 2];
        let mut causes = [None; 2];
        for (i, word) in words.iter_mut().enumerate() {
            if self.drives[i].phase != Phase::Running {
                continue;
            }
            let stopping = self.stop.is_some();
            let d = &mut self.drives[i];
            let target = if quick_stop {
                DriveTarget::QuickStop
            } else if stopping && d.observed_state() != Cia402State::OperationEnabled {
                // A stop never climbs the state machine: no drive is enabled while stopping.
                DriveTarget::Stopped
            } else {
                DriveTarget::Operational
            };
            d.master.set_target(target);
            let sw = d.feedback.statusword.unwrap_or(0);
            let cw = d.master.next_controlword(now_s, sw);
            let state = d.master.state();
            let node = d.params.node;
            let was = d.info.cia402_state;
            d.info.cia402_state = state.code();
            d.info.statusword = sw;
            if was != d.info.cia402_state {
                self.status_dirty = true;
            }
            if d.was_enabled
                && state != Cia402State::OperationEnabled
                && target == DriveTarget::Operational
            {
                causes[i] = Some(StopCause::LeftOperationEnabled {
                    state,
                    statusword: sw,
                });
            } else if d.emcy_fault && self.were_healthy[i] {
                causes[i] = Some(StopCause::Emergency(d.info.last_emcy_code));
            }
            d.was_enabled = state == Cia402State::OperationEnabled;
            let enabled_now = state == Cia402State::OperationEnabled && !d.enabled_reported;
            if enabled_now {
                d.enabled_reported = true;
            }
            // Formatted only when newly stuck: a drive stuck for a while costs no allocation
            // per cycle.
            let stuck = d.master.stuck();
            let stuck_new = stuck.is_some() && !d.stuck_reported;
            d.stuck_reported = stuck.is_some();
            *word = Some(cw);
            if enabled_now {
                self.push_event(Event::Enabled(node));
            }
            if stuck_new && let Some(s) = stuck {
                self.push_event(Event::Stuck(node, s.to_string()));
            }
        }
        if let Some(stop) = self.stop.as_mut()
            && !stop.begun
        {
            stop.begun = true;
            let mut zeroed = Nodes::default();
            for (k, d) in self.drives.iter().enumerate() {
                if d.phase == Phase::Running
                    && let Some(slot) = zeroed.0.get_mut(k)
                {
                    *slot = d.params.node.get();
                }
            }
            self.push_event(Event::StopBegun { zeroed });
        }
        // 3. A controlled stop's decision: every wheel at rest, or the bound passed.
        if let Some(stop) = self.stop
            && stop.decided.is_none()
        {
            let mut max_speed = 0.0f64;
            let mut all_rest = true;
            let mut any = false;
            for d in &self.drives {
                if d.phase != Phase::Running {
                    continue;
                }
                any = true;
                match d.wheel_speed() {
                    Some(w) if d.got_tpdo[1] => {
                        max_speed = max_speed.max(w);
                        all_rest &= w <= self.params.at_rest_rad_s;
                    }
                    _ => {
                        all_rest = false;
                        max_speed = f64::NAN;
                    }
                }
            }
            let after_s = now_s - stop.since_s;
            let decided = if !any || all_rest {
                Some((true, controlword::SHUTDOWN))
            } else if after_s >= self.params.stop_timeout_s {
                Some((false, controlword::QUICK_STOP))
            } else {
                None
            };
            if let Some((at_rest, cw)) = decided {
                let mut nodes = Nodes::default();
                for (k, d) in self.drives.iter().enumerate() {
                    if d.phase == Phase::Running
                        && let Some(slot) = nodes.0.get_mut(k)
                    {
                        *slot = d.params.node.get();
                    }
                }
                self.stop = Some(Stop {
                    decided: Some(cw),
                    ..stop
                });
                self.push_event(Event::Stopped {
                    at_rest,
                    after_s,
                    max_wheel_rad_s: max_speed,
                    controlword: cw,
                    nodes,
                });
            }
        }
        // 4. The RPDOs: running drives with their (guarded) word and target, lost drives
        //    their loss reaction.
        let mut zeroed = Nodes::default();
        let mut lost_words = [0u16; 2];
        for i in 0..2 {
            let node = self.drives[i].params.node;
            match self.drives[i].phase {
                Phase::Running => {
                    let Some(mut cw) = words[i] else { continue };
                    if let Some(Stop {
                        decided: Some(last),
                        ..
                    }) = self.stop
                    {
                        cw = last;
                    } else if self.stop.is_some()
                        && self.drives[i].observed_state() == Cia402State::OperationEnabled
                    {
                        cw = controlword::ENABLE_OPERATION;
                    }
                    let cw = self.guard(i, cw);
                    let v = if self.drives[i].master.state() == Cia402State::OperationEnabled {
                        self.target_units(i, now_s)
                    } else {
                        0
                    };
                    let d = &mut self.drives[i];
                    if let Ok(f) = d.config.pdos.command_frame(cw, v) {
                        out.push(f);
                        d.last_sent_cw = Some(cw);
                        if v == 0
                            && let Some(slot) = zeroed.0.get_mut(i)
                        {
                            *slot = node.get();
                        }
                    }
                }
                Phase::Lost => {
                    let reaction = self.params.loss_reaction;
                    let period = self.params.heartbeat_period_s;
                    let d = &mut self.drives[i];
                    let Some(loss) = d.loss.as_mut() else {
                        continue;
                    };
                    // First target 0 with the word it was running under (a ramped stop);
                    // from the next cycle on the reaction.
                    let first = loss.cycles == 0;
                    let cw = match (first, reaction) {
                        (true, _) => match d.last_sent_cw {
                            Some(w) if keeps_control(w) => w,
                            _ => controlword::QUICK_STOP,
                        },
                        (false, LossReaction::QuickStop) => controlword::QUICK_STOP,
                        (false, LossReaction::NmtStop) => {
                            d.last_sent_cw.unwrap_or(controlword::QUICK_STOP)
                        }
                    };
                    let mut announce = false;
                    if !first && reaction == LossReaction::NmtStop {
                        let due = loss.nmt_stop_s.is_none_or(|t| now_s - t >= period);
                        if due {
                            announce = loss.nmt_stop_s.is_none();
                            loss.nmt_stop_s = Some(now_s);
                            out.push(
                                NmtCommand::new(
                                    agv_canopen::NmtCommandSpecifier::Stop,
                                    agv_canopen::nmt::NmtTarget::Node(node),
                                )
                                .emit(),
                            );
                        }
                    } else if loss.cycles == 1 {
                        announce = true;
                    }
                    loss.cycles = loss.cycles.saturating_add(1);
                    if let Ok(f) = d.config.pdos.command_frame(cw, 0) {
                        out.push(f);
                        lost_words[i] = cw;
                        if let Some(slot) = zeroed.0.get_mut(i) {
                            *slot = node.get();
                        }
                    }
                    if announce {
                        self.push_event(Event::LossReaction { node, reaction });
                    }
                }
                _ => {}
            }
        }

        for i in 0..2 {
            let node = self.drives[i].params.node;
            if let Some(silent_s) = lost_now[i] {
                self.push_event(Event::Lost {
                    node,
                    silent_s,
                    zeroed,
                    controlword: lost_words[i],
                });
            }
            if let Some(cause) = causes[i] {
                self.push_event(Event::Stopping {
                    node,
                    cause,
                    zeroed,
                });
            }
            let d = &mut self.drives[i];
            d.info.fault = u8::from(
                d.phase == Phase::Lost
                    || d.emcy_fault
                    || matches!(
                        d.master.state(),
                        Cia402State::Fault | Cia402State::FaultReactionActive
                    ),
            );
            d.got_tpdo = [false; 2];
        }
        self.were_healthy = [self.drives[0].healthy(), self.drives[1].healthy()];
        // SYNC last: the drives apply the RPDOs, then answer with their TPDOs.
        let sync = self.sync.next_sync();
        out.push(sync.emit());
        self.sync_count = self.sync_count.wrapping_add(1);
        self.pending = Some(Pending {
            counter: self.sync_count,
            origin_ns: now_ns,
        });
        self.ticks += 1;
        if self.status_dirty || self.ticks.is_multiple_of(10) {
            self.status_dirty = false;
            self.status.drives = [self.drives[RIGHT].info, self.drives[LEFT].info];
            output.status = Some(self.status);
        }
        output
    }

    /// Sets the origin of the pending odometry (the SYNC of the last tick) to `sent_ns`: the
    /// moment the SYNC frame was handed to the transport, so the chain's latency and the SYNC
    /// jitter are measured from the bus, not from the timer's wake.
    pub fn sync_sent(&mut self, sent_ns: u64) {
        if let Some(p) = self.pending.as_mut() {
            p.origin_ns = sent_ns;
        }
    }

    fn finish_odometry(&mut self) -> Option<WheelOdometry> {
        let p = self.pending.take()?;
        let mut odom = WheelOdometry {
            sync_counter: p.counter,
            ..WheelOdometry::default()
        };
        odom.header.origin_ns = p.origin_ns;
        for (i, d) in self.drives.iter_mut().enumerate() {
            let complete = d.got_tpdo == [true, true];
            if !complete {
                d.info.missed_tpdo = d.info.missed_tpdo.wrapping_add(1);
            }
            let count = d.unwrapper.count().unwrap_or(0);
            let sign = d.sign();
            odom.wheels[i] = WheelState {
                position_rad: sign * d.scale.wheel_rad(count),
                velocity_rad_s: sign * d.feedback.velocity.map_or(0.0, |v| d.scale.wheel_rad_s(v)),
                statusword: d.feedback.statusword.unwrap_or(0),
                state: d.master.state().code(),
                fault: u8::from(!complete || d.info.fault != 0 || d.phase != Phase::Running),
                _reserved: [0; 4],
            };
        }
        Some(odom)
    }
}
