//! Plane geometry of the world: points, circles, simple polygons, and the primitive tests
//! the ray caster, the collision check and the rasteriser are made of.
//!
//! Every function is total: it returns a value (possibly NaN for NaN input) and never panics.

use core::ops::{Add, Mul, Sub};

/// A point or a vector of the plane, m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec2 {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
}

impl Vec2 {
    /// The vector (x, y).
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// The unit vector at `angle` rad from the x axis.
    pub fn from_angle(angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Self { x: c, y: s }
    }

    /// Dot product.
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y
    }

    /// z component of the cross product (positive when `o` is counter-clockwise of `self`).
    pub fn cross(self, o: Self) -> f64 {
        self.x * o.y - self.y * o.x
    }

    /// Euclidean length.
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }

    /// Distance to `o`.
    pub fn dist(self, o: Self) -> f64 {
        (self - o).norm()
    }

    /// True when both coordinates are finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}

impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}

impl Mul<f64> for Vec2 {
    type Output = Vec2;
    fn mul(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}

impl From<(f64, f64)> for Vec2 {
    fn from((x, y): (f64, f64)) -> Self {
        Vec2::new(x, y)
    }
}

/// An axis-aligned rectangle, `min` <= `max` component-wise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower-left corner.
    pub min: Vec2,
    /// Upper-right corner.
    pub max: Vec2,
}

impl Aabb {
    /// The smallest box holding every point of `points` (an empty box at the origin for none).
    pub fn around(points: impl IntoIterator<Item = Vec2>) -> Self {
        let mut it = points.into_iter();
        let Some(first) = it.next() else {
            return Aabb {
                min: Vec2::default(),
                max: Vec2::default(),
            };
        };
        it.fold(
            Aabb {
                min: first,
                max: first,
            },
            |b, p| Aabb {
                min: Vec2::new(b.min.x.min(p.x), b.min.y.min(p.y)),
                max: Vec2::new(b.max.x.max(p.x), b.max.y.max(p.y)),
            },
        )
    }

    /// The union of two boxes.
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: Vec2::new(self.min.x.min(o.min.x), self.min.y.min(o.min.y)),
            max: Vec2::new(self.max.x.max(o.max.x), self.max.y.max(o.max.y)),
        }
    }

    /// True when the two closed boxes share a point.
    pub fn intersects(&self, o: &Aabb) -> bool {
        self.min.x <= o.max.x
            && o.min.x <= self.max.x
            && self.min.y <= o.max.y
            && o.min.y <= self.max.y
    }

    /// True when `p` lies in the closed box.
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// The four corners, counter-clockwise from `min`.
    pub fn corners(&self) -> [Vec2; 4] {
        [
            self.min,
            Vec2::new(self.max.x, self.min.y),
            self.max,
            Vec2::new(self.min.x, self.max.y),
        ]
    }

    /// The box shrunk by `d` on every side (never inverted: it collapses to its centre).
    pub fn shrink(&self, d: f64) -> Aabb {
        let c = Vec2::new(
            (self.min.x + self.max.x) / 2.0,
            (self.min.y + self.max.y) / 2.0,
        );
        Aabb {
            min: Vec2::new((self.min.x + d).min(c.x), (self.min.y + d).min(c.y)),
            max: Vec2::new((self.max.x - d).max(c.x), (self.max.y - d).max(c.y)),
        }
    }
}

/// A circle (a pole, a reflector, a round obstacle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre, m.
    pub center: Vec2,
    /// Radius, m.
    pub radius: f64,
}

/// Why a list of points is not a usable polygon.
#[derive(Debug, Clone, PartialEq)]
pub enum PolygonError {
    /// Fewer than three points.
    TooFewPoints {
        /// How many were given.
        got: usize,
    },
    /// More points than a polygon of the world may have ([`Polygon::MAX_POINTS`]).
    TooManyPoints {
        /// How many were given.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    NotFinite {
        /// 0-based index of the point.
        index: usize,
    },
    /// Two consecutive points coincide (an edge of zero length).
    RepeatedPoint {
        /// 0-based index of the second of the two points.
        index: usize,
    },
    /// The polygon encloses no area (its points are collinear).
    ZeroArea,
    /// Two edges that do not share a corner cross or touch: the polygon is not simple.
    SelfIntersecting {
        /// 0-based index of the first edge (from point i to point i + 1).
        first: usize,
        /// 0-based index of the second edge.
        second: usize,
    },
}

