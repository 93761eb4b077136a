//! Framing: putting a payload into a frame, the CoLa-B frame view, and the streaming
//! [`Deframer`] that cuts telegrams out of arbitrary byte chunks.
//!
//! | dialect | frame |
//! |---|---|
//! | CoLa-A | `02` payload `03` (the payload never contains `02` or `03`) |
//! | CoLa-B | `02 02 02 02`, payload length n (u32 BE), n payload bytes, XOR of the payload (1 byte) |

use crate::codec::{ETX, STX, check_ascii_text};
use crate::{Dialect, EmitError, FrameError};

/// Default maximum payload size of a [`Deframer`]: 64 KiB. A full LMS151 scan with two
/// distance and two remission channels at 0.25° (4 × 1081 values) is about 8.7 kB in CoLa-B and
/// up to about 22 kB in CoLa-A.
pub const DEFAULT_MAX_TELEGRAM: usize = 64 * 1024;

/// Offset of the payload in a CoLa-B frame (`02 02 02 02` + u32 length).
pub const COLA_B_HEADER_LEN: usize = 8;

const SYNC: [u8; 4] = [STX; 4];

/// The CoLa-B checksum: XOR of every payload byte.
///
/// ```
/// assert_eq!(agv_cola::checksum(b"sRN LMDscandata"), 0x05);
/// ```
pub fn checksum(payload: &[u8]) -> u8 {
    payload.iter().fold(0, |acc, &b| acc ^ b)
}

/// Appends `payload` framed for `dialect` to `out`.
///
/// Errors (leaving `out` unchanged): CoLa-A payload containing STX/ETX, CoLa-B payload longer
/// than `u32::MAX` bytes.
pub fn frame(dialect: Dialect, payload: &[u8], out: &mut Vec<u8>) -> Result<(), EmitError> {
    match dialect {
        Dialect::ColaA => {
            check_ascii_text("CoLa-A payload", payload)?;
            out.reserve(payload.len().saturating_add(2));
            out.push(STX);
            out.extend_from_slice(payload);
            out.push(ETX);
        }
        Dialect::ColaB => {
            let len = u32::try_from(payload.len()).map_err(|_| EmitError::TooLong {
                field: "CoLa-B payload",
                len: payload.len(),
                max: u32::MAX as usize,
            })?;
            out.reserve(payload.len().saturating_add(COLA_B_HEADER_LEN + 1));
            out.extend_from_slice(&SYNC);
            out.extend_from_slice(&len.to_be_bytes());
            out.extend_from_slice(payload);
            out.push(checksum(payload));
        }
    }
    Ok(())
}

/// A read-only view of one complete CoLa-B frame (smoltcp style: construct with
/// [`new_checked`](Self::new_checked), then read fields).
///
/// Field offsets (counted from the first `02`, as in PROTOCOLS.md):
///
/// | offset | size | field |
/// |---|---|---|
/// | 0 | 4 | `02 02 02 02` |
/// | 4 | 4 | payload length n, u32 BE |
/// | 8 | n | payload |
/// | 8+n | 1 | XOR of the payload |
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ColaBFrame<T: AsRef<[u8]>> {
    buffer: T,
}

impl<T: AsRef<[u8]>> ColaBFrame<T> {
    /// Wraps `buffer` after checking the sync bytes, that the buffer is exactly as long as the
    /// length field says, and the checksum.
    pub fn new_checked(buffer: T) -> Result<ColaBFrame<T>, FrameError> {
        let b = buffer.as_ref();
        let mut got = [0u8; 4];
        for (dst, src) in got.iter_mut().zip(b.iter()) {
            *dst = *src;
        }
        if got != SYNC {
            return Err(FrameError::BadSync { got });
        }
        let Some(len) = b.get(4..8) else {
            return Err(FrameError::Truncated {
                needed: COLA_B_HEADER_LEN + 1,
                available: b.len(),
            });
        };
        let len = u32::from_be_bytes(len.try_into().unwrap_or([0; 4])) as usize;
        let needed = len.saturating_add(COLA_B_HEADER_LEN + 1);
        if b.len() < needed {
            return Err(FrameError::Truncated {
                needed,
                available: b.len(),
            });
        }
        let frame = ColaBFrame { buffer };
        let (got, want) = (frame.checksum(), checksum(frame.payload()));
        if got != want {
            return Err(FrameError::ChecksumMismatch { got, want });
        }
        Ok(frame)
    }

