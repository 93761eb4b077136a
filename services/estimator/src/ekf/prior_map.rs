//! The map a filter starts from ([`Ekf::set_map`]), for SLAM from a map or localisation on a
//! fixed one, and its error [`SetMapError`].

use core::fmt;

use super::Ekf;
use super::landmarks::LandmarkInfo;
use crate::map::{MapErrorKind, MapLandmark};

#[cfg(doc)]
use super::EkfParams;

/// Why [`Ekf::set_map`] refused a map (the filter is unchanged).
#[derive(Debug, Clone, PartialEq)]
pub enum SetMapError {
    /// More landmarks than the filter's cap.
    TooManyLandmarks {
        /// Landmarks in the map.
        got: usize,
        /// The cap.
        cap: usize,
    },
    /// A landmark is not usable.
    Landmark {
        /// Its index in the map, 0-based.
        index: usize,
        /// What is wrong.
        kind: MapErrorKind,
    },
}

impl fmt::Display for SetMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetMapError::TooManyLandmarks { got, cap } => write!(
                f,
                "map of {got} landmarks, more than the cap of {cap} (estimator.max_landmarks)"
            ),
            SetMapError::Landmark { index, kind } => {
                write!(f, "map landmark {}: {kind}", index + 1)
            }
        }
    }
}

impl std::error::Error for SetMapError {}

impl Ekf {
    /// Sets the map that this start and every later [`Ekf::reset`] / [`Ekf::reset_with`]
    /// begin from, and puts it into the state now in place of the current landmarks (the
    /// pose and its covariance are kept; the landmarks' cross-covariances with the pose and
    /// with each other are zero: the map is independent of where the vehicle is now). Each
    /// landmark is confirmed, with the map's covariance; its tag is its identity. In SLAM
    /// mode the filter goes on mapping from it; with [`EkfParams::localize`] it localises on
    /// it. Allocates (a copy of the map): for a start, not for the control loop. Refuses
    /// (and changes nothing) more landmarks than the cap, a landmark that is not finite or
    /// whose covariance is not one, and a tag given twice; an empty map clears it.
    pub fn set_map(&mut self, map: &[MapLandmark]) -> Result<(), SetMapError> {
        if map.len() > self.cap {
            return Err(SetMapError::TooManyLandmarks {
                got: map.len(),
                cap: self.cap,
            });
        }
        for (index, l) in map.iter().enumerate() {
            l.check()
                .map_err(|kind| SetMapError::Landmark { index, kind })?;
            if let Some(t) = l.tag
                && map[..index].iter().any(|o| o.tag == Some(t))
            {
                return Err(SetMapError::Landmark {
                    index,
                    kind: MapErrorKind::DuplicateTag { tag: t },
                });
            }
        }
        self.prior_map.clear();
        self.prior_map.extend_from_slice(map);
        self.seed_map();
        Ok(())
    }

    /// The map set by [`Ekf::set_map`].
    pub fn prior_map(&self) -> &[MapLandmark] {
        &self.prior_map
    }

