//! Reference generation along a path of waypoints (section 5.2, eq. 35), made robust.
//!
//! # What eq. (35) prints, and what is done here
//!
//! Eq. (35) moves the reference by `V_r dt` along the heading of segment i and switches to
//! segment i + 1 when `X_r(k+1) = s_x,i+1 and Y_r(k+1) = s_y,i+1`, looping
//! `while (X_r != X_goal and Y_r != Y_goal)`. With floating-point steps the reference
//! practically never lands *exactly* on a waypoint, so a step that overshoots one never
//! switches segment and the loop never terminates (the reference runs off along the first
//! segment forever); its `and` also stops as soon as *one* coordinate equals the goal's.
//! And `omega_r(k+1) = (theta_r(k+1) - theta_r(k)) / dt` is a single-sample spike of
//! `delta theta / dt` at each corner (pi/2 / 10 ms = 157 rad/s), undefined in the limit.
//!
//! Here the path is turned once, when it is anchored, into a sequence of *pieces*, each of
//! which is a constant unit twist of the vehicle model integrated over a path parameter
//! sigma (m): straight lines, circular arcs (corner blends) and turns in place. The
//! reference pose is
//! `agv_model::integrate_twist(piece start, (lin, ang), sigma - sigma_0)`, so the reference is
//! by construction a trajectory of the kinematic model (eq. 2), with continuous position and
//! heading; that is what the Lyapunov argument of eqs. (38)-(40) needs.
//!
//! - **Arc length, not equality.** Each cycle sigma advances by `sigma' dt` (trapezoidal in
//!   the speed), carrying the remainder across any number of pieces; the end is clamped.
//!   Consecutive duplicate points, and points in the middle of a straight run, are dropped
//!   when the path is loaded; zero-length pieces are never built; so every cycle makes
//!   progress and the reference reaches the end in a finite number of cycles.
//! - **Corners (omega_r finite).** A corner of angle `|d| <= max_blend_angle_rad` is replaced
//!   by a blend tangent to both segments, leaving the first `t = min(corner_blend_m, half of
//!   each adjacent segment)` before the vertex and joining the second `t` after it. With one
//!   step it is the circular arc of radius `R = t / tan(|d| / 2)` (it cuts the corner by
//!   `R (1 / cos(|d|/2) - 1)`: 8.3 cm at 90 degrees with t = 0.2 m), and omega_r jumps from 0
//!   to `V_r / R` where the line meets it, a step the wheels' acceleration limit needs
//!   ~0.4 s to follow (1 rad/s at 8 rad/s^2). So an isolated corner (a straight piece on
//!   both sides) is a symmetric chain of `2 N` arcs whose curvature rises in N equal steps
//!   and falls back, a discretised clothoid pair: omega_r changes by at most
//!   `corner_omega_step_rad_s` at a time (N up to `corner_steps`), at the price of a ~1.5x
//!   tighter peak radius (lower corner speed) for N = 4..8. On every arc V_r is lowered so
//!   that `omega_r <= max_reference_omega_rad_s`. Sharper corners (or corners too short for
//!   arcs of radius >= 1 mm) are a stop at the vertex and a turn in place.
//! - **Turns in place** have `V_r = 0` and a length of `rho |d|` in sigma, with
//!   `rho = reference_speed / max_reference_omega`; the reference speed is brought to zero
//!   at both ends of a turn so that neither V_r nor omega_r jumps there. They are used for
//!   sharp corners, to reach the goal heading at the end of the path and, when a path is
//!   anchored with the vehicle facing away from it by more than `initial_turn_angle_rad`,
//!   to align first.
//! - **Speed profile.** `sigma' = min(cap, sqrt(v_exit^2 + 2 a (remaining in piece)),
//!   previous + a dt)`, `a = reference_accel_m_s2`, with `cap` the nominal speed or the arc's
//!   turn-rate limit and `v_exit` from a backward pass over the pieces: the reference
//!   starts from the speed it had (0 at rest), slows down before tight arcs and turns in
//!   place, and decelerates to rest at the end of the path (so V_r is 0 on arrival).
//! - **Anchoring.** A new path is anchored at the point of it closest to the vehicle
//!   (projection onto the polyline), searching forward from its first point and stopping
//!   once the path is farther than `best + reanchor_distance_m` from the vehicle, so a path
//!   that later passes near the vehicle again is not short-cut. If even the closest point is
//!   farther than `reanchor_distance_m`, the reference starts at the first point.

use agv_model::{Pose2, Twist, integrate_twist, wrap_angle};
use core::fmt;

use crate::params::Params;

/// Points a path can hold (the capacity of `agv_ipc_types::Path`).
pub const PATH_CAPACITY: usize = 2048;

/// Pieces a path can become: per segment one line and one corner of `2 N` sub-arcs, an
/// initial and a final turn, plus the joining segment of a single-point path.
fn piece_capacity(corner_steps: u32) -> usize {
    (2 * corner_steps.clamp(1, MAX_CORNER_STEPS) as usize + 1) * (PATH_CAPACITY + 1) + 4
}

/// Largest `corner_steps`.
pub const MAX_CORNER_STEPS: u32 = 8;

/// Consecutive points closer than this (m) are one point.
pub const DUPLICATE_DISTANCE_M: f64 = 1e-6;

