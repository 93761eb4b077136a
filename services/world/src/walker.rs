//! Moving obstacles: a walker (a person, another vehicle) follows a path of waypoints at a
//! constant speed from its start time.
//!
//! A walker's footprint is given in its own frame, centred on its position (a circle of a
//! radius about the origin, or a polygon around it); the footprint is translated along the
//! path, not rotated. Its position is a pure function of time ([`Walker::position`]):
//!
//! - before its start time it stands at its first waypoint (with a start trigger,
//!   `start_when_within_m`, until the trigger fired: [`Walker::trigger_fires`] says when, the
//!   simulator, which knows the vehicle's true position, records that time in
//!   [`Walker::triggered_at`]; the position stays a pure function of the walker and `t`);
//! - from then on it walks the polyline at `speed`, waypoint after waypoint, standing at a
//!   waypoint for that waypoint's wait (a third element of the waypoint, s; 0 by default)
//!   before walking on;
//! - at the end it stands at its last waypoint for ever, or, with `loop = true`, walks on
//!   back to the first waypoint and around again (the first waypoint's wait is at the start
//!   of every lap).
//!
//! The simulator ray-casts walkers like any other object (at the time of each beam) and
//! publishes their positions with the ground truth; the report counts them in the
//! clearance. They are never part of the given map.

use agv_model::Pose2;

use crate::clearance::footprint_distance;
use crate::geometry::{Shape, Vec2};
use crate::world::World;

/// Most walkers a world may hold (the ground truth carries this many positions).
pub const MAX_WALKERS: usize = 8;

/// Most waypoints one walker's path may have.
pub const MAX_WAYPOINTS: usize = 1024;

/// One moving obstacle. See the [module documentation](self).
#[derive(Debug, Clone, PartialEq)]
pub struct Walker {
    /// Optional name, for messages and plots.
    pub name: Option<String>,
    /// The footprint in the walker's frame: centred on its position (a circle's centre is
    /// the origin).
    pub footprint: Shape,
    /// The waypoints, world frame, m (at least 2).
    pub path: Vec<Vec2>,
    /// How long the walker stands at each waypoint before walking on, s (one per waypoint;
    /// a missing entry is 0; the last waypoint's is not used without `looped`).
    pub waits: Vec<f64>,
    /// Walking speed along the path, m/s (> 0).
    pub speed: f64,
    /// When the walker starts walking, s of simulated time (the simulator's clock, 0 at its
    /// start).
    pub start_time: f64,
    /// Start by distance: the walker starts walking when the vehicle's true reference point
    /// (the axle's centre) comes within this distance (m) of its first waypoint, at or after
    /// `start_time`; `None`: it starts at `start_time`.
    pub start_when_within_m: Option<f64>,
    /// When the start trigger fired, s of simulated time: set by the simulator (it knows the
    /// vehicle's true position), `None` from a file and until it fires. Only used with
    /// `start_when_within_m`.
    pub triggered_at: Option<f64>,
    /// After the last waypoint, walk back to the first and around again.
    pub looped: bool,
    /// Fraction of the laser's light returned, [0, 1].
    pub reflectivity: f64,
}

impl Walker {
    /// When the walker starts (started) walking, s: `start_time`, or with a start trigger the
    /// time it fired (never before `start_time`), infinite while it has not fired.
    pub fn start(&self) -> f64 {
        match self.start_when_within_m {
            None => self.start_time,
            Some(_) => self
                .triggered_at
                .filter(|t| t.is_finite())
                .map_or(f64::INFINITY, |t| t.max(self.start_time)),
        }
    }

    /// True when the start trigger fires at time `t` with the vehicle's reference point at
    /// `vehicle` (world frame): the walker has a trigger that has not fired, `t` is at or after
    /// `start_time`, and `vehicle` is within `start_when_within_m` of the first waypoint. The
    /// caller records `t` in [`Walker::triggered_at`].
    pub fn trigger_fires(&self, vehicle: Vec2, t: f64) -> bool {
        match (
            self.start_when_within_m,
            self.triggered_at,
            self.path.first(),
        ) {
            (Some(d), None, Some(&first)) => t >= self.start_time && vehicle.dist(first) <= d,
            _ => false,
        }
    }

