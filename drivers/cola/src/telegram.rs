//! The telegram model: command type + command name + parameters, parsed from and emitted to a
//! payload of either dialect.

use core::fmt;

use crate::codec::{ETX, Reader, STX, Style, Writer, check_ascii_text, is_name_byte, push_hex};
use crate::commands::parse_dialect;
use crate::frame::COLA_B_HEADER_LEN;
use crate::{
    AccessRequest, DeviceStatus, Dialect, EmitError, OutputRange, ParseError, ParseErrorKind,
    ScanConfig, ScanConfigStatus, ScanData, ScanDataConfig, SopasError, checksum,
};

/// The SOPAS command type, the first three bytes of every payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CommandType {
    /// `sRN`: read variable (request).
    Srn,
    /// `sRA`: read variable (answer).
    Sra,
    /// `sWN`: write variable (request).
    Swn,
    /// `sWA`: write variable (answer).
    Swa,
    /// `sMN`: call method (request).
    Smn,
    /// `sAN`: call method (answer).
    San,
    /// `sMA`: method accepted, answer follows later (asynchronous methods).
    Sma,
    /// `sEN`: register / unregister for an event (request).
    Sen,
    /// `sEA`: register / unregister for an event (answer).
    Sea,
    /// `sSN`: event (sent by the device, e.g. each scan after `sEN LMDscandata 1`).
    Ssn,
    /// `sFA`: error answer, followed by a SOPAS error code.
    Sfa,
}

impl CommandType {
    /// Every command type.
    pub const ALL: [CommandType; 11] = [
        CommandType::Srn,
        CommandType::Sra,
        CommandType::Swn,
        CommandType::Swa,
        CommandType::Smn,
        CommandType::San,
        CommandType::Sma,
        CommandType::Sen,
        CommandType::Sea,
        CommandType::Ssn,
        CommandType::Sfa,
    ];

    /// The three wire bytes, e.g. `"sRN"`.
    pub fn as_str(self) -> &'static str {
        match self {
            CommandType::Srn => "sRN",
            CommandType::Sra => "sRA",
            CommandType::Swn => "sWN",
            CommandType::Swa => "sWA",
            CommandType::Smn => "sMN",
            CommandType::San => "sAN",
            CommandType::Sma => "sMA",
            CommandType::Sen => "sEN",
            CommandType::Sea => "sEA",
            CommandType::Ssn => "sSN",
            CommandType::Sfa => "sFA",
        }
    }

    /// Recognises the three wire bytes.
    pub fn from_bytes(bytes: &[u8]) -> Option<CommandType> {
        CommandType::ALL
            .into_iter()
            .find(|t| t.as_str().as_bytes() == bytes)
    }
}

impl fmt::Display for CommandType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A telegram this crate does not model: kept as command type, name and raw parameter bytes,
/// so a device emulator can answer it (typically with `sFA`) and a driver can log it.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RawTelegram {
    /// Command type.
    pub kind: CommandType,
    /// Command name (printable ASCII, no spaces), e.g. `DeviceIdent`.
    pub name: String,
    /// Parameter bytes after the space that follows the name, in the dialect of the telegram
    /// (CoLa-A text, CoLa-B binary); empty if there are none.
    pub params: Vec<u8>,
}

