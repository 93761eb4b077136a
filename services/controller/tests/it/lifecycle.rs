//! The controller's lifecycle: staleness, time steps, re-anchoring, goal handling.

use super::sim::{PERIOD, plant};
use agv_controller::{Command, Controller, Params, PieceKind, SetPathError, State, StepFault};
use agv_model::{Pose2, Wheels, wrap_angle};
use core::f64::consts::PI;

/// Drives the controller in closed loop for `seconds` (or until the goal is reached and the
/// wheels are at rest); returns the last command.
fn drive(c: &mut Controller, pose: &mut Pose2, t: &mut f64, seconds: f64) -> Command {
    let params = *c.params();
    let mut cmd = Command::default();
    let steps = (seconds / PERIOD).round() as usize;
    for _ in 0..steps {
        cmd = c.step(*t, *pose, *t);
        if cmd.state == State::GoalReached && cmd.wheels == Wheels::default() {
            break;
        }
        *pose = plant(&params, *pose, &cmd);
        *t += PERIOD;
    }
    cmd
}

fn peak(w: Wheels) -> f64 {
    w.right.abs().max(w.left.abs())
}

fn straight(c: &mut Controller) {
    c.set_path([(0.0, 0.0), (10.0, 0.0)], 0.0, 1, 0.0).unwrap();
}

#[test]
fn stale_pose_gives_a_zero_command_at_once() {
    let p = Params::paper();
    let mut c = Controller::new(p).unwrap();
    straight(&mut c);
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    let cmd = drive(&mut c, &mut pose, &mut t, 5.0);
    assert!(cmd.v > 0.25, "moving at speed: {cmd:?}");
    // The newest pose is 60 ms old (deadline 50 ms).
    let cmd = c.step(t, pose, t - 0.06);
    assert_eq!(cmd.state, State::Stale);
    assert_eq!(cmd.wheels, Wheels::default());
    assert_eq!((cmd.v, cmd.omega), (0.0, 0.0));
    assert!(
        matches!(cmd.fault, Some(StepFault::PoseStale { age_s }) if (age_s - 0.06).abs() < 1e-9)
    );
    // Fresh again: tracking resumes from rest, through the acceleration limit.
    t += PERIOD;
    let cmd = c.step(t, pose, t);
    assert_eq!(cmd.state, State::Tracking);
    assert!(peak(cmd.wheels) <= p.max_wheel_accel_rad_s2 * PERIOD + 1e-12);
    // A pose stamped in the future beyond the deadline (clocks disagree) is refused too.
    let cmd = c.step(t + PERIOD, pose, t + 1.0);
    assert_eq!(cmd.state, State::Stale);
}

#[test]
fn non_finite_inputs_stop_the_vehicle() {
    let mut c = Controller::new(Params::paper()).unwrap();
    straight(&mut c);
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    drive(&mut c, &mut pose, &mut t, 3.0);
    let bad = Pose2 {
        x: f64::NAN,
        ..pose
    };
    let cmd = c.step(t, bad, t);
    assert_eq!(
        (cmd.state, cmd.fault),
        (State::Stale, Some(StepFault::NonFinitePose))
    );
    assert_eq!(cmd.wheels, Wheels::default());
    let cmd = c.step(f64::NAN, pose, t);
    assert_eq!(
        (cmd.state, cmd.fault),
        (State::Stale, Some(StepFault::NonFiniteTime))
    );
    let cmd = c.step(t + PERIOD, pose, f64::INFINITY);
    assert_eq!(
        (cmd.state, cmd.fault),
        (State::Stale, Some(StepFault::NonFinitePoseStamp))
    );
}

#[test]
fn stale_path_stops_when_it_has_a_deadline() {
    let p = Params {
        path_timeout_s: Some(1.0),
        ..Params::paper()
    };
    let mut c = Controller::new(p).unwrap();
    straight(&mut c);
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    let cmd = drive(&mut c, &mut pose, &mut t, 0.99);
    assert_eq!(cmd.state, State::Tracking);
    let cmd = c.step(1.2, pose, 1.2);
    assert_eq!(cmd.state, State::Stale);
    assert!(matches!(cmd.fault, Some(StepFault::PathStale { .. })));
    assert_eq!(cmd.wheels, Wheels::default());
    // A new path clears it.
    c.set_path([(0.0, 0.0), (10.0, 0.0)], 0.0, 2, 1.2).unwrap();
    assert_eq!(c.step(1.21, pose, 1.21).state, State::Tracking);
}