impl core::fmt::Display for PolygonError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PolygonError::TooFewPoints { got } => {
                write!(f, "a polygon needs at least 3 points (got {got})")
            }
            PolygonError::TooManyPoints { got } => write!(
                f,
                "a polygon may have at most {} points (got {got})",
                Polygon::MAX_POINTS
            ),
            PolygonError::NotFinite { index } => {
                write!(f, "point {index} is not a finite number")
            }
            PolygonError::RepeatedPoint { index } => {
                write!(f, "point {index} repeats the point before it")
            }
            PolygonError::ZeroArea => write!(f, "the points enclose no area"),
            PolygonError::SelfIntersecting { first, second } => write!(
                f,
                "the polygon is not simple: edges {first} and {second} cross"
            ),
        }
    }
}

impl std::error::Error for PolygonError {}

/// A simple polygon (no two edges cross), counter-clockwise, closed implicitly (the last
/// point connects to the first). Convex or not.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    points: Vec<Vec2>,
    bbox: Aabb,
    bound: Circle,
}

impl Polygon {
    /// Most points a polygon may have.
    pub const MAX_POINTS: usize = 4096;

    /// Checks and builds a polygon; the points may be given in either orientation and are
    /// stored counter-clockwise.
    pub fn new(points: Vec<Vec2>) -> Result<Self, PolygonError> {
        let n = points.len();
        if n < 3 {
            return Err(PolygonError::TooFewPoints { got: n });
        }
        if n > Self::MAX_POINTS {
            return Err(PolygonError::TooManyPoints { got: n });
        }
        if let Some(index) = points.iter().position(|p| !p.is_finite()) {
            return Err(PolygonError::NotFinite { index });
        }
        for i in 0..n {
            if points[i] == points[(i + 1) % n] {
                return Err(PolygonError::RepeatedPoint { index: (i + 1) % n });
            }
        }
        let area = signed_area(&points);
        let bbox = Aabb::around(points.iter().copied());
        let scale = (bbox.max.x - bbox.min.x).max(bbox.max.y - bbox.min.y);
        if area.abs() <= 1e-12 * scale * scale || area.abs() < 1e-18 {
            return Err(PolygonError::ZeroArea);
        }
        for i in 0..n {
            for j in (i + 1)..n {
                let adjacent = j == i + 1 || (i == 0 && j == n - 1);
                if adjacent {
                    continue;
                }
                if segments_intersect(
                    points[i],
                    points[(i + 1) % n],
                    points[j],
                    points[(j + 1) % n],
                ) {
                    return Err(PolygonError::SelfIntersecting {
                        first: i,
                        second: j,
                    });
                }
            }
        }
        let mut points = points;
        if area < 0.0 {
            points.reverse();
        }
        Ok(Self::from_checked(points, bbox))
    }

    /// The axis-aligned rectangle `min`..`max` as a polygon.
    pub fn rect(min: Vec2, max: Vec2) -> Result<Self, PolygonError> {
        Self::new(vec![
            min,
            Vec2::new(max.x, min.y),
            max,
            Vec2::new(min.x, max.y),
        ])
    }

    fn from_checked(points: Vec<Vec2>, bbox: Aabb) -> Self {
        let c = Vec2::new(
            (bbox.min.x + bbox.max.x) / 2.0,
            (bbox.min.y + bbox.max.y) / 2.0,
        );
        let r = points.iter().map(|p| p.dist(c)).fold(0.0, f64::max);
        Self {
            points,
            bbox,
            bound: Circle {
                center: c,
                radius: r,
            },
        }
    }

    /// The polygon moved by `d` (a translation keeps it simple and counter-clockwise).
    pub fn translated(&self, d: Vec2) -> Polygon {
        let points = self.points.iter().map(|&p| p + d).collect();
        let bbox = Aabb {
            min: self.bbox.min + d,
            max: self.bbox.max + d,
        };
        Self::from_checked(points, bbox)
    }

