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
//! - [`map`](mod@map): the landmark map file (versioned text; also MRCLAM's
//!   `Landmark_Groundtruth.dat` layout), saved on a clean stop, loaded for localisation
//!   ([`EkfParams::localize`], [`Ekf::set_map`]) or to map on from.
//! - [`mrclam`]: converter from the UTIAS MRCLAM dataset to that log format.
//! - [`node`]: the `estimator` process's policy, [`Node`] (odometry to a pose per sample,
//!   the laser update and its map, NAV200 fusion, the missed odometry deadline, the start
//!   from a checkpoint, a NAV200 fix or a given pose), driven by time and inputs;
//!   [`startup`] reads its checkpoint and map file and starts it, [`mod@process`] is the
//!   loop around it (ports, WaitSet dispatch, checkpoint writer); `src/main.rs` calls both.
//! - [`checkpoint`]: the checkpoint's byte format (the filter's whole state, the wheel
//!   positions it was integrated up to, who wrote it) and its atomic file write.
//! - [`integrity`]: the estimator's judgement of its own estimate (Tracking, Degraded,
//!   Lost, with the reason).
//! - For the node: [`params_from_config`] and
//!   [`spike_params_from_config`] (the vehicle configuration to the filter's and the
//!   extraction's parameters) and [`WheelIncrements`] (encoder positions of consecutive
//!   `WheelOdometry` samples to the wheel increments of [`Ekf::predict`], with faulted wheels
//!   and implausible jumps kept out of the filter).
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
//!   An option the paper does not have, off by default: a range variance growing with the
//!   range ([`EkfParams::range_sigma_per_m`]), for sensors such as a camera.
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
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod checkpoint;
pub mod ekf;
pub mod equations;
pub mod integrity;
pub mod map;
pub mod map_saver;
pub mod mrclam;
pub mod node;
pub mod process;
pub mod replay;
pub mod spike;
pub mod startup;
pub mod writer;

pub use ekf::{
    Counters, CovarianceError, DivergenceReason, Ekf, EkfNewError, EkfParams, EkfSnapshot,
    EkfStatus, FuseError, LandmarkRecord, LandmarkView, Observation, ObservationCounts, Operation,
    PredictError, PruneError, RestoreError, SetMapError, UpdateError,
};
pub use integrity::{Integrity, IntegrityParams, Verdict};
pub use map::{MapError, MapLandmark, parse_map, write_map};
pub use map_saver::{MapSaveAnswer, MapSaver};
pub use node::{
    Event, Found, LoopCounters, MISSED_PERIODS, MapUpdate, NavOutcome, Node, NodeParams, NodeStats,
    PoseOutcome, PoseSource, Refusal, ResumeRefusal, Start,
};
pub use replay::{ReplayError, ReplayParams, ReplaySummary, replay};
pub use spike::{SpikeError, SpikeParams, SpikeReport, extract_spikes};
pub use writer::CheckpointWriter;

use agv_model::Wheels;

