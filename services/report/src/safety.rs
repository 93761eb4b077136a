//! The protective field and the walkers in the report: what the recorded
//! [`SafetyField`] samples say (stops, slowdowns, time held), how
//! close the vehicle came to each walker (its true footprint against the walker's true
//! footprint at the same time), and the field's outline for the plots and Foxglove.
//!
//! # Definitions
//!
//! - **`protective_stops`**, **`warning_slowdowns`**: entries into `ProtectiveStop` and into
//!   `Warning` among the recorded SafetyField samples, in receive order (can-driver publishes
//!   one on every change, so none is missed unless the recorder lost samples).
//!   `can_driver_counters` repeats can-driver's own counters of its last sample (since its
//!   start), as a cross-check.
//! - **`time_held_s`**: the time spent in `ProtectiveStop`: from each sample in that state to
//!   the next sample's `header.stamp_ns` (the last one: to the end of the recording).
//! - **`walkers[i].closest_approach_m`**: the smallest distance between the vehicle's true
//!   footprint (each GroundTruth pose) and walker `i`'s footprint (the world file's) at its
//!   true position at the same time: the WalkerTruth samples interpolated linearly at the
//!   GroundTruth's `header.stamp_ns` (gaps up to `max_truth_gap_s`); without any WalkerTruth
//!   recorded, the world's walker at the GroundTruth's `sim_time_s` ([`Walker::position`],
//!   a pure function of the simulator's time).
//! - The field's outline ([`FieldGeometry`]): the rectangles can-driver judges the scan
//!   against (agv-safety's): `field_width_m` wide, from the footprint's rear to
//!   `protective_length_m` (resp. `warning_length_m`) beyond its front, the lengths the sample
//!   carries; turning on the spot, the circle of `turning_radius_m` too. Drawn forward (the
//!   sample does not say the direction; the demo's vehicle does not reverse).

use agv_ipc_types::{FieldReason, FieldShape, FieldState, SafetyField};
use agv_model::Pose2;
use agv_world::World;
use agv_world::geometry::Vec2;
use agv_world::walker::Walker;
use serde::Serialize;

use crate::analysis::{Truth, rel_s};
use crate::recording::Recording;

/// The walkers' true positions over time, from the recorded WalkerTruth samples.
#[derive(Debug, Clone, Default)]
pub(crate) struct WalkerTrack {
    /// `header.stamp_ns`, ascending.
    t: Vec<u64>,
    /// Positions per sample, one per walker of the sample.
    at: Vec<Vec<Vec2>>,
}

impl WalkerTrack {
    pub fn from(rec: &Recording) -> Self {
        let mut v: Vec<(u64, Vec<Vec2>)> = rec
            .walker_truth
            .iter()
            .map(|s| {
                (
                    s.sample.header.stamp_ns,
                    s.sample
                        .walkers()
                        .iter()
                        .map(|w| Vec2::new(w.x, w.y))
                        .collect(),
                )
            })
            .collect();
        v.sort_by_key(|(t, _)| *t);
        v.dedup_by_key(|(t, _)| *t);
        let (t, at) = v.into_iter().unzip();
        WalkerTrack { t, at }
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Walker `i`'s position at `t_ns`, interpolated; `None` outside the span, in a gap longer
    /// than `max_gap_ns`, or when a sample around it lacks the walker or is not finite.
    pub fn position(&self, i: usize, t_ns: u64, max_gap_ns: u64) -> Option<Vec2> {
        let k = self.t.partition_point(|&t| t < t_ns);
        let p = if k < self.t.len() && self.t[k] == t_ns {
            *self.at[k].get(i)?
        } else {
            if k == 0 || k >= self.t.len() {
                return None;
            }
            let (ta, tb) = (self.t[k - 1], self.t[k]);
            if tb - ta > max_gap_ns {
                return None;
            }
            let (a, b) = (*self.at[k - 1].get(i)?, *self.at[k].get(i)?);
            let f = (t_ns - ta) as f64 / (tb - ta) as f64;
            a + (b - a) * f
        };
        p.is_finite().then_some(p)
    }

    /// Every recorded position of walker `i`, in time order (for the plots).
    pub fn track(&self, i: usize) -> Vec<Vec2> {
        self.at
            .iter()
            .filter_map(|ps| ps.get(i).copied())
            .filter(|p| p.is_finite())
            .collect()
    }
}

/// One protective stop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StopOut {
    /// When it began (the sample's `stamp_ns`), s from t0.
    pub t_s: f64,
    /// How long it was held, s (to the next sample in another state, or the end).
    pub held_s: f64,
    /// [`FieldReason`] name, or `code N`.
    pub reason: String,
    /// The closest beam's range when it began, m (scanner frame); `None` for a stop without
    /// a beam (stale scan).
    pub closest_range_m: Option<f64>,
    /// The closest beam's point when it began, vehicle frame, m.
    pub closest_point_m: Option<[f64; 2]>,
    /// The speed the field was sized for when it began, m/s.
    pub sized_speed_m_s: f64,
    /// The protective field's length beyond the footprint when it began, m.
    pub protective_length_m: f64,
    /// The true pose when it began (the truth interpolated at its stamp).
    pub pose: Option<crate::report::PoseOut>,
}

