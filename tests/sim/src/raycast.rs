//! Ray casting: single rays, the LMS151's scan, and the NAV200's line of sight.
//!
//! A ray meets every object of the world (walls, known and unknown obstacles, poles,
//! reflectors); the nearest hit wins. Polygons are hit on their edges, circles on their
//! circumference; a ray starting inside an object hits it where it leaves.
//!
//! The scan ([`Lidar`]) is taken from the sensor pose: the vehicle's pose moved forward by
//! the offset D along the heading (eq. 8 of the paper), with the same heading. Beam `i` points
//! at `-135 deg + i * resolution` in the sensor frame (REP-103: 0 ahead, counter-clockwise
//! positive), so beam 0 looks back on the right and beam 540 back on the left. Each beam
//! reports a range (m; 0 for no echo within the maximum range, as the LMS151 does) with
//! Gaussian noise, and an RSSI-like intensity (0..=255; see [`intensity`]). The scanner does
//! not see the vehicle's own body (no self-occlusion is modelled).
//!
//! Walkers (`[[walker]]`, moving obstacles) are hit like any object where they are at the
//! time of the beam: [`cast_at`] and the scans take the time, and beam `i` of a scan that
//! starts at `t` sees the walkers at `t + i * beam_time_increment_s()`. [`cast`] and
//! [`Lidar::scan`] see the still objects and the walkers where they stand at time 0. The
//! NAV200's line of sight ([`visible_reflectors`]) ignores walkers.

use agv_model::Pose2;
use agv_world::geometry::Vec2;
use agv_world::world::{Body, LaserParams, ObjectId, ObjectKind, World};

use crate::rng::Rng;

/// The first object a ray meets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance from the ray's origin, m.
    pub range: f64,
    /// What was hit.
    pub kind: ObjectKind,
    /// Which object was hit.
    pub id: ObjectId,
    /// The object's reflectivity, [0, 1].
    pub reflectivity: f64,
    /// Where, in the world frame.
    pub point: Vec2,
}

/// The first object of `world` met by the ray from `origin` at world angle `angle` (rad),
/// within `max_range` (m), the walkers where they stand at time 0.
pub fn cast(world: &World, origin: Vec2, angle: f64, max_range: f64) -> Option<Hit> {
    cast_at(world, 0.0, origin, angle, max_range)
}

/// The first object of `world` met at time `t` (s, simulated) by the ray from `origin` at
/// world angle `angle` (rad), within `max_range` (m): the still objects and the walkers at
/// their positions at `t`.
pub fn cast_at(world: &World, t: f64, origin: Vec2, angle: f64, max_range: f64) -> Option<Hit> {
    let still = cast_among(world.bodies(), origin, angle, max_range);
    if world.walkers.is_empty() {
        return still;
    }
    let dir = Vec2::from_angle(angle);
    let mut best = still;
    for (index, w) in world.walkers.iter().enumerate() {
        let limit = best.map_or(max_range, |h| h.range);
        // The ray in the walker's frame: its footprint stays where the file gave it.
        let at = w.position(t);
        let local = origin - at;
        let to = Vec2::new(0.0, 0.0) - local;
        let radius = w.bounding_radius();
        let along = to.dot(dir);
        if along < -radius || along - radius > limit || dir.cross(to).abs() > radius {
            continue;
        }
        if let Some(range) = w.footprint.ray(local, dir)
            && range <= limit
        {
            best = Some(Hit {
                range,
                kind: ObjectKind::Walker,
                id: ObjectId {
                    kind: ObjectKind::Walker,
                    index,
                },
                reflectivity: w.reflectivity,
                point: origin + dir * range,
            });
        }
    }
    best
}