/// Pieces shorter than this (m of path parameter) are not built.
const MIN_PIECE: f64 = 1e-9;

/// Heading changes smaller than this (rad) are no corner.
const ANGLE_EPS: f64 = 1e-9;

/// Corner arcs of a smaller radius (m) become turns in place.
const MIN_ARC_RADIUS: f64 = 1e-3;

/// What a piece of the reference is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PieceKind {
    /// A straight segment of the path: omega_r = 0.
    #[default]
    Line,
    /// A circular arc of a corner blend: omega_r = V_r / R.
    Arc,
    /// A turn in place: V_r = 0.
    Turn,
}

#[derive(Debug, Clone, Copy, Default)]
struct Piece {
    /// Pose at the start of the piece.
    start: Pose2,
    /// Path parameter at the start, m.
    s0: f64,
    /// Length in path parameter, m.
    len: f64,
    /// Forward velocity per unit path speed (1 on lines and arcs, 0 on turns).
    lin: f64,
    /// Turn rate per unit path speed (curvature on arcs, +-1/rho on turns), 1/m.
    ang: f64,
    /// Largest path speed on the piece, m/s.
    cap: f64,
    /// Largest path speed at the end of the piece, m/s (backward pass).
    exit: f64,
    kind: PieceKind,
}

impl Piece {
    fn pose_at(&self, u: f64) -> Pose2 {
        integrate_twist(
            self.start,
            Twist {
                v: self.lin,
                omega: self.ang,
            },
            u,
        )
    }

    /// Largest path speed at `u` into the piece, for acceleration `a`.
    fn profile(&self, u: f64, a: f64) -> f64 {
        let rest = (self.len - u).max(0.0);
        self.cap
            .min((self.exit * self.exit + 2.0 * a * rest).sqrt())
    }
}

/// The reference at the current cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceSample {
    /// Reference pose (X_r, Y_r, theta_r), theta_r in (-pi, pi].
    pub pose: Pose2,
    /// Reference forward velocity V_r, m/s (>= 0).
    pub v: f64,
    /// Reference turn rate omega_r = d theta_r / dt, rad/s.
    pub omega: f64,
    /// What the reference is currently on.
    pub kind: PieceKind,
    /// Path parameter travelled since the anchor, m (turns in place count `rho |angle|`).
    pub progress_m: f64,
    /// Total path parameter of the anchored path, m.
    pub length_m: f64,
    /// The reference has reached the path's last point (it may still be turning to the goal
    /// heading).
    pub arrived: bool,
    /// The reference is at the very end: last point, goal heading, at rest.
    pub finished: bool,
}

/// How a path was loaded ([`ReferencePath::load`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoadedPath {
    /// Points kept.
    pub points: usize,
    /// Consecutive duplicates dropped (closer than [`DUPLICATE_DISTANCE_M`]).
    pub duplicates: usize,
    /// Points dropped because they lie on the straight line between their neighbours
    /// (the same polyline, fewer vertices: a grid path's cells along a straight run).
    pub collinear: usize,
}

/// Where a path was anchored ([`ReferencePath::anchor`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// The path's segment (from point `segment` to point `segment + 1`) holding the anchor.
    pub segment: usize,
    /// The anchor point (x, y), m.
    pub point: (f64, f64),
    /// Distance from the vehicle to the closest point of the path, m.
    pub distance_m: f64,
    /// The vehicle was farther than `reanchor_distance_m`: anchored at the first point.
    pub at_first_point: bool,
    /// The reference starts with a turn in place to the path's heading.
    pub initial_turn: bool,
}

/// Why a path was refused ([`ReferencePath::load`], [`crate::Controller::set_path`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetPathError {
    /// The path has no point (the planner's "no plan").
    Empty,
    /// The path has more points than [`PATH_CAPACITY`].
    TooLong {
        /// The capacity.
        capacity: usize,
    },
    /// A point is NaN or infinite.
    NonFinitePoint {
        /// Index of the point in the path as given.
        index: usize,
    },
    /// The goal heading is NaN or infinite.
    NonFiniteGoalHeading,
    /// The path's stamp is NaN or infinite.
    NonFiniteStamp,
}

impl fmt::Display for SetPathError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SetPathError::Empty => write!(f, "path refused: it has no point"),
            SetPathError::TooLong { capacity } => {
                write!(f, "path refused: more than {capacity} points")
            }
            SetPathError::NonFinitePoint { index } => {
                write!(f, "path refused: point {index} is not a finite number")
            }
            SetPathError::NonFiniteGoalHeading => {
                write!(f, "path refused: the goal heading is not a finite number")
            }
            SetPathError::NonFiniteStamp => {
                write!(f, "path refused: its stamp is not a finite number")
            }
        }
    }
}

impl std::error::Error for SetPathError {}

/// The reference generator: a path of waypoints, its anchoring, and the reference moving
/// along it. All buffers are allocated by [`ReferencePath::new`]; nothing after allocates.
#[derive(Debug, Clone)]
pub struct ReferencePath {
    params: Params,
    points: Box<[[f64; 2]]>,
    n_points: usize,
    goal_heading: f64,
    pieces: Box<[Piece]>,
    n_pieces: usize,
    anchored: bool,
    /// Reference pose when there is no piece (a single point, the vehicle already at the
    /// goal heading).
    rest_pose: Pose2,
    goal_turn_start: f64,
    length: f64,
    at: Progress,
    /// Cap on the forward speed of the reference, m/s (infinite: none).
    speed_cap_m_s: f64,
}

