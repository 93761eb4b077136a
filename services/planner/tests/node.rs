//! The planner's policy ([`agv_planner::Node`]) in simulated time, no process: on the small
//! hall of the process test (10 x 8 m at 0.4 m, a wall from the bottom up to y = 1 at x 4.0
//! .. 4.4), goals, poses, synthetic LMS151 scans and ticks with their times, and what the
//! node says to publish.

use agv_ipc_types::{Goal, LaserScan, Path, PathStatus, PoseEstimate, PoseStatus};
use agv_model::Pose2;
use agv_planner::{
    CellState, GridConfig, GridGeometry, GridMap, Node, NodeParams, OccupancyGrid, Output,
    PathStyle, Planner, Traversal,
};
use agv_testkit::scan::{Disc, scan_of_discs};

const LASER_OFFSET: f64 = 0.35;
/// Circumradius of the 100 x 60 cm body: the planner's inflation.
const INFLATION: f64 = 0.583;

fn hall() -> GridMap {
    let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
    let mut map = GridMap::new(g, CellState::Free);
    map.fill_rect(0.0, -4.0, 10.0, -3.6, CellState::Occupied);
    map.fill_rect(0.0, 3.6, 10.0, 4.0, CellState::Occupied);
    map.fill_rect(0.0, -4.0, 0.4, 4.0, CellState::Occupied);
    map.fill_rect(9.6, -4.0, 10.0, 4.0, CellState::Occupied);
    map.fill_rect(4.0, -4.0, 4.4, 1.0, CellState::Occupied);
    map
}

fn params() -> NodeParams {
    NodeParams {
        laser_offset_m: LASER_OFFSET,
        max_obstacle_range_m: 8.0,
        retry_period_s: 1.0,
        laser_decay_s: 10.0,
        give_up_s: 60.0,
        laser_confirm_s: 0.0,
    }
}

fn node() -> Node {
    let grid = OccupancyGrid::from_map(&hall(), GridConfig::default()).unwrap();
    Node::new(Planner::new(grid, PathStyle::CellCentres), params())
}

fn pose(x: f64, y: f64, theta: f64) -> Pose2 {
    Pose2 { x, y, theta }
}

fn estimate(p: Pose2, origin_ns: u64) -> PoseEstimate {
    let mut e = PoseEstimate {
        x: p.x,
        y: p.y,
        theta: p.theta,
        status: PoseStatus::Tracking.code(),
        ..PoseEstimate::default()
    };
    e.header.origin_ns = origin_ns;
    e
}

fn goal(id: u32, x: f64, y: f64, origin_ns: u64) -> Goal {
    let mut g = Goal {
        x,
        y,
        theta: 0.0,
        position_tolerance_m: 0.03,
        heading_tolerance_rad: 0.05,
        goal_id: id,
        ..Goal::default()
    };
    g.header.origin_ns = origin_ns;
    g
}

/// A scan from a vehicle at `p` that sees only the discs (no echo elsewhere).
fn scan(p: Pose2, discs: &[Disc], origin_ns: u64) -> LaserScan {
    let mut s = scan_of_discs(p, LASER_OFFSET, discs).scan;
    s.header.origin_ns = origin_ns;
    s
}

/// The node's last Path if `out` says to publish one.
fn published(node: &Node, out: Output) -> Option<Path> {
    out.path.then(|| {
        let mut p = Path::default();
        node.write_path(&mut p);
        p
    })
}

fn points(p: &Path) -> Vec<(f64, f64)> {
    p.points().iter().map(|q| (q.x, q.y)).collect()
}

/// Points every 2 cm along the path's polyline.
fn samples(path: &Path) -> Vec<(f64, f64)> {
    let pts = points(path);
    let mut out = vec![pts[0]];
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = ((b.0 - a.0).hypot(b.1 - a.1) / 0.02).ceil().max(1.0) as usize;
        for i in 1..=n {
            let t = i as f64 / n as f64;
            out.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
        }
    }
    out
}

