//! The update with the observations of one scan (eqs. (19)-(28)): [`Ekf::update`], its
//! input [`Observation`] and error [`UpdateError`], and one observation's EKF update in SLAM
//! and in localisation on a fixed map. Association is in `association.rs`, augmentation and
//! pruning in `landmarks.rs`.

use core::fmt;

use agv_model::wrap_angle;
use nalgebra::{Matrix2, Matrix3x2, Vector2};
use serde::{Deserialize, Serialize};

use super::association::{Decision, Pending};
use super::counts::{ObservationCounts, Reject};
use super::linalg::{joseph_update, spd_inverse2};
use super::{Ekf, Operation};
use crate::equations::{MIN_OBSERVATION_RANGE_M, observation_jacobians, observe};

#[cfg(doc)]
use super::{EkfParams, EkfStatus};

/// One range-bearing observation of a landmark from the vehicle centre (the z of eq. (21)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Range rho, m (> 0).
    pub range: f64,
    /// Bearing alpha from the vehicle's x axis, rad (wrapped to (-pi, pi] on use).
    pub bearing: f64,
    /// The landmark's identity if the sensor knows it (a barcode, a reflector number):
    /// associated directly; `None`: associated by Mahalanobis gating.
    pub id: Option<u32>,
}

/// Error of [`Ekf::update`]. Problems with single observations are not errors: they are
/// skipped and counted in the [`ObservationCounts`] returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateError {
    /// The filter is (or just became) [`EkfStatus::Diverged`]; see [`Ekf::divergence`].
    Diverged,
    /// The time is NaN or infinite; nothing was changed.
    NonFiniteTime {
        /// The time given.
        t: f64,
    },
}

impl fmt::Display for UpdateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UpdateError::Diverged => f.write_str("EKF update: the filter has diverged (reset it)"),
            UpdateError::NonFiniteTime { t } => write!(f, "EKF update: time is not finite ({t})"),
        }
    }
}

impl std::error::Error for UpdateError {}

impl Ekf {
    /// R of eq. (25) for a landmark at range `range`: the range variance
    /// [`EkfParams::sigma_rho_rho`] plus ([`EkfParams::range_sigma_per_m`] `range`)^2.
    pub(super) fn r_at(&self, range: f64) -> Matrix2<f64> {
        let mut r = self.r;
        let k = self.params.range_sigma_per_m;
        r[(0, 0)] += (k * range) * (k * range);
        r
    }

