//! The master ([`Core`]) against two emulated CiA 402 drives on an ideal in-memory bus, in
//! simulated time: start-up, PDO exchange on SYNC, commands, the command timeout, a drive
//! going silent, a reboot, a fault and its reset, quick stop.

use agv_can_driver::{Core, DriveParams, Params};
use agv_canopen::encoder::{VelocityUnit, WheelScale};
use agv_canopen::{Frame, NodeId};
use agv_devices::cia402::{Drive, DriveDeviceConfig, PowerState};
use agv_ipc_types::{CommandMode, DriveStatus, LEFT, RIGHT, WheelCommand, WheelOdometry};

const DT: f64 = 0.001;

struct Rig {
    core: Core,
    drives: [Drive; 2],
    /// Motor angle in counts (f64, so slow speeds integrate).
    counts: [f64; 2],
    t: f64,
    next_tick: f64,
    odometry: Vec<WheelOdometry>,
    status: Option<DriveStatus>,
    scale: WheelScale,
}

fn params() -> Params {
    let drive = |id, inverted| DriveParams {
        node: NodeId::new(id).unwrap(),
        counts_per_rev: 4096,
        gear_ratio: 20.0,
        inverted,
    };
    Params {
        period_s: 0.01,
        command_timeout_s: 0.05,
        heartbeat_period_s: 0.1,
        heartbeat_misses: 3,
        sdo_timeout_s: 0.1,
        velocity_unit: VelocityUnit::CountsPerSecond,
        drives: [drive(1, false), drive(2, true)],
    }
}

impl Rig {
    fn new() -> Rig {
        let mut drives =
            [1, 2].map(|n| Drive::new(NodeId::new(n).unwrap(), DriveDeviceConfig::default()));
        for d in &mut drives {
            d.power_on(0.0);
        }
        Rig {
            core: Core::new(params()).unwrap(),
            drives,
            counts: [0.0; 2],
            t: 0.0,
            next_tick: 0.0,
            odometry: Vec::new(),
            status: None,
            scale: WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond).unwrap(),
        }
    }

    /// Delivers frames until the bus is quiet (each drive sees what the master sent, the
    /// master sees what the drives sent).
    fn deliver(&mut self, mut from_master: Vec<Frame>) {
        // The start-up SDOs chain (each answer sends the next request): up to ~30 rounds.
        for _ in 0..100 {
            let mut from_drives = Vec::new();
            for f in &from_master {
                for d in &mut self.drives {
                    d.on_frame(self.t, f, &mut from_drives);
                }
            }
            from_master.clear();
            for f in &from_drives {
                if let Some(o) = self.core.on_frame(self.t, f, &mut from_master) {
                    self.odometry.push(o);
                }
            }
            if from_master.is_empty() {
                return;
            }
        }
        panic!("the bus never went quiet");
    }

    fn step(&mut self) {
        self.t += DT;
        // Motors: follow the target velocity exactly (the physics has its own tests).
        for (i, d) in self.drives.iter_mut().enumerate() {
            let m = d.motor(self.t);
            let v = if m.enabled {
                f64::from(m.target_velocity)
            } else {
                0.0
            };
            self.counts[i] += v * DT;
            d.set_feedback(self.counts[i] as i64 as i32, v as i32);
        }
        let mut out = Vec::new();
        for d in &mut self.drives {
            d.poll(self.t, &mut out);
        }
        let mut master_out = Vec::new();
        for f in &out {
            if let Some(o) = self.core.on_frame(self.t, f, &mut master_out) {
                self.odometry.push(o);
            }
        }
        self.deliver(master_out);
        if self.t >= self.next_tick {
            self.next_tick += 0.01;
            let mut out = Vec::new();
            let tick = self.core.on_tick(self.t, (self.t * 1e9) as u64, &mut out);
            if let Some(o) = tick.odometry {
                self.odometry.push(o);
            }
            if tick.status.is_some() {
                self.status = tick.status;
            }
            self.deliver(out);
        }
    }

    fn run(&mut self, seconds: f64) {
        let end = self.t + seconds;
        while self.t < end {
            self.step();
        }
    }

    fn command(&mut self, mode: CommandMode, right: f64, left: f64) {
        let cmd = WheelCommand {
            wheel_speed_rad_s: [right, left],
            mode: mode.code(),
            ..WheelCommand::default()
        };
        let mut out = Vec::new();
        self.core.on_command(self.t, 0.002, &cmd, &mut out);
        self.deliver(out);
    }

    /// Drives with a command refreshed every control period.
    fn drive(&mut self, seconds: f64, right: f64, left: f64) {
        let end = self.t + seconds;
        while self.t < end {
            self.command(CommandMode::Run, right, left);
            for _ in 0..10 {
                self.step();
            }
        }
    }
}

