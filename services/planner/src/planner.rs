//! The planner in world coordinates: an [`OccupancyGrid`] and a [`DStarLite`] kept in step,
//! as the paper's vehicle uses them (plan on the given map, mark what the laser sees, replan
//! incrementally).

use core::fmt;

use agv_model::Pose2;

use crate::dstar::{DStarLite, PathError};
use crate::geometry::{Cell, GridGeometry, WorldToCellError};
use crate::map::CellState;
use crate::occupancy::{OccupancyGrid, ScanError, ScanReport, SetCellError, Traversal};
use crate::path::{PathStyle, WorldPath, world_path};

/// The planner: a grid, a goal, and D* Lite from the vehicle's cell to the goal's cell.
#[derive(Debug, Clone)]
pub struct Planner {
    grid: OccupancyGrid,
    dstar: Option<DStarLite>,
    style: PathStyle,
}

impl Planner {
    /// A planner on `grid` with no goal yet, producing paths in `style`.
    pub fn new(grid: OccupancyGrid, style: PathStyle) -> Planner {
        Planner {
            grid,
            dstar: None,
            style,
        }
    }

    /// The grid.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// The D* Lite state, once a goal is set.
    pub fn dstar(&self) -> Option<&DStarLite> {
        self.dstar.as_ref()
    }

    /// A new goal (x, y in m) for the vehicle at `pose`: a new D* Lite search from scratch.
    /// Nothing changes on error.
    pub fn set_goal(&mut self, pose: Pose2, goal_x: f64, goal_y: f64) -> Result<(), SetGoalError> {
        let start = self.vehicle_cell(pose).map_err(SetGoalError::Vehicle)?;
        let geometry = *self.grid.geometry();
        let goal = geometry
            .cell_at(goal_x, goal_y)
            .map_err(SetGoalError::Goal)?;
        match DStarLite::new(&self.grid, start, goal) {
            Ok(d) => {
                self.dstar = Some(d);
                Ok(())
            }
            // Unreachable: both cells were checked against this grid.
            Err(_) => Err(SetGoalError::Goal(WorldToCellError::OutsideGrid {
                x: goal_x,
                y: goal_y,
                geometry,
            })),
        }
    }

    /// Drops the goal.
    pub fn clear_goal(&mut self) {
        self.dstar = None;
    }

