//! D* Lite against A* from scratch: on random grids, after random edge-cost changes (cells
//! blocked and freed anywhere and on the current path, weights changed) and with the start
//! moving along the path, the incremental search must give the cost A* gives, after every
//! change, and a valid path of that cost.

use agv_model::Pose2;
use agv_planner::{
    Cell, CellState, CostMap, DStarLite, GridConfig, GridGeometry, GridMap, OccupancyGrid,
    PathError, Traversal, UnknownPolicy, astar, path_cost,
};
use proptest::prelude::*;

/// A grid with a weight per cell (`None` blocked).
#[derive(Debug, Clone)]
struct Weighted {
    width: usize,
    height: usize,
    cells: Vec<Option<f64>>,
}

impl CostMap for Weighted {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    fn weight(&self, col: usize, row: usize) -> Option<f64> {
        if col < self.width && row < self.height {
            self.cells[row * self.width + col]
        } else {
            None
        }
    }
}

fn weight_of(code: u8) -> Option<f64> {
    match code % 10 {
        0..=2 => None,
        3 => Some(1.5),
        4 => Some(3.0),
        _ => Some(1.0),
    }
}

/// Checks D* Lite against A* at the current state; returns D* Lite's path if there is one.
fn check(
    d: &mut DStarLite,
    grid: &impl CostMap,
    context: &str,
) -> Result<Option<Vec<Cell>>, TestCaseError> {
    let stats = d.compute_shortest_path();
    let reference = astar(grid, d.start(), d.goal()).unwrap();
    let (got, want) = (stats.cost, reference.cost());
    if want.is_infinite() {
        prop_assert!(got.is_infinite(), "{context}: D* Lite {got}, A* no path");
        prop_assert!(
            matches!(d.path(), Err(PathError::NoPath { .. })),
            "{context}"
        );
        return Ok(None);
    }
    prop_assert!(
        got == want,
        "{context}: D* Lite {got}, A* {want} (the same fixed-point costs: must be equal)"
    );
    let path = d
        .path()
        .map_err(|e| TestCaseError::fail(format!("{context}: {e}")))?;
    prop_assert_eq!(path.first().copied(), Some(d.start()));
    prop_assert_eq!(path.last().copied(), Some(d.goal()));
    if d.start() == d.goal() {
        // Already there (even on a blocked cell): one cell, cost 0.
        prop_assert_eq!(path.len(), 1);
        prop_assert_eq!(got, 0.0);
        return Ok(Some(path));
    }
    let real = path_cost(grid, &path);
    prop_assert!(
        real.is_some_and(|c| (c - want).abs() <= 1e-7 * want.max(1.0)),
        "{context}: path cost {real:?}, A* {want}"
    );
    Ok(Some(path))
}

