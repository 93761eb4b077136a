//! The payloads carried by requests and replies, in wire units (mm, mm/s, raw angle units),
//! with SI helpers. See [`crate::units`] for the conversions.

use crate::units;
use crate::wire::{Reader, Writer};

/// A payload with a fixed wire layout.
pub(crate) trait Payload: Sized {
    /// Bytes on the wire.
    const LEN: usize;
    /// Reads the payload; the caller has checked that `LEN` bytes are there.
    fn read(r: &mut Reader<'_>) -> Self;
    /// Writes the payload.
    fn write(&self, w: &mut Writer<'_>);
}

/// Layer and number of a reflector (requests `SR`, `SD`, `MR`; reply to `DR`).
///
/// Wire: layer u8, number u8 (2 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ReflectorId {
    /// Reflector layer.
    pub layer: u8,
    /// Reflector number within the layer.
    pub number: u8,
}

impl Payload for ReflectorId {
    const LEN: usize = 2;
    fn read(r: &mut Reader<'_>) -> Self {
        ReflectorId {
            layer: r.u8(),
            number: r.u8(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.u8(self.number);
    }
}

/// A reflector and its position (requests `SC`, `SI`, `DR`; replies `SR`, `SD`, `SC`, `SI`,
/// `MR`, `UR`).
///
/// Wire: layer u8, number u8, X i32 mm, Y i32 mm (10 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Reflector {
    /// Reflector layer.
    pub layer: u8,
    /// Reflector number within the layer.
    pub number: u8,
    /// X coordinate, mm.
    pub x_mm: i32,
    /// Y coordinate, mm.
    pub y_mm: i32,
}

impl Reflector {
    /// Layer and number.
    pub const fn id(&self) -> ReflectorId {
        ReflectorId {
            layer: self.layer,
            number: self.number,
        }
    }
    /// X coordinate, m.
    pub fn x_m(&self) -> f64 {
        units::mm_to_m(self.x_mm)
    }
    /// Y coordinate, m.
    pub fn y_m(&self) -> f64 {
        units::mm_to_m(self.y_mm)
    }
}

impl Payload for Reflector {
    const LEN: usize = 10;
    fn read(r: &mut Reader<'_>) -> Self {
        Reflector {
            layer: r.u8(),
            number: r.u8(),
            x_mm: r.i32(),
            y_mm: r.i32(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.u8(self.number);
        w.i32(self.x_mm);
        w.i32(self.y_mm);
    }
}

/// Parameters of `MS` (start mapping): where the scanner is and which layer to fill.
///
/// Wire: layer u8, X i32 mm, Y i32 mm, orientation i16, radius u8 (12 bytes). The unit of
/// `radius` (the reflector radius) is not given by the source; it is passed through raw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct MappingStart {
    /// Layer to map into.
    pub layer: u8,
    /// Scanner X, mm.
    pub x_mm: i32,
    /// Scanner Y, mm.
    pub y_mm: i32,
    /// Scanner orientation, raw (see [`units::orientation_to_rad`]).
    pub orientation: i16,
    /// Reflector radius, raw (unit undocumented).
    pub radius: u8,
}

impl Payload for MappingStart {
    const LEN: usize = 12;
    fn read(r: &mut Reader<'_>) -> Self {
        MappingStart {
            layer: r.u8(),
            x_mm: r.i32(),
            y_mm: r.i32(),
            orientation: r.i16(),
            radius: r.u8(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.i32(self.x_mm);
        w.i32(self.y_mm);
        w.i16(self.orientation);
        w.u8(self.radius);
    }
}

/// Parameters of `MM` / `MN` (mapping measurement, negative mapping measurement), from
/// Player's `StartMappingMeasurement`; not in the PROTOCOLS.md table.
///
/// Wire: layer u8, scans u8, X i32 mm, Y i32 mm, orientation i16, radius u8 (13 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct MappingMeasurement {
    /// Layer to map into.
    pub layer: u8,
    /// Number of scans.
    pub scans: u8,
    /// Scanner X, mm.
    pub x_mm: i32,
    /// Scanner Y, mm.
    pub y_mm: i32,
    /// Scanner orientation, raw.
    pub orientation: i16,
    /// Reflector radius, raw (unit undocumented).
    pub radius: u8,
}

impl Payload for MappingMeasurement {
    const LEN: usize = 13;
    fn read(r: &mut Reader<'_>) -> Self {
        MappingMeasurement {
            layer: r.u8(),
            scans: r.u8(),
            x_mm: r.i32(),
            y_mm: r.i32(),
            orientation: r.i16(),
            radius: r.u8(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.u8(self.scans);
        w.i32(self.x_mm);
        w.i32(self.y_mm);
        w.i16(self.orientation);
        w.u8(self.radius);
    }
}

/// Reply to `MS` / `MM` / `MN`: how many reflectors were mapped into a layer.
///
/// Wire: layer u8, count u8 (2 bytes; frame length 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct MappingResult {
    /// Layer mapped.
    pub layer: u8,
    /// Number of reflectors found.
    pub count: u8,
}

impl Payload for MappingResult {
    const LEN: usize = 2;
    fn read(r: &mut Reader<'_>) -> Self {
        MappingResult {
            layer: r.u8(),
            count: r.u8(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.u8(self.count);
    }
}

/// The position reply (`PP`, also the answer to `Pv`, `Pw`, `PV`).
///
/// Wire: X i32 mm, Y i32 mm, orientation i16, quality u8, reflectors u8 (12 bytes; frame
/// length 17).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Position {
    /// Scanner X, mm.
    pub x_mm: i32,
    /// Scanner Y, mm.
    pub y_mm: i32,
    /// Scanner orientation, raw (see [`units::orientation_to_rad`]).
    pub orientation: i16,
    /// Quality of the fix; 0xFE and 0xFF mean there is none (see [`Position::is_stall`]).
    pub quality: u8,
    /// Number of reflectors used.
    pub reflectors: u8,
}

impl Position {
    /// Quality values that mean "no valid position" (Player `sicknav200.cc` treats both
    /// as a stall).
    pub const STALL_QUALITIES: [u8; 2] = [0xFE, 0xFF];