/// The filter's parameters from the vehicle configuration: r and b from `[vehicle]`, R, Q,
/// the association gates and the landmark management from `[estimator]`, absolute pose
/// fusion from `estimator.fuse_nav200`, localisation on a fixed map
/// ([`EkfParams::localize`]) from `estimator.mode`. What the configuration does not hold is
/// set here: [`EkfParams::max_observations_per_scan`] 64, no [`EkfParams::outlier_chi2`] nor
/// [`EkfParams::pose_gate_chi2`], [`EkfParams::dead_reckoning_after_s`] 1 s and
/// [`EkfParams::initial_pose_variance`] 0 (Table 1's P0 = 0). With the configuration's
/// defaults this is `EkfParams::default()`.
pub fn params_from_config(c: &agv_config::Config) -> EkfParams {
    let e = &c.estimator;
    EkfParams {
        wheel_radius: c.vehicle.wheel_radius_m,
        half_track: c.vehicle.half_track_m,
        kr: e.kr,
        kl: e.kl,
        velocity_noise_m2_s: e.velocity_noise_m2_s,
        yaw_rate_noise_rad2_s: e.yaw_rate_noise_rad2_s,
        sigma_rho_rho: e.sigma_rho_rho,
        range_sigma_per_m: e.range_sigma_per_m,
        sigma_alpha_alpha: e.sigma_alpha_alpha,
        gate_chi2: e.gate_chi2,
        new_landmark_chi2: e.new_landmark_chi2,
        confirm_sightings: e.confirm_sightings,
        confirm_identified_at_once: e.confirm_identified_at_once,
        tentative_timeout_s: e.tentative_timeout_s,
        max_landmarks: e.max_landmarks as usize,
        fuse_absolute_pose: e.fuse_nav200,
        localize: e.mode == agv_config::EstimatorMode::Localize,
        outlier_chi2: None,
        max_observations_per_scan: 64,
        initial_pose_variance: [0.0; 3],
        pose_gate_chi2: None,
        dead_reckoning_after_s: 1.0,
    }
}

/// The spike extraction's parameters from the vehicle configuration: the jump threshold
/// (`estimator.spike_threshold_m`), the range limit (`estimator.max_landmark_range_m`) and
/// the scanner offset D (`vehicle.laser_offset_m`); the object size limits keep the
/// [`SpikeParams`] defaults.
pub fn spike_params_from_config(c: &agv_config::Config) -> SpikeParams {
    SpikeParams {
        jump_threshold_m: c.estimator.spike_threshold_m,
        max_range_m: c.estimator.max_landmark_range_m,
        sensor_offset_m: c.vehicle.laser_offset_m,
        pole_radius_m: c.estimator.pole_radius_m,
        ..SpikeParams::default()
    }
}

/// A wheel may turn this many times faster than its speed limit before an increment is a
/// jump (encoder glitch, counter reset of a rebooted drive) rather than motion.
pub const JUMP_SPEED_FACTOR: f64 = 2.0;
/// Allowance added to the jump bound, rad (quantisation, a stamp a little off).
pub const JUMP_MARGIN_RAD: f64 = 0.05;
/// Longest run of samples with a faulted wheel whose motion is caught up afterwards; after
/// a longer fault the positions start afresh (the drives were stopped by can-driver).
pub const MAX_DEFERRED_SAMPLES: u32 = 10;

/// What [`WheelIncrements::step`] made of one odometry sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelIncrement {
    /// Wheel angle increments to predict with, rad (zero unless `integrated`).
    pub dphi: Wheels,
    /// Time the increments cover, s (since the last integrated sample; 0 unless
    /// `integrated`).
    pub dt_s: f64,
    /// The increments are motion to integrate; false for the first sample, a sample with a
    /// faulted wheel, and a jump.
    pub integrated: bool,
    /// This sample set the reference positions (the first, or after a jump or a long fault).
    pub rebaselined: bool,
}

/// Counters of [`WheelIncrements`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WheelCounters {
    /// Samples seen.
    pub samples: u64,
    /// Samples whose increments were integrated.
    pub integrated: u64,
    /// Samples in which a wheel was flagged faulty (or its position not finite), per wheel
    /// (right, left): their motion was deferred, not integrated.
    pub faulted: [u64; 2],
    /// Increments refused as jumps, per wheel (right, left).
    pub jumps: [u64; 2],
    /// Times the reference positions were set afresh (the first sample included).
    pub rebaselines: u64,
}

