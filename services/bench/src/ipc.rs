//! `agv bench ipc`: one-way latency of each transport, two OS processes, side by side.
//!
//! The initiating process (A) sends message `i` stamped with its clock, the peer (B) records
//! the one-way latency, stamps and sends it back, A records that latency, then sends
//! `i + 1`. Both directions are recorded; the first `warmup` exchanges are not. The peer is
//! a separate OS process that the caller starts (the `agv` binary re-executes itself), except
//! for the crossbeam reference, which is two threads of one process by definition.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, Publisher, Subscriber, Topic, WaitSet, WaitStrategy, Wake};
use agv_ipc_types::{LaserScan, Path as PathSample, WheelOdometry};
use iceoryx2_bb_posix::shared_memory::{SharedMemory, SharedMemoryBuilder};
use iceoryx2_bb_posix::thread::{ThreadHandle, ThreadProperties};
use serde::Serialize;

pub use crate::error::{BenchError, Implausible};
use crate::stats::{Percentiles, percentiles};

/// What a receiver does with a message before it reads its clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Touch {
    /// Reads the header only (the stamp and the sequence number). For iceoryx2 and crossbeam
    /// that leaves the payload untouched where it lies; UDS and TCP have copied the whole
    /// payload into the receiver's buffer already (that is how a socket delivers).
    Header,
    /// Also reads every byte of the payload, summing it as 64-bit words ([`checksum`]), in
    /// place (iceoryx2: in shared memory; crossbeam: in the box) or in the socket's receive
    /// buffer: every transport delivers a payload the receiver has used, the same way.
    Checksum,
}

impl Touch {
    /// Both, in report order.
    pub const ALL: [Touch; 2] = [Touch::Header, Touch::Checksum];

    /// The name used on the command line and in the JSON output.
    pub fn name(self) -> &'static str {
        match self {
            Touch::Header => "header",
            Touch::Checksum => "checksum",
        }
    }

    /// The mode called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// The wrapping sum of `bytes` as little-endian 64-bit words (a tail shorter than 8 bytes
/// zero-padded): a read of every byte that the compiler cannot skip once the result is used.
pub fn checksum(bytes: &[u8]) -> u64 {
    let mut chunks = bytes.chunks_exact(8);
    let mut sum = 0u64;
    for c in &mut chunks {
        let mut w = [0u8; 8];
        w.copy_from_slice(c);
        sum = sum.wrapping_add(u64::from_le_bytes(w));
    }
    let mut w = [0u8; 8];
    w[..chunks.remainder().len()].copy_from_slice(chunks.remainder());
    sum.wrapping_add(u64::from_le_bytes(w))
}

/// The bytes of a shared-memory sample.
fn sample_bytes<T: Topic>(sample: &T) -> &[u8] {
    // SAFETY: every sample type of the contract is `#[repr(C)]` with its padding spelled out
    // as zeroed `_reserved` fields (their layouts are asserted by `assert_layout!`), so all
    // `size_of::<T>()` bytes behind the reference are initialised, and they stay borrowed
    // (immutably) for the lifetime of the slice.
    unsafe { core::slice::from_raw_parts((sample as *const T).cast::<u8>(), size_of::<T>()) }
}

/// Applies `touch` to `bytes` (for [`Touch::Checksum`], sums them into an opaque sink).
#[inline]
fn touch_bytes(touch: Touch, bytes: &[u8]) {
    if touch == Touch::Checksum {
        core::hint::black_box(checksum(core::hint::black_box(bytes)));
    }
}

/// How long either side waits for one message before giving up.
const WATCHDOG: Duration = Duration::from_secs(10);

/// A transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transport {
    /// A cache line handed back and forth through shared memory, receivers busy-waiting on
    /// an atomic sequence number: nothing can be faster on this machine.
    Floor,
    /// iceoryx2 publish-subscribe, receiver busy-polling.
    Iox2Poll,
    /// iceoryx2 publish-subscribe, receiver sleeping in a WaitSet woken by the event (what
    /// the services do).
    Iox2Event,
    /// Unix domain stream socket, copying the payload's bytes.
    Uds,
    /// TCP on loopback (TCP_NODELAY), copying the payload's bytes.
    Tcp,
    /// A crossbeam channel between two threads of one process (the in-process reference).
    Crossbeam,
}

impl Transport {
    /// Every transport, in report order.
    pub const ALL: [Transport; 6] = [
        Transport::Floor,
        Transport::Iox2Poll,
        Transport::Iox2Event,
        Transport::Uds,
        Transport::Tcp,
        Transport::Crossbeam,
    ];