/// One CoLa telegram, either direction.
///
/// Each variant is one command type + name; the wire form is given in its documentation
/// (CoLa-A text; CoLa-B carries the same fields in binary, see the parameter types). Parsing a
/// command type + name that is not listed gives [`Telegram::Other`]; a listed one whose
/// parameters do not decode gives a [`ParseError`].
#[derive(Clone, Debug, PartialEq)]
pub enum Telegram {
    /// `sMN SetAccessMode 03 F4724744`: log in.
    SetAccessMode(AccessRequest),
    /// `sAN SetAccessMode 1`: login result (u8, 1 = success).
    SetAccessModeReply {
        /// Whether the login succeeded.
        success: bool,
    },
    /// `sRN LMPscancfg`: read the scan configuration.
    ReadScanConfig,
    /// `sRA LMPscancfg 9C4 1 1388 FFF92230 225510`: the scan configuration.
    ScanConfig(ScanConfig),
    /// `sMN mLMPsetscancfg +2500 +1 +5000 -450000 +2250000`: set the scan configuration
    /// (CoLa-A parameters in signed decimal).
    SetScanConfig(ScanConfig),
    /// `sAN mLMPsetscancfg 0 9C4 1 1388 FFF92230 225510`: status (u8) and the configuration now
    /// in effect.
    SetScanConfigReply {
        /// 0 = accepted.
        status: ScanConfigStatus,
        /// The configuration the device now uses.
        config: ScanConfig,
    },
    /// `sRN LMPoutputRange`: read the output range.
    ReadOutputRange,
    /// `sRA LMPoutputRange 1 1388 FFF92230 225510`: the output range.
    OutputRange(OutputRange),
    /// `sWN LMDscandatacfg 1 0 0 0 0 0 0 0 0 0 1 +1`: configure the scan telegram content.
    SetScanDataConfig(ScanDataConfig),
    /// `sWA LMDscandatacfg`: configuration written.
    SetScanDataConfigReply,
    /// `sMN LMCstartmeas`: start laser and motor.
    StartMeasurement,
    /// `sAN LMCstartmeas 0`: u8 error code, 0 = no error.
    StartMeasurementReply {
        /// 0 = no error.
        error: u8,
    },
    /// `sMN LMCstopmeas`: stop laser and motor.
    StopMeasurement,
    /// `sAN LMCstopmeas 0`: u8 error code, 0 = no error.
    StopMeasurementReply {
        /// 0 = no error.
        error: u8,
    },
    /// `sRN STlms`: read the device state.
    ReadStatus,
    /// `sRA STlms 7 0 8 00:00:00 8 01.01.06 0 0 0`: device state (7 = ready for measurement).
    Status(DeviceStatus),
    /// `sMN Run`: leave configuration mode (log out), apply the settings.
    Run,
    /// `sAN Run 1`: u8, 1 = success.
    RunReply {
        /// Whether the device accepted.
        success: bool,
    },
    /// `sEN LMDscandata 1` / `0`: start / stop the scan stream.
    SubscribeScanData {
        /// `true` = start streaming, `false` = stop.
        enable: bool,
    },
    /// `sEA LMDscandata 1` / `0`: stream state acknowledged.
    SubscribeScanDataReply {
        /// `true` = streaming.
        enabled: bool,
    },
    /// `sRN LMDscandata`: poll one scan.
    PollScanData,
    /// `sRA LMDscandata …`: one scan, answer to [`PollScanData`](Telegram::PollScanData).
    ScanDataReply(Box<ScanData>),
    /// `sSN LMDscandata …`: one scan of the stream.
    ScanDataEvent(Box<ScanData>),
    /// `sWN EIHstCola 0` (CoLa-A) / `1` (CoLa-B): switch the port's dialect.
    SetColaDialect(Dialect),
    /// `sWA EIHstCola`: dialect written.
    SetColaDialectReply,
    /// `sMN mEEwriteall`: save the parameters permanently.
    SaveParameters,
    /// `sAN mEEwriteall 1`: u8, 1 = success.
    SaveParametersReply {
        /// Whether the parameters were saved.
        success: bool,
    },
    /// `sFA 1`: error answer with a SOPAS error code (CoLa-B: `sFA` then a u16, no space).
    Error(SopasError),
    /// Any other command.
    Other(RawTelegram),
}

