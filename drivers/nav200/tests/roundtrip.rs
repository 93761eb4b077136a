//! Property tests: every message round-trips in both byte orders, the deframer recovers
//! every frame from any chunking, and no input panics.

use agv_nav200::{
    ActionRadii, ByteOrder, Deframer, DeviceError, Frame, FrameBuf, LayerPose, MappingMeasurement,
    MappingResult, MappingStart, Position, Reflector, ReflectorId, ReflectorRadius, Reply, Request,
    Speed, Velocity, Version, bcc, units,
};
use proptest::prelude::*;

fn order() -> impl Strategy<Value = ByteOrder> {
    prop_oneof![Just(ByteOrder::Little), Just(ByteOrder::Big)]
}

fn reflector_id() -> impl Strategy<Value = ReflectorId> {
    (any::<u8>(), any::<u8>()).prop_map(|(layer, number)| ReflectorId { layer, number })
}

fn reflector() -> impl Strategy<Value = Reflector> {
    (any::<u8>(), any::<u8>(), any::<i32>(), any::<i32>()).prop_map(
        |(layer, number, x_mm, y_mm)| Reflector {
            layer,
            number,
            x_mm,
            y_mm,
        },
    )
}

fn mapping_start() -> impl Strategy<Value = MappingStart> {
    (
        any::<u8>(),
        any::<i32>(),
        any::<i32>(),
        any::<i16>(),
        any::<u8>(),
    )
        .prop_map(|(layer, x_mm, y_mm, orientation, radius)| MappingStart {
            layer,
            x_mm,
            y_mm,
            orientation,
            radius,
        })
}

fn mapping_measurement() -> impl Strategy<Value = MappingMeasurement> {
    (any::<u8>(), mapping_start()).prop_map(|(scans, m)| MappingMeasurement {
        layer: m.layer,
        scans,
        x_mm: m.x_mm,
        y_mm: m.y_mm,
        orientation: m.orientation,
        radius: m.radius,
    })
}

fn speed() -> impl Strategy<Value = Speed> {
    (any::<i16>(), any::<i16>()).prop_map(|(x_mm_s, y_mm_s)| Speed { x_mm_s, y_mm_s })
}

fn velocity() -> impl Strategy<Value = Velocity> {
    (any::<i16>(), any::<i16>(), any::<i16>()).prop_map(|(x_mm_s, y_mm_s, angular)| Velocity {
        x_mm_s,
        y_mm_s,
        angular,
    })
}

fn layer_pose() -> impl Strategy<Value = LayerPose> {
    (any::<u8>(), any::<i32>(), any::<i32>(), any::<i16>()).prop_map(
        |(layer, x_mm, y_mm, orientation)| LayerPose {
            layer,
            x_mm,
            y_mm,
            orientation,
        },
    )
}

fn action_radii() -> impl Strategy<Value = ActionRadii> {
    (any::<i32>(), any::<i32>()).prop_map(|(min_mm, max_mm)| ActionRadii { min_mm, max_mm })
}

fn reflector_radius() -> impl Strategy<Value = ReflectorRadius> {
    (any::<u8>(), any::<u8>()).prop_map(|(layer, radius)| ReflectorRadius { layer, radius })
}

fn position() -> impl Strategy<Value = Position> {
    (
        any::<i32>(),
        any::<i32>(),
        any::<i16>(),
        any::<u8>(),
        any::<u8>(),
    )
        .prop_map(|(x_mm, y_mm, orientation, quality, reflectors)| Position {
            x_mm,
            y_mm,
            orientation,
            quality,
            reflectors,
        })
}

fn device_error() -> impl Strategy<Value = DeviceError> {
    // Any mode byte (even 0x00: `Reply::parse` accepts it; only the deframer wants ASCII).
    any::<[u8; 5]>().prop_map(|[mode, function, class, group, detail]| DeviceError {
        mode,
        function,
        class,
        group,
        detail,
    })
}

fn request() -> impl Strategy<Value = Request> {
    prop_oneof![
        Just(Request::Standby),
        Just(Request::Version),
        Just(Request::Serial),
        any::<u8>().prop_map(|direction| Request::RotateDirection { direction }),
        reflector_id().prop_map(Request::ReadReflector),
        reflector_id().prop_map(Request::DeleteReflector),
        reflector().prop_map(Request::ChangeReflector),
        reflector().prop_map(Request::InsertReflector),
        any::<u8>().prop_map(|layer| Request::GetReflectorRadius { layer }),
        reflector_radius().prop_map(Request::SetReflectorRadius),
        Just(Request::MappingMode),
        mapping_start().prop_map(Request::StartMapping),
        mapping_measurement().prop_map(Request::MappingMeasurement),
        mapping_measurement().prop_map(Request::NegativeMappingMeasurement),
        reflector_id().prop_map(Request::ReadMappedReflector),
        Just(Request::PositioningMode),
        any::<u8>().prop_map(|measurements| Request::PositioningWithInput { measurements }),
        Just(Request::Position),
        speed().prop_map(Request::PositionWithSpeed),
        velocity().prop_map(Request::PositionWithVelocity),
        velocity().prop_map(Request::PositionWithAbsoluteVelocity),
        any::<u8>().prop_map(|layer| Request::SelectLayer { layer }),
        layer_pose().prop_map(Request::SelectLayerAt),
        action_radii().prop_map(Request::SetActionRadii),
        any::<u8>().prop_map(|count| Request::SelectNearest { count }),
        Just(Request::UploadMode),
        any::<u8>().prop_map(|layer| Request::UploadReflector { layer }),
        Just(Request::DownloadMode),
        reflector().prop_map(Request::DownloadReflector),
    ]
}

