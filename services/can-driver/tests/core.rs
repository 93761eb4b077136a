//! The master ([`Core`]) against two emulated CiA 402 drives on an ideal in-memory bus, in
//! simulated time: start-up, PDO exchange on SYNC, commands, the command timeout, a drive
//! going silent, a reboot, a fault and its reset, quick stop; the fail-safe: a lost drive
//! told to stop by every means, a controlled stop that never switches the power stage off at
//! speed, the drives' watch of the master (its heartbeat, 0x1016, 0x6007, 0x1400 sub 5; a
//! drive that refuses them), start-up SDOs retried one by one.

use agv_can_driver::{Core, Event, LossReaction, Params};
use agv_canopen::encoder::{VelocityUnit, WheelScale};
use agv_canopen::{Frame, NodeId};
use agv_devices::cia402::{Drive, DriveDeviceConfig, PowerState};
use agv_ipc_types::{
    CommandMode, DriveStatus, FieldReason, FieldState, LEFT, LaserScan, RIGHT, SafetyField,
    WheelCommand, WheelOdometry,
};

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
    /// Every frame the master sent, with its time.
    sent: Vec<(f64, Frame)>,
    /// Every event of the master, drained after each delivery.
    events: Vec<Event>,
    /// Heartbeats of these drives (by index) never reach the master (their PDOs and SDOs
    /// still do): a drive whose heartbeat producer failed, or a lossy heartbeat path.
    mute_heartbeat: [bool; 2],
    /// SDO requests (node, index, sub) the rig answers itself with abort 0x06020000 (object
    /// does not exist): a drive without that object.
    refuse: Vec<(u8, u16, u8)>,
    /// SDO requests (node, index, sub) whose first answer is lost.
    lose_answer: Vec<(u8, u16, u8)>,
    /// Motor acceleration limit in Operation Enabled, counts/s^2 (None: follows at once).
    accel: Option<f64>,
    /// The motors' velocity, counts/s.
    velocity: [f64; 2],
    /// The scan the laser delivers every 40 ms (25 Hz); None: the scanner is silent.
    scan: Option<LaserScan>,
    next_scan: f64,
    /// Every protective field state the master returned, with its time.
    fields: Vec<(f64, SafetyField)>,
}

/// An LMS151 scan: 541 beams over 270 deg at 0.5 deg, no echo anywhere.
fn empty_scan() -> LaserScan {
    LaserScan {
        start_angle_rad: -135f64.to_radians(),
        angle_step_rad: 0.5f64.to_radians(),
        range_min_m: 0.05,
        range_max_m: 50.0,
        count: 541,
        ..LaserScan::default()
    }
}

/// The vehicle configuration's defaults (Table 1, the fail-safe settings of deploy/).
fn params() -> Params {
    Params::from_config(&agv_config::Config::default()).unwrap()
}

fn sdo_key(f: &Frame) -> Option<(u8, u16, u8)> {
    // Requests to a server: 0x600 + node; index little-endian in bytes 1-2, sub in 3.
    let id = f.id();
    let d = f.data();
    if (0x601..=0x67F).contains(&id) && d.len() == 8 {
        Some(((id - 0x600) as u8, u16::from_le_bytes([d[1], d[2]]), d[3]))
    } else {
        None
    }
}

impl Rig {
    fn new() -> Rig {
        Self::with(params())
    }

    fn with(params: Params) -> Rig {
        let mut drives =
            [1, 2].map(|n| Drive::new(NodeId::new(n).unwrap(), DriveDeviceConfig::default()));
        for d in &mut drives {
            d.power_on(0.0);
        }
        Rig {
            core: Core::new(params).unwrap(),
            drives,
            counts: [0.0; 2],
            t: 0.0,
            next_tick: 0.0,
            odometry: Vec::new(),
            status: None,
            scale: WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond).unwrap(),
            sent: Vec::new(),
            events: Vec::new(),
            mute_heartbeat: [false; 2],
            refuse: Vec::new(),
            lose_answer: Vec::new(),
            accel: None,
            velocity: [0.0; 2],
            scan: Some(empty_scan()),
            next_scan: 0.0,
            fields: Vec::new(),
        }
    }

    /// What the master's frames do on the bus: each drive sees them, unless the rig
    /// answers an SDO request itself.
    fn on_bus(&mut self, f: &Frame, from_drives: &mut Vec<Frame>) {
        self.sent.push((self.t, *f));
        if let Some(key) = sdo_key(f)
            && self.refuse.contains(&key)
        {
            let d = f.data();
            let mut abort = [0x80, d[1], d[2], d[3], 0, 0, 0, 0];
            abort[4..].copy_from_slice(&0x0602_0000u32.to_le_bytes());
            from_drives.push(Frame::new(0x580 + u16::from(key.0), &abort).unwrap());
            return;
        }
        let before = from_drives.len();
        for d in &mut self.drives {
            d.on_frame(self.t, f, from_drives);
        }
        if let Some(key) = sdo_key(f)
            && let Some(k) = self.lose_answer.iter().position(|x| *x == key)
        {
            self.lose_answer.remove(k);
            from_drives.truncate(before);
        }
    }

    /// What reaches the master from the drives.
    fn reaches_master(&self, f: &Frame) -> bool {
        let id = f.id();
        !(0..2).any(|i| self.mute_heartbeat[i] && id == 0x701 + i as u16)
    }

    /// Delivers frames until the bus is quiet (each drive sees what the master sent, the
    /// master sees what the drives sent).
    fn deliver(&mut self, mut from_master: Vec<Frame>) {
        // The start-up SDOs chain (each answer sends the next request): up to ~30 rounds.
        for _ in 0..100 {
            let mut from_drives = Vec::new();
            for f in std::mem::take(&mut from_master) {
                self.on_bus(&f, &mut from_drives);
            }
            for f in &from_drives {
                if self.reaches_master(f)
                    && let Some(o) = self.core.on_frame(self.t, f, &mut from_master)
                {
                    self.odometry.push(o);
                }
            }
            self.events.extend(self.core.drain_events());
            if from_master.is_empty() {
                return;
            }
        }
        panic!("the bus never went quiet");
    }

    fn step(&mut self) {
        self.t += DT;
        // Motors: follow the target velocity (at once, or within the rig's acceleration
        // limit in Operation Enabled; the physics has its own tests).
        for (i, d) in self.drives.iter_mut().enumerate() {
            let m = d.motor(self.t);
            let target = if m.enabled {
                f64::from(m.target_velocity)
            } else {
                0.0
            };
            let v = match self.accel {
                Some(a) if !m.quick_stop && m.enabled => {
                    let dv = (target - self.velocity[i]).clamp(-a * DT, a * DT);
                    self.velocity[i] + dv
                }
                // A power stage switched off: the wheel coasts (kept turning, for the rig).
                Some(_) if !m.enabled => self.velocity[i],
                _ => target,
            };
            self.velocity[i] = v;
            self.counts[i] += v * DT;
            d.set_feedback(self.counts[i] as i64 as i32, v as i32);
        }
        let mut out = Vec::new();
        for d in &mut self.drives {
            d.poll(self.t, &mut out);
        }
        let mut master_out = Vec::new();
        for f in &out {
            if self.reaches_master(f)
                && let Some(o) = self.core.on_frame(self.t, f, &mut master_out)
            {
                self.odometry.push(o);
            }
        }
        self.deliver(master_out);
        if self.t >= self.next_scan {
            self.next_scan += 0.04;
            if let Some(scan) = self.scan {
                let mut out = Vec::new();
                // 5 ms old: the scan's transfer and laser-driver.
                if let Some(f) = self.core.on_scan(self.t, 0.005, &scan, &mut out) {
                    self.fields.push((self.t, f));
                }
                self.deliver(out);
            }
        }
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
            if let Some(f) = tick.field {
                self.fields.push((self.t, f));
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
    let events = &rig.events;
    assert!(
        events.iter().any(|e| matches!(e, Event::Enabled(_))),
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
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
    assert!(rig.drives[LEFT].target_velocity(rig.t) < 0);
    let first = rig.odometry.first().unwrap();
    let turned = last.wheels[RIGHT].position_rad - first.wheels[RIGHT].position_rad;
    // The drives ramp up on the profile acceleration can-driver wrote (0x6083 = 8 rad/s^2
    // at the wheel): 0.25 s to 2 rad/s, 0.25 rad short of 2 rad.
    assert!(
        (turned - 1.75).abs() < 0.05,
        "turned {turned} rad in 1 s at 2 rad/s after a ramp at 8 rad/s^2"
    );
    let expected = rig.scale.target_velocity(2.0);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), expected);
}

