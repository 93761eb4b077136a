//! The filter's health: its status ([`EkfStatus`]: tracking, dead reckoning, diverged),
//! why it diverged ([`DivergenceReason`], during which [`Operation`]), the O(n) check after
//! every update and fusion, and the full covariance checks ([`Ekf::check_covariance`],
//! and the one [`Ekf::restore`] and [`Ekf::reset_with`] apply to a state from outside).

use core::fmt;

use nalgebra::{DMatrix, Matrix3};
use serde::{Deserialize, Serialize};

use super::Ekf;

#[cfg(doc)]
use super::EkfParams;

/// What the filter's pose is based on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EkfStatus {
    /// Encoders and landmarks: an observation was associated within
    /// [`EkfParams::dead_reckoning_after_s`] of the latest input.
    Tracking,
    /// Encoders only for longer than [`EkfParams::dead_reckoning_after_s`] (or never a
    /// landmark yet).
    DeadReckoning,
    /// The covariance lost positive (semi-)definiteness or became non-finite; the filter
    /// refuses every input until [`Ekf::reset`]. See [`Ekf::divergence`].
    Diverged,
}

/// The operation during which the filter diverged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operation {
    /// [`Ekf::predict`].
    Predict,
    /// [`Ekf::update`].
    Update,
    /// [`Ekf::fuse_pose`].
    PoseFusion,
}

impl fmt::Display for Operation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Operation::Predict => "prediction",
            Operation::Update => "landmark update",
            Operation::PoseFusion => "pose fusion",
        })
    }
}

/// Why the filter is [`EkfStatus::Diverged`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DivergenceReason {
    /// A state or covariance entry became NaN or infinite.
    NonFinite {
        /// During which operation.
        operation: Operation,
    },
    /// A variance (diagonal entry of P) became negative.
    NegativeVariance {
        /// During which operation.
        operation: Operation,
        /// Index of the state component.
        index: usize,
        /// Its variance.
        value: f64,
    },
    /// The robot's 3x3 block of P is not positive semi-definite.
    RobotBlock {
        /// During which operation.
        operation: Operation,
    },
    /// A landmark's 2x2 block of P is not positive semi-definite.
    LandmarkBlock {
        /// During which operation.
        operation: Operation,
        /// The landmark's id.
        id: u32,
    },
}

impl fmt::Display for DivergenceReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DivergenceReason::NonFinite { operation } => {
                write!(f, "{operation}: state or covariance became non-finite")
            }
            DivergenceReason::NegativeVariance {
                operation,
                index,
                value,
            } => write!(
                f,
                "{operation}: variance of state {index} became negative ({value:e})"
            ),
            DivergenceReason::RobotBlock { operation } => {
                write!(f, "{operation}: pose covariance lost positive definiteness")
            }
            DivergenceReason::LandmarkBlock { operation, id } => write!(
                f,
                "{operation}: covariance of landmark {id} lost positive definiteness"
            ),
        }
    }
}

/// Error of [`Ekf::check_covariance`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CovarianceError {
    /// An entry is NaN or infinite.
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// P(row, col) != P(col, row).
    NotSymmetric {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The Cholesky factorisation of P failed.
    NotPositiveDefinite,
}

impl fmt::Display for CovarianceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CovarianceError::NonFinite { row, col } => {
                write!(f, "EKF covariance: entry ({row}, {col}) is not finite")
            }
            CovarianceError::NotSymmetric { row, col } => {
                write!(
                    f,
                    "EKF covariance: entries ({row}, {col}) and ({col}, {row}) differ"
                )
            }
            CovarianceError::NotPositiveDefinite => {
                f.write_str("EKF covariance: not positive-definite (Cholesky failed)")
            }
        }
    }
}

impl std::error::Error for CovarianceError {}

