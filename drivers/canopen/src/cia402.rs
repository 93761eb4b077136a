//! CiA 402 (drives and motion control) on the master side: object indices, the statusword
//! decoding, controlword commands, and [`DriveMaster`], the state machine that steers one
//! drive to the state the master wants.
//!
//! Statusword decoding (mask, value), from PROTOCOLS.md §3:
//!
//! | state | mask | value |
//! |---|---|---|
//! | not ready to switch on | 0x4F | 0x00 |
//! | switch on disabled | 0x4F | 0x40 |
//! | ready to switch on | 0x6F | 0x21 |
//! | switched on | 0x6F | 0x23 |
//! | operation enabled | 0x6F | 0x27 |
//! | quick stop active | 0x6F | 0x07 |
//! | fault reaction active | 0x4F | 0x0F |
//! | fault | 0x4F | 0x08 |
//!
//! The power state machine (CiA 402 transition numbers in brackets) that [`DriveMaster`]
//! walks to reach Operation Enabled:
//!
//! ```text
//! Not ready to switch on --(1, automatic)--> Switch on disabled
//! Fault --fault reset: 0x00 then 0x80 (15)--> Switch on disabled
//! Switch on disabled --shutdown 0x06 (2)--> Ready to switch on
//! Ready to switch on --switch on 0x07 (3)--> Switched on
//! Switched on --enable operation 0x0F (4)--> Operation enabled
//! Quick stop active --disable voltage 0x00 (12)--> Switch on disabled
//! Fault reaction active --(14, automatic)--> Fault
//! ```

use core::fmt;

use crate::cob::NodeId;

/// Object indices used on the drives.
pub mod object {
    /// 0x6040 controlword, UNSIGNED16.
    pub const CONTROLWORD: u16 = 0x6040;
    /// 0x6041 statusword, UNSIGNED16.
    pub const STATUSWORD: u16 = 0x6041;
    /// 0x605A quick stop option code, INTEGER16.
    pub const QUICK_STOP_OPTION_CODE: u16 = 0x605A;
    /// 0x6060 modes of operation, INTEGER8.
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    /// 0x6061 modes of operation display, INTEGER8.
    pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
    /// 0x6064 position actual value, INTEGER32 (position units; encoder counts unless the
    /// drive's factor group says otherwise).
    pub const POSITION_ACTUAL: u16 = 0x6064;
    /// 0x606C velocity actual value, INTEGER32 (velocity units, drive specific).
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    /// 0x60FF target velocity, INTEGER32 (velocity units, drive specific).
    pub const TARGET_VELOCITY: u16 = 0x60FF;
    /// 0x6083 profile acceleration, UNSIGNED32 (acceleration units: velocity units per
    /// second unless the drive says otherwise): the ramp toward a faster target.
    pub const PROFILE_ACCELERATION: u16 = 0x6083;
    /// 0x6084 profile deceleration, UNSIGNED32: the ramp toward a slower target (a target
    /// velocity 0 brakes at this rate).
    pub const PROFILE_DECELERATION: u16 = 0x6084;
    /// 0x6085 quick stop deceleration, UNSIGNED32: the ramp of a quick stop (controlword
    /// 0x0002) with quick stop option code 2 or 6.
    pub const QUICK_STOP_DECELERATION: u16 = 0x6085;
}

/// Values of 0x605A quick stop option code (CiA 402, INTEGER16).
pub mod quick_stop_option {
    /// 0: disable the drive function (the motor coasts).
    pub const DISABLE: i16 = 0;
    /// 1: slow down on the slow-down ramp (0x6084), then Switch On Disabled.
    pub const SLOW_DOWN_RAMP: i16 = 1;
    /// 2: slow down on the quick stop ramp (0x6085), then Switch On Disabled.
    pub const QUICK_STOP_RAMP: i16 = 2;
    /// 5: slow down on the slow-down ramp (0x6084) and stay in Quick Stop Active.
    pub const SLOW_DOWN_RAMP_STAY: i16 = 5;
    /// 6: slow down on the quick stop ramp (0x6085) and stay in Quick Stop Active (the
    /// power stage keeps holding the motor at rest).
    pub const QUICK_STOP_RAMP_STAY: i16 = 6;
}

