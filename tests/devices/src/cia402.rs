//! A CiA 402 wheel drive as the CAN bus sees it: NMT, heartbeat producer and consumer, SDO
//! server, PDOs, EMCY and the power state machine driven by the controlword.
//!
//! - Power-on sends the boot-up message and enters pre-operational; NMT start, stop,
//!   pre-operational, reset node (a reboot: boot-up again, dictionary back to defaults) and
//!   reset communication work as in CiA 301. In Stopped the drive answers no SDO, sends no
//!   PDO and no EMCY; it keeps its heartbeat and obeys NMT.
//! - The heartbeat is produced every 0x1017 ms (0: none).
//! - The SDO server holds the objects this stack configures (0x1000, 0x1001, 0x1016, 0x1017,
//!   0x1018 identity, the PDO communication and mapping records of RPDO1 and TPDO1/2,
//!   0x6007, 0x6040, 0x6041, 0x605A, 0x6060, 0x6061, 0x6064, 0x606C, 0x6083, 0x6084, 0x6085,
//!   0x60FF) with
//!   their types and access. A missing object or subindex, a write to a read-only object, a
//!   length that does not match the type or a value out of range is answered with the abort
//!   code a real device sends. Only expedited transfers are served: every other command
//!   specifier (segmented and block transfers, their segments) and an invalid one is answered
//!   with abort 0x05040001. PDO mapping writes reconfigure the PDOs, as on a real drive:
//!   disable (COB-ID bit 31), clear the count, write entries, set the count, enable.
//! - PDOs travel only in operational. The RPDO carries the controlword and target velocity
//!   and is applied when it arrives; one shorter than its mapping is dropped with EMCY 0x8210,
//!   one longer is applied and reported with EMCY 0x8220. TPDO transmission types: 0 (on a
//!   SYNC after a change), 1 to 240 (every n-th SYNC, counted from NMT start or the PDO's
//!   reconfiguration), 254 / 255 (on a change of the mapped data, at most once per inhibit
//!   time 0x18xx:3 in 100 us, and at the latest after the event timer 0x18xx:5 in ms).
//! - The controlword drives the CiA 402 state machine (transitions 2 to 16, fault reset on
//!   the rising edge of bit 7, halt bit 8); a drive in fault reports it in its statusword and
//!   with an EMCY; clearing it sends the EMCY error reset.
//! - Profile velocity: in Operation Enabled the velocity demand handed to the motor ramps
//!   toward the target velocity 0x60FF (0 when halted, timed out or not operational) at the
//!   profile acceleration 0x6083 while its magnitude grows and at the profile deceleration
//!   0x6084 while it shrinks (through zero: down at 0x6084, up again at 0x6083), in velocity
//!   units per second, from the wheel's velocity when the drive was enabled. In Quick Stop
//!   Active the demand ramps from the wheel's velocity to zero as the quick stop option code
//!   0x605A says: 1 and 5 at 0x6084, 2 and 6 at 0x6085; 1 and 2 then go to Switch On
//!   Disabled, 5 and 6 stay; 0 switches the power stage off (the motor coasts); 3, 4, 7, 8
//!   (current and voltage limit) are refused. Statusword bit 10 reports the end of the ramp.
//! - Loss of the master: the consumer heartbeat 0x1016 (sub n = node id in bits 16..23,
//!   time in ms in bits 0..15; 0 disables the entry) starts watching a node at its first
//!   heartbeat after the entry was written, and the RPDO event timer 0x1400:5 (ms, deadline
//!   monitoring) starts at the first RPDO after it was written or after NMT start. A node
//!   silent past its time sends EMCY 0x8130 (heartbeat) or 0x8250 (RPDO timeout) and applies
//!   the abort connection option 0x6007 while the drive is in Operation Enabled (1 and 2 in
//!   Quick Stop Active too): 0 no action, 1 fault, 2 disable voltage, 3 quick stop. The next
//!   heartbeat or RPDO ends the communication error (EMCY 0x0000 unless the drive is in
//!   Fault, whose reset sends it); the master's usual recovery (fault reset, controlword
//!   sequence) brings the drive back to Operation Enabled. Nobody configured 0x1016 or
//!   0x1400:5: no monitoring.
//! - A drive whose RPDO and SYNC both stop for `command_timeout_s` while enabled stops its
//!   motor on its own ([`Drive::motor`] then commands zero).
//!
//! The simulator connects [`Drive::motor`] to its motor model and feeds the encoder and
//! velocity back with [`Drive::set_feedback`].

use std::collections::BTreeMap;

use agv_canopen::pdo::{PDO_DISABLED, PdoDirection, PdoEntry, PdoMapping, PdoUnpackError};
use agv_canopen::sdo::{SdoDirection, SdoError, SdoResponseKind};
use agv_canopen::{
    AbortCode, DrivePdos, Emergency, Frame, Heartbeat, Message, MessageError, NmtCommandSpecifier,
    NmtState, NodeId, SdoData, SdoRequest, SdoRequestKind, SdoResponse,
};

/// The power states of CiA 402.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PowerState {
    /// Not ready to switch on (initialising after power-on).
    NotReady,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    Ready,
    /// Switched on.
    SwitchedOn,
    /// Operation enabled: the motor follows the target velocity.
    OperationEnabled,
    /// Quick stop active: the motor brakes.
    QuickStopActive,
    /// Fault reaction active.
    FaultReactionActive,
    /// Fault.
    Fault,
}

impl PowerState {
    /// The statusword bits of the state (without the remote and target bits).
    pub fn statusword(self) -> u16 {
        match self {
            PowerState::NotReady => 0x0000,
            PowerState::SwitchOnDisabled => 0x0040,
            PowerState::Ready => 0x0021,
            PowerState::SwitchedOn => 0x0023,
            PowerState::OperationEnabled => 0x0027,
            PowerState::QuickStopActive => 0x0007,
            PowerState::FaultReactionActive => 0x000F,
            PowerState::Fault => 0x0008,
        }
    }
}

/// What the drive asks of its motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotorCommand {
    /// The power stage is on (operation enabled or braking in quick stop).
    pub enabled: bool,
    /// Target velocity in the drive's velocity units (0x60FF); 0 when halted, stopping,
    /// timed out or not enabled; in quick stop the demand of the quick stop ramp.
    pub target_velocity: i32,
    /// Brake as fast as the drive can (quick stop).
    pub quick_stop: bool,
}

/// The identity object 0x1018 of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// 0x1018:1 vendor id.
    pub vendor_id: u32,
    /// 0x1018:2 product code.
    pub product_code: u32,
    /// 0x1018:3 revision number (major in the high 16 bits, minor in the low).
    pub revision: u32,
    /// 0x1018:4 serial number; `None`: `0x00E1_0000` plus the node id, so the drives of one
    /// bus differ.
    pub serial_number: Option<u32>,
}

