//! The estimator process's policy as a node driven by time and inputs: [`Node`] takes the
//! samples the process receives (with the monotonic time of their handling where a rule
//! needs it) and returns the samples to publish; the binary (`src/main.rs`) only wires the
//! bus, the WaitSet and the clock.
//!
//! - **WheelOdometry** ([`Node::on_odometry`], every SYNC): the wheel increments are the
//!   position differences from the previous sample ([`WheelIncrements`]: the first sample
//!   only sets the reference; a sample with a faulted wheel is not integrated, its motion is
//!   caught up when both wheels are healthy again, an implausible jump is refused; all
//!   counted), the filter predicts at the odometry's `origin_ns` (the SYNC time), and one
//!   [`PoseEstimate`] is returned per sample, carrying that `origin_ns`; v and omega are the
//!   integrated increment over the time it covers (0 when nothing was integrated).
//! - **Time base**: the filter's time is the odometry's `origin_ns` in seconds since the
//!   first odometry sample's (wrapping differences, so a clock near 2^64 ns is fine); the
//!   handling time never enters the filter.
//! - **LaserScan** ([`Node::on_scan`]): spike landmarks are extracted
//!   (`vehicle.laser_offset_m` is D, `estimator.spike_threshold_m`,
//!   `estimator.max_landmark_range_m`, `estimator.pole_radius_m`), associated and fused, and
//!   a [`LandmarkMap`] is to be published carrying the scan's `origin_ns`
//!   ([`Node::write_map`]): every landmark in the state, tentative ones included (their
//!   `sightings` are below `estimator.confirm_sightings`), with id, sightings, position and
//!   2x2 covariance. A scan whose geometry is unusable is counted and gives no map. The
//!   caller processes the queued odometry first, so that the filter is as recent as it can
//!   be (see "Timing").
//! - **NavPose** ([`Node::on_nav_pose`], only with `estimator.fuse_nav200`, otherwise
//!   [`NavOutcome::Disabled`]): a valid fix (valid = 1, quality <= 100) is fused as an
//!   absolute pose with the covariance diag(`estimator.nav200_sigma_xy_m`^2,
//!   `estimator.nav200_sigma_xy_m`^2, `estimator.nav200_sigma_theta_rad`^2).
//! - **Missed odometry deadline** ([`Node::on_missed_odometry`], when no odometry came for
//!   [`NodeParams::odometry_deadline_s`] = [`MISSED_PERIODS`] control periods): one
//!   [`Event::OdometryLate`] until odometry returns ([`Event::OdometryBack`] with the gap),
//!   and a PoseEstimate on every missed deadline so consumers see it: the held pose,
//!   v = omega = 0, `origin_ns` of the last odometry (its age shows how stale it is; the
//!   node's start before any odometry), status `Initialising` before the first odometry,
//!   `DeadReckoning` after (never `Tracking`: the pose is not being propagated), or
//!   `Diverged`.
//!
//! - **InitialPose** ([`Node::on_initial_pose`]): the filter starts again at the given pose
//!   with its covariance (all zero: `initial_pose_variance`) and an empty map (or the map
//!   of `estimator.map_file`, [`Node::set_map`]), in any mode;
//!   a non-finite pose or a covariance that is not one is refused.
//!
//! # Start and restart ([`Node::start`])
//! - **No checkpoint file** (a first start): the configured start pose (`[start]`), and
//!   the start line says so ([`Start::FirstStart`]).
//! - **A checkpoint** ([`crate::checkpoint`]) is taken back when it decodes (magic, version,
//!   length, CRC-32), is ours (same IPC domain, same boot, same wheel radius and half
//!   track), is at most `estimator.checkpoint_max_age_s` old and holds a usable filter state
//!   ([`crate::Ekf::restore`]'s checks). The node is then *resuming* until the first
//!   odometry sample with both wheels healthy: if can-driver's odometry is the one the
//!   checkpoint saw (its `seq` went on, by no more than the samples the time allows) and
//!   the wheels moved no more than they can ([`crate::WheelIncrements`]' jump bound over the
//!   gap), the motion since the checkpoint is integrated from the encoders in one step, its
//!   unknown path shape adding [`GAP_SHAPE_SIGMA`] x the distance to the position sigma;
//!   otherwise (can-driver restarted: positions re-baselined) the pose covariance is
//!   inflated by the distance and the turn the vehicle could have made in the gap at its
//!   top wheel speed, and when that distance exceeds `estimator.lost_position_sigma_m` the
//!   checkpoint is refused ([`Event::ResumeRefused`]). Re-association is the next scan's.
//! - **A checkpoint refused** (unreadable, corrupt, foreign, old, unusable: [`Refusal`],
//!   with what failed): never the configured pose. With
//!   `estimator.initialise_from_nav200` the first valid NAV200 fix is the start (its
//!   covariance the configured NAV200 noise); otherwise, and until then, every estimate is
//!   `Initialising` (reason `AwaitingPose`) until an [`agv_ipc_types::InitialPose`] comes.
//!   Scans and fixes are not used meanwhile (the filter has no pose to use them with); the
//!   wheels are followed, so the first sample after the pose integrates from it.
//! - **Checkpoints** are written by the process ([`Node::checkpoint`] gives the bytes) at
//!   most every `estimator.checkpoint_period_s` of filter time, only while the estimate is
//!   Tracking, DeadReckoning or Degraded (never Lost, Diverged or Initialising: the last
//!   good one stays).
//!
//! # Integrity
//! Every estimate carries the verdict of [`crate::integrity`] (status and reason): the
//! laser updates' innovations, association rate, landmarks per scan and skew over
//! `estimator.integrity_window_s`, the time since the last association and the pose
//! covariance. A change of verdict is an [`Event::StatusChanged`] (a worse one at once, a
//! better one after [`crate::integrity::RECOVERY_HOLD_S`]).
//!
//! # Timing of the laser update (an approximation, on purpose)
//!
//! The EKF cannot go back in time: it holds one pose, the one of the last prediction. A scan
//! is applied to that state, at the filter's current time (the last odometry's SYNC time),
//! not at the scan's own time. The scan's `origin_ns` is when its telegram was received,
//! after a sweep of up to one revolution (40 ms at 25 Hz); the odometry is drained before the
//! update, so the filter's time is within a control period of the reception and the
//! mismatch is roughly the sweep and transmission time, some tens of ms: at 0.3 m/s and
//! 0.3 rad/s about 1 cm and 0.01 rad, below the filter's R for landmarks a few metres away
//! but not zero. The skew between the scan's stamp and the filter's time is measured
//! ([`NodeStats::max_scan_skew_ms`], debug per scan). NavPose fixes are applied the same
//! way. A filter that retrodicts (a pose buffer, or the scan's beams de-skewed along the
//! motion) would remove this; it is not done here. This is why [`Node::on_scan`] and
//! [`Node::on_nav_pose`] take no time: nothing in them depends on when they are handled.
//!
//! A diverged filter ([`EkfStatus::Diverged`]) refuses every input: its status is published
//! (the controller stops on it) and reported once ([`Event::Diverged`]); the process must
//! be restarted.
//!
//! What is worth a log line is returned as an [`Event`] ([`Node::drain_events`], each kind
//! at most once per episode, so the queue never grows); per-sample detail is only logged at
//! debug level. No handler allocates: the observation buffer and the event queue are
//! reserved at construction, the filter is preallocated.