    /// The name used on the command line and in the JSON output.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Floor => "floor",
            Transport::Iox2Poll => "iceoryx2-poll",
            Transport::Iox2Event => "iceoryx2-event",
            Transport::Uds => "uds",
            Transport::Tcp => "tcp",
            Transport::Crossbeam => "crossbeam",
        }
    }

    /// The transport called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// A payload type: one of the real shared-memory samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Payload {
    /// [`WheelOdometry`], the control loop's sample (80 bytes).
    WheelOdometry,
    /// [`LaserScan`], the largest sensor sample (6.5 kB).
    LaserScan,
    /// The planner's [`PathSample`] (32 kB).
    Path,
}

impl Payload {
    /// Every payload, in report order.
    pub const ALL: [Payload; 3] = [Payload::WheelOdometry, Payload::LaserScan, Payload::Path];

    /// The type name.
    pub fn name(self) -> &'static str {
        match self {
            Payload::WheelOdometry => "WheelOdometry",
            Payload::LaserScan => "LaserScan",
            Payload::Path => "Path",
        }
    }

    /// The payload called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Size of the sample in bytes.
    pub fn bytes(self) -> usize {
        match self {
            Payload::WheelOdometry => size_of::<WheelOdometry>(),
            Payload::LaserScan => size_of::<LaserScan>(),
            Payload::Path => size_of::<PathSample>(),
        }
    }
}

/// One line of the report.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    /// [`Transport::name`].
    pub transport: &'static str,
    /// [`Payload::name`].
    pub payload: &'static str,
    /// [`Touch::name`]: what the receiver read before it took its clock.
    pub touch: &'static str,
    /// Bytes moved per message (the floor moves one cache line whatever the payload).
    pub bytes: usize,
    /// The percentiles.
    #[serde(flatten)]
    pub latency: Percentiles,
    /// The samples, sorted, for plots (not serialised).
    #[serde(skip)]
    pub sorted: Vec<u64>,
}

impl Measurement {
    /// The figures [`check_plausible`] reads.
    pub fn figure(&self) -> Figure<'_> {
        Figure {
            transport: self.transport,
            payload: self.payload,
            touch: self.touch,
            samples: self.latency.samples,
            p50_ns: self.latency.p50_ns,
        }
    }
}

/// What [`check_plausible`] reads of one line of the report (from a [`Measurement`] or
/// from the JSON output).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Figure<'a> {
    /// [`Transport::name`].
    pub transport: &'a str,
    /// [`Payload::name`].
    pub payload: &'a str,
    /// [`Touch::name`].
    pub touch: &'a str,
    /// Number of one-way samples.
    pub samples: u64,
    /// Median one-way latency, ns.
    pub p50_ns: u64,
}

/// Whether a report can be a measurement at all, not a statement about speed: every line
/// has samples and a non-zero median, and for each payload and touch mode the floor is
/// below iceoryx2 with a polling receiver at p50, and, where the receiver reads only the
/// header, iceoryx2 (polling) below the Unix socket (each does strictly more work than the
/// one before: a cache line; a cache line plus the iceoryx2 sample; that plus two copies of
/// the whole payload through the kernel and a wake-up). When the receiver checksums every
/// byte, that pass dominates both iceoryx2 and the socket and their order is the machine's
/// noise (32 KiB Path on 2 shared cores: 238 vs 199 us once), so it is not judged. The three
/// must be present for each payload and mode. Returns the first violation.
pub fn check_plausible(figures: &[Figure<'_>]) -> Result<(), Implausible> {
    if figures.is_empty() {
        return Err(Implausible::NoResults);
    }
    let line = |f: &Figure<'_>| format!("{} {} {}", f.transport, f.payload, f.touch);
    for f in figures {
        if f.samples == 0 {
            return Err(Implausible::NoSamples { line: line(f) });
        }
        if f.p50_ns == 0 {
            return Err(Implausible::ZeroMedian { line: line(f) });
        }
    }
    let mut groups: Vec<(&str, &str)> = figures.iter().map(|f| (f.payload, f.touch)).collect();
    groups.sort_unstable();
    groups.dedup();
    for (payload, touch) in groups {
        let p50 = |t: &str| {
            figures
                .iter()
                .find(|f| f.transport == t && f.payload == payload && f.touch == touch)
                .map(|f| f.p50_ns)
                .ok_or_else(|| Implausible::Missing {
                    group: format!("{payload} {touch}"),
                    transport: t.to_string(),
                })
        };
        let (floor, poll, uds) = (
            Transport::Floor.name(),
            Transport::Iox2Poll.name(),
            Transport::Uds.name(),
        );
        // Present for every payload and mode, ordered where the order is the work's.
        p50(uds)?;
        let header_only = touch == Touch::Header.name();
        let pairs: &[[&str; 2]] = if header_only {
            &[[floor, poll], [poll, uds]]
        } else {
            &[[floor, poll]]
        };
        for w in pairs {
            let (lo, hi) = (p50(w[0])?, p50(w[1])?);
            if lo >= hi {
                return Err(Implausible::NotBelow {
                    group: format!("{payload} {touch}"),
                    lo: (w[0].to_string(), lo),
                    hi: (w[1].to_string(), hi),
                });
            }
        }
    }
    Ok(())
}

/// What the peer process must do: given to the caller, who starts it.
#[derive(Debug, Clone)]
pub struct PeerSpec {
    /// Transport.
    pub transport: Transport,
    /// Payload.
    pub payload: Payload,
    /// What the receiver reads.
    pub touch: Touch,
    /// Exchanges after the warm-up.
    pub iterations: u64,
    /// Exchanges not recorded.
    pub warmup: u64,
    /// Where to meet: an iceoryx2 domain, a socket path, a shared-memory name, a port.
    pub rendezvous: String,
    /// File the peer writes its samples to.
    pub samples_out: PathBuf,
    /// CPU to pin the peer to.
    pub cpu: Option<usize>,
}

impl PeerSpec {
    /// The spec as command-line arguments (`--transport ... --cpu N`), which the peer's
    /// command line (`agv bench ipc-peer`) reads back.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = vec![
            "--transport".into(),
            self.transport.name().into(),
            "--payload".into(),
            self.payload.name().into(),
            "--touch".into(),
            self.touch.name().into(),
            "--iterations".into(),
            self.iterations.to_string(),
            "--warmup".into(),
            self.warmup.to_string(),
            "--rendezvous".into(),
            self.rendezvous.clone(),
            "--samples-out".into(),
            self.samples_out.display().to_string(),
        ];
        if let Some(c) = self.cpu {
            a.extend(["--cpu".into(), c.to_string()]);
        }
        a
    }
}

