//! Parameter types of the start-up commands and their replies.
//!
//! Every type here has a `parse`/`emit` pair over the shared field codec, so its layout is
//! written once for both dialects. The per-field encodings are listed on each type: "hex" means
//! bare uppercase hex in CoLa-A, "±dec" decimal with an explicit sign; the CoLa-B width is given
//! as the Rust type (big-endian).

use core::fmt;

use crate::codec::{Reader, Style, Writer};
use crate::{EmitError, ParseError, ParseErrorKind};

/// `sMN SetAccessMode <level> <hash>`: log in at a user level.
///
/// | field | CoLa-A | CoLa-B |
/// |---|---|---|
/// | `level` | hex | u8 |
/// | `password_hash` | hex | u32 |
///
/// Example: `sMN SetAccessMode 03 F4724744` (authorised client).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct AccessRequest {
    /// User level: 3 = authorised client.
    pub level: u8,
    /// The level's password hash.
    pub password_hash: u32,
}

impl AccessRequest {
    /// Authorised client, level 3, hash `F4724744` (clearpath LMS1xx, sicktoolbox, capture).
    pub const AUTHORISED_CLIENT: AccessRequest = AccessRequest {
        level: 3,
        password_hash: 0xF472_4744,
    };

    pub(crate) fn parse(r: &mut Reader<'_>) -> Result<AccessRequest, ParseError> {
        Ok(AccessRequest {
            level: r.u8("user level")?,
            password_hash: r.u32("password hash")?,
        })
    }

    pub(crate) fn emit(&self, w: &mut Writer<'_>) {
        w.u8(self.level, Style::Hex);
        w.u32(self.password_hash, Style::Hex);
    }
}

/// Scan configuration: `sRA LMPscancfg` (reply to `sRN LMPscancfg`), `sMN mLMPsetscancfg`
/// (request) and the echo in `sAN mLMPsetscancfg`.
///
/// | field | unit | CoLa-A in `sRA`/`sAN` | CoLa-A in `sMN mLMPsetscancfg` | CoLa-B |
/// |---|---|---|---|---|
/// | `frequency` | 1/100 Hz | hex | ±dec | u32 |
/// | `sectors` | count | hex | ±dec | u16 |
/// | `resolution` | 1/10000° | hex | ±dec | u32 |
/// | `start_angle` | 1/10000° | hex (32-bit two's complement) | ±dec | i32 |
/// | `stop_angle` | 1/10000° | hex (32-bit two's complement) | ±dec | i32 |
///
/// Example (25 Hz, 0.5°, −45°..225°): `sMN mLMPsetscancfg +2500 +1 +5000 -450000 +2250000`,
/// `sRA LMPscancfg 9C4 1 1388 FFF92230 225510`. Only the single-sector form of the LMS1xx is
/// modelled; a reply with more sector records fails with
/// [`ParseErrorKind::TrailingData`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScanConfig {
    /// Scan frequency in 1/100 Hz (2500 = 25 Hz, 5000 = 50 Hz).
    pub frequency: u32,
    /// Number of active sectors (1 on the LMS1xx).
    pub sectors: u16,
    /// Angular resolution in 1/10000° (2500 = 0.25°, 5000 = 0.5°).
    pub resolution: u32,
    /// Start angle in 1/10000° (−450000 = −45°).
    pub start_angle: i32,
    /// Stop angle in 1/10000° (2250000 = 225°).
    pub stop_angle: i32,
}

impl ScanConfig {
    pub(crate) fn parse(r: &mut Reader<'_>) -> Result<ScanConfig, ParseError> {
        Ok(ScanConfig {
            frequency: r.u32("scan frequency")?,
            sectors: r.u16("number of sectors")?,
            resolution: r.u32("angular resolution")?,
            start_angle: r.i32("start angle")?,
            stop_angle: r.i32("stop angle")?,
        })
    }

    pub(crate) fn emit(&self, w: &mut Writer<'_>, style: Style) {
        w.u32(self.frequency, style);
        w.u16(self.sectors, style);
        w.u32(self.resolution, style);
        w.i32(self.start_angle, style);
        w.i32(self.stop_angle, style);
    }
}

/// Status code of `sAN mLMPsetscancfg` (meanings from sicktoolbox `_intToSickConfigErrorStr`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScanConfigStatus(pub u8);

impl ScanConfigStatus {
    /// 0: configuration accepted.
    pub const OK: ScanConfigStatus = ScanConfigStatus(0);

    /// Whether the device accepted the configuration.
    pub fn is_ok(self) -> bool {
        self.0 == 0
    }

