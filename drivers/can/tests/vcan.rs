//! SocketCAN through the kernel: run by the HIL suite (tests/hil/run) on a real vcan
//! interface, named by `AGV_HIL_CAN`. Ignored in the ordinary run, where the host kernel
//! may have no CAN at all.

use std::time::{Duration, Instant};

use agv_can::{CanErrorKind, CanEvent, CanFrame, CanTransport, Kind, SocketCan, err};

fn interface() -> String {
    std::env::var("AGV_HIL_CAN")
        .expect("AGV_HIL_CAN names the vcan interface (tests/hil/run sets it)")
}

fn next(t: &SocketCan) -> CanEvent {
    t.recv(Duration::from_secs(5))
        .expect("receive")
        .expect("a frame within the watchdog")
}

#[test]
#[ignore = "needs a vcan interface: run through tests/hil/run"]
fn vcan_frames_reach_the_other_socket_and_not_the_sender() {
    let iface = interface();
    let a = SocketCan::open(&iface).unwrap();
    let b = SocketCan::open(&iface).unwrap();
    let frames = [
        CanFrame::new(0x601, &[0x2B, 0x40, 0x60, 0x00, 0x06, 0x00, 0x00, 0x00]).unwrap(),
        CanFrame::new(0x080, &[]).unwrap(),
        CanFrame::new_extended(0x1234_5678, &[1, 2, 3]).unwrap(),
        CanFrame::new_remote(0x701, false, 1).unwrap(),
    ];
    for f in &frames {
        a.send(f).unwrap();
    }
    for f in &frames {
        match next(&b) {
            CanEvent::Frame(got) => assert_eq!(&got, f),
            other => panic!("expected {f}, got {other:?}"),
        }
    }
    assert_eq!(
        a.recv(Duration::from_millis(50)).unwrap(),
        None,
        "own frames are not echoed"
    );
    assert_eq!(b.stats().rx_frames, frames.len() as u64);
}

#[test]
#[ignore = "needs a vcan interface: run through tests/hil/run"]
fn vcan_error_frames_arrive_as_bus_errors() {
    let iface = interface();
    let listener = SocketCan::open(&iface).unwrap();
    // The kernel tool injects what a controller would report: bus-off.
    let status = std::process::Command::new("cansend")
        .args([&iface, "20000040#0000000000000000"])
        .status()
        .expect("cansend (can-utils) must be installed");
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        assert!(Instant::now() < deadline, "no error frame");
        if let Some(CanEvent::Error(e)) = listener.recv(Duration::from_millis(100)).unwrap() {
            assert!(e.bus_off, "{e}");
            assert_eq!(e.class & err::CAN_ERR_BUSOFF, err::CAN_ERR_BUSOFF);
            break;
        }
    }
    assert_eq!(listener.stats().rx_errors, 1);
    // A SocketCAN socket refuses to send an error frame itself: the transport says it is
    // unsupported before the kernel sees it, and nothing counts as sent.
    let error_frame = CanFrame::new_error(err::CAN_ERR_BUSOFF, &[]).unwrap();
    assert_eq!(error_frame.kind(), Kind::Error);
    let err = listener
        .send(&error_frame)
        .expect_err("an error frame must not be sent");
    assert_eq!(err.kind(), CanErrorKind::Unsupported, "{err}");
    assert_eq!(listener.stats().tx_frames, 0);
}

/// Proves the HIL path fails the host when a test inside the guest fails: run with
/// AGV_HIL_FAIL=1 (tests/hil/run --prove-failure does).
#[test]
#[ignore = "needs a vcan interface: run through tests/hil/run"]
fn vcan_deliberate_failure_when_asked() {
    if std::env::var("AGV_HIL_FAIL").as_deref() == Ok("1") {
        panic!("deliberate failure (AGV_HIL_FAIL=1): the host must report this");
    }
}
