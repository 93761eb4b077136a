//! The figures of a run: [`Report::compute`], serialised as `report.json`, and
//! [`Report::summary_text`], one screen next to the paper's Table 2.
//!
//! # Definitions
//!
//! - **The goal** is the last [`Goal`](agv_ipc_types::Goal) received (a note says so when
//!   there were several). Times in the report are seconds from `time.t0_ns`: the goal's
//!   `header.stamp_ns` (when it was sent), or the earliest receive time without a goal.
//! - **`goal_reached`**: a WheelCommand received after the goal whose `tracking` is
//!   `GoalReached` and whose `plan_id` is one of the goal's plans (any plan when no Path of
//!   the goal was recorded). **`duration_s`**: goal sent (`stamp_ns`) to that command's
//!   `stamp_ns`, or to the last receive time of the recording when the goal was not reached
//!   (`duration_to` says which).
//! - **`goal_error_m`**, **`goal_heading_error_deg`**: the last ground-truth pose against the
//!   goal: distance, and true heading minus goal heading (wrapped, signed).
//! - **`replans`**: distinct `plan_id`s among the goal's Paths, less the first plan. Each
//!   plan's cause is found from its `header.origin_ns` (carried from the sample that caused
//!   it): a Goal's, a LaserScan's, or other.
//! - **`unknown_obstacle_detected`**: the planner's OccupancyGrid marked occupied a cell whose
//!   square overlaps an unknown obstacle or pole of the world (true geometry), and that cell
//!   is evidence: either no known object (walls, known obstacles and poles) lies within the
//!   inflation radius plus a cell diagonal of it (so the given map alone cannot block it),
//!   or it was not occupied in the first grid of the same geometry. Without any recorded
//!   grid: a replan caused by a LaserScan (`unknown_obstacle.source` says which).
//! - **`min_clearance_m`**: the smallest `agv_world::clearance` (footprint to the nearest wall,
//!   obstacle or pole, true geometry) over all true poses, and the smallest distance to a
//!   walker (`safety.walkers[i].closest_approach_m`) if smaller (`min_clearance.walker` then
//!   names it).
//! - **`safety`**: the protective field's stops, slowdowns and time held, from the recorded
//!   SafetyField samples, and the closest approach to each walker; defined in
//!   [`crate::safety`].
//! - **`positioning`**: encoder, SLAM and NAV200 against the truth (the paper's Table 2
//!   compares with the NAV200; here the truth is known): per axis the RMS and the largest
//!   absolute difference, estimate minus truth, in the world frame. SLAM: PoseEstimate (not
//!   `Initialising`); NAV200: NavPose with `valid` = 1; encoder: dead reckoning of the
//!   WheelOdometry wheel positions with r and b of the [`ReportParams`] from the start pose.
//!   Time alignment: each estimate at its sensor time (`header.origin_ns`) against the truth
//!   interpolated linearly at that time (the truth at its `header.stamp_ns`); an estimate
//!   outside the truth's span or in a truth gap longer than `max_truth_gap_s` is skipped.
//! - **`tracking`**: e1, e2 (m) and e3 (deg) of the WheelCommands whose `tracking` is
//!   `Tracking`: RMS and largest absolute value.
//! - **`latency_us`**: per wheel command, the time can-driver took it minus its
//!   `header.origin_ns` (the SYNC at the head of the chain), from the command receipts; when
//!   none were recorded, the recorder's receive time of the command instead
//!   (`latency_source`). Percentiles by nearest rank.
//!
//! Nothing here panics on any recording: a figure that cannot be computed is `null` (or 0
//! for a count) and a line in `notes` says why.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;

use agv_ipc_types::{CELL_OCCUPIED, PathStatus, TrackingState};
use agv_model::{DiffDrive, Footprint, Pose2, wrap_angle};
use agv_world::geometry::{Aabb, Polygon, Shape, Vec2};
use agv_world::{World, clearance};
use serde::Serialize;

use crate::analysis::{self, PoseError, Truth, rel_s};
use crate::recording::{GridRecord, Recording};

/// The parameters of [`Report::compute`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReportParams {
    /// Wheel radius r for the dead reckoning, m: the *configured* one (the estimator's), which
    /// may differ from the world's true one.
    pub wheel_radius_m: f64,
    /// Half track b for the dead reckoning, m.
    pub half_track_m: f64,
    /// Start pose of the dead reckoning; `None`: the world's start pose.
    pub start: Option<Pose2>,
    /// Longest gap between two truth samples to interpolate across, s.
    pub max_truth_gap_s: f64,
    /// The planner's inflation radius, m (footprint circumradius plus clearance), for telling
    /// a cell blocked by the given map from one the laser marked.
    pub inflation_radius_m: f64,
    /// Largest wheel speed, rad/s (`vehicle.max_wheel_speed_rad_s`): the dead reckoning,
    /// like the estimator, refuses a wheel increment larger than a wheel can turn in its time
    /// (a restarted can-driver's drives count from another origin) and starts afresh there.
    pub max_wheel_speed_rad_s: f64,
    /// The protective field's geometry, for drawing it; `None`: the paper's vehicle with
    /// `[safety]`'s defaults.
    pub field: Option<crate::safety::FieldGeometry>,
}

