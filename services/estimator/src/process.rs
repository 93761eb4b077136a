//! The `estimator` process's loop around [`Node`]: its ports on the bus, the WaitSet's
//! dispatch, the checkpoint writer's turns, the summary and stop lines and the landmark map
//! saved on a clean stop. `src/main.rs` reads the arguments and the configuration, starts
//! the node ([`crate::startup`]) and calls [`run`].
//!
//! One WaitSet waits on WheelOdometry (with the node's odometry deadline), LaserScan,
//! InitialPose and, only when `estimator.fuse_nav200` or `estimator.initialise_from_nav200`
//! is set, NavPose. Before a scan, a fix or a given pose is handled the queued odometry is,
//! so that the filter is as recent as it can be. The node's outputs are published as they
//! come, its events logged after each wake; a summary every 30 s.
//!
//! After a wake, when the node gives a checkpoint ([`Node::checkpoint`], at most every
//! `estimator.checkpoint_period_s`), it goes to the writer thread ([`CheckpointWriter`]): a
//! slow disk never delays a pose. On a clean stop the confirmed landmarks are written to
//! `estimator.save_map_file` (atomically: a temporary file renamed), and on every
//! MapSaveRequest (`agv map save`) by a thread of its own ([`MapSaver`]), answered by a
//! MapSaveResult once written. Each `on_scan` call is timed (monotonic clock) for the
//! summary lines.

use std::path::Path;
use std::time::Duration;

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{
    Publisher, Subscriber, WaitOutcome, WaitSet, WaitStrategy, Wake, shutdown_requested,
};
use agv_ipc_types::{
    InitialPose, LandmarkMap, LaserScan, MapSaveRequest, MapSaveResult, NavPose, PoseEstimate,
    WheelOdometry,
};
use agv_runtime::stages::{Input, StageTrace, publish_staged, stamp_if, write_logged};
use agv_runtime::{
    LoopError, PortError, SummaryTimer, advertise, count_publish, drain, open_bus, subscribe,
};
use tracing::info;

use crate::{CheckpointWriter, LoopCounters, MapSaveAnswer, MapSaver, Node};

/// The process's side of the bus.
struct Ports {
    poses: Publisher<PoseEstimate>,
    maps: Publisher<LandmarkMap>,
    odometry: Subscriber<WheelOdometry>,
    scans: Subscriber<LaserScan>,
    given: Subscriber<InitialPose>,
    save_requests: Subscriber<MapSaveRequest>,
    save_results: Publisher<MapSaveResult>,
    /// Only when the node reads the NAV200 ([`crate::NodeParams::reads_nav200`]): NavPose
    /// is otherwise only a reference and not even read.
    nav: Option<Subscriber<NavPose>>,
}

impl Ports {
    fn open(reads_nav200: bool) -> Result<Self, PortError> {
        let bus = open_bus("estimator")?;
        Ok(Self {
            poses: advertise(&bus)?,
            maps: advertise(&bus)?,
            odometry: subscribe(&bus)?,
            scans: subscribe(&bus)?,
            given: subscribe(&bus)?,
            save_requests: subscribe(&bus)?,
            save_results: advertise(&bus)?,
            nav: reads_nav200.then(|| subscribe(&bus)).transpose()?,
        })
    }

    /// Every queued odometry sample to the node, each pose it returns published; with a
    /// stage trace, each one's stages stamped (`wake_ns`: when this wake's handler began).
    fn odometry(
        &self,
        node: &mut Node,
        io: &mut LoopCounters,
        trace: &mut Option<StageTrace>,
        wake_ns: u64,
    ) {
        let failed = drain(&self.odometry, |o| {
            let taken_ns = monotonic_ns();
            let p = node.on_odometry(taken_ns, o);
            let input = Input {
                stamp_ns: o.header.stamp_ns,
                wake_ns,
                taken_ns,
            };
            let r = publish_staged(&self.poses, &p, trace, input);
            count_publish(r, &mut io.poses, &mut io.publish_errors);
        });
        io.receive_errors += failed;
    }

    /// Every queued scan to the node (timed), each map update published.
    fn scans(&self, node: &mut Node, io: &mut LoopCounters) {
        let failed = drain(&self.scans, |s| {
            let t0 = monotonic_ns();
            let update = node.on_scan(s);
            io.time_scan(monotonic_ns().saturating_sub(t0));
            if let Some(u) = update {
                let r = self.maps.publish_with(|m| node.write_map(&u, m));
                count_publish(r, &mut io.maps, &mut io.publish_errors);
            }
        });
        io.receive_errors += failed;
    }