/// The modelled commands: type, name and the label used in error messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Cmd {
    SetAccessMode,
    SetAccessModeReply,
    ReadScanConfig,
    ScanConfig,
    SetScanConfig,
    SetScanConfigReply,
    ReadOutputRange,
    OutputRange,
    SetScanDataConfig,
    SetScanDataConfigReply,
    StartMeasurement,
    StartMeasurementReply,
    StopMeasurement,
    StopMeasurementReply,
    ReadStatus,
    Status,
    Run,
    RunReply,
    SubscribeScanData,
    SubscribeScanDataReply,
    PollScanData,
    ScanDataReply,
    ScanDataEvent,
    SetColaDialect,
    SetColaDialectReply,
    SaveParameters,
    SaveParametersReply,
}

impl Cmd {
    #[cfg(test)]
    const ALL: [Cmd; 27] = [
        Cmd::SetAccessMode,
        Cmd::SetAccessModeReply,
        Cmd::ReadScanConfig,
        Cmd::ScanConfig,
        Cmd::SetScanConfig,
        Cmd::SetScanConfigReply,
        Cmd::ReadOutputRange,
        Cmd::OutputRange,
        Cmd::SetScanDataConfig,
        Cmd::SetScanDataConfigReply,
        Cmd::StartMeasurement,
        Cmd::StartMeasurementReply,
        Cmd::StopMeasurement,
        Cmd::StopMeasurementReply,
        Cmd::ReadStatus,
        Cmd::Status,
        Cmd::Run,
        Cmd::RunReply,
        Cmd::SubscribeScanData,
        Cmd::SubscribeScanDataReply,
        Cmd::PollScanData,
        Cmd::ScanDataReply,
        Cmd::ScanDataEvent,
        Cmd::SetColaDialect,
        Cmd::SetColaDialectReply,
        Cmd::SaveParameters,
        Cmd::SaveParametersReply,
    ];

    /// (type, name, label for errors)
    fn info(self) -> (CommandType, &'static str, &'static str) {
        use CommandType::*;
        match self {
            Cmd::SetAccessMode => (Smn, "SetAccessMode", "sMN SetAccessMode"),
            Cmd::SetAccessModeReply => (San, "SetAccessMode", "sAN SetAccessMode"),
            Cmd::ReadScanConfig => (Srn, "LMPscancfg", "sRN LMPscancfg"),
            Cmd::ScanConfig => (Sra, "LMPscancfg", "sRA LMPscancfg"),
            Cmd::SetScanConfig => (Smn, "mLMPsetscancfg", "sMN mLMPsetscancfg"),
            Cmd::SetScanConfigReply => (San, "mLMPsetscancfg", "sAN mLMPsetscancfg"),
            Cmd::ReadOutputRange => (Srn, "LMPoutputRange", "sRN LMPoutputRange"),
            Cmd::OutputRange => (Sra, "LMPoutputRange", "sRA LMPoutputRange"),
            Cmd::SetScanDataConfig => (Swn, "LMDscandatacfg", "sWN LMDscandatacfg"),
            Cmd::SetScanDataConfigReply => (Swa, "LMDscandatacfg", "sWA LMDscandatacfg"),
            Cmd::StartMeasurement => (Smn, "LMCstartmeas", "sMN LMCstartmeas"),
            Cmd::StartMeasurementReply => (San, "LMCstartmeas", "sAN LMCstartmeas"),
            Cmd::StopMeasurement => (Smn, "LMCstopmeas", "sMN LMCstopmeas"),
            Cmd::StopMeasurementReply => (San, "LMCstopmeas", "sAN LMCstopmeas"),
            Cmd::ReadStatus => (Srn, "STlms", "sRN STlms"),
            Cmd::Status => (Sra, "STlms", "sRA STlms"),
            Cmd::Run => (Smn, "Run", "sMN Run"),
            Cmd::RunReply => (San, "Run", "sAN Run"),
            Cmd::SubscribeScanData => (Sen, "LMDscandata", "sEN LMDscandata"),
            Cmd::SubscribeScanDataReply => (Sea, "LMDscandata", "sEA LMDscandata"),
            Cmd::PollScanData => (Srn, "LMDscandata", "sRN LMDscandata"),
            Cmd::ScanDataReply => (Sra, "LMDscandata", "sRA LMDscandata"),
            Cmd::ScanDataEvent => (Ssn, "LMDscandata", "sSN LMDscandata"),
            Cmd::SetColaDialect => (Swn, "EIHstCola", "sWN EIHstCola"),
            Cmd::SetColaDialectReply => (Swa, "EIHstCola", "sWA EIHstCola"),
            Cmd::SaveParameters => (Smn, "mEEwriteall", "sMN mEEwriteall"),
            Cmd::SaveParametersReply => (San, "mEEwriteall", "sAN mEEwriteall"),
        }
    }

