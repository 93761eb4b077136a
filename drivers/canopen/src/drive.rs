//! Our wheel drives' CANopen configuration: PDO layout, start-up SDOs, and the typed
//! command / feedback frames.
//!
//! Default PDO layout (PROTOCOLS.md's example remapped for profile velocity; statusword +
//! position + velocity is 2 + 4 + 4 = 10 bytes, more than one frame, hence two TPDOs):
//!
//! | PDO | COB-ID | objects | bytes | transmission |
//! |---|---|---|---|---|
//! | RPDO1 | 0x200 + node | 6040 controlword (u16), 60FF target velocity (i32) | 6 | 255: applied on receipt |
//! | TPDO1 | 0x180 + node | 6041 statusword (u16), 6064 position actual (i32) | 6 | 1: every SYNC |
//! | TPDO2 | 0x280 + node | 606C velocity actual (i32) | 4 | 1: every SYNC |
//!
//! The RPDO is event-driven (type 255) so a command is applied as soon as it arrives, not one
//! SYNC later (the control cycle SYNC -> TPDO -> ... -> RPDO is latency-critical); set
//! [`TRANSMISSION_EVERY_SYNC`] with [`PdoMapping::with_transmission_type`] to have both drives
//! apply their commands at the same SYNC instead. Every COB-ID can be overridden with
//! [`PdoMapping::with_cob_id`], and the objects remapped with [`PdoMapping::new`]: commands and
//! feedback are filled by object index, not by position.

use core::fmt;

use crate::cia402::{mode, object};
use crate::cob::NodeId;
use crate::frame::Frame;
use crate::nmt::NmtCommand;
use crate::pdo::{
    MAX_PDO_ENTRIES, PdoDirection, PdoEntry, PdoId, PdoMapping, PdoPackError, PdoUnpackError,
    TRANSMISSION_EVENT, TRANSMISSION_EVERY_SYNC,
};
use crate::sdo::{SdoData, SdoListFull, SdoRequest, SdoRequestList};

/// 0x1017 producer heartbeat time (CiA 301), UNSIGNED16, milliseconds; 0 disables it.
pub const HEARTBEAT_PRODUCER_TIME: u16 = 0x1017;

/// Default heartbeat producer time of the drives, milliseconds.
pub const DEFAULT_HEARTBEAT_MS: u16 = 100;

/// 0x1016 consumer heartbeat time (CiA 301), ARRAY of UNSIGNED32: sub n = producer node id
/// in bits 16..23, time in ms in bits 0..15 (0 disables the entry).
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;

/// 0x6007 abort connection option code (CiA 402), INTEGER16: what the drive does when the
/// connection to the master is lost (heartbeat or RPDO deadline): 0 nothing, 1 fault,
/// 2 disable voltage, 3 quick stop.
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;

/// Sub-index 5 of an RPDO's communication record (0x1400 for RPDO1), UNSIGNED16 ms: the
/// event timer, for an RPDO the reception deadline (0 disables it).
pub const PDO_EVENT_TIMER_SUB: u8 = 5;

/// How a drive watches its master, configured at start-up after [`DriveConfig::startup_requests`].
/// A drive may not have every object (0x6007 is optional in CiA 402, 0x1016 has as many
/// entries as the vendor chose): these writes are each allowed to fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Supervision {
    /// The master's node id (its heartbeat COB-ID is 0x700 + id).
    pub master: NodeId,
    /// Consumer heartbeat time written to 0x1016 sub 1, ms (0: the drive does not watch).
    pub consumer_heartbeat_ms: u16,
    /// 0x6007 value, `None` to leave the drive's own.
    pub abort_connection: Option<i16>,
    /// RPDO1 reception deadline written to 0x1400 sub 5, ms (0: none).
    pub rpdo_deadline_ms: u16,
}

/// Which supervision object a request of [`Supervision::requests`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SupervisionObject {
    /// 0x1016 sub 1.
    ConsumerHeartbeat,
    /// 0x6007.
    AbortConnection,
    /// 0x1400 sub 5 (RPDO1's communication record).
    RpdoDeadline,
}