const START: Pose2 = Pose2 {
    x: 1.65,
    y: -2.0,
    theta: 0.0,
};

/// A node with the vehicle at [`START`] and goal 7 at (8, -2) planned: its first path.
fn planned() -> (Node, Path) {
    let mut n = node();
    assert!(!n.on_pose(0.0, &estimate(START, 1)).path);
    let out = n.on_goal(0.1, &goal(7, 8.0, -2.0, 2));
    let first = published(&n, out).expect("a path for the new goal");
    (n, first)
}

#[test]
fn a_goal_gives_a_path_around_the_wall_and_a_repeated_goal_nothing() {
    let (mut n, first) = planned();
    assert_eq!(first.status(), Some(PathStatus::Valid));
    assert_eq!(
        (first.plan_id, first.goal_id, first.header.origin_ns),
        (1, 7, 2)
    );
    let pts = points(&first);
    assert_eq!(pts[0], (START.x, START.y));
    assert_eq!(*pts.last().unwrap(), (8.0, -2.0));
    assert!(samples(&first).iter().any(|p| p.1 > 1.2));
    // The same goal_id again: no new plan.
    assert_eq!(n.on_goal(0.2, &goal(7, 8.0, -2.0, 3)), Output::default());
    assert_eq!(n.stats().replans, 1);
}

#[test]
fn a_laser_obstacle_on_the_path_replans_around_it_and_one_far_from_it_does_not() {
    let (mut n, first) = planned();
    // Far from the path (which goes straight up from the start, then over the wall's top):
    // the grid changes, the path is kept.
    let here = START;
    let far = Disc {
        x: 3.4,
        y: -3.2,
        r: 0.15,
    };
    let out = n.on_scan(1.0, &scan(here, &[far], 10));
    assert!(!out.path, "a far obstacle gave a new path");
    assert_eq!(n.stats().replans, 1);
    assert!(n.stats().changed_cells > 0);
    assert!(n.on_tick(1.5).grid, "the changed grid is to be published");

    // The vehicle at the path's highest point looks at a place further along it, where an
    // obstacle no map has stands.
    let pts = points(&first);
    let top = *pts.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    let on_path = *samples(&first).iter().find(|p| p.0 > 6.0).unwrap();
    let here = pose(top.0, top.1, (on_path.1 - top.1).atan2(on_path.0 - top.0));
    let _ = n.on_pose(2.0, &estimate(here, 20));
    let obstacle = Disc {
        x: on_path.0,
        y: on_path.1,
        r: 0.25,
    };
    let s = scan(here, &[obstacle], 30);
    let echoes = scan_of_discs(here, LASER_OFFSET, &[obstacle]).echoes;
    let out = n.on_scan(2.04, &s);
    let second = published(&n, out).expect("a new path");
    assert_eq!(second.status(), Some(PathStatus::Valid));
    assert_eq!((second.plan_id, second.goal_id), (2, 7));
    assert_eq!(second.header.origin_ns, 30, "caused by the scan");
    assert_eq!(points(&second)[0], (here.x, here.y));
    for p in samples(&second) {
        for e in &echoes {
            assert!((p.0 - e.0).hypot(p.1 - e.1) > INFLATION, "{p:?} near {e:?}");
        }
    }
}

