//! The nav200-reader process's policy as pure logic: [`Node`] takes the time and what happened
//! on the serial port (opened or not, bytes read, the port failing, a timer tick) and says
//! what to do ([`Effect`]): bytes to write, a [`NavPose`] to publish, the port to close, a
//! line to log. The binary (`src/main.rs`) owns the port and the publisher and carries the
//! effects out; it decides nothing.
//!
//! Every time is CLOCK_MONOTONIC in ns, the clock of the samples' headers
//! (`agv_ipc::clock::monotonic_ns` in the process, any number in a test).
//!
//! - **Opening**: at start, and [`Node::open_in_s`] after a failure, with back-off (0.5 s,
//!   doubled up to 5 s; back to 0.5 s once the device acknowledged positioning mode, i.e.
//!   answers end to end). A port that cannot be opened is one error line naming the path;
//!   the same error again is logged at debug, so a missing adapter does not flood the log.
//! - **An open port** ([`Node::on_opened`]) restarts the [`Poller`]: positioning mode (`PA`)
//!   first, then the position (`PP`) every poll period (the table of the [crate]
//!   documentation says what each answer publishes).
//! - **Stamps**: a sample's `origin_ns` is the time the pose was measured, as well as the
//!   host can tell: the middle of its request/reply exchange (the write of the request and
//!   the read that completed the reply) minus [`NodeConfig::measurement_age_s`]
//!   (`devices.nav200.measurement_age_s`). The protocol carries no time, and the public
//!   sources give the device's update period (a nominal 135 ms) but not how old the pose it
//!   answers with is; with an age of 0 the stamp is the middle of the exchange. A device
//!   that answers with its last measurement, taken every T s independently of the
//!   requests, answers with a pose on average T/2 older than the request (`agv-sim`'s:
//!   T = 0.1 s, age 0.05 s). The receive time would stamp every pose late by that age
//!   plus the exchange. A sample for a request that timed out carries the time of the tick
//!   that found it so. `stamp_ns` is the publisher's (the publish time).
//! - **Device faults** (timeouts, error replies, no fix, a bad BCC, garbage) are never fatal:
//!   counted, published as `valid = 0` where the table says so, and logged at warn the first
//!   time of each kind per summary period, at debug after that. Once the device answers again
//!   after timeouts, one line says how many there were.
//! - **Transport faults** ([`PortError`]: a failed read or write, end of file, the read
//!   timeout that cannot be set; [`read_outcome`] tells a read's failure from no data) close the port ([`Effect::Close`]) and re-open it after the
//!   back-off, logged with the reason and the delay. A write that fails skips the batch's
//!   later writes.
//! - **A sample the bus refuses** is counted (the first logged at warn, later ones at debug).
//! - **Ticks** ([`Node::on_tick`]): the poller's schedule and reply timeouts, the summary
//!   every `summary_period_s`; [`Node::read_wait`] says how long the next read may wait.
//!
//! The node reads no clock, does no I/O and does not allocate while the port works.

use core::fmt;
use std::io;
use std::time::Duration;

use agv_ipc::IpcError;
use agv_ipc_types::NavPose;
use agv_nav200::{Code, FrameError};
use agv_runtime::{Backoff, Periodic};
use tracing::{debug, error, info, warn};

use crate::{
    Counters, Event as PollerEvent, Output, Poller, PollerConfig, PortSettings, SettingsError,
};

/// First delay before re-opening the port, s.
pub const REOPEN_MIN_S: f64 = 0.5;
/// Longest delay between attempts to open the port, s.
pub const REOPEN_MAX_S: f64 = 5.0;
/// Period of the summary line, s.
pub const SUMMARY_PERIOD_S: f64 = 30.0;
/// Longest a read waits, so that a stop request is seen promptly, s.
pub const MAX_READ_WAIT_S: f64 = 0.05;

/// Settings of the node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// The poller's settings.
    pub poller: PollerConfig,
    /// The serial line.
    pub line: PortSettings,
    /// First re-open delay, s.
    pub reopen_min_s: f64,
    /// Longest re-open delay, s.
    pub reopen_max_s: f64,
    /// Period of the summary line, s.
    pub summary_period_s: f64,
    /// How long before the middle of its request/reply exchange the device measured the
    /// pose it answers with, s (`devices.nav200.measurement_age_s`; see the
    /// [module documentation](self)).
    pub measurement_age_s: f64,
}

