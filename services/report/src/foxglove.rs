//! Foxglove's message types as JSON, from the vehicle's samples: one home for the conversions
//! that the recording ([`crate::mcap`]) and the live view (`agv-live-view`, a Foxglove
//! WebSocket server) both make, so that both show the same channels with the same schemas.
//!
//! | topic | schema | from | frame |
//! |---|---|---|---|
//! | `/tf` | `foxglove.FrameTransform` | map -> base_link from each PoseEstimate ([`frame_transform`]); base_link -> laser with each scan | |
//! | `/scan` | `foxglove.LaserScan` | each LaserScan ([`laser_scan`]) | `laser` |
//! | `/pose/truth`, `/pose/slam`, `/pose/nav200` | `foxglove.PoseInFrame` | ground truth, PoseEstimate, valid NavPose ([`pose_in_frame`]) | `map` |
//! | `/path` | `foxglove.PosesInFrame` | each Path ([`path_poses`]) | `map` |
//! | `/grid` | `foxglove.Grid` | an OccupancyGrid ([`grid`]) | `map` |
//! | `/safety/field` | `foxglove.SceneUpdate` | each SafetyField ([`field_update`]) | `base_link` |
//! | `/walkers` | `foxglove.SceneUpdate` | each WalkerTruth ([`walkers_update`]) | `map` |
//!
//! The plain channels ([`PLAIN`]) carry each sample's own JSON ([`crate::json::ToJson`])
//! with a `jsonschema` derived from it ([`plain_schema`]).
//!
//! Every function here is pure and total: no input makes it panic.
//!
//! ```
//! use agv_report::foxglove;
//! let m = foxglove::pose_in_frame(1_500_000_000, "map", 1.0, 2.0, 0.0);
//! assert_eq!(m["timestamp"]["sec"], 1);
//! assert_eq!(m["pose"]["position"]["y"], 2.0);
//! ```

use agv_ipc_types::service::*;
use agv_ipc_types::{
    DriveStatus, FieldState, Goal, LandmarkMap, LaserScan, NavPose, OccupancyGrid, Path, PathPoint,
    PoseEstimate, SafetyField, WheelCommand, WheelOdometry, rig::GroundTruth, rig::WalkerTruth,
};
use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use serde_json::{Value, json};

use crate::json::{ToJson, f32_value, f64_value, schema_of};

/// The Foxglove channels: (topic, schema name), as the recording and the live view name them.
pub const CHANNELS: [(&str, &str); 9] = [
    ("/tf", "foxglove.FrameTransform"),
    ("/scan", "foxglove.LaserScan"),
    ("/pose/truth", "foxglove.PoseInFrame"),
    ("/pose/slam", "foxglove.PoseInFrame"),
    ("/pose/nav200", "foxglove.PoseInFrame"),
    ("/path", "foxglove.PosesInFrame"),
    ("/grid", "foxglove.Grid"),
    ("/safety/field", "foxglove.SceneUpdate"),
    ("/walkers", "foxglove.SceneUpdate"),
];

/// The Foxglove schemas used, each once, in the recording's order.
pub const SCHEMAS: [&str; 6] = [
    "foxglove.FrameTransform",
    "foxglove.LaserScan",
    "foxglove.PoseInFrame",
    "foxglove.PosesInFrame",
    "foxglove.Grid",
    "foxglove.SceneUpdate",
];

/// Foxglove `PoseInFrame` of a planar pose in `frame` at `ns`.
pub fn pose_in_frame(ns: u64, frame: &str, x: f64, y: f64, theta: f64) -> Value {
    json!({ "timestamp": time(ns), "frame_id": frame, "pose": pose(x, y, theta) })
}

/// Foxglove `LaserScan` in frame `laser` at `ns`: beam `i` at `start_angle_rad + i *
/// angle_step_rad`, its range (m, a no-echo beam stays 0 m) and intensity.
pub fn laser_scan(
    ns: u64,
    start_angle_rad: f64,
    angle_step_rad: f64,
    ranges: &[f32],
    intensities: &[u16],
) -> Value {
    let n = ranges.len();
    let end = start_angle_rad + n.saturating_sub(1) as f64 * angle_step_rad;
    json!({
        "timestamp": time(ns), "frame_id": "laser",
        "pose": pose(0.0, 0.0, 0.0),
        "start_angle": f64_value(start_angle_rad), "end_angle": f64_value(end),
        "ranges": Value::Array(ranges.iter().map(|&r| f32_value(r)).collect()),
        "intensities": Value::Array(intensities.iter().map(|&i| i.into()).collect()),
    })
}