#[test]
fn progress_along_the_path_and_a_replan_to_the_same_path_publish_nothing() {
    let (mut n, first) = planned();
    let cells = n.cells().to_vec();
    let g = *n.planner().grid().geometry();
    // The vehicle drives along its path, cell by cell: D* Lite's start follows, nothing is
    // published, nothing replanned.
    let mut t = 1.0;
    for c in &cells[..12] {
        let (x, y) = g.cell_center(*c);
        t += 0.5;
        assert_eq!(
            n.on_pose(t, &estimate(pose(x, y, 0.0), 40)),
            Output::default()
        );
    }
    assert_eq!(n.stats().replans, 1, "progress replanned");
    // An obstacle 3 cells beside the rest of the path: its inflation (2 cells) reaches the
    // path's neighbours (a replan), not the path itself (the same path: not published).
    let (x, y) = g.cell_center(cells[11]);
    let rest = &cells[11..];
    // Right of the path's descent, below the top wall's inflation: 3 cells from it.
    let beside = agv_planner::Cell::new(17, 14);
    let d = rest
        .iter()
        .map(|p| p.col.abs_diff(beside.col).max(p.row.abs_diff(beside.row)))
        .min();
    assert_eq!(d, Some(3), "{rest:?}");
    assert_eq!(n.planner().grid().traversal(beside), Some(Traversal::Free));
    let (bx, by) = g.cell_center(beside);
    let here = pose(x, y, (by - y).atan2(bx - x));
    let _ = n.on_pose(t, &estimate(here, 41));
    let out = n.on_scan(
        t + 0.04,
        &scan(
            here,
            &[Disc {
                x: bx,
                y: by,
                r: 0.1,
            }],
            42,
        ),
    );
    assert_eq!(n.stats().replans, 2, "a change near the path replans");
    assert_eq!(n.stats().unchanged_replans, 1, "{:?}", n.stats());
    assert!(!out.path, "the same path was published again");
    assert_eq!(n.path().plan_id, first.plan_id);
}

#[test]
fn leaving_the_corridor_replans_from_where_the_vehicle_is() {
    let (mut n, _) = planned();
    // Three cells below the start, off the path's corridor.
    let off = pose(START.x, START.y - 1.2, 0.0);
    let out = n.on_pose(1.0, &estimate(off, 50));
    let p = published(&n, out).expect("a new path");
    assert_eq!((p.plan_id, p.header.origin_ns), (2, 50));
    assert_eq!(points(&p)[0], (off.x, off.y));
}

#[test]
fn a_goal_before_the_first_pose_waits_for_it() {
    let mut n = node();
    assert_eq!(n.on_goal(0.0, &goal(3, 8.0, -2.0, 5)), Output::default());
    // Scans before the first pose are not used.
    let s = scan(
        START,
        &[Disc {
            x: 3.0,
            y: -2.0,
            r: 0.2,
        }],
        6,
    );
    assert_eq!(n.on_scan(0.5, &s), Output::default());
    assert_eq!(n.stats().scans_without_pose, 1);
    assert_eq!(n.status(), PathStatus::Empty);
    let out = n.on_pose(1.0, &estimate(START, 7));
    let p = published(&n, out).expect("the waiting goal is planned at the first pose");
    assert_eq!(p.status(), Some(PathStatus::Valid));
    assert_eq!((p.plan_id, p.goal_id, p.header.origin_ns), (1, 3, 7));
    assert_eq!(points(&p)[0], (START.x, START.y));
    // A diverged estimate is not a pose.
    let mut bad = estimate(pose(8.0, 2.0, 0.0), 8);
    bad.status = PoseStatus::Diverged.code();
    assert_eq!(n.on_pose(1.5, &bad), Output::default());
    assert_eq!(n.stats().replans, 1);
}

