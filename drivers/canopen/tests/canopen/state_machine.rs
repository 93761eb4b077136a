//! `DriveMaster` against the fake drive.

use agv_canopen::{
    Cia402State, Command, DriveMaster, DriveMasterConfig, DriveStatus, DriveTarget, NodeId,
    QuickStopExit,
};

use crate::fake_drive::{ALL_STATES, FakeDrive, State};

const DT: f64 = 0.01; // 10 ms SYNC period

fn node() -> NodeId {
    NodeId::new(1).unwrap()
}

/// Runs `cycles` control cycles from `t0`; returns the time after the last one.
fn run(master: &mut DriveMaster, drive: &mut FakeDrive, t0: f64, cycles: usize) -> f64 {
    let mut t = t0;
    for _ in 0..cycles {
        let cw = master.next_controlword(t, drive.statusword());
        drive.apply(cw);
        t += DT;
    }
    t
}

/// Runs until the master reports the target reached; returns the cycles it took.
fn run_until_reached(master: &mut DriveMaster, drive: &mut FakeDrive, max: usize) -> usize {
    for i in 0..max {
        let cw = master.next_controlword(i as f64 * DT, drive.statusword());
        assert_eq!(master.state(), drive.state.cia402());
        if master.is_reached() {
            return i;
        }
        assert!(
            master.stuck().is_none(),
            "stuck after {i} cycles: {}",
            master.stuck().unwrap()
        );
        drive.apply(cw);
    }
    panic!(
        "not reached in {max} cycles: drive {:?}, status {:?}",
        drive.state,
        master.status()
    );
}

#[test]
fn reaches_operation_enabled_from_every_state() {
    for start in ALL_STATES {
        for quick_stop_holds in [true, false] {
            let mut drive = FakeDrive::new(start);
            drive.quick_stop_holds = quick_stop_holds;
            let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
            master.set_target(DriveTarget::Operational);
            let cycles = run_until_reached(&mut master, &mut drive, 20);
            assert_eq!(drive.state, State::OperationEnabled, "from {start:?}");
            assert_eq!(master.state(), Cia402State::OperationEnabled);
            // Worst case: Fault -> 0x00, 0x80 -> SOD -> 0x06 -> 0x07 -> 0x0F.
            assert!(cycles <= 7, "from {start:?}: {cycles} cycles");
            // Holding: enable operation every cycle, nothing else.
            let cw = master.next_controlword(1.0, drive.statusword());
            assert_eq!(cw, 0x000F);
        }
    }
}

#[test]
fn reaches_operation_enabled_from_unknown_statusword() {
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    // A statusword that matches no state: disable voltage, wait.
    assert_eq!(master.next_controlword(0.0, 0x0001), 0x0000);
    assert_eq!(master.state(), Cia402State::Unknown);
    let mut drive = FakeDrive::new(State::SwitchOnDisabled);
    run_until_reached(&mut master, &mut drive, 10);
    assert_eq!(drive.state, State::OperationEnabled);
}

#[test]
fn climb_sends_the_cia402_sequence() {
    let mut drive = FakeDrive::new(State::SwitchOnDisabled);
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    run(&mut master, &mut drive, 0.0, 4);
    assert_eq!(drive.received, [0x0006, 0x0007, 0x000F, 0x000F]);
}

#[test]
fn fault_reset_is_a_rising_edge_after_zero() {
    let mut drive = FakeDrive::new(State::OperationEnabled);
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    let t = run(&mut master, &mut drive, 0.0, 2);
    drive.raise_fault();
    let t = run(&mut master, &mut drive, t, 1); // FaultReactionActive -> Fault, sent 0x0000
    assert_eq!(drive.state, State::Fault);
    drive.fault_present = false; // cause gone, reset will work
    drive.received.clear();
    run(&mut master, &mut drive, t, 5);
    // The master sent 0x0000 during the fault reaction, now 0x0080: the edge. Then the climb.
    assert_eq!(drive.received, [0x0080, 0x0006, 0x0007, 0x000F, 0x000F]);
    assert_eq!(drive.state, State::OperationEnabled);

    // Fresh master facing a drive already in Fault: 0x0000 first, then 0x0080.
    let mut drive = FakeDrive::new(State::Fault);
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    run(&mut master, &mut drive, 0.0, 5);
    assert_eq!(drive.received, [0x0000, 0x0080, 0x0006, 0x0007, 0x000F]);
}