/// Options of a run.
#[derive(Debug, Clone)]
pub struct Options {
    /// Transports to measure.
    pub transports: Vec<Transport>,
    /// Payloads to measure.
    pub payloads: Vec<Payload>,
    /// What the receivers read of each message; every transport and payload is measured
    /// once per mode.
    pub touches: Vec<Touch>,
    /// Recorded exchanges per transport and payload (each gives two one-way samples).
    pub iterations: u64,
    /// Exchanges before recording.
    pub warmup: u64,
    /// CPU of the initiating side.
    pub cpu_a: Option<usize>,
    /// CPU of the peer.
    pub cpu_b: Option<usize>,
    /// Sleep this long before each exchange, and record only the initiator -> peer direction:
    /// the peer has then slept as long when a message wakes it, as a process of the control
    /// loop sleeps a control period between its inputs. `None`: back to back, both
    /// directions.
    pub pace: Option<Duration>,
}

/// The exchanges of one run: warm-up, recorded, and the pace of the initiator.
#[derive(Debug, Clone, Copy)]
struct Counts {
    warmup: u64,
    iterations: u64,
    pace: Option<Duration>,
}

impl Counts {
    fn of(opts: &Options) -> Counts {
        Counts {
            warmup: opts.warmup,
            iterations: opts.iterations,
            pace: opts.pace,
        }
    }

    /// The initiator's pause before each exchange (the first too).
    fn pause(&self, initiator: bool) {
        if initiator && let Some(p) = self.pace {
            std::thread::sleep(p);
        }
    }

    /// The recorded samples of both sides: only the peer's (the paced direction) when paced.
    fn keep(&self, mine: Vec<u64>, theirs: Vec<u64>) -> Vec<u64> {
        if self.pace.is_some() {
            theirs
        } else {
            [mine, theirs].concat()
        }
    }
}

/// Pins the calling thread to `cpu`.
pub fn pin(cpu: Option<usize>) -> Result<(), BenchError> {
    if let Some(c) = cpu {
        ThreadHandle::from_self()
            .set_affinity(&[c])
            .map_err(|e| BenchError::platform(format!("cannot pin to CPU {c}"), e))?;
    }
    Ok(())
}

/// Runs every transport x payload of `opts`; `spawn_peer` builds the command that runs
/// [`run_peer`] in another process with the given spec.
pub fn run(
    opts: &Options,
    spawn_peer: &dyn Fn(&PeerSpec) -> Command,
) -> Result<Vec<Measurement>, BenchError> {
    pin(opts.cpu_a)?;
    let mut out = Vec::new();
    for &touch in &opts.touches {
        for &payload in &opts.payloads {
            for &transport in &opts.transports {
                let mut samples = match transport {
                    Transport::Crossbeam => crossbeam(payload, touch, opts)?,
                    _ => two_process(transport, payload, touch, opts, spawn_peer)?,
                };
                samples.sort_unstable();
                let latency = percentiles(&samples);
                out.push(Measurement {
                    transport: transport.name(),
                    payload: payload.name(),
                    touch: touch.name(),
                    bytes: if transport == Transport::Floor {
                        64
                    } else {
                        payload.bytes()
                    },
                    latency,
                    sorted: samples,
                });
            }
        }
    }
    Ok(out)
}

