//! Sans-IO codec for the SICK NAV200 reflector positioning system's serial frames.
//!
//! Bytes in, typed values out, and back: no serial port, no clock, no allocation. The driver
//! (`nav200-reader`) emits [`Request`]s and parses [`Reply`]s; the simulator that emulates
//! the device parses requests and emits replies, with the same code.
//!
//! - [`Deframer`]: fed arbitrary chunks of the serial stream, yields checked frames
//!   ([`FrameBuf`]), resynchronises after garbage and counts what it rejected
//!   ([`DeframerStats`]). Its memory is one 255-byte buffer.
//! - [`Frame`]: a smoltcp-style view (accessors, setters, [`Frame::check`]) of
//!   `STX | length | mode | function | data | BCC`.
//! - [`Request`] / [`Reply`]: every documented message, each with `parse`, `emit`,
//!   `to_frame` and `buffer_len`. The tables in [`request`] and [`reply`] list codes, fields
//!   and lengths, and say how the terse public table was read.
//! - [`DeviceError`]: the `E` error reply, with Player's names for classes, groups and
//!   details ([`ErrorClass`], [`ErrorGroup`], [`ErrorDetail`]) and the raw bytes kept.
//! - [`units`]: mm, mm/s and raw angles to SI and back (rounding, clamping).
//!
//! # Byte order
//!
//! The byte order of multi-byte fields is **not documented** in any public source. Player's
//! driver copies fields in host order, i.e. little-endian on the x86 PCs it ran on, so
//! [`ByteOrder::Little`] is the default; but every `parse` and `emit` takes a
//! [`ByteOrder`] argument, so a big-endian device is a configuration change.
//!
//! # Sources
//!
//! Player `server/drivers/position/nav200/{nav200.h, nav200.cc, sicknav200.cc}` (commit
//! cb1e0b13), summarised in `PROTOCOLS.md` section 2. Serial settings there: 19200 baud,
//! 8 data bits, even parity, 1 stop bit.
//!
//! # No panics
//!
//! No input can make any function of this crate panic: there is no unchecked indexing on
//! lengths taken from input, no `unwrap` on input, and no arithmetic that can overflow on
//! input. Malformed input gives a typed error ([`FrameError`], [`ParseError`],
//! [`EmitError`]) whose message names the byte or field at fault, e.g.
//! `NAV200 frame: BCC mismatch (got 0x1F, want 0x07)`. The fuzz target
//! `fuzz/fuzz_targets/nav200.rs` exercises this.
//!
//! ```
//! use agv_nav200::{ByteOrder, Deframer, Reply, Request};
//! let order = ByteOrder::default();
//! let request = Request::Position.to_frame(order);
//! assert_eq!(request.as_bytes(), &[0x02, 0x05, 0x50, 0x50, 0x07]);
//!
//! // What the device might answer, arriving in two reads with line noise in front.
//! let reply = agv_nav200::Reply::Position(agv_nav200::Position::from_si(1.5, -2.0, 0.0, 90, 5))
//!     .to_frame(order);
//! let (a, b) = reply.as_bytes().split_at(7);
//! let mut deframer = Deframer::new();
//! let mut got = Vec::new();
//! for chunk in [&[0xFF, 0x00][..], a, b] {
//!     for frame in deframer.push(chunk) {
//!         got.push(Reply::parse(frame.unwrap().as_bytes(), order).unwrap());
//!     }
//! }
//! let [Reply::Position(p)] = got[..] else { panic!() };
//! assert_eq!((p.x_m(), p.y_m(), p.is_stall()), (1.5, -2.0, false));
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod codes;
mod deframer;
mod device_error;
mod frame;
mod message;
pub mod reply;
pub mod request;
mod types;
pub mod units;
mod wire;

pub use deframer::{Deframer, DeframerStats, Frames};
pub use device_error::{DeviceError, ErrorClass, ErrorDetail, ErrorGroup};
pub use frame::{
    Code, FOOTER_LEN, Frame, FrameBuf, FrameError, HEADER_LEN, MAX_DATA_LEN, MAX_FRAME_LEN,
    MIN_FRAME_LEN, STX, bcc,
};
pub use message::{EmitError, MessageKind, ParseError};
pub use reply::Reply;
pub use request::Request;
pub use types::{
    ActionRadii, LayerPose, MappingMeasurement, MappingResult, MappingStart, Position, Reflector,
    ReflectorId, ReflectorRadius, Speed, Velocity, Version,
};
pub use wire::ByteOrder;
