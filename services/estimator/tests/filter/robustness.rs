//! No panic on any input; NaN/inf and degenerate inputs give the documented errors or counted
//! skips and leave the filter usable; optional absolute pose fusion.

use agv_estimator::replay::{ReplayParams, parse_log, replay};
use agv_estimator::{
    Ekf, EkfNewError, EkfParams, EkfStatus, FuseError, Observation, PredictError, UpdateError,
};
use agv_model::{Pose2, Wheels};
use nalgebra::Matrix3;
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0f64..10.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(1e300),
        1 => Just(-1e-300),
        1 => any::<f64>(),
    ]
}

#[derive(Debug, Clone)]
enum Op {
    Predict(f64, f64, f64),
    Update(f64, Vec<(f64, f64, Option<u32>)>),
    Fuse(f64, f64, f64, f64, f64),
    Prune(f64),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (any_f64(), any_f64(), any_f64()).prop_map(|(t, r, l)| Op::Predict(t, r, l)),
        (
            any_f64(),
            prop::collection::vec((any_f64(), any_f64(), prop::option::of(0u32..5)), 0..6)
        )
            .prop_map(|(t, o)| Op::Update(t, o)),
        (any_f64(), any_f64(), any_f64(), any_f64(), any_f64())
            .prop_map(|(t, x, y, th, v)| Op::Fuse(t, x, y, th, v)),
        any_f64().prop_map(Op::Prune),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn no_input_makes_the_filter_panic_or_hold_nan(ops in prop::collection::vec(op(), 1..40)) {
        let params = EkfParams { fuse_absolute_pose: true, max_landmarks: 6, confirm_sightings: 2, ..EkfParams::default() };
        let mut e = Ekf::new(params, Pose2 { x: 1.0, y: 2.0, theta: 0.5 }).expect("valid");
        for op in ops {
            match op {
                Op::Predict(t, r, l) => { let _ = e.predict(t, Wheels { right: r, left: l }); }
                Op::Update(t, o) => {
                    let o: Vec<Observation> = o.into_iter().map(|(range, bearing, id)| Observation { range, bearing, id }).collect();
                    let _ = e.update(t, &o);
                }
                Op::Fuse(t, x, y, th, v) => {
                    let _ = e.fuse_pose(t, Pose2 { x, y, theta: th }, Matrix3::identity() * v);
                }
                Op::Prune(t) => { let _ = e.prune(t); }
            }
            if e.status() != EkfStatus::Diverged {
                prop_assert!(e.state().iter().all(|v| v.is_finite()), "{:?}", e.state());
                prop_assert!(e.covariance().iter().all(|v| v.is_finite()));
                let th = e.pose().theta;
                prop_assert!(th > -std::f64::consts::PI - 1e-12 && th <= std::f64::consts::PI + 1e-12);
            }
        }
    }

    #[test]
    fn the_log_parser_never_panics(text in "(odom|obs|wheels|truth|init|#|[ 0-9.eE+-]|nan|inf|x|\n){0,200}") {
        if let Ok(lines) = parse_log(&text) {
            let _ = agv_estimator::replay::run(&lines, &ReplayParams::default());
        }
    }

    #[test]
    fn replay_of_random_valid_logs_never_panics(records in prop::collection::vec((0u8..3, -5.0f64..5.0, -5.0f64..5.0, prop::option::of(0u32..4)), 0..60)) {
        let mut log = String::from("init 0 0 0\n");
        for (i, (kind, a, b, id)) in records.iter().enumerate() {
            let t = i as f64 * 0.1;
            match kind {
                0 => log.push_str(&format!("odom {t} {a} {b}\n")),
                1 => log.push_str(&format!("obs {t} {} {b}{}\n", a.abs(), id.map(|i| format!(" {i}")).unwrap_or_default())),
                _ => log.push_str(&format!("truth {t} {a} {b} 0\n")),
            }
        }
        let summary = replay(&log, &ReplayParams::default());
        prop_assert!(summary.is_ok(), "{summary:?}");
    }
}

