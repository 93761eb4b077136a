//! The planner process's policy as pure logic: [`Node`] takes goals, poses, scans and ticks
//! with their times and says what to publish; the binary (`src/main.rs`) owns the bus, the
//! WaitSet and the clock, and only copies out what the node made.
//!
//! - **LaserScan** ([`Node::on_scan`]): with the latest pose, the scanner's pose is the
//!   vehicle's moved `vehicle.laser_offset_m` along the heading; beams shorter than the scan's
//!   `range_min_m` or longer than its `range_max_m` are treated as no echo; echoes up to
//!   `planner.max_obstacle_range_m` are marked ([`crate::OccupancyGrid::mark_scan_with`]: the
//!   cells before an echo cleared, its cell occupied, obstacles inflated by the footprint's
//!   circumradius plus `planner.clearance_m`). **Only what persists is an obstacle**: an
//!   echo's cell is marked occupied once echoes have hit it for `planner.laser_confirm_s`
//!   without a pause longer than [`CONFIRM_GAP_S`] (0: at the first echo). A person walking
//!   across the route is for the protective field (can-driver) to stop for; the planner
//!   plans around what stays, e.g. a person who stands in front of the held vehicle, or the
//!   obstacle nobody mapped. The latest pose is used as it is (the scan may
//!   be some tens of ms older: a few cm at the paper's speed, a fraction of a 40 cm cell).
//!   Scans before the first pose are not used.
//! - **Goal** ([`Node::on_goal`], a new `goal_id`): a new D* Lite search from the vehicle's
//!   cell (held until the first pose if none yet).
//! - **PoseEstimate** ([`Node::on_pose`]): when the vehicle's cell changes, D* Lite's start
//!   moves with it (`move_start`, with km, so the next replan is incremental); poses with
//!   status `Diverged` are ignored.
//! - **Tick** ([`Node::on_tick`], every [`Node::tick_period_s`]): the grid for viewers when
//!   it changed.
//!
//! # When it replans (and publishes a Path)
//!
//! 1. A new goal.
//! 2. A scan changed whether a cell is blocked within [`NEAR_PATH_CELLS`] of the rest of
//!    the current path (an obstacle on it, or one beside it gone, which may shorten it);
//!    while there is no valid path, any change of a blocked cell.
//! 3. The vehicle's cell is more than [`DEVIATION_CELLS`] cells from the rest of the path
//!    (it left the corridor), or it moved while there is no valid path.
//!
//! Plain progress along the path only moves D* Lite's start: republishing the same path at
//! every cell would make the controller re-anchor for nothing. A replan whose path is the
//! rest of the current one is counted but not published (same-path suppression). Every
//! published Path has `plan_id` + 1, the goal's id, the status ([`PathStatus`]), cost,
//! expansions, the points (the vehicle's position, the cell centres where the path turns,
//! the goal's exact position: [`crate::path_points`]), the goal heading, and the `origin_ns`
//! of the sample that caused it (Goal, LaserScan or PoseEstimate). A path of more than
//! [`PATH_MAX_POINTS`] points is cut and marked `Truncated`. Each published path is one info
//! line (replans are rare).
//!
//! When the vehicle's own cell lies within an obstacle's inflation, the path first leaves the
//! inflation ([`crate::Planner::plan`], [`crate::WorldPath::escape_cells`]); a warning says
//! so.
//!
//! # Recovery: no path is a state, not an end
//!
//! `NoPath` / `InvalidEndpoints` leave the goal standing ([`Node::on_tick`]):
//!
//! - it is planned for again on the retry timer (about every `planner.retry_period_s`), and
//!   whenever the vehicle's cell or a blocked cell changes (rules 2 and 3);
//! - **laser decay**: an obstacle cell only the laser put there (occupied in the laser layer,
//!   not in the given map) is forgotten when no echo hit it for `planner.laser_decay_s`
//!   (an obstacle in view is hit by every scan, 25 times a second; one out of view, behind
//!   another, beyond `max_obstacle_range_m`, or a phantom marked from a wrong pose, is not).
//!   A beam passing through such a cell still clears it at once, as before. The given map's
//!   cells are never changed;
//! - a vehicle cell within an obstacle's inflation gets the escape path (above); a vehicle
//!   outside the grid is tried again when it moves and on the timer;
//! - a change of the kind of failure is published at most once per `retry_period_s` (a pose
//!   jumping in and out of an inflation does not flood the topic), a lost path at once;
//! - **give-up**: after `planner.give_up_s` without a path the goal fails: a Path with status
//!   [`PathStatus::GoalFailed`] (the report's plan list shows it, after the `NoPath` /
//!   `InvalidEndpoints` that say why) and a warning; nothing more is planned for that goal,
//!   a new `goal_id` starts again. A goal outside the grid is refused at once
//!   (`InvalidEndpoints`, not retried).
//!
//! # The grid for viewers
//!
//! The OccupancyGrid is published on a tick when it changed (and once at start,
//! [`Node::new`] marks it changed), with the traversal codes (0 free, 100 blocked incl.
//! inflation, 255 unknown); a grid larger than [`GRID_MAX_CELLS`] is downsampled
//! conservatively by an integer factor ([`crate::export_grid`]).
//!
//! The planner is not on the control cycle's path; still, the node reuses its buffers (the
//! path sample, the beams, the changed cells). What allocates is inside the library:
//! `mark_scan`'s change lists and a replan's path vectors (once per scan and per replan).