impl Default for Identity {
    /// An emulated drive's identity. The vendor id is not one the CiA assigned to anybody's
    /// hardware: it names this emulation.
    fn default() -> Self {
        Self {
            vendor_id: 0x00AB_0402,
            product_code: 0x0402_0001,
            revision: 0x0001_0000,
            serial_number: None,
        }
    }
}

/// Settings of one emulated drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveDeviceConfig {
    /// Without RPDO and SYNC for this long while enabled, the drive stops its motor, s.
    pub command_timeout_s: f64,
    /// Time from power-on to the boot-up message, s.
    pub boot_time_s: f64,
    /// What 0x1018 reports.
    pub identity: Identity,
}

impl Default for DriveDeviceConfig {
    fn default() -> Self {
        Self {
            command_timeout_s: 0.1,
            boot_time_s: 0.05,
            identity: Identity::default(),
        }
    }
}

/// EMCY error codes the drive sends (CiA 301 / CiA 402).
pub mod emcy_code {
    /// 0x8130: life guard error or heartbeat error (a consumer heartbeat timed out).
    pub const HEARTBEAT: u16 = 0x8130;
    /// 0x8210: PDO not processed due to length error (shorter than its mapping).
    pub const PDO_LENGTH: u16 = 0x8210;
    /// 0x8220: PDO length exceeded (longer than its mapping; applied all the same).
    pub const PDO_LENGTH_EXCEEDED: u16 = 0x8220;
    /// 0x8250: RPDO timeout (the RPDO event timer 0x1400:5 elapsed).
    pub const RPDO_TIMEOUT: u16 = 0x8250;
}

/// The default quick stop deceleration 0x6085, velocity units per second: about 30 rad/s^2
/// at the wheel with the vehicle's encoders and gears (faster than the simulator's motor
/// limit, so the simulator brakes as before).
pub const DEFAULT_QUICK_STOP_DECELERATION: u32 = 400_000;

/// The default profile acceleration 0x6083 and deceleration 0x6084, velocity units per
/// second (the same ~30 rad/s^2: a drive nobody configured ramps faster than the simulator's
/// motor, as a real drive keeps whatever its EEPROM says).
pub const DEFAULT_PROFILE_RAMP: u32 = 400_000;

/// Number of entries of the consumer heartbeat time 0x1016.
pub const CONSUMER_ENTRIES: usize = 4;

const OBJ_DEVICE_TYPE: u16 = 0x1000;
const OBJ_ERROR_REGISTER: u16 = 0x1001;
const OBJ_CONSUMER_HEARTBEAT: u16 = 0x1016;
const OBJ_HEARTBEAT: u16 = 0x1017;
const OBJ_IDENTITY: u16 = 0x1018;
const OBJ_ABORT_CONNECTION: u16 = 0x6007;
const OBJ_CONTROLWORD: u16 = 0x6040;
const OBJ_STATUSWORD: u16 = 0x6041;
const OBJ_QUICK_STOP_OPTION: u16 = 0x605A;
const OBJ_MODE: u16 = 0x6060;
const OBJ_MODE_DISPLAY: u16 = 0x6061;
const OBJ_POSITION: u16 = 0x6064;
const OBJ_VELOCITY: u16 = 0x606C;
const OBJ_PROFILE_ACCELERATION: u16 = 0x6083;
const OBJ_PROFILE_DECELERATION: u16 = 0x6084;
const OBJ_QUICK_STOP_DECELERATION: u16 = 0x6085;
const OBJ_TARGET_VELOCITY: u16 = 0x60FF;

/// Sub-indices of a PDO communication record.
const COMM_COB_ID: u8 = 1;
const COMM_TYPE: u8 = 2;
const COMM_INHIBIT: u8 = 3;
const COMM_EVENT_TIMER: u8 = 5;

/// Error register 0x1001 bits.
const ERR_GENERIC: u8 = 0x01;
const ERR_COMMUNICATION: u8 = 0x10;

/// Communication errors (bits of `Drive::comm_error`).
const COMM_ERR_HEARTBEAT: u8 = 0x01;
const COMM_ERR_RPDO: u8 = 0x02;

/// One object of the dictionary: value, size in bytes, writable.
#[derive(Debug, Clone, Copy)]
struct Object {
    value: u32,
    size: u8,
    writable: bool,
}

/// The communication and mapping records of one PDO, as written by SDO.
#[derive(Debug, Clone, Copy)]
struct PdoRecord {
    direction: PdoDirection,
    number: u16,
    comm_index: u16,
    map_index: u16,
}

const RECORDS: [PdoRecord; 3] = [
    PdoRecord {
        direction: PdoDirection::Receive,
        number: 1,
        comm_index: 0x1400,
        map_index: 0x1600,
    },
    PdoRecord {
        direction: PdoDirection::Transmit,
        number: 1,
        comm_index: 0x1800,
        map_index: 0x1A00,
    },
    PdoRecord {
        direction: PdoDirection::Transmit,
        number: 2,
        comm_index: 0x1801,
        map_index: 0x1A01,
    },
];

/// The run-time state of one TPDO: SYNCs counted, last transmission.
#[derive(Debug, Clone, Copy)]
struct TpdoRun {
    syncs: u16,
    last_sent_s: f64,
    last_frame: Option<Frame>,
}

impl Default for TpdoRun {
    fn default() -> Self {
        Self {
            syncs: 0,
            last_sent_s: f64::NEG_INFINITY,
            last_frame: None,
        }
    }
}

/// The quick stop ramp: started at `t0_s` from velocity `v0`.
#[derive(Debug, Clone, Copy)]
struct Ramp {
    t0_s: f64,
    v0: i32,
}

/// The profile generator's demand `v` (velocity units) at `t_s`, the last poll.
#[derive(Debug, Clone, Copy)]
struct Profile {
    t_s: f64,
    v: f64,
}

/// From demand `v` toward `target` over `dt` s: magnitude up at `acc`, down at `dec`
/// (through zero when the sign changes), never past the target.
fn ramp_toward(v: f64, target: f64, acc: f64, dec: f64, dt: f64) -> f64 {
    if !(v.is_finite() && target.is_finite() && dt > 0.0) {
        return if target.is_finite() { v } else { 0.0 };
    }
    let (mut v, mut dt) = (v, dt);
    let same_side = v == 0.0 || ((v > 0.0) == (target > 0.0) && target != 0.0);
    if !same_side || target.abs() < v.abs() {
        // Slowing down: to the target on this side of zero, else to zero first.
        let to = if same_side { target } else { 0.0 };
        let need = (v - to).abs() / dec;
        if dt < need {
            return v - (dec * dt).copysign(v - to);
        }
        dt -= need;
        v = to;
    }
    let step = acc * dt;
    if (target - v).abs() <= step {
        target
    } else {
        v + step.copysign(target - v)
    }
}

