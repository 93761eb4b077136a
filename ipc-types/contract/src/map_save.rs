//! Saving the estimator's landmark map on request (`agv map save`): the request and its
//! answer.
//!
//! The estimator writes its confirmed landmarks to the file its configuration names
//! (`estimator.save_map_file`), the same file and format as on a clean stop; a request
//! names no path, so nothing on the bus can make the estimator write anywhere else.

use crate::Header;
use crate::assert_layout;

/// Bytes of a path a [`MapSaveResult`] carries (a longer one is cut at a character
/// boundary).
pub const MAP_SAVE_PATH_BYTES: usize = 256;
/// Bytes of the error text a [`MapSaveResult`] carries.
pub const MAP_SAVE_ERROR_BYTES: usize = 192;

sample! {
    /// A request to the estimator to write its landmark map now. Answered by one
    /// [`MapSaveResult`] with the same `request_id`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct MapSaveRequest {
        /// Common header.
        pub header: Header,
        /// Chosen by the sender, echoed in the answer.
        pub request_id: u64,
    }
}
assert_layout!(MapSaveRequest, size = 32, align = 8, { header: 0, request_id: 24 });

code_enum! {
    /// What became of a [`MapSaveRequest`].
    MapSaveOutcome {
        /// Written: [`MapSaveResult::landmarks`] confirmed landmarks to
        /// [`MapSaveResult::path`] (a temporary file renamed over it).
        Saved = 0,
        /// Nothing written: `estimator.save_map_file` is empty (always so localising: the
        /// map is the file it was loaded from and does not change).
        NotConfigured = 1,
        /// The write failed ([`MapSaveResult::error`] says why); a previous file at the
        /// path is left as it was.
        Failed = 2,
        /// Nothing written: the previous request's file is still being written. Ask again.
        Busy = 3,
    }
}

sample! {
    /// The estimator's answer to a [`MapSaveRequest`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct MapSaveResult {
        /// Common header; `origin_ns` is the request's `stamp_ns`.
        pub header: Header,
        /// The request's `request_id`.
        pub request_id: u64,
        /// Confirmed landmarks written (with [`MapSaveOutcome::Saved`]).
        pub landmarks: u32,
        /// [`MapSaveOutcome`] code.
        pub outcome: u8,
        /// 1 when the path was longer than [`MAP_SAVE_PATH_BYTES`] and `path_bytes` holds
        /// its beginning only.
        pub path_cut: u8,
        /// Bytes of `path` used.
        pub path_len: u16,
        /// Bytes of `error` used.
        pub error_len: u16,
        /// Explicit padding, always zero.
        pub _reserved2: [u8; 6],
        /// The file written or tried, UTF-8 (`path_len` bytes; empty when not configured).
        pub path_bytes: [u8; MAP_SAVE_PATH_BYTES],
        /// Why the write failed, UTF-8 (`error_len` bytes).
        pub error_bytes: [u8; MAP_SAVE_ERROR_BYTES],
    }
}
assert_layout!(MapSaveResult, size = 496, align = 8, {
    header: 0, request_id: 24, landmarks: 32, outcome: 36, path_cut: 37, path_len: 38, error_len: 40,
    path_bytes: 48, error_bytes: 304
});

impl Default for MapSaveResult {
    fn default() -> Self {
        MapSaveResult {
            header: Header::default(),
            request_id: 0,
            landmarks: 0,
            outcome: MapSaveOutcome::Saved.code(),
            path_cut: 0,
            path_len: 0,
            error_len: 0,
            _reserved2: [0; 6],
            path_bytes: [0; MAP_SAVE_PATH_BYTES],
            error_bytes: [0; MAP_SAVE_ERROR_BYTES],
        }
    }
}

impl MapSaveResult {
    /// The outcome, `None` for an unknown code.
    pub fn outcome(&self) -> Option<MapSaveOutcome> {
        MapSaveOutcome::from_code(self.outcome)
    }

    /// The path written or tried (invalid UTF-8, which our writer never produces, is
    /// replaced, a corrupt length clamped).
    pub fn path(&self) -> String {
        text(&self.path_bytes, self.path_len)
    }

    /// The error text (empty unless [`MapSaveOutcome::Failed`]).
    pub fn error(&self) -> String {
        text(&self.error_bytes, self.error_len)
    }

    /// Sets the path, cut at a character boundary to [`MAP_SAVE_PATH_BYTES`] (and then
    /// marked: [`MapSaveResult::path_was_cut`]).
    pub fn set_path(&mut self, path: &str) {
        self.path_len = put(&mut self.path_bytes, path);
        self.path_cut = u8::from(usize::from(self.path_len) < path.len());
    }

    /// True when [`MapSaveResult::path`] is the beginning of a longer path.
    pub fn path_was_cut(&self) -> bool {
        self.path_cut != 0
    }

    /// Sets the error text, cut at a character boundary to [`MAP_SAVE_ERROR_BYTES`].
    pub fn set_error(&mut self, error: &str) {
        self.error_len = put(&mut self.error_bytes, error);
    }
}

fn text(bytes: &[u8], len: u16) -> String {
    let used = &bytes[..usize::from(len).min(bytes.len())];
    String::from_utf8_lossy(used).into_owned()
}

fn put(slot: &mut [u8], s: &str) -> u16 {
    let mut n = s.len().min(slot.len());
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    slot.fill(0);
    slot[..n].copy_from_slice(&s.as_bytes()[..n]);
    n as u16
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn texts_round_trip_and_are_cut_at_a_character_boundary() {
        let mut r = MapSaveResult::default();
        r.set_path("/var/lib/agv/hall.map");
        assert_eq!(r.path(), "/var/lib/agv/hall.map");
        assert!(!r.path_was_cut());
        // 255 ASCII bytes and a two-byte character: the character does not fit.
        let long = format!("{}é", "a".repeat(MAP_SAVE_PATH_BYTES - 1));
        r.set_path(&long);
        assert_eq!(usize::from(r.path_len), MAP_SAVE_PATH_BYTES - 1);
        assert_eq!(r.path(), "a".repeat(MAP_SAVE_PATH_BYTES - 1));
        assert!(r.path_was_cut());
        r.set_error("permission denied");
        assert_eq!(r.error(), "permission denied");
        r.set_error("");
        assert_eq!(r.error(), "");
        assert!(r.error_bytes.iter().all(|&b| b == 0));
    }

    #[test]
    fn a_corrupt_length_or_code_is_not_trusted() {
        let mut r = MapSaveResult {
            path_len: u16::MAX,
            ..MapSaveResult::default()
        };
        assert_eq!(r.path().len(), MAP_SAVE_PATH_BYTES);
        r.outcome = 42;
        assert_eq!(r.outcome(), None);
        for o in MapSaveOutcome::ALL {
            assert_eq!(MapSaveOutcome::from_code(o.code()), Some(*o));
        }
    }
}
