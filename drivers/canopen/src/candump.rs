//! The `candump -L` log format of linux-can/can-utils: parse and write one line per frame,
//! and read a whole log from any [`BufRead`].
//!
//! ```text
//! (1735270496.916858) vcan0 123#DEADBEEF
//! (1735270496.916858123) can0 12345678#00
//! (1735270496.916858) can0 123#R4
//! (1735270496.916858) can0 123##5112233
//! (1735270496.916858) can0 20000040#0000000000000000 R
//! ```
//!
//! A line is `(<seconds>.<fraction>) <iface> <frame>` followed, with `candump -x`, by ` R`
//! (received) or ` T` (sent by this host). Sources (linux-can/can-utils @95aae6b):
//! `candump.c` (`sprint_timestamp`, the log output), `lib.c` (`parse_canframe`,
//! `snprintf_canframe`), `lib.h` (the frame grammar), `canplayer.c` / `log2asc.c` (how logs are
//! read back).
//!
//! # Timestamp
//!
//! `candump` prints `(%010llu.%06llu)` (microseconds), or with `-N` nine fractional digits
//! (nanoseconds); `-t z` logs print the seconds as `%03llu`. Like `canplayer`, which rejects
//! other widths ("timestamp format in logfile requires 6 or 9 decimal places"), the parser
//! accepts exactly 6 or 9 fractional digits and any number of seconds digits. The record keeps
//! the time as `u64` nanoseconds since the epoch (enough until the year 2554) and the
//! [`Precision`] it had. [`write_line`] always pads the seconds to 10 digits (absolute mode);
//! writing nanoseconds at [`Precision::Micros`] truncates, as `candump` does.
//!
//! # Interface
//!
//! Any run of non-blank characters. `candump` right-aligns interface names to the longest
//! one it listens on (`%*s`), so the parser accepts any amount of blank space between fields;
//! [`write_line`] writes single spaces.
//!
//! # Frame (`parse_canframe` semantics, stricter)
//!
//! | text | frame |
//! |---|---|
//! | `123#DEADBEEF` | standard (11-bit) id: exactly 3 hex digits, at most 0x7FF |
//! | `12345678#00` | extended (29-bit) id: exactly 8 hex digits, at most 0x1FFFFFFF |
//! | `000#` | no data |
//! | `123#11.22.33` | one optional `.` before each byte (never written) |
//! | `123#1122334455667788_E` | 8 bytes plus a raw DLC 9..F (`len8_dlc`) |
//! | `123#R`, `123#R4`, `123#R8_9` | remote: optional length 0..8 (not written when 0), raw DLC after 8; `r` accepted |
//! | `123##5112233` | CAN FD: `##`, one hex digit of flags, 0..64 bytes |
//! | `20000040#…` | error frame: 8 digits with `CAN_ERR_FLAG` 0x20000000, data ≤ 8 bytes |
//!
//! Hex digits are read in either case and written in upper case, as `candump` prints them.
//! Where `parse_canframe` silently accepts something `candump` never prints, this parser
//! fails instead: ids wider than their format (`FFF#`, `80000123#`), data after the 8th
//! (or 64th) byte, a character other than the length digit after `R`, a raw DLC outside
//! 9..F, remote or FD error frames. CAN XL frames (5-digit id, `45123#81:00:12345678#…`) are
//! rejected with [`CandumpError::CanXlUnsupported`]. CAN FD lengths are not restricted to the
//! valid DLC lengths (any 0..64 byte count is accepted, as `parse_canframe` does). The FD
//! flags digit is kept raw: current `candump` sets `CANFD_FDF` (0x4), so `##5` is FDF|BRS
//! where older versions printed `##1`.
//!
//! # Trailing tokens
//!
//! After the frame, a lone `R` or `T` token becomes the record's [`Direction`]; anything else
//! is kept verbatim (trimmed) in [`LogRecord::trailing`] and written back, never an error.
//!
//! # Reading a file
//!
//! [`Reader`] yields one record per line. As `canplayer` and `log2asc` do, it skips lines
//! that do not start with `(` (blank lines, comments, `candump`'s `DROPCOUNT: …` notices)
//! and counts them; the frames `DROPCOUNT` lines report lost are summed in
//! [`Reader::dropped_frames`]. Errors carry the line number: `candump log line 12: bad hex
//! digit 'G' in data`. Lines are limited to [`MAX_LINE_LEN`] bytes so memory stays bounded.
//!
//! # No panics
//!
//! No input makes any function here panic: all indexing is checked (`get`), there is no
//! `unwrap` on input and arithmetic on input values is checked. Bad input is a typed error
//! naming the field, the character and (from [`Reader`]) the line. The fuzz target
//! `fuzz/fuzz_targets/candump.rs` exercises this.
//!
//! This file depends on nothing but `std`; it does not use the rest of its crate.

use std::fmt::{self, Write as _};
use std::io::{self, BufRead};

/// Extended frame format flag in a Linux `can_id`.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Remote transmission request flag in a Linux `can_id`.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Error frame flag in a Linux `can_id`.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Largest standard (11-bit) id.
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;
/// Largest extended (29-bit) id.
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
/// Bits of an error frame's `can_id` that carry the error class.
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;
/// Largest classical CAN payload.
pub const CAN_MAX_DLEN: usize = 8;
/// Largest CAN FD payload.
pub const CANFD_MAX_DLEN: usize = 64;
/// CAN FD flag: bit rate switch.
pub const CANFD_BRS: u8 = 0x01;
/// CAN FD flag: error state indicator.
pub const CANFD_ESI: u8 = 0x02;
/// CAN FD flag: FD frame (set by current `candump` in every FD frame it prints).
pub const CANFD_FDF: u8 = 0x04;
/// Longest line [`Reader`] accepts, newline included.
pub const MAX_LINE_LEN: usize = 64 * 1024;

/// The error-frame bits of `linux/can/error.h` that [`CanError`] decodes.
pub mod err {
    /// Class (in the id): TX timeout, reported by the netdevice driver.
    pub const CAN_ERR_TX_TIMEOUT: u32 = 0x0000_0001;
    /// Class: lost arbitration; `data[0]` is the bit number (0 = unspecified).
    pub const CAN_ERR_LOSTARB: u32 = 0x0000_0002;
    /// Class: controller problems; `data[1]` holds `CAN_ERR_CRTL_*`.
    pub const CAN_ERR_CRTL: u32 = 0x0000_0004;
    /// Class: protocol violation; `data[2]` type (`CAN_ERR_PROT_*`), `data[3]` location.
    pub const CAN_ERR_PROT: u32 = 0x0000_0008;
    /// Class: transceiver status in `data[4]`.
    pub const CAN_ERR_TRX: u32 = 0x0000_0010;
    /// Class: no ACK received on transmission.
    pub const CAN_ERR_ACK: u32 = 0x0000_0020;
    /// Class: bus off.
    pub const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
    /// Class: bus error (may flood).
    pub const CAN_ERR_BUSERROR: u32 = 0x0000_0080;
    /// Class: controller restarted.
    pub const CAN_ERR_RESTARTED: u32 = 0x0000_0100;
    /// Class: error counters valid, TX in `data[6]`, RX in `data[7]`.
    pub const CAN_ERR_CNT: u32 = 0x0000_0200;

    /// `data[1]`: RX buffer overflow.
    pub const CAN_ERR_CRTL_RX_OVERFLOW: u8 = 0x01;
    /// `data[1]`: TX buffer overflow.
    pub const CAN_ERR_CRTL_TX_OVERFLOW: u8 = 0x02;
    /// `data[1]`: reached warning level for RX errors.
    pub const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
    /// `data[1]`: reached warning level for TX errors.
    pub const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
    /// `data[1]`: reached error passive status RX.
    pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
    /// `data[1]`: reached error passive status TX.
    pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
    /// `data[1]`: recovered to error active state.
    pub const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;

    /// `data[2]`: single bit error.
    pub const CAN_ERR_PROT_BIT: u8 = 0x01;
    /// `data[2]`: frame format error.
    pub const CAN_ERR_PROT_FORM: u8 = 0x02;
    /// `data[2]`: bit stuffing error.
    pub const CAN_ERR_PROT_STUFF: u8 = 0x04;
    /// `data[2]`: unable to send dominant bit.
    pub const CAN_ERR_PROT_BIT0: u8 = 0x08;
    /// `data[2]`: unable to send recessive bit.
    pub const CAN_ERR_PROT_BIT1: u8 = 0x10;
    /// `data[2]`: bus overload.
    pub const CAN_ERR_PROT_OVERLOAD: u8 = 0x20;
    /// `data[2]`: active error announcement.
    pub const CAN_ERR_PROT_ACTIVE: u8 = 0x40;
    /// `data[2]`: error occurred on transmission.
    pub const CAN_ERR_PROT_TX: u8 = 0x80;
}

const CRTL_NAMES: [(u8, &str); 7] = [
    (err::CAN_ERR_CRTL_RX_OVERFLOW, "RX buffer overflow"),
    (err::CAN_ERR_CRTL_TX_OVERFLOW, "TX buffer overflow"),
    (err::CAN_ERR_CRTL_RX_WARNING, "RX error warning"),
    (err::CAN_ERR_CRTL_TX_WARNING, "TX error warning"),
    (err::CAN_ERR_CRTL_RX_PASSIVE, "RX error passive"),
    (err::CAN_ERR_CRTL_TX_PASSIVE, "TX error passive"),
    (err::CAN_ERR_CRTL_ACTIVE, "back to error active"),
];

