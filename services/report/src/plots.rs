//! The run as pictures, SVG written by hand:
//!
//! - `map.svg` (like Figs. 11-13): the hall's walls, the known obstacles (grey), the unknown
//!   obstacle (red, hatched), the wet floor, the NAV200 reflectors, the true landmark poles
//!   (circles) and the estimator's landmarks from the last LandmarkMap (crosses); the first
//!   and the replanned paths; the true, SLAM, encoder and NAV200 tracks; the vehicle's
//!   footprint at a few instants, where it replanned and where it came closest to an
//!   obstacle; start and goal; a legend, metric axes and a scale bar. With walkers or a
//!   protective field recorded: each walker's true track (and its footprint at the closest
//!   approach, with the vehicle's), and the protective (red) and warning (amber) fields where
//!   the first protective stops began and at each walker's closest approach.
//! - `tracking.svg` (like Fig. 14): e1, e2 and e3 over time while tracking, with the replans
//!   and the goal marked.
//! - `positioning.svg` (like Fig. 15): x, y and heading differences of SLAM, encoder and
//!   NAV200 to the truth over time (sensor-time alignment, as in the report).
//!
//! Dense series are thinned for drawing (per pixel column the extreme values are kept, so a
//! spike stays visible); series are broken where the data has a gap of more than 0.5 s.

use std::io;
use std::path::Path;

use agv_ipc_types::TrackingState;
use agv_model::{DiffDrive, Pose2};
use agv_world::World;
use agv_world::geometry::{Aabb, Shape, Vec2};

use crate::analysis::{self, Truth, rel_s};
use crate::recording::Recording;
use crate::report::Report;
use crate::svg::{Svg, esc, n, tick_label, ticks};

const TRUTH: &str = "#111111";
const SLAM: &str = "#1f6fd1";
const ENCODER: &str = "#2ca02c";
const NAV: &str = "#d62790";
const FIRST_PLAN: &str = "#ff8c00";
const REPLAN: &str = "#7b3fbf";
const UNKNOWN: &str = "#d62728";
const WALKER: &str = "#1769aa";
const PROTECTIVE: &str = "#d11a1a";
const WARNING: &str = "#f08c00";

/// Writes `map.svg`, `tracking.svg` and `positioning.svg` into `dir` (created if missing).
pub fn write_plots(dir: &Path, rec: &Recording, world: &World, report: &Report) -> io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("map.svg"), map_svg(rec, world, report))?;
    std::fs::write(dir.join("tracking.svg"), tracking_svg(rec, report))?;
    std::fs::write(dir.join("positioning.svg"), positioning_svg(rec, report))?;
    Ok(())
}

fn encoder_drive(report: &Report) -> (DiffDrive, Pose2) {
    (
        DiffDrive {
            wheel_radius: report.params.wheel_radius_m,
            half_track: report.params.half_track_m,
        },
        report.params.encoder_start.pose(),
    )
}

/// World to pixel.
struct View {
    x0: f64,
    y1: f64,
    scale: f64,
    left: f64,
    top: f64,
    w: f64,
    h: f64,
}

impl View {
    fn p(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.left + (x - self.x0) * self.scale,
            self.top + (self.y1 - y) * self.scale,
        )
    }
    fn pv(&self, v: Vec2) -> (f64, f64) {
        self.p(v.x, v.y)
    }
}

/// Keeps a point when it is at least `min_d` (m) from the last kept one; always the last.
fn thin_track(track: &[(u64, Pose2)], min_d: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (i, (_, p)) in track.iter().enumerate() {
        let keep = match out.last() {
            None => true,
            Some(&(x, y)) => (p.x - x).hypot(p.y - y) >= min_d || i + 1 == track.len(),
        };
        if keep && p.x.is_finite() && p.y.is_finite() {
            out.push((p.x, p.y));
        }
    }
    out
}

fn shape_outline(shape: &Shape, view: &View) -> Vec<(f64, f64)> {
    match shape {
        Shape::Polygon(p) => p.points().iter().map(|&v| view.pv(v)).collect(),
        Shape::Circle(c) => (0..48)
            .map(|k| {
                let a = k as f64 / 48.0 * std::f64::consts::TAU;
                view.p(
                    c.center.x + c.radius * a.cos(),
                    c.center.y + c.radius * a.sin(),
                )
            })
            .collect(),
    }
}

