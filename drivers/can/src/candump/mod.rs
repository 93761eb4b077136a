//! The `candump -L` log format of linux-can/can-utils: a log of CAN frames (not of
//! CANopen: what a frame means to CANopen is `agv_canopen::candump`'s, on top of this).
//!
//! Sans-IO grammar, one concept per file:
//!
//! - `frame`: one logged frame ([`LogFrame`], [`CanId`], [`FrameKind`]) and the conversions
//!   from and to the transports' [`CanFrame`](crate::CanFrame);
//! - `text`: its text both ways ([`parse_frame`], [`write_frame`]);
//! - `line`: one line ([`LogRecord`], [`parse_line`], [`write_line`], [`parse_drop_count`]);
//! - `error`: why a line could not be read or written ([`CandumpError`], [`WriteLineError`]);
//! - `reader`: the thin I/O layer, [`Reader`] over any `std::io::BufRead` (line numbers,
//!   bounded line length, skipped and `DROPCOUNT` lines).
//!
//! Error frames are decoded by the crate's one decoder, [`BusError`](crate::BusError).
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

mod error;
mod frame;
mod line;
mod reader;
mod text;

pub use error::{CandumpError, Field, WriteLineError};
pub use frame::{
    CANFD_BRS, CANFD_ESI, CANFD_FDF, CANFD_MAX_DLEN, CanId, FrameKind, LogFrame, LogFrameError,
    NotClassicCan,
};
pub use line::{Direction, LogRecord, Precision, parse_drop_count, parse_line, write_line};
pub use reader::{MAX_LINE_LEN, ReadError, Reader};
pub(crate) use text::fmt_frame;
pub use text::{parse_frame, write_frame};
