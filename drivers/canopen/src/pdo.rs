//! PDO (process data object) mappings from configuration: packing, unpacking, and the SDO
//! writes that configure a mapping on a node.
//!
//! A mapping lists up to 8 objects (index, subindex, size in bits) laid out back to back,
//! little-endian, from byte 0 of the frame. Only whole-byte objects are supported (8, 16,
//! 24, ..., 64 bits; every CiA 402 object this stack uses is one), and the total must fit
//! the 8 bytes of a classic CAN frame.
//!
//! The COB-ID is part of the configuration: [`PdoMapping::new`] takes it explicitly, and
//! [`PdoMapping::default_cob_id`] gives the CiA 301 predefined one (0x180 / 0x280 / ... or
//! 0x200 / 0x300 / ... + node) for PDOs 1 to 4.

use core::fmt;

use crate::cob::{NodeId, RPDO_BASE, TPDO_BASE};
use crate::frame::{Frame, MAX_STANDARD_ID};
use crate::sdo::{SdoData, SdoListFull, SdoRequest, SdoRequestList};

/// Most objects one PDO can map here (8 objects of 8 bits fill a frame).
pub const MAX_PDO_ENTRIES: usize = 8;

/// Bit 31 of a PDO COB-ID entry (sub 1 of 0x1400 / 0x1800 + n): PDO not valid (disabled).
pub const PDO_DISABLED: u32 = 0x8000_0000;

/// Transmission type 1: a TPDO is sent after every SYNC; an RPDO is applied at the next SYNC.
pub const TRANSMISSION_EVERY_SYNC: u8 = 1;
/// Transmission type 255: event-driven (device profile specific). An RPDO is applied as soon
/// as it is received; a TPDO is sent on change or on its event timer.
pub const TRANSMISSION_EVENT: u8 = 255;

/// Which way a PDO travels, seen from the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PdoDirection {
    /// RPDO: received by the node (master to drive: commands).
    Receive,
    /// TPDO: transmitted by the node (drive to master: feedback).
    Transmit,
}

/// A PDO of a node: direction and number (1 to 512).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PdoId {
    /// RPDO or TPDO.
    pub direction: PdoDirection,
    /// PDO number, 1 to 512.
    pub number: u16,
}

/// `RPDO1`, `TPDO2`, ...
impl fmt::Display for PdoId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = match self.direction {
            PdoDirection::Receive => "RPDO",
            PdoDirection::Transmit => "TPDO",
        };
        write!(f, "{d}{}", self.number)
    }
}

/// One mapped object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PdoEntry {
    /// Object index, e.g. 0x6041.
    pub index: u16,
    /// Object subindex.
    pub subindex: u8,
    /// Size in bits: 8, 16, 24, ..., 64.
    pub bits: u8,
}

impl PdoEntry {
    /// An entry.
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        PdoEntry {
            index,
            subindex,
            bits,
        }
    }

    /// The value written to the mapping object (0x1600 / 0x1A00 + n, sub 1..8):
    /// `index << 16 | subindex << 8 | bits`.
    pub const fn mapping_value(&self) -> u32 {
        (self.index as u32) << 16 | (self.subindex as u32) << 8 | self.bits as u32
    }

    /// The entry for a mapping-object value (inverse of [`PdoEntry::mapping_value`]).
    pub const fn from_mapping_value(v: u32) -> Self {
        PdoEntry {
            index: (v >> 16) as u16,
            subindex: (v >> 8) as u8,
            bits: v as u8,
        }
    }

    const fn bytes(&self) -> usize {
        (self.bits / 8) as usize
    }
}

/// Why a mapping configuration is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoMappingError {
    /// The PDO number is not in 1..=512.
    NumberOutOfRange {
        /// The direction given.
        direction: PdoDirection,
        /// The number given.
        number: u16,
    },
    /// The COB-ID is 0 (NMT) or does not fit 11 bits.
    CobIdOutOfRange {
        /// The PDO.
        pdo: PdoId,
        /// The COB-ID given.
        cob_id: u16,
    },
    /// No object is mapped.
    NoEntries {
        /// The PDO.
        pdo: PdoId,
    },
    /// More than [`MAX_PDO_ENTRIES`] objects.
    TooManyEntries {
        /// The PDO.
        pdo: PdoId,
        /// Number of entries given.
        count: usize,
    },
    /// An entry's size is not 8, 16, ..., 64 bits.
    BadBits {
        /// The PDO.
        pdo: PdoId,
        /// Position of the entry, from 1 (its mapping subindex).
        position: usize,
        /// The entry.
        entry: PdoEntry,
    },
    /// The entries add up to more than 64 bits.
    TooLong {
        /// The PDO.
        pdo: PdoId,
        /// Sum of the entry sizes.
        total_bits: u32,
    },
}