use agv_ipc_types::{
    GRID_MAX_CELLS, Goal, GoalCommand, LASER_MAX_BEAMS, LaserScan, OccupancyGrid as GridSample,
    PATH_MAX_POINTS, Path, PathStatus, PoseEstimate, PoseStatus,
};
use agv_model::Pose2;
use tracing::{debug, error, info, warn};

use crate::{
    Cell, CellState, PlanError, Planner, SetGoalError, Traversal, WorldPath, export_grid, near_any,
    path_points, sensor_pose,
};

/// A change of a blocked cell within this many cells (Chebyshev) of the rest of the path
/// triggers a replan.
pub const NEAR_PATH_CELLS: usize = 1;
/// The vehicle farther than this many cells from the rest of the path triggers a replan.
pub const DEVIATION_CELLS: usize = 2;
/// How far ahead along the path the vehicle's cell is looked for, cells.
pub const PROGRESS_WINDOW: usize = 16;
/// Period of the grid publication (when it changed), s.
pub const GRID_PERIOD_S: f64 = 1.0;
/// An echo streak on a cell ends when no echo hit the cell for longer than this, s (five
/// scans at 25 Hz: a beam or two missing an edge does not restart the confirmation).
pub const CONFIRM_GAP_S: f64 = 0.2;

/// Of the goals a starting planner finds in the topic's history (each sender's last, in no
/// defined order between senders), the one in force: the newest by `header.stamp_ns` (ties:
/// the later one). The launcher's copy of a goal (`agv run` keeps the goal in force for a
/// restarted planner) is newer than its original and older than any later goal or cancel.
pub fn newest_goal(goals: impl IntoIterator<Item = Goal>) -> Option<Goal> {
    goals
        .into_iter()
        .fold(None, |best: Option<Goal>, g| match best {
            Some(b) if b.header.stamp_ns > g.header.stamp_ns => Some(b),
            _ => Some(g),
        })
}

/// The node's settings (from the vehicle configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeParams {
    /// The scanner's offset ahead of the reference point along the heading, m
    /// (`vehicle.laser_offset_m`).
    pub laser_offset_m: f64,
    /// Echoes farther than this are not marked, m (`planner.max_obstacle_range_m`).
    pub max_obstacle_range_m: f64,
    /// Without a path, plan again at least this often, s (`planner.retry_period_s`).
    pub retry_period_s: f64,
    /// A laser-only obstacle cell no echo hit for this long is forgotten, s
    /// (`planner.laser_decay_s`).
    pub laser_decay_s: f64,
    /// A goal without a path for this long fails, s (`planner.give_up_s`).
    pub give_up_s: f64,
    /// A laser echo's cell becomes an obstacle once echoes have hit it for this long, s
    /// (`planner.laser_confirm_s`; 0: at the first echo).
    pub laser_confirm_s: f64,
}

impl NodeParams {
    /// The settings of the vehicle configuration.
    pub fn from_config(c: &agv_config::Config) -> Self {
        NodeParams {
            laser_offset_m: c.vehicle.laser_offset_m,
            max_obstacle_range_m: c.planner.max_obstacle_range_m,
            retry_period_s: c.planner.retry_period_s,
            laser_decay_s: c.planner.laser_decay_s,
            give_up_s: c.planner.give_up_s,
            laser_confirm_s: c.planner.laser_confirm_s,
        }
    }
}

/// What caused a (re)plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// A new goal.
    Goal,
    /// The grid changed (a scan).
    Grid,
    /// The vehicle moved (off the path, or while there is no path).
    Moved,
    /// The retry timer (no path for a while), or the give-up.
    Retry,
}

