//! EKF-SLAM of the AGV after Pratama et al., "Positioning and Obstacle Avoidance of
//! Automatic Guided Vehicle in Partially Known Environment", section 4 (eqs. 7-34, Table 1):
//! wheel-encoder prediction, range-bearing landmark updates, augmentation of new landmarks,
//! data association, landmark management, spike landmark extraction from a laser scan, and a
//! log replay with the error against a ground truth.
//!
//! A pure library: inputs and time are arguments, there are no clocks and no I/O, and no
//! input makes it panic (NaN/inf, empty scans, a singular S: errors, or skips with a counted
//! reason). The kinematics are [`agv_model`]'s (b is the *half* track, eq. (3); the
//! translation uses the midpoint heading theta + dtheta/2, consistent with eqs. (15)/(17)).
//!
//! - [`Ekf`] ([`ekf`]): the filter. [`Ekf::predict`] (eqs. 9-18, O(n)), [`Ekf::update`]
//!   (association, eqs. 19-28 in Joseph form, augmentation eqs. 29-34, pruning),
//!   [`Ekf::fuse_pose`] (optional absolute pose, e.g. NAV200). Preallocated for the landmark
//!   cap: predict and update do not allocate.
//! - [`equations`]: the models and Jacobians (A, W, H, Y_x, Y_z) as pure functions, and
//!   eq. (8) corrected to REP-103.
//! - [`spike`]: pole-like landmarks from a scan (section 4.1).
//! - [`replay`](mod@replay): the text log format, a run over it with error figures against the truth and
//!   against dead reckoning.
//! - [`mrclam`]: converter from the UTIAS MRCLAM dataset to that log format.
//!
//! # Corrections to the paper, and gaps filled
//! - Eq. (8): the rotation is printed `[sin th, cos th; -cos th, sin th]`; in REP-103 frames it
//!   is `[cos th, -sin th; sin th, cos th]` ([`equations::sensor_to_world`]).
//! - Eq. (17): as printed it is the Jacobian with respect to wheel *travel* with b the *full*
//!   track; with the paper's input u = (dphi_R, dphi_L) (eq. (12)) and the half track of
//!   eq. (3) it is `r/2 [cos - ds/(2b) sin, cos + ds/(2b) sin; sin + ds/(2b) cos,
//!   sin - ds/(2b) cos; 1/b, -1/b]` ([`equations::motion_jacobians`]).
//! - Eqs. (5)/(11) print theta + dtheta in the translation, eqs. (15)/(17) linearise
//!   theta + dtheta/2: the midpoint is used throughout (as [`agv_model`] does).
//! - Eq. (12) calls b the distance between the wheels; eq. (3) uses the half track: half
//!   track everywhere.
//! - Eq. (20), P = (I - K H) P, is replaced by the Joseph form (evaluated in O(n^2)); P is kept
//!   exactly symmetric and checked after every update ([`EkfStatus::Diverged`]).
//! - Eqs. (22)/(23) print tan^-1(dy/dx): atan2 is used, and the bearing innovation is wrapped
//!   to (-pi, pi]. Eq. (23) derives z from the landmark's world position (eq. (8)), which is
//!   circular; z is simply the observation, converted to the vehicle centre (scanner offset
//!   D) by [`equations::sensor_to_vehicle`].
//! - Eq. (25): sigma_rho_rho and sigma_alpha_alpha (Table 1: 0.002, 0.001) are variances.
//! - Eq. (28): the printed F_y is garbled; the update uses the two non-zero blocks of H
//!   directly.
//! - Eq. (29) augments x_{k|k-1}; the landmarks of the scan being already fused, the current
//!   estimate is used (the same when nothing was associated).
//! - Table 1's P0 = 0 (3x3) makes P only positive *semi*-definite at the start; the checks
//!   accept that (with a tolerance of 1e-12 of the largest variance).
//! - The paper gives no k_r, k_l, nor the association threshold gamma, nor any landmark
//!   management: the defaults are in [`EkfParams`].

#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod ekf;
pub mod equations;
pub mod mrclam;
pub mod replay;
pub mod spike;

pub use ekf::{
    Counters, CovarianceError, DivergenceReason, Ekf, EkfNewError, EkfParams, EkfStatus, FuseError,
    LandmarkView, Observation, ObservationCounts, Operation, PredictError, PruneError, UpdateError,
};
pub use replay::{ReplayError, ReplayParams, ReplaySummary, replay};
pub use spike::{SpikeError, SpikeParams, SpikeReport, extract_spikes};