impl SupervisionObject {
    /// The bit of this object in a refusal mask (`DriveInfo::supervision_refused`).
    pub const fn bit(self) -> u8 {
        match self {
            Self::ConsumerHeartbeat => 1,
            Self::AbortConnection => 2,
            Self::RpdoDeadline => 4,
        }
    }

    /// The object a request writes, if it is one of these.
    pub fn of(request: &SdoRequest, rpdo1_comm: u16) -> Option<Self> {
        match (request.index, request.subindex) {
            (CONSUMER_HEARTBEAT_TIME, 1) => Some(Self::ConsumerHeartbeat),
            (ABORT_CONNECTION_OPTION, 0) => Some(Self::AbortConnection),
            (i, PDO_EVENT_TIMER_SUB) if i == rpdo1_comm => Some(Self::RpdoDeadline),
            _ => None,
        }
    }

    /// "0x1016 sub 1 (consumer heartbeat)" and so on, for log lines.
    pub const fn name(self) -> &'static str {
        match self {
            Self::ConsumerHeartbeat => "0x1016 sub 1 (consumer heartbeat time)",
            Self::AbortConnection => "0x6007 (abort connection option code)",
            Self::RpdoDeadline => "0x1400 sub 5 (RPDO1 event timer / deadline)",
        }
    }
}

impl Supervision {
    /// The SDO writes, in order: 0x1016 sub 1 (if a time is set), 0x6007 (if given),
    /// 0x1400 sub 5 (if a deadline is set; RPDO1's communication record of `pdos`).
    pub fn requests(&self, node: NodeId, pdos: &DrivePdos) -> Result<SdoRequestList, SdoListFull> {
        let mut list = SdoRequestList::new();
        if self.consumer_heartbeat_ms > 0 {
            let v = (u32::from(self.master.get()) << 16) | u32::from(self.consumer_heartbeat_ms);
            list.push(SdoRequest::download(
                node,
                CONSUMER_HEARTBEAT_TIME,
                1,
                SdoData::from_u32(v),
            ))?;
        }
        if let Some(code) = self.abort_connection {
            list.push(SdoRequest::download(
                node,
                ABORT_CONNECTION_OPTION,
                0,
                SdoData::from_i16(code),
            ))?;
        }
        if self.rpdo_deadline_ms > 0 {
            list.push(SdoRequest::download(
                node,
                pdos.rpdo1_communication_index(),
                PDO_EVENT_TIMER_SUB,
                SdoData::from_u16(self.rpdo_deadline_ms),
            ))?;
        }
        Ok(list)
    }
}

/// How a drive ramps and brakes, written at start-up after the PDOs and the mode (before
/// [`Supervision`]): 0x6083 profile acceleration, 0x6084 profile deceleration (a target
/// velocity 0 brakes at it: the protective stop), 0x6085 quick stop deceleration and 0x605A
/// quick stop option code. Values in the drive's acceleration unit
/// ([`crate::encoder::WheelScale::acceleration_units`]). Unlike the supervision objects
/// these are not optional: a braking distance longer than the protective field assumes is
/// not a state to drive in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Braking {
    /// 0x6083, acceleration units.
    pub profile_acceleration: u32,
    /// 0x6084, acceleration units.
    pub profile_deceleration: u32,
    /// 0x6085, acceleration units.
    pub quick_stop_deceleration: u32,
    /// 0x605A; [`crate::cia402::quick_stop_option::QUICK_STOP_RAMP_STAY`] (6) brakes on the
    /// 0x6085 ramp and keeps the motor held in Quick Stop Active.
    pub quick_stop_option: i16,
}

/// Which object a request of [`Braking::requests`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BrakeObject {
    /// 0x6083.
    ProfileAcceleration,
    /// 0x6084.
    ProfileDeceleration,
    /// 0x6085.
    QuickStopDeceleration,
    /// 0x605A.
    QuickStopOption,
}

impl BrakeObject {
    /// The object at `index` / `subindex`, if it is one of these.
    pub const fn of(index: u16, subindex: u8) -> Option<Self> {
        match (index, subindex) {
            (object::PROFILE_ACCELERATION, 0) => Some(Self::ProfileAcceleration),
            (object::PROFILE_DECELERATION, 0) => Some(Self::ProfileDeceleration),
            (object::QUICK_STOP_DECELERATION, 0) => Some(Self::QuickStopDeceleration),
            (object::QUICK_STOP_OPTION_CODE, 0) => Some(Self::QuickStopOption),
            _ => None,
        }
    }

