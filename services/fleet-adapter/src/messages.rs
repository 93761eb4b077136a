//! The VDA 5050 2.1 messages this vehicle reads and writes, as typed serde structs.
//!
//! Incoming messages (`order`, `instantActions`) are read with every field the schema
//! requires and the optional ones this vehicle uses; unknown fields are ignored (the standard
//! lets a sender add fields). Outgoing messages carry the schema's required fields and the
//! optional ones this vehicle knows; field names are the standard's camelCase.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The protocol version written in every header.
pub const VERSION: &str = "2.1.0";

/// An action's parameter (`key` and any JSON value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionParameter {
    /// The parameter's name.
    pub key: String,
    /// Its value.
    pub value: Value,
}

/// An action, in an order's node or edge or in an `instantActions` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Action {
    /// Unique id.
    pub action_id: String,
    /// What to do (`cancelOrder`, `startPause`...).
    pub action_type: String,
    /// `NONE`, `SOFT` or `HARD`.
    pub blocking_type: String,
    /// Parameters.
    #[serde(default)]
    pub action_parameters: Vec<ActionParameter>,
    /// Free text.
    #[serde(default)]
    pub action_description: Option<String>,
}

impl Action {
    /// The parameter `key`, if given.
    pub fn parameter(&self, key: &str) -> Option<&Value> {
        self.action_parameters
            .iter()
            .find(|p| p.key == key)
            .map(|p| &p.value)
    }
}

/// A node's position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct NodePosition {
    /// x in m, map frame.
    pub x: f64,
    /// y in m, map frame.
    pub y: f64,
    /// Heading at the node in rad; absent: any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// How far from the node the vehicle may be and count as on it, m.
    #[serde(
        default,
        rename = "allowedDeviationXY",
        skip_serializing_if = "Option::is_none"
    )]
    pub allowed_deviation_xy: Option<f64>,
    /// Heading deviation allowed at the node, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub allowed_deviation_theta: Option<f64>,
    /// The map the position is on.
    pub map_id: String,
}

/// A node of an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Node {
    /// Id.
    pub node_id: String,
    /// Position in the order's sequence (even).
    pub sequence_id: u32,
    /// Part of the base (driven) or of the horizon (announced).
    pub released: bool,
    /// Where it is (required by this vehicle for released nodes: free navigation).
    #[serde(default)]
    pub node_position: Option<NodePosition>,
    /// Actions at the node.
    pub actions: Vec<Action>,
    /// Free text.
    #[serde(default)]
    pub node_description: Option<String>,
}

/// An edge of an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Edge {
    /// Id.
    pub edge_id: String,
    /// Position in the order's sequence (odd).
    pub sequence_id: u32,
    /// Part of the base.
    pub released: bool,
    /// The node it starts at.
    pub start_node_id: String,
    /// The node it ends at.
    pub end_node_id: String,
    /// Speed limit on the edge, m/s.
    #[serde(default)]
    pub max_speed: Option<f64>,
    /// Actions on the edge.
    pub actions: Vec<Action>,
    /// Free text.
    #[serde(default)]
    pub edge_description: Option<String>,
}

/// An `order` message.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Order {
    /// Header: message counter of the sender.
    pub header_id: u64,
    /// Header: time of sending.
    pub timestamp: String,
    /// Header: protocol version.
    pub version: String,
    /// Header: the vehicle's manufacturer.
    pub manufacturer: String,
    /// Header: the vehicle's serial number.
    pub serial_number: String,
    /// The order's id.
    pub order_id: String,
    /// Update counter of the order.
    pub order_update_id: u32,
    /// Nodes.
    pub nodes: Vec<Node>,
    /// Edges.
    pub edges: Vec<Edge>,
}

/// An `instantActions` message.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct InstantActions {
    /// Header: message counter of the sender.
    pub header_id: u64,
    /// Header: time of sending.
    pub timestamp: String,
    /// Header: protocol version.
    pub version: String,
    /// Header: the vehicle's manufacturer.
    pub manufacturer: String,
    /// Header: the vehicle's serial number.
    pub serial_number: String,
    /// The actions, executed now.
    pub actions: Vec<Action>,
}

/// The header of every outgoing message.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Header<'a> {
    /// +1 per message on the topic.
    pub header_id: u32,
    /// ISO 8601 UTC.
    pub timestamp: String,
    /// [`VERSION`].
    pub version: &'static str,
    /// The vehicle's manufacturer.
    pub manufacturer: &'a str,
    /// The vehicle's serial number.
    pub serial_number: &'a str,
}

/// A `connection` message.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Connection<'a> {
    /// Header.
    #[serde(flatten)]
    pub header: Header<'a>,
    /// `ONLINE`, `OFFLINE` or `CONNECTIONBROKEN`.
    pub connection_state: &'static str,
}

/// A remaining node of the order, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct NodeState {
    /// Id.
    pub node_id: String,
    /// Sequence id.
    pub sequence_id: u32,
    /// Base or horizon.
    pub released: bool,
    /// Where it is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub node_position: Option<NodeStatePosition>,
}

/// A node's position in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct NodeStatePosition {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// The map.
    pub map_id: String,
}

/// A remaining edge of the order, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct EdgeState {
    /// Id.
    pub edge_id: String,
    /// Sequence id.
    pub sequence_id: u32,
    /// Base or horizon.
    pub released: bool,
}

/// Status of an action, in `state`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ActionStatus {
    /// Received, not started.
    Waiting,
    /// Being prepared.
    Initializing,
    /// Running.
    Running,
    /// Done.
    Finished,
    /// Could not be done.
    Failed,
}

