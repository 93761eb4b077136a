//! SYNC, COB-ID 0x080: DLC 0, or DLC 1 with a counter 1..=240 (CiA 301, when the
//! synchronous counter overflow value 0x1019 is set).
//!
//! [`SyncProducer`] is the master's side: it yields the next SYNC to send, counting.

use core::fmt;

use crate::cob::SYNC_COB_ID;
use crate::frame::Frame;

/// Largest SYNC counter value (and largest counter overflow value) allowed by CiA 301.
pub const MAX_SYNC_COUNTER: u8 = 240;

/// A SYNC message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Sync {
    counter: Option<u8>,
}

/// Why a frame is not a valid SYNC, or a counter is out of range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncError {
    /// The identifier is not 0x080.
    WrongCobId {
        /// The identifier received.
        id: u16,
    },
    /// DLC is neither 0 nor 1.
    Length {
        /// The DLC received.
        len: u8,
    },
    /// The counter byte is 0 or above 240.
    CounterOutOfRange {
        /// The counter byte.
        counter: u8,
    },
}

impl fmt::Display for SyncError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SyncError::WrongCobId { id } => write!(f, "SYNC: COB-ID 0x{id:03X}, want 0x080"),
            SyncError::Length { len } => {
                write!(f, "SYNC: DLC {len}, want 0 (no counter) or 1 (counter)")
            }
            SyncError::CounterOutOfRange { counter } => {
                write!(f, "SYNC: counter {counter} (byte 0) outside 1..=240")
            }
        }
    }
}

impl core::error::Error for SyncError {}

impl Sync {
    /// A SYNC without counter (DLC 0).
    pub const fn without_counter() -> Self {
        Sync { counter: None }
    }

    /// A SYNC with a counter; fails outside 1..=240.
    pub const fn with_counter(counter: u8) -> Result<Self, SyncError> {
        if counter >= 1 && counter <= MAX_SYNC_COUNTER {
            Ok(Sync {
                counter: Some(counter),
            })
        } else {
            Err(SyncError::CounterOutOfRange { counter })
        }
    }

    /// The counter, `None` for a SYNC without counter.
    pub const fn counter(&self) -> Option<u8> {
        self.counter
    }

    /// Parses a SYNC frame.
    pub fn parse(frame: &Frame) -> Result<Self, SyncError> {
        if frame.id() != SYNC_COB_ID {
            return Err(SyncError::WrongCobId { id: frame.id() });
        }
        match frame.len() {
            0 => Ok(Sync::without_counter()),
            1 => Sync::with_counter(frame.raw_data()[0]),
            len => Err(SyncError::Length { len }),
        }
    }

    /// The frame of this SYNC.
    pub fn emit(&self) -> Frame {
        match self.counter {
            None => Frame::from_raw(SYNC_COB_ID, 0, [0; 8]),
            Some(c) => Frame::from_raw(SYNC_COB_ID, 1, [c, 0, 0, 0, 0, 0, 0, 0]),
        }
    }
}

/// The SYNC producer of the master: counts 1, 2, ..., `overflow`, 1, ... (CiA 301 object
/// 0x1019), or sends SYNC without counter when `overflow` is 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncProducer {
    overflow: u8,
    next: u8,
}

impl SyncProducer {
    /// A producer with counter overflow value `overflow`: 0 for no counter, 2..=240 for a
    /// counter. 1 and values above 240 are reserved by CiA 301 and fail.
    pub const fn new(overflow: u8) -> Result<Self, SyncError> {
        if overflow == 0 || (overflow >= 2 && overflow <= MAX_SYNC_COUNTER) {
            Ok(SyncProducer { overflow, next: 1 })
        } else {
            Err(SyncError::CounterOutOfRange { counter: overflow })
        }
    }

    /// The next SYNC to send.
    pub fn next_sync(&mut self) -> Sync {
        if self.overflow == 0 {
            return Sync::without_counter();
        }
        let c = self.next;
        self.next = if c >= self.overflow { 1 } else { c + 1 };
        Sync { counter: Some(c) }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_parse_emit_without_counter() {
        let f = Frame::new(0x080, &[]).unwrap();
        assert_eq!(Sync::parse(&f), Ok(Sync::without_counter()));
        assert_eq!(Sync::without_counter().emit(), f);
        assert_eq!(f.to_string(), "080#");
    }

    // SYNC with counter 5: `080#05`.
    #[test]
    fn test_parse_emit_with_counter() {
        let f = Frame::new(0x080, &[0x05]).unwrap();
        let s = Sync::with_counter(5).unwrap();
        assert_eq!(Sync::parse(&f), Ok(s));
        assert_eq!(s.emit(), f);
        assert_eq!(s.emit().to_string(), "080#05");
        assert_eq!(s.counter(), Some(5));
        let f240 = Frame::new(0x080, &[240]).unwrap();
        assert_eq!(Sync::parse(&f240).unwrap().counter(), Some(240));
    }

    #[test]
    fn test_errors() {
        let p = |id, d: &[u8]| Sync::parse(&Frame::new(id, d).unwrap());
        assert_eq!(p(0x081, &[]), Err(SyncError::WrongCobId { id: 0x081 }));
        assert_eq!(p(0x080, &[1, 2]), Err(SyncError::Length { len: 2 }));
        assert_eq!(
            p(0x080, &[0]),
            Err(SyncError::CounterOutOfRange { counter: 0 })
        );
        assert_eq!(
            p(0x080, &[241]),
            Err(SyncError::CounterOutOfRange { counter: 241 })
        );
        assert_eq!(
            SyncError::CounterOutOfRange { counter: 0 }.to_string(),
            "SYNC: counter 0 (byte 0) outside 1..=240"
        );
    }

    #[test]
    fn test_producer() {
        let mut p = SyncProducer::new(3).unwrap();
        let got: Vec<_> = (0..7).map(|_| p.next_sync().counter()).collect();
        assert_eq!(
            got,
            [
                Some(1),
                Some(2),
                Some(3),
                Some(1),
                Some(2),
                Some(3),
                Some(1)
            ]
        );
        let mut none = SyncProducer::new(0).unwrap();
        assert_eq!(none.next_sync(), Sync::without_counter());
        assert!(SyncProducer::new(1).is_err());
        assert!(SyncProducer::new(241).is_err());
        let mut full = SyncProducer::new(240).unwrap();
        for i in 1..=240u8 {
            assert_eq!(full.next_sync().counter(), Some(i));
        }
        assert_eq!(full.next_sync().counter(), Some(1));
    }
}
