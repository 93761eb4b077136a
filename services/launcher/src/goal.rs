//! `agv goal` and `agv cancel`: a navigation goal for a running process set, over the shared
//! memory (no broker, no fleet adapter needed).
//!
//! [`GoalWatch`] follows one goal through the planner's `Path`s and the controller's
//! `WheelCommand`s (pure, tested here); [`send_goal`] publishes a `Goal` and, asked to wait,
//! prints the progress until the controller reports it reached or the planner gives up;
//! [`cancel`] stops the vehicle where it is.
//!
//! A cancel is `GoalCommand::Cancel` on the Goal topic: the planner drops the goal in force
//! and publishes an `Empty` path, the controller goes Idle and the vehicle stops (the fleet
//! adapter stops the vehicle the same way).

use std::io::Write;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agv_ipc::{Bus, shutdown_requested};
use agv_ipc_types::{Goal, Path, PathStatus, PoseEstimate, TrackingState, WheelCommand};

use crate::{GoalProblem, LaunchError};

/// A goal's sample is readable only while its publisher lives: this long after the planner
/// answered, so that slower readers (the launcher's status) see it too.
const LINGER: Duration = Duration::from_millis(500);

fn linger(goals: &agv_ipc::Publisher<Goal>) {
    let until = Instant::now() + LINGER;
    while Instant::now() < until {
        let _ = goals.update_connections();
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// What happened to a goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// The planner made a (new) plan for it.
    Planned {
        /// The plan.
        plan_id: u32,
        /// Its length, m.
        cost_m: f64,
    },
    /// The planner has no path for it now (it goes on trying until `planner.give_up_s`).
    NoPathYet(PathStatus),
    /// The controller reports it reached, following a plan of it.
    Reached {
        /// The plan followed.
        plan_id: u32,
    },
    /// The planner gave up on it (`GoalFailed`).
    Failed,
    /// It was cancelled (the planner's `Empty` path for it).
    Cancelled,
}

/// One goal followed through the planner and the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalWatch {
    goal_id: u32,
    first_plan: Option<u32>,
    last_plan: Option<u32>,
    last_status: Option<PathStatus>,
    done: bool,
}

impl GoalWatch {
    /// Follows goal `goal_id`.
    pub fn new(goal_id: u32) -> Self {
        Self {
            goal_id,
            first_plan: None,
            last_plan: None,
            last_status: None,
            done: false,
        }
    }

    /// A `Path`: a plan of this goal, a failure to plan it, the planner giving up.
    pub fn on_path(&mut self, p: &Path) -> Option<Progress> {
        if p.goal_id != self.goal_id || self.done {
            return None;
        }
        self.first_plan.get_or_insert(p.plan_id);
        let status = p.status();
        let changed = self.last_status != status;
        self.last_status = status;
        match status {
            Some(PathStatus::Valid | PathStatus::Truncated)
                if self.last_plan != Some(p.plan_id) =>
            {
                self.last_plan = Some(p.plan_id);
                Some(Progress::Planned {
                    plan_id: p.plan_id,
                    cost_m: p.cost_m,
                })
            }
            Some(PathStatus::GoalFailed) => {
                self.done = true;
                Some(Progress::Failed)
            }
            Some(PathStatus::Empty) => {
                self.done = true;
                Some(Progress::Cancelled)
            }
            Some(s @ (PathStatus::NoPath | PathStatus::InvalidEndpoints)) if changed => {
                Some(Progress::NoPathYet(s))
            }
            _ => None,
        }
    }

    /// A `WheelCommand`: `GoalReached` on a plan of this goal.
    pub fn on_command(&mut self, c: &WheelCommand) -> Option<Progress> {
        if self.done || c.tracking() != Some(TrackingState::GoalReached) {
            return None;
        }
        // Plan ids only grow: a plan at or after this goal's first is this goal's.
        if self.first_plan.is_some_and(|p| c.plan_id >= p) {
            self.done = true;
            return Some(Progress::Reached { plan_id: c.plan_id });
        }
        None
    }
}

/// A goal id no earlier run used (the planner ignores a goal whose id it already holds):
/// from the wall clock, 0.1 s units.
pub fn fresh_goal_id() -> u32 {
    let ms = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(1, |d| d.as_millis());
    ((ms / 100) as u32).max(1)
}

/// How [`send_goal`] ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoalOutcome {
    /// Published, and the planner answered (without waiting for the end).
    Sent,
    /// Reached: where the vehicle's estimate is, and how far from the goal, m.
    Reached {
        /// Estimated x, m.
        x: f64,
        /// Estimated y, m.
        y: f64,
        /// Distance to the goal, m.
        miss_m: f64,
        /// Time from the goal to reached, s.
        after_s: f64,
    },
}

