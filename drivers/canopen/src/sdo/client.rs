//! The SDO client: one expedited transfer in flight, its response matched to its request,
//! its timeout. Pure: frames and times in, frames and results out.

use core::fmt;

use super::abort::AbortCode;
use super::data::SdoData;
use super::wire::{SdoError, SdoRequest, SdoRequestKind, SdoResponse, SdoResponseKind};
use crate::cob::{NodeId, SDO_RESPONSE_BASE};
use crate::frame::Frame;

/// Default SDO response timeout, seconds.
pub const DEFAULT_SDO_TIMEOUT_S: f64 = 0.5;

/// A finished transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoReply {
    /// An upload (read) returned data.
    Uploaded {
        /// The server.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Object subindex.
        subindex: u8,
        /// The value read.
        data: SdoData,
    },
    /// A download (write) was confirmed.
    Downloaded {
        /// The server.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Object subindex.
        subindex: u8,
    },
}

/// Why an SDO transfer failed (or could not start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SdoTransferError {
    /// A transfer is already in progress; one at a time per client.
    Busy {
        /// The server of the pending transfer.
        node: NodeId,
        /// Index of the pending transfer.
        index: u16,
        /// Subindex of the pending transfer.
        subindex: u8,
    },
    /// The request given to start was an abort, which has no response to wait for.
    NotATransfer {
        /// The server.
        node: NodeId,
    },
    /// The server aborted the transfer.
    Aborted {
        /// The server.
        node: NodeId,
        /// Index of the object requested.
        index: u16,
        /// Subindex of the object requested.
        subindex: u8,
        /// The server's abort code.
        code: AbortCode,
    },
    /// No response within the timeout.
    Timeout {
        /// The server.
        node: NodeId,
        /// Index of the object requested.
        index: u16,
        /// Subindex of the object requested.
        subindex: u8,
        /// Seconds waited.
        waited_s: f64,
    },
    /// The response is for another object than the one requested.
    WrongObject {
        /// The server.
        node: NodeId,
        /// Index requested.
        index: u16,
        /// Subindex requested.
        subindex: u8,
        /// Index in the response.
        got_index: u16,
        /// Subindex in the response.
        got_subindex: u8,
    },
    /// An upload reply to a download, or a download confirmation to an upload.
    WrongKind {
        /// The server.
        node: NodeId,
        /// Index requested.
        index: u16,
        /// Subindex requested.
        subindex: u8,
        /// What was expected ("upload data" / "download confirmation").
        expected: &'static str,
    },
    /// The response could not be parsed (segmented transfer, bad length, bad command).
    Malformed {
        /// Index requested.
        index: u16,
        /// Subindex requested.
        subindex: u8,
        /// The parse error.
        error: SdoError,
    },
}

impl fmt::Display for SdoTransferError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SdoTransferError::Busy {
                node,
                index,
                subindex,
            } => write!(
                f,
                "SDO client: busy with 0x{index:04X} sub {subindex} on node {node}; one transfer at a time"
            ),
            SdoTransferError::NotATransfer { node } => write!(
                f,
                "SDO client: an abort request to node {node} is sent as is, not started as a transfer"
            ),
            SdoTransferError::Aborted {
                node,
                index,
                subindex,
                code,
            } => write!(
                f,
                "SDO response from node {node}: abort {code} for 0x{index:04X} sub {subindex}"
            ),
            SdoTransferError::Timeout {
                node,
                index,
                subindex,
                waited_s,
            } => write!(
                f,
                "SDO request to node {node}: no response for 0x{index:04X} sub {subindex} within {waited_s:.3} s"
            ),
            SdoTransferError::WrongObject {
                node,
                index,
                subindex,
                got_index,
                got_subindex,
            } => write!(
                f,
                "SDO response from node {node}: for 0x{got_index:04X} sub {got_subindex}, \
                 but 0x{index:04X} sub {subindex} was requested"
            ),
            SdoTransferError::WrongKind {
                node,
                index,
                subindex,
                expected,
            } => write!(
                f,
                "SDO response from node {node}: for 0x{index:04X} sub {subindex}, expected {expected}"
            ),
            SdoTransferError::Malformed {
                index,
                subindex,
                error,
            } => write!(
                f,
                "{error} (while reading/writing 0x{index:04X} sub {subindex})"
            ),
        }
    }
}

impl core::error::Error for SdoTransferError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            SdoTransferError::Malformed { error, .. } => Some(error),
            _ => None,
        }
    }
}

impl SdoTransferError {
    /// The abort request the client should send to the server after this error, if any
    /// (CiA 301: a client that gives up on a transfer aborts it, so that the server does not
    /// wait for segments that will never come).
    pub fn abort_request(&self) -> Option<SdoRequest> {
        match *self {
            SdoTransferError::Timeout {
                node,
                index,
                subindex,
                ..
            } => Some(SdoRequest::abort(node, index, subindex, AbortCode::TIMEOUT)),
            SdoTransferError::Malformed {
                index,
                subindex,
                error: SdoError::Unsupported { node, .. } | SdoError::InvalidCommand { node, .. },
            } => Some(SdoRequest::abort(
                node,
                index,
                subindex,
                AbortCode::BAD_COMMAND,
            )),
            _ => None,
        }
    }
}

