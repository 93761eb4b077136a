//! The simulator's emulated devices through the real client processes: agv-sim, laser-driver
//! and can-driver as separate OS processes on the user-space CAN bus and loopback TCP, in a
//! private IPC domain; their published samples checked against the ground truth.
//!
//! The client binaries are other packages of the workspace: they are found next to this test
//! binary (target/<profile>/), which `cargo test --workspace` / `cargo nextest run
//! --workspace` build first.

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV};
use agv_ipc_types::{
    Cia402State, CommandMode, LEFT, LaserScan, RIGHT, WheelCommand, WheelOdometry, rig::GroundTruth,
};
use agv_model::{DiffDrive, Pose2, Wheels, wrap_angle};
use agv_sim::World;
use agv_testkit::{Proc, shm};

const WATCHDOG: Duration = Duration::from_secs(90);

/// A workspace binary next to this test's executable.
fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(|d| d.parent()).unwrap().to_path_buf();
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not built: run `cargo build --workspace` (tests/run does) before this test",
        path.display()
    );
    path
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn laser_and_wheel_odometry_match_the_ground_truth() {
    let id = std::process::id();
    let domain = format!("tsim{id}");
    let (port_b, port_a) = (free_port(), free_port());
    let dir = std::env::temp_dir().join(format!("agv-sim-e2e-{id}"));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!(
            "schema_version = 1\n[devices.laser]\naddress = \"127.0.0.1:{port_b}\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.5\n[devices.can]\ninterface = \"user:e2e\"\n[devices.nav200]\nport = \"{}\"\n",
            dir.join("nav200.pty").display()
        ),
    )
    .unwrap();
    let world_path = repo().join("services/world/worlds/paper-hall.toml");
    let world = World::load(&world_path).unwrap();

    let bus = Bus::open_in("e2e-test", Some(&domain)).unwrap();
    let scans = bus.subscriber::<LaserScan>().unwrap();
    let odom = bus.subscriber::<WheelOdometry>().unwrap();
    let truth = bus.subscriber::<GroundTruth>().unwrap();
    let commands = bus.publisher::<WheelCommand>().unwrap();

    // Each stopped with SIGTERM when dropped (killed if it has not exited 10 s later).
    let spawn = |name: &'static str, args: &[&str]| {
        Proc::spawn(
            name,
            Command::new(workspace_bin(name))
                .args(args)
                .env(DOMAIN_ENV, &domain),
        )
        .terminate_on_drop(Duration::from_secs(10))
    };
    let (b, a) = (format!("127.0.0.1:{port_b}"), format!("127.0.0.1:{port_a}"));
    let cfg_s = cfg.to_str().unwrap();
    let world_s = world_path.to_str().unwrap();
    let _sim = spawn(
        "agv-sim",
        &[
            "--world",
            world_s,
            "--config",
            cfg_s,
            "--laser-cola-b",
            &b,
            "--laser-cola-a",
            &a,
            "--no-slip",
            "--duration",
            "80",
        ],
    );
    let _laser = spawn("laser-driver", &["--config", cfg_s]);
    let _can = spawn("can-driver", &["--config", cfg_s]);
    let _nav = spawn("nav200-reader", &["--config", cfg_s]);
    let navs = bus.subscriber::<agv_ipc_types::NavPose>().unwrap();

    // 0. NAV200 positions through the pty, within the device's noise of the truth.
    let deadline = Instant::now() + WATCHDOG;
    let mut valid = 0;
    while valid < 5 {
        assert!(Instant::now() < deadline, "no valid NavPose ({valid})");
        if let Some(n) = navs.recv_timeout(Duration::from_millis(200)).unwrap()
            && n.valid == 1
            && let Some(t) = truth.latest().unwrap()
        {
            // At rest: the truth is the start pose; NAV200 noise 10 mm, 0.1 deg (5 sigma).
            assert!(
                (n.x - t.x).abs() < 0.06 && (n.y - t.y).abs() < 0.06,
                "{n:?} vs {t:?}"
            );
            assert!(wrap_angle(n.theta - t.theta).abs() < 0.01, "{n:?} vs {t:?}");
            assert!(n.reflectors >= 3);
            valid += 1;
        }
    }

    // 1. A scan at rest, compared beam by beam with a ray cast from the true pose.
    let deadline = Instant::now() + WATCHDOG;
    let (scan, pose) = loop {
        assert!(Instant::now() < deadline, "no laser scan");
        if let Some(s) = scans.recv_timeout(Duration::from_millis(200)).unwrap()
            && let Some(t) = truth.latest().unwrap()
        {
            break (
                *s,
                Pose2 {
                    x: t.x,
                    y: t.y,
                    theta: t.theta,
                },
            );
        }
    };
    assert_eq!(scan.count, 541);
    let sensor = agv_sim::raycast::sensor_pose(pose, world.laser.offset_m);
    let mut compared = 0;
    for i in (0..541).step_by(10) {
        let angle = sensor.theta + scan.angle(i);
        let expected = agv_sim::cast(
            &world,
            agv_sim::Vec2::new(sensor.x, sensor.y),
            angle,
            world.laser.max_range_m,
        )
        .map_or(0.0, |h| h.range);
        let got = f64::from(scan.ranges[i]);
        if expected > 0.0 && got > 0.0 {
            // Range noise 12 mm (5 sigma) plus the mm rounding of the telegram.
            assert!(
                (got - expected).abs() < 0.07,
                "beam {i}: {got} m, ray cast {expected} m"
            );
            compared += 1;
        }
    }
    assert!(compared > 40, "only {compared} beams compared");

    // 2. Drive: wheel odometry integrated with the vehicle model follows the truth.
    let model = DiffDrive {
        wheel_radius: 0.09,
        half_track: 0.3,
    };
    let mut est: Option<Pose2> = None;
    let mut moved = 0.0;
    let deadline = Instant::now() + WATCHDOG;
    // A sample both drives answered in operation enabled: its positions are current.
    let valid = |o: &WheelOdometry| {
        o.wheels
            .iter()
            .all(|w| w.fault == 0 && w.state() == Some(Cia402State::OperationEnabled))
    };
    // The drives' start-up (retries on a loaded machine) ends before the drive starts, so
    // that every motion of the vehicle is between two valid samples.
    let mut last: WheelOdometry = loop {
        assert!(
            Instant::now() < deadline,
            "no odometry from two enabled drives"
        );
        if let Some(o) = odom.recv_timeout(Duration::from_millis(100)).unwrap()
            && valid(&o)
        {
            break *o;
        }
    };
    let start_truth = loop {
        if let Some(t) = truth.latest().unwrap() {
            break Pose2 {
                x: t.x,
                y: t.y,
                theta: t.theta,
            };
        }
        assert!(Instant::now() < deadline, "no ground truth");
        std::thread::sleep(Duration::from_millis(10));
    };
    // Drive until the true vehicle is DRIVE_M from its start (however long the machine
    // takes), under the watchdog.
    const DRIVE_M: f64 = 0.8;
    let from_start = |p: Pose2| (p.x - start_truth.x).hypot(p.y - start_truth.y);
    let mut final_truth = start_truth;
    while from_start(final_truth) < DRIVE_M || est.is_none() {
        assert!(
            Instant::now() < deadline,
            "drove {:.3} m of {DRIVE_M} m (odometry {}) within the watchdog",
            from_start(final_truth),
            if est.is_some() { "seen" } else { "none" }
        );
        // 4 rad/s right, 3 rad/s left: an arc.
        commands
            .publish(&WheelCommand {
                wheel_speed_rad_s: [4.0, 3.0],
                mode: CommandMode::Run.code(),
                ..WheelCommand::default()
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
        while let Some(o) = odom.try_recv().unwrap() {
            // A sample with a fault (a TPDO missed under load) is skipped; the motion until
            // the next valid one is counted there.
            if valid(&o) {
                let p = est.get_or_insert(start_truth);
                let d = Wheels {
                    right: o.wheels[RIGHT].position_rad - last.wheels[RIGHT].position_rad,
                    left: o.wheels[LEFT].position_rad - last.wheels[LEFT].position_rad,
                };
                moved += model.displacement(d).0.abs();
                *p = model.integrate(*p, d);
                last = *o;
            }
        }
        if let Some(t) = truth.latest().unwrap() {
            final_truth = Pose2 {
                x: t.x,
                y: t.y,
                theta: t.theta,
            };
        }
    }
    // Stop, and wait until both are at rest: the true vehicle's twist below 1 mm/s and
    // 1 mrad/s, then SETTLED odometry samples in a row with no encoder change; compare the
    // last odometry with the truth at rest.
    const SETTLED: u32 = 10;
    let mut truth_at_rest = false;
    let mut unchanged = 0;
    while unchanged < SETTLED {
        assert!(
            Instant::now() < deadline,
            "not at rest within the watchdog (truth at rest: {truth_at_rest}, {unchanged} \
             unchanged odometry samples)"
        );
        commands.publish(&WheelCommand::default()).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        while let Some(o) = odom.try_recv().unwrap() {
            if let Some(p) = est.as_mut()
                && valid(&o)
            {
                let d = Wheels {
                    right: o.wheels[RIGHT].position_rad - last.wheels[RIGHT].position_rad,
                    left: o.wheels[LEFT].position_rad - last.wheels[LEFT].position_rad,
                };
                *p = model.integrate(*p, d);
                // Counted only once the truth is at rest: its encoders change no more.
                unchanged = if truth_at_rest && d.right == 0.0 && d.left == 0.0 {
                    unchanged + 1
                } else {
                    0
                };
                last = *o;
            }
        }
        if let Some(t) = truth.latest().unwrap() {
            final_truth = Pose2 {
                x: t.x,
                y: t.y,
                theta: t.theta,
            };
            truth_at_rest = t.v.abs() < 1e-3 && t.omega.abs() < 1e-3;
        }
    }
    let est = est.unwrap();
    let dist =
        ((final_truth.x - start_truth.x).powi(2) + (final_truth.y - start_truth.y).powi(2)).sqrt();
    println!(
        "drove {moved:.3} m (truth {dist:.3} m); odometry error x {:.4} y {:.4} theta {:.5}",
        est.x - final_truth.x,
        est.y - final_truth.y,
        wrap_angle(est.theta - final_truth.theta)
    );
    assert!(moved > 0.5, "the vehicle did not move: {moved} m");
    // Slip off: the encoder odometry equals the truth within quantisation and the sampling
    // of the two (truth at 100 Hz, odometry once per SYNC).
    assert!(
        (est.x - final_truth.x).abs() < 0.01,
        "x: {} vs {}",
        est.x,
        final_truth.x
    );
    assert!(
        (est.y - final_truth.y).abs() < 0.01,
        "y: {} vs {}",
        est.y,
        final_truth.y
    );
    assert!(wrap_angle(est.theta - final_truth.theta).abs() < 0.01);

    drop((_nav, _can, _laser, _sim));
    drop(navs);
    drop((scans, odom, truth, commands, bus));
    shm::remove_counter(&domain);
}
