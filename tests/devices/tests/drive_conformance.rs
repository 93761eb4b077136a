//! The emulated CiA 402 drive against CiA 301 / CiA 402 in simulated time: identity, SDO
//! aborts for every unsupported or invalid command specifier, NMT Stopped, EMCY on an RPDO of
//! the wrong length, TPDO transmission types, the consumer heartbeat and RPDO deadline with
//! the abort connection option 0x6007 and the quick stop ramp, and the recovery.

use agv_canopen::sdo::SdoResponseKind;
use agv_canopen::{
    AbortCode, DrivePdos, Emergency, Frame, Heartbeat, NmtState, NodeId, SdoData, SdoRequest,
    SdoResponse,
};
use agv_devices::cia402::{Drive, DriveDeviceConfig, PowerState};

const MASTER: u8 = 0x7F;
const DT: f64 = 0.001;

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// One drive of node 1 with an ideal motor (velocity = demand), stepped in 1 ms steps.
struct Rig {
    d: Drive,
    t: f64,
    position: f64,
    /// Every frame the drive sent, with its time.
    sent: Vec<(f64, Frame)>,
    /// The wheel's velocity and the power state at every step.
    trace: Vec<(f64, i32, PowerState)>,
}

impl Rig {
    fn booted() -> Self {
        let mut r = Rig {
            d: Drive::new(node(1), DriveDeviceConfig::default()),
            t: 0.0,
            position: 0.0,
            sent: Vec::new(),
            trace: Vec::new(),
        };
        r.d.power_on(0.0);
        r.run(0.1);
        assert_eq!(r.d.nmt_state(), NmtState::PreOperational);
        r.sent.clear();
        r
    }

    /// Runs `s` seconds of motor, encoder and the drive's own timing.
    fn run(&mut self, s: f64) {
        let end = self.t + s;
        while self.t < end - 1e-9 {
            let m = self.d.motor(self.t);
            let v = if m.enabled { m.target_velocity } else { 0 };
            self.position += f64::from(v) * DT;
            self.d.set_feedback(self.position as i64 as i32, v);
            self.trace.push((self.t, v, self.d.power_state()));
            let mut out = Vec::new();
            self.d.poll(self.t, &mut out);
            self.record(out);
            self.t += DT;
        }
    }

    fn record(&mut self, out: Vec<Frame>) {
        let t = self.t;
        self.sent.extend(out.into_iter().map(|f| (t, f)));
    }

    /// Hands the drive one frame; returns what it answered at once.
    fn frame(&mut self, f: Frame) -> Vec<Frame> {
        let mut out = Vec::new();
        self.d.on_frame(self.t, &f, &mut out);
        self.record(out.clone());
        out
    }

    fn raw(&mut self, id: u16, data: &[u8]) -> Vec<Frame> {
        self.frame(Frame::new(id, data).unwrap())
    }

    fn sdo(&mut self, req: SdoRequest) -> Option<SdoResponseKind> {
        let out = self.frame(req.emit());
        assert!(out.len() <= 1, "{out:?}");
        out.first().map(|f| SdoResponse::parse(f).unwrap().kind)
    }

    fn write(&mut self, index: u16, sub: u8, data: SdoData) -> Result<(), AbortCode> {
        match self.sdo(SdoRequest::download(node(1), index, sub, data)) {
            Some(SdoResponseKind::Download) => Ok(()),
            Some(SdoResponseKind::Abort(c)) => Err(c),
            other => panic!("write 0x{index:04X}:{sub}: {other:?}"),
        }
    }

    fn read(&mut self, index: u16, sub: u8) -> Result<u32, AbortCode> {
        match self.sdo(SdoRequest::upload(node(1), index, sub)) {
            Some(SdoResponseKind::Upload(d)) => Ok(d.to_u32()),
            Some(SdoResponseKind::Abort(c)) => Err(c),
            other => panic!("read 0x{index:04X}:{sub}: {other:?}"),
        }
    }

    fn nmt(&mut self, cmd: u8) {
        self.raw(0, &[cmd, 1]);
    }

    fn sync(&mut self) -> Vec<Frame> {
        self.raw(0x80, &[])
    }