impl NodeConfig {
    /// The settings of `[devices.nav200]`, with the re-open delays and summary period of this
    /// module's constants (the configuration has no keys for them).
    pub fn from_config(c: &agv_config::Nav200) -> Result<Self, SettingsError> {
        Ok(Self {
            poller: PollerConfig::from_config(c),
            line: PortSettings::from_config(c)?,
            reopen_min_s: REOPEN_MIN_S,
            reopen_max_s: REOPEN_MAX_S,
            summary_period_s: SUMMARY_PERIOD_S,
            measurement_age_s: c.measurement_age_s,
        })
    }
}

/// A transport fault: the serial port, not the device.
#[derive(Debug)]
pub enum PortError {
    /// A read failed (the USB adapter unplugged: a hang-up).
    Read(io::Error),
    /// The port reported end of file.
    Eof,
    /// The read timeout could not be set.
    SetTimeout(serialport::Error),
    /// Writing a request failed.
    Write {
        /// Mode/function of the request.
        request: Code,
        /// The port's error.
        source: io::Error,
    },
}

impl fmt::Display for PortError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PortError::Read(e) => write!(f, "read failed: {e}"),
            PortError::Eof => f.write_str("the port reports end of file"),
            PortError::SetTimeout(e) => write!(f, "cannot set the read timeout: {e}"),
            PortError::Write { request, source } => {
                write!(f, "write of '{request}' failed: {source}")
            }
        }
    }
}

impl std::error::Error for PortError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PortError::Read(e) | PortError::Write { source: e, .. } => Some(e),
            PortError::SetTimeout(e) => Some(e),
            PortError::Eof => None,
        }
    }
}

/// What one read of the port means: the bytes read (0: none came within the read timeout,
/// or the read was interrupted), or the port's failure (end of file, any other error).
pub fn read_outcome(read: io::Result<usize>) -> Result<usize, PortError> {
    match read {
        Ok(0) => Err(PortError::Eof),
        Ok(n) => Ok(n),
        Err(e) => match e.kind() {
            io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => {
                Ok(0)
            }
            _ => Err(PortError::Read(e)),
        },
    }
}

/// An [`Effect`] the loop could not carry out, handed back to the node.
#[derive(Debug)]
pub enum SinkError {
    /// The bytes of an [`Effect::Send`] could not be written.
    Write(io::Error),
    /// The sample of an [`Effect::Publish`] could not be published.
    Publish(IpcError),
}

/// What the node wants done, in the order given.
#[derive(Debug)]
pub enum Effect<'a> {
    /// Write these bytes (one request frame) to the port.
    Send(&'a [u8]),
    /// Publish this sample (`origin_ns` set: the estimated measurement time).
    Publish(&'a NavPose),
    /// Close the port ([`Node::open_in_s`] says when to open it again).
    Close,
    /// Log this ([`Event::log`]).
    Log(Event),
}

/// The node's state and totals, for a summary or stop line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// The port is open.
    pub open: bool,
    /// The device is in positioning mode.
    pub positioning: bool,
    /// The poller's totals (kept across re-opened ports).
    pub counters: Counters,
    /// Samples the bus did not take.
    pub publish_errors: u64,
    /// Attempts to open the port that failed.
    pub open_failures: u64,
    /// Open ports that failed (transport faults).
    pub port_failures: u64,
}

/// Something worth a log line ([`Event::log`] gives the level).
#[derive(Debug)]
pub enum Event {
    /// The process started with these settings (info).
    Started(NodeConfig),
    /// The port was opened (info).
    Opened {
        /// Its line settings.
        line: PortSettings,
    },
    /// The port could not be opened (error; debug when `repeated`).
    OpenFailed {
        /// The port's error.
        error: serialport::Error,
        /// The same error as the attempt before.
        repeated: bool,
        /// The back-off delay's maximum, s.
        max_delay_s: f64,
    },
    /// The open port failed and was closed; it is re-opened in `retry_in_s` (warn).
    Failed {
        /// Why.
        error: PortError,
        /// The back-off delay, s.
        retry_in_s: f64,
    },
    /// What the poller noticed (already counted): warn when `first` of its kind in this
    /// summary period, debug otherwise; positioning mode at info.
    Device {
        /// The poller's event.
        event: PollerEvent,
        /// First of its kind in this summary period.
        first: bool,
    },
    /// The device answers again after `timeouts` unanswered requests (info).
    Answering {
        /// Requests that timed out before.
        timeouts: u64,
    },
    /// A sample could not be published (warn for the first, then debug).
    NotPublished {
        /// The bus's error.
        error: IpcError,
        /// Samples not published so far, this one included.
        count: u64,
    },
    /// The periodic summary (info).
    Summary(Summary),
    /// The stop line (info).
    Stopped(Summary),
}

