//! The protective field: the software safety function last in the command path.
//!
//! An industrial AGV (ISO 3691-4) carries protective fields: a zone in front of the
//! vehicle, sized by its speed and braking distance, that stops it when anything is inside,
//! and a warning zone that slows it. The LMS151 is not a safety scanner, so this crate does
//! it in software on the raw scan (no grid, no plan), as Nav2's collision monitor does.
//! can-driver applies it last, just before the RPDOs of each cycle (ARCHITECTURE.md,
//! can-driver, "Protective field").
//!
//! - [`field`]: the fields as convex polygons in the vehicle frame (REP-103, x forward,
//!   origin at the axle centre), built from `[safety]` and the footprint for a [`Motion`]:
//!   the protective rectangle ahead of the footprint, `v^2 / (2 a) + latency * v + margin`
//!   long, the circle (as a polygon around it) for turning on the spot, the warning
//!   rectangle `warning_extra_m` longer.
//! - [`scan`]: one [`LaserScan`](agv_ipc_types::LaserScan) judged against them: beam `i` is
//!   the point `mount + r_i (cos, sin)(angle_min + i increment + mount yaw)`, the per-beam
//!   directions computed once per scan geometry; beams with range 0, not finite or outside
//!   the scan's valid range are ignored.
//! - [`monitor`]: the decision over time ([`Decision`]: clear, warning with a speed limit,
//!   protective stop), stale scans, the release after `release_s`, the counters, and the
//!   state as an [`agv_ipc_types::SafetyField`] sample.
//!
//! Pure: time and inputs are arguments; nothing allocates per evaluation.
//!
//! ```
//! use agv_safety::{Decision, Monitor, Motion, Params};
//! use agv_ipc_types::LaserScan;
//! use agv_model::Twist;
//!
//! let params = Params::from_config(&agv_config::Config::default());
//! let mut monitor = Monitor::new(params);
//! // 541 beams over 270 deg, one echo 0.5 m straight ahead of the scanner.
//! let mut scan = LaserScan {
//!     start_angle_rad: -135f64.to_radians(),
//!     angle_step_rad: 0.5f64.to_radians(),
//!     range_max_m: 50.0,
//!     count: 541,
//!     ..LaserScan::default()
//! };
//! scan.ranges[270] = 0.5; // 0.35 m + 0.5 m = 0.85 m ahead of the axle: 0.35 m beyond the front
//! let cruising = Motion {
//!     commanded: Twist { v: 0.3, omega: 0.0 },
//!     measured: Twist { v: 0.3, omega: 0.0 },
//!     moving: true,
//! };
//! // At 0.3 m/s the protective field reaches 0.22 m beyond the front: a warning only.
//! monitor.on_scan(0.0, 0.01, &scan, cruising);
//! assert_eq!(monitor.decision(), Decision::Warning { limit_m_s: 0.15 });
//! scan.ranges[270] = 0.3; // 0.15 m beyond the front
//! monitor.on_scan(0.04, 0.01, &scan, cruising);
//! assert_eq!(monitor.decision(), Decision::ProtectiveStop);
//! ```

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod field;
pub mod monitor;
pub mod scan;

pub use field::{Fields, Motion, Mount, Params, Point, Polygon, StopShape};
pub use monitor::{Decision, Monitor};
pub use scan::{Beam, Evaluator, Judgement};
