//! A simulated vehicle and can-driver feeding an estimator [`Node`] in simulated time:
//! the true pose, the wheel positions, the odometry's stamp and seq, synthetic scans of
//! fixed poles. Shared by the node-level tests (`#[path]` module).

#![allow(dead_code)]

use agv_estimator::checkpoint::Identity;
use agv_estimator::{Node, NodeParams};
use agv_ipc_types::{LEFT, LaserScan, PoseEstimate, RIGHT, WheelOdometry, WheelState};
use agv_model::{DiffDrive, Pose2, Twist, Wheels};
use agv_testkit::scan::{Disc, scan_of_discs};

pub const PERIOD_NS: u64 = 10_000_000;
pub const START: Pose2 = Pose2 {
    x: 1.0,
    y: 2.0,
    theta: 0.3,
};
/// Poles of the world, fixed.
pub const POLES: [(f64, f64); 6] = [
    (3.5, 2.5),
    (2.5, 4.0),
    (3.0, 0.2),
    (5.0, 3.5),
    (5.5, 1.0),
    (1.0, 4.5),
];

pub fn config() -> agv_config::Config {
    let mut c = agv_config::Config::default();
    c.start.x = START.x;
    c.start.y = START.y;
    c.start.theta = START.theta;
    c
}

pub fn identity(c: &agv_config::Config) -> Identity {
    Identity {
        domain: "resume-test".into(),
        boot_id: "boot-a".into(),
        wheel_radius_m: c.vehicle.wheel_radius_m,
        half_track_m: c.vehicle.half_track_m,
    }
}

pub fn pose_of(p: &PoseEstimate) -> Pose2 {
    Pose2 {
        x: p.x,
        y: p.y,
        theta: p.theta,
    }
}

pub fn distance(a: Pose2, b: Pose2) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}

/// The vehicle and can-driver: true pose, wheel positions, the odometry's stamp and seq.
/// The estimator (a [`Node`]) is fed separately, so that it can die and restart while the
/// vehicle drives on.
pub struct Vehicle {
    pub drive: DiffDrive,
    pub truth: Pose2,
    pub positions: [f64; 2],
    pub stamp: u64,
    pub seq: u64,
}

impl Vehicle {
    pub fn new(c: &agv_config::Config) -> Self {
        Vehicle {
            drive: NodeParams::from_config(c).ekf.drive(),
            truth: START,
            positions: [100.0, -50.0],
            stamp: 5_000_000_000,
            seq: 1000,
        }
    }

    pub fn odometry(&self) -> WheelOdometry {
        let wheel = |i: usize| WheelState {
            position_rad: self.positions[i],
            ..WheelState::default()
        };
        let mut o = WheelOdometry::default();
        o.header.origin_ns = self.stamp;
        o.header.seq = self.seq;
        o.wheels[RIGHT] = wheel(RIGHT);
        o.wheels[LEFT] = wheel(LEFT);
        o
    }

    /// One control period driving `twist`; the odometry of its end.
    pub fn step(&mut self, twist: Twist) -> WheelOdometry {
        let dt = PERIOD_NS as f64 * 1e-9;
        let w = self.drive.wheel_speeds(twist);
        let dphi = Wheels {
            right: w.right * dt,
            left: w.left * dt,
        };
        self.positions[0] += dphi.right;
        self.positions[1] += dphi.left;
        self.truth = self.drive.integrate(self.truth, dphi);
        self.stamp += PERIOD_NS;
        self.seq += 1;
        self.odometry()
    }

    pub fn scan(&self, c: &agv_config::Config) -> LaserScan {
        let discs: Vec<Disc> = POLES.iter().map(|&(x, y)| Disc { x, y, r: 0.05 }).collect();
        let mut s = scan_of_discs(self.truth, c.vehicle.laser_offset_m, &discs).scan;
        s.header.origin_ns = self.stamp;
        s
    }
}

/// A curve: forward with a turn, then straight.
pub fn twist_at(k: u32) -> Twist {
    if k % 300 < 150 {
        Twist {
            v: 0.3,
            omega: 0.25,
        }
    } else {
        Twist {
            v: 0.3,
            omega: -0.1,
        }
    }
}

/// Drives `steps` periods feeding `node` (a scan every 4 periods, 25 Hz); returns the last
/// estimate.
pub fn drive(
    v: &mut Vehicle,
    node: &mut Node,
    c: &agv_config::Config,
    from: u32,
    steps: u32,
) -> PoseEstimate {
    let mut last = node.on_odometry(v.stamp, &v.odometry());
    for k in from..from + steps {
        let o = v.step(twist_at(k));
        last = node.on_odometry(v.stamp, &o);
        if k.is_multiple_of(4) {
            node.on_scan(&v.scan(c));
        }
    }
    last
}
