//! The NAV200 rules: a fix fused as an absolute pose, or the start
//! ([`Node::on_nav_pose`], [`NavOutcome`]).

use agv_ipc_types::NavPose;
use agv_model::Pose2;

use crate::FuseError;

use super::state::Mode;
use super::{Event, Node, PoseSource};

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

impl Node {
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
