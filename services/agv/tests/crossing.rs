//! `agv demo --world services/world/worlds/crossing.toml` headless: a person steps into the
//! path of the moving vehicle when it comes within 1.72 m (issue 15, the walker's
//! `start_when_within_m`). Judged from the run's `report.json` and `processes.log`: at least
//! one protective stop (the field, not the planner, stops the vehicle for the person), the
//! goal reached within 5 cm, no collision, the closest approach to the person at least
//! [`MIN_APPROACH_M`], and the person started by its distance trigger (ARCHITECTURE.md,
//! "Protective field (can-driver)", the crossing world). A functional test: nothing about
//! time is asserted; nextest's watchdog (and the demo's own `--timeout`) bound a hang.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use agv_testkit::Proc;
use serde_json::Value;

/// The closest the vehicle's footprint may come to the person, m (issue 15).
const MIN_APPROACH_M: f64 = 0.15;

/// What agv-sim logs when a walker's distance trigger fires.
const TRIGGER_FIRED: &str = "walker started: the vehicle came within its start_when_within_m";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_demo_reaches_the_goal_in_the_crossing_world_keeping_clear_of_the_person() {
    let agv = Path::new(env!("CARGO_BIN_EXE_agv"));
    let out = agv_testkit::temp_dir("crossing-demo");
    let mut cmd = Command::new(agv);
    cmd.args([
        "demo",
        "--quiet",
        "--timeout",
        "240",
        "--world",
        "services/world/worlds/crossing.toml",
        "--out",
    ])
    .arg(&out)
    .current_dir(repo())
    .stdin(Stdio::null())
    .stdout(std::fs::File::create(out.with_extension("stdout")).expect("stdout file"))
    .stderr(std::fs::File::create(out.with_extension("stderr")).expect("stderr file"));
    let mut child = Proc::spawn("agv demo (crossing)", &mut cmd);
    // The demo gives up by itself after its timeout; this bounds a demo that does not.
    let status = child.wait(Duration::from_secs(300));
    let stdout = std::fs::read_to_string(out.with_extension("stdout")).unwrap_or_default();
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    println!("{stdout}");
    let report: Value = match std::fs::read(out.join("report.json")) {
        Ok(bytes) => serde_json::from_slice(&bytes).expect("report.json is JSON"),
        Err(e) => panic!("agv demo: {status}, no report ({e}); stderr: {stderr}"),
    };
    let log = std::fs::read_to_string(out.join("processes.log")).unwrap_or_default();
    println!(
        "safety: protective_stops {}, warning_slowdowns {}, time_held_s {}, walkers {}",
        report["safety"]["protective_stops"],
        report["safety"]["warning_slowdowns"],
        report["safety"]["time_held_s"],
        report["safety"]["walkers"]
    );
    let mut failures = judge(&report);
    if !log.contains(TRIGGER_FIRED) {
        failures.push(format!(
            "processes.log: no '{TRIGGER_FIRED}': the person never started"
        ));
    }
    assert!(
        failures.is_empty(),
        "the crossing demo fails its bounds:\n  {}\nsafety: {}\nstderr: {stderr}",
        failures.join("\n  "),
        report["safety"]
    );
    assert!(status.success(), "agv demo: {status}; stderr: {stderr}");
    let _ = std::fs::remove_file(out.with_extension("stdout"));
    let _ = std::fs::remove_file(out.with_extension("stderr"));
    let _ = std::fs::remove_dir_all(&out);
}

/// Every bound the crossing run breaks (empty: it passes).
fn judge(report: &Value) -> Vec<String> {
    let mut failures = Vec::new();
    if report["goal_reached"] != true {
        failures.push(format!(
            "goal_reached: {}, want true",
            report["goal_reached"]
        ));
    }
    match report["goal_error_m"].as_f64() {
        Some(e) if e <= 0.05 => {}
        other => failures.push(format!("goal_error_m: {other:?}, want <= 0.05 m")),
    }
    if report["collision"] != false {
        failures.push(format!("collision: {}, want false", report["collision"]));
    }
    let safety = &report["safety"];
    match safety["protective_stops"].as_u64() {
        Some(n) if n >= 1 => {}
        other => failures.push(format!(
            "safety.protective_stops: {other:?}, want >= 1 (the field stops for the person)"
        )),
    }
    let walkers = safety["walkers"].as_array().map_or(&[][..], Vec::as_slice);
    if walkers.is_empty() {
        failures.push("safety.walkers: none, want the person".to_string());
    }
    for (i, w) in walkers.iter().enumerate() {
        match w["closest_approach_m"].as_f64() {
            Some(d) if d >= MIN_APPROACH_M => {}
            other => failures.push(format!(
                "safety.walkers[{i}].closest_approach_m: {other:?}, want >= {MIN_APPROACH_M} m"
            )),
        }
    }
    failures
}

#[test]
fn judge_fails_a_run_too_close_to_the_person_or_off_the_goal() {
    let good = serde_json::json!({
        "goal_reached": true,
        "goal_error_m": 0.012,
        "collision": false,
        "safety": {"protective_stops": 1, "walkers": [{"closest_approach_m": 0.2}]}
    });
    assert!(judge(&good).is_empty(), "{:?}", judge(&good));
    let mut hit = good.clone();
    hit["collision"] = true.into();
    assert!(judge(&hit)[0].contains("collision"));
    let mut close = good.clone();
    close["safety"]["walkers"][0]["closest_approach_m"] = 0.12.into();
    assert!(judge(&close)[0].contains("closest_approach_m"));
    let mut no_walker = good.clone();
    no_walker["safety"]["walkers"] = serde_json::json!([]);
    assert!(judge(&no_walker)[0].contains("walkers"));
    let mut unstopped = good.clone();
    unstopped["safety"]["protective_stops"] = 0.into();
    assert!(judge(&unstopped)[0].contains("protective_stops"));
    let mut missed = good;
    missed["goal_error_m"] = 0.08.into();
    assert!(judge(&missed)[0].contains("goal_error_m"));
}