/// Where the reference is: piece, distance into it, path speed.
#[derive(Debug, Clone, Copy, Default)]
struct Progress {
    index: usize,
    u: f64,
    speed: f64,
    finished: bool,
}

impl ReferencePath {
    /// An empty generator with room for [`PATH_CAPACITY`] points. `params` should be valid
    /// ([`Params::validate`]); invalid parameters give a reference that may not move, but
    /// never a panic.
    pub fn new(params: &Params) -> Self {
        Self {
            params: *params,
            points: vec![[0.0; 2]; PATH_CAPACITY].into_boxed_slice(),
            n_points: 0,
            goal_heading: 0.0,
            pieces: vec![Piece::default(); piece_capacity(params.corner_steps)].into_boxed_slice(),
            n_pieces: 0,
            anchored: false,
            speed_cap_m_s: f64::INFINITY,
            rest_pose: Pose2::default(),
            goal_turn_start: 0.0,
            length: 0.0,
            at: Progress::default(),
        }
    }

    /// Forgets the path.
    pub fn clear(&mut self) {
        self.n_points = 0;
        self.n_pieces = 0;
        self.anchored = false;
        self.at = Progress::default();
        self.length = 0.0;
        self.goal_turn_start = 0.0;
    }

    /// Copies a path (points from the vehicle to the goal, m) and the goal heading (rad)
    /// into the buffers, dropping consecutive duplicates and points in the middle of a
    /// straight run. The path still has to be
    /// [`anchor`](Self::anchor)ed to the vehicle's pose. On error the generator is empty.
    pub fn load(
        &mut self,
        points: impl IntoIterator<Item = (f64, f64)>,
        goal_heading: f64,
    ) -> Result<LoadedPath, SetPathError> {
        self.clear();
        if !goal_heading.is_finite() {
            return Err(SetPathError::NonFiniteGoalHeading);
        }
        let mut duplicates = 0;
        let mut collinear = 0;
        for (index, (x, y)) in points.into_iter().enumerate() {
            if !(x.is_finite() && y.is_finite()) {
                self.clear();
                return Err(SetPathError::NonFinitePoint { index });
            }
            let c = [x, y];
            let n = self.n_points;
            if let Some(&b) = self.points[..n].last()
                && dist(b, c) < DUPLICATE_DISTANCE_M
            {
                duplicates += 1;
                continue;
            }
            if let &[.., a, b] = &self.points[..n]
                && wrap_angle(segment(b, c).2 - segment(a, b).2).abs() < ANGLE_EPS
            {
                // b lies on the straight run a -> c: c replaces it, so that corner blends
                // are bounded by corner_blend_m and not by the grid spacing.
                self.points[n - 1] = c;
                collinear += 1;
                continue;
            }
            let Some(slot) = self.points.get_mut(n) else {
                self.clear();
                return Err(SetPathError::TooLong {
                    capacity: PATH_CAPACITY,
                });
            };
            *slot = c;
            self.n_points += 1;
        }
        if self.n_points == 0 {
            return Err(SetPathError::Empty);
        }
        self.goal_heading = wrap_angle(goal_heading);
        Ok(LoadedPath {
            points: self.n_points,
            duplicates,
            collinear,
        })
    }

    /// A path is loaded (anchored or not).
    pub fn is_loaded(&self) -> bool {
        self.n_points > 0
    }

    /// The loaded path has been anchored.
    pub fn is_anchored(&self) -> bool {
        self.anchored
    }

    /// The path's last point (x, y), m, or `None` without a path.
    pub fn end_point(&self) -> Option<(f64, f64)> {
        let p = self.points[..self.n_points].last()?;
        Some((p[0], p[1]))
    }

    /// The goal heading, rad, wrapped.
    pub fn goal_heading(&self) -> f64 {
        self.goal_heading
    }