    /// The corners, counter-clockwise.
    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    /// The edges (a, b), a to b counter-clockwise.
    pub fn edges(&self) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        let n = self.points.len();
        (0..n).map(move |i| (self.points[i], self.points[(i + 1) % n]))
    }

    /// The bounding box.
    pub fn bbox(&self) -> Aabb {
        self.bbox
    }

    /// A circle holding the whole polygon (for quick rejection).
    pub fn bound(&self) -> Circle {
        self.bound
    }

    /// Area, m^2 (positive).
    pub fn area(&self) -> f64 {
        signed_area(&self.points).abs()
    }

    /// True when `p` lies inside (even-odd rule; points on the boundary may go either way).
    pub fn contains(&self, p: Vec2) -> bool {
        self.bbox.contains(p) && polygon_contains(&self.points, p)
    }

    /// Distance from `p` to the boundary.
    pub fn boundary_distance(&self, p: Vec2) -> f64 {
        self.edges()
            .map(|(a, b)| point_segment_distance(p, a, b))
            .fold(f64::INFINITY, f64::min)
    }

    /// Distance from `p` to the filled polygon (0 inside).
    pub fn distance_to_point(&self, p: Vec2) -> f64 {
        if self.contains(p) {
            0.0
        } else {
            self.boundary_distance(p)
        }
    }

    /// Distance between two filled polygons (0 when they overlap or touch).
    pub fn distance_to_polygon(&self, o: &Polygon) -> f64 {
        if self.points.iter().any(|&p| o.contains(p)) || o.points.iter().any(|&p| self.contains(p))
        {
            return 0.0;
        }
        let mut best = f64::INFINITY;
        for (a, b) in self.edges() {
            for (c, d) in o.edges() {
                best = best.min(segment_distance(a, b, c, d));
                if best == 0.0 {
                    return 0.0;
                }
            }
        }
        best
    }

    /// Distance between the filled polygon and the filled circle (0 when they overlap).
    pub fn distance_to_circle(&self, c: &Circle) -> f64 {
        (self.distance_to_point(c.center) - c.radius).max(0.0)
    }

    /// True when the polygon and the closed box share a point.
    pub fn overlaps_aabb(&self, b: &Aabb) -> bool {
        if !self.bbox.intersects(b) {
            return false;
        }
        if self.points.iter().any(|&p| b.contains(p)) {
            return true;
        }
        let corners = b.corners();
        if corners.iter().any(|&p| self.contains(p)) {
            return true;
        }
        self.edges().any(|(p, q)| {
            (0..4).any(|i| segments_intersect(p, q, corners[i], corners[(i + 1) % 4]))
        })
    }

    /// Distance along the ray `origin + t dir` (dir a unit vector, t >= 0) to the first
    /// crossing of an edge, if any.
    pub fn ray(&self, origin: Vec2, dir: Vec2) -> Option<f64> {
        if ray_circle(origin, dir, self.bound.center, self.bound.radius).is_none()
            && origin.dist(self.bound.center) > self.bound.radius
        {
            return None;
        }
        let mut best: Option<f64> = None;
        for (a, b) in self.edges() {
            if let Some(t) = ray_segment(origin, dir, a, b)
                && best.is_none_or(|bt| t < bt)
            {
                best = Some(t);
            }
        }
        best
    }
}

/// The signed area (positive counter-clockwise) of a closed polyline.
fn signed_area(points: &[Vec2]) -> f64 {
    let n = points.len();
    let mut s = 0.0;
    for i in 0..n {
        s += points[i].cross(points[(i + 1) % n]);
    }
    s / 2.0
}

impl Circle {
    /// True when `p` lies in the closed disc.
    pub fn contains(&self, p: Vec2) -> bool {
        p.dist(self.center) <= self.radius
    }

    /// True when the disc and the closed box share a point.
    pub fn overlaps_aabb(&self, b: &Aabb) -> bool {
        let q = Vec2::new(
            self.center.x.max(b.min.x).min(b.max.x),
            self.center.y.max(b.min.y).min(b.max.y),
        );
        q.dist(self.center) <= self.radius
    }

    /// Distance along the ray to the circle (see [`ray_circle`]).
    pub fn ray(&self, origin: Vec2, dir: Vec2) -> Option<f64> {
        ray_circle(origin, dir, self.center, self.radius)
    }

    /// The bounding box.
    pub fn bbox(&self) -> Aabb {
        Aabb {
            min: Vec2::new(self.center.x - self.radius, self.center.y - self.radius),
            max: Vec2::new(self.center.x + self.radius, self.center.y + self.radius),
        }
    }
}

