//! `agv decode`: device captures in, one decoded record per telegram or frame out.
//!
//! - [`lms`]: raw bytes of an LMS1xx TCP stream (CoLa-A or CoLa-B) to JSON lines.
//! - [`can`]: a `candump -L` log decoded as CANopen, as text or JSON lines.

use std::process::ExitCode;

use clap::Subcommand;

use crate::output::finish;

mod can;
mod lms;

#[derive(Debug, Subcommand)]
pub(crate) enum DecodeCommand {
    /// Decode a capture of an LMS1xx TCP stream (CoLa-A or CoLa-B): one JSON object per
    /// telegram.
    ///
    /// Scans (`sSN`/`sRA LMDscandata`) give every header field and, per channel, its name,
    /// scale, offset, start angle and step (degrees), count and raw values. Other telegrams
    /// give `command` and their fields as `body` (Rust debug form). A frame that does not
    /// deframe or parse gives an object with `error` (the codec's message) and decoding goes
    /// on; garbage between frames is skipped.
    ///
    /// Exit code: 0 if every telegram decoded, 2 if some did not (or the file cannot be read
    /// or holds no CoLa frame), 1 on other failures.
    #[command(
        after_help = "Example:\n  agv decode lms capture.bin | jq -c 'select(.command == \"sSN LMDscandata\") | .scan_counter'"
    )]
    Lms(lms::LmsArgs),
    /// Decode a `candump -L` log as CANopen: one line per frame.
    ///
    /// Each line has the timestamp, the interface, the frame as candump writes it and its
    /// decode: NMT (command, target), SYNC (counter), EMCY (node, code, class, error
    /// register), TPDO/RPDO (node, number, bytes; with our drives' default mapping RPDO1 =
    /// controlword + target velocity, TPDO1 = statusword + position, TPDO2 = velocity, and
    /// the CiA 402 state from the statusword), SDO requests and responses (upload, download,
    /// abort; index:sub, value, abort code), heartbeats (node, NMT state) and error frames
    /// (CAN_ERR classes).
    ///
    /// A line that is not a valid candump record gives one error line on stderr naming the
    /// line number (with --json: a JSON object with `line` and `error` on stdout), and
    /// decoding goes on. Lines not starting with `(` (comments, DROPCOUNT notices) are
    /// skipped, as canplayer does.
    ///
    /// Exit code: 0 if every line was a valid record, 2 if some were not (or the file cannot
    /// be read), 1 on other failures.
    #[command(after_help = "Example:\n  candump -L can0 > bus.log\n  agv decode can bus.log")]
    Can(can::CanArgs),
}

/// Runs one `agv decode` subcommand.
pub(crate) fn run(command: &DecodeCommand) -> ExitCode {
    match command {
        DecodeCommand::Lms(args) => finish("agv decode lms", lms::run(args)),
        DecodeCommand::Can(args) => finish("agv decode can", can::run(args)),
    }
}