    /// The payload length from bytes 4..8.
    pub fn payload_len(&self) -> u32 {
        let b = self.buffer.as_ref();
        b.get(4..8)
            .and_then(|s| s.try_into().ok())
            .map(u32::from_be_bytes)
            .unwrap_or(0)
    }

    /// The payload: `"<type> <name>"`, then `" "` and the binary parameters if there are any.
    pub fn payload(&self) -> &[u8] {
        let end = (self.payload_len() as usize).saturating_add(COLA_B_HEADER_LEN);
        self.buffer
            .as_ref()
            .get(COLA_B_HEADER_LEN..end)
            .unwrap_or(&[])
    }

    /// The checksum byte that follows the payload.
    pub fn checksum(&self) -> u8 {
        let at = (self.payload_len() as usize).saturating_add(COLA_B_HEADER_LEN);
        self.buffer.as_ref().get(at).copied().unwrap_or(0)
    }

    /// Total frame length: 8 + payload + 1.
    pub fn frame_len(&self) -> usize {
        (self.payload_len() as usize).saturating_add(COLA_B_HEADER_LEN + 1)
    }

    /// The wrapped buffer.
    pub fn into_inner(self) -> T {
        self.buffer
    }
}

/// What a [`Deframer`] has seen so far; monotonic counters for a driver's diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeframerStats {
    /// Complete telegrams delivered.
    pub telegrams: u64,
    /// Bytes discarded: garbage before and between frames, and the remains of dropped frames.
    pub bytes_skipped: u64,
    /// CoLa-B frames dropped for a bad checksum.
    pub checksum_failures: u64,
    /// Frames dropped for being larger than the maximum telegram size.
    pub oversize: u64,
}

/// Streaming deframer: feed it byte chunks as they arrive, pull complete payloads.
///
/// * Chunks may split telegrams anywhere (even one byte at a time) and may hold several
///   telegrams back to back.
/// * Garbage before, between and inside frames is skipped: CoLa-A resynchronises on the next
///   STX (an STX inside an unfinished telegram restarts it), CoLa-B on the next `02 02 02 02`.
/// * A CoLa-B frame with a bad checksum is reported once
///   ([`FrameError::ChecksumMismatch`]), then the deframer resumes the search one byte after
///   that frame's start, so a corrupted length field cannot swallow the telegrams behind it.
/// * Memory is bounded: a telegram larger than `max_len` payload bytes is never buffered
///   beyond `max_len` (CoLa-B: a length field above `max_len` is rejected at once, whatever it
///   says, up to 4 GiB). The buffer holds at most the unfinished telegram plus the bytes pushed
///   since `next_telegram` last returned `None`.
///
/// ```
/// use agv_cola::{Deframer, Dialect, Telegram, DEFAULT_MAX_TELEGRAM};
///
/// let mut d = Deframer::new(Dialect::ColaA, DEFAULT_MAX_TELEGRAM);
/// d.push(b"junk\x02sAN Run");
/// assert!(d.next_telegram().is_none()); // incomplete
/// d.push(b" 1\x03\x02sEA LMDscandata 1\x03");
/// let mut got = Vec::new();
/// while let Some(r) = d.next_telegram() {
///     got.push(Telegram::parse(Dialect::ColaA, r.unwrap()).unwrap());
/// }
/// assert_eq!(got, [Telegram::RunReply { success: true }, Telegram::SubscribeScanDataReply { enabled: true }]);
/// assert_eq!(d.stats().bytes_skipped, 4);
/// ```
#[derive(Clone, Debug)]
pub struct Deframer {
    dialect: Dialect,
    max_len: usize,
    buf: Vec<u8>,
    /// Start of the unconsumed data in `buf`.
    pos: usize,
    /// CoLa-A: `buf[pos + 1..scan]` is known to hold neither STX nor ETX.
    scan: usize,
    stats: DeframerStats,
}

impl Deframer {
    /// A deframer for `dialect` accepting payloads of at most `max_len` bytes
    /// (see [`DEFAULT_MAX_TELEGRAM`]).
    pub fn new(dialect: Dialect, max_len: usize) -> Deframer {
        Deframer {
            dialect,
            max_len,
            buf: Vec::new(),
            pos: 0,
            scan: 0,
            stats: DeframerStats::default(),
        }
    }