impl Default for ReportParams {
    /// The configuration's defaults ([`agv_config::Config::default`], the paper's vehicle of
    /// Table 1: r = 0.09 m, b = 0.3 m; the planner's inflation, the 100 x 60 cm body's
    /// circumradius 0.583 m), truth gaps up to 0.25 s, no field drawn.
    fn default() -> Self {
        ReportParams {
            field: None,
            ..ReportParams::from_config(&agv_config::Config::default())
        }
    }
}

impl ReportParams {
    /// r and b, the body (for the planner's inflation radius: its circumradius plus
    /// `planner.clearance_m`), the wheel-speed limit and the protective field's geometry of a
    /// vehicle configuration.
    pub fn from_config(config: &agv_config::Config) -> Self {
        let v = &config.vehicle;
        let footprint = Footprint {
            length: v.length_m,
            width: v.width_m,
            axle_offset: v.axle_offset_m,
        };
        ReportParams {
            wheel_radius_m: v.wheel_radius_m,
            half_track_m: v.half_track_m,
            start: None,
            max_truth_gap_s: 0.25,
            inflation_radius_m: footprint.circumradius() + config.planner.clearance_m,
            max_wheel_speed_rad_s: v.max_wheel_speed_rad_s,
            field: Some(crate::safety::FieldGeometry::from_config(config)),
        }
    }
}

/// A planar pose in the report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseOut {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, deg.
    pub theta_deg: f64,
}

impl PoseOut {
    pub(crate) fn of(p: Pose2) -> Self {
        PoseOut {
            x_m: p.x,
            y_m: p.y,
            theta_deg: p.theta.to_degrees(),
        }
    }

    /// Back to a [`Pose2`] (heading in rad).
    pub fn pose(&self) -> Pose2 {
        Pose2 {
            x: self.x_m,
            y: self.y_m,
            theta: self.theta_deg.to_radians(),
        }
    }
}

/// The goal of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalOut {
    /// `goal_id` of the Goal.
    pub goal_id: u32,
    /// Goal pose.
    pub pose: PoseOut,
    /// Position tolerance, m.
    pub position_tolerance_m: f64,
    /// Heading tolerance, deg.
    pub heading_tolerance_deg: f64,
}

/// One estimate's differences to the truth (Table 2).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PositionStats {
    /// Estimates compared.
    pub samples: usize,
    /// Estimates with no truth around their time (not compared).
    pub skipped: usize,
    /// RMS of x estimate - truth, m.
    pub x_rms_m: Option<f64>,
    /// RMS of y estimate - truth, m.
    pub y_rms_m: Option<f64>,
    /// RMS of heading estimate - truth, deg.
    pub heading_rms_deg: Option<f64>,
    /// Largest |x estimate - truth|, m.
    pub x_max_m: Option<f64>,
    /// Largest |y estimate - truth|, m.
    pub y_max_m: Option<f64>,
    /// Largest |heading estimate - truth|, deg.
    pub heading_max_deg: Option<f64>,
}

impl PositionStats {
    fn of(errors: &[PoseError], skipped: usize) -> Self {
        let dx: Vec<f64> = errors.iter().map(|e| e.dx).collect();
        let dy: Vec<f64> = errors.iter().map(|e| e.dy).collect();
        let dt: Vec<f64> = errors.iter().map(|e| e.dtheta.to_degrees()).collect();
        PositionStats {
            samples: errors.len(),
            skipped,
            x_rms_m: rms(&dx),
            y_rms_m: rms(&dy),
            heading_rms_deg: rms(&dt),
            x_max_m: max_abs(&dx),
            y_max_m: max_abs(&dy),
            heading_max_deg: max_abs(&dt),
        }
    }
}

/// Positioning of the three methods against the truth.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Positioning {
    /// Dead reckoning of the wheel encoders.
    pub encoder: PositionStats,
    /// The EKF-SLAM estimator's PoseEstimate.
    pub slam: PositionStats,
    /// The NAV200's valid NavPoses.
    pub nav200: PositionStats,
}

/// Tracking errors of the controller (eq. 36) while it was tracking.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TrackingStats {
    /// Commands with `tracking` = `Tracking`.
    pub samples: usize,
    /// RMS of e1 (along the heading), m.
    pub e1_rms_m: Option<f64>,
    /// RMS of e2 (across the heading), m.
    pub e2_rms_m: Option<f64>,
    /// RMS of e3 (heading), deg.
    pub e3_rms_deg: Option<f64>,
    /// Largest |e1|, m.
    pub e1_max_m: Option<f64>,
    /// Largest |e2|, m.
    pub e2_max_m: Option<f64>,
    /// Largest |e3|, deg.
    pub e3_max_deg: Option<f64>,
}

/// Percentiles of the control chain's latency, µs.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Latencies measured.
    pub samples: usize,
    /// Receipts or commands left out (received before their origin, or origin 0).
    pub skipped: usize,
    /// Median, µs (nearest rank).
    pub p50: Option<f64>,
    /// 99th percentile, µs (nearest rank).
    pub p99: Option<f64>,
    /// Largest, µs.
    pub max: Option<f64>,
}

/// Where the latencies come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LatencySource {
    /// can-driver's receipts: when it took each command (the whole chain).
    CanDriverReceipt,
    /// No receipt recorded: the recorder's receive time of each WheelCommand (the chain up to
    /// the controller's publish, plus the recorder's own wake-up).
    RecorderReceiveTime,
    /// Neither receipts nor commands.
    None,
}

