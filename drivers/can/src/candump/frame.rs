//! One frame of a candump log ([`LogFrame`]: classic data, remote, error or CAN FD), always
//! consistent, and the conversions from and to the transports' classic [`CanFrame`]. Its
//! text is the `text` module's.

use core::fmt;

use crate::error_frame::BusError;
use crate::frame::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_ERR_MASK, CAN_MAX_DLEN, CAN_RTR_FLAG,
    CAN_SFF_MASK, CanFrame, Kind,
};

use super::text::fmt_frame;

/// Largest CAN FD payload.
pub const CANFD_MAX_DLEN: usize = 64;
/// CAN FD flag: bit rate switch.
pub const CANFD_BRS: u8 = 0x01;
/// CAN FD flag: error state indicator.
pub const CANFD_ESI: u8 = 0x02;
/// CAN FD flag: FD frame (set by current `candump` in every FD frame it prints).
pub const CANFD_FDF: u8 = 0x04;

/// A standard (11-bit) or extended (29-bit) CAN identifier, always in range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CanId {
    raw: u32,
    extended: bool,
}

impl CanId {
    /// A standard id, `None` above 0x7FF.
    pub const fn standard(id: u16) -> Option<CanId> {
        if id as u32 <= CAN_SFF_MASK {
            Some(CanId {
                raw: id as u32,
                extended: false,
            })
        } else {
            None
        }
    }

    /// An extended id, `None` above 0x1FFFFFFF. Small values stay extended (`00000123#`).
    pub const fn extended(id: u32) -> Option<CanId> {
        if id <= CAN_EFF_MASK {
            Some(CanId {
                raw: id,
                extended: true,
            })
        } else {
            None
        }
    }

    /// The id without flags.
    pub const fn raw(self) -> u32 {
        self.raw
    }

    /// True for a 29-bit id.
    pub const fn is_extended(self) -> bool {
        self.extended
    }
}

/// What kind of frame a [`LogFrame`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// Classical CAN data frame, 0..8 bytes.
    Data,
    /// Classical CAN remote frame: a length (DLC) but no data.
    Remote,
    /// CAN FD frame, 0..64 bytes.
    Fd {
        /// The flags digit as written, 0..=0xF (`CANFD_BRS`, `CANFD_ESI`, `CANFD_FDF`).
        flags: u8,
    },
    /// Error frame (`CAN_ERR_FLAG`): the id carries the error class, see [`BusError`].
    Error,
}

/// One frame of a log line, always consistent (built by [`parse_frame`](super::parse_frame) or the checked
/// constructors).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct LogFrame {
    /// Id without flags; for error frames the error class.
    pub(super) id: u32,
    pub(super) extended: bool,
    pub(super) kind: FrameKind,
    pub(super) len: u8,
    pub(super) data: [u8; CANFD_MAX_DLEN],
    pub(super) len8_dlc: u8,
}

/// Why a [`LogFrame`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFrameError {
    /// More data than the frame kind carries (8 classical/error, 64 FD).
    TooLong {
        /// Bytes given.
        len: usize,
        /// Maximum for this kind.
        max: usize,
    },
    /// A remote frame length above 8.
    RemoteLength {
        /// Length given.
        len: u8,
    },
    /// FD flags above 0xF (they are written as one hex digit).
    FdFlags {
        /// Flags given.
        flags: u8,
    },
    /// Error class bits outside `CAN_ERR_MASK`.
    ErrorClass {
        /// Class given.
        class: u32,
    },
    /// A raw DLC outside 9..=15, or on a frame that is not a classical data or remote
    /// frame of length 8.
    Len8Dlc {
        /// DLC given.
        dlc: u8,
    },
}

impl fmt::Display for LogFrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("CAN log frame: ")?;
        match *self {
            LogFrameError::TooLong { len, max } => {
                write!(f, "{len} data bytes, this frame kind carries at most {max}")
            }
            LogFrameError::RemoteLength { len } => {
                write!(f, "remote frame length {len} is above 8")
            }
            LogFrameError::FdFlags { flags } => {
                write!(f, "CAN FD flags 0x{flags:02X} do not fit one hex digit")
            }
            LogFrameError::ErrorClass { class } => {
                write!(f, "error class 0x{class:08X} has bits outside 0x1FFFFFFF")
            }
            LogFrameError::Len8Dlc { dlc } => write!(
                f,
                "raw DLC {dlc} needs a classical 8-byte frame and a value of 9..15"
            ),
        }
    }
}

