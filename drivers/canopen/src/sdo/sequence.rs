//! A node's SDO requests (its start-up configuration) in a fixed-capacity list, run one
//! after the other through an [`SdoClient`] with retries and optional requests.

use core::fmt;

use super::abort::AbortCode;
use super::client::{SdoClient, SdoTransferError};
use super::wire::SdoRequest;
use crate::cob::NodeId;
use crate::frame::Frame;

/// Capacity of an [`SdoRequestList`].
pub const SDO_LIST_CAPACITY: usize = 64;

/// A fixed-capacity list of SDO requests (a node's start-up configuration). No allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoRequestList {
    items: [SdoRequest; SDO_LIST_CAPACITY],
    len: usize,
}

/// An [`SdoRequestList`] is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoListFull {
    /// The request that did not fit.
    pub request: SdoRequest,
}

impl fmt::Display for SdoListFull {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "SDO request list: full ({SDO_LIST_CAPACITY} requests), cannot add 0x{:04X} sub {} for node {}",
            self.request.index, self.request.subindex, self.request.node
        )
    }
}

impl core::error::Error for SdoListFull {}

impl Default for SdoRequestList {
    fn default() -> Self {
        Self::new()
    }
}

impl SdoRequestList {
    /// An empty list.
    pub const fn new() -> Self {
        SdoRequestList {
            items: [SdoRequest::upload(NodeId::MIN, 0, 0); SDO_LIST_CAPACITY],
            len: 0,
        }
    }

    /// Appends a request; fails when [`SDO_LIST_CAPACITY`] requests are already held.
    pub fn push(&mut self, request: SdoRequest) -> Result<(), SdoListFull> {
        match self.items.get_mut(self.len) {
            Some(slot) => {
                *slot = request;
                self.len += 1;
                Ok(())
            }
            None => Err(SdoListFull { request }),
        }
    }

    /// Appends every request of `other`.
    pub fn extend_from(&mut self, other: &SdoRequestList) -> Result<(), SdoListFull> {
        for r in other.as_slice() {
            self.push(*r)?;
        }
        Ok(())
    }

    /// The requests, in order.
    pub fn as_slice(&self) -> &[SdoRequest] {
        self.items.get(..self.len).unwrap_or(&self.items)
    }

    /// Number of requests.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// `true` when the list holds no request.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// What an [`SdoSequence`] wants done now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceAction {
    /// Send this request frame.
    Send(Frame),
    /// A request is in flight; wait for its response.
    Wait,
    /// Every request was confirmed.
    Done,
}

/// Runs a list of SDO requests one after the other (a node's start-up configuration).
///
/// Each request may be tried several times ([`SdoSequence::with_tries`]): a request that
/// times out is sent again, alone, not the whole list. Requests marked optional
/// ([`SdoSequence::set_optional`]) may be refused by the server (an abort): the sequence
/// records the refusal ([`SdoSequence::refused`]) and goes on; any other failure stops the
/// sequence until [`SdoSequence::resume`] or [`SdoSequence::restart`]. A late response to an
/// earlier request (another object than the one in flight, after a retry) is ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdoSequence {
    requests: SdoRequestList,
    next: usize,
    client: SdoClient,
    failed: Option<SdoTransferError>,
    tries: u8,
    attempt: u8,
    optional: u64,
    refused: u64,
    refused_codes: [AbortCode; SDO_LIST_CAPACITY],
    retries: u32,
}

impl SdoSequence {
    /// A sequence over `requests`, each given `timeout_s` to be answered, one try each.
    pub const fn new(requests: SdoRequestList, timeout_s: f64) -> Self {
        SdoSequence {
            requests,
            next: 0,
            client: SdoClient::new(timeout_s),
            failed: None,
            tries: 1,
            attempt: 0,
            optional: 0,
            refused: 0,
            refused_codes: [AbortCode(0); SDO_LIST_CAPACITY],
            retries: 0,
        }
    }

    /// Each request is sent up to `tries` times (at least once) before a timeout fails the
    /// sequence.
    pub const fn with_tries(mut self, tries: u8) -> Self {
        self.tries = if tries == 0 { 1 } else { tries };
        self
    }

    /// Marks request `i` (its position in the list) as optional: an abort from the server
    /// is recorded and the sequence goes on. Positions past the list are ignored.
    pub fn set_optional(&mut self, i: usize) {
        if i < 64 {
            self.optional |= 1 << i;
        }
    }

