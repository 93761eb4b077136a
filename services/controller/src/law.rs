//! The backstepping tracking law of section 6: tracking error (eq. 36), Lyapunov function
//! (eq. 38), control law (eq. 40) and the wheel-speed limits applied after the inverse of
//! eq. (3).
//!
//! These are pure functions of their arguments; [`crate::Controller`] chains them once per
//! cycle, and the tests call them directly.

use agv_model::{Pose2, Twist, Wheels, wrap_angle};

/// Gains of the control law, eq. (40).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// k1, 1/s: gain on the along-track error e1.
    pub k1: f64,
    /// k2, 1/m^2: gain on the cross-track error e2 (also the weight 1/k2 of the heading term
    /// of the Lyapunov function, eq. 38). Must be > 0.
    pub k2: f64,
    /// k3, 1/s: gain on the heading error e3.
    pub k3: f64,
}

impl Gains {
    /// The gains of Table 1 (k1 = 0.7, k2 = 6, k3 = 0.5), as the configuration's defaults
    /// hold them (`[controller]`; the one home of Table 1's values).
    pub fn paper() -> Gains {
        let k = agv_config::Controller::default();
        Gains {
            k1: k.k1,
            k2: k.k2,
            k3: k.k3,
        }
    }
}

impl Default for Gains {
    fn default() -> Self {
        Self::paper()
    }
}

/// The tracking error of eq. (36), expressed in the vehicle's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingError {
    /// e1, m: reference position ahead of the vehicle (along its heading).
    pub e1: f64,
    /// e2, m: reference position to the left of the vehicle.
    pub e2: f64,
    /// e3, rad: reference heading minus vehicle heading, wrapped to (-pi, pi].
    pub e3: f64,
}

/// Tracking error of eq. (36):
/// `[e1; e2; e3] = [cos th, sin th, 0; -sin th, cos th, 0; 0, 0, 1] [X_r - X; Y_r - Y; th_r - th]`,
/// with e3 wrapped to (-pi, pi] (the paper leaves the heading difference unwrapped, which
/// makes e3 jump by 2 pi when either heading crosses +-pi).
pub fn tracking_error(reference: Pose2, pose: Pose2) -> TrackingError {
    let (s, c) = pose.theta.sin_cos();
    let dx = reference.x - pose.x;
    let dy = reference.y - pose.y;
    TrackingError {
        e1: c * dx + s * dy,
        e2: -s * dx + c * dy,
        e3: wrap_angle(reference.theta - pose.theta),
    }
}

/// Lyapunov function of eq. (38): `V_L = 1/2 (e1^2 + e2^2) + (1 - cos e3) / k2`, k2 > 0.
///
/// Along a reference that is a trajectory of the kinematic model (eq. 2) and under the law
/// of eq. (40) with ideal actuators, its derivative is `-k1 e1^2 - (k3 / k2) sin^2 e3 <= 0`
/// (eq. 39 with eq. 40 substituted).
pub fn lyapunov(e: TrackingError, k2: f64) -> f64 {
    0.5 * (e.e1 * e.e1 + e.e2 * e.e2) + (1.0 - e.e3.cos()) / k2
}

/// Control law of eq. (40):
/// `V = V_r cos e3 + k1 e1`, `omega = omega_r + k2 V_r e2 + k3 sin e3`.
pub fn control_law(e: TrackingError, v_r: f64, omega_r: f64, gains: Gains) -> Twist {
    Twist {
        v: v_r * e.e3.cos() + gains.k1 * e.e1,
        omega: omega_r + gains.k2 * v_r * e.e2 + gains.k3 * e.e3.sin(),
    }
}

/// Limits both wheel speeds to `|w| <= max` by scaling them *together* by one factor, so that
/// the ratio of the wheels, hence the curvature omega / V of the path the vehicle drives,
/// is kept (clipping each wheel separately would change the curvature and steer off the
/// path). Returns the limited speeds and whether the limit was active.
///
/// A non-finite input gives zero wheel speeds (and `true`): a wheel command is never NaN.
pub fn limit_wheel_speeds(wheels: Wheels, max: f64) -> (Wheels, bool) {
    if !(wheels.right.is_finite() && wheels.left.is_finite()) {
        return (Wheels::default(), true);
    }
    let max = max.max(0.0);
    let peak = wheels.right.abs().max(wheels.left.abs());
    if peak <= max {
        return (wheels, false);
    }
    // peak > max >= 0, so peak > 0.
    let scale = max / peak;
    let limited = Wheels {
        right: (wheels.right * scale).clamp(-max, max),
        left: (wheels.left * scale).clamp(-max, max),
    };
    (limited, true)
}

