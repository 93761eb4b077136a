//! The data of an expedited SDO transfer: up to 4 bytes, little-endian, with or without
//! the size indicated.

use core::fmt;

/// Up to 4 data bytes of an expedited transfer.
///
/// Bytes past `len()` are always zero. `size_indicated() == false` comes from command bytes
/// 0x22 / 0x42 ("size not indicated"): the 4 bytes are all delivered and the receiver must know
/// the object's size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SdoData {
    pub(super) bytes: [u8; 4],
    pub(super) len: u8,
    pub(super) size_indicated: bool,
}

/// Data that does not fit an expedited transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoDataError {
    /// The number of bytes given (0, or more than 4).
    pub len: usize,
}

impl fmt::Display for SdoDataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "SDO data: {} bytes, an expedited transfer carries 1 to 4",
            self.len
        )
    }
}

impl core::error::Error for SdoDataError {}

impl SdoData {
    /// 1 to 4 bytes, size indicated.
    pub fn new(bytes: &[u8]) -> Result<Self, SdoDataError> {
        if bytes.is_empty() || bytes.len() > 4 {
            return Err(SdoDataError { len: bytes.len() });
        }
        let mut b = [0u8; 4];
        for (dst, src) in b.iter_mut().zip(bytes) {
            *dst = *src;
        }
        Ok(SdoData {
            bytes: b,
            len: bytes.len() as u8,
            size_indicated: true,
        })
    }

    /// 4 bytes with the size not indicated (command bytes 0x22 / 0x42).
    pub const fn size_not_indicated(bytes: [u8; 4]) -> Self {
        SdoData {
            bytes,
            len: 4,
            size_indicated: false,
        }
    }

    /// Builds from `len` (1..=4) little-endian bytes of `value`.
    const fn le(value: u32, len: u8) -> Self {
        let all = value.to_le_bytes();
        let mut bytes = [0u8; 4];
        let mut i = 0;
        while i < len as usize && i < 4 {
            bytes[i] = all[i];
            i += 1;
        }
        SdoData {
            bytes,
            len,
            size_indicated: true,
        }
    }

    /// One byte (UNSIGNED8).
    pub const fn from_u8(v: u8) -> Self {
        Self::le(v as u32, 1)
    }
    /// One byte (INTEGER8), two's complement.
    pub const fn from_i8(v: i8) -> Self {
        Self::le(v as u8 as u32, 1)
    }
    /// Two bytes (UNSIGNED16), little-endian.
    pub const fn from_u16(v: u16) -> Self {
        Self::le(v as u32, 2)
    }
    /// Two bytes (INTEGER16), little-endian.
    pub const fn from_i16(v: i16) -> Self {
        Self::le(v as u16 as u32, 2)
    }
    /// Four bytes (UNSIGNED32), little-endian.
    pub const fn from_u32(v: u32) -> Self {
        Self::le(v, 4)
    }
    /// Four bytes (INTEGER32), little-endian.
    pub const fn from_i32(v: i32) -> Self {
        Self::le(v as u32, 4)
    }

    /// The data bytes, `len()` of them.
    pub fn bytes(&self) -> &[u8] {
        self.bytes
            .get(..usize::from(self.len))
            .unwrap_or(&self.bytes)
    }

    /// Number of data bytes, 1 to 4.
    pub const fn len(&self) -> u8 {
        self.len
    }

    /// Always `false`: expedited data holds at least one byte. (For API symmetry.)
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// `false` for command bytes 0x22 / 0x42 (size not indicated).
    pub const fn size_indicated(&self) -> bool {
        self.size_indicated
    }

    /// The value, little-endian, zero-extended.
    pub const fn to_u32(&self) -> u32 {
        u32::from_le_bytes(self.bytes)
    }

    /// The value, little-endian, sign-extended from `len()` bytes.
    pub const fn to_i32(&self) -> i32 {
        let len = if self.len > 4 { 4 } else { self.len as u32 };
        if len == 0 {
            return 0;
        }
        let shift = 32 - 8 * len;
        ((self.to_u32() << shift) as i32) >> shift
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_data() {
        assert!(SdoData::new(&[]).is_err());
        assert!(SdoData::new(&[0; 5]).is_err());
        assert_eq!(SdoData::from_i8(-1).to_i32(), -1);
        assert_eq!(SdoData::from_i8(-1).to_u32(), 0xFF);
        assert_eq!(SdoData::from_i16(-2).to_i32(), -2);
        assert_eq!(SdoData::new(&[0, 0, 0x80]).unwrap().to_i32(), -0x80_0000);
        assert_eq!(SdoData::from_i32(i32::MIN).to_i32(), i32::MIN);
        assert_eq!(
            SdoData::from_u32(0xDEAD_BEEF).bytes(),
            &[0xEF, 0xBE, 0xAD, 0xDE]
        );
    }
}