/// Modes of operation (values of 0x6060 / 0x6061).
pub mod mode {
    /// 1: profile position.
    pub const PROFILE_POSITION: i8 = 1;
    /// 2: velocity (VL).
    pub const VELOCITY: i8 = 2;
    /// 3: profile velocity. The mode this stack uses.
    pub const PROFILE_VELOCITY: i8 = 3;
    /// 6: homing.
    pub const HOMING: i8 = 6;
    /// 8: cyclic synchronous position.
    pub const CYCLIC_SYNC_POSITION: i8 = 8;
    /// 9: cyclic synchronous velocity.
    pub const CYCLIC_SYNC_VELOCITY: i8 = 9;
    /// 10: cyclic synchronous torque.
    pub const CYCLIC_SYNC_TORQUE: i8 = 10;
}

/// Controlword values and bits.
pub mod controlword {
    /// 0x0006 shutdown (transitions 2, 6, 8).
    pub const SHUTDOWN: u16 = 0x0006;
    /// 0x0007 switch on (transition 3); the same word is "disable operation" (5).
    pub const SWITCH_ON: u16 = 0x0007;
    /// 0x000F enable operation (transitions 4, 16).
    pub const ENABLE_OPERATION: u16 = 0x000F;
    /// 0x0000 disable voltage (transitions 7, 9, 10, 12).
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    /// 0x0002 quick stop (transitions 7, 10, 11).
    pub const QUICK_STOP: u16 = 0x0002;
    /// 0x0080 fault reset (transition 15) on the rising edge of this bit: send 0x0000, then
    /// 0x0080.
    pub const FAULT_RESET: u16 = 0x0080;
    /// Bit 8, halt: in profile velocity mode the drive decelerates to zero and holds, staying
    /// in Operation Enabled.
    pub const HALT: u16 = 0x0100;
}

/// Statusword bits beyond the state bits.
pub mod statusword {
    /// Bit 4: voltage enabled.
    pub const VOLTAGE_ENABLED: u16 = 0x0010;
    /// Bit 7: warning.
    pub const WARNING: u16 = 0x0080;
    /// Bit 9: remote; when clear the drive is under local control and ignores the CAN
    /// controlword.
    pub const REMOTE: u16 = 0x0200;
    /// Bit 10: target reached (in profile velocity: velocity reached, or halted).
    pub const TARGET_REACHED: u16 = 0x0400;
    /// Bit 11: internal limit active.
    pub const INTERNAL_LIMIT: u16 = 0x0800;
}

pub use agv_ipc_types::Cia402State;

/// A controlword command of the CiA 402 power state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// 0x0006.
    Shutdown,
    /// 0x0007.
    SwitchOn,
    /// 0x000F.
    EnableOperation,
    /// 0x0007 from Operation Enabled (transition 5).
    DisableOperation,
    /// 0x0000.
    DisableVoltage,
    /// 0x0002.
    QuickStop,
    /// 0x0080 after 0x0000 (rising edge of bit 7).
    FaultReset,
}

impl Command {
    /// The controlword (for [`Command::FaultReset`], its high phase 0x0080).
    pub const fn controlword(self) -> u16 {
        match self {
            Self::Shutdown => controlword::SHUTDOWN,
            Self::SwitchOn | Self::DisableOperation => controlword::SWITCH_ON,
            Self::EnableOperation => controlword::ENABLE_OPERATION,
            Self::DisableVoltage => controlword::DISABLE_VOLTAGE,
            Self::QuickStop => controlword::QUICK_STOP,
            Self::FaultReset => controlword::FAULT_RESET,
        }
    }

    /// Human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Shutdown => "shutdown",
            Self::SwitchOn => "switch on",
            Self::EnableOperation => "enable operation",
            Self::DisableOperation => "disable operation",
            Self::DisableVoltage => "disable voltage",
            Self::QuickStop => "quick stop",
            Self::FaultReset => "fault reset",
        }
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the master wants a drive to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum DriveTarget {
    /// Power stage off, ready to be enabled again quickly: reach Ready To Switch On
    /// (resetting a fault on the way; no torque is applied in any state of that path).
    #[default]
    Stopped,
    /// Reach and hold Operation Enabled, from any state (faults are reset).
    Operational,
    /// Quick stop: from Operation Enabled the drive brakes on its quick stop ramp. Reached
    /// in any state other than Operation Enabled; faults are not reset.
    QuickStop,
}

impl DriveTarget {
    /// Human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Stopped => "stopped (ready to switch on)",
            Self::Operational => "operation enabled",
            Self::QuickStop => "quick stop",
        }
    }

    /// `true` if a drive in `state` has reached this target.
    pub const fn is_reached_in(self, state: Cia402State) -> bool {
        match self {
            Self::Stopped => matches!(state, Cia402State::ReadyToSwitchOn),
            Self::Operational => matches!(state, Cia402State::OperationEnabled),
            Self::QuickStop => {
                !matches!(state, Cia402State::OperationEnabled | Cia402State::Unknown)
            }
        }
    }
}