impl Event {
    /// Writes the line; `port` is the configured port path every line names.
    pub fn log(&self, port: &str) {
        match self {
            Event::Started(c) => info!(
                port = %port,
                line = %c.line,
                byte_order = %c.poller.byte_order,
                poll_period_s = c.poller.poll_period_s,
                reply_timeout_s = c.poller.reply_timeout_s,
                measurement_age_s = c.measurement_age_s,
                "nav200-reader started"
            ),
            Event::Opened { line } => info!(port = %port, line = %line, "serial port open"),
            Event::OpenFailed {
                error,
                repeated: false,
                max_delay_s,
            } => error!(
                "cannot open the NAV200 serial port {port}: {error}; retrying with back-off (up \
                 to every {max_delay_s} s)"
            ),
            Event::OpenFailed { error, .. } => debug!(port = %port, %error, "still cannot open"),
            Event::Failed { error, retry_in_s } => warn!(
                port = %port,
                reason = %error,
                retry_in_s,
                "NAV200 serial port failed; closed, re-opening"
            ),
            Event::Device {
                event: event @ PollerEvent::PositioningMode,
                ..
            } => info!(port = %port, "{event}"),
            Event::Device { event, first: true } => {
                warn!(
                    port = %port,
                    "{event} (more of these at debug level; totals in the summary)"
                );
            }
            Event::Device { event, .. } => debug!(port = %port, "{event}"),
            Event::Answering { timeouts } => {
                info!(port = %port, timeouts, "NAV200 answering again")
            }
            Event::NotPublished { error, count: 1 } => warn!(
                port = %port,
                %error,
                "cannot publish NavPose (further failures at debug level; counted in the summary)"
            ),
            Event::NotPublished { error, count } => {
                debug!(port = %port, %error, count, "cannot publish NavPose");
            }
            Event::Summary(s) => log_summary(port, s, "nav200-reader summary"),
            Event::Stopped(s) => log_summary(port, s, "nav200-reader stopped"),
        }
    }
}

fn log_summary(port: &str, s: &Summary, what: &str) {
    let c = &s.counters;
    info!(
        port = %port,
        open = s.open,
        positioning = s.positioning,
        requests = c.requests,
        mode_entries = c.mode_entries,
        positions = c.positions,
        stalls = c.stalls,
        device_errors = c.device_errors,
        timeouts = c.timeouts,
        bcc_errors = c.bcc_errors,
        header_errors = c.header_errors,
        parse_errors = c.parse_errors,
        unexpected = c.unexpected,
        discarded_bytes = c.discarded_bytes,
        publish_errors = s.publish_errors,
        open_failures = s.open_failures,
        port_failures = s.port_failures,
        "{what}"
    );
}

/// The first event of each kind per summary period is logged at warn, the rest at debug.
#[derive(Debug, Default, Clone, Copy)]
struct LogGate {
    warned: u8,
}

impl LogGate {
    /// True for the first event of its kind since the last reset.
    fn first(&mut self, event: &PollerEvent) -> bool {
        let bit = match event {
            PollerEvent::PositioningMode => return true,
            PollerEvent::Timeout { .. } => 1 << 1,
            PollerEvent::DeviceError { .. } => 1 << 2,
            PollerEvent::Stall { .. } => 1 << 3,
            PollerEvent::Frame(FrameError::BadBcc { .. }) => 1 << 4,
            PollerEvent::Parse(_) => 1 << 5,
            PollerEvent::Unexpected(_) => 1 << 6,
            PollerEvent::Frame(_) => 1 << 7,
        };
        let first = self.warned & bit == 0;
        self.warned |= bit;
        first
    }
}

/// What the node keeps beside the poller (split off so that the poller's outputs can be
/// handled while it runs).
#[derive(Debug)]
struct State {
    /// Open, or closed with the time the next attempt is due, s.
    open: bool,
    reopen_at_s: f64,
    backoff: Backoff,
    gate: LogGate,
    /// Timeouts since the device last answered.
    silent: u64,
    publish_errors: u64,
    open_failures: u64,
    port_failures: u64,
    /// The error of the last failed attempt to open the port.
    open_error: Option<serialport::Error>,
    /// The first write error of the current batch of outputs.
    failure: Option<PortError>,
    /// When the last request was written (the one outstanding), ns.
    sent_ns: Option<u64>,
    /// [`NodeConfig::measurement_age_s`] in ns.
    age_ns: u64,
    sample: NavPose,
}

