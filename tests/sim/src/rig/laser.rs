//! The LMS151 on a TCP port: one client at a time ([`laser_server`]), each served with
//! ray-cast scans of the world at the pose of the physics' snapshot until it leaves or a
//! scanner-drop fault closes its connection.

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::Mutex;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use agv_cola::{Deframer, Dialect, Telegram};
use agv_devices::lms151::{Lms151, Lms151Config};
use agv_ipc::shutdown_requested;
use tracing::info;

use super::faults::RigFaults;
use super::physics::Snapshot;
use crate::{Lidar, Scan, World};

/// The LMS151 on one TCP port: one client at a time, as the device serves its port.
pub(crate) fn laser_server(
    listener: TcpListener,
    dialect: Dialect,
    world: &World,
    shared: &Mutex<Snapshot>,
    rig: &RigFaults,
    clock: Instant,
) {
    if listener.set_nonblocking(true).is_err() {
        return;
    }
    while !shutdown_requested() {
        match listener.accept() {
            Ok((stream, peer)) => {
                info!(%peer, ?dialect, "LMS151 client connected");
                if serve_laser(stream, dialect, world, shared, rig, clock) {
                    info!(%peer, ?dialect, "LMS151: dropped the client's connection (fault)");
                } else {
                    info!(%peer, ?dialect, "LMS151 client left");
                }
            }
            // Nothing to accept: look again in 100 ms (a client connects once).
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(100))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

/// Serves one client until it leaves (false) or a scanner-drop fault closes its
/// connection (true).
fn serve_laser(
    mut stream: TcpStream,
    dialect: Dialect,
    world: &World,
    shared: &Mutex<Snapshot>,
    rig: &RigFaults,
    clock: Instant,
) -> bool {
    if stream.set_nonblocking(false).is_err()
        || stream
            .set_read_timeout(Some(Duration::from_millis(2)))
            .is_err()
    {
        return false;
    }
    let drops = rig.scanner_drops.load(Ordering::Relaxed);
    let _ = stream.set_nodelay(true);
    // Measuring since the simulator's start, as a real LMS1xx does after power-up: a client
    // that only subscribes (`sEN LMDscandata 1`) gets scans.
    let mut device = Lms151::new(Lms151Config {
        measure_at_power_up: true,
        ..Lms151Config::default()
    });
    let mut lidar = Lidar::new(world);
    // A copy whose walkers start when the physics thread's triggers fired.
    let mut world = world.clone();
    let mut deframer = Deframer::new(dialect, agv_cola::DEFAULT_MAX_TELEGRAM);
    let mut buf = [0u8; 4096];
    let mut out = Vec::with_capacity(8192);
    let mut scan = Scan::default();
    let mut ranges: Vec<f32> = Vec::with_capacity(1081);
    let period = 1.0 / world.laser.scan_rate_hz.max(1.0);
    let mut next_scan = 0.0;
    while !shutdown_requested() {
        if rig.scanner_drops.load(Ordering::Relaxed) != drops {
            // The device closes the connection (the stream is dropped on return).
            let _ = stream.shutdown(std::net::Shutdown::Both);
            return true;
        }
        // Block in the read until a request comes or the next scan is due (never longer
        // than 50 ms, to notice a shutdown).
        let wait = if device.streaming(clock.elapsed().as_secs_f64()) {
            next_scan - clock.elapsed().as_secs_f64()
        } else {
            0.05
        };
        let wait = Duration::from_secs_f64(wait.clamp(0.0005, 0.05));
        if stream.set_read_timeout(Some(wait)).is_err() {
            return false;
        }
        match stream.read(&mut buf) {
            Ok(0) => return false,
            Ok(n) => deframer.push(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) => {}
            Err(_) => return false,
        }
        let now = clock.elapsed().as_secs_f64();
        while let Some(item) = deframer.next_telegram() {
            // A telegram that does not parse gets the device's error reply.
            let reply = match item.map(|p| Telegram::parse(dialect, p)) {
                Ok(Ok(request)) => device.handle(now, &request),
                Ok(Err(_)) => Telegram::Error(agv_cola::SopasError::UNKNOWN_COLA_COMMAND),
                Err(_) => continue,
            };
            out.clear();
            Lms151::frame(dialect, &reply, &mut out);
            if stream.write_all(&out).is_err() {
                return false;
            }
        }
        if device.streaming(now) && now >= next_scan {
            next_scan = if now - next_scan > period {
                now + period
            } else {
                next_scan + period
            };
            let (pose, starts) = shared
                .lock()
                .map(|s| (s.pose_at(now), s.walker_starts))
                .unwrap_or((world.start, [None; crate::walker::MAX_WALKERS]));
            for (w, start) in world.walkers.iter_mut().zip(starts) {
                w.triggered_at = start;
            }
            // The walkers where they are at the scan's time (the simulator's clock).
            lidar.scan_at_into(&world, now, pose, &mut scan);
            ranges.clear();
            ranges.extend(scan.ranges.iter().map(|&r| r as f32));
            let telegram = device.scan(now, &ranges, &scan.intensities);
            out.clear();
            Lms151::frame(dialect, &telegram, &mut out);
            if stream.write_all(&out).is_err() {
                return false;
            }
        }
    }
    false
}
