//! Landmark management: what the filter knows of each landmark ([`LandmarkView`], and the
//! bookkeeping beside the state), augmentation with a new landmark (eqs. (29)-(34)) and the
//! pruning of tentative landmarks ([`Ekf::prune`], error [`PruneError`]).

use core::fmt;

use nalgebra::{Matrix2, Vector2, Vector3};

use super::Ekf;
use crate::equations::{inverse_observation, inverse_observation_jacobians};

#[cfg(doc)]
use super::{EkfParams, EkfStatus};

/// A landmark of the map, as [`Ekf::landmarks`] shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkView {
    /// The filter's id: stable for the landmark's life, never reused.
    pub id: u32,
    /// The sensor's identity of the landmark, if its observations carried one.
    pub tag: Option<u32>,
    /// World x, m.
    pub x: f64,
    /// World y, m.
    pub y: f64,
    /// Covariance of (x, y), m^2.
    pub covariance: Matrix2<f64>,
    /// Observations associated with it, the one that started it included.
    pub sightings: u32,
    /// Reached [`EkfParams::confirm_sightings`]; tentative landmarks may be pruned.
    pub confirmed: bool,
    /// Time of its last sighting, s.
    pub last_seen: f64,
}

#[derive(Debug, Clone, Copy)]
pub(super) struct LandmarkInfo {
    pub(super) id: u32,
    pub(super) tag: Option<u32>,
    pub(super) sightings: u32,
    pub(super) confirmed: bool,
    pub(super) last_seen: f64,
}

/// Error of [`Ekf::prune`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PruneError {
    /// The filter is [`EkfStatus::Diverged`].
    Diverged,
    /// The time is NaN or infinite.
    NonFiniteTime {
        /// The time given.
        t: f64,
    },
}

impl fmt::Display for PruneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PruneError::Diverged => f.write_str("EKF prune: the filter has diverged (reset it)"),
            PruneError::NonFiniteTime { t } => write!(f, "EKF prune: time is not finite ({t})"),
        }
    }
}

impl std::error::Error for PruneError {}

impl Ekf {
    /// Landmarks in the state (tentative and confirmed).
    pub fn landmark_count(&self) -> usize {
        self.landmarks.len()
    }

    /// The landmarks, in state order (which changes when one is pruned; ids do not).
    pub fn landmarks(&self) -> impl ExactSizeIterator<Item = LandmarkView> + '_ {
        (0..self.landmarks.len()).map(|s| self.view(s))
    }

    /// The landmark with filter id `id`.
    pub fn landmark(&self, id: u32) -> Option<LandmarkView> {
        self.landmarks
            .iter()
            .position(|l| l.id == id)
            .map(|s| self.view(s))
    }

    fn view(&self, slot: usize) -> LandmarkView {
        let info = self.landmarks[slot];
        let li = 3 + 2 * slot;
        LandmarkView {
            id: info.id,
            tag: info.tag,
            x: self.x[li],
            y: self.x[li + 1],
            covariance: self.p.fixed_view::<2, 2>(li, li).into_owned(),
            sightings: info.sightings,
            confirmed: info.confirmed,
            last_seen: info.last_seen,
        }
    }

    pub(super) fn landmark_pos(&self, slot: usize) -> Vector2<f64> {
        let li = 3 + 2 * slot;
        Vector2::new(self.x[li], self.x[li + 1])
    }

    /// Removes the tentative landmarks not seen for longer than
    /// [`EkfParams::tentative_timeout_s`] before `t` (from the state and from P: the last
    /// landmark's rows and columns move into the freed slot, O(n) each). Returns how many.
    /// [`Ekf::update`] does this first on every call.
    pub fn prune(&mut self, t: f64) -> Result<usize, PruneError> {
        if self.divergence.is_some() {
            return Err(PruneError::Diverged);
        }
        if !t.is_finite() {
            return Err(PruneError::NonFiniteTime { t });
        }
        let pruned = self.prune_stale(t);
        self.counters.observations.pruned += pruned as u64;
        Ok(pruned)
    }

    pub(super) fn prune_stale(&mut self, t: f64) -> usize {
        let mut pruned = 0;
        for slot in (0..self.landmarks.len()).rev() {
            let l = self.landmarks[slot];
            if !l.confirmed && t - l.last_seen > self.params.tentative_timeout_s {
                self.remove_slot(slot);
                pruned += 1;
            }
        }
        pruned
    }

    fn remove_slot(&mut self, slot: usize) {
        let last = self.landmarks.len() - 1;
        let n = self.n();
        if slot != last {
            let (i, l) = (3 + 2 * slot, 3 + 2 * last);
            self.x[i] = self.x[l];
            self.x[i + 1] = self.x[l + 1];
            for a in 0..2 {
                for r in 0..n {
                    self.p[(r, i + a)] = self.p[(r, l + a)];
                }
            }
            for a in 0..2 {
                for c in 0..n {
                    self.p[(i + a, c)] = self.p[(l + a, c)];
                }
            }
        }
        self.landmarks.swap_remove(slot);
    }

    /// Augmentation with a landmark seen at `z` (eqs. (29)-(34)): y = y(x_v, z) (eq. (30));
    /// its cross-covariance Y_x P_x(x~y_n) (eqs. (31)-(32)) and its block
    /// Y_x P_xx Y_x^T + Y_z R Y_z^T (eqs. (31), (33), (34)). O(n), within the preallocated P.
    pub(super) fn augment(&mut self, t: f64, z: Vector2<f64>, tag: Option<u32>) {
        let n = self.n();
        let pose = self.pose();
        let y = inverse_observation(pose, z);
        let (yx, yz) = inverse_observation_jacobians(pose, z);
        self.x[n] = y.x;
        self.x[n + 1] = y.y;
        for c in 0..n {
            let col = Vector3::new(self.p[(0, c)], self.p[(1, c)], self.p[(2, c)]);
            let v = yx * col;
            for a in 0..2 {
                self.p[(n + a, c)] = v[a];
                self.p[(c, n + a)] = v[a];
            }
        }
        let prr = self.pose_covariance();
        let mut block = yx * prr * yx.transpose() + yz * self.r_at(z.x) * yz.transpose();
        block = (block + block.transpose()) * 0.5;
        self.p.fixed_view_mut::<2, 2>(n, n).copy_from(&block);
        self.landmarks.push(LandmarkInfo {
            id: self.next_id,
            tag,
            sightings: 1,
            confirmed: self.params.confirm_sightings <= 1
                || (tag.is_some() && self.params.confirm_identified_at_once),
            last_seen: t,
        });
        self.next_id = self.next_id.wrapping_add(1);
    }
}
