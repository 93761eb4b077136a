//! The laser-driver process's policy as pure logic: [`Node`] takes the time and what happened
//! on the TCP link (a connection made or refused, bytes read, the link failing, a timer tick)
//! and says what to do ([`Effect`]): bytes to write, a [`LaserScan`] to publish, the
//! connection to close, a line to log. The binary (`src/main.rs`) owns the socket and the
//! publisher and carries the effects out; it decides nothing.
//!
//! Every time is CLOCK_MONOTONIC in ns, the clock of the samples' headers
//! (`agv_ipc::clock::monotonic_ns` in the process, any number in a test).
//!
//! - **Connecting**: at start, and [`Node::connect_in_s`] after a failure. The delay is the
//!   back-off of `[devices.laser]`: `reconnect_min_s`, doubled after every failure up to
//!   `reconnect_max_s`, back to the minimum once a connection delivered a scan (the link
//!   works end to end).
//! - **A connection** ([`Node::on_connected`]) runs the start-up [`Session`] from its first
//!   request (`SetAccessMode`); the deframer drops what an earlier connection left.
//! - **Bytes** ([`Node::on_bytes`]) are deframed in any chunking (a telegram split across
//!   reads is kept until it is whole). A bad frame (garbage, a checksum mismatch) and a
//!   telegram that does not parse are counted, logged and skipped: the stream
//!   resynchronises. Each `LMDscandata` is converted ([`to_laser_scan`]) and published with
//!   `origin_ns` the time of the read that completed it; one that does not convert is counted
//!   and not published. A scan that cannot be published is counted (the first logged at
//!   warn, the others at debug) and the connection kept: the bus, not the scanner, failed.
//! - **Ticks** ([`Node::on_tick`]): the session's `STlms` polls and its timeouts, and the
//!   summary line every `summary_period_s`.
//! - **Failures** ([`Failure`]) end the connection ([`Effect::Close`]) and schedule the next
//!   attempt after the back-off, logged with the reason and the delay. A device fault
//!   ([`Failure::Device`]: a refusal, an `sFA` error reply, no reply or no scan in time) and
//!   a transport fault ([`Failure::Link`]: resolve, connect, read, write, the scanner closing
//!   the connection) are counted apart; both reconnect.
//! - **Stop** ([`Node::on_shutdown`]): `sEN LMDscandata 0` on an open connection (best
//!   effort, so that the scanner is quiet for the next client), then the stop line.
//!
//! The node reads no clock and does no I/O; on a connection that streams it allocates only
//! what the codec's parser does for a telegram.

use core::fmt;
use std::io;
use std::net::SocketAddr;

use agv_cola::{
    DEFAULT_MAX_TELEGRAM, Deframer, DeframerStats, Dialect, EmitError, FrameError, ParseError,
    Telegram,
};
use agv_ipc::IpcError;
use agv_ipc_types::LaserScan;
use agv_runtime::{Backoff, Periodic};
use tracing::{debug, info, warn};

use crate::{Action, ConvertError, Session, SessionConfig, SessionError, Step, to_laser_scan};

/// Settings of the node, from `[devices.laser]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// The dialect spoken on the port.
    pub dialect: Dialect,
    /// What the start-up asks of the device, and its timeouts.
    pub session: SessionConfig,
    /// First reconnection delay, s.
    pub reconnect_min_s: f64,
    /// Longest reconnection delay, s.
    pub reconnect_max_s: f64,
    /// Period of the summary line, s.
    pub summary_period_s: f64,
}

/// Period of the summary line, s (not configurable).
pub const SUMMARY_PERIOD_S: f64 = 30.0;

impl NodeConfig {
    /// The settings of `[devices.laser]`; the session's timeouts are
    /// [`SessionConfig::default`]'s, the summary every [`SUMMARY_PERIOD_S`].
    pub fn from_config(c: &agv_config::Laser) -> Self {
        Self {
            dialect: crate::dialect(c.dialect),
            session: SessionConfig {
                frequency_hz: c.frequency_hz,
                resolution_deg: c.resolution_deg,
                ..SessionConfig::default()
            },
            reconnect_min_s: c.reconnect_min_s,
            reconnect_max_s: c.reconnect_max_s,
            summary_period_s: SUMMARY_PERIOD_S,
        }
    }
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self::from_config(&agv_config::Laser::default())
    }
}

