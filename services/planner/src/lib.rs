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
//! - [`Node`] ([`mod@node`]): the `planner` process's policy (when to replan, what to
//!   publish), driven by time and inputs; [`mod@process`] is the process's loop around it
//!   (ports, WaitSet dispatch, counters), which `src/main.rs` calls. Its
//!   helpers: [`grid_from_config`] (the given map, or an all-unknown grid around the start),
//!   [`sensor_pose`], [`path_points`], [`near_any`] and [`export_grid`] (the grid for
//!   viewers, bounded in size).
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
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod astar;
pub mod cost;
pub mod dstar;
pub mod geometry;
mod heap;
pub mod map;
pub mod map_server;
pub mod movingai;
pub mod node;
pub mod occupancy;
pub mod path;
pub mod planner;
pub mod process;

#[cfg(test)]
mod paper_scenario;

pub use astar::{AStar, AStarError, AStarResult, astar};
pub use cost::{CostMap, octile, path_cost};
pub use dstar::{
    DStarLite, DStarNewError, MoveStartError, PathError, SearchStats, UpdateCellsError,
};
pub use geometry::{Cell, DEFAULT_RESOLUTION, GeometryError, GridGeometry, WorldToCellError};
pub use map::{CellState, GridMap, GridMapError};
pub use node::{Node, NodeParams, Output, Reason};
pub use occupancy::{
    FootprintCheckError, GridBuildError, GridConfig, OccupancyGrid, PAPER_FOOTPRINT, ScanError,
    ScanReport, SetCellError, Traversal, UnknownPolicy,
};
pub use path::{PathStyle, WorldPath, drop_collinear, world_path};
pub use planner::{PlanError, Planner, PoseError, SetGoalError, SetPoseError};

use std::path::PathBuf;

use agv_model::{Footprint, Pose2};

/// Edge of the all-unknown square grid centred on the start pose when `planner.map` is
/// empty, m (100 x 100 cells at the paper's 0.4 m).
pub const DEFAULT_UNKNOWN_EXTENT_M: f64 = 40.0;

/// The grid's parameters from the vehicle configuration: the footprint of `[vehicle]`
/// (length, width, axle offset), `planner.clearance_m`, and unknown cells planned through as
/// free (the paper's partially known environment: plan through the unknown, replan when the
/// laser finds an obstacle there).
pub fn grid_config_from_config(c: &agv_config::Config) -> GridConfig {
    GridConfig {
        footprint: Footprint {
            length: c.vehicle.length_m,
            width: c.vehicle.width_m,
            axle_offset: c.vehicle.axle_offset_m,
        },
        clearance: c.planner.clearance_m,
        unknown: UnknownPolicy::Free,
    }
}

/// Where the planner's grid came from ([`grid_from_config`]).
#[derive(Debug, Clone, PartialEq)]
pub enum MapSource {
    /// The given map, a ROS map_server YAML (the resolved path).
    File(PathBuf),
    /// No map configured: everything unknown, [`DEFAULT_UNKNOWN_EXTENT_M`] square around the
    /// start.
    Unknown,
}

/// Why [`grid_from_config`] failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum GridFromConfigError {
    /// The map file could not be loaded.
    Map(map_server::LoadMapError),
    /// The grid could not be built (footprint, clearance or resolution unusable).
    Grid(GridBuildError),
}

impl core::fmt::Display for GridFromConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GridFromConfigError::Map(e) => e.fmt(f),
            GridFromConfigError::Grid(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for GridFromConfigError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            GridFromConfigError::Map(e) => Some(e),
            GridFromConfigError::Grid(e) => Some(e),
        }
    }
}