/// The transfer in flight (the sequence keeps it across a late answer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pending {
    request: SdoRequest,
    sent_s: f64,
}

/// One SDO client channel: at most one expedited transfer in flight, with a timeout.
///
/// Pure: [`SdoClient::start`] returns the frame to send, [`SdoClient::on_frame`] consumes
/// received frames, [`SdoClient::poll`] reports a timeout. A non-finite or non-positive
/// timeout makes every transfer time out at the first poll (loud, rather than waiting forever).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdoClient {
    timeout_s: f64,
    pub(super) pending: Option<Pending>,
}

impl Default for SdoClient {
    fn default() -> Self {
        Self::new(DEFAULT_SDO_TIMEOUT_S)
    }
}

impl SdoClient {
    /// A client giving up after `timeout_s` seconds without response.
    pub const fn new(timeout_s: f64) -> Self {
        SdoClient {
            timeout_s,
            pending: None,
        }
    }

    /// Starts an upload or download; returns the request frame to send.
    pub fn start(&mut self, now_s: f64, request: SdoRequest) -> Result<Frame, SdoTransferError> {
        if let Some(p) = &self.pending {
            return Err(SdoTransferError::Busy {
                node: p.request.node,
                index: p.request.index,
                subindex: p.request.subindex,
            });
        }
        if let SdoRequestKind::Abort(_) = request.kind {
            return Err(SdoTransferError::NotATransfer { node: request.node });
        }
        self.pending = Some(Pending {
            request,
            sent_s: now_s,
        });
        Ok(request.emit())
    }

    /// `true` while a transfer waits for its response.
    pub const fn is_busy(&self) -> bool {
        self.pending.is_some()
    }

    /// The request waiting for its response.
    pub fn pending(&self) -> Option<&SdoRequest> {
        self.pending.as_ref().map(|p| &p.request)
    }

    /// Gives up the pending transfer without a response (for example on NMT reset);
    /// returns the abort request to send, if a transfer was pending.
    pub fn cancel(&mut self, code: AbortCode) -> Option<SdoRequest> {
        self.pending
            .take()
            .map(|p| SdoRequest::abort(p.request.node, p.request.index, p.request.subindex, code))
    }

    /// Consumes a received frame. `None` if it is not the response of the pending transfer
    /// (no transfer pending, or another COB-ID); otherwise the transfer is over, with its
    /// result.
    pub fn on_frame(&mut self, frame: &Frame) -> Option<Result<SdoReply, SdoTransferError>> {
        let pending = self.pending?;
        let req = pending.request;
        if frame.id() != SDO_RESPONSE_BASE + req.node.offset() {
            return None;
        }
        self.pending = None;
        let (node, index, subindex) = (req.node, req.index, req.subindex);
        let resp = match SdoResponse::parse(frame) {
            Ok(r) => r,
            Err(error) => {
                return Some(Err(SdoTransferError::Malformed {
                    index,
                    subindex,
                    error,
                }));
            }
        };
        if let SdoResponseKind::Abort(code) = resp.kind {
            // Some servers abort with index 0; report the object that was asked for.
            return Some(Err(SdoTransferError::Aborted {
                node,
                index,
                subindex,
                code,
            }));
        }
        if (resp.index, resp.subindex) != (index, subindex) {
            return Some(Err(SdoTransferError::WrongObject {
                node,
                index,
                subindex,
                got_index: resp.index,
                got_subindex: resp.subindex,
            }));
        }
        Some(match (req.kind, resp.kind) {
            (SdoRequestKind::Upload, SdoResponseKind::Upload(data)) => Ok(SdoReply::Uploaded {
                node,
                index,
                subindex,
                data,
            }),
            (SdoRequestKind::Download(_), SdoResponseKind::Download) => Ok(SdoReply::Downloaded {
                node,
                index,
                subindex,
            }),
            (SdoRequestKind::Upload, _) => Err(SdoTransferError::WrongKind {
                node,
                index,
                subindex,
                expected: "upload data",
            }),
            _ => Err(SdoTransferError::WrongKind {
                node,
                index,
                subindex,
                expected: "download confirmation",
            }),
        })
    }

