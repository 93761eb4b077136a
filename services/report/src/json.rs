//! The samples as JSON objects: what the plain MCAP channels carry.
//!
//! Fields are named as in the Rust structs of `agv-ipc-types`; fixed-capacity arrays are
//! trimmed to their `count` (a grid to `width * height`, clamped to the capacity as the
//! samples' own accessors do); enumerations stay the `u8` codes the samples store; the
//! explicit padding (`_reserved`) is left out. `f32` values are written with their shortest
//! decimal form (`0.012`, not `0.012000000104308128`). A non-finite float becomes `null`
//! (JSON has no NaN). `u64` values (the ns stamps) are written exactly; note that a
//! JavaScript reader such as Foxglove rounds integers above 2^53 (a stamp to about 0.25 µs).

use agv_ipc_types::{
    DriveInfo, DriveStatus, Goal, GroundTruth, Header, Landmark, LandmarkMap, LaserScan, NavPose,
    OccupancyGrid, Path, PathPoint, PoseEstimate, SafetyField, WalkerState, WalkerTruth,
    WheelCommand, WheelOdometry, WheelState,
};
use serde_json::{Map, Value, json};

/// A sample that has a JSON form.
pub trait ToJson {
    /// The sample as a JSON object (see the [module documentation](self)).
    fn to_json(&self) -> Value;
}

/// The sample as a JSON object: `to_json(&pose)` is `pose.to_json()`.
pub fn to_json<T: ToJson + ?Sized>(sample: &T) -> Value {
    sample.to_json()
}

/// An `f32` as the JSON number of its shortest decimal form; `null` when not finite.
pub fn f32_value(x: f32) -> Value {
    if !x.is_finite() {
        return Value::Null;
    }
    // The shortest decimal that round-trips the f32, read back as the nearest f64: prints
    // the same digits.
    let shortest: f64 = x.to_string().parse().unwrap_or(f64::from(x));
    Value::from(shortest)
}

/// An `f64` as a JSON number; `null` when not finite.
pub fn f64_value(x: f64) -> Value {
    // serde_json maps a non-finite f64 to null.
    Value::from(x)
}

fn object(pairs: Vec<(&str, Value)>) -> Value {
    let mut m = Map::with_capacity(pairs.len());
    for (k, v) in pairs {
        m.insert(k.to_string(), v);
    }
    Value::Object(m)
}

fn f64s(xs: &[f64]) -> Value {
    Value::Array(xs.iter().map(|&x| f64_value(x)).collect())
}

impl ToJson for Header {
    fn to_json(&self) -> Value {
        json!({ "seq": self.seq, "stamp_ns": self.stamp_ns, "origin_ns": self.origin_ns })
    }
}

impl ToJson for WheelState {
    fn to_json(&self) -> Value {
        object(vec![
            ("position_rad", f64_value(self.position_rad)),
            ("velocity_rad_s", f64_value(self.velocity_rad_s)),
            ("statusword", self.statusword.into()),
            ("state", self.state.into()),
            ("fault", self.fault.into()),
        ])
    }
}

impl ToJson for WheelOdometry {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("sync_counter", self.sync_counter.into()),
            (
                "wheels",
                Value::Array(self.wheels.iter().map(ToJson::to_json).collect()),
            ),
        ])
    }
}

impl ToJson for LaserScan {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("scan_counter", self.scan_counter.into()),
            ("telegram_counter", self.telegram_counter.into()),
            ("device_time_us", self.device_time_us.into()),
            ("transmit_time_us", self.transmit_time_us.into()),
            ("start_angle_rad", f64_value(self.start_angle_rad)),
            ("angle_step_rad", f64_value(self.angle_step_rad)),
            ("scan_period_s", f32_value(self.scan_period_s)),
            ("range_min_m", f32_value(self.range_min_m)),
            ("range_max_m", f32_value(self.range_max_m)),
            ("count", self.count.into()),
            (
                "ranges",
                Value::Array(self.ranges().iter().map(|&r| f32_value(r)).collect()),
            ),
            (
                "intensities",
                Value::Array(self.intensities().iter().map(|&i| i.into()).collect()),
            ),
        ])
    }
}

