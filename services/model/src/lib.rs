//! The vehicle model: the one home of the differential-drive kinematics.
//!
//! The estimator, the controller and the simulator all use these functions, so that the HIL
//! rig agrees with the vehicle and not only with itself. Units are SI; frames are REP-103
//! (x forward, y left, theta counter-clockwise from the world x axis).
//!
//! Notation of Pratama et al.: r is the wheel radius, b the *half* track (the distance from
//! the vehicle's centre to each wheel), phi_R / phi_L the right / left wheel angles.
//!
//! Corrections to the paper:
//! - Eq. (12) describes b as "the distance between the left and right wheels", while eq. (3)
//!   (and the paper's own Fig. 3 text) uses it as the distance between each wheel and the
//!   centre. Eq. (3) is the kinematics; b is the half track everywhere here.
//! - Eq. (41), printed as the inverse of eq. (3), is not its inverse (its rows are not even
//!   the same wheel: [1/r, -b/(2r); b/r, b/(2r)]). The true inverse of eq. (3) is
//!   phi_R' = (V + b omega) / r, phi_L' = (V - b omega) / r: [`DiffDrive::wheel_speeds`].

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use core::f64::consts::PI;

/// Geometry of a differential-drive vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    /// Wheel radius r, m.
    pub wheel_radius: f64,
    /// Half track b (centre to each wheel), m.
    pub half_track: f64,
}

/// Body velocities (V, omega).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Forward velocity V, m/s.
    pub v: f64,
    /// Angular velocity omega, rad/s.
    pub omega: f64,
}

/// A pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
}

impl Pose2 {
    /// The pose a fraction `f` of the way from `self` (0) to `to` (1): position linearly,
    /// heading along the shorter arc, wrapped to (-pi, pi]. The one interpolation of poses
    /// (truth at an estimate's time in the replay's and the report's error figures).
    pub fn lerp(self, to: Pose2, f: f64) -> Pose2 {
        Pose2 {
            x: self.x + f * (to.x - self.x),
            y: self.y + f * (to.y - self.y),
            theta: wrap_angle(self.theta + f * wrap_angle(to.theta - self.theta)),
        }
    }
}

/// Wheel quantities, right and left (angles in rad, or angular velocities in rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wheels {
    /// Right wheel.
    pub right: f64,
    /// Left wheel.
    pub left: f64,
}

impl DiffDrive {
    /// Body twist from wheel angular velocities, eq. (3):
    /// V = r/2 (phi_R' + phi_L'), omega = r/(2b) (phi_R' - phi_L').
    pub fn twist(&self, wheels: Wheels) -> Twist {
        let r = self.wheel_radius;
        Twist {
            v: r / 2.0 * (wheels.right + wheels.left),
            omega: r / (2.0 * self.half_track) * (wheels.right - wheels.left),
        }
    }

    /// Wheel angular velocities for a body twist: the true inverse of eq. (3)
    /// (eq. (41) as printed is not): phi_R' = (V + b omega)/r, phi_L' = (V - b omega)/r.
    pub fn wheel_speeds(&self, twist: Twist) -> Wheels {
        let (r, b) = (self.wheel_radius, self.half_track);
        Wheels {
            right: (twist.v + b * twist.omega) / r,
            left: (twist.v - b * twist.omega) / r,
        }
    }

    /// Displacement (delta s, delta theta) from wheel angle increments, eq. (6).
    pub fn displacement(&self, dphi: Wheels) -> (f64, f64) {
        let t = self.twist(dphi);
        (t.v, t.omega)
    }

    /// Pose after wheel increments `dphi`, eqs. (4)-(6): the heading used for the
    /// translation is the one at the middle of the step (theta + delta theta / 2), which is
    /// what eqs. (15) and (17) linearise; eq. (5) prints theta + delta theta, a first-order
    /// difference that eqs. (15)/(17) do not match. The result's heading is wrapped to
    /// (-pi, pi].
    pub fn integrate(&self, pose: Pose2, dphi: Wheels) -> Pose2 {
        let (ds, dtheta) = self.displacement(dphi);
        let mid = pose.theta + dtheta / 2.0;
        Pose2 {
            x: pose.x + ds * mid.cos(),
            y: pose.y + ds * mid.sin(),
            theta: wrap_angle(pose.theta + dtheta),
        }
    }
}

/// Integrates eq. (2) exactly over `dt` for a constant twist (arc of a circle), for the
/// simulator's fine-step integration.
pub fn integrate_twist(pose: Pose2, twist: Twist, dt: f64) -> Pose2 {
    let dtheta = twist.omega * dt;
    let (dx, dy) = if dtheta.abs() < 1e-9 {
        let mid = pose.theta + dtheta / 2.0;
        (twist.v * dt * mid.cos(), twist.v * dt * mid.sin())
    } else {
        let radius = twist.v / twist.omega;
        (
            radius * ((pose.theta + dtheta).sin() - pose.theta.sin()),
            -radius * ((pose.theta + dtheta).cos() - pose.theta.cos()),
        )
    };
    Pose2 {
        x: pose.x + dx,
        y: pose.y + dy,
        theta: wrap_angle(pose.theta + dtheta),
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let mut w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w -= 2.0 * PI;
    }
    w
}

/// The body's rectangle, centred on the vehicle's reference point shifted by
/// `axle_offset` (positive: the body centre lies behind the axle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Length along x, m.
    pub length: f64,
    /// Width along y, m.
    pub width: f64,
    /// Distance of the body centre behind the reference point (the axle centre), m.
    pub axle_offset: f64,
}

impl Footprint {
    /// Radius of the circle around the reference point that contains the whole body.
    pub fn circumradius(&self) -> f64 {
        let front = self.length / 2.0 - self.axle_offset;
        let back = self.length / 2.0 + self.axle_offset;
        front.abs().max(back.abs()).hypot(self.width / 2.0)
    }