#[test]
fn time_that_does_not_advance_holds_the_command() {
    let mut c = Controller::new(Params::paper()).unwrap();
    straight(&mut c);
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    drive(&mut c, &mut pose, &mut t, 2.0);
    let before = c.step(t, pose, t);
    let progress = before.reference.progress_m;
    // Same time again (dt = 0), then earlier (dt < 0): held, reported, not stopped.
    let again = c.step(t, pose, t);
    assert_eq!(again.wheels, before.wheels);
    assert_eq!(again.reference.progress_m, progress);
    assert!(matches!(again.fault, Some(StepFault::TimeNotAdvancing { dt_s }) if dt_s == 0.0));
    let back = c.step(t - 0.5, pose, t - 0.5);
    assert_eq!(back.wheels, before.wheels);
    assert!(matches!(back.fault, Some(StepFault::TimeNotAdvancing { dt_s }) if dt_s < 0.0));
    assert_eq!(back.state, State::Tracking);
    // A gap longer than the pose deadline is clamped to it.
    let gap = c.step(t + 0.5, pose, t + 0.5);
    assert!(matches!(gap.fault, Some(StepFault::TimeGap { dt_s }) if (dt_s - 1.0).abs() < 1e-9));
    assert!(gap.reference.progress_m - progress <= 0.3 * 0.05 + 1e-9);
}

#[test]
fn new_path_reanchors_at_the_closest_point() {
    let mut c = Controller::new(Params::paper()).unwrap();
    straight(&mut c);
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    drive(&mut c, &mut pose, &mut t, 8.0);
    let old = c.reference().unwrap();
    assert!(pose.x > 1.5, "{pose:?}");
    // A replan that starts back at the origin, 10 cm to the left: the reference restarts
    // at the vehicle's projection onto it, at the speed it had.
    c.set_path([(0.0, 0.1), (4.0, 0.1), (4.0, 4.0)], PI / 2.0, 2, t)
        .unwrap();
    t += PERIOD;
    let cmd = c.step(t, pose, t);
    assert_eq!(cmd.plan_id, 2);
    assert_eq!(cmd.state, State::Tracking);
    let r = cmd.reference;
    assert!(
        (r.pose.x - pose.x).abs() < 1e-9 && (r.pose.y - 0.1).abs() < 1e-9,
        "{r:?}"
    );
    assert!(
        (r.v - old.v).abs() < 0.01,
        "speed kept: {} -> {}",
        old.v,
        r.v
    );
    assert!((cmd.e1.abs()) < 0.01 && (cmd.e2 - 0.1).abs() < 0.01);
    // A path far from the vehicle starts at its first point.
    c.set_path([(0.0, 5.0), (4.0, 5.0)], 0.0, 3, t).unwrap();
    t += PERIOD;
    let r = c.step(t, pose, t).reference;
    assert!(
        r.pose.x.abs() < 1e-9 && (r.pose.y - 5.0).abs() < 1e-9,
        "{r:?}"
    );
}

#[test]
fn refused_path_goes_idle_and_ramps_down() {
    let p = Params::paper();
    let mut c = Controller::new(p).unwrap();
    straight(&mut c);
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    let moving = drive(&mut c, &mut pose, &mut t, 5.0);
    assert_eq!(c.set_path([], 0.0, 2, t), Err(SetPathError::Empty));
    let cmd = c.step(t, pose, t);
    assert_eq!(cmd.state, State::Idle);
    // Through the acceleration limit, not at once.
    assert!(peak(cmd.wheels) > 0.0);
    assert!(peak(moving.wheels) - peak(cmd.wheels) <= p.max_wheel_accel_rad_s2 * PERIOD + 1e-9);
    let cmd = drive(&mut c, &mut pose, &mut t, 1.0);
    assert_eq!((cmd.state, cmd.wheels), (State::Idle, Wheels::default()));
    assert_eq!(
        c.set_path([(0.0, 0.0), (f64::NAN, 1.0)], 0.0, 3, t),
        Err(SetPathError::NonFinitePoint { index: 1 })
    );
    assert_eq!(
        c.set_path([(0.0, 0.0)], f64::NAN, 4, t),
        Err(SetPathError::NonFiniteGoalHeading)
    );
    assert_eq!(
        c.set_path([(0.0, 0.0)], 0.0, 5, f64::NAN),
        Err(SetPathError::NonFiniteStamp)
    );
    assert_eq!(c.step(t + PERIOD, pose, t + PERIOD).state, State::Idle);
}

