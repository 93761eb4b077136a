//! Device-to-host messages. The driver parses them; the simulator emits them.
//!
//! | code | variant | data | frame length |
//! |---|---|---|---|
//! | `SA` | [`Reply::Standby`] | – | 5 |
//! | `SV` | [`Reply::Version`] | 3 opaque bytes | 8 |
//! | `SS` | [`Reply::Serial`] | serial u16 | 7 |
//! | `SU` | [`Reply::RotateDirection`] | direction u8 | 6 |
//! | `SR` | [`Reply::ReadReflector`] | layer, number, X i32, Y i32 | 15 |
//! | `SD` | [`Reply::DeleteReflector`] | layer, number, X i32, Y i32 | 15 |
//! | `SC` | [`Reply::ChangeReflector`] | echo of the request | 15 |
//! | `SI` | [`Reply::InsertReflector`] | echo of the request | 15 |
//! | `RG` | [`Reply::ReflectorRadius`] | layer, radius | 7 |
//! | `MA` | [`Reply::MappingMode`] | – | 5 |
//! | `MS` | [`Reply::Mapping`] | layer, count | 7 |
//! | `MR` | [`Reply::MappedReflector`] | layer, number, X i32, Y i32 | 15 |
//! | `PA` | [`Reply::PositioningMode`] | – | 5 |
//! | `PP` | [`Reply::Position`] | X i32, Y i32, orientation i16, quality u8, reflectors u8 | 17 |
//! | `PL` | [`Reply::Layer`] | layer (echo) | 6 |
//! | `PM` | [`Reply::LayerPose`] | layer, X, Y, orientation (echo) | 16 |
//! | `PO` | [`Reply::ActionRadii`] | min, max i32 (echo) | 13 |
//! | `PC` | [`Reply::Nearest`] | N (echo) | 6 |
//! | `UA` | [`Reply::UploadMode`] | – | 5 |
//! | `UR` | [`Reply::UploadReflector`] | layer, number, X i32, Y i32 | 15 |
//! | `DA` | [`Reply::DownloadMode`] | – | 5 |
//! | `DR` | [`Reply::DownloadReflector`] | layer, number | 7 |
//! | `?E` | [`Reply::Error`] | F0 function, F1 class, F2 group, F3 detail | 9 |
//!
//! Readings of the terse PROTOCOLS.md table, all from Player's `nav200.cc` checks:
//! - "`PA`; `PN` … 5": there is no separate `PN` reply; Player's `EnterPositioningInput`
//!   accepts a 5-byte `PA` frame, so `PN` is answered with [`Reply::PositioningMode`].
//! - "`Pv`/`Pw`/`PV` … 17": they are answered with the same `PP` frame as a plain position
//!   request ([`Reply::Position`]).
//! - "`SV`/`SS` … 8 / 7": `SV` carries 3 bytes whose meaning is not documented (kept opaque
//!   as [`Version`]); `SS` carries 2 bytes that Player reads as a `short` (decoded here as a
//!   `u16` in the configured byte order).
//! - `UR` → 15: layer, number, X, Y, like `SR`. `DR` → 7: layer, number.
//! - Error reply: Player only tests the function byte (`E`), so any mode byte is accepted
//!   and kept; the data is exactly 4 bytes (frame length 9).
//!
//! Every length is checked exactly: a known code with another length is a
//! [`ParseError::BadLength`].

use crate::codes;
use crate::device_error::DeviceError;
use crate::frame::{Code, Frame, FrameBuf, MIN_FRAME_LEN};
use crate::message::{
    EmitError, MessageKind, ParseError, build_frame, check_exact, copy_out, expect_data_len,
};
use crate::request::Request;
use crate::types::{
    ActionRadii, LayerPose, MappingResult, Payload, Position, Reflector, ReflectorId,
    ReflectorRadius, Version,
};
use crate::wire::{ByteOrder, Reader, Writer};

