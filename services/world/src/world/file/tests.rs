//! The loader's tests: what a world file reads as, what it refuses, and how the errors name
//! the file, the line and the key.

use super::*;
use crate::geometry::{Shape, Vec2};
use crate::walker::MAX_WALKERS;
use crate::world::{EXAMPLE_TOML, LaserParams, ObjectId, ObjectKind};

const MINIMAL: &str = "seed = 1\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 5.0\ny = 0.0\n";

fn parse(text: &str) -> Result<World, WorldError> {
    World::parse(text, Path::new("worlds/hall.toml"))
}

#[test]
fn minimal_world_takes_the_defaults() {
    let w = parse(MINIMAL).unwrap();
    assert_eq!(w.seed, 1);
    assert_eq!(w.laser, LaserParams::default());
    assert_eq!(w.laser.beams(), 541);
    assert_eq!(w.drives.counts_per_wheel_rev(), 81_920.0);
    assert!(w.walls.is_empty());
}

#[test]
fn errors_name_file_line_and_key() {
    // Four obstacles; the fourth one's radius is negative.
    let mut text = String::from(MINIMAL);
    let good =
        "[[obstacle]]\nshape = \"circle\"\ncenter = [2.0, -2.0]\nradius = 0.2\nknown = false\n";
    for _ in 0..3 {
        text.push_str(good);
    }
    text.push_str(
        "[[obstacle]]\nshape = \"circle\"\ncenter = [3.0, 3.0]\nradius = -1\nknown = true\n",
    );
    let line = text.lines().position(|l| l == "radius = -1").unwrap() + 1;
    let e = parse(&text).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("worlds/hall.toml:{line}: obstacle[3].radius: must be > 0 (got -1)")
    );
    assert!(matches!(e, WorldError::Invalid { .. }));
}

#[test]
fn schema_errors_name_line_and_key() {
    let e = parse(&format!("{MINIMAL}[laser]\nofset_m = 0.3\n")).unwrap_err();
    assert!(matches!(e, WorldError::Schema { .. }), "{e}");
    assert_eq!(e.key(), "laser.ofset_m");
    assert_eq!(e.line(), Some(9));

    let e = parse(&format!("{MINIMAL}[[pole]]\nradius = 0.1\n")).unwrap_err();
    assert_eq!(e.key(), "pole[0].center", "{e}");
    assert_eq!(e.line(), Some(8), "{e}");

    let e = parse(&format!("{MINIMAL}[drives]\ngear_ratio = \"twenty\"\n")).unwrap_err();
    assert_eq!(e.key(), "drives.gear_ratio", "{e}");
    assert_eq!(e.line(), Some(9), "{e}");

    let e = parse(&format!(
        "{MINIMAL}[[obstacle]]\nshape = \"box\"\nknown = true\n"
    ))
    .unwrap_err();
    assert_eq!(e.key(), "obstacle[0].shape", "{e}");
    assert_eq!(e.line(), Some(9), "{e}");

    let e = parse("seed = 1\n[start]\nx = 0.0\ny = 0.0\n").unwrap_err();
    assert_eq!(e.key(), "goal", "{e}");

    let e = parse("seed = 1\n[start\n").unwrap_err();
    assert!(matches!(e, WorldError::Syntax { line: Some(2), .. }), "{e}");
}

#[test]
fn invalid_values_name_line_and_key() {
    let cases: &[(&str, &str, usize)] = &[
        ("[laser]\nresolution_deg = 1.0\n", "laser.resolution_deg", 9),
        ("[slip]\nglobal = 1.0\n", "slip.global", 9),
        (
            "[[slip.patch]]\nshape = \"rect\"\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\nslip = -0.1\n",
            "slip.patch[0].slip",
            12,
        ),
        (
            "[[wall]]\nshape = \"polygon\"\npoints = [[0.0, 3.0], [1.0, 3.0]]\n",
            "wall[0].points",
            10,
        ),
        (
            "[[wall]]\nshape = \"circle\"\ncenter = [0.0, 3.0]\nradius = 0.5\npoints = [[0.0, 3.0]]\n",
            "wall[0].points",
            12,
        ),
        (
            "[[obstacle]]\nshape = \"circle\"\nknown = true\nradius = 0.5\n",
            "obstacle[0].center",
            8,
        ),
        (
            "[[obstacle]]\nshape = \"rect\"\nknown = true\nmin = [1.0, 1.0]\nmax = [0.0, 2.0]\n",
            "obstacle[0].max",
            12,
        ),
        (
            "[[reflector]]\nx = 3.0\ny = 3.0\nradius = 0.8\n",
            "reflector[0].radius",
            11,
        ),
        ("[nav200]\nmin_reflectors = 0\n", "nav200.min_reflectors", 9),
        (
            "[drives]\ntime_constant_s = -0.1\n",
            "drives.time_constant_s",
            9,
        ),
        ("[sim]\nstep_s = 0.5\n", "sim.step_s", 9),
    ];
    for (extra, key, line) in cases {
        let e = parse(&format!("{MINIMAL}{extra}")).unwrap_err();
        assert_eq!(e.key(), *key, "{e}");
        assert_eq!(e.line(), Some(*line), "{e}");
    }
}