/// The planner's grid from the vehicle configuration, at `planner.resolution_m`, with the
/// inflation of [`grid_config_from_config`]:
///
/// - `planner.map` set: that map_server map (a relative path is relative to the working
///   directory, as every path of the configuration: the launcher runs the process set from
///   the repository root, `agv demo` writes the path it exported), resampled conservatively
///   to the resolution ([`OccupancyGrid::from_map_at`]);
/// - `planner.map` empty: an all-unknown grid of [`DEFAULT_UNKNOWN_EXTENT_M`] x
///   [`DEFAULT_UNKNOWN_EXTENT_M`] centred on `[start]`.
pub fn grid_from_config(
    c: &agv_config::Config,
) -> Result<(OccupancyGrid, MapSource), GridFromConfigError> {
    let config = grid_config_from_config(c);
    let resolution = c.planner.resolution_m;
    if c.planner.map.is_empty() {
        let half = DEFAULT_UNKNOWN_EXTENT_M / 2.0;
        let geometry = GridGeometry::covering(
            resolution,
            c.start.x - half,
            c.start.y - half,
            DEFAULT_UNKNOWN_EXTENT_M,
            DEFAULT_UNKNOWN_EXTENT_M,
        )
        .map_err(|e| GridFromConfigError::Grid(GridBuildError::Geometry(e)))?;
        let grid = OccupancyGrid::new(geometry, config).map_err(GridFromConfigError::Grid)?;
        return Ok((grid, MapSource::Unknown));
    }
    let path = PathBuf::from(&c.planner.map);
    let map = map_server::load_map_server(&path).map_err(GridFromConfigError::Map)?;
    let grid =
        OccupancyGrid::from_map_at(&map, resolution, config).map_err(GridFromConfigError::Grid)?;
    Ok((grid, MapSource::File(path)))
}

/// The scanner's pose for the vehicle at `vehicle`: `offset` m (D of eq. (8),
/// `vehicle.laser_offset_m`) ahead along the heading, same heading.
pub fn sensor_pose(vehicle: Pose2, offset: f64) -> Pose2 {
    let (s, c) = vehicle.theta.sin_cos();
    Pose2 {
        x: vehicle.x + offset * c,
        y: vehicle.y + offset * s,
        theta: vehicle.theta,
    }
}

/// The points to publish for a planned path of `cells` (vehicle's cell to goal's cell) on
/// `geometry`, given to `emit` in order: the vehicle's own position `from` instead of the
/// first cell's centre, the goal's exact position `to` instead of the last one's, and the
/// centres in between with the inner points of straight runs dropped (the centres next to
/// the two ends are kept). Each end point lies in its end cell and is joined to the centre
/// of the neighbouring cell of the path, so every point of the polyline still lies in the
/// squares of traversable cells (on a diagonal, through the side cells the corner rule keeps
/// traversable): the inflation argument of [`occupancy`] holds for it. A path of one or two
/// cells becomes `[from, to]`; an empty one gives nothing.
pub fn path_points(
    geometry: &GridGeometry,
    cells: &[Cell],
    from: (f64, f64),
    to: (f64, f64),
    mut emit: impl FnMut((f64, f64)),
) {
    let n = cells.len();
    if n == 0 {
        return;
    }
    let dir = |a: Cell, b: Cell| (b.col as i64 - a.col as i64, b.row as i64 - a.row as i64);
    emit(from);
    for i in 1..n.saturating_sub(1) {
        let keep =
            i == 1 || i == n - 2 || dir(cells[i - 1], cells[i]) != dir(cells[i], cells[i + 1]);
        if keep {
            emit(geometry.cell_center(cells[i]));
        }
    }
    emit(to);
}

/// True if any of `cells` lies within `radius` cells (Chebyshev distance) of any of `path`.
pub fn near_any(cells: &[Cell], path: &[Cell], radius: usize) -> bool {
    let (Some(&first), false) = (path.first(), cells.is_empty()) else {
        return false;
    };
    // Bounding box of the path, grown by the radius: most changes fall outside it.
    let (mut c0, mut c1, mut r0, mut r1) = (first.col, first.col, first.row, first.row);
    for p in path {
        c0 = c0.min(p.col);
        c1 = c1.max(p.col);
        r0 = r0.min(p.row);
        r1 = r1.max(p.row);
    }
    let inside = |c: &Cell| {
        c.col + radius >= c0 && c.col <= c1 + radius && c.row + radius >= r0 && c.row <= r1 + radius
    };
    cells.iter().filter(|c| inside(c)).any(|c| {
        path.iter()
            .any(|p| c.col.abs_diff(p.col) <= radius && c.row.abs_diff(p.row) <= radius)
    })
}

