//! `[safety]`: the protective field, can-driver's software safety function on the raw scan.
//!
//! The fields are in the vehicle frame (REP-103: x forward, y left, origin at the axle
//! centre), built from these values and `[vehicle]`'s footprint:
//!
//! - the protective field: a rectangle `field_width_m` wide ahead of the footprint in the
//!   direction of travel (behind it when reversing), its length beyond the footprint
//!   `v^2 / (2 deceleration_m_s2) + latency_s * v + margin_m` for the speed v (the larger
//!   of the commanded and the measured one): the braking distance, the distance covered
//!   while the loop reacts, and a margin. A valid beam inside it is a protective stop.
//! - turning on the spot (forward speed below `turn_speed_m_s`, turn rate above
//!   `turn_rate_rad_s`): a circle of `turning_radius_m` around the axle centre as well.
//! - the warning field: the protective rectangle lengthened by `warning_extra_m`; a valid
//!   beam inside it limits the forward speed to `warning_speed_m_s`.
//!
//! No scan for `max_scan_age_s` while the vehicle moves (or is commanded to) is a protective
//! stop too. A stop (and a warning) is released only after the fields have been clear on
//! fresh scans for `release_s`; a stop's release is judged on the protective field sized for
//! at least `warning_speed_m_s`, the speed the vehicle may resume at.

use serde::{Deserialize, Serialize};

use crate::Vehicle;

/// The protective field's configuration (`[safety]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// Apply the protective field (default true). False only for a bench without a
    /// scanner: can-driver then lets every command through and publishes nothing.
    pub enabled: bool,
    /// Deceleration the braking distance is computed for, m/s^2 (default 0.5). It must not
    /// exceed what the drives achieve (`vehicle.max_wheel_accel_rad_s2` times the wheel
    /// radius, 0.72 m/s^2 on the paper's vehicle) nor the drives' own profile deceleration
    /// (0x6084), which does the ramp of a protective stop.
    pub deceleration_m_s2: f64,
    /// Reaction time of the loop, s (default 0.1): the scan's age when it is judged (up to
    /// one 40 ms scan period at 25 Hz plus the transfer), one control period, and the
    /// drive's response; the field grows by this times the speed.
    pub latency_s: f64,
    /// Length of the protective field beyond the footprint at standstill, m (default 0.1),
    /// added to the braking distance at every speed.
    pub margin_m: f64,
    /// Width of the protective and warning fields, m (default 0.8: the vehicle's 0.6 m plus
    /// 0.1 m each side). At least `vehicle.width_m`.
    pub field_width_m: f64,
    /// The warning field reaches this much farther than the protective field, m
    /// (default 0.5).
    pub warning_extra_m: f64,
    /// Forward-speed limit while a beam is in the warning field, m/s (default 0.15).
    pub warning_speed_m_s: f64,
    /// Radius of the field for turning on the spot, around the axle centre, m (default 0.7;
    /// at least the footprint's circumradius, 0.58 m on the paper's vehicle).
    pub turning_radius_m: f64,
    /// Below this forward speed a turning vehicle turns on the spot, m/s (default 0.05).
    pub turn_speed_m_s: f64,
    /// Above this turn rate a slow vehicle turns on the spot, rad/s (default 0.1).
    pub turn_rate_rad_s: f64,
    /// A scan older than this is stale; stale while moving is a protective stop, s
    /// (default 0.2: five scan periods at 25 Hz).
    pub max_scan_age_s: f64,
    /// A stop or warning is released after the fields were clear for this long, s
    /// (default 0.5).
    pub release_s: f64,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            enabled: true,
            deceleration_m_s2: 0.5,
            latency_s: 0.1,
            margin_m: 0.1,
            field_width_m: 0.8,
            warning_extra_m: 0.5,
            warning_speed_m_s: 0.15,
            turning_radius_m: 0.7,
            turn_speed_m_s: 0.05,
            turn_rate_rad_s: 0.1,
            max_scan_age_s: 0.2,
            release_s: 0.5,
        }
    }
}

impl Safety {
    /// Length of the protective field beyond the footprint at speed `v_m_s`, m: braking
    /// distance plus the distance covered during the latency plus the margin.
    pub fn protective_length_m(&self, v_m_s: f64) -> f64 {
        let v = v_m_s.abs();
        v * v / (2.0 * self.deceleration_m_s2) + self.latency_s * v + self.margin_m
    }
}

