//! Property tests: emit -> parse round trips, unwrapping, and no panic on any input.

use agv_canopen::pdo::{PdoDirection, PdoEntry, PdoMapping};
use agv_canopen::sdo::{SdoClient, SdoSequence};
use agv_canopen::{
    AbortCode, Cia402State, DriveConfig, DriveMaster, DriveMasterConfig, DriveTarget, Emergency,
    Frame, Heartbeat, HeartbeatMonitor, Liveness, Message, NmtCommand, NmtCommandSpecifier,
    NmtState, NmtTarget, NodeId, SdoData, SdoRequest, SdoRequestKind, SdoResponse, SdoResponseKind,
    Sync, Unwrapper, VelocityUnit, WheelScale,
};
use proptest::prelude::*;

fn node_id() -> impl Strategy<Value = NodeId> {
    (1u8..=127).prop_map(|n| NodeId::new(n).unwrap())
}

fn sdo_data() -> impl Strategy<Value = SdoData> {
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 1..=4).prop_map(|b| SdoData::new(&b).unwrap()),
        any::<[u8; 4]>().prop_map(SdoData::size_not_indicated),
    ]
}

fn request_kind() -> impl Strategy<Value = SdoRequestKind> {
    prop_oneof![
        Just(SdoRequestKind::Upload),
        sdo_data().prop_map(SdoRequestKind::Download),
        any::<u32>().prop_map(|c| SdoRequestKind::Abort(AbortCode(c))),
    ]
}

fn response_kind() -> impl Strategy<Value = SdoResponseKind> {
    prop_oneof![
        Just(SdoResponseKind::Download),
        sdo_data().prop_map(SdoResponseKind::Upload),
        any::<u32>().prop_map(|c| SdoResponseKind::Abort(AbortCode(c))),
    ]
}

fn any_frame() -> impl Strategy<Value = Frame> {
    (0u16..=0x7FF, 0u8..=8, any::<[u8; 8]>())
        .prop_map(|(id, len, data)| Frame::from_parts(id, len, data).unwrap())
}

/// A frame on an interesting COB-ID (node 1..3 of every service), so that the parsers see
/// many frames they accept.
fn canopen_frame() -> impl Strategy<Value = Frame> {
    let ids = prop_oneof![
        Just(0x000u16),
        Just(0x080),
        0x081u16..=0x083,
        0x181u16..=0x183,
        0x201u16..=0x203,
        0x581u16..=0x583,
        0x601u16..=0x603,
        0x701u16..=0x703,
    ];
    (ids, 0u8..=8, any::<[u8; 8]>())
        .prop_map(|(id, len, data)| Frame::from_parts(id, len, data).unwrap())
}

fn entry_bits() -> impl Strategy<Value = u8> {
    prop_oneof![Just(8u8), Just(16), Just(24), Just(32)]
}

