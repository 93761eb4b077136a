//! Ray casting on hand-computed geometries, the scan's frame and intensities, the NAV200's
//! line of sight.

use std::f64::consts::PI;

use agv_model::Pose2;
use agv_sim::raycast::{Lidar, cast, visible_reflectors};
use agv_sim::{ObjectKind, Vec2};

use crate::world;

/// A wall whose face is the line x = 5, from y = -50 to 50.
const WALL_X5: &str = "[[wall]]\nshape = \"rect\"\nmin = [5.0, -50.0]\nmax = [5.2, 50.0]\n";

/// A circle obstacle of radius 0.5 at (3, 0).
const CIRCLE_30: &str =
    "[[obstacle]]\nshape = \"circle\"\ncenter = [3.0, 0.0]\nradius = 0.5\nknown = true\n";

const O: Vec2 = Vec2::new(0.0, 0.0);

#[test]
fn wall_at_x5_reads_5_over_cos() {
    let w = world(WALL_X5);
    for deg in [0.0f64, 10.0, -25.0, 45.0, -60.0, 80.0] {
        let a = deg.to_radians();
        let hit = cast(&w, O, a, 100.0).expect("a hit");
        let want = 5.0 / a.cos();
        assert!(
            (hit.range - want).abs() < 1e-12,
            "{deg} deg: {} vs {want}",
            hit.range
        );
        assert_eq!(hit.kind, ObjectKind::Wall);
        assert!((hit.point.x - 5.0).abs() < 1e-12);
        assert!((hit.reflectivity - 0.3).abs() < 1e-15);
    }
    // Away from the wall, or beyond the maximum range: nothing.
    assert!(cast(&w, O, PI, 100.0).is_none());
    assert!(cast(&w, O, 100f64.to_radians(), 100.0).is_none());
    assert!(cast(&w, O, 0.0, 4.99).is_none());
    assert!(cast(&w, O, 0.0, 5.0).is_some());
}

#[test]
fn circle_ahead_tangent_and_just_outside() {
    let w = world(CIRCLE_30);
    let hit = cast(&w, O, 0.0, 100.0).unwrap();
    assert!((hit.range - 2.5).abs() < 1e-12);
    assert_eq!(hit.kind, ObjectKind::Obstacle);
    // The tangent from the origin to the circle: at asin(r / d), at distance sqrt(d^2 - r^2).
    let tangent = (0.5f64 / 3.0).asin();
    let touch = (9.0f64 - 0.25).sqrt();
    for a in [tangent, -tangent, tangent - 1e-9] {
        let hit = cast(&w, O, a, 100.0).unwrap_or_else(|| panic!("tangent ray {a} missed"));
        assert!((hit.range - touch).abs() < 1e-4, "{a}: {}", hit.range);
    }
    // An angle in between: the law of cosines. Ray at 5 deg meets |p - c| = r.
    let a = 5f64.to_radians();
    let hit = cast(&w, O, a, 100.0).unwrap();
    let want = 3.0 * a.cos() - (0.25 - (3.0 * a.sin()).powi(2)).sqrt();
    assert!((hit.range - want).abs() < 1e-12);
    // Just outside the tangent: a miss.
    for a in [tangent + 1e-6, -tangent - 1e-6, tangent + 0.01] {
        assert!(cast(&w, O, a, 100.0).is_none(), "ray {a} should miss");
    }
}

#[test]
fn polygon_corner() {
    // A square [2, 3] x [-0.5, 0.5]; the ray through its corner (2, 0.5).
    let w = world(
        "[[obstacle]]\nshape = \"polygon\"\npoints = [[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]]\nknown = true\n",
    );
    let corner = 0.5f64.atan2(2.0);
    let hit = cast(&w, O, corner, 100.0).expect("the corner is hit");
    assert!((hit.range - 2f64.hypot(0.5)).abs() < 1e-9, "{}", hit.range);
    // Just below: the front face x = 2.
    let a = corner - 1e-4;
    let hit = cast(&w, O, a, 100.0).unwrap();
    assert!((hit.range - 2.0 / a.cos()).abs() < 1e-12);
    // Just above: the ray passes over the top face's far end? It passes above (2, 0.5) and
    // the top face y = 0.5 lies below the ray for x >= 2: a miss.
    assert!(cast(&w, O, corner + 1e-4, 100.0).is_none());
    // From above, the top face: from (2.5, 2) straight down, range 1.5.
    let hit = cast(&w, Vec2::new(2.5, 2.0), -PI / 2.0, 100.0).unwrap();
    assert!((hit.range - 1.5).abs() < 1e-12);
}