use agv_config::Config;
use agv_ipc_types::{
    InitialPose, LEFT, LandmarkMap, LaserScan, MAP_MAX_LANDMARKS, NavPose, PoseEstimate,
    PoseReason, PoseStatus, RIGHT, WheelOdometry,
};
use agv_model::{DiffDrive, Pose2, Twist};
use nalgebra::Matrix3;
use tracing::{debug, error, info, warn};

use crate::checkpoint::{self, Checkpoint, DecodeError, Identity, OdometryMark};
use crate::integrity::{Integrity, IntegrityParams, ScanRecord, Verdict, position_sigma};
use crate::{
    DivergenceReason, Ekf, EkfNewError, EkfParams, EkfSnapshot, EkfStatus, FuseError,
    JUMP_MARGIN_RAD, JUMP_SPEED_FACTOR, MapLandmark, Observation, PredictError, RestoreError,
    SetMapError, SpikeError, SpikeParams, UpdateError, WheelIncrements, extract_spikes,
    params_from_config, spike_params_from_config,
};

/// Standard deviation added to the position after a restart, per metre driven in the gap
/// (the wheels give the distance and the turn, not the path's shape: a gap integrated in
/// one step is exact for a constant curvature only).
pub const GAP_SHAPE_SIGMA: f64 = 0.1;
/// Faster than this the vehicle is driving (for `estimator.lost_after_s`), m/s.
pub const MOVING_SPEED_M_S: f64 = 0.01;
/// Or turning faster than this, rad/s.
pub const MOVING_RATE_RAD_S: f64 = 0.02;
/// After a restart, how many odometry samples with a faulted wheel are waited for before
/// the checkpoint is judged without the encoders.
pub const RESUME_WAIT_SAMPLES: u32 = 50;

/// The odometry deadline in control periods (`control.period_s`).
pub const MISSED_PERIODS: f64 = 5.0;

/// Capacity of the event queue. Every event kind is raised at most once between two drains
/// in normal operation (at most once per episode); beyond it events are counted in
/// [`NodeStats::events_dropped`], never allocated.
pub const EVENT_CAPACITY: usize = 16;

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

/// Something worth a log line, returned by [`Node::drain_events`]; [`Event::log`] writes it
/// at its level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The filter diverged (once): it refuses every input from now on.
    Diverged(Option<DivergenceReason>),
    /// The first missed odometry deadline of a gap.
    OdometryLate {
        /// The deadline, s.
        deadline_s: f64,
    },
    /// Odometry came back after a gap.
    OdometryBack {
        /// Time from the first missed deadline of the gap to this sample's handling, s.
        gap_s: f64,
    },
    /// The first odometry the filter refused to integrate (further ones are counted).
    PredictFailed(PredictError),
    /// The first scan whose geometry made extraction impossible (further ones are counted).
    ScanRefused(SpikeError),
    /// The first NAV200 fix refused for a reason other than the outlier gate (further ones
    /// are counted).
    NavNotFused(FuseError),
    /// The published verdict changed (to or from Degraded, Lost or Diverged).
    StatusChanged {
        /// The verdict before.
        from: Verdict,
        /// The verdict now.
        to: Verdict,
        /// The filter's time, s.
        t_s: f64,
        /// Position sigma, m.
        sigma_m: f64,
        /// Mean NIS over the window (NaN: no association in it).
        mean_nis: f64,
        /// Associated / (observations that did not start a landmark) over the window (NaN:
        /// none).
        association_rate: f64,
        /// Associations per scan over the window (NaN: no scan).
        landmarks_per_scan: f64,
    },
    /// The checkpoint was taken back at the first odometry after the start.
    Resumed {
        /// From the checkpoint's odometry to this sample, s.
        gap_s: f64,
        /// Distance the pose moved in the gap, m (from the encoders), or the distance the
        /// vehicle could have made (without them).
        moved_m: f64,
        /// The motion came from the encoders (can-driver's odometry went on).
        from_encoders: bool,
        /// Landmarks taken back.
        landmarks: usize,
        /// The pose now.
        pose: Pose2,
        /// Position sigma now, m.
        sigma_m: f64,
    },
    /// The checkpoint accepted at the start could not be used at the first odometry.
    ResumeRefused(ResumeRefusal),
    /// The filter starts at a pose given from outside or a NAV200 fix.
    Initialised {
        /// Where the pose came from.
        source: PoseSource,
        /// The pose.
        pose: Pose2,
        /// Its `pose_id` (0 for a NAV200 fix).
        pose_id: u32,
    },
    /// An InitialPose refused (the filter is unchanged).
    InitialPoseRefused(RestoreError),
    /// The first checkpoint that could not be written (further ones are counted).
    CheckpointNotWritten,
}

/// Where a start pose came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSource {
    /// An InitialPose sample.
    Given,
    /// A valid NAV200 fix (`estimator.initialise_from_nav200`).
    Nav200,
}

/// Why the checkpoint accepted at the start was not used at the first odometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ResumeRefusal {
    /// can-driver's odometry is not the checkpoint's (restarted: `seq` went back or jumped,
    /// or the wheels jumped), and in the gap the vehicle could have moved farther than
    /// `estimator.lost_position_sigma_m`.
    OdometryRestarted {
        /// The checkpoint's odometry `seq`.
        checkpoint_seq: u64,
        /// This sample's.
        seq: u64,
        /// The gap, s.
        gap_s: f64,
        /// How far the vehicle could have moved in it, m.
        worst_m: f64,
    },
    /// The filter refused the state.
    Unusable(RestoreError),
}

impl core::fmt::Display for ResumeRefusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ResumeRefusal::OdometryRestarted {
                checkpoint_seq,
                seq,
                gap_s,
                worst_m,
            } => write!(
                f,
                "the odometry is not the checkpoint's (seq {seq} now, {checkpoint_seq} in the checkpoint, {gap_s:.2} s apart: can-driver restarted, the wheel positions re-baselined), and in that time the vehicle could have moved {worst_m:.2} m"
            ),
            ResumeRefusal::Unusable(e) => write!(f, "the filter state is unusable: {e}"),
        }
    }
}

/// What the process found at the checkpoint's path, for [`Node::start`].
#[derive(Debug, Clone, Copy)]
pub enum Found<'a> {
    /// No file.
    Missing,
    /// A file that could not be read, with the error's text.
    Unreadable(&'a str),
    /// The file's bytes.
    Bytes(&'a [u8]),
}

/// Why a checkpoint was refused at the start.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// The file could not be read.
    Unreadable(String),
    /// The bytes are not a checkpoint.
    Corrupt(DecodeError),
    /// Written by another process set, boot or vehicle.
    Foreign {
        /// What differs: `IPC domain`, `boot`, `wheel radius`, `half track`.
        what: &'static str,
        /// The checkpoint's.
        theirs: String,
        /// Ours.
        ours: String,
    },
    /// Older than `estimator.checkpoint_max_age_s` (or written after now).
    Old {
        /// Its age, s (negative: written after now).
        age_s: f64,
        /// The limit, s.
        max_age_s: f64,
    },
    /// The filter refused the state.
    Unusable(RestoreError),
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Refusal::Unreadable(e) => write!(f, "cannot be read: {e}"),
            Refusal::Corrupt(e) => write!(f, "corrupt: {e}"),
            Refusal::Foreign { what, theirs, ours } => {
                write!(f, "foreign: {what} {theirs:?}, ours {ours:?}")
            }
            Refusal::Old { age_s, max_age_s } if *age_s < 0.0 => write!(
                f,
                "written {:.1} s in the future (clock or boot changed; limit {max_age_s} s)",
                -age_s
            ),
            Refusal::Old { age_s, max_age_s } => write!(
                f,
                "too old: {age_s:.1} s, more than estimator.checkpoint_max_age_s = {max_age_s} s"
            ),
            Refusal::Unusable(e) => write!(f, "unusable filter state: {e}"),
        }
    }
}

