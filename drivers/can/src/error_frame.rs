//! SocketCAN error frames (`linux/can/error.h`), decoded once for every user: the
//! transports' [`CanEvent::Error`](crate::CanEvent), the candump log's error frames and
//! `agv decode can`.
//!
//! An error frame is a frame with `CAN_ERR_FLAG` in its id word; the other id bits are the
//! error class ([`err`]), the 8 data bytes the details the class bits point at:
//! `CAN_ERR_LOSTARB` -> `data[0]` (bit number), `CAN_ERR_CRTL` -> `data[1]` (controller
//! status), `CAN_ERR_PROT` -> `data[2]` (violation type) and `data[3]` (location),
//! `CAN_ERR_TRX` -> `data[4]` (transceiver status), `CAN_ERR_CNT` -> `data[6]` / `data[7]`
//! (TX / RX error counters; the class bit exists since Linux 6.0). `data[5]` is
//! controller-specific. `CAN_ERR_TX_TIMEOUT`, `CAN_ERR_ACK`, `CAN_ERR_BUSOFF`,
//! `CAN_ERR_BUSERROR` and `CAN_ERR_RESTARTED` are flags without data.
//!
//! Decoding never fails and never panics: missing data bytes read as 0, unknown bits are
//! kept in [`BusError::class`] / [`BusError::data`] and named as hex in the text.

use core::fmt;

use crate::frame::CAN_MAX_DLEN;

/// The constants of `linux/can/error.h`, with the header's names and values.
pub mod err {
    /// Class (in the id): TX timeout, reported by the netdevice driver.
    pub const CAN_ERR_TX_TIMEOUT: u32 = 0x0000_0001;
    /// Class: lost arbitration; `data[0]` is the bit number.
    pub const CAN_ERR_LOSTARB: u32 = 0x0000_0002;
    /// Class: controller problems; `data[1]` holds `CAN_ERR_CRTL_*`.
    pub const CAN_ERR_CRTL: u32 = 0x0000_0004;
    /// Class: protocol violation; `data[2]` type (`CAN_ERR_PROT_*`), `data[3]` location.
    pub const CAN_ERR_PROT: u32 = 0x0000_0008;
    /// Class: transceiver status in `data[4]` (`CAN_ERR_TRX_*`).
    pub const CAN_ERR_TRX: u32 = 0x0000_0010;
    /// Class: no ACK received on transmission.
    pub const CAN_ERR_ACK: u32 = 0x0000_0020;
    /// Class: bus off.
    pub const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
    /// Class: bus error (may flood).
    pub const CAN_ERR_BUSERROR: u32 = 0x0000_0080;
    /// Class: controller restarted.
    pub const CAN_ERR_RESTARTED: u32 = 0x0000_0100;
    /// Class: error counters valid, TX in `data[6]`, RX in `data[7]` (Linux 6.0).
    pub const CAN_ERR_CNT: u32 = 0x0000_0200;
    /// All class bits the header defines.
    pub const CAN_ERR_CLASSES: u32 = 0x0000_03FF;

    /// `data[0]`: arbitration lost at an unspecified bit (else the bit number).
    pub const CAN_ERR_LOSTARB_UNSPEC: u8 = 0x00;

    /// `data[1]`: unspecified.
    pub const CAN_ERR_CRTL_UNSPEC: u8 = 0x00;
    /// `data[1]`: RX buffer overflow.
    pub const CAN_ERR_CRTL_RX_OVERFLOW: u8 = 0x01;
    /// `data[1]`: TX buffer overflow.
    pub const CAN_ERR_CRTL_TX_OVERFLOW: u8 = 0x02;
    /// `data[1]`: reached warning level for RX errors.
    pub const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
    /// `data[1]`: reached warning level for TX errors.
    pub const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
    /// `data[1]`: reached error passive status RX.
    pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
    /// `data[1]`: reached error passive status TX (an error counter above 127).
    pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
    /// `data[1]`: recovered to error active state.
    pub const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;

