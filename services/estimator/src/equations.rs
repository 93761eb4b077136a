//! The paper's models and their Jacobians as pure functions (section 4, eqs. 7-34).
//!
//! The kinematics themselves (eqs. 3-6, the motion model f of eq. 11) live in
//! [`agv_model::DiffDrive`]; this module only adds the derivatives the filter needs, the
//! range-bearing measurement model and its inverse. Every function here is tested against
//! finite differences (property tests in `tests/filter/jacobians.rs`).
//!
//! Frames are REP-103: x forward, y left, angles counter-clockwise; bearings are measured
//! from the vehicle's x axis and wrapped to (-pi, pi].

use agv_model::{DiffDrive, Pose2, Wheels, wrap_angle};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2};

/// Below this distance between the vehicle centre and a landmark (m) the bearing, and so the
/// measurement Jacobian of eqs. (27)-(28), is undefined: such a pair is skipped, not used.
pub const MIN_OBSERVATION_RANGE_M: f64 = 1e-3;

/// Jacobians of one prediction step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionJacobians {
    /// d x_v(k) / d x_v(k-1): the robot block of A_k of eq. (14), I + A_x of eq. (15).
    pub a: Matrix3<f64>,
    /// d x_v(k) / d u with u = (dphi_R, dphi_L): W_u of eqs. (16)-(17), corrected (see
    /// [`motion_jacobians`]).
    pub w: Matrix3x2<f64>,
}

/// Jacobians of the motion model f of eq. (11) (as integrated by
/// [`DiffDrive::integrate`]) at heading `theta` for wheel increments `dphi`.
///
/// - A: eqs. (14)-(15): I + A_x with A_x = [0 0 -ds sin(th_k); 0 0 ds cos(th_k); 0 0 0],
///   th_k = theta + dtheta/2, exactly as printed.
/// - W_u: eq. (17) as printed, `1/2 [cos - ds/b sin, cos + ds/b sin; sin + ds/b cos,
///   sin - ds/b cos; 2/b, -2/b]`, is the Jacobian with respect to the wheel *travel*
///   (r dphi) with b the *full* track (eq. (12)'s definition of b). With the paper's own
///   input u = (dphi_R, dphi_L) of eq. (12) and b the half track of eq. (3), the derivative
///   is `r/2 [cos - ds/(2b) sin, cos + ds/(2b) sin; sin + ds/(2b) cos, sin - ds/(2b) cos;
///   1/b, -1/b]`, which is what this returns (consistent with Q of eq. (18), which is in
///   wheel angles).
pub fn motion_jacobians(drive: &DiffDrive, theta: f64, dphi: Wheels) -> MotionJacobians {
    let (ds, dtheta) = drive.displacement(dphi);
    let (s, c) = (theta + dtheta / 2.0).sin_cos();
    let r = drive.wheel_radius;
    let b = drive.half_track;
    let q = ds / (2.0 * b);
    let h = r / 2.0;
    MotionJacobians {
        a: Matrix3::new(1.0, 0.0, -ds * s, 0.0, 1.0, ds * c, 0.0, 0.0, 1.0),
        w: Matrix3x2::new(
            h * (c - q * s),
            h * (c + q * s),
            h * (s + q * c),
            h * (s - q * c),
            h / b,
            -h / b,
        ),
    }
}

/// Process noise covariance Q_{k-1} of eq. (18): diag(k_r |dphi_R|, k_l |dphi_L|), rad^2.
pub fn process_noise(kr: f64, kl: f64, dphi: Wheels) -> Matrix2<f64> {
    Matrix2::new(kr * dphi.right.abs(), 0.0, 0.0, kl * dphi.left.abs())
}

/// The measurement model h of eq. (22): range and bearing `[rho, alpha]` of landmark
/// `landmark` (world x, y) seen from the vehicle centre at `pose`; alpha in (-pi, pi].
///
/// Eq. (22) prints tan^-1(dy/dx), which loses the quadrant; this is atan2(dy, dx).
/// `None` when the landmark is closer than [`MIN_OBSERVATION_RANGE_M`] (or not finite).
pub fn observe(pose: Pose2, landmark: Vector2<f64>) -> Option<Vector2<f64>> {
    let dx = landmark.x - pose.x;
    let dy = landmark.y - pose.y;
    let q = dx * dx + dy * dy;
    // Written so that NaN fails the test.
    if !(q >= MIN_OBSERVATION_RANGE_M * MIN_OBSERVATION_RANGE_M && q.is_finite()) {
        return None;
    }
    Some(Vector2::new(
        q.sqrt(),
        wrap_angle(dy.atan2(dx) - pose.theta),
    ))
}

