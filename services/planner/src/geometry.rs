//! Grid cells and the world <-> cell conversion.

use core::fmt;

use serde::Serialize;

/// One grid cell: column `col` (x) and row `row`.
///
/// For an [`OccupancyGrid`](crate::OccupancyGrid) and a [`GridMap`](crate::GridMap), row 0 is
/// the bottom of the map (smallest y), as in the `agv::v1::OccupancyGrid` sample; for a
/// [`MovingAiMap`](crate::movingai::MovingAiMap), row 0 is the first row of the file (the
/// benchmark's y, origin top-left). The search algorithms do not care.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct Cell {
    /// Column, along x.
    pub col: usize,
    /// Row, along y.
    pub row: usize,
}

impl Cell {
    /// The cell at column `col`, row `row`.
    pub const fn new(col: usize, row: usize) -> Cell {
        Cell { col, row }
    }
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cell (col {}, row {})", self.col, self.row)
    }
}

/// Where a grid lies in the world: cell edge, origin and size.
///
/// Cell (col, row) covers x in `origin_x + col * resolution ... + resolution` and y in
/// `origin_y + row * resolution ... + resolution`; `origin` is the corner of cell (0, 0),
/// the lower-left corner of the map (the ROS map_server convention, yaw 0). The grid is
/// axis-aligned: rotated maps are rejected by the loader.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GridGeometry {
    resolution: f64,
    origin_x: f64,
    origin_y: f64,
    width: usize,
    height: usize,
}

/// The default cell edge, m: the paper's 40 x 40 cm grid (section 7).
pub const DEFAULT_RESOLUTION: f64 = 0.4;

impl GridGeometry {
    /// Largest number of cells a grid may have (2^26, e.g. 8192 x 8192): keeps a corrupt map
    /// header or a tiny resolution from asking for gigabytes.
    pub const MAX_CELLS: usize = 1 << 26;

    /// A grid of `width` x `height` cells of edge `resolution` m whose cell (0, 0) has its
    /// lower-left corner at (`origin_x`, `origin_y`).
    pub fn new(
        resolution: f64,
        origin_x: f64,
        origin_y: f64,
        width: usize,
        height: usize,
    ) -> Result<GridGeometry, GeometryError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GeometryError::BadResolution { resolution });
        }
        if !(origin_x.is_finite() && origin_y.is_finite()) {
            return Err(GeometryError::BadOrigin { origin_x, origin_y });
        }
        if width == 0 || height == 0 {
            return Err(GeometryError::Empty { width, height });
        }
        match width.checked_mul(height) {
            Some(n) if n <= Self::MAX_CELLS => {}
            _ => return Err(GeometryError::TooLarge { width, height }),
        }
        // The far corner must be representable too.
        let far_x = origin_x + width as f64 * resolution;
        let far_y = origin_y + height as f64 * resolution;
        if !(far_x.is_finite() && far_y.is_finite()) {
            return Err(GeometryError::BadOrigin { origin_x, origin_y });
        }
        Ok(GridGeometry {
            resolution,
            origin_x,
            origin_y,
            width,
            height,
        })
    }

    /// The smallest grid of cell edge `resolution` with its corner at the origin that covers
    /// a rectangle `size_x` x `size_y` m.
    pub fn covering(
        resolution: f64,
        origin_x: f64,
        origin_y: f64,
        size_x: f64,
        size_y: f64,
    ) -> Result<GridGeometry, GeometryError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GeometryError::BadResolution { resolution });
        }
        let cells = |size: f64| -> Option<usize> {
            if !(size.is_finite() && size > 0.0) {
                return None;
            }
            // A tolerance so that 10 m at 0.4 m is 25 cells, not 26.
            let n = (size / resolution - 1e-9).ceil().max(1.0);
            if n > Self::MAX_CELLS as f64 {
                return Some(usize::MAX);
            }
            Some(n as usize)
        };
        let (Some(width), Some(height)) = (cells(size_x), cells(size_y)) else {
            return Err(GeometryError::Empty {
                width: 0,
                height: 0,
            });
        };
        GridGeometry::new(resolution, origin_x, origin_y, width, height)
    }

    /// Cell edge, m.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// World (x, y) of the lower-left corner of cell (0, 0), m.
    pub fn origin(&self) -> (f64, f64) {
        (self.origin_x, self.origin_y)
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells, `width * height`.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Always false: a grid has at least one cell.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Whether `cell` is inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.col < self.width && cell.row < self.height
    }

    /// Index of `cell` in row-major storage (`row * width + col`), `None` outside the grid.
    pub fn index(&self, cell: Cell) -> Option<usize> {
        self.contains(cell)
            .then(|| cell.row * self.width + cell.col)
    }

    /// The cell stored at index `i` (no check that `i < len()`).
    pub fn cell_of(&self, i: usize) -> Cell {
        Cell {
            col: i % self.width,
            row: i / self.width,
        }
    }

    /// World position in cell units (fractional column, fractional row).
    pub(crate) fn grid_coords(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.origin_x) / self.resolution,
            (y - self.origin_y) / self.resolution,
        )
    }

    /// The cell containing the world point (x, y). A point on the boundary between two cells
    /// belongs to the one with the larger index.
    pub fn cell_at(&self, x: f64, y: f64) -> Result<Cell, WorldToCellError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(WorldToCellError::NotFinite { x, y });
        }
        let (gx, gy) = self.grid_coords(x, y);
        let (cx, cy) = (gx.floor(), gy.floor());
        if cx < 0.0 || cy < 0.0 || cx >= self.width as f64 || cy >= self.height as f64 {
            return Err(WorldToCellError::OutsideGrid {
                x,
                y,
                geometry: *self,
            });
        }
        Ok(Cell {
            col: cx as usize,
            row: cy as usize,
        })
    }

    /// World (x, y) of the centre of `cell`, m (also for a cell outside the grid).
    pub fn cell_center(&self, cell: Cell) -> (f64, f64) {
        (
            self.origin_x + (cell.col as f64 + 0.5) * self.resolution,
            self.origin_y + (cell.row as f64 + 0.5) * self.resolution,
        )
    }

    /// World x range (min, max) covered by the grid, m.
    pub fn x_range(&self) -> (f64, f64) {
        (
            self.origin_x,
            self.origin_x + self.width as f64 * self.resolution,
        )
    }

    /// World y range (min, max) covered by the grid, m.
    pub fn y_range(&self) -> (f64, f64) {
        (
            self.origin_y,
            self.origin_y + self.height as f64 * self.resolution,
        )
    }
}

