//! The controller process's policy as pure logic: [`Node`] takes each input sample with the
//! time it is handled at and returns the [`WheelCommand`] to publish; the binary
//! (`src/main.rs`) only wires the bus, the WaitSet and the clock to it.
//!
//! Every time is CLOCK_MONOTONIC in ns, the clock of the samples' headers
//! (`agv_ipc::clock::monotonic_ns` in the process, any number in a test).
//!
//! - **Path** ([`Node::on_path`]): a path with status `Valid` or `Truncated` is loaded
//!   ([`Controller::set_path`]: it is anchored at the next pose, at the point closest to the
//!   vehicle, keeping the reference's speed when a replan comes while moving); any other
//!   status (`Empty`, `NoPath`, `InvalidEndpoints`, or a code this build does not know)
//!   drops the path: the controller goes Idle and the vehicle stops.
//! - **PoseEstimate** ([`Node::on_pose`]): one control step ([`Controller::step`] with the
//!   pose stamped at its `origin_ns`, the odometry's SYNC time: its age is that of the whole
//!   chain) and one command carrying that `origin_ns`. A pose whose status is not
//!   `Tracking`, `DeadReckoning` or `Degraded` (`Initialising`: no odometry yet, or a
//!   restarted estimator waiting for a pose; `Lost`; `Diverged`; a code this build does not
//!   know) is not trusted: zero wheel speeds at once, state Stale, reference held
//!   ([`StepFault::PoseUntrusted`]). Nor is a pose whose position standard deviation
//!   ([`position_sigma`] of its covariance) exceeds `max_position_sigma_m`, or whose
//!   covariance is not one ([`StepFault::PoseUncertain`]). On a `Degraded` pose the
//!   reference's forward speed is capped at `degraded_speed_m_s` (with the protective
//!   field's warning limit, the lower of both). A trusted pose is stepped with its sigma
//!   ([`Controller::step_uncertain`]): the goal counts as reached only on a `Tracking` pose
//!   whose [`crate::GOAL_SIGMAS`] sigmas lie within `goal_position_tolerance_m`; until then
//!   the vehicle holds the goal under the law (state Tracking).
//! - **Tick** ([`Node::on_tick`], the process calls it when the pose deadline passed): a Stop
//!   command in state Stale when the newest pose is older than `pose_timeout_s` or there
//!   never was one (the can-driver also stops on its own after `control.command_timeout_s`).
//! - **Shutdown** ([`Node::on_shutdown`]): a last Stop command.
//! - **SafetyField** ([`Node::on_field`], can-driver's protective field): in a protective
//!   stop (or a state this build does not know) the vehicle is held: every pose gives a
//!   Stop command with zero wheel speeds in state Held ([`Controller::hold`]), the
//!   reference neither advances nor integrates anything. On the release the reference is
//!   anchored again at the vehicle and starts from rest, the wheels ramp up through the
//!   acceleration limit ([`Controller::resume`]): no step in the command. In a warning the
//!   reference's forward speed is capped at the field's limit (can-driver scales the wheels
//!   to it anyway; capped here the reference does not run away from the slowed vehicle,
//!   which would then rush to catch up when the warning ends).
//!
//! The command: mode `Run` while the state is Tracking, `Stop` when Idle, Stale or at the
//! goal; the tracking state; e1, e2, e3; v and omega; the wheel speeds in rad/s [right, left]
//! after the speed and acceleration limits; the plan id being followed.
//!
//! While stopped (Stale) nothing is integrated: the reference is held where it was and
//! restarts from rest, and the wheel speeds restart from zero through the acceleration
//! limit, when trusted poses come again.
//!
//! Nothing here allocates, locks or logs: what is worth a log line (a state change, poses
//! stopping or coming back, a path loaded or refused) is returned for the process to log.

use agv_ipc_types::{
    CommandMode, FieldState, LEFT, Path, PathStatus, PoseEstimate, PoseStatus, RIGHT, SafetyField,
    TrackingState, WheelCommand,
};
use agv_model::Pose2;
use tracing::{debug, info, warn};

use crate::controller::{Command, Controller, State, StepFault};
use crate::params::{Params, ParamsError};
use crate::reference::{LoadedPath, SetPathError};