const PROT_NAMES: [(u8, &str); 8] = [
    (err::CAN_ERR_PROT_BIT, "single bit error"),
    (err::CAN_ERR_PROT_FORM, "frame format error"),
    (err::CAN_ERR_PROT_STUFF, "bit stuffing error"),
    (err::CAN_ERR_PROT_BIT0, "unable to send dominant bit"),
    (err::CAN_ERR_PROT_BIT1, "unable to send recessive bit"),
    (err::CAN_ERR_PROT_OVERLOAD, "bus overload"),
    (err::CAN_ERR_PROT_ACTIVE, "active error announcement"),
    (err::CAN_ERR_PROT_TX, "on transmission"),
];

/// `data[3]` protocol error locations (`CAN_ERR_PROT_LOC_*`).
fn prot_location_name(loc: u8) -> Option<&'static str> {
    Some(match loc {
        0x00 => "unspecified",
        0x03 => "start of frame",
        0x02 => "ID bits 28-21",
        0x06 => "ID bits 20-18",
        0x04 => "substitute RTR",
        0x05 => "identifier extension",
        0x07 => "ID bits 17-13",
        0x0F => "ID bits 12-5",
        0x0E => "ID bits 4-0",
        0x0C => "RTR",
        0x0D => "reserved bit 1",
        0x09 => "reserved bit 0",
        0x0B => "data length code",
        0x0A => "data section",
        0x08 => "CRC sequence",
        0x18 => "CRC delimiter",
        0x19 => "ACK slot",
        0x1B => "ACK delimiter",
        0x1A => "end of frame",
        0x12 => "intermission",
        _ => return None,
    })
}

/// `data[4]` transceiver states (`CAN_ERR_TRX_*`).
fn trx_name(trx: u8) -> Option<&'static str> {
    Some(match trx {
        0x00 => "unspecified",
        0x04 => "CANH no wire",
        0x05 => "CANH short to BAT",
        0x06 => "CANH short to VCC",
        0x07 => "CANH short to GND",
        0x40 => "CANL no wire",
        0x50 => "CANL short to BAT",
        0x60 => "CANL short to VCC",
        0x70 => "CANL short to GND",
        0x80 => "CANL short to CANH",
        _ => return None,
    })
}

/// How many fractional digits a timestamp has: what `candump` prints by default (6) or
/// with `-N` (9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Precision {
    /// Six digits, microseconds (`candump` default).
    #[default]
    Micros,
    /// Nine digits, nanoseconds (`candump -N`).
    Nanos,
}

impl Precision {
    /// 6 or 9.
    pub const fn digits(self) -> u8 {
        match self {
            Precision::Micros => 6,
            Precision::Nanos => 9,
        }
    }
}

/// Direction token `candump -x` appends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// ` R`: received.
    Rx,
    /// ` T`: transmitted by this host (`MSG_DONTROUTE`).
    Tx,
}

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
    /// Error frame (`CAN_ERR_FLAG`): the id carries the error class, see [`CanError`].
    Error,
}

/// One frame of a log line, always consistent (built by [`parse_frame`] or the checked
/// constructors).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct LogFrame {
    /// Id without flags; for error frames the error class.
    id: u32,
    extended: bool,
    kind: FrameKind,
    len: u8,
    data: [u8; CANFD_MAX_DLEN],
    len8_dlc: u8,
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
    pub fn error(&self) -> Option<CanError> {
        match self.kind {
            FrameKind::Error => {
                let mut data = [0u8; CAN_MAX_DLEN];
                let src = self.data();
                let n = src.len().min(CAN_MAX_DLEN);
                if let (Some(d), Some(s)) = (data.get_mut(..n), src.get(..n)) {
                    d.copy_from_slice(s);
                }
                Some(CanError {
                    class: self.id,
                    data,
                })
            }
            _ => None,
        }
    }
}

impl fmt::Debug for LogFrame {
    /// The frame in candump text, e.g. `LogFrame(123#DEADBEEF)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut s = String::new();
        write_frame(self, &mut s);
        write!(f, "LogFrame({s})")
    }
}

/// An error frame decoded per `linux/can/error.h`. Data bytes missing from a short error
/// frame read as 0.
///
/// The class bits (in the id) say which `data` bytes are meaningful: `CAN_ERR_LOSTARB` →
/// `data[0]` bit number; `CAN_ERR_CRTL` → `data[1]` controller status; `CAN_ERR_PROT` →
/// `data[2]` violation type and `data[3]` location; `CAN_ERR_TRX` → `data[4]` transceiver
/// status; `CAN_ERR_CNT` → `data[6]` TX and `data[7]` RX error counters. `CAN_ERR_TX_TIMEOUT`,
/// `CAN_ERR_ACK` (no ACK), `CAN_ERR_BUSOFF` (0x40), `CAN_ERR_BUSERROR` and
/// `CAN_ERR_RESTARTED` are flags only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanError {
    class: u32,
    data: [u8; CAN_MAX_DLEN],
}

impl CanError {
    /// The class bits (`can_id & CAN_ERR_MASK`).
    pub const fn class(&self) -> u32 {
        self.class
    }

    /// The 8 data bytes.
    pub const fn data(&self) -> [u8; CAN_MAX_DLEN] {
        self.data
    }

    const fn has(&self, bit: u32) -> bool {
        self.class & bit != 0
    }

    /// `CAN_ERR_TX_TIMEOUT`.
    pub const fn tx_timeout(&self) -> bool {
        self.has(err::CAN_ERR_TX_TIMEOUT)
    }

    /// `CAN_ERR_LOSTARB`: the bit number where arbitration was lost (0 = unspecified).
    pub const fn lost_arbitration(&self) -> Option<u8> {
        if self.has(err::CAN_ERR_LOSTARB) {
            Some(self.data[0])
        } else {
            None
        }
    }

    /// `CAN_ERR_CRTL`: the controller status bits (`err::CAN_ERR_CRTL_*`).
    pub const fn controller(&self) -> Option<u8> {
        if self.has(err::CAN_ERR_CRTL) {
            Some(self.data[1])
        } else {
            None
        }
    }

    /// `CAN_ERR_PROT`: violation type bits (`err::CAN_ERR_PROT_*`) and location.
    pub const fn protocol(&self) -> Option<(u8, u8)> {
        if self.has(err::CAN_ERR_PROT) {
            Some((self.data[2], self.data[3]))
        } else {
            None
        }
    }

    /// `CAN_ERR_TRX`: transceiver status.
    pub const fn transceiver(&self) -> Option<u8> {
        if self.has(err::CAN_ERR_TRX) {
            Some(self.data[4])
        } else {
            None
        }
    }

    /// `CAN_ERR_ACK`: no ACK received on transmission.
    pub const fn no_ack(&self) -> bool {
        self.has(err::CAN_ERR_ACK)
    }

    /// `CAN_ERR_BUSOFF`.
    pub const fn bus_off(&self) -> bool {
        self.has(err::CAN_ERR_BUSOFF)
    }

    /// `CAN_ERR_BUSERROR`.
    pub const fn bus_error(&self) -> bool {
        self.has(err::CAN_ERR_BUSERROR)
    }

    /// `CAN_ERR_RESTARTED`.
    pub const fn restarted(&self) -> bool {
        self.has(err::CAN_ERR_RESTARTED)
    }

    /// `CAN_ERR_CNT`: TX and RX error counters.
    pub const fn counters(&self) -> Option<(u8, u8)> {
        if self.has(err::CAN_ERR_CNT) {
            Some((self.data[6], self.data[7]))
        } else {
            None
        }
    }
}

fn write_bit_names(f: &mut fmt::Formatter<'_>, bits: u8, names: &[(u8, &str)]) -> fmt::Result {
    let mut first = true;
    let mut known = 0u8;
    for &(bit, name) in names {
        known |= bit;
        if bits & bit != 0 {
            if !first {
                f.write_str(", ")?;
            }
            f.write_str(name)?;
            first = false;
        }
    }
    let unknown = bits & !known;
    if unknown != 0 {
        if !first {
            f.write_str(", ")?;
        }
        write!(f, "0x{unknown:02X}")?;
        first = false;
    }
    if first {
        f.write_str("unspecified")?;
    }
    Ok(())
}