/// One emulated drive.
#[derive(Debug, Clone)]
pub struct Drive {
    node: NodeId,
    config: DriveDeviceConfig,
    powered_at_s: Option<f64>,
    booted: bool,
    nmt: NmtState,
    power: PowerState,
    objects: BTreeMap<(u16, u8), Object>,
    /// The active PDOs (rebuilt from the dictionary whenever a record is enabled).
    rpdo: Option<PdoMapping>,
    tpdos: [Option<PdoMapping>; 2],
    tpdo_runs: [TpdoRun; 2],
    last_controlword: u16,
    fault_present: bool,
    /// EMCY code and error register of a fault the next poll enters.
    pending_fault: Option<(u16, u8)>,
    /// The fault was reset: the EMCY "error reset" (code 0) is due.
    reset_emcy_due: bool,
    next_heartbeat_s: f64,
    last_command_s: f64,
    /// The last heartbeat of each consumer entry's node since the entry was written (`None`:
    /// not watching, until the next heartbeat).
    consumer_seen_s: [Option<f64>; CONSUMER_ENTRIES],
    /// The last RPDO since the deadline monitoring was (re)armed.
    rpdo_seen_s: Option<f64>,
    /// Active communication errors (COMM_ERR_*).
    comm_error: u8,
    ramp: Option<Ramp>,
    profile: Profile,
    position: i32,
    velocity: i32,
    silent: bool,
}

impl Drive {
    /// A drive with node id `node`, unpowered.
    pub fn new(node: NodeId, config: DriveDeviceConfig) -> Self {
        let mut d = Self {
            node,
            config,
            powered_at_s: None,
            booted: false,
            nmt: NmtState::BootUp,
            power: PowerState::NotReady,
            objects: BTreeMap::new(),
            rpdo: None,
            tpdos: [None, None],
            tpdo_runs: [TpdoRun::default(); 2],
            last_controlword: 0,
            fault_present: false,
            pending_fault: None,
            reset_emcy_due: false,
            next_heartbeat_s: f64::INFINITY,
            last_command_s: f64::NEG_INFINITY,
            consumer_seen_s: [None; CONSUMER_ENTRIES],
            rpdo_seen_s: None,
            comm_error: 0,
            ramp: None,
            profile: Profile { t_s: 0.0, v: 0.0 },
            position: 0,
            velocity: 0,
            silent: false,
        };
        d.reset_dictionary();
        d
    }

    /// The node id.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Its NMT state.
    pub fn nmt_state(&self) -> NmtState {
        self.nmt
    }

    /// Its CiA 402 power state.
    pub fn power_state(&self) -> PowerState {
        self.power
    }

    /// The error register 0x1001 it reports: bit 0 in Fault or with a communication error,
    /// bit 4 with a communication error (a consumer heartbeat or the RPDO timed out).
    pub fn error_register(&self) -> u8 {
        let mut r = 0;
        if matches!(
            self.power,
            PowerState::Fault | PowerState::FaultReactionActive
        ) {
            r |= ERR_GENERIC;
        }
        if self.comm_error != 0 {
            r |= ERR_GENERIC | ERR_COMMUNICATION;
        }
        r
    }

    /// The statusword it reports.
    pub fn statusword(&self) -> u16 {
        let mut sw = self.power.statusword() | 0x0200; // bit 9: remote
        if self.power == PowerState::OperationEnabled && self.last_controlword & 0x0100 != 0 {
            sw |= 0x0400; // target reached (halted)
        }
        if self.power == PowerState::QuickStopActive && self.velocity == 0 {
            sw |= 0x0400; // target reached (at rest after the quick stop)
        }
        sw
    }

    fn reset_dictionary(&mut self) {
        let mut o = BTreeMap::new();
        let mut put = |index, sub, value, size, writable| {
            o.insert(
                (index, sub),
                Object {
                    value,
                    size,
                    writable,
                },
            );
        };
        put(OBJ_DEVICE_TYPE, 0, 0x0002_0192, 4, false); // CiA 402 drive
        put(OBJ_ERROR_REGISTER, 0, 0, 1, false);
        put(OBJ_CONSUMER_HEARTBEAT, 0, CONSUMER_ENTRIES as u32, 1, false);
        for sub in 1..=CONSUMER_ENTRIES as u8 {
            put(OBJ_CONSUMER_HEARTBEAT, sub, 0, 4, true);
        }
        put(OBJ_HEARTBEAT, 0, 0, 2, true);
        let id = self.config.identity;
        put(OBJ_IDENTITY, 0, 4, 1, false);
        put(OBJ_IDENTITY, 1, id.vendor_id, 4, false);
        put(OBJ_IDENTITY, 2, id.product_code, 4, false);
        put(OBJ_IDENTITY, 3, id.revision, 4, false);
        let serial = id
            .serial_number
            .unwrap_or(0x00E1_0000 + u32::from(self.node.get()));
        put(OBJ_IDENTITY, 4, serial, 4, false);
        // Default PDOs (the predefined connection set), mapped like DrivePdos::default_for.
        let defaults = DrivePdos::default_for(self.node);
        let pdos = [defaults.rpdo1, defaults.tpdo1, defaults.tpdo2];
        for (rec, pdo) in RECORDS.iter().zip(pdos) {
            put(rec.comm_index, 0, 5, 1, false);
            put(
                rec.comm_index,
                COMM_COB_ID,
                u32::from(pdo.cob_id()),
                4,
                true,
            );
            put(
                rec.comm_index,
                COMM_TYPE,
                u32::from(pdo.transmission_type()),
                1,
                true,
            );
            put(rec.comm_index, COMM_INHIBIT, 0, 2, true);
            put(rec.comm_index, COMM_EVENT_TIMER, 0, 2, true);
            put(rec.map_index, 0, pdo.entries().len() as u32, 1, true);
            for sub in 1..=8u8 {
                let v = pdo
                    .entries()
                    .get(usize::from(sub) - 1)
                    .map_or(0, PdoEntry::mapping_value);
                put(rec.map_index, sub, v, 4, true);
            }
        }
        put(OBJ_ABORT_CONNECTION, 0, 1, 2, true); // 1: fault (the CiA 402 default)
        put(OBJ_CONTROLWORD, 0, 0, 2, true);
        put(OBJ_STATUSWORD, 0, 0, 2, false);
        put(OBJ_QUICK_STOP_OPTION, 0, 6, 2, true); // 6: brake on the quick stop ramp, stay
        put(OBJ_PROFILE_ACCELERATION, 0, DEFAULT_PROFILE_RAMP, 4, true);
        put(OBJ_PROFILE_DECELERATION, 0, DEFAULT_PROFILE_RAMP, 4, true);
        put(OBJ_MODE, 0, 0, 1, true);
        put(OBJ_MODE_DISPLAY, 0, 0, 1, false);
        put(OBJ_POSITION, 0, 0, 4, false);
        put(OBJ_VELOCITY, 0, 0, 4, false);
        put(
            OBJ_QUICK_STOP_DECELERATION,
            0,
            DEFAULT_QUICK_STOP_DECELERATION,
            4,
            true,
        );
        put(OBJ_TARGET_VELOCITY, 0, 0, 4, true);
        self.objects = o;
        self.reset_monitoring();
        self.rebuild_pdos();
    }

