//! D* Lite (Koenig and Likhachev 2002), the optimised version with the key modifier km.
//!
//! # Which D* Lite
//!
//! The paper's Fig. 6 (Pratama et al., section 5.2) prints D* Lite *without* the key modifier:
//! keys are `[min(g, rhs) + h(s_start, s); min(g, rhs)]` and `Main()` never moves the start.
//! That is correct only while the start stays where it was (it is LPA* searching from the
//! goal). A vehicle that moves changes `h(s_start, s)` under every key already in the queue, so
//! the queue order is no longer a lower bound and the search can stop early with a wrong
//! g(s_start). Koenig and Likhachev fix this with km: when the start has moved from s_last to
//! s_start, km grows by h(s_last, s_start) before the next changes are applied (their Fig. 4,
//! lines 38-39), keys become `[min(g, rhs) + h(s_start, s) + km; min(g, rhs)]`, and keys that
//! turn out too small are lazily raised when popped (Fig. 4, lines 12-15). This module is that
//! optimised version (Fig. 4): `UpdateVertex` with an indexed heap (insert, update and remove
//! without scanning the queue), the rhs shortcuts of lines 20, 26 and 43-46 instead of full
//! minimisations, and g(u) left in the queue until `UpdateVertex` decides (line 11).
//!
//! The search stops as Fig. 4 line 10 says: when no queued key is below the start's key and
//! the start is not underconsistent (rhs(s_start) > g(s_start)). The start may then still be
//! overconsistent; its rhs, the minimum over its successors of c + g, is its goal distance,
//! and it is what [`DStarLite::cost`] reports.
//!
//! # Numbers
//!
//! Costs, g, rhs, km and keys are fixed-point integers (2^30 per straight move of weight 1),
//! converted to cells (f64) only for reporting. D* Lite depends on exact ties: with floating
//! point, a vertex whose k1 came out one ulp above the start's k1 (the same real number)
//! sorted after the start, the search stopped early and reported a path 2 - sqrt(2) too short
//! (the regression test `invariants` pins this). Integer sums are exact.
//!
//! # Graph
//!
//! 8-connected cells of a [`CostMap`]; a move costs 1 (straight) or sqrt(2) (diagonal) times
//! the larger weight of its two cells; a diagonal needs both straight cells it passes between to
//! be traversable (no corner cutting); the heuristic is the octile distance, admissible and
//! consistent because every weight is at least 1. The search runs from the goal to the start,
//! so g(s) is the cost from s to the goal and the path is read by greedy descent from the start.

use core::fmt;

use serde::Serialize;

use crate::cost::{CellCost, CostMap, Fixed, INF, Topology, cell_cost, costs_of, to_f64};
use crate::geometry::{Cell, GridGeometry};
use crate::heap::{IndexedHeap, Key, key_less};

/// Counters of the last [`DStarLite::compute_shortest_path`] (or A* search).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct SearchStats {
    /// Vertex expansions: vertices made consistent (g = rhs, Fig. 4 line 17) or underconsistent
    /// vertices reset to infinity (line 24); for A*, vertices closed.
    pub expansions: usize,
    /// Cost of the shortest path from the start to the goal in cells (1 per straight move),
    /// infinity if there is none.
    pub cost: f64,
}

/// The D* Lite planner on a grid.
///
/// Use: [`new`](DStarLite::new), [`compute_shortest_path`](DStarLite::compute_shortest_path),
/// [`path`](DStarLite::path); then, as the vehicle moves and the grid changes,
/// [`move_start`](DStarLite::move_start), [`update_cells`](DStarLite::update_cells) with the
/// cells whose weight changed (e.g. from [`OccupancyGrid::mark_scan`](crate::OccupancyGrid::mark_scan)),
/// and `compute_shortest_path` again. The planner keeps its own copy of the cell weights, read
/// from the grid in `new` and for the cells named in `update_cells`; the goal is fixed (a new
/// goal is a new planner).
#[derive(Debug, Clone)]
pub struct DStarLite {
    topo: Topology,
    /// Cell costs as last read from the grid.
    w: Vec<CellCost>,
    /// g and rhs in fixed point ([`INF`] for infinity).
    g: Vec<Fixed>,
    rhs: Vec<Fixed>,
    open: IndexedHeap,
    start: usize,
    goal: usize,
    /// s_last of Fig. 4: the start when km was last brought up to date.
    last: usize,
    km: Fixed,
    stats: SearchStats,
    /// A change (edge costs or start) since the last search.
    stale: bool,
    /// Scratch for deduplicating the vertices touched by an update.
    mark: Vec<u32>,
    mark_gen: u32,
}

