//! Any CiA 301 message, parsed by COB-ID with the predefined connection set.
//!
//! PDOs are returned as raw frames tagged with their default PDO number: their content
//! depends on the configured mapping ([`crate::pdo::PdoMapping::unpack`]). A stack that
//! moves PDO COB-IDs away from the defaults should match its mappings' COB-IDs before calling
//! [`Message::parse`].

use core::fmt;

use crate::cob::{CobKind, NodeId};
use crate::emcy::{EmcyError, Emergency};
use crate::frame::Frame;
use crate::nmt::{Heartbeat, HeartbeatError, NmtCommand, NmtError};
use crate::sdo::{SdoError, SdoRequest, SdoResponse};
use crate::sync::{Sync, SyncError};

/// A parsed CANopen message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Message {
    /// NMT command (0x000).
    Nmt(NmtCommand),
    /// SYNC (0x080).
    Sync(Sync),
    /// TIME stamp (0x100), not decoded.
    Time(Frame),
    /// EMCY (0x081..=0x0FF).
    Emergency(Emergency),
    /// A TPDO on a default COB-ID (0x180 / 0x280 / 0x380 / 0x480 + node).
    Tpdo {
        /// Default PDO number for that COB-ID, 1 to 4.
        number: u8,
        /// Producing node.
        node: NodeId,
        /// The frame, to unpack with the mapping.
        frame: Frame,
    },
    /// An RPDO on a default COB-ID (0x200 / 0x300 / 0x400 / 0x500 + node).
    Rpdo {
        /// Default PDO number for that COB-ID, 1 to 4.
        number: u8,
        /// Consuming node.
        node: NodeId,
        /// The frame, to unpack with the mapping.
        frame: Frame,
    },
    /// SDO request (0x601..=0x67F).
    SdoRequest(SdoRequest),
    /// SDO response (0x581..=0x5FF).
    SdoResponse(SdoResponse),
    /// Heartbeat / boot-up (0x701..=0x77F).
    Heartbeat(Heartbeat),
    /// Any other identifier (LSS, unassigned, vendor): the frame as received.
    Other(Frame),
}

/// Why a frame on a CANopen COB-ID is not a valid message of that service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageError {
    /// Invalid NMT command.
    Nmt(NmtError),
    /// Invalid SYNC.
    Sync(SyncError),
    /// Invalid EMCY.
    Emergency(EmcyError),
    /// Invalid or unsupported SDO frame.
    Sdo(SdoError),
    /// Invalid heartbeat.
    Heartbeat(HeartbeatError),
}

impl fmt::Display for MessageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MessageError::Nmt(e) => e.fmt(f),
            MessageError::Sync(e) => e.fmt(f),
            MessageError::Emergency(e) => e.fmt(f),
            MessageError::Sdo(e) => e.fmt(f),
            MessageError::Heartbeat(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for MessageError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            MessageError::Nmt(e) => Some(e),
            MessageError::Sync(e) => Some(e),
            MessageError::Emergency(e) => Some(e),
            MessageError::Sdo(e) => Some(e),
            MessageError::Heartbeat(e) => Some(e),
        }
    }
}

impl Message {
    /// Parses a frame according to its COB-ID.
    pub fn parse(frame: &Frame) -> Result<Message, MessageError> {
        Ok(match CobKind::classify(frame.id()) {
            CobKind::Nmt => Message::Nmt(NmtCommand::parse(frame).map_err(MessageError::Nmt)?),
            CobKind::Sync => Message::Sync(Sync::parse(frame).map_err(MessageError::Sync)?),
            CobKind::Time => Message::Time(*frame),
            CobKind::Emergency(_) => {
                Message::Emergency(Emergency::parse(frame).map_err(MessageError::Emergency)?)
            }
            CobKind::Tpdo { number, node } => Message::Tpdo {
                number,
                node,
                frame: *frame,
            },
            CobKind::Rpdo { number, node } => Message::Rpdo {
                number,
                node,
                frame: *frame,
            },
            CobKind::SdoRequest(_) => {
                Message::SdoRequest(SdoRequest::parse(frame).map_err(MessageError::Sdo)?)
            }
            CobKind::SdoResponse(_) => {
                Message::SdoResponse(SdoResponse::parse(frame).map_err(MessageError::Sdo)?)
            }
            CobKind::Heartbeat(_) => {
                Message::Heartbeat(Heartbeat::parse(frame).map_err(MessageError::Heartbeat)?)
            }
            CobKind::Other(_) => Message::Other(*frame),
        })
    }

