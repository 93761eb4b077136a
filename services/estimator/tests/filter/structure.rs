//! The O(n) prediction, the O(n^2) sparse Joseph update and the augmentation equal the dense
//! matrix formulas of the paper (eqs. 10, 14, 16, 19, 24, 26, 31) computed naively.

use agv_estimator::equations::{
    inverse_observation, inverse_observation_jacobians, motion_jacobians, observation_jacobians,
    observe, process_noise,
};
use agv_estimator::{Ekf, EkfParams, Observation};
use agv_model::{Pose2, Wheels, wrap_angle};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

fn params() -> EkfParams {
    EkfParams {
        confirm_sightings: 1,
        initial_pose_variance: [0.01, 0.02, 0.003],
        kr: 0.01,
        kl: 0.02,
        ..EkfParams::default()
    }
}

/// A filter with four landmarks and correlated, non-trivial P.
fn filter() -> Ekf {
    filter_with(params())
}

/// [`filter`] with other parameters.
fn filter_with(params: EkfParams) -> Ekf {
    let mut e = Ekf::new(
        params,
        Pose2 {
            x: 1.0,
            y: -2.0,
            theta: 0.4,
        },
    )
    .expect("valid");
    let obs = |r: f64, b: f64, id: u32| Observation {
        range: r,
        bearing: b,
        id: Some(id),
    };
    e.predict(
        0.0,
        Wheels {
            right: 0.4,
            left: 0.2,
        },
    )
    .expect("predicts");
    e.update(
        0.0,
        &[
            obs(2.0, 0.3, 1),
            obs(3.0, -1.0, 2),
            obs(1.5, 2.0, 3),
            obs(4.0, -2.5, 4),
        ],
    )
    .expect("updates");
    for k in 0..5 {
        e.predict(
            0.1 * f64::from(k),
            Wheels {
                right: 0.3,
                left: -0.1,
            },
        )
        .expect("predicts");
    }
    e.update(0.5, &[obs(2.1, 0.2, 1), obs(2.9, -1.1, 2)])
        .expect("updates");
    e.predict(
        0.6,
        Wheels {
            right: 0.5,
            left: 0.45,
        },
    )
    .expect("predicts");
    e
}

fn max_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max()
}

#[test]
fn prediction_equals_dense_eq_10() {
    let mut e = filter();
    let n = e.n();
    let p = e.covariance().into_owned();
    let theta = e.pose().theta;
    let dphi = Wheels {
        right: 0.7,
        left: -0.3,
    };
    let jac = motion_jacobians(&params().drive(), theta, dphi);
    let mut a = DMatrix::identity(n, n);
    a.view_mut((0, 0), (3, 3)).copy_from(&jac.a);
    let mut w = DMatrix::zeros(n, 2);
    w.view_mut((0, 0), (3, 2)).copy_from(&jac.w);
    let q = process_noise(params().kr, params().kl, dphi);
    let expected = &a * &p * a.transpose() + &w * q * w.transpose();
    let landmarks_before: Vec<f64> = e.state()[3..].to_vec();
    e.predict(1.0, dphi).expect("predicts");
    let got = e.covariance().into_owned();
    assert!(
        max_diff(&got, &expected) < 1e-12,
        "{}",
        max_diff(&got, &expected)
    );
    assert_eq!(&e.state()[3..], &landmarks_before[..]);
}

