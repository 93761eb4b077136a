//! Expedited SDO (service data object) transfers: requests, responses, abort codes, and a
//! pure client that runs one transfer (or a list of them) with a timeout.
//!
//! One concept per file:
//!
//! - `wire`: the codec, [`SdoRequest`] / [`SdoResponse`] frames both ways and why a frame is
//!   no valid expedited SDO ([`SdoError`]);
//! - `data`: the up to 4 bytes of an expedited transfer ([`SdoData`]);
//! - `abort`: the CiA 301 abort codes ([`AbortCode`]);
//! - `client`: one transfer in flight with its timeout ([`SdoClient`], [`SdoReply`],
//!   [`SdoTransferError`]);
//! - `sequence`: a node's list of requests run one after the other with retries
//!   ([`SdoRequestList`], [`SdoSequence`]).
//!
//! Every SDO frame has DLC 8: `[0]` command byte, `[1..2]` index (little-endian), `[3]`
//! subindex, `[4..7]` data (little-endian). Requests go to COB-ID 0x600 + node, responses
//! come back on 0x580 + node.
//!
//! | command | direction | meaning |
//! |---|---|---|
//! | 0x40 | request | upload (read) |
//! | 0x4F / 0x4B / 0x47 / 0x43 | response | upload reply with 1 / 2 / 3 / 4 bytes |
//! | 0x42 | response | upload reply, size not indicated (4 bytes) |
//! | 0x2F / 0x2B / 0x27 / 0x23 | request | download (write) of 1 / 2 / 3 / 4 bytes |
//! | 0x22 | request | download, size not indicated (4 bytes) |
//! | 0x60 | response | download confirmed |
//! | 0x80 | either | abort, data = u32 abort code |
//!
//! Segmented and block transfers are not supported: a frame that starts or continues one
//! parses to [`SdoError::Unsupported`] (never a panic), and [`SdoClient`] turns that into a
//! failed transfer. Objects of more than 4 bytes (strings, domains) cannot be read here.

mod abort;
mod client;
mod data;
mod sequence;
mod wire;

pub use abort::AbortCode;
pub use client::{DEFAULT_SDO_TIMEOUT_S, SdoClient, SdoReply, SdoTransferError};
pub use data::{SdoData, SdoDataError};
pub use sequence::{SDO_LIST_CAPACITY, SdoListFull, SdoRequestList, SdoSequence, SequenceAction};
pub use wire::{
    SdoDirection, SdoError, SdoRequest, SdoRequestKind, SdoResponse, SdoResponseKind,
    UnsupportedTransfer,
};

/// Frames and helpers the tests of every file share (PROTOCOLS.md §3 frames for node 1).
#[cfg(test)]
mod fixtures {
    use crate::cob::NodeId;
    use crate::frame::Frame;

    pub(super) fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    pub(super) fn frame(id: u16, d: &[u8]) -> Frame {
        Frame::new(id, d).unwrap()
    }

    // PROTOCOLS.md §3 frames for node 1.
    pub(super) static SET_MODE_3: [u8; 8] = [0x2F, 0x60, 0x60, 0x00, 0x03, 0x00, 0x00, 0x00];
    pub(super) static SHUTDOWN: [u8; 8] = [0x2B, 0x40, 0x60, 0x00, 0x06, 0x00, 0x00, 0x00];
    pub(super) static TARGET_VELOCITY_1000: [u8; 8] =
        [0x23, 0xFF, 0x60, 0x00, 0xE8, 0x03, 0x00, 0x00];
    // Read the statusword: `601#4041600000000000`.
    pub(super) static READ_STATUSWORD: [u8; 8] = [0x40, 0x41, 0x60, 0x00, 0x00, 0x00, 0x00, 0x00];
    // Statusword 0x0237 read back: `581#4B41600037020000`.
    pub(super) static STATUSWORD_REPLY: [u8; 8] = [0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0x00, 0x00];
    // Write confirmed for 0x6060 sub 0: `581#6060600000000000`.
    pub(super) static WRITE_OK: [u8; 8] = [0x60, 0x60, 0x60, 0x00, 0x00, 0x00, 0x00, 0x00];
    // Abort 0x06020000 for 0x6060 sub 0: `581#8060600000000206`.
    pub(super) static ABORT_NO_OBJECT: [u8; 8] = [0x80, 0x60, 0x60, 0x00, 0x00, 0x00, 0x02, 0x06];
}