fn reply() -> impl Strategy<Value = Reply> {
    prop_oneof![
        Just(Reply::Standby),
        any::<[u8; 3]>().prop_map(|b| Reply::Version(Version(b))),
        any::<u16>().prop_map(Reply::Serial),
        any::<u8>().prop_map(|direction| Reply::RotateDirection { direction }),
        reflector().prop_map(Reply::ReadReflector),
        reflector().prop_map(Reply::DeleteReflector),
        reflector().prop_map(Reply::ChangeReflector),
        reflector().prop_map(Reply::InsertReflector),
        reflector_radius().prop_map(Reply::ReflectorRadius),
        Just(Reply::MappingMode),
        (any::<u8>(), any::<u8>())
            .prop_map(|(layer, count)| Reply::Mapping(MappingResult { layer, count })),
        reflector().prop_map(Reply::MappedReflector),
        Just(Reply::PositioningMode),
        position().prop_map(Reply::Position),
        any::<u8>().prop_map(|layer| Reply::Layer { layer }),
        layer_pose().prop_map(Reply::LayerPose),
        action_radii().prop_map(Reply::ActionRadii),
        any::<u8>().prop_map(|count| Reply::Nearest { count }),
        Just(Reply::UploadMode),
        reflector().prop_map(Reply::UploadReflector),
        Just(Reply::DownloadMode),
        reflector_id().prop_map(Reply::DownloadReflector),
        device_error().prop_map(Reply::Error),
    ]
}

fn check_frame_shape(frame: &FrameBuf, buffer_len: usize) {
    let bytes = frame.as_bytes();
    assert_eq!(bytes.len(), buffer_len);
    assert_eq!(bytes[0], 0x02);
    assert_eq!(usize::from(bytes[1]), bytes.len());
    assert_eq!(bcc(bytes), 0, "XOR of the whole frame is 0");
    assert!(Frame::new_checked(bytes).is_ok());
}

/// Garbage that contains no STX, so it cannot hide a frame.
fn noise() -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>().prop_filter("no STX", |b| *b != 0x02), 0..20)
}

/// A random message frame, request or reply (replies with a printable mode, as a real
/// device sends).
fn any_frame() -> impl Strategy<Value = FrameBuf> {
    prop_oneof![
        (request(), order()).prop_map(|(r, o)| r.to_frame(o)),
        (reply(), order()).prop_map(|(r, o)| {
            let r = match r {
                Reply::Error(e) => Reply::Error(DeviceError { mode: b'P', ..e }),
                r => r,
            };
            r.to_frame(o)
        }),
    ]
}

