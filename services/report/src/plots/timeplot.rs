//! The time plot `tracking.svg` and `positioning.svg` are drawn on: panels stacked over one
//! time axis, each with its curves ([`Series`]), vertical markers across all of them
//! ([`Marker`]), and the thinning of dense series for drawing ([`thin_series`]).

use crate::svg::{Svg, esc, n, tick_label, ticks};

/// One curve of a time plot.
pub(super) struct Series {
    pub(super) name: String,
    pub(super) color: &'static str,
    pub(super) dash: &'static str,
    pub(super) dots: bool,
    pub(super) pts: Vec<(f64, f64)>,
}

/// One panel of a time plot.
pub(super) struct Panel {
    pub(super) title: String,
    pub(super) unit: String,
    pub(super) series: Vec<Series>,
}

/// A vertical marker across all panels.
pub(super) struct Marker {
    pub(super) t: f64,
    pub(super) label: String,
    pub(super) color: &'static str,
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

pub(super) fn time_plot(
    title: &str,
    subtitle: &str,
    panels: &[Panel],
    markers: &[Marker],
) -> String {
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
