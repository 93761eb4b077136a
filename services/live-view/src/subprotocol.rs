//! Both names of the Foxglove WebSocket protocol, without sockets.
//!
//! The protocol was specified as `foxglove.websocket.v1` (foxglove/ws-protocol); Foxglove's SDK,
//! whose server the live view runs (the `foxglove` crate), names the same protocol
//! `foxglove.sdk.v1` (and `foxglove.sdk.v1.1`, advertisements referencing a schema table) and
//! answers a client that offers only the old name with HTTP 400. Clients in the field still
//! offer only the old name (Lichtblick before its 2025 releases, Foxglove Studio 1.x,
//! `@foxglove/ws-protocol` clients, roslibjs-foxglove), so the live view accepts both: its
//! listening socket is a small front ([`crate::front`]) that reads each client's HTTP upgrade
//! request, and when the client offers only `foxglove.websocket.v1` asks the server for
//! `foxglove.sdk.v1` and gives the client the name it asked for in the server's 101 reply
//! ([`rewrite_request`], [`rewrite_response`]). Everything after the two heads passes
//! through unchanged: serverInfo, advertise, subscribe and the binary message frames are the
//! same under both names (`foxglove.sdk.v1` advertisements carry inline schemas, as
//! `foxglove.websocket.v1` ones do).
//!
//! ```
//! use agv_live_view::subprotocol::{rewrite_request, rewrite_response};
//! let req = b"GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";
//! let r = rewrite_request(req).unwrap();
//! assert!(r.legacy);
//! assert!(String::from_utf8_lossy(&r.head).contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"));
//! let res = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
//! let back = rewrite_response(res).unwrap();
//! assert!(String::from_utf8_lossy(&back).contains("sec-websocket-protocol: foxglove.websocket.v1\r\n"));
//! ```

use std::fmt;

/// The protocol's original name.
pub const LEGACY: &str = "foxglove.websocket.v1";
/// The name the `foxglove` crate's server negotiates for it.
pub const CURRENT: &str = "foxglove.sdk.v1";
/// The newer variant (schema table) the server prefers when a client offers it.
pub const CURRENT_1_1: &str = "foxglove.sdk.v1.1";
/// The longest HTTP head the front reads (requests from browsers are well under 4 kB).
pub const MAX_HEAD: usize = 16 * 1024;
/// The most header lines a head may have.
const MAX_HEADERS: usize = 64;
/// The header naming the subprotocols.
const HEADER: &str = "sec-websocket-protocol";

/// Why a head could not be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeadError {
    /// Not an HTTP/1.x head: what the parser said.
    Malformed(httparse::Error),
    /// More than [`MAX_HEAD`] bytes without the blank line that ends a head.
    TooLong,
    /// The peer closed the connection before the head was complete (bytes received so far).
    Truncated(usize),
}

impl fmt::Display for HeadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeadError::Malformed(why) => write!(f, "not an HTTP/1.x head: {why}"),
            HeadError::TooLong => write!(f, "HTTP head longer than {MAX_HEAD} bytes"),
            HeadError::Truncated(n) => write!(f, "connection closed after {n} bytes of HTTP head"),
        }
    }
}

impl std::error::Error for HeadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            HeadError::Malformed(e) => Some(e),
            HeadError::TooLong | HeadError::Truncated(_) => None,
        }
    }
}

/// Length of the head at the start of `buf` (through its blank line), if `buf` holds all of it.
pub fn head_len(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// A client's upgrade request as it goes to the server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// The head to send to the server: the client's, or with `foxglove.websocket.v1`
    /// replaced by `foxglove.sdk.v1` in its `Sec-WebSocket-Protocol`.
    pub head: Vec<u8>,
    /// The client offered only the old name: the server's reply must be given it back
    /// ([`rewrite_response`]).
    pub legacy: bool,
}

