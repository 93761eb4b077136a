//! The SDO codec: expedited request and response frames parsed and emitted, and why a frame
//! is not a valid expedited SDO (segmented and block transfers are named and refused).

use core::fmt;

use super::abort::AbortCode;
use super::data::SdoData;
use crate::cob::{NodeId, SDO_REQUEST_BASE, SDO_RESPONSE_BASE};
use crate::frame::Frame;

/// What a client asks of a server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SdoRequestKind {
    /// Read the object (command 0x40).
    Upload,
    /// Write the object (command 0x2F / 0x2B / 0x27 / 0x23, or 0x22).
    Download(SdoData),
    /// Abort the transfer (command 0x80) with a reason.
    Abort(AbortCode),
}

/// An SDO request, client to server (COB-ID 0x600 + node).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SdoRequest {
    /// The server (the node whose object dictionary is accessed).
    pub node: NodeId,
    /// Object index.
    pub index: u16,
    /// Object subindex.
    pub subindex: u8,
    /// What is asked.
    pub kind: SdoRequestKind,
}

/// What a server answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SdoResponseKind {
    /// The object's value (command 0x4F / 0x4B / 0x47 / 0x43, or 0x42).
    Upload(SdoData),
    /// The write was accepted (command 0x60).
    Download,
    /// The transfer failed (command 0x80).
    Abort(AbortCode),
}

/// An SDO response, server to client (COB-ID 0x580 + node).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SdoResponse {
    /// The server that answers.
    pub node: NodeId,
    /// Object index.
    pub index: u16,
    /// Object subindex.
    pub subindex: u8,
    /// The answer.
    pub kind: SdoResponseKind,
}

/// Which way an SDO frame travels (used in error messages).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SdoDirection {
    /// Client to server, COB-ID 0x600 + node.
    Request,
    /// Server to client, COB-ID 0x580 + node.
    Response,
}

impl SdoDirection {
    const fn words(self) -> &'static str {
        match self {
            SdoDirection::Request => "SDO request to",
            SdoDirection::Response => "SDO response from",
        }
    }
}

/// The transfer type a frame belongs to, when it is one this crate does not implement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UnsupportedTransfer {
    /// Segmented transfer (objects of more than 4 bytes, or servers that always segment).
    Segmented,
    /// Block transfer.
    Block,
}

/// Why a frame is not a valid expedited SDO request or response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoError {
    /// The identifier is not 0x601..=0x67F (request) / 0x581..=0x5FF (response).
    WrongCobId {
        /// Request or response was expected.
        direction: SdoDirection,
        /// The identifier received.
        id: u16,
    },
    /// DLC is not 8.
    Length {
        /// Request or response.
        direction: SdoDirection,
        /// The server node.
        node: NodeId,
        /// The DLC received.
        len: u8,
    },
    /// The command byte starts a segmented or block transfer, or is one of its segments.
    Unsupported {
        /// Request or response.
        direction: SdoDirection,
        /// The server node.
        node: NodeId,
        /// Byte 0.
        command: u8,
        /// Segmented or block.
        transfer: UnsupportedTransfer,
        /// Index and subindex, when the frame carries them (initiate frames do, segments
        /// do not).
        object: Option<(u16, u8)>,
    },
    /// The command byte is not a valid command in this direction (unknown specifier, or
    /// reserved bits set).
    InvalidCommand {
        /// Request or response.
        direction: SdoDirection,
        /// The server node.
        node: NodeId,
        /// Byte 0.
        command: u8,
    },
}

impl fmt::Display for SdoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SdoError::WrongCobId { direction, id } => {
                let want = match direction {
                    SdoDirection::Request => "0x601..=0x67F",
                    SdoDirection::Response => "0x581..=0x5FF",
                };
                write!(
                    f,
                    "{} node: COB-ID 0x{id:03X}, want {want}",
                    direction.words()
                )
            }
            SdoError::Length {
                direction,
                node,
                len,
            } => write!(f, "{} node {node}: DLC {len}, want 8", direction.words()),
            SdoError::Unsupported {
                direction,
                node,
                command,
                transfer,
                object,
            } => {
                let what = match transfer {
                    UnsupportedTransfer::Segmented => "segmented",
                    UnsupportedTransfer::Block => "block",
                };
                write!(
                    f,
                    "{} node {node}: {what} transfer not supported (command byte 0x{command:02X}",
                    direction.words()
                )?;
                if let Some((index, sub)) = object {
                    write!(f, " for 0x{index:04X} sub {sub}")?;
                }
                f.write_str("); only expedited transfers of 1 to 4 bytes are")
            }
            SdoError::InvalidCommand {
                direction,
                node,
                command,
            } => write!(
                f,
                "{} node {node}: invalid command byte 0x{command:02X} (byte 0)",
                direction.words()
            ),
        }
    }
}