    /// Publishes the answer to a map save request.
    fn answer(&self, a: &MapSaveAnswer, saver: &MapSaver, io: &mut LoopCounters) {
        let r = self.save_results.publish_with(|r| a.write(saver.path(), r));
        count_publish(r, &mut io.map_saves, &mut io.publish_errors);
    }
}

/// Runs `node` on the bus until SIGTERM/SIGINT or an IPC error; checkpoints go to
/// `checkpoint_path`, the confirmed landmarks to `save_map` on request and on a clean stop
/// (empty: not saved); `strategy` is how the WaitSet waits.
pub fn run(
    mut node: Node,
    checkpoint_path: &Path,
    save_map: &Path,
    strategy: WaitStrategy,
) -> Result<(), LoopError> {
    let params = *node.params();
    let p = Ports::open(params.reads_nav200())?;
    let mut writer = CheckpointWriter::start(checkpoint_path);
    let deadline = Duration::from_secs_f64(params.odometry_deadline_s);
    let ws = WaitSet::new().map_err(LoopError::Setup)?;
    let mut sel = ws.selector(strategy);
    let setup = LoopError::Setup;
    let odom_id = sel.attach(&p.odometry, Some(deadline)).map_err(setup)?;
    let scan_id = sel.attach(&p.scans, None).map_err(setup)?;
    let given_id = sel.attach(&p.given, None).map_err(setup)?;
    let save_id = sel.attach(&p.save_requests, None).map_err(setup)?;
    let mut saver = MapSaver::new(save_map);
    let nav_id = p.nav.as_ref().map(|n| sel.attach(n, None));
    let nav_id = nav_id.transpose().map_err(setup)?;
    info!(
        has_pose = node.has_pose(),
        fuse_nav200 = params.fuse_nav200,
        initialise_from_nav200 = params.initialise_from_nav200,
        odometry_deadline_ms = params.odometry_deadline_s * 1e3,
        checkpoint = %checkpoint_path.display(),
        checkpoint_period_s = params.checkpoint_period_s,
        "estimator started"
    );
    let mut io = LoopCounters::default();
    let mut trace = StageTrace::from_env("estimator");
    let mut summary = SummaryTimer::start();
    while !shutdown_requested() {
        let outcome = sel.wait(Duration::from_millis(500), |wake| match wake {
            Wake::Data(id) if id == odom_id => {
                let wake_ns = stamp_if(&trace);
                p.odometry(&mut node, &mut io, &mut trace, wake_ns)
            }
            Wake::Data(id) if id == scan_id => {
                p.odometry(&mut node, &mut io, &mut None, 0);
                p.scans(&mut node, &mut io);
            }
            Wake::Data(id) if Some(id) == nav_id => {
                p.odometry(&mut node, &mut io, &mut None, 0);
                if let Some(nav) = &p.nav {
                    io.receive_errors += drain(nav, |n| _ = node.on_nav_pose(n));
                }
            }
            Wake::Data(id) if id == given_id => {
                p.odometry(&mut node, &mut io, &mut None, 0);
                io.receive_errors += drain(&p.given, |g| _ = node.on_initial_pose(g));
            }
            Wake::Data(id) if id == save_id => {
                io.receive_errors += drain(&p.save_requests, |r| {
                    if let Some(a) = saver.request(r, &node) {
                        p.answer(&a, &saver, &mut io);
                    }
                });
            }
            Wake::Missed(id) if id == odom_id => {
                let pose = node.on_missed_odometry(monotonic_ns());
                let r = p.poses.publish(&pose);
                count_publish(r, &mut io.poses, &mut io.publish_errors);
            }
            _ => {}
        });
        if let Some(a) = saver.poll() {
            p.answer(&a, &saver, &mut io);
        }
        writer.collect(&mut node, &mut io);
        writer.offer(&mut node, monotonic_ns());
        node.drain_events().for_each(|e| e.log());
        (io.lost_odometry, io.lost_scans) = (p.odometry.lost(), p.scans.lost());
        if matches!(outcome.map_err(LoopError::Wait)?, WaitOutcome::Shutdown) {
            break;
        }
        if summary.due() {
            node.log_summary(&io);
        }
    }
    writer.finish(&mut node, &mut io);
    if let Some(a) = saver.finish(&node) {
        p.answer(&a, &saver, &mut io);
    }
    node.log_stopped(&io);
    write_logged(trace.as_ref());
    Ok(())
}