    /// The dialect this deframer cuts.
    pub fn dialect(&self) -> Dialect {
        self.dialect
    }

    /// The maximum payload length.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Counters of delivered telegrams and discarded bytes.
    pub fn stats(&self) -> DeframerStats {
        self.stats
    }

    /// Bytes received but not yet delivered or discarded (an unfinished telegram, or data not
    /// yet looked at by [`next_telegram`](Self::next_telegram)).
    pub fn buffered(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    /// Drops any buffered bytes (e.g. after a reconnect). The counters are kept.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pos = 0;
        self.scan = 0;
    }

    /// Appends received bytes.
    pub fn push(&mut self, data: &[u8]) {
        if self.pos > 0 {
            self.buf.drain(..self.pos.min(self.buf.len()));
            self.scan = self.scan.saturating_sub(self.pos);
            self.pos = 0;
        }
        self.buf.extend_from_slice(data);
    }

    /// The next complete telegram payload (without framing bytes), a notice about a dropped
    /// frame, or `None` if more bytes are needed.
    ///
    /// After an `Err` the deframer has already resynchronised; call again for the next
    /// telegram.
    pub fn next_telegram(&mut self) -> Option<Result<&[u8], FrameError>> {
        let found = match self.dialect {
            Dialect::ColaA => self.next_a(),
            Dialect::ColaB => self.next_b(),
        }?;
        Some(found.map(|(start, end)| self.buf.get(start..end).unwrap_or(&[])))
    }

    fn skip(&mut self, n: usize) {
        self.pos = self.pos.saturating_add(n).min(self.buf.len());
        self.stats.bytes_skipped = self.stats.bytes_skipped.saturating_add(n as u64);
    }

    /// CoLa-A: `Some(Ok((start, end)))` of a payload, `Some(Err)` for a dropped frame.
    fn next_a(&mut self) -> Option<Result<(usize, usize), FrameError>> {
        loop {
            let data = self.buf.get(self.pos..).unwrap_or(&[]);
            match data.iter().position(|&b| b == STX) {
                None => {
                    let n = data.len();
                    self.skip(n);
                    return None;
                }
                Some(i) => {
                    if i > 0 {
                        self.skip(i);
                        self.scan = 0;
                    }
                }
            }
            let body = self.pos.saturating_add(1);
            let from = self.scan.max(body);
            let hit = self
                .buf
                .get(from..)
                .unwrap_or(&[])
                .iter()
                .position(|&b| b == STX || b == ETX)
                .map(|i| from.saturating_add(i));
            match hit {
                Some(j) if self.buf.get(j) == Some(&ETX) => {
                    let len = j.saturating_sub(body);
                    let frame_start = self.pos;
                    self.scan = 0;
                    if len > self.max_len {
                        self.stats.oversize = self.stats.oversize.saturating_add(1);
                        self.skip(j.saturating_add(1).saturating_sub(frame_start));
                        return Some(Err(FrameError::Unterminated {
                            len_at_least: len,
                            max: self.max_len,
                        }));
                    }
                    self.pos = j.saturating_add(1);
                    self.stats.telegrams = self.stats.telegrams.saturating_add(1);
                    return Some(Ok((body, j)));
                }
                Some(j) => {
                    // A new STX before the ETX: the unfinished telegram is abandoned.
                    let n = j.saturating_sub(self.pos);
                    self.skip(n);
                    self.scan = 0;
                }
                None => {
                    self.scan = self.buf.len();
                    let len = self.buf.len().saturating_sub(body);
                    if len > self.max_len {
                        self.stats.oversize = self.stats.oversize.saturating_add(1);
                        // Drop the STX; the rest is skipped as garbage up to the next STX.
                        self.skip(1);
                        self.scan = 0;
                        return Some(Err(FrameError::Unterminated {
                            len_at_least: len,
                            max: self.max_len,
                        }));
                    }
                    return None;
                }
            }
        }
    }

