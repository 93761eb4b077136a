//! Conversions between the wire units and SI.
//!
//! | wire | SI | rule |
//! |---|---|---|
//! | position `i32` mm | m | `m = mm / 1000` |
//! | speed `i16` mm/s | m/s | `m/s = mm/s / 1000` |
//! | orientation `i16` | rad | `rad = raw / 32768 · π` (Player `sicknav200.cc`), in (-π, π] |
//! | angular velocity `i16` | rad/s | same scale as orientation, per second (Player sends `pa · 32768 / π` in `Pw`/`PV`) |
//!
//! Towards the wire, values are rounded to the nearest integer (halves away from zero) and
//! **clamped** to the integer type's range rather than wrapped: 40 km becomes `i32::MAX` mm
//! and 50 m/s becomes `i16::MAX` mm/s, never a negative number. NaN becomes 0 (Rust's
//! saturating float-to-int cast); callers that can produce NaN should check before emitting.
//!
//! Orientation is the exception: it is an angle, so it is first normalised modulo 2π into
//! (-π, π] (3π/2 rad is sent as -π/2). The wire value -32768 is the heading π; there is no
//! +32768, so π is sent as -32768 and -32768 is read back as +π. Infinite angles become 0.

use core::f64::consts::PI;

const MM_PER_M: f64 = 1000.0;
const RAW_PER_HALF_TURN: f64 = 32768.0;

/// Millimetres (wire) to metres.
pub fn mm_to_m(mm: i32) -> f64 {
    f64::from(mm) / MM_PER_M
}

/// Metres to millimetres: rounded, clamped to the `i32` range, NaN to 0.
pub fn m_to_mm(m: f64) -> i32 {
    // `as` saturates at the bounds and maps NaN to 0.
    (m * MM_PER_M).round() as i32
}

/// Millimetres per second (wire) to metres per second.
pub fn mm_s_to_m_s(mm_s: i16) -> f64 {
    f64::from(mm_s) / MM_PER_M
}

/// Metres per second to millimetres per second: rounded, clamped to the `i16` range, NaN
/// to 0.
pub fn m_s_to_mm_s(m_s: f64) -> i16 {
    (m_s * MM_PER_M).round() as i16
}

/// Wire orientation to radians in (-π, π]: `raw / 32768 · π`, with -32768 read as +π.
pub fn orientation_to_rad(raw: i16) -> f64 {
    if raw == i16::MIN {
        PI
    } else {
        f64::from(raw) / RAW_PER_HALF_TURN * PI
    }
}

/// Radians to wire orientation: normalised into (-π, π], rounded; π (and anything that
/// rounds to it) is sent as -32768. Non-finite input gives 0.
pub fn rad_to_orientation(rad: f64) -> i16 {
    if !rad.is_finite() {
        return 0;
    }
    let mut r = rad.rem_euclid(2.0 * PI); // [0, 2π], 2π possible through rounding
    if r > PI {
        r -= 2.0 * PI;
    }
    let raw = (r / PI * RAW_PER_HALF_TURN).round();
    if raw >= RAW_PER_HALF_TURN {
        i16::MIN
    } else {
        raw as i16
    }
}

/// Wire angular velocity to radians per second (orientation units per second).
pub fn angular_to_rad_s(raw: i16) -> f64 {
    f64::from(raw) / RAW_PER_HALF_TURN * PI
}

/// Radians per second to wire angular velocity: rounded, clamped to the `i16` range (about
/// ±π rad/s; not normalised, a rate is not an angle), NaN to 0.
pub fn rad_s_to_angular(rad_s: f64) -> i16 {
    (rad_s / PI * RAW_PER_HALF_TURN).round() as i16
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_positions() {
        assert_eq!(mm_to_m(1500), 1.5);
        assert_eq!(mm_to_m(-1), -0.001);
        assert_eq!(m_to_mm(1.5), 1500);
        assert_eq!(m_to_mm(0.0004), 0);
        assert_eq!(m_to_mm(0.0005), 1, "halves round away from zero");
        assert_eq!(m_to_mm(-0.0005), -1);
        assert_eq!(m_to_mm(1e12), i32::MAX, "clamped, not wrapped");
        assert_eq!(m_to_mm(-1e12), i32::MIN);
        assert_eq!(m_to_mm(f64::INFINITY), i32::MAX);
        assert_eq!(m_to_mm(f64::NAN), 0);
        for mm in [i32::MIN, -123_456, -1, 0, 1, 999, i32::MAX] {
            assert_eq!(m_to_mm(mm_to_m(mm)), mm);
        }
    }

    #[test]
    fn test_speeds() {
        assert_eq!(mm_s_to_m_s(-250), -0.25);
        assert_eq!(m_s_to_mm_s(0.25), 250);
        assert_eq!(m_s_to_mm_s(50.0), i16::MAX);
        assert_eq!(m_s_to_mm_s(-50.0), i16::MIN);
        assert_eq!(m_s_to_mm_s(f64::NAN), 0);
    }

    #[test]
    fn test_orientation() {
        assert_eq!(orientation_to_rad(0), 0.0);
        assert_eq!(orientation_to_rad(16384), PI / 2.0);
        assert_eq!(orientation_to_rad(-16384), -PI / 2.0);
        assert_eq!(orientation_to_rad(i16::MIN), PI, "-32768 is +pi");
        assert!(orientation_to_rad(i16::MAX) < PI);
        assert_eq!(rad_to_orientation(PI / 2.0), 16384);
        assert_eq!(rad_to_orientation(PI), i16::MIN);
        assert_eq!(rad_to_orientation(-PI), i16::MIN);
        assert_eq!(rad_to_orientation(1.5 * PI), -16384, "normalised");
        assert_eq!(rad_to_orientation(-2.5 * PI), -16384);
        assert_eq!(rad_to_orientation(2.0 * PI), 0);
        assert_eq!(rad_to_orientation(-1e-300), 0);
        assert_eq!(rad_to_orientation(f64::NAN), 0);
        assert_eq!(rad_to_orientation(f64::NEG_INFINITY), 0);
    }

    #[test]
    fn test_orientation_round_trip_exhaustive() {
        for raw in i16::MIN..=i16::MAX {
            let rad = orientation_to_rad(raw);
            assert!(rad > -PI && rad <= PI, "{raw} -> {rad}");
            assert_eq!(rad_to_orientation(rad), raw);
        }
    }

    #[test]
    fn test_angular_velocity() {
        assert_eq!(angular_to_rad_s(16384), PI / 2.0);
        assert_eq!(rad_s_to_angular(-PI / 2.0), -16384);
        assert_eq!(rad_s_to_angular(10.0), i16::MAX, "clamped, not normalised");
        assert_eq!(rad_s_to_angular(-10.0), i16::MIN);
        for raw in [i16::MIN, -1, 0, 1, i16::MAX] {
            assert_eq!(rad_s_to_angular(angular_to_rad_s(raw)), raw);
        }
    }
}
