//! The `planner` process's loop around [`Node`]: its ports on the bus, the WaitSet's
//! dispatch, the loop's counters and its summary and stop lines. `src/main.rs` reads the
//! arguments and the configuration (the grid: [`crate::grid_from_config`]) and calls [`run`].
//!
//! One WaitSet waits on Goal, LaserScan, the node's tick and the pose's tick
//! ([`POSE_PERIOD`]). The policy (when to replan, what to publish) is the node's
//! ([`crate::node`]); this loop hands it each sample with the time (seconds since the loop
//! started) and publishes what it returns. The PoseEstimate is polled, not waited on: the
//! newest one is handed over every [`POSE_PERIOD`] and before a goal or a scan, so that both
//! are taken from where the vehicle is. Its subscriber has no listener, so the estimator's
//! poses, 100 a second, neither notify nor wake the planner (a cell of 40 cm takes more than
//! a second to cross; the controller, the pose's one listener, is notified at once).

use std::time::{Duration, Instant};

use agv_ipc::{
    Publisher, Subscriber, Topic, WaitOutcome, WaitSet, WaitStrategy, Wake, shutdown_requested,
};
use agv_ipc_types::{Goal, LaserScan, OccupancyGrid as GridSample, Path, PoseEstimate};
use agv_runtime::{
    LoopError, PortError, SummaryTimer, advertise, drain, open_bus, subscribe, subscribe_polling,
};
use tracing::{debug, info, warn};

use crate::{MapSource, Node, NodeParams, OccupancyGrid, Output, PathStyle, Planner};

/// How often the newest PoseEstimate is handed to the node (beside before each goal and
/// scan).
pub const POSE_PERIOD: Duration = Duration::from_millis(50);

/// The loop's own counters, beside the node's.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct LoopCounters {
    /// Failed receives.
    pub receive_errors: u64,
    /// Failed publications (and failed updates of the publishers' connections).
    pub publish_errors: u64,
}

/// The process's side of the bus.
struct Ports {
    paths: Publisher<Path>,
    grids: Publisher<GridSample>,
    goals: Subscriber<Goal>,
    poses: Subscriber<PoseEstimate>,
    scans: Subscriber<LaserScan>,
}

impl Ports {
    fn open() -> Result<Self, PortError> {
        let bus = open_bus("planner")?;
        Ok(Self {
            paths: advertise(&bus)?,
            grids: advertise(&bus)?,
            goals: subscribe(&bus)?,
            poses: subscribe_polling(&bus)?,
            scans: subscribe(&bus)?,
        })
    }

    /// Publishes what `out` asks for.
    fn publish(&self, io: &mut LoopCounters, node: &mut Node, out: Output) {
        if out.path
            && let Err(e) = self.paths.publish_with(|s| node.write_path(s))
        {
            io.publish_errors += 1;
            warn!(%e, "Path not published");
        }
        if out.grid {
            match self.grids.publish_with(|s| node.write_grid(s)) {
                Ok(_) => node.grid_published(),
                Err(e) => {
                    io.publish_errors += 1;
                    debug!(%e, "OccupancyGrid not published");
                }
            }
        }
    }

    /// Hands every queued sample of `sub` to `on`, publishing what it returns (stops at the
    /// first receive error).
    fn each<T: Topic>(
        &self,
        io: &mut LoopCounters,
        node: &mut Node,
        sub: &Subscriber<T>,
        mut on: impl FnMut(&mut Node, &T) -> Output,
    ) {
        let failed = drain(sub, |s| {
            let out = on(node, s);
            self.publish(io, node, out);
        });
        io.receive_errors += failed;
    }

    /// Hands the newest queued PoseEstimate (older ones are superseded) to the node.
    fn latest_pose(&self, io: &mut LoopCounters, node: &mut Node, now_s: f64) {
        match self.poses.latest() {
            Ok(Some(p)) => {
                let out = node.on_pose(now_s, &p);
                self.publish(io, node, out);
            }
            Ok(None) => {}
            Err(e) => {
                debug!(%e, "receive failed");
                io.receive_errors += 1;
            }
        }
    }

