//! The odometry rules: the prediction from each WheelOdometry sample ([`Node::on_odometry`])
//! and the missed odometry deadline ([`Node::on_missed_odometry`]).

use agv_ipc_types::{LEFT, PoseEstimate, PoseReason, PoseStatus, RIGHT, WheelOdometry};
use agv_model::Twist;

use crate::checkpoint::OdometryMark;
use crate::integrity::position_sigma;
use crate::{EkfStatus, PredictError};

use super::state::Mode;
use super::{Event, Node, seconds_since};

#[cfg(doc)]
use super::NodeParams;

/// Faster than this the vehicle is driving (for `estimator.lost_after_s`), m/s.
pub const MOVING_SPEED_M_S: f64 = 0.01;

/// Or turning faster than this, rad/s.
pub const MOVING_RATE_RAD_S: f64 = 0.02;

impl Node {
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
}