/// A reply from the NAV200 to the host.
///
/// ```
/// use agv_nav200::{ByteOrder, Position, Reply};
/// let bytes = [
///     0x02, 0x11, 0x50, 0x50, // STX, length 17, 'P', 'P'
///     0xE8, 0x03, 0x00, 0x00, // X = 1000 mm
///     0x18, 0xFC, 0xFF, 0xFF, // Y = -1000 mm
///     0x00, 0x40, // orientation 16384 = pi/2
///     0x64, 0x04, // quality 100, 4 reflectors
///     0x3C, // BCC: XOR of all the bytes above
/// ];
/// let Ok(Reply::Position(p)) = Reply::parse(&bytes, ByteOrder::Little) else { panic!() };
/// assert_eq!((p.x_m(), p.y_m()), (1.0, -1.0));
/// assert!(p.is_valid());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reply {
    /// `SA`: standby mode entered.
    Standby,
    /// `SV`: software version, 3 opaque bytes.
    Version(Version),
    /// `SS`: serial number (2 bytes, read in the configured byte order).
    Serial(u16),
    /// `SU`: rotation direction set (echo).
    RotateDirection {
        /// Direction byte, raw.
        direction: u8,
    },
    /// `SR`: a reflector's position.
    ReadReflector(Reflector),
    /// `SD`: the deleted reflector.
    DeleteReflector(Reflector),
    /// `SC`: the changed reflector (echo).
    ChangeReflector(Reflector),
    /// `SI`: the inserted reflector (echo).
    InsertReflector(Reflector),
    /// `RG`: a layer's reflector radius (answer to `RG` and `RS`).
    ReflectorRadius(ReflectorRadius),
    /// `MA`: mapping mode entered.
    MappingMode,
    /// `MS`: mapping finished (answer to `MS`, `MM`, `MN`).
    Mapping(MappingResult),
    /// `MR`: a mapped reflector.
    MappedReflector(Reflector),
    /// `PA`: positioning mode entered (answer to `PA` and `PN`).
    PositioningMode,
    /// `PP`: the position (answer to `PP`, `Pv`, `Pw`, `PV`).
    Position(Position),
    /// `PL`: layer selected (echo).
    Layer {
        /// Layer.
        layer: u8,
    },
    /// `PM`: layer and starting position set (echo).
    LayerPose(LayerPose),
    /// `PO`: action radii set (echo).
    ActionRadii(ActionRadii),
    /// `PC`: nearest-reflector count set (echo).
    Nearest {
        /// N.
        count: u8,
    },
    /// `UA`: upload mode entered.
    UploadMode,
    /// `UR`: one uploaded reflector.
    UploadReflector(Reflector),
    /// `DA`: download mode entered.
    DownloadMode,
    /// `DR`: one reflector downloaded.
    DownloadReflector(ReflectorId),
    /// Function `E`: the device rejected the last command.
    Error(DeviceError),
}

/// Data length of each reply code (error replies are handled before this table).
fn data_len_for(code: Code) -> Option<usize> {
    Some(match code {
        codes::SA => 0,
        codes::SV => Version::LEN,
        codes::SS => 2,
        codes::SU => 1,
        codes::SR | codes::SD | codes::SC | codes::SI => Reflector::LEN,
        codes::RG => ReflectorRadius::LEN,
        codes::MA => 0,
        codes::MS => MappingResult::LEN,
        codes::MR => Reflector::LEN,
        codes::PA => 0,
        codes::PP => Position::LEN,
        codes::PL => 1,
        codes::PM => LayerPose::LEN,
        codes::PO => ActionRadii::LEN,
        codes::PC => 1,
        codes::UA => 0,
        codes::UR => Reflector::LEN,
        codes::DA => 0,
        codes::DR => ReflectorId::LEN,
        _ => return None,
    })
}

const ERROR_DATA_LEN: usize = 4;

impl Reply {
    /// The mode/function pair (for an error reply: its mode byte and `E`).
    pub const fn code(&self) -> Code {
        match self {
            Reply::Standby => codes::SA,
            Reply::Version(_) => codes::SV,
            Reply::Serial(_) => codes::SS,
            Reply::RotateDirection { .. } => codes::SU,
            Reply::ReadReflector(_) => codes::SR,
            Reply::DeleteReflector(_) => codes::SD,
            Reply::ChangeReflector(_) => codes::SC,
            Reply::InsertReflector(_) => codes::SI,
            Reply::ReflectorRadius(_) => codes::RG,
            Reply::MappingMode => codes::MA,
            Reply::Mapping(_) => codes::MS,
            Reply::MappedReflector(_) => codes::MR,
            Reply::PositioningMode => codes::PA,
            Reply::Position(_) => codes::PP,
            Reply::Layer { .. } => codes::PL,
            Reply::LayerPose(_) => codes::PM,
            Reply::ActionRadii(_) => codes::PO,
            Reply::Nearest { .. } => codes::PC,
            Reply::UploadMode => codes::UA,
            Reply::UploadReflector(_) => codes::UR,
            Reply::DownloadMode => codes::DA,
            Reply::DownloadReflector(_) => codes::DR,
            Reply::Error(e) => Code::new(e.mode, codes::ERROR_FUNCTION),
        }
    }

