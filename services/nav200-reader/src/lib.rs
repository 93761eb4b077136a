//! nav200-reader: the SICK NAV200 on its serial port, as pure logic.
//!
//! [`Poller`] is the host side of the NAV200's request/reply protocol. It is fed the time
//! and the bytes read from the port, and says what to write and what to publish
//! ([`Output`]): it puts the device in positioning mode (`PA`), then asks for the position
//! (`PP`) every poll period, one request outstanding at a time, and turns each answer into
//! a [`NavPose`] sample in SI units and REP-103 (metres, radians in (-pi, pi]). [`Node`]
//! (module [`node`]) holds the process's policy around it: opening and re-opening the port
//! with back-off, what a transport fault does, the stamps of what is published, the counters,
//! the summary and the log lines, fed the time and what happened on the port. The binary
//! (`src/main.rs`) is the thin loop around it: the serial port and the publisher.
//!
//! What the poller does with each answer:
//!
//! | the device answers | published | counted in [`Counters`] |
//! |---|---|---|
//! | `PP` with a position | `valid = 1`, x, y, theta, quality, reflectors | `positions` |
//! | `PP` with quality 0xFE / 0xFF (stall) | `valid = 0`, quality, reflectors | `stalls` |
//! | error reply (function `E`) | `valid = 0`, `error_class` = F1 | `device_errors` |
//! | nothing within the reply timeout | to `PP`: `valid = 0`, `error_class` 0; to `PA`: nothing | `timeouts`; the partial frame is discarded |
//! | a frame with a bad BCC, or garbage | nothing (the request then times out) | `bcc_errors`, `header_errors`, `discarded_bytes` |
//! | a frame that answers no outstanding request | nothing | `unexpected` |
//!
//! Positioning mode is (re-)entered when the port is (re)opened ([`Poller::restart`]),
//! after [`PollerConfig::reenter_after_timeouts`] position requests in a row got no answer
//! (the device may have been power-cycled into standby), and after an error reply that is
//! not about the measurement (any class but 4 "spurious measurement" and 5 "spurious angular
//! measurement": e.g. "wrong command" because the device is in standby). None of these is
//! fatal: the poller never stops polling.
//!
//! The protocol has no sequence numbers: a reply that arrives after its request timed out
//! is taken as the answer to the next request of the same kind (sent at the timeout), so
//! that pose can be up to one reply timeout older than its `origin_ns` says; the real answer
//! to that request then finds nothing outstanding and is counted as `unexpected`. With the
//! default timings (a 0.3 s timeout for a device that answers in about 135 ms) this only
//! happens when the device was very late.
//!
//! The poller reads no clock, does not allocate and cannot panic on any input; time is
//! `now_s`, seconds on any monotonic clock.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod node;

pub use node::{Effect, Event as NodeEvent, Node, NodeConfig, PortError, SinkError, Summary};

use core::fmt;

use agv_ipc_types::NavPose;
use agv_nav200::{
    ByteOrder, Code, Deframer, DeviceError, ErrorClass, FrameBuf, FrameError, ParseError, Position,
    Reply, Request,
};

/// Settings of the poller, from `[devices.nav200]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PollerConfig {
    /// Byte order of the frames' multi-byte fields.
    pub byte_order: ByteOrder,
    /// Period of the position requests, s.
    pub poll_period_s: f64,
    /// A request unanswered for this long has timed out, s.
    pub reply_timeout_s: f64,
    /// After this many position requests in a row without an answer, enter positioning
    /// mode again before the next one.
    pub reenter_after_timeouts: u32,
}

impl Default for PollerConfig {
    fn default() -> Self {
        Self::from_config(&agv_config::Nav200::default())
    }
}

impl PollerConfig {
    /// The settings of `[devices.nav200]`; `reenter_after_timeouts` is 3 (not configurable).
    pub fn from_config(c: &agv_config::Nav200) -> Self {
        Self {
            byte_order: byte_order(c.byte_order),
            poll_period_s: c.poll_period_s,
            reply_timeout_s: c.reply_timeout_s,
            reenter_after_timeouts: 3,
        }
    }
}