impl core::error::Error for SdoError {}

/// Node of an SDO frame, from its COB-ID.
fn sdo_node(frame: &Frame, base: u16, direction: SdoDirection) -> Result<NodeId, SdoError> {
    let id = frame.id();
    id.checked_sub(base)
        .filter(|n| *n <= 0x7F)
        .and_then(|n| NodeId::new(n as u8).ok())
        .ok_or(SdoError::WrongCobId { direction, id })
}

/// Decodes the `n`, `e`, `s` bits of an initiate command (download request or upload
/// response) into expedited data. `Ok(None)` means a segmented initiate.
fn decode_expedited(cmd: u8, payload: [u8; 4]) -> Result<Option<SdoData>, ()> {
    let reserved = cmd & 0x10 != 0;
    let n = (cmd >> 2) & 0x03;
    let e = cmd & 0x02 != 0;
    let s = cmd & 0x01 != 0;
    if !e {
        return Ok(None);
    }
    if reserved {
        return Err(());
    }
    if s {
        let len = 4 - n;
        let mut bytes = [0u8; 4];
        for (i, (dst, src)) in bytes.iter_mut().zip(payload).enumerate() {
            if i < usize::from(len) {
                *dst = src;
            }
        }
        Ok(Some(SdoData {
            bytes,
            len,
            size_indicated: true,
        }))
    } else if n == 0 {
        Ok(Some(SdoData::size_not_indicated(payload)))
    } else {
        Err(())
    }
}

/// Command byte of an expedited initiate with `data`, given the specifier bits.
const fn encode_expedited(specifier: u8, data: &SdoData) -> u8 {
    if data.size_indicated {
        let n = 4u8.wrapping_sub(data.len) & 0x03;
        specifier | (n << 2) | 0x03
    } else {
        specifier | 0x02
    }
}

fn sdo_frame(id: u16, cmd: u8, index: u16, subindex: u8, payload: [u8; 4]) -> Frame {
    let [i0, i1] = index.to_le_bytes();
    let [d0, d1, d2, d3] = payload;
    Frame::from_raw(id, 8, [cmd, i0, i1, subindex, d0, d1, d2, d3])
}

impl SdoRequest {
    /// Read `index`:`subindex` of `node`.
    pub const fn upload(node: NodeId, index: u16, subindex: u8) -> Self {
        SdoRequest {
            node,
            index,
            subindex,
            kind: SdoRequestKind::Upload,
        }
    }

    /// Write `data` to `index`:`subindex` of `node`.
    pub const fn download(node: NodeId, index: u16, subindex: u8, data: SdoData) -> Self {
        SdoRequest {
            node,
            index,
            subindex,
            kind: SdoRequestKind::Download(data),
        }
    }

    /// Abort a transfer of `index`:`subindex` on `node`.
    pub const fn abort(node: NodeId, index: u16, subindex: u8, code: AbortCode) -> Self {
        SdoRequest {
            node,
            index,
            subindex,
            kind: SdoRequestKind::Abort(code),
        }
    }