/// Initialising (a restarted estimator waiting for a pose: its x, y mean nothing), Lost and
/// Diverged poses are neither planned from nor used to place the laser's hits; Degraded and
/// DeadReckoning are.
#[test]
fn untrusted_poses_are_not_planned_from_and_their_scans_not_marked() {
    let obstacle = [Disc {
        x: 3.0,
        y: -2.0,
        r: 0.2,
    }];
    for status in [
        PoseStatus::Initialising,
        PoseStatus::Lost,
        PoseStatus::Diverged,
    ] {
        let mut n = node();
        let _ = n.on_pose(0.0, &estimate(START, 1));
        // The estimator restarts and waits for a pose (or loses it): the placeholder pose
        // 3 m away must not become the start, nor its scans the grid's obstacles.
        let mut bad = estimate(pose(8.0, 2.0, 0.0), 2);
        bad.status = status.code();
        assert_eq!(n.on_pose(0.1, &bad), Output::default(), "{status:?}");
        assert_eq!(
            n.on_goal(0.2, &goal(4, 7.65, -2.0, 3)),
            Output::default(),
            "{status:?}"
        );
        assert_eq!(
            n.on_scan(0.3, &scan(START, &obstacle, 4)),
            Output::default()
        );
        assert_eq!(n.stats().scans_without_pose, 1, "{status:?}");
        assert_eq!(n.stats().untrusted_poses, 1);
        assert_eq!(n.stats().changed_cells, 0, "{status:?}");
        assert_eq!(n.stats().replans, 0, "{status:?}");
        // A trusted pose again: the waiting goal is planned from it.
        let out = n.on_pose(0.4, &estimate(START, 5));
        let p = published(&n, out).expect("the goal planned at the first trusted pose");
        assert_eq!(p.status(), Some(PathStatus::Valid), "{status:?}");
        assert_eq!(points(&p)[0], (START.x, START.y));
    }
    for status in [PoseStatus::Degraded, PoseStatus::DeadReckoning] {
        let mut n = node();
        let mut ok = estimate(START, 1);
        ok.status = status.code();
        let _ = n.on_pose(0.0, &ok);
        let out = n.on_goal(0.1, &goal(4, 7.65, -2.0, 2));
        assert!(
            published(&n, out).is_some(),
            "{status:?} is a pose to plan from"
        );
        assert_eq!(n.stats().untrusted_poses, 0);
    }
}

#[test]
fn the_vehicle_within_an_inflation_gets_a_path_that_leaves_it_first() {
    let mut n = node();
    // Next to the wall (x 4.0 .. 4.4): 0.3 m from its face, well inside the 0.583 m
    // inflation.
    let at = pose(3.7, -2.0, 0.0);
    let g = *n.planner().grid().geometry();
    let cell = g.cell_at(at.x, at.y).unwrap();
    assert_eq!(n.planner().grid().traversal(cell), Some(Traversal::Blocked));
    let _ = n.on_pose(0.0, &estimate(at, 1));
    let out = n.on_goal(0.1, &goal(9, 2.0, 2.0, 2));
    let p = published(&n, out).expect("a path");
    assert_eq!(p.status(), Some(PathStatus::Valid), "{:?}", p.status());
    let cells = n.cells();
    assert_eq!(cells[0], cell);
    // It leaves the inflation away from the wall, then is free all the way.
    let grid = n.planner().grid();
    let k = cells
        .iter()
        .take_while(|&&c| grid.traversal(c) == Some(Traversal::Blocked))
        .count();
    assert!(k >= 1 && k < cells.len());
    assert!(
        cells[k..]
            .iter()
            .all(|&c| grid.traversal(c) != Some(Traversal::Blocked))
    );
    assert!(cells[..k].iter().all(|c| c.col <= cell.col));
}

/// Discs that close the gap above the wall (x 4.0 .. 4.4, y 1.2 .. 3.6): with their
/// inflation, no way from the left of the hall to the right.
fn barrier() -> Vec<Disc> {
    [1.4, 1.8, 2.2, 2.6, 3.0, 3.4]
        .map(|y| Disc { x: 4.2, y, r: 0.15 })
        .to_vec()
}

/// The node planned (goal 7 from [`START`]), then a scan at `t` closes the gap: NoPath.
fn blocked_at(t: f64) -> Node {
    let (mut n, _) = planned();
    let out = n.on_scan(t, &scan(START, &barrier(), 60));
    let p = published(&n, out).expect("the lost path is published");
    assert_eq!(p.status(), Some(PathStatus::NoPath));
    assert_eq!(p.plan_id, 2);
    n
}

