//! The field geometry: convex polygons in the vehicle frame, sized for the motion.

use agv_config::safety::Safety;
use agv_model::{Footprint, Twist};

/// Vertices a [`Polygon`] can hold.
pub const MAX_VERTICES: usize = 16;

/// Vertices of the polygon that stands for the circle of turning on the spot.
pub const TURNING_VERTICES: usize = 16;

/// A point in the vehicle frame (REP-103: x forward, y left, origin at the axle centre), m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
}

/// A convex polygon, vertices counter-clockwise, of at most [`MAX_VERTICES`] vertices; a
/// fixed-size value (no allocation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polygon {
    points: [Point; MAX_VERTICES],
    count: usize,
}

impl Polygon {
    /// The rectangle `x0 <= x <= x1`, `y0 <= y <= y1` (the bounds in either order).
    pub fn rectangle(x0: f64, x1: f64, y0: f64, y1: f64) -> Self {
        let (x0, x1) = (x0.min(x1), x0.max(x1));
        let (y0, y1) = (y0.min(y1), y0.max(y1));
        let mut p = Self {
            points: [Point::default(); MAX_VERTICES],
            count: 4,
        };
        p.points[..4].copy_from_slice(&[
            Point { x: x1, y: y0 },
            Point { x: x1, y: y1 },
            Point { x: x0, y: y1 },
            Point { x: x0, y: y0 },
        ]);
        p
    }

    /// The regular polygon of `n` vertices (3..=[`MAX_VERTICES`], clamped) around the origin
    /// that contains the circle of `radius`: its edges touch the circle, so it is the
    /// conservative stand-in for the circle.
    pub fn around_circle(radius: f64, n: usize) -> Self {
        let n = n.clamp(3, MAX_VERTICES);
        let half = core::f64::consts::PI / n as f64;
        let r = radius.abs() / half.cos();
        let mut p = Self {
            points: [Point::default(); MAX_VERTICES],
            count: n,
        };
        for (k, v) in p.points[..n].iter_mut().enumerate() {
            let a = (2 * k + 1) as f64 * half;
            *v = Point {
                x: r * a.cos(),
                y: r * a.sin(),
            };
        }
        p
    }

    /// The vertices, counter-clockwise.
    pub fn points(&self) -> &[Point] {
        &self.points[..self.count]
    }

    /// True when `p` lies inside or on the boundary.
    pub fn contains(&self, p: Point) -> bool {
        let pts = self.points();
        let n = pts.len();
        if n < 3 {
            return false;
        }
        for i in 0..n {
            let a = pts[i];
            let b = pts[(i + 1) % n];
            let cross = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
            if cross < 0.0 {
                return false;
            }
        }
        true
    }

    /// The largest distance from `from` to a vertex, m: no point farther than this from
    /// `from` is inside.
    pub fn reach_from(&self, from: Point) -> f64 {
        self.points()
            .iter()
            .map(|v| (v.x - from.x).hypot(v.y - from.y))
            .fold(0.0, f64::max)
    }
}

/// Where the scanner is mounted on the vehicle (vehicle frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Mount {
    /// x of the scanner's origin, m.
    pub x_m: f64,
    /// y of the scanner's origin, m.
    pub y_m: f64,
    /// Yaw of the scanner's 0 rad beam, rad (counter-clockwise from x).
    pub yaw_rad: f64,
}

/// Everything the field is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// `[safety]`.
    pub safety: Safety,
    /// The vehicle's body.
    pub footprint: Footprint,
    /// The scanner's mounting pose.
    pub mount: Mount,
}

impl Params {
    /// From the vehicle configuration: `[safety]`, the footprint of `[vehicle]`, and the
    /// scanner `vehicle.laser_offset_m` ahead of the axle centre, looking forward (the
    /// paper's vehicle, eq. (8)).
    pub fn from_config(c: &agv_config::Config) -> Self {
        Self {
            safety: c.safety,
            footprint: Footprint {
                length: c.vehicle.length_m,
                width: c.vehicle.width_m,
                axle_offset: c.vehicle.axle_offset_m,
            },
            mount: Mount {
                x_m: c.vehicle.laser_offset_m,
                y_m: 0.0,
                yaw_rad: 0.0,
            },
        }
    }

