//! A CiA 402 wheel drive as the CAN bus sees it: NMT, heartbeat, SDO server, PDOs on SYNC
//! and the power state machine driven by the controlword.
//!
//! - Power-on sends the boot-up message and enters pre-operational; NMT start, stop,
//!   pre-operational, reset node (a reboot: boot-up again, dictionary back to defaults) and
//!   reset communication work as in CiA 301.
//! - The heartbeat is produced every 0x1017 ms (0: none).
//! - The SDO server holds the objects this stack configures (0x1000, 0x1001, 0x1017, the
//!   PDO communication and mapping records of RPDO1 and TPDO1/2, 0x6040, 0x6041, 0x605A,
//!   0x6060, 0x6061, 0x6064, 0x606C, 0x60FF) with their types and access. A missing object
//!   or subindex, a write to a read-only object or a length that does not match the type is
//!   answered with the abort code a real device sends. PDO mapping writes reconfigure the
//!   PDOs, as on a real drive: disable (COB-ID bit 31), clear the count, write entries, set
//!   the count, enable.
//! - PDOs travel only in operational: the RPDO carries the controlword and target velocity;
//!   on every SYNC the drive answers with its TPDOs (transmission type 1 to 240).
//! - The controlword drives the CiA 402 state machine (transitions 2 to 16, fault reset on
//!   the rising edge of bit 7, halt bit 8); a drive in fault reports it in its statusword and
//!   with an EMCY; clearing it sends the EMCY error reset.
//! - A drive whose RPDO and SYNC both stop for `command_timeout_s` while enabled stops its
//!   motor on its own ([`Drive::motor`] then commands zero).
//!
//! The simulator connects [`Drive::motor`] to its motor model and feeds the encoder and
//! velocity back with [`Drive::set_feedback`].

use std::collections::BTreeMap;

use agv_canopen::pdo::{PDO_DISABLED, PdoDirection, PdoEntry, PdoMapping};
use agv_canopen::sdo::SdoResponseKind;
use agv_canopen::{
    AbortCode, DrivePdos, Emergency, Frame, Heartbeat, Message, NmtCommandSpecifier, NmtState,
    NodeId, SdoData, SdoRequest, SdoRequestKind, SdoResponse,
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
    /// timed out or not enabled.
    pub target_velocity: i32,
    /// Brake as fast as the drive can (quick stop).
    pub quick_stop: bool,
}

/// Settings of one emulated drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveDeviceConfig {
    /// Without RPDO and SYNC for this long while enabled, the drive stops its motor, s.
    pub command_timeout_s: f64,
    /// Time from power-on to the boot-up message, s.
    pub boot_time_s: f64,
}

impl Default for DriveDeviceConfig {
    fn default() -> Self {
        Self {
            command_timeout_s: 0.1,
            boot_time_s: 0.05,
        }
    }
}