#[test]
fn after_no_path_the_laser_obstacle_decays_and_it_plans_again_on_the_timer() {
    let mut n = blocked_at(1.0);
    // The obstacle goes; nothing sees it go (the scanner's beams beyond
    // max_obstacle_range_m clear nothing). The timer plans again every second: still no path,
    // nothing new published.
    let mut t = 1.0;
    let mut new = None;
    while new.is_none() && t < 30.0 {
        t += 1.0;
        let out = n.on_tick(t);
        new = published(&n, out);
    }
    let p = new.expect("a path again");
    assert_eq!(p.status(), Some(PathStatus::Valid));
    assert_eq!((p.plan_id, p.goal_id), (3, 7));
    // When the barrier's cells were 10 s without an echo, not before.
    assert_eq!(t, 11.0);
    assert!(n.stats().retries >= 9, "{:?}", n.stats());
    assert!(n.stats().decayed_cells >= 6, "{:?}", n.stats());
    // Through the gap again.
    assert!(
        samples(&p)
            .iter()
            .any(|q| q.1 > 1.2 && (4.0..4.4).contains(&q.0))
    );
}

#[test]
fn an_obstacle_still_seen_does_not_decay_and_one_seen_gone_clears_at_once() {
    let mut n = blocked_at(1.0);
    // Seen again every second: it stays, no path.
    for k in 1..20 {
        let t = 1.0 + k as f64;
        let out = n.on_scan(t, &scan(START, &barrier(), 60 + k));
        assert!(!out.path);
        assert!(!n.on_tick(t + 0.5).path);
    }
    assert_eq!(n.status(), PathStatus::NoPath);
    assert_eq!(n.stats().decayed_cells, 0);
    // From the left of the gap, a scan whose beams pass through it (echoes from the known
    // walls behind it: the top wall, the right wall, the inner wall's top) clears it: a path
    // at once.
    let here = pose(3.0, 2.2, 0.0);
    let _ = n.on_pose(20.5, &estimate(here, 98));
    let disc = |x, y| Disc { x, y, r: 0.15 };
    let mut behind: Vec<Disc> = (0..18).map(|k| disc(4.4 + 0.3 * k as f64, 3.8)).collect();
    behind.extend((0..18).map(|k| disc(9.8, -1.5 + 0.3 * k as f64)));
    behind.push(disc(4.2, 1.0));
    let out = n.on_scan(21.0, &scan(here, &behind, 99));
    let p = published(&n, out).expect("a path when the gap is seen free");
    assert_eq!(
        (p.status(), p.header.origin_ns),
        (Some(PathStatus::Valid), 99)
    );
}

#[test]
fn a_goal_without_a_path_for_give_up_s_fails_and_a_new_goal_plans_again() {
    let mut n = blocked_at(1.0);
    let mut failed = None;
    let mut t = 1.0;
    while failed.is_none() && t < 100.0 {
        t += 0.5;
        // The obstacle stays and is seen (no decay).
        let _ = n.on_scan(t, &scan(START, &barrier(), 70));
        let out = n.on_tick(t);
        failed = published(&n, out);
    }
    let p = failed.expect("the goal fails");
    assert_eq!(p.status(), Some(PathStatus::GoalFailed));
    assert_eq!((p.plan_id, p.goal_id, p.count), (3, 7, 0));
    assert_eq!(t, 61.0, "give_up_s after the path was lost");
    assert_eq!(n.stats().goals_failed, 1);
    // Nothing more for that goal: no retries, no plans on poses or scans.
    let replans = n.stats().replans;
    for k in 0..30 {
        let t = 62.0 + k as f64;
        let _ = n.on_pose(
            t,
            &estimate(pose(START.x, START.y - 0.4 * (k % 2) as f64, 0.0), 80),
        );
        assert!(!n.on_tick(t + 0.5).path);
    }
    assert_eq!(n.on_goal(100.0, &goal(7, 8.0, -2.0, 81)), Output::default());
    assert_eq!(n.stats().replans, replans);
    // A new goal_id is planned (here to a place on this side of the barrier).
    let out = n.on_goal(101.0, &goal(8, 2.0, 2.0, 82));
    let p = published(&n, out).expect("a new goal plans again");
    assert_eq!((p.status(), p.goal_id), (Some(PathStatus::Valid), 8));
}