    /// `data[2]`: unspecified.
    pub const CAN_ERR_PROT_UNSPEC: u8 = 0x00;
    /// `data[2]`: single bit error.
    pub const CAN_ERR_PROT_BIT: u8 = 0x01;
    /// `data[2]`: frame format error.
    pub const CAN_ERR_PROT_FORM: u8 = 0x02;
    /// `data[2]`: bit stuffing error.
    pub const CAN_ERR_PROT_STUFF: u8 = 0x04;
    /// `data[2]`: unable to send dominant bit.
    pub const CAN_ERR_PROT_BIT0: u8 = 0x08;
    /// `data[2]`: unable to send recessive bit.
    pub const CAN_ERR_PROT_BIT1: u8 = 0x10;
    /// `data[2]`: bus overload.
    pub const CAN_ERR_PROT_OVERLOAD: u8 = 0x20;
    /// `data[2]`: active error announcement.
    pub const CAN_ERR_PROT_ACTIVE: u8 = 0x40;
    /// `data[2]`: error occurred on transmission.
    pub const CAN_ERR_PROT_TX: u8 = 0x80;

    /// `data[3]`: unspecified location.
    pub const CAN_ERR_PROT_LOC_UNSPEC: u8 = 0x00;
    /// `data[3]`: start of frame.
    pub const CAN_ERR_PROT_LOC_SOF: u8 = 0x03;
    /// `data[3]`: ID bits 28 - 21 (SFF: 10 - 3).
    pub const CAN_ERR_PROT_LOC_ID28_21: u8 = 0x02;
    /// `data[3]`: ID bits 20 - 18 (SFF: 2 - 0).
    pub const CAN_ERR_PROT_LOC_ID20_18: u8 = 0x06;
    /// `data[3]`: substitute RTR (SFF: RTR).
    pub const CAN_ERR_PROT_LOC_SRTR: u8 = 0x04;
    /// `data[3]`: identifier extension.
    pub const CAN_ERR_PROT_LOC_IDE: u8 = 0x05;
    /// `data[3]`: ID bits 17-13.
    pub const CAN_ERR_PROT_LOC_ID17_13: u8 = 0x07;
    /// `data[3]`: ID bits 12-5.
    pub const CAN_ERR_PROT_LOC_ID12_05: u8 = 0x0F;
    /// `data[3]`: ID bits 4-0.
    pub const CAN_ERR_PROT_LOC_ID04_00: u8 = 0x0E;
    /// `data[3]`: RTR.
    pub const CAN_ERR_PROT_LOC_RTR: u8 = 0x0C;
    /// `data[3]`: reserved bit 1.
    pub const CAN_ERR_PROT_LOC_RES1: u8 = 0x0D;
    /// `data[3]`: reserved bit 0.
    pub const CAN_ERR_PROT_LOC_RES0: u8 = 0x09;
    /// `data[3]`: data length code.
    pub const CAN_ERR_PROT_LOC_DLC: u8 = 0x0B;
    /// `data[3]`: data section.
    pub const CAN_ERR_PROT_LOC_DATA: u8 = 0x0A;
    /// `data[3]`: CRC sequence.
    pub const CAN_ERR_PROT_LOC_CRC_SEQ: u8 = 0x08;
    /// `data[3]`: CRC delimiter.
    pub const CAN_ERR_PROT_LOC_CRC_DEL: u8 = 0x18;
    /// `data[3]`: ACK slot.
    pub const CAN_ERR_PROT_LOC_ACK: u8 = 0x19;
    /// `data[3]`: ACK delimiter.
    pub const CAN_ERR_PROT_LOC_ACK_DEL: u8 = 0x1B;
    /// `data[3]`: end of frame.
    pub const CAN_ERR_PROT_LOC_EOF: u8 = 0x1A;
    /// `data[3]`: intermission.
    pub const CAN_ERR_PROT_LOC_INTERM: u8 = 0x12;

    /// `data[4]`: unspecified.
    pub const CAN_ERR_TRX_UNSPEC: u8 = 0x00;
    /// `data[4]`: CANH no wire.
    pub const CAN_ERR_TRX_CANH_NO_WIRE: u8 = 0x04;
    /// `data[4]`: CANH short to BAT.
    pub const CAN_ERR_TRX_CANH_SHORT_TO_BAT: u8 = 0x05;
    /// `data[4]`: CANH short to VCC.
    pub const CAN_ERR_TRX_CANH_SHORT_TO_VCC: u8 = 0x06;
    /// `data[4]`: CANH short to GND.
    pub const CAN_ERR_TRX_CANH_SHORT_TO_GND: u8 = 0x07;
    /// `data[4]`: CANL no wire.
    pub const CAN_ERR_TRX_CANL_NO_WIRE: u8 = 0x40;
    /// `data[4]`: CANL short to BAT.
    pub const CAN_ERR_TRX_CANL_SHORT_TO_BAT: u8 = 0x50;
    /// `data[4]`: CANL short to VCC.
    pub const CAN_ERR_TRX_CANL_SHORT_TO_VCC: u8 = 0x60;
    /// `data[4]`: CANL short to GND.
    pub const CAN_ERR_TRX_CANL_SHORT_TO_GND: u8 = 0x70;
    /// `data[4]`: CANL short to CANH.
    pub const CAN_ERR_TRX_CANL_SHORT_TO_CANH: u8 = 0x80;
}

