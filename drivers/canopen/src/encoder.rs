//! Encoder counts to wheel angles, and wheel velocities to drive velocity units.
//!
//! - [`Unwrapper`] turns the drive's 32-bit position actual value (0x6064), which wraps from
//!   `i32::MAX` to `i32::MIN`, into a continuous 64-bit count.
//! - [`WheelScale`] converts counts to wheel radians and velocities between wheel rad/s and
//!   the drive's velocity unit (0x60FF target velocity, 0x606C velocity actual).
//!
//! Assumptions, to match with each drive's manual:
//! - 0x6064 is in encoder counts (increments) of the motor encoder: the drive's factor group
//!   (0x608F / 0x6091 / 0x6092) is left at 1:1. `counts_per_rev` is counts per *motor*
//!   revolution after the drive's quadrature decoding (e.g. 4 x 1024 lines = 4096).
//! - `gear_ratio` is motor revolutions per wheel revolution. A negative ratio mirrors the
//!   wheel (a left wheel mounted the other way round), so positive wheel rad/s always drives
//!   the vehicle forward.
//! - 0x60FF and 0x606C use the same unit, which is drive specific: see [`VelocityUnit`].

use core::f64::consts::TAU;
use core::fmt;

/// Continuous encoder count from successive raw 32-bit samples.
///
/// Between two samples the true motion must be less than 2^31 counts (at 4096 counts per
/// motor revolution and 10 ms per sample that is over 3 million rpm, so never in practice).
/// The first sample is taken as it is. The 64-bit count saturates instead of wrapping (after
/// 2^63 counts, which no vehicle reaches).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Unwrapper {
    last_raw: Option<i32>,
    count: i64,
}

impl Unwrapper {
    /// An unwrapper with no sample yet.
    pub const fn new() -> Self {
        Unwrapper {
            last_raw: None,
            count: 0,
        }
    }

    /// Feeds the next raw sample; returns the continuous count.
    pub fn update(&mut self, raw: i32) -> i64 {
        match self.last_raw {
            None => self.count = i64::from(raw),
            Some(last) => {
                // Two's complement difference: the shortest way from `last` to `raw`.
                let delta = i64::from(raw.wrapping_sub(last));
                self.count = self.count.saturating_add(delta);
            }
        }
        self.last_raw = Some(raw);
        self.count
    }

    /// The continuous count, `None` before the first sample.
    pub fn count(&self) -> Option<i64> {
        self.last_raw.map(|_| self.count)
    }

    /// Forgets every sample (after the drive rebooted and restarted its counter, say).
    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

/// The unit of the drive's velocity objects (0x60FF target velocity, 0x606C velocity actual).
///
/// CiA 402 leaves it drive specific (factor group, or 0x60A9 "SI unit velocity"); read the
/// drive's manual and configure it explicitly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VelocityUnit {
    /// Encoder counts per second at the motor (the CiA 402 default with a 1:1 factor
    /// group).
    CountsPerSecond,
    /// Motor revolutions per minute.
    MotorRpm,
    /// An explicit factor: drive units per wheel rad/s (sign included). For example a drive in
    /// 0.1 rpm with a 20:1 gear: 10 * 20 * 60 / (2 pi) = 1909.86.
    UnitsPerWheelRadPerSecond(f64),
}

/// An invalid [`WheelScale`] configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScaleError {
    /// Counts per motor revolution not finite or not above zero.
    CountsPerRev {
        /// The value given.
        counts_per_rev: f64,
    },
    /// Gear ratio not finite, or zero.
    GearRatio {
        /// The value given.
        gear_ratio: f64,
    },
    /// Velocity factor not finite, or zero.
    VelocityFactor {
        /// The value given.
        factor: f64,
    },
}

impl fmt::Display for ScaleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScaleError::CountsPerRev { counts_per_rev } => write!(
                f,
                "wheel scale: encoder counts per motor revolution {counts_per_rev} must be a finite number above 0"
            ),
            ScaleError::GearRatio { gear_ratio } => write!(
                f,
                "wheel scale: gear ratio {gear_ratio} (motor revolutions per wheel revolution) \
                 must be finite and not 0 (negative mirrors the wheel)"
            ),
            ScaleError::VelocityFactor { factor } => write!(
                f,
                "wheel scale: velocity factor {factor} (drive units per wheel rad/s) must be finite and not 0"
            ),
        }
    }
}