#[test]
fn a_stale_command_stops_the_wheels() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.2, 3.0, 3.0);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) != 0);
    // No new command: after the command timeout (50 ms) the master sends zero.
    rig.run(0.1);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
    assert_eq!(rig.drives[LEFT].target_velocity(rig.t), 0);
    // A Stop command is zero at once.
    rig.drive(0.1, 3.0, 3.0);
    rig.command(CommandMode::Stop, 3.0, 3.0);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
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
        rig.drives[RIGHT].target_velocity(rig.t),
        0,
        "the other wheel must stop"
    );
    let events = &rig.events;
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::Lost { node, .. } if node.get() == 2)),
        "{events:?}"
    );
    assert!(rig.odometry.last().unwrap().wheels[LEFT].fault == 1);
    // The drive reboots (power cycle): it is configured and enabled again.
    rig.drives[LEFT].set_silent(false);
    rig.drives[LEFT].power_on(rig.t);
    rig.run(1.0);
    assert!(rig.core.ready(), "{:?}", rig.status);
    rig.drive(0.2, 3.0, 3.0);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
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
    assert_eq!(rig.drives[LEFT].target_velocity(rig.t), 0);
    rig.drives[RIGHT].clear_fault();
    rig.drive(1.0, 3.0, 3.0);
    assert!(rig.core.ready(), "{:?}", rig.status);
    assert_eq!(
        rig.status.unwrap().drives[RIGHT].last_emcy_code,
        0,
        "error reset EMCY"
    );
    assert!(rig.drives[LEFT].target_velocity(rig.t) < 0);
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
    let e = agv_can::BusError::decode(agv_can::err::CAN_ERR_BUSOFF, &[]);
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
    rig.next_scan = 0.5;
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
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
    let mut out = Vec::new();
    rig.core.on_command(rig.t, 0.003, &cmd, &mut out);
    rig.deliver(out);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
}

// ---- The fail-safe ---------------------------------------------------------------------

/// RPDO1 of `node` (COB-ID 0x200 + node): (controlword, target velocity).
fn rpdo(f: &Frame, node: u16) -> Option<(u16, i32)> {
    let d = f.data();
    (f.id() == 0x200 + node && d.len() == 6).then(|| {
        (
            u16::from_le_bytes([d[0], d[1]]),
            i32::from_le_bytes([d[2], d[3], d[4], d[5]]),
        )
    })
}

/// The RPDOs of `node` sent at or after `from`, with their times.
fn rpdos(rig: &Rig, node: u16, from: f64) -> Vec<(f64, u16, i32)> {
    rig.sent
        .iter()
        .filter(|(t, _)| *t >= from)
        .filter_map(|(t, f)| rpdo(f, node).map(|(cw, v)| (*t, cw, v)))
        .collect()
}

/// The drives' heartbeat period (the configuration's `heartbeat_period_s`), s.
const HEARTBEAT_S: f64 = 0.1;

