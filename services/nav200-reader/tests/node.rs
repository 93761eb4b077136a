//! The nav200-reader node ([`Node`]) in simulated time, no serial port or process: the
//! emulated NAV200 answers the node's requests over a simulated line whose bytes the test
//! delivers in the chunks it chooses; the device can lose its fix, stop answering or be
//! unplugged, the port can fail a read or a write. The process's rules: what is published
//! and when (no fix and timeouts as `valid = 0`; an answer stamped at the estimated
//! measurement time, a timeout with the tick that found it), positioning mode first and again after silence, garbage and split replies, the
//! first of each kind of fault at warn, a failed port closed and re-opened with back-off, the
//! repeated open error logged once, a publish failure that keeps the port, the summary.

use agv_devices::nav200::{Fix, NO_POSITION, Nav200Device};
use agv_ipc::IpcError;
use agv_ipc_types::NavPose;
use agv_nav200::ByteOrder;
use agv_nav200_reader::node::{Event, REOPEN_MAX_S, REOPEN_MIN_S};
use agv_nav200_reader::{
    Effect, Event as PollerEvent, Node, NodeConfig, PollerConfig, PortError, PortSettings,
    SinkError,
};

/// The node's epoch: the process started at 3 s on the monotonic clock.
const EPOCH_NS: u64 = 3_000_000_000;
/// The loop's step in the simulation, s.
const STEP_S: f64 = 0.01;
/// How long the device takes to answer, s (about 135 ms on the real one; shorter here).
const ANSWER_S: f64 = 0.03;
/// How old the pose the device answers with is at the middle of the exchange, s.
const AGE_S: f64 = 0.05;

fn ns(t_s: f64) -> u64 {
    EPOCH_NS + (t_s * 1e9).round() as u64
}

const POSE: Fix = (12.345, -2.0, -core::f64::consts::FRAC_PI_2, 90, 6);

/// A publish error of the bus (the type has no public constructor: an invalid domain makes
/// one).
fn publish_error() -> IpcError {
    match agv_ipc::Bus::open_in("nav200-node-test", Some("bad domain /")) {
        Ok(_) => panic!("an invalid domain is refused"),
        Err(e) => e,
    }
}

/// The simulated line and device: what the node's effects act on.
struct Wire {
    dev: Nav200Device,
    t: f64,
    open: bool,
    /// Replies on their way to the node: (due time, bytes).
    pending: Vec<(f64, Vec<u8>)>,
    /// Request codes the device received (`PA`, `PP`).
    requests: Vec<String>,
    /// When each request was written, ns.
    sent_ns: Vec<u64>,
    /// When each reply was delivered to the node (its last byte), ns.
    read_ns: Vec<u64>,
    /// The device reads requests but answers none.
    silent: bool,
    /// Writes fail (the adapter went away between two reads).
    write_fails: bool,
    bus_down: bool,
    published: Vec<NavPose>,
    events: Vec<Event>,
    closes: usize,
}

impl Wire {
    fn apply(&mut self, effect: Effect<'_>) -> Result<(), SinkError> {
        match effect {
            Effect::Send(bytes) => {
                assert!(self.open, "a write to a closed port");
                if self.write_fails {
                    return Err(SinkError::Write(std::io::ErrorKind::BrokenPipe.into()));
                }
                self.requests
                    .push(String::from_utf8_lossy(&bytes[2..4]).into_owned());
                self.sent_ns.push(ns(self.t));
                let mut reply = Vec::new();
                self.dev.push(bytes, &mut reply);
                if !self.silent && !reply.is_empty() {
                    self.pending.push((self.t + ANSWER_S, reply));
                }
                Ok(())
            }
            Effect::Publish(s) => {
                if self.bus_down {
                    return Err(SinkError::Publish(publish_error()));
                }
                self.published.push(*s);
                Ok(())
            }
            Effect::Close => {
                assert!(self.open, "a close of a closed port");
                self.open = false;
                self.closes += 1;
                self.pending.clear();
                Ok(())
            }
            Effect::Log(e) => {
                self.events.push(e);
                Ok(())
            }
        }
    }
}

struct Rig {
    node: Node,
    w: Wire,
    /// The port's path leads nowhere (the adapter unplugged): opening fails.
    unplugged: bool,
    /// Bytes per read (0: a whole reply).
    chunk: usize,
}

