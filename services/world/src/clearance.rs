//! The clearance of the vehicle's footprint: the distance from its rectangle (agv-model's
//! [`Footprint::corners`](agv_model::Footprint::corners)) at a pose to the nearest wall,
//! obstacle (known or unknown) or pole of a world, in the true geometry; 0 when they touch or
//! overlap. Reflectors do not count (they are tape on a wall or a post).
//!
//! The world's validation refuses a start or goal pose whose footprint touches an object
//! ([`touching`]); the simulator's collision check and the report's closest approach are
//! [`clearance`]. Walkers move: their distance at a time is
//! [`walker_clearance`](crate::walker::walker_clearance), on [`footprint_distance`].

use agv_model::Pose2;

use crate::geometry::{Shape, Vec2, point_segment_distance, polygon_contains, segment_distance};
use crate::world::{Body, ObjectId, ObjectKind, World};

/// The footprint's corners at `pose` in `world`'s vehicle geometry.
fn corners(world: &World, pose: Pose2) -> [Vec2; 4] {
    world.vehicle.footprint().corners(pose).map(Vec2::from)
}

/// Distance from the quadrilateral `q` to `shape`, skipping the exact test when the bounding
/// circles are farther apart than `beat`.
fn quad_distance(q: &[Vec2; 4], q_center: Vec2, q_radius: f64, shape: &Shape, beat: f64) -> f64 {
    let bound = shape.bound();
    let lower = q_center.dist(bound.center) - q_radius - bound.radius;
    if lower >= beat {
        return f64::INFINITY;
    }
    match shape {
        Shape::Circle(c) => {
            if polygon_contains(q, c.center) {
                return 0.0;
            }
            let d = (0..4)
                .map(|i| point_segment_distance(c.center, q[i], q[(i + 1) % 4]))
                .fold(f64::INFINITY, f64::min);
            (d - c.radius).max(0.0)
        }
        Shape::Polygon(p) => {
            if q.iter().any(|&v| p.contains(v))
                || p.points().iter().any(|&v| polygon_contains(q, v))
            {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for i in 0..4 {
                for (c, d) in p.edges() {
                    best = best.min(segment_distance(q[i], q[(i + 1) % 4], c, d));
                }
            }
            best
        }
    }
}

/// The bodies that count for collisions: everything but reflectors.
fn solid(world: &World) -> impl Iterator<Item = Body<'_>> {
    world
        .bodies()
        .filter(|b| b.id.kind != ObjectKind::Reflector)
}

/// Distance (m) from the vehicle's footprint at `pose` to the nearest wall, obstacle (known or
/// unknown) or pole of `world`, in the true geometry; 0 when they touch or overlap; infinite
/// in an empty world.
pub fn clearance(world: &World, pose: Pose2) -> f64 {
    let q = corners(world, pose);
    let center = Vec2::new((q[0].x + q[2].x) / 2.0, (q[0].y + q[2].y) / 2.0);
    let radius = q.iter().map(|v| v.dist(center)).fold(0.0, f64::max);
    // Cheap exact bounds first: the footprint's centre lies inside it, so its distance to a
    // body, d_c, bounds the footprint's from above, and d_c - radius from below. Only the
    // bodies whose lower bound beats the best upper bound get the exact quadrilateral test
    // (the long walls' bounding circles alone would never prune them).
    let mut upper = f64::INFINITY;
    for body in solid(world) {
        upper = upper.min(body.object.shape.distance_to_point(center));
    }
    let mut best = upper;
    for body in solid(world) {
        if body.object.shape.distance_to_point(center) - radius >= best {
            continue;
        }
        let d = quad_distance(&q, center, radius, &body.object.shape, best);
        if d < best {
            best = d;
            if best <= 0.0 {
                return 0.0;
            }
        }
    }
    best
}

/// Distance (m) from the vehicle's footprint at `pose` to `shape` moved by `offset` (a
/// walker's footprint, given in its own frame, at its position); 0 when they touch or overlap.
/// The footprint is moved by `-offset` instead of the shape, so nothing is allocated.
pub fn footprint_distance(world: &World, pose: Pose2, shape: &Shape, offset: Vec2) -> f64 {
    let q = corners(world, pose).map(|v| v - offset);
    let center = Vec2::new((q[0].x + q[2].x) / 2.0, (q[0].y + q[2].y) / 2.0);
    let radius = q.iter().map(|v| v.dist(center)).fold(0.0, f64::max);
    quad_distance(&q, center, radius, shape, f64::INFINITY)
}

/// The first object (walls, obstacles, poles; not reflectors) the footprint at `pose` touches.
pub fn touching(world: &World, pose: Pose2) -> Option<ObjectId> {
    let q = corners(world, pose);
    let center = Vec2::new((q[0].x + q[2].x) / 2.0, (q[0].y + q[2].y) / 2.0);
    let radius = q.iter().map(|v| v.dist(center)).fold(0.0, f64::max);
    solid(world)
        .find(|body| quad_distance(&q, center, radius, &body.object.shape, 1e-9) <= 0.0)
        .map(|b| b.id)
}