impl fmt::Display for CanError {
    /// A summary such as `bus-off; controller problem (RX error passive, TX error warning)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = 0;
        let mut sep = |f: &mut fmt::Formatter<'_>| -> fmt::Result {
            parts += 1;
            if parts > 1 { f.write_str("; ") } else { Ok(()) }
        };
        if self.tx_timeout() {
            sep(f)?;
            f.write_str("TX timeout")?;
        }
        if let Some(bit) = self.lost_arbitration() {
            sep(f)?;
            if bit == 0 {
                f.write_str("lost arbitration")?;
            } else {
                write!(f, "lost arbitration at bit {bit}")?;
            }
        }
        if let Some(bits) = self.controller() {
            sep(f)?;
            f.write_str("controller problem (")?;
            write_bit_names(f, bits, &CRTL_NAMES)?;
            f.write_str(")")?;
        }
        if let Some((kind, loc)) = self.protocol() {
            sep(f)?;
            f.write_str("protocol violation (")?;
            write_bit_names(f, kind, &PROT_NAMES)?;
            match prot_location_name(loc) {
                Some(name) => write!(f, "; location {name})")?,
                None => write!(f, "; location 0x{loc:02X})")?,
            }
        }
        if let Some(trx) = self.transceiver() {
            sep(f)?;
            match trx_name(trx) {
                Some(name) => write!(f, "transceiver {name}")?,
                None => write!(f, "transceiver status 0x{trx:02X}")?,
            }
        }
        if self.no_ack() {
            sep(f)?;
            f.write_str("no ACK on transmission")?;
        }
        if self.bus_off() {
            sep(f)?;
            f.write_str("bus-off")?;
        }
        if self.bus_error() {
            sep(f)?;
            f.write_str("bus error")?;
        }
        if self.restarted() {
            sep(f)?;
            f.write_str("controller restarted")?;
        }
        if let Some((tx, rx)) = self.counters() {
            sep(f)?;
            write!(f, "error counters TX {tx} RX {rx}")?;
        }
        let unknown = self.class & !0x3FF;
        if unknown != 0 {
            sep(f)?;
            write!(f, "unknown class bits 0x{unknown:08X}")?;
        }
        if parts == 0 {
            f.write_str("error frame without class bits")?;
        }
        Ok(())
    }
}

/// One line of a `candump -L` log.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct LogRecord {
    /// Time of the frame, nanoseconds since the Unix epoch (or since the first frame for
    /// `candump -t z` logs).
    pub timestamp_ns: u64,
    /// How many fractional digits the timestamp had (or should be written with).
    pub precision: Precision,
    /// Interface name, e.g. `can0`: non-empty, no blanks.
    pub iface: String,
    /// The frame.
    pub frame: LogFrame,
    /// `R` / `T` from `candump -x`, if present.
    pub direction: Option<Direction>,
    /// Any further text after the frame (and direction), trimmed; empty if none.
    pub trailing: String,
}

/// Which part of a frame a parse error is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Field {
    /// The CAN id before `#`.
    Id,
    /// The data bytes.
    Data,
    /// The CAN FD flags digit after `##`.
    FdFlags,
    /// The length digit after `R`.
    RemoteLength,
    /// The raw DLC digit after `_`.
    RawDlc,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::Id => "CAN id",
            Field::Data => "data",
            Field::FdFlags => "CAN FD flags",
            Field::RemoteLength => "remote frame length",
            Field::RawDlc => "raw DLC",
        })
    }
}

/// Why a line (or a frame) could not be parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CandumpError {
    /// The line is empty.
    EmptyLine,
    /// The line contains a line break before its end.
    EmbeddedNewline,
    /// The line does not start with `(`.
    NoTimestamp {
        /// First character of the line.
        found: char,
    },
    /// No `)` closes the timestamp.
    TimestampUnclosed,
    /// The timestamp has no `.`.
    TimestampNoPoint,
    /// The timestamp has no digits before the `.`.
    TimestampNoSeconds,
    /// A character in the timestamp is not a decimal digit.
    TimestampBadDigit {
        /// The character.
        ch: char,
    },
    /// The fraction does not have 6 or 9 digits.
    TimestampFractionDigits {
        /// Digits found.
        digits: usize,
    },
    /// The timestamp does not fit `u64` nanoseconds.
    TimestampOutOfRange,
    /// Something other than a blank follows the `)`.
    NoSpaceAfterTimestamp {
        /// The character.
        found: char,
    },
    /// Nothing follows the timestamp.
    MissingInterface,
    /// Nothing follows the interface name.
    MissingFrame,
    /// The frame has no `#` after the id.
    MissingIdDelimiter,
    /// The id has a number of digits other than 3 or 8.
    BadIdLength {
        /// Digits found.
        digits: usize,
    },
    /// A 5-digit id: a CAN XL frame, which this module does not read.
    CanXlUnsupported,
    /// A character that is not a hex digit where one is required.
    BadHexDigit {
        /// Where.
        field: Field,
        /// The character.
        ch: char,
    },
    /// The frame ends in the middle of a field (e.g. an odd number of data digits).
    UnexpectedEnd {
        /// Where.
        field: Field,
    },
    /// A character that has no place there (e.g. after a remote frame's length).
    UnexpectedChar {
        /// After which field.
        field: Field,
        /// The character.
        ch: char,
    },
    /// A 3-digit id above 0x7FF.
    StandardIdTooLarge {
        /// The id.
        id: u32,
    },
    /// An 8-digit id with bits above bit 28 other than the error flag 0x20000000.
    ExtendedIdFlags {
        /// The 8-digit value.
        id: u32,
    },
    /// More data bytes than the frame carries.
    TooManyDataBytes {
        /// 8 (classical, error) or 64 (FD).
        max: usize,
    },
    /// A remote frame length digit above 8.
    BadRemoteLength {
        /// The character.
        ch: char,
    },
    /// A raw DLC digit outside 9..F.
    BadRawDlc {
        /// The character.
        ch: char,
    },
    /// A raw DLC (`_X`) on a frame that is not a classical data or remote frame of
    /// exactly 8 bytes.
    RawDlcNotAllowed,
    /// An error frame (`CAN_ERR_FLAG`) written as remote or CAN FD.
    ErrorFrameNotClassical,
}

impl CandumpError {
    fn describe(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            CandumpError::EmptyLine => f.write_str("empty line"),
            CandumpError::EmbeddedNewline => f.write_str("line break inside the line"),
            CandumpError::NoTimestamp { found } => {
                write!(f, "line starts with {found:?}, want '(' and a timestamp")
            }
            CandumpError::TimestampUnclosed => f.write_str("timestamp has no closing ')'"),
            CandumpError::TimestampNoPoint => f.write_str("timestamp has no '.'"),
            CandumpError::TimestampNoSeconds => {
                f.write_str("timestamp has no seconds before the '.'")
            }
            CandumpError::TimestampBadDigit { ch } => {
                write!(f, "bad digit {ch:?} in timestamp")
            }
            CandumpError::TimestampFractionDigits { digits } => write!(
                f,
                "timestamp has {digits} fractional digits, candump writes 6 or 9"
            ),
            CandumpError::TimestampOutOfRange => {
                f.write_str("timestamp does not fit in 64-bit nanoseconds")
            }
            CandumpError::NoSpaceAfterTimestamp { found } => {
                write!(f, "{found:?} right after the timestamp, want a space")
            }
            CandumpError::MissingInterface => f.write_str("no interface name after the timestamp"),
            CandumpError::MissingFrame => f.write_str("no frame after the interface name"),
            CandumpError::MissingIdDelimiter => f.write_str("no '#' after the CAN id"),
            CandumpError::BadIdLength { digits } => {
                write!(f, "CAN id has {digits} hex digits, want 3 or 8")
            }
            CandumpError::CanXlUnsupported => {
                f.write_str("5-digit id: CAN XL frames are not supported")
            }
            CandumpError::BadHexDigit { field, ch } => {
                write!(f, "bad hex digit {ch:?} in {field}")
            }
            CandumpError::UnexpectedEnd { field } => match field {
                Field::Data => f.write_str("odd number of hex digits in data"),
                _ => write!(f, "frame ends inside the {field}"),
            },
            CandumpError::UnexpectedChar { field, ch } => {
                write!(f, "unexpected {ch:?} after the {field}")
            }
            CandumpError::StandardIdTooLarge { id } => {
                write!(f, "3-digit (standard) CAN id 0x{id:03X} is above 0x7FF")
            }
            CandumpError::ExtendedIdFlags { id } => write!(
                f,
                "8-digit CAN id 0x{id:08X} sets bits above 0x1FFFFFFF other than the error flag 0x20000000"
            ),
            CandumpError::TooManyDataBytes { max } => {
                write!(f, "more than {max} data bytes")
            }
            CandumpError::BadRemoteLength { ch } => {
                write!(f, "remote frame length {ch:?} is not 0..8")
            }
            CandumpError::BadRawDlc { ch } => write!(f, "raw DLC {ch:?} is not 9..F"),
            CandumpError::RawDlcNotAllowed => f.write_str(
                "raw DLC '_X' is only allowed on a classical data or remote frame of 8 bytes",
            ),
            CandumpError::ErrorFrameNotClassical => {
                f.write_str("error frame (id with 0x20000000) cannot be remote or CAN FD")
            }
        }
    }
}

impl fmt::Display for CandumpError {
    /// `candump log: bad hex digit 'G' in data`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("candump log: ")?;
        self.describe(f)
    }
}

impl std::error::Error for CandumpError {}

/// Why [`write_line`] refused a record (nothing was written).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteLineError {
    /// The interface name is empty.
    EmptyInterface,
    /// The interface name contains a blank or a line break.
    InterfaceHasBlank,
    /// The trailing text contains a line feed.
    TrailingHasLineBreak,
    /// The trailing text starts or ends with a blank.
    TrailingNotTrimmed,
    /// No direction is set but the trailing text starts with a lone `R` or `T`, which would
    /// read back as a direction.
    TrailingLooksLikeDirection,
}

