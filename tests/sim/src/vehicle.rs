//! The true vehicle: two wheel drives with motor lag and acceleration limit, wheel slip,
//! encoders, the pose integrated at a fine step, and the collision check of its footprint.
//!
//! # The drives
//!
//! Each drive holds a target wheel speed (rad/s, positive: the wheel rolls the vehicle
//! forward; the mounting inversion of a real drive belongs to the CiA 402 emulation). Its
//! motor follows the target through a first-order lag with time constant tau, its
//! acceleration clamped to the limit a:
//!
//! ```text
//! d(omega)/dt = clamp((target - omega) / tau, -a, a)
//! ```
//!
//! which is integrated exactly over each step (a linear ramp while the lag asks for more than
//! a, then the exponential): `omega(t) = target + (omega0 - target) exp(-t / tau)` when the
//! limit is not reached. A target is clamped to +-`max_speed_rad_s`. A drive that receives no
//! new target for longer than `command_timeout_s` sets its target to 0 on its own (and
//! reports [`Drive::timed_out`] until the next target); a disabled drive also brakes to 0
//! under its lag and limit (it does not coast). Drives are enabled when created; the CiA 402
//! emulation disables them until its state machine reaches "operation enabled".
//!
//! # Slip
//!
//! A wheel's ground speed is (1 - s) times its rim speed r * omega, with s the floor's slip
//! ([`agv_world::world::Slip::at`]) at the wheel's contact point (the reference point +- b along
//! the vehicle's left axis) at the start of each fine step. With slip on, the encoders (which
//! count rotation) report more travel than the ground saw.
//!
//! # Encoders
//!
//! A drive's encoder counts the wheel's accumulated rotation (not its ground travel),
//! quantised (floor) to `counts_per_rev * gear_ratio` counts per wheel revolution, as an
//! `i32` that wraps on overflow like a real drive's position actual value (0x6064). Integrate
//! the counts with `new.wrapping_sub(old)`.
//!
//! # Pose
//!
//! [`Vehicle::step`] advances time by `dt`, in equal fine steps of at most `sim.step_s`: each
//! moves the drives, then the pose along the exact arc of eq. (2) (agv-model's
//! [`integrate_twist`]) for the mean ground twist of the step.
//!
//! # Collisions
//!
//! [`clearance`] is the distance from the footprint rectangle (agv-model's
//! [`Footprint::corners`](agv_model::Footprint::corners)) to the nearest wall, obstacle
//! (known or unknown) or pole, in the true geometry; 0 when they touch or overlap.
//! Reflectors do not count (they are tape on a wall or a post). The vehicle is not stopped by
//! a collision (there is no contact physics): [`Vehicle::in_collision`] and
//! [`Vehicle::collided`] report it, and [`Vehicle::min_clearance`] keeps the smallest
//! clearance seen. The clearance is computed exactly after every fine step on which it can be
//! below [`Vehicle::EXACT_CLEARANCE_M`]: after an exact value `c`, no point of the footprint
//! can have moved more than `|dp| + R |dtheta|` per step (R the footprint's circumradius about
//! the reference point), so while `c` minus that motion stays above the threshold the
//! (expensive) test is skipped. Collisions are therefore never missed, and the minimum
//! clearance is exact whenever it is below the threshold. This assumes the world's objects
//! stay where they are: after moving one, call [`Vehicle::teleport`] with the current pose
//! to compute the clearance afresh. Walkers (`[[walker]]`) move by themselves: the distance to
//! them ([`walker_clearance`](agv_world::walker_clearance), at the end of the fine step's
//! time) is computed after every fine step when the world has any, and counts in the
//! collision and the minimum clearance like the still objects.

use agv_model::{DiffDrive, Footprint, Pose2, Twist, Wheels, integrate_twist};
use agv_world::geometry::Vec2;
use agv_world::world::{DriveParams, SimParams, World};

/// The footprint's clearance, agv-world's: re-exported beside the collision check that uses it.
pub use agv_world::clearance::clearance;

/// Which wheel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The right wheel.
    Right,
    /// The left wheel.
    Left,
}