/// What called the poller: a read (its replies are stamped from their exchange) or a tick
/// (its samples are timeouts, stamped with the tick).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Trigger {
    Read,
    Tick,
}

/// The nav200-reader node: see the [module documentation](self).
#[derive(Debug)]
pub struct Node {
    config: NodeConfig,
    epoch_ns: u64,
    poller: Poller,
    state: State,
    summary: Periodic,
}

impl Node {
    /// A node that opens the port at once; `epoch_ns` is its time zero (the process's start).
    pub fn new(config: NodeConfig, epoch_ns: u64) -> Self {
        Self {
            config,
            epoch_ns,
            poller: Poller::new(config.poller),
            state: State {
                open: false,
                reopen_at_s: f64::NEG_INFINITY,
                backoff: Backoff::new(config.reopen_min_s, config.reopen_max_s),
                gate: LogGate::default(),
                silent: 0,
                publish_errors: 0,
                open_failures: 0,
                port_failures: 0,
                open_error: None,
                failure: None,
                sent_ns: None,
                age_ns: age_ns(config.measurement_age_s),
                sample: NavPose::default(),
            },
            summary: Periodic::new(config.summary_period_s, 0.0),
        }
    }

    fn secs(&self, now_ns: u64) -> f64 {
        now_ns.saturating_sub(self.epoch_ns) as f64 * 1e-9
    }

    /// The settings.
    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    /// The poller (its state and counters).
    pub fn poller(&self) -> &Poller {
        &self.poller
    }

    /// True while the port is open.
    pub fn open(&self) -> bool {
        self.state.open
    }

    /// The state for a summary line.
    pub fn summary(&self) -> Summary {
        Summary {
            open: self.state.open,
            positioning: self.poller.positioning(),
            counters: self.poller.counters(),
            publish_errors: self.state.publish_errors,
            open_failures: self.state.open_failures,
            port_failures: self.state.port_failures,
        }
    }

    /// Closed: how long until the next attempt to open the port is due, s (0: now). Open:
    /// `None`.
    pub fn open_in_s(&self, now_ns: u64) -> Option<f64> {
        if self.state.open {
            None
        } else {
            Some((self.state.reopen_at_s - self.secs(now_ns)).max(0.0))
        }
    }

    /// How long the next read may wait: until the poller's next deadline, within 1 ms and
    /// [`MAX_READ_WAIT_S`].
    pub fn read_wait(&self, now_ns: u64) -> Duration {
        let wait = self.poller.next_deadline_s() - self.secs(now_ns);
        let wait = if wait.is_nan() {
            MAX_READ_WAIT_S
        } else {
            wait.clamp(0.001, MAX_READ_WAIT_S)
        };
        Duration::try_from_secs_f64(wait).unwrap_or(Duration::from_millis(1))
    }

    /// The port was opened at `now_ns` (and whatever it held was dropped): the poller starts
    /// again with positioning mode at the next tick.
    pub fn on_opened(
        &mut self,
        now_ns: u64,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let now_s = self.secs(now_ns);
        self.state.open = true;
        self.state.open_error = None;
        self.state.failure = None;
        self.state.sent_ns = None;
        self.poller.restart(now_s);
        let _ = out(Effect::Log(Event::Opened {
            line: self.config.line,
        }));
    }

    /// The attempt to open the port at `now_ns` failed.
    pub fn on_open_failed(
        &mut self,
        now_ns: u64,
        error: serialport::Error,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let now_s = self.secs(now_ns);
        let s = &mut self.state;
        s.open_failures += 1;
        let repeated = s
            .open_error
            .as_ref()
            .is_some_and(|e| e.kind == error.kind && e.description == error.description);
        s.open_error = Some(error.clone());
        s.reopen_at_s = now_s + s.backoff.next_delay_s();
        let _ = out(Effect::Log(Event::OpenFailed {
            error,
            repeated,
            max_delay_s: self.config.reopen_max_s,
        }));
    }

    /// The open port failed at `now_ns`. Ignored when the port is closed.
    pub fn on_port_failed(
        &mut self,
        now_ns: u64,
        error: PortError,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        if self.state.open {
            self.fail(now_ns, error, out);
        }
    }

    /// Bytes read at `now_ns` (any chunking). Ignored when the port is closed.
    pub fn on_bytes(
        &mut self,
        now_ns: u64,
        bytes: &[u8],
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        if !self.state.open {
            return;
        }
        let Self { poller, state, .. } = self;
        let order = poller.config().byte_order;
        poller.on_bytes(bytes, &mut |o| {
            state.handle(o, now_ns, Trigger::Read, order, out)
        });
        if let Some(e) = self.state.failure.take() {
            self.fail(now_ns, e, out);
        }
    }