impl ToJson for NavPose {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("x", f64_value(self.x)),
            ("y", f64_value(self.y)),
            ("theta", f64_value(self.theta)),
            ("quality", self.quality.into()),
            ("reflectors", self.reflectors.into()),
            ("valid", self.valid.into()),
            ("error_class", self.error_class.into()),
        ])
    }
}

impl ToJson for PoseEstimate {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("x", f64_value(self.x)),
            ("y", f64_value(self.y)),
            ("theta", f64_value(self.theta)),
            ("covariance", f64s(&self.covariance)),
            ("v", f64_value(self.v)),
            ("omega", f64_value(self.omega)),
            ("landmark_count", self.landmark_count.into()),
            ("status", self.status.into()),
        ])
    }
}

impl ToJson for Landmark {
    fn to_json(&self) -> Value {
        object(vec![
            ("id", self.id.into()),
            ("sightings", self.sightings.into()),
            ("x", f64_value(self.x)),
            ("y", f64_value(self.y)),
            ("covariance", f64s(&self.covariance)),
        ])
    }
}

impl ToJson for LandmarkMap {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("count", self.count.into()),
            ("associated", self.associated.into()),
            ("added", self.added.into()),
            (
                "landmarks",
                Value::Array(self.landmarks().iter().map(ToJson::to_json).collect()),
            ),
        ])
    }
}

impl ToJson for Goal {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("x", f64_value(self.x)),
            ("y", f64_value(self.y)),
            ("theta", f64_value(self.theta)),
            ("position_tolerance_m", f64_value(self.position_tolerance_m)),
            (
                "heading_tolerance_rad",
                f64_value(self.heading_tolerance_rad),
            ),
            ("goal_id", self.goal_id.into()),
        ])
    }
}

impl ToJson for PathPoint {
    fn to_json(&self) -> Value {
        object(vec![("x", f64_value(self.x)), ("y", f64_value(self.y))])
    }
}

impl ToJson for Path {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("plan_id", self.plan_id.into()),
            ("goal_id", self.goal_id.into()),
            ("cost_m", f64_value(self.cost_m)),
            ("expansions", self.expansions.into()),
            ("count", self.count.into()),
            ("status", self.status.into()),
            ("goal_theta", f64_value(self.goal_theta)),
            (
                "points",
                Value::Array(self.points().iter().map(ToJson::to_json).collect()),
            ),
        ])
    }
}

impl ToJson for WheelCommand {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("wheel_speed_rad_s", f64s(&self.wheel_speed_rad_s)),
            ("v", f64_value(self.v)),
            ("omega", f64_value(self.omega)),
            ("e1", f64_value(self.e1)),
            ("e2", f64_value(self.e2)),
            ("e3", f64_value(self.e3)),
            ("plan_id", self.plan_id.into()),
            ("mode", self.mode.into()),
            ("tracking", self.tracking.into()),
        ])
    }
}

impl ToJson for DriveInfo {
    fn to_json(&self) -> Value {
        object(vec![
            ("heartbeat_age_s", f64_value(self.heartbeat_age_s)),
            ("emcy_count", self.emcy_count.into()),
            ("missed_tpdo", self.missed_tpdo.into()),
            ("sdo_errors", self.sdo_errors.into()),
            ("last_emcy_code", self.last_emcy_code.into()),
            ("statusword", self.statusword.into()),
            ("node_id", self.node_id.into()),
            ("nmt_state", self.nmt_state.into()),
            ("cia402_state", self.cia402_state.into()),
            ("error_register", self.error_register.into()),
            ("fault", self.fault.into()),
        ])
    }
}

impl ToJson for DriveStatus {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            (
                "drives",
                Value::Array(self.drives.iter().map(ToJson::to_json).collect()),
            ),
            ("error_frames", self.error_frames.into()),
            ("tx_failures", self.tx_failures.into()),
            ("tx_error_counter", self.tx_error_counter.into()),
            ("rx_error_counter", self.rx_error_counter.into()),
            ("bus_state", self.bus_state.into()),
        ])
    }
}

