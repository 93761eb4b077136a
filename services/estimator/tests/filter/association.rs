//! Data association: identities, Mahalanobis gating, nearest neighbour with one observation
//! per landmark per scan, new / ambiguous thresholds.
//!
//! Set-up: the vehicle at the origin with P0 = 0 and landmarks started from one observation
//! each, so that for a re-observation at the same place S = H_y (Y_z R Y_z^T) H_y^T + R = 2 R
//! exactly (H_y = Y_z^-1): a range offset d gives a squared Mahalanobis distance
//! d^2 / (2 sigma_rho_rho).

use agv_estimator::{Ekf, EkfParams, Observation};
use agv_model::Pose2;
use core::f64::consts::FRAC_PI_2;

fn params() -> EkfParams {
    EkfParams {
        confirm_sightings: 1,
        ..EkfParams::default()
    }
}

fn obs(range: f64, bearing: f64, id: Option<u32>) -> Observation {
    Observation { range, bearing, id }
}

/// Landmarks at range 3 m, bearings 0, pi/2 and -2.4 (tags 1, 2, 3).
fn filter() -> Ekf {
    let mut e = Ekf::new(params(), Pose2::default()).expect("valid");
    let c = e
        .update(
            0.0,
            &[
                obs(3.0, 0.0, Some(1)),
                obs(3.0, FRAC_PI_2, Some(2)),
                obs(3.0, -2.4, Some(3)),
            ],
        )
        .expect("updates");
    assert_eq!(c.new_landmarks, 3);
    e
}

fn sightings(e: &Ekf, tag: u32) -> u32 {
    e.landmarks()
        .find(|l| l.tag == Some(tag))
        .expect("tagged landmark")
        .sightings
}

/// Range offset giving squared Mahalanobis distance `d2` (see the module doc).
fn offset(d2: f64) -> f64 {
    (d2 * 2.0 * params().sigma_rho_rho).sqrt()
}

#[test]
fn observations_without_identity_go_to_their_landmarks() {
    let mut e = filter();
    // Shuffled, each within ~1 sigma of its landmark.
    let c = e
        .update(
            0.1,
            &[
                obs(3.05, -2.39, None),
                obs(2.96, 0.02, None),
                obs(3.02, 1.55, None),
            ],
        )
        .expect("updates");
    assert_eq!(
        (c.associated, c.new_landmarks, c.ambiguous, c.rejected),
        (3, 0, 0, 0),
        "{c:?}"
    );
    assert_eq!(e.landmark_count(), 3);
    for tag in 1..=3 {
        assert_eq!(sightings(&e, tag), 2);
    }
}

#[test]
fn gate_and_new_landmark_thresholds() {
    let p = params();
    // Associated: d^2 = 4 < 9.21.
    let mut e = filter();
    let c = e
        .update(0.1, &[obs(3.0 + offset(4.0), 0.0, None)])
        .expect("updates");
    assert_eq!((c.associated, c.ambiguous, c.new_landmarks), (1, 0, 0));
    // Ambiguous: 9.21 < d^2 = 15 < 25: ignored, counted.
    let mut e = filter();
    let before = e.state().to_vec();
    let c = e
        .update(0.1, &[obs(3.0 + offset(15.0), 0.0, None)])
        .expect("updates");
    assert_eq!((c.associated, c.ambiguous, c.new_landmarks), (0, 1, 0));
    assert_eq!(
        e.state(),
        &before[..],
        "an ambiguous observation changes nothing"
    );
    assert_eq!(e.counters().observations.ambiguous, 1);
    // New: d^2 = 40 >= 25.
    let mut e = filter();
    let c = e
        .update(0.1, &[obs(3.0 + offset(40.0), 0.0, None)])
        .expect("updates");
    assert_eq!((c.associated, c.ambiguous, c.new_landmarks), (0, 0, 1));
    assert_eq!(e.landmark_count(), 4);
    // Just either side of the configured gate.
    let mut e = filter();
    let c = e
        .update(0.1, &[obs(3.0 + offset(p.gate_chi2 * 0.99), 0.0, None)])
        .expect("updates");
    assert_eq!(c.associated, 1);
    let mut e = filter();
    let c = e
        .update(0.1, &[obs(3.0 + offset(p.gate_chi2 * 1.01), 0.0, None)])
        .expect("updates");
    assert_eq!(c.ambiguous, 1);
    // A tighter configured gate.
    let tight = EkfParams {
        gate_chi2: 2.0,
        ..params()
    };
    let mut e = Ekf::new(tight, Pose2::default()).expect("valid");
    e.update(0.0, &[obs(3.0, 0.0, Some(1))]).expect("updates");
    let c = e
        .update(0.1, &[obs(3.0 + offset(4.0), 0.0, None)])
        .expect("updates");
    assert_eq!(c.ambiguous, 1);
}

