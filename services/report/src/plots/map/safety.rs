//! The map's walkers and protective fields: each walker's true track (or, without its
//! truth, its path from the world file) with its name; the protective and warning fields
//! where the first protective stops began; and at each walker's closest approach, the
//! field in force, the vehicle's footprint, the walker's and the distance.

use agv_model::Pose2;
use agv_world::World;
use agv_world::geometry::Vec2;

use super::{View, shape_outline};
use crate::analysis::Truth;
use crate::plots::{PROTECTIVE, WALKER, WARNING};
use crate::recording::Recording;
use crate::report::Report;
use crate::svg::Svg;

/// Draws the walkers and the protective fields onto the map `s`.
pub(super) fn walkers_and_fields(
    s: &mut Svg,
    view: &View,
    rec: &Recording,
    world: &World,
    report: &Report,
    truth: &Truth,
) {
    let footprint = world.vehicle.footprint();
    let t0 = report.time.t0_ns.unwrap_or(0);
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
            draw_fields(s, &f.sample, p);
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
            draw_fields(s, f, v.pose());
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
                &shape_outline(&shape, view),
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
}