    /// "0x6084 (profile deceleration)" and so on, for log lines.
    pub const fn name(self) -> &'static str {
        match self {
            Self::ProfileAcceleration => "0x6083 (profile acceleration)",
            Self::ProfileDeceleration => "0x6084 (profile deceleration)",
            Self::QuickStopDeceleration => "0x6085 (quick stop deceleration)",
            Self::QuickStopOption => "0x605A (quick stop option code)",
        }
    }
}

impl Braking {
    /// The SDO writes, in order: 0x6083, 0x6084, 0x6085 (UNSIGNED32), 0x605A (INTEGER16).
    pub fn requests(&self, node: NodeId) -> Result<SdoRequestList, SdoListFull> {
        let mut list = SdoRequestList::new();
        for (index, value) in [
            (object::PROFILE_ACCELERATION, self.profile_acceleration),
            (object::PROFILE_DECELERATION, self.profile_deceleration),
            (
                object::QUICK_STOP_DECELERATION,
                self.quick_stop_deceleration,
            ),
        ] {
            list.push(SdoRequest::download(
                node,
                index,
                0,
                SdoData::from_u32(value),
            ))?;
        }
        list.push(SdoRequest::download(
            node,
            object::QUICK_STOP_OPTION_CODE,
            0,
            SdoData::from_i16(self.quick_stop_option),
        ))?;
        Ok(list)
    }
}

const fn entries<const N: usize>(list: [PdoEntry; N]) -> [PdoEntry; MAX_PDO_ENTRIES] {
    let mut out = [PdoEntry::new(0, 0, 0); MAX_PDO_ENTRIES];
    let mut i = 0;
    while i < N && i < MAX_PDO_ENTRIES {
        out[i] = list[i];
        i += 1;
    }
    out
}

/// The three PDOs of one drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DrivePdos {
    /// Commands to the drive (must map 6040 and 60FF, may map nothing else).
    pub rpdo1: PdoMapping,
    /// First feedback PDO.
    pub tpdo1: PdoMapping,
    /// Second feedback PDO.
    pub tpdo2: PdoMapping,
}

/// Feedback of one drive, filled from its TPDOs by object index. A field stays `None` until
/// a TPDO that maps it arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DriveFeedback {
    /// 0x6041.
    pub statusword: Option<u16>,
    /// 0x6064, raw (feed it to an [`crate::encoder::Unwrapper`]).
    pub position: Option<i32>,
    /// 0x606C, drive velocity units.
    pub velocity: Option<i32>,
    /// 0x6061, if mapped.
    pub mode_display: Option<i8>,
}

/// Which TPDO a frame was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FeedbackSource {
    /// TPDO1 of the configuration.
    Tpdo1,
    /// TPDO2 of the configuration.
    Tpdo2,
}

impl DrivePdos {
    /// The default layout of the module documentation, with COB-IDs derived from `node`.
    pub const fn default_for(node: NodeId) -> Self {
        let n = node.get() as u16;
        DrivePdos {
            rpdo1: PdoMapping::trusted(
                PdoId {
                    direction: PdoDirection::Receive,
                    number: 1,
                },
                0x200 + n,
                TRANSMISSION_EVENT,
                entries([
                    PdoEntry::new(object::CONTROLWORD, 0, 16),
                    PdoEntry::new(object::TARGET_VELOCITY, 0, 32),
                ]),
                2,
            ),
            tpdo1: PdoMapping::trusted(
                PdoId {
                    direction: PdoDirection::Transmit,
                    number: 1,
                },
                0x180 + n,
                TRANSMISSION_EVERY_SYNC,
                entries([
                    PdoEntry::new(object::STATUSWORD, 0, 16),
                    PdoEntry::new(object::POSITION_ACTUAL, 0, 32),
                ]),
                2,
            ),
            tpdo2: PdoMapping::trusted(
                PdoId {
                    direction: PdoDirection::Transmit,
                    number: 2,
                },
                0x280 + n,
                TRANSMISSION_EVERY_SYNC,
                entries([PdoEntry::new(object::VELOCITY_ACTUAL, 0, 32)]),
                1,
            ),
        }
    }