    fn vehicle_cell(&self, pose: Pose2) -> Result<Cell, PoseError> {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(PoseError::NotFinite { pose });
        }
        self.grid
            .geometry()
            .cell_at(pose.x, pose.y)
            .map_err(|_| PoseError::OutsideGrid {
                pose,
                geometry: *self.grid.geometry(),
            })
    }

    /// The vehicle moved to `pose` (its start cell follows; km of D* Lite with it).
    pub fn set_pose(&mut self, pose: Pose2) -> Result<(), SetPoseError> {
        let cell = self.vehicle_cell(pose).map_err(SetPoseError::Vehicle)?;
        if let Some(d) = &mut self.dstar {
            // Cannot fail: the cell is inside the grid D* Lite was built on.
            let moved = d.move_start(cell);
            debug_assert!(moved.is_ok());
        }
        Ok(())
    }

    /// Enters a laser scan ([`OccupancyGrid::mark_scan`]) and hands the changed cells to
    /// D* Lite; the next [`plan`](Planner::plan) repairs the path.
    pub fn mark_scan(
        &mut self,
        sensor: Pose2,
        ranges: &[f32],
        start_angle: f64,
        step: f64,
        max_range: f64,
    ) -> Result<ScanReport, ScanError> {
        self.mark_scan_with(sensor, ranges, start_angle, step, max_range, |_| true)
    }

    /// [`OccupancyGrid::mark_scan_with`] (an echo's cell marked only when `confirmed` says
    /// so), the changes handed to D* Lite.
    pub fn mark_scan_with(
        &mut self,
        sensor: Pose2,
        ranges: &[f32],
        start_angle: f64,
        step: f64,
        max_range: f64,
        confirmed: impl FnMut(usize) -> bool,
    ) -> Result<ScanReport, ScanError> {
        let report =
            self.grid
                .mark_scan_with(sensor, ranges, start_angle, step, max_range, confirmed)?;
        self.apply(&report.changed);
        Ok(report)
    }

    /// Edits the given map ([`OccupancyGrid::set_known`]) and hands the changes to D* Lite.
    pub fn set_known(&mut self, cell: Cell, state: CellState) -> Result<Vec<Cell>, SetCellError> {
        let changed = self.grid.set_known(cell, state)?;
        self.apply(&changed);
        Ok(changed)
    }

    /// Forgets the laser's obstacles in `cells` ([`OccupancyGrid::forget_seen_obstacles`]) and
    /// hands the changes to D* Lite; returns the cells whose [`Traversal`] changed.
    pub fn forget_seen_obstacles(&mut self, cells: &[Cell]) -> Vec<Cell> {
        let changed = self.grid.forget_seen_obstacles(cells);
        self.apply(&changed);
        changed
    }

    fn apply(&mut self, changed: &[Cell]) {
        if let Some(d) = &mut self.dstar {
            // Cannot fail: same grid, cells from it.
            let updated = d.update_cells(&self.grid, changed);
            debug_assert!(updated.is_ok());
        }
    }

    /// (Re)plans: D* Lite's `ComputeShortestPath` on what changed since the last plan, then
    /// the path from the vehicle's cell to the goal's cell as world points. When the
    /// vehicle's cell lies within an obstacle's inflation (not on the obstacle), the path
    /// first leaves the inflation by the shortest way ([`WorldPath::escape_cells`] > 0)
    /// instead of there being no path.
    pub fn plan(&mut self) -> Result<WorldPath, PlanError> {
        let Some(d) = &mut self.dstar else {
            return Err(PlanError::NoGoal);
        };
        let stats = d.compute_shortest_path();
        match d.path() {
            Ok(cells) => Ok(WorldPath {
                points: world_path(self.grid.geometry(), &cells, self.style),
                cells,
                cost_m: stats.cost * self.grid.geometry().resolution(),
                expansions: stats.expansions,
                escape_cells: 0,
            }),
            Err(PathError::NoPath { start, goal }) => {
                let start_blocked = self.grid.traversal(start) == Some(Traversal::Blocked);
                if start_blocked && let Some((cells, cost)) = escape(&self.grid, d, start) {
                    let escape_cells = cells
                        .iter()
                        .take_while(|&&c| self.grid.traversal(c) == Some(Traversal::Blocked))
                        .count();
                    return Ok(WorldPath {
                        points: world_path(self.grid.geometry(), &cells, self.style),
                        cells,
                        cost_m: cost * self.grid.geometry().resolution(),
                        expansions: stats.expansions,
                        escape_cells,
                    });
                }
                Err(PlanError::NoPath {
                    start,
                    goal,
                    start_blocked,
                    goal_blocked: self.grid.traversal(goal) == Some(Traversal::Blocked),
                })
            }
            Err(PathError::Broken { at }) => Err(PlanError::Broken { at }),
            Err(PathError::Stale) => Err(PlanError::Broken { at: d.start() }),
        }
    }
}