/// A one-directional message link of one side.
trait Link {
    /// Sends message `seq`, stamped now.
    fn send(&mut self, seq: u64) -> Result<(), BenchError>;
    /// Waits for the next message; returns its sequence number and one-way latency in ns.
    fn recv(&mut self) -> Result<(u64, u64), BenchError>;
}

fn ping_pong(link: &mut dyn Link, counts: Counts, initiator: bool) -> Result<Vec<u64>, BenchError> {
    let Counts {
        warmup, iterations, ..
    } = counts;
    let mut samples = Vec::with_capacity(iterations as usize);
    for i in 0..warmup + iterations {
        if initiator {
            counts.pause(initiator);
            link.send(i)?;
        }
        let (seq, latency) = link.recv()?;
        if seq != i {
            return Err(BenchError::OutOfSequence {
                got: seq,
                expected: i,
            });
        }
        if i >= warmup {
            samples.push(latency);
        }
        if !initiator {
            link.send(i)?;
        }
    }
    Ok(samples)
}

fn latency_since(stamp: u64) -> u64 {
    monotonic_ns().saturating_sub(stamp)
}

// ---- floor: one shared cache line per direction ----

/// Layout of the floor's shared memory: A->B line at 0, B->A line at 128 (separate lines,
/// and apart from the adjacent-line prefetcher's pair).
const FLOOR_SIZE: usize = 4096;
const FLOOR_B_OFFSET: usize = 128;

struct Floor {
    _shm: SharedMemory,
    tx: &'static [AtomicU64; 2],
    rx: &'static [AtomicU64; 2],
    last_rx: u64,
}

impl Floor {
    fn new(shm: SharedMemory, initiator: bool) -> Result<Self, BenchError> {
        if shm.size() < FLOOR_SIZE {
            return Err(BenchError::Failed("floor shared memory too small"));
        }
        let base = shm.base_address().as_ptr();
        // SAFETY: the mapping is FLOOR_SIZE bytes, page-aligned, and stays mapped while
        // `_shm` lives (the references do not outlive `Floor`, which owns it). Both
        // processes access these words only through atomics, and any bit pattern is a valid
        // AtomicU64.
        let (a, b) = unsafe {
            (
                &*(base as *const [AtomicU64; 2]),
                &*(base.add(FLOOR_B_OFFSET) as *const [AtomicU64; 2]),
            )
        };
        let (tx, rx) = if initiator { (a, b) } else { (b, a) };
        Ok(Self {
            _shm: shm,
            tx,
            rx,
            last_rx: 0,
        })
    }
}

impl Link for Floor {
    fn send(&mut self, seq: u64) -> Result<(), BenchError> {
        self.tx[1].store(monotonic_ns(), Ordering::Relaxed);
        // Sequence numbers start at 1 in shared memory: 0 is "nothing yet".
        self.tx[0].store(seq + 1, Ordering::Release);
        Ok(())
    }

    fn recv(&mut self) -> Result<(u64, u64), BenchError> {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            let s = self.rx[0].load(Ordering::Acquire);
            if s != self.last_rx {
                let stamp = self.rx[1].load(Ordering::Relaxed);
                let latency = latency_since(stamp);
                self.last_rx = s;
                return Ok((s - 1, latency));
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(4096) && start.elapsed() > WATCHDOG {
                return Err(BenchError::Timeout("floor"));
            }
            core::hint::spin_loop();
        }
    }
}

fn floor_shm(name: &str, create: bool) -> Result<SharedMemory, BenchError> {
    use iceoryx2::prelude::{FileName, SemanticString};
    use iceoryx2_bb_posix::access_mode::AccessMode;
    use iceoryx2_bb_posix::creation_mode::CreationMode;
    use iceoryx2_bb_posix::permission::Permission;
    let name = FileName::new(name.as_bytes())
        .map_err(|e| BenchError::platform(format!("shared-memory name {name:?}"), e))?;
    let b = SharedMemoryBuilder::new(&name);
    if create {
        b.creation_mode(CreationMode::PurgeAndCreate)
            .size(FLOOR_SIZE)
            .permission(Permission::OWNER_READ_WRITE)
            .zero_memory(true)
            .create()
            .map_err(|e| BenchError::platform("cannot create the floor's shared memory", e))
    } else {
        b.open_existing(AccessMode::ReadWrite)
            .map_err(|e| BenchError::platform("cannot open the floor's shared memory", e))
    }
}

// ---- iceoryx2 ----

struct Iox2<T: Topic> {
    publisher: Publisher<T>,
    subscriber: Subscriber<T>,
    touch: Touch,
}

impl<T: Topic> Iox2<T> {
    fn new(bus: &Bus, initiator: bool, touch: Touch) -> Result<Self, BenchError> {
        let (tx, rx) = if initiator {
            ("ping", "pong")
        } else {
            ("pong", "ping")
        };
        Ok(Self {
            publisher: bus.publisher_at::<T>(tx).map_err(BenchError::from)?,
            subscriber: bus.subscriber_at::<T>(rx).map_err(BenchError::from)?,
            touch,
        })
    }