#[test]
fn nan_and_inf_inputs_give_errors_and_change_nothing() {
    let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
    e.update(
        0.0,
        &[Observation {
            range: 2.0,
            bearing: 0.1,
            id: Some(1),
        }],
    )
    .expect("updates");
    let x = e.state().to_vec();
    let p = e.covariance().into_owned();
    assert!(matches!(
        e.predict(f64::NAN, Wheels::default()),
        Err(PredictError::NonFiniteTime { .. })
    ));
    assert!(matches!(
        e.predict(
            0.0,
            Wheels {
                right: f64::INFINITY,
                left: 0.0
            }
        ),
        Err(PredictError::NonFiniteIncrement { .. })
    ));
    assert!(matches!(
        e.predict(
            0.0,
            Wheels {
                right: 1e300,
                left: 1e300
            }
        ),
        Err(PredictError::Overflow { .. })
    ));
    assert!(matches!(
        e.update(f64::INFINITY, &[]),
        Err(UpdateError::NonFiniteTime { .. })
    ));
    let c = e
        .update(
            0.1,
            &[
                Observation {
                    range: f64::NAN,
                    bearing: 0.0,
                    id: None,
                },
                Observation {
                    range: 1.0,
                    bearing: f64::NEG_INFINITY,
                    id: Some(1),
                },
                Observation {
                    range: 0.0,
                    bearing: 0.0,
                    id: None,
                },
                Observation {
                    range: -3.0,
                    bearing: 0.0,
                    id: None,
                },
            ],
        )
        .expect("updates");
    assert_eq!((c.rejected_invalid, c.rejected, c.associated), (4, 4, 0));
    assert_eq!(e.state(), &x[..]);
    assert_eq!(e.covariance().into_owned(), p);
    // An empty scan is fine.
    let c = e.update(0.2, &[]).expect("updates");
    assert_eq!(c.received, 0);
    // A new landmark does not correct the pose: no association yet.
    assert_eq!(e.status(), EkfStatus::DeadReckoning);
    e.update(
        0.3,
        &[Observation {
            range: 2.0,
            bearing: 0.1,
            id: Some(1),
        }],
    )
    .expect("updates");
    assert_eq!(e.status(), EkfStatus::Tracking);
    e.predict(1.31, Wheels::default()).expect("predicts");
    assert_eq!(e.status(), EkfStatus::DeadReckoning);
    let msg = e
        .predict(
            0.0,
            Wheels {
                right: f64::NAN,
                left: 1.0,
            },
        )
        .unwrap_err()
        .to_string();
    assert_eq!(
        msg,
        "EKF prediction: wheel increment is not finite (right NaN, left 1)"
    );
}