impl core::error::Error for ScaleError {}

/// Conversions between a drive's counts / velocity units and its wheel's radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelScale {
    counts_per_wheel_rad: f64,
    units_per_wheel_rad_s: f64,
}

impl WheelScale {
    /// A scale from the motor encoder's counts per revolution, the gear ratio (motor
    /// revolutions per wheel revolution; negative for a mirrored wheel) and the drive's
    /// velocity unit.
    pub fn new(
        counts_per_rev: f64,
        gear_ratio: f64,
        velocity_unit: VelocityUnit,
    ) -> Result<Self, ScaleError> {
        if !(counts_per_rev.is_finite() && counts_per_rev > 0.0) {
            return Err(ScaleError::CountsPerRev { counts_per_rev });
        }
        if !(gear_ratio.is_finite() && gear_ratio != 0.0) {
            return Err(ScaleError::GearRatio { gear_ratio });
        }
        let counts_per_wheel_rad = counts_per_rev * gear_ratio / TAU;
        let units_per_wheel_rad_s = match velocity_unit {
            VelocityUnit::CountsPerSecond => counts_per_wheel_rad,
            VelocityUnit::MotorRpm => gear_ratio * 60.0 / TAU,
            VelocityUnit::UnitsPerWheelRadPerSecond(factor) => {
                if !(factor.is_finite() && factor != 0.0) {
                    return Err(ScaleError::VelocityFactor { factor });
                }
                factor
            }
        };
        if !(counts_per_wheel_rad.is_finite() && counts_per_wheel_rad != 0.0) {
            return Err(ScaleError::CountsPerRev { counts_per_rev });
        }
        if !(units_per_wheel_rad_s.is_finite() && units_per_wheel_rad_s != 0.0) {
            return Err(ScaleError::GearRatio { gear_ratio });
        }
        Ok(WheelScale {
            counts_per_wheel_rad,
            units_per_wheel_rad_s,
        })
    }

    /// Encoder counts per wheel radian (`counts_per_rev * gear_ratio / 2 pi`).
    pub const fn counts_per_wheel_rad(&self) -> f64 {
        self.counts_per_wheel_rad
    }

    /// Drive velocity units per wheel rad/s.
    pub const fn units_per_wheel_rad_s(&self) -> f64 {
        self.units_per_wheel_rad_s
    }

    /// Wheel angle in radians of a continuous count:
    /// `count / (counts_per_rev * gear_ratio) * 2 pi`.
    pub fn wheel_rad(&self, count: i64) -> f64 {
        count as f64 / self.counts_per_wheel_rad
    }

    /// Wheel angular velocity in rad/s of a velocity actual value (0x606C).
    pub fn wheel_rad_s(&self, velocity_units: i32) -> f64 {
        f64::from(velocity_units) / self.units_per_wheel_rad_s
    }

    /// Target velocity (0x60FF) for a wheel velocity in rad/s: rounded to the nearest unit,
    /// clamped to the `i32` range (never wrapping); NaN gives 0 (stop).
    pub fn target_velocity(&self, wheel_rad_s: f64) -> i32 {
        self.target_velocity_checked(wheel_rad_s).0
    }

    /// The drive's acceleration value (0x6083 / 0x6084 / 0x6085) for a wheel angular
    /// acceleration in rad/s^2, taking the acceleration unit to be the velocity unit per
    /// second (the CiA 402 default with the factor group at 1:1: counts/s^2 for
    /// [`VelocityUnit::CountsPerSecond`], motor rpm/s for [`VelocityUnit::MotorRpm`], the
    /// factor per second for [`VelocityUnit::UnitsPerWheelRadPerSecond`]). Rounded to the
    /// nearest unit; `None` when the acceleration is not finite, not above 0, rounds to 0 or
    /// does not fit UNSIGNED32 (a drive cannot be told such a ramp).
    pub fn acceleration_units(&self, wheel_rad_s2: f64) -> Option<u32> {
        if !(wheel_rad_s2.is_finite() && wheel_rad_s2 > 0.0) {
            return None;
        }
        let units = (wheel_rad_s2 * self.units_per_wheel_rad_s.abs()).round();
        if units >= 1.0 && units <= f64::from(u32::MAX) {
            Some(units as u32)
        } else {
            None
        }
    }