/// What caused a (re)plan, from the Path's `header.origin_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanCause {
    /// A Goal.
    Goal,
    /// A LaserScan (the grid changed).
    LaserScan,
    /// Anything else (a pose, a timer, an unrecorded sample).
    Other,
}

/// One plan of the goal (the first Path of each `plan_id`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanOut {
    /// `plan_id`.
    pub plan_id: u32,
    /// `goal_id`.
    pub goal_id: u32,
    /// When it was made (`header.stamp_ns`), s from t0.
    pub t_s: f64,
    /// [`PathStatus`] name, or `code N` for an unknown code.
    pub status: String,
    /// Cost, m.
    pub cost_m: f64,
    /// Points.
    pub points: usize,
    /// Cause.
    pub cause: PlanCause,
}

/// How the unknown obstacle's detection was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectionSource {
    /// From the planner's OccupancyGrids.
    OccupancyGrid,
    /// No grid recorded: from the replans caused by a LaserScan.
    ReplanAfterLaserScan,
    /// Nothing to decide from (no unknown obstacle in the world, or no grid and no plan).
    None,
}

/// The unknown obstacle and its detection.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnknownObstacle {
    /// Detected (see the [module documentation](self)).
    pub detected: bool,
    /// How that was decided.
    pub source: DetectionSource,
    /// Unknown obstacles and poles in the world.
    pub unknown_objects: usize,
    /// First detection, s from t0 (the grid's `stamp_ns`, or the replan's).
    pub first_seen_s: Option<f64>,
    /// Most evidence cells in one grid.
    pub cells: usize,
}

/// The closest approach of the vehicle to any obstacle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClearanceOut {
    /// Clearance, m.
    pub clearance_m: f64,
    /// When, s from t0.
    pub t_s: f64,
    /// The true pose there.
    pub pose: PoseOut,
    /// The walker it was closest to (its index in the world), `None` for a still object.
    pub walker: Option<usize>,
}

/// The time base of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeBase {
    /// `CLOCK_MONOTONIC` ns of t = 0.
    pub t0_ns: Option<u64>,
    /// `goal` (the goal's stamp) or `first_sample`; `none` for an empty recording.
    pub t0_from: &'static str,
    /// From the earliest to the latest receive time, s.
    pub span_s: f64,
}

/// The parameters the report was computed with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamsUsed {
    /// r of the dead reckoning, m.
    pub wheel_radius_m: f64,
    /// b of the dead reckoning, m.
    pub half_track_m: f64,
    /// Start pose of the dead reckoning.
    pub encoder_start: PoseOut,
    /// `params` or `world` (the world's start pose).
    pub encoder_start_from: &'static str,
    /// Longest truth gap interpolated across, s.
    pub max_truth_gap_s: f64,
    /// Inflation radius for the unknown-obstacle test, m.
    pub inflation_radius_m: f64,
    /// Largest wheel speed of the dead reckoning's jump test, rad/s.
    pub max_wheel_speed_rad_s: f64,
    /// The protective field's geometry the plots draw it with.
    pub field: crate::safety::FieldGeometry,
}

/// The figures of one run. See the [module documentation](self) for each definition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The controller reported `GoalReached` for the goal.
    pub goal_reached: bool,
    /// Distance of the last true pose to the goal, m.
    pub goal_error_m: Option<f64>,
    /// Last true heading minus the goal heading, deg (signed).
    pub goal_heading_error_deg: Option<f64>,
    /// Goal sent to goal reached (or to the end of the recording), s.
    pub duration_s: Option<f64>,
    /// `goal_reached` or `end_of_recording`.
    pub duration_to: Option<&'static str>,
    /// When the goal was reached, s from t0.
    pub goal_reached_s: Option<f64>,
    /// New plans after the first for the goal.
    pub replans: u32,
    /// The planner saw the unknown obstacle.
    pub unknown_obstacle_detected: bool,
    /// Closest approach of the true footprint to any obstacle, m.
    pub min_clearance_m: Option<f64>,
    /// The ground truth reported a collision.
    pub collision: bool,
    /// Encoder, SLAM and NAV200 against the truth.
    pub positioning: Positioning,
    /// The controller's tracking errors.
    pub tracking: TrackingStats,
    /// Latency of the control chain, µs.
    pub latency_us: LatencyStats,
    /// Where the latencies come from.
    pub latency_source: LatencySource,
    /// The goal.
    pub goal: Option<GoalOut>,
    /// The last true pose.
    pub final_pose: Option<PoseOut>,
    /// The goal's plans, in order.
    pub plans: Vec<PlanOut>,
    /// The unknown obstacle.
    pub unknown_obstacle: UnknownObstacle,
    /// Where the closest approach happened.
    pub min_clearance: Option<ClearanceOut>,
    /// The protective field (can-driver's SafetyField) and the closest approach to each
    /// walker.
    pub safety: crate::safety::SafetyOut,
    /// The time base.
    pub time: TimeBase,
    /// Samples recorded per topic.
    pub counts: BTreeMap<String, usize>,
    /// The parameters used.
    pub params: ParamsUsed,
    /// Why a figure is missing, and the conventions used.
    pub notes: Vec<String>,
}

