//! The controller process, started as a separate OS process in a private IPC domain: a
//! Path, and PoseEstimates that follow its commands through a small kinematic simulation
//! here (`agv_model::integrate_twist` with the commanded wheel speeds, over the real time
//! between two poses), until the goal is reached; a path with no route stops it; poses that
//! stop coming give a Stop command in state Stale. Every wait has a watchdog; nothing is
//! asserted about wall-clock time.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, DOMAIN_ENV, Subscriber, Topic};
use agv_ipc_types::{
    CommandMode, LEFT, Path, PathPoint, PathStatus, PoseEstimate, PoseStatus, RIGHT, TrackingState,
    WheelCommand,
};
use agv_model::{DiffDrive, Pose2, Wheels, integrate_twist, wrap_angle};
use agv_testkit::{Proc, recv_until, shm};

const WATCHDOG: Duration = Duration::from_secs(60);
const DRIVE: DiffDrive = DiffDrive {
    wheel_radius: 0.09,
    half_track: 0.3,
};

fn write_config(name: &str, text: &str) -> PathBuf {
    let dir = agv_testkit::temp_dir(&format!("controller-test-{name}"));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Receives until `pred` holds; panics after the watchdog.
fn wait_for<T: Topic>(sub: &Subscriber<T>, what: &str, pred: impl FnMut(&T) -> bool) -> T {
    recv_until(sub, what, WATCHDOG, pred)
}

fn path(plan_id: u32, status: PathStatus, points: &[(f64, f64)], goal_theta: f64) -> Path {
    let mut p = Path {
        plan_id,
        goal_id: 1,
        status: status.code(),
        count: points.len() as u32,
        goal_theta,
        ..Path::default()
    };
    for (slot, &(x, y)) in p.points.iter_mut().zip(points) {
        *slot = PathPoint { x, y };
    }
    p
}

/// The vehicle in the test: it moves under the last command between two poses.
struct Sim<'a> {
    poses: &'a agv_ipc::Publisher<PoseEstimate>,
    commands: &'a Subscriber<WheelCommand>,
    pose: Pose2,
    wheels: Wheels,
    last: Instant,
    /// Stop commands of a missed deadline seen while waiting (the test machine was slow).
    late: u32,
}

impl Sim<'_> {
    /// Moves the vehicle under the current wheel speeds for the time since the last cycle,
    /// publishes its pose, and returns the command that answers it.
    fn cycle(&mut self) -> WheelCommand {
        std::thread::sleep(Duration::from_millis(10));
        let dt = self.last.elapsed().as_secs_f64();
        self.last = Instant::now();
        let twist = DRIVE.twist(self.wheels);
        let steps = (dt / 0.001).ceil().max(1.0) as usize;
        for _ in 0..steps {
            self.pose = integrate_twist(self.pose, twist, dt / steps as f64);
        }
        let mut p = PoseEstimate {
            x: self.pose.x,
            y: self.pose.y,
            theta: self.pose.theta,
            status: PoseStatus::Tracking.code(),
            ..PoseEstimate::default()
        };
        p.header.origin_ns = monotonic_ns();
        self.poses.publish(&p).unwrap();
        let origin = p.header.origin_ns;
        let late = &mut self.late;
        let cmd = wait_for(self.commands, "the command of a pose", |c| {
            if c.header.origin_ns == origin {
                return true;
            }
            assert_eq!(c.tracking(), Some(TrackingState::Stale), "{c:?}");
            *late += 1;
            false
        });
        self.wheels = if cmd.mode() == Some(CommandMode::Run) {
            Wheels {
                right: cmd.wheel_speed_rad_s[RIGHT],
                left: cmd.wheel_speed_rad_s[LEFT],
            }
        } else {
            // The drives stop on Stop (here at once).
            Wheels::default()
        };
        cmd
    }
}

