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

use core::cmp::Ordering;
use core::fmt;

use agv_model::{DiffDrive, Pose2, Wheels, wrap_angle};
use nalgebra::{DMatrix, DMatrixView, DVector, Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::equations::{
    MIN_OBSERVATION_RANGE_M, inverse_observation, inverse_observation_jacobians, motion_jacobians,
    observation_jacobians, observe, process_noise,
};
use crate::map::{MapErrorKind, MapLandmark};

/// The largest landmark cap [`Ekf::new`] accepts (P is then about 16 MB).
pub const MAX_LANDMARKS_LIMIT: usize = 1000;
/// The largest [`EkfParams::max_observations_per_scan`] [`Ekf::new`] accepts.
pub const MAX_OBSERVATIONS_LIMIT: usize = 1024;

/// Parameters of the filter. Defaults: Table 1 of the paper where it gives a value
/// (r, b, R, P0), the workspace's vehicle configuration otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EkfParams {
    /// Wheel radius r, m (Table 1: 0.09).
    pub wheel_radius: f64,
    /// Half track b (centre to each wheel, eq. (3)), m (Table 1: 0.3).
    pub half_track: f64,
    /// k_r of eq. (18): variance of the right wheel's increment per rad turned, rad.
    pub kr: f64,
    /// k_l of eq. (18): variance of the left wheel's increment per rad turned, rad.
    pub kl: f64,
    /// Velocity random walk, added to eq. (18)'s wheel noise: variance of the distance
    /// travelled per second of prediction, m^2/s (0: the paper's model alone). It covers
    /// motion the wheel increments do not show (commanded rather than measured velocities,
    /// slip, a vehicle pushed at rest): unlike eq. (18) it grows with time, not with the
    /// increments.
    pub velocity_noise_m2_s: f64,
    /// The same for the heading: variance of the heading change per second, rad^2/s.
    pub yaw_rate_noise_rad2_s: f64,
    /// sigma_rho_rho of R, eq. (25): the *variance* of a range observation, m^2
    /// (Table 1: 0.002).
    pub sigma_rho_rho: f64,
    /// sigma_alpha_alpha of R, eq. (25): the *variance* of a bearing observation, rad^2
    /// (Table 1: 0.001).
    pub sigma_alpha_alpha: f64,
    /// Mahalanobis gate gamma (chi-square, 2 DOF) for associating an observation without
    /// identity with a landmark; 9.21 keeps 99 % of true matches.
    pub gate_chi2: f64,
    /// An observation without identity whose squared Mahalanobis distance to every landmark
    /// is at least this starts a new landmark; between `gate_chi2` and this it is ambiguous
    /// and ignored (counted). Must be >= `gate_chi2`.
    pub new_landmark_chi2: f64,
    /// If set, an observation *with* identity whose squared Mahalanobis distance to its
    /// landmark exceeds this is rejected as an outlier (counted); `None` trusts identities.
    pub outlier_chi2: Option<f64>,
    /// Sightings (the first included) after which a tentative landmark is confirmed.
    pub confirm_sightings: u32,
    /// A landmark started by an observation *with* identity is confirmed at once (never
    /// pruned): the identity says it is a landmark, not clutter, so its first sighting is
    /// not thrown away when the next comes after [`EkfParams::tentative_timeout_s`]. Off:
    /// identified landmarks are tentative like the others.
    pub confirm_identified_at_once: bool,
    /// A tentative landmark not seen again for longer than this is removed, s.
    pub tentative_timeout_s: f64,
    /// Landmarks the state may hold; new ones beyond it are refused (counted). At most
    /// [`MAX_LANDMARKS_LIMIT`].
    pub max_landmarks: usize,
    /// Observations one [`Ekf::update`] call uses; the excess is refused (counted). At most
    /// [`MAX_OBSERVATIONS_LIMIT`].
    pub max_observations_per_scan: usize,
    /// Diagonal of the initial pose covariance (x m^2, y m^2, theta rad^2); Table 1: P0 = 0.
    pub initial_pose_variance: [f64; 3],
    /// Accept absolute pose measurements ([`Ekf::fuse_pose`], e.g. NAV200). Off by default:
    /// the NAV200 is the paper's reference, not an input.
    pub fuse_absolute_pose: bool,
    /// If set, an absolute pose whose squared Mahalanobis distance (3 DOF) exceeds this is
    /// rejected (11.34 keeps 99 %).
    pub pose_gate_chi2: Option<f64>,
    /// Without an associated observation for this long the status is
    /// [`EkfStatus::DeadReckoning`], s.
    pub dead_reckoning_after_s: f64,
    /// Localisation on a fixed map ([`Ekf::set_map`]) instead of SLAM: the state that is
    /// estimated is the pose only (3 x 3), the landmarks are constants whose covariance is
    /// added to the innovation's (S = H_x P_xx H_x^T + H_y P_ll H_y^T + R), nothing is
    /// augmented (an observation of no landmark of the map is counted
    /// [`ObservationCounts::rejected_unmapped`]) and nothing is pruned. One observation's
    /// update is O(1) instead of O(n^2), a prediction O(1) instead of O(n).
    pub localize: bool,
}

