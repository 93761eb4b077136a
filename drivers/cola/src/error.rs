//! Error types: one per operation (deframing, parsing, emitting).

use core::fmt;

use crate::Dialect;

/// Why the [`Deframer`](crate::Deframer) or [`ColaBFrame::new_checked`](crate::ColaBFrame::new_checked)
/// rejected bytes.
///
/// The deframer reports each rejected frame once, counts it in its
/// [`DeframerStats`](crate::DeframerStats), resynchronises and carries on with the next
/// telegram: a `FrameError` from [`Deframer::next_telegram`](crate::Deframer::next_telegram)
/// is a notice, not the end of the stream.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// CoLa-B: the XOR of the payload is not the checksum byte that follows it.
    ChecksumMismatch {
        /// The checksum byte that was received.
        got: u8,
        /// The XOR of the payload bytes that were received.
        want: u8,
    },
    /// CoLa-B: the length field announces a payload larger than the configured maximum
    /// telegram size. The deframer does not wait for (or allocate) such a payload; it
    /// resynchronises on the next `02 02 02 02`.
    LengthTooLarge {
        /// The payload length announced in bytes 4..8 of the frame.
        len: u32,
        /// The configured maximum payload length.
        max: usize,
    },
    /// CoLa-A: no ETX (`0x03`) within the configured maximum telegram size after an STX
    /// (`0x02`). The deframer drops the telegram and resynchronises on the next STX.
    Unterminated {
        /// How many payload bytes had been seen after the STX when the telegram was dropped.
        len_at_least: usize,
        /// The configured maximum payload length.
        max: usize,
    },
    /// CoLa-B ([`ColaBFrame::new_checked`](crate::ColaBFrame::new_checked) only): the frame does
    /// not start with `02 02 02 02`.
    BadSync {
        /// The first four bytes (fewer if the buffer is shorter).
        got: [u8; 4],
    },
    /// CoLa-B ([`ColaBFrame::new_checked`](crate::ColaBFrame::new_checked) only): the buffer is
    /// shorter than the frame its length field announces.
    Truncated {
        /// Bytes the frame needs (8-byte header + payload + checksum).
        needed: usize,
        /// Bytes present in the buffer.
        available: usize,
    },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::ChecksumMismatch { got, want } => write!(
                f,
                "CoLa-B frame: checksum mismatch (got 0x{got:02X}, want 0x{want:02X}); frame dropped, resynchronising"
            ),
            FrameError::LengthTooLarge { len, max } => write!(
                f,
                "CoLa-B frame: length field says {len} payload bytes (0x{len:08X}), more than the maximum telegram size of {max} bytes; resynchronising"
            ),
            FrameError::Unterminated { len_at_least, max } => write!(
                f,
                "CoLa-A frame: {len_at_least} bytes after STX (0x02) without ETX (0x03), more than the maximum telegram size of {max} bytes; resynchronising"
            ),
            FrameError::BadSync { got } => write!(
                f,
                "CoLa-B frame: starts with {:02X} {:02X} {:02X} {:02X}, want 02 02 02 02",
                got[0], got[1], got[2], got[3]
            ),
            FrameError::Truncated { needed, available } => write!(
                f,
                "CoLa-B frame: truncated ({available} bytes, the length field needs {needed})"
            ),
        }
    }
}

impl std::error::Error for FrameError {}

/// A short copy of an offending CoLa-A token, kept in an error message.
///
/// At most 16 bytes are kept; longer tokens are cut and shown with a trailing `…`.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct TokenText {
    buf: [u8; 16],
    len: u8,
    truncated: bool,
}

impl TokenText {
    pub(crate) fn new(token: &[u8]) -> TokenText {
        let mut buf = [0u8; 16];
        let n = token.len().min(buf.len());
        for (dst, src) in buf.iter_mut().zip(token.iter()) {
            *dst = *src;
        }
        TokenText {
            buf,
            len: n as u8,
            truncated: token.len() > n,
        }
    }

    /// The kept bytes of the token (at most 16).
    pub fn as_bytes(&self) -> &[u8] {
        self.buf.get(..usize::from(self.len)).unwrap_or(&[])
    }

