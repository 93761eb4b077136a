//! The true vehicle: drive step responses, encoder odometry with and without slip, the
//! encoder's wrap, the command timeout, collisions.

use agv_model::{DiffDrive, Pose2, Twist, Wheels, wrap_angle};
use agv_sim::World;
use agv_sim::vehicle::{EncoderCounts, Side, StepError, Vehicle, clearance};

use crate::world;

/// Encoder odometry as can-driver and the estimator do it: count increments (wrapping) turned
/// into wheel angles, integrated with agv-model's `DiffDrive::integrate`.
struct Odometry {
    model: DiffDrive,
    counts_per_rad: f64,
    last: EncoderCounts,
    pose: Pose2,
    distance: f64,
}

impl Odometry {
    fn new(world: &World, vehicle: &Vehicle) -> Self {
        Self {
            model: world.vehicle.diff_drive(),
            counts_per_rad: world.drives.counts_per_rad(),
            last: vehicle.encoder_counts(),
            pose: vehicle.pose(),
            distance: 0.0,
        }
    }

    fn update(&mut self, counts: EncoderCounts) {
        let dphi = Wheels {
            right: f64::from(counts.right.wrapping_sub(self.last.right)) / self.counts_per_rad,
            left: f64::from(counts.left.wrapping_sub(self.last.left)) / self.counts_per_rad,
        };
        self.last = counts;
        self.distance += self.model.displacement(dphi).0.abs();
        self.pose = self.model.integrate(self.pose, dphi);
    }
}

/// A drive of a few metres with turns: (seconds, twist).
const ROUTE: &[(f64, f64, f64)] = &[
    (4.0, 0.5, 0.0),   // 2 m straight
    (2.0, 0.2, 0.785), // a left arc of about 90 deg
    (3.0, 0.5, 0.0),   // 1.5 m
    (5.236, 0.0, 0.6), // about 180 deg on the spot
    (3.0, 0.4, -0.3),  // a right arc
    (1.0, 0.0, 0.0),   // stop
];

/// Drives `ROUTE` with a 10 ms control period; returns the odometry and the largest position
/// error between odometry and truth along the way.
fn drive_route(world: &World, vehicle: &mut Vehicle) -> (Odometry, f64) {
    let mut odo = Odometry::new(world, vehicle);
    let mut worst: f64 = 0.0;
    for &(secs, v, omega) in ROUTE {
        let n = (secs / 0.01).round() as usize;
        for _ in 0..n {
            vehicle.command_twist(Twist { v, omega });
            vehicle.step(world, 0.01).unwrap();
            odo.update(vehicle.encoder_counts());
            let t = vehicle.pose();
            worst = worst.max((odo.pose.x - t.x).hypot(odo.pose.y - t.y));
        }
    }
    (odo, worst)
}

fn drives(extra: &str) -> World {
    world(&format!("[drives]\n{extra}\n"))
}

#[test]
fn velocity_step_follows_the_first_order_lag() {
    // No acceleration limit in reach: omega(t) = w (1 - exp(-t / tau)), and the wheel angle
    // is its integral w (t - tau (1 - exp(-t / tau))).
    let w = drives("time_constant_s = 0.05\naccel_limit_rad_s2 = 1e9\ncommand_timeout_s = 60.0");
    let mut v = Vehicle::new(&w);
    let (target, tau) = (5.0, 0.05);
    v.command_wheels(Wheels {
        right: target,
        left: target,
    });
    let (mut worst_w, mut worst_phi) = (0.0f64, 0.0f64);
    for k in 1..=500 {
        v.step(&w, 0.001).unwrap();
        let t = k as f64 * 0.001;
        let want = target * (1.0 - (-t / tau).exp());
        let want_phi = target * (t - tau * (1.0 - (-t / tau).exp()));
        worst_w = worst_w.max((v.wheel_velocities().right - want).abs());
        worst_phi = worst_phi.max((v.wheel_angles().left - want_phi).abs());
    }
    eprintln!(
        "step response, no limit: max speed error {worst_w:e} rad/s, angle {worst_phi:e} rad"
    );
    assert!(worst_w < 1e-9 && worst_phi < 1e-9);
}