#[test]
fn a_spurious_observation_is_not_associated_and_is_pruned() {
    let params = EkfParams::default(); // confirm after 3, prune after 2 s.
    let mut e = Ekf::new(params, Pose2::default()).expect("valid");
    let a = obs(3.0, 0.0, None);
    let b = obs(3.0, FRAC_PI_2, None);
    for k in 0..3 {
        e.update(f64::from(k) * 0.1, &[a, b]).expect("updates");
    }
    assert_eq!(e.landmarks().filter(|l| l.confirmed).count(), 2);
    // A spurious echo 2 m from both landmarks, in the same scan as them.
    let c = e
        .update(0.3, &[b, obs(2.0, -0.8, None), a])
        .expect("updates");
    assert_eq!((c.associated, c.new_landmarks), (2, 1), "{c:?}");
    let spurious = e.landmarks().find(|l| !l.confirmed).expect("tentative").id;
    for l in e.landmarks().filter(|l| l.confirmed) {
        assert_eq!(l.sightings, 4);
    }
    // Not seen again: pruned once older than 2 s.
    let c = e.update(2.2, &[a, b]).expect("updates");
    assert_eq!(c.pruned, 0);
    let c = e.update(2.31, &[a, b]).expect("updates");
    assert_eq!(c.pruned, 1);
    assert!(e.landmark(spurious).is_none());
    assert_eq!(e.landmark_count(), 2);
    assert_eq!(e.n(), 7);
}

#[test]
fn one_observation_per_landmark_per_scan() {
    let mut e = filter();
    // Two observations of landmark 1: the closer is used, the other is ambiguous (it is
    // within the gate of a landmark another observation took).
    let c = e
        .update(
            0.1,
            &[
                obs(3.0 + offset(3.0), 0.0, None),
                obs(3.0 + offset(0.5), 0.0, None),
            ],
        )
        .expect("updates");
    assert_eq!(
        (c.associated, c.ambiguous, c.new_landmarks),
        (1, 1, 0),
        "{c:?}"
    );
    assert_eq!(sightings(&e, 1), 2);
}

#[test]
fn conflicts_are_resolved_globally_not_per_observation() {
    // Two landmarks 0.1 rad apart at 3 m. Both observations' nearest landmark is A, but the
    // assignment in increasing distance gives A to the first and B to the second.
    let mut e = Ekf::new(params(), Pose2::default()).expect("valid");
    e.update(0.0, &[obs(3.0, 0.0, Some(1)), obs(3.0, 0.1, Some(2))])
        .expect("updates");
    let c = e
        .update(0.1, &[obs(3.0, 0.04, None), obs(3.0, 0.0, None)])
        .expect("updates");
    assert_eq!((c.associated, c.ambiguous), (2, 0), "{c:?}");
    assert_eq!((sightings(&e, 1), sightings(&e, 2)), (2, 2));
}

#[test]
fn identities_are_associated_directly() {
    let mut e = filter();
    // Far from where landmark 2 is (d^2 huge), but it says it is landmark 2: associated.
    let c = e
        .update(0.1, &[obs(3.5, FRAC_PI_2, Some(2))])
        .expect("updates");
    assert_eq!(c.associated, 1);
    assert_eq!(sightings(&e, 2), 2);
    // An unknown identity starts a landmark with that tag, even near a known one.
    let c = e.update(0.2, &[obs(3.0, 0.0, Some(7))]).expect("updates");
    assert_eq!(c.new_landmarks, 1);
    assert_eq!(e.landmarks().filter(|l| l.tag == Some(7)).count(), 1);
    // Two observations with one identity in one scan: the closer is used.
    let c = e
        .update(
            0.3,
            &[
                obs(3.4, -2.4, Some(3)),
                obs(3.01, -2.4, Some(3)),
                obs(3.0, 2.0, Some(9)),
                obs(3.1, 2.0, Some(9)),
            ],
        )
        .expect("updates");
    assert_eq!(
        (c.associated, c.new_landmarks, c.rejected_duplicate),
        (1, 1, 2),
        "{c:?}"
    );
    // An observation without identity can match a tagged landmark.
    let c = e.update(0.4, &[obs(3.0, 2.0, None)]).expect("updates");
    assert_eq!(c.associated, 1);
    assert_eq!(sightings(&e, 9), 2);
}

#[test]
fn the_outlier_gate_rejects_identified_outliers_when_set() {
    let p = EkfParams {
        outlier_chi2: Some(13.8),
        ..params()
    };
    let mut e = Ekf::new(p, Pose2::default()).expect("valid");
    e.update(0.0, &[obs(3.0, 0.0, Some(1))]).expect("updates");
    let c = e
        .update(0.1, &[obs(3.0 + offset(20.0), 0.0, Some(1))])
        .expect("updates");
    assert_eq!((c.associated, c.rejected_outlier, c.rejected), (0, 1, 1));
    let c = e
        .update(0.2, &[obs(3.0 + offset(10.0), 0.0, Some(1))])
        .expect("updates");
    assert_eq!(c.associated, 1);
}