/// Counters of what the node saw (the process logs them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// PoseEstimates handled.
    pub poses: u64,
    /// Of them, not trusted (status, covariance): stopped.
    pub untrusted_poses: u64,
    /// Paths handled.
    pub paths: u64,
    /// Of them, usable but refused by the controller.
    pub refused_paths: u64,
    /// Cycles at the goal whose pose was too uncertain to declare it.
    pub goal_uncertain: u64,
    /// Ticks that found the newest pose stale (or none): Stop commands.
    pub missed_deadlines: u64,
    /// Commands whose wheel speeds the speed limit scaled down.
    pub speed_limited: u64,
    /// Commands whose wheel speeds the acceleration limit held back.
    pub accel_limited: u64,
    /// Protective stops that held the vehicle.
    pub field_holds: u64,
    /// Poses the estimator said were Degraded: driven on at the capped speed.
    pub degraded_poses: u64,
}

/// The protective field's hold changing (worth one log line each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldChange {
    /// A protective stop: the vehicle is held.
    Held,
    /// The stop was released: the reference starts again from rest at the vehicle.
    Released,
    /// The reference's forward speed is capped at this (m/s; `None`: the cap is lifted).
    SpeedLimit(Option<f64>),
}

/// Poses stopping or coming back (worth one log line each, not one per cycle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFlow {
    /// No fresh pose within the deadline: stopped.
    Late,
    /// A pose came again after [`PoseFlow::Late`].
    Back,
}

/// What a handler returns: the command to publish and what changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// The sample to publish (the publisher stamps `seq` and `stamp_ns`; `origin_ns` is the
    /// pose's, 0 when there was no pose: the publisher then uses its own stamp).
    pub sample: WheelCommand,
    /// The controller's command behind it: state, fault, limits, reference.
    pub command: Command,
    /// The state before this command, when the command changed it (`Some(None)`: the first
    /// command).
    pub changed_from: Option<Option<State>>,
    /// Poses stopped or came back with this reply.
    pub flow: Option<PoseFlow>,
    /// The estimator's integrity changed with this pose: `Some(Some(cap))`, Degraded (the
    /// reference's speed capped at `cap` = `degraded_speed_m_s`, m/s); `Some(None)`, no
    /// longer (the cap lifted).
    pub degraded: Option<Option<f64>>,
}

/// What [`Node::on_path`] did with a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathOutcome {
    /// Loaded: followed from the next pose on.
    Loaded(LoadedPath),
    /// Usable by its status but refused by the controller: stopping (Idle).
    Refused(SetPathError),
    /// Its status says there is nothing to follow: the old path is dropped (Idle).
    Dropped,
}

impl Reply {
    /// The log lines of what changed with this reply (state, pose flow, integrity cap): info
    /// and warn lines are rare events, the step's fault is at debug. Nothing when nothing
    /// changed: call it every cycle.
    pub fn log(&self) {
        if let Some(from) = self.changed_from {
            let c = &self.command;
            info!(from = ?from, to = ?c.state, plan_id = c.plan_id, fault = ?c.fault, "controller state");
        }
        match self.flow {
            Some(PoseFlow::Late) => warn!("no fresh PoseEstimate within the deadline: stopping"),
            Some(PoseFlow::Back) => info!("PoseEstimate is back"),
            None => {}
        }
        match self.degraded {
            Some(Some(cap_m_s)) => warn!(
                cap_m_s,
                "the estimator says Degraded: reference speed capped; the goal waits for Tracking"
            ),
            Some(None) => info!("the estimator's pose is no longer Degraded: speed cap lifted"),
            None => {}
        }
        if let Some(f) = self.command.fault {
            debug!(?f, "step fault");
        }
    }
}

impl PathOutcome {
    /// The log line of what was done with path `p`.
    pub fn log(&self, p: &Path) {
        let (plan_id, status, goal_id) = (p.plan_id, p.status(), p.goal_id);
        match self {
            PathOutcome::Loaded(l) => {
                info!(plan_id, goal_id, points = l.points, ?status, "new path")
            }
            PathOutcome::Refused(e) => warn!(plan_id, %e, "path refused: stopping"),
            PathOutcome::Dropped => info!(plan_id, ?status, code = p.status, "no path: stopping"),
        }
    }
}