#[test]
fn a_change_of_failure_is_published_at_most_once_per_retry_period() {
    let mut n = blocked_at(1.0);
    // The vehicle jumps into the wall's inflation and out again, 10 times a second (an
    // estimator restarting): InvalidEndpoints / NoPath alternate, but a change of failure
    // is published at most once per retry_period_s.
    let inside = pose(3.7, -2.0, 0.0);
    assert_eq!(
        n.planner()
            .grid()
            .traversal(n.planner().grid().geometry().cell_at(3.7, -2.0).unwrap()),
        Some(Traversal::Blocked)
    );
    let mut failures = Vec::new();
    for k in 0..50 {
        let t = 1.05 + 0.1 * k as f64;
        let p = if k % 2 == 0 { inside } else { START };
        let out = n.on_pose(t, &estimate(p, 90));
        if let Some(path) = published(&n, out) {
            failures.push((t, path.status().unwrap()));
        }
        if k % 5 == 4 {
            let out = n.on_tick(t);
            if let Some(path) = published(&n, out) {
                failures.push((t, path.status().unwrap()));
            }
        }
    }
    assert!(!failures.is_empty() && failures.len() <= 6, "{failures:?}");
    for w in failures.windows(2) {
        assert!(w[1].0 - w[0].0 >= 1.0 - 1e-9, "{failures:?}");
        assert_ne!(w[1].1, w[0].1);
    }
}

#[test]
fn a_vehicle_outside_the_grid_is_retried_until_it_is_inside() {
    let mut n = node();
    let _ = n.on_pose(0.0, &estimate(pose(-1.0, -2.0, 0.0), 1));
    let out = n.on_goal(0.1, &goal(4, 8.0, -2.0, 2));
    let p = published(&n, out).expect("a failure");
    assert_eq!(p.status(), Some(PathStatus::InvalidEndpoints));
    // Retried on the timer (still outside: nothing new), then when it enters the grid.
    for k in 1..5 {
        assert!(!n.on_tick(0.1 + k as f64).path);
    }
    assert!(n.stats().retries >= 4);
    let out = n.on_pose(5.0, &estimate(START, 3));
    let p = published(&n, out).expect("a path once inside");
    assert_eq!((p.status(), p.goal_id), (Some(PathStatus::Valid), 4));
    // And a goal outside the grid is refused for good.
    let out = n.on_goal(6.0, &goal(5, 20.0, 0.0, 4));
    let p = published(&n, out).expect("refused");
    assert_eq!(p.status(), Some(PathStatus::InvalidEndpoints));
    let retries = n.stats().retries;
    for k in 1..70 {
        assert!(!n.on_tick(6.0 + k as f64).path);
    }
    assert_eq!(n.stats().retries, retries);
}

/// A cancel drops the goal in force: an Empty path with the cancelled goal's id, no replan on
/// the timer, nothing on the next poses; the same goal id afterwards is a new goal. A cancel
/// without a goal, and a command this build does not know, publish nothing.
#[test]
fn a_cancel_drops_the_goal_and_publishes_an_empty_path() {
    let (mut n, p) = planned();
    assert_eq!(p.status(), Some(PathStatus::Valid));
    let goal_id = p.goal_id;
    let mut cancel = Goal::cancel(77);
    cancel.header.origin_ns = 40;
    let out = n.on_goal(2.0, &cancel);
    let e = published(&n, out).expect("an Empty path");
    assert_eq!(e.status(), Some(PathStatus::Empty));
    assert_eq!((e.goal_id, e.count, e.header.origin_ns), (goal_id, 0, 40));
    assert!(e.plan_id > p.plan_id);
    assert_eq!(n.stats().cancels, 1);
    // Nothing to plan for any more: no retry, no replan when the vehicle moves.
    assert!(!n.on_tick(5.0).path);
    assert_eq!(
        n.on_pose(5.1, &estimate(pose(3.0, -2.0, 0.0), 41)),
        Output::default()
    );
    // A second cancel: nothing.
    assert_eq!(n.on_goal(6.0, &Goal::cancel(78)), Output::default());
    assert_eq!(n.stats().cancels, 1);
    // A command this build does not know: refused, nothing published.
    let mut odd = goal(9, 7.65, -2.0, 42);
    odd.command = 200;
    assert_eq!(n.on_goal(6.5, &odd), Output::default());
    // The cancelled goal's id again is a new goal.
    let out = n.on_goal(7.0, &goal(goal_id, 7.65, -2.0, 43));
    let again = published(&n, out).expect("planned again");
    assert_eq!(again.status(), Some(PathStatus::Valid));
}