/// Jacobians of h (eq. (22)): `(H_x, H_y)` of eqs. (27) and (28), with respect to the robot
/// pose (X, Y, theta) and to the landmark (x_i, y_i). Eqs. (27)-(28) are correct as
/// printed. The full H_k of eq. (26) is `[H_x 0 .. H_y .. 0]`: the filter uses the two blocks
/// directly instead of multiplying by the selection matrices F_x, F_y (whose printed layout
/// in eq. (28) is garbled).
///
/// `None` under the same condition as [`observe`].
pub fn observation_jacobians(
    pose: Pose2,
    landmark: Vector2<f64>,
) -> Option<(Matrix2x3<f64>, Matrix2<f64>)> {
    let dx = landmark.x - pose.x;
    let dy = landmark.y - pose.y;
    let q = dx * dx + dy * dy;
    if !(q >= MIN_OBSERVATION_RANGE_M * MIN_OBSERVATION_RANGE_M && q.is_finite()) {
        return None;
    }
    let rho = q.sqrt();
    let hx = Matrix2x3::new(-dx / rho, -dy / rho, 0.0, dy / q, -dx / q, -1.0);
    let hy = Matrix2::new(dx / rho, dy / rho, -dy / q, dx / q);
    Some((hx, hy))
}

/// The inverse observation y(x_v, z) of eq. (30): the world position of a landmark seen at
/// `z = [rho, alpha]` from the vehicle centre at `pose`.
pub fn inverse_observation(pose: Pose2, z: Vector2<f64>) -> Vector2<f64> {
    let (s, c) = (z.y + pose.theta).sin_cos();
    Vector2::new(pose.x + z.x * c, pose.y + z.x * s)
}

/// Jacobians of eq. (30): `(Y_x, Y_z)` of eqs. (33) and (34) (correct as printed).
pub fn inverse_observation_jacobians(
    pose: Pose2,
    z: Vector2<f64>,
) -> (Matrix2x3<f64>, Matrix2<f64>) {
    let (s, c) = (z.y + pose.theta).sin_cos();
    let rho = z.x;
    (
        Matrix2x3::new(1.0, 0.0, -rho * s, 0.0, 1.0, rho * c),
        Matrix2::new(c, -rho * s, s, rho * c),
    )
}

/// A detection `(d, beta)` in the scanner's frame (eq. (7)) as range and bearing
/// `[rho, alpha]` from the vehicle centre, for a scanner mounted `offset` metres ahead of the
/// centre along x (the D of eq. (8)) and aligned with the vehicle.
///
/// This is eq. (8) expressed in the vehicle frame: the point is (D + d cos beta, d sin beta)
/// there. The result feeds eqs. (21)-(22), which observe from the vehicle centre.
pub fn sensor_to_vehicle(d: f64, beta: f64, offset: f64) -> Vector2<f64> {
    let x = offset + d * beta.cos();
    let y = d * beta.sin();
    Vector2::new(x.hypot(y), y.atan2(x))
}

/// Eq. (8): the world position of a detection `(d, beta)` in the scanner's frame, for the
/// vehicle at `pose` and the scanner `offset` (D) metres ahead of its centre.
///
/// Eq. (8) prints the rotation as `[sin th, cos th; -cos th, sin th]`, which is not the
/// rotation of REP-103 frames (x forward, y left, CCW angles; it would send a point straight
/// ahead of a vehicle heading along +x to -y). The rotation used here is
/// `[cos th, -sin th; sin th, cos th]`; the offset term `D [cos th; sin th]` is as printed.
pub fn sensor_to_world(pose: Pose2, d: f64, beta: f64, offset: f64) -> Vector2<f64> {
    let (xl, yl) = (d * beta.cos(), d * beta.sin());
    let (s, c) = pose.theta.sin_cos();
    Vector2::new(
        pose.x + c * xl - s * yl + offset * c,
        pose.y + s * xl + c * yl + offset * s,
    )
}

#[cfg(test)]
mod test {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn eq8_sends_a_point_ahead_of_the_vehicle_ahead() {
        // Vehicle at (1, 2) heading +y; a detection straight ahead of the scanner at 3 m,
        // scanner 0.5 m ahead of the centre: the point is at (1, 2 + 3.5).
        let pose = Pose2 {
            x: 1.0,
            y: 2.0,
            theta: FRAC_PI_2,
        };
        let p = sensor_to_world(pose, 3.0, 0.0, 0.5);
        assert!(
            (p.x - 1.0).abs() < 1e-12 && (p.y - 5.5).abs() < 1e-12,
            "{p}"
        );
        // A detection to the left (beta = +90 deg) of a vehicle heading +x is at +y.
        let p = sensor_to_world(Pose2::default(), 2.0, FRAC_PI_2, 0.0);
        assert!(p.x.abs() < 1e-12 && (p.y - 2.0).abs() < 1e-12, "{p}");
        // And observing it back from the centre gives the same point.
        let z = sensor_to_vehicle(3.0, 0.4, 0.5);
        let q = inverse_observation(pose, z);
        let p = sensor_to_world(pose, 3.0, 0.4, 0.5);
        assert!((p - q).norm() < 1e-12);
    }

    #[test]
    fn observe_inverts_inverse_observation() {
        let pose = Pose2 {
            x: -1.0,
            y: 0.5,
            theta: 3.0,
        };
        let z = Vector2::new(2.5, -2.9);
        let back = observe(pose, inverse_observation(pose, z)).expect("far enough");
        assert!((back.x - z.x).abs() < 1e-12);
        assert!(wrap_angle(back.y - z.y).abs() < 1e-12);
        assert!(observe(pose, Vector2::new(-1.0, 0.5)).is_none());
        assert!(observe(pose, Vector2::new(f64::NAN, 0.5)).is_none());
        assert!(observation_jacobians(pose, Vector2::new(-1.0, 0.5)).is_none());
    }
}