/// How [`DriveMaster`] leaves Quick Stop Active when the target is Operational again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum QuickStopExit {
    /// Disable voltage (transition 12) to Switch On Disabled, then the normal climb. Works
    /// with every quick stop option code; the motor is de-energised in between.
    #[default]
    ViaDisableVoltage,
    /// Enable operation directly (transition 16). Only drives with quick stop option code
    /// 5 to 8 support it.
    EnableOperation,
}

/// Timing of [`DriveMaster`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveMasterConfig {
    /// Seconds the drive may stay in one state (other than the target) before
    /// [`DriveStatus::Stuck`] is reported. Default 0.5 s.
    pub transition_timeout_s: f64,
    /// Seconds the fault reset bit is held high before it is dropped to try another rising
    /// edge, while the drive stays in Fault. Default 0.1 s.
    pub fault_reset_hold_s: f64,
    /// How Quick Stop Active is left.
    pub quick_stop_exit: QuickStopExit,
}

impl Default for DriveMasterConfig {
    fn default() -> Self {
        DriveMasterConfig {
            transition_timeout_s: 0.5,
            fault_reset_hold_s: 0.1,
            quick_stop_exit: QuickStopExit::ViaDisableVoltage,
        }
    }
}

/// The drive stayed in one state too long while the master was commanding it out of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionTimeout {
    /// The drive.
    pub node: NodeId,
    /// What the master wants.
    pub target: DriveTarget,
    /// The state it is stuck in.
    pub state: Cia402State,
    /// Its last statusword.
    pub statusword: u16,
    /// The command being sent.
    pub command: Command,
    /// The controlword last sent.
    pub controlword: u16,
    /// Seconds in that state so far.
    pub stuck_s: f64,
}

/// `drive node 1: stuck in fault for 0.62 s while sending fault reset (controlword 0x0080),
/// target operation enabled, statusword 0x0208`
impl fmt::Display for TransitionTimeout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "drive node {}: stuck in {} for {:.2} s while sending {} (controlword 0x{:04X}), \
             target {}, statusword 0x{:04X}",
            self.node,
            self.state,
            self.stuck_s,
            self.command,
            self.controlword,
            self.target.name(),
            self.statusword
        )?;
        if self.statusword & statusword::REMOTE == 0 {
            f.write_str(" (bit 9 'remote' is clear: the drive may be under local control)")?;
        }
        Ok(())
    }
}

impl core::error::Error for TransitionTimeout {}

/// Where a [`DriveMaster`] stands after its last controlword.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveStatus {
    /// No statusword yet.
    Idle,
    /// The drive is in the target state; the master holds it there.
    Reached,
    /// On the way: the drive is in `state`, the master sends `command`.
    InProgress {
        /// Current state.
        state: Cia402State,
        /// Command being sent.
        command: Command,
    },
    /// The drive did not leave a state within the timeout. The master keeps commanding (a
    /// drive whose fault clears, or that is switched back to remote, still comes up).
    Stuck(TransitionTimeout),
}

/// Master-side state machine for one CiA 402 drive.
///
/// Call [`DriveMaster::next_controlword`] once per control cycle with the latest
/// statusword (from the TPDO) and send the returned controlword (in the RPDO). It steers the
/// drive from any state to the [`DriveTarget`], one transition per call, and reports a drive
/// that stays in a state longer than [`DriveMasterConfig::transition_timeout_s`].
/// Pure: time is an argument (seconds, any monotonic clock).
///
/// The velocity sent along with the controlword is the caller's business; send 0 whenever the
/// status is not [`DriveStatus::Reached`] with target Operational.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveMaster {
    node: NodeId,
    config: DriveMasterConfig,
    target: DriveTarget,
    halt: bool,
    state: Cia402State,
    statusword: u16,
    since_s: Option<f64>,
    last_word: Option<u16>,
    fault_reset_high_since_s: Option<f64>,
    status: DriveStatus,
}

impl DriveMaster {
    /// A master for drive `node`, target [`DriveTarget::Stopped`].
    pub const fn new(node: NodeId, config: DriveMasterConfig) -> Self {
        DriveMaster {
            node,
            config,
            target: DriveTarget::Stopped,
            halt: false,
            state: Cia402State::Unknown,
            statusword: 0,
            since_s: None,
            last_word: None,
            fault_reset_high_since_s: None,
            status: DriveStatus::Idle,
        }
    }

    /// The drive's node id.
    pub const fn node(&self) -> NodeId {
        self.node
    }

