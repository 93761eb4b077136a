//! The plots of the synthetic run: written, well-formed enough, and with what they must show.

use agv_report::{Report, ReportParams, write_plots};

use crate::synthetic::{self, Options, R_CONFIGURED};

/// Where the tests leave their pictures (to look at them: `rsvg-convert`).
pub fn out_dir(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

#[test]
fn synthetic_run_plots() {
    let rec = synthetic::recording(Options::default());
    let world = synthetic::world();
    let params = ReportParams {
        wheel_radius_m: R_CONFIGURED,
        ..ReportParams::default()
    };
    let r = Report::compute(&rec, &world, &params);
    let dir = out_dir("agv-report-synthetic");
    write_plots(&dir, &rec, &world, &r).expect("plots");
    std::fs::write(dir.join("report.json"), r.to_json_pretty()).expect("json");
    std::fs::write(dir.join("summary.txt"), r.summary_text()).expect("text");
    let map = std::fs::read_to_string(dir.join("map.svg")).expect("map");
    let tracking = std::fs::read_to_string(dir.join("tracking.svg")).expect("tracking");
    let positioning = std::fs::read_to_string(dir.join("positioning.svg")).expect("positioning");
    for (name, s) in [
        ("map", &map),
        ("tracking", &tracking),
        ("positioning", &positioning),
    ] {
        assert!(
            s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
            "{name}"
        );
        assert!(!s.contains("NaN") && !s.contains("inf"), "{name}");
        assert_eq!(s.matches("<g").count(), s.matches("</g>").count(), "{name}");
        assert!(s.len() < 2_000_000, "{name}: {} bytes", s.len());
    }
    for want in [
        "url(#hatch)",
        "first plan",
        "replanned path",
        "SLAM (EKF) track",
        "encoder dead reckoning",
        "NAV200",
        "landmark (estimated",
        "x (m)",
        "1 m",
        "replan ",
    ] {
        assert!(map.contains(want), "map.svg lacks {want:?}");
    }
    for want in ["e1", "e2", "e3", "replan 2", "goal reached", "time (s)"] {
        assert!(tracking.contains(want), "tracking.svg lacks {want:?}");
    }
    for want in [
        "(a) difference in x",
        "(b) difference in y",
        "SLAM",
        "encoder",
        "NAV200",
    ] {
        assert!(positioning.contains(want), "positioning.svg lacks {want:?}");
    }
}
