//! The classic CAN frame and SocketCAN error frames (sans-IO).

use core::fmt;

/// Set in a raw SocketCAN id word for a 29-bit (extended) id (`CAN_EFF_FLAG`).
pub const EFF_FLAG: u32 = 0x8000_0000;
/// Set in a raw SocketCAN id word for a remote frame (`CAN_RTR_FLAG`).
pub const RTR_FLAG: u32 = 0x4000_0000;
/// Set in a raw SocketCAN id word for an error frame (`CAN_ERR_FLAG`).
pub const ERR_FLAG: u32 = 0x2000_0000;
/// Largest 11-bit id.
pub const SFF_MAX: u32 = 0x7FF;
/// Largest 29-bit id.
pub const EFF_MAX: u32 = 0x1FFF_FFFF;

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A data frame.
    Data,
    /// A remote transmission request (no data; `len` is the requested length).
    Remote,
    /// A SocketCAN error frame: `id` holds the error class bits, `data` the details.
    Error,
}

/// One classic CAN frame (up to 8 data bytes).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: u32,
    extended: bool,
    kind: Kind,
    len: u8,
    data: [u8; 8],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The id does not fit its format (11 bits standard, 29 bits extended).
    IdOutOfRange {
        /// The id given.
        id: u32,
        /// Whether an extended id was asked for.
        extended: bool,
    },
    /// More than 8 data bytes.
    TooLong {
        /// The length given.
        len: usize,
    },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FrameError::IdOutOfRange {
                id,
                extended: false,
            } => {
                write!(f, "CAN id 0x{id:X} does not fit 11 bits (max 0x7FF)")
            }
            FrameError::IdOutOfRange { id, extended: true } => {
                write!(f, "CAN id 0x{id:X} does not fit 29 bits (max 0x1FFFFFFF)")
            }
            FrameError::TooLong { len } => {
                write!(
                    f,
                    "CAN frame of {len} data bytes (classic CAN carries at most 8)"
                )
            }
        }
    }
}

impl std::error::Error for FrameError {}

impl CanFrame {
    /// A data frame with a standard (11-bit) id.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(u32::from(id), false, Kind::Data, data)
    }

    /// A data frame with an extended (29-bit) id.
    pub fn new_extended(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(id, true, Kind::Data, data)
    }

    /// A remote frame requesting `len` bytes.
    pub fn new_remote(id: u32, extended: bool, len: u8) -> Result<Self, FrameError> {
        if len > 8 {
            return Err(FrameError::TooLong { len: len.into() });
        }
        let mut f = Self::with_id(id, extended, Kind::Remote, &[])?;
        f.len = len;
        Ok(f)
    }

    /// An error frame with the given class bits (the id word without `ERR_FLAG`) and data.
    pub fn new_error(class: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(class & EFF_MAX, true, Kind::Error, data)
    }

    fn with_id(id: u32, extended: bool, kind: Kind, data: &[u8]) -> Result<Self, FrameError> {
        let max = if extended { EFF_MAX } else { SFF_MAX };
        if id > max {
            return Err(FrameError::IdOutOfRange { id, extended });
        }
        if data.len() > 8 {
            return Err(FrameError::TooLong { len: data.len() });
        }
        let mut buf = [0; 8];
        buf[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            extended,
            kind,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// A frame from a raw SocketCAN id word (with `EFF`/`RTR`/`ERR` flags) and its data.
    pub fn from_raw(id_word: u32, data: &[u8]) -> Result<Self, FrameError> {
        if id_word & ERR_FLAG != 0 {
            return Self::new_error(id_word & EFF_MAX, data);
        }
        let extended = id_word & EFF_FLAG != 0;
        let id = if extended {
            id_word & EFF_MAX
        } else {
            id_word & SFF_MAX
        };
        if id_word & RTR_FLAG != 0 {
            let len = u8::try_from(data.len()).unwrap_or(u8::MAX);
            return Self::new_remote(id, extended, len);
        }
        Self::with_id(id, extended, Kind::Data, data)
    }

    /// The raw SocketCAN id word, flags included.
    pub fn raw_id(&self) -> u32 {
        let mut w = self.id;
        if self.extended && self.kind != Kind::Error {
            w |= EFF_FLAG;
        }
        match self.kind {
            Kind::Data => {}
            Kind::Remote => w |= RTR_FLAG,
            Kind::Error => w |= ERR_FLAG,
        }
        w
    }

    /// The id (11 or 29 bits; for an error frame, its class bits).
    pub fn id(&self) -> u32 {
        self.id
    }

    /// True for a 29-bit id.
    pub fn is_extended(&self) -> bool {
        self.extended
    }

    /// Data, remote or error.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Data length code: the number of data bytes (for a remote frame, the requested
    /// length).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// True when the frame carries no data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The data bytes (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        match self.kind {
            Kind::Remote => &[],
            _ => &self.data[..usize::from(self.len.min(8))],
        }
    }

    /// The decoded error report, for an error frame.
    pub fn bus_error(&self) -> Option<BusError> {
        (self.kind == Kind::Error).then(|| BusError::decode(self.id, self.data()))
    }
}