/// can-driver's own counters, from its last SafetyField sample (since its start).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CanDriverCounters {
    /// `protective_stops`.
    pub protective_stops: u32,
    /// `warning_slowdowns`.
    pub warning_slowdowns: u32,
    /// `held_s`.
    pub held_s: f64,
}

/// The closest approach of the vehicle to one walker.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WalkerOut {
    /// Index in the world's walkers.
    pub index: usize,
    /// Its name in the world file.
    pub name: Option<String>,
    /// Smallest distance between the two true footprints, m (0: they touched).
    pub closest_approach_m: Option<f64>,
    /// When, s from t0.
    pub t_s: Option<f64>,
    /// The vehicle's true pose then.
    pub vehicle: Option<crate::report::PoseOut>,
    /// The walker's true position then, m.
    pub walker_xy_m: Option<[f64; 2]>,
    /// `walker_truth` (the recorded WalkerTruth) or `world` (the world file's walker at the
    /// truth's simulated time).
    pub source: &'static str,
}

/// The protective field and the walkers (see the [module documentation](self)).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyOut {
    /// SafetyField samples recorded.
    pub samples: usize,
    /// Entries into `ProtectiveStop`.
    pub protective_stops: u32,
    /// Entries into `Warning`.
    pub warning_slowdowns: u32,
    /// Time in `ProtectiveStop`, s.
    pub time_held_s: f64,
    /// The stops, in order.
    pub stops: Vec<StopOut>,
    /// can-driver's counters of its last sample.
    pub can_driver_counters: Option<CanDriverCounters>,
    /// Closest approach to each walker of the world.
    pub walkers: Vec<WalkerOut>,
}

fn reason_name(code: u8) -> String {
    match FieldReason::from_code(code) {
        Some(r) => format!("{r:?}"),
        None => format!("code {code}"),
    }
}

/// The safety figures of `rec` in `world`; `t0` the report's time base, `notes` its notes.
pub(crate) fn compute(
    rec: &Recording,
    world: &World,
    truth: &Truth,
    walkers: &WalkerTrack,
    t0: u64,
    max_gap_ns: u64,
    notes: &mut Vec<String>,
) -> SafetyOut {
    let fields = &rec.safety_field;
    let end_ns = rec.time_span_ns().map_or(0, |(_, hi)| hi);
    let (mut stops_n, mut warnings_n, mut held) = (0u32, 0u32, 0.0f64);
    let mut stops: Vec<StopOut> = Vec::new();
    let mut prev: Option<FieldState> = None;
    for (k, s) in fields.iter().enumerate() {
        let f = &s.sample;
        // An unknown code holds, as can-driver's readers treat it.
        let state = f.state().unwrap_or(FieldState::ProtectiveStop);
        let next_ns = fields
            .get(k + 1)
            .map_or(end_ns.max(f.header.stamp_ns), |n| n.sample.header.stamp_ns);
        let dt = next_ns.saturating_sub(f.header.stamp_ns) as f64 / 1e9;
        if state == FieldState::ProtectiveStop {
            held += dt;
            if let Some(last) = stops.last_mut()
                && prev == Some(FieldState::ProtectiveStop)
            {
                last.held_s += dt;
            }
        }
        if Some(state) != prev {
            match state {
                FieldState::ProtectiveStop => {
                    stops_n += 1;
                    let beam = f.closest_beam != u32::MAX && f.closest_range_m.is_finite();
                    stops.push(StopOut {
                        t_s: rel_s(f.header.stamp_ns, t0),
                        held_s: dt,
                        reason: reason_name(f.reason),
                        closest_range_m: beam.then_some(f.closest_range_m),
                        closest_point_m: beam.then_some([f.closest_x_m, f.closest_y_m]),
                        sized_speed_m_s: f.sized_speed_m_s,
                        protective_length_m: f.protective_length_m,
                        pose: truth
                            .at(f.header.stamp_ns, max_gap_ns)
                            .map(crate::report::PoseOut::of),
                    });
                }
                FieldState::Warning => warnings_n += 1,
                FieldState::Clear => {}
            }
        }
        prev = Some(state);
    }
    if fields.is_empty() && !rec.is_empty() {
        notes.push(
            "no SafetyField recorded: protective_stops, warning_slowdowns and time_held_s are 0"
                .into(),
        );
    }
    let can_driver_counters = fields.last().map(|s| CanDriverCounters {
        protective_stops: s.sample.protective_stops,
        warning_slowdowns: s.sample.warning_slowdowns,
        held_s: s.sample.held_s,
    });

    // Closest approach per walker.
    let from_truth = !walkers.is_empty();
    if !world.walkers.is_empty() && !from_truth && !truth.is_empty() {
        notes.push(
            "no WalkerTruth recorded: the walkers' positions are the world file's at the ground truth's sim_time_s"
                .into(),
        );
    }
    let sim_time = sim_times(rec);
    let out = world
        .walkers
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let mut best: Option<(f64, u64, Pose2, Vec2)> = None;
            for (k, (&t, &pose)) in truth.t.iter().zip(&truth.pose).enumerate() {
                let at = if from_truth {
                    walkers.position(i, t, max_gap_ns)
                } else {
                    sim_time.get(k).copied().flatten().map(|s| w.position(s))
                };
                let Some(p) = at else { continue };
                let d = agv_world::clearance::footprint_distance(world, pose, &w.footprint, p);
                if d.is_finite() && best.is_none_or(|(b, ..)| d < b) {
                    best = Some((d, t, pose, p));
                }
            }
            walker_out(
                i,
                w,
                best,
                t0,
                if from_truth { "walker_truth" } else { "world" },
            )
        })
        .collect();
    SafetyOut {
        samples: fields.len(),
        protective_stops: stops_n,
        warning_slowdowns: warnings_n,
        time_held_s: held,
        stops,
        can_driver_counters,
        walkers: out,
    }
}

