//! The controller: one lifecycle (`new`, `set_path`, `step`) around the reference generator
//! and the tracking law (Fig. 8 of the paper: reference -> error -> law -> wheel speeds).

use agv_model::{Pose2, Wheels, wrap_angle};

use crate::law::{
    control_law, limit_wheel_acceleration, limit_wheel_speeds, lyapunov, tracking_error,
};
use crate::params::{Params, ParamsError};
use crate::reference::{LoadedPath, ReferencePath, ReferenceSample, SetPathError};

/// What the controller is doing (carried in every [`Command`]; the same five states as
/// `agv_ipc_types::TrackingState`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum State {
    /// No path: zero wheel speeds (reached through the acceleration limit).
    #[default]
    Idle,
    /// Following the path.
    Tracking,
    /// At the goal within both tolerances: zero wheel speeds (through the acceleration
    /// limit), until the next path.
    GoalReached,
    /// The pose (or the path, or the clock) cannot be trusted: zero wheel speeds at once.
    Stale,
    /// The protective field holds the vehicle ([`Controller::hold`]): zero wheel speeds at
    /// once, the reference held; on the release ([`Controller::resume`]) the reference starts
    /// again from rest at the vehicle.
    Held,
}

/// Something [`Controller::step`] noticed about its inputs. The step still returns a safe
/// [`Command`]; the variants that say "stopped" make it a zero command in [`State::Stale`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepFault {
    /// `now_s` is NaN or infinite: stopped (the previous time is kept).
    NonFiniteTime,
    /// The pose has a NaN or infinite component: stopped.
    NonFinitePose,
    /// The pose's stamp is NaN or infinite: stopped.
    NonFinitePoseStamp,
    /// The pose is older than `pose_timeout_s` (or stamped more than that in the future,
    /// which means two clocks disagree): stopped.
    PoseStale {
        /// `now_s - pose_stamp_s`, s.
        age_s: f64,
    },
    /// The path is older than `path_timeout_s` (or stamped more than that in the future):
    /// stopped.
    PathStale {
        /// `now_s - path stamp`, s.
        age_s: f64,
    },
    /// `now_s` did not advance since the previous step: the reference did not move and the
    /// wheel speeds were held (the acceleration limit allows no change in zero time).
    TimeNotAdvancing {
        /// `now_s - previous now_s`, s (<= 0).
        dt_s: f64,
    },
    /// More than `pose_timeout_s` since the previous step: the step was clamped to it.
    TimeGap {
        /// `now_s - previous now_s`, s.
        dt_s: f64,
    },
    /// The law produced a non-finite wheel speed (only possible with parameters that
    /// [`Params::validate`] refuses): stopped.
    NonFiniteCommand,
    /// The pose's position standard deviation (from its covariance) exceeds
    /// `max_position_sigma_m`: stopped by [`Controller::halt`].
    PoseUncertain {
        /// The standard deviation, m; infinite when the covariance is not one (a non-finite
        /// entry, a negative variance).
        sigma_m: f64,
    },
    /// The pose's source does not vouch for it (the estimator's status is not one a vehicle
    /// may move on): stopped by [`Controller::halt`].
    PoseUntrusted {
        /// The `agv_ipc_types::PoseStatus` code of the pose.
        status: u8,
    },
}

