//! A streaming deframer: arbitrary chunks of serial bytes in, checked frames out.
//!
//! The deframer keeps at most one frame's worth (255 bytes) of input. It looks for STX, reads
//! the length byte, waits for that many bytes and checks the BCC. A candidate that fails
//! (length byte below 5, mode or function not printable ASCII, BCC mismatch) costs exactly its
//! STX byte: scanning resumes at the next byte, so a real frame that started inside a false
//! candidate (a 0x02 in line noise or in another frame's data) is still found. This is the
//! resynchronisation Player's `Nav200::ReadFromNav200` does, plus the early ASCII check.
//!
//! There is no clock here. A reader that knows the line has gone quiet (a read timeout) may
//! call [`Deframer::discard_partial`] so that a half-received frame does not delay the next.

use crate::frame::{Code, FOOTER_LEN};
use crate::frame::{FrameBuf, FrameError, MAX_FRAME_LEN, MIN_FRAME_LEN, STX, bcc};

/// Running totals kept by a [`Deframer`], for the reader to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeframerStats {
    /// Frames that passed every check.
    pub frames: u64,
    /// Candidates whose BCC did not match.
    pub bcc_errors: u64,
    /// Candidates rejected on their header: length byte below 5, or mode/function bytes not
    /// printable ASCII.
    pub header_errors: u64,
    /// Input bytes that ended up in no good frame: garbage before an STX, the STX of every
    /// rejected candidate, and bytes dropped by [`Deframer::discard_partial`].
    pub discarded_bytes: u64,
    /// Good frames that were found while a [`Frames`] iterator was being dropped before it
    /// was exhausted, and so never reached the caller.
    pub dropped_frames: u64,
}

/// Streaming NAV200 deframer with a fixed 255-byte buffer.
///
/// ```
/// use agv_nav200::Deframer;
/// let mut deframer = Deframer::new();
/// let mut frames = Vec::new();
/// // Line noise, then a PP request split over two reads.
/// for chunk in [&[0xFF, 0x02, 0x00, 0x02, 0x05][..], &[0x50, 0x50, 0x07][..]] {
///     for item in deframer.push(chunk) {
///         match item {
///             Ok(frame) => frames.push(frame),
///             Err(e) => eprintln!("{e}"), // e.g. "NAV200 frame: length byte 0 is below ..."
///         }
///     }
/// }
/// assert_eq!(frames.len(), 1);
/// assert_eq!(frames[0].as_bytes(), &[0x02, 0x05, 0x50, 0x50, 0x07]);
/// assert_eq!(deframer.stats().discarded_bytes, 3);
/// ```
#[derive(Debug, Clone)]
pub struct Deframer {
    buf: [u8; MAX_FRAME_LEN],
    len: usize,
    stats: DeframerStats,
}

impl Default for Deframer {
    fn default() -> Self {
        Self::new()
    }
}

impl Deframer {
    /// An empty deframer.
    pub const fn new() -> Self {
        Deframer {
            buf: [0; MAX_FRAME_LEN],
            len: 0,
            stats: DeframerStats {
                frames: 0,
                bcc_errors: 0,
                header_errors: 0,
                discarded_bytes: 0,
                dropped_frames: 0,
            },
        }
    }

    /// Feeds `input` and returns an iterator over the frames (and rejected candidates) it
    /// completes. Bytes of an incomplete frame stay buffered for the next call.
    ///
    /// Exhaust the iterator. If it is dropped early, the rest of `input` is still consumed
    /// (so the stream stays in sync) but the good frames found then are lost and counted in
    /// [`DeframerStats::dropped_frames`].
    pub fn push<'d, 'i>(&'d mut self, input: &'i [u8]) -> Frames<'d, 'i> {
        Frames {
            deframer: self,
            input,
        }
    }