    fn lookup(kind: CommandType, name: &[u8]) -> Option<Cmd> {
        use CommandType::*;
        Some(match (kind, name) {
            (Smn, b"SetAccessMode") => Cmd::SetAccessMode,
            (San, b"SetAccessMode") => Cmd::SetAccessModeReply,
            (Srn, b"LMPscancfg") => Cmd::ReadScanConfig,
            (Sra, b"LMPscancfg") => Cmd::ScanConfig,
            (Smn, b"mLMPsetscancfg") => Cmd::SetScanConfig,
            (San, b"mLMPsetscancfg") => Cmd::SetScanConfigReply,
            (Srn, b"LMPoutputRange") => Cmd::ReadOutputRange,
            (Sra, b"LMPoutputRange") => Cmd::OutputRange,
            (Swn, b"LMDscandatacfg") => Cmd::SetScanDataConfig,
            (Swa, b"LMDscandatacfg") => Cmd::SetScanDataConfigReply,
            (Smn, b"LMCstartmeas") => Cmd::StartMeasurement,
            (San, b"LMCstartmeas") => Cmd::StartMeasurementReply,
            (Smn, b"LMCstopmeas") => Cmd::StopMeasurement,
            (San, b"LMCstopmeas") => Cmd::StopMeasurementReply,
            (Srn, b"STlms") => Cmd::ReadStatus,
            (Sra, b"STlms") => Cmd::Status,
            (Smn, b"Run") => Cmd::Run,
            (San, b"Run") => Cmd::RunReply,
            (Sen, b"LMDscandata") => Cmd::SubscribeScanData,
            (Sea, b"LMDscandata") => Cmd::SubscribeScanDataReply,
            (Srn, b"LMDscandata") => Cmd::PollScanData,
            (Sra, b"LMDscandata") => Cmd::ScanDataReply,
            (Ssn, b"LMDscandata") => Cmd::ScanDataEvent,
            (Swn, b"EIHstCola") => Cmd::SetColaDialect,
            (Swa, b"EIHstCola") => Cmd::SetColaDialectReply,
            (Smn, b"mEEwriteall") => Cmd::SaveParameters,
            (San, b"mEEwriteall") => Cmd::SaveParametersReply,
            _ => return None,
        })
    }
}

fn head_err(
    dialect: Dialect,
    field: &'static str,
    offset: usize,
    kind: ParseErrorKind,
) -> ParseError {
    ParseError {
        dialect,
        command: "",
        field,
        offset,
        kind,
    }
}