    /// Whether the token was longer than what is kept.
    pub fn is_truncated(&self) -> bool {
        self.truncated
    }
}

impl fmt::Display for TokenText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("\"")?;
        for &b in self.as_bytes() {
            write!(f, "{}", core::ascii::escape_default(b))?;
        }
        if self.truncated {
            f.write_str("…")?;
        }
        f.write_str("\"")
    }
}

impl fmt::Debug for TokenText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// What went wrong in a [`ParseError`].
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParseErrorKind {
    /// CoLa-B: the payload ends before this field is complete.
    Truncated {
        /// Bytes the field needs.
        needed: usize,
        /// Bytes left in the payload.
        available: usize,
    },
    /// CoLa-A: the payload ends where this field's token was expected.
    MissingToken,
    /// A space (`0x20`) separator was expected at this offset.
    ExpectedSpace {
        /// The byte found instead.
        got: u8,
    },
    /// CoLa-A: the token is not a number (bare hex, or decimal with a leading `+`/`-`).
    NotANumber {
        /// The offending token.
        token: TokenText,
    },
    /// CoLa-A: the number does not fit the field.
    OutOfRange {
        /// The offending token.
        token: TokenText,
        /// Smallest value the field accepts.
        min: i64,
        /// Largest value the field accepts.
        max: i64,
    },
    /// The value is well-formed but not one this field allows (e.g. a flag that is not 0 or 1).
    InvalidValue {
        /// The value received.
        value: u64,
        /// What the field allows, in words.
        expected: &'static str,
    },
    /// A fixed-width text field (channel name, event type) has the wrong length.
    WrongLength {
        /// The length the field must have.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// A name or fixed-width text field holds a byte outside printable ASCII (0x21..=0x7E).
    NotPrintable {
        /// The offending byte.
        byte: u8,
    },
    /// The first three bytes are not a known SOPAS command type (`sRN`, `sRA`, `sWN`, `sWA`,
    /// `sMN`, `sAN`, `sMA`, `sEN`, `sEA`, `sSN`, `sFA`).
    UnknownCommandType {
        /// The three bytes received (zero-padded if the payload is shorter).
        got: [u8; 3],
    },
    /// The command name after the command type is missing or empty.
    MissingName,
    /// Bytes remain after the last field of the command.
    TrailingData {
        /// How many bytes remain.
        len: usize,
    },
}

impl fmt::Display for ParseErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParseErrorKind::Truncated { needed, available } => write!(
                f,
                "truncated (needs {needed} bytes, {available} left in the payload)"
            ),
            ParseErrorKind::MissingToken => f.write_str("missing (the telegram ends here)"),
            ParseErrorKind::ExpectedSpace { got } => {
                write!(f, "expected a space (0x20), got 0x{got:02X}")
            }
            ParseErrorKind::NotANumber { token } => write!(
                f,
                "{token} is not a number (CoLa-A numbers are bare hex, or decimal with a leading + or -)"
            ),
            ParseErrorKind::OutOfRange { token, min, max } => {
                write!(f, "{token} is out of range (allowed {min}..={max})")
            }
            ParseErrorKind::InvalidValue { value, expected } => {
                write!(
                    f,
                    "value {value} (0x{value:X}) is not allowed, expected {expected}"
                )
            }
            ParseErrorKind::WrongLength { expected, got } => {
                write!(f, "has {got} characters, expected {expected}")
            }
            ParseErrorKind::NotPrintable { byte } => {
                write!(f, "byte 0x{byte:02X} is not printable ASCII")
            }
            ParseErrorKind::UnknownCommandType { got } => {
                f.write_str("unknown command type \"")?;
                for &b in got {
                    write!(f, "{}", core::ascii::escape_default(b))?;
                }
                f.write_str("\" (expected sRN, sRA, sWN, sWA, sMN, sAN, sMA, sEN, sEA, sSN or sFA)")
            }
            ParseErrorKind::MissingName => f.write_str("missing command name"),
            ParseErrorKind::TrailingData { len } => {
                write!(f, "{len} unexpected bytes after the last field")
            }
        }
    }
}

