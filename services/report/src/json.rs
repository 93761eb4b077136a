//! The samples as JSON objects: what the plain MCAP channels carry.
//!
//! Fields are named as in the Rust structs of `agv-ipc-types`; fixed-capacity arrays are
//! trimmed to their `count` (a grid to `width * height`, clamped to the capacity as the
//! samples' own accessors do); enumerations stay the `u8` codes the samples store; the
//! explicit padding (`_reserved`) is left out. `f32` values are written with their shortest
//! decimal form (`0.012`, not `0.012000000104308128`). A non-finite float becomes `null`
//! (JSON has no NaN). `u64` values (the ns stamps) are written exactly; note that a
//! JavaScript reader such as Foxglove rounds integers above 2^53 (a stamp to about 0.25 µs).
//!
//! [`FromJson`] reads them back (what `agv replay` feeds the nodes): every field the JSON
//! form carries, exactly (the shortest decimal of an `f32` or `f64` parses back to the same
//! value; `null` back to NaN); what it leaves out (padding) is zero. A missing field, a
//! wrong type or an out-of-range integer is a [`JsonError`] naming the sample and the field.

use agv_ipc_types::{
    DriveInfo, DriveStatus, Goal, Header, Landmark, LandmarkMap, LaserScan, NavPose, OccupancyGrid,
    Path, PathPoint, PoseEstimate, SafetyField, WheelCommand, WheelOdometry, WheelState,
    rig::GroundTruth, rig::WalkerState, rig::WalkerTruth,
};
use serde_json::{Map, Value, json};

use agv_ipc_types::{LASER_MAX_BEAMS, PATH_MAX_POINTS};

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
            ("reason", self.reason.into()),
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
            ("command", self.command.into()),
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

/// Why a JSON object is not a sample ([`FromJson`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JsonError {
    /// The sample type read (`WheelOdometry`, ...).
    pub sample: &'static str,
    /// The field, as a path (`wheels[1].position_rad`).
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl std::fmt::Display for JsonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: field {}: {}", self.sample, self.field, self.problem)
    }
}

impl std::error::Error for JsonError {}

/// A sample that can be read back from its JSON form ([`ToJson`]).
pub trait FromJson: Sized {
    /// The sample of `v` (see the [module documentation](self)).
    fn from_json(v: &Value) -> Result<Self, JsonError>;
}

/// Reads the fields of one JSON object, naming the sample and the field in errors.
struct Fields<'a> {
    sample: &'static str,
    prefix: String,
    map: &'a Map<String, Value>,
}

impl<'a> Fields<'a> {
    fn of(sample: &'static str, prefix: String, v: &'a Value) -> Result<Self, JsonError> {
        match v.as_object() {
            Some(map) => Ok(Fields {
                sample,
                prefix,
                map,
            }),
            None => Err(JsonError {
                sample,
                field: if prefix.is_empty() {
                    "(the message)".into()
                } else {
                    prefix
                },
                problem: format!("want an object, found {}", kind(v)),
            }),
        }
    }