/// The way out when the vehicle's own cell lies within an obstacle's inflation (pushed
/// there by a wheel slip, a localisation jump, an obstacle that appeared beside it): D* Lite
/// has no path from a blocked cell, and a vehicle that refuses to move is no help at 2 a.m.
///
/// The shortest way (straight 1, diagonal sqrt 2, no corner cut past an occupied cell)
/// through cells that are blocked only by inflation, never through an occupied cell, to a
/// cell outside every inflation from which the goal is reachable; among exits equally near,
/// the one with the least cost to the goal; then D* Lite's path from there. Only the way out
/// counts in the choice, not the way on: minimising both would cut through the inflation
/// towards the goal, past the obstacle, instead of leaving it. The search (which ran
/// to exhaustion: the start could not be reached) settled every such cell. Bounded by the
/// inflation radius plus one cell, so it never crosses an obstacle's inflation, only leaves
/// it. `None` if there is no such way (the vehicle is on an occupied cell, or boxed in).
/// Returns the cells, start to goal, and the cost in cells.
fn escape(grid: &OccupancyGrid, d: &DStarLite, start: Cell) -> Option<(Vec<Cell>, f64)> {
    let geometry = *grid.geometry();
    if grid.state(start)? == CellState::Occupied {
        return None;
    }
    let reach = (grid.inflation_radius() / geometry.resolution()).ceil() as usize + 1;
    let side = 2 * reach + 1;
    let (c0, r0) = (
        start.col as isize - reach as isize,
        start.row as isize - reach as isize,
    );
    // Dijkstra over the (2 reach + 1)^2 window around the start (at most a few hundred cells).
    let local = |c: Cell| -> Option<usize> {
        let (dc, dr) = (c.col as isize - c0, c.row as isize - r0);
        (dc >= 0 && dr >= 0 && (dc as usize) < side && (dr as usize) < side)
            .then(|| dr as usize * side + dc as usize)
    };
    let cell_of = |i: usize| -> Option<Cell> {
        let col = c0 + (i % side) as isize;
        let row = r0 + (i / side) as isize;
        let cell = Cell::new(usize::try_from(col).ok()?, usize::try_from(row).ok()?);
        geometry.index(cell).map(|_| cell)
    };
    let passable = |c: Cell| grid.state(c).is_some_and(|s| s != CellState::Occupied);
    let mut dist = vec![f64::INFINITY; side * side];
    let mut prev = vec![usize::MAX; side * side];
    let mut done = vec![false; side * side];
    dist[local(start)?] = 0.0;
    // (length of the way out, cost to the goal from the exit, exit).
    let mut best: Option<(f64, f64, usize)> = None;
    const TIE: f64 = 1e-9;
    while let Some((u, du)) = dist
        .iter()
        .enumerate()
        .filter(|&(i, &x)| !done[i] && x.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, &x)| (i, x))
    {
        if best.is_some_and(|(b, _, _)| du > b + TIE) {
            break;
        }
        done[u] = true;
        let cu = cell_of(u)?;
        if grid.traversal(cu) != Some(Traversal::Blocked) {
            // Out of every inflation: an exit, if the goal is reachable from it.
            if let Some(g) = d.g(cu).filter(|g| g.is_finite())
                && best.is_none_or(|(_, bg, _)| g < bg)
            {
                best = Some((du, g, u));
            }
            continue;
        }
        for (dc, dr) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (Some(col), Some(row)) =
                (cu.col.checked_add_signed(dc), cu.row.checked_add_signed(dr))
            else {
                continue;
            };
            let cv = Cell::new(col, row);
            let Some(v) = local(cv) else { continue };
            if geometry.index(cv).is_none() || !passable(cv) {
                continue;
            }
            let diagonal = dc != 0 && dr != 0;
            if diagonal && !(passable(Cell::new(col, cu.row)) && passable(Cell::new(cu.col, row))) {
                continue;
            }
            let dv = du
                + if diagonal {
                    core::f64::consts::SQRT_2
                } else {
                    1.0
                };
            if dv < dist[v] {
                dist[v] = dv;
                prev[v] = u;
            }
        }
    }
    let (way_out, to_goal, exit) = best?;
    let total = way_out + to_goal;
    let mut way = vec![cell_of(exit)?];
    let mut i = exit;
    while prev[i] != usize::MAX {
        i = prev[i];
        way.push(cell_of(i)?);
    }
    way.reverse();
    let rest = d.path_from(cell_of(exit)?).ok()?;
    way.extend_from_slice(&rest[1..]);
    Some((way, total))
}

/// What is wrong with a vehicle pose given to the [`Planner`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PoseError {
    /// x, y or theta is NaN or infinite.
    NotFinite {
        /// The pose.
        pose: Pose2,
    },
    /// The position lies outside the grid.
    OutsideGrid {
        /// The pose.
        pose: Pose2,
        /// The grid.
        geometry: GridGeometry,
    },
}

impl fmt::Display for PoseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PoseError::NotFinite { pose } => write!(
                f,
                "pose (x {}, y {}, theta {}) is not finite",
                pose.x, pose.y, pose.theta
            ),
            PoseError::OutsideGrid { pose, geometry } => {
                let (x0, x1) = geometry.x_range();
                let (y0, y1) = geometry.y_range();
                write!(
                    f,
                    "position ({}, {}) m is outside the grid (x {x0} .. {x1} m, y {y0} .. {y1} m)",
                    pose.x, pose.y
                )
            }
        }
    }
}

