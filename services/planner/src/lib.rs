//! The AGV's path planner (section 5 of Pratama et al.): an occupancy grid built from a given
//! map and the laser, and D* Lite on it, replanning incrementally when the laser finds an
//! obstacle the map did not have.
//!
//! A pure library: every input is an argument, nothing reads a clock or does I/O except the
//! explicit file loaders ([`map_server::load_map_server`], [`map_server::write_map_server`])
//! and the benchmark runner's timer ([`movingai::run_movingai`]). No input makes it panic:
//! bad files, cells outside the grid and NaN poses give typed errors.
//!
//! - [`OccupancyGrid`]: cells unknown / free / occupied (the paper's infinity / 0 / 1) at a
//!   configurable resolution (0.4 m by default), the given map kept apart from what the laser
//!   saw ([`OccupancyGrid::mark_scan`]), obstacles inflated by the footprint's circumradius
//!   plus a clearance, the changed cells reported for replanning, and an explicit
//!   [`UnknownPolicy`].
//! - [`DStarLite`]: the optimised D* Lite with km (Koenig and Likhachev 2002, Fig. 4; the
//!   paper's Fig. 6 omits km), 8-connected, no corner cutting, octile heuristic.
//! - [`astar()`] / [`AStar`] ([`mod@astar`]): the A* reference on the same graph.
//! - [`Planner`]: both in world coordinates; [`WorldPath`] is s1 ... sj of section 5.2.
//! - [`map_server`]: ROS map_server YAML + PGM, read and written.
//! - [`movingai`]: MovingAI `.map` / `.scen` benchmarks and [`movingai::run_movingai`].
//!
//! ```
//! use agv_planner::{CellState, GridConfig, GridGeometry, GridMap, OccupancyGrid, PathStyle, Planner};
//! use agv_model::Pose2;
//!
//! // A 10 x 8 m hall at 0.4 m, walls all round, nothing else known.
//! let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
//! let mut map = GridMap::new(g, CellState::Free);
//! map.fill_rect(0.0, -4.0, 10.0, -3.6, CellState::Occupied);
//! map.fill_rect(0.0, 3.6, 10.0, 4.0, CellState::Occupied);
//! map.fill_rect(0.0, -4.0, 0.4, 4.0, CellState::Occupied);
//! map.fill_rect(9.6, -4.0, 10.0, 4.0, CellState::Occupied);
//! let grid = OccupancyGrid::from_map(&map, GridConfig::default()).unwrap();
//! let mut planner = Planner::new(grid, PathStyle::DropCollinear);
//! let start = Pose2 { x: 1.65, y: -2.0, theta: 0.0 };
//! planner.set_goal(start, 8.0, 2.0).unwrap();
//! let path = planner.plan().unwrap();
//! assert!(path.points.len() >= 2 && path.cost_m > 6.0);
//! // A goal outside the hall is a typed error, not a panic.
//! assert!(planner.set_goal(start, 20.0, 0.0).is_err());
//! ```

#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod astar;
pub mod cost;
pub mod dstar;
pub mod geometry;
mod heap;
pub mod map;
pub mod map_server;
pub mod movingai;
pub mod occupancy;
pub mod path;
pub mod planner;

#[cfg(test)]
mod paper_scenario;

pub use astar::{AStar, AStarError, AStarResult, astar};
pub use cost::{CostMap, octile, path_cost};
pub use dstar::{
    DStarLite, DStarNewError, MoveStartError, PathError, SearchStats, UpdateCellsError,
};
pub use geometry::{Cell, DEFAULT_RESOLUTION, GeometryError, GridGeometry, WorldToCellError};
pub use map::{CellState, GridMap, GridMapError};
pub use occupancy::{
    FootprintCheckError, GridBuildError, GridConfig, OccupancyGrid, PAPER_FOOTPRINT, ScanError,
    ScanReport, SetCellError, Traversal, UnknownPolicy,
};
pub use path::{PathStyle, WorldPath, drop_collinear, world_path};
pub use planner::{PlanError, Planner, PoseError, SetGoalError, SetPoseError};
