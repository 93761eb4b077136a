//! The paper's experiment in miniature (section 7, Figs. 9-12): a 10 x 8 m hall at 0.4 m with
//! known obstacles, start (1.65, -2), a goal several metres away, and an obstacle the map does
//! not have lying across the first path. The vehicle follows the path cell by cell, scans with
//! a synthetic LMS151 (270 deg, 0.5 deg) at every step and replans with D* Lite; the body must
//! never overlap an occupied cell of the grid nor any real obstacle, and it must reach the
//! goal.

use core::f64::consts::PI;

use agv_model::{Footprint, Pose2, wrap_angle};

use crate::geometry::{Cell, GridGeometry};
use crate::map::{CellState, GridMap};
use crate::occupancy::{GridConfig, OccupancyGrid, PAPER_FOOTPRINT, Traversal};
use crate::path::PathStyle;
use crate::planner::Planner;

#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

/// Distance along the unit ray (ox, oy) + t (dx, dy) to the rectangle, if it is hit.
fn ray_rect(ox: f64, oy: f64, dx: f64, dy: f64, r: &Rect) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for (o, d, lo, hi) in [(ox, dx, r.x0, r.x1), (oy, dy, r.y0, r.y1)] {
        if d.abs() < 1e-15 {
            if o < lo || o > hi {
                return None;
            }
        } else {
            let (a, b) = ((lo - o) / d, (hi - o) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1).then_some(t0)
}

/// A synthetic LMS151 scan of `world` from `sensor`: 541 beams over 270 deg; 0 (no echo)
/// beyond `max_range`.
fn scan(world: &[Rect], sensor: Pose2, max_range: f64) -> (Vec<f32>, f64, f64) {
    let step = 0.5f64.to_radians();
    let start = -135f64.to_radians();
    let ranges = (0..541)
        .map(|i| {
            let a = sensor.theta + start + i as f64 * step;
            let (dy, dx) = a.sin_cos();
            let r = world
                .iter()
                .filter_map(|w| ray_rect(sensor.x, sensor.y, dx, dy, w))
                .fold(f64::INFINITY, f64::min);
            if r <= max_range { r as f32 } else { 0.0 }
        })
        .collect();
    (ranges, start, step)
}

/// Whether the body at `pose` overlaps a rectangle of `world` (separating axes).
fn body_hits_world(world: &[Rect], pose: Pose2, fp: &Footprint) -> bool {
    let body = fp.corners(pose);
    let (s, c) = pose.theta.sin_cos();
    let axes = [(1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)];
    world.iter().any(|r| {
        let rect = [(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)];
        !axes.iter().any(|&(ax, ay)| {
            let span = |pts: &[(f64, f64)]| {
                pts.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                        let v = p.0 * ax + p.1 * ay;
                        (lo.min(v), hi.max(v))
                    })
            };
            let (a0, a1) = span(&body);
            let (b0, b1) = span(&rect);
            a1 <= b0 || b1 <= a0
        })
    })
}

/// Checks the body along a straight move from `a` to `b` (after turning on the spot at `a`
/// from `heading` to the move's heading), against the grid and the real world; returns the
/// new heading.
fn check_move(
    grid: &OccupancyGrid,
    world: &[Rect],
    a: (f64, f64),
    b: (f64, f64),
    heading: f64,
) -> f64 {
    let fp = PAPER_FOOTPRINT;
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let new_heading = if len > 1e-9 {
        (b.1 - a.1).atan2(b.0 - a.0)
    } else {
        heading
    };
    let turn = wrap_angle(new_heading - heading);
    let mut poses = Vec::new();
    for k in 0..=16 {
        poses.push(Pose2 {
            x: a.0,
            y: a.1,
            theta: heading + turn * k as f64 / 16.0,
        });
    }
    let n = (len / 0.02).ceil().max(1.0) as usize;
    for k in 0..=n {
        let t = k as f64 / n as f64;
        poses.push(Pose2 {
            x: a.0 + t * (b.0 - a.0),
            y: a.1 + t * (b.1 - a.1),
            theta: new_heading,
        });
    }
    for p in poses {
        assert_eq!(
            grid.footprint_collision(p, &fp).unwrap(),
            None,
            "body at {p:?} overlaps an occupied cell of the grid"
        );
        assert!(
            !body_hits_world(world, p, &fp),
            "body at {p:?} overlaps a real obstacle"
        );
    }
    new_heading
}