impl Default for EkfParams {
    fn default() -> Self {
        Self {
            wheel_radius: 0.09,
            half_track: 0.3,
            kr: 0.0005,
            kl: 0.0005,
            velocity_noise_m2_s: 0.0,
            yaw_rate_noise_rad2_s: 0.0,
            sigma_rho_rho: 0.002,
            sigma_alpha_alpha: 0.001,
            gate_chi2: 9.21,
            new_landmark_chi2: 25.0,
            outlier_chi2: None,
            confirm_sightings: 3,
            confirm_identified_at_once: false,
            tentative_timeout_s: 2.0,
            max_landmarks: 200,
            max_observations_per_scan: 64,
            initial_pose_variance: [0.0; 3],
            fuse_absolute_pose: false,
            pose_gate_chi2: None,
            dead_reckoning_after_s: 1.0,
            localize: false,
        }
    }
}

impl EkfParams {
    /// The vehicle geometry these parameters describe.
    pub fn drive(&self) -> DiffDrive {
        DiffDrive {
            wheel_radius: self.wheel_radius,
            half_track: self.half_track,
        }
    }

    /// Checks every parameter; [`Ekf::new`] calls this.
    pub fn validate(&self) -> Result<(), EkfNewError> {
        fn check(
            name: &'static str,
            value: f64,
            ok: bool,
            requirement: &'static str,
        ) -> Result<(), EkfNewError> {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(EkfNewError::InvalidParameter {
                    name,
                    value,
                    requirement,
                })
            }
        }
        const POS: &str = "must be finite and > 0";
        const NONNEG: &str = "must be finite and >= 0";
        check(
            "wheel_radius",
            self.wheel_radius,
            self.wheel_radius > 0.0,
            POS,
        )?;
        check("half_track", self.half_track, self.half_track > 0.0, POS)?;
        check("kr", self.kr, self.kr >= 0.0, NONNEG)?;
        check("kl", self.kl, self.kl >= 0.0, NONNEG)?;
        check(
            "velocity_noise_m2_s",
            self.velocity_noise_m2_s,
            self.velocity_noise_m2_s >= 0.0,
            NONNEG,
        )?;
        check(
            "yaw_rate_noise_rad2_s",
            self.yaw_rate_noise_rad2_s,
            self.yaw_rate_noise_rad2_s >= 0.0,
            NONNEG,
        )?;
        check(
            "sigma_rho_rho",
            self.sigma_rho_rho,
            self.sigma_rho_rho > 0.0,
            POS,
        )?;
        check(
            "sigma_alpha_alpha",
            self.sigma_alpha_alpha,
            self.sigma_alpha_alpha > 0.0,
            POS,
        )?;
        check("gate_chi2", self.gate_chi2, self.gate_chi2 > 0.0, POS)?;
        check(
            "new_landmark_chi2",
            self.new_landmark_chi2,
            self.new_landmark_chi2 > 0.0,
            POS,
        )?;
        if self.new_landmark_chi2 < self.gate_chi2 {
            return Err(EkfNewError::ThresholdOrder {
                gate_chi2: self.gate_chi2,
                new_landmark_chi2: self.new_landmark_chi2,
            });
        }
        if let Some(v) = self.outlier_chi2 {
            check("outlier_chi2", v, v > 0.0, POS)?;
        }
        if let Some(v) = self.pose_gate_chi2 {
            check("pose_gate_chi2", v, v > 0.0, POS)?;
        }
        if self.confirm_sightings == 0 {
            return Err(EkfNewError::InvalidParameter {
                name: "confirm_sightings",
                value: 0.0,
                requirement: "must be >= 1",
            });
        }
        check(
            "tentative_timeout_s",
            self.tentative_timeout_s,
            self.tentative_timeout_s > 0.0,
            POS,
        )?;
        check(
            "dead_reckoning_after_s",
            self.dead_reckoning_after_s,
            self.dead_reckoning_after_s > 0.0,
            POS,
        )?;
        for (name, v) in [
            "initial_pose_variance[0]",
            "initial_pose_variance[1]",
            "initial_pose_variance[2]",
        ]
        .into_iter()
        .zip(self.initial_pose_variance)
        {
            check(name, v, v >= 0.0, NONNEG)?;
        }
        if self.max_landmarks > MAX_LANDMARKS_LIMIT {
            return Err(EkfNewError::SizeOutOfRange {
                name: "max_landmarks",
                value: self.max_landmarks,
                min: 0,
                max: MAX_LANDMARKS_LIMIT,
            });
        }
        if self.max_observations_per_scan == 0
            || self.max_observations_per_scan > MAX_OBSERVATIONS_LIMIT
        {
            return Err(EkfNewError::SizeOutOfRange {
                name: "max_observations_per_scan",
                value: self.max_observations_per_scan,
                min: 1,
                max: MAX_OBSERVATIONS_LIMIT,
            });
        }
        Ok(())
    }
}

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