    /// Forgets what the consumer heartbeat and the RPDO deadline saw (their configuration
    /// was reset).
    fn reset_monitoring(&mut self) {
        self.consumer_seen_s = [None; CONSUMER_ENTRIES];
        self.rpdo_seen_s = None;
        self.comm_error = 0;
    }

    fn value(&self, index: u16, sub: u8) -> u32 {
        self.objects.get(&(index, sub)).map_or(0, |o| o.value)
    }

    fn rebuild_pdo(&self, rec: &PdoRecord) -> Option<PdoMapping> {
        let cob = self.value(rec.comm_index, COMM_COB_ID);
        if cob & PDO_DISABLED != 0 {
            return None;
        }
        let count = self.value(rec.map_index, 0).min(8) as u8;
        let entries: Vec<PdoEntry> = (1..=count)
            .map(|s| PdoEntry::from_mapping_value(self.value(rec.map_index, s)))
            .collect();
        let tt = self.value(rec.comm_index, COMM_TYPE) as u8;
        PdoMapping::new(
            rec.direction,
            rec.number,
            (cob & 0x7FF) as u16,
            tt,
            &entries,
        )
        .ok()
    }

    fn rebuild_pdos(&mut self) {
        self.rpdo = self.rebuild_pdo(&RECORDS[0]);
        let tpdos = [self.rebuild_pdo(&RECORDS[1]), self.rebuild_pdo(&RECORDS[2])];
        for (i, t) in tpdos.iter().enumerate() {
            if self.tpdos.get(i) != Some(t) {
                self.tpdo_runs[i] = TpdoRun::default();
            }
        }
        self.tpdos = tpdos;
    }

    /// Switches the drive on at `now_s` (it boots and sends its boot-up message after
    /// `boot_time_s`, from [`Drive::poll`]).
    pub fn power_on(&mut self, now_s: f64) {
        self.powered_at_s = Some(now_s);
        self.booted = false;
        self.nmt = NmtState::BootUp;
        self.power = PowerState::NotReady;
        self.ramp = None;
        self.reset_dictionary();
    }

    /// Makes the drive go silent (it neither answers nor sends) or speak again: a drive
    /// whose cable or process died.
    pub fn set_silent(&mut self, silent: bool) {
        self.silent = silent;
    }

    /// Raises a fault with EMCY error code `code` (for example 0x2310 over-current, 0x3210
    /// over-voltage): the drive reacts, sends the EMCY and ends in Fault until the cause is
    /// cleared ([`Drive::clear_fault`]) and the master resets it.
    pub fn raise_fault(&mut self, code: u16) {
        self.fault_present = true;
        self.pending_fault = Some((code, ERR_GENERIC));
        self.power = PowerState::FaultReactionActive;
    }

    /// Removes the cause of the fault; the drive leaves Fault on the next fault reset.
    pub fn clear_fault(&mut self) {
        self.fault_present = false;
    }

    /// The encoder position (0x6064, counts; wraps as an i32 register does) and velocity
    /// (0x606C, velocity units) the motor model measured.
    pub fn set_feedback(&mut self, position: i32, velocity: i32) {
        self.position = position;
        self.velocity = velocity;
    }

    /// What the motor must do at `now_s`.
    pub fn motor(&self, now_s: f64) -> MotorCommand {
        match self.power {
            PowerState::OperationEnabled => MotorCommand {
                enabled: true,
                target_velocity: self.profile_velocity(now_s, self.target_velocity(now_s)),
                quick_stop: false,
            },
            PowerState::QuickStopActive if self.quick_stop_option() == 0 => MotorCommand {
                enabled: false,
                target_velocity: 0,
                quick_stop: true,
            },
            PowerState::QuickStopActive => MotorCommand {
                enabled: true,
                target_velocity: self.ramp_velocity(now_s),
                quick_stop: true,
            },
            PowerState::FaultReactionActive => MotorCommand {
                enabled: true,
                target_velocity: 0,
                quick_stop: true,
            },
            _ => MotorCommand {
                enabled: false,
                target_velocity: 0,
                quick_stop: false,
            },
        }
    }

    /// The velocity the drive is heading to at `now_s`, velocity units: in Operation Enabled
    /// the target velocity 0x60FF (0 when halted, timed out or not operational), which the
    /// demand of [`Drive::motor`] reaches on its 0x6083 / 0x6084 ramp; 0 in every other
    /// state (a quick stop ramps to 0).
    pub fn target_velocity(&self, now_s: f64) -> i32 {
        let fresh = now_s - self.last_command_s <= self.config.command_timeout_s;
        let halted = self.last_controlword & 0x0100 != 0;
        if self.power == PowerState::OperationEnabled
            && fresh
            && !halted
            && self.nmt == NmtState::Operational
        {
            self.value(OBJ_TARGET_VELOCITY, 0) as i32
        } else {
            0
        }
    }

    /// The profile generator's demand at `now_s` toward `target` (velocity units): from the
    /// demand of the last poll at 0x6083 / 0x6084.
    fn profile_velocity(&self, now_s: f64, target: i32) -> i32 {
        let acc = f64::from(self.value(OBJ_PROFILE_ACCELERATION, 0).max(1));
        let dec = f64::from(self.value(OBJ_PROFILE_DECELERATION, 0).max(1));
        let dt = now_s - self.profile.t_s;
        let v = ramp_toward(self.profile.v, f64::from(target), acc, dec, dt);
        v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }

    /// 0x605A as a signed value.
    fn quick_stop_option(&self) -> i16 {
        self.value(OBJ_QUICK_STOP_OPTION, 0) as u16 as i16
    }