    fn send(&self, seq: u64) -> Result<(), BenchError> {
        // The layer stamps header.stamp_ns at the send; origin_ns carries the sequence.
        self.publisher
            .publish_with(|s| s.header_mut().origin_ns = seq + 1)
            .map_err(BenchError::from)?;
        Ok(())
    }

    fn try_recv(&self) -> Result<Option<(u64, u64)>, BenchError> {
        Ok(self
            .subscriber
            .try_recv()
            .map_err(BenchError::from)?
            .map(|s| {
                touch_bytes(self.touch, sample_bytes::<T>(&s));
                let h = s.header();
                (h.origin_ns.saturating_sub(1), latency_since(h.stamp_ns))
            }))
    }
}

/// iceoryx2 with a busy-polling receiver.
impl<T: Topic> Link for Iox2<T> {
    fn send(&mut self, seq: u64) -> Result<(), BenchError> {
        Iox2::send(self, seq)
    }

    fn recv(&mut self) -> Result<(u64, u64), BenchError> {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(m);
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) && start.elapsed() > WATCHDOG {
                return Err(BenchError::Timeout("iceoryx2"));
            }
            core::hint::spin_loop();
        }
    }
}

/// iceoryx2 with the receiver asleep in a WaitSet until the event wakes it, as the services
/// wait. (Not a [`Link`]: the WaitSet's selector borrows the subscriber, so both live in
/// this function's scope.)
fn iox2_event_ping_pong<T: Topic>(
    bus: &Bus,
    initiator: bool,
    touch: Touch,
    counts: Counts,
    ready: &dyn Fn(),
) -> Result<Vec<u64>, BenchError> {
    let link = Iox2::<T>::new(bus, initiator, touch)?;
    let ws = WaitSet::new().map_err(BenchError::from)?;
    let mut sel = ws.selector(WaitStrategy::Block);
    let id = sel
        .attach(&link.subscriber, None)
        .map_err(BenchError::from)?;
    ready();
    let Counts {
        warmup, iterations, ..
    } = counts;
    let mut samples = Vec::with_capacity(iterations as usize);
    for i in 0..warmup + iterations {
        if initiator {
            counts.pause(initiator);
            link.send(i)?;
        }
        let start = Instant::now();
        let (seq, latency) = loop {
            if let Some(m) = link.try_recv()? {
                break m;
            }
            if start.elapsed() > WATCHDOG {
                return Err(BenchError::Timeout("iceoryx2"));
            }
            let mut woke = false;
            sel.wait(Duration::from_secs(1), |w| woke |= w == Wake::Data(id))
                .map_err(BenchError::from)?;
        };
        if seq != i {
            return Err(BenchError::OutOfSequence {
                got: seq,
                expected: i,
            });
        }
        if i >= warmup {
            samples.push(latency);
        }
        if !initiator {
            link.send(i)?;
        }
    }
    Ok(samples)
}

// ---- sockets ----

struct Stream<S: Read + Write> {
    stream: S,
    buf: Vec<u8>,
    touch: Touch,
}

impl<S: Read + Write> Link for Stream<S> {
    fn send(&mut self, seq: u64) -> Result<(), BenchError> {
        self.buf[0..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        self.buf[8..16].copy_from_slice(&seq.to_le_bytes());
        self.stream.write_all(&self.buf).map_err(BenchError::from)
    }

    fn recv(&mut self) -> Result<(u64, u64), BenchError> {
        self.stream
            .read_exact(&mut self.buf)
            .map_err(BenchError::from)?;
        touch_bytes(self.touch, &self.buf);
        let word = |r: core::ops::Range<usize>| {
            let mut b = [0; 8];
            b.copy_from_slice(&self.buf[r]);
            u64::from_le_bytes(b)
        };
        let stamp = word(0..8);
        Ok((word(8..16), latency_since(stamp)))
    }
}

fn stream<S: Read + Write>(stream: S, payload: Payload, touch: Touch) -> Stream<S> {
    Stream {
        stream,
        buf: vec![0; payload.bytes()],
        touch,
    }
}

// ---- the two processes ----

struct PeerProcess {
    child: Child,
}

impl Drop for PeerProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn start_peer(
    spec: &PeerSpec,
    spawn_peer: &dyn Fn(&PeerSpec) -> Command,
) -> Result<PeerProcess, BenchError> {
    let mut cmd = spawn_peer(spec);
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(BenchError::PeerSpawn)?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| BenchError::Failed("peer has no stdout"))?;
    let mut line = String::new();
    let mut reader = BufReader::new(stdout);
    let _ = reader.read_line(&mut line);
    if line.trim() != "READY" {
        let _ = child.kill();
        let _ = child.wait();
        return Err(BenchError::PeerNotReady(line.trim().to_string()));
    }
    Ok(PeerProcess { child })
}

