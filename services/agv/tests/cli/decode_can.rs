//! `agv decode can`: a log written with `candump::write_line` from the frames our stack
//! really sends and receives (the drives' start-up SDOs, NMT, SYNC, PDOs, heartbeats, an
//! EMCY, an abort, an error frame), plus hand-written lines.

use agv_canopen::candump::{self, CanId, LogFrame, LogRecord, Precision, err};
use agv_canopen::emcy::HEARTBEAT_ERROR;
use agv_canopen::{
    AbortCode, DriveConfig, Emergency, Frame, Heartbeat, NmtState, NodeId, SdoRequest,
    SdoRequestKind, SdoResponse, SdoResponseKind, Sync,
};
use serde_json::Value;

use super::{agv, assert_one_line_error, json_lines, stderr, stdout, write_tmp};

const T0_NS: u64 = 1_735_270_496_000_000_000;
const RAW_LINE: &str = "(1735270496.916858) vcan0 123#DEADBEEF";
const BAD_LINE: &str = "(1735270496.916900) vcan0 123#DEADBEEG";

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// Builds the log line by line; `at(k)` is the k-th record's time.
struct Log {
    text: String,
    lines: usize,
}

impl Log {
    fn record(&mut self, frame: LogFrame, precision: Precision) {
        let record = LogRecord {
            timestamp_ns: T0_NS + self.lines as u64 * 1_000_000,
            precision,
            iface: "can0".into(),
            frame,
            direction: None,
            trailing: String::new(),
        };
        candump::write_line(&record, precision, &mut self.text).unwrap();
        self.lines += 1;
    }

    fn frame(&mut self, f: Frame) {
        let id = CanId::standard(f.id()).unwrap();
        self.record(LogFrame::new_data(id, f.data()).unwrap(), Precision::Micros);
    }

    fn raw(&mut self, line: &str) {
        self.text.push_str(line);
        self.text.push('\n');
        self.lines += 1;
    }
}

/// The log, and the 1-based line number of the bad line in it.
fn bus_log() -> (String, usize) {
    let mut log = Log {
        text: String::new(),
        lines: 0,
    };
    log.raw("# start-up of both drives, recorded on the test bench");
    for n in [1, 2] {
        let cfg = DriveConfig::new(node(n));
        log.frame(
            Heartbeat {
                node: node(n),
                state: NmtState::BootUp,
            }
            .emit(),
        );
        for r in cfg.startup_requests().unwrap().as_slice() {
            log.frame(r.emit());
            log.frame(
                SdoResponse {
                    node: r.node,
                    index: r.index,
                    subindex: r.subindex,
                    kind: SdoResponseKind::Download,
                }
                .emit(),
            );
        }
        log.frame(cfg.nmt_start().emit());
    }
    // A read of an object the drive does not have: aborted.
    log.frame(SdoRequest::upload(node(1), 0x6041, 0).emit());
    log.frame(
        SdoResponse {
            node: node(1),
            index: 0x6041,
            subindex: 0,
            kind: SdoResponseKind::Abort(AbortCode::NO_OBJECT),
        }
        .emit(),
    );
    log.frame(SdoRequest::upload(node(1), 0x1017, 0).emit());
    log.frame(
        SdoResponse {
            node: node(1),
            index: 0x1017,
            subindex: 0,
            kind: SdoResponseKind::Upload(agv_canopen::SdoData::from_u16(100)),
        }
        .emit(),
    );
    // One control cycle.
    let pdos = DriveConfig::new(node(1)).pdos;
    log.frame(Sync::with_counter(1).unwrap().emit());
    log.frame(pdos.tpdo1.pack(&[0x0637, u64::from(-2i32 as u32)]).unwrap());
    log.frame(pdos.tpdo2.pack(&[81_920]).unwrap());
    log.frame(pdos.command_frame(0x000F, 1000).unwrap());
    log.frame(
        Heartbeat {
            node: node(1),
            state: NmtState::Operational,
        }
        .emit(),
    );
    log.frame(
        Emergency {
            node: node(2),
            error_code: HEARTBEAT_ERROR,
            error_register: 0x11,
            vendor: [0; 5],
        }
        .emit(),
    );
    log.record(
        LogFrame::new_error(
            err::CAN_ERR_BUSOFF | err::CAN_ERR_CRTL,
            &[0, err::CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0, 0, 0],
        )
        .unwrap(),
        Precision::Micros,
    );
    // Nanosecond timestamps (candump -N).
    log.record(
        LogFrame::new_data(CanId::standard(0x080).unwrap(), &[]).unwrap(),
        Precision::Nanos,
    );
    log.raw(RAW_LINE);
    log.raw(BAD_LINE);
    let bad = log.lines;
    log.raw("DROPCOUNT: dropped 2 CAN frames on 'can0' socket (total drops 2)");
    log.frame(
        SdoRequest {
            node: node(2),
            index: 0x6040,
            subindex: 0,
            kind: SdoRequestKind::Abort(AbortCode::TIMEOUT),
        }
        .emit(),
    );
    (log.text, bad)
}

