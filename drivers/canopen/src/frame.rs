//! A classic CAN 2.0A data frame: 11-bit identifier, 0 to 8 data bytes.
//!
//! This is the unit every codec in this crate reads and writes. It is `Copy`, holds its bytes
//! inline (no allocation) and can only be built with a valid identifier and length, so the
//! parsers never have to re-check those two invariants.
//!
//! Remote (RTR), extended (29-bit), error and CAN FD frames are out of scope: CANopen as used
//! here (CiA 301 predefined connection set, heartbeat instead of node guarding) needs none of
//! them. The conversions from and to the transports' [`CanFrame`] are the one place that
//! says so: `Frame::try_from(&can_frame)` refuses the others ([`NotCanopen`]),
//! `CanFrame::from(frame)` never fails.

use core::fmt;

use agv_can::{CanFrame, Kind};

/// Largest 11-bit (standard) CAN identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// Largest data length of a classic CAN frame.
pub const MAX_DATA_LEN: usize = 8;

/// A classic CAN data frame with an 11-bit identifier.
///
/// Invariants, guaranteed by every constructor: `id() <= 0x7FF`, `len() <= 8`, and the bytes
/// past `len()` in [`Frame::raw_data`] are zero (so two frames with the same visible content
/// compare equal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Frame {
    id: u16,
    len: u8,
    data: [u8; MAX_DATA_LEN],
}

/// Why a [`Frame`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The identifier does not fit in 11 bits (standard frames only).
    IdOutOfRange {
        /// The identifier that was given.
        id: u16,
    },
    /// More than 8 data bytes were given.
    TooLong {
        /// The number of bytes that was given.
        len: usize,
    },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::IdOutOfRange { id } => write!(
                f,
                "CAN frame: identifier 0x{id:X} does not fit in 11 bits (max 0x7FF)"
            ),
            FrameError::TooLong { len } => {
                write!(
                    f,
                    "CAN frame: {len} data bytes, a classic CAN frame holds at most 8"
                )
            }
        }
    }
}

impl core::error::Error for FrameError {}

impl Frame {
    /// A frame with identifier `id` carrying `data`.
    ///
    /// Fails if `id > 0x7FF` or `data` is longer than 8 bytes.
    pub fn new(id: u16, data: &[u8]) -> Result<Frame, FrameError> {
        if id > MAX_STANDARD_ID {
            return Err(FrameError::IdOutOfRange { id });
        }
        if data.len() > MAX_DATA_LEN {
            return Err(FrameError::TooLong { len: data.len() });
        }
        let mut buf = [0u8; MAX_DATA_LEN];
        for (dst, src) in buf.iter_mut().zip(data) {
            *dst = *src;
        }
        Ok(Frame {
            id,
            // data.len() <= 8 was checked above.
            len: data.len() as u8,
            data: buf,
        })
    }

    /// A frame from an identifier, a length and an 8-byte buffer (the layout of a Linux
    /// `struct can_frame`). Bytes of `data` past `len` are ignored and stored as zero.
    ///
    /// Fails if `id > 0x7FF` or `len > 8`.
    pub fn from_parts(id: u16, len: u8, data: [u8; MAX_DATA_LEN]) -> Result<Frame, FrameError> {
        if id > MAX_STANDARD_ID {
            return Err(FrameError::IdOutOfRange { id });
        }
        if usize::from(len) > MAX_DATA_LEN {
            return Err(FrameError::TooLong {
                len: usize::from(len),
            });
        }
        Ok(Frame::from_raw(id, len, data))
    }

    /// Internal constructor for the emitters, whose identifiers and lengths are valid by
    /// construction. Still never panics: it masks the id to 11 bits and caps the length.
    pub(crate) const fn from_raw(id: u16, len: u8, data: [u8; MAX_DATA_LEN]) -> Frame {
        let len = if len as usize > MAX_DATA_LEN {
            MAX_DATA_LEN as u8
        } else {
            len
        };
        let mut clean = [0u8; MAX_DATA_LEN];
        let mut i = 0;
        while i < len as usize {
            clean[i] = data[i];
            i += 1;
        }
        Frame {
            id: id & MAX_STANDARD_ID,
            len,
            data: clean,
        }
    }

    /// The 11-bit identifier (the CANopen COB-ID).
    pub const fn id(&self) -> u16 {
        self.id
    }

    /// The data length code, 0 to 8.
    pub const fn len(&self) -> u8 {
        self.len
    }

    /// `true` if the frame carries no data byte (for example a SYNC without counter).
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The data bytes, `len()` of them.
    pub fn data(&self) -> &[u8] {
        // `len <= 8` is an invariant; `get` keeps this path free of any panic anyway.
        self.data.get(..usize::from(self.len)).unwrap_or(&self.data)
    }

    /// All 8 bytes of the buffer; those past `len()` are zero.
    pub const fn raw_data(&self) -> &[u8; MAX_DATA_LEN] {
        &self.data
    }
}

/// Formats the frame as candump / cansend do: `601#2F60600003000000` (3 hex digits of
/// identifier, `#`, the data bytes as upper-case hex), with the one writer of that notation
/// (`agv_can::candump`).
impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&CanFrame::from(*self), f)
    }
}

/// Why a transport's [`CanFrame`] is not a CANopen [`Frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NotCanopen {
    /// A 29-bit id (CiA 301's predefined connection set uses 11-bit ids).
    Extended {
        /// The id.
        id: u32,
    },
    /// A remote frame (no service here uses RTR).
    Remote {
        /// The id.
        id: u32,
    },
    /// An error frame: a report of the controller, not a message on the bus.
    Error {
        /// The error class bits.
        class: u32,
    },
}

