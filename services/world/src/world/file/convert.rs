//! The file's tables ([`raw`](super::raw)) to the model: each shape from its keys (a key
//! another shape uses is refused), the objects with their default reflectivities and radii,
//! the walkers' footprints and paths, and the limits on the file's size.

use std::path::Path;

use agv_model::Pose2;

use super::raw::{RawWalker, RawWorld, ShapeKind};
use super::{Invalid, KeyPath};
use crate::geometry::{Circle, Polygon, PolygonError, Shape, Vec2};
use crate::walker::{MAX_WALKERS, Walker};
use crate::world::{MAX_OBJECTS, MAX_POINTS, Object, Slip, SlipPatch, World};

/// The keys of a shape, borrowed from whichever table holds them.
struct ShapeKeys<'a> {
    shape: ShapeKind,
    points: &'a Option<Vec<[f64; 2]>>,
    min: Option<[f64; 2]>,
    max: Option<[f64; 2]>,
    center: Option<[f64; 2]>,
    radius: Option<f64>,
}

/// Default reflectivity of a wall.
pub(super) const WALL_REFLECTIVITY: f64 = 0.3;
/// Default reflectivity of an obstacle.
pub(super) const OBSTACLE_REFLECTIVITY: f64 = 0.4;
/// Default reflectivity of a pole.
pub(super) const POLE_REFLECTIVITY: f64 = 0.9;
/// Default reflectivity of a reflector.
pub(super) const REFLECTOR_REFLECTIVITY: f64 = 1.0;
/// Default reflectivity of a walker (clothing, like an obstacle).
pub(super) const WALKER_REFLECTIVITY: f64 = 0.4;
/// Default radius of a pole, m.
pub(super) const POLE_RADIUS: f64 = 0.05;
/// Default radius of a reflector, m.
pub(super) const REFLECTOR_RADIUS: f64 = 0.04;

fn v2(p: [f64; 2]) -> Vec2 {
    Vec2::new(p[0], p[1])
}

fn fmt_pt(p: [f64; 2]) -> String {
    format!("[{}, {}]", p[0], p[1])
}

fn build_shape(k: &ShapeKeys<'_>, at: &KeyPath) -> Result<Shape, Invalid> {
    let name = k.shape.name();
    let forbid = |present: bool, key: &str| -> Result<(), Invalid> {
        if present {
            Err((at.key(key), format!("not used by shape = \"{name}\"")))
        } else {
            Ok(())
        }
    };
    let require =
        |key: &str| -> Invalid { (at.key(key), format!("required by shape = \"{name}\"")) };
    match k.shape {
        ShapeKind::Polygon => {
            forbid(k.min.is_some(), "min")?;
            forbid(k.max.is_some(), "max")?;
            forbid(k.center.is_some(), "center")?;
            forbid(k.radius.is_some(), "radius")?;
            let pts = k.points.as_ref().ok_or_else(|| require("points"))?;
            let points = pts.iter().map(|&p| v2(p)).collect();
            Polygon::new(points).map(Shape::Polygon).map_err(|e| {
                let key = match e {
                    PolygonError::NotFinite { index } | PolygonError::RepeatedPoint { index } => {
                        at.key("points").idx(index)
                    }
                    _ => at.key("points"),
                };
                (key, e.to_string())
            })
        }
        ShapeKind::Rect => {
            forbid(k.points.is_some(), "points")?;
            forbid(k.center.is_some(), "center")?;
            forbid(k.radius.is_some(), "radius")?;
            let min = k.min.ok_or_else(|| require("min"))?;
            let max = k.max.ok_or_else(|| require("max"))?;
            if !(min[0].is_finite() && min[1].is_finite()) {
                return Err((
                    at.key("min"),
                    format!("must be finite (got {})", fmt_pt(min)),
                ));
            }
            if !(max[0].is_finite() && max[1].is_finite()) {
                return Err((
                    at.key("max"),
                    format!("must be finite (got {})", fmt_pt(max)),
                ));
            }
            if !(max[0] > min[0] && max[1] > min[1]) {
                return Err((
                    at.key("max"),
                    format!(
                        "must exceed min in both x and y (got min {}, max {})",
                        fmt_pt(min),
                        fmt_pt(max)
                    ),
                ));
            }
            Polygon::rect(v2(min), v2(max))
                .map(Shape::Polygon)
                .map_err(|e| (at.key("max"), e.to_string()))
        }
        ShapeKind::Circle => {
            forbid(k.points.is_some(), "points")?;
            forbid(k.min.is_some(), "min")?;
            forbid(k.max.is_some(), "max")?;
            let center = k.center.ok_or_else(|| require("center"))?;
            let radius = k.radius.ok_or_else(|| require("radius"))?;
            Ok(Shape::Circle(Circle {
                center: v2(center),
                radius,
            }))
        }
    }
}