/// What a handler asks the loop to publish.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[must_use]
pub struct Output {
    /// Publish [`Node::path`] (copy it with [`Node::write_path`]).
    pub path: bool,
    /// Publish the grid ([`Node::write_grid`]), then call [`Node::grid_published`].
    pub grid: bool,
}

impl Output {
    fn path() -> Output {
        Output {
            path: true,
            grid: false,
        }
    }
}

/// The node's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Goal samples received (repeats included).
    pub goals: u64,
    /// Pose samples received.
    pub poses: u64,
    /// Scans received.
    pub scans: u64,
    /// Scans without a usable pose (before the first, or while the estimator's is not
    /// trusted): not used.
    pub scans_without_pose: u64,
    /// Poses not used: Initialising (no estimate, or waiting for one after a restart),
    /// Lost, Diverged, or an unknown status.
    pub untrusted_poses: u64,
    /// Scans the grid refused (non-finite pose or angles).
    pub scan_errors: u64,
    /// Cells whose traversal a scan changed.
    pub changed_cells: u64,
    /// Plans made.
    pub replans: u64,
    /// Plans whose path was the rest of the current one (not published).
    pub unchanged_replans: u64,
    /// Path samples made to publish.
    pub paths: u64,
    /// Plans made by the retry timer.
    pub retries: u64,
    /// Laser-only obstacle cells forgotten because no echo hit them for `laser_decay_s`.
    pub decayed_cells: u64,
    /// Echoes not marked because their cell had not been hit for `laser_confirm_s` yet.
    pub unconfirmed_echoes: u64,
    /// Goals given up (`GoalFailed`).
    pub goals_failed: u64,
    /// Goals cancelled ([`GoalCommand::Cancel`]).
    pub cancels: u64,
    /// Goals and cancels ignored as older (by `stamp_ns`) than the newest one taken: a
    /// publisher's history delivered after a newer command (a restarted planner connects to
    /// its senders one by one).
    pub stale_goals: u64,
}

/// The planner's policy: the grid and D* Lite ([`Planner`]), the goal, the current path and
/// what to publish. See the [module documentation](self).
pub struct Node {
    planner: Planner,
    params: NodeParams,
    /// Latest usable pose, and its estimate's `origin_ns` (the origin of what a timer
    /// causes).
    pose: Option<Pose2>,
    pose_origin_ns: u64,
    vehicle_cell: Option<Cell>,
    goal: Option<Goal>,
    /// `stamp_ns` of the newest goal or cancel taken (0: none yet): an older one is stale.
    newest_command_ns: u64,
    /// A goal is waiting for the first pose.
    goal_pending: bool,
    /// The goal could not be set from where the vehicle is (outside the grid): tried again
    /// when the vehicle's cell changes and on the retry timer.
    start_failed: bool,
    /// Since when the goal has had no path (None: it has one, or there is no goal).
    failing_since_s: Option<f64>,
    /// When the last plan (or goal start) was tried, s.
    last_attempt_s: f64,
    /// When the last failure Path was made, s.
    last_failure_s: f64,
    /// When each cell's laser echo last came, s (per grid index).
    echo_s: Vec<f64>,
    /// When each cell's current echo streak began, s (per grid index; for
    /// `laser_confirm_s`).
    streak_s: Vec<f64>,
    /// Cells whose laser layer may say occupied, not in the given map (indices), and a flag
    /// per cell saying it is in the list.
    laser_cells: Vec<usize>,
    tracked: Vec<bool>,
    forget: Vec<Cell>,
    /// The current path's cells, and the index of the one the vehicle is at.
    cells: Vec<Cell>,
    progress: usize,
    status: PathStatus,
    plan_id: u32,
    /// Whether each grid cell was blocked at the last change (to tell cost changes from
    /// unknown -> free, which costs the same).
    blocked: Vec<bool>,
    flipped: Vec<Cell>,
    ranges: Vec<f32>,
    /// The last Path made (what [`Output::path`] refers to).
    path: Box<Path>,
    grid_dirty: bool,
    warned_outside: bool,
    stats: Stats,
}