/// The subprotocol tokens of every `Sec-WebSocket-Protocol` header of `headers`.
fn offered<'h>(headers: &'h [httparse::Header<'h>]) -> impl Iterator<Item = &'h str> + 'h {
    headers
        .iter()
        .filter(|h| h.name.eq_ignore_ascii_case(HEADER))
        .flat_map(|h| std::str::from_utf8(h.value).unwrap_or_default().split(','))
        .map(str::trim)
}

/// Reads a client's upgrade request head and decides what goes to the server.
///
/// A client offering `foxglove.sdk.v1` or `foxglove.sdk.v1.1` (with or without the old name)
/// gets the server's own choice: the head passes unchanged. A client offering
/// `foxglove.websocket.v1` and neither current name has that token replaced by
/// `foxglove.sdk.v1`. Any other request passes unchanged: the server answers it (HTTP 400 for
/// a request without one of its subprotocols).
pub fn rewrite_request(head: &[u8]) -> Result<Request, HeadError> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut req = httparse::Request::new(&mut headers);
    match req.parse(head) {
        Ok(httparse::Status::Complete(_)) => {}
        Ok(httparse::Status::Partial) => return Err(HeadError::Truncated(head.len())),
        Err(e) => return Err(HeadError::Malformed(e)),
    }
    let current = offered(req.headers).any(|t| t == CURRENT || t == CURRENT_1_1);
    let legacy = !current && offered(req.headers).any(|t| t == LEGACY);
    if !legacy {
        return Ok(Request {
            head: head.to_vec(),
            legacy: false,
        });
    }
    let mut out = Vec::with_capacity(head.len() + 8);
    out.extend_from_slice(req.method.unwrap_or("GET").as_bytes());
    out.push(b' ');
    out.extend_from_slice(req.path.unwrap_or("/").as_bytes());
    out.extend_from_slice(format!(" HTTP/1.{}\r\n", req.version.unwrap_or(1)).as_bytes());
    for h in req.headers.iter() {
        out.extend_from_slice(h.name.as_bytes());
        out.extend_from_slice(b": ");
        if h.name.eq_ignore_ascii_case(HEADER) {
            let value = std::str::from_utf8(h.value).unwrap_or_default();
            let tokens: Vec<&str> = value
                .split(',')
                .map(str::trim)
                .map(|t| if t == LEGACY { CURRENT } else { t })
                .collect();
            out.extend_from_slice(tokens.join(", ").as_bytes());
        } else {
            out.extend_from_slice(h.value);
        }
        out.extend_from_slice(b"\r\n");
    }
    out.extend_from_slice(b"\r\n");
    Ok(Request { head: out, legacy })
}