fn reaches(
    points: &[(f64, f64)],
    goal: f64,
    start: Pose2,
    max_s: f64,
) -> (Pose2, Command, Vec<Command>) {
    let p = Params::paper();
    let mut c = Controller::new(p).unwrap();
    c.set_path(points.iter().copied(), goal, 1, 0.0).unwrap();
    let (mut pose, mut t) = (start, 0.0);
    let mut log = Vec::new();
    for _ in 0..(max_s / PERIOD) as usize {
        let cmd = c.step(t, pose, t);
        log.push(cmd);
        if cmd.state == State::GoalReached && cmd.wheels == Wheels::default() {
            break;
        }
        pose = plant(&p, pose, &cmd);
        t += PERIOD;
    }
    let last = *log.last().unwrap();
    assert_eq!(
        last.state,
        State::GoalReached,
        "{points:?} from {start:?}: {last:?}"
    );
    let end = points.last().unwrap();
    assert!((pose.x - end.0).hypot(pose.y - end.1) <= p.goal_position_tolerance_m);
    assert!(wrap_angle(goal - pose.theta).abs() <= p.goal_heading_tolerance_rad);
    (pose, last, log)
}

#[test]
fn turns_in_place_to_the_goal_heading() {
    let (_, _, log) = reaches(&[(0.0, 0.0), (2.0, 0.0)], PI / 2.0, Pose2::default(), 60.0);
    let turning: Vec<&Command> = log
        .iter()
        .filter(|c| c.reference.kind == PieceKind::Turn && c.state == State::Tracking)
        .collect();
    assert!(turning.len() > 100);
    assert!(turning.iter().all(|c| c.reference.v == 0.0));
    assert!(turning.iter().any(|c| c.omega > 0.5));
}

#[test]
fn aligns_first_when_facing_away_from_the_path() {
    let start = Pose2 {
        x: 0.0,
        y: 0.0,
        theta: PI,
    };
    let (_, _, log) = reaches(&[(0.0, 0.0), (2.0, 0.0)], 0.0, start, 60.0);
    assert_eq!(log[0].reference.kind, PieceKind::Turn);
    // It never backs away along the path.
    assert!(log.iter().all(|c| c.v > -0.01), "drove backwards");
}

#[test]
fn sharp_corners_and_reversals_are_followed() {
    reaches(
        &[(0.0, 0.0), (2.0, 0.0), (0.0, 0.0)],
        PI,
        Pose2::default(),
        60.0,
    );
    reaches(
        &[(0.0, 0.0), (1.6, 0.0), (0.4, 1.2), (0.4, 2.0)],
        PI / 2.0,
        Pose2::default(),
        60.0,
    );
}

#[test]
fn single_point_and_duplicate_points() {
    // A single point 1 m away: joined from the vehicle.
    reaches(&[(1.0, 1.0)], 0.0, Pose2::default(), 60.0);
    // Already there: turns in place.
    reaches(&[(0.0, 0.0)], 2.0, Pose2::default(), 60.0);
    // Duplicates are dropped.
    reaches(
        &[
            (0.0, 0.0),
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (1.0, 1.0),
        ],
        PI / 2.0,
        Pose2::default(),
        60.0,
    );
}

#[test]
fn lateral_error_at_the_end_is_removed_by_a_final_approach() {
    // During the final turn in place the vehicle is displaced 6 cm sideways (a wheel slip,
    // or a localisation jump): when the reference finishes, |e2| = 6 cm, which eq. (40)
    // cannot remove at V_r = 0. The controller approaches the goal again.
    let p = Params::paper();
    let mut c = Controller::new(p).unwrap();
    c.set_path([(0.0, 0.0), (2.0, 0.0)], PI / 2.0, 1, 0.0)
        .unwrap();
    let (mut pose, mut t) = (Pose2::default(), 0.0);
    let (mut pushed, mut approached) = (false, false);
    let mut prev = Command::default();
    for _ in 0..6000 {
        let cmd = c.step(t, pose, t);
        // The reference restarts (its progress drops) on the step it would have finished.
        approached |= cmd.reference.progress_m < prev.reference.progress_m - 1e-9;
        if cmd.state == State::GoalReached && cmd.wheels == Wheels::default() {
            break;
        }
        pose = plant(&p, pose, &cmd);
        // Near the end of the turn, when +x is the vehicle's right.
        if !pushed && cmd.reference.kind == PieceKind::Turn && pose.theta > 1.4 {
            pose.x += 0.06;
            pushed = true;
        }
        prev = cmd;
        t += PERIOD;
    }
    assert!(pushed && approached);
    assert_eq!(c.state(), State::GoalReached);
    assert!(
        (pose.x - 2.0).hypot(pose.y) <= p.goal_position_tolerance_m,
        "{pose:?}"
    );
    assert!(wrap_angle(PI / 2.0 - pose.theta).abs() <= p.goal_heading_tolerance_rad);
}
