//! What `agv demo` writes from a recorded run of the vehicle.
//!
//! - [`recording`]: [`Recording`], every sample of every topic in receive order with its
//!   receive time, and can-driver's command receipts.
//! - [`json`]: each sample as a JSON object.
//! - [`mcap`]: the recording as an MCAP file (the `mcap` crate, zstd-compressed chunks), with
//!   plain channels and Foxglove's own schemas for its 3-D panel.
//! - [`report`]: [`Report`], the figures of the run (goal error, positioning error of the
//!   encoders, SLAM and the NAV200 against the ground truth, tracking errors, replans, the
//!   unknown obstacle, clearance, control-chain latency, the protective field's stops and the
//!   closest approach to each walker) as `report.json` and a one-screen text next to the
//!   paper's Table 2.
//! - [`safety`]: the protective field and the walkers: stops, slowdowns, time held, closest
//!   approach per walker, the field's outline for the plots and Foxglove.
//! - [`plots`]: the map (Figs. 11-13), the tracking errors (Fig. 14) and the positioning
//!   differences (Fig. 15) as SVG.
//!
//! Everything here is pure: time and inputs are arguments, nothing reads a clock, and no
//! recording, however short, empty or inconsistent, makes any function panic (only the file
//! writers can fail, with an I/O error).
//!
//! ```
//! use agv_ipc_types::{rig::GroundTruth, Header};
//! use agv_report::mcap::{McapOptions, write_recording};
//! use agv_report::{Recording, Report, ReportParams, TopicSample, write_plots};
//! use agv_world::World;
//!
//! let world = World::paper_hall().unwrap();
//! let mut rec = Recording::new();
//! // The recorder loop: every sample it takes, with the time it took it.
//! let truth = GroundTruth {
//!     header: Header { seq: 0, stamp_ns: 1_000, origin_ns: 1_000 },
//!     x: 1.65,
//!     y: -2.0,
//!     ..GroundTruth::default()
//! };
//! rec.push(1_050, TopicSample::GroundTruth(&truth));
//! rec.push_command_receipt(900, 1_000); // can-driver's receipt of a command
//!
//! let report = Report::compute(&rec, &world, &ReportParams::default());
//! assert!(!report.goal_reached); // no goal in this recording: a note says so
//! let _json = report.to_json_pretty(); // report.json
//! println!("{}", report.summary_text());
//! let dir = std::env::temp_dir().join("agv-report-doc");
//! write_plots(&dir, &rec, &world, &report).unwrap(); // map.svg, tracking.svg, positioning.svg
//! let (mcap, _stats) = write_recording(Vec::new(), &rec, &McapOptions::default()).unwrap();
//! assert_eq!(&mcap[..8], agv_report::mcap::MAGIC);
//! # std::fs::remove_dir_all(&dir).ok();
//! ```

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub(crate) mod analysis;
pub mod foxglove;
pub mod json;
pub mod mcap;
pub mod plots;
pub mod recording;
pub mod report;
pub mod safety;
mod svg;

pub use plots::write_plots;
pub use recording::{Recording, Stamped, TopicSample};
pub use report::{Report, ReportParams};
