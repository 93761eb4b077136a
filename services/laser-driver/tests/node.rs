//! The laser-driver node ([`Node`]) in simulated time, no sockets or processes: the emulated
//! LMS151 answers the node's requests over a simulated TCP link whose bytes the test delivers
//! in the chunks it chooses, and can refuse connections, stop answering, answer `sFA` or drop
//! the connection. The process's rules: start-up to the stream, a scan telegram split across
//! reads published once whole, garbage skipped, device error replies and silence ending the
//! connection, the reconnection's back-off, a dropped connection reconnected, a publish
//! failure that keeps the connection, the stop.

use std::net::SocketAddr;

use agv_cola::{Deframer, Dialect, SopasError, Telegram};
use agv_devices::lms151::{Lms151, Lms151Config};
use agv_ipc_types::LaserScan;
use agv_laser_driver::{
    Effect, Event, Failure, LinkError, Node, NodeConfig, SessionError, SinkError, Step,
};

/// The node's epoch: the process started at 7 s on the monotonic clock.
const EPOCH_NS: u64 = 7_000_000_000;
/// The loop's cadence: a read times out after 50 ms.
const TICK_S: f64 = 0.05;

fn ns(t_s: f64) -> u64 {
    EPOCH_NS + (t_s * 1e9).round() as u64
}

fn peer() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 2112))
}

/// The simulated link and scanner: what the node's effects act on.
struct Wire {
    dialect: Dialect,
    dev: Lms151,
    /// The device side's deframer (requests).
    rx: Deframer,
    /// Bytes the scanner sent, not yet read by the node.
    pending: Vec<u8>,
    /// Now, s since the node's epoch.
    t: f64,
    connected: bool,
    /// Requests the scanner received (command names, `sEN LMDscandata 0` as `unsubscribe`).
    requests: Vec<String>,
    /// The scanner reads requests but answers none.
    silent: bool,
    /// The scanner answers this request name with `sFA` instead.
    refuse: Option<(&'static str, SopasError)>,
    /// The bus refuses samples.
    bus_down: bool,
    published: Vec<(u64, LaserScan)>,
    events: Vec<Event>,
    closes: usize,
}

impl Wire {
    fn apply(&mut self, effect: Effect<'_>) -> Result<(), SinkError> {
        match effect {
            Effect::Send(bytes) => {
                assert!(self.connected, "a write without a connection");
                self.rx.push(bytes);
                while let Some(item) = self.rx.next_telegram() {
                    let request = Telegram::parse(self.dialect, item.expect("a valid frame"))
                        .expect("the node sends valid telegrams");
                    let name = match request {
                        Telegram::SubscribeScanData { enable: false } => "unsubscribe".into(),
                        ref r => r.name().to_string(),
                    };
                    self.requests.push(name.clone());
                    if self.silent {
                        continue;
                    }
                    let reply = match self.refuse {
                        Some((n, e)) if n == name => Telegram::Error(e),
                        _ => self.dev.handle(self.t, &request),
                    };
                    Lms151::frame(self.dialect, &reply, &mut self.pending);
                }
                Ok(())
            }
            Effect::Publish(scan) => {
                if self.bus_down {
                    return Err(SinkError::Publish(publish_error()));
                }
                self.published.push((scan.header.origin_ns, *scan));
                Ok(())
            }
            Effect::Close => {
                assert!(self.connected, "a close without a connection");
                self.closes += 1;
                self.connected = false;
                self.pending.clear();
                Ok(())
            }
            Effect::Log(e) => {
                self.events.push(e);
                Ok(())
            }
        }
    }