    /// The meaning, in words.
    pub fn description(self) -> &'static str {
        match self.0 {
            0 => "no error",
            1 => "invalid scan frequency",
            2 => "invalid angular resolution",
            3 => "invalid scan frequency and angular resolution",
            4 => "invalid scan area",
            _ => "other error",
        }
    }
}

impl fmt::Display for ScanConfigStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.0, self.description())
    }
}

/// Output range: `sRA LMPoutputRange` (reply to `sRN LMPoutputRange`).
///
/// | field | unit | CoLa-A | CoLa-B |
/// |---|---|---|---|
/// | `sectors` | count | hex | u16 |
/// | `resolution` | 1/10000° | hex | u32 |
/// | `start_angle` | 1/10000° | hex (two's complement) | i32 |
/// | `stop_angle` | 1/10000° | hex (two's complement) | i32 |
///
/// Example: `sRA LMPoutputRange 1 1388 FFF92230 225510`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct OutputRange {
    /// Number of sectors (1).
    pub sectors: u16,
    /// Angular resolution in 1/10000°.
    pub resolution: u32,
    /// Start angle in 1/10000°.
    pub start_angle: i32,
    /// Stop angle in 1/10000°.
    pub stop_angle: i32,
}

impl OutputRange {
    pub(crate) fn parse(r: &mut Reader<'_>) -> Result<OutputRange, ParseError> {
        Ok(OutputRange {
            sectors: r.u16("number of sectors")?,
            resolution: r.u32("angular resolution")?,
            start_angle: r.i32("start angle")?,
            stop_angle: r.i32("stop angle")?,
        })
    }

    pub(crate) fn emit(&self, w: &mut Writer<'_>) {
        w.u16(self.sectors, Style::Hex);
        w.u32(self.resolution, Style::Hex);
        w.i32(self.start_angle, Style::Hex);
        w.i32(self.stop_angle, Style::Hex);
    }
}

/// Content of the scan telegrams: `sWN LMDscandatacfg …` (reply `sWA LMDscandatacfg`).
///
/// Twelve CoLa-A tokens, 13 CoLa-B bytes, in this order:
///
/// | field | CoLa-A | CoLa-B |
/// |---|---|---|
/// | `output_channel` | 2 tokens, low byte first (hex) | 2 bytes, low byte first |
/// | `remission` | 0/1 | u8 |
/// | `remission_16bit` | 0/1 | u8 |
/// | `remission_unit` | hex | u8 |
/// | `encoder` | 2 tokens, low byte first (hex) | 2 bytes, low byte first |
/// | `position` | 0/1 | u8 |
/// | `device_name` | 0/1 | u8 |
/// | `comment` | 0/1 | u8 |
/// | `time` | 0/1 | u8 |
/// | `output_interval` | ±dec | u16 |
///
/// The two 2-byte fields are sent least-significant byte first in both dialects (sick_scan_xd
/// `convertAscii2BinaryCmd`: "MSB of Data Channel (here Little Endian!!)"); clearpath writes
/// them as `01 00`. Example: binary `01 00 00 00 00 00 00 00 00 00 01 00 01` = first echo, no
/// remission, no encoder, time block on, every scan; CoLa-A `sWN LMDscandatacfg 1 0 0 0 0 0 0
/// 0 0 0 1 +1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScanDataConfig {
    /// Echo channels as a bit mask (bit 0 = first echo, …); 1 on a single-echo setup.
    pub output_channel: u16,
    /// Send remission (RSSI) channels.
    pub remission: bool,
    /// Remission resolution: `true` = 16-bit, `false` = 8-bit.
    pub remission_16bit: bool,
    /// Unit of the remission values (0 = digits).
    pub remission_unit: u8,
    /// Encoder setting (0 = no encoder data).
    pub encoder: u16,
    /// Append the position block.
    pub position: bool,
    /// Append the device-name block.
    pub device_name: bool,
    /// Append the comment block.
    pub comment: bool,
    /// Append the time block.
    pub time: bool,
    /// Output every n-th scan (1 = every scan).
    pub output_interval: u16,
}

impl ScanDataConfig {
    pub(crate) fn parse(r: &mut Reader<'_>) -> Result<ScanDataConfig, ParseError> {
        let ch_lo = r.u8("output channel (low byte)")?;
        let ch_hi = r.u8("output channel (high byte)")?;
        let remission = r.bool8("remission flag")?;
        let remission_16bit = r.bool8("remission resolution (0 = 8 bit, 1 = 16 bit)")?;
        let remission_unit = r.u8("remission unit")?;
        let enc_lo = r.u8("encoder setting (low byte)")?;
        let enc_hi = r.u8("encoder setting (high byte)")?;
        Ok(ScanDataConfig {
            output_channel: u16::from_le_bytes([ch_lo, ch_hi]),
            remission,
            remission_16bit,
            remission_unit,
            encoder: u16::from_le_bytes([enc_lo, enc_hi]),
            position: r.bool8("position flag")?,
            device_name: r.bool8("device name flag")?,
            comment: r.bool8("comment flag")?,
            time: r.bool8("time flag")?,
            output_interval: r.u16("output interval")?,
        })
    }