    /// Index of RPDO1's communication record (0x1400 + number - 1).
    pub const fn rpdo1_communication_index(&self) -> u16 {
        0x1400 + self.rpdo1.pdo().number.saturating_sub(1)
    }

    /// The RPDO frame carrying `controlword` and `target_velocity` (0x60FF units).
    ///
    /// Fails only if the configured RPDO maps an object other than 6040 / 60FF.
    pub fn command_frame(
        &self,
        controlword: u16,
        target_velocity: i32,
    ) -> Result<Frame, PdoPackError> {
        self.rpdo1.pack_with(|index, sub| match (index, sub) {
            (object::CONTROLWORD, 0) => Some(u64::from(controlword)),
            (object::TARGET_VELOCITY, 0) => Some(target_velocity as i64 as u64),
            _ => None,
        })
    }

    /// If `frame` is one of the TPDOs, updates `feedback` with the objects it maps and says
    /// which one it was; `Ok(None)` for any other COB-ID.
    pub fn decode_feedback(
        &self,
        frame: &Frame,
        feedback: &mut DriveFeedback,
    ) -> Result<Option<FeedbackSource>, PdoUnpackError> {
        let (mapping, source) = if frame.id() == self.tpdo1.cob_id() {
            (&self.tpdo1, FeedbackSource::Tpdo1)
        } else if frame.id() == self.tpdo2.cob_id() {
            (&self.tpdo2, FeedbackSource::Tpdo2)
        } else {
            return Ok(None);
        };
        let v = mapping.unpack(frame)?;
        if let Some(sw) = v.find(object::STATUSWORD, 0) {
            feedback.statusword = u16::try_from(sw).ok();
        }
        if let Some(p) = v.find_signed(object::POSITION_ACTUAL, 0) {
            feedback.position = i32::try_from(p).ok();
        }
        if let Some(s) = v.find_signed(object::VELOCITY_ACTUAL, 0) {
            feedback.velocity = i32::try_from(s).ok();
        }
        if let Some(m) = v.find_signed(object::MODES_OF_OPERATION_DISPLAY, 0) {
            feedback.mode_display = i8::try_from(m).ok();
        }
        Ok(Some(source))
    }

    /// Appends the SDO writes configuring the three PDOs on `node`.
    pub fn push_configuration(
        &self,
        node: NodeId,
        list: &mut SdoRequestList,
    ) -> Result<(), SdoListFull> {
        self.rpdo1.push_configuration(node, list)?;
        self.tpdo1.push_configuration(node, list)?;
        self.tpdo2.push_configuration(node, list)
    }
}

/// One drive's CANopen configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DriveConfig {
    /// The drive's node id.
    pub node: NodeId,
    /// Its PDO layout.
    pub pdos: DrivePdos,
    /// Heartbeat producer time written to 0x1017, milliseconds (0 disables: not advised,
    /// the master then cannot tell a dead drive from a quiet one).
    pub heartbeat_ms: u16,
    /// Mode of operation written to 0x6060; [`mode::PROFILE_VELOCITY`] by default.
    pub mode: i8,
}

/// An invalid [`DriveConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveConfigError {
    /// The start-up list does not fit an [`SdoRequestList`].
    TooManyRequests(SdoListFull),
}

impl fmt::Display for DriveConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DriveConfigError::TooManyRequests(e) => write!(f, "drive start-up: {e}"),
        }
    }
}

impl core::error::Error for DriveConfigError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            DriveConfigError::TooManyRequests(e) => Some(e),
        }
    }
}

impl DriveConfig {
    /// The defaults for `node`: default PDOs, heartbeat every [`DEFAULT_HEARTBEAT_MS`],
    /// profile velocity mode.
    pub const fn new(node: NodeId) -> Self {
        DriveConfig {
            node,
            pdos: DrivePdos::default_for(node),
            heartbeat_ms: DEFAULT_HEARTBEAT_MS,
            mode: mode::PROFILE_VELOCITY,
        }
    }

    /// The heartbeat period, seconds (for [`crate::nmt::HeartbeatMonitor::new`]).
    pub fn heartbeat_period_s(&self) -> f64 {
        f64::from(self.heartbeat_ms) / 1000.0
    }

