//! What every process of the AGV set does the same way, at its start and in its loop.
//!
//! - [`init_logging`]: `tracing` to stderr, level from `RUST_LOG` (default `info`), format
//!   from `AGV_LOG_FORMAT` ([`LogFormat`]: `text`, the default, or `json`, one object per
//!   line). Colour only when stderr is a terminal and `NO_COLOR` is unset or empty, so a pipe,
//!   a file, journald or the launcher's combined log never holds ANSI escapes. The launcher
//!   prefixes each line it forwards with `[name]`; JSON lines carry `"process"` themselves.
//! - [`load_config`]: the one configuration schema ([`agv_config`]), validated the same way
//!   as `agv config check`; on error one line naming the file, line and key, exit code 2
//!   ([`config_error`] for a value the process itself rejects).
//! - The loop's wiring every process shares: [`open_bus`], [`subscribe`] (and
//!   [`subscribe_polling`]) and [`advertise`]
//!   (a failure names the topic) and [`LoopError`]; [`drain`] and
//!   [`newest`] to take what a subscriber queued, [`count_publish`]; the latency options
//!   [`SpinArgs`] and their [`agv_ipc::WaitStrategy`]; the summary timer
//!   [`SummaryTimer`]; the sleep a stop request cuts short, [`sleep_unless`].
//!
//! Processes log at info only outside their control cycle (connections, state changes,
//! periodic summaries); the cycle itself logs at debug or below. Summary and stop lines give
//! one field per counter (`tx_frames=12 rx_frames=30`, in JSON numbers), never a `Debug`
//! dump of a struct, so a log pipeline reads them without parsing Rust syntax.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use std::fmt;
use std::io::IsTerminal;
use std::path::Path;
use std::str::FromStr;

use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::time::{FormatTime, SystemTime};
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;

pub use agv_config::{Config, EXIT_BAD_CONFIG};

mod drain;
mod ports;
mod realtime;
pub mod stages;
mod timing;
mod wait;
pub use drain::{count_publish, drain, newest};
pub use ports::{
    LoopError, PortError, advertise, config_error, open_bus, subscribe, subscribe_polling,
};
pub use realtime::{Scheduling, set_fifo_priority, set_niceness};
pub use timing::{Periodic, sleep_unless};
pub use wait::{SUMMARY_PERIOD, SpinArgs, SummaryTimer};

/// The environment variable that selects the log format of every process: `text` (the
/// default when unset or empty) or `json`. The launcher passes its environment on, so
/// `AGV_LOG_FORMAT=json agv run --profile sim` switches the whole set.
pub const LOG_FORMAT_ENV: &str = "AGV_LOG_FORMAT";

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFormat {
    /// `2025-01-01T12:00:00.000000Z  INFO can-driver stopped tx_frames=12 rx_frames=30`.
    #[default]
    Text,
    /// One JSON object per line: `timestamp` (RFC 3339, UTC), `level`, `process`,
    /// `message`, then the event's fields at the top level (numbers as JSON numbers,
    /// `Display`/`Debug` values as strings). Spans are not shown (the processes use none).
    Json,
}

/// Why [`LOG_FORMAT_ENV`] names no log format.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogFormatError {
    /// A value that is neither `text` nor `json`.
    Unknown(String),
    /// The variable is not valid UTF-8.
    NotUnicode,
}

impl std::fmt::Display for LogFormatError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unknown(v) => {
                write!(f, "{LOG_FORMAT_ENV}={v}: unknown log format (text or json)")
            }
            Self::NotUnicode => write!(f, "{LOG_FORMAT_ENV}: not valid UTF-8"),
        }
    }
}

impl std::error::Error for LogFormatError {}

impl FromStr for LogFormat {
    type Err = LogFormatError;

    /// `text` or `json`, case-insensitive; the empty string is `text`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "" | "text" => Ok(Self::Text),
            "json" => Ok(Self::Json),
            other => Err(LogFormatError::Unknown(other.to_string())),
        }
    }
}

impl LogFormat {
    /// The format [`LOG_FORMAT_ENV`] asks for; an unknown value is reported in the `Err`.
    pub fn from_env() -> Result<Self, LogFormatError> {
        match std::env::var(LOG_FORMAT_ENV) {
            Ok(v) => v.parse(),
            Err(std::env::VarError::NotPresent) => Ok(Self::Text),
            Err(std::env::VarError::NotUnicode(_)) => Err(LogFormatError::NotUnicode),
        }
    }
}

