//! A synthetic run with known figures, built sample by sample.
//!
//! The world: a hall x in [0, 10], y in [-4, 2] (walls 0.2 m thick outside it), one known
//! obstacle, one unknown obstacle, four poles. The vehicle (100 x 60 cm) starts at
//! (1.65, -2, 0), stands until t = 0 (the goal is sent at t = 0), drives east at 0.5 m/s to
//! x = 6 (t = 8.7 s), turns left on the spot at pi/4 rad/s to pi/2 (t = 10.7 s), drives north
//! at 0.5 m/s to y = 0.5 (t = 15.7 s) and stands. Its footprint then reaches y = 1.0, 1.0 m
//! from the north wall's face: the closest approach of the run.
//!
//! Time grid (all phase changes fall on a truth sample, so linear interpolation of the truth
//! is exact): truth every 10 ms from t = -200 ms to 17 000 ms; odometry (the SYNC), pose
//! estimates and commands every 10 ms at t = -195 + 10 k ms, k = 0..1720; NAV200 at
//! t = 3 + 125 j ms, j = 0..=135, every tenth invalid, plus one valid fix after the truth ends;
//! scans at t = 1 + 40 j ms.
//!
//! Known errors: SLAM = truth + (+-10 mm, +5/-15 mm, +-0.5 deg) alternating with k (the first
//! estimate is `Initialising` garbage); NAV200 = truth + (4 mm, -6 mm, 0.1 deg); encoder = the
//! true wheel angles integrated with a wheel radius 2 % too large (every distance and turn
//! 2 % too long); commands: 20 `Idle` (huge errors, ignored), 1570 `Tracking` with
//! e1 = +-20 mm, e2 = -10 mm, e3 = +-1 deg, then `GoalReached` (plan 3) from t = 15 705 ms;
//! receipts for the first 1700 commands with latency 100 + (k mod 100) µs.

use std::f64::consts::FRAC_PI_2;
use std::path::Path as FsPath;

use agv_ipc_types::*;

use agv_ipc_types::rig::GroundTruth;
use agv_model::Pose2;
use agv_report::{Recording, TopicSample};
use agv_sim::World;

/// `CLOCK_MONOTONIC` of t = 0 (the goal), ns.
pub const T0: u64 = 1_000_000_000_000;
/// True wheel radius and half track.
pub const R: f64 = 0.09;
/// Half track.
pub const B: f64 = 0.3;
/// The dead reckoning's wheel radius: 2 % too large.
pub const R_CONFIGURED: f64 = 0.09 * 1.02;
/// The goal.
pub const GOAL: (f64, f64, f64) = (6.0, 0.52, FRAC_PI_2 + 0.05);

/// ns of t (ms from the goal), with a µs offset.
pub fn at(t_ms: i64, us: i64) -> u64 {
    (T0 as i64 + t_ms * 1_000_000 + us * 1_000) as u64
}

/// ms of an odometry sample.
pub fn odo_ms(k: i64) -> i64 {
    -195 + 10 * k
}

/// The true motion at t (ms): pose, distance travelled, heading turned.
pub fn truth(t_ms: f64) -> (Pose2, f64, f64) {
    let t = t_ms / 1000.0;
    if t <= 0.0 {
        (pose(1.65, -2.0, 0.0), 0.0, 0.0)
    } else if t <= 8.7 {
        (pose(1.65 + 0.5 * t, -2.0, 0.0), 0.5 * t, 0.0)
    } else if t <= 10.7 {
        let th = std::f64::consts::FRAC_PI_4 * (t - 8.7);
        (pose(6.0, -2.0, th), 4.35, th)
    } else if t <= 15.7 {
        let d = 0.5 * (t - 10.7);
        (pose(6.0, -2.0 + d, FRAC_PI_2), 4.35 + d, FRAC_PI_2)
    } else {
        (pose(6.0, 0.5, FRAC_PI_2), 6.85, FRAC_PI_2)
    }
}

