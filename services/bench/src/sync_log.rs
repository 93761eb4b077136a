//! `agv bench sync-jitter FILE`: the SYNC interval jitter of a `candump -L` recording, from
//! the kernel's receive timestamps of the SYNC frames (COB-ID 0x080) on the bus.
//!
//! On SocketCAN (`vcan0`, `can0`) the benchmark cannot stamp the bus itself; `candump -L`
//! prints the time the kernel took each frame in (microseconds, or nanoseconds with `-N`),
//! which is where the SYNC arrives at every other node of the bus. The report gives
//! |interval - period| of consecutive SYNCs, the period being given or, if not, the median
//! interval of the log.

use std::io::BufRead;

use agv_canopen::candump::{FrameKind, ReadError, Reader};
use agv_canopen::cob::SYNC_COB_ID;
use serde::Serialize;

use crate::loop_bench::Hop;
use crate::stats::percentiles;

/// `agv bench sync-jitter --json`.
#[derive(Debug, Clone, Serialize)]
pub struct SyncLogReport {
    /// SYNC frames found (standard id 0x080, data frames).
    pub syncs: u64,
    /// Interfaces they were seen on (a log of several interfaces is reported per name).
    pub interface: String,
    /// The period the intervals are compared with, s.
    pub period_s: f64,
    /// Whether `period_s` is the log's median interval (no period was given).
    pub period_from_median: bool,
    /// |interval - period|.
    pub jitter: Hop,
    /// Intervals longer than 1.5 periods (a SYNC missing from the bus or the log).
    pub gaps: u64,
    /// Frames the log says `candump` dropped (its `DROPCOUNT` lines).
    pub dropped_frames: u64,
    /// Lines that were not frames (skipped).
    pub skipped_lines: u64,
}

/// Why a log could not be evaluated.
#[derive(Debug)]
pub enum SyncLogError {
    /// A line could not be read or is no candump record (the source names the line).
    Read(ReadError),
    /// SYNCs on two interfaces and none chosen.
    TwoInterfaces {
        /// The first interface seen.
        first: String,
        /// The other one.
        second: String,
    },
    /// Fewer than three SYNCs.
    TooFewSyncs {
        /// SYNCs found.
        found: usize,
        /// The interface asked for, if one was.
        iface: Option<String>,
    },
    /// A SYNC stamped before the one before it.
    Backwards,
    /// The period given is not a positive number of seconds.
    BadPeriod {
        /// The period given, s.
        period_s: f64,
    },
}

impl std::fmt::Display for SyncLogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SyncLogError::Read(e) => e.fmt(f),
            SyncLogError::TwoInterfaces { first, second } => {
                write!(
                    f,
                    "SYNCs on {first} and {second}: name the interface (--iface)"
                )
            }
            SyncLogError::TooFewSyncs { found, iface } => write!(
                f,
                "{found} SYNC frame(s) (COB-ID 0x{SYNC_COB_ID:03X}){} in the log: need at least 3",
                iface
                    .as_ref()
                    .map(|i| format!(" on {i}"))
                    .unwrap_or_default()
            ),
            SyncLogError::Backwards => {
                f.write_str("the SYNC timestamps go backwards: not one candump recording")
            }
            SyncLogError::BadPeriod { period_s } => {
                write!(f, "period must be > 0 s (got {period_s})")
            }
        }
    }
}

impl std::error::Error for SyncLogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SyncLogError::Read(e) => Some(e),
            _ => None,
        }
    }
}

/// Reads a `candump -L` log and reports the SYNC jitter of interface `iface` (if `None`, the
/// log must hold SYNCs of one interface only) against `period_s` (if `None`, the median
/// interval). A malformed line is an error naming its line number; at least three SYNCs are
/// needed.
pub fn analyse(
    log: impl BufRead,
    iface: Option<&str>,
    period_s: Option<f64>,
) -> Result<SyncLogReport, SyncLogError> {
    let mut reader = Reader::new(log);
    let mut stamps: Vec<u64> = Vec::new();
    let mut seen: Option<String> = None;
    for rec in &mut reader {
        let rec = rec.map_err(SyncLogError::Read)?;
        let f = &rec.frame;
        let is_sync = f.kind() == FrameKind::Data
            && f.id()
                .is_some_and(|id| !id.is_extended() && id.raw() == u32::from(SYNC_COB_ID));
        if !is_sync || iface.is_some_and(|i| i != rec.iface) {
            continue;
        }
        match &seen {
            Some(s) if *s != rec.iface => {
                return Err(SyncLogError::TwoInterfaces {
                    first: s.clone(),
                    second: rec.iface,
                });
            }
            Some(_) => {}
            None => seen = Some(rec.iface.clone()),
        }
        stamps.push(rec.timestamp_ns);
    }
    if stamps.len() < 3 {
        return Err(SyncLogError::TooFewSyncs {
            found: stamps.len(),
            iface: iface.map(str::to_string),
        });
    }
    if stamps.windows(2).any(|w| w[1] < w[0]) {
        return Err(SyncLogError::Backwards);
    }
    let intervals: Vec<u64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    let (period_ns, from_median) = match period_s {
        Some(p) if p.is_finite() && p > 0.0 => ((p * 1e9).round() as u64, false),
        Some(p) => return Err(SyncLogError::BadPeriod { period_s: p }),
        None => {
            // The exact median interval (nearest rank), not a histogram's: it is the period
            // every interval is compared with, and at 10 ms a bucket of 3 significant figures
            // is 8 µs wide, the size of the jitter measured.
            let mut sorted = intervals.clone();
            let rank = sorted.len().div_ceil(2) - 1;
            (*sorted.select_nth_unstable(rank).1, true)
        }
    };
    let gaps = intervals
        .iter()
        .filter(|&&i| i > period_ns + period_ns / 2)
        .count() as u64;
    let jitter: Vec<u64> = intervals.iter().map(|&i| i.abs_diff(period_ns)).collect();
    Ok(SyncLogReport {
        syncs: stamps.len() as u64,
        interface: seen.unwrap_or_default(),
        period_s: period_ns as f64 * 1e-9,
        period_from_median: from_median,
        jitter: Hop {
            name: "sync_jitter (candump)".into(),
            latency: percentiles(&jitter),
        },
        gaps,
        dropped_frames: reader.dropped_frames(),
        skipped_lines: reader.skipped_lines(),
    })
}