impl DStarLite {
    /// A planner from `start` to `goal` on `grid` (Fig. 4, `Initialize`: every g and rhs
    /// infinite, rhs(goal) = 0, the goal queued). No search yet.
    pub fn new(grid: &impl CostMap, start: Cell, goal: Cell) -> Result<DStarLite, DStarNewError> {
        let (width, height) = (grid.width(), grid.height());
        let n = match width.checked_mul(height) {
            Some(n) if n > 0 && n <= GridGeometry::MAX_CELLS => n,
            _ => return Err(DStarNewError::BadGrid { width, height }),
        };
        let topo = Topology { width, height };
        let Some(s) = topo.vertex(start) else {
            return Err(DStarNewError::StartOutsideGrid {
                cell: start,
                width,
                height,
            });
        };
        let Some(t) = topo.vertex(goal) else {
            return Err(DStarNewError::GoalOutsideGrid {
                cell: goal,
                width,
                height,
            });
        };
        let mut me = DStarLite {
            topo,
            w: costs_of(grid),
            g: vec![INF; n],
            rhs: vec![INF; n],
            open: IndexedHeap::new(n),
            start: s,
            goal: t,
            last: s,
            km: 0,
            stats: SearchStats {
                expansions: 0,
                cost: f64::INFINITY,
            },
            stale: true,
            mark: vec![0; n],
            mark_gen: 0,
        };
        me.rhs[t] = 0;
        me.open.push_or_update(t, [me.topo.octile(s, t), 0]);
        Ok(me)
    }

    /// The start.
    pub fn start(&self) -> Cell {
        self.topo.cell(self.start)
    }

    /// The goal.
    pub fn goal(&self) -> Cell {
        self.topo.cell(self.goal)
    }

    /// The key modifier km in cells (0 until the start has moved and changes were applied).
    pub fn km(&self) -> f64 {
        to_f64(self.km)
    }

    /// g(cell), the cost from `cell` to the goal as far as the search knows (infinity where
    /// unknown or unreachable), `None` outside the grid.
    pub fn g(&self, cell: Cell) -> Option<f64> {
        self.topo.vertex(cell).map(|v| to_f64(self.g[v]))
    }

    /// Counters of the last search.
    pub fn stats(&self) -> SearchStats {
        self.stats
    }

    /// Vertex expansions of the last search.
    pub fn expansions(&self) -> usize {
        self.stats.expansions
    }

    /// Cost of the shortest path found by the last search, in cells (multiply by the
    /// resolution for metres); infinity if there is none.
    pub fn cost(&self) -> f64 {
        self.stats.cost
    }

    /// Whether the start or an edge cost changed since the last search (then
    /// [`path`](DStarLite::path) refuses until the next one).
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    #[inline]
    fn key(&self, s: usize) -> Key {
        let m = self.g[s].min(self.rhs[s]);
        if m == INF {
            return [INF, INF];
        }
        [
            m.saturating_add(self.topo.octile(self.start, s))
                .saturating_add(self.km),
            m,
        ]
    }

    /// Fig. 4, `UpdateVertex`.
    #[inline]
    fn update_vertex(&mut self, u: usize) {
        if self.g[u] != self.rhs[u] {
            let k = self.key(u);
            self.open.push_or_update(u, k);
        } else {
            self.open.remove(u);
        }
    }

    /// min over successors s' of c(s, s') + g(s') (Fig. 4, lines 27 and 46).
    fn best_successor(&self, s: usize) -> Fixed {
        let w = &self.w;
        let mut best = INF;
        for m in 0..8 {
            if let Some((v, c)) = self.topo.cost(|i| w[i], s, m) {
                let t = c.saturating_add(self.g[v]);
                if t < best {
                    best = t;
                }
            }
        }
        best
    }