    /// One scan of the stream: beam `i` reads `base + i mm`.
    fn scan(&mut self, base: f32) -> Vec<u8> {
        let n = self.dev.beams();
        let ranges: Vec<f32> = (0..n).map(|i| base + i as f32 * 0.001).collect();
        let t = self.dev.scan(self.t, &ranges, &vec![7; n]);
        let mut out = Vec::new();
        Lms151::frame(self.dialect, &t, &mut out);
        out
    }
}

/// A publish error of the bus, as the publisher returns one (a loan that fails).
fn publish_error() -> agv_ipc::IpcError {
    // The error type has no public constructor: publishing on a closed domain makes one.
    static ERROR: std::sync::OnceLock<agv_ipc::IpcError> = std::sync::OnceLock::new();
    ERROR
        .get_or_init(
            || match agv_ipc::Bus::open_in("laser-node-test", Some("bad domain /")) {
                Ok(_) => panic!("an invalid domain is refused"),
                Err(e) => e,
            },
        )
        .clone()
}

/// The node and its world, in simulated time.
struct Rig {
    node: Node,
    w: Wire,
    /// The scanner accepts connections.
    accepting: bool,
    /// Bytes handed to the node per read (0: all that is pending).
    chunk: usize,
}

impl Rig {
    fn new(dialect: Dialect) -> Rig {
        let config = NodeConfig {
            dialect,
            reconnect_min_s: 0.2,
            reconnect_max_s: 1.0,
            ..NodeConfig::default()
        };
        Rig {
            node: Node::new(config, EPOCH_NS),
            w: Wire {
                dialect,
                dev: Lms151::new(Lms151Config::default()),
                rx: Deframer::new(dialect, agv_cola::DEFAULT_MAX_TELEGRAM),
                pending: Vec::new(),
                t: 0.0,
                connected: false,
                requests: Vec::new(),
                silent: false,
                refuse: None,
                bus_down: false,
                published: Vec::new(),
                events: Vec::new(),
                closes: 0,
            },
            accepting: true,
            chunk: 0,
        }
    }

    /// One turn of the process's loop at the current time, as `main.rs` does it.
    fn turn(&mut self) {
        let Rig { node, w, .. } = self;
        let now = ns(w.t);
        if !w.connected {
            if node.connect_in_s(now) == Some(0.0) {
                if self.accepting {
                    w.connected = true;
                    // A new connection: a device just as the client finds it.
                    w.rx = Deframer::new(w.dialect, agv_cola::DEFAULT_MAX_TELEGRAM);
                    node.on_connected(now, peer(), &mut |e| w.apply(e));
                } else {
                    let refused = std::io::ErrorKind::ConnectionRefused.into();
                    node.on_connect_failed(now, LinkError::Connect(refused), &mut |e| w.apply(e));
                }
            }
        } else if !w.pending.is_empty() {
            let n = if self.chunk == 0 {
                w.pending.len()
            } else {
                self.chunk.min(w.pending.len())
            };
            let bytes: Vec<u8> = w.pending.drain(..n).collect();
            node.on_bytes(now, &bytes, &mut |e| w.apply(e));
        }
        node.on_tick(now, &mut |e| w.apply(e));
    }

    /// Runs the loop for `s` seconds at its cadence, the scanner sending a scan every 40 ms
    /// while it streams (and is not silent).
    fn run(&mut self, s: f64) {
        let end = self.w.t + s;
        let mut next_scan = self.w.t;
        while self.w.t < end - 1e-9 {
            self.turn();
            if self.w.connected
                && !self.w.silent
                && self.w.dev.streaming(self.w.t)
                && self.w.t >= next_scan
            {
                next_scan = self.w.t + 0.04;
                let scan = self.w.scan(1.0);
                self.w.pending.extend(scan);
            }
            self.w.t += TICK_S / 5.0;
        }
    }

    /// Runs until the node streams (within `limit_s`).
    fn until_streaming(&mut self, limit_s: f64) {
        let end = self.w.t + limit_s;
        while !self.node.streaming() {
            assert!(
                self.w.t < end,
                "not streaming after {limit_s} s: {:?}",
                self.w.requests
            );
            self.run(TICK_S);
        }
    }

    fn failures(&self) -> Vec<(String, f64)> {
        self.w
            .events
            .iter()
            .filter_map(|e| match e {
                Event::Failed {
                    failure,
                    retry_in_s,
                } => Some((failure.to_string(), *retry_in_s)),
                _ => None,
            })
            .collect()
    }