/// Error of [`Ekf::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EkfNewError {
    /// A parameter is out of its range.
    InvalidParameter {
        /// The [`EkfParams`] field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// `new_landmark_chi2` is below `gate_chi2`.
    ThresholdOrder {
        /// The association gate.
        gate_chi2: f64,
        /// The new-landmark threshold.
        new_landmark_chi2: f64,
    },
    /// A size parameter is out of its range.
    SizeOutOfRange {
        /// The [`EkfParams`] field.
        name: &'static str,
        /// Its value.
        value: usize,
        /// The smallest value accepted.
        min: usize,
        /// The largest value accepted.
        max: usize,
    },
    /// The initial pose is not finite.
    NonFinitePose,
}

impl fmt::Display for EkfNewError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EkfNewError::InvalidParameter {
                name,
                value,
                requirement,
            } => write!(f, "EKF parameter {name}: {requirement} (got {value})"),
            EkfNewError::ThresholdOrder {
                gate_chi2,
                new_landmark_chi2,
            } => write!(
                f,
                "EKF parameter new_landmark_chi2: must be >= gate_chi2 ({gate_chi2}) (got {new_landmark_chi2})"
            ),
            EkfNewError::SizeOutOfRange {
                name,
                value,
                min,
                max,
            } => write!(
                f,
                "EKF parameter {name}: must be in {min}..={max} (got {value})"
            ),
            EkfNewError::NonFinitePose => f.write_str("EKF initial pose is not finite"),
        }
    }
}

impl std::error::Error for EkfNewError {}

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

