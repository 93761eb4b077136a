//! `agv bench loop`: the latency of the running control loop, from the stamps every sample
//! carries. It reports; it asserts nothing.
//!
//! Every sample's header holds `stamp_ns` (when it was published) and `origin_ns` (the sensor
//! sample at the head of its chain), all on `CLOCK_MONOTONIC`, so the hops are differences of
//! stamps of samples that share an origin:
//!
//! | hop | from | to |
//! |---|---|---|
//! | `sync->odometry` | SYNC sent (odometry `origin_ns`) | WheelOdometry published (both TPDOs in) |
//! | `can-driver->estimator` | WheelOdometry published | PoseEstimate published |
//! | `estimator->controller` | PoseEstimate published | WheelCommand published |
//! | `controller->can-driver` | WheelCommand published | taken by can-driver (CommandReceipt) |
//! | chain | SYNC sent | WheelCommand taken by can-driver |
//!
//! SYNC jitter is the deviation of the intervals between consecutive SYNCs from the control
//! period, seen from two sides:
//!
//! - sent: the odometry's `origin_ns`, which can-driver stamps for the SYNC it sent;
//! - on the bus (user-space CAN bus only, see [`SyncProbe`]): the SYNC frame's own publish
//!   stamp on the bus, and its arrival at another participant (this benchmark, woken by the
//!   bus's event as a drive process is), with the latency between the two.
//!
//! On SocketCAN (`vcan0`, `can0`) the bus side comes from the kernel's receive timestamps of a
//! `candump -L` recording instead: [`crate::sync_log`] (`agv bench sync-jitter FILE`).
//!
//! The laser path: scan received -> LandmarkMap published, and scan received -> Path
//! published for replans the scan caused.
//!
//! Only what happens inside the window counts: samples queued before it (the start-up of the
//! process set) are discarded, and so are the losses counted before it. A sample republished
//! with the same origin (the estimator holding its pose on a missed deadline) keeps the stamp
//! of its first publication.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, IpcError, Subscriber, WaitSet, WaitStrategy, Wake, shutdown_requested};
use agv_ipc_types::{
    LandmarkMap, LaserScan, Path, PoseEstimate, WheelCommand, WheelOdometry, bench::CommandReceipt,
    rig::CanBusFrame,
};
use serde::Serialize;

pub use crate::error::SyncProbeError;
use crate::stats::{Percentiles, percentiles};

/// One line of the report.
#[derive(Debug, Clone, Serialize)]
pub struct Hop {
    /// What was measured.
    pub name: String,
    /// Its percentiles.
    #[serde(flatten)]
    pub latency: Percentiles,
}

/// `agv bench loop --json`.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// Seconds measured.
    pub duration_s: f64,
    /// Whether the CPU and memory stressor ran.
    pub load: bool,
    /// The hops of the control chain.
    pub hops: Vec<Hop>,
    /// SYNC to WheelCommand at can-driver.
    pub chain: Hop,
    /// |interval between SYNCs - period|, from the odometry origins (the SYNC as sent).
    pub sync_jitter: Hop,
    /// The SYNC frames on the user-space CAN bus; `None` when not measured (see
    /// `sync_bus_note`).
    pub sync_bus: Option<SyncBus>,
    /// Why `sync_bus` is missing, or empty.
    pub sync_bus_note: String,
    /// The laser path.
    pub laser: Vec<Hop>,
    /// Samples lost to queue overflow on the bench's own subscriptions (every topic it reads)
    /// inside the window (0: nothing missed).
    pub lost: u64,
}

/// The SYNC frames as the user-space CAN bus carried them.
#[derive(Debug, Clone, Serialize)]
pub struct SyncBus {
    /// |interval - period| of the frames' publish stamps (written to the bus).
    pub jitter_sent: Hop,
    /// |interval - period| of the frames' arrivals at the benchmark's bus endpoint.
    pub jitter_arrival: Hop,
    /// Publish stamp -> arrival at the benchmark's endpoint.
    pub latency: Hop,
    /// CAN frames the benchmark's endpoint lost to its queue.
    pub lost: u64,
}

/// Stamps collected from the topics.
#[derive(Default)]
struct Collected {
    sync_ns: Vec<u64>,
    odom: HashMap<u64, u64>,
    pose: HashMap<u64, u64>,
    cmd_stamp: HashMap<u64, u64>,
    receipts: Vec<(u64, u64, u64)>,
    scans: HashMap<u64, u64>,
    maps: Vec<(u64, u64)>,
    paths: Vec<(u64, u64)>,
}