impl fmt::Display for PdoMappingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PdoMappingError::NumberOutOfRange { direction, number } => {
                let d = match direction {
                    PdoDirection::Receive => "RPDO",
                    PdoDirection::Transmit => "TPDO",
                };
                write!(f, "PDO mapping: {d} number {number} outside 1..=512")
            }
            PdoMappingError::CobIdOutOfRange { pdo, cob_id } => write!(
                f,
                "PDO mapping {pdo}: COB-ID 0x{cob_id:X} must be 0x001..=0x7FF"
            ),
            PdoMappingError::NoEntries { pdo } => {
                write!(f, "PDO mapping {pdo}: no object mapped")
            }
            PdoMappingError::TooManyEntries { pdo, count } => write!(
                f,
                "PDO mapping {pdo}: {count} objects, at most {MAX_PDO_ENTRIES}"
            ),
            PdoMappingError::BadBits {
                pdo,
                position,
                entry,
            } => write!(
                f,
                "PDO mapping {pdo}: entry {position} (0x{:04X} sub {}) has {} bits; \
                 only whole bytes of 8 to 64 bits are supported",
                entry.index, entry.subindex, entry.bits
            ),
            PdoMappingError::TooLong { pdo, total_bits } => write!(
                f,
                "PDO mapping {pdo}: {total_bits} bits mapped, a CAN frame holds 64"
            ),
        }
    }
}

impl core::error::Error for PdoMappingError {}

/// Why values could not be packed into a PDO frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoPackError {
    /// Not one value per mapped object.
    CountMismatch {
        /// The PDO.
        pdo: PdoId,
        /// Objects mapped.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A value does not fit its object's size (neither as unsigned nor as two's complement).
    ValueTooWide {
        /// The PDO.
        pdo: PdoId,
        /// The object.
        entry: PdoEntry,
        /// The value given.
        value: u64,
    },
    /// [`PdoMapping::pack_with`] has no value for a mapped object.
    MissingObject {
        /// The PDO.
        pdo: PdoId,
        /// The object.
        entry: PdoEntry,
    },
}

impl fmt::Display for PdoPackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PdoPackError::CountMismatch { pdo, expected, got } => {
                write!(f, "{pdo}: {got} values given for {expected} mapped objects")
            }
            PdoPackError::ValueTooWide { pdo, entry, value } => write!(
                f,
                "{pdo}: value 0x{value:X} does not fit the {} bits of 0x{:04X} sub {}",
                entry.bits, entry.index, entry.subindex
            ),
            PdoPackError::MissingObject { pdo, entry } => write!(
                f,
                "{pdo}: no value for mapped object 0x{:04X} sub {}",
                entry.index, entry.subindex
            ),
        }
    }
}

impl core::error::Error for PdoPackError {}

/// Why a frame could not be unpacked with a mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoUnpackError {
    /// The frame's COB-ID is not the mapping's.
    WrongCobId {
        /// The PDO.
        pdo: PdoId,
        /// The mapping's COB-ID.
        expected: u16,
        /// The frame's COB-ID.
        got: u16,
    },
    /// The frame is shorter than the mapped objects (CiA 301 EMCY 0x8210 on a node).
    TooShort {
        /// The PDO.
        pdo: PdoId,
        /// Its COB-ID.
        cob_id: u16,
        /// The frame's DLC.
        len: u8,
        /// Bytes mapped.
        want: usize,
    },
}

impl fmt::Display for PdoUnpackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PdoUnpackError::WrongCobId { pdo, expected, got } => write!(
                f,
                "{pdo}: frame has COB-ID 0x{got:03X}, the mapping expects 0x{expected:03X}"
            ),
            PdoUnpackError::TooShort {
                pdo,
                cob_id,
                len,
                want,
            } => write!(
                f,
                "{pdo} (COB-ID 0x{cob_id:03X}): DLC {len}, the mapping needs {want} bytes \
                 (does the drive's mapping match the configuration?)"
            ),
        }
    }
}

impl core::error::Error for PdoUnpackError {}

