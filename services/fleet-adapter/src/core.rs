//! The VDA 5050 logic, sans I/O: messages and samples in, publications and goals out.
//!
//! [`Core`] is driven by the caller with the time ([`Now`]) and one input at a time:
//! an MQTT payload on `order` or `instantActions`, a `PoseEstimate`, a `Path`, a
//! `WheelCommand`, a tick, the broker connection coming up. Each call returns an [`Output`]:
//! the MQTT publications to make and at most one [`Goal`] for the planner.
//!
//! # The order
//! A new order is accepted when no order is in progress (none, finished or cancelled), its
//! graph is consistent (sequence ids, edges joining consecutive nodes, the base before the
//! horizon, every released node placed on this vehicle's map) and its first node is where
//! the vehicle is (within the node's `allowedDeviationXY`, else
//! `fleet.default_deviation_xy_m`) or is the last node of the previous order. An update
//! (same `orderId`, higher `orderUpdateId`) must start at the last node of the current base;
//! it replaces the horizon and extends the base. A message with the current ids again is
//! ignored (the standard's duplicate). Anything else is rejected with an error in `state`
//! and the current order goes on untouched.
//!
//! Released nodes are driven one after the other: each becomes a [`Goal`] (free navigation:
//! the planner finds the way), its heading the node's `theta` or, without one, the direction
//! of the edge to it. A node is reached when the controller reports `GoalReached` for a plan
//! of that goal; a node that is not the last of the base and has an `allowedDeviationXY` is
//! also reached as soon as the vehicle is within it (it drives through). Reaching a node
//! removes it and the edge to it from `nodeStates`/`edgeStates` and sets `lastNodeId`; when
//! no node remains the order is finished. The planner giving up on a goal (`GoalFailed`)
//! stops the order's progress with a `noRouteError`.
//!
//! # Stopping
//! The vehicle is stopped (`cancelOrder`, `startPause`) by a cancel on the Goal topic
//! (`GoalCommand::Cancel`): the planner drops the goal in force and publishes an `Empty`
//! path, the controller goes Idle, can-driver ramps the wheels to rest. A `cancelOrder` is
//! `RUNNING` until the vehicle has been at rest for 0.5 s, then `FINISHED`.

use agv_ipc_types::{
    FieldReason, FieldState, Goal, InitialPose, Path, PathStatus, PoseEstimate, PoseStatus,
    SafetyField, TrackingState, WheelCommand,
};
use serde_json::Value;

use crate::messages::{self, *};

/// The vehicle's topics (VDA 5050 subtopics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `order`, master -> vehicle.
    Order,
    /// `instantActions`, master -> vehicle.
    InstantActions,
    /// `state`, vehicle -> master.
    State,
    /// `visualization`, vehicle -> master.
    Visualization,
    /// `connection`, vehicle -> master (retained; the last will).
    Connection,
    /// `factsheet`, vehicle -> master (retained).
    Factsheet,
}

impl Channel {
    /// The subtopic's name.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Order => "order",
            Channel::InstantActions => "instantActions",
            Channel::State => "state",
            Channel::Visualization => "visualization",
            Channel::Connection => "connection",
            Channel::Factsheet => "factsheet",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// One MQTT message to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Publication {
    /// Which topic.
    pub channel: Channel,
    /// JSON.
    pub payload: Vec<u8>,
    /// Retained on the broker.
    pub retain: bool,
    /// QoS 1 (else 0).
    pub qos1: bool,
}

/// What a call asks the caller to do.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Output {
    /// MQTT publications, in order.
    pub publish: Vec<Publication>,
    /// A goal for the planner (the header is the caller's to stamp).
    pub goal: Option<Goal>,
    /// A pose for the estimator (`initPosition`).
    pub initial_pose: Option<InitialPose>,
}

/// The time of a call: monotonic seconds for the logic, Unix milliseconds for the
/// timestamps of the messages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Now {
    /// Monotonic clock, s.
    pub mono_s: f64,
    /// Wall clock, ms since the Unix epoch (UTC).
    pub unix_ms: i64,
}

/// The fixed parameters of a [`Core`].
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// The vehicle's manufacturer.
    pub manufacturer: String,
    /// The vehicle's serial number.
    pub serial_number: String,
    /// The map the vehicle is on.
    pub map_id: String,
    /// Periodic state, s.
    pub state_interval_s: f64,
    /// Visualization period, s (0: none).
    pub visualization_interval_s: f64,
    /// On a node within this distance when the node gives no deviation, m.
    pub default_deviation_xy_m: f64,
    /// Goal tolerance where a node gives no deviation, m.
    pub goal_position_tolerance_m: f64,
    /// Goal heading tolerance where a node gives none, rad.
    pub goal_heading_tolerance_rad: f64,
    /// The first goal id to use (a new one per goal; chosen by the caller so that a restarted
    /// adapter does not reuse the planner's current one).
    pub first_goal_id: u32,
    /// The factsheet without its header (see [`crate::factsheet`]).
    pub factsheet: Value,
}

/// Below these speeds the vehicle counts as not driving.
const DRIVING_V_M_S: f64 = 0.01;
const DRIVING_OMEGA_RAD_S: f64 = 0.02;
/// Action states kept (the oldest finished ones are dropped beyond).
const MAX_ACTION_STATES: usize = 64;
/// Errors kept.
const MAX_ERRORS: usize = 16;
/// After a stop, the vehicle at rest this long counts as stopped (if the controller did not
/// report the stop goal reached first), s.
const REST_S: f64 = 0.5;
/// `initPosition` is FINISHED when the estimator's pose is this near the given one (m, rad)...
const INIT_XY_M: f64 = 0.1;
const INIT_THETA_RAD: f64 = 0.1;
/// ...and FAILED when it is not within this, s.
const INIT_TIMEOUT_S: f64 = 5.0;