#[test]
fn update_equals_dense_joseph_form() {
    let mut e = filter();
    let n = e.n();
    let p = e.covariance().into_owned();
    let x = DVector::from_column_slice(e.state());
    let slot = e
        .landmarks()
        .position(|l| l.tag == Some(3))
        .expect("landmark 3");
    let li = 3 + 2 * slot;
    let pose = e.pose();
    let lm = Vector2::new(x[li], x[li + 1]);
    let z = Vector2::new(1.4, 2.1);
    let zhat = observe(pose, lm).expect("far");
    let (hx, hy) = observation_jacobians(pose, lm).expect("far");
    let mut h = DMatrix::zeros(2, n);
    h.view_mut((0, 0), (2, 3)).copy_from(&hx);
    h.view_mut((0, li), (2, 2)).copy_from(&hy);
    let r = Matrix2::new(params().sigma_rho_rho, 0.0, 0.0, params().sigma_alpha_alpha);
    let r = DMatrix::from_column_slice(2, 2, r.as_slice());
    let s = &h * &p * h.transpose() + &r;
    let k = &p * h.transpose() * s.clone().try_inverse().expect("invertible");
    let v = DVector::from_vec(vec![z.x - zhat.x, wrap_angle(z.y - zhat.y)]);
    let mut x_expected = &x + &k * v;
    x_expected[2] = wrap_angle(x_expected[2]);
    let i_kh = DMatrix::identity(n, n) - &k * &h;
    let p_expected = &i_kh * &p * i_kh.transpose() + &k * &r * k.transpose();
    let counts = e
        .update(
            0.7,
            &[Observation {
                range: z.x,
                bearing: z.y,
                id: Some(3),
            }],
        )
        .expect("updates");
    assert_eq!(counts.associated, 1);
    let got = e.covariance().into_owned();
    assert!(
        max_diff(&got, &p_expected) < 1e-12,
        "{}",
        max_diff(&got, &p_expected)
    );
    let dx = (DVector::from_column_slice(e.state()) - x_expected)
        .abs()
        .max();
    assert!(dx < 1e-12, "{dx}");
    // The standard form (I - K H) P agrees to rounding here (optimal gain).
    let standard = (DMatrix::identity(n, n) - &k * &h) * &p;
    assert!(max_diff(&got, &standard) < 1e-9);
    // And P is exactly symmetric.
    assert_eq!(got, got.transpose());
}

#[test]
fn augmentation_equals_eq_31() {
    let mut e = filter();
    let n = e.n();
    let p = e.covariance().into_owned();
    let pose = e.pose();
    let z = Vector2::new(2.5, -0.4);
    let (yx, yz) = inverse_observation_jacobians(pose, z);
    let r = Matrix2::new(params().sigma_rho_rho, 0.0, 0.0, params().sigma_alpha_alpha);
    e.update(
        0.7,
        &[Observation {
            range: z.x,
            bearing: z.y,
            id: Some(99),
        }],
    )
    .expect("updates");
    assert_eq!(e.n(), n + 2);
    let got = e.covariance().into_owned();
    assert!(max_diff(&got.view((0, 0), (n, n)).into_owned(), &p) == 0.0);
    let cross = yx * p.view((0, 0), (3, n));
    let block = yx * p.view((0, 0), (3, 3)) * yx.transpose() + yz * r * yz.transpose();
    assert!((got.view((n, 0), (2, n)) - &cross).abs().max() < 1e-14);
    assert!((got.view((0, n), (n, 2)) - cross.transpose()).abs().max() < 1e-14);
    assert!((got.view((n, n), (2, 2)) - block).abs().max() < 1e-14);
    // (The filter wraps the bearing to (-pi, pi], which can change its last bit.)
    let y = inverse_observation(pose, z);
    assert!((e.state()[n] - y.x).abs() < 1e-12 && (e.state()[n + 1] - y.y).abs() < 1e-12);
}

/// The state after the dense EKF update (eq. (19), (24)) of `e` with an observation `z` of
/// the landmark tagged `tag`, with the range variance of R computed by `range_var` from the
/// predicted range.
fn dense_update(
    e: &Ekf,
    tag: u32,
    z: Vector2<f64>,
    range_var: impl Fn(f64) -> f64,
) -> DVector<f64> {
    let n = e.n();
    let p = e.covariance().into_owned();
    let x = DVector::from_column_slice(e.state());
    let slot = e
        .landmarks()
        .position(|l| l.tag == Some(tag))
        .expect("landmark");
    let li = 3 + 2 * slot;
    let pose = e.pose();
    let lm = Vector2::new(x[li], x[li + 1]);
    let zhat = observe(pose, lm).expect("far");
    let (hx, hy) = observation_jacobians(pose, lm).expect("far");
    let mut h = DMatrix::zeros(2, n);
    h.view_mut((0, 0), (2, 3)).copy_from(&hx);
    h.view_mut((0, li), (2, 2)).copy_from(&hy);
    let r = DMatrix::from_row_slice(
        2,
        2,
        &[range_var(zhat.x), 0.0, 0.0, params().sigma_alpha_alpha],
    );
    let s = &h * &p * h.transpose() + &r;
    let k = &p * h.transpose() * s.try_inverse().expect("invertible");
    let v = DVector::from_vec(vec![z.x - zhat.x, wrap_angle(z.y - zhat.y)]);
    let mut x_expected = &x + &k * v;
    x_expected[2] = wrap_angle(x_expected[2]);
    x_expected
}

