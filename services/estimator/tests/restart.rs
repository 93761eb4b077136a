//! The estimator SIGKILLed while the simulated vehicle drives, restarted 0.5 s later as the
//! launcher does: it takes its checkpoint back, integrates the motion of the gap from the
//! encoders and resumes within 5 cm of the truth (the truth read only here, in the test).
//!
//! The processes: agv-sim (the hardware: the paper's hall, the LMS151 on loopback TCP, the
//! drives on the user-space CAN bus), can-driver, laser-driver and the estimator, in a
//! private IPC domain; the test is the controller (wheel commands: a gentle arc). The
//! workspace binaries are found next to this test's executable (target/<profile>/), which
//! `cargo build --workspace` (tests/run) builds.

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV, Subscriber};
use agv_ipc_types::{CommandMode, PoseEstimate, PoseStatus, WheelCommand, rig::GroundTruth};
use agv_model::{Pose2, wrap_angle};
use agv_testkit::{Lines, Proc, wait_until};

/// Every wait of the test.
const WATCHDOG: Duration = Duration::from_secs(90);
/// The wheel speeds of the drive (right, left), rad/s: 0.28 m/s on a 9 m radius to the left,
/// clear of the hall's obstacles from the start pose.
const ARC: [f64; 2] = [3.2, 3.0];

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

fn truth_pose(t: &GroundTruth) -> Pose2 {
    Pose2 {
        x: t.x,
        y: t.y,
        theta: t.theta,
    }
}

fn pose_of(p: &PoseEstimate) -> Pose2 {
    Pose2 {
        x: p.x,
        y: p.y,
        theta: p.theta,
    }
}

fn distance(a: Pose2, b: Pose2) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}

/// The newest sample of `sub` (draining its queue), if any came.
fn newest<T: agv_ipc::Topic>(sub: &Subscriber<T>, last: &mut Option<T>) {
    while let Some(s) = sub.try_recv().unwrap() {
        *last = Some(*s);
    }
}

