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
        let report = self
            .grid
            .mark_scan(sensor, ranges, start_angle, step, max_range)?;
        self.apply(&report.changed);
        Ok(report)
    }

    /// Edits the given map ([`OccupancyGrid::set_known`]) and hands the changes to D* Lite.
    pub fn set_known(&mut self, cell: Cell, state: CellState) -> Result<Vec<Cell>, SetCellError> {
        let changed = self.grid.set_known(cell, state)?;
        self.apply(&changed);
        Ok(changed)
    }

    fn apply(&mut self, changed: &[Cell]) {
        if let Some(d) = &mut self.dstar {
            // Cannot fail: same grid, cells from it.
            let updated = d.update_cells(&self.grid, changed);
            debug_assert!(updated.is_ok());
        }
    }

    /// (Re)plans: D* Lite's `ComputeShortestPath` on what changed since the last plan, then
    /// the path from the vehicle's cell to the goal's cell as world points.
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
            }),
            Err(PathError::NoPath { start, goal }) => Err(PlanError::NoPath {
                start,
                goal,
                start_blocked: self.grid.traversal(start) == Some(Traversal::Blocked),
                goal_blocked: self.grid.traversal(goal) == Some(Traversal::Blocked),
            }),
            Err(PathError::Broken { at }) => Err(PlanError::Broken { at }),
            Err(PathError::Stale) => Err(PlanError::Broken { at: d.start() }),
        }
    }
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
