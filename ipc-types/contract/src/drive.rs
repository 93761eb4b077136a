//! The drive states the samples carry, as CiA 402 and CiA 301 define them: one definition,
//! which the CANopen codec (`agv-canopen`) uses for its decoding.

use core::fmt;

/// State of a CiA 402 drive's power state machine, decoded from its statusword.
///
/// The discriminants are the codes the samples store (`WheelState::state`,
/// `DriveInfo::cia402_state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Cia402State {
    /// Not ready to switch on: the drive is initialising.
    NotReadyToSwitchOn = 0,
    /// Switch on disabled: power stage off; the state after a fault reset or disable voltage.
    SwitchOnDisabled = 1,
    /// Ready to switch on.
    ReadyToSwitchOn = 2,
    /// Switched on: power stage on, no torque.
    SwitchedOn = 3,
    /// Operation enabled: the drive follows its target.
    OperationEnabled = 4,
    /// Quick stop active: decelerating with the quick stop ramp, or holding after it.
    QuickStopActive = 5,
    /// Fault reaction active: the drive is reacting to a fault; Fault follows.
    FaultReactionActive = 6,
    /// Fault.
    Fault = 7,
    /// The statusword matches no state of the table.
    Unknown = 255,
}

impl Cia402State {
    /// Every state, in declaration order.
    pub const ALL: [Cia402State; 9] = [
        Self::NotReadyToSwitchOn,
        Self::SwitchOnDisabled,
        Self::ReadyToSwitchOn,
        Self::SwitchedOn,
        Self::OperationEnabled,
        Self::QuickStopActive,
        Self::FaultReactionActive,
        Self::Fault,
        Self::Unknown,
    ];

    /// Decodes a statusword with the mask/value table of CiA 402 (`agv_canopen::cia402`).
    pub const fn from_statusword(sw: u16) -> Self {
        match (sw & 0x4F, sw & 0x6F) {
            (0x00, _) => Self::NotReadyToSwitchOn,
            (0x40, _) => Self::SwitchOnDisabled,
            (_, 0x21) => Self::ReadyToSwitchOn,
            (_, 0x23) => Self::SwitchedOn,
            (_, 0x27) => Self::OperationEnabled,
            (_, 0x07) => Self::QuickStopActive,
            (0x0F, _) => Self::FaultReactionActive,
            (0x08, _) => Self::Fault,
            _ => Self::Unknown,
        }
    }

    /// The code stored in shared memory.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The state for a shared-memory code, `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0 => Self::NotReadyToSwitchOn,
            1 => Self::SwitchOnDisabled,
            2 => Self::ReadyToSwitchOn,
            3 => Self::SwitchedOn,
            4 => Self::OperationEnabled,
            5 => Self::QuickStopActive,
            6 => Self::FaultReactionActive,
            7 => Self::Fault,
            255 => Self::Unknown,
            _ => return None,
        })
    }

    /// Human-readable name, as CiA 402 writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::NotReadyToSwitchOn => "not ready to switch on",
            Self::SwitchOnDisabled => "switch on disabled",
            Self::ReadyToSwitchOn => "ready to switch on",
            Self::SwitchedOn => "switched on",
            Self::OperationEnabled => "operation enabled",
            Self::QuickStopActive => "quick stop active",
            Self::FaultReactionActive => "fault reaction active",
            Self::Fault => "fault",
            Self::Unknown => "unknown state",
        }
    }
}

impl fmt::Display for Cia402State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// NMT state of a node as reported in its heartbeat (CiA 301).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum NmtState {
    /// 0x00: boot-up message (the node just (re)started; it is now pre-operational).
    BootUp = 0x00,
    /// 0x04: stopped.
    Stopped = 0x04,
    /// 0x05: operational (PDOs flow).
    Operational = 0x05,
    /// 0x7F: pre-operational (SDO, no PDO).
    PreOperational = 0x7F,
}

impl NmtState {
    /// Every state, in declaration order.
    pub const ALL: [NmtState; 4] = [
        Self::BootUp,
        Self::Stopped,
        Self::Operational,
        Self::PreOperational,
    ];

    /// The state for a heartbeat byte, `None` for an unknown byte.
    pub const fn from_byte(b: u8) -> Option<Self> {
        match b {
            0x00 => Some(Self::BootUp),
            0x04 => Some(Self::Stopped),
            0x05 => Some(Self::Operational),
            0x7F => Some(Self::PreOperational),
            _ => None,
        }
    }

    /// The heartbeat byte, also the code the samples store (`DriveInfo::nmt_state`).
    pub const fn byte(self) -> u8 {
        self as u8
    }

    /// The state stored as `code`, `None` for [`NMT_NO_HEARTBEAT`] (no heartbeat yet) or a
    /// code this version does not know.
    pub const fn from_code(code: u8) -> Option<Self> {
        Self::from_byte(code)
    }

    /// The code stored in shared memory: the heartbeat byte.
    pub const fn code(self) -> u8 {
        self.byte()
    }

    /// Human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::BootUp => "boot-up",
            Self::Stopped => "stopped",
            Self::Operational => "operational",
            Self::PreOperational => "pre-operational",
        }
    }
}

impl fmt::Display for NmtState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The `nmt_state` code of a drive whose heartbeat has not been received yet (no NMT state
/// has this heartbeat byte).
pub const NMT_NO_HEARTBEAT: u8 = 0xFF;