/// A drive whose heartbeat is lost while the vehicle drives at 2 rad/s, its PDOs still
/// working (the measurement of the issue): in the cycle that finds it, target 0 goes to both
/// drives; from the next cycle on the lost drive gets quick stop (0x0002) in every RPDO,
/// and its wheel comes to rest on its quick stop ramp. The log names what was sent.
#[test]
fn a_drive_whose_heartbeat_is_lost_gets_target_zero_then_quick_stop_and_rests() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.5, 2.0, 2.0);
    assert!(rig.drives[LEFT].target_velocity(rig.t) != 0);
    let muted_at = rig.t;
    rig.mute_heartbeat[LEFT] = true;
    rig.events.clear();
    rig.drive(0.6, 2.0, 2.0);
    let lost = rig
        .events
        .iter()
        .find_map(|e| match e {
            Event::Lost {
                node,
                zeroed,
                controlword,
                ..
            } if node.get() == 2 => Some((*zeroed, *controlword)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no Lost event: {:?}", rig.events));
    assert_eq!(
        lost.0.0,
        [1, 2],
        "target 0 to both drives in the same cycle"
    );
    assert_eq!(lost.1, 0x000F, "first a ramped stop with the running word");
    // The first zero target of each drive after the mute: within 3 heartbeat periods + one
    // cycle of the last heartbeat that reached the master (at most one period before the
    // mute).
    let bound = muted_at + 3.0 * HEARTBEAT_S + 0.01 + 1e-9;
    for node in [1, 2] {
        let first_zero = rpdos(&rig, node, muted_at)
            .into_iter()
            .find(|(_, _, v)| *v == 0)
            .unwrap_or_else(|| panic!("node {node} never got target 0"));
        assert!(
            first_zero.0 <= bound,
            "node {node}: target 0 at {:.3} s, muted at {muted_at:.3} s",
            first_zero.0
        );
        // From then on, never a non-zero target again while the drive is lost.
        assert!(
            rpdos(&rig, node, first_zero.0).iter().all(|r| r.2 == 0),
            "node {node} got a non-zero target after the loss"
        );
    }
    let lost_rpdos = rpdos(&rig, 2, muted_at);
    let first_zero = lost_rpdos.iter().position(|r| r.2 == 0).unwrap();
    let after = &lost_rpdos[first_zero + 1..];
    assert!(!after.is_empty());
    assert!(
        after.iter().all(|r| r.1 == 0x0002),
        "the lost drive must get quick stop every cycle: {after:?}"
    );
    assert!(
        rig.events.iter().any(|e| matches!(
            e,
            Event::LossReaction { node, reaction: LossReaction::QuickStop } if node.get() == 2
        )),
        "{:?}",
        rig.events
    );
    // The lost drive (which still hears us) quick-stopped and its wheel is at rest.
    assert_eq!(rig.drives[LEFT].power_state(), PowerState::QuickStopActive);
    assert_eq!(rig.drives[LEFT].target_velocity(rig.t), 0);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
    // Heard again: configured again and back to driving.
    rig.mute_heartbeat[LEFT] = false;
    rig.run(1.5);
    assert!(rig.core.ready(), "{:?}", rig.status);
    rig.drive(0.2, 1.0, 1.0);
    assert!(rig.drives[LEFT].target_velocity(rig.t) < 0);
}

/// The same loss with `loss_reaction = nmt-stop`: target 0, then NMT stop to the lost drive
/// (repeated every heartbeat period), never to the other one.
#[test]
fn the_nmt_stop_loss_reaction_sends_nmt_stop_to_the_lost_drive_only() {
    let mut p = params();
    p.loss_reaction = LossReaction::NmtStop;
    let mut rig = Rig::with(p);
    rig.run(1.0);
    rig.drive(0.3, 2.0, 2.0);
    let muted_at = rig.t;
    rig.mute_heartbeat[LEFT] = true;
    rig.drive(0.7, 2.0, 2.0);
    let nmt: Vec<(f64, Vec<u8>)> = rig
        .sent
        .iter()
        .filter(|(t, f)| *t >= muted_at && f.id() == 0x000)
        .map(|(t, f)| (*t, f.data().to_vec()))
        .collect();
    assert!(!nmt.is_empty(), "no NMT command sent");
    assert!(
        nmt.iter().all(|(_, d)| d == &[0x02, 0x02]),
        "only NMT stop to node 2: {nmt:?}"
    );
    // 0.7 s minus the detection time (~0.3 s): a few repeats, one per heartbeat period.
    assert!((2..=6).contains(&nmt.len()), "{nmt:?}");
    assert_eq!(rig.drives[LEFT].target_velocity(rig.t), 0);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
}

/// A drive that faults at speed: target 0 to both in the cycle that sees it, and the log
/// says so.
#[test]
fn a_drive_fault_at_speed_zeroes_both_targets_in_one_cycle() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.3, 2.0, 2.0);
    rig.events.clear();
    rig.drives[RIGHT].raise_fault(0x2310);
    rig.drive(0.1, 2.0, 2.0);
    let stopping = rig
        .events
        .iter()
        .find_map(|e| match e {
            Event::Stopping { node, zeroed, .. } if node.get() == 1 => Some(*zeroed),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{:?}", rig.events));
    assert_eq!(stopping.0, [1, 2]);
    assert_eq!(rig.drives[LEFT].target_velocity(rig.t), 0);
}

/// No power-stage-off word while the wheel turns: `true` if `cw` switches the power stage
/// off from Operation Enabled / Quick Stop Active (anything but 0x000F / 0x010F / 0x0002).
fn powers_off(cw: u16) -> bool {
    let enable = cw & 0x008F == 0x000F;
    let quick_stop = cw & 0x0086 == 0x0002;
    !(enable || quick_stop)
}

/// SIGTERM at 2 rad/s (the binary calls `begin_stop`): target 0 with 0x000F first, the
/// wheels decelerate, and shutdown (0x0006) goes out only once both wheels are at rest;
/// never 0x0000 at speed.
#[test]
fn a_controlled_stop_brings_the_wheels_to_rest_before_the_power_stage_goes_off() {
    let mut rig = Rig::new();
    rig.run(1.0);
    // 8 rad/s^2 at the wheel: 2 rad/s takes 0.25 s to stop.
    rig.accel = Some(rig.scale.target_velocity(8.0) as f64);
    rig.drive(0.6, 2.0, 2.0);
    let speed = |rig: &Rig| rig.scale.wheel_rad_s(rig.velocity[RIGHT] as i32).abs();
    assert!((speed(&rig) - 2.0).abs() < 0.05, "{}", speed(&rig));
    let stop_at = rig.t;
    rig.core.begin_stop(rig.t);
    let mut steps = 0;
    while !rig.core.stop_done() {
        rig.step();
        steps += 1;
        assert!(steps < 3000, "the stop never finished");
    }
    let took = rig.t - stop_at;
    assert!(
        (0.2..1.0).contains(&took),
        "stopped after {took:.3} s (2 rad/s at 8 rad/s^2 takes 0.25 s)"
    );
    for node in [1, 2] {
        let r = rpdos(&rig, node, stop_at);
        assert_eq!(
            (r[0].1, r[0].2),
            (0x000F, 0),
            "node {node}: first target 0, enabled"
        );
        let last = r.last().unwrap();
        assert_eq!(last.1, 0x0006, "node {node}: ends with shutdown");
        // Every power-off word went out with both wheels at rest: find the first one and
        // check the wheels' speed then (the rig keeps a coasting wheel turning).
        let first_off = r.iter().find(|x| powers_off(x.1)).unwrap();
        assert_eq!(first_off.1, 0x0006, "node {node}: {r:?}");
    }
    assert!(speed(&rig) < 0.05, "wheel still turning at {}", speed(&rig));
    assert!(
        rig.events.iter().any(|e| matches!(
            e,
            Event::Stopped {
                at_rest: true,
                controlword: 0x0006,
                ..
            }
        )),
        "{:?}",
        rig.events
    );
    assert_eq!(rig.drives[RIGHT].power_state(), PowerState::Ready);
    // Commands are ignored after the stop.
    rig.drive(0.1, 2.0, 2.0);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
}

/// Wheels that do not come to rest within the stop bound (a drive ignoring target 0): quick
/// stop at the bound, and never shutdown or disable voltage while they turn.
#[test]
fn a_stop_whose_wheels_keep_turning_ends_in_quick_stop_not_power_off() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.3, 2.0, 2.0);
    // From now on the motors barely decelerate (0.5 rad/s^2 at the wheel).
    rig.accel = Some(rig.scale.target_velocity(0.5) as f64);
    let stop_at = rig.t;
    rig.core.begin_stop(rig.t);
    let mut steps = 0;
    while !rig.core.stop_done() {
        rig.step();
        steps += 1;
        assert!(steps < 3000, "the stop never finished");
    }
    let took = rig.t - stop_at;
    assert!((1.0..1.1).contains(&took), "decided after {took:.3} s");
    rig.run(0.05);
    for node in [1, 2] {
        let r = rpdos(&rig, node, stop_at);
        assert!(
            r.iter().all(|x| !powers_off(x.1)),
            "node {node}: a power-off word at speed: {r:?}"
        );
        assert_eq!(r.last().unwrap().1, 0x0002);
    }
    assert!(
        rig.events.iter().any(|e| matches!(
            e,
            Event::Stopped {
                at_rest: false,
                controlword: 0x0002,
                ..
            }
        )),
        "{:?}",
        rig.events
    );
    assert_eq!(rig.drives[RIGHT].power_state(), PowerState::QuickStopActive);
}

