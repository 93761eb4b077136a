//! estimator: the EKF-SLAM of the vehicle as a process, a thin loop around
//! [`agv_estimator::Node`] (whose documentation gives every rule).
//!
//! One WaitSet waits on WheelOdometry (with the node's odometry deadline), LaserScan,
//! InitialPose and, only when `estimator.fuse_nav200` or `estimator.initialise_from_nav200`
//! is set, NavPose. Before a scan, a fix or a given pose is handled the queued odometry is,
//! so that the filter is as recent as it can be. The node's outputs are published as they
//! come, its events logged after each wake; a summary every 30 s.
//!
//! The checkpoint (`estimator.checkpoint_path`, empty: [`checkpoint::default_path`] of the
//! IPC domain) is read once at the start ([`Node::start`] judges it). After a wake, when the
//! node gives one ([`Node::checkpoint`], at most every `estimator.checkpoint_period_s`), it
//! goes to the writer thread ([`agv_estimator::CheckpointWriter`]): a slow disk never delays a
//! pose.
//!
//! The landmark map (`estimator.map_file`, [`agv_estimator::map`]) is read once at the start
//! (unreadable or malformed: a configuration error, exit 2); on a clean stop the confirmed
//! landmarks are written to `estimator.save_map_file` (atomically: a temporary file renamed).
//! Each `on_scan` call is timed (monotonic clock) for the summary lines.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use agv_estimator::checkpoint::{self, Identity, Loaded};
use agv_estimator::{CheckpointWriter, Found, LoopCounters, Node, NodeParams};
use agv_ipc::clock::monotonic_ns;
use agv_ipc::{
    Bus, DOMAIN_ENV, IpcError, Subscriber, Topic, WaitOutcome, WaitSet, WaitStrategy, Wake,
    shutdown_requested,
};
use agv_ipc_types::{InitialPose, LandmarkMap, LaserScan, NavPose, PoseEstimate, WheelOdometry};
use clap::Parser;
use tracing::{debug, error, info};

/// The EKF-SLAM estimator.
#[derive(Debug, Parser)]
#[command(name = "estimator", version, about)]
struct Args {
    /// The vehicle configuration (`[vehicle]`, `[control]`, `[estimator]` and `[start]` are
    /// used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// Busy-poll for new samples up to this many µs before sleeping (0: always sleep).
    /// Spinning saves the CPU's wake-up latency at the price of CPU time.
    #[arg(long, default_value_t = 0)]
    spin_us: u64,
    /// Latency mode: spin from this many µs before the next odometry/pose is due (one SYNC
    /// period after the last) until it comes or twice that passed, sleep otherwise (0: off;
    /// overrides `--spin-us`). Costs about 2 x N µs per period of a CPU.
    #[arg(long, default_value_t = 0)]
    spin_window_us: u64,
}

/// Period of the info-level summary.
const SUMMARY_PERIOD: Duration = Duration::from_secs(30);

/// Calls `on` for every queued sample of `sub`; counts a receive error (the loop stops at it).
fn each<T: Topic>(
    sub: &Subscriber<T>,
    io: &mut LoopCounters,
    mut on: impl FnMut(&T, &mut LoopCounters),
) {
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => on(&s, io),
            Ok(None) => return,
            Err(e) => {
                debug!(%e, "receive failed");
                io.receive_errors += 1;
                return;
            }
        }
    }
}

