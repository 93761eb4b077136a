//! Host-to-device messages. The driver emits them; the simulator parses them.
//!
//! | code | variant | data | frame length |
//! |---|---|---|---|
//! | `SA` | [`Request::Standby`] | – | 5 |
//! | `SV` | [`Request::Version`] | – | 5 |
//! | `SS` | [`Request::Serial`] | – | 5 |
//! | `SU` | [`Request::RotateDirection`] | direction u8 | 6 |
//! | `SR` | [`Request::ReadReflector`] | layer, number | 7 |
//! | `SD` | [`Request::DeleteReflector`] | layer, number | 7 |
//! | `SC` | [`Request::ChangeReflector`] | layer, number, X i32, Y i32 | 15 |
//! | `SI` | [`Request::InsertReflector`] | layer, number, X i32, Y i32 | 15 |
//! | `RG` | [`Request::GetReflectorRadius`] | layer | 6 |
//! | `RS` | [`Request::SetReflectorRadius`] | layer, radius | 7 |
//! | `MA` | [`Request::MappingMode`] | – | 5 |
//! | `MS` | [`Request::StartMapping`] | layer, X i32, Y i32, orientation i16, radius | 17 |
//! | `MM` | [`Request::MappingMeasurement`] | layer, scans, X, Y, orientation, radius | 18 |
//! | `MN` | [`Request::NegativeMappingMeasurement`] | as `MM` | 18 |
//! | `MR` | [`Request::ReadMappedReflector`] | layer, number | 7 |
//! | `PA` | [`Request::PositioningMode`] | – | 5 |
//! | `PN` | [`Request::PositioningWithInput`] | number of measurements u8 | 6 |
//! | `PP` | [`Request::Position`] | – | 5 |
//! | `Pv` | [`Request::PositionWithSpeed`] | speed X, Y i16 mm/s | 9 |
//! | `Pw` | [`Request::PositionWithVelocity`] | speed X, Y i16, angular i16 | 11 |
//! | `PV` | [`Request::PositionWithAbsoluteVelocity`] | speed X, Y i16, angular i16 | 11 |
//! | `PL` | [`Request::SelectLayer`] | layer | 6 |
//! | `PM` | [`Request::SelectLayerAt`] | layer, X i32, Y i32, orientation i16 | 16 |
//! | `PO` | [`Request::SetActionRadii`] | min, max i32 mm | 13 |
//! | `PC` | [`Request::SelectNearest`] | N u8 | 6 |
//! | `UA` | [`Request::UploadMode`] | – | 5 |
//! | `UR` | [`Request::UploadReflector`] | layer | 6 |
//! | `DA` | [`Request::DownloadMode`] | – | 5 |
//! | `DR` | [`Request::DownloadReflector`] | layer, number, X i32, Y i32 | 15 |
//!
//! Request layouts are Player's `nav200.cc` (`WriteCommand` calls); the PROTOCOLS.md table
//! gives the request fields and the reply lengths. `SU`, `RG`, `RS`, `MM` and `MN` are in
//! Player but not in that table. Player's `ST` (version string, variable-length reply) is
//! not implemented.

use crate::codes;
use crate::frame::{Code, Frame, FrameBuf, MIN_FRAME_LEN};
use crate::message::{
    EmitError, MessageKind, ParseError, build_frame, check_exact, copy_out, expect_data_len,
};
use crate::types::{
    ActionRadii, LayerPose, MappingMeasurement, MappingStart, Payload, Reflector, ReflectorId,
    ReflectorRadius, Speed, Velocity,
};
use crate::wire::{ByteOrder, Reader, Writer};