    /// The low-level step under [`push`](Self::push): consumes bytes of `input` until one
    /// frame or rejected candidate is complete, and returns how many bytes it consumed and
    /// what it found. `(input.len(), None)` means everything was consumed and no frame is
    /// complete yet. Call again with the unconsumed rest (possibly empty: frames can already
    /// be buffered) until it returns `None`.
    pub fn feed(&mut self, input: &[u8]) -> (usize, Option<Result<FrameBuf, FrameError>>) {
        let mut consumed = 0;
        loop {
            if let Some(item) = self.scan() {
                return (consumed, Some(item));
            }
            let rest = input.get(consumed..).unwrap_or(&[]);
            if rest.is_empty() {
                return (consumed, None);
            }
            // `scan` returning None leaves at most a strict prefix of one frame buffered, so
            // there is room for at least one more byte.
            let room = MAX_FRAME_LEN.saturating_sub(self.len);
            let n = room.min(rest.len());
            if n == 0 {
                // Unreachable by the argument above; drop the buffer rather than loop.
                self.discard_partial();
                continue;
            }
            if let (Some(dst), Some(src)) =
                (self.buf.get_mut(self.len..self.len + n), rest.get(..n))
            {
                dst.copy_from_slice(src);
            }
            self.len += n;
            consumed += n;
        }
    }

    /// Drops a partially received frame (for example after a serial read timeout), counting
    /// its bytes as discarded.
    pub fn discard_partial(&mut self) {
        self.stats.discarded_bytes += self.len as u64;
        self.len = 0;
    }

    /// Number of bytes buffered (an incomplete frame, or frames not yet taken).
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// The running totals.
    pub fn stats(&self) -> DeframerStats {
        self.stats
    }

    /// Sets the running totals to zero (the buffer is kept).
    pub fn reset_stats(&mut self) {
        self.stats = DeframerStats::default();
    }

    /// Removes the first `n` buffered bytes.
    fn drop_front(&mut self, n: usize) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }

    /// Rejects the candidate at the front: its STX is discarded, scanning resumes after it.
    fn reject(&mut self, error: FrameError) -> Option<Result<FrameBuf, FrameError>> {
        match error {
            FrameError::BadBcc { .. } => self.stats.bcc_errors += 1,
            _ => self.stats.header_errors += 1,
        }
        self.stats.discarded_bytes += 1;
        self.drop_front(1);
        Some(Err(error))
    }

    /// Looks at the buffer and returns the first complete frame or rejected candidate.
    fn scan(&mut self) -> Option<Result<FrameBuf, FrameError>> {
        loop {
            let buffered = self.buf.get(..self.len).unwrap_or(&[]);
            let first = *buffered.first()?;
            if first != STX {
                let skip = buffered
                    .iter()
                    .position(|&b| b == STX)
                    .unwrap_or(buffered.len());
                self.stats.discarded_bytes += skip as u64;
                self.drop_front(skip);
                continue;
            }
            let &length = buffered.get(1)?;
            if usize::from(length) < MIN_FRAME_LEN {
                return self.reject(FrameError::BadLength { length });
            }
            let mode = buffered.get(2).copied();
            let function = buffered.get(3).copied();
            let printable = |b: Option<u8>| b.is_none_or(|b| b.is_ascii_graphic());
            if !printable(mode) || !printable(function) {
                return self.reject(FrameError::BadCode {
                    code: Code::new(mode.unwrap_or(0), function.unwrap_or(0)),
                });
            }
            let frame_len = usize::from(length);
            let frame = buffered.get(..frame_len)?;
            let body = frame.get(..frame_len - FOOTER_LEN).unwrap_or(&[]);
            let got = frame.last().copied().unwrap_or(0);
            let want = bcc(body);
            if got != want {
                return self.reject(FrameError::BadBcc { got, want });
            }
            let out = FrameBuf::from_slice(frame);
            self.drop_front(frame_len);
            self.stats.frames += 1;
            // `from_slice` only fails above 255 bytes, which `frame_len` cannot exceed.
            return out.map(Ok);
        }
    }
}

/// Iterator returned by [`Deframer::push`]: each item is a checked frame or the error that
/// made the deframer reject a candidate (it has already resynchronised).
#[must_use = "frames are only produced while the iterator is advanced"]
pub struct Frames<'d, 'i> {
    deframer: &'d mut Deframer,
    input: &'i [u8],
}