    /// Fig. 4 lines 38-39: km += h(s_last, s_start), s_last = s_start.
    fn sync_km(&mut self) {
        if self.last != self.start {
            self.km = self
                .km
                .saturating_add(self.topo.octile(self.last, self.start));
            self.last = self.start;
        }
    }

    /// Fig. 4, `ComputeShortestPath`: expands vertices until the start is consistent and no
    /// queued key is below its key. Returns the counters (also kept for
    /// [`stats`](DStarLite::stats)).
    pub fn compute_shortest_path(&mut self) -> SearchStats {
        self.sync_km();
        let mut expansions = 0usize;
        loop {
            let top_key = self.open.top_key();
            let start = self.start;
            if !(key_less(top_key, self.key(start)) || self.rhs[start] > self.g[start]) {
                break;
            }
            let Some(u) = self.open.top() else {
                break;
            };
            let k_new = self.key(u);
            if key_less(top_key, k_new) {
                // Line 15: the key was computed for an older start; raise it.
                self.open.push_or_update(u, k_new);
            } else if self.g[u] > self.rhs[u] {
                // Lines 17-21: overconsistent, make it consistent and relax its predecessors.
                expansions += 1;
                let gu = self.rhs[u];
                self.g[u] = gu;
                self.open.remove(u);
                for m in 0..8 {
                    let w = &self.w;
                    let Some((s, c)) = self.topo.cost(|i| w[i], u, m) else {
                        continue;
                    };
                    if c == INF {
                        continue;
                    }
                    if s != self.goal {
                        let t = c.saturating_add(gu);
                        if t < self.rhs[s] {
                            self.rhs[s] = t;
                        }
                    }
                    self.update_vertex(s);
                }
            } else {
                // Lines 23-28: underconsistent, reset g and repair the rhs that relied on it.
                expansions += 1;
                let g_old = self.g[u];
                self.g[u] = INF;
                for m in 0..8 {
                    let w = &self.w;
                    let Some((s, c)) = self.topo.cost(|i| w[i], u, m) else {
                        continue;
                    };
                    if c == INF {
                        continue;
                    }
                    if self.rhs[s] == c.saturating_add(g_old) && s != self.goal {
                        self.rhs[s] = self.best_successor(s);
                    }
                    self.update_vertex(s);
                }
                // s = u: rhs(u) does not depend on g(u); only its queue entry changes.
                self.update_vertex(u);
            }
        }
        // Fig. 4 stops once the start is not underconsistent and no key is below its key;
        // the start may stay overconsistent (g > rhs), and rhs(s_start) = min over successors
        // of c + g is then its distance (the greedy descent reads the same successors).
        self.stats = SearchStats {
            expansions,
            cost: to_f64(self.rhs[self.start]),
        };
        self.stale = false;
        self.stats
    }

    /// Moves the start to `new_start` (the vehicle's cell). km is brought up to date lazily,
    /// as in Fig. 4 lines 37-39: by h(s_last, s_start) when the next edge-cost change is applied
    /// or the next search starts, so several moves between two changes add one term, not one
    /// per move. Call [`compute_shortest_path`](DStarLite::compute_shortest_path) before
    /// reading the path again (cheap when the new start lies on the old path).
    pub fn move_start(&mut self, new_start: Cell) -> Result<(), MoveStartError> {
        let Some(s) = self.topo.vertex(new_start) else {
            return Err(MoveStartError::OutsideGrid {
                cell: new_start,
                width: self.topo.width,
                height: self.topo.height,
            });
        };
        if s != self.start {
            self.start = s;
            self.stale = true;
        }
        Ok(())
    }