impl fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump's compact notation: `601#2B40600006000000`, `12345678#R`, error frames with
/// their 8-digit id word.
impl fmt::Display for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.extended || self.kind == Kind::Error {
            write!(f, "{:08X}#", self.raw_id() & !(EFF_FLAG | RTR_FLAG))?;
        } else {
            write!(f, "{:03X}#", self.id)?;
        }
        if self.kind == Kind::Remote {
            return write!(f, "R");
        }
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// Error classes of the id word of an error frame (`linux/can/error.h`).
pub mod err {
    /// TX timeout (by netdevice driver).
    pub const TX_TIMEOUT: u32 = 0x0001;
    /// Lost arbitration (`data[0]`: bit number).
    pub const LOSTARB: u32 = 0x0002;
    /// Controller problems (`data[1]`).
    pub const CRTL: u32 = 0x0004;
    /// Protocol violations (`data[2]`, `data[3]`).
    pub const PROT: u32 = 0x0008;
    /// Transceiver status (`data[4]`).
    pub const TRX: u32 = 0x0010;
    /// No ACK received on transmission.
    pub const ACK: u32 = 0x0020;
    /// Bus off.
    pub const BUSOFF: u32 = 0x0040;
    /// Bus error (may flood).
    pub const BUSERROR: u32 = 0x0080;
    /// Controller restarted.
    pub const RESTARTED: u32 = 0x0100;
    /// TX / RX error counters in `data[6]` / `data[7]`.
    pub const CNT: u32 = 0x0200;

    /// `data[1]`: RX buffer overflow.
    pub const CRTL_RX_OVERFLOW: u8 = 0x01;
    /// `data[1]`: TX buffer overflow.
    pub const CRTL_TX_OVERFLOW: u8 = 0x02;
    /// `data[1]`: reached warning level for RX errors.
    pub const CRTL_RX_WARNING: u8 = 0x04;
    /// `data[1]`: reached warning level for TX errors.
    pub const CRTL_TX_WARNING: u8 = 0x08;
    /// `data[1]`: reached error passive status RX.
    pub const CRTL_RX_PASSIVE: u8 = 0x10;
    /// `data[1]`: reached error passive status TX.
    pub const CRTL_TX_PASSIVE: u8 = 0x20;
    /// `data[1]`: recovered to error active state.
    pub const CRTL_ACTIVE: u8 = 0x40;
}

/// A SocketCAN error frame, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusError {
    /// The error class bits ([`err`]).
    pub class: u32,
    /// The controller went bus-off.
    pub bus_off: bool,
    /// The controller reached error passive (RX or TX).
    pub error_passive: bool,
    /// The controller reached the error warning level (RX or TX).
    pub error_warning: bool,
    /// The controller is back to error active.
    pub error_active: bool,
    /// A receive or transmit buffer overflowed.
    pub overflow: bool,
    /// No node acknowledged a transmission.
    pub no_ack: bool,
    /// The controller was restarted.
    pub restarted: bool,
    /// Transmit error counter, when reported.
    pub tx_error_counter: Option<u8>,
    /// Receive error counter, when reported.
    pub rx_error_counter: Option<u8>,
}

impl BusError {
    /// Decodes an error frame's class bits and data (missing data bytes read as 0).
    pub fn decode(class: u32, data: &[u8]) -> Self {
        let byte = |i: usize| data.get(i).copied().unwrap_or(0);
        let ctrl = if class & err::CRTL != 0 { byte(1) } else { 0 };
        let counters = class & err::CNT != 0;
        Self {
            class,
            bus_off: class & err::BUSOFF != 0,
            error_passive: ctrl & (err::CRTL_RX_PASSIVE | err::CRTL_TX_PASSIVE) != 0,
            error_warning: ctrl & (err::CRTL_RX_WARNING | err::CRTL_TX_WARNING) != 0,
            error_active: ctrl & err::CRTL_ACTIVE != 0,
            overflow: ctrl & (err::CRTL_RX_OVERFLOW | err::CRTL_TX_OVERFLOW) != 0,
            no_ack: class & err::ACK != 0,
            restarted: class & err::RESTARTED != 0,
            tx_error_counter: counters.then(|| byte(6)),
            rx_error_counter: counters.then(|| byte(7)),
        }
    }
}