/// The outline of a solid object: a simple polygon or a circle.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A filled simple polygon.
    Polygon(Polygon),
    /// A filled disc.
    Circle(Circle),
}

impl Shape {
    /// Distance along the ray `origin + t dir` (dir a unit vector, t >= 0) to the outline.
    /// From inside, the distance to where the ray leaves.
    pub fn ray(&self, origin: Vec2, dir: Vec2) -> Option<f64> {
        match self {
            Shape::Polygon(p) => p.ray(origin, dir),
            Shape::Circle(c) => c.ray(origin, dir),
        }
    }

    /// True when `p` lies inside.
    pub fn contains(&self, p: Vec2) -> bool {
        match self {
            Shape::Polygon(poly) => poly.contains(p),
            Shape::Circle(c) => c.contains(p),
        }
    }

    /// Distance from the filled shape to the filled polygon `o` (0 when they overlap).
    pub fn distance_to_polygon(&self, o: &Polygon) -> f64 {
        match self {
            Shape::Polygon(p) => p.distance_to_polygon(o),
            Shape::Circle(c) => o.distance_to_circle(c),
        }
    }

    /// Distance from `p` to the filled shape (0 inside).
    pub fn distance_to_point(&self, p: Vec2) -> f64 {
        match self {
            Shape::Polygon(poly) => poly.distance_to_point(p),
            Shape::Circle(c) => (p.dist(c.center) - c.radius).max(0.0),
        }
    }

    /// True when the shape and the closed box share a point.
    pub fn overlaps_aabb(&self, b: &Aabb) -> bool {
        match self {
            Shape::Polygon(p) => p.overlaps_aabb(b),
            Shape::Circle(c) => c.overlaps_aabb(b),
        }
    }

    /// A circle holding the whole shape.
    pub fn bound(&self) -> Circle {
        match self {
            Shape::Polygon(p) => p.bound(),
            Shape::Circle(c) => *c,
        }
    }

    /// The bounding box.
    pub fn bbox(&self) -> Aabb {
        match self {
            Shape::Polygon(p) => p.bbox(),
            Shape::Circle(c) => c.bbox(),
        }
    }

    /// The shape moved by `d`.
    pub fn translated(&self, d: Vec2) -> Shape {
        match self {
            Shape::Polygon(p) => Shape::Polygon(p.translated(d)),
            Shape::Circle(c) => Shape::Circle(Circle {
                center: c.center + d,
                radius: c.radius,
            }),
        }
    }
}

