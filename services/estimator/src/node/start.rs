//! Start and restart (the module documentation's "Start and restart"): the checkpoint
//! found at the start ([`Found`]) judged ([`Refusal`]), how the node started ([`Start`]),
//! the resume at the first odometry, a start at a given pose ([`Node::on_initial_pose`])
//! and the checkpoints handed to the process to write ([`Node::checkpoint`]).

use agv_ipc_types::{InitialPose, LEFT, PoseStatus, RIGHT, WheelOdometry};
use agv_model::Pose2;
use nalgebra::Matrix3;
use tracing::{info, warn};

use crate::checkpoint::{self, Checkpoint, DecodeError, Identity};
use crate::{
    EkfNewError, EkfStatus, JUMP_MARGIN_RAD, JUMP_SPEED_FACTOR, MapLandmark, RestoreError,
    SetMapError, WheelIncrements,
};

use super::state::Mode;
use super::{Event, Node, NodeParams, PoseSource, ResumeRefusal, seconds_since};

#[cfg(doc)]
use crate::{Ekf, EkfParams};

/// Standard deviation added to the position after a restart, per metre driven in the gap
/// (the wheels give the distance and the turn, not the path's shape: a gap integrated in
/// one step is exact for a constant curvature only).
pub const GAP_SHAPE_SIGMA: f64 = 0.1;

/// After a restart, how many odometry samples with a faulted wheel are waited for before
/// the checkpoint is judged without the encoders.
pub const RESUME_WAIT_SAMPLES: u32 = 50;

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

impl Node {
    /// A node as the process starts it (see the [module](crate::node) documentation, "Start and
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

    /// At the first odometry after a start from a checkpoint: takes the checkpoint back and
    /// sets the wheels' reference so that the step that follows integrates the gap (or,
    /// without the encoders, inflates the covariance), or refuses it. A sample with a
    /// faulted wheel is waited past (up to [`RESUME_WAIT_SAMPLES`]).
    pub(super) fn resume(&mut self, o: &WheelOdometry, base: u64) {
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

    pub(super) fn start_at(&mut self, pose: Pose2, cov: Matrix3<f64>) -> Result<(), RestoreError> {
        self.ekf.reset_with(pose, cov)?;
        self.mode = Mode::Running;
        self.pending_inflation = None;
        self.integrity.clear();
        self.driven_unassociated_s = 0.0;
        self.diverged_reported = false;
        self.last_checkpoint_t = None;
        Ok(())
    }

    /// The checkpoint to write now, into `out` (see the [module](crate::node) documentation):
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
}