#[test]
fn both_drives_reach_operation_enabled_and_odometry_follows_every_sync() {
    let mut rig = Rig::new();
    rig.run(1.0);
    assert!(rig.core.ready(), "status {:?}", rig.status);
    for d in &rig.drives {
        assert_eq!(d.power_state(), PowerState::OperationEnabled);
    }
    let events: Vec<_> = rig.core.drain_events().collect();
    assert!(
        events
            .iter()
            .any(|e| matches!(e, agv_can_driver::Event::Enabled(_))),
        "{events:?}"
    );

    rig.odometry.clear();
    rig.drive(1.0, 2.0, 2.0);
    // One odometry per SYNC, counters consecutive, both wheels complete.
    let n = rig.odometry.len();
    assert!((95..=105).contains(&n), "{n} odometry samples in 1 s");
    assert!(
        rig.odometry
            .windows(2)
            .all(|w| w[1].sync_counter == w[0].sync_counter + 1)
    );
    let last = rig.odometry.last().unwrap();
    assert_eq!(last.wheels[RIGHT].fault, 0);
    assert_eq!(last.wheels[LEFT].fault, 0);
    // Both wheels turn forward at 2 rad/s: the left drive is mounted mirrored.
    assert!(
        (last.wheels[RIGHT].velocity_rad_s - 2.0).abs() < 0.01,
        "{last:?}"
    );
    assert!(
        (last.wheels[LEFT].velocity_rad_s - 2.0).abs() < 0.01,
        "{last:?}"
    );
    assert!(rig.drives[RIGHT].motor(rig.t).target_velocity > 0);
    assert!(rig.drives[LEFT].motor(rig.t).target_velocity < 0);
    let first = rig.odometry.first().unwrap();
    let turned = last.wheels[RIGHT].position_rad - first.wheels[RIGHT].position_rad;
    assert!(
        (turned - 2.0).abs() < 0.1,
        "turned {turned} rad in 1 s at 2 rad/s"
    );
    let expected = rig.scale.target_velocity(2.0);
    assert_eq!(rig.drives[RIGHT].motor(rig.t).target_velocity, expected);
}

#[test]
fn a_stale_command_stops_the_wheels() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.2, 3.0, 3.0);
    assert!(rig.drives[RIGHT].motor(rig.t).target_velocity != 0);
    // No new command: after the command timeout (50 ms) the master sends zero.
    rig.run(0.1);
    assert_eq!(rig.drives[RIGHT].motor(rig.t).target_velocity, 0);
    assert_eq!(rig.drives[LEFT].motor(rig.t).target_velocity, 0);
    // A Stop command is zero at once.
    rig.drive(0.1, 3.0, 3.0);
    rig.command(CommandMode::Stop, 3.0, 3.0);
    assert_eq!(rig.drives[RIGHT].motor(rig.t).target_velocity, 0);
}

#[test]
fn a_silent_drive_is_detected_and_stops_the_other_wheel_then_recovers() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.2, 3.0, 3.0);
    rig.drives[LEFT].set_silent(true);
    // Heartbeat 100 ms, 3 misses: silent after ~0.3 s.
    rig.drive(0.5, 3.0, 3.0);
    let status = rig.status.unwrap();
    assert_eq!(status.drives[LEFT].fault, 1, "{status:?}");
    assert_eq!(status.drives[RIGHT].fault, 0);
    assert_eq!(
        rig.drives[RIGHT].motor(rig.t).target_velocity,
        0,
        "the other wheel must stop"
    );
    let events: Vec<_> = rig.core.drain_events().collect();
    assert!(
        events
            .iter()
            .any(|e| matches!(e, agv_can_driver::Event::Silent(n) if n.get() == 2)),
        "{events:?}"
    );
    assert!(rig.odometry.last().unwrap().wheels[LEFT].fault == 1);
    // The drive reboots (power cycle): it is configured and enabled again.
    rig.drives[LEFT].set_silent(false);
    rig.drives[LEFT].power_on(rig.t);
    rig.run(1.0);
    assert!(rig.core.ready(), "{:?}", rig.status);
    rig.drive(0.2, 3.0, 3.0);
    assert!(rig.drives[RIGHT].motor(rig.t).target_velocity > 0);
}