const PERSON: &str =
    "[[walker]]\nname = \"person\"\nradius = 0.2\npath = [[5.0, 3.0], [5.0, -3.0]]\nspeed = 1.2\n";

#[test]
fn a_walker_can_start_by_distance() {
    let w = parse(&format!("{MINIMAL}{PERSON}start_when_within_m = 2.5\n")).unwrap();
    let p = &w.walkers[0];
    assert_eq!((p.start_when_within_m, p.triggered_at), (Some(2.5), None));
    // It waits for the vehicle: still at its first waypoint long after start_time.
    assert!(p.position(100.0).dist(Vec2::new(5.0, 3.0)) < 1e-9);
    assert!(p.trigger_fires(Vec2::new(5.0, 0.5), 3.0));
    assert!(!p.trigger_fires(Vec2::new(5.0, 0.4), 3.0));
}

#[test]
fn walkers_are_read_with_their_defaults() {
    let w = parse(&format!(
        "{MINIMAL}{PERSON}start_time = 4.5\n[[walker]]\npoints = [[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]]\npath = [[2.0, 2.0], [3.0, 2.0, 1.5], [3.0, 3.0]]\nspeed = 0.5\nloop = true\n"
    ))
    .unwrap();
    assert_eq!(w.walkers.len(), 2);
    let p = &w.walkers[0];
    assert_eq!(p.name.as_deref(), Some("person"));
    assert_eq!(p.footprint.bound().radius, 0.2);
    assert_eq!((p.speed, p.start_time, p.looped), (1.2, 4.5, false));
    assert_eq!(p.reflectivity, 0.4);
    // 6 m at 1.2 m/s from 4.5 s: halfway (y = 0) at 7 s.
    assert!(p.position(7.0).dist(Vec2::new(5.0, 0.0)) < 1e-9);
    assert_eq!((p.start_when_within_m, p.triggered_at), (None, None));
    let t = &w.walkers[1];
    assert!(t.looped && t.start_time == 0.0);
    assert_eq!(t.waits, vec![0.0, 1.5, 0.0]);
    assert!(matches!(t.footprint, Shape::Polygon(_)));
    let id = ObjectId {
        kind: ObjectKind::Walker,
        index: 1,
    };
    assert_eq!(id.to_string(), "walker[1]");
    assert_eq!(w.walker(id), Some(t));
    assert_eq!(w.object(id), None);
    assert_eq!(w.bodies().count(), 0, "walkers are not still bodies");
}

