//! `LMDscandata`: one scan (see [`ScanData`] for the layout).

use crate::codec::{Reader, Style, Writer, is_name_byte};
use crate::{EmitError, ParseError};

/// Fixed-width printable ASCII text without spaces (channel names, event types).
///
/// Always holds bytes in 0x21..=0x7E, so it can be written in CoLa-A as one token.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ident<const N: usize>([u8; N]);

/// The 5-character name of a scan channel.
pub type ChannelName = Ident<5>;

impl<const N: usize> Ident<N> {
    /// `None` unless every byte is printable ASCII other than space (0x21..=0x7E).
    pub fn new(bytes: [u8; N]) -> Option<Ident<N>> {
        bytes
            .iter()
            .all(|&b| is_name_byte(b))
            .then_some(Ident(bytes))
    }

    /// The bytes.
    pub fn as_bytes(&self) -> &[u8; N] {
        &self.0
    }

    /// The text (always valid: the bytes are ASCII).
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(&self.0).unwrap_or("")
    }

    pub(crate) fn from_parsed(bytes: [u8; N]) -> Ident<N> {
        debug_assert!(bytes.iter().all(|&b| is_name_byte(b)));
        Ident(bytes)
    }
}

impl Ident<5> {
    /// First-echo radial distance.
    pub const DIST1: ChannelName = Ident(*b"DIST1");
    /// Second-echo radial distance.
    pub const DIST2: ChannelName = Ident(*b"DIST2");
    /// First-echo remission.
    pub const RSSI1: ChannelName = Ident(*b"RSSI1");
    /// Second-echo remission.
    pub const RSSI2: ChannelName = Ident(*b"RSSI2");

    /// Whether this is a distance channel (`DIST…`).
    pub fn is_distance(&self) -> bool {
        self.0.starts_with(b"DIST")
    }
}

impl Ident<4> {
    /// `FDIN`, the fast-digital-input event type.
    pub const FDIN: Ident<4> = Ident(*b"FDIN");
}

impl<const N: usize> core::fmt::Debug for Ident<N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl<const N: usize> core::fmt::Display for Ident<N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One encoder record of a scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Encoder {
    /// Position in ticks (u32).
    pub position: u32,
    /// Speed in ticks/mm (u16).
    pub speed: u16,
}

/// One measurement channel: `T` is `u16` for 16-bit channels, `u8` for 8-bit channels.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel<T> {
    /// Content, e.g. `DIST1` or `RSSI1`.
    pub name: ChannelName,
    /// Scale factor (f32; `3F800000` = 1.0, `40000000` = 2.0).
    pub scale: f32,
    /// Scale offset (f32).
    pub offset: f32,
    /// Angle of the first value in 1/10000° (i32; −450000 = −45°).
    pub start_angle: i32,
    /// Angle between two values in 1/10000° (u16; 5000 = 0.5°).
    pub step: u16,
    /// The values; at most 65535 (u16 count on the wire).
    pub values: Vec<T>,
}

impl<T: Copy + Into<f64>> Channel<T> {
    /// Angle of value `i` in degrees: `(start_angle + i·step) / 10000` (SICK's frame; clearpath's
    /// ROS angle is this minus 90°). Defined for any `i`, also past the end.
    pub fn angle_deg(&self, i: usize) -> f64 {
        (f64::from(self.start_angle) + i as f64 * f64::from(self.step)) / 10_000.0
    }

    /// Value `i` scaled: `value · scale + offset`; `None` past the end.
    pub fn scaled(&self, i: usize) -> Option<f64> {
        let v: f64 = (*self.values.get(i)?).into();
        Some(v * f64::from(self.scale) + f64::from(self.offset))
    }

    /// Value `i` of a distance channel in metres: `(value · scale + offset) / 1000` (the
    /// scaled value is in mm). `None` past the end or if this is not a `DIST` channel.
    ///
    /// The offset is taken in mm, as the scaled value. sick_scan_xd instead adds the offset
    /// after converting to metres; the LMS1xx sends offset 0, where both agree.
    pub fn distance_m(&self, i: usize) -> Option<f64> {
        if !self.name.is_distance() {
            return None;
        }
        Some(self.scaled(i)? / 1000.0)
    }
}

