//! SDO abort codes (CiA 301 §7.2.4.3.17), with their descriptions.

use core::fmt;

/// An SDO abort code (CiA 301). Unknown codes are kept as they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AbortCode(pub u32);

impl AbortCode {
    /// 0x05030000: toggle bit not alternated.
    pub const TOGGLE_BIT: AbortCode = AbortCode(0x0503_0000);
    /// 0x05040000: SDO protocol timed out.
    pub const TIMEOUT: AbortCode = AbortCode(0x0504_0000);
    /// 0x05040001: client/server command specifier not valid or unknown.
    pub const BAD_COMMAND: AbortCode = AbortCode(0x0504_0001);
    /// 0x05040005: out of memory.
    pub const OUT_OF_MEMORY: AbortCode = AbortCode(0x0504_0005);
    /// 0x06010000: unsupported access to an object.
    pub const UNSUPPORTED_ACCESS: AbortCode = AbortCode(0x0601_0000);
    /// 0x06010001: attempt to read a write-only object.
    pub const WRITE_ONLY: AbortCode = AbortCode(0x0601_0001);
    /// 0x06010002: attempt to write a read-only object.
    pub const READ_ONLY: AbortCode = AbortCode(0x0601_0002);
    /// 0x06020000: object does not exist in the object dictionary.
    pub const NO_OBJECT: AbortCode = AbortCode(0x0602_0000);
    /// 0x06040041: object cannot be mapped to the PDO.
    pub const CANNOT_MAP: AbortCode = AbortCode(0x0604_0041);
    /// 0x06040042: the mapped objects would exceed the PDO length.
    pub const PDO_TOO_LONG: AbortCode = AbortCode(0x0604_0042);
    /// 0x06040043: general parameter incompatibility.
    pub const PARAMETER_INCOMPATIBLE: AbortCode = AbortCode(0x0604_0043);
    /// 0x06040047: general internal incompatibility in the device.
    pub const INTERNAL_INCOMPATIBLE: AbortCode = AbortCode(0x0604_0047);
    /// 0x06060000: access failed due to a hardware error.
    pub const HARDWARE_ERROR: AbortCode = AbortCode(0x0606_0000);
    /// 0x06070010: data type does not match, length of service parameter does not match.
    pub const LENGTH_MISMATCH: AbortCode = AbortCode(0x0607_0010);
    /// 0x06070012: length of service parameter too high.
    pub const LENGTH_TOO_HIGH: AbortCode = AbortCode(0x0607_0012);
    /// 0x06070013: length of service parameter too low.
    pub const LENGTH_TOO_LOW: AbortCode = AbortCode(0x0607_0013);
    /// 0x06090011: sub-index does not exist.
    pub const NO_SUBINDEX: AbortCode = AbortCode(0x0609_0011);
    /// 0x06090030: invalid value for parameter (value out of range).
    pub const VALUE_RANGE: AbortCode = AbortCode(0x0609_0030);
    /// 0x06090031: value of parameter written too high.
    pub const VALUE_TOO_HIGH: AbortCode = AbortCode(0x0609_0031);
    /// 0x06090032: value of parameter written too low.
    pub const VALUE_TOO_LOW: AbortCode = AbortCode(0x0609_0032);
    /// 0x08000000: general error.
    pub const GENERAL: AbortCode = AbortCode(0x0800_0000);
    /// 0x08000020: data cannot be transferred or stored to the application.
    pub const CANNOT_TRANSFER: AbortCode = AbortCode(0x0800_0020);
    /// 0x08000021: ... because of local control.
    pub const LOCAL_CONTROL: AbortCode = AbortCode(0x0800_0021);
    /// 0x08000022: ... because of the present device state.
    pub const DEVICE_STATE: AbortCode = AbortCode(0x0800_0022);

    /// The CiA 301 meaning of the code, `None` for a code this crate does not know.
    pub const fn description(self) -> Option<&'static str> {
        Some(match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "command specifier not valid or unknown",
            0x0504_0002 => "invalid block size",
            0x0504_0003 => "invalid sequence number",
            0x0504_0004 => "CRC error",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write-only object",
            0x0601_0002 => "attempt to write a read-only object",
            0x0602_0000 => "object does not exist",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => "mapped objects would exceed the PDO length",
            0x0604_0043 => "general parameter incompatibility",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to a hardware error",
            0x0607_0010 => "data type or length does not match",
            0x0607_0012 => "data type does not match, length too high",
            0x0607_0013 => "data type does not match, length too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "value out of range",
            0x0609_0031 => "value too high",
            0x0609_0032 => "value too low",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored",
            0x0800_0021 => "data cannot be transferred or stored because of local control",
            0x0800_0022 => "data cannot be transferred or stored in the present device state",
            0x0800_0023 => "no object dictionary present",
            0x0800_0024 => "no data available",
            _ => return None,
        })
    }
}

/// `0x06020000 (object does not exist)`; unknown codes print as `(unknown abort code)`.
impl fmt::Display for AbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "0x{:08X} ({})",
            self.0,
            self.description().unwrap_or("unknown abort code")
        )
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_abort_code_names() {
        let cases = [
            (0x0504_0000, "SDO protocol timed out"),
            (0x0504_0001, "command specifier not valid or unknown"),
            (0x0601_0000, "unsupported access to an object"),
            (0x0601_0001, "attempt to read a write-only object"),
            (0x0601_0002, "attempt to write a read-only object"),
            (0x0602_0000, "object does not exist"),
            (0x0604_0041, "object cannot be mapped to the PDO"),
            (0x0607_0010, "data type or length does not match"),
            (0x0609_0011, "sub-index does not exist"),
            (0x0609_0030, "value out of range"),
            (0x0800_0000, "general error"),
            (0x0800_0020, "data cannot be transferred or stored"),
        ];
        for (code, name) in cases {
            assert_eq!(AbortCode(code).description(), Some(name));
        }
        assert_eq!(AbortCode(0x1234_5678).description(), None);
        assert_eq!(
            AbortCode(0x1234_5678).to_string(),
            "0x12345678 (unknown abort code)"
        );
    }
}
