//! Golden bytes for every modelled telegram, both dialects, parse and emit.

use super::*;
use crate::{
    Channel, ChannelName, DEFAULT_MAX_TELEGRAM, Deframer, DeviceState, Encoder, Event, Ident,
    Position, ScanTime, StatusDetails, frame,
};

fn show(b: &[u8]) -> String {
    b.escape_ascii().to_string()
}

/// `t` emits exactly `a` / `b` (payloads) and both parse back to `t`; the framed forms go
/// through a deframer.
fn golden(t: Telegram, a: &[u8], b: &[u8]) {
    for (dialect, bytes) in [(Dialect::ColaA, a), (Dialect::ColaB, b)] {
        let mut out = Vec::new();
        t.emit(dialect, &mut out).unwrap();
        assert_eq!(show(&out), show(bytes), "{dialect} emit of {t:?}");
        assert_eq!(
            Telegram::parse(dialect, bytes).unwrap(),
            t,
            "{dialect} parse of {}",
            show(bytes)
        );
        let mut framed = Vec::new();
        t.emit_frame(dialect, &mut framed).unwrap();
        let mut manual = Vec::new();
        frame(dialect, bytes, &mut manual).unwrap();
        assert_eq!(framed, manual);
        let mut d = Deframer::new(dialect, DEFAULT_MAX_TELEGRAM);
        d.push(&framed);
        assert_eq!(d.next_telegram(), Some(Ok(bytes)));
    }
}

fn cat(parts: &[&[u8]]) -> Vec<u8> {
    parts.concat()
}

const CFG_25HZ: ScanConfig = ScanConfig {
    frequency: 2500,
    sectors: 1,
    resolution: 5000,
    start_angle: -450_000,
    stop_angle: 2_250_000,
};

/// 2500, 1, 5000, -450000, 2250000 big-endian.
const CFG_25HZ_B: &[u8] =
    b"\x00\x00\x09\xC4\x00\x01\x00\x00\x13\x88\xFF\xF9\x22\x30\x00\x22\x55\x10";

#[test]
fn set_access_mode() {
    golden(
        Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT),
        b"sMN SetAccessMode 3 F4724744",
        b"sMN SetAccessMode \x03\xF4\x72\x47\x44",
    );
    // As clearpath and the capture write it, with a leading zero.
    assert_eq!(
        Telegram::parse(Dialect::ColaA, b"sMN SetAccessMode 03 F4724744").unwrap(),
        Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT)
    );
    // The full capture frame, checksum 0xB3.
    let mut out = Vec::new();
    Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT)
        .emit_frame(Dialect::ColaB, &mut out)
        .unwrap();
    assert_eq!(
        out,
        b"\x02\x02\x02\x02\x00\x00\x00\x17sMN SetAccessMode \x03\xF4\x72\x47\x44\xB3"
    );
}

#[test]
fn set_access_mode_reply() {
    golden(
        Telegram::SetAccessModeReply { success: true },
        b"sAN SetAccessMode 1",
        b"sAN SetAccessMode \x01",
    );
    golden(
        Telegram::SetAccessModeReply { success: false },
        b"sAN SetAccessMode 0",
        b"sAN SetAccessMode \x00",
    );
}

#[test]
fn scan_config_read_and_reply() {
    golden(
        Telegram::ReadScanConfig,
        b"sRN LMPscancfg",
        b"sRN LMPscancfg",
    );
    golden(
        Telegram::ScanConfig(CFG_25HZ),
        b"sRA LMPscancfg 9C4 1 1388 FFF92230 225510",
        &cat(&[b"sRA LMPscancfg ", CFG_25HZ_B]),
    );
}

