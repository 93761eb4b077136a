//! The parameters a world gives besides its objects: the vehicle's true geometry, the
//! floor's slip, and the emulated devices' (the LMS151 laser scanner, the NAV200, the two
//! CiA 402 wheel drives) and the integration's. Each is one table of the world file
//! (`[vehicle]`, `[slip]`, `[laser]`, `[nav200]`, `[drives]`, `[sim]`), with the defaults
//! the format's reference (the [`world`](super) module) lists.

use agv_model::{DiffDrive, Footprint};
use serde::Deserialize;

use crate::geometry::{Shape, Vec2};

/// The vehicle's true geometry.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleGeometry {
    /// Wheel radius r, m.
    pub wheel_radius_m: f64,
    /// Half track b (centre to each wheel), m.
    pub half_track_m: f64,
    /// Body length along x, m.
    pub length_m: f64,
    /// Body width along y, m.
    pub width_m: f64,
    /// Distance of the body centre behind the axle, m.
    pub axle_offset_m: f64,
}

impl Default for VehicleGeometry {
    /// The configuration's vehicle ([`agv_config::Vehicle::default`]: the paper's, Table 1).
    fn default() -> Self {
        let v = agv_config::Vehicle::default();
        Self {
            wheel_radius_m: v.wheel_radius_m,
            half_track_m: v.half_track_m,
            length_m: v.length_m,
            width_m: v.width_m,
            axle_offset_m: v.axle_offset_m,
        }
    }
}

impl VehicleGeometry {
    /// The kinematic model (agv-model).
    pub fn diff_drive(&self) -> DiffDrive {
        DiffDrive {
            wheel_radius: self.wheel_radius_m,
            half_track: self.half_track_m,
        }
    }

    /// The body's rectangle (agv-model).
    pub fn footprint(&self) -> Footprint {
        Footprint {
            length: self.length_m,
            width: self.width_m,
            axle_offset: self.axle_offset_m,
        }
    }
}

/// A slippery area of the floor.
#[derive(Debug, Clone, PartialEq)]
pub struct SlipPatch {
    /// Optional name.
    pub name: Option<String>,
    /// The area.
    pub area: Shape,
    /// Slip fraction in the area, [0, 1).
    pub slip: f64,
}

/// The floor's slip.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Slip {
    /// Slip fraction everywhere, [0, 1).
    pub global: f64,
    /// Slippery areas.
    pub patches: Vec<SlipPatch>,
}

impl Slip {
    /// The slip fraction at the point `p`: the largest of the global slip and the slips of
    /// every patch containing `p`.
    pub fn at(&self, p: Vec2) -> f64 {
        self.patches
            .iter()
            .filter(|patch| patch.area.contains(p))
            .map(|patch| patch.slip)
            .fold(self.global, f64::max)
    }
}

/// The SICK LMS151 laser scanner.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserParams {
    /// Distance D of the scanner forward of the vehicle's reference point, m (eq. 8).
    pub offset_m: f64,
    /// Standard deviation of the range noise, m.
    pub range_sigma_m: f64,
    /// Standard deviation of the intensity noise, counts.
    pub intensity_sigma: f64,
    /// No echo beyond this range, m.
    pub max_range_m: f64,
    /// Angular step between beams, deg (0.25 or 0.5).
    pub resolution_deg: f64,
    /// Scans per second, Hz (25 or 50).
    pub scan_rate_hz: f64,
}

impl Default for LaserParams {
    fn default() -> Self {
        Self {
            offset_m: 0.35,
            range_sigma_m: 0.012,
            intensity_sigma: 2.0,
            max_range_m: 50.0,
            resolution_deg: 0.5,
            scan_rate_hz: 25.0,
        }
    }
}

impl LaserParams {
    /// Field of view of the LMS151, deg.
    pub const FIELD_OF_VIEW_DEG: f64 = 270.0;
    /// Most beams a scan may have (a bound that keeps a broken parameter harmless).
    pub const MAX_BEAMS: usize = 2161;

