//! The search graph shared by D* Lite and A*: 8-connected cells, cost 1 and sqrt(2) per move
//! times the cells' weights, no corner cutting, octile heuristic.

use crate::geometry::Cell;

/// sqrt(2), the cost of a diagonal move.
pub const SQRT_2: f64 = core::f64::consts::SQRT_2;

/// What a search needs from a grid: its size and the traversal weight of each cell.
///
/// The cost of a move from cell `u` to a neighbour `v` is `base * max(w(u), w(v))`, with
/// `base` 1 for a straight move and sqrt(2) for a diagonal one. A diagonal move also needs both
/// cells it passes between (the two straight neighbours it would cut) to be traversable: no
/// corner cutting. Moves are symmetric (c(u, v) = c(v, u)).
pub trait CostMap {
    /// Columns.
    fn width(&self) -> usize;
    /// Rows.
    fn height(&self) -> usize;
    /// Weight of the cell at (`col`, `row`): `None` where the cell is blocked (or outside the
    /// grid), otherwise a factor of at least 1. A weight below 1 is read as 1 (so the octile
    /// heuristic stays admissible), one above [`MAX_WEIGHT`] as [`MAX_WEIGHT`], and NaN or
    /// infinity as blocked.
    fn weight(&self, col: usize, row: usize) -> Option<f64>;
}

/// The octile distance between two cells: the cost of the cheapest move sequence on an empty
/// grid, `max(dx, dy) - min(dx, dy) + sqrt(2) min(dx, dy)`.
pub fn octile(a: Cell, b: Cell) -> f64 {
    let dx = a.col.abs_diff(b.col) as f64;
    let dy = a.row.abs_diff(b.row) as f64;
    let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
    hi - lo + SQRT_2 * lo
}

/// The 8 moves: (d col, d row, diagonal); straight moves first.
pub(crate) const MOVES: [(isize, isize, bool); 8] = [
    (1, 0, false),
    (0, 1, false),
    (-1, 0, false),
    (0, -1, false),
    (1, 1, true),
    (-1, 1, true),
    (-1, -1, true),
    (1, -1, true),
];

/// Largest cell weight: heavier weights are read as this one. It keeps every finite path cost
/// of a grid of [`GridGeometry::MAX_CELLS`](crate::GridGeometry::MAX_CELLS) cells below the
/// range of the searches' fixed-point costs.
pub const MAX_WEIGHT: f64 = 64.0;

/// The searches count cost in fixed point: 2^30 units per straight move of weight 1. Integer
/// sums are exact, so D* Lite's key comparisons and its rhs = c + g tests are exact too (with
/// floating point, a key one ulp too large can end the search early with a wrong cost). The
/// rounding of sqrt(2) and of the weights to 2^-30 costs less than 5e-10 per move, far below
/// the smallest difference between two distinct path lengths of up to 10^4 moves (about
/// 9e-5), so the searches still pick truly shortest paths.
pub(crate) const SCALE: f64 = (1u64 << 30) as f64;

/// A fixed-point cost; [`INF`] for none.
pub(crate) type Fixed = u64;

/// No path / blocked.
pub(crate) const INF: Fixed = u64::MAX;

/// A straight move of weight 1.
pub(crate) const STRAIGHT: Fixed = 1 << 30;

/// A diagonal move of weight 1: sqrt(2) rounded to the fixed point.
pub(crate) const DIAGONAL: Fixed = (SQRT_2 * SCALE + 0.5) as Fixed;

/// A fixed-point cost as a number of straight moves (infinity for [`INF`]).
pub(crate) fn to_f64(c: Fixed) -> f64 {
    if c == INF {
        f64::INFINITY
    } else {
        c as f64 / SCALE
    }
}

/// The cost of a straight and of a diagonal move touching a cell (the cell's weight times 1
/// and sqrt(2), fixed point); both [`INF`] where the cell is blocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct CellCost {
    pub straight: Fixed,
    pub diagonal: Fixed,
}

impl CellCost {
    pub const BLOCKED: CellCost = CellCost {
        straight: INF,
        diagonal: INF,
    };

    /// Whether the cell is blocked.
    #[inline]
    pub fn is_blocked(self) -> bool {
        self.straight == INF
    }
}