fn err(e: agv_ipc::IpcError) -> LaunchError {
    LaunchError::Ipc(e)
}

/// Publishes the goal (x, y, theta) in `domain` and waits for the planner's answer; with
/// `wait`, follows it until reached (Ok) or failed (Err), printing the progress to `out` at
/// most every second. `timeout_s` bounds the whole wait.
pub fn send_goal(
    domain: Option<&str>,
    goal: (f64, f64, f64),
    tolerance: (f64, f64),
    wait: bool,
    timeout_s: f64,
    out: &mut dyn Write,
) -> Result<GoalOutcome, LaunchError> {
    let bus = Bus::open_in("agv-goal", domain).map_err(err)?;
    let goals = bus.publisher::<Goal>().map_err(err)?;
    let paths = bus.polling_subscriber::<Path>().map_err(err)?;
    let commands = bus.polling_subscriber::<WheelCommand>().map_err(err)?;
    let poses = bus.polling_subscriber::<PoseEstimate>().map_err(err)?;
    let g = Goal {
        x: goal.0,
        y: goal.1,
        theta: goal.2,
        position_tolerance_m: tolerance.0,
        heading_tolerance_rad: tolerance.1,
        goal_id: fresh_goal_id(),
        ..Goal::default()
    };
    // Paths of earlier goals are not this one's.
    let _ = paths.latest();
    // A first sample can go out before the planner's connection is made: again until one
    // subscriber has it.
    let mut delivered = goals.publish(&g).map_err(err)? > 0;
    let _ = writeln!(
        out,
        "goal {} sent: x {:.3} m, y {:.3} m, theta {:.3} rad",
        g.goal_id, g.x, g.y, g.theta
    );
    let start = Instant::now();
    let mut watch = GoalWatch::new(g.goal_id);
    let mut planned = false;
    let mut pose: Option<PoseEstimate> = None;
    let mut last_line = Instant::now();
    loop {
        if !delivered {
            delivered = goals.publish(&g).map_err(err)? > 0;
        }
        let _ = goals.update_connections();
        if let Ok(Some(p)) = poses.latest() {
            pose = Some(*p);
        }
        let mut events = Vec::new();
        while let Ok(Some(p)) = paths.try_recv() {
            events.extend(watch.on_path(&p));
        }
        while let Ok(Some(c)) = commands.try_recv() {
            events.extend(watch.on_command(&c));
        }
        for e in events {
            match e {
                Progress::Planned { plan_id, cost_m } => {
                    planned = true;
                    let _ = writeln!(out, "planned: plan {plan_id}, {cost_m:.2} m");
                    if !wait {
                        linger(&goals);
                        return Ok(GoalOutcome::Sent);
                    }
                }
                Progress::NoPathYet(s) => {
                    planned = true;
                    let _ = writeln!(out, "no path yet ({s:?}); the planner keeps trying");
                    if !wait {
                        linger(&goals);
                        return Ok(GoalOutcome::Sent);
                    }
                }
                Progress::Reached { .. } => {
                    let after_s = start.elapsed().as_secs_f64();
                    let (x, y) = pose.map_or((f64::NAN, f64::NAN), |p| (p.x, p.y));
                    let miss_m = (x - g.x).hypot(y - g.y);
                    let _ = writeln!(
                        out,
                        "reached after {after_s:.1} s at x {x:.3} m, y {y:.3} m: {miss_m:.3} m from the goal"
                    );
                    return Ok(GoalOutcome::Reached {
                        x,
                        y,
                        miss_m,
                        after_s,
                    });
                }
                Progress::Failed => {
                    return Err(LaunchError::Goal {
                        goal_id: g.goal_id,
                        problem: GoalProblem::GaveUp,
                    });
                }
                Progress::Cancelled => {
                    return Err(LaunchError::Goal {
                        goal_id: g.goal_id,
                        problem: GoalProblem::Cancelled,
                    });
                }
            }
        }
        let elapsed = start.elapsed().as_secs_f64();
        if !planned && elapsed > 3.0 {
            return Err(LaunchError::Goal {
                goal_id: g.goal_id,
                problem: GoalProblem::NoPlanner {
                    domain: domain.unwrap_or("default").to_string(),
                },
            });
        }
        if elapsed > timeout_s {
            return Err(LaunchError::Goal {
                goal_id: g.goal_id,
                problem: GoalProblem::NotReached { timeout_s },
            });
        }
        if shutdown_requested() {
            return Err(LaunchError::Interrupted);
        }
        if wait && last_line.elapsed() >= Duration::from_secs(1) {
            last_line = Instant::now();
            if let Some(p) = pose {
                let _ = writeln!(
                    out,
                    "t = {elapsed:5.1} s  at ({:.2}, {:.2})  {:.2} m to go  v {:.2} m/s",
                    p.x,
                    p.y,
                    (p.x - g.x).hypot(p.y - g.y),
                    p.v
                );
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Stops the vehicle of `domain` where it is (the goal in force is dropped); waits until the
/// planner has answered the cancel (an `Empty` path, with the cancelled goal's id), on which
/// the controller stops. With no goal in force the planner does not answer: said so.
pub fn cancel(domain: Option<&str>, out: &mut dyn Write) -> Result<(), LaunchError> {
    let bus = Bus::open_in("agv-cancel", domain).map_err(err)?;
    let goals = bus.publisher::<Goal>().map_err(err)?;
    let paths = bus.polling_subscriber::<Path>().map_err(err)?;
    let _ = paths.latest();
    let g = Goal::cancel(fresh_goal_id());
    let mut delivered = goals.publish(&g).map_err(err)? > 0;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        if !delivered {
            delivered = goals.publish(&g).map_err(err)? > 0;
        }
        let _ = goals.update_connections();
        while let Ok(Some(p)) = paths.try_recv() {
            if p.status() == Some(PathStatus::Empty) {
                let _ = writeln!(
                    out,
                    "cancelled goal {}: the planner dropped it, the controller stops",
                    p.goal_id
                );
                linger(&goals);
                return Ok(());
            }
        }
        // Delivered and no answer: the planner had no goal to cancel.
        if delivered && start.elapsed() > Duration::from_secs(1) {
            let _ = writeln!(out, "no goal was in force: nothing to cancel");
            linger(&goals);
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err(LaunchError::NoPlannerForCancel {
        domain: domain.unwrap_or("default").to_string(),
    })
}

#[cfg(test)]
mod test {
    use super::*;

    fn path(plan_id: u32, goal_id: u32, status: PathStatus) -> Path {
        Path {
            plan_id,
            goal_id,
            status: status.code(),
            cost_m: 6.0,
            ..Path::default()
        }
    }

    fn cmd(plan_id: u32, tracking: TrackingState) -> WheelCommand {
        WheelCommand {
            plan_id,
            tracking: tracking.code(),
            ..WheelCommand::default()
        }
    }

    #[test]
    fn a_goal_is_reached_only_on_a_plan_of_its_own() {
        let mut w = GoalWatch::new(7);
        // The previous goal's path and its GoalReached are not this goal's.
        assert_eq!(w.on_path(&path(3, 6, PathStatus::Valid)), None);
        assert_eq!(w.on_command(&cmd(3, TrackingState::GoalReached)), None);
        assert_eq!(
            w.on_path(&path(4, 7, PathStatus::Valid)),
            Some(Progress::Planned {
                plan_id: 4,
                cost_m: 6.0
            })
        );
        assert_eq!(w.on_command(&cmd(4, TrackingState::Tracking)), None);
        // A replan: planned again, then reached on it.
        assert!(matches!(
            w.on_path(&path(5, 7, PathStatus::Valid)),
            Some(Progress::Planned { plan_id: 5, .. })
        ));
        assert_eq!(
            w.on_command(&cmd(5, TrackingState::GoalReached)),
            Some(Progress::Reached { plan_id: 5 })
        );
        assert_eq!(
            w.on_command(&cmd(5, TrackingState::GoalReached)),
            None,
            "once"
        );
    }

    #[test]
    fn no_path_is_reported_once_and_giving_up_ends_the_goal() {
        let mut w = GoalWatch::new(9);
        assert_eq!(
            w.on_path(&path(1, 9, PathStatus::NoPath)),
            Some(Progress::NoPathYet(PathStatus::NoPath))
        );
        assert_eq!(
            w.on_path(&path(2, 9, PathStatus::NoPath)),
            None,
            "unchanged"
        );
        assert_eq!(
            w.on_path(&path(3, 9, PathStatus::GoalFailed)),
            Some(Progress::Failed)
        );
        assert_eq!(w.on_command(&cmd(3, TrackingState::GoalReached)), None);
    }

    #[test]
    fn a_cancel_ends_the_goal() {
        let mut w = GoalWatch::new(4);
        assert!(w.on_path(&path(1, 4, PathStatus::Valid)).is_some());
        assert_eq!(
            w.on_path(&path(2, 4, PathStatus::Empty)),
            Some(Progress::Cancelled)
        );
        assert_eq!(w.on_command(&cmd(2, TrackingState::GoalReached)), None);
    }
}