impl Iterator for Frames<'_, '_> {
    type Item = Result<FrameBuf, FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        let (n, item) = self.deframer.feed(self.input);
        self.input = self.input.get(n..).unwrap_or(&[]);
        item
    }
}

impl Drop for Frames<'_, '_> {
    fn drop(&mut self) {
        while let Some(item) = self.next() {
            if item.is_ok() {
                self.deframer.stats.dropped_frames += 1;
            }
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    static SA: [u8; 5] = [0x02, 0x05, 0x53, 0x41, 0x15];
    static PP: [u8; 5] = [0x02, 0x05, 0x50, 0x50, 0x07];
    static PN1: [u8; 6] = [0x02, 0x06, 0x50, 0x4E, 0x01, 0x1B];

    fn collect(d: &mut Deframer, input: &[u8]) -> (Vec<Vec<u8>>, Vec<FrameError>) {
        let mut frames = Vec::new();
        let mut errors = Vec::new();
        for item in d.push(input) {
            match item {
                Ok(f) => frames.push(f.as_bytes().to_vec()),
                Err(e) => errors.push(e),
            }
        }
        (frames, errors)
    }

    #[test]
    fn test_single_frame() {
        let mut d = Deframer::new();
        let (frames, errors) = collect(&mut d, &PP);
        assert_eq!(frames, vec![PP.to_vec()]);
        assert!(errors.is_empty());
        assert_eq!(d.buffered(), 0);
        assert_eq!(
            d.stats(),
            DeframerStats {
                frames: 1,
                ..Default::default()
            }
        );
    }

    #[test]
    fn test_back_to_back() {
        let mut d = Deframer::new();
        let input: Vec<u8> = [&SA[..], &PP[..], &PN1[..]].concat();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames, vec![SA.to_vec(), PP.to_vec(), PN1.to_vec()]);
        assert!(errors.is_empty());
        assert_eq!(d.stats().frames, 3);
        assert_eq!(d.stats().discarded_bytes, 0);
    }

    #[test]
    fn test_one_byte_chunks() {
        let mut d = Deframer::new();
        let input: Vec<u8> = [&SA[..], &PP[..], &PN1[..]].concat();
        let mut frames = Vec::new();
        for b in &input {
            for item in d.push(core::slice::from_ref(b)) {
                frames.push(item.unwrap().as_bytes().to_vec());
            }
        }
        assert_eq!(frames, vec![SA.to_vec(), PP.to_vec(), PN1.to_vec()]);
    }

    #[test]
    fn test_every_split_point() {
        let input: Vec<u8> = [&SA[..], &PN1[..], &PP[..]].concat();
        for split in 0..=input.len() {
            let mut d = Deframer::new();
            let (mut frames, errors) = collect(&mut d, &input[..split]);
            let (more, more_errors) = collect(&mut d, &input[split..]);
            frames.extend(more);
            assert_eq!(
                frames,
                vec![SA.to_vec(), PN1.to_vec(), PP.to_vec()],
                "{split}"
            );
            assert!(errors.is_empty() && more_errors.is_empty());
        }
    }

    #[test]
    fn test_garbage_before_and_between() {
        let mut d = Deframer::new();
        let input: Vec<u8> = [
            &[0x00, 0xFF, 0x41, 0x42][..],
            &SA[..],
            &[0x55, 0x66][..],
            &PP[..],
        ]
        .concat();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames, vec![SA.to_vec(), PP.to_vec()]);
        assert!(errors.is_empty());
        assert_eq!(d.stats().discarded_bytes, 6);
    }