/// The fixed-point costs of a weight: `None`, NaN and infinity are blocked; finite weights
/// are clamped to 1 ..= [`MAX_WEIGHT`].
pub(crate) fn cell_cost(w: Option<f64>) -> CellCost {
    match w {
        Some(w) if w.is_finite() => {
            let w = w.clamp(1.0, MAX_WEIGHT);
            if w == 1.0 {
                CellCost {
                    straight: STRAIGHT,
                    diagonal: DIAGONAL,
                }
            } else {
                CellCost {
                    straight: (w * SCALE).round() as Fixed,
                    diagonal: (w * SQRT_2 * SCALE).round() as Fixed,
                }
            }
        }
        _ => CellCost::BLOCKED,
    }
}

/// A sanitised weight for floating-point path costs: clamped like [`cell_cost`], infinity for
/// blocked.
pub(crate) fn sanitise(w: Option<f64>) -> f64 {
    match w {
        Some(w) if w.is_finite() => w.clamp(1.0, MAX_WEIGHT),
        _ => f64::INFINITY,
    }
}

/// The cell costs of a [`CostMap`], row-major.
pub(crate) fn costs_of(map: &impl CostMap) -> Vec<CellCost> {
    let (w, h) = (map.width(), map.height());
    let mut out = Vec::with_capacity(w.saturating_mul(h));
    for row in 0..h {
        for col in 0..w {
            out.push(cell_cost(map.weight(col, row)));
        }
    }
    out
}

/// A grid topology (width, height) over row-major vertex indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Topology {
    pub width: usize,
    pub height: usize,
}

impl Topology {
    /// The neighbour of `u` by move `m`, if inside the grid.
    #[inline]
    pub fn step(&self, u: usize, m: usize) -> Option<usize> {
        let (dc, dr, _) = *MOVES.get(m)?;
        let (col, row) = (u % self.width, u / self.width);
        let c = col.checked_add_signed(dc)?;
        let r = row.checked_add_signed(dr)?;
        (c < self.width && r < self.height).then(|| r * self.width + c)
    }

    /// The target of move `m` from `u` and its fixed-point cost with the cell costs `w`
    /// (indexed by vertex): [`INF`] if either end is blocked or a diagonal would cut a corner;
    /// `None` if the target is outside the grid.
    #[inline]
    pub fn cost(
        &self,
        w: impl Fn(usize) -> CellCost,
        u: usize,
        m: usize,
    ) -> Option<(usize, Fixed)> {
        let v = self.step(u, m)?;
        let (dc, dr, diagonal) = MOVES[m % 8];
        let (cu, cv) = (w(u), w(v));
        if !diagonal {
            return Some((v, cu.straight.max(cv.straight)));
        }
        // The two straight cells the diagonal passes between: (col + dc, row) and
        // (col, row + dr). Both exist because v exists.
        let side_a = (u as isize + dc) as usize;
        let side_b = (u as isize + dr * self.width as isize) as usize;
        if w(side_a).is_blocked() || w(side_b).is_blocked() {
            return Some((v, INF));
        }
        Some((v, cu.diagonal.max(cv.diagonal)))
    }

    /// The cell of vertex `u`.
    #[inline]
    pub fn cell(&self, u: usize) -> Cell {
        Cell {
            col: u % self.width,
            row: u / self.width,
        }
    }

    /// The vertex of `cell`, if inside.
    #[inline]
    pub fn vertex(&self, cell: Cell) -> Option<usize> {
        (cell.col < self.width && cell.row < self.height).then(|| cell.row * self.width + cell.col)
    }

    /// The octile distance between two vertices, fixed point (consistent with the move
    /// costs: exactly the cost of the cheapest move sequence of weight 1).
    #[inline]
    pub fn octile(&self, a: usize, b: usize) -> Fixed {
        let (a, b) = (self.cell(a), self.cell(b));
        let dx = a.col.abs_diff(b.col) as Fixed;
        let dy = a.row.abs_diff(b.row) as Fixed;
        let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
        (hi - lo) * STRAIGHT + lo * DIAGONAL
    }
}