/// How [`export_grid`] laid the grid out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridExport {
    /// Grid cells per exported cell along each axis (1: not downsampled).
    pub factor: usize,
    /// Exported columns.
    pub width: usize,
    /// Exported rows.
    pub height: usize,
    /// Exported cell edge, m (`factor` x the grid's).
    pub resolution: f64,
    /// World (x, y) of the exported grid's corner: the grid's own origin.
    pub origin: (f64, f64),
}

/// Writes the [`Traversal::code`]s of `grid` (row-major, row 0 at the bottom: the layout of
/// the `agv::v1::OccupancyGrid` sample) into `out`, which holds `max_cells` or more. A grid of
/// more than `max_cells` cells is downsampled by the smallest integer factor k that fits:
/// each exported cell covers k x k grid cells (fewer at the far edges) and is blocked if any
/// of them is, else unknown if any is, else free (the conservative order: a viewer never
/// sees free space where the planner sees an obstacle). Allocation-free.
pub fn export_grid(grid: &OccupancyGrid, max_cells: usize, out: &mut [u8]) -> GridExport {
    let g = grid.geometry();
    let (w, h) = (g.width(), g.height());
    let cap = max_cells.min(out.len()).max(1);
    let mut k = 1usize;
    while w.div_ceil(k) * h.div_ceil(k) > cap {
        k += 1;
    }
    let (ew, eh) = (w.div_ceil(k), h.div_ceil(k));
    for er in 0..eh {
        for ec in 0..ew {
            let mut worst = Traversal::Free;
            'block: for row in er * k..((er + 1) * k).min(h) {
                for col in ec * k..((ec + 1) * k).min(w) {
                    match grid.traversal(Cell { col, row }) {
                        Some(Traversal::Blocked) => {
                            worst = Traversal::Blocked;
                            break 'block;
                        }
                        Some(Traversal::Unknown) | None => worst = Traversal::Unknown,
                        Some(Traversal::Free) => {}
                    }
                }
            }
            out[er * ew + ec] = worst.code();
        }
    }
    GridExport {
        factor: k,
        width: ew,
        height: eh,
        resolution: g.resolution() * k as f64,
        origin: g.origin(),
    }
}

#[cfg(test)]
mod adapter_test {
    use super::*;

    fn hall() -> GridMap {
        let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
        let mut map = GridMap::new(g, CellState::Free);
        map.fill_rect(4.0, -4.0, 4.4, 1.0, CellState::Occupied);
        map
    }

