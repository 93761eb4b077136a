//! `agv decode lms`: captures built with the codec and the emulated LMS151, in both dialects,
//! with garbage between the frames.

use agv_cola::{AccessRequest, CommandType, Dialect, FrameError, RawTelegram, ScanData, Telegram};
use agv_devices::lms151::{Lms151, Lms151Config};
use serde_json::Value;

use super::{agv, assert_one_line_error, json_lines, stderr, write_tmp_bytes};

/// A capture of both directions: login, start-up, two scans of the stream and an unknown
/// command, as the emulated device answers them; garbage before, between and after frames.
/// Returns the bytes and the telegrams in order.
fn session(dialect: Dialect) -> (Vec<u8>, Vec<Telegram>) {
    fn exchange(dev: &mut Lms151, telegrams: &mut Vec<Telegram>, now: f64, request: Telegram) {
        let reply = dev.handle(now, &request);
        telegrams.push(request);
        telegrams.push(reply);
    }
    let mut dev = Lms151::new(Lms151Config::default());
    let mut telegrams = Vec::new();
    let t = &mut telegrams;
    exchange(
        &mut dev,
        t,
        0.0,
        Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT),
    );
    exchange(&mut dev, t, 0.0, Telegram::StartMeasurement);
    exchange(&mut dev, t, 0.5, Telegram::ReadStatus);
    exchange(
        &mut dev,
        t,
        0.5,
        Telegram::SubscribeScanData { enable: true },
    );
    let ranges: Vec<f32> = (0..541).map(|i| 1.0 + i as f32 * 0.01).collect();
    let rssi: Vec<u16> = (0..541).map(|i| 100 + i as u16).collect();
    t.push(dev.scan(0.54, &ranges, &rssi));
    t.push(dev.scan(0.58, &ranges[..100], &[]));
    // A polled scan (`sRA LMDscandata`), then a command the device does not model: `sFA`.
    exchange(&mut dev, t, 0.6, Telegram::PollScanData);
    exchange(
        &mut dev,
        t,
        0.6,
        Telegram::Other(RawTelegram {
            kind: CommandType::Srn,
            name: "DeviceIdent".into(),
            params: Vec::new(),
        }),
    );

    let mut bytes = b"\xff\x00garbage".to_vec();
    for (i, t) in telegrams.iter().enumerate() {
        Lms151::frame(dialect, t, &mut bytes);
        if i % 3 == 1 {
            bytes.extend_from_slice(b"\r\n\x00noise\x7f");
        }
    }
    bytes.extend_from_slice(b"trailing garbage");
    (bytes, telegrams)
}

fn command(t: &Telegram) -> String {
    if t.name().is_empty() {
        t.kind().to_string()
    } else {
        format!("{} {}", t.kind(), t.name())
    }
}

/// Every field of a scan as the decoder must print it.
fn assert_scan(json: &Value, scan: &ScanData) {
    assert_eq!(json["version"], scan.version);
    assert_eq!(json["device_number"], scan.device_number);
    assert_eq!(json["serial_number"], scan.serial_number);
    assert_eq!(json["device_status"], serde_json::json!(scan.device_status));
    assert_eq!(json["telegram_counter"], scan.telegram_counter);
    assert_eq!(json["scan_counter"], scan.scan_counter);
    assert_eq!(json["time_since_startup_us"], scan.time_since_startup_us);
    assert_eq!(
        json["time_of_transmission_us"],
        scan.time_of_transmission_us
    );
    assert_eq!(json["inputs"], serde_json::json!(scan.inputs));
    assert_eq!(json["outputs"], serde_json::json!(scan.outputs));
    assert_eq!(json["scan_frequency"], scan.scan_frequency);
    assert_eq!(json["measurement_frequency"], scan.measurement_frequency);
    assert_eq!(json["encoders"], serde_json::json!([]));
    let channels = json["channels16"].as_array().expect("channels16");
    assert_eq!(channels.len(), scan.channels16.len());
    for (c, want) in channels.iter().zip(&scan.channels16) {
        assert_eq!(c["name"], want.name.as_str());
        assert_eq!(c["scale"], f64::from(want.scale));
        assert_eq!(c["offset"], f64::from(want.offset));
        assert_eq!(c["start_angle_deg"], want.angle_deg(0));
        assert_eq!(c["start_angle_deg"], -45.0);
        assert_eq!(c["step_deg"], 0.5);
        assert_eq!(c["count"], want.values.len());
        assert_eq!(c["values"], serde_json::json!(want.values));
    }
    assert_eq!(json["channels8"], serde_json::json!([]));
}