#[derive(Debug, Clone, Copy, PartialEq)]
struct PoseSnap {
    x: f64,
    y: f64,
    theta: f64,
    v: f64,
    omega: f64,
    initialized: bool,
    score: f64,
    deviation_m: f64,
}

impl PoseSnap {
    fn driving(&self) -> bool {
        self.v.abs() > DRIVING_V_M_S || self.omega.abs() > DRIVING_OMEGA_RAD_S
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Target {
    node_id: String,
    goal: Goal,
    /// The first plan the planner made for this goal.
    first_plan: Option<u32>,
    /// Reached only when the controller says so (else also within `deviation_m`).
    exact: bool,
    deviation_m: f64,
    sent: bool,
}

#[derive(Debug, Clone, PartialEq)]
struct Stop {
    goal_id: u32,
    first_plan: Option<u32>,
    /// The cancelOrder waiting for the vehicle to rest.
    cancel_action: Option<String>,
    /// Since when the vehicle is at rest, s.
    rest_since: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
struct InitRun {
    action_id: String,
    x: f64,
    y: f64,
    theta: f64,
    since_s: f64,
}

/// Why an order was rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// The standard's error type.
    pub error_type: &'static str,
    /// What is wrong.
    pub description: String,
    /// What it refers to (key, value).
    pub references: Vec<(String, String)>,
}

fn reject(error_type: &'static str, description: String, references: &[(&str, &str)]) -> Rejection {
    Rejection {
        error_type,
        description,
        references: references
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
    }
}

/// What an accepted order message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrderKind {
    /// A new order.
    New,
    /// An update of the current one.
    Update,
    /// The current ids again: ignored.
    Duplicate,
}

/// Counters, for the process's summary line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Orders accepted (new and updates).
    pub orders_accepted: u64,
    /// Orders rejected.
    pub orders_rejected: u64,
    /// Instant actions received.
    pub instant_actions: u64,
    /// Nodes reached.
    pub nodes_reached: u64,
    /// Orders finished.
    pub orders_finished: u64,
    /// Goals sent.
    pub goals: u64,
    /// States published.
    pub states: u64,
}

/// The VDA 5050 vehicle side.
#[derive(Debug)]
pub struct Core {
    p: Params,
    header_ids: [u32; 6],
    order_id: String,
    order_update_id: u32,
    /// Nodes still to reach (base then horizon); the order is in progress while non-empty.
    nodes: Vec<Node>,
    /// Edges still to traverse.
    edges: Vec<Edge>,
    last_node_id: String,
    last_node_seq: u32,
    /// Position of the last node reached (for the heading of a node without theta).
    last_node_xy: Option<(f64, f64)>,
    actions: Vec<ActionState>,
    errors: Vec<ErrorEntry>,
    information: Vec<Information>,
    paused: bool,
    pose: Option<PoseSnap>,
    driving: bool,
    distance_since_last_node: f64,
    next_goal_id: u32,
    target: Option<Target>,
    stop: Option<Stop>,
    init: Option<InitRun>,
    field_violation: bool,
    next_init_id: u32,
    next_state_s: f64,
    next_vis_s: f64,
    stats: Stats,
}

impl Core {
    /// A vehicle with no order, at no known position yet.
    pub fn new(p: Params, now: Now) -> Self {
        let next_goal_id = p.first_goal_id;
        Self {
            next_state_s: now.mono_s,
            next_vis_s: now.mono_s,
            p,
            header_ids: [0; 6],
            order_id: String::new(),
            order_update_id: 0,
            nodes: Vec::new(),
            edges: Vec::new(),
            last_node_id: String::new(),
            last_node_seq: 0,
            last_node_xy: None,
            actions: Vec::new(),
            errors: Vec::new(),
            information: vec![Information {
                info_type: "batteryNotMonitored".into(),
                info_description:
                    "this vehicle has no battery monitor: batteryCharge is not a measurement".into(),
                info_level: "INFO",
            }],
            paused: false,
            pose: None,
            driving: false,
            distance_since_last_node: 0.0,
            next_goal_id,
            target: None,
            stop: None,
            init: None,
            field_violation: false,
            next_init_id: 1,
            stats: Stats::default(),
        }
    }

