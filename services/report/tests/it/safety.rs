//! The walkers and the protective field in the report, on the synthetic run (see
//! [`crate::synthetic`]) with a walker and SafetyField samples of known figures.
//!
//! The walker (radius 0.2 m) comes down from (4, 0) at 1.2 m/s from simulated time 13 s
//! (t = 3 s after the goal; the synthetic truth's sim_time_s is t + 10 s), stands at
//! (4, -1.2) from t = 4 s to t = 6 s, and goes back. The vehicle drives east along y = -2
//! (its body's north edge at y = -1.7) and passes x = 4 between t = 3.7 s and 5.7 s: the
//! closest approach is 1.7 - 1.2 - 0.2 = 0.3 m, first at t = 4.0 s (the still objects come
//! no closer than 1.0 m).

use std::process::Command;

use agv_ipc_types::*;

use agv_ipc_types::rig::{WalkerState, WalkerTruth};
use agv_report::mcap::{McapOptions, write_recording, write_recording_file};
use agv_report::{Recording, Report, ReportParams};
use agv_sim::geometry::{Circle, Shape, Vec2};
use agv_sim::{Walker, World};
use serde_json::Value;

use crate::python;
use crate::synthetic::{self, Options, at};

fn walker() -> Walker {
    Walker {
        name: Some("person".into()),
        footprint: Shape::Circle(Circle {
            center: Vec2::new(0.0, 0.0),
            radius: 0.2,
        }),
        path: vec![
            Vec2::new(4.0, 0.0),
            Vec2::new(4.0, -1.2),
            Vec2::new(4.0, 0.0),
        ],
        waits: vec![0.0, 2.0, 0.0],
        speed: 1.2,
        start_time: 13.0,
        start_when_within_m: None,
        triggered_at: None,
        looped: false,
        reflectivity: 0.4,
    }
}

fn world() -> World {
    let mut w = synthetic::world();
    w.walkers.push(walker());
    w.validate().expect("a valid world");
    w
}

/// The walker's truth at every ground-truth sample (same stamps, as agv-sim publishes them).
fn push_walker_truth(rec: &mut Recording, world: &World) {
    let stamps: Vec<(u64, f64)> = rec
        .ground_truth()
        .iter()
        .map(|s| (s.sample.header.stamp_ns, s.sample.sim_time_s))
        .collect();
    for (i, (stamp, sim)) in stamps.into_iter().enumerate() {
        let w = &world.walkers[0];
        let p = w.position(sim);
        let mut s = WalkerTruth {
            header: Header {
                seq: i as u64,
                stamp_ns: stamp,
                origin_ns: stamp,
            },
            sim_time_s: sim,
            count: 1,
            ..WalkerTruth::default()
        };
        s.walkers[0] = WalkerState {
            x: p.x,
            y: p.y,
            radius_m: 0.2,
            walking: u8::from(w.walking(sim)),
            ..WalkerState::default()
        };
        rec.push_walker_truth(stamp + 35_000, &s);
    }
}

/// (t ms, state, reason, closest beam) of the protective field.
const FIELD: &[(i64, FieldState, FieldReason, u32)] = &[
    (-100, FieldState::Clear, FieldReason::Clear, 270),
    (
        2000,
        FieldState::Warning,
        FieldReason::BeamInWarningField,
        300,
    ),
    (
        3500,
        FieldState::ProtectiveStop,
        FieldReason::BeamInProtectiveField,
        310,
    ),
    (
        3600,
        FieldState::ProtectiveStop,
        FieldReason::BeamInProtectiveField,
        311,
    ),
    (
        4700,
        FieldState::ProtectiveStop,
        FieldReason::Releasing,
        320,
    ),
    (5000, FieldState::Clear, FieldReason::Clear, 270),
    (
        9000,
        FieldState::ProtectiveStop,
        FieldReason::ScanStale,
        u32::MAX,
    ),
    (
        9500,
        FieldState::Warning,
        FieldReason::BeamInWarningField,
        200,
    ),
    (9800, FieldState::Clear, FieldReason::Clear, 270),
];

