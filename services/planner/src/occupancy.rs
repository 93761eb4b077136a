//! The planner's occupancy grid: the given map, what the laser saw, and the obstacles inflated
//! by the vehicle's footprint (section 5.1 of the paper).
//!
//! # Layers
//!
//! Each cell holds two [`CellState`]s: `known`, from the given map, and `seen`, the last thing
//! the laser said about it. The cell is occupied if either layer says occupied, free if either
//! says free (and none occupied), unknown otherwise. So the laser never erases a wall of the
//! given map (a beam through a known wall, or a miss, only writes the `seen` layer), while a
//! laser-seen obstacle is cleared again when a later beam passes through its cell (an obstacle
//! that went away).
//!
//! # Inflation: why the circumradius
//!
//! The planner searches over cell positions, not headings, and the vehicle turns where the path
//! turns (the reference of eq. (35) changes heading at each point s_i), so the body can take
//! any heading at any point of the path. The footprint's circumradius R (the circle around the
//! reference point that holds the whole body, [`Footprint::circumradius`]; 0.583 m for 100 x
//! 60 cm) is the only heading-free bound. A half-width inflation would need a heading-aware
//! check along every segment *and* a check of every turn, which a 2-D grid search cannot make;
//! it would let a path lead the body into a wall while turning. So a cell is blocked when the
//! square of an occupied cell lies within R + clearance of *any point* of its own square:
//! cells at offset (dx, dy) with `resolution * hypot(max(|dx| - 1, 0), max(|dy| - 1, 0)) <=
//! R + clearance`. The path runs through cell centres and, on diagonals, through the corner two
//! traversable cells share (the corner rule keeps both side cells traversable), so every point
//! of the path lies in the square of a traversable cell, and the circle of radius R around it
//! (hence the body) does not reach any occupied cell. At the paper's 0.4 m grid that is a 5 x 5
//! block around each occupied cell. The clearance adds room for tracking error.
//!
//! Only the reference point is subject to the [`UnknownPolicy`]; unknown cells are not inflated.
//!
//! # Laser beams
//!
//! [`OccupancyGrid::mark_scan`] walks each beam through the grid with an exact grid traversal
//! (Amanatides and Woo's DDA: every cell the segment passes through) and marks the cell of the
//! echo occupied, after clearing the cells before it. All beams of a scan are cleared first and
//! the echoes marked after, so an echo wins over a neighbouring beam that grazes its cell.
//! **Beams without an echo** (range 0, negative, NaN, or beyond the maximum range) **clear
//! nothing**: an LMS151 also reports 0 for a dazzled beam or a dark or shiny surface at short
//! range, so "no echo" does not prove the space is empty, and clearing up to the maximum range
//! would erase obstacles just seen through such a beam.

use core::fmt;

use agv_model::{Footprint, Pose2};
use serde::Serialize;

use crate::cost::CostMap;
use crate::geometry::{Cell, GeometryError, GridGeometry};
use crate::map::{CellState, GridMap};

/// How the planner treats unknown cells.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum UnknownPolicy {
    /// As free: the paper's partially known environment (plan through the unknown, replan
    /// when the laser finds an obstacle there).
    Free,
    /// Traversable with this weight (finite, at least 1): a move into or out of an unknown
    /// cell costs this many times a move between free cells.
    Penalty(f64),
    /// Not traversable: the vehicle only goes where the map or the laser said free.
    Blocked,
}

/// How the planner sees a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Traversal {
    /// Free, and no occupied cell within the inflation.
    Free,
    /// Unknown, and no occupied cell within the inflation (cost set by the [`UnknownPolicy`]).
    Unknown,
    /// Occupied, or an occupied cell lies within the inflation.
    Blocked,
}

impl Traversal {
    /// The code of the `agv::v1::OccupancyGrid` sample: 100 blocked ("occupied or inside the
    /// footprint inflation"), 255 unknown, 0 free.
    pub fn code(self) -> u8 {
        match self {
            Traversal::Free => 0,
            Traversal::Unknown => 255,
            Traversal::Blocked => 100,
        }
    }
}

/// The grid's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridConfig {
    /// The vehicle body; obstacles are inflated by its circumradius.
    pub footprint: Footprint,
    /// Extra clearance added to the circumradius, m (>= 0).
    pub clearance: f64,
    /// How unknown cells are planned through.
    pub unknown: UnknownPolicy,
}

/// The paper's body: 100 x 60 cm, the reference point (axle centre) at the body centre.
pub const PAPER_FOOTPRINT: Footprint = Footprint {
    length: 1.0,
    width: 0.6,
    axle_offset: 0.0,
};

impl Default for GridConfig {
    /// The paper's vehicle ([`PAPER_FOOTPRINT`]), no extra clearance, unknown as free.
    fn default() -> Self {
        GridConfig {
            footprint: PAPER_FOOTPRINT,
            clearance: 0.0,
            unknown: UnknownPolicy::Free,
        }
    }
}

impl GridConfig {
    /// The inflation radius: circumradius + clearance, m.
    pub fn inflation_radius(&self) -> f64 {
        self.footprint.circumradius() + self.clearance
    }
}

