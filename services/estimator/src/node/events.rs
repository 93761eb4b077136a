//! What is worth a log line: [`Event`] (each kind at most once per episode, queued in a
//! queue of [`EVENT_CAPACITY`] reserved at construction, drained by the process) and how
//! each is logged ([`Event::log`]).

use agv_model::Pose2;
use tracing::{error, info, warn};

use crate::integrity::Verdict;
use crate::{DivergenceReason, FuseError, PredictError, RestoreError, SpikeError};

use super::Node;

#[cfg(doc)]
use super::NodeStats;

/// Capacity of the event queue. Every event kind is raised at most once between two drains
/// in normal operation (at most once per episode); beyond it events are counted in
/// [`NodeStats::events_dropped`], never allocated.
pub const EVENT_CAPACITY: usize = 16;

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

impl Node {
    /// The events raised since the last drain, oldest first.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }

    pub(super) fn raise(&mut self, e: Event) {
        if self.events.len() < EVENT_CAPACITY {
            self.events.push(e);
        } else {
            self.stats.events_dropped += 1;
        }
    }

    pub(super) fn note_divergence(&mut self) {
        if !std::mem::replace(&mut self.diverged_reported, true) {
            let reason = self.ekf.divergence();
            self.raise(Event::Diverged(reason));
        }
    }
}
