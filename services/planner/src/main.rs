//! planner: the D* Lite planner as a process, a thin loop around [`agv_planner::Node`].
//!
//! It holds the given map (`planner.map`, a ROS map_server YAML; a relative path is relative
//! to the working directory, as the launcher's profiles expect; with no map, an all-unknown
//! grid of [`agv_planner::DEFAULT_UNKNOWN_EXTENT_M`] square around `[start]`, planned through
//! as free: the paper's partially known environment), and one WaitSet waits on Goal,
//! PoseEstimate, LaserScan and the node's tick. The policy (when to replan, what to publish)
//! is the node's ([`agv_planner::node`]); this loop hands it each sample with the time and
//! publishes what it returns.

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use agv_ipc::{
    Bus, Publisher, Subscriber, Topic, WaitOutcome, WaitSet, WaitStrategy, Wake, shutdown_requested,
};
use agv_ipc_types::{Goal, LaserScan, OccupancyGrid as GridSample, Path, PoseEstimate};
use agv_planner::{MapSource, Node, NodeParams, Output, PathStyle, Planner, grid_from_config};
use clap::Parser;
use tracing::{debug, error, info, warn};

/// The D* Lite path planner.
#[derive(Debug, Parser)]
#[command(name = "planner", version, about)]
struct Args {
    /// The vehicle configuration (`[vehicle]`, `[planner]` and `[start]` are used). A relative
    /// `planner.map` is relative to the working directory.
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
}

/// Period of the info-level summary.
const SUMMARY_PERIOD: Duration = Duration::from_secs(30);

/// The bus side: the publishers and the loop's own counters.
struct Ports {
    paths: Publisher<Path>,
    grids: Publisher<GridSample>,
    receive_errors: u64,
    publish_errors: u64,
}

impl Ports {
    /// Publishes what `out` asks for.
    fn publish(&mut self, node: &mut Node, out: Output) {
        if out.path
            && let Err(e) = self.paths.publish_with(|s| node.write_path(s))
        {
            self.publish_errors += 1;
            warn!(%e, "Path not published");
        }
        if out.grid {
            match self.grids.publish_with(|s| node.write_grid(s)) {
                Ok(_) => node.grid_published(),
                Err(e) => {
                    self.publish_errors += 1;
                    debug!(%e, "OccupancyGrid not published");
                }
            }
        }
    }

    /// Hands every queued sample of `sub` to `on`, publishing what it returns (stops at the
    /// first receive error).
    fn each<T: Topic>(
        &mut self,
        node: &mut Node,
        sub: &Subscriber<T>,
        mut on: impl FnMut(&mut Node, &T) -> Output,
    ) {
        loop {
            match sub.try_recv() {
                Ok(Some(s)) => {
                    let out = on(node, &s);
                    self.publish(node, out);
                }
                Ok(None) => return,
                Err(e) => {
                    debug!(%e, "receive failed");
                    self.receive_errors += 1;
                    return;
                }
            }
        }
    }