/// Checks `[safety]` against itself and `[vehicle]`; the error is the dotted key and what is
/// wrong.
pub(crate) fn validate(s: &Safety, v: &Vehicle) -> Result<(), (String, String)> {
    let err = |k: &str, m: String| Err((format!("safety.{k}"), m));
    let positive = |k: &str, x: f64| {
        if x.is_finite() && x > 0.0 {
            Ok(())
        } else {
            err(k, format!("must be > 0 (got {x})"))
        }
    };
    let non_negative = |k: &str, x: f64| {
        if x.is_finite() && x >= 0.0 {
            Ok(())
        } else {
            err(k, format!("must be >= 0 (got {x})"))
        }
    };
    positive("deceleration_m_s2", s.deceleration_m_s2)?;
    let achievable = v.max_wheel_accel_rad_s2 * v.wheel_radius_m;
    if s.deceleration_m_s2 > achievable {
        return err(
            "deceleration_m_s2",
            format!(
                "{} m/s^2 is more than the drives achieve (vehicle.max_wheel_accel_rad_s2 x \
                 vehicle.wheel_radius_m = {achievable} m/s^2): the field would be too short",
                s.deceleration_m_s2
            ),
        );
    }
    non_negative("latency_s", s.latency_s)?;
    positive("margin_m", s.margin_m)?;
    positive("field_width_m", s.field_width_m)?;
    if s.field_width_m < v.width_m {
        return err(
            "field_width_m",
            format!(
                "must be at least the vehicle's width vehicle.width_m = {} m (got {})",
                v.width_m, s.field_width_m
            ),
        );
    }
    non_negative("warning_extra_m", s.warning_extra_m)?;
    positive("warning_speed_m_s", s.warning_speed_m_s)?;
    positive("turning_radius_m", s.turning_radius_m)?;
    let front = v.length_m / 2.0 - v.axle_offset_m;
    let back = v.length_m / 2.0 + v.axle_offset_m;
    let circumradius = front.abs().max(back.abs()).hypot(v.width_m / 2.0);
    if s.turning_radius_m < circumradius {
        return err(
            "turning_radius_m",
            format!(
                "must contain the footprint turning on the spot: at least its circumradius \
                 {circumradius:.3} m (got {})",
                s.turning_radius_m
            ),
        );
    }
    non_negative("turn_speed_m_s", s.turn_speed_m_s)?;
    non_negative("turn_rate_rad_s", s.turn_rate_rad_s)?;
    positive("max_scan_age_s", s.max_scan_age_s)?;
    non_negative("release_s", s.release_s)?;
    Ok(())
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_defaults_are_valid_for_the_papers_vehicle() {
        assert_eq!(validate(&Safety::default(), &Vehicle::default()), Ok(()));
    }

    #[test]
    fn the_field_grows_with_the_braking_distance() {
        let s = Safety::default();
        assert!((s.protective_length_m(0.0) - 0.1).abs() < 1e-12);
        // 0.3 m/s: 0.09 m braking at 0.5 m/s^2, 0.03 m of latency, 0.1 m margin.
        assert!((s.protective_length_m(0.3) - 0.22).abs() < 1e-12);
        assert_eq!(s.protective_length_m(-0.3), s.protective_length_m(0.3));
    }

    #[test]
    fn errors_name_the_key() {
        let v = Vehicle::default();
        let bad = |f: fn(&mut Safety)| {
            let mut s = Safety::default();
            f(&mut s);
            validate(&s, &v).unwrap_err().0
        };
        assert_eq!(
            bad(|s| s.deceleration_m_s2 = 0.0),
            "safety.deceleration_m_s2"
        );
        assert_eq!(
            bad(|s| s.deceleration_m_s2 = 2.0),
            "safety.deceleration_m_s2"
        );
        assert_eq!(bad(|s| s.field_width_m = 0.5), "safety.field_width_m");
        assert_eq!(bad(|s| s.turning_radius_m = 0.5), "safety.turning_radius_m");
        assert_eq!(
            bad(|s| s.max_scan_age_s = f64::NAN),
            "safety.max_scan_age_s"
        );
        assert_eq!(bad(|s| s.release_s = -1.0), "safety.release_s");
        assert_eq!(bad(|s| s.latency_s = -0.1), "safety.latency_s");
    }
}