/// The server's reply head as it goes to a client that offered only `foxglove.websocket.v1`:
/// a `101` whose `Sec-WebSocket-Protocol` is `foxglove.sdk.v1` names `foxglove.websocket.v1`
/// instead; any other reply (a refusal) passes unchanged.
pub fn rewrite_response(head: &[u8]) -> Result<Vec<u8>, HeadError> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut res = httparse::Response::new(&mut headers);
    match res.parse(head) {
        Ok(httparse::Status::Complete(_)) => {}
        Ok(httparse::Status::Partial) => return Err(HeadError::Truncated(head.len())),
        Err(e) => return Err(HeadError::Malformed(e)),
    }
    let ours = res.code == Some(101)
        && res
            .headers
            .iter()
            .any(|h| h.name.eq_ignore_ascii_case(HEADER) && h.value == CURRENT.as_bytes());
    if !ours {
        return Ok(head.to_vec());
    }
    let mut out = Vec::with_capacity(head.len() + 8);
    out.extend_from_slice(
        format!(
            "HTTP/1.{} 101 {}\r\n",
            res.version.unwrap_or(1),
            res.reason.unwrap_or("Switching Protocols")
        )
        .as_bytes(),
    );
    for h in res.headers.iter() {
        out.extend_from_slice(h.name.as_bytes());
        out.extend_from_slice(b": ");
        if h.name.eq_ignore_ascii_case(HEADER) {
            out.extend_from_slice(LEGACY.as_bytes());
        } else {
            out.extend_from_slice(h.value);
        }
        out.extend_from_slice(b"\r\n");
    }
    out.extend_from_slice(b"\r\n");
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(protocols: &str) -> Vec<u8> {
        format!(
            "GET /ws?x=1 HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {protocols}\r\n\r\n"
        )
        .into_bytes()
    }

    #[test]
    fn only_the_old_name_is_asked_for_under_the_new_one() {
        let r = rewrite_request(&request("foxglove.websocket.v1")).unwrap();
        assert!(r.legacy);
        let text = String::from_utf8(r.head).unwrap();
        assert_eq!(
            text,
            String::from_utf8(request("foxglove.sdk.v1")).unwrap(),
            "everything but the token kept, in order"
        );
    }

    #[test]
    fn a_client_offering_a_current_name_gets_the_servers_choice() {
        for p in [
            "foxglove.sdk.v1",
            "foxglove.sdk.v1.1",
            "foxglove.websocket.v1, foxglove.sdk.v1",
            "foxglove.sdk.v1.1,foxglove.websocket.v1",
        ] {
            let head = request(p);
            let r = rewrite_request(&head).unwrap();
            assert!(!r.legacy, "{p}");
            assert_eq!(r.head, head, "{p}");
        }
    }

    #[test]
    fn other_tokens_are_kept_beside_the_renamed_one() {
        let r = rewrite_request(&request("x.other, foxglove.websocket.v1")).unwrap();
        assert!(r.legacy);
        assert!(
            String::from_utf8(r.head)
                .unwrap()
                .contains("Sec-WebSocket-Protocol: x.other, foxglove.sdk.v1\r\n")
        );
    }

    #[test]
    fn a_request_without_a_foxglove_name_is_left_to_the_server() {
        for head in [
            request("unknown"),
            b"GET / HTTP/1.1\r\nHost: x\r\n\r\n".to_vec(),
        ] {
            let r = rewrite_request(&head).unwrap();
            assert!(!r.legacy);
            assert_eq!(r.head, head);
        }
    }

    #[test]
    fn the_servers_101_names_the_old_protocol_and_a_refusal_passes() {
        let ok =
            b"HTTP/1.1 101 Switching Protocols\r\nconnection: Upgrade\r\nupgrade: websocket\r\n\
                   sec-websocket-accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n\
                   sec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        let out = String::from_utf8(rewrite_response(ok).unwrap()).unwrap();
        assert_eq!(
            out,
            String::from_utf8(ok.to_vec())
                .unwrap()
                .replace("foxglove.sdk.v1", "foxglove.websocket.v1")
        );
        let refused = b"HTTP/1.1 400 Bad Request\r\ncontent-length: 3\r\n\r\n";
        assert_eq!(rewrite_response(refused).unwrap(), refused.to_vec());
        // A 101 with the schema-table variant is not the old protocol's: left alone.
        let v11 = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1.1\r\n\r\n";
        assert_eq!(rewrite_response(v11).unwrap(), v11.to_vec());
    }

    #[test]
    fn bad_heads_are_errors_not_panics() {
        assert_eq!(head_len(b"GET / HTTP/1.1\r\n\r\nrest"), Some(18));
        assert_eq!(head_len(b"GET / HTTP/1.1\r\n"), None);
        assert!(matches!(
            rewrite_request(b"\x00\x01\x02 garbage\r\n\r\n"),
            Err(HeadError::Malformed(_))
        ));
        assert!(matches!(
            rewrite_request(b"GET / HTTP/1.1\r\nHost: x\r\n"),
            Err(HeadError::Truncated(_))
        ));
        assert!(matches!(
            rewrite_response(b"HTTP/9 xx\r\n\r\n"),
            Err(HeadError::Malformed(_))
        ));
        let many: String = (0..100).map(|i| format!("X-{i}: y\r\n")).collect();
        let head = format!("GET / HTTP/1.1\r\n{many}\r\n");
        assert!(matches!(
            rewrite_request(head.as_bytes()),
            Err(HeadError::Malformed(_))
        ));
    }
}