impl ToJson for OccupancyGrid {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("resolution_m", f64_value(self.resolution_m)),
            ("origin_x", f64_value(self.origin_x)),
            ("origin_y", f64_value(self.origin_y)),
            ("width", self.width.into()),
            ("height", self.height.into()),
            (
                "cells",
                Value::Array(self.cells().iter().map(|&c| c.into()).collect()),
            ),
        ])
    }
}

impl ToJson for GroundTruth {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("sim_time_s", f64_value(self.sim_time_s)),
            ("x", f64_value(self.x)),
            ("y", f64_value(self.y)),
            ("theta", f64_value(self.theta)),
            ("v", f64_value(self.v)),
            ("omega", f64_value(self.omega)),
            ("wheel_angle_rad", f64s(&self.wheel_angle_rad)),
            ("collision", self.collision.into()),
        ])
    }
}

impl ToJson for SafetyField {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("closest_range_m", f64_value(self.closest_range_m)),
            ("closest_angle_rad", f64_value(self.closest_angle_rad)),
            ("closest_x_m", f64_value(self.closest_x_m)),
            ("closest_y_m", f64_value(self.closest_y_m)),
            ("speed_limit_m_s", f64_value(self.speed_limit_m_s)),
            ("protective_length_m", f64_value(self.protective_length_m)),
            ("warning_length_m", f64_value(self.warning_length_m)),
            ("sized_speed_m_s", f64_value(self.sized_speed_m_s)),
            ("scan_age_s", f64_value(self.scan_age_s)),
            ("held_s", f64_value(self.held_s)),
            ("scan_seq", self.scan_seq.into()),
            ("protective_stops", self.protective_stops.into()),
            ("warning_slowdowns", self.warning_slowdowns.into()),
            ("closest_beam", self.closest_beam.into()),
            ("beams_in_protective", self.beams_in_protective.into()),
            ("beams_in_warning", self.beams_in_warning.into()),
            ("state", self.state.into()),
            ("reason", self.reason.into()),
            ("shape", self.shape.into()),
        ])
    }
}

impl ToJson for WalkerState {
    fn to_json(&self) -> Value {
        object(vec![
            ("x", f64_value(self.x)),
            ("y", f64_value(self.y)),
            ("vx", f64_value(self.vx)),
            ("vy", f64_value(self.vy)),
            ("radius_m", f64_value(self.radius_m)),
            ("walking", self.walking.into()),
            ("triggered", self.triggered.into()),
            ("start_s", f64_value(f64::from(self.start_s))),
        ])
    }
}

impl ToJson for WalkerTruth {
    fn to_json(&self) -> Value {
        object(vec![
            ("header", self.header.to_json()),
            ("sim_time_s", f64_value(self.sim_time_s)),
            ("count", self.count.into()),
            (
                "walkers",
                Value::Array(self.walkers().iter().map(ToJson::to_json).collect()),
            ),
        ])
    }
}

/// A JSON Schema (draft 2020-12, as Foxglove reads `jsonschema`) describing the shape of
/// `example`: objects with their properties, arrays with the schema of their first item,
/// numbers, integers, strings, booleans. Used to give every plain channel a schema derived
/// from the very function that writes its messages.
pub fn schema_of(title: &str, example: &Value) -> Value {
    let mut s = shape(example);
    if let Value::Object(m) = &mut s {
        m.insert("title".into(), Value::from(title));
        m.insert(
            "$schema".into(),
            Value::from("https://json-schema.org/draft/2020-12/schema"),
        );
    }
    s
}

fn shape(v: &Value) -> Value {
    match v {
        Value::Null => json!({}),
        Value::Bool(_) => json!({ "type": "boolean" }),
        Value::Number(n) if n.is_f64() => json!({ "type": "number" }),
        Value::Number(_) => json!({ "type": "integer" }),
        Value::String(_) => json!({ "type": "string" }),
        Value::Array(a) => match a.first() {
            Some(first) => json!({ "type": "array", "items": shape(first) }),
            None => json!({ "type": "array" }),
        },
        Value::Object(m) => {
            let props: Map<String, Value> = m.iter().map(|(k, v)| (k.clone(), shape(v))).collect();
            json!({ "type": "object", "properties": props })
        }
    }
}