/// A transport fault: the TCP link to the scanner, not the scanner.
#[derive(Debug)]
pub enum LinkError {
    /// The configured address did not resolve.
    Resolve(io::Error),
    /// The configured address resolved to no address.
    NoAddress,
    /// The connection could not be made (refused, unreachable, timed out).
    Connect(io::Error),
    /// The socket's options (read and write timeouts) could not be set.
    Setup(io::Error),
    /// The scanner closed the connection.
    Closed,
    /// A read failed.
    Read(io::Error),
    /// Writing a request failed.
    Write {
        /// The request's command name (`SetAccessMode`, `LMDscandata`, ...).
        request: String,
        /// The socket's error.
        source: io::Error,
    },
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::Resolve(e) => write!(f, "cannot resolve the address: {e}"),
            LinkError::NoAddress => f.write_str("the address resolves to no address"),
            LinkError::Connect(e) => write!(f, "cannot connect: {e}"),
            LinkError::Setup(e) => write!(f, "cannot set the socket's timeouts: {e}"),
            LinkError::Closed => f.write_str("the scanner closed the connection"),
            LinkError::Read(e) => write!(f, "read failed: {e}"),
            LinkError::Write { request, source } => {
                write!(f, "write of the {request} request failed: {source}")
            }
        }
    }
}

impl std::error::Error for LinkError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LinkError::Resolve(e)
            | LinkError::Connect(e)
            | LinkError::Setup(e)
            | LinkError::Read(e)
            | LinkError::Write { source: e, .. } => Some(e),
            LinkError::NoAddress | LinkError::Closed => None,
        }
    }
}

/// What one read of the socket means: the bytes read (0: none came within the read timeout,
/// or the read was interrupted), or the link's failure (the scanner closed the connection,
/// any other error).
pub fn read_outcome(read: io::Result<usize>) -> Result<usize, LinkError> {
    match read {
        Ok(0) => Err(LinkError::Closed),
        Ok(n) => Ok(n),
        Err(e) => match e.kind() {
            io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => {
                Ok(0)
            }
            _ => Err(LinkError::Read(e)),
        },
    }
}

/// Why a connection ended (or could not be made); the node reconnects after any of these.
#[derive(Debug)]
pub enum Failure {
    /// A device fault: the scanner refused a step, answered `sFA`, or went silent.
    Device(SessionError),
    /// A transport fault: the link to the scanner.
    Link(LinkError),
    /// A request could not be encoded (the node builds none that cannot: a bug).
    Encode {
        /// The request's command name.
        request: String,
        /// The codec's error.
        source: EmitError,
    },
}

impl Failure {
    /// `device`, `link` or `encode`, for the log's `kind` field.
    pub fn kind(&self) -> &'static str {
        match self {
            Failure::Device(_) => "device",
            Failure::Link(_) => "link",
            Failure::Encode { .. } => "encode",
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Device(e) => write!(f, "{e}"),
            Failure::Link(e) => write!(f, "{e}"),
            Failure::Encode { request, source } => {
                write!(f, "cannot encode the {request} request: {source}")
            }
        }
    }
}

impl std::error::Error for Failure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Failure::Device(e) => Some(e),
            Failure::Link(e) => Some(e),
            Failure::Encode { source, .. } => Some(source),
        }
    }
}

/// An [`Effect`] the loop could not carry out, handed back to the node.
#[derive(Debug)]
pub enum SinkError {
    /// The bytes of an [`Effect::Send`] could not be written.
    Write(io::Error),
    /// The scan of an [`Effect::Publish`] could not be published.
    Publish(IpcError),
}