#[test]
fn nearest_of_two_wins_in_either_order() {
    for text in [
        format!("{WALL_X5}{CIRCLE_30}"),
        format!("{CIRCLE_30}{WALL_X5}"),
    ] {
        let w = world(&text);
        let hit = cast(&w, O, 0.0, 100.0).unwrap();
        assert_eq!(hit.kind, ObjectKind::Obstacle);
        assert!((hit.range - 2.5).abs() < 1e-12);
        // Above the circle, the wall.
        let hit = cast(&w, O, 30f64.to_radians(), 100.0).unwrap();
        assert_eq!(hit.kind, ObjectKind::Wall);
    }
}

#[test]
fn scan_frame_is_rep103_from_the_sensor_pose() {
    // Walls at y = -5 (right) and x = 5 (ahead); nothing on the left or behind.
    let w = world(&format!(
        "{WALL_X5}[[wall]]\nshape = \"rect\"\nmin = [-50.0, -5.2]\nmax = [4.0, -5.0]\n[laser]\nrange_sigma_m = 0.0\nintensity_sigma = 0.0\n"
    ));
    let mut lidar = Lidar::new(&w);
    let scan = lidar.scan(&w, Pose2::default());
    assert_eq!(scan.ranges.len(), 541);
    assert_eq!(scan.intensities.len(), 541);
    // Beam 270 is ahead: the wall at x = 5 seen from the sensor at x = D = 0.35.
    assert!(
        (scan.ranges[270] - 4.65).abs() < 1e-12,
        "{}",
        scan.ranges[270]
    );
    // Beam 90 is -90 deg (right): the wall y = -5, 5 m away (the offset is along x).
    assert!((scan.ranges[90] - 5.0).abs() < 1e-12, "{}", scan.ranges[90]);
    // Beam 450 is +90 deg (left) and beam 0 is -135 deg (back right, toward y = -5 wall).
    assert_eq!(scan.ranges[450], 0.0);
    assert_eq!(scan.intensities[450], 0);
    assert!((scan.ranges[0] - 5.0 / (45f64.to_radians().cos())).abs() < 1e-9);
    // Wall intensities lie within 50-100.
    assert!(
        (50..=100).contains(&scan.intensities[270]),
        "{}",
        scan.intensities[270]
    );
    // Facing +y (theta = pi/2), beam 90 looks along +x at the wall x = 5, from (0, 0.35).
    let scan = lidar.scan(
        &w,
        Pose2 {
            x: 0.0,
            y: 0.0,
            theta: PI / 2.0,
        },
    );
    assert!((scan.ranges[90] - 5.0).abs() < 1e-9, "{}", scan.ranges[90]);
}

#[test]
fn poles_and_reflectors_are_bright() {
    let w = world(
        "[[pole]]\ncenter = [3.0, 0.0]\n[[reflector]]\nx = 0.0\ny = 3.0\n[[wall]]\nshape = \"rect\"\nmin = [-50.0, -3.2]\nmax = [50.0, -3.0]\n",
    );
    let mut lidar = Lidar::new(&w);
    let scan = lidar.scan(
        &w,
        Pose2 {
            x: -0.35,
            y: 0.0,
            theta: 0.0,
        },
    );
    // Beam 270 ahead: the pole at 3 m, its face at 2.95.
    assert!(
        (scan.ranges[270] - 2.95).abs() < 0.06,
        "{}",
        scan.ranges[270]
    );
    assert!(scan.intensities[270] > 200, "{}", scan.intensities[270]);
    // Beam 450 (+90 deg): the reflector, brighter still.
    assert!(scan.intensities[450] > 220, "{}", scan.intensities[450]);
    // Beam 90 (-90 deg): the wall.
    assert!(
        (50..=100).contains(&scan.intensities[90]),
        "{}",
        scan.intensities[90]
    );
}

#[test]
fn nav200_line_of_sight() {
    // Three reflectors on a wall at y = 5; a box hides the middle one from the origin.
    let w = world(
        "[[wall]]\nshape = \"rect\"\nmin = [-10.0, 5.0]\nmax = [10.0, 5.2]\n\
         [[reflector]]\nx = -3.0\ny = 5.0\n[[reflector]]\nx = 0.0\ny = 5.0\n[[reflector]]\nx = 3.0\ny = 5.0\n\
         [[reflector]]\nx = 40.0\ny = 5.0\n\
         [[obstacle]]\nshape = \"rect\"\nmin = [-0.5, 2.0]\nmax = [0.5, 2.5]\nknown = true\n",
    );
    assert_eq!(visible_reflectors(&w, O, 1.2, 28.0), vec![0, 2]);
    // Within 4.5 m only the hidden one is near enough: none.
    assert_eq!(visible_reflectors(&w, O, 1.2, 4.5), Vec::<usize>::new());
    // From behind the wall: none.
    assert!(visible_reflectors(&w, Vec2::new(0.0, 8.0), 0.0, 28.0).is_empty());
    // Too close: the minimum range.
    assert_eq!(
        visible_reflectors(&w, Vec2::new(3.0, 4.0), 1.2, 28.0),
        vec![0, 1]
    );
}