proptest! {
    #[test]
    fn request_round_trip(request in request(), order in order()) {
        let frame = request.to_frame(order);
        check_frame_shape(&frame, request.buffer_len());
        prop_assert_eq!(Request::parse(frame.as_bytes(), order), Ok(request));
        let mut out = [0u8; 64];
        let n = request.emit(&mut out, order).unwrap();
        prop_assert_eq!(&out[..n], frame.as_bytes());
        prop_assert_eq!(frame.code(), request.code());
    }

    #[test]
    fn reply_round_trip(reply in reply(), order in order()) {
        let frame = reply.to_frame(order);
        check_frame_shape(&frame, reply.buffer_len());
        prop_assert_eq!(Reply::parse(frame.as_bytes(), order), Ok(reply));
        let mut out = [0u8; 64];
        let n = reply.emit(&mut out, order).unwrap();
        prop_assert_eq!(&out[..n], frame.as_bytes());
        prop_assert_eq!(frame.code(), reply.code());
    }

    #[test]
    fn byte_orders_differ_only_in_field_order(request in request()) {
        // Same length, same code and the same BCC: reversing bytes within fields keeps XOR.
        let le = request.to_frame(ByteOrder::Little);
        let be = request.to_frame(ByteOrder::Big);
        prop_assert_eq!(le.len(), be.len());
        prop_assert_eq!(le.as_bytes().last(), be.as_bytes().last());
    }

    #[test]
    fn deframer_recovers_every_frame(
        items in proptest::collection::vec((noise(), any_frame()), 0..12),
        tail in noise(),
        cuts in proptest::collection::vec(0usize..400, 0..10),
    ) {
        let mut stream = Vec::new();
        let mut want = Vec::new();
        for (garbage, frame) in &items {
            stream.extend_from_slice(garbage);
            stream.extend_from_slice(frame.as_bytes());
            want.push(frame.as_bytes().to_vec());
        }
        stream.extend_from_slice(&tail);
        let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(stream.len())).collect();
        cuts.sort_unstable();
        let mut got = Vec::new();
        let mut deframer = Deframer::new();
        let mut start = 0;
        for end in cuts.into_iter().chain([stream.len()]) {
            for item in deframer.push(&stream[start..end]) {
                // Noise without STX produces no rejected candidates.
                got.push(item.unwrap().as_bytes().to_vec());
            }
            start = end;
        }
        prop_assert_eq!(got, want);
        let stats = deframer.stats();
        prop_assert_eq!(stats.bcc_errors + stats.header_errors, 0);
    }

    #[test]
    fn deframer_accounts_for_every_byte(
        chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..300), 0..8),
    ) {
        let mut deframer = Deframer::new();
        let mut in_frames = 0u64;
        let mut total = 0u64;
        for chunk in &chunks {
            total += chunk.len() as u64;
            for frame in deframer.push(chunk).flatten() {
                prop_assert!(Frame::new_checked(frame.as_bytes()).is_ok());
                in_frames += frame.len() as u64;
            }
        }
        let stats = deframer.stats();
        prop_assert!(deframer.buffered() <= 255);
        prop_assert_eq!(total, in_frames + stats.discarded_bytes + deframer.buffered() as u64);
    }

    #[test]
    fn parse_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..40), order in order()) {
        let _ = Request::parse(&bytes, order);
        let _ = Reply::parse(&bytes, order);
        let frame = Frame::new_unchecked(&bytes[..]);
        let _ = (frame.data(), frame.bcc(), frame.check());
        let _ = Request::parse_frame(&frame, order);
        let _ = Reply::parse_frame(&frame, order);
    }

    #[test]
    fn valid_frames_with_any_code_parse_or_error(
        mode in any::<u8>(), function in any::<u8>(),
        data in proptest::collection::vec(any::<u8>(), 0..20),
        order in order(),
    ) {
        // Any well-formed frame: parse either succeeds and re-emits the same bytes, or fails.
        let mut bytes = vec![0x02, (data.len() + 5) as u8, mode, function];
        bytes.extend_from_slice(&data);
        bytes.push(bcc(&bytes));
        if let Ok(r) = Request::parse(&bytes, order) {
            let frame = r.to_frame(order);
            prop_assert_eq!(frame.as_bytes(), &bytes[..]);
        }
        if let Ok(r) = Reply::parse(&bytes, order) {
            let frame = r.to_frame(order);
            prop_assert_eq!(frame.as_bytes(), &bytes[..]);
        }
    }

    #[test]
    fn millimetres_round_trip(mm in any::<i32>()) {
        prop_assert_eq!(units::m_to_mm(units::mm_to_m(mm)), mm);
    }

    #[test]
    fn speeds_round_trip(mm_s in any::<i16>(), raw in any::<i16>()) {
        prop_assert_eq!(units::m_s_to_mm_s(units::mm_s_to_m_s(mm_s)), mm_s);
        prop_assert_eq!(units::rad_s_to_angular(units::angular_to_rad_s(raw)), raw);
    }

    #[test]
    fn any_angle_encodes_to_the_nearest_heading(rad in -1e6f64..1e6) {
        let raw = units::rad_to_orientation(rad);
        let back = units::orientation_to_rad(raw);
        prop_assert!(back > -std::f64::consts::PI && back <= std::f64::consts::PI);
        // The heading difference, wrapped, is at most half a raw unit (plus float error).
        let diff = (back - rad).rem_euclid(2.0 * std::f64::consts::PI);
        let diff = diff.min(2.0 * std::f64::consts::PI - diff);
        prop_assert!(diff <= std::f64::consts::PI / 32768.0 * 0.5 + 1e-9, "{} -> {} -> {}", rad, raw, back);
    }

    #[test]
    fn si_conversions_clamp(m in proptest::num::f64::ANY) {
        // Never panics, never wraps to the other sign.
        let mm = units::m_to_mm(m);
        if m > 0.0 { prop_assert!(mm >= 0); }
        if m < 0.0 { prop_assert!(mm <= 0); }
        let _ = units::rad_to_orientation(m);
        let s = units::m_s_to_mm_s(m);
        if m > 0.0 { prop_assert!(s >= 0); }
        if m < 0.0 { prop_assert!(s <= 0); }
    }
}