#[test]
fn set_scan_config() {
    golden(
        Telegram::SetScanConfig(CFG_25HZ),
        b"sMN mLMPsetscancfg +2500 +1 +5000 -450000 +2250000",
        &cat(&[b"sMN mLMPsetscancfg ", CFG_25HZ_B]),
    );
    // sick_scan_xd's comment on convertAscii2BinaryCmd: 50 Hz, 0.5 deg, -45..225 deg.
    let cfg_50hz = ScanConfig {
        frequency: 5000,
        ..CFG_25HZ
    };
    let mut out = Vec::new();
    Telegram::SetScanConfig(cfg_50hz)
        .emit_frame(Dialect::ColaB, &mut out)
        .unwrap();
    let golden: &[u8] = &[
        0x02, 0x02, 0x02, 0x02, 0x00, 0x00, 0x00, 0x25, 0x73, 0x4D, 0x4E, 0x20, 0x6D, 0x4C, 0x4D,
        0x50, 0x73, 0x65, 0x74, 0x73, 0x63, 0x61, 0x6E, 0x63, 0x66, 0x67, 0x20, 0x00, 0x00, 0x13,
        0x88, 0x00, 0x01, 0x00, 0x00, 0x13, 0x88, 0xFF, 0xF9, 0x22, 0x30, 0x00, 0x22, 0x55, 0x10,
        0x21,
    ];
    assert_eq!(out, golden);
    // Hex is accepted in the request too (clearpath writes `%X`).
    assert_eq!(
        Telegram::parse(
            Dialect::ColaA,
            b"sMN mLMPsetscancfg 9C4 1 1388 FFF92230 225510"
        )
        .unwrap(),
        Telegram::SetScanConfig(CFG_25HZ)
    );
}

#[test]
fn set_scan_config_reply() {
    golden(
        Telegram::SetScanConfigReply {
            status: ScanConfigStatus::OK,
            config: CFG_25HZ,
        },
        b"sAN mLMPsetscancfg 0 9C4 1 1388 FFF92230 225510",
        &cat(&[b"sAN mLMPsetscancfg \x00", CFG_25HZ_B]),
    );
    let t = Telegram::parse(
        Dialect::ColaA,
        b"sAN mLMPsetscancfg 4 9C4 1 1388 FFF92230 225510",
    )
    .unwrap();
    let Telegram::SetScanConfigReply { status, .. } = t else {
        panic!("{t:?}")
    };
    assert!(!status.is_ok());
    assert_eq!(status.description(), "invalid scan area");
}

#[test]
fn output_range() {
    golden(
        Telegram::ReadOutputRange,
        b"sRN LMPoutputRange",
        b"sRN LMPoutputRange",
    );
    golden(
        Telegram::OutputRange(OutputRange {
            sectors: 1,
            resolution: 5000,
            start_angle: -450_000,
            stop_angle: 2_250_000,
        }),
        b"sRA LMPoutputRange 1 1388 FFF92230 225510",
        b"sRA LMPoutputRange \x00\x01\x00\x00\x13\x88\xFF\xF9\x22\x30\x00\x22\x55\x10",
    );
}

#[test]
fn scan_data_config() {
    let cfg = ScanDataConfig {
        output_channel: 1,
        remission: false,
        remission_16bit: false,
        remission_unit: 0,
        encoder: 0,
        position: false,
        device_name: false,
        comment: false,
        time: true,
        output_interval: 1,
    };
    // PROTOCOLS.md: binary `01 00 00 00 00 00 00 00 00 00 01 00 01`.
    golden(
        Telegram::SetScanDataConfig(cfg),
        b"sWN LMDscandatacfg 1 0 0 0 0 0 0 0 0 0 1 +1",
        b"sWN LMDscandatacfg \x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x01\x00\x01",
    );
    // clearpath's format: `%02X 00 %d %d 0 %02X 00 %d %d 0 %d +%d`.
    assert_eq!(
        Telegram::parse(
            Dialect::ColaA,
            b"sWN LMDscandatacfg 03 00 1 1 0 01 00 0 1 0 1 +10"
        )
        .unwrap(),
        Telegram::SetScanDataConfig(ScanDataConfig {
            output_channel: 3,
            remission: true,
            remission_16bit: true,
            encoder: 1,
            device_name: true,
            output_interval: 10,
            ..cfg
        })
    );
    golden(
        Telegram::SetScanDataConfigReply,
        b"sWA LMDscandatacfg",
        b"sWA LMDscandatacfg",
    );
}