/// A request from the host to the NAV200.
///
/// ```
/// use agv_nav200::{ByteOrder, Request};
/// let frame = Request::PositioningWithInput { measurements: 1 }.to_frame(ByteOrder::Little);
/// assert_eq!(frame.as_bytes(), &[0x02, 0x06, 0x50, 0x4E, 0x01, 0x1B]);
/// assert_eq!(
///     Request::parse(frame.as_bytes(), ByteOrder::Little),
///     Ok(Request::PositioningWithInput { measurements: 1 })
/// );
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Request {
    /// `SA`: enter standby mode.
    Standby,
    /// `SV`: ask for the software version.
    Version,
    /// `SS`: ask for the serial number.
    Serial,
    /// `SU`: set the rotation direction (Player `rotateDirection`; values undocumented).
    RotateDirection {
        /// Direction byte, raw.
        direction: u8,
    },
    /// `SR`: read a reflector's position (standby mode).
    ReadReflector(ReflectorId),
    /// `SD`: delete a reflector.
    DeleteReflector(ReflectorId),
    /// `SC`: change a reflector's position.
    ChangeReflector(Reflector),
    /// `SI`: insert a reflector.
    InsertReflector(Reflector),
    /// `RG`: read a layer's reflector radius.
    GetReflectorRadius {
        /// Layer.
        layer: u8,
    },
    /// `RS`: set a layer's reflector radius (answered with `RG`).
    SetReflectorRadius(ReflectorRadius),
    /// `MA`: enter mapping mode.
    MappingMode,
    /// `MS`: start mapping from a known pose.
    StartMapping(MappingStart),
    /// `MM`: mapping measurement over several scans (answered with `MS`).
    MappingMeasurement(MappingMeasurement),
    /// `MN`: negative mapping measurement (answered with `MS`).
    NegativeMappingMeasurement(MappingMeasurement),
    /// `MR`: read a mapped reflector.
    ReadMappedReflector(ReflectorId),
    /// `PA`: enter positioning mode.
    PositioningMode,
    /// `PN`: enter positioning mode with input; Player expects a `PA` reply.
    PositioningWithInput {
        /// Number of measurements.
        measurements: u8,
    },
    /// `PP`: position request.
    Position,
    /// `Pv`: position request with the vehicle's speed (answered with `PP`).
    PositionWithSpeed(Speed),
    /// `Pw`: position request with speed and angular velocity (answered with `PP`).
    PositionWithVelocity(Velocity),
    /// `PV`: position request with absolute speed and angular velocity (answered with
    /// `PP`).
    PositionWithAbsoluteVelocity(Velocity),
    /// `PL`: select the reflector layer.
    SelectLayer {
        /// Layer.
        layer: u8,
    },
    /// `PM`: select a layer and give a starting position.
    SelectLayerAt(LayerPose),
    /// `PO`: set the action radii.
    SetActionRadii(ActionRadii),
    /// `PC`: use only the N nearest reflectors.
    SelectNearest {
        /// N.
        count: u8,
    },
    /// `UA`: enter upload mode (device to host reflector list).
    UploadMode,
    /// `UR`: upload the next reflector of a layer.
    UploadReflector {
        /// Layer.
        layer: u8,
    },
    /// `DA`: enter download mode (host to device reflector list).
    DownloadMode,
    /// `DR`: download one reflector.
    DownloadReflector(Reflector),
}

/// Data length of each request code, the single table `parse` and `emit` both use.
fn data_len_for(code: Code) -> Option<usize> {
    Some(match code {
        codes::SA | codes::SV | codes::SS => 0,
        codes::SU => 1,
        codes::SR | codes::SD => ReflectorId::LEN,
        codes::SC | codes::SI => Reflector::LEN,
        codes::RG => 1,
        codes::RS => ReflectorRadius::LEN,
        codes::MA => 0,
        codes::MS => MappingStart::LEN,
        codes::MM | codes::MN => MappingMeasurement::LEN,
        codes::MR => ReflectorId::LEN,
        codes::PA => 0,
        codes::PN => 1,
        codes::PP => 0,
        codes::PV_LOWER => Speed::LEN,
        codes::PW_LOWER | codes::PV => Velocity::LEN,
        codes::PL => 1,
        codes::PM => LayerPose::LEN,
        codes::PO => ActionRadii::LEN,
        codes::PC => 1,
        codes::UA => 0,
        codes::UR => 1,
        codes::DA => 0,
        codes::DR => Reflector::LEN,
        _ => return None,
    })
}