/// Encoder positions of the two drives, counts (wrapping `i32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncoderCounts {
    /// Right drive.
    pub right: i32,
    /// Left drive.
    pub left: i32,
}

/// Why [`Vehicle::step`] refused a duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// The duration is negative, NaN or infinite.
    InvalidDuration {
        /// The duration given, s.
        dt: f64,
    },
    /// The duration is longer than one call may integrate ([`Vehicle::MAX_STEP_S`]).
    TooLong {
        /// The duration given, s.
        dt: f64,
    },
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::InvalidDuration { dt } => {
                write!(f, "step duration must be a finite number >= 0 (got {dt})")
            }
            StepError::TooLong { dt } => write!(
                f,
                "step duration must be at most {} s (got {dt})",
                Vehicle::MAX_STEP_S
            ),
        }
    }
}

impl std::error::Error for StepError {}

/// Advances `d(omega)/dt = clamp((target - omega) / tau, -a, a)` exactly over `h` seconds from
/// `w0`; returns the speed at the end and the angle turned (the integral of omega).
fn motor_step(w0: f64, target: f64, tau: f64, a: f64, h: f64) -> (f64, f64) {
    let e = target - w0;
    if e == 0.0 || h <= 0.0 {
        return (w0, w0 * h.max(0.0));
    }
    let s = e.signum();
    // The error below which the lag, not the limit, sets the acceleration.
    let e_lag = if tau > 0.0 { a * tau } else { 0.0 };
    let mut w = w0;
    let mut angle = 0.0;
    let mut left = h;
    if e.abs() > e_lag {
        // Ramp at the limit until the error is e_lag.
        let t_ramp = (e.abs() - e_lag) / a;
        if left <= t_ramp {
            return (w0 + s * a * left, w0 * left + s * a * left * left / 2.0);
        }
        angle += w0 * t_ramp + s * a * t_ramp * t_ramp / 2.0;
        w = target - s * e_lag;
        left -= t_ramp;
    }
    if tau > 0.0 {
        let e1 = target - w;
        let decay = (-left / tau).exp();
        angle += target * left - e1 * tau * (-(-left / tau).exp_m1());
        w = target - e1 * decay;
    } else {
        w = target;
        angle += target * left;
    }
    (w, angle)
}

/// One wheel drive: target, motor speed, accumulated rotation, encoder.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    params: DriveParams,
    target: f64,
    last_command_s: f64,
    velocity: f64,
    angle: f64,
    preset_counts: i32,
    preset_angle: f64,
    enabled: bool,
    timed_out: bool,
}