    /// The quick stop ramp's demand at `now_s`: from the velocity at its start towards zero
    /// at 0x6084 (option code 1, 5) or 0x6085 (2, 6).
    fn ramp_velocity(&self, now_s: f64) -> i32 {
        let Some(r) = self.ramp else {
            return 0;
        };
        let object = match self.quick_stop_option() {
            1 | 5 => OBJ_PROFILE_DECELERATION,
            _ => OBJ_QUICK_STOP_DECELERATION,
        };
        let dec = f64::from(self.value(object, 0).max(1));
        let dt = (now_s - r.t0_s).max(0.0);
        let left = (f64::from(r.v0).abs() - dec * dt).max(0.0);
        if left.is_nan() {
            return 0;
        }
        (left.copysign(f64::from(r.v0))) as i32
    }

    /// Changes the power state; entering Quick Stop Active starts the ramp from the wheel's
    /// velocity.
    fn set_power(&mut self, now_s: f64, state: PowerState) {
        if state == PowerState::QuickStopActive && self.power != PowerState::QuickStopActive {
            self.ramp = Some(Ramp {
                t0_s: now_s,
                v0: self.velocity,
            });
        }
        if state != PowerState::QuickStopActive {
            self.ramp = None;
        }
        self.power = state;
    }

    /// Time-driven work: boot-up, heartbeat, fault reaction, event-driven TPDOs, the
    /// consumer heartbeat and the RPDO deadline.
    pub fn poll(&mut self, now_s: f64, out: &mut Vec<Frame>) {
        let Some(powered) = self.powered_at_s else {
            return;
        };
        if !self.booted {
            if now_s - powered < self.config.boot_time_s {
                return;
            }
            self.booted = true;
            self.nmt = NmtState::PreOperational;
            self.power = PowerState::SwitchOnDisabled;
            self.send(
                out,
                Heartbeat {
                    node: self.node,
                    state: NmtState::BootUp,
                }
                .emit(),
            );
            self.schedule_heartbeat(now_s);
        }
        if let Some((code, register)) = self.pending_fault.take() {
            self.set_power(now_s, PowerState::Fault);
            self.send_emcy(out, code, register | self.error_register());
        }
        if std::mem::take(&mut self.reset_emcy_due) {
            self.send_emcy(out, 0, self.error_register());
        }
        self.watch_master(now_s, out);
        if self.nmt == NmtState::Operational {
            self.send_event_tpdos(now_s, out);
        }
        if now_s >= self.next_heartbeat_s {
            self.send(
                out,
                Heartbeat {
                    node: self.node,
                    state: self.nmt,
                }
                .emit(),
            );
            self.schedule_heartbeat(now_s);
        }
        self.end_quick_stop();
        // The profile generator's state: its demand now in Operation Enabled, else the
        // wheel's velocity (where the ramp starts when the drive is enabled).
        let v = match self.power {
            PowerState::OperationEnabled => f64::from(self.motor(now_s).target_velocity),
            _ => f64::from(self.velocity),
        };
        self.profile = Profile { t_s: now_s, v };
    }

    /// Option codes 1 and 2: at the end of the ramp (the wheel at rest) the drive goes to
    /// Switch On Disabled.
    fn end_quick_stop(&mut self) {
        if self.power == PowerState::QuickStopActive
            && matches!(self.quick_stop_option(), 1 | 2)
            && self.velocity == 0
            && self.ramp.is_some()
        {
            self.ramp = None;
            self.power = PowerState::SwitchOnDisabled;
        }
    }

    /// The consumer heartbeat entries and the RPDO deadline: a node silent past its time
    /// is a lost connection.
    fn watch_master(&mut self, now_s: f64, out: &mut Vec<Frame>) {
        for i in 0..CONSUMER_ENTRIES {
            let (node, time_ms) = consumer_entry(self.value(OBJ_CONSUMER_HEARTBEAT, i as u8 + 1));
            let Some(seen) = self.consumer_seen_s[i] else {
                continue;
            };
            if node == 0 || time_ms == 0 {
                continue;
            }
            if now_s - seen > f64::from(time_ms) / 1000.0 {
                self.consumer_seen_s[i] = None;
                self.connection_lost(now_s, COMM_ERR_HEARTBEAT, emcy_code::HEARTBEAT, out);
            }
        }
        let deadline_ms = self.value(RECORDS[0].comm_index, COMM_EVENT_TIMER);
        if let Some(seen) = self.rpdo_seen_s
            && deadline_ms != 0
            && self.nmt == NmtState::Operational
            && now_s - seen > f64::from(deadline_ms) / 1000.0
        {
            self.rpdo_seen_s = None;
            self.connection_lost(now_s, COMM_ERR_RPDO, emcy_code::RPDO_TIMEOUT, out);
        }
    }

    /// The master is gone (`error`: which watch saw it): EMCY `code` and the abort
    /// connection option 0x6007.
    fn connection_lost(&mut self, now_s: f64, error: u8, code: u16, out: &mut Vec<Frame>) {
        use PowerState::*;
        self.comm_error |= error;
        let option = self.value(OBJ_ABORT_CONNECTION, 0) as u16 as i16;
        let reacts = match option {
            1 | 2 => matches!(self.power, OperationEnabled | QuickStopActive),
            3 => self.power == OperationEnabled,
            _ => false,
        };
        if reacts && option == 1 {
            // Fault: the EMCY goes out with the fault, from the next poll.
            self.pending_fault = Some((code, self.error_register()));
            self.set_power(now_s, FaultReactionActive);
            return;
        }
        if reacts && option == 2 {
            self.set_power(now_s, SwitchOnDisabled);
        }
        if reacts && option == 3 {
            self.set_power(now_s, QuickStopActive);
        }
        self.send_emcy(out, code, self.error_register());
    }

    /// A watched node spoke again: its communication error is over.
    fn connection_back(&mut self, error: u8, out: &mut Vec<Frame>) {
        if self.comm_error & error == 0 {
            return;
        }
        self.comm_error &= !error;
        if self.comm_error == 0
            && !matches!(
                self.power,
                PowerState::Fault | PowerState::FaultReactionActive
            )
        {
            self.send_emcy(out, 0, self.error_register());
        }
    }

    fn schedule_heartbeat(&mut self, now_s: f64) {
        let ms = self.value(OBJ_HEARTBEAT, 0);
        self.next_heartbeat_s = if ms == 0 {
            f64::INFINITY
        } else {
            now_s + f64::from(ms) / 1000.0
        };
    }

    fn send(&self, out: &mut Vec<Frame>, f: Frame) {
        if !self.silent {
            out.push(f);
        }
    }

    /// EMCY (not in Stopped, CiA 301).
    fn send_emcy(&self, out: &mut Vec<Frame>, code: u16, register: u8) {
        if self.nmt == NmtState::Stopped {
            return;
        }
        self.send(
            out,
            Emergency {
                node: self.node,
                error_code: code,
                error_register: register,
                vendor: [0; 5],
            }
            .emit(),
        );
    }

