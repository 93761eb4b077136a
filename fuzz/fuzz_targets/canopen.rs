//! Fuzz target for agv-canopen: every parser, the SDO client / sequence, the PDO codec, the
//! CiA 402 master, the heartbeat monitor and the encoder conversions, on frames built from
//! the fuzz input. Nothing may panic; accepted frames must round-trip.
//!
//! Input: records of 11 bytes, `[id lo, id hi, len, data0..data7]`. The raw id and len go
//! through the validating constructors first (so out-of-range values hit the error paths),
//! then, masked into range, drive everything else. The data bytes also serve as statusword,
//! encoder count, times and configuration values.
//!
//! Run: `cd fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz run canopen -- -max_total_time=60`

#![no_main]

use agv_canopen::cia402::{DriveMaster, DriveMasterConfig, DriveTarget, QuickStopExit};
use agv_canopen::drive::{DriveConfig, DriveFeedback};
use agv_canopen::encoder::{Unwrapper, VelocityUnit, WheelScale};
use agv_canopen::nmt::HeartbeatMonitor;
use agv_canopen::pdo::{PdoDirection, PdoEntry, PdoMapping};
use agv_canopen::sdo::{SdoClient, SdoData, SdoRequest, SdoSequence};
use agv_canopen::{
    CobKind, Emergency, Frame, Heartbeat, Message, NmtCommand, NodeId, SdoResponse, Sync,
};
use libfuzzer_sys::fuzz_target;

fn f64_from(bytes: [u8; 8]) -> f64 {
    f64::from_le_bytes(bytes)
}

