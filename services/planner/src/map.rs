//! A plain three-valued map: the given map, or what a map file holds.

use core::fmt;

use serde::Serialize;

use crate::geometry::{Cell, GridGeometry};

/// The value of one grid cell (section 5.1 of the paper).
///
/// The paper starts every cell at infinity (unknown), writes 1 where the laser sees an
/// obstacle and 0 for an empty cell; [`CellState::paper_value`] gives those numbers, and
/// [`CellState::code`] the codes of the `agv::v1::OccupancyGrid` sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Default)]
pub enum CellState {
    /// Neither in the given map nor seen by the laser (the paper's infinity).
    #[default]
    Unknown,
    /// Empty (the paper's 0).
    Free,
    /// An obstacle (the paper's 1).
    Occupied,
}

impl CellState {
    /// The paper's cell value: infinity, 0 or 1.
    pub fn paper_value(self) -> f64 {
        match self {
            CellState::Unknown => f64::INFINITY,
            CellState::Free => 0.0,
            CellState::Occupied => 1.0,
        }
    }

    /// The code of the `agv::v1::OccupancyGrid` sample: 255 unknown, 0 free, 100 occupied
    /// (`CELL_UNKNOWN`, `CELL_FREE`, `CELL_OCCUPIED` of `agv-ipc-types`).
    pub fn code(self) -> u8 {
        match self {
            CellState::Unknown => 255,
            CellState::Free => 0,
            CellState::Occupied => 100,
        }
    }
}

/// A grid of [`CellState`]s: the given map (known obstacles), or what a map file holds.
///
/// Cells are stored row-major, row 0 at the bottom (smallest y).
#[derive(Debug, Clone, PartialEq)]
pub struct GridMap {
    geometry: GridGeometry,
    cells: Vec<CellState>,
}

impl GridMap {
    /// A map of `geometry` with every cell `fill`.
    pub fn new(geometry: GridGeometry, fill: CellState) -> GridMap {
        GridMap {
            geometry,
            cells: vec![fill; geometry.len()],
        }
    }

    /// A map from row-major cells (row 0 at the bottom).
    pub fn from_cells(
        geometry: GridGeometry,
        cells: Vec<CellState>,
    ) -> Result<GridMap, GridMapError> {
        if cells.len() != geometry.len() {
            return Err(GridMapError::LengthMismatch {
                cells: cells.len(),
                width: geometry.width(),
                height: geometry.height(),
            });
        }
        Ok(GridMap { geometry, cells })
    }

    /// Where the map lies.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// All cells, row-major, row 0 at the bottom.
    pub fn cells(&self) -> &[CellState] {
        &self.cells
    }

    /// The state of `cell`, `None` outside the map.
    pub fn get(&self, cell: Cell) -> Option<CellState> {
        self.geometry
            .index(cell)
            .and_then(|i| self.cells.get(i).copied())
    }

    /// Sets the state of `cell`; false (and nothing changes) outside the map.
    pub fn set(&mut self, cell: Cell, state: CellState) -> bool {
        match self
            .geometry
            .index(cell)
            .and_then(|i| self.cells.get_mut(i))
        {
            Some(c) => {
                *c = state;
                true
            }
            None => false,
        }
    }