/// Foxglove `PosesInFrame` of a path in `map` at `ns`: each point heading to the next, the
/// last one at `goal_theta`.
pub fn path_poses(ns: u64, pts: &[PathPoint], goal_theta: f64) -> Value {
    let poses: Vec<Value> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let theta = match pts.get(i + 1) {
                Some(n) => (n.y - p.y).atan2(n.x - p.x),
                None => goal_theta,
            };
            pose(p.x, p.y, theta)
        })
        .collect();
    json!({ "timestamp": time(ns), "frame_id": "map", "poses": poses })
}

/// Foxglove `Grid` in `map` at `ns`: `cells` row-major, `width` per row, one `uint8` field
/// `occupancy` (0 free, 100 occupied, 255 unknown), `data` base64 as JSON carries bytes.
pub fn grid(
    ns: u64,
    origin_x: f64,
    origin_y: f64,
    resolution_m: f64,
    width: u32,
    cells: &[u8],
) -> Value {
    json!({
        "timestamp": time(ns), "frame_id": "map",
        "pose": pose(origin_x, origin_y, 0.0),
        "column_count": width,
        "cell_size": { "x": f64_value(resolution_m), "y": f64_value(resolution_m) },
        "row_stride": width, "cell_stride": 1,
        "fields": [{ "name": "occupancy", "offset": 0, "type": 1 }],
        "data": BASE64.encode(cells),
    })
}

/// The `jsonschema` of plain channel `i` of [`PLAIN`] (derived from [`plain_examples`]);
/// `None` past the end.
pub fn plain_schema(i: usize) -> Option<Value> {
    let (_, name) = PLAIN.get(i)?;
    let examples = plain_examples();
    Some(schema_of(name, &examples[i]))
}

/// Foxglove `time` from ns.
pub fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// Foxglove `Pose` of a planar pose.
pub fn pose(x: f64, y: f64, theta: f64) -> Value {
    let (s, c) = (theta / 2.0).sin_cos();
    json!({
        "position": { "x": f64_value(x), "y": f64_value(y), "z": 0.0 },
        "orientation": { "x": 0.0, "y": 0.0, "z": f64_value(s), "w": f64_value(c) },
    })
}