#[test]
fn every_service_is_decoded_in_text() {
    let (text, bad) = bus_log();
    let path = write_tmp("bus.log", &text);
    let out = agv(&["decode", "can", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "one bad line: {out:?}");
    let err = stderr(&out);
    assert!(
        err.contains(&format!(
            "{}: candump log line {bad}: bad hex digit 'G' in data",
            path.display()
        )),
        "{err}"
    );
    assert!(err.contains("lost 2 frames"), "{err}");
    assert!(err.contains("1 of"), "{err}");
    let out_text = stdout(&out);
    // Every record but the bad one and the two skipped lines has a line.
    assert_eq!(
        out_text.lines().count(),
        text.lines().count() - 3,
        "{out_text}"
    );
    for want in [
        ") can0 701#00 ",
        "heartbeat node 1: boot-up",
        "601#2B17100064000000",
        "SDO request to node 1: download (write) 1017:00 = 100 (0x0064)",
        "SDO response from node 1: download 1017:00 done",
        "SDO request to node 2: download (write) 6060:00 = 3 (0x03)",
        "NMT start -> node 2",
        "SDO response from node 1: abort 6041:00: 0x06020000 (object does not exist)",
        "SDO response from node 1: upload 1017:00 = 100 (0x0064)",
        "SYNC counter 1",
        "TPDO1 node 1: 37 06 FE FF FF FF -> statusword 0x0637 (operation enabled), position -2",
        "TPDO2 node 1: 00 40 01 00 -> velocity 81920",
        "RPDO1 node 1: 0F 00 E8 03 00 00 -> controlword 0x000F (enable operation), target velocity 1000",
        "heartbeat node 1: operational",
        "EMCY from node 2: error 0x8130 (monitoring: life guard error or heartbeat error), error register 0x11",
        "error frame: controller problem (RX error passive); bus-off",
        "(1735270496.916858) vcan0 123#DEADBEEF",
        "COB-ID 0x123: no CANopen service",
        "SDO request to node 2: abort 6040:00: 0x05040000 (SDO protocol timed out)",
    ] {
        assert!(out_text.contains(want), "want {want:?} in:\n{out_text}");
    }
    // The nanosecond timestamp keeps its nine digits.
    assert!(
        out_text
            .lines()
            .any(|l| l.contains(" can0 080# ") && l.find(')') == Some(21)),
        "{out_text}"
    );
    // The start-up writes of the PDO configuration are all there, one per request.
    let requests = DriveConfig::new(node(1)).startup_requests().unwrap();
    let n = out_text
        .lines()
        .filter(|l| l.contains("SDO request to node 1: download"))
        .count();
    assert_eq!(n, requests.len());
}

#[test]
fn json_lines_carry_the_decoded_fields() {
    let (text, bad) = bus_log();
    let path = write_tmp("bus-json.log", &text);
    let out = agv(&["decode", "can", "--json", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let lines = json_lines(&out);
    let find = |pred: &dyn Fn(&Value) -> bool| -> Value {
        lines
            .iter()
            .find(|l| pred(l))
            .cloned()
            .unwrap_or_else(|| panic!("no such line in {lines:#?}"))
    };
    let e = find(&|l| l.get("error").is_some());
    assert_eq!(e["line"], bad);
    assert_eq!(
        e["error"],
        format!("candump log line {bad}: bad hex digit 'G' in data")
    );
    let t = find(&|l| l["service"] == "tpdo" && l["number"] == 1);
    assert_eq!(t["node"], 1);
    assert_eq!(t["statusword"], 0x0637);
    assert_eq!(t["state"], "operation enabled");
    assert_eq!(t["position"], -2);
    assert_eq!(t["iface"], "can0");
    assert_eq!(t["frame"], "181#3706FEFFFFFF");
    let r = find(&|l| l["service"] == "rpdo");
    assert_eq!(r["controlword"], 0x000F);
    assert_eq!(r["target_velocity"], 1000);
    let a = find(&|l| l["transfer"] == "abort" && l["service"] == "sdo_response");
    assert_eq!(a["abort_code"], 0x0602_0000);
    assert_eq!(a["abort_description"], "object does not exist");
    assert_eq!(a["object"], "6041:00");
    let d = find(&|l| l["service"] == "sdo_request" && l["index"] == 0x1017);
    assert_eq!(d["value"], 100);
    assert_eq!(d["transfer"], "download");
    let em = find(&|l| l["service"] == "emcy");
    assert_eq!(em["error_code"], 0x8130);
    assert_eq!(em["class"], "monitoring");
    assert_eq!(em["error_register"], 0x11);
    let h = find(&|l| l["service"] == "heartbeat" && l["state"] == "operational");
    assert_eq!(h["node"], 1);
    let n = find(&|l| l["service"] == "nmt");
    assert_eq!(n["command"], "start");
    assert_eq!(n["target"], 1);
    let s = find(&|l| l["service"] == "sync" && !l["counter"].is_null());
    assert_eq!(s["counter"], 1);
    let ef = find(&|l| l["service"] == "error_frame");
    assert_eq!(ef["classes"], serde_json::json!(["controller", "bus_off"]));
    let raw = find(&|l| l["frame"] == "123#DEADBEEF");
    assert_eq!(raw["timestamp"], "(1735270496.916858)");
    assert_eq!(raw["timestamp_ns"], 1_735_270_496_916_858_000u64);
    assert_eq!(raw["service"], "other");
    let nanos = find(&|l| l["timestamp"].as_str().is_some_and(|t| t.len() == 22));
    assert_eq!(nanos["service"], "sync");
}

#[test]
fn a_clean_log_exits_0_and_a_missing_one_2() {
    let path = write_tmp(
        "clean.log",
        &format!("{RAW_LINE}\n(1735270497.000000) can0 000#0100\n"),
    );
    let out = agv(&["decode", "can", path.to_str().unwrap()]);
    assert!(out.status.success(), "{out:?}");
    assert!(stderr(&out).is_empty());
    assert!(
        stdout(&out).contains("NMT start -> all nodes"),
        "{}",
        stdout(&out)
    );
    let out = agv(&["decode", "can", "/nonexistent/bus.log"]);
    assert_one_line_error(&out, "/nonexistent/bus.log: cannot read");
}

/// Frames on CANopen ids that are not valid for their service (an EMCY of 2 bytes, a
/// segmented SDO) are shown with the codec's reason; the line is valid candump, so the exit
/// code stays 0.
#[test]
fn invalid_canopen_content_is_explained_not_fatal() {
    let path = write_tmp(
        "odd.log",
        "(1735270497.000000) can0 081#3081\n(1735270497.000001) can0 581#4108100000000000\n\
         (1735270497.000002) can0 12345678#00\n(1735270497.000003) can0 123#R4\n",
    );
    let out = agv(&["decode", "can", path.to_str().unwrap()]);
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    assert!(
        text.contains("not decoded: EMCY from node 1: DLC 2, want 8"),
        "{text}"
    );
    assert!(text.contains("segmented transfer not supported"), "{text}");
    assert!(text.contains("extended (29-bit) id"), "{text}");
    assert!(text.contains("remote frame (RTR), 4 bytes"), "{text}");
}