impl Telegram {
    /// Decodes one payload (the bytes between the framing, as returned by
    /// [`Deframer::next_telegram`](crate::Deframer::next_telegram)).
    ///
    /// ```
    /// use agv_cola::{Dialect, ScanConfig, Telegram};
    /// let t = Telegram::parse(Dialect::ColaA, b"sMN mLMPsetscancfg +2500 +1 +5000 -450000 +2250000").unwrap();
    /// assert_eq!(t, Telegram::SetScanConfig(ScanConfig {
    ///     frequency: 2500, sectors: 1, resolution: 5000, start_angle: -450_000, stop_angle: 2_250_000,
    /// }));
    /// ```
    pub fn parse(dialect: Dialect, payload: &[u8]) -> Result<Telegram, ParseError> {
        let Some(type_bytes) = payload.get(..3) else {
            let mut got = [0u8; 3];
            for (d, s) in got.iter_mut().zip(payload) {
                *d = *s;
            }
            return Err(head_err(
                dialect,
                "command type",
                0,
                ParseErrorKind::UnknownCommandType { got },
            ));
        };
        let Some(kind) = CommandType::from_bytes(type_bytes) else {
            let got = type_bytes.try_into().unwrap_or([0; 3]);
            return Err(head_err(
                dialect,
                "command type",
                0,
                ParseErrorKind::UnknownCommandType { got },
            ));
        };
        if kind == CommandType::Sfa {
            return parse_error_reply(dialect, payload);
        }
        match payload.get(3) {
            Some(b' ') => {}
            Some(&got) => {
                return Err(head_err(
                    dialect,
                    "separator after the command type",
                    3,
                    ParseErrorKind::ExpectedSpace { got },
                ));
            }
            None => {
                return Err(head_err(
                    dialect,
                    "command name",
                    3,
                    ParseErrorKind::MissingName,
                ));
            }
        }
        let rest = payload.get(4..).unwrap_or(&[]);
        let name_len = rest.iter().position(|&b| b == b' ').unwrap_or(rest.len());
        let name = rest.get(..name_len).unwrap_or(&[]);
        if name.is_empty() {
            return Err(head_err(
                dialect,
                "command name",
                4,
                ParseErrorKind::MissingName,
            ));
        }
        if let Some(i) = name.iter().position(|&b| !is_name_byte(b)) {
            return Err(head_err(
                dialect,
                "command name",
                4 + i,
                ParseErrorKind::NotPrintable {
                    byte: name.get(i).copied().unwrap_or(0),
                },
            ));
        }
        let name_end = 4 + name_len;
        let Some(cmd) = Cmd::lookup(kind, name) else {
            return Ok(Telegram::Other(RawTelegram {
                kind,
                name: String::from_utf8_lossy(name).into_owned(),
                params: payload
                    .get(name_end.saturating_add(1)..)
                    .unwrap_or(&[])
                    .to_vec(),
            }));
        };
        let (_, _, label) = cmd.info();
        let mut r = Reader::new(dialect, payload, name_end, label)?;
        let t = match cmd {
            Cmd::SetAccessMode => Telegram::SetAccessMode(AccessRequest::parse(&mut r)?),
            Cmd::SetAccessModeReply => Telegram::SetAccessModeReply {
                success: r.bool8("login result (1 = success)")?,
            },
            Cmd::ReadScanConfig => Telegram::ReadScanConfig,
            Cmd::ScanConfig => Telegram::ScanConfig(ScanConfig::parse(&mut r)?),
            Cmd::SetScanConfig => Telegram::SetScanConfig(ScanConfig::parse(&mut r)?),
            Cmd::SetScanConfigReply => Telegram::SetScanConfigReply {
                status: ScanConfigStatus(r.u8("status code")?),
                config: ScanConfig::parse(&mut r)?,
            },
            Cmd::ReadOutputRange => Telegram::ReadOutputRange,
            Cmd::OutputRange => Telegram::OutputRange(OutputRange::parse(&mut r)?),
            Cmd::SetScanDataConfig => Telegram::SetScanDataConfig(ScanDataConfig::parse(&mut r)?),
            Cmd::SetScanDataConfigReply => Telegram::SetScanDataConfigReply,
            Cmd::StartMeasurement => Telegram::StartMeasurement,
            Cmd::StartMeasurementReply => Telegram::StartMeasurementReply {
                error: r.u8("error code (0 = no error)")?,
            },
            Cmd::StopMeasurement => Telegram::StopMeasurement,
            Cmd::StopMeasurementReply => Telegram::StopMeasurementReply {
                error: r.u8("error code (0 = no error)")?,
            },
            Cmd::ReadStatus => Telegram::ReadStatus,
            Cmd::Status => Telegram::Status(DeviceStatus::parse(&mut r)?),
            Cmd::Run => Telegram::Run,
            Cmd::RunReply => Telegram::RunReply {
                success: r.bool8("result (1 = success)")?,
            },
            Cmd::SubscribeScanData => Telegram::SubscribeScanData {
                enable: r.bool8("start/stop (1 = start)")?,
            },
            Cmd::SubscribeScanDataReply => Telegram::SubscribeScanDataReply {
                enabled: r.bool8("start/stop (1 = started)")?,
            },
            Cmd::PollScanData => Telegram::PollScanData,
            Cmd::ScanDataReply => Telegram::ScanDataReply(Box::new(ScanData::parse(&mut r)?)),
            Cmd::ScanDataEvent => Telegram::ScanDataEvent(Box::new(ScanData::parse(&mut r)?)),
            Cmd::SetColaDialect => Telegram::SetColaDialect(parse_dialect(&mut r)?),
            Cmd::SetColaDialectReply => Telegram::SetColaDialectReply,
            Cmd::SaveParameters => Telegram::SaveParameters,
            Cmd::SaveParametersReply => Telegram::SaveParametersReply {
                success: r.bool8("result (1 = success)")?,
            },
        };
        r.finish()?;
        Ok(t)
    }

