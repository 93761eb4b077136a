//! The controller node ([`Node`]) in simulated time, no processes: a vehicle integrating the
//! commanded wheel speeds, PoseEstimates made from it with the chain's latency, paths and
//! ticks at chosen times. The process's rules: stale, untrusted and missing poses stop the
//! vehicle at once; a path replaced mid-run is followed from the next pose; nothing is
//! integrated while stopped; the protective field holds the vehicle, which resumes from
//! rest without a step, and caps its speed in a warning.

use agv_controller::{
    FieldChange, Node, Params, PathOutcome, PoseFlow, Reply, State, StepFault, position_sigma,
};
use agv_ipc_types::{
    CommandMode, FieldState, LEFT, Path, PathPoint, PathStatus, PoseEstimate, PoseStatus, RIGHT,
    SafetyField, TrackingState,
};
use agv_model::{Pose2, Wheels, integrate_twist};

/// Control period, ns.
const PERIOD_NS: u64 = 10_000_000;
/// From the odometry's SYNC (a pose's `origin_ns`) to the controller handling the pose, ns.
const LATENCY_NS: u64 = 1_000_000;
/// The node's epoch: the process started at 5 s on the monotonic clock.
const EPOCH_NS: u64 = 5_000_000_000;

fn path(plan_id: u32, status: PathStatus, points: &[(f64, f64)], goal_theta: f64) -> Path {
    let mut p = Path {
        plan_id,
        goal_id: 1,
        status: status.code(),
        count: points.len() as u32,
        goal_theta,
        ..Path::default()
    };
    for (slot, &(x, y)) in p.points.iter_mut().zip(points) {
        *slot = PathPoint { x, y };
    }
    p
}

fn wheels(r: &Reply) -> Wheels {
    Wheels {
        right: r.sample.wheel_speed_rad_s[RIGHT],
        left: r.sample.wheel_speed_rad_s[LEFT],
    }
}

fn assert_stop(r: &Reply) {
    assert_eq!(r.command.state, State::Stale, "{r:?}");
    assert_eq!(r.sample.tracking(), Some(TrackingState::Stale));
    assert_eq!(r.sample.mode(), Some(CommandMode::Stop));
    assert_eq!(r.sample.wheel_speed_rad_s, [0.0, 0.0]);
    assert_eq!((r.sample.v, r.sample.omega), (0.0, 0.0));
}

/// The vehicle and the node, in simulated time.
struct Rig {
    node: Node,
    params: Params,
    /// Now, ns on the monotonic clock.
    t: u64,
    pose: Pose2,
    /// What the drives do: the last Run command's wheel speeds, zero after a Stop.
    wheels: Wheels,
    /// Status and covariance of the poses the rig publishes.
    status: u8,
    covariance: [f64; 9],
}

