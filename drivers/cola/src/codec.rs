//! Field-level encoding shared by every command: one [`Writer`] and one [`Reader`] that know
//! both dialects, so each message's layout is written down once.
//!
//! CoLa-A rules used here:
//! * every parameter is preceded by one space;
//! * numbers are parsed as decimal when the token starts with `+` or `-`, otherwise as hex
//!   (upper or lower case, leading zeros allowed); this is the rule of sick_scan_xd's
//!   `ColaParser::convertColaArg` and of the devices;
//! * numbers are written as bare uppercase hex without leading zeros ([`Style::Hex`]) or as
//!   decimal with an explicit sign ([`Style::Dec`]); signed fields written as hex are the
//!   32-bit two's complement (`-450000` = `FFF92230`); `f32` fields are the IEEE-754 bits as
//!   8 hex digits (`3F800000`), as the devices send them;
//! * a string is its length (hex) then, if not empty, one space and exactly that many bytes.
//!
//! CoLa-B: after the command name one space, then the fields back to back, big-endian; a
//! string is a u16 length then the bytes.

use crate::{Dialect, EmitError, ParseError, ParseErrorKind, TokenText};

/// Start of text, first byte of every CoLa frame.
pub(crate) const STX: u8 = 0x02;
/// End of text, last byte of a CoLa-A frame.
pub(crate) const ETX: u8 = 0x03;

/// How a number is written in CoLa-A (CoLa-B always uses fixed-width big-endian).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Style {
    /// Bare uppercase hex, no leading zeros: `9C4`, `FFF92230`.
    Hex,
    /// Decimal with an explicit sign: `+2500`, `-450000`.
    Dec,
}

const HEX_DIGITS: &[u8; 16] = b"0123456789ABCDEF";

pub(crate) fn push_hex(out: &mut Vec<u8>, mut v: u64) {
    let mut buf = [b'0'; 16];
    let mut i = buf.len();
    loop {
        i -= 1;
        if let (Some(slot), Some(d)) = (buf.get_mut(i), HEX_DIGITS.get((v & 0xF) as usize)) {
            *slot = *d;
        }
        v >>= 4;
        if v == 0 || i == 0 {
            break;
        }
    }
    out.extend_from_slice(buf.get(i..).unwrap_or(&[]));
}

fn push_hex8(out: &mut Vec<u8>, v: u32) {
    for shift in (0..8).rev() {
        let nibble = ((v >> (shift * 4)) & 0xF) as usize;
        out.push(HEX_DIGITS.get(nibble).copied().unwrap_or(b'0'));
    }
}

fn push_dec(out: &mut Vec<u8>, v: i64) {
    out.push(if v < 0 { b'-' } else { b'+' });
    let mut m = v.unsigned_abs();
    let mut buf = [b'0'; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        if let Some(slot) = buf.get_mut(i) {
            *slot = b'0' + (m % 10) as u8;
        }
        m /= 10;
        if m == 0 || i == 0 {
            break;
        }
    }
    out.extend_from_slice(buf.get(i..).unwrap_or(&[]));
}

/// Checks that CoLa-A text does not contain STX/ETX.
pub(crate) fn check_ascii_text(field: &'static str, v: &[u8]) -> Result<(), EmitError> {
    match v.iter().position(|&b| b == STX || b == ETX) {
        Some(index) => Err(EmitError::ControlByte {
            field,
            byte: v.get(index).copied().unwrap_or(0),
            index,
        }),
        None => Ok(()),
    }
}

/// Printable ASCII without space: what command names, channel names and event types use.
pub(crate) fn is_name_byte(b: u8) -> bool {
    (0x21..=0x7E).contains(&b)
}

/// Writes the parameters of one telegram after its command name.
pub(crate) struct Writer<'a> {
    dialect: Dialect,
    out: &'a mut Vec<u8>,
    started: bool,
}