    /// Anchors the loaded path to the vehicle at `pose` (see the module doc) and builds the
    /// reference from there; `initial_speed` (m/s, clamped to the speed profile) is the
    /// speed the reference starts with (the current V_r on a replan, 0 at rest).
    ///
    /// Returns `None` (and does nothing) without a loaded path or with a non-finite pose.
    /// Runs in O(points), without allocating.
    pub fn anchor(&mut self, pose: Pose2, initial_speed: f64) -> Option<Anchor> {
        if self.n_points == 0
            || !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite())
        {
            return None;
        }
        let points = &self.points[..self.n_points];
        let p = [pose.x, pose.y];
        let (segment, q, distance) = closest_point(points, p, self.params.reanchor_distance_m);
        let at_first_point = distance > self.params.reanchor_distance_m;
        let (segment, q) = if at_first_point {
            (0, points[0])
        } else {
            (segment, q)
        };
        let mut first = q;
        let mut rest = (segment + 1).min(points.len());
        if let Some(next) = points.get(rest)
            && dist(*next, first) < DUPLICATE_DISTANCE_M
        {
            first = *next;
            rest += 1;
        }
        if rest >= points.len() && dist(p, first) > self.params.goal_position_tolerance_m {
            // A single point left and the vehicle is not on it: join it by a straight segment
            // from the vehicle (the control law cannot remove a cross-track error at V_r = 0).
            rest = points.len() - 1;
            first = p;
        }
        let initial_turn = self.start_from(
            pose,
            first,
            rest,
            self.params.initial_turn_angle_rad,
            initial_speed,
        );
        Some(Anchor {
            segment,
            point: (q[0], q[1]),
            distance_m: distance,
            at_first_point,
            initial_turn,
        })
    }

    /// Replaces the reference by a final approach from the vehicle at `pose` to the path's
    /// last point: a turn in place to face it (if off by more than the goal heading
    /// tolerance), a straight segment, a turn in place to the goal heading. This is how the
    /// controller removes a position error the law cannot: with the reference at rest
    /// (V_r = 0), eq. (40) has no authority over the lateral error e2. Returns `false` (and
    /// does nothing) without a loaded path or with a non-finite pose.
    pub fn approach(&mut self, pose: Pose2) -> bool {
        if self.n_points == 0
            || !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite())
        {
            return false;
        }
        let last = self.n_points - 1;
        let end = self.points[last];
        let p = [pose.x, pose.y];
        let (first, rest) = if dist(p, end) < DUPLICATE_DISTANCE_M {
            (end, last + 1)
        } else {
            (p, last)
        };
        self.start_from(
            pose,
            first,
            rest,
            self.params.goal_heading_tolerance_rad,
            0.0,
        );
        true
    }

    /// Builds the reference from the vehicle at `pose` through `first` and the loaded points
    /// from index `rest` on; returns whether it starts with a turn in place.
    fn start_from(
        &mut self,
        pose: Pose2,
        first: [f64; 2],
        rest: usize,
        initial_turn_angle: f64,
        initial_speed: f64,
    ) -> bool {
        let rest = self.points[..self.n_points].get(rest..).unwrap_or(&[]);
        let built = build(
            &mut self.pieces,
            &self.params,
            Pose2 {
                x: first[0],
                y: first[1],
                theta: pose.theta,
            },
            initial_turn_angle,
            rest,
            self.goal_heading,
        );
        self.n_pieces = built.count;
        self.length = built.length;
        self.goal_turn_start = built.goal_turn_start;
        self.rest_pose = Pose2 {
            x: first[0],
            y: first[1],
            theta: self.goal_heading,
        };
        self.at = Progress {
            finished: self.n_pieces == 0,
            ..Progress::default()
        };
        self.anchored = true;
        let start_cap = self.current().map_or(0.0, |piece| {
            if piece.kind == PieceKind::Turn {
                0.0
            } else {
                piece.profile(0.0, self.params.reference_accel_m_s2)
            }
        });
        self.at.speed = if initial_speed.is_finite() {
            initial_speed.clamp(0.0, start_cap)
        } else {
            0.0
        };
        built.initial_turn
    }

    fn current(&self) -> Option<&Piece> {
        self.pieces[..self.n_pieces].get(self.at.index)
    }

    /// Advances the reference by `dt` seconds along the path (no-op when `dt <= 0`, not
    /// anchored or finished). Never goes past the end.
    pub fn advance(&mut self, dt: f64) {
        if self.anchored {
            self.at = self.moved(self.at, dt).0;
        }
    }

    /// The reference twist averaged over the next `dt` seconds, if the reference moved on
    /// by `dt` from where it is now: forward velocity (distance along the path / dt) and
    /// turn rate (heading change / dt). This is eq. (35)'s finite difference
    /// `(theta_r(k+1) - theta_r(k)) / dt` taken forward, which is the exact feed-forward for
    /// a command held over the period: where the reference's turn rate steps (entering or
    /// leaving a corner arc) in the middle of a period, the instantaneous omega_r would be
    /// wrong for the rest of the period. `None` when not anchored; the instantaneous
    /// values of [`sample`](Self::sample) when `dt <= 0`.
    pub fn feedforward(&self, dt: f64) -> Option<Twist> {
        let now = self.sample()?;
        if !(dt > 0.0 && dt.is_finite()) {
            return Some(Twist {
                v: now.v,
                omega: now.omega,
            });
        }
        let (next, distance) = self.moved(self.at, dt);
        let heading = self.pose_at(next).theta;
        Some(Twist {
            v: distance / dt,
            omega: wrap_angle(heading - now.pose.theta) / dt,
        })
    }

    fn pose_at(&self, at: Progress) -> Pose2 {
        self.pieces[..self.n_pieces]
            .get(at.index)
            .map_or(self.rest_pose, |p| p.pose_at(at.u))
    }

    /// `at` moved on by `dt`, and the distance (not path parameter: turns in place do not
    /// count) travelled.
    fn moved(&self, mut at: Progress, dt: f64) -> (Progress, f64) {
        if at.finished || !(dt > 0.0 && dt.is_finite()) {
            return (at, 0.0);
        }
        let a = self.params.reference_accel_m_s2;
        let pieces = &self.pieces[..self.n_pieces];
        let Some(piece) = pieces.get(at.index) else {
            at.finished = true;
            return (at, 0.0);
        };
        let allowed = piece.profile(at.u, a).min(self.cap(piece));
        let v_new = allowed.min(at.speed + a * dt).max(0.0);
        let mut ds = 0.5 * (at.speed + v_new) * dt;
        let mut distance = 0.0;
        loop {
            let Some(piece) = pieces.get(at.index) else {
                at.finished = true;
                break;
            };
            let left = piece.len - at.u;
            if ds < left {
                at.u += ds;
                distance += piece.lin * ds;
                break;
            }
            ds -= left;
            distance += piece.lin * left;
            if at.index + 1 < pieces.len() {
                at.index += 1;
                at.u = 0.0;
            } else {
                at.u = piece.len;
                at.finished = true;
                break;
            }
        }
        at.speed = match pieces.get(at.index) {
            Some(p) if !at.finished => v_new.min(p.profile(at.u, a)).min(self.cap(p)),
            _ => 0.0,
        };
        (at, distance)
    }

    /// The path-parameter speed the forward-speed cap allows on `piece` (turns in place,
    /// with no forward motion, are not capped).
    fn cap(&self, piece: &Piece) -> f64 {
        if piece.lin.abs() > 0.0 {
            self.speed_cap_m_s / piece.lin.abs()
        } else {
            f64::INFINITY
        }
    }

    /// Caps the reference's forward speed at `cap_m_s` (m/s; `None`, NaN or negative: no
    /// cap), from the next advance on: a speed above it drops to it at once (the
    /// controller's wheel acceleration limit smooths the wheels). The protective field's
    /// warning limit, so that the reference does not run away from a vehicle the field
    /// slows down.
    pub fn set_speed_cap(&mut self, cap_m_s: Option<f64>) {
        self.speed_cap_m_s = match cap_m_s {
            Some(c) if c >= 0.0 => c,
            _ => f64::INFINITY,
        };
    }

    /// Forgets where the reference is, keeping the path: the next
    /// [`anchor`](Self::anchor) starts it again at the point closest to the vehicle then.
    pub fn unanchor(&mut self) {
        if self.anchored {
            self.anchored = false;
            self.at = Progress::default();
        }
    }

    /// Holds the reference where it is, at rest (used when the controller stops on a stale
    /// pose): it will accelerate again from zero.
    pub fn hold(&mut self) {
        self.at.speed = 0.0;
    }

    /// The reference now, or `None` when no path is anchored.
    pub fn sample(&self) -> Option<ReferenceSample> {
        if !self.anchored {
            return None;
        }
        let Some(piece) = self.current() else {
            return Some(ReferenceSample {
                pose: self.rest_pose,
                v: 0.0,
                omega: 0.0,
                kind: PieceKind::Turn,
                progress_m: 0.0,
                length_m: 0.0,
                arrived: true,
                finished: true,
            });
        };
        let progress = piece.s0 + self.at.u;
        Some(ReferenceSample {
            pose: piece.pose_at(self.at.u),
            v: piece.lin * self.at.speed,
            omega: piece.ang * self.at.speed,
            kind: piece.kind,
            progress_m: progress,
            length_m: self.length,
            arrived: self.at.finished || progress >= self.goal_turn_start,
            finished: self.at.finished,
        })
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The first closest point of the polyline to `p`: (segment, point, distance). The search
/// runs forward from the first point and stops once a segment is farther than
/// `best + escape`.
fn closest_point(points: &[[f64; 2]], p: [f64; 2], escape: f64) -> (usize, [f64; 2], f64) {
    let Some(&first) = points.first() else {
        return (0, p, 0.0);
    };
    let mut best = (0, first, dist(p, first));
    for (j, w) in points.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let l2 = d[0] * d[0] + d[1] * d[1];
        let t = if l2 > 0.0 {
            (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = [a[0] + t * d[0], a[1] + t * d[1]];
        let dq = dist(p, q);
        if dq < best.2 {
            best = (j, q, dq);
        } else if dq > best.2 + escape {
            break;
        }
    }
    best
}

struct Built {
    count: usize,
    length: f64,
    goal_turn_start: f64,
    initial_turn: bool,
}

struct Emitter<'a> {
    pieces: &'a mut [Piece],
    count: usize,
    s: f64,
    params: &'a Params,
}

impl Emitter<'_> {
    fn push(&mut self, start: Pose2, len: f64, lin: f64, ang: f64, kind: PieceKind) {
        if !(len > MIN_PIECE && len.is_finite()) {
            return;
        }
        let mut cap = self.params.reference_speed_m_s;
        if ang != 0.0 {
            cap = cap.min(self.params.max_reference_omega_rad_s / ang.abs());
        }
        let Some(slot) = self.pieces.get_mut(self.count) else {
            // Cannot happen (the capacity covers the worst case); never panic anyway.
            return;
        };
        *slot = Piece {
            start,
            s0: self.s,
            len,
            lin,
            ang,
            cap,
            exit: 0.0,
            kind,
        };
        self.count += 1;
        self.s += len;
    }

    fn turn(&mut self, x: f64, y: f64, from: f64, angle: f64) {
        let rho = self.params.turn_radius();
        self.push(
            Pose2 { x, y, theta: from },
            rho * angle.abs(),
            0.0,
            angle.signum() / rho,
            PieceKind::Turn,
        );
    }
}

