//! The planner process, started as a separate OS process in a private IPC domain, on a small
//! map_server map with a wall: a pose and a goal give a path around the wall; laser scans
//! that see an unknown obstacle across that path give a new path around it. Every wait has
//! a watchdog; nothing is asserted about wall-clock time.

use std::path::{Path as FsPath, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use agv_ipc::{Bus, DOMAIN_ENV, Subscriber, Topic};
use agv_ipc_types::{
    CELL_OCCUPIED, Goal, LaserScan, OccupancyGrid, Path, PathStatus, PoseEstimate, PoseStatus,
};
use agv_model::Pose2;
use agv_planner::map_server::write_map_server;
use agv_planner::{CellState, GridGeometry, GridMap};
use agv_testkit::scan::{Disc, scan_of_discs};
use agv_testkit::{Proc, recv_until, shm};

const WATCHDOG: Duration = Duration::from_secs(60);
const LASER_OFFSET: f64 = 0.35;
/// Circumradius of the 100 x 60 cm body: the planner's inflation.
const INFLATION: f64 = 0.583;
/// The wall's occupied cells: x 4.0 .. 4.4, y -4.0 .. 1.2 (the map's cells it overlaps).
const WALL: (f64, f64, f64, f64) = (4.0, -4.0, 4.4, 1.2);

fn test_dir(name: &str) -> PathBuf {
    agv_testkit::temp_dir(&format!("planner-test-{name}"))
}

/// Receives until `pred` holds; panics after the watchdog.
fn wait_for<T: Topic>(sub: &Subscriber<T>, what: &str, pred: impl FnMut(&T) -> bool) -> T {
    recv_until(sub, what, WATCHDOG, pred)
}

/// A 10 x 8 m hall at 0.4 m, walls all round, and a wall from the bottom up to y = 1 at
/// x = 4.0 .. 4.4.
fn write_hall(dir: &FsPath) {
    let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
    let mut map = GridMap::new(g, CellState::Free);
    map.fill_rect(0.0, -4.0, 10.0, -3.6, CellState::Occupied);
    map.fill_rect(0.0, 3.6, 10.0, 4.0, CellState::Occupied);
    map.fill_rect(0.0, -4.0, 0.4, 4.0, CellState::Occupied);
    map.fill_rect(9.6, -4.0, 10.0, 4.0, CellState::Occupied);
    map.fill_rect(4.0, -4.0, 4.4, 1.0, CellState::Occupied);
    write_map_server(dir, "hall", &map).unwrap();
}

fn dist_to_rect(p: (f64, f64), r: (f64, f64, f64, f64)) -> f64 {
    let dx = (r.0 - p.0).max(0.0).max(p.0 - r.2);
    let dy = (r.1 - p.1).max(0.0).max(p.1 - r.3);
    dx.hypot(dy)
}

/// Points every 2 cm along the path's polyline.
fn samples(path: &Path) -> Vec<(f64, f64)> {
    let pts = path.points();
    let mut out = vec![(pts[0].x, pts[0].y)];
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = (((b.x - a.x).hypot(b.y - a.y)) / 0.02).ceil().max(1.0) as usize;
        for i in 1..=n {
            let t = i as f64 / n as f64;
            out.push((a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)));
        }
    }
    out
}

fn pose_estimate(p: Pose2) -> PoseEstimate {
    PoseEstimate {
        x: p.x,
        y: p.y,
        theta: p.theta,
        status: PoseStatus::Tracking.code(),
        ..PoseEstimate::default()
    }
}

/// A scan from the scanner of a vehicle at `pose` that sees only a disc of `radius` at
/// `centre` (no echo elsewhere); returns it and its echo points.
fn scan_of(pose: Pose2, centre: (f64, f64), radius: f64) -> (LaserScan, Vec<(f64, f64)>) {
    let disc = Disc {
        x: centre.0,
        y: centre.1,
        r: radius,
    };
    let s = scan_of_discs(pose, LASER_OFFSET, &[disc]);
    (s.scan, s.echoes)
}

