//! The filter itself: [`Ekf`], its preallocated state, covariance and workspaces, its
//! construction and reset, and its accessors. The operations are in the sibling files
//! (`predict.rs`, `update.rs`, `fusion.rs`, ...).

use core::fmt;

use agv_model::{DiffDrive, Pose2, wrap_angle};
use nalgebra::{DMatrix, DMatrixView, DVector, Matrix2, Matrix3};

use super::association::Pending;
use super::health::{MatrixFault, check_matrix};
use super::landmarks::LandmarkInfo;
use super::{Counters, DivergenceReason, EkfNewError, EkfParams, RestoreError};
use crate::map::MapLandmark;

#[cfg(doc)]
use super::{EkfStatus, LandmarkView};

/// The EKF-SLAM filter. See the [module documentation](crate::ekf) for storage and costs.
#[derive(Clone)]
pub struct Ekf {
    pub(super) params: EkfParams,
    pub(super) drive: DiffDrive,
    pub(super) r: Matrix2<f64>,
    pub(super) cap: usize,
    pub(super) x: DVector<f64>,
    pub(super) p: DMatrix<f64>,
    pub(super) landmarks: Vec<LandmarkInfo>,
    pub(super) next_id: u32,
    pub(super) last_t: Option<f64>,
    pub(super) last_association_t: Option<f64>,
    pub(super) divergence: Option<DivergenceReason>,
    /// False once a Joseph update wrote a non-finite entry (checked by `check_blocks`).
    pub(super) p_finite: bool,
    pub(super) counters: Counters,
    /// Sum of the normalised innovations squared of the last update's associated and
    /// ambiguous observations.
    pub(super) last_nis_sum: f64,
    // Workspaces, sized in `new` for the cap.
    pub(super) scan: Vec<Pending>,
    pub(super) pairs: Vec<(f64, u16, u16)>,
    pub(super) slot_taken: Vec<bool>,
    pub(super) pht: Vec<[f64; 3]>,
    pub(super) gain: Vec<[f64; 3]>,
    pub(super) gain_l: Vec<[f64; 3]>,
    /// K, P H^T and G by component (structure of arrays) for the Joseph kernel: 9 x dim.
    pub(super) soa: Vec<f64>,
    /// The map every start and reset begins from ([`Ekf::set_map`]); empty: none.
    pub(super) prior_map: Vec<MapLandmark>,
}

impl fmt::Debug for Ekf {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Ekf")
            .field("pose", &self.pose())
            .field("landmarks", &self.landmarks.len())
            .field("capacity", &self.cap)
            .field("status", &self.status())
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl Ekf {
    /// A filter at `pose` with covariance diag([`EkfParams::initial_pose_variance`]) (Table
    /// 1: P0 = 0) and no landmarks. Allocates the state, P and the workspaces for the cap.
    pub fn new(params: EkfParams, pose: Pose2) -> Result<Self, EkfNewError> {
        params.validate()?;
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(EkfNewError::NonFinitePose);
        }
        let cap = params.max_landmarks;
        let dim = 3 + 2 * cap;
        let mut ekf = Self {
            params,
            drive: params.drive(),
            r: Matrix2::new(params.sigma_rho_rho, 0.0, 0.0, params.sigma_alpha_alpha),
            cap,
            x: DVector::zeros(dim),
            p: DMatrix::zeros(dim, dim),
            landmarks: Vec::with_capacity(cap),
            next_id: 1,
            last_t: None,
            last_association_t: None,
            divergence: None,
            p_finite: true,
            counters: Counters::default(),
            last_nis_sum: 0.0,
            scan: Vec::with_capacity(params.max_observations_per_scan),
            pairs: Vec::with_capacity(params.max_observations_per_scan * cap),
            slot_taken: vec![false; cap],
            pht: vec![[0.0; 3]; dim],
            gain: vec![[0.0; 3]; dim],
            gain_l: vec![[0.0; 3]; dim],
            soa: vec![0.0; 9 * dim],
            prior_map: Vec::new(),
        };
        ekf.set_initial(pose);
        Ok(ekf)
    }

    fn set_initial(&mut self, pose: Pose2) {
        let n = self.n();
        self.p.view_mut((0, 0), (n, n)).fill(0.0);
        self.landmarks.clear();
        self.x[0] = pose.x;
        self.x[1] = pose.y;
        self.x[2] = wrap_angle(pose.theta);
        for i in 0..3 {
            self.p[(i, i)] = self.params.initial_pose_variance[i];
        }
        self.last_t = None;
        self.last_association_t = None;
        self.divergence = None;
        self.p_finite = true;
        self.seed_map();
    }

