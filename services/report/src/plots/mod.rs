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
//!
//! The code: [`map_svg`] in `map` (with its legend and its walkers and protective fields in
//! submodules), the time plot both other figures are drawn on in `timeplot`, and
//! [`tracking_svg`] and [`positioning_svg`] in `figures`.

use std::io;
use std::path::Path;

use agv_model::{DiffDrive, Pose2};
use agv_world::World;

use crate::recording::Recording;
use crate::report::Report;

mod figures;
mod map;
mod timeplot;

pub use figures::{positioning_svg, tracking_svg};
pub use map::map_svg;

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