/// The map (Figs. 11-13) as SVG.
pub fn map_svg(rec: &Recording, world: &World, report: &Report) -> String {
    let truth = Truth::from(rec);
    let truth_track: Vec<(u64, Pose2)> = truth
        .t
        .iter()
        .copied()
        .zip(truth.pose.iter().copied())
        .collect();
    let slam = analysis::slam_track(rec);
    let nav = analysis::nav_track(rec);
    let (drive, start) = encoder_drive(report);
    let encoder = analysis::encoder_track(rec, drive, start, report.params.max_wheel_speed_rad_s);
    let t0 = report.time.t0_ns.unwrap_or(0);

    // Bounds: the hall (walls, or every object), start and goal; the tracks within 2 m of it.
    let mut hall: Option<Aabb> = None;
    let grow = |b: Aabb, hall: &mut Option<Aabb>| {
        if b.min.is_finite() && b.max.is_finite() {
            *hall = Some(match *hall {
                Some(h) => h.union(b),
                None => b,
            });
        }
    };
    let objects: Vec<_> = if world.walls.is_empty() {
        world.bodies().collect()
    } else {
        world
            .bodies()
            .filter(|b| b.id.kind == agv_world::ObjectKind::Wall)
            .collect()
    };
    for b in &objects {
        grow(b.object.shape.bbox(), &mut hall);
    }
    for p in [world.start, world.goal] {
        grow(Aabb::around([Vec2::new(p.x, p.y)]), &mut hall);
    }
    let hall_box = hall;
    let mut bounds = hall_box;
    let inside = |x: f64, y: f64| hall_box.is_none_or(|h| h.shrink(-2.0).contains(Vec2::new(x, y)));
    let extra: Vec<(f64, f64)> = truth_track
        .iter()
        .chain(&slam)
        .chain(&nav)
        .map(|(_, p)| (p.x, p.y))
        .chain(
            rec.path
                .iter()
                .flat_map(|p| p.sample.points.iter().map(|q| (q.x, q.y))),
        )
        .filter(|&(x, y)| x.is_finite() && y.is_finite() && inside(x, y))
        .collect();
    for &(x, y) in &extra {
        grow(Aabb::around([Vec2::new(x, y)]), &mut bounds);
    }
    let b = bounds.unwrap_or(Aabb {
        min: Vec2::new(-1.0, -1.0),
        max: Vec2::new(1.0, 1.0),
    });
    let margin = 0.3;
    let (x0, x1) = (b.min.x - margin, b.max.x + margin);
    let (y0, y1) = (b.min.y - margin, b.max.y + margin);
    let (dx, dy) = ((x1 - x0).max(0.5), (y1 - y0).max(0.5));
    let scale = (900.0 / dx).min(680.0 / dy);
    let (left, top) = (70.0, 78.0);
    let view = View {
        x0,
        y1,
        scale,
        left,
        top,
        w: dx * scale,
        h: dy * scale,
    };
    let legend_w = 270.0;
    let width = left + view.w + 30.0 + legend_w;
    let height = (top + view.h + 60.0).max(top + 560.0);
    let mut s = Svg::new(width, height);
    s.raw(&format!(
        r##"<defs><pattern id="hatch" patternUnits="userSpaceOnUse" width="7" height="7" patternTransform="rotate(45)"><rect width="7" height="7" fill="#fde0e0"/><line x1="0" y1="0" x2="0" y2="7" stroke="{UNKNOWN}" stroke-width="2.2"/></pattern><clipPath id="mapclip"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath><marker id="arrow" viewBox="0 0 10 10" refX="8" refY="5" markerWidth="6" markerHeight="6" orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" fill="context-stroke"/></marker></defs>"##,
        n(left),
        n(top),
        n(view.w),
        n(view.h)
    ));

    // Title and the figures that matter.
    s.text(
        left,
        30.0,
        20.0,
        "start",
        r#"font-weight="bold""#,
        "Run map: true geometry, plans and tracks",
    );
    let mut sub = Vec::new();
    sub.push(if report.goal_reached {
        "goal reached".to_string()
    } else if report.goal.is_some() {
        "goal NOT reached".to_string()
    } else {
        "no goal recorded".to_string()
    });
    if let Some(e) = report.goal_error_m {
        sub.push(format!("goal error {:.0} mm", e * 1e3));
    }
    if let Some(d) = report.duration_s {
        sub.push(format!("{d:.1} s"));
    }
    sub.push(format!(
        "{} replan{}",
        report.replans,
        if report.replans == 1 { "" } else { "s" }
    ));
    if let Some(c) = report.min_clearance_m {
        sub.push(format!("min clearance {c:.2} m"));
    }
    if report.safety.samples > 0 {
        sub.push(format!(
            "{} protective stop{}",
            report.safety.protective_stops,
            if report.safety.protective_stops == 1 {
                ""
            } else {
                "s"
            }
        ));
    }
    if let Some(r) = report
        .positioning
        .slam
        .x_rms_m
        .zip(report.positioning.slam.y_rms_m)
    {
        sub.push(format!(
            "SLAM rms x {:.0} mm, y {:.0} mm",
            r.0 * 1e3,
            r.1 * 1e3
        ));
    }
    s.text(
        left,
        54.0,
        13.0,
        "start",
        r##"fill="#444""##,
        &sub.join("  ·  "),
    );

    // Frame, metric grid and axes.
    s.rect(
        left,
        top,
        view.w,
        view.h,
        r##"fill="#fbfbf8" stroke="#888" stroke-width="1""##,
    );
    let (xt, xstep) = ticks(x0, x1, ((dx / 1.0).round() as usize).clamp(4, 14));
    let (yt, ystep) = ticks(y0, y1, ((dy / 1.0).round() as usize).clamp(4, 12));
    for &x in &xt {
        let (px, _) = view.p(x, y0);
        s.line(
            (px, top),
            (px, top + view.h),
            r##"stroke="#e4e4e4" stroke-width="1""##,
        );
        s.line(
            (px, top + view.h),
            (px, top + view.h + 5.0),
            r##"stroke="#666""##,
        );
        s.text(
            px,
            top + view.h + 19.0,
            11.0,
            "middle",
            r##"fill="#444""##,
            &tick_label(x, xstep),
        );
    }
    for &y in &yt {
        let (_, py) = view.p(x0, y);
        s.line(
            (left, py),
            (left + view.w, py),
            r##"stroke="#e4e4e4" stroke-width="1""##,
        );
        s.line((left - 5.0, py), (left, py), r##"stroke="#666""##);
        s.text(
            left - 8.0,
            py + 4.0,
            11.0,
            "end",
            r##"fill="#444""##,
            &tick_label(y, ystep),
        );
    }
    s.text(
        left + view.w / 2.0,
        top + view.h + 40.0,
        13.0,
        "middle",
        "",
        "x (m)",
    );
    s.raw(&format!(
        r#"<text x="{}" y="{}" font-size="13" text-anchor="middle" transform="rotate(-90 {} {})">y (m)</text>"#,
        n(left - 45.0),
        n(top + view.h / 2.0),
        n(left - 45.0),
        n(top + view.h / 2.0)
    ));

    s.raw(r#"<g clip-path="url(#mapclip)">"#);
    // Floor: the wet patches.
    for patch in &world.slip.patches {
        let pts = shape_outline(&patch.area, &view);
        s.polygon(
            &pts,
            r##"fill="#d8ecfa" stroke="#9cc9ea" stroke-width="1""##,
        );
    }
    // Walls, known and unknown obstacles, poles, reflectors.
    for w in &world.walls {
        s.polygon(
            &shape_outline(&w.shape, &view),
            r##"fill="#4d4d4d" stroke="#333" stroke-width="1""##,
        );
    }
    for o in &world.obstacles {
        let pts = shape_outline(&o.shape, &view);
        if o.known {
            s.polygon(
                &pts,
                r##"fill="#a9a9a9" stroke="#6e6e6e" stroke-width="1""##,
            );
        } else {
            s.polygon(
                &pts,
                &format!(r#"fill="url(#hatch)" stroke="{UNKNOWN}" stroke-width="2""#),
            );
        }
    }
    for p in &world.poles {
        let c = p.shape.bound();
        let r = (c.radius * scale).max(3.5);
        let stroke = if p.known { "#0b3d91" } else { UNKNOWN };
        s.circle(
            view.pv(c.center),
            r,
            &format!(r#"fill="white" stroke="{stroke}" stroke-width="1.6""#),
        );
    }
    for r in &world.reflectors {
        let (cx, cy) = view.pv(r.shape.bound().center);
        s.polygon(
            &[
                (cx, cy - 4.5),
                (cx + 4.5, cy),
                (cx, cy + 4.5),
                (cx - 4.5, cy),
            ],
            r##"fill="#f2b705" stroke="#8a6a00" stroke-width="0.8""##,
        );
    }

    // Plans: the first (dashed orange), the last (purple), any in between (thin grey).
    let plan_paths: Vec<&crate::recording::PathRecord> = report
        .plans
        .iter()
        .filter_map(|p| {
            rec.path
                .iter()
                .find(|q| q.sample.plan_id == p.plan_id && q.sample.goal_id == p.goal_id)
        })
        .map(|q| &q.sample)
        .collect();
    let to_px = |pts: &[agv_ipc_types::PathPoint]| -> Vec<(f64, f64)> {
        pts.iter()
            .filter(|p| p.x.is_finite() && p.y.is_finite())
            .map(|p| view.p(p.x, p.y))
            .collect()
    };
    let last_idx = plan_paths.len().saturating_sub(1);
    for (i, p) in plan_paths.iter().enumerate() {
        let pts = to_px(&p.points);
        if i == 0 {
            s.polyline(&pts, &format!(r#"stroke="{FIRST_PLAN}" stroke-width="3" stroke-dasharray="10 6" stroke-linejoin="round" opacity="0.9""#));
        } else if i == last_idx {
            s.polyline(
                &pts,
                &format!(
                    r#"stroke="{REPLAN}" stroke-width="3" stroke-linejoin="round" opacity="0.75""#
                ),
            );
            for &q in &pts {
                s.circle(q, 2.2, &format!(r#"fill="{REPLAN}""#));
            }
        } else {
            s.polyline(
                &pts,
                r##"stroke="#9a9a9a" stroke-width="1.3" stroke-dasharray="4 4""##,
            );
        }
    }
    if let Some(p) = plan_paths.first() {
        for q in to_px(&p.points) {
            s.circle(q, 2.2, &format!(r#"fill="{FIRST_PLAN}""#));
        }
    }

    // Footprints of the true vehicle at a few instants, numbered like Fig. 11.
    let footprint = world.vehicle.footprint();
    if let (Some(&ta), Some(&tb)) = (truth.t.first(), truth.t.last()) {
        let k = 6usize;
        for j in 0..k {
            let t = ta + ((tb - ta) as f64 * j as f64 / (k - 1) as f64) as u64;
            if let Some(p) = truth.at(t, u64::MAX) {
                let pts: Vec<(f64, f64)> = footprint
                    .corners(p)
                    .iter()
                    .map(|&(x, y)| view.p(x, y))
                    .collect();
                s.polygon(&pts, r##"fill="none" stroke="#555" stroke-width="1" stroke-dasharray="3 2" opacity="0.8""##);
                let (cx, cy) = view.p(p.x, p.y);
                s.text(
                    cx,
                    cy + 4.0,
                    11.0,
                    "middle",
                    r##"fill="#555" font-weight="bold""##,
                    &format!("{}", j + 1),
                );
            }
        }
    }

    // Tracks: encoder, NAV200, SLAM, truth on top.
    let min_d = 0.6 / scale;
    s.polyline(
        &thin_track(&encoder, min_d)
            .iter()
            .map(|&(x, y)| view.p(x, y))
            .collect::<Vec<_>>(),
        &format!(r#"stroke="{ENCODER}" stroke-width="1.8" stroke-dasharray="6 3""#),
    );
    s.polyline(
        &thin_track(&slam, min_d)
            .iter()
            .map(|&(x, y)| view.p(x, y))
            .collect::<Vec<_>>(),
        &format!(r#"stroke="{SLAM}" stroke-width="1.8""#),
    );
    s.polyline(
        &thin_track(&truth_track, min_d)
            .iter()
            .map(|&(x, y)| view.p(x, y))
            .collect::<Vec<_>>(),
        &format!(r#"stroke="{TRUTH}" stroke-width="1.4""#),
    );
    for (x, y) in thin_track(&nav, 4.0 / scale) {
        s.circle(
            view.p(x, y),
            2.0,
            &format!(r#"fill="{NAV}" opacity="0.85""#),
        );
    }

    // Walkers and the protective field.
    let walkers = crate::safety::WalkerTrack::from(rec);
    for (i, w) in world.walkers.iter().enumerate() {
        let track: Vec<(f64, f64)> = if walkers.is_empty() {
            w.path.iter().map(|p| view.p(p.x, p.y)).collect()
        } else {
            let pts = walkers.track(i);
            let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
            for p in pts {
                let q = view.p(p.x, p.y);
                if out
                    .last()
                    .is_none_or(|l: &(f64, f64)| (l.0 - q.0).hypot(l.1 - q.1) >= 0.6)
                {
                    out.push(q);
                }
            }
            out
        };
        s.polyline(
            &track,
            &format!(r#"stroke="{WALKER}" stroke-width="2" stroke-dasharray="2 3" marker-end="url(#arrow)""#),
        );
        if let Some(first) = w.path.first() {
            s.text(
                view.p(first.x, first.y).0 + 8.0,
                view.p(first.x, first.y).1 + 4.0,
                11.0,
                "start",
                &format!(r#"fill="{WALKER}" font-weight="bold" stroke="white" stroke-width="3" paint-order="stroke""#),
                w.name.as_deref().unwrap_or("walker"),
            );
        }
    }
    let geometry = report.params.field;
    let draw_fields = |s: &mut Svg, f: &agv_ipc_types::SafetyField, pose: Pose2| {
        let o = geometry.outlines(f);
        let px = |pts: &[[f64; 2]]| -> Vec<(f64, f64)> {
            crate::safety::to_world(pts, pose)
                .iter()
                .map(|&[x, y]| view.p(x, y))
                .collect()
        };
        s.polygon(
            &px(&o.warning),
            &format!(
                r#"fill="{WARNING}" fill-opacity="0.08" stroke="{WARNING}" stroke-width="1.4""#
            ),
        );
        s.polygon(
            &px(&o.protective),
            &format!(r#"fill="{PROTECTIVE}" fill-opacity="0.12" stroke="{PROTECTIVE}" stroke-width="1.6""#),
        );
        if let Some(t) = &o.turning {
            s.polygon(
                &px(t),
                &format!(
                    r#"fill="none" stroke="{PROTECTIVE}" stroke-width="1.2" stroke-dasharray="3 2""#
                ),
            );
        }
    };
    let field_at = |t_ns: u64| -> Option<&agv_ipc_types::SafetyField> {
        // The state in force at t: the last sample stamped at or before it.
        rec.safety_field
            .iter()
            .rev()
            .find(|f| f.sample.header.stamp_ns <= t_ns)
            .or_else(|| rec.safety_field.first())
            .map(|f| &f.sample)
    };
    let mut drawn = 0;
    let mut prev_stop = false;
    for f in &rec.safety_field {
        let stop = f.sample.state() == Some(agv_ipc_types::FieldState::ProtectiveStop);
        if stop
            && !prev_stop
            && drawn < 3
            && let Some(p) = truth.at(f.sample.header.stamp_ns, u64::MAX)
        {
            draw_fields(&mut s, &f.sample, p);
            drawn += 1;
        }
        prev_stop = stop;
    }
    for w in &report.safety.walkers {
        let (Some(t_s), Some(v), Some(xy)) = (w.t_s, w.vehicle, w.walker_xy_m) else {
            continue;
        };
        let t = (t0 as i128 + (t_s * 1e9) as i128).max(0) as u64;
        if let Some(f) = field_at(t) {
            draw_fields(&mut s, f, v.pose());
        }
        let pts: Vec<(f64, f64)> = footprint
            .corners(v.pose())
            .iter()
            .map(|&(x, y)| view.p(x, y))
            .collect();
        s.polygon(&pts, r##"fill="none" stroke="#a0307f" stroke-width="1.6""##);
        if let Some(walker) = world.walkers.get(w.index) {
            let shape = walker.footprint.translated(Vec2::new(xy[0], xy[1]));
            s.polygon(
                &shape_outline(&shape, &view),
                &format!(
                    r#"fill="{WALKER}" fill-opacity="0.5" stroke="{WALKER}" stroke-width="1.6""#
                ),
            );
        }
        if let Some(d) = w.closest_approach_m {
            let (cx, cy) = view.p(xy[0], xy[1]);
            s.text(
                cx + 10.0,
                cy - 10.0,
                11.0,
                "start",
                &format!(r#"fill="{WALKER}" font-weight="bold" stroke="white" stroke-width="3" paint-order="stroke""#),
                &format!("{:.2} m at {t_s:.1} s", d),
            );
        }
    }

    // Estimated landmarks (last map): crosses.
    if let Some(m) = rec.landmark_map.last() {
        for l in &m.sample.landmarks {
            if l.x.is_finite() && l.y.is_finite() {
                let (cx, cy) = view.p(l.x, l.y);
                let d = 4.5;
                s.line(
                    (cx - d, cy - d),
                    (cx + d, cy + d),
                    &format!(r#"stroke="{SLAM}" stroke-width="1.8""#),
                );
                s.line(
                    (cx - d, cy + d),
                    (cx + d, cy - d),
                    &format!(r#"stroke="{SLAM}" stroke-width="1.8""#),
                );
            }
        }
    }

    // Where it replanned (true pose at each replan) and the closest approach.
    for p in report.plans.iter().skip(1) {
        let t = (t0 as i128 + (p.t_s * 1e9) as i128).max(0) as u64;
        if let Some(q) = truth.at(t, u64::MAX) {
            let (cx, cy) = view.p(q.x, q.y);
            s.polygon(
                &[
                    (cx, cy - 8.0),
                    (cx + 8.0, cy),
                    (cx, cy + 8.0),
                    (cx - 8.0, cy),
                ],
                &format!(r#"fill="{REPLAN}" stroke="white" stroke-width="1.2""#),
            );
            s.text(
                cx + 10.0,
                cy - 8.0,
                11.0,
                "start",
                &format!(r#"fill="{REPLAN}" font-weight="bold" stroke="white" stroke-width="3" paint-order="stroke""#),
                &format!("replan {:.1} s", p.t_s),
            );
        }
    }
    if let Some(c) = &report.min_clearance {
        let (cx, cy) = view.p(c.pose.x_m, c.pose.y_m);
        s.circle(
            (cx, cy),
            6.0,
            r##"fill="none" stroke="#e377c2" stroke-width="2""##,
        );
        s.text(
            cx + 9.0,
            cy + 16.0,
            11.0,
            "start",
            r##"fill="#a0307f" stroke="white" stroke-width="3" paint-order="stroke""##,
            &format!("closest {:.2} m", c.clearance_m),
        );
    }

    // Start and goal with their headings.
    let arrow = |s: &mut Svg, p: Pose2, color: &str| {
        let (ax, ay) = view.p(p.x, p.y);
        let (bx, by) = view.p(p.x + 0.45 * p.theta.cos(), p.y + 0.45 * p.theta.sin());
        s.line(
            (ax, ay),
            (bx, by),
            &format!(r#"stroke="{color}" stroke-width="2.5" marker-end="url(#arrow)""#),
        );
    };
    let (sx, sy) = view.p(world.start.x, world.start.y);
    s.circle(
        (sx, sy),
        7.0,
        r##"fill="#2ca02c" stroke="white" stroke-width="1.5""##,
    );
    arrow(&mut s, world.start, "#2ca02c");
    s.text(
        sx - 10.0,
        sy - 12.0,
        12.0,
        "end",
        r##"fill="#1b6e1b" font-weight="bold" stroke="white" stroke-width="3" paint-order="stroke""##,
        "start",
    );
    let goal = report.goal.as_ref().map_or(world.goal, |g| g.pose.pose());
    let (gx, gy) = view.p(goal.x, goal.y);
    if let Some(g) = &report.goal {
        s.circle(
            (gx, gy),
            (g.position_tolerance_m * scale).max(4.0),
            r##"fill="none" stroke="#c00000" stroke-width="1" stroke-dasharray="3 2""##,
        );
    }
    s.circle(
        (gx, gy),
        7.0,
        r##"fill="#c00000" stroke="white" stroke-width="1.5""##,
    );
    arrow(&mut s, goal, "#c00000");
    s.text(
        gx + 10.0,
        gy - 12.0,
        12.0,
        "start",
        r##"fill="#c00000" font-weight="bold" stroke="white" stroke-width="3" paint-order="stroke""##,
        "goal",
    );
    s.raw("</g>");

    // Legend.
    let lx = left + view.w + 30.0;
    let mut ly = top + 6.0;
    s.text(
        lx,
        ly + 8.0,
        14.0,
        "start",
        r#"font-weight="bold""#,
        "Legend",
    );
    ly += 28.0;
    let entry = |s: &mut Svg, ly: &mut f64, glyph: &dyn Fn(&mut Svg, f64, f64), label: &str| {
        glyph(s, lx + 16.0, *ly);
        s.text(lx + 40.0, *ly + 4.0, 12.0, "start", "", label);
        *ly += 22.0;
    };
    let line_glyph = |color: &'static str, width: f64, dash: &'static str| {
        move |s: &mut Svg, x: f64, y: f64| {
            s.line(
                (x - 14.0, y),
                (x + 14.0, y),
                &format!(r#"stroke="{color}" stroke-width="{width}" stroke-dasharray="{dash}""#),
            );
        }
    };
    entry(
        &mut s,
        &mut ly,
        &line_glyph(TRUTH, 1.6, "none"),
        "true track (simulator)",
    );
    entry(
        &mut s,
        &mut ly,
        &line_glyph(SLAM, 1.8, "none"),
        "SLAM (EKF) track",
    );
    entry(
        &mut s,
        &mut ly,
        &line_glyph(ENCODER, 1.8, "6 3"),
        "encoder dead reckoning",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            for k in -2..=2 {
                s.circle((x + k as f64 * 6.0, y), 1.6, &format!(r#"fill="{NAV}""#));
            }
        },
        "NAV200 (valid fixes)",
    );
    entry(
        &mut s,
        &mut ly,
        &line_glyph(FIRST_PLAN, 3.0, "10 6"),
        "first plan",
    );
    entry(
        &mut s,
        &mut ly,
        &line_glyph(REPLAN, 3.0, "none"),
        "replanned path (last)",
    );
    if plan_paths.len() > 2 {
        entry(
            &mut s,
            &mut ly,
            &line_glyph("#9a9a9a", 1.3, "4 4"),
            "intermediate plans",
        );
    }
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.rect(x - 12.0, y - 7.0, 24.0, 14.0, r##"fill="#4d4d4d""##);
        },
        "wall",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.rect(
                x - 12.0,
                y - 7.0,
                24.0,
                14.0,
                r##"fill="#a9a9a9" stroke="#6e6e6e""##,
            );
        },
        "known obstacle (given map)",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.rect(
                x - 12.0,
                y - 7.0,
                24.0,
                14.0,
                &format!(r#"fill="url(#hatch)" stroke="{UNKNOWN}" stroke-width="2""#),
            );
        },
        "unknown obstacle (not in the map)",
    );
    if !world.slip.patches.is_empty() {
        entry(
            &mut s,
            &mut ly,
            &|s: &mut Svg, x: f64, y: f64| {
                s.rect(
                    x - 12.0,
                    y - 7.0,
                    24.0,
                    14.0,
                    r##"fill="#d8ecfa" stroke="#9cc9ea""##,
                );
            },
            "slippery floor",
        );
    }
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.circle(
                (x, y),
                4.0,
                r##"fill="white" stroke="#0b3d91" stroke-width="1.6""##,
            );
        },
        "landmark pole (true)",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.line(
                (x - 4.5, y - 4.5),
                (x + 4.5, y + 4.5),
                &format!(r#"stroke="{SLAM}" stroke-width="1.8""#),
            );
            s.line(
                (x - 4.5, y + 4.5),
                (x + 4.5, y - 4.5),
                &format!(r#"stroke="{SLAM}" stroke-width="1.8""#),
            );
        },
        "landmark (estimated, last map)",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.polygon(
                &[(x, y - 4.5), (x + 4.5, y), (x, y + 4.5), (x - 4.5, y)],
                r##"fill="#f2b705" stroke="#8a6a00" stroke-width="0.8""##,
            );
        },
        "NAV200 reflector",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.rect(
                x - 12.0,
                y - 6.0,
                24.0,
                12.0,
                r##"fill="none" stroke="#555" stroke-dasharray="3 2""##,
            );
        },
        "true footprint 1..6 (evenly in time)",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.polygon(
                &[(x, y - 7.0), (x + 7.0, y), (x, y + 7.0), (x - 7.0, y)],
                &format!(r#"fill="{REPLAN}""#),
            );
        },
        "where it replanned",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.circle(
                (x, y),
                6.0,
                r##"fill="none" stroke="#e377c2" stroke-width="2""##,
            );
        },
        "closest approach to an obstacle",
    );
    entry(
        &mut s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.circle((x - 7.0, y), 6.0, r##"fill="#2ca02c""##);
            s.circle((x + 8.0, y), 6.0, r##"fill="#c00000""##);
        },
        "start, goal (arrow: heading)",
    );
    if !world.walkers.is_empty() {
        entry(
            &mut s,
            &mut ly,
            &|s: &mut Svg, x: f64, y: f64| {
                s.line(
                    (x - 14.0, y),
                    (x + 14.0, y),
                    &format!(r#"stroke="{WALKER}" stroke-width="2" stroke-dasharray="2 3""#),
                );
                s.circle(
                    (x + 8.0, y),
                    5.0,
                    &format!(r#"fill="{WALKER}" fill-opacity="0.5" stroke="{WALKER}""#),
                );
            },
            "walker: true track, at the closest approach",
        );
    }
    if !rec.safety_field.is_empty() {
        entry(
            &mut s,
            &mut ly,
            &|s: &mut Svg, x: f64, y: f64| {
                s.rect(
                    x - 14.0,
                    y - 6.0,
                    28.0,
                    12.0,
                    &format!(r#"fill="{WARNING}" fill-opacity="0.08" stroke="{WARNING}" stroke-width="1.4""#),
                );
                s.rect(
                    x - 14.0,
                    y - 6.0,
                    16.0,
                    12.0,
                    &format!(r#"fill="{PROTECTIVE}" fill-opacity="0.12" stroke="{PROTECTIVE}" stroke-width="1.6""#),
                );
            },
            "protective / warning field (stop, closest)",
        );
    }
    // Scale bar under the legend.
    let bar = if dx > 15.0 { 5.0 } else { 1.0 };
    let (bx, by) = (lx + 2.0, ly + 14.0);
    s.line(
        (bx, by),
        (bx + bar * scale, by),
        r##"stroke="#111" stroke-width="3""##,
    );
    s.line(
        (bx, by - 5.0),
        (bx, by + 4.0),
        r##"stroke="#111" stroke-width="1.5""##,
    );
    s.line(
        (bx + bar * scale, by - 5.0),
        (bx + bar * scale, by + 4.0),
        r##"stroke="#111" stroke-width="1.5""##,
    );
    s.text(
        bx + bar * scale + 10.0,
        by + 4.0,
        12.0,
        "start",
        "",
        &format!("{bar} m (scale)"),
    );
    if rec.is_empty() {
        s.text(
            left + view.w / 2.0,
            top + view.h / 2.0,
            18.0,
            "middle",
            r##"fill="#999""##,
            "empty recording: world only",
        );
    }
    s.finish()
}

/// One curve of a time plot.
struct Series {
    name: String,
    color: &'static str,
    dash: &'static str,
    dots: bool,
    pts: Vec<(f64, f64)>,
}

/// One panel of a time plot.
struct Panel {
    title: String,
    unit: String,
    series: Vec<Series>,
}

/// A vertical marker across all panels.
struct Marker {
    t: f64,
    label: String,
    color: &'static str,
}

/// Per pixel column, the first, lowest, highest and last point, in time order; a new
/// segment where the time jumps by more than `gap`.
fn thin_series(pts: &[(f64, f64)], t_lo: f64, px_per_s: f64, gap: f64) -> Vec<Vec<(f64, f64)>> {
    let mut segments: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut col_pts: Vec<(f64, f64)> = Vec::new();
    let mut col: Option<i64> = None;
    let mut last_t: Option<f64> = None;
    let flush = |col_pts: &mut Vec<(f64, f64)>, seg: &mut Vec<(f64, f64)>| {
        if col_pts.is_empty() {
            return;
        }
        let first = col_pts[0];
        let last = col_pts[col_pts.len() - 1];
        let lo = col_pts
            .iter()
            .copied()
            .fold(first, |a, b| if b.1 < a.1 { b } else { a });
        let hi = col_pts
            .iter()
            .copied()
            .fold(first, |a, b| if b.1 > a.1 { b } else { a });
        let mut keep = vec![first, lo, hi, last];
        keep.sort_by(|a, b| a.0.total_cmp(&b.0));
        keep.dedup();
        seg.extend(keep);
        col_pts.clear();
    };
    let mut seg: Vec<(f64, f64)> = Vec::new();
    for &(t, v) in pts {
        if !(t.is_finite() && v.is_finite()) {
            continue;
        }
        if last_t.is_some_and(|lt| t - lt > gap) {
            flush(&mut col_pts, &mut seg);
            segments.push(std::mem::take(&mut seg));
            col = None;
        }
        last_t = Some(t);
        let c = ((t - t_lo) * px_per_s).floor() as i64;
        if col != Some(c) {
            flush(&mut col_pts, &mut seg);
            col = Some(c);
        }
        col_pts.push((t, v));
    }
    flush(&mut col_pts, &mut seg);
    segments.push(seg);
    segments.retain(|s| !s.is_empty());
    segments
}

fn time_plot(title: &str, subtitle: &str, panels: &[Panel], markers: &[Marker]) -> String {
    let (left, right, top, panel_h, gap, bottom) = (78.0, 190.0, 112.0, 185.0, 52.0, 50.0);
    let plot_w = 760.0;
    let width = left + plot_w + right;
    let height = top + panels.len() as f64 * (panel_h + gap) - gap + bottom;
    let mut s = Svg::new(width, height);
    s.text(left, 30.0, 20.0, "start", r#"font-weight="bold""#, title);
    s.text(left, 53.0, 13.0, "start", r##"fill="#444""##, subtitle);

    let all_t = panels
        .iter()
        .flat_map(|p| p.series.iter().flat_map(|s| s.pts.iter().map(|q| q.0)))
        .filter(|t| t.is_finite());
    let (mut t_lo, mut t_hi) = all_t.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    let has_data = t_lo.is_finite();
    if has_data {
        // Markers just outside the data (the goal reached after the last tracking command)
        // still show.
        for m in markers.iter().filter(|m| m.t.is_finite()) {
            if m.t >= t_lo - 0.1 * (t_hi - t_lo) && m.t <= t_hi + 0.1 * (t_hi - t_lo) + 1.0 {
                t_lo = t_lo.min(m.t);
                t_hi = t_hi.max(m.t);
            }
        }
    }
    if !has_data {
        (t_lo, t_hi) = (0.0, 1.0);
    }
    if t_hi - t_lo < 1e-6 {
        t_hi = t_lo + 1.0;
    }
    let pad = (t_hi - t_lo) * 0.01;
    (t_lo, t_hi) = (t_lo - pad, t_hi + pad);
    let px_per_s = plot_w / (t_hi - t_lo);
    let tx = |t: f64| left + (t - t_lo) * px_per_s;
    let (tt, tstep) = ticks(t_lo, t_hi, 10);

    // Marker labels in a band above the first panel, staggered so that close ones do not
    // overlap; a thin tick joins each label to its line.
    let mut placed: Vec<(f64, f64, usize)> = Vec::new(); // x from, x to, row
    let mut sorted: Vec<&Marker> = markers
        .iter()
        .filter(|m| m.t.is_finite() && m.t >= t_lo && m.t <= t_hi)
        .collect();
    sorted.sort_by(|a, b| a.t.total_cmp(&b.t));
    for m in sorted {
        let x = tx(m.t);
        let w = 6.5 * m.label.chars().count() as f64 + 6.0;
        let (x_from, anchor, tx0) = if x + w > left + plot_w + right - 10.0 {
            (x - w, "end", x - 3.0)
        } else {
            (x, "start", x + 3.0)
        };
        let row = (0..4)
            .find(|r| {
                !placed
                    .iter()
                    .any(|&(a, b, pr)| pr == *r && x_from < b && a < x_from + w)
            })
            .unwrap_or(3);
        placed.push((x_from, x_from + w, row));
        let y = top - 38.0 + row as f64 * 13.0;
        s.line(
            (x, y + 2.0),
            (x, top),
            &format!(r#"stroke="{}" stroke-width="0.8""#, m.color),
        );
        s.text(
            tx0,
            y,
            11.0,
            anchor,
            &format!(r#"fill="{}""#, m.color),
            &m.label,
        );
    }

    for (k, panel) in panels.iter().enumerate() {
        let py0 = top + k as f64 * (panel_h + gap);
        let values = panel
            .series
            .iter()
            .flat_map(|s| s.pts.iter().map(|q| q.1))
            .filter(|v| v.is_finite());
        let (mut lo, mut hi) = values.fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        if hi - lo < 1e-9 {
            (lo, hi) = (lo - 1.0, hi + 1.0);
        }
        let pad = (hi - lo) * 0.08;
        let (lo, hi) = (lo - pad, hi + pad);
        let vy = |v: f64| py0 + (hi - v) / (hi - lo) * panel_h;
        s.rect(
            left,
            py0,
            plot_w,
            panel_h,
            r##"fill="#fcfcfc" stroke="#888""##,
        );
        let (yt, ystep) = ticks(lo, hi, 5);
        for &v in &yt {
            let y = vy(v);
            let stroke = if v.abs() < ystep * 1e-6 {
                "#999"
            } else {
                "#e6e6e6"
            };
            s.line(
                (left, y),
                (left + plot_w, y),
                &format!(r#"stroke="{stroke}" stroke-width="1""#),
            );
            s.text(
                left - 7.0,
                y + 4.0,
                11.0,
                "end",
                r##"fill="#444""##,
                &tick_label(v, ystep),
            );
        }
        for &t in &tt {
            let x = tx(t);
            s.line(
                (x, py0),
                (x, py0 + panel_h),
                r##"stroke="#eeeeee" stroke-width="1""##,
            );
            s.line(
                (x, py0 + panel_h),
                (x, py0 + panel_h + 4.0),
                r##"stroke="#666""##,
            );
            s.text(
                x,
                py0 + panel_h + 17.0,
                11.0,
                "middle",
                r##"fill="#444""##,
                &tick_label(t, tstep),
            );
        }
        s.text(
            left,
            py0 - 8.0,
            13.0,
            "start",
            r#"font-weight="bold""#,
            &panel.title,
        );
        let cy = py0 + panel_h / 2.0;
        s.raw(&format!(
            r#"<text x="{}" y="{}" font-size="12" text-anchor="middle" transform="rotate(-90 {} {})">{}</text>"#,
            n(left - 52.0),
            n(cy),
            n(left - 52.0),
            n(cy),
            esc(&panel.unit)
        ));
        s.raw(&format!(
            r#"<clipPath id="clip{k}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath><g clip-path="url(#clip{k})">"#,
            n(left),
            n(py0),
            n(plot_w),
            n(panel_h)
        ));
        for m in markers {
            if m.t.is_finite() && m.t >= t_lo && m.t <= t_hi {
                let x = tx(m.t);
                s.line(
                    (x, py0),
                    (x, py0 + panel_h),
                    &format!(
                        r#"stroke="{}" stroke-width="1.3" stroke-dasharray="5 3""#,
                        m.color
                    ),
                );
            }
        }
        for series in &panel.series {
            for seg in thin_series(&series.pts, t_lo, px_per_s, 0.5) {
                let pts: Vec<(f64, f64)> = seg.iter().map(|&(t, v)| (tx(t), vy(v))).collect();
                if series.dots {
                    for &(x, y) in pts.iter().step_by((pts.len() / 900).max(1)) {
                        s.circle((x, y), 1.5, &format!(r#"fill="{}""#, series.color));
                    }
                } else {
                    s.polyline(&pts, &format!(r#"stroke="{}" stroke-width="1.5" stroke-dasharray="{}" stroke-linejoin="round""#, series.color, series.dash));
                }
            }
        }
        s.raw("</g>");
        if !has_data {
            s.text(
                left + plot_w / 2.0,
                cy,
                16.0,
                "middle",
                r##"fill="#999""##,
                "no data",
            );
        }
        // Legend of the panel.
        let lx = left + plot_w + 18.0;
        let mut ly = py0 + 16.0;
        for series in &panel.series {
            if series.dots {
                for j in 0..4 {
                    s.circle(
                        (lx + 4.0 + j as f64 * 7.0, ly - 4.0),
                        1.6,
                        &format!(r#"fill="{}""#, series.color),
                    );
                }
            } else {
                s.line(
                    (lx, ly - 4.0),
                    (lx + 26.0, ly - 4.0),
                    &format!(
                        r#"stroke="{}" stroke-width="2" stroke-dasharray="{}""#,
                        series.color, series.dash
                    ),
                );
            }
            s.text(lx + 34.0, ly, 12.0, "start", "", &series.name);
            ly += 20.0;
        }
    }
    let last_y = top + panels.len() as f64 * (panel_h + gap) - gap;
    s.text(
        left + plot_w / 2.0,
        last_y + 38.0,
        13.0,
        "middle",
        "",
        "time (s)",
    );
    s.finish()
}

fn markers(report: &Report) -> Vec<Marker> {
    let mut m: Vec<Marker> = report
        .plans
        .iter()
        .skip(1)
        .map(|p| Marker {
            t: p.t_s,
            label: format!("replan {}", p.plan_id),
            color: REPLAN,
        })
        .collect();
    if let Some(t) = report.goal_reached_s {
        m.push(Marker {
            t,
            label: "goal reached".into(),
            color: "#c00000",
        });
    }
    if let Some(t) = report.unknown_obstacle.first_seen_s {
        m.push(Marker {
            t,
            label: "obstacle seen".into(),
            color: UNKNOWN,
        });
    }
    m
}

fn fmt_opt(v: Option<f64>, scale: f64, prec: usize, unit: &str) -> String {
    v.map_or("-".to_string(), |v| {
        format!("{:.*} {unit}", prec, v * scale)
    })
}

/// The tracking errors over time (Fig. 14) as SVG.
pub fn tracking_svg(rec: &Recording, report: &Report) -> String {
    let t0 = report.time.t0_ns.unwrap_or(0);
    let cmds: Vec<&agv_ipc_types::WheelCommand> = rec
        .wheel_command
        .iter()
        .map(|c| &c.sample)
        .filter(|c| c.tracking() == Some(TrackingState::Tracking))
        .collect();
    let series =
        |name: &str, color: &'static str, f: &dyn Fn(&agv_ipc_types::WheelCommand) -> f64| Series {
            name: name.into(),
            color,
            dash: "none",
            dots: false,
            pts: cmds
                .iter()
                .map(|c| (rel_s(c.header.origin_ns, t0), f(c)))
                .collect(),
        };
    let panels = [
        Panel {
            title: "e1: along the heading".into(),
            unit: "e1 (mm)".into(),
            series: vec![series("e1 (SLAM feedback)", SLAM, &|c| c.e1 * 1e3)],
        },
        Panel {
            title: "e2: across the heading".into(),
            unit: "e2 (mm)".into(),
            series: vec![series("e2 (SLAM feedback)", ENCODER, &|c| c.e2 * 1e3)],
        },
        Panel {
            title: "e3: heading".into(),
            unit: "e3 (deg)".into(),
            series: vec![series("e3 (SLAM feedback)", NAV, &|c| c.e3.to_degrees())],
        },
    ];
    let t = &report.tracking;
    let subtitle = format!(
        "Backstepping controller, eq. (36), while tracking ({} commands): rms e1 {}, e2 {}, e3 {}",
        t.samples,
        fmt_opt(t.e1_rms_m, 1e3, 1, "mm"),
        fmt_opt(t.e2_rms_m, 1e3, 1, "mm"),
        fmt_opt(t.e3_rms_deg, 1.0, 2, "deg"),
    );
    time_plot(
        "Tracking errors (like Fig. 14)",
        &subtitle,
        &panels,
        &markers(report),
    )
}

/// The positioning differences to the truth over time (Fig. 15) as SVG.
pub fn positioning_svg(rec: &Recording, report: &Report) -> String {
    let t0 = report.time.t0_ns.unwrap_or(0);
    let truth = Truth::from(rec);
    let max_gap = (report.params.max_truth_gap_s.clamp(0.0, 1e6) * 1e9) as u64;
    let (drive, start) = encoder_drive(report);
    let sources = [
        ("SLAM", SLAM, "none", false, analysis::slam_track(rec)),
        (
            "encoder",
            ENCODER,
            "6 3",
            false,
            analysis::encoder_track(rec, drive, start, report.params.max_wheel_speed_rad_s),
        ),
        ("NAV200", NAV, "none", true, analysis::nav_track(rec)),
    ];
    let errs: Vec<_> = sources
        .iter()
        .map(|(name, color, dash, dots, track)| {
            (
                *name,
                *color,
                *dash,
                *dots,
                analysis::errors(track, &truth, max_gap).0,
            )
        })
        .collect();
    let panel = |title: &str, unit: &str, f: &dyn Fn(&analysis::PoseError) -> f64| Panel {
        title: title.into(),
        unit: unit.into(),
        series: errs
            .iter()
            .map(|(name, color, dash, dots, e)| Series {
                name: (*name).into(),
                color,
                dash,
                dots: *dots,
                pts: e.iter().map(|q| (rel_s(q.t_ns, t0), f(q))).collect(),
            })
            .collect(),
    };
    let panels = [
        panel("(a) difference in x: estimate - truth", "x (mm)", &|e| {
            e.dx * 1e3
        }),
        panel("(b) difference in y: estimate - truth", "y (mm)", &|e| {
            e.dy * 1e3
        }),
        panel("(c) difference in heading", "heading (deg)", &|e| {
            e.dtheta.to_degrees()
        }),
    ];
    let p = &report.positioning;
    let rms = |s: &crate::report::PositionStats| {
        format!(
            "{} / {}",
            fmt_opt(s.x_rms_m, 1e3, 0, ""),
            fmt_opt(s.y_rms_m, 1e3, 0, "mm")
        )
    };
    let subtitle = format!(
        "rms x / y: SLAM {}, encoder {}, NAV200 {} (each at its sensor time vs the interpolated truth)",
        rms(&p.slam),
        rms(&p.encoder),
        rms(&p.nav200)
    );
    time_plot(
        "Positioning differences to the ground truth (like Fig. 15)",
        &subtitle,
        &panels,
        &markers(report),
    )
}