#[test]
fn a_path_around_the_wall_then_around_an_unknown_obstacle() {
    let domain = format!("tpl{}", std::process::id());
    let dir = test_dir("run");
    write_hall(&dir);
    let cfg = dir.join("vehicle.toml");
    std::fs::write(
        &cfg,
        "schema_version = 1\n[planner]\nmap = \"hall.yaml\"\n[start]\nx = 1.65\ny = -2.0\n",
    )
    .unwrap();
    let bus = Bus::open_in("planner-test", Some(&domain)).unwrap();
    let pose_pub = bus.publisher::<PoseEstimate>().unwrap();
    let goal_pub = bus.publisher::<Goal>().unwrap();
    let scan_pub = bus.publisher::<LaserScan>().unwrap();
    let paths = bus.subscriber::<Path>().unwrap();
    let grids = bus.subscriber::<OccupancyGrid>().unwrap();
    let mut planner = Proc::spawn(
        "planner",
        Command::new(env!("CARGO_BIN_EXE_planner"))
            .args(["--config", cfg.to_str().unwrap()])
            // A relative planner.map is relative to the working directory.
            .current_dir(&dir)
            .env(DOMAIN_ENV, &domain),
    );

    // It publishes the given map for viewers at start: the wall's cells are blocked.
    let grid = wait_for(&grids, "the first grid", |_| true);
    assert_eq!((grid.width, grid.height), (25, 20));
    assert!((grid.resolution_m - 0.4).abs() < 1e-12);
    assert_eq!((grid.origin_x, grid.origin_y), (0.0, -4.0));
    let cell = |g: &OccupancyGrid, x: f64, y: f64| {
        let (c, r) = (
            ((x - g.origin_x) / 0.4) as usize,
            ((y - g.origin_y) / 0.4) as usize,
        );
        g.cells()[r * g.width as usize + c]
    };
    assert_eq!(cell(&grid, 4.2, -1.0), CELL_OCCUPIED);
    assert_eq!(cell(&grid, 1.65, -2.0), 0);

    let start = Pose2 {
        x: 1.65,
        y: -2.0,
        theta: 0.0,
    };
    pose_pub.publish(&pose_estimate(start)).unwrap();
    let mut goal = Goal {
        x: 8.0,
        y: -2.0,
        theta: 0.0,
        position_tolerance_m: 0.03,
        heading_tolerance_rad: 0.05,
        goal_id: 7,
        ..Goal::default()
    };
    goal.header.origin_ns = agv_ipc::clock::monotonic_ns();
    goal_pub.publish(&goal).unwrap();

    let first = wait_for(&paths, "the first path", |_| true);
    assert_eq!(first.status(), Some(PathStatus::Valid), "{first:?}");
    assert_eq!((first.plan_id, first.goal_id), (1, 7));
    assert_eq!(first.header.origin_ns, goal.header.origin_ns);
    assert!(first.cost_m > 6.35 && first.expansions > 0, "{first:?}");
    let pts = first.points();
    assert_eq!((pts[0].x, pts[0].y), (1.65, -2.0));
    assert_eq!((pts[pts.len() - 1].x, pts[pts.len() - 1].y), (8.0, -2.0));
    let along = samples(&first);
    // Around the wall's end (y = 1.2), never within the inflation of its cells.
    assert!(along.iter().any(|p| p.1 > 1.2 && (4.0..4.4).contains(&p.0)));
    for &p in &along {
        assert!(
            dist_to_rect(p, WALL) > INFLATION - 1e-9,
            "{p:?} too close to the wall"
        );
    }

    // The vehicle follows the path to its highest point and faces a place further along it,
    // where an obstacle that no map has stands.
    let top = *pts.iter().max_by(|a, b| a.y.total_cmp(&b.y)).unwrap();
    let obstacle = *along
        .iter()
        .find(|p| p.0 > 6.0)
        .expect("the path passes x = 6");
    let here = Pose2 {
        x: top.x,
        y: top.y,
        theta: (obstacle.1 - top.y).atan2(obstacle.0 - top.x),
    };
    pose_pub.publish(&pose_estimate(here)).unwrap();
    let (mut scan, echoes) = scan_of(here, obstacle, 0.25);
    assert!(echoes.len() >= 5, "{}", echoes.len());
    // Until the planner has the new pose, a scan would be marked from the old one: scans
    // are repeated (as the scanner does at 25 Hz) until the new path comes.
    let deadline = Instant::now() + WATCHDOG;
    let second = loop {
        assert!(
            Instant::now() < deadline,
            "timed out waiting for the new path"
        );
        scan.header.origin_ns = agv_ipc::clock::monotonic_ns();
        scan_pub.publish(&scan).unwrap();
        if let Some(p) = paths.recv_timeout(Duration::from_millis(100)).unwrap() {
            break *p;
        }
    };
    assert_eq!(second.status(), Some(PathStatus::Valid), "{second:?}");
    assert_eq!((second.plan_id, second.goal_id), (2, 7));
    assert!(second.header.origin_ns > goal.header.origin_ns);
    let pts = second.points();
    assert_eq!((pts[0].x, pts[0].y), (here.x, here.y));
    assert_eq!((pts[pts.len() - 1].x, pts[pts.len() - 1].y), (8.0, -2.0));
    // Not within the inflation of any cell the laser saw occupied.
    for p in samples(&second) {
        for &e in &echoes {
            assert!(
                (p.0 - e.0).hypot(p.1 - e.1) > INFLATION,
                "{p:?} too close to the obstacle's echo {e:?}"
            );
        }
        assert!(dist_to_rect(p, WALL) > INFLATION - 1e-9);
    }

    // The grid for viewers shows the obstacle (on the next 1 s tick).
    assert_eq!(cell(&grid, obstacle.0, obstacle.1), 0);
    wait_for(&grids, "a grid with the obstacle", |g| {
        cell(g, obstacle.0, obstacle.1) == CELL_OCCUPIED
    });

    // A subscriber that starts now (a restarted controller) gets the current path without
    // a replan: the planner hands the topic's history over to it.
    let late = bus.subscriber::<Path>().unwrap();
    let current = wait_for(&late, "the current path for a late subscriber", |_| true);
    assert_eq!((current.plan_id, current.goal_id), (2, 7));

    let status = planner.sigterm_and_wait(WATCHDOG);
    assert!(status.success(), "{status}");
    drop((pose_pub, goal_pub, scan_pub, paths, late, grids, bus));
    shm::assert_clean(&domain);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_map_or_a_bad_key_exits_2_with_one_line() {
    let dir = test_dir("bad");
    for (text, want) in [
        (
            "schema_version = 1\n[planner]\nmap = \"missing.yaml\"\n",
            "bad.toml: planner.map: map ",
        ),
        (
            "schema_version = 1\n[planner]\nresolution_m = -1.0\n",
            "bad.toml:3: planner.resolution_m",
        ),
    ] {
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_planner"))
            .args(["--config", path.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(want), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