    fn path(&self, key: &str) -> String {
        if self.prefix.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.prefix)
        }
    }

    fn err(&self, key: &str, problem: String) -> JsonError {
        JsonError {
            sample: self.sample,
            field: self.path(key),
            problem,
        }
    }

    fn get(&self, key: &str) -> Result<&'a Value, JsonError> {
        self.map
            .get(key)
            .ok_or_else(|| self.err(key, "missing".into()))
    }

    fn f64(&self, key: &str) -> Result<f64, JsonError> {
        number(self.get(key)?).ok_or_else(|| self.err(key, "want a number or null".into()))
    }

    fn f32(&self, key: &str) -> Result<f32, JsonError> {
        // The shortest decimal of an f32, read as f64, rounds back to that f32.
        Ok(self.f64(key)? as f32)
    }

    fn uint<T: TryFrom<u64>>(&self, key: &str) -> Result<T, JsonError> {
        let v = self.get(key)?;
        v.as_u64().and_then(|n| T::try_from(n).ok()).ok_or_else(|| {
            self.err(
                key,
                format!(
                    "want an unsigned integer of {} bits, found {v}",
                    std::mem::size_of::<T>() * 8
                ),
            )
        })
    }

    fn array(&self, key: &str, max: usize) -> Result<&'a [Value], JsonError> {
        let v = self.get(key)?;
        let a = v
            .as_array()
            .ok_or_else(|| self.err(key, format!("want an array, found {}", kind(v))))?;
        if a.len() > max {
            return Err(self.err(key, format!("{} items, at most {max} fit", a.len())));
        }
        Ok(a)
    }

    fn f64s<const N: usize>(&self, key: &str) -> Result<[f64; N], JsonError> {
        let a = self.array(key, N)?;
        if a.len() != N {
            return Err(self.err(key, format!("{} items, want {N}", a.len())));
        }
        let mut out = [0.0; N];
        for (i, (o, x)) in out.iter_mut().zip(a).enumerate() {
            *o = number(x)
                .ok_or_else(|| self.err(&format!("{key}[{i}]"), "want a number or null".into()))?;
        }
        Ok(out)
    }

    fn header(&self) -> Result<Header, JsonError> {
        let h = Fields::of(self.sample, self.path("header"), self.get("header")?)?;
        Ok(Header {
            seq: h.uint("seq")?,
            stamp_ns: h.uint("stamp_ns")?,
            origin_ns: h.uint("origin_ns")?,
        })
    }

    fn nested(&self, key: &str, i: usize, v: &'a Value) -> Result<Fields<'a>, JsonError> {
        Fields::of(self.sample, format!("{}[{i}]", self.path(key)), v)
    }
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Null => Some(f64::NAN),
        _ => v.as_f64(),
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

impl FromJson for WheelOdometry {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("WheelOdometry", String::new(), v)?;
        let mut o = WheelOdometry {
            header: f.header()?,
            sync_counter: f.uint("sync_counter")?,
            ..WheelOdometry::default()
        };
        let wheels = f.array("wheels", 2)?;
        if wheels.len() != 2 {
            return Err(f.err("wheels", format!("{} items, want 2", wheels.len())));
        }
        for (i, (w, j)) in o.wheels.iter_mut().zip(wheels).enumerate() {
            let g = f.nested("wheels", i, j)?;
            *w = WheelState {
                position_rad: g.f64("position_rad")?,
                velocity_rad_s: g.f64("velocity_rad_s")?,
                statusword: g.uint("statusword")?,
                state: g.uint("state")?,
                fault: g.uint("fault")?,
                ..WheelState::default()
            };
        }
        Ok(o)
    }
}

impl FromJson for LaserScan {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("LaserScan", String::new(), v)?;
        let mut s = LaserScan {
            header: f.header()?,
            scan_counter: f.uint("scan_counter")?,
            telegram_counter: f.uint("telegram_counter")?,
            device_time_us: f.uint("device_time_us")?,
            transmit_time_us: f.uint("transmit_time_us")?,
            start_angle_rad: f.f64("start_angle_rad")?,
            angle_step_rad: f.f64("angle_step_rad")?,
            scan_period_s: f.f32("scan_period_s")?,
            range_min_m: f.f32("range_min_m")?,
            range_max_m: f.f32("range_max_m")?,
            count: f.uint("count")?,
            ..LaserScan::default()
        };
        let ranges = f.array("ranges", LASER_MAX_BEAMS)?;
        let intensities = f.array("intensities", LASER_MAX_BEAMS)?;
        if ranges.len() != s.count as usize || intensities.len() != s.count as usize {
            return Err(f.err(
                "ranges",
                format!(
                    "{} ranges and {} intensities, want count ({})",
                    ranges.len(),
                    intensities.len(),
                    s.count
                ),
            ));
        }
        for (i, r) in ranges.iter().enumerate() {
            s.ranges[i] = number(r)
                .ok_or_else(|| f.err(&format!("ranges[{i}]"), "want a number or null".into()))?
                as f32;
        }
        for (i, x) in intensities.iter().enumerate() {
            s.intensities[i] = x
                .as_u64()
                .and_then(|n| u16::try_from(n).ok())
                .ok_or_else(|| {
                    f.err(
                        &format!("intensities[{i}]"),
                        format!("want a u16, found {x}"),
                    )
                })?;
        }
        Ok(s)
    }
}

impl FromJson for NavPose {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("NavPose", String::new(), v)?;
        Ok(NavPose {
            header: f.header()?,
            x: f.f64("x")?,
            y: f.f64("y")?,
            theta: f.f64("theta")?,
            quality: f.uint("quality")?,
            reflectors: f.uint("reflectors")?,
            valid: f.uint("valid")?,
            error_class: f.uint("error_class")?,
            ..NavPose::default()
        })
    }
}