/// How [`Node::start`] started: for the start line ([`Start::log`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// No checkpoint at all: the configured start pose.
    FirstStart {
        /// The pose.
        pose: Pose2,
    },
    /// A checkpoint accepted; the motion since it comes with the first odometry.
    Resuming {
        /// Its age, s.
        age_s: f64,
        /// Its pose.
        pose: Pose2,
        /// Its landmarks.
        landmarks: usize,
    },
    /// A checkpoint refused: no pose until a NAV200 fix or an InitialPose.
    Refused {
        /// Why.
        refusal: Refusal,
        /// Waiting for a NAV200 fix too (`estimator.initialise_from_nav200`).
        nav200: bool,
    },
}

impl Start {
    /// Writes the start line (info, or warn for a refusal) naming the checkpoint's `path`.
    pub fn log(&self, path: &std::path::Path) {
        let path = path.display();
        match self {
            Start::FirstStart { pose } => info!(
                %path,
                x = pose.x,
                y = pose.y,
                theta = pose.theta,
                "first start (no checkpoint): at the configured start pose"
            ),
            Start::Resuming {
                age_s,
                pose,
                landmarks,
            } => info!(
                %path,
                age_s,
                x = pose.x,
                y = pose.y,
                theta = pose.theta,
                landmarks,
                "checkpoint taken back: resuming from it with the motion the encoders measured since"
            ),
            Start::Refused { refusal, nav200 } => warn!(
                %path,
                %refusal,
                "checkpoint refused: NOT starting at the configured pose; publishing Initialising until {}",
                if *nav200 {
                    "a valid NAV200 fix or an InitialPose"
                } else {
                    "an InitialPose is given"
                }
            ),
        }
    }
}

/// What [`Node::on_initial_pose`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseOutcome {
    /// The filter starts at it.
    Taken,
    /// Refused; the filter is unchanged.
    Refused(RestoreError),
}

impl Event {
    /// Writes the event to the log at its level (error, warn or info).
    pub fn log(&self) {
        match self {
            Event::Diverged(reason) => error!(
                ?reason,
                "EKF diverged: it refuses every input from now on (status Diverged); restart the estimator"
            ),
            Event::OdometryLate { deadline_s } => warn!(
                deadline_ms = deadline_s * 1e3,
                "no WheelOdometry within the deadline: the held pose is published at every missed deadline (Initialising before the first odometry, DeadReckoning after)"
            ),
            Event::OdometryBack { gap_s } => info!(gap_s, "WheelOdometry is back"),
            Event::PredictFailed(e) => {
                warn!(%e, "odometry not integrated (further ones are counted)")
            }
            Event::ScanRefused(e) => warn!(%e, "scan not used (further ones are counted)"),
            Event::NavNotFused(e) => {
                warn!(%e, "NAV200 pose not fused (further ones are counted)")
            }
            Event::StatusChanged {
                from,
                to,
                t_s,
                sigma_m,
                mean_nis,
                association_rate,
                landmarks_per_scan,
            } => {
                let (from_s, from_r, to_s, to_r) = (from.status, from.reason, to.status, to.reason);
                if to.severity() > from.severity() {
                    warn!(
                        from = ?from_s, from_reason = ?from_r, to = ?to_s, reason = ?to_r,
                        t_s, sigma_m, mean_nis, association_rate, landmarks_per_scan,
                        "pose status worse"
                    )
                } else {
                    info!(
                        from = ?from_s, from_reason = ?from_r, to = ?to_s, reason = ?to_r,
                        t_s, sigma_m, mean_nis, association_rate, landmarks_per_scan,
                        "pose status better"
                    )
                }
            }
            Event::Resumed {
                gap_s,
                moved_m,
                from_encoders,
                landmarks,
                pose,
                sigma_m,
            } => info!(
                gap_s,
                moved_m,
                from_encoders,
                landmarks,
                x = pose.x,
                y = pose.y,
                theta = pose.theta,
                sigma_m,
                "resumed from the checkpoint: the motion of the gap {}; re-associating from the next scan",
                if *from_encoders {
                    "integrated from the encoders"
                } else {
                    "unknown (odometry restarted): covariance inflated by the top speed"
                }
            ),
            Event::ResumeRefused(r) => warn!(
                refusal = %r,
                "checkpoint not used after all: publishing Initialising until a pose is given"
            ),
            Event::Initialised {
                source,
                pose,
                pose_id,
            } => info!(
                ?source,
                pose_id,
                x = pose.x,
                y = pose.y,
                theta = pose.theta,
                "filter started at a given pose (map emptied)"
            ),
            Event::InitialPoseRefused(e) => warn!(%e, "InitialPose refused: filter unchanged"),
            Event::CheckpointNotWritten => {
                warn!("checkpoint not written (further failures are counted)")
            }
        }
    }
}

/// What [`Node::on_nav_pose`] did with a fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavOutcome {
    /// `estimator.fuse_nav200` is off: the fix is not used.
    Disabled,
    /// Not a fix (valid != 1, or quality > 100): not used, counted.
    Invalid,
    /// Fused into the filter.
    Fused,
    /// Refused by the filter (outlier gate, non-finite values, diverged): counted.
    Rejected(FuseError),
    /// The filter had no pose and starts at this fix (`estimator.initialise_from_nav200`).
    Initialised,
    /// The filter has no pose (resuming, or waiting for one): not used.
    NoPose,
}

/// What a laser update gives to publish: [`Node::write_map`] writes the LandmarkMap from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapUpdate {
    /// `origin_ns` of the scan.
    pub origin_ns: u64,
    /// Observations associated with a landmark.
    pub associated: u64,
    /// Observations that started a new (tentative) landmark.
    pub added: u64,
}