    /// The wheel angular acceleration, rad/s^2, of a drive acceleration value (the inverse
    /// of [`WheelScale::acceleration_units`]).
    pub fn wheel_rad_s2(&self, acceleration_units: u32) -> f64 {
        f64::from(acceleration_units) / self.units_per_wheel_rad_s.abs()
    }

    /// Like [`WheelScale::target_velocity`], and `true` if the value had to be clamped (or
    /// was NaN), so the caller can count or report it.
    pub fn target_velocity_checked(&self, wheel_rad_s: f64) -> (i32, bool) {
        let units = (wheel_rad_s * self.units_per_wheel_rad_s).round();
        if units.is_nan() {
            (0, true)
        } else if units > f64::from(i32::MAX) {
            (i32::MAX, true)
        } else if units < f64::from(i32::MIN) {
            (i32::MIN, true)
        } else {
            // In range and integral: exact.
            (units as i32, false)
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_unwrap_simple() {
        let mut u = Unwrapper::new();
        assert_eq!(u.count(), None);
        assert_eq!(u.update(100), 100);
        assert_eq!(u.update(150), 150);
        assert_eq!(u.update(-50), -50);
        assert_eq!(u.count(), Some(-50));
        u.reset();
        assert_eq!(u.update(7), 7);
    }

    #[test]
    fn test_unwrap_positive_overflow() {
        let mut u = Unwrapper::new();
        u.update(i32::MAX - 10);
        // +20 counts crosses i32::MAX.
        let c = u.update(i32::MIN + 9);
        assert_eq!(c, i64::from(i32::MAX) + 10);
        let c = u.update(i32::MIN + 1000);
        assert_eq!(c, i64::from(i32::MAX) + 1001);
    }

    #[test]
    fn test_unwrap_negative_overflow() {
        let mut u = Unwrapper::new();
        u.update(i32::MIN + 5);
        let c = u.update(i32::MAX - 4);
        assert_eq!(c, i64::from(i32::MIN) - 5);
    }

    #[test]
    fn test_unwrap_many_turns() {
        // Ten full turns of the 32-bit counter forward, then twenty back, in steps of 2^28.
        let mut u = Unwrapper::new();
        let step: i64 = 1 << 28;
        let mut truth: i64 = 0;
        u.update(0);
        for _ in 0..(10 * 16) {
            truth += step;
            assert_eq!(u.update(truth as i32), truth);
        }
        assert_eq!(truth, 10 * (1i64 << 32));
        for _ in 0..(20 * 16) {
            truth -= step;
            assert_eq!(u.update(truth as i32), truth);
        }
        assert_eq!(truth, -10 * (1i64 << 32));
    }

    #[test]
    fn test_scale_position() {
        // 4096 counts per motor rev, 20:1 gear: 81920 counts per wheel rev.
        let s = WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond).unwrap();
        assert!((s.wheel_rad(81920) - TAU).abs() < 1e-12);
        assert!((s.wheel_rad(-40960) + TAU / 2.0).abs() < 1e-12);
        assert!(
            (s.wheel_rad(i64::from(i32::MAX) + 1) - (1u64 << 31) as f64 / 81920.0 * TAU).abs()
                < 1e-6
        );
        let mirrored = WheelScale::new(4096.0, -20.0, VelocityUnit::CountsPerSecond).unwrap();
        assert!((mirrored.wheel_rad(81920) + TAU).abs() < 1e-12);
    }

    #[test]
    fn test_scale_velocity_units() {
        // 1 wheel rev/s = 2 pi rad/s.
        let cps = WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond).unwrap();
        assert_eq!(cps.target_velocity(TAU), 81920);
        assert_eq!(cps.target_velocity(-TAU), -81920);
        assert!((cps.wheel_rad_s(81920) - TAU).abs() < 1e-12);
        let rpm = WheelScale::new(4096.0, 20.0, VelocityUnit::MotorRpm).unwrap();
        // 1 wheel rev/s = 20 motor rev/s = 1200 motor rpm.
        assert_eq!(rpm.target_velocity(TAU), 1200);
        assert!((rpm.wheel_rad_s(1200) - TAU).abs() < 1e-12);
        let f =
            WheelScale::new(4096.0, 20.0, VelocityUnit::UnitsPerWheelRadPerSecond(100.0)).unwrap();
        assert_eq!(f.target_velocity(1.234), 123);
        assert_eq!(f.target_velocity(1.235), 124);
        assert_eq!(f.target_velocity(-1.235), -124);
    }

