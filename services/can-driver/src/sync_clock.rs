//! The SYNC clock of the loop: absolute times on a grid of the control period (no drift),
//! and how the loop waits for the next one.
//!
//! The WaitSet (which also wakes for frames, commands and scans) times out in whole
//! milliseconds, rounded up (epoll), so it is used until [`FINE`] before the SYNC; the rest
//! is a precise sleep, then the lead ([`Timing::sync_lead_us`]) spun, then whatever arrived
//! meanwhile is taken, then the cycle. A SYNC sent late moves the next one to the first grid
//! time after it: the SYNCs a stalled machine missed are skipped, never sent in a burst.
//!
//! [`SyncClock::plan`] and [`next_sync_after`] are pure (every time is passed in);
//! [`SyncClock::wait_timeout`] carries the plan out on the calling thread.

use std::time::{Duration, Instant};

use agv_ipc::WaitStrategy;

/// Before a SYNC closer than this the loop stops waiting on the WaitSet (whose timeout is in
/// whole milliseconds) and sleeps, then spins, to the SYNC's time.
pub const FINE: Duration = Duration::from_millis(2);

/// The longest single wait on the WaitSet, so that a stop request is seen promptly.
pub const MAX_WAIT: Duration = Duration::from_millis(500);

/// How the loop waits (the `--spin-us` and `--sync-lead-us` options).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Timing {
    /// Busy-poll for frames and commands this long before sleeping, µs (0: always sleep).
    pub spin_us: u64,
    /// Wake this long before a SYNC and spin to its time, µs (0: sleep until it).
    pub sync_lead_us: u64,
}

impl Timing {
    /// The WaitSet's strategy: spin `spin_us` before blocking, or block at once.
    pub fn strategy(&self) -> WaitStrategy {
        if self.spin_us > 0 {
            WaitStrategy::SpinThenBlock(Duration::from_micros(self.spin_us))
        } else {
            WaitStrategy::Block
        }
    }
}

/// What the loop does before its next wait on the WaitSet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncWait {
    /// The SYNC is more than [`FINE`] away: wait on the WaitSet up to this long.
    Select(Duration),
    /// The SYNC is within [`FINE`]: sleep this long (the time to the SYNC less the lead),
    /// spin until the SYNC's time, then look at the WaitSet without waiting.
    Fine {
        /// The sleep before the spin (zero: spin at once).
        sleep: Duration,
    },
}

/// The SYNC grid: when the next SYNC is due.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncClock {
    period: Duration,
    lead: Duration,
    next: Instant,
}

impl SyncClock {
    /// A grid of `period` whose first SYNC is due at `first`; the spin before each SYNC is
    /// `sync_lead_us`, at most half the period.
    pub fn new(period: Duration, sync_lead_us: u64, first: Instant) -> Self {
        Self {
            period,
            lead: Duration::from_micros(sync_lead_us).min(period / 2),
            next: first,
        }
    }

    /// When the next SYNC is due.
    pub fn next(&self) -> Instant {
        self.next
    }

    /// The control period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// True once the next SYNC's time has come at `now`.
    pub fn due(&self, now: Instant) -> bool {
        now >= self.next
    }

    /// How to wait at `now` for the next SYNC (pure).
    pub fn plan(&self, now: Instant) -> SyncWait {
        let until_sync = self.next.saturating_duration_since(now);
        if until_sync > FINE {
            SyncWait::Select((until_sync - FINE).min(MAX_WAIT))
        } else {
            SyncWait::Fine {
                sleep: until_sync.saturating_sub(self.lead),
            }
        }
    }

    /// Carries out [`SyncClock::plan`] for now: for a SYNC within [`FINE`], sleeps and spins
    /// to its time and returns zero; else returns the WaitSet's timeout.
    pub fn wait_timeout(&self) -> Duration {
        match self.plan(Instant::now()) {
            SyncWait::Select(timeout) => timeout,
            SyncWait::Fine { sleep } => {
                if !sleep.is_zero() {
                    std::thread::sleep(sleep);
                }
                while Instant::now() < self.next {
                    std::hint::spin_loop();
                }
                Duration::ZERO
            }
        }
    }

    /// The SYNC due was sent at `now`: the next one is [`next_sync_after`] it.
    pub fn advance(&mut self, now: Instant) {
        self.next = next_sync_after(self.next, self.period, now);
    }
}

