//! No input makes the core panic: arbitrary and mutated world files, arbitrary poses and
//! commands; and the ray caster's hits lie on the outlines.

use std::path::Path;

use agv_model::{Pose2, Wheels};
use agv_sim::geometry::{Circle, Polygon, Shape};
use agv_sim::raycast::Lidar;
use agv_sim::vehicle::Vehicle;
use agv_sim::{Vec2, World, world::PAPER_HALL_TOML};
use proptest::prelude::*;

use crate::paper_hall;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn parse_never_panics(text in "\\PC{0,300}") {
        let _ = World::parse(&text, Path::new("fuzz.toml"));
    }

    #[test]
    fn mutated_default_world_never_panics(at in 0usize..PAPER_HALL_TOML.len(), cut in 0usize..20, insert in "[ -~\\n]{0,12}") {
        let mut text = PAPER_HALL_TOML.to_string();
        let end = (at + cut).min(text.len());
        text.replace_range(at..end, &insert);
        if let Err(e) = World::parse(&text, Path::new("worlds/paper-hall.toml")) {
            // Every error is one line naming the file.
            let line = e.to_string();
            prop_assert!(line.starts_with("worlds/paper-hall.toml"), "{}", line);
            prop_assert!(!line.contains('\n'), "{}", line);
        }
    }

    #[test]
    fn scans_from_any_pose(x in proptest::num::f64::ANY, y in proptest::num::f64::ANY, theta in proptest::num::f64::ANY) {
        let world = paper_hall();
        let mut lidar = Lidar::new(&world);
        let scan = lidar.scan(&world, Pose2 { x, y, theta });
        prop_assert_eq!(scan.ranges.len(), 541);
        prop_assert!(scan.ranges.iter().all(|r| r.is_finite() && *r >= 0.0));
    }

    #[test]
    fn scans_inside_the_hall_always_echo(x in 0.6f64..9.4, y in -5.4f64..1.4, theta in -4.0f64..4.0) {
        let world = paper_hall();
        let mut lidar = Lidar::new(&world);
        let scan = lidar.scan(&world, Pose2 { x, y, theta });
        // A closed hall: every beam has an echo, within the hall's diagonal.
        prop_assert!(scan.ranges.iter().all(|r| *r > 0.0 && *r < 13.5));
    }

    #[test]
    fn vehicle_takes_any_command(cmds in proptest::collection::vec(
        (proptest::num::f64::ANY, proptest::num::f64::ANY, proptest::num::f64::ANY), 1..20)
    ) {
        let world = paper_hall();
        let mut v = Vehicle::new(&world);
        for (r, l, dt) in cmds {
            v.command_wheels(Wheels { right: r, left: l });
            let _ = v.step(&world, dt.abs().min(0.5));
            let p = v.pose();
            prop_assert!(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite());
            prop_assert!(v.wheel_velocities().right.abs() <= world.drives.max_speed_rad_s);
        }
    }

    #[test]
    fn ray_hits_lie_on_the_outline(
        cx in -5.0f64..5.0, cy in -5.0f64..5.0, w in 0.1f64..3.0, h in 0.1f64..3.0,
        ox in -10.0f64..10.0, oy in -10.0f64..10.0, angle in -4.0f64..4.0,
    ) {
        let dir = Vec2::from_angle(angle);
        let origin = Vec2::new(ox, oy);
        let rect = Polygon::rect(Vec2::new(cx - w / 2.0, cy - h / 2.0), Vec2::new(cx + w / 2.0, cy + h / 2.0)).unwrap();
        let circle = Circle { center: Vec2::new(cx, cy), radius: w / 2.0 };
        for shape in [Shape::Polygon(rect.clone()), Shape::Circle(circle)] {
            if let Some(t) = shape.ray(origin, dir) {
                let p = origin + dir * t;
                let on = match &shape {
                    Shape::Polygon(poly) => poly.boundary_distance(p),
                    Shape::Circle(c) => (p.dist(c.center) - c.radius).abs(),
                };
                prop_assert!(on < 1e-9, "hit {:?} is {} off the outline", p, on);
                // Nothing of the shape lies on the ray before the hit (sampled).
                for k in 1..50 {
                    let q = origin + dir * (t * k as f64 / 50.0);
                    prop_assert!(!shape.contains(q) || shape.contains(origin), "{:?} inside before the hit", q);
                }
            }
        }
    }
}
