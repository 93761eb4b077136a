//! The classic CAN frame (sans-IO): 11- or 29-bit id, data, remote or SocketCAN error
//! frame, up to 8 bytes, validated on construction.

use core::fmt;

use crate::error_frame::BusError;

/// Set in a raw SocketCAN id word (`can_id` of `linux/can.h`) for a 29-bit (extended) id.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Set in a raw SocketCAN id word for a remote transmission request.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Set in a raw SocketCAN id word for an error frame.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Largest standard (11-bit) id; the mask of a standard id.
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;
/// Largest extended (29-bit) id; the mask of an extended id.
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
/// Bits of an error frame's id word that carry the error class ([`crate::err`]).
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;
/// Largest classic CAN payload.
pub const CAN_MAX_DLEN: usize = 8;

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A data frame.
    Data,
    /// A remote transmission request (no data; `len` is the requested length).
    Remote,
    /// A SocketCAN error frame: `id` holds the error class bits, `data` the details.
    Error,
}

/// One classic CAN frame (up to 8 data bytes).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: u32,
    extended: bool,
    kind: Kind,
    len: u8,
    data: [u8; 8],
}

/// The empty data frame with the standard id 0 (the NMT COB-ID).
impl Default for CanFrame {
    fn default() -> Self {
        Self {
            id: 0,
            extended: false,
            kind: Kind::Data,
            len: 0,
            data: [0; 8],
        }
    }
}

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The id does not fit its format (11 bits standard, 29 bits extended).
    IdOutOfRange {
        /// The id given.
        id: u32,
        /// Whether an extended id was asked for.
        extended: bool,
    },
    /// More than 8 data bytes.
    TooLong {
        /// The length given.
        len: usize,
    },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FrameError::IdOutOfRange {
                id,
                extended: false,
            } => {
                write!(f, "CAN id 0x{id:X} does not fit 11 bits (max 0x7FF)")
            }
            FrameError::IdOutOfRange { id, extended: true } => {
                write!(f, "CAN id 0x{id:X} does not fit 29 bits (max 0x1FFFFFFF)")
            }
            FrameError::TooLong { len } => {
                write!(
                    f,
                    "CAN frame of {len} data bytes (classic CAN carries at most 8)"
                )
            }
        }
    }
}

impl std::error::Error for FrameError {}

impl CanFrame {
    /// A data frame with a standard (11-bit) id.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(u32::from(id), false, Kind::Data, data)
    }

    /// A data frame with an extended (29-bit) id.
    pub fn new_extended(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(id, true, Kind::Data, data)
    }

    /// A remote frame requesting `len` bytes.
    pub fn new_remote(id: u32, extended: bool, len: u8) -> Result<Self, FrameError> {
        if len > 8 {
            return Err(FrameError::TooLong { len: len.into() });
        }
        let mut f = Self::with_id(id, extended, Kind::Remote, &[])?;
        f.len = len;
        Ok(f)
    }

    /// An error frame with the given class bits (the id word without `CAN_ERR_FLAG`) and data.
    pub fn new_error(class: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(class & CAN_ERR_MASK, true, Kind::Error, data)
    }

    pub(crate) fn with_id(
        id: u32,
        extended: bool,
        kind: Kind,
        data: &[u8],
    ) -> Result<Self, FrameError> {
        let max = if extended { CAN_EFF_MASK } else { CAN_SFF_MASK };
        if id > max {
            return Err(FrameError::IdOutOfRange { id, extended });
        }
        if data.len() > 8 {
            return Err(FrameError::TooLong { len: data.len() });
        }
        let mut buf = [0; 8];
        buf[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            extended,
            kind,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// A frame from a raw SocketCAN id word (with `EFF`/`RTR`/`ERR` flags) and its data.
    pub fn from_raw(id_word: u32, data: &[u8]) -> Result<Self, FrameError> {
        if id_word & CAN_ERR_FLAG != 0 {
            return Self::new_error(id_word & CAN_ERR_MASK, data);
        }
        let extended = id_word & CAN_EFF_FLAG != 0;
        let id = if extended {
            id_word & CAN_EFF_MASK
        } else {
            id_word & CAN_SFF_MASK
        };
        if id_word & CAN_RTR_FLAG != 0 {
            let len = u8::try_from(data.len()).unwrap_or(u8::MAX);
            return Self::new_remote(id, extended, len);
        }
        Self::with_id(id, extended, Kind::Data, data)
    }

    /// The raw SocketCAN id word, flags included.
    pub fn raw_id(&self) -> u32 {
        let mut w = self.id;
        if self.extended && self.kind != Kind::Error {
            w |= CAN_EFF_FLAG;
        }
        match self.kind {
            Kind::Data => {}
            Kind::Remote => w |= CAN_RTR_FLAG,
            Kind::Error => w |= CAN_ERR_FLAG,
        }
        w
    }

    /// The id (11 or 29 bits; for an error frame, its class bits).
    pub fn id(&self) -> u32 {
        self.id
    }

    /// True for a 29-bit id.
    pub fn is_extended(&self) -> bool {
        self.extended
    }

    /// Data, remote or error.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Data length code: the number of data bytes (for a remote frame, the requested
    /// length).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// True when the frame carries no data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The data bytes (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        match self.kind {
            Kind::Remote => &[],
            _ => &self.data[..usize::from(self.len.min(8))],
        }
    }

    /// The decoded error report, for an error frame.
    pub fn bus_error(&self) -> Option<BusError> {
        (self.kind == Kind::Error).then(|| BusError::decode(self.id, self.data()))
    }
}