/// A telegram payload could not be decoded.
///
/// Names the dialect, the command, the field and the byte offset, e.g.
/// `CoLa-B sSN LMDscandata: scan frequency at payload byte 44 (frame byte 52): truncated (needs
/// 4 bytes, 2 left in the payload)`. Offsets are counted from the first payload byte; the
/// message also gives the offset in the frame (CoLa-B: +8 for `02 02 02 02` and the length,
/// CoLa-A: +1 for the STX), which is how PROTOCOLS.md counts.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub struct ParseError {
    /// Dialect the payload was parsed as.
    pub dialect: Dialect,
    /// Command type and name, e.g. `"sSN LMDscandata"`, or `""` if the header itself is bad.
    pub command: &'static str,
    /// The field being decoded, e.g. `"scan frequency"`.
    pub field: &'static str,
    /// Offset of the field (or of the offending byte) in the payload.
    pub offset: usize,
    /// What went wrong.
    pub kind: ParseErrorKind,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let frame_offset = self.offset.saturating_add(match self.dialect {
            Dialect::ColaA => 1,
            Dialect::ColaB => 8,
        });
        let command = if self.command.is_empty() {
            "telegram"
        } else {
            self.command
        };
        write!(
            f,
            "{} {}: {} at payload byte {} (frame byte {}): {}",
            self.dialect, command, self.field, self.offset, frame_offset, self.kind
        )
    }
}

impl std::error::Error for ParseError {}

/// A value could not be written as a telegram.
///
/// Emit functions append to a caller-provided `Vec<u8>`; on error the vector is truncated
/// back to the length it had before the call.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum EmitError {
    /// A list or string is longer than its length field can express.
    TooLong {
        /// The list or string, e.g. `"values of a 16-bit channel"`.
        field: &'static str,
        /// Its length.
        len: usize,
        /// The largest length the wire format can carry.
        max: usize,
    },
    /// CoLa-A: a text field or raw parameter block contains STX (0x02) or ETX (0x03), which would
    /// end the telegram early on the wire.
    ControlByte {
        /// The field.
        field: &'static str,
        /// The offending byte.
        byte: u8,
        /// Its index in the field.
        index: usize,
    },
    /// The command name of a [`RawTelegram`](crate::RawTelegram) is empty or contains a byte
    /// outside printable ASCII (0x21..=0x7E), so it would not parse back.
    InvalidName,
}

impl fmt::Display for EmitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EmitError::TooLong { field, len, max } => write!(
                f,
                "cannot emit telegram: {field} has {len} entries, the wire format allows at most {max}"
            ),
            EmitError::ControlByte { field, byte, index } => write!(
                f,
                "cannot emit CoLa-A telegram: {field} contains byte 0x{byte:02X} at index {index}, which would end the frame early"
            ),
            EmitError::InvalidName => f.write_str(
                "cannot emit telegram: command name is empty or not printable ASCII without spaces",
            ),
        }
    }
}

impl std::error::Error for EmitError {}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn checksum_message_names_both_bytes() {
        let e = FrameError::ChecksumMismatch {
            got: 0x1F,
            want: 0x07,
        };
        assert!(
            e.to_string()
                .starts_with("CoLa-B frame: checksum mismatch (got 0x1F, want 0x07)")
        );
    }

    #[test]
    fn token_text_truncates_and_escapes() {
        let t = TokenText::new(b"\x01ABCDEFGHIJKLMNOPQRSTU");
        assert_eq!(t.as_bytes().len(), 16);
        assert!(t.is_truncated());
        assert_eq!(t.to_string(), "\"\\x01ABCDEFGHIJKLMNO…\"");
    }

    #[test]
    fn parse_error_gives_payload_and_frame_offsets() {
        let e = ParseError {
            dialect: Dialect::ColaB,
            command: "sSN LMDscandata",
            field: "scan frequency",
            offset: 44,
            kind: ParseErrorKind::Truncated {
                needed: 4,
                available: 2,
            },
        };
        assert_eq!(
            e.to_string(),
            "CoLa-B sSN LMDscandata: scan frequency at payload byte 44 (frame byte 52): truncated (needs 4 bytes, 2 left in the payload)"
        );
    }
}