fn finish_peer(mut peer: PeerProcess, spec: &PeerSpec) -> Result<Vec<u64>, BenchError> {
    let deadline = Instant::now() + WATCHDOG;
    let status = loop {
        if let Some(s) = peer.child.try_wait().map_err(BenchError::from)? {
            break s;
        }
        if Instant::now() > deadline {
            return Err(BenchError::Failed("the peer process did not finish"));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    if !status.success() {
        return Err(BenchError::PeerFailed(status));
    }
    let bytes = std::fs::read(&spec.samples_out).map_err(BenchError::from)?;
    let _ = std::fs::remove_file(&spec.samples_out);
    Ok(bytes
        .chunks_exact(8)
        .map(|c| {
            let mut b = [0; 8];
            b.copy_from_slice(c);
            u64::from_le_bytes(b)
        })
        .collect())
}

fn two_process(
    transport: Transport,
    payload: Payload,
    touch: Touch,
    opts: &Options,
    spawn_peer: &dyn Fn(&PeerSpec) -> Command,
) -> Result<Vec<u64>, BenchError> {
    let pid = std::process::id();
    let tag = format!("agvbench{pid}{}", transport.name().replace('-', ""));
    let mut spec = PeerSpec {
        transport,
        payload,
        touch,
        iterations: opts.iterations,
        warmup: opts.warmup,
        rendezvous: tag.clone(),
        samples_out: std::env::temp_dir().join(format!("{tag}-{}.samples", payload.name())),
        cpu: opts.cpu_b,
    };
    let counts = Counts::of(opts);
    let (mine, theirs) = match transport {
        Transport::Floor => {
            let mut link = Floor::new(floor_shm(&tag, true)?, true)?;
            let peer = start_peer(&spec, spawn_peer)?;
            let mine = ping_pong(&mut link, counts, true);
            let theirs = finish_peer(peer, &spec);
            drop(link);
            remove_shm(&tag);
            (mine?, theirs?)
        }
        Transport::Iox2Poll => {
            let bus = Bus::open_in("bench-a", Some(&tag)).map_err(BenchError::from)?;
            let mut link: Box<dyn Link> = match payload {
                Payload::WheelOdometry => Box::new(Iox2::<WheelOdometry>::new(&bus, true, touch)?),
                Payload::LaserScan => Box::new(Iox2::<LaserScan>::new(&bus, true, touch)?),
                Payload::Path => Box::new(Iox2::<PathSample>::new(&bus, true, touch)?),
            };
            let peer = start_peer(&spec, spawn_peer)?;
            let mine = ping_pong(link.as_mut(), counts, true);
            let theirs = finish_peer(peer, &spec);
            drop((link, bus));
            let _ = agv_ipc::cleanup_domain(Some(&tag));
            (mine?, theirs?)
        }
        Transport::Iox2Event => {
            let bus = Bus::open_in("bench-a", Some(&tag)).map_err(BenchError::from)?;
            // The peer starts once this side's ports exist (inside the loop function).
            let peer = std::cell::RefCell::new(None);
            let start = || *peer.borrow_mut() = Some(start_peer(&spec, spawn_peer));
            let mine = match payload {
                Payload::WheelOdometry => {
                    iox2_event_ping_pong::<WheelOdometry>(&bus, true, touch, counts, &start)
                }
                Payload::LaserScan => {
                    iox2_event_ping_pong::<LaserScan>(&bus, true, touch, counts, &start)
                }
                Payload::Path => {
                    iox2_event_ping_pong::<PathSample>(&bus, true, touch, counts, &start)
                }
            };
            let mine = mine?;
            let peer = peer
                .into_inner()
                .ok_or_else(|| BenchError::Failed("the peer process was not started"))??;
            let theirs = finish_peer(peer, &spec);
            drop(bus);
            let _ = agv_ipc::cleanup_domain(Some(&tag));
            (mine, theirs?)
        }
        Transport::Uds => {
            let path = std::env::temp_dir().join(format!("{tag}.sock"));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path).map_err(BenchError::from)?;
            spec.rendezvous = path.display().to_string();
            let peer = start_peer(&spec, spawn_peer)?;
            let (s, _) = listener.accept().map_err(BenchError::from)?;
            s.set_read_timeout(Some(WATCHDOG))
                .map_err(BenchError::from)?;
            let mine = ping_pong(&mut stream(s, payload, touch), counts, true);
            let theirs = finish_peer(peer, &spec);
            let _ = std::fs::remove_file(&path);
            (mine?, theirs?)
        }
        Transport::Tcp => {
            let listener = TcpListener::bind("127.0.0.1:0").map_err(BenchError::from)?;
            spec.rendezvous = listener.local_addr().map_err(BenchError::from)?.to_string();
            let peer = start_peer(&spec, spawn_peer)?;
            let (s, _) = listener.accept().map_err(BenchError::from)?;
            s.set_nodelay(true).map_err(BenchError::from)?;
            s.set_read_timeout(Some(WATCHDOG))
                .map_err(BenchError::from)?;
            let mine = ping_pong(&mut stream(s, payload, touch), counts, true);
            (mine?, finish_peer(peer, &spec)?)
        }
        Transport::Crossbeam => return Err(BenchError::Failed("crossbeam runs in one process")),
    };
    Ok(counts.keep(mine, theirs))
}

fn remove_shm(name: &str) {
    let _ = std::fs::remove_file(Path::new("/dev/shm").join(name));
}

/// The peer side: sets up its end of `spec`'s transport, prints `READY`, answers every
/// message, and writes its samples to `spec.samples_out`.
pub fn run_peer(spec: &PeerSpec) -> Result<(), BenchError> {
    pin(spec.cpu)?;
    // The peer only answers: the initiator paces.
    let counts = Counts {
        warmup: spec.warmup,
        iterations: spec.iterations,
        pace: None,
    };
    let ready = || {
        println!("READY");
        let _ = std::io::stdout().flush();
    };
    let samples = match spec.transport {
        Transport::Floor => {
            let mut link = Floor::new(floor_shm(&spec.rendezvous, false)?, false)?;
            ready();
            ping_pong(&mut link, counts, false)?
        }
        Transport::Iox2Poll => {
            let bus = Bus::open_in("bench-b", Some(&spec.rendezvous)).map_err(BenchError::from)?;
            let mut link: Box<dyn Link> = match spec.payload {
                Payload::WheelOdometry => {
                    Box::new(Iox2::<WheelOdometry>::new(&bus, false, spec.touch)?)
                }
                Payload::LaserScan => Box::new(Iox2::<LaserScan>::new(&bus, false, spec.touch)?),
                Payload::Path => Box::new(Iox2::<PathSample>::new(&bus, false, spec.touch)?),
            };
            ready();
            ping_pong(link.as_mut(), counts, false)?
        }
        Transport::Iox2Event => {
            let bus = Bus::open_in("bench-b", Some(&spec.rendezvous)).map_err(BenchError::from)?;
            let t = spec.touch;
            match spec.payload {
                Payload::WheelOdometry => {
                    iox2_event_ping_pong::<WheelOdometry>(&bus, false, t, counts, &ready)?
                }
                Payload::LaserScan => {
                    iox2_event_ping_pong::<LaserScan>(&bus, false, t, counts, &ready)?
                }
                Payload::Path => {
                    iox2_event_ping_pong::<PathSample>(&bus, false, t, counts, &ready)?
                }
            }
        }
        Transport::Uds => {
            let s = UnixStream::connect(&spec.rendezvous).map_err(BenchError::from)?;
            s.set_read_timeout(Some(WATCHDOG))
                .map_err(BenchError::from)?;
            ready();
            ping_pong(&mut stream(s, spec.payload, spec.touch), counts, false)?
        }
        Transport::Tcp => {
            let s = TcpStream::connect(&spec.rendezvous).map_err(BenchError::from)?;
            s.set_nodelay(true).map_err(BenchError::from)?;
            s.set_read_timeout(Some(WATCHDOG))
                .map_err(BenchError::from)?;
            ready();
            ping_pong(&mut stream(s, spec.payload, spec.touch), counts, false)?
        }
        Transport::Crossbeam => return Err(BenchError::Failed("crossbeam runs in one process")),
    };
    let bytes: Vec<u8> = samples.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&spec.samples_out, bytes).map_err(BenchError::from)
}

