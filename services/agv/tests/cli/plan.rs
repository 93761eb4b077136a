//! `agv plan movingai` on the four MovingAI benchmarks copied into the planner's tests.

use std::path::{Path, PathBuf};

use super::{agv, assert_one_line_error, stderr, write_tmp};

const MAPS: [(&str, u64); 4] = [
    ("maze-32-32-2", 333),
    ("random-32-32-20", 409),
    ("room-32-32-4", 341),
    ("warehouse-10-20-10-2-1", 1000),
];

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../planner/tests/data/movingai")
}

fn files(name: &str) -> (String, String) {
    let d = data();
    (
        d.join(format!("{name}.map")).display().to_string(),
        d.join(format!("{name}-random-1.scen"))
            .display()
            .to_string(),
    )
}

#[test]
fn every_scenario_of_the_four_maps_is_solved_optimally() {
    for (name, count) in MAPS {
        let (map, scen) = files(name);
        let out = agv(&["plan", "movingai", "--map", &map, "--scen", &scen]);
        assert!(out.status.success(), "{name}: {out:?}");
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON summary");
        println!("{name}: {s}");
        assert_eq!(s["scenarios"], count, "{name}");
        assert_eq!(s["solved"], count, "{name}");
        assert_eq!(s["optimal"], count, "{name}");
        assert!(s["max_abs_error"].as_f64().unwrap() <= 1e-4, "{name}");
        assert!(s["median_time_us"].as_f64().unwrap() > 0.0, "{name}");
        assert!(s["median_expansions"].as_f64().unwrap() > 0.0, "{name}");
        assert_eq!(s["failures"], serde_json::json!([]), "{name}");
        assert_eq!(s["map"], map.as_str());
    }
}

#[test]
fn limit_runs_the_first_n() {
    let (map, scen) = files("room-32-32-4");
    let out = agv(&[
        "plan", "movingai", "--map", &map, "--scen", &scen, "--limit", "7",
    ]);
    assert!(out.status.success(), "{out:?}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["scenarios"], 7);
    assert_eq!(s["optimal"], 7);
}

/// Scenarios of another map: the summary says which failed and why, the exit code is 1.
#[test]
fn scenarios_not_solved_optimally_exit_1_with_the_summary() {
    let (map, _) = files("maze-32-32-2");
    let (_, scen) = files("room-32-32-4");
    let out = agv(&[
        "plan", "movingai", "--map", &map, "--scen", &scen, "--limit", "20",
    ]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let failures = s["failures"].as_array().unwrap();
    assert!(!failures.is_empty());
    assert!(
        failures
            .iter()
            .all(|f| f["line"].is_u64() && f["reason"].is_string())
    );
    let err = stderr(&out);
    assert_eq!(err.lines().count(), 2, "{err}");
    assert!(err.contains("name another map"), "{err}");
    assert!(err.contains("not solved optimally"), "{err}");
}

#[test]
fn bad_files_are_one_line_naming_the_file_and_exit_2() {
    let (map, scen) = files("maze-32-32-2");
    let bad_map = write_tmp("bad.map", "type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n");
    let out = agv(&[
        "plan",
        "movingai",
        "--map",
        bad_map.to_str().unwrap(),
        "--scen",
        &scen,
    ]);
    assert_one_line_error(&out, &format!("{}: ", bad_map.display()));
    assert!(stderr(&out).contains("line 6"), "{}", stderr(&out));
    let bad_scen = write_tmp(
        "bad.scen",
        "version 1\n0\tmaze-32-32-2.map\t32\t32\t1\t1\t2\n",
    );
    let out = agv(&[
        "plan",
        "movingai",
        "--map",
        &map,
        "--scen",
        bad_scen.to_str().unwrap(),
    ]);
    assert_one_line_error(&out, &format!("{}: ", bad_scen.display()));
    assert!(stderr(&out).contains("line 2"), "{}", stderr(&out));
    let out = agv(&[
        "plan",
        "movingai",
        "--map",
        "/nonexistent.map",
        "--scen",
        &scen,
    ]);
    assert_one_line_error(&out, "/nonexistent.map: cannot read");
}
