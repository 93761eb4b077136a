//! The text of one frame, as `candump` prints and `canplayer` reads it: `123#DEADBEEF`,
//! `12345678#00`, `123#R4`, `123#1122334455667788_E`, `123##5112233`, `20000040#...`
//! (the grammar table is in the module documentation of `candump`). Parsing is stricter
//! than can-utils' `parse_canframe` where candump never writes what it accepts; writing
//! allocates nothing ([`fmt_frame`] writes to any `fmt::Write`).

use core::fmt;

use super::error::{CandumpError, Field};
use super::frame::{CANFD_MAX_DLEN, FrameKind, LogFrame};
use crate::frame::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_ERR_MASK, CAN_MAX_DLEN, CAN_RTR_FLAG,
    CAN_SFF_MASK,
};

/// The character starting at byte `i` of `s` (U+FFFD if `i` is not a boundary).
pub(super) fn char_at(s: &str, i: usize) -> char {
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

fn push_hex_byte(out: &mut impl fmt::Write, b: u8) -> fmt::Result {
    out.write_char(hex_digit(b >> 4))?;
    out.write_char(hex_digit(b))
}

fn push_id(out: &mut impl fmt::Write, id: u32, digits: u32) -> fmt::Result {
    for i in (0..digits).rev() {
        let shift = i * 4;
        out.write_char(hex_digit(((id >> shift) & 0xF) as u8))?;
    }
    Ok(())
}

/// Writes the frame as `candump` prints it (`snprintf_canframe` without separators):
/// upper-case hex, 3 or 8 id digits, the remote length digit when not 0. No allocation.
pub(crate) fn fmt_frame(frame: &LogFrame, out: &mut impl fmt::Write) -> fmt::Result {
    match frame.kind {
        FrameKind::Error => push_id(out, frame.id | CAN_ERR_FLAG, 8)?,
        _ if frame.extended => push_id(out, frame.id, 8)?,
        _ => push_id(out, frame.id, 3)?,
    }
    out.write_char('#')?;
    match frame.kind {
        FrameKind::Remote => {
            out.write_char('R')?;
            if frame.len != 0 {
                out.write_char(hex_digit(frame.len))?;
                if let Some(dlc) = frame.len8_dlc() {
                    out.write_char('_')?;
                    out.write_char(hex_digit(dlc))?;
                }
            }
        }
        FrameKind::Fd { flags } => {
            out.write_char('#')?;
            out.write_char(hex_digit(flags))?;
            for &b in frame.data() {
                push_hex_byte(out, b)?;
            }
        }
        FrameKind::Data | FrameKind::Error => {
            for &b in frame.data() {
                push_hex_byte(out, b)?;
            }
            if let Some(dlc) = frame.len8_dlc() {
                out.write_char('_')?;
                out.write_char(hex_digit(dlc))?;
            }
        }
    }
    Ok(())
}

/// Appends the frame as `candump` prints it (`snprintf_canframe` without separators):
/// upper-case hex, 3 or 8 id digits.
pub fn write_frame(frame: &LogFrame, out: &mut String) {
    // Writing to a String cannot fail.
    let _ = fmt_frame(frame, out);
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::candump::frame::CanId;

    fn std_id(id: u16) -> CanId {
        CanId::standard(id).unwrap()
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
}