/// What happened to the observations of [`Ekf::update`] calls: returned per call, and
/// accumulated in [`Counters::observations`]. `rejected` is the sum of the `rejected_*`
/// reasons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ObservationCounts {
    /// Observations given.
    pub received: u64,
    /// Used in an EKF update of an existing landmark (eqs. 19-28).
    pub associated: u64,
    /// Started a new (tentative) landmark (eqs. 29-34).
    pub new_landmarks: u64,
    /// Without identity, not clearly a known landmark nor clearly a new one: its distance to
    /// the nearest landmark lies between the two thresholds, or it lost that landmark to a
    /// closer observation of the same scan. Ignored.
    pub ambiguous: u64,
    /// Sum of the rejections below.
    pub rejected: u64,
    /// Range or bearing NaN/infinite, or range <= [`MIN_OBSERVATION_RANGE_M`].
    pub rejected_invalid: u64,
    /// With identity, beyond [`EkfParams::outlier_chi2`].
    pub rejected_outlier: u64,
    /// A second observation of one landmark in one scan (the closer one is kept).
    pub rejected_duplicate: u64,
    /// Would start a landmark beyond [`EkfParams::max_landmarks`].
    pub rejected_cap: u64,
    /// Beyond [`EkfParams::max_observations_per_scan`] in one call.
    pub rejected_overflow: u64,
    /// Its landmark lies at the vehicle centre, or S was singular.
    pub rejected_degenerate: u64,
    /// In [`EkfParams::localize`] mode: would have started a landmark (no landmark of the
    /// map has its identity, or, without identity, it is far from every one).
    pub rejected_unmapped: u64,
    /// Tentative landmarks that reached [`EkfParams::confirm_sightings`].
    pub confirmed: u64,
    /// Tentative landmarks removed after [`EkfParams::tentative_timeout_s`] unseen.
    pub pruned: u64,
}

impl ObservationCounts {
    fn add(&mut self, o: &ObservationCounts) {
        self.received += o.received;
        self.associated += o.associated;
        self.new_landmarks += o.new_landmarks;
        self.ambiguous += o.ambiguous;
        self.rejected += o.rejected;
        self.rejected_invalid += o.rejected_invalid;
        self.rejected_outlier += o.rejected_outlier;
        self.rejected_duplicate += o.rejected_duplicate;
        self.rejected_cap += o.rejected_cap;
        self.rejected_overflow += o.rejected_overflow;
        self.rejected_degenerate += o.rejected_degenerate;
        self.rejected_unmapped += o.rejected_unmapped;
        self.confirmed += o.confirmed;
        self.pruned += o.pruned;
    }

    fn reject(&mut self, reason: Reject) {
        self.rejected += 1;
        match reason {
            Reject::Invalid => self.rejected_invalid += 1,
            Reject::Outlier => self.rejected_outlier += 1,
            Reject::Duplicate => self.rejected_duplicate += 1,
            Reject::Cap => self.rejected_cap += 1,
            Reject::Overflow => self.rejected_overflow += 1,
            Reject::Degenerate => self.rejected_degenerate += 1,
            Reject::Unmapped => self.rejected_unmapped += 1,
        }
    }
}

/// Cumulative counters of a filter since [`Ekf::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Counters {
    /// Successful [`Ekf::predict`] calls.
    pub predictions: u64,
    /// Successful [`Ekf::update`] calls.
    pub updates: u64,
    /// What became of the observations.
    #[serde(flatten)]
    pub observations: ObservationCounts,
    /// Absolute poses fused.
    pub pose_fusions: u64,
    /// Absolute poses rejected by [`EkfParams::pose_gate_chi2`].
    pub pose_rejected: u64,
    /// [`Ekf::reset`] and [`Ekf::reset_with`] calls.
    pub resets: u64,
    /// [`Ekf::restore`] calls that succeeded.
    pub restores: u64,
}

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
struct LandmarkInfo {
    id: u32,
    tag: Option<u32>,
    sightings: u32,
    confirmed: bool,
    last_seen: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Reject {
    Invalid,
    Outlier,
    Duplicate,
    Cap,
    Overflow,
    Degenerate,
    Unmapped,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Decision {
    Unassigned,
    Assign(usize),
    New,
    Ambiguous,
    Rejected(Reject),
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    z: Vector2<f64>,
    tag: Option<u32>,
    decision: Decision,
    /// Squared Mahalanobis distance to the assigned landmark (tagged) or to the nearest one.
    d2: f64,
}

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

/// Why [`Ekf::set_map`] refused a map (the filter is unchanged).
#[derive(Debug, Clone, PartialEq)]
pub enum SetMapError {
    /// More landmarks than the filter's cap.
    TooManyLandmarks {
        /// Landmarks in the map.
        got: usize,
        /// The cap.
        cap: usize,
    },
    /// A landmark is not usable.
    Landmark {
        /// Its index in the map, 0-based.
        index: usize,
        /// What is wrong.
        kind: MapErrorKind,
    },
}

impl fmt::Display for SetMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetMapError::TooManyLandmarks { got, cap } => write!(
                f,
                "map of {got} landmarks, more than the cap of {cap} (estimator.max_landmarks)"
            ),
            SetMapError::Landmark { index, kind } => {
                write!(f, "map landmark {}: {kind}", index + 1)
            }
        }
    }
}

