//! Every scenario of the four MovingAI benchmark files, with D* Lite and with A*: each must be
//! solved with exactly the file's optimal length (within 1e-4).
//!
//! The files are in `tests/data/movingai/` (or the folder named by `AGV_MOVINGAI_DIR`).
//! All 2 083 scenarios run in a debug build (a few seconds); no subset is needed.

use std::path::PathBuf;

use agv_planner::movingai::{
    Algorithm, LoadMovingAiError, MovingAiMap, Scenario, load_movingai, run_movingai,
    run_movingai_with,
};

const MAPS: [(&str, usize); 4] = [
    ("maze-32-32-2", 333),
    ("random-32-32-20", 409),
    ("room-32-32-4", 341),
    ("warehouse-10-20-10-2-1", 1000),
];

fn dir() -> PathBuf {
    match std::env::var_os("AGV_MOVINGAI_DIR") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/movingai"),
    }
}

fn load(name: &str) -> (MovingAiMap, Vec<Scenario>) {
    let d = dir();
    let map = d.join(format!("{name}.map"));
    let scen = d.join(format!("{name}-random-1.scen"));
    load_movingai(&map, &scen).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_scenario_is_solved_optimally_by_dstar_lite() {
    for (name, count) in MAPS {
        let (map, scen) = load(name);
        assert_eq!(scen.len(), count, "{name}");
        assert!(scen.iter().all(|s| s.map == format!("{name}.map")));
        let sum = run_movingai(&map, &scen, None);
        eprintln!(
            "{name}: D* Lite {} scenarios, {} solved, {} optimal, max error {:.2e}, median {:.0} us, {} expansions",
            sum.scenarios,
            sum.solved,
            sum.optimal,
            sum.max_abs_error,
            sum.median_time_us,
            sum.median_expansions
        );
        assert_eq!(sum.scenarios, count, "{name}");
        assert!(sum.failures.is_empty(), "{name}: {:#?}", sum.failures);
        assert_eq!(sum.solved, count, "{name}");
        assert_eq!(sum.optimal, count, "{name}");
        assert!(sum.max_abs_error <= 1e-4, "{name}");
    }
}

#[test]
fn every_scenario_is_solved_optimally_by_astar() {
    for (name, count) in MAPS {
        let (map, scen) = load(name);
        let t0 = std::time::Instant::now();
        let sum = run_movingai_with(&map, &scen, None, Algorithm::AStar, || t0.elapsed());
        eprintln!(
            "{name}: A* {} scenarios, {} solved, {} optimal, max error {:.2e}, median {:.0} us, {} expansions",
            sum.scenarios,
            sum.solved,
            sum.optimal,
            sum.max_abs_error,
            sum.median_time_us,
            sum.median_expansions
        );
        assert!(sum.failures.is_empty(), "{name}: {:#?}", sum.failures);
        assert_eq!((sum.solved, sum.optimal), (count, count), "{name}");
    }
}

#[test]
fn the_limit_takes_the_first_scenarios_and_the_summary_serialises() {
    let (map, scen) = load("room-32-32-4");
    let sum = run_movingai(&map, &scen, Some(10));
    assert_eq!((sum.scenarios, sum.solved, sum.optimal), (10, 10, 10));
    let json = serde_json::to_value(&sum).unwrap();
    for key in [
        "scenarios",
        "solved",
        "optimal",
        "max_abs_error",
        "median_time_us",
        "median_expansions",
    ] {
        assert!(json.get(key).is_some(), "{key} missing from {json}");
    }
    // A scenario file for another map: every scenario is a failure, none is a panic.
    let (maze, _) = load("maze-32-32-2");
    let (_, warehouse) = load("warehouse-10-20-10-2-1");
    let sum = run_movingai(&maze, &warehouse, Some(5));
    assert_eq!((sum.scenarios, sum.solved), (5, 0));
    assert_eq!(sum.failures.len(), 5);
    // Missing and malformed files name themselves.
    let d = dir();
    let e = load_movingai(&d.join("nope.map"), &d.join("room-32-32-4-random-1.scen")).unwrap_err();
    assert!(matches!(e, LoadMovingAiError::Read { .. }) && e.to_string().contains("nope.map"));
    let e = load_movingai(
        &d.join("room-32-32-4-random-1.scen"),
        &d.join("room-32-32-4.map"),
    )
    .unwrap_err();
    assert!(matches!(e, LoadMovingAiError::Map { .. }), "{e}");
    assert!(e.to_string().contains("line 1"), "{e}");
}
