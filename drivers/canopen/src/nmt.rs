//! NMT commands, heartbeat / boot-up messages, and the master's heartbeat consumer.
//!
//! - NMT command, COB-ID 0x000, DLC 2: `[command, node]`, node 0 addresses every node.
//! - Heartbeat, COB-ID 0x700 + node, DLC 1: the node's NMT state; 0x00 is the boot-up
//!   message a node sends once after it (re)starts.
//!
//! [`HeartbeatMonitor`] is the consumer side as a pure struct: feed it every heartbeat with
//! its receive time and ask it, with the current time, whether the node is still alive.

use core::fmt;

use crate::cob::{HEARTBEAT_BASE, NMT_COB_ID, NodeId};
use crate::frame::Frame;

/// NMT command specifier (byte 0 of an NMT command).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum NmtCommandSpecifier {
    /// 0x01: start remote node (enter Operational; PDOs flow).
    Start = 0x01,
    /// 0x02: stop remote node (enter Stopped; only NMT and heartbeat).
    Stop = 0x02,
    /// 0x80: enter Pre-operational (SDO, no PDO).
    EnterPreOperational = 0x80,
    /// 0x81: reset node (application and communication).
    ResetNode = 0x81,
    /// 0x82: reset communication.
    ResetCommunication = 0x82,
}

impl NmtCommandSpecifier {
    /// The specifier for a command byte, `None` for an unknown byte.
    pub const fn from_byte(b: u8) -> Option<Self> {
        match b {
            0x01 => Some(Self::Start),
            0x02 => Some(Self::Stop),
            0x80 => Some(Self::EnterPreOperational),
            0x81 => Some(Self::ResetNode),
            0x82 => Some(Self::ResetCommunication),
            _ => None,
        }
    }

    /// The command byte.
    pub const fn byte(self) -> u8 {
        self as u8
    }

    /// Human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Stop => "stop",
            Self::EnterPreOperational => "enter pre-operational",
            Self::ResetNode => "reset node",
            Self::ResetCommunication => "reset communication",
        }
    }
}

/// Which node(s) an NMT command addresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtTarget {
    /// Node byte 0: every node on the bus.
    All,
    /// One node.
    Node(NodeId),
}

impl NmtTarget {
    /// The node byte of the command.
    pub const fn byte(self) -> u8 {
        match self {
            NmtTarget::All => 0,
            NmtTarget::Node(n) => n.get(),
        }
    }

    /// `true` if a node with id `node` must obey the command.
    pub fn addresses(self, node: NodeId) -> bool {
        match self {
            NmtTarget::All => true,
            NmtTarget::Node(n) => n == node,
        }
    }
}

/// An NMT command, COB-ID 0x000.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NmtCommand {
    /// What to do.
    pub command: NmtCommandSpecifier,
    /// To whom.
    pub target: NmtTarget,
}

/// Why a frame is not a valid NMT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtError {
    /// The identifier is not 0x000.
    WrongCobId {
        /// The identifier received.
        id: u16,
    },
    /// DLC is not 2.
    Length {
        /// The DLC received.
        len: u8,
    },
    /// Byte 0 is not one of 0x01, 0x02, 0x80, 0x81, 0x82.
    UnknownCommand {
        /// Byte 0.
        byte: u8,
    },
    /// Byte 1 (node) is above 127.
    BadNode {
        /// Byte 1.
        byte: u8,
    },
}

impl fmt::Display for NmtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NmtError::WrongCobId { id } => {
                write!(f, "NMT command: COB-ID 0x{id:03X}, want 0x000")
            }
            NmtError::Length { len } => write!(f, "NMT command: DLC {len}, want 2"),
            NmtError::UnknownCommand { byte } => write!(
                f,
                "NMT command: unknown command byte 0x{byte:02X} (byte 0; known: 01 02 80 81 82)"
            ),
            NmtError::BadNode { byte } => {
                write!(f, "NMT command: node byte {byte} (byte 1) is above 127")
            }
        }
    }
}