    /// Re-reads the weights of `changed` cells from `grid` and repairs rhs for every directed
    /// edge whose cost changed (Fig. 4, lines 38-47): edges into and out of a changed cell, and
    /// the diagonals that pass beside it (the corner rule). Returns the number of directed
    /// edges whose cost changed. Cells may repeat; the grid must have the size the planner was
    /// built with. Nothing is changed on error.
    pub fn update_cells(
        &mut self,
        grid: &impl CostMap,
        changed: &[Cell],
    ) -> Result<usize, UpdateCellsError> {
        let (width, height) = (grid.width(), grid.height());
        if (width, height) != (self.topo.width, self.topo.height) {
            return Err(UpdateCellsError::GridMismatch {
                width,
                height,
                planner_width: self.topo.width,
                planner_height: self.topo.height,
            });
        }
        if let Some(&cell) = changed.iter().find(|c| self.topo.vertex(**c).is_none()) {
            return Err(UpdateCellsError::OutsideGrid {
                cell,
                width,
                height,
            });
        }
        // Which weights really change.
        let mut new_weights: Vec<(usize, CellCost)> = Vec::with_capacity(changed.len());
        for &cell in changed {
            let v = cell.row * width + cell.col;
            let w = cell_cost(grid.weight(cell.col, cell.row));
            if w != self.w[v] {
                new_weights.push((v, w));
            }
        }
        if new_weights.is_empty() {
            return Ok(0);
        }
        self.sync_km();
        // Vertices whose outgoing edges may change: the changed cells and their 8 neighbours
        // (a diagonal beside a changed cell starts at one of its straight neighbours).
        self.mark_gen = self.mark_gen.wrapping_add(1);
        if self.mark_gen == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.mark_gen = 1;
        }
        let mut sources: Vec<usize> = Vec::with_capacity(new_weights.len() * 9);
        for &(v, _) in &new_weights {
            for u in core::iter::once(v).chain((0..8).filter_map(|m| self.topo.step(v, m))) {
                if self.mark[u] != self.mark_gen {
                    self.mark[u] = self.mark_gen;
                    sources.push(u);
                }
            }
        }
        // Old costs of their edges, then the new weights.
        let mut edges: Vec<(usize, usize, usize, Fixed)> = Vec::with_capacity(sources.len() * 8);
        for &u in &sources {
            for m in 0..8 {
                let w = &self.w;
                if let Some((v, c_old)) = self.topo.cost(|i| w[i], u, m) {
                    edges.push((u, m, v, c_old));
                }
            }
        }
        for &(v, w) in &new_weights {
            self.w[v] = w;
        }
        let mut count = 0;
        for (u, m, v, c_old) in edges {
            let w = &self.w;
            let Some((_, c_new)) = self.topo.cost(|i| w[i], u, m) else {
                continue;
            };
            if c_new == c_old {
                continue;
            }
            count += 1;
            if c_old > c_new {
                // Line 44.
                if u != self.goal {
                    let t = c_new.saturating_add(self.g[v]);
                    if t < self.rhs[u] {
                        self.rhs[u] = t;
                    }
                }
            } else if self.rhs[u] == c_old.saturating_add(self.g[v]) && u != self.goal {
                // Line 46.
                self.rhs[u] = self.best_successor(u);
            }
            self.update_vertex(u);
        }
        self.stale = true;
        Ok(count)
    }

    /// Compares every cell's weight in `grid` with the planner's copy and applies the
    /// differences with [`update_cells`](DStarLite::update_cells); for callers that do not
    /// track changed cells (an O(cells) scan, no search).
    pub fn update_from(&mut self, grid: &impl CostMap) -> Result<usize, UpdateCellsError> {
        let (width, height) = (grid.width(), grid.height());
        if (width, height) != (self.topo.width, self.topo.height) {
            return Err(UpdateCellsError::GridMismatch {
                width,
                height,
                planner_width: self.topo.width,
                planner_height: self.topo.height,
            });
        }
        let mut changed = Vec::new();
        for (v, &w) in self.w.iter().enumerate() {
            let c = self.topo.cell(v);
            if cell_cost(grid.weight(c.col, c.row)) != w {
                changed.push(c);
            }
        }
        self.update_cells(grid, &changed)
    }

    /// The path from the start to the goal found by the last search: start, ..., goal, by
    /// greedy descent (from each cell, the neighbour s' with the least c(s, s') + g(s'); ties
    /// go to straight moves first). A start equal to the goal gives one cell.
    pub fn path(&self) -> Result<Vec<Cell>, PathError> {
        if self.stale {
            return Err(PathError::Stale);
        }
        let (start, goal) = (self.topo.cell(self.start), self.topo.cell(self.goal));
        if self.rhs[self.start] == INF {
            return Err(PathError::NoPath { start, goal });
        }
        self.descend(self.start)
    }

    /// The path from `cell` (not the start) to the goal by the same descent as
    /// [`path`](DStarLite::path), on the cost-to-goal values of the last search. Meaningful
    /// where that search settled `cell`: every cell that can reach the goal when the start
    /// cannot (the search then runs to exhaustion), which is how the planner leaves an
    /// obstacle's inflation. [`PathError::NoPath`] if `cell` cannot reach the goal or lies
    /// outside the grid.
    pub fn path_from(&self, cell: Cell) -> Result<Vec<Cell>, PathError> {
        if self.stale {
            return Err(PathError::Stale);
        }
        let goal = self.topo.cell(self.goal);
        let Some(from) = self.topo.vertex(cell) else {
            return Err(PathError::NoPath { start: cell, goal });
        };
        if self.g[from] == INF {
            return Err(PathError::NoPath { start: cell, goal });
        }
        self.descend(from)
    }

    fn descend(&self, from: usize) -> Result<Vec<Cell>, PathError> {
        let mut path = vec![self.topo.cell(from)];
        let mut s = from;
        let w = &self.w;
        while s != self.goal {
            let mut best = (INF, usize::MAX);
            for m in 0..8 {
                if let Some((v, c)) = self.topo.cost(|i| w[i], s, m) {
                    let t = c.saturating_add(self.g[v]);
                    if t < best.0 {
                        best = (t, v);
                    }
                }
            }
            if best.0 == INF || path.len() > self.g.len() {
                return Err(PathError::Broken {
                    at: self.topo.cell(s),
                });
            }
            s = best.1;
            path.push(self.topo.cell(s));
        }
        Ok(path)
    }
}

