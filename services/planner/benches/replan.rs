//! Replanning benchmark on criterion: obstacles appear on the current path; D* Lite repairs
//! its search incrementally, A* searches again from scratch. Expansions and time, side by
//! side, on the MovingAI maps of `tests/data/movingai/` (or `AGV_MOVINGAI_DIR`).
//!
//! For each map, the 40 scenarios with the longest optimal paths are planned with D* Lite.
//! Then, separately for each distance class, three consecutive cells of the path are blocked
//! at that distance from the start, and both planners find the new shortest path (costs are
//! checked to be equal). "moved" rows: the vehicle has first driven a quarter of the path
//! (D* Lite `move_start`, km), then the cells 3 ahead of it are blocked.
//!
//! The expansions (mean per replan, deterministic) are printed as a table first. The times
//! are criterion's, `replan/MAP/PLANNER/PLACE`: one iteration replans the next trial of that
//! map and place in turn, so a figure is the mean time per replan over the trials. D* Lite's
//! time covers `update_cells` + `compute_shortest_path` + `path` (the copy of the planned
//! search and its `move_start` are not timed), A*'s the search with path (buffers reused);
//! the first plan covers `DStarLite::new` + `compute_shortest_path`, and A*'s search.
//!
//! Run: `cargo bench -p agv-planner --bench replan` (add `-- --warm-up-time 1
//! --measurement-time 3` for a shorter run, or a name to filter, e.g. `-- maze`).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use agv_planner::movingai::{MovingAiMap, Scenario, parse_map, parse_scen};
use agv_planner::{AStar, Cell, DStarLite};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

const MAPS: [&str; 4] = [
    "maze-32-32-2",
    "random-32-32-20",
    "room-32-32-4",
    "warehouse-10-20-10-2-1",
];
const SCENARIOS_PER_MAP: usize = 40;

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

/// One replan: the planned search, where the vehicle is, and the map with the blocked cells.
struct Trial {
    base: DStarLite,
    start: Cell,
    goal: Cell,
    blocked: Vec<Cell>,
    changed_map: MovingAiMap,
}

/// D* Lite's replan of `t`; the copy and `move_start` are not timed.
fn dstar_replan(t: &Trial) -> (Duration, f64, usize) {
    let mut d = t.base.clone();
    d.move_start(t.start).expect("on the map");
    let start = Instant::now();
    d.update_cells(&t.changed_map, &t.blocked)
        .expect("same map");
    let st = d.compute_shortest_path();
    let p = d.path();
    let took = start.elapsed();
    std::hint::black_box(&p);
    (took, st.cost, st.expansions)
}

/// A*'s search of `t` from scratch.
fn astar_replan(astar: &mut AStar, t: &Trial) -> (Duration, f64, usize) {
    let start = Instant::now();
    let r = astar
        .search(&t.changed_map, t.start, t.goal)
        .expect("on the map");
    let took = start.elapsed();
    std::hint::black_box(&r.path);
    (took, r.stats.cost, r.stats.expansions)
}

/// The planned searches of `scen`, and the trials of each place.
fn trials(map: &MovingAiMap, scen: &[Scenario], places: &[Place]) -> Vec<Vec<Trial>> {
    let mut out: Vec<Vec<Trial>> = places.iter().map(|_| Vec::new()).collect();
    for s in scen {
        let mut base = DStarLite::new(map, s.start, s.goal).expect("scenario in the map");
        base.compute_shortest_path();
        let Ok(path) = base.path() else { continue };
        if path.len() < 10 {
            continue;
        }
        for (place, trials) in places.iter().zip(out.iter_mut()) {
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
            trials.push(Trial {
                base: base.clone(),
                start: path[start],
                goal: s.goal,
                blocked,
                changed_map,
            });
        }
    }
    out
}