impl fmt::Display for WriteLineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("candump log write: ")?;
        f.write_str(match self {
            WriteLineError::EmptyInterface => "empty interface name",
            WriteLineError::InterfaceHasBlank => "interface name contains a blank",
            WriteLineError::TrailingHasLineBreak => "trailing text contains a line break",
            WriteLineError::TrailingNotTrimmed => "trailing text starts or ends with a blank",
            WriteLineError::TrailingLooksLikeDirection => {
                "trailing text starts with a lone 'R' or 'T' but no direction is set"
            }
        })
    }
}

impl std::error::Error for WriteLineError {}

/// Blank as C's `isspace` (what `sscanf("%s")` in `canplayer` splits on).
const fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\x0B' | b'\x0C' | b'\r')
}

fn trim_blanks(s: &str) -> &str {
    s.trim_matches(|c: char| c.is_ascii() && is_blank(c as u8))
}

/// Splits off the first token: `(token, rest)`, `None` if only blanks remain.
fn next_token(s: &str) -> Option<(&str, &str)> {
    let s = s.trim_start_matches(|c: char| c.is_ascii() && is_blank(c as u8));
    if s.is_empty() {
        return None;
    }
    let end = s.bytes().position(is_blank).unwrap_or(s.len());
    Some((s.get(..end)?, s.get(end..).unwrap_or("")))
}

/// The character starting at byte `i` of `s` (U+FFFD if `i` is not a boundary).
fn char_at(s: &str, i: usize) -> char {
    s.get(i..)
        .and_then(|t| t.chars().next())
        .unwrap_or(char::REPLACEMENT_CHARACTER)
}

const fn hex_val(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'A'..=b'F' => Some(b - b'A' + 10),
        b'a'..=b'f' => Some(b - b'a' + 10),
        _ => None,
    }
}

const HEX_UPPER: &[u8; 16] = b"0123456789ABCDEF";

fn hex_digit(n: u8) -> char {
    char::from(HEX_UPPER[usize::from(n & 0xF)])
}

fn parse_timestamp(ts: &str) -> Result<(u64, Precision), CandumpError> {
    let (secs, frac) = ts.split_once('.').ok_or_else(|| {
        // Report a bad character before the missing point, if there is one.
        match ts.chars().find(|c| !c.is_ascii_digit()) {
            Some(ch) => CandumpError::TimestampBadDigit { ch },
            None => CandumpError::TimestampNoPoint,
        }
    })?;
    if secs.is_empty() {
        return Err(CandumpError::TimestampNoSeconds);
    }
    let mut seconds: u64 = 0;
    for ch in secs.chars() {
        let d = ch
            .to_digit(10)
            .ok_or(CandumpError::TimestampBadDigit { ch })?;
        seconds = seconds
            .checked_mul(10)
            .and_then(|s| s.checked_add(u64::from(d)))
            .ok_or(CandumpError::TimestampOutOfRange)?;
    }
    let mut fraction: u64 = 0;
    let mut digits = 0usize;
    for ch in frac.chars() {
        let d = ch
            .to_digit(10)
            .ok_or(CandumpError::TimestampBadDigit { ch })?;
        digits += 1;
        if digits <= 9 {
            fraction = fraction * 10 + u64::from(d);
        }
    }
    let (precision, sub_ns) = match digits {
        6 => (Precision::Micros, fraction * 1_000),
        9 => (Precision::Nanos, fraction),
        _ => return Err(CandumpError::TimestampFractionDigits { digits }),
    };
    let ns = seconds
        .checked_mul(1_000_000_000)
        .and_then(|n| n.checked_add(sub_ns))
        .ok_or(CandumpError::TimestampOutOfRange)?;
    Ok((ns, precision))
}

/// Parses data bytes starting at byte `i` of `s` into `out`; returns the count and the
/// raw DLC if `_X` follows 8 classical bytes.
fn parse_data(
    s: &str,
    mut i: usize,
    out: &mut [u8; CANFD_MAX_DLEN],
    max: usize,
    allow_raw_dlc: bool,
) -> Result<(usize, u8), CandumpError> {
    let b = s.as_bytes();
    let mut n = 0usize;
    loop {
        if b.get(i) == Some(&b'.') {
            i += 1;
        }
        let Some(&hi) = b.get(i) else {
            return Ok((n, 0));
        };
        if hi == b'_' {
            if !allow_raw_dlc || n != CAN_MAX_DLEN {
                return Err(CandumpError::RawDlcNotAllowed);
            }
            let Some(&d) = b.get(i + 1) else {
                return Err(CandumpError::UnexpectedEnd {
                    field: Field::RawDlc,
                });
            };
            let dlc = match hex_val(d) {
                Some(v @ 9..=15) => v,
                _ => {
                    return Err(CandumpError::BadRawDlc {
                        ch: char_at(s, i + 1),
                    });
                }
            };
            if b.get(i + 2).is_some() {
                return Err(CandumpError::UnexpectedChar {
                    field: Field::RawDlc,
                    ch: char_at(s, i + 2),
                });
            }
            return Ok((n, dlc));
        }
        let Some(h) = hex_val(hi) else {
            return Err(CandumpError::BadHexDigit {
                field: Field::Data,
                ch: char_at(s, i),
            });
        };
        if n >= max {
            return Err(CandumpError::TooManyDataBytes { max });
        }
        let Some(&lo) = b.get(i + 1) else {
            return Err(CandumpError::UnexpectedEnd { field: Field::Data });
        };
        let Some(l) = hex_val(lo) else {
            return Err(CandumpError::BadHexDigit {
                field: Field::Data,
                ch: char_at(s, i + 1),
            });
        };
        if let Some(slot) = out.get_mut(n) {
            *slot = (h << 4) | l;
        }
        n += 1;
        i += 2;
    }
}

/// Parses the frame part of a line (`123#DEADBEEF`, `123#R`, `123##1AA`, ...). See the
/// module documentation for the grammar.
pub fn parse_frame(s: &str) -> Result<LogFrame, CandumpError> {
    let b = s.as_bytes();
    let hash = b
        .iter()
        .position(|&c| c == b'#')
        .ok_or(CandumpError::MissingIdDelimiter)?;
    let mut id: u32 = 0;
    for (i, &c) in b.get(..hash).unwrap_or(&[]).iter().enumerate() {
        let Some(v) = hex_val(c) else {
            return Err(CandumpError::BadHexDigit {
                field: Field::Id,
                ch: char_at(s, i),
            });
        };
        // At most 8 digits are accumulated (longer ids are rejected below).
        if i < 8 {
            id = (id << 4) | u32::from(v);
        }
    }
    let (id, extended, error) = match hash {
        3 => {
            if id > CAN_SFF_MASK {
                return Err(CandumpError::StandardIdTooLarge { id });
            }
            (id, false, false)
        }
        8 => {
            if id & CAN_ERR_FLAG != 0 {
                if id & (CAN_EFF_FLAG | CAN_RTR_FLAG) != 0 {
                    return Err(CandumpError::ExtendedIdFlags { id });
                }
                (id & CAN_ERR_MASK, true, true)
            } else {
                if id > CAN_EFF_MASK {
                    return Err(CandumpError::ExtendedIdFlags { id });
                }
                (id, true, false)
            }
        }
        5 => return Err(CandumpError::CanXlUnsupported),
        digits => return Err(CandumpError::BadIdLength { digits }),
    };
    let start = hash + 1;
    let mut data = [0u8; CANFD_MAX_DLEN];
    match b.get(start) {
        Some(b'R' | b'r') => {
            if error {
                return Err(CandumpError::ErrorFrameNotClassical);
            }
            let mut len = 0u8;
            let mut len8_dlc = 0u8;
            let mut i = start + 1;
            if let Some(&c) = b.get(i) {
                match c {
                    b'0'..=b'8' => len = c - b'0',
                    _ => {
                        return Err(CandumpError::BadRemoteLength { ch: char_at(s, i) });
                    }
                }
                i += 1;
                if let Some(&c) = b.get(i) {
                    if c != b'_' {
                        return Err(CandumpError::UnexpectedChar {
                            field: Field::RemoteLength,
                            ch: char_at(s, i),
                        });
                    }
                    if usize::from(len) != CAN_MAX_DLEN {
                        return Err(CandumpError::RawDlcNotAllowed);
                    }
                    let Some(&d) = b.get(i + 1) else {
                        return Err(CandumpError::UnexpectedEnd {
                            field: Field::RawDlc,
                        });
                    };
                    len8_dlc = match hex_val(d) {
                        Some(v @ 9..=15) => v,
                        _ => {
                            return Err(CandumpError::BadRawDlc {
                                ch: char_at(s, i + 1),
                            });
                        }
                    };
                    if b.get(i + 2).is_some() {
                        return Err(CandumpError::UnexpectedChar {
                            field: Field::RawDlc,
                            ch: char_at(s, i + 2),
                        });
                    }
                }
            }
            Ok(LogFrame {
                id,
                extended,
                kind: FrameKind::Remote,
                len,
                data,
                len8_dlc,
            })
        }
        Some(b'#') => {
            if error {
                return Err(CandumpError::ErrorFrameNotClassical);
            }
            let Some(&fc) = b.get(start + 1) else {
                return Err(CandumpError::UnexpectedEnd {
                    field: Field::FdFlags,
                });
            };
            let Some(flags) = hex_val(fc) else {
                return Err(CandumpError::BadHexDigit {
                    field: Field::FdFlags,
                    ch: char_at(s, start + 1),
                });
            };
            let (n, _) = parse_data(s, start + 2, &mut data, CANFD_MAX_DLEN, false)?;
            Ok(LogFrame {
                id,
                extended,
                kind: FrameKind::Fd { flags },
                len: u8::try_from(n).unwrap_or(0),
                data,
                len8_dlc: 0,
            })
        }
        _ => {
            let (n, len8_dlc) = parse_data(s, start, &mut data, CAN_MAX_DLEN, !error)?;
            Ok(LogFrame {
                id,
                extended,
                kind: if error {
                    FrameKind::Error
                } else {
                    FrameKind::Data
                },
                len: u8::try_from(n).unwrap_or(0),
                data,
                len8_dlc,
            })
        }
    }
}