impl std::error::Error for LogFrameError {}

impl LogFrame {
    fn build(id: u32, extended: bool, kind: FrameKind, bytes: &[u8], max: usize) -> Self {
        let mut data = [0u8; CANFD_MAX_DLEN];
        let n = bytes.len().min(max).min(CANFD_MAX_DLEN);
        if let (Some(dst), Some(src)) = (data.get_mut(..n), bytes.get(..n)) {
            dst.copy_from_slice(src);
        }
        LogFrame {
            id,
            extended,
            kind,
            len: u8::try_from(n).unwrap_or(0),
            data,
            len8_dlc: 0,
        }
    }

    /// A classical data frame with up to 8 bytes.
    pub fn new_data(id: CanId, data: &[u8]) -> Result<LogFrame, LogFrameError> {
        if data.len() > CAN_MAX_DLEN {
            return Err(LogFrameError::TooLong {
                len: data.len(),
                max: CAN_MAX_DLEN,
            });
        }
        Ok(Self::build(
            id.raw,
            id.extended,
            FrameKind::Data,
            data,
            CAN_MAX_DLEN,
        ))
    }

    /// A remote frame requesting `len` (0..=8) bytes.
    pub fn new_remote(id: CanId, len: u8) -> Result<LogFrame, LogFrameError> {
        if usize::from(len) > CAN_MAX_DLEN {
            return Err(LogFrameError::RemoteLength { len });
        }
        let mut f = Self::build(id.raw, id.extended, FrameKind::Remote, &[], 0);
        f.len = len;
        Ok(f)
    }

    /// A CAN FD frame with flags 0..=0xF and up to 64 bytes.
    pub fn new_fd(id: CanId, flags: u8, data: &[u8]) -> Result<LogFrame, LogFrameError> {
        if flags > 0xF {
            return Err(LogFrameError::FdFlags { flags });
        }
        if data.len() > CANFD_MAX_DLEN {
            return Err(LogFrameError::TooLong {
                len: data.len(),
                max: CANFD_MAX_DLEN,
            });
        }
        Ok(Self::build(
            id.raw,
            id.extended,
            FrameKind::Fd { flags },
            data,
            CANFD_MAX_DLEN,
        ))
    }

    /// An error frame with error class `class` (the `CAN_ERR_*` bits, without
    /// `CAN_ERR_FLAG`) and up to 8 data bytes (normally 8).
    pub fn new_error(class: u32, data: &[u8]) -> Result<LogFrame, LogFrameError> {
        if class & !CAN_ERR_MASK != 0 {
            return Err(LogFrameError::ErrorClass { class });
        }
        if data.len() > CAN_MAX_DLEN {
            return Err(LogFrameError::TooLong {
                len: data.len(),
                max: CAN_MAX_DLEN,
            });
        }
        Ok(Self::build(
            class,
            true,
            FrameKind::Error,
            data,
            CAN_MAX_DLEN,
        ))
    }

    /// Sets the raw DLC (9..=15) of a classical data or remote frame of length 8
    /// (`123#1122334455667788_E`).
    pub fn with_len8_dlc(mut self, dlc: u8) -> Result<LogFrame, LogFrameError> {
        let classical = matches!(self.kind, FrameKind::Data | FrameKind::Remote);
        if !classical || usize::from(self.len) != CAN_MAX_DLEN || !(9..=15).contains(&dlc) {
            return Err(LogFrameError::Len8Dlc { dlc });
        }
        self.len8_dlc = dlc;
        Ok(self)
    }

    /// The kind of frame.
    pub const fn kind(&self) -> FrameKind {
        self.kind
    }

    /// The identifier; `None` for error frames (see [`LogFrame::error`]).
    pub const fn id(&self) -> Option<CanId> {
        match self.kind {
            FrameKind::Error => None,
            _ => Some(CanId {
                raw: self.id,
                extended: self.extended,
            }),
        }
    }