/// The dead reckoning in closed form: every distance and turn 2 % too long, from the start.
pub fn encoder_closed_form(t_ms: f64) -> Pose2 {
    let k = R_CONFIGURED / R;
    let (_, s, th) = truth(t_ms);
    let corner = (1.65 + k * 4.35, -2.0);
    if s <= 4.35 && th == 0.0 {
        pose(1.65 + k * s, -2.0, 0.0)
    } else if s <= 4.35 + 1e-12 {
        pose(corner.0, corner.1, k * th)
    } else {
        let h = k * FRAC_PI_2;
        let d = k * (s - 4.35);
        pose(corner.0 + d * h.cos(), corner.1 + d * h.sin(), h)
    }
}

/// A pose.
pub fn pose(x: f64, y: f64, theta: f64) -> Pose2 {
    Pose2 { x, y, theta }
}

/// The synthetic world.
pub fn world() -> World {
    World::parse(WORLD, FsPath::new("synthetic.toml")).expect("synthetic world")
}

const WORLD: &str = r#"
seed = 1
[start]
x = 1.65
y = -2.0
theta = 0.0
[goal]
x = 6.0
y = 0.52
theta = 1.6207963267948966

[[wall]]
shape = "rect"
min = [-0.2, -4.2]
max = [10.2, -4.0]
[[wall]]
shape = "rect"
min = [-0.2, 2.0]
max = [10.2, 2.2]
[[wall]]
shape = "rect"
min = [-0.2, -4.0]
max = [0.0, 2.0]
[[wall]]
shape = "rect"
min = [10.0, -4.0]
max = [10.2, 2.0]

[[obstacle]]
name = "cabinet"
shape = "rect"
min = [8.0, -3.5]
max = [9.0, -3.0]
known = true

[[obstacle]]
name = "surprise"
shape = "rect"
min = [3.0, -0.5]
max = [3.6, 0.1]
known = false

[[pole]]
center = [1.0, 1.0]
[[pole]]
center = [9.0, 1.0]
[[pole]]
center = [9.0, -2.5]
[[pole]]
center = [1.0, -3.5]

[[reflector]]
x = 0.0
y = 0.0
[[reflector]]
x = 5.0
y = 2.0
[[reflector]]
x = 10.0
y = -1.0
[[reflector]]
x = 5.0
y = -4.0
"#;

/// Grid geometry of the planner in the synthetic run.
pub const GRID: (f64, f64, f64, u32, u32) = (0.4, -0.8, -4.8, 28, 20);

/// Cells (col, row) of the synthetic grid whose square overlaps the unknown obstacle.
pub fn unknown_cells() -> Vec<(u32, u32)> {
    let mut v = Vec::new();
    for row in 10..=12 {
        for col in 9..=10 {
            v.push((col, row));
        }
    }
    v
}

/// A grid of the synthetic geometry, all free but `occupied`.
pub fn grid(stamp: u64, occupied: &[(u32, u32)]) -> Box<OccupancyGrid> {
    let (res, ox, oy, w, h) = GRID;
    let mut g = Box::<OccupancyGrid>::default();
    g.header = Header {
        seq: 0,
        stamp_ns: stamp,
        origin_ns: stamp,
    };
    g.resolution_m = res;
    g.origin_x = ox;
    g.origin_y = oy;
    g.width = w;
    g.height = h;
    for c in g.cells.iter_mut().take((w * h) as usize) {
        *c = CELL_FREE;
    }
    for &(col, row) in occupied {
        g.cells[(row * w + col) as usize] = CELL_OCCUPIED;
    }
    g
}

fn header(seq: u64, stamp: u64, origin: u64) -> Header {
    Header {
        seq,
        stamp_ns: stamp,
        origin_ns: origin,
    }
}

fn path(stamp: u64, origin: u64, plan_id: u32, goal_id: u32, pts: &[(f64, f64)]) -> Box<Path> {
    let mut p = Box::<Path>::default();
    p.header = header(u64::from(plan_id), stamp, origin);
    p.plan_id = plan_id;
    p.goal_id = goal_id;
    p.status = PathStatus::Valid.code();
    p.count = pts.len() as u32;
    p.cost_m = 1.0;
    p.goal_theta = GOAL.2;
    for (i, &(x, y)) in pts.iter().enumerate() {
        p.points[i] = PathPoint { x, y };
    }
    p
}

