//! Classic CAN frames and the transports that carry them.
//!
//! - [`CanFrame`]: one classic CAN frame (11- or 29-bit id, data or remote, or a SocketCAN
//!   error frame), the unit every transport, log and codec of the stack exchanges.
//! - [`BusError`]: a SocketCAN error frame decoded (`linux/can/error.h`): bus-off, error
//!   passive / warning, error counters, protocol violations.
//! - [`CanTransport`]: the one small trait the CAN driver and the simulated drives use.
//!   [`open`] chooses the implementation from the interface name of the configuration:
//!   `can0`, `vcan0`, ... are SocketCAN ([`SocketCan`]); `user:NAME` is the user-space
//!   virtual bus over iceoryx2 shared memory ([`UserBus`]), for machines whose kernel has
//!   no CAN at all. The user-space bus keeps the demo runnable anywhere; it never replaces
//!   SocketCAN in the HIL tests.
//!
//! Frame parsing never panics: a frame built from untrusted bytes is validated
//! ([`CanFrame::new`] refuses a length over 8 or an id out of range).

#![deny(missing_docs)]

mod frame;
mod socket;
mod userbus;

use core::fmt;
use core::time::Duration;

pub use frame::{BusError, CanFrame, FrameError, Kind, err as frame_err};
pub use socket::SocketCan;
pub use userbus::UserBus;

/// What a transport delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanEvent {
    /// A data or remote frame from another node.
    Frame(CanFrame),
    /// An error frame: the controller's report of a bus problem.
    Error(BusError),
}

/// Counters a transport keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TransportStats {
    /// Frames sent.
    pub tx_frames: u64,
    /// Frames received (data and remote).
    pub rx_frames: u64,
    /// Error frames received.
    pub rx_errors: u64,
    /// Frames lost before this transport could read them (queue overflow), where the
    /// transport can tell.
    pub rx_lost: u64,
}

/// What went wrong in a transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CanErrorKind {
    /// The interface could not be opened (missing, down, no CAN support in the kernel).
    Open,
    /// A frame could not be sent (for example the TX queue is full: bus-off or no ACK).
    Send,
    /// Reading failed.
    Receive,
    /// The frame cannot be carried by this transport (for example CAN FD).
    Unsupported,
}

/// A transport error, naming the interface.
#[derive(Debug, Clone)]
pub struct CanError {
    kind: CanErrorKind,
    interface: String,
    detail: String,
}

impl CanError {
    fn new(kind: CanErrorKind, interface: &str, detail: impl fmt::Display) -> Self {
        Self {
            kind,
            interface: interface.to_string(),
            detail: detail.to_string(),
        }
    }

    /// What failed.
    pub fn kind(&self) -> CanErrorKind {
        self.kind
    }
}

impl fmt::Display for CanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.kind {
            CanErrorKind::Open => "cannot open",
            CanErrorKind::Send => "cannot send",
            CanErrorKind::Receive => "cannot receive",
            CanErrorKind::Unsupported => "unsupported frame",
        };
        write!(f, "CAN {}: {what}: {}", self.interface, self.detail)
    }
}

impl std::error::Error for CanError {}

/// A CAN bus endpoint: send frames, receive other nodes' frames and error reports.
///
/// A transport does not deliver the frames it sent itself (as a SocketCAN socket without
/// `CAN_RAW_RECV_OWN_MSGS`). Transports are used from the thread that opened them (the
/// user-space bus's iceoryx2 ports are single-threaded).
pub trait CanTransport {
    /// Sends one frame.
    fn send(&self, frame: &CanFrame) -> Result<(), CanError>;
    /// Waits up to `timeout` for the next frame or error report; `Ok(None)` on timeout.
    /// A zero timeout polls.
    fn recv(&self, timeout: Duration) -> Result<Option<CanEvent>, CanError>;
    /// What a [`Selector`](agv_ipc_types::ipc::Selector) waits on to learn that a frame can
    /// be received: the socket's descriptor, or the user-space bus's event. After a wake,
    /// receive with a zero timeout until `Ok(None)`.
    fn waitable(&self) -> &dyn agv_ipc_types::ipc::Waitable;
    /// The interface name as configured (`can0`, `user:sim`).
    fn interface(&self) -> &str;
    /// Counters.
    fn stats(&self) -> TransportStats;
}

/// Prefix of an interface name that selects the user-space bus.
pub const USER_BUS_PREFIX: &str = "user:";

/// Opens the transport the interface name selects: `user:NAME` is the user-space bus,
/// anything else a SocketCAN interface.
pub fn open(interface: &str) -> Result<Box<dyn CanTransport>, CanError> {
    match interface.strip_prefix(USER_BUS_PREFIX) {
        Some(name) => Ok(Box::new(UserBus::open(name)?)),
        None => Ok(Box::new(SocketCan::open(interface)?)),
    }
}