impl Rig {
    fn new() -> Rig {
        let params = Params::paper();
        Rig {
            node: Node::new(params, EPOCH_NS).unwrap(),
            params,
            t: EPOCH_NS + 1_000_000_000,
            pose: Pose2::default(),
            wheels: Wheels::default(),
            status: PoseStatus::Tracking.code(),
            covariance: [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
        }
    }

    fn path(&mut self, p: &Path) -> PathOutcome {
        self.node.on_path(self.t, p)
    }

    /// The pose estimate of the vehicle now, taken `age_ns` ago.
    fn estimate(&self, age_ns: u64) -> PoseEstimate {
        let mut p = PoseEstimate {
            x: self.pose.x,
            y: self.pose.y,
            theta: self.pose.theta,
            covariance: self.covariance,
            status: self.status,
            ..PoseEstimate::default()
        };
        p.header.origin_ns = self.t - age_ns;
        p
    }

    /// One period: the vehicle moves under the drives' wheel speeds, then the node gets the
    /// pose (stamped at the SYNC, handled `age_ns` later) and the drives take its command.
    fn cycle_aged(&mut self, age_ns: u64) -> Reply {
        let dt = PERIOD_NS as f64 * 1e-9;
        let twist = self.params.drive.twist(self.wheels);
        for _ in 0..10 {
            self.pose = integrate_twist(self.pose, twist, dt / 10.0);
        }
        self.t += PERIOD_NS;
        let r = self.node.on_pose(self.t, &self.estimate(age_ns));
        assert_eq!(r.sample.header.origin_ns, self.t - age_ns);
        self.wheels = match r.sample.mode() {
            Some(CommandMode::Run) => wheels(&r),
            _ => Wheels::default(),
        };
        r
    }

    fn cycle(&mut self) -> Reply {
        self.cycle_aged(LATENCY_NS)
    }

    /// Cycles for `seconds`; returns the last reply.
    fn run(&mut self, seconds: f64) -> Reply {
        let n = (seconds / (PERIOD_NS as f64 * 1e-9)).round() as usize;
        let mut last = None;
        for _ in 0..n {
            last = Some(self.cycle());
        }
        last.unwrap()
    }

    /// Cycles until the state is `state`, at most `seconds`; returns the last reply.
    fn run_until(&mut self, state: State, seconds: f64) -> Reply {
        let n = (seconds / (PERIOD_NS as f64 * 1e-9)).round() as usize;
        let mut r = self.cycle();
        for _ in 1..n {
            if r.command.state == state {
                break;
            }
            r = self.cycle();
        }
        r
    }

    /// Progress of the reference along the path, m.
    fn progress(&self) -> f64 {
        self.node.controller().reference().unwrap().progress_m
    }
}

fn straight(plan_id: u32) -> Path {
    path(plan_id, PathStatus::Valid, &[(0.0, 0.0), (10.0, 0.0)], 0.0)
}

#[test]
fn a_stale_pose_stops_at_once_and_tracking_resumes_when_fresh() {
    let mut rig = Rig::new();
    assert!(matches!(rig.path(&straight(1)), PathOutcome::Loaded(_)));
    let r = rig.run(3.0);
    assert_eq!(r.sample.mode(), Some(CommandMode::Run));
    assert!(r.sample.v > 0.25, "at speed: {r:?}");
    // Handled 60 ms after its SYNC (deadline 50 ms): stale.
    let r = rig.cycle_aged(60_000_000);
    assert_stop(&r);
    assert_eq!(r.changed_from, Some(Some(State::Tracking)));
    assert!(
        matches!(r.command.fault, Some(StepFault::PoseStale { age_s }) if (age_s - 0.06).abs() < 1e-9),
        "{r:?}"
    );
    // 49 ms is fresh.
    let r = rig.cycle_aged(49_000_000);
    assert_eq!(r.sample.mode(), Some(CommandMode::Run), "{r:?}");
    assert_eq!(r.changed_from, Some(Some(State::Stale)));
}

#[test]
fn an_untrusted_pose_stops_at_once_dead_reckoning_does_not() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    rig.run(3.0);
    for status in [
        PoseStatus::Initialising.code(),
        PoseStatus::Diverged.code(),
        // A code this build does not know.
        200,
    ] {
        rig.status = status;
        let r = rig.cycle();
        assert_stop(&r);
        assert_eq!(
            r.command.fault,
            Some(StepFault::PoseUntrusted { status }),
            "{r:?}"
        );
        assert_eq!(r.sample.plan_id, 1);
        rig.status = PoseStatus::Tracking.code();
        rig.run(1.0);
    }
    assert_eq!(rig.node.stats().untrusted_poses, 3);
    rig.status = PoseStatus::DeadReckoning.code();
    let r = rig.cycle();
    assert_eq!(r.sample.mode(), Some(CommandMode::Run), "{r:?}");
    assert!(r.sample.v > 0.2);
}