/// The node's counters (reported in the process's summary).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeStats {
    /// Odometry samples handled.
    pub odometry: u64,
    /// Missed odometry deadlines.
    pub missed_deadlines: u64,
    /// Odometry the filter refused to integrate.
    pub predict_errors: u64,
    /// Scans handled.
    pub scans: u64,
    /// Scans not used (unusable geometry) or whose update the filter refused.
    pub bad_scans: u64,
    /// Landmark observations extracted.
    pub observations: u64,
    /// Observations associated with a landmark.
    pub associated: u64,
    /// Observations that started a landmark.
    pub added: u64,
    /// NAV200 fixes fused.
    pub nav_fused: u64,
    /// NAV200 samples that were no fix.
    pub nav_invalid: u64,
    /// NAV200 fixes the filter refused.
    pub nav_rejected: u64,
    /// NAV200 samples received with fusion off.
    pub nav_ignored: u64,
    /// Largest |scan stamp - filter time| seen, ms.
    pub max_scan_skew_ms: f64,
    /// Events not queued because the queue was full.
    pub events_dropped: u64,
    /// Estimates published per [`PoseStatus`] code (0..=5).
    pub status_counts: [u64; 6],
    /// Checkpoints handed to the process to write.
    pub checkpoints: u64,
    /// Checkpoints the process could not write ([`Node::checkpoint_failed`]).
    pub checkpoint_failures: u64,
    /// Scans and NAV200 fixes not used because the filter had no pose yet.
    pub unused_without_pose: u64,
    /// InitialPose samples taken.
    pub initial_poses: u64,
    /// Observations near a landmark but beyond the gate (ambiguous).
    pub ambiguous: u64,
    /// Sum of the NIS of every associated and ambiguous observation (the mean is
    /// `nis_sum / (associated + ambiguous)`).
    pub nis_sum: f64,
    /// Estimates published per [`PoseReason`] code (0..=9).
    pub reason_counts: [u64; 10],
}

/// What the node is doing with its filter.
#[derive(Debug)]
enum Mode {
    /// The filter has a pose and runs.
    Running,
    /// A checkpoint accepted at the start, waiting for the first usable odometry.
    Resuming {
        checkpoint: Box<Checkpoint>,
        /// Samples with a faulted wheel waited for.
        waited: u32,
    },
    /// No pose: waiting for an InitialPose (or a NAV200 fix).
    AwaitingPose,
}

/// The estimator's policy around the filter: see the [module](self) documentation.
#[derive(Debug)]
pub struct Node {
    params: NodeParams,
    ekf: Ekf,
    wheels: WheelIncrements,
    drive: DiffDrive,
    observations: Vec<Observation>,
    nav_covariance: Matrix3<f64>,
    /// The node's start, stamped on estimates made before any odometry.
    start_ns: u64,
    /// `origin_ns` of the first odometry sample: t = 0 of the filter.
    base_ns: Option<u64>,
    /// `origin_ns` of the last odometry sample (0: none yet).
    last_odometry_ns: u64,
    /// The filter's time: the last odometry's, s.
    filter_t: f64,
    /// When the first missed deadline of the current gap was handled, ns.
    late_since_ns: Option<u64>,
    diverged_reported: bool,
    warned_predict: bool,
    warned_scan: bool,
    warned_nav: bool,
    warned_checkpoint: bool,
    events: Vec<Event>,
    stats: NodeStats,
    mode: Mode,
    integrity: Integrity,
    /// Time the vehicle drove since the last association (or the filter's start), s.
    driven_unassociated_s: f64,
    /// The odometry the filter's state is integrated up to.
    mark: Option<OdometryMark>,
    identity: Identity,
    snapshot: EkfSnapshot,
    /// Filter time of the last checkpoint handed out.
    last_checkpoint_t: Option<f64>,
    /// After a resume: the variances to add after the gap's prediction, and its event.
    pending_inflation: Option<([f64; 3], Event)>,
}

/// Nanosecond stamps as seconds since `base_ns` (wrapping: the difference is signed).
pub fn seconds_since(ns: u64, base_ns: u64) -> f64 {
    (ns.wrapping_sub(base_ns) as i64) as f64 * 1e-9
}

impl Node {
    /// A node at `params.start`, started at `start_ns` (CLOCK_MONOTONIC, ns; stamped as the
    /// origin of the estimates made before any odometry; 0 is taken as 1, since 0 means
    /// "unset" in a header), as on a first start, with an empty [`Identity`]. Fails when
    /// the filter's parameters are unusable.
    pub fn new(params: NodeParams, start_ns: u64) -> Result<Self, EkfNewError> {
        let ekf = Ekf::new(params.ekf, params.start)?;
        Ok(Self {
            ekf,
            wheels: WheelIncrements::new(params.max_wheel_speed_rad_s),
            drive: params.ekf.drive(),
            observations: Vec::with_capacity(params.ekf.max_observations_per_scan),
            nav_covariance: params.nav200_covariance(),
            start_ns: start_ns.max(1),
            base_ns: None,
            last_odometry_ns: 0,
            filter_t: 0.0,
            late_since_ns: None,
            diverged_reported: false,
            warned_predict: false,
            warned_scan: false,
            warned_nav: false,
            warned_checkpoint: false,
            events: Vec::with_capacity(EVENT_CAPACITY),
            stats: NodeStats::default(),
            mode: Mode::Running,
            integrity: Integrity::new(params.integrity),
            driven_unassociated_s: 0.0,
            mark: None,
            identity: Identity::default(),
            snapshot: EkfSnapshot::with_capacity(params.ekf.max_landmarks),
            last_checkpoint_t: None,
            pending_inflation: None,
            params,
        })
    }

    /// A node as the process starts it (see the [module](self) documentation, "Start and
    /// restart"): `identity` is who the process is (its checkpoints carry it, a checkpoint
    /// with another is foreign), `found` what lies at the checkpoint's path, `start_ns` the
    /// monotonic time now (the checkpoint's age). Returns the node and how it started
    /// ([`Start::log`] writes the start line). Fails only when the filter's parameters are
    /// unusable.
    pub fn start(
        params: NodeParams,
        identity: Identity,
        start_ns: u64,
        found: Found<'_>,
    ) -> Result<(Self, Start), EkfNewError> {
        let mut node = Self::new(params, start_ns)?;
        node.identity = identity;
        let verdict = match found {
            Found::Missing => {
                return Ok((node, Start::FirstStart { pose: params.start }));
            }
            Found::Unreadable(e) => Err(Refusal::Unreadable(e.to_string())),
            Found::Bytes(b) => node.judge(b, start_ns),
        };
        match verdict {
            Ok(checkpoint) => {
                let pose = checkpoint.ekf.pose().unwrap_or(params.start);
                let start = Start::Resuming {
                    age_s: seconds_since(start_ns, checkpoint.written_ns),
                    pose,
                    landmarks: checkpoint.ekf.landmarks.len(),
                };
                node.mode = Mode::Resuming {
                    checkpoint: Box::new(checkpoint),
                    waited: 0,
                };
                Ok((node, start))
            }
            Err(refusal) => {
                node.mode = Mode::AwaitingPose;
                let nav200 = params.initialise_from_nav200;
                Ok((node, Start::Refused { refusal, nav200 }))
            }
        }
    }

    /// Decodes and checks a checkpoint at the start: ours, recent, a usable state (tried on
    /// a copy of the filter).
    fn judge(&self, bytes: &[u8], now_ns: u64) -> Result<Checkpoint, Refusal> {
        let c = checkpoint::decode(bytes).map_err(Refusal::Corrupt)?;
        let (theirs, ours) = (&c.identity, &self.identity);
        let foreign = |what, t: String, o: String| Refusal::Foreign {
            what,
            theirs: t,
            ours: o,
        };
        if theirs.domain != ours.domain {
            return Err(foreign(
                "IPC domain",
                theirs.domain.clone(),
                ours.domain.clone(),
            ));
        }
        if theirs.boot_id != ours.boot_id {
            return Err(foreign(
                "boot",
                theirs.boot_id.clone(),
                ours.boot_id.clone(),
            ));
        }
        if theirs.wheel_radius_m != ours.wheel_radius_m {
            return Err(foreign(
                "wheel radius",
                theirs.wheel_radius_m.to_string(),
                ours.wheel_radius_m.to_string(),
            ));
        }
        if theirs.half_track_m != ours.half_track_m {
            return Err(foreign(
                "half track",
                theirs.half_track_m.to_string(),
                ours.half_track_m.to_string(),
            ));
        }
        let age_s = seconds_since(now_ns, c.written_ns);
        let max_age_s = self.params.checkpoint_max_age_s;
        if !(0.0..=max_age_s).contains(&age_s) {
            return Err(Refusal::Old { age_s, max_age_s });
        }
        let mut trial = self.ekf.clone();
        trial.restore(&c.ekf, 0.0).map_err(Refusal::Unusable)?;
        Ok(c)
    }