impl std::error::Error for SetMapError {}

/// The EKF-SLAM filter. See the [module documentation](self) for storage and costs.
#[derive(Clone)]
pub struct Ekf {
    params: EkfParams,
    drive: DiffDrive,
    r: Matrix2<f64>,
    cap: usize,
    x: DVector<f64>,
    p: DMatrix<f64>,
    landmarks: Vec<LandmarkInfo>,
    next_id: u32,
    last_t: Option<f64>,
    last_association_t: Option<f64>,
    divergence: Option<DivergenceReason>,
    /// False once a Joseph update wrote a non-finite entry (checked by `check_blocks`).
    p_finite: bool,
    counters: Counters,
    /// Sum of the normalised innovations squared of the last update's associated and
    /// ambiguous observations.
    last_nis_sum: f64,
    // Workspaces, sized in `new` for the cap.
    scan: Vec<Pending>,
    pairs: Vec<(f64, u16, u16)>,
    slot_taken: Vec<bool>,
    pht: Vec<[f64; 3]>,
    gain: Vec<[f64; 3]>,
    gain_l: Vec<[f64; 3]>,
    /// K, P H^T and G by component (structure of arrays) for the Joseph kernel: 9 x dim.
    soa: Vec<f64>,
    /// The map every start and reset begins from ([`Ekf::set_map`]); empty: none.
    prior_map: Vec<MapLandmark>,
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

    /// Sets the map that this start and every later [`Ekf::reset`] / [`Ekf::reset_with`]
    /// begin from, and puts it into the state now in place of the current landmarks (the
    /// pose and its covariance are kept; the landmarks' cross-covariances with the pose and
    /// with each other are zero: the map is independent of where the vehicle is now). Each
    /// landmark is confirmed, with the map's covariance; its tag is its identity. In SLAM
    /// mode the filter goes on mapping from it; with [`EkfParams::localize`] it localises on
    /// it. Allocates (a copy of the map): for a start, not for the control loop. Refuses
    /// (and changes nothing) more landmarks than the cap, a landmark that is not finite or
    /// whose covariance is not one, and a tag given twice; an empty map clears it.
    pub fn set_map(&mut self, map: &[MapLandmark]) -> Result<(), SetMapError> {
        if map.len() > self.cap {
            return Err(SetMapError::TooManyLandmarks {
                got: map.len(),
                cap: self.cap,
            });
        }
        for (index, l) in map.iter().enumerate() {
            l.check()
                .map_err(|kind| SetMapError::Landmark { index, kind })?;
            if let Some(t) = l.tag
                && map[..index].iter().any(|o| o.tag == Some(t))
            {
                return Err(SetMapError::Landmark {
                    index,
                    kind: MapErrorKind::DuplicateTag { tag: t },
                });
            }
        }
        self.prior_map.clear();
        self.prior_map.extend_from_slice(map);
        self.seed_map();
        Ok(())
    }

    /// The map set by [`Ekf::set_map`].
    pub fn prior_map(&self) -> &[MapLandmark] {
        &self.prior_map
    }