#[test]
fn nothing_is_integrated_while_stopped() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    rig.run(3.0);
    // Two seconds of untrusted poses: after the first (the vehicle still moved under the
    // last Run command until it), the vehicle and the reference stand still.
    rig.status = PoseStatus::Diverged.code();
    assert_stop(&rig.cycle());
    let before = rig.progress();
    let pose_before = rig.pose;
    for _ in 0..200 {
        assert_stop(&rig.cycle());
    }
    assert_eq!(rig.progress(), before);
    assert_eq!(rig.pose, pose_before);
    let held = rig.node.controller().reference().unwrap();
    assert_eq!(held.v, 0.0, "the reference is held at rest");
    // Trusted again: the wheels restart from zero through the acceleration limit, the
    // reference from where it was held, from rest (no jump for the 2 s it stood).
    rig.status = PoseStatus::Tracking.code();
    let r = rig.cycle();
    assert_eq!(r.command.state, State::Tracking);
    let w = wheels(&r);
    let step = rig.params.max_wheel_accel_rad_s2 * PERIOD_NS as f64 * 1e-9;
    assert!(
        w.right.abs() <= step + 1e-12 && w.left.abs() <= step + 1e-12,
        "{w:?}"
    );
    let moved = rig.progress() - before;
    assert!(
        (0.0..0.001).contains(&moved),
        "the reference moved {moved} m"
    );
}

#[test]
fn a_missed_pose_deadline_stops_and_says_so_once() {
    let mut rig = Rig::new();
    // Never a pose: a Stop at every tick, no origin (the publisher stamps it).
    let r = rig.node.on_tick(rig.t).unwrap();
    assert_stop(&r);
    assert_eq!(
        (r.sample.header.origin_ns, r.flow),
        (0, Some(PoseFlow::Late))
    );
    let r = rig.node.on_tick(rig.t + 50_000_000).unwrap();
    assert_eq!(r.flow, None, "said once");
    rig.path(&straight(2));
    let first = rig.cycle();
    assert_eq!(first.flow, Some(PoseFlow::Back));
    assert_eq!(first.command.state, State::Tracking);
    let last = rig.run(2.0);
    let origin = last.sample.header.origin_ns;
    // 45 ms after the last pose's SYNC: still fresh, nothing to publish.
    assert_eq!(rig.node.on_tick(origin + 45_000_000), None);
    // 51 ms: stale. A Stop naming the last pose, the reference held.
    let before = rig.progress();
    let r = rig.node.on_tick(origin + 51_000_000).unwrap();
    assert_stop(&r);
    assert_eq!(r.flow, Some(PoseFlow::Late));
    assert_eq!((r.sample.header.origin_ns, r.sample.plan_id), (origin, 2));
    assert!(matches!(r.command.fault, Some(StepFault::PoseStale { .. })));
    let r = rig.node.on_tick(origin + 101_000_000).unwrap();
    assert_stop(&r);
    assert_eq!(r.flow, None);
    assert_eq!(rig.progress(), before);
    assert_eq!(rig.node.stats().missed_deadlines, 4);
}

#[test]
fn a_path_replaced_mid_run_is_followed_from_the_next_pose() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    let r = rig.run(4.0);
    assert!(r.sample.v > 0.25 && r.sample.plan_id == 1);
    // A replan that bends left from where the vehicle is: followed at once, at speed (the
    // reference keeps its speed), towards the new goal.
    let x = rig.pose.x;
    let replan = path(
        2,
        PathStatus::Truncated,
        &[(x, 0.0), (x + 1.0, 0.0), (x + 1.0, 2.0)],
        0.0,
    );
    assert!(matches!(rig.path(&replan), PathOutcome::Loaded(_)));
    let r = rig.cycle();
    assert_eq!((r.sample.plan_id, r.command.state), (2, State::Tracking));
    assert!(r.sample.v > 0.25, "kept its speed: {r:?}");
    let r = rig.run_until(State::GoalReached, 30.0);
    assert_eq!(
        r.command.state,
        State::GoalReached,
        "{r:?} at {:?}",
        rig.pose
    );
    assert!((rig.pose.x - (x + 1.0)).hypot(rig.pose.y - 2.0) <= 0.03);
    // A replan with no route: the old path is dropped, Idle, Stop.
    rig.path(&straight(3));
    rig.run(3.0);
    assert_eq!(
        rig.path(&path(4, PathStatus::NoPath, &[], 0.0)),
        PathOutcome::Dropped
    );
    let r = rig.cycle();
    assert_eq!((r.sample.plan_id, r.command.state), (4, State::Idle));
    assert_eq!(r.sample.mode(), Some(CommandMode::Stop));
    // A path the controller refuses (non-finite point): Idle too, counted.
    let bad = path(5, PathStatus::Valid, &[(0.0, 0.0), (f64::NAN, 1.0)], 0.0);
    assert!(matches!(rig.path(&bad), PathOutcome::Refused(_)));
    let r = rig.cycle();
    assert_eq!((r.sample.plan_id, r.command.state), (5, State::Idle));
    assert_eq!(rig.node.stats().refused_paths, 1);
}

