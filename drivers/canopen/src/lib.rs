//! CANopen (CiA 301) and CiA 402 drive profile, sans I/O: frames in, typed values out, and
//! back; plus the master-side logic for our two BLDC wheel drives.
//!
//! Nothing here opens a socket or reads a clock. Time is an argument (`now_s`, seconds on
//! any monotonic clock), frames are [`Frame`] values the transport (socketcan, a candump log,
//! the HIL simulator) hands in and takes out.
//!
//! # Modules
//!
//! - [`frame`]: the CANopen CAN frame (11-bit id, 0 to 8 bytes), validated on construction,
//!   and the one conversion each way with the transports' [`agv_can::CanFrame`].
//! - [`cob`]: node ids and COB-ID classification (predefined connection set).
//! - [`nmt`]: NMT commands, heartbeat / boot-up, and the [`HeartbeatMonitor`] consumer.
//! - [`sync`]: SYNC with or without counter, and the master's [`SyncProducer`].
//! - [`emcy`]: EMCY messages and the CiA 301 error-code classes.
//! - [`sdo`]: expedited SDO requests / responses, abort codes, and a pure [`SdoClient`] /
//!   [`SdoSequence`] with timeouts. Segmented and block transfers are refused with a clear
//!   error.
//! - [`pdo`]: PDO mappings from configuration (pack / unpack, and the SDO writes that
//!   configure them on a node).
//! - [`message`]: one [`Message`] enum over every service.
//! - [`cia402`]: statusword states, controlword commands, and [`DriveMaster`], which steers a
//!   drive from any state to Operation Enabled (or stops it) and reports stuck transitions.
//! - [`drive`]: our drives' PDO layout, start-up SDOs and typed command / feedback frames.
//! - [`candump`]: what a `candump -L` log means to CANopen ([`candump::meaning`]), on top of
//!   the log format of [`agv_can::candump`] (re-exported there).
//! - [`encoder`]: the 32-bit position [`Unwrapper`] and the counts / rad and rad/s / drive
//!   velocity unit conversions ([`WheelScale`]).
//!
//! # Contract
//!
//! - No input can make any function of this crate panic: not frame bytes, lengths or ids,
//!   not statuswords, encoder counts, times (including NaN and infinities) or configuration
//!   values. Invalid input is a typed error (one enum per operation, every variant
//!   documented, `Display` naming the node, field and byte), never an index out of bounds:
//!   parsers read fixed-size arrays after checking the DLC, use `get` elsewhere, and never
//!   `unwrap` input. `cargo fuzz run canopen` exercises every parser and state machine.
//! - No allocation: frames, SDO request lists and PDO values are fixed-size `Copy` values.
//! - No `unsafe`.
//!
//! # Example
//!
//! ```
//! use agv_canopen::{DriveConfig, DriveMaster, DriveMasterConfig, DriveTarget, Frame, Message, NodeId};
//!
//! let node = NodeId::new(1).unwrap();
//! let cfg = DriveConfig::new(node);
//! // Start-up: SDO writes while pre-operational, then NMT start.
//! let startup = cfg.startup_requests().unwrap();
//! assert_eq!(startup.as_slice().last().unwrap().emit().to_string(), "601#2F60600003000000");
//! assert_eq!(cfg.nmt_start().emit().to_string(), "000#0101");
//!
//! // Every SYNC: decode the TPDOs, step the state machine, send the RPDO.
//! let mut master = DriveMaster::new(node, DriveMasterConfig::default());
//! master.set_target(DriveTarget::Operational);
//! let tpdo1 = Frame::new(0x181, &[0x40, 0x02, 0, 0, 0, 0]).unwrap(); // switch on disabled
//! assert!(matches!(Message::parse(&tpdo1), Ok(Message::Tpdo { number: 1, .. })));
//! let mut fb = Default::default();
//! cfg.pdos.decode_feedback(&tpdo1, &mut fb).unwrap();
//! let cw = master.next_controlword(0.0, fb.statusword.unwrap_or(0));
//! assert_eq!(cw, 0x0006); // shutdown
//! let rpdo = cfg.pdos.command_frame(cw, 0).unwrap();
//! assert_eq!(rpdo.to_string(), "201#060000000000");
//! ```

#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod candump;
pub mod cia402;
pub mod cob;
pub mod drive;
pub mod emcy;
pub mod encoder;
pub mod frame;
pub mod message;
pub mod nmt;
pub mod pdo;
pub mod sdo;
pub mod sync;

/// Time comparisons shared by the timeouts.
mod time {
    use core::cmp::Ordering;

    /// `true` if `elapsed` is past `limit`, or either is NaN: a broken clock or
    /// configuration reports a timeout rather than hiding one.
    pub(crate) fn exceeds(elapsed: f64, limit: f64) -> bool {
        !matches!(
            elapsed.partial_cmp(&limit),
            Some(Ordering::Less | Ordering::Equal)
        )
    }
}

pub use cia402::{
    Cia402State, Command, DriveMaster, DriveMasterConfig, DriveStatus, DriveTarget, QuickStopExit,
    TransitionTimeout,
};
pub use cob::{CobKind, NodeId, NodeIdError};
pub use drive::{BrakeObject, Braking, DriveConfig, DriveFeedback, DrivePdos};
pub use emcy::{EmcyError, Emergency, ErrorClass};
pub use encoder::{ScaleError, Unwrapper, VelocityUnit, WheelScale};
pub use frame::{Frame, FrameError, NotCanopen};
pub use message::{Message, MessageError};
pub use nmt::{
    Heartbeat, HeartbeatError, HeartbeatEvent, HeartbeatMonitor, Liveness, NmtCommand,
    NmtCommandSpecifier, NmtError, NmtState, NmtTarget,
};
pub use pdo::{PdoDirection, PdoEntry, PdoMapping, PdoValues};
pub use sdo::{
    AbortCode, SdoClient, SdoData, SdoError, SdoReply, SdoRequest, SdoRequestKind, SdoRequestList,
    SdoResponse, SdoResponseKind, SdoSequence, SdoTransferError, SequenceAction,
};
pub use sync::{Sync, SyncError, SyncProducer};