/// The first of `bodies` met by the ray from `origin` at world angle `angle`, within
/// `max_range`.
pub fn cast_among<'a>(
    bodies: impl IntoIterator<Item = Body<'a>>,
    origin: Vec2,
    angle: f64,
    max_range: f64,
) -> Option<Hit> {
    if !origin.is_finite() || !angle.is_finite() || max_range.is_nan() || max_range < 0.0 {
        return None;
    }
    let dir = Vec2::from_angle(angle);
    let mut best: Option<(f64, Body<'a>)> = None;
    for body in bodies {
        let limit = best.map_or(max_range, |(t, _)| t);
        // Quick rejection on the object's bounding circle (no square root): behind the
        // origin, beside the ray, or beyond the best range so far.
        let bound = body.object.shape.bound();
        let to = bound.center - origin;
        let along = to.dot(dir);
        if along < -bound.radius
            || along - bound.radius > limit
            || dir.cross(to).abs() > bound.radius
        {
            continue;
        }
        if let Some(t) = body.object.shape.ray(origin, dir)
            && t <= limit
            && best.is_none_or(|(bt, _)| t < bt)
        {
            best = Some((t, body));
        }
    }
    best.map(|(range, body)| Hit {
        range,
        kind: body.id.kind,
        id: body.id,
        reflectivity: body.object.reflectivity,
        point: origin + dir * range,
    })
}

/// The RSSI-like intensity of an echo, 0..=255 before noise: `255 * reflectivity *
/// (1 - 0.5 * range / max_range)`, falling off by half at the maximum range. Within the
/// 13 m of a hall's diagonal (at 50 m maximum range), a wall (reflectivity 0.3) reads
/// 66-77, an obstacle (0.4) 88-102, a pole (0.9) about 200-230 and a reflector (1.0)
/// 222-255.
pub fn intensity(reflectivity: f64, range: f64, max_range: f64) -> f64 {
    let fall = if max_range > 0.0 {
        1.0 - 0.5 * (range / max_range).clamp(0.0, 1.0)
    } else {
        0.5
    };
    255.0 * reflectivity.clamp(0.0, 1.0) * fall
}

/// The sensor pose of the scanner on a vehicle at `vehicle`: moved forward by `offset` (m)
/// along the heading.
pub fn sensor_pose(vehicle: Pose2, offset: f64) -> Pose2 {
    let (s, c) = vehicle.theta.sin_cos();
    Pose2 {
        x: vehicle.x + offset * c,
        y: vehicle.y + offset * s,
        theta: vehicle.theta,
    }
}

/// One scan: a range and an intensity per beam.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scan {
    /// Range of each beam, m; 0 for no echo.
    pub ranges: Vec<f64>,
    /// Intensity of each beam, 0..=255; 0 for no echo.
    pub intensities: Vec<u16>,
}

/// The emulated LMS151: the scan geometry and the scanner's two noise streams.
#[derive(Debug, Clone)]
pub struct Lidar {
    params: LaserParams,
    range_noise: Rng,
    intensity_noise: Rng,
}

impl Lidar {
    /// Noise stream label of the range noise.
    pub const RANGE_STREAM: &'static str = "laser.range";
    /// Noise stream label of the intensity noise.
    pub const INTENSITY_STREAM: &'static str = "laser.intensity";

