//! The transports, as the CAN driver and the simulated drives use them.

use std::time::Duration;

use agv_can::{CanErrorKind, CanEvent, CanFrame, CanTransport, SocketCan, UserBus, err};

fn domain(tag: &str) -> String {
    format!("c{tag}{}", std::process::id())
}

fn recv_frame(t: &dyn CanTransport) -> CanEvent {
    t.recv(Duration::from_secs(10))
        .expect("receive")
        .expect("a frame within the watchdog")
}

#[test]
fn user_bus_delivers_to_others_in_order_and_not_to_the_sender() {
    let d = domain("order");
    let a = UserBus::open_in("test", Some(&d)).unwrap();
    let b = UserBus::open_in("test", Some(&d)).unwrap();
    let c = UserBus::open_in("test", Some(&d)).unwrap();
    assert_eq!(a.interface(), "user:test");
    for i in 0..200u16 {
        a.send(&CanFrame::new(0x180 + (i % 8), &i.to_le_bytes()).unwrap())
            .unwrap();
        // Keep within the receivers' queue: this test is about order, not overflow.
        if i % 100 == 99 {
            for r in [&b, &c] {
                for j in (i - 99)..=i {
                    match recv_frame(r) {
                        CanEvent::Frame(f) => {
                            assert_eq!(f.id(), u32::from(0x180 + (j % 8)));
                            assert_eq!(f.data(), &j.to_le_bytes());
                        }
                        other => panic!("unexpected {other:?}"),
                    }
                }
            }
        }
    }
    assert_eq!(
        a.recv(Duration::ZERO).unwrap(),
        None,
        "the sender hears nothing of its own"
    );
    b.send(&CanFrame::new(0x701, &[0x05]).unwrap()).unwrap();
    match recv_frame(&a) {
        CanEvent::Frame(f) => assert_eq!(f.to_string(), "701#05"),
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(a.stats().tx_frames, 200);
    assert_eq!(b.stats().rx_frames, 200);
    assert_eq!(b.stats().rx_lost, 0);
    drop((a, b, c));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

/// A burst (`send_deferred` then `flush`) wakes a receiver once, with every frame in order.
#[test]
fn user_bus_burst_wakes_a_receiver_once_for_all_its_frames() {
    use agv_ipc::{WaitOutcome, WaitSet, WaitStrategy};
    let d = domain("burst");
    let a = UserBus::open_in("test", Some(&d)).unwrap();
    let b = UserBus::open_in("test", Some(&d)).unwrap();
    let ws = WaitSet::new().unwrap();
    let mut sel = ws.selector(WaitStrategy::Block);
    sel.attach(b.waitable(), None).unwrap();
    for i in 0..3u8 {
        a.send_deferred(&CanFrame::new(0x200 + u16::from(i), &[i]).unwrap())
            .unwrap();
    }
    let mut wakes = 0;
    let outcome = sel.wait(Duration::from_millis(50), |_| wakes += 1).unwrap();
    assert_eq!(outcome, WaitOutcome::TimedOut, "not woken before the flush");
    a.flush().unwrap();
    a.flush().unwrap(); // nothing left to wake for: no second event
    let mut got = Vec::new();
    let outcome = sel
        .wait(Duration::from_secs(10), |_| {
            wakes += 1;
            while let Some(CanEvent::Frame(f)) = b.recv(Duration::ZERO).unwrap() {
                got.push(f.to_string());
            }
        })
        .unwrap();
    assert_eq!(outcome, WaitOutcome::Woke);
    assert_eq!(wakes, 1);
    assert_eq!(got, ["200#00", "201#01", "202#02"]);
    assert_eq!(
        sel.wait(Duration::from_millis(30), |_| {}).unwrap(),
        WaitOutcome::TimedOut
    );
    assert_eq!(a.stats().tx_frames, 3);
    drop(sel);
    drop((a, b));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

#[test]
fn user_bus_carries_error_frames_as_bus_errors() {
    let d = domain("err");
    let injector = UserBus::open_in("test", Some(&d)).unwrap();
    let driver = UserBus::open_in("test", Some(&d)).unwrap();
    let bus_off = CanFrame::new_error(err::CAN_ERR_BUSOFF, &[0; 8]).unwrap();
    injector.send(&bus_off).unwrap();
    match recv_frame(&driver) {
        CanEvent::Error(e) => assert!(e.bus_off, "{e}"),
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(driver.stats().rx_errors, 1);
    drop((injector, driver));
    let _ = agv_ipc::cleanup_domain(Some(&d));
}

#[test]
fn a_missing_socketcan_interface_is_named_in_the_error() {
    let err = SocketCan::open("nocan7").unwrap_err();
    assert_eq!(err.kind(), CanErrorKind::Open);
    let text = err.to_string();
    assert!(text.starts_with("CAN nocan7: cannot open: "), "{text}");
    assert_eq!(err.interface(), "nocan7");
    // The operating system's error is kept as the source, not only as text.
    let source = std::error::Error::source(&err).expect("the OS error as source");
    assert!(text.contains(&source.to_string()), "{text}");
}

#[test]
fn open_chooses_the_transport_by_name() {
    // In the default domain: the user:NAME form is what the configuration holds.
    let t = agv_can::open("user:choose").unwrap();
    assert_eq!(t.interface(), "user:choose");
    assert!(agv_can::open("nocan8").is_err());
}