    #[test]
    fn the_grid_comes_from_the_map_or_is_unknown_around_the_start() {
        let dir = std::env::temp_dir().join(format!("agv-planner-adapter-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        map_server::write_map_server(&dir, "hall", &hall()).unwrap();
        let mut c = agv_config::Config::default();
        c.planner.map = dir.join("hall.yaml").display().to_string();
        let (grid, source) = grid_from_config(&c).unwrap();
        assert_eq!(source, MapSource::File(dir.join("hall.yaml")));
        assert_eq!(
            (grid.geometry().width(), grid.geometry().height()),
            (25, 20)
        );
        assert_eq!(
            grid.state(grid.geometry().cell_at(4.2, 0.0).unwrap()),
            Some(CellState::Occupied)
        );
        c.planner.map = dir.join("missing.yaml").display().to_string();
        let e = grid_from_config(&c).unwrap_err().to_string();
        assert!(
            e.contains("missing.yaml") && e.contains("cannot read"),
            "{e}"
        );
        c.planner.map.clear();
        let (grid, source) = grid_from_config(&c).unwrap();
        assert_eq!(source, MapSource::Unknown);
        let g = grid.geometry();
        assert_eq!((g.width(), g.height()), (100, 100));
        assert_eq!(g.cell_at(c.start.x, c.start.y).unwrap(), Cell::new(50, 50));
        assert_eq!(grid.traversal(Cell::new(3, 3)), Some(Traversal::Unknown));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn sensor_pose_and_path_points() {
        let p = sensor_pose(
            Pose2 {
                x: 1.0,
                y: 2.0,
                theta: core::f64::consts::FRAC_PI_2,
            },
            0.35,
        );
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 2.35).abs() < 1e-12);
        let g = GridGeometry::new(0.4, 0.0, 0.0, 10, 10).unwrap();
        let c = |col, row| Cell::new(col, row);
        let run = |cells: &[Cell]| {
            let mut out = Vec::new();
            path_points(&g, cells, (0.1, 0.3), (3.9, 1.1), |p| out.push(p));
            out
        };
        let centre = |col, row| g.cell_center(Cell::new(col, row));
        // A straight run, a corner, a diagonal run: the run's inner centres go, the centres
        // next to the ends stay.
        let cells = [
            c(0, 0),
            c(1, 0),
            c(2, 0),
            c(3, 0),
            c(4, 1),
            c(5, 2),
            c(6, 2),
            c(7, 2),
            c(8, 2),
            c(9, 2),
        ];
        assert_eq!(
            run(&cells),
            [
                (0.1, 0.3),
                centre(1, 0),
                centre(3, 0),
                centre(5, 2),
                centre(8, 2),
                (3.9, 1.1)
            ]
        );
        assert_eq!(run(&cells[..2]), [(0.1, 0.3), (3.9, 1.1)]);
        assert_eq!(run(&cells[..1]), [(0.1, 0.3), (3.9, 1.1)]);
        assert!(run(&[]).is_empty());
    }

    #[test]
    fn near_any_uses_chebyshev_distance() {
        let path = [Cell::new(2, 2), Cell::new(3, 2), Cell::new(4, 3)];
        assert!(near_any(&[Cell::new(3, 2)], &path, 0));
        assert!(near_any(&[Cell::new(5, 4)], &path, 1));
        assert!(!near_any(&[Cell::new(6, 4)], &path, 1));
        assert!(!near_any(&[Cell::new(0, 0)], &path, 1));
        assert!(!near_any(&[], &path, 3));
        assert!(!near_any(&[Cell::new(2, 2)], &[], 3));
    }

    #[test]
    fn export_fits_and_is_conservative() {
        let grid = OccupancyGrid::from_map(&hall(), GridConfig::default()).unwrap();
        let mut out = vec![0u8; 1000];
        let e = export_grid(&grid, 1000, &mut out);
        assert_eq!((e.factor, e.width, e.height), (1, 25, 20));
        assert_eq!(out[5 * 25 + 10], Traversal::Blocked.code());
        assert_eq!(out[5 * 25 + 20], Traversal::Free.code());
        // 500 cells into 100: factor 3 (9 x 7 = 63), every block with a blocked cell blocked.
        let e = export_grid(&grid, 100, &mut out);
        assert_eq!((e.factor, e.width, e.height), (3, 9, 7));
        assert!((e.resolution - 1.2).abs() < 1e-12);
        for er in 0..e.height {
            for ec in 0..e.width {
                let any_blocked = (er * 3..(er * 3 + 3).min(20)).any(|r| {
                    (ec * 3..(ec * 3 + 3).min(25))
                        .any(|c| grid.traversal(Cell::new(c, r)) == Some(Traversal::Blocked))
                });
                assert_eq!(
                    out[er * e.width + ec] == Traversal::Blocked.code(),
                    any_blocked
                );
            }
        }
    }
}
