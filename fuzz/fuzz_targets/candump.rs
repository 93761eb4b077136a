//! Fuzz target: candump -L logs (`agv_can::candump`). The input is read as a whole log
//! (through a small buffer, so lines span many reads) and, if it is UTF-8, as one line and
//! as one frame. Whatever parses must write back and parse again to the same record, convert
//! to a transport frame and back (classic frames), and have a CANopen meaning
//! (`agv_canopen::candump::meaning`). Nothing may panic.
//!
//! Run: `cd fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz run candump -- -max_total_time=60`
#![no_main]

use agv_can::CanFrame;
use agv_can::candump::{
    FrameKind, LogFrame, Reader, parse_drop_count, parse_frame, parse_line, write_frame,
    write_line,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for item in Reader::new(std::io::BufReader::with_capacity(16, data)) {
        match item {
            Ok(record) => {
                let mut out = String::new();
                write_line(&record, record.precision, &mut out)
                    .expect("a parsed record writes back");
                assert_eq!(parse_line(&out).expect("a written line parses"), record);
            }
            Err(e) => {
                let _ = e.to_string();
            }
        }
    }

    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse_line(text) {
        Ok(record) => {
            let mut out = String::new();
            write_line(&record, record.precision, &mut out).expect("a parsed record writes back");
            let again = parse_line(&out).expect("a written line parses");
            assert_eq!(again, record);
            if let Some(e) = record.frame.error() {
                let _ = e.to_string();
            }
            let _ = agv_canopen::candump::meaning(&record.frame);
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
    if let Ok(frame) = parse_frame(text) {
        let mut out = String::new();
        write_frame(&frame, &mut out);
        assert_eq!(parse_frame(&out), Ok(frame));
        let _ = (frame.can_id(), frame.data(), frame.id(), frame.len8_dlc());
        match CanFrame::try_from(&frame) {
            Ok(can) => {
                assert!(!matches!(frame.kind(), FrameKind::Fd { .. }));
                assert_eq!(can.raw_id(), frame.can_id());
                if frame.len8_dlc().is_none() {
                    assert_eq!(LogFrame::from(can), frame, "classic frames convert back");
                }
            }
            Err(_) => assert!(matches!(frame.kind(), FrameKind::Fd { .. })),
        }
    }
    let _ = parse_drop_count(text);
});