fuzz_target!(|input: &[u8]| {
    let Ok(node) = NodeId::new(1) else { return };
    let cfg = DriveConfig::new(node);
    let Ok(startup) = cfg.startup_requests() else {
        return;
    };
    let mut seq = SdoSequence::new(startup, 0.5);
    let mut client = SdoClient::new(0.5);
    let mut master = DriveMaster::new(node, DriveMasterConfig::default());
    let mut master_direct = DriveMaster::new(
        node,
        DriveMasterConfig {
            quick_stop_exit: QuickStopExit::EnableOperation,
            ..DriveMasterConfig::default()
        },
    );
    let Ok(mut monitor) = HeartbeatMonitor::new(cfg.heartbeat_period_s()) else {
        return;
    };
    let mut unwrapper = Unwrapper::new();
    let Ok(scale) = WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond) else {
        return;
    };
    let mut feedback = DriveFeedback::default();
    let mut now_s = 0.0f64;

    for rec in input.chunks(11) {
        let mut r = [0u8; 11];
        for (d, s) in r.iter_mut().zip(rec) {
            *d = *s;
        }
        let [id0, id1, len, d0, d1, d2, d3, d4, d5, d6, d7] = r;
        let data = [d0, d1, d2, d3, d4, d5, d6, d7];
        let raw_id = u16::from_le_bytes([id0, id1]);

        // Validating constructors on raw values (error paths).
        let _ = Frame::from_parts(raw_id, len, data).map_err(|e| e.to_string());
        let _ = Frame::new(raw_id, rec.get(3..).unwrap_or(&[])).map_err(|e| e.to_string());
        let _ = CobKind::classify(raw_id).cob_id();
        let _ = NodeId::new(d0).map_err(|e| e.to_string());

        let Ok(frame) = Frame::from_parts(raw_id & 0x7FF, len % 9, data) else {
            continue;
        };
        let _ = frame.to_string();

        // Every parser; an accepted message must re-emit to the same message.
        match Message::parse(&frame) {
            Ok(m) => {
                let again = m.emit();
                assert_eq!(again.id(), frame.id());
                assert_eq!(Message::parse(&again), Ok(m), "{frame} -> {again}");
            }
            Err(e) => {
                let _ = e.to_string();
            }
        }
        let _ = NmtCommand::parse(&frame).map(|m| m.emit());
        let _ = Sync::parse(&frame).map(|m| m.emit());
        let _ = Emergency::parse(&frame).map(|m| m.to_string());
        let _ = SdoRequest::parse(&frame).map(|m| m.emit());
        let _ = SdoResponse::parse(&frame).map(|m| m.emit());
        let _ = SdoData::new(frame.data()).map(|d| (d.to_i32(), d.to_u32()));

        // Time: mostly forward in small steps; sometimes an arbitrary f64 (NaN, infinities,
        // backwards).
        if len & 0x80 != 0 {
            now_s = f64_from(data);
        } else {
            now_s += f64::from(d7) * 0.001;
        }

        // Heartbeat consumer.
        if let Ok(hb) = Heartbeat::parse(&frame) {
            let _ = monitor.on_heartbeat(now_s, hb.state);
        }
        let _ = monitor.check(now_s);
        let _ = HeartbeatMonitor::with_factor(f64_from(data), f64::from(d1))
            .map(|m| m.check(now_s))
            .map_err(|e| e.to_string());

        // SDO client and start-up sequence.
        if !client.is_busy() {
            let _ = client.start(
                now_s,
                SdoRequest::upload(node, u16::from_le_bytes([d1, d2]), d3),
            );
        }
        if let Some(Err(e)) = client.on_frame(&frame) {
            let _ = e.to_string();
            let _ = e.abort_request().map(|r| r.emit());
        }
        if let Some(e) = client.poll(now_s) {
            let _ = e.abort_request().map(|r| r.emit());
        }
        let _ = seq.poll(now_s).map_err(|e| e.to_string());
        let _ = seq.on_frame(&frame);
        if len & 0x40 != 0 {
            seq.restart();
        }

        // PDOs: the drive's feedback and command, and a mapping configured from the bytes.
        let _ = cfg
            .pdos
            .decode_feedback(&frame, &mut feedback)
            .map_err(|e| e.to_string());
        let sw = u16::from_le_bytes([d0, d1]);
        let count = i32::from_le_bytes([d4, d5, d6, d7]);
        let _ = cfg.pdos.command_frame(sw, count);
        let entries: Vec<PdoEntry> = data
            .iter()
            .take(usize::from(len % 10))
            .enumerate()
            .map(|(i, b)| PdoEntry::new(0x2000 + i as u16, 0, *b))
            .collect();
        let dir = if d0 & 1 == 0 {
            PdoDirection::Receive
        } else {
            PdoDirection::Transmit
        };
        match PdoMapping::new(dir, u16::from(d1) * 3, frame.id(), d2, &entries) {
            Ok(m) => {
                let values: Vec<u64> = m
                    .entries()
                    .iter()
                    .map(|e| u64::from_le_bytes(data) >> (64 - u32::from(e.bits)))
                    .collect();
                if let Ok(packed) = m.pack(&values) {
                    let back = m.unpack(&packed);
                    assert_eq!(back.map(|v| v.as_slice().to_vec()), Ok(values));
                }
                let _ = m.unpack(&frame);
                let _ = m.configuration_requests(node).len();
            }
            Err(e) => {
                let _ = e.to_string();
            }
        }

        // CiA 402 master on the statusword in the data.
        let target = [
            DriveTarget::Operational,
            DriveTarget::Stopped,
            DriveTarget::QuickStop,
        ][usize::from(d2 % 3)];
        master.set_target(target);
        master.set_halt(d3 & 1 != 0);
        let _ = master.next_controlword(now_s, sw);
        if let Some(t) = master.stuck() {
            let _ = t.to_string();
        }
        master_direct.set_target(target);
        let _ = master_direct.next_controlword(now_s, sw);
        if len & 0x20 != 0 {
            master.reset();
        }

        // Encoder and unit conversions.
        let c = unwrapper.update(count);
        let _ = scale.wheel_rad(c);
        let _ = scale.wheel_rad_s(count);
        let _ = scale.target_velocity_checked(f64_from(data));
        if let Ok(s) = WheelScale::new(
            f64::from(count),
            f64_from(data),
            VelocityUnit::UnitsPerWheelRadPerSecond(f64::from(sw)),
        ) {
            let _ = s.target_velocity(now_s);
            let _ = s.wheel_rad(c);
        }
    }
});