/// Why [`DStarLite::new`] refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DStarNewError {
    /// The grid has no cells or more than [`GridGeometry::MAX_CELLS`].
    BadGrid {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// The start cell is outside the grid.
    StartOutsideGrid {
        /// The start.
        cell: Cell,
        /// Columns of the grid.
        width: usize,
        /// Rows of the grid.
        height: usize,
    },
    /// The goal cell is outside the grid.
    GoalOutsideGrid {
        /// The goal.
        cell: Cell,
        /// Columns of the grid.
        width: usize,
        /// Rows of the grid.
        height: usize,
    },
}

impl fmt::Display for DStarNewError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DStarNewError::BadGrid { width, height } => write!(
                f,
                "D* Lite: a {width} x {height} grid is empty or larger than {} cells",
                GridGeometry::MAX_CELLS
            ),
            DStarNewError::StartOutsideGrid {
                cell,
                width,
                height,
            } => write!(
                f,
                "D* Lite: start {cell} is outside the {width} x {height} grid"
            ),
            DStarNewError::GoalOutsideGrid {
                cell,
                width,
                height,
            } => write!(
                f,
                "D* Lite: goal {cell} is outside the {width} x {height} grid"
            ),
        }
    }
}

impl std::error::Error for DStarNewError {}

/// Why [`DStarLite::move_start`] refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum MoveStartError {
    /// The new start is outside the grid.
    OutsideGrid {
        /// The new start.
        cell: Cell,
        /// Columns of the grid.
        width: usize,
        /// Rows of the grid.
        height: usize,
    },
}

impl fmt::Display for MoveStartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MoveStartError::OutsideGrid {
                cell,
                width,
                height,
            } => write!(
                f,
                "D* Lite: new start {cell} is outside the {width} x {height} grid"
            ),
        }
    }
}

impl std::error::Error for MoveStartError {}

/// Why [`DStarLite::update_cells`] refused (and changed nothing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum UpdateCellsError {
    /// The grid is not the size the planner was built for.
    GridMismatch {
        /// Columns of the grid given.
        width: usize,
        /// Rows of the grid given.
        height: usize,
        /// Columns of the planner's grid.
        planner_width: usize,
        /// Rows of the planner's grid.
        planner_height: usize,
    },
    /// A changed cell is outside the grid.
    OutsideGrid {
        /// The cell.
        cell: Cell,
        /// Columns of the grid.
        width: usize,
        /// Rows of the grid.
        height: usize,
    },
}

impl fmt::Display for UpdateCellsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UpdateCellsError::GridMismatch {
                width,
                height,
                planner_width,
                planner_height,
            } => write!(
                f,
                "D* Lite: grid of {width} x {height} cells given to a planner built on {planner_width} x {planner_height}"
            ),
            UpdateCellsError::OutsideGrid {
                cell,
                width,
                height,
            } => write!(
                f,
                "D* Lite: changed {cell} is outside the {width} x {height} grid"
            ),
        }
    }
}