/// Whether text lines are coloured: only on a terminal, and not when `no_color` (the value
/// of `NO_COLOR`, see <https://no-color.org>) is set to something non-empty.
pub fn colour_wanted(stderr_is_terminal: bool, no_color: Option<&std::ffi::OsStr>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

/// Installs the process's log subscriber (see the crate documentation for the format and
/// colour rules). Safe to call once; later calls do nothing. An unknown `AGV_LOG_FORMAT` is
/// reported on stderr and the text format is used: logging never stops a process.
pub fn init_logging(process: &'static str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let format = LogFormat::from_env().unwrap_or_else(|e| {
        eprintln!("{process}: {e}; using text");
        LogFormat::Text
    });
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Text => builder
            .with_target(false)
            .with_ansi(colour_wanted(
                std::io::stderr().is_terminal(),
                std::env::var_os("NO_COLOR").as_deref(),
            ))
            .try_init(),
        LogFormat::Json => builder
            .with_ansi(false)
            .event_format(JsonLines { process })
            .try_init(),
    };
    tracing::debug!(process, ?format, "logging started");
}

/// The [`LogFormat::Json`] event format: one object per line, the event's fields flat at the
/// top level after `timestamp`, `level`, `process` and `message`.
#[derive(Debug, Clone, Copy)]
pub struct JsonLines {
    /// The value of the `process` key.
    pub process: &'static str,
}

impl<S, N> FormatEvent<S, N> for JsonLines
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        _ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        let mut timestamp = String::new();
        SystemTime.format_time(&mut Writer::new(&mut timestamp))?;
        let mut fields = JsonFields::default();
        event.record(&mut fields);
        let mut line = String::with_capacity(128);
        line.push('{');
        push_pair(&mut line, "timestamp", &timestamp.into());
        line.push(',');
        push_pair(
            &mut line,
            "level",
            &event.metadata().level().as_str().into(),
        );
        line.push(',');
        push_pair(&mut line, "process", &self.process.into());
        line.push(',');
        push_pair(&mut line, "message", &fields.message.unwrap_or_default());
        for (key, value) in &fields.fields {
            line.push(',');
            push_pair(&mut line, key, value);
        }
        line.push('}');
        writeln!(writer, "{line}")
    }
}

fn push_pair(line: &mut String, key: &str, value: &serde_json::Value) {
    // Serialising a string or a `Value` into JSON text cannot fail.
    line.push_str(&serde_json::to_string(key).unwrap_or_default());
    line.push(':');
    line.push_str(&serde_json::to_string(value).unwrap_or_else(|_| "null".into()));
}

/// An event's fields in the order they were written.
#[derive(Default)]
struct JsonFields {
    message: Option<serde_json::Value>,
    fields: Vec<(&'static str, serde_json::Value)>,
}

impl JsonFields {
    fn put(&mut self, field: &Field, value: serde_json::Value) {
        if field.name() == "message" {
            self.message = Some(value);
        } else {
            self.fields.push((field.name(), value));
        }
    }
}

impl Visit for JsonFields {
    fn record_f64(&mut self, field: &Field, value: f64) {
        // NaN and infinities have no JSON number: they are written as strings ("NaN", "inf").
        let v = serde_json::Number::from_f64(value)
            .map_or_else(|| value.to_string().into(), serde_json::Value::Number);
        self.put(field, v);
    }
    fn record_i64(&mut self, field: &Field, value: i64) {
        self.put(field, value.into());
    }
    fn record_u64(&mut self, field: &Field, value: u64) {
        self.put(field, value.into());
    }
    fn record_bool(&mut self, field: &Field, value: bool) {
        self.put(field, value.into());
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        self.put(field, value.into());
    }
    fn record_error(&mut self, field: &Field, value: &(dyn std::error::Error + 'static)) {
        self.put(field, value.to_string().into());
    }
    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        self.put(field, format!("{value:?}").into());
    }
}

/// Loads and validates the configuration; on an error prints its one line
/// (`PROCESS: configuration error: FILE:LINE: KEY: ...`) to stderr and returns the exit code
/// [`EXIT_BAD_CONFIG`] for `main` to return (a library never exits the process):
///
/// ```no_run
/// # use std::process::ExitCode;
/// # fn main() -> ExitCode {
/// let config = match agv_runtime::load_config("vehicle.toml".as_ref(), "estimator") {
///     Ok(c) => c,
///     Err(code) => return code,
/// };
/// # ExitCode::SUCCESS
/// # }
/// ```
pub fn load_config(path: &Path, process: &str) -> Result<Config, std::process::ExitCode> {
    agv_config::load(path).map_err(|e| {
        eprintln!("{process}: configuration error: {e}");
        std::process::ExitCode::from(EXIT_BAD_CONFIG as u8)
    })
}

/// Exponential back-off between reconnection attempts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    min_s: f64,
    max_s: f64,
    next_s: f64,
}

