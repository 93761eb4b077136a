//! The checks of every value of a world after it is read (and of a world built in code,
//! through [`World::validate`]): ranges, finiteness, the relations between values, and that
//! the vehicle's footprint is clear of every object at the start and goal poses.

use agv_model::Pose2;

use super::{Invalid, KeyPath};
use crate::geometry::{Circle, Shape};
use crate::walker::{MAX_WALKERS, MAX_WAYPOINTS, Walker};
use crate::world::{MAX_OBJECTS, ObjectKind, World};

/// The checks of one walker.
fn validate_walker(w: &Walker, at: &KeyPath) -> Result<(), Invalid> {
    match &w.footprint {
        Shape::Circle(c) => {
            check(c.center.is_finite(), at.key("radius"), || {
                "the circle is centred on the walker's position".to_string()
            })?;
            positive(c.radius, at.key("radius"))?;
            check(c.radius <= 5.0, at.key("radius"), || {
                format!("must be at most 5 (got {})", c.radius)
            })?;
        }
        // The polygon itself was checked when it was built.
        Shape::Polygon(_) => {
            let r = w.bounding_radius();
            check(r <= 5.0, at.key("points"), || {
                format!(
                    "the polygon must lie within 5 m of the walker's position (its farthest point is {r:.3} m away)"
                )
            })?;
        }
    }
    let n = w.path.len();
    check((2..=MAX_WAYPOINTS).contains(&n), at.key("path"), || {
        format!("must have 2 to {MAX_WAYPOINTS} waypoints [[x, y], ...] (got {n})")
    })?;
    if let Some(i) = w.path.iter().position(|p| !p.is_finite()) {
        return Err((
            at.key("path").idx(i),
            format!("must be finite (got [{}, {}])", w.path[i].x, w.path[i].y),
        ));
    }
    check(
        w.path.iter().all(|p| p.x.abs() <= 1e6 && p.y.abs() <= 1e6),
        at.key("path"),
        || "waypoints must lie within 1e6 m of the origin".to_string(),
    )?;
    if let Some(j) = w
        .waits
        .iter()
        .position(|s| !(s.is_finite() && (0.0..=1e6).contains(s)))
    {
        return Err((
            at.key("path").idx(j),
            format!(
                "the wait (third number) must be within [0, 1e6] s (got {})",
                w.waits[j]
            ),
        ));
    }
    check(w.waits.len() <= n, at.key("path"), || {
        format!("{} waits for {n} waypoints", w.waits.len())
    })?;
    check(w.lap_length() > 0.0, at.key("path"), || {
        "the waypoints are all the same point: the walker would not move".to_string()
    })?;
    check(
        w.speed.is_finite() && w.speed > 0.0 && w.speed <= 10.0,
        at.key("speed"),
        || format!("must be within (0, 10] m/s (got {})", w.speed),
    )?;
    within(w.start_time, 0.0, 1e6, at.key("start_time"))?;
    if let Some(d) = w.start_when_within_m {
        check(
            d.is_finite() && d > 0.0 && d <= 1000.0,
            at.key("start_when_within_m"),
            || format!("must be within (0, 1000] m (got {d})"),
        )?;
    }
    within(w.reflectivity, 0.0, 1.0, at.key("reflectivity"))
}

fn check(ok: bool, key: KeyPath, message: impl FnOnce() -> String) -> Result<(), Invalid> {
    if ok { Ok(()) } else { Err((key, message())) }
}

fn positive(v: f64, key: KeyPath) -> Result<(), Invalid> {
    check(v.is_finite() && v > 0.0, key, || {
        format!("must be > 0 (got {v})")
    })
}

fn finite(v: f64, key: KeyPath) -> Result<(), Invalid> {
    check(v.is_finite(), key, || {
        format!("must be a finite number (got {v})")
    })
}

fn within(v: f64, lo: f64, hi: f64, key: KeyPath) -> Result<(), Invalid> {
    check(v.is_finite() && v >= lo && v <= hi, key, || {
        format!("must be within [{lo}, {hi}] (got {v})")
    })
}