/// Leaving quick stop (a Run after a QuickStop command) goes through disable voltage
/// (transition 12); with the wheel still turning that word is held back: quick stop is sent
/// until it is at rest.
#[test]
fn disable_voltage_is_held_back_until_a_quick_stopping_wheel_rests() {
    let mut rig = Rig::new();
    rig.run(1.0);
    // 8 rad/s^2 at the wheel in Operation Enabled; quick stop follows the drive's ramp.
    rig.accel = Some(rig.scale.target_velocity(8.0) as f64);
    rig.drive(0.6, 3.0, 3.0);
    let qs_at = rig.t;
    rig.command(CommandMode::QuickStop, 0.0, 0.0);
    rig.run(0.02);
    assert_eq!(rig.drives[RIGHT].power_state(), PowerState::QuickStopActive);
    // At once Run again: the master wants the drive back to Operation Enabled.
    rig.drive(1.0, 1.0, 1.0);
    let r = rpdos(&rig, 1, qs_at);
    // For each power-off word, the drive's wheel was at rest: the rig's quick stop ramp
    // (0x6085 ~30 rad/s^2) takes ~0.1 s from 3 rad/s, so no power-off word in the first
    // 50 ms after the quick stop.
    assert!(
        r.iter()
            .filter(|x| x.0 < qs_at + 0.05)
            .all(|x| !powers_off(x.1)),
        "{r:?}"
    );
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, Event::Guarded { node, wanted: 0x0000, sent: 0x0002, .. } if node.get() == 1)),
        "{:?}",
        rig.events
    );
    assert!(rig.core.ready(), "back to Operation Enabled once at rest");
}

/// The drives watch the master: it produces its heartbeat (0x77F, Operational, every
/// 100 ms) and configures 0x1016 sub 1 = (127 << 16) | 300 ms, 0x6007 = 3 (quick stop) and
/// 0x1400 sub 5 = 250 ms on each drive during start-up.
#[test]
fn the_master_produces_its_heartbeat_and_configures_the_drives_to_watch_it() {
    let mut rig = Rig::new();
    rig.run(1.0);
    assert!(rig.core.ready());
    let hb: Vec<f64> = rig
        .sent
        .iter()
        .filter(|(_, f)| f.id() == 0x77F && f.data() == [0x05])
        .map(|(t, _)| *t)
        .collect();
    assert!(
        (9..=11).contains(&hb.len()),
        "{} heartbeats in 1 s",
        hb.len()
    );
    assert!(
        hb.windows(2).all(|w| (w[1] - w[0] - 0.1).abs() < 0.011),
        "{hb:?}"
    );
    let writes = |node: u8| -> Vec<(u16, u8, u32)> {
        rig.sent
            .iter()
            .filter_map(|(_, f)| {
                let (n, index, sub) = sdo_key(f)?;
                let d = f.data();
                (n == node && d[0] & 0xE0 == 0x20)
                    .then(|| (index, sub, u32::from_le_bytes([d[4], d[5], d[6], d[7]])))
            })
            .collect()
    };
    for node in [1, 2] {
        let w = writes(node);
        assert!(w.contains(&(0x1016, 1, (127 << 16) | 300)), "{w:x?}");
        assert!(w.contains(&(0x6007, 0, 3)), "{w:x?}");
        assert!(w.contains(&(0x1400, 5, 250)), "{w:x?}");
    }
    let s = rig.status.unwrap();
    assert_eq!(s.drives[RIGHT].supervision_refused, 0);
    assert_eq!(s.drives[LEFT].supervision_refused, 0);
}

