//! Property tests: wheel-speed and acceleration limits, reference termination, and the
//! no-panic / no-NaN contract of `Controller::step`.

use agv_controller::{
    Controller, Params, ReferencePath, State, StepFault, limit_wheel_acceleration,
    limit_wheel_speeds,
};
use agv_model::{Pose2, Wheels, wrap_angle};
use core::f64::consts::PI;
use proptest::prelude::*;

fn wheels() -> impl Strategy<Value = Wheels> {
    (-50.0..50.0f64, -50.0..50.0f64).prop_map(|(right, left)| Wheels { right, left })
}

/// Finite and non-finite numbers, biased towards the interesting ones.
fn any_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -20.0..20.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => prop::num::f64::ANY,
        1 => -1e300..1e300f64,
    ]
}

fn path_points() -> impl Strategy<Value = Vec<(f64, f64)>> {
    // Points on a coarse grid, so that duplicates, collinear runs, reversals and 45/90
    // degree corners are common; some repeated on purpose.
    prop::collection::vec(((-8i32..8), (-8i32..8), 0usize..3), 1..16).prop_map(|v| {
        v.into_iter()
            .flat_map(|(x, y, repeat)| {
                std::iter::repeat_n((f64::from(x) * 0.4, f64::from(y) * 0.4), 1 + repeat)
            })
            .collect()
    })
}

#[derive(Debug, Clone)]
enum Op {
    Step {
        dt: f64,
        pose: Pose2,
        age: f64,
    },
    SetPath {
        points: Vec<(f64, f64)>,
        goal: f64,
        stamp_age: f64,
    },
    Clear,
}

