//! Spike landmark extraction from a laser scan (section 4.1).
//!
//! The paper's rule: a landmark is where "the range of the current beam differs by more than
//! a certain amount such as 0.5 m from the previous beam". Taken alone that also fires on
//! every wall edge and doorway, so a landmark here is a *pole-like object*: a run of beams
//!
//! - that jumps **in** (the beam before the run is farther by more than the threshold, or has
//!   no echo),
//! - stays continuous (neighbouring beams of the run differ by at most the threshold),
//! - and jumps **out** (the beam after the run is farther by more than the threshold, or has
//!   no echo),
//!
//! and that is narrow: at most [`SpikeParams::max_angular_width_rad`] and
//! [`SpikeParams::max_width_m`] wide, so walls, people-sized blobs and the like are not
//! landmarks. Runs that touch the first or last beam are incomplete and skipped, and so is a
//! run whose neighbour is *nearer* (it is partly hidden behind something, its centre
//! unknown).
//!
//! The observation is the object's centre: bearing = the middle of the run; range = the
//! nearest beam of the run (the pole's surface facing the scanner) plus
//! [`SpikeParams::pole_radius_m`] (0 by default: the range is then to the surface). It is
//! converted from the scanner's frame (eq. (7)) to range and bearing from the vehicle centre
//! with the scanner offset D of eq. (8) ([`crate::equations::sensor_to_vehicle`]). The
//! filter's R (eq. (25)) is then applied to that centre-frame observation: with D > 0 the
//! bearing noise is slightly overstated (by about (d + D) / d), which is conservative.
//!
//! Pure and allocation-free once the output vector has the capacity: the caller passes and
//! reuses it.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::ekf::Observation;
use crate::equations::sensor_to_vehicle;

/// Parameters of the extraction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpikeParams {
    /// Range jump that separates an object from its background, m (section 4.1: 0.5).
    pub jump_threshold_m: f64,
    /// Echoes at or below this range are "no echo" (the LMS151 reports 0), m.
    pub min_range_m: f64,
    /// Objects farther than this are not landmarks, m.
    pub max_range_m: f64,
    /// Widest object, as an angle: run length times the angular step, rad.
    pub max_angular_width_rad: f64,
    /// Widest object, physically: range times the angular width, m.
    pub max_width_m: f64,
    /// Fewest beams an object must span.
    pub min_beams: usize,
    /// Radius of the landmark poles, added to the surface range to reach the centre, m
    /// (0: the observation's range is to the surface).
    pub pole_radius_m: f64,
    /// D of eq. (8): the scanner sits this far ahead of the vehicle centre along x, m.
    pub sensor_offset_m: f64,
}

impl Default for SpikeParams {
    fn default() -> Self {
        Self {
            jump_threshold_m: 0.5,
            min_range_m: 0.05,
            max_range_m: 10.0,
            max_angular_width_rad: 10f64.to_radians(),
            max_width_m: 0.3,
            min_beams: 1,
            pole_radius_m: 0.0,
            sensor_offset_m: 0.0,
        }
    }
}

/// Error of [`extract_spikes`]: the scan geometry or the parameters are unusable. Nothing is
/// written to the output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpikeError {
    /// The start angle or the angular step is NaN or infinite, or the step is zero.
    BadGeometry {
        /// Angle of the first beam, rad.
        start_angle: f64,
        /// Angle between beams, rad.
        angle_step: f64,
    },
    /// A parameter is NaN, infinite or out of range.
    BadParameter {
        /// The [`SpikeParams`] field.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

impl fmt::Display for SpikeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SpikeError::BadGeometry {
                start_angle,
                angle_step,
            } => write!(
                f,
                "spike extraction: bad scan geometry (start angle {start_angle}, step {angle_step}): must be finite, step non-zero"
            ),
            SpikeError::BadParameter { name, value } => {
                write!(
                    f,
                    "spike extraction: parameter {name} out of range (got {value})"
                )
            }
        }
    }
}

impl std::error::Error for SpikeError {}

/// What [`extract_spikes`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct SpikeReport {
    /// Landmarks written to the output.
    pub landmarks: usize,
    /// Candidate objects too wide (angle or metres) or too narrow (beams).
    pub rejected_width: usize,
    /// Candidate objects beyond `max_range_m`.
    pub rejected_range: usize,
    /// Runs touching the first or last beam.
    pub rejected_edge: usize,
    /// Beams that were NaN, infinite or negative (treated as no echo).
    pub invalid_beams: usize,
}