fn push_fields(rec: &mut Recording) {
    let (mut stops, mut warnings, mut held) = (0u32, 0u32, 0.0);
    let mut prev = FieldState::Clear;
    for (k, &(t, state, reason, beam)) in FIELD.iter().enumerate() {
        if state != prev {
            match state {
                FieldState::ProtectiveStop => stops += 1,
                FieldState::Warning => warnings += 1,
                FieldState::Clear => {}
            }
        }
        if prev == FieldState::ProtectiveStop && k > 0 {
            held += (t - FIELD[k - 1].0) as f64 / 1e3;
        }
        prev = state;
        let stamp = at(t, 0);
        let f = SafetyField {
            header: Header {
                seq: k as u64,
                stamp_ns: stamp,
                origin_ns: stamp - 20_000_000,
            },
            closest_range_m: if beam == u32::MAX { 0.0 } else { 0.4 },
            closest_x_m: 0.75,
            closest_y_m: 0.05,
            speed_limit_m_s: match state {
                FieldState::Clear => -1.0,
                FieldState::Warning => 0.15,
                FieldState::ProtectiveStop => 0.0,
            },
            protective_length_m: 0.25,
            warning_length_m: 0.75,
            sized_speed_m_s: 0.5,
            held_s: held,
            protective_stops: stops,
            warning_slowdowns: warnings,
            closest_beam: beam,
            state: state.code(),
            reason: reason.code(),
            shape: FieldShape::Travel.code(),
            ..SafetyField::default()
        };
        rec.push_safety_field(stamp + 25_000, &f);
    }
}

fn run() -> (Recording, World, Report) {
    let world = world();
    let mut rec = synthetic::recording(Options::default());
    push_walker_truth(&mut rec, &world);
    push_fields(&mut rec);
    let report = Report::compute(&rec, &world, &ReportParams::default());
    (rec, world, report)
}

#[test]
fn the_clearance_includes_the_walker_at_the_same_time() {
    let (_, _, report) = run();
    let w = &report.safety.walkers[0];
    assert_eq!(w.name.as_deref(), Some("person"));
    assert_eq!(w.source, "walker_truth");
    let d = w.closest_approach_m.expect("a closest approach");
    assert!((d - 0.3).abs() < 1e-9, "{d}");
    let t = w.t_s.unwrap();
    assert!((t - 4.0).abs() < 1e-6, "{t}");
    let v = w.vehicle.unwrap();
    assert!(
        (v.x_m - 3.65).abs() < 1e-9 && (v.y_m + 2.0).abs() < 1e-12,
        "{v:?}"
    );
    let xy = w.walker_xy_m.unwrap();
    assert!(
        (xy[0] - 4.0).abs() < 1e-12 && (xy[1] + 1.2).abs() < 1e-9,
        "{xy:?}"
    );
    // The walker is the closest thing of the run: the still objects stay 1.0 m away.
    assert!((report.min_clearance_m.unwrap() - 0.3).abs() < 1e-9);
    let c = report.min_clearance.as_ref().unwrap();
    assert_eq!(c.walker, Some(0));
    assert!(!report.collision);
}

#[test]
fn without_walker_truth_the_world_file_places_the_walker() {
    let world = world();
    let rec = synthetic::recording(Options::default());
    let report = Report::compute(&rec, &world, &ReportParams::default());
    let w = &report.safety.walkers[0];
    assert_eq!(w.source, "world");
    assert!((w.closest_approach_m.unwrap() - 0.3).abs() < 1e-9);
    assert!(report.notes.iter().any(|n| n.contains("no WalkerTruth")));
    // Nor any SafetyField: the counts are 0 and a note says why.
    assert_eq!(report.safety.samples, 0);
    assert_eq!(report.safety.protective_stops, 0);
    assert!(report.notes.iter().any(|n| n.contains("no SafetyField")));
    // The paper's synthetic run without the walker keeps its clearance to the still objects.
    let report = Report::compute(&rec, &synthetic::world(), &ReportParams::default());
    assert!(report.safety.walkers.is_empty());
    assert!((report.min_clearance_m.unwrap() - 1.0).abs() < 1e-9);
    assert_eq!(report.min_clearance.unwrap().walker, None);
}