/// The next SYNC time after one at `due` (sent at `now`): one period later, on the grid. If
/// the loop fell behind (a stalled machine) so that this time has passed, the first grid time
/// after `now`: the SYNCs a stall missed are skipped, never sent in a burst.
pub fn next_sync_after(due: Instant, period: Duration, now: Instant) -> Instant {
    let next = due + period;
    if now < next {
        return next;
    }
    let behind = now.duration_since(next).as_nanos() / period.as_nanos().max(1);
    next + period * u32::try_from(behind.saturating_add(1)).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod test {
    use super::*;

    const fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn the_sync_grid_does_not_drift_and_skips_what_a_stall_missed() {
        let t0 = Instant::now();
        let p = ms(10);
        // Sent on time or a little late: the next grid time.
        assert_eq!(next_sync_after(t0, p, t0 + ms(1)), t0 + ms(10));
        assert_eq!(next_sync_after(t0, p, t0 + ms(9)), t0 + ms(10));
        // The SYNC due at 0 went out at 10 ms or later: the next one is the first grid time
        // after that, never one already past (that would send two back to back).
        assert_eq!(next_sync_after(t0, p, t0 + ms(10)), t0 + ms(20));
        assert_eq!(next_sync_after(t0, p, t0 + ms(15)), t0 + ms(20));
        // Stalled for 35 ms: the SYNCs at 10, 20 and 30 ms are skipped.
        assert_eq!(next_sync_after(t0, p, t0 + ms(35)), t0 + ms(40));
        for late in [1, 10, 15, 35, 1000] {
            assert!(next_sync_after(t0, p, t0 + ms(late)) > t0 + ms(late));
        }
    }

    #[test]
    fn the_waitset_is_used_until_fine_before_the_sync_then_sleep_and_spin() {
        let t0 = Instant::now();
        let clock = SyncClock::new(ms(10), 300, t0 + ms(10));
        // Far from the SYNC: the WaitSet up to FINE before it.
        assert_eq!(clock.plan(t0), SyncWait::Select(ms(8)));
        assert_eq!(clock.plan(t0 + ms(7)), SyncWait::Select(ms(1)));
        // Within FINE: sleep to the lead (300 µs) before it, then spin.
        assert_eq!(
            clock.plan(t0 + ms(8)),
            SyncWait::Fine {
                sleep: Duration::from_micros(1700)
            }
        );
        // Within the lead, or past the SYNC: spin at once.
        let spin_now = SyncWait::Fine {
            sleep: Duration::ZERO,
        };
        assert_eq!(clock.plan(t0 + Duration::from_micros(9800)), spin_now);
        assert_eq!(clock.plan(t0 + ms(12)), spin_now);
        assert!(!clock.due(t0 + Duration::from_micros(9999)));
        assert!(clock.due(t0 + ms(10)));
    }

    #[test]
    fn a_long_period_waits_at_most_max_wait_and_the_lead_is_at_most_half_a_period() {
        let t0 = Instant::now();
        let slow = SyncClock::new(Duration::from_secs(2), 0, t0 + Duration::from_secs(2));
        assert_eq!(slow.plan(t0), SyncWait::Select(MAX_WAIT));
        // A lead of 5 ms asked for a 2 ms period: 1 ms, half the period.
        let fast = SyncClock::new(ms(2), 5000, t0 + ms(2));
        assert_eq!(
            fast.plan(t0 + ms(0)),
            SyncWait::Fine { sleep: ms(1) },
            "{fast:?}"
        );
    }

    #[test]
    fn advance_moves_the_clock_along_the_grid() {
        let t0 = Instant::now();
        let mut clock = SyncClock::new(ms(10), 0, t0 + ms(10));
        clock.advance(t0 + ms(10));
        assert_eq!(clock.next(), t0 + ms(20));
        clock.advance(t0 + ms(55));
        assert_eq!(clock.next(), t0 + ms(60));
        assert_eq!(clock.period(), ms(10));
    }

    #[test]
    fn the_strategy_spins_only_when_asked() {
        assert_eq!(Timing::default().strategy(), WaitStrategy::Block);
        let spin = Timing {
            spin_us: 50,
            sync_lead_us: 0,
        };
        assert_eq!(
            spin.strategy(),
            WaitStrategy::SpinThenBlock(Duration::from_micros(50))
        );
    }
}