    /// Reports (once) that the pending transfer timed out at `now_s`; the transfer is then
    /// over. Send [`SdoTransferError::abort_request`] to the server.
    pub fn poll(&mut self, now_s: f64) -> Option<SdoTransferError> {
        let p = self.pending?;
        let waited_s = now_s - p.sent_s;
        if crate::time::exceeds(waited_s, self.timeout_s) {
            self.pending = None;
            Some(SdoTransferError::Timeout {
                node: p.request.node,
                index: p.request.index,
                subindex: p.request.subindex,
                waited_s,
            })
        } else {
            None
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::sdo::fixtures::*;

    #[test]
    fn test_client_success_and_abort() {
        let mut c = SdoClient::new(0.5);
        let req = SdoRequest::download(n(1), 0x6060, 0, SdoData::from_i8(3));
        assert_eq!(c.start(0.0, req), Ok(frame(0x601, &SET_MODE_3)));
        assert!(matches!(
            c.start(0.0, req),
            Err(SdoTransferError::Busy { index: 0x6060, .. })
        ));
        // Other traffic is ignored.
        assert_eq!(c.on_frame(&frame(0x582, &WRITE_OK)), None);
        assert_eq!(c.on_frame(&frame(0x181, &[0x27, 0x02])), None);
        assert_eq!(
            c.on_frame(&frame(0x581, &WRITE_OK)),
            Some(Ok(SdoReply::Downloaded {
                node: n(1),
                index: 0x6060,
                subindex: 0
            }))
        );
        assert!(!c.is_busy());
        c.start(1.0, req).unwrap();
        let e = c
            .on_frame(&frame(0x581, &ABORT_NO_OBJECT))
            .unwrap()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "SDO response from node 1: abort 0x06020000 (object does not exist) for 0x6060 sub 0"
        );
        assert_eq!(e.abort_request(), None);
    }

    #[test]
    fn test_client_upload_and_mismatches() {
        let mut c = SdoClient::default();
        let up = SdoRequest::upload(n(1), 0x6041, 0);
        c.start(0.0, up).unwrap();
        let Some(Ok(SdoReply::Uploaded { data, .. })) =
            c.on_frame(&frame(0x581, &STATUSWORD_REPLY))
        else {
            panic!()
        };
        assert_eq!(data.to_u32(), 0x237);
        c.start(0.0, up).unwrap();
        assert!(matches!(
            c.on_frame(&frame(0x581, &WRITE_OK)),
            Some(Err(SdoTransferError::WrongObject {
                got_index: 0x6060,
                ..
            }))
        ));
        c.start(0.0, SdoRequest::upload(n(1), 0x6060, 0)).unwrap();
        assert!(matches!(
            c.on_frame(&frame(0x581, &WRITE_OK)),
            Some(Err(SdoTransferError::WrongKind {
                expected: "upload data",
                ..
            }))
        ));
        c.start(0.0, up).unwrap();
        let seg = frame(0x581, &[0x41, 0x41, 0x60, 0, 2, 0, 0, 0]);
        let e = c.on_frame(&seg).unwrap().unwrap_err();
        assert!(matches!(e, SdoTransferError::Malformed { .. }));
        assert_eq!(
            e.abort_request(),
            Some(SdoRequest::abort(n(1), 0x6041, 0, AbortCode::BAD_COMMAND))
        );
        assert_eq!(
            c.start(0.0, SdoRequest::abort(n(1), 0, 0, AbortCode::GENERAL)),
            Err(SdoTransferError::NotATransfer { node: n(1) })
        );
    }

    #[test]
    fn test_client_timeout() {
        let mut c = SdoClient::new(0.5);
        c.start(10.0, SdoRequest::upload(n(3), 0x1000, 0)).unwrap();
        assert_eq!(c.poll(10.4), None);
        assert_eq!(c.poll(10.5), None);
        let e = c.poll(10.6).unwrap();
        assert!(
            matches!(e, SdoTransferError::Timeout { waited_s, .. } if (waited_s - 0.6).abs() < 1e-9)
        );
        assert_eq!(
            e.to_string(),
            "SDO request to node 3: no response for 0x1000 sub 0 within 0.600 s"
        );
        assert_eq!(
            e.abort_request().unwrap().emit().to_string(),
            "603#8000100000000405"
        );
        assert_eq!(c.poll(11.0), None); // reported once
        let mut nan = SdoClient::new(f64::NAN);
        nan.start(0.0, SdoRequest::upload(n(3), 0x1000, 0)).unwrap();
        assert!(nan.poll(0.0).is_some());
    }

    #[test]
    fn test_malformed_keeps_its_source() {
        use core::error::Error as _;
        let mut c = SdoClient::new(0.5);
        let req = SdoRequest::upload(n(1), 0x6041, 0);
        c.start(0.0, req).unwrap();
        // A segmented upload reply: refused, with the codec's error as the source.
        let e = c
            .on_frame(&frame(0x581, &[0x41, 0x41, 0x60, 0, 4, 0, 0, 0]))
            .unwrap()
            .unwrap_err();
        let source = e.source().map(|s| s.to_string());
        assert!(matches!(e, SdoTransferError::Malformed { .. }), "{e}");
        assert!(source.is_some_and(|s| e.to_string().starts_with(&s)), "{e}");
    }
}
