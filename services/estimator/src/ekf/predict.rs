//! The prediction from the wheel increments (eqs. (9)-(18)): [`Ekf::predict`] and its error
//! [`PredictError`].

use core::fmt;

use agv_model::Wheels;
use nalgebra::Matrix2;

use super::{DivergenceReason, Ekf, Operation};
use crate::equations::{motion_jacobians, process_noise};

#[cfg(doc)]
use super::EkfStatus;
#[cfg(doc)]
use agv_model::DiffDrive;

/// Error of [`Ekf::predict`]. On every error the filter is unchanged (except that
/// [`PredictError::Diverged`] may be the moment it became diverged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PredictError {
    /// The filter is (or just became) [`EkfStatus::Diverged`]; see [`Ekf::divergence`].
    Diverged,
    /// The time is NaN or infinite.
    NonFiniteTime {
        /// The time given.
        t: f64,
    },
    /// A wheel increment is NaN or infinite.
    NonFiniteIncrement {
        /// The increments given.
        dphi: Wheels,
    },
    /// The increments are so large that the predicted pose or its covariance overflows;
    /// nothing was changed.
    Overflow {
        /// The increments given.
        dphi: Wheels,
    },
}

impl fmt::Display for PredictError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PredictError::Diverged => {
                f.write_str("EKF prediction: the filter has diverged (reset it)")
            }
            PredictError::NonFiniteTime { t } => {
                write!(f, "EKF prediction: time is not finite ({t})")
            }
            PredictError::NonFiniteIncrement { dphi } => write!(
                f,
                "EKF prediction: wheel increment is not finite (right {}, left {})",
                dphi.right, dphi.left
            ),
            PredictError::Overflow { dphi } => write!(
                f,
                "EKF prediction: wheel increments too large (right {}, left {}): pose or covariance overflows",
                dphi.right, dphi.left
            ),
        }
    }
}

impl std::error::Error for PredictError {}

impl Ekf {
    /// Prediction from wheel angle increments `dphi` (rad) at time `t` (s): eqs. (9)-(18).
    ///
    /// x_v <- f(x_v, u) (eqs. (9), (11), through [`DiffDrive::integrate`], midpoint
    /// heading); P_xx <- A P_xx A^T + W Q W^T, P_xy <- A P_xy (eqs. (10), (14)-(18); the
    /// landmark blocks are unchanged because A_k is the identity there and W_k = F_x^T W_u
    /// is zero there). O(n), no allocation.
    pub fn predict(&mut self, t: f64, dphi: Wheels) -> Result<(), PredictError> {
        if self.divergence.is_some() {
            return Err(PredictError::Diverged);
        }
        if !t.is_finite() {
            return Err(PredictError::NonFiniteTime { t });
        }
        if !(dphi.right.is_finite() && dphi.left.is_finite()) {
            return Err(PredictError::NonFiniteIncrement { dphi });
        }
        let pose = self.pose();
        let next = self.drive.integrate(pose, dphi);
        let jac = motion_jacobians(&self.drive, pose.theta, dphi);
        let mut q = process_noise(self.params.kr, self.params.kl, dphi);
        let (qv, qw) = (
            self.params.velocity_noise_m2_s,
            self.params.yaw_rate_noise_rad2_s,
        );
        if qv > 0.0 || qw > 0.0 {
            // The random walk over the time since the last operation, in wheel angles:
            // dphi_R,L = (ds +- b dtheta) / r, so Q += J diag(qv dt, qw dt) J^T.
            let dt = self.last_t.map_or(0.0, |l| (t - l).max(0.0));
            let (r, b) = (self.drive.wheel_radius, self.drive.half_track);
            let (sv, sw) = (qv * dt / (r * r), qw * dt * b * b / (r * r));
            q += Matrix2::new(sv + sw, sv - sw, sv - sw, sv + sw);
        }
        let prr = self.pose_covariance();
        let mut new_prr = jac.a * prr * jac.a.transpose() + jac.w * q * jac.w.transpose();
        new_prr = (new_prr + new_prr.transpose()) * 0.5;
        if !(next.x.is_finite() && next.y.is_finite() && next.theta.is_finite())
            || new_prr.iter().any(|v| !v.is_finite())
        {
            return Err(PredictError::Overflow { dphi });
        }
        self.x[0] = next.x;
        self.x[1] = next.y;
        self.x[2] = next.theta;
        self.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&new_prr);
        // Cross terms: rows 0 and 1 of P_xy gain A(0,2) resp. A(1,2) times row 2.
        let (a02, a12) = (jac.a[(0, 2)], jac.a[(1, 2)]);
        // Localising, the pose is uncorrelated with the (constant) map.
        let n = if self.params.localize { 3 } else { self.n() };
        let mut finite = true;
        for c in 3..n {
            let p2 = self.p[(2, c)];
            let p0 = self.p[(0, c)] + a02 * p2;
            let p1 = self.p[(1, c)] + a12 * p2;
            finite &= p0.is_finite() && p1.is_finite();
            self.p[(0, c)] = p0;
            self.p[(c, 0)] = p0;
            self.p[(1, c)] = p1;
            self.p[(c, 1)] = p1;
        }
        self.last_t = Some(self.last_t.map_or(t, |l| l.max(t)));
        if !finite {
            self.divergence = Some(DivergenceReason::NonFinite {
                operation: Operation::Predict,
            });
            return Err(PredictError::Diverged);
        }
        self.counters.predictions += 1;
        Ok(())
    }
}