// ---- crossbeam: two threads of one process ----

fn crossbeam(payload: Payload, touch: Touch, opts: &Options) -> Result<Vec<u64>, BenchError> {
    match payload {
        Payload::WheelOdometry => crossbeam_typed::<WheelOdometry>(touch, opts),
        Payload::LaserScan => crossbeam_typed::<LaserScan>(touch, opts),
        Payload::Path => crossbeam_typed::<PathSample>(touch, opts),
    }
}

fn crossbeam_typed<T: Topic + Send>(touch: Touch, opts: &Options) -> Result<Vec<u64>, BenchError> {
    use crossbeam_channel::{Receiver, Sender, bounded};
    struct Chan<T> {
        tx: Sender<Box<T>>,
        rx: Receiver<Box<T>>,
        spare: Option<Box<T>>,
        touch: Touch,
    }
    impl<T: Topic> Link for Chan<T> {
        fn send(&mut self, seq: u64) -> Result<(), BenchError> {
            let mut m = self.spare.take().unwrap_or_default();
            // Copy the whole sample, as the other transports move all its bytes.
            *m = T::default();
            let h = m.header_mut();
            h.origin_ns = seq + 1;
            h.stamp_ns = monotonic_ns();
            self.tx
                .send(m)
                .map_err(|_| BenchError::Failed("crossbeam: peer thread gone"))
        }
        fn recv(&mut self) -> Result<(u64, u64), BenchError> {
            let m = self
                .rx
                .recv_timeout(WATCHDOG)
                .map_err(|_| BenchError::Failed("crossbeam: no message within the watchdog"))?;
            touch_bytes(self.touch, sample_bytes::<T>(&m));
            let latency = latency_since(m.header().stamp_ns);
            let seq = m.header().origin_ns - 1;
            self.spare = Some(m);
            Ok((seq, latency))
        }
    }
    let (a_tx, b_rx) = bounded::<Box<T>>(1);
    let (b_tx, a_rx) = bounded::<Box<T>>(1);
    let counts = Counts::of(opts);
    let cpu_b = opts.cpu_b;
    let peer = std::thread::spawn(move || -> Result<Vec<u64>, BenchError> {
        pin(cpu_b)?;
        let mut link = Chan {
            tx: b_tx,
            rx: b_rx,
            spare: None,
            touch,
        };
        ping_pong(&mut link, counts, false)
    });
    let mut link = Chan {
        tx: a_tx,
        rx: a_rx,
        spare: None,
        touch,
    };
    let mine = ping_pong(&mut link, counts, true);
    drop(link);
    let theirs = peer
        .join()
        .map_err(|_| BenchError::Failed("crossbeam: peer thread panicked"))??;
    Ok(counts.keep(mine?, theirs))
}

