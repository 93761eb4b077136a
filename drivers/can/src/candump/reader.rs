//! The thin I/O layer: [`Reader`] reads a whole `candump -L` log from any [`BufRead`], one
//! [`LogRecord`] per line, with line numbers in its errors. Everything it knows about the
//! format is [`parse_line`] and [`parse_drop_count`]; only this file touches `std::io`.

use std::fmt;
use std::io::{self, BufRead};

use super::error::CandumpError;
use super::line::{LogRecord, parse_drop_count, parse_line};

/// Longest line [`Reader`] accepts, newline included.
pub const MAX_LINE_LEN: usize = 64 * 1024;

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
/// use agv_can::candump::Reader;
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
    use crate::candump::line::test::record;
    use crate::candump::line::{Direction, write_line};
    use proptest::prelude::*;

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

    proptest! {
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
        fn reader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            for item in Reader::new(io::BufReader::with_capacity(5, &bytes[..])) {
                let _ = item.map_err(|e| e.to_string());
            }
        }
    }
}