    /// Time-driven work at `now_ns`: the poller's timeouts and requests (port open), the
    /// summary.
    pub fn on_tick(
        &mut self,
        now_ns: u64,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let now_s = self.secs(now_ns);
        if self.state.open {
            let Self { poller, state, .. } = self;
            let order = poller.config().byte_order;
            poller.poll(now_s, &mut |o| {
                state.handle(o, now_ns, Trigger::Tick, order, out)
            });
            if let Some(e) = self.state.failure.take() {
                self.fail(now_ns, e, out);
            }
        }
        if self.summary.due(now_s) {
            let _ = out(Effect::Log(Event::Summary(self.summary())));
            self.state.gate = LogGate::default();
        }
    }

    /// The process stops: the port is closed, the stop line logged.
    pub fn on_shutdown(&mut self, out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>) {
        if self.state.open {
            let _ = out(Effect::Close);
            self.state.open = false;
        }
        self.state.reopen_at_s = f64::INFINITY;
        let _ = out(Effect::Log(Event::Stopped(self.summary())));
    }

    fn fail(
        &mut self,
        now_ns: u64,
        error: PortError,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let now_s = self.secs(now_ns);
        let s = &mut self.state;
        s.port_failures += 1;
        s.open = false;
        let retry_in_s = s.backoff.next_delay_s();
        s.reopen_at_s = now_s + retry_in_s;
        let _ = out(Effect::Close);
        let _ = out(Effect::Log(Event::Failed { error, retry_in_s }));
    }
}

impl State {
    /// Writes, publishes or logs one output of the poller, at `now_ns`.
    fn handle(
        &mut self,
        output: Output,
        now_ns: u64,
        trigger: Trigger,
        order: agv_nav200::ByteOrder,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        match output {
            Output::Send(request) => {
                if self.failure.is_some() {
                    return;
                }
                let frame = request.to_frame(order);
                self.sent_ns = Some(now_ns);
                if let Err(SinkError::Write(source)) = out(Effect::Send(frame.as_bytes())) {
                    self.failure = Some(PortError::Write {
                        request: request.code(),
                        source,
                    });
                }
            }
            Output::Publish(sample) => {
                if sample.valid == 1 {
                    self.answering(out);
                }
                self.sample = sample;
                self.sample.header.origin_ns = match (trigger, self.sent_ns) {
                    (Trigger::Read, Some(sent_ns)) => measured_ns(sent_ns, now_ns, self.age_ns),
                    _ => now_ns,
                };
                if let Err(SinkError::Publish(error)) = out(Effect::Publish(&self.sample)) {
                    self.publish_errors += 1;
                    let count = self.publish_errors;
                    let _ = out(Effect::Log(Event::NotPublished { error, count }));
                }
            }
            Output::Event(event) => {
                match event {
                    PollerEvent::Timeout { .. } => self.silent += 1,
                    PollerEvent::PositioningMode => {
                        // The device answers end to end: start the back-off afresh.
                        self.backoff.reset();
                        self.answering(out);
                    }
                    PollerEvent::DeviceError { .. } | PollerEvent::Stall { .. } => {
                        self.answering(out)
                    }
                    _ => {}
                }
                let first = self.gate.first(&event);
                let _ = out(Effect::Log(Event::Device { event, first }));
            }
        }
    }

    /// The device answered: say so once if it had been silent.
    fn answering(&mut self, out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>) {
        if self.silent > 0 {
            let _ = out(Effect::Log(Event::Answering {
                timeouts: self.silent,
            }));
            self.silent = 0;
        }
    }
}

/// `age_s` in ns (negative, NaN: 0; the configuration allows 0..=1 s).
fn age_ns(age_s: f64) -> u64 {
    if age_s > 0.0 {
        (age_s.min(1.0) * 1e9).round() as u64
    } else {
        0
    }
}

/// The estimated measurement time of the pose of an exchange whose request was written at
/// `sent_ns` and whose reply was read at `read_ns`: the middle of the exchange, `age_ns`
/// earlier.
pub fn measured_ns(sent_ns: u64, read_ns: u64, age_ns: u64) -> u64 {
    let middle = sent_ns.min(read_ns) + read_ns.saturating_sub(sent_ns) / 2;
    middle.saturating_sub(age_ns)
}