/// Limits the change of the wheel speeds over one cycle of `dt` seconds to
/// `max_accel * dt` per wheel. The change vector is scaled as a whole (not clipped per
/// wheel), so the command moves along the straight line from `previous` to `desired` in
/// wheel space; as both ends lie within the wheel-speed limit, so does the result. Returns
/// the limited speeds and whether the limit was active.
///
/// `dt <= 0` (or NaN) allows no change: the previous command is held. A non-finite `desired`
/// is treated as a request to stop.
pub fn limit_wheel_acceleration(
    previous: Wheels,
    desired: Wheels,
    max_accel: f64,
    dt: f64,
) -> (Wheels, bool) {
    let desired = if desired.right.is_finite() && desired.left.is_finite() {
        desired
    } else {
        Wheels::default()
    };
    let step = if dt > 0.0 && max_accel > 0.0 {
        max_accel * dt
    } else {
        0.0
    };
    let dr = desired.right - previous.right;
    let dl = desired.left - previous.left;
    let peak = dr.abs().max(dl.abs());
    if peak <= step {
        return (desired, false);
    }
    let scale = step / peak;
    (
        Wheels {
            right: previous.right + dr * scale,
            left: previous.left + dl * scale,
        },
        true,
    )
}

#[cfg(test)]
mod test {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn error_is_in_the_vehicle_frame() {
        // Vehicle facing +y; the reference 1 m further along +y is 1 m ahead (e1).
        let pose = Pose2 {
            x: 0.0,
            y: 0.0,
            theta: PI / 2.0,
        };
        let r = Pose2 {
            x: 0.0,
            y: 1.0,
            theta: PI / 2.0,
        };
        let e = tracking_error(r, pose);
        assert!((e.e1 - 1.0).abs() < 1e-12 && e.e2.abs() < 1e-12 && e.e3.abs() < 1e-12);
        // A reference at -x is to the vehicle's left (e2 > 0).
        let r = Pose2 {
            x: -1.0,
            y: 0.0,
            theta: PI / 2.0,
        };
        let e = tracking_error(r, pose);
        assert!(e.e1.abs() < 1e-12 && (e.e2 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn e3_is_wrapped_across_pi() {
        let pose = Pose2 {
            x: 0.0,
            y: 0.0,
            theta: PI - 0.1,
        };
        let r = Pose2 {
            x: 0.0,
            y: 0.0,
            theta: -PI + 0.1,
        };
        assert!((tracking_error(r, pose).e3 - 0.2).abs() < 1e-12);
    }

    #[test]
    fn law_matches_eq_40() {
        let e = TrackingError {
            e1: 0.1,
            e2: -0.2,
            e3: 0.3,
        };
        let u = control_law(e, 0.3, 0.5, Gains::paper());
        assert!((u.v - (0.3 * 0.3f64.cos() + 0.7 * 0.1)).abs() < 1e-12);
        assert!((u.omega - (0.5 + 6.0 * 0.3 * -0.2 + 0.5 * 0.3f64.sin())).abs() < 1e-12);
    }

    #[test]
    fn lyapunov_is_zero_only_at_zero_error() {
        assert_eq!(lyapunov(TrackingError::default(), 6.0), 0.0);
        let v = lyapunov(
            TrackingError {
                e1: 0.0,
                e2: 0.0,
                e3: PI,
            },
            6.0,
        );
        assert!((v - 2.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn speed_limit_keeps_the_ratio() {
        let (w, hit) = limit_wheel_speeds(
            Wheels {
                right: 16.0,
                left: -4.0,
            },
            8.0,
        );
        assert!(hit);
        assert_eq!(w.right, 8.0);
        assert_eq!(w.left, -2.0);
        let (w, hit) = limit_wheel_speeds(
            Wheels {
                right: f64::NAN,
                left: 1.0,
            },
            8.0,
        );
        assert!(hit && w == Wheels::default());
    }

    #[test]
    fn acceleration_limit_holds_at_zero_dt() {
        let prev = Wheels {
            right: 1.0,
            left: 2.0,
        };
        let (w, hit) = limit_wheel_acceleration(prev, Wheels::default(), 8.0, 0.0);
        assert!(hit && w == prev);
        let (w, hit) = limit_wheel_acceleration(prev, prev, 8.0, 0.0);
        assert!(!hit && w == prev);
        let (w, hit) = limit_wheel_acceleration(Wheels::default(), prev, 8.0, 0.1);
        assert!(hit);
        assert!((w.left - 0.8).abs() < 1e-12 && (w.right - 0.4).abs() < 1e-12);
    }
}
