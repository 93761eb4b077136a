//! The filter's parameters ([`EkfParams`]: Table 1's values and the workspace's
//! configuration), their checks, and the error of [`Ekf::new`] ([`EkfNewError`]).

use core::fmt;

use agv_model::DiffDrive;
use serde::{Deserialize, Serialize};

#[cfg(doc)]
use super::{Ekf, EkfStatus, ObservationCounts};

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
    /// Range-proportional part of the range noise: the range variance of R is
    /// `sigma_rho_rho + (range_sigma_per_m * rho)^2`, rho the range of the landmark predicted
    /// from the state (the measured range when a landmark is added); 0: R is constant (the
    /// paper's eq. (25)). For a sensor whose range error grows with the range (a camera
    /// measuring the apparent size of a target: MRCLAM's std is 0.05 m at 1.5 m, 0.15 m at
    /// 5 m). Dimensionless (m of std per m of range).
    pub range_sigma_per_m: f64,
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
            "range_sigma_per_m",
            self.range_sigma_per_m,
            self.range_sigma_per_m >= 0.0,
            NONNEG,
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

impl Default for EkfParams {
    /// The configuration's defaults ([`crate::params_from_config`] of
    /// `agv_config::Config::default()`): Table 1 of the paper lives in the configuration
    /// crate only.
    fn default() -> Self {
        crate::params_from_config(&agv_config::Config::default())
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
