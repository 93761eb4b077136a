//! The one clock that stamps samples: `CLOCK_MONOTONIC` in nanoseconds.
//!
//! Every process of the set reads the same kernel clock, so a stamp made in one process can be
//! compared with the clock read in another. Pure logic never calls this: it takes time as an
//! argument; only the thin process loops read the clock.

use iceoryx2_bb_posix::clock::{ClockType, Time};

/// Nanoseconds of `CLOCK_MONOTONIC` now.
///
/// Returns 0 only if the kernel refuses to read its monotonic clock, which does not happen
/// on Linux; a zero stamp is therefore recognisable as "no time".
pub fn monotonic_ns() -> u64 {
    match Time::now_with_clock(ClockType::Monotonic) {
        Ok(t) => t.seconds() * 1_000_000_000 + u64::from(t.nanoseconds()),
        Err(_) => 0,
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn monotonic_is_nonzero_and_does_not_go_back() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0);
        assert!(b >= a);
    }
}