/// The `sim_time_s` of each truth sample in the order of [`Truth`] (sorted by stamp,
/// deduplicated, non-finite poses dropped), `None` where it is not finite.
fn sim_times(rec: &Recording) -> Vec<Option<f64>> {
    let mut v: Vec<(u64, f64)> = rec
        .ground_truth
        .iter()
        .filter(|s| s.sample.x.is_finite() && s.sample.y.is_finite() && s.sample.theta.is_finite())
        .map(|s| (s.sample.header.stamp_ns, s.sample.sim_time_s))
        .collect();
    v.sort_by_key(|(t, _)| *t);
    v.dedup_by_key(|(t, _)| *t);
    v.into_iter()
        .map(|(_, s)| s.is_finite().then_some(s))
        .collect()
}

fn walker_out(
    index: usize,
    w: &Walker,
    best: Option<(f64, u64, Pose2, Vec2)>,
    t0: u64,
    source: &'static str,
) -> WalkerOut {
    WalkerOut {
        index,
        name: w.name.clone(),
        closest_approach_m: best.map(|b| b.0),
        t_s: best.map(|b| rel_s(b.1, t0)),
        vehicle: best.map(|b| crate::report::PoseOut::of(b.2)),
        walker_xy_m: best.map(|b| [b.3.x, b.3.y]),
        source,
    }
}

/// What the field's outline is drawn from: the footprint and `[safety]` of the vehicle
/// configuration the run used. See the [module documentation](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FieldGeometry {
    /// x of the footprint's front edge, vehicle frame, m.
    pub front_m: f64,
    /// x of the footprint's rear edge, m (negative).
    pub rear_m: f64,
    /// Half the field's width, m.
    pub half_width_m: f64,
    /// Radius of the field for turning on the spot, m.
    pub turning_radius_m: f64,
}

impl Default for FieldGeometry {
    /// The paper's vehicle (100 x 60 cm, axle at the centre) with `[safety]`'s defaults.
    fn default() -> Self {
        Self::from_config(&agv_config::Config::default())
    }
}

impl FieldGeometry {
    /// From the vehicle configuration (`[vehicle]` and `[safety]`).
    pub fn from_config(c: &agv_config::Config) -> Self {
        let v = &c.vehicle;
        FieldGeometry {
            front_m: v.length_m / 2.0 - v.axle_offset_m,
            rear_m: -v.length_m / 2.0 - v.axle_offset_m,
            half_width_m: c.safety.field_width_m / 2.0,
            turning_radius_m: c.safety.turning_radius_m,
        }
    }

    /// The outlines of the fields of sample `f`, vehicle frame, m.
    pub fn outlines(&self, f: &SafetyField) -> FieldOutlines {
        let rect = |len: f64| {
            let x1 = self.front_m + if len.is_finite() { len.max(0.0) } else { 0.0 };
            let (x0, h) = (self.rear_m, self.half_width_m);
            vec![[x0, -h], [x1, -h], [x1, h], [x0, h]]
        };
        let turning = (f.shape() == Some(FieldShape::TurnOnSpot)).then(|| {
            (0..32)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 32.0;
                    [
                        self.turning_radius_m * a.cos(),
                        self.turning_radius_m * a.sin(),
                    ]
                })
                .collect()
        });
        FieldOutlines {
            protective: rect(f.protective_length_m),
            warning: rect(f.warning_length_m),
            turning,
        }
    }
}

/// The outlines of the fields of one SafetyField sample, vehicle frame, m.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldOutlines {
    /// The protective field in the direction of travel.
    pub protective: Vec<[f64; 2]>,
    /// The warning field.
    pub warning: Vec<[f64; 2]>,
    /// The protective field for turning on the spot, when applied.
    pub turning: Option<Vec<[f64; 2]>>,
}

/// `points` (vehicle frame) placed at `pose`, world frame.
pub fn to_world(points: &[[f64; 2]], pose: Pose2) -> Vec<[f64; 2]> {
    let (s, c) = pose.theta.sin_cos();
    points
        .iter()
        .map(|&[x, y]| [pose.x + c * x - s * y, pose.y + s * x + c * y])
        .collect()
}