/// One event of the run, owned.
pub enum Ev {
    Truth(GroundTruth),
    Odom(WheelOdometry),
    Pose(PoseEstimate),
    Nav(NavPose),
    Scan(Box<LaserScan>),
    Map(Box<LandmarkMap>),
    Path(Box<Path>),
    Goal(Goal),
    Cmd(WheelCommand),
    Drive(DriveStatus),
    Grid(Box<OccupancyGrid>),
    Receipt(u64, u64),
}

/// Options of the synthetic run.
#[derive(Clone, Copy)]
pub struct Options {
    /// Push can-driver's receipts.
    pub receipts: bool,
    /// Push the planner's grids.
    pub grids: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            receipts: true,
            grids: true,
        }
    }
}

/// Number of odometry samples (and pose estimates, and regular commands).
pub const ODO: i64 = 1720;

/// The synthetic run's events, sorted by receive time.
pub fn events(opt: Options) -> Vec<(u64, Ev)> {
    let mut ev: Vec<(u64, Ev)> = Vec::new();
    // Ground truth.
    for (i, t) in (-200..=17_000).step_by(10).enumerate() {
        let (p, _, th) = truth(t as f64);
        let (_, s, _) = truth(t as f64);
        let stamp = at(t, 0);
        ev.push((
            stamp + 30_000,
            Ev::Truth(GroundTruth {
                header: header(i as u64, stamp, stamp),
                sim_time_s: t as f64 / 1000.0 + 10.0,
                x: p.x,
                y: p.y,
                theta: p.theta,
                wheel_angle_rad: [(s + B * th) / R, (s - B * th) / R],
                ..GroundTruth::default()
            }),
        ));
    }
    // Odometry, SLAM, commands, receipts.
    for k in 0..ODO {
        let t = odo_ms(k);
        let origin = at(t, 0);
        let (p, s, th) = truth(t as f64);
        let mut odo = WheelOdometry {
            header: header(k as u64, origin + 20_000, origin),
            sync_counter: k as u32,
            ..WheelOdometry::default()
        };
        odo.wheels[RIGHT].position_rad = (s + B * th) / R;
        odo.wheels[LEFT].position_rad = (s - B * th) / R;
        ev.push((origin + 40_000, Ev::Odom(odo)));

        let even = k % 2 == 0;
        let (dx, dy, dth) = if even {
            (0.010, 0.005, 0.5f64.to_radians())
        } else {
            (-0.010, -0.015, -0.5f64.to_radians())
        };
        let est = if k == 0 {
            PoseEstimate {
                header: header(0, origin + 80_000, origin),
                status: PoseStatus::Initialising.code(),
                ..PoseEstimate::default()
            }
        } else {
            PoseEstimate {
                header: header(k as u64, origin + 80_000, origin),
                x: p.x + dx,
                y: p.y + dy,
                theta: p.theta + dth,
                status: PoseStatus::Tracking.code(),
                landmark_count: 4,
                ..PoseEstimate::default()
            }
        };
        ev.push((origin + 100_000, Ev::Pose(est)));

        let mut cmd = WheelCommand {
            header: header(k as u64, origin + 150_000, origin),
            mode: CommandMode::Run.code(),
            v: 0.5,
            ..WheelCommand::default()
        };
        if k < 20 {
            cmd.tracking = TrackingState::Idle.code();
            (cmd.e1, cmd.e2, cmd.e3) = (5.0, 5.0, 1.0);
        } else if t < 15_700 {
            cmd.tracking = TrackingState::Tracking.code();
            cmd.plan_id = if t < 2_950 {
                1
            } else if t < 5_000 {
                2
            } else {
                3
            };
            cmd.e1 = if even { 0.02 } else { -0.02 };
            cmd.e2 = -0.01;
            cmd.e3 = if even {
                1f64.to_radians()
            } else {
                -1f64.to_radians()
            };
        } else {
            cmd.tracking = TrackingState::GoalReached.code();
            cmd.plan_id = 3;
            cmd.mode = CommandMode::Stop.code();
        }
        ev.push((origin + 200_000, Ev::Cmd(cmd)));
        if opt.receipts && k < 1700 {
            let received = origin + (100 + (k % 100) as u64) * 1_000;
            ev.push((received + 20_000, Ev::Receipt(origin, received)));
        }
    }
    // A GoalReached of the old goal's plan after the new goal: not the new goal's.
    let stray = at(2, 0);
    ev.push((
        stray + 200_000,
        Ev::Cmd(WheelCommand {
            header: header(9999, stray + 150_000, stray),
            tracking: TrackingState::GoalReached.code(),
            plan_id: 50,
            ..WheelCommand::default()
        }),
    ));
    // NAV200.
    for j in 0..=135i64 {
        let t = 3 + 125 * j;
        let origin = at(t, 0);
        let (p, _, _) = truth(t as f64);
        let nav = if j % 10 == 9 {
            NavPose {
                header: header(j as u64, origin + 10_000, origin),
                valid: 0,
                error_class: 3,
                quality: 0xFF,
                ..NavPose::default()
            }
        } else {
            NavPose {
                header: header(j as u64, origin + 10_000, origin),
                x: p.x + 0.004,
                y: p.y - 0.006,
                theta: p.theta + 0.1f64.to_radians(),
                valid: 1,
                quality: 90,
                reflectors: 4,
                ..NavPose::default()
            }
        };
        ev.push((origin + 50_000, Ev::Nav(nav)));
    }
    let late = at(17_500, 0);
    ev.push((
        late + 50_000,
        Ev::Nav(NavPose {
            header: header(500, late + 10_000, late),
            x: 6.0,
            y: 0.5,
            theta: FRAC_PI_2,
            valid: 1,
            ..NavPose::default()
        }),
    ));
    // Scans and landmark maps.
    for j in 0.. {
        let t = 1 + 40 * j;
        if t >= 17_000 {
            break;
        }
        let origin = at(t, 0);
        let mut scan = Box::<LaserScan>::default();
        scan.header = header(j as u64, origin, origin);
        scan.scan_counter = j as u32;
        scan.start_angle_rad = -135f64.to_radians();
        scan.angle_step_rad = 0.5f64.to_radians();
        scan.scan_period_s = 0.04;
        scan.range_min_m = 0.05;
        scan.range_max_m = 50.0;
        scan.count = 541;
        for i in 0..541 {
            scan.ranges[i] = if i % 50 == 0 {
                0.0
            } else {
                3.0 + (i as f32) * 0.01
            };
            scan.intensities[i] = 200 + (i % 7) as u16;
        }
        ev.push((origin + 60_000, Ev::Scan(scan)));
        if j % 25 == 0 {
            let mut map = Box::<LandmarkMap>::default();
            map.header = header(j as u64, origin + 5_000_000, origin);
            map.count = 4;
            map.associated = 3;
            for (i, (x, y)) in [(1.0, 1.0), (9.0, 1.0), (9.0, -2.5), (1.0, -3.5)]
                .into_iter()
                .enumerate()
            {
                map.landmarks[i] = Landmark {
                    id: i as u32,
                    sightings: j as u32,
                    x: x + 0.03,
                    y: y - 0.02,
                    covariance: [1e-4, 0.0, 0.0, 1e-4],
                };
            }
            ev.push((origin + 5_100_000, Ev::Map(map)));
        }
    }
    // Goals: an old one (7) and the one of the run (8), at t = 0.
    let old = at(-150, 0);
    ev.push((
        old + 50_000,
        Ev::Goal(Goal {
            header: header(0, old, old),
            x: 1.0,
            y: 1.0,
            goal_id: 7,
            ..Goal::default()
        }),
    ));
    ev.push((
        at(-140, 30),
        Ev::Path(path(at(-140, 0), old, 50, 7, &[(1.65, -2.0), (1.0, 1.0)])),
    ));
    ev.push((
        T0 + 50_000,
        Ev::Goal(Goal {
            header: header(1, T0, T0),
            x: GOAL.0,
            y: GOAL.1,
            theta: GOAL.2,
            position_tolerance_m: 0.05,
            heading_tolerance_rad: 0.1,
            goal_id: 8,
            ..Goal::default()
        }),
    ));
    // Plans of goal 8: 1 for the goal (republished), 2 after a scan, 3 after a pose.
    let first = [
        (1.65, -2.0),
        (2.45, -1.2),
        (3.25, -0.4),
        (4.05, 0.4),
        (4.85, 0.52),
        (6.0, 0.52),
    ];
    ev.push((at(1, 30), Ev::Path(path(at(1, 0), T0, 1, 8, &first))));
    ev.push((
        at(1000, 30),
        Ev::Path(path(at(1000, 0), at(995, 0), 1, 8, &first)),
    ));
    let second = [(3.1, -2.0), (6.0, -2.0), (6.0, 0.52)];
    ev.push((
        at(2950, 30),
        Ev::Path(path(at(2950, 0), at(2921, 0), 2, 8, &second)),
    ));
    ev.push((
        at(3500, 30),
        Ev::Path(path(at(3500, 0), at(3495, 0), 2, 8, &second)),
    ));
    let third = [(4.15, -2.0), (6.0, -2.0), (6.0, 0.52)];
    ev.push((
        at(5000, 30),
        Ev::Path(path(at(5000, 0), at(4995, 0), 3, 8, &third)),
    ));
    // Grids: free; then the unknown obstacle's cells (and some inflation around them) marked;
    // then the same grid again.
    if opt.grids {
        ev.push((at(-100, 30), Ev::Grid(grid(at(-100, 0), &[]))));
        let mut marked = unknown_cells();
        marked.extend([(8, 10), (8, 11), (11, 11), (9, 13), (10, 9)]);
        ev.push((at(2900, 30), Ev::Grid(grid(at(2900, 0), &marked))));
        ev.push((at(2940, 30), Ev::Grid(grid(at(2940, 0), &marked))));
    }
    // Drive status.
    for j in 0..17 {
        let t = 1000 * j;
        let s = at(t, 0);
        let mut d = DriveStatus {
            header: header(j as u64, s, s),
            ..DriveStatus::default()
        };
        d.drives[RIGHT].node_id = 1;
        d.drives[LEFT].node_id = 2;
        d.drives[RIGHT].cia402_state = Cia402State::OperationEnabled.code();
        d.drives[LEFT].cia402_state = Cia402State::OperationEnabled.code();
        ev.push((s + 30_000, Ev::Drive(d)));
    }
    ev.sort_by_key(|(t, _)| *t);
    ev
}