#[test]
fn velocity_step_with_the_acceleration_limit() {
    // a = 20 rad/s^2, tau = 0.05 s, step to 5 rad/s: the lag asks for 100 rad/s^2 at first, so
    // the drive ramps at 20 until the error is a tau = 1 rad/s (t1 = 0.2 s), then follows the
    // exponential: omega = 5 - exp(-(t - t1) / tau).
    let w = drives("time_constant_s = 0.05\naccel_limit_rad_s2 = 20.0\ncommand_timeout_s = 60.0");
    let mut v = Vehicle::new(&w);
    v.command_wheels(Wheels {
        right: 5.0,
        left: 5.0,
    });
    let mut worst: f64 = 0.0;
    for k in 1..=600 {
        v.step(&w, 0.001).unwrap();
        let t = k as f64 * 0.001;
        let want = if t <= 0.2 {
            20.0 * t
        } else {
            5.0 - (-(t - 0.2) / 0.05).exp()
        };
        worst = worst.max((v.wheel_velocities().right - want).abs());
    }
    eprintln!("step response, limit active: max speed error {worst:e} rad/s");
    assert!(worst < 1e-9);
    // Targets beyond the maximum speed are clamped.
    v.command(Side::Left, 1e6);
    assert_eq!(v.drive(Side::Left).target(), w.drives.max_speed_rad_s);
}

#[test]
fn odometry_equals_truth_without_slip() {
    let w = world("");
    assert_eq!(w.slip.global, 0.0);
    let mut v = Vehicle::new(&w);
    let (odo, worst) = drive_route(&w, &mut v);
    let t = v.pose();
    let err = (odo.pose.x - t.x).hypot(odo.pose.y - t.y);
    let herr = wrap_angle(odo.pose.theta - t.theta).abs();
    eprintln!(
        "slip off: {:.3} m driven, final odometry error {err:.2e} m / {herr:.2e} rad, worst {worst:.2e} m",
        v.distance_travelled()
    );
    assert!(v.distance_travelled() > 4.0);
    // One count is 2 pi / 81920 rad of wheel, 6.9 um of rim: the error is quantisation.
    assert!(worst < 1e-4, "{worst}");
    assert!(herr < 1e-4, "{herr}");
    assert!((odo.distance - v.distance_travelled()).abs() < 1e-3);
}

#[test]
fn odometry_drifts_with_slip() {
    let mut w = world("[slip]\nglobal = 0.05\n");
    let mut v = Vehicle::new(&w);
    let (odo, _) = drive_route(&w, &mut v);
    let t = v.pose();
    let err = (odo.pose.x - t.x).hypot(odo.pose.y - t.y);
    let ratio = odo.distance / v.distance_travelled();
    eprintln!(
        "slip 5 %: odometry {:.3} m vs truth {:.3} m (ratio {ratio:.4}), final error {err:.3} m",
        odo.distance,
        v.distance_travelled()
    );
    assert!((ratio - 1.0 / 0.95).abs() < 1e-3, "{ratio}");
    assert!(err > 0.05, "{err}");

    // A slippery patch under the right wheel only: the truth turns right, the encoders (equal
    // rotations) say straight.
    w = world(
        "[[slip.patch]]\nshape = \"rect\"\nmin = [1.0, -0.5]\nmax = [2.0, -0.1]\nslip = 0.2\n",
    );
    let mut v = Vehicle::new(&w);
    let mut odo = Odometry::new(&w, &v);
    for _ in 0..600 {
        v.command_twist(Twist { v: 0.5, omega: 0.0 });
        v.step(&w, 0.01).unwrap();
        odo.update(v.encoder_counts());
    }
    eprintln!(
        "patch under the right wheel: true heading {:.4} rad, odometry {:.2e} rad",
        v.pose().theta,
        odo.pose.theta
    );
    assert!(v.pose().theta < -0.05);
    assert!(odo.pose.theta.abs() < 1e-3);
}

#[test]
fn encoder_wraps_like_0x6064() {
    let w = world("");
    let mut v = Vehicle::new(&w);
    v.preset_encoder(Side::Right, i32::MAX - 1000);
    v.preset_encoder(Side::Left, i32::MIN + 1000);
    assert_eq!(v.encoder_counts().right, i32::MAX - 1000);
    let mut odo = Odometry::new(&w, &v);
    let start_counts = v.encoder_counts();
    // Forward on the right wheel, backward on the left: a turn on the spot past both ends.
    for _ in 0..200 {
        v.command_wheels(Wheels {
            right: 5.0,
            left: -5.0,
        });
        v.step(&w, 0.01).unwrap();
        odo.update(v.encoder_counts());
    }
    let c = v.encoder_counts();
    assert!(
        c.right < start_counts.right,
        "the right counter wrapped to negative"
    );
    assert!(
        c.left > start_counts.left,
        "the left counter wrapped to positive"
    );
    let turned = f64::from(c.right.wrapping_sub(start_counts.right)) / w.drives.counts_per_rad();
    assert!((turned - v.wheel_angles().right).abs() < 2.0 / w.drives.counts_per_rad());
    assert!(wrap_angle(odo.pose.theta - v.pose().theta).abs() < 1e-4);
    assert!((odo.pose.x - v.pose().x).hypot(odo.pose.y - v.pose().y) < 1e-4);
}