    /// Sets the landmark map the filter starts from now and on every later start (a given
    /// pose, a NAV200 fix): see [`Ekf::set_map`]; with [`EkfParams::localize`] the node
    /// localises on it. A checkpoint being resumed still replaces it by its own map. For the
    /// process's start (allocates).
    pub fn set_map(&mut self, map: &[MapLandmark]) -> Result<(), SetMapError> {
        self.ekf.set_map(map)
    }

    /// The confirmed landmarks of the filter's map, as a map file holds them
    /// ([`crate::map::write_map`]). Allocates: for a clean stop.
    pub fn map(&self) -> Vec<MapLandmark> {
        crate::map::confirmed(self.ekf.landmarks())
    }

    /// The settings.
    pub fn params(&self) -> &NodeParams {
        &self.params
    }

    /// The filter.
    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    /// The wheel increments' tracker (its counters).
    pub fn wheels(&self) -> &WheelIncrements {
        &self.wheels
    }

    /// The counters so far.
    pub fn stats(&self) -> &NodeStats {
        &self.stats
    }

    /// The integrity monitor.
    pub fn integrity(&self) -> &Integrity {
        &self.integrity
    }

    /// The filter's time, s since the first odometry sample.
    pub fn filter_time_s(&self) -> f64 {
        self.filter_t
    }

    /// The filter has a pose (not resuming, not waiting for one).
    pub fn has_pose(&self) -> bool {
        matches!(self.mode, Mode::Running)
    }

    /// The events raised since the last drain, oldest first.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }

    fn raise(&mut self, e: Event) {
        if self.events.len() < EVENT_CAPACITY {
            self.events.push(e);
        } else {
            self.stats.events_dropped += 1;
        }
    }

    fn note_divergence(&mut self) {
        if !std::mem::replace(&mut self.diverged_reported, true) {
            let reason = self.ekf.divergence();
            self.raise(Event::Diverged(reason));
        }
    }

    fn pose(
        &mut self,
        origin_ns: u64,
        twist: Twist,
        status: PoseStatus,
        reason: PoseReason,
    ) -> PoseEstimate {
        let pose = self.ekf.pose();
        let cov = self.ekf.pose_covariance();
        let mut s = PoseEstimate::default();
        s.header.origin_ns = origin_ns;
        s.x = pose.x;
        s.y = pose.y;
        s.theta = pose.theta;
        for r in 0..3 {
            for c in 0..3 {
                s.covariance[3 * r + c] = cov[(r, c)];
            }
        }
        s.v = twist.v;
        s.omega = twist.omega;
        s.landmark_count = self.ekf.landmark_count() as u32;
        s.status = status.code();
        s.reason = reason.code();
        if let Some(c) = self.stats.status_counts.get_mut(usize::from(status.code())) {
            *c += 1;
        }
        if let Some(c) = self.stats.reason_counts.get_mut(usize::from(reason.code())) {
            *c += 1;
        }
        s
    }

    /// The verdict of the integrity checks at the filter's time, published with its hold;
    /// a change raises [`Event::StatusChanged`].
    fn judge_integrity(&mut self) -> Verdict {
        let t = self.filter_t;
        let cov = self.ekf.pose_covariance();
        let now = self
            .integrity
            .assess(t, self.ekf.status(), self.driven_unassociated_s, &cov);
        let from = self.integrity.published();
        let (verdict, changed) = self.integrity.publish(t, now);
        // Tracking <-> DeadReckoning is the filter's ordinary flicker: in the estimates,
        // not in the log.
        let notable = |v: Verdict| v.severity() >= 2;
        if let (true, Some(from)) = (changed, from)
            && (notable(from) || notable(verdict))
        {
            let f = self.integrity.figures(t);
            let ratio = |a: u64, b: u64| if b > 0 { a as f64 / b as f64 } else { f64::NAN };
            self.raise(Event::StatusChanged {
                from,
                to: verdict,
                t_s: t,
                sigma_m: position_sigma(&cov),
                mean_nis: f.mean_nis,
                association_rate: ratio(f.associated, f.observations),
                landmarks_per_scan: ratio(f.associated, f.scans),
            });
        }
        verdict
    }

    /// One WheelOdometry sample, handled at `now_ns` (CLOCK_MONOTONIC; only measures the gap
    /// of [`Event::OdometryBack`]): the PoseEstimate to publish, carrying the sample's
    /// `origin_ns`.
    pub fn on_odometry(&mut self, now_ns: u64, o: &WheelOdometry) -> PoseEstimate {
        self.stats.odometry += 1;
        let origin = o.header.origin_ns;
        let base = *self.base_ns.get_or_insert(origin);
        let t = seconds_since(origin, base);
        if let Some(since) = self.late_since_ns.take() {
            let gap_s = seconds_since(now_ns, since).max(0.0);
            self.raise(Event::OdometryBack { gap_s });
        }
        let w = &o.wheels;
        let positions = [w[RIGHT].position_rad, w[LEFT].position_rad];
        let fault = [w[RIGHT].fault != 0, w[LEFT].fault != 0];
        if matches!(self.mode, Mode::Resuming { .. }) {
            self.resume(o, base);
        }
        let inc = self.wheels.step(positions, fault, t);
        if inc.integrated || inc.rebaselined {
            self.mark = Some(OdometryMark {
                position_rad: positions,
                origin_ns: origin,
                seq: o.header.seq,
            });
        }
        self.filter_t = t;
        self.last_odometry_ns = origin;
        if !matches!(self.mode, Mode::Running) {
            let reason = if matches!(self.mode, Mode::AwaitingPose) {
                PoseReason::AwaitingPose
            } else {
                PoseReason::NoOdometry
            };
            return self.pose(origin, Twist::default(), PoseStatus::Initialising, reason);
        }
        let mut twist = Twist::default();
        if inc.integrated {
            match self.ekf.predict(t, inc.dphi) {
                Ok(()) => {
                    if inc.dt_s > 0.0 {
                        let (ds, dtheta) = self.drive.displacement(inc.dphi);
                        twist = Twist {
                            v: ds / inc.dt_s,
                            omega: dtheta / inc.dt_s,
                        };
                    }
                }
                Err(PredictError::Diverged) => self.note_divergence(),
                Err(e) => {
                    self.stats.predict_errors += 1;
                    if !std::mem::replace(&mut self.warned_predict, true) {
                        self.raise(Event::PredictFailed(e));
                    }
                }
            }
        }
        if let Some((extra, gap)) = self.pending_inflation.take() {
            self.ekf.inflate_pose(extra);
            let pose = self.ekf.pose();
            let sigma_m = position_sigma(&self.ekf.pose_covariance());
            if let Event::Resumed {
                gap_s,
                moved_m,
                from_encoders,
                landmarks,
                ..
            } = gap
            {
                self.raise(Event::Resumed {
                    gap_s,
                    moved_m,
                    from_encoders,
                    landmarks,
                    pose,
                    sigma_m,
                });
            }
            // The gap is not a rate: the velocity of this sample is not published.
            twist = Twist::default();
        }
        if twist.v.abs() > MOVING_SPEED_M_S || twist.omega.abs() > MOVING_RATE_RAD_S {
            self.driven_unassociated_s += inc.dt_s;
        }
        let verdict = self.judge_integrity();
        self.pose(origin, twist, verdict.status, verdict.reason)
    }

