//! The live view's listening socket: the thin transport around [`crate::subprotocol`].
//!
//! The `foxglove` crate's server listens on a loopback port of its own; this front listens on
//! `live_view.address`, reads each client's HTTP upgrade request, passes it to the server
//! (renamed when the client offers only `foxglove.websocket.v1`), gives the server's reply
//! back (renamed the same way), then copies both directions until either side closes. A
//! connection whose head cannot be read is closed and logged with the client's address; it
//! never reaches the server.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tracing::{debug, warn};

use crate::subprotocol::{HeadError, MAX_HEAD, head_len, rewrite_request, rewrite_response};

/// The front's counters (read by the summary log line).
#[derive(Debug, Default)]
pub struct FrontStats {
    /// Connections accepted.
    pub accepted: AtomicU64,
    /// Of those, clients that offered only `foxglove.websocket.v1`.
    pub legacy: AtomicU64,
    /// Connections closed because a head could not be read or the server not reached.
    pub failed: AtomicU64,
}

/// Reads one HTTP head from `s`: the head, and whatever came after it in the same reads.
async fn read_head<S: AsyncRead + Unpin>(s: &mut S) -> Result<(Vec<u8>, Vec<u8>), FrontError> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(n) = head_len(&buf) {
            let rest = buf.split_off(n);
            return Ok((buf, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(FrontError::Head(HeadError::TooLong));
        }
        let n = s.read(&mut chunk).await.map_err(FrontError::Io)?;
        if n == 0 {
            return Err(FrontError::Head(HeadError::Truncated(buf.len())));
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// Why one connection ended in error.
#[derive(Debug)]
pub enum FrontError {
    /// A head could not be read.
    Head(HeadError),
    /// The socket failed.
    Io(std::io::Error),
    /// The server's own socket could not be reached.
    Upstream(SocketAddr, std::io::Error),
}

impl std::fmt::Display for FrontError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FrontError::Head(e) => write!(f, "{e}"),
            FrontError::Io(e) => write!(f, "{e}"),
            FrontError::Upstream(a, e) => write!(f, "cannot reach the server at {a}: {e}"),
        }
    }
}

impl std::error::Error for FrontError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FrontError::Head(e) => Some(e),
            FrontError::Io(e) | FrontError::Upstream(_, e) => Some(e),
        }
    }
}

/// One client: the two heads, then the bytes both ways.
async fn connection(
    mut client: TcpStream,
    upstream: SocketAddr,
    stats: &FrontStats,
) -> Result<(), FrontError> {
    let (head, rest) = read_head(&mut client).await?;
    let req = rewrite_request(&head).map_err(FrontError::Head)?;
    if req.legacy {
        stats.legacy.fetch_add(1, Ordering::Relaxed);
    }
    let mut server = TcpStream::connect(upstream)
        .await
        .map_err(|e| FrontError::Upstream(upstream, e))?;
    // Small frames (a subscribe, a scan) go out at once.
    let _ = server.set_nodelay(true);
    server.write_all(&req.head).await.map_err(FrontError::Io)?;
    server.write_all(&rest).await.map_err(FrontError::Io)?;
    if req.legacy {
        let (head, rest) = read_head(&mut server).await?;
        let reply = rewrite_response(&head).map_err(FrontError::Head)?;
        client.write_all(&reply).await.map_err(FrontError::Io)?;
        client.write_all(&rest).await.map_err(FrontError::Io)?;
    }
    tokio::io::copy_bidirectional(&mut client, &mut server)
        .await
        .map_err(FrontError::Io)?;
    Ok(())
}

/// Why the front cannot listen.
#[derive(Debug)]
pub struct BindError {
    /// The address it tried.
    pub address: SocketAddr,
    /// Why not.
    pub source: std::io::Error,
}

impl std::fmt::Display for BindError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot listen on {}: {}", self.address, self.source)
    }
}

impl std::error::Error for BindError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// Listens on `address` (with `any_port_if_busy`, on any free port of its IP when that port
/// is taken, logged) for the server at `upstream`, serving on `runtime`; returns the address
/// served and the front's counters.
pub fn start(
    runtime: &tokio::runtime::Runtime,
    address: SocketAddr,
    any_port_if_busy: bool,
    upstream: SocketAddr,
) -> Result<(SocketAddr, Arc<FrontStats>), BindError> {
    let fail = |address, source| BindError { address, source };
    let listener = match std::net::TcpListener::bind(address) {
        Ok(l) => l,
        Err(e) if any_port_if_busy && address.port() != 0 => {
            warn!(%e, %address, "cannot listen there; taking any free port");
            let any = SocketAddr::new(address.ip(), 0);
            std::net::TcpListener::bind(any).map_err(|e| fail(any, e))?
        }
        Err(e) => return Err(fail(address, e)),
    };
    let served = listener.local_addr().map_err(|e| fail(address, e))?;
    let listener = {
        let _in_runtime = runtime.enter();
        listener
            .set_nonblocking(true)
            .and_then(|()| TcpListener::from_std(listener))
            .map_err(|e| fail(served, e))?
    };
    let stats = Arc::new(FrontStats::default());
    runtime.spawn(serve(listener, upstream, Arc::clone(&stats)));
    Ok((served, stats))
}

/// Accepts clients on `listener` for the server at `upstream` until the runtime stops.
pub async fn serve(listener: TcpListener, upstream: SocketAddr, stats: Arc<FrontStats>) {
    loop {
        let (client, peer) = match listener.accept().await {
            Ok(c) => c,
            Err(e) => {
                // EMFILE and the like: the listener stays; the next accept may succeed.
                warn!(%e, "live view: accept failed");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                continue;
            }
        };
        stats.accepted.fetch_add(1, Ordering::Relaxed);
        let _ = client.set_nodelay(true);
        let stats = Arc::clone(&stats);
        tokio::spawn(async move {
            match connection(client, upstream, &stats).await {
                Ok(()) => debug!(%peer, "live view client closed"),
                // A client that goes away mid-stream is normal; a bad head is worth a line.
                Err(FrontError::Io(e)) => debug!(%peer, %e, "live view client ended"),
                Err(e) => {
                    stats.failed.fetch_add(1, Ordering::Relaxed);
                    warn!(%peer, %e, "live view: closed the connection");
                }
            }
        });
    }
}