/// A configured PDO: which PDO of the node, its COB-ID, its transmission type and its
/// mapped objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PdoMapping {
    pdo: PdoId,
    cob_id: u16,
    transmission_type: u8,
    entries: [PdoEntry; MAX_PDO_ENTRIES],
    count: u8,
}

/// Values unpacked from a PDO, one per mapped object, zero-extended to 64 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PdoValues {
    entries: [PdoEntry; MAX_PDO_ENTRIES],
    values: [u64; MAX_PDO_ENTRIES],
    count: u8,
}

impl PdoValues {
    /// Number of values.
    pub const fn len(&self) -> usize {
        self.count as usize
    }

    /// `true` if there is no value.
    pub const fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The values, zero-extended, in mapping order.
    pub fn as_slice(&self) -> &[u64] {
        self.values.get(..self.len()).unwrap_or(&self.values)
    }

    /// The mapped objects, in order.
    pub fn entries(&self) -> &[PdoEntry] {
        self.entries.get(..self.len()).unwrap_or(&self.entries)
    }

    /// Value `i`, zero-extended.
    pub fn get(&self, i: usize) -> Option<u64> {
        self.as_slice().get(i).copied()
    }

    /// Value `i`, sign-extended from its object's size (for INTEGERn objects).
    pub fn get_signed(&self, i: usize) -> Option<i64> {
        let v = self.get(i)?;
        let bits = u32::from(self.entries().get(i)?.bits);
        Some(sign_extend(v, bits))
    }

    /// The value of object `index`:`subindex`, zero-extended, if it is mapped.
    pub fn find(&self, index: u16, subindex: u8) -> Option<u64> {
        let i = self
            .entries()
            .iter()
            .position(|e| e.index == index && e.subindex == subindex)?;
        self.get(i)
    }

    /// The value of object `index`:`subindex`, sign-extended, if it is mapped.
    pub fn find_signed(&self, index: u16, subindex: u8) -> Option<i64> {
        let i = self
            .entries()
            .iter()
            .position(|e| e.index == index && e.subindex == subindex)?;
        self.get_signed(i)
    }
}

fn sign_extend(v: u64, bits: u32) -> i64 {
    if bits == 0 || bits >= 64 {
        return v as i64;
    }
    let shift = 64 - bits;
    ((v << shift) as i64) >> shift
}

/// `true` if `v` fits `bits` bits as an unsigned value or as a sign-extended two's
/// complement value.
fn fits(v: u64, bits: u32) -> bool {
    if bits >= 64 {
        return true;
    }
    if bits == 0 {
        return v == 0;
    }
    v >> bits == 0 || ((v as i64) >> (bits - 1)) == -1
}

impl PdoMapping {
    /// A mapping; checks the number (1..=512), the COB-ID (0x001..=0x7FF), the entries
    /// (1 to 8, whole bytes) and the total size (at most 64 bits).
    pub fn new(
        direction: PdoDirection,
        number: u16,
        cob_id: u16,
        transmission_type: u8,
        entries: &[PdoEntry],
    ) -> Result<Self, PdoMappingError> {
        if !(1..=512).contains(&number) {
            return Err(PdoMappingError::NumberOutOfRange { direction, number });
        }
        let pdo = PdoId { direction, number };
        if cob_id == 0 || cob_id > MAX_STANDARD_ID {
            return Err(PdoMappingError::CobIdOutOfRange { pdo, cob_id });
        }
        if entries.is_empty() {
            return Err(PdoMappingError::NoEntries { pdo });
        }
        if entries.len() > MAX_PDO_ENTRIES {
            return Err(PdoMappingError::TooManyEntries {
                pdo,
                count: entries.len(),
            });
        }
        let mut total_bits = 0u32;
        let mut stored = [PdoEntry::default(); MAX_PDO_ENTRIES];
        for (i, (slot, e)) in stored.iter_mut().zip(entries).enumerate() {
            if e.bits == 0 || e.bits % 8 != 0 || e.bits > 64 {
                return Err(PdoMappingError::BadBits {
                    pdo,
                    position: i + 1,
                    entry: *e,
                });
            }
            total_bits += u32::from(e.bits);
            *slot = *e;
        }
        if total_bits > 64 {
            return Err(PdoMappingError::TooLong { pdo, total_bits });
        }
        Ok(PdoMapping {
            pdo,
            cob_id,
            transmission_type,
            entries: stored,
            count: entries.len() as u8,
        })
    }