    /// Sets what the drive should do; takes effect at the next controlword.
    pub fn set_target(&mut self, target: DriveTarget) {
        if target != self.target {
            self.target = target;
            // Restart the transition timer at the next call.
            self.since_s = None;
        }
    }

    /// The current target.
    pub const fn target(&self) -> DriveTarget {
        self.target
    }

    /// Sets the halt bit (bit 8) of the enable-operation controlword.
    pub fn set_halt(&mut self, halt: bool) {
        self.halt = halt;
    }

    /// The state decoded from the last statusword.
    pub const fn state(&self) -> Cia402State {
        self.state
    }

    /// The last statusword.
    pub const fn statusword(&self) -> u16 {
        self.statusword
    }

    /// Status after the last controlword.
    pub const fn status(&self) -> DriveStatus {
        self.status
    }

    /// The timeout, if the drive is stuck.
    pub const fn stuck(&self) -> Option<TransitionTimeout> {
        match self.status {
            DriveStatus::Stuck(t) => Some(t),
            _ => None,
        }
    }

    /// `true` if the drive is in the target state.
    pub const fn is_reached(&self) -> bool {
        matches!(self.status, DriveStatus::Reached)
    }

    /// The controlword last returned.
    pub const fn last_controlword(&self) -> Option<u16> {
        self.last_word
    }

    /// Forgets the drive's history (after a reboot of the node, for example).
    pub fn reset(&mut self) {
        *self = DriveMaster {
            target: self.target,
            halt: self.halt,
            ..DriveMaster::new(self.node, self.config)
        };
    }

    /// The controlword to send now, given the drive's latest statusword.
    pub fn next_controlword(&mut self, now_s: f64, statusword: u16) -> u16 {
        let state = Cia402State::from_statusword(statusword);
        self.statusword = statusword;
        if state != self.state || self.since_s.is_none() {
            self.state = state;
            self.since_s = Some(now_s);
        }
        let command = self.command_for(state);
        let word = match command {
            Command::FaultReset => self.fault_reset_word(now_s),
            Command::EnableOperation if self.halt => {
                Command::EnableOperation.controlword() | controlword::HALT
            }
            c => c.controlword(),
        };
        if command != Command::FaultReset {
            self.fault_reset_high_since_s = None;
        }
        self.last_word = Some(word);
        let stuck_s = now_s - self.since_s.unwrap_or(now_s);
        self.status = if self.target.is_reached_in(state) {
            DriveStatus::Reached
        } else if crate::time::exceeds(stuck_s, self.config.transition_timeout_s) {
            DriveStatus::Stuck(TransitionTimeout {
                node: self.node,
                target: self.target,
                state,
                statusword,
                command,
                controlword: word,
                stuck_s,
            })
        } else {
            DriveStatus::InProgress { state, command }
        };
        word
    }

    /// The command that moves a drive in `state` toward the target (or holds it there).
    fn command_for(&self, state: Cia402State) -> Command {
        use Cia402State as S;
        match self.target {
            // Quick stop in every state: transition 11 from Operation Enabled, 7 / 10 to
            // Switch On Disabled from Ready / Switched On; it holds Quick Stop Active and
            // leaves Fault, Switch On Disabled and the automatic states as they are.
            DriveTarget::QuickStop => Command::QuickStop,
            DriveTarget::Operational => match state {
                S::SwitchOnDisabled => Command::Shutdown,
                S::ReadyToSwitchOn => Command::SwitchOn,
                S::SwitchedOn | S::OperationEnabled => Command::EnableOperation,
                S::QuickStopActive => match self.config.quick_stop_exit {
                    QuickStopExit::ViaDisableVoltage => Command::DisableVoltage,
                    QuickStopExit::EnableOperation => Command::EnableOperation,
                },
                S::Fault => Command::FaultReset,
                S::NotReadyToSwitchOn | S::FaultReactionActive | S::Unknown => {
                    Command::DisableVoltage
                }
            },
            DriveTarget::Stopped => match state {
                S::SwitchOnDisabled | S::ReadyToSwitchOn | S::SwitchedOn | S::OperationEnabled => {
                    Command::Shutdown
                }
                S::Fault => Command::FaultReset,
                S::QuickStopActive
                | S::NotReadyToSwitchOn
                | S::FaultReactionActive
                | S::Unknown => Command::DisableVoltage,
            },
        }
    }