impl core::error::Error for NmtError {}

impl NmtCommand {
    /// A command.
    pub const fn new(command: NmtCommandSpecifier, target: NmtTarget) -> Self {
        NmtCommand { command, target }
    }

    /// "Start remote node" to one node.
    pub const fn start(node: NodeId) -> Self {
        Self::new(NmtCommandSpecifier::Start, NmtTarget::Node(node))
    }

    /// Parses an NMT command frame.
    pub fn parse(frame: &Frame) -> Result<Self, NmtError> {
        if frame.id() != NMT_COB_ID {
            return Err(NmtError::WrongCobId { id: frame.id() });
        }
        if frame.len() != 2 {
            return Err(NmtError::Length { len: frame.len() });
        }
        let [cmd, node, ..] = *frame.raw_data();
        let command =
            NmtCommandSpecifier::from_byte(cmd).ok_or(NmtError::UnknownCommand { byte: cmd })?;
        let target = match node {
            0 => NmtTarget::All,
            b => NmtTarget::Node(NodeId::new(b).map_err(|_| NmtError::BadNode { byte: b })?),
        };
        Ok(NmtCommand { command, target })
    }

    /// The frame of this command.
    pub fn emit(&self) -> Frame {
        Frame::from_raw(
            NMT_COB_ID,
            2,
            [self.command.byte(), self.target.byte(), 0, 0, 0, 0, 0, 0],
        )
    }
}

pub use agv_ipc_types::NmtState;

/// A heartbeat (or boot-up) message, COB-ID 0x700 + node, DLC 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Heartbeat {
    /// The producing node.
    pub node: NodeId,
    /// Its NMT state.
    pub state: NmtState,
}

/// Why a frame is not a valid heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatError {
    /// The identifier is not in 0x701..=0x77F.
    WrongCobId {
        /// The identifier received.
        id: u16,
    },
    /// DLC is not 1 (a node-guarding remote request/reply is not supported).
    Length {
        /// The producing node.
        node: NodeId,
        /// The DLC received.
        len: u8,
    },
    /// Byte 0 is not 00, 04, 05 or 7F.
    UnknownState {
        /// The producing node.
        node: NodeId,
        /// Byte 0.
        byte: u8,
    },
}

impl fmt::Display for HeartbeatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeartbeatError::WrongCobId { id } => {
                write!(f, "heartbeat: COB-ID 0x{id:03X}, want 0x701..=0x77F")
            }
            HeartbeatError::Length { node, len } => {
                write!(f, "heartbeat from node {node}: DLC {len}, want 1")
            }
            HeartbeatError::UnknownState { node, byte } => write!(
                f,
                "heartbeat from node {node}: unknown state byte 0x{byte:02X} \
                 (known: 00 boot-up, 04 stopped, 05 operational, 7F pre-operational)"
            ),
        }
    }
}

impl core::error::Error for HeartbeatError {}

impl Heartbeat {
    /// Parses a heartbeat / boot-up frame.
    pub fn parse(frame: &Frame) -> Result<Self, HeartbeatError> {
        let id = frame.id();
        let node = id
            .checked_sub(HEARTBEAT_BASE)
            .filter(|n| *n <= 0x7F)
            .and_then(|n| NodeId::new(n as u8).ok())
            .ok_or(HeartbeatError::WrongCobId { id })?;
        if frame.len() != 1 {
            return Err(HeartbeatError::Length {
                node,
                len: frame.len(),
            });
        }
        let byte = frame.raw_data()[0];
        let state = NmtState::from_byte(byte).ok_or(HeartbeatError::UnknownState { node, byte })?;
        Ok(Heartbeat { node, state })
    }

    /// The frame of this heartbeat.
    pub fn emit(&self) -> Frame {
        Frame::from_raw(
            HEARTBEAT_BASE + self.node.offset(),
            1,
            [self.state.byte(), 0, 0, 0, 0, 0, 0, 0],
        )
    }
}