fn row(name: &str, label: &str, trials: usize, mismatches: usize, de: f64, ae: f64) {
    let flag = if mismatches > 0 {
        format!(" ({mismatches} COST MISMATCHES)")
    } else {
        String::new()
    };
    println!(
        "| {name} | {label}{flag} | {trials} | {de:.0} | {ae:.0} | {:.2} |",
        ae / de.max(1e-9)
    );
}

fn replan(c: &mut Criterion) {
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
        "{SCENARIOS_PER_MAP} longest scenarios per map; expansions = mean per replan; times: criterion's replan/MAP/PLANNER/PLACE below.\n"
    );
    println!("| map | obstacle at | trials | D* Lite exp. | A* exp. | exp. ratio A*/D* |");
    println!("|---|---|---:|---:|---:|---:|");
    let mut astar = AStar::new();
    let mut loaded = Vec::new();
    for name in MAPS {
        let (map, mut scen) = load(name);
        scen.sort_by(|a, b| b.optimal.total_cmp(&a.optimal));
        scen.truncate(SCENARIOS_PER_MAP);
        let mean = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len().max(1) as f64;
        let (mut de, mut ae) = (Vec::new(), Vec::new());
        for s in &scen {
            let mut d = DStarLite::new(&map, s.start, s.goal).expect("scenario in the map");
            de.push(d.compute_shortest_path().expansions);
            let a = astar
                .search(&map, s.start, s.goal)
                .expect("scenario in the map");
            ae.push(a.stats.expansions);
        }
        row(
            name,
            "(first plan, no obstacle)",
            scen.len(),
            0,
            mean(&de),
            mean(&ae),
        );
        let by_place = trials(&map, &scen, &places);
        for (place, ts) in places.iter().zip(&by_place) {
            let (mut de, mut ae, mut mismatches) = (Vec::new(), Vec::new(), 0);
            for t in ts {
                let (_, d_cost, d_exp) = dstar_replan(t);
                let (_, a_cost, a_exp) = astar_replan(&mut astar, t);
                mismatches += usize::from(d_cost != a_cost);
                de.push(d_exp);
                ae.push(a_exp);
            }
            row(
                name,
                &place.label(),
                ts.len(),
                mismatches,
                mean(&de),
                mean(&ae),
            );
        }
        loaded.push((name, map, scen, by_place));
    }
    println!();
    for (name, map, scen, by_place) in &loaded {
        let mut g = c.benchmark_group(format!("replan/{name}"));
        let first = "first plan";
        // The trials in turn, across criterion's samples.
        let mut k = 0usize;
        g.bench_function(BenchmarkId::new("D* Lite", first), |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    let s = &scen[k % scen.len()];
                    k += 1;
                    let mut d = DStarLite::new(map, s.start, s.goal).expect("scenario in the map");
                    std::hint::black_box(d.compute_shortest_path());
                }
                start.elapsed()
            });
        });
        g.bench_function(BenchmarkId::new("A*", first), |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    let s = &scen[k % scen.len()];
                    k += 1;
                    let r = astar
                        .search(map, s.start, s.goal)
                        .expect("scenario in the map");
                    std::hint::black_box(&r.path);
                }
                start.elapsed()
            });
        });
        for (place, ts) in places.iter().zip(by_place) {
            if ts.is_empty() {
                continue;
            }
            let label = place.label();
            g.bench_function(BenchmarkId::new("D* Lite", &label), |b| {
                b.iter_custom(|iters| {
                    (0..iters)
                        .map(|_| {
                            k += 1;
                            dstar_replan(&ts[k % ts.len()]).0
                        })
                        .sum()
                });
            });
            g.bench_function(BenchmarkId::new("A*", &label), |b| {
                b.iter_custom(|iters| {
                    (0..iters)
                        .map(|_| {
                            k += 1;
                            astar_replan(&mut astar, &ts[k % ts.len()]).0
                        })
                        .sum()
                });
            });
        }
        g.finish();
    }
}

criterion_group!(benches, replan);
criterion_main!(benches);
