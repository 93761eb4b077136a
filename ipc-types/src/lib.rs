//! The shared-memory contract of the AGV process set.
//!
//! Every sample that one process of the vehicle hands to another is defined here, once:
//! `#[repr(C)]`, [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend), of fixed size, without
//! pointers, with an explicit iceoryx2 type name. Each layout is asserted at compile time
//! ([`assert_layout!`]) so that changing one is a deliberate, versioned act: bump
//! [`service::VERSION`] and the `type_name` together.
//!
//! Units are SI (metres, radians, seconds) and frames follow REP-103 (x forward, y left,
//! angles counter-clockwise). Every sample starts with a [`Header`] whose `origin_ns` carries
//! the stamp of the sensor sample it was derived from, so any process can measure the
//! end-to-end latency of the chain without a side channel.
//!
//! [`ipc`] is the small typed layer over iceoryx2 that the processes use: a [`ipc::Bus`] per
//! process, a [`ipc::Publisher`] that notifies the topic's event on every publish, a
//! [`ipc::Subscriber`] that receives loaned (zero-copy) samples, and a [`ipc::Selector`] that
//! waits on several topics in one iceoryx2 WaitSet with a deadline per topic.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod clock;
pub mod ipc;
mod layout;
pub mod samples;
pub mod service;

pub use samples::*;