    /// Update with the observations of one scan at time `t` (eqs. (19)-(34)).
    ///
    /// 1. Tentative landmarks unseen for longer than the timeout are pruned.
    /// 2. Association, on the predicted state: an observation with an identity goes to the
    ///    landmark with that identity (a new one if none has it); one without goes to the
    ///    nearest landmark by squared Mahalanobis distance v^T S^-1 v (eq. (24) and the
    ///    chi-square test below it) if that is below [`EkfParams::gate_chi2`], each landmark
    ///    taking at most one observation per scan (greedy global nearest neighbour: pairs in
    ///    increasing distance); an unmatched one starts a landmark if it is at least
    ///    [`EkfParams::new_landmark_chi2`] from every landmark, and is ambiguous otherwise.
    /// 3. The associated observations are applied one after the other (the paper's stacked
    ///    update, sequentially: R is block-diagonal, so this is the same estimator, with
    ///    H re-linearised at each intermediate estimate): K = P H^T S^-1 (eq. (19)),
    ///    x += K v (bearing innovation wrapped to (-pi, pi], eq. (21)), and instead of
    ///    eq. (20)'s P = (I - K H) P, which loses symmetry and definiteness in long runs, the
    ///    Joseph form (I - K H) P (I - K H)^T + K R K^T, evaluated exactly in O(n^2) through
    ///    H's sparsity as P - K B - B^T K^T + K S K^T with B = H P, in a form that is
    ///    exactly symmetric in floating point.
    /// 4. New landmarks are added (eqs. (29)-(34)) from the updated pose; eq. (29) writes
    ///    the predicted x_{k|k-1}, but the landmarks of this scan are already in the
    ///    estimate, so the current one is used (equal when nothing was associated).
    /// 5. P is checked (finite, every variance >= 0, robot block and each landmark block
    ///    positive semi-definite: O(n)); on failure the status becomes
    ///    [`EkfStatus::Diverged`].
    pub fn update(
        &mut self,
        t: f64,
        observations: &[Observation],
    ) -> Result<ObservationCounts, UpdateError> {
        if self.divergence.is_some() {
            return Err(UpdateError::Diverged);
        }
        if !t.is_finite() {
            return Err(UpdateError::NonFiniteTime { t });
        }
        let mut counts = ObservationCounts {
            received: observations.len() as u64,
            pruned: self.prune_stale(t) as u64,
            ..Default::default()
        };
        self.scan.clear();
        for o in observations {
            if !(o.range.is_finite() && o.bearing.is_finite() && o.range > MIN_OBSERVATION_RANGE_M)
            {
                counts.reject(Reject::Invalid);
            } else if self.scan.len() >= self.params.max_observations_per_scan {
                counts.reject(Reject::Overflow);
            } else {
                self.scan.push(Pending {
                    z: Vector2::new(o.range, wrap_angle(o.bearing)),
                    tag: o.id,
                    decision: Decision::Unassigned,
                    d2: f64::INFINITY,
                });
            }
        }
        self.associate();
        self.last_nis_sum = 0.0;
        for k in 0..self.scan.len() {
            let p = self.scan[k];
            if let Decision::Assign(slot) = p.decision {
                if self.apply_observation(p.z, slot) {
                    counts.associated += 1;
                    self.last_nis_sum += p.d2;
                    self.last_association_t = Some(t);
                    let info = &mut self.landmarks[slot];
                    info.sightings = info.sightings.saturating_add(1);
                    info.last_seen = t;
                    if !info.confirmed && info.sightings >= self.params.confirm_sightings {
                        info.confirmed = true;
                        counts.confirmed += 1;
                    }
                } else {
                    counts.reject(Reject::Degenerate);
                }
            }
        }
        for k in 0..self.scan.len() {
            let p = self.scan[k];
            match p.decision {
                Decision::New => {
                    if self.params.localize {
                        counts.reject(Reject::Unmapped);
                    } else if self.landmarks.len() >= self.cap {
                        counts.reject(Reject::Cap);
                    } else {
                        self.augment(t, p.z, p.tag);
                        counts.new_landmarks += 1;
                        if self.landmarks.last().is_some_and(|l| l.confirmed) {
                            counts.confirmed += 1;
                        }
                    }
                }
                Decision::Ambiguous => {
                    counts.ambiguous += 1;
                    self.last_nis_sum += p.d2.min(self.params.new_landmark_chi2);
                }
                Decision::Rejected(r) => counts.reject(r),
                Decision::Assign(_) | Decision::Unassigned => {}
            }
        }
        self.last_t = Some(self.last_t.map_or(t, |l| l.max(t)));
        self.counters.observations.add(&counts);
        if let Err(reason) = self.check_blocks(Operation::Update) {
            self.divergence = Some(reason);
            return Err(UpdateError::Diverged);
        }
        self.counters.updates += 1;
        Ok(counts)
    }