pub(super) fn convert(raw: RawWorld, path: &Path) -> Result<World, Invalid> {
    let total = raw.wall.len() + raw.obstacle.len() + raw.pole.len() + raw.reflector.len();
    if total > MAX_OBJECTS {
        return Err((
            KeyPath::default(),
            format!("a world may hold at most {MAX_OBJECTS} objects (got {total})"),
        ));
    }
    let points: usize = raw
        .wall
        .iter()
        .map(|w| w.points.as_ref().map_or(0, Vec::len))
        .sum::<usize>()
        + raw
            .obstacle
            .iter()
            .map(|o| o.points.as_ref().map_or(0, Vec::len))
            .sum::<usize>()
        + raw
            .slip
            .patch
            .iter()
            .map(|p| p.points.as_ref().map_or(0, Vec::len))
            .sum::<usize>()
        + raw
            .walker
            .iter()
            .map(|w| w.points.as_ref().map_or(0, Vec::len) + w.path.len())
            .sum::<usize>();
    if points > MAX_POINTS {
        return Err((
            KeyPath::default(),
            format!(
                "a world's polygons may have at most {MAX_POINTS} points in all (got {points})"
            ),
        ));
    }
    let mut walls = Vec::with_capacity(raw.wall.len());
    for (i, w) in raw.wall.iter().enumerate() {
        let at = KeyPath::root("wall").idx(i);
        let keys = ShapeKeys {
            shape: w.shape,
            points: &w.points,
            min: w.min,
            max: w.max,
            center: w.center,
            radius: w.radius,
        };
        walls.push(Object {
            name: w.name.clone(),
            shape: build_shape(&keys, &at)?,
            known: true,
            reflectivity: w.reflectivity.unwrap_or(WALL_REFLECTIVITY),
        });
    }
    let mut obstacles = Vec::with_capacity(raw.obstacle.len());
    for (i, o) in raw.obstacle.iter().enumerate() {
        let at = KeyPath::root("obstacle").idx(i);
        let keys = ShapeKeys {
            shape: o.shape,
            points: &o.points,
            min: o.min,
            max: o.max,
            center: o.center,
            radius: o.radius,
        };
        obstacles.push(Object {
            name: o.name.clone(),
            shape: build_shape(&keys, &at)?,
            known: o.known,
            reflectivity: o.reflectivity.unwrap_or(OBSTACLE_REFLECTIVITY),
        });
    }
    let poles = raw
        .pole
        .iter()
        .map(|p| Object {
            name: p.name.clone(),
            shape: Shape::Circle(Circle {
                center: v2(p.center),
                radius: p.radius.unwrap_or(POLE_RADIUS),
            }),
            known: p.known.unwrap_or(true),
            reflectivity: p.reflectivity.unwrap_or(POLE_REFLECTIVITY),
        })
        .collect();
    let reflectors = raw
        .reflector
        .iter()
        .map(|r| Object {
            name: r.name.clone(),
            shape: Shape::Circle(Circle {
                center: Vec2::new(r.x, r.y),
                radius: r.radius.unwrap_or(REFLECTOR_RADIUS),
            }),
            known: true,
            reflectivity: r.reflectivity.unwrap_or(REFLECTOR_REFLECTIVITY),
        })
        .collect();
    if raw.walker.len() > MAX_WALKERS {
        return Err((
            KeyPath::root("walker").idx(MAX_WALKERS),
            format!(
                "a world may hold at most {MAX_WALKERS} walkers (got {})",
                raw.walker.len()
            ),
        ));
    }
    let mut walkers = Vec::with_capacity(raw.walker.len());
    for (i, w) in raw.walker.iter().enumerate() {
        walkers.push(convert_walker(w, &KeyPath::root("walker").idx(i))?);
    }
    let mut patches = Vec::with_capacity(raw.slip.patch.len());
    for (i, p) in raw.slip.patch.iter().enumerate() {
        let at = KeyPath::root("slip").key("patch").idx(i);
        let keys = ShapeKeys {
            shape: p.shape,
            points: &p.points,
            min: p.min,
            max: p.max,
            center: p.center,
            radius: p.radius,
        };
        patches.push(SlipPatch {
            name: p.name.clone(),
            area: build_shape(&keys, &at)?,
            slip: p.slip,
        });
    }
    Ok(World {
        source: path.to_path_buf(),
        seed: raw.seed,
        start: Pose2 {
            x: raw.start.x,
            y: raw.start.y,
            theta: raw.start.theta,
        },
        goal: Pose2 {
            x: raw.goal.x,
            y: raw.goal.y,
            theta: raw.goal.theta,
        },
        vehicle: raw.vehicle,
        walls,
        obstacles,
        poles,
        reflectors,
        walkers,
        slip: Slip {
            global: raw.slip.global,
            patches,
        },
        laser: raw.laser,
        nav200: raw.nav200,
        drives: raw.drives,
        sim: raw.sim,
    })
}