impl FieldChange {
    /// The log line of this change of the field `f`'s hold.
    pub fn log(&self, f: &SafetyField) {
        match self {
            FieldChange::Held => warn!(
                stops = f.protective_stops,
                reason = f.reason,
                "protective stop: holding (zero command, reference held)"
            ),
            FieldChange::Released => info!(
                held_s = f.held_s,
                "protective stop released: resuming from rest at the vehicle"
            ),
            FieldChange::SpeedLimit(Some(v)) => info!(
                limit_m_s = *v,
                "protective field warning: reference speed capped"
            ),
            FieldChange::SpeedLimit(None) => info!("reference speed cap lifted"),
        }
    }
}

/// The pose the last command was made with.
#[derive(Debug, Clone, Copy)]
struct LastPose {
    pose: Pose2,
    /// Its `origin_ns` in s since the node's epoch.
    stamp_s: f64,
    origin_ns: u64,
}

/// The controller node: the [`Controller`] plus the process's rules on its inputs.
///
/// ```
/// use agv_controller::{Node, Params, State};
/// use agv_ipc_types::{Path, PathPoint, PathStatus, PoseEstimate, PoseStatus};
///
/// let mut node = Node::new(Params::paper(), 0).unwrap();
/// let mut path = Path { plan_id: 1, status: PathStatus::Valid.code(), count: 2, ..Path::default() };
/// path.points[1] = PathPoint { x: 2.0, y: 0.0 };
/// node.on_path(0, &path);
/// let mut pose = PoseEstimate { status: PoseStatus::Tracking.code(), ..PoseEstimate::default() };
/// pose.header.origin_ns = 1_000_000;
/// assert_eq!(node.on_pose(2_000_000, &pose).command.state, State::Tracking);
/// // 60 ms without a pose (deadline 50 ms): a stop.
/// let stop = node.on_tick(61_000_000).unwrap();
/// assert_eq!((stop.command.state, stop.sample.wheel_speed_rad_s), (State::Stale, [0.0, 0.0]));
/// ```
#[derive(Debug, Clone)]
pub struct Node {
    ctl: Controller,
    epoch_ns: u64,
    last_pose: Option<LastPose>,
    state: Option<State>,
    late: bool,
    stats: NodeStats,
    /// Held by the protective field.
    held: bool,
    /// The protective field's warning speed limit, m/s.
    field_limit: Option<f64>,
    /// The last pose was Degraded.
    degraded: bool,
    /// Its change, for the next reply (see [`Reply::degraded`]).
    degraded_changed: Option<Option<f64>>,
}

impl Node {
    /// A node with no path and no pose; `epoch_ns` is the zero of the controller's clock (the
    /// process's start). Allocates the controller's path buffers once.
    pub fn new(params: Params, epoch_ns: u64) -> Result<Self, ParamsError> {
        Ok(Self {
            ctl: Controller::new(params)?,
            epoch_ns,
            last_pose: None,
            state: None,
            late: false,
            stats: NodeStats::default(),
            held: false,
            field_limit: None,
            degraded: false,
            degraded_changed: None,
        })
    }

    /// True while the protective field holds the vehicle.
    pub fn held(&self) -> bool {
        self.held
    }

    /// can-driver's protective field state at `now_ns` (see the module's rules). No command:
    /// the next pose is stepped (or held) with it. Returns what changed.
    pub fn on_field(&mut self, _now_ns: u64, f: &SafetyField) -> Option<FieldChange> {
        let hold = f.holds();
        let limit = match f.state() {
            Some(FieldState::Warning) if f.speed_limit_m_s >= 0.0 => Some(f.speed_limit_m_s),
            _ => None,
        };
        let limit_changed = limit != self.field_limit;
        if limit_changed {
            self.field_limit = limit;
            self.apply_speed_limit();
        }
        if hold != self.held {
            self.held = hold;
            if hold {
                self.stats.field_holds += 1;
                return Some(FieldChange::Held);
            }
            self.ctl.resume();
            return Some(FieldChange::Released);
        }
        (limit_changed && !hold).then_some(FieldChange::SpeedLimit(limit))
    }

