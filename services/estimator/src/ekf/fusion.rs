//! Fusion of an absolute pose measurement (the NAV200's): [`Ekf::fuse_pose`] and its error
//! [`FuseError`].

use core::cmp::Ordering;
use core::fmt;

use agv_model::{Pose2, wrap_angle};
use nalgebra::{Matrix3, Vector3};

use super::linalg::joseph_update;
use super::{Ekf, Operation};

#[cfg(doc)]
use super::{Counters, EkfParams, EkfStatus};

/// Error of [`Ekf::fuse_pose`]. On every error but [`FuseError::Diverged`] the filter is
/// unchanged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FuseError {
    /// [`EkfParams::fuse_absolute_pose`] is off.
    Disabled,
    /// The filter is (or just became) [`EkfStatus::Diverged`]; see [`Ekf::divergence`].
    Diverged,
    /// The time is NaN or infinite.
    NonFiniteTime {
        /// The time given.
        t: f64,
    },
    /// The measured pose or its covariance has a NaN or infinite entry.
    NonFiniteMeasurement,
    /// The measurement covariance is not symmetric positive-definite.
    CovarianceNotPositiveDefinite,
    /// The innovation covariance S is singular (cannot happen with a positive-definite
    /// measurement covariance unless P is corrupted).
    SingularInnovation,
    /// The squared Mahalanobis distance exceeds [`EkfParams::pose_gate_chi2`]; counted in
    /// [`Counters::pose_rejected`].
    Outlier {
        /// Squared Mahalanobis distance of the innovation.
        chi2: f64,
        /// The gate.
        gate: f64,
    },
}

impl fmt::Display for FuseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FuseError::Disabled => {
                f.write_str("EKF pose fusion: disabled (fuse_absolute_pose = false)")
            }
            FuseError::Diverged => {
                f.write_str("EKF pose fusion: the filter has diverged (reset it)")
            }
            FuseError::NonFiniteTime { t } => {
                write!(f, "EKF pose fusion: time is not finite ({t})")
            }
            FuseError::NonFiniteMeasurement => {
                f.write_str("EKF pose fusion: measured pose or covariance is not finite")
            }
            FuseError::CovarianceNotPositiveDefinite => f.write_str(
                "EKF pose fusion: measurement covariance is not symmetric positive-definite",
            ),
            FuseError::SingularInnovation => {
                f.write_str("EKF pose fusion: innovation covariance is singular")
            }
            FuseError::Outlier { chi2, gate } => write!(
                f,
                "EKF pose fusion: measurement rejected (chi-square {chi2:.2} > gate {gate})"
            ),
        }
    }
}

impl std::error::Error for FuseError {}

impl Ekf {
    /// Fuses an absolute pose measurement `measured` with covariance `covariance` (x, y,
    /// theta), e.g. from the NAV200, at time `t`: H = [I_3 0], heading innovation wrapped,
    /// Joseph form as in [`Ekf::update`]. Only when [`EkfParams::fuse_absolute_pose`] is on.
    pub fn fuse_pose(
        &mut self,
        t: f64,
        measured: Pose2,
        covariance: Matrix3<f64>,
    ) -> Result<(), FuseError> {
        if !self.params.fuse_absolute_pose {
            return Err(FuseError::Disabled);
        }
        if self.divergence.is_some() {
            return Err(FuseError::Diverged);
        }
        if !t.is_finite() {
            return Err(FuseError::NonFiniteTime { t });
        }
        if !(measured.x.is_finite() && measured.y.is_finite() && measured.theta.is_finite())
            || covariance.iter().any(|v| !v.is_finite())
        {
            return Err(FuseError::NonFiniteMeasurement);
        }
        if covariance != covariance.transpose() || covariance.cholesky().is_none() {
            return Err(FuseError::CovarianceNotPositiveDefinite);
        }
        let n = self.n();
        let mut s = self.pose_covariance() + covariance;
        s = (s + s.transpose()) * 0.5;
        let Some(chol) = s.cholesky() else {
            return Err(FuseError::SingularInnovation);
        };
        let s_inv = chol.inverse();
        let l = chol.l();
        let pose = self.pose();
        let v = Vector3::new(
            measured.x - pose.x,
            measured.y - pose.y,
            wrap_angle(measured.theta - pose.theta),
        );
        let chi2 = v.dot(&(s_inv * v));
        // Beyond the gate, or NaN.
        if let Some(gate) = self.params.pose_gate_chi2
            && !matches!(
                chi2.partial_cmp(&gate),
                Some(Ordering::Less | Ordering::Equal)
            )
        {
            self.counters.pose_rejected += 1;
            return Err(FuseError::Outlier { chi2, gate });
        }
        for i in 0..n {
            // Column i, rows 0..3 = (P H^T) row i by symmetry.
            let b = Vector3::new(self.p[(0, i)], self.p[(1, i)], self.p[(2, i)]);
            let k = s_inv * b; // S^-1 symmetric: K_i = b^T S^-1.
            let g = l.transpose() * k; // Row K_i L, as a column.
            self.pht[i] = [b.x, b.y, b.z];
            self.gain[i] = [k.x, k.y, k.z];
            self.gain_l[i] = [g.x, g.y, g.z];
        }
        for i in 0..n {
            let k = self.gain[i];
            self.x[i] += k[0] * v.x + k[1] * v.y + k[2] * v.z;
        }
        self.x[2] = wrap_angle(self.x[2]);
        self.p_finite &= joseph_update::<3>(
            &mut self.p,
            n,
            &self.gain[..n],
            &self.pht[..n],
            &self.gain_l[..n],
            &mut self.soa,
        );
        self.last_t = Some(self.last_t.map_or(t, |l| l.max(t)));
        if let Err(reason) = self.check_blocks(Operation::PoseFusion) {
            self.divergence = Some(reason);
            return Err(FuseError::Diverged);
        }
        self.counters.pose_fusions += 1;
        Ok(())
    }
}