/// A drive without 0x6007 and without 0x1400 sub 5 (they are optional): start-up goes on,
/// DriveStatus and the events say what it refused, and the vehicle drives.
#[test]
fn a_drive_that_refuses_supervision_objects_is_reported_and_still_started() {
    let mut rig = Rig::new();
    rig.refuse = vec![(2, 0x6007, 0), (2, 0x1400, 5)];
    rig.run(1.0);
    assert!(rig.core.ready(), "{:?}", rig.status);
    let s = rig.status.unwrap();
    assert_eq!(s.drives[RIGHT].supervision_refused, 0);
    assert_eq!(s.drives[LEFT].supervision_refused, 2 | 4, "{s:?}");
    let refused: Vec<_> = rig
        .events
        .iter()
        .filter(|e| matches!(e, Event::SupervisionRefused { node, .. } if node.get() == 2))
        .collect();
    assert_eq!(refused.len(), 2, "{refused:?}");
    rig.drive(0.2, 1.0, 1.0);
    assert!(rig.drives[LEFT].target_velocity(rig.t) < 0);
}

/// One SDO answer lost: that request alone is sent again after the SDO timeout, the rest of
/// the start-up is not repeated (before: all 23 again after 1 s).
#[test]
fn a_lost_sdo_answer_retries_that_request_alone() {
    let mut rig = Rig::new();
    rig.lose_answer = vec![(1, 0x1A00, 1)];
    rig.run(1.0);
    assert!(rig.core.ready(), "{:?}", rig.status);
    let count = |index: u16, sub: u8| {
        rig.sent
            .iter()
            // After the boot-up (at 50 ms), which restarts the list once anyway.
            .filter(|(t, f)| *t >= 0.045 && sdo_key(f) == Some((1, index, sub)))
            .count()
    };
    assert_eq!(count(0x1A00, 1), 2, "the lost one twice");
    assert_eq!(count(0x1017, 0), 1, "the rest once");
    assert_eq!(count(0x6060, 0), 1);
    assert!(
        rig.events.iter().any(|e| matches!(
            e,
            Event::SdoRetry { node, index: 0x1A00, subindex: 1 } if node.get() == 1
        )),
        "{:?}",
        rig.events
    );
}

/// can-driver restarted while a drive still turns (a drive without a watch of the master of
/// its own): the new master knows nothing of its state until its first TPDO, and its state
/// machine's word for an unknown state is disable voltage (0x0000). That word never reaches
/// a drive whose wheel turns: quick stop until the wheel is at rest, then the climb.
#[test]
fn a_restarted_master_never_switches_off_a_turning_drive_it_does_not_know_yet() {
    let mut rig = Rig::new();
    rig.run(1.0);
    // 8 rad/s^2 at the wheel: a drive left at 2 rad/s takes 0.25 s to stop on its profile.
    rig.accel = Some(rig.scale.target_velocity(8.0) as f64);
    rig.drive(0.6, 2.0, 2.0);
    let restart_at = rig.t;
    // A new can-driver: same drives, still in Operation Enabled at 2 rad/s.
    rig.core = Core::new(params()).unwrap();
    rig.events.clear();
    let mut speeds = Vec::new();
    while rig.t < restart_at + 1.5 {
        rig.step();
        speeds.push((
            rig.t,
            rig.scale.wheel_rad_s(rig.velocity[RIGHT] as i32).abs(),
        ));
    }
    let speed_at = |t: f64| {
        speeds
            .iter()
            .rev()
            .find(|(ts, _)| *ts <= t)
            .map_or(f64::INFINITY, |s| s.1)
    };
    let r = rpdos(&rig, 1, restart_at);
    assert!(!r.is_empty(), "no RPDO after the restart");
    for (t, cw, _) in &r {
        if powers_off(*cw) {
            assert!(
                speed_at(*t) <= 0.05,
                "0x{cw:04X} at {:.3} s with the wheel at {:.2} rad/s: {r:?}",
                t - restart_at,
                speed_at(*t)
            );
        }
    }
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, Event::Guarded { node, sent: 0x0002, .. } if node.get() == 1)),
        "{:?}",
        rig.events
    );
    assert!(
        rig.core.ready(),
        "enabled again once at rest: {:?}",
        rig.status
    );
}

// The protective field, applied last to the wheel command (issue 15).

/// `scan` with an echo at the vehicle-frame point `(x, y)`: the paper's scanner is 0.35 m
/// ahead of the axle centre, looking forward.
fn with_echo(mut scan: LaserScan, x: f64, y: f64) -> LaserScan {
    let (dx, dy) = (x - 0.35, y);
    let i = ((dy.atan2(dx) - scan.start_angle_rad) / scan.angle_step_rad).round() as usize;
    scan.ranges[i] = dx.hypot(dy) as f32;
    scan
}

/// The footprint's front edge, m ahead of the axle centre (the paper's 1 m long body).
const FRONT: f64 = 0.5;
/// 0.3 m/s straight: the wheel speed at r = 0.09 m.
const CRUISE_RAD_S: f64 = 0.3 / 0.09;

fn last_field(rig: &Rig) -> SafetyField {
    rig.fields.last().expect("a field state").1
}

