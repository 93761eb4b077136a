//! The Jacobians A, W (eqs. 14-17), H (eqs. 27-28), Y_x, Y_z (eqs. 33-34) against central
//! finite differences of the functions they linearise, over random states and inputs.

use agv_estimator::equations::{
    inverse_observation, inverse_observation_jacobians, motion_jacobians, observation_jacobians,
    observe,
};
use agv_model::{DiffDrive, Pose2, Wheels, wrap_angle};
use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;

const H: f64 = 1e-6;

fn close(analytic: f64, numeric: f64) -> bool {
    (analytic - numeric).abs() <= 1e-6 * (1.0 + analytic.abs())
}

fn pose_of(v: Vector3<f64>) -> Pose2 {
    Pose2 {
        x: v.x,
        y: v.y,
        theta: v.z,
    }
}

fn vec_of(p: Pose2) -> Vector3<f64> {
    Vector3::new(p.x, p.y, p.theta)
}

/// Difference of two poses with the heading wrapped.
fn pose_diff(a: Pose2, b: Pose2) -> Vector3<f64> {
    Vector3::new(a.x - b.x, a.y - b.y, wrap_angle(a.theta - b.theta))
}

fn obs_diff(a: Vector2<f64>, b: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(a.x - b.x, wrap_angle(a.y - b.y))
}

fn drive() -> impl Strategy<Value = DiffDrive> {
    (0.02f64..0.2, 0.1f64..0.6).prop_map(|(r, b)| DiffDrive {
        wheel_radius: r,
        half_track: b,
    })
}

fn pose() -> impl Strategy<Value = Pose2> {
    (-20.0f64..20.0, -20.0f64..20.0, -3.1f64..3.1).prop_map(|(x, y, theta)| Pose2 { x, y, theta })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn a_is_the_derivative_of_the_motion_model(d in drive(), p in pose(), r in -2.0f64..2.0, l in -2.0f64..2.0) {
        let dphi = Wheels { right: r, left: l };
        let jac = motion_jacobians(&d, p.theta, dphi);
        for c in 0..3 {
            let mut e = Vector3::zeros();
            e[c] = H;
            let plus = d.integrate(pose_of(vec_of(p) + e), dphi);
            let minus = d.integrate(pose_of(vec_of(p) - e), dphi);
            let fd = pose_diff(plus, minus) / (2.0 * H);
            for row in 0..3 {
                prop_assert!(close(jac.a[(row, c)], fd[row]), "A[{row},{c}] = {} vs {}", jac.a[(row, c)], fd[row]);
            }
        }
    }

    #[test]
    fn w_is_the_derivative_with_respect_to_the_wheel_increments(d in drive(), p in pose(), r in -2.0f64..2.0, l in -2.0f64..2.0) {
        let jac = motion_jacobians(&d, p.theta, Wheels { right: r, left: l });
        for c in 0..2 {
            let (dr, dl) = if c == 0 { (H, 0.0) } else { (0.0, H) };
            let plus = d.integrate(p, Wheels { right: r + dr, left: l + dl });
            let minus = d.integrate(p, Wheels { right: r - dr, left: l - dl });
            let fd = pose_diff(plus, minus) / (2.0 * H);
            for row in 0..3 {
                prop_assert!(close(jac.w[(row, c)], fd[row]), "W[{row},{c}] = {} vs {}", jac.w[(row, c)], fd[row]);
            }
        }
    }

    #[test]
    fn h_is_the_derivative_of_the_measurement_model(p in pose(), rho in 0.5f64..30.0, alpha in -3.1f64..3.1) {
        let lm = inverse_observation(p, Vector2::new(rho, alpha));
        let (hx, hy) = observation_jacobians(p, lm).expect("landmark away from the vehicle");
        for c in 0..3 {
            let mut e = Vector3::zeros();
            e[c] = H;
            let plus = observe(pose_of(vec_of(p) + e), lm).expect("far");
            let minus = observe(pose_of(vec_of(p) - e), lm).expect("far");
            let fd = obs_diff(plus, minus) / (2.0 * H);
            for row in 0..2 {
                prop_assert!(close(hx[(row, c)], fd[row]), "H_x[{row},{c}] = {} vs {}", hx[(row, c)], fd[row]);
            }
        }
        for c in 0..2 {
            let mut e = Vector2::zeros();
            e[c] = H;
            let plus = observe(p, lm + e).expect("far");
            let minus = observe(p, lm - e).expect("far");
            let fd = obs_diff(plus, minus) / (2.0 * H);
            for row in 0..2 {
                prop_assert!(close(hy[(row, c)], fd[row]), "H_y[{row},{c}] = {} vs {}", hy[(row, c)], fd[row]);
            }
        }
    }

    #[test]
    fn y_x_and_y_z_are_the_derivatives_of_the_inverse_observation(p in pose(), rho in 0.1f64..30.0, alpha in -3.1f64..3.1) {
        let z = Vector2::new(rho, alpha);
        let (yx, yz) = inverse_observation_jacobians(p, z);
        for c in 0..3 {
            let mut e = Vector3::zeros();
            e[c] = H;
            let fd = (inverse_observation(pose_of(vec_of(p) + e), z) - inverse_observation(pose_of(vec_of(p) - e), z)) / (2.0 * H);
            for row in 0..2 {
                prop_assert!(close(yx[(row, c)], fd[row]), "Y_x[{row},{c}] = {} vs {}", yx[(row, c)], fd[row]);
            }
        }
        for c in 0..2 {
            let mut e = Vector2::zeros();
            e[c] = H;
            let fd = (inverse_observation(p, z + e) - inverse_observation(p, z - e)) / (2.0 * H);
            for row in 0..2 {
                prop_assert!(close(yz[(row, c)], fd[row]), "Y_z[{row},{c}] = {} vs {}", yz[(row, c)], fd[row]);
            }
        }
    }
}

/// Eq. (17) as printed (1/2 [cos - ds/b sin, ...; 2/b, -2/b]) is not the derivative with
/// respect to (dphi_R, dphi_L) with the half track b; the implemented W is.
#[test]
fn eq_17_as_printed_differs_from_the_derivative() {
    let d = DiffDrive {
        wheel_radius: 0.09,
        half_track: 0.3,
    };
    let (theta, dphi) = (
        0.3,
        Wheels {
            right: 1.0,
            left: 0.5,
        },
    );
    let jac = motion_jacobians(&d, theta, dphi);
    let (ds, dth) = d.displacement(dphi);
    let th = theta + dth / 2.0;
    let printed_00 = 0.5 * (th.cos() - ds / d.half_track * th.sin());
    let printed_20 = 0.5 * 2.0 / d.half_track;
    assert!((jac.w[(0, 0)] - printed_00).abs() > 0.1);
    assert!((jac.w[(2, 0)] - printed_20).abs() > 1.0);
    // It is the derivative with respect to the wheel travel r dphi, with b the full track:
    let full = 2.0 * d.half_track;
    let travel_00 = 0.5 * (th.cos() - ds / full * th.sin());
    assert!((jac.w[(0, 0)] / d.wheel_radius - travel_00).abs() < 1e-12);
    assert!((jac.w[(2, 0)] / d.wheel_radius - 0.5 * 2.0 / full).abs() < 1e-12);
}
