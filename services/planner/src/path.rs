//! The planner's output: the path as world coordinates s1 ... sj (section 5.2).

use serde::Serialize;

use crate::geometry::{Cell, GridGeometry};

/// Which points of a cell path become world points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub enum PathStyle {
    /// The centre of every cell: consecutive points 1 cell or 1 diagonal apart, as the paper's
    /// "the distance between two coordinates depends on the size of each grid".
    #[default]
    CellCentres,
    /// Only the centres where the direction changes (and the two ends): the same polyline
    /// with its collinear interior points dropped. The drawn path is identical, so the
    /// footprint argument of the inflation still holds; no line-of-sight shortcuts are taken
    /// (those could cut through inflated cells). Eq. (35) then tracks longer straight
    /// segments.
    DropCollinear,
}

/// The world points (cell centres) of `cells` in `style`.
pub fn world_path(geometry: &GridGeometry, cells: &[Cell], style: PathStyle) -> Vec<(f64, f64)> {
    let keep: Vec<Cell> = match style {
        PathStyle::CellCentres => cells.to_vec(),
        PathStyle::DropCollinear => drop_collinear(cells),
    };
    keep.iter().map(|&c| geometry.cell_center(c)).collect()
}

/// `cells` without the points in the middle of straight runs (same move before and after).
pub fn drop_collinear(cells: &[Cell]) -> Vec<Cell> {
    let dir = |a: Cell, b: Cell| (b.col as i64 - a.col as i64, b.row as i64 - a.row as i64);
    let mut out = Vec::with_capacity(cells.len());
    for (i, &c) in cells.iter().enumerate() {
        let interior = i > 0 && i + 1 < cells.len() && dir(cells[i - 1], c) == dir(c, cells[i + 1]);
        if !interior {
            out.push(c);
        }
    }
    out
}

/// A planned path in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldPath {
    /// s1 ... sj, m: from the vehicle's cell to the goal's cell.
    pub points: Vec<(f64, f64)>,
    /// The cells, start to goal (every cell, whatever the style).
    pub cells: Vec<Cell>,
    /// Length of the path, m (cost in cells times the resolution; with an unknown-cell
    /// penalty, the weighted length).
    pub cost_m: f64,
    /// Vertex expansions of the search that produced it.
    pub expansions: usize,
    /// How many of the first cells lie within an obstacle's inflation: 0 normally; more when
    /// the vehicle's own cell was inside one and the path first leaves it (see
    /// [`Planner::plan`](crate::Planner::plan)).
    pub escape_cells: usize,
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn drops_only_collinear_points() {
        let c = |col, row| Cell::new(col, row);
        let path = [c(0, 0), c(1, 0), c(2, 0), c(3, 1), c(4, 2), c(4, 3)];
        assert_eq!(
            drop_collinear(&path),
            vec![c(0, 0), c(2, 0), c(4, 2), c(4, 3)]
        );
        assert_eq!(drop_collinear(&[c(1, 1)]), vec![c(1, 1)]);
        assert!(drop_collinear(&[]).is_empty());
        let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
        let w = world_path(&g, &path[..2], PathStyle::CellCentres);
        assert!((w[1].0 - 0.6).abs() < 1e-12 && (w[1].1 - -3.8).abs() < 1e-12);
        assert_eq!(world_path(&g, &path, PathStyle::DropCollinear).len(), 4);
    }
}