    /// One observation's EKF update (eqs. (19)-(28), Joseph form). False (nothing changed)
    /// if the landmark is at the vehicle centre or S is not positive-definite.
    fn apply_observation(&mut self, z: Vector2<f64>, slot: usize) -> bool {
        if self.params.localize {
            return self.apply_on_fixed_map(z, slot);
        }
        let n = self.n();
        let li = 3 + 2 * slot;
        let pose = self.pose();
        let lm = self.landmark_pos(slot);
        let (Some(zhat), Some((hx, hy))) = (observe(pose, lm), observation_jacobians(pose, lm))
        else {
            return false;
        };
        let r = self.r_at(zhat.x);
        let idx = [0, 1, 2, li, li + 1];
        let h = [
            [hx[(0, 0)], hx[(0, 1)], hx[(0, 2)], hy[(0, 0)], hy[(0, 1)]],
            [hx[(1, 0)], hx[(1, 1)], hx[(1, 2)], hy[(1, 0)], hy[(1, 1)]],
        ];
        // P H^T (n x 2): only the five non-zero columns of H contribute.
        let pht = &mut self.pht[..n];
        pht.fill([0.0; 3]);
        for (c, &col) in idx.iter().enumerate() {
            let column = self.p.column(col);
            let (h0, h1) = (h[0][c], h[1][c]);
            for (row, acc) in pht.iter_mut().enumerate() {
                let v = column[row];
                acc[0] += v * h0;
                acc[1] += v * h1;
            }
        }
        // S = H P H^T + R (eq. (24)).
        let mut s = r;
        for (c, &col) in idx.iter().enumerate() {
            for a in 0..2 {
                for b in 0..2 {
                    s[(a, b)] += h[a][c] * pht[col][b];
                }
            }
        }
        let off = 0.5 * (s[(0, 1)] + s[(1, 0)]);
        s[(0, 1)] = off;
        s[(1, 0)] = off;
        let Some(s_inv) = spd_inverse2(s) else {
            return false;
        };
        // Cholesky factor L of S (positive-definite: checked by spd_inverse2).
        let l00 = s[(0, 0)].sqrt();
        let l10 = s[(1, 0)] / l00;
        let l11 = (s[(1, 1)] - l10 * l10).max(0.0).sqrt();
        let v = Vector2::new(z.x - zhat.x, wrap_angle(z.y - zhat.y));
        let rows = pht
            .iter()
            .zip(&mut self.gain[..n])
            .zip(&mut self.gain_l[..n])
            .zip(&mut self.x.as_mut_slice()[..n]);
        for (((b, gain), gain_l), x) in rows {
            let k0 = b[0] * s_inv[(0, 0)] + b[1] * s_inv[(1, 0)];
            let k1 = b[0] * s_inv[(0, 1)] + b[1] * s_inv[(1, 1)];
            *gain = [k0, k1, 0.0];
            *gain_l = [k0 * l00 + k1 * l10, k1 * l11, 0.0];
            *x += k0 * v.x + k1 * v.y;
        }
        self.x[2] = wrap_angle(self.x[2]);
        self.p_finite &= joseph_update::<2>(
            &mut self.p,
            n,
            &self.gain[..n],
            &self.pht[..n],
            &self.gain_l[..n],
            &mut self.soa,
        );
        true
    }

    /// One observation's update of the pose alone against a landmark of a fixed map
    /// ([`EkfParams::localize`]): H_x = dh/dx_v, S = H_x P_xx H_x^T + (H_y P_ll H_y^T + R)
    /// (the landmark's uncertainty as part of the measurement noise), K = P_xx H_x^T S^-1,
    /// the Joseph form on the 3 x 3 block only. O(1). False (nothing changed) as
    /// [`Ekf::apply_observation`].
    fn apply_on_fixed_map(&mut self, z: Vector2<f64>, slot: usize) -> bool {
        let li = 3 + 2 * slot;
        let pose = self.pose();
        let lm = self.landmark_pos(slot);
        let (Some(zhat), Some((hx, hy))) = (observe(pose, lm), observation_jacobians(pose, lm))
        else {
            return false;
        };
        let prr = self.pose_covariance();
        let pll: Matrix2<f64> = self.p.fixed_view::<2, 2>(li, li).into_owned();
        let pht: Matrix3x2<f64> = prr * hx.transpose();
        let mut s = hx * pht + hy * pll * hy.transpose() + self.r_at(zhat.x);
        let off = 0.5 * (s[(0, 1)] + s[(1, 0)]);
        s[(0, 1)] = off;
        s[(1, 0)] = off;
        let Some(s_inv) = spd_inverse2(s) else {
            return false;
        };
        let l00 = s[(0, 0)].sqrt();
        let l10 = s[(1, 0)] / l00;
        let l11 = (s[(1, 1)] - l10 * l10).max(0.0).sqrt();
        let v = Vector2::new(z.x - zhat.x, wrap_angle(z.y - zhat.y));
        for i in 0..3 {
            let b = [pht[(i, 0)], pht[(i, 1)]];
            let k0 = b[0] * s_inv[(0, 0)] + b[1] * s_inv[(1, 0)];
            let k1 = b[0] * s_inv[(0, 1)] + b[1] * s_inv[(1, 1)];
            self.pht[i] = [b[0], b[1], 0.0];
            self.gain[i] = [k0, k1, 0.0];
            self.gain_l[i] = [k0 * l00 + k1 * l10, k1 * l11, 0.0];
            self.x[i] += k0 * v.x + k1 * v.y;
        }
        self.x[2] = wrap_angle(self.x[2]);
        self.p_finite &= joseph_update::<2>(
            &mut self.p,
            3,
            &self.gain[..3],
            &self.pht[..3],
            &self.gain_l[..3],
            &mut self.soa,
        );
        true
    }
}