/// The report as text.
pub fn format(r: &SyncLogReport) -> String {
    let us = |ns: u64| ns as f64 / 1000.0;
    let l = &r.jitter.latency;
    format!(
        "SYNC jitter on {} from candump's timestamps: {} SYNCs, period {:.6} s{}, {} gap(s) > 1.5 periods, {} frame(s) dropped by candump\n{:<22} {:>8} {:>9} {:>9} {:>9} {:>9} {:>10}\n{:<22} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1}\n",
        r.interface,
        r.syncs,
        r.period_s,
        if r.period_from_median {
            " (the median interval)"
        } else {
            ""
        },
        r.gaps,
        r.dropped_frames,
        "",
        "samples",
        "p50 us",
        "p90 us",
        "p99 us",
        "p99.9 us",
        "max us",
        r.jitter.name,
        l.samples,
        us(l.p50_ns),
        us(l.p90_ns),
        us(l.p99_ns),
        us(l.p999_ns),
        us(l.max_ns)
    )
}

#[cfg(test)]
mod test {
    use super::*;

    const LOG: &str = "\
(1735270496.000000) vcan0 080#
(1735270496.000100) vcan0 201#0F00000000000000
(1735270496.010020) vcan0 080#
(1735270496.019990) vcan0 080#
(1735270496.020500) vcan0 181#2700
(1735270496.030000) vcan0 080#
(1735270496.050000) vcan0 080#
";

    #[test]
    fn intervals_against_the_given_period() {
        let r = analyse(LOG.as_bytes(), None, Some(0.01)).unwrap();
        assert_eq!((r.syncs, r.gaps, r.interface.as_str()), (5, 1, "vcan0"));
        // Intervals 10020, 9970, 10010, 20000 us: deviations 20, 30, 10, 10000 us; the median
        // (nearest rank) 20 us within the histogram's 1/1024, the largest exact.
        let l = r.jitter.latency;
        assert_eq!((l.samples, l.max_ns), (4, 10_000_000));
        assert!(
            (20_000..=20_000 + 20_000 / 1024).contains(&l.p50_ns),
            "{l:?}"
        );
        assert!(!r.period_from_median);
    }

    #[test]
    fn the_median_interval_without_a_period() {
        let r = analyse(LOG.as_bytes(), None, None).unwrap();
        assert!(r.period_from_median);
        assert_eq!(r.period_s, 0.01001);
    }

    #[test]
    fn too_few_syncs_two_interfaces_and_bad_lines_are_errors() {
        let few = "(1735270496.000000) vcan0 080#\n(1735270496.010000) vcan0 181#00\n";
        assert_eq!(
            analyse(few.as_bytes(), None, None).unwrap_err().to_string(),
            "1 SYNC frame(s) (COB-ID 0x080) in the log: need at least 3"
        );
        let two = format!("{LOG}(1735270496.060000) can0 080#\n");
        assert!(
            analyse(two.as_bytes(), None, None)
                .unwrap_err()
                .to_string()
                .contains("--iface")
        );
        assert_eq!(
            analyse(two.as_bytes(), Some("vcan0"), None).unwrap().syncs,
            5
        );
        let bad = format!("{LOG}(1735270496.0600) vcan0 080#\n");
        let e = analyse(bad.as_bytes(), None, None).unwrap_err();
        assert!(e.to_string().contains("line 8"), "{e}");
        assert!(
            std::error::Error::source(&e).is_some(),
            "the read error is the source"
        );
    }
}