impl Rig {
    fn new() -> Rig {
        let config = NodeConfig {
            poller: PollerConfig {
                byte_order: ByteOrder::Little,
                poll_period_s: 0.15,
                reply_timeout_s: 0.3,
                reenter_after_timeouts: 3,
            },
            line: PortSettings::from_config(&agv_config::Nav200::default()).unwrap(),
            reopen_min_s: REOPEN_MIN_S,
            reopen_max_s: REOPEN_MAX_S,
            summary_period_s: 30.0,
            measurement_age_s: AGE_S,
        };
        let mut dev = Nav200Device::new(ByteOrder::Little);
        dev.set_pose(Some(POSE));
        Rig {
            node: Node::new(config, EPOCH_NS),
            w: Wire {
                dev,
                t: 0.0,
                open: false,
                pending: Vec::new(),
                requests: Vec::new(),
                sent_ns: Vec::new(),
                read_ns: Vec::new(),
                silent: false,
                write_fails: false,
                bus_down: false,
                published: Vec::new(),
                events: Vec::new(),
                closes: 0,
            },
            unplugged: false,
            chunk: 0,
        }
    }

    /// One turn of the process's loop, as `main.rs` does it.
    fn turn(&mut self) {
        let Rig { node, w, .. } = self;
        let now = ns(w.t);
        node.on_tick(now, &mut |e| w.apply(e));
        if !w.open {
            if node.open_in_s(now) == Some(0.0) {
                if self.unplugged {
                    let e = serialport::Error::new(
                        serialport::ErrorKind::NoDevice,
                        "No such file or directory",
                    );
                    node.on_open_failed(now, e, &mut |e| w.apply(e));
                } else {
                    w.open = true;
                    node.on_opened(now, &mut |e| w.apply(e));
                }
            }
            return;
        }
        let Some(i) = w.pending.iter().position(|(due, _)| *due <= w.t) else {
            return;
        };
        let n = match self.chunk {
            0 => w.pending[i].1.len(),
            c => c.min(w.pending[i].1.len()),
        };
        let bytes: Vec<u8> = w.pending[i].1.drain(..n).collect();
        if w.pending[i].1.is_empty() {
            w.pending.remove(i);
            w.read_ns.push(now);
        }
        node.on_bytes(now, &bytes, &mut |e| w.apply(e));
    }

    fn run(&mut self, s: f64) {
        let end = self.w.t + s;
        while self.w.t < end - 1e-9 {
            self.turn();
            self.w.t += STEP_S;
        }
    }

    fn device_events(&self) -> Vec<(&PollerEvent, bool)> {
        self.w
            .events
            .iter()
            .filter_map(|e| match e {
                Event::Device { event, first } => Some((event, *first)),
                _ => None,
            })
            .collect()
    }

    fn failures(&self) -> Vec<(&PortError, f64)> {
        self.w
            .events
            .iter()
            .filter_map(|e| match e {
                Event::Failed { error, retry_in_s } => Some((error, *retry_in_s)),
                _ => None,
            })
            .collect()
    }
}

fn is_pose(s: &NavPose) -> bool {
    s.valid == 1 && (s.x, s.y, s.quality, s.reflectors) == (12.345, -2.0, 90, 6)
}

#[test]
fn positioning_mode_first_then_a_position_every_period_stamped_at_its_measurement() {
    let mut r = Rig::new();
    r.run(1.0);
    assert_eq!(r.w.requests[0], "PA");
    assert!(
        r.w.requests[1..].iter().all(|c| c == "PP"),
        "{:?}",
        r.w.requests
    );
    // PA at 0, its answer at 0.03; PP at 0.15, 0.30, ... 0.90: six answered by 0.93.
    assert_eq!(r.w.published.len(), 6, "{:?}", r.w.published);
    assert!(r.w.published.iter().all(is_pose));
    // Each sample carries the middle of its exchange (request written, reply read) minus
    // the measurement age: 0.015 - 0.05 s from its request, not the read 0.03 s after it.
    for (k, s) in r.w.published.iter().enumerate() {
        let (sent, read) = (r.w.sent_ns[k + 1], r.w.read_ns[k + 1]);
        // 30 ms, or a step later when the float sum of the steps falls just short.
        assert!((29_000_000..=41_000_000).contains(&(read - sent)), "{k}");
        assert_eq!(
            s.header.origin_ns,
            sent + (read - sent) / 2 - 50_000_000,
            "{k}"
        );
        let want = 0.15 * (k + 1) as f64 + ANSWER_S / 2.0 - AGE_S;
        assert!(
            (s.header.origin_ns as f64 - ns(want) as f64).abs() < 1.5e7,
            "{k}: {}",
            s.header.origin_ns
        );
    }
    assert!(matches!(r.w.events[0], Event::Opened { .. }));
    assert!(r.node.poller().positioning());
    assert_eq!(r.node.summary().counters.positions, 6);
}