impl<'a> Writer<'a> {
    pub(crate) fn new(dialect: Dialect, out: &'a mut Vec<u8>) -> Writer<'a> {
        Writer {
            dialect,
            out,
            started: false,
        }
    }

    fn sep(&mut self) {
        match self.dialect {
            Dialect::ColaA => self.out.push(b' '),
            Dialect::ColaB => {
                if !self.started {
                    self.out.push(b' ');
                }
            }
        }
        self.started = true;
    }

    fn unsigned(&mut self, v: u64, be: &[u8], style: Style) {
        self.sep();
        match self.dialect {
            Dialect::ColaA => match style {
                Style::Hex => push_hex(self.out, v),
                Style::Dec => push_dec(self.out, v as i64),
            },
            Dialect::ColaB => self.out.extend_from_slice(be),
        }
    }

    pub(crate) fn u8(&mut self, v: u8, style: Style) {
        self.unsigned(u64::from(v), &[v], style);
    }

    pub(crate) fn u16(&mut self, v: u16, style: Style) {
        self.unsigned(u64::from(v), &v.to_be_bytes(), style);
    }

    pub(crate) fn u32(&mut self, v: u32, style: Style) {
        self.unsigned(u64::from(v), &v.to_be_bytes(), style);
    }

    pub(crate) fn i32(&mut self, v: i32, style: Style) {
        self.sep();
        match self.dialect {
            Dialect::ColaA => match style {
                Style::Hex => push_hex(self.out, u64::from(v as u32)),
                Style::Dec => push_dec(self.out, i64::from(v)),
            },
            Dialect::ColaB => self.out.extend_from_slice(&v.to_be_bytes()),
        }
    }

    pub(crate) fn f32(&mut self, v: f32) {
        self.sep();
        match self.dialect {
            Dialect::ColaA => push_hex8(self.out, v.to_bits()),
            Dialect::ColaB => self.out.extend_from_slice(&v.to_bits().to_be_bytes()),
        }
    }

    /// A 0/1 flag of one byte (u8 in CoLa-B).
    pub(crate) fn bool8(&mut self, v: bool) {
        self.u8(u8::from(v), Style::Hex);
    }

    /// A 0/1 flag of two bytes (u16 in CoLa-B), as in the LMDscandata tail blocks.
    pub(crate) fn flag16(&mut self, v: bool) {
        self.u16(u16::from(v), Style::Hex);
    }

    /// Fixed-width printable text (channel name, event type): a token / raw bytes.
    pub(crate) fn ident(&mut self, v: &[u8]) {
        self.sep();
        self.out.extend_from_slice(v);
    }

    /// Length-prefixed string.
    pub(crate) fn flex(&mut self, field: &'static str, v: &[u8]) -> Result<(), EmitError> {
        let len = u16::try_from(v.len()).map_err(|_| EmitError::TooLong {
            field,
            len: v.len(),
            max: usize::from(u16::MAX),
        })?;
        if self.dialect == Dialect::ColaA {
            check_ascii_text(field, v)?;
        }
        self.u16(len, Style::Hex);
        match self.dialect {
            Dialect::ColaA => {
                if !v.is_empty() {
                    self.out.push(b' ');
                    self.out.extend_from_slice(v);
                }
            }
            Dialect::ColaB => self.out.extend_from_slice(v),
        }
        Ok(())
    }

    /// Bytes kept verbatim from a parsed telegram (they include their own separators).
    pub(crate) fn verbatim(&mut self, field: &'static str, v: &[u8]) -> Result<(), EmitError> {
        if self.dialect == Dialect::ColaA {
            check_ascii_text(field, v)?;
        }
        if !v.is_empty() {
            self.started = true;
        }
        self.out.extend_from_slice(v);
        Ok(())
    }
}

enum Num {
    Hex(u64),
    Dec(i128),
}

fn parse_num(token: &[u8]) -> Result<Num, ParseErrorKind> {
    let not_a_number = || ParseErrorKind::NotANumber {
        token: TokenText::new(token),
    };
    let too_large = |max: i64| ParseErrorKind::OutOfRange {
        token: TokenText::new(token),
        min: i64::MIN,
        max,
    };
    match token.split_first() {
        Some((&sign, digits)) if sign == b'+' || sign == b'-' => {
            if digits.is_empty() {
                return Err(not_a_number());
            }
            let mut m: u64 = 0;
            for &d in digits {
                if !d.is_ascii_digit() {
                    return Err(not_a_number());
                }
                m = m
                    .checked_mul(10)
                    .and_then(|m| m.checked_add(u64::from(d - b'0')))
                    .ok_or_else(|| too_large(i64::MAX))?;
            }
            let m = i128::from(m);
            Ok(Num::Dec(if sign == b'-' { -m } else { m }))
        }
        Some(_) => {
            let mut v: u64 = 0;
            for &d in token {
                let nibble = match d {
                    b'0'..=b'9' => d - b'0',
                    b'A'..=b'F' => d - b'A' + 10,
                    b'a'..=b'f' => d - b'a' + 10,
                    _ => return Err(not_a_number()),
                };
                if v > (u64::MAX >> 4) {
                    return Err(too_large(i64::MAX));
                }
                v = (v << 4) | u64::from(nibble);
            }
            Ok(Num::Hex(v))
        }
        None => Err(not_a_number()),
    }
}

/// Reads the parameters of one telegram, keeping track of the payload offset for errors.
#[derive(Clone)]
pub(crate) struct Reader<'a> {
    dialect: Dialect,
    payload: &'a [u8],
    pos: usize,
    command: &'static str,
}