    fn rpdo(&mut self, cw: u16, v: i32) -> Vec<Frame> {
        let f = DrivePdos::default_for(node(1))
            .command_frame(cw, v)
            .unwrap();
        self.frame(f)
    }

    fn master_heartbeat(&mut self) -> Vec<Frame> {
        self.frame(
            Heartbeat {
                node: node(MASTER),
                state: NmtState::Operational,
            }
            .emit(),
        )
    }

    /// Mode 3, NMT start, shutdown / switch on / enable by RPDO, then moving at `v`.
    fn enable(&mut self, v: i32) {
        self.write(0x6060, 0, SdoData::from_i8(3)).unwrap();
        self.nmt(1);
        for cw in [0x06, 0x07, 0x0F] {
            self.rpdo(cw, 0);
        }
        assert_eq!(self.d.power_state(), PowerState::OperationEnabled);
        self.rpdo(0x0F, v);
        self.run(0.01);
    }

    /// Keeps the master alive for `s` seconds: SYNC + RPDO every 10 ms, its heartbeat every
    /// 50 ms.
    fn master_for(&mut self, s: f64, v: i32) {
        let end = self.t + s;
        let mut k = 0;
        while self.t < end - 1e-9 {
            self.sync();
            self.rpdo(0x0F, v);
            if k % 5 == 0 {
                self.master_heartbeat();
            }
            k += 1;
            self.run(0.01);
        }
    }

    fn emcys_since(&self, t0: f64) -> Vec<(f64, u16, u8)> {
        self.sent
            .iter()
            .filter(|(t, f)| *t >= t0 && f.id() == 0x81)
            .map(|(t, f)| {
                let e = Emergency::parse(f).unwrap();
                (*t, e.error_code, e.error_register)
            })
            .collect()
    }

    fn count_since(&self, t0: f64, id: u16) -> usize {
        self.sent
            .iter()
            .filter(|(t, f)| *t >= t0 && f.id() == id)
            .count()
    }
}

#[test]
fn identity_0x1018_reads_and_is_read_only() {
    let mut r = Rig::booted();
    assert_eq!(r.read(0x1018, 0), Ok(4));
    let id = DriveDeviceConfig::default().identity;
    assert_eq!(r.read(0x1018, 1), Ok(id.vendor_id));
    assert_eq!(r.read(0x1018, 2), Ok(id.product_code));
    assert_eq!(r.read(0x1018, 3), Ok(id.revision));
    assert_eq!(r.read(0x1018, 4), Ok(0x00E1_0001));
    assert_eq!(r.read(0x1018, 5), Err(AbortCode::NO_SUBINDEX));
    assert_eq!(
        r.write(0x1018, 1, SdoData::from_u32(1)),
        Err(AbortCode::READ_ONLY)
    );
    assert_eq!(r.read(0x1016, 0), Ok(4));
    assert_eq!(r.read(0x6007, 0), Ok(1), "CiA 402 default: fault");
}

#[test]
fn every_unsupported_or_invalid_command_specifier_is_aborted_with_0x05040001() {
    let mut r = Rig::booted();
    let cases: [(&str, [u8; 8], (u16, u8)); 9] = [
        (
            "segmented download initiate",
            [0x21, 0xFF, 0x60, 0, 4, 0, 0, 0],
            (0x60FF, 0),
        ),
        ("download segment", [0x00, 1, 2, 3, 4, 5, 6, 7], (0, 0)),
        ("upload segment", [0x60, 0, 0, 0, 0, 0, 0, 0], (0, 0)),
        (
            "block upload initiate",
            [0xA4, 0x18, 0x10, 1, 0x7F, 0, 0, 0],
            (0x1018, 1),
        ),
        (
            "block download initiate",
            [0xC6, 0x17, 0x10, 0, 2, 0, 0, 0],
            (0x1017, 0),
        ),
        ("block download end", [0xC1, 0, 0, 0, 0, 0, 0, 0], (0, 0)),
        (
            "invalid specifier 0xE0",
            [0xE0, 0x00, 0x10, 0, 0, 0, 0, 0],
            (0x1000, 0),
        ),
        (
            "upload with reserved bits",
            [0x41, 0x00, 0x10, 0, 0, 0, 0, 0],
            (0x1000, 0),
        ),
        (
            "expedited, n without s",
            [0x26, 0x17, 0x10, 0, 1, 0, 0, 0],
            (0x1017, 0),
        ),
    ];
    for (what, bytes, object) in cases {
        let out = r.raw(0x601, &bytes);
        assert_eq!(out.len(), 1, "{what}: one answer expected, got {out:?}");
        let resp = SdoResponse::parse(&out[0]).unwrap();
        assert_eq!(
            resp.kind,
            SdoResponseKind::Abort(AbortCode::BAD_COMMAND),
            "{what}"
        );
        assert_eq!((resp.index, resp.subindex), object, "{what}");
        assert_eq!(out[0].id(), 0x581, "{what}");
    }
    // A client's abort, a request of the wrong length, a request to another node: silence.
    assert!(r.raw(0x601, &[0x80, 0, 0x10, 0, 0, 0, 0, 5]).is_empty());
    assert!(r.raw(0x601, &[0x40, 0, 0x10]).is_empty());
    assert!(r.raw(0x602, &[0xE0, 0, 0, 0, 0, 0, 0, 0]).is_empty());
    // The expedited ones still work.
    assert_eq!(r.read(0x1000, 0), Ok(0x0002_0192));
}