#[test]
fn no_fix_and_a_stall_are_published_invalid_and_warned_once_per_summary_period() {
    let mut r = Rig::new();
    r.run(0.5);
    r.w.dev.set_pose(None);
    let from = r.w.published.len();
    r.run(1.0);
    let no_fix = &r.w.published[from..];
    assert!(no_fix.len() >= 5, "{}", no_fix.len());
    assert!(
        no_fix
            .iter()
            .all(|s| s.valid == 0 && s.error_class == NO_POSITION.0.raw() && s.x == 0.0),
        "{no_fix:?}"
    );
    assert!(
        r.node.poller().positioning(),
        "no fix does not leave positioning mode"
    );
    r.w.dev.set_pose(Some((1.0, 2.0, 0.5, 0xFF, 2)));
    let from = r.w.published.len();
    r.run(0.5);
    let stalls = &r.w.published[from..];
    assert!(!stalls.is_empty());
    assert!(
        stalls
            .iter()
            .all(|s| (s.valid, s.quality, s.reflectors) == (0, 0xFF, 2))
    );
    // Warned the first time of each kind, debug after that.
    let errors: Vec<bool> = r
        .device_events()
        .iter()
        .filter(|(e, _)| matches!(e, PollerEvent::DeviceError { .. }))
        .map(|(_, first)| *first)
        .collect();
    assert!(errors[0], "the first no-fix reply is warned");
    assert!(errors[1..].iter().all(|f| !f), "{errors:?}");
    let stall_firsts: Vec<bool> = r
        .device_events()
        .iter()
        .filter(|(e, _)| matches!(e, PollerEvent::Stall { .. }))
        .map(|(_, first)| *first)
        .collect();
    assert_eq!(
        stall_firsts.iter().filter(|f| **f).count(),
        1,
        "{stall_firsts:?}"
    );
    // After the summary the gate opens again.
    r.run(30.0 - r.w.t + 0.2);
    assert!(r.w.events.iter().any(|e| matches!(e, Event::Summary(_))));
    let after: Vec<bool> = {
        let i =
            r.w.events
                .iter()
                .position(|e| matches!(e, Event::Summary(_)))
                .unwrap();
        r.w.events[i..]
            .iter()
            .filter_map(|e| match e {
                Event::Device {
                    event: PollerEvent::Stall { .. },
                    first,
                } => Some(*first),
                _ => None,
            })
            .collect()
    };
    assert_eq!(after.first(), Some(&true), "{after:?}");
}

#[test]
fn a_silent_device_gives_valid_0_at_each_timeout_then_positioning_mode_again() {
    let mut r = Rig::new();
    r.run(0.5);
    r.w.silent = true;
    let from = r.w.published.len();
    let requests = r.w.requests.len();
    r.run(2.0);
    let timeouts = &r.w.published[from..];
    // PP unanswered three times (0.3 s each), then PA (which publishes nothing on timeout).
    assert_eq!(timeouts.len(), 3, "{timeouts:?}");
    assert!(timeouts.iter().all(|s| s.valid == 0 && s.error_class == 0));
    // Each is stamped with the tick that found the request timed out: 0.3 s after it went out.
    let gaps: Vec<f64> = timeouts
        .windows(2)
        .map(|w| (w[1].header.origin_ns - w[0].header.origin_ns) as f64 * 1e-9)
        .collect();
    assert!(gaps.iter().all(|g| (g - 0.3).abs() < 0.015), "{gaps:?}");
    let sent = &r.w.requests[requests..];
    assert_eq!(sent[..3], ["PP", "PP", "PP"]);
    assert!(sent[3..].iter().all(|c| c == "PA"), "{sent:?}");
    assert!(!r.node.poller().positioning());
    assert!(
        r.node.open(),
        "silence is a device fault: the port stays open"
    );
    // It answers again: positioning mode, positions, one line with the count of timeouts.
    r.w.silent = false;
    r.run(1.0);
    assert!(r.w.published.last().is_some_and(is_pose));
    let answering: Vec<u64> =
        r.w.events
            .iter()
            .filter_map(|e| match e {
                Event::Answering { timeouts } => Some(*timeouts),
                _ => None,
            })
            .collect();
    assert_eq!(answering.len(), 1);
    assert!(answering[0] >= 4, "{answering:?}");
    assert!(r.failures().is_empty());
}

