//! The default world: the unknown obstacle blocks the given map's shortest path, a path
//! around it exists, and landmarks and reflectors are in sight all along the route.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use agv_model::Pose2;
use agv_sim::export::{Cell, Layer, OccupancyGrid};
use agv_sim::raycast::{Lidar, cast, sensor_pose, visible_reflectors};
use agv_sim::{ObjectId, ObjectKind, Vec2, World};

use crate::paper_hall;

const RESOLUTION: f64 = 0.4;

/// Cells within `radius` of an occupied cell's square (or not free at all) are blocked.
fn inflate(grid: &OccupancyGrid, radius: f64, blocked_if_not_free: bool) -> Vec<bool> {
    let (w, h) = (grid.width, grid.height);
    let mut blocked = vec![false; w * h];
    let reach = (radius / grid.resolution).ceil() as isize + 1;
    for row in 0..h {
        for col in 0..w {
            match grid.get(col, row) {
                Some(Cell::Occupied) => {}
                Some(Cell::Unknown) if blocked_if_not_free => {
                    blocked[row * w + col] = true;
                    continue;
                }
                _ => continue,
            }
            let lo = grid.center_of(col, row);
            let half = grid.resolution / 2.0;
            for dr in -reach..=reach {
                for dc in -reach..=reach {
                    let (c, r) = (col as isize + dc, row as isize + dr);
                    if c < 0 || r < 0 || c >= w as isize || r >= h as isize {
                        continue;
                    }
                    let p = grid.center_of(c as usize, r as usize);
                    // Distance from p to the occupied cell's square.
                    let dx = ((p.x - lo.x).abs() - half).max(0.0);
                    let dy = ((p.y - lo.y).abs() - half).max(0.0);
                    if dx.hypot(dy) <= radius {
                        blocked[r as usize * w + c as usize] = true;
                    }
                }
            }
        }
    }
    blocked
}

/// Shortest 8-connected path (no corner cutting) from `from` to `to` avoiding `blocked`;
/// its length in m and its cells.
fn shortest(
    grid: &OccupancyGrid,
    blocked: &[bool],
    from: (usize, usize),
    to: (usize, usize),
) -> Option<(f64, Vec<(usize, usize)>)> {
    let (w, h) = (grid.width, grid.height);
    let idx = |c: usize, r: usize| r * w + c;
    let mut dist = vec![f64::INFINITY; w * h];
    let mut prev = vec![usize::MAX; w * h];
    let mut heap = BinaryHeap::new();
    dist[idx(from.0, from.1)] = 0.0;
    // Costs in micrometres as integers so the heap orders them.
    heap.push(Reverse((0u64, idx(from.0, from.1))));
    while let Some(Reverse((d_um, i))) = heap.pop() {
        if d_um > (dist[i] * 1e6).round() as u64 {
            continue;
        }
        if i == idx(to.0, to.1) {
            break;
        }
        let (c, r) = ((i % w) as isize, (i / w) as isize);
        for (dc, dr) in [
            (-1, 0),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ] {
            let (nc, nr) = (c + dc, r + dr);
            if nc < 0 || nr < 0 || nc >= w as isize || nr >= h as isize {
                continue;
            }
            let j = idx(nc as usize, nr as usize);
            if blocked[j] {
                continue;
            }
            if dc != 0
                && dr != 0
                && (blocked[idx((c + dc) as usize, r as usize)]
                    || blocked[idx(c as usize, (r + dr) as usize)])
            {
                continue;
            }
            let step = if dc != 0 && dr != 0 { 2f64.sqrt() } else { 1.0 } * grid.resolution;
            let nd = dist[i] + step;
            if nd < dist[j] - 1e-9 {
                dist[j] = nd;
                prev[j] = i;
                heap.push(Reverse(((nd * 1e6).round() as u64, j)));
            }
        }
    }
    let goal = idx(to.0, to.1);
    if !dist[goal].is_finite() {
        return None;
    }
    let mut cells = vec![to];
    let mut i = goal;
    while prev[i] != usize::MAX {
        i = prev[i];
        cells.push((i % w, i / w));
    }
    cells.reverse();
    Some((dist[goal], cells))
}

struct Plans {
    known: (f64, Vec<(usize, usize)>),
    all: (f64, Vec<(usize, usize)>),
    grid: OccupancyGrid,
    unknown_inflated: Vec<bool>,
}

/// The body's circumradius, the inflation the brief asks for.
fn circumradius(world: &World) -> f64 {
    let radius = world.vehicle.footprint().circumradius();
    assert!((radius - 0.583).abs() < 1e-3);
    radius
}