    /// CoLa-B: `Some(Ok((start, end)))` of a payload, `Some(Err)` for a dropped frame.
    fn next_b(&mut self) -> Option<Result<(usize, usize), FrameError>> {
        let data = self.buf.get(self.pos..).unwrap_or(&[]);
        match data.windows(SYNC.len()).position(|w| w == SYNC) {
            None => {
                // Keep a trailing partial sync (up to three 02s) for the next push.
                let keep = data
                    .iter()
                    .rev()
                    .take(SYNC.len() - 1)
                    .take_while(|&&b| b == STX)
                    .count();
                let n = data.len().saturating_sub(keep);
                self.skip(n);
                return None;
            }
            Some(i) => self.skip(i),
        }
        // A run of more than four 02s: the extra leading ones are garbage, because a length
        // starting with 0x02 (>= 32 MiB) is over any sensible maximum.
        while self.max_len < 0x0200_0000 && self.buf.get(self.pos.saturating_add(4)) == Some(&STX) {
            self.skip(1);
        }
        let header = self
            .buf
            .get(self.pos..self.pos.saturating_add(COLA_B_HEADER_LEN))?;
        let len = u32::from_be_bytes(header.get(4..8)?.try_into().ok()?);
        if len as usize > self.max_len {
            self.stats.oversize = self.stats.oversize.saturating_add(1);
            self.skip(1);
            return Some(Err(FrameError::LengthTooLarge {
                len,
                max: self.max_len,
            }));
        }
        let start = self.pos.saturating_add(COLA_B_HEADER_LEN);
        let end = start.saturating_add(len as usize);
        let payload = self.buf.get(start..end)?;
        let got = *self.buf.get(end)?;
        let want = checksum(payload);
        if got != want {
            self.stats.checksum_failures = self.stats.checksum_failures.saturating_add(1);
            self.skip(1);
            return Some(Err(FrameError::ChecksumMismatch { got, want }));
        }
        self.pos = end.saturating_add(1);
        self.stats.telegrams = self.stats.telegrams.saturating_add(1);
        Some(Ok((start, end)))
    }
}

#[cfg(test)]
mod test {
    use super::*;

    /// The login frame from the capture (PROTOCOLS.md §1).
    const LOGIN_B: &[u8] =
        b"\x02\x02\x02\x02\x00\x00\x00\x17sMN SetAccessMode \x03\xF4\x72\x47\x44\xB3";
    const RUN_REPLY_B: &[u8] = b"\x02\x02\x02\x02\x00\x00\x00\x09sAN Run \x01";

    fn run_reply_b() -> Vec<u8> {
        let mut v = RUN_REPLY_B.to_vec();
        v.push(checksum(&v[8..]));
        v
    }

    fn drain(d: &mut Deframer) -> Vec<Result<Vec<u8>, FrameError>> {
        let mut out = Vec::new();
        while let Some(r) = d.next_telegram() {
            out.push(r.map(<[u8]>::to_vec));
        }
        out
    }

    #[test]
    fn login_checksum_is_b3() {
        assert_eq!(checksum(&LOGIN_B[8..LOGIN_B.len() - 1]), 0xB3);
        let f = ColaBFrame::new_checked(LOGIN_B).unwrap();
        assert_eq!(f.payload_len(), 0x17);
        assert_eq!(f.payload(), b"sMN SetAccessMode \x03\xF4\x72\x47\x44");
        assert_eq!(f.checksum(), 0xB3);
        assert_eq!(f.frame_len(), LOGIN_B.len());
    }

    #[test]
    fn frame_emits_golden_bytes() {
        let mut out = Vec::new();
        frame(
            Dialect::ColaB,
            b"sMN SetAccessMode \x03\xF4\x72\x47\x44",
            &mut out,
        )
        .unwrap();
        assert_eq!(out, LOGIN_B);
        // TiM/LMS manual example for the poll, checksum 0x05.
        out.clear();
        frame(Dialect::ColaB, b"sRN LMDscandata", &mut out).unwrap();
        assert_eq!(out, b"\x02\x02\x02\x02\x00\x00\x00\x0FsRN LMDscandata\x05");
        out.clear();
        frame(Dialect::ColaA, b"sEN LMDscandata 1", &mut out).unwrap();
        assert_eq!(
            out,
            [
                0x02, 0x73, 0x45, 0x4E, 0x20, 0x4C, 0x4D, 0x44, 0x73, 0x63, 0x61, 0x6E, 0x64, 0x61,
                0x74, 0x61, 0x20, 0x31, 0x03
            ]
        );
        assert!(matches!(
            frame(Dialect::ColaA, b"sRN \x03", &mut out),
            Err(EmitError::ControlByte { byte: 3, .. })
        ));
    }

