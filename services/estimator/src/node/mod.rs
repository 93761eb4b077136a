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
//!
//! # Where each part is
//! - `state.rs`: [`Node`], its construction and accessors, the estimate it stamps;
//! - `params.rs`: [`NodeParams`]; `events.rs`: [`Event`] and its log lines;
//! - `odometry.rs`: [`Node::on_odometry`] and [`Node::on_missed_odometry`]; `laser.rs`:
//!   [`Node::on_scan`]; `nav200.rs`: [`Node::on_nav_pose`];
//! - `start.rs`: [`Node::start`], the resume, [`Node::on_initial_pose`] and
//!   [`Node::checkpoint`]; `summary.rs`: [`NodeStats`], [`LoopCounters`] and the summary
//!   lines.

mod events;
mod laser;
mod nav200;
mod odometry;
mod params;
mod start;
mod state;
mod summary;

pub use events::{EVENT_CAPACITY, Event, PoseSource, ResumeRefusal};
pub use laser::MapUpdate;
pub use nav200::NavOutcome;
pub use odometry::{MOVING_RATE_RAD_S, MOVING_SPEED_M_S};
pub use params::{MISSED_PERIODS, NodeParams};
pub use start::{Found, GAP_SHAPE_SIGMA, PoseOutcome, RESUME_WAIT_SAMPLES, Refusal, Start};
pub use state::{Node, seconds_since};
pub use summary::{LoopCounters, NodeStats};

#[cfg(doc)]
use crate::{EkfStatus, WheelIncrements};
#[cfg(doc)]
use agv_ipc_types::{LandmarkMap, PoseEstimate};