    /// The Linux `can_id`: id plus `CAN_EFF_FLAG`, `CAN_RTR_FLAG` or `CAN_ERR_FLAG`.
    pub const fn can_id(&self) -> u32 {
        match self.kind {
            FrameKind::Error => self.id | CAN_ERR_FLAG,
            _ => {
                let eff = if self.extended { CAN_EFF_FLAG } else { 0 };
                let rtr = if matches!(self.kind, FrameKind::Remote) {
                    CAN_RTR_FLAG
                } else {
                    0
                };
                self.id | eff | rtr
            }
        }
    }

    /// The payload (empty for remote frames).
    pub fn data(&self) -> &[u8] {
        match self.kind {
            FrameKind::Remote => &[],
            _ => self.data.get(..usize::from(self.len)).unwrap_or(&[]),
        }
    }

    /// Payload length; for remote frames the requested length (DLC).
    pub const fn len(&self) -> u8 {
        self.len
    }

    /// True if the length is 0.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The raw DLC 9..=15 of an 8-byte classical frame, if one was given.
    pub const fn len8_dlc(&self) -> Option<u8> {
        if self.len8_dlc == 0 {
            None
        } else {
            Some(self.len8_dlc)
        }
    }

    /// The error frame decoded, if this is one.
    pub fn error(&self) -> Option<BusError> {
        match self.kind {
            FrameKind::Error => Some(BusError::decode(self.id, self.data())),
            _ => None,
        }
    }
}

impl fmt::Debug for LogFrame {
    /// The frame in candump text, e.g. `LogFrame(123#DEADBEEF)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("LogFrame(")?;
        fmt_frame(self, f)?;
        f.write_str(")")
    }
}

/// The frame in candump text (`123#DEADBEEF`), as [`write_frame`](super::write_frame) writes it.
impl fmt::Display for LogFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt_frame(self, f)
    }
}

/// Every classic frame of a transport is a log frame (data, remote with its length, or
/// error frame with its class).
impl From<CanFrame> for LogFrame {
    fn from(f: CanFrame) -> LogFrame {
        let kind = match f.kind() {
            Kind::Data => FrameKind::Data,
            Kind::Remote => FrameKind::Remote,
            Kind::Error => FrameKind::Error,
        };
        let mut frame = LogFrame::build(f.id(), f.is_extended(), kind, f.data(), CAN_MAX_DLEN);
        if kind == FrameKind::Remote {
            frame.len = u8::try_from(f.len()).unwrap_or(0);
        }
        frame
    }
}

/// Why a [`LogFrame`] is not a classic [`CanFrame`]: it is a CAN FD frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotClassicCan {
    /// The FD frame's id.
    pub id: CanId,
    /// Its payload length.
    pub len: u8,
}

impl fmt::Display for NotClassicCan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "CAN FD frame (id 0x{:X}, {} bytes) is not a classic CAN frame",
            self.id.raw(),
            self.len
        )
    }
}

impl std::error::Error for NotClassicCan {}

/// The classic frame a log line holds: data (a raw DLC `_X` is not carried, the 8 bytes
/// are), remote, error; a CAN FD frame is refused.
impl TryFrom<&LogFrame> for CanFrame {
    type Error = NotClassicCan;