use err::*;

const CRTL_NAMES: [(u8, &str); 7] = [
    (CAN_ERR_CRTL_RX_OVERFLOW, "RX buffer overflow"),
    (CAN_ERR_CRTL_TX_OVERFLOW, "TX buffer overflow"),
    (CAN_ERR_CRTL_RX_WARNING, "RX error warning"),
    (CAN_ERR_CRTL_TX_WARNING, "TX error warning"),
    (CAN_ERR_CRTL_RX_PASSIVE, "RX error passive"),
    (CAN_ERR_CRTL_TX_PASSIVE, "TX error passive"),
    (CAN_ERR_CRTL_ACTIVE, "back to error active"),
];

const PROT_NAMES: [(u8, &str); 8] = [
    (CAN_ERR_PROT_BIT, "single bit error"),
    (CAN_ERR_PROT_FORM, "frame format error"),
    (CAN_ERR_PROT_STUFF, "bit stuffing error"),
    (CAN_ERR_PROT_BIT0, "unable to send dominant bit"),
    (CAN_ERR_PROT_BIT1, "unable to send recessive bit"),
    (CAN_ERR_PROT_OVERLOAD, "bus overload"),
    (CAN_ERR_PROT_ACTIVE, "active error announcement"),
    (CAN_ERR_PROT_TX, "on transmission"),
];

/// The name of a protocol error location (`data[3]`), `None` if the header has none.
pub fn protocol_location_name(loc: u8) -> Option<&'static str> {
    Some(match loc {
        CAN_ERR_PROT_LOC_UNSPEC => "unspecified",
        CAN_ERR_PROT_LOC_SOF => "start of frame",
        CAN_ERR_PROT_LOC_ID28_21 => "ID bits 28-21",
        CAN_ERR_PROT_LOC_ID20_18 => "ID bits 20-18",
        CAN_ERR_PROT_LOC_SRTR => "substitute RTR",
        CAN_ERR_PROT_LOC_IDE => "identifier extension",
        CAN_ERR_PROT_LOC_ID17_13 => "ID bits 17-13",
        CAN_ERR_PROT_LOC_ID12_05 => "ID bits 12-5",
        CAN_ERR_PROT_LOC_ID04_00 => "ID bits 4-0",
        CAN_ERR_PROT_LOC_RTR => "RTR",
        CAN_ERR_PROT_LOC_RES1 => "reserved bit 1",
        CAN_ERR_PROT_LOC_RES0 => "reserved bit 0",
        CAN_ERR_PROT_LOC_DLC => "data length code",
        CAN_ERR_PROT_LOC_DATA => "data section",
        CAN_ERR_PROT_LOC_CRC_SEQ => "CRC sequence",
        CAN_ERR_PROT_LOC_CRC_DEL => "CRC delimiter",
        CAN_ERR_PROT_LOC_ACK => "ACK slot",
        CAN_ERR_PROT_LOC_ACK_DEL => "ACK delimiter",
        CAN_ERR_PROT_LOC_EOF => "end of frame",
        CAN_ERR_PROT_LOC_INTERM => "intermission",
        _ => return None,
    })
}

