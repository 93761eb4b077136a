//! `map.svg` (like Figs. 11-13): [`map_svg`] draws the hall and what stands in it, the
//! plans, the tracks, the footprints, the replans, the closest approach, start and goal on
//! metric axes; `safety` adds the walkers and the protective fields, `legend` the legend
//! and the scale bar.

use agv_model::Pose2;
use agv_world::World;
use agv_world::geometry::{Aabb, Shape, Vec2};

use super::{ENCODER, FIRST_PLAN, NAV, REPLAN, SLAM, TRUTH, UNKNOWN, encoder_drive};
use crate::analysis::{self, Truth};
use crate::recording::Recording;
use crate::report::Report;
use crate::svg::{Svg, n, tick_label, ticks};

mod legend;
mod safety;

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
    safety::walkers_and_fields(&mut s, &view, rec, world, report, &truth);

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

    // Legend, and the scale bar under it.
    legend::legend(&mut s, &view, plan_paths.len(), world, rec, dx);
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