    /// Crate-internal constructor for mappings that are valid by construction (the
    /// defaults of [`crate::drive::DrivePdos`]); a test re-validates them with `new`.
    pub(crate) const fn trusted(
        pdo: PdoId,
        cob_id: u16,
        transmission_type: u8,
        entries: [PdoEntry; MAX_PDO_ENTRIES],
        count: u8,
    ) -> Self {
        PdoMapping {
            pdo,
            cob_id,
            transmission_type,
            entries,
            count,
        }
    }

    /// The CiA 301 predefined COB-ID of PDO `number` (1..=4) of `node`; `None` for PDOs 5
    /// and above, which have no default.
    pub fn default_cob_id(direction: PdoDirection, number: u16, node: NodeId) -> Option<u16> {
        let bases = match direction {
            PdoDirection::Receive => &RPDO_BASE,
            PdoDirection::Transmit => &TPDO_BASE,
        };
        let i = usize::from(number).checked_sub(1)?;
        bases.get(i).map(|b| b + u16::from(node.get()))
    }

    /// The same mapping with another COB-ID.
    pub fn with_cob_id(self, cob_id: u16) -> Result<Self, PdoMappingError> {
        Self::new(
            self.pdo.direction,
            self.pdo.number,
            cob_id,
            self.transmission_type,
            self.entries(),
        )
    }

    /// The same mapping with another transmission type.
    pub const fn with_transmission_type(mut self, transmission_type: u8) -> Self {
        self.transmission_type = transmission_type;
        self
    }

    /// Which PDO this is.
    pub const fn pdo(&self) -> PdoId {
        self.pdo
    }

    /// Its COB-ID.
    pub const fn cob_id(&self) -> u16 {
        self.cob_id
    }

    /// Its transmission type (sub 2 of the communication parameter).
    pub const fn transmission_type(&self) -> u8 {
        self.transmission_type
    }

    /// The mapped objects, in frame order.
    pub fn entries(&self) -> &[PdoEntry] {
        self.entries
            .get(..usize::from(self.count))
            .unwrap_or(&self.entries)
    }

    /// Frame length in bytes.
    pub fn byte_len(&self) -> usize {
        self.entries().iter().map(PdoEntry::bytes).sum()
    }

    /// `true` if object `index`:`subindex` is mapped.
    pub fn maps(&self, index: u16, subindex: u8) -> bool {
        self.entries()
            .iter()
            .any(|e| e.index == index && e.subindex == subindex)
    }

    /// Index of the communication parameter: 0x1400 (RPDO) / 0x1800 (TPDO) + number - 1.
    pub const fn communication_index(&self) -> u16 {
        let base = match self.pdo.direction {
            PdoDirection::Receive => 0x1400,
            PdoDirection::Transmit => 0x1800,
        };
        base + self.pdo.number.saturating_sub(1)
    }

    /// Index of the mapping parameter: 0x1600 (RPDO) / 0x1A00 (TPDO) + number - 1.
    pub const fn mapping_index(&self) -> u16 {
        self.communication_index() + 0x200
    }

    /// Packs one value per mapped object, in mapping order, little-endian.
    ///
    /// A value may be given zero-extended (`cw as u64`) or sign-extended
    /// (`velocity as i64 as u64`); either way it must fit its object's size.
    pub fn pack(&self, values: &[u64]) -> Result<Frame, PdoPackError> {
        if values.len() != self.entries().len() {
            return Err(PdoPackError::CountMismatch {
                pdo: self.pdo,
                expected: self.entries().len(),
                got: values.len(),
            });
        }
        let mut data = [0u8; 8];
        let mut offset = 0usize;
        for (e, v) in self.entries().iter().zip(values) {
            if !fits(*v, u32::from(e.bits)) {
                return Err(PdoPackError::ValueTooWide {
                    pdo: self.pdo,
                    entry: *e,
                    value: *v,
                });
            }
            let n = e.bytes();
            for (dst, src) in data
                .iter_mut()
                .skip(offset)
                .zip(v.to_le_bytes().iter().take(n))
            {
                *dst = *src;
            }
            offset += n;
        }
        // offset <= 8: checked in `new`.
        Ok(Frame::from_raw(self.cob_id, offset as u8, data))
    }