    /// The counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.p
    }

    /// True while an order has nodes left.
    pub fn order_in_progress(&self) -> bool {
        !self.nodes.is_empty()
    }

    fn header(&mut self, c: Channel, now: Now) -> Header<'_> {
        let id = self.header_ids[c.index()];
        self.header_ids[c.index()] = id.wrapping_add(1);
        Header {
            header_id: id,
            timestamp: messages::iso8601(now.unix_ms),
            version: messages::VERSION,
            manufacturer: &self.p.manufacturer,
            serial_number: &self.p.serial_number,
        }
    }

    fn connection(&mut self, now: Now, state: &'static str) -> Publication {
        let header = self.header(Channel::Connection, now);
        let msg = Connection {
            header,
            connection_state: state,
        };
        Publication {
            channel: Channel::Connection,
            payload: serde_json::to_vec(&msg).unwrap_or_default(),
            retain: true,
            qos1: true,
        }
    }

    /// The last will to register with the broker: `CONNECTIONBROKEN`, retained.
    pub fn last_will(&mut self, now: Now) -> Publication {
        self.connection(now, "CONNECTIONBROKEN")
    }

    /// The broker connection is up: `ONLINE`, the factsheet (retained) and the state.
    pub fn on_connected(&mut self, now: Now) -> Output {
        let mut out = Output::default();
        out.publish.push(self.connection(now, "ONLINE"));
        out.publish.push(self.factsheet(now));
        self.push_state(now, &mut out);
        out
    }

    /// A clean stop: `OFFLINE`, retained (publish it before disconnecting).
    pub fn on_stop(&mut self, now: Now) -> Publication {
        self.connection(now, "OFFLINE")
    }

    fn factsheet(&mut self, now: Now) -> Publication {
        let mut v = self.p.factsheet.clone();
        let header = serde_json::to_value(self.header(Channel::Factsheet, now));
        if let (Value::Object(m), Ok(Value::Object(h))) = (&mut v, header) {
            for (k, x) in h {
                m.insert(k, x);
            }
        }
        Publication {
            channel: Channel::Factsheet,
            payload: serde_json::to_vec(&v).unwrap_or_default(),
            retain: true,
            qos1: true,
        }
    }

    fn agv_position(&self) -> Option<AgvPosition<'_>> {
        self.pose.map(|p| AgvPosition {
            x: p.x,
            y: p.y,
            theta: p.theta,
            map_id: &self.p.map_id,
            position_initialized: p.initialized,
            localization_score: p.score,
            deviation_range: p.deviation_m,
        })
    }

    fn velocity(&self) -> Option<Velocity> {
        self.pose.map(|p| Velocity {
            vx: p.v,
            vy: 0.0,
            omega: p.omega,
        })
    }

    /// The state message now.
    pub fn state_payload(&mut self, now: Now) -> Vec<u8> {
        let id = self.header_ids[Channel::State.index()];
        self.header_ids[Channel::State.index()] = id.wrapping_add(1);
        let header = Header {
            header_id: id,
            timestamp: messages::iso8601(now.unix_ms),
            version: messages::VERSION,
            manufacturer: &self.p.manufacturer,
            serial_number: &self.p.serial_number,
        };
        let base_left = self.nodes.iter().any(|n| n.released);
        let msg = State {
            header,
            order_id: &self.order_id,
            order_update_id: self.order_update_id,
            last_node_id: &self.last_node_id,
            last_node_sequence_id: self.last_node_seq,
            node_states: self
                .nodes
                .iter()
                .map(|n| NodeState {
                    node_id: n.node_id.clone(),
                    sequence_id: n.sequence_id,
                    released: n.released,
                    node_position: n.node_position.as_ref().map(|p| NodeStatePosition {
                        x: p.x,
                        y: p.y,
                        theta: p.theta,
                        map_id: p.map_id.clone(),
                    }),
                })
                .collect(),
            edge_states: self
                .edges
                .iter()
                .map(|e| EdgeState {
                    edge_id: e.edge_id.clone(),
                    sequence_id: e.sequence_id,
                    released: e.released,
                })
                .collect(),
            driving: self.driving,
            paused: self.paused,
            new_base_request: !self.nodes.is_empty() && !base_left,
            distance_since_last_node: self.pose.map(|_| self.distance_since_last_node),
            operating_mode: "AUTOMATIC",
            agv_position: self.agv_position(),
            velocity: self.velocity(),
            loads: Vec::new(),
            action_states: &self.actions,
            battery_state: BatteryState {
                battery_charge: 0.0,
                charging: false,
            },
            errors: &self.errors,
            information: &self.information,
            safety_state: SafetyState {
                e_stop: "NONE",
                field_violation: self.field_violation,
            },
        };
        serde_json::to_vec(&msg).unwrap_or_default()
    }

    fn push_state(&mut self, now: Now, out: &mut Output) {
        let payload = self.state_payload(now);
        out.publish.push(Publication {
            channel: Channel::State,
            payload,
            retain: false,
            qos1: false,
        });
        self.stats.states += 1;
        self.next_state_s = now.mono_s + self.p.state_interval_s;
    }

    /// The periodic messages: state every `state_interval_s`, visualization every
    /// `visualization_interval_s` once a pose is known.
    pub fn on_tick(&mut self, now: Now) -> Output {
        let mut out = Output::default();
        if now.mono_s >= self.next_state_s {
            self.push_state(now, &mut out);
        }
        if self.p.visualization_interval_s > 0.0 && now.mono_s >= self.next_vis_s {
            self.next_vis_s = (self.next_vis_s + self.p.visualization_interval_s)
                .max(now.mono_s + self.p.visualization_interval_s * 0.5);
            if self.pose.is_some() {
                let id = self.header_ids[Channel::Visualization.index()];
                self.header_ids[Channel::Visualization.index()] = id.wrapping_add(1);
                let msg = Visualization {
                    header: Header {
                        header_id: id,
                        timestamp: messages::iso8601(now.unix_ms),
                        version: messages::VERSION,
                        manufacturer: &self.p.manufacturer,
                        serial_number: &self.p.serial_number,
                    },
                    agv_position: self.agv_position(),
                    velocity: self.velocity(),
                };
                out.publish.push(Publication {
                    channel: Channel::Visualization,
                    payload: serde_json::to_vec(&msg).unwrap_or_default(),
                    retain: false,
                    qos1: false,
                });
            }
        }
        out
    }

    fn add_error(
        &mut self,
        error_type: &str,
        level: &'static str,
        description: String,
        refs: Vec<(String, String)>,
    ) {
        if self.errors.len() >= MAX_ERRORS {
            self.errors.remove(0);
        }
        self.errors.push(ErrorEntry {
            error_type: error_type.to_string(),
            error_references: refs
                .into_iter()
                .map(|(k, v)| Reference {
                    reference_key: k,
                    reference_value: v,
                })
                .collect(),
            error_description: description,
            error_level: level,
        });
    }

    fn set_action(&mut self, id: &str, kind: &str, status: ActionStatus, result: Option<String>) {
        if let Some(a) = self.actions.iter_mut().find(|a| a.action_id == id) {
            a.action_status = status;
            if result.is_some() {
                a.result_description = result;
            }
            return;
        }
        if self.actions.len() >= MAX_ACTION_STATES {
            let done = self.actions.iter().position(|a| {
                matches!(
                    a.action_status,
                    ActionStatus::Finished | ActionStatus::Failed
                )
            });
            self.actions.remove(done.unwrap_or(0));
        }
        self.actions.push(ActionState {
            action_id: id.to_string(),
            action_type: kind.to_string(),
            action_status: status,
            result_description: result,
        });
    }

    /// The status of the action `id`, if it is in the state.
    pub fn action_status(&self, id: &str) -> Option<ActionStatus> {
        self.actions
            .iter()
            .find(|a| a.action_id == id)
            .map(|a| a.action_status)
    }

    fn new_goal(&mut self, x: f64, y: f64, theta: f64, tol_m: f64, tol_rad: f64) -> Goal {
        let id = self.next_goal_id;
        self.next_goal_id = self.next_goal_id.wrapping_add(1).max(1);
        self.stats.goals += 1;
        Goal {
            x,
            y,
            theta,
            position_tolerance_m: tol_m,
            heading_tolerance_rad: tol_rad,
            goal_id: id,
            ..Goal::default()
        }
    }

    /// A `PoseEstimate`: position for the state, node reached by deviation, the vehicle at
    /// rest after a stop.
    pub fn on_pose(&mut self, now: Now, pose: &PoseEstimate) -> Output {
        let mut out = Output::default();
        let status = pose.status();
        // Lost: the estimator does not trust its pose; Initialising / Diverged: none.
        let initialized = matches!(
            status,
            Some(PoseStatus::Tracking | PoseStatus::DeadReckoning | PoseStatus::Degraded)
        );
        let c = &pose.covariance;
        // Largest eigenvalue of the x-y block.
        let (a, b, d) = (c[0], c[1], c[4]);
        let l = 0.5 * (a + d) + (0.25 * (a - d) * (a - d) + b * b).sqrt();
        let sigma = if l.is_finite() && l >= 0.0 {
            l.sqrt()
        } else {
            f64::INFINITY
        };
        let score = match status {
            Some(PoseStatus::Tracking) => (1.0 - sigma / 0.1).clamp(0.0, 1.0),
            Some(PoseStatus::DeadReckoning | PoseStatus::Degraded) => {
                0.5 * (1.0 - sigma / 0.1).clamp(0.0, 1.0)
            }
            _ => 0.0,
        };
        let snap = PoseSnap {
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            v: pose.v,
            omega: pose.omega,
            initialized,
            score,
            deviation_m: if sigma.is_finite() { 2.0 * sigma } else { 0.0 },
        };
        if let Some(prev) = self.pose {
            self.distance_since_last_node += (snap.x - prev.x).hypot(snap.y - prev.y);
        }
        self.pose = Some(snap);
        let mut event = false;
        let driving = snap.driving();
        if driving != self.driving {
            self.driving = driving;
            event = true;
        }
        if let Some(i) = &self.init {
            let dtheta = (snap.theta - i.theta)
                .sin()
                .atan2((snap.theta - i.theta).cos());
            let reached = initialized
                && (snap.x - i.x).hypot(snap.y - i.y) <= INIT_XY_M
                && dtheta.abs() <= INIT_THETA_RAD;
            let late = now.mono_s - i.since_s > INIT_TIMEOUT_S;
            let id = if reached || late {
                i.action_id.clone()
            } else {
                String::new()
            };
            if reached {
                self.init = None;
                self.set_action(
                    &id,
                    "initPosition",
                    ActionStatus::Finished,
                    Some("the estimator is at the given pose".into()),
                );
                event = true;
            } else if late {
                self.init = None;
                self.set_action(
                    &id,
                    "initPosition",
                    ActionStatus::Failed,
                    Some(format!(
                        "the estimator did not take the pose within {INIT_TIMEOUT_S} s"
                    )),
                );
                self.add_error(
                    "initPositionFailed",
                    "WARNING",
                    format!("initPosition: the estimator's pose did not come within {INIT_XY_M} m of the given one in {INIT_TIMEOUT_S} s"),
                    vec![("actionId".into(), id)],
                );
                event = true;
            }
        }
        if let Some(s) = self.stop.as_mut() {
            if driving {
                s.rest_since = None;
            } else if s.cancel_action.is_some()
                && now.mono_s - *s.rest_since.get_or_insert(now.mono_s) >= REST_S
            {
                event |= self.stop_done();
            }
        }
        if let Some(t) = &self.target
            && !t.exact
            && t.sent
            && (snap.x - t.goal.x).hypot(snap.y - t.goal.y) <= t.deviation_m
        {
            self.node_reached(now, &mut out);
            event = true;
        }
        if event {
            self.push_state(now, &mut out);
        }
        out
    }

    /// A `SafetyField` from can-driver: `safetyState.fieldViolation` while a beam is in the
    /// protective field (a stop for a stale scan is no field violation).
    pub fn on_safety(&mut self, now: Now, field: &SafetyField) -> Output {
        let mut out = Output::default();
        let violated = field.state == FieldState::ProtectiveStop.code()
            && field.reason == FieldReason::BeamInProtectiveField.code();
        if violated != self.field_violation {
            self.field_violation = violated;
            self.push_state(now, &mut out);
        }
        out
    }

    /// The vehicle is at rest after a stop: a waiting cancelOrder is finished.
    fn stop_done(&mut self) -> bool {
        let Some(s) = self.stop.as_mut() else {
            return false;
        };
        let Some(id) = s.cancel_action.take() else {
            return false;
        };
        self.set_action(
            &id,
            "cancelOrder",
            ActionStatus::Finished,
            Some("stopped, order cancelled".into()),
        );
        true
    }

    /// A `Path` from the planner: which plans belong to the goal in force; the planner giving
    /// up on it.
    pub fn on_path(&mut self, now: Now, path: &Path) -> Output {
        let mut out = Output::default();
        if let Some(s) = self.stop.as_mut()
            && s.goal_id == path.goal_id
        {
            s.first_plan.get_or_insert(path.plan_id);
        }
        let Some(t) = self.target.as_mut() else {
            return out;
        };
        if t.goal.goal_id != path.goal_id || !t.sent {
            return out;
        }
        t.first_plan.get_or_insert(path.plan_id);
        if path.status() == Some(PathStatus::GoalFailed) {
            let node = t.node_id.clone();
            self.target = None;
            self.add_error(
                "noRouteError",
                "WARNING",
                format!("the planner found no way to node {node} and gave up on it; the order waits (cancel it or send a new one)"),
                vec![
                    ("nodeId".into(), node),
                    ("orderId".into(), self.order_id.clone()),
                ],
            );
            self.push_state(now, &mut out);
        }
        out
    }

    /// A `WheelCommand` from the controller: `GoalReached` for a plan of the goal in force
    /// reaches its node.
    pub fn on_command(&mut self, now: Now, cmd: &WheelCommand) -> Output {
        let mut out = Output::default();
        if cmd.tracking() != Some(TrackingState::GoalReached) {
            return out;
        }
        if self
            .stop
            .as_ref()
            .is_some_and(|s| s.first_plan.is_some_and(|p| cmd.plan_id >= p))
            && self.stop_done()
        {
            self.push_state(now, &mut out);
        }
        let reached = self
            .target
            .as_ref()
            .is_some_and(|t| t.sent && t.first_plan.is_some_and(|p| cmd.plan_id >= p));
        if reached {
            self.node_reached(now, &mut out);
            self.push_state(now, &mut out);
        }
        out
    }

    /// The first remaining node is reached: it becomes the last node, it and the edge to it
    /// leave the state, and the next released node is driven to.
    fn node_reached(&mut self, now: Now, out: &mut Output) {
        self.target = None;
        if self.nodes.is_empty() {
            return;
        }
        let n = self.nodes.remove(0);
        self.edges.retain(|e| e.sequence_id > n.sequence_id);
        self.last_node_id = n.node_id;
        self.last_node_seq = n.sequence_id;
        self.last_node_xy = n.node_position.as_ref().map(|p| (p.x, p.y));
        self.distance_since_last_node = 0.0;
        self.stats.nodes_reached += 1;
        // The noRouteError of a node is over once the vehicle goes on.
        self.errors.retain(|e| e.error_type != "noRouteError");
        if self.nodes.is_empty() {
            self.stats.orders_finished += 1;
        }
        self.drive_next(now, out);
    }

    /// Makes the first remaining node the target if it is released.
    fn drive_next(&mut self, _now: Now, out: &mut Output) {
        if self.target.is_some() {
            return;
        }
        let Some(n) = self.nodes.first() else { return };
        if !n.released {
            return;
        }
        let Some(p) = n.node_position.clone() else {
            return;
        };
        let from = self.last_node_xy.or_else(|| self.pose.map(|q| (q.x, q.y)));
        let theta = p.theta.unwrap_or_else(|| match from {
            Some((x0, y0)) if (p.x - x0).hypot(p.y - y0) > 1e-3 => (p.y - y0).atan2(p.x - x0),
            _ => self.pose.map_or(0.0, |q| q.theta),
        });
        let last_of_base = !self.nodes.get(1).is_some_and(|m| m.released);
        let deviation = p.allowed_deviation_xy.filter(|d| *d > 0.0);
        let node_id = n.node_id.clone();
        let goal = self.new_goal(
            p.x,
            p.y,
            theta,
            deviation.unwrap_or(self.p.goal_position_tolerance_m),
            p.allowed_deviation_theta
                .filter(|d| *d > 0.0)
                .unwrap_or(self.p.goal_heading_tolerance_rad),
        );
        self.target = Some(Target {
            node_id,
            goal,
            first_plan: None,
            exact: last_of_base || deviation.is_none(),
            deviation_m: deviation.unwrap_or(0.0),
            sent: false,
        });
        self.send_target(out);
    }

    fn send_target(&mut self, out: &mut Output) {
        if self.paused {
            return;
        }
        if let Some(t) = self.target.as_mut() {
            t.sent = true;
            out.goal = Some(t.goal);
        }
    }

    /// Stops the vehicle where it is: a cancel of the goal in force (the planner publishes
    /// an `Empty` path, the controller goes Idle).
    /// Returns whether the vehicle's rest can be watched (a pose is known); without one a
    /// waiting `cancel_action` is not kept.
    fn stop_vehicle(&mut self, cancel_action: Option<String>, out: &mut Output) -> bool {
        let id = self.new_goal(0.0, 0.0, 0.0, 0.0, 0.0).goal_id;
        let goal = Goal::cancel(id);
        let watched = self.pose.is_some();
        self.stop = Some(Stop {
            goal_id: goal.goal_id,
            first_plan: None,
            cancel_action: cancel_action.filter(|_| watched),
            rest_since: None,
        });
        out.goal = Some(goal);
        watched
    }

    /// At start-up the controller is following a path this core did not ask for: an order of
    /// an earlier run of the adapter (it died), whose state is lost. The vehicle is stopped
    /// and the state says why, so that the master does not see a vehicle without an order
    /// driving somewhere.
    pub fn on_foreign_goal_at_start(&mut self, now: Now) -> Output {
        let mut out = Output::default();
        self.stop_vehicle(None, &mut out);
        self.add_error(
            "orderLost",
            "WARNING",
            "the fleet adapter started while the vehicle drove to a goal it did not give (an order of its previous run): stopped".into(),
            Vec::new(),
        );
        self.push_state(now, &mut out);
        out
    }

    /// An `order` payload.
    pub fn on_order(&mut self, now: Now, payload: &[u8]) -> Output {
        let mut out = Output::default();
        let order = match parse::<Order>(payload) {
            Ok(o) => o,
            Err(e) => {
                self.rejected(
                    now,
                    &mut out,
                    reject(
                        "validationError",
                        format!("order: {e}"),
                        &[("topic", "order")],
                    ),
                );
                return out;
            }
        };
        match self.check_order(&order) {
            Err(r) => self.rejected(now, &mut out, r),
            Ok(OrderKind::Duplicate) => {}
            Ok(kind) => {
                self.accept(now, order, kind, &mut out);
                self.push_state(now, &mut out);
            }
        }
        out
    }

    fn rejected(&mut self, now: Now, out: &mut Output, r: Rejection) {
        self.stats.orders_rejected += 1;
        self.add_error(r.error_type, "WARNING", r.description, r.references);
        self.push_state(now, out);
    }

    /// Checks an order against the standard's rules and the vehicle's situation; says what it
    /// is if acceptable.
    pub fn check_order(&self, o: &Order) -> Result<OrderKind, Rejection> {
        let oid = o.order_id.as_str();
        let refs = [("orderId", oid)];
        if o.manufacturer != self.p.manufacturer || o.serial_number != self.p.serial_number {
            return Err(reject(
                "validationError",
                format!(
                    "order for {}/{}, this vehicle is {}/{}",
                    o.manufacturer, o.serial_number, self.p.manufacturer, self.p.serial_number
                ),
                &refs,
            ));
        }
        if !o.version.starts_with("2.") {
            return Err(reject(
                "validationError",
                format!("order version {:?}: this vehicle speaks 2.x", o.version),
                &refs,
            ));
        }
        // The ids first: a duplicate or an older update is judged before the graph.
        let same = !self.order_id.is_empty() && o.order_id == self.order_id;
        if same {
            if o.order_update_id == self.order_update_id {
                return Ok(OrderKind::Duplicate);
            }
            if o.order_update_id < self.order_update_id {
                return Err(reject(
                    "orderUpdateError",
                    format!(
                        "orderUpdateId {} is older than the current {}",
                        o.order_update_id, self.order_update_id
                    ),
                    &[
                        ("orderId", oid),
                        ("orderUpdateId", &o.order_update_id.to_string()),
                    ],
                ));
            }
        }
        check_graph(o, &self.p.map_id)?;
        let first = &o.nodes[0];
        if same {
            // An update starts at the last node of the current base (not yet reached, or the
            // last one reached).
            let base_end = self
                .nodes
                .iter()
                .rev()
                .find(|n| n.released)
                .map(|n| (n.node_id.as_str(), n.sequence_id))
                .unwrap_or((self.last_node_id.as_str(), self.last_node_seq));
            if (first.node_id.as_str(), first.sequence_id) != base_end {
                return Err(reject(
                    "orderUpdateError",
                    format!(
                        "the update starts at node {} (sequence {}), the current base ends at {} (sequence {})",
                        first.node_id, first.sequence_id, base_end.0, base_end.1
                    ),
                    &[("orderId", oid), ("nodeId", &first.node_id)],
                ));
            }
            return Ok(OrderKind::Update);
        }
        if self.order_in_progress() {
            return Err(reject(
                "orderUpdateError",
                format!(
                    "a new order ({}) while order {} is in progress: cancel it first",
                    o.order_id, self.order_id
                ),
                &[("orderId", oid)],
            ));
        }
        let Some(pose) = self.pose.filter(|p| p.initialized) else {
            return Err(reject(
                "noRouteError",
                "the vehicle has no position (the estimator is not initialised)".into(),
                &[("orderId", oid), ("nodeId", &first.node_id)],
            ));
        };
        let at_last = !self.last_node_id.is_empty() && first.node_id == self.last_node_id;
        let p = first.node_position.as_ref();
        let allowed = p
            .and_then(|p| p.allowed_deviation_xy)
            .filter(|d| *d > 0.0)
            .unwrap_or(self.p.default_deviation_xy_m);
        let dist = p.map(|p| (p.x - pose.x).hypot(p.y - pose.y));
        if !at_last && !dist.is_some_and(|d| d <= allowed) {
            return Err(reject(
                "noRouteError",
                format!(
                    "the first node {} is {} from the vehicle at ({:.2}, {:.2}), allowed {allowed:.2} m",
                    first.node_id,
                    dist.map_or("unplaced".to_string(), |d| format!("{d:.2} m")),
                    pose.x,
                    pose.y
                ),
                &[("orderId", oid), ("nodeId", &first.node_id)],
            ));
        }
        Ok(OrderKind::New)
    }

    fn accept(&mut self, now: Now, o: Order, kind: OrderKind, out: &mut Output) {
        self.stats.orders_accepted += 1;
        // Errors about earlier orders are over.
        self.errors.clear();
        let mut nodes = o.nodes.into_iter();
        let first = nodes.next();
        match kind {
            OrderKind::New => {
                self.order_id = o.order_id;
                self.order_update_id = o.order_update_id;
                self.actions.retain(|a| {
                    !matches!(
                        a.action_status,
                        ActionStatus::Finished | ActionStatus::Failed
                    )
                });
                self.nodes = first.into_iter().chain(nodes).collect();
                self.edges = o.edges;
                for a in self
                    .nodes
                    .iter()
                    .flat_map(|n| n.actions.iter())
                    .chain(self.edges.iter().flat_map(|e| e.actions.iter()))
                    .cloned()
                    .collect::<Vec<_>>()
                {
                    self.set_action(
                        &a.action_id,
                        &a.action_type,
                        ActionStatus::Failed,
                        Some("node and edge actions are not supported by this vehicle".into()),
                    );
                }
                // The vehicle is on the first node: reached now.
                self.target = None;
                self.stop = None;
                self.node_reached(now, out);
            }
            OrderKind::Update => {
                self.order_update_id = o.order_update_id;
                // The horizon is replaced; the first node of the update is the current base's
                // end (kept as it is).
                self.nodes.retain(|n| n.released);
                self.edges.retain(|e| e.released);
                let stitch = first.map_or(0, |n| n.sequence_id);
                for a in nodes
                    .clone()
                    .flat_map(|n| n.actions)
                    .chain(o.edges.iter().flat_map(|e| e.actions.clone()))
                {
                    self.set_action(
                        &a.action_id,
                        &a.action_type,
                        ActionStatus::Failed,
                        Some("node and edge actions are not supported by this vehicle".into()),
                    );
                }
                self.nodes.extend(nodes);
                self.edges
                    .extend(o.edges.into_iter().filter(|e| e.sequence_id > stitch));
                if self.nodes.is_empty() {
                    // Nothing beyond the node already reached.
                    return;
                }
                self.drive_next(now, out);
            }
            OrderKind::Duplicate => {}
        }
    }

    /// An `instantActions` payload.
    pub fn on_instant_actions(&mut self, now: Now, payload: &[u8]) -> Output {
        let mut out = Output::default();
        let msg = match parse::<InstantActions>(payload) {
            Ok(m) => m,
            Err(e) => {
                self.add_error(
                    "validationError",
                    "WARNING",
                    format!("instantActions: {e}"),
                    vec![("topic".into(), "instantActions".into())],
                );
                self.push_state(now, &mut out);
                return out;
            }
        };
        if msg.manufacturer != self.p.manufacturer || msg.serial_number != self.p.serial_number {
            self.add_error(
                "validationError",
                "WARNING",
                format!(
                    "instantActions for {}/{}, this vehicle is {}/{}",
                    msg.manufacturer, msg.serial_number, self.p.manufacturer, self.p.serial_number
                ),
                vec![("topic".into(), "instantActions".into())],
            );
            self.push_state(now, &mut out);
            return out;
        }
        for a in &msg.actions {
            self.stats.instant_actions += 1;
            if self.actions.iter().any(|s| s.action_id == a.action_id) {
                continue;
            }
            self.instant_action(now, a, &mut out);
        }
        self.push_state(now, &mut out);
        out
    }

    fn instant_action(&mut self, now: Now, a: &Action, out: &mut Output) {
        let id = a.action_id.as_str();
        let kind = a.action_type.as_str();
        let done = |s: &mut Self, r: &str| {
            s.set_action(id, kind, ActionStatus::Finished, Some(r.to_string()))
        };
        match kind {
            "cancelOrder" => {
                if !self.order_in_progress() {
                    self.set_action(
                        id,
                        kind,
                        ActionStatus::Failed,
                        Some("no order to cancel".into()),
                    );
                    self.add_error(
                        "noOrderToCancel",
                        "WARNING",
                        "cancelOrder without an order in progress".into(),
                        vec![("actionId".into(), id.into())],
                    );
                    return;
                }
                // Actions of the order that did not end: failed.
                for s in &mut self.actions {
                    if matches!(
                        s.action_status,
                        ActionStatus::Waiting | ActionStatus::Running | ActionStatus::Initializing
                    ) {
                        s.action_status = ActionStatus::Failed;
                        s.result_description = Some("order cancelled".into());
                    }
                }
                self.nodes.clear();
                self.edges.clear();
                self.target = None;
                self.errors.retain(|e| e.error_type != "noRouteError");
                // RUNNING until at rest (for REST_S, or the stop goal reached): even a vehicle
                // at rest this instant may be between two motions.
                if self.stop_vehicle(Some(id.to_string()), out) {
                    self.set_action(id, kind, ActionStatus::Running, None);
                } else {
                    done(
                        self,
                        "order cancelled (no pose: its rest cannot be watched)",
                    );
                }
            }
            "startPause" => {
                if !self.paused {
                    self.paused = true;
                    if let Some(t) = self.target.as_mut() {
                        t.sent = false;
                        t.first_plan = None;
                    }
                    self.stop_vehicle(None, out);
                }
                done(self, "paused");
            }
            "stopPause" => {
                if self.paused {
                    self.paused = false;
                    self.stop = None;
                    if let Some(t) = self.target.as_ref() {
                        // Again, under a new id (the planner holds the stop goal).
                        let g = t.goal;
                        let goal = self.new_goal(
                            g.x,
                            g.y,
                            g.theta,
                            g.position_tolerance_m,
                            g.heading_tolerance_rad,
                        );
                        if let Some(t) = self.target.as_mut() {
                            t.goal = goal;
                        }
                        self.send_target(out);
                    } else {
                        self.drive_next(now, out);
                    }
                }
                done(self, "resumed");
            }
            "stateRequest" => done(self, "state sent"),
            "factsheetRequest" => {
                let f = self.factsheet(now);
                out.publish.push(f);
                done(self, "factsheet sent");
            }
            "initPosition" => self.init_position(now, a, out),
            other => {
                self.set_action(
                    id,
                    kind,
                    ActionStatus::Failed,
                    Some(format!("unknown action type {other:?}")),
                );
                self.add_error(
                    "actionNotSupported",
                    "WARNING",
                    format!("instant action {other:?} is not supported by this vehicle"),
                    vec![
                        ("actionId".into(), id.into()),
                        ("actionType".into(), kind.into()),
                    ],
                );
            }
        }
    }
}