    /// At the first odometry after a start from a checkpoint: takes the checkpoint back and
    /// sets the wheels' reference so that the step that follows integrates the gap (or,
    /// without the encoders, inflates the covariance), or refuses it. A sample with a
    /// faulted wheel is waited past (up to [`RESUME_WAIT_SAMPLES`]).
    fn resume(&mut self, o: &WheelOdometry, base: u64) {
        let Mode::Resuming { checkpoint, waited } = &mut self.mode else {
            return;
        };
        let w = &o.wheels;
        let positions = [w[RIGHT].position_rad, w[LEFT].position_rad];
        let healthy = w.iter().all(|w| w.fault == 0 && w.position_rad.is_finite());
        if !healthy && *waited < RESUME_WAIT_SAMPLES {
            *waited += 1;
            return;
        }
        let c = std::mem::take(checkpoint);
        let shift = seconds_since(c.filter_base_ns, base);
        if let Err(e) = self.ekf.restore(&c.ekf, shift) {
            self.mode = Mode::AwaitingPose;
            self.raise(Event::ResumeRefused(ResumeRefusal::Unusable(e)));
            return;
        }
        let landmarks = c.ekf.landmarks.len();
        let (v_max, omega_max) = self.params.top_speed();
        let mark = c.odometry;
        let gap_s = mark.map_or_else(
            || seconds_since(o.header.origin_ns, c.written_ns),
            |m| seconds_since(o.header.origin_ns, m.origin_ns),
        );
        let continuous = mark.filter(|m| {
            let gap = gap_s.max(0.0);
            let expected = gap / self.params.control_period_s.max(1e-6);
            let seq_ok =
                o.header.seq > m.seq && ((o.header.seq - m.seq) as f64) <= 2.0 * expected + 10.0;
            let bound =
                JUMP_SPEED_FACTOR * self.params.max_wheel_speed_rad_s.abs() * gap + JUMP_MARGIN_RAD;
            let moved_ok =
                healthy && (0..2).all(|i| (positions[i] - m.position_rad[i]).abs() <= bound);
            gap_s >= 0.0 && seq_ok && moved_ok
        });
        self.integrity.clear();
        self.driven_unassociated_s = 0.0;
        self.mode = Mode::Running;
        self.last_checkpoint_t = None;
        match continuous {
            Some(m) => {
                let t_mark = seconds_since(m.origin_ns, base);
                self.wheels.resume(m.position_rad, t_mark);
                let dphi = agv_model::Wheels {
                    right: positions[0] - m.position_rad[0],
                    left: positions[1] - m.position_rad[1],
                };
                let (ds, _) = self.drive.displacement(dphi);
                let path =
                    self.params.ekf.wheel_radius * 0.5 * (dphi.right.abs() + dphi.left.abs());
                let moved = ds.abs();
                let sd = GAP_SHAPE_SIGMA * path;
                self.pending_inflation = Some((
                    [sd * sd, sd * sd, 0.0],
                    Event::Resumed {
                        gap_s,
                        moved_m: moved,
                        from_encoders: true,
                        landmarks,
                        pose: Pose2::default(),
                        sigma_m: 0.0,
                    },
                ));
            }
            None => {
                let worst_m = v_max * gap_s.max(0.0);
                if worst_m.is_nan() || worst_m > self.params.integrity.lost_position_sigma_m {
                    self.mode = Mode::AwaitingPose;
                    self.raise(Event::ResumeRefused(ResumeRefusal::OdometryRestarted {
                        checkpoint_seq: mark.map_or(0, |m| m.seq),
                        seq: o.header.seq,
                        gap_s,
                        worst_m,
                    }));
                    return;
                }
                let turn = (omega_max * gap_s.max(0.0)).min(core::f64::consts::PI);
                // The wheels start afresh at this sample: the filter's reference is unknown.
                self.wheels = WheelIncrements::new(self.params.max_wheel_speed_rad_s);
                self.pending_inflation = Some((
                    [worst_m * worst_m, worst_m * worst_m, turn * turn],
                    Event::Resumed {
                        gap_s,
                        moved_m: worst_m,
                        from_encoders: false,
                        landmarks,
                        pose: Pose2::default(),
                        sigma_m: 0.0,
                    },
                ));
            }
        }
    }

    /// No odometry within [`NodeParams::odometry_deadline_s`], noticed at `now_ns`
    /// (CLOCK_MONOTONIC): the held-pose PoseEstimate to publish.
    pub fn on_missed_odometry(&mut self, now_ns: u64) -> PoseEstimate {
        self.stats.missed_deadlines += 1;
        if self.late_since_ns.is_none() {
            self.late_since_ns = Some(now_ns);
            self.raise(Event::OdometryLate {
                deadline_s: self.params.odometry_deadline_s,
            });
        }
        let (origin, status, reason) = if matches!(self.mode, Mode::AwaitingPose) {
            let origin = if self.last_odometry_ns == 0 {
                self.start_ns
            } else {
                self.last_odometry_ns
            };
            (origin, PoseStatus::Initialising, PoseReason::AwaitingPose)
        } else if self.last_odometry_ns == 0 || !matches!(self.mode, Mode::Running) {
            (
                self.start_ns,
                PoseStatus::Initialising,
                PoseReason::NoOdometry,
            )
        } else if self.ekf.status() == EkfStatus::Diverged {
            (
                self.last_odometry_ns,
                PoseStatus::Diverged,
                PoseReason::Diverged,
            )
        } else {
            (
                self.last_odometry_ns,
                PoseStatus::DeadReckoning,
                PoseReason::NoOdometry,
            )
        };
        self.pose(origin, Twist::default(), status, reason)
    }

    /// One InitialPose, handled at the filter's time: the filter starts again there (map
    /// emptied), whatever it was doing; its covariance all zero means the filter's initial
    /// one.
    pub fn on_initial_pose(&mut self, p: &InitialPose) -> PoseOutcome {
        let pose = Pose2 {
            x: p.x,
            y: p.y,
            theta: p.theta,
        };
        let cov = if p.covariance.iter().all(|v| *v == 0.0) {
            let v = self.params.ekf.initial_pose_variance;
            Matrix3::from_diagonal(&nalgebra::Vector3::new(v[0], v[1], v[2]))
        } else {
            Matrix3::from_row_slice(&p.covariance)
        };
        match self.start_at(pose, cov) {
            Ok(()) => {
                self.stats.initial_poses += 1;
                self.raise(Event::Initialised {
                    source: PoseSource::Given,
                    pose,
                    pose_id: p.pose_id,
                });
                PoseOutcome::Taken
            }
            Err(e) => {
                self.raise(Event::InitialPoseRefused(e));
                PoseOutcome::Refused(e)
            }
        }
    }