impl Drive {
    /// A drive at rest, enabled, with target 0, encoder at 0.
    pub fn new(params: DriveParams) -> Self {
        Self {
            params,
            target: 0.0,
            last_command_s: 0.0,
            velocity: 0.0,
            angle: 0.0,
            preset_counts: 0,
            preset_angle: 0.0,
            enabled: true,
            timed_out: false,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &DriveParams {
        &self.params
    }

    /// Sets the target wheel speed (rad/s, clamped to +-max speed; non-finite: 0) at time
    /// `now` (s); restarts the command timeout.
    pub fn command(&mut self, wheel_speed: f64, now: f64) {
        let max = self.params.max_speed_rad_s.abs();
        self.target = if wheel_speed.is_finite() {
            // Not `clamp`: it panics on a NaN bound.
            wheel_speed.max(-max).min(max)
        } else {
            0.0
        };
        self.last_command_s = now;
        self.timed_out = false;
    }

    /// Enables or disables the motor (disabled: it brakes to 0 and ignores its target).
    pub fn set_enabled(&mut self, enabled: bool) {
        self.enabled = enabled;
    }

    /// Sets the encoder's position to `counts` now (as homing does).
    pub fn preset_encoder(&mut self, counts: i32) {
        self.preset_counts = counts;
        self.preset_angle = self.angle;
    }

    /// Advances the drive by `h` seconds starting at time `now`; returns the wheel angle turned
    /// (rad). The command timeout is checked at `now`.
    pub fn advance(&mut self, h: f64, now: f64) -> f64 {
        if !self.timed_out && now - self.last_command_s > self.params.command_timeout_s {
            self.timed_out = true;
        }
        let target = if self.enabled && !self.timed_out {
            self.target
        } else {
            0.0
        };
        let (w, dphi) = motor_step(
            self.velocity,
            target,
            self.params.time_constant_s,
            self.params.accel_limit_rad_s2,
            h,
        );
        if w.is_finite() && dphi.is_finite() {
            self.velocity = w;
            self.angle += dphi;
            dphi
        } else {
            0.0
        }
    }

    /// The commanded target wheel speed, rad/s (what the drive follows unless timed out or
    /// disabled).
    pub fn target(&self) -> f64 {
        self.target
    }

    /// True when the drive stopped on its own because no target came within the timeout.
    pub fn timed_out(&self) -> bool {
        self.timed_out
    }

    /// True when the motor is enabled.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// Wheel speed (rotation), rad/s.
    pub fn velocity(&self) -> f64 {
        self.velocity
    }

    /// Accumulated wheel rotation since the start, rad.
    pub fn angle(&self) -> f64 {
        self.angle
    }

    /// Encoder position, counts: the quantised accumulated rotation, wrapping in `i32`.
    pub fn encoder_counts(&self) -> i32 {
        let counts = ((self.angle - self.preset_angle) * self.params.counts_per_rad()).floor();
        // `as i64` saturates (and maps NaN to 0); `as i32` then wraps modulo 2^32.
        self.preset_counts.wrapping_add((counts as i64) as i32)
    }

    /// Motor speed in encoder counts per second (the unit of 0x606C when the drive reports
    /// counts/s).
    pub fn velocity_counts_per_s(&self) -> f64 {
        self.velocity * self.params.counts_per_rad()
    }
}

/// The true vehicle.
#[derive(Debug, Clone)]
pub struct Vehicle {
    model: DiffDrive,
    footprint: Footprint,
    right: Drive,
    left: Drive,
    pose: Pose2,
    twist: Twist,
    time: f64,
    step_s: f64,
    travelled: f64,
    in_collision: bool,
    /// The footprint touches a still object (the last exact clearance was 0).
    still_contact: bool,
    /// The footprint touches a walker (after the last fine step).
    walker_contact: bool,
    collided: bool,
    min_clearance: f64,
    /// A lower bound of the clearance now: the last exact value minus the largest motion of
    /// any footprint point since.
    clearance_bound: f64,
    /// Largest distance of a footprint corner from the reference point, m.
    circumradius: f64,
}

impl Vehicle {
    /// Longest duration one [`Vehicle::step`] call integrates, s.
    pub const MAX_STEP_S: f64 = 60.0;

    /// Below this clearance (m) it is computed exactly at every fine step; above, it is
    /// computed when the motion since the last exact value could have brought it below.
    pub const EXACT_CLEARANCE_M: f64 = 0.5;

    /// The vehicle of `world` at rest at the world's start pose, time 0.
    pub fn new(world: &World) -> Self {
        Self::at(world, world.start)
    }

    /// The vehicle of `world` at rest at `pose`, time 0.
    pub fn at(world: &World, pose: Pose2) -> Self {
        let still = clearance(world, pose);
        let walkers = agv_world::walker_clearance(world, pose, 0.0);
        let c = still.min(walkers);
        let footprint = world.vehicle.footprint();
        let circumradius = footprint
            .corners(Pose2::default())
            .iter()
            .map(|&(x, y)| x.hypot(y))
            .fold(0.0, f64::max);
        Self {
            model: world.vehicle.diff_drive(),
            footprint: world.vehicle.footprint(),
            right: Drive::new(world.drives),
            left: Drive::new(world.drives),
            pose,
            twist: Twist::default(),
            time: 0.0,
            step_s: if world.sim.step_s.is_finite() {
                world.sim.step_s.clamp(1e-5, 0.01)
            } else {
                SimParams::default().step_s
            },
            travelled: 0.0,
            in_collision: c <= 0.0,
            still_contact: still <= 0.0,
            walker_contact: walkers <= 0.0,
            collided: c <= 0.0,
            min_clearance: c,
            clearance_bound: still,
            circumradius,
        }
    }

    /// Advances the vehicle by `dt` seconds in `world` (equal fine steps of at most
    /// `sim.step_s`). `dt = 0` does nothing.
    pub fn step(&mut self, world: &World, dt: f64) -> Result<(), StepError> {
        if !dt.is_finite() || dt < 0.0 {
            return Err(StepError::InvalidDuration { dt });
        }
        if dt > Self::MAX_STEP_S {
            return Err(StepError::TooLong { dt });
        }
        if dt == 0.0 {
            return Ok(());
        }
        let n = (dt / self.step_s).ceil().max(1.0) as u64;
        let h = dt / n as f64;
        let start = self.time;
        for k in 0..n {
            let now = start + k as f64 * h;
            self.fine_step(world, h, now);
        }
        self.time = start + dt;
        Ok(())
    }

    fn fine_step(&mut self, world: &World, h: f64, now: f64) {
        let (rc, lc) = self.wheel_contacts();
        let s_r = world.slip.at(rc).clamp(0.0, 1.0);
        let s_l = world.slip.at(lc).clamp(0.0, 1.0);
        let dphi_r = self.right.advance(h, now);
        let dphi_l = self.left.advance(h, now);
        let ground = Wheels {
            right: (1.0 - s_r) * dphi_r / h,
            left: (1.0 - s_l) * dphi_l / h,
        };
        let twist = self.model.twist(ground);
        let pose = integrate_twist(self.pose, twist, h);
        if pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite() {
            self.travelled += (twist.v * h).abs();
            let moved = (pose.x - self.pose.x).hypot(pose.y - self.pose.y)
                + self.circumradius * agv_model::wrap_angle(pose.theta - self.pose.theta).abs();
            self.clearance_bound -= moved;
            self.pose = pose;
            self.twist = twist;
        }
        if self.clearance_bound < Self::EXACT_CLEARANCE_M {
            self.update_clearance(world);
        }
        if !world.walkers.is_empty() {
            self.update_walker_clearance(world, now + h);
        }
    }

    /// The exact clearance to the still objects at the current pose.
    fn update_clearance(&mut self, world: &World) {
        let c = clearance(world, self.pose);
        self.clearance_bound = c;
        self.still_contact = c <= 0.0;
        self.in_collision = self.still_contact || self.walker_contact;
        self.collided |= self.in_collision;
        self.min_clearance = self.min_clearance.min(c);
    }

    /// The clearance to the walkers at the current pose and time `t`.
    fn update_walker_clearance(&mut self, world: &World, t: f64) {
        let c = agv_world::walker_clearance(world, self.pose, t);
        self.walker_contact = c <= 0.0;
        self.in_collision = self.still_contact || self.walker_contact;
        self.collided |= self.in_collision;
        self.min_clearance = self.min_clearance.min(c);
    }

    /// Contact points of the right and left wheels.
    fn wheel_contacts(&self) -> (Vec2, Vec2) {
        let (s, c) = self.pose.theta.sin_cos();
        let b = self.model.half_track;
        let left_axis = Vec2::new(-s, c);
        let p = Vec2::new(self.pose.x, self.pose.y);
        (p + left_axis * -b, p + left_axis * b)
    }

    /// Sets the target speed of one wheel (rad/s) now; restarts its command timeout.
    pub fn command(&mut self, side: Side, wheel_speed: f64) {
        let now = self.time;
        self.drive_mut(side).command(wheel_speed, now);
    }

    /// Sets the target speeds of both wheels (rad/s) now.
    pub fn command_wheels(&mut self, wheels: Wheels) {
        self.command(Side::Right, wheels.right);
        self.command(Side::Left, wheels.left);
    }

    /// Sets both wheels' targets for the body twist `twist` (agv-model's inverse kinematics
    /// with the true geometry).
    pub fn command_twist(&mut self, twist: Twist) {
        let w = self.model.wheel_speeds(twist);
        self.command_wheels(w);
    }

    /// Enables or disables one drive.
    pub fn set_enabled(&mut self, side: Side, enabled: bool) {
        self.drive_mut(side).set_enabled(enabled);
    }

    /// Presets one drive's encoder to `counts` (as homing does; also the test hook for the
    /// wrap of the position register).
    pub fn preset_encoder(&mut self, side: Side, counts: i32) {
        self.drive_mut(side).preset_encoder(counts);
    }

    /// Moves the vehicle to `pose` without driving there (the drives keep their state).
    pub fn teleport(&mut self, world: &World, pose: Pose2) {
        self.pose = pose;
        self.update_clearance(world);
        if !world.walkers.is_empty() {
            self.update_walker_clearance(world, self.time);
        }
    }

    /// One drive.
    pub fn drive(&self, side: Side) -> &Drive {
        match side {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }

    fn drive_mut(&mut self, side: Side) -> &mut Drive {
        match side {
            Side::Right => &mut self.right,
            Side::Left => &mut self.left,
        }
    }

    /// Simulated time since the start, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The true pose of the reference point (heading wrapped to (-pi, pi]).
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// The true body twist over the last fine step (from the wheels' ground speeds).
    pub fn twist(&self) -> Twist {
        self.twist
    }

    /// Accumulated wheel rotations, rad.
    pub fn wheel_angles(&self) -> Wheels {
        Wheels {
            right: self.right.angle(),
            left: self.left.angle(),
        }
    }

    /// Wheel rotation speeds, rad/s (what the encoders see, slip included).
    pub fn wheel_velocities(&self) -> Wheels {
        Wheels {
            right: self.right.velocity(),
            left: self.left.velocity(),
        }
    }

    /// Encoder positions, counts.
    pub fn encoder_counts(&self) -> EncoderCounts {
        EncoderCounts {
            right: self.right.encoder_counts(),
            left: self.left.encoder_counts(),
        }
    }

    /// Length of the true path of the reference point so far, m.
    pub fn distance_travelled(&self) -> f64 {
        self.travelled
    }

    /// True when the footprint touches an object now.
    pub fn in_collision(&self) -> bool {
        self.in_collision
    }

    /// True when the footprint touched an object at any fine step so far.
    pub fn collided(&self) -> bool {
        self.collided
    }

    /// The smallest clearance seen so far, m (0 after a collision): exact when below
    /// [`Vehicle::EXACT_CLEARANCE_M`], else a value at least that large (see the module
    /// documentation).
    pub fn min_clearance(&self) -> f64 {
        self.min_clearance
    }

    /// The kinematic model (true geometry).
    pub fn model(&self) -> DiffDrive {
        self.model
    }

    /// The body's rectangle (true geometry).
    pub fn footprint(&self) -> Footprint {
        self.footprint
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn motor_step_is_exact_and_composes() {
        let (tau, a) = (0.05, 20.0);
        // One long step equals many short ones (the integration is exact).
        let (w1, phi1) = motor_step(0.0, 5.0, tau, a, 0.5);
        let (mut w, mut phi) = (0.0, 0.0);
        for _ in 0..500 {
            let (nw, d) = motor_step(w, 5.0, tau, a, 0.001);
            w = nw;
            phi += d;
        }
        assert!((w - w1).abs() < 1e-12, "{w} {w1}");
        assert!((phi - phi1).abs() < 1e-12, "{phi} {phi1}");
        // No lag: a pure ramp then the target.
        let (w, phi) = motor_step(0.0, 2.0, 0.0, 4.0, 1.0);
        assert_eq!(w, 2.0);
        assert!((phi - (0.5 * 4.0 * 0.25 + 2.0 * 0.5)).abs() < 1e-12);
        // No limit (infinite): the pure exponential.
        let (w, phi) = motor_step(0.0, 1.0, 0.1, f64::INFINITY, 0.1);
        assert!((w - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
        assert!((phi - (0.1 - 0.1 * (1.0 - (-1.0f64).exp()))).abs() < 1e-12);
        // Slowing down is symmetric.
        let (w, _) = motor_step(5.0, 0.0, tau, a, 0.1);
        assert!((w - 3.0).abs() < 1e-12);
    }

    #[test]
    fn encoder_wraps() {
        let mut d = Drive::new(DriveParams::default());
        d.preset_encoder(i32::MAX - 10);
        d.angle += 100.5 / d.params.counts_per_rad();
        assert_eq!(d.encoder_counts(), (i32::MAX - 10).wrapping_add(100));
        assert!(d.encoder_counts() < 0);
    }
}