    /// x of the footprint's front edge, m.
    pub fn front_m(&self) -> f64 {
        self.footprint.length / 2.0 - self.footprint.axle_offset
    }

    /// x of the footprint's rear edge, m (negative).
    pub fn rear_m(&self) -> f64 {
        -self.footprint.length / 2.0 - self.footprint.axle_offset
    }
}

/// The vehicle's motion the field is sized for: the command actually sent to the drives
/// and the speed the drives measure. The field is sized for the larger of the two, so a
/// vehicle still coasting after a command dropped, or about to speed up, is covered.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// The twist of the wheel command sent, m/s and rad/s.
    pub commanded: Twist,
    /// The twist from the drives' measured wheel speeds.
    pub measured: Twist,
    /// True when a wheel turns or is commanded to (above the at-rest speed): a stale scan
    /// then stops the vehicle.
    pub moving: bool,
}

impl Motion {
    /// Largest forward speed of the two, m/s (0 when both reverse or stand).
    pub fn forward_m_s(&self) -> f64 {
        self.commanded.v.max(self.measured.v).max(0.0)
    }

    /// Largest reverse speed of the two, m/s, positive (0 when neither reverses).
    pub fn reverse_m_s(&self) -> f64 {
        (-self.commanded.v).max(-self.measured.v).max(0.0)
    }

    /// Largest |forward speed| of the two, m/s.
    pub fn speed_m_s(&self) -> f64 {
        self.commanded.v.abs().max(self.measured.v.abs())
    }

    /// Largest |turn rate| of the two, rad/s.
    pub fn turn_rate_rad_s(&self) -> f64 {
        self.commanded.omega.abs().max(self.measured.omega.abs())
    }

    /// True when the vehicle turns on the spot by `s`'s thresholds.
    pub fn turning_on_the_spot(&self, s: &Safety) -> bool {
        self.speed_m_s() < s.turn_speed_m_s && self.turn_rate_rad_s() > s.turn_rate_rad_s
    }

    /// Finite values only (a NaN from a broken feedback counts as the worst case: fast).
    fn sanitised(self, worst_m_s: f64) -> Self {
        let fix = |x: f64| if x.is_finite() { x } else { worst_m_s };
        let twist = |t: Twist| Twist {
            v: fix(t.v),
            omega: fix(t.omega),
        };
        Self {
            commanded: twist(self.commanded),
            measured: twist(self.measured),
            moving: self.moving,
        }
    }
}

/// The fields for one motion: what a scan is judged against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fields {
    /// The protective field in the direction of travel: a beam inside is a stop.
    pub travel: Polygon,
    /// The protective field for turning on the spot, when the vehicle does.
    pub turning: Option<Polygon>,
    /// The warning field: a beam inside limits the speed.
    pub warning: Polygon,
    /// The protective field a stop is released on: sized for at least the warning speed (the
    /// speed the vehicle may resume at), in the direction and shape the stop began in.
    pub release_travel: Polygon,
    /// The turning field a stop that began turning on the spot is released on.
    pub release_turning: Option<Polygon>,
    /// Length of the protective field beyond the footprint in the direction of travel, m.
    pub protective_length_m: f64,
    /// Length of the warning field beyond the footprint, m.
    pub warning_length_m: f64,
    /// The speed the fields were sized for, m/s.
    pub sized_speed_m_s: f64,
    /// No point farther than this from the scanner lies in any field, m.
    pub reach_m: f64,
}

/// How a stop began: the release is judged in the same direction and shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StopShape {
    /// The vehicle was reversing.
    pub reversing: bool,
    /// The vehicle was turning on the spot.
    pub turning: bool,
}

/// Below this speed the vehicle does not reverse (no field behind it), m/s.
const REVERSE_EPS_M_S: f64 = 1e-3;

