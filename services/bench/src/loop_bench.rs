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
//! SYNC jitter is the deviation of the intervals between consecutive SYNCs (odometry origins)
//! from the control period. The laser path: scan received -> LandmarkMap published, and scan
//! received -> Path published for replans the scan caused.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use agv_ipc_types::ipc::{Bus, Subscriber, shutdown_requested};
use agv_ipc_types::{
    CommandReceipt, LandmarkMap, LaserScan, Path, PoseEstimate, WheelCommand, WheelOdometry,
};
use serde::Serialize;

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
    /// |interval between SYNCs - period|.
    pub sync_jitter: Hop,
    /// The laser path.
    pub laser: Vec<Hop>,
    /// Samples lost to queue overflow on the bench's own subscriptions (0: nothing missed).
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
    pub fn new(bus: &Bus) -> Result<Self, String> {
        let e = |e: agv_ipc_types::ipc::IpcError| e.to_string();
        Ok(Self {
            odom: bus.subscriber().map_err(e)?,
            pose: bus.subscriber().map_err(e)?,
            cmd: bus.subscriber().map_err(e)?,
            receipt: bus.subscriber().map_err(e)?,
            scan: bus.subscriber().map_err(e)?,
            map: bus.subscriber().map_err(e)?,
            path: bus.subscriber().map_err(e)?,
        })
    }

    fn poll(&self, c: &mut Collected) {
        while let Ok(Some(s)) = self.odom.try_recv() {
            c.sync_ns.push(s.header.origin_ns);
            c.odom.insert(s.header.origin_ns, s.header.stamp_ns);
        }
        while let Ok(Some(s)) = self.pose.try_recv() {
            c.pose.insert(s.header.origin_ns, s.header.stamp_ns);
        }
        while let Ok(Some(s)) = self.cmd.try_recv() {
            c.cmd_stamp.insert(s.header.stamp_ns, s.header.origin_ns);
        }
        while let Ok(Some(s)) = self.receipt.try_recv() {
            c.receipts
                .push((s.header.origin_ns, s.command_stamp_ns, s.received_ns));
        }
        while let Ok(Some(s)) = self.scan.try_recv() {
            c.scans.insert(s.header.origin_ns, s.header.stamp_ns);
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
    }
}

fn hop(name: &str, mut v: Vec<u64>) -> Hop {
    Hop {
        name: name.to_string(),
        latency: percentiles(&mut v),
    }
}

/// Measures for `duration` while the process set runs (the caller started it), with the
/// control period `period_s`. `started` runs once the measurement runs (the caller sends
/// its goal there, so that the replans it causes fall inside the window).
pub fn measure(
    probes: &Probes,
    duration: Duration,
    period_s: f64,
    load: bool,
    started: impl FnOnce(),
) -> LoopReport {
    let mut c = Collected::default();
    let start = Instant::now();
    probes.poll(&mut c);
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
    let period_ns = (period_s * 1e9) as i64;
    let mut sync = c.sync_ns.clone();
    sync.sort_unstable();
    sync.dedup();
    let jitter: Vec<u64> = sync
        .windows(2)
        .map(|w| ((w[1] - w[0]) as i64 - period_ns).unsigned_abs())
        .collect();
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
        laser: vec![
            hop("scan->landmark_map", maps),
            hop("scan->path (replans)", paths),
        ],
        lost: probes.lost(),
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
        "control loop, {:.1} s{}, samples lost to the bench's queues: {}\n{:<26} {:>8} {:>9} {:>9} {:>9} {:>9} {:>10}\n",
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
    for h in r
        .hops
        .iter()
        .chain([&r.chain, &r.sync_jitter])
        .chain(&r.laser)
    {
        let l = &h.latency;
        s.push_str(&format!(
            "{:<26} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1}\n",
            h.name,
            l.samples,
            us(l.p50_ns),
            us(l.p90_ns),
            us(l.p99_ns),
            us(l.p999_ns),
            us(l.max_ns)
        ));
    }
    s
}