    /// True if this is the answer `request` expects ([`Request::reply_code`]) or an error
    /// reply, which may answer any request.
    pub fn answers(&self, request: &Request) -> bool {
        matches!(self, Reply::Error(_)) || self.code() == request.reply_code()
    }

    /// The device error, if this is an error reply.
    pub const fn device_error(&self) -> Option<&DeviceError> {
        match self {
            Reply::Error(e) => Some(e),
            _ => None,
        }
    }

    fn data_len(&self) -> usize {
        match self {
            Reply::Error(_) => ERROR_DATA_LEN,
            _ => data_len_for(self.code()).unwrap_or(0),
        }
    }

    /// Length of the emitted frame in bytes (the value of its length byte).
    pub fn buffer_len(&self) -> usize {
        MIN_FRAME_LEN + self.data_len()
    }

    fn write_data(&self, w: &mut Writer<'_>) {
        match self {
            Reply::Standby
            | Reply::MappingMode
            | Reply::PositioningMode
            | Reply::UploadMode
            | Reply::DownloadMode => {}
            Reply::Version(v) => v.write(w),
            Reply::Serial(s) => w.u16(*s),
            Reply::RotateDirection { direction } => w.u8(*direction),
            Reply::ReadReflector(r)
            | Reply::DeleteReflector(r)
            | Reply::ChangeReflector(r)
            | Reply::InsertReflector(r)
            | Reply::MappedReflector(r)
            | Reply::UploadReflector(r) => r.write(w),
            Reply::ReflectorRadius(r) => r.write(w),
            Reply::Mapping(m) => m.write(w),
            Reply::Position(p) => p.write(w),
            Reply::Layer { layer } => w.u8(*layer),
            Reply::LayerPose(p) => p.write(w),
            Reply::ActionRadii(r) => r.write(w),
            Reply::Nearest { count } => w.u8(*count),
            Reply::DownloadReflector(id) => id.write(w),
            Reply::Error(e) => w.bytes(&[e.function, e.class, e.group, e.detail]),
        }
    }

    /// The complete frame (STX, length, code, data, BCC).
    pub fn to_frame(&self, order: ByteOrder) -> FrameBuf {
        build_frame(self.code(), self.data_len(), order, |w| self.write_data(w))
    }

    /// Writes the frame to the start of `out` and returns its length.
    pub fn emit(&self, out: &mut [u8], order: ByteOrder) -> Result<usize, EmitError> {
        copy_out(&self.to_frame(order), out)
    }

    /// Parses `bytes`, which must be exactly one frame.
    pub fn parse(bytes: &[u8], order: ByteOrder) -> Result<Reply, ParseError> {
        let frame = check_exact(bytes)?;
        Self::decode(frame.code(), frame.data(), order)
    }

    /// Parses a frame view (checked again here; bytes after the frame are ignored).
    pub fn parse_frame<T: AsRef<[u8]>>(
        frame: &Frame<T>,
        order: ByteOrder,
    ) -> Result<Reply, ParseError> {
        frame.check()?;
        Self::decode(frame.code(), frame.data(), order)
    }