    fn cmd(&self) -> Option<Cmd> {
        Some(match self {
            Telegram::SetAccessMode(_) => Cmd::SetAccessMode,
            Telegram::SetAccessModeReply { .. } => Cmd::SetAccessModeReply,
            Telegram::ReadScanConfig => Cmd::ReadScanConfig,
            Telegram::ScanConfig(_) => Cmd::ScanConfig,
            Telegram::SetScanConfig(_) => Cmd::SetScanConfig,
            Telegram::SetScanConfigReply { .. } => Cmd::SetScanConfigReply,
            Telegram::ReadOutputRange => Cmd::ReadOutputRange,
            Telegram::OutputRange(_) => Cmd::OutputRange,
            Telegram::SetScanDataConfig(_) => Cmd::SetScanDataConfig,
            Telegram::SetScanDataConfigReply => Cmd::SetScanDataConfigReply,
            Telegram::StartMeasurement => Cmd::StartMeasurement,
            Telegram::StartMeasurementReply { .. } => Cmd::StartMeasurementReply,
            Telegram::StopMeasurement => Cmd::StopMeasurement,
            Telegram::StopMeasurementReply { .. } => Cmd::StopMeasurementReply,
            Telegram::ReadStatus => Cmd::ReadStatus,
            Telegram::Status(_) => Cmd::Status,
            Telegram::Run => Cmd::Run,
            Telegram::RunReply { .. } => Cmd::RunReply,
            Telegram::SubscribeScanData { .. } => Cmd::SubscribeScanData,
            Telegram::SubscribeScanDataReply { .. } => Cmd::SubscribeScanDataReply,
            Telegram::PollScanData => Cmd::PollScanData,
            Telegram::ScanDataReply(_) => Cmd::ScanDataReply,
            Telegram::ScanDataEvent(_) => Cmd::ScanDataEvent,
            Telegram::SetColaDialect(_) => Cmd::SetColaDialect,
            Telegram::SetColaDialectReply => Cmd::SetColaDialectReply,
            Telegram::SaveParameters => Cmd::SaveParameters,
            Telegram::SaveParametersReply { .. } => Cmd::SaveParametersReply,
            Telegram::Error(_) | Telegram::Other(_) => return None,
        })
    }

    /// The command type.
    pub fn kind(&self) -> CommandType {
        match (self, self.cmd()) {
            (Telegram::Other(raw), _) => raw.kind,
            (_, Some(cmd)) => cmd.info().0,
            (_, None) => CommandType::Sfa,
        }
    }