    /// Parses a request frame (what a server, e.g. an emulated drive, receives).
    pub fn parse(frame: &Frame) -> Result<Self, SdoError> {
        let direction = SdoDirection::Request;
        let node = sdo_node(frame, SDO_REQUEST_BASE, direction)?;
        if frame.len() != 8 {
            return Err(SdoError::Length {
                direction,
                node,
                len: frame.len(),
            });
        }
        let [cmd, i0, i1, subindex, d0, d1, d2, d3] = *frame.raw_data();
        let index = u16::from_le_bytes([i0, i1]);
        let payload = [d0, d1, d2, d3];
        let invalid = SdoError::InvalidCommand {
            direction,
            node,
            command: cmd,
        };
        let unsupported = |transfer, object| SdoError::Unsupported {
            direction,
            node,
            command: cmd,
            transfer,
            object,
        };
        let kind = match cmd >> 5 {
            // Download segment / upload segment request.
            0 | 3 => return Err(unsupported(UnsupportedTransfer::Segmented, None)),
            1 => match decode_expedited(cmd, payload) {
                Ok(Some(data)) => SdoRequestKind::Download(data),
                Ok(None) => {
                    return Err(unsupported(
                        UnsupportedTransfer::Segmented,
                        Some((index, subindex)),
                    ));
                }
                Err(()) => return Err(invalid),
            },
            2 if cmd == 0x40 => SdoRequestKind::Upload,
            4 if cmd == 0x80 => SdoRequestKind::Abort(AbortCode(u32::from_le_bytes(payload))),
            5 | 6 => {
                return Err(unsupported(
                    UnsupportedTransfer::Block,
                    Some((index, subindex)),
                ));
            }
            _ => return Err(invalid),
        };
        Ok(SdoRequest {
            node,
            index,
            subindex,
            kind,
        })
    }

    /// The frame of this request.
    pub fn emit(&self) -> Frame {
        let (cmd, payload) = match self.kind {
            SdoRequestKind::Upload => (0x40, [0; 4]),
            SdoRequestKind::Download(d) => (encode_expedited(0x20, &d), d.bytes),
            SdoRequestKind::Abort(code) => (0x80, code.0.to_le_bytes()),
        };
        sdo_frame(
            SDO_REQUEST_BASE + self.node.offset(),
            cmd,
            self.index,
            self.subindex,
            payload,
        )
    }
}

impl SdoResponse {
    /// Parses a response frame (what the master receives).
    pub fn parse(frame: &Frame) -> Result<Self, SdoError> {
        let direction = SdoDirection::Response;
        let node = sdo_node(frame, SDO_RESPONSE_BASE, direction)?;
        if frame.len() != 8 {
            return Err(SdoError::Length {
                direction,
                node,
                len: frame.len(),
            });
        }
        let [cmd, i0, i1, subindex, d0, d1, d2, d3] = *frame.raw_data();
        let index = u16::from_le_bytes([i0, i1]);
        let payload = [d0, d1, d2, d3];
        let invalid = SdoError::InvalidCommand {
            direction,
            node,
            command: cmd,
        };
        let unsupported = |transfer, object| SdoError::Unsupported {
            direction,
            node,
            command: cmd,
            transfer,
            object,
        };
        let kind = match cmd >> 5 {
            // Upload segment / download segment response.
            0 | 1 => return Err(unsupported(UnsupportedTransfer::Segmented, None)),
            2 => match decode_expedited(cmd, payload) {
                Ok(Some(data)) => SdoResponseKind::Upload(data),
                Ok(None) => {
                    return Err(unsupported(
                        UnsupportedTransfer::Segmented,
                        Some((index, subindex)),
                    ));
                }
                Err(()) => return Err(invalid),
            },
            3 if cmd == 0x60 => SdoResponseKind::Download,
            4 if cmd == 0x80 => SdoResponseKind::Abort(AbortCode(u32::from_le_bytes(payload))),
            5 | 6 => {
                return Err(unsupported(
                    UnsupportedTransfer::Block,
                    Some((index, subindex)),
                ));
            }
            _ => return Err(invalid),
        };
        Ok(SdoResponse {
            node,
            index,
            subindex,
            kind,
        })
    }