impl Backoff {
    /// Starts at `min_s`, doubles up to `max_s`.
    pub fn new(min_s: f64, max_s: f64) -> Self {
        let min_s = min_s.max(0.0);
        Self {
            min_s,
            max_s: max_s.max(min_s),
            next_s: min_s,
        }
    }

    /// The delay to wait now; the next one is twice as long (up to the maximum).
    pub fn next_delay_s(&mut self) -> f64 {
        let d = self.next_s;
        self.next_s = (self.next_s * 2.0).min(self.max_s);
        d
    }

    /// Back to the minimum (after a connection that worked).
    pub fn reset(&mut self) {
        self.next_s = self.min_s;
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_maximum_and_resets() {
        let mut b = Backoff::new(0.2, 1.0);
        let d: Vec<f64> = (0..5).map(|_| b.next_delay_s()).collect();
        assert_eq!(d, [0.2, 0.4, 0.8, 1.0, 1.0]);
        b.reset();
        assert_eq!(b.next_delay_s(), 0.2);
    }

    #[test]
    fn log_format_parses_text_and_json_and_names_a_wrong_value() {
        assert_eq!("".parse::<LogFormat>(), Ok(LogFormat::Text));
        assert_eq!("text".parse::<LogFormat>(), Ok(LogFormat::Text));
        assert_eq!(" JSON ".parse::<LogFormat>(), Ok(LogFormat::Json));
        let e = "yaml".parse::<LogFormat>().unwrap_err();
        assert_eq!(e, LogFormatError::Unknown("yaml".into()));
        assert!(e.to_string().contains("AGV_LOG_FORMAT=yaml"), "{e}");
    }

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        use std::ffi::OsStr;
        assert!(colour_wanted(true, None));
        assert!(colour_wanted(true, Some(OsStr::new(""))));
        assert!(!colour_wanted(true, Some(OsStr::new("1"))));
        assert!(!colour_wanted(false, None));
    }

    /// A `MakeWriter` into a shared buffer.
    #[derive(Clone, Default)]
    struct Buffer(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

    impl std::io::Write for Buffer {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Buffer {
        type Writer = Buffer;
        fn make_writer(&'a self) -> Buffer {
            self.clone()
        }
    }

    #[test]
    fn json_lines_put_every_field_flat_with_numbers_as_numbers() {
        let buf = Buffer::default();
        let subscriber = tracing_subscriber::fmt()
            .with_writer(buf.clone())
            .with_ansi(false)
            .event_format(JsonLines { process: "unit" })
            .finish();
        tracing::subscriber::with_default(subscriber, || {
            let e = std::io::Error::other("bus \"down\"\nagain");
            tracing::info!(
                tx_frames = 12_u64,
                skew_ms = 0.5,
                nan = f64::NAN,
                ok = true,
                "stopped"
            );
            tracing::warn!(%e, delta = -3_i64, "failed {}", 7);
        });
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
            .collect();
        assert_eq!(lines.len(), 2, "{text}");
        let first = &lines[0];
        assert_eq!(first["level"], "INFO");
        assert_eq!(first["process"], "unit");
        assert_eq!(first["message"], "stopped");
        assert_eq!(first["tx_frames"], 12);
        assert_eq!(first["skew_ms"], 0.5);
        assert_eq!(first["nan"], "NaN");
        assert_eq!(first["ok"], true);
        assert!(
            first["timestamp"].as_str().unwrap().ends_with('Z'),
            "{first}"
        );
        assert_eq!(lines[1]["message"], "failed 7");
        assert_eq!(lines[1]["e"], "bus \"down\"\nagain");
        assert_eq!(lines[1]["delta"], -3);
        assert!(!text.contains('\x1b'));
        // The keys come in a fixed order: the four common ones first.
        assert!(text.starts_with("{\"timestamp\":"), "{text}");
    }
}