fn op() -> impl Strategy<Value = Op> {
    let pose =
        (any_number(), any_number(), any_number()).prop_map(|(x, y, theta)| Pose2 { x, y, theta });
    let dt = prop_oneof![8 => Just(0.01), 1 => any_number(), 1 => 0.0..0.2f64];
    let age = prop_oneof![8 => Just(0.0), 1 => any_number(), 1 => 0.0..0.1f64];
    let points = prop_oneof![
        6 => path_points(),
        1 => Just(Vec::new()),
        1 => prop::collection::vec((any_number(), any_number()), 0..6),
    ];
    prop_oneof![
        20 => (dt, pose, age).prop_map(|(dt, pose, age)| Op::Step { dt, pose, age }),
        2 => (points, any_number(), prop_oneof![Just(0.0), any_number()])
            .prop_map(|(points, goal, stamp_age)| Op::SetPath { points, goal, stamp_age }),
        1 => Just(Op::Clear),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn wheel_speed_limit_keeps_curvature_and_never_exceeds(w in wheels(), max in 0.1..20.0f64) {
        let (lim, hit) = limit_wheel_speeds(w, max);
        prop_assert!(lim.right.abs() <= max && lim.left.abs() <= max);
        prop_assert_eq!(hit, w.right.abs().max(w.left.abs()) > max);
        if !hit {
            prop_assert_eq!(lim, w);
        }
        // One common factor in (0, 1]: same signs, same ratio, so the same curvature.
        prop_assert!(lim.right * w.right >= 0.0 && lim.left * w.left >= 0.0);
        let scale = w.right.abs().max(w.left.abs()).max(1.0);
        prop_assert!((lim.right * w.left - lim.left * w.right).abs() <= 1e-12 * scale * scale);
        let drive = Params::paper().drive;
        let (a, b) = (drive.twist(w), drive.twist(lim));
        prop_assert!((a.omega * b.v - a.v * b.omega).abs() <= 1e-12 * scale * scale);
    }

    #[test]
    fn acceleration_limit_bounds_the_change(
        prev in wheels(),
        desired in wheels(),
        accel in 0.1..20.0f64,
        dt in -0.05..0.1f64,
    ) {
        let (w, _) = limit_wheel_acceleration(prev, desired, accel, dt);
        let step = if dt > 0.0 { accel * dt } else { 0.0 };
        prop_assert!((w.right - prev.right).abs() <= step * (1.0 + 1e-12) + 1e-12);
        prop_assert!((w.left - prev.left).abs() <= step * (1.0 + 1e-12) + 1e-12);
        // On the segment from prev to desired: inside any box holding both.
        let max = prev.right.abs().max(prev.left.abs()).max(desired.right.abs()).max(desired.left.abs());
        prop_assert!(w.right.abs() <= max + 1e-12 && w.left.abs() <= max + 1e-12);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn reference_never_overshoots_the_end_and_terminates(
        points in path_points(),
        goal in -PI..PI,
        (x, y, theta) in (-4.0..4.0f64, -4.0..4.0f64, -PI..PI),
        initial_speed in 0.0..0.5f64,
        dt in 0.005..0.05f64,
    ) {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        let loaded = r.load(points.iter().copied(), goal).unwrap();
        prop_assert!(loaded.points >= 1);
        r.anchor(Pose2 { x, y, theta }, initial_speed).unwrap();
        let end = r.end_point().unwrap();
        let first = r.sample().unwrap();
        // Generous: the whole length at a tenth of the speed, plus per point two ramps and
        // a half turn at the largest turn rate.
        let bound_s = 10.0 * first.length_m / p.reference_speed_m_s
            + (points.len() as f64 + 2.0)
                * (4.0 * p.reference_speed_m_s / p.reference_accel_m_s2
                    + 2.0 * PI / p.max_reference_omega_rad_s)
            + 10.0;
        let bound = (bound_s / dt) as usize;
        let mut prev = first;
        let mut steps = 0;
        while !prev.finished {
            r.advance(dt);
            let s = r.sample().unwrap();
            prop_assert!(s.progress_m >= prev.progress_m - 1e-12);
            prop_assert!(s.progress_m <= s.length_m + 1e-9);
            prop_assert!(s.v >= 0.0 && s.v <= p.reference_speed_m_s + 1e-12);
            prop_assert!(s.omega.abs() <= p.max_reference_omega_rad_s + 1e-9);
            // The reference moves continuously: at most V_r dt per cycle (plus rounding).
            let jump = (s.pose.x - prev.pose.x).hypot(s.pose.y - prev.pose.y);
            prop_assert!(jump <= p.reference_speed_m_s * dt + 1e-9, "jump {}", jump);
            prev = s;
            steps += 1;
            prop_assert!(steps <= bound, "not finished after {} steps", steps);
        }
        prop_assert!((prev.pose.x - end.0).abs() < 1e-6 && (prev.pose.y - end.1).abs() < 1e-6);
        prop_assert!(wrap_angle(prev.pose.theta - wrap_angle(goal)).abs() < 1e-6);
        prop_assert_eq!(prev.v, 0.0);
        prop_assert_eq!(prev.omega, 0.0);
    }

    #[test]
    fn step_never_panics_and_never_returns_nan(ops in prop::collection::vec(op(), 1..120)) {
        let p = Params::paper();
        let mut c = Controller::new(p).unwrap();
        let mut now = 100.0;
        let mut plan = 0;
        for op in ops {
            match op {
                Op::Step { dt, pose, age } => {
                    now += dt;
                    let cmd = c.step(now, pose, now - age);
                    let numbers = [
                        cmd.wheels.right, cmd.wheels.left, cmd.v, cmd.omega, cmd.e1, cmd.e2,
                        cmd.e3, cmd.lyapunov, cmd.reference.pose.x, cmd.reference.pose.y,
                        cmd.reference.pose.theta, cmd.reference.v, cmd.reference.omega,
                        cmd.reference.progress_m, cmd.reference.length_m,
                    ];
                    prop_assert!(numbers.iter().all(|x| x.is_finite()), "{:?}", cmd);
                    prop_assert!(cmd.wheels.right.abs() <= p.max_wheel_speed_rad_s);
                    prop_assert!(cmd.wheels.left.abs() <= p.max_wheel_speed_rad_s);
                    if cmd.state == State::Stale {
                        prop_assert_eq!(cmd.wheels, Wheels::default());
                    }
                    if matches!(
                        cmd.fault,
                        Some(StepFault::PoseStale { .. } | StepFault::NonFinitePose)
                    ) {
                        prop_assert_eq!(cmd.state, State::Stale);
                    }
                    if !now.is_finite() {
                        now = 100.0;
                    }
                }
                Op::SetPath { points, goal, stamp_age } => {
                    plan += 1;
                    let _ = c.set_path(points, goal, plan, now - stamp_age);
                }
                Op::Clear => c.clear_path(),
            }
        }
    }
}