    /// Starts again at `pose` with the initial covariance and no landmarks but those of the
    /// map of [`Ekf::set_map`] (ids are not reused); clears [`EkfStatus::Diverged`]. Counters are kept ([`Counters::resets`]).
    /// Errors with [`EkfNewError::NonFinitePose`] (and changes nothing) for a NaN/inf pose.
    pub fn reset(&mut self, pose: Pose2) -> Result<(), EkfNewError> {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(EkfNewError::NonFinitePose);
        }
        self.set_initial(pose);
        self.counters.resets += 1;
        Ok(())
    }

    /// Like [`Ekf::reset`], with the pose covariance `covariance` (x, y, theta) instead of
    /// the initial one (a pose given from outside, with its uncertainty). Refuses (and
    /// changes nothing) a non-finite pose or a covariance that is not one.
    pub fn reset_with(
        &mut self,
        pose: Pose2,
        covariance: Matrix3<f64>,
    ) -> Result<(), RestoreError> {
        for (index, v) in [pose.x, pose.y, pose.theta].into_iter().enumerate() {
            if !v.is_finite() {
                return Err(RestoreError::NonFinite {
                    what: "state",
                    index,
                });
            }
        }
        check_matrix(covariance.as_slice(), 3).map_err(|e| match e {
            MatrixFault::NonFinite(index) => RestoreError::NonFinite {
                what: "covariance",
                index,
            },
            MatrixFault::Covariance(c) => RestoreError::NotACovariance(c),
        })?;
        self.set_initial(pose);
        self.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&covariance);
        self.counters.resets += 1;
        Ok(())
    }

    /// Adds `extra` (x, y, theta variances, each >= 0 and finite; others are ignored) to
    /// the pose variances: motion whose path is not known (a restart's gap).
    pub fn inflate_pose(&mut self, extra: [f64; 3]) {
        for (i, v) in extra.into_iter().enumerate() {
            if v.is_finite() && v > 0.0 {
                self.p[(i, i)] += v;
            }
        }
    }

    /// Sum of the normalised innovations squared (v^T S^-1 v, on the predicted state) of
    /// the observations of the last [`Ekf::update`] that were near a landmark: the
    /// associated ones, and the ambiguous ones (beyond the gate but short of
    /// [`EkfParams::new_landmark_chi2`], to their nearest landmark; they are what an
    /// inconsistent filter produces, and the gate alone would hide them). Its mean over
    /// `associated + ambiguous` is about 2 for a consistent filter (2 degrees of freedom).
    pub fn last_nis_sum(&self) -> f64 {
        self.last_nis_sum
    }

    /// Active state dimension n = 3 + 2 m.
    pub fn n(&self) -> usize {
        3 + 2 * self.landmarks.len()
    }

    /// The parameters.
    pub fn params(&self) -> &EkfParams {
        &self.params
    }

    /// The landmark cap the storage was allocated for.
    pub fn capacity(&self) -> usize {
        self.cap
    }

    /// The estimated pose (X, Y, theta), theta in (-pi, pi].
    pub fn pose(&self) -> Pose2 {
        Pose2 {
            x: self.x[0],
            y: self.x[1],
            theta: self.x[2],
        }
    }

    /// The pose covariance P_xx of eq. (13) (x, y, theta).
    pub fn pose_covariance(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// The active state vector, `[X, Y, theta, x_1, y_1, ...]`.
    pub fn state(&self) -> &[f64] {
        &self.x.as_slice()[..self.n()]
    }

    /// The active covariance P (n x n).
    pub fn covariance(&self) -> DMatrixView<'_, f64> {
        let n = self.n();
        self.p.view((0, 0), (n, n))
    }

    /// Cumulative counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::ekf::Observation;
    use agv_model::Wheels;

    #[test]
    fn workspaces_keep_their_capacity() {
        let params = EkfParams {
            max_landmarks: 25,
            max_observations_per_scan: 40,
            ..EkfParams::default()
        };
        let mut e = Ekf::new(params, Pose2::default()).expect("valid");
        let caps = (
            e.scan.capacity(),
            e.pairs.capacity(),
            e.landmarks.capacity(),
            e.x.as_ptr(),
            e.p.as_ptr(),
        );
        for k in 0..100u32 {
            let t = f64::from(k) * 0.05;
            e.predict(
                t,
                Wheels {
                    right: 0.05,
                    left: 0.04,
                },
            )
            .expect("predicts");
            let scan: Vec<Observation> = (0..80)
                .map(|i| Observation {
                    range: 0.5 + f64::from((i * 13 + k) % 17) * 0.3,
                    bearing: f64::from(i) * 0.078 - 3.1,
                    id: if i % 3 == 0 { Some((i + k) % 50) } else { None },
                })
                .collect();
            e.update(t, &scan).expect("updates");
        }
        assert_eq!(e.landmark_count(), 25);
        assert!(e.counters.observations.rejected_cap > 0);
        assert_eq!(
            caps,
            (
                e.scan.capacity(),
                e.pairs.capacity(),
                e.landmarks.capacity(),
                e.x.as_ptr(),
                e.p.as_ptr()
            )
        );
        assert!(e.counters.observations.rejected_overflow > 0);
    }
}