    /// The command name (`""` for [`Telegram::Error`], which has none).
    pub fn name(&self) -> &str {
        match (self, self.cmd()) {
            (Telegram::Other(raw), _) => &raw.name,
            (_, Some(cmd)) => cmd.info().1,
            (_, None) => "",
        }
    }

    /// The scan carried by `sRA`/`sSN LMDscandata`, if this is one.
    pub fn scan_data(&self) -> Option<&ScanData> {
        match self {
            Telegram::ScanDataReply(s) | Telegram::ScanDataEvent(s) => Some(s),
            _ => None,
        }
    }

    /// Appends the payload (no framing) to `out`. On error `out` is left as it was.
    pub fn emit(&self, dialect: Dialect, out: &mut Vec<u8>) -> Result<(), EmitError> {
        let start = out.len();
        let result = self.emit_payload(dialect, out);
        if result.is_err() {
            out.truncate(start);
        }
        result
    }

    /// Appends the framed telegram to `out`, ready to be written to the socket. On error `out`
    /// is left as it was.
    ///
    /// ```
    /// use agv_cola::{AccessRequest, Dialect, Telegram};
    /// let mut out = Vec::new();
    /// Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT).emit_frame(Dialect::ColaB, &mut out).unwrap();
    /// assert_eq!(out, b"\x02\x02\x02\x02\x00\x00\x00\x17sMN SetAccessMode \x03\xF4\x72\x47\x44\xB3");
    /// ```
    pub fn emit_frame(&self, dialect: Dialect, out: &mut Vec<u8>) -> Result<(), EmitError> {
        let start = out.len();
        let result = self.emit_framed(dialect, out, start);
        if result.is_err() {
            out.truncate(start);
        }
        result
    }

    fn emit_framed(
        &self,
        dialect: Dialect,
        out: &mut Vec<u8>,
        start: usize,
    ) -> Result<(), EmitError> {
        match dialect {
            Dialect::ColaA => {
                out.push(STX);
                self.emit_payload(dialect, out)?;
                out.push(ETX);
            }
            Dialect::ColaB => {
                out.extend_from_slice(&[STX, STX, STX, STX, 0, 0, 0, 0]);
                let payload_start = start.saturating_add(COLA_B_HEADER_LEN);
                self.emit_payload(dialect, out)?;
                let n = out.len().saturating_sub(payload_start);
                let len = u32::try_from(n).map_err(|_| EmitError::TooLong {
                    field: "CoLa-B payload",
                    len: n,
                    max: u32::MAX as usize,
                })?;
                if let Some(slot) = out.get_mut(start.saturating_add(4)..payload_start) {
                    slot.copy_from_slice(&len.to_be_bytes());
                }
                let cs = checksum(out.get(payload_start..).unwrap_or(&[]));
                out.push(cs);
            }
        }
        Ok(())
    }

