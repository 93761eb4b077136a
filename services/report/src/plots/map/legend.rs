//! The map's legend, right of the map: one entry per kind of line, mark and area drawn
//! (the walkers', the fields' and the slippery floor's only when the run has them), and
//! the scale bar under it.

use agv_world::World;

use super::View;
use crate::plots::{
    ENCODER, FIRST_PLAN, NAV, PROTECTIVE, REPLAN, SLAM, TRUTH, UNKNOWN, WALKER, WARNING,
};
use crate::recording::Recording;
use crate::svg::Svg;

/// Draws the legend and the scale bar right of the map `view`; `plans` is the number of
/// plans drawn, `dx` the map's width in m.
pub(super) fn legend(
    s: &mut Svg,
    view: &View,
    plans: usize,
    world: &World,
    rec: &Recording,
    dx: f64,
) {
    let (left, top, scale) = (view.left, view.top, view.scale);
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
        s,
        &mut ly,
        &line_glyph(TRUTH, 1.6, "none"),
        "true track (simulator)",
    );
    entry(
        s,
        &mut ly,
        &line_glyph(SLAM, 1.8, "none"),
        "SLAM (EKF) track",
    );
    entry(
        s,
        &mut ly,
        &line_glyph(ENCODER, 1.8, "6 3"),
        "encoder dead reckoning",
    );
    entry(
        s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            for k in -2..=2 {
                s.circle((x + k as f64 * 6.0, y), 1.6, &format!(r#"fill="{NAV}""#));
            }
        },
        "NAV200 (valid fixes)",
    );
    entry(
        s,
        &mut ly,
        &line_glyph(FIRST_PLAN, 3.0, "10 6"),
        "first plan",
    );
    entry(
        s,
        &mut ly,
        &line_glyph(REPLAN, 3.0, "none"),
        "replanned path (last)",
    );
    if plans > 2 {
        entry(
            s,
            &mut ly,
            &line_glyph("#9a9a9a", 1.3, "4 4"),
            "intermediate plans",
        );
    }
    entry(
        s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.rect(x - 12.0, y - 7.0, 24.0, 14.0, r##"fill="#4d4d4d""##);
        },
        "wall",
    );
    entry(
        s,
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
        s,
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
            s,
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
        s,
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
        s,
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
        s,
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
        s,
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
        s,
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
        s,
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
        s,
        &mut ly,
        &|s: &mut Svg, x: f64, y: f64| {
            s.circle((x - 7.0, y), 6.0, r##"fill="#2ca02c""##);
            s.circle((x + 8.0, y), 6.0, r##"fill="#c00000""##);
        },
        "start, goal (arrow: heading)",
    );
    if !world.walkers.is_empty() {
        entry(
            s,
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
            s,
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
}
