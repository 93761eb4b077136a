//! A `candump -L` recording read back for assertions: every line parsed by the candump
//! grammar (`agv_can::candump::parse_line`, re-exported by `agv_canopen::candump`); a line
//! it does not parse fails the test, naming the line. The frames are the log's CANopen
//! frames, converted by the codec's one conversion (`agv_canopen::candump::meaning`).

use std::path::Path;

/// One frame of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Rec {
    /// The kernel's timestamp, s since the epoch.
    pub t: f64,
    /// The CAN identifier.
    pub id: u16,
    /// The payload.
    pub data: Vec<u8>,
}

/// Every CANopen frame (standard-id data frame) of the `candump -L` log at `path`, in order;
/// error, remote, extended and CAN FD frames are left out. Panics on an unreadable file or a
/// line that is no candump frame.
pub fn read(path: &Path) -> Vec<Rec> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read the candump log {}: {e}", path.display()));
    text.lines()
        .filter_map(|line| {
            let r = agv_canopen::candump::parse_line(line)
                .unwrap_or_else(|e| panic!("candump line {line:?}: {e}"));
            let frame = canopen_frame(&r.frame)?;
            Some(Rec {
                t: r.timestamp_ns as f64 * 1e-9,
                id: frame.id(),
                data: frame.data().to_vec(),
            })
        })
        .collect()
}

/// The CANopen frame a log frame is, if it is one.
fn canopen_frame(f: &agv_canopen::candump::LogFrame) -> Option<agv_canopen::Frame> {
    use agv_canopen::candump::{Logged, meaning};
    match meaning(f) {
        Logged::Canopen { frame, .. } => Some(frame),
        _ => None,
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn a_recording_is_read_and_a_bad_line_fails() {
        let dir = crate::temp_dir("candump");
        let ok = dir.join("ok.log");
        std::fs::write(
            &ok,
            "(1702000000.000100) vcan0 201#0F0000000000\n(1702000000.010100) vcan0 080#\n\
             (1702000000.010200) vcan0 20000040#0000000000000000\n",
        )
        .unwrap();
        let recs = read(&ok);
        assert_eq!(recs.len(), 2, "the error frame is no CANopen frame");
        assert_eq!((recs[0].id, recs[0].data.len()), (0x201, 6));
        assert_eq!((recs[1].id, recs[1].data.len()), (0x080, 0));
        assert!((recs[1].t - recs[0].t - 0.01).abs() < 1e-6);
        let bad = dir.join("bad.log");
        std::fs::write(&bad, "not a candump line\n").unwrap();
        assert!(std::panic::catch_unwind(|| read(&bad)).is_err());
    }
}
