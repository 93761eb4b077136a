//! The EKF-SLAM filter of section 4: prediction (eqs. 9-18), update (eqs. 19-28),
//! augmentation (eqs. 29-34), data association and landmark management.
//!
//! # State and storage
//! The state is `[X, Y, theta, x_1, y_1, ..., x_n, y_n]` (eq. (9)'s x) and P its covariance
//! (eq. (13)). Both are allocated once, in [`Ekf::new`], for the landmark cap
//! ([`EkfParams::max_landmarks`]): a `(3 + 2 cap)`-vector and a `(3 + 2 cap)^2` matrix of
//! which the top-left `n = 3 + 2 m` block is active (m landmarks). P is stored in full and
//! kept exactly symmetric (every write goes to both triangles, or uses a formula that is
//! exactly symmetric in floating point).
//!
//! # What allocates
//! Only [`Ekf::new`] (and [`Ekf::check_covariance`], a diagnostic). [`Ekf::predict`],
//! [`Ekf::update`] (association, the EKF update, augmentation of new landmarks, pruning),
//! [`Ekf::fuse_pose`] and [`Ekf::reset`] work in the preallocated state, covariance and
//! workspaces: augmentation grows the *active* size within the preallocated storage, and a
//! scan with more observations than [`EkfParams::max_observations_per_scan`] has the excess
//! refused (counted), not stored.
//!
//! # Costs
//! Prediction is O(n): only the robot block and the robot-landmark cross terms change
//! (eq. (14)'s structure: A_k is the identity outside the robot block). One observation's
//! update is O(n^2) (the covariance update touches all of P), association O(obs x m).
//!
//! # Where each part is
//! - `filter.rs`: [`Ekf`], its storage, construction, reset and accessors;
//! - `params.rs`: [`EkfParams`] and [`EkfNewError`];
//! - `predict.rs`: [`Ekf::predict`]; `update.rs`: [`Ekf::update`] and [`Observation`];
//!   `association.rs`: which landmark an observation is of; `landmarks.rs`: augmentation,
//!   pruning and [`LandmarkView`]; `fusion.rs`: [`Ekf::fuse_pose`];
//! - `prior_map.rs`: [`Ekf::set_map`]; `snapshot.rs`: [`EkfSnapshot`] and [`Ekf::restore`];
//! - `health.rs`: [`EkfStatus`], divergence and the covariance checks; `counts.rs`:
//!   [`ObservationCounts`] and [`Counters`]; `linalg.rs`: the 2x2 and Joseph-form kernels.

mod association;
mod counts;
mod filter;
mod fusion;
mod health;
mod landmarks;
mod linalg;
mod params;
mod predict;
mod prior_map;
mod snapshot;
mod update;

pub use counts::{Counters, ObservationCounts};
pub use filter::Ekf;
pub use fusion::FuseError;
pub use health::{CovarianceError, DivergenceReason, EkfStatus, Operation};
pub use landmarks::{LandmarkView, PruneError};
pub use params::{EkfNewError, EkfParams, MAX_LANDMARKS_LIMIT, MAX_OBSERVATIONS_LIMIT};
pub use predict::PredictError;
pub use prior_map::SetMapError;
pub use snapshot::{EkfSnapshot, LandmarkRecord, RestoreError};
pub use update::{Observation, UpdateError};

/// A range-bearing observation with identity `id` (the unit tests' shorthand).
#[cfg(test)]
fn obs(range: f64, bearing: f64, id: u32) -> Observation {
    Observation {
        range,
        bearing,
        id: Some(id),
    }
}
