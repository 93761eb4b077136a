//! The Foxglove side of the `live-view` process: the `foxglove` crate's WebSocket server on
//! a loopback port of its own, its tasks on one tokio worker thread (the vehicle's cores
//! stay the control loop's), the [`front`] on the configured address that
//! clients reach it through, and the advertised [`channels`] as the
//! [`Sink`] the [`Converter`](crate::Converter) writes to.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use foxglove::{
    ChannelBuilder, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

use crate::front::{self, FrontStats};
use crate::{Sink, channels};

/// Why the server cannot start.
#[derive(Debug)]
pub enum ServeError {
    /// The tokio runtime of the server's tasks.
    Runtime(std::io::Error),
    /// The WebSocket server on 127.0.0.1.
    Server(foxglove::FoxgloveError),
    /// The front on the configured address (`live_view.address`).
    Front(front::BindError),
    /// A channel could not be advertised.
    Channel {
        /// Its topic.
        topic: &'static str,
        /// Why.
        source: foxglove::FoxgloveError,
    },
}

impl std::fmt::Display for ServeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Runtime(e) => write!(f, "cannot start the server's runtime: {e}"),
            Self::Server(e) => {
                write!(f, "cannot start the WebSocket server on 127.0.0.1: {e}")
            }
            Self::Front(e) => write!(f, "{e} (live_view.address)"),
            Self::Channel { topic, source } => write!(f, "cannot advertise {topic}: {source}"),
        }
    }
}

impl std::error::Error for ServeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Runtime(e) => Some(e),
            Self::Server(e) | Self::Channel { source: e, .. } => Some(e),
            Self::Front(e) => Some(e),
        }
    }
}

/// The running server: stop it with [`Server::stop`].
pub struct Server {
    channels: Vec<Arc<RawChannel>>,
    front: Arc<FrontStats>,
    served: SocketAddr,
    handle: WebSocketServerHandle,
    /// The server's and the front's tasks run on it (dropped last).
    _runtime: tokio::runtime::Runtime,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server")
            .field("served", &self.served)
            .field("channels", &self.channels.len())
            .finish()
    }
}

impl Server {
    /// Starts the server and the front on `address` (with `any_port_if_busy`, any free port
    /// of its IP when that port is taken) and advertises the channels.
    pub fn start(address: SocketAddr, any_port_if_busy: bool) -> Result<Self, ServeError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-view-ws")
            .enable_all()
            .build()
            .map_err(ServeError::Runtime)?;
        // The server on a loopback port of its own; clients reach it through the front on
        // `address`, which accepts both names of the protocol (crate::subprotocol).
        let handle = WebSocketServer::new()
            .name(concat!("agv live-view ", env!("CARGO_PKG_VERSION")))
            .bind("127.0.0.1", 0)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(ServeError::Server)?;
        let upstream = SocketAddr::from(([127, 0, 0, 1], handle.port()));
        let (served, front) = front::start(&runtime, address, any_port_if_busy, upstream)
            .map_err(ServeError::Front)?;
        let mut server = Server {
            channels: Vec::new(),
            front,
            served,
            handle,
            _runtime: runtime,
        };
        for c in channels() {
            let ch = ChannelBuilder::new(c.topic)
                .message_encoding("json")
                .schema(Schema::new(c.schema_name, "jsonschema", c.schema))
                .build_raw()
                .map_err(|source| ServeError::Channel {
                    topic: c.topic,
                    source,
                })?;
            server.channels.push(ch);
        }
        Ok(server)
    }

    /// The address clients connect to.
    pub fn served(&self) -> SocketAddr {
        self.served
    }

    /// The channels advertised.
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// The clients connected now.
    pub fn client_count(&self) -> usize {
        self.handle.client_count()
    }

    /// Connections accepted, of them legacy clients (`foxglove.websocket.v1` only), and
    /// connections refused, so far.
    pub fn connections(&self) -> (u64, u64, u64) {
        let f = &self.front;
        (
            f.accepted.load(Ordering::Relaxed),
            f.legacy.load(Ordering::Relaxed),
            f.failed.load(Ordering::Relaxed),
        )
    }

    /// Stops the server (the runtime's tasks end when it is dropped).
    pub fn stop(self) {
        drop(self.handle.stop());
    }
}

impl Sink for Server {
    fn wants(&self, channel: usize) -> bool {
        self.channels.get(channel).is_some_and(|c| c.has_sinks())
    }
    fn log(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
        if let Some(c) = self.channels.get(channel) {
            c.log_with_meta(data, PartialMetadata::with_log_time(log_time_ns));
        }
    }
}