/// Segment k of the vertex sequence: unit direction, length, heading.
fn segment(a: [f64; 2], b: [f64; 2]) -> ([f64; 2], f64, f64) {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len = d[0].hypot(d[1]);
    let u = if len > 0.0 {
        [d[0] / len, d[1] / len]
    } else {
        [1.0, 0.0]
    };
    (u, len, d[1].atan2(d[0]))
}

enum Corner {
    None,
    /// `2 n` sub-arcs of length `step` (m) and curvatures `sign(angle) j c / step`,
    /// `j = 1..n, n..1`.
    Blend {
        step: f64,
        c: f64,
        angle: f64,
        n: u32,
    },
    Turn {
        angle: f64,
    },
}

/// Curvature steps for a corner of `angle` (rad) and tangent length `t` (m).
///
/// An *isolated* corner (its blend was not shortened by an adjacent segment: a straight
/// piece remains on both sides, as at a grid path's corners) gets as few steps as make each
/// omega_r step at most `corner_omega_step_rad_s`, estimated with the single circular arc
/// (radius `t / tan(|angle| / 2)`, driven at its speed cap), at most `corner_steps`. The
/// vertices of a densely sampled curve are not isolated: they keep one circular arc each,
/// and these arcs join into the curve itself (steps would make its curvature oscillate
/// between zero and twice its value at every vertex).
fn corner_steps(params: &Params, angle: f64, t: f64, isolated: bool) -> u32 {
    if !isolated {
        return 1;
    }
    let kappa = (angle.abs() / 2.0).tan() / t;
    let v = params
        .reference_speed_m_s
        .min(params.max_reference_omega_rad_s / kappa);
    let steps = (kappa * v / params.corner_omega_step_rad_s).ceil();
    if steps.is_finite() && steps >= 1.0 {
        (steps.min(f64::from(MAX_CORNER_STEPS)) as u32).min(params.corner_steps.max(1))
    } else {
        1
    }
}