/// A node like [`planned`]'s with `planner.laser_confirm_s` = `confirm_s`, the vehicle at
/// the first path's highest point looking along it, and a place on the path ahead.
fn planned_confirming(confirm_s: f64) -> (Node, Pose2, (f64, f64)) {
    let grid = OccupancyGrid::from_map(&hall(), GridConfig::default()).unwrap();
    let mut n = Node::new(
        Planner::new(grid, PathStyle::CellCentres),
        NodeParams {
            laser_confirm_s: confirm_s,
            ..params()
        },
    );
    let _ = n.on_pose(0.0, &estimate(START, 1));
    let out = n.on_goal(0.1, &goal(7, 8.0, -2.0, 2));
    let first = published(&n, out).expect("a path for the new goal");
    let pts = points(&first);
    let top = *pts.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    let ahead = *samples(&first).iter().find(|p| p.0 > 6.0).unwrap();
    let here = pose(top.0, top.1, (ahead.1 - top.1).atan2(ahead.0 - top.0));
    let _ = n.on_pose(0.2, &estimate(here, 3));
    (n, here, ahead)
}

#[test]
fn with_laser_confirm_s_a_person_walking_across_the_path_is_not_an_obstacle() {
    let (mut n, here, ahead) = planned_confirming(1.0);
    // A person (0.2 m radius) walks across the path at 1.2 m/s, from 1.2 m on one side to
    // 1.2 m on the other, seen at 25 Hz.
    let mut t = 1.0;
    let mut y = ahead.1 + 1.2;
    let mut scans = 0;
    while y > ahead.1 - 1.2 {
        let person = Disc {
            x: ahead.0,
            y,
            r: 0.2,
        };
        let out = n.on_scan(t, &scan(here, &[person], 100 + scans));
        assert!(
            !out.path,
            "replanned for a person passing at y {y:.2} (t {t:.2})"
        );
        t += 0.04;
        y -= 1.2 * 0.04;
        scans += 1;
    }
    assert_eq!(n.stats().replans, 1, "only the first plan");
    assert!(n.stats().unconfirmed_echoes > 0);

    // The same with laser_confirm_s 0 (every echo an obstacle at once): it replans.
    let (mut n, here, ahead) = planned_confirming(0.0);
    let person = Disc {
        x: ahead.0,
        y: ahead.1,
        r: 0.2,
    };
    assert!(n.on_scan(1.0, &scan(here, &[person], 100)).path);
    assert_eq!(n.stats().unconfirmed_echoes, 0);
}