/// Foxglove `FrameTransform` `parent` -> `child` at `ns` of a planar pose of `child` in `parent`.
pub fn frame_transform(ns: u64, parent: &str, child: &str, x: f64, y: f64, theta: f64) -> Value {
    let (s, c) = (theta / 2.0).sin_cos();
    json!({
        "timestamp": time(ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": { "x": f64_value(x), "y": f64_value(y), "z": 0.0 },
        "rotation": { "x": 0.0, "y": 0.0, "z": f64_value(s), "w": f64_value(c) },
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn points_z(points: &[[f64; 2]]) -> Value {
    Value::Array(
        points
            .iter()
            .map(|&[x, y]| json!({ "x": f64_value(x), "y": f64_value(y), "z": 0.05 }))
            .collect(),
    )
}

/// One `foxglove.SceneEntity` with only `lines` and `cylinders`.
fn entity(ns: u64, frame: &str, id: &str, lines: Vec<Value>, cylinders: Vec<Value>) -> Value {
    json!({
        "timestamp": time(ns), "frame_id": frame, "id": id,
        "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": true, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": cylinders, "lines": lines,
        "triangles": [], "texts": [], "models": [],
    })
}

/// A closed outline (`LINE_LOOP`) in its entity's frame.
fn line_loop(points: &[[f64; 2]], color: Value, thickness: f64) -> Value {
    json!({
        "type": 1, "pose": pose(0.0, 0.0, 0.0), "thickness": thickness,
        "scale_invariant": false, "points": points_z(points), "color": color,
        "colors": [], "indices": [],
    })
}

/// The protective field's outlines of `f` in base_link, as one `foxglove.SceneUpdate`
/// entity `field` (replaced by each update): protective red (solid when stopped), warning
/// amber, turning-on-the-spot circle red.
pub fn field_update(f: &SafetyField, g: &crate::safety::FieldGeometry) -> Value {
    let o = g.outlines(f);
    let stopped = f.holds();
    let warn = f.state() == Some(FieldState::Warning);
    let red = color(0.9, 0.1, 0.1, if stopped { 1.0 } else { 0.6 });
    let amber = color(1.0, 0.65, 0.0, if warn { 1.0 } else { 0.5 });
    let mut lines = vec![
        line_loop(&o.warning, amber, 0.02),
        line_loop(
            &o.protective,
            red.clone(),
            if stopped { 0.05 } else { 0.02 },
        ),
    ];
    if let Some(t) = &o.turning {
        lines.push(line_loop(t, red, 0.02));
    }
    let t = f.header.stamp_ns;
    json!({ "deletions": [], "entities": [entity(t, "base_link", "field", lines, vec![])] })
}

/// The walkers of `s` in map, as one `foxglove.SceneUpdate`: a cylinder of each walker's
/// bounding radius (1.7 m tall), entity `walker-I`.
pub fn walkers_update(s: &WalkerTruth) -> Value {
    let t = s.header.stamp_ns;
    let entities: Vec<Value> = s
        .walkers()
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let d = 2.0 * w.radius_m;
            let pose = json!({
                "position": { "x": f64_value(w.x), "y": f64_value(w.y), "z": 0.85 },
                "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 },
            });
            let cylinder = json!({
                "pose": pose, "size": { "x": f64_value(d), "y": f64_value(d), "z": 1.7 },
                "bottom_scale": 1.0, "top_scale": 1.0,
                "color": color(0.2, 0.4, 1.0, 0.8),
            });
            entity(t, "map", &format!("walker-{i}"), vec![], vec![cylinder])
        })
        .collect();
    json!({ "deletions": [], "entities": entities })
}

const FOX_TIME: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const FOX_VEC3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const FOX_QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn pose_schema() -> Value {
    json!({
        "title": "foxglove.Pose",
        "type": "object",
        "properties": {
            "position": serde_json::from_str::<Value>(FOX_VEC3).unwrap_or(Value::Null),
            "orientation": serde_json::from_str::<Value>(FOX_QUAT).unwrap_or(Value::Null),
        }
    })
}

/// The JSON Schema of the Foxglove message type `name` (one of [`SCHEMAS`]; the subset of
/// fields filled here, named as in Foxglove's published schemas). An unknown name gives
/// `foxglove.Grid`'s.
pub fn schema(name: &str) -> Value {
    let time: Value = serde_json::from_str(FOX_TIME).unwrap_or(Value::Null);
    let vec3: Value = serde_json::from_str(FOX_VEC3).unwrap_or(Value::Null);
    let quat: Value = serde_json::from_str(FOX_QUAT).unwrap_or(Value::Null);
    let numbers = json!({ "type": "array", "items": { "type": "number" } });
    let props = match name {
        "foxglove.FrameTransform" => json!({
            "timestamp": time, "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" }, "translation": vec3, "rotation": quat,
        }),
        "foxglove.LaserScan" => json!({
            "timestamp": time, "frame_id": { "type": "string" }, "pose": pose_schema(),
            "start_angle": { "type": "number" }, "end_angle": { "type": "number" },
            "ranges": numbers.clone(), "intensities": numbers,
        }),
        "foxglove.PoseInFrame" => json!({
            "timestamp": time, "frame_id": { "type": "string" }, "pose": pose_schema(),
        }),
        "foxglove.PosesInFrame" => json!({
            "timestamp": time, "frame_id": { "type": "string" },
            "poses": { "type": "array", "items": pose_schema() },
        }),
        "foxglove.SceneUpdate" => {
            let color = json!({ "type": "object", "properties": {
                "r": { "type": "number" }, "g": { "type": "number" },
                "b": { "type": "number" }, "a": { "type": "number" } } });
            let line = json!({ "type": "object", "properties": {
                "type": { "type": "integer" }, "pose": pose_schema(),
                "thickness": { "type": "number" }, "scale_invariant": { "type": "boolean" },
                "points": { "type": "array", "items": vec3.clone() }, "color": color.clone(),
                "colors": { "type": "array", "items": color.clone() },
                "indices": { "type": "array", "items": { "type": "integer" } } } });
            let cylinder = json!({ "type": "object", "properties": {
                "pose": pose_schema(), "size": vec3.clone(),
                "bottom_scale": { "type": "number" }, "top_scale": { "type": "number" },
                "color": color } });
            let any = json!({ "type": "array", "items": { "type": "object" } });
            let entity = json!({ "type": "object", "properties": {
                "timestamp": time.clone(), "frame_id": { "type": "string" },
                "id": { "type": "string" }, "lifetime": time.clone(),
                "frame_locked": { "type": "boolean" }, "metadata": any.clone(),
                "arrows": any.clone(), "cubes": any.clone(), "spheres": any.clone(),
                "cylinders": { "type": "array", "items": cylinder },
                "lines": { "type": "array", "items": line },
                "triangles": any.clone(), "texts": any.clone(), "models": any } });
            json!({
                "deletions": { "type": "array", "items": { "type": "object" } },
                "entities": { "type": "array", "items": entity },
            })
        }
        _ => json!({
            "timestamp": time, "frame_id": { "type": "string" }, "pose": pose_schema(),
            "column_count": { "type": "integer", "minimum": 0 },
            "cell_size": { "type": "object", "properties": {
                "x": { "type": "number" }, "y": { "type": "number" } } },
            "row_stride": { "type": "integer", "minimum": 0 },
            "cell_stride": { "type": "integer", "minimum": 0 },
            "fields": { "type": "array", "items": { "type": "object", "properties": {
                "name": { "type": "string" }, "offset": { "type": "integer", "minimum": 0 },
                "type": { "type": "integer" } } } },
            "data": { "type": "string", "contentEncoding": "base64" },
        }),
    };
    json!({ "title": name, "type": "object", "properties": props })
}

/// The plain channels: (topic = the service name, schema name) of each sample type, in the
/// order of [`plain_examples`].
pub const PLAIN: [(&str, &str); 13] = [
    (GROUND_TRUTH, "agv.v1.GroundTruth"),
    (WHEEL_ODOMETRY, "agv.v1.WheelOdometry"),
    (POSE_ESTIMATE, "agv.v1.PoseEstimate"),
    (NAV_POSE, "agv.v1.NavPose"),
    (LASER_SCAN, "agv.v1.LaserScan"),
    (LANDMARK_MAP, "agv.v1.LandmarkMap"),
    (PATH, "agv.v1.Path"),
    (GOAL, "agv.v1.Goal"),
    (WHEEL_COMMAND, "agv.v1.WheelCommand"),
    (DRIVE_STATUS, "agv.v1.DriveStatus"),
    (OCCUPANCY_GRID, "agv.v1.OccupancyGrid"),
    (SAFETY_FIELD, "agv.v1.SafetyField"),
    (WALKER_TRUTH, "agv.v1.WalkerTruth"),
];

/// Examples (arrays of one element) from which each plain channel's schema is derived.
pub fn plain_examples() -> [Value; PLAIN.len()] {
    let scan = LaserScan {
        count: 1,
        ..LaserScan::default()
    };
    let map = LandmarkMap {
        count: 1,
        ..LandmarkMap::default()
    };
    let path = Path {
        count: 1,
        ..Path::default()
    };
    let mut grid = Box::<OccupancyGrid>::default();
    grid.width = 1;
    grid.height = 1;
    let walkers = WalkerTruth {
        count: 1,
        ..WalkerTruth::default()
    };
    [
        GroundTruth::default().to_json(),
        WheelOdometry::default().to_json(),
        PoseEstimate::default().to_json(),
        NavPose::default().to_json(),
        scan.to_json(),
        map.to_json(),
        path.to_json(),
        Goal::default().to_json(),
        WheelCommand::default().to_json(),
        DriveStatus::default().to_json(),
        grid.to_json(),
        SafetyField::default().to_json(),
        walkers.to_json(),
    ]
}

/// The bytes of `v` as compact JSON.
pub fn json_bytes(v: &Value) -> Vec<u8> {
    // Serialising a Value cannot fail (its map keys are strings).
    serde_json::to_vec(v).unwrap_or_default()
}

#[cfg(test)]
mod test {
    use agv_ipc_types::service;

    #[test]
    fn the_plain_channels_are_the_contracts_topics() {
        let mut plain: Vec<&str> = super::PLAIN.iter().map(|(t, _)| *t).collect();
        // Not a plain channel: the command receipts (their own latency channel), the rig's
        // fault events (the demo's report carries them), an operator's initial pose and map
        // save requests with their answers (not yet recorded; the estimator logs each), the
        // user-space CAN bus (one instance per bus name).
        let not_plain = [
            service::COMMAND_RECEIPT,
            service::RIG_FAULT,
            service::INITIAL_POSE,
            service::MAP_SAVE_REQUEST,
            service::MAP_SAVE_RESULT,
            service::CAN_BUS,
        ];
        let mut expected: Vec<&str> = service::ALL
            .iter()
            .copied()
            .filter(|t| !not_plain.contains(t))
            .collect();
        plain.sort_unstable();
        expected.sort_unstable();
        assert_eq!(plain, expected);
    }
}