/// A walker's footprint (exactly one of `radius` and `points`) and path.
fn convert_walker(w: &RawWalker, at: &KeyPath) -> Result<Walker, Invalid> {
    let footprint = match (w.radius, &w.points) {
        (Some(_), Some(_)) => {
            return Err((
                at.key("points"),
                "give the footprint as either radius (a circle) or points (a polygon), not both"
                    .to_string(),
            ));
        }
        (None, None) => {
            return Err((
                at.key("radius"),
                "a walker needs a footprint: radius (a circle about its position) or points (a polygon around it)"
                    .to_string(),
            ));
        }
        (Some(radius), None) => Shape::Circle(Circle {
            center: Vec2::new(0.0, 0.0),
            radius,
        }),
        (None, Some(pts)) => {
            let points = pts.iter().map(|&p| v2(p)).collect();
            Shape::Polygon(Polygon::new(points).map_err(|e| {
                let key = match e {
                    PolygonError::NotFinite { index } | PolygonError::RepeatedPoint { index } => {
                        at.key("points").idx(index)
                    }
                    _ => at.key("points"),
                };
                (key, e.to_string())
            })?)
        }
    };
    let mut path = Vec::with_capacity(w.path.len());
    let mut waits = Vec::with_capacity(w.path.len());
    for (j, p) in w.path.iter().enumerate() {
        match p.as_slice() {
            [x, y] => {
                path.push(Vec2::new(*x, *y));
                waits.push(0.0);
            }
            [x, y, wait] => {
                path.push(Vec2::new(*x, *y));
                waits.push(*wait);
            }
            _ => {
                return Err((
                    at.key("path").idx(j),
                    format!(
                        "a waypoint is [x, y] or [x, y, wait_s] (got {} numbers)",
                        p.len()
                    ),
                ));
            }
        }
    }
    Ok(Walker {
        name: w.name.clone(),
        footprint,
        path,
        waits,
        speed: w.speed,
        start_time: w.start_time,
        start_when_within_m: w.start_when_within_m,
        triggered_at: None,
        looped: w.looped,
        reflectivity: w.reflectivity.unwrap_or(WALKER_REFLECTIVITY),
    })
}