impl Ekf {
    /// The status, from the latest time given to any operation.
    pub fn status(&self) -> EkfStatus {
        if self.divergence.is_some() {
            return EkfStatus::Diverged;
        }
        match (self.last_t, self.last_association_t) {
            (Some(t), Some(a)) if t - a <= self.params.dead_reckoning_after_s => {
                EkfStatus::Tracking
            }
            _ => EkfStatus::DeadReckoning,
        }
    }

    /// Time of the latest association, s (`None`: never since the start or the reset).
    pub fn last_association_t(&self) -> Option<f64> {
        self.last_association_t
    }

    /// Why the filter diverged, if it did.
    pub fn divergence(&self) -> Option<DivergenceReason> {
        self.divergence
    }

    /// Full check that P is finite, symmetric and positive-definite (Cholesky of the whole
    /// active P: O(n^3), and it allocates a copy: a diagnostic, not for the control loop).
    /// With P0 = 0 (Table 1) P is only semi-definite until the vehicle has moved, so this
    /// factorises P + eps I with eps = 1e-12 max(1, max diag).
    pub fn check_covariance(&self) -> Result<(), CovarianceError> {
        let p = self.covariance();
        let n = p.nrows();
        let mut max_diag: f64 = 1.0;
        for j in 0..n {
            for i in 0..n {
                if !p[(i, j)].is_finite() {
                    return Err(CovarianceError::NonFinite { row: i, col: j });
                }
                if p[(i, j)] != p[(j, i)] {
                    return Err(CovarianceError::NotSymmetric { row: i, col: j });
                }
            }
            max_diag = max_diag.max(p[(j, j)]);
        }
        let mut m = p.into_owned();
        for i in 0..n {
            m[(i, i)] += 1e-12 * max_diag;
        }
        match m.cholesky() {
            Some(_) => Ok(()),
            None => Err(CovarianceError::NotPositiveDefinite),
        }
    }

    /// O(n) health check of P and x: finite, variances >= 0, the robot block and every
    /// landmark block positive semi-definite (Cholesky of the block + eps I, eps = 1e-12
    /// max(1, max variance): P0 = 0 is allowed).
    pub(super) fn check_blocks(&self, operation: Operation) -> Result<(), DivergenceReason> {
        let n = self.n();
        if !self.p_finite {
            return Err(DivergenceReason::NonFinite { operation });
        }
        let mut max_diag: f64 = 1.0;
        for i in 0..n {
            let d = self.p[(i, i)];
            if !(d.is_finite() && self.x[i].is_finite()) {
                return Err(DivergenceReason::NonFinite { operation });
            }
            max_diag = max_diag.max(d);
        }
        let eps = 1e-12 * max_diag;
        for i in 0..n {
            let d = self.p[(i, i)];
            if d < -eps {
                return Err(DivergenceReason::NegativeVariance {
                    operation,
                    index: i,
                    value: d,
                });
            }
        }
        // Off-diagonal entries are bounded by the diagonal ones while P is positive
        // semi-definite; the Joseph update refuses non-finite inputs (`p_finite`).
        let prr = self.pose_covariance() + Matrix3::identity() * eps;
        if prr.iter().any(|v| !v.is_finite()) || prr.cholesky().is_none() {
            return Err(DivergenceReason::RobotBlock { operation });
        }
        for (slot, info) in self.landmarks.iter().enumerate() {
            let li = 3 + 2 * slot;
            let (a, b, d) = (
                self.p[(li, li)] + eps,
                self.p[(li, li + 1)],
                self.p[(li + 1, li + 1)] + eps,
            );
            if !(b.is_finite() && a > 0.0 && a * d - b * b > 0.0) {
                return Err(DivergenceReason::LandmarkBlock {
                    operation,
                    id: info.id,
                });
            }
        }
        Ok(())
    }
}

/// Why [`check_matrix`] refused a matrix: an entry that is not finite (its index), or not
/// a covariance.
pub(super) enum MatrixFault {
    NonFinite(usize),
    Covariance(CovarianceError),
}