impl Core {
    /// `initPosition`: x, y, theta, mapId, lastNodeId; the pose goes to the estimator.
    fn init_position(&mut self, now: Now, a: &Action, out: &mut Output) {
        let id = a.action_id.as_str();
        let fail = |s: &mut Self, why: String| {
            s.set_action(id, "initPosition", ActionStatus::Failed, Some(why.clone()));
            s.add_error(
                "validationError",
                "WARNING",
                format!("initPosition: {why}"),
                vec![("actionId".into(), id.into())],
            );
        };
        if self.order_in_progress() {
            return fail(self, "an order is in progress (cancel it first)".into());
        }
        let num = |k: &str| {
            a.parameter(k)
                .and_then(serde_json::Value::as_f64)
                .filter(|v| v.is_finite())
        };
        let (Some(x), Some(y), Some(theta)) = (num("x"), num("y"), num("theta")) else {
            return fail(
                self,
                "the parameters x, y and theta (numbers) are required".into(),
            );
        };
        let map = a.parameter("mapId").and_then(serde_json::Value::as_str);
        if map != Some(self.p.map_id.as_str()) {
            return fail(
                self,
                format!("mapId {map:?}: the vehicle is on {:?}", self.p.map_id),
            );
        }
        if let Some(node) = a
            .parameter("lastNodeId")
            .and_then(serde_json::Value::as_str)
        {
            self.last_node_id = node.to_string();
            self.last_node_seq = 0;
            self.last_node_xy = Some((x, y));
        }
        let pose_id = self.next_init_id;
        self.next_init_id = self.next_init_id.wrapping_add(1).max(1);
        out.initial_pose = Some(InitialPose {
            x,
            y,
            theta,
            pose_id,
            ..InitialPose::default()
        });
        self.init = Some(InitRun {
            action_id: id.to_string(),
            x,
            y,
            theta,
            since_s: now.mono_s,
        });
        self.set_action(id, "initPosition", ActionStatus::Running, None);
    }
}