/// Parses one `candump -L` line (a trailing `\n` or `\r\n` is allowed).
///
/// ```
/// use agv_canopen::candump::{parse_line, Precision};
/// let r = parse_line("(1735270496.916858) vcan0 123#DEADBEEF").unwrap();
/// assert_eq!(r.timestamp_ns, 1_735_270_496_916_858_000);
/// assert_eq!(r.precision, Precision::Micros);
/// assert_eq!(r.iface, "vcan0");
/// assert_eq!(r.frame.id().unwrap().raw(), 0x123);
/// assert_eq!(r.frame.data(), &[0xDE, 0xAD, 0xBE, 0xEF]);
/// ```
pub fn parse_line(line: &str) -> Result<LogRecord, CandumpError> {
    let line = line.strip_suffix('\n').unwrap_or(line);
    let line = line.strip_suffix('\r').unwrap_or(line);
    if line.contains('\n') {
        return Err(CandumpError::EmbeddedNewline);
    }
    let Some(first) = line.chars().next() else {
        return Err(CandumpError::EmptyLine);
    };
    let Some(rest) = line.strip_prefix('(') else {
        return Err(CandumpError::NoTimestamp { found: first });
    };
    let close = rest.find(')').ok_or(CandumpError::TimestampUnclosed)?;
    let ts = rest.get(..close).unwrap_or("");
    let rest = rest.get(close + 1..).unwrap_or("");
    let (timestamp_ns, precision) = parse_timestamp(ts)?;
    match rest.bytes().next() {
        None => return Err(CandumpError::MissingInterface),
        Some(c) if !is_blank(c) => {
            return Err(CandumpError::NoSpaceAfterTimestamp {
                found: char_at(rest, 0),
            });
        }
        Some(_) => {}
    }
    let (iface, rest) = next_token(rest).ok_or(CandumpError::MissingInterface)?;
    let (frame_text, rest) = next_token(rest).ok_or(CandumpError::MissingFrame)?;
    let frame = parse_frame(frame_text)?;
    let rest = trim_blanks(rest);
    let (direction, trailing) = match next_token(rest) {
        Some(("R", after)) => (Some(Direction::Rx), trim_blanks(after)),
        Some(("T", after)) => (Some(Direction::Tx), trim_blanks(after)),
        _ => (None, rest),
    };
    Ok(LogRecord {
        timestamp_ns,
        precision,
        iface: iface.to_owned(),
        frame,
        direction,
        trailing: trailing.to_owned(),
    })
}

fn push_hex_byte(out: &mut String, b: u8) {
    out.push(hex_digit(b >> 4));
    out.push(hex_digit(b));
}

fn push_id(out: &mut String, id: u32, digits: u32) {
    for i in (0..digits).rev() {
        let shift = i * 4;
        out.push(hex_digit(((id >> shift) & 0xF) as u8));
    }
}

/// Appends the frame as `candump` prints it (`snprintf_canframe` without separators):
/// upper-case hex, 3 or 8 id digits.
pub fn write_frame(frame: &LogFrame, out: &mut String) {
    match frame.kind {
        FrameKind::Error => push_id(out, frame.id | CAN_ERR_FLAG, 8),
        _ if frame.extended => push_id(out, frame.id, 8),
        _ => push_id(out, frame.id, 3),
    }
    out.push('#');
    match frame.kind {
        FrameKind::Remote => {
            out.push('R');
            if frame.len != 0 {
                out.push(hex_digit(frame.len));
                if let Some(dlc) = frame.len8_dlc() {
                    out.push('_');
                    out.push(hex_digit(dlc));
                }
            }
        }
        FrameKind::Fd { flags } => {
            out.push('#');
            out.push(hex_digit(flags));
            for &b in frame.data() {
                push_hex_byte(out, b);
            }
        }
        FrameKind::Data | FrameKind::Error => {
            for &b in frame.data() {
                push_hex_byte(out, b);
            }
            if let Some(dlc) = frame.len8_dlc() {
                out.push('_');
                out.push(hex_digit(dlc));
            }
        }
    }
}

/// Appends `record` as one `candump -L` line, newline included, with the timestamp at
/// `precision` (seconds zero-padded to 10 digits). Validates the interface name and the
/// trailing text first and writes nothing if they could not be read back.
///
/// ```
/// use agv_canopen::candump::{parse_line, write_line, Precision};
/// let line = "(1735270496.916858123) can0 12345678#00\n";
/// let r = parse_line(line).unwrap();
/// let mut out = String::new();
/// write_line(&r, Precision::Nanos, &mut out).unwrap();
/// assert_eq!(out, line);
/// out.clear();
/// write_line(&r, Precision::Micros, &mut out).unwrap();
/// assert_eq!(out, "(1735270496.916858) can0 12345678#00\n");
/// ```
pub fn write_line(
    record: &LogRecord,
    precision: Precision,
    out: &mut String,
) -> Result<(), WriteLineError> {
    if record.iface.is_empty() {
        return Err(WriteLineError::EmptyInterface);
    }
    if record.iface.bytes().any(is_blank) {
        return Err(WriteLineError::InterfaceHasBlank);
    }
    let trailing = record.trailing.as_str();
    if trailing.contains('\n') {
        return Err(WriteLineError::TrailingHasLineBreak);
    }
    if trim_blanks(trailing) != trailing {
        return Err(WriteLineError::TrailingNotTrimmed);
    }
    if record.direction.is_none() && matches!(next_token(trailing), Some(("R" | "T", _))) {
        return Err(WriteLineError::TrailingLooksLikeDirection);
    }
    let secs = record.timestamp_ns / 1_000_000_000;
    let nanos = record.timestamp_ns % 1_000_000_000;
    // Writing to a String cannot fail.
    let _ = match precision {
        Precision::Micros => write!(out, "({secs:010}.{:06}) ", nanos / 1_000),
        Precision::Nanos => write!(out, "({secs:010}.{nanos:09}) "),
    };
    out.push_str(&record.iface);
    out.push(' ');
    write_frame(&record.frame, out);
    match record.direction {
        Some(Direction::Rx) => out.push_str(" R"),
        Some(Direction::Tx) => out.push_str(" T"),
        None => {}
    }
    if !trailing.is_empty() {
        out.push(' ');
        out.push_str(trailing);
    }
    out.push('\n');
    Ok(())
}

/// The number of frames a `candump` `DROPCOUNT: dropped N CAN frame(s) on 'IF' socket
/// (total drops M)` line reports, or `None` if `line` is not one.
pub fn parse_drop_count(line: &str) -> Option<u64> {
    let rest = line.strip_prefix("DROPCOUNT: dropped ")?;
    let end = rest
        .bytes()
        .position(|b| !b.is_ascii_digit())
        .unwrap_or(rest.len());
    rest.get(..end)?.parse().ok()
}

/// Why [`Reader`] could not produce a record. Every variant carries the 1-based line
/// number.
#[derive(Debug)]
pub enum ReadError {
    /// The underlying reader failed; the reader stops after this.
    Io {
        /// Line being read.
        line: u64,
        /// The I/O error.
        source: io::Error,
    },
    /// The line is not a valid record.
    Parse {
        /// Line number.
        line: u64,
        /// What is wrong with it.
        error: CandumpError,
    },
    /// The line is longer than [`MAX_LINE_LEN`]; it was skipped.
    LineTooLong {
        /// Line number.
        line: u64,
    },
    /// The line is not valid UTF-8.
    NotUtf8 {
        /// Line number.
        line: u64,
    },
}

impl ReadError {
    /// The 1-based line number.
    pub fn line(&self) -> u64 {
        match self {
            ReadError::Io { line, .. }
            | ReadError::Parse { line, .. }
            | ReadError::LineTooLong { line }
            | ReadError::NotUtf8 { line } => *line,
        }
    }
}

impl fmt::Display for ReadError {
    /// `candump log line 12: bad hex digit 'G' in data`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "candump log line {}: ", self.line())?;
        match self {
            ReadError::Io { source, .. } => write!(f, "read failed: {source}"),
            ReadError::Parse { error, .. } => error.describe(f),
            ReadError::LineTooLong { .. } => {
                write!(f, "line longer than {MAX_LINE_LEN} bytes")
            }
            ReadError::NotUtf8 { .. } => f.write_str("line is not valid UTF-8"),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReadError::Io { source, .. } => Some(source),
            ReadError::Parse { error, .. } => Some(error),
            _ => None,
        }
    }
}

