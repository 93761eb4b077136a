//! The filter's whole state out and back in: [`EkfSnapshot`] (what a checkpoint holds),
//! [`Ekf::snapshot_into`], [`Ekf::restore`] and its error [`RestoreError`] (also that of
//! [`Ekf::reset_with`]).

use core::fmt;

use agv_model::{Pose2, wrap_angle};

use super::health::{MatrixFault, check_matrix};
use super::landmarks::LandmarkInfo;
use super::{CovarianceError, Ekf};

#[cfg(doc)]
use super::{Counters, EkfParams, EkfStatus};

/// One landmark of an [`EkfSnapshot`]: what the filter knows of it besides its position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkRecord {
    /// The filter's id.
    pub id: u32,
    /// The sensor's identity, if its observations carried one.
    pub tag: Option<u32>,
    /// Observations associated with it.
    pub sightings: u32,
    /// Reached [`EkfParams::confirm_sightings`].
    pub confirmed: bool,
    /// Time of its last sighting, s (the filter's time).
    pub last_seen: f64,
}

/// The whole state of a filter, to be written to a checkpoint and taken back by
/// [`Ekf::restore`]: the state vector, the full covariance, the landmarks in state order,
/// the next id and the times that make the status.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EkfSnapshot {
    /// `[X, Y, theta, x_1, y_1, ...]`, n = 3 + 2 m entries.
    pub state: Vec<f64>,
    /// P, n x n, row-major.
    pub covariance: Vec<f64>,
    /// The m landmarks, in state order.
    pub landmarks: Vec<LandmarkRecord>,
    /// The id the next new landmark gets.
    pub next_id: u32,
    /// Latest time given to any operation, s.
    pub last_t: Option<f64>,
    /// Time of the latest association, s.
    pub last_association_t: Option<f64>,
}

impl EkfSnapshot {
    /// An empty snapshot with room for `max_landmarks` (so that [`Ekf::snapshot_into`]
    /// does not allocate).
    pub fn with_capacity(max_landmarks: usize) -> Self {
        let n = 3 + 2 * max_landmarks;
        Self {
            state: Vec::with_capacity(n),
            covariance: Vec::with_capacity(n * n),
            landmarks: Vec::with_capacity(max_landmarks),
            ..Self::default()
        }
    }

    /// The pose (X, Y, theta), `None` when the state is shorter than 3.
    pub fn pose(&self) -> Option<Pose2> {
        match self.state[..] {
            [x, y, theta, ..] => Some(Pose2 { x, y, theta }),
            _ => None,
        }
    }
}

/// Why [`Ekf::restore`] or [`Ekf::reset_with`] refused a state (the filter is unchanged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RestoreError {
    /// More landmarks than the filter's cap.
    TooManyLandmarks {
        /// Landmarks in the snapshot.
        got: usize,
        /// The cap.
        cap: usize,
    },
    /// The state or the covariance does not have the size the landmarks give.
    Shape {
        /// Entries of the state vector.
        state: usize,
        /// Entries of the covariance.
        covariance: usize,
        /// Landmarks.
        landmarks: usize,
    },
    /// A state, covariance or time entry is NaN or infinite.
    NonFinite {
        /// What: `state`, `covariance`, `time`.
        what: &'static str,
        /// Index of the entry.
        index: usize,
    },
    /// The covariance is not symmetric, or not positive semi-definite.
    NotACovariance(CovarianceError),
    /// Two landmarks share an id.
    DuplicateId {
        /// The id.
        id: u32,
    },
}

impl fmt::Display for RestoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RestoreError::TooManyLandmarks { got, cap } => {
                write!(f, "{got} landmarks, more than the cap of {cap}")
            }
            RestoreError::Shape {
                state,
                covariance,
                landmarks,
            } => write!(
                f,
                "{landmarks} landmarks need a state of {} and a covariance of {} entries (got {state} and {covariance})",
                3 + 2 * landmarks,
                (3 + 2 * landmarks) * (3 + 2 * landmarks)
            ),
            RestoreError::NonFinite { what, index } => {
                write!(f, "{what} entry {index} is NaN or infinite")
            }
            RestoreError::NotACovariance(e) => write!(f, "covariance: {e}"),
            RestoreError::DuplicateId { id } => write!(f, "landmark id {id} appears twice"),
        }
    }
}

impl std::error::Error for RestoreError {}