impl std::error::Error for UpdateCellsError {}

/// Why [`DStarLite::path`] has no path to give.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PathError {
    /// The start or the edge costs changed after the last search (or there was none): call
    /// [`DStarLite::compute_shortest_path`] first.
    Stale,
    /// The goal cannot be reached from the start on the current grid.
    NoPath {
        /// The start.
        start: Cell,
        /// The goal.
        goal: Cell,
    },
    /// The greedy descent found no finite successor (an internal inconsistency; not expected).
    Broken {
        /// Where the descent stopped.
        at: Cell,
    },
}

impl fmt::Display for PathError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PathError::Stale => write!(
                f,
                "D* Lite: the grid or the start changed since the last search; search again first"
            ),
            PathError::NoPath { start, goal } => {
                write!(f, "D* Lite: no path from start {start} to goal {goal}")
            }
            PathError::Broken { at } => write!(
                f,
                "D* Lite: path descent stopped at {at} (inconsistent g values)"
            ),
        }
    }
}

impl std::error::Error for PathError {}

#[cfg(test)]
mod test {
    use super::*;
    use crate::movingai::MovingAiMap;

    fn map(rows: &[&str]) -> MovingAiMap {
        let text = format!(
            "type octile\nheight {}\nwidth {}\nmap\n{}\n",
            rows.len(),
            rows[0].len(),
            rows.join("\n")
        );
        crate::movingai::parse_map(&text).unwrap()
    }

    #[test]
    fn open_grid_is_octile() {
        let m = map(&["......", "......", "......", "......"]);
        let mut d = DStarLite::new(&m, Cell::new(0, 0), Cell::new(5, 3)).unwrap();
        assert_eq!(d.path(), Err(PathError::Stale));
        let s = d.compute_shortest_path();
        assert!((s.cost - (2.0 + 3.0 * core::f64::consts::SQRT_2)).abs() < 1e-8);
        let p = d.path().unwrap();
        assert_eq!(p.first(), Some(&Cell::new(0, 0)));
        assert_eq!(p.last(), Some(&Cell::new(5, 3)));
        assert_eq!(p.len(), 6);
        assert!((crate::cost::path_cost(&m, &p).unwrap() - s.cost).abs() < 1e-8);
    }

    #[test]
    fn replans_around_a_new_wall_and_follows_the_start() {
        let mut m = map(&["..........", "..........", "..........", ".........."]);
        let mut d = DStarLite::new(&m, Cell::new(0, 1), Cell::new(9, 1)).unwrap();
        assert_eq!(d.compute_shortest_path().cost, 9.0);
        // A wall across rows 0..=2 at column 5: the way round is via row 3.
        let wall: Vec<Cell> = (0..3).map(|r| Cell::new(5, r)).collect();
        for &c in &wall {
            m.set_passable(c, false);
        }
        assert!(d.update_cells(&m, &wall).unwrap() > 0);
        assert_eq!(d.path(), Err(PathError::Stale));
        let s = d.compute_shortest_path();
        let sq = core::f64::consts::SQRT_2;
        // (0,1) -> (4,3), straight through (5,3) to (6,3), -> (9,1); no diagonal into (5,3).
        assert!((s.cost - (5.0 + 4.0 * sq)).abs() < 1e-9, "{}", s.cost);
        let p = d.path().unwrap();
        assert!(p.contains(&Cell::new(5, 3)));
        // Move the start two cells along the path, then close row 3 too: no path.
        d.move_start(p[2]).unwrap();
        m.set_passable(Cell::new(5, 3), false);
        d.update_cells(&m, &[Cell::new(5, 3)]).unwrap();
        assert!(d.km() > 0.0);
        assert!(d.compute_shortest_path().cost.is_infinite());
        assert!(matches!(d.path(), Err(PathError::NoPath { .. })));
        // Reopen: back to a finite cost from the new start.
        m.set_passable(Cell::new(5, 0), true);
        d.update_cells(&m, &[Cell::new(5, 0)]).unwrap();
        let s = d.compute_shortest_path();
        let want = crate::astar::astar(&m, p[2], Cell::new(9, 1))
            .unwrap()
            .cost();
        assert!((s.cost - want).abs() < 1e-9);
    }