/// Root mean square; `None` for no value.
pub(crate) fn rms(v: &[f64]) -> Option<f64> {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    Some((v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

/// Largest absolute value; `None` for no value.
pub(crate) fn max_abs(v: &[f64]) -> Option<f64> {
    v.iter()
        .copied()
        .filter(|x| x.is_finite())
        .map(f64::abs)
        .reduce(f64::max)
}

/// The nearest-rank percentile `p` (0 < p <= 100) of `sorted` (ascending).
///
/// Kept rather than hdrhistogram (which agv-bench uses): a run's latencies, a few thousand
/// f64 already in memory and sorted, give the exact sample of that rank, which report.json
/// states and its tests assert, at no cost and without a histogram's 1/1024 rounding.
pub(crate) fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, sorted.len()) - 1])
}

fn status_name(code: u8) -> String {
    match PathStatus::from_code(code) {
        Some(s) => format!("{s:?}"),
        None => format!("code {code}"),
    }
}

/// The shapes of the world's unknown obstacles and poles.
pub(crate) fn unknown_shapes(world: &World) -> Vec<&Shape> {
    world
        .obstacles
        .iter()
        .chain(&world.poles)
        .filter(|o| !o.known)
        .map(|o| &o.shape)
        .collect()
}

/// The shapes of the given map: walls, known obstacles and known poles.
fn known_shapes(world: &World) -> Vec<&Shape> {
    world
        .walls
        .iter()
        .chain(world.obstacles.iter().filter(|o| o.known))
        .chain(world.poles.iter().filter(|o| o.known))
        .map(|o| &o.shape)
        .collect()
}

type GeometryKey = (u64, u64, u64, u32, u32);

/// Per grid geometry: the candidate cells (index, explained by the given map) and their
/// values in the first grid of that geometry.
type GeometryCells = (Vec<(usize, bool)>, Vec<u8>);

fn geometry_key(g: &GridRecord) -> GeometryKey {
    (
        g.resolution_m.to_bits(),
        g.origin_x.to_bits(),
        g.origin_y.to_bits(),
        g.width,
        g.height,
    )
}

/// Cells of grid geometry `g` whose square overlaps an unknown object, each with whether
/// the given map alone could block it.
fn candidate_cells(
    g: &GridRecord,
    unknown: &[&Shape],
    known: &[&Shape],
    inflation: f64,
) -> Vec<(usize, bool)> {
    let res = g.resolution_m;
    let (w, h) = (g.width as usize, g.height as usize);
    let usable = res.is_finite()
        && res > 0.0
        && g.origin_x.is_finite()
        && g.origin_y.is_finite()
        && w > 0
        && h > 0
        && w.saturating_mul(h) == g.cell_count();
    if !usable {
        return Vec::new();
    }
    let reach = inflation + res * std::f64::consts::SQRT_2;
    let mut out = Vec::new();
    for shape in unknown {
        let bb = shape.bbox();
        let c =
            |v: f64, o: f64, n: usize| ((v - o) / res).floor().clamp(0.0, (n - 1) as f64) as usize;
        if !(bb.min.is_finite() && bb.max.is_finite()) {
            continue;
        }
        let (c0, c1) = (c(bb.min.x, g.origin_x, w), c(bb.max.x, g.origin_x, w));
        let (r0, r1) = (c(bb.min.y, g.origin_y, h), c(bb.max.y, g.origin_y, h));
        for row in r0..=r1 {
            for col in c0..=c1 {
                let min = Vec2::new(g.origin_x + col as f64 * res, g.origin_y + row as f64 * res);
                let max = Vec2::new(min.x + res, min.y + res);
                let cell = Aabb { min, max };
                // Shrunk by 1 nm, as agv-world's rasteriser does: an edge on a cell border
                // does not claim the neighbour.
                if !shape.overlaps_aabb(&cell.shrink(1e-9)) {
                    continue;
                }
                let idx = row * w + col;
                if out.iter().any(|(i, _)| *i == idx) {
                    continue;
                }
                let explained = match Polygon::rect(min, max) {
                    Ok(rect) => known.iter().any(|k| k.distance_to_polygon(&rect) <= reach),
                    Err(_) => true,
                };
                out.push((idx, explained));
            }
        }
    }
    out
}

struct GoalCtx<'a> {
    goal: Option<&'a crate::recording::Stamped<agv_ipc_types::Goal>>,
    goal_id: Option<u32>,
}