/// Reads a `candump -L` log record by record.
///
/// Lines that do not start with `(` are skipped and counted ([`Reader::skipped_lines`]);
/// a bad record is reported as an error with its line number and reading continues with
/// the next line (only an I/O error ends the iteration).
///
/// ```
/// use agv_canopen::candump::Reader;
/// let log = "(1735270496.916858) vcan0 123#DEADBEEF\n\
///            DROPCOUNT: dropped 2 CAN frames on 'vcan0' socket (total drops 2)\n\
///            (1735270496.916900) vcan0 123#DEADBEEG\n";
/// let mut reader = Reader::new(log.as_bytes());
/// assert!(reader.next().unwrap().is_ok());
/// let err = reader.next().unwrap().unwrap_err();
/// assert_eq!(err.to_string(), "candump log line 3: bad hex digit 'G' in data");
/// assert!(reader.next().is_none());
/// assert_eq!((reader.skipped_lines(), reader.dropped_frames()), (1, 2));
/// ```
#[derive(Debug)]
pub struct Reader<R> {
    inner: R,
    line: u64,
    buf: Vec<u8>,
    skipped: u64,
    dropped: u64,
    done: bool,
}

impl<R: BufRead> Reader<R> {
    /// Reads from `inner`.
    pub fn new(inner: R) -> Self {
        Reader {
            inner,
            line: 0,
            buf: Vec::new(),
            skipped: 0,
            dropped: 0,
            done: false,
        }
    }

    /// Number of the last line read (1-based; 0 before the first).
    pub fn line_number(&self) -> u64 {
        self.line
    }

    /// Lines skipped because they do not start with `(`.
    pub fn skipped_lines(&self) -> u64 {
        self.skipped
    }

    /// Sum of the frames `DROPCOUNT` lines reported lost.
    pub fn dropped_frames(&self) -> u64 {
        self.dropped
    }

    /// The underlying reader.
    pub fn into_inner(self) -> R {
        self.inner
    }

    /// Reads one line into `self.buf` (at most `MAX_LINE_LEN` bytes kept). Returns
    /// `Ok(None)` at end of input, `Ok(Some(too_long))` otherwise.
    fn read_line(&mut self) -> io::Result<Option<bool>> {
        self.buf.clear();
        let mut too_long = false;
        let mut any = false;
        loop {
            let available = match self.inner.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if available.is_empty() {
                return Ok(any.then_some(too_long));
            }
            any = true;
            let (n, found) = match available.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (available.len(), false),
            };
            if !too_long {
                let chunk = available.get(..n).unwrap_or(&[]);
                if self.buf.len() + chunk.len() > MAX_LINE_LEN {
                    too_long = true;
                    self.buf.clear();
                } else {
                    self.buf.extend_from_slice(chunk);
                }
            }
            self.inner.consume(n);
            if found {
                return Ok(Some(too_long));
            }
        }
    }
}

impl<R: BufRead> Iterator for Reader<R> {
    type Item = Result<LogRecord, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            let too_long = match self.read_line() {
                Ok(Some(too_long)) => too_long,
                Ok(None) => {
                    self.done = true;
                    return None;
                }
                Err(source) => {
                    self.done = true;
                    return Some(Err(ReadError::Io {
                        line: self.line + 1,
                        source,
                    }));
                }
            };
            self.line += 1;
            let line = self.line;
            if too_long {
                return Some(Err(ReadError::LineTooLong { line }));
            }
            if self.buf.first() != Some(&b'(') {
                if let Some(n) = std::str::from_utf8(&self.buf)
                    .ok()
                    .and_then(parse_drop_count)
                {
                    self.dropped = self.dropped.saturating_add(n);
                }
                self.skipped += 1;
                continue;
            }
            let Ok(text) = std::str::from_utf8(&self.buf) else {
                return Some(Err(ReadError::NotUtf8 { line }));
            };
            return Some(parse_line(text).map_err(|error| ReadError::Parse { line, error }));
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use proptest::prelude::*;

    fn line(s: &str) -> LogRecord {
        parse_line(s).unwrap_or_else(|e| panic!("{s}: {e}"))
    }

    /// Parses `s`, checks it writes back byte for byte at its own precision.
    fn golden(s: &str) -> LogRecord {
        let r = line(s);
        let mut out = String::new();
        write_line(&r, r.precision, &mut out).unwrap();
        assert_eq!(out, format!("{s}\n"));
        r
    }

    fn std_id(id: u16) -> CanId {
        CanId::standard(id).unwrap()
    }