    fn start_at(&mut self, pose: Pose2, cov: Matrix3<f64>) -> Result<(), RestoreError> {
        self.ekf.reset_with(pose, cov)?;
        self.mode = Mode::Running;
        self.pending_inflation = None;
        self.integrity.clear();
        self.driven_unassociated_s = 0.0;
        self.diverged_reported = false;
        self.last_checkpoint_t = None;
        Ok(())
    }

    /// The checkpoint to write now, into `out` (see the [module](self) documentation):
    /// true when `out` holds one, stamped `now_ns` (CLOCK_MONOTONIC). Not on the control
    /// path's hot part: the process calls it after handling a wake.
    pub fn checkpoint(&mut self, now_ns: u64, out: &mut Vec<u8>) -> bool {
        if !matches!(self.mode, Mode::Running) {
            return false;
        }
        let Some(base) = self.base_ns else {
            return false;
        };
        let status = self.integrity.published().map(|v| v.status);
        if !matches!(
            status,
            Some(PoseStatus::Tracking | PoseStatus::DeadReckoning | PoseStatus::Degraded)
        ) || self.ekf.status() == EkfStatus::Diverged
        {
            return false;
        }
        if self
            .last_checkpoint_t
            .is_some_and(|l| self.filter_t - l < self.params.checkpoint_period_s)
        {
            return false;
        }
        self.ekf.snapshot_into(&mut self.snapshot);
        checkpoint::encode(
            &self.identity,
            now_ns,
            base,
            self.mark.as_ref(),
            &self.snapshot,
            out,
        );
        self.last_checkpoint_t = Some(self.filter_t);
        self.stats.checkpoints += 1;
        true
    }

    /// The process could not write the checkpoint [`Node::checkpoint`] gave: counted, the
    /// first one an [`Event::CheckpointNotWritten`] (the process logs the error itself).
    pub fn checkpoint_failed(&mut self) -> bool {
        self.stats.checkpoint_failures += 1;
        let first = !std::mem::replace(&mut self.warned_checkpoint, true);
        if first {
            self.raise(Event::CheckpointNotWritten);
        }
        first
    }

    /// One LaserScan, applied at the filter's time: the map to publish
    /// ([`Node::write_map`]), or `None` when the scan was not usable.
    pub fn on_scan(&mut self, scan: &LaserScan) -> Option<MapUpdate> {
        self.stats.scans += 1;
        if !matches!(self.mode, Mode::Running) {
            self.stats.unused_without_pose += 1;
            return None;
        }
        let mut skew_s = 0.0;
        if self.last_odometry_ns != 0 {
            let skew_ms =
                (scan.header.origin_ns.wrapping_sub(self.last_odometry_ns) as i64) as f64 * 1e-6;
            self.stats.max_scan_skew_ms = self.stats.max_scan_skew_ms.max(skew_ms.abs());
            skew_s = skew_ms.abs() * 1e-3;
            debug!(skew_ms, "laser update applied at the filter's time");
        }
        let extracted = extract_spikes(
            scan.ranges(),
            scan.start_angle_rad,
            scan.angle_step_rad,
            &self.params.spike,
            &mut self.observations,
        );
        if let Err(e) = extracted {
            self.stats.bad_scans += 1;
            if !std::mem::replace(&mut self.warned_scan, true) {
                self.raise(Event::ScanRefused(e));
            }
            return None;
        }
        self.stats.observations += self.observations.len() as u64;
        let (mut nis_sum, mut ambiguous, mut not_new) = (0.0, 0, 0);
        let (associated, added) = match self.ekf.update(self.filter_t, &self.observations) {
            Ok(c) => {
                nis_sum = self.ekf.last_nis_sum();
                ambiguous = c.ambiguous;
                // Unmapped observations (localising) are what SLAM would have added: not
                // failed associations.
                not_new = c.associated + c.ambiguous + c.rejected - c.rejected_unmapped;
                self.stats.nis_sum += nis_sum;
                self.stats.ambiguous += c.ambiguous;
                (c.associated, c.new_landmarks)
            }
            Err(UpdateError::Diverged) => {
                self.note_divergence();
                (0, 0)
            }
            Err(e) => {
                self.stats.bad_scans += 1;
                debug!(%e, "laser update refused");
                (0, 0)
            }
        };
        self.stats.associated += associated;
        self.stats.added += added;
        if associated > 0 {
            self.driven_unassociated_s = 0.0;
        }
        let small = |v: u64| v.min(u64::from(u32::MAX)) as u32;
        self.integrity.on_scan(ScanRecord {
            t: self.filter_t,
            observations: small(not_new),
            associated: small(associated),
            ambiguous: small(ambiguous),
            nis_sum,
            skew_s,
        });
        Some(MapUpdate {
            origin_ns: scan.header.origin_ns,
            associated,
            added,
        })
    }

    /// Writes the LandmarkMap of `update` into `m` (a default sample, e.g. loaned in shared
    /// memory): every landmark of the state, with the update's counts.
    pub fn write_map(&self, update: &MapUpdate, m: &mut LandmarkMap) {
        m.header.origin_ns = update.origin_ns;
        let mut n = 0;
        for (slot, l) in m.landmarks.iter_mut().zip(self.ekf.landmarks()) {
            slot.id = l.id;
            slot.sightings = l.sightings;
            slot.x = l.x;
            slot.y = l.y;
            slot.covariance = [
                l.covariance[(0, 0)],
                l.covariance[(0, 1)],
                l.covariance[(1, 0)],
                l.covariance[(1, 1)],
            ];
            n += 1;
        }
        debug_assert!(n <= MAP_MAX_LANDMARKS);
        m.count = n as u32;
        m.associated = update.associated.min(u64::from(u16::MAX)) as u16;
        m.added = update.added.min(u64::from(u16::MAX)) as u16;
    }

    /// One NavPose sample, applied at the filter's time: nothing to publish (the next
    /// odometry's estimate carries the fix).
    pub fn on_nav_pose(&mut self, n: &NavPose) -> NavOutcome {
        let fix = n.valid == 1 && n.quality <= 100;
        if matches!(self.mode, Mode::AwaitingPose) && self.params.initialise_from_nav200 && fix {
            let pose = Pose2 {
                x: n.x,
                y: n.y,
                theta: n.theta,
            };
            return match self.start_at(pose, self.nav_covariance) {
                Ok(()) => {
                    self.raise(Event::Initialised {
                        source: PoseSource::Nav200,
                        pose,
                        pose_id: 0,
                    });
                    NavOutcome::Initialised
                }
                Err(_) => {
                    self.stats.nav_invalid += 1;
                    NavOutcome::Invalid
                }
            };
        }
        if !matches!(self.mode, Mode::Running) {
            self.stats.unused_without_pose += 1;
            return NavOutcome::NoPose;
        }
        if !self.params.fuse_nav200 {
            self.stats.nav_ignored += 1;
            return NavOutcome::Disabled;
        }
        if n.valid != 1 || n.quality > 100 {
            self.stats.nav_invalid += 1;
            return NavOutcome::Invalid;
        }
        let measured = Pose2 {
            x: n.x,
            y: n.y,
            theta: n.theta,
        };
        match self
            .ekf
            .fuse_pose(self.filter_t, measured, self.nav_covariance)
        {
            Ok(()) => {
                self.stats.nav_fused += 1;
                NavOutcome::Fused
            }
            Err(e) => {
                match e {
                    FuseError::Diverged => self.note_divergence(),
                    FuseError::Outlier { .. } => self.stats.nav_rejected += 1,
                    _ => {
                        self.stats.nav_rejected += 1;
                        if !std::mem::replace(&mut self.warned_nav, true) {
                            self.raise(Event::NavNotFused(e));
                        }
                    }
                }
                NavOutcome::Rejected(e)
            }
        }
    }
}