#[test]
fn tracks_a_path_to_the_goal_stops_without_a_route_and_on_stale_poses() {
    let domain = format!("tct{}", std::process::id());
    let cfg = write_config(
        "run",
        // A pose deadline of 0.2 s leaves room for a slow test machine.
        "schema_version = 1\n[control]\nperiod_s = 0.01\ncommand_timeout_s = 0.2\npose_timeout_s = 0.2\n",
    );
    let bus = Bus::open_in("controller-test", Some(&domain)).unwrap();
    let pose_pub = bus.publisher::<PoseEstimate>().unwrap();
    let path_pub = bus.publisher::<Path>().unwrap();
    let commands = bus.subscriber::<WheelCommand>().unwrap();
    let mut controller = Proc::spawn(
        "controller",
        Command::new(env!("CARGO_BIN_EXE_controller"))
            .args(["--config", cfg.to_str().unwrap()])
            .env(DOMAIN_ENV, &domain),
    );

    // Before any pose it commands Stop, state Stale, at every missed deadline.
    let c = wait_for(&commands, "a first command", |_| true);
    assert_eq!(c.mode(), Some(CommandMode::Stop));
    assert_eq!(c.tracking(), Some(TrackingState::Stale));
    assert_eq!(c.wheel_speed_rad_s, [0.0, 0.0]);

    // A 1 m path, the vehicle 10 cm to its right.
    let goal = (1.0, 0.0);
    path_pub
        .publish(&path(3, PathStatus::Valid, &[(0.0, 0.0), goal], 0.0))
        .unwrap();
    let mut sim = Sim {
        poses: &pose_pub,
        commands: &commands,
        pose: Pose2 {
            x: 0.0,
            y: -0.1,
            theta: 0.0,
        },
        wheels: Wheels::default(),
        last: Instant::now(),
        late: 0,
    };
    let deadline = Instant::now() + WATCHDOG;
    let start = sim.pose;
    // Where the vehicle was at the first Tracking command, and the extremes of its way to
    // the goal (the path is the x axis from 0 to 1 m, the start 10 cm to its right).
    let mut first_tracking: Option<Pose2> = None;
    let (mut max_y, mut min_x, mut max_x) = (start.y, start.x, start.x);
    let reached = loop {
        assert!(
            Instant::now() < deadline,
            "the goal was not reached: {:?}",
            sim.pose
        );
        let c = sim.cycle();
        max_y = max_y.max(sim.pose.y);
        min_x = min_x.min(sim.pose.x);
        max_x = max_x.max(sim.pose.x);
        assert_eq!(c.plan_id, 3);
        match c.tracking() {
            Some(TrackingState::Tracking) => {
                first_tracking.get_or_insert(sim.pose);
                assert_eq!(c.mode(), Some(CommandMode::Run));
                let w = DRIVE.twist(Wheels {
                    right: c.wheel_speed_rad_s[RIGHT],
                    left: c.wheel_speed_rad_s[LEFT],
                });
                assert!((w.v - c.v).abs() < 1e-9 && (w.omega - c.omega).abs() < 1e-9);
                assert!(c.wheel_speed_rad_s.iter().all(|w| w.abs() <= 8.0));
            }
            Some(TrackingState::GoalReached) => break c,
            // A pose that arrived late (a slow machine): stopped for that cycle.
            Some(TrackingState::Stale) => sim.late += 1,
            other => panic!("unexpected state {other:?}: {c:?}"),
        }
    };
    // The goal was reached by tracking the path from the start: the first Tracking command
    // found the vehicle where it started, and on its way it converged onto the path without
    // overshooting it by half the initial offset, never backed up and never passed the
    // goal. (How many cycles that takes depends on the machine's pace: not asserted.)
    let first = first_tracking.expect("no Tracking command before the goal");
    let from_start = (first.x - start.x).hypot(first.y - start.y);
    assert!(from_start < 0.01, "first Tracking command at {first:?}");
    assert!(max_y < 0.05, "overshot the path to y = {max_y} m");
    assert!(min_x > start.x - 0.01, "backed up to x = {min_x} m");
    assert!(max_x < goal.0 + 0.03, "passed the goal to x = {max_x} m");
    assert_eq!(reached.mode(), Some(CommandMode::Stop));
    let error = (sim.pose.x - goal.0).hypot(sim.pose.y - goal.1);
    assert!(error <= 0.03, "goal missed by {error} m: {:?}", sim.pose);
    assert!(wrap_angle(sim.pose.theta).abs() <= 0.05, "{:?}", sim.pose);
    assert!(reached.e1.abs() < 0.05 && reached.e2.abs() < 0.05 && reached.e3.abs() < 0.05);

    // A new path: tracking again; then a replan that found no route: Idle, Stop.
    path_pub
        .publish(&path(4, PathStatus::Valid, &[goal, (3.0, 0.0)], 0.0))
        .unwrap();
    let deadline = Instant::now() + WATCHDOG;
    loop {
        assert!(Instant::now() < deadline, "the new path was not followed");
        let c = sim.cycle();
        if c.plan_id == 4 && c.tracking() == Some(TrackingState::Tracking) {
            assert_eq!(c.mode(), Some(CommandMode::Run));
            if c.v > 0.05 {
                break;
            }
        }
    }
    path_pub
        .publish(&path(5, PathStatus::NoPath, &[], 0.0))
        .unwrap();
    let deadline = Instant::now() + WATCHDOG;
    let idle = loop {
        assert!(
            Instant::now() < deadline,
            "the path without a route was not taken"
        );
        let c = sim.cycle();
        if c.plan_id == 5 {
            break c;
        }
        assert_eq!(c.plan_id, 4);
    };
    assert_eq!(idle.tracking(), Some(TrackingState::Idle), "{idle:?}");
    assert_eq!(idle.mode(), Some(CommandMode::Stop));

    // The poses stop: a Stop command in state Stale, zero wheel speeds.
    let last_origin = {
        let c = sim.cycle();
        c.header.origin_ns
    };
    let stale = wait_for(&commands, "a Stop command once the poses stop", |c| {
        c.tracking() == Some(TrackingState::Stale)
    });
    assert_eq!(stale.mode(), Some(CommandMode::Stop));
    assert_eq!(stale.wheel_speed_rad_s, [0.0, 0.0]);
    assert_eq!((stale.v, stale.omega), (0.0, 0.0));
    assert_eq!(stale.plan_id, 5);
    // It names the last pose it had: the one whose age made it stale.
    assert_eq!(stale.header.origin_ns, last_origin);

    let status = controller.sigterm_and_wait(WATCHDOG);
    assert!(status.success(), "{status}");
    eprintln!("late poses while tracking: {}", sim.late);
    drop((pose_pub, path_pub, commands, bus));
    shm::assert_clean(&domain);
    let _ = std::fs::remove_dir_all(cfg.parent().unwrap());
}

#[test]
fn a_bad_configuration_exits_2_with_one_line() {
    let path = write_config("bad", "schema_version = 1\n[controller]\nk2 = -6.0\n");
    let out = Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(["--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.toml:3: controller.k2"), "{err}");
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}