    #[test]
    fn test_data_frame() {
        let r = golden("(1735270496.916858) vcan0 123#DEADBEEF");
        assert_eq!(r.timestamp_ns, 1_735_270_496_916_858_000);
        assert_eq!(r.precision, Precision::Micros);
        assert_eq!(r.iface, "vcan0");
        assert_eq!(
            r.frame,
            LogFrame::new_data(std_id(0x123), &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap()
        );
        assert_eq!(r.frame.kind(), FrameKind::Data);
        assert_eq!(r.frame.can_id(), 0x123);
        assert_eq!(r.direction, None);
        assert_eq!(r.trailing, "");
    }

    #[test]
    fn test_extended_nanoseconds() {
        let r = golden("(1735270496.916858123) can0 12345678#00");
        assert_eq!(r.timestamp_ns, 1_735_270_496_916_858_123);
        assert_eq!(r.precision, Precision::Nanos);
        let id = r.frame.id().unwrap();
        assert!(id.is_extended());
        assert_eq!(id.raw(), 0x1234_5678);
        assert_eq!(r.frame.can_id(), 0x9234_5678);
        assert_eq!(r.frame.data(), &[0x00]);
        // Small extended ids keep their 8 digits.
        let r = golden("(0000000001.000000) can0 00000123#");
        assert!(r.frame.id().unwrap().is_extended());
        assert_eq!(r.frame.id().unwrap().raw(), 0x123);
    }

    #[test]
    fn test_empty_data_and_limits() {
        let r = golden("(1735270496.916858) can0 000#");
        assert!(r.frame.is_empty());
        assert_eq!(r.frame.data(), &[] as &[u8]);
        golden("(1735270496.916858) can0 7FF#0102030405060708");
        golden("(1735270496.916858) can0 1FFFFFFF#FF");
        golden("(1735270496.916858) can0 123#1122334455667788_E");
        assert_eq!(
            line("(1.000000) can0 123#1122334455667788_E")
                .frame
                .len8_dlc(),
            Some(14)
        );
    }

    #[test]
    fn test_remote_frames() {
        let r = golden("(1735270496.916858) can0 123#R");
        assert_eq!(r.frame.kind(), FrameKind::Remote);
        assert_eq!(r.frame.len(), 0);
        assert_eq!(r.frame.can_id(), 0x4000_0123);
        let r = golden("(1735270496.916858) can0 123#R4");
        assert_eq!(r.frame.len(), 4);
        assert_eq!(r.frame.data(), &[] as &[u8]);
        let r = golden("(1735270496.916858) can0 12345678#R8_9");
        assert_eq!(r.frame.len8_dlc(), Some(9));
        assert_eq!(r.frame.can_id(), 0xC000_0000 | 0x1234_5678);
        // Lower-case r and an explicit 0 are read, and written the canonical way.
        let r = line("(1735270496.916858) can0 7a1#r0");
        let mut out = String::new();
        write_line(&r, Precision::Micros, &mut out).unwrap();
        assert_eq!(out, "(1735270496.916858) can0 7A1#R\n");
    }

    #[test]
    fn test_fd_frames() {
        let r = golden("(1735270496.916858) can0 123##5112233");
        assert_eq!(r.frame.kind(), FrameKind::Fd { flags: 5 });
        assert_eq!(r.frame.data(), &[0x11, 0x22, 0x33]);
        golden("(1735270496.916858) can0 123##3");
        let long = format!("(1735270496.916858) can0 12345678##1{}", "AB".repeat(64));
        let r = golden(&long);
        assert_eq!(r.frame.len(), 64);
        assert_eq!(
            parse_frame(&format!("123##1{}", "AB".repeat(65))),
            Err(CandumpError::TooManyDataBytes { max: 64 })
        );
        // Separators are read but not written.
        assert_eq!(
            parse_frame("123##1.11.22").unwrap(),
            LogFrame::new_fd(std_id(0x123), 1, &[0x11, 0x22]).unwrap()
        );
    }

    #[test]
    fn test_error_frames() {
        // Bus-off (0x40) reported with the controller-problem class (0x04): TX passive in
        // data[1].
        let r = golden("(1735270496.916858) can0 20000044#0020000000000000");
        assert_eq!(r.frame.kind(), FrameKind::Error);
        assert_eq!(r.frame.id(), None);
        assert_eq!(r.frame.can_id(), 0x2000_0044);
        let e = r.frame.error().unwrap();
        assert!(e.bus_off());
        assert_eq!(e.controller(), Some(err::CAN_ERR_CRTL_TX_PASSIVE));
        assert_eq!(e.protocol(), None);
        assert_eq!(
            e.to_string(),
            "controller problem (TX error passive); bus-off"
        );
        // Protocol violation: stuff error on transmission in the data section, with counters.
        let r = line("(1735270496.916858) can0 2000028A#0000840A00008000");
        let e = r.frame.error().unwrap();
        assert_eq!(e.protocol(), Some((0x84, 0x0A)));
        assert_eq!(e.counters(), Some((0x80, 0x00)));
        assert!(e.bus_error());
        assert_eq!(
            e.to_string(),
            "lost arbitration; protocol violation (bit stuffing error, on transmission; \
             location data section); bus error; error counters TX 128 RX 0"
        );
        // Error frames with extended flags, as remote or as FD are rejected.
        assert_eq!(
            parse_frame("A0000040#"),
            Err(CandumpError::ExtendedIdFlags { id: 0xA000_0040 })
        );
        assert_eq!(
            parse_frame("20000040#R"),
            Err(CandumpError::ErrorFrameNotClassical)
        );
        assert_eq!(
            parse_frame("20000040##0"),
            Err(CandumpError::ErrorFrameNotClassical)
        );
        assert_eq!(
            LogFrame::new_error(0x20, &[])
                .unwrap()
                .error()
                .unwrap()
                .to_string(),
            "no ACK on transmission"
        );
    }

    #[test]
    fn test_direction_and_trailing() {
        let r = golden("(1735270496.916858) can0 123#00 R");
        assert_eq!(r.direction, Some(Direction::Rx));
        let r = golden("(1735270496.916858) can0 123#00 T");
        assert_eq!(r.direction, Some(Direction::Tx));
        let r = golden("(1735270496.916858) can0 123#00 T extra tokens=1");
        assert_eq!(r.trailing, "extra tokens=1");
        let r = golden("(1735270496.916858) can0 123#00 something");
        assert_eq!((r.direction, r.trailing.as_str()), (None, "something"));
        // Padded interface names (candump aligns them), tabs and CRLF are read.
        let r = line("(1735270496.916858)  can0\t123#00  R \r\n");
        assert_eq!(
            (r.iface.as_str(), r.direction, r.trailing.as_str()),
            ("can0", Some(Direction::Rx), "")
        );
    }

    #[test]
    fn test_timestamps() {
        // -t z logs: 3-digit seconds, read fine, written with 10.
        let r = line("(000.000100) can0 123#");
        assert_eq!(r.timestamp_ns, 100_000);
        let mut out = String::new();
        write_line(&r, Precision::Micros, &mut out).unwrap();
        assert_eq!(out, "(0000000000.000100) can0 123#\n");
        // Writing nanoseconds at microsecond precision truncates, as candump does.
        let r = line("(1.999999999) can0 123#");
        out.clear();
        write_line(&r, Precision::Micros, &mut out).unwrap();
        assert_eq!(out, "(0000000001.999999) can0 123#\n");
        // Largest representable time.
        assert_eq!(
            line("(18446744073.709551615) can0 123#").timestamp_ns,
            u64::MAX
        );
        assert_eq!(
            parse_line("(18446744073.709551616) can0 123#"),
            Err(CandumpError::TimestampOutOfRange)
        );
        assert_eq!(
            parse_line("(99999999999999999999999.000000) can0 123#"),
            Err(CandumpError::TimestampOutOfRange)
        );
    }

    #[test]
    fn test_line_errors() {
        let cases: &[(&str, CandumpError, &str)] = &[
            ("", CandumpError::EmptyLine, "empty line"),
            (
                "1735270496.916858 can0 123#",
                CandumpError::NoTimestamp { found: '1' },
                "line starts with '1', want '(' and a timestamp",
            ),
            (
                "(1735270496.916858 can0 123#",
                CandumpError::TimestampUnclosed,
                "timestamp has no closing ')'",
            ),
            (
                "(1735270496) can0 123#",
                CandumpError::TimestampNoPoint,
                "timestamp has no '.'",
            ),
            (
                "(.916858) can0 123#",
                CandumpError::TimestampNoSeconds,
                "timestamp has no seconds before the '.'",
            ),
            (
                "(1735270496.9168) can0 123#",
                CandumpError::TimestampFractionDigits { digits: 4 },
                "timestamp has 4 fractional digits, candump writes 6 or 9",
            ),
            (
                "(17352x0496.916858) can0 123#",
                CandumpError::TimestampBadDigit { ch: 'x' },
                "bad digit 'x' in timestamp",
            ),
            (
                "(1.000000)can0 123#",
                CandumpError::NoSpaceAfterTimestamp { found: 'c' },
                "'c' right after the timestamp, want a space",
            ),
            (
                "(1.000000)",
                CandumpError::MissingInterface,
                "no interface name after the timestamp",
            ),
            (
                "(1.000000) can0",
                CandumpError::MissingFrame,
                "no frame after the interface name",
            ),
            (
                "(1.000000) can0 123",
                CandumpError::MissingIdDelimiter,
                "no '#' after the CAN id",
            ),
            (
                "(1.000000) can0 1234#00",
                CandumpError::BadIdLength { digits: 4 },
                "CAN id has 4 hex digits, want 3 or 8",
            ),
            (
                "(1.000000) can0 45123#81:00:12345678#11",
                CandumpError::CanXlUnsupported,
                "5-digit id: CAN XL frames are not supported",
            ),
            (
                "(1.000000) can0 12G#00",
                CandumpError::BadHexDigit {
                    field: Field::Id,
                    ch: 'G',
                },
                "bad hex digit 'G' in CAN id",
            ),
            (
                "(1.000000) can0 123#DEADBEEG",
                CandumpError::BadHexDigit {
                    field: Field::Data,
                    ch: 'G',
                },
                "bad hex digit 'G' in data",
            ),
            (
                "(1.000000) can0 123#ABC",
                CandumpError::UnexpectedEnd { field: Field::Data },
                "odd number of hex digits in data",
            ),
            (
                "(1.000000) can0 800#",
                CandumpError::StandardIdTooLarge { id: 0x800 },
                "3-digit (standard) CAN id 0x800 is above 0x7FF",
            ),
            (
                "(1.000000) can0 80000123#",
                CandumpError::ExtendedIdFlags { id: 0x8000_0123 },
                "8-digit CAN id 0x80000123 sets bits above 0x1FFFFFFF other than the error flag 0x20000000",
            ),
            (
                "(1.000000) can0 123#112233445566778899",
                CandumpError::TooManyDataBytes { max: 8 },
                "more than 8 data bytes",
            ),
            (
                "(1.000000) can0 123#R9",
                CandumpError::BadRemoteLength { ch: '9' },
                "remote frame length '9' is not 0..8",
            ),
            (
                "(1.000000) can0 123#R4x",
                CandumpError::UnexpectedChar {
                    field: Field::RemoteLength,
                    ch: 'x',
                },
                "unexpected 'x' after the remote frame length",
            ),
            (
                "(1.000000) can0 123#R4_9",
                CandumpError::RawDlcNotAllowed,
                "raw DLC '_X' is only allowed on a classical data or remote frame of 8 bytes",
            ),
            (
                "(1.000000) can0 123#1122334455667788_8",
                CandumpError::BadRawDlc { ch: '8' },
                "raw DLC '8' is not 9..F",
            ),
            (
                "(1.000000) can0 123#11_9",
                CandumpError::RawDlcNotAllowed,
                "raw DLC '_X' is only allowed on a classical data or remote frame of 8 bytes",
            ),
            (
                "(1.000000) can0 123#1122334455667788_",
                CandumpError::UnexpectedEnd {
                    field: Field::RawDlc,
                },
                "frame ends inside the raw DLC",
            ),
            (
                "(1.000000) can0 123##",
                CandumpError::UnexpectedEnd {
                    field: Field::FdFlags,
                },
                "frame ends inside the CAN FD flags",
            ),
            (
                "(1.000000) can0 123##X00",
                CandumpError::BadHexDigit {
                    field: Field::FdFlags,
                    ch: 'X',
                },
                "bad hex digit 'X' in CAN FD flags",
            ),
            (
                "(1.000000) can0 123#11..22",
                CandumpError::BadHexDigit {
                    field: Field::Data,
                    ch: '.',
                },
                "bad hex digit '.' in data",
            ),
            (
                "(1.000000) can0 123#\u{e9}",
                CandumpError::BadHexDigit {
                    field: Field::Data,
                    ch: '\u{e9}',
                },
                "bad hex digit '\u{e9}' in data",
            ),
            (
                "(1.000000) can0 123#00\nxx",
                CandumpError::EmbeddedNewline,
                "line break inside the line",
            ),
        ];
        for (text, want, message) in cases {
            let got = parse_line(text);
            assert_eq!(got.as_ref().err(), Some(want), "{text:?}");
            assert_eq!(
                got.unwrap_err().to_string(),
                format!("candump log: {message}"),
                "{text:?}"
            );
        }
    }

    #[test]
    fn test_lenient_separators() {
        // parse_canframe accepts one '.' before each byte and a trailing one.
        assert_eq!(
            parse_frame("123#11.2233.44556677.88").unwrap(),
            LogFrame::new_data(
                std_id(0x123),
                &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88]
            )
            .unwrap()
        );
        assert_eq!(
            parse_frame("123#.").unwrap(),
            LogFrame::new_data(std_id(0x123), &[]).unwrap()
        );
        assert_eq!(
            parse_frame("123#11.").unwrap(),
            LogFrame::new_data(std_id(0x123), &[0x11]).unwrap()
        );
        assert_eq!(
            parse_frame("123#deadbeef").unwrap(),
            LogFrame::new_data(std_id(0x123), &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap()
        );
    }

    #[test]
    fn test_write_errors() {
        let mut r = line("(1.000000) can0 123#00");
        let mut out = String::from("keep");
        r.iface = String::new();
        assert_eq!(
            write_line(&r, Precision::Micros, &mut out),
            Err(WriteLineError::EmptyInterface)
        );
        r.iface = "can 0".into();
        assert_eq!(
            write_line(&r, Precision::Micros, &mut out),
            Err(WriteLineError::InterfaceHasBlank)
        );
        r.iface = "can0".into();
        r.trailing = "a\nb".into();
        assert_eq!(
            write_line(&r, Precision::Micros, &mut out),
            Err(WriteLineError::TrailingHasLineBreak)
        );
        r.trailing = " a".into();
        assert_eq!(
            write_line(&r, Precision::Micros, &mut out),
            Err(WriteLineError::TrailingNotTrimmed)
        );
        r.trailing = "T x".into();
        assert_eq!(
            write_line(&r, Precision::Micros, &mut out),
            Err(WriteLineError::TrailingLooksLikeDirection)
        );
        assert_eq!(out, "keep", "nothing written on error");
        r.direction = Some(Direction::Rx);
        assert_eq!(write_line(&r, Precision::Micros, &mut out), Ok(()));
        assert_eq!(out, "keep(0000000001.000000) can0 123#00 R T x\n");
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
    fn test_reader() {
        let log = "\
(1735270496.916858) vcan0 123#DEADBEEF
# a comment

DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)
(1735270496.916900) vcan0 123#R
(1735270496.916950) vcan0 12G#00
(1735270496.917000) vcan0 20000004#0004000000000000 R\r
DROPCOUNT: dropped 1 CAN frame on 'vcan0' socket (total drops 4)
(1735270496.917100) vcan0 000#";
        let mut reader = Reader::new(log.as_bytes());
        let mut ok = Vec::new();
        let mut errors = Vec::new();
        for item in reader.by_ref() {
            match item {
                Ok(r) => ok.push(r),
                Err(e) => errors.push((e.line(), e.to_string())),
            }
        }
        assert_eq!(ok.len(), 4);
        assert_eq!(
            errors,
            vec![(
                6,
                "candump log line 6: bad hex digit 'G' in CAN id".to_string()
            )]
        );
        assert_eq!(reader.skipped_lines(), 4);
        assert_eq!(reader.dropped_frames(), 4);
        assert_eq!(reader.line_number(), 9);
        assert_eq!(ok[2].direction, Some(Direction::Rx));
        assert_eq!(ok[3].frame.len(), 0, "last line without a newline");
    }

    #[test]
    fn test_reader_long_and_non_utf8_lines() {
        let mut log = Vec::new();
        log.extend_from_slice(b"(1.000000) can0 123#");
        log.extend(std::iter::repeat_n(b'0', MAX_LINE_LEN + 10));
        log.extend_from_slice(b"\n(1.000000) can0 \xFF#00\n(1.000000) can0 123#01\n");
        // A small buffer exercises lines spanning many fill_buf calls.
        let reader = Reader::new(io::BufReader::with_capacity(7, &log[..]));
        let items: Vec<_> = reader.collect();
        assert_eq!(items.len(), 3);
        assert!(matches!(items[0], Err(ReadError::LineTooLong { line: 1 })));
        assert!(matches!(items[1], Err(ReadError::NotUtf8 { line: 2 })));
        assert_eq!(items[2].as_ref().unwrap().frame.data(), &[0x01]);
        assert_eq!(
            items[0].as_ref().unwrap_err().to_string(),
            format!("candump log line 1: line longer than {MAX_LINE_LEN} bytes")
        );
    }

    #[test]
    fn test_reader_io_error_stops() {
        struct Failing;
        impl io::Read for Failing {
            fn read(&mut self, _: &mut [u8]) -> io::Result<usize> {
                Err(io::Error::other("disk on fire"))
            }
        }
        let mut reader = Reader::new(io::BufReader::new(Failing));
        let e = reader.next().unwrap().unwrap_err();
        assert_eq!(
            e.to_string(),
            "candump log line 1: read failed: disk on fire"
        );
        assert!(reader.next().is_none());
    }

    #[test]
    fn test_drop_count() {
        assert_eq!(
            parse_drop_count("DROPCOUNT: dropped 12 CAN frames on 'can0' socket (total drops 40)"),
            Some(12)
        );
        assert_eq!(parse_drop_count("(1.000000) can0 123#"), None);
        assert_eq!(parse_drop_count("DROPCOUNT: dropped x"), None);
    }

    fn can_id() -> impl Strategy<Value = CanId> {
        prop_oneof![
            (0u16..=0x7FF).prop_map(|id| CanId::standard(id).unwrap()),
            (0u32..=CAN_EFF_MASK).prop_map(|id| CanId::extended(id).unwrap()),
        ]
    }

    fn log_frame() -> impl Strategy<Value = LogFrame> {
        prop_oneof![
            (can_id(), proptest::collection::vec(any::<u8>(), 0..=8))
                .prop_map(|(id, d)| LogFrame::new_data(id, &d).unwrap()),
            (can_id(), any::<[u8; 8]>(), 9u8..=15).prop_map(|(id, d, dlc)| LogFrame::new_data(
                id, &d
            )
            .unwrap()
            .with_len8_dlc(dlc)
            .unwrap()),
            (can_id(), 0u8..=8).prop_map(|(id, len)| LogFrame::new_remote(id, len).unwrap()),
            (can_id(), 9u8..=15).prop_map(|(id, dlc)| LogFrame::new_remote(id, 8)
                .unwrap()
                .with_len8_dlc(dlc)
                .unwrap()),
            (
                can_id(),
                0u8..=15,
                proptest::collection::vec(any::<u8>(), 0..=64)
            )
                .prop_map(|(id, flags, d)| LogFrame::new_fd(id, flags, &d).unwrap()),
            (
                0u32..=CAN_ERR_MASK,
                proptest::collection::vec(any::<u8>(), 0..=8)
            )
                .prop_map(|(class, d)| LogFrame::new_error(class, &d).unwrap()),
        ]
    }

    fn record() -> impl Strategy<Value = LogRecord> {
        (
            any::<u64>(),
            any::<bool>(),
            "[a-z][a-z0-9_.-]{0,14}",
            log_frame(),
            prop_oneof![
                Just(None),
                Just(Some(Direction::Rx)),
                Just(Some(Direction::Tx))
            ],
            "([A-Za-z0-9=:]{1,6}( [A-Za-z0-9=:]{1,6}){0,2})?",
        )
            .prop_filter_map(
                "trailing that reads as a direction",
                |(ts, nanos, iface, frame, direction, trailing)| {
                    if direction.is_none() && matches!(next_token(&trailing), Some(("R" | "T", _)))
                    {
                        return None;
                    }
                    let precision = if nanos {
                        Precision::Nanos
                    } else {
                        Precision::Micros
                    };
                    let timestamp_ns = if nanos { ts } else { ts - ts % 1000 };
                    Some(LogRecord {
                        timestamp_ns,
                        precision,
                        iface,
                        frame,
                        direction,
                        trailing,
                    })
                },
            )
    }

    proptest! {
        #[test]
        fn write_then_parse_round_trips(r in record()) {
            let mut out = String::new();
            write_line(&r, r.precision, &mut out).unwrap();
            prop_assert!(out.ends_with('\n'));
            prop_assert_eq!(out.matches('\n').count(), 1);
            let back = parse_line(&out).unwrap();
            prop_assert_eq!(&back, &r);
            // Text is canonical: writing the parsed record gives the same line.
            let mut again = String::new();
            write_line(&back, back.precision, &mut again).unwrap();
            prop_assert_eq!(again, out);
        }

        #[test]
        fn reader_reads_what_was_written(records in proptest::collection::vec(record(), 0..20)) {
            let mut text = String::new();
            for r in &records {
                write_line(r, r.precision, &mut text).unwrap();
            }
            let read: Vec<LogRecord> = Reader::new(text.as_bytes()).map(|r| r.unwrap()).collect();
            prop_assert_eq!(read, records);
        }

        #[test]
        fn parse_never_panics_and_reparses(s in "\\PC{0,80}") {
            if let Ok(r) = parse_line(&s) {
                let mut out = String::new();
                write_line(&r, r.precision, &mut out).unwrap();
                prop_assert_eq!(parse_line(&out).unwrap(), r);
            }
        }

        #[test]
        fn parse_near_valid_lines_never_panics(
            prefix in "\\([0-9]{0,12}\\.?[0-9]{0,10}\\)? ?[a-z0-9]{0,5} ?",
            frame in "[0-9A-Fa-f]{0,9}#{0,2}[RrXx._0-9A-Fa-f]{0,20}",
            tail in "( [RT])?( [a-z]{0,4})?",
        ) {
            let s = format!("{prefix}{frame}{tail}");
            if let Ok(r) = parse_line(&s) {
                let mut out = String::new();
                write_line(&r, r.precision, &mut out).unwrap();
                prop_assert_eq!(parse_line(&out).unwrap(), r);
            }
            let _ = parse_frame(&frame);
        }

        #[test]
        fn reader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            for item in Reader::new(io::BufReader::with_capacity(5, &bytes[..])) {
                let _ = item.map_err(|e| e.to_string());
            }
        }
    }
}