    /// The SDO writes to run while the node is pre-operational, in order:
    ///
    /// 1. 0x1017 heartbeat producer time (ms, u16), so liveness is known early;
    /// 2. the three PDOs (see [`PdoMapping::push_configuration`]);
    /// 3. 0x60FF target velocity = 0, so nothing moves when the drive is enabled;
    /// 4. 0x6060 modes of operation (i8), 3 = profile velocity.
    ///
    /// Then send [`DriveConfig::nmt_start`] and drive the state machine with
    /// [`crate::cia402::DriveMaster`].
    pub fn startup_requests(&self) -> Result<SdoRequestList, DriveConfigError> {
        let mut list = SdoRequestList::new();
        let node = self.node;
        let push =
            |list: &mut SdoRequestList, r| list.push(r).map_err(DriveConfigError::TooManyRequests);
        push(
            &mut list,
            SdoRequest::download(
                node,
                HEARTBEAT_PRODUCER_TIME,
                0,
                SdoData::from_u16(self.heartbeat_ms),
            ),
        )?;
        self.pdos
            .push_configuration(node, &mut list)
            .map_err(DriveConfigError::TooManyRequests)?;
        push(
            &mut list,
            SdoRequest::download(node, object::TARGET_VELOCITY, 0, SdoData::from_i32(0)),
        )?;
        push(
            &mut list,
            SdoRequest::download(
                node,
                object::MODES_OF_OPERATION,
                0,
                SdoData::from_i8(self.mode),
            ),
        )?;
        Ok(list)
    }