    /// Builds a position from SI values (metres, radians), rounding and clamping as
    /// described in [`units`].
    pub fn from_si(x_m: f64, y_m: f64, heading_rad: f64, quality: u8, reflectors: u8) -> Self {
        Position {
            x_mm: units::m_to_mm(x_m),
            y_mm: units::m_to_mm(y_m),
            orientation: units::rad_to_orientation(heading_rad),
            quality,
            reflectors,
        }
    }

    /// True if the device reports no valid position (quality 0xFE or 0xFF): a stall. The
    /// coordinates must then be ignored.
    pub const fn is_stall(&self) -> bool {
        self.quality == 0xFE || self.quality == 0xFF
    }

    /// True if the position is valid (not a stall).
    pub const fn is_valid(&self) -> bool {
        !self.is_stall()
    }

    /// X, m.
    pub fn x_m(&self) -> f64 {
        units::mm_to_m(self.x_mm)
    }

    /// Y, m.
    pub fn y_m(&self) -> f64 {
        units::mm_to_m(self.y_mm)
    }

    /// Orientation, rad in (-π, π].
    pub fn heading_rad(&self) -> f64 {
        units::orientation_to_rad(self.orientation)
    }
}

impl Payload for Position {
    const LEN: usize = 12;
    fn read(r: &mut Reader<'_>) -> Self {
        Position {
            x_mm: r.i32(),
            y_mm: r.i32(),
            orientation: r.i16(),
            quality: r.u8(),
            reflectors: r.u8(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.i32(self.x_mm);
        w.i32(self.y_mm);
        w.i16(self.orientation);
        w.u8(self.quality);
        w.u8(self.reflectors);
    }
}

/// Vehicle speed sent with `Pv`.
///
/// Wire: speed X i16 mm/s, speed Y i16 mm/s (4 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Speed {
    /// Speed along X, mm/s.
    pub x_mm_s: i16,
    /// Speed along Y, mm/s.
    pub y_mm_s: i16,
}

impl Speed {
    /// From m/s, rounded and clamped to the `i16` range.
    pub fn from_si(x_m_s: f64, y_m_s: f64) -> Self {
        Speed {
            x_mm_s: units::m_s_to_mm_s(x_m_s),
            y_mm_s: units::m_s_to_mm_s(y_m_s),
        }
    }
}

impl Payload for Speed {
    const LEN: usize = 4;
    fn read(r: &mut Reader<'_>) -> Self {
        Speed {
            x_mm_s: r.i16(),
            y_mm_s: r.i16(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.i16(self.x_mm_s);
        w.i16(self.y_mm_s);
    }
}

/// Vehicle speed and angular velocity sent with `Pw` (relative) and `PV` (absolute).
///
/// Wire: speed X i16 mm/s, speed Y i16 mm/s, angular velocity i16 (6 bytes). The angular
/// unit is the orientation unit per second: Player sends `pa · 32768 / π` for `pa` in rad/s
/// (`sicknav200.cc`). Which frame `Pw` and `PV` express the speed in is not documented
/// beyond Player's names (`GetPositionSpeedVelocity`, `...Absolute`, "velocity in WRF").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Velocity {
    /// Speed along X, mm/s.
    pub x_mm_s: i16,
    /// Speed along Y, mm/s.
    pub y_mm_s: i16,
    /// Angular velocity, raw orientation units per second (see
    /// [`units::angular_to_rad_s`]).
    pub angular: i16,
}

impl Velocity {
    /// From m/s and rad/s, rounded and clamped to the `i16` range.
    pub fn from_si(x_m_s: f64, y_m_s: f64, angular_rad_s: f64) -> Self {
        Velocity {
            x_mm_s: units::m_s_to_mm_s(x_m_s),
            y_mm_s: units::m_s_to_mm_s(y_m_s),
            angular: units::rad_s_to_angular(angular_rad_s),
        }
    }
}

impl Payload for Velocity {
    const LEN: usize = 6;
    fn read(r: &mut Reader<'_>) -> Self {
        Velocity {
            x_mm_s: r.i16(),
            y_mm_s: r.i16(),
            angular: r.i16(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.i16(self.x_mm_s);
        w.i16(self.y_mm_s);
        w.i16(self.angular);
    }
}

/// Layer and a starting pose (`PM` request and its echoed reply).
///
/// Wire: layer u8, X i32 mm, Y i32 mm, orientation i16 (11 bytes; frame length 16).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct LayerPose {
    /// Layer to select.
    pub layer: u8,
    /// Scanner X, mm.
    pub x_mm: i32,
    /// Scanner Y, mm.
    pub y_mm: i32,
    /// Scanner orientation, raw.
    pub orientation: i16,
}

impl LayerPose {
    /// From metres and radians, rounded and clamped as described in [`units`].
    pub fn from_si(layer: u8, x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        LayerPose {
            layer,
            x_mm: units::m_to_mm(x_m),
            y_mm: units::m_to_mm(y_m),
            orientation: units::rad_to_orientation(heading_rad),
        }
    }
}

impl Payload for LayerPose {
    const LEN: usize = 11;
    fn read(r: &mut Reader<'_>) -> Self {
        LayerPose {
            layer: r.u8(),
            x_mm: r.i32(),
            y_mm: r.i32(),
            orientation: r.i16(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.i32(self.x_mm);
        w.i32(self.y_mm);
        w.i16(self.orientation);
    }
}

/// Action radii (`PO` request and its echoed reply): the range band in which reflectors
/// are used.
///
/// Wire: min i32 mm, max i32 mm (8 bytes; frame length 13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ActionRadii {
    /// Minimum radius, mm.
    pub min_mm: i32,
    /// Maximum radius, mm.
    pub max_mm: i32,
}

impl Payload for ActionRadii {
    const LEN: usize = 8;
    fn read(r: &mut Reader<'_>) -> Self {
        ActionRadii {
            min_mm: r.i32(),
            max_mm: r.i32(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.i32(self.min_mm);
        w.i32(self.max_mm);
    }
}

/// Reflector radius of a layer (`RS` request; `RG` reply), from Player's
/// `Get/SetReflectorRadius`; not in the PROTOCOLS.md table.
///
/// Wire: layer u8, radius u8 (2 bytes; frame length 7). Unit of `radius` undocumented.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ReflectorRadius {
    /// Layer.
    pub layer: u8,
    /// Reflector radius, raw.
    pub radius: u8,
}

impl Payload for ReflectorRadius {
    const LEN: usize = 2;
    fn read(r: &mut Reader<'_>) -> Self {
        ReflectorRadius {
            layer: r.u8(),
            radius: r.u8(),
        }
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.u8(self.layer);
        w.u8(self.radius);
    }
}

/// The `SV` reply's 3 data bytes (frame length 8), kept opaque: their meaning is not
/// documented. Player reads them as a 24-bit number and prints them as
/// `bytes[0].bytes[1].bytes[2]` (a "major.minor.patch" reading, unconfirmed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Version(pub [u8; 3]);

impl Payload for Version {
    const LEN: usize = 3;
    fn read(r: &mut Reader<'_>) -> Self {
        Version(r.array())
    }
    fn write(&self, w: &mut Writer<'_>) {
        w.bytes(&self.0);
    }
}

impl core::fmt::Display for Version {
    /// `1.2.3`, Player's reading.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let [a, b, c] = self.0;
        write!(f, "{a}.{b}.{c}")
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn test_position_stall() {
        let mut p = Position {
            quality: 0xFF,
            ..Default::default()
        };
        assert!(p.is_stall() && !p.is_valid());
        p.quality = 0xFE;
        assert!(p.is_stall());
        p.quality = 0xFD;
        assert!(p.is_valid());
        p.quality = 0;
        assert!(p.is_valid(), "quality 0 is low, not a stall");
    }

    #[test]
    fn test_position_si() {
        let p = Position::from_si(12.3456, -0.5, -PI / 2.0, 90, 5);
        assert_eq!(p.x_mm, 12346);
        assert_eq!(p.y_mm, -500);
        assert_eq!(p.orientation, -16384);
        assert_eq!(p.x_m(), 12.346);
        assert_eq!(p.heading_rad(), -PI / 2.0);
        assert_eq!(Version([1, 2, 3]).to_string(), "1.2.3");
    }
}
