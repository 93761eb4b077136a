//! The benchmarks' errors, each keeping the error of the layer below as its `source`:
//! [`BenchError`] (a transport benchmark failed), [`Implausible`] (a report that cannot be a
//! measurement, [`check_plausible`](crate::ipc::check_plausible)) and [`SyncProbeError`] (the
//! SYNC probe on the user-space CAN bus).

use std::error::Error;
use std::fmt;
use std::process::ExitStatus;

use agv_ipc::IpcError;

/// A benchmark failure.
#[derive(Debug)]
pub enum BenchError {
    /// The shared-memory layer (a bus, a topic, a sample, the WaitSet).
    Ipc(IpcError),
    /// A socket, a file or the peer process's status.
    Io(std::io::Error),
    /// The OS or iceoryx2's platform layer refused `what` (pinning to a CPU, the floor's
    /// shared memory).
    Platform {
        /// What was asked for.
        what: String,
        /// The platform's reason.
        source: Box<dyn Error + Send + Sync + 'static>,
    },
    /// A message came out of order.
    OutOfSequence {
        /// The sequence number that arrived.
        got: u64,
        /// The one expected.
        expected: u64,
    },
    /// No message within the watchdog on this link.
    Timeout(&'static str),
    /// The peer process could not be started.
    PeerSpawn(std::io::Error),
    /// The peer process wrote this instead of `READY`.
    PeerNotReady(String),
    /// The peer process ended with this status.
    PeerFailed(ExitStatus),
    /// The benchmark itself went wrong (what, in words: a thread that panicked, a peer
    /// that never finished, a transport run in the wrong place).
    Failed(&'static str),
}

impl fmt::Display for BenchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Io(e) => write!(f, "{e}"),
            Self::Platform { what, source } => write!(f, "{what}: {source}"),
            Self::OutOfSequence { got, expected } => {
                write!(f, "message {got} arrived where {expected} was expected")
            }
            Self::Timeout(link) => write!(f, "{link}: no message within the watchdog"),
            Self::PeerSpawn(e) => write!(f, "cannot start the peer process: {e}"),
            Self::PeerNotReady(line) => {
                write!(f, "the peer process did not get ready ({line:?})")
            }
            Self::PeerFailed(status) => write!(f, "the peer process failed: {status}"),
            Self::Failed(what) => f.write_str(what),
        }
    }
}

impl Error for BenchError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        match self {
            Self::Ipc(e) => Some(e),
            Self::Io(e) | Self::PeerSpawn(e) => Some(e),
            Self::Platform { source, .. } => Some(source.as_ref()),
            Self::OutOfSequence { .. }
            | Self::Timeout(_)
            | Self::PeerNotReady(_)
            | Self::PeerFailed(_)
            | Self::Failed(_) => None,
        }
    }
}

impl From<IpcError> for BenchError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<std::io::Error> for BenchError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

impl BenchError {
    /// `what` was refused by the platform for `source`.
    pub fn platform(what: impl Into<String>, source: impl Error + Send + Sync + 'static) -> Self {
        Self::Platform {
            what: what.into(),
            source: Box::new(source),
        }
    }
}

/// Why a transport report cannot be a measurement (the first violation found).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Implausible {
    /// The report is empty.
    NoResults,
    /// A line without samples.
    NoSamples {
        /// Its transport, payload and touch mode.
        line: String,
    },
    /// A line whose median is 0 ns.
    ZeroMedian {
        /// Its transport, payload and touch mode.
        line: String,
    },
    /// A transport missing for a payload and touch mode.
    Missing {
        /// The payload and touch mode.
        group: String,
        /// The transport missing.
        transport: String,
    },
    /// A transport that does less work is not faster at p50.
    NotBelow {
        /// The payload and touch mode.
        group: String,
        /// The transport expected faster, and its p50, ns.
        lo: (String, u64),
        /// The transport expected slower, and its p50, ns.
        hi: (String, u64),
    },
}

impl fmt::Display for Implausible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoResults => f.write_str("no results"),
            Self::NoSamples { line } => write!(f, "{line}: no samples"),
            Self::ZeroMedian { line } => {
                write!(f, "{line}: p50 is 0 ns (no latency was measured)")
            }
            Self::Missing { group, transport } => write!(f, "{group}: no {transport} result"),
            Self::NotBelow { group, lo, hi } => write!(
                f,
                "{group}: {} p50 {} ns is not below {} p50 {} ns",
                lo.0, lo.1, hi.0, hi.1
            ),
        }
    }
}

impl Error for Implausible {}

/// Why the SYNC probe could not start or finish.
#[derive(Debug)]
pub enum SyncProbeError {
    /// Its thread could not be started.
    Spawn(std::io::Error),
    /// It could not join the CAN bus (its name) or wait on it.
    Join {
        /// The bus's name.
        bus: String,
        /// The shared-memory layer's reason.
        source: IpcError,
    },
    /// It did not report ready within 10 s.
    NotStarted,
    /// Waiting on the bus failed while it recorded.
    Wait(IpcError),
    /// Its thread panicked.
    Panicked,
    /// It was finished already.
    Finished,
}

impl fmt::Display for SyncProbeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Spawn(e) => write!(f, "cannot start the SYNC probe's thread: {e}"),
            Self::Join { bus, source } => write!(f, "cannot join the CAN bus {bus:?}: {source}"),
            Self::NotStarted => f.write_str("the SYNC probe did not start"),
            Self::Wait(e) => write!(f, "{e}"),
            Self::Panicked => f.write_str("the SYNC probe panicked"),
            Self::Finished => f.write_str("the SYNC probe was already finished"),
        }
    }
}

impl Error for SyncProbeError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        match self {
            Self::Spawn(e) => Some(e),
            Self::Join { source, .. } | Self::Wait(source) => Some(source),
            Self::NotStarted | Self::Panicked | Self::Finished => None,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn each_error_keeps_its_source_and_names_what_failed() {
        let io = std::io::Error::new(std::io::ErrorKind::ConnectionRefused, "refused");
        let e = BenchError::PeerSpawn(io);
        assert_eq!(e.to_string(), "cannot start the peer process: refused");
        assert_eq!(
            e.source().map(ToString::to_string).as_deref(),
            Some("refused")
        );
        let io = std::io::Error::new(std::io::ErrorKind::InvalidInput, "bad cpu");
        let p = BenchError::platform("cannot pin to CPU 7", io);
        assert_eq!(p.to_string(), "cannot pin to CPU 7: bad cpu");
        assert!(p.source().is_some());
        assert!(BenchError::Timeout("floor").source().is_none());
        assert_eq!(
            BenchError::OutOfSequence {
                got: 3,
                expected: 2
            }
            .to_string(),
            "message 3 arrived where 2 was expected"
        );
    }
}