impl Node {
    /// A node on `planner`'s grid (no goal yet); the grid is to be published at the first
    /// tick.
    pub fn new(planner: Planner, params: NodeParams) -> Node {
        let grid = planner.grid();
        let geometry = *grid.geometry();
        let blocked = (0..geometry.len())
            .map(|i| grid.traversal(geometry.cell_of(i)) == Some(Traversal::Blocked))
            .collect();
        Node {
            planner,
            params,
            pose: None,
            vehicle_cell: None,
            goal: None,
            newest_command_ns: 0,
            goal_pending: false,
            pose_origin_ns: 0,
            start_failed: false,
            failing_since_s: None,
            last_attempt_s: f64::NEG_INFINITY,
            last_failure_s: f64::NEG_INFINITY,
            echo_s: vec![f64::NEG_INFINITY; geometry.len()],
            streak_s: vec![f64::NEG_INFINITY; geometry.len()],
            laser_cells: Vec::with_capacity(1024),
            tracked: vec![false; geometry.len()],
            forget: Vec::with_capacity(256),
            cells: Vec::with_capacity(1024),
            progress: 0,
            status: PathStatus::Empty,
            plan_id: 0,
            blocked,
            flipped: Vec::with_capacity(256),
            ranges: Vec::with_capacity(LASER_MAX_BEAMS),
            path: Box::default(),
            grid_dirty: true,
            warned_outside: false,
            stats: Stats::default(),
        }
    }

    /// The period the loop calls [`Node::on_tick`] with, s: `retry_period_s`, at most
    /// [`GRID_PERIOD_S`].
    pub fn tick_period_s(&self) -> f64 {
        self.params.retry_period_s.min(GRID_PERIOD_S)
    }

    /// The grid and D* Lite.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The counters.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The status of the last Path made ([`PathStatus::Empty`] before the first).
    pub fn status(&self) -> PathStatus {
        self.status
    }

    /// The last Path made (all but the header's `seq` and `stamp_ns`, which the bus sets).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The current path's cells, from the vehicle's cell at the time of the plan to the
    /// goal's; empty without a valid path.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// Copies the last Path made into `out` (a sample to publish), its valid points only.
    pub fn write_path(&self, out: &mut Path) {
        let p = &*self.path;
        out.header.origin_ns = p.header.origin_ns;
        out.plan_id = p.plan_id;
        out.goal_id = p.goal_id;
        out.cost_m = p.cost_m;
        out.expansions = p.expansions;
        out.count = p.count;
        out.status = p.status;
        out._reserved = [0; 3];
        out.goal_theta = p.goal_theta;
        let n = p.points().len();
        out.points[..n].copy_from_slice(&p.points[..n]);
    }

    /// Writes the grid for viewers into `out` ([`crate::export_grid`], at most
    /// [`GRID_MAX_CELLS`] cells). Allocation-free.
    pub fn write_grid(&self, out: &mut GridSample) {
        let e = export_grid(self.planner.grid(), GRID_MAX_CELLS, &mut out.cells);
        out.resolution_m = e.resolution;
        out.origin_x = e.origin.0;
        out.origin_y = e.origin.1;
        out.width = e.width as u32;
        out.height = e.height as u32;
    }

    /// The grid was published: the next one is due when it changes again.
    pub fn grid_published(&mut self) {
        self.grid_dirty = false;
    }

    fn vehicle_cell_of(&self, pose: Pose2) -> Option<Cell> {
        self.planner.grid().geometry().cell_at(pose.x, pose.y).ok()
    }

    fn has_path(&self) -> bool {
        matches!(self.status, PathStatus::Valid | PathStatus::Truncated)
    }

    /// A Goal sample at `now_s`: a new `goal_id` is planned for at once (or when the first
    /// pose comes); a repeated one is ignored. A cancel ([`GoalCommand::Cancel`]) drops the
    /// goal in force and publishes an `Empty` path (the controller stops); a command this
    /// build does not know is refused, and the goal in force kept.
    pub fn on_goal(&mut self, now_s: f64, g: &Goal) -> Output {
        self.stats.goals += 1;
        if g.command().is_some() && g.header.stamp_ns < self.newest_command_ns {
            self.stats.stale_goals += 1;
            info!(
                goal_id = g.goal_id,
                stamp_ns = g.header.stamp_ns,
                newest_ns = self.newest_command_ns,
                "goal older than the command in force (a history delivered late): ignored"
            );
            return Output::default();
        }
        if g.command().is_some() {
            self.newest_command_ns = self.newest_command_ns.max(g.header.stamp_ns);
        }
        match g.command() {
            Some(GoalCommand::Go) => {}
            Some(GoalCommand::Cancel) => return self.cancel(g),
            None => {
                warn!(
                    goal_id = g.goal_id,
                    command = g.command,
                    "goal with an unknown command refused; the goal in force is kept"
                );
                return Output::default();
            }
        }
        if self.goal.is_some_and(|cur| cur.goal_id == g.goal_id) {
            debug!(goal_id = g.goal_id, "goal seen again, ignored");
            return Output::default();
        }
        info!(
            goal_id = g.goal_id,
            x = g.x,
            y = g.y,
            theta = g.theta,
            "new goal"
        );
        self.goal = Some(*g);
        self.cells.clear();
        self.progress = 0;
        self.start_failed = false;
        self.failing_since_s = None;
        self.planner.clear_goal();
        if self.pose.is_some() {
            self.start_goal(now_s, g.header.origin_ns, Reason::Goal)
        } else {
            self.goal_pending = true;
            info!("the goal waits for the first pose");
            Output::default()
        }
    }