/// The position block (flag 1).
///
/// Layout (6 × f32, 2 × u8) from sick_scan_xd `sick_generic_radar.cpp`
/// (`splitBinaryRadarDatagramToFields`) and the LMS4000 operating instructions; the LMS500
/// operating instructions (2010) list only the first seven fields. Not in the capture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Position {
    /// X coordinate of the scanner (f32).
    pub x: f32,
    /// Y coordinate (f32).
    pub y: f32,
    /// Z coordinate (f32).
    pub z: f32,
    /// Rotation about X (f32).
    pub x_rotation: f32,
    /// Rotation about Y (f32).
    pub y_rotation: f32,
    /// Rotation about Z (f32).
    pub z_rotation: f32,
    /// Rotation type (u8): 0 none, 1 pitch, 2 roll, 3 free.
    pub rotation_type: u8,
    /// "Transmits the name of device" byte (u8) that follows in the LMS4000 manual.
    pub name_flag: u8,
}

/// The time block (flag 1): u16 year, u8 month, day, hour, minute, second, u32 µs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScanTime {
    /// Year.
    pub year: u16,
    /// Month, 1..=12.
    pub month: u8,
    /// Day of month, 1..=31.
    pub day: u8,
    /// Hour, 0..=23.
    pub hour: u8,
    /// Minute, 0..=59.
    pub minute: u8,
    /// Second, 0..=59.
    pub second: u8,
    /// Microseconds, 0..=999999 (u32).
    pub microsecond: u32,
}

/// The event block (flag 1), from the LMS500 operating instructions and sick_scan_xd
/// `sick_generic_radar.cpp`: 4-character type, u32 encoder position, u32 time, i32 angle. Not in
/// the capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Event {
    /// Event type, `FDIN` (fast digital input).
    pub kind: Ident<4>,
    /// Encoder position at the event, ticks (u32).
    pub encoder_position: u32,
    /// Time of the event in µs since power-up (u32).
    pub time_us: u32,
    /// Angle at the event in 1/10000° (i32).
    pub angle: i32,
}

