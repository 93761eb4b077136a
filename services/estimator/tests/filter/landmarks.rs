//! Landmark management: confirmation, pruning (out of the state and P), the cap, stable ids.

use agv_estimator::{Ekf, EkfParams, Observation};
use agv_model::{Pose2, Wheels};

fn obs(range: f64, bearing: f64, id: u32) -> Observation {
    Observation {
        range,
        bearing,
        id: Some(id),
    }
}

#[test]
fn tentative_landmarks_are_confirmed_after_n_sightings() {
    let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
    for k in 0..3 {
        let c = e
            .update(f64::from(k) * 0.5, &[obs(2.0, 0.5, 1)])
            .expect("updates");
        let l = e.landmarks().next().expect("one landmark");
        assert_eq!(l.sightings, k + 1);
        assert_eq!(l.confirmed, k == 2);
        assert_eq!(c.confirmed, u64::from(k == 2));
    }
    // A confirmed landmark is never pruned.
    e.update(100.0, &[]).expect("updates");
    assert_eq!(e.landmark_count(), 1);
    let one = EkfParams {
        confirm_sightings: 1,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(one, Pose2::default()).expect("valid");
    let c = e.update(0.0, &[obs(2.0, 0.5, 1)]).expect("updates");
    assert_eq!(c.confirmed, 1);
    assert!(e.landmarks().next().expect("one").confirmed);
}

#[test]
fn pruning_removes_the_landmark_from_state_and_covariance_and_keeps_the_others() {
    let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
    // A and C confirmed, B (the middle slot) seen once.
    e.update(
        0.0,
        &[obs(2.0, 0.3, 10), obs(3.0, -1.0, 20), obs(4.0, 2.0, 30)],
    )
    .expect("updates");
    for k in 1..=2 {
        e.predict(
            f64::from(k) * 0.1,
            Wheels {
                right: 0.2,
                left: 0.1,
            },
        )
        .expect("predicts");
        e.update(f64::from(k) * 0.1, &[obs(2.0, 0.3, 10), obs(4.0, 2.0, 30)])
            .expect("updates");
    }
    e.predict(
        0.5,
        Wheels {
            right: 0.3,
            left: 0.4,
        },
    )
    .expect("predicts");
    let ids: Vec<u32> = e.landmarks().map(|l| l.id).collect();
    let (a, b, c) = (ids[0], ids[1], ids[2]);
    assert!(!e.landmark(b).expect("b").confirmed);
    // Everything about A and C, and the robot, before.
    let p = e.covariance().into_owned();
    let x = e.state().to_vec();
    // Index sets of robot, A and C in the 9-state: robot 0..3, A 3..5, C 7..9.
    let keep: Vec<usize> = vec![0, 1, 2, 3, 4, 7, 8];
    let c_view = e.landmark(c).expect("c");
    let pruned = e.prune(2.5).expect("prunes");
    assert_eq!(pruned, 1);
    assert!(e.landmark(b).is_none());
    assert_eq!(e.n(), 7);
    assert_eq!(e.counters().observations.pruned, 1);
    // C moved into B's slot; the reduced P is the old P without B's rows and columns.
    let p2 = e.covariance();
    let x2 = e.state();
    for (i2, &i) in keep.iter().enumerate() {
        assert_eq!(x2[i2], x[i]);
        for (j2, &j) in keep.iter().enumerate() {
            assert_eq!(p2[(i2, j2)], p[(i, j)], "P({i2},{j2})");
        }
    }
    assert_eq!(e.landmark(c).expect("c still there"), c_view);
    assert!(e.landmark(a).is_some());
    e.check_covariance().expect("healthy");
    // Ids are not reused.
    e.update(2.6, &[obs(1.0, 0.0, 40)]).expect("updates");
    let new_id = e.landmarks().find(|l| l.tag == Some(40)).expect("new").id;
    assert!(new_id > c);
}

#[test]
fn tentative_landmarks_survive_within_the_timeout() {
    let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
    e.update(0.0, &[obs(2.0, 0.3, 1)]).expect("updates");
    e.update(1.9, &[obs(2.0, 0.3, 1)]).expect("updates"); // re-seen in time
    assert_eq!(e.prune(3.8).expect("prunes"), 0); // 1.9 s since the last sighting
    assert_eq!(e.prune(3.95).expect("prunes"), 1);
}

#[test]
fn the_cap_refuses_new_landmarks_and_frees_up_after_pruning() {
    let p = EkfParams {
        max_landmarks: 3,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(p, Pose2::default()).expect("valid");
    assert_eq!(e.capacity(), 3);
    let c = e
        .update(
            0.0,
            &[
                obs(2.0, 0.0, 1),
                obs(2.0, 1.0, 2),
                obs(2.0, 2.0, 3),
                obs(2.0, 3.0, 4),
            ],
        )
        .expect("updates");
    assert_eq!((c.new_landmarks, c.rejected_cap, c.rejected), (3, 1, 1));
    assert_eq!(e.landmark_count(), 3);
    assert_eq!(e.n(), 9);
    // Refused without identity too.
    let c = e
        .update(
            0.1,
            &[
                obs(5.0, -2.0, 1),
                Observation {
                    range: 2.0,
                    bearing: -1.5,
                    id: None,
                },
            ],
        )
        .expect("updates");
    assert_eq!(c.rejected_cap, 1);
    // Landmarks 2 and 3 time out (1 was re-seen at 0.1); then there is room again.
    let c = e
        .update(2.05, &[obs(2.0, 3.0, 4), obs(2.0, 0.0, 1)])
        .expect("updates");
    assert_eq!(
        (c.pruned, c.new_landmarks, c.associated),
        (2, 1, 1),
        "{c:?}"
    );
    assert_eq!(e.landmark_count(), 2);
    let zero = EkfParams {
        max_landmarks: 0,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(zero, Pose2::default()).expect("valid");
    let c = e.update(0.0, &[obs(2.0, 0.0, 1)]).expect("updates");
    assert_eq!(c.rejected_cap, 1);
}

#[test]
fn too_many_observations_in_one_scan_are_refused() {
    let p = EkfParams {
        max_observations_per_scan: 2,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(p, Pose2::default()).expect("valid");
    let c = e
        .update(0.0, &[obs(2.0, 0.0, 1), obs(2.0, 1.0, 2), obs(2.0, 2.0, 3)])
        .expect("updates");
    assert_eq!(
        (c.received, c.new_landmarks, c.rejected_overflow),
        (3, 2, 1)
    );
}

#[test]
fn storage_is_not_reallocated_by_predict_update_and_pruning() {
    // Not a proof that nothing allocates (that needs a counting allocator, i.e. `unsafe`),
    // but the preallocated storage is the storage used: the filter at its cap, churning.
    let p = EkfParams {
        max_landmarks: 20,
        confirm_sightings: 2,
        tentative_timeout_s: 0.5,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(p, Pose2::default()).expect("valid");
    let ptr = e.covariance().as_ptr();
    for k in 0..200u32 {
        let t = f64::from(k) * 0.1;
        e.predict(
            t,
            Wheels {
                right: 0.1,
                left: 0.12,
            },
        )
        .expect("predicts");
        let scan: Vec<Observation> = (0..30)
            .map(|i| {
                obs(
                    1.0 + f64::from((i * 7 + k) % 11) * 0.5,
                    f64::from(i) * 0.2 - 3.0,
                    (i + k) % 40,
                )
            })
            .collect();
        e.update(t, &scan).expect("updates");
        assert_eq!(e.covariance().as_ptr(), ptr);
        assert!(e.landmark_count() <= 20);
    }
    assert!(e.counters().observations.rejected_cap > 0);
    assert!(e.counters().observations.pruned > 0);
    e.check_covariance().expect("healthy");
}