/// The output of one control cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Wheel angular velocities to command, rad/s (right, left), after the wheel-speed and
    /// acceleration limits.
    pub wheels: Wheels,
    /// Forward velocity V_A these wheel speeds give (eq. 3), m/s.
    pub v: f64,
    /// Angular velocity omega_A these wheel speeds give (eq. 3), rad/s.
    pub omega: f64,
    /// Tracking error e1 (along the vehicle's heading), m, eq. (36); 0 when Idle or Stale.
    pub e1: f64,
    /// Tracking error e2 (to the vehicle's left), m, eq. (36); 0 when Idle or Stale.
    pub e2: f64,
    /// Tracking error e3 (heading), rad, eq. (36); 0 when Idle or Stale.
    pub e3: f64,
    /// The Lyapunov function of eq. (38) for these errors; 0 when Idle or Stale.
    pub lyapunov: f64,
    /// The reference of this cycle (all zero when there is none).
    pub reference: ReferenceSample,
    /// State of the controller.
    pub state: State,
    /// Plan id given with the last [`Controller::set_path`].
    pub plan_id: u32,
    /// The vehicle is at the goal within both tolerances and the reference has finished,
    /// but the pose is too uncertain to say so ([`GOAL_SIGMAS`] position standard deviations
    /// exceed `goal_position_tolerance_m`): the goal is not declared, tracking goes on.
    pub goal_uncertain: bool,
    /// The wheel-speed limit scaled the law's wheel speeds down.
    pub speed_limited: bool,
    /// The acceleration limit held the wheel speeds back.
    pub accel_limited: bool,
    /// What was wrong with the inputs, if anything.
    pub fault: Option<StepFault>,
}

/// The goal counts as reached only when this many position standard deviations of the pose
/// lie within `goal_position_tolerance_m` (2: about 86 % of a 2-D normal's mass for a
/// circular covariance, more for an elongated one).
pub const GOAL_SIGMAS: f64 = 2.0;

/// The trajectory tracking controller.
///
/// ```
/// use agv_controller::{Controller, Params, State};
/// use agv_model::Pose2;
///
/// let mut c = Controller::new(Params::paper()).unwrap();
/// c.set_path([(0.0, 0.0), (2.0, 0.0)], 0.0, 1, 0.0).unwrap();
/// let cmd = c.step(0.0, Pose2::default(), 0.0);
/// assert_eq!(cmd.state, State::Tracking);
/// // A pose older than its deadline stops the vehicle.
/// let cmd = c.step(0.2, Pose2::default(), 0.0);
/// assert_eq!((cmd.state, cmd.wheels.right, cmd.wheels.left), (State::Stale, 0.0, 0.0));
/// ```
#[derive(Debug, Clone)]
pub struct Controller {
    params: Params,
    reference: ReferencePath,
    plan_id: u32,
    path_stamp_s: f64,
    carry_speed: f64,
    goal_reached: bool,
    state: State,
    last_now_s: Option<f64>,
    last_wheels: Wheels,
}