/// Wheel angle increments from the absolute wheel positions of consecutive `WheelOdometry`
/// samples.
///
/// The increment of a wheel is its position minus its position at the last *integrated*
/// sample. The first sample only sets those reference positions. A sample in which either
/// wheel is flagged faulty (drive fault, heartbeat lost, TPDO missed) or not finite is not
/// integrated: its motion is *deferred*, and the next sample with both wheels healthy
/// integrates everything since the last integrated sample in one step (a missed TPDO loses
/// no motion, and the two wheels never get out of step, which a zero increment for one wheel
/// would turn into a phantom rotation). After more than [`MAX_DEFERRED_SAMPLES`] faulted
/// samples, or when an increment is larger than the wheel could turn in the time it covers
/// (`JUMP_SPEED_FACTOR` x the speed limit x dt + [`JUMP_MARGIN_RAD`]: an encoder glitch, the
/// counter of a rebooted drive), nothing is integrated and the positions start afresh. Every
/// such case is counted ([`WheelCounters`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelIncrements {
    max_wheel_speed_rad_s: f64,
    /// Positions (right, left) and time of the last integrated sample.
    base: Option<([f64; 2], f64)>,
    deferred: u32,
    counters: WheelCounters,
}

impl WheelIncrements {
    /// Tracks the wheels of a vehicle whose wheels turn at most `max_wheel_speed_rad_s`.
    pub fn new(max_wheel_speed_rad_s: f64) -> Self {
        Self {
            max_wheel_speed_rad_s: max_wheel_speed_rad_s.abs(),
            base: None,
            deferred: 0,
            counters: WheelCounters::default(),
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> &WheelCounters {
        &self.counters
    }

    /// The reference: positions (right, left) and time of the last integrated sample (or
    /// of the one that set the reference), `None` before the first.
    pub fn base(&self) -> Option<([f64; 2], f64)> {
        self.base
    }

    /// Takes `position_rad` at `t_s` as the reference (a restart continuing from a
    /// checkpoint's wheel positions: the next sample integrates everything since).
    pub fn resume(&mut self, position_rad: [f64; 2], t_s: f64) {
        self.base = Some((position_rad, t_s));
        self.deferred = 0;
    }

    /// One sample: wheel positions (right, left) in rad, their fault flags, and the sample's
    /// time in s.
    pub fn step(&mut self, position_rad: [f64; 2], fault: [bool; 2], t_s: f64) -> WheelIncrement {
        self.counters.samples += 1;
        let mut healthy = true;
        for i in 0..2 {
            if fault[i] || !position_rad[i].is_finite() {
                self.counters.faulted[i] += 1;
                healthy = false;
            }
        }
        if !healthy {
            self.deferred = self.deferred.saturating_add(1);
            if self.deferred > MAX_DEFERRED_SAMPLES {
                self.base = None;
            }
            return WheelIncrement::default();
        }
        self.deferred = 0;
        let rebaseline = |me: &mut Self| {
            me.base = Some((position_rad, t_s));
            me.counters.rebaselines += 1;
            WheelIncrement {
                rebaselined: true,
                ..WheelIncrement::default()
            }
        };
        let Some((base, base_t)) = self.base else {
            return rebaseline(self);
        };
        let dt = t_s - base_t;
        let dt_bound = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        let bound = JUMP_SPEED_FACTOR * self.max_wheel_speed_rad_s * dt_bound + JUMP_MARGIN_RAD;
        let d = [position_rad[0] - base[0], position_rad[1] - base[1]];
        let mut jump = false;
        for (i, di) in d.iter().enumerate() {
            if di.is_nan() || di.abs() > bound {
                self.counters.jumps[i] += 1;
                jump = true;
            }
        }
        if jump {
            return rebaseline(self);
        }
        self.base = Some((position_rad, t_s));
        self.counters.integrated += 1;
        WheelIncrement {
            dphi: Wheels {
                right: d[0],
                left: d[1],
            },
            dt_s: dt_bound,
            integrated: true,
            rebaselined: false,
        }
    }
}

#[cfg(test)]
mod adapter_test {
    use super::*;

    #[test]
    fn the_default_filter_is_table_1_through_the_configuration() {
        let p = EkfParams::default();
        assert_eq!((p.wheel_radius, p.half_track), (0.09, 0.3));
        assert_eq!((p.sigma_rho_rho, p.sigma_alpha_alpha), (0.002, 0.001));
        assert_eq!(p.initial_pose_variance, [0.0; 3]);
        assert_eq!(p.validate(), Ok(()));
        let mut c = agv_config::Config::default();
        c.vehicle.wheel_radius_m = 0.1;
        assert_eq!(params_from_config(&c).wheel_radius, 0.1);
    }

    #[test]
    fn configuration_reaches_the_parameters() {
        let mut c = agv_config::Config::default();
        c.vehicle.wheel_radius_m = 0.1;
        c.vehicle.laser_offset_m = 0.4;
        c.estimator.kr = 0.001;
        c.estimator.max_landmarks = 50;
        c.estimator.spike_threshold_m = 0.3;
        c.estimator.fuse_nav200 = true;
        let p = params_from_config(&c);
        assert_eq!((p.wheel_radius, p.half_track, p.kr), (0.1, 0.3, 0.001));
        assert_eq!(p.max_landmarks, 50);
        assert!(p.fuse_absolute_pose);
        assert_eq!(p.validate(), Ok(()));
        let s = spike_params_from_config(&c);
        assert_eq!(
            (s.jump_threshold_m, s.sensor_offset_m, s.max_range_m),
            (0.3, 0.4, 10.0)
        );
        assert_eq!(
            params_from_config(&agv_config::Config::default()).validate(),
            Ok(())
        );
    }

    #[test]
    fn increments_are_position_differences_after_the_first_sample() {
        let mut w = WheelIncrements::new(8.0);
        let first = w.step([10.0, -3.0], [false; 2], 0.0);
        assert!(!first.integrated && first.rebaselined);
        let s = w.step([10.05, -2.96], [false; 2], 0.01);
        assert!(s.integrated);
        assert!((s.dphi.right - 0.05).abs() < 1e-12 && (s.dphi.left - 0.04).abs() < 1e-12);
        assert!((s.dt_s - 0.01).abs() < 1e-12);
        assert_eq!(w.counters().integrated, 1);
    }

    #[test]
    fn a_faulted_wheel_defers_both_and_the_motion_is_caught_up() {
        let mut w = WheelIncrements::new(8.0);
        w.step([0.0, 0.0], [false; 2], 0.0);
        // The left TPDO is missed: its position is stale, the right one moved.
        let s = w.step([0.05, 0.0], [false, true], 0.01);
        assert!(!s.integrated && s.dphi == Wheels::default());
        // Back: both wheels' motion since t = 0 in one step.
        let s = w.step([0.1, 0.1], [false; 2], 0.02);
        assert!(s.integrated);
        assert!((s.dphi.right - 0.1).abs() < 1e-12 && (s.dphi.left - 0.1).abs() < 1e-12);
        assert!((s.dt_s - 0.02).abs() < 1e-12);
        assert_eq!(w.counters().faulted, [0, 1]);
    }

    #[test]
    fn a_long_fault_or_a_jump_starts_afresh() {
        let mut w = WheelIncrements::new(8.0);
        w.step([5.0, 5.0], [false; 2], 0.0);
        for k in 1..=MAX_DEFERRED_SAMPLES + 1 {
            w.step([5.0, f64::NAN], [false, true], f64::from(k) * 0.01);
        }
        // The rebooted drive counts from 0: not motion.
        let s = w.step([5.0, 0.0], [false; 2], 0.2);
        assert!(!s.integrated && s.rebaselined);
        assert_eq!(w.counters().jumps, [0, 0]);
        let s = w.step([5.01, 0.01], [false; 2], 0.21);
        assert!(s.integrated);
        // 3 rad in 10 ms is far beyond 8 rad/s: a jump, not integrated.
        let s = w.step([8.01, 0.02], [false; 2], 0.22);
        assert!(!s.integrated && s.rebaselined);
        assert_eq!(w.counters().jumps, [1, 0]);
        assert_eq!(w.counters().rebaselines, 3);
    }
}