/// Why [`GridGeometry::new`] rejected a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum GeometryError {
    /// The cell edge is not a positive finite number.
    BadResolution {
        /// The rejected resolution, m.
        resolution: f64,
    },
    /// The origin (or the far corner) is not finite.
    BadOrigin {
        /// Origin x, m.
        origin_x: f64,
        /// Origin y, m.
        origin_y: f64,
    },
    /// No cells.
    Empty {
        /// Requested columns.
        width: usize,
        /// Requested rows.
        height: usize,
    },
    /// More than [`GridGeometry::MAX_CELLS`] cells.
    TooLarge {
        /// Requested columns.
        width: usize,
        /// Requested rows.
        height: usize,
    },
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GeometryError::BadResolution { resolution } => write!(
                f,
                "grid: resolution {resolution} m is not a positive finite number"
            ),
            GeometryError::BadOrigin { origin_x, origin_y } => write!(
                f,
                "grid: origin ({origin_x}, {origin_y}) m or the grid's far corner is not finite"
            ),
            GeometryError::Empty { width, height } => {
                write!(f, "grid: {width} x {height} cells is empty")
            }
            GeometryError::TooLarge { width, height } => write!(
                f,
                "grid: {width} x {height} cells is more than the maximum of {} cells",
                GridGeometry::MAX_CELLS
            ),
        }
    }
}

impl std::error::Error for GeometryError {}

/// Why [`GridGeometry::cell_at`] found no cell for a world point.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum WorldToCellError {
    /// x or y is NaN or infinite.
    NotFinite {
        /// x, m.
        x: f64,
        /// y, m.
        y: f64,
    },
    /// The point lies outside the grid.
    OutsideGrid {
        /// x, m.
        x: f64,
        /// y, m.
        y: f64,
        /// The grid.
        geometry: GridGeometry,
    },
}

impl fmt::Display for WorldToCellError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WorldToCellError::NotFinite { x, y } => {
                write!(f, "point ({x}, {y}) m is not finite")
            }
            WorldToCellError::OutsideGrid { x, y, geometry } => {
                let (x0, x1) = geometry.x_range();
                let (y0, y1) = geometry.y_range();
                write!(
                    f,
                    "point ({x}, {y}) m is outside the grid (x {x0} .. {x1} m, y {y0} .. {y1} m)"
                )
            }
        }
    }
}

impl std::error::Error for WorldToCellError {}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn world_cell_round_trip() {
        let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
        let c = g.cell_at(1.65, -2.0).unwrap();
        assert_eq!(c, Cell::new(4, 5));
        let (x, y) = g.cell_center(c);
        assert!((x - 1.8).abs() < 1e-12 && (y - -1.8).abs() < 1e-12);
        assert_eq!(g.cell_at(x, y).unwrap(), c);
        assert_eq!(g.cell_at(0.0, -4.0).unwrap(), Cell::new(0, 0));
        assert_eq!(g.cell_at(9.999, 3.999).unwrap(), Cell::new(24, 19));
        assert!(matches!(
            g.cell_at(10.0, 0.0),
            Err(WorldToCellError::OutsideGrid { .. })
        ));
        assert!(matches!(
            g.cell_at(-0.001, 0.0),
            Err(WorldToCellError::OutsideGrid { .. })
        ));
        assert!(matches!(
            g.cell_at(f64::NAN, 0.0),
            Err(WorldToCellError::NotFinite { .. })
        ));
        assert_eq!(g.index(Cell::new(3, 2)), Some(53));
        assert_eq!(g.cell_of(53), Cell::new(3, 2));
        assert_eq!(g.index(Cell::new(25, 0)), None);
    }

    #[test]
    fn rejects_bad_geometry() {
        assert!(GridGeometry::new(0.0, 0.0, 0.0, 1, 1).is_err());
        assert!(GridGeometry::new(f64::NAN, 0.0, 0.0, 1, 1).is_err());
        assert!(GridGeometry::new(0.4, f64::INFINITY, 0.0, 1, 1).is_err());
        assert!(GridGeometry::new(0.4, 0.0, 0.0, 0, 1).is_err());
        assert!(GridGeometry::new(0.4, 0.0, 0.0, usize::MAX, 2).is_err());
        assert!(GridGeometry::new(1e303, 1e308, 0.0, 1 << 20, 1).is_err());
        let g = GridGeometry::covering(0.4, 0.0, -4.0, 10.0, 8.0).unwrap();
        assert_eq!((g.width(), g.height()), (25, 20));
        assert!(GridGeometry::covering(1e-9, 0.0, 0.0, 1e9, 1e9).is_err());
    }
}