#[test]
fn the_last_command_is_a_stop() {
    let mut rig = Rig::new();
    rig.path(&straight(7));
    let r = rig.run(2.0);
    let r2 = rig.node.on_shutdown();
    assert_stop(&r2);
    assert_eq!(r2.sample.plan_id, 7);
    assert_eq!(r2.sample.header.origin_ns, r.sample.header.origin_ns);
}

/// A covariance with position standard deviation `sigma_m` in x and y.
fn round(sigma_m: f64) -> [f64; 9] {
    let v = sigma_m * sigma_m;
    [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, 1e-4]
}

#[test]
fn the_goal_is_declared_only_on_a_certain_pose() {
    let mut rig = Rig::new();
    // The goal needs 2 sigma <= 3 cm. At 2 cm (4 cm of 2 sigma, below the 10 cm stop) the
    // vehicle reaches the goal and holds it under the law, but the goal is not declared.
    rig.covariance = round(0.02);
    rig.path(&path(1, PathStatus::Valid, &[(0.0, 0.0), (2.0, 0.0)], 0.0));
    let r = rig.run_until(State::GoalReached, 20.0);
    assert_eq!(r.command.state, State::Tracking, "{r:?}");
    assert!(r.command.goal_uncertain, "{r:?}");
    assert_eq!(r.sample.mode(), Some(CommandMode::Run));
    let error = (rig.pose.x - 2.0).hypot(rig.pose.y);
    assert!(error <= 0.03, "at the goal: {:?}", rig.pose);
    assert!(rig.node.stats().goal_uncertain > 100);
    // The same pose, 1.4 cm (2.8 cm of 2 sigma): reached.
    rig.covariance = round(0.014);
    let r = rig.cycle();
    assert_eq!(r.command.state, State::GoalReached, "{r:?}");
    assert_eq!(r.sample.tracking(), Some(TrackingState::GoalReached));
    assert_eq!(r.sample.mode(), Some(CommandMode::Stop));
    assert!(!r.command.goal_uncertain);
    // Declared, it stays so when the uncertainty grows again (until the next path).
    rig.covariance = round(0.05);
    assert_eq!(rig.cycle().command.state, State::GoalReached);
}