#[test]
fn start_stop_measurement() {
    golden(
        Telegram::StartMeasurement,
        b"sMN LMCstartmeas",
        b"sMN LMCstartmeas",
    );
    golden(
        Telegram::StartMeasurementReply { error: 0 },
        b"sAN LMCstartmeas 0",
        b"sAN LMCstartmeas \x00",
    );
    golden(
        Telegram::StopMeasurement,
        b"sMN LMCstopmeas",
        b"sMN LMCstopmeas",
    );
    golden(
        Telegram::StopMeasurementReply { error: 0 },
        b"sAN LMCstopmeas 0",
        b"sAN LMCstopmeas \x00",
    );
}

#[test]
fn status() {
    golden(Telegram::ReadStatus, b"sRN STlms", b"sRN STlms");
    // LMS500 manual example.
    golden(
        Telegram::Status(DeviceStatus {
            state: DeviceState::READY_FOR_MEASUREMENT,
            details: StatusDetails::Decoded {
                temperature_flag: false,
                time: b"00:00:00".to_vec(),
                date: b"01.01.06".to_vec(),
                leds: [0; 3],
            },
        }),
        b"sRA STlms 7 0 8 00:00:00 8 01.01.06 0 0 0",
        &cat(&[
            b"sRA STlms \x00\x07\x00\x00\x0800:00:00\x00\x0801.01.06",
            &[0; 12],
        ]),
    );
    // Anything else after the state is kept verbatim, the state is still decoded.
    let t = Telegram::parse(Dialect::ColaA, b"sRA STlms 3 0 X").unwrap();
    assert_eq!(
        t,
        Telegram::Status(DeviceStatus {
            state: DeviceState::IDLE,
            details: StatusDetails::Raw(b" 0 X".to_vec()),
        })
    );
    let mut out = Vec::new();
    t.emit(Dialect::ColaA, &mut out).unwrap();
    assert_eq!(out, b"sRA STlms 3 0 X");
    golden(
        Telegram::Status(DeviceStatus {
            state: DeviceState(6),
            details: StatusDetails::Raw(Vec::new()),
        }),
        b"sRA STlms 6",
        b"sRA STlms \x00\x06",
    );
}

#[test]
fn run() {
    golden(Telegram::Run, b"sMN Run", b"sMN Run");
    golden(
        Telegram::RunReply { success: true },
        b"sAN Run 1",
        b"sAN Run \x01",
    );
}

#[test]
fn scan_data_subscription_and_poll() {
    golden(
        Telegram::SubscribeScanData { enable: true },
        b"sEN LMDscandata 1",
        b"sEN LMDscandata \x01",
    );
    golden(
        Telegram::SubscribeScanData { enable: false },
        b"sEN LMDscandata 0",
        b"sEN LMDscandata \x00",
    );
    golden(
        Telegram::SubscribeScanDataReply { enabled: true },
        b"sEA LMDscandata 1",
        b"sEA LMDscandata \x01",
    );
    golden(
        Telegram::SubscribeScanDataReply { enabled: false },
        b"sEA LMDscandata 0",
        b"sEA LMDscandata \x00",
    );
    golden(
        Telegram::PollScanData,
        b"sRN LMDscandata",
        b"sRN LMDscandata",
    );
    // TiM781 manual: binary poll, checksum 0x05.
    let mut out = Vec::new();
    Telegram::PollScanData
        .emit_frame(Dialect::ColaB, &mut out)
        .unwrap();
    assert_eq!(out, b"\x02\x02\x02\x02\x00\x00\x00\x0FsRN LMDscandata\x05");
}

#[test]
fn cola_dialect_switch_and_save() {
    golden(
        Telegram::SetColaDialect(Dialect::ColaB),
        b"sWN EIHstCola 1",
        b"sWN EIHstCola \x01",
    );
    golden(
        Telegram::SetColaDialect(Dialect::ColaA),
        b"sWN EIHstCola 0",
        b"sWN EIHstCola \x00",
    );
    golden(
        Telegram::SetColaDialectReply,
        b"sWA EIHstCola",
        b"sWA EIHstCola",
    );
    let e = Telegram::parse(Dialect::ColaA, b"sWN EIHstCola 2").unwrap_err();
    assert_eq!(e.offset, 14);
    assert!(matches!(
        e.kind,
        ParseErrorKind::InvalidValue { value: 2, .. }
    ));
    golden(
        Telegram::SaveParameters,
        b"sMN mEEwriteall",
        b"sMN mEEwriteall",
    );
    golden(
        Telegram::SaveParametersReply { success: true },
        b"sAN mEEwriteall 1",
        b"sAN mEEwriteall \x01",
    );
}