impl Fields {
    /// The fields for `motion`; `stop` is how the stop in force began (its release fields),
    /// `None` when none is in force (the release fields are then those of `motion`).
    pub fn for_motion(p: &Params, motion: Motion, stop: Option<StopShape>) -> Self {
        let s = &p.safety;
        let worst = p.safety.warning_speed_m_s.max(1.0) * 10.0;
        let m = motion.sanitised(worst);
        let (front, rear) = (p.front_m(), p.rear_m());
        let half = s.field_width_m / 2.0;
        let fwd = m.forward_m_s();
        let back = m.reverse_m_s();
        let reversing = back > REVERSE_EPS_M_S;
        let len_f = s.protective_length_m(fwd);
        let len_b = if reversing {
            s.protective_length_m(back)
        } else {
            0.0
        };
        let travel = Polygon::rectangle(rear - len_b, front + len_f, -half, half);
        let warn_b = if reversing {
            len_b + s.warning_extra_m
        } else {
            0.0
        };
        let warning = Polygon::rectangle(
            rear - warn_b,
            front + len_f + s.warning_extra_m,
            -half,
            half,
        );
        let turning_now = m.turning_on_the_spot(s);
        let turn_poly = Polygon::around_circle(s.turning_radius_m, TURNING_VERTICES);
        let turning = turning_now.then_some(turn_poly);
        // The release field: the stop's direction and shape, sized for at least the speed
        // the vehicle may resume at.
        let shape = stop.unwrap_or(StopShape {
            reversing,
            turning: turning_now,
        });
        let resume = s.warning_speed_m_s;
        let rel_f = if shape.reversing {
            s.protective_length_m(fwd)
        } else {
            s.protective_length_m(fwd.max(resume))
        };
        let rel_b = if shape.reversing {
            s.protective_length_m(back.max(resume))
        } else {
            len_b
        };
        let release_travel = Polygon::rectangle(rear - rel_b, front + rel_f, -half, half);
        let release_turning = (shape.turning || turning_now).then_some(turn_poly);
        let from = Point {
            x: p.mount.x_m,
            y: p.mount.y_m,
        };
        let mut reach = warning
            .reach_from(from)
            .max(release_travel.reach_from(from));
        if turning.is_some() || release_turning.is_some() {
            reach = reach.max(turn_poly.reach_from(from));
        }
        Self {
            travel,
            turning,
            warning,
            release_travel,
            release_turning,
            protective_length_m: if reversing && back > fwd {
                len_b
            } else {
                len_f
            },
            warning_length_m: if reversing && back > fwd {
                warn_b
            } else {
                len_f + s.warning_extra_m
            },
            sized_speed_m_s: m.speed_m_s(),
            reach_m: reach,
        }
    }

    /// The fields a published [`SafetyField`](agv_ipc_types::SafetyField) was judged on,
    /// for viewers and plots: sized for its `sized_speed_m_s` forward (the sample does not
    /// say whether the vehicle reversed), with the turning field when its shape says so.
    pub fn of_sample(p: &Params, f: &agv_ipc_types::SafetyField) -> Self {
        let turning = f.shape() == Some(agv_ipc_types::FieldShape::TurnOnSpot);
        let v = if f.sized_speed_m_s.is_finite() {
            f.sized_speed_m_s.abs()
        } else {
            0.0
        };
        let omega = if turning {
            p.safety.turn_rate_rad_s.max(0.0) * 2.0 + 1.0
        } else {
            0.0
        };
        let twist = Twist { v, omega };
        Self::for_motion(
            p,
            Motion {
                commanded: twist,
                measured: twist,
                moving: v > 0.0 || turning,
            },
            None,
        )
    }

    /// True when `p` lies in the protective field (travel or turning).
    pub fn in_protective(&self, p: Point) -> bool {
        self.travel.contains(p) || self.turning.is_some_and(|t| t.contains(p))
    }

    /// True when `p` lies in the field a stop is released on.
    pub fn in_release(&self, p: Point) -> bool {
        self.release_travel.contains(p) || self.release_turning.is_some_and(|t| t.contains(p))
    }
}