/// The codec's byte order for the configuration's.
pub fn byte_order(b: agv_config::ByteOrder) -> ByteOrder {
    match b {
        agv_config::ByteOrder::Little => ByteOrder::Little,
        agv_config::ByteOrder::Big => ByteOrder::Big,
    }
}

/// The serial line settings of `[devices.nav200]`, as the `serialport` crate takes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PortSettings {
    /// Baud rate.
    pub baud: u32,
    /// Data bits.
    pub data_bits: serialport::DataBits,
    /// Parity.
    pub parity: serialport::Parity,
    /// Stop bits.
    pub stop_bits: serialport::StopBits,
}

/// A `[devices.nav200]` serial setting the port cannot take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SettingsError {
    /// The configuration key.
    pub key: &'static str,
    /// The value found.
    pub value: u8,
}

impl fmt::Display for SettingsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let allowed = if self.key.ends_with("data_bits") {
            "7 or 8"
        } else {
            "1 or 2"
        };
        write!(
            f,
            "{}: the serial port cannot use {} (want {allowed})",
            self.key, self.value
        )
    }
}

impl std::error::Error for SettingsError {}

impl PortSettings {
    /// The settings of `c` (19200 8E1 by default).
    pub fn from_config(c: &agv_config::Nav200) -> Result<Self, SettingsError> {
        let data_bits = match c.data_bits {
            7 => serialport::DataBits::Seven,
            8 => serialport::DataBits::Eight,
            value => {
                return Err(SettingsError {
                    key: "devices.nav200.data_bits",
                    value,
                });
            }
        };
        let stop_bits = match c.stop_bits {
            1 => serialport::StopBits::One,
            2 => serialport::StopBits::Two,
            value => {
                return Err(SettingsError {
                    key: "devices.nav200.stop_bits",
                    value,
                });
            }
        };
        let parity = match c.parity {
            agv_config::Parity::None => serialport::Parity::None,
            agv_config::Parity::Even => serialport::Parity::Even,
            agv_config::Parity::Odd => serialport::Parity::Odd,
        };
        Ok(Self {
            baud: c.baud,
            data_bits,
            parity,
            stop_bits,
        })
    }

    /// A port builder for `path` with these settings, no flow control, exclusive access.
    pub fn builder(&self, path: &str) -> serialport::SerialPortBuilder {
        serialport::new(path, self.baud)
            .data_bits(self.data_bits)
            .parity(self.parity)
            .stop_bits(self.stop_bits)
            .flow_control(serialport::FlowControl::None)
    }
}

impl fmt::Display for PortSettings {
    /// `19200 8E1`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let bits = match self.data_bits {
            serialport::DataBits::Five => 5,
            serialport::DataBits::Six => 6,
            serialport::DataBits::Seven => 7,
            serialport::DataBits::Eight => 8,
        };
        let parity = match self.parity {
            serialport::Parity::None => 'N',
            serialport::Parity::Odd => 'O',
            serialport::Parity::Even => 'E',
        };
        let stop = match self.stop_bits {
            serialport::StopBits::One => 1,
            serialport::StopBits::Two => 2,
        };
        write!(f, "{} {bits}{parity}{stop}", self.baud)
    }
}

/// Running totals of one reader (kept across re-opened ports), for the periodic summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Requests written to the port.
    pub requests: u64,
    /// Times the device acknowledged positioning mode (`PA`).
    pub mode_entries: u64,
    /// Valid positions published.
    pub positions: u64,
    /// Position replies with a stall quality (0xFE, 0xFF).
    pub stalls: u64,
    /// Error replies from the device.
    pub device_errors: u64,
    /// Requests that got no answer within the reply timeout.
    pub timeouts: u64,
    /// Frames whose BCC did not match.
    pub bcc_errors: u64,
    /// False frame starts rejected on their header (length, mode/function bytes).
    pub header_errors: u64,
    /// Well-formed frames that are no known reply (unknown code, wrong length).
    pub parse_errors: u64,
    /// Replies that answer no outstanding request (late, or unsolicited).
    pub unexpected: u64,
    /// Bytes that ended up in no good frame (garbage, rejected candidates, partial frames
    /// dropped at a timeout).
    pub discarded_bytes: u64,
}