#[test]
fn both_dialects_decode_every_telegram_with_garbage_between() {
    for dialect in [Dialect::ColaA, Dialect::ColaB] {
        let (bytes, telegrams) = session(dialect);
        let path = write_tmp_bytes(&format!("session-{dialect}.bin"), &bytes);
        let out = agv(&["decode", "lms", path.to_str().unwrap()]);
        assert!(out.status.success(), "{dialect}: {out:?}");
        assert!(stderr(&out).is_empty(), "{dialect}: {}", stderr(&out));
        let lines = json_lines(&out);
        assert_eq!(lines.len(), telegrams.len(), "{dialect}");
        let mut scans = 0;
        for (i, (json, t)) in lines.iter().zip(&telegrams).enumerate() {
            assert_eq!(json["index"], i + 1, "{dialect}: {json}");
            assert_eq!(json["dialect"], dialect.name());
            assert_eq!(json["command"], command(t), "{dialect}: {json}");
            assert!(json.get("error").is_none(), "{dialect}: {json}");
            match t.scan_data() {
                Some(scan) => {
                    assert_scan(json, scan);
                    scans += 1;
                }
                None => assert!(
                    json.get("body").is_some()
                        || json.get("sopas_error").is_some()
                        || json.get("params_hex").is_some(),
                    "{dialect}: {json}"
                ),
            }
        }
        // Two of the stream, one polled.
        assert_eq!(scans, 3, "{dialect}");
        // Replies print their fields; the unknown command's error reply names the code.
        assert_eq!(lines[1]["body"], "SetAccessModeReply { success: true }");
        let unknown = &lines[telegrams.len() - 2];
        assert_eq!(unknown["command"], "sRN DeviceIdent");
        assert_eq!(unknown["params_hex"], "");
        let sfa = lines.last().unwrap();
        assert_eq!(sfa["command"], "sFA");
        assert_eq!(sfa["sopas_error"]["code"], 3, "{sfa}");
        assert!(sfa["sopas_error"]["description"].is_string(), "{sfa}");
        // The second scan: 100 echoes, the other 441 beams without echo (0); the polled
        // scan repeats it.
        let second = telegrams
            .iter()
            .position(|t| t.scan_data().is_some_and(|s| s.scan_counter == 1))
            .unwrap();
        let values = &lines[second]["channels16"][0]["values"];
        assert_eq!(values.as_array().unwrap().len(), 541);
        assert_eq!(values[99], 1990);
        assert_eq!(values[100], 0);
        assert_eq!(lines[second + 2]["command"], "sRA LMDscandata");
        assert_eq!(lines[second + 2]["channels16"], lines[second]["channels16"]);
    }
}

#[test]
fn bad_frames_are_reported_with_the_codec_message_and_decoding_goes_on() {
    // CoLa-B: a scan whose checksum is corrupted, between good telegrams.
    let (good, _) = session(Dialect::ColaB);
    let mut scan = Vec::new();
    let mut dev = Lms151::new(Lms151Config::default());
    Lms151::frame(Dialect::ColaB, &dev.scan(1.0, &[2.0; 541], &[]), &mut scan);
    let want = *scan.last().unwrap();
    *scan.last_mut().unwrap() ^= 0x5A;
    let mut bytes = good.clone();
    bytes.extend_from_slice(&scan);
    bytes.extend_from_slice(&good);
    let path = write_tmp_bytes("bad-checksum.bin", &bytes);
    let out = agv(&["decode", "lms", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let lines = json_lines(&out);
    let errors: Vec<&Value> = lines.iter().filter(|l| l.get("error").is_some()).collect();
    assert_eq!(errors.len(), 1, "{lines:?}");
    let message = FrameError::ChecksumMismatch {
        got: want ^ 0x5A,
        want,
    }
    .to_string();
    assert_eq!(errors[0]["error"], message);
    // Everything before and after the bad frame decoded: 2 x the session's telegrams.
    assert_eq!(lines.len(), 2 * session(Dialect::ColaB).1.len() + 1);
    let err = stderr(&out);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("1 of") && err.contains("did not decode"),
        "{err}"
    );

    // CoLa-A: a scan with a field that is not hex, and a truncated last frame.
    let bad = b"\x02sSN LMDscandata 1 1 XYZ\x03";
    let parse_error = Telegram::parse(Dialect::ColaA, &bad[1..bad.len() - 1])
        .unwrap_err()
        .to_string();
    let (good, telegrams) = session(Dialect::ColaA);
    let mut bytes = good.clone();
    bytes.extend_from_slice(b"junk");
    bytes.extend_from_slice(bad);
    bytes.extend_from_slice(&good);
    bytes.extend_from_slice(b"\x02sSN LMDscandata 1 1 114097A 0 0");
    let path = write_tmp_bytes("bad-field.bin", &bytes);
    let out = agv(&["decode", "lms", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 2 * telegrams.len() + 2);
    let bad_line = &lines[telegrams.len()];
    assert_eq!(bad_line["error"], parse_error);
    assert_eq!(bad_line["command"], "sSN LMDscandata");
    let last = lines.last().unwrap();
    assert!(
        last["error"].as_str().unwrap().contains("incomplete"),
        "{last}"
    );
    assert!(stderr(&out).contains("2 of"), "{}", stderr(&out));
}

#[test]
fn a_file_without_cola_frames_or_missing_is_one_line_and_exit_2() {
    let path = write_tmp_bytes("no-frames.bin", b"hello world, no frames here");
    let out = agv(&["decode", "lms", path.to_str().unwrap()]);
    assert_one_line_error(&out, &format!("{}: no CoLa frame found", path.display()));
    let out = agv(&["decode", "lms", "/nonexistent/capture.bin"]);
    assert_one_line_error(&out, "/nonexistent/capture.bin: cannot read");
    // Forcing the dialect decodes what there is (nothing) and succeeds.
    let out = agv(&[
        "decode",
        "lms",
        "--dialect",
        "cola-b",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{out:?}");
    assert!(out.stdout.is_empty());
}

/// Random bytes (a fixed seed) never make the decoder panic; whatever it prints is JSON.
#[test]
fn regression_no_panic_on_random_bytes() {
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut bytes = b"\x02\x02\x02\x02".to_vec();
    for _ in 0..20_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        // Many STX so the deframer has work to do.
        bytes.push(if x.is_multiple_of(7) {
            2
        } else {
            (x >> 24) as u8
        });
    }
    let path = write_tmp_bytes("random.bin", &bytes);
    for dialect in ["cola-a", "cola-b"] {
        let out = agv(&[
            "decode",
            "lms",
            "--dialect",
            dialect,
            path.to_str().unwrap(),
        ]);
        assert!(matches!(out.status.code(), Some(0 | 2)), "{out:?}");
        let _ = json_lines(&out);
        assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
    }
}