/// Default number of heartbeat periods without a heartbeat before a node counts as silent.
pub const DEFAULT_SILENCE_FACTOR: f64 = 3.0;

/// Liveness of a node, as judged by [`HeartbeatMonitor::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Liveness {
    /// A heartbeat arrived within the deadline.
    Alive,
    /// No heartbeat for longer than the deadline.
    Silent {
        /// Receive time of the last heartbeat, in seconds (same clock as `now_s`).
        since_s: f64,
    },
    /// No heartbeat has been received yet.
    NeverHeard,
}

/// What a received heartbeat changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatEvent {
    /// Same NMT state as the previous heartbeat.
    Unchanged,
    /// First heartbeat, or the NMT state changed. A change `to: NmtState::BootUp` means the
    /// node restarted and lost its configuration: run the start-up SDOs again.
    Changed {
        /// Previous state, `None` for the first heartbeat.
        from: Option<NmtState>,
        /// New state.
        to: NmtState,
    },
}

/// An invalid [`HeartbeatMonitor`] configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeartbeatConfigError {
    /// The period is not a finite number of seconds above zero.
    Period {
        /// The period given, in seconds.
        period_s: f64,
    },
    /// The silence factor is not a finite number of periods of at least 1.
    Factor {
        /// The factor given.
        factor: f64,
    },
}

impl fmt::Display for HeartbeatConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeartbeatConfigError::Period { period_s } => write!(
                f,
                "heartbeat monitor: period {period_s} s must be a finite number above 0"
            ),
            HeartbeatConfigError::Factor { factor } => write!(
                f,
                "heartbeat monitor: silence factor {factor} must be a finite number of at least 1 period"
            ),
        }
    }
}

impl core::error::Error for HeartbeatConfigError {}

/// Heartbeat consumer for one node: pure, time is an argument.
///
/// A node is [`Liveness::Silent`] when more than `factor * period_s` (default 3 periods) has
/// passed since its last heartbeat. Times are seconds on any monotonic clock; a time that
/// goes backwards counts as no time passed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeartbeatMonitor {
    period_s: f64,
    factor: f64,
    last_s: Option<f64>,
    state: Option<NmtState>,
}

impl HeartbeatMonitor {
    /// A monitor expecting one heartbeat every `period_s` seconds (the node's 0x1017
    /// producer time), silent after [`DEFAULT_SILENCE_FACTOR`] periods.
    pub fn new(period_s: f64) -> Result<Self, HeartbeatConfigError> {
        Self::with_factor(period_s, DEFAULT_SILENCE_FACTOR)
    }

