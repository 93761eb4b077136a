//! Integration tests of agv-canopen, one binary with topic modules.
//!
//! - `fake_drive`: a tiny CiA 402 drive (power state machine + SDO server) to test against.
//! - `state_machine`: `DriveMaster` against the fake drive, from every state.
//! - `startup`: the start-up SDO list run by `SdoSequence` against the fake SDO server.
//! - `heartbeat`: `HeartbeatMonitor` fed from parsed frames with explicit times.
//! - `properties`: proptest round trips and no-panic properties.
//! - `regressions`: inputs that once broke something, one test each, named after the bug.

mod fake_drive;
mod heartbeat;
mod properties;
mod regressions;
mod startup;
mod state_machine;