#[derive(Debug, Clone)]
enum Op {
    /// Set the weight of a random cell.
    Set(usize, u8),
    /// Block the path cell at this fraction of the path (from the start).
    BlockOnPath(u8),
    /// Block a cell next to the path.
    BlockBesidePath(u8, u8),
    /// Move the start this many cells along the path.
    Move(u8),
    /// Several random cells at once.
    Many(Vec<(usize, u8)>),
    /// Re-read the whole grid with `update_from` after changing a cell.
    SetAndResync(usize, u8),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        3 => (any::<usize>(), any::<u8>()).prop_map(|(i, c)| Op::Set(i, c)),
        3 => any::<u8>().prop_map(Op::BlockOnPath),
        2 => (any::<u8>(), any::<u8>()).prop_map(|(a, b)| Op::BlockBesidePath(a, b)),
        3 => (1u8..6).prop_map(Op::Move),
        1 => proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8).prop_map(Op::Many),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(i, c)| Op::SetAndResync(i, c)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn dstar_lite_matches_astar_after_every_change(
        width in 1usize..18,
        height in 1usize..18,
        codes in proptest::collection::vec(any::<u8>(), 18 * 18),
        start in any::<usize>(),
        goal in any::<usize>(),
        ops in proptest::collection::vec(op(), 0..25),
    ) {
        let n = width * height;
        let mut grid = Weighted {
            width,
            height,
            cells: codes[..n].iter().map(|&c| weight_of(c)).collect(),
        };
        let cell = |i: usize| Cell::new(i % n % width, i % n / width);
        let (s, g) = (cell(start), cell(goal));
        let mut d = DStarLite::new(&grid, s, g).unwrap();
        let mut path = check(&mut d, &grid, "first search")?;
        for (k, op) in ops.into_iter().enumerate() {
            let context = format!("op {k}: {op:?}");
            let mut changed = Vec::new();
            let set = |grid: &mut Weighted, c: Cell, w: Option<f64>, changed: &mut Vec<Cell>| {
                grid.cells[c.row * width + c.col] = w;
                changed.push(c);
            };
            match op {
                Op::Set(i, code) => set(&mut grid, cell(i), weight_of(code), &mut changed),
                Op::BlockOnPath(f) => {
                    if let Some(p) = &path {
                        let c = p[(f as usize * (p.len() - 1)) / 255];
                        set(&mut grid, c, None, &mut changed);
                    }
                }
                Op::BlockBesidePath(f, side) => {
                    if let Some(p) = &path {
                        let c = p[(f as usize * (p.len() - 1)) / 255];
                        let (dc, dr) = [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)][side as usize % 4];
                        let (col, row) = (c.col as i64 + dc, c.row as i64 + dr);
                        if col >= 0 && row >= 0 && (col as usize) < width && (row as usize) < height {
                            set(&mut grid, Cell::new(col as usize, row as usize), None, &mut changed);
                        }
                    }
                }
                Op::Move(steps) => {
                    if let Some(p) = &path {
                        let next = p[(steps as usize).min(p.len() - 1)];
                        d.move_start(next).unwrap();
                    }
                }
                Op::Many(list) => {
                    for (i, code) in list {
                        set(&mut grid, cell(i), weight_of(code), &mut changed);
                    }
                }
                Op::SetAndResync(i, code) => {
                    grid.cells[cell(i).row * width + cell(i).col] = weight_of(code);
                    d.update_from(&grid).unwrap();
                }
            }
            if !changed.is_empty() {
                d.update_cells(&grid, &changed).unwrap();
            }
            path = check(&mut d, &grid, &context)?;
        }
    }

    /// The cells `mark_scan` reports are exactly the cells whose traversal changed, and D* Lite
    /// fed with them agrees with A* on the grid after every scan, for every unknown policy.
    #[test]
    fn scans_report_every_changed_cell(
        codes in proptest::collection::vec(0u8..10, 20 * 14),
        policy in 0u8..3,
        clearance in 0.0f64..0.5,
        scans in proptest::collection::vec(
            (0.0f64..8.0, -2.8f64..2.8, -3.2f64..3.2, proptest::collection::vec(0.0f32..9.0, 1..60)),
            1..8,
        ),
    ) {
        let g = GridGeometry::new(0.4, 0.0, -2.8, 20, 14).unwrap();
        let mut map = GridMap::new(g, CellState::Unknown);
        for (i, &c) in codes.iter().enumerate() {
            let state = match c {
                0 => CellState::Occupied,
                1..=5 => CellState::Free,
                _ => CellState::Unknown,
            };
            map.set(g.cell_of(i), state);
        }
        let unknown = [UnknownPolicy::Free, UnknownPolicy::Penalty(2.5), UnknownPolicy::Blocked][policy as usize];
        let config = GridConfig { clearance, unknown, ..GridConfig::default() };
        let mut grid = OccupancyGrid::from_map(&map, config).unwrap();
        let mut d = DStarLite::new(&grid, Cell::new(1, 1), Cell::new(18, 12)).unwrap();
        check(&mut d, &grid, "first search")?;
        for (k, (x, y, theta, ranges)) in scans.into_iter().enumerate() {
            let before: Vec<Traversal> = (0..g.len()).map(|i| grid.traversal(g.cell_of(i)).unwrap()).collect();
            let step = 4.7 / ranges.len() as f64;
            let report = grid
                .mark_scan(Pose2 { x, y, theta }, &ranges, -2.35, step, 8.0)
                .unwrap();
            let mut want: Vec<Cell> = (0..g.len())
                .filter(|&i| grid.traversal(g.cell_of(i)).unwrap() != before[i])
                .map(|i| g.cell_of(i))
                .collect();
            let mut got = report.changed.clone();
            want.sort();
            got.sort();
            prop_assert_eq!(&got, &want, "scan {}", k);
            d.move_start(Cell::new(1 + k % 3, 1)).unwrap();
            d.update_cells(&grid, &report.changed).unwrap();
            check(&mut d, &grid, &format!("scan {k}"))?;
        }
    }
}

/// Larger grids and longer change sequences with a deterministic generator: a 48 x 40 grid,
/// 300 changes, half of them on or beside the current path, the start following the path.
#[test]
fn long_random_sequences_on_larger_grids() {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for round in 0..6 {
        let (width, height) = (48, 40);
        let density = [2, 3, 4, 2, 3, 5][round];
        let mut grid = Weighted {
            width,
            height,
            cells: (0..width * height)
                .map(|_| {
                    if next() % 10 < density {
                        None
                    } else {
                        Some(1.0)
                    }
                })
                .collect(),
        };
        let start = Cell::new(1, 1);
        let goal = Cell::new(width - 2, height - 2);
        grid.cells[start.row * width + start.col] = Some(1.0);
        grid.cells[goal.row * width + goal.col] = Some(1.0);
        let mut d = DStarLite::new(&grid, start, goal).unwrap();
        let mut path = check(&mut d, &grid, "first").unwrap();
        for k in 0..300 {
            let r = next();
            let c = match (&path, r % 4) {
                (Some(p), 0 | 1) if p.len() > 2 => {
                    let i = 1 + (next() as usize) % (p.len() - 2);
                    p[i]
                }
                _ => Cell::new(next() as usize % width, next() as usize % height),
            };
            if c == d.start() || c == goal {
                continue;
            }
            let blocked = grid.cells[c.row * width + c.col].is_none();
            grid.cells[c.row * width + c.col] = if blocked { Some(1.0) } else { None };
            if r % 7 == 0
                && let Some(p) = &path
            {
                d.move_start(p[(1 + (next() as usize) % 3).min(p.len() - 1)])
                    .unwrap();
            }
            d.update_cells(&grid, &[c]).unwrap();
            path = check(&mut d, &grid, &format!("round {round} change {k}")).unwrap();
        }
    }
}