    fn emit_payload(&self, dialect: Dialect, out: &mut Vec<u8>) -> Result<(), EmitError> {
        match self {
            Telegram::Error(code) => {
                out.extend_from_slice(b"sFA");
                match dialect {
                    Dialect::ColaA => {
                        out.push(b' ');
                        push_hex(out, u64::from(code.0));
                    }
                    Dialect::ColaB => out.extend_from_slice(&code.0.to_be_bytes()),
                }
                return Ok(());
            }
            Telegram::Other(raw) => {
                if raw.name.is_empty() || !raw.name.bytes().all(is_name_byte) {
                    return Err(EmitError::InvalidName);
                }
                if dialect == Dialect::ColaA {
                    check_ascii_text("raw parameters", &raw.params)?;
                }
                out.extend_from_slice(raw.kind.as_str().as_bytes());
                out.push(b' ');
                out.extend_from_slice(raw.name.as_bytes());
                if !raw.params.is_empty() {
                    out.push(b' ');
                    out.extend_from_slice(&raw.params);
                }
                return Ok(());
            }
            _ => {}
        }
        out.extend_from_slice(self.kind().as_str().as_bytes());
        out.push(b' ');
        out.extend_from_slice(self.name().as_bytes());
        let mut w = Writer::new(dialect, out);
        match self {
            Telegram::SetAccessMode(a) => a.emit(&mut w),
            Telegram::SetAccessModeReply { success }
            | Telegram::RunReply { success }
            | Telegram::SaveParametersReply { success } => w.bool8(*success),
            Telegram::ReadScanConfig
            | Telegram::ReadOutputRange
            | Telegram::SetScanDataConfigReply
            | Telegram::StartMeasurement
            | Telegram::StopMeasurement
            | Telegram::ReadStatus
            | Telegram::Run
            | Telegram::PollScanData
            | Telegram::SetColaDialectReply
            | Telegram::SaveParameters => {}
            Telegram::ScanConfig(c) => c.emit(&mut w, Style::Hex),
            Telegram::SetScanConfig(c) => c.emit(&mut w, Style::Dec),
            Telegram::SetScanConfigReply { status, config } => {
                w.u8(status.0, Style::Hex);
                config.emit(&mut w, Style::Hex);
            }
            Telegram::OutputRange(o) => o.emit(&mut w),
            Telegram::SetScanDataConfig(c) => c.emit(&mut w),
            Telegram::StartMeasurementReply { error }
            | Telegram::StopMeasurementReply { error } => w.u8(*error, Style::Hex),
            Telegram::Status(s) => s.emit(&mut w)?,
            Telegram::SubscribeScanData { enable } => w.bool8(*enable),
            Telegram::SubscribeScanDataReply { enabled } => w.bool8(*enabled),
            Telegram::ScanDataReply(s) | Telegram::ScanDataEvent(s) => s.emit(&mut w)?,
            Telegram::SetColaDialect(d) => w.u8(
                match d {
                    Dialect::ColaA => 0,
                    Dialect::ColaB => 1,
                },
                Style::Hex,
            ),
            Telegram::Error(_) | Telegram::Other(_) => {}
        }
        Ok(())
    }
}

/// `sFA`: CoLa-A `sFA <hex code>`; CoLa-B `sFA` + u16 (sick_scan_xd `SopasBase` reads the code
/// at frame offset 11, i.e. right after `sFA`). A CoLa-B `sFA ` + u16 (with a space) is
/// accepted too.
fn parse_error_reply(dialect: Dialect, payload: &[u8]) -> Result<Telegram, ParseError> {
    const LABEL: &str = "sFA";
    const FIELD: &str = "SOPAS error code";
    match dialect {
        Dialect::ColaA => {
            let mut r = Reader::new(dialect, payload, 3, LABEL)?;
            let code = r.u16(FIELD)?;
            r.finish()?;
            Ok(Telegram::Error(SopasError(code)))
        }
        Dialect::ColaB => {
            let rest = payload.get(3..).unwrap_or(&[]);
            let code = match rest {
                [hi, lo] | [b' ', hi, lo] => [*hi, *lo],
                _ if rest.len() < 2 => {
                    return Err(ParseError {
                        dialect,
                        command: LABEL,
                        field: FIELD,
                        offset: 3,
                        kind: ParseErrorKind::Truncated {
                            needed: 2,
                            available: rest.len(),
                        },
                    });
                }
                _ => {
                    return Err(ParseError {
                        dialect,
                        command: LABEL,
                        field: "end of telegram",
                        offset: 5,
                        kind: ParseErrorKind::TrailingData {
                            len: rest.len().saturating_sub(2),
                        },
                    });
                }
            };
            Ok(Telegram::Error(SopasError(u16::from_be_bytes(code))))
        }
    }
}

#[cfg(test)]
mod test;