    /// Length of one lap, m: the polyline, plus the closing segment back to the first
    /// waypoint when the walker loops.
    pub fn lap_length(&self) -> f64 {
        let open: f64 = self.path.windows(2).map(|w| w[0].dist(w[1])).sum();
        match (self.looped, self.path.first(), self.path.last()) {
            (true, Some(&a), Some(&b)) => open + a.dist(b),
            _ => open,
        }
    }

    /// The wait at waypoint `i`, s (0 when not given or not a usable number).
    fn wait(&self, i: usize) -> f64 {
        self.waits
            .get(i)
            .copied()
            .filter(|w| w.is_finite() && *w > 0.0)
            .unwrap_or(0.0)
    }

    /// Segments walked per lap: to the last waypoint, and back to the first when looping.
    fn segments(&self) -> usize {
        match self.path.len() {
            0 => 0,
            n if self.looped => n,
            n => n - 1,
        }
    }

    /// Duration of one lap, s: walking the lap at `speed` plus the waits on the way (the
    /// last waypoint's only when looping).
    pub fn lap_duration(&self) -> f64 {
        let waits: f64 = (0..self.segments()).map(|i| self.wait(i)).sum();
        self.lap_length() / self.speed + waits
    }

    /// When the walker arrives at its last waypoint for good, s; infinite when it loops.
    pub fn end_time(&self) -> f64 {
        if self.looped {
            f64::INFINITY
        } else {
            self.start() + self.lap_duration()
        }
    }

    /// True while the walker is on its way at time `t` (from its start time until it has
    /// arrived at its last waypoint for good, its waits included).
    pub fn walking(&self, t: f64) -> bool {
        t >= self.start() && t < self.end_time()
    }

    /// The walker's position at time `t` (s), world frame. Total: a non-finite time, a
    /// non-positive speed or a path of one point leave the walker at its first waypoint.
    pub fn position(&self, t: f64) -> Vec2 {
        let Some(&first) = self.path.first() else {
            return Vec2::new(0.0, 0.0);
        };
        let lap = self.lap_duration();
        let mut tau = t - self.start();
        if !(tau.is_finite() && tau > 0.0 && lap.is_finite() && lap > 0.0 && self.speed > 0.0) {
            return first;
        }
        let n = self.path.len();
        if self.looped {
            tau %= lap;
        } else if tau >= lap {
            return self.path[n - 1];
        }
        for i in 0..self.segments() {
            let wait = self.wait(i);
            if tau <= wait {
                return self.path[i];
            }
            tau -= wait;
            let (a, b) = (self.path[i], self.path[(i + 1) % n]);
            let d = a.dist(b);
            let walk = d / self.speed;
            if tau <= walk {
                return if d > 0.0 {
                    a + (b - a) * (tau / walk)
                } else {
                    a
                };
            }
            tau -= walk;
        }
        // Rounding at the very end of a lap.
        if self.looped { first } else { self.path[n - 1] }
    }

    /// The walker's velocity at time `t`, world frame, m/s (zero while it stands).
    pub fn velocity(&self, t: f64) -> Vec2 {
        if !self.walking(t) {
            return Vec2::new(0.0, 0.0);
        }
        // The direction of the segment it is on, from two nearby positions.
        let h = 1e-4;
        let (a, b) = (self.position(t), self.position(t + h));
        let d = a.dist(b);
        if d > 0.0 {
            (b - a) * (self.speed / d)
        } else {
            Vec2::new(0.0, 0.0)
        }
    }

    /// The footprint placed at the walker's position at `t`, world frame (allocates for a
    /// polygon; the hot paths use [`Walker::position`] and the footprint in its own frame).
    pub fn shape_at(&self, t: f64) -> Shape {
        self.footprint.translated(self.position(t))
    }

    /// Radius of a circle about the walker's position that holds its footprint, m.
    pub fn bounding_radius(&self) -> f64 {
        let b = self.footprint.bound();
        b.center.norm() + b.radius
    }
}

/// Distance (m) from the vehicle's footprint at `pose` to the nearest walker of `world` at
/// time `t` (each at [`Walker::position`]); 0 when they touch; infinite without walkers.
pub fn walker_clearance(world: &World, pose: Pose2, t: f64) -> f64 {
    walker_clearance_at(world, pose, world.walkers.iter().map(|w| w.position(t)))
        .map_or(f64::INFINITY, |(d, _)| d)
}