    /// Drops the goal in force (or the one waiting for a pose) for the cancel `g`: an `Empty`
    /// path carrying the cancelled goal's id, so that the controller goes Idle and stops.
    /// Nothing when there is no goal.
    fn cancel(&mut self, g: &Goal) -> Output {
        let Some(cur) = self.goal.take() else {
            debug!(
                goal_id = g.goal_id,
                "cancel without a goal in force, ignored"
            );
            return Output::default();
        };
        self.stats.cancels += 1;
        self.goal_pending = false;
        self.start_failed = false;
        self.failing_since_s = None;
        self.cells.clear();
        self.progress = 0;
        self.planner.clear_goal();
        self.plan_id = self.plan_id.wrapping_add(1);
        self.status = PathStatus::Empty;
        let s = &mut *self.path;
        s.header.origin_ns = g.header.origin_ns;
        s.plan_id = self.plan_id;
        s.goal_id = cur.goal_id;
        s.goal_theta = cur.theta;
        s.cost_m = 0.0;
        s.expansions = 0;
        s.count = 0;
        s.status = PathStatus::Empty.code();
        self.stats.paths += 1;
        info!(
            goal_id = cur.goal_id,
            cancel_id = g.goal_id,
            plan_id = self.plan_id,
            "goal cancelled: empty path published (the controller stops)"
        );
        Output::path()
    }

    /// A new D* Lite search for the goal from the vehicle's cell. A goal outside the grid is
    /// refused for good (`InvalidEndpoints`); a vehicle outside it only for now (retried).
    fn start_goal(&mut self, now_s: f64, origin_ns: u64, reason: Reason) -> Output {
        self.goal_pending = false;
        self.start_failed = false;
        let (Some(g), Some(pose)) = (self.goal, self.pose) else {
            return Output::default();
        };
        match self.planner.set_goal(pose, g.x, g.y) {
            Ok(()) => self.replan(now_s, origin_ns, reason),
            Err(e) => {
                // Not the previous goal either.
                self.planner.clear_goal();
                self.cells.clear();
                self.last_attempt_s = now_s;
                if matches!(e, SetGoalError::Vehicle(_)) {
                    self.start_failed = true;
                    self.failure(now_s, origin_ns, PathStatus::InvalidEndpoints, reason, &e)
                } else {
                    warn!(%e, goal_id = g.goal_id, "goal refused");
                    self.failing_since_s = None;
                    self.make_failure(now_s, origin_ns, PathStatus::InvalidEndpoints, reason)
                }
            }
        }
    }

    /// A plan failed with `status`: the failure Path is made for a new goal, when a path is
    /// lost, and when the kind of failure changed, but the last at most once per
    /// `retry_period_s` (a pose jumping in and out of an inflation does not flood the topic).
    fn failure(
        &mut self,
        now_s: f64,
        origin_ns: u64,
        status: PathStatus,
        reason: Reason,
        e: &dyn core::fmt::Display,
    ) -> Output {
        self.cells.clear();
        self.progress = 0;
        self.failing_since_s.get_or_insert(now_s);
        let due = now_s - self.last_failure_s >= self.params.retry_period_s;
        if reason == Reason::Goal || self.has_path() || (status != self.status && due) {
            warn!(%e, ?reason, ?status, "no path");
            self.make_failure(now_s, origin_ns, status, reason)
        } else {
            debug!(%e, ?reason, ?status, "still no path");
            Output::default()
        }
    }

