//! `tracking.svg` (like Fig. 14): the tracking errors e1, e2, e3 while tracking; and
//! `positioning.svg` (like Fig. 15): the x, y and heading differences of SLAM, the encoder
//! and the NAV200 to the truth; both with the replans, the goal and the unknown obstacle
//! marked.

use agv_ipc_types::TrackingState;

use super::timeplot::{Marker, Panel, Series, time_plot};
use super::{ENCODER, NAV, REPLAN, SLAM, UNKNOWN, encoder_drive};
use crate::analysis::{self, Truth, rel_s};
use crate::recording::Recording;
use crate::report::Report;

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