#[test]
fn command_timeout_stops_the_motors() {
    let w = world(""); // timeout 0.1 s
    let mut v = Vehicle::new(&w);
    v.command_wheels(Wheels {
        right: 5.0,
        left: 5.0,
    });
    let mut stopped_at = None;
    for k in 1..=1000 {
        v.step(&w, 0.001).unwrap();
        if stopped_at.is_none() && v.drive(Side::Right).timed_out() {
            stopped_at = Some(k as f64 * 0.001);
        }
    }
    let t = stopped_at.expect("the drive timed out");
    assert!((0.1..=0.103).contains(&t), "timed out at {t}");
    assert!(v.wheel_velocities().right.abs() < 1e-6);
    assert!(v.wheel_velocities().left.abs() < 1e-6);
    let p = v.pose();
    v.step(&w, 1.0).unwrap();
    assert!((v.pose().x - p.x).abs() < 1e-6, "the vehicle stays stopped");

    // A fresh target clears the timeout; targets every 50 ms keep it running.
    let mut v = Vehicle::new(&w);
    for _ in 0..40 {
        v.command_wheels(Wheels {
            right: 5.0,
            left: 5.0,
        });
        v.step(&w, 0.05).unwrap();
    }
    assert!(!v.drive(Side::Left).timed_out());
    assert!((v.wheel_velocities().left - 5.0).abs() < 1e-6);

    // A disabled drive brakes and ignores its target.
    v.set_enabled(Side::Left, false);
    for _ in 0..40 {
        v.command_wheels(Wheels {
            right: 5.0,
            left: 5.0,
        });
        v.step(&w, 0.05).unwrap();
    }
    assert!(v.wheel_velocities().left.abs() < 1e-6);
    assert!((v.wheel_velocities().right - 5.0).abs() < 1e-6);
}

#[test]
fn clearance_and_collision() {
    let w = world(
        "[[wall]]\nshape = \"rect\"\nmin = [5.0, -50.0]\nmax = [5.2, 50.0]\n[[pole]]\ncenter = [0.0, 2.0]\n",
    );
    let at = |x: f64, y: f64, theta: f64| Pose2 { x, y, theta };
    // Body 1.0 x 0.6: front face at x = 0.5, left side at y = 0.3.
    assert!((clearance(&w, at(0.0, 0.0, 0.0)) - 1.65).abs() < 1e-12); // the pole: 2 - 0.05 - 0.3
    assert!((clearance(&w, at(3.0, -5.0, 0.0)) - 1.5).abs() < 1e-12); // the wall: 5 - 3.5
    assert!((clearance(&w, at(3.0, -5.0, std::f64::consts::FRAC_PI_2)) - 1.7).abs() < 1e-12);
    assert_eq!(clearance(&w, at(4.6, -5.0, 0.0)), 0.0);
    // Drive into the wall: the collision is flagged; the vehicle goes on (no contact physics).
    let mut v = Vehicle::at(&w, at(3.0, -5.0, 0.0));
    assert!(!v.collided());
    for _ in 0..500 {
        v.command_twist(Twist { v: 0.5, omega: 0.0 });
        v.step(&w, 0.01).unwrap();
    }
    assert!(v.collided() && v.in_collision());
    assert_eq!(v.min_clearance(), 0.0);
    // Bad durations are refused, not integrated.
    assert!(matches!(
        v.step(&w, -1.0),
        Err(StepError::InvalidDuration { .. })
    ));
    assert!(matches!(
        v.step(&w, f64::NAN),
        Err(StepError::InvalidDuration { .. })
    ));
    assert!(matches!(v.step(&w, 1e9), Err(StepError::TooLong { .. })));
}

#[test]
fn a_walker_that_walks_into_the_vehicle_is_a_collision() {
    // The vehicle stands at the origin (1.0 x 0.6 m body about the axle); a person (radius
    // 0.2) walks at 1 m/s from (0, 3) down through it, from t = 0.5 s: it touches the body
    // (y = 0.3) when its centre is at y = 0.5, at t = 3.0 s.
    let world = crate::world(
        "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [0.0, -3.0]]\nspeed = 1.0\nstart_time = 0.5\n",
    );
    let mut v = agv_sim::Vehicle::new(&world);
    assert!(
        (v.min_clearance() - 2.5).abs() < 1e-9,
        "{}",
        v.min_clearance()
    );
    v.step(&world, 2.9).unwrap();
    assert!(!v.in_collision() && !v.collided());
    assert!(
        (v.min_clearance() - 0.1).abs() < 1e-6,
        "{}",
        v.min_clearance()
    );
    v.step(&world, 0.2).unwrap();
    assert!(v.in_collision() && v.collided());
    assert_eq!(v.min_clearance(), 0.0);
    // It walks on and away: no longer touching, but it did.
    v.step(&world, 3.0).unwrap();
    assert!(!v.in_collision() && v.collided());
}