#[test]
fn a_beam_in_the_protective_field_sends_target_zero_to_both_drives_with_the_scan() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.5, CRUISE_RAD_S, CRUISE_RAD_S);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
    assert_eq!(last_field(&rig).state(), Some(FieldState::Clear));
    // Someone steps in 0.18 m ahead of the front: inside the 0.22 m field of 0.3 m/s.
    rig.scan = Some(with_echo(empty_scan(), FRONT + 0.18, 0.0));
    let from = rig.t;
    rig.events.clear();
    let stopped_at = loop {
        rig.drive(0.01, CRUISE_RAD_S, CRUISE_RAD_S);
        if let Some((t, f)) = rig.fields.iter().rev().find(|(t, _)| *t > from)
            && f.state() == Some(FieldState::ProtectiveStop)
        {
            break *t;
        }
        assert!(rig.t < from + 0.1, "no stop within 2.5 scan periods");
    };
    // Target 0 to both drives in the same instant as the scan, not at the next tick.
    for node in [1, 2] {
        let first_zero = rpdos(&rig, node, from)
            .into_iter()
            .find(|(_, _, v)| *v == 0)
            .expect("a zero target");
        assert_eq!(
            first_zero.0, stopped_at,
            "node {node}: zero sent with the scan"
        );
    }
    let f = last_field(&rig);
    assert_eq!(f.reason(), Some(FieldReason::BeamInProtectiveField));
    assert_eq!(f.protective_stops, 1);
    assert!((f.closest_x_m - (FRONT + 0.18)).abs() < 0.01, "{f:?}");
    assert!(
        (f.protective_length_m - 0.22).abs() < 0.01,
        "sized for 0.3 m/s: {f:?}"
    );
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, Event::Field(f) if f.state() == Some(FieldState::ProtectiveStop))),
        "{:?}",
        rig.events
    );
    // The controller keeps commanding: the wheels stay at 0 for the release time (they
    // brake on the drives' 0x6084 ramp, 0.42 s from 0.3 m/s; the field sized for the
    // measured speed shrinks meanwhile).
    rig.drive(0.45, CRUISE_RAD_S, CRUISE_RAD_S);
    for node in [1, 2] {
        assert!(
            rpdos(&rig, node, stopped_at)
                .iter()
                .all(|(_, _, v)| *v == 0)
        );
    }
    assert_eq!(last_field(&rig).reason(), Some(FieldReason::Releasing));
    // Released into a warning: the echo is 0.18 m ahead, beyond the field of the warning
    // speed (0.1375 m at 0.15 m/s) but in the warning field, so the vehicle may approach at
    // the warning speed.
    rig.drive(0.2, CRUISE_RAD_S, CRUISE_RAD_S);
    let f = last_field(&rig);
    assert_eq!(f.state(), Some(FieldState::Warning), "{f:?}");
    assert_eq!(f.protective_stops, 1);
    assert_eq!(
        rig.drives[RIGHT].target_velocity(rig.t),
        rig.scale.target_velocity(0.15 / 0.09)
    );
    // The person leaves: full speed after the release time (0.5 s), not before.
    rig.scan = Some(empty_scan());
    let left_at = rig.t;
    rig.drive(0.4, CRUISE_RAD_S, CRUISE_RAD_S);
    assert_eq!(
        rig.drives[RIGHT].target_velocity(rig.t),
        rig.scale.target_velocity(0.15 / 0.09)
    );
    rig.drive(0.3, CRUISE_RAD_S, CRUISE_RAD_S);
    let f = last_field(&rig);
    assert_eq!(f.state(), Some(FieldState::Clear));
    assert_eq!(
        rig.drives[RIGHT].target_velocity(rig.t),
        rig.scale.target_velocity(CRUISE_RAD_S)
    );
    assert!(
        f.held_s >= 0.5 && f.held_s < left_at - stopped_at,
        "held {} s",
        f.held_s
    );
    assert_eq!(f.protective_stops, 1);
}

#[test]
fn an_echo_the_vehicle_would_hit_on_resuming_holds_the_stop() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.5, CRUISE_RAD_S, CRUISE_RAD_S);
    // 0.12 m ahead: inside the field of the warning speed the vehicle would resume at.
    rig.scan = Some(with_echo(empty_scan(), FRONT + 0.12, 0.0));
    rig.drive(0.05, CRUISE_RAD_S, CRUISE_RAD_S);
    let stopped_at = rig.t;
    rig.drive(3.0, CRUISE_RAD_S, CRUISE_RAD_S);
    for node in [1, 2] {
        assert!(
            rpdos(&rig, node, stopped_at)
                .iter()
                .all(|(_, _, v)| *v == 0)
        );
    }
    let f = last_field(&rig);
    assert_eq!(f.reason(), Some(FieldReason::BeamInProtectiveField));
    assert_eq!(f.protective_stops, 1, "one stop, no chattering");
}

#[test]
fn a_beam_in_the_warning_field_limits_the_forward_speed_keeping_the_curvature() {
    let mut rig = Rig::new();
    rig.run(1.0);
    // An arc at 0.315 m/s (4 rad/s right, 3 rad/s left).
    rig.drive(0.3, 4.0, 3.0);
    let (r0, l0) = (
        rig.drives[RIGHT].target_velocity(rig.t),
        rig.drives[LEFT].target_velocity(rig.t),
    );
    assert_eq!(r0, rig.scale.target_velocity(4.0));
    // An echo 0.5 m ahead of the front: in the warning field (0.22 + 0.5 m), not in the
    // protective field.
    rig.scan = Some(with_echo(empty_scan(), FRONT + 0.5, 0.1));
    rig.drive(0.1, 4.0, 3.0);
    let f = last_field(&rig);
    assert_eq!(f.state(), Some(FieldState::Warning), "{f:?}");
    assert_eq!(f.speed_limit_m_s, 0.15);
    assert_eq!(f.warning_slowdowns, 1);
    let r = rig.drives[RIGHT].target_velocity(rig.t);
    let l = rig.drives[LEFT].target_velocity(rig.t);
    // Forward speed 0.15 m/s: both wheels by 0.15 / 0.315.
    let k = 0.15 / 0.315;
    assert_eq!(r, rig.scale.target_velocity(4.0 * k));
    assert_eq!(
        l,
        -rig.scale.target_velocity(3.0 * k),
        "the left drive is mirrored"
    );
    assert!(
        (f64::from(r) / f64::from(-l) - 4.0 / 3.0).abs() < 1e-3,
        "curvature kept: {r} / {l} (was {r0} / {l0})"
    );
    // A slower command than the limit passes unchanged.
    rig.drive(0.1, 1.0, 1.0);
    assert_eq!(
        rig.drives[RIGHT].target_velocity(rig.t),
        rig.scale.target_velocity(1.0)
    );
}

