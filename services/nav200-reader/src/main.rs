//! nav200-reader: the NAV200's serial port and the NavPose publisher around
//! [`agv_nav200_reader::Node`], which decides everything (positioning mode, the polling
//! schedule, re-opening with back-off, what is published, what is logged: see its module
//! documentation).

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::io::{ErrorKind, Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, Publisher, shutdown_requested};
use agv_ipc_types::NavPose;
use agv_nav200_reader::node::read_outcome;
use agv_nav200_reader::{Effect, Node, NodeConfig, NodeEvent, PortError, SinkError};
use clap::Parser;
use serialport::{ClearBuffer, SerialPort, TTYPort};

/// The SICK NAV200 reader.
#[derive(Debug, Parser)]
#[command(name = "nav200-reader", version, about)]
struct Args {
    /// The vehicle configuration (`[devices.nav200]` is used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
}

/// A write that cannot complete in this time fails the port.
const WRITE_TIMEOUT: Duration = Duration::from_millis(200);
/// Longest an idle wait for the next attempt to open the port takes (ticks, a stop request).
const MAX_WAIT: Duration = Duration::from_millis(50);

/// What carries out the node's effects: the port, the publisher, the log.
struct Io<'a> {
    port: Option<TTYPort>,
    publisher: &'a Publisher<NavPose>,
    path: &'a str,
}

impl Io<'_> {
    fn apply(&mut self, effect: Effect<'_>) -> Result<(), SinkError> {
        match effect {
            Effect::Send(bytes) => {
                let port = self.port.as_mut().ok_or(ErrorKind::NotConnected);
                port.map_err(std::io::Error::from)
                    .and_then(|p| {
                        p.set_timeout(WRITE_TIMEOUT)?;
                        p.write_all(bytes)
                    })
                    .map_err(SinkError::Write)
            }
            Effect::Publish(s) => self
                .publisher
                .publish(s)
                .map(drop)
                .map_err(SinkError::Publish),
            Effect::Close => {
                self.port = None;
                Ok(())
            }
            Effect::Log(event) => {
                event.log(self.path);
                Ok(())
            }
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("nav200-reader");
    let config = match agv_runtime::load_config(&args.config, "nav200-reader") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let nav = &config.devices.nav200;
    let node_config = match NodeConfig::from_config(nav) {
        Ok(c) => c,
        Err(e) => {
            let path = args.config.display();
            eprintln!("nav200-reader: configuration error: {path}: {e}");
            return ExitCode::from(agv_runtime::EXIT_BAD_CONFIG as u8);
        }
    };
    let bus = Bus::open("nav200-reader");
    let publisher = match bus.as_ref().map_err(Clone::clone).and_then(Bus::publisher) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("nav200-reader: {e}");
            return ExitCode::from(1);
        }
    };
    let line = node_config.line;
    NodeEvent::Started(node_config).log(&nav.port);
    let mut node = Node::new(node_config, monotonic_ns());
    let mut io = Io {
        port: None,
        publisher: &publisher,
        path: &nav.port,
    };
    let mut buf = [0u8; 256];
    while !shutdown_requested() {
        node.on_tick(monotonic_ns(), &mut |e| io.apply(e));
        let Some(port) = io.port.as_mut() else {
            match node.open_in_s(monotonic_ns()) {
                Some(wait) if wait > 0.0 => {
                    let wait = Duration::try_from_secs_f64(wait).unwrap_or(MAX_WAIT);
                    agv_runtime::sleep_unless(wait.min(MAX_WAIT), shutdown_requested);
                }
                _ => match line.builder(&nav.port).open_native() {
                    Ok(port) => {
                        // Whatever the line held before we opened it is not an answer to us.
                        let _ = port.clear(ClearBuffer::All);
                        io.port = Some(port);
                        node.on_opened(monotonic_ns(), &mut |e| io.apply(e));
                    }
                    Err(e) => node.on_open_failed(monotonic_ns(), e, &mut |e| io.apply(e)),
                },
            }
            continue;
        };
        let got = match port.set_timeout(node.read_wait(monotonic_ns())) {
            Ok(()) => read_outcome(port.read(&mut buf)),
            Err(e) => Err(PortError::SetTimeout(e)),
        };
        let now = monotonic_ns();
        match got {
            Ok(0) => {}
            Ok(n) => node.on_bytes(now, buf.get(..n).unwrap_or(&[]), &mut |e| io.apply(e)),
            Err(e) => node.on_port_failed(now, e, &mut |e| io.apply(e)),
        }
    }
    node.on_shutdown(&mut |e| io.apply(e));
    ExitCode::SUCCESS
}