/// One scan: the parameters of `sRA LMDscandata` (reply to a poll) and `sSN LMDscandata`
/// (stream event).
///
/// Layout, in order; CoLa-B offsets counted from the first `02` of the frame when there are no
/// encoders (the payload starts at 8, and `"sSN LMDscandata "` is 16 bytes, so the first field is
/// at frame offset 24). In CoLa-A every field is one token (bare hex) except `device_status`,
/// `inputs` and `outputs`, which are two tokens each, and `f32`s, which are their IEEE-754 bits
/// as 8 hex digits.
///
/// | frame offset | CoLa-B type | field |
/// |---|---|---|
/// | 24 | u16 | [`version`](ScanData::version) |
/// | 26 | u16 | [`device_number`](ScanData::device_number) |
/// | 28 | u32 | [`serial_number`](ScanData::serial_number) |
/// | 32 | 2 × u8 | [`device_status`](ScanData::device_status) |
/// | 34 | u16 | [`telegram_counter`](ScanData::telegram_counter) |
/// | 36 | u16 | [`scan_counter`](ScanData::scan_counter) |
/// | 38 | u32 | [`time_since_startup_us`](ScanData::time_since_startup_us) |
/// | 42 | u32 | [`time_of_transmission_us`](ScanData::time_of_transmission_us) |
/// | 46 | 2 × u8 | [`inputs`](ScanData::inputs) |
/// | 48 | 2 × u8 | [`outputs`](ScanData::outputs) |
/// | 50 | u16 | [`reserved`](ScanData::reserved) |
/// | 52 | u32 | [`scan_frequency`](ScanData::scan_frequency) |
/// | 56 | u32 | [`measurement_frequency`](ScanData::measurement_frequency) |
/// | 60 | u16 | number of encoders k, then k × (u32 position, u16 speed) |
/// | 62 + 6k | u16 | number of 16-bit channels, then each [`Channel`] with u16 values |
/// | next | u16 | number of 8-bit channels, then each [`Channel`] with u8 values |
/// | next | u16 flag | position block ([`Position`]) if 1 |
/// | next | u16 flag | device name (u16 length + bytes) if 1 |
/// | next | u16 flag | comment (u16 length + bytes) if 1 |
/// | next | u16 flag | time block ([`ScanTime`]) if 1 |
/// | next | u16 flag | event block ([`Event`]) if 1 |
///
/// A channel is: 5-character name (`DIST1`, `DIST2`, `RSSI1`, `RSSI2`, …), f32 scale, f32
/// offset, i32 start angle (1/10000°), u16 angular step (1/10000°), u16 count, count values.
///
/// The header, encoder and channel layouts are verified against sick_scan_xd's
/// `sick_lmd_scandata_parser.cpp` and the capture of PROTOCOLS.md. The tail blocks with data
/// (flag = 1) are not in the capture and were read from documentation only; see each type.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanData {
    /// Telegram version, 1.
    pub version: u16,
    /// Device number (set with SOPAS).
    pub device_number: u16,
    /// Serial number.
    pub serial_number: u32,
    /// Device status, two bytes (`0 0` ok).
    pub device_status: [u8; 2],
    /// Telegrams finished and given to the interface.
    pub telegram_counter: u16,
    /// Scans made.
    pub scan_counter: u16,
    /// µs since power-up at the start of the scan.
    pub time_since_startup_us: u32,
    /// µs since power-up when the scan was handed to the interface.
    pub time_of_transmission_us: u32,
    /// Digital inputs, two bytes (low byte = input 1).
    pub inputs: [u8; 2],
    /// Digital outputs, two bytes (low byte = output 1).
    pub outputs: [u8; 2],
    /// Reserved (the layer angle on multi-layer devices; 0 on the LMS1xx).
    pub reserved: u16,
    /// Scan frequency in 1/100 Hz (5000 = 50 Hz).
    pub scan_frequency: u32,
    /// Measurement frequency in units of 100 Hz (360 = 36 kHz).
    pub measurement_frequency: u32,
    /// Encoder records (usually none).
    pub encoders: Vec<Encoder>,
    /// 16-bit channels.
    pub channels16: Vec<Channel<u16>>,
    /// 8-bit channels.
    pub channels8: Vec<Channel<u8>>,
    /// Position block, if the flag is 1.
    pub position: Option<Position>,
    /// Device name, if the flag is 1 (u16 length + bytes; the LMS4000 manual documents a u8
    /// length instead; untested).
    pub device_name: Option<Vec<u8>>,
    /// Comment, if the flag is 1 (same encoding as the device name; untested).
    pub comment: Option<Vec<u8>>,
    /// Time block, if the flag is 1.
    pub time: Option<ScanTime>,
    /// Event block, if the flag is 1.
    pub event: Option<Event>,
}

fn count16(field: &'static str, len: usize) -> Result<u16, EmitError> {
    u16::try_from(len).map_err(|_| EmitError::TooLong {
        field,
        len,
        max: usize::from(u16::MAX),
    })
}