/// How far beyond the measured range the echo's cell is looked up, m: an echo exactly on a
/// cell boundary (a wall face on a cell edge, as a simulator produces) marks the cell behind
/// the boundary, the obstacle's, not the free cell in front of it. Far below a scanner's
/// noise (an LMS151's is about 2 cm), so it changes nothing for real data.
pub const ECHO_DEPTH: f64 = 1e-3;

/// Largest inflation, in cells, [`OccupancyGrid`] accepts (the radius divided by the
/// resolution).
pub const MAX_INFLATION_CELLS: f64 = 256.0;

/// Why an [`OccupancyGrid`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum GridBuildError {
    /// The geometry is invalid (e.g. resampling to a bad resolution).
    Geometry(GeometryError),
    /// The footprint's length or width is not positive and finite, or its axle offset not
    /// finite.
    BadFootprint {
        /// The footprint.
        length: f64,
        /// Width, m.
        width: f64,
        /// Axle offset, m.
        axle_offset: f64,
    },
    /// The clearance is negative or not finite.
    BadClearance {
        /// The clearance, m.
        clearance: f64,
    },
    /// The unknown-cell penalty is below 1 or not finite.
    BadPenalty {
        /// The weight.
        weight: f64,
    },
    /// The inflation radius is more than [`MAX_INFLATION_CELLS`] cells.
    InflationTooLarge {
        /// Radius, m.
        radius: f64,
        /// Resolution, m.
        resolution: f64,
    },
}

impl fmt::Display for GridBuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GridBuildError::Geometry(e) => e.fmt(f),
            GridBuildError::BadFootprint {
                length,
                width,
                axle_offset,
            } => write!(
                f,
                "occupancy grid: footprint {length} x {width} m (axle offset {axle_offset} m) is not a positive finite size"
            ),
            GridBuildError::BadClearance { clearance } => write!(
                f,
                "occupancy grid: clearance {clearance} m is not a finite number >= 0"
            ),
            GridBuildError::BadPenalty { weight } => write!(
                f,
                "occupancy grid: unknown-cell weight {weight} is not a finite number >= 1"
            ),
            GridBuildError::InflationTooLarge { radius, resolution } => write!(
                f,
                "occupancy grid: inflation radius {radius} m is more than {MAX_INFLATION_CELLS} cells of {resolution} m"
            ),
        }
    }
}

impl std::error::Error for GridBuildError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            GridBuildError::Geometry(e) => Some(e),
            _ => None,
        }
    }
}

impl From<GeometryError> for GridBuildError {
    fn from(e: GeometryError) -> Self {
        GridBuildError::Geometry(e)
    }
}

/// Why [`OccupancyGrid::mark_scan`] refused a scan (the grid is unchanged).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ScanError {
    /// The sensor pose has a NaN or infinite component.
    NotFinitePose {
        /// The pose.
        pose: Pose2,
    },
    /// The start angle or the angle step is NaN or infinite.
    NotFiniteAngles {
        /// Start angle, rad.
        start_angle: f64,
        /// Step, rad.
        step: f64,
    },
    /// The maximum range is not a positive finite number.
    BadMaxRange {
        /// The maximum range, m.
        max_range: f64,
    },
}

impl fmt::Display for ScanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScanError::NotFinitePose { pose } => write!(
                f,
                "laser scan: sensor pose (x {}, y {}, theta {}) is not finite; scan ignored",
                pose.x, pose.y, pose.theta
            ),
            ScanError::NotFiniteAngles { start_angle, step } => write!(
                f,
                "laser scan: start angle {start_angle} rad or step {step} rad is not finite; scan ignored"
            ),
            ScanError::BadMaxRange { max_range } => write!(
                f,
                "laser scan: maximum range {max_range} m is not a positive finite number; scan ignored"
            ),
        }
    }
}

impl std::error::Error for ScanError {}

/// Why a cell edit was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SetCellError {
    /// The cell is outside the grid.
    OutsideGrid {
        /// The cell.
        cell: Cell,
        /// Columns of the grid.
        width: usize,
        /// Rows of the grid.
        height: usize,
    },
}

impl fmt::Display for SetCellError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetCellError::OutsideGrid {
                cell,
                width,
                height,
            } => write!(
                f,
                "occupancy grid: {cell} is outside the {width} x {height} grid"
            ),
        }
    }
}

impl std::error::Error for SetCellError {}

/// Why [`OccupancyGrid::footprint_collision`] could not check a pose.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum FootprintCheckError {
    /// The pose has a NaN or infinite component.
    NotFinitePose {
        /// The pose.
        pose: Pose2,
    },
}

impl fmt::Display for FootprintCheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FootprintCheckError::NotFinitePose { pose } => write!(
                f,
                "footprint check: pose (x {}, y {}, theta {}) is not finite",
                pose.x, pose.y, pose.theta
            ),
        }
    }
}

impl std::error::Error for FootprintCheckError {}

/// What one [`OccupancyGrid::mark_scan`] did.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ScanReport {
    /// Cells whose [`Traversal`] changed (inflation included): give them to
    /// [`DStarLite::update_cells`](crate::DStarLite::update_cells).
    pub changed: Vec<Cell>,
    /// Beams with an echo inside the grid (their cell marked occupied).
    pub hits: usize,
    /// Beams with an echo outside the grid (cleared up to the grid's edge).
    pub hits_outside: usize,
    /// Beams without an echo (range <= 0, NaN, or beyond the maximum): ignored.
    pub no_echo: usize,
    /// The cells of the echoes inside the grid, in beam order (a cell hit by several beams
    /// once per beam): the cells this scan saw occupied, for the caller's own bookkeeping
    /// (the planner node's decay of laser obstacles no longer seen).
    pub echoes: Vec<Cell>,
    /// Echoes whose cell was not marked because the caller's check refused them
    /// ([`OccupancyGrid::mark_scan_with`]).
    pub unconfirmed: usize,
}

