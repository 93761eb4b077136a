//! The process's endpoints: its six shared-memory topics ([`Ports`]) and the CAN interface,
//! opened with retries while it is not up yet ([`open_transport`]).

use std::time::Duration;

use agv_can::CanTransport;
use agv_ipc::{Bus, IpcError, Publisher, Subscriber};
use agv_ipc_types::{
    DriveStatus, LaserScan, SafetyField, WheelCommand, WheelOdometry, bench::CommandReceipt,
};
use agv_runtime::Backoff;
use tracing::error;

/// The topics of the loop, on the process's own bus (kept open as long as they are).
#[derive(Debug)]
pub struct Ports {
    /// `wheel_odometry`, one sample per SYNC.
    pub odom: Publisher<WheelOdometry>,
    /// `drive_status`, every tick.
    pub status: Publisher<DriveStatus>,
    /// `wheel_command`, from the controller.
    pub commands: Subscriber<WheelCommand>,
    /// `command_receipt`, one per command taken (the benchmark's end-to-end latency).
    pub receipts: Publisher<CommandReceipt>,
    /// `laser_scan`, judged by the protective field.
    pub scans: Subscriber<LaserScan>,
    /// `safety_field`, after every scan and every change.
    pub field: Publisher<SafetyField>,
    _bus: Bus,
}

/// Why the topics could not be opened.
#[derive(Debug, Clone)]
pub enum PortsError {
    /// The process's bus (its iceoryx2 node) could not be opened.
    Bus(IpcError),
    /// A topic could not be opened.
    Topic(IpcError),
}

impl std::fmt::Display for PortsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Bus(e) => write!(f, "{e}"),
            Self::Topic(e) => write!(f, "cannot open the topics: {e}"),
        }
    }
}

impl std::error::Error for PortsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Bus(e) | Self::Topic(e) => Some(e),
        }
    }
}

impl Ports {
    /// Opens the bus of the process `name` and the six topics on it.
    pub fn open(name: &str) -> Result<Self, PortsError> {
        let bus = Bus::open(name).map_err(PortsError::Bus)?;
        let open = |bus: &Bus| -> Result<_, IpcError> {
            Ok((
                bus.publisher()?,
                bus.publisher()?,
                bus.subscriber()?,
                bus.publisher()?,
                bus.subscriber()?,
                bus.publisher()?,
            ))
        };
        let (odom, status, commands, receipts, scans, field) =
            open(&bus).map_err(PortsError::Topic)?;
        Ok(Self {
            odom,
            status,
            commands,
            receipts,
            scans,
            field,
            _bus: bus,
        })
    }
}

/// Opens the CAN interface `interface`; while it is not up (the vehicle is still booting),
/// logs why and retries after a back-off of 0.5 s doubling up to 5 s. `None` if `stop` said
/// so meanwhile (a stop request during the wait).
pub fn open_transport(interface: &str, stop: impl Fn() -> bool) -> Option<Box<dyn CanTransport>> {
    let mut backoff = Backoff::new(0.5, 5.0);
    loop {
        match agv_can::open(interface) {
            Ok(t) => return Some(t),
            Err(e) => {
                let d = backoff.next_delay_s();
                error!(%e, retry_in_s = d, "CAN interface unavailable");
                if agv_runtime::sleep_unless(Duration::from_secs_f64(d), &stop) {
                    return None;
                }
            }
        }
    }
}