/// The corner blend for a turn of `angle` (rad, `0 < |angle| < pi`) with tangent length `t`
/// (m) and `n` curvature steps: (sub-arc length, unit curvature step c), or `None` when its
/// tightest radius would be below [`MIN_ARC_RADIUS`].
///
/// The blend is symmetric: curvature `j c / step` on sub-arc j = 1..n, then back down, so
/// that the heading turns by `2 c (1 + ... + n) = |angle|`. Its shape is computed once with
/// unit sub-arcs (by the model's own arc integration), then scaled so that it leaves the
/// first segment, and joins the second, at distance `t` from the vertex.
fn blend(angle: f64, t: f64, n: u32) -> Option<(f64, f64)> {
    let n = n.clamp(1, MAX_CORNER_STEPS);
    let a = angle.abs();
    let c = a / f64::from(n * (n + 1));
    let mut pose = Pose2::default();
    for j in (1..=n).chain((1..=n).rev()) {
        let twist = Twist {
            v: 1.0,
            omega: f64::from(j) * c,
        };
        pose = integrate_twist(pose, twist, 1.0);
    }
    // Distance from the start to the intersection of the start and end tangents.
    let unit_t = pose.x - pose.y * a.cos() / a.sin();
    let step = t / unit_t;
    let tightest_radius = step / (f64::from(n) * c);
    (step.is_finite() && step > 0.0 && tightest_radius >= MIN_ARC_RADIUS).then_some((step, c))
}