    /// Replaces the landmarks by the prior map (no allocation: the storage is the cap's).
    pub(super) fn seed_map(&mut self) {
        let old_n = self.n();
        self.landmarks.clear();
        let new_n = 3 + 2 * self.prior_map.len();
        let n = old_n.max(new_n);
        // Landmark rows and columns to zero (the pose block is kept).
        for c in 3..n {
            for r in 0..n {
                self.p[(r, c)] = 0.0;
                self.p[(c, r)] = 0.0;
            }
        }
        for k in 0..self.prior_map.len() {
            let l = self.prior_map[k];
            let li = 3 + 2 * k;
            self.x[li] = l.x;
            self.x[li + 1] = l.y;
            let [a, b, d] = l.covariance;
            self.p[(li, li)] = a;
            self.p[(li, li + 1)] = b;
            self.p[(li + 1, li)] = b;
            self.p[(li + 1, li + 1)] = d;
            self.landmarks.push(LandmarkInfo {
                id: self.next_id,
                tag: l.tag,
                sightings: 0,
                confirmed: true,
                last_seen: self.last_t.unwrap_or(0.0),
            });
            self.next_id = self.next_id.wrapping_add(1);
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::ekf::{EkfParams, Observation, obs};
    use agv_model::{Pose2, Wheels};

    fn map() -> Vec<MapLandmark> {
        vec![
            MapLandmark {
                tag: Some(7),
                x: 3.0,
                y: 0.0,
                covariance: [1e-4, 0.0, 1e-4],
            },
            MapLandmark {
                tag: None,
                x: 0.0,
                y: 4.0,
                covariance: [1e-4, 2e-5, 2e-4],
            },
        ]
    }

    #[test]
    fn localising_keeps_the_map_fixed_and_the_state_small() {
        let params = EkfParams {
            localize: true,
            initial_pose_variance: [0.04, 0.04, 0.01],
            ..EkfParams::default()
        };
        // Start 0.1 m off in x: the vehicle is at the origin.
        let mut e = Ekf::new(
            params,
            Pose2 {
                x: 0.1,
                y: 0.0,
                theta: 0.0,
            },
        )
        .expect("valid");
        e.set_map(&map()).expect("a map");
        assert_eq!(e.landmark_count(), 2);
        let before: Vec<_> = e.landmarks().map(|l| (l.x, l.y, l.covariance)).collect();
        for k in 0..20 {
            let t = f64::from(k) * 0.1;
            e.predict(t, Wheels::default()).expect("predicts");
            let c = e
                .update(
                    t,
                    &[
                        obs(3.0, 0.0, 7),
                        Observation {
                            range: 4.0,
                            bearing: core::f64::consts::FRAC_PI_2,
                            id: None,
                        },
                        // Neither in the map: not added.
                        obs(2.0, 1.0, 99),
                        Observation {
                            range: 9.0,
                            bearing: -2.0,
                            id: None,
                        },
                    ],
                )
                .expect("updates");
            assert_eq!(
                (c.associated, c.rejected_unmapped, c.new_landmarks),
                (2, 2, 0)
            );
        }
        let after: Vec<_> = e.landmarks().map(|l| (l.x, l.y, l.covariance)).collect();
        assert_eq!(before, after, "the map does not move");
        assert_eq!(e.landmark_count(), 2);
        assert!(e.pose().x.abs() < 0.02, "{:?}", e.pose());
        // The pose is not correlated with the map.
        let p = e.covariance();
        for c in 3..e.n() {
            for r in 0..3 {
                assert_eq!((p[(r, c)], p[(c, r)]), (0.0, 0.0));
            }
        }
        e.check_covariance().expect("a covariance");
        // A reset starts from the map again.
        e.reset(Pose2::default()).expect("finite");
        assert_eq!(e.landmark_count(), 2);
        assert_eq!(e.landmarks().next().map(|l| l.tag), Some(Some(7)));
    }

    #[test]
    fn slam_goes_on_mapping_from_a_map() {
        let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
        e.set_map(&map()).expect("a map");
        e.predict(0.0, Wheels::default()).expect("predicts");
        let c = e
            .update(0.0, &[obs(3.0, 0.0, 7), obs(2.0, 1.0, 99)])
            .expect("updates");
        assert_eq!((c.associated, c.new_landmarks), (1, 1));
        assert_eq!(e.landmark_count(), 3);
        // The map's landmark is estimated: it is now correlated with the pose.
        e.predict(
            0.1,
            Wheels {
                right: 0.1,
                left: 0.1,
            },
        )
        .expect("predicts");
        e.update(0.1, &[obs(2.99, 0.0, 7)]).expect("updates");
        assert!(e.covariance()[(0, 3)] != 0.0);
        e.check_covariance().expect("a covariance");
    }

    #[test]
    fn a_bad_map_is_refused_and_changes_nothing() {
        let mut e = Ekf::new(
            EkfParams {
                max_landmarks: 1,
                ..EkfParams::default()
            },
            Pose2::default(),
        )
        .expect("valid");
        assert_eq!(
            e.set_map(&map()),
            Err(SetMapError::TooManyLandmarks { got: 2, cap: 1 })
        );
        let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
        let mut bad = map();
        bad[1].tag = Some(7);
        let err = e.set_map(&bad).unwrap_err();
        assert_eq!(err.to_string(), "map landmark 2: tag 7 appears twice");
        bad[1].tag = None;
        bad[1].covariance = [1.0, 2.0, 1.0];
        assert!(
            e.set_map(&bad)
                .unwrap_err()
                .to_string()
                .contains("semi-definite")
        );
        bad[1].x = f64::NAN;
        assert!(e.set_map(&bad).is_err());
        assert_eq!(e.landmark_count(), 0);
        assert!(e.prior_map().is_empty());
    }
}