#[test]
fn no_scan_while_moving_stops_and_no_scan_while_standing_does_not() {
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.drive(0.3, CRUISE_RAD_S, CRUISE_RAD_S);
    // The scanner goes silent: the wheels stop once the last scan is older than 0.2 s.
    rig.scan = None;
    let silent_at = rig.t;
    rig.drive(0.15, CRUISE_RAD_S, CRUISE_RAD_S);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
    rig.drive(0.15, CRUISE_RAD_S, CRUISE_RAD_S);
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
    assert_eq!(rig.drives[LEFT].target_velocity(rig.t), 0);
    let (t, f) = *rig
        .fields
        .iter()
        .find(|(_, f)| f.state() == Some(FieldState::ProtectiveStop))
        .unwrap();
    assert_eq!(f.reason(), Some(FieldReason::ScanStale));
    assert!(
        t - silent_at < 0.2 + 0.04 + 0.011,
        "stopped {} s after",
        t - silent_at
    );
    // Scans return: released after 0.5 s of clear ones.
    rig.scan = Some(empty_scan());
    rig.drive(0.7, CRUISE_RAD_S, CRUISE_RAD_S);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
    // Standing (command 0, wheels at rest) without scans: no stop.
    rig.drive(0.3, 0.0, 0.0);
    rig.scan = None;
    let n = rig.fields.len();
    rig.drive(1.0, 0.0, 0.0);
    assert!(
        rig.fields[n..]
            .iter()
            .all(|(_, f)| f.state() == Some(FieldState::Clear)),
        "{:?}",
        &rig.fields[n..]
    );
    assert_eq!(last_field(&rig).reason(), Some(FieldReason::ScanStale));
}

#[test]
fn without_the_field_commands_pass_with_no_scan_at_all() {
    let mut p = params();
    p.safety = None;
    let mut rig = Rig::with(p);
    rig.scan = Some(with_echo(empty_scan(), FRONT + 0.05, 0.0));
    rig.run(1.0);
    rig.drive(0.5, CRUISE_RAD_S, CRUISE_RAD_S);
    assert!(rig.drives[RIGHT].target_velocity(rig.t) > 0);
    assert!(rig.fields.is_empty());
    assert!(rig.core.field().is_none());
}

#[test]
fn the_field_is_sized_for_the_measured_speed_and_watches_a_spot_turn() {
    let mut rig = Rig::new();
    // Motors that take time to follow (8 rad/s^2 at the wheel): the wheels still turn after
    // the command drops.
    rig.accel = Some(rig.scale.target_velocity(8.0) as f64);
    rig.run(1.0);
    rig.drive(1.0, CRUISE_RAD_S, CRUISE_RAD_S);
    rig.command(CommandMode::Stop, 0.0, 0.0);
    // 0.18 m ahead: outside the standstill field, inside that of the measured 0.3 m/s.
    rig.scan = Some(with_echo(empty_scan(), FRONT + 0.18, 0.0));
    rig.run(0.05);
    let f = last_field(&rig);
    assert_eq!(f.state(), Some(FieldState::ProtectiveStop), "{f:?}");
    assert!(f.sized_speed_m_s > 0.2, "{f:?}");
    // Turning on the spot (0.5 rad/s: 1.67 rad/s per wheel, opposite), an echo beside the
    // body inside the 0.7 m circle: a stop; driving straight past it is none.
    let mut rig = Rig::new();
    rig.run(1.0);
    rig.scan = Some(with_echo(empty_scan(), 0.3, 0.6));
    rig.drive(0.3, CRUISE_RAD_S, CRUISE_RAD_S);
    assert_eq!(last_field(&rig).state(), Some(FieldState::Clear));
    let w = 0.5 * 0.3 / 0.09;
    let n = rig.fields.len();
    // The drives ramp from the straight run to the turn at 8 rad/s^2 (the left wheel
    // through zero: 0.625 s), then turn on the spot.
    rig.drive(1.0, w, -w);
    let (_, f) = rig.fields[n..]
        .iter()
        .find(|(_, f)| f.state() == Some(FieldState::ProtectiveStop))
        .expect("a stop");
    assert_eq!(
        f.shape(),
        Some(agv_ipc_types::FieldShape::TurnOnSpot),
        "{f:?}"
    );
    // Held while the turn is commanded: the release is judged on the circle too.
    rig.drive(1.0, w, -w);
    assert_eq!(last_field(&rig).state(), Some(FieldState::ProtectiveStop));
    assert_eq!(rig.drives[RIGHT].target_velocity(rig.t), 0);
}