#[test]
fn stopped_answers_no_sdo_sends_no_pdo_and_beats_stopped() {
    let mut r = Rig::booted();
    r.write(0x1017, 0, SdoData::from_u16(50)).unwrap();
    r.nmt(1);
    assert_eq!(r.sync().len(), 2, "TPDO1 and TPDO2 in operational");
    r.nmt(2);
    assert_eq!(r.d.nmt_state(), NmtState::Stopped);
    assert!(
        r.frame(SdoRequest::upload(node(1), 0x1000, 0).emit())
            .is_empty()
    );
    assert!(r.raw(0x601, &[0xE0, 0, 0x10, 0, 0, 0, 0, 0]).is_empty());
    assert!(r.sync().is_empty());
    let t0 = r.t;
    r.run(0.2);
    let beats: Vec<u8> = r
        .sent
        .iter()
        .filter(|(t, f)| *t >= t0 && f.id() == 0x701)
        .map(|(_, f)| f.data()[0])
        .collect();
    assert!(
        beats.len() >= 3 && beats.iter().all(|b| *b == 0x04),
        "{beats:?}"
    );
    r.nmt(0x80);
    assert_eq!(r.read(0x1000, 0), Ok(0x0002_0192));
}

#[test]
fn rpdo_shorter_than_its_mapping_is_dropped_with_emcy_0x8210() {
    let mut r = Rig::booted();
    r.write(0x6060, 0, SdoData::from_i8(3)).unwrap();
    r.nmt(1);
    let out = r.raw(0x201, &[0x06, 0x00, 0, 0]);
    let e = Emergency::parse(&out[0]).unwrap();
    assert_eq!((out.len(), e.error_code), (1, 0x8210));
    assert_eq!(
        r.d.power_state(),
        PowerState::SwitchOnDisabled,
        "not applied"
    );
    // Longer: applied, reported with 0x8220.
    let out = r.raw(0x201, &[0x06, 0x00, 0, 0, 0, 0, 0, 0]);
    assert_eq!(Emergency::parse(&out[0]).unwrap().error_code, 0x8220);
    assert_eq!(r.d.power_state(), PowerState::Ready);
    // Exact: silent.
    assert!(r.rpdo(0x07, 0).is_empty());
    assert_eq!(r.d.power_state(), PowerState::SwitchedOn);
}

fn set_tpdo1_type(r: &mut Rig, tt: u8, inhibit_100us: u16, timer_ms: u16) {
    r.write(0x1800, 1, SdoData::from_u32(0x8000_0181)).unwrap();
    r.write(0x1800, 2, SdoData::from_u8(tt)).unwrap();
    r.write(0x1800, 3, SdoData::from_u16(inhibit_100us))
        .unwrap();
    r.write(0x1800, 5, SdoData::from_u16(timer_ms)).unwrap();
    r.write(0x1800, 1, SdoData::from_u32(0x181)).unwrap();
}