impl<'a> Reader<'a> {
    /// `start` is the payload offset right after the command name (at the separating space,
    /// or at the end).
    pub(crate) fn new(
        dialect: Dialect,
        payload: &'a [u8],
        start: usize,
        command: &'static str,
    ) -> Result<Reader<'a>, ParseError> {
        let mut r = Reader {
            dialect,
            payload,
            pos: start,
            command,
        };
        if dialect == Dialect::ColaB {
            match payload.get(start) {
                None => {}
                Some(b' ') => r.pos = start.saturating_add(1),
                Some(&got) => {
                    return Err(r.err(
                        "separator after the command name",
                        start,
                        ParseErrorKind::ExpectedSpace { got },
                    ));
                }
            }
        }
        Ok(r)
    }

    pub(crate) fn err(
        &self,
        field: &'static str,
        offset: usize,
        kind: ParseErrorKind,
    ) -> ParseError {
        ParseError {
            dialect: self.dialect,
            command: self.command,
            field,
            offset,
            kind,
        }
    }

    /// Payload offset of the next field (CoLa-A: of its token, after the separator).
    pub(crate) fn next_offset(&self) -> usize {
        match self.dialect {
            Dialect::ColaA => self
                .pos
                .saturating_add(self.remaining().iter().take_while(|&&b| b == b' ').count()),
            Dialect::ColaB => self.pos,
        }
    }

    fn remaining(&self) -> &'a [u8] {
        self.payload.get(self.pos..).unwrap_or(&[])
    }

    /// How many items of `count` could possibly still follow, for `Vec::with_capacity`: never
    /// more than the remaining bytes can hold, so a forged count cannot make us allocate.
    pub(crate) fn capacity_hint(&self, count: u16, binary_size: usize) -> usize {
        let per_item = match self.dialect {
            Dialect::ColaA => 2,
            Dialect::ColaB => binary_size.max(1),
        };
        usize::from(count).min(self.remaining().len() / per_item)
    }

    /// CoLa-B: the next `n` bytes.
    fn take(&mut self, field: &'static str, n: usize) -> Result<&'a [u8], ParseError> {
        let rest = self.remaining();
        match rest.get(..n) {
            Some(bytes) => {
                self.pos = self.pos.saturating_add(n);
                Ok(bytes)
            }
            None => Err(self.err(
                field,
                self.pos,
                ParseErrorKind::Truncated {
                    needed: n,
                    available: rest.len(),
                },
            )),
        }
    }

    /// CoLa-A: skips the separating space(s), returns the next token and its offset.
    fn token(&mut self, field: &'static str) -> Result<(usize, &'a [u8]), ParseError> {
        let rest = self.remaining();
        let spaces = rest.iter().take_while(|&&b| b == b' ').count();
        if spaces == 0 {
            return match rest.first() {
                None => Err(self.err(field, self.pos, ParseErrorKind::MissingToken)),
                Some(&got) => Err(self.err(field, self.pos, ParseErrorKind::ExpectedSpace { got })),
            };
        }
        let after = rest.get(spaces..).unwrap_or(&[]);
        let start = self.pos.saturating_add(spaces);
        if after.is_empty() {
            return Err(self.err(field, start, ParseErrorKind::MissingToken));
        }
        let len = after.iter().take_while(|&&b| b != b' ').count();
        self.pos = start.saturating_add(len);
        Ok((start, after.get(..len).unwrap_or(&[])))
    }

    fn unsigned(&mut self, field: &'static str, width: usize) -> Result<u64, ParseError> {
        let max: u64 = match width {
            1 => u64::from(u8::MAX),
            2 => u64::from(u16::MAX),
            _ => u64::from(u32::MAX),
        };
        match self.dialect {
            Dialect::ColaB => {
                let bytes = self.take(field, width)?;
                Ok(bytes.iter().fold(0u64, |acc, &b| (acc << 8) | u64::from(b)))
            }
            Dialect::ColaA => {
                let (offset, token) = self.token(field)?;
                let out_of_range = || {
                    self.err(
                        field,
                        offset,
                        ParseErrorKind::OutOfRange {
                            token: TokenText::new(token),
                            min: 0,
                            max: max as i64,
                        },
                    )
                };
                match parse_num(token).map_err(|k| self.err(field, offset, k))? {
                    Num::Hex(v) if v <= max => Ok(v),
                    Num::Dec(v) if (0..=i128::from(max)).contains(&v) => Ok(v as u64),
                    _ => Err(out_of_range()),
                }
            }
        }
    }

    pub(crate) fn u8(&mut self, field: &'static str) -> Result<u8, ParseError> {
        Ok(self.unsigned(field, 1)? as u8)
    }

    pub(crate) fn u16(&mut self, field: &'static str) -> Result<u16, ParseError> {
        Ok(self.unsigned(field, 2)? as u16)
    }

    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, ParseError> {
        Ok(self.unsigned(field, 4)? as u32)
    }

    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32, ParseError> {
        match self.dialect {
            Dialect::ColaB => {
                let bytes = self.take(field, 4)?;
                Ok(i32::from_be_bytes(bytes.try_into().unwrap_or([0; 4])))
            }
            Dialect::ColaA => {
                let (offset, token) = self.token(field)?;
                match parse_num(token).map_err(|k| self.err(field, offset, k))? {
                    // Hex is the 32-bit two's complement, as the devices write it.
                    Num::Hex(v) if v <= u64::from(u32::MAX) => Ok(v as u32 as i32),
                    Num::Dec(v) if (i128::from(i32::MIN)..=i128::from(i32::MAX)).contains(&v) => {
                        Ok(v as i32)
                    }
                    _ => Err(self.err(
                        field,
                        offset,
                        ParseErrorKind::OutOfRange {
                            token: TokenText::new(token),
                            min: i64::from(i32::MIN),
                            max: i64::from(u32::MAX),
                        },
                    )),
                }
            }
        }
    }

    /// IEEE-754 single precision: 4 bytes big-endian / 8 hex digits of its bits.
    pub(crate) fn f32(&mut self, field: &'static str) -> Result<f32, ParseError> {
        match self.dialect {
            Dialect::ColaB => Ok(f32::from_bits(self.u32(field)?)),
            Dialect::ColaA => {
                let (offset, token) = self.token(field)?;
                match parse_num(token).map_err(|k| self.err(field, offset, k))? {
                    Num::Hex(v) if v <= u64::from(u32::MAX) => Ok(f32::from_bits(v as u32)),
                    Num::Hex(_) => Err(self.err(
                        field,
                        offset,
                        ParseErrorKind::OutOfRange {
                            token: TokenText::new(token),
                            min: 0,
                            max: i64::from(u32::MAX),
                        },
                    )),
                    // A float is sent as its bit pattern in hex, never as signed decimal.
                    Num::Dec(_) => Err(self.err(
                        field,
                        offset,
                        ParseErrorKind::NotANumber {
                            token: TokenText::new(token),
                        },
                    )),
                }
            }
        }
    }

    fn flag(&mut self, field: &'static str, width: usize) -> Result<bool, ParseError> {
        let offset = self.next_offset();
        match self.unsigned(field, width)? {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(self.err(
                field,
                offset,
                ParseErrorKind::InvalidValue {
                    value,
                    expected: "0 or 1",
                },
            )),
        }
    }

    /// A 0/1 flag of one byte.
    pub(crate) fn bool8(&mut self, field: &'static str) -> Result<bool, ParseError> {
        self.flag(field, 1)
    }

    /// A 0/1 flag of two bytes (LMDscandata tail blocks).
    pub(crate) fn flag16(&mut self, field: &'static str) -> Result<bool, ParseError> {
        self.flag(field, 2)
    }

    /// Fixed-width printable text: `N` raw bytes / a token of exactly `N` characters.
    pub(crate) fn ident<const N: usize>(
        &mut self,
        field: &'static str,
    ) -> Result<[u8; N], ParseError> {
        let (offset, bytes) = match self.dialect {
            Dialect::ColaB => {
                let offset = self.pos;
                (offset, self.take(field, N)?)
            }
            Dialect::ColaA => self.token(field)?,
        };
        let Ok(out) = <[u8; N]>::try_from(bytes) else {
            return Err(self.err(
                field,
                offset,
                ParseErrorKind::WrongLength {
                    expected: N,
                    got: bytes.len(),
                },
            ));
        };
        if let Some(i) = bytes.iter().position(|&b| !is_name_byte(b)) {
            return Err(self.err(
                field,
                offset.saturating_add(i),
                ParseErrorKind::NotPrintable {
                    byte: bytes.get(i).copied().unwrap_or(0),
                },
            ));
        }
        Ok(out)
    }

    /// Length-prefixed string.
    pub(crate) fn flex(&mut self, field: &'static str) -> Result<Vec<u8>, ParseError> {
        let len = usize::from(self.u16(field)?);
        match self.dialect {
            Dialect::ColaB => Ok(self.take(field, len)?.to_vec()),
            Dialect::ColaA => {
                if len == 0 {
                    return Ok(Vec::new());
                }
                match self.remaining().first() {
                    Some(b' ') => self.pos = self.pos.saturating_add(1),
                    Some(&got) => {
                        return Err(self.err(
                            field,
                            self.pos,
                            ParseErrorKind::ExpectedSpace { got },
                        ));
                    }
                    None => return Err(self.err(field, self.pos, ParseErrorKind::MissingToken)),
                }
                let rest = self.remaining();
                let Some(text) = rest.get(..len) else {
                    return Err(self.err(
                        field,
                        self.pos,
                        ParseErrorKind::Truncated {
                            needed: len,
                            available: rest.len(),
                        },
                    ));
                };
                let end = self.pos.saturating_add(len);
                match self.payload.get(end) {
                    None | Some(b' ') => {}
                    Some(&got) => {
                        return Err(self.err(field, end, ParseErrorKind::ExpectedSpace { got }));
                    }
                }
                self.pos = end;
                Ok(text.to_vec())
            }
        }
    }

    /// Everything not read yet, verbatim (CoLa-A: including the leading separator).
    pub(crate) fn rest(&mut self) -> &'a [u8] {
        let rest = self.remaining();
        self.pos = self.payload.len();
        rest
    }

    /// Checks that every byte was consumed (CoLa-A: trailing spaces are tolerated).
    pub(crate) fn finish(&self) -> Result<(), ParseError> {
        let rest = self.remaining();
        let unexpected = match self.dialect {
            Dialect::ColaA => rest.iter().filter(|&&b| b != b' ').count() > 0,
            Dialect::ColaB => !rest.is_empty(),
        };
        if unexpected {
            let skip = match self.dialect {
                Dialect::ColaA => rest.iter().take_while(|&&b| b == b' ').count(),
                Dialect::ColaB => 0,
            };
            return Err(self.err(
                "end of telegram",
                self.pos.saturating_add(skip),
                ParseErrorKind::TrailingData {
                    len: rest.len().saturating_sub(skip),
                },
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn reader(dialect: Dialect, params: &[u8]) -> Reader<'_> {
        Reader::new(dialect, params, 0, "test").unwrap()
    }

    #[test]
    fn ascii_number_formats() {
        let mut out = Vec::new();
        let mut w = Writer::new(Dialect::ColaA, &mut out);
        w.u32(2500, Style::Dec);
        w.u32(2500, Style::Hex);
        w.i32(-450_000, Style::Dec);
        w.i32(-450_000, Style::Hex);
        w.u16(0, Style::Hex);
        w.u16(0, Style::Dec);
        w.f32(1.0);
        w.f32(0.0);
        assert_eq!(out, b" +2500 9C4 -450000 FFF92230 0 +0 3F800000 00000000");
    }

    #[test]
    fn ascii_numbers_parse_hex_and_signed_decimal() {
        let mut r = reader(
            Dialect::ColaA,
            b" +2500 9c4 -450000 FFF92230 00000001 +0 3F800000",
        );
        assert_eq!(r.u32("a").unwrap(), 2500);
        assert_eq!(r.u32("b").unwrap(), 2500);
        assert_eq!(r.i32("c").unwrap(), -450_000);
        assert_eq!(r.i32("d").unwrap(), -450_000);
        assert_eq!(r.u8("e").unwrap(), 1);
        assert_eq!(r.u16("f").unwrap(), 0);
        assert_eq!(r.f32("g").unwrap(), 1.0);
        r.finish().unwrap();
    }

    #[test]
    fn ascii_out_of_range_and_garbage() {
        let e = reader(Dialect::ColaA, b" 1FF").u8("level").unwrap_err();
        assert_eq!(
            e.kind,
            ParseErrorKind::OutOfRange {
                token: TokenText::new(b"1FF"),
                min: 0,
                max: 255
            }
        );
        assert_eq!(e.offset, 1);
        let e = reader(Dialect::ColaA, b" -1").u16("x").unwrap_err();
        assert!(matches!(e.kind, ParseErrorKind::OutOfRange { .. }));
        let e = reader(Dialect::ColaA, b" 12G4").u16("x").unwrap_err();
        assert!(matches!(e.kind, ParseErrorKind::NotANumber { .. }));
        let e = reader(Dialect::ColaA, b" +").u16("x").unwrap_err();
        assert!(matches!(e.kind, ParseErrorKind::NotANumber { .. }));
        let e = reader(Dialect::ColaA, b" FFFFFFFFFFFFFFFFFF")
            .u32("x")
            .unwrap_err();
        assert!(matches!(e.kind, ParseErrorKind::OutOfRange { .. }));
        let e = reader(Dialect::ColaA, b" +99999999999999999999999")
            .u32("x")
            .unwrap_err();
        assert!(matches!(e.kind, ParseErrorKind::OutOfRange { .. }));
        let e = reader(Dialect::ColaA, b"").u32("x").unwrap_err();
        assert_eq!(e.kind, ParseErrorKind::MissingToken);
    }

    #[test]
    fn binary_fields_are_big_endian() {
        let mut out = Vec::new();
        let mut w = Writer::new(Dialect::ColaB, &mut out);
        w.u8(3, Style::Hex);
        w.u32(0xF472_4744, Style::Hex);
        w.i32(-450_000, Style::Dec);
        w.flex("s", b"ab").unwrap();
        assert_eq!(out, b" \x03\xF4\x72\x47\x44\xFF\xF9\x22\x30\x00\x02ab");
        let mut r = reader(Dialect::ColaB, &out);
        assert_eq!(r.u8("a").unwrap(), 3);
        assert_eq!(r.u32("b").unwrap(), 0xF472_4744);
        assert_eq!(r.i32("c").unwrap(), -450_000);
        assert_eq!(r.flex("s").unwrap(), b"ab");
        r.finish().unwrap();
        let e = r.u16("missing").unwrap_err();
        assert_eq!(
            e.kind,
            ParseErrorKind::Truncated {
                needed: 2,
                available: 0
            }
        );
    }

    #[test]
    fn ascii_flex_string_may_contain_spaces() {
        let mut out = Vec::new();
        let mut w = Writer::new(Dialect::ColaA, &mut out);
        w.flex("name", b"LMS 151").unwrap();
        w.flex("empty", b"").unwrap();
        w.u8(1, Style::Hex);
        assert_eq!(out, b" 7 LMS 151 0 1");
        let mut r = reader(Dialect::ColaA, &out);
        assert_eq!(r.flex("name").unwrap(), b"LMS 151");
        assert_eq!(r.flex("empty").unwrap(), b"");
        assert_eq!(r.u8("x").unwrap(), 1);
        r.finish().unwrap();
        assert!(matches!(
            Writer::new(Dialect::ColaA, &mut Vec::new()).flex("name", b"a\x03"),
            Err(EmitError::ControlByte {
                byte: 3,
                index: 1,
                ..
            })
        ));
    }

    #[test]
    fn flags_must_be_zero_or_one() {
        let e = reader(Dialect::ColaB, b" \x00\x02")
            .flag16("position flag")
            .unwrap_err();
        assert_eq!(
            e.kind,
            ParseErrorKind::InvalidValue {
                value: 2,
                expected: "0 or 1"
            }
        );
    }

    #[test]
    fn trailing_data_is_reported() {
        let r = reader(Dialect::ColaA, b"  ");
        r.finish().unwrap();
        let mut r = reader(Dialect::ColaA, b" 1 2");
        r.u8("x").unwrap();
        let e = r.finish().unwrap_err();
        assert_eq!(e.kind, ParseErrorKind::TrailingData { len: 1 });
        assert_eq!(e.offset, 3);
    }
}