impl SpikeParams {
    fn validate(&self) -> Result<(), SpikeError> {
        let checks = [
            (
                "jump_threshold_m",
                self.jump_threshold_m,
                self.jump_threshold_m > 0.0,
            ),
            ("min_range_m", self.min_range_m, self.min_range_m >= 0.0),
            (
                "max_range_m",
                self.max_range_m,
                self.max_range_m > self.min_range_m,
            ),
            (
                "max_angular_width_rad",
                self.max_angular_width_rad,
                self.max_angular_width_rad > 0.0,
            ),
            ("max_width_m", self.max_width_m, self.max_width_m > 0.0),
            (
                "pole_radius_m",
                self.pole_radius_m,
                self.pole_radius_m >= 0.0,
            ),
            ("sensor_offset_m", self.sensor_offset_m, true),
        ];
        for (name, value, ok) in checks {
            if !(ok && value.is_finite()) {
                return Err(SpikeError::BadParameter { name, value });
            }
        }
        Ok(())
    }
}

/// Extracts pole-like landmarks from one scan: `ranges` in m (0 or <= `min_range_m`: no
/// echo), beam i at angle `start_angle + i * angle_step` (rad, scanner frame, CCW). Clears
/// `out` and appends one [`Observation`] (range and bearing from the vehicle centre, no
/// identity) per landmark, in beam order. See the [module documentation](self).
pub fn extract_spikes(
    ranges: &[f32],
    start_angle: f64,
    angle_step: f64,
    params: &SpikeParams,
    out: &mut Vec<Observation>,
) -> Result<SpikeReport, SpikeError> {
    if !(start_angle.is_finite() && angle_step.is_finite() && angle_step != 0.0) {
        return Err(SpikeError::BadGeometry {
            start_angle,
            angle_step,
        });
    }
    params.validate()?;
    out.clear();
    let mut report = SpikeReport::default();
    // Range of beam i, None for no echo.
    let echo = |i: usize| -> Option<f64> {
        let r = f64::from(ranges[i]);
        (r.is_finite() && r > params.min_range_m).then_some(r)
    };
    report.invalid_beams = ranges
        .iter()
        .filter(|r| !r.is_finite() || **r < 0.0)
        .count();
    let thr = params.jump_threshold_m;
    let len = ranges.len();
    let mut i = 0;
    while i < len {
        let Some(first) = echo(i) else {
            i += 1;
            continue;
        };
        // Extend the continuous run [i, j].
        let (mut j, mut prev, mut nearest) = (i, first, first);
        while j + 1 < len {
            match echo(j + 1) {
                Some(r) if (r - prev).abs() <= thr => {
                    j += 1;
                    prev = r;
                    nearest = nearest.min(r);
                }
                _ => break,
            }
        }
        let (start, end) = (i, j);
        i = j + 1;
        if start == 0 || end + 1 == len {
            report.rejected_edge += 1;
            continue;
        }
        // The background on both sides must be farther (or absent): a jump in and out.
        let farther = |k: usize, edge: f64| echo(k).is_none_or(|r| r > edge + thr);
        let (r_first, r_last) = (f64::from(ranges[start]), prev);
        if !(farther(start - 1, r_first) && farther(end + 1, r_last)) {
            continue;
        }
        let beams = end - start + 1;
        let angular = beams as f64 * angle_step.abs();
        if beams < params.min_beams
            || angular > params.max_angular_width_rad
            || nearest * angular > params.max_width_m
        {
            report.rejected_width += 1;
            continue;
        }
        if nearest > params.max_range_m {
            report.rejected_range += 1;
            continue;
        }
        let beta = start_angle + angle_step * (start + end) as f64 / 2.0;
        let z = sensor_to_vehicle(nearest + params.pole_radius_m, beta, params.sensor_offset_m);
        out.push(Observation {
            range: z.x,
            bearing: z.y,
            id: None,
        });
        report.landmarks += 1;
    }
    Ok(report)
}

#[cfg(test)]
mod test {
    use super::*;
    use core::f64::consts::PI;

    const STEP: f64 = PI / 360.0; // 0.5 deg, the LMS151's resolution.
    const START: f64 = -135.0 * PI / 180.0;

    fn scan(background: f32, beams: usize) -> Vec<f32> {
        vec![background; beams]
    }

    fn run(ranges: &[f32], params: &SpikeParams) -> (Vec<Observation>, SpikeReport) {
        let mut out = Vec::new();
        let report = extract_spikes(ranges, START, STEP, params, &mut out).expect("valid");
        (out, report)
    }

    #[test]
    fn one_pole_in_front_of_a_wall() {
        let mut r = scan(5.0, 541);
        // A pole at 2 m covering beams 270..=272 (straight ahead is beam 270).
        for b in r.iter_mut().take(273).skip(269) {
            *b = 2.0;
        }
        r[269] = 5.0;
        let (out, report) = run(&r, &SpikeParams::default());
        assert_eq!(report.landmarks, 1, "{report:?}");
        assert_eq!(out.len(), 1);
        assert!((out[0].range - 2.0).abs() < 1e-6);
        // Middle of beams 270..=272 is beam 271: +0.5 deg.
        assert!((out[0].bearing - STEP).abs() < 1e-9, "{}", out[0].bearing);
        assert_eq!(out[0].id, None);
    }