#[test]
fn tpdo_types_1_to_240_send_on_every_nth_sync() {
    for n in [1u8, 2, 3, 7, 240] {
        let mut r = Rig::booted();
        set_tpdo1_type(&mut r, n, 0, 0);
        r.nmt(1);
        let mut at = Vec::new();
        for k in 1..=(3 * u32::from(n)) {
            if r.sync().iter().any(|f| f.id() == 0x181) {
                at.push(k);
            }
            r.run(0.001);
        }
        let want: Vec<u32> = (1..=3).map(|i| i * u32::from(n)).collect();
        assert_eq!(at, want, "type {n}");
    }
    let mut r = Rig::booted();
    for bad in [241u8, 251, 252, 253] {
        assert_eq!(
            r.write(0x1800, 2, SdoData::from_u8(bad)),
            Err(AbortCode::VALUE_RANGE),
            "type {bad}"
        );
    }
}

#[test]
fn tpdo_types_254_255_send_on_change_and_on_the_event_timer() {
    for tt in [254u8, 255] {
        let mut r = Rig::booted();
        // TPDO1 (statusword, position) event-driven, inhibit 10 ms, event timer 100 ms.
        set_tpdo1_type(&mut r, tt, 100, 100);
        assert!(r.sync().is_empty(), "no PDO in pre-operational");
        r.enable(0);
        // At rest: nothing changes, the event timer alone: one per 100 ms, no SYNC needed.
        let t0 = r.t;
        r.run(1.0);
        let at_rest = r.count_since(t0, 0x181);
        assert!(
            (9..=11).contains(&at_rest),
            "type {tt}: {at_rest} at rest in 1 s"
        );
        assert!(
            r.sync().iter().all(|f| f.id() != 0x181),
            "type {tt} is not sent on SYNC"
        );
        // Moving: the position changes every ms, the inhibit time allows one per 10 ms.
        let t1 = r.t;
        for _ in 0..50 {
            r.rpdo(0x0F, 10_000);
            r.run(0.01);
        }
        let moving = r.count_since(t1, 0x181);
        assert!(
            (48..=52).contains(&moving),
            "type {tt}: {moving} moving in 0.5 s"
        );
        // A change the first time after the inhibit time: the statusword (halt bit 8 sets
        // target reached) goes out within 10 ms, not at the event timer.
        r.run(0.05);
        let t2 = r.t;
        r.rpdo(0x010F, 0);
        r.run(0.011);
        let sw: Vec<u16> = r
            .sent
            .iter()
            .filter(|(t, f)| *t >= t2 && f.id() == 0x181)
            .map(|(_, f)| u16::from_le_bytes([f.data()[0], f.data()[1]]))
            .collect();
        assert!(sw.iter().any(|s| s & 0x0400 != 0), "type {tt}: {sw:04X?}");
    }
}

#[test]
fn tpdo_type_0_sends_on_sync_after_a_change_only() {
    let mut r = Rig::booted();
    set_tpdo1_type(&mut r, 0, 0, 0);
    r.nmt(1);
    assert!(
        r.sync().iter().any(|f| f.id() == 0x181),
        "first SYNC: new data"
    );
    assert!(r.sync().iter().all(|f| f.id() != 0x181), "unchanged");
    r.write(0x6060, 0, SdoData::from_i8(3)).unwrap();
    r.rpdo(0x06, 0); // statusword changes: ready to switch on
    assert!(r.sync().iter().any(|f| f.id() == 0x181), "changed");
}

#[test]
fn without_0x1016_a_silent_master_changes_nothing() {
    let mut r = Rig::booted();
    r.enable(5000);
    let t0 = r.t;
    r.master_for(0.2, 5000);
    r.run(1.0);
    assert!(r.emcys_since(t0).is_empty());
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
}

fn configure_consumer(r: &mut Rig, time_ms: u16) {
    let v = (u32::from(MASTER) << 16) | u32::from(time_ms);
    r.write(0x1016, 1, SdoData::from_u32(v)).unwrap();
}

#[test]
fn consumer_heartbeat_starts_at_the_first_heartbeat() {
    let mut r = Rig::booted();
    configure_consumer(&mut r, 100);
    r.enable(5000);
    r.run(1.0);
    assert!(
        r.emcys_since(0.0).is_empty(),
        "not watching before a heartbeat"
    );
    r.master_heartbeat();
    r.run(0.099);
    assert!(r.emcys_since(0.0).is_empty());
    r.run(0.01);
    assert_eq!(r.emcys_since(0.0)[0].1, 0x8130);
}