#[test]
fn error_reply() {
    golden(
        Telegram::Error(SopasError::ACCESS_DENIED),
        b"sFA 1",
        b"sFA\x00\x01",
    );
    golden(Telegram::Error(SopasError(0x1A)), b"sFA 1A", b"sFA\x00\x1A");
    assert_eq!(
        Telegram::parse(Dialect::ColaB, b"sFA \x00\x03").unwrap(),
        Telegram::Error(SopasError::UNKNOWN_VARIABLE)
    );
    assert_eq!(Telegram::Error(SopasError(3)).name(), "");
    assert_eq!(Telegram::Error(SopasError(3)).kind(), CommandType::Sfa);
    let e = Telegram::parse(Dialect::ColaB, b"sFA\x00").unwrap_err();
    assert!(matches!(
        e.kind,
        ParseErrorKind::Truncated {
            needed: 2,
            available: 1
        }
    ));
}

#[test]
fn unknown_commands_are_kept_raw() {
    golden(
        Telegram::Other(RawTelegram {
            kind: CommandType::Srn,
            name: "DeviceIdent".into(),
            params: Vec::new(),
        }),
        b"sRN DeviceIdent",
        b"sRN DeviceIdent",
    );
    golden(
        Telegram::Other(RawTelegram {
            kind: CommandType::Swn,
            name: "LMPoutputRange".into(),
            params: b"1 1388 0 DBBA0".to_vec(),
        }),
        b"sWN LMPoutputRange 1 1388 0 DBBA0",
        b"sWN LMPoutputRange 1 1388 0 DBBA0",
    );
    let raw = Telegram::Other(RawTelegram {
        kind: CommandType::Smn,
        name: "x".into(),
        params: b"\x02".to_vec(),
    });
    assert!(matches!(
        raw.emit(Dialect::ColaA, &mut Vec::new()),
        Err(EmitError::ControlByte { .. })
    ));
    let bad = Telegram::Other(RawTelegram {
        kind: CommandType::Smn,
        name: "has space".into(),
        params: Vec::new(),
    });
    assert_eq!(
        bad.emit(Dialect::ColaB, &mut Vec::new()),
        Err(EmitError::InvalidName)
    );
}

#[test]
fn command_table_is_consistent() {
    for cmd in Cmd::ALL {
        let (kind, name, label) = cmd.info();
        assert_eq!(Cmd::lookup(kind, name.as_bytes()), Some(cmd));
        assert_eq!(label, format!("{kind} {name}"));
    }
}

#[test]
fn header_errors_name_the_field() {
    let e = Telegram::parse(Dialect::ColaA, b"xRN Foo").unwrap_err();
    assert_eq!(
        e.to_string(),
        "CoLa-A telegram: command type at payload byte 0 (frame byte 1): unknown command type \"xRN\" (expected sRN, sRA, sWN, sWA, sMN, sAN, sMA, sEN, sEA, sSN or sFA)"
    );
    assert!(matches!(
        Telegram::parse(Dialect::ColaA, b"sR").unwrap_err().kind,
        ParseErrorKind::UnknownCommandType { .. }
    ));
    assert_eq!(
        Telegram::parse(Dialect::ColaA, b"sRN").unwrap_err().kind,
        ParseErrorKind::MissingName
    );
    assert_eq!(
        Telegram::parse(Dialect::ColaA, b"sRN  x").unwrap_err().kind,
        ParseErrorKind::MissingName
    );
    assert_eq!(
        Telegram::parse(Dialect::ColaA, b"sRNx").unwrap_err().kind,
        ParseErrorKind::ExpectedSpace { got: b'x' }
    );
    assert_eq!(
        Telegram::parse(Dialect::ColaB, b"sRN Fo\x01")
            .unwrap_err()
            .kind,
        ParseErrorKind::NotPrintable { byte: 1 }
    );
}

