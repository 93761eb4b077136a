//! Opening the bus and its topics at start, each failure naming the topic ([`PortError`]);
//! the loop's errors ([`LoopError`]); the one line of a configuration value a process
//! rejects ([`config_error`]).

use std::fmt;
use std::process::ExitCode;

use agv_ipc::{Bus, IpcError, Publisher, Subscriber, Topic};

/// Why a process could not set up its side of the bus: what it tried and iceoryx2's error
/// (which names the topic when there is one).
#[derive(Debug, Clone)]
pub struct PortError {
    what: &'static str,
    topic: &'static str,
    source: IpcError,
}

impl PortError {
    /// `what` failed (`"cannot subscribe"`, `"cannot open the bus"`) on `topic` (empty for
    /// the bus itself or the WaitSet).
    pub fn new(what: &'static str, topic: &'static str, source: IpcError) -> Self {
        Self {
            what,
            topic,
            source,
        }
    }

    /// The service name concerned (empty for the bus or the WaitSet).
    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

impl fmt::Display for PortError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // iceoryx2's error names the topic itself when it knows it.
        if self.topic.is_empty() || !self.source.topic().is_empty() {
            write!(f, "{}: {}", self.what, self.source)
        } else {
            write!(f, "{} {}: {}", self.what, self.topic, self.source)
        }
    }
}

impl std::error::Error for PortError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

impl From<PortError> for IpcError {
    fn from(e: PortError) -> Self {
        e.source
    }
}

/// Opens the process's bus ([`Bus::open`]).
pub fn open_bus(process: &str) -> Result<Bus, PortError> {
    Bus::open(process).map_err(|e| PortError::new("cannot open the bus", "", e))
}

/// A subscriber of `T`; the error names the topic.
pub fn subscribe<T: Topic>(bus: &Bus) -> Result<Subscriber<T>, PortError> {
    bus.subscriber::<T>()
        .map_err(|e| PortError::new("cannot subscribe", T::SERVICE, e))
}

/// A polling subscriber of `T` ([`agv_ipc::Bus::polling_subscriber`]: no listener, so its
/// publishers do not notify it); the error names the topic.
pub fn subscribe_polling<T: Topic>(bus: &Bus) -> Result<Subscriber<T>, PortError> {
    bus.polling_subscriber::<T>()
        .map_err(|e| PortError::new("cannot subscribe", T::SERVICE, e))
}

/// A publisher of `T`; the error names the topic.
pub fn advertise<T: Topic>(bus: &Bus) -> Result<Publisher<T>, PortError> {
    bus.publisher::<T>()
        .map_err(|e| PortError::new("cannot publish", T::SERVICE, e))
}

/// The one line of a configuration value the process rejects
/// (`PROCESS: configuration error: FILE: KEY: ERROR` on stderr) and the exit code
/// [`agv_config::EXIT_BAD_CONFIG`], as [`crate::load_config`] does for the schema's errors.
pub fn config_error(
    process: &str,
    file: &std::path::Path,
    key: &str,
    e: impl fmt::Display,
) -> ExitCode {
    eprintln!(
        "{process}: configuration error: {}: {key}: {e}",
        file.display()
    );
    ExitCode::from(agv_config::EXIT_BAD_CONFIG as u8)
}

/// Why a process's loop stopped on an error.
#[derive(Debug)]
pub enum LoopError {
    /// The bus or a topic could not be opened.
    Port(PortError),
    /// The WaitSet could not be created or attached to.
    Setup(IpcError),
    /// Waiting failed.
    Wait(IpcError),
}

impl fmt::Display for LoopError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Port(e) => e.fmt(f),
            Self::Setup(e) => e.fmt(f),
            Self::Wait(e) => write!(f, "WaitSet failed: {e}"),
        }
    }
}

impl std::error::Error for LoopError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Port(e) => Some(e),
            Self::Setup(e) | Self::Wait(e) => Some(e),
        }
    }
}

impl From<PortError> for LoopError {
    fn from(e: PortError) -> Self {
        Self::Port(e)
    }
}