    /// What to do at `now_s`: send the next request (or the same one again after a
    /// timeout, while tries are left), wait, or nothing left. Returns the failure (every
    /// call, until [`SdoSequence::resume`] or [`SdoSequence::restart`]) once a transfer
    /// failed for good.
    pub fn poll(&mut self, now_s: f64) -> Result<SequenceAction, SdoTransferError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        if self.client.is_busy() {
            if let Some(e) = self.client.poll(now_s) {
                if self.attempt >= self.tries {
                    self.failed = Some(e);
                    return Err(e);
                }
                self.retries = self.retries.saturating_add(1);
                // Fall through: the same request again.
            } else {
                return Ok(SequenceAction::Wait);
            }
        } else {
            self.attempt = 0;
        }
        let Some(req) = self.requests.as_slice().get(self.next).copied() else {
            return Ok(SequenceAction::Done);
        };
        match self.client.start(now_s, req) {
            Ok(frame) => {
                self.attempt = self.attempt.saturating_add(1);
                Ok(SequenceAction::Send(frame))
            }
            Err(e) => {
                self.failed = Some(e);
                Err(e)
            }
        }
    }

    /// Consumes a received frame; `Ok(true)` if it answered the request in flight (a
    /// refusal of an optional request included: see [`SdoSequence::refused`]).
    pub fn on_frame(&mut self, frame: &Frame) -> Result<bool, SdoTransferError> {
        let before = self.client.pending;
        match self.client.on_frame(frame) {
            None => Ok(false),
            Some(Ok(_)) => {
                self.next += 1;
                self.attempt = 0;
                Ok(true)
            }
            Some(Err(SdoTransferError::WrongObject {
                got_index,
                got_subindex,
                ..
            })) if self.answered_before(got_index, got_subindex) => {
                // A late answer to an earlier request (one that timed out and was sent
                // again): still waiting for the answer to ours.
                self.client.pending = before;
                Ok(false)
            }
            Some(Err(SdoTransferError::Aborted { code, .. }))
                if self.next < 64 && self.optional & (1 << self.next) != 0 =>
            {
                self.refused |= 1 << self.next;
                if let Some(slot) = self.refused_codes.get_mut(self.next) {
                    *slot = code;
                }
                self.next += 1;
                self.attempt = 0;
                Ok(true)
            }
            Some(Err(e)) => {
                self.failed = Some(e);
                Err(e)
            }
        }
    }

    fn answered_before(&self, index: u16, subindex: u8) -> bool {
        self.requests
            .as_slice()
            .iter()
            .take(self.next)
            .any(|r| (r.index, r.subindex) == (index, subindex))
    }

    /// (confirmed or refused-optional, total) requests.
    pub fn progress(&self) -> (usize, usize) {
        (self.next, self.requests.len())
    }

    /// `true` once every request was confirmed (or, if optional, refused).
    pub fn is_done(&self) -> bool {
        self.failed.is_none() && !self.client.is_busy() && self.next >= self.requests.len()
    }

    /// The failure that stopped the sequence, if any.
    pub const fn failure(&self) -> Option<SdoTransferError> {
        self.failed
    }

    /// The optional requests the server refused since the last restart, with its abort
    /// codes.
    pub fn refused(&self) -> impl Iterator<Item = (SdoRequest, AbortCode)> + '_ {
        self.requests
            .as_slice()
            .iter()
            .enumerate()
            .filter(|(i, _)| *i < 64 && self.refused & (1 << i) != 0)
            .map(|(i, r)| {
                (
                    *r,
                    self.refused_codes.get(i).copied().unwrap_or(AbortCode(0)),
                )
            })
    }

    /// The request waiting for its answer, if any.
    pub fn in_flight(&self) -> Option<&SdoRequest> {
        self.client.pending()
    }

    /// The request the sequence is at: in flight, failed (until [`SdoSequence::resume`]),
    /// or next to send; `None` once every request was confirmed.
    pub fn current(&self) -> Option<&SdoRequest> {
        self.requests.as_slice().get(self.next)
    }

    /// How many times a request was sent again after a timeout (since construction).
    pub const fn retries(&self) -> u32 {
        self.retries
    }

    /// Goes on from the request that failed (tried afresh), keeping what was confirmed.
    pub fn resume(&mut self) {
        self.failed = None;
        self.attempt = 0;
        self.client.pending = None;
    }

    /// Starts over from the first request (for example after the node rebooted).
    pub fn restart(&mut self) {
        self.next = 0;
        self.failed = None;
        self.attempt = 0;
        self.refused = 0;
        self.client.pending = None;
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::sdo::SdoData;
    use crate::sdo::fixtures::*;

    #[test]
    fn test_list_capacity() {
        let mut l = SdoRequestList::new();
        let r = SdoRequest::upload(n(1), 0x1000, 0);
        for _ in 0..SDO_LIST_CAPACITY {
            l.push(r).unwrap();
        }
        assert_eq!(l.push(r), Err(SdoListFull { request: r }));
        assert_eq!(l.len(), SDO_LIST_CAPACITY);
    }

    #[test]
    fn test_sequence() {
        let mut list = SdoRequestList::new();
        list.push(SdoRequest::download(n(1), 0x6060, 0, SdoData::from_i8(3)))
            .unwrap();
        list.push(SdoRequest::download(n(1), 0x6040, 0, SdoData::from_u16(6)))
            .unwrap();
        let mut s = SdoSequence::new(list, 0.5);
        assert_eq!(
            s.poll(0.0),
            Ok(SequenceAction::Send(frame(0x601, &SET_MODE_3)))
        );
        assert_eq!(s.poll(0.1), Ok(SequenceAction::Wait));
        assert_eq!(s.on_frame(&frame(0x181, &[0; 2])), Ok(false));
        assert_eq!(s.on_frame(&frame(0x581, &WRITE_OK)), Ok(true));
        assert_eq!(s.progress(), (1, 2));
        assert_eq!(
            s.poll(0.2),
            Ok(SequenceAction::Send(frame(0x601, &SHUTDOWN)))
        );
        let e = s.poll(0.8).unwrap_err();
        assert!(matches!(e, SdoTransferError::Timeout { index: 0x6040, .. }));
        assert_eq!(s.poll(0.9), Err(e));
        assert_eq!(s.failure(), Some(e));
        assert_eq!(s.current().map(|r| r.index), Some(0x6040));
        s.restart();
        assert!(matches!(s.poll(1.0), Ok(SequenceAction::Send(_))));
        s.on_frame(&frame(0x581, &WRITE_OK)).unwrap();
        s.poll(1.0).unwrap();
        s.on_frame(&frame(0x581, &[0x60, 0x40, 0x60, 0, 0, 0, 0, 0]))
            .unwrap();
        assert_eq!(s.poll(1.1), Ok(SequenceAction::Done));
        assert!(s.is_done());
    }
}
