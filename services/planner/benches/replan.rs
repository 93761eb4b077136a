//! Replanning benchmark: obstacles appear on the current path; D* Lite repairs its search
//! incrementally, A* searches again from scratch. Expansions and time, side by side, on the
//! MovingAI maps of `tests/data/movingai/` (or `AGV_MOVINGAI_DIR`).
//!
//! For each map, the 40 scenarios with the longest optimal paths are planned with D* Lite.
//! Then, separately for each distance class, three consecutive cells of the path are blocked
//! at that distance from the start, and both planners find the new shortest path (costs are
//! checked to be equal). "moved" rows: the vehicle has first driven a quarter of the path
//! (D* Lite `move_start`, km), then the cells 3 ahead of it are blocked.
//!
//! Time per replan is the median over trials of the median of 5 repetitions; D* Lite's time
//! covers `update_cells` + `compute_shortest_path` + `path`, A*'s the search with path
//! (buffers reused). Run: `cargo bench -p agv-planner`.

use std::path::PathBuf;
use std::time::Instant;

use agv_planner::movingai::{MovingAiMap, Scenario, parse_map, parse_scen};
use agv_planner::{AStar, Cell, DStarLite};

const MAPS: [&str; 4] = [
    "maze-32-32-2",
    "random-32-32-20",
    "room-32-32-4",
    "warehouse-10-20-10-2-1",
];
const SCENARIOS_PER_MAP: usize = 40;
const REPEAT: usize = 5;

fn dir() -> PathBuf {
    match std::env::var_os("AGV_MOVINGAI_DIR") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/movingai"),
    }
}

fn load(name: &str) -> (MovingAiMap, Vec<Scenario>) {
    let d = dir();
    let read =
        |p: PathBuf| std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let map = parse_map(&read(d.join(format!("{name}.map")))).expect("map");
    let scen = parse_scen(&read(d.join(format!("{name}-random-1.scen")))).expect("scen");
    (map, scen)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Where the blocked cells go.
#[derive(Clone, Copy)]
enum Place {
    /// Path index `n` from the start (clamped).
    Ahead(usize),
    /// This fraction of the path.
    Fraction(f64),
    /// `n` cells before the goal.
    BeforeGoal(usize),
    /// The vehicle drove a quarter of the path; block 3 cells ahead of it.
    Moved,
}

impl Place {
    fn label(self) -> String {
        match self {
            Place::Ahead(n) => format!("{n} cells ahead"),
            Place::Fraction(f) => format!("{:.0} % of the path", f * 100.0),
            Place::BeforeGoal(n) => format!("{n} cells before goal"),
            Place::Moved => "moved 1/4, 3 ahead".into(),
        }
    }
}

#[derive(Default)]
struct Row {
    trials: usize,
    mismatches: usize,
    d_exp: Vec<f64>,
    a_exp: Vec<f64>,
    d_us: Vec<f64>,
    a_us: Vec<f64>,
}

fn main() {
    let places = [
        Place::Ahead(3),
        Place::Fraction(0.25),
        Place::Fraction(0.5),
        Place::Fraction(0.75),
        Place::BeforeGoal(4),
        Place::Moved,
    ];
    println!(
        "Replanning after 3 cells of the current path are blocked: D* Lite (incremental) vs A* (from scratch)."
    );
    println!(
        "{SCENARIOS_PER_MAP} longest scenarios per map; expansions = mean per replan; time = median us per replan.\n"
    );
    println!(
        "| map | obstacle at | trials | D* Lite exp. | A* exp. | exp. ratio A*/D* | D* Lite us | A* us | time ratio A*/D* |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|");
    let mut astar = AStar::new();
    for name in MAPS {
        let (map, mut scen) = load(name);
        scen.sort_by(|a, b| b.optimal.total_cmp(&a.optimal));
        scen.truncate(SCENARIOS_PER_MAP);
        let mut initial = Row::default();
        let mut rows: Vec<Row> = places.iter().map(|_| Row::default()).collect();
        for s in &scen {
            let t = Instant::now();
            let mut base = DStarLite::new(&map, s.start, s.goal).expect("scenario in the map");
            let st = base.compute_shortest_path();
            initial.d_us.push(t.elapsed().as_secs_f64() * 1e6);
            initial.d_exp.push(st.expansions as f64);
            let t = Instant::now();
            let first = astar
                .search(&map, s.start, s.goal)
                .expect("scenario in the map");
            initial.a_us.push(t.elapsed().as_secs_f64() * 1e6);
            initial.a_exp.push(first.stats.expansions as f64);
            initial.trials += 1;
            let Ok(path) = base.path() else { continue };
            if path.len() < 10 {
                continue;
            }
            for (place, row) in places.iter().zip(rows.iter_mut()) {
                let n = path.len();
                let (start, at) = match *place {
                    Place::Ahead(k) => (0, k),
                    Place::Fraction(f) => (0, (f * n as f64) as usize),
                    Place::BeforeGoal(k) => (0, n.saturating_sub(k + 3)),
                    Place::Moved => (n / 4, n / 4 + 3),
                };
                let blocked: Vec<Cell> = (at..at + 3)
                    .filter(|&i| i > start && i + 1 < n)
                    .map(|i| path[i])
                    .collect();
                if blocked.is_empty() {
                    continue;
                }
                let mut changed_map = map.clone();
                for &c in &blocked {
                    changed_map.set_passable(c, false);
                }
                let mut d_times = Vec::new();
                let mut a_times = Vec::new();
                let (mut d_cost, mut a_cost, mut d_exp, mut a_exp) = (0.0, 0.0, 0, 0);
                for _ in 0..REPEAT {
                    let mut d = base.clone();
                    d.move_start(path[start]).expect("on the map");
                    let t = Instant::now();
                    d.update_cells(&changed_map, &blocked).expect("same map");
                    let st = d.compute_shortest_path();
                    let p = d.path();
                    d_times.push(t.elapsed().as_secs_f64() * 1e6);
                    std::hint::black_box(&p);
                    (d_cost, d_exp) = (st.cost, st.expansions);

                    let t = Instant::now();
                    let r = astar
                        .search(&changed_map, path[start], s.goal)
                        .expect("on the map");
                    a_times.push(t.elapsed().as_secs_f64() * 1e6);
                    std::hint::black_box(&r.path);
                    (a_cost, a_exp) = (r.stats.cost, r.stats.expansions);
                }
                row.trials += 1;
                if d_cost != a_cost {
                    row.mismatches += 1;
                }
                row.d_exp.push(d_exp as f64);
                row.a_exp.push(a_exp as f64);
                row.d_us.push(median(&mut d_times));
                row.a_us.push(median(&mut a_times));
            }
        }
        let print = |label: &str, r: &mut Row| {
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
            let (de, ae) = (mean(&r.d_exp), mean(&r.a_exp));
            let (dt, at) = (median(&mut r.d_us), median(&mut r.a_us));
            let flag = if r.mismatches > 0 {
                format!(" ({} COST MISMATCHES)", r.mismatches)
            } else {
                String::new()
            };
            println!(
                "| {name} | {label}{flag} | {} | {de:.0} | {ae:.0} | {:.2} | {dt:.1} | {at:.1} | {:.2} |",
                r.trials,
                ae / de.max(1e-9),
                at / dt.max(1e-9)
            );
        };
        print("(first plan, no obstacle)", &mut initial);
        for (place, row) in places.iter().zip(rows.iter_mut()) {
            print(&place.label(), row);
        }
    }
}