impl std::error::Error for PoseError {}

/// Why [`Planner::set_goal`] refused (nothing changed).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum SetGoalError {
    /// The vehicle pose is not finite or lies outside the grid.
    Vehicle(PoseError),
    /// The goal is not finite or lies outside the grid.
    Goal(WorldToCellError),
}

impl fmt::Display for SetGoalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetGoalError::Vehicle(e) => write!(f, "planner: new goal refused: vehicle {e}"),
            SetGoalError::Goal(e) => write!(f, "planner: new goal refused: goal {e}"),
        }
    }
}

impl std::error::Error for SetGoalError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SetGoalError::Vehicle(e) => Some(e),
            SetGoalError::Goal(e) => Some(e),
        }
    }
}

/// Why [`Planner::set_pose`] refused (the start stays where it was).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum SetPoseError {
    /// The vehicle pose is not finite or lies outside the grid.
    Vehicle(PoseError),
}

impl fmt::Display for SetPoseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetPoseError::Vehicle(e) => write!(f, "planner: pose refused: vehicle {e}"),
        }
    }
}

impl std::error::Error for SetPoseError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SetPoseError::Vehicle(e) => Some(e),
        }
    }
}

/// Why [`Planner::plan`] has no path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PlanError {
    /// No goal was set.
    NoGoal,
    /// The goal cannot be reached on the current grid.
    NoPath {
        /// The vehicle's cell.
        start: Cell,
        /// The goal's cell.
        goal: Cell,
        /// The vehicle's cell is itself blocked (an obstacle within the inflation radius).
        start_blocked: bool,
        /// The goal's cell is blocked.
        goal_blocked: bool,
    },
    /// D* Lite's path descent failed (an internal inconsistency; not expected).
    Broken {
        /// Where the descent stopped.
        at: Cell,
    },
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanError::NoGoal => write!(f, "planner: no goal"),
            PlanError::NoPath {
                start,
                goal,
                start_blocked,
                goal_blocked,
            } => {
                write!(f, "planner: no path from {start} to {goal}")?;
                if *start_blocked {
                    write!(f, "; the vehicle's cell is within an obstacle's inflation")?;
                }
                if *goal_blocked {
                    write!(f, "; the goal's cell is within an obstacle's inflation")?;
                }
                Ok(())
            }
            PlanError::Broken { at } => {
                write!(f, "planner: path descent stopped at {at} (internal error)")
            }
        }
    }
}

impl std::error::Error for PlanError {}

#[cfg(test)]
mod test {
    use super::*;
    use crate::geometry::GridGeometry;
    use crate::map::GridMap;
    use crate::occupancy::GridConfig;

    /// A 10 x 8 m hall at 0.4 m, walls all round, a post at (4.2, 0.2).
    fn hall() -> Planner {
        hall_with_clearance(0.0)
    }

    /// [`hall`] with `clearance` (m) added to the inflation.
    fn hall_with_clearance(clearance: f64) -> Planner {
        let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
        let mut map = GridMap::new(g, CellState::Free);
        map.fill_rect(0.0, -4.0, 10.0, -3.6, CellState::Occupied);
        map.fill_rect(0.0, 3.6, 10.0, 4.0, CellState::Occupied);
        map.fill_rect(0.0, -4.0, 0.4, 4.0, CellState::Occupied);
        map.fill_rect(9.6, -4.0, 10.0, 4.0, CellState::Occupied);
        map.fill_rect(4.0, 0.0, 4.4, 0.4, CellState::Occupied);
        let config = GridConfig {
            clearance,
            ..GridConfig::default()
        };
        let grid = OccupancyGrid::from_map(&map, config).unwrap();
        Planner::new(grid, PathStyle::CellCentres)
    }

    fn pose(x: f64, y: f64) -> Pose2 {
        Pose2 { x, y, theta: 0.0 }
    }