/// The subscriptions the measurement reads.
pub struct Probes {
    odom: Subscriber<WheelOdometry>,
    pose: Subscriber<PoseEstimate>,
    cmd: Subscriber<WheelCommand>,
    receipt: Subscriber<CommandReceipt>,
    scan: Subscriber<LaserScan>,
    map: Subscriber<LandmarkMap>,
    path: Subscriber<Path>,
}

impl Probes {
    /// Subscribes on `bus`.
    pub fn new(bus: &Bus) -> Result<Self, IpcError> {
        Ok(Self {
            odom: bus.polling_subscriber()?,
            pose: bus.polling_subscriber()?,
            cmd: bus.polling_subscriber()?,
            receipt: bus.polling_subscriber()?,
            scan: bus.polling_subscriber()?,
            map: bus.polling_subscriber()?,
            path: bus.polling_subscriber()?,
        })
    }

    /// Drops everything queued (what arrived before the window).
    fn discard(&self) {
        while let Ok(Some(_)) = self.odom.try_recv() {}
        while let Ok(Some(_)) = self.pose.try_recv() {}
        while let Ok(Some(_)) = self.cmd.try_recv() {}
        while let Ok(Some(_)) = self.receipt.try_recv() {}
        while let Ok(Some(_)) = self.scan.try_recv() {}
        while let Ok(Some(_)) = self.map.try_recv() {}
        while let Ok(Some(_)) = self.path.try_recv() {}
    }

    fn poll(&self, c: &mut Collected) {
        // A stamp is that of the first sample with its key: a republication (the estimator's
        // held pose on a missed deadline carries the same origin) is not a new hop.
        let first = |m: &mut HashMap<u64, u64>, k: u64, v: u64| {
            if let Entry::Vacant(e) = m.entry(k) {
                e.insert(v);
            }
        };
        while let Ok(Some(s)) = self.odom.try_recv() {
            c.sync_ns.push(s.header.origin_ns);
            first(&mut c.odom, s.header.origin_ns, s.header.stamp_ns);
        }
        while let Ok(Some(s)) = self.pose.try_recv() {
            first(&mut c.pose, s.header.origin_ns, s.header.stamp_ns);
        }
        while let Ok(Some(s)) = self.cmd.try_recv() {
            first(&mut c.cmd_stamp, s.header.stamp_ns, s.header.origin_ns);
        }
        while let Ok(Some(s)) = self.receipt.try_recv() {
            c.receipts
                .push((s.header.origin_ns, s.command_stamp_ns, s.received_ns));
        }
        while let Ok(Some(s)) = self.scan.try_recv() {
            first(&mut c.scans, s.header.origin_ns, s.header.stamp_ns);
        }
        while let Ok(Some(s)) = self.map.try_recv() {
            c.maps.push((s.header.origin_ns, s.header.stamp_ns));
        }
        while let Ok(Some(s)) = self.path.try_recv() {
            c.paths.push((s.header.origin_ns, s.header.stamp_ns));
        }
    }

    fn lost(&self) -> u64 {
        self.odom.lost()
            + self.pose.lost()
            + self.cmd.lost()
            + self.receipt.lost()
            + self.scan.lost()
            + self.map.lost()
            + self.path.lost()
    }
}

/// |interval - period| of consecutive `stamps` (sorted and deduplicated here).
fn interval_jitter(mut stamps: Vec<u64>, period_ns: u64) -> Vec<u64> {
    stamps.sort_unstable();
    stamps.dedup();
    stamps
        .windows(2)
        .map(|w| (w[1] - w[0]).abs_diff(period_ns))
        .collect()
}

/// The CAN id word of a SYNC frame (COB-ID 0x080, standard id, no flags).
const SYNC_ID_WORD: u32 = 0x080;

/// What the [`SyncProbe`]'s thread recorded.
struct SyncRecord {
    /// (publish stamp, arrival) of each SYNC frame, ns.
    frames: Vec<(u64, u64)>,
    lost: u64,
}

/// A participant on a user-space CAN bus (`user:NAME`, CAN over iceoryx2) that stamps each
/// SYNC frame (COB-ID 0x080) when it arrives: a thread of its own blocks in a WaitSet on the
/// bus's event, as a drive process does, and reads `CLOCK_MONOTONIC` when it holds the
/// frame. Its recording grows within the capacity given at start (no allocation while it
/// runs, unless more SYNCs come than that). As one more receiver of the bus, it adds one
/// notification per frame to the publisher's work.
pub struct SyncProbe {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<SyncRecord, IpcError>>>,
}

