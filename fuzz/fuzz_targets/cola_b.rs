//! Fuzz target: CoLa-B. The input is a byte stream from a scanner: it is cut into chunks, fed
//! to the deframer, and every telegram is parsed; whatever parses must emit, re-parse and
//! re-emit to the same bytes (in CoLa-B, and in CoLa-A when it can be written there).
//! Nothing may panic.
//!
//! Run: `cd fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz run cola_b -- -max_total_time=60`
#![no_main]

use agv_cola::{ColaBFrame, Deframer, Dialect, StatusDetails, Telegram};
use libfuzzer_sys::fuzz_target;

const DIALECT: Dialect = Dialect::ColaB;

fn other(d: Dialect) -> Dialect {
    match d {
        Dialect::ColaA => Dialect::ColaB,
        Dialect::ColaB => Dialect::ColaA,
    }
}

/// Telegrams that keep bytes of the dialect they came from cannot change dialect.
fn dialect_neutral(t: &Telegram) -> bool {
    !matches!(
        t,
        Telegram::Other(_)
            | Telegram::Status(agv_cola::DeviceStatus {
                details: StatusDetails::Raw(_),
                ..
            })
    )
}

fn check_round_trip(d: Dialect, t: &Telegram) {
    let mut first = Vec::new();
    if t.emit(d, &mut first).is_err() {
        assert!(first.is_empty(), "emit error left bytes behind");
        return;
    }
    let again = Telegram::parse(d, &first)
        .unwrap_or_else(|e| panic!("emitted telegram does not parse back: {e}"));
    let mut second = Vec::new();
    again.emit(d, &mut second).expect("re-emit");
    assert_eq!(first, second, "emit/parse/emit is not stable");

    if dialect_neutral(t) {
        let mut there = Vec::new();
        if t.emit(other(d), &mut there).is_ok() {
            let back = Telegram::parse(other(d), &there)
                .unwrap_or_else(|e| panic!("cross-dialect telegram does not parse: {e}"));
            let mut home = Vec::new();
            back.emit(d, &mut home).expect("emit back");
            assert_eq!(first, home, "dialect change is not lossless");
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&control, stream)) = data.split_first() else {
        return;
    };
    let _ = Dialect::detect(stream);
    let _ = ColaBFrame::new_checked(stream);
    if let Ok(t) = Telegram::parse(DIALECT, stream) {
        check_round_trip(DIALECT, &t);
    }

    // Low bits: chunk size 1..=32; bit 5: a small maximum telegram size (exercises oversize).
    let chunk = usize::from(control & 0x1F) + 1;
    let max_len = if control & 0x20 != 0 {
        48
    } else {
        agv_cola::DEFAULT_MAX_TELEGRAM
    };
    let mut deframer = Deframer::new(DIALECT, max_len);
    let mut delivered = 0u64;
    for piece in stream.chunks(chunk) {
        deframer.push(piece);
        while let Some(r) = deframer.next_telegram() {
            if let Ok(payload) = r {
                delivered += 1;
                assert!(payload.len() <= max_len);
                let payload = payload.to_vec();
                if let Ok(t) = Telegram::parse(DIALECT, &payload) {
                    check_round_trip(DIALECT, &t);
                }
            }
        }
        assert!(deframer.buffered() <= stream.len());
    }
    let stats = deframer.stats();
    assert_eq!(stats.telegrams, delivered);
    assert!(stats.bytes_skipped <= stream.len() as u64);
});