/// The name of a transceiver status (`data[4]`), `None` if the header has none.
pub fn transceiver_name(trx: u8) -> Option<&'static str> {
    Some(match trx {
        CAN_ERR_TRX_UNSPEC => "unspecified",
        CAN_ERR_TRX_CANH_NO_WIRE => "CANH no wire",
        CAN_ERR_TRX_CANH_SHORT_TO_BAT => "CANH short to BAT",
        CAN_ERR_TRX_CANH_SHORT_TO_VCC => "CANH short to VCC",
        CAN_ERR_TRX_CANH_SHORT_TO_GND => "CANH short to GND",
        CAN_ERR_TRX_CANL_NO_WIRE => "CANL no wire",
        CAN_ERR_TRX_CANL_SHORT_TO_BAT => "CANL short to BAT",
        CAN_ERR_TRX_CANL_SHORT_TO_VCC => "CANL short to VCC",
        CAN_ERR_TRX_CANL_SHORT_TO_GND => "CANL short to GND",
        CAN_ERR_TRX_CANL_SHORT_TO_CANH => "CANL short to CANH",
        _ => return None,
    })
}

/// A SocketCAN error frame, decoded (see the module documentation for which byte each
/// field comes from). Built by [`BusError::decode`]; the fields are the decode's results.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct BusError {
    /// The error class bits ([`err`]`::CAN_ERR_*`, the id word without `CAN_ERR_FLAG`).
    pub class: u32,
    /// The 8 data bytes (missing bytes of a short frame as 0).
    pub data: [u8; CAN_MAX_DLEN],
    /// `CAN_ERR_TX_TIMEOUT`.
    pub tx_timeout: bool,
    /// `CAN_ERR_LOSTARB`: the bit where arbitration was lost (0: unspecified).
    pub lost_arbitration: Option<u8>,
    /// `CAN_ERR_CRTL`: the controller status bits (`CAN_ERR_CRTL_*`).
    pub controller: Option<u8>,
    /// `CAN_ERR_PROT`: the violation type bits (`CAN_ERR_PROT_*`) and the location
    /// (`CAN_ERR_PROT_LOC_*`).
    pub protocol: Option<(u8, u8)>,
    /// `CAN_ERR_TRX`: the transceiver status (`CAN_ERR_TRX_*`).
    pub transceiver: Option<u8>,
    /// `CAN_ERR_BUSOFF`: the controller went bus-off.
    pub bus_off: bool,
    /// The controller reached error passive (`CAN_ERR_CRTL_RX_PASSIVE` or `_TX_PASSIVE`).
    pub error_passive: bool,
    /// The controller reached the error warning level (`CAN_ERR_CRTL_RX_WARNING` or
    /// `_TX_WARNING`).
    pub error_warning: bool,
    /// The controller is back to error active (`CAN_ERR_CRTL_ACTIVE`).
    pub error_active: bool,
    /// A receive or transmit buffer overflowed (`CAN_ERR_CRTL_RX_OVERFLOW` or
    /// `_TX_OVERFLOW`).
    pub overflow: bool,
    /// `CAN_ERR_ACK`: no node acknowledged a transmission.
    pub no_ack: bool,
    /// `CAN_ERR_BUSERROR`: a bus error (bit, form, stuff ...), may flood.
    pub bus_error: bool,
    /// `CAN_ERR_RESTARTED`: the controller was restarted.
    pub restarted: bool,
    /// `CAN_ERR_CNT`: the transmit error counter (`data[6]`).
    pub tx_error_counter: Option<u8>,
    /// `CAN_ERR_CNT`: the receive error counter (`data[7]`).
    pub rx_error_counter: Option<u8>,
}

impl BusError {
    /// Decodes an error frame's class bits and data (missing data bytes read as 0, bytes
    /// past the 8th are ignored).
    pub fn decode(class: u32, data: &[u8]) -> Self {
        let mut bytes = [0u8; CAN_MAX_DLEN];
        for (dst, src) in bytes.iter_mut().zip(data) {
            *dst = *src;
        }
        let [b0, b1, b2, b3, b4, _, b6, b7] = bytes;
        let has = |bit: u32| class & bit != 0;
        let ctrl = if has(CAN_ERR_CRTL) { b1 } else { 0 };
        let counters = has(CAN_ERR_CNT);
        Self {
            class,
            data: bytes,
            tx_timeout: has(CAN_ERR_TX_TIMEOUT),
            lost_arbitration: has(CAN_ERR_LOSTARB).then_some(b0),
            controller: has(CAN_ERR_CRTL).then_some(b1),
            protocol: has(CAN_ERR_PROT).then_some((b2, b3)),
            transceiver: has(CAN_ERR_TRX).then_some(b4),
            bus_off: has(CAN_ERR_BUSOFF),
            error_passive: ctrl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0,
            error_warning: ctrl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING) != 0,
            error_active: ctrl & CAN_ERR_CRTL_ACTIVE != 0,
            overflow: ctrl & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW) != 0,
            no_ack: has(CAN_ERR_ACK),
            bus_error: has(CAN_ERR_BUSERROR),
            restarted: has(CAN_ERR_RESTARTED),
            tx_error_counter: counters.then_some(b6),
            rx_error_counter: counters.then_some(b7),
        }
    }

    /// `CAN_ERR_CNT`: the TX and RX error counters.
    pub fn counters(&self) -> Option<(u8, u8)> {
        self.tx_error_counter.zip(self.rx_error_counter)
    }

    /// Class bits `linux/can/error.h` does not define.
    pub fn unknown_class_bits(&self) -> u32 {
        self.class & !CAN_ERR_CLASSES
    }
}