    /// Marks every cell that overlaps the world rectangle [x0, x1] x [y0, y1] (m) with
    /// `state`; the part outside the map is ignored. Non-finite bounds change nothing.
    pub fn fill_rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, state: CellState) {
        let Some((c0, c1, r0, r1)) = self.cells_overlapping(x0, y0, x1, y1) else {
            return;
        };
        for row in r0..=r1 {
            for col in c0..=c1 {
                self.set(Cell { col, row }, state);
            }
        }
    }

    /// Column and row ranges (inclusive) of the cells overlapping a world rectangle, with a
    /// tolerance of 1e-9 cells so that a rectangle ending exactly on a cell boundary does not
    /// take the next cell.
    fn cells_overlapping(
        &self,
        x0: f64,
        y0: f64,
        x1: f64,
        y1: f64,
    ) -> Option<(usize, usize, usize, usize)> {
        if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
            return None;
        }
        let g = &self.geometry;
        let (gx0, gy0) = g.grid_coords(x0.min(x1), y0.min(y1));
        let (gx1, gy1) = g.grid_coords(x0.max(x1), y0.max(y1));
        let range = |lo: f64, hi: f64, n: usize| -> Option<(usize, usize)> {
            let a = (lo + 1e-9).floor().max(0.0);
            let b = (hi - 1e-9).ceil() - 1.0;
            let b = b.max(a).min(n as f64 - 1.0);
            if a > n as f64 - 1.0 || hi <= 0.0 {
                return None;
            }
            Some((a as usize, b as usize))
        };
        let (c0, c1) = range(gx0, gx1, g.width())?;
        let (r0, r1) = range(gy0, gy1, g.height())?;
        Some((c0, c1, r0, r1))
    }

    /// This map sampled onto another grid, conservatively: a target cell is
    /// [`Occupied`](CellState::Occupied) if any source cell overlapping it is occupied,
    /// [`Free`](CellState::Free) if it lies wholly inside the source map and every source cell
    /// overlapping it is free, and [`Unknown`](CellState::Unknown) otherwise.
    pub fn resample(&self, geometry: GridGeometry) -> GridMap {
        if geometry == self.geometry {
            return self.clone();
        }
        let mut out = GridMap::new(geometry, CellState::Unknown);
        let res = geometry.resolution();
        let (sx0, sx1) = self.geometry.x_range();
        let (sy0, sy1) = self.geometry.y_range();
        let tol = 1e-9 * self.geometry.resolution().min(res);
        for i in 0..geometry.len() {
            let cell = geometry.cell_of(i);
            let (ox, oy) = geometry.origin();
            let x0 = ox + cell.col as f64 * res;
            let y0 = oy + cell.row as f64 * res;
            let (x1, y1) = (x0 + res, y0 + res);
            let Some((c0, c1, r0, r1)) = self.cells_overlapping(x0, y0, x1, y1) else {
                continue;
            };
            let inside = x0 >= sx0 - tol && x1 <= sx1 + tol && y0 >= sy0 - tol && y1 <= sy1 + tol;
            let mut any_occupied = false;
            let mut all_free = inside;
            'scan: for row in r0..=r1 {
                for col in c0..=c1 {
                    match self.get(Cell { col, row }) {
                        Some(CellState::Occupied) => {
                            any_occupied = true;
                            break 'scan;
                        }
                        Some(CellState::Free) => {}
                        _ => all_free = false,
                    }
                }
            }
            let state = if any_occupied {
                CellState::Occupied
            } else if all_free {
                CellState::Free
            } else {
                CellState::Unknown
            };
            if let Some(c) = out.cells.get_mut(i) {
                *c = state;
            }
        }
        out
    }
}

/// Why [`GridMap::from_cells`] rejected its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum GridMapError {
    /// The number of cells is not `width * height`.
    LengthMismatch {
        /// Cells given.
        cells: usize,
        /// Columns of the geometry.
        width: usize,
        /// Rows of the geometry.
        height: usize,
    },
}

impl fmt::Display for GridMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GridMapError::LengthMismatch {
                cells,
                width,
                height,
            } => write!(
                f,
                "grid map: {cells} cells given for a {width} x {height} grid ({} cells)",
                width.saturating_mul(*height)
            ),
        }
    }
}

impl std::error::Error for GridMapError {}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn fill_rect_takes_the_overlapping_cells_only() {
        let g = GridGeometry::new(0.4, 0.0, 0.0, 10, 10).unwrap();
        let mut m = GridMap::new(g, CellState::Free);
        m.fill_rect(0.8, 0.8, 1.6, 1.2, CellState::Occupied);
        let occupied: Vec<Cell> = (0..g.len())
            .map(|i| g.cell_of(i))
            .filter(|&c| m.get(c) == Some(CellState::Occupied))
            .collect();
        assert_eq!(
            occupied,
            vec![Cell::new(2, 2), Cell::new(3, 2)],
            "0.8..1.6 is columns 2 and 3, 0.8..1.2 is row 2"
        );
        // Outside and non-finite: nothing, no panic.
        m.fill_rect(-5.0, -5.0, -1.0, -1.0, CellState::Occupied);
        m.fill_rect(f64::NAN, 0.0, 1.0, 1.0, CellState::Occupied);
        m.fill_rect(-1e300, -1e300, 1e300, 1e300, CellState::Unknown);
        assert!(m.cells().iter().all(|&c| c == CellState::Unknown));
    }

    #[test]
    fn resample_is_conservative() {
        // 0.1 m source, 0.4 m target: each target cell covers 4 x 4 source cells.
        let src_g = GridGeometry::new(0.1, 0.0, 0.0, 8, 8).unwrap();
        let mut src = GridMap::new(src_g, CellState::Free);
        src.set(Cell::new(5, 1), CellState::Occupied);
        src.set(Cell::new(1, 6), CellState::Unknown);
        let dst_g = GridGeometry::new(0.4, 0.0, 0.0, 3, 2).unwrap();
        let dst = src.resample(dst_g);
        assert_eq!(dst.get(Cell::new(0, 0)), Some(CellState::Free));
        assert_eq!(dst.get(Cell::new(1, 0)), Some(CellState::Occupied));
        assert_eq!(dst.get(Cell::new(0, 1)), Some(CellState::Unknown));
        assert_eq!(dst.get(Cell::new(1, 1)), Some(CellState::Free));
        // Column 2 lies outside the source map.
        assert_eq!(dst.get(Cell::new(2, 0)), Some(CellState::Unknown));
        assert!(GridMap::from_cells(dst_g, vec![CellState::Free; 5]).is_err());
    }
}