#[test]
fn with_laser_confirm_s_what_stays_on_the_path_is_planned_around_after_that_time() {
    let (mut n, here, ahead) = planned_confirming(1.0);
    let person = Disc {
        x: ahead.0,
        y: ahead.1,
        r: 0.2,
    };
    let mut t = 1.0;
    let mut replanned_at = None;
    for k in 0..50 {
        if n.on_scan(t, &scan(here, &[person], 200 + k)).path {
            replanned_at = Some(t);
            break;
        }
        t += 0.04;
    }
    let at = replanned_at.expect("a person standing on the path for 2 s is planned around");
    assert!(
        (at - 1.0 - 1.0).abs() < 0.041,
        "replanned {:.2} s after the first echo, want laser_confirm_s (1.0 s)",
        at - 1.0
    );
    let mut p = Path::default();
    n.write_path(&mut p);
    assert_eq!(p.status(), Some(PathStatus::Valid));
    for q in samples(&p) {
        assert!(
            (q.0 - ahead.0).hypot(q.1 - ahead.1) > INFLATION,
            "{q:?} within the person's inflation"
        );
    }

    // A pause longer than CONFIRM_GAP_S restarts the confirmation: seen 0.6 s, unseen 0.3 s,
    // seen 0.6 s again: never 1 s in a row, no obstacle.
    let (mut n, here, ahead) = planned_confirming(1.0);
    let person = Disc {
        x: ahead.0,
        y: ahead.1,
        r: 0.2,
    };
    let mut t = 1.0;
    for phase in 0..2 {
        for k in 0..15 {
            let out = n.on_scan(t, &scan(here, &[person], 300 + phase * 100 + k));
            assert!(!out.path, "replanned at t {t:.2}");
            t += 0.04;
        }
        t += 0.3;
    }
    assert_eq!(n.stats().replans, 1);
}

#[test]
fn the_newest_goal_of_the_history_is_the_one_in_force() {
    let at = |id: u32, stamp_ns: u64| {
        let mut g = goal(id, 1.0, 2.0, 1);
        g.header.stamp_ns = stamp_ns;
        g
    };
    assert_eq!(agv_planner::node::newest_goal([]), None);
    // The launcher's copy of goal 5 (stamp 150) and a later cancel 6 (stamp 200), in either
    // order: the cancel.
    let cancel = Goal {
        header: agv_ipc_types::Header {
            stamp_ns: 200,
            ..Default::default()
        },
        ..Goal::cancel(6)
    };
    let newest = agv_planner::node::newest_goal([at(5, 100), at(5, 150), cancel]);
    assert_eq!(newest.map(|g| g.goal_id), Some(6));
    let newest = agv_planner::node::newest_goal([cancel, at(5, 150), at(5, 100)]);
    assert_eq!(newest.map(|g| g.goal_id), Some(6));
    // A copy older than a new goal of another sender loses to it.
    let newest = agv_planner::node::newest_goal([at(7, 300), at(5, 150)]);
    assert_eq!(newest.map(|g| g.goal_id), Some(7));
}

/// A restarted planner connects to its goal senders one by one, so an older goal (a
/// publisher's history delivered late) can come after a newer one: it is ignored, by its
/// stamp; a newer goal or cancel is taken.
#[test]
fn a_goal_older_than_the_command_in_force_is_ignored() {
    let mut n = node();
    assert!(!n.on_pose(0.0, &estimate(START, 1)).path);
    let stamped = |id: u32, stamp_ns: u64| {
        let mut g = goal(id, 8.0, -2.0, 2);
        g.header.stamp_ns = stamp_ns;
        g
    };
    let out = n.on_goal(0.1, &stamped(7, 2_000));
    assert_eq!(published(&n, out).map(|p| p.goal_id), Some(7));
    // The fleet adapter's older order goal, delivered from its history after this one.
    assert_eq!(n.on_goal(0.2, &stamped(5, 1_000)), Output::default());
    assert_eq!(n.stats().stale_goals, 1);
    // An older cancel is stale too: the goal stays in force.
    let mut old_cancel = Goal::cancel(6);
    old_cancel.header.stamp_ns = 1_500;
    assert_eq!(n.on_goal(0.3, &old_cancel), Output::default());
    assert_eq!((n.stats().stale_goals, n.stats().cancels), (2, 0));
    // A newer goal is taken.
    let out = n.on_goal(0.4, &stamped(8, 3_000));
    assert_eq!(published(&n, out).map(|p| p.goal_id), Some(8));
}