    #[test]
    fn pole_radius_and_sensor_offset_move_the_observation_to_the_centres() {
        let mut r = scan(6.0, 541);
        r[270] = 2.0; // Straight ahead.
        let params = SpikeParams {
            pole_radius_m: 0.05,
            sensor_offset_m: 0.4,
            ..SpikeParams::default()
        };
        let (out, _) = run(&r, &params);
        assert_eq!(out.len(), 1);
        assert!((out[0].range - 2.45).abs() < 1e-6, "{}", out[0].range);
        assert!(out[0].bearing.abs() < 1e-9);
        // A pole 90 deg to the left at 1 m from a scanner 0.4 m ahead of the centre.
        let mut r = scan(6.0, 541);
        r[450] = 1.0;
        let (out, _) = run(
            &r,
            &SpikeParams {
                sensor_offset_m: 0.4,
                ..SpikeParams::default()
            },
        );
        assert_eq!(out.len(), 1);
        assert!((out[0].range - 0.4f64.hypot(1.0)).abs() < 1e-6);
        assert!((out[0].bearing - 1.0f64.atan2(0.4)).abs() < 1e-6);
    }

    #[test]
    fn a_wall_segment_is_not_a_landmark() {
        let mut r = scan(6.0, 541);
        // A 1 m wide box at 2 m: ~29 deg, far wider than a pole.
        for b in r.iter_mut().take(300).skip(240) {
            *b = 2.0;
        }
        let (out, report) = run(&r, &SpikeParams::default());
        assert!(out.is_empty());
        assert_eq!(report.rejected_width, 1);
    }

    #[test]
    fn an_edge_is_not_a_landmark() {
        // A step: near wall then far wall. No jump out after a narrow run: nothing.
        let mut r = scan(6.0, 541);
        for b in r.iter_mut().skip(270) {
            *b = 2.0;
        }
        let (out, report) = run(&r, &SpikeParams::default());
        assert!(out.is_empty());
        // Both runs (the far wall from beam 0, the near one to the last beam) are incomplete.
        assert_eq!(report.rejected_edge, 2, "{report:?}");
    }

    #[test]
    fn small_steps_are_not_jumps() {
        let mut r = scan(2.4, 541);
        r[270] = 2.0; // Only 0.4 m nearer than the wall.
        let (out, _) = run(&r, &SpikeParams::default());
        assert!(out.is_empty());
    }

    #[test]
    fn no_echo_background_and_invalid_beams() {
        let mut r = scan(0.0, 541); // Nothing in range.
        r[100] = 3.0;
        r[101] = 3.01;
        r[5] = f32::NAN;
        r[6] = -1.0;
        let (out, report) = run(&r, &SpikeParams::default());
        assert_eq!(out.len(), 1);
        assert!((out[0].range - 3.0).abs() < 1e-6);
        assert_eq!(report.invalid_beams, 2);
        assert!(run(&[], &SpikeParams::default()).0.is_empty());
        assert!(run(&[1.0], &SpikeParams::default()).0.is_empty());
    }

    #[test]
    fn a_partly_hidden_object_is_skipped_and_two_poles_are_found() {
        let mut r = scan(8.0, 541);
        r[200] = 1.0; // Pole A.
        r[201] = 3.0; // Object behind A's right edge: neighbour nearer, skipped.
        r[300] = 2.0; // Pole B.
        r[301] = 2.05;
        let (out, report) = run(&r, &SpikeParams::default());
        assert_eq!(report.landmarks, 2, "{report:?}");
        assert!((out[0].range - 1.0).abs() < 1e-6);
        assert!((out[1].range - 2.0).abs() < 1e-6);
        assert!((out[1].bearing - (START + 300.5 * STEP)).abs() < 1e-9);
    }

    #[test]
    fn too_far_and_bad_input() {
        let mut r = scan(0.0, 541);
        r[100] = 12.0;
        let (out, report) = run(&r, &SpikeParams::default());
        assert!(out.is_empty());
        assert_eq!(report.rejected_range, 1);
        let mut out = Vec::new();
        assert!(matches!(
            extract_spikes(&r, f64::NAN, STEP, &SpikeParams::default(), &mut out),
            Err(SpikeError::BadGeometry { .. })
        ));
        assert!(extract_spikes(&r, 0.0, 0.0, &SpikeParams::default(), &mut out).is_err());
        let bad = SpikeParams {
            jump_threshold_m: -1.0,
            ..SpikeParams::default()
        };
        let e = extract_spikes(&r, 0.0, STEP, &bad, &mut out).unwrap_err();
        assert_eq!(
            e.to_string(),
            "spike extraction: parameter jump_threshold_m out of range (got -1)"
        );
    }

    #[test]
    fn clockwise_scans_work_too() {
        let mut r = scan(5.0, 100);
        r[50] = 2.0;
        let mut out = Vec::new();
        extract_spikes(&r, 0.5, -0.01, &SpikeParams::default(), &mut out).expect("valid");
        assert_eq!(out.len(), 1);
        assert!((out[0].bearing - 0.0).abs() < 1e-9);
    }
}