    /// NMT "start remote node" for this drive (after the start-up SDOs): PDOs begin.
    pub const fn nmt_start(&self) -> NmtCommand {
        NmtCommand::start(self.node)
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    #[test]
    fn test_default_mappings_are_valid() {
        for node in [1u8, 2, 127] {
            let p = DrivePdos::default_for(n(node));
            for m in [p.rpdo1, p.tpdo1, p.tpdo2] {
                let again = PdoMapping::new(
                    m.pdo().direction,
                    m.pdo().number,
                    m.cob_id(),
                    m.transmission_type(),
                    m.entries(),
                )
                .unwrap();
                assert_eq!(again, m);
                assert_eq!(
                    PdoMapping::default_cob_id(m.pdo().direction, m.pdo().number, n(node)),
                    Some(m.cob_id())
                );
            }
            assert_eq!(p.rpdo1.byte_len(), 6);
            assert_eq!(p.tpdo1.byte_len(), 6);
            assert_eq!(p.tpdo2.byte_len(), 4);
        }
    }

    // RPDO1 of node 1: enable operation + target velocity 1000: `201#0F00E8030000`.
    #[test]
    fn test_command_frame() {
        let p = DrivePdos::default_for(n(1));
        assert_eq!(
            p.command_frame(0x000F, 1000).unwrap().to_string(),
            "201#0F00E8030000"
        );
        assert_eq!(
            p.command_frame(0x010F, -1).unwrap().to_string(),
            "201#0F01FFFFFFFF"
        );
        assert_eq!(
            p.command_frame(0x0006, i32::MIN).unwrap().to_string(),
            "201#060000000080"
        );
        // A remapped RPDO with an object the command does not know fails loudly.
        let odd = DrivePdos {
            rpdo1: PdoMapping::new(
                PdoDirection::Receive,
                1,
                0x201,
                255,
                &[PdoEntry::new(0x6040, 0, 16), PdoEntry::new(0x607A, 0, 32)],
            )
            .unwrap(),
            ..p
        };
        assert!(matches!(
            odd.command_frame(0x0F, 0),
            Err(PdoPackError::MissingObject { .. })
        ));
    }

    // TPDO1 of node 1: statusword 0x0637, position -2: `181#3706FEFFFFFF`;
    // TPDO2: velocity 81920: `281#00400100`.
    #[test]
    fn test_decode_feedback() {
        let p = DrivePdos::default_for(n(1));
        let mut fb = DriveFeedback::default();
        let t1 = Frame::new(0x181, &[0x37, 0x06, 0xFE, 0xFF, 0xFF, 0xFF]).unwrap();
        assert_eq!(
            p.decode_feedback(&t1, &mut fb),
            Ok(Some(FeedbackSource::Tpdo1))
        );
        assert_eq!(fb.statusword, Some(0x0637));
        assert_eq!(fb.position, Some(-2));
        assert_eq!(fb.velocity, None);
        let t2 = Frame::new(0x281, &[0x00, 0x40, 0x01, 0x00]).unwrap();
        assert_eq!(
            p.decode_feedback(&t2, &mut fb),
            Ok(Some(FeedbackSource::Tpdo2))
        );
        assert_eq!(fb.velocity, Some(81920));
        assert_eq!(
            p.decode_feedback(&Frame::new(0x182, &[0; 6]).unwrap(), &mut fb),
            Ok(None)
        );
        assert!(
            p.decode_feedback(&Frame::new(0x181, &[0x37]).unwrap(), &mut fb)
                .is_err()
        );
        assert_eq!(fb.statusword, Some(0x0637));
    }

    #[test]
    fn test_startup_requests() {
        let cfg = DriveConfig::new(n(1));
        let list = cfg.startup_requests().unwrap();
        let frames: Vec<String> = list
            .as_slice()
            .iter()
            .map(|r| r.emit().to_string())
            .collect();
        // 1 heartbeat + (7 + 7 + 6) PDO writes + target velocity + mode.
        assert_eq!(frames.len(), 23);
        assert_eq!(frames[0], "601#2B17100064000000"); // 0x1017 = 100 ms
        assert_eq!(frames[1], "601#2300140101020080"); // RPDO1 disabled
        assert_eq!(frames[8], "601#2300180181010080"); // TPDO1 disabled
        assert_eq!(frames[9], "601#2F00180201000000"); // TPDO1 every SYNC
        assert_eq!(frames[11], "601#23001A0110004160"); // 0x1A00 sub 1 = 0x60410010
        assert_eq!(frames[12], "601#23001A0220006460"); // 0x1A00 sub 2 = 0x60640020
        assert_eq!(frames[15], "601#2301180181020080"); // TPDO2 disabled
        assert_eq!(frames[18], "601#23011A0120006C60"); // 0x1A01 sub 1 = 0x606C0020
        assert_eq!(frames[20], "601#2301180181020000"); // TPDO2 enabled
        assert_eq!(frames[21], "601#23FF600000000000"); // 0x60FF = 0
        assert_eq!(frames[22], "601#2F60600003000000"); // 0x6060 = 3 (PROTOCOLS.md)
        assert_eq!(cfg.nmt_start().emit().to_string(), "000#0101");
        assert!((cfg.heartbeat_period_s() - 0.1).abs() < 1e-12);
    }

    // The paper's vehicle's ramps (8 rad/s^2 = 104304 counts/s^2 = 0x00019770) on node 2:
    // expedited downloads of 4 bytes (0x23) and of 2 bytes for the option code (0x2B).
    #[test]
    fn test_braking_requests() {
        let b = Braking {
            profile_acceleration: 104_304,
            profile_deceleration: 104_304,
            quick_stop_deceleration: 0x0102_0304,
            quick_stop_option: crate::cia402::quick_stop_option::QUICK_STOP_RAMP_STAY,
        };
        let list = b.requests(n(2)).unwrap();
        let frames: Vec<String> = list
            .as_slice()
            .iter()
            .map(|r| r.emit().to_string())
            .collect();
        assert_eq!(
            frames,
            [
                "602#2383600070970100",
                "602#2384600070970100",
                "602#2385600004030201",
                "602#2B5A600006000000",
            ]
        );
        let objects: Vec<_> = list
            .as_slice()
            .iter()
            .map(|r| BrakeObject::of(r.index, r.subindex))
            .collect();
        assert_eq!(
            objects,
            [
                Some(BrakeObject::ProfileAcceleration),
                Some(BrakeObject::ProfileDeceleration),
                Some(BrakeObject::QuickStopDeceleration),
                Some(BrakeObject::QuickStopOption),
            ]
        );
        assert_eq!(BrakeObject::of(0x6084, 1), None);
        assert_eq!(BrakeObject::of(0x60FF, 0), None);
        assert_eq!(
            BrakeObject::ProfileDeceleration.name(),
            "0x6084 (profile deceleration)"
        );
    }
}