impl fmt::Display for Counters {
    /// `requests=12 mode_entries=1 positions=10 ...`, for the log.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "requests={} mode_entries={} positions={} stalls={} device_errors={} timeouts={} \
             bcc_errors={} header_errors={} parse_errors={} unexpected={} discarded_bytes={}",
            self.requests,
            self.mode_entries,
            self.positions,
            self.stalls,
            self.device_errors,
            self.timeouts,
            self.bcc_errors,
            self.header_errors,
            self.parse_errors,
            self.unexpected,
            self.discarded_bytes
        )
    }
}

/// Something the poller noticed, for the log (already counted).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The device acknowledged positioning mode.
    PositioningMode,
    /// No answer to the request with this code in time; `discarded` bytes of a partial
    /// frame were dropped.
    Timeout {
        /// Mode/function of the request.
        request: Code,
        /// Bytes of a partial frame dropped.
        discarded: usize,
    },
    /// The device answered the request with this code with an error reply.
    DeviceError {
        /// Mode/function of the request.
        request: Code,
        /// The error reply.
        error: DeviceError,
    },
    /// A position reply with a stall quality.
    Stall {
        /// The quality byte.
        quality: u8,
    },
    /// A frame candidate was rejected (BCC, header); the deframer resynchronised.
    Frame(FrameError),
    /// A well-formed frame is no known reply.
    Parse(ParseError),
    /// A reply with this code answers no outstanding request.
    Unexpected(Code),
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Event::PositioningMode => f.write_str("NAV200 in positioning mode"),
            Event::Timeout { request, discarded } => write!(
                f,
                "NAV200: no reply to '{request}' in time ({discarded} byte(s) of a partial frame dropped)"
            ),
            Event::DeviceError { request, error } => write!(f, "{error} (to '{request}')"),
            Event::Stall { quality } => {
                write!(
                    f,
                    "NAV200 position reply without a fix (quality 0x{quality:02X})"
                )
            }
            Event::Frame(e) => write!(f, "{e}"),
            Event::Parse(e) => write!(f, "{e}"),
            Event::Unexpected(code) => {
                write!(f, "NAV200 reply '{code}' answers no outstanding request")
            }
        }
    }
}

/// What the poller wants done.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// Write this request to the port (its frame: [`Request::to_frame`] in the configured
    /// byte order, [`Poller::frame`]).
    Send(Request),
    /// Publish this sample (the publisher stamps the header; `origin_ns` is the caller's).
    Publish(NavPose),
    /// Something to log.
    Event(Event),
}

/// The request waiting for its answer.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outstanding {
    request: Request,
    /// When it was written.
    sent_s: f64,
    /// The slot of the polling schedule it was sent for (at or before `sent_s`).
    slot_s: f64,
}

/// The host side of the NAV200 protocol: see the [crate] documentation.
#[derive(Debug, Clone)]
pub struct Poller {
    config: PollerConfig,
    deframer: Deframer,
    positioning: bool,
    outstanding: Option<Outstanding>,
    next_s: f64,
    timeouts_in_a_row: u32,
    counters: Counters,
}