impl FromJson for PoseEstimate {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("PoseEstimate", String::new(), v)?;
        Ok(PoseEstimate {
            header: f.header()?,
            x: f.f64("x")?,
            y: f.f64("y")?,
            theta: f.f64("theta")?,
            covariance: f.f64s("covariance")?,
            v: f.f64("v")?,
            omega: f.f64("omega")?,
            landmark_count: f.uint("landmark_count")?,
            status: f.uint("status")?,
            // Recordings from before the reason was written: 0 (none).
            reason: if f.map.contains_key("reason") {
                f.uint("reason")?
            } else {
                0
            },
            ..PoseEstimate::default()
        })
    }
}

impl FromJson for Goal {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("Goal", String::new(), v)?;
        Ok(Goal {
            header: f.header()?,
            x: f.f64("x")?,
            y: f.f64("y")?,
            theta: f.f64("theta")?,
            position_tolerance_m: f.f64("position_tolerance_m")?,
            heading_tolerance_rad: f.f64("heading_tolerance_rad")?,
            goal_id: f.uint("goal_id")?,
            // Recordings from before the command was written: 0 (go).
            command: if f.map.contains_key("command") {
                f.uint("command")?
            } else {
                0
            },
            ..Goal::default()
        })
    }
}

impl FromJson for Path {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("Path", String::new(), v)?;
        let mut p = Path {
            header: f.header()?,
            plan_id: f.uint("plan_id")?,
            goal_id: f.uint("goal_id")?,
            cost_m: f.f64("cost_m")?,
            expansions: f.uint("expansions")?,
            count: f.uint("count")?,
            status: f.uint("status")?,
            goal_theta: f.f64("goal_theta")?,
            ..Path::default()
        };
        let points = f.array("points", PATH_MAX_POINTS)?;
        if points.len() != p.count as usize {
            return Err(f.err(
                "points",
                format!("{} points, want count ({})", points.len(), p.count),
            ));
        }
        for (i, (q, j)) in p.points.iter_mut().zip(points).enumerate() {
            let g = f.nested("points", i, j)?;
            *q = PathPoint {
                x: g.f64("x")?,
                y: g.f64("y")?,
            };
        }
        Ok(p)
    }
}

impl FromJson for WheelCommand {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("WheelCommand", String::new(), v)?;
        Ok(WheelCommand {
            header: f.header()?,
            wheel_speed_rad_s: f.f64s("wheel_speed_rad_s")?,
            v: f.f64("v")?,
            omega: f.f64("omega")?,
            e1: f.f64("e1")?,
            e2: f.f64("e2")?,
            e3: f.f64("e3")?,
            plan_id: f.uint("plan_id")?,
            mode: f.uint("mode")?,
            tracking: f.uint("tracking")?,
            ..WheelCommand::default()
        })
    }
}

impl FromJson for GroundTruth {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("GroundTruth", String::new(), v)?;
        Ok(GroundTruth {
            header: f.header()?,
            sim_time_s: f.f64("sim_time_s")?,
            x: f.f64("x")?,
            y: f.f64("y")?,
            theta: f.f64("theta")?,
            v: f.f64("v")?,
            omega: f.f64("omega")?,
            wheel_angle_rad: f.f64s("wheel_angle_rad")?,
            collision: f.uint("collision")?,
            ..GroundTruth::default()
        })
    }
}

