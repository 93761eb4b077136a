//! Time-keeping every loop shares: a periodic timer on a time the caller passes in (the
//! summary line of a node), and a sleep a stop request cuts short (the wait before a
//! reconnection).

use std::time::{Duration, Instant};

/// Something due every `period_s` on the caller's clock (seconds on any monotonic time base):
/// the periodic summary of a node. Pure: it reads no clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Periodic {
    period_s: f64,
    next_s: f64,
}

impl Periodic {
    /// First due one period after `start_s`.
    pub fn new(period_s: f64, start_s: f64) -> Self {
        Self {
            period_s,
            next_s: start_s + period_s,
        }
    }

    /// True once per period: when `now_s` reached the due time, which then moves one period
    /// past `now_s` (a caller that was late does not get a burst of catch-up ticks).
    pub fn due(&mut self, now_s: f64) -> bool {
        if now_s < self.next_s {
            return false;
        }
        self.next_s = now_s + self.period_s;
        true
    }

    /// When it is next due, s.
    pub fn next_s(&self) -> f64 {
        self.next_s
    }
}

/// Sleeps up to `d`, looking at `stop` every 20 ms; true if `stop` said so (then at once).
/// The processes pass `agv_ipc::shutdown_requested`.
pub fn sleep_unless(d: Duration, stop: impl Fn() -> bool) -> bool {
    let end = Instant::now() + d;
    loop {
        if stop() {
            return true;
        }
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return false;
        }
        std::thread::sleep(left.min(Duration::from_millis(20)));
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn periodic_is_due_once_per_period_without_catching_up() {
        let mut p = Periodic::new(30.0, 100.0);
        assert!(!p.due(129.9));
        assert!(p.due(130.0));
        assert!(!p.due(130.0));
        // Late by three periods: one tick, then a period from now.
        assert!(p.due(250.0));
        assert_eq!(p.next_s(), 280.0);
        assert!(!p.due(279.0));
    }

    #[test]
    fn sleep_unless_returns_at_once_on_a_stop_and_false_otherwise() {
        assert!(sleep_unless(Duration::from_secs(3600), || true));
        assert!(!sleep_unless(Duration::ZERO, || false));
        let calls = std::cell::Cell::new(0);
        let stopped = sleep_unless(Duration::from_secs(3600), || {
            calls.set(calls.get() + 1);
            calls.get() > 2
        });
        assert!(stopped);
        assert_eq!(calls.get(), 3);
    }
}