    /// A controller (or viewer) that started after the last path or grid gets it now, not
    /// only with the next replan.
    fn update_connections(&self, io: &mut LoopCounters) {
        for r in [
            self.paths.update_connections(),
            self.grids.update_connections(),
        ] {
            if let Err(e) = r {
                io.publish_errors += 1;
                debug!(%e, "update of the connections failed");
            }
        }
    }
}

/// The start line: the map the planner holds.
fn log_start(grid: &OccupancyGrid, source: &MapSource) {
    let g = *grid.geometry();
    match source {
        MapSource::File(p) => info!(
            map = %p.display(),
            width = g.width(),
            height = g.height(),
            resolution_m = g.resolution(),
            inflation_m = grid.inflation_radius(),
            "planner started on the given map"
        ),
        MapSource::Unknown => info!(
            width = g.width(),
            height = g.height(),
            resolution_m = g.resolution(),
            origin_x = g.origin().0,
            origin_y = g.origin().1,
            "planner started with no map: everything unknown around the start"
        ),
    }
}

/// Runs the planner on `grid` (from `source`) on the bus until SIGTERM/SIGINT or an IPC
/// error.
pub fn run(grid: OccupancyGrid, source: &MapSource, params: NodeParams) -> Result<(), LoopError> {
    let p = Ports::open()?;
    log_start(&grid, source);
    let planner = Planner::new(grid, PathStyle::CellCentres);
    let mut node = Node::new(planner, params);
    let mut io = LoopCounters::default();
    let ws = WaitSet::new().map_err(LoopError::Setup)?;
    let mut sel = ws.selector(WaitStrategy::Block);
    let tick = Duration::from_secs_f64(node.tick_period_s());
    let goal_id = sel.attach(&p.goals, None).map_err(LoopError::Setup)?;
    let pose_id = sel.attach_interval(POSE_PERIOD).map_err(LoopError::Setup)?;
    let scan_id = sel.attach(&p.scans, None).map_err(LoopError::Setup)?;
    let tick_id = sel.attach_interval(tick).map_err(LoopError::Setup)?;
    let t0 = Instant::now();
    let now_s = || t0.elapsed().as_secs_f64();
    let out = node.on_tick(now_s());
    p.publish(&mut io, &mut node, out);
    // What was published before this process started (the topics' history: the last pose
    // and goal) raised no event this WaitSet could see: take it now.
    p.latest_pose(&mut io, &mut node, now_s());
    let mut history = Vec::new();
    while let Ok(Some(g)) = p.goals.try_recv() {
        history.push(*g);
    }
    if let Some(g) = crate::node::newest_goal(history) {
        info!(
            goal_id = g.goal_id,
            command = g.command,
            "goal in force taken from the topic's history (published before this planner started)"
        );
        let out = node.on_goal(now_s(), &g);
        p.publish(&mut io, &mut node, out);
    }
    let mut summary = SummaryTimer::start();
    loop {
        let outcome = sel.wait(Duration::from_millis(500), |wake| match wake {
            Wake::Data(id) if id == goal_id => {
                // The pose first, so that the goal plans from where the vehicle is.
                p.latest_pose(&mut io, &mut node, now_s());
                p.each(&mut io, &mut node, &p.goals, |n, g| n.on_goal(now_s(), g));
            }
            Wake::Tick(id) if id == pose_id => p.latest_pose(&mut io, &mut node, now_s()),
            Wake::Data(id) if id == scan_id => {
                p.latest_pose(&mut io, &mut node, now_s());
                p.each(&mut io, &mut node, &p.scans, |n, s| n.on_scan(now_s(), s));
            }
            Wake::Tick(id) if id == tick_id => {
                let out = node.on_tick(now_s());
                p.publish(&mut io, &mut node, out);
            }
            _ => {}
        });
        if outcome.map_err(LoopError::Wait)? == WaitOutcome::Shutdown {
            break;
        }
        p.update_connections(&mut io);
        if summary.due() {
            let lost = p.scans.lost();
            node.log_summary(
                io.receive_errors,
                io.publish_errors,
                lost,
                "planner summary",
            );
        }
        if shutdown_requested() {
            break;
        }
    }
    let lost = p.scans.lost();
    node.log_summary(
        io.receive_errors,
        io.publish_errors,
        lost,
        "planner stopped",
    );
    Ok(())
}