fn fraction(v: f64, key: KeyPath) -> Result<(), Invalid> {
    check(v.is_finite() && (0.0..1.0).contains(&v), key, || {
        format!("must be within [0, 1) (got {v})")
    })
}

fn check_circle(
    c: &Circle,
    at: &KeyPath,
    center_key: &str,
    max_radius: f64,
) -> Result<(), Invalid> {
    check(c.center.is_finite(), at.key(center_key), || {
        format!("must be finite (got [{}, {}])", c.center.x, c.center.y)
    })?;
    positive(c.radius, at.key("radius"))?;
    check(c.radius <= max_radius, at.key("radius"), || {
        format!("must be at most {max_radius} (got {})", c.radius)
    })
}

fn check_pose(p: &Pose2, table: &str) -> Result<(), Invalid> {
    let at = KeyPath::root(table);
    finite(p.x, at.key("x"))?;
    finite(p.y, at.key("y"))?;
    finite(p.theta, at.key("theta"))
}

/// The checks of every value of a world.
pub(in crate::world) fn validate(w: &World) -> Result<(), Invalid> {
    check_pose(&w.start, "start")?;
    check_pose(&w.goal, "goal")?;

    let v = &w.vehicle;
    let at = KeyPath::root("vehicle");
    within(v.wheel_radius_m, 0.01, 1.0, at.key("wheel_radius_m"))?;
    within(v.half_track_m, 0.05, 2.0, at.key("half_track_m"))?;
    within(v.length_m, 0.05, 10.0, at.key("length_m"))?;
    within(v.width_m, 0.05, 10.0, at.key("width_m"))?;
    within(
        v.axle_offset_m,
        -v.length_m,
        v.length_m,
        at.key("axle_offset_m"),
    )?;

    let total = w.walls.len() + w.obstacles.len() + w.poles.len() + w.reflectors.len();
    check(total <= MAX_OBJECTS, KeyPath::default(), || {
        format!("a world may hold at most {MAX_OBJECTS} objects (got {total})")
    })?;
    for body in w.bodies() {
        let at = KeyPath::root(body.id.kind.key()).idx(body.id.index);
        let o = body.object;
        let center_key = if body.id.kind == ObjectKind::Reflector {
            "x"
        } else {
            "center"
        };
        match (&o.shape, body.id.kind) {
            (Shape::Circle(c), ObjectKind::Reflector) => check_circle(c, &at, center_key, 0.5)?,
            (Shape::Circle(c), _) => check_circle(c, &at, center_key, 1e6)?,
            (Shape::Polygon(_), ObjectKind::Pole | ObjectKind::Reflector) => {
                return Err((at.key("shape"), "must be a circle".to_string()));
            }
            (Shape::Polygon(_), _) => {}
        }
        within(o.reflectivity, 0.0, 1.0, at.key("reflectivity"))?;
        if matches!(body.id.kind, ObjectKind::Wall | ObjectKind::Reflector) {
            check(o.known, at.key("known"), || {
                "walls and reflectors are always known".to_string()
            })?;
        }
    }

    check(
        w.walkers.len() <= MAX_WALKERS,
        KeyPath::root("walker"),
        || {
            format!(
                "a world may hold at most {MAX_WALKERS} walkers (got {})",
                w.walkers.len()
            )
        },
    )?;
    for (i, walker) in w.walkers.iter().enumerate() {
        validate_walker(walker, &KeyPath::root("walker").idx(i))?;
    }

    let s = &w.slip;
    fraction(s.global, KeyPath::root("slip").key("global"))?;
    for (i, p) in s.patches.iter().enumerate() {
        let at = KeyPath::root("slip").key("patch").idx(i);
        if let Shape::Circle(c) = &p.area {
            check_circle(c, &at, "center", 1e6)?;
        }
        fraction(p.slip, at.key("slip"))?;
    }

    let l = &w.laser;
    let at = KeyPath::root("laser");
    within(l.offset_m, -5.0, 5.0, at.key("offset_m"))?;
    within(l.range_sigma_m, 0.0, 1.0, at.key("range_sigma_m"))?;
    within(l.intensity_sigma, 0.0, 100.0, at.key("intensity_sigma"))?;
    check(
        l.max_range_m.is_finite() && l.max_range_m > 0.0 && l.max_range_m <= 100.0,
        at.key("max_range_m"),
        || format!("must be within (0, 100] (got {})", l.max_range_m),
    )?;
    check(
        l.resolution_deg == 0.25 || l.resolution_deg == 0.5,
        at.key("resolution_deg"),
        || {
            format!(
                "the LMS151 resolves 0.25 or 0.5 deg (got {})",
                l.resolution_deg
            )
        },
    )?;
    check(
        l.scan_rate_hz == 25.0 || l.scan_rate_hz == 50.0,
        at.key("scan_rate_hz"),
        || format!("the LMS151 scans at 25 or 50 Hz (got {})", l.scan_rate_hz),
    )?;
    check(
        !(l.scan_rate_hz == 50.0 && l.resolution_deg == 0.25),
        at.key("resolution_deg"),
        || "the LMS151 resolves 0.25 deg only at 25 Hz".to_string(),
    )?;

    let n = &w.nav200;
    let at = KeyPath::root("nav200");
    within(n.offset_m, -5.0, 5.0, at.key("offset_m"))?;
    within(n.position_sigma_m, 0.0, 1.0, at.key("position_sigma_m"))?;
    within(n.heading_sigma_deg, 0.0, 10.0, at.key("heading_sigma_deg"))?;
    within(n.min_range_m, 0.0, 100.0, at.key("min_range_m"))?;
    check(
        n.max_range_m.is_finite() && n.max_range_m > n.min_range_m && n.max_range_m <= 100.0,
        at.key("max_range_m"),
        || {
            format!(
                "must be within (nav200.min_range_m, 100] = ({}, 100] (got {})",
                n.min_range_m, n.max_range_m
            )
        },
    )?;
    check(
        (1..=32).contains(&n.min_reflectors),
        at.key("min_reflectors"),
        || format!("must be within [1, 32] (got {})", n.min_reflectors),
    )?;

    let d = &w.drives;
    let at = KeyPath::root("drives");
    check(d.counts_per_rev >= 1, at.key("counts_per_rev"), || {
        "must be >= 1 (got 0)".to_string()
    })?;
    within(d.gear_ratio, 1e-3, 1000.0, at.key("gear_ratio"))?;
    check(
        d.counts_per_wheel_rev() >= 1.0 && d.counts_per_wheel_rev() <= 2f64.powi(31),
        at.key("gear_ratio"),
        || {
            format!(
                "counts_per_rev x gear_ratio must be within [1, 2^31] counts per wheel revolution (got {})",
                d.counts_per_wheel_rev()
            )
        },
    )?;
    within(d.time_constant_s, 0.0, 10.0, at.key("time_constant_s"))?;
    positive(d.accel_limit_rad_s2, at.key("accel_limit_rad_s2"))?;
    within(d.max_speed_rad_s, 1e-3, 1000.0, at.key("max_speed_rad_s"))?;
    within(d.command_timeout_s, 1e-3, 60.0, at.key("command_timeout_s"))?;

    within(w.sim.step_s, 1e-5, 0.01, KeyPath::root("sim").key("step_s"))?;

    for (i, walker) in w.walkers.iter().enumerate() {
        let d = crate::clearance::footprint_distance(
            w,
            w.start,
            &walker.footprint,
            walker.position(0.0),
        );
        if d <= 0.0 {
            let p = walker.position(0.0);
            return Err((
                KeyPath::root("walker").idx(i).key("path"),
                format!(
                    "the walker stands at ({}, {}) at time 0, on the vehicle's footprint at the start",
                    p.x, p.y
                ),
            ));
        }
    }
    for (pose, table, what) in [(&w.start, "start", "start"), (&w.goal, "goal", "goal")] {
        if let Some(id) = crate::clearance::touching(w, *pose) {
            let name = w
                .object(id)
                .and_then(|o| o.name.as_deref())
                .map(|n| format!(" \"{n}\""))
                .unwrap_or_default();
            return Err((
                KeyPath::root(table),
                format!(
                    "the vehicle's footprint at the {what} ({}, {}, {}) touches {id}{name}",
                    pose.x, pose.y, pose.theta
                ),
            ));
        }
    }
    Ok(())
}