#[test]
fn fault_reset_retries_edges_and_reports_stuck() {
    let mut drive = FakeDrive::new(State::Fault);
    drive.fault_present = true; // never clears
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    let t = run(&mut master, &mut drive, 0.0, 40); // 0.4 s
    assert!(master.stuck().is_none(), "{:?}", master.status());
    // Several rising edges: 0x0000 then 0x0080, held 0.1 s, then 0x0000 again.
    let edges = drive
        .received
        .windows(2)
        .filter(|w| w[0] & 0x80 == 0 && w[1] & 0x80 != 0)
        .count();
    assert!(edges >= 3, "{edges} edges: {:?}", drive.received);
    assert!(drive.received.iter().all(|w| *w == 0x0000 || *w == 0x0080));
    run(&mut master, &mut drive, t, 15); // past 0.5 s
    let stuck = master.stuck().expect("stuck in fault");
    assert_eq!(stuck.state, Cia402State::Fault);
    assert_eq!(stuck.command, Command::FaultReset);
    assert!(stuck.stuck_s > 0.5);
    let msg = stuck.to_string();
    assert!(
        msg.starts_with("drive node 1: stuck in fault for 0.5") && msg.contains("fault reset"),
        "{msg}"
    );
    // The cause goes away: the master still recovers by itself.
    drive.fault_present = false;
    let t = run(&mut master, &mut drive, 1.0, 12);
    let _ = master.next_controlword(t, drive.statusword());
    assert!(master.is_reached(), "{:?}", master.status());
}

#[test]
fn quick_stop_and_back() {
    let mut drive = FakeDrive::new(State::OperationEnabled);
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::QuickStop);
    assert_eq!(master.next_controlword(0.0, drive.statusword()), 0x0002);
    drive.apply(0x0002);
    assert_eq!(drive.state, State::QuickStopActive);
    assert_eq!(master.next_controlword(0.01, drive.statusword()), 0x0002);
    assert!(master.is_reached());
    // Back to operational the default way: disable voltage, then the climb.
    master.set_target(DriveTarget::Operational);
    drive.received.clear();
    run(&mut master, &mut drive, 0.02, 4);
    assert_eq!(drive.received, [0x0000, 0x0006, 0x0007, 0x000F]);
    assert_eq!(drive.state, State::OperationEnabled);

    // With transition 16 allowed: straight back with enable operation.
    let cfg = DriveMasterConfig {
        quick_stop_exit: QuickStopExit::EnableOperation,
        ..DriveMasterConfig::default()
    };
    let mut drive = FakeDrive::new(State::QuickStopActive);
    let mut master = DriveMaster::new(node(), cfg);
    master.set_target(DriveTarget::Operational);
    run(&mut master, &mut drive, 0.0, 1);
    assert_eq!(drive.received, [0x000F]);
    assert_eq!(drive.state, State::OperationEnabled);
}

#[test]
fn quick_stop_is_reached_in_any_state_but_operation_enabled() {
    for start in ALL_STATES {
        let mut drive = FakeDrive::new(start);
        drive.quick_stop_holds = false; // option codes 1..4: falls to switch on disabled
        let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
        master.set_target(DriveTarget::QuickStop);
        run_until_reached(&mut master, &mut drive, 5);
        assert_ne!(drive.state, State::OperationEnabled);
        // Faults are not reset under quick stop.
        if matches!(start, State::Fault | State::FaultReactionActive) {
            run(&mut master, &mut drive, 0.0, 10);
            assert_eq!(drive.state, State::Fault);
        }
    }
}