const OBJ_DEVICE_TYPE: u16 = 0x1000;
const OBJ_ERROR_REGISTER: u16 = 0x1001;
const OBJ_HEARTBEAT: u16 = 0x1017;
const OBJ_CONTROLWORD: u16 = 0x6040;
const OBJ_STATUSWORD: u16 = 0x6041;
const OBJ_QUICK_STOP_OPTION: u16 = 0x605A;
const OBJ_MODE: u16 = 0x6060;
const OBJ_MODE_DISPLAY: u16 = 0x6061;
const OBJ_POSITION: u16 = 0x6064;
const OBJ_VELOCITY: u16 = 0x606C;
const OBJ_TARGET_VELOCITY: u16 = 0x60FF;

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
    last_controlword: u16,
    fault_present: bool,
    pending_fault: Option<u16>,
    /// The fault was reset: the EMCY "error reset" (code 0) is due.
    reset_emcy_due: bool,
    next_heartbeat_s: f64,
    last_command_s: f64,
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
            last_controlword: 0,
            fault_present: false,
            pending_fault: None,
            reset_emcy_due: false,
            next_heartbeat_s: f64::INFINITY,
            last_command_s: f64::NEG_INFINITY,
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

    /// The statusword it reports.
    pub fn statusword(&self) -> u16 {
        let mut sw = self.power.statusword() | 0x0200; // bit 9: remote
        if self.power == PowerState::OperationEnabled && self.last_controlword & 0x0100 != 0 {
            sw |= 0x0400; // target reached (halted)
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
        put(OBJ_HEARTBEAT, 0, 0, 2, true);
        // Default PDOs (the predefined connection set), mapped like DrivePdos::default_for.
        let defaults = DrivePdos::default_for(self.node);
        let pdos = [defaults.rpdo1, defaults.tpdo1, defaults.tpdo2];
        for (rec, pdo) in RECORDS.iter().zip(pdos) {
            put(rec.comm_index, 0, 2, 1, false);
            put(rec.comm_index, 1, u32::from(pdo.cob_id()), 4, true);
            put(
                rec.comm_index,
                2,
                u32::from(pdo.transmission_type()),
                1,
                true,
            );
            put(rec.map_index, 0, pdo.entries().len() as u32, 1, true);
            for sub in 1..=8u8 {
                let v = pdo
                    .entries()
                    .get(usize::from(sub) - 1)
                    .map_or(0, PdoEntry::mapping_value);
                put(rec.map_index, sub, v, 4, true);
            }
        }
        put(OBJ_CONTROLWORD, 0, 0, 2, true);
        put(OBJ_STATUSWORD, 0, 0, 2, false);
        put(OBJ_QUICK_STOP_OPTION, 0, 6, 2, true); // 6: brake on the quick stop ramp, stay
        put(OBJ_MODE, 0, 0, 1, true);
        put(OBJ_MODE_DISPLAY, 0, 0, 1, false);
        put(OBJ_POSITION, 0, 0, 4, false);
        put(OBJ_VELOCITY, 0, 0, 4, false);
        put(OBJ_TARGET_VELOCITY, 0, 0, 4, true);
        self.objects = o;
        self.rebuild_pdos();
    }

    fn value(&self, index: u16, sub: u8) -> u32 {
        self.objects.get(&(index, sub)).map_or(0, |o| o.value)
    }

    fn rebuild_pdo(&self, rec: &PdoRecord) -> Option<PdoMapping> {
        let cob = self.value(rec.comm_index, 1);
        if cob & PDO_DISABLED != 0 {
            return None;
        }
        let count = self.value(rec.map_index, 0).min(8) as u8;
        let entries: Vec<PdoEntry> = (1..=count)
            .map(|s| PdoEntry::from_mapping_value(self.value(rec.map_index, s)))
            .collect();
        let tt = self.value(rec.comm_index, 2) as u8;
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
        self.tpdos = [self.rebuild_pdo(&RECORDS[1]), self.rebuild_pdo(&RECORDS[2])];
    }

    /// Switches the drive on at `now_s` (it boots and sends its boot-up message after
    /// `boot_time_s`, from [`Drive::poll`]).
    pub fn power_on(&mut self, now_s: f64) {
        self.powered_at_s = Some(now_s);
        self.booted = false;
        self.nmt = NmtState::BootUp;
        self.power = PowerState::NotReady;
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
        self.pending_fault = Some(code);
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
        let fresh = now_s - self.last_command_s <= self.config.command_timeout_s;
        let halted = self.last_controlword & 0x0100 != 0;
        match self.power {
            PowerState::OperationEnabled => MotorCommand {
                enabled: true,
                target_velocity: if fresh && !halted && self.nmt == NmtState::Operational {
                    self.value(OBJ_TARGET_VELOCITY, 0) as i32
                } else {
                    0
                },
                quick_stop: false,
            },
            PowerState::QuickStopActive | PowerState::FaultReactionActive => MotorCommand {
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

    /// Time-driven work: boot-up, heartbeat, fault reaction.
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
        if let Some(code) = self.pending_fault.take() {
            self.power = PowerState::Fault;
            self.set_object(OBJ_ERROR_REGISTER, 0, 0x01);
            self.send_emcy(out, code, 0x01);
        }
        if std::mem::take(&mut self.reset_emcy_due) {
            self.send_emcy(out, 0, 0);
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

    fn send_emcy(&self, out: &mut Vec<Frame>, code: u16, register: u8) {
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
                    self.send_tpdos(out);
                }
            }
            Ok(Message::SdoRequest(req)) if req.node == self.node => {
                if let Some(resp) = self.on_sdo(now_s, &req) {
                    self.send(out, resp.emit());
                }
            }
            _ => {
                // RPDOs are recognised by the configured COB-ID, not by the default one.
                if let Some(rpdo) = self.rpdo
                    && frame.id() == rpdo.cob_id()
                    && self.nmt == NmtState::Operational
                {
                    self.on_rpdo(now_s, &rpdo, frame);
                }
            }
        }
    }

    fn on_nmt(&mut self, now_s: f64, cmd: NmtCommandSpecifier, out: &mut Vec<Frame>) {
        match cmd {
            NmtCommandSpecifier::Start => self.nmt = NmtState::Operational,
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

    fn on_rpdo(&mut self, now_s: f64, rpdo: &PdoMapping, frame: &Frame) {
        let Ok(values) = rpdo.unpack(frame) else {
            return;
        };
        self.last_command_s = now_s;
        if let Some(tv) = values.find_signed(OBJ_TARGET_VELOCITY, 0) {
            self.set_object(OBJ_TARGET_VELOCITY, 0, tv as i32 as u32);
        }
        if let Some(cw) = values.find(OBJ_CONTROLWORD, 0) {
            self.apply_controlword(cw as u16);
        }
    }

    fn send_tpdos(&mut self, out: &mut Vec<Frame>) {
        let sw = self.statusword();
        let (pos, vel) = (self.position, self.velocity);
        let mode = self.value(OBJ_MODE, 0) as u8 as i8;
        for tpdo in self.tpdos.iter().flatten() {
            if !(1..=240).contains(&tpdo.transmission_type()) {
                continue;
            }
            let frame = tpdo.pack_with(|index, sub| match (index, sub) {
                (OBJ_STATUSWORD, 0) => Some(u64::from(sw)),
                (OBJ_POSITION, 0) => Some(pos as i64 as u64),
                (OBJ_VELOCITY, 0) => Some(vel as i64 as u64),
                (OBJ_MODE_DISPLAY, 0) => Some(mode as i64 as u64),
                _ => None,
            });
            if let Ok(f) = frame
                && !self.silent
            {
                out.push(f);
            }
        }
    }

    /// CiA 402 transitions on a new controlword.
    fn apply_controlword(&mut self, cw: u16) {
        use PowerState::*;
        let rising_reset = cw & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.last_controlword = cw;
        self.set_object(OBJ_CONTROLWORD, 0, u32::from(cw));
        if self.power == Fault {
            if rising_reset && !self.fault_present {
                self.power = SwitchOnDisabled;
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
        self.power = match self.power {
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
                self.after_write(now_s, req.index);
                respond(SdoResponseKind::Download)
            }
        }
    }

    fn live_value(&self, index: u16, sub: u8, stored: u32) -> u32 {
        match (index, sub) {
            (OBJ_STATUSWORD, 0) => u32::from(self.statusword()),
            (OBJ_POSITION, 0) => self.position as u32,
            (OBJ_VELOCITY, 0) => self.velocity as u32,
            (OBJ_MODE_DISPLAY, 0) => self.value(OBJ_MODE, 0),
            _ => stored,
        }
    }

    /// Refuses writes a drive refuses: mapping a PDO while it is enabled, mapping an object
    /// that cannot be mapped, an unsupported mode.
    fn check_write(&self, index: u16, sub: u8, value: u32) -> Result<(), AbortCode> {
        if let Some(rec) = RECORDS.iter().find(|r| r.map_index == index) {
            if self.value(rec.comm_index, 1) & PDO_DISABLED == 0 {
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
        if index == OBJ_MODE && sub == 0 {
            let mode = value as u8 as i8;
            if !matches!(mode, 0 | 3) {
                return Err(AbortCode::VALUE_RANGE);
            }
        }
        Ok(())
    }

    fn after_write(&mut self, now_s: f64, index: u16) {
        if index == OBJ_HEARTBEAT {
            self.schedule_heartbeat(now_s);
        }
        if RECORDS
            .iter()
            .any(|r| r.comm_index == index || r.map_index == index)
        {
            self.rebuild_pdos();
        }
        if index == OBJ_CONTROLWORD {
            let cw = self.value(OBJ_CONTROLWORD, 0) as u16;
            self.apply_controlword(cw);
        }
    }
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