impl SyncProbe {
    /// Joins bus `name` in `domain` and starts recording, room for `capacity` SYNCs.
    pub fn start(
        domain: Option<&str>,
        name: &str,
        capacity: usize,
    ) -> Result<Self, SyncProbeError> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), IpcError>>();
        let (domain, bus_name) = (domain.map(str::to_string), name.to_string());
        let stop_t = stop.clone();
        let thread = std::thread::Builder::new()
            .name("sync-probe".into())
            .spawn(move || -> Result<SyncRecord, IpcError> {
                let opened = (|| {
                    let bus = Bus::open_in("agv-bench-sync", domain.as_deref())?;
                    let sub = bus.subscriber_at::<CanBusFrame>(&bus_name)?;
                    let ws = WaitSet::new()?;
                    Ok::<_, IpcError>((bus, sub, ws))
                })();
                let (_bus, sub, ws) = match opened {
                    Ok(o) => o,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.clone()));
                        return Err(e);
                    }
                };
                let mut sel = ws.selector(WaitStrategy::Block);
                let id = sel.attach(&sub, None)?;
                let mut frames = Vec::with_capacity(capacity);
                let _ = ready_tx.send(Ok(()));
                while !stop_t.load(Ordering::Relaxed) {
                    sel.wait(Duration::from_millis(50), |w| {
                        if w != Wake::Data(id) {
                            return;
                        }
                        while let Ok(Some(f)) = sub.try_recv() {
                            let arrival = monotonic_ns();
                            if f.id_word == SYNC_ID_WORD {
                                frames.push((f.header.stamp_ns, arrival));
                            }
                        }
                    })?;
                }
                Ok(SyncRecord {
                    frames,
                    lost: sub.lost(),
                })
            })
            .map_err(SyncProbeError::Spawn)?;
        match ready_rx.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok(())) => Ok(Self {
                stop,
                thread: Some(thread),
            }),
            Ok(Err(source)) => Err(SyncProbeError::Join {
                bus: name.to_string(),
                source,
            }),
            Err(_) => {
                stop.store(true, Ordering::Relaxed);
                Err(SyncProbeError::NotStarted)
            }
        }
    }

    fn finish(mut self) -> Result<SyncRecord, SyncProbeError> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r.map_err(SyncProbeError::Wait),
            Some(Err(_)) => Err(SyncProbeError::Panicked),
            None => Err(SyncProbeError::Finished),
        }
    }
}

