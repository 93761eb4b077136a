//! `HeartbeatMonitor` fed from parsed heartbeat frames, with explicit times.

use agv_canopen::{
    DriveConfig, Frame, Heartbeat, HeartbeatEvent, HeartbeatMonitor, Liveness, Message, NmtState,
    NodeId,
};

#[test]
fn boot_up_then_operational_then_silence() {
    let node = NodeId::new(2).unwrap();
    let cfg = DriveConfig::new(node);
    let mut mon = HeartbeatMonitor::new(cfg.heartbeat_period_s()).unwrap();
    assert_eq!(mon.check(0.0), Liveness::NeverHeard);

    // (time, frame) as a candump would show them: boot-up, then pre-operational every 100 ms,
    // operational after NMT start.
    let log = [
        (0.000, "702#00"),
        (0.100, "702#7F"),
        (0.200, "702#7F"),
        (0.300, "702#05"),
        (0.400, "702#05"),
    ];
    let mut events = Vec::new();
    for (t, text) in log {
        let data = u8::from_str_radix(&text[4..], 16).unwrap();
        let frame = Frame::new(0x702, &[data]).unwrap();
        let Ok(Message::Heartbeat(Heartbeat { node: n, state })) = Message::parse(&frame) else {
            panic!("{text}")
        };
        assert_eq!(n, node);
        events.push(mon.on_heartbeat(t, state));
        assert_eq!(mon.check(t), Liveness::Alive);
    }
    assert_eq!(
        events,
        [
            HeartbeatEvent::Changed {
                from: None,
                to: NmtState::BootUp
            },
            HeartbeatEvent::Changed {
                from: Some(NmtState::BootUp),
                to: NmtState::PreOperational
            },
            HeartbeatEvent::Unchanged,
            HeartbeatEvent::Changed {
                from: Some(NmtState::PreOperational),
                to: NmtState::Operational
            },
            HeartbeatEvent::Unchanged,
        ]
    );
    // 3 periods = 0.3 s after the last one (0.4 s): alive until 0.7 s.
    assert_eq!(mon.check(0.69), Liveness::Alive);
    assert_eq!(mon.check(0.71), Liveness::Silent { since_s: 0.4 });
    assert_eq!(mon.check(100.0), Liveness::Silent { since_s: 0.4 });

    // The drive reboots: boot-up again is a change to BootUp (reconfigure it).
    assert_eq!(
        mon.on_heartbeat(101.0, NmtState::BootUp),
        HeartbeatEvent::Changed {
            from: Some(NmtState::Operational),
            to: NmtState::BootUp
        }
    );
    assert_eq!(mon.check(101.0), Liveness::Alive);
}

#[test]
fn silence_factor_is_configurable() {
    let mut mon = HeartbeatMonitor::with_factor(0.1, 5.0).unwrap();
    mon.on_heartbeat(1.0, NmtState::Operational);
    assert_eq!(mon.check(1.49), Liveness::Alive);
    assert_eq!(mon.check(1.51), Liveness::Silent { since_s: 1.0 });
    assert!((mon.deadline_s() - 0.5).abs() < 1e-12);
}