fn write_bit_names(f: &mut fmt::Formatter<'_>, bits: u8, names: &[(u8, &str)]) -> fmt::Result {
    let mut first = true;
    let mut known = 0u8;
    for &(bit, name) in names {
        known |= bit;
        if bits & bit != 0 {
            if !first {
                f.write_str(", ")?;
            }
            f.write_str(name)?;
            first = false;
        }
    }
    let unknown = bits & !known;
    if unknown != 0 {
        if !first {
            f.write_str(", ")?;
        }
        write!(f, "0x{unknown:02X}")?;
        first = false;
    }
    if first {
        f.write_str("unspecified")?;
    }
    Ok(())
}

impl fmt::Display for BusError {
    /// A summary in class-bit order, e.g. `controller problem (TX error passive); bus-off;
    /// error counters TX 200 RX 12`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = 0;
        let mut sep = |f: &mut fmt::Formatter<'_>| -> fmt::Result {
            parts += 1;
            if parts > 1 { f.write_str("; ") } else { Ok(()) }
        };
        if self.tx_timeout {
            sep(f)?;
            f.write_str("TX timeout")?;
        }
        if let Some(bit) = self.lost_arbitration {
            sep(f)?;
            if bit == CAN_ERR_LOSTARB_UNSPEC {
                f.write_str("lost arbitration")?;
            } else {
                write!(f, "lost arbitration at bit {bit}")?;
            }
        }
        if let Some(bits) = self.controller {
            sep(f)?;
            f.write_str("controller problem (")?;
            write_bit_names(f, bits, &CRTL_NAMES)?;
            f.write_str(")")?;
        }
        if let Some((kind, loc)) = self.protocol {
            sep(f)?;
            f.write_str("protocol violation (")?;
            write_bit_names(f, kind, &PROT_NAMES)?;
            match protocol_location_name(loc) {
                Some(name) => write!(f, "; location {name})")?,
                None => write!(f, "; location 0x{loc:02X})")?,
            }
        }
        if let Some(trx) = self.transceiver {
            sep(f)?;
            match transceiver_name(trx) {
                Some(name) => write!(f, "transceiver {name}")?,
                None => write!(f, "transceiver status 0x{trx:02X}")?,
            }
        }
        if self.no_ack {
            sep(f)?;
            f.write_str("no ACK on transmission")?;
        }
        if self.bus_off {
            sep(f)?;
            f.write_str("bus-off")?;
        }
        if self.bus_error {
            sep(f)?;
            f.write_str("bus error")?;
        }
        if self.restarted {
            sep(f)?;
            f.write_str("controller restarted")?;
        }
        if let Some((tx, rx)) = self.counters() {
            sep(f)?;
            write!(f, "error counters TX {tx} RX {rx}")?;
        }
        let unknown = self.unknown_class_bits();
        if unknown != 0 {
            sep(f)?;
            write!(f, "unknown class bits 0x{unknown:08X}")?;
        }
        if parts == 0 {
            f.write_str("error frame without class bits")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn bus_off_with_controller_status_and_counters() {
        let e = BusError::decode(
            CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_CNT,
            &[0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 200, 12],
        );
        assert!(e.bus_off && e.error_passive && !e.error_warning && !e.overflow);
        assert_eq!(e.controller, Some(CAN_ERR_CRTL_TX_PASSIVE));
        assert_eq!(e.counters(), Some((200, 12)));
        assert_eq!(e.protocol, None);
        assert_eq!(
            e.to_string(),
            "controller problem (TX error passive); bus-off; error counters TX 200 RX 12"
        );
    }

    #[test]
    fn protocol_violation_lost_arbitration_and_bus_error() {
        // Stuff error on transmission in the data section, with counters.
        let e = BusError::decode(0x28A, &[0, 0, 0x84, 0x0A, 0, 0, 0x80, 0]);
        assert_eq!(e.protocol, Some((0x84, CAN_ERR_PROT_LOC_DATA)));
        assert_eq!(e.lost_arbitration, Some(0));
        assert!(e.bus_error);
        assert_eq!(
            e.to_string(),
            "lost arbitration; protocol violation (bit stuffing error, on transmission; \
             location data section); bus error; error counters TX 128 RX 0"
        );
    }

    #[test]
    fn flags_transceiver_and_unknown_bits_are_named() {
        assert_eq!(
            BusError::decode(CAN_ERR_ACK, &[]).to_string(),
            "no ACK on transmission"
        );
        let e = BusError::decode(CAN_ERR_TRX | CAN_ERR_TX_TIMEOUT, &[0, 0, 0, 0, 0x70]);
        assert_eq!(e.to_string(), "TX timeout; transceiver CANL short to GND");
        assert_eq!(
            BusError::decode(CAN_ERR_TRX, &[0, 0, 0, 0, 0x41]).to_string(),
            "transceiver status 0x41"
        );
        assert_eq!(
            BusError::decode(CAN_ERR_CRTL | 0x1000, &[0, 0x81]).to_string(),
            "controller problem (RX buffer overflow, 0x80); unknown class bits 0x00001000"
        );
        assert_eq!(
            BusError::decode(0, &[]).to_string(),
            "error frame without class bits"
        );
        assert_eq!(
            BusError::decode(CAN_ERR_LOSTARB, &[7]).to_string(),
            "lost arbitration at bit 7"
        );
    }

    #[test]
    fn short_frames_decode_what_they_have() {
        let e = BusError::decode(CAN_ERR_CRTL | CAN_ERR_CNT, &[]);
        assert_eq!(e.counters(), Some((0, 0)));
        assert_eq!(e.controller, Some(0));
        assert_eq!(
            e.to_string(),
            "controller problem (unspecified); error counters TX 0 RX 0"
        );
    }

    #[test]
    fn every_location_and_transceiver_constant_has_a_name() {
        for loc in [
            CAN_ERR_PROT_LOC_UNSPEC,
            CAN_ERR_PROT_LOC_SOF,
            CAN_ERR_PROT_LOC_ID28_21,
            CAN_ERR_PROT_LOC_ID20_18,
            CAN_ERR_PROT_LOC_SRTR,
            CAN_ERR_PROT_LOC_IDE,
            CAN_ERR_PROT_LOC_ID17_13,
            CAN_ERR_PROT_LOC_ID12_05,
            CAN_ERR_PROT_LOC_ID04_00,
            CAN_ERR_PROT_LOC_RTR,
            CAN_ERR_PROT_LOC_RES1,
            CAN_ERR_PROT_LOC_RES0,
            CAN_ERR_PROT_LOC_DLC,
            CAN_ERR_PROT_LOC_DATA,
            CAN_ERR_PROT_LOC_CRC_SEQ,
            CAN_ERR_PROT_LOC_CRC_DEL,
            CAN_ERR_PROT_LOC_ACK,
            CAN_ERR_PROT_LOC_ACK_DEL,
            CAN_ERR_PROT_LOC_EOF,
            CAN_ERR_PROT_LOC_INTERM,
        ] {
            assert!(protocol_location_name(loc).is_some(), "0x{loc:02X}");
        }
        assert_eq!(protocol_location_name(0x01), None);
        assert_eq!(
            transceiver_name(CAN_ERR_TRX_CANL_SHORT_TO_CANH),
            Some("CANL short to CANH")
        );
        assert_eq!(transceiver_name(0x01), None);
    }

    proptest! {
        #[test]
        fn any_error_frame_decodes_and_formats(class in any::<u32>(), data in proptest::collection::vec(any::<u8>(), 0..12)) {
            let e = BusError::decode(class, &data);
            prop_assert!(!e.to_string().is_empty());
            prop_assert_eq!(e.class, class);
        }
    }
}