    pub(crate) fn emit(&self, w: &mut Writer<'_>) {
        let [ch_lo, ch_hi] = self.output_channel.to_le_bytes();
        let [enc_lo, enc_hi] = self.encoder.to_le_bytes();
        w.u8(ch_lo, Style::Hex);
        w.u8(ch_hi, Style::Hex);
        w.bool8(self.remission);
        w.bool8(self.remission_16bit);
        w.u8(self.remission_unit, Style::Hex);
        w.u8(enc_lo, Style::Hex);
        w.u8(enc_hi, Style::Hex);
        w.bool8(self.position);
        w.bool8(self.device_name);
        w.bool8(self.comment);
        w.bool8(self.time);
        w.u16(self.output_interval, Style::Dec);
    }
}

/// Device state, first field of `sRA STlms` (LMS500 operating instructions 8013796, "Query
/// status"; clearpath `LMS1xx.h`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DeviceState(pub u16);

impl DeviceState {
    /// 0: undefined.
    pub const UNDEFINED: DeviceState = DeviceState(0);
    /// 1: initialisation.
    pub const INITIALISATION: DeviceState = DeviceState(1);
    /// 2: configuration.
    pub const CONFIGURATION: DeviceState = DeviceState(2);
    /// 3: idle.
    pub const IDLE: DeviceState = DeviceState(3);
    /// 4: rotating.
    pub const ROTATING: DeviceState = DeviceState(4);
    /// 5: in preparation.
    pub const IN_PREPARATION: DeviceState = DeviceState(5);
    /// 6: ready.
    pub const READY: DeviceState = DeviceState(6);
    /// 7: ready for measurement; scan data can be requested.
    pub const READY_FOR_MEASUREMENT: DeviceState = DeviceState(7);

    /// Whether scans can be requested (state 7), the condition clearpath polls for.
    pub fn is_ready_for_measurement(self) -> bool {
        self == DeviceState::READY_FOR_MEASUREMENT
    }

    /// The state in words.
    pub fn description(self) -> &'static str {
        match self.0 {
            0 => "undefined",
            1 => "initialisation",
            2 => "configuration",
            3 => "idle",
            4 => "rotating",
            5 => "in preparation",
            6 => "ready",
            7 => "ready for measurement",
            _ => "reserved",
        }
    }
}

impl fmt::Display for DeviceState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.0, self.description())
    }
}

/// `sRA STlms …`: reply to `sRN STlms`.
///
/// Only the state is relied upon. The rest is decoded when it matches the layout of the LMS500
/// manual (`sRA STlms 7 0 8 00:00:00 8 01.01.06 0 0 0`), otherwise kept verbatim:
///
/// | field | CoLa-A | CoLa-B |
/// |---|---|---|
/// | `state` | hex | u16 |
/// | `temperature_flag` | 0/1 | u8 |
/// | `time` | length (hex) + text | u16 length + bytes |
/// | `date` | length (hex) + text | u16 length + bytes |
/// | `leds` | 3 × hex | 3 × u32 |
///
/// Not verified against an LMS151 (no STlms reply in the capture), in particular the CoLa-B
/// widths, which come from that manual.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct DeviceStatus {
    /// Device state; 7 = ready for measurement.
    pub state: DeviceState,
    /// The fields after the state.
    pub details: StatusDetails,
}

/// The fields of `sRA STlms` after the state.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum StatusDetails {
    /// The layout of the LMS500 manual.
    Decoded {
        /// Operating temperature flag. The LMS500 manual reads 0 as "within range"; sicktoolbox
        /// reads the same field as "temperature safe" when 1. Unverified, kept raw.
        temperature_flag: bool,
        /// Device time as text, e.g. `00:00:00`.
        time: Vec<u8>,
        /// Device date as text, e.g. `01.01.06`.
        date: Vec<u8>,
        /// Three LED fields (reserved, 0).
        leds: [u32; 3],
    },
    /// Anything else, byte for byte as received, in the dialect of the telegram it came from
    /// (CoLa-A: including the space before the first field). Emitted unchanged; emitting it
    /// in the other dialect produces a telegram the device would not understand.
    Raw(Vec<u8>),
}

