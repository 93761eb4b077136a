//! EMCY (emergency) messages, COB-ID 0x080 + node, DLC 8:
//! `[0..1]` error code (little-endian), `[2]` error register (object 0x1001),
//! `[3..7]` manufacturer-specific bytes. Error code 0x0000 means "error reset / no error":
//! the node sends it when its last error went away.
//!
//! [`ErrorClass`] names the CiA 301 error-code classes (by the high byte);
//! [`error_code_description`] names the individual codes CiA 301 defines.

use core::fmt;

use crate::cob::{EMCY_BASE, NodeId};
use crate::frame::Frame;

/// The class of an EMCY error code, from its high byte (CiA 301 table "emergency error
/// codes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorClass {
    /// 0x00xx: error reset or no error.
    ErrorReset,
    /// 0x10xx: generic error.
    Generic,
    /// 0x2xxx: current.
    Current,
    /// 0x3xxx: voltage.
    Voltage,
    /// 0x4xxx: temperature.
    Temperature,
    /// 0x50xx: device hardware.
    DeviceHardware,
    /// 0x6xxx: device software.
    DeviceSoftware,
    /// 0x70xx: additional modules.
    AdditionalModules,
    /// 0x8xxx: monitoring (communication, protocol; CiA 402 also puts control errors here).
    Monitoring,
    /// 0x90xx: external error.
    External,
    /// 0xF0xx: additional functions.
    AdditionalFunctions,
    /// 0xFFxx: device specific.
    DeviceSpecific,
    /// A high byte CiA 301 does not assign (for example 0x11xx, 0x51xx, 0xA0xx); device
    /// profiles or vendors may still use it.
    Unassigned,
}

impl ErrorClass {
    /// The class of an error code.
    pub const fn of(code: u16) -> Self {
        match (code >> 8) as u8 {
            0x00 => Self::ErrorReset,
            0x10 => Self::Generic,
            0x20..=0x2F => Self::Current,
            0x30..=0x3F => Self::Voltage,
            0x40..=0x4F => Self::Temperature,
            0x50 => Self::DeviceHardware,
            0x60..=0x6F => Self::DeviceSoftware,
            0x70 => Self::AdditionalModules,
            0x80..=0x8F => Self::Monitoring,
            0x90 => Self::External,
            0xF0 => Self::AdditionalFunctions,
            0xFF => Self::DeviceSpecific,
            _ => Self::Unassigned,
        }
    }

    /// Human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::ErrorReset => "error reset / no error",
            Self::Generic => "generic error",
            Self::Current => "current",
            Self::Voltage => "voltage",
            Self::Temperature => "temperature",
            Self::DeviceHardware => "device hardware",
            Self::DeviceSoftware => "device software",
            Self::AdditionalModules => "additional modules",
            Self::Monitoring => "monitoring",
            Self::External => "external error",
            Self::AdditionalFunctions => "additional functions",
            Self::DeviceSpecific => "device specific",
            Self::Unassigned => "class not assigned by CiA 301",
        }
    }
}

impl fmt::Display for ErrorClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Error code 0x0000: error reset or no error.
pub const ERROR_RESET: u16 = 0x0000;
/// Error code 0x8110: CAN overrun (objects lost).
pub const CAN_OVERRUN: u16 = 0x8110;
/// Error code 0x8120: CAN in error passive mode.
pub const CAN_ERROR_PASSIVE: u16 = 0x8120;
/// Error code 0x8130: life guard error or heartbeat error.
pub const HEARTBEAT_ERROR: u16 = 0x8130;
/// Error code 0x8140: recovered from bus off.
pub const RECOVERED_FROM_BUS_OFF: u16 = 0x8140;