    fn set_object(&mut self, index: u16, sub: u8, value: u32) {
        if let Some(o) = self.objects.get_mut(&(index, sub)) {
            o.value = value;
        }
    }

    /// Takes one frame from the bus; answers go to `out`.
    pub fn on_frame(&mut self, now_s: f64, frame: &Frame, out: &mut Vec<Frame>) {
        if self.silent || !self.booted {
            return;
        }
        match Message::parse(frame) {
            Ok(Message::Nmt(cmd)) if cmd.target.addresses(self.node) => {
                self.on_nmt(now_s, cmd.command, out);
            }
            Ok(Message::Sync(_)) => {
                self.last_command_s = now_s;
                if self.nmt == NmtState::Operational {
                    self.send_sync_tpdos(now_s, out);
                }
            }
            Ok(Message::Heartbeat(hb)) => self.on_heartbeat(now_s, hb.node, out),
            Ok(Message::SdoRequest(req)) if req.node == self.node => {
                if self.nmt == NmtState::Stopped {
                    return;
                }
                if let Some(resp) = self.on_sdo(now_s, &req) {
                    self.send(out, resp.emit());
                }
            }
            Err(MessageError::Sdo(e)) => {
                if self.nmt != NmtState::Stopped
                    && let Some(resp) = self.unsupported_sdo(frame, &e)
                {
                    self.send(out, resp.emit());
                }
            }
            _ => {
                // RPDOs are recognised by the configured COB-ID, not by the default one.
                if let Some(rpdo) = self.rpdo
                    && frame.id() == rpdo.cob_id()
                    && self.nmt == NmtState::Operational
                {
                    self.on_rpdo(now_s, &rpdo, frame, out);
                }
            }
        }
    }

    /// The abort 0x05040001 for a request to this node that is not an expedited transfer
    /// (segmented, block, a segment, an invalid command specifier); `None` for anything
    /// else (a response, another node, a frame of the wrong length).
    fn unsupported_sdo(&self, frame: &Frame, e: &SdoError) -> Option<SdoResponse> {
        let (index, subindex) = match *e {
            SdoError::Unsupported {
                direction: SdoDirection::Request,
                node,
                object,
                ..
            } if node == self.node => object.unwrap_or((0, 0)),
            SdoError::InvalidCommand {
                direction: SdoDirection::Request,
                node,
                ..
            } if node == self.node => {
                let b = frame.raw_data();
                (u16::from_le_bytes([b[1], b[2]]), b[3])
            }
            _ => return None,
        };
        Some(SdoResponse {
            node: self.node,
            index,
            subindex,
            kind: SdoResponseKind::Abort(AbortCode::BAD_COMMAND),
        })
    }

    fn on_heartbeat(&mut self, now_s: f64, from: NodeId, out: &mut Vec<Frame>) {
        let mut watched = false;
        for i in 0..CONSUMER_ENTRIES {
            let (node, time_ms) = consumer_entry(self.value(OBJ_CONSUMER_HEARTBEAT, i as u8 + 1));
            if node == from.get() && time_ms != 0 {
                self.consumer_seen_s[i] = Some(now_s);
                watched = true;
            }
        }
        let all_back = (0..CONSUMER_ENTRIES).all(|i| {
            let (node, time_ms) = consumer_entry(self.value(OBJ_CONSUMER_HEARTBEAT, i as u8 + 1));
            node == 0 || time_ms == 0 || self.consumer_seen_s[i].is_some()
        });
        if watched && all_back {
            self.connection_back(COMM_ERR_HEARTBEAT, out);
        }
    }

    fn on_nmt(&mut self, now_s: f64, cmd: NmtCommandSpecifier, out: &mut Vec<Frame>) {
        match cmd {
            NmtCommandSpecifier::Start => {
                if self.nmt != NmtState::Operational {
                    self.tpdo_runs = [TpdoRun::default(); 2];
                    self.rpdo_seen_s = None;
                }
                self.nmt = NmtState::Operational;
            }
            NmtCommandSpecifier::Stop => self.nmt = NmtState::Stopped,
            NmtCommandSpecifier::EnterPreOperational => self.nmt = NmtState::PreOperational,
            NmtCommandSpecifier::ResetNode => {
                self.power_on(now_s);
                // Reset node reboots at once (no boot delay): boot-up follows now.
                self.powered_at_s = Some(now_s - self.config.boot_time_s);
                self.poll(now_s, out);
            }
            NmtCommandSpecifier::ResetCommunication => {
                let keep = self.objects.clone();
                self.reset_dictionary();
                // Only the communication area (0x1000-0x1FFF) is reset.
                for (k, v) in keep {
                    if k.0 >= 0x2000 {
                        self.objects.insert(k, v);
                    }
                }
                self.nmt = NmtState::PreOperational;
                self.send(
                    out,
                    Heartbeat {
                        node: self.node,
                        state: NmtState::BootUp,
                    }
                    .emit(),
                );
                self.schedule_heartbeat(now_s);
            }
        }
    }

    fn on_rpdo(&mut self, now_s: f64, rpdo: &PdoMapping, frame: &Frame, out: &mut Vec<Frame>) {
        let values = match rpdo.unpack(frame) {
            Ok(v) => v,
            Err(PdoUnpackError::TooShort { .. }) => {
                self.send_emcy(out, emcy_code::PDO_LENGTH, self.error_register());
                return;
            }
            Err(_) => return,
        };
        if usize::from(frame.len()) > rpdo.byte_len() {
            self.send_emcy(out, emcy_code::PDO_LENGTH_EXCEEDED, self.error_register());
        }
        self.last_command_s = now_s;
        self.rpdo_seen_s = Some(now_s);
        self.connection_back(COMM_ERR_RPDO, out);
        if let Some(tv) = values.find_signed(OBJ_TARGET_VELOCITY, 0) {
            self.set_object(OBJ_TARGET_VELOCITY, 0, tv as i32 as u32);
        }
        if let Some(cw) = values.find(OBJ_CONTROLWORD, 0) {
            self.apply_controlword(now_s, cw as u16);
        }
    }

    /// A TPDO with the drive's present values.
    fn tpdo_frame(&self, tpdo: &PdoMapping) -> Option<Frame> {
        let sw = self.statusword();
        let (pos, vel) = (self.position, self.velocity);
        let mode = self.value(OBJ_MODE, 0) as u8 as i8;
        tpdo.pack_with(|index, sub| match (index, sub) {
            (OBJ_STATUSWORD, 0) => Some(u64::from(sw)),
            (OBJ_POSITION, 0) => Some(pos as i64 as u64),
            (OBJ_VELOCITY, 0) => Some(vel as i64 as u64),
            (OBJ_MODE_DISPLAY, 0) => Some(mode as i64 as u64),
            _ => None,
        })
        .ok()
    }

