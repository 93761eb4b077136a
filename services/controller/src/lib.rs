//! Reference generation and the Lyapunov-based backstepping tracking controller of Pratama
//! et al. (sections 5.2 and 6, eqs. 35-41, Table 1, Fig. 8), as a pure library: the pose, the
//! path, the time and hence the time step are arguments; there is no clock, no I/O, no
//! `unsafe`, and nothing allocates once [`Controller::new`] has sized the path buffers.
//!
//! The kinematics (eq. 3, its inverse, the exact arc integration) come from `agv-model`, the
//! one home of the vehicle model; this crate does not re-implement them.
//!
//! # Lifecycle
//!
//! [`Controller::new`] (parameters, validated) -> [`Controller::set_path`] (points, goal
//! heading, plan id, stamp; on every (re)plan) -> [`Controller::step`] (now, pose, pose
//! stamp) every control period, returning a [`Command`]: wheel speeds, V, omega, e1..e3,
//! the Lyapunov function, the reference, the [`State`] (Idle, Tracking, GoalReached, Stale, Held)
//! and the plan id. `step` never panics and never returns a NaN; a bad input is reported in
//! [`Command::fault`] and, if it makes the pose or path untrustworthy, stops the vehicle.
//!
//! # Where the paper is corrected or completed
//!
//! - **Eq. (35)**, the reference loop, never terminates when a step overshoots a waypoint (it
//!   switches segment only on exact equality), and its omega_r is a one-sample spike at
//!   corners. Here the reference advances by arc length across any number of segments,
//!   clamped at the end; corners are rounded by tangent blends of circular arcs whose
//!   curvature rises and falls in steps (or, when sharp, become a stop and a turn in place),
//!   so theta_r is continuous and omega_r finite and changes by bounded steps; V_r ramps up
//!   from rest, slows for tight corners and comes to rest at the end. The law uses the
//!   reference twist averaged over the coming period, i.e. eq. (35)'s own finite difference
//!   `(theta_r(k+1) - theta_r(k)) / dt` taken forward. See [`mod@reference`].
//! - **Eq. (36)**: e3 is wrapped to (-pi, pi] ([`tracking_error`]).
//! - **Eq. (41)** is printed as the inverse of eq. (3) but is not (its rows are not even the
//!   same wheel). The wheel speeds come from the true inverse,
//!   [`agv_model::DiffDrive::wheel_speeds`]: `phi_R' = (V + b omega) / r`,
//!   `phi_L' = (V - b omega) / r`.
//! - **Eqs. (38)-(40)** prove `dV_L/dt <= 0` only for a reference that is itself a trajectory
//!   of eq. (2). The paper's polyline reference is not (its heading jumps at each vertex
//!   while its position does not turn); the reference built here is one everywhere (lines,
//!   arcs and turns in place are integrated with the model), so the argument holds along
//!   the whole path, corners included, up to sampling and actuator limits (see the tests).
//! - The paper has no actuator limits, no goal condition and no watchdog; they are added:
//!   wheel-speed limit by common scaling (keeps the curvature), per-cycle acceleration
//!   limit, goal within position and heading tolerance after a final turn in place (with a
//!   final approach when a lateral error remains, which eq. (40) cannot remove at V_r = 0),
//!   and a pose deadline that stops the vehicle at once.
//!
//! # Measured (tests/it, `cargo test -p agv-controller --test it -- --nocapture`)
//!
//! From Table 1's start (1.65, -2, 0) with the path starting 0.4 m to its left (e2(0) =
//! 0.4 m, as in Fig. 14), V_r = 0.3 m/s, 10 ms period, 1 ms plant steps: with ideal
//! actuators V_L never increases on a straight line, an L, a smooth curve and a 40 cm grid
//! path (largest step -1e-16: it never rises); with the paper's vehicle (8 rad/s, 8 rad/s^2) it never
//! increases on cycles where no limit is active, and the errors stay within 1 cm and
//! 0.02 rad from 14-22 s on; the goal is reached within 2 mm and 0.011 rad (0.0003 rad on
//! the grid path, after its final turn in place).

