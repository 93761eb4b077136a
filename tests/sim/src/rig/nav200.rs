//! The NAV200 on a pseudo-terminal: the pty pair linked where the configuration says
//! ([`nav200_pty`], the link removed at the end by [`remove_link`]) and the thread that
//! answers the host ([`nav200_server`]).

use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use agv_ipc::shutdown_requested;
use tracing::{info, warn};

use super::faults::RigFaults;
use super::physics::Snapshot;
use crate::World;

/// Removes the NAV200's link if it still is a symbolic link (it points at this process's
/// pty, which is gone when the process ends).
pub(crate) fn remove_link(link: &Path) {
    if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink())
        && let Err(e) = std::fs::remove_file(link)
    {
        warn!(link = %link.display(), %e, "cannot remove the NAV200's link");
    }
}

/// Why the NAV200's pseudo-terminal could not be made.
#[derive(Debug)]
pub enum PtyError {
    /// The pty pair could not be opened.
    Open(serialport::Error),
    /// The pty has no name to link to.
    NoName,
    /// Something that is not a symbolic link is where the link goes.
    NotALink(PathBuf),
    /// The old link could not be removed, or the new one made.
    Link(std::io::Error),
}

impl std::fmt::Display for PtyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Open(e) => write!(f, "{e}"),
            Self::NoName => f.write_str("the pty has no name"),
            Self::NotALink(p) => write!(f, "{} exists and is not a symbolic link", p.display()),
            Self::Link(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PtyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Open(e) => Some(e),
            Self::Link(e) => Some(e),
            Self::NoName | Self::NotALink(_) => None,
        }
    }
}

/// A pty pair whose slave is linked at `link` (replacing an old link).
pub(crate) fn nav200_pty(
    link: &Path,
) -> Result<(serialport::TTYPort, serialport::TTYPort), PtyError> {
    use serialport::SerialPort;
    let (master, slave) = serialport::TTYPort::pair().map_err(PtyError::Open)?;
    let name = slave.name().ok_or(PtyError::NoName)?;
    if let Some(dir) = link.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::remove_file(link).map_err(PtyError::Link)?
        }
        Ok(_) => return Err(PtyError::NotALink(link.to_path_buf())),
        Err(_) => {}
    }
    std::os::unix::fs::symlink(&name, link).map_err(PtyError::Link)?;
    Ok((master, slave))
}

/// The NAV200 on its serial line: answers what the host sends with the device's replies,
/// the position measured from the true pose with the NAV200's noise, only with at least 3
/// reflectors in sight.
pub(crate) fn nav200_server(
    mut master: serialport::TTYPort,
    _slave: serialport::TTYPort,
    order: agv_nav200::ByteOrder,
    world: &World,
    shared: &Mutex<Snapshot>,
    rig: &RigFaults,
    clock: Instant,
) {
    use serialport::SerialPort;

    // The garbage of `nav200-garbage`: seeded by the world, a stream of its own.
    let mut garbage = crate::rng::Rng::stream(world.seed, "nav200-garbage");
    let mut garbage_reported = false;

    let mut device = agv_devices::nav200::Nav200Device::new(order);
    let mut sensor = crate::Nav200::new(world);
    let mut buf = [0u8; 512];
    let mut out = Vec::with_capacity(64);
    let mut next_measurement = 0.0;
    while !shutdown_requested() {
        let now = clock.elapsed().as_secs_f64();
        if now >= next_measurement {
            // The device updates its position about every 100 ms (its rotation).
            next_measurement = now + 0.1;
            let pose = shared.lock().map(|s| s.pose_at(now)).unwrap_or(world.start);
            let fix = match sensor.measure(world, pose) {
                crate::Nav200Reading::Position { pose, reflectors } => Some((
                    pose.x,
                    pose.y,
                    pose.theta,
                    100u8,
                    reflectors.len().min(255) as u8,
                )),
                crate::Nav200Reading::NoPosition { .. } => None,
            };
            device.set_pose(fix);
        }
        // Block in the read until the host asks or the next measurement is due.
        let wait = (next_measurement - clock.elapsed().as_secs_f64()).clamp(0.001, 0.1);
        let _ = master.set_timeout(Duration::from_secs_f64(wait));
        match master.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                out.clear();
                device.push(&buf[..n], &mut out);
                let garbled = rig.nav200_garbage.load(Ordering::Relaxed);
                if garbled != garbage_reported {
                    garbage_reported = garbled;
                    info!(garbage = garbled, "NAV200: answering with random bytes");
                }
                if garbled {
                    // As many random bytes as a reply has, for each request.
                    let len = out.len().max(1);
                    out.clear();
                    out.extend((0..len).map(|_| garbage.next_u64() as u8));
                }
                if !out.is_empty() && master.write_all(&out).is_err() {
                    warn!("NAV200: write to the pty failed");
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) => {}
            // No client has the slave open yet (EIO on Linux): wait for one.
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}