impl Request {
    /// The mode/function pair.
    pub const fn code(&self) -> Code {
        match self {
            Request::Standby => codes::SA,
            Request::Version => codes::SV,
            Request::Serial => codes::SS,
            Request::RotateDirection { .. } => codes::SU,
            Request::ReadReflector(_) => codes::SR,
            Request::DeleteReflector(_) => codes::SD,
            Request::ChangeReflector(_) => codes::SC,
            Request::InsertReflector(_) => codes::SI,
            Request::GetReflectorRadius { .. } => codes::RG,
            Request::SetReflectorRadius(_) => codes::RS,
            Request::MappingMode => codes::MA,
            Request::StartMapping(_) => codes::MS,
            Request::MappingMeasurement(_) => codes::MM,
            Request::NegativeMappingMeasurement(_) => codes::MN,
            Request::ReadMappedReflector(_) => codes::MR,
            Request::PositioningMode => codes::PA,
            Request::PositioningWithInput { .. } => codes::PN,
            Request::Position => codes::PP,
            Request::PositionWithSpeed(_) => codes::PV_LOWER,
            Request::PositionWithVelocity(_) => codes::PW_LOWER,
            Request::PositionWithAbsoluteVelocity(_) => codes::PV,
            Request::SelectLayer { .. } => codes::PL,
            Request::SelectLayerAt(_) => codes::PM,
            Request::SetActionRadii(_) => codes::PO,
            Request::SelectNearest { .. } => codes::PC,
            Request::UploadMode => codes::UA,
            Request::UploadReflector { .. } => codes::UR,
            Request::DownloadMode => codes::DA,
            Request::DownloadReflector(_) => codes::DR,
        }
    }

    /// The mode/function of the reply this request gets, as Player's driver checks it:
    /// the same code, except `PN` → `PA`; `Pv`, `Pw`, `PV` → `PP`; `RS` → `RG`;
    /// `MM`, `MN` → `MS`. The device may instead answer with an error reply (function `E`).
    pub const fn reply_code(&self) -> Code {
        match self {
            Request::PositioningWithInput { .. } => codes::PA,
            Request::PositionWithSpeed(_)
            | Request::PositionWithVelocity(_)
            | Request::PositionWithAbsoluteVelocity(_) => codes::PP,
            Request::SetReflectorRadius(_) => codes::RG,
            Request::MappingMeasurement(_) | Request::NegativeMappingMeasurement(_) => codes::MS,
            _ => self.code(),
        }
    }

    /// Length of the emitted frame in bytes (the value of its length byte).
    pub fn buffer_len(&self) -> usize {
        MIN_FRAME_LEN + data_len_for(self.code()).unwrap_or(0)
    }

    fn write_data(&self, w: &mut Writer<'_>) {
        match self {
            Request::Standby
            | Request::Version
            | Request::Serial
            | Request::MappingMode
            | Request::PositioningMode
            | Request::Position
            | Request::UploadMode
            | Request::DownloadMode => {}
            Request::RotateDirection { direction } => w.u8(*direction),
            Request::ReadReflector(id)
            | Request::DeleteReflector(id)
            | Request::ReadMappedReflector(id) => id.write(w),
            Request::ChangeReflector(r)
            | Request::InsertReflector(r)
            | Request::DownloadReflector(r) => r.write(w),
            Request::GetReflectorRadius { layer }
            | Request::SelectLayer { layer }
            | Request::UploadReflector { layer } => w.u8(*layer),
            Request::SetReflectorRadius(r) => r.write(w),
            Request::StartMapping(m) => m.write(w),
            Request::MappingMeasurement(m) | Request::NegativeMappingMeasurement(m) => m.write(w),
            Request::PositioningWithInput { measurements } => w.u8(*measurements),
            Request::PositionWithSpeed(s) => s.write(w),
            Request::PositionWithVelocity(v) | Request::PositionWithAbsoluteVelocity(v) => {
                v.write(w)
            }
            Request::SelectLayerAt(p) => p.write(w),
            Request::SetActionRadii(r) => r.write(w),
            Request::SelectNearest { count } => w.u8(*count),
        }
    }

    /// The complete frame (STX, length, code, data, BCC).
    pub fn to_frame(&self, order: ByteOrder) -> FrameBuf {
        let code = self.code();
        build_frame(code, data_len_for(code).unwrap_or(0), order, |w| {
            self.write_data(w)
        })
    }

    /// Writes the frame to the start of `out` and returns its length.
    pub fn emit(&self, out: &mut [u8], order: ByteOrder) -> Result<usize, EmitError> {
        copy_out(&self.to_frame(order), out)
    }