impl fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump's notation (`601#2B40600006000000`, `12345678#R4`, error frames with their
/// 8-digit id word), written by the candump module: one notation for the log and the
/// transports.
impl fmt::Display for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        crate::candump::fmt_frame(&crate::candump::LogFrame::from(*self), f)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn standard_and_extended_ids_are_checked() {
        assert!(CanFrame::new(0x7FF, &[]).is_ok());
        assert_eq!(
            CanFrame::new(0x800, &[]),
            Err(FrameError::IdOutOfRange {
                id: 0x800,
                extended: false
            })
        );
        assert!(CanFrame::new_extended(0x1FFF_FFFF, &[1]).is_ok());
        assert!(CanFrame::new_extended(0x2000_0000, &[1]).is_err());
        assert_eq!(
            CanFrame::new(1, &[0; 9]),
            Err(FrameError::TooLong { len: 9 })
        );
    }

    #[test]
    fn raw_id_words_round_trip() {
        let f = CanFrame::new(0x601, &[0x2B, 0x40, 0x60, 0, 6, 0, 0, 0]).unwrap();
        assert_eq!(f.raw_id(), 0x601);
        assert_eq!(f.to_string(), "601#2B40600006000000");
        let e = CanFrame::new_extended(0x1234_5678, &[0]).unwrap();
        assert_eq!(e.raw_id(), 0x9234_5678);
        assert_eq!(CanFrame::from_raw(e.raw_id(), e.data()).unwrap(), e);
        assert_eq!(e.to_string(), "12345678#00");
        let r = CanFrame::from_raw(0x123 | CAN_RTR_FLAG, &[0; 4]).unwrap();
        assert_eq!((r.kind(), r.len(), r.data()), (Kind::Remote, 4, &[][..]));
        assert_eq!(r.to_string(), "123#R4");
    }

    #[test]
    fn error_frames_keep_their_class_and_decode_as_bus_errors() {
        use crate::err::*;
        let f = CanFrame::from_raw(
            CAN_ERR_FLAG | CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_CNT,
            &[0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 200, 12],
        )
        .unwrap();
        assert_eq!(f.kind(), Kind::Error);
        assert_eq!(f.raw_id(), 0x2000_0244);
        assert_eq!(f.to_string(), "20000244#002000000000C80C");
        let e = f.bus_error().unwrap();
        assert!(e.bus_off && e.error_passive && !e.error_warning);
        assert_eq!(e, BusError::decode(f.id(), f.data()));
        assert_eq!(CanFrame::new(0x080, &[]).unwrap().bus_error(), None);
    }

    proptest! {
        #[test]
        fn any_raw_frame_parses_or_is_refused_without_panic(id in any::<u32>(), data in proptest::collection::vec(any::<u8>(), 0..12)) {
            if let Ok(f) = CanFrame::from_raw(id, &data) {
                prop_assert!(f.len() <= 8);
                let back = CanFrame::from_raw(f.raw_id(), if f.kind() == Kind::Remote { &data[..f.len().min(data.len())] } else { f.data() });
                prop_assert_eq!(back.map(|b| b.raw_id()), Ok(f.raw_id()));
            }
        }
    }
}