proptest! {
    #[test]
    fn sdo_request_round_trip(node in node_id(), index: u16, subindex: u8, kind in request_kind()) {
        let r = SdoRequest { node, index, subindex, kind };
        prop_assert_eq!(SdoRequest::parse(&r.emit()), Ok(r));
        prop_assert_eq!(Message::parse(&r.emit()), Ok(Message::SdoRequest(r)));
    }

    #[test]
    fn sdo_response_round_trip(node in node_id(), index: u16, subindex: u8, kind in response_kind()) {
        let r = SdoResponse { node, index, subindex, kind };
        prop_assert_eq!(SdoResponse::parse(&r.emit()), Ok(r));
        prop_assert_eq!(Message::parse(&r.emit()), Ok(Message::SdoResponse(r)));
    }

    #[test]
    fn emcy_round_trip(node in node_id(), error_code: u16, error_register: u8, vendor: [u8; 5]) {
        let e = Emergency { node, error_code, error_register, vendor };
        prop_assert_eq!(Emergency::parse(&e.emit()), Ok(e));
        prop_assert_eq!(Message::parse(&e.emit()), Ok(Message::Emergency(e)));
    }

    #[test]
    fn nmt_round_trip(
        cmd in prop::sample::select(vec![
            NmtCommandSpecifier::Start,
            NmtCommandSpecifier::Stop,
            NmtCommandSpecifier::EnterPreOperational,
            NmtCommandSpecifier::ResetNode,
            NmtCommandSpecifier::ResetCommunication,
        ]),
        target in prop_oneof![Just(NmtTarget::All), node_id().prop_map(NmtTarget::Node)],
    ) {
        let c = NmtCommand::new(cmd, target);
        prop_assert_eq!(NmtCommand::parse(&c.emit()), Ok(c));
    }

    #[test]
    fn heartbeat_and_sync_round_trip(
        node in node_id(),
        state in prop::sample::select(vec![
            NmtState::BootUp, NmtState::Stopped, NmtState::Operational, NmtState::PreOperational,
        ]),
        counter in prop::option::of(1u8..=240),
    ) {
        let h = Heartbeat { node, state };
        prop_assert_eq!(Heartbeat::parse(&h.emit()), Ok(h));
        let s = match counter {
            Some(c) => Sync::with_counter(c).unwrap(),
            None => Sync::without_counter(),
        };
        prop_assert_eq!(Sync::parse(&s.emit()), Ok(s));
    }

    #[test]
    fn pdo_round_trip(
        bits in proptest::collection::vec(entry_bits(), 1..=8),
        raw in proptest::collection::vec(any::<u64>(), 8),
        negate: bool,
        cob_id in 1u16..=0x7FF,
    ) {
        // Keep only as many entries as fit 64 bits.
        let mut total = 0u32;
        let bits: Vec<u8> = bits.into_iter().take_while(|b| { total += u32::from(*b); total <= 64 }).collect();
        prop_assume!(!bits.is_empty());
        let entries: Vec<PdoEntry> = bits.iter().enumerate()
            .map(|(i, b)| PdoEntry::new(0x2000 + i as u16, 0, *b)).collect();
        let m = PdoMapping::new(PdoDirection::Transmit, 1, cob_id, 1, &entries).unwrap();
        let values: Vec<u64> = bits.iter().zip(&raw).map(|(b, v)| v & (u64::MAX >> (64 - u32::from(*b)))).collect();
        let frame = m.pack(&values).unwrap();
        prop_assert_eq!(usize::from(frame.len()), m.byte_len());
        let back = m.unpack(&frame).unwrap();
        prop_assert_eq!(back.as_slice(), &values[..]);
        // Sign-extended input packs to the same bytes and reads back signed.
        if negate {
            let signed: Vec<u64> = bits.iter().zip(&values).map(|(b, v)| {
                let shift = 64 - u32::from(*b);
                (((v << shift) as i64) >> shift) as u64
            }).collect();
            prop_assert_eq!(m.pack(&signed).unwrap(), frame);
            for (i, s) in signed.iter().enumerate() {
                prop_assert_eq!(back.get_signed(i), Some(*s as i64));
            }
        }
    }

    #[test]
    fn drive_command_round_trip(node in node_id(), cw: u16, velocity: i32) {
        let pdos = DriveConfig::new(node).pdos;
        let f = pdos.command_frame(cw, velocity).unwrap();
        prop_assert_eq!(f.id(), 0x200 + u16::from(node.get()));
        let v = pdos.rpdo1.unpack(&f).unwrap();
        prop_assert_eq!(v.find(0x6040, 0), Some(u64::from(cw)));
        prop_assert_eq!(v.find_signed(0x60FF, 0), Some(i64::from(velocity)));
    }

    #[test]
    fn unwrap_follows_small_deltas(start in -(1i64 << 40)..(1i64 << 40),
                                   deltas in proptest::collection::vec(-(1i64 << 31) + 1..(1i64 << 31), 1..200)) {
        let mut u = Unwrapper::new();
        let mut truth = start;
        let first = u.update(truth as i32);
        let offset = truth - first; // the first sample is taken as is
        for d in deltas {
            let before = u.count().unwrap();
            truth += d;
            let now = u.update(truth as i32);
            prop_assert_eq!(now - before, d);
            prop_assert_eq!(now + offset, truth);
        }
    }

    #[test]
    fn unwrap_crosses_the_boundary_both_ways(
        deltas in proptest::collection::vec(prop_oneof![
            (1i64 << 30)..(1i64 << 31),
            -(1i64 << 31) + 1..-(1i64 << 30),
        ], 1..100)
    ) {
        // Big steps: the 32-bit counter wraps every two or three samples.
        let mut u = Unwrapper::new();
        u.update(0);
        let mut truth = 0i64;
        for d in deltas {
            truth += d;
            prop_assert_eq!(u.update(truth as i32), truth);
        }
    }

    #[test]
    fn target_velocity_is_monotonic_and_never_wraps(a: f64, b: f64, factor in -1e6f64..1e6) {
        prop_assume!(factor.abs() > 1e-9);
        let s = WheelScale::new(4096.0, 20.0, VelocityUnit::UnitsPerWheelRadPerSecond(factor)).unwrap();
        let (ta, tb) = (s.target_velocity(a), s.target_velocity(b));
        if !a.is_nan() && !b.is_nan() && a <= b {
            if factor > 0.0 { prop_assert!(ta <= tb) } else { prop_assert!(ta >= tb) }
        }
    }

    /// Every parser, on any frame: no panic; an accepted frame re-emits to a frame that
    /// parses to the same message.
    #[test]
    fn parsers_never_panic(frame in prop_oneof![any_frame(), canopen_frame()]) {
        if let Ok(m) = Message::parse(&frame) {
            let again = m.emit();
            prop_assert_eq!(again.id(), frame.id());
            prop_assert_eq!(Message::parse(&again), Ok(m));
        }
        let _ = NmtCommand::parse(&frame);
        let _ = Sync::parse(&frame);
        let _ = Heartbeat::parse(&frame);
        let _ = Emergency::parse(&frame);
        let _ = SdoRequest::parse(&frame);
        let _ = SdoResponse::parse(&frame);
        let mut fb = Default::default();
        let pdos = DriveConfig::new(NodeId::new(1).unwrap()).pdos;
        let _ = pdos.decode_feedback(&frame, &mut fb);
        let _ = pdos.rpdo1.unpack(&frame);
        let mut client = SdoClient::new(0.5);
        client.start(0.0, SdoRequest::upload(NodeId::new(1).unwrap(), 0x6041, 0)).unwrap();
        let _ = client.on_frame(&frame);
        let mut seq = SdoSequence::new(DriveConfig::new(NodeId::new(1).unwrap()).startup_requests().unwrap(), 0.5);
        let _ = seq.poll(0.0);
        let _ = seq.on_frame(&frame);
        let _ = seq.poll(0.1);
    }

    /// The state machine on arbitrary statuswords and times: no panic, and only CiA 402
    /// controlwords come out.
    #[test]
    fn drive_master_never_panics(
        steps in proptest::collection::vec((any::<u16>(), any::<f64>(), 0u8..3, any::<bool>()), 1..100)
    ) {
        let mut m = DriveMaster::new(NodeId::new(1).unwrap(), DriveMasterConfig::default());
        for (sw, t, target, halt) in steps {
            m.set_target([DriveTarget::Operational, DriveTarget::Stopped, DriveTarget::QuickStop][usize::from(target)]);
            m.set_halt(halt);
            let cw = m.next_controlword(t, sw);
            prop_assert!([0x0000, 0x0002, 0x0006, 0x0007, 0x000F, 0x010F, 0x0080].contains(&cw), "0x{:04X}", cw);
            prop_assert_eq!(m.state(), Cia402State::from_statusword(sw));
            let _ = m.status();
            if let Some(s) = m.stuck() { let _ = s.to_string(); }
        }
    }

    #[test]
    fn heartbeat_monitor_matches_its_definition(
        period in 0.001f64..10.0,
        events in proptest::collection::vec((0.0f64..100.0, any::<bool>()), 1..50),
    ) {
        let mut mon = HeartbeatMonitor::new(period).unwrap();
        let mut last: Option<f64> = None;
        let mut now = 0.0;
        for (dt, beat) in events {
            now += dt;
            if beat {
                mon.on_heartbeat(now, NmtState::Operational);
                last = Some(now);
            }
            let want = match last {
                None => Liveness::NeverHeard,
                Some(l) if now - l <= 3.0 * period => Liveness::Alive,
                Some(l) => Liveness::Silent { since_s: l },
            };
            prop_assert_eq!(mon.check(now), want);
        }
    }
}