/// The planner's grid. See the [module documentation](self) for the layers, the inflation and
/// the treatment of laser beams.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    geometry: GridGeometry,
    config: GridConfig,
    /// Cell offsets blocked by an occupied cell at (0, 0).
    offsets: Vec<(isize, isize)>,
    known: Vec<CellState>,
    seen: Vec<CellState>,
    /// Occupied cells whose inflation covers this cell.
    near: Vec<u32>,
    /// Cached traversal class, to report only real changes.
    class: Vec<Traversal>,
    stamp: Vec<u32>,
    stamp_gen: u32,
}

fn effective(known: CellState, seen: CellState) -> CellState {
    use CellState::*;
    match (known, seen) {
        (Occupied, _) | (_, Occupied) => Occupied,
        (Free, _) | (_, Free) => Free,
        _ => Unknown,
    }
}

impl OccupancyGrid {
    /// An all-unknown grid.
    pub fn new(
        geometry: GridGeometry,
        config: GridConfig,
    ) -> Result<OccupancyGrid, GridBuildError> {
        let f = config.footprint;
        let finite_size = f.length.is_finite()
            && f.length > 0.0
            && f.width.is_finite()
            && f.width > 0.0
            && f.axle_offset.is_finite();
        if !finite_size {
            return Err(GridBuildError::BadFootprint {
                length: f.length,
                width: f.width,
                axle_offset: f.axle_offset,
            });
        }
        if !(config.clearance.is_finite() && config.clearance >= 0.0) {
            return Err(GridBuildError::BadClearance {
                clearance: config.clearance,
            });
        }
        if let UnknownPolicy::Penalty(w) = config.unknown
            && !(w.is_finite() && w >= 1.0)
        {
            return Err(GridBuildError::BadPenalty { weight: w });
        }
        let radius = config.inflation_radius();
        let res = geometry.resolution();
        if !(radius.is_finite() && radius / res <= MAX_INFLATION_CELLS) {
            return Err(GridBuildError::InflationTooLarge {
                radius,
                resolution: res,
            });
        }
        let reach = (radius / res).floor() as isize + 1;
        let mut offsets = Vec::new();
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let gx = (dx.abs() - 1).max(0) as f64;
                let gy = (dy.abs() - 1).max(0) as f64;
                if res * gx.hypot(gy) <= radius {
                    offsets.push((dx, dy));
                }
            }
        }
        let n = geometry.len();
        Ok(OccupancyGrid {
            geometry,
            config,
            offsets,
            known: vec![CellState::Unknown; n],
            seen: vec![CellState::Unknown; n],
            near: vec![0; n],
            class: vec![Traversal::Unknown; n],
            stamp: vec![0; n],
            stamp_gen: 0,
        })
    }

    /// A grid with `map` as the given map, on the map's own geometry.
    pub fn from_map(map: &GridMap, config: GridConfig) -> Result<OccupancyGrid, GridBuildError> {
        let mut grid = OccupancyGrid::new(*map.geometry(), config)?;
        let mut touched = Vec::new();
        for (i, &state) in map.cells().iter().enumerate() {
            grid.write(i, Some(state), None, &mut touched);
        }
        grid.settle(touched);
        Ok(grid)
    }

    /// A grid of cell edge `resolution` covering `map` (same origin), with the map resampled
    /// onto it conservatively ([`GridMap::resample`]) as the given map.
    pub fn from_map_at(
        map: &GridMap,
        resolution: f64,
        config: GridConfig,
    ) -> Result<OccupancyGrid, GridBuildError> {
        let g = map.geometry();
        let (x0, x1) = g.x_range();
        let (y0, y1) = g.y_range();
        let geometry = GridGeometry::covering(resolution, x0, y0, x1 - x0, y1 - y0)?;
        OccupancyGrid::from_map(&map.resample(geometry), config)
    }

    /// Where the grid lies.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The parameters.
    pub fn config(&self) -> &GridConfig {
        &self.config
    }

    /// The inflation radius in m (circumradius + clearance).
    pub fn inflation_radius(&self) -> f64 {
        self.config.inflation_radius()
    }

    /// Occupied if the given map or the laser says so, free if either says free, else
    /// unknown; `None` outside the grid.
    pub fn state(&self, cell: Cell) -> Option<CellState> {
        let i = self.geometry.index(cell)?;
        Some(effective(self.known[i], self.seen[i]))
    }

    /// The given map's value of `cell`.
    pub fn known_state(&self, cell: Cell) -> Option<CellState> {
        self.geometry.index(cell).map(|i| self.known[i])
    }

    /// What the laser last said about `cell` (unknown if never seen).
    pub fn seen_state(&self, cell: Cell) -> Option<CellState> {
        self.geometry.index(cell).map(|i| self.seen[i])
    }

    /// How the planner sees `cell`; `None` outside the grid.
    pub fn traversal(&self, cell: Cell) -> Option<Traversal> {
        self.geometry.index(cell).map(|i| self.class[i])
    }

    /// The given map (known obstacles), without what the laser saw.
    pub fn known_map(&self) -> GridMap {
        GridMap::from_cells(self.geometry, self.known.clone())
            .unwrap_or_else(|_| GridMap::new(self.geometry, CellState::Unknown))
    }

    /// Given map and laser combined ([`state`](OccupancyGrid::state) of every cell), without
    /// inflation.
    pub fn to_map(&self) -> GridMap {
        let cells = self
            .known
            .iter()
            .zip(&self.seen)
            .map(|(&k, &s)| effective(k, s))
            .collect();
        GridMap::from_cells(self.geometry, cells)
            .unwrap_or_else(|_| GridMap::new(self.geometry, CellState::Unknown))
    }

    /// The [`Traversal::code`] of every cell, row-major, row 0 at the bottom: the `cells` of an
    /// `agv::v1::OccupancyGrid` sample.
    pub fn traversal_codes(&self) -> Vec<u8> {
        self.class.iter().map(|c| c.code()).collect()
    }

    /// Sets a cell of the given map; returns the cells whose [`Traversal`] changed.
    pub fn set_known(&mut self, cell: Cell, state: CellState) -> Result<Vec<Cell>, SetCellError> {
        let i = self.index_or_err(cell)?;
        let mut touched = Vec::new();
        self.write(i, Some(state), None, &mut touched);
        Ok(self.settle(touched))
    }

    /// Sets what the laser knows about a cell (as a scan would); returns the cells whose
    /// [`Traversal`] changed.
    pub fn set_seen(&mut self, cell: Cell, state: CellState) -> Result<Vec<Cell>, SetCellError> {
        let i = self.index_or_err(cell)?;
        let mut touched = Vec::new();
        self.write(i, None, Some(state), &mut touched);
        Ok(self.settle(touched))
    }

    /// Forgets everything the laser saw; returns the cells whose [`Traversal`] changed.
    pub fn clear_seen(&mut self) -> Vec<Cell> {
        let mut touched = Vec::new();
        for i in 0..self.seen.len() {
            if self.seen[i] != CellState::Unknown {
                self.write(i, None, Some(CellState::Unknown), &mut touched);
            }
        }
        self.settle(touched)
    }

    /// Forgets the laser's obstacles in `cells`: each cell whose laser layer says occupied
    /// goes back to unknown in that layer (so to what the given map says: a wall of the given
    /// map stays a wall); other cells, and cells outside the grid, are left alone. Returns the
    /// cells whose [`Traversal`] changed.
    pub fn forget_seen_obstacles(&mut self, cells: &[Cell]) -> Vec<Cell> {
        let mut touched = Vec::new();
        for &c in cells {
            if let Some(i) = self.geometry.index(c)
                && self.seen[i] == CellState::Occupied
            {
                self.write(i, None, Some(CellState::Unknown), &mut touched);
            }
        }
        self.settle(touched)
    }

    fn index_or_err(&self, cell: Cell) -> Result<usize, SetCellError> {
        self.geometry.index(cell).ok_or(SetCellError::OutsideGrid {
            cell,
            width: self.geometry.width(),
            height: self.geometry.height(),
        })
    }

    /// Writes a layer value of cell `i` and keeps the inflation counts; pushes the indices
    /// whose class may have changed.
    fn write(
        &mut self,
        i: usize,
        known: Option<CellState>,
        seen: Option<CellState>,
        touched: &mut Vec<usize>,
    ) {
        let before = effective(self.known[i], self.seen[i]);
        if let Some(k) = known {
            self.known[i] = k;
        }
        if let Some(s) = seen {
            self.seen[i] = s;
        }
        let after = effective(self.known[i], self.seen[i]);
        if before == after {
            return;
        }
        touched.push(i);
        let was = before == CellState::Occupied;
        let is = after == CellState::Occupied;
        if was == is {
            return;
        }
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let (col, row) = (i % w, i / w);
        for &(dx, dy) in &self.offsets {
            let (Some(c), Some(r)) = (col.checked_add_signed(dx), row.checked_add_signed(dy))
            else {
                continue;
            };
            if c >= w || r >= h {
                continue;
            }
            let j = r * w + c;
            if is {
                self.near[j] = self.near[j].saturating_add(1);
            } else {
                self.near[j] = self.near[j].saturating_sub(1);
            }
            touched.push(j);
        }
    }

    /// Recomputes the class of the touched cells; returns those that changed, each once.
    fn settle(&mut self, touched: Vec<usize>) -> Vec<Cell> {
        self.stamp_gen = self.stamp_gen.wrapping_add(1);
        if self.stamp_gen == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.stamp_gen = 1;
        }
        let mut changed = Vec::new();
        for i in touched {
            if self.stamp[i] == self.stamp_gen {
                continue;
            }
            self.stamp[i] = self.stamp_gen;
            let class = if self.near[i] > 0 {
                Traversal::Blocked
            } else if effective(self.known[i], self.seen[i]) == CellState::Unknown {
                Traversal::Unknown
            } else {
                Traversal::Free
            };
            if class != self.class[i] {
                self.class[i] = class;
                changed.push(self.geometry.cell_of(i));
            }
        }
        changed
    }

    /// Enters one laser scan taken from `sensor` (the scanner's pose in the world frame; the
    /// vehicle pose moved by the sensor offset D along the heading, eq. (8)). Beam `i` points
    /// at `sensor.theta + start_angle + i * step` (REP-103, 0 straight ahead, counter-clockwise
    /// positive, as in the `agv::v1::LaserScan` sample; eq. (8)'s rotation
    /// `[sin, cos; -cos, sin]` is R(theta - 90 deg), i.e. the paper counts the scan angle from
    /// the sensor's right, so pass its start angle minus 90 deg) and measured `ranges[i]` m.
    ///
    /// A beam with `0 < range <= max_range` clears the cells it passes through before its echo
    /// and marks the echo's cell (looked up [`ECHO_DEPTH`] beyond the range) occupied (in the laser layer); other beams are ignored (see
    /// the [module documentation](self)). Returns the cells whose [`Traversal`] changed.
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

    /// [`OccupancyGrid::mark_scan`] where `confirmed` decides, per echo (the grid index of
    /// its cell, once per beam), whether the echo's cell is marked occupied: an echo it
    /// refuses still clears the cells its beam passed through before it, and leaves its own
    /// cell as it was (listed in [`ScanReport::echoes`], counted in
    /// [`ScanReport::unconfirmed`]). The planner node uses it to mark only obstacles that
    /// persist (`planner.laser_confirm_s`).
    pub fn mark_scan_with(
        &mut self,
        sensor: Pose2,
        ranges: &[f32],
        start_angle: f64,
        step: f64,
        max_range: f64,
        mut confirmed: impl FnMut(usize) -> bool,
    ) -> Result<ScanReport, ScanError> {
        if !(sensor.x.is_finite() && sensor.y.is_finite() && sensor.theta.is_finite()) {
            return Err(ScanError::NotFinitePose { pose: sensor });
        }
        if !(start_angle.is_finite() && step.is_finite()) {
            return Err(ScanError::NotFiniteAngles { start_angle, step });
        }
        if !(max_range.is_finite() && max_range > 0.0) {
            return Err(ScanError::BadMaxRange { max_range });
        }
        let mut report = ScanReport::default();
        let mut touched = Vec::new();
        let mut hits: Vec<usize> = Vec::new();
        let mut free: Vec<usize> = Vec::new();
        for (i, &r) in ranges.iter().enumerate() {
            let r = f64::from(r);
            if !(r.is_finite() && r > 0.0 && r <= max_range) {
                report.no_echo += 1;
                continue;
            }
            let a = sensor.theta + start_angle + i as f64 * step;
            if !a.is_finite() {
                report.no_echo += 1;
                continue;
            }
            let (s, c) = a.sin_cos();
            let r = r + ECHO_DEPTH;
            let (x1, y1) = (sensor.x + r * c, sensor.y + r * s);
            let hit = self.geometry.cell_at(x1, y1).ok();
            let hit_index = hit.and_then(|h| self.geometry.index(h));
            match hit_index {
                Some(h) => {
                    report.hits += 1;
                    hits.push(h);
                }
                None => report.hits_outside += 1,
            }
            traverse(&self.geometry, (sensor.x, sensor.y), (x1, y1), |cell| {
                if let Some(j) = self.geometry.index(cell)
                    && Some(j) != hit_index
                {
                    free.push(j);
                }
            });
        }
        for j in free {
            if self.seen[j] != CellState::Free {
                self.write(j, None, Some(CellState::Free), &mut touched);
            }
        }
        report.echoes.reserve(hits.len());
        for j in hits {
            report.echoes.push(self.geometry.cell_of(j));
            if !confirmed(j) {
                report.unconfirmed += 1;
                continue;
            }
            if self.seen[j] != CellState::Occupied {
                self.write(j, None, Some(CellState::Occupied), &mut touched);
            }
        }
        report.changed = self.settle(touched);
        Ok(report)
    }

    /// The first occupied cell (given map or laser, not inflation) that the body at `pose`
    /// overlaps, `None` if it overlaps none. Touching a cell's edge is not overlapping. Cells
    /// outside the grid are not checked.
    pub fn footprint_collision(
        &self,
        pose: Pose2,
        footprint: &Footprint,
    ) -> Result<Option<Cell>, FootprintCheckError> {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(FootprintCheckError::NotFinitePose { pose });
        }
        let corners = footprint.corners(pose);
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in &corners {
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
        let g = &self.geometry;
        let (gx0, gy0) = g.grid_coords(xmin, ymin);
        let (gx1, gy1) = g.grid_coords(xmax, ymax);
        let clamp = |v: f64, n: usize| v.floor().clamp(0.0, n as f64 - 1.0) as usize;
        if gx1 < 0.0 || gy1 < 0.0 || gx0 >= g.width() as f64 || gy0 >= g.height() as f64 {
            return Ok(None);
        }
        let (c0, c1) = (clamp(gx0, g.width()), clamp(gx1, g.width()));
        let (r0, r1) = (clamp(gy0, g.height()), clamp(gy1, g.height()));
        let (s, c) = pose.theta.sin_cos();
        let axes = [(1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)];
        let res = g.resolution();
        let (ox, oy) = g.origin();
        for row in r0..=r1 {
            for col in c0..=c1 {
                let cell = Cell { col, row };
                if self.state(cell) != Some(CellState::Occupied) {
                    continue;
                }
                let x0 = ox + col as f64 * res;
                let y0 = oy + row as f64 * res;
                let square = [
                    (x0, y0),
                    (x0 + res, y0),
                    (x0 + res, y0 + res),
                    (x0, y0 + res),
                ];
                let separated = axes.iter().any(|&(ax, ay)| {
                    let proj = |p: &(f64, f64)| p.0 * ax + p.1 * ay;
                    let (amin, amax) = corners
                        .iter()
                        .map(proj)
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                            (lo.min(v), hi.max(v))
                        });
                    let (bmin, bmax) = square
                        .iter()
                        .map(proj)
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                            (lo.min(v), hi.max(v))
                        });
                    amax <= bmin + 1e-12 || bmax <= amin + 1e-12
                });
                if !separated {
                    return Ok(Some(cell));
                }
            }
        }
        Ok(None)
    }
}

