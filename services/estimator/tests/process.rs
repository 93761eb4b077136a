//! The estimator process, started as a separate OS process in a private IPC domain, fed
//! with synthetic WheelOdometry (a straight drive, a faulted wheel, a turn) and LaserScans
//! with poles at known places. Every wait has a watchdog; no assertion is about wall-clock
//! time (the samples carry synthetic stamps, the filter runs on them).

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV, Subscriber, Topic};
use agv_ipc_types::{
    LEFT, LandmarkMap, LaserScan, MapSaveOutcome, MapSaveRequest, MapSaveResult, NavPose,
    PoseEstimate, PoseStatus, RIGHT, WheelOdometry, WheelState,
};
use agv_model::{DiffDrive, Pose2, Twist, Wheels, wrap_angle};
use agv_testkit::scan::{Disc, scan_of_discs};
use agv_testkit::{Lines, Proc, recv_until, shm};

const WATCHDOG: Duration = Duration::from_secs(60);
const PERIOD_NS: u64 = 10_000_000;
const LASER_OFFSET: f64 = 0.35;
const POLE_RADIUS: f64 = 0.04;

fn write_config(name: &str, text: &str) -> PathBuf {
    let dir = agv_testkit::temp_dir(&format!("estimator-test-{name}"));
    let path = dir.join(format!("{name}.toml"));
    // The checkpoint in the test's directory, not in the temporary directory's default.
    let ckpt = format!(
        "checkpoint_path = \"{}\"\n",
        dir.join("estimator.ckpt").display()
    );
    // At the end of an [estimator] table (its keys keep their line numbers), or a new one.
    let text = match text.find("[estimator]\n") {
        Some(at) => {
            let end = text[at..].find("\n[").map_or(text.len(), |e| at + e + 1);
            format!("{}{ckpt}{}", &text[..end], &text[end..])
        }
        None => format!("{text}[estimator]\n{ckpt}"),
    };
    std::fs::write(&path, text).unwrap();
    path
}

/// Receives until `pred` holds; panics after the watchdog.
fn wait_for<T: Topic>(sub: &Subscriber<T>, what: &str, pred: impl FnMut(&T) -> bool) -> T {
    recv_until(sub, what, WATCHDOG, pred)
}

/// A scan from the scanner of a vehicle at `pose`: 541 beams over 270 deg, no echo except
/// from the poles (discs of `POLE_RADIUS` at `poles`).
fn scan_of(pose: Pose2, poles: &[(f64, f64)]) -> LaserScan {
    let discs: Vec<Disc> = poles
        .iter()
        .map(|&(x, y)| Disc {
            x,
            y,
            r: POLE_RADIUS,
        })
        .collect();
    scan_of_discs(pose, LASER_OFFSET, &discs).scan
}

fn odometry(origin_ns: u64, positions: [f64; 2], fault: [bool; 2]) -> WheelOdometry {
    let wheel = |i: usize| WheelState {
        position_rad: positions[i],
        fault: u8::from(fault[i]),
        ..WheelState::default()
    };
    let mut o = WheelOdometry::default();
    o.header.origin_ns = origin_ns;
    o.wheels[RIGHT] = wheel(RIGHT);
    o.wheels[LEFT] = wheel(LEFT);
    o
}