impl Controller {
    /// A controller with no path ([`State::Idle`]). Allocates the path buffers once
    /// (capacity [`crate::PATH_CAPACITY`] points); nothing allocates afterwards.
    pub fn new(params: Params) -> Result<Self, ParamsError> {
        params.validate()?;
        Ok(Self {
            params,
            reference: ReferencePath::new(&params),
            plan_id: 0,
            path_stamp_s: 0.0,
            carry_speed: 0.0,
            goal_reached: false,
            state: State::Idle,
            last_now_s: None,
            last_wheels: Wheels::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The state after the last step.
    pub fn state(&self) -> State {
        self.state
    }

    /// The plan id given with the last [`set_path`](Self::set_path).
    pub fn plan_id(&self) -> u32 {
        self.plan_id
    }

    /// The current reference, `None` before the path is anchored.
    pub fn reference(&self) -> Option<ReferenceSample> {
        self.reference.sample()
    }

    /// Takes a new path: points from the vehicle to the goal (x, y in m, world frame), the
    /// heading to reach at the last point (rad), the planner's plan id and the path's stamp
    /// (s, same clock as [`step`](Self::step)'s `now_s`).
    ///
    /// The points are copied into the preallocated buffer (consecutive duplicates and the
    /// inner points of straight runs dropped);
    /// the path is anchored at the next step, at the point closest to the vehicle then (see
    /// [`mod@crate::reference`]). A replan while moving keeps the reference's current speed.
    ///
    /// On error the previous path is dropped too and the controller goes [`State::Idle`]
    /// (stopping through the acceleration limit): a plan it cannot follow must not leave it
    /// following the old one.
    pub fn set_path(
        &mut self,
        points: impl IntoIterator<Item = (f64, f64)>,
        goal_heading: f64,
        plan_id: u32,
        stamp_s: f64,
    ) -> Result<LoadedPath, SetPathError> {
        self.carry_speed = match (self.state, self.reference.sample()) {
            (State::Tracking, Some(r)) => r.v,
            _ => 0.0,
        };
        self.goal_reached = false;
        self.plan_id = plan_id;
        if !stamp_s.is_finite() {
            self.reference.clear();
            return Err(SetPathError::NonFiniteStamp);
        }
        self.path_stamp_s = stamp_s;
        self.reference.load(points, goal_heading)
    }

    /// Drops the path: the controller goes [`State::Idle`] and stops through the
    /// acceleration limit.
    pub fn clear_path(&mut self) {
        self.reference.clear();
        self.goal_reached = false;
    }

    /// One control cycle at time `now_s` (s, monotonic) for the vehicle at `pose`, estimated
    /// at `pose_stamp_s` (same clock).
    ///
    /// 1. The time step is `now_s` minus the previous step's (`nominal_period_s` for the
    ///    first); a step that does not advance holds everything, a gap longer than
    ///    `pose_timeout_s` is clamped to it.
    /// 2. A non-finite or stale pose (older than `pose_timeout_s`), or a stale path, gives
    ///    zero wheel speeds *at once*, not through the acceleration limit: the pose the
    ///    controller would ramp down with cannot be trusted, and the drives' own stop
    ///    deceleration does the ramp (can-driver: CommandMode::Stop). The reference is held
    ///    and restarts from rest when the pose is fresh again.
    /// 3. A new path is anchored; otherwise the reference advances by the time step.
    /// 4. Error (eq. 36), law (eq. 40) with (V_r, omega_r) averaged over the coming period
    ///    ([`ReferencePath::feedforward`]), wheel speeds by the true inverse of eq. (3)
    ///    ([`agv_model::DiffDrive::wheel_speeds`], not eq. (41) as printed), wheel-speed
    ///    limit (both wheels scaled together), acceleration limit.
    /// 5. The goal is reached when the reference has finished (it is at the last point, at
    ///    the goal heading after its final turn in place, at rest) and the vehicle is within
    ///    `goal_position_tolerance_m` of the last point and `goal_heading_tolerance_rad` of
    ///    the goal heading; then the wheels ramp to zero through the acceleration limit and
    ///    the state stays [`State::GoalReached`] until the next path. If the reference has
    ///    finished but the vehicle is off the goal sideways (|e2| above half the position
    ///    tolerance), which eq. (40) cannot correct with V_r = 0, the reference restarts as
    ///    a final approach ([`ReferencePath::approach`]: turn to face the goal, straight
    ///    line, turn to the goal heading). Along-track and heading errors are left to the
    ///    law (V = k1 e1, omega = k3 sin e3 at V_r = 0), which removes them.
    ///
    /// Never panics; every number in the command is finite.
    pub fn step(&mut self, now_s: f64, pose: Pose2, pose_stamp_s: f64) -> Command {
        self.step_uncertain(now_s, pose, pose_stamp_s, 0.0)
    }

    /// [`step`](Self::step) for a pose known only to `position_sigma_m` (its position
    /// standard deviation, m): the goal (point 5 of `step`) is reached only when, besides,
    /// [`GOAL_SIGMAS`]` * position_sigma_m <= goal_position_tolerance_m`; otherwise
    /// [`Command::goal_uncertain`] says it would have been. A NaN sigma never reaches the
    /// goal. (`step` is this with sigma 0: an exact pose.)
    pub fn step_uncertain(
        &mut self,
        now_s: f64,
        pose: Pose2,
        pose_stamp_s: f64,
        position_sigma_m: f64,
    ) -> Command {
        if !now_s.is_finite() {
            return self.stop(StepFault::NonFiniteTime);
        }
        let p = &self.params;
        let (dt, notice) = match self.last_now_s {
            None => (p.nominal_period_s, None),
            Some(prev) => {
                // Both times are finite, so dt is not NaN (it may overflow to +-inf).
                let dt = now_s - prev;
                if dt <= 0.0 {
                    (0.0, Some(StepFault::TimeNotAdvancing { dt_s: dt }))
                } else if dt > p.pose_timeout_s {
                    (p.pose_timeout_s, Some(StepFault::TimeGap { dt_s: dt }))
                } else {
                    (dt, None)
                }
            }
        };
        self.last_now_s = Some(now_s);
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return self.stop(StepFault::NonFinitePose);
        }
        if !pose_stamp_s.is_finite() {
            return self.stop(StepFault::NonFinitePoseStamp);
        }
        let age_s = now_s - pose_stamp_s;
        // Both stamps are finite: age_s is not NaN.
        if age_s.abs() > p.pose_timeout_s {
            return self.stop(StepFault::PoseStale { age_s });
        }
        if !self.reference.is_loaded() {
            self.goal_reached = false;
            return self.ramp_down(State::Idle, dt, None, notice);
        }
        if let Some(timeout) = p.path_timeout_s {
            let age_s = now_s - self.path_stamp_s;
            if age_s.abs() > timeout {
                return self.stop(StepFault::PathStale { age_s });
            }
        }
        if !self.reference.is_anchored() {
            self.reference.anchor(pose, self.carry_speed);
        } else if !self.goal_reached {
            self.reference.advance(dt);
        }
        let Some(mut r) = self.reference.sample() else {
            // Anchoring only fails on a non-finite pose, refused above.
            return self.stop(StepFault::NonFinitePose);
        };
        let mut e = tracking_error(r.pose, pose);
        let mut goal_uncertain = false;
        if !self.goal_reached
            && r.finished
            && let Some((gx, gy)) = self.reference.end_point()
        {
            let p = &self.params;
            let position_error = (pose.x - gx).hypot(pose.y - gy);
            let heading_error = wrap_angle(self.reference.goal_heading() - pose.theta).abs();
            let at_goal = position_error <= p.goal_position_tolerance_m
                && heading_error <= p.goal_heading_tolerance_rad;
            let certain = GOAL_SIGMAS * position_sigma_m <= p.goal_position_tolerance_m;
            self.goal_reached = at_goal && certain;
            goal_uncertain = at_goal && !certain;
            if !self.goal_reached
                && position_error > p.goal_position_tolerance_m
                && e.e2.abs() > p.goal_position_tolerance_m / 2.0
                && self.reference.approach(pose)
                && let Some(again) = self.reference.sample()
            {
                // A lateral error the law cannot remove at V_r = 0: approach the goal again.
                r = again;
                e = tracking_error(r.pose, pose);
            }
        }
        let tracked = Tracked {
            e: [e.e1, e.e2, e.e3],
            lyapunov: lyapunov(e, self.params.gains.k2),
            reference: r,
        };
        if self.goal_reached {
            return self.ramp_down(State::GoalReached, dt, Some(tracked), notice);
        }
        // The reference twist averaged over the coming period (the exact feed-forward for
        // a command held over it), predicting the next period from this one.
        let horizon = if dt > 0.0 {
            dt
        } else {
            self.params.nominal_period_s
        };
        let ff = self.reference.feedforward(horizon).unwrap_or_default();
        let twist = control_law(e, ff.v, ff.omega, self.params.gains);
        let desired = self.params.drive.wheel_speeds(twist);
        let mut cmd = self.limited(desired, State::Tracking, dt, Some(tracked), notice);
        cmd.goal_uncertain = goal_uncertain && cmd.state == State::Tracking;
        cmd
    }

    /// Stops at `now_s` for a reason found outside the controller (an untrusted pose): zero
    /// wheel speeds at once, [`State::Stale`], the reference held, exactly as a stale pose
    /// in [`step`](Self::step) does; the next step's time step counts from `now_s` (when
    /// finite).
    pub fn halt(&mut self, now_s: f64, fault: StepFault) -> Command {
        if now_s.is_finite() {
            self.last_now_s = Some(now_s);
        }
        self.stop(fault)
    }

    /// Held at `now_s` by the protective field (can-driver already sends target 0): zero
    /// wheel speeds at once, [`State::Held`], the reference held where it is and not
    /// advanced, nothing integrated; the next step's time step counts from `now_s` (when
    /// finite). At the goal the goal stays reached.
    pub fn hold(&mut self, now_s: f64) -> Command {
        if now_s.is_finite() {
            self.last_now_s = Some(now_s);
        }
        self.last_wheels = Wheels::default();
        self.reference.hold();
        self.state = State::Held;
        Command {
            state: State::Held,
            plan_id: self.plan_id,
            ..Command::default()
        }
    }

    /// The protective field released the vehicle: the next step anchors the reference
    /// again at the point of the path closest to the vehicle, from rest (the vehicle braked
    /// past where the reference was held: resuming from there would back it up), and the
    /// wheel speeds ramp up from zero through the acceleration limit: no step in the
    /// command. Nothing to do at the goal or without a path.
    pub fn resume(&mut self) {
        if self.reference.is_loaded() && !self.goal_reached {
            self.reference.unanchor();
            self.carry_speed = 0.0;
        }
    }

    /// Caps the reference's forward speed (the protective field's warning limit, m/s;
    /// `None`: the configured speed). The wheel speeds follow through the acceleration
    /// limit.
    pub fn set_speed_limit(&mut self, limit_m_s: Option<f64>) {
        self.reference.set_speed_cap(limit_m_s);
    }

    /// Zero command at once: [`State::Stale`].
    fn stop(&mut self, fault: StepFault) -> Command {
        self.last_wheels = Wheels::default();
        self.reference.hold();
        self.state = State::Stale;
        Command {
            state: State::Stale,
            plan_id: self.plan_id,
            fault: Some(fault),
            ..Command::default()
        }
    }

    fn ramp_down(
        &mut self,
        state: State,
        dt: f64,
        tracked: Option<Tracked>,
        notice: Option<StepFault>,
    ) -> Command {
        self.limited(Wheels::default(), state, dt, tracked, notice)
    }

    fn limited(
        &mut self,
        desired: Wheels,
        state: State,
        dt: f64,
        tracked: Option<Tracked>,
        notice: Option<StepFault>,
    ) -> Command {
        let p = &self.params;
        let (w, speed_limited) = limit_wheel_speeds(desired, p.max_wheel_speed_rad_s);
        let (w, accel_limited) =
            limit_wheel_acceleration(self.last_wheels, w, p.max_wheel_accel_rad_s2, dt);
        let twist = p.drive.twist(w);
        let tracked = tracked.unwrap_or_default();
        let finite = [w.right, w.left, twist.v, twist.omega, tracked.lyapunov]
            .iter()
            .chain(&tracked.e)
            .all(|x| x.is_finite());
        if !finite {
            return self.stop(StepFault::NonFiniteCommand);
        }
        self.last_wheels = w;
        self.state = state;
        Command {
            wheels: w,
            v: twist.v,
            omega: twist.omega,
            e1: tracked.e[0],
            e2: tracked.e[1],
            e3: tracked.e[2],
            lyapunov: tracked.lyapunov,
            reference: tracked.reference,
            state,
            plan_id: self.plan_id,
            goal_uncertain: false,
            speed_limited,
            accel_limited,
            fault: notice,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Tracked {
    e: [f64; 3],
    lyapunov: f64,
    reference: ReferenceSample,
}