impl CostMap for OccupancyGrid {
    fn width(&self) -> usize {
        self.geometry.width()
    }
    fn height(&self) -> usize {
        self.geometry.height()
    }
    fn weight(&self, col: usize, row: usize) -> Option<f64> {
        match self.traversal(Cell { col, row })? {
            Traversal::Free => Some(1.0),
            Traversal::Blocked => None,
            Traversal::Unknown => match self.config.unknown {
                UnknownPolicy::Free => Some(1.0),
                UnknownPolicy::Penalty(w) => Some(w),
                UnknownPolicy::Blocked => None,
            },
        }
    }
}

/// Visits every cell of `geometry` that the segment from `p0` to `p1` (world, m) passes
/// through, in order from `p0` (Amanatides and Woo's traversal), clipped to the grid. Cells are
/// visited at most once each and the walk takes at most |dcol| + |drow| + 1 steps.
pub(crate) fn traverse(
    geometry: &GridGeometry,
    p0: (f64, f64),
    p1: (f64, f64),
    mut visit: impl FnMut(Cell),
) {
    let (ax, ay) = geometry.grid_coords(p0.0, p0.1);
    let (bx, by) = geometry.grid_coords(p1.0, p1.1);
    if ![ax, ay, bx, by].iter().all(|v| v.is_finite()) {
        return;
    }
    let (w, h) = (geometry.width() as f64, geometry.height() as f64);
    let (dx, dy) = (bx - ax, by - ay);
    // Liang-Barsky clipping of the parameter range to the grid rectangle.
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, ax), (dx, w - ax), (-dy, ay), (dy, h - ay)] {
        if p == 0.0 {
            if q < 0.0 {
                return;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return;
    }
    let cell_of = |t: f64| -> (i64, i64) {
        let x = (ax + t * dx).floor().clamp(0.0, w - 1.0);
        let y = (ay + t * dy).floor().clamp(0.0, h - 1.0);
        (x as i64, y as i64)
    };
    let (mut cx, mut cy) = cell_of(t0);
    let (ex, ey) = cell_of(t1);
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    let boundary = |c: i64, step: i64| if step > 0 { c as f64 + 1.0 } else { c as f64 };
    let mut t_max_x = if dx != 0.0 {
        (boundary(cx, step_x) - ax) / dx
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy != 0.0 {
        (boundary(cy, step_y) - ay) / dy
    } else {
        f64::INFINITY
    };
    let t_delta_x = if dx != 0.0 {
        (1.0 / dx).abs()
    } else {
        f64::INFINITY
    };
    let t_delta_y = if dy != 0.0 {
        (1.0 / dy).abs()
    } else {
        f64::INFINITY
    };
    let steps = (ex - cx).unsigned_abs() + (ey - cy).unsigned_abs();
    for _ in 0..=steps {
        visit(Cell {
            col: cx as usize,
            row: cy as usize,
        });
        if (cx, cy) == (ex, ey) {
            break;
        }
        let x_first = t_max_x < t_max_y;
        let (nx, ny) = if x_first {
            t_max_x += t_delta_x;
            (cx + step_x, cy)
        } else {
            t_max_y += t_delta_y;
            (cx, cy + step_y)
        };
        if nx < 0 || ny < 0 || nx as f64 >= w || ny as f64 >= h {
            break;
        }
        (cx, cy) = (nx, ny);
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use core::f64::consts::PI;

    fn geometry(w: usize, h: usize) -> GridGeometry {
        GridGeometry::new(0.4, 0.0, 0.0, w, h).unwrap()
    }

    fn cells_of(g: &GridGeometry, p0: (f64, f64), p1: (f64, f64)) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        traverse(g, p0, p1, |c| v.push((c.col, c.row)));
        v
    }

    #[test]
    fn traversal_visits_every_cell_the_segment_crosses() {
        let g = geometry(10, 10);
        assert_eq!(
            cells_of(&g, (0.2, 0.2), (1.8, 0.2)),
            vec![(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]
        );
        assert_eq!(
            cells_of(&g, (1.8, 0.3), (0.2, 0.3)),
            vec![(4, 0), (3, 0), (2, 0), (1, 0), (0, 0)]
        );
        // A shallow slope: x steps then one y step.
        assert_eq!(
            cells_of(&g, (0.2, 0.2), (1.4, 0.5)),
            vec![(0, 0), (1, 0), (2, 0), (2, 1), (3, 1)]
        );
        // Clipped at both ends, and entirely outside.
        assert_eq!(cells_of(&g, (-1.0, 0.5), (0.5, 0.5)), vec![(0, 1), (1, 1)]);
        assert_eq!(cells_of(&g, (3.9, 0.1), (9.0, 0.1)), vec![(9, 0)]);
        assert!(cells_of(&g, (-1.0, -1.0), (-0.5, 5.0)).is_empty());
        assert!(cells_of(&g, (f64::NAN, 0.0), (1.0, 1.0)).is_empty());
        assert_eq!(cells_of(&g, (0.5, 0.5), (0.5, 0.5)), vec![(1, 1)]);
        // Every visited cell is adjacent (4-connected) to the previous one.
        let v = cells_of(&g, (0.1, 3.9), (3.7, 0.35));
        for pair in v.windows(2) {
            let d = pair[0].0.abs_diff(pair[1].0) + pair[0].1.abs_diff(pair[1].1);
            assert_eq!(d, 1, "{v:?}");
        }
        assert_eq!(v.first(), Some(&(0, 9)));
        assert_eq!(v.last(), Some(&(9, 0)));
    }

    #[test]
    fn inflation_is_a_5x5_block_for_the_paper_vehicle() {
        let g = geometry(11, 11);
        let mut grid = OccupancyGrid::new(g, GridConfig::default()).unwrap();
        let changed = grid
            .set_known(Cell::new(5, 5), CellState::Occupied)
            .unwrap();
        assert_eq!(changed.len(), 25);
        for c in 3..=7 {
            for r in 3..=7 {
                assert_eq!(grid.traversal(Cell::new(c, r)), Some(Traversal::Blocked));
            }
        }
        assert_eq!(grid.traversal(Cell::new(2, 5)), Some(Traversal::Unknown));
        assert_eq!(grid.traversal(Cell::new(8, 8)), Some(Traversal::Unknown));
        // A larger clearance reaches further.
        let cfg = GridConfig {
            clearance: 0.3,
            ..GridConfig::default()
        };
        let mut grid = OccupancyGrid::new(g, cfg).unwrap();
        grid.set_known(Cell::new(5, 5), CellState::Occupied)
            .unwrap();
        assert_eq!(grid.traversal(Cell::new(2, 5)), Some(Traversal::Blocked));
        assert_eq!(grid.traversal(Cell::new(2, 2)), Some(Traversal::Unknown));
    }

    #[test]
    fn the_laser_never_erases_a_known_wall_but_clears_its_own_obstacles() {
        let g = geometry(30, 5);
        let mut map = GridMap::new(g, CellState::Free);
        map.set(Cell::new(10, 2), CellState::Occupied);
        let mut grid = OccupancyGrid::from_map(&map, GridConfig::default()).unwrap();
        let sensor = Pose2 {
            x: 0.2,
            y: 1.0,
            theta: 0.0,
        };
        // A beam straight through the known wall: the echo at x = 8.3 m is column 20.
        let r = grid.mark_scan(sensor, &[8.1], 0.0, 0.0, 12.0).unwrap();
        assert_eq!(r.hits, 1);
        assert_eq!(grid.state(Cell::new(10, 2)), Some(CellState::Occupied));
        assert_eq!(grid.seen_state(Cell::new(10, 2)), Some(CellState::Free));
        assert_eq!(grid.traversal(Cell::new(10, 2)), Some(Traversal::Blocked));
        assert_eq!(grid.state(Cell::new(20, 2)), Some(CellState::Occupied));
        assert_eq!(grid.state(Cell::new(19, 2)), Some(CellState::Free));
        assert_eq!(r.changed.len(), 25, "the 5 x 5 block around column 20");
        assert!(r.changed.contains(&Cell::new(18, 0)));
        // That obstacle goes away and one appears at column 24 (x = 9.9 m): the cells only
        // the old one blocked are reported, those both block are not.
        let r = grid.mark_scan(sensor, &[9.7], 0.0, 0.0, 12.0).unwrap();
        assert_eq!(grid.state(Cell::new(20, 2)), Some(CellState::Free));
        assert_eq!(grid.state(Cell::new(24, 2)), Some(CellState::Occupied));
        assert!(r.changed.contains(&Cell::new(18, 2)) && r.changed.contains(&Cell::new(21, 2)));
        assert!(r.changed.contains(&Cell::new(26, 2)));
        assert!(!r.changed.contains(&Cell::new(22, 2)));
        assert_eq!(grid.traversal(Cell::new(22, 2)), Some(Traversal::Blocked));
        assert_eq!(grid.traversal(Cell::new(10, 2)), Some(Traversal::Blocked));
        // No echo: nothing changes.
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY, 13.0] {
            let r = grid.mark_scan(sensor, &[bad], 0.0, 0.0, 12.0).unwrap();
            assert_eq!((r.no_echo, r.hits, r.changed.len()), (1, 0, 0));
        }
        assert_eq!(grid.state(Cell::new(24, 2)), Some(CellState::Occupied));
        // Forgetting the laser restores the given map.
        grid.clear_seen();
        assert_eq!(grid.to_map(), map);
        assert_eq!(grid.known_map(), map);
    }

    #[test]
    fn a_full_scan_marks_a_ring() {
        let g = GridGeometry::new(0.4, -4.0, -4.0, 20, 20).unwrap();
        let mut grid = OccupancyGrid::new(g, GridConfig::default()).unwrap();
        let n = 720;
        let ranges = vec![3.0f32; n];
        let step = 2.0 * PI / n as f64;
        let pose = Pose2::default();
        let r = grid.mark_scan(pose, &ranges, -PI, step, 8.0).unwrap();
        assert_eq!(r.hits, n);
        assert_eq!(grid.state(Cell::new(10, 10)), Some(CellState::Free));
        assert_eq!(
            grid.state(g.cell_at(2.99, 0.1).unwrap()),
            Some(CellState::Occupied)
        );
        assert_eq!(
            grid.state(g.cell_at(0.1, -2.95).unwrap()),
            Some(CellState::Occupied)
        );
        assert_eq!(
            grid.state(g.cell_at(3.8, 3.8).unwrap()),
            Some(CellState::Unknown)
        );
        // Sensor outside the grid: clipped, no panic.
        let far = Pose2 {
            x: -50.0,
            y: 0.1,
            theta: 0.0,
        };
        grid.mark_scan(far, &[60.0], 0.0, 0.0, 100.0).unwrap();
    }

    #[test]
    fn rejects_bad_input_with_typed_errors() {
        let g = geometry(5, 5);
        let mut grid = OccupancyGrid::new(g, GridConfig::default()).unwrap();
        let nan = Pose2 {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        };
        assert!(matches!(
            grid.mark_scan(nan, &[1.0], 0.0, 0.01, 8.0),
            Err(ScanError::NotFinitePose { .. })
        ));
        assert!(matches!(
            grid.mark_scan(Pose2::default(), &[1.0], f64::NAN, 0.01, 8.0),
            Err(ScanError::NotFiniteAngles { .. })
        ));
        assert!(matches!(
            grid.mark_scan(Pose2::default(), &[1.0], 0.0, 0.01, 0.0),
            Err(ScanError::BadMaxRange { .. })
        ));
        assert!(grid.set_known(Cell::new(5, 0), CellState::Free).is_err());
        assert!(grid.footprint_collision(nan, &PAPER_FOOTPRINT).is_err());
        let bad = |cfg: GridConfig| OccupancyGrid::new(g, cfg).unwrap_err();
        let d = GridConfig::default();
        assert!(matches!(
            bad(GridConfig {
                clearance: -0.1,
                ..d
            }),
            GridBuildError::BadClearance { .. }
        ));
        assert!(matches!(
            bad(GridConfig {
                clearance: 1e6,
                ..d
            }),
            GridBuildError::InflationTooLarge { .. }
        ));
        assert!(matches!(
            bad(GridConfig {
                unknown: UnknownPolicy::Penalty(0.5),
                ..d
            }),
            GridBuildError::BadPenalty { .. }
        ));
        assert!(matches!(
            bad(GridConfig {
                footprint: Footprint {
                    length: f64::NAN,
                    width: 0.6,
                    axle_offset: 0.0
                },
                ..d
            }),
            GridBuildError::BadFootprint { .. }
        ));
    }

    #[test]
    fn unknown_policy_sets_the_weight() {
        let g = geometry(3, 1);
        for (policy, want) in [
            (UnknownPolicy::Free, Some(1.0)),
            (UnknownPolicy::Penalty(3.0), Some(3.0)),
            (UnknownPolicy::Blocked, None),
        ] {
            let cfg = GridConfig {
                unknown: policy,
                ..GridConfig::default()
            };
            let mut grid = OccupancyGrid::new(g, cfg).unwrap();
            assert_eq!(grid.weight(1, 0), want);
            let changed = grid.set_seen(Cell::new(1, 0), CellState::Free).unwrap();
            assert_eq!(changed, vec![Cell::new(1, 0)]);
            assert_eq!(grid.weight(1, 0), Some(1.0));
            assert_eq!(grid.weight(3, 0), None);
        }
    }

    #[test]
    fn footprint_collision_uses_the_rotated_body() {
        let g = geometry(10, 10);
        let mut grid = OccupancyGrid::new(g, GridConfig::default()).unwrap();
        grid.set_known(Cell::new(5, 5), CellState::Occupied)
            .unwrap(); // x, y in 2.0 .. 2.4
        let at = |x: f64, y: f64, theta: f64| {
            grid.footprint_collision(Pose2 { x, y, theta }, &PAPER_FOOTPRINT)
                .unwrap()
        };
        // Along x the body reaches 0.5 m: at x = 1.45 it ends at 1.95 (clear), 1.55 hits.
        assert_eq!(at(1.45, 2.2, 0.0), None);
        assert_eq!(at(1.55, 2.2, 0.0), Some(Cell::new(5, 5)));
        // Turned by 90 deg it reaches only 0.3 m along x.
        assert_eq!(at(1.65, 2.2, PI / 2.0), None);
        assert_eq!(at(1.75, 2.2, PI / 2.0), Some(Cell::new(5, 5)));
        // Exactly touching is not overlapping.
        assert_eq!(at(1.5, 2.2, 0.0), None);
    }
}