#[test]
fn parameter_errors_name_field_and_offset() {
    let e = Telegram::parse(Dialect::ColaA, b"sAN Run 1 2").unwrap_err();
    assert_eq!(e.kind, ParseErrorKind::TrailingData { len: 1 });
    assert_eq!(e.offset, 10);
    let e = Telegram::parse(Dialect::ColaA, b"sAN Run").unwrap_err();
    assert_eq!(e.kind, ParseErrorKind::MissingToken);
    assert_eq!(e.command, "sAN Run");
    let e = Telegram::parse(Dialect::ColaA, b"sMN SetAccessMode 3 F47Z4744").unwrap_err();
    assert_eq!(
        e.to_string(),
        "CoLa-A sMN SetAccessMode: password hash at payload byte 20 (frame byte 21): \"F47Z4744\" is not a number (CoLa-A numbers are bare hex, or decimal with a leading + or -)"
    );
    let e = Telegram::parse(Dialect::ColaB, b"sMN SetAccessMode \x03\xF4\x72").unwrap_err();
    assert_eq!(
        e.to_string(),
        "CoLa-B sMN SetAccessMode: password hash at payload byte 19 (frame byte 27): truncated (needs 4 bytes, 2 left in the payload)"
    );
    let e = Telegram::parse(Dialect::ColaB, b"sAN Run\x01").unwrap_err();
    assert_eq!(e.kind, ParseErrorKind::NotPrintable { byte: 1 });
    let e = Telegram::parse(Dialect::ColaB, b"sAN Run \x01\x00").unwrap_err();
    assert_eq!(e.kind, ParseErrorKind::TrailingData { len: 1 });
}

// ---------------------------------------------------------------------------------------------
// LMDscandata

/// The capture's header (PROTOCOLS.md §1) with one DIST1 channel of 541 values.
fn capture_scan() -> ScanData {
    ScanData {
        version: 1,
        device_number: 1,
        serial_number: 0x0114_097A,
        device_status: [1, 0],
        telegram_counter: 0xF768,
        scan_counter: 4,
        time_since_startup_us: 1_948_810_585,
        time_of_transmission_us: 1_948_813_715,
        inputs: [0, 0],
        outputs: [1, 0],
        reserved: 0,
        scan_frequency: 5000,
        measurement_frequency: 360,
        encoders: Vec::new(),
        channels16: vec![Channel {
            name: ChannelName::DIST1,
            scale: 1.0,
            offset: 0.0,
            start_angle: -450_000,
            step: 5000,
            values: (0..541u32)
                .map(|i| (500 + i * 37 % 20_000) as u16)
                .collect(),
        }],
        channels8: Vec::new(),
        position: None,
        device_name: None,
        comment: None,
        time: None,
        event: None,
    }
}

/// The same scan, written byte by byte from the PROTOCOLS.md table.
fn capture_scan_frame() -> Vec<u8> {
    let mut p: Vec<u8> = Vec::new();
    p.extend_from_slice(b"sSN LMDscandata ");
    p.extend_from_slice(&[0x00, 0x01]); // version
    p.extend_from_slice(&[0x00, 0x01]); // device number
    p.extend_from_slice(&[0x01, 0x14, 0x09, 0x7A]); // serial
    p.extend_from_slice(&[0x01, 0x00]); // status
    p.extend_from_slice(&[0xF7, 0x68]); // telegram counter
    p.extend_from_slice(&[0x00, 0x04]); // scan counter
    p.extend_from_slice(&1_948_810_585u32.to_be_bytes());
    p.extend_from_slice(&1_948_813_715u32.to_be_bytes());
    p.extend_from_slice(&[0x00, 0x00]); // inputs
    p.extend_from_slice(&[0x01, 0x00]); // outputs
    p.extend_from_slice(&[0x00, 0x00]); // reserved
    p.extend_from_slice(&[0x00, 0x00, 0x13, 0x88]); // 5000
    p.extend_from_slice(&[0x00, 0x00, 0x01, 0x68]); // 360
    p.extend_from_slice(&[0x00, 0x00]); // encoders
    p.extend_from_slice(&[0x00, 0x01]); // 16-bit channels
    p.extend_from_slice(b"DIST1");
    p.extend_from_slice(&[0x3F, 0x80, 0x00, 0x00]);
    p.extend_from_slice(&[0x00, 0x00, 0x00, 0x00]);
    p.extend_from_slice(&[0xFF, 0xF9, 0x22, 0x30]);
    p.extend_from_slice(&[0x13, 0x88]);
    p.extend_from_slice(&[0x02, 0x1D]);
    for i in 0..541u32 {
        p.extend_from_slice(&((500 + i * 37 % 20_000) as u16).to_be_bytes());
    }
    p.extend_from_slice(&[0; 12]); // 8-bit channels, position, name, comment, time, event
    let mut f = vec![2, 2, 2, 2];
    f.extend_from_slice(&(p.len() as u32).to_be_bytes());
    let cs = p.iter().fold(0u8, |a, b| a ^ b);
    f.extend_from_slice(&p);
    f.push(cs);
    f
}

