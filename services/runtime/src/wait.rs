//! How a loop waits for its samples: the command-line options of the latency modes and the
//! [`WaitStrategy`] they give, and the timer of the periodic summary line.

use std::time::{Duration, Instant};

use agv_ipc::WaitStrategy;

use crate::Periodic;

/// Period of every process's info-level summary line.
pub const SUMMARY_PERIOD: Duration = Duration::from_secs(30);

/// The latency options of a loop on the control chain (flatten them into the process's
/// `clap` arguments).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::Args)]
pub struct SpinArgs {
    /// Busy-poll for new samples up to this many µs before sleeping (0: always sleep).
    /// Spinning saves the CPU's wake-up latency at the price of CPU time.
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Latency mode: spin from this many µs before the next odometry/pose is due (one SYNC
    /// period after the last) until it comes or twice that passed, sleep otherwise (0: off;
    /// overrides `--spin-us`). Costs about 2 x N µs per period of a CPU.
    #[arg(long, default_value_t = 0)]
    pub spin_window_us: u64,
}

impl SpinArgs {
    /// The strategy asked for: the spin window (paced at `period_s`, the SYNC period) if
    /// set, else spin-then-block if `spin_us` is set, else block.
    pub fn strategy(&self, period_s: f64) -> WaitStrategy {
        match (self.spin_window_us, self.spin_us) {
            (0, 0) => WaitStrategy::Block,
            (0, us) => WaitStrategy::SpinThenBlock(Duration::from_micros(us)),
            (lead, _) => WaitStrategy::SpinWindow {
                period: Duration::try_from_secs_f64(period_s).unwrap_or(Duration::ZERO),
                lead: Duration::from_micros(lead),
            },
        }
    }
}

/// The summary line's timer on the monotonic clock: due once every [`SUMMARY_PERIOD`] from
/// its creation (a [`Periodic`] on the seconds since then).
#[derive(Debug, Clone, Copy)]
pub struct SummaryTimer {
    start: Instant,
    period: Periodic,
}

impl SummaryTimer {
    /// First due one [`SUMMARY_PERIOD`] from now.
    pub fn start() -> Self {
        Self {
            start: Instant::now(),
            period: Periodic::new(SUMMARY_PERIOD.as_secs_f64(), 0.0),
        }
    }

    /// True once per period (reads the clock).
    pub fn due(&mut self) -> bool {
        self.period.due(self.start.elapsed().as_secs_f64())
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_spin_window_overrides_the_spin_and_no_option_blocks() {
        let a = |spin_us, spin_window_us| SpinArgs {
            spin_us,
            spin_window_us,
        };
        assert_eq!(a(0, 0).strategy(0.01), WaitStrategy::Block);
        assert_eq!(
            a(200, 0).strategy(0.01),
            WaitStrategy::SpinThenBlock(Duration::from_micros(200))
        );
        assert_eq!(
            a(200, 300).strategy(0.01),
            WaitStrategy::SpinWindow {
                period: Duration::from_millis(10),
                lead: Duration::from_micros(300),
            }
        );
    }

    #[test]
    fn the_summary_is_not_due_at_its_start() {
        let mut t = SummaryTimer::start();
        assert!(!t.due());
    }
}
