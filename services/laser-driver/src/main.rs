//! laser-driver: the LMS151's TCP socket and the LaserScan publisher around
//! [`agv_laser_driver::Node`], which decides everything (start-up, reconnection with
//! back-off, what is published, what is logged: see its module documentation).

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, Publisher, shutdown_requested};
use agv_ipc_types::LaserScan;
use agv_laser_driver::node::read_outcome;
use agv_laser_driver::{Effect, Event, LinkError, Node, NodeConfig, SinkError};
use clap::Parser;

/// The LMS151 laser scanner driver.
#[derive(Debug, Parser)]
#[command(name = "laser-driver", version, about)]
struct Args {
    /// The vehicle configuration (`[devices.laser]` is used).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
}

/// Longest a read or an idle wait takes, so that ticks and a stop request are seen promptly.
const MAX_WAIT: Duration = Duration::from_millis(50);
/// A request that cannot be written in this time (the scanner reads nothing) fails the link.
const WRITE_TIMEOUT: Duration = Duration::from_millis(500);

/// What carries out the node's effects: the socket, the publisher, the log.
struct Io<'a> {
    stream: Option<TcpStream>,
    publisher: &'a Publisher<LaserScan>,
    address: &'a str,
}

impl Io<'_> {
    fn apply(&mut self, effect: Effect<'_>) -> Result<(), SinkError> {
        match effect {
            Effect::Send(bytes) => match &mut self.stream {
                Some(s) => s.write_all(bytes).map_err(SinkError::Write),
                None => Err(SinkError::Write(ErrorKind::NotConnected.into())),
            },
            Effect::Publish(scan) => self
                .publisher
                .publish(scan)
                .map(drop)
                .map_err(SinkError::Publish),
            Effect::Close => {
                self.stream = None;
                Ok(())
            }
            Effect::Log(event) => {
                event.log(self.address);
                Ok(())
            }
        }
    }
}

/// Resolves `address` and connects within `timeout_s`; reads wait at most [`MAX_WAIT`], a
/// write that cannot complete in [`WRITE_TIMEOUT`] fails the link.
fn connect(address: &str, timeout_s: f64) -> Result<(TcpStream, SocketAddr), LinkError> {
    let peer = address
        .to_socket_addrs()
        .map_err(LinkError::Resolve)?
        .next()
        .ok_or(LinkError::NoAddress)?;
    let timeout = Duration::try_from_secs_f64(timeout_s).unwrap_or(Duration::from_secs(2));
    let stream = TcpStream::connect_timeout(&peer, timeout).map_err(LinkError::Connect)?;
    let _ = stream.set_nodelay(true);
    stream
        .set_read_timeout(Some(MAX_WAIT))
        .and_then(|()| stream.set_write_timeout(Some(WRITE_TIMEOUT)))
        .map_err(LinkError::Setup)?;
    Ok((stream, peer))
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("laser-driver");
    let config = match agv_runtime::load_config(&args.config, "laser-driver") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let laser = &config.devices.laser;
    let bus = Bus::open("laser-driver");
    let publisher = match bus.as_ref().map_err(Clone::clone).and_then(Bus::publisher) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("laser-driver: {e}");
            return ExitCode::from(1);
        }
    };
    let mut node = Node::new(NodeConfig::from_config(laser), monotonic_ns());
    Event::Started(*node.config()).log(&laser.address);
    let mut io = Io {
        stream: None,
        publisher: &publisher,
        address: &laser.address,
    };
    let mut buf = vec![0u8; 64 * 1024];
    while !shutdown_requested() {
        let Some(stream) = io.stream.as_mut() else {
            match node.connect_in_s(monotonic_ns()) {
                Some(wait) if wait > 0.0 => {
                    let wait = Duration::try_from_secs_f64(wait).unwrap_or(MAX_WAIT);
                    agv_runtime::sleep_unless(wait.min(MAX_WAIT), shutdown_requested);
                }
                _ => match connect(&laser.address, laser.connect_timeout_s) {
                    Ok((stream, peer)) => {
                        io.stream = Some(stream);
                        node.on_connected(monotonic_ns(), peer, &mut |e| io.apply(e));
                    }
                    Err(e) => node.on_connect_failed(monotonic_ns(), e, &mut |e| io.apply(e)),
                },
            }
            node.on_tick(monotonic_ns(), &mut |e| io.apply(e));
            continue;
        };
        let read = read_outcome(stream.read(&mut buf));
        let now = monotonic_ns();
        match read {
            Ok(0) => {}
            Ok(n) => node.on_bytes(now, buf.get(..n).unwrap_or(&[]), &mut |e| io.apply(e)),
            Err(e) => node.on_link_failed(now, e, &mut |e| io.apply(e)),
        }
        node.on_tick(monotonic_ns(), &mut |e| io.apply(e));
    }
    node.on_shutdown(&mut |e| io.apply(e));
    ExitCode::SUCCESS
}
