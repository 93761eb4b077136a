//! The shared-memory contract of the AGV process set: pure data.
//!
//! Every sample that one process of the vehicle hands to another is defined here, once:
//! `#[repr(C)]`, [`ZeroCopySend`], of fixed size, without pointers, with an explicit iceoryx2
//! type name that carries the contract's version. Each layout is asserted at compile time
//! ([`assert_layout!`]) so that changing one is a deliberate, versioned act: bump the one
//! version literal (`contract_version!` in `sample.rs`), from which [`service::VERSION`], the
//! service names and the type names are all built.
//!
//! Units are SI (metres, radians, seconds) and frames follow REP-103 (x forward, y left,
//! angles counter-clockwise). Every sample starts with a [`Header`] whose `origin_ns` carries
//! the stamp of the sensor sample it was derived from, so any process can measure the
//! end-to-end latency of the chain without a side channel.
//!
//! - the crate root: the vehicle's samples, the ones its processes exchange (and an
//!   operator's request to save the estimator's map, with its answer);
//! - [`rig`](mod@rig): what the test rig publishes (the simulator's ground truth, its walkers and
//!   faults, the frames of the user-space virtual CAN bus), never read by navigation;
//! - [`bench`](mod@bench): what only the latency benchmark reads (can-driver's command receipts);
//! - [`service`]: the versioned service names, one [`Topic`] per sample type, and the one
//!   list of every topic ([`service::for_each_topic`]).
//!
//! This crate has no runtime: it depends only on the trait iceoryx2 requires of a shared
//! type. The transport that opens topics, publishes and waits is the `agv-ipc` crate beside it.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[macro_use]
mod sample;
pub mod bench;
mod drive;
mod layout;
mod map_save;
pub mod rig;
pub mod samples;
pub mod service;

pub use drive::*;
pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
pub use map_save::*;
pub use samples::*;
pub use service::Topic;