    /// Replaces the landmarks by the prior map (no allocation: the storage is the cap's).
    fn seed_map(&mut self) {
        let old_n = self.n();
        self.landmarks.clear();
        let new_n = 3 + 2 * self.prior_map.len();
        let n = old_n.max(new_n);
        // Landmark rows and columns to zero (the pose block is kept).
        for c in 3..n {
            for r in 0..n {
                self.p[(r, c)] = 0.0;
                self.p[(c, r)] = 0.0;
            }
        }
        for k in 0..self.prior_map.len() {
            let l = self.prior_map[k];
            let li = 3 + 2 * k;
            self.x[li] = l.x;
            self.x[li + 1] = l.y;
            let [a, b, d] = l.covariance;
            self.p[(li, li)] = a;
            self.p[(li, li + 1)] = b;
            self.p[(li + 1, li)] = b;
            self.p[(li + 1, li + 1)] = d;
            self.landmarks.push(LandmarkInfo {
                id: self.next_id,
                tag: l.tag,
                sightings: 0,
                confirmed: true,
                last_seen: self.last_t.unwrap_or(0.0),
            });
            self.next_id = self.next_id.wrapping_add(1);
        }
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

    fn landmark_pos(&self, slot: usize) -> Vector2<f64> {
        let li = 3 + 2 * slot;
        Vector2::new(self.x[li], self.x[li + 1])
    }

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

    fn prune_stale(&mut self, t: f64) -> usize {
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
            + self.r;
        let v = Vector2::new(z.x - zhat.x, wrap_angle(z.y - zhat.y));
        Some((v, s))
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

    fn associate(&mut self) {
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
        let mut s = self.r;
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
        let mut s = hx * pht + hy * pll * hy.transpose() + self.r;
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

    /// Augmentation with a landmark seen at `z` (eqs. (29)-(34)): y = y(x_v, z) (eq. (30));
    /// its cross-covariance Y_x P_x(x~y_n) (eqs. (31)-(32)) and its block
    /// Y_x P_xx Y_x^T + Y_z R Y_z^T (eqs. (31), (33), (34)). O(n), within the preallocated P.
    fn augment(&mut self, t: f64, z: Vector2<f64>, tag: Option<u32>) {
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
        let mut block = yx * prr * yx.transpose() + yz * self.r * yz.transpose();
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

    /// O(n) health check of P and x: finite, variances >= 0, the robot block and every
    /// landmark block positive semi-definite (Cholesky of the block + eps I, eps = 1e-12
    /// max(1, max variance): P0 = 0 is allowed).
    fn check_blocks(&self, operation: Operation) -> Result<(), DivergenceReason> {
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

/// v^T S^-1 v for a symmetric positive-definite 2x2 S; `None` otherwise.
enum MatrixFault {
    NonFinite(usize),
    Covariance(CovarianceError),
}

/// `m` (n x n, row-major) is finite, exactly symmetric and positive semi-definite (Cholesky
/// of m + eps I, eps = 1e-12 max(1, max diag), as [`Ekf::check_covariance`]).
fn check_matrix(m: &[f64], n: usize) -> Result<(), MatrixFault> {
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

fn mahalanobis2(v: Vector2<f64>, s: Matrix2<f64>) -> Option<f64> {
    let inv = spd_inverse2(s)?;
    let d2 = v.dot(&(inv * v));
    d2.is_finite().then_some(d2)
}

/// Inverse of a symmetric positive-definite 2x2 matrix; `None` if it is not one.
fn spd_inverse2(s: Matrix2<f64>) -> Option<Matrix2<f64>> {
    let (a, b, d) = (s[(0, 0)], 0.5 * (s[(0, 1)] + s[(1, 0)]), s[(1, 1)]);
    let det = a * d - b * b;
    if !(a > 0.0 && det > 0.0 && det.is_finite()) {
        return None;
    }
    let inv = Matrix2::new(d / det, -b / det, -b / det, a / det);
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// The Joseph-form covariance update (I - K H) P (I - K H)^T + K R K^T, expanded as
/// P - K B - B^T K^T + K S K^T with B = H P = (P H^T)^T and S = H P H^T + R, which is the
/// same matrix for any gain K (not only the optimal one, so it keeps the Joseph form's
/// first-order insensitivity to gain round-off) and costs O(n^2 D) instead of O(n^3).
/// `gain` = K, `pht` = P H^T, `gain_l` = G = K L with S = L L^T (so K S K^T = G G^T), rows,
/// first `D` components used. Entry (i, j) is P_ij - (K_i.B_j + K_j.B_i) + G_i.G_j: every
/// term is exactly symmetric in floating point (a sum of two numbers commutes, a dot product
/// of the same pairs is the same), so P stays exactly symmetric while whole columns are
/// written contiguously. Returns false, and changes nothing, if an input is not finite; with
/// finite inputs and a finite P the result can only overflow where the diagonal does
/// (|P_ij| <= sqrt(P_ii P_jj) for a positive semi-definite P), which `check_blocks` catches.
fn joseph_update<const D: usize>(
    p: &mut DMatrix<f64>,
    n: usize,
    gain: &[[f64; 3]],
    pht: &[[f64; 3]],
    gain_l: &[[f64; 3]],
    soa: &mut [f64],
) -> bool {
    let (gain, pht, gain_l) = (&gain[..n], &pht[..n], &gain_l[..n]);
    let inputs_finite = [gain, pht, gain_l]
        .iter()
        .all(|rows| rows.iter().all(|r| r[..D].iter().all(|v| v.is_finite())));
    if !inputs_finite {
        return false;
    }
    // Components into contiguous arrays: [k_0.., k_1.., k_2.., b_0.., ..., g_2..].
    let dim = soa.len() / 9;
    for (c, rows) in [gain, pht, gain_l].into_iter().enumerate() {
        for d in 0..D {
            let dst = &mut soa[(3 * c + d) * dim..(3 * c + d) * dim + n];
            for (x, r) in dst.iter_mut().zip(rows) {
                *x = r[d];
            }
        }
    }
    let part = |c: usize, d: usize| &soa[(3 * c + d) * dim..(3 * c + d) * dim + n];
    let k: [&[f64]; 3] = [part(0, 0), part(0, 1), part(0, 2)];
    let b: [&[f64]; 3] = [part(1, 0), part(1, 1), part(1, 2)];
    let g: [&[f64]; 3] = [part(2, 0), part(2, 1), part(2, 2)];
    let stride = p.nrows();
    let data = p.as_mut_slice();
    for j in 0..n {
        let (mut kj, mut bj, mut gj) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for d in 0..D {
            kj[d] = k[d][j];
            bj[d] = b[d][j];
            gj[d] = g[d][j];
        }
        let column = &mut data[j * stride..j * stride + n];
        // (u, w, q) for (i, j) are (w, u, q) for (j, i): P stays exactly symmetric.
        if D == 2 {
            let rows = column
                .iter_mut()
                .zip(k[0].iter().zip(k[1]))
                .zip(b[0].iter().zip(b[1]))
                .zip(g[0].iter().zip(g[1]));
            for (((pij, (k0, k1)), (b0, b1)), (g0, g1)) in rows {
                let u = k0 * bj[0] + k1 * bj[1];
                let w = kj[0] * b0 + kj[1] * b1;
                let q = g0 * gj[0] + g1 * gj[1];
                *pij = *pij - (u + w) + q;
            }
        } else {
            for (i, pij) in column.iter_mut().enumerate() {
                let (mut u, mut w, mut q) = (0.0, 0.0, 0.0);
                for d in 0..D {
                    u += k[d][i] * bj[d];
                    w += kj[d] * b[d][i];
                    q += g[d][i] * gj[d];
                }
                *pij = *pij - (u + w) + q;
            }
        }
    }
    true
}

#[cfg(test)]
mod test {
    use super::*;

    fn obs(range: f64, bearing: f64, id: u32) -> Observation {
        Observation {
            range,
            bearing,
            id: Some(id),
        }
    }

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

    fn map() -> Vec<MapLandmark> {
        vec![
            MapLandmark {
                tag: Some(7),
                x: 3.0,
                y: 0.0,
                covariance: [1e-4, 0.0, 1e-4],
            },
            MapLandmark {
                tag: None,
                x: 0.0,
                y: 4.0,
                covariance: [1e-4, 2e-5, 2e-4],
            },
        ]
    }

    #[test]
    fn localising_keeps_the_map_fixed_and_the_state_small() {
        let params = EkfParams {
            localize: true,
            initial_pose_variance: [0.04, 0.04, 0.01],
            ..EkfParams::default()
        };
        // Start 0.1 m off in x: the vehicle is at the origin.
        let mut e = Ekf::new(
            params,
            Pose2 {
                x: 0.1,
                y: 0.0,
                theta: 0.0,
            },
        )
        .expect("valid");
        e.set_map(&map()).expect("a map");
        assert_eq!(e.landmark_count(), 2);
        let before: Vec<_> = e.landmarks().map(|l| (l.x, l.y, l.covariance)).collect();
        for k in 0..20 {
            let t = f64::from(k) * 0.1;
            e.predict(t, Wheels::default()).expect("predicts");
            let c = e
                .update(
                    t,
                    &[
                        obs(3.0, 0.0, 7),
                        Observation {
                            range: 4.0,
                            bearing: core::f64::consts::FRAC_PI_2,
                            id: None,
                        },
                        // Neither in the map: not added.
                        obs(2.0, 1.0, 99),
                        Observation {
                            range: 9.0,
                            bearing: -2.0,
                            id: None,
                        },
                    ],
                )
                .expect("updates");
            assert_eq!(
                (c.associated, c.rejected_unmapped, c.new_landmarks),
                (2, 2, 0)
            );
        }
        let after: Vec<_> = e.landmarks().map(|l| (l.x, l.y, l.covariance)).collect();
        assert_eq!(before, after, "the map does not move");
        assert_eq!(e.landmark_count(), 2);
        assert!(e.pose().x.abs() < 0.02, "{:?}", e.pose());
        // The pose is not correlated with the map.
        let p = e.covariance();
        for c in 3..e.n() {
            for r in 0..3 {
                assert_eq!((p[(r, c)], p[(c, r)]), (0.0, 0.0));
            }
        }
        e.check_covariance().expect("a covariance");
        // A reset starts from the map again.
        e.reset(Pose2::default()).expect("finite");
        assert_eq!(e.landmark_count(), 2);
        assert_eq!(e.landmarks().next().map(|l| l.tag), Some(Some(7)));
    }

    #[test]
    fn slam_goes_on_mapping_from_a_map() {
        let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
        e.set_map(&map()).expect("a map");
        e.predict(0.0, Wheels::default()).expect("predicts");
        let c = e
            .update(0.0, &[obs(3.0, 0.0, 7), obs(2.0, 1.0, 99)])
            .expect("updates");
        assert_eq!((c.associated, c.new_landmarks), (1, 1));
        assert_eq!(e.landmark_count(), 3);
        // The map's landmark is estimated: it is now correlated with the pose.
        e.predict(
            0.1,
            Wheels {
                right: 0.1,
                left: 0.1,
            },
        )
        .expect("predicts");
        e.update(0.1, &[obs(2.99, 0.0, 7)]).expect("updates");
        assert!(e.covariance()[(0, 3)] != 0.0);
        e.check_covariance().expect("a covariance");
    }

    #[test]
    fn a_bad_map_is_refused_and_changes_nothing() {
        let mut e = Ekf::new(
            EkfParams {
                max_landmarks: 1,
                ..EkfParams::default()
            },
            Pose2::default(),
        )
        .expect("valid");
        assert_eq!(
            e.set_map(&map()),
            Err(SetMapError::TooManyLandmarks { got: 2, cap: 1 })
        );
        let mut e = Ekf::new(EkfParams::default(), Pose2::default()).expect("valid");
        let mut bad = map();
        bad[1].tag = Some(7);
        let err = e.set_map(&bad).unwrap_err();
        assert_eq!(err.to_string(), "map landmark 2: tag 7 appears twice");
        bad[1].tag = None;
        bad[1].covariance = [1.0, 2.0, 1.0];
        assert!(
            e.set_map(&bad)
                .unwrap_err()
                .to_string()
                .contains("semi-definite")
        );
        bad[1].x = f64::NAN;
        assert!(e.set_map(&bad).is_err());
        assert_eq!(e.landmark_count(), 0);
        assert!(e.prior_map().is_empty());
    }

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
