//! A small typed layer over iceoryx2: what every process of the set needs, and nothing else.
//!
//! - [`Bus::open`] creates the process's iceoryx2 node, removes what dead processes left in
//!   shared memory, and installs the SIGINT/SIGTERM handling.
//! - [`Bus::publisher`] / [`Bus::subscriber`] open a topic by its sample type ([`Topic`]):
//!   no process spells a service name, and both sides always open a service with the same
//!   settings.
//! - [`Publisher::publish`] writes the sample into shared memory, stamps its
//!   [`Header`](agv_ipc_types::Header)
//!   (sequence number, `stamp_ns`), sends it and notifies the topic's event, in one call.
//! - [`Subscriber::try_recv`] hands out the loaned sample itself ([`Received`]): no copy.
//!   It counts samples lost to queue overflow from the gaps in their sequence numbers
//!   ([`Subscriber::lost`]): a slow reader is told, never silently behind.
//! - A *domain* ([`DOMAIN_ENV`]) separates process sets on one machine (tests, a second
//!   simulated vehicle): processes see each other only within the same domain.
//! - [`Selector`] waits on several topics in one iceoryx2 WaitSet, each with an optional
//!   deadline that doubles as its watchdog, and returns [`WaitOutcome::Shutdown`] when the
//!   process is asked to stop.
//!
//! Nothing here allocates or locks on the publish / receive path; errors carry a
//! description only when they happen.
//!
//! The samples themselves and their service names are the contract, [`agv_ipc_types`]: pure
//! data that any crate can depend on without this runtime.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod bus;
pub mod clock;
mod waitset;

pub use agv_ipc_types::Topic;
pub use bus::*;
pub use waitset::*;