impl FromJson for SafetyField {
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let f = Fields::of("SafetyField", String::new(), v)?;
        Ok(SafetyField {
            header: f.header()?,
            closest_range_m: f.f64("closest_range_m")?,
            closest_angle_rad: f.f64("closest_angle_rad")?,
            closest_x_m: f.f64("closest_x_m")?,
            closest_y_m: f.f64("closest_y_m")?,
            speed_limit_m_s: f.f64("speed_limit_m_s")?,
            protective_length_m: f.f64("protective_length_m")?,
            warning_length_m: f.f64("warning_length_m")?,
            sized_speed_m_s: f.f64("sized_speed_m_s")?,
            scan_age_s: f.f64("scan_age_s")?,
            held_s: f.f64("held_s")?,
            scan_seq: f.uint("scan_seq")?,
            protective_stops: f.uint("protective_stops")?,
            warning_slowdowns: f.uint("warning_slowdowns")?,
            closest_beam: f.uint("closest_beam")?,
            beams_in_protective: f.uint("beams_in_protective")?,
            beams_in_warning: f.uint("beams_in_warning")?,
            state: f.uint("state")?,
            reason: f.uint("reason")?,
            shape: f.uint("shape")?,
            ..SafetyField::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn back<T: ToJson + FromJson>(s: &T) -> T {
        // Through the bytes a recording holds.
        let bytes = serde_json::to_vec(&s.to_json()).expect("serialises");
        let v: Value = serde_json::from_slice(&bytes).expect("parses");
        T::from_json(&v).expect("reads back")
    }

    fn header(seq: u64) -> Header {
        Header {
            seq,
            stamp_ns: 1_734_000_000_123_456_789,
            origin_ns: 1_734_000_000_100_000_001,
        }
    }

    #[test]
    fn the_inputs_of_a_replay_read_back_exactly() {
        let mut o = WheelOdometry {
            header: header(7),
            sync_counter: 41,
            ..WheelOdometry::default()
        };
        o.wheels[0].position_rad = 12.345_678_901_234_567;
        o.wheels[1].velocity_rad_s = -3.0e-17;
        o.wheels[1].statusword = 0x0637;
        o.wheels[1].state = 5;
        assert_eq!(back(&o), o);

        let mut s = LaserScan {
            header: header(8),
            start_angle_rad: -2.356_194_490_192_345,
            angle_step_rad: 0.008_726_646_259_971_648,
            scan_period_s: 0.04,
            range_min_m: 0.05,
            range_max_m: 50.0,
            count: 3,
            ..LaserScan::default()
        };
        s.ranges[..3].copy_from_slice(&[0.0, 1.234_567_9, 49.999]);
        s.intensities[..3].copy_from_slice(&[0, 65535, 17]);
        assert_eq!(back(&s), s);

        let n = NavPose {
            header: header(9),
            x: 1.0 / 3.0,
            y: f64::MIN_POSITIVE,
            theta: -0.1,
            valid: 1,
            quality: 200,
            ..NavPose::default()
        };
        assert_eq!(back(&n), n);
        let nan = NavPose { x: f64::NAN, ..n };
        assert!(back(&nan).x.is_nan());

        let g = Goal {
            header: header(10),
            x: 7.65,
            y: -2.0,
            goal_id: 3,
            command: 1,
            position_tolerance_m: 0.03,
            ..Goal::default()
        };
        assert_eq!(back(&g), g);

        let f = SafetyField {
            header: header(11),
            state: 2,
            reason: 1,
            speed_limit_m_s: -1.0,
            held_s: 1.25,
            protective_stops: 4,
            closest_beam: u32::MAX,
            ..SafetyField::default()
        };
        assert_eq!(back(&f), f);

        let mut p = Path {
            header: header(12),
            plan_id: 2,
            goal_id: 3,
            count: 2,
            status: 1,
            cost_m: 6.4,
            ..Path::default()
        };
        p.points[1] = PathPoint { x: 7.65, y: -2.0 };
        assert_eq!(back(&p), p);

        let e = PoseEstimate {
            header: header(13),
            x: 4.2,
            covariance: [1e-6, 0.0, 0.0, 0.0, 2e-6, 0.0, 0.0, 0.0, 3e-7],
            status: 1,
            reason: 2,
            ..PoseEstimate::default()
        };
        assert_eq!(back(&e), e);
        let c = WheelCommand {
            header: header(14),
            wheel_speed_rad_s: [3.3, -0.25],
            mode: 1,
            ..WheelCommand::default()
        };
        assert_eq!(back(&c), c);
    }

    #[test]
    fn a_broken_message_names_the_sample_and_the_field() {
        let mut v = WheelOdometry::default().to_json();
        v["wheels"][1]["position_rad"] = "fast".into();
        let e = WheelOdometry::from_json(&v).unwrap_err();
        assert_eq!(
            (e.sample, e.field.as_str()),
            ("WheelOdometry", "wheels[1].position_rad")
        );
        let mut v = LaserScan::default().to_json();
        v["count"] = 5.into();
        let e = LaserScan::from_json(&v).unwrap_err();
        assert!(e.to_string().contains("want count (5)"), "{e}");
        let mut v = Goal::default().to_json();
        v["goal_id"] = (-1).into();
        assert_eq!(Goal::from_json(&v).unwrap_err().field, "goal_id");
        let mut v = Goal::default().to_json();
        v.as_object_mut().unwrap().remove("header");
        let e = Goal::from_json(&v).unwrap_err();
        assert_eq!(
            (e.field.as_str(), e.problem.as_str()),
            ("header", "missing")
        );
        assert!(NavPose::from_json(&json!([1, 2])).is_err());
    }
}
