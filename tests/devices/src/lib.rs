//! The vehicle's devices, emulated on their real protocols.
//!
//! Each module is the device side of one codec: it parses what a client sends and answers as
//! the device does, including its error replies. They are pure (time is an argument, bytes
//! and telegrams in and out); the simulator (`agv-sim`) puts them behind a TCP server, a
//! pseudo-terminal and a CAN bus and feeds them its physics, and the driver tests talk to
//! them on loopback.

#![deny(missing_docs)]

pub mod cia402;
pub mod lms151;
pub mod nav200;