    /// The frame of this message.
    pub fn emit(&self) -> Frame {
        match self {
            Message::Nmt(m) => m.emit(),
            Message::Sync(m) => m.emit(),
            Message::Emergency(m) => m.emit(),
            Message::SdoRequest(m) => m.emit(),
            Message::SdoResponse(m) => m.emit(),
            Message::Heartbeat(m) => m.emit(),
            Message::Time(f)
            | Message::Other(f)
            | Message::Tpdo { frame: f, .. }
            | Message::Rpdo { frame: f, .. } => *f,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::nmt::NmtState;
    use crate::sdo::{SdoData, SdoRequestKind};

    fn f(id: u16, d: &[u8]) -> Frame {
        Frame::new(id, d).unwrap()
    }

    fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    #[test]
    fn test_parse_each_service() {
        assert_eq!(
            Message::parse(&f(0x000, &[1, 1])),
            Ok(Message::Nmt(NmtCommand::start(n(1))))
        );
        assert_eq!(
            Message::parse(&f(0x080, &[])),
            Ok(Message::Sync(Sync::without_counter()))
        );
        assert!(matches!(
            Message::parse(&f(0x081, &[0x30, 0x81, 0x11, 0, 0, 0, 0, 0])),
            Ok(Message::Emergency(Emergency {
                error_code: 0x8130,
                ..
            }))
        ));
        assert!(matches!(
            Message::parse(&f(0x181, &[0x37, 0x06])),
            Ok(Message::Tpdo { number: 1, .. })
        ));
        assert!(matches!(
            Message::parse(&f(0x201, &[0x0F, 0x00, 0x03])),
            Ok(Message::Rpdo { number: 1, .. })
        ));
        let Ok(Message::SdoRequest(r)) =
            Message::parse(&f(0x601, &[0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0]))
        else {
            panic!()
        };
        assert_eq!(r.kind, SdoRequestKind::Download(SdoData::from_i8(3)));
        assert!(matches!(
            Message::parse(&f(0x581, &[0x60, 0x60, 0x60, 0, 0, 0, 0, 0])),
            Ok(Message::SdoResponse(_))
        ));
        assert_eq!(
            Message::parse(&f(0x701, &[0])),
            Ok(Message::Heartbeat(Heartbeat {
                node: n(1),
                state: NmtState::BootUp
            }))
        );
        assert!(matches!(
            Message::parse(&f(0x100, &[1, 2, 3, 4, 5, 6])),
            Ok(Message::Time(_))
        ));
        assert!(matches!(
            Message::parse(&f(0x7E5, &[0x04])),
            Ok(Message::Other(_))
        ));
    }

    #[test]
    fn test_errors_name_the_service() {
        let e = Message::parse(&f(0x581, &[0x41, 0x08, 0x10, 0, 0, 0, 0, 0])).unwrap_err();
        assert!(e.to_string().contains("segmented transfer not supported"));
        assert!(matches!(
            Message::parse(&f(0x080, &[0])),
            Err(MessageError::Sync(_))
        ));
        assert!(matches!(
            Message::parse(&f(0x000, &[1])),
            Err(MessageError::Nmt(_))
        ));
        assert!(matches!(
            Message::parse(&f(0x701, &[0x33])),
            Err(MessageError::Heartbeat(_))
        ));
        assert!(matches!(
            Message::parse(&f(0x081, &[0])),
            Err(MessageError::Emergency(_))
        ));
    }

    #[test]
    fn test_emit_round_trips() {
        for frame in [
            f(0x000, &[1, 1]),
            f(0x080, &[7]),
            f(0x081, &[0x30, 0x81, 0x11, 1, 2, 3, 4, 5]),
            f(0x181, &[0x37, 0x06]),
            f(0x601, &[0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0]),
            f(0x581, &[0x80, 0x60, 0x60, 0x00, 0x00, 0x00, 0x02, 0x06]),
            f(0x701, &[0x05]),
            f(0x100, &[1, 2, 3, 4, 5, 6]),
            f(0x7E4, &[]),
        ] {
            assert_eq!(Message::parse(&frame).unwrap().emit(), frame, "{frame}");
        }
    }
}
