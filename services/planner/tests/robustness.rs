//! No input makes the crate panic, and the inflation keeps the body off every obstacle.

use core::f64::consts::PI;

use agv_model::{Footprint, Pose2};
use agv_planner::map_server::{parse_map_yaml, parse_pgm};
use agv_planner::movingai::{parse_map, parse_scen};
use agv_planner::{
    Cell, CellState, DStarLite, GridConfig, GridGeometry, GridMap, OccupancyGrid, PathStyle,
    Planner, Traversal, astar,
};
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -20.0f64..20.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => any::<f64>(),
    ]
}

proptest! {
    #[test]
    fn parsers_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300), text in ".{0,300}") {
        let _ = parse_pgm(&bytes);
        let mut pgm = b"P5 3 2 255\n".to_vec();
        pgm.extend(&bytes);
        let _ = parse_pgm(&pgm);
        let mut p2 = b"P2 3 2 9\n".to_vec();
        p2.extend(&bytes);
        let _ = parse_pgm(&p2);
        let _ = parse_map_yaml(&text, std::path::Path::new("x.yaml"));
        let _ = parse_map_yaml(&format!("image: a.pgm\nresolution: 1\norigin: {text}\n"), std::path::Path::new("x.yaml"));
        let _ = parse_map(&text);
        let _ = parse_map(&format!("type octile\nheight 2\nwidth 3\nmap\n{text}"));
        let _ = parse_scen(&text);
        let _ = parse_scen(&format!("version 1\n{text}"));
        let lossy = String::from_utf8_lossy(&bytes);
        let _ = parse_map_yaml(&lossy, std::path::Path::new("x.yaml"));
        let _ = parse_scen(&lossy);
    }

    #[test]
    fn world_inputs_never_panic(
        x in any_f64(), y in any_f64(), theta in any_f64(),
        gx in any_f64(), gy in any_f64(),
        a0 in any_f64(), da in any_f64(), max in any_f64(),
        ranges in proptest::collection::vec(prop_oneof![Just(f32::NAN), Just(0.0f32), -1.0f32..30.0, Just(f32::INFINITY)], 0..50),
        len in any_f64(), width in any_f64(),
    ) {
        let g = GridGeometry::new(0.4, -2.0, -2.0, 12, 10).unwrap();
        let mut map = GridMap::new(g, CellState::Free);
        map.fill_rect(x, y, gx, gy, CellState::Occupied);
        let grid = OccupancyGrid::from_map(&map, GridConfig::default()).unwrap();
        let _ = grid.footprint_collision(Pose2 { x, y, theta }, &Footprint { length: len, width, axle_offset: 0.0 });
        let _ = g.cell_at(x, y);
        let mut planner = Planner::new(grid, PathStyle::DropCollinear);
        let pose = Pose2 { x, y, theta };
        let _ = planner.set_goal(pose, gx, gy);
        let _ = planner.mark_scan(pose, &ranges, a0, da, max);
        let _ = planner.set_pose(Pose2 { x: gx, y: gy, theta });
        let _ = planner.plan();
        let _ = OccupancyGrid::new(g, GridConfig { clearance: len, ..GridConfig::default() });
        let _ = GridGeometry::new(x, y, gx, 3, 3);
        let _ = GridGeometry::covering(x.abs(), y, gx, len, width);
    }

    #[test]
    fn cells_outside_are_errors(col in any::<usize>(), row in any::<usize>()) {
        let m = parse_map("type octile\nheight 3\nwidth 4\nmap\n....\n.@..\n....\n").unwrap();
        let c = Cell::new(col, row);
        let inside = col < 4 && row < 3;
        prop_assert_eq!(DStarLite::new(&m, c, Cell::new(0, 0)).is_ok(), inside);
        prop_assert_eq!(DStarLite::new(&m, Cell::new(0, 0), c).is_ok(), inside);
        prop_assert_eq!(astar(&m, c, Cell::new(0, 0)).is_ok(), inside);
        let mut d = DStarLite::new(&m, Cell::new(0, 0), Cell::new(3, 2)).unwrap();
        prop_assert_eq!(d.move_start(c).is_ok(), inside);
        prop_assert_eq!(d.update_cells(&m, &[c]).is_ok(), inside);
    }

    /// The inflation guarantee: with the body's reference point anywhere in a traversable
    /// cell (where the path runs), at any heading, the body overlaps no occupied cell.
    #[test]
    fn the_body_stays_off_obstacles_from_any_traversable_cell(
        occupied in proptest::collection::vec((0usize..20, 0usize..16), 1..12),
        clearance in 0.0f64..0.4,
        resolution in prop_oneof![Just(0.4), 0.1f64..0.6],
        length in 0.3f64..1.6,
        width in 0.2f64..1.0,
        axle_offset in -0.3f64..0.3,
        samples in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, -PI..PI), 40),
    ) {
        let footprint = Footprint { length, width, axle_offset };
        let g = GridGeometry::new(resolution, 0.0, 0.0, 20, 16).unwrap();
        let mut map = GridMap::new(g, CellState::Free);
        for &(c, r) in &occupied {
            map.set(Cell::new(c, r), CellState::Occupied);
        }
        let grid = OccupancyGrid::from_map(&map, GridConfig { footprint, clearance, ..GridConfig::default() }).unwrap();
        let (ox, oy) = g.origin();
        for i in 0..g.len() {
            let cell = g.cell_of(i);
            if grid.traversal(cell) == Some(Traversal::Blocked) {
                continue;
            }
            for &(fx, fy, theta) in &samples {
                let pose = Pose2 {
                    x: ox + (cell.col as f64 + fx) * resolution,
                    y: oy + (cell.row as f64 + fy) * resolution,
                    theta,
                };
                prop_assert_eq!(grid.footprint_collision(pose, &footprint).unwrap(), None, "{:?} at {:?}", cell, pose);
            }
        }
    }
}