    #[test]
    fn rejects_cells_outside() {
        let m = map(&["..", ".."]);
        assert!(matches!(
            DStarLite::new(&m, Cell::new(2, 0), Cell::new(0, 0)),
            Err(DStarNewError::StartOutsideGrid { .. })
        ));
        assert!(matches!(
            DStarLite::new(&m, Cell::new(0, 0), Cell::new(0, 9)),
            Err(DStarNewError::GoalOutsideGrid { .. })
        ));
        let mut d = DStarLite::new(&m, Cell::new(0, 0), Cell::new(1, 1)).unwrap();
        assert!(d.move_start(Cell::new(5, 5)).is_err());
        assert!(d.update_cells(&m, &[Cell::new(0, 2)]).is_err());
        let other = map(&["...", "..."]);
        assert!(matches!(
            d.update_cells(&other, &[]),
            Err(UpdateCellsError::GridMismatch { .. })
        ));
        d.compute_shortest_path();
        assert_eq!(d.path().unwrap().len(), 2);
        let d = DStarLite::new(&m, Cell::new(1, 1), Cell::new(1, 1));
        let mut d = d.unwrap();
        assert_eq!(d.compute_shortest_path().cost, 0.0);
        assert_eq!(d.path().unwrap(), vec![Cell::new(1, 1)]);
    }
}

#[cfg(test)]
mod invariants {
    use super::*;
    use crate::movingai::MovingAiMap;

    impl DStarLite {
        /// After a search: every rhs is the minimum over the successors, and exactly the
        /// inconsistent vertices are queued.
        fn check_invariants(&self, when: &str) {
            for s in 0..self.g.len() {
                if s != self.goal {
                    assert_eq!(
                        self.rhs[s],
                        self.best_successor(s),
                        "{when}: rhs of vertex {s}"
                    );
                }
                let inconsistent = self.g[s] != self.rhs[s];
                assert_eq!(
                    inconsistent,
                    self.open.contains(s),
                    "{when}: queue of vertex {s}"
                );
            }
        }
    }

    /// Regression: with floating-point keys, a vertex whose k1 came out one ulp above the
    /// start's (the same real value) sorted after it, the search stopped, and the cost was
    /// 2 - sqrt(2) too low (67.53 instead of 68.11, change 8 of this sequence). Fixed-point
    /// costs make key ties exact.
    #[test]
    fn invariants_hold_and_costs_match_astar_over_a_long_sequence() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (width, height) = (48, 40);
        let mut m = MovingAiMap::open(width, height).unwrap();
        for r in 0..height {
            for c in 0..width {
                if next() % 10 < 2 {
                    m.set_passable(Cell::new(c, r), false);
                }
            }
        }
        let goal = Cell::new(width - 2, height - 2);
        m.set_passable(Cell::new(1, 1), true);
        m.set_passable(goal, true);
        let mut d = DStarLite::new(&m, Cell::new(1, 1), goal).unwrap();
        d.compute_shortest_path();
        d.check_invariants("first");
        let mut path = d.path().ok();
        for k in 0..300 {
            let r = next();
            let c = match (&path, r % 4) {
                (Some(p), 0 | 1) if p.len() > 2 => p[1 + (next() as usize) % (p.len() - 2)],
                _ => Cell::new(next() as usize % width, next() as usize % height),
            };
            if c == d.start() || c == goal {
                continue;
            }
            let passable = m.is_passable(c);
            m.set_passable(c, !passable);
            if r % 7 == 0
                && let Some(p) = &path
            {
                d.move_start(p[(1 + (next() as usize) % 3).min(p.len() - 1)])
                    .unwrap();
            }
            d.update_cells(&m, &[c]).unwrap();
            for s in 0..d.g.len() {
                if s != d.goal {
                    assert_eq!(d.rhs[s], d.best_successor(s), "after update {k}");
                }
            }
            d.compute_shortest_path();
            d.check_invariants(&format!("after search {k}"));
            let want = crate::astar::astar(&m, d.start(), goal).unwrap().cost();
            assert_eq!(d.cost(), want, "change {k}");
            path = d.path().ok();
        }
    }
}