//!
//! # For the `controller` process
//!
//! [`params_from_config`]: the vehicle configuration to [`Params`]; [`Node`] ([`mod@node`]):
//! the process's policy on its inputs (untrusted and stale poses, paths without a route),
//! driven by time and samples; [`mod@process`]: the process's loop around it (ports,
//! WaitSet dispatch, counters); `src/main.rs` reads the arguments and calls it.

#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod controller;
pub mod law;
pub mod node;
mod params;
pub mod process;
pub mod reference;

pub use controller::{Command, Controller, GOAL_SIGMAS, State, StepFault};
pub use law::{
    Gains, TrackingError, control_law, limit_wheel_acceleration, limit_wheel_speeds, lyapunov,
    tracking_error,
};
pub use node::{
    FieldChange, Node, NodeStats, PathOutcome, PoseFlow, Reply, position_sigma, tracking_state,
};
pub use params::{Params, ParamsError};
pub use reference::{
    Anchor, LoadedPath, PATH_CAPACITY, PieceKind, ReferencePath, ReferenceSample, SetPathError,
};

/// The controller's parameters from the vehicle configuration: r and b, the wheel-speed and
/// acceleration limits from `[vehicle]`; k1, k2, k3, V_r, the goal tolerances and the
/// largest position standard deviation moved on (`max_position_sigma_m`) from
/// `[controller]`; the pose deadline (`control.pose_timeout_s`) and the nominal period
/// (`control.period_s`) from `[control]`. What the configuration does not hold (the
/// reference's ramps and corner blends, the path deadline: none) is this crate's choice,
/// here. With the configuration's defaults this is [`Params::paper`]: Table 1 lives in the
/// configuration crate only.
pub fn params_from_config(c: &agv_config::Config) -> Params {
    let (v, k) = (&c.vehicle, &c.controller);
    Params {
        drive: agv_model::DiffDrive {
            wheel_radius: v.wheel_radius_m,
            half_track: v.half_track_m,
        },
        gains: Gains {
            k1: k.k1,
            k2: k.k2,
            k3: k.k3,
        },
        reference_speed_m_s: k.reference_speed_m_s,
        max_wheel_speed_rad_s: v.max_wheel_speed_rad_s,
        max_wheel_accel_rad_s2: v.max_wheel_accel_rad_s2,
        goal_position_tolerance_m: k.goal_position_tolerance_m,
        goal_heading_tolerance_rad: k.goal_heading_tolerance_rad,
        max_position_sigma_m: k.max_position_sigma_m,
        degraded_speed_m_s: k.degraded_speed_m_s,
        pose_timeout_s: c.control.pose_timeout_s,
        nominal_period_s: c.control.period_s,
        reference_accel_m_s2: 0.3,
        max_reference_omega_rad_s: 1.0,
        corner_blend_m: 0.2,
        corner_steps: 8,
        corner_omega_step_rad_s: 0.125,
        max_blend_angle_rad: 2.0 * core::f64::consts::PI / 3.0,
        initial_turn_angle_rad: core::f64::consts::PI / 2.0,
        reanchor_distance_m: 1.0,
        path_timeout_s: None,
    }
}

#[cfg(test)]
mod adapter_test {
    use super::*;

    #[test]
    fn the_shipped_defaults_are_the_paper_and_values_reach_the_parameters() {
        let c = agv_config::Config::default();
        let paper = Params::paper();
        // Table 1 of the paper, through the configuration's defaults.
        assert_eq!(
            (paper.gains.k1, paper.gains.k2, paper.gains.k3),
            (0.7, 6.0, 0.5)
        );
        assert_eq!(
            (paper.drive.wheel_radius, paper.drive.half_track),
            (0.09, 0.3)
        );
        assert_eq!(paper.reference_speed_m_s, 0.3);
        assert_eq!(paper.validate(), Ok(()));
        let mut c = c;
        c.controller.k2 = 4.0;
        c.controller.reference_speed_m_s = 0.2;
        c.control.pose_timeout_s = 0.1;
        c.vehicle.max_wheel_accel_rad_s2 = 5.0;
        let p = params_from_config(&c);
        assert_eq!((p.gains.k2, p.reference_speed_m_s), (4.0, 0.2));
        assert_eq!((p.pose_timeout_s, p.max_wheel_accel_rad_s2), (0.1, 5.0));
        assert_eq!(p.validate(), Ok(()));
    }
}