#[test]
fn scan_data_cola_b_matches_protocols_offsets() {
    let t = Telegram::ScanDataEvent(Box::new(capture_scan()));
    let mut f = Vec::new();
    t.emit_frame(Dialect::ColaB, &mut f).unwrap();
    assert_eq!(f, capture_scan_frame());

    let be16 = |o: usize| u16::from_be_bytes([f[o], f[o + 1]]);
    let be32 = |o: usize| u32::from_be_bytes([f[o], f[o + 1], f[o + 2], f[o + 3]]);
    assert_eq!(&f[8..24], b"sSN LMDscandata ");
    assert_eq!(be16(24), 1, "version");
    assert_eq!(be16(26), 1, "device number");
    assert_eq!(be32(28), 0x0114_097A, "serial");
    assert_eq!(&f[32..34], &[1, 0], "status");
    assert_eq!(be16(34), 0xF768, "telegram counter");
    assert_eq!(be16(36), 4, "scan counter");
    assert_eq!(be32(38), 1_948_810_585, "time since start-up");
    assert_eq!(be32(42), 1_948_813_715, "time of transmission");
    assert_eq!(&f[46..48], &[0, 0], "inputs");
    assert_eq!(&f[48..50], &[1, 0], "outputs");
    assert_eq!(be16(50), 0, "reserved");
    assert_eq!(be32(52), 5000, "scan frequency");
    assert_eq!(be32(56), 360, "measurement frequency");
    assert_eq!(be16(60), 0, "encoders");
    assert_eq!(be16(62), 1, "16-bit channels");
    assert_eq!(&f[64..69], b"DIST1");
    assert_eq!(be32(69), 0x3F80_0000, "scale 1.0");
    assert_eq!(be32(73), 0, "offset");
    assert_eq!(be32(77) as i32, -450_000, "start angle");
    assert_eq!(be16(81), 5000, "step");
    assert_eq!(be16(83), 541, "count");
    let tail = 85 + 541 * 2;
    assert_eq!(&f[tail..tail + 12], &[0; 12]);
    assert_eq!(f.len(), tail + 12 + 1, "ends with the checksum byte");
    assert_eq!(be32(4) as usize, f.len() - 9);

    // And back, through the deframer 7 bytes at a time.
    let mut d = Deframer::new(Dialect::ColaB, DEFAULT_MAX_TELEGRAM);
    let mut parsed = Vec::new();
    for chunk in f.chunks(7) {
        d.push(chunk);
        while let Some(p) = d.next_telegram() {
            parsed.push(Telegram::parse(Dialect::ColaB, p.unwrap()).unwrap());
        }
    }
    assert_eq!(parsed, [t]);
    let scan = parsed[0].scan_data().unwrap();
    let dist = scan.first_distance_channel().unwrap();
    assert_eq!(dist.angle_deg(0), -45.0);
    assert_eq!(dist.angle_deg(540), 225.0);
    assert_eq!(dist.distance_m(1), Some(0.537));
}

#[test]
fn scan_data_poll_reply_is_sra() {
    let t = Telegram::ScanDataReply(Box::new(capture_scan()));
    let mut p = Vec::new();
    t.emit(Dialect::ColaB, &mut p).unwrap();
    assert!(p.starts_with(b"sRA LMDscandata \x00\x01"));
    assert_eq!(Telegram::parse(Dialect::ColaB, &p).unwrap(), t);
}

