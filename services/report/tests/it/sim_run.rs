//! A closed-loop run in the paper's hall: agv-sim's vehicle (drives, slip), laser scans,
//! NAV200 and encoders; a backstepping tracker (eq. 40, Table 1 gains) on a reference moving
//! along the plan; a stand-in for SLAM (the truth plus a slowly wandering error); a replan
//! north of the unknown crate once the laser sees it. It checks the report is plausible end
//! to end and leaves the pictures, report and MCAP in the test's target directory to look at.

use std::f64::consts::PI;

use agv_ipc_types::*;

use agv_ipc_types::rig::GroundTruth;
use agv_model::{Pose2, Twist, wrap_angle};
use agv_report::mcap::{McapOptions, write_recording_file};
use agv_report::report::DetectionSource;
use agv_report::{Recording, Report, ReportParams, write_plots};
use agv_sim::geometry::Vec2;
use agv_sim::{Layer, Nav200Reading, Sim, World};

use crate::plots::out_dir;

const T0: u64 = 500_000_000_000;

/// A small deterministic generator (xorshift), for the stand-in SLAM's error and latencies.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        (0..12).map(|_| self.uniform()).sum::<f64>() - 6.0
    }
}

fn header(seq: u64, stamp: u64, origin: u64) -> Header {
    Header {
        seq,
        stamp_ns: stamp,
        origin_ns: origin,
    }
}

/// A reference moving along a polyline at constant speed (eq. 35, continuous version).
struct Reference {
    pts: Vec<(f64, f64)>,
    s: f64,
    theta: f64,
}

impl Reference {
    fn new(pts: Vec<(f64, f64)>) -> Self {
        let theta = (pts[1].1 - pts[0].1).atan2(pts[1].0 - pts[0].0);
        Reference { pts, s: 0.0, theta }
    }
    fn length(&self) -> f64 {
        self.pts
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .sum()
    }
    /// Advances by `ds`; returns the reference pose and its turn rate over `dt`.
    fn advance(&mut self, ds: f64, dt: f64) -> (Pose2, f64) {
        self.s = (self.s + ds).min(self.length());
        let mut left = self.s;
        let mut p = *self.pts.last().unwrap();
        let mut th = self.theta;
        for w in self.pts.windows(2) {
            let l = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
            th = (w[1].1 - w[0].1).atan2(w[1].0 - w[0].0);
            if left <= l {
                let f = left / l;
                p = (
                    w[0].0 + f * (w[1].0 - w[0].0),
                    w[0].1 + f * (w[1].1 - w[0].1),
                );
                break;
            }
            left -= l;
        }
        let omega = wrap_angle(th - self.theta) / dt;
        self.theta = th;
        (
            Pose2 {
                x: p.0,
                y: p.1,
                theta: th,
            },
            omega,
        )
    }
}

fn grid_sample(world: &World, stamp: u64, with_unknown: bool) -> Box<OccupancyGrid> {
    let res = 0.4;
    let known = agv_sim::OccupancyGrid::rasterise(world, res, Layer::Known).expect("grid");
    let unknown = agv_sim::OccupancyGrid::rasterise(world, res, Layer::Unknown).expect("grid");
    let (w, h) = (known.width, known.height);
    let occ = |g: &agv_sim::OccupancyGrid, i: usize| g.cells[i] == agv_sim::export::Cell::Occupied;
    let mut g = Box::<OccupancyGrid>::default();
    g.header = header(0, stamp, stamp);
    g.resolution_m = res;
    g.origin_x = known.origin.x;
    g.origin_y = known.origin.y;
    g.width = w as u32;
    g.height = h as u32;
    // Occupied cells inflated by 2 cells (the planner's 5 x 5 block at 0.4 m).
    for row in 0..h {
        for col in 0..w {
            let mut blocked = false;
            for dr in -2i64..=2 {
                for dc in -2i64..=2 {
                    let (r, c) = (row as i64 + dr, col as i64 + dc);
                    if r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w {
                        let i = r as usize * w + c as usize;
                        blocked |= occ(&known, i) || (with_unknown && occ(&unknown, i));
                    }
                }
            }
            g.cells[row * w + col] = if blocked { CELL_OCCUPIED } else { CELL_FREE };
        }
    }
    g
}