/// `range_sigma_per_m` makes R's range variance sigma_rho_rho + (k rho)^2: rho the predicted
/// range in the update, the measured one in the augmentation (eq. (31)'s Y_z R Y_z^T); with
/// k = 0 the filter is the paper's.
#[test]
fn range_proportional_noise_enters_r() {
    let k = 0.1;
    let sigma = params().sigma_rho_rho;
    let with_k = EkfParams {
        range_sigma_per_m: k,
        ..params()
    };
    let z = Vector2::new(3.6, -1.05);
    let obs = |tag| Observation {
        range: z.x,
        bearing: z.y,
        id: Some(tag),
    };
    // The update (landmark 2, about 3 m away: (k rho)^2 ~ 0.09 against sigma_rho_rho 0.002).
    let mut e = filter_with(with_k);
    let expected = dense_update(&e, 2, z, |rho| sigma + (k * rho) * (k * rho));
    let constant_r = dense_update(&e, 2, z, |_| sigma);
    assert!(
        (&expected - &constant_r).abs().max() > 1e-3,
        "the test must tell the two R apart"
    );
    e.update(0.7, &[obs(2)]).expect("updates");
    let dx = (DVector::from_column_slice(e.state()) - expected)
        .abs()
        .max();
    assert!(dx < 1e-12, "{dx}");

    // The augmentation.
    let mut e = filter_with(with_k);
    let n = e.n();
    let p = e.covariance().into_owned();
    let (yx, yz) = inverse_observation_jacobians(e.pose(), z);
    let r = Matrix2::new(
        sigma + (k * z.x) * (k * z.x),
        0.0,
        0.0,
        params().sigma_alpha_alpha,
    );
    e.update(0.7, &[obs(99)]).expect("updates");
    let block = yx * p.view((0, 0), (3, 3)) * yx.transpose() + yz * r * yz.transpose();
    let got = e.covariance().into_owned();
    assert!((got.view((n, n), (2, 2)) - block).abs().max() < 1e-14);

    // k = 0: the paper's constant R.
    let mut e = filter();
    let expected = dense_update(&e, 2, z, |_| sigma);
    e.update(0.7, &[obs(2)]).expect("updates");
    let dx = (DVector::from_column_slice(e.state()) - expected)
        .abs()
        .max();
    assert!(dx < 1e-12, "{dx}");
}

/// The association's innovation covariance has the range-proportional noise too: an
/// identified observation 0.5 m long at 4 m is an outlier for a constant R of (0.05 m)^2
/// and not when the range std grows by 0.1 m per m (0.4 m at 4 m); localising on a fixed map,
/// the accepted one moves the pose by the gain of that S.
#[test]
fn range_proportional_noise_widens_the_outlier_gate() {
    let run = |k: f64| {
        let params = EkfParams {
            localize: true,
            sigma_rho_rho: 0.05 * 0.05,
            range_sigma_per_m: k,
            outlier_chi2: Some(9.21),
            initial_pose_variance: [0.01, 0.01, 0.001],
            ..EkfParams::default()
        };
        let mut e = Ekf::new(params, Pose2::default()).expect("valid");
        e.set_map(&[agv_estimator::MapLandmark {
            tag: Some(5),
            x: 4.0,
            y: 0.0,
            covariance: [0.0, 0.0, 0.0],
        }])
        .expect("a map");
        let c = e
            .update(
                0.0,
                &[Observation {
                    range: 4.5,
                    bearing: 0.0,
                    id: Some(5),
                }],
            )
            .expect("updates");
        (c.associated, c.rejected_outlier, e.pose().x)
    };
    let (associated, outliers, x) = run(0.0);
    assert_eq!((associated, outliers, x), (0, 1, 0.0));
    let (associated, outliers, x) = run(0.1);
    assert_eq!((associated, outliers), (1, 0));
    // Range row of H_x is (-1, 0, 0): x moves by -P_xx / (P_xx + R_rr) * (4.5 - 4).
    let r_rr = 0.05 * 0.05 + (0.1 * 4.0) * (0.1 * 4.0);
    let expected = -0.01 / (0.01 + r_rr) * 0.5;
    assert!((x - expected).abs() < 1e-12, "{x} vs {expected}");
}