#[test]
fn a_drive_fault_is_reported_and_reset_once_cleared() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drives[RIGHT].raise_fault(0x2310);
    rig.drive(0.3, 3.0, 3.0);
    let status = rig.status.unwrap();
    assert_eq!(status.drives[RIGHT].last_emcy_code, 0x2310);
    assert_eq!(status.drives[RIGHT].fault, 1);
    assert_eq!(rig.drives[LEFT].motor(rig.t).target_velocity, 0);
    rig.drives[RIGHT].clear_fault();
    rig.drive(1.0, 3.0, 3.0);
    assert!(rig.core.ready(), "{:?}", rig.status);
    assert_eq!(
        rig.status.unwrap().drives[RIGHT].last_emcy_code,
        0,
        "error reset EMCY"
    );
    assert!(rig.drives[LEFT].motor(rig.t).target_velocity < 0);
}

#[test]
fn quick_stop_brings_both_drives_to_quick_stop_active() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.2, 3.0, 3.0);
    rig.command(CommandMode::QuickStop, 3.0, 3.0);
    rig.run(0.05);
    for d in &rig.drives {
        assert_eq!(d.power_state(), PowerState::QuickStopActive);
        assert!(d.motor(rig.t).quick_stop);
    }
    // Run again: back to Operation Enabled.
    rig.drive(0.5, 1.0, 1.0);
    assert!(rig.core.ready());
}

#[test]
fn bus_errors_are_counted_and_bus_off_reported() {
    let mut rig = Rig::new();
    rig.run(0.5);
    let e = agv_can::BusError::decode(agv_can::frame_err::BUSOFF, &[]);
    rig.core.on_bus_error(&e);
    rig.run(0.02);
    let s = rig.status.unwrap();
    assert_eq!(s.error_frames, 1);
    assert_eq!(s.bus_state(), Some(agv_ipc_types::BusState::BusOff));
}

/// Regression (a CI failure of the two-process test): a master that missed the drives'
/// boot-up and configured them must notice when they go silent even if it never heard a
/// single heartbeat from them.
#[test]
fn drives_booted_before_the_master_are_still_watched() {
    let mut rig = Rig::new();
    // The drives boot and run alone for a while.
    let mut sink = Vec::new();
    for k in 0..500 {
        let t = f64::from(k) * DT;
        for d in &mut rig.drives {
            d.poll(t, &mut sink);
        }
    }
    rig.t = 0.5;
    rig.next_tick = 0.5;
    // Until enabled, and silent at once: no periodic heartbeat ever reached the master.
    while !rig.core.ready() {
        assert!(rig.t < 3.0, "not ready: {:?}", rig.status);
        rig.step();
    }
    rig.drives[LEFT].set_silent(true);
    rig.drive(0.6, 1.0, 1.0);
    assert_eq!(
        rig.status.unwrap().drives[LEFT].fault,
        1,
        "{:?}",
        rig.status
    );
}

/// Regression (a demo on an overloaded machine drove into an obstacle): a command that
/// arrives late, computed from old odometry, must not move the wheels.
#[test]
fn a_command_computed_from_old_odometry_does_not_move_the_wheels() {
    let mut rig = Rig::new();
    rig.run(1.0);
    let cmd = WheelCommand {
        wheel_speed_rad_s: [3.0, 3.0],
        mode: CommandMode::Run.code(),
        ..WheelCommand::default()
    };
    let mut out = Vec::new();
    rig.core.on_command(rig.t, 0.5, &cmd, &mut out);
    rig.deliver(out);
    rig.run(0.02);
    assert_eq!(rig.drives[RIGHT].motor(rig.t).target_velocity, 0);
    let mut out = Vec::new();
    rig.core.on_command(rig.t, 0.003, &cmd, &mut out);
    rig.deliver(out);
    assert!(rig.drives[RIGHT].motor(rig.t).target_velocity > 0);
}