    fn replan(&mut self, now_s: f64, origin_ns: u64, reason: Reason) -> Output {
        self.stats.replans += 1;
        self.last_attempt_s = now_s;
        match self.planner.plan() {
            Ok(wp) => {
                self.failing_since_s = None;
                let same = reason != Reason::Goal
                    && self.has_path()
                    && self.cells.get(self.progress..) == Some(&wp.cells[..]);
                if same {
                    self.stats.unchanged_replans += 1;
                    debug!(?reason, "replanned: the same path, not published");
                    return Output::default();
                }
                if wp.escape_cells > 0 {
                    warn!(
                        escape_cells = wp.escape_cells,
                        start = %wp.cells[0],
                        "the vehicle is within an obstacle's inflation: the path leaves it first"
                    );
                }
                let out = self.make_path(origin_ns, &wp, reason);
                self.cells.clone_from(&wp.cells);
                self.progress = 0;
                out
            }
            Err(e) => {
                let status = match e {
                    PlanError::NoPath {
                        start_blocked: true,
                        ..
                    }
                    | PlanError::NoPath {
                        goal_blocked: true, ..
                    } => PathStatus::InvalidEndpoints,
                    PlanError::NoGoal => PathStatus::Empty,
                    _ => PathStatus::NoPath,
                };
                if matches!(e, PlanError::Broken { .. }) {
                    error!(%e, "replan failed");
                }
                self.failure(now_s, origin_ns, status, reason, &e)
            }
        }
    }

    fn make_path(&mut self, origin_ns: u64, wp: &WorldPath, reason: Reason) -> Output {
        let (Some(g), Some(pose)) = (self.goal, self.pose) else {
            return Output::default();
        };
        self.plan_id = self.plan_id.wrapping_add(1);
        let geometry = *self.planner.grid().geometry();
        let mut truncated = false;
        let mut count = 0;
        let s = &mut *self.path;
        s.header.origin_ns = origin_ns;
        s.plan_id = self.plan_id;
        s.goal_id = g.goal_id;
        s.cost_m = wp.cost_m;
        s.expansions = wp.expansions as u64;
        s.goal_theta = g.theta;
        path_points(
            &geometry,
            &wp.cells,
            (pose.x, pose.y),
            (g.x, g.y),
            |(x, y)| match s.points.get_mut(count) {
                Some(p) if count < PATH_MAX_POINTS => {
                    p.x = x;
                    p.y = y;
                    count += 1;
                }
                _ => truncated = true,
            },
        );
        s.count = count as u32;
        self.status = if truncated {
            PathStatus::Truncated
        } else {
            PathStatus::Valid
        };
        s.status = self.status.code();
        self.stats.paths += 1;
        info!(
            plan_id = self.plan_id,
            goal_id = g.goal_id,
            ?reason,
            status = ?self.status,
            cost_m = wp.cost_m,
            expansions = wp.expansions,
            points = count,
            replans = self.stats.replans,
            "path published"
        );
        Output::path()
    }

    fn make_failure(
        &mut self,
        now_s: f64,
        origin_ns: u64,
        status: PathStatus,
        reason: Reason,
    ) -> Output {
        self.last_failure_s = now_s;
        self.plan_id = self.plan_id.wrapping_add(1);
        self.status = status;
        let s = &mut *self.path;
        s.header.origin_ns = origin_ns;
        s.plan_id = self.plan_id;
        s.goal_id = self.goal.map_or(0, |g| g.goal_id);
        s.goal_theta = self.goal.map_or(0.0, |g| g.theta);
        s.cost_m = 0.0;
        s.expansions = 0;
        s.count = 0;
        s.status = status.code();
        self.stats.paths += 1;
        info!(
            plan_id = s.plan_id,
            goal_id = s.goal_id,
            ?reason,
            ?status,
            replans = self.stats.replans,
            "path published (no path)"
        );
        Output::path()
    }

    /// A PoseEstimate at `now_s`: D* Lite's start follows the vehicle's cell; a replan when
    /// the vehicle left the path's corridor or moved while there is no path.
    pub fn on_pose(&mut self, now_s: f64, p: &PoseEstimate) -> Output {
        self.stats.poses += 1;
        match p.status() {
            Some(PoseStatus::Tracking | PoseStatus::DeadReckoning | PoseStatus::Degraded) => {}
            // Not where the vehicle is: neither a start to plan from nor a pose to put the
            // laser's hits at (they would mark the grid where nothing is). The last good
            // pose goes too: until a trusted one comes, scans are not used and nothing is
            // planned.
            _ => {
                self.stats.untrusted_poses += 1;
                self.pose = None;
                return Output::default();
            }
        }
        let pose = Pose2 {
            x: p.x,
            y: p.y,
            theta: p.theta,
        };
        let origin = p.header.origin_ns;
        self.pose = Some(pose);
        self.pose_origin_ns = origin;
        if self.goal_pending {
            self.vehicle_cell = self.vehicle_cell_of(pose);
            return self.start_goal(now_s, origin, Reason::Goal);
        }
        let cell = self.vehicle_cell_of(pose);
        if cell == self.vehicle_cell {
            return Output::default();
        }
        self.vehicle_cell = cell;
        let Some(cell) = cell else {
            if !std::mem::replace(&mut self.warned_outside, true) {
                warn!(
                    x = pose.x,
                    y = pose.y,
                    "the vehicle is outside the planner's grid"
                );
            }
            return Output::default();
        };
        self.warned_outside = false;
        if self.start_failed {
            return self.start_goal(now_s, origin, Reason::Moved);
        }
        if self.goal.is_none() || self.planner.dstar().is_none() {
            return Output::default();
        }
        // D* Lite's start follows the vehicle (km kept up to date: the next replan is
        // incremental). Cannot fail: the cell is inside the grid.
        let _ = self.planner.set_pose(pose);
        if !self.has_path() {
            return self.replan(now_s, origin, Reason::Moved);
        }
        let rest = &self.cells[self.progress..];
        let window = &rest[..rest.len().min(PROGRESS_WINDOW)];
        if let Some(i) = window
            .iter()
            .position(|&c| c == cell)
            .or_else(|| rest.iter().position(|&c| c == cell))
        {
            self.progress += i;
            Output::default()
        } else if !near_any(&[cell], rest, DEVIATION_CELLS) {
            self.replan(now_s, origin, Reason::Moved)
        } else {
            Output::default()
        }
    }