#[test]
fn stopped_reaches_ready_to_switch_on_from_every_state() {
    for start in ALL_STATES {
        let mut drive = FakeDrive::new(start);
        let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
        assert_eq!(master.target(), DriveTarget::Stopped);
        run_until_reached(&mut master, &mut drive, 10);
        assert_eq!(drive.state, State::Ready, "from {start:?}");
    }
    // From operation enabled it is one shutdown (transition 8).
    let mut drive = FakeDrive::new(State::OperationEnabled);
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    assert_eq!(master.next_controlword(0.0, drive.statusword()), 0x0006);
    drive.apply(0x0006);
    assert_eq!(drive.state, State::Ready);
}

#[test]
fn halt_bit_rides_on_enable_operation() {
    let mut drive = FakeDrive::new(State::SwitchedOn);
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    master.set_halt(true);
    let cw = master.next_controlword(0.0, drive.statusword());
    assert_eq!(cw, 0x010F);
    drive.apply(cw);
    assert_eq!(drive.state, State::OperationEnabled);
    assert_eq!(master.next_controlword(0.01, drive.statusword()), 0x010F);
    master.set_halt(false);
    assert_eq!(master.next_controlword(0.02, drive.statusword()), 0x000F);
}

#[test]
fn timeout_reports_state_and_command() {
    let mut drive = FakeDrive::new(State::SwitchOnDisabled);
    drive.remote = false; // local control: ignores every controlword
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    run(&mut master, &mut drive, 0.0, 50); // t = 0.00 .. 0.49
    assert!(matches!(
        master.status(),
        DriveStatus::InProgress {
            state: Cia402State::SwitchOnDisabled,
            command: Command::Shutdown
        }
    ));
    run(&mut master, &mut drive, 0.50, 2); // 0.50, 0.51
    let stuck = master.stuck().expect("stuck");
    assert_eq!(stuck.state, Cia402State::SwitchOnDisabled);
    assert_eq!(stuck.command, Command::Shutdown);
    assert_eq!(stuck.controlword, 0x0006);
    assert_eq!(
        stuck.to_string(),
        "drive node 1: stuck in switch on disabled for 0.51 s while sending shutdown \
         (controlword 0x0006), target operation enabled, statusword 0x0040 \
         (bit 9 'remote' is clear: the drive may be under local control)"
    );
    // Back to remote: the master carries on, the timer restarts with each new state.
    drive.remote = true;
    let t = run(&mut master, &mut drive, 0.52, 3);
    let _ = master.next_controlword(t, drive.statusword());
    assert!(master.is_reached());
}

#[test]
fn timer_restarts_when_the_target_changes() {
    let mut drive = FakeDrive::new(State::SwitchOnDisabled);
    drive.remote = false;
    let mut master = DriveMaster::new(node(), DriveMasterConfig::default());
    master.set_target(DriveTarget::Operational);
    run(&mut master, &mut drive, 0.0, 60);
    assert!(master.stuck().is_some());
    master.set_target(DriveTarget::Stopped);
    run(&mut master, &mut drive, 0.6, 1);
    assert!(master.stuck().is_none(), "{:?}", master.status());
}

#[test]
fn custom_timeout() {
    let cfg = DriveMasterConfig {
        transition_timeout_s: 2.0,
        ..DriveMasterConfig::default()
    };
    // A drive stuck initialising (the fake leaves NotReady at once, so feed 0x0000 by hand).
    let mut master = DriveMaster::new(node(), cfg);
    master.set_target(DriveTarget::Operational);
    for i in 0..=190 {
        master.next_controlword(f64::from(i) * DT, 0x0000);
    }
    assert!(master.stuck().is_none());
    master.next_controlword(2.01, 0x0000);
    let stuck = master.stuck().unwrap();
    assert_eq!(stuck.state, Cia402State::NotReadyToSwitchOn);
    assert_eq!(stuck.command, Command::DisableVoltage);
}
