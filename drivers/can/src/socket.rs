//! SocketCAN transport (`can0` on the vehicle, `vcan0` in the HIL tests).

use core::cell::Cell;
use core::time::Duration;
use std::io::ErrorKind;

use socketcan::{
    CanFrame as SockFrame, CanSocket, EmbeddedFrame, ExtendedId, Frame, Socket, SocketOptions,
    StandardId,
};

use agv_ipc::{FdSource, Waitable};

use crate::frame::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_RTR_FLAG, CAN_SFF_MASK, CanFrame, Kind,
};
use crate::transport::{CanError, CanErrorKind, CanEvent, CanTransport, TransportStats};

/// A raw SocketCAN socket bound to one interface, receiving every frame and every error
/// frame.
pub struct SocketCan {
    // Field order: the descriptor wrapper before the socket that owns the descriptor.
    source: FdSource,
    socket: CanSocket,
    interface: String,
    stats: Cell<TransportStats>,
}

impl core::fmt::Debug for SocketCan {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SocketCan")
            .field("interface", &self.interface)
            .field("stats", &self.stats)
            .finish()
    }
}

impl SocketCan {
    /// Opens `interface` (it must exist and be up) with all error frames enabled.
    pub fn open(interface: &str) -> Result<Self, CanError> {
        let socket = CanSocket::open(interface).map_err(|e| {
            let hint = if e.raw_os_error() == Some(97) {
                " (the kernel has no SocketCAN: see tests/hil or use user:NAME)"
            } else if e.kind() == ErrorKind::NotFound || e.raw_os_error() == Some(19) {
                " (no such interface: is it created and up? `ip link show`)"
            } else {
                ""
            };
            CanError::new(CanErrorKind::Open, interface, e).with_hint(hint)
        })?;
        socket
            .set_error_filter_accept_all()
            .map_err(|e| CanError::new(CanErrorKind::Open, interface, e))?;
        let source = FdSource::new(&socket, interface)
            .map_err(|e| CanError::new(CanErrorKind::Open, interface, e))?;
        Ok(Self {
            source,
            socket,
            interface: interface.to_string(),
            stats: Cell::new(TransportStats::default()),
        })
    }

    fn to_socket_frame(&self, frame: &CanFrame) -> Result<SockFrame, CanError> {
        let unsupported = || CanError::unsupported(&self.interface, *frame);
        let id: socketcan::Id = if frame.is_extended() {
            ExtendedId::new(frame.id()).ok_or_else(unsupported)?.into()
        } else {
            let id = u16::try_from(frame.id()).map_err(|_| unsupported())?;
            StandardId::new(id).ok_or_else(unsupported)?.into()
        };
        match frame.kind() {
            Kind::Data => SockFrame::new(id, frame.data()).ok_or_else(unsupported),
            Kind::Remote => SockFrame::new_remote(id, frame.len()).ok_or_else(unsupported),
            Kind::Error => Err(unsupported()),
        }
    }
}

impl SocketCan {
    fn bump(&self, f: impl FnOnce(&mut TransportStats)) {
        let mut s = self.stats.get();
        f(&mut s);
        self.stats.set(s);
    }
}

impl CanTransport for SocketCan {
    fn send(&self, frame: &CanFrame) -> Result<(), CanError> {
        let f = self.to_socket_frame(frame)?;
        self.socket
            .write_frame(&f)
            .map_err(|e| CanError::new(CanErrorKind::Send, &self.interface, e))?;
        self.bump(|s| s.tx_frames += 1);
        Ok(())
    }

    fn recv(&self, timeout: Duration) -> Result<Option<CanEvent>, CanError> {
        // socketcan hands the timeout to poll(2) in whole milliseconds, truncated: zero stays
        // a non-blocking look (1 us truncates to a zero poll), any other wait is rounded up to
        // whole milliseconds so that a wait under 1 ms does not become a busy loop of zero
        // polls.
        let timeout = if timeout.is_zero() {
            Duration::from_micros(1)
        } else {
            Duration::from_millis(
                u64::try_from(timeout.as_nanos().div_ceil(1_000_000)).unwrap_or(u64::MAX),
            )
        };
        let f = match self.socket.read_frame_timeout(timeout) {
            Ok(f) => f,
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                return Ok(None);
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => return Ok(None),
            Err(e) => return Err(CanError::new(CanErrorKind::Receive, &self.interface, e)),
        };
        let word = f.id_word();
        let frame = if word & CAN_RTR_FLAG != 0 && word & CAN_ERR_FLAG == 0 {
            // A remote frame's length is its DLC; it carries no data bytes.
            let extended = word & CAN_EFF_FLAG != 0;
            let id = word & if extended { CAN_EFF_MASK } else { CAN_SFF_MASK };
            CanFrame::new_remote(id, extended, f.dlc().min(8) as u8)
        } else {
            CanFrame::from_raw(word, f.data())
        }
        .map_err(|e| CanError::new(CanErrorKind::Receive, &self.interface, e))?;
        Ok(Some(match frame.bus_error() {
            Some(err) => {
                self.bump(|s| s.rx_errors += 1);
                CanEvent::Error(err)
            }
            None => {
                self.bump(|s| s.rx_frames += 1);
                CanEvent::Frame(frame)
            }
        }))
    }

    fn interface(&self) -> &str {
        &self.interface
    }

    fn stats(&self) -> TransportStats {
        self.stats.get()
    }

    fn waitable(&self) -> &dyn Waitable {
        &self.source
    }
}
