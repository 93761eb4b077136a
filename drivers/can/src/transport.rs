//! The transport layer: the [`CanTransport`] trait, its events, counters and errors, and
//! [`open`], which picks SocketCAN or the user-space bus by interface name. Only this
//! module, `socket` and `userbus` do I/O (feature `transport`, on by default).

use core::fmt;
use core::time::Duration;
use std::sync::Arc;

use crate::{BusError, CanFrame, SocketCan, UserBus};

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

/// A transport error, naming the interface, with the error it came from as its
/// [`source`](std::error::Error::source).
#[derive(Debug, Clone)]
pub struct CanError {
    kind: CanErrorKind,
    interface: String,
    source: Option<Arc<dyn std::error::Error + Send + Sync + 'static>>,
    frame: Option<CanFrame>,
    hint: &'static str,
}

impl CanError {
    pub(crate) fn new(
        kind: CanErrorKind,
        interface: &str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Self {
            kind,
            interface: interface.to_string(),
            source: Some(Arc::new(source)),
            frame: None,
            hint: "",
        }
    }

    /// A frame this transport cannot carry.
    pub(crate) fn unsupported(interface: &str, frame: CanFrame) -> Self {
        Self {
            kind: CanErrorKind::Unsupported,
            interface: interface.to_string(),
            source: None,
            frame: Some(frame),
            hint: "",
        }
    }

    /// Adds what the field engineer should check (written after the source's text).
    pub(crate) fn with_hint(mut self, hint: &'static str) -> Self {
        self.hint = hint;
        self
    }

    /// What failed.
    pub fn kind(&self) -> CanErrorKind {
        self.kind
    }

    /// The interface, as configured.
    pub fn interface(&self) -> &str {
        &self.interface
    }

    /// The frame that could not be carried ([`CanErrorKind::Unsupported`]).
    pub fn frame(&self) -> Option<&CanFrame> {
        self.frame.as_ref()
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
        write!(f, "CAN {}: {what}", self.interface)?;
        if let Some(frame) = &self.frame {
            write!(f, ": {frame} cannot be sent")?;
        }
        if let Some(source) = &self.source {
            write!(f, ": {source}")?;
        }
        f.write_str(self.hint)
    }
}

impl std::error::Error for CanError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

/// A CAN bus endpoint: send frames, receive other nodes' frames and error reports.
///
/// A transport does not deliver the frames it sent itself (as a SocketCAN socket without
/// `CAN_RAW_RECV_OWN_MSGS`). Transports are used from the thread that opened them (the
/// user-space bus's iceoryx2 ports are single-threaded).
pub trait CanTransport {
    /// Sends one frame.
    fn send(&self, frame: &CanFrame) -> Result<(), CanError>;
    /// Sends one frame of a burst (the frames of one cycle): the receivers may be woken for
    /// it only at the next [`CanTransport::flush`], once for the whole burst. A SocketCAN
    /// frame goes on the wire at once, as [`CanTransport::send`] does; the user-space bus
    /// queues it at the receivers without waking them.
    fn send_deferred(&self, frame: &CanFrame) -> Result<(), CanError> {
        self.send(frame)
    }
    /// Wakes the receivers of the frames sent with [`CanTransport::send_deferred`] since the
    /// last flush (nothing to do when there are none, or on SocketCAN).
    fn flush(&self) -> Result<(), CanError> {
        Ok(())
    }
    /// Waits up to `timeout` for the next frame or error report; `Ok(None)` on timeout.
    /// A zero timeout polls.
    fn recv(&self, timeout: Duration) -> Result<Option<CanEvent>, CanError>;
    /// What a [`Selector`](agv_ipc::Selector) waits on to learn that a frame can
    /// be received: the socket's descriptor, or the user-space bus's event. After a wake,
    /// receive with a zero timeout until `Ok(None)`.
    fn waitable(&self) -> &dyn agv_ipc::Waitable;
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