/// A scan with every optional part present.
fn full_scan() -> ScanData {
    ScanData {
        version: 1,
        device_number: 1,
        serial_number: 0x0114_097A,
        device_status: [0, 0],
        telegram_counter: 0xF768,
        scan_counter: 4,
        time_since_startup_us: 1_948_810_585,
        time_of_transmission_us: 1_948_813_715,
        inputs: [0, 0],
        outputs: [1, 0],
        reserved: 0,
        scan_frequency: 5000,
        measurement_frequency: 360,
        encoders: vec![Encoder {
            position: 0x1234,
            speed: 7,
        }],
        channels16: vec![Channel {
            name: ChannelName::DIST1,
            scale: 1.0,
            offset: 0.0,
            start_angle: -450_000,
            step: 5000,
            values: vec![500, 1000, 0],
        }],
        channels8: vec![Channel {
            name: ChannelName::RSSI1,
            scale: 1.5,
            offset: -2.0,
            start_angle: -450_000,
            step: 5000,
            values: vec![255, 128, 0],
        }],
        position: Some(Position {
            x: 1.0,
            y: 0.25,
            z: 0.0,
            x_rotation: 0.0,
            y_rotation: 0.0,
            z_rotation: -2.0,
            rotation_type: 3,
            name_flag: 0,
        }),
        device_name: Some(b"LMS 151".to_vec()),
        comment: Some(b"abc".to_vec()),
        time: Some(ScanTime {
            year: 2024,
            month: 3,
            day: 29,
            hour: 12,
            minute: 34,
            second: 56,
            microsecond: 500_000,
        }),
        event: Some(Event {
            kind: Ident::FDIN,
            encoder_position: 16,
            time_us: 32,
            angle: -1,
        }),
    }
}

#[test]
fn scan_data_cola_a_golden_with_every_block() {
    let ascii: &[u8] =
        b"sSN LMDscandata 1 1 114097A 0 0 F768 4 74287D59 74288993 0 0 1 0 0 1388 168 \
1 1234 7 \
1 DIST1 3F800000 00000000 FFF92230 1388 3 1F4 3E8 0 \
1 RSSI1 3FC00000 C0000000 FFF92230 1388 3 FF 80 0 \
1 3F800000 3E800000 00000000 00000000 00000000 C0000000 3 0 \
1 7 LMS 151 \
1 3 abc \
1 7E8 3 1D C 22 38 7A120 \
1 FDIN 10 20 FFFFFFFF";
    let binary = cat(&[
        b"sSN LMDscandata ",
        b"\x00\x01\x00\x01\x01\x14\x09\x7A\x00\x00\xF7\x68\x00\x04",
        &1_948_810_585u32.to_be_bytes(),
        &1_948_813_715u32.to_be_bytes(),
        b"\x00\x00\x01\x00\x00\x00\x00\x00\x13\x88\x00\x00\x01\x68",
        b"\x00\x01\x00\x00\x12\x34\x00\x07",
        b"\x00\x01DIST1\x3F\x80\x00\x00\x00\x00\x00\x00\xFF\xF9\x22\x30\x13\x88\x00\x03",
        b"\x01\xF4\x03\xE8\x00\x00",
        b"\x00\x01RSSI1\x3F\xC0\x00\x00\xC0\x00\x00\x00\xFF\xF9\x22\x30\x13\x88\x00\x03",
        b"\xFF\x80\x00",
        b"\x00\x01\x3F\x80\x00\x00\x3E\x80\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\xC0\x00\x00\x00\x03\x00",
        b"\x00\x01\x00\x07LMS 151",
        b"\x00\x01\x00\x03abc",
        b"\x00\x01\x07\xE8\x03\x1D\x0C\x22\x38\x00\x07\xA1\x20",
        b"\x00\x01FDIN\x00\x00\x00\x10\x00\x00\x00\x20\xFF\xFF\xFF\xFF",
    ]);
    golden(
        Telegram::ScanDataEvent(Box::new(full_scan())),
        ascii,
        &binary,
    );
    let rssi = &full_scan().channels8[0];
    assert_eq!(rssi.scaled(0), Some(255.0 * 1.5 - 2.0));
}