    /// The frame of this response.
    pub fn emit(&self) -> Frame {
        let (cmd, payload) = match self.kind {
            SdoResponseKind::Upload(d) => (encode_expedited(0x40, &d), d.bytes),
            SdoResponseKind::Download => (0x60, [0; 4]),
            SdoResponseKind::Abort(code) => (0x80, code.0.to_le_bytes()),
        };
        sdo_frame(
            SDO_RESPONSE_BASE + self.node.offset(),
            cmd,
            self.index,
            self.subindex,
            payload,
        )
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::sdo::fixtures::*;

    #[test]
    fn test_parse_downloads() {
        assert_eq!(
            SdoRequest::parse(&frame(0x601, &SET_MODE_3)),
            Ok(SdoRequest::download(n(1), 0x6060, 0, SdoData::from_i8(3)))
        );
        assert_eq!(
            SdoRequest::parse(&frame(0x601, &SHUTDOWN)),
            Ok(SdoRequest::download(n(1), 0x6040, 0, SdoData::from_u16(6)))
        );
        assert_eq!(
            SdoRequest::parse(&frame(0x601, &TARGET_VELOCITY_1000)),
            Ok(SdoRequest::download(
                n(1),
                0x60FF,
                0,
                SdoData::from_i32(1000)
            ))
        );
    }

    #[test]
    fn test_emit_downloads() {
        let mode = SdoRequest::download(n(1), 0x6060, 0, SdoData::from_i8(3)).emit();
        assert_eq!(mode.to_string(), "601#2F60600003000000");
        let sd = SdoRequest::download(n(1), 0x6040, 0, SdoData::from_u16(6)).emit();
        assert_eq!(sd.to_string(), "601#2B40600006000000");
        let tv = SdoRequest::download(n(1), 0x60FF, 0, SdoData::from_i32(1000)).emit();
        assert_eq!(tv.to_string(), "601#23FF6000E8030000");
        let three = SdoRequest::download(n(1), 0x2000, 1, SdoData::new(&[1, 2, 3]).unwrap());
        assert_eq!(three.emit().to_string(), "601#2700200101020300");
        let unsized_ =
            SdoRequest::download(n(1), 0x2000, 1, SdoData::size_not_indicated([1, 2, 3, 4]));
        assert_eq!(unsized_.emit().to_string(), "601#2200200101020304");
        assert_eq!(SdoRequest::parse(&unsized_.emit()), Ok(unsized_));
    }

    #[test]
    fn test_upload_request() {
        let r = SdoRequest::upload(n(1), 0x6041, 0);
        assert_eq!(r.emit(), frame(0x601, &READ_STATUSWORD));
        assert_eq!(SdoRequest::parse(&frame(0x601, &READ_STATUSWORD)), Ok(r));
    }

    #[test]
    fn test_upload_responses() {
        let r = SdoResponse::parse(&frame(0x581, &STATUSWORD_REPLY)).unwrap();
        assert_eq!(r.node, n(1));
        assert_eq!((r.index, r.subindex), (0x6041, 0));
        let SdoResponseKind::Upload(d) = r.kind else {
            panic!("not an upload: {r:?}")
        };
        assert_eq!(d.len(), 2);
        assert_eq!(d.to_u32(), 0x0237);
        assert_eq!(r.emit(), frame(0x581, &STATUSWORD_REPLY));
        // Each size-indicated command byte.
        for (cmd, len) in [(0x4F, 1), (0x4B, 2), (0x47, 3), (0x43, 4)] {
            let f = frame(0x585, &[cmd, 0x64, 0x60, 0, 0xAA, 0xBB, 0xCC, 0xDD]);
            let r = SdoResponse::parse(&f).unwrap();
            let SdoResponseKind::Upload(d) = r.kind else {
                panic!()
            };
            assert_eq!(d.len(), len);
            assert_eq!(d.bytes(), &[0xAA, 0xBB, 0xCC, 0xDD][..usize::from(len)]);
            // Unused bytes are dropped: emit writes zeros there.
            let mut want = [cmd, 0x64, 0x60, 0, 0, 0, 0, 0];
            want[4..4 + usize::from(len)].copy_from_slice(d.bytes());
            assert_eq!(r.emit().data(), &want);
        }
        // 0x42: size not indicated.
        let f = frame(0x581, &[0x42, 0x64, 0x60, 0, 0x01, 0x02, 0x03, 0x84]);
        let r = SdoResponse::parse(&f).unwrap();
        let SdoResponseKind::Upload(d) = r.kind else {
            panic!()
        };
        assert!(!d.size_indicated());
        assert_eq!(d.to_u32(), 0x8403_0201);
        assert_eq!(d.to_i32(), 0x8403_0201_u32 as i32);
        assert_eq!(r.emit(), f);
    }

    #[test]
    fn test_download_response_and_abort() {
        let ok = SdoResponse {
            node: n(1),
            index: 0x6060,
            subindex: 0,
            kind: SdoResponseKind::Download,
        };
        assert_eq!(SdoResponse::parse(&frame(0x581, &WRITE_OK)), Ok(ok));
        assert_eq!(ok.emit(), frame(0x581, &WRITE_OK));
        let abort = SdoResponse {
            kind: SdoResponseKind::Abort(AbortCode::NO_OBJECT),
            ..ok
        };
        assert_eq!(
            SdoResponse::parse(&frame(0x581, &ABORT_NO_OBJECT)),
            Ok(abort)
        );
        assert_eq!(abort.emit().to_string(), "581#8060600000000206");
        // A client abort travels on the request COB-ID.
        let client_abort = SdoRequest::abort(n(1), 0x6060, 0, AbortCode::TIMEOUT);
        assert_eq!(client_abort.emit().to_string(), "601#8060600000000405");
        assert_eq!(SdoRequest::parse(&client_abort.emit()), Ok(client_abort));
    }

    #[test]
    fn test_segmented_is_an_error_not_a_panic() {
        // Server starts a segmented upload of 0x1008 (device name), size 10 indicated.
        let f = frame(0x581, &[0x41, 0x08, 0x10, 0x00, 0x0A, 0, 0, 0]);
        let e = SdoResponse::parse(&f).unwrap_err();
        assert_eq!(
            e,
            SdoError::Unsupported {
                direction: SdoDirection::Response,
                node: n(1),
                command: 0x41,
                transfer: UnsupportedTransfer::Segmented,
                object: Some((0x1008, 0)),
            }
        );
        assert_eq!(
            e.to_string(),
            "SDO response from node 1: segmented transfer not supported \
             (command byte 0x41 for 0x1008 sub 0); only expedited transfers of 1 to 4 bytes are"
        );
        // Segmented download initiate (0x21), download segment (0x00), upload segment
        // request (0x60), and their responses (0x20, 0x00).
        for cmd in [0x21u8, 0x20, 0x00, 0x60, 0x70, 0x1F] {
            assert!(matches!(
                SdoRequest::parse(&frame(0x601, &[cmd, 0, 0, 0, 0, 0, 0, 0])),
                Err(SdoError::Unsupported {
                    transfer: UnsupportedTransfer::Segmented,
                    ..
                })
            ));
        }
        for cmd in [0x00u8, 0x10, 0x20, 0x30, 0x40] {
            assert!(matches!(
                SdoResponse::parse(&frame(0x581, &[cmd, 0, 0, 0, 0, 0, 0, 0])),
                Err(SdoError::Unsupported {
                    transfer: UnsupportedTransfer::Segmented,
                    ..
                })
            ));
        }
        for cmd in [0xA0u8, 0xC0, 0xC6] {
            assert!(matches!(
                SdoResponse::parse(&frame(0x581, &[cmd, 0, 0, 0, 0, 0, 0, 0])),
                Err(SdoError::Unsupported {
                    transfer: UnsupportedTransfer::Block,
                    ..
                })
            ));
        }
    }

    #[test]
    fn test_parse_errors() {
        assert_eq!(
            SdoResponse::parse(&frame(0x601, &WRITE_OK)),
            Err(SdoError::WrongCobId {
                direction: SdoDirection::Response,
                id: 0x601
            })
        );
        assert_eq!(
            SdoRequest::parse(&frame(0x600, &SET_MODE_3)),
            Err(SdoError::WrongCobId {
                direction: SdoDirection::Request,
                id: 0x600
            })
        );
        assert_eq!(
            SdoRequest::parse(&frame(0x601, &SET_MODE_3[..4])),
            Err(SdoError::Length {
                direction: SdoDirection::Request,
                node: n(1),
                len: 4
            })
        );
        for cmd in [0x41u8, 0x48, 0x81, 0xE0, 0x33, 0x26] {
            assert!(
                matches!(
                    SdoRequest::parse(&frame(0x601, &[cmd, 0, 0, 0, 0, 0, 0, 0])),
                    Err(SdoError::InvalidCommand { .. })
                ),
                "0x{cmd:02X}"
            );
        }
        assert_eq!(
            SdoResponse::parse(&frame(0x581, &[0xE0, 0, 0, 0, 0, 0, 0, 0]))
                .unwrap_err()
                .to_string(),
            "SDO response from node 1: invalid command byte 0xE0 (byte 0)"
        );
    }
}