    /// The four corners in the world frame for a vehicle at `pose`, counter-clockwise from
    /// front-left.
    pub fn corners(&self, pose: Pose2) -> [(f64, f64); 4] {
        let (s, c) = pose.theta.sin_cos();
        let front = self.length / 2.0 - self.axle_offset;
        let back = -self.length / 2.0 - self.axle_offset;
        let half = self.width / 2.0;
        [(front, half), (back, half), (back, -half), (front, -half)]
            .map(|(bx, by)| (pose.x + c * bx - s * by, pose.y + s * bx + c * by))
    }
}

#[cfg(test)]
mod test {

    use super::*;
    use proptest::prelude::*;

    const PAPER: DiffDrive = DiffDrive {
        wheel_radius: 0.09,
        half_track: 0.3,
    };

    #[test]
    fn lerp_takes_the_shorter_arc() {
        let a = Pose2 {
            x: 0.0,
            y: 0.0,
            theta: 3.0,
        };
        let b = Pose2 {
            x: 2.0,
            y: -4.0,
            theta: -3.0,
        };
        let m = a.lerp(b, 0.5);
        assert!((m.x - 1.0).abs() < 1e-12 && (m.y + 2.0).abs() < 1e-12);
        // 3.0 and -3.0 are 0.28 rad apart across pi, not 6 rad across 0.
        assert!(
            (m.theta.abs() - core::f64::consts::PI).abs() < 1e-9,
            "{}",
            m.theta
        );
        assert_eq!(a.lerp(b, 0.0), a);
        assert!((a.lerp(b, 1.0).theta - b.theta).abs() < 1e-12);
    }

    #[test]
    fn straight_and_turning_on_the_spot() {
        let t = PAPER.twist(Wheels {
            right: 10.0,
            left: 10.0,
        });
        assert!((t.v - 0.9).abs() < 1e-12 && t.omega == 0.0);
        let t = PAPER.twist(Wheels {
            right: 1.0,
            left: -1.0,
        });
        assert_eq!(t.v, 0.0);
        assert!((t.omega - 0.09 / 0.3).abs() < 1e-12);
    }

    #[test]
    fn eq_41_as_printed_is_not_the_inverse_of_eq_3() {
        // Eq. (41): [phi_L'; phi_R'] = [1/r, -b/(2r); b/r, b/(2r)] [V; omega].
        let (r, b) = (PAPER.wheel_radius, PAPER.half_track);
        let (v, omega) = (0.3, 0.2);
        let printed_left = v / r - b / (2.0 * r) * omega;
        let printed_right = b / r * v + b / (2.0 * r) * omega;
        let back = PAPER.twist(Wheels {
            right: printed_right,
            left: printed_left,
        });
        assert!((back.v - v).abs() > 0.05 || (back.omega - omega).abs() > 0.05);
        // The true inverse gives the twist back.
        let back = PAPER.twist(PAPER.wheel_speeds(Twist { v, omega }));
        assert!((back.v - v).abs() < 1e-12 && (back.omega - omega).abs() < 1e-12);
    }

    #[test]
    fn a_full_turn_in_place_returns_to_the_start() {
        // Right wheel forward, left backward: a full turn needs b*2pi/r rad per wheel.
        let turn = PAPER.half_track * 2.0 * PI / PAPER.wheel_radius;
        let mut pose = Pose2::default();
        for _ in 0..1000 {
            pose = PAPER.integrate(
                pose,
                Wheels {
                    right: turn / 1000.0,
                    left: -turn / 1000.0,
                },
            );
        }
        assert!(pose.x.abs() < 1e-9 && pose.y.abs() < 1e-9);
        assert!(wrap_angle(pose.theta).abs() < 1e-9);
    }

    #[test]
    fn footprint_corners() {
        let f = Footprint {
            length: 1.0,
            width: 0.6,
            axle_offset: 0.0,
        };
        let c = f.corners(Pose2 {
            x: 1.0,
            y: 2.0,
            theta: PI / 2.0,
        });
        let expect = [(0.7, 2.5), (0.7, 1.5), (1.3, 1.5), (1.3, 2.5)];
        for (a, b) in c.iter().zip(expect) {
            assert!(
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
                "{c:?}"
            );
        }
        assert!((f.circumradius() - 0.5f64.hypot(0.3)).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn wheel_speeds_invert_twist(v in -2.0f64..2.0, omega in -3.0f64..3.0) {
            let back = PAPER.twist(PAPER.wheel_speeds(Twist { v, omega }));
            prop_assert!((back.v - v).abs() < 1e-9);
            prop_assert!((back.omega - omega).abs() < 1e-9);
        }

        #[test]
        fn wrap_is_in_range_and_equivalent(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
            prop_assert!(((a - w) / (2.0 * PI)).round() * 2.0 * PI - (a - w) < 1e-9);
        }

        #[test]
        fn small_steps_match_the_exact_arc(v in -1.0f64..1.0, omega in -1.0f64..1.0, th in -3.0f64..3.0) {
            let start = Pose2 { x: 0.5, y: -0.5, theta: th };
            let exact = integrate_twist(start, Twist { v, omega }, 1.0);
            let mut p = start;
            let w = PAPER.wheel_speeds(Twist { v, omega });
            for _ in 0..1000 {
                p = PAPER.integrate(p, Wheels { right: w.right / 1000.0, left: w.left / 1000.0 });
            }
            prop_assert!((p.x - exact.x).abs() < 1e-6 && (p.y - exact.y).abs() < 1e-6);
            prop_assert!(wrap_angle(p.theta - exact.theta).abs() < 1e-9);
        }
    }
}