#[test]
fn a_killed_estimator_resumes_within_5_cm_of_the_truth() {
    let id = std::process::id();
    let domain = format!("trst{id}");
    let dir = agv_testkit::temp_dir("estimator-restart");
    let port = free_port();
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        format!(
            "schema_version = 1\n[estimator]\ncheckpoint_path = \"{}\"\n[start]\nx = 1.65\ny = -2.0\ntheta = 0.0\n[devices.laser]\naddress = \"127.0.0.1:{port}\"\nreconnect_min_s = 0.1\nreconnect_max_s = 0.5\n[devices.can]\ninterface = \"user:rst{id}\"\n[devices.nav200]\nport = \"{}\"\n",
            dir.join("estimator.ckpt").display(),
            dir.join("nav200.pty").display()
        ),
    )
    .unwrap();
    let cfg_s = cfg.to_str().unwrap().to_string();
    let world = repo().join("services/world/worlds/paper-hall.toml");

    let bus = Bus::open_in("estimator-restart-test", Some(&domain)).unwrap();
    let truth = bus.subscriber::<GroundTruth>().unwrap();
    let poses = bus.subscriber::<PoseEstimate>().unwrap();
    let commands = bus.publisher::<WheelCommand>().unwrap();
    let spawn = |name: &'static str, args: &[&str]| {
        Proc::spawn(
            name,
            Command::new(workspace_bin(name))
                .args(args)
                .env(DOMAIN_ENV, &domain),
        )
        .terminate_on_drop(Duration::from_secs(10))
    };
    let laser_addr = format!("127.0.0.1:{port}");
    // The CoLa-A server too on a free port: its default (2111) may be another test's.
    let cola_a = format!("127.0.0.1:{}", free_port());
    let _sim = spawn(
        "agv-sim",
        &[
            "--world",
            world.to_str().unwrap(),
            "--config",
            &cfg_s,
            "--laser-cola-b",
            &laser_addr,
            "--laser-cola-a",
            &cola_a,
            "--duration",
            "120",
        ],
    );
    let _laser = spawn("laser-driver", &["--config", &cfg_s]);
    let _can = spawn("can-driver", &["--config", &cfg_s]);
    let start_estimator = || {
        let mut p = Proc::spawn(
            "estimator",
            Command::new(env!("CARGO_BIN_EXE_estimator"))
                .args(["--config", &cfg_s])
                .env(DOMAIN_ENV, &domain)
                .env("RUST_LOG", "info")
                .stderr(Stdio::piped()),
        )
        .terminate_on_drop(Duration::from_secs(10));
        let log = Lines::read("estimator stderr", p.take_stderr());
        (p, log)
    };
    let (mut estimator, first_log) = start_estimator();
    first_log.wait_for("first start (no checkpoint)", WATCHDOG);

    // The estimator tracks at rest (landmarks seen), before the drive.
    let mut last_truth = None;
    let mut last_pose: Option<PoseEstimate> = None;
    wait_until("a Tracking estimate at rest", WATCHDOG, || {
        newest(&poses, &mut last_pose);
        last_pose.is_some_and(|p| p.status() == Some(PoseStatus::Tracking))
    });
    let drive = || {
        commands
            .publish(&WheelCommand {
                wheel_speed_rad_s: ARC,
                mode: CommandMode::Run.code(),
                ..WheelCommand::default()
            })
            .unwrap();
    };
    newest(&truth, &mut last_truth);
    let start = truth_pose(&last_truth.expect("no ground truth"));
    let from_start = |t: &Option<GroundTruth>| t.map_or(0.0, |t| distance(truth_pose(&t), start));

    // 1. Drive 0.7 m, the estimator running (and writing its checkpoint).
    let deadline = Instant::now() + WATCHDOG;
    while from_start(&last_truth) < 0.7 {
        assert!(Instant::now() < deadline, "did not drive 0.7 m");
        drive();
        std::thread::sleep(Duration::from_millis(10));
        newest(&truth, &mut last_truth);
        newest(&poses, &mut last_pose);
    }
    let before = last_pose.unwrap();
    assert_eq!(before.status(), Some(PoseStatus::Tracking), "{before:?}");
    let err_before = distance(pose_of(&before), truth_pose(&last_truth.unwrap()));

    // 2. SIGKILL; the vehicle drives on (the test is its controller) 0.5 s, the launcher's
    // restart delay, and the start-up of the new estimator.
    estimator.kill();
    drop(first_log);
    let killed_at = from_start(&last_truth);
    let until = Instant::now() + Duration::from_millis(500);
    while Instant::now() < until {
        drive();
        std::thread::sleep(Duration::from_millis(10));
    }
    let (_estimator, log) = start_estimator();
    let line = log.wait_for("checkpoint taken back", WATCHDOG);
    assert!(line.contains("estimator.ckpt"), "{line}");
    // The first estimates after the restart: Initialising until the first odometry, then
    // the pose where the vehicle is, while it still drives.
    last_pose = None;
    let resumed = {
        let deadline = Instant::now() + WATCHDOG;
        loop {
            assert!(
                Instant::now() < deadline,
                "no estimate with a pose after the restart"
            );
            drive();
            std::thread::sleep(Duration::from_millis(10));
            newest(&truth, &mut last_truth);
            if let Some(p) = poses.try_recv().unwrap()
                && p.status() != Some(PoseStatus::Initialising)
            {
                break (*p, last_truth.unwrap());
            }
        }
    };
    log.wait_for("resumed from the checkpoint", WATCHDOG);
    let moved_in_gap = from_start(&Some(resumed.1)) - killed_at;
    // The truth read at (about) the estimate's time; driving at 0.28 m/s, a few ms apart.
    let err_resumed = distance(pose_of(&resumed.0), truth_pose(&resumed.1));

    // 3. Drive on 0.5 m, then stop and compare at rest.
    let at = from_start(&last_truth);
    let deadline = Instant::now() + WATCHDOG;
    while from_start(&last_truth) < at + 0.5 {
        assert!(
            Instant::now() < deadline,
            "did not drive on after the restart"
        );
        drive();
        std::thread::sleep(Duration::from_millis(10));
        newest(&truth, &mut last_truth);
        newest(&poses, &mut last_pose);
    }
    wait_until("the vehicle at rest", WATCHDOG, || {
        commands.publish(&WheelCommand::default()).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        newest(&truth, &mut last_truth);
        newest(&poses, &mut last_pose);
        last_truth.is_some_and(|t| t.v.abs() < 1e-3 && t.omega.abs() < 1e-3)
    });
    // Half a second at rest, so that the estimate is of the resting vehicle.
    let until = Instant::now() + Duration::from_millis(500);
    while Instant::now() < until {
        commands.publish(&WheelCommand::default()).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        newest(&truth, &mut last_truth);
        newest(&poses, &mut last_pose);
    }
    let rest = last_pose.unwrap();
    let t = truth_pose(&last_truth.unwrap());
    let err_rest = distance(pose_of(&rest), t);
    let heading_rest = wrap_angle(rest.theta - t.theta);
    println!(
        "error before the kill {err_before:.4} m; vehicle moved {moved_in_gap:.3} m while the estimator was dead; resumed {err_resumed:.4} m off; at rest {err_rest:.4} m, {heading_rest:.4} rad off; status {:?}",
        rest.status()
    );
    assert!(
        moved_in_gap > 0.1,
        "the vehicle did not move in the gap: {moved_in_gap} m"
    );
    assert!(
        err_resumed < 0.05,
        "resumed {err_resumed:.3} m from the truth"
    );
    assert!(
        err_rest < 0.05,
        "at rest {err_rest:.3} m from the truth: {rest:?} vs {t:?}"
    );
    assert!(heading_rest.abs() < 0.05, "heading {heading_rest} rad off");
    assert!(
        matches!(
            rest.status(),
            Some(PoseStatus::Tracking | PoseStatus::DeadReckoning)
        ),
        "{rest:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