    #[test]
    fn a_vehicle_inside_an_inflation_gets_a_path_that_leaves_it_first() {
        let mut p = hall();
        // Beside the post, inside its inflation, not on it.
        let start = pose(4.2 + 0.4, 0.2);
        let cell = p.grid().geometry().cell_at(start.x, start.y).unwrap();
        assert_eq!(p.grid().traversal(cell), Some(Traversal::Blocked));
        assert_ne!(p.grid().state(cell), Some(CellState::Occupied));
        p.set_goal(start, 8.0, 2.0).unwrap();
        let path = p.plan().expect("a way out and on to the goal");
        assert!(path.escape_cells >= 1, "{path:?}");
        assert_eq!(path.cells[0], cell);
        let goal = p.grid().geometry().cell_at(8.0, 2.0).unwrap();
        assert_eq!(*path.cells.last().unwrap(), goal);
        // The escape is the leading run of blocked cells; after it, no blocked cell, no
        // occupied cell anywhere, every step to a neighbour.
        for (i, c) in path.cells.iter().enumerate() {
            assert_ne!(p.grid().state(*c), Some(CellState::Occupied), "{c}");
            let blocked = p.grid().traversal(*c) == Some(Traversal::Blocked);
            assert_eq!(blocked, i < path.escape_cells, "cell {i} {c}");
        }
        for w in path.cells.windows(2) {
            let (dc, dr) = (w[0].col.abs_diff(w[1].col), w[0].row.abs_diff(w[1].row));
            assert!(dc <= 1 && dr <= 1 && dc + dr > 0, "{} -> {}", w[0], w[1]);
        }
        // Once out, the vehicle plans normally again.
        let out = path.cells[path.escape_cells];
        let c = p.grid().geometry().cell_center(out);
        p.set_pose(pose(c.0, c.1)).unwrap();
        let again = p.plan().unwrap();
        assert_eq!(again.escape_cells, 0);
    }

    #[test]
    fn the_way_out_leaves_the_obstacle_even_when_the_goal_lies_beyond_it() {
        // West of the post, the goal to the east: the way out goes away from the post, not
        // diagonally past it towards the goal.
        // An inflation of about 1 m (2.5 cells), the vehicle 2 cells west of the post.
        let mut p = hall_with_clearance(0.4);
        let post = (4.2, 0.2);
        let start = pose(post.0 - 0.8, post.1);
        p.set_goal(start, 8.0, 0.2).unwrap();
        let path = p.plan().unwrap();
        assert!(path.escape_cells >= 1);
        let g = *p.grid().geometry();
        let dist = |c: Cell| {
            let (x, y) = g.cell_center(c);
            (x - post.0).hypot(y - post.1)
        };
        for w in path.cells[..=path.escape_cells].windows(2) {
            assert!(
                dist(w[1]) >= dist(w[0]) - 1e-9,
                "the way out moves towards the post: {} ({:.2} m) -> {} ({:.2} m)",
                w[0],
                dist(w[0]),
                w[1],
                dist(w[1])
            );
        }
    }

    #[test]
    fn a_vehicle_on_an_obstacle_or_boxed_in_still_has_no_path() {
        let mut p = hall();
        // On the post itself.
        let on = pose(4.2, 0.2);
        p.set_goal(on, 8.0, 2.0).unwrap();
        assert!(matches!(
            p.plan(),
            Err(PlanError::NoPath {
                start_blocked: true,
                ..
            })
        ));
        // Boxed in: an obstacle ring seen by the laser all round, within the inflation.
        let mut p = hall();
        let start = pose(2.2, -2.2);
        let c = p.grid().geometry().cell_at(start.x, start.y).unwrap();
        for dc in -2isize..=2 {
            for dr in -2isize..=2 {
                if dc.abs() == 2 || dr.abs() == 2 {
                    let cell = Cell::new(
                        c.col.checked_add_signed(dc).unwrap(),
                        c.row.checked_add_signed(dr).unwrap(),
                    );
                    p.set_known(cell, CellState::Occupied).unwrap();
                }
            }
        }
        p.set_goal(start, 8.0, 2.0).unwrap();
        assert!(matches!(p.plan(), Err(PlanError::NoPath { .. })));
    }
}
