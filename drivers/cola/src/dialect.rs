//! The two CoLa dialects and auto-detection.

use core::fmt;

use crate::codec::STX;

/// Which CoLa dialect a byte stream speaks.
///
/// An LMS1xx speaks one dialect per port at a time; it is switched with
/// `sWN EIHstCola 0` (CoLa-A) / `1` (CoLa-B), see [`Telegram::SetColaDialect`](crate::Telegram::SetColaDialect).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dialect {
    /// CoLa-A: `0x02`, ASCII tokens separated by single spaces, `0x03`. No length, no checksum.
    ColaA,
    /// CoLa-B: `02 02 02 02`, u32 big-endian payload length, payload (`"<type> <name> "` then
    /// big-endian binary parameters), one XOR-of-payload checksum byte.
    ColaB,
}

impl Dialect {
    /// `"CoLa-A"` or `"CoLa-B"`.
    pub fn name(self) -> &'static str {
        match self {
            Dialect::ColaA => "CoLa-A",
            Dialect::ColaB => "CoLa-B",
        }
    }

    /// Guesses the dialect of a raw capture (e.g. the first bytes read from a socket).
    ///
    /// Looks at each STX (`0x02`) in turn, skipping leading garbage: `02 02 02 02` is CoLa-B,
    /// `02` followed by ASCII `s` (every SOPAS command type starts with `s`) is CoLa-A.
    /// Returns `None` if no STX is followed by either (e.g. the capture is too short).
    ///
    /// ```
    /// use agv_cola::Dialect;
    /// assert_eq!(Dialect::detect(b"\x02\x02\x02\x02\x00\x00\x00\x0fsRN LMDscandata\x05"), Some(Dialect::ColaB));
    /// assert_eq!(Dialect::detect(b"noise\x02sRA STlms 7\x03"), Some(Dialect::ColaA));
    /// assert_eq!(Dialect::detect(b"\x02\x02"), None);
    /// ```
    pub fn detect(capture: &[u8]) -> Option<Dialect> {
        let mut rest = capture;
        while let Some(i) = rest.iter().position(|&b| b == STX) {
            let here = rest.get(i..).unwrap_or(&[]);
            if here.starts_with(&[STX; 4]) {
                return Some(Dialect::ColaB);
            }
            if here.get(1) == Some(&b's') {
                return Some(Dialect::ColaA);
            }
            rest = here.get(1..).unwrap_or(&[]);
        }
        None
    }
}

impl fmt::Display for Dialect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn detect_cola_b_from_capture_start() {
        let frame = b"\x02\x02\x02\x02\x00\x00\x00\x17sMN SetAccessMode \x03\xF4\x72\x47\x44\xB3";
        assert_eq!(Dialect::detect(frame), Some(Dialect::ColaB));
    }

    #[test]
    fn detect_cola_a_after_garbage_and_stray_stx() {
        assert_eq!(
            Dialect::detect(b"\xff\x00\x02\x02sAN Run 1\x03"),
            Some(Dialect::ColaA)
        );
    }

    #[test]
    fn detect_undecidable() {
        assert_eq!(Dialect::detect(b""), None);
        assert_eq!(Dialect::detect(b"hello"), None);
        assert_eq!(Dialect::detect(b"\x02\x02\x02"), None);
        assert_eq!(Dialect::detect(b"\x02x"), None);
    }
}