    /// Hands the newest queued PoseEstimate (older ones are superseded) to the node.
    fn latest_pose(&mut self, node: &mut Node, poses: &Subscriber<PoseEstimate>, now_s: f64) {
        match poses.latest() {
            Ok(Some(p)) => {
                let out = node.on_pose(now_s, &p);
                self.publish(node, out);
            }
            Ok(None) => {}
            Err(e) => {
                debug!(%e, "receive failed");
                self.receive_errors += 1;
            }
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("planner");
    let config = match agv_runtime::load_config(&args.config, "planner") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let (grid, source) = match grid_from_config(&config) {
        Ok(g) => g,
        Err(e) => {
            eprintln!(
                "planner: configuration error: {}: planner.map: {e}",
                args.config.display()
            );
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    let bus = match Bus::open("planner") {
        Ok(b) => b,
        Err(e) => {
            eprintln!("planner: {e}");
            return ExitCode::from(1);
        }
    };
    let ports = (
        bus.publisher::<Path>(),
        bus.publisher::<GridSample>(),
        bus.subscriber::<Goal>(),
        bus.subscriber::<PoseEstimate>(),
        bus.subscriber::<LaserScan>(),
    );
    let (paths, grids, goals, poses, scans) = match ports {
        (Ok(a), Ok(b), Ok(c), Ok(d), Ok(e)) => (a, b, c, d, e),
        (a, b, c, d, e) => {
            let err = a.err().or(b.err()).or(c.err()).or(d.err()).or(e.err());
            eprintln!("planner: cannot open the topics: {err:?}");
            return ExitCode::from(1);
        }
    };
    let g = *grid.geometry();
    match &source {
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
    let planner = Planner::new(grid, PathStyle::CellCentres);
    let mut node = Node::new(planner, NodeParams::from_config(&config));
    let mut io = Ports {
        paths,
        grids,
        receive_errors: 0,
        publish_errors: 0,
    };
    let ws = match WaitSet::new() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("planner: {e}");
            return ExitCode::from(1);
        }
    };
    let mut sel = ws.selector(WaitStrategy::Block);
    let tick = Duration::from_secs_f64(node.tick_period_s());
    let ids = (
        sel.attach(&goals, None),
        sel.attach(&poses, None),
        sel.attach(&scans, None),
        sel.attach_interval(tick),
    );
    let (Ok(goal_id), Ok(pose_id), Ok(scan_id), Ok(tick_id)) = ids else {
        eprintln!("planner: cannot attach to the WaitSet");
        return ExitCode::from(1);
    };
    let t0 = Instant::now();
    let now_s = || t0.elapsed().as_secs_f64();
    let out = node.on_tick(now_s());
    io.publish(&mut node, out);
    // What was published before this process started (the topics' history: the last pose
    // and goal) raised no event this WaitSet could see: take it now.
    io.latest_pose(&mut node, &poses, now_s());
    let mut history = Vec::new();
    while let Ok(Some(g)) = goals.try_recv() {
        history.push(*g);
    }
    if let Some(g) = agv_planner::node::newest_goal(history) {
        info!(
            goal_id = g.goal_id,
            command = g.command,
            "goal in force taken from the topic's history (published before this planner started)"
        );
        let out = node.on_goal(now_s(), &g);
        io.publish(&mut node, out);
    }
    let mut last_summary = Instant::now();
    loop {
        let outcome = sel.wait(Duration::from_millis(500), |wake| match wake {
            Wake::Data(id) if id == goal_id => {
                // The pose first, so that the goal plans from where the vehicle is.
                io.latest_pose(&mut node, &poses, now_s());
                io.each(&mut node, &goals, |n, g| n.on_goal(now_s(), g));
            }
            Wake::Data(id) if id == pose_id => io.latest_pose(&mut node, &poses, now_s()),
            Wake::Data(id) if id == scan_id => {
                io.latest_pose(&mut node, &poses, now_s());
                io.each(&mut node, &scans, |n, s| n.on_scan(now_s(), s));
            }
            Wake::Tick(id) if id == tick_id => {
                let out = node.on_tick(now_s());
                io.publish(&mut node, out);
            }
            _ => {}
        });
        match outcome {
            Ok(WaitOutcome::Shutdown) => break,
            Ok(_) => {}
            Err(e) => {
                error!(%e, "WaitSet failed");
                return ExitCode::from(1);
            }
        }
        // A controller (or viewer) that started after the last path or grid gets it now,
        // not only with the next replan.
        for r in [io.paths.update_connections(), io.grids.update_connections()] {
            if let Err(e) = r {
                io.publish_errors += 1;
                debug!(%e, "update of the connections failed");
            }
        }
        if last_summary.elapsed() >= SUMMARY_PERIOD {
            last_summary = Instant::now();
            node.log_summary(
                io.receive_errors,
                io.publish_errors,
                scans.lost(),
                "planner summary",
            );
        }
        if shutdown_requested() {
            break;
        }
    }
    node.log_summary(
        io.receive_errors,
        io.publish_errors,
        scans.lost(),
        "planner stopped",
    );
    ExitCode::SUCCESS
}