#[test]
fn consumer_heartbeat_loss_with_0x6007_3_quick_stops_on_the_0x6085_ramp_and_recovers() {
    let mut r = Rig::booted();
    configure_consumer(&mut r, 100);
    r.write(0x6007, 0, SdoData::from_i16(3)).unwrap();
    r.write(0x6085, 0, SdoData::from_u32(100_000)).unwrap();
    r.enable(20_000);
    r.master_for(0.5, 20_000);
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
    let last_beat = r.t - 0.05; // the loop's last heartbeat was 5 steps of 10 ms ago
    // The master goes silent (no heartbeat, no SYNC, no RPDO).
    let t_silent = r.t;
    r.run(0.5);
    let emcy = r.emcys_since(t_silent);
    assert_eq!(emcy.len(), 1, "{emcy:?}");
    let (t_emcy, code, register) = emcy[0];
    assert_eq!((code, register), (0x8130, 0x11));
    assert!(
        t_emcy > last_beat + 0.1 - 1e-9 && t_emcy <= last_beat + 0.1 + 0.002,
        "EMCY at {t_emcy}, last heartbeat {last_beat}"
    );
    assert_eq!(r.d.power_state(), PowerState::QuickStopActive);
    // The ramp: 20000 at 100000/s takes 0.2 s; then the statusword says target reached.
    let (onset, v0, _) = *r
        .trace
        .iter()
        .find(|(_, _, p)| *p == PowerState::QuickStopActive)
        .unwrap();
    assert!(v0 >= 19_800, "full speed when the quick stop starts: {v0}");
    assert!((onset - t_emcy).abs() < 0.0015);
    let v_at = |t: f64| r.trace.iter().find(|s| s.0 >= t - 1e-9).unwrap().1;
    let half = v_at(onset + 0.1);
    assert!(
        (9_000..=11_000).contains(&half),
        "halfway down the ramp: {half}"
    );
    let rest = r.trace.iter().find(|s| s.0 > onset && s.1 == 0).unwrap().0;
    assert!(
        (rest - onset - 0.2).abs() < 0.003,
        "at rest {} s after",
        rest - onset
    );
    assert!(r.d.motor(r.t).quick_stop);
    assert_eq!(r.d.motor(r.t).target_velocity, 0);
    assert_eq!(r.d.statusword() & 0x046F, 0x0407);
    // Recovery: the master beats again (EMCY error reset), enables: running.
    let t_back = r.t;
    r.master_heartbeat();
    let emcy = r.emcys_since(t_back);
    assert_eq!(
        emcy.iter().map(|e| (e.1, e.2)).collect::<Vec<_>>(),
        [(0, 0)]
    );
    r.master_for(0.3, 20_000);
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
    assert_eq!(r.d.motor(r.t).target_velocity, 20_000);
}

#[test]
fn consumer_heartbeat_loss_with_the_default_0x6007_faults_and_a_fault_reset_recovers() {
    let mut r = Rig::booted();
    configure_consumer(&mut r, 100);
    r.enable(5000);
    r.master_for(0.3, 5000);
    let t0 = r.t;
    r.run(0.3);
    assert_eq!(r.d.power_state(), PowerState::Fault);
    assert_eq!(
        r.emcys_since(t0)
            .iter()
            .map(|e| (e.1, e.2))
            .collect::<Vec<_>>(),
        [(0x8130, 0x11)]
    );
    assert_eq!(r.read(0x1001, 0), Ok(0x11));
    assert!(!r.d.motor(r.t).enabled);
    // The master is back: heartbeat, fault reset, the enable sequence.
    r.master_heartbeat();
    r.rpdo(0x80, 0);
    assert_eq!(r.d.power_state(), PowerState::SwitchOnDisabled);
    r.run(0.002);
    assert_eq!(r.emcys_since(t0).last().map(|e| (e.1, e.2)), Some((0, 0)));
    for cw in [0x06, 0x07, 0x0F] {
        r.rpdo(cw, 0);
    }
    r.master_for(0.3, 5000);
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
}