    /// Parses `bytes`, which must be exactly one frame.
    pub fn parse(bytes: &[u8], order: ByteOrder) -> Result<Request, ParseError> {
        let frame = check_exact(bytes)?;
        Self::decode(frame.code(), frame.data(), order)
    }

    /// Parses a frame view (checked again here; bytes after the frame are ignored).
    pub fn parse_frame<T: AsRef<[u8]>>(
        frame: &Frame<T>,
        order: ByteOrder,
    ) -> Result<Request, ParseError> {
        frame.check()?;
        Self::decode(frame.code(), frame.data(), order)
    }

    fn decode(code: Code, data: &[u8], order: ByteOrder) -> Result<Request, ParseError> {
        let unknown = ParseError::UnknownCode {
            kind: MessageKind::Request,
            code,
        };
        let want = data_len_for(code).ok_or(unknown)?;
        expect_data_len(MessageKind::Request, code, data, want)?;
        let mut r = Reader::new(data, order);
        let r = &mut r;
        Ok(match code {
            codes::SA => Request::Standby,
            codes::SV => Request::Version,
            codes::SS => Request::Serial,
            codes::SU => Request::RotateDirection { direction: r.u8() },
            codes::SR => Request::ReadReflector(ReflectorId::read(r)),
            codes::SD => Request::DeleteReflector(ReflectorId::read(r)),
            codes::SC => Request::ChangeReflector(Reflector::read(r)),
            codes::SI => Request::InsertReflector(Reflector::read(r)),
            codes::RG => Request::GetReflectorRadius { layer: r.u8() },
            codes::RS => Request::SetReflectorRadius(ReflectorRadius::read(r)),
            codes::MA => Request::MappingMode,
            codes::MS => Request::StartMapping(MappingStart::read(r)),
            codes::MM => Request::MappingMeasurement(MappingMeasurement::read(r)),
            codes::MN => Request::NegativeMappingMeasurement(MappingMeasurement::read(r)),
            codes::MR => Request::ReadMappedReflector(ReflectorId::read(r)),
            codes::PA => Request::PositioningMode,
            codes::PN => Request::PositioningWithInput {
                measurements: r.u8(),
            },
            codes::PP => Request::Position,
            codes::PV_LOWER => Request::PositionWithSpeed(Speed::read(r)),
            codes::PW_LOWER => Request::PositionWithVelocity(Velocity::read(r)),
            codes::PV => Request::PositionWithAbsoluteVelocity(Velocity::read(r)),
            codes::PL => Request::SelectLayer { layer: r.u8() },
            codes::PM => Request::SelectLayerAt(LayerPose::read(r)),
            codes::PO => Request::SetActionRadii(ActionRadii::read(r)),
            codes::PC => Request::SelectNearest { count: r.u8() },
            codes::UA => Request::UploadMode,
            codes::UR => Request::UploadReflector { layer: r.u8() },
            codes::DA => Request::DownloadMode,
            codes::DR => Request::DownloadReflector(Reflector::read(r)),
            _ => return Err(unknown),
        })
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::frame::FrameError;

    const LE: ByteOrder = ByteOrder::Little;
    const BE: ByteOrder = ByteOrder::Big;

    /// Checks emit and parse against golden bytes (one byte order).
    fn golden(request: Request, order: ByteOrder, bytes: &[u8]) {
        assert_eq!(request.to_frame(order).as_bytes(), bytes, "{request:?}");
        assert_eq!(request.buffer_len(), bytes.len());
        let mut out = [0u8; 32];
        assert_eq!(request.emit(&mut out, order), Ok(bytes.len()));
        assert_eq!(&out[..bytes.len()], bytes);
        assert_eq!(Request::parse(bytes, order), Ok(request));
    }

    // The three frames derived in PROTOCOLS.md section 2, byte for byte.
    #[test]
    fn test_protocols_md_examples() {
        golden(Request::Standby, LE, &[0x02, 0x05, 0x53, 0x41, 0x15]);
        golden(Request::Position, LE, &[0x02, 0x05, 0x50, 0x50, 0x07]);
        golden(
            Request::PositioningWithInput { measurements: 1 },
            LE,
            &[0x02, 0x06, 0x50, 0x4E, 0x01, 0x1B],
        );
    }

    #[test]
    fn test_no_data_requests() {
        // BCC = 02 ^ 05 ^ mode ^ function = 07 ^ mode ^ function.
        for (request, mode, function) in [
            (Request::Standby, b'S', b'A'),
            (Request::Version, b'S', b'V'),
            (Request::Serial, b'S', b'S'),
            (Request::MappingMode, b'M', b'A'),
            (Request::PositioningMode, b'P', b'A'),
            (Request::Position, b'P', b'P'),
            (Request::UploadMode, b'U', b'A'),
            (Request::DownloadMode, b'D', b'A'),
        ] {
            let bytes = [0x02, 0x05, mode, function, 0x07 ^ mode ^ function];
            golden(request, LE, &bytes);
            golden(request, BE, &bytes);
        }
        // SV: 07 ^ 53 ^ 56 = 02; SS: 07 ^ 53 ^ 53 = 07.
        golden(Request::Version, LE, &[0x02, 0x05, 0x53, 0x56, 0x02]);
        golden(Request::Serial, LE, &[0x02, 0x05, 0x53, 0x53, 0x07]);
    }

    #[test]
    fn test_one_byte_requests() {
        // 02 06 mode function value bcc, bcc = 02^06^mode^function^value.
        for (request, mode, function, value) in [
            (Request::RotateDirection { direction: 1 }, b'S', b'U', 1u8),
            (Request::GetReflectorRadius { layer: 3 }, b'R', b'G', 3),
            (
                Request::PositioningWithInput { measurements: 7 },
                b'P',
                b'N',
                7,
            ),
            (Request::SelectLayer { layer: 2 }, b'P', b'L', 2),
            (Request::SelectNearest { count: 8 }, b'P', b'C', 8),
            (Request::UploadReflector { layer: 0 }, b'U', b'R', 0),
        ] {
            let bytes = [
                0x02,
                0x06,
                mode,
                function,
                value,
                0x04 ^ mode ^ function ^ value,
            ];
            golden(request, LE, &bytes);
        }
        // PL 2 by hand: 02^06 = 04, ^50 = 54, ^4C = 18, ^02 = 1A.
        golden(
            Request::SelectLayer { layer: 2 },
            LE,
            &[0x02, 0x06, 0x50, 0x4C, 0x02, 0x1A],
        );
    }

    #[test]
    fn test_reflector_requests() {
        let id = ReflectorId {
            layer: 1,
            number: 2,
        };
        // SR 1 2: 02^07^53^52^01^02 = 07.
        golden(
            Request::ReadReflector(id),
            LE,
            &[0x02, 0x07, 0x53, 0x52, 0x01, 0x02, 0x07],
        );
        // SD 1 2: 02^07^53^44^01^02 = 11.
        golden(
            Request::DeleteReflector(id),
            LE,
            &[0x02, 0x07, 0x53, 0x44, 0x01, 0x02, 0x11],
        );
        // MR 1 2: 02^07^4D^52^01^02 = 19.
        golden(
            Request::ReadMappedReflector(id),
            LE,
            &[0x02, 0x07, 0x4D, 0x52, 0x01, 0x02, 0x19],
        );
        let r = Reflector {
            layer: 1,
            number: 2,
            x_mm: 0x0102_0304,
            y_mm: -2,
        };
        // X 01020304 LE = 04 03 02 01; Y -2 = FE FF FF FF.
        // XOR: 02^0F^53^43 = 1D; ^01^02 = 1E; ^04^03^02^01 = 1A; ^FE^FF^FF^FF (= 01) = 1B.
        let sc_le = [
            0x02, 0x0F, 0x53, 0x43, 0x01, 0x02, 0x04, 0x03, 0x02, 0x01, 0xFE, 0xFF, 0xFF, 0xFF,
            0x1B,
        ];
        golden(Request::ChangeReflector(r), LE, &sc_le);
        // Big-endian swaps each field; the XOR is unchanged.
        let sc_be = [
            0x02, 0x0F, 0x53, 0x43, 0x01, 0x02, 0x01, 0x02, 0x03, 0x04, 0xFF, 0xFF, 0xFF, 0xFE,
            0x1B,
        ];
        golden(Request::ChangeReflector(r), BE, &sc_be);
        // SI differs from SC in the function byte: 43 ^ 49 = 0A, so BCC 1B ^ 0A = 11.
        let mut si = sc_le;
        si[3] = b'I';
        si[14] = 0x11;
        golden(Request::InsertReflector(r), LE, &si);
        // DR: header 02^0F^44^52 = 1B; data XOR 01^02^04^03^02^01^FE^FF^FF^FF = 06;
        // 1B ^ 06 = 1D.
        let mut dr = sc_le;
        dr[2] = b'D';
        dr[3] = b'R';
        dr[14] = 0x1D;
        golden(Request::DownloadReflector(r), LE, &dr);
        golden(
            Request::SetReflectorRadius(ReflectorRadius {
                layer: 1,
                radius: 40,
            }),
            LE,
            // 02^07^52^53 = 04; ^01^28 = 2D.
            &[0x02, 0x07, 0x52, 0x53, 0x01, 0x28, 0x2D],
        );
    }

    #[test]
    fn test_mapping_requests() {
        let m = MappingStart {
            layer: 1,
            x_mm: 1000,
            y_mm: -1000,
            orientation: 16384,
            radius: 40,
        };
        // 1000 = 0x3E8 -> E8 03 00 00; -1000 = 0xFFFFFC18 -> 18 FC FF FF; 16384 -> 00 40.
        let mut bytes = vec![0x02, 0x11, b'M', b'S', 0x01];
        bytes.extend_from_slice(&[0xE8, 0x03, 0x00, 0x00, 0x18, 0xFC, 0xFF, 0xFF]);
        bytes.extend_from_slice(&[0x00, 0x40, 0x28]);
        // BCC: 02^11^4D^53 = 0D; ^01 = 0C; ^E8^03 = E7; ^18^FC^FF^FF = 03; ^40 = 43; ^28 = 6B.
        bytes.push(0x6B);
        assert_eq!(bytes.len(), 17);
        golden(Request::StartMapping(m), LE, &bytes);

        let mm = MappingMeasurement {
            layer: 1,
            scans: 5,
            x_mm: 1000,
            y_mm: -1000,
            orientation: 16384,
            radius: 40,
        };
        let mut bytes = vec![0x02, 0x12, b'M', b'M', 0x01, 0x05];
        bytes.extend_from_slice(&[0x00, 0x00, 0x03, 0xE8, 0xFF, 0xFF, 0xFC, 0x18]);
        bytes.extend_from_slice(&[0x40, 0x00, 0x28]);
        // BCC: 02^12^4D^4D = 10; ^01^05 = 14; ^00^00^03^E8 = FF; ^FF^FF^FC^18 = 1B;
        // ^40^00 = 5B; ^28 = 73.
        bytes.push(0x73);
        assert_eq!(crate::frame::bcc(&bytes), 0);
        golden(Request::MappingMeasurement(mm), BE, &bytes);
        // MN: function 4E instead of 4D, BCC 73 ^ 4D ^ 4E = 70.
        bytes[3] = b'N';
        bytes[17] = 0x70;
        golden(Request::NegativeMappingMeasurement(mm), BE, &bytes);
    }

    #[test]
    fn test_positioning_requests() {
        // Pv +250 mm/s, -250 mm/s: FA 00, 06 FF. 02^09^50^76 = 2D; FA^00^06^FF = 03; 2E.
        golden(
            Request::PositionWithSpeed(Speed {
                x_mm_s: 250,
                y_mm_s: -250,
            }),
            LE,
            &[0x02, 0x09, 0x50, 0x76, 0xFA, 0x00, 0x06, 0xFF, 0x2E],
        );
        let v = Velocity {
            x_mm_s: 1,
            y_mm_s: 2,
            angular: -1,
        };
        // Pw: 02^0B^50^77 = 2E; data 01 00 02 00 FF FF -> XOR 03; 2E^03 = 2D.
        golden(
            Request::PositionWithVelocity(v),
            LE,
            &[
                0x02, 0x0B, 0x50, 0x77, 0x01, 0x00, 0x02, 0x00, 0xFF, 0xFF, 0x2D,
            ],
        );
        // PV: function 56 instead of 77: 2D ^ 77 ^ 56 = 0C.
        golden(
            Request::PositionWithAbsoluteVelocity(v),
            LE,
            &[
                0x02, 0x0B, 0x50, 0x56, 0x01, 0x00, 0x02, 0x00, 0xFF, 0xFF, 0x0C,
            ],
        );
        // PO 1000, 30000 (0x7530): E8 03 00 00 30 75 00 00. 02^0D^50^4F = 10; data XOR
        // E8^03^30^75 = AE; 10^AE = BE.
        golden(
            Request::SetActionRadii(ActionRadii {
                min_mm: 1000,
                max_mm: 30000,
            }),
            LE,
            &[
                0x02, 0x0D, 0x50, 0x4F, 0xE8, 0x03, 0x00, 0x00, 0x30, 0x75, 0x00, 0x00, 0xBE,
            ],
        );
        let p = LayerPose {
            layer: 2,
            x_mm: -1,
            y_mm: 1,
            orientation: -2,
        };
        // PM: 02 10 50 4D | 02 | FF FF FF FF | 01 00 00 00 | FE FF.
        // 02^10^50^4D = 0F; ^02 = 0D; ^FF^FF^FF^FF = 0D; ^01 = 0C; ^FE^FF = 0D.
        golden(
            Request::SelectLayerAt(p),
            LE,
            &[
                0x02, 0x10, 0x50, 0x4D, 0x02, 0xFF, 0xFF, 0xFF, 0xFF, 0x01, 0x00, 0x00, 0x00, 0xFE,
                0xFF, 0x0D,
            ],
        );
    }

    #[test]
    fn test_reply_codes() {
        assert_eq!(
            Request::PositioningWithInput { measurements: 1 }.reply_code(),
            codes::PA
        );
        assert_eq!(
            Request::PositionWithSpeed(Speed::default()).reply_code(),
            codes::PP
        );
        assert_eq!(
            Request::SetReflectorRadius(ReflectorRadius::default()).reply_code(),
            codes::RG
        );
        assert_eq!(
            Request::MappingMeasurement(MappingMeasurement::default()).reply_code(),
            codes::MS
        );
        assert_eq!(Request::Position.reply_code(), codes::PP);
    }

    #[test]
    fn test_parse_errors() {
        assert_eq!(
            Request::parse(&[0x02, 0x05, b'X', b'Y', 0x07 ^ b'X' ^ b'Y'], LE),
            Err(ParseError::UnknownCode {
                kind: MessageKind::Request,
                code: Code::new(b'X', b'Y')
            })
        );
        // PN without its data byte.
        assert_eq!(
            Request::parse(&[0x02, 0x05, 0x50, 0x4E, 0x07 ^ 0x50 ^ 0x4E], LE),
            Err(ParseError::BadLength {
                kind: MessageKind::Request,
                code: codes::PN,
                length: 5,
                want: 6
            })
        );
        assert_eq!(
            Request::parse(&[0x02, 0x05, 0x50, 0x50, 0x1F], LE),
            Err(ParseError::Frame(FrameError::BadBcc {
                got: 0x1F,
                want: 0x07
            }))
        );
        // A reply code is not a request: error replies have function E.
        assert!(matches!(
            Request::parse(&[0x02, 0x09, b'P', b'E', 1, 2, 3, 4, 0], LE),
            Err(ParseError::Frame(FrameError::BadBcc { .. }))
        ));
    }

    #[test]
    fn test_emit_buffer_too_small() {
        let mut out = [0u8; 4];
        assert_eq!(
            Request::Position.emit(&mut out, LE),
            Err(EmitError::BufferTooSmall { need: 5, have: 4 })
        );
    }

    #[test]
    fn test_parse_frame_view_ignores_trailing_bytes() {
        let bytes = [0x02, 0x05, 0x50, 0x50, 0x07, 0xAA];
        let frame = Frame::new_unchecked(&bytes[..]);
        assert_eq!(Request::parse_frame(&frame, LE), Ok(Request::Position));
        assert!(matches!(
            Request::parse(&bytes, LE),
            Err(ParseError::Frame(FrameError::TrailingBytes { .. }))
        ));
    }
}