impl Report {
    /// Computes the figures of `rec` in `world` (see the [module documentation](self)).
    pub fn compute(rec: &Recording, world: &World, params: &ReportParams) -> Report {
        let mut notes: Vec<String> = Vec::new();
        let span = rec.time_span_ns();
        if rec.is_empty() {
            notes.push("the recording is empty: every figure is null or 0".into());
        }

        // The goal and the time base.
        let mut goal_ids: Vec<u32> = rec.goal.iter().map(|g| g.sample.goal_id).collect();
        goal_ids.sort_unstable();
        goal_ids.dedup();
        if goal_ids.len() > 1 {
            notes.push(format!(
                "{} goals recorded; the report is about the last one received",
                goal_ids.len()
            ));
        }
        let ctx = GoalCtx {
            goal: rec.goal.last(),
            goal_id: rec
                .goal
                .last()
                .map(|g| g.sample.goal_id)
                .or_else(|| rec.path.last().map(|p| p.sample.goal_id)),
        };
        if ctx.goal.is_none() && !rec.is_empty() {
            notes.push(if ctx.goal_id.is_some() {
                "no Goal recorded: goal error and duration are null; plans are those of the last Path's goal_id".into()
            } else {
                "no Goal recorded: goal error and duration are null".into()
            });
        }
        let goal_t = ctx.goal.map(|g| {
            if g.sample.header.stamp_ns != 0 {
                g.sample.header.stamp_ns
            } else {
                g.recv_ns
            }
        });
        let (t0_ns, t0_from) = match (goal_t, span) {
            (Some(t), _) => (Some(t), "goal"),
            (None, Some((lo, _))) => (Some(lo), "first_sample"),
            (None, None) => (None, "none"),
        };
        let t0 = t0_ns.unwrap_or(0);
        let time = TimeBase {
            t0_ns,
            t0_from,
            span_s: span.map_or(0.0, |(lo, hi)| rel_s(hi, lo)),
        };

        // Plans of the goal.
        let goal_origins: Vec<u64> = rec.goal.iter().map(|g| g.sample.header.origin_ns).collect();
        let scan_origins: std::collections::HashSet<u64> = rec
            .laser_scan
            .iter()
            .map(|s| s.sample.header.origin_ns)
            .collect();
        let mut plans: Vec<PlanOut> = Vec::new();
        for p in rec
            .path
            .iter()
            .filter(|p| Some(p.sample.goal_id) == ctx.goal_id)
        {
            if plans.iter().any(|q| q.plan_id == p.sample.plan_id) {
                continue;
            }
            let o = p.sample.header.origin_ns;
            let cause = if goal_origins.contains(&o) {
                PlanCause::Goal
            } else if scan_origins.contains(&o) {
                PlanCause::LaserScan
            } else {
                PlanCause::Other
            };
            plans.push(PlanOut {
                plan_id: p.sample.plan_id,
                goal_id: p.sample.goal_id,
                t_s: rel_s(p.sample.header.stamp_ns, t0),
                status: status_name(p.sample.status),
                cost_m: p.sample.cost_m,
                points: p.sample.points.len(),
                cause,
            });
        }
        let replans = plans.len().saturating_sub(1) as u32;
        if rec.path.is_empty() && !rec.is_empty() {
            notes.push("no Path recorded: replans = 0".into());
        }

        // Goal reached and the duration.
        let plan_ids: Vec<u32> = plans.iter().map(|p| p.plan_id).collect();
        let reached = ctx.goal.and_then(|g| {
            rec.wheel_command.iter().find(|c| {
                c.order > g.order
                    && c.sample.tracking() == Some(TrackingState::GoalReached)
                    && (plan_ids.is_empty() || plan_ids.contains(&c.sample.plan_id))
            })
        });
        let goal_reached = reached.is_some();
        let goal_reached_s = reached.map(|c| rel_s(c.sample.header.stamp_ns, t0));
        let (duration_s, duration_to) = match (goal_t, reached, span) {
            (Some(g), Some(c), _) => (
                Some(rel_s(c.sample.header.stamp_ns, g)),
                Some("goal_reached"),
            ),
            (Some(g), _, Some((_, hi))) => (Some(rel_s(hi, g)), Some("end_of_recording")),
            _ => (None, None),
        };
        if ctx.goal.is_some() && !goal_reached {
            notes.push(
                "no WheelCommand reported GoalReached for the goal: duration_s runs to the end of the recording"
                    .into(),
            );
        }

        // The truth: goal error, clearance, collision.
        let truth = Truth::from(rec);
        if truth.is_empty() && !rec.is_empty() {
            notes.push(
                "no GroundTruth recorded: goal error, clearance and positioning are null".into(),
            );
        }
        let final_pose = truth.last().map(|(_, p)| PoseOut::of(p));
        let (goal_error_m, goal_heading_error_deg) = match (ctx.goal, truth.last()) {
            (Some(g), Some((_, p))) => (
                Some((p.x - g.sample.x).hypot(p.y - g.sample.y)).filter(|e| e.is_finite()),
                Some(wrap_angle(p.theta - g.sample.theta).to_degrees()).filter(|e| e.is_finite()),
            ),
            _ => (None, None),
        };
        // Exact pruning: from a pose q of clearance c_q, the footprint at p has moved by at
        // most |p - q| + R |theta_p - theta_q| (R its circumradius), so its clearance is at
        // least c_q minus that; poses that cannot beat the best so far are not computed.
        let radius = world.vehicle.footprint().circumradius();
        let mut best: Option<(f64, u64, Pose2)> = None;
        let mut last: Option<(Pose2, f64)> = None;
        for (&t, &p) in truth.t.iter().zip(&truth.pose) {
            if let (Some((q, cq)), Some((b, _, _))) = (last, best) {
                let moved =
                    (p.x - q.x).hypot(p.y - q.y) + radius * wrap_angle(p.theta - q.theta).abs();
                if moved.is_finite() && cq - moved > b {
                    continue;
                }
            }
            let c = clearance(world, p);
            last = Some((p, c));
            if c.is_finite() && best.is_none_or(|(b, _, _)| c < b) {
                best = Some((c, t, p));
            }
        }
        if best.is_none() && !truth.is_empty() {
            notes.push("the world has no obstacle: min_clearance_m is null".into());
        }
        let max_gap_ns = if params.max_truth_gap_s.is_finite() && params.max_truth_gap_s > 0.0 {
            (params.max_truth_gap_s * 1e9).min(u64::MAX as f64) as u64
        } else {
            0
        };
        let mut min_clearance = best.map(|(c, t, p)| ClearanceOut {
            clearance_m: c,
            t_s: rel_s(t, t0),
            pose: PoseOut::of(p),
            walker: None,
        });
        // The walkers: the protective field's figures and the closest approach to each.
        let walker_track = crate::safety::WalkerTrack::from(rec);
        let safety = crate::safety::compute(
            rec,
            world,
            &truth,
            &walker_track,
            t0,
            max_gap_ns,
            &mut notes,
        );
        for w in &safety.walkers {
            if let (Some(d), Some(t_s), Some(pose)) = (w.closest_approach_m, w.t_s, w.vehicle)
                && min_clearance.as_ref().is_none_or(|c| d < c.clearance_m)
            {
                min_clearance = Some(ClearanceOut {
                    clearance_m: d,
                    t_s,
                    pose,
                    walker: Some(w.index),
                });
            }
        }
        let collision = rec.ground_truth.iter().any(|s| s.sample.collision != 0);

        // Positioning.
        let (start, start_from) = match params.start {
            Some(p) => (p, "params"),
            None => (world.start, "world"),
        };
        let drive = DiffDrive {
            wheel_radius: params.wheel_radius_m,
            half_track: params.half_track_m,
        };
        let stats = |track: &[(u64, Pose2)]| {
            let (e, skipped) = analysis::errors(track, &truth, max_gap_ns);
            PositionStats::of(&e, skipped)
        };
        let positioning = Positioning {
            encoder: stats(&analysis::encoder_track(
                rec,
                drive,
                start,
                params.max_wheel_speed_rad_s,
            )),
            slam: stats(&analysis::slam_track(rec)),
            nav200: stats(&analysis::nav_track(rec)),
        };
        for (name, s) in [
            ("encoder", &positioning.encoder),
            ("slam", &positioning.slam),
            ("nav200", &positioning.nav200),
        ] {
            if s.skipped > 0 {
                notes.push(format!(
                    "positioning.{name}: {} estimates had no ground truth around their time and were not compared",
                    s.skipped
                ));
            }
        }
        if !rec.is_empty() {
            notes.push(
                "positioning: each estimate at its sensor time (header.origin_ns) against the truth \
                 interpolated linearly at that time (truth at its header.stamp_ns); estimate minus truth, world frame"
                    .into(),
            );
        }

        // Tracking.
        let tracking_cmds: Vec<&agv_ipc_types::WheelCommand> = rec
            .wheel_command
            .iter()
            .map(|c| &c.sample)
            .filter(|c| c.tracking() == Some(TrackingState::Tracking))
            .collect();
        let e1: Vec<f64> = tracking_cmds.iter().map(|c| c.e1).collect();
        let e2: Vec<f64> = tracking_cmds.iter().map(|c| c.e2).collect();
        let e3: Vec<f64> = tracking_cmds.iter().map(|c| c.e3.to_degrees()).collect();
        let tracking = TrackingStats {
            samples: tracking_cmds.len(),
            e1_rms_m: rms(&e1),
            e2_rms_m: rms(&e2),
            e3_rms_deg: rms(&e3),
            e1_max_m: max_abs(&e1),
            e2_max_m: max_abs(&e2),
            e3_max_deg: max_abs(&e3),
        };
        if tracking.samples == 0 && !rec.is_empty() {
            notes.push("no WheelCommand in the Tracking state: tracking errors are null".into());
        }

        // Latency.
        let (pairs, latency_source): (Vec<(u64, u64)>, LatencySource) = if !rec
            .command_receipts
            .is_empty()
        {
            (
                rec.command_receipts
                    .iter()
                    .map(|r| (r.origin_ns, r.received_ns))
                    .collect(),
                LatencySource::CanDriverReceipt,
            )
        } else if !rec.wheel_command.is_empty() {
            notes.push(
                    "no command receipt from can-driver recorded: latency_us is the recorder's receive time of each WheelCommand minus its origin_ns"
                        .into(),
                );
            (
                rec.wheel_command
                    .iter()
                    .map(|c| (c.sample.header.origin_ns, c.recv_ns))
                    .collect(),
                LatencySource::RecorderReceiveTime,
            )
        } else {
            (Vec::new(), LatencySource::None)
        };
        let mut lat: Vec<f64> = pairs
            .iter()
            .filter(|(o, r)| *o != 0 && r >= o)
            .map(|(o, r)| (r - o) as f64 / 1e3)
            .collect();
        lat.sort_by(f64::total_cmp);
        let latency_us = LatencyStats {
            samples: lat.len(),
            skipped: pairs.len() - lat.len(),
            p50: percentile(&lat, 50.0),
            p99: percentile(&lat, 99.0),
            max: lat.last().copied(),
        };
        if latency_us.skipped > 0 {
            notes.push(format!(
                "latency: {} commands left out (origin_ns 0, or received before their origin)",
                latency_us.skipped
            ));
        }

        // The unknown obstacle.
        let unknown = unknown_shapes(world);
        let unknown_obstacle = if unknown.is_empty() {
            if !rec.is_empty() {
                notes.push(
                    "the world has no unknown obstacle: unknown_obstacle_detected is false".into(),
                );
            }
            UnknownObstacle {
                detected: false,
                source: DetectionSource::None,
                unknown_objects: 0,
                first_seen_s: None,
                cells: 0,
            }
        } else if !rec.occupancy_grid.is_empty() {
            let known = known_shapes(world);
            let mut cache: HashMap<GeometryKey, GeometryCells> = HashMap::new();
            let (mut first, mut most) = (None, 0usize);
            for g in &rec.occupancy_grid {
                let (cands, baseline) = cache.entry(geometry_key(&g.sample)).or_insert_with(|| {
                    let cands =
                        candidate_cells(&g.sample, &unknown, &known, params.inflation_radius_m);
                    let idx: Vec<usize> = cands.iter().map(|(i, _)| *i).collect();
                    let baseline = g.sample.cells_at(&idx);
                    (cands, baseline)
                });
                let idx: Vec<usize> = cands.iter().map(|(i, _)| *i).collect();
                let cells = g.sample.cells_at(&idx);
                let n = cands
                    .iter()
                    .zip(cells.iter().zip(baseline.iter()))
                    .filter(|((_, explained), (now, first))| {
                        **now == CELL_OCCUPIED && (!explained || **first != CELL_OCCUPIED)
                    })
                    .count();
                if n > 0 && first.is_none() {
                    first = Some(rel_s(g.sample.header.stamp_ns, t0));
                }
                most = most.max(n);
            }
            UnknownObstacle {
                detected: most > 0,
                source: DetectionSource::OccupancyGrid,
                unknown_objects: unknown.len(),
                first_seen_s: first,
                cells: most,
            }
        } else {
            let by_laser = plans
                .iter()
                .skip(1)
                .find(|p| p.cause == PlanCause::LaserScan);
            if !rec.is_empty() {
                notes.push(
                    "no OccupancyGrid recorded: unknown_obstacle_detected means a replan caused by a LaserScan"
                        .into(),
                );
            }
            UnknownObstacle {
                detected: by_laser.is_some(),
                source: if plans.is_empty() {
                    DetectionSource::None
                } else {
                    DetectionSource::ReplanAfterLaserScan
                },
                unknown_objects: unknown.len(),
                first_seen_s: by_laser.map(|p| p.t_s),
                cells: 0,
            }
        };

        let goal = ctx.goal.map(|g| GoalOut {
            goal_id: g.sample.goal_id,
            pose: PoseOut::of(Pose2 {
                x: g.sample.x,
                y: g.sample.y,
                theta: g.sample.theta,
            }),
            position_tolerance_m: g.sample.position_tolerance_m,
            heading_tolerance_deg: g.sample.heading_tolerance_rad.to_degrees(),
        });

        Report {
            goal_reached,
            goal_error_m,
            goal_heading_error_deg,
            duration_s,
            duration_to,
            goal_reached_s,
            replans,
            unknown_obstacle_detected: unknown_obstacle.detected,
            min_clearance_m: min_clearance.as_ref().map(|c| c.clearance_m),
            collision,
            positioning,
            tracking,
            latency_us,
            latency_source,
            goal,
            final_pose,
            plans,
            unknown_obstacle,
            min_clearance,
            safety,
            time,
            counts: rec
                .counts()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            params: ParamsUsed {
                wheel_radius_m: params.wheel_radius_m,
                half_track_m: params.half_track_m,
                max_wheel_speed_rad_s: params.max_wheel_speed_rad_s,
                encoder_start: PoseOut::of(start),
                encoder_start_from: start_from,
                max_truth_gap_s: params.max_truth_gap_s,
                inflation_radius_m: params.inflation_radius_m,
                field: params.field.unwrap_or_default(),
            },
            notes,
        }
    }