    #[test]
    fn frame_view_rejects_bad_frames() {
        assert_eq!(
            ColaBFrame::new_checked(&b"\x02\x02\x02"[..]).unwrap_err(),
            FrameError::BadSync { got: [2, 2, 2, 0] }
        );
        assert_eq!(
            ColaBFrame::new_checked(&LOGIN_B[..20]).unwrap_err(),
            FrameError::Truncated {
                needed: LOGIN_B.len(),
                available: 20
            }
        );
        let mut bad = LOGIN_B.to_vec();
        *bad.last_mut().unwrap() = 0x1F;
        assert_eq!(
            ColaBFrame::new_checked(&bad[..]).unwrap_err(),
            FrameError::ChecksumMismatch {
                got: 0x1F,
                want: 0xB3
            }
        );
    }

    #[test]
    fn cola_b_one_byte_at_a_time() {
        let mut d = Deframer::new(Dialect::ColaB, DEFAULT_MAX_TELEGRAM);
        let mut got = Vec::new();
        for &b in LOGIN_B.iter().chain(run_reply_b().iter()) {
            d.push(&[b]);
            got.extend(drain(&mut d));
        }
        assert_eq!(
            got,
            [
                Ok(LOGIN_B[8..LOGIN_B.len() - 1].to_vec()),
                Ok(b"sAN Run \x01".to_vec())
            ]
        );
        assert_eq!(d.stats().telegrams, 2);
        assert_eq!(d.stats().bytes_skipped, 0);
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn cola_b_garbage_before_between_and_back_to_back() {
        let mut d = Deframer::new(Dialect::ColaB, DEFAULT_MAX_TELEGRAM);
        let mut stream = b"\xFF\x00\x02\x02".to_vec(); // 4 bytes garbage, ends like a sync
        stream.extend_from_slice(LOGIN_B);
        stream.extend_from_slice(b"\x02garbage\x02\x02"); // 10 bytes
        stream.extend_from_slice(&run_reply_b());
        stream.extend_from_slice(LOGIN_B);
        d.push(&stream);
        let got = drain(&mut d);
        assert_eq!(got.len(), 3);
        assert!(got.iter().all(Result::is_ok));
        assert_eq!(d.stats().bytes_skipped, 14);
        assert_eq!(d.stats().telegrams, 3);
    }

    #[test]
    fn cola_b_extra_sync_bytes_are_garbage() {
        let mut d = Deframer::new(Dialect::ColaB, DEFAULT_MAX_TELEGRAM);
        d.push(b"\x02\x02");
        d.push(LOGIN_B);
        assert_eq!(drain(&mut d), [Ok(LOGIN_B[8..LOGIN_B.len() - 1].to_vec())]);
        assert_eq!(d.stats().bytes_skipped, 2);
        assert_eq!(d.stats().oversize, 0);
    }

    #[test]
    fn cola_b_bad_checksum_is_counted_and_next_telegram_delivered() {
        let mut d = Deframer::new(Dialect::ColaB, DEFAULT_MAX_TELEGRAM);
        let mut bad = LOGIN_B.to_vec();
        *bad.last_mut().unwrap() = 0x1F;
        d.push(&bad);
        d.push(&run_reply_b());
        let got = drain(&mut d);
        assert_eq!(
            got,
            [
                Err(FrameError::ChecksumMismatch {
                    got: 0x1F,
                    want: 0xB3
                }),
                Ok(b"sAN Run \x01".to_vec())
            ]
        );
        assert_eq!(d.stats().checksum_failures, 1);
        assert_eq!(d.stats().bytes_skipped, bad.len() as u64);
    }

    #[test]
    fn cola_b_oversize_length_is_a_resync_not_an_allocation() {
        let mut d = Deframer::new(Dialect::ColaB, 1024);
        d.push(b"\x02\x02\x02\x02\xFF\xFF\xFF\xFFsome bytes");
        d.push(&run_reply_b());
        let got = drain(&mut d);
        assert_eq!(
            got,
            [
                Err(FrameError::LengthTooLarge {
                    len: u32::MAX,
                    max: 1024
                }),
                Ok(b"sAN Run \x01".to_vec())
            ]
        );
        assert_eq!(d.stats().oversize, 1);
        assert_eq!(d.stats().bytes_skipped, 18);
        assert!(d.buf.capacity() < 4096);
    }

    #[test]
    fn cola_b_corrupt_length_does_not_swallow_following_telegrams() {
        let mut d = Deframer::new(Dialect::ColaB, 1024);
        // Length 0x300 but only a short payload follows, then two good frames.
        d.push(b"\x02\x02\x02\x02\x00\x00\x03\x00sAN Run \x01\x55");
        let mut rest = Vec::new();
        for _ in 0..60 {
            rest.extend_from_slice(&run_reply_b());
        }
        d.push(&rest);
        let got = drain(&mut d);
        let oks = got.iter().filter(|r| r.is_ok()).count();
        let errs = got.iter().filter(|r| r.is_err()).count();
        // The bogus frame is only rejected once 0x300 payload bytes have arrived; then the
        // search restarts one byte after its start and finds all 60 telegrams behind it.
        assert_eq!(oks, 60);
        assert_eq!(errs, 1);
        assert_eq!(d.stats().checksum_failures, 1);
    }

    #[test]
    fn cola_a_split_garbage_back_to_back() {
        let mut d = Deframer::new(Dialect::ColaA, DEFAULT_MAX_TELEGRAM);
        let stream = b"xx\x02sAN Run 1\x03\r\n\x02sEA LMDscandata 1\x03\x02sRA STlms 7\x03";
        let mut got = Vec::new();
        for &b in stream.iter() {
            d.push(&[b]);
            got.extend(drain(&mut d));
        }
        assert_eq!(
            got,
            [
                Ok(b"sAN Run 1".to_vec()),
                Ok(b"sEA LMDscandata 1".to_vec()),
                Ok(b"sRA STlms 7".to_vec())
            ]
        );
        assert_eq!(d.stats().bytes_skipped, 4);
        // All in one chunk gives the same.
        let mut d2 = Deframer::new(Dialect::ColaA, DEFAULT_MAX_TELEGRAM);
        d2.push(stream);
        assert_eq!(drain(&mut d2), got);
        assert_eq!(d2.stats(), d.stats());
    }

    #[test]
    fn cola_a_stx_inside_telegram_restarts_it() {
        let mut d = Deframer::new(Dialect::ColaA, DEFAULT_MAX_TELEGRAM);
        d.push(b"\x02sAN Ru\x02sAN Run 1\x03");
        assert_eq!(drain(&mut d), [Ok(b"sAN Run 1".to_vec())]);
        assert_eq!(d.stats().bytes_skipped, 7);
    }

    #[test]
    fn cola_a_unterminated_is_dropped_with_bounded_memory() {
        let mut d = Deframer::new(Dialect::ColaA, 16);
        d.push(b"\x02sSN LMDscandata 1 2 3 4 5 6");
        let got = drain(&mut d);
        assert_eq!(
            got,
            [Err(FrameError::Unterminated {
                len_at_least: 27,
                max: 16
            })]
        );
        d.push(b" 7 8 9\x03\x02sAN Run 1\x03");
        assert_eq!(drain(&mut d), [Ok(b"sAN Run 1".to_vec())]);
        assert_eq!(d.stats().oversize, 1);
        assert_eq!(d.stats().telegrams, 1);
        // A complete but oversize telegram in one chunk is dropped too.
        d.push(b"\x02sSN LMDscandata 1 2 3 4 5 6\x03\x02sAN Run 1\x03");
        let got = drain(&mut d);
        assert!(matches!(got[0], Err(FrameError::Unterminated { .. })));
        assert_eq!(got[1], Ok(b"sAN Run 1".to_vec()));
    }

    #[test]
    fn empty_pushes_and_clear() {
        let mut d = Deframer::new(Dialect::ColaB, DEFAULT_MAX_TELEGRAM);
        d.push(&[]);
        assert!(d.next_telegram().is_none());
        d.push(&LOGIN_B[..10]);
        assert!(d.next_telegram().is_none());
        assert_eq!(d.buffered(), 10);
        d.clear();
        assert_eq!(d.buffered(), 0);
        d.push(LOGIN_B);
        assert!(matches!(d.next_telegram(), Some(Ok(_))));
    }
}