/// The ramps the protective field relies on (issue 15): every drive is written 0x6083 profile
/// acceleration, 0x6084 profile deceleration and 0x6085 quick stop deceleration =
/// `vehicle.max_wheel_accel_rad_s2` (8 rad/s^2 = 104304 counts/s^2 with 4096 counts x 20:1)
/// and 0x605A = 6 (quick stop ramp, stay in Quick Stop Active), before NMT start; a protective
/// stop at 0.3 m/s then brakes on the drive's own ramp in v^2 / (2 a) = 0.09 / (2 x 0.72) =
/// 0.0625 m, within the 0.09 m the field assumes at 0.5 m/s^2.
#[test]
fn the_drives_are_given_their_ramps_and_a_protective_stop_brakes_on_them() {
    let mut rig = Rig::new();
    rig.run(1.0);
    assert!(rig.core.ready());
    for node in [1u8, 2] {
        let sdo: Vec<(usize, u16, u8, u32)> = rig
            .sent
            .iter()
            .enumerate()
            .filter_map(|(k, (_, f))| {
                let (n, index, sub) = sdo_key(f)?;
                let d = f.data();
                (n == node && d[0] & 0xE0 == 0x20)
                    .then(|| (k, index, sub, u32::from_le_bytes([d[4], d[5], d[6], d[7]])))
            })
            .collect();
        let want = [
            (0x6083, 0, 104_304),
            (0x6084, 0, 104_304),
            (0x6085, 0, 104_304),
            (0x605A, 0, 6),
        ];
        for (index, sub, value) in want {
            assert!(
                sdo.iter()
                    .any(|&(_, i, s, v)| (i, s, v) == (index, sub, value)),
                "node {node}: 0x{index:04X} = {value} not written: {sdo:x?}"
            );
        }
        // The 0x6084 write frame, byte by byte: 4-byte expedited download.
        let bytes = [0x23, 0x84, 0x60, 0x00, 0x70, 0x97, 0x01, 0x00];
        let at_6084 = rig
            .sent
            .iter()
            .position(|(_, f)| f.id() == 0x600 + u16::from(node) && f.data() == bytes)
            .expect("0x6084 write");
        let nmt_start = rig
            .sent
            .iter()
            .position(|(_, f)| f.id() == 0 && f.data() == [0x01, node])
            .expect("NMT start");
        assert!(at_6084 < nmt_start, "node {node}: ramps before NMT start");
    }
    // At 0.3 m/s, a beam 0.18 m ahead of the front: the stop goes out with the scan, and the
    // wheels brake on the drives' 0x6084 ramp.
    rig.drive(1.0, CRUISE_RAD_S, CRUISE_RAD_S);
    let travelled = |rig: &Rig| rig.scale.wheel_rad(rig.counts[RIGHT] as i64) * 0.09;
    rig.scan = Some(with_echo(empty_scan(), FRONT + 0.18, 0.0));
    let mut stop: Option<(f64, f64)> = None;
    let end = rig.t + 1.0;
    // Until 0.45 s after the stop: at rest (3.33 rad/s at 8 rad/s^2 takes 0.42 s), and
    // still within the release time (0.5 s).
    while rig.t < end && stop.is_none_or(|(t0, _)| rig.t < t0 + 0.45) {
        rig.command(CommandMode::Run, CRUISE_RAD_S, CRUISE_RAD_S);
        for _ in 0..10 {
            rig.step();
            if stop.is_none() && rig.drives[RIGHT].target_velocity(rig.t) == 0 {
                stop = Some((rig.t, travelled(&rig)));
            }
        }
    }
    let (t0, x0) = stop.expect("a protective stop");
    assert_eq!(last_field(&rig).state(), Some(FieldState::ProtectiveStop));
    assert_eq!(rig.velocity[RIGHT], 0.0, "at rest");
    let braking_m = travelled(&rig) - x0;
    let want_m = 0.3f64.powi(2) / (2.0 * 8.0 * 0.09);
    println!(
        "measure: protective stop at 0.3 m/s from t = {t0:.3} s: braking distance {braking_m:.4} m \
         (v^2/(2a) at 0.72 m/s^2: {want_m:.4} m; the field assumes 0.09 m at 0.5 m/s^2)"
    );
    assert!(
        (braking_m - want_m).abs() < 0.003,
        "braked in {braking_m} m, want {want_m} m"
    );
    assert!(braking_m < 0.3f64.powi(2) / (2.0 * 0.5));
}

/// A drive that refuses its profile deceleration (abort 0x06020000) is not started: it
/// could brake beyond the protective field. The refusal is reported once with the object,
/// the value and the abort code; the other drive is not moved either; once the drive takes
/// the write (tried again every second) it is started.
#[test]
fn a_drive_that_refuses_its_profile_deceleration_is_not_started() {
    let mut rig = Rig::new();
    rig.refuse = vec![(2, 0x6084, 0)];
    rig.run(2.5);
    assert!(!rig.core.ready());
    assert_ne!(rig.drives[LEFT].power_state(), PowerState::OperationEnabled);
    assert!(
        !rig.sent
            .iter()
            .any(|(_, f)| f.id() == 0 && f.data() == [0x01, 2]),
        "no NMT start to node 2"
    );
    let refused: Vec<_> = rig
        .events
        .iter()
        .filter(|e| matches!(e, Event::BrakeRefused { .. }))
        .collect();
    assert_eq!(refused.len(), 1, "reported once: {refused:?}");
    assert!(
        matches!(
            refused[0],
            Event::BrakeRefused {
                node,
                object: agv_canopen::BrakeObject::ProfileDeceleration,
                value: 104_304,
                code,
            } if node.get() == 2 && code.0 == 0x0602_0000
        ),
        "{refused:?}"
    );
    // Tried again every second, from the refused request on (not the whole start-up).
    let tries = rig
        .sent
        .iter()
        .filter(|(_, f)| sdo_key(f) == Some((2, 0x6084, 0)))
        .count();
    assert!((2..=4).contains(&tries), "{tries} tries in 2.5 s");
    rig.drive(0.3, 1.0, 1.0);
    assert_eq!(
        rig.drives[RIGHT].target_velocity(rig.t),
        0,
        "node 1 not moved"
    );
    // The drive takes the write: started.
    rig.refuse.clear();
    rig.run(1.5);
    assert!(rig.core.ready(), "{:?}", rig.status);
    rig.drive(0.2, 1.0, 1.0);
    assert!(rig.drives[LEFT].target_velocity(rig.t) < 0);
}

/// Drives told to brake more gently than the protective field assumes (0.5 m/s^2 / 0.09 m =
/// 5.56 rad/s^2 at the wheel) are a configuration error, not a start-up.
#[test]
fn a_brake_gentler_than_the_field_assumes_is_refused() {
    let mut p = params();
    p.brake_deceleration_rad_s2 = 5.0;
    let err = Core::new(p).unwrap_err();
    assert!(
        matches!(err, agv_can_driver::ParamsError::BrakingBelowField { needed_rad_s2, .. }
            if (needed_rad_s2 - 5.556).abs() < 1e-3),
        "{err:?}"
    );
    let e = err.to_string();
    assert!(e.contains("5 rad/s^2") && e.contains("5.556"), "{e}");
    p.brake_deceleration_rad_s2 = 5.6;
    assert!(Core::new(p).is_ok());
    p.safety = None;
    p.brake_deceleration_rad_s2 = 5.0;
    assert!(Core::new(p).is_ok(), "no field, no assumption");
    p.profile_acceleration_rad_s2 = f64::NAN;
    let err = Core::new(p).unwrap_err();
    assert!(
        matches!(
            err,
            agv_can_driver::ParamsError::RampUnrepresentable {
                drive: "right",
                ramp: "profile acceleration",
                ..
            }
        ),
        "{err:?}"
    );
    let e = err.to_string();
    assert!(e.contains("profile acceleration NaN"), "{e}");
}