fn close(a: Pose2, b: Pose2, tol: f64) -> bool {
    (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && wrap_angle(a.theta - b.theta).abs() < tol
}

fn pose_of(p: &PoseEstimate) -> Pose2 {
    Pose2 {
        x: p.x,
        y: p.y,
        theta: p.theta,
    }
}

#[test]
fn poses_follow_the_odometry_and_poles_become_landmarks() {
    let domain = format!("test{}", std::process::id());
    // Where the map goes on the clean stop.
    let saved = std::env::temp_dir().join(format!("estimator-test-{domain}.map"));
    let cfg = write_config(
        "run",
        // A long control period: the odometry deadline (5 periods = 0.5 s) stays out of the
        // way of a slow test machine; the samples carry their own 10 ms stamps.
        &format!(
            "schema_version = 1\n[control]\nperiod_s = 0.1\ncommand_timeout_s = 0.2\npose_timeout_s = 0.2\n[start]\nx = 1.0\ny = 2.0\ntheta = 0.3\n[estimator]\nsave_map_file = \"{}\"\n",
            saved.display()
        ),
    );
    let bus = Bus::open_in("estimator-test", Some(&domain)).unwrap();
    let odom_pub = bus.publisher::<WheelOdometry>().unwrap();
    let scan_pub = bus.publisher::<LaserScan>().unwrap();
    let poses = bus.subscriber::<PoseEstimate>().unwrap();
    let maps = bus.subscriber::<LandmarkMap>().unwrap();
    let mut estimator = Proc::spawn(
        "estimator",
        Command::new(env!("CARGO_BIN_EXE_estimator"))
            .args(["--config", cfg.to_str().unwrap()])
            .env(DOMAIN_ENV, &domain)
            .env("RUST_LOG", "info")
            .stderr(Stdio::piped()),
    );
    let mut log = Lines::read("estimator stderr", estimator.take_stderr());

    // Before any odometry the estimator says it has no estimate yet, at the start pose.
    let first = wait_for(&poses, "an Initialising estimate", |p| {
        p.status() == Some(PoseStatus::Initialising)
    });
    let start = Pose2 {
        x: 1.0,
        y: 2.0,
        theta: 0.3,
    };
    assert!(close(pose_of(&first), start, 1e-12), "{first:?}");

    let drive = DiffDrive {
        wheel_radius: 0.09,
        half_track: 0.3,
    };
    let t0 = agv_ipc::clock::monotonic_ns();
    let mut stamp = t0;
    let mut positions = [100.0, -50.0];
    let mut truth = start;
    let mut held = truth; // the estimate while a wheel is faulted
    let mut faulted_seen = 0;
    let mut heartbeats = 0;
    // Sends one sample and returns its estimate (skipping held-pose estimates of a missed
    // deadline, which repeat the previous origin).
    let exchange = |o: WheelOdometry, heartbeats: &mut u32| -> PoseEstimate {
        odom_pub.publish(&o).unwrap();
        let origin = o.header.origin_ns;
        wait_for(&poses, "the estimate of an odometry sample", |p| {
            if p.header.origin_ns == origin {
                return true;
            }
            assert!(
                p.header.origin_ns < origin && p.v == 0.0 && p.omega == 0.0,
                "one estimate per odometry sample: unexpected {p:?}"
            );
            *heartbeats += 1;
            false
        })
    };

    // The first sample only sets the reference positions.
    let p = exchange(odometry(stamp, positions, [false; 2]), &mut heartbeats);
    assert!(close(pose_of(&p), start, 1e-12), "{p:?}");
    assert_eq!((p.v, p.omega), (0.0, 0.0));

    // 1.5 s straight at 0.3 m/s, with the left drive faulted for two samples (its position
    // garbage), then 1.5 s turning at 0.2 m/s, 0.5 rad/s.
    let phases = [
        (150, Twist { v: 0.3, omega: 0.0 }),
        (150, Twist { v: 0.2, omega: 0.5 }),
    ];
    let mut k = 0;
    for (n, twist) in phases {
        let w = drive.wheel_speeds(twist);
        let dphi = Wheels {
            right: w.right * 0.01,
            left: w.left * 0.01,
        };
        for _ in 0..n {
            k += 1;
            stamp += PERIOD_NS;
            positions[0] += dphi.right;
            positions[1] += dphi.left;
            truth = drive.integrate(truth, dphi);
            let faulted = (100..102).contains(&k);
            let sample = if faulted {
                odometry(stamp, [positions[0], positions[1] + 1000.0], [false, true])
            } else {
                odometry(stamp, positions, [false; 2])
            };
            let p = exchange(sample, &mut heartbeats);
            assert_eq!(p.header.origin_ns, stamp);
            if faulted {
                faulted_seen += 1;
                assert!(close(pose_of(&p), held, 1e-9), "held at {held:?}: {p:?}");
                assert_eq!((p.v, p.omega), (0.0, 0.0));
            } else {
                held = truth;
                assert!(
                    close(pose_of(&p), truth, 1e-9),
                    "sample {k}: {p:?} vs {truth:?}"
                );
                assert!((p.v - twist.v).abs() < 1e-6, "{p:?}");
                assert!((p.omega - twist.omega).abs() < 1e-6, "{p:?}");
                assert_eq!(p.status(), Some(PoseStatus::DeadReckoning));
            }
            // The covariance is row-major and symmetric; the variances grow with motion.
            let c = p.covariance;
            assert!(c[1] == c[3] && c[2] == c[6] && c[5] == c[7], "{c:?}");
            assert!(c[0] >= 0.0 && c[4] >= 0.0 && c[8] >= 0.0);
        }
    }
    assert_eq!(faulted_seen, 2);
    let end = truth;
    // It drove 0.45 m straight along theta = 0.3, then turned by 0.75 rad.
    assert!((end.theta - (0.3 + 0.75)).abs() < 1e-9);

    // The odometry stops: past the deadline the held pose is published as DeadReckoning,
    // with the last odometry's origin (so its age shows).
    // One per missed deadline; three of them here, but one warning in the log (below).
    for _ in 0..3 {
        let hb = wait_for(&poses, "a held-pose estimate", |p| {
            p.header.origin_ns == stamp
        });
        assert_eq!(hb.status(), Some(PoseStatus::DeadReckoning));
        assert!(close(pose_of(&hb), end, 1e-9));
        assert_eq!((hb.v, hb.omega), (0.0, 0.0));
    }

    // Standing still, it sees three poles; each scan follows an odometry sample.
    let poles: Vec<(f64, f64)> = [(2.5, 0.5), (1.5, 2.0), (2.0, -1.8)]
        .iter()
        .map(|&(lx, ly)| {
            let (s, c) = end.theta.sin_cos();
            (end.x + c * lx - s * ly, end.y + s * lx + c * ly)
        })
        .collect();
    let scan = scan_of(end, &poles);
    let mut last_map = None;
    for j in 0..5 {
        stamp += PERIOD_NS;
        let p = exchange(odometry(stamp, positions, [false; 2]), &mut heartbeats);
        assert!(close(pose_of(&p), end, 1e-3), "{p:?}");
        let mut s = scan;
        s.header.origin_ns = stamp + PERIOD_NS / 2;
        scan_pub.publish(&s).unwrap();
        let m = wait_for(&maps, "the landmark map of a scan", |m| {
            m.header.origin_ns == s.header.origin_ns
        });
        assert_eq!(m.count, 3, "{:?}", &m.landmarks()[..m.count as usize]);
        if j == 0 {
            assert_eq!((m.added, m.associated), (3, 0));
        } else {
            assert_eq!((m.added, m.associated), (0, 3));
        }
        last_map = Some(m);
    }
    let map = last_map.unwrap();
    for &(px, py) in &poles {
        let nearest = map
            .landmarks()
            .iter()
            .map(|l| (l.x - px).hypot(l.y - py))
            .fold(f64::INFINITY, f64::min);
        // The observation is the pole's near surface: within its radius plus the beams'
        // angular quantisation.
        assert!(
            nearest < 0.1,
            "pole ({px}, {py}): nearest landmark {nearest} m away"
        );
    }
    for l in map.landmarks() {
        assert_eq!(l.sightings, 5);
        assert!(l.covariance[0] > 0.0 && l.covariance[1] == l.covariance[2]);
    }
    // The next estimate counts the landmarks and is based on them.
    stamp += PERIOD_NS;
    let p = exchange(odometry(stamp, positions, [false; 2]), &mut heartbeats);
    assert_eq!(p.landmark_count, 3);
    assert_eq!(p.status(), Some(PoseStatus::Tracking));
    assert!(close(pose_of(&p), end, 0.01), "{p:?}");

    // Asked to, it writes the map at once, and answers with the file and the count.
    let requests = bus.publisher::<MapSaveRequest>().unwrap();
    let results = bus.subscriber::<MapSaveResult>().unwrap();
    let request = MapSaveRequest {
        request_id: 77,
        ..MapSaveRequest::default()
    };
    let watchdog = Instant::now() + WATCHDOG;
    while requests.publish(&request).unwrap() == 0 {
        assert!(
            Instant::now() < watchdog,
            "the estimator never subscribed to requests"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let answer = wait_for(&results, "the answer to the map save request", |r| {
        r.request_id == 77
    });
    assert_eq!(
        answer.outcome(),
        Some(MapSaveOutcome::Saved),
        "{}",
        answer.error()
    );
    assert_eq!(answer.landmarks, 3);
    assert_eq!(answer.path(), saved.to_string_lossy());
    let on_request = std::fs::read_to_string(&saved).expect("the map saved on request");
    assert!(on_request.contains("written on request"), "{on_request}");
    assert_eq!(agv_estimator::parse_map(&on_request).unwrap().len(), 3);
    std::fs::remove_file(&saved).unwrap();
    // The odometry comes back after the pause of the request (the gap it left ends).
    stamp += PERIOD_NS;
    exchange(odometry(stamp, positions, [false; 2]), &mut heartbeats);

    let status = estimator.sigterm_and_wait(WATCHDOG);
    assert!(status.success(), "{status}");
    let log = log.join(WATCHDOG).join("\n");
    assert!(log.contains("landmark map saved on request"), "{log}");
    // The clean stop wrote the map: the three poles, where the published map had them.
    let text = std::fs::read_to_string(&saved).expect("the map saved on SIGTERM");
    let _ = std::fs::remove_file(&saved);
    let file = agv_estimator::parse_map(&text).expect("a map file");
    assert_eq!(file.len(), 3, "{text}");
    for (f, l) in file.iter().zip(map.landmarks()) {
        assert!(
            (f.x - l.x).abs() < 1e-9 && (f.y - l.y).abs() < 1e-9,
            "{text}"
        );
        assert_eq!(f.tag, None);
    }
    assert!(log.contains("landmark map saved"), "{log}");
    // One warning per gap in the odometry (at least the one before the first sample and the
    // pause above; a slow machine may add more), not one per missed deadline; every gap
    // ended.
    let warnings = log.matches("no WheelOdometry within the deadline").count();
    assert!(warnings >= 2, "{log}");
    assert_eq!(
        warnings,
        log.matches("WheelOdometry is back").count(),
        "{log}"
    );
    drop((odom_pub, scan_pub, poses, maps, requests, results, bus));
    shm::assert_clean(&domain);
    let _ = std::fs::remove_dir_all(cfg.parent().unwrap());
    eprintln!("held-pose estimates skipped while waiting: {heartbeats}");
}

#[test]
fn a_bad_configuration_exits_2_with_one_line() {
    let path = write_config("bad", "schema_version = 1\n[estimator]\nkr = -1.0\n");
    let out = Command::new(env!("CARGO_BIN_EXE_estimator"))
        .args(["--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.toml:3: estimator.kr"), "{err}");
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

/// With `estimator.fuse_nav200` the NAV200's fixes pull the estimate towards them; without
/// it NavPose is not even subscribed to (a publisher reaches nobody).
#[test]
fn nav200_fixes_are_fused_only_when_configured() {
    for fuse in [false, true] {
        let domain = format!("tnav{}{}", std::process::id(), u8::from(fuse));
        let cfg = write_config(
            &format!("nav{fuse}"),
            &format!(
                "schema_version = 1\n[control]\nperiod_s = 0.1\ncommand_timeout_s = 0.2\npose_timeout_s = 0.2\n[estimator]\nfuse_nav200 = {fuse}\n[start]\nx = 0.0\ny = 0.0\ntheta = 0.0\n"
            ),
        );
        let bus = Bus::open_in("estimator-nav-test", Some(&domain)).unwrap();
        let odom_pub = bus.publisher::<WheelOdometry>().unwrap();
        let nav_pub = bus.publisher::<NavPose>().unwrap();
        let poses = bus.subscriber::<PoseEstimate>().unwrap();
        let mut estimator = Proc::spawn(
            "estimator",
            Command::new(env!("CARGO_BIN_EXE_estimator"))
                .args(["--config", cfg.to_str().unwrap()])
                .env(DOMAIN_ENV, &domain),
        );
        wait_for(&poses, "an Initialising estimate", |p| {
            p.status() == Some(PoseStatus::Initialising)
        });
        let reached = nav_pub.publish(&NavPose::default()).unwrap();
        assert_eq!(reached, usize::from(fuse), "fuse_nav200 = {fuse}");
        if fuse {
            // 2 m straight ahead at 1 m/s: the heading, hence the lateral position, grows
            // uncertain.
            let mut stamp = agv_ipc::clock::monotonic_ns();
            let step = 1.0 / 0.09 * 0.01;
            let exchange = |k: u32, stamp: u64| -> PoseEstimate {
                let pos = f64::from(k) * step;
                odom_pub
                    .publish(&odometry(stamp, [pos, pos], [false; 2]))
                    .unwrap();
                wait_for(&poses, "an estimate", |p| p.header.origin_ns == stamp)
            };
            let mut k = 0;
            let mut p = exchange(k, stamp);
            for _ in 0..200 {
                k += 1;
                stamp += PERIOD_NS;
                p = exchange(k, stamp);
            }
            assert!((p.x - 2.0).abs() < 1e-9 && p.y.abs() < 1e-9, "{p:?}");
            // Fixes 10 cm to the left; an invalid one far away is ignored.
            let far = NavPose {
                x: 50.0,
                y: 50.0,
                valid: 0,
                ..NavPose::default()
            };
            nav_pub.publish(&far).unwrap();
            for _ in 0..20 {
                let fix = NavPose {
                    x: 2.0,
                    y: 0.1,
                    theta: 0.0,
                    quality: 90,
                    reflectors: 4,
                    valid: 1,
                    ..NavPose::default()
                };
                nav_pub.publish(&fix).unwrap();
                // Paced as the SYNC would be, so that the estimator's odometry drain ends
                // and it reads the fix (a lockstep feed could keep it in the drain).
                std::thread::sleep(Duration::from_millis(10));
                stamp += PERIOD_NS;
                p = exchange(k, stamp);
            }
            // The last fixes are read at the estimator's next wake.
            let deadline = Instant::now() + WATCHDOG;
            while p.y <= 0.05 {
                assert!(Instant::now() < deadline, "the fixes were not fused: {p:?}");
                std::thread::sleep(Duration::from_millis(10));
                stamp += PERIOD_NS;
                p = exchange(k, stamp);
            }
            assert!(p.y < 0.1 + 1e-9, "{p:?}");
            assert!((p.x - 2.0).abs() < 0.02, "{p:?}");
        }
        let status = estimator.sigterm_and_wait(WATCHDOG);
        assert!(status.success(), "{status}");
        drop((odom_pub, nav_pub, poses, bus));
        shm::assert_clean(&domain);
        let _ = std::fs::remove_dir_all(cfg.parent().unwrap());
    }
}