#[test]
fn a_pose_too_uncertain_to_move_on_stops_at_once() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    rig.covariance = round(0.09);
    let r = rig.run(3.0);
    assert_eq!(
        r.sample.mode(),
        Some(CommandMode::Run),
        "9 cm is within 10 cm"
    );
    let elongated_sigma = (0.011f64).sqrt();
    for (cov, sigma) in [
        (round(0.11), 0.11),
        // Each variance alone is 7.7 cm of sigma; the ellipse's major axis is 10.5 cm.
        (
            [0.006, 0.005, 0.0, 0.005, 0.006, 0.0, 0.0, 0.0, 1e-4],
            elongated_sigma,
        ),
        // Not a covariance: a NaN, a negative variance.
        (
            [f64::NAN, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
            f64::INFINITY,
        ),
        (
            [-1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
            f64::INFINITY,
        ),
    ] {
        rig.covariance = cov;
        let r = rig.cycle();
        assert_stop(&r);
        match r.command.fault {
            Some(StepFault::PoseUncertain { sigma_m }) => {
                assert!(
                    sigma_m == sigma || (sigma_m - sigma).abs() < 1e-12,
                    "{sigma_m} {sigma}"
                )
            }
            other => panic!("{other:?}"),
        }
        rig.covariance = round(0.01);
        let r = rig.run(1.0);
        assert_eq!(r.sample.mode(), Some(CommandMode::Run));
    }
    assert_eq!(rig.node.stats().untrusted_poses, 4);
}

#[test]
fn position_sigma_is_the_major_axis_of_the_position_ellipse() {
    assert_eq!(position_sigma(&round(0.03)), 0.03);
    let rotated = [0.006, 0.005, 0.0, 0.005, 0.006, 0.0, 0.0, 0.0, 1.0];
    assert!((position_sigma(&rotated) - 0.011f64.sqrt()).abs() < 1e-15);
    // The heading's variance plays no part.
    assert_eq!(position_sigma(&[0.0; 9]), 0.0);
    assert!(position_sigma(&[f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).is_nan());
}

fn field(state: FieldState, limit_m_s: f64) -> SafetyField {
    SafetyField {
        state: state.code(),
        speed_limit_m_s: limit_m_s,
        ..SafetyField::default()
    }
}

#[test]
fn a_protective_stop_holds_the_vehicle_and_it_resumes_from_rest_without_a_step() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    let r = rig.run(3.0);
    assert!(r.sample.v > 0.25, "at speed: {r:?}");
    let t = rig.t;
    assert_eq!(
        rig.node
            .on_field(t, &field(FieldState::ProtectiveStop, 0.0)),
        Some(FieldChange::Held)
    );
    assert!(rig.node.held());
    let r = rig.cycle();
    assert_eq!(r.command.state, State::Held, "{r:?}");
    assert_eq!(r.sample.tracking(), Some(TrackingState::Held));
    assert_eq!(r.sample.mode(), Some(CommandMode::Stop));
    assert_eq!(r.sample.wheel_speed_rad_s, [0.0, 0.0]);
    assert_eq!(r.changed_from, Some(Some(State::Tracking)));
    // The drives brake the vehicle 8 cm past where it was when the stop came.
    rig.pose.x += 0.08;
    let before = rig.progress();
    for _ in 0..200 {
        let t = rig.t;
        // can-driver publishes the state after every scan: repeated states change nothing.
        assert_eq!(
            rig.node
                .on_field(t, &field(FieldState::ProtectiveStop, 0.0)),
            None
        );
        let r = rig.cycle();
        assert_eq!(r.command.state, State::Held);
        assert_eq!((r.sample.e1, r.sample.e2, r.sample.e3), (0.0, 0.0, 0.0));
    }
    assert_eq!(
        rig.progress(),
        before,
        "the reference did not advance while held"
    );
    assert_eq!(rig.node.controller().reference().unwrap().v, 0.0);
    assert_eq!(rig.node.stats().field_holds, 1);
    // Released: from rest at the vehicle (not backing up to the held reference), the
    // wheels ramping up through the acceleration limit.
    let t = rig.t;
    assert_eq!(
        rig.node.on_field(t, &field(FieldState::Clear, -1.0)),
        Some(FieldChange::Released)
    );
    let step = rig.params.max_wheel_accel_rad_s2 * PERIOD_NS as f64 * 1e-9;
    let mut last = Wheels::default();
    let mut first = true;
    for _ in 0..300 {
        let r = rig.cycle();
        assert_eq!(r.command.state, State::Tracking, "{r:?}");
        if first {
            first = false;
            let anchored = rig.node.controller().reference().unwrap().pose.x;
            assert!(
                (anchored - rig.pose.x).abs() < 0.01,
                "anchored again at {anchored} m, the vehicle at {} m",
                rig.pose.x
            );
        }
        let w = wheels(&r);
        assert!(
            (w.right - last.right).abs() <= step + 1e-9
                && (w.left - last.left).abs() <= step + 1e-9,
            "a step in the command: {last:?} -> {w:?}"
        );
        assert!(r.sample.v >= -1e-9, "backing up: {r:?}");
        last = w;
    }
    assert!(last.right > 3.0, "back at speed: {last:?}");
}

#[test]
fn a_warning_caps_the_reference_speed_so_the_vehicle_does_not_rush_after_it() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    rig.run(3.0);
    let t = rig.t;
    assert_eq!(
        rig.node.on_field(t, &field(FieldState::Warning, 0.15)),
        Some(FieldChange::SpeedLimit(Some(0.15)))
    );
    let r = rig.run(2.0);
    assert!((r.sample.v - 0.15).abs() < 0.01, "{r:?}");
    assert!(r.sample.e1.abs() < 0.02, "the reference slowed too: {r:?}");
    let t = rig.t;
    assert_eq!(
        rig.node.on_field(t, &field(FieldState::Clear, -1.0)),
        Some(FieldChange::SpeedLimit(None))
    );
    // Back to the reference speed, never above it (nothing to catch up).
    let mut top: f64 = 0.0;
    for _ in 0..300 {
        top = top.max(rig.cycle().sample.v);
    }
    assert!(top <= 0.3 + 0.01, "rushed at {top} m/s");
    assert!(top > 0.29, "{top}");
}