    /// A LaserScan at `now_s`: marked in the grid from the latest pose; a replan when it
    /// changed a blocked cell near the rest of the path (any, while there is no path).
    pub fn on_scan(&mut self, now_s: f64, scan: &LaserScan) -> Output {
        self.stats.scans += 1;
        let Some(pose) = self.pose else {
            self.stats.scans_without_pose += 1;
            return Output::default();
        };
        self.ranges.clear();
        let (lo, hi) = (scan.range_min_m, scan.range_max_m);
        self.ranges.extend(scan.ranges().iter().map(|&r| {
            if r < lo || (hi > 0.0 && r > hi) {
                0.0
            } else {
                r
            }
        }));
        let sensor = sensor_pose(pose, self.params.laser_offset_m);
        let confirm_s = self.params.laser_confirm_s;
        let (echo_s, streak_s) = (&self.echo_s, &mut self.streak_s);
        let confirmed = |i: usize| {
            if now_s - echo_s[i] > CONFIRM_GAP_S {
                streak_s[i] = now_s;
            }
            now_s - streak_s[i] >= confirm_s
        };
        let report = match self.planner.mark_scan_with(
            sensor,
            &self.ranges,
            scan.start_angle_rad,
            scan.angle_step_rad,
            self.params.max_obstacle_range_m,
            confirmed,
        ) {
            Ok(r) => r,
            Err(e) => {
                self.stats.scan_errors += 1;
                debug!(%e, "scan not marked");
                return Output::default();
            }
        };
        self.stats.unconfirmed_echoes += report.unconfirmed as u64;
        // When each laser obstacle was last seen (for the decay and the confirmation); the
        // given map's own obstacles are never forgotten, so not followed.
        let grid = self.planner.grid();
        let geometry = *grid.geometry();
        for &c in &report.echoes {
            let Some(i) = geometry.index(c) else { continue };
            if grid.known_state(c) == Some(CellState::Occupied) {
                continue;
            }
            self.echo_s[i] = now_s;
            if !self.tracked[i] {
                self.tracked[i] = true;
                self.laser_cells.push(i);
            }
        }
        self.grid_changed(now_s, &report.changed, scan.header.origin_ns)
    }

    /// The grid's traversal changed in `changed`: the blocked flips near the rest of the
    /// path (any, while there is no path) trigger a replan.
    fn grid_changed(&mut self, now_s: f64, changed: &[Cell], origin_ns: u64) -> Output {
        if changed.is_empty() {
            return Output::default();
        }
        self.grid_dirty = true;
        self.stats.changed_cells += changed.len() as u64;
        // Which changes alter a cost: blocked <-> not blocked (unknown and free cost the same).
        self.flipped.clear();
        let grid = self.planner.grid();
        let geometry = *grid.geometry();
        for &c in changed {
            let Some(i) = geometry.index(c) else { continue };
            let now = grid.traversal(c) == Some(Traversal::Blocked);
            if self.blocked[i] != now {
                self.blocked[i] = now;
                self.flipped.push(c);
            }
        }
        if self.flipped.is_empty() || self.goal.is_none() || self.planner.dstar().is_none() {
            return Output::default();
        }
        let trigger = if self.has_path() {
            near_any(&self.flipped, &self.cells[self.progress..], NEAR_PATH_CELLS)
        } else {
            true
        };
        if trigger {
            self.replan(now_s, origin_ns, Reason::Grid)
        } else {
            Output::default()
        }
    }