/// An action's state, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ActionState {
    /// The action's id.
    pub action_id: String,
    /// The action's type.
    pub action_type: String,
    /// Status.
    pub action_status: ActionStatus,
    /// What came of it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result_description: Option<String>,
}

/// A reference of an error (which message part it is about).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Reference {
    /// e.g. `orderId`, `nodeId`, `topic`.
    pub reference_key: String,
    /// Its value.
    pub reference_value: String,
}

/// An error, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ErrorEntry {
    /// The standard's type (`validationError`, `orderUpdateError`, `noRouteError`...) or ours.
    pub error_type: String,
    /// What it refers to.
    pub error_references: Vec<Reference>,
    /// What happened, for a person.
    pub error_description: String,
    /// `WARNING` or `FATAL`.
    pub error_level: &'static str,
}

/// An information entry, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Information {
    /// Type.
    pub info_type: String,
    /// What it says.
    pub info_description: String,
    /// `INFO` or `DEBUG`.
    pub info_level: &'static str,
}

/// `agvPosition`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvPosition<'a> {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
    /// The map.
    pub map_id: &'a str,
    /// Whether the estimator has a pose.
    pub position_initialized: bool,
    /// 0..1, from the estimator's status and position sigma.
    pub localization_score: f64,
    /// Position uncertainty (2 sigma), m.
    pub deviation_range: f64,
}

/// `velocity`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Velocity {
    /// Forward, m/s.
    pub vx: f64,
    /// Sideways, m/s (0 for a differential drive).
    pub vy: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
}

/// `batteryState`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct BatteryState {
    /// Charge, percent.
    pub battery_charge: f64,
    /// Charging.
    pub charging: bool,
}

/// `safetyState`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct SafetyState {
    /// `AUTOACK`, `MANUAL`, `REMOTE` or `NONE`.
    pub e_stop: &'static str,
    /// A protective field is violated.
    pub field_violation: bool,
}

/// A `state` message.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct State<'a> {
    /// Header.
    #[serde(flatten)]
    pub header: Header<'a>,
    /// Current or last order (empty: none yet).
    pub order_id: &'a str,
    /// Its update id.
    pub order_update_id: u32,
    /// The last node reached (empty: none).
    pub last_node_id: &'a str,
    /// Its sequence id.
    pub last_node_sequence_id: u32,
    /// Remaining nodes.
    pub node_states: Vec<NodeState>,
    /// Remaining edges.
    pub edge_states: Vec<EdgeState>,
    /// The vehicle moves.
    pub driving: bool,
    /// Paused by `startPause`.
    pub paused: bool,
    /// Asks the master for more base (the base is nearly driven, a horizon waits).
    pub new_base_request: bool,
    /// Distance driven since the last node, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance_since_last_node: Option<f64>,
    /// `AUTOMATIC` (this vehicle has no manual mode switch).
    pub operating_mode: &'static str,
    /// Where the vehicle is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agv_position: Option<AgvPosition<'a>>,
    /// How it moves.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Velocity>,
    /// Loads (none: this vehicle carries no load handling).
    pub loads: Vec<Value>,
    /// Order and instant actions.
    pub action_states: &'a [ActionState],
    /// Battery.
    pub battery_state: BatteryState,
    /// Errors.
    pub errors: &'a [ErrorEntry],
    /// Information.
    pub information: &'a [Information],
    /// Safety.
    pub safety_state: SafetyState,
}

/// A `visualization` message.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Visualization<'a> {
    /// Header.
    #[serde(flatten)]
    pub header: Header<'a>,
    /// Where the vehicle is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agv_position: Option<AgvPosition<'a>>,
    /// How it moves.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Velocity>,
}

/// ISO 8601 UTC with milliseconds (`2026-12-18T06:38:42.123Z`) of a Unix time in ms.
pub fn iso8601(unix_ms: i64) -> String {
    let ms = unix_ms.rem_euclid(1000);
    let secs = unix_ms.div_euclid(1000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{ms:03}Z",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn timestamps_are_iso8601_utc_with_milliseconds() {
        assert_eq!(iso8601(0), "1970-01-01T00:00:00.000Z");
        // 2026-12-18T06:38:42.123Z, from `date -u -d ... +%s`.
        assert_eq!(iso8601(1_797_575_922_123), "2026-12-18T06:38:42.123Z");
        assert_eq!(iso8601(951_782_400_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(iso8601(-1), "1969-12-31T23:59:59.999Z");
    }

    #[test]
    fn an_order_with_unknown_fields_is_read_and_one_missing_a_required_field_is_not() {
        let text = r#"{"headerId":1,"timestamp":"t","version":"2.1.0","manufacturer":"m",
            "serialNumber":"s","orderId":"o","orderUpdateId":0,"zoneSetId":"z","extra":{"a":1},
            "nodes":[{"nodeId":"n0","sequenceId":0,"released":true,"actions":[],
              "nodePosition":{"x":1.0,"y":2.0,"mapId":"m","allowedDeviationXY":0.2}}],
            "edges":[]}"#;
        let o: Order = serde_json::from_str(text).unwrap();
        let p = o.nodes[0].node_position.as_ref().unwrap();
        assert_eq!(p.allowed_deviation_xy, Some(0.2));
        let missing = text.replace(r#""actions":[],"#, "");
        let e = serde_json::from_str::<Order>(&missing).unwrap_err();
        assert!(e.to_string().contains("actions"), "{e}");
    }
}
