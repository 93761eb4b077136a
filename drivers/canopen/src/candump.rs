//! What a `candump -L` log means to CANopen.
//!
//! The log format itself (grammar, error frames, the line reader) is a log of CAN frames and
//! lives in [`agv_can::candump`]; it is re-exported here so that one `use` serves a CANopen
//! tool. On top of it, [`meaning`] says what one logged frame is to CANopen: a message of
//! the predefined connection set (parsed by [`Message::parse`]), or why it is none (an error
//! frame, a remote, CAN FD or 29-bit frame). `agv decode can` renders that as text or JSON.
//!
//! ```
//! use agv_canopen::candump::{meaning, parse_line, Logged};
//! use agv_canopen::Message;
//! let r = parse_line("(1735270496.916858) can0 080#").unwrap();
//! assert!(matches!(meaning(&r.frame), Logged::Canopen { message: Ok(Message::Sync(_)), .. }));
//! let r = parse_line("(1735270496.916858) can0 20000040#0000000000000000").unwrap();
//! assert!(matches!(meaning(&r.frame), Logged::Error(e) if e.bus_off));
//! ```

pub use agv_can::candump::*;
pub use agv_can::{BusError, err};

use agv_can::CanFrame;

use crate::frame::{Frame, NotCanopen};
use crate::message::{Message, MessageError};

/// What one logged frame is to CANopen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Logged {
    /// A standard-id data frame: the CANopen frame, and the message it parses to or why it
    /// is not a valid message of its service (a heartbeat of 3 bytes, a segmented SDO, ...).
    Canopen {
        /// The frame.
        frame: Frame,
        /// Its message.
        message: Result<Message, MessageError>,
    },
    /// An error frame, decoded.
    Error(BusError),
    /// A remote frame (no CANopen service here uses RTR) requesting `len` bytes.
    Remote {
        /// The requested length.
        len: u8,
    },
    /// A 29-bit id: not the predefined connection set.
    Extended,
    /// A CAN FD frame: CiA 301 runs on classic CAN.
    Fd {
        /// The flags digit of the log.
        flags: u8,
    },
}

/// What `frame` is to CANopen; never fails, never panics.
pub fn meaning(frame: &LogFrame) -> Logged {
    if let FrameKind::Fd { flags } = frame.kind() {
        return Logged::Fd { flags };
    }
    let Ok(can) = CanFrame::try_from(frame) else {
        // Only FD frames are refused, handled above.
        return Logged::Fd { flags: 0 };
    };
    match Frame::try_from(&can) {
        Ok(frame) => Logged::Canopen {
            frame,
            message: Message::parse(&frame),
        },
        Err(NotCanopen::Error { .. }) => Logged::Error(can.bus_error().unwrap_or_default()),
        Err(NotCanopen::Remote { .. }) => Logged::Remote { len: frame.len() },
        Err(NotCanopen::Extended { .. }) => Logged::Extended,
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn of(line: &str) -> Logged {
        meaning(&parse_line(line).unwrap().frame)
    }

    #[test]
    fn test_each_kind_of_logged_frame() {
        assert!(matches!(
            of("(1.000000) can0 701#05"),
            Logged::Canopen {
                message: Ok(Message::Heartbeat(_)),
                ..
            }
        ));
        assert!(matches!(
            of("(1.000000) can0 701#0505"),
            Logged::Canopen {
                message: Err(MessageError::Heartbeat(_)),
                ..
            }
        ));
        assert_eq!(of("(1.000000) can0 701#R1"), Logged::Remote { len: 1 });
        assert_eq!(of("(1.000000) can0 00000701#05"), Logged::Extended);
        assert_eq!(of("(1.000000) can0 701##5AA"), Logged::Fd { flags: 5 });
        match of("(1.000000) can0 20000044#0020000000000000") {
            Logged::Error(e) => {
                assert_eq!(
                    e.to_string(),
                    "controller problem (TX error passive); bus-off"
                )
            }
            other => panic!("{other:?}"),
        }
        // A raw DLC on 8 bytes: CANopen reads the 8 bytes.
        assert!(matches!(
            of("(1.000000) can0 181#1122334455667788_9"),
            Logged::Canopen { message: Ok(Message::Tpdo { number: 1, .. }), frame } if frame.len() == 8
        ));
    }
}