/// Counts a publication in `published` or, failed, in `io.publish_errors`.
fn count(r: Result<usize, IpcError>, published: &mut u64, errors: &mut u64) {
    match r {
        Ok(_) => *published += 1,
        Err(e) => {
            *errors += 1;
            debug!(%e, "sample not published");
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("estimator");
    let config = match agv_runtime::load_config(&args.config, "estimator") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let domain = std::env::var(DOMAIN_ENV).ok().filter(|d| !d.is_empty());
    let ckpt_path = match config.estimator.checkpoint_path.as_str() {
        "" => checkpoint::default_path(domain.as_deref()),
        p => PathBuf::from(p),
    };
    let identity = Identity {
        domain: domain.unwrap_or_default(),
        boot_id: checkpoint::boot_id(),
        wheel_radius_m: config.vehicle.wheel_radius_m,
        half_track_m: config.vehicle.half_track_m,
    };
    let loaded = checkpoint::load(&ckpt_path);
    let unreadable;
    let found = match &loaded {
        Loaded::Missing => Found::Missing,
        Loaded::Unreadable(e) => {
            unreadable = e.to_string();
            Found::Unreadable(&unreadable)
        }
        Loaded::Bytes(b) => Found::Bytes(b),
    };
    let map = match config.estimator.map_file.as_str() {
        "" => None,
        path => match agv_estimator::map::read_map_file(path.as_ref()) {
            Ok(m) => Some(m),
            Err(e) => {
                let cfg = args.config.display();
                eprintln!("estimator: configuration error: {cfg}: estimator.map_file: {path}: {e}");
                return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
            }
        },
    };
    let params = NodeParams::from_config(&config);
    let (mut node, start) = match Node::start(params, identity, monotonic_ns(), found) {
        Ok(n) => n,
        Err(e) => {
            let path = args.config.display();
            eprintln!("estimator: configuration error: {path}: estimator: {e}");
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    drop(loaded);
    if let Some(map) = &map {
        if let Err(e) = node.set_map(map) {
            let (cfg, path) = (args.config.display(), &config.estimator.map_file);
            eprintln!("estimator: configuration error: {cfg}: estimator.map_file: {path}: {e}");
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
        info!(
            map_file = %config.estimator.map_file,
            landmarks = map.len(),
            localize = params.ekf.localize,
            "landmark map loaded"
        );
    }
    start.log(&ckpt_path);
    let save_map = PathBuf::from(&config.estimator.save_map_file);
    match run(&args, node, &ckpt_path, &save_map) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            error!(%e, "estimator failed");
            ExitCode::from(1)
        }
    }
}

/// The loop: until SIGTERM/SIGINT, or an IPC error.
fn run(
    args: &Args,
    mut node: Node,
    ckpt_path: &std::path::Path,
    save_map: &std::path::Path,
) -> Result<(), IpcError> {
    let params = *node.params();
    let bus = Bus::open("estimator")?;
    let poses = bus.publisher::<PoseEstimate>()?;
    let maps = bus.publisher::<LandmarkMap>()?;
    let odometry = bus.subscriber::<WheelOdometry>()?;
    let scans = bus.subscriber::<LaserScan>()?;
    let given = bus.subscriber::<InitialPose>()?;
    // NavPose is only a reference unless fusion or a start from it is configured: then it
    // is not even read.
    let nav = params
        .reads_nav200()
        .then(|| bus.subscriber::<NavPose>())
        .transpose()?;
    let mut writer = CheckpointWriter::start(ckpt_path);
    let deadline = Duration::from_secs_f64(params.odometry_deadline_s);
    let strategy = match (args.spin_window_us, args.spin_us) {
        (0, 0) => WaitStrategy::Block,
        (0, us) => WaitStrategy::SpinThenBlock(Duration::from_micros(us)),
        (lead, _) => WaitStrategy::SpinWindow {
            period: Duration::from_secs_f64(params.control_period_s),
            lead: Duration::from_micros(lead),
        },
    };
    let ws = WaitSet::new()?;
    let mut sel = ws.selector(strategy);
    let odom_id = sel.attach(&odometry, Some(deadline))?;
    let scan_id = sel.attach(&scans, None)?;
    let given_id = sel.attach(&given, None)?;
    let nav_id = nav.as_ref().map(|n| sel.attach(n, None)).transpose()?;
    info!(
        has_pose = node.has_pose(),
        fuse_nav200 = params.fuse_nav200,
        initialise_from_nav200 = params.initialise_from_nav200,
        odometry_deadline_ms = params.odometry_deadline_s * 1e3,
        checkpoint = %ckpt_path.display(),
        checkpoint_period_s = params.checkpoint_period_s,
        "estimator started"
    );
    let mut io = LoopCounters::default();
    let drain_odometry = |node: &mut Node, io: &mut LoopCounters| {
        each(&odometry, io, |o, io| {
            let p = node.on_odometry(monotonic_ns(), o);
            count(poses.publish(&p), &mut io.poses, &mut io.publish_errors);
        });
    };
    let mut last_summary = Instant::now();
    while !shutdown_requested() {
        let outcome = sel.wait(Duration::from_millis(500), |wake| match wake {
            Wake::Data(id) if id == odom_id => drain_odometry(&mut node, &mut io),
            Wake::Data(id) if id == scan_id => {
                drain_odometry(&mut node, &mut io);
                each(&scans, &mut io, |s, io| {
                    let t0 = monotonic_ns();
                    let update = node.on_scan(s);
                    io.time_scan(monotonic_ns().saturating_sub(t0));
                    if let Some(u) = update {
                        let r = maps.publish_with(|m| node.write_map(&u, m));
                        count(r, &mut io.maps, &mut io.publish_errors);
                    }
                });
            }
            Wake::Data(id) if Some(id) == nav_id => {
                drain_odometry(&mut node, &mut io);
                if let Some(nav) = &nav {
                    each(nav, &mut io, |n, _| _ = node.on_nav_pose(n));
                }
            }
            Wake::Data(id) if id == given_id => {
                drain_odometry(&mut node, &mut io);
                each(&given, &mut io, |p, _| _ = node.on_initial_pose(p));
            }
            Wake::Missed(id) if id == odom_id => {
                let p = node.on_missed_odometry(monotonic_ns());
                count(poses.publish(&p), &mut io.poses, &mut io.publish_errors);
            }
            _ => {}
        });
        writer.collect(&mut node, &mut io);
        writer.offer(&mut node, monotonic_ns());
        node.drain_events().for_each(|e| e.log());
        (io.lost_odometry, io.lost_scans) = (odometry.lost(), scans.lost());
        if matches!(outcome?, WaitOutcome::Shutdown) {
            break;
        }
        if last_summary.elapsed() >= SUMMARY_PERIOD {
            last_summary = Instant::now();
            node.log_summary(&io);
        }
    }
    writer.finish(&mut node, &mut io);
    if !save_map.as_os_str().is_empty() {
        save(&node, save_map);
    }
    node.log_stopped(&io);
    Ok(())
}

/// Writes the node's confirmed landmarks to `path` (a temporary file renamed over it).
fn save(node: &Node, path: &std::path::Path) {
    let map = node.map();
    let text = agv_estimator::write_map(
        &map,
        "landmark map of the estimator (EKF-SLAM), written on a clean stop",
    );
    let tmp = checkpoint::temporary_path(path);
    match checkpoint::store(path, &tmp, text.as_bytes()) {
        Ok(()) => info!(path = %path.display(), landmarks = map.len(), "landmark map saved"),
        Err(e) => error!(path = %path.display(), %e, "landmark map not saved"),
    }
}
