//! Why a candump line could not be read or written.

use std::fmt;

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
    pub(super) fn describe(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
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

/// Why [`write_line`](super::write_line) refused a record (nothing was written).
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
