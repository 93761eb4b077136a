//! The hand-over to the shared memory: the Goal an order asks for and the InitialPose of
//! `initPosition`, each sent until it reaches a subscriber ([`Pending`], for
//! [`BUS_RETRY_S`](crate::session::BUS_RETRY_S)), and what became of it logged.

use agv_ipc::Publisher;
use agv_ipc_types::{Goal, GoalCommand, InitialPose};
use tracing::{info, warn};

use crate::session::{Delivery, Pending};

/// The Goal and InitialPose publishers with what waits for each.
#[derive(Debug)]
pub struct Handover {
    /// The planner's goals.
    pub goals: Publisher<Goal>,
    /// The estimator's initial poses.
    pub initial_poses: Publisher<InitialPose>,
    pending_goal: Pending<Goal>,
    pending_pose: Pending<InitialPose>,
    goals_published: u64,
}

impl Handover {
    /// Nothing pending yet.
    pub fn new(goals: Publisher<Goal>, initial_poses: Publisher<InitialPose>) -> Self {
        Self {
            goals,
            initial_poses,
            pending_goal: Pending::default(),
            pending_pose: Pending::default(),
            goals_published: 0,
        }
    }

    /// `goal` is to be sent from `now_s` on (it replaces one not delivered yet).
    pub fn set_goal(&mut self, goal: Goal, now_s: f64) {
        self.pending_goal.set(goal, now_s);
    }

    /// `pose` is to be sent from `now_s` on (it replaces one not delivered yet).
    pub fn set_initial_pose(&mut self, pose: InitialPose, now_s: f64) {
        self.pending_pose.set(pose, now_s);
    }

    /// Goals that reached a subscriber.
    pub fn goals_published(&self) -> u64 {
        self.goals_published
    }

    /// Publishes the pending Goal and InitialPose (one that reached no subscriber is sent
    /// again on the next call, for up to 2 s) and logs what became of each.
    pub fn flush(&mut self, now_s: f64) {
        let goals = &self.goals;
        match self.pending_goal.attempt(now_s, |g| goals.publish(g)) {
            Some((g, Delivery::Delivered(_))) => {
                self.goals_published += 1;
                info!(
                    goal_id = g.goal_id,
                    x = g.x,
                    y = g.y,
                    theta = g.theta,
                    cancel = g.command() == Some(GoalCommand::Cancel),
                    "goal published"
                );
            }
            Some((g, Delivery::GaveUp)) => warn!(
                goal_id = g.goal_id,
                "Goal reached no subscriber within 2 s: is the planner running?"
            ),
            Some((g, Delivery::Failed(e))) => warn!(%e, goal_id = g.goal_id, "Goal not published"),
            Some((_, Delivery::Retrying)) | None => {}
        }
        let poses = &self.initial_poses;
        match self.pending_pose.attempt(now_s, |p| poses.publish(p)) {
            Some((p, Delivery::Delivered(_))) => info!(
                pose_id = p.pose_id,
                x = p.x,
                y = p.y,
                theta = p.theta,
                "initPosition: InitialPose published"
            ),
            Some((p, Delivery::GaveUp)) => warn!(
                pose_id = p.pose_id,
                "InitialPose reached no subscriber within 2 s: is the estimator running?"
            ),
            Some((_, Delivery::Failed(e))) => warn!(%e, "InitialPose not published"),
            Some((_, Delivery::Retrying)) | None => {}
        }
    }
}