/// Pushes `events` into a recording, in order.
pub fn record(events: &[(u64, Ev)]) -> Recording {
    let mut rec = Recording::new();
    for (t, e) in events {
        let t = *t;
        match e {
            Ev::Truth(s) => rec.push(t, TopicSample::GroundTruth(s)),
            Ev::Odom(s) => rec.push(t, TopicSample::WheelOdometry(s)),
            Ev::Pose(s) => rec.push(t, TopicSample::PoseEstimate(s)),
            Ev::Nav(s) => rec.push(t, TopicSample::NavPose(s)),
            Ev::Scan(s) => rec.push(t, TopicSample::LaserScan(s)),
            Ev::Map(s) => rec.push(t, TopicSample::LandmarkMap(s)),
            Ev::Path(s) => rec.push(t, TopicSample::Path(s)),
            Ev::Goal(s) => rec.push(t, TopicSample::Goal(s)),
            Ev::Cmd(s) => rec.push(t, TopicSample::WheelCommand(s)),
            Ev::Drive(s) => rec.push(t, TopicSample::DriveStatus(s)),
            Ev::Grid(s) => rec.push(t, TopicSample::OccupancyGrid(s)),
            Ev::Receipt(o, r) => rec.push_command_receipt(*o, *r),
        }
    }
    rec
}

/// The synthetic recording.
pub fn recording(opt: Options) -> Recording {
    record(&events(opt))
}