    /// Packs by asking `value_of(index, subindex)` for each mapped object.
    pub fn pack_with(
        &self,
        mut value_of: impl FnMut(u16, u8) -> Option<u64>,
    ) -> Result<Frame, PdoPackError> {
        let mut values = [0u64; MAX_PDO_ENTRIES];
        for (slot, e) in values.iter_mut().zip(self.entries()) {
            *slot = value_of(e.index, e.subindex).ok_or(PdoPackError::MissingObject {
                pdo: self.pdo,
                entry: *e,
            })?;
        }
        self.pack(values.get(..self.entries().len()).unwrap_or(&values))
    }

    /// Unpacks a frame into one value per mapped object. The COB-ID must match; bytes past
    /// the mapped length are ignored (CANopenNode processes such PDOs too), a shorter frame
    /// is an error.
    pub fn unpack(&self, frame: &Frame) -> Result<PdoValues, PdoUnpackError> {
        if frame.id() != self.cob_id {
            return Err(PdoUnpackError::WrongCobId {
                pdo: self.pdo,
                expected: self.cob_id,
                got: frame.id(),
            });
        }
        let want = self.byte_len();
        if usize::from(frame.len()) < want {
            return Err(PdoUnpackError::TooShort {
                pdo: self.pdo,
                cob_id: self.cob_id,
                len: frame.len(),
                want,
            });
        }
        let mut values = [0u64; MAX_PDO_ENTRIES];
        let mut offset = 0usize;
        for (slot, e) in values.iter_mut().zip(self.entries()) {
            let n = e.bytes();
            let mut b = [0u8; 8];
            for (dst, src) in b
                .iter_mut()
                .zip(frame.raw_data().iter().skip(offset).take(n))
            {
                *dst = *src;
            }
            *slot = u64::from_le_bytes(b);
            offset += n;
        }
        Ok(PdoValues {
            entries: self.entries,
            values,
            count: self.count,
        })
    }

    /// Appends to `list` the SDO writes that configure this PDO on `node`:
    ///
    /// 1. disable: COB-ID | bit 31 to sub 1 of the communication parameter,
    /// 2. transmission type to its sub 2,
    /// 3. clear the mapping: 0 to sub 0 of the mapping parameter,
    /// 4. each entry `index << 16 | subindex << 8 | bits` to sub 1..n,
    /// 5. the number of entries to sub 0,
    /// 6. enable: the COB-ID (bit 31 clear) to sub 1 of the communication parameter.
    pub fn push_configuration(
        &self,
        node: NodeId,
        list: &mut SdoRequestList,
    ) -> Result<(), SdoListFull> {
        let comm = self.communication_index();
        let map = self.mapping_index();
        let cob = u32::from(self.cob_id);
        list.push(SdoRequest::download(
            node,
            comm,
            1,
            SdoData::from_u32(cob | PDO_DISABLED),
        ))?;
        list.push(SdoRequest::download(
            node,
            comm,
            2,
            SdoData::from_u8(self.transmission_type),
        ))?;
        list.push(SdoRequest::download(node, map, 0, SdoData::from_u8(0)))?;
        for (sub, e) in (1u8..).zip(self.entries()) {
            list.push(SdoRequest::download(
                node,
                map,
                sub,
                SdoData::from_u32(e.mapping_value()),
            ))?;
        }
        list.push(SdoRequest::download(
            node,
            map,
            0,
            SdoData::from_u8(self.count),
        ))?;
        list.push(SdoRequest::download(node, comm, 1, SdoData::from_u32(cob)))?;
        Ok(())
    }