fn parse_channel<T>(
    r: &mut Reader<'_>,
    value_size: usize,
    mut read: impl FnMut(&mut Reader<'_>) -> Result<T, ParseError>,
) -> Result<Channel<T>, ParseError> {
    let name = Ident::from_parsed(r.ident::<5>("channel name")?);
    let scale = r.f32("channel scale factor")?;
    let offset = r.f32("channel scale offset")?;
    let start_angle = r.i32("channel start angle")?;
    let step = r.u16("channel angular step")?;
    let count = r.u16("channel number of values")?;
    let mut values = Vec::with_capacity(r.capacity_hint(count, value_size));
    for _ in 0..count {
        values.push(read(r)?);
    }
    Ok(Channel {
        name,
        scale,
        offset,
        start_angle,
        step,
        values,
    })
}

fn emit_channel_header<T>(
    w: &mut Writer<'_>,
    c: &Channel<T>,
    field: &'static str,
) -> Result<(), EmitError> {
    let count = count16(field, c.values.len())?;
    w.ident(c.name.as_bytes());
    w.f32(c.scale);
    w.f32(c.offset);
    w.i32(c.start_angle, Style::Hex);
    w.u16(c.step, Style::Hex);
    w.u16(count, Style::Hex);
    Ok(())
}

impl ScanData {
    pub(crate) fn parse(r: &mut Reader<'_>) -> Result<ScanData, ParseError> {
        let version = r.u16("version")?;
        let device_number = r.u16("device number")?;
        let serial_number = r.u32("serial number")?;
        let device_status = [
            r.u8("device status (first byte)")?,
            r.u8("device status (second byte)")?,
        ];
        let telegram_counter = r.u16("telegram counter")?;
        let scan_counter = r.u16("scan counter")?;
        let time_since_startup_us = r.u32("time since start-up")?;
        let time_of_transmission_us = r.u32("time of transmission")?;
        let inputs = [
            r.u8("digital inputs (first byte)")?,
            r.u8("digital inputs (second byte)")?,
        ];
        let outputs = [
            r.u8("digital outputs (first byte)")?,
            r.u8("digital outputs (second byte)")?,
        ];
        let reserved = r.u16("reserved (layer angle)")?;
        let scan_frequency = r.u32("scan frequency")?;
        let measurement_frequency = r.u32("measurement frequency")?;

        let n = r.u16("number of encoders")?;
        let mut encoders = Vec::with_capacity(r.capacity_hint(n, 6));
        for _ in 0..n {
            encoders.push(Encoder {
                position: r.u32("encoder position")?,
                speed: r.u16("encoder speed")?,
            });
        }

        let n = r.u16("number of 16-bit channels")?;
        let mut channels16 = Vec::with_capacity(r.capacity_hint(n, 21));
        for _ in 0..n {
            channels16.push(parse_channel(r, 2, |r| r.u16("16-bit channel value"))?);
        }
        let n = r.u16("number of 8-bit channels")?;
        let mut channels8 = Vec::with_capacity(r.capacity_hint(n, 21));
        for _ in 0..n {
            channels8.push(parse_channel(r, 1, |r| r.u8("8-bit channel value"))?);
        }

        let position = if r.flag16("position flag")? {
            Some(Position {
                x: r.f32("position x")?,
                y: r.f32("position y")?,
                z: r.f32("position z")?,
                x_rotation: r.f32("position x rotation")?,
                y_rotation: r.f32("position y rotation")?,
                z_rotation: r.f32("position z rotation")?,
                rotation_type: r.u8("position rotation type")?,
                name_flag: r.u8("position name flag")?,
            })
        } else {
            None
        };
        let device_name = if r.flag16("device name flag")? {
            Some(r.flex("device name")?)
        } else {
            None
        };
        let comment = if r.flag16("comment flag")? {
            Some(r.flex("comment")?)
        } else {
            None
        };
        let time = if r.flag16("time flag")? {
            Some(ScanTime {
                year: r.u16("time year")?,
                month: r.u8("time month")?,
                day: r.u8("time day")?,
                hour: r.u8("time hour")?,
                minute: r.u8("time minute")?,
                second: r.u8("time second")?,
                microsecond: r.u32("time microseconds")?,
            })
        } else {
            None
        };
        let event = if r.flag16("event flag")? {
            Some(Event {
                kind: Ident::from_parsed(r.ident::<4>("event type")?),
                encoder_position: r.u32("event encoder position")?,
                time_us: r.u32("event time")?,
                angle: r.i32("event angle")?,
            })
        } else {
            None
        };
        r.finish()?;
        Ok(ScanData {
            version,
            device_number,
            serial_number,
            device_status,
            telegram_counter,
            scan_counter,
            time_since_startup_us,
            time_of_transmission_us,
            inputs,
            outputs,
            reserved,
            scan_frequency,
            measurement_frequency,
            encoders,
            channels16,
            channels8,
            position,
            device_name,
            comment,
            time,
            event,
        })
    }

    pub(crate) fn emit(&self, w: &mut Writer<'_>) -> Result<(), EmitError> {
        let hex = Style::Hex;
        w.u16(self.version, hex);
        w.u16(self.device_number, hex);
        w.u32(self.serial_number, hex);
        w.u8(self.device_status[0], hex);
        w.u8(self.device_status[1], hex);
        w.u16(self.telegram_counter, hex);
        w.u16(self.scan_counter, hex);
        w.u32(self.time_since_startup_us, hex);
        w.u32(self.time_of_transmission_us, hex);
        w.u8(self.inputs[0], hex);
        w.u8(self.inputs[1], hex);
        w.u8(self.outputs[0], hex);
        w.u8(self.outputs[1], hex);
        w.u16(self.reserved, hex);
        w.u32(self.scan_frequency, hex);
        w.u32(self.measurement_frequency, hex);

        w.u16(count16("encoders", self.encoders.len())?, hex);
        for e in &self.encoders {
            w.u32(e.position, hex);
            w.u16(e.speed, hex);
        }
        w.u16(count16("16-bit channels", self.channels16.len())?, hex);
        for c in &self.channels16 {
            emit_channel_header(w, c, "values of a 16-bit channel")?;
            for &v in &c.values {
                w.u16(v, hex);
            }
        }
        w.u16(count16("8-bit channels", self.channels8.len())?, hex);
        for c in &self.channels8 {
            emit_channel_header(w, c, "values of an 8-bit channel")?;
            for &v in &c.values {
                w.u8(v, hex);
            }
        }

        w.flag16(self.position.is_some());
        if let Some(p) = &self.position {
            for v in [p.x, p.y, p.z, p.x_rotation, p.y_rotation, p.z_rotation] {
                w.f32(v);
            }
            w.u8(p.rotation_type, hex);
            w.u8(p.name_flag, hex);
        }
        w.flag16(self.device_name.is_some());
        if let Some(name) = &self.device_name {
            w.flex("device name", name)?;
        }
        w.flag16(self.comment.is_some());
        if let Some(comment) = &self.comment {
            w.flex("comment", comment)?;
        }
        w.flag16(self.time.is_some());
        if let Some(t) = &self.time {
            w.u16(t.year, hex);
            for v in [t.month, t.day, t.hour, t.minute, t.second] {
                w.u8(v, hex);
            }
            w.u32(t.microsecond, hex);
        }
        w.flag16(self.event.is_some());
        if let Some(e) = &self.event {
            w.ident(e.kind.as_bytes());
            w.u32(e.encoder_position, hex);
            w.u32(e.time_us, hex);
            w.i32(e.angle, hex);
        }
        Ok(())
    }

    /// The first `DIST…` 16-bit channel, if any (the usual way to get the ranges).
    pub fn first_distance_channel(&self) -> Option<&Channel<u16>> {
        self.channels16.iter().find(|c| c.name.is_distance())
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn dist(values: Vec<u16>) -> Channel<u16> {
        Channel {
            name: ChannelName::DIST1,
            scale: 1.0,
            offset: 0.0,
            start_angle: -450_000,
            step: 5000,
            values,
        }
    }

    #[test]
    fn channel_helpers() {
        let c = dist(vec![1000, 2500, 0]);
        assert_eq!(c.angle_deg(0), -45.0);
        assert_eq!(c.angle_deg(540), 225.0);
        assert_eq!(c.distance_m(1), Some(2.5));
        assert_eq!(c.distance_m(3), None);
        let mut rssi = c.clone();
        rssi.name = ChannelName::RSSI1;
        rssi.scale = 2.0;
        rssi.offset = 1.0;
        assert_eq!(rssi.distance_m(0), None);
        assert_eq!(rssi.scaled(0), Some(2001.0));
    }

    #[test]
    fn ident_rejects_spaces_and_control_bytes() {
        assert!(ChannelName::new(*b"DIST1").is_some());
        assert!(ChannelName::new(*b"DI T1").is_none());
        assert!(Ident::<4>::new(*b"FD\x03N").is_none());
        assert_eq!(ChannelName::RSSI2.as_str(), "RSSI2");
        assert!(!ChannelName::RSSI2.is_distance());
        assert!(ChannelName::DIST2.is_distance());
    }
}
