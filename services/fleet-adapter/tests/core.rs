//! The VDA 5050 core in simulated time: orders (accepted, driven node by node, updated,
//! rejected without touching the current one), instant actions, the state and the periodic
//! messages. The vehicle is played by the test: it answers each Goal with a Path of that
//! goal and, when it "arrives", a WheelCommand GoalReached and a PoseEstimate at the goal.

use agv_fleet_adapter::core::{Channel, Core, Now, Output, Params};
use agv_fleet_adapter::messages::ActionStatus;
use agv_ipc_types::{
    Goal, GoalCommand, Path, PathStatus, PoseEstimate, PoseStatus, TrackingState, WheelCommand,
};
use serde_json::{Value, json};

fn params() -> Params {
    Params {
        manufacturer: "agv-gateway".into(),
        serial_number: "sim-1".into(),
        map_id: "paper-hall".into(),
        state_interval_s: 1.0,
        visualization_interval_s: 0.1,
        default_deviation_xy_m: 0.5,
        goal_position_tolerance_m: 0.03,
        goal_heading_tolerance_rad: 0.05,
        first_goal_id: 100,
        factsheet: json!({"typeSpecification": {}}),
    }
}

/// The test's vehicle and clock around a core.
struct Sim {
    core: Core,
    t: f64,
    x: f64,
    y: f64,
    theta: f64,
    plan: u32,
    /// Every publication, in order.
    log: Vec<(Channel, Value)>,
    goals: Vec<Goal>,
}

impl Sim {
    fn new() -> Self {
        let mut s = Sim {
            core: Core::new(params(), now(0.0)),
            t: 0.0,
            x: 1.65,
            y: -2.0,
            theta: 0.0,
            plan: 0,
            log: Vec::new(),
            goals: Vec::new(),
        };
        let out = s.core.on_connected(s.now());
        s.take(out);
        s.pose(0.0);
        s
    }

    fn now(&self) -> Now {
        now(self.t)
    }

    fn take(&mut self, out: Output) {
        for p in out.publish {
            let v: Value = serde_json::from_slice(&p.payload).expect("every payload is JSON");
            self.log.push((p.channel, v));
        }
        if let Some(g) = out.goal {
            self.goals.push(g);
        }
    }