#[test]
fn replans_around_an_unknown_obstacle_and_the_body_never_touches_one() {
    // The hall: x 0 .. 10 m, y -4 .. 4 m, 25 x 20 cells of 0.4 m.
    let g = GridGeometry::new(0.4, 0.0, -4.0, 25, 20).unwrap();
    let mut known = vec![
        Rect {
            x0: 0.0,
            y0: -4.0,
            x1: 10.0,
            y1: -3.6,
        },
        Rect {
            x0: 0.0,
            y0: 3.6,
            x1: 10.0,
            y1: 4.0,
        },
        Rect {
            x0: 0.0,
            y0: -4.0,
            x1: 0.4,
            y1: 4.0,
        },
        Rect {
            x0: 9.6,
            y0: -4.0,
            x1: 10.0,
            y1: 4.0,
        },
        // Known obstacles (Fig. 9's boxes): one from the top wall, one from the bottom wall.
        Rect {
            x0: 2.4,
            y0: 2.0,
            x1: 3.2,
            y1: 3.6,
        },
        Rect {
            x0: 7.2,
            y0: -3.6,
            x1: 8.0,
            y1: -2.4,
        },
    ];
    let mut map = GridMap::new(g, CellState::Free);
    for r in &known {
        map.fill_rect(r.x0, r.y0, r.x1, r.y1, CellState::Occupied);
    }
    let grid = OccupancyGrid::from_map(&map, GridConfig::default()).unwrap();
    let mut planner = Planner::new(grid, PathStyle::CellCentres);
    let start = Pose2 {
        x: 1.65,
        y: -2.0,
        theta: 0.0,
    };
    let goal = (8.2, 2.0);
    planner.set_goal(start, goal.0, goal.1).unwrap();
    let first = planner.plan().unwrap();
    assert_eq!(first.cells.first(), Some(&g.cell_at(1.65, -2.0).unwrap()));
    assert_eq!(
        first.cells.last(),
        Some(&g.cell_at(goal.0, goal.1).unwrap())
    );
    for c in &first.cells {
        assert_ne!(planner.grid().traversal(*c), Some(Traversal::Blocked));
    }

    // The unknown obstacle: 1.2 x 1.2 m (3 x 3 cells) centred on the middle of the first path.
    let mid = first.cells[first.cells.len() / 2];
    let (cx, cy) = g.cell_center(mid);
    let unknown = Rect {
        x0: cx - 0.6,
        y0: cy - 0.6,
        x1: cx + 0.6,
        y1: cy + 0.6,
    };
    known.push(unknown);
    let world = known;
    let crossed: Vec<Cell> = first
        .cells
        .iter()
        .copied()
        .filter(|c| {
            let (x, y) = g.cell_center(*c);
            x > unknown.x0 && x < unknown.x1 && y > unknown.y0 && y < unknown.y1
        })
        .collect();
    assert!(
        !crossed.is_empty(),
        "the obstacle lies across the first path"
    );

    // Drive: one cell per step, scan (2.5 m range, so the obstacle is found on the way),
    // replan.
    let sensor_offset = 0.3;
    let max_range = 2.5;
    let mut pos = (start.x, start.y);
    let mut heading = start.theta;
    let mut path = first.clone();
    let mut replanned_around = None;
    let mut steps = 0;
    let goal_cell = g.cell_at(goal.0, goal.1).unwrap();
    loop {
        let here = g.cell_at(pos.0, pos.1).unwrap();
        let centre = g.cell_center(here);
        let at_centre = (pos.0 - centre.0).hypot(pos.1 - centre.1) < 1e-9;
        let target = if !at_centre {
            here
        } else if path.cells.len() > 1 && path.cells[0] == here {
            path.cells[1]
        } else {
            panic!("the path does not start at the vehicle's cell {here}")
        };
        let b = g.cell_center(target);
        heading = check_move(planner.grid(), &world, pos, b, heading);
        pos = b;
        let pose = Pose2 {
            x: pos.0,
            y: pos.1,
            theta: heading,
        };
        planner.set_pose(pose).unwrap();
        if target == goal_cell {
            break;
        }
        let sensor = Pose2 {
            x: pos.0 + sensor_offset * heading.cos(),
            y: pos.1 + sensor_offset * heading.sin(),
            theta: heading,
        };
        let (ranges, a0, da) = scan(&world, sensor, max_range);
        let report = planner
            .mark_scan(sensor, &ranges, a0, da, max_range)
            .unwrap();
        assert!(report.no_echo > 0, "walls beyond 2.5 m give no echo");
        path = match planner.plan() {
            Ok(p) => p,
            Err(e) => {
                let grid = planner.grid();
                for row in (0..g.height()).rev() {
                    let line: String = (0..g.width())
                        .map(|col| {
                            let c = Cell::new(col, row);
                            match (grid.state(c), grid.traversal(c)) {
                                (Some(CellState::Occupied), _) => '#',
                                (_, Some(Traversal::Blocked)) => 'x',
                                (Some(CellState::Unknown), _) => '?',
                                _ => '.',
                            }
                        })
                        .collect();
                    eprintln!("{line}");
                }
                let a =
                    crate::astar::astar(grid, g.cell_at(pos.0, pos.1).unwrap(), goal_cell).unwrap();
                panic!("{e:?}; A* says {}", a.cost());
            }
        };
        let blocks_first = crossed
            .iter()
            .any(|c| planner.grid().traversal(*c) == Some(Traversal::Blocked));
        if blocks_first && replanned_around.is_none() {
            replanned_around = Some((path.clone(), planner.grid().clone()));
        }
        steps += 1;
        assert!(steps < 200, "the vehicle does not reach the goal");
    }

    let (replanned, grid) =
        replanned_around.expect("the laser found the obstacle on the first path");
    assert!(
        planner.dstar().unwrap().km() > 0.0,
        "the start moved before the change"
    );
    // The path replanned when the obstacle was found avoids it: no blocked cell, no cell
    // inside it, and the body along it never overlaps an occupied cell of the grid of that
    // moment at any heading. (Later replans, as more of the obstacle comes into view, are
    // checked by the drive itself, against the real obstacles.)
    for c in &replanned.cells {
        assert_ne!(grid.traversal(*c), Some(Traversal::Blocked), "{c}");
        let (x, y) = g.cell_center(*c);
        assert!(!(x > unknown.x0 && x < unknown.x1 && y > unknown.y0 && y < unknown.y1));
    }
    for w in replanned.points.windows(2) {
        for k in 0..=20 {
            let t = k as f64 / 20.0;
            for j in 0..8 {
                let p = Pose2 {
                    x: w[0].0 + t * (w[1].0 - w[0].0),
                    y: w[0].1 + t * (w[1].1 - w[0].1),
                    theta: j as f64 * PI / 4.0,
                };
                assert_eq!(grid.footprint_collision(p, &PAPER_FOOTPRINT).unwrap(), None);
            }
        }
    }
    assert!(replanned.cost_m > first.cost_m, "the way round is longer");
    // The obstacle's near face is in the laser layer, the map's walls are intact.
    let grid = planner.grid();
    assert!(
        (0..g.len())
            .map(|i| g.cell_of(i))
            .any(|c| grid.seen_state(c) == Some(CellState::Occupied)
                && grid.known_state(c) == Some(CellState::Free))
    );
    assert_eq!(grid.known_map(), map);
}