impl Ekf {
    /// Writes the whole state into `s` (no allocation when `s` was made by
    /// [`EkfSnapshot::with_capacity`] for this filter's cap).
    pub fn snapshot_into(&self, s: &mut EkfSnapshot) {
        let n = self.n();
        s.state.clear();
        s.state.extend_from_slice(&self.x.as_slice()[..n]);
        s.covariance.clear();
        for r in 0..n {
            s.covariance.extend((0..n).map(|c| self.p[(r, c)]));
        }
        s.landmarks.clear();
        s.landmarks
            .extend(self.landmarks.iter().map(|l| LandmarkRecord {
                id: l.id,
                tag: l.tag,
                sightings: l.sightings,
                confirmed: l.confirmed,
                last_seen: l.last_seen,
            }));
        s.next_id = self.next_id;
        s.last_t = self.last_t;
        s.last_association_t = self.last_association_t;
    }

    /// Takes back a state written by [`Ekf::snapshot_into`] (by this process or an earlier
    /// one), with every time moved by `time_shift_s` (the snapshot's filter time base to
    /// this filter's). Checks the shape, the cap, that every entry is finite, the ids are
    /// unique and P is a covariance (symmetric, positive semi-definite: a Cholesky
    /// factorisation, O(n^3), allocating: for a start, not for the control loop); on any
    /// failure the filter is unchanged. Clears [`EkfStatus::Diverged`]; the counters are
    /// kept ([`Counters::restores`]).
    pub fn restore(&mut self, s: &EkfSnapshot, time_shift_s: f64) -> Result<(), RestoreError> {
        let m = s.landmarks.len();
        if m > self.cap {
            return Err(RestoreError::TooManyLandmarks {
                got: m,
                cap: self.cap,
            });
        }
        let n = 3 + 2 * m;
        if s.state.len() != n || s.covariance.len() != n * n {
            return Err(RestoreError::Shape {
                state: s.state.len(),
                covariance: s.covariance.len(),
                landmarks: m,
            });
        }
        if let Some(index) = s.state.iter().position(|v| !v.is_finite()) {
            return Err(RestoreError::NonFinite {
                what: "state",
                index,
            });
        }
        let times = s.landmarks.iter().map(|l| Some(l.last_seen)).chain([
            s.last_t,
            s.last_association_t,
            Some(time_shift_s),
        ]);
        if let Some(index) = times
            .into_iter()
            .position(|t| t.is_some_and(|t| !t.is_finite()))
        {
            return Err(RestoreError::NonFinite {
                what: "time",
                index,
            });
        }
        for (k, l) in s.landmarks.iter().enumerate() {
            if s.landmarks[..k].iter().any(|o| o.id == l.id) {
                return Err(RestoreError::DuplicateId { id: l.id });
            }
        }
        check_matrix(&s.covariance, n).map_err(|e| match e {
            MatrixFault::NonFinite(index) => RestoreError::NonFinite {
                what: "covariance",
                index,
            },
            MatrixFault::Covariance(c) => RestoreError::NotACovariance(c),
        })?;
        self.x.as_mut_slice()[..n].copy_from_slice(&s.state);
        self.x[2] = wrap_angle(self.x[2]);
        for r in 0..n {
            for c in 0..n {
                self.p[(r, c)] = s.covariance[r * n + c];
            }
        }
        if self.params.localize {
            // Localising, the pose is uncorrelated with the (constant) map.
            for r in 0..3 {
                for c in 3..n {
                    self.p[(r, c)] = 0.0;
                    self.p[(c, r)] = 0.0;
                }
            }
        }
        self.landmarks.clear();
        self.landmarks
            .extend(s.landmarks.iter().map(|l| LandmarkInfo {
                id: l.id,
                tag: l.tag,
                sightings: l.sightings,
                confirmed: l.confirmed,
                last_seen: l.last_seen + time_shift_s,
            }));
        let max_id = s.landmarks.iter().map(|l| l.id).max().unwrap_or(0);
        self.next_id = s.next_id.max(max_id.wrapping_add(1)).max(1);
        self.last_t = s.last_t.map(|t| t + time_shift_s);
        self.last_association_t = s.last_association_t.map(|t| t + time_shift_s);
        self.divergence = None;
        self.p_finite = true;
        self.counters.restores += 1;
        Ok(())
    }
}
