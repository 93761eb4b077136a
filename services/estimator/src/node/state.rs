//! The node itself: [`Node`], what it holds and is doing (its mode), its construction and
//! accessors, the PoseEstimate it stamps and the integrity verdict it publishes. The
//! handlers of each input are in the sibling files.

use agv_ipc_types::{PoseEstimate, PoseReason, PoseStatus};
use agv_model::{DiffDrive, Twist};
use nalgebra::Matrix3;

use crate::checkpoint::{Checkpoint, Identity, OdometryMark};
use crate::integrity::{Integrity, Verdict, position_sigma};
use crate::{Ekf, EkfNewError, EkfSnapshot, MapLandmark, Observation, WheelIncrements};

use super::{EVENT_CAPACITY, Event, NodeParams, NodeStats};

/// What the node is doing with its filter.
#[derive(Debug)]
pub(super) enum Mode {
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

/// The estimator's policy around the filter: see the [module](crate::node) documentation.
#[derive(Debug)]
pub struct Node {
    pub(super) params: NodeParams,
    pub(super) ekf: Ekf,
    pub(super) wheels: WheelIncrements,
    pub(super) drive: DiffDrive,
    pub(super) observations: Vec<Observation>,
    pub(super) nav_covariance: Matrix3<f64>,
    /// The node's start, stamped on estimates made before any odometry.
    pub(super) start_ns: u64,
    /// `origin_ns` of the first odometry sample: t = 0 of the filter.
    pub(super) base_ns: Option<u64>,
    /// `origin_ns` of the last odometry sample (0: none yet).
    pub(super) last_odometry_ns: u64,
    /// The filter's time: the last odometry's, s.
    pub(super) filter_t: f64,
    /// When the first missed deadline of the current gap was handled, ns.
    pub(super) late_since_ns: Option<u64>,
    pub(super) diverged_reported: bool,
    pub(super) warned_predict: bool,
    pub(super) warned_scan: bool,
    pub(super) warned_nav: bool,
    pub(super) warned_checkpoint: bool,
    pub(super) events: Vec<Event>,
    pub(super) stats: NodeStats,
    pub(super) mode: Mode,
    pub(super) integrity: Integrity,
    /// Time the vehicle drove since the last association (or the filter's start), s.
    pub(super) driven_unassociated_s: f64,
    /// The odometry the filter's state is integrated up to.
    pub(super) mark: Option<OdometryMark>,
    pub(super) identity: Identity,
    pub(super) snapshot: EkfSnapshot,
    /// Filter time of the last checkpoint handed out.
    pub(super) last_checkpoint_t: Option<f64>,
    /// After a resume: the variances to add after the gap's prediction, and its event.
    pub(super) pending_inflation: Option<([f64; 3], Event)>,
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

    pub(super) fn pose(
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
    pub(super) fn judge_integrity(&mut self) -> Verdict {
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
}