#[test]
fn scan_data_cola_a_as_devices_write_it() {
    // Shape of a real TiM/LMS ASCII scan: leading zeros in floats, single spaces, then the
    // 8-bit channel count and the five tail flags, here with a device name.
    let ascii = b"sRA LMDscandata 1 1 1078AAA 0 0 BFD BFF CFACE0D CFAE156 0 0 1 0 0 5DC A2 0 1 DIST1 3F800000 00000000 FFF92230 D05 3 32B 24B 257 0 0 1 7 Daniyal 0 0 0";
    let t = Telegram::parse(Dialect::ColaA, ascii).unwrap();
    let s = t.scan_data().unwrap();
    assert_eq!(s.scan_frequency, 1500);
    assert_eq!(s.measurement_frequency, 0xA2);
    assert_eq!(s.outputs, [1, 0]);
    assert_eq!(s.channels16[0].values, [0x32B, 0x24B, 0x257]);
    assert_eq!(s.channels16[0].step, 0xD05);
    assert_eq!(s.device_name.as_deref(), Some(&b"Daniyal"[..]));
    let mut out = Vec::new();
    t.emit(Dialect::ColaA, &mut out).unwrap();
    assert_eq!(show(&out), show(ascii));
}

#[test]
fn scan_data_errors() {
    let mut p = Vec::new();
    Telegram::ScanDataEvent(Box::new(capture_scan()))
        .emit(Dialect::ColaB, &mut p)
        .unwrap();
    // Cut in the middle of the values.
    let e = Telegram::parse(Dialect::ColaB, &p[..300]).unwrap_err();
    assert_eq!(e.field, "16-bit channel value");
    assert_eq!(e.command, "sSN LMDscandata");
    // A flag that is neither 0 nor 1.
    let mut bad = p.clone();
    let n = bad.len();
    bad[n - 9] = 2; // position flag low byte
    let e = Telegram::parse(Dialect::ColaB, &bad).unwrap_err();
    assert_eq!(e.field, "position flag");
    assert_eq!(e.offset, n - 10);
    assert!(matches!(
        e.kind,
        ParseErrorKind::InvalidValue { value: 0x0002, .. }
    ));
    // A count far larger than the telegram does not allocate and fails cleanly.
    let mut huge = p[..54].to_vec(); // up to and including the encoder count
    huge.extend_from_slice(
        b"\x00\x01DIST1\x3F\x80\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x13\x88\xFF\xFF\x00\x01",
    );
    let e = Telegram::parse(Dialect::ColaB, &huge).unwrap_err();
    assert!(matches!(
        e.kind,
        ParseErrorKind::Truncated { needed: 2, .. }
    ));
    // Channel names must be 5 printable characters.
    let e = Telegram::parse(
        Dialect::ColaA,
        b"sSN LMDscandata 1 1 1 0 0 1 1 1 1 0 0 0 0 0 1 1 0 1 DIST 3F800000 0 0 1 0 0 0 0 0 0 0",
    )
    .unwrap_err();
    assert_eq!(
        e.kind,
        ParseErrorKind::WrongLength {
            expected: 5,
            got: 4
        }
    );
    // Trailing bytes after the event flag.
    let mut long = p.clone();
    long.push(0);
    let e = Telegram::parse(Dialect::ColaB, &long).unwrap_err();
    assert_eq!(e.kind, ParseErrorKind::TrailingData { len: 1 });
}

#[test]
fn scan_data_emit_errors_leave_buffer_untouched() {
    let mut s = capture_scan();
    s.channels16[0].values = vec![0; 70_000];
    let mut out = b"keep".to_vec();
    let e = Telegram::ScanDataEvent(Box::new(s.clone()))
        .emit_frame(Dialect::ColaB, &mut out)
        .unwrap_err();
    assert_eq!(
        e,
        EmitError::TooLong {
            field: "values of a 16-bit channel",
            len: 70_000,
            max: 65_535
        }
    );
    assert_eq!(out, b"keep");
    s.channels16[0].values = vec![1];
    s.comment = Some(b"a\x03b".to_vec());
    assert!(matches!(
        Telegram::ScanDataEvent(Box::new(s.clone())).emit(Dialect::ColaA, &mut out),
        Err(EmitError::ControlByte {
            field: "comment",
            byte: 3,
            index: 1
        })
    ));
    assert_eq!(out, b"keep");
    // CoLa-B carries any bytes.
    Telegram::ScanDataEvent(Box::new(s))
        .emit(Dialect::ColaB, &mut out)
        .unwrap();
}