    /// The reference's speed cap: the field's warning limit and, on a Degraded pose,
    /// `degraded_speed_m_s`, the lower of both.
    fn apply_speed_limit(&mut self) {
        let degraded = self
            .degraded
            .then_some(self.ctl.params().degraded_speed_m_s);
        let limit = match (self.field_limit, degraded) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self.ctl.set_speed_limit(limit);
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctl
    }

    /// The counters.
    pub fn stats(&self) -> &NodeStats {
        &self.stats
    }

    /// `ns` in s since the epoch (negative before it).
    fn seconds(&self, ns: u64) -> f64 {
        (ns.wrapping_sub(self.epoch_ns) as i64) as f64 * 1e-9
    }

    /// A path at `now_ns`: loaded, refused or dropped (see the module's rules). No command:
    /// the next pose is stepped with it.
    pub fn on_path(&mut self, now_ns: u64, p: &Path) -> PathOutcome {
        self.stats.paths += 1;
        let now_s = self.seconds(now_ns);
        let usable = matches!(p.status(), Some(PathStatus::Valid | PathStatus::Truncated));
        if !usable {
            // Loaded as an empty path: the controller keeps the plan id, drops the old path
            // and goes Idle.
            let _ = self
                .ctl
                .set_path(core::iter::empty(), p.goal_theta, p.plan_id, now_s);
            return PathOutcome::Dropped;
        }
        let points = p.points().iter().map(|q| (q.x, q.y));
        match self.ctl.set_path(points, p.goal_theta, p.plan_id, now_s) {
            Ok(l) => PathOutcome::Loaded(l),
            Err(e) => {
                self.stats.refused_paths += 1;
                PathOutcome::Refused(e)
            }
        }
    }

    /// A pose at `now_ns`: one control step, one command (see the module's rules).
    pub fn on_pose(&mut self, now_ns: u64, p: &PoseEstimate) -> Reply {
        self.stats.poses += 1;
        let now_s = self.seconds(now_ns);
        let pose = Pose2 {
            x: p.x,
            y: p.y,
            theta: p.theta,
        };
        let origin_ns = p.header.origin_ns;
        let stamp_s = self.seconds(origin_ns);
        self.last_pose = Some(LastPose {
            pose,
            stamp_s,
            origin_ns,
        });
        let flow = if core::mem::take(&mut self.late) {
            Some(PoseFlow::Back)
        } else {
            None
        };
        let status = p.status();
        let trusted = matches!(
            status,
            Some(PoseStatus::Tracking | PoseStatus::DeadReckoning | PoseStatus::Degraded)
        );
        let degraded = status == Some(PoseStatus::Degraded);
        self.stats.degraded_poses += u64::from(degraded);
        if degraded != self.degraded {
            self.degraded = degraded;
            self.degraded_changed = Some(degraded.then_some(self.ctl.params().degraded_speed_m_s));
            self.apply_speed_limit();
        }
        let sigma_m = position_sigma(&p.covariance);
        let cmd = if !trusted {
            self.stats.untrusted_poses += 1;
            self.ctl
                .halt(now_s, StepFault::PoseUntrusted { status: p.status })
        } else if sigma_m.is_nan() || sigma_m > self.ctl.params().max_position_sigma_m {
            // A NaN sigma: a covariance that is not one.
            self.stats.untrusted_poses += 1;
            let sigma_m = if sigma_m.is_nan() {
                f64::INFINITY
            } else {
                sigma_m
            };
            self.ctl.halt(now_s, StepFault::PoseUncertain { sigma_m })
        } else if self.held {
            self.ctl.hold(now_s)
        } else {
            // Only a healthy (Tracking) pose may declare the goal: any other is stepped as
            // if its uncertainty were unbounded, holding the goal under the law.
            let goal_sigma_m = if status == Some(PoseStatus::Tracking) {
                sigma_m
            } else {
                f64::INFINITY
            };
            let cmd = self.ctl.step_uncertain(now_s, pose, stamp_s, goal_sigma_m);
            self.stats.goal_uncertain += u64::from(cmd.goal_uncertain);
            cmd
        };
        self.reply(cmd, origin_ns, flow)
    }