/// A person (radius 0.2) walking from (3, 5) to (3, -5) at 1 m/s from t = 1 s, crossing the
/// line x = 5 wall's beam at y = 0 at t = 6 s.
const PERSON: &str = "[[walker]]\nname = \"person\"\nradius = 0.2\npath = [[3.0, 5.0], [3.0, -5.0]]\nspeed = 1.0\nstart_time = 1.0\n";

#[test]
fn a_walker_is_hit_where_it_is_at_the_time() {
    let w = world(&format!("{WALL_X5}{PERSON}"));
    // At t = 6 s it stands on the ray along +x: its near side at x = 2.8.
    let hit = agv_sim::cast_at(&w, 6.0, O, 0.0, 100.0).expect("a hit");
    assert_eq!(hit.kind, ObjectKind::Walker);
    assert_eq!(hit.id.to_string(), "walker[0]");
    assert!((hit.range - 2.8).abs() < 1e-12, "{}", hit.range);
    // Before it got there (t = 3 s: at y = 3) and after (t = 9 s: at y = -3) the wall.
    for t in [0.0, 3.0, 9.0, 100.0] {
        let hit = agv_sim::cast_at(&w, t, O, 0.0, 100.0).expect("a hit");
        assert_eq!(hit.kind, ObjectKind::Wall, "t = {t}");
    }
    // 0.3 m off its centre line (y = 0.3) it is missed at t = 6 s, hit at t = 5.8 s.
    let origin = Vec2::new(0.0, 0.3);
    assert_eq!(
        agv_sim::cast_at(&w, 6.0, origin, 0.0, 100.0).map(|h| h.kind),
        Some(ObjectKind::Wall)
    );
    let hit = agv_sim::cast_at(&w, 5.8, origin, 0.0, 100.0).unwrap();
    assert_eq!(hit.kind, ObjectKind::Walker);
    // The NAV200's line of sight ignores walkers.
    let w = world(&format!("[[reflector]]\nx = 6.0\ny = 0.0\n{PERSON}"));
    assert_eq!(visible_reflectors(&w, O, 1.2, 28.0), vec![0]);
}

#[test]
fn the_scan_sees_the_walker_step_in_front_of_the_vehicle() {
    let w = world(&format!(
        "{WALL_X5}{PERSON}[laser]\nrange_sigma_m = 0.0\nintensity_sigma = 0.0\n"
    ));
    let empty = world(&format!(
        "{WALL_X5}[laser]\nrange_sigma_m = 0.0\nintensity_sigma = 0.0\n"
    ));
    let mut lidar = Lidar::new(&w);
    let vehicle = Pose2::default();
    // The sensor is at x = 0.35; beam 270 looks along +x. At t = 2 s the person is at (3, 4).
    let early = lidar.scan_at(&w, 2.0, vehicle);
    assert!(
        (early.ranges[270] - 4.65).abs() < 1e-9,
        "{}",
        early.ranges[270]
    );
    let before = lidar.scan_at(&empty, 6.0, vehicle);
    // Beam 270 is fired 270 * 0.5 / 360 / 25 s = 15 ms after the first: start the scan so
    // that it fires at t = 6 s.
    let dt = lidar.params().beam_time_increment_s();
    let scan = lidar.scan_at(&w, 6.0 - 270.0 * dt, vehicle);
    assert!(
        (scan.ranges[270] - 2.45).abs() < 1e-9,
        "{}",
        scan.ranges[270]
    );
    // The beams that see the person read the obstacle's intensity (reflectivity 0.4).
    assert!(
        (85..=105).contains(&scan.intensities[270]),
        "{}",
        scan.intensities[270]
    );
    // Only the beams toward the person differ from the hall without it: a few around 270.
    let changed: Vec<usize> = (0..541)
        .filter(|&i| (scan.ranges[i] - before.ranges[i]).abs() > 1e-6)
        .collect();
    assert!(
        !changed.is_empty() && changed.iter().all(|&i| (255..=285).contains(&i)),
        "{changed:?}"
    );
    // agv_sim::Sim scans at the vehicle's own time.
    let mut sim = agv_sim::Sim::new(w.clone());
    sim.step(6.0 - 270.0 * dt).unwrap();
    let scan = sim.scan();
    assert!(
        (scan.ranges[270] - 2.45).abs() < 1e-6,
        "{}",
        scan.ranges[270]
    );
}
