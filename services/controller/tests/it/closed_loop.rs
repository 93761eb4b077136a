//! Closed-loop simulation: Lyapunov monotonicity (eq. 38), convergence from the paper's
//! initial offset (Table 1, Fig. 14), goal reached on a paper-like path.
//!
//! Figures are printed; run with `cargo test -p agv-controller --test it closed_loop --
//! --nocapture` to see them.
//!
//! # Corners
//!
//! The argument of eqs. (38)-(40), `dV_L/dt = -k1 e1^2 - (k3/k2) sin^2 e3 <= 0`, needs a
//! reference that is itself a trajectory of the model (eq. 2). The paper's polyline
//! reference is not one at its corners (theta_r jumps while the position goes straight on),
//! so there V_L jumps up (Fig. 14 shows e1 and e3 rising at every change of direction). The
//! reference here is built of model trajectories only (lines, stepped-curvature arcs, turns
//! in place), and the law uses the reference twist averaged over the coming period (the
//! exact feed-forward of a sampled system). Hence, with ideal actuators, V_L does not
//! increase *anywhere*, corners included: no cycle is excluded.
//!
//! What remains are the actuator limits, which the Lyapunov argument ignores: wherever the
//! wheel-speed or acceleration limit shapes the command, the applied twist is not the law's
//! and V_L may rise. With the paper's vehicle (8 rad/s, 8 rad/s^2) this happens where
//! omega_r changes at corners (each curvature step of a blend asks for a wheel-speed step
//! that takes a few cycles to slew), and nowhere else. Those cycles, and only those, are
//! excluded in the second test, and counted.

use super::sim::*;
use agv_controller::{Params, State};

/// Numerical tolerance on a V_L increase between two cycles. Measured largest step on these
/// paths: -9.7e-17 (it never increases). A curvature step inside a period leaves a residue
/// of order |e| (v dt)^2 times the step, which reached +2.5e-9 in development runs with
/// stepped blends on a densely sampled curve (now single arcs there).
const TOL: f64 = 1e-8;

#[test]
fn lyapunov_never_increases_with_ideal_actuators() {
    for case in cases() {
        let log = run(ideal(), &case, START, 120.0);
        let mut worst = (f64::NEG_INFINITY, 0.0, 0.0);
        for (t, inc, before, limited) in lyapunov_steps(&log) {
            assert!(
                !limited,
                "{}: the ideal actuators limited at t = {t}",
                case.name
            );
            assert!(
                inc <= TOL,
                "{}: V_L rose by {inc:.3e} (from {before:.3e}) at t = {t:.2}",
                case.name
            );
            if inc > worst.0 {
                worst = (inc, t, before);
            }
        }
        println!(
            "ideal, {}: V_L(0) = {:.4}, worst step {:+.2e} at t = {:.2} s (V_L = {:.2e}), {} cycles",
            case.name,
            log[0].cmd.lyapunov,
            worst.0,
            worst.1,
            worst.2,
            log.len()
        );
        assert_eq!(
            log.last().unwrap().cmd.state,
            State::GoalReached,
            "{}",
            case.name
        );
    }
}

#[test]
fn lyapunov_decreases_whenever_the_limits_are_inactive() {
    for case in cases() {
        let log = run(Params::paper(), &case, START, 120.0);
        let (mut limited_cycles, mut worst_limited, mut worst_free) =
            (0, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (t, inc, before, limited) in lyapunov_steps(&log) {
            if limited {
                limited_cycles += 1;
                worst_limited = worst_limited.max(inc);
            } else {
                assert!(
                    inc <= TOL,
                    "{}: V_L rose by {inc:.3e} (from {before:.3e}) at t = {t:.2} with no limit active",
                    case.name
                );
                worst_free = worst_free.max(inc);
            }
        }
        println!(
            "paper limits, {}: worst step {:+.2e} over {} unlimited cycles; {} limited cycles (worst step there {:+.2e})",
            case.name,
            worst_free,
            log.len() - limited_cycles,
            limited_cycles,
            worst_limited
        );
    }
}

#[test]
fn errors_converge_from_the_paper_initial_offset() {
    for case in cases() {
        let log = run(Params::paper(), &case, START, 120.0);
        let first = log[0].cmd;
        let settle_1cm = settling_time(&log, 0.01, 0.02);
        let late = |c: &&Cycle| c.t >= 20.0 && c.cmd.state == State::Tracking;
        let max_late = |f: fn(&Cycle) -> f64| log.iter().filter(late).map(f).fold(0.0, f64::max);
        let (e1, e2, e3) = (
            max_late(|c| c.cmd.e1.abs()),
            max_late(|c| c.cmd.e2.abs()),
            max_late(|c| c.cmd.e3.abs()),
        );
        let (dist, heading) = goal_error(&log, &case);
        println!(
            "paper limits, {}: e(0) = ({:.3}, {:.3}, {:.3}); |e| < 1 cm / 0.02 rad from t = {:.2} s; \
             max after 20 s |e1| {:.4} |e2| {:.4} |e3| {:.4}; goal error {:.4} m {:+.4} rad at t = {:.2} s",
            case.name,
            first.e1,
            first.e2,
            first.e3,
            settle_1cm.unwrap_or(f64::NAN),
            e1,
            e2,
            e3,
            dist,
            heading,
            log.last().unwrap().t
        );
        // The paper's initial offset: e2 = 0.4 m (0.4007 on the curve, which bends towards
        // the vehicle's projection).
        assert!(
            (first.e2 - 0.4).abs() < 0.001,
            "{}: e2(0) = {}",
            case.name,
            first.e2
        );
        // Fig. 14: "e2 is approaching zero after 20 s".
        assert!(
            settle_1cm.is_some_and(|t| t <= 23.0),
            "{}: {settle_1cm:?}",
            case.name
        );
        // After 20 s only corner transients remain (the grid path's last corner, at 21.5 s,
        // peaks at e3 = 0.024 rad while the acceleration limit slews the wheels).
        assert!(e1 < 0.01 && e2 < 0.01 && e3 < 0.03, "{}", case.name);
    }
}

#[test]
fn goal_reached_on_the_paper_like_path() {
    let case = paper_like();
    let p = Params::paper();
    let log = run(p, &case, START, 120.0);
    let last = log.last().unwrap();
    assert_eq!(last.cmd.state, State::GoalReached);
    assert_eq!(last.cmd.wheels, agv_model::Wheels::default());
    let (dist, heading) = goal_error(&log, &case);
    assert!(dist <= p.goal_position_tolerance_m, "{dist}");
    assert!(heading.abs() <= p.goal_heading_tolerance_rad, "{heading}");
    // The final turn in place: the path arrives northward, the goal faces east.
    let turning = log
        .iter()
        .filter(|c| c.cmd.reference.arrived && c.cmd.state == State::Tracking)
        .count();
    assert!(turning > 100, "{turning}");
    // Never beyond the wheel limit, never faster than the acceleration limit.
    for w in log.windows(2) {
        let (a, b) = (w[0].cmd.wheels, w[1].cmd.wheels);
        assert!(b.right.abs().max(b.left.abs()) <= p.max_wheel_speed_rad_s + 1e-12);
        let accel = (b.right - a.right).abs().max((b.left - a.left).abs()) / PERIOD;
        assert!(accel <= p.max_wheel_accel_rad_s2 + 1e-9, "{accel}");
    }
    println!(
        "paper-like path: goal reached at t = {:.2} s, {:.4} m and {:+.4} rad from the goal",
        last.t, dist, heading
    );
}