    /// A tick at `now_ns` (the process ticks when the pose deadline passed without a pose):
    /// a Stop command in state Stale when the newest pose is older than `pose_timeout_s`
    /// (by its `origin_ns`) or there never was one; `None` while the newest pose is fresh.
    pub fn on_tick(&mut self, now_ns: u64) -> Option<Reply> {
        let now_s = self.seconds(now_ns);
        let timeout = self.ctl.params().pose_timeout_s;
        let cmd = match self.last_pose {
            Some(last) if now_s - last.stamp_s > timeout => {
                // The step finds the pose stale and stops (reference held).
                (
                    self.ctl.step(now_s, last.pose, last.stamp_s),
                    last.origin_ns,
                )
            }
            Some(_) => return None,
            // Never a pose: nothing to step with; the controller is untouched (Idle).
            None => (self.idle_stop(), 0),
        };
        self.stats.missed_deadlines += 1;
        let flow = if self.late {
            None
        } else {
            self.late = true;
            Some(PoseFlow::Late)
        };
        Some(self.reply(cmd.0, cmd.1, flow))
    }

    /// The last command before the process ends: Stop, state Stale, so the drives do not
    /// wait for can-driver's command timeout.
    pub fn on_shutdown(&mut self) -> Reply {
        let origin_ns = self.last_pose.map_or(0, |l| l.origin_ns);
        let cmd = self.idle_stop();
        self.reply(cmd, origin_ns, None)
    }

    fn idle_stop(&self) -> Command {
        Command {
            state: State::Stale,
            plan_id: self.ctl.plan_id(),
            ..Command::default()
        }
    }

    fn reply(&mut self, cmd: Command, origin_ns: u64, flow: Option<PoseFlow>) -> Reply {
        let changed_from = if self.state == Some(cmd.state) {
            None
        } else {
            Some(self.state.replace(cmd.state))
        };
        self.stats.speed_limited += u64::from(cmd.speed_limited);
        self.stats.accel_limited += u64::from(cmd.accel_limited);
        Reply {
            sample: wheel_command(&cmd, origin_ns),
            command: cmd,
            changed_from,
            flow,
            degraded: self.degraded_changed.take(),
        }
    }
}

/// The position standard deviation of a pose covariance (x, y, theta, row-major), m: the
/// square root of the largest eigenvalue of its x-y block (the semi-major axis of the
/// 1-sigma ellipse), the off-diagonal taken as the mean of both. NaN when the block is not a
/// covariance (a non-finite entry, a negative variance).
///
/// ```
/// let cov = [0.0004, 0.0, 0.0, 0.0, 0.0001, 0.0, 0.0, 0.0, 0.01];
/// assert!((agv_controller::position_sigma(&cov) - 0.02).abs() < 1e-12);
/// ```
pub fn position_sigma(covariance: &[f64; 9]) -> f64 {
    let (a, c) = (covariance[0], covariance[4]);
    let b = 0.5 * (covariance[1] + covariance[3]);
    if !(a.is_finite() && b.is_finite() && c.is_finite()) || a < 0.0 || c < 0.0 {
        return f64::NAN;
    }
    let (mean, half_diff) = (0.5 * (a + c), 0.5 * (a - c));
    (mean + half_diff.hypot(b)).sqrt()
}

/// The [`TrackingState`] of a [`State`] (the same five states).
pub fn tracking_state(s: State) -> TrackingState {
    match s {
        State::Idle => TrackingState::Idle,
        State::Tracking => TrackingState::Tracking,
        State::GoalReached => TrackingState::GoalReached,
        State::Stale => TrackingState::Stale,
        State::Held => TrackingState::Held,
    }
}

/// The sample for a command: mode `Run` only while Tracking.
fn wheel_command(cmd: &Command, origin_ns: u64) -> WheelCommand {
    let mode = if cmd.state == State::Tracking {
        CommandMode::Run
    } else {
        CommandMode::Stop
    };
    let mut c = WheelCommand {
        v: cmd.v,
        omega: cmd.omega,
        e1: cmd.e1,
        e2: cmd.e2,
        e3: cmd.e3,
        plan_id: cmd.plan_id,
        mode: mode.code(),
        tracking: tracking_state(cmd.state).code(),
        ..WheelCommand::default()
    };
    c.header.origin_ns = origin_ns;
    c.wheel_speed_rad_s[RIGHT] = cmd.wheels.right;
    c.wheel_speed_rad_s[LEFT] = cmd.wheels.left;
    c
}