/// Parses JSON into `T`, the error naming the field path.
fn parse<T: serde::de::DeserializeOwned>(payload: &[u8]) -> Result<T, String> {
    let mut de = serde_json::Deserializer::from_slice(payload);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if path == "." || path.is_empty() {
            inner.to_string()
        } else {
            format!("{path}: {inner}")
        }
    })
}

/// The graph rules of an order (the standard's and this vehicle's).
fn check_graph(o: &Order, map_id: &str) -> Result<(), Rejection> {
    let oid = o.order_id.as_str();
    let bad = |d: String, k: &str, v: &str| {
        Err(reject("validationError", d, &[("orderId", oid), (k, v)]))
    };
    if o.order_id.is_empty() {
        return bad("orderId is empty".into(), "topic", "order");
    }
    if o.nodes.is_empty() {
        return bad("an order needs at least one node".into(), "topic", "order");
    }
    if o.edges.len() + 1 != o.nodes.len() {
        return bad(
            format!(
                "{} nodes need {} edges, the order has {}",
                o.nodes.len(),
                o.nodes.len() - 1,
                o.edges.len()
            ),
            "topic",
            "order",
        );
    }
    let mut horizon = false;
    for (i, n) in o.nodes.iter().enumerate() {
        if n.sequence_id % 2 != 0 {
            return bad(
                format!(
                    "node {}: sequenceId {} is odd (nodes are even)",
                    n.node_id, n.sequence_id
                ),
                "nodeId",
                &n.node_id,
            );
        }
        if i > 0 && n.sequence_id != o.nodes[i - 1].sequence_id + 2 {
            return bad(
                format!(
                    "node {}: sequenceId {} does not follow {}",
                    n.node_id,
                    n.sequence_id,
                    o.nodes[i - 1].sequence_id
                ),
                "nodeId",
                &n.node_id,
            );
        }
        if n.released && horizon {
            return bad(
                format!("node {} is released after an unreleased node", n.node_id),
                "nodeId",
                &n.node_id,
            );
        }
        horizon |= !n.released;
        if n.released {
            let Some(p) = &n.node_position else {
                return bad(
                    format!(
                        "node {}: no nodePosition (this vehicle navigates freely to positions)",
                        n.node_id
                    ),
                    "nodeId",
                    &n.node_id,
                );
            };
            if p.map_id != map_id {
                return bad(
                    format!(
                        "node {}: mapId {:?}, the vehicle is on {map_id:?}",
                        n.node_id, p.map_id
                    ),
                    "nodeId",
                    &n.node_id,
                );
            }
            if !(p.x.is_finite() && p.y.is_finite() && p.theta.is_none_or(f64::is_finite)) {
                return bad(
                    format!("node {}: position not finite", n.node_id),
                    "nodeId",
                    &n.node_id,
                );
            }
        }
        for a in &n.actions {
            check_blocking(a, oid)?;
        }
    }
    if !o.nodes[0].released {
        return bad(
            format!("the first node {} is not released", o.nodes[0].node_id),
            "nodeId",
            &o.nodes[0].node_id,
        );
    }
    for (i, e) in o.edges.iter().enumerate() {
        let (a, b) = (&o.nodes[i], &o.nodes[i + 1]);
        if e.sequence_id != a.sequence_id + 1 {
            return bad(
                format!(
                    "edge {}: sequenceId {} is not between its nodes' {} and {}",
                    e.edge_id, e.sequence_id, a.sequence_id, b.sequence_id
                ),
                "edgeId",
                &e.edge_id,
            );
        }
        if e.start_node_id != a.node_id || e.end_node_id != b.node_id {
            return bad(
                format!(
                    "edge {}: joins {} -> {}, the nodes around it are {} -> {}",
                    e.edge_id, e.start_node_id, e.end_node_id, a.node_id, b.node_id
                ),
                "edgeId",
                &e.edge_id,
            );
        }
        if e.released != b.released {
            return bad(
                format!("edge {}: released must equal its end node's", e.edge_id),
                "edgeId",
                &e.edge_id,
            );
        }
        for a in &e.actions {
            check_blocking(a, oid)?;
        }
    }
    Ok(())
}

fn check_blocking(a: &Action, oid: &str) -> Result<(), Rejection> {
    if matches!(a.blocking_type.as_str(), "NONE" | "SOFT" | "HARD") {
        Ok(())
    } else {
        Err(reject(
            "validationError",
            format!(
                "action {}: blockingType {:?} is not NONE, SOFT or HARD",
                a.action_id, a.blocking_type
            ),
            &[("orderId", oid), ("actionId", &a.action_id)],
        ))
    }
}