#[test]
fn abort_connection_option_2_disables_voltage_and_0_only_reports() {
    for (option, after) in [
        (2i16, PowerState::SwitchOnDisabled),
        (0, PowerState::OperationEnabled),
    ] {
        let mut r = Rig::booted();
        configure_consumer(&mut r, 100);
        r.write(0x6007, 0, SdoData::from_i16(option)).unwrap();
        r.enable(5000);
        r.master_for(0.2, 5000);
        let t0 = r.t;
        r.run(0.3);
        assert_eq!(r.d.power_state(), after, "0x6007 = {option}");
        assert_eq!(r.emcys_since(t0).len(), 1, "0x6007 = {option}");
    }
}

#[test]
fn consumer_and_option_writes_are_checked() {
    let mut r = Rig::booted();
    configure_consumer(&mut r, 100);
    let dup = (u32::from(MASTER) << 16) | 200;
    assert_eq!(
        r.write(0x1016, 2, SdoData::from_u32(dup)),
        Err(AbortCode::PARAMETER_INCOMPATIBLE)
    );
    assert_eq!(
        r.write(0x1016, 2, SdoData::from_u32(0x0080_0064)),
        Err(AbortCode::VALUE_RANGE)
    );
    assert_eq!(
        r.write(0x1016, 5, SdoData::from_u32(1)),
        Err(AbortCode::NO_SUBINDEX)
    );
    assert_eq!(
        r.write(0x1016, 0, SdoData::from_u8(1)),
        Err(AbortCode::READ_ONLY)
    );
    assert_eq!(
        r.write(0x6007, 0, SdoData::from_i16(4)),
        Err(AbortCode::VALUE_RANGE)
    );
    assert_eq!(
        r.write(0x6007, 0, SdoData::from_i16(-1)),
        Err(AbortCode::VALUE_RANGE)
    );
    assert_eq!(
        r.write(0x6085, 0, SdoData::from_u32(0)),
        Err(AbortCode::VALUE_RANGE)
    );
    // Time 0 disables: no monitoring.
    r.write(0x1016, 1, SdoData::from_u32(u32::from(MASTER) << 16))
        .unwrap();
    r.enable(5000);
    r.master_heartbeat();
    r.run(1.0);
    assert!(r.emcys_since(0.0).is_empty());
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
}

#[test]
fn rpdo_event_timer_is_a_deadline_emcy_0x8250_and_the_0x6007_reaction() {
    let mut r = Rig::booted();
    r.write(0x1400, 5, SdoData::from_u16(50)).unwrap();
    r.write(0x6007, 0, SdoData::from_i16(3)).unwrap();
    r.enable(5000);
    r.master_for(0.2, 5000);
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
    let t0 = r.t;
    // SYNCs go on, the RPDOs stop.
    for _ in 0..10 {
        r.sync();
        r.run(0.01);
    }
    assert_eq!(
        r.emcys_since(t0)
            .iter()
            .map(|e| (e.1, e.2))
            .collect::<Vec<_>>(),
        [(0x8250, 0x11)]
    );
    assert_eq!(r.d.power_state(), PowerState::QuickStopActive);
    // RPDOs again: the error is over, enable runs.
    let t1 = r.t;
    r.master_for(0.1, 5000);
    assert_eq!(
        r.emcys_since(t1).iter().map(|e| e.1).collect::<Vec<_>>(),
        [0]
    );
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
}

#[test]
fn reset_communication_clears_the_consumer_configuration() {
    let mut r = Rig::booted();
    configure_consumer(&mut r, 100);
    r.write(0x1400, 5, SdoData::from_u16(50)).unwrap();
    r.nmt(0x82);
    assert_eq!(r.read(0x1016, 1), Ok(0));
    assert_eq!(r.read(0x1400, 5), Ok(0));
    assert_eq!(r.read(0x6007, 0), Ok(1));
}