#[test]
fn garbage_and_replies_split_across_reads_are_taken_apart() {
    let mut r = Rig::new();
    r.chunk = 3;
    r.run(0.5);
    assert!(r.w.published.len() >= 2 && r.w.published.iter().all(is_pose));
    // Line noise with a false frame start in front of the next reply.
    r.w.pending
        .push((r.w.t, b"\x00\xFFgarbage\x02\x03\x02\x09PE".to_vec()));
    let from = r.w.published.len();
    r.run(0.5);
    assert!(
        r.w.published[from..].iter().all(is_pose),
        "{:?}",
        &r.w.published[from..]
    );
    let c = r.node.summary().counters;
    assert!(c.discarded_bytes >= 10, "{c}");
    assert!(c.header_errors >= 1, "{c}");
    assert!(r.node.open());
}

#[test]
fn a_failed_port_is_closed_and_reopened_with_back_off_one_error_line_while_unplugged() {
    let mut r = Rig::new();
    r.run(0.5);
    // The adapter is unplugged: the read fails, the path is gone.
    r.unplugged = true;
    let t = r.w.t;
    let Rig { node, w, .. } = &mut r;
    node.on_port_failed(
        ns(t),
        PortError::Read(std::io::ErrorKind::BrokenPipe.into()),
        &mut |e| w.apply(e),
    );
    assert_eq!(r.w.closes, 1);
    let (error, retry) = r.failures()[0];
    assert!(matches!(error, PortError::Read(_)), "{error:?}");
    assert_eq!(retry, 0.5);
    r.run(12.0);
    let opens: Vec<(bool, f64)> =
        r.w.events
            .iter()
            .filter_map(|e| match e {
                Event::OpenFailed {
                    repeated,
                    max_delay_s,
                    ..
                } => Some((*repeated, *max_delay_s)),
                _ => None,
            })
            .collect();
    // Attempts at +0.5, +1.5, +3.5, +7.5 s (delays 1, 2, 4 after the first), +12.5 beyond.
    assert_eq!(opens.len(), 4, "{opens:?}");
    assert_eq!(opens[0], (false, 5.0));
    assert!(
        opens[1..].iter().all(|o| o.0),
        "the same error again is one line: {opens:?}"
    );
    // Plugged in again: a device just powered up (standby); positioning mode first.
    r.unplugged = false;
    let mut dev = Nav200Device::new(ByteOrder::Little);
    dev.set_pose(Some((7.0, 1.0, 0.0, 99, 8)));
    r.w.dev = dev;
    let requests = r.w.requests.len();
    r.run(6.0);
    assert_eq!(r.w.requests[requests], "PA");
    assert!(
        r.w.published
            .last()
            .is_some_and(|s| s.valid == 1 && s.x == 7.0)
    );
    assert_eq!(r.node.summary().open_failures, 4);
    assert_eq!(r.node.summary().counters.mode_entries, 2);
    // Positioning mode reset the back-off: the next failure waits the minimum again.
    let t = r.w.t;
    let Rig { node, w, .. } = &mut r;
    node.on_port_failed(ns(t), PortError::Eof, &mut |e| w.apply(e));
    assert_eq!(r.failures().last().map(|f| f.1), Some(0.5));
    assert_eq!(
        r.node.open_in_s(ns(t + 0.2)).map(|s| (s * 1e3).round()),
        Some(300.0)
    );
}

#[test]
fn a_failed_write_closes_the_port_and_names_the_request() {
    let mut r = Rig::new();
    r.run(0.5);
    r.w.write_fails = true;
    r.run(0.2);
    assert!(!r.node.open());
    let (error, retry) = r.failures()[0];
    let PortError::Write { request, .. } = error else {
        panic!("{error:?}")
    };
    assert_eq!(request.to_string(), "PP");
    assert_eq!(retry, 0.5);
    assert!(
        error.to_string().contains("write of 'PP' failed"),
        "{error}"
    );
    assert_eq!(r.node.summary().port_failures, 1);
    r.w.write_fails = false;
    r.run(1.0);
    assert!(r.node.open());
    assert!(r.w.published.last().is_some_and(is_pose));
}