impl DeviceStatus {
    pub(crate) fn parse(r: &mut Reader<'_>) -> Result<DeviceStatus, ParseError> {
        let state = DeviceState(r.u16("device state")?);
        let mut attempt = r.clone();
        let decoded = (|| -> Result<StatusDetails, ParseError> {
            let temperature_flag = attempt.bool8("temperature flag")?;
            let time = attempt.flex("time")?;
            let date = attempt.flex("date")?;
            let leds = [
                attempt.u32("LED 1")?,
                attempt.u32("LED 2")?,
                attempt.u32("LED 3")?,
            ];
            attempt.finish()?;
            Ok(StatusDetails::Decoded {
                temperature_flag,
                time,
                date,
                leds,
            })
        })();
        let details = match decoded {
            Ok(d) => {
                *r = attempt;
                d
            }
            Err(_) => StatusDetails::Raw(r.rest().to_vec()),
        };
        Ok(DeviceStatus { state, details })
    }

    pub(crate) fn emit(&self, w: &mut Writer<'_>) -> Result<(), EmitError> {
        w.u16(self.state.0, Style::Hex);
        match &self.details {
            StatusDetails::Decoded {
                temperature_flag,
                time,
                date,
                leds,
            } => {
                w.bool8(*temperature_flag);
                w.flex("STlms time", time)?;
                w.flex("STlms date", date)?;
                for led in leds {
                    w.u32(*led, Style::Hex);
                }
            }
            StatusDetails::Raw(raw) => w.verbatim("STlms raw fields", raw)?,
        }
        Ok(())
    }
}

/// A SOPAS error code, the parameter of `sFA` (CoLa-A `sFA <hex code>`, CoLa-B `sFA` followed
/// directly by a u16).
///
/// Names from sick_scan_xd `SopasBase::convertSopasErrorCodeToText` and pysicktim
/// `errors.py`; the two lists agree on 0..=25. For the last entry,
/// `Sopas_Error_ComplexArraysNotSupported`, pysicktim's list gives 26 and sick_scan_xd's
/// switch gives 0x20; 26 is used here. Any other code is kept as the raw number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SopasError(pub u16);

const SOPAS_ERRORS: [(&str, &str); 27] = [
    ("Sopas_Ok", "no error"),
    (
        "Sopas_Error_METHODIN_ACCESSDENIED",
        "access denied: the user level is too low for this method (log in with SetAccessMode)",
    ),
    (
        "Sopas_Error_METHODIN_UNKNOWNINDEX",
        "unknown method name or index",
    ),
    (
        "Sopas_Error_VARIABLE_UNKNOWNINDEX",
        "unknown variable name or index",
    ),
    (
        "Sopas_Error_LOCALCONDITIONFAILED",
        "value out of range or condition violated (e.g. above the variable's maximum)",
    ),
    ("Sopas_Error_INVALID_DATA", "invalid data (deprecated code)"),
    (
        "Sopas_Error_UNKNOWN_ERROR",
        "error of unknown cause (deprecated code)",
    ),
    (
        "Sopas_Error_BUFFER_OVERFLOW",
        "the device's communication buffer is too small for the data",
    ),
    (
        "Sopas_Error_BUFFER_UNDERFLOW",
        "the device expected more data (parameters missing)",
    ),
    (
        "Sopas_Error_ERROR_UNKNOWN_TYPE",
        "the variable has a type unknown to the device description",
    ),
    (
        "Sopas_Error_VARIABLE_WRITE_ACCESSDENIED",
        "the variable is read-only or the user level is too low to write it",
    ),
    (
        "Sopas_Error_UNKNOWN_CMD_FOR_NAMESERVER",
        "command not understood by the name server",
    ),
    (
        "Sopas_Error_UNKNOWN_COLA_COMMAND",
        "unknown CoLa command type",
    ),
    (
        "Sopas_Error_METHODIN_SERVER_BUSY",
        "device busy: only one command at a time",
    ),
    (
        "Sopas_Error_FLEX_OUT_OF_BOUNDS",
        "variable-length field longer than its maximum",
    ),
    (
        "Sopas_Error_EVENTREG_UNKNOWNINDEX",
        "unknown event name or index",
    ),
    (
        "Sopas_Error_COLA_A_VALUE_OVERFLOW",
        "CoLa-A value too large for its field",
    ),
    (
        "Sopas_Error_COLA_A_INVALID_CHARACTER",
        "CoLa-A telegram contains an invalid character",
    ),
    (
        "Sopas_Error_OSAI_NO_MESSAGE",
        "internal: no operating-system message could be created (read)",
    ),
    (
        "Sopas_Error_OSAI_NO_ANSWER_MESSAGE",
        "internal: no operating-system answer message could be created (write)",
    ),
    ("Sopas_Error_INTERNAL", "internal firmware error"),
    (
        "Sopas_Error_HubAddressCorrupted",
        "hub address too short or too long",
    ),
    (
        "Sopas_Error_HubAddressDecoding",
        "hub address cannot be decoded",
    ),
    (
        "Sopas_Error_HubAddressAddressExceeded",
        "too many hubs in the address",
    ),
    (
        "Sopas_Error_HubAddressBlankExpected",
        "hub address: expected blank missing",
    ),
    (
        "Sopas_Error_AsyncMethodsAreSuppressed",
        "internal: asynchronous methods are suppressed in this firmware",
    ),
    (
        "Sopas_Error_ComplexArraysNotSupported",
        "internal: complex arrays are not supported by this firmware",
    ),
];

