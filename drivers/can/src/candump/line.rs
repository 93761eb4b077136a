//! One line of a `candump -L` log ([`LogRecord`]): timestamp, interface, frame and the
//! trailing tokens, parsed from and written to text. Sans-IO: strings in, strings out.

use std::fmt::Write as _;

use super::error::{CandumpError, WriteLineError};
use super::frame::LogFrame;
use super::text::{char_at, parse_frame, write_frame};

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

/// Parses one `candump -L` line (a trailing `\n` or `\r\n` is allowed).
///
/// ```
/// use agv_can::candump::{parse_line, Precision};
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

/// Appends `record` as one `candump -L` line, newline included, with the timestamp at
/// `precision` (seconds zero-padded to 10 digits). Validates the interface name and the
/// trailing text first and writes nothing if they could not be read back.
///
/// ```
/// use agv_can::candump::{parse_line, write_line, Precision};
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

#[cfg(test)]
pub(super) mod test {
    use super::*;
    use crate::candump::error::Field;
    use crate::candump::frame::{CanId, FrameKind};
    use crate::frame::{CAN_EFF_MASK, CAN_ERR_MASK};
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
        assert!(e.bus_off);
        assert_eq!(e.controller, Some(crate::err::CAN_ERR_CRTL_TX_PASSIVE));
        assert_eq!(e.protocol, None);
        assert_eq!(
            e.to_string(),
            "controller problem (TX error passive); bus-off"
        );
        // Protocol violation with counters: the decode is the crate's BusError.
        let r = line("(1735270496.916858) can0 2000028A#0000840A00008000");
        let e = r.frame.error().unwrap();
        assert_eq!(e, crate::BusError::decode(0x28A, r.frame.data()));
        assert_eq!(e.counters(), Some((0x80, 0x00)));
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
    fn test_drop_count() {
        assert_eq!(
            parse_drop_count("DROPCOUNT: dropped 12 CAN frames on 'can0' socket (total drops 40)"),
            Some(12)
        );
        assert_eq!(parse_drop_count("(1.000000) can0 123#"), None);
        assert_eq!(parse_drop_count("DROPCOUNT: dropped x"), None);
    }

    pub(crate) fn can_id() -> impl Strategy<Value = CanId> {
        prop_oneof![
            (0u16..=0x7FF).prop_map(|id| CanId::standard(id).unwrap()),
            (0u32..=CAN_EFF_MASK).prop_map(|id| CanId::extended(id).unwrap()),
        ]
    }

    pub(crate) fn log_frame() -> impl Strategy<Value = LogFrame> {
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

    pub(crate) fn record() -> impl Strategy<Value = LogRecord> {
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

    }
}