#[test]
fn walker_errors_name_line_and_key() {
    let at = |extra: &str| parse(&format!("{MINIMAL}{extra}")).unwrap_err();
    let cases: &[(&str, &str, usize)] = &[
        // line 8 is [[walker]], 9 name, 10 radius, 11 path, 12 speed.
        (
            &format!("{PERSON}speed_m_s = 1.0\n"),
            "walker[0].speed_m_s",
            13,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\n",
            "walker[0].speed",
            8,
        ),
        (
            "[[walker]]\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].radius",
            8,
        ),
        (
            "[[walker]]\nradius = 0.2\npoints = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].points",
            10,
        ),
        (
            "[[walker]]\nradius = -0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].radius",
            9,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].path",
            10,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [0.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].path",
            10,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 0.0\n",
            "walker[0].speed",
            11,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nstart_time = -1.0\n",
            "walker[0].start_time",
            12,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nstart_when_within_m = 0.0\n",
            "walker[0].start_when_within_m",
            12,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nstart_when_within_m = \"near\"\n",
            "walker[0].start_when_within_m",
            12,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nloop = \"yes\"\n",
            "walker[0].loop",
            12,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0, 2.0, 4.0]]\nspeed = 1.0\n",
            "walker[0].path[1]",
            10,
        ),
        (
            "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0, -1.0], [1.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].path[0]",
            10,
        ),
        // Standing on the vehicle at the start (0, 0) at time 0.
        (
            "[[walker]]\nradius = 0.2\npath = [[0.3, 0.0], [1.0, 3.0]]\nspeed = 1.0\n",
            "walker[0].path",
            10,
        ),
    ];
    for (extra, key, line) in cases {
        let e = at(extra);
        assert_eq!(e.key(), *key, "{e}");
        assert_eq!(e.line(), Some(*line), "{e}");
    }
    let e = at(&PERSON.repeat(MAX_WALKERS + 1));
    assert_eq!(e.key(), "walker[8]", "{e}");
    assert!(e.to_string().contains("at most 8 walkers"), "{e}");
}

#[test]
fn start_inside_an_obstacle_is_refused() {
    let e = parse(&format!(
        "{MINIMAL}[[obstacle]]\nname = \"crate\"\nshape = \"circle\"\ncenter = [0.3, 0.0]\nradius = 0.2\nknown = false\n"
    ))
    .unwrap_err();
    assert_eq!(e.key(), "start");
    assert_eq!(e.line(), Some(2));
    assert!(e.to_string().contains("obstacle[0] \"crate\""), "{e}");
}

#[test]
fn read_error_names_the_file() {
    let e = World::load(Path::new("/nonexistent/world.toml")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("/nonexistent/world.toml: cannot read:"),
        "{e}"
    );
}

#[test]
fn the_crossing_world_is_the_paper_hall_with_a_person_crossing_the_route() {
    let text = include_str!("../../../worlds/crossing.toml");
    let w = World::parse(text, Path::new("worlds/crossing.toml")).unwrap();
    let paper = World::paper_hall().unwrap();
    assert_eq!((w.start, w.goal), (paper.start, paper.goal));
    assert_eq!(w.walls, paper.walls);
    assert_eq!(w.obstacles, paper.obstacles);
    assert_eq!(w.poles, paper.poles);
    assert_eq!(w.reflectors, paper.reflectors);
    assert_eq!(w.walkers.len(), 1);
    let mut p = w.walkers[0].clone();
    // A person: 0.4 m across, walking at 1.2 m/s.
    assert_eq!(p.footprint.bound().radius, 0.2);
    assert_eq!(p.speed, 1.2);
    // It starts when the vehicle comes near: with the axle on the route's centre line
    // (y = -0.215) 1.16 m short of the person's line (x = 4.14), not at 4.12.
    let d = p
        .start_when_within_m
        .expect("the person starts by distance");
    assert!(p.trigger_fires(Vec2::new(4.14, -0.215), 0.0), "{d}");
    assert!(!p.trigger_fires(Vec2::new(4.12, -0.215), 0.0), "{d}");
    assert_eq!(
        p.position(1e3),
        Vec2::new(5.3, 1.05),
        "it waits for the vehicle"
    );
    // Fired at 10 s: it crosses the centre line 1.055 s later.
    p.triggered_at = Some(10.0);
    let t = p.start() + (1.05 + 0.215) / 1.2;
    assert!(p.position(t).dist(Vec2::new(5.3, -0.215)) < 1e-9);
    // Never inside a still object along its way.
    for k in 0..=100 {
        let at = p.position(p.start() + k as f64 * 0.05);
        for body in w.bodies().filter(|b| b.id.kind != ObjectKind::Reflector) {
            let d = body.object.shape.distance_to_point(at);
            assert!(d > 0.2, "{at:?} is {d} m from {}", body.id);
        }
    }
}

#[test]
fn example_and_default_worlds_load() {
    let e = World::parse(EXAMPLE_TOML, Path::new("worlds/example.toml"));
    assert!(e.is_ok(), "{}", e.unwrap_err());
    let w = World::paper_hall();
    assert!(w.is_ok(), "{}", w.unwrap_err());
}