#[test]
fn a_sample_the_bus_refuses_is_counted_and_the_port_kept() {
    let mut r = Rig::new();
    r.run(0.3);
    r.w.bus_down = true;
    r.run(1.0);
    assert!(r.node.open());
    let counts: Vec<u64> =
        r.w.events
            .iter()
            .filter_map(|e| match e {
                Event::NotPublished { count, .. } => Some(*count),
                _ => None,
            })
            .collect();
    assert!(counts.len() >= 5, "{counts:?}");
    assert_eq!(counts, (1..=counts.len() as u64).collect::<Vec<_>>());
    assert_eq!(r.node.summary().publish_errors, counts.len() as u64);
    r.w.bus_down = false;
    let n = r.w.published.len();
    r.run(0.5);
    assert!(r.w.published.len() > n);
}

#[test]
fn the_stop_closes_the_port_and_logs_the_totals() {
    let mut r = Rig::new();
    r.run(1.0);
    let Rig { node, w, .. } = &mut r;
    node.on_shutdown(&mut |e| w.apply(e));
    assert!(!r.w.open);
    let Some(Event::Stopped(s)) = r.w.events.last() else {
        panic!("{:?}", r.w.events.last())
    };
    assert!(!s.open);
    assert_eq!(s.counters.positions, r.w.published.len() as u64);
    assert_eq!(r.node.open_in_s(ns(1e6)), Some(f64::INFINITY));
}

#[test]
fn a_reply_split_across_reads_is_stamped_from_the_read_that_completes_it() {
    let mut r = Rig::new();
    // Four bytes per read, one read per 10 ms step: a 17-byte PP reply takes five reads.
    r.chunk = 4;
    r.run(1.0);
    let answered: Vec<_> = r.w.published.iter().filter(|s| is_pose(s)).collect();
    assert!(answered.len() >= 4, "{:?}", r.w.published);
    for (k, s) in answered.iter().enumerate() {
        let (sent, read) = (r.w.sent_ns[k + 1], r.w.read_ns[k + 1]);
        // The first chunk is due 30 ms after the request, the last one 40 ms later.
        assert!(read - sent >= 60_000_000, "{k}: {}", read - sent);
        assert_eq!(
            s.header.origin_ns,
            agv_nav200_reader::node::measured_ns(sent, read, ns(AGE_S) - EPOCH_NS),
            "{k}"
        );
        assert_eq!(s.header.origin_ns, sent + (read - sent) / 2 - 50_000_000);
    }
}

#[test]
fn measured_ns_is_the_middle_of_the_exchange_less_the_age_and_never_underflows() {
    use agv_nav200_reader::node::measured_ns;
    assert_eq!(measured_ns(1_000, 3_000, 0), 2_000);
    assert_eq!(measured_ns(1_000, 3_001, 500), 1_500);
    // A read before the write (clocks of two threads) is the read's time.
    assert_eq!(measured_ns(3_000, 1_000, 0), 1_000);
    assert_eq!(measured_ns(10, 20, 1_000), 0);
}

#[test]
fn the_measurement_age_comes_from_the_configuration_and_is_range_checked() {
    let parse = |text: &str| agv_config::parse(text, std::path::Path::new("vehicle.toml"));
    let c = parse("schema_version = 1\n[devices.nav200]\nmeasurement_age_s = 0.05\n").unwrap();
    let n = NodeConfig::from_config(&c.devices.nav200).unwrap();
    assert_eq!(n.measurement_age_s, 0.05);
    // Not given: 0, the middle of the exchange.
    let c = parse("schema_version = 1\n").unwrap();
    assert_eq!(c.devices.nav200.measurement_age_s, 0.0);
    for bad in ["-0.01", "1.5", "nan"] {
        let text = format!("schema_version = 1\n[devices.nav200]\nmeasurement_age_s = {bad}\n");
        let e = parse(&text).unwrap_err();
        assert_eq!(e.key, "devices.nav200.measurement_age_s", "{bad}: {e}");
        assert!(e.message.contains("[0, 1]"), "{bad}: {e}");
    }
}