/// The shortest paths on the given map and on the true map, obstacles inflated by `radius`.
fn plans(world: &World, radius: f64) -> Plans {
    let known = OccupancyGrid::rasterise(world, RESOLUTION, Layer::Known).unwrap();
    let unknown = OccupancyGrid::rasterise(world, RESOLUTION, Layer::Unknown).unwrap();
    let blocked_known = inflate(&known, radius, true);
    let unknown_inflated = inflate(&unknown, radius, false);
    let blocked_all: Vec<bool> = blocked_known
        .iter()
        .zip(&unknown_inflated)
        .map(|(a, b)| *a || *b)
        .collect();
    let start = known
        .cell_of(Vec2::new(world.start.x, world.start.y))
        .unwrap();
    let goal = known
        .cell_of(Vec2::new(world.goal.x, world.goal.y))
        .unwrap();
    let on_known = shortest(&known, &blocked_known, start, goal).expect("a path on the given map");
    let on_all =
        shortest(&known, &blocked_all, start, goal).expect("a path around the unknown obstacle");
    Plans {
        known: on_known,
        all: on_all,
        grid: known,
        unknown_inflated,
    }
}

#[test]
fn the_unknown_obstacle_blocks_the_first_plan() {
    let world = paper_hall();
    let p = plans(&world, circumradius(&world));
    let (l_known, path_known) = &p.known;
    let (l_all, path_all) = &p.all;
    let crossed = path_known
        .iter()
        .filter(|(c, r)| p.unknown_inflated[r * p.grid.width + c])
        .count();
    let top = path_all
        .iter()
        .map(|&(c, r)| p.grid.center_of(c, r).y)
        .fold(f64::NEG_INFINITY, f64::max);
    eprintln!(
        "paper hall at {RESOLUTION} m, inflated by {:.3} m: given-map path {l_known:.2} m \
         ({crossed} of its {} cells in the unknown obstacle's inflation); \
         true path {l_all:.2} m, detour up to y = {top:.2}",
        world.vehicle.footprint().circumradius(),
        path_known.len()
    );
    assert!(
        crossed > 0,
        "the given map's shortest path must cross the unknown obstacle"
    );
    // Strictly longer by more than a cell: every shortest path of the given map is blocked,
    // not just the one this search happened to pick.
    assert!(*l_all > l_known + RESOLUTION, "{l_all} vs {l_known}");
    // The detour goes north (the south gap by the crate is too narrow).
    assert!(top > -1.2, "{top}");
    // The goal is several metres from the start.
    let d = (world.goal.x - world.start.x).hypot(world.goal.y - world.start.y);
    assert!((5.0..=7.0).contains(&d), "{d}");
    // Exactly one unknown object.
    assert_eq!(world.bodies().filter(|b| !b.object.known).count(), 1);
}

#[test]
fn the_scenario_holds_for_other_inflations() {
    // Planners inflate differently (half the width, the circumradius, plus a clearance,
    // rounded up to cells): from 0.3 m to 0.9 m the first plan still crosses the unknown
    // obstacle, the detour exists and goes north (the south gap is 0.6 m, the vehicle's
    // width).
    let world = paper_hall();
    for radius in [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9] {
        let p = plans(&world, radius);
        let crossed = p
            .known
            .1
            .iter()
            .any(|(c, r)| p.unknown_inflated[r * p.grid.width + c]);
        let top = p
            .all
            .1
            .iter()
            .map(|&(c, r)| p.grid.center_of(c, r).y)
            .fold(f64::NEG_INFINITY, f64::max);
        eprintln!(
            "inflation {radius} m: given-map path {:.2} m, true path {:.2} m, up to y = {top:.2}",
            p.known.0, p.all.0
        );
        assert!(
            crossed && p.all.0 > p.known.0 + RESOLUTION && top > -1.2,
            "{radius}"
        );
    }
}

/// Poses along a path (cell centres, heading toward the next cell), plus the start pose.
fn route(world: &World, grid: &OccupancyGrid, cells: &[(usize, usize)]) -> Vec<Pose2> {
    let mut out = vec![world.start];
    for pair in cells.windows(2) {
        let a = grid.center_of(pair[0].0, pair[0].1);
        let b = grid.center_of(pair[1].0, pair[1].1);
        out.push(Pose2 {
            x: a.x,
            y: a.y,
            theta: (b.y - a.y).atan2(b.x - a.x),
        });
    }
    out.push(world.goal);
    out
}