/// Builds the pieces from `start` (the first point, with the vehicle's heading) through
/// `rest` to the goal heading.
fn build(
    pieces: &mut [Piece],
    params: &Params,
    start: Pose2,
    initial_turn_angle: f64,
    rest: &[[f64; 2]],
    goal_heading: f64,
) -> Built {
    let first = [start.x, start.y];
    let vehicle_heading = start.theta;
    let m = 1 + rest.len();
    let vtx = |k: usize| if k == 0 { first } else { rest[k - 1] };
    let mut e = Emitter {
        pieces,
        count: 0,
        s: 0.0,
        params,
    };
    let mut initial_turn = false;
    let last_heading;
    if m == 1 {
        last_heading = vehicle_heading;
    } else {
        let (_, _, h0) = segment(vtx(0), vtx(1));
        let d0 = wrap_angle(h0 - vehicle_heading);
        if d0.abs() > initial_turn_angle {
            e.turn(first[0], first[1], vehicle_heading, d0);
            initial_turn = true;
        }
        let mut t_in = 0.0;
        for k in 0..m - 1 {
            let (a, b) = (vtx(k), vtx(k + 1));
            let (u, len, h) = segment(a, b);
            let (t_out, corner) = if k + 2 < m {
                let (_, next_len, next_h) = segment(b, vtx(k + 2));
                let angle = wrap_angle(next_h - h);
                if angle.abs() < ANGLE_EPS {
                    (0.0, Corner::None)
                } else if angle.abs() <= params.max_blend_angle_rad {
                    let half = (len / 2.0).min(next_len / 2.0);
                    let t = params.corner_blend_m.min(half);
                    let n = corner_steps(params, angle, t, params.corner_blend_m <= half);
                    match blend(angle, t, n) {
                        Some((step, c)) => (t, Corner::Blend { step, c, angle, n }),
                        None => (0.0, Corner::Turn { angle }),
                    }
                } else {
                    (0.0, Corner::Turn { angle })
                }
            } else {
                (0.0, Corner::None)
            };
            let start = Pose2 {
                x: a[0] + t_in * u[0],
                y: a[1] + t_in * u[1],
                theta: h,
            };
            e.push(start, len - t_in - t_out, 1.0, 0.0, PieceKind::Line);
            match corner {
                Corner::None => {}
                Corner::Blend { step, c, angle, n } => {
                    let mut start = Pose2 {
                        x: b[0] - t_out * u[0],
                        y: b[1] - t_out * u[1],
                        theta: h,
                    };
                    for j in (1..=n).chain((1..=n).rev()) {
                        let ang = angle.signum() * f64::from(j) * c / step;
                        e.push(start, step, 1.0, ang, PieceKind::Arc);
                        let twist = Twist { v: 1.0, omega: ang };
                        start = integrate_twist(start, twist, step);
                    }
                }
                Corner::Turn { angle } => e.turn(b[0], b[1], h, angle),
            }
            t_in = t_out;
        }
        last_heading = segment(vtx(m - 2), vtx(m - 1)).2;
    }
    let goal_turn_start = e.s;
    let end = vtx(m - 1);
    let dg = wrap_angle(goal_heading - last_heading);
    if dg.abs() > ANGLE_EPS {
        e.turn(end[0], end[1], last_heading, dg);
    }
    let (count, length) = (e.count, e.s);
    // Backward pass: the largest path speed at the end of each piece such that the
    // reference can still slow down (at reference_accel) for everything after it. Turns in
    // place start and end at rest; the path ends at rest.
    let a = params.reference_accel_m_s2;
    let mut next_entry: f64 = 0.0;
    let mut next_is_turn = false;
    for piece in pieces[..count].iter_mut().rev() {
        let is_turn = piece.kind == PieceKind::Turn;
        piece.exit = if is_turn || next_is_turn {
            0.0
        } else {
            next_entry.min(piece.cap)
        };
        next_entry = piece
            .cap
            .min((piece.exit * piece.exit + 2.0 * a * piece.len).sqrt());
        next_is_turn = is_turn;
    }
    Built {
        count,
        length,
        goal_turn_start,
        initial_turn,
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use core::f64::consts::PI;

    fn run_to_end(r: &mut ReferencePath, dt: f64) -> (usize, ReferenceSample) {
        let mut steps = 0;
        while !r.sample().unwrap().finished {
            r.advance(dt);
            steps += 1;
            assert!(steps < 1_000_000, "reference does not terminate");
        }
        (steps, r.sample().unwrap())
    }

    #[test]
    fn straight_path_ends_at_rest_on_the_last_point() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        r.load([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], 0.0).unwrap();
        r.anchor(Pose2::default(), 0.0).unwrap();
        let (steps, end) = run_to_end(&mut r, 0.01);
        assert!((end.pose.x - 2.0).abs() < 1e-12 && end.pose.y.abs() < 1e-12);
        assert_eq!(end.v, 0.0);
        // 2 m at 0.3 m/s with a 1 s ramp at each end: about 7.7 s.
        assert!((700..=800).contains(&steps), "{steps}");
    }

    #[test]
    fn overshooting_a_waypoint_moves_on_eq_35_would_not() {
        // Waypoints 1 mm apart on a circle of 10 m, steps of 3 mm: eq. (35) would never
        // switch segment.
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        let at = |i: i32| {
            let a = f64::from(i) * 1e-4;
            (10.0 * a.sin(), 10.0 * (1.0 - a.cos()))
        };
        let l = r.load((0..=1000).map(at), 0.1).unwrap();
        assert_eq!((l.points, l.collinear), (1001, 0));
        r.anchor(Pose2::default(), 0.3).unwrap();
        let (_, end) = run_to_end(&mut r, 0.01);
        let goal = at(1000);
        assert!((end.pose.x - goal.0).abs() < 1e-9 && (end.pose.y - goal.1).abs() < 1e-9);
    }

    #[test]
    fn corner_is_an_arc_with_finite_omega() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        r.load([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], PI / 2.0)
            .unwrap();
        r.anchor(Pose2::default(), 0.0).unwrap();
        let mut max_omega: f64 = 0.0;
        let mut prev = r.sample().unwrap().pose;
        while !r.sample().unwrap().finished {
            r.advance(0.01);
            let s = r.sample().unwrap();
            max_omega = max_omega.max(s.omega.abs());
            assert!(s.v <= p.reference_speed_m_s + 1e-12);
            // Heading continuous: at most omega_max dt per cycle.
            assert!(wrap_angle(s.pose.theta - prev.theta).abs() <= 0.0101);
            prev = s.pose;
        }
        assert!(max_omega > 0.5 && max_omega <= p.max_reference_omega_rad_s + 1e-12);
        let s = r.sample().unwrap();
        assert!((s.pose.x - 1.0).abs() < 1e-9 && (s.pose.y - 1.0).abs() < 1e-9);
        assert!((s.pose.theta - PI / 2.0).abs() < 1e-9);
    }

    #[test]
    fn reversal_is_a_turn_in_place() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        r.load([(0.0, 0.0), (1.0, 0.0), (0.0, 0.0)], PI).unwrap();
        r.anchor(Pose2::default(), 0.0).unwrap();
        let mut turned = false;
        while !r.sample().unwrap().finished {
            r.advance(0.01);
            let s = r.sample().unwrap();
            if s.kind == PieceKind::Turn {
                turned = true;
                assert_eq!(s.v, 0.0);
                assert!((s.pose.x - 1.0).abs() < 1e-9);
            }
        }
        assert!(turned);
        let s = r.sample().unwrap();
        assert!(s.pose.x.abs() < 1e-9 && s.pose.y.abs() < 1e-9);
    }

    #[test]
    fn anchors_at_the_closest_point_of_the_first_approach() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        // A hairpin: out along y = 0, back along y = 0.1. The vehicle at (3, 0.12) is closer
        // to the way back, and the path never leaves the escape margin in between, so the
        // closest point wins.
        r.load([(0.0, 0.0), (3.5, 0.0), (3.5, 0.1), (0.0, 0.1)], PI)
            .unwrap();
        let a = r
            .anchor(
                Pose2 {
                    x: 3.0,
                    y: 0.12,
                    theta: 0.0,
                },
                0.0,
            )
            .unwrap();
        assert_eq!(a.segment, 2);
        // A path that goes away (beyond best + reanchor_distance_m) before coming back near
        // the vehicle: the first approach is kept, the later pass is not a short cut.
        let mut r = ReferencePath::new(&p);
        r.load(
            [(0.0, 0.0), (5.0, 0.0), (5.0, -3.0), (2.9, -3.0), (2.9, 0.3)],
            0.0,
        )
        .unwrap();
        let a = r
            .anchor(
                Pose2 {
                    x: 3.0,
                    y: 0.2,
                    theta: 0.0,
                },
                0.0,
            )
            .unwrap();
        assert_eq!(a.segment, 0);
        assert!((a.point.0 - 3.0).abs() < 1e-12 && a.point.1.abs() < 1e-12);
    }

    #[test]
    fn far_vehicle_starts_at_the_first_point() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        r.load([(0.0, 0.0), (5.0, 0.0)], 0.0).unwrap();
        let a = r
            .anchor(
                Pose2 {
                    x: 3.0,
                    y: 2.0,
                    theta: 0.0,
                },
                0.0,
            )
            .unwrap();
        assert!(a.at_first_point);
        let s = r.sample().unwrap();
        assert!(s.pose.x.abs() < 1e-12 && s.pose.y.abs() < 1e-12);
    }

    #[test]
    fn single_point_and_duplicates() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        let l = r.load([(1.0, 1.0), (1.0, 1.0), (1.0, 1.0)], 1.0).unwrap();
        assert_eq!((l.points, l.duplicates), (1, 2));
        // Vehicle on the point: turn in place to the goal heading.
        r.anchor(
            Pose2 {
                x: 1.0,
                y: 1.0,
                theta: 0.0,
            },
            0.0,
        )
        .unwrap();
        let (_, s) = run_to_end(&mut r, 0.01);
        assert!((s.pose.theta - 1.0).abs() < 1e-9 && (s.pose.x - 1.0).abs() < 1e-12);
        // Vehicle away from it: a joining segment from the vehicle.
        r.load([(1.0, 1.0)], 1.0).unwrap();
        r.anchor(Pose2::default(), 0.0).unwrap();
        let s = r.sample().unwrap();
        assert!(s.pose.x.abs() < 1e-12 && (s.pose.theta - PI / 4.0).abs() < 1e-12);
        let (_, s) = run_to_end(&mut r, 0.01);
        assert!((s.pose.x - 1.0).abs() < 1e-9 && (s.pose.y - 1.0).abs() < 1e-9);
    }

    #[test]
    fn bad_paths_are_refused() {
        let p = Params::paper();
        let mut r = ReferencePath::new(&p);
        assert_eq!(r.load([], 0.0), Err(SetPathError::Empty));
        assert_eq!(
            r.load([(0.0, 0.0), (f64::NAN, 0.0)], 0.0),
            Err(SetPathError::NonFinitePoint { index: 1 })
        );
        assert!(!r.is_loaded());
        assert_eq!(
            r.load([(0.0, 0.0)], f64::INFINITY),
            Err(SetPathError::NonFiniteGoalHeading)
        );
        assert_eq!(
            r.load((0..=PATH_CAPACITY).map(|i| (i as f64, (i % 2) as f64)), 0.0),
            Err(SetPathError::TooLong {
                capacity: PATH_CAPACITY
            })
        );
        // A full buffer of points (a zigzag: nothing to merge) fits.
        let zigzag = (0..PATH_CAPACITY).map(|i| (i as f64, (i % 2) as f64));
        assert_eq!(
            r.load(zigzag.clone(), 0.0).map(|l| l.points),
            Ok(PATH_CAPACITY)
        );
        // And so does one more point that only extends the last segment.
        let extended = zigzag.chain([(PATH_CAPACITY as f64, 2.0)]);
        let l = r.load(extended, 0.0).unwrap();
        assert_eq!((l.points, l.collinear), (PATH_CAPACITY, 1));
        // A straight run of grid cells is merged into its two ends.
        let run = (0..=10).map(|i| (0.4 * i as f64, -1.6));
        let l = r.load(run, 0.0).unwrap();
        assert_eq!((l.points, l.collinear), (2, 9));
    }
}
