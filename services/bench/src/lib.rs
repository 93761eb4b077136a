//! Latency benchmarks of the AGV stack. Benchmarks report figures; they assert nothing
//! ([`ipc::check_plausible`] only tells whether a report can be a measurement at all).
//!
//! [`ipc`] ping-pongs samples of the real shared-memory types between two OS processes and
//! measures the one-way latency of each transport side by side: the machine's floor (a
//! cache line handed back and forth), iceoryx2 with a busy-polling receiver, iceoryx2 with
//! the event + WaitSet wake-up the services use, a Unix domain socket and TCP on loopback
//! copying the same bytes, and a crossbeam channel between two threads of one process. Each
//! is measured with receivers that read the header only and with receivers that read the
//! whole payload ([`ipc::Touch`]).
//!
//! [`loop_bench`] measures the running control loop from the stamps its samples carry, and
//! the SYNC on the user-space CAN bus; [`sync_log`] the SYNC jitter of a `candump -L` log;
//! [`stages`] the stage stamps of the processes' hot paths (`AGV_STAGE_TRACE`).
//!
//! One-way latency is measured from the sender's `CLOCK_MONOTONIC` stamp, carried in the
//! message, to the receiver's clock read after the message is in its hands: both processes
//! read the same kernel clock, so no round-trip halving is involved.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod error;
pub mod ipc;
pub mod loop_bench;
pub mod stages;
pub mod stats;
pub mod sync_log;

pub use stats::{Percentiles, percentiles};
