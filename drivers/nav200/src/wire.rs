//! Byte order and the bounds-checked field readers and writers used by the message codecs.

use core::fmt;

/// Byte order of the multi-byte fields (`i16`, `u16`, `i32`) in a frame's data.
///
/// SICK's public material does not document it. The only public driver (Player,
/// `server/drivers/position/nav200/nav200.cc`) copies fields with host-order
/// `reinterpret_cast`, which on the x86 PCs it ran on means little-endian, so
/// [`ByteOrder::Little`] is the default. It is an explicit argument of every `parse` and
/// `emit` so that a device (or a configuration file) that turns out to be big-endian needs no
/// code change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ByteOrder {
    /// Least significant byte first (Player on x86; the default).
    #[default]
    Little,
    /// Most significant byte first.
    Big,
}

impl fmt::Display for ByteOrder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ByteOrder::Little => f.write_str("little-endian"),
            ByteOrder::Big => f.write_str("big-endian"),
        }
    }
}

/// Reads fields from a data slice whose length the caller has already checked.
///
/// Every read is bounds-checked anyway and yields 0 past the end, so a length-check bug can
/// produce a wrong value but never a panic.
pub(crate) struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    order: ByteOrder,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(data: &'a [u8], order: ByteOrder) -> Self {
        Reader {
            data,
            pos: 0,
            order,
        }
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(src) = self
            .pos
            .checked_add(N)
            .and_then(|end| self.data.get(self.pos..end))
        {
            out.copy_from_slice(src);
        }
        self.pos = self.pos.saturating_add(N);
        out
    }

    pub(crate) fn u8(&mut self) -> u8 {
        let [b] = self.take::<1>();
        b
    }

    pub(crate) fn u16(&mut self) -> u16 {
        let b = self.take::<2>();
        match self.order {
            ByteOrder::Little => u16::from_le_bytes(b),
            ByteOrder::Big => u16::from_be_bytes(b),
        }
    }

    pub(crate) fn i16(&mut self) -> i16 {
        let b = self.take::<2>();
        match self.order {
            ByteOrder::Little => i16::from_le_bytes(b),
            ByteOrder::Big => i16::from_be_bytes(b),
        }
    }

    pub(crate) fn i32(&mut self) -> i32 {
        let b = self.take::<4>();
        match self.order {
            ByteOrder::Little => i32::from_le_bytes(b),
            ByteOrder::Big => i32::from_be_bytes(b),
        }
    }

    pub(crate) fn array<const N: usize>(&mut self) -> [u8; N] {
        self.take::<N>()
    }
}

/// Writes fields into a data slice; writes past the end are dropped (never a panic). The
/// codecs size their buffers from the same table they write, which the tests check.
pub(crate) struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
    order: ByteOrder,
}

impl<'a> Writer<'a> {
    pub(crate) fn new(buf: &'a mut [u8], order: ByteOrder) -> Self {
        Writer { buf, pos: 0, order }
    }

    pub(crate) fn bytes(&mut self, src: &[u8]) {
        if let Some(dst) = self
            .pos
            .checked_add(src.len())
            .and_then(|end| self.buf.get_mut(self.pos..end))
        {
            dst.copy_from_slice(src);
        }
        self.pos = self.pos.saturating_add(src.len());
    }

    pub(crate) fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }

    pub(crate) fn u16(&mut self, v: u16) {
        match self.order {
            ByteOrder::Little => self.bytes(&v.to_le_bytes()),
            ByteOrder::Big => self.bytes(&v.to_be_bytes()),
        }
    }

    pub(crate) fn i16(&mut self, v: i16) {
        match self.order {
            ByteOrder::Little => self.bytes(&v.to_le_bytes()),
            ByteOrder::Big => self.bytes(&v.to_be_bytes()),
        }
    }

    pub(crate) fn i32(&mut self, v: i32) {
        match self.order {
            ByteOrder::Little => self.bytes(&v.to_le_bytes()),
            ByteOrder::Big => self.bytes(&v.to_be_bytes()),
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_reader_both_orders() {
        let data = [0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07];
        let mut r = Reader::new(&data, ByteOrder::Little);
        assert_eq!(r.u8(), 0x01);
        assert_eq!(r.i16(), 0x0302);
        assert_eq!(r.i32(), 0x0706_0504);
        let mut r = Reader::new(&data, ByteOrder::Big);
        assert_eq!(r.u8(), 0x01);
        assert_eq!(r.u16(), 0x0203);
        assert_eq!(r.i32(), 0x0405_0607);
    }

    #[test]
    fn test_reader_past_end_is_zero() {
        let mut r = Reader::new(&[0xFF], ByteOrder::Little);
        assert_eq!(r.i32(), 0);
        assert_eq!(r.u8(), 0);
    }

    #[test]
    fn test_writer_past_end_is_dropped() {
        let mut buf = [0u8; 3];
        let mut w = Writer::new(&mut buf, ByteOrder::Big);
        w.i16(0x0102);
        w.i32(-1);
        w.u8(7);
        assert_eq!(buf, [0x01, 0x02, 0x00]);
    }
}