    #[test]
    fn test_target_velocity_never_wraps() {
        let s = WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond).unwrap();
        assert_eq!(s.target_velocity_checked(1e12), (i32::MAX, true));
        assert_eq!(s.target_velocity_checked(-1e12), (i32::MIN, true));
        assert_eq!(s.target_velocity_checked(f64::INFINITY), (i32::MAX, true));
        assert_eq!(
            s.target_velocity_checked(f64::NEG_INFINITY),
            (i32::MIN, true)
        );
        assert_eq!(s.target_velocity_checked(f64::NAN), (0, true));
        assert_eq!(s.target_velocity_checked(0.0), (0, false));
    }

    // The paper's vehicle: 4096 counts x 20:1 = 81920 counts per wheel revolution, so
    // 8 rad/s^2 at the wheel is 8 x 81920 / 2 pi = 104303.6 counts/s^2, and a mirrored wheel
    // (negative gear) gets the same positive ramp. In motor rpm/s: 8 x 20 x 60 / 2 pi.
    #[test]
    fn test_acceleration_units() {
        use VelocityUnit::*;
        let s = WheelScale::new(4096.0, 20.0, CountsPerSecond).unwrap();
        assert_eq!(s.acceleration_units(8.0), Some(104_304));
        let mirrored = WheelScale::new(4096.0, -20.0, CountsPerSecond).unwrap();
        assert_eq!(mirrored.acceleration_units(8.0), Some(104_304));
        assert!((s.wheel_rad_s2(104_304) - 8.0).abs() < 1e-4);
        let rpm = WheelScale::new(4096.0, 20.0, MotorRpm).unwrap();
        assert_eq!(rpm.acceleration_units(8.0), Some(1528)); // 1527.9 rpm/s
        let own = WheelScale::new(4096.0, 20.0, UnitsPerWheelRadPerSecond(-1909.86)).unwrap();
        assert_eq!(own.acceleration_units(1.0), Some(1910));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-9, 1e12] {
            assert_eq!(s.acceleration_units(bad), None, "{bad}");
        }
    }

    #[test]
    fn test_scale_validation() {
        use VelocityUnit::*;
        assert!(WheelScale::new(0.0, 1.0, CountsPerSecond).is_err());
        assert!(WheelScale::new(-1.0, 1.0, CountsPerSecond).is_err());
        assert!(WheelScale::new(f64::NAN, 1.0, CountsPerSecond).is_err());
        assert!(WheelScale::new(4096.0, 0.0, CountsPerSecond).is_err());
        assert!(WheelScale::new(4096.0, f64::INFINITY, CountsPerSecond).is_err());
        assert!(WheelScale::new(4096.0, 1.0, UnitsPerWheelRadPerSecond(0.0)).is_err());
        assert!(WheelScale::new(4096.0, 1.0, UnitsPerWheelRadPerSecond(f64::NAN)).is_err());
        assert!(WheelScale::new(f64::MAX, f64::MAX, CountsPerSecond).is_err());
        assert!(WheelScale::new(f64::MIN_POSITIVE, 1e-300, CountsPerSecond).is_err());
        assert_eq!(
            WheelScale::new(4096.0, 0.0, MotorRpm)
                .unwrap_err()
                .to_string(),
            "wheel scale: gear ratio 0 (motor revolutions per wheel revolution) \
             must be finite and not 0 (negative mirrors the wheel)"
        );
    }
}