impl Drop for SyncProbe {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn hop(name: &str, v: Vec<u64>) -> Hop {
    Hop {
        name: name.to_string(),
        latency: percentiles(&v),
    }
}

/// Where the SYNC frames are measured on the bus: a started [`SyncProbe`], or why not.
pub enum SyncSource {
    /// The user-space bus, by this probe.
    Probe(SyncProbe),
    /// Not measured, for this reason (shown in the report).
    NotMeasured(String),
}

/// Measures for `duration` while the process set runs (the caller started it), with the
/// control period `period_s`. `started` runs once the measurement runs (the caller sends
/// its goal there, so that the replans it causes fall inside the window). What was queued
/// before the window is discarded; SYNC arrivals before it are not counted either.
pub fn measure(
    probes: &Probes,
    sync: SyncSource,
    duration: Duration,
    period_s: f64,
    load: bool,
    started: impl FnOnce(),
) -> LoopReport {
    let mut c = Collected::default();
    let start = Instant::now();
    probes.discard();
    let lost_before = probes.lost();
    let window_ns = monotonic_ns();
    started();
    while start.elapsed() < duration && !shutdown_requested() {
        probes.poll(&mut c);
        std::thread::sleep(Duration::from_millis(1));
    }
    probes.poll(&mut c);
    let d = |a: u64, b: u64| b.saturating_sub(a);
    let mut sync_odom = Vec::new();
    let mut odom_pose = Vec::new();
    for (&origin, &odom) in &c.odom {
        sync_odom.push(d(origin, odom));
        if let Some(&pose) = c.pose.get(&origin) {
            odom_pose.push(d(odom, pose));
        }
    }
    let mut pose_cmd = Vec::new();
    for (&cmd_stamp, &origin) in &c.cmd_stamp {
        if let Some(&pose) = c.pose.get(&origin) {
            pose_cmd.push(d(pose, cmd_stamp));
        }
    }
    let mut cmd_recv = Vec::new();
    let mut chain = Vec::new();
    for &(origin, cmd_stamp, received) in &c.receipts {
        cmd_recv.push(d(cmd_stamp, received));
        chain.push(d(origin, received));
    }
    let period_ns = (period_s * 1e9) as u64;
    let jitter = interval_jitter(c.sync_ns.clone(), period_ns);
    let (sync_bus, sync_bus_note) = match sync {
        SyncSource::Probe(p) => match p.finish() {
            Ok(r) => {
                let frames: Vec<(u64, u64)> = r
                    .frames
                    .into_iter()
                    .filter(|&(sent, _)| sent >= window_ns)
                    .collect();
                let note = if frames.is_empty() {
                    "no SYNC frame on the bus".to_string()
                } else {
                    String::new()
                };
                (
                    Some(SyncBus {
                        jitter_sent: hop(
                            "sync_jitter (bus, sent)",
                            interval_jitter(frames.iter().map(|f| f.0).collect(), period_ns),
                        ),
                        jitter_arrival: hop(
                            "sync_jitter (bus, arrival)",
                            interval_jitter(frames.iter().map(|f| f.1).collect(), period_ns),
                        ),
                        latency: hop(
                            "sync sent->arrival (bus)",
                            frames.iter().map(|&(s, a)| a.saturating_sub(s)).collect(),
                        ),
                        lost: r.lost,
                    }),
                    note,
                )
            }
            Err(e) => (None, e.to_string()),
        },
        SyncSource::NotMeasured(why) => (None, why),
    };
    let maps: Vec<u64> = c
        .maps
        .iter()
        .filter(|(o, _)| c.scans.contains_key(o))
        .map(|&(o, s)| d(o, s))
        .collect();
    let paths: Vec<u64> = c
        .paths
        .iter()
        .filter(|(o, _)| c.scans.contains_key(o))
        .map(|&(o, s)| d(o, s))
        .collect();
    LoopReport {
        duration_s: start.elapsed().as_secs_f64(),
        load,
        hops: vec![
            hop("sync->odometry", sync_odom),
            hop("can-driver->estimator", odom_pose),
            hop("estimator->controller", pose_cmd),
            hop("controller->can-driver", cmd_recv),
        ],
        chain: hop("chain", chain),
        sync_jitter: hop("sync_jitter", jitter),
        sync_bus,
        sync_bus_note,
        laser: vec![
            hop("scan->landmark_map", maps),
            hop("scan->path (replans)", paths),
        ],
        lost: probes.lost() - lost_before,
    }
}

/// A CPU and memory stressor on every CPU: busy loops that also sweep a 64 MiB buffer each,
/// in child processes (`sh` busy loops) and threads of this process. Stops when dropped.
pub struct Load {
    children: Vec<std::process::Child>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    /// Starts one CPU hog process and one memory-sweeping thread per CPU.
    pub fn start() -> Self {
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        let children = (0..cpus)
            .filter_map(|_| {
                std::process::Command::new("sh")
                    .args(["-c", "while :; do :; done"])
                    .spawn()
                    .ok()
            })
            .collect();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let threads = (0..cpus)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut buf = vec![0u8; 64 << 20];
                    let mut k = 0u8;
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        for b in buf.iter_mut().step_by(64) {
                            *b = b.wrapping_add(k);
                        }
                        k = k.wrapping_add(1);
                    }
                })
            })
            .collect();
        Self {
            children,
            stop,
            threads,
        }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The report as a table.
pub fn format(r: &LoopReport) -> String {
    let us = |ns: u64| ns as f64 / 1000.0;
    let mut s = format!(
        "control loop, {:.1} s{}, samples lost to the bench's queues: {}\n{:<27} {:>8} {:>9} {:>9} {:>9} {:>9} {:>10}\n",
        r.duration_s,
        if r.load {
            " under CPU + memory load"
        } else {
            ""
        },
        r.lost,
        "hop",
        "samples",
        "p50 us",
        "p90 us",
        "p99 us",
        "p99.9 us",
        "max us"
    );
    let bus: Vec<&Hop> = r
        .sync_bus
        .iter()
        .flat_map(|b| [&b.jitter_sent, &b.jitter_arrival, &b.latency])
        .collect();
    for h in r
        .hops
        .iter()
        .chain([&r.chain, &r.sync_jitter])
        .chain(bus)
        .chain(&r.laser)
    {
        let l = &h.latency;
        s.push_str(&format!(
            "{:<27} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1}\n",
            h.name,
            l.samples,
            us(l.p50_ns),
            us(l.p90_ns),
            us(l.p99_ns),
            us(l.p999_ns),
            us(l.max_ns)
        ));
    }
    if let Some(b) = r.sync_bus.as_ref().filter(|b| b.lost > 0) {
        s.push_str(&format!(
            "CAN frames lost to the bench's bus queue: {}\n",
            b.lost
        ));
    }
    if !r.sync_bus_note.is_empty() {
        s.push_str(&format!("SYNC on the bus: {}\n", r.sync_bus_note));
    }
    s
}