/// The loop's own counters (what the process did with the node's outputs), for
/// [`Node::log_summary`] and [`Node::log_stopped`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopCounters {
    /// PoseEstimates published.
    pub poses: u64,
    /// LandmarkMaps published.
    pub maps: u64,
    /// Receive errors.
    pub receive_errors: u64,
    /// Samples that could not be published.
    pub publish_errors: u64,
    /// WheelOdometry samples lost to queue overflow.
    pub lost_odometry: u64,
    /// LaserScans lost to queue overflow.
    pub lost_scans: u64,
    /// Longest checkpoint write (encode, write, rename), µs.
    pub max_checkpoint_write_us: u64,
    /// Scans handled by [`Node::on_scan`] with the time measured (by the process).
    pub timed_scans: u64,
    /// Sum of the times of those [`Node::on_scan`] calls (extraction, association, update),
    /// ns.
    pub scan_update_ns_total: u64,
    /// Longest of them, ns.
    pub scan_update_ns_max: u64,
}

impl LoopCounters {
    /// Counts one [`Node::on_scan`] call that took `ns`.
    pub fn time_scan(&mut self, ns: u64) {
        self.timed_scans += 1;
        self.scan_update_ns_total = self.scan_update_ns_total.saturating_add(ns);
        self.scan_update_ns_max = self.scan_update_ns_max.max(ns);
    }

    /// Mean time of a timed [`Node::on_scan`] call, µs (0 before the first).
    pub fn mean_scan_update_us(&self) -> f64 {
        if self.timed_scans == 0 {
            0.0
        } else {
            self.scan_update_ns_total as f64 / self.timed_scans as f64 * 1e-3
        }
    }
}

impl Node {
    /// The periodic summary line (info; not on the hot path).
    pub fn log_summary(&self, io: &LoopCounters) {
        let (s, w) = (&self.stats, self.wheels.counters());
        info!(
            odometry = s.odometry,
            poses = io.poses,
            missed_deadlines = s.missed_deadlines,
            predict_errors = s.predict_errors,
            scans = s.scans,
            bad_scans = s.bad_scans,
            observations = s.observations,
            associated = s.associated,
            added = s.added,
            maps = io.maps,
            nav_fused = s.nav_fused,
            nav_invalid = s.nav_invalid,
            nav_rejected = s.nav_rejected,
            receive_errors = io.receive_errors,
            publish_errors = io.publish_errors,
            max_scan_skew_ms = s.max_scan_skew_ms,
            events_dropped = s.events_dropped,
            wheels.samples = w.samples,
            wheels.integrated = w.integrated,
            wheels.faulted_right = w.faulted[0],
            wheels.faulted_left = w.faulted[1],
            wheels.jumps_right = w.jumps[0],
            wheels.jumps_left = w.jumps[1],
            wheels.rebaselines = w.rebaselines,
            landmarks = self.ekf.landmark_count(),
            lost_odometry = io.lost_odometry,
            lost_scans = io.lost_scans,
            status.initialising = s.status_counts[0],
            status.tracking = s.status_counts[1],
            status.dead_reckoning = s.status_counts[2],
            status.diverged = s.status_counts[3],
            status.degraded = s.status_counts[4],
            status.lost = s.status_counts[5],
            checkpoints = s.checkpoints,
            checkpoint_failures = s.checkpoint_failures,
            max_checkpoint_write_us = io.max_checkpoint_write_us,
            scan_update_mean_us = io.mean_scan_update_us(),
            scan_update_max_us = io.scan_update_ns_max / 1000,
            "estimator summary"
        );
    }

    /// The last line, on exit (info): the summary's counters and the filter's.
    pub fn log_stopped(&self, io: &LoopCounters) {
        let (s, w, f) = (&self.stats, self.wheels.counters(), self.ekf.counters());
        info!(
            odometry = s.odometry,
            poses = io.poses,
            missed_deadlines = s.missed_deadlines,
            predict_errors = s.predict_errors,
            scans = s.scans,
            bad_scans = s.bad_scans,
            observations = s.observations,
            associated = s.associated,
            added = s.added,
            maps = io.maps,
            nav_fused = s.nav_fused,
            nav_invalid = s.nav_invalid,
            nav_rejected = s.nav_rejected,
            receive_errors = io.receive_errors,
            publish_errors = io.publish_errors,
            max_scan_skew_ms = s.max_scan_skew_ms,
            events_dropped = s.events_dropped,
            wheels.samples = w.samples,
            wheels.integrated = w.integrated,
            wheels.faulted_right = w.faulted[0],
            wheels.faulted_left = w.faulted[1],
            wheels.jumps_right = w.jumps[0],
            wheels.jumps_left = w.jumps[1],
            wheels.rebaselines = w.rebaselines,
            filter.predictions = f.predictions,
            filter.updates = f.updates,
            filter.received = f.observations.received,
            filter.associated = f.observations.associated,
            filter.new_landmarks = f.observations.new_landmarks,
            filter.ambiguous = f.observations.ambiguous,
            filter.rejected = f.observations.rejected,
            filter.rejected_invalid = f.observations.rejected_invalid,
            filter.rejected_outlier = f.observations.rejected_outlier,
            filter.rejected_duplicate = f.observations.rejected_duplicate,
            filter.rejected_cap = f.observations.rejected_cap,
            filter.rejected_overflow = f.observations.rejected_overflow,
            filter.rejected_degenerate = f.observations.rejected_degenerate,
            filter.rejected_unmapped = f.observations.rejected_unmapped,
            filter.confirmed = f.observations.confirmed,
            filter.pruned = f.observations.pruned,
            filter.pose_fusions = f.pose_fusions,
            filter.pose_rejected = f.pose_rejected,
            filter.resets = f.resets,
            filter.restores = f.restores,
            status.initialising = s.status_counts[0],
            status.tracking = s.status_counts[1],
            status.dead_reckoning = s.status_counts[2],
            status.diverged = s.status_counts[3],
            status.degraded = s.status_counts[4],
            status.lost = s.status_counts[5],
            checkpoints = s.checkpoints,
            checkpoint_failures = s.checkpoint_failures,
            max_checkpoint_write_us = io.max_checkpoint_write_us,
            timed_scans = io.timed_scans,
            scan_update_mean_us = io.mean_scan_update_us(),
            scan_update_max_us = io.scan_update_ns_max / 1000,
            landmarks = self.ekf.landmark_count(),
            localize = self.params.ekf.localize,
            unused_without_pose = s.unused_without_pose,
            initial_poses = s.initial_poses,
            mean_nis = s.nis_sum / (s.associated + s.ambiguous).max(1) as f64,
            ambiguous = s.ambiguous,
            reasons = ?s.reason_counts,
            "estimator stopped"
        );
    }
}
