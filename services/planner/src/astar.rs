//! A* from scratch on the same graph as D* Lite: the reference D* Lite is checked against, and
//! what the replanning benchmark compares it with.
//!
//! Same neighbourhood (8-connected), same move costs (1 and sqrt(2) times the larger weight),
//! same corner rule (no corner cutting), same octile heuristic; ties in f go to the larger g
//! (smaller h). The heuristic is consistent, so a closed cell is never reopened.

use core::fmt;

use crate::cost::{CostMap, Fixed, INF, Topology, cell_cost, to_f64};
use crate::dstar::SearchStats;
use crate::geometry::{Cell, GridGeometry};
use crate::heap::IndexedHeap;

/// What an A* search found.
#[derive(Debug, Clone, PartialEq)]
pub struct AStarResult {
    /// The path start, ..., goal; `None` if the goal cannot be reached.
    pub path: Option<Vec<Cell>>,
    /// Cost (infinity without a path) and cells closed.
    pub stats: SearchStats,
}

impl AStarResult {
    /// Cost of the path in cells, infinity without one.
    pub fn cost(&self) -> f64 {
        self.stats.cost
    }
}

/// A reusable A* searcher: keeps its buffers between searches on grids of the same size (each
/// search still starts from scratch; the buffers are reset by generation counters, not by
/// clearing).
#[derive(Debug, Clone, Default)]
pub struct AStar {
    g: Vec<Fixed>,
    parent: Vec<u32>,
    seen: Vec<u32>,
    closed: Vec<u32>,
    generation: u32,
    open: Option<IndexedHeap>,
}

/// One A* search with fresh buffers; see [`AStar::search`].
pub fn astar(map: &impl CostMap, start: Cell, goal: Cell) -> Result<AStarResult, AStarError> {
    AStar::new().search(map, start, goal)
}

impl AStar {
    /// A searcher with no buffers yet.
    pub fn new() -> AStar {
        AStar::default()
    }

    /// The shortest path from `start` to `goal` on `map`. A blocked start or goal gives no
    /// path (not an error), except that a start equal to the goal is a path of one cell and
    /// cost 0, as for [`DStarLite`](crate::DStarLite).
    pub fn search(
        &mut self,
        map: &impl CostMap,
        start: Cell,
        goal: Cell,
    ) -> Result<AStarResult, AStarError> {
        let (width, height) = (map.width(), map.height());
        let n = match width.checked_mul(height) {
            Some(n) if n > 0 && n <= GridGeometry::MAX_CELLS => n,
            _ => return Err(AStarError::BadGrid { width, height }),
        };
        let topo = Topology { width, height };
        let Some(s) = topo.vertex(start) else {
            return Err(AStarError::StartOutsideGrid {
                cell: start,
                width,
                height,
            });
        };
        let Some(t) = topo.vertex(goal) else {
            return Err(AStarError::GoalOutsideGrid {
                cell: goal,
                width,
                height,
            });
        };
        if self.g.len() != n {
            self.g = vec![INF; n];
            self.parent = vec![u32::MAX; n];
            self.seen = vec![0; n];
            self.closed = vec![0; n];
            self.generation = 0;
            self.open = None;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.seen.iter_mut().for_each(|x| *x = 0);
            self.closed.iter_mut().for_each(|x| *x = 0);
            self.generation = 1;
        }
        let generation = self.generation;
        let mut open = self.open.take().unwrap_or_else(|| IndexedHeap::new(n));
        open.clear();

        let weight = |v: usize| {
            let c = topo.cell(v);
            cell_cost(map.weight(c.col, c.row))
        };
        let mut expansions = 0usize;
        let mut found = false;
        if s == t {
            // Already there, even on a blocked cell (as D* Lite: rhs(goal) = 0).
            found = true;
            self.g[t] = 0;
        } else if !weight(s).is_blocked() && !weight(t).is_blocked() {
            self.g[s] = 0;
            self.parent[s] = u32::MAX;
            self.seen[s] = generation;
            let h = topo.octile(s, t);
            open.push_or_update(s, [h, h]);
            while let Some((u, _)) = open.pop() {
                self.closed[u] = generation;
                expansions += 1;
                if u == t {
                    found = true;
                    break;
                }
                let gu = self.g[u];
                for m in 0..8 {
                    let Some((v, c)) = topo.cost(weight, u, m) else {
                        continue;
                    };
                    if c == INF || self.closed[v] == generation {
                        continue;
                    }
                    let gv = gu.saturating_add(c);
                    if self.seen[v] != generation || gv < self.g[v] {
                        self.seen[v] = generation;
                        self.g[v] = gv;
                        self.parent[v] = u as u32;
                        let h = topo.octile(v, t);
                        open.push_or_update(v, [gv.saturating_add(h), h]);
                    }
                }
            }
        }
        open.clear();
        self.open = Some(open);
        if !found {
            return Ok(AStarResult {
                path: None,
                stats: SearchStats {
                    expansions,
                    cost: f64::INFINITY,
                },
            });
        }
        let mut path = vec![topo.cell(t)];
        let mut v = t;
        while v != s {
            let p = self.parent[v] as usize;
            if p >= n || path.len() > n {
                break;
            }
            v = p;
            path.push(topo.cell(v));
        }
        path.reverse();
        Ok(AStarResult {
            path: Some(path),
            stats: SearchStats {
                expansions,
                cost: to_f64(self.g[t]),
            },
        })
    }
}

/// Why an A* search refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum AStarError {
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

impl fmt::Display for AStarError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AStarError::BadGrid { width, height } => write!(
                f,
                "A*: a {width} x {height} grid is empty or larger than {} cells",
                GridGeometry::MAX_CELLS
            ),
            AStarError::StartOutsideGrid {
                cell,
                width,
                height,
            } => write!(f, "A*: start {cell} is outside the {width} x {height} grid"),
            AStarError::GoalOutsideGrid {
                cell,
                width,
                height,
            } => write!(f, "A*: goal {cell} is outside the {width} x {height} grid"),
        }
    }
}

impl std::error::Error for AStarError {}

#[cfg(test)]
mod test {
    use super::*;
    use crate::movingai::parse_map;

    #[test]
    fn finds_the_way_round_and_reuses_buffers() {
        let m = parse_map("type octile\nheight 3\nwidth 5\nmap\n.....\n.@@@.\n.....\n").unwrap();
        let mut a = AStar::new();
        let r = a.search(&m, Cell::new(0, 1), Cell::new(4, 1)).unwrap();
        // (0,1) -> (1,0)? No: the diagonal would cut (1,1). Up, 4 across, down: 6.
        assert!((r.cost() - 6.0).abs() < 1e-12, "{}", r.cost());
        let p = r.path.unwrap();
        assert_eq!(p.len(), 7);
        assert_eq!(crate::cost::path_cost(&m, &p), Some(6.0));
        let r = a.search(&m, Cell::new(0, 0), Cell::new(4, 2)).unwrap();
        // Every diagonal next to the wall would cut one of its cells.
        assert!((r.cost() - 6.0).abs() < 1e-12);
        let r = a.search(&m, Cell::new(0, 0), Cell::new(1, 2)).unwrap();
        assert!((r.cost() - 3.0).abs() < 1e-12);
        let r = a.search(&m, Cell::new(1, 1), Cell::new(4, 2)).unwrap();
        assert!(r.path.is_none() && r.cost().is_infinite());
        assert!(a.search(&m, Cell::new(5, 0), Cell::new(0, 0)).is_err());
        assert!(a.search(&m, Cell::new(0, 0), Cell::new(0, 3)).is_err());
    }
}