/// Profile velocity (issue 15): the demand ramps toward the target at 0x6083 while its
/// magnitude grows and at 0x6084 while it shrinks (through zero: down at 0x6084, up at
/// 0x6083); a target 0 brakes in v^2 / (2 x 0x6084); a quick stop ramps as 0x605A says
/// (5: at 0x6084 and stays in Quick Stop Active, 2: at 0x6085 then Switch On Disabled).
/// With the ramps ignored (the target handed to the motor) every step of this fails.
#[test]
fn the_velocity_ramps_at_0x6083_and_0x6084_and_a_quick_stop_as_0x605a_says() {
    let mut r = Rig::booted();
    assert_eq!(r.read(0x6083, 0), Ok(400_000), "the default (an EEPROM's)");
    r.write(0x6083, 0, SdoData::from_u32(100_000)).unwrap();
    r.write(0x6084, 0, SdoData::from_u32(50_000)).unwrap();
    assert_eq!(
        r.write(0x6084, 0, SdoData::from_u32(0)),
        Err(AbortCode::VALUE_RANGE)
    );
    assert_eq!(
        r.write(0x605A, 0, SdoData::from_i16(3)),
        Err(AbortCode::VALUE_RANGE),
        "current limit: not supported"
    );
    r.enable(0);
    let v_at = |r: &Rig, t: f64| r.trace.iter().find(|s| s.0 >= t - 1e-9).unwrap().1;
    let near = |got: i32, want: i32| (got - want).abs() <= 200;
    // Up: 0 -> 20000 at 100000/s: 0.2 s.
    let t0 = r.t;
    r.master_for(0.3, 20_000);
    let (up_half, up_end) = (v_at(&r, t0 + 0.1), v_at(&r, t0 + 0.2));
    assert!(
        near(up_half, 10_000) && near(up_end, 20_000),
        "{up_half} {up_end}"
    );
    assert_eq!(r.d.target_velocity(r.t), 20_000);
    // Through zero: 20000 -> 0 at 50000/s (0.4 s), then 0 -> -10000 at 100000/s (0.1 s).
    let t1 = r.t;
    r.master_for(0.6, -10_000);
    let (a, b, c) = (v_at(&r, t1 + 0.2), v_at(&r, t1 + 0.4), v_at(&r, t1 + 0.5));
    assert!(
        near(a, 10_000) && near(b, 0) && near(c, -10_000),
        "{a} {b} {c}"
    );
    // A target 0 from 20000: at rest after 0.4 s, 20000^2 / (2 x 50000) = 4000 counts on.
    r.master_for(0.5, 20_000);
    assert_eq!(r.trace.last().unwrap().1, 20_000);
    let (t2, x2) = (r.t, r.position);
    r.master_for(0.6, 0);
    let rest = r.trace.iter().find(|s| s.0 > t2 && s.1 == 0).unwrap().0;
    assert!(
        (rest - t2 - 0.4).abs() < 0.012,
        "at rest {} s after",
        rest - t2
    );
    let braked = r.position - x2;
    assert!((braked - 4000.0).abs() < 250.0, "braked {braked} counts");
    // Quick stop with 0x605A = 5: the 0x6084 ramp (20000 at 50000/s: 0.4 s), stays.
    r.write(0x605A, 0, SdoData::from_i16(5)).unwrap();
    r.master_for(0.3, 20_000);
    let t3 = r.t;
    r.rpdo(0x02, 0);
    r.run(0.6);
    let rest = r.trace.iter().find(|s| s.0 > t3 && s.1 == 0).unwrap().0;
    assert!(
        (rest - t3 - 0.4).abs() < 0.01,
        "at rest {} s after",
        rest - t3
    );
    assert_eq!(r.d.power_state(), PowerState::QuickStopActive);
    // 0x605A = 2: the 0x6085 ramp (20000 at 200000/s: 0.1 s), then Switch On Disabled.
    r.write(0x605A, 0, SdoData::from_i16(2)).unwrap();
    r.write(0x6085, 0, SdoData::from_u32(200_000)).unwrap();
    r.master_for(0.5, 20_000);
    assert_eq!(r.d.power_state(), PowerState::OperationEnabled);
    let t4 = r.t;
    r.rpdo(0x02, 0);
    r.run(0.3);
    let rest = r.trace.iter().find(|s| s.0 > t4 && s.1 == 0).unwrap().0;
    assert!(
        (rest - t4 - 0.1).abs() < 0.01,
        "at rest {} s after",
        rest - t4
    );
    assert_eq!(r.d.power_state(), PowerState::SwitchOnDisabled);
}