fn run() -> (Recording, World) {
    let world = World::paper_hall().expect("paper hall");
    let mut sim = Sim::new(world.clone());
    let mut rec = Recording::new();
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
    let dt = 0.01;
    let counts_per_rad = world.drives.counts_per_rad();
    let (k1, k2, k3, v_r) = (0.7, 6.0, 0.5, 0.3);
    let unknown: Vec<_> = world
        .obstacles
        .iter()
        .filter(|o| !o.known)
        .map(|o| o.shape.clone())
        .collect();

    // The goal at t = 0.5 s, the first plan straight through the unknown crate.
    let goal_t = T0 + 500_000_000;
    let goal = Goal {
        header: header(0, goal_t, goal_t),
        x: world.goal.x,
        y: world.goal.y,
        theta: world.goal.theta,
        position_tolerance_m: 0.05,
        heading_tolerance_rad: 0.05,
        goal_id: 1,
        ..Goal::default()
    };
    let path_sample = |stamp: u64, origin: u64, plan_id: u32, pts: &[(f64, f64)]| {
        let mut p = Box::<Path>::default();
        p.header = header(u64::from(plan_id), stamp, origin);
        p.plan_id = plan_id;
        p.goal_id = 1;
        p.status = PathStatus::Valid.code();
        p.goal_theta = world.goal.theta;
        p.count = pts.len() as u32;
        for (i, &(x, y)) in pts.iter().enumerate() {
            p.points[i] = PathPoint { x, y };
        }
        p
    };
    let mut reference: Option<Reference> = None;
    let mut plan_id = 0u32;
    let mut replanned = false;
    let mut slam_err = (0.0f64, 0.0f64, 0.0f64);
    let mut reached_at: Option<u64> = None;
    let mut state = TrackingState::Idle;
    rec.push_occupancy_grid(T0, &grid_sample(&world, T0, false));

    for k in 0..9000u64 {
        let now = T0 + k * 10_000_000;
        if reached_at.is_some_and(|t| now > t + 4_000_000_000) {
            break;
        }
        // SYNC: the drives' positions, then the ground truth.
        let truth = sim.pose();
        let c = sim.vehicle.encoder_counts();
        let mut odo = WheelOdometry {
            header: header(k, now + 300_000, now),
            sync_counter: k as u32,
            ..WheelOdometry::default()
        };
        odo.wheels[RIGHT].position_rad = f64::from(c.right) / counts_per_rad;
        odo.wheels[LEFT].position_rad = f64::from(c.left) / counts_per_rad;
        rec.push_ground_truth(
            now + 20_000,
            &GroundTruth {
                header: header(k, now, now),
                sim_time_s: sim.vehicle.time(),
                x: truth.x,
                y: truth.y,
                theta: truth.theta,
                collision: u8::from(sim.vehicle.in_collision()),
                ..GroundTruth::default()
            },
        );
        rec.push_wheel_odometry(now + 350_000, &odo);
        if k == 50 {
            rec.push_goal(goal_t + 40_000, &goal);
            plan_id = 1;
            let pts = [(world.start.x, world.start.y), (world.goal.x, world.goal.y)];
            rec.push_path(
                goal_t + 2_000_000,
                &path_sample(goal_t + 1_900_000, goal_t, plan_id, &pts),
            );
            reference = Some(Reference::new(pts.to_vec()));
            state = TrackingState::Tracking;
        }

        // The stand-in SLAM: truth plus an error wandering within about 1 cm.
        slam_err.0 = 0.98 * slam_err.0 + 0.0015 * noise.gauss();
        slam_err.1 = 0.98 * slam_err.1 + 0.0015 * noise.gauss();
        slam_err.2 = 0.98 * slam_err.2 + 0.0008 * noise.gauss();
        let est = Pose2 {
            x: truth.x + slam_err.0,
            y: truth.y + slam_err.1,
            theta: wrap_angle(truth.theta + slam_err.2),
        };
        rec.push_pose_estimate(
            now + 900_000,
            &PoseEstimate {
                header: header(k, now + 850_000, now),
                x: est.x,
                y: est.y,
                theta: est.theta,
                status: PoseStatus::Tracking.code(),
                landmark_count: 12,
                ..PoseEstimate::default()
            },
        );

        // The laser, at 25 Hz; the replan once it sees the unknown crate within 1.5 m.
        if k % 4 == 1 {
            let scan = sim.scan();
            let mut s = Box::<LaserScan>::default();
            s.header = header(k / 4, now + 2_000_000, now + 2_000_000);
            s.start_angle_rad = world.laser.first_angle();
            s.angle_step_rad = world.laser.resolution_deg.to_radians();
            s.scan_period_s = 0.04;
            s.range_max_m = 50.0;
            s.count = scan.ranges.len() as u32;
            let d = world.laser.offset_m;
            let mut sees = false;
            for (i, (&r, &inten)) in scan.ranges.iter().zip(&scan.intensities).enumerate() {
                s.ranges[i] = r as f32;
                s.intensities[i] = inten;
                if r > 0.0 && r < 1.5 {
                    let a = truth.theta + world.laser.beam_angle(i);
                    let p = Vec2::new(
                        truth.x + d * truth.theta.cos() + r * a.cos(),
                        truth.y + d * truth.theta.sin() + r * a.sin(),
                    );
                    sees |= unknown.iter().any(|u| u.distance_to_point(p) < 0.05);
                }
            }
            rec.push_laser_scan(now + 2_100_000, &s);
            let mut map = Box::<LandmarkMap>::default();
            map.header = header(k / 4, now + 4_000_000, now + 2_000_000);
            for (i, p) in world.poles.iter().enumerate() {
                let c = p.shape.bound().center;
                map.landmarks[i] = Landmark {
                    id: i as u32,
                    sightings: (k / 4) as u32,
                    x: c.x + 0.02 * ((i as f64) * 1.7).sin(),
                    y: c.y + 0.02 * ((i as f64) * 2.3).cos(),
                    covariance: [1e-4, 0.0, 0.0, 1e-4],
                };
            }
            map.count = world.poles.len() as u32;
            rec.push_landmark_map(now + 4_100_000, &map);
            if sees && !replanned && reference.is_some() {
                replanned = true;
                plan_id = 2;
                let pts = vec![
                    (est.x, est.y),
                    (3.4, -0.6),
                    (5.6, -0.6),
                    (world.goal.x, world.goal.y),
                ];
                let origin = now + 2_000_000;
                rec.push_occupancy_grid(
                    now + 5_000_000,
                    &grid_sample(&world, now + 4_900_000, true),
                );
                rec.push_path(
                    now + 6_000_000,
                    &path_sample(now + 5_900_000, origin, plan_id, &pts),
                );
                reference = Some(Reference::new(pts));
            }
        }

        // The NAV200 at 8 Hz.
        if k % 12 == 3 {
            let nav = match sim.measure_nav200() {
                Nav200Reading::Position { pose, reflectors } => NavPose {
                    header: header(k, now + 6_000_000, now + 5_000_000),
                    x: pose.x,
                    y: pose.y,
                    theta: pose.theta,
                    quality: 95,
                    reflectors: reflectors.len() as u8,
                    valid: 1,
                    ..NavPose::default()
                },
                Nav200Reading::NoPosition { .. } => NavPose {
                    header: header(k, now + 6_000_000, now + 5_000_000),
                    valid: 0,
                    ..NavPose::default()
                },
            };
            rec.push_nav_pose(now + 6_050_000, &nav);
        }

        // The tracker (eqs. 36 and 40) on the estimate.
        let mut twist = Twist::default();
        let mut e = (0.0, 0.0, 0.0);
        if let Some(r) = reference.as_mut() {
            if state == TrackingState::Tracking {
                let (p_r, omega_r) = r.advance(v_r * dt, dt);
                let at_end = r.s >= r.length() - 1e-9;
                let (dx, dy) = (p_r.x - est.x, p_r.y - est.y);
                let (s, c) = est.theta.sin_cos();
                e = (
                    c * dx + s * dy,
                    -s * dx + c * dy,
                    wrap_angle(p_r.theta - est.theta),
                );
                let vr = if at_end { 0.0 } else { v_r };
                twist = Twist {
                    v: vr * e.2.cos() + k1 * e.0,
                    omega: if at_end { 0.0 } else { omega_r } + k2 * vr * e.1 + k3 * e.2.sin(),
                };
                if at_end && e.0.hypot(e.1) < 0.03 {
                    state = TrackingState::GoalReached;
                    reached_at = Some(now);
                }
            }
            if state == TrackingState::GoalReached {
                // Turn on the spot to the goal heading.
                let err = wrap_angle(world.goal.theta - est.theta);
                twist = Twist {
                    v: 0.0,
                    omega: (0.8 * err).clamp(-0.5, 0.5),
                };
            }
        }
        sim.vehicle.command_twist(twist);
        let origin = now;
        let cmd = WheelCommand {
            header: header(k, origin + 250_000, origin),
            v: twist.v,
            omega: twist.omega,
            e1: e.0,
            e2: e.1,
            e3: e.2,
            plan_id,
            mode: CommandMode::Run.code(),
            tracking: state.code(),
            ..WheelCommand::default()
        };
        rec.push_wheel_command(origin + 300_000, &cmd);
        let latency_ns =
            60_000 + (noise.uniform() * 40_000.0) as u64 + if k % 97 == 0 { 150_000 } else { 0 };
        rec.push_command_receipt(origin, origin + 250_000 + latency_ns);
        sim.step(dt).expect("step");
    }
    (rec, world)
}

