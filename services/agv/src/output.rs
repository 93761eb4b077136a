//! What every subcommand shares: the failure type behind the exit codes, and a stdout that
//! reports write errors instead of panicking (`println!` panics on a closed pipe).

use std::fmt;
use std::io::{self, BufWriter, StdoutLock, Write};
use std::process::ExitCode;

/// Exit code for bad input: an unreadable or malformed file, a bad flag value.
pub(crate) const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for any other failure.
pub(crate) const EXIT_FAILURE: u8 = 1;

/// Why a subcommand stopped: one line for stderr and the exit code.
#[derive(Debug)]
pub(crate) struct Failure {
    /// 1 or 2 ([`EXIT_FAILURE`], [`EXIT_BAD_INPUT`]).
    pub(crate) code: u8,
    /// The message, one line; empty for a silent stop (stdout closed by the reader).
    pub(crate) message: String,
}

impl Failure {
    /// Bad input (exit code 2).
    pub(crate) fn bad_input(message: impl fmt::Display) -> Failure {
        Failure {
            code: EXIT_BAD_INPUT,
            message: agv_config::diag::one_line(&message.to_string()),
        }
    }

    /// Any other failure (exit code 1).
    pub(crate) fn other(message: impl fmt::Display) -> Failure {
        Failure {
            code: EXIT_FAILURE,
            message: agv_config::diag::one_line(&message.to_string()),
        }
    }
}

/// Prints the failure (prefixed with the command, e.g. `agv decode lms`) and gives its exit
/// code; a successful run gives its own code.
pub(crate) fn finish(command: &str, result: Result<ExitCode, Failure>) -> ExitCode {
    match result {
        Ok(code) => code,
        // The reader closed stdout (`agv decode can log | head`): stop quietly.
        Err(f) if f.message.is_empty() => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("{command}: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

/// Buffered stdout whose errors are [`Failure`]s.
pub(crate) struct Out {
    inner: BufWriter<StdoutLock<'static>>,
}

impl Out {
    /// Locks stdout.
    pub(crate) fn stdout() -> Out {
        Out {
            inner: BufWriter::new(io::stdout().lock()),
        }
    }

    /// Writes `text` and a line feed.
    pub(crate) fn line(&mut self, text: &str) -> Result<(), Failure> {
        self.inner
            .write_all(text.as_bytes())
            .and_then(|()| self.inner.write_all(b"\n"))
            .map_err(write_failure)
    }

    /// Writes `value` as one line of JSON.
    pub(crate) fn json(&mut self, value: &impl serde::Serialize) -> Result<(), Failure> {
        serde_json::to_writer(&mut self.inner, value).map_err(|e| match e.io_error_kind() {
            Some(kind) => write_failure(io::Error::from(kind)),
            None => Failure::other(format!("cannot write JSON: {e}")),
        })?;
        self.inner.write_all(b"\n").map_err(write_failure)
    }

    /// Flushes; call before returning.
    pub(crate) fn flush(&mut self) -> Result<(), Failure> {
        self.inner.flush().map_err(write_failure)
    }
}

fn write_failure(e: io::Error) -> Failure {
    if e.kind() == io::ErrorKind::BrokenPipe {
        Failure {
            code: EXIT_FAILURE,
            message: String::new(),
        }
    } else {
        Failure::other(format!("cannot write to stdout: {e}"))
    }
}