    #[test]
    fn test_bad_bcc_counted_then_recovery() {
        let mut d = Deframer::new();
        let mut bad = PP;
        bad[4] = 0x1F;
        let input: Vec<u8> = [&bad[..], &PP[..]].concat();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames, vec![PP.to_vec()]);
        assert_eq!(
            errors,
            vec![FrameError::BadBcc {
                got: 0x1F,
                want: 0x07
            }]
        );
        let stats = d.stats();
        assert_eq!(stats.bcc_errors, 1);
        assert_eq!(stats.frames, 1);
        // The rejected candidate's 5 bytes: its STX, then 4 bytes skipped looking for STX.
        assert_eq!(stats.discarded_bytes, 5);
    }

    #[test]
    fn test_false_stx_with_long_length_does_not_hide_frames() {
        // A stray 0x02 whose "length" byte is 0x20 swallows the real frames that follow until
        // 32 bytes are buffered; the BCC then fails and rescanning finds them.
        let mut input = vec![0x02, 0x20, 0x41, 0x41];
        for _ in 0..6 {
            input.extend_from_slice(&PP);
        }
        input.extend_from_slice(&[0x00; 8]);
        let mut d = Deframer::new();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames.len(), 6);
        assert!(matches!(errors[..], [FrameError::BadBcc { .. }]));
    }

    #[test]
    fn test_bad_header_rejected_early() {
        let mut d = Deframer::new();
        // STX, length 3 (too small), then a good frame.
        let input: Vec<u8> = [&[0x02, 0x03][..], &SA[..]].concat();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames, vec![SA.to_vec()]);
        assert_eq!(errors, vec![FrameError::BadLength { length: 3 }]);
        // STX, length 9, mode 0x00: not ASCII, rejected before 9 bytes arrive.
        let (frames, errors) = collect(&mut d, &[0x02, 0x09, 0x00]);
        assert!(frames.is_empty());
        assert_eq!(
            errors,
            vec![FrameError::BadCode {
                code: Code::new(0x00, 0x00)
            }]
        );
        assert_eq!(d.stats().header_errors, 2);
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn test_stx_as_length_byte() {
        // 0x02 0x02 ...: the first STX has length 2 (rejected), the second starts a frame.
        let mut d = Deframer::new();
        let input: Vec<u8> = [&[0x02][..], &SA[..]].concat();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames, vec![SA.to_vec()]);
        assert_eq!(errors, vec![FrameError::BadLength { length: 2 }]);
    }

    #[test]
    fn test_max_length_frame_and_bounded_buffer() {
        let mut frame = vec![0x02, 0xFF, b'U', b'R'];
        frame.extend((0..250).map(|i| i as u8 | 0x80));
        frame.push(bcc(&frame));
        assert_eq!(frame.len(), 255);
        let mut d = Deframer::new();
        let input: Vec<u8> = [&frame[..], &frame[..], &[0xEE; 1000][..]].concat();
        let (frames, errors) = collect(&mut d, &input);
        assert_eq!(frames, vec![frame.clone(), frame]);
        assert!(errors.is_empty());
        assert_eq!(d.buffered(), 0);
        assert_eq!(d.stats().discarded_bytes, 1000);
    }

    #[test]
    fn test_partial_kept_across_pushes_and_discard() {
        let mut d = Deframer::new();
        assert!(collect(&mut d, &PN1[..3]).0.is_empty());
        assert_eq!(d.buffered(), 3);
        d.discard_partial();
        assert_eq!(d.buffered(), 0);
        assert_eq!(d.stats().discarded_bytes, 3);
        let (frames, _) = collect(&mut d, &PP);
        assert_eq!(frames, vec![PP.to_vec()]);
    }

    #[test]
    fn test_drop_early_counts_dropped_frames() {
        let mut d = Deframer::new();
        let input: Vec<u8> = [&SA[..], &PP[..], &PN1[..]].concat();
        let mut it = d.push(&input);
        assert!(it.next().unwrap().is_ok());
        drop(it);
        assert_eq!(d.stats().frames, 3);
        assert_eq!(d.stats().dropped_frames, 2);
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn test_feed_low_level() {
        let mut d = Deframer::new();
        let input: Vec<u8> = [&SA[..], &PP[..3]].concat();
        let (n, item) = d.feed(&input);
        assert_eq!(n, input.len(), "all bytes fit in the buffer at once");
        assert_eq!(item.unwrap().unwrap().as_bytes(), &SA);
        assert_eq!(d.feed(&[]), (0, None));
        let (n, item) = d.feed(&PP[3..]);
        assert_eq!(n, 2);
        assert_eq!(item.unwrap().unwrap().as_bytes(), &PP);
    }
}