/// What the node wants done, in the order given.
#[derive(Debug)]
pub enum Effect<'a> {
    /// Write these bytes (one framed request) to the scanner.
    Send(&'a [u8]),
    /// Publish this scan (`origin_ns` set: the time of the read that completed it).
    Publish(&'a LaserScan),
    /// Close the connection ([`Node::connect_in_s`] says when to connect again).
    Close,
    /// Log this ([`Event::log`]).
    Log(Event),
}

/// Counters of one node (kept across connections), for the summary and stop lines.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Connections made.
    pub connections: u64,
    /// Scans published.
    pub scans: u64,
    /// Frames dropped by the deframer (garbage, a checksum mismatch, too long).
    pub frame_errors: u64,
    /// Telegrams that did not parse.
    pub parse_errors: u64,
    /// Scans that did not convert to a LaserScan.
    pub convert_errors: u64,
    /// Scans the bus did not take.
    pub publish_errors: u64,
    /// Connections ended by a device fault.
    pub device_faults: u64,
    /// Connections ended (or not made) by a transport fault, or by a request that could not
    /// be encoded.
    pub link_faults: u64,
}

/// The node's state for a summary or stop line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Connected to the scanner now.
    pub connected: bool,
    /// The node's counters.
    pub stats: Stats,
    /// The deframer's counters, over every connection.
    pub deframer: DeframerStats,
}

/// Something worth a log line, with its level ([`Event::log`]).
#[derive(Debug)]
pub enum Event {
    /// The process started with these settings (info).
    Started(NodeConfig),
    /// A connection was made (info).
    Connected {
        /// The scanner's socket address.
        peer: SocketAddr,
    },
    /// The first scan of a connection arrived: the link works end to end (info).
    Streaming,
    /// A frame was dropped; the deframer resynchronised (warn).
    BadFrame(FrameError),
    /// A telegram did not parse and was skipped (warn).
    BadTelegram(ParseError),
    /// A scan did not convert and was not published (warn).
    NotConverted(ConvertError),
    /// A scan could not be published (warn for the first, then debug).
    NotPublished {
        /// The bus's error.
        error: IpcError,
        /// Scans not published so far, this one included.
        count: u64,
    },
    /// The connection failed or could not be made; the next attempt is due in `retry_in_s`
    /// (warn).
    Failed {
        /// Why.
        failure: Failure,
        /// The back-off delay, s.
        retry_in_s: f64,
    },
    /// The periodic summary (info).
    Summary(Summary),
    /// The stop line (info).
    Stopped(Summary),
}

impl Event {
    /// Writes the line; `address` is the configured scanner address every line names.
    pub fn log(&self, address: &str) {
        match self {
            Event::Started(c) => info!(
                address = %address,
                dialect = %c.dialect,
                frequency_hz = c.session.frequency_hz,
                resolution_deg = c.session.resolution_deg,
                "laser-driver started"
            ),
            Event::Connected { peer } => {
                info!(address = %address, %peer, "connected to the scanner")
            }
            Event::Streaming => info!(address = %address, "scans streaming"),
            Event::BadFrame(e) => {
                warn!(address = %address, error = %e, "bad telegram frame, resynchronising");
            }
            Event::BadTelegram(e) => {
                warn!(address = %address, error = %e, "telegram does not parse, skipped")
            }
            Event::NotConverted(e) => warn!(address = %address, error = %e, "scan not published"),
            Event::NotPublished { error, count: 1 } => warn!(
                address = %address,
                %error,
                "cannot publish LaserScan: scan dropped (further ones at debug level; totals in \
                 the summary)"
            ),
            Event::NotPublished { error, count } => {
                debug!(address = %address, %error, count, "cannot publish LaserScan: scan dropped");
            }
            Event::Failed {
                failure,
                retry_in_s,
            } => warn!(
                address = %address,
                kind = failure.kind(),
                reason = %failure,
                retry_in_s,
                "scanner connection failed; closed, connecting again after the back-off"
            ),
            Event::Summary(s) => log_summary(address, s, "laser-driver summary"),
            Event::Stopped(s) => log_summary(address, s, "laser-driver stopped"),
        }
    }
}

fn log_summary(address: &str, s: &Summary, what: &str) {
    let (n, d) = (&s.stats, &s.deframer);
    info!(
        address = %address,
        connected = s.connected,
        connections = n.connections,
        scans = n.scans,
        frame_errors = n.frame_errors,
        parse_errors = n.parse_errors,
        convert_errors = n.convert_errors,
        publish_errors = n.publish_errors,
        device_faults = n.device_faults,
        link_faults = n.link_faults,
        deframer.telegrams = d.telegrams,
        deframer.bytes_skipped = d.bytes_skipped,
        deframer.checksum_failures = d.checksum_failures,
        deframer.oversize = d.oversize,
        "{what}"
    );
}

