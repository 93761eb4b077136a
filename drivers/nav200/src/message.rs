//! What requests and replies share: their error types and the frame assembly.

use core::fmt;

use crate::frame::{Code, Frame, FrameBuf, FrameError, MIN_FRAME_LEN, STX, bcc};
use crate::wire::{ByteOrder, Writer};

/// Which side of the exchange a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// Host to NAV200.
    Request,
    /// NAV200 to host.
    Reply,
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MessageKind::Request => f.write_str("request"),
            MessageKind::Reply => f.write_str("reply"),
        }
    }
}

/// Why a frame could not be parsed as a request or a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParseError {
    /// The bytes are not a well-formed frame (STX, length, BCC).
    Frame(FrameError),
    /// The mode/function pair is not a known message of this kind.
    UnknownCode {
        /// Request or reply.
        kind: MessageKind,
        /// Mode and function found.
        code: Code,
    },
    /// The message is known but its length byte is not the one its layout requires.
    BadLength {
        /// Request or reply.
        kind: MessageKind,
        /// Mode and function.
        code: Code,
        /// The frame's length byte.
        length: u8,
        /// The length the message requires.
        want: u8,
    },
}

impl From<FrameError> for ParseError {
    fn from(e: FrameError) -> Self {
        ParseError::Frame(e)
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ParseError::Frame(e) => e.fmt(f),
            ParseError::UnknownCode { kind, code } => {
                write!(f, "NAV200 {kind}: unknown mode/function '{code}'")
            }
            ParseError::BadLength {
                kind,
                code,
                length,
                want,
            } => write!(
                f,
                "NAV200 {kind} '{code}': length byte {length}, want {want} ({} data bytes)",
                usize::from(want).saturating_sub(MIN_FRAME_LEN)
            ),
        }
    }
}

impl std::error::Error for ParseError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ParseError::Frame(e) => Some(e),
            _ => None,
        }
    }
}

/// Why a message could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmitError {
    /// The output buffer is shorter than the frame.
    BufferTooSmall {
        /// Bytes the frame needs.
        need: usize,
        /// Bytes the buffer has.
        have: usize,
    },
}

impl fmt::Display for EmitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            EmitError::BufferTooSmall { need, have } => write!(
                f,
                "NAV200 emit: output buffer has {have} bytes, the frame needs {need}"
            ),
        }
    }
}

impl std::error::Error for EmitError {}

/// Checks `bytes` as exactly one frame.
pub(crate) fn check_exact(bytes: &[u8]) -> Result<Frame<&[u8]>, FrameError> {
    let frame = Frame::new_checked(bytes)?;
    let length = frame.length();
    if bytes.len() != usize::from(length) {
        return Err(FrameError::TrailingBytes {
            length,
            available: bytes.len(),
        });
    }
    Ok(frame)
}

/// Checks the data length of a known message.
pub(crate) fn expect_data_len(
    kind: MessageKind,
    code: Code,
    data: &[u8],
    want: usize,
) -> Result<(), ParseError> {
    if data.len() == want {
        Ok(())
    } else {
        Err(ParseError::BadLength {
            kind,
            code,
            length: u8::try_from(data.len() + MIN_FRAME_LEN).unwrap_or(u8::MAX),
            want: u8::try_from(want + MIN_FRAME_LEN).unwrap_or(u8::MAX),
        })
    }
}

/// Assembles a frame: header, data written by `write`, BCC.
pub(crate) fn build_frame(
    code: Code,
    data_len: usize,
    order: ByteOrder,
    write: impl FnOnce(&mut Writer<'_>),
) -> FrameBuf {
    let total = data_len + MIN_FRAME_LEN;
    // Every message's data is at most 13 bytes, so `total` fits a u8.
    let mut buf = FrameBuf::zeroed(u8::try_from(total).unwrap_or(u8::MAX));
    let bytes = buf.as_mut_bytes();
    if let [stx, length, mode, function, rest @ ..] = bytes {
        *stx = STX;
        *length = u8::try_from(total).unwrap_or(u8::MAX);
        *mode = code.mode;
        *function = code.function;
        let data_end = rest.len().saturating_sub(1);
        if let Some(data) = rest.get_mut(..data_end) {
            let mut w = Writer::new(data, order);
            write(&mut w);
        }
    }
    let end = bytes.len().saturating_sub(1);
    let check = bcc(bytes.get(..end).unwrap_or(&[]));
    if let Some(last) = bytes.last_mut() {
        *last = check;
    }
    buf
}

/// Copies a built frame into a caller's buffer.
pub(crate) fn copy_out(frame: &FrameBuf, out: &mut [u8]) -> Result<usize, EmitError> {
    let src = frame.as_bytes();
    match out.get_mut(..src.len()) {
        Some(dst) => {
            dst.copy_from_slice(src);
            Ok(src.len())
        }
        None => Err(EmitError::BufferTooSmall {
            need: src.len(),
            have: out.len(),
        }),
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_messages() {
        let e = ParseError::BadLength {
            kind: MessageKind::Reply,
            code: Code::new(b'P', b'P'),
            length: 16,
            want: 17,
        };
        assert_eq!(
            e.to_string(),
            "NAV200 reply 'PP': length byte 16, want 17 (12 data bytes)"
        );
        let e = ParseError::UnknownCode {
            kind: MessageKind::Request,
            code: Code::new(b'X', b'Y'),
        };
        assert_eq!(e.to_string(), "NAV200 request: unknown mode/function 'XY'");
        let e = EmitError::BufferTooSmall { need: 17, have: 8 };
        assert_eq!(
            e.to_string(),
            "NAV200 emit: output buffer has 8 bytes, the frame needs 17"
        );
    }

    #[test]
    fn test_check_exact() {
        assert!(check_exact(&[0x02, 0x05, 0x50, 0x50, 0x07]).is_ok());
        assert_eq!(
            check_exact(&[0x02, 0x05, 0x50, 0x50, 0x07, 0x00]),
            Err(FrameError::TrailingBytes {
                length: 5,
                available: 6
            })
        );
    }
}