/// The CiA 301 name of an individual error code, `None` for a code it does not name
/// (use [`ErrorClass::of`] for those).
pub const fn error_code_description(code: u16) -> Option<&'static str> {
    Some(match code {
        0x0000 => "error reset or no error",
        0x1000 => "generic error",
        0x2000 => "current",
        0x2100 => "current, device input side",
        0x2200 => "current inside the device",
        0x2300 => "current, device output side",
        0x3000 => "voltage",
        0x3100 => "mains voltage",
        0x3200 => "voltage inside the device",
        0x3300 => "output voltage",
        0x4000 => "temperature",
        0x4100 => "ambient temperature",
        0x4200 => "device temperature",
        0x5000 => "device hardware",
        0x6000 => "device software",
        0x6100 => "internal software",
        0x6200 => "user software",
        0x6300 => "data set",
        0x7000 => "additional modules",
        0x8000 => "monitoring",
        0x8100 => "communication",
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard error or heartbeat error",
        0x8140 => "recovered from bus off",
        0x8150 => "CAN-ID collision",
        0x8200 => "protocol error",
        0x8210 => "PDO not processed due to length error",
        0x8220 => "PDO length exceeded",
        0x8230 => "DAM MPDO not processed, destination object not available",
        0x8240 => "unexpected SYNC data length",
        0x8250 => "RPDO timeout",
        0x9000 => "external error",
        0xF000 => "additional functions",
        0xFF00 => "device specific",
        _ => return None,
    })
}

/// An EMCY message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Emergency {
    /// The producing node.
    pub node: NodeId,
    /// Error code (bytes 0..1, little-endian); 0 = error reset.
    pub error_code: u16,
    /// Error register, object 0x1001 (byte 2): bit 0 generic, 1 current, 2 voltage,
    /// 3 temperature, 4 communication, 5 device profile, 7 manufacturer specific.
    pub error_register: u8,
    /// Manufacturer-specific error field (bytes 3..7).
    pub vendor: [u8; 5],
}

/// Why a frame is not a valid EMCY.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmcyError {
    /// The identifier is not in 0x081..=0x0FF.
    WrongCobId {
        /// The identifier received.
        id: u16,
    },
    /// DLC is not 8.
    Length {
        /// The producing node.
        node: NodeId,
        /// The DLC received.
        len: u8,
    },
}

impl fmt::Display for EmcyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EmcyError::WrongCobId { id } => {
                write!(f, "EMCY: COB-ID 0x{id:03X}, want 0x081..=0x0FF")
            }
            EmcyError::Length { node, len } => {
                write!(f, "EMCY from node {node}: DLC {len}, want 8")
            }
        }
    }
}

impl core::error::Error for EmcyError {}

impl Emergency {
    /// Parses an EMCY frame.
    pub fn parse(frame: &Frame) -> Result<Self, EmcyError> {
        let id = frame.id();
        let node = id
            .checked_sub(EMCY_BASE)
            .filter(|n| *n <= 0x7F)
            .and_then(|n| NodeId::new(n as u8).ok())
            .ok_or(EmcyError::WrongCobId { id })?;
        if frame.len() != 8 {
            return Err(EmcyError::Length {
                node,
                len: frame.len(),
            });
        }
        let [c0, c1, reg, v0, v1, v2, v3, v4] = *frame.raw_data();
        Ok(Emergency {
            node,
            error_code: u16::from_le_bytes([c0, c1]),
            error_register: reg,
            vendor: [v0, v1, v2, v3, v4],
        })
    }

    /// The frame of this EMCY.
    pub fn emit(&self) -> Frame {
        let [c0, c1] = self.error_code.to_le_bytes();
        let [v0, v1, v2, v3, v4] = self.vendor;
        Frame::from_raw(
            EMCY_BASE + self.node.offset(),
            8,
            [c0, c1, self.error_register, v0, v1, v2, v3, v4],
        )
    }

    /// `true` for error code 0 (the node reports its errors cleared).
    pub const fn is_error_reset(&self) -> bool {
        self.error_code == ERROR_RESET
    }

    /// The class of the error code.
    pub const fn class(&self) -> ErrorClass {
        ErrorClass::of(self.error_code)
    }

    /// The CiA 301 name of the error code, or of its class when CiA 301 does not name it.
    pub const fn description(&self) -> &'static str {
        match error_code_description(self.error_code) {
            Some(d) => d,
            None => self.class().name(),
        }
    }
}