#[test]
fn paper_hall_closed_loop() {
    let (rec, world) = run();
    let r = Report::compute(&rec, &world, &ReportParams::default());
    let text = r.summary_text();
    println!("{text}");
    let dir = out_dir("agv-report-paper-hall");
    write_plots(&dir, &rec, &world, &r).expect("plots");
    std::fs::write(dir.join("report.json"), r.to_json_pretty()).expect("report.json");
    std::fs::write(dir.join("summary.txt"), &text).expect("summary");
    let stats =
        write_recording_file(&dir.join("run.mcap"), &rec, &McapOptions::default()).expect("mcap");
    println!(
        "wrote {} ({} messages, {} bytes)",
        dir.display(),
        stats.messages,
        stats.bytes
    );

    assert!(r.goal_reached, "{text}");
    assert_eq!(r.replans, 1, "{text}");
    assert!(r.unknown_obstacle_detected, "{text}");
    assert_eq!(r.unknown_obstacle.source, DetectionSource::OccupancyGrid);
    assert!(!r.collision, "{text}");
    assert!(
        r.min_clearance_m.is_some_and(|c| c > 0.05 && c < 1.0),
        "{text}"
    );
    assert!(r.goal_error_m.is_some_and(|e| e < 0.1), "{text}");
    // The stand-in SLAM wanders by about a centimetre; the NAV200 by its 10 mm sigma.
    assert!(
        r.positioning.slam.x_rms_m.is_some_and(|e| e < 0.03),
        "{text}"
    );
    assert!(
        r.positioning.nav200.x_rms_m.is_some_and(|e| e < 0.03),
        "{text}"
    );
    // The encoder drifts (slip) more than SLAM does.
    let drift = r
        .positioning
        .encoder
        .y_max_m
        .unwrap_or(0.0)
        .max(r.positioning.encoder.x_max_m.unwrap_or(0.0));
    assert!(drift > r.positioning.slam.y_max_m.unwrap_or(1.0), "{text}");
    assert!(
        r.latency_us
            .p50
            .is_some_and(|p| (300.0..=360.0).contains(&p)),
        "{text}"
    );
    assert!(r.latency_us.max.is_some_and(|p| p > 450.0), "{text}");
    let _ = PI;
}