    fn decode(code: Code, data: &[u8], order: ByteOrder) -> Result<Reply, ParseError> {
        let mut r = Reader::new(data, order);
        let r = &mut r;
        if code.function == codes::ERROR_FUNCTION {
            expect_data_len(MessageKind::Reply, code, data, ERROR_DATA_LEN)?;
            return Ok(Reply::Error(DeviceError {
                mode: code.mode,
                function: r.u8(),
                class: r.u8(),
                group: r.u8(),
                detail: r.u8(),
            }));
        }
        let unknown = ParseError::UnknownCode {
            kind: MessageKind::Reply,
            code,
        };
        let want = data_len_for(code).ok_or(unknown)?;
        expect_data_len(MessageKind::Reply, code, data, want)?;
        Ok(match code {
            codes::SA => Reply::Standby,
            codes::SV => Reply::Version(Version::read(r)),
            codes::SS => Reply::Serial(r.u16()),
            codes::SU => Reply::RotateDirection { direction: r.u8() },
            codes::SR => Reply::ReadReflector(Reflector::read(r)),
            codes::SD => Reply::DeleteReflector(Reflector::read(r)),
            codes::SC => Reply::ChangeReflector(Reflector::read(r)),
            codes::SI => Reply::InsertReflector(Reflector::read(r)),
            codes::RG => Reply::ReflectorRadius(ReflectorRadius::read(r)),
            codes::MA => Reply::MappingMode,
            codes::MS => Reply::Mapping(MappingResult::read(r)),
            codes::MR => Reply::MappedReflector(Reflector::read(r)),
            codes::PA => Reply::PositioningMode,
            codes::PP => Reply::Position(Position::read(r)),
            codes::PL => Reply::Layer { layer: r.u8() },
            codes::PM => Reply::LayerPose(LayerPose::read(r)),
            codes::PO => Reply::ActionRadii(ActionRadii::read(r)),
            codes::PC => Reply::Nearest { count: r.u8() },
            codes::UA => Reply::UploadMode,
            codes::UR => Reply::UploadReflector(Reflector::read(r)),
            codes::DA => Reply::DownloadMode,
            codes::DR => Reply::DownloadReflector(ReflectorId::read(r)),
            _ => return Err(unknown),
        })
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::device_error::{ErrorClass, ErrorDetail, ErrorGroup};
    use crate::frame::{FrameError, bcc};
    use crate::types::Speed;
    use core::f64::consts::PI;

    const LE: ByteOrder = ByteOrder::Little;
    const BE: ByteOrder = ByteOrder::Big;

    fn golden(reply: Reply, order: ByteOrder, bytes: &[u8]) {
        assert_eq!(reply.to_frame(order).as_bytes(), bytes, "{reply:?}");
        assert_eq!(reply.buffer_len(), bytes.len());
        let mut out = [0u8; 32];
        assert_eq!(reply.emit(&mut out, order), Ok(bytes.len()));
        assert_eq!(&out[..bytes.len()], bytes);
        assert_eq!(Reply::parse(bytes, order), Ok(reply));
    }

    /// A PP reply built by hand.
    ///
    /// X = 12345 mm = 0x00003039 -> LE 39 30 00 00
    /// Y = -2000 mm = 0xFFFFF830 -> LE 30 F8 FF FF
    /// orientation = -16384 (-pi/2) = 0xC000 -> LE 00 C0
    /// quality = 0x5A (90), reflectors = 0x06
    ///
    /// BCC: 02 ^ 11 = 13; ^ 50 = 43; ^ 50 = 13;
    ///      ^ 39 = 2A; ^ 30 = 1A; (00 00);
    ///      ^ 30 = 2A; ^ F8 = D2; ^ FF = 2D; ^ FF = D2;
    ///      (00); ^ C0 = 12; ^ 5A = 48; ^ 06 = 4E.
    const PP_REPLY_LE: [u8; 17] = [
        0x02, 0x11, 0x50, 0x50, 0x39, 0x30, 0x00, 0x00, 0x30, 0xF8, 0xFF, 0xFF, 0x00, 0xC0, 0x5A,
        0x06, 0x4E,
    ];
    /// The same reply big-endian: each field reversed, so the BCC is the same.
    const PP_REPLY_BE: [u8; 17] = [
        0x02, 0x11, 0x50, 0x50, 0x00, 0x00, 0x30, 0x39, 0xFF, 0xFF, 0xF8, 0x30, 0xC0, 0x00, 0x5A,
        0x06, 0x4E,
    ];
    const PP_POSITION: Position = Position {
        x_mm: 12345,
        y_mm: -2000,
        orientation: -16384,
        quality: 90,
        reflectors: 6,
    };

    #[test]
    fn test_position_reply_by_hand() {
        golden(Reply::Position(PP_POSITION), LE, &PP_REPLY_LE);
        golden(Reply::Position(PP_POSITION), BE, &PP_REPLY_BE);
        let Ok(Reply::Position(p)) = Reply::parse(&PP_REPLY_LE, LE) else {
            panic!("not a position");
        };
        assert_eq!(p.x_m(), 12.345);
        assert_eq!(p.y_m(), -2.0);
        assert_eq!(p.heading_rad(), -PI / 2.0);
        assert!(p.is_valid());
        // Read with the wrong byte order, the same bytes give another, still valid, value.
        let Ok(Reply::Position(wrong)) = Reply::parse(&PP_REPLY_LE, BE) else {
            panic!("not a position");
        };
        assert_eq!(wrong.x_mm, 0x3930_0000);
    }

    #[test]
    fn test_stall_reply() {
        let stall = Position {
            quality: 0xFF,
            ..PP_POSITION
        };
        let frame = Reply::Position(stall).to_frame(LE);
        let Ok(Reply::Position(p)) = Reply::parse(frame.as_bytes(), LE) else {
            panic!("not a position");
        };
        assert!(p.is_stall());
    }

    #[test]
    fn test_no_data_replies() {
        for (reply, mode, function) in [
            (Reply::Standby, b'S', b'A'),
            (Reply::MappingMode, b'M', b'A'),
            (Reply::PositioningMode, b'P', b'A'),
            (Reply::UploadMode, b'U', b'A'),
            (Reply::DownloadMode, b'D', b'A'),
        ] {
            golden(
                reply,
                LE,
                &[0x02, 0x05, mode, function, 0x07 ^ mode ^ function],
            );
        }
        golden(Reply::Standby, LE, &[0x02, 0x05, 0x53, 0x41, 0x15]);
    }

    #[test]
    fn test_standby_replies() {
        // SV 1.2.3: 02^08^53^56 = 0F; ^01^02^03 = 0F.
        golden(
            Reply::Version(Version([1, 2, 3])),
            LE,
            &[0x02, 0x08, 0x53, 0x56, 0x01, 0x02, 0x03, 0x0F],
        );
        // SS 0x1234: LE 34 12, BE 12 34; 02^07^53^53 = 05; ^34^12 = 23.
        golden(
            Reply::Serial(0x1234),
            LE,
            &[0x02, 0x07, 0x53, 0x53, 0x34, 0x12, 0x23],
        );
        golden(
            Reply::Serial(0x1234),
            BE,
            &[0x02, 0x07, 0x53, 0x53, 0x12, 0x34, 0x23],
        );
        // SU 1: 02^06^53^55 = 02; ^01 = 03.
        golden(
            Reply::RotateDirection { direction: 1 },
            LE,
            &[0x02, 0x06, 0x53, 0x55, 0x01, 0x03],
        );
        let r = Reflector {
            layer: 0,
            number: 7,
            x_mm: 256,
            y_mm: 65536,
        };
        // 256 = 00 01 00 00, 65536 = 00 00 01 00 (LE). Header 02^0F^53^52 = 0C;
        // ^00^07 = 0B; ^01 = 0A; ^01 = 0B.
        let sr = [
            0x02, 0x0F, 0x53, 0x52, 0x00, 0x07, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00,
            0x0B,
        ];
        golden(Reply::ReadReflector(r), LE, &sr);
        for (make, function) in [
            (Reply::DeleteReflector as fn(Reflector) -> Reply, b'D'),
            (Reply::ChangeReflector, b'C'),
            (Reply::InsertReflector, b'I'),
        ] {
            let mut bytes = sr;
            bytes[3] = function;
            bytes[14] = 0x0B ^ b'R' ^ function;
            golden(make(r), LE, &bytes);
        }
        let mut mr = sr;
        mr[2] = b'M';
        mr[14] = 0x0B ^ b'S' ^ b'M';
        golden(Reply::MappedReflector(r), LE, &mr);
        let mut ur = sr;
        ur[2] = b'U';
        ur[14] = 0x0B ^ b'S' ^ b'U';
        golden(Reply::UploadReflector(r), LE, &ur);
    }

    #[test]
    fn test_mode_replies() {
        // MS layer 1, 12 reflectors: 02^07^4D^53 = 1B; ^01^0C = 16.
        golden(
            Reply::Mapping(MappingResult {
                layer: 1,
                count: 12,
            }),
            LE,
            &[0x02, 0x07, 0x4D, 0x53, 0x01, 0x0C, 0x16],
        );
        // RG layer 1 radius 40: 02^07^52^47 = 10; ^01^28 = 39.
        golden(
            Reply::ReflectorRadius(ReflectorRadius {
                layer: 1,
                radius: 40,
            }),
            LE,
            &[0x02, 0x07, 0x52, 0x47, 0x01, 0x28, 0x39],
        );
        // PL 3: 02^06^50^4C = 18; ^03 = 1B.
        golden(
            Reply::Layer { layer: 3 },
            LE,
            &[0x02, 0x06, 0x50, 0x4C, 0x03, 0x1B],
        );
        // PC 5: 02^06^50^43 = 17; ^05 = 12.
        golden(
            Reply::Nearest { count: 5 },
            LE,
            &[0x02, 0x06, 0x50, 0x43, 0x05, 0x12],
        );
        // DR 2 9: 02^07^44^52 = 13; ^02^09 = 18.
        golden(
            Reply::DownloadReflector(ReflectorId {
                layer: 2,
                number: 9,
            }),
            LE,
            &[0x02, 0x07, 0x44, 0x52, 0x02, 0x09, 0x18],
        );
        // PO and PM echo the request layout; checked against the request encoder.
        let radii = ActionRadii {
            min_mm: 1000,
            max_mm: 30000,
        };
        let pose = LayerPose {
            layer: 2,
            x_mm: -1,
            y_mm: 1,
            orientation: -2,
        };
        for order in [LE, BE] {
            let req = Request::SetActionRadii(radii).to_frame(order);
            golden(Reply::ActionRadii(radii), order, req.as_bytes());
            let req = Request::SelectLayerAt(pose).to_frame(order);
            golden(Reply::LayerPose(pose), order, req.as_bytes());
        }
    }

    #[test]
    fn test_error_reply() {
        // Mode 'P', 'E', F0 'P', class 4, group 7, detail 9.
        // 02^09^50^45 = 1E; ^50 = 4E; ^04 = 4A; ^07 = 4D; ^09 = 44.
        let bytes = [0x02, 0x09, 0x50, 0x45, 0x50, 0x04, 0x07, 0x09, 0x44];
        let e = DeviceError {
            mode: b'P',
            function: b'P',
            class: 4,
            group: 7,
            detail: 9,
        };
        golden(Reply::Error(e), LE, &bytes);
        golden(Reply::Error(e), BE, &bytes);
        let reply = Reply::parse(&bytes, LE).unwrap();
        let e = reply.device_error().unwrap();
        assert_eq!(e.class(), Some(ErrorClass::SpuriousMeasurement));
        assert_eq!(e.group(), Some(ErrorGroup::Positioning));
        assert_eq!(e.detail(), Some(ErrorDetail::NoReflectorsInLayer));
        assert!(reply.answers(&Request::Position));
        // Unknown values and any mode byte are kept.
        let mut odd = [0x02, 0x09, 0x00, 0x45, 0xAA, 0xBB, 0xCC, 0xDD, 0x00];
        odd[8] = bcc(&odd[..8]);
        let Reply::Error(e) = Reply::parse(&odd, LE).unwrap() else {
            panic!("not an error");
        };
        assert_eq!(
            (e.mode, e.function, e.class, e.group, e.detail),
            (0, 0xAA, 0xBB, 0xCC, 0xDD)
        );
        assert_eq!(Reply::Error(e).to_frame(LE).as_bytes(), &odd);
        // An error reply with 3 data bytes is rejected.
        let mut short = [0x02, 0x08, 0x50, 0x45, 0x50, 0x04, 0x07, 0x00];
        short[7] = bcc(&short[..7]);
        assert_eq!(
            Reply::parse(&short, LE),
            Err(ParseError::BadLength {
                kind: MessageKind::Reply,
                code: Code::new(b'P', b'E'),
                length: 8,
                want: 9
            })
        );
    }

    #[test]
    fn test_answers() {
        let pos = Reply::Position(PP_POSITION);
        assert!(pos.answers(&Request::Position));
        assert!(pos.answers(&Request::PositionWithSpeed(Speed::default())));
        assert!(!pos.answers(&Request::Standby));
        assert!(Reply::PositioningMode.answers(&Request::PositioningWithInput { measurements: 1 }));
    }

    #[test]
    fn test_parse_errors() {
        // PP reply one byte short.
        let mut bytes = PP_REPLY_LE[..16].to_vec();
        bytes[1] = 16;
        bytes[15] = bcc(&bytes[..15]);
        assert_eq!(
            Reply::parse(&bytes, LE),
            Err(ParseError::BadLength {
                kind: MessageKind::Reply,
                code: codes::PP,
                length: 16,
                want: 17
            })
        );
        // A request-only code is not a reply.
        let pn = Request::PositioningWithInput { measurements: 1 }.to_frame(LE);
        assert_eq!(
            Reply::parse(pn.as_bytes(), LE),
            Err(ParseError::UnknownCode {
                kind: MessageKind::Reply,
                code: codes::PN
            })
        );
        let mut bad = PP_REPLY_LE;
        bad[16] ^= 0xFF;
        assert_eq!(
            Reply::parse(&bad, LE),
            Err(ParseError::Frame(FrameError::BadBcc {
                got: 0xB1,
                want: 0x4E
            }))
        );
        assert_eq!(
            Reply::parse(&bad, LE).unwrap_err().to_string(),
            "NAV200 frame: BCC mismatch (got 0xB1, want 0x4E)"
        );
    }
}