impl fmt::Display for NotCanopen {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            NotCanopen::Extended { id } => write!(
                f,
                "CAN frame {id:08X}: 29-bit id, CANopen (CiA 301) uses 11-bit ids"
            ),
            NotCanopen::Remote { id } => {
                write!(
                    f,
                    "CAN frame 0x{id:X}: remote frame, not used by CANopen here"
                )
            }
            NotCanopen::Error { class } => {
                write!(
                    f,
                    "CAN error frame (class 0x{class:03X}), not a CANopen message"
                )
            }
        }
    }
}

impl core::error::Error for NotCanopen {}

/// A transport frame as a CANopen frame: standard-id data frames only.
impl TryFrom<&CanFrame> for Frame {
    type Error = NotCanopen;

    fn try_from(f: &CanFrame) -> Result<Frame, NotCanopen> {
        match f.kind() {
            Kind::Error => return Err(NotCanopen::Error { class: f.id() }),
            Kind::Remote => return Err(NotCanopen::Remote { id: f.id() }),
            Kind::Data => {}
        }
        let id = f.id();
        match u16::try_from(id) {
            Ok(id) if !f.is_extended() => {
                let mut data = [0u8; MAX_DATA_LEN];
                for (dst, src) in data.iter_mut().zip(f.data()) {
                    *dst = *src;
                }
                // A standard id is at most 0x7FF and a CanFrame holds at most 8 bytes.
                Ok(Frame::from_raw(
                    id,
                    u8::try_from(f.len()).unwrap_or(0),
                    data,
                ))
            }
            _ => Err(NotCanopen::Extended { id }),
        }
    }
}

/// See [`TryFrom<&CanFrame>`](#impl-TryFrom%3C%26CanFrame%3E-for-Frame).
impl TryFrom<CanFrame> for Frame {
    type Error = NotCanopen;

    fn try_from(f: CanFrame) -> Result<Frame, NotCanopen> {
        Frame::try_from(&f)
    }
}

/// A CANopen frame for the transport: a standard-id data frame, always valid.
impl From<Frame> for CanFrame {
    fn from(f: Frame) -> CanFrame {
        // The Frame invariants (id <= 0x7FF, len <= 8) are the ones CanFrame::new checks.
        CanFrame::new(f.id(), f.data()).unwrap_or_default()
    }
}

/// See [`From<Frame>`](#impl-From%3CFrame%3E-for-CanFrame).
impl From<&Frame> for CanFrame {
    fn from(f: &Frame) -> CanFrame {
        CanFrame::from(*f)
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_new_and_accessors() {
        let f = Frame::new(0x601, &[0x40, 0x41, 0x60, 0]).unwrap();
        assert_eq!(f.id(), 0x601);
        assert_eq!(f.len(), 4);
        assert_eq!(f.data(), &[0x40, 0x41, 0x60, 0]);
        assert_eq!(f.raw_data(), &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0]);
        assert!(!f.is_empty());
        assert!(Frame::new(0x80, &[]).unwrap().is_empty());
    }

    #[test]
    fn test_validation() {
        assert_eq!(
            Frame::new(0x800, &[]),
            Err(FrameError::IdOutOfRange { id: 0x800 })
        );
        assert_eq!(
            Frame::new(0x7FF, &[0; 9]),
            Err(FrameError::TooLong { len: 9 })
        );
        assert_eq!(
            Frame::from_parts(0x123, 9, [0; 8]),
            Err(FrameError::TooLong { len: 9 })
        );
        assert!(Frame::new(0x7FF, &[0; 8]).is_ok());
    }

    #[test]
    fn test_from_parts_zeroes_tail() {
        let a = Frame::from_parts(0x181, 2, [1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        let b = Frame::new(0x181, &[1, 2]).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.raw_data(), &[1, 2, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn test_display() {
        let f = Frame::new(0x601, &[0x2F, 0x60, 0x60, 0, 3, 0, 0, 0]).unwrap();
        assert_eq!(f.to_string(), "601#2F60600003000000");
        assert_eq!(Frame::new(0x80, &[]).unwrap().to_string(), "080#");
        assert_eq!(
            FrameError::IdOutOfRange { id: 0x800 }.to_string(),
            "CAN frame: identifier 0x800 does not fit in 11 bits (max 0x7FF)"
        );
    }

    #[test]
    fn test_transport_conversions() {
        let f = Frame::new(0x601, &[0x2F, 0x60, 0x60, 0, 3, 0, 0, 0]).unwrap();
        let c = CanFrame::from(f);
        assert_eq!(c.to_string(), "601#2F60600003000000");
        assert_eq!(Frame::try_from(&c), Ok(f));
        assert_eq!(
            Frame::try_from(CanFrame::from(&Frame::new(0x80, &[]).unwrap())).map(|f| f.len()),
            Ok(0)
        );
        let ext = CanFrame::new_extended(0x601, &[1]).unwrap();
        assert_eq!(
            Frame::try_from(&ext),
            Err(NotCanopen::Extended { id: 0x601 })
        );
        let rtr = CanFrame::new_remote(0x701, false, 1).unwrap();
        assert_eq!(Frame::try_from(&rtr), Err(NotCanopen::Remote { id: 0x701 }));
        let err = CanFrame::new_error(0x40, &[0; 8]).unwrap();
        assert_eq!(
            Frame::try_from(&err),
            Err(NotCanopen::Error { class: 0x40 })
        );
        assert_eq!(
            NotCanopen::Extended { id: 0x601 }.to_string(),
            "CAN frame 00000601: 29-bit id, CANopen (CiA 301) uses 11-bit ids"
        );
    }
}