    /// The fault reset edge: 0x0000 first, then 0x0080 held for `fault_reset_hold_s`, then
    /// 0x0000 again for a new edge if the drive is still in Fault.
    fn fault_reset_word(&mut self, now_s: f64) -> u16 {
        match self.last_word {
            Some(w) if w & controlword::FAULT_RESET != 0 => {
                let since = *self.fault_reset_high_since_s.get_or_insert(now_s);
                if now_s - since >= self.config.fault_reset_hold_s {
                    self.fault_reset_high_since_s = None;
                    controlword::DISABLE_VOLTAGE
                } else {
                    controlword::FAULT_RESET
                }
            }
            Some(controlword::DISABLE_VOLTAGE) => {
                self.fault_reset_high_since_s = Some(now_s);
                controlword::FAULT_RESET
            }
            _ => controlword::DISABLE_VOLTAGE,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_statusword_table() {
        let cases = [
            (0x0000, Cia402State::NotReadyToSwitchOn),
            (0x0040, Cia402State::SwitchOnDisabled),
            (0x0250, Cia402State::SwitchOnDisabled),
            (0x0021, Cia402State::ReadyToSwitchOn),
            (0x0231, Cia402State::ReadyToSwitchOn),
            (0x0023, Cia402State::SwitchedOn),
            (0x0233, Cia402State::SwitchedOn),
            (0x0027, Cia402State::OperationEnabled),
            (0x0637, Cia402State::OperationEnabled),
            (0x0007, Cia402State::QuickStopActive),
            (0x0217, Cia402State::QuickStopActive),
            (0x000F, Cia402State::FaultReactionActive),
            (0x0008, Cia402State::Fault),
            (0x0218, Cia402State::Fault),
            (0x0001, Cia402State::Unknown),
            (0x0061, Cia402State::Unknown),
        ];
        for (sw, state) in cases {
            assert_eq!(Cia402State::from_statusword(sw), state, "0x{sw:04X}");
        }
    }

    #[test]
    fn test_every_statusword_decodes_to_one_state() {
        // The table's patterns are disjoint: at most one matches any statusword.
        let table: [(u16, u16, Cia402State); 8] = [
            (0x4F, 0x00, Cia402State::NotReadyToSwitchOn),
            (0x4F, 0x40, Cia402State::SwitchOnDisabled),
            (0x6F, 0x21, Cia402State::ReadyToSwitchOn),
            (0x6F, 0x23, Cia402State::SwitchedOn),
            (0x6F, 0x27, Cia402State::OperationEnabled),
            (0x6F, 0x07, Cia402State::QuickStopActive),
            (0x4F, 0x0F, Cia402State::FaultReactionActive),
            (0x4F, 0x08, Cia402State::Fault),
        ];
        for sw in 0..=u16::MAX {
            let matching: Vec<_> = table
                .iter()
                .filter(|(m, v, _)| sw & m == *v)
                .map(|(_, _, s)| *s)
                .collect();
            assert!(matching.len() <= 1, "0x{sw:04X}: {matching:?}");
            let want = matching.first().copied().unwrap_or(Cia402State::Unknown);
            assert_eq!(Cia402State::from_statusword(sw), want, "0x{sw:04X}");
        }
    }

    #[test]
    fn test_codes_match_ipc_types() {
        for s in Cia402State::ALL {
            assert_eq!(Cia402State::from_code(s.code()), Some(s));
        }
        assert_eq!(Cia402State::OperationEnabled.code(), 4);
        assert_eq!(Cia402State::Unknown.code(), 255);
        assert_eq!(Cia402State::from_code(8), None);
    }

    #[test]
    fn test_command_words() {
        assert_eq!(Command::Shutdown.controlword(), 0x06);
        assert_eq!(Command::SwitchOn.controlword(), 0x07);
        assert_eq!(Command::EnableOperation.controlword(), 0x0F);
        assert_eq!(Command::DisableVoltage.controlword(), 0x00);
        assert_eq!(Command::QuickStop.controlword(), 0x02);
        assert_eq!(Command::FaultReset.controlword(), 0x80);
        assert_eq!(controlword::HALT, 1 << 8);
    }

    #[test]
    fn test_timeout_display() {
        let t = TransitionTimeout {
            node: NodeId::new(1).unwrap(),
            target: DriveTarget::Operational,
            state: Cia402State::Fault,
            statusword: 0x0008,
            command: Command::FaultReset,
            controlword: 0x0080,
            stuck_s: 0.62,
        };
        assert_eq!(
            t.to_string(),
            "drive node 1: stuck in fault for 0.62 s while sending fault reset \
             (controlword 0x0080), target operation enabled, statusword 0x0008 \
             (bit 9 'remote' is clear: the drive may be under local control)"
        );
        let remote = TransitionTimeout {
            statusword: 0x0208,
            ..t
        };
        assert!(remote.to_string().ends_with("statusword 0x0208"));
    }
}