/// The connection as the node sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Link {
    /// Not connected; the next attempt is due at this time, s.
    Down { retry_at_s: f64 },
    /// Connected; `streaming` once a scan arrived on it.
    Up { streaming: bool },
}

/// The laser-driver node: see the [module documentation](self).
#[derive(Debug)]
pub struct Node {
    config: NodeConfig,
    epoch_ns: u64,
    session: Session,
    deframer: Deframer,
    backoff: Backoff,
    link: Link,
    stats: Stats,
    summary: Periodic,
    /// The frame being sent (reused).
    frame: Vec<u8>,
    /// The scan being published (reused).
    scan: Box<LaserScan>,
}

impl Node {
    /// A node that connects at once; `epoch_ns` is its time zero (the process's start).
    pub fn new(config: NodeConfig, epoch_ns: u64) -> Self {
        Self {
            config,
            epoch_ns,
            session: Session::new(config.session),
            deframer: Deframer::new(config.dialect, DEFAULT_MAX_TELEGRAM),
            backoff: Backoff::new(config.reconnect_min_s, config.reconnect_max_s),
            link: Link::Down {
                retry_at_s: f64::NEG_INFINITY,
            },
            stats: Stats::default(),
            summary: Periodic::new(config.summary_period_s, 0.0),
            frame: Vec::with_capacity(256),
            scan: Box::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    fn secs(&self, now_ns: u64) -> f64 {
        now_ns.saturating_sub(self.epoch_ns) as f64 * 1e-9
    }

    /// True while connected.
    pub fn connected(&self) -> bool {
        matches!(self.link, Link::Up { .. })
    }

    /// True once a scan arrived on the current connection.
    pub fn streaming(&self) -> bool {
        self.link == Link::Up { streaming: true }
    }

    /// Where the current connection's start-up is.
    pub fn step(&self) -> Step {
        self.session.step()
    }

    /// The counters so far.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The state for a summary line.
    pub fn summary(&self) -> Summary {
        Summary {
            connected: self.connected(),
            stats: self.stats,
            deframer: self.deframer.stats(),
        }
    }

    /// Not connected: how long until the next connection attempt is due, s (0: now).
    /// Connected: `None`.
    pub fn connect_in_s(&self, now_ns: u64) -> Option<f64> {
        match self.link {
            Link::Down { retry_at_s } => Some((retry_at_s - self.secs(now_ns)).max(0.0)),
            Link::Up { .. } => None,
        }
    }

    /// A connection to `peer` was made at `now_ns`: the start-up begins.
    pub fn on_connected(
        &mut self,
        now_ns: u64,
        peer: SocketAddr,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let now_s = self.secs(now_ns);
        self.stats.connections += 1;
        self.link = Link::Up { streaming: false };
        self.deframer.clear();
        self.session = Session::new(self.config.session);
        let _ = out(Effect::Log(Event::Connected { peer }));
        let first = self.session.start(now_s);
        if let Err(f) = self.send(&first, out) {
            self.fail(now_s, f, out);
        }
    }

    /// The connection attempt at `now_ns` failed.
    pub fn on_connect_failed(
        &mut self,
        now_ns: u64,
        error: LinkError,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        self.fail(self.secs(now_ns), Failure::Link(error), out);
    }

    /// The open connection failed at `now_ns` (read error, closed by the scanner). Ignored
    /// when not connected.
    pub fn on_link_failed(
        &mut self,
        now_ns: u64,
        error: LinkError,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        if self.connected() {
            self.fail(self.secs(now_ns), Failure::Link(error), out);
        }
    }

    /// Bytes read at `now_ns` (any chunking). Ignored when not connected.
    pub fn on_bytes(
        &mut self,
        now_ns: u64,
        bytes: &[u8],
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        if !self.connected() {
            return;
        }
        let now_s = self.secs(now_ns);
        self.deframer.push(bytes);
        while let Some(item) = self.deframer.next_telegram() {
            let parsed = item.map(|payload| Telegram::parse(self.config.dialect, payload));
            let telegram = match parsed {
                Ok(Ok(t)) => t,
                Ok(Err(e)) => {
                    self.stats.parse_errors += 1;
                    let _ = out(Effect::Log(Event::BadTelegram(e)));
                    continue;
                }
                Err(e) => {
                    self.stats.frame_errors += 1;
                    let _ = out(Effect::Log(Event::BadFrame(e)));
                    continue;
                }
            };
            let done = match self.session.on_telegram(now_s, &telegram) {
                Ok(Action::Send(t)) => self.send(&t, out),
                Ok(Action::Scan) => {
                    self.publish(now_ns, &telegram, out);
                    Ok(())
                }
                Ok(Action::Wait) => Ok(()),
                Err(e) => Err(Failure::Device(e)),
            };
            if let Err(f) = done {
                // The rest of the bytes belong to a connection that is being closed.
                self.fail(now_s, f, out);
                return;
            }
        }
    }

    /// Time-driven work at `now_ns`: the session's polls and timeouts, the summary.
    pub fn on_tick(
        &mut self,
        now_ns: u64,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let now_s = self.secs(now_ns);
        if self.connected() {
            let done = match self.session.poll(now_s) {
                Ok(Action::Send(t)) => self.send(&t, out),
                Ok(_) => Ok(()),
                Err(e) => Err(Failure::Device(e)),
            };
            if let Err(f) = done {
                self.fail(now_s, f, out);
            }
        }
        if self.summary.due(now_s) {
            let _ = out(Effect::Log(Event::Summary(self.summary())));
        }
    }

    /// The process stops: the stream is unsubscribed on an open connection (a failed write
    /// is not reported), the connection closed, the stop line logged.
    pub fn on_shutdown(&mut self, out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>) {
        if self.connected() {
            let _ = self.send(&Telegram::SubscribeScanData { enable: false }, out);
            let _ = out(Effect::Close);
        }
        self.link = Link::Down {
            retry_at_s: f64::INFINITY,
        };
        let _ = out(Effect::Log(Event::Stopped(self.summary())));
    }

    fn send(
        &mut self,
        t: &Telegram,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) -> Result<(), Failure> {
        self.frame.clear();
        t.emit_frame(self.config.dialect, &mut self.frame)
            .map_err(|source| Failure::Encode {
                request: t.name().to_string(),
                source,
            })?;
        match out(Effect::Send(&self.frame)) {
            Ok(()) | Err(SinkError::Publish(_)) => Ok(()),
            Err(SinkError::Write(source)) => Err(Failure::Link(LinkError::Write {
                request: t.name().to_string(),
                source,
            })),
        }
    }

    fn publish(
        &mut self,
        now_ns: u64,
        telegram: &Telegram,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        let Some(data) = telegram.scan_data() else {
            return;
        };
        if self.link == (Link::Up { streaming: false }) {
            self.link = Link::Up { streaming: true };
            self.backoff.reset();
            let _ = out(Effect::Log(Event::Streaming));
        }
        if let Err(e) = to_laser_scan(data, &mut self.scan) {
            self.stats.convert_errors += 1;
            let _ = out(Effect::Log(Event::NotConverted(e)));
            return;
        }
        self.scan.header.origin_ns = now_ns;
        match out(Effect::Publish(&self.scan)) {
            Ok(()) | Err(SinkError::Write(_)) => self.stats.scans += 1,
            Err(SinkError::Publish(error)) => {
                self.stats.publish_errors += 1;
                let count = self.stats.publish_errors;
                let _ = out(Effect::Log(Event::NotPublished { error, count }));
            }
        }
    }

    fn fail(
        &mut self,
        now_s: f64,
        failure: Failure,
        out: &mut impl FnMut(Effect<'_>) -> Result<(), SinkError>,
    ) {
        match failure {
            Failure::Device(_) => self.stats.device_faults += 1,
            Failure::Link(_) | Failure::Encode { .. } => self.stats.link_faults += 1,
        }
        let retry_in_s = self.backoff.next_delay_s();
        if self.connected() {
            let _ = out(Effect::Close);
        }
        self.link = Link::Down {
            retry_at_s: now_s + retry_in_s,
        };
        let _ = out(Effect::Log(Event::Failed {
            failure,
            retry_in_s,
        }));
    }
}