/// `m` (n x n, row-major) is finite, exactly symmetric and positive semi-definite (Cholesky
/// of m + eps I, eps = 1e-12 max(1, max diag), as [`Ekf::check_covariance`]).
pub(super) fn check_matrix(m: &[f64], n: usize) -> Result<(), MatrixFault> {
    if let Some(i) = m.iter().position(|v| !v.is_finite()) {
        return Err(MatrixFault::NonFinite(i));
    }
    let mut max_diag: f64 = 1.0;
    for r in 0..n {
        for c in 0..r {
            if m[r * n + c] != m[c * n + r] {
                return Err(MatrixFault::Covariance(CovarianceError::NotSymmetric {
                    row: r,
                    col: c,
                }));
            }
        }
        max_diag = max_diag.max(m[r * n + r]);
    }
    let mut a = DMatrix::from_row_slice(n, n, m);
    for i in 0..n {
        a[(i, i)] += 1e-12 * max_diag;
    }
    match a.cholesky() {
        Some(_) => Ok(()),
        None => Err(MatrixFault::Covariance(
            CovarianceError::NotPositiveDefinite,
        )),
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::ekf::{EkfParams, PredictError, PruneError, UpdateError, obs};
    use agv_model::{Pose2, Wheels};

    fn filter() -> Ekf {
        let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
        e.predict(
            0.0,
            Wheels {
                right: 1.0,
                left: 0.9,
            },
        )
        .expect("predicts");
        e.update(0.0, &[obs(2.0, 0.1, 1), obs(3.0, -0.5, 2)])
            .expect("updates");
        e
    }

    #[test]
    fn a_corrupted_covariance_is_reported_as_divergence_not_used() {
        // Negative variance of a landmark.
        let mut e = filter();
        e.p[(3, 3)] = -1.0;
        assert_eq!(
            e.update(0.1, &[obs(2.0, 0.1, 1)]),
            Err(UpdateError::Diverged)
        );
        assert_eq!(e.status(), EkfStatus::Diverged);
        assert!(matches!(
            e.divergence(),
            Some(DivergenceReason::NegativeVariance {
                operation: Operation::Update,
                ..
            }) | Some(DivergenceReason::LandmarkBlock { .. })
                | Some(DivergenceReason::NonFinite { .. })
        ));
        assert_eq!(
            e.predict(0.2, Wheels::default()),
            Err(PredictError::Diverged)
        );
        assert_eq!(e.update(0.2, &[]), Err(UpdateError::Diverged));
        assert_eq!(e.prune(0.2), Err(PruneError::Diverged));
        // A reset recovers.
        e.reset(Pose2::default()).expect("finite");
        assert_eq!(e.status(), EkfStatus::DeadReckoning);
        assert_eq!(e.landmark_count(), 0);
        e.predict(
            0.3,
            Wheels {
                right: 1.0,
                left: 1.0,
            },
        )
        .expect("predicts");
        assert_eq!(e.counters().resets, 1);

        // A robot block that is not positive semi-definite (variances fine, correlation > 1).
        let mut e = filter();
        e.p[(0, 1)] = 10.0;
        e.p[(1, 0)] = 10.0;
        assert_eq!(e.update(0.1, &[]), Err(UpdateError::Diverged));
        assert!(matches!(
            e.divergence(),
            Some(DivergenceReason::RobotBlock { .. })
        ));
        assert!(
            e.divergence()
                .expect("diverged")
                .to_string()
                .contains("pose covariance")
        );

        // NaN in the cross terms surfaces in the prediction.
        let mut e = filter();
        e.p[(2, 4)] = f64::NAN;
        e.p[(4, 2)] = f64::NAN;
        assert_eq!(
            e.predict(
                0.1,
                Wheels {
                    right: 0.1,
                    left: 0.1
                }
            ),
            Err(PredictError::Diverged)
        );
        assert!(matches!(
            e.divergence(),
            Some(DivergenceReason::NonFinite {
                operation: Operation::Predict
            })
        ));
        // And the full check names it.
        assert!(matches!(
            e.check_covariance(),
            Err(CovarianceError::NonFinite { .. })
        ));
    }
}