impl Poller {
    /// A poller that will start with `PA` at its first [`Poller::poll`].
    pub fn new(config: PollerConfig) -> Self {
        Self {
            config,
            deframer: Deframer::new(),
            positioning: false,
            outstanding: None,
            next_s: f64::NEG_INFINITY,
            timeouts_in_a_row: 0,
            counters: Counters::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &PollerConfig {
        &self.config
    }

    /// The frame of `request` in the configured byte order, ready to write.
    pub fn frame(&self, request: &Request) -> FrameBuf {
        request.to_frame(self.config.byte_order)
    }

    /// A new connection to the device at `now_s` (the port was re-opened): nothing is
    /// outstanding, buffered bytes are dropped, and positioning mode is entered again.
    pub fn restart(&mut self, now_s: f64) {
        self.deframer.discard_partial();
        self.positioning = false;
        self.outstanding = None;
        self.timeouts_in_a_row = 0;
        self.next_s = now_s;
    }

    /// True once the device acknowledged positioning mode (and not since re-entering).
    pub fn positioning(&self) -> bool {
        self.positioning
    }

    /// Position requests in a row that got no answer.
    pub fn timeouts_in_a_row(&self) -> u32 {
        self.timeouts_in_a_row
    }

    /// The totals so far.
    pub fn counters(&self) -> Counters {
        let d = self.deframer.stats();
        Counters {
            bcc_errors: d.bcc_errors,
            header_errors: d.header_errors,
            discarded_bytes: d.discarded_bytes,
            ..self.counters
        }
    }

    /// When [`Poller::poll`] next has something to do, s: the reply deadline of the
    /// outstanding request, or the time of the next request.
    pub fn next_deadline_s(&self) -> f64 {
        match self.outstanding {
            Some(o) => o.sent_s + self.config.reply_timeout_s,
            None => self.next_s,
        }
    }

    /// Time-driven work at `now_s`: the reply timeout, then the next request when it is
    /// due and nothing is outstanding.
    pub fn poll(&mut self, now_s: f64, out: &mut impl FnMut(Output)) {
        if let Some(o) = self.outstanding
            && now_s - o.sent_s >= self.config.reply_timeout_s
        {
            self.outstanding = None;
            self.counters.timeouts += 1;
            let discarded = self.deframer.buffered();
            self.deframer.discard_partial();
            out(Output::Event(Event::Timeout {
                request: o.request.code(),
                discarded,
            }));
            if o.request == Request::Position {
                out(Output::Publish(invalid(0)));
                self.timeouts_in_a_row = self.timeouts_in_a_row.saturating_add(1);
                if self.timeouts_in_a_row >= self.config.reenter_after_timeouts {
                    self.positioning = false;
                }
            }
            self.next_s = o.slot_s + self.config.poll_period_s;
        }
        if self.outstanding.is_none() && now_s >= self.next_s {
            let request = if self.positioning {
                Request::Position
            } else {
                Request::PositioningMode
            };
            // Requests keep to a fixed schedule (`slot_s` + period), so that a loop that
            // runs a little late does not stretch the period; a whole period behind (after
            // a timeout, a stall of the caller), the schedule starts again from now.
            let slot_s = if now_s - self.next_s >= self.config.poll_period_s {
                now_s
            } else {
                self.next_s
            };
            self.outstanding = Some(Outstanding {
                request,
                sent_s: now_s,
                slot_s,
            });
            self.counters.requests += 1;
            out(Output::Send(request));
        }
    }

    /// Bytes read from the port (any chunking; partial frames are kept).
    pub fn on_bytes(&mut self, bytes: &[u8], out: &mut impl FnMut(Output)) {
        let order = self.config.byte_order;
        let mut rest = bytes;
        loop {
            let (n, item) = self.deframer.feed(rest);
            rest = rest.get(n..).unwrap_or(&[]);
            match item {
                None => break,
                Some(Err(e)) => out(Output::Event(Event::Frame(e))),
                Some(Ok(frame)) => match Reply::parse(frame.as_bytes(), order) {
                    Ok(reply) => self.on_reply(&reply, out),
                    Err(e) => {
                        self.counters.parse_errors += 1;
                        out(Output::Event(Event::Parse(e)));
                    }
                },
            }
        }
    }

    fn on_reply(&mut self, reply: &Reply, out: &mut impl FnMut(Output)) {
        let Some(o) = self.outstanding.filter(|o| reply.answers(&o.request)) else {
            self.counters.unexpected += 1;
            out(Output::Event(Event::Unexpected(reply.code())));
            return;
        };
        self.outstanding = None;
        self.next_s = o.slot_s + self.config.poll_period_s;
        let position_request = o.request == Request::Position;
        if position_request {
            self.timeouts_in_a_row = 0;
        }
        match reply {
            Reply::Error(e) => {
                self.counters.device_errors += 1;
                out(Output::Event(Event::DeviceError {
                    request: o.request.code(),
                    error: *e,
                }));
                if position_request {
                    out(Output::Publish(invalid(e.class)));
                }
                let about_the_measurement = matches!(
                    e.class(),
                    Some(ErrorClass::SpuriousMeasurement | ErrorClass::SpuriousAngularMeasurement)
                );
                if !about_the_measurement {
                    self.positioning = false;
                }
            }
            Reply::PositioningMode => {
                self.positioning = true;
                self.counters.mode_entries += 1;
                out(Output::Event(Event::PositioningMode));
            }
            Reply::Position(p) => {
                if p.is_valid() {
                    self.counters.positions += 1;
                } else {
                    self.counters.stalls += 1;
                    out(Output::Event(Event::Stall { quality: p.quality }));
                }
                out(Output::Publish(nav_pose(p)));
            }
            // `answers` admits only the reply codes of PA and PP, and errors.
            _ => {}
        }
    }
}

/// The sample for a position reply: SI units, `valid = 1`; for a stall (quality 0xFE /
/// 0xFF) `valid = 0` with zero coordinates, quality and reflector count as reported.
pub fn nav_pose(p: &Position) -> NavPose {
    if p.is_stall() {
        return NavPose {
            quality: p.quality,
            reflectors: p.reflectors,
            ..NavPose::default()
        };
    }
    NavPose {
        x: p.x_m(),
        y: p.y_m(),
        theta: p.heading_rad(),
        quality: p.quality,
        reflectors: p.reflectors,
        valid: 1,
        ..NavPose::default()
    }
}

/// The sample for no position: `valid = 0`, the error reply's class (0 for a timeout).
pub fn invalid(error_class: u8) -> NavPose {
    NavPose {
        error_class,
        ..NavPose::default()
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_devices::nav200::{NO_POSITION, Nav200Device};
    use core::f64::consts::PI;

    fn config() -> PollerConfig {
        PollerConfig {
            byte_order: ByteOrder::Little,
            poll_period_s: 0.15,
            reply_timeout_s: 0.3,
            reenter_after_timeouts: 3,
        }
    }

    /// Runs `poll` and collects what it asks for.
    fn poll(p: &mut Poller, t: f64) -> Vec<Output> {
        let mut got = Vec::new();
        p.poll(t, &mut |o| got.push(o));
        got
    }

    fn bytes(p: &mut Poller, b: &[u8]) -> Vec<Output> {
        let mut got = Vec::new();
        p.on_bytes(b, &mut |o| got.push(o));
        got
    }

    fn sent(outputs: &[Output]) -> Vec<Vec<u8>> {
        outputs
            .iter()
            .filter_map(|o| match o {
                Output::Send(r) => Some(r.to_frame(ByteOrder::Little).as_bytes().to_vec()),
                _ => None,
            })
            .collect()
    }

    fn published(outputs: &[Output]) -> Vec<NavPose> {
        outputs
            .iter()
            .filter_map(|o| match o {
                Output::Publish(s) => Some(*s),
                _ => None,
            })
            .collect()
    }

    const PA: [u8; 5] = [0x02, 0x05, 0x50, 0x41, 0x16];
    const PP: [u8; 5] = [0x02, 0x05, 0x50, 0x50, 0x07];

    /// The poller against the emulated device, exchanging bytes, for `steps` of 10 ms.
    /// Returns everything published.
    fn run(p: &mut Poller, dev: &mut Nav200Device, t0: f64, steps: usize) -> Vec<NavPose> {
        let mut samples = Vec::new();
        for i in 0..steps {
            let t = t0 + i as f64 * 0.01;
            for o in poll(p, t) {
                match o {
                    Output::Send(r) => {
                        let mut reply = Vec::new();
                        dev.push(p.frame(&r).as_bytes(), &mut reply);
                        samples.extend(published(&bytes(p, &reply)));
                    }
                    Output::Publish(s) => samples.push(s),
                    Output::Event(_) => {}
                }
            }
        }
        samples
    }

    #[test]
    fn enters_positioning_mode_then_polls_at_the_period() {
        let mut p = Poller::new(config());
        let out = poll(&mut p, 0.0);
        assert_eq!(sent(&out), [PA.to_vec()]);
        assert!(
            poll(&mut p, 0.1).is_empty(),
            "one request outstanding at a time"
        );
        let out = bytes(&mut p, &PA);
        assert_eq!(out, [Output::Event(Event::PositioningMode)]);
        assert!(p.positioning());
        assert!(poll(&mut p, 0.14).is_empty());
        assert_eq!(p.next_deadline_s(), 0.15);
        assert_eq!(sent(&poll(&mut p, 0.15)), [PP.to_vec()]);
        assert_eq!(p.next_deadline_s(), 0.15 + 0.3);
        let c = p.counters();
        assert_eq!((c.requests, c.mode_entries), (2, 1));
    }

    #[test]
    fn positions_become_si_navpose_in_either_byte_order() {
        for order in [ByteOrder::Little, ByteOrder::Big] {
            let mut p = Poller::new(PollerConfig {
                byte_order: order,
                ..config()
            });
            let mut dev = Nav200Device::new(order);
            dev.set_pose(Some((12.345, -2.0, -PI / 2.0, 90, 6)));
            let samples = run(&mut p, &mut dev, 0.0, 100);
            // 1 s at 0.15 s: PA at 0, PP at 0.15, 0.30, ... 0.90.
            assert_eq!(samples.len(), 6, "{order}: {samples:?}");
            for s in &samples {
                assert_eq!((s.x, s.y, s.theta), (12.345, -2.0, -PI / 2.0));
                assert_eq!(
                    (s.quality, s.reflectors, s.valid, s.error_class),
                    (90, 6, 1, 0)
                );
            }
            assert_eq!(p.counters().positions, 6);
        }
    }

    #[test]
    fn the_wrong_byte_order_gives_other_values_not_a_failure() {
        let mut p = Poller::new(config());
        let mut dev = Nav200Device::new(ByteOrder::Big);
        dev.set_pose(Some((1.0, 0.0, 0.0, 90, 6)));
        let samples = run(&mut p, &mut dev, 0.0, 20);
        assert_eq!(samples[0].x, f64::from(0xE803_0000_u32 as i32) / 1000.0);
    }

    #[test]
    fn no_position_publishes_invalid_with_the_class_and_keeps_polling() {
        let mut p = Poller::new(config());
        let mut dev = Nav200Device::new(ByteOrder::Little);
        dev.set_pose(None);
        let samples = run(&mut p, &mut dev, 0.0, 50);
        assert!(!samples.is_empty());
        assert!(
            samples
                .iter()
                .all(|s| s.valid == 0 && s.error_class == NO_POSITION.0.raw())
        );
        assert!(
            p.positioning(),
            "a measurement error does not leave positioning mode"
        );
        let c = p.counters();
        assert_eq!(c.device_errors, samples.len() as u64);
        assert_eq!(c.mode_entries, 1);
        dev.set_pose(Some((1.0, 2.0, 0.5, 80, 4)));
        let samples = run(&mut p, &mut dev, 0.5, 20);
        assert!(samples.iter().all(|s| s.valid == 1 && s.x == 1.0));
    }

    #[test]
    fn a_stall_quality_is_published_invalid() {
        let mut p = Poller::new(config());
        let mut dev = Nav200Device::new(ByteOrder::Little);
        dev.set_pose(Some((1.0, 2.0, 0.5, 0xFF, 2)));
        let samples = run(&mut p, &mut dev, 0.0, 20);
        assert!(!samples.is_empty());
        for s in &samples {
            assert_eq!((s.valid, s.quality, s.reflectors, s.x), (0, 0xFF, 2, 0.0));
        }
        assert_eq!(p.counters().stalls, samples.len() as u64);
    }

    #[test]
    fn timeouts_are_counted_discard_the_partial_frame_and_polling_goes_on() {
        let mut p = Poller::new(config());
        poll(&mut p, 0.0);
        bytes(&mut p, &PA);
        assert_eq!(sent(&poll(&mut p, 0.15)), [PP.to_vec()]);
        // Half a reply, then silence.
        let reply =
            Reply::Position(Position::from_si(1.0, 1.0, 0.0, 50, 4)).to_frame(ByteOrder::Little);
        assert!(bytes(&mut p, &reply.as_bytes()[..8]).is_empty());
        assert!(poll(&mut p, 0.44).is_empty());
        let out = poll(&mut p, 0.45);
        assert_eq!(
            out[0],
            Output::Event(Event::Timeout {
                request: agv_nav200::codes::PP,
                discarded: 8
            })
        );
        assert_eq!(published(&out), [invalid(0)]);
        assert_eq!(
            sent(&out),
            [PP.to_vec()],
            "the next request goes out at once"
        );
        // The rest of the old frame is garbage now; the next whole reply parses.
        let mut late = reply.as_bytes()[8..].to_vec();
        late.extend_from_slice(reply.as_bytes());
        let out = bytes(&mut p, &late);
        assert_eq!(published(&out).len(), 1);
        assert_eq!(published(&out)[0].valid, 1);
        let c = p.counters();
        assert_eq!((c.timeouts, c.positions), (1, 1));
        assert_eq!(c.discarded_bytes, 8 + 9);
    }

    #[test]
    fn garbage_and_a_bad_bcc_are_counted_and_the_next_reply_parses() {
        let mut p = Poller::new(config());
        poll(&mut p, 0.0);
        bytes(&mut p, &PA);
        poll(&mut p, 0.15);
        let good =
            Reply::Position(Position::from_si(3.0, 4.0, 1.0, 70, 5)).to_frame(ByteOrder::Little);
        let mut bad = good.as_bytes().to_vec();
        bad[16] ^= 0x5A;
        let mut input = b"\x00\xFFnoise\x02\x03".to_vec();
        input.extend_from_slice(&bad);
        let out = bytes(&mut p, &input);
        assert!(published(&out).is_empty());
        assert!(
            out.iter()
                .any(|o| matches!(o, Output::Event(Event::Frame(FrameError::BadBcc { .. }))))
        );
        // The request times out, the next one is answered.
        let out = poll(&mut p, 0.45);
        assert_eq!(sent(&out), [PP.to_vec()]);
        let out = bytes(&mut p, good.as_bytes());
        assert_eq!(published(&out)[0].x, 3.0);
        let c = p.counters();
        assert_eq!((c.bcc_errors, c.timeouts, c.positions), (1, 1, 1));
        assert!(c.header_errors >= 1, "{c}");
    }

    #[test]
    fn a_device_back_in_standby_is_put_in_positioning_mode_again() {
        let mut p = Poller::new(config());
        let mut dev = Nav200Device::new(ByteOrder::Little);
        dev.set_pose(Some((1.0, 1.0, 0.0, 50, 4)));
        run(&mut p, &mut dev, 0.0, 30);
        // Power cycle: standby, "wrong command" to PP; the poller sends PA again.
        let mut dev = Nav200Device::new(ByteOrder::Little);
        dev.set_pose(Some((2.0, 1.0, 0.0, 50, 4)));
        let samples = run(&mut p, &mut dev, 0.3, 60);
        assert_eq!(samples[0].valid, 0);
        assert_eq!(samples[0].error_class, ErrorClass::UserSoftware.raw());
        assert!(samples.iter().skip(1).all(|s| s.valid == 1 && s.x == 2.0));
        assert_eq!(dev.stats().positioning_entries, 1);
        assert_eq!(p.counters().mode_entries, 2);
    }

    #[test]
    fn a_silent_device_is_asked_for_positioning_mode_after_three_timeouts() {
        let mut p = Poller::new(config());
        poll(&mut p, 0.0);
        bytes(&mut p, &PA);
        let mut requests = Vec::new();
        let mut t = 0.0;
        while t < 2.0 {
            requests.extend(sent(&poll(&mut p, t)));
            t += 0.01;
        }
        // Three PP time out; then PA (and PA again, as it times out too).
        assert_eq!(requests[..3], [PP.to_vec(), PP.to_vec(), PP.to_vec()]);
        assert!(requests[3..].iter().all(|r| r[..] == PA), "{requests:?}");
        assert!(!p.positioning());
        // The device comes back: PA acknowledged, PP answered.
        let mut dev = Nav200Device::new(ByteOrder::Little);
        dev.set_pose(Some((5.0, 5.0, 0.0, 60, 4)));
        let samples = run(&mut p, &mut dev, 2.0, 80);
        assert!(samples.iter().any(|s| s.valid == 1 && s.x == 5.0));
        assert_eq!(p.timeouts_in_a_row(), 0);
    }

    #[test]
    fn unsolicited_and_unknown_frames_are_counted_not_published() {
        let mut p = Poller::new(config());
        // No request outstanding.
        let pp = Reply::Position(Position::default()).to_frame(ByteOrder::Little);
        let out = bytes(&mut p, pp.as_bytes());
        assert_eq!(
            out,
            [Output::Event(Event::Unexpected(agv_nav200::codes::PP))]
        );
        poll(&mut p, 0.0);
        // A request frame (PN) is no reply; a standby ack does not answer PA.
        let pn = Request::PositioningWithInput { measurements: 1 }.to_frame(ByteOrder::Little);
        let out = bytes(&mut p, pn.as_bytes());
        assert!(matches!(out[..], [Output::Event(Event::Parse(_))]));
        let out = bytes(&mut p, &[0x02, 0x05, 0x53, 0x41, 0x15]);
        assert!(matches!(out[..], [Output::Event(Event::Unexpected(_))]));
        assert!(!p.positioning());
        let c = p.counters();
        assert_eq!((c.unexpected, c.parse_errors), (2, 1));
    }

    #[test]
    fn restart_drops_the_partial_frame_and_starts_with_pa() {
        let mut p = Poller::new(config());
        poll(&mut p, 0.0);
        bytes(&mut p, &PA);
        poll(&mut p, 0.15);
        bytes(&mut p, &[0x02, 0x11, 0x50]);
        p.restart(5.0);
        assert!(!p.positioning());
        assert_eq!(sent(&poll(&mut p, 5.0)), [PA.to_vec()]);
        assert_eq!(p.counters().discarded_bytes, 3);
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut p = Poller::new(config());
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut t = 0.0;
        for _ in 0..3000 {
            let mut chunk = [0u8; 23];
            for b in &mut chunk {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                // Mostly STX, small lengths and 'P'/'E'/'A' so that candidates get far.
                *b = [0x02, 0x05, 0x09, 0x11, b'P', b'E', b'A', (x >> 32) as u8][(x % 8) as usize];
            }
            t += 0.013;
            poll(&mut p, t);
            bytes(&mut p, &chunk);
        }
        let c = p.counters();
        assert!(c.requests > 0 && c.discarded_bytes > 0, "{c}");
    }

    #[test]
    fn port_settings_default_to_19200_8e1() {
        let s = PortSettings::from_config(&agv_config::Nav200::default()).unwrap();
        assert_eq!(s.to_string(), "19200 8E1");
        let odd = agv_config::Nav200 {
            data_bits: 7,
            parity: agv_config::Parity::Odd,
            stop_bits: 2,
            baud: 9600,
            ..Default::default()
        };
        assert_eq!(
            PortSettings::from_config(&odd).unwrap().to_string(),
            "9600 7O2"
        );
        let bad = agv_config::Nav200 {
            data_bits: 9,
            ..Default::default()
        };
        assert_eq!(
            PortSettings::from_config(&bad).unwrap_err().to_string(),
            "devices.nav200.data_bits: the serial port cannot use 9 (want 7 or 8)"
        );
    }
}