    fn transmit_tpdo(&mut self, i: usize, now_s: f64, frame: Frame, out: &mut Vec<Frame>) {
        self.tpdo_runs[i].last_sent_s = now_s;
        self.tpdo_runs[i].last_frame = Some(frame);
        self.send(out, frame);
    }

    /// On SYNC: type 0 after a change, types 1 to 240 on every n-th SYNC.
    fn send_sync_tpdos(&mut self, now_s: f64, out: &mut Vec<Frame>) {
        for i in 0..self.tpdos.len() {
            let Some(tpdo) = self.tpdos[i] else {
                continue;
            };
            let Some(frame) = self.tpdo_frame(&tpdo) else {
                continue;
            };
            let due = match tpdo.transmission_type() {
                0 => self.tpdo_runs[i].last_frame != Some(frame),
                n @ 1..=240 => {
                    let run = &mut self.tpdo_runs[i];
                    run.syncs += 1;
                    if run.syncs >= u16::from(n) {
                        run.syncs = 0;
                        true
                    } else {
                        false
                    }
                }
                _ => false,
            };
            if due {
                self.transmit_tpdo(i, now_s, frame, out);
            }
        }
    }

    /// Types 254 / 255: on a change (not within the inhibit time of the last one), and when
    /// the event timer elapsed since the last one.
    fn send_event_tpdos(&mut self, now_s: f64, out: &mut Vec<Frame>) {
        for (i, rec) in RECORDS.iter().skip(1).enumerate() {
            let Some(tpdo) = self.tpdos.get(i).copied().flatten() else {
                continue;
            };
            if tpdo.transmission_type() < 254 {
                continue;
            }
            let Some(frame) = self.tpdo_frame(&tpdo) else {
                continue;
            };
            let run = self.tpdo_runs[i];
            let since = now_s - run.last_sent_s;
            let inhibit_s = f64::from(self.value(rec.comm_index, COMM_INHIBIT)) * 1e-4;
            let timer_ms = self.value(rec.comm_index, COMM_EVENT_TIMER);
            // Times compare to the microsecond (the callers' clocks step in floating point).
            let changed = run.last_frame != Some(frame) && since >= inhibit_s - 1e-6;
            let timer = timer_ms != 0 && since >= f64::from(timer_ms) / 1000.0 - 1e-6;
            if changed || timer {
                self.transmit_tpdo(i, now_s, frame, out);
            }
        }
    }

    /// CiA 402 transitions on a new controlword.
    fn apply_controlword(&mut self, now_s: f64, cw: u16) {
        use PowerState::*;
        let rising_reset = cw & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.last_controlword = cw;
        self.set_object(OBJ_CONTROLWORD, 0, u32::from(cw));
        if self.power == Fault {
            if rising_reset && !self.fault_present {
                self.set_power(now_s, SwitchOnDisabled);
                self.set_object(OBJ_ERROR_REGISTER, 0, 0);
                self.reset_emcy_due = true;
            }
            return;
        }
        if matches!(self.power, NotReady | FaultReactionActive) || cw & 0x80 != 0 {
            return;
        }
        let shutdown = cw & 0x87 == 0x06;
        let switch_on = cw & 0x8F == 0x07;
        let enable = cw & 0x8F == 0x0F;
        let disable_voltage = cw & 0x82 == 0x00;
        let quick_stop = cw & 0x86 == 0x02;
        let mode_ok =
            self.value(OBJ_MODE, 0) as u8 as i8 == agv_canopen::cia402::mode::PROFILE_VELOCITY;
        let next = match self.power {
            SwitchOnDisabled if shutdown => Ready,
            Ready if switch_on => SwitchedOn,
            Ready if enable && mode_ok => OperationEnabled,
            Ready if disable_voltage || quick_stop => SwitchOnDisabled,
            SwitchedOn if enable && mode_ok => OperationEnabled,
            SwitchedOn if shutdown => Ready,
            SwitchedOn if disable_voltage || quick_stop => SwitchOnDisabled,
            OperationEnabled if switch_on => SwitchedOn,
            OperationEnabled if shutdown => Ready,
            OperationEnabled if disable_voltage => SwitchOnDisabled,
            OperationEnabled if quick_stop => QuickStopActive,
            QuickStopActive if disable_voltage => SwitchOnDisabled,
            QuickStopActive if enable => OperationEnabled,
            s => s,
        };
        self.set_power(now_s, next);
    }

    fn on_sdo(&mut self, now_s: f64, req: &SdoRequest) -> Option<SdoResponse> {
        let respond = |kind| {
            Some(SdoResponse {
                node: req.node,
                index: req.index,
                subindex: req.subindex,
                kind,
            })
        };
        let key = (req.index, req.subindex);
        let Some(obj) = self.objects.get(&key).copied() else {
            let index_exists = self.objects.keys().any(|k| k.0 == req.index);
            let code = if index_exists {
                AbortCode::NO_SUBINDEX
            } else {
                AbortCode::NO_OBJECT
            };
            return match req.kind {
                SdoRequestKind::Abort(_) => None,
                _ => respond(SdoResponseKind::Abort(code)),
            };
        };
        match req.kind {
            SdoRequestKind::Abort(_) => None,
            SdoRequestKind::Upload => {
                let value = self.live_value(req.index, req.subindex, obj.value);
                let bytes = value.to_le_bytes();
                match SdoData::new(&bytes[..usize::from(obj.size.min(4))]) {
                    Ok(d) => respond(SdoResponseKind::Upload(d)),
                    Err(_) => respond(SdoResponseKind::Abort(AbortCode::GENERAL)),
                }
            }
            SdoRequestKind::Download(data) => {
                if !obj.writable {
                    return respond(SdoResponseKind::Abort(AbortCode::READ_ONLY));
                }
                if data.size_indicated() && data.len() != obj.size {
                    return respond(SdoResponseKind::Abort(AbortCode::LENGTH_MISMATCH));
                }
                let value = data.to_u32() & size_mask(obj.size);
                if let Err(code) = self.check_write(req.index, req.subindex, value) {
                    return respond(SdoResponseKind::Abort(code));
                }
                self.set_object(req.index, req.subindex, value);
                self.after_write(now_s, req.index, req.subindex);
                respond(SdoResponseKind::Download)
            }
        }
    }

    fn live_value(&self, index: u16, sub: u8, stored: u32) -> u32 {
        match (index, sub) {
            (OBJ_ERROR_REGISTER, 0) => u32::from(self.error_register()),
            (OBJ_STATUSWORD, 0) => u32::from(self.statusword()),
            (OBJ_POSITION, 0) => self.position as u32,
            (OBJ_VELOCITY, 0) => self.velocity as u32,
            (OBJ_MODE_DISPLAY, 0) => self.value(OBJ_MODE, 0),
            _ => stored,
        }
    }

