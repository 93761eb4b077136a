//! The VDA 5050 2.1 fleet adapter: the vehicle's interface to a master control over MQTT.
//!
//! [`core::Core`] is the whole protocol logic without I/O (orders, instant actions, state,
//! visualization, connection, factsheet), driven by the time and inputs; [`adapter`] is the
//! loop that wires it to the broker (rumqttc, [`session`]) and to the shared-memory topics
//! (iceoryx2): `PoseEstimate`, `Path`, `SafetyField` and `WheelCommand` in, `Goal` and
//! `InitialPose` out ([`handover`]). `main.rs` only reads the options and the configuration.
//! `docs/VDA5050.md` says which parts of the standard are implemented.
//!
//! Topics: `{interface_name}/v2/{manufacturer}/{serial_number}/{subtopic}` ([`topic`]).

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod adapter;
pub mod core;
pub mod handover;
pub mod messages;
pub mod session;

use agv_config::Config;
use agv_config::fleet::Fleet;
use serde_json::{Value, json};

pub use crate::core::{Channel, Core, Now, Output, Params, Publication};

/// The full MQTT topic of `channel` for the vehicle of `fleet`.
pub fn topic(fleet: &Fleet, channel: Channel) -> String {
    format!(
        "{}/v2/{}/{}/{}",
        fleet.interface_name,
        fleet.manufacturer,
        fleet.serial_number,
        channel.name()
    )
}

/// The core's parameters from the vehicle configuration and its `[fleet]` table.
/// `first_goal_id` should differ from the ids of an earlier run (e.g. from the wall clock).
pub fn params(config: &Config, fleet: &Fleet, first_goal_id: u32) -> Params {
    Params {
        manufacturer: fleet.manufacturer.clone(),
        serial_number: fleet.serial_number.clone(),
        map_id: fleet.map_id.clone(),
        state_interval_s: fleet.state_interval_s,
        visualization_interval_s: fleet.visualization_interval_s,
        default_deviation_xy_m: fleet.default_deviation_xy_m,
        goal_position_tolerance_m: config.controller.goal_position_tolerance_m,
        goal_heading_tolerance_rad: config.controller.goal_heading_tolerance_rad,
        first_goal_id: first_goal_id.max(1),
        factsheet: factsheet(config, fleet),
    }
}

/// The instant actions this vehicle knows, for the factsheet.
pub const INSTANT_ACTIONS: &[&str] = &[
    "cancelOrder",
    "startPause",
    "stopPause",
    "stateRequest",
    "factsheetRequest",
    "initPosition",
];

/// The factsheet (without its header) from the vehicle configuration.
///
/// `agvActions[].blockingTypes` is left out: the official 2.1.0 schema declares it an array
/// with a string `enum`, which no array satisfies (a validator rejects every value).
///
/// The vehicle configuration has no height and no load handling: `heightMax` is 0 (not
/// known) and there are no load sets. There is no battery monitor: the type description
/// says so (and `state.information` carries `batteryNotMonitored`).
pub fn factsheet(config: &Config, fleet: &Fleet) -> Value {
    let v = &config.vehicle;
    let speed_max = v.max_wheel_speed_rad_s * v.wheel_radius_m;
    let accel_max = v.max_wheel_accel_rad_s2 * v.wheel_radius_m;
    // The body rectangle around its centre, `axle_offset_m` behind the axle (the vehicle
    // frame's origin is the axle centre, x forward).
    let (hl, hw, c) = (v.length_m / 2.0, v.width_m / 2.0, -v.axle_offset_m);
    let actions: Vec<Value> = INSTANT_ACTIONS
        .iter()
        .map(|a| {
            let mut action = json!({
                "actionType": a,
                "actionScopes": ["INSTANT"],
            });
            if *a == "initPosition" {
                action["actionDescription"] = json!(
                    "sets the estimator's pose (it starts again there with an empty landmark map); FINISHED once its pose is within 0.1 m / 0.1 rad of the given one; not while an order is in progress"
                );
                action["actionParameters"] = json!([
                    {"key": "x", "valueDataType": "FLOAT", "isOptional": false},
                    {"key": "y", "valueDataType": "FLOAT", "isOptional": false},
                    {"key": "theta", "valueDataType": "FLOAT", "isOptional": false},
                    {"key": "mapId", "valueDataType": "STRING", "isOptional": false},
                    {"key": "lastNodeId", "valueDataType": "STRING", "isOptional": true},
                ]);
            }
            action
        })
        .collect();
    json!({
        "typeSpecification": {
            "seriesName": "agv-gateway",
            "seriesDescription": "differential-drive AGV: EKF-SLAM on an LMS151, D* Lite, backstepping control",
            "agvKinematic": "DIFF",
            "agvClass": "CARRIER",
            "maxLoadMass": 0.0,
            "localizationTypes": ["NATURAL", "REFLECTOR"],
            "navigationTypes": ["AUTONOMOUS"],
        },
        "physicalParameters": {
            "speedMin": 0.0,
            "speedMax": speed_max,
            "accelerationMax": accel_max,
            "decelerationMax": accel_max,
            "heightMax": 0.0,
            "width": v.width_m,
            "length": v.length_m,
        },
        "protocolLimits": {
            "maxStringLens": {},
            "maxArrayLens": {},
            "timing": {
                "minOrderInterval": 0.0,
                "minStateInterval": 0.0,
                "defaultStateInterval": fleet.state_interval_s,
                "visualizationInterval": fleet.visualization_interval_s,
            },
        },
        "protocolFeatures": {
            "optionalParameters": [
                {"parameter": "order.nodes.nodePosition.allowedDeviationXY", "support": "SUPPORTED"},
                {"parameter": "order.nodes.nodePosition.allowedDeviationTheta", "support": "SUPPORTED"},
                {"parameter": "order.nodes.nodePosition.theta", "support": "SUPPORTED"},
                {"parameter": "order.nodes.nodePosition", "support": "REQUIRED",
                 "description": "free navigation: every released node needs a position"},
            ],
            "agvActions": actions,
        },
        "agvGeometry": {
            "wheelDefinitions": [
                {"type": "DRIVE", "isActiveDriven": true, "isActiveSteered": false,
                 "position": {"x": 0.0, "y": -v.half_track_m, "theta": 0.0},
                 "diameter": 2.0 * v.wheel_radius_m, "width": 0.0,
                 "constraints": "right wheel"},
                {"type": "DRIVE", "isActiveDriven": true, "isActiveSteered": false,
                 "position": {"x": 0.0, "y": v.half_track_m, "theta": 0.0},
                 "diameter": 2.0 * v.wheel_radius_m, "width": 0.0,
                 "constraints": "left wheel"},
            ],
            "envelopes2d": [{
                "set": "body",
                "polygonPoints": [
                    {"x": c + hl, "y": -hw},
                    {"x": c + hl, "y": hw},
                    {"x": c - hl, "y": hw},
                    {"x": c - hl, "y": -hw},
                ],
                "description": "the body rectangle, vehicle frame (axle centre, x forward)",
            }],
        },
        "loadSpecification": {
            "loadPositions": [],
            "loadSets": [],
        },
        "vehicleConfig": {
            "versions": [{"key": "agv-fleet-adapter", "value": env!("CARGO_PKG_VERSION")}],
        },
    })
}