    /// The periodic tick at `now_s` (every [`Node::tick_period_s`]), in this order:
    ///
    /// 1. **Decay**: a laser obstacle cell (occupied in the laser layer, not in the given
    ///    map) that no echo hit for `laser_decay_s` is forgotten (its laser layer back to
    ///    unknown: the given map's value); the change replans like a scan's.
    /// 2. **Retry**: while the goal has no path (NoPath, InvalidEndpoints, or the vehicle
    ///    outside the grid), a plan when none was tried for half a tick or more (so about
    ///    every `retry_period_s`: the timer's jitter does not skip a period).
    /// 3. **Give-up**: a goal without a path for `give_up_s` fails: a `GoalFailed` Path, the
    ///    goal dropped (no more plans for it; a new `goal_id` starts again).
    /// 4. The grid for viewers, when it changed.
    pub fn on_tick(&mut self, now_s: f64) -> Output {
        let origin = self.pose_origin_ns;
        let mut out = self.decay(now_s);
        let failing = self.goal.is_some()
            && ((self.planner.dstar().is_some() && !self.has_path()) || self.start_failed);
        let due = now_s - self.last_attempt_s >= 0.5 * self.tick_period_s();
        if failing && due && !out.path {
            self.stats.retries += 1;
            out.path = if self.start_failed {
                self.start_goal(now_s, origin, Reason::Retry).path
            } else {
                self.replan(now_s, origin, Reason::Retry).path
            };
        }
        if let Some(since) = self.failing_since_s
            && now_s - since >= self.params.give_up_s
        {
            out.path = self.give_up(now_s, origin, since).path;
        }
        out.grid = self.grid_dirty;
        out
    }

    /// One info line with every counter, and the loop's: receive and publish errors, scans
    /// the subscriber lost; `what` is the message (`planner summary`, `planner stopped`).
    pub fn log_summary(
        &self,
        receive_errors: u64,
        publish_errors: u64,
        lost_scans: u64,
        what: &str,
    ) {
        let s = &self.stats;
        info!(
            goals = s.goals,
            poses = s.poses,
            scans = s.scans,
            scans_without_pose = s.scans_without_pose,
            untrusted_poses = s.untrusted_poses,
            scan_errors = s.scan_errors,
            changed_cells = s.changed_cells,
            replans = s.replans,
            unchanged_replans = s.unchanged_replans,
            paths = s.paths,
            retries = s.retries,
            decayed_cells = s.decayed_cells,
            unconfirmed_echoes = s.unconfirmed_echoes,
            goals_failed = s.goals_failed,
            cancels = s.cancels,
            stale_goals = s.stale_goals,
            receive_errors,
            publish_errors,
            lost_scans,
            "{what}"
        );
    }

    /// Forgets the laser obstacles no echo hit for `laser_decay_s`.
    fn decay(&mut self, now_s: f64) -> Output {
        self.forget.clear();
        let grid = self.planner.grid();
        let geometry = *grid.geometry();
        let mut k = 0;
        while k < self.laser_cells.len() {
            let i = self.laser_cells[k];
            let c = geometry.cell_of(i);
            let occupied = grid.seen_state(c) == Some(CellState::Occupied);
            let old = now_s - self.echo_s[i] >= self.params.laser_decay_s;
            if occupied && !old {
                k += 1;
                continue;
            }
            // Cleared by a beam since, or to forget now: no longer followed.
            if occupied {
                self.forget.push(c);
            }
            self.tracked[i] = false;
            self.laser_cells.swap_remove(k);
        }
        if self.forget.is_empty() {
            return Output::default();
        }
        self.stats.decayed_cells += self.forget.len() as u64;
        debug!(
            cells = self.forget.len(),
            "laser obstacles not seen for laser_decay_s forgotten"
        );
        let changed = self.planner.forget_seen_obstacles(&self.forget);
        self.grid_changed(now_s, &changed, self.pose_origin_ns)
    }

    fn give_up(&mut self, now_s: f64, origin_ns: u64, since_s: f64) -> Output {
        let goal_id = self.goal.map_or(0, |g| g.goal_id);
        warn!(
            goal_id,
            last = ?self.status,
            without_path_s = now_s - since_s,
            give_up_s = self.params.give_up_s,
            "goal failed: no path for planner.give_up_s"
        );
        self.stats.goals_failed += 1;
        self.planner.clear_goal();
        self.start_failed = false;
        self.failing_since_s = None;
        self.cells.clear();
        self.progress = 0;
        self.make_failure(now_s, origin_ns, PathStatus::GoalFailed, Reason::Retry)
    }
}