    /// The configuration writes of [`PdoMapping::push_configuration`] as a new list
    /// (at most 13 requests, so this cannot fail).
    pub fn configuration_requests(&self, node: NodeId) -> SdoRequestList {
        let mut list = SdoRequestList::new();
        // 5 + at most 8 entries = 13 < SDO_LIST_CAPACITY.
        let _ = self.push_configuration(node, &mut list);
        list
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    fn rpdo1_cw_velocity() -> PdoMapping {
        PdoMapping::new(
            PdoDirection::Receive,
            1,
            0x201,
            TRANSMISSION_EVENT,
            &[PdoEntry::new(0x6040, 0, 16), PdoEntry::new(0x60FF, 0, 32)],
        )
        .unwrap()
    }

    // PROTOCOLS.md §3: `201#0F0003` RPDO1 = controlword (enable operation) + mode 3, with
    // the example mapping 6040 (u16) + 6060 (i8).
    #[test]
    fn test_pack_protocols_example() {
        let m = PdoMapping::new(
            PdoDirection::Receive,
            1,
            0x201,
            TRANSMISSION_EVERY_SYNC,
            &[PdoEntry::new(0x6040, 0, 16), PdoEntry::new(0x6060, 0, 8)],
        )
        .unwrap();
        let f = m.pack(&[0x0F, 3]).unwrap();
        assert_eq!(f.to_string(), "201#0F0003");
        let v = m.unpack(&f).unwrap();
        assert_eq!(v.as_slice(), &[0x0F, 3]);
    }

    // Our RPDO1: controlword + target velocity (i32). Enable operation, 1000 units:
    // `201#0F00E8030000`; -1000: `201#0F0018FCFFFF`.
    #[test]
    fn test_pack_unpack_rpdo1() {
        let m = rpdo1_cw_velocity();
        assert_eq!(m.byte_len(), 6);
        let f = m.pack(&[0x0F, 1000]).unwrap();
        assert_eq!(f.to_string(), "201#0F00E8030000");
        let neg = m.pack(&[0x0F, (-1000i32) as i64 as u64]).unwrap();
        assert_eq!(neg.to_string(), "201#0F0018FCFFFF");
        // Zero-extended two's complement is accepted too.
        assert_eq!(m.pack(&[0x0F, u64::from((-1000i32) as u32)]).unwrap(), neg);
        let v = m.unpack(&neg).unwrap();
        assert_eq!(v.find(0x6040, 0), Some(0x0F));
        assert_eq!(v.find_signed(0x60FF, 0), Some(-1000));
        assert_eq!(v.find(0x60FF, 0), Some(0xFFFF_FC18));
        assert_eq!(v.find(0x6041, 0), None);
        let g = m
            .pack_with(|i, _| match i {
                0x6040 => Some(0x0F),
                0x60FF => Some(1000),
                _ => None,
            })
            .unwrap();
        assert_eq!(g, f);
    }

    #[test]
    fn test_pack_errors() {
        let m = rpdo1_cw_velocity();
        let pdo = m.pdo();
        assert_eq!(
            m.pack(&[1]),
            Err(PdoPackError::CountMismatch {
                pdo,
                expected: 2,
                got: 1
            })
        );
        let e = m.pack(&[0x1_0000, 0]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "RPDO1: value 0x10000 does not fit the 16 bits of 0x6040 sub 0"
        );
        assert!(m.pack(&[(-32768i64) as u64, 0]).is_ok());
        assert!(m.pack(&[(-32769i64) as u64, 0]).is_err());
        assert!(matches!(
            m.pack_with(|_, _| None),
            Err(PdoPackError::MissingObject { .. })
        ));
    }

    #[test]
    fn test_unpack_errors() {
        let m = rpdo1_cw_velocity();
        let short = Frame::new(0x201, &[0x0F, 0, 0xE8]).unwrap();
        let e = m.unpack(&short).unwrap_err();
        assert_eq!(
            e,
            PdoUnpackError::TooShort {
                pdo: m.pdo(),
                cob_id: 0x201,
                len: 3,
                want: 6
            }
        );
        assert!(
            e.to_string()
                .starts_with("RPDO1 (COB-ID 0x201): DLC 3, the mapping needs 6 bytes")
        );
        let other = Frame::new(0x202, &[0; 6]).unwrap();
        assert!(matches!(
            m.unpack(&other),
            Err(PdoUnpackError::WrongCobId { got: 0x202, .. })
        ));
        // Longer is fine.
        let long = Frame::new(0x201, &[0x0F, 0, 1, 0, 0, 0, 0xAA, 0xBB]).unwrap();
        assert_eq!(m.unpack(&long).unwrap().as_slice(), &[0x0F, 1]);
    }

    #[test]
    fn test_mapping_validation() {
        use PdoDirection::Transmit as T;
        let e16 = PdoEntry::new(0x6041, 0, 16);
        assert!(matches!(
            PdoMapping::new(T, 0, 0x181, 1, &[e16]),
            Err(PdoMappingError::NumberOutOfRange { number: 0, .. })
        ));
        assert!(matches!(
            PdoMapping::new(T, 513, 0x181, 1, &[e16]),
            Err(PdoMappingError::NumberOutOfRange { .. })
        ));
        assert!(matches!(
            PdoMapping::new(T, 1, 0x800, 1, &[e16]),
            Err(PdoMappingError::CobIdOutOfRange { cob_id: 0x800, .. })
        ));
        assert!(matches!(
            PdoMapping::new(T, 1, 0, 1, &[e16]),
            Err(PdoMappingError::CobIdOutOfRange { cob_id: 0, .. })
        ));
        assert!(matches!(
            PdoMapping::new(T, 1, 0x181, 1, &[]),
            Err(PdoMappingError::NoEntries { .. })
        ));
        assert!(matches!(
            PdoMapping::new(T, 1, 0x181, 1, &[PdoEntry::new(0x2000, 0, 8); 9]),
            Err(PdoMappingError::TooManyEntries { count: 9, .. })
        ));
        let bad = PdoMapping::new(T, 2, 0x281, 1, &[e16, PdoEntry::new(0x6064, 0, 12)]);
        assert_eq!(
            bad.unwrap_err().to_string(),
            "PDO mapping TPDO2: entry 2 (0x6064 sub 0) has 12 bits; \
             only whole bytes of 8 to 64 bits are supported"
        );
        let too_long = PdoMapping::new(
            T,
            1,
            0x181,
            1,
            &[
                e16,
                PdoEntry::new(0x6064, 0, 32),
                PdoEntry::new(0x606C, 0, 32),
            ],
        );
        assert_eq!(
            too_long.unwrap_err().to_string(),
            "PDO mapping TPDO1: 80 bits mapped, a CAN frame holds 64"
        );
        assert!(PdoMapping::new(T, 1, 0x181, 1, &[PdoEntry::new(0x2000, 0, 8); 8]).is_ok());
        assert!(PdoMapping::new(T, 1, 0x181, 1, &[PdoEntry::new(0x2000, 0, 64)]).is_ok());
    }

    #[test]
    fn test_default_cob_ids_and_indices() {
        use PdoDirection::{Receive as R, Transmit as T};
        assert_eq!(PdoMapping::default_cob_id(T, 1, n(1)), Some(0x181));
        assert_eq!(PdoMapping::default_cob_id(T, 2, n(2)), Some(0x282));
        assert_eq!(PdoMapping::default_cob_id(R, 1, n(1)), Some(0x201));
        assert_eq!(PdoMapping::default_cob_id(R, 4, n(127)), Some(0x57F));
        assert_eq!(PdoMapping::default_cob_id(R, 5, n(1)), None);
        assert_eq!(PdoMapping::default_cob_id(R, 0, n(1)), None);
        let m = rpdo1_cw_velocity();
        assert_eq!(
            (m.communication_index(), m.mapping_index()),
            (0x1400, 0x1600)
        );
        let t2 = PdoMapping::new(T, 2, 0x282, 1, &[PdoEntry::new(0x606C, 0, 32)]).unwrap();
        assert_eq!(
            (t2.communication_index(), t2.mapping_index()),
            (0x1801, 0x1A01)
        );
        let moved = m.with_cob_id(0x210).unwrap();
        assert_eq!(moved.cob_id(), 0x210);
        assert_eq!(moved.entries(), m.entries());
        assert!(m.with_cob_id(0x1000).is_err());
    }

    #[test]
    fn test_mapping_value() {
        let e = PdoEntry::new(0x6064, 0, 32);
        assert_eq!(e.mapping_value(), 0x6064_0020);
        assert_eq!(PdoEntry::from_mapping_value(0x6064_0020), e);
        assert_eq!(PdoEntry::new(0x6040, 0, 16).mapping_value(), 0x6040_0010);
    }

    // The configuration of our RPDO1 on node 1, frame by frame.
    #[test]
    fn test_configuration_frames() {
        let frames: Vec<String> = rpdo1_cw_velocity()
            .configuration_requests(n(1))
            .as_slice()
            .iter()
            .map(|r| r.emit().to_string())
            .collect();
        assert_eq!(
            frames,
            [
                "601#2300140101020080", // 0x1400 sub 1 = 0x80000201 (disabled)
                "601#2F001402FF000000", // 0x1400 sub 2 = 255
                "601#2F00160000000000", // 0x1600 sub 0 = 0
                "601#2300160110004060", // 0x1600 sub 1 = 0x60400010
                "601#230016022000FF60", // 0x1600 sub 2 = 0x60FF0020
                "601#2F00160002000000", // 0x1600 sub 0 = 2
                "601#2300140101020000", // 0x1400 sub 1 = 0x00000201 (enabled)
            ]
        );
    }
}