    fn try_from(f: &LogFrame) -> Result<CanFrame, NotClassicCan> {
        let id = f.id;
        let fd = || NotClassicCan {
            id: CanId {
                raw: id,
                extended: f.extended,
            },
            len: f.len,
        };
        // The log frame's invariants (id in range for its format, at most 8 bytes for a
        // classic kind) are CanFrame's, so these constructors succeed; FD fails cleanly.
        match f.kind {
            FrameKind::Data => CanFrame::with_id(id, f.extended, Kind::Data, f.data()),
            FrameKind::Remote => CanFrame::new_remote(id, f.extended, f.len),
            FrameKind::Error => CanFrame::new_error(id, f.data()),
            FrameKind::Fd { .. } => return Err(fd()),
        }
        .map_err(|_| fd())
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::candump::text::{parse_frame, write_frame};

    fn std_id(id: u16) -> CanId {
        CanId::standard(id).unwrap()
    }

    #[test]
    fn test_constructors() {
        let id = std_id(0x7FF);
        assert!(CanId::standard(0x800).is_none());
        assert!(CanId::extended(0x2000_0000).is_none());
        assert_eq!(
            LogFrame::new_data(id, &[0; 9]),
            Err(LogFrameError::TooLong { len: 9, max: 8 })
        );
        assert_eq!(
            LogFrame::new_remote(id, 9),
            Err(LogFrameError::RemoteLength { len: 9 })
        );
        assert_eq!(
            LogFrame::new_fd(id, 0x10, &[]),
            Err(LogFrameError::FdFlags { flags: 0x10 })
        );
        assert_eq!(
            LogFrame::new_error(0x2000_0000, &[]),
            Err(LogFrameError::ErrorClass { class: 0x2000_0000 })
        );
        assert_eq!(
            LogFrame::new_data(id, &[0; 7]).unwrap().with_len8_dlc(9),
            Err(LogFrameError::Len8Dlc { dlc: 9 })
        );
        assert!(
            LogFrame::new_data(id, &[0; 8])
                .unwrap()
                .with_len8_dlc(16)
                .is_err()
        );
        let f = LogFrame::new_remote(id, 8)
            .unwrap()
            .with_len8_dlc(15)
            .unwrap();
        let mut s = String::new();
        write_frame(&f, &mut s);
        assert_eq!(s, "7FF#R8_F");
        assert_eq!(format!("{f:?}"), "LogFrame(7FF#R8_F)");
        assert_eq!(
            LogFrameError::TooLong { len: 9, max: 8 }.to_string(),
            "CAN log frame: 9 data bytes, this frame kind carries at most 8"
        );
    }

    #[test]
    fn transport_frames_convert_both_ways() {
        let cases = [
            CanFrame::new(0x601, &[0x2B, 0x40, 0x60, 0, 6, 0, 0, 0]).unwrap(),
            CanFrame::new(0x080, &[]).unwrap(),
            CanFrame::new_extended(0x1234_5678, &[1, 2, 3]).unwrap(),
            CanFrame::new_extended(0x123, &[]).unwrap(),
            CanFrame::new_remote(0x701, false, 4).unwrap(),
            CanFrame::new_error(0x244, &[0, 0x20, 0, 0, 0, 0, 200, 12]).unwrap(),
        ];
        let texts = [
            "601#2B40600006000000",
            "080#",
            "12345678#010203",
            "00000123#",
            "701#R4",
            "20000244#002000000000C80C",
        ];
        for (f, text) in cases.iter().zip(texts) {
            let log = LogFrame::from(*f);
            assert_eq!(log.to_string(), text);
            assert_eq!(f.to_string(), text, "one notation for both types");
            assert_eq!(log.can_id(), f.raw_id(), "{text}");
            assert_eq!(CanFrame::try_from(&log), Ok(*f), "{text}");
            assert_eq!(parse_frame(text), Ok(log));
        }
        let e = LogFrame::from(cases[5]).error().unwrap();
        assert!(e.bus_off && e.error_passive);
        assert_eq!(e, cases[5].bus_error().unwrap());
        // A raw DLC is not carried, the 8 bytes are.
        let dlc = parse_frame("123#1122334455667788_E").unwrap();
        assert_eq!(
            CanFrame::try_from(&dlc).unwrap().data(),
            &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88]
        );
        let fd = parse_frame("123##5112233").unwrap();
        assert_eq!(
            CanFrame::try_from(&fd).unwrap_err().to_string(),
            "CAN FD frame (id 0x123, 3 bytes) is not a classic CAN frame"
        );
    }

    proptest::proptest! {
        #[test]
        fn classic_log_frames_convert_to_transport_frames_and_back(f in crate::candump::line::test::log_frame()) {
            match CanFrame::try_from(&f) {
                Ok(can) => {
                    proptest::prop_assert!(!matches!(f.kind(), FrameKind::Fd { .. }), "FD converted");
                    proptest::prop_assert_eq!(can.raw_id(), f.can_id());
                    proptest::prop_assert_eq!(can.data(), f.data());
                    if f.len8_dlc().is_none() {
                        proptest::prop_assert_eq!(LogFrame::from(can), f);
                    }
                }
                Err(_) => proptest::prop_assert!(matches!(f.kind(), FrameKind::Fd { .. }), "classic refused"),
            }
        }
    }
}