    /// Refuses writes a drive refuses: mapping a PDO while it is enabled, mapping an object
    /// that cannot be mapped, a transmission type it does not support, a consumer heartbeat
    /// entry for a node another entry already watches, an unsupported mode, abort connection
    /// option or quick stop deceleration.
    fn check_write(&self, index: u16, sub: u8, value: u32) -> Result<(), AbortCode> {
        if let Some(rec) = RECORDS.iter().find(|r| r.map_index == index) {
            if self.value(rec.comm_index, COMM_COB_ID) & PDO_DISABLED == 0 {
                return Err(AbortCode::UNSUPPORTED_ACCESS);
            }
            if sub == 0 {
                return if value <= 8 {
                    Ok(())
                } else {
                    Err(AbortCode::VALUE_RANGE)
                };
            }
            let e = PdoEntry::from_mapping_value(value);
            if value != 0 && !self.objects.contains_key(&(e.index, e.subindex)) {
                return Err(AbortCode::CANNOT_MAP);
            }
        }
        if RECORDS.iter().any(|r| r.comm_index == index)
            && sub == COMM_TYPE
            && !matches!(value, 0..=240 | 254 | 255)
        {
            return Err(AbortCode::VALUE_RANGE);
        }
        if index == OBJ_CONSUMER_HEARTBEAT {
            let (node, time_ms) = consumer_entry(value);
            if value >> 24 != 0 || node > 127 {
                return Err(AbortCode::VALUE_RANGE);
            }
            let duplicate = (1..=CONSUMER_ENTRIES as u8).any(|s| {
                let (n, t) = consumer_entry(self.value(OBJ_CONSUMER_HEARTBEAT, s));
                s != sub && n == node && t != 0
            });
            if node != 0 && time_ms != 0 && duplicate {
                return Err(AbortCode::PARAMETER_INCOMPATIBLE);
            }
        }
        if index == OBJ_ABORT_CONNECTION && !(0..=3).contains(&(value as u16 as i16)) {
            return Err(AbortCode::VALUE_RANGE);
        }
        if matches!(
            index,
            OBJ_PROFILE_ACCELERATION | OBJ_PROFILE_DECELERATION | OBJ_QUICK_STOP_DECELERATION
        ) && value == 0
        {
            return Err(AbortCode::VALUE_RANGE);
        }
        if index == OBJ_QUICK_STOP_OPTION && !matches!(value as u16 as i16, 0 | 1 | 2 | 5 | 6) {
            return Err(AbortCode::VALUE_RANGE);
        }
        if index == OBJ_MODE && sub == 0 {
            let mode = value as u8 as i8;
            if !matches!(mode, 0 | 3) {
                return Err(AbortCode::VALUE_RANGE);
            }
        }
        Ok(())
    }

    fn after_write(&mut self, now_s: f64, index: u16, sub: u8) {
        if index == OBJ_HEARTBEAT {
            self.schedule_heartbeat(now_s);
        }
        if index == OBJ_CONSUMER_HEARTBEAT
            && let Some(seen) = self
                .consumer_seen_s
                .get_mut(usize::from(sub).wrapping_sub(1))
        {
            // Watching starts at the node's next heartbeat.
            *seen = None;
        }
        if index == RECORDS[0].comm_index && sub == COMM_EVENT_TIMER {
            // The deadline starts at the next RPDO.
            self.rpdo_seen_s = None;
        }
        if RECORDS
            .iter()
            .any(|r| r.comm_index == index || r.map_index == index)
        {
            self.rebuild_pdos();
        }
        if index == OBJ_CONTROLWORD {
            let cw = self.value(OBJ_CONTROLWORD, 0) as u16;
            self.apply_controlword(now_s, cw);
        }
    }
}

/// A consumer heartbeat entry: (node id, time in ms).
fn consumer_entry(value: u32) -> (u8, u16) {
    (((value >> 16) & 0xFF) as u8, (value & 0xFFFF) as u16)
}

fn size_mask(size: u8) -> u32 {
    match size {
        1 => 0xFF,
        2 => 0xFFFF,
        3 => 0xFF_FFFF,
        _ => 0xFFFF_FFFF,
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_canopen::SdoRequest;

    fn node(n: u8) -> NodeId {
        NodeId::new(n).unwrap()
    }

    #[test]
    fn sdo_to_a_missing_object_or_read_only_gets_the_device_abort() {
        let mut d = Drive::new(node(1), DriveDeviceConfig::default());
        let mut out = Vec::new();
        d.power_on(0.0);
        d.poll(0.06, &mut out);
        out.clear();
        let abort_of = |d: &mut Drive, req: Frame| {
            let mut out = Vec::new();
            d.on_frame(0.1, &req, &mut out);
            assert_eq!(out.len(), 1);
            match agv_canopen::SdoResponse::parse(&out[0]).unwrap().kind {
                SdoResponseKind::Abort(code) => code,
                other => panic!("{other:?}"),
            }
        };
        let missing = SdoRequest::upload(node(1), 0x2345, 0).emit();
        assert_eq!(abort_of(&mut d, missing), AbortCode::NO_OBJECT);
        let bad_sub = SdoRequest::upload(node(1), 0x6041, 7).emit();
        assert_eq!(abort_of(&mut d, bad_sub), AbortCode::NO_SUBINDEX);
        let read_only = SdoRequest::download(node(1), 0x6041, 0, SdoData::from_u16(1)).emit();
        assert_eq!(abort_of(&mut d, read_only), AbortCode::READ_ONLY);
        let wrong_len = SdoRequest::download(node(1), 0x6060, 0, SdoData::from_u32(3)).emit();
        assert_eq!(abort_of(&mut d, wrong_len), AbortCode::LENGTH_MISMATCH);
    }

    #[test]
    fn heartbeats_follow_0x1017_written_after_boot() {
        let mut d = Drive::new(node(1), DriveDeviceConfig::default());
        let mut out = Vec::new();
        d.power_on(0.0);
        d.poll(0.06, &mut out);
        assert_eq!(out.len(), 1, "boot-up");
        out.clear();
        let req = SdoRequest::download(node(1), 0x1017, 0, SdoData::from_u16(100)).emit();
        d.on_frame(0.07, &req, &mut out);
        assert_eq!(out.len(), 1, "SDO response");
        out.clear();
        let mut beats = 0;
        for k in 0..100 {
            d.poll(0.07 + f64::from(k) * 0.01, &mut out);
            beats += out.drain(..).filter(|f| f.id() == 0x701).count();
        }
        assert!((9..=11).contains(&beats), "{beats} heartbeats in 1 s");
    }
}