impl fmt::Display for BusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<&str> = Vec::new();
        let flags = [
            (self.bus_off, "bus-off"),
            (self.error_passive, "error passive"),
            (self.error_warning, "error warning"),
            (self.error_active, "back to error active"),
            (self.overflow, "buffer overflow"),
            (self.no_ack, "no ACK"),
            (self.restarted, "controller restarted"),
            (self.class & err::PROT != 0, "protocol violation"),
            (self.class & err::TRX != 0, "transceiver error"),
            (self.class & err::LOSTARB != 0, "lost arbitration"),
            (self.class & err::TX_TIMEOUT != 0, "TX timeout"),
            (self.class & err::BUSERROR != 0, "bus error"),
        ];
        for (on, name) in flags {
            if on {
                parts.push(name);
            }
        }
        if parts.is_empty() {
            parts.push("error frame");
        }
        write!(f, "{} (class 0x{:03X}", parts.join(", "), self.class)?;
        if let (Some(tx), Some(rx)) = (self.tx_error_counter, self.rx_error_counter) {
            write!(f, ", TEC {tx}, REC {rx}")?;
        }
        write!(f, ")")
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn standard_and_extended_ids_are_checked() {
        assert!(CanFrame::new(0x7FF, &[]).is_ok());
        assert_eq!(
            CanFrame::new(0x800, &[]),
            Err(FrameError::IdOutOfRange {
                id: 0x800,
                extended: false
            })
        );
        assert!(CanFrame::new_extended(0x1FFF_FFFF, &[1]).is_ok());
        assert!(CanFrame::new_extended(0x2000_0000, &[1]).is_err());
        assert_eq!(
            CanFrame::new(1, &[0; 9]),
            Err(FrameError::TooLong { len: 9 })
        );
    }

    #[test]
    fn raw_id_words_round_trip() {
        let f = CanFrame::new(0x601, &[0x2B, 0x40, 0x60, 0, 6, 0, 0, 0]).unwrap();
        assert_eq!(f.raw_id(), 0x601);
        assert_eq!(f.to_string(), "601#2B40600006000000");
        let e = CanFrame::new_extended(0x1234_5678, &[0]).unwrap();
        assert_eq!(e.raw_id(), 0x9234_5678);
        assert_eq!(CanFrame::from_raw(e.raw_id(), e.data()).unwrap(), e);
        assert_eq!(e.to_string(), "12345678#00");
        let r = CanFrame::from_raw(0x123 | RTR_FLAG, &[0; 4]).unwrap();
        assert_eq!((r.kind(), r.len(), r.data()), (Kind::Remote, 4, &[][..]));
        assert_eq!(r.to_string(), "123#R");
    }

    #[test]
    fn error_frames_decode_bus_off_passive_and_counters() {
        let f = CanFrame::from_raw(
            ERR_FLAG | err::BUSOFF | err::CRTL | err::CNT,
            &[0, err::CRTL_TX_PASSIVE, 0, 0, 0, 0, 200, 12],
        )
        .unwrap();
        assert_eq!(f.kind(), Kind::Error);
        let e = f.bus_error().unwrap();
        assert!(e.bus_off && e.error_passive && !e.error_warning);
        assert_eq!(
            (e.tx_error_counter, e.rx_error_counter),
            (Some(200), Some(12))
        );
        assert_eq!(
            e.to_string(),
            "bus-off, error passive (class 0x244, TEC 200, REC 12)"
        );
        assert_eq!(f.to_string(), "20000244#002000000000C80C");
        // A truncated error frame decodes what it has.
        let e = BusError::decode(err::CRTL | err::CNT, &[]);
        assert_eq!(e.tx_error_counter, Some(0));
    }

    proptest! {
        #[test]
        fn any_raw_frame_parses_or_is_refused_without_panic(id in any::<u32>(), data in proptest::collection::vec(any::<u8>(), 0..12)) {
            if let Ok(f) = CanFrame::from_raw(id, &data) {
                prop_assert!(f.len() <= 8);
                let back = CanFrame::from_raw(f.raw_id(), if f.kind() == Kind::Remote { &data[..f.len().min(data.len())] } else { f.data() });
                prop_assert_eq!(back.map(|b| b.raw_id()), Ok(f.raw_id()));
            }
        }
    }
}
