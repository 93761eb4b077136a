//! Data association: which landmark each observation of a scan is of (by identity, or by
//! Mahalanobis gating and greedy global nearest neighbour), or whether it starts one, is
//! ambiguous or is rejected. The rules are [`Ekf::update`]'s step 2.

use agv_model::wrap_angle;
use nalgebra::{Matrix2, Matrix3x2, Vector2};

use super::Ekf;
use super::counts::Reject;
use super::linalg::mahalanobis2;
use crate::equations::{observation_jacobians, observe};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Decision {
    Unassigned,
    Assign(usize),
    New,
    Ambiguous,
    Rejected(Reject),
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Pending {
    pub(super) z: Vector2<f64>,
    pub(super) tag: Option<u32>,
    pub(super) decision: Decision,
    /// Squared Mahalanobis distance to the assigned landmark (tagged) or to the nearest one.
    pub(super) d2: f64,
}

impl Ekf {
    /// The innovation v = z - h (bearing wrapped) and its covariance S (eq. (24), from the
    /// pair's blocks of P only, O(1)) of observation `z` against landmark `slot`.
    fn innovation(&self, z: Vector2<f64>, slot: usize) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let pose = self.pose();
        let lm = self.landmark_pos(slot);
        let zhat = observe(pose, lm)?;
        let (hx, hy) = observation_jacobians(pose, lm)?;
        let li = 3 + 2 * slot;
        let prr = self.p.fixed_view::<3, 3>(0, 0);
        let prl: Matrix3x2<f64> = self.p.fixed_view::<3, 2>(0, li).into_owned();
        let pll = self.p.fixed_view::<2, 2>(li, li);
        let cross = hx * prl * hy.transpose();
        let s = hx * prr * hx.transpose()
            + cross
            + cross.transpose()
            + hy * pll * hy.transpose()
            + self.r_at(zhat.x);
        let v = Vector2::new(z.x - zhat.x, wrap_angle(z.y - zhat.y));
        Some((v, s))
    }

    pub(super) fn associate(&mut self) {
        let m = self.landmarks.len();
        self.slot_taken[..m].fill(false);
        // Observations with identity.
        for k in 0..self.scan.len() {
            let Some(tag) = self.scan[k].tag else {
                continue;
            };
            let z = self.scan[k].z;
            match self.landmarks.iter().position(|l| l.tag == Some(tag)) {
                Some(slot) => {
                    let Some(d2) = self
                        .innovation(z, slot)
                        .and_then(|(v, s)| mahalanobis2(v, s))
                    else {
                        self.scan[k].decision = Decision::Rejected(Reject::Degenerate);
                        continue;
                    };
                    self.scan[k].d2 = d2;
                    if self.params.outlier_chi2.is_some_and(|g| d2 > g) {
                        self.scan[k].decision = Decision::Rejected(Reject::Outlier);
                        continue;
                    }
                    let earlier = (0..k).find(|&j| self.scan[j].decision == Decision::Assign(slot));
                    match earlier {
                        Some(j) if self.scan[j].d2 <= d2 => {
                            self.scan[k].decision = Decision::Rejected(Reject::Duplicate);
                        }
                        Some(j) => {
                            self.scan[j].decision = Decision::Rejected(Reject::Duplicate);
                            self.scan[k].decision = Decision::Assign(slot);
                        }
                        None => {
                            self.scan[k].decision = Decision::Assign(slot);
                            self.slot_taken[slot] = true;
                        }
                    }
                }
                None => {
                    let dup = (0..k).any(|j| {
                        self.scan[j].decision == Decision::New && self.scan[j].tag == Some(tag)
                    });
                    self.scan[k].decision = if dup {
                        Decision::Rejected(Reject::Duplicate)
                    } else {
                        Decision::New
                    };
                }
            }
        }
        // Observations without identity: gate, then greedy global nearest neighbour.
        self.pairs.clear();
        for k in 0..self.scan.len() {
            if self.scan[k].tag.is_some() {
                continue;
            }
            let z = self.scan[k].z;
            let mut best = f64::INFINITY;
            for slot in 0..m {
                let Some(d2) = self
                    .innovation(z, slot)
                    .and_then(|(v, s)| mahalanobis2(v, s))
                else {
                    continue;
                };
                best = best.min(d2);
                if d2 < self.params.gate_chi2 && !self.slot_taken[slot] {
                    // Indices fit: k < MAX_OBSERVATIONS_LIMIT, slot < MAX_LANDMARKS_LIMIT.
                    self.pairs.push((d2, k as u16, slot as u16));
                }
            }
            self.scan[k].d2 = best;
        }
        self.pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, k, slot) in &self.pairs {
            let (k, slot) = (usize::from(k), usize::from(slot));
            if self.scan[k].decision == Decision::Unassigned && !self.slot_taken[slot] {
                self.scan[k].decision = Decision::Assign(slot);
                self.slot_taken[slot] = true;
            }
        }
        for p in &mut self.scan {
            if p.tag.is_none() && p.decision == Decision::Unassigned {
                p.decision = if p.d2 >= self.params.new_landmark_chi2 {
                    Decision::New
                } else {
                    Decision::Ambiguous
                };
            }
        }
    }
}