#[test]
fn a_field_state_this_build_does_not_know_holds() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    rig.run(1.0);
    let mut f = field(FieldState::Clear, -1.0);
    f.state = 42;
    let t = rig.t;
    assert_eq!(rig.node.on_field(t, &f), Some(FieldChange::Held));
    assert_eq!(rig.cycle().command.state, State::Held);
}

/// The estimator's integrity: a Degraded pose is driven on at `degraded_speed_m_s` (with the
/// field's warning, the lower of both), a Lost pose stops at once, and Tracking lifts the cap.
#[test]
fn degraded_slows_lost_stops_and_tracking_lifts_the_cap() {
    let mut rig = Rig::new();
    rig.path(&straight(1));
    rig.run(3.0);
    rig.status = PoseStatus::Degraded.code();
    let r = rig.cycle();
    assert_eq!(r.degraded, Some(Some(0.15)), "{r:?}");
    assert_eq!(
        r.sample.mode(),
        Some(CommandMode::Run),
        "Degraded still drives: {r:?}"
    );
    let r = rig.run(2.0);
    assert!((r.sample.v - 0.15).abs() < 0.01, "capped: {r:?}");
    assert!(r.sample.e1.abs() < 0.02, "the reference slowed too: {r:?}");
    // A field warning below the cap: the lower of both.
    let t = rig.t;
    let _ = rig.node.on_field(t, &field(FieldState::Warning, 0.1));
    let r = rig.run(2.0);
    assert!((r.sample.v - 0.1).abs() < 0.01, "{r:?}");
    let t = rig.t;
    let _ = rig.node.on_field(t, &field(FieldState::Clear, -1.0));
    let r = rig.run(2.0);
    assert!(
        (r.sample.v - 0.15).abs() < 0.01,
        "back to the Degraded cap: {r:?}"
    );
    // Lost: stopped at once.
    rig.status = PoseStatus::Lost.code();
    let r = rig.cycle();
    assert_stop(&r);
    assert_eq!(
        r.command.fault,
        Some(StepFault::PoseUntrusted {
            status: PoseStatus::Lost.code()
        })
    );
    assert_eq!(r.degraded, Some(None), "Lost is not Degraded: {r:?}");
    // Tracking again: the full reference speed, no cap.
    rig.status = PoseStatus::Tracking.code();
    let r = rig.run(3.0);
    assert!(r.sample.v > 0.29, "{r:?}");
    assert!(rig.node.stats().degraded_poses > 500);
}

/// The goal is declared only on a Tracking pose: at the goal with a certain covariance, a
/// DeadReckoning or Degraded pose holds it under the law; the first Tracking pose declares it.
#[test]
fn the_goal_is_declared_only_on_a_tracking_pose() {
    for status in [PoseStatus::DeadReckoning, PoseStatus::Degraded] {
        let mut rig = Rig::new();
        rig.status = status.code();
        rig.path(&path(1, PathStatus::Valid, &[(0.0, 0.0), (2.0, 0.0)], 0.0));
        let r = rig.run_until(State::GoalReached, 30.0);
        assert_eq!(r.command.state, State::Tracking, "{status:?}: {r:?}");
        assert!(r.command.goal_uncertain, "{status:?}: {r:?}");
        let error = (rig.pose.x - 2.0).hypot(rig.pose.y);
        assert!(error <= 0.03, "{status:?}: at the goal: {:?}", rig.pose);
        rig.status = PoseStatus::Tracking.code();
        let r = rig.cycle();
        assert_eq!(r.command.state, State::GoalReached, "{status:?}: {r:?}");
    }
}