/// Distance (m) from the vehicle's footprint at `pose` to the nearest walker of `world`,
/// the walkers standing at `positions` (one per walker, in the order of
/// [`World::walkers`]; extra positions are ignored, missing walkers not counted), and the
/// index of that walker; `None` without walkers.
pub fn walker_clearance_at(
    world: &World,
    pose: Pose2,
    positions: impl IntoIterator<Item = Vec2>,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, (w, p)) in world.walkers.iter().zip(positions).enumerate() {
        let d = footprint_distance(world, pose, &w.footprint, p);
        if d.is_finite() && best.is_none_or(|(b, _)| d < b) {
            best = Some((d, i));
        }
    }
    best
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::geometry::{Circle, Polygon};

    fn walker(path: &[(f64, f64)], looped: bool) -> Walker {
        Walker {
            name: None,
            footprint: Shape::Circle(Circle {
                center: Vec2::new(0.0, 0.0),
                radius: 0.2,
            }),
            path: path.iter().map(|&p| Vec2::from(p)).collect(),
            waits: Vec::new(),
            speed: 1.0,
            start_time: 2.0,
            start_when_within_m: None,
            triggered_at: None,
            looped,
            reflectivity: 0.4,
        }
    }

    fn near(a: Vec2, b: (f64, f64)) -> bool {
        a.dist(Vec2::from(b)) < 1e-9
    }

    #[test]
    fn stands_before_its_start_walks_then_stands_at_the_end() {
        let w = walker(&[(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)], false);
        assert!(near(w.position(0.0), (0.0, 0.0)));
        assert!(near(w.position(2.0), (0.0, 0.0)));
        assert!(near(w.position(3.5), (1.5, 0.0)));
        assert!(near(w.position(5.0), (3.0, 0.0)));
        assert!(near(w.position(7.0), (3.0, 2.0)));
        assert!(near(w.position(9.0), (3.0, 4.0)));
        assert!(near(w.position(1e9), (3.0, 4.0)));
        assert_eq!(w.end_time(), 9.0);
        assert!(!w.walking(1.9) && w.walking(2.0) && w.walking(8.9) && !w.walking(9.0));
        let v = w.velocity(6.0);
        assert!(v.dist(Vec2::new(0.0, 1.0)) < 1e-6, "{v:?}");
        assert_eq!(w.velocity(10.0), Vec2::new(0.0, 0.0));
    }

    #[test]
    fn a_looping_walker_goes_around_for_ever() {
        // A 2 x 2 square: 8 m per lap at 1 m/s.
        let w = walker(&[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)], true);
        assert_eq!(w.lap_length(), 8.0);
        assert_eq!(w.end_time(), f64::INFINITY);
        assert!(near(w.position(2.0 + 7.0), (0.0, 1.0)));
        assert!(near(w.position(2.0 + 8.0 + 3.0), (2.0, 1.0)));
        assert!(near(w.position(2.0 + 800.0 + 0.5), (0.5, 0.0)));
    }

    #[test]
    fn a_walker_stands_for_its_wait_at_a_waypoint() {
        // From (0, 2) to (0, 0) in 2 s, 1.5 s there, on to (0, -2) in 2 s.
        let mut w = walker(&[(0.0, 2.0), (0.0, 0.0), (0.0, -2.0)], false);
        w.waits = vec![0.0, 1.5];
        assert_eq!(w.lap_duration(), 5.5);
        assert_eq!(w.end_time(), 7.5);
        assert!(near(w.position(3.0), (0.0, 1.0)));
        assert!(near(w.position(4.0), (0.0, 0.0)));
        assert!(near(w.position(5.5), (0.0, 0.0)));
        assert_eq!(w.velocity(5.0), Vec2::new(0.0, 0.0));
        assert!(w.walking(5.0));
        assert!(near(w.position(6.5), (0.0, -1.0)));
        assert!(w.velocity(6.5).dist(Vec2::new(0.0, -1.0)) < 1e-6);
        assert!(near(w.position(8.0), (0.0, -2.0)));
        // Looping: the first waypoint's wait starts every lap.
        let mut l = walker(&[(0.0, 0.0), (1.0, 0.0)], true);
        l.waits = vec![0.5];
        assert_eq!(l.lap_duration(), 2.5);
        assert!(near(l.position(2.0 + 2.5 + 0.25), (0.0, 0.0)));
        assert!(near(l.position(2.0 + 2.5 + 1.0), (0.5, 0.0)));
        assert!(near(l.position(2.0 + 2.5 + 2.0), (0.5, 0.0)));
    }

    #[test]
    fn a_triggered_walker_stands_until_the_vehicle_comes_close_then_walks_from_then() {
        // From (0, 0) to (0, -2) at 1 m/s, armed from t = 2 s, fires within 1.5 m.
        let mut w = walker(&[(0.0, 0.0), (0.0, -2.0)], false);
        w.start_when_within_m = Some(1.5);
        let (far, near_by) = (Vec2::new(-3.0, -1.0), Vec2::new(-1.0, -1.0));
        // Not armed before start_time, not fired while the vehicle is far.
        assert!(!w.trigger_fires(near_by, 1.0));
        assert!(!w.trigger_fires(far, 5.0));
        assert!(near(w.position(100.0), (0.0, 0.0)));
        assert!(!w.walking(100.0));
        assert_eq!(w.end_time(), f64::INFINITY);
        assert_eq!(w.velocity(100.0), Vec2::new(0.0, 0.0));
        // Fires at 7 s: it walks from then, as a walker with start_time = 7 would.
        assert!(w.trigger_fires(near_by, 7.0));
        w.triggered_at = Some(7.0);
        assert!(!w.trigger_fires(near_by, 8.0), "it fires once");
        assert_eq!(w.start(), 7.0);
        assert!(near(w.position(6.9), (0.0, 0.0)));
        assert!(near(w.position(8.0), (0.0, -1.0)));
        assert!(w.walking(8.0) && !w.walking(9.0));
        assert_eq!(w.end_time(), 9.0);
        assert!(near(w.position(50.0), (0.0, -2.0)));
        // Without a trigger the recorded time is not used.
        w.start_when_within_m = None;
        assert_eq!(w.start(), 2.0);
        assert!(!w.trigger_fires(near_by, 8.0));
    }

    #[test]
    fn position_is_total() {
        let mut w = walker(&[(1.0, 1.0), (2.0, 1.0)], false);
        assert!(near(w.position(f64::NAN), (1.0, 1.0)));
        assert!(near(w.position(f64::INFINITY), (1.0, 1.0)));
        w.speed = 0.0;
        assert!(near(w.position(100.0), (1.0, 1.0)));
        w.path.clear();
        assert!(near(w.position(100.0), (0.0, 0.0)));
    }

    #[test]
    fn clearance_to_a_walker_at_a_time() {
        let mut world = World::parse(
            "seed = 1\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 5.0\ny = 0.0\n",
            std::path::Path::new("w.toml"),
        )
        .unwrap();
        assert_eq!(walker_clearance(&world, world.start, 0.0), f64::INFINITY);
        // Walks from (3, 0) toward the vehicle (1.0 x 0.6 body about the axle at the origin).
        world.walkers.push(walker(&[(3.0, 0.0), (0.0, 0.0)], false));
        let pose = world.start;
        assert!((walker_clearance(&world, pose, 0.0) - 2.3).abs() < 1e-9);
        // 2 s after its start it is at (1, 0): 1 - 0.5 - 0.2.
        assert!((walker_clearance(&world, pose, 4.0) - 0.3).abs() < 1e-9);
        assert_eq!(walker_clearance(&world, pose, 10.0), 0.0);
        let at = walker_clearance_at(&world, pose, [Vec2::new(0.0, 1.0)]).unwrap();
        assert!((at.0 - 0.5).abs() < 1e-9 && at.1 == 0, "{at:?}");
    }

    #[test]
    fn a_polygon_footprint_is_translated_along_the_path() {
        let mut w = walker(&[(0.0, 0.0), (4.0, 0.0)], false);
        w.footprint =
            Shape::Polygon(Polygon::rect(Vec2::new(-0.3, -0.1), Vec2::new(0.3, 0.1)).unwrap());
        let b = w.shape_at(4.0).bbox();
        assert!(near(b.min, (1.7, -0.1)) && near(b.max, (2.3, 0.1)), "{b:?}");
        assert!((w.bounding_radius() - 0.1f64.hypot(0.3)).abs() < 1e-12);
    }
}