/// `EMCY from node 1: error 0x8130 (monitoring: life guard error or heartbeat error),
/// error register 0x11, vendor bytes 00 00 00 00 00`
impl fmt::Display for Emergency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "EMCY from node {}: error 0x{:04X} ({}",
            self.node,
            self.error_code,
            self.class().name()
        )?;
        if let Some(d) = error_code_description(self.error_code)
            && d != self.class().name()
        {
            write!(f, ": {d}")?;
        }
        write!(
            f,
            "), error register 0x{:02X}, vendor bytes",
            self.error_register
        )?;
        for b in self.vendor {
            write!(f, " {b:02X}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    // EMCY from node 1: 0x8130 heartbeat error, error register 0x11 (generic +
    // communication), vendor bytes 01 02 03 04 05: `081#3081110102030405`.
    static HEARTBEAT_EMCY: [u8; 8] = [0x30, 0x81, 0x11, 0x01, 0x02, 0x03, 0x04, 0x05];

    fn heartbeat_emcy() -> Emergency {
        Emergency {
            node: n(1),
            error_code: 0x8130,
            error_register: 0x11,
            vendor: [1, 2, 3, 4, 5],
        }
    }

    #[test]
    fn test_parse() {
        let f = Frame::new(0x081, &HEARTBEAT_EMCY).unwrap();
        assert_eq!(Emergency::parse(&f), Ok(heartbeat_emcy()));
    }

    #[test]
    fn test_emit() {
        let f = heartbeat_emcy().emit();
        assert_eq!(f.id(), 0x081);
        assert_eq!(f.data(), &HEARTBEAT_EMCY);
        assert_eq!(f.to_string(), "081#3081110102030405");
    }

    #[test]
    fn test_error_reset() {
        let f = Frame::new(0x0FF, &[0; 8]).unwrap();
        let e = Emergency::parse(&f).unwrap();
        assert_eq!(e.node, n(127));
        assert!(e.is_error_reset());
        assert_eq!(e.class(), ErrorClass::ErrorReset);
        assert_eq!(e.emit(), f);
    }

    #[test]
    fn test_errors() {
        let p = |id, d: &[u8]| Emergency::parse(&Frame::new(id, d).unwrap());
        assert_eq!(p(0x080, &[0; 8]), Err(EmcyError::WrongCobId { id: 0x080 }));
        assert_eq!(p(0x100, &[0; 8]), Err(EmcyError::WrongCobId { id: 0x100 }));
        assert_eq!(
            p(0x085, &[0; 3]),
            Err(EmcyError::Length { node: n(5), len: 3 })
        );
        assert_eq!(
            p(0x085, &[0; 3]).unwrap_err().to_string(),
            "EMCY from node 5: DLC 3, want 8"
        );
    }

    #[test]
    fn test_classes() {
        let cases = [
            (0x0000, ErrorClass::ErrorReset),
            (0x1000, ErrorClass::Generic),
            (0x2310, ErrorClass::Current),
            (0x3210, ErrorClass::Voltage),
            (0x4310, ErrorClass::Temperature),
            (0x5000, ErrorClass::DeviceHardware),
            (0x6100, ErrorClass::DeviceSoftware),
            (0x7000, ErrorClass::AdditionalModules),
            (0x8110, ErrorClass::Monitoring),
            (0x8611, ErrorClass::Monitoring),
            (0x9000, ErrorClass::External),
            (0xF000, ErrorClass::AdditionalFunctions),
            (0xFF42, ErrorClass::DeviceSpecific),
            (0xA000, ErrorClass::Unassigned),
            (0x5100, ErrorClass::Unassigned),
        ];
        for (code, class) in cases {
            assert_eq!(ErrorClass::of(code), class, "0x{code:04X}");
        }
    }

    #[test]
    fn test_display() {
        assert_eq!(
            heartbeat_emcy().to_string(),
            "EMCY from node 1: error 0x8130 (monitoring: life guard error or heartbeat error), \
             error register 0x11, vendor bytes 01 02 03 04 05"
        );
        let vendor = Emergency {
            node: n(2),
            error_code: 0xFF03,
            error_register: 0x81,
            vendor: [0; 5],
        };
        assert_eq!(
            vendor.to_string(),
            "EMCY from node 2: error 0xFF03 (device specific), error register 0x81, \
             vendor bytes 00 00 00 00 00"
        );
        assert_eq!(vendor.description(), "device specific");
        let generic = Emergency {
            error_code: 0x1000,
            ..vendor
        };
        assert!(generic.to_string().contains("error 0x1000 (generic error)"));
        assert_eq!(
            error_code_description(CAN_OVERRUN),
            Some("CAN overrun (objects lost)")
        );
        assert_eq!(
            error_code_description(RECOVERED_FROM_BUS_OFF),
            Some("recovered from bus off")
        );
        assert_eq!(
            error_code_description(CAN_ERROR_PASSIVE),
            Some("CAN in error passive mode")
        );
        assert_eq!(
            error_code_description(HEARTBEAT_ERROR),
            Some("life guard error or heartbeat error")
        );
    }
}