    /// Beams per scan: 270 deg / resolution + 1 (541 at 0.5 deg), at most [`Self::MAX_BEAMS`].
    pub fn beams(&self) -> usize {
        let n = Self::FIELD_OF_VIEW_DEG / self.resolution_deg;
        if n.is_finite() && n >= 0.0 {
            ((n.round() as usize) + 1).min(Self::MAX_BEAMS)
        } else {
            1
        }
    }

    /// Angle of the first beam in the sensor frame, rad (-135 deg).
    pub fn first_angle(&self) -> f64 {
        -(Self::FIELD_OF_VIEW_DEG / 2.0).to_radians()
    }

    /// Angle of beam `i` in the sensor frame (REP-103: 0 ahead, counter-clockwise), rad.
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.first_angle() + i as f64 * self.resolution_deg.to_radians()
    }

    /// Time between two scans, s.
    pub fn scan_period_s(&self) -> f64 {
        1.0 / self.scan_rate_hz
    }

    /// Time between two beams of a scan, s: the mirror turns 360 deg per scan period.
    pub fn beam_time_increment_s(&self) -> f64 {
        self.scan_period_s() * self.resolution_deg / 360.0
    }
}

/// The SICK NAV200 reflector positioning system.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Nav200Params {
    /// Distance of the NAV200 head forward of the vehicle's reference point, m.
    pub offset_m: f64,
    /// Standard deviation of each of x and y, m.
    pub position_sigma_m: f64,
    /// Standard deviation of the heading, deg.
    pub heading_sigma_deg: f64,
    /// Reflectors nearer than this are not used, m.
    pub min_range_m: f64,
    /// Reflectors farther than this are not used, m.
    pub max_range_m: f64,
    /// Fewer visible reflectors than this: no position.
    pub min_reflectors: u32,
}

impl Default for Nav200Params {
    fn default() -> Self {
        Self {
            offset_m: 0.0,
            position_sigma_m: 0.010,
            heading_sigma_deg: 0.1,
            min_range_m: 1.2,
            max_range_m: 28.0,
            min_reflectors: 3,
        }
    }
}

/// The two wheel drives (both alike).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// Motor encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Motor revolutions per wheel revolution.
    pub gear_ratio: f64,
    /// First-order lag of the motor speed toward its target, s (0: none).
    pub time_constant_s: f64,
    /// Largest wheel acceleration, rad/s^2.
    pub accel_limit_rad_s2: f64,
    /// Targets are clamped to +- this wheel speed, rad/s.
    pub max_speed_rad_s: f64,
    /// A drive with no new target for this long sets its target to 0 on its own, s.
    pub command_timeout_s: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        Self {
            counts_per_rev: 4096,
            gear_ratio: 20.0,
            time_constant_s: 0.05,
            accel_limit_rad_s2: 10.0,
            max_speed_rad_s: 10.0,
            command_timeout_s: 0.1,
        }
    }
}

impl DriveParams {
    /// Encoder counts per wheel revolution (counts per motor revolution times gear ratio).
    pub fn counts_per_wheel_rev(&self) -> f64 {
        f64::from(self.counts_per_rev) * self.gear_ratio
    }

    /// Encoder counts per radian of wheel rotation.
    pub fn counts_per_rad(&self) -> f64 {
        self.counts_per_wheel_rev() / (2.0 * core::f64::consts::PI)
    }
}

/// Parameters of the integration.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Fine integration step of the vehicle, s.
    pub step_s: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self { step_s: 0.001 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Circle;

    #[test]
    fn slip_takes_the_largest() {
        let mut s = Slip {
            global: 0.02,
            patches: vec![],
        };
        for (slip, x) in [(0.1, 0.0), (0.3, 0.5)] {
            s.patches.push(SlipPatch {
                name: None,
                area: Shape::Circle(Circle {
                    center: Vec2::new(x, 0.0),
                    radius: 1.0,
                }),
                slip,
            });
        }
        assert_eq!(s.at(Vec2::new(-0.9, 0.0)), 0.1);
        assert_eq!(s.at(Vec2::new(0.2, 0.0)), 0.3);
        assert_eq!(s.at(Vec2::new(5.0, 0.0)), 0.02);
    }
}