/// True when `p` lies inside the closed polyline `points` (even-odd rule; points on the
/// boundary may go either way).
pub fn polygon_contains(points: &[Vec2], p: Vec2) -> bool {
    let n = points.len();
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (points[i], points[(i + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Distance from `p` to the segment a-b.
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let len2 = ab.dot(ab);
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.dist(a + ab * t)
}

/// True when the closed segments a-b and c-d share a point.
pub fn segments_intersect(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let d1 = (b - a).cross(c - a);
    let d2 = (b - a).cross(d - a);
    let d3 = (d - c).cross(a - c);
    let d4 = (d - c).cross(b - c);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: Vec2, q: Vec2, r: Vec2| {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    (d1 == 0.0 && on(a, b, c))
        || (d2 == 0.0 && on(a, b, d))
        || (d3 == 0.0 && on(c, d, a))
        || (d4 == 0.0 && on(c, d, b))
}

/// Distance between the segments a-b and c-d (0 when they cross or touch).
pub fn segment_distance(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> f64 {
    if segments_intersect(a, b, c, d) {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// Distance t >= 0 along the ray `origin + t dir` (dir a unit vector) to the segment a-b.
/// A ray parallel to the segment does not hit it (the segment's neighbours in a polygon
/// catch such a ray at their ends).
pub fn ray_segment(origin: Vec2, dir: Vec2, a: Vec2, b: Vec2) -> Option<f64> {
    let e = b - a;
    let denom = dir.cross(e);
    if denom == 0.0 || !denom.is_finite() {
        return None;
    }
    let ao = a - origin;
    let t = ao.cross(e) / denom;
    let u = ao.cross(dir) / denom;
    // A hair of tolerance on u so that a ray through a shared corner hits one of the edges.
    const EPS: f64 = 1e-12;
    if t >= 0.0 && (-EPS..=1.0 + EPS).contains(&u) {
        Some(t)
    } else {
        None
    }
}

/// Distance t >= 0 along the ray `origin + t dir` (dir a unit vector) to the circle: the
/// nearer crossing ahead, or, from inside, the crossing where the ray leaves. A ray that
/// touches the circle (tangent, to rounding) hits it at the point of contact.
pub fn ray_circle(origin: Vec2, dir: Vec2, center: Vec2, radius: f64) -> Option<f64> {
    let oc = origin - center;
    let b = oc.dot(dir);
    let c = oc.dot(oc) - radius * radius;
    let mut disc = b * b - c;
    if disc < 0.0 {
        // Tolerate the rounding of an exactly tangent ray (relative to the radius).
        if disc > -1e-12 * radius * radius {
            disc = 0.0;
        } else {
            return None;
        }
    }
    if !disc.is_finite() {
        return None;
    }
    let sq = disc.sqrt();
    let t1 = -b - sq;
    let t2 = -b + sq;
    if t1 >= 0.0 {
        Some(t1)
    } else if t2 >= 0.0 {
        Some(t2)
    } else {
        None
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn sq(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
        Polygon::rect(Vec2::new(x0, y0), Vec2::new(x1, y1)).unwrap()
    }

    #[test]
    fn polygon_checks() {
        assert_eq!(
            Polygon::new(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0)]),
            Err(PolygonError::TooFewPoints { got: 2 })
        );
        assert_eq!(
            Polygon::new(vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(2.0, 0.0)
            ]),
            Err(PolygonError::ZeroArea)
        );
        // A bow tie.
        assert!(matches!(
            Polygon::new(vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(2.0, 2.0),
                Vec2::new(2.0, 0.0),
                Vec2::new(0.0, 1.0)
            ]),
            Err(PolygonError::SelfIntersecting { .. })
        ));
        assert!(matches!(
            Polygon::new(vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(f64::NAN, 1.0),
                Vec2::new(1.0, 0.0)
            ]),
            Err(PolygonError::NotFinite { index: 1 })
        ));
        // Clockwise input is stored counter-clockwise.
        let p = Polygon::new(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
        ])
        .unwrap();
        assert!(signed_area(p.points()) > 0.0);
        assert!((p.area() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn containment_and_distances() {
        let a = sq(0.0, 0.0, 1.0, 1.0);
        assert!(a.contains(Vec2::new(0.5, 0.5)));
        assert!(!a.contains(Vec2::new(1.5, 0.5)));
        assert!((a.distance_to_point(Vec2::new(2.0, 0.5)) - 1.0).abs() < 1e-12);
        assert!((a.distance_to_point(Vec2::new(2.0, 2.0)) - 2f64.sqrt()).abs() < 1e-12);
        let b = sq(3.0, 0.0, 4.0, 1.0);
        assert!((a.distance_to_polygon(&b) - 2.0).abs() < 1e-12);
        let inner = sq(0.25, 0.25, 0.75, 0.75);
        assert_eq!(a.distance_to_polygon(&inner), 0.0);
        let c = Circle {
            center: Vec2::new(3.0, 0.5),
            radius: 0.5,
        };
        assert!((a.distance_to_circle(&c) - 1.5).abs() < 1e-12);
    }

    #[test]
    fn box_overlaps() {
        let a = sq(0.0, 0.0, 1.0, 1.0);
        let cell = |x: f64, y: f64| Aabb {
            min: Vec2::new(x, y),
            max: Vec2::new(x + 0.4, y + 0.4),
        };
        assert!(a.overlaps_aabb(&cell(0.8, 0.8)));
        assert!(a.overlaps_aabb(&cell(-0.2, -0.2)));
        assert!(!a.overlaps_aabb(&cell(1.2, 0.0)));
        // A box containing the whole polygon.
        assert!(sq(0.1, 0.1, 0.2, 0.2).overlaps_aabb(&cell(0.0, 0.0)));
        // A thin wall crossing a box with no corner inside either.
        assert!(sq(-1.0, 0.15, 2.0, 0.25).overlaps_aabb(&cell(0.0, 0.0)));
        let c = Circle {
            center: Vec2::new(0.0, 0.0),
            radius: 0.3,
        };
        assert!(c.overlaps_aabb(&cell(0.1, 0.1)));
        assert!(!c.overlaps_aabb(&cell(0.25, 0.25)));
    }
}