/// Whether `path` is a valid move sequence on `map` (adjacent cells, traversable, no corner
/// cut) and its cost in floating point (1 and sqrt(2) times the larger weight per move,
/// weights clamped to 1 ..= [`MAX_WEIGHT`]); `None` if it is not valid. An empty path is
/// `None`. An independent check of what the searches return.
pub fn path_cost(map: &impl CostMap, path: &[Cell]) -> Option<f64> {
    let weight = |c: Cell| sanitise(map.weight(c.col, c.row));
    let inside = |c: Cell| c.col < map.width() && c.row < map.height();
    let first = *path.first()?;
    if !inside(first) || weight(first).is_infinite() {
        return None;
    }
    let mut total = 0.0;
    for pair in path.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if !inside(b) {
            return None;
        }
        let (dx, dy) = (a.col.abs_diff(b.col), a.row.abs_diff(b.row));
        let w = weight(a).max(weight(b));
        if w.is_infinite() || dx > 1 || dy > 1 || dx + dy == 0 {
            return None;
        }
        if dx == 1 && dy == 1 {
            let side_a = Cell::new(b.col, a.row);
            let side_b = Cell::new(a.col, b.row);
            if weight(side_a).is_infinite() || weight(side_b).is_infinite() {
                return None;
            }
            total += SQRT_2 * w;
        } else {
            total += w;
        }
    }
    Some(total)
}

#[cfg(test)]
mod test {
    use super::*;

    struct Open(usize, usize, Vec<Cell>);
    impl CostMap for Open {
        fn width(&self) -> usize {
            self.0
        }
        fn height(&self) -> usize {
            self.1
        }
        fn weight(&self, col: usize, row: usize) -> Option<f64> {
            (!self.2.contains(&Cell { col, row })).then_some(1.0)
        }
    }

    #[test]
    fn octile_distance() {
        assert_eq!(octile(Cell::new(0, 0), Cell::new(0, 0)), 0.0);
        assert_eq!(octile(Cell::new(0, 0), Cell::new(3, 0)), 3.0);
        assert!((octile(Cell::new(5, 1), Cell::new(2, 3)) - (1.0 + 2.0 * SQRT_2)).abs() < 1e-12);
    }

    #[test]
    fn no_corner_cutting() {
        let blocked = Open(3, 3, vec![Cell::new(1, 0)]);
        let diag = [Cell::new(0, 0), Cell::new(1, 1)];
        assert_eq!(path_cost(&blocked, &diag), None);
        let open = Open(3, 3, vec![]);
        assert_eq!(path_cost(&open, &diag), Some(SQRT_2));
        // Not adjacent, outside, blocked start.
        assert_eq!(path_cost(&open, &[Cell::new(0, 0), Cell::new(2, 0)]), None);
        assert_eq!(path_cost(&open, &[Cell::new(0, 0), Cell::new(3, 0)]), None);
        assert_eq!(path_cost(&blocked, &[Cell::new(1, 0)]), None);
        assert_eq!(path_cost(&open, &[Cell::new(2, 2)]), Some(0.0));
    }

    #[test]
    fn topology_edges() {
        let t = Topology {
            width: 3,
            height: 2,
        };
        assert_eq!(t.step(0, 2), None);
        assert_eq!(t.step(0, 4), Some(4));
        assert_eq!(t.step(5, 0), None);
        assert_eq!(t.step(5, 6), Some(1));
        assert_eq!(t.octile(0, 5), STRAIGHT + DIAGONAL);
    }

    #[test]
    fn fixed_point_costs() {
        assert_eq!(
            cell_cost(Some(1.0)),
            CellCost {
                straight: STRAIGHT,
                diagonal: DIAGONAL
            }
        );
        assert_eq!(cell_cost(Some(0.2)), cell_cost(Some(1.0)));
        assert_eq!(cell_cost(Some(1e9)), cell_cost(Some(MAX_WEIGHT)));
        assert!(cell_cost(None).is_blocked() && cell_cost(Some(f64::NAN)).is_blocked());
        assert!((to_f64(DIAGONAL) - SQRT_2).abs() < 1e-9);
        assert_eq!(to_f64(INF), f64::INFINITY);
        // The largest finite path of the largest grid fits with room to spare.
        let worst =
            (crate::GridGeometry::MAX_CELLS as f64) * to_f64(cell_cost(Some(MAX_WEIGHT)).diagonal);
        assert!(worst * SCALE < (INF / 2) as f64);
    }
}