#[cfg(test)]
mod test {
    use super::*;

    fn fig(transport: &'static str, payload: &'static str, p50_ns: u64) -> Figure<'static> {
        Figure {
            transport,
            payload,
            touch: "checksum",
            samples: 100,
            p50_ns,
        }
    }

    fn good() -> Vec<Figure<'static>> {
        let header = |f: Figure<'static>| Figure {
            touch: "header",
            ..f
        };
        vec![
            fig("floor", "Path", 40),
            fig("iceoryx2-poll", "Path", 300),
            fig("iceoryx2-event", "Path", 40_000),
            fig("uds", "Path", 36_000),
            fig("floor", "LaserScan", 170),
            fig("iceoryx2-poll", "LaserScan", 440),
            fig("uds", "LaserScan", 32_000),
            header(fig("floor", "LaserScan", 30)),
            header(fig("iceoryx2-poll", "LaserScan", 400)),
            header(fig("uds", "LaserScan", 9_000)),
        ]
    }

    #[test]
    fn plausible_figures_pass() {
        assert_eq!(check_plausible(&good()), Ok(()));
    }

    #[test]
    fn all_zero_figures_fail() {
        let zero: Vec<_> = good()
            .into_iter()
            .map(|f| Figure { p50_ns: 0, ..f })
            .collect();
        assert_eq!(
            check_plausible(&zero).map_err(|e| e.to_string()),
            Err("floor Path checksum: p50 is 0 ns (no latency was measured)".into())
        );
        let empty: Vec<_> = good()
            .into_iter()
            .map(|f| Figure { samples: 0, ..f })
            .collect();
        assert_eq!(
            check_plausible(&empty).map_err(|e| e.to_string()),
            Err("floor Path checksum: no samples".into())
        );
        assert_eq!(check_plausible(&[]), Err(Implausible::NoResults));
    }

    #[test]
    fn inverted_figures_fail() {
        let mut v = good();
        v[0].p50_ns = 300; // the floor as slow as iceoryx2
        assert_eq!(
            check_plausible(&v).map_err(|e| e.to_string()),
            Err("Path checksum: floor p50 300 ns is not below iceoryx2-poll p50 300 ns".into())
        );
        let mut v = good();
        v[8].p50_ns = 40_000; // iceoryx2 slower than the socket, reading the header only
        assert_eq!(
            check_plausible(&v).map_err(|e| e.to_string()),
            Err("LaserScan header: iceoryx2-poll p50 40000 ns is not below uds p50 9000 ns".into())
        );
        // Checksumming every byte, the pass dominates both: their order is not judged.
        let mut v = good();
        v[5].p50_ns = 40_000;
        assert_eq!(check_plausible(&v), Ok(()));
        let mut v = good();
        v.remove(3);
        assert_eq!(
            check_plausible(&v).map_err(|e| e.to_string()),
            Err("Path checksum: no uds result".into())
        );
    }

    #[test]
    fn the_checksum_reads_every_byte() {
        assert_eq!(checksum(&[]), 0);
        assert_eq!(checksum(&[1, 0, 0, 0, 0, 0, 0, 0, 2]), 3);
        let mut b = vec![0u8; 32 * 1024 + 3];
        let base = checksum(&b);
        for i in [0, 4097, b.len() - 1] {
            b[i] = 1;
            assert_ne!(checksum(&b), base, "byte {i} not read");
            b[i] = 0;
        }
    }
}