#[test]
fn a_landmark_at_the_vehicle_centre_is_skipped_and_counted() {
    let p = EkfParams {
        confirm_sightings: 1,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(p, Pose2::default()).expect("valid");
    e.update(
        0.0,
        &[Observation {
            range: 0.5,
            bearing: 0.0,
            id: Some(1),
        }],
    )
    .expect("updates");
    // Drive exactly onto it: 0.5 m straight.
    let dphi = 0.5 / p.wheel_radius;
    e.predict(
        1.0,
        Wheels {
            right: dphi,
            left: dphi,
        },
    )
    .expect("predicts");
    assert!(e.pose().x > 0.5 - 1e-9);
    let c = e
        .update(
            1.0,
            &[Observation {
                range: 1.0,
                bearing: 0.0,
                id: Some(1),
            }],
        )
        .expect("updates");
    assert_eq!((c.rejected_degenerate, c.associated), (1, 0), "{c:?}");
    e.check_covariance().expect("healthy");
}

#[test]
fn bad_parameters_are_named() {
    let e = Ekf::new(
        EkfParams {
            sigma_rho_rho: 0.0,
            ..EkfParams::default()
        },
        Pose2::default(),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "EKF parameter sigma_rho_rho: must be finite and > 0 (got 0)"
    );
    let e = Ekf::new(
        EkfParams {
            new_landmark_chi2: 5.0,
            ..EkfParams::default()
        },
        Pose2::default(),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "EKF parameter new_landmark_chi2: must be >= gate_chi2 (9.21) (got 5)"
    );
    let e = Ekf::new(
        EkfParams {
            max_landmarks: 5000,
            ..EkfParams::default()
        },
        Pose2::default(),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "EKF parameter max_landmarks: must be in 0..=1000 (got 5000)"
    );
    let e = Ekf::new(
        EkfParams {
            kr: f64::NAN,
            ..EkfParams::default()
        },
        Pose2::default(),
    )
    .unwrap_err();
    assert!(matches!(
        e,
        EkfNewError::InvalidParameter { name: "kr", .. }
    ));
    let e = Ekf::new(
        EkfParams::default(),
        Pose2 {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        },
    )
    .unwrap_err();
    assert_eq!(e, EkfNewError::NonFinitePose);
}

#[test]
fn absolute_pose_fusion_is_off_by_default_and_pulls_the_pose_when_on() {
    let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
    let nav = Pose2 {
        x: 0.1,
        y: -0.1,
        theta: 0.05,
    };
    let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.0004, 0.0004, 3e-6));
    assert_eq!(e.fuse_pose(0.0, nav, cov), Err(FuseError::Disabled));
    let p = EkfParams {
        fuse_absolute_pose: true,
        initial_pose_variance: [0.01, 0.01, 0.01],
        pose_gate_chi2: Some(11.34),
        ..EkfParams::default()
    };
    let mut e = Ekf::new(p, Pose2::default()).expect("valid");
    e.update(
        0.0,
        &[Observation {
            range: 2.0,
            bearing: 0.0,
            id: Some(1),
        }],
    )
    .expect("updates");
    e.fuse_pose(0.0, nav, cov).expect("fuses");
    let pose = e.pose();
    // Weighted mean of N(0, 0.01) and N(0.1, 0.0004): 0.1 * 0.01 / 0.0104.
    assert!((pose.x - 0.1 * 0.01 / 0.0104).abs() < 1e-9, "{pose:?}");
    assert!((e.pose_covariance()[(0, 0)] - 0.01 * 0.0004 / 0.0104).abs() < 1e-12);
    // The landmark, correlated with the pose, moved along.
    assert!(e.landmarks().next().expect("one").x > 2.05);
    e.check_covariance().expect("healthy");
    assert_eq!(e.counters().pose_fusions, 1);
    // Gate, bad covariance.
    let far = Pose2 { x: 5.0, ..nav };
    assert!(matches!(
        e.fuse_pose(0.1, far, cov),
        Err(FuseError::Outlier { .. })
    ));
    assert_eq!(e.counters().pose_rejected, 1);
    assert_eq!(
        e.fuse_pose(0.1, nav, -cov),
        Err(FuseError::CovarianceNotPositiveDefinite)
    );
    assert_eq!(
        e.fuse_pose(0.1, Pose2 { x: f64::NAN, ..nav }, cov),
        Err(FuseError::NonFiniteMeasurement)
    );
    // Heading innovation across the seam is wrapped.
    let mut e = Ekf::new(
        p,
        Pose2 {
            x: 0.0,
            y: 0.0,
            theta: 3.1,
        },
    )
    .expect("valid");
    e.fuse_pose(
        0.0,
        Pose2 {
            x: 0.0,
            y: 0.0,
            theta: -3.1,
        },
        Matrix3::identity() * 0.01,
    )
    .expect("fuses");
    assert!(e.pose().theta.abs() > 3.1, "{:?}", e.pose());
}
