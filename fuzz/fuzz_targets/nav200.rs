//! Fuzz target: NAV200. The first byte picks a chunk size; the rest is a serial stream fed
//! to the deframer in chunks of that size. Every frame it yields must pass the frame checks,
//! and whatever parses as a request or reply (in either byte order) must emit the same bytes
//! again. Every input byte must be accounted for (in a frame, discarded or buffered). The
//! stream is also parsed whole and its bytes used as floats for the unit conversions.
//! Nothing may panic.
//!
//! Run: `cd fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz run nav200 -- -max_total_time=60`
#![no_main]

use agv_nav200::{ByteOrder, Deframer, Frame, Reply, Request, units};
use libfuzzer_sys::fuzz_target;

const ORDERS: [ByteOrder; 2] = [ByteOrder::Little, ByteOrder::Big];

fn check_message(bytes: &[u8]) {
    for order in ORDERS {
        if let Ok(r) = Request::parse(bytes, order) {
            assert_eq!(r.to_frame(order).as_bytes(), bytes, "request {r:?}");
            assert_eq!(r.buffer_len(), bytes.len());
        }
        if let Ok(r) = Reply::parse(bytes, order) {
            assert_eq!(r.to_frame(order).as_bytes(), bytes, "reply {r:?}");
            assert_eq!(r.buffer_len(), bytes.len());
            if let Reply::Position(p) = r {
                let h = p.heading_rad();
                assert!(h > -std::f64::consts::PI && h <= std::f64::consts::PI);
                let _ = (p.x_m(), p.y_m(), p.is_stall());
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&first, stream)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(first % 64) + 1;
    let mut deframer = Deframer::new();
    let mut in_frames = 0u64;
    for piece in stream.chunks(chunk) {
        for item in deframer.push(piece) {
            match item {
                Ok(frame) => {
                    assert!(Frame::new_checked(frame.as_bytes()).is_ok());
                    in_frames += frame.len() as u64;
                    check_message(frame.as_bytes());
                }
                Err(e) => {
                    let _ = e.to_string();
                }
            }
        }
    }
    assert!(deframer.buffered() <= 255);
    let stats = deframer.stats();
    assert_eq!(
        stream.len() as u64,
        in_frames + stats.discarded_bytes + deframer.buffered() as u64
    );

    // The whole stream as one frame, and as an unchecked view.
    check_message(stream);
    let view = Frame::new_unchecked(stream);
    let _ = (view.data(), view.bcc(), view.computed_bcc(), view.check());
    for order in ORDERS {
        let _ = Request::parse_frame(&view, order).map_err(|e| e.to_string());
        let _ = Reply::parse_frame(&view, order).map_err(|e| e.to_string());
    }

    // Unit conversions on arbitrary floats and integers.
    for w in stream.chunks_exact(8) {
        let mut b = [0u8; 8];
        b.copy_from_slice(w);
        let f = f64::from_le_bytes(b);
        let _ = (
            units::m_to_mm(f),
            units::m_s_to_mm_s(f),
            units::rad_to_orientation(f),
            units::rad_s_to_angular(f),
        );
        let raw = i16::from_le_bytes([b[0], b[1]]);
        assert_eq!(
            units::rad_to_orientation(units::orientation_to_rad(raw)),
            raw
        );
    }
});
