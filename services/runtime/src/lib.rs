//! What every process of the AGV set does the same way at start.
//!
//! - [`init_logging`]: `tracing` to stderr, level from `RUST_LOG` (default `info`), every
//!   line prefixed with the process name so the launcher's combined log reads well.
//! - [`load_config`]: the one configuration schema ([`agv_config`]), validated the same way
//!   as `agv config check`; on error one line naming the file, line and key, exit code 2.
//!
//! Processes log at info only outside their control cycle (connections, state changes,
//! periodic summaries); the cycle itself logs at debug or below.

#![deny(missing_docs)]

use std::path::Path;

pub use agv_config::{Config, EXIT_BAD_CONFIG};

/// Installs the process's log subscriber. Safe to call once; later calls do nothing.
pub fn init_logging(process: &'static str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    tracing::debug!(process, "logging started");
}

/// Loads and validates the configuration, or prints the one-line error and exits with
/// [`EXIT_BAD_CONFIG`].
pub fn load_config(path: &Path, process: &str) -> Config {
    agv_config::load_or_exit(path, process)
}

/// Exponential back-off between reconnection attempts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    min_s: f64,
    max_s: f64,
    next_s: f64,
}

impl Backoff {
    /// Starts at `min_s`, doubles up to `max_s`.
    pub fn new(min_s: f64, max_s: f64) -> Self {
        let min_s = min_s.max(0.0);
        Self {
            min_s,
            max_s: max_s.max(min_s),
            next_s: min_s,
        }
    }

    /// The delay to wait now; the next one is twice as long (up to the maximum).
    pub fn next_delay_s(&mut self) -> f64 {
        let d = self.next_s;
        self.next_s = (self.next_s * 2.0).min(self.max_s);
        d
    }

    /// Back to the minimum (after a connection that worked).
    pub fn reset(&mut self) {
        self.next_s = self.min_s;
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_maximum_and_resets() {
        let mut b = Backoff::new(0.2, 1.0);
        let d: Vec<f64> = (0..5).map(|_| b.next_delay_s()).collect();
        assert_eq!(d, [0.2, 0.4, 0.8, 1.0, 1.0]);
        b.reset();
        assert_eq!(b.next_delay_s(), 0.2);
    }
}
