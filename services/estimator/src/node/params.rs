//! The node's settings ([`NodeParams`], from the vehicle configuration) and the odometry
//! deadline they derive ([`MISSED_PERIODS`]).

use agv_config::Config;
use agv_model::Pose2;
use nalgebra::Matrix3;

use crate::integrity::IntegrityParams;
use crate::{EkfParams, SpikeParams, params_from_config, spike_params_from_config};

#[cfg(doc)]
use crate::WheelIncrements;

/// The odometry deadline in control periods (`control.period_s`).
pub const MISSED_PERIODS: f64 = 5.0;

/// The node's settings (from the vehicle configuration: [`NodeParams::from_config`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeParams {
    /// The filter's parameters ([`params_from_config`]).
    pub ekf: EkfParams,
    /// The spike extraction's parameters ([`spike_params_from_config`]).
    pub spike: SpikeParams,
    /// The start pose (`[start]`).
    pub start: Pose2,
    /// `vehicle.max_wheel_speed_rad_s`: the bound of [`WheelIncrements`]' jump check.
    pub max_wheel_speed_rad_s: f64,
    /// No odometry for this long is a missed deadline, s ([`MISSED_PERIODS`] x
    /// `control.period_s`).
    pub odometry_deadline_s: f64,
    /// `estimator.fuse_nav200`: NavPose fixes are fused (and the process subscribes to them).
    pub fuse_nav200: bool,
    /// `estimator.nav200_sigma_xy_m`: standard deviation of a fix's x and y, m.
    pub nav200_sigma_xy_m: f64,
    /// `estimator.nav200_sigma_theta_rad`: standard deviation of a fix's heading, rad.
    pub nav200_sigma_theta_rad: f64,
    /// `control.period_s`: can-driver's odometry period, s.
    pub control_period_s: f64,
    /// `estimator.checkpoint_period_s`.
    pub checkpoint_period_s: f64,
    /// `estimator.checkpoint_max_age_s`.
    pub checkpoint_max_age_s: f64,
    /// `estimator.initialise_from_nav200`: without a usable checkpoint, start at the first
    /// valid NAV200 fix (the process subscribes to NavPose for it).
    pub initialise_from_nav200: bool,
    /// The integrity thresholds.
    pub integrity: IntegrityParams,
}

impl NodeParams {
    /// The node's settings from the vehicle configuration (`[vehicle]`, `[control]`,
    /// `[estimator]`, `[start]`).
    pub fn from_config(c: &Config) -> Self {
        Self {
            ekf: params_from_config(c),
            spike: spike_params_from_config(c),
            start: Pose2 {
                x: c.start.x,
                y: c.start.y,
                theta: c.start.theta,
            },
            max_wheel_speed_rad_s: c.vehicle.max_wheel_speed_rad_s,
            odometry_deadline_s: MISSED_PERIODS * c.control.period_s,
            fuse_nav200: c.estimator.fuse_nav200,
            nav200_sigma_xy_m: c.estimator.nav200_sigma_xy_m,
            nav200_sigma_theta_rad: c.estimator.nav200_sigma_theta_rad,
            control_period_s: c.control.period_s,
            checkpoint_period_s: c.estimator.checkpoint_period_s,
            checkpoint_max_age_s: c.estimator.checkpoint_max_age_s,
            initialise_from_nav200: c.estimator.initialise_from_nav200,
            integrity: IntegrityParams::from_config(c),
        }
    }

    /// The process reads NavPose (to fuse fixes, or to start from one).
    pub fn reads_nav200(&self) -> bool {
        self.fuse_nav200 || self.initialise_from_nav200
    }

    /// The vehicle's top speed and turn rate at `max_wheel_speed_rad_s`, m/s and rad/s.
    pub fn top_speed(&self) -> (f64, f64) {
        let w = self.max_wheel_speed_rad_s.abs();
        let v = self.ekf.wheel_radius * w;
        (v, v / self.ekf.half_track)
    }

    /// The measurement covariance of a NAV200 fix: diag(sigma_xy^2, sigma_xy^2,
    /// sigma_theta^2).
    pub fn nav200_covariance(&self) -> Matrix3<f64> {
        let vxy = self.nav200_sigma_xy_m * self.nav200_sigma_xy_m;
        let vth = self.nav200_sigma_theta_rad * self.nav200_sigma_theta_rad;
        Matrix3::from_diagonal(&nalgebra::Vector3::new(vxy, vxy, vth))
    }
}