/// Poles the laser sees as spike landmarks from `pose`: hit by at least one beam of a
/// noise-free scan within 10 m, with a neighbouring beam more than 0.5 m farther.
fn spike_poles(world: &World, pose: Pose2) -> usize {
    let lidar = Lidar::new(world);
    let p = lidar.params();
    let sensor = sensor_pose(pose, p.offset_m);
    let origin = Vec2::new(sensor.x, sensor.y);
    let hits: Vec<_> = (0..p.beams())
        .map(|i| cast(world, origin, sensor.theta + p.beam_angle(i), p.max_range_m))
        .collect();
    let mut seen: Vec<ObjectId> = Vec::new();
    for i in 0..hits.len() {
        let Some(h) = hits[i] else { continue };
        if h.kind != ObjectKind::Pole || h.range > 10.0 || seen.contains(&h.id) {
            continue;
        }
        let farther = |j: Option<usize>| {
            j.and_then(|j| hits.get(j).copied())
                .is_some_and(|n| n.is_none_or(|n| n.id != h.id && n.range > h.range + 0.5))
        };
        // The beams just outside the run of beams on this pole.
        let mut lo = i;
        while lo > 0 && hits[lo - 1].is_some_and(|n| n.id == h.id) {
            lo -= 1;
        }
        let mut hi = i;
        while hits
            .get(hi + 1)
            .is_some_and(|n| n.is_some_and(|n| n.id == h.id))
        {
            hi += 1;
        }
        if farther(lo.checked_sub(1)) || farther(Some(hi + 1)) {
            seen.push(h.id);
        }
    }
    seen.len()
}

#[test]
fn landmarks_and_reflectors_in_sight_along_the_route() {
    let world = paper_hall();
    let p = plans(&world, circumradius(&world));
    let n = &world.nav200;
    let (mut min_poles, mut min_reflectors) = (usize::MAX, usize::MAX);
    for (name, cells) in [("first plan", &p.known.1), ("detour", &p.all.1)] {
        for pose in route(&world, &p.grid, cells) {
            // The first plan runs through the unknown obstacle; skip poses inside it.
            if agv_sim::clearance(&world, pose) <= 0.0 {
                continue;
            }
            let poles = spike_poles(&world, pose);
            let head = Vec2::new(pose.x, pose.y);
            let reflectors = visible_reflectors(&world, head, n.min_range_m, n.max_range_m).len();
            assert!(
                poles >= 3,
                "{name}: only {poles} poles in sight at {pose:?}"
            );
            assert!(
                reflectors > n.min_reflectors as usize,
                "{name}: only {reflectors} reflectors in sight at {pose:?}"
            );
            if std::env::var_os("AGV_SIM_DEBUG").is_some() {
                eprintln!(
                    "{name} {:.2} {:.2} {:.2}: {poles} poles, {reflectors} reflectors",
                    pose.x, pose.y, pose.theta
                );
            }
            min_poles = min_poles.min(poles);
            min_reflectors = min_reflectors.min(reflectors);
        }
    }
    eprintln!(
        "along both routes: at least {min_poles} spike poles and {min_reflectors} reflectors in sight"
    );
}

#[test]
fn poles_stand_in_the_open_off_the_route() {
    let world = paper_hall();
    let p = plans(&world, circumradius(&world));
    let points: Vec<Vec2> = p
        .known
        .1
        .iter()
        .chain(&p.all.1)
        .map(|&(c, r)| p.grid.center_of(c, r))
        .collect();
    let mut closest_route = f64::INFINITY;
    for (i, pole) in world.poles.iter().enumerate() {
        let c = pole.shape.bound().center;
        let to_route = points
            .iter()
            .map(|q| q.dist(c))
            .fold(f64::INFINITY, f64::min);
        closest_route = closest_route.min(to_route);
        assert!(
            to_route >= 1.0,
            "pole[{i}] is {to_route:.2} m from the route"
        );
        // At least 0.6 m from every other object: the laser sees a clear spike.
        for body in world.bodies().filter(|b| b.id.kind != ObjectKind::Pole) {
            let d = body.object.shape.distance_to_point(c);
            assert!(d >= 0.6, "pole[{i}] is {d:.2} m from {}", body.id);
        }
    }
    assert_eq!(world.poles.len(), 12);
    eprintln!("poles: nearest to the route {closest_route:.2} m");
}

/// Prints the given map inflated by the circumradius (`#` occupied, `+` blocked by the
/// inflation, `u` blocked only by the unknown obstacle, blank unknown):
/// `cargo test -p agv-sim --test all print_grid -- --ignored --nocapture`.
#[test]
#[ignore = "a picture for people, not a check"]
fn print_grid() {
    let world = paper_hall();
    let radius = world.vehicle.footprint().circumradius();
    let known = OccupancyGrid::rasterise(&world, RESOLUTION, Layer::Known).unwrap();
    let unknown = OccupancyGrid::rasterise(&world, RESOLUTION, Layer::Unknown).unwrap();
    let bk = inflate(&known, radius, true);
    let bu = inflate(&unknown, radius, false);
    for row in (0..known.height).rev() {
        let mut line = String::new();
        for col in 0..known.width {
            let i = row * known.width + col;
            let ch = match (known.get(col, row).unwrap(), bk[i], bu[i]) {
                (Cell::Occupied, _, _) => '#',
                (Cell::Unknown, _, _) => ' ',
                (_, true, _) => '+',
                (_, false, true) => 'u',
                _ => '.',
            };
            line.push(ch);
        }
        eprintln!("{line}");
    }
}