    /// A monitor that declares silence after `factor` periods (at least 1).
    pub fn with_factor(period_s: f64, factor: f64) -> Result<Self, HeartbeatConfigError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(HeartbeatConfigError::Period { period_s });
        }
        if !(factor.is_finite() && factor >= 1.0) {
            return Err(HeartbeatConfigError::Factor { factor });
        }
        Ok(HeartbeatMonitor {
            period_s,
            factor,
            last_s: None,
            state: None,
        })
    }

    /// Records a heartbeat received at `now_s`.
    pub fn on_heartbeat(&mut self, now_s: f64, state: NmtState) -> HeartbeatEvent {
        // A NaN receive time would make the node look alive forever; keep the previous one.
        if !now_s.is_nan() {
            self.last_s = Some(now_s);
        }
        let from = self.state.replace(state);
        if from == Some(state) {
            HeartbeatEvent::Unchanged
        } else {
            HeartbeatEvent::Changed { from, to: state }
        }
    }

    /// Liveness at `now_s`.
    pub fn check(&self, now_s: f64) -> Liveness {
        match self.last_s {
            None => Liveness::NeverHeard,
            Some(last) => {
                if crate::time::exceeds(now_s - last, self.deadline_s()) {
                    Liveness::Silent { since_s: last }
                } else {
                    Liveness::Alive
                }
            }
        }
    }

    /// Seconds without heartbeat after which the node is silent.
    pub fn deadline_s(&self) -> f64 {
        self.period_s * self.factor
    }

    /// NMT state from the last heartbeat, `None` before the first one.
    pub fn state(&self) -> Option<NmtState> {
        self.state
    }

    /// Receive time of the last heartbeat.
    pub fn last_heartbeat_s(&self) -> Option<f64> {
        self.last_s
    }

    /// Forgets every heartbeat (for example after resetting the node).
    pub fn reset(&mut self) {
        self.last_s = None;
        self.state = None;
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    // PROTOCOLS.md §3: `000#0101` start node 1.
    static START_NODE_1: [u8; 2] = [0x01, 0x01];

    #[test]
    fn test_nmt_parse() {
        let f = Frame::new(0x000, &START_NODE_1).unwrap();
        assert_eq!(NmtCommand::parse(&f), Ok(NmtCommand::start(n(1))));
        let all = Frame::new(0x000, &[0x81, 0x00]).unwrap();
        assert_eq!(
            NmtCommand::parse(&all),
            Ok(NmtCommand::new(
                NmtCommandSpecifier::ResetNode,
                NmtTarget::All
            ))
        );
    }

    #[test]
    fn test_nmt_emit() {
        let f = NmtCommand::start(n(1)).emit();
        assert_eq!(f.id(), 0x000);
        assert_eq!(f.data(), &START_NODE_1);
        assert_eq!(f.to_string(), "000#0101");
        let pre = NmtCommand::new(NmtCommandSpecifier::EnterPreOperational, NmtTarget::All);
        assert_eq!(pre.emit().to_string(), "000#8000");
        let rc = NmtCommand::new(
            NmtCommandSpecifier::ResetCommunication,
            NmtTarget::Node(n(2)),
        );
        assert_eq!(rc.emit().to_string(), "000#8202");
        let stop = NmtCommand::new(NmtCommandSpecifier::Stop, NmtTarget::Node(n(127)));
        assert_eq!(stop.emit().to_string(), "000#027F");
    }

    #[test]
    fn test_nmt_errors() {
        let f = |id, d: &[u8]| NmtCommand::parse(&Frame::new(id, d).unwrap());
        assert_eq!(f(0x001, &[1, 1]), Err(NmtError::WrongCobId { id: 1 }));
        assert_eq!(f(0, &[1]), Err(NmtError::Length { len: 1 }));
        assert_eq!(f(0, &[3, 1]), Err(NmtError::UnknownCommand { byte: 3 }));
        assert_eq!(f(0, &[1, 0x80]), Err(NmtError::BadNode { byte: 0x80 }));
        assert_eq!(
            NmtError::UnknownCommand { byte: 3 }.to_string(),
            "NMT command: unknown command byte 0x03 (byte 0; known: 01 02 80 81 82)"
        );
    }

    // PROTOCOLS.md §3 / brief: heartbeat boot-up `701#00`.
    #[test]
    fn test_heartbeat_parse_emit() {
        let boot = Frame::new(0x701, &[0x00]).unwrap();
        let hb = Heartbeat {
            node: n(1),
            state: NmtState::BootUp,
        };
        assert_eq!(Heartbeat::parse(&boot), Ok(hb));
        assert_eq!(hb.emit(), boot);
        assert_eq!(hb.emit().to_string(), "701#00");
        for (byte, state) in [
            (0x04, NmtState::Stopped),
            (0x05, NmtState::Operational),
            (0x7F, NmtState::PreOperational),
        ] {
            let f = Frame::new(0x77F, &[byte]).unwrap();
            let hb = Heartbeat {
                node: n(127),
                state,
            };
            assert_eq!(Heartbeat::parse(&f), Ok(hb));
            assert_eq!(hb.emit(), f);
        }
    }

    #[test]
    fn test_heartbeat_errors() {
        let f = |id, d: &[u8]| Heartbeat::parse(&Frame::new(id, d).unwrap());
        assert_eq!(
            f(0x700, &[0]),
            Err(HeartbeatError::WrongCobId { id: 0x700 })
        );
        assert_eq!(
            f(0x780, &[0]),
            Err(HeartbeatError::WrongCobId { id: 0x780 })
        );
        assert_eq!(
            f(0x181, &[0]),
            Err(HeartbeatError::WrongCobId { id: 0x181 })
        );
        assert_eq!(
            f(0x702, &[]),
            Err(HeartbeatError::Length { node: n(2), len: 0 })
        );
        assert_eq!(
            f(0x702, &[0x85]),
            Err(HeartbeatError::UnknownState {
                node: n(2),
                byte: 0x85
            })
        );
        assert_eq!(
            f(0x702, &[0x85]).unwrap_err().to_string(),
            "heartbeat from node 2: unknown state byte 0x85 \
             (known: 00 boot-up, 04 stopped, 05 operational, 7F pre-operational)"
        );
    }

    #[test]
    fn test_monitor_config() {
        assert!(HeartbeatMonitor::new(0.0).is_err());
        assert!(HeartbeatMonitor::new(f64::NAN).is_err());
        assert!(HeartbeatMonitor::new(f64::INFINITY).is_err());
        assert!(HeartbeatMonitor::with_factor(0.1, 0.5).is_err());
        assert!(HeartbeatMonitor::with_factor(0.1, f64::NAN).is_err());
        assert_eq!(
            HeartbeatMonitor::new(-1.0).unwrap_err().to_string(),
            "heartbeat monitor: period -1 s must be a finite number above 0"
        );
    }

    #[test]
    fn test_monitor_timing() {
        // 100 ms producer time, silent after 3 periods = 300 ms.
        let mut m = HeartbeatMonitor::new(0.1).unwrap();
        assert_eq!(m.check(0.0), Liveness::NeverHeard);
        assert_eq!(
            m.on_heartbeat(1.0, NmtState::BootUp),
            HeartbeatEvent::Changed {
                from: None,
                to: NmtState::BootUp
            }
        );
        assert_eq!(m.check(1.0), Liveness::Alive);
        assert_eq!(m.check(1.299), Liveness::Alive);
        assert_eq!(m.check(1.301), Liveness::Silent { since_s: 1.0 });
        assert_eq!(
            m.on_heartbeat(1.35, NmtState::PreOperational),
            HeartbeatEvent::Changed {
                from: Some(NmtState::BootUp),
                to: NmtState::PreOperational
            }
        );
        assert_eq!(m.check(1.6), Liveness::Alive);
        assert_eq!(
            m.on_heartbeat(1.45, NmtState::PreOperational),
            HeartbeatEvent::Unchanged
        );
        assert_eq!(m.check(1.749), Liveness::Alive);
        assert_eq!(m.check(1.76), Liveness::Silent { since_s: 1.45 });
        // Time going backwards is no time passed.
        assert_eq!(m.check(0.0), Liveness::Alive);
        // A NaN "now" must not look alive.
        assert_eq!(m.check(f64::NAN), Liveness::Silent { since_s: 1.45 });
        // A NaN receive time does not refresh the deadline.
        m.on_heartbeat(f64::NAN, NmtState::Operational);
        assert_eq!(m.check(1.76), Liveness::Silent { since_s: 1.45 });
        assert_eq!(m.state(), Some(NmtState::Operational));
        m.reset();
        assert_eq!(m.check(2.0), Liveness::NeverHeard);
    }

    #[test]
    fn test_monitor_custom_factor() {
        let mut m = HeartbeatMonitor::with_factor(0.05, 2.0).unwrap();
        m.on_heartbeat(10.0, NmtState::Operational);
        assert_eq!(m.check(10.1), Liveness::Alive);
        assert_eq!(m.check(10.11), Liveness::Silent { since_s: 10.0 });
    }
}
