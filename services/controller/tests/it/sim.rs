//! Closed-loop simulation harness: the controller against the kinematic model of eq. (2)
//! (`agv_model::integrate_twist`, exact arcs) at 1 ms substeps of the 10 ms control period.
//! The wheels follow the command exactly (no motor lag, no slip): what is tested is the
//! controller, not the drives.

use agv_controller::{Command, Controller, Params, State};
use agv_model::{Pose2, Twist, integrate_twist, wrap_angle};
use core::f64::consts::PI;

/// Control period, s.
pub const PERIOD: f64 = 0.01;
/// Substeps of the plant per control period (1 ms).
pub const SUBSTEPS: usize = 10;

/// Table 1: the vehicle starts at (1.65, -2, 0).
pub const START: Pose2 = Pose2 {
    x: 1.65,
    y: -2.0,
    theta: 0.0,
};

/// Moves `pose` for one control period under the wheel speeds of `cmd`.
pub fn plant(params: &Params, pose: Pose2, cmd: &Command) -> Pose2 {
    let twist: Twist = params.drive.twist(cmd.wheels);
    let mut pose = pose;
    for _ in 0..SUBSTEPS {
        pose = integrate_twist(pose, twist, PERIOD / SUBSTEPS as f64);
    }
    pose
}

/// One control cycle of a run.
#[derive(Debug, Clone, Copy)]
pub struct Cycle {
    /// Time, s.
    pub t: f64,
    /// True pose at `t` (what the controller saw, without noise).
    pub pose: Pose2,
    /// The controller's output.
    pub cmd: Command,
}

/// A test path: points and goal heading.
#[derive(Debug, Clone)]
pub struct Case {
    /// Name for the report.
    pub name: &'static str,
    /// Points, m.
    pub points: Vec<(f64, f64)>,
    /// Goal heading, rad.
    pub goal_heading: f64,
}

/// The paper's initial offset, as in Fig. 14 (e2 large at t = 0 "since the initial position
/// is different with the initial reference position"): every path starts at (1.6, -1.6),
/// the centre of the 40 cm grid cell to the vehicle's left, so that at Table 1's start
/// (1.65, -2, 0) the reference anchors at e = (0, 0.4 m, 0) on the east-going paths and at
/// e = (-0.05 m, 0.4 m, 0.5 rad) on the north-east one.
pub fn cases() -> Vec<Case> {
    let curve = (0..=100)
        .map(|i| {
            // Half a circle of radius 2.4 m, sampled every 7.5 cm (a densely sampled curve).
            let a = -PI / 2.0 + f64::from(i) * PI / 100.0;
            (1.6 + 2.4 * a.cos(), 0.8 + 2.4 * a.sin())
        })
        .collect();
    vec![
        Case {
            name: "straight",
            points: vec![(1.6, -1.6), (8.0, -1.6)],
            goal_heading: 0.0,
        },
        Case {
            name: "straight, heading offset 0.5 rad",
            points: vec![(1.6, -1.6), (6.0, 0.8)],
            goal_heading: 2.4f64.atan2(4.4),
        },
        Case {
            name: "L",
            points: vec![(1.6, -1.6), (5.2, -1.6), (5.2, 2.0)],
            goal_heading: PI / 2.0,
        },
        Case {
            name: "smooth curve",
            points: curve,
            goal_heading: PI,
        },
        paper_like(),
    ]
}

/// A D* Lite-like path on the paper's 40 cm grid (Fig. 12): every cell centre from the
/// start to the goal, straight runs, 45 and 90 degree corners, and a goal heading that needs
/// a final turn in place (facing east at the goal, arriving northward).
pub fn paper_like() -> Case {
    let mut points = vec![(1.6, -1.6)];
    let mut at = (1.6, -1.6);
    // (dx, dy) grid steps: east x4, north-east x2, north x3, east x3, north-east x2, north x2.
    let moves: [((f64, f64), usize); 6] = [
        ((0.4, 0.0), 4),
        ((0.4, 0.4), 2),
        ((0.0, 0.4), 3),
        ((0.4, 0.0), 3),
        ((0.4, 0.4), 2),
        ((0.0, 0.4), 2),
    ];
    for ((dx, dy), n) in moves {
        for _ in 0..n {
            at = (at.0 + dx, at.1 + dy);
            points.push(at);
        }
    }
    Case {
        name: "paper-like grid path",
        points,
        goal_heading: 0.0,
    }
}

/// Parameters with actuators that never limit: the setting of the Lyapunov argument.
pub fn ideal() -> Params {
    Params {
        max_wheel_speed_rad_s: 1e3,
        max_wheel_accel_rad_s2: 1e6,
        ..Params::paper()
    }
}

/// Runs `case` from `start` until the goal is reached and the wheels are at rest, or
/// `max_s`.
pub fn run(params: Params, case: &Case, start: Pose2, max_s: f64) -> Vec<Cycle> {
    let mut c = Controller::new(params).unwrap();
    c.set_path(case.points.iter().copied(), case.goal_heading, 7, 0.0)
        .unwrap();
    let mut pose = start;
    let mut log = Vec::new();
    let steps = (max_s / PERIOD).round() as usize;
    for k in 0..=steps {
        let t = k as f64 * PERIOD;
        let cmd = c.step(t, pose, t);
        log.push(Cycle { t, pose, cmd });
        if cmd.state == State::GoalReached && cmd.wheels == agv_model::Wheels::default() {
            break;
        }
        pose = plant(&params, pose, &cmd);
    }
    log
}

/// Increase of the Lyapunov function from each tracking cycle to the next, with whether a
/// limit shaped the command applied in between: (t, increase, V_L before, limited).
pub fn lyapunov_steps(log: &[Cycle]) -> impl Iterator<Item = (f64, f64, f64, bool)> + '_ {
    log.windows(2)
        .filter(|w| w[0].cmd.state == State::Tracking && w[1].cmd.state == State::Tracking)
        .map(|w| {
            let limited = w[0].cmd.speed_limited || w[0].cmd.accel_limited;
            (
                w[1].t,
                w[1].cmd.lyapunov - w[0].cmd.lyapunov,
                w[0].cmd.lyapunov,
                limited,
            )
        })
}

/// First time after which |e1|, |e2| stay below `pos` (m) and |e3| below `ang` (rad) for
/// the rest of the tracking.
pub fn settling_time(log: &[Cycle], pos: f64, ang: f64) -> Option<f64> {
    let tracking: Vec<&Cycle> = log
        .iter()
        .filter(|c| c.cmd.state == State::Tracking)
        .collect();
    let bad = |c: &&Cycle| c.cmd.e1.abs() > pos || c.cmd.e2.abs() > pos || c.cmd.e3.abs() > ang;
    match tracking.iter().rposition(bad) {
        None => tracking.first().map(|c| c.t),
        Some(i) => tracking.get(i + 1).map(|c| c.t),
    }
}

/// Distance and heading error of the final pose to the goal.
pub fn goal_error(log: &[Cycle], case: &Case) -> (f64, f64) {
    let last = log.last().unwrap().pose;
    let goal = *case.points.last().unwrap();
    (
        (last.x - goal.0).hypot(last.y - goal.1),
        wrap_angle(case.goal_heading - last.theta),
    )
}
