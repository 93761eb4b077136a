//! Classic CAN frames, their log format and the transports that carry them.
//!
//! Sans-IO (always built, no dependencies):
//!
//! - [`CanFrame`]: one classic CAN frame (11- or 29-bit id, data or remote, or a SocketCAN
//!   error frame), the unit every transport, log and codec of the stack exchanges; the
//!   id-word constants of `linux/can.h` ([`CAN_EFF_FLAG`], ...).
//! - [`BusError`] and [`err`]: the one decoder of SocketCAN error frames
//!   (`linux/can/error.h`): bus-off, error passive / warning, error counters, protocol
//!   violations, transceiver status.
//! - [`candump`]: the `candump -L` log format of can-utils (a log of CAN frames), its
//!   grammar both ways and a thin `std::io` reader.
//!
//! Transports (feature `transport`, on by default; `default-features = false` leaves the
//! sans-IO part alone, for the codecs and the fuzz targets):
//!
//! - [`CanTransport`]: the one small trait the CAN driver and the simulated drives use.
//!   [`open`] chooses the implementation from the interface name of the configuration:
//!   `can0`, `vcan0`, ... are SocketCAN ([`SocketCan`]); `user:NAME` is the user-space
//!   virtual bus over iceoryx2 shared memory ([`UserBus`]), for machines whose kernel has
//!   no CAN at all. The user-space bus keeps the demo runnable anywhere; it never replaces
//!   SocketCAN in the HIL tests.
//!
//! Frame parsing never panics: a frame built from untrusted bytes is validated
//! ([`CanFrame::new`] refuses a length over 8 or an id out of range), a log line is parsed
//! into a typed error naming the field and character.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
// The transport items the crate documentation links to exist with the feature only.
#![cfg_attr(not(feature = "transport"), allow(rustdoc::broken_intra_doc_links))]

pub mod candump;
mod error_frame;
mod frame;
#[cfg(feature = "transport")]
mod socket;
#[cfg(feature = "transport")]
mod transport;
#[cfg(feature = "transport")]
mod userbus;

pub use error_frame::{BusError, err, protocol_location_name, transceiver_name};
pub use frame::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_ERR_MASK, CAN_MAX_DLEN, CAN_RTR_FLAG,
    CAN_SFF_MASK, CanFrame, FrameError, Kind,
};
#[cfg(feature = "transport")]
pub use socket::SocketCan;
#[cfg(feature = "transport")]
pub use transport::{
    CanError, CanErrorKind, CanEvent, CanTransport, TransportStats, USER_BUS_PREFIX, open,
};
#[cfg(feature = "transport")]
pub use userbus::UserBus;