impl SopasError {
    /// 1: the user level is too low (log in first).
    pub const ACCESS_DENIED: SopasError = SopasError(1);
    /// 2: unknown method.
    pub const UNKNOWN_METHOD: SopasError = SopasError(2);
    /// 3: unknown variable.
    pub const UNKNOWN_VARIABLE: SopasError = SopasError(3);
    /// 4: value out of range (local condition failed).
    pub const VALUE_OUT_OF_RANGE: SopasError = SopasError(4);
    /// 8: parameters missing (buffer underflow).
    pub const BUFFER_UNDERFLOW: SopasError = SopasError(8);
    /// 10: variable not writable.
    pub const WRITE_ACCESS_DENIED: SopasError = SopasError(10);
    /// 12: unknown CoLa command type.
    pub const UNKNOWN_COLA_COMMAND: SopasError = SopasError(12);
    /// 13: device busy.
    pub const SERVER_BUSY: SopasError = SopasError(13);

    /// The SOPAS name, e.g. `Sopas_Error_METHODIN_ACCESSDENIED`, if the code is known.
    pub fn name(self) -> Option<&'static str> {
        SOPAS_ERRORS.get(usize::from(self.0)).map(|(n, _)| *n)
    }

    /// What the code means, in words (`"unknown SOPAS error code"` if not known).
    pub fn description(self) -> &'static str {
        SOPAS_ERRORS
            .get(usize::from(self.0))
            .map_or("unknown SOPAS error code", |(_, d)| *d)
    }
}

impl fmt::Display for SopasError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.name() {
            Some(name) => write!(f, "SOPAS error {} ({name}: {})", self.0, self.description()),
            None => write!(f, "SOPAS error {} (0x{:X}, unknown code)", self.0, self.0),
        }
    }
}

/// A 0/1 byte that selects CoLa-A (0) or CoLa-B (1) in `sWN EIHstCola`.
pub(crate) fn parse_dialect(r: &mut Reader<'_>) -> Result<crate::Dialect, ParseError> {
    const FIELD: &str = "CoLa dialect (0 = CoLa-A, 1 = CoLa-B)";
    let offset = r.next_offset();
    match r.u8(FIELD)? {
        0 => Ok(crate::Dialect::ColaA),
        1 => Ok(crate::Dialect::ColaB),
        v => Err(r.err(
            FIELD,
            offset,
            ParseErrorKind::InvalidValue {
                value: u64::from(v),
                expected: "0 (CoLa-A) or 1 (CoLa-B)",
            },
        )),
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn sopas_error_names() {
        assert_eq!(
            SopasError(1).name(),
            Some("Sopas_Error_METHODIN_ACCESSDENIED")
        );
        assert_eq!(
            SopasError(3).name(),
            Some("Sopas_Error_VARIABLE_UNKNOWNINDEX")
        );
        assert_eq!(
            SopasError(26).name(),
            Some("Sopas_Error_ComplexArraysNotSupported")
        );
        assert_eq!(SopasError(27).name(), None);
        assert_eq!(
            SopasError::ACCESS_DENIED.to_string(),
            "SOPAS error 1 (Sopas_Error_METHODIN_ACCESSDENIED: access denied: the user level is too low for this method (log in with SetAccessMode))"
        );
        assert_eq!(
            SopasError(0x1234).to_string(),
            "SOPAS error 4660 (0x1234, unknown code)"
        );
    }

    #[test]
    fn device_state_text() {
        assert!(DeviceState(7).is_ready_for_measurement());
        assert_eq!(DeviceState(3).to_string(), "3 (idle)");
        assert_eq!(ScanConfigStatus(4).to_string(), "4 (invalid scan area)");
    }
}