#[test]
fn stops_slowdowns_and_time_held_from_the_safety_field() {
    let (_, _, report) = run();
    let s = &report.safety;
    assert_eq!(s.samples, FIELD.len());
    assert_eq!(s.protective_stops, 2);
    assert_eq!(s.warning_slowdowns, 2);
    // 3.5 s to 5.0 s and 9.0 s to 9.5 s.
    assert!((s.time_held_s - 2.0).abs() < 1e-9, "{}", s.time_held_s);
    assert_eq!(s.stops.len(), 2);
    assert!((s.stops[0].t_s - 3.5).abs() < 1e-9);
    assert!((s.stops[0].held_s - 1.5).abs() < 1e-9);
    assert_eq!(s.stops[0].reason, "BeamInProtectiveField");
    assert_eq!(s.stops[0].closest_range_m, Some(0.4));
    let pose = s.stops[0].pose.unwrap();
    assert!((pose.x_m - (1.65 + 0.5 * 3.5)).abs() < 1e-9, "{pose:?}");
    assert_eq!(s.stops[1].reason, "ScanStale");
    assert_eq!(s.stops[1].closest_range_m, None);
    assert!((s.stops[1].held_s - 0.5).abs() < 1e-9);
    let c = s.can_driver_counters.as_ref().unwrap();
    assert_eq!((c.protective_stops, c.warning_slowdowns), (2, 2));
    assert!((c.held_s - 2.0).abs() < 1e-9);
    // In report.json and the summary.
    let v: Value = serde_json::from_str(&report.to_json_pretty()).unwrap();
    assert_eq!(v["safety"]["protective_stops"], 2);
    assert_eq!(v["safety"]["warning_slowdowns"], 2);
    assert_eq!(v["safety"]["time_held_s"].as_f64(), Some(s.time_held_s));
    assert_eq!(
        v["safety"]["walkers"][0]["closest_approach_m"].as_f64(),
        Some(s.walkers[0].closest_approach_m.unwrap())
    );
    let text = report.summary_text();
    assert!(
        text.contains("Safety    2 protective stops (held 2.0 s), 2 warning slowdowns; closest approach: walker 0 \"person\" 0.300 m at 4.0 s"),
        "{text}"
    );
}

#[test]
fn the_recording_carries_the_field_and_the_walkers() {
    let (rec, world, report) = run();
    let (bytes, _) = write_recording(Vec::new(), &rec, &McapOptions::default()).expect("write");
    let text = String::from_utf8_lossy(&bytes);
    for needle in [
        "agv/v1/safety_field",
        "agv/v1/walker_truth",
        "/safety/field",
        "/walkers",
        "foxglove.SceneUpdate",
    ] {
        assert!(text.contains(needle), "{needle}");
    }
    // The official reader reads every message and each one is JSON.
    let python = python::python3(&["mcap"]);
    let dir = std::env::temp_dir().join(format!("agv-report-safety-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let path = dir.join("run.mcap");
    let stats = write_recording_file(&path, &rec, &McapOptions::default()).expect("write");
    let out = Command::new(&python)
        .arg("-c")
        .arg(PY_COUNT)
        .arg(&path)
        .output()
        .expect("run the tests' Python");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("reader output");
    assert_eq!(v["total"].as_u64(), Some(stats.messages));
    assert_eq!(v["/safety/field"].as_u64(), Some(FIELD.len() as u64));
    assert_eq!(
        v["/walkers"].as_u64(),
        Some(rec.walker_truth().len() as u64)
    );
    assert_eq!(
        v["agv/v1/walker_truth"].as_u64(),
        Some(rec.walker_truth().len() as u64)
    );
    // The stop's outline: base_link, from the rear (-0.5) to 0.25 m past the front (0.75).
    assert_eq!(v["field_frame"], "base_link");
    assert_eq!(v["field_max_x"].as_f64(), Some(0.75));
    assert_eq!(v["walker_frame"], "map");

    // The map plot draws the walker's track and the fields.
    let svg = agv_report::plots::map_svg(&rec, &world, &report);
    assert!(svg.contains("walker: true track"), "legend");
    assert!(svg.contains("protective / warning field"), "legend");
    assert!(svg.contains("0.30 m at 4.0 s"), "closest approach label");
}

const PY_COUNT: &str = r#"
import json, sys
from mcap.reader import make_reader
counts = {"total": 0}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
        m = json.loads(message.data)
        counts["total"] += 1
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/safety/field" and "field_frame" not in counts:
            e = m["entities"][0]
            counts["field_frame"] = e["frame_id"]
            # The protective outline is the second line (after the warning's).
            counts["field_max_x"] = max(p["x"] for p in e["lines"][1]["points"])
        if channel.topic == "/walkers":
            counts["walker_frame"] = m["entities"][0]["frame_id"]
print(json.dumps(counts))
"#;