    /// The scanner of `world` (its `[laser]` parameters), with its noise seeded by the world.
    pub fn new(world: &World) -> Self {
        Self {
            params: world.laser,
            range_noise: Rng::stream(world.seed, Self::RANGE_STREAM),
            intensity_noise: Rng::stream(world.seed, Self::INTENSITY_STREAM),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &LaserParams {
        &self.params
    }

    /// One scan from a vehicle standing at `vehicle` (true pose of its reference point), the
    /// walkers where they stand at time 0.
    pub fn scan(&mut self, world: &World, vehicle: Pose2) -> Scan {
        self.scan_at(world, 0.0, vehicle)
    }

    /// One scan starting at time `t` (s, simulated) from a vehicle standing at `vehicle`.
    pub fn scan_at(&mut self, world: &World, t: f64, vehicle: Pose2) -> Scan {
        let mut out = Scan::default();
        self.scan_at_into(world, t, vehicle, &mut out);
        out
    }

    /// One scan into `out`, reusing its buffers, the walkers where they stand at time 0.
    pub fn scan_into(&mut self, world: &World, vehicle: Pose2, out: &mut Scan) {
        self.scan_swept_into(world, 0.0, |_| vehicle, out);
    }

    /// One scan starting at time `t` (s) into `out`, reusing its buffers.
    pub fn scan_at_into(&mut self, world: &World, t: f64, vehicle: Pose2, out: &mut Scan) {
        self.scan_swept_into(world, t, |_| vehicle, out);
    }

    /// One scan of a moving vehicle whose first beam is fired at time `t` (s): beam `i` is
    /// cast from the pose `pose_of(i)` returns (the vehicle's true pose when beam `i` is
    /// fired, `i * beam_time_increment_s()` after the first beam), and sees the walkers where
    /// they are at that time, into `out`.
    pub fn scan_swept_into(
        &mut self,
        world: &World,
        t: f64,
        mut pose_of: impl FnMut(usize) -> Pose2,
        out: &mut Scan,
    ) {
        let p = self.params;
        let beam_dt = p.beam_time_increment_s();
        let n = p.beams();
        out.ranges.clear();
        out.intensities.clear();
        out.ranges.reserve(n);
        out.intensities.reserve(n);
        for i in 0..n {
            let sensor = sensor_pose(pose_of(i), p.offset_m);
            let origin = Vec2::new(sensor.x, sensor.y);
            let hit = cast_at(
                world,
                t + i as f64 * beam_dt,
                origin,
                sensor.theta + p.beam_angle(i),
                p.max_range_m,
            );
            // Draw both deviates for every beam, echo or not, so that the noise of a beam does
            // not depend on what the other beams saw.
            let dr = self.range_noise.gauss(p.range_sigma_m);
            let di = self.intensity_noise.gauss(p.intensity_sigma);
            match hit {
                Some(h) => {
                    // The noise never turns an echo into "no echo" (0) or a negative range.
                    let range = (h.range + dr).max(0.001);
                    let rssi = (intensity(h.reflectivity, h.range, p.max_range_m) + di)
                        .round()
                        .clamp(1.0, 255.0);
                    out.ranges.push(range);
                    out.intensities.push(rssi as u16);
                }
                None => {
                    out.ranges.push(0.0);
                    out.intensities.push(0);
                }
            }
        }
    }
}

/// The reflectors in line of sight from `from` (the NAV200 head) within
/// [`min_range`, `max_range`] (m, to the reflector's centre): those the straight line from
/// `from` toward their centre meets before any other object. Indices into
/// [`World::reflectors`], ascending.
pub fn visible_reflectors(world: &World, from: Vec2, min_range: f64, max_range: f64) -> Vec<usize> {
    let mut out = Vec::new();
    visible_reflectors_into(world, from, min_range, max_range, &mut out);
    out
}

/// [`visible_reflectors`] into `out`, reusing its buffer.
pub fn visible_reflectors_into(
    world: &World,
    from: Vec2,
    min_range: f64,
    max_range: f64,
    out: &mut Vec<usize>,
) {
    out.clear();
    if !from.is_finite() {
        return;
    }
    for (index, r) in world.reflectors.iter().enumerate() {
        let c = r.shape.bound().center;
        let d = from.dist(c);
        if !(d >= min_range && d <= max_range) {
            continue;
        }
        let angle = (c.y - from.y).atan2(c.x - from.x);
        let hit = cast_among(world.bodies(), from, angle, d + 1e-6);
        let own = ObjectId {
            kind: ObjectKind::Reflector,
            index,
        };
        if hit.is_some_and(|h| h.id == own) {
            out.push(index);
        }
    }
}