    /// The report as pretty-printed JSON (`report.json`).
    pub fn to_json_pretty(&self) -> String {
        // Serialising plain structs of numbers and strings cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// One screen of text: the run, and the positioning next to the paper's Table 2.
    pub fn summary_text(&self) -> String {
        let mut s = String::new();
        let opt = |v: Option<f64>, scale: f64, prec: usize| match v {
            Some(v) => format!("{:.*}", prec, v * scale),
            None => "-".to_string(),
        };
        let _ = writeln!(
            s,
            "AGV run report (t = 0 at the {}; {:.1} s recorded)",
            match self.time.t0_from {
                "goal" => "goal",
                "first_sample" => "first sample",
                _ => "start",
            },
            self.time.span_s
        );
        match &self.goal {
            Some(g) => {
                let _ = writeln!(
                    s,
                    "Goal      ({:.3}, {:.3}) m, {:.1} deg: {}{}",
                    g.pose.x_m,
                    g.pose.y_m,
                    g.pose.theta_deg,
                    if self.goal_reached {
                        "REACHED"
                    } else {
                        "NOT reached"
                    },
                    match (self.duration_s, self.duration_to) {
                        (Some(d), Some("goal_reached")) => format!(" after {d:.1} s"),
                        (Some(d), _) => format!(" ({d:.1} s to the end of the recording)"),
                        _ => String::new(),
                    }
                );
            }
            None => {
                let _ = writeln!(s, "Goal      none recorded");
            }
        }
        if let Some(p) = &self.final_pose {
            let _ = writeln!(
                s,
                "Final     true pose ({:.3}, {:.3}) m, {:.1} deg; goal error {} mm, heading {} deg",
                p.x_m,
                p.y_m,
                p.theta_deg,
                opt(self.goal_error_m, 1e3, 0),
                opt(self.goal_heading_error_deg, 1.0, 1)
            );
        }
        let causes: Vec<&str> = self
            .plans
            .iter()
            .skip(1)
            .map(|p| match p.cause {
                PlanCause::Goal => "goal",
                PlanCause::LaserScan => "laser",
                PlanCause::Other => "other",
            })
            .collect();
        let _ = writeln!(
            s,
            "Plans     {} ({} replan{}{}); unknown obstacle {}",
            self.plans.len(),
            self.replans,
            if self.replans == 1 { "" } else { "s" },
            if causes.is_empty() {
                String::new()
            } else if causes.len() <= 6 {
                format!(", caused by: {}", causes.join(", "))
            } else {
                // Many replans (a walker, a flapping path): counted per cause.
                let count = |c: &str| causes.iter().filter(|x| **x == c).count();
                let per: Vec<String> = ["goal", "laser", "other"]
                    .iter()
                    .filter(|c| count(c) > 0)
                    .map(|c| format!("{c} x{}", count(c)))
                    .collect();
                format!(", caused by: {}", per.join(", "))
            },
            match (
                self.unknown_obstacle.detected,
                self.unknown_obstacle.first_seen_s
            ) {
                (true, Some(t)) => format!("detected at {t:.1} s"),
                (true, None) => "detected".to_string(),
                (false, _) if self.unknown_obstacle.unknown_objects == 0 => {
                    "(none in the world)".to_string()
                }
                (false, _) => "NOT detected".to_string(),
            }
        );
        let _ = writeln!(
            s,
            "Clearance closest approach {} m{}; {}",
            opt(self.min_clearance_m, 1.0, 3),
            self.min_clearance
                .as_ref()
                .map_or(String::new(), |c| format!(
                    " at {:.1} s{}",
                    c.t_s,
                    c.walker.map_or(String::new(), |i| format!(" (walker {i})"))
                )),
            if self.collision {
                "COLLISION"
            } else {
                "no collision"
            }
        );
        let f = &self.safety;
        if f.samples > 0 || !f.walkers.is_empty() {
            let walkers: Vec<String> = f
                .walkers
                .iter()
                .map(|w| {
                    format!(
                        "walker {}{} {} m{}",
                        w.index,
                        w.name
                            .as_deref()
                            .map_or(String::new(), |n| format!(" \"{n}\"")),
                        opt(w.closest_approach_m, 1.0, 3),
                        w.t_s.map_or(String::new(), |t| format!(" at {t:.1} s"))
                    )
                })
                .collect();
            let _ = writeln!(
                s,
                "Safety    {} protective stop{} (held {:.1} s), {} warning slowdown{}{}",
                f.protective_stops,
                if f.protective_stops == 1 { "" } else { "s" },
                f.time_held_s,
                f.warning_slowdowns,
                if f.warning_slowdowns == 1 { "" } else { "s" },
                if walkers.is_empty() {
                    String::new()
                } else {
                    format!("; closest approach: {}", walkers.join(", "))
                }
            );
        }
        let t = &self.tracking;
        let _ = writeln!(
            s,
            "Tracking  e1 rms {} mm (max {}), e2 rms {} mm (max {}), e3 rms {} deg (max {}); {} commands",
            opt(t.e1_rms_m, 1e3, 1),
            opt(t.e1_max_m, 1e3, 0),
            opt(t.e2_rms_m, 1e3, 1),
            opt(t.e2_max_m, 1e3, 0),
            opt(t.e3_rms_deg, 1.0, 2),
            opt(t.e3_max_deg, 1.0, 1),
            t.samples
        );
        let l = &self.latency_us;
        let _ = writeln!(
            s,
            "Latency   SYNC -> can-driver p50 {} us, p99 {} us, max {} us; {} commands ({})",
            opt(l.p50, 1.0, 0),
            opt(l.p99, 1.0, 0),
            opt(l.max, 1.0, 0),
            l.samples,
            match self.latency_source {
                LatencySource::CanDriverReceipt => "can-driver receipts",
                LatencySource::RecorderReceiveTime => "recorder receive time, no receipts",
                LatencySource::None => "no data",
            }
        );
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "Positioning vs ground truth   x rms/max mm   y rms/max mm   heading rms/max deg   paper, Table 2 (vs NAV200)"
        );
        let row = |name: &str, p: &PositionStats, paper: &str| {
            format!(
                "  {:<27} {:>5} /{:>5}   {:>5} /{:>5}   {:>6} /{:>6}      {}",
                format!("{name} ({})", p.samples),
                opt(p.x_rms_m, 1e3, 1),
                opt(p.x_max_m, 1e3, 0),
                opt(p.y_rms_m, 1e3, 1),
                opt(p.y_max_m, 1e3, 0),
                opt(p.heading_rms_deg, 1.0, 2),
                opt(p.heading_max_deg, 1.0, 2),
                paper
            )
        };
        let p = &self.positioning;
        let _ = writeln!(
            s,
            "{}",
            row(
                "NAV200",
                &p.nav200,
                "+-(4-20) mm, +-(4-20) mm, +-0.1 deg (datasheet)"
            )
        );
        let _ = writeln!(
            s,
            "{}",
            row("encoder", &p.encoder, "+-80 mm, +-200 mm, +-20 deg")
        );
        let _ = writeln!(s, "{}", row("SLAM", &p.slam, "+-20 mm, +-20 mm, +-10 deg"));
        let _ = writeln!(
            s,
            "  (paper: bounds of the difference to the NAV200; here: RMS / largest |difference| to the truth)"
        );
        if !self.notes.is_empty() {
            let _ = writeln!(s);
            let _ = writeln!(s, "Notes");
            for n in &self.notes {
                let _ = writeln!(s, "  - {n}");
            }
        }
        s
    }
}