    fn last_failure(&self) -> (&Failure, f64) {
        self.w
            .events
            .iter()
            .rev()
            .find_map(|e| match e {
                Event::Failed {
                    failure,
                    retry_in_s,
                } => Some((failure, *retry_in_s)),
                _ => None,
            })
            .expect("a failure was logged")
    }
}

const START_UP: [&str; 7] = [
    "SetAccessMode",
    "mLMPsetscancfg",
    "LMDscandatacfg",
    "LMCstartmeas",
    "STlms",
    "Run",
    "LMDscandata",
];

#[test]
fn the_start_up_reaches_the_stream_and_every_scan_is_published_in_either_dialect() {
    for dialect in [Dialect::ColaA, Dialect::ColaB] {
        let mut r = Rig::new(dialect);
        r.until_streaming(2.0);
        let mut seen: Vec<&str> = r.w.requests.iter().map(String::as_str).collect();
        seen.dedup();
        assert_eq!(seen, START_UP, "{dialect}");
        r.run(1.0);
        let scans = &r.w.published;
        assert!(
            scans.len() >= 20,
            "{dialect}: {} scans in 1 s at 25 Hz",
            scans.len()
        );
        let (_, s) = &scans[0];
        assert_eq!(s.count, 541);
        assert!((s.ranges[270] - 1.270).abs() < 1e-6, "{}", s.ranges[270]);
        assert!(
            scans
                .windows(2)
                .all(|w| w[1].1.scan_counter == w[0].1.scan_counter + 1)
        );
        assert_eq!(r.node.stats().scans, scans.len() as u64);
        assert!(r.failures().is_empty(), "{:?}", r.failures());
        assert!(matches!(r.w.events[0], Event::Connected { .. }));
        assert!(r.w.events.iter().any(|e| matches!(e, Event::Streaming)));
    }
}

#[test]
fn a_scan_split_across_reads_is_published_once_whole_stamped_with_the_last_read() {
    for dialect in [Dialect::ColaA, Dialect::ColaB] {
        let mut r = Rig::new(dialect);
        r.until_streaming(2.0);
        r.run(0.2);
        let before = r.w.published.len();
        let scan = r.w.scan(3.0);
        assert!(scan.len() > 1000, "{}", scan.len());
        // 7-byte reads, 1 ms apart: nothing until the last one.
        let mut t = r.w.t;
        let chunks: Vec<&[u8]> = scan.chunks(7).collect();
        for (i, c) in chunks.iter().enumerate() {
            t += 0.001;
            let Rig { node, w, .. } = &mut r;
            node.on_bytes(ns(t), c, &mut |e| w.apply(e));
            let want = if i + 1 == chunks.len() {
                before + 1
            } else {
                before
            };
            assert_eq!(r.w.published.len(), want, "{dialect}: after chunk {i}");
        }
        let (origin, s) = r.w.published.last().unwrap();
        assert_eq!(*origin, ns(t), "{dialect}: origin is the completing read");
        assert!((s.ranges[0] - 3.0).abs() < 1e-6 && (s.ranges[540] - 3.54).abs() < 1e-6);
        assert_eq!(r.node.stats().frame_errors, 0);
    }
}

#[test]
fn garbage_between_telegrams_is_skipped_and_the_stream_goes_on() {
    for dialect in [Dialect::ColaA, Dialect::ColaB] {
        let mut r = Rig::new(dialect);
        r.chunk = 100;
        r.until_streaming(2.0);
        let before = r.w.published.len();
        let mut bytes = b"\x00\xFFgarbage\x03 noise ".to_vec();
        bytes.extend(r.w.scan(2.0));
        bytes.extend_from_slice(b"more\x02\x02junk");
        // A corrupted scan (CoLa-B: its checksum; CoLa-A: its ETX), then a good one.
        let mut broken = r.w.scan(2.0);
        *broken.last_mut().unwrap() ^= 0x55;
        bytes.extend(broken);
        bytes.extend(r.w.scan(2.5));
        r.w.pending.extend(bytes);
        while !r.w.pending.is_empty() {
            r.turn();
        }
        let new: Vec<f32> = r.w.published[before..]
            .iter()
            .map(|(_, s)| s.ranges[0])
            .collect();
        assert!(
            new.contains(&2.0) && new.contains(&2.5),
            "{dialect}: {new:?}"
        );
        assert!(r.node.connected(), "garbage does not end the connection");
        assert!(
            r.node.summary().deframer.bytes_skipped >= 10,
            "{:?}",
            r.node.summary()
        );
        if dialect == Dialect::ColaB {
            assert!(r.node.stats().frame_errors >= 1);
            assert!(r.w.events.iter().any(|e| matches!(e, Event::BadFrame(_))));
        }
        assert!(r.failures().is_empty(), "{:?}", r.failures());
    }
}

#[test]
fn a_device_error_reply_ends_the_connection_and_the_next_attempt_waits_for_the_back_off() {
    let mut r = Rig::new(Dialect::ColaB);
    r.w.refuse = Some(("mLMPsetscancfg", SopasError::ACCESS_DENIED));
    r.run(0.1);
    let (failure, retry) = r.last_failure();
    assert!(
        matches!(
            failure,
            Failure::Device(SessionError::DeviceError {
                step: Step::ScanConfig,
                ..
            })
        ),
        "{failure:?}"
    );
    assert_eq!(failure.kind(), "device");
    assert!(failure.to_string().contains("sFA 1"), "{failure}");
    assert_eq!(retry, 0.2);
    assert!(!r.node.connected());
    assert_eq!(r.node.stats().device_faults, 1);
    // The attempts at 0.2, 0.6, 1.4 and 2.4 s (delays 0.2, 0.4, 0.8, then the maximum of
    // 1 s), each refused again.
    r.run(3.0);
    let retries: Vec<f64> = r.failures().iter().map(|f| f.1).collect();
    assert_eq!(retries, [0.2, 0.4, 0.8, 1.0, 1.0], "{:?}", r.failures());
    assert_eq!(r.w.closes, 5, "each refusal closed its connection");
    assert_eq!(r.node.stats().connections, 5);
    assert!(r.w.published.is_empty());
    // The scanner accepts the configuration again: streaming, and the back-off starts afresh.
    r.w.refuse = None;
    r.until_streaming(3.0);
    let (_, retry) = {
        r.w.silent = true;
        r.run(1.2);
        r.last_failure()
    };
    assert_eq!(retry, 0.2, "the back-off was reset by the stream");
}

#[test]
fn a_silent_scanner_is_given_up_after_the_scan_timeout_and_reconnected() {
    let mut r = Rig::new(Dialect::ColaB);
    r.until_streaming(2.0);
    r.run(0.5);
    r.w.silent = true;
    let silent_from = r.w.t;
    let scans = r.w.published.len();
    // Nothing is published while it is silent; the connection ends once no scan came for
    // the scan timeout (1 s).
    while r.node.connected() {
        assert!(r.w.t < silent_from + 2.0, "still connected");
        r.run(TICK_S);
    }
    let gone = r.w.t;
    assert!(
        gone - silent_from > 1.0 && gone - silent_from < 1.0 + 0.1,
        "{}",
        gone - silent_from
    );
    assert_eq!(r.w.published.len(), scans);
    let (failure, retry) = r.last_failure();
    assert!(
        matches!(failure, Failure::Device(SessionError::ScanTimeout)),
        "{failure:?}"
    );
    assert_eq!(retry, 0.2);
    // Silent in the start-up too: each request times out after the reply timeout (2 s).
    let n = r.w.requests.len();
    while r.w.requests.len() == n {
        r.run(TICK_S);
    }
    assert!(
        (r.w.t - gone - 0.2).abs() < 0.05,
        "reconnected after the back-off: {}",
        r.w.t - gone
    );
    r.run(2.1);
    let (failure, retry) = r.last_failure();
    assert!(
        matches!(
            failure,
            Failure::Device(SessionError::ReplyTimeout(Step::Login))
        ),
        "{failure:?}"
    );
    assert_eq!(retry, 0.4);
    // It speaks again: the next connection streams.
    r.w.silent = false;
    r.until_streaming(3.0);
    assert_eq!(r.node.stats().connections, 3);
}

#[test]
fn a_dropped_connection_is_reconnected_after_the_back_off_and_streams_again() {
    let mut r = Rig::new(Dialect::ColaA);
    r.until_streaming(2.0);
    r.run(0.3);
    let scans = r.w.published.len();
    // The scanner closes the connection (the loop reads 0 bytes); it refuses the first
    // attempt to connect again.
    r.w.connected = false;
    r.w.pending.clear();
    r.accepting = false;
    let t = r.w.t;
    let Rig { node, w, .. } = &mut r;
    let mut closed = false;
    node.on_link_failed(ns(t), LinkError::Closed, &mut |e| match e {
        Effect::Close => {
            closed = true;
            Ok(())
        }
        e => w.apply(e),
    });
    assert!(closed, "the node closes its side");
    let (failure, retry) = r.last_failure();
    assert!(
        matches!(failure, Failure::Link(LinkError::Closed)),
        "{failure:?}"
    );
    assert_eq!(failure.kind(), "link");
    assert_eq!(retry, 0.2);
    assert!((r.node.connect_in_s(ns(t + 0.05)).unwrap() - 0.15).abs() < 1e-9);
    r.run(0.25);
    let (failure, retry) = r.last_failure();
    assert!(
        matches!(failure, Failure::Link(LinkError::Connect(_))),
        "{failure:?}"
    );
    assert_eq!(retry, 0.4);
    r.accepting = true;
    r.w.dev = Lms151::new(Lms151Config::default());
    r.until_streaming(2.0);
    r.run(0.5);
    assert!(r.w.published.len() > scans + 5);
    // A new session of the device: its counters start again.
    assert_eq!(r.w.published[scans].1.scan_counter, 0);
    assert_eq!(r.node.stats().connections, 2);
    assert_eq!(r.node.stats().link_faults, 2);
    let starts =
        r.w.requests
            .iter()
            .filter(|n| *n == "SetAccessMode")
            .count();
    assert_eq!(starts, 2);
}

#[test]
fn a_scan_the_bus_refuses_is_counted_and_the_connection_kept() {
    let mut r = Rig::new(Dialect::ColaB);
    r.until_streaming(2.0);
    r.w.bus_down = true;
    r.run(0.5);
    assert!(r.node.connected());
    let errors = r.node.stats().publish_errors;
    assert!(errors >= 10, "{errors}");
    let counts: Vec<u64> =
        r.w.events
            .iter()
            .filter_map(|e| match e {
                Event::NotPublished { count, .. } => Some(*count),
                _ => None,
            })
            .collect();
    assert_eq!(counts, (1..=errors).collect::<Vec<_>>());
    r.w.bus_down = false;
    let scans = r.w.published.len();
    r.run(0.2);
    assert!(r.w.published.len() > scans);
    assert!(r.failures().is_empty(), "{:?}", r.failures());
}

#[test]
fn the_summary_comes_every_period_and_the_stop_unsubscribes() {
    let mut r = Rig::new(Dialect::ColaB);
    r.until_streaming(2.0);
    r.run(61.0 - r.w.t);
    let summaries: Vec<_> =
        r.w.events
            .iter()
            .filter_map(|e| match e {
                Event::Summary(s) => Some(*s),
                _ => None,
            })
            .collect();
    assert_eq!(summaries.len(), 2, "at 30 s and 60 s");
    assert!(summaries[0].connected);
    assert!(summaries[1].stats.scans > summaries[0].stats.scans);
    let Rig { node, w, .. } = &mut r;
    node.on_shutdown(&mut |e| w.apply(e));
    assert_eq!(r.w.requests.last().map(String::as_str), Some("unsubscribe"));
    assert!(!r.w.connected);
    let Some(Event::Stopped(s)) = r.w.events.last() else {
        panic!("{:?}", r.w.events.last())
    };
    assert_eq!(s.stats.scans, r.w.published.len() as u64);
    assert!(!s.connected);
    assert_eq!(
        r.node.connect_in_s(ns(1e6)),
        Some(f64::INFINITY),
        "no reconnection after the stop"
    );
}