    fn pose(&mut self, v: f64) {
        let p = PoseEstimate {
            x: self.x,
            y: self.y,
            theta: self.theta,
            v,
            covariance: [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
            status: PoseStatus::Tracking.code(),
            ..PoseEstimate::default()
        };
        let out = self.core.on_pose(self.now(), &p);
        self.take(out);
    }

    fn order(&mut self, o: &Value) {
        let out = self.core.on_order(self.now(), o.to_string().as_bytes());
        self.take(out);
    }

    fn actions(&mut self, actions: &[(&str, &str)]) {
        let msg = json!({
            "headerId": 1, "timestamp": "2026-12-18T07:00:00.00Z", "version": "2.1.0",
            "manufacturer": "agv-gateway", "serialNumber": "sim-1",
            "actions": actions.iter().map(|(id, kind)| json!({
                "actionId": id, "actionType": kind, "blockingType": "HARD"
            })).collect::<Vec<_>>()
        });
        let out = self
            .core
            .on_instant_actions(self.now(), msg.to_string().as_bytes());
        self.take(out);
    }

    /// The planner plans for the last goal; the controller reports `tracking` on it.
    fn plan_and(&mut self, tracking: TrackingState) {
        let g = *self.goals.last().expect("a goal");
        self.plan += 1;
        let path = Path {
            plan_id: self.plan,
            goal_id: g.goal_id,
            status: PathStatus::Valid.code(),
            ..Path::default()
        };
        let out = self.core.on_path(self.now(), &path);
        self.take(out);
        let cmd = WheelCommand {
            plan_id: self.plan,
            tracking: tracking.code(),
            ..WheelCommand::default()
        };
        let out = self.core.on_command(self.now(), &cmd);
        self.take(out);
    }

    /// Drives to the last goal and arrives (pose at the goal, at rest, GoalReached).
    fn arrive(&mut self) {
        let g = *self.goals.last().expect("a goal");
        self.plan_and(TrackingState::Tracking);
        self.t += 1.0;
        self.x = g.x;
        self.y = g.y;
        self.pose(0.3);
        self.pose(0.0);
        let cmd = WheelCommand {
            plan_id: self.plan,
            tracking: TrackingState::GoalReached.code(),
            ..WheelCommand::default()
        };
        let out = self.core.on_command(self.now(), &cmd);
        self.take(out);
    }

    fn last(&self, c: Channel) -> &Value {
        &self
            .log
            .iter()
            .rev()
            .find(|(ch, _)| *ch == c)
            .expect("published")
            .1
    }

    fn state(&self) -> &Value {
        self.last(Channel::State)
    }
}

fn now(t: f64) -> Now {
    Now {
        mono_s: t,
        unix_ms: 1_797_577_200_000 + (t * 1000.0) as i64,
    }
}

fn node(id: &str, seq: u32, x: f64, y: f64, released: bool) -> Value {
    json!({"nodeId": id, "sequenceId": seq, "released": released, "actions": [],
           "nodePosition": {"x": x, "y": y, "mapId": "paper-hall"}})
}

fn edge(id: &str, seq: u32, from: &str, to: &str, released: bool) -> Value {
    json!({"edgeId": id, "sequenceId": seq, "released": released, "startNodeId": from,
           "endNodeId": to, "actions": []})
}

fn order(id: &str, update: u32, nodes: Vec<Value>, edges: Vec<Value>) -> Value {
    json!({"headerId": 1, "timestamp": "2026-12-18T07:00:00.00Z", "version": "2.1.0",
           "manufacturer": "agv-gateway", "serialNumber": "sim-1", "orderId": id,
           "orderUpdateId": update, "nodes": nodes, "edges": edges})
}

/// Start -> (4, -2) -> (7.65, -2): the paper's goal.
fn three_nodes(id: &str) -> Value {
    order(
        id,
        0,
        vec![
            node("n0", 0, 1.65, -2.0, true),
            node("n1", 2, 4.0, -2.0, true),
            node("n2", 4, 7.65, -2.0, true),
        ],
        vec![
            edge("e1", 1, "n0", "n1", true),
            edge("e3", 3, "n1", "n2", true),
        ],
    )
}

fn ids(v: &Value, key: &str, id: &str) -> Vec<String> {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n[id].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn connecting_publishes_online_the_factsheet_and_the_state() {
    let s = Sim::new();
    let kinds: Vec<Channel> = s.log.iter().map(|(c, _)| *c).take(3).collect();
    assert_eq!(
        kinds,
        [Channel::Connection, Channel::Factsheet, Channel::State]
    );
    assert_eq!(s.log[0].1["connectionState"], "ONLINE");
    assert_eq!(s.log[1].1["manufacturer"], "agv-gateway");
    assert_eq!(s.log[1].1["serialNumber"], "sim-1");
    assert_eq!(s.log[1].1["version"], "2.1.0");
    let mut c = Core::new(params(), now(0.0));
    let will: Value = serde_json::from_slice(&c.last_will(now(0.0)).payload).unwrap();
    assert_eq!(will["connectionState"], "CONNECTIONBROKEN");
    let off: Value = serde_json::from_slice(&c.on_stop(now(1.0)).payload).unwrap();
    assert_eq!(off["connectionState"], "OFFLINE");
    // headerId per topic, +1 per message.
    assert_eq!(
        off["headerId"].as_u64(),
        will["headerId"].as_u64().map(|h| h + 1)
    );
}

#[test]
fn an_order_is_driven_node_by_node_to_its_end() {
    let mut s = Sim::new();
    s.order(&three_nodes("o1"));
    let st = s.state().clone();
    assert_eq!(st["orderId"], "o1");
    assert_eq!(st["lastNodeId"], "n0", "the vehicle is on the first node");
    assert_eq!(ids(&st, "nodeStates", "nodeId"), ["n1", "n2"]);
    assert_eq!(ids(&st, "edgeStates", "edgeId"), ["e1", "e3"]);
    assert_eq!(s.goals.len(), 1);
    assert_eq!((s.goals[0].x, s.goals[0].y), (4.0, -2.0));
    assert!(s.goals[0].theta.abs() < 1e-9, "heading along the edge");
    // GoalReached of a plan of an earlier goal is not this node.
    let cmd = WheelCommand {
        plan_id: 0,
        tracking: TrackingState::GoalReached.code(),
        ..WheelCommand::default()
    };
    let out = s.core.on_command(s.now(), &cmd);
    s.take(out);
    assert_eq!(s.state()["lastNodeId"], "n0");
    s.arrive();
    let st = s.state().clone();
    assert_eq!(st["lastNodeId"], "n1");
    assert_eq!(st["lastNodeSequenceId"], 2);
    assert_eq!(ids(&st, "nodeStates", "nodeId"), ["n2"]);
    assert_eq!(ids(&st, "edgeStates", "edgeId"), ["e3"]);
    assert_eq!(s.goals.len(), 2);
    assert_eq!((s.goals[1].x, s.goals[1].y), (7.65, -2.0));
    assert_ne!(s.goals[1].goal_id, s.goals[0].goal_id);
    s.arrive();
    let st = s.state().clone();
    assert_eq!(st["lastNodeId"], "n2");
    assert!(st["nodeStates"].as_array().unwrap().is_empty());
    assert!(st["edgeStates"].as_array().unwrap().is_empty());
    assert_eq!(st["driving"], false);
    assert!((st["agvPosition"]["x"].as_f64().unwrap() - 7.65).abs() < 1e-9);
    assert_eq!(s.core.stats().orders_finished, 1);
    assert_eq!(s.goals.len(), 2, "no goal after the last node");
}

#[test]
fn a_node_with_a_deviation_is_passed_through_without_stopping() {
    let mut s = Sim::new();
    let mut o = three_nodes("o1");
    o["nodes"][1]["nodePosition"]["allowedDeviationXY"] = json!(0.3);
    s.order(&o);
    s.plan_and(TrackingState::Tracking);
    s.x = 3.8;
    s.pose(0.3);
    assert_eq!(s.state()["lastNodeId"], "n1", "within 0.3 m of n1");
    assert_eq!(s.goals.len(), 2);
}

#[test]
fn malformed_and_invalid_orders_are_rejected_and_the_current_order_goes_on() {
    let mut s = Sim::new();
    s.order(&three_nodes("o1"));
    let before = s.state().clone();
    let goals = s.goals.len();
    let cases: Vec<(Vec<u8>, &str, &str)> = vec![
        (b"{not json".to_vec(), "validationError", ""),
        (
            {
                let mut o = three_nodes("o2");
                o["nodes"][0].as_object_mut().unwrap().remove("actions");
                o.to_string().into_bytes()
            },
            "validationError",
            "actions",
        ),
        (
            {
                let mut o = three_nodes("o1");
                o["orderUpdateId"] = json!(1);
                o["nodes"][1]["sequenceId"] = json!(3);
                o.to_string().into_bytes()
            },
            "validationError",
            "odd",
        ),
        (
            {
                let mut o = three_nodes("o1");
                o["orderUpdateId"] = json!(1);
                o["nodes"][2]["nodePosition"]["mapId"] = json!("other-hall");
                o.to_string().into_bytes()
            },
            "validationError",
            "mapId",
        ),
        (
            three_nodes("o2").to_string().into_bytes(),
            "orderUpdateError",
            "in progress",
        ),
        (
            {
                let mut o = three_nodes("o1");
                o["orderUpdateId"] = json!(1);
                o.to_string().into_bytes()
            },
            "orderUpdateError",
            "starts at node n0",
        ),
    ];
    for (payload, kind, words) in cases {
        let out = s.core.on_order(s.now(), &payload);
        s.take(out);
        let st = s.state().clone();
        let e = st["errors"].as_array().unwrap().last().unwrap().clone();
        assert_eq!(e["errorType"], kind, "{e}");
        assert!(
            e["errorDescription"].as_str().unwrap().contains(words),
            "{e}"
        );
        for key in [
            "orderId",
            "orderUpdateId",
            "nodeStates",
            "edgeStates",
            "lastNodeId",
        ] {
            assert_eq!(
                st[key], before[key],
                "{key} touched by a rejected order: {e}"
            );
        }
        assert_eq!(s.goals.len(), goals, "no goal from a rejected order");
    }
    // The same ids again: a duplicate, ignored without an error.
    let errors = s.state()["errors"].as_array().unwrap().len();
    s.order(&three_nodes("o1"));
    assert_eq!(s.state()["errors"].as_array().unwrap().len(), errors);
    // The order still finishes.
    s.arrive();
    s.arrive();
    assert_eq!(s.state()["lastNodeId"], "n2");
}

#[test]
fn a_new_order_must_start_where_the_vehicle_is() {
    let mut s = Sim::new();
    let mut o = three_nodes("o1");
    o["nodes"][0]["nodePosition"]["x"] = json!(3.0);
    s.order(&o);
    let e = &s.state()["errors"][0];
    assert_eq!(e["errorType"], "noRouteError");
    assert!(s.goals.is_empty());
    assert_eq!(s.state()["orderId"], "");
}

#[test]
fn an_update_extends_the_base_and_replaces_the_horizon() {
    let mut s = Sim::new();
    s.order(&order(
        "o1",
        0,
        vec![
            node("n0", 0, 1.65, -2.0, true),
            node("n1", 2, 4.0, -2.0, true),
            node("h2", 4, 5.0, -1.0, false),
        ],
        vec![
            edge("e1", 1, "n0", "n1", true),
            edge("e3", 3, "n1", "h2", false),
        ],
    ));
    s.arrive();
    let st = s.state().clone();
    assert_eq!(st["lastNodeId"], "n1");
    assert_eq!(ids(&st, "nodeStates", "nodeId"), ["h2"]);
    assert_eq!(
        st["newBaseRequest"], true,
        "the base is driven, a horizon waits"
    );
    assert_eq!(s.goals.len(), 1, "the horizon is not driven");
    s.order(&order(
        "o1",
        1,
        vec![
            node("n1", 2, 4.0, -2.0, true),
            node("n2", 4, 7.65, -2.0, true),
        ],
        vec![edge("e3", 3, "n1", "n2", true)],
    ));
    let st = s.state().clone();
    assert_eq!(st["orderUpdateId"], 1);
    assert_eq!(ids(&st, "nodeStates", "nodeId"), ["n2"]);
    assert_eq!(s.goals.len(), 2);
    s.arrive();
    assert_eq!(s.state()["lastNodeId"], "n2");
    // An older update is refused.
    s.order(&order(
        "o1",
        0,
        vec![node("n2", 4, 7.65, -2.0, true)],
        vec![],
    ));
    assert_eq!(s.state()["errors"][0]["errorType"], "orderUpdateError");
}

#[test]
fn cancel_order_stops_the_vehicle_and_finishes_once_it_rests() {
    let mut s = Sim::new();
    s.order(&three_nodes("o1"));
    s.plan_and(TrackingState::Tracking);
    s.x = 2.5;
    s.pose(0.3);
    s.actions(&[("c1", "cancelOrder")]);
    assert_eq!(s.core.action_status("c1"), Some(ActionStatus::Running));
    let stop = *s.goals.last().unwrap();
    assert_eq!(s.goals.len(), 2, "a stop goal");
    assert_eq!(
        stop.command(),
        Some(GoalCommand::Cancel),
        "a cancel of the goal in force: the planner drops it, the controller stops"
    );
    let st = s.state().clone();
    assert!(st["nodeStates"].as_array().unwrap().is_empty());
    assert!(st["edgeStates"].as_array().unwrap().is_empty());
    assert_eq!(st["orderId"], "o1", "the order id stays");
    s.x = 2.55;
    s.pose(0.0);
    assert_eq!(
        s.core.action_status("c1"),
        Some(ActionStatus::Running),
        "at rest for a moment only"
    );
    s.t += 0.3;
    s.pose(0.05);
    s.t += 0.3;
    s.pose(0.0);
    assert_eq!(
        s.core.action_status("c1"),
        Some(ActionStatus::Running),
        "moving again in between: at rest for a moment only"
    );
    s.t += 0.5;
    s.pose(0.0);
    assert_eq!(s.core.action_status("c1"), Some(ActionStatus::Finished));
    assert_eq!(s.state()["driving"], false);
    // Nothing to cancel now: FAILED with an error.
    s.actions(&[("c2", "cancelOrder")]);
    assert_eq!(s.core.action_status("c2"), Some(ActionStatus::Failed));
    assert_eq!(
        s.state()["errors"].as_array().unwrap().last().unwrap()["errorType"],
        "noOrderToCancel"
    );
    // A new order from where it stopped is accepted.
    let mut o = three_nodes("o2");
    o["nodes"][0]["nodePosition"]["x"] = json!(2.55);
    s.order(&o);
    assert_eq!(s.state()["orderId"], "o2");
    assert!(s.state()["errors"].as_array().unwrap().is_empty());
}

#[test]
fn cancel_order_finishes_when_the_controller_reaches_the_stop_goal() {
    let mut s = Sim::new();
    s.order(&three_nodes("o1"));
    s.plan_and(TrackingState::Tracking);
    s.pose(0.3);
    s.actions(&[("c1", "cancelOrder")]);
    assert_eq!(s.core.action_status("c1"), Some(ActionStatus::Running));
    s.plan_and(TrackingState::GoalReached);
    assert_eq!(s.core.action_status("c1"), Some(ActionStatus::Finished));
    assert_eq!(s.state()["lastNodeId"], "n0", "the stop goal is no node");
}

#[test]
fn pause_holds_the_order_and_resume_drives_on_under_a_new_goal() {
    let mut s = Sim::new();
    s.order(&three_nodes("o1"));
    s.plan_and(TrackingState::Tracking);
    s.pose(0.3);
    s.actions(&[("p1", "startPause")]);
    assert_eq!(s.core.action_status("p1"), Some(ActionStatus::Finished));
    assert_eq!(s.state()["paused"], true);
    assert_eq!(s.goals.len(), 2, "a stop goal");
    // GoalReached for the stop goal is not the node.
    s.pose(0.0);
    s.plan_and(TrackingState::GoalReached);
    assert_eq!(s.state()["lastNodeId"], "n0");
    s.actions(&[("p2", "stopPause")]);
    assert_eq!(s.state()["paused"], false);
    assert_eq!(s.goals.len(), 3);
    let g = s.goals[2];
    assert_eq!((g.x, g.y), (4.0, -2.0));
    assert_ne!(
        g.goal_id, s.goals[0].goal_id,
        "a new id: the planner holds the stop goal"
    );
    s.arrive();
    assert_eq!(s.state()["lastNodeId"], "n1");
}

#[test]
fn the_planner_giving_up_is_a_no_route_error() {
    let mut s = Sim::new();
    s.order(&three_nodes("o1"));
    let g = s.goals[0];
    let path = Path {
        plan_id: 7,
        goal_id: g.goal_id,
        status: PathStatus::GoalFailed.code(),
        ..Path::default()
    };
    let out = s.core.on_path(s.now(), &path);
    s.take(out);
    let e = &s.state()["errors"][0];
    assert_eq!(e["errorType"], "noRouteError");
    assert_eq!(e["errorReferences"][0]["referenceValue"], "n1");
}

#[test]
fn instant_actions_report_their_state() {
    let mut s = Sim::new();
    let n = s.log.len();
    s.actions(&[
        ("a1", "stateRequest"),
        ("a2", "factsheetRequest"),
        ("a4", "dance"),
    ]);
    assert_eq!(s.core.action_status("a1"), Some(ActionStatus::Finished));
    assert_eq!(s.core.action_status("a2"), Some(ActionStatus::Finished));
    assert_eq!(s.core.action_status("a4"), Some(ActionStatus::Failed));
    assert!(s.log[n..].iter().any(|(c, _)| *c == Channel::Factsheet));
    let st = s.state();
    let types: Vec<&str> = st["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["errorType"].as_str().unwrap())
        .collect();
    assert_eq!(types, ["actionNotSupported"]);
    let bad = s.core.on_instant_actions(s.now(), b"[]");
    s.take(bad);
    assert_eq!(
        s.state()["errors"].as_array().unwrap().last().unwrap()["errorType"],
        "validationError"
    );
}

#[test]
fn state_is_periodic_and_visualization_runs_at_its_rate() {
    let mut s = Sim::new();
    let count = |s: &Sim, c: Channel| s.log.iter().filter(|(ch, _)| *ch == c).count();
    let (states0, vis0) = (count(&s, Channel::State), count(&s, Channel::Visualization));
    // 10 s in 10 ms steps.
    for _ in 0..1000 {
        s.t += 0.01;
        let out = s.core.on_tick(s.now());
        s.take(out);
    }
    let states = count(&s, Channel::State) - states0;
    let vis = count(&s, Channel::Visualization) - vis0;
    assert!((9..=11).contains(&states), "{states} states in 10 s at 1 s");
    assert!(
        (98..=102).contains(&vis),
        "{vis} visualizations in 10 s at 10 Hz"
    );
    let v = s.last(Channel::Visualization);
    assert_eq!(v["agvPosition"]["mapId"], "paper-hall");
    assert_eq!(v["agvPosition"]["positionInitialized"], true);
    // headerIds count per topic.
    let hs: Vec<u64> = s
        .log
        .iter()
        .filter(|(c, _)| *c == Channel::Visualization)
        .map(|(_, v)| v["headerId"].as_u64().unwrap())
        .collect();
    assert!(hs.windows(2).all(|w| w[1] == w[0] + 1));
}

fn init_position(s: &mut Sim, id: &str, params: Value) -> Output {
    let msg = json!({
        "headerId": 1, "timestamp": "2026-12-18T07:00:00.00Z", "version": "2.1.0",
        "manufacturer": "agv-gateway", "serialNumber": "sim-1",
        "actions": [{"actionId": id, "actionType": "initPosition", "blockingType": "HARD",
                     "actionParameters": params}]
    });
    s.core
        .on_instant_actions(s.now(), msg.to_string().as_bytes())
}

fn params_of(x: f64, y: f64, theta: f64, map: &str) -> Value {
    json!([{"key": "x", "value": x}, {"key": "y", "value": y}, {"key": "theta", "value": theta},
           {"key": "mapId", "value": map}, {"key": "lastNodeId", "value": "home"}])
}

fn three_nodes_at(id: &str, x: f64, y: f64) -> Value {
    let mut o = three_nodes(id);
    o["nodes"][0]["nodePosition"]["x"] = json!(x);
    o["nodes"][0]["nodePosition"]["y"] = json!(y);
    o
}

#[test]
fn init_position_sets_the_estimator_pose_and_finishes_when_the_estimator_is_there() {
    let mut s = Sim::new();
    let out = init_position(&mut s, "i1", params_of(3.0, -1.0, 0.5, "paper-hall"));
    let p = out.initial_pose.expect("an InitialPose");
    assert_eq!((p.x, p.y, p.theta), (3.0, -1.0, 0.5));
    s.take(out);
    assert_eq!(s.core.action_status("i1"), Some(ActionStatus::Running));
    assert_eq!(s.state()["lastNodeId"], "home");
    // Still the old pose: running.
    s.pose(0.0);
    assert_eq!(s.core.action_status("i1"), Some(ActionStatus::Running));
    (s.x, s.y, s.theta) = (3.01, -1.0, 0.5);
    s.pose(0.0);
    assert_eq!(s.core.action_status("i1"), Some(ActionStatus::Finished));
    // One the estimator never takes fails after its time.
    let out = init_position(&mut s, "i2", params_of(5.0, -1.0, 0.0, "paper-hall"));
    s.take(out);
    s.t += 6.0;
    s.pose(0.0);
    assert_eq!(s.core.action_status("i2"), Some(ActionStatus::Failed));
    // Another map, a missing parameter: failed, no pose sent.
    for (id, params) in [
        ("i3", params_of(1.0, 1.0, 0.0, "other-hall")),
        ("i4", json!([{"key": "x", "value": 1.0}])),
    ] {
        let out = init_position(&mut s, id, params);
        assert!(out.initial_pose.is_none(), "{id}");
        s.take(out);
        assert_eq!(s.core.action_status(id), Some(ActionStatus::Failed), "{id}");
    }
    // Not during an order.
    let (x, y) = (s.x, s.y);
    s.order(&three_nodes_at("o1", x, y));
    assert_eq!(s.state()["orderId"], "o1");
    let out = init_position(&mut s, "i5", params_of(1.0, 1.0, 0.0, "paper-hall"));
    assert!(out.initial_pose.is_none());
    s.take(out);
    assert_eq!(s.core.action_status("i5"), Some(ActionStatus::Failed));
}

#[test]
fn a_beam_in_the_protective_field_is_a_field_violation() {
    use agv_ipc_types::{FieldReason, FieldState, SafetyField};
    let mut s = Sim::new();
    let field = |state: FieldState, reason: FieldReason| SafetyField {
        state: state.code(),
        reason: reason.code(),
        ..SafetyField::default()
    };
    let stop = field(
        FieldState::ProtectiveStop,
        FieldReason::BeamInProtectiveField,
    );
    let out = s.core.on_safety(s.now(), &stop);
    s.take(out);
    assert_eq!(s.state()["safetyState"]["fieldViolation"], true);
    let stale = field(FieldState::ProtectiveStop, FieldReason::ScanStale);
    let out = s.core.on_safety(s.now(), &stale);
    s.take(out);
    assert_eq!(
        s.state()["safetyState"]["fieldViolation"],
        false,
        "a stale scan is no field violation"
    );
}

#[test]
fn a_lost_estimator_is_no_position_and_takes_no_new_order() {
    let mut s = Sim::new();
    let lost = PoseEstimate {
        x: s.x,
        y: s.y,
        covariance: [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
        status: PoseStatus::Lost.code(),
        ..PoseEstimate::default()
    };
    let out = s.core.on_pose(s.now(), &lost);
    s.take(out);
    s.actions(&[("s1", "stateRequest")]);
    assert_eq!(s.state()["agvPosition"]["positionInitialized"], false);
    assert_eq!(s.state()["agvPosition"]["localizationScore"], 0.0);
    s.order(&three_nodes("o1"));
    assert_eq!(last_error_type(&s), "noRouteError");
    assert_eq!(s.state()["orderId"], "");
}

fn last_error_type(s: &Sim) -> String {
    s.state()["errors"]
        .as_array()
        .and_then(|e| e.last())
        .and_then(|e| e["errorType"].as_str())
        .unwrap_or("")
        .to_string()
}

#[test]
fn a_goal_of_an_earlier_run_in_force_at_start_is_stopped_and_said() {
    // Before any pose (a restarted adapter): the cancel goes out all the same.
    let mut c = Core::new(params(), now(0.0));
    assert!(c.on_foreign_goal_at_start(now(0.0)).goal.is_some());
    let mut s = Sim::new();
    let out = s.core.on_foreign_goal_at_start(s.now());
    let g = out.goal.expect("a stop goal");
    assert_eq!(g.command(), Some(GoalCommand::Cancel));
    s.take(out);
    assert_eq!(last_error_type(&s), "orderLost");
    assert_eq!(s.state()["orderId"], "");
}
