//! ASCII reader (spec §2): a byte lexer over `&[u8]` and a recursive-descent parser that builds
//! the [`Document`] directly.
//!
//! ```text
//! #Inventor V2.1 ascii
//! DEF Body Separator {
//!     Material { diffuseColor [ 1 0 0, 0 1 0 ] shininess 0.5 ~ }
//!     DEF Box Cube { width 2 }
//!     Transform { translation 0 0 0 = USE Box.width }   # a connection: parsed, not evaluated
//!     USE Box                                           # the same node again (a DAG)
//! }
//! ```
//!
//! The reader is the lenient superset of SGI's and Coin's (spec §2.11): MF lists with or
//! without commas, `+5` is 5, `-0x2` is −2, decimal image pixels, DEF/USE names that end at
//! `{ } [ ] ,`, comments wherever whitespace may be. Unknown classes without `fields [...]`
//! are skipped with a warning. From Coin it also takes a string that ends at `\"` before a
//! line feed (see `Lexer::quoted`), integers for the values of an enum an extension node
//! declares, and `NULL` in a child list (both stop the list there; this reader skips it).
//!
//! Invariants the code relies on:
//! - Nodes get their [`NodeId`] when their record starts (pre-order, file order), exactly as
//!   the binary reader allocates them, so documents from both encodings compare by id.
//! - Nothing here indexes file bytes without a bound check, and no allocation is sized by a
//!   count read from the file without bounding it by the bytes left.
//! - Every nested node passes through `Context::enter`, so nesting depth (children, SFNode
//!   values and connection sources alike) is bounded and deep input is an error, never a stack
//!   overflow.
//! - Errors inside the parser are boxed `Failure`s (one pointer wide), so the hot paths that
//!   return `Result<f32, _>` stay cheap; they become [`ParseError`]s at the boundary, where the
//!   line and column are computed.

use crate::document::{Connection, Document, Extension, Field, Node, NodeId, Span, Warning};
use crate::error::{ErrorKind, ParseError};
use crate::name::Name;
use crate::read::{Context, SourceInfo};
use crate::schema::{self, FieldSpec, NodeClass};
use crate::value::{FieldType, Image, Image3, IvString, Value};
use std::collections::HashMap;

// ---------------------------------------------------------------------------------------------
// Byte classes

/// C `isspace`: space, tab, LF, CR, VT, FF (spec §2.2: CR is whitespace).
const WS: u8 = 1;
const IDENT_START: u8 = 2;
const IDENT: u8 = 4;
/// Characters a number token is made of: letters and digits (so `nan`, `0x1p3` and `1e5` come
/// out as one token to accept or reject whole), `+`, `-` and `.`.
const NUM: u8 = 8;
/// Characters that end a DEF/USE name or a bare string: whitespace and `{ } [ ] ,`.
const NAME_END: u8 = 16;

const fn byte_classes() -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let b = i as u8;
        let mut c = 0;
        if matches!(b, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c) {
            c |= WS | NAME_END;
        }
        if b.is_ascii_alphabetic() || b == b'_' {
            c |= IDENT_START | IDENT;
        }
        if b.is_ascii_digit() {
            c |= IDENT;
        }
        if b.is_ascii_alphanumeric() || b == b'+' || b == b'-' || b == b'.' {
            c |= NUM;
        }
        if matches!(b, b'{' | b'}' | b'[' | b']' | b',') {
            c |= NAME_END;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static CLASS: [u8; 256] = byte_classes();

#[inline]
fn is(b: u8, class: u8) -> bool {
    CLASS[b as usize] & class != 0
}

// ---------------------------------------------------------------------------------------------
// Errors

/// An error inside the parser: a byte offset and a kind, or a finished error from an include.
enum Failure {
    At(usize, ErrorKind),
    Full(ParseError),
}

type R<T> = Result<T, Box<Failure>>;

fn failure(at: usize, kind: ErrorKind) -> Box<Failure> {
    Box::new(Failure::At(at, kind))
}

fn into_parse_error(f: Failure, src: &[u8]) -> ParseError {
    match f {
        Failure::At(at, kind) => ParseError::text(src, at, kind),
        Failure::Full(e) => e,
    }
}

/// 1-based line and column (in bytes) of `at`; computed only for messages.
fn line_col(s: &[u8], at: usize) -> (usize, usize) {
    let at = at.min(s.len());
    let before = &s[..at];
    let line = 1 + before.iter().filter(|&&b| b == b'\n').count();
    let col = at
        - before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1)
        + 1;
    (line, col)
}

fn lossy(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// What the text at `at` is, for the "found" half of a message.
fn describe(s: &[u8], at: usize) -> String {
    match s.get(at) {
        None => "end of file".to_string(),
        Some(b'"') => {
            let end = s.len().min(at + 30);
            format!("the string `{}`…", lossy(&s[at..end]).replace('\n', " "))
        }
        Some(&b) if is(b, NUM | IDENT) => {
            let len = s[at..]
                .iter()
                .take(40)
                .take_while(|&&c| is(c, NUM | IDENT))
                .count();
            format!("`{}`", lossy(&s[at..at + len]))
        }
        Some(&b) if b.is_ascii_graphic() => format!("`{}`", b as char),
        Some(&b) => format!("byte 0x{b:02x}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Numbers

/// Powers of ten that are exact in `f32` (5^10 < 2^24).
const POW10: [f32; 11] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10];

/// Splits a leading sign off.
fn split_sign(tok: &[u8]) -> (bool, &[u8]) {
    match tok.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, tok),
    }
}

/// Parses `[+-]digits[.digits][(e|E)[+-]digits]` (also `.5` and `5.`); nothing else, so
/// `nan`, `inf` and hex floats are rejected. Returns `None` for malformed or non-finite input.
///
/// Short decimals (at most 2^24 as an integer mantissa, exponent within ±10) take Clinger's
/// fast path: both operands are exact in `f32`, so one IEEE multiply or divide is correctly
/// rounded. Everything else goes to the standard library's (correctly rounded) parser.
fn parse_f32(tok: &[u8]) -> Option<f32> {
    let (neg, d) = split_sign(tok);
    let (mant, exp, exact, end) = scan_decimal(d)?;
    if end != d.len() {
        return None;
    }
    if exact && mant <= 1 << 24 && (-10..=10).contains(&exp) {
        let m = mant as f32;
        let v = if exp >= 0 {
            m * POW10[exp as usize]
        } else {
            m / POW10[(-exp) as usize]
        };
        return Some(if neg { -v } else { v });
    }
    let v: f32 = std::str::from_utf8(tok).ok()?.parse().ok()?;
    v.is_finite().then_some(v)
}

/// Like [`parse_f32`] for `f64` (SFTime).
fn parse_f64(tok: &[u8]) -> Option<f64> {
    let (_, d) = split_sign(tok);
    let (_, _, _, end) = scan_decimal(d)?;
    if end != d.len() {
        return None;
    }
    let v: f64 = std::str::from_utf8(tok).ok()?.parse().ok()?;
    v.is_finite().then_some(v)
}

/// Scans an unsigned decimal real: returns the integer mantissa, the power of ten, whether the
/// mantissa holds every digit exactly, and where the scan stopped.
fn scan_decimal(d: &[u8]) -> Option<(u64, i32, bool, usize)> {
    const LIMIT: u64 = u64::MAX / 10 - 10;
    let mut i = 0;
    let mut mant: u64 = 0;
    let mut exp: i32 = 0;
    let mut any = false;
    let mut exact = true;
    while let Some(&b) = d.get(i) {
        if !b.is_ascii_digit() {
            break;
        }
        any = true;
        if mant < LIMIT {
            mant = mant * 10 + u64::from(b - b'0');
        } else {
            exact = false;
        }
        i += 1;
    }
    if d.get(i) == Some(&b'.') {
        i += 1;
        while let Some(&b) = d.get(i) {
            if !b.is_ascii_digit() {
                break;
            }
            any = true;
            if mant < LIMIT {
                mant = mant * 10 + u64::from(b - b'0');
                exp -= 1;
            } else {
                exact = false;
            }
            i += 1;
        }
    }
    if !any {
        return None;
    }
    if matches!(d.get(i), Some(b'e' | b'E')) {
        i += 1;
        let (eneg, skip) = match d.get(i) {
            Some(b'-') => (true, 1),
            Some(b'+') => (false, 1),
            _ => (false, 0),
        };
        i += skip;
        let mut e: i32 = 0;
        let mut digits = false;
        while let Some(&b) = d.get(i) {
            if !b.is_ascii_digit() {
                break;
            }
            digits = true;
            e = (e * 10 + i32::from(b - b'0')).min(100_000);
            i += 1;
        }
        if !digits {
            return None;
        }
        exp += if eneg { -e } else { e };
    }
    Some((mant, exp, exact, i))
}

/// Parses an integer: decimal, octal after a leading `0`, hex after `0x`, optional sign
/// (`+5` is 5, `-0x2` is −2: the sane readings of what SGI gets wrong, spec §2.2).
/// The magnitude must fit in 32 bits unsigned.
fn parse_int(tok: &[u8]) -> Option<i64> {
    let (neg, d) = split_sign(tok);
    let (radix, digits) = match d {
        [b'0', b'x' | b'X', rest @ ..] => (16, rest),
        [b'0', rest @ ..] if !rest.is_empty() => (8, rest),
        _ => (10, d),
    };
    if digits.is_empty() {
        return None;
    }
    let mut v: u64 = 0;
    for &b in digits {
        let x = (b as char).to_digit(radix)?;
        v = v * u64::from(radix) + u64::from(x);
        if v > u64::from(u32::MAX) {
            return None;
        }
    }
    let v = v as i64;
    Some(if neg { -v } else { v })
}

// ---------------------------------------------------------------------------------------------
// Lexer and plain (non-node) values

struct Lexer<'a> {
    s: &'a [u8],
    pos: usize,
    /// Where a quoted string first ended at `\"` before a line feed (Coin's rule, see
    /// [`Lexer::quoted`]), for the one warning that says so.
    coin_eol: Option<usize>,
}

impl<'a> Lexer<'a> {
    /// Skips whitespace and `#` comments (to end of line).
    #[inline]
    fn skip_ws(&mut self) {
        let s = self.s;
        let mut i = self.pos;
        while let Some(&b) = s.get(i) {
            if is(b, WS) {
                i += 1;
            } else if b == b'#' {
                i += s[i..]
                    .iter()
                    // A comment ends at LF or CR (CR alone ends lines in old Mac files).
                    .position(|&c| c == b'\n' || c == b'\r')
                    .unwrap_or(s.len() - i);
            } else {
                break;
            }
        }
        self.pos = i;
    }

    #[inline]
    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.s.get(self.pos).copied()
    }

    #[inline]
    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    /// The identifier at the current position (after whitespace), not consumed.
    fn peek_ident(&mut self) -> Option<&'a str> {
        self.skip_ws();
        let s = self.s;
        let start = self.pos;
        if !is(*s.get(start)?, IDENT_START) {
            return None;
        }
        let len = s[start..].iter().take_while(|&&b| is(b, IDENT)).count();
        // Identifiers are ASCII by construction, so this cannot fail.
        std::str::from_utf8(&s[start..start + len]).ok()
    }

    /// Reads an identifier (`[A-Za-z_][A-Za-z0-9_]*`), or returns `None` and consumes nothing.
    fn ident(&mut self) -> Option<&'a str> {
        let id = self.peek_ident()?;
        self.pos += id.len();
        Some(id)
    }

    /// Reads a number token (a maximal run of [`NUM`] bytes) after skipping whitespace.
    #[inline]
    fn number_token(&mut self) -> (usize, &'a [u8]) {
        self.skip_ws();
        let s = self.s;
        let start = self.pos;
        let len = s[start..].iter().take_while(|&&b| is(b, NUM)).count();
        self.pos = start + len;
        (start, &s[start..start + len])
    }

    /// "Expected `what`, found <what is here>" at the current position.
    fn expected(&mut self, what: impl Into<String>) -> Box<Failure> {
        self.skip_ws();
        self.expected_at(self.pos, what)
    }

    fn expected_at(&self, at: usize, what: impl Into<String>) -> Box<Failure> {
        failure(
            at,
            ErrorKind::Expected {
                expected: what.into(),
                found: describe(self.s, at),
            },
        )
    }

    fn bad_number(&self, start: usize, tok: &[u8], expected: &str) -> Box<Failure> {
        if tok.is_empty() {
            return self.expected_at(start, expected);
        }
        let text: String = lossy(tok).chars().take(40).collect();
        failure(
            start,
            ErrorKind::BadNumber {
                text,
                expected: expected.to_string(),
            },
        )
    }

    #[inline]
    fn f32(&mut self) -> R<f32> {
        let (start, tok) = self.number_token();
        parse_f32(tok).ok_or_else(|| self.bad_number(start, tok, "a finite number"))
    }

    fn f64(&mut self) -> R<f64> {
        let (start, tok) = self.number_token();
        parse_f64(tok).ok_or_else(|| self.bad_number(start, tok, "a finite number"))
    }

    #[inline]
    fn floats<const N: usize>(&mut self) -> R<[f32; N]> {
        let mut a = [0.0; N];
        for x in &mut a {
            *x = self.f32()?;
        }
        Ok(a)
    }

    /// `N` values read by `one` (Coin's double and integer vectors).
    fn array<T: Copy + Default, const N: usize>(
        &mut self,
        mut one: impl FnMut(&mut Self) -> R<T>,
    ) -> R<[T; N]> {
        let mut a = [T::default(); N];
        for x in &mut a {
            *x = one(self)?;
        }
        Ok(a)
    }

    /// A 32-bit integer. As in C, values from 2^31 to 2^32−1 (usually hex masks) wrap to
    /// negative numbers: `0xffffffff` is −1.
    #[inline]
    fn i32(&mut self) -> R<i32> {
        let (start, tok) = self.number_token();
        match parse_int(tok) {
            Some(v) if v >= i64::from(i32::MIN) => Ok(v as u32 as i32),
            _ => Err(self.bad_number(start, tok, "a 32-bit integer")),
        }
    }

    /// SFShort and SFUShort: read as 32-bit integers and truncated like a C cast (70000 in an
    /// SFShort is 4464; the value is kept as the short's value widened to `i32`).
    fn short(&mut self, unsigned: bool) -> R<i32> {
        let v = self.i32()?;
        Ok(if unsigned {
            i32::from(v as u16)
        } else {
            i32::from(v as i16)
        })
    }

    fn u32(&mut self) -> R<u32> {
        let (start, tok) = self.number_token();
        match parse_int(tok) {
            Some(v) if v >= 0 => Ok(v as u32),
            _ => Err(self.bad_number(start, tok, "an unsigned 32-bit integer")),
        }
    }

    fn bool(&mut self) -> R<bool> {
        let (start, tok) = self.number_token();
        match tok {
            b"TRUE" | b"1" => Ok(true),
            b"FALSE" | b"0" => Ok(false),
            _ => Err(self.expected_at(start, "TRUE, FALSE, 0 or 1")),
        }
    }

    /// An enum or bitmask value name, checked against the field's names (an empty table, as
    /// extension fields have, accepts any identifier, as SGI does).
    ///
    /// A field without names (an extension node's `fields [ SFEnum e ]`) also takes an
    /// integer, as Coin does (SGI does not): `e 3` is kept as the name `3`.
    fn enum_name(&mut self, field: &str, enums: Enums) -> R<Name> {
        self.skip_ws();
        let at = self.pos;
        if enums.list().is_empty()
            && self
                .s
                .get(at)
                .is_some_and(|b| b.is_ascii_digit() || *b == b'-')
        {
            let (start, tok) = self.number_token();
            return match parse_int(tok) {
                Some(v) if i32::try_from(v).is_ok() => Ok(Name::from(v.to_string())),
                _ => Err(self.bad_number(start, tok, "an enum value (a name or a 32-bit integer)")),
            };
        }
        let Some(id) = self.ident() else {
            let names: Vec<&str> = enums.list().iter().map(|(n, _)| n.as_str()).collect();
            return Err(self.expected_at(
                at,
                format!("a value name for field `{field}` ({})", names.join(", ")),
            ));
        };
        if let Some(name) = enums.find(id) {
            return Ok(name);
        }
        if !enums.list().is_empty() {
            return Err(failure(
                at,
                ErrorKind::UnknownEnum {
                    field: field.to_string(),
                    value: id.to_string(),
                    expected: enums.list().iter().map(|(n, _)| n.clone()).collect(),
                },
            ));
        }
        Ok(Name::from(id))
    }

    /// `NAME` or `( A | B | ... )`.
    fn bitmask(&mut self, field: &str, enums: Enums) -> R<Vec<Name>> {
        if !self.eat(b'(') {
            return Ok(vec![self.enum_name(field, enums)?]);
        }
        let mut names = Vec::new();
        if self.eat(b')') {
            return Ok(names);
        }
        loop {
            names.push(self.enum_name(field, enums)?);
            if self.eat(b')') {
                return Ok(names);
            }
            if !self.eat(b'|') {
                return Err(self.expected(format!("`|` or `)` in the value of field `{field}`")));
            }
        }
    }

    /// A quoted string (the only escape is `\"`; newlines are kept) or a bare run of
    /// characters up to whitespace or `{ } [ ] ,`. Bytes are kept exactly.
    fn string(&mut self) -> R<IvString> {
        match self.peek() {
            Some(b'"') => self.quoted().map(IvString),
            Some(_) => {
                let s = self.s;
                let start = self.pos;
                let len = s[start..].iter().take_while(|&&b| !is(b, NAME_END)).count();
                if len == 0 {
                    return Err(self.expected("a string"));
                }
                self.pos += len;
                Ok(IvString(s[start..start + len].to_vec()))
            }
            None => Err(self.expected("a string")),
        }
    }

    /// Reads a quoted string whose `"` is at the current position.
    ///
    /// SGI's rule: `\"` is an escaped quote, any other backslash is kept. Coin's reader has
    /// one exception, followed here because Coin writes a string that ends in a backslash
    /// (`C:\temp\`) as `"C:\temp\"` with nothing after it on the line: a `\"` immediately
    /// followed by a line feed ends the string and the backslash is kept. Only LF counts (not
    /// CR LF, spaces or a comment before the line end, nor the end of the file: Coin 4.0 reads
    /// all of those as an escaped quote, checked with `SoDB::readAll`). Everywhere else SGI's
    /// reading holds, so a string cannot hold a `"` that is followed by a line feed.
    fn quoted(&mut self) -> R<Vec<u8>> {
        let s = self.s;
        let open = self.pos;
        let mut i = open + 1;
        let mut out = Vec::new();
        loop {
            // Copy the run up to the next quote or backslash in one go.
            let run = s
                .get(i..)
                .unwrap_or(&[])
                .iter()
                .take_while(|&&b| b != b'"' && b != b'\\')
                .count();
            out.extend_from_slice(&s[i..i + run]);
            i += run;
            match s.get(i) {
                None => {
                    let (line, col) = line_col(s, open);
                    return Err(self.expected_at(
                        s.len(),
                        format!("`\"` closing the string that starts at {line}:{col}"),
                    ));
                }
                Some(b'"') => {
                    self.pos = i + 1;
                    return Ok(out);
                }
                Some(_) => {
                    // A backslash: only `\"` is an escape; anything else stays literally.
                    if s.get(i + 1) == Some(&b'"') && s.get(i + 2) == Some(&b'\n') {
                        out.push(b'\\');
                        self.coin_eol.get_or_insert(i);
                        self.pos = i + 2;
                        return Ok(out);
                    } else if s.get(i + 1) == Some(&b'"') {
                        out.push(b'"');
                        i += 2;
                    } else {
                        out.push(b'\\');
                        i += 1;
                    }
                }
            }
        }
    }

    /// A DEF or USE name: a quoted string or a run up to whitespace or `{ } [ ] ,` (and `.`
    /// when `split_dot`, for `USE name.output` connections).
    fn name(&mut self, split_dot: bool, what: &str) -> R<Vec<u8>> {
        match self.peek() {
            Some(b'"') => self.quoted(),
            _ => {
                let s = self.s;
                let start = self.pos;
                let len = s[start..]
                    .iter()
                    .take_while(|&&b| !(is(b, NAME_END) || split_dot && b == b'.'))
                    .count();
                if len == 0 {
                    return Err(self.expected(what));
                }
                self.pos += len;
                Ok(s[start..start + len].to_vec())
            }
        }
    }

    /// `width height components` and `width × height` pixels, each an integer packing its
    /// components high byte first (spec §2.5). Decimal pixels are accepted as well as hex.
    fn image(&mut self) -> R<Image> {
        self.skip_ws();
        let wat = self.pos;
        let width = self.u32()?;
        let height = self.u32()?;
        let (cat, ctok) = self.number_token();
        let components = match parse_int(ctok) {
            Some(c @ 0..=4) => c as u32,
            _ => return Err(self.bad_number(cat, ctok, "an image component count from 0 to 4")),
        };
        // Every pixel takes at least one digit and one separator, so the text left bounds the
        // count before anything is allocated.
        let count = u64::from(width) * u64::from(height);
        let max = (self.s.len().saturating_sub(self.pos) as u64).div_ceil(2);
        if count > max {
            return Err(failure(
                wat,
                ErrorKind::CountTooLarge {
                    what: format!("SFImage pixel count {width} × {height} ="),
                    count: count as i64,
                    max,
                },
            ));
        }
        let pixels = self.packed_pixels(count as usize, components)?;
        Ok(Image {
            width,
            height,
            components,
            pixels,
        })
    }

    /// `count` pixels of `components` bytes, each written as one integer with the first
    /// component in its most significant byte used (spec §2.5). `count` was checked against
    /// the bytes left.
    fn packed_pixels(&mut self, count: usize, components: u32) -> R<Vec<u8>> {
        let mut pixels = Vec::with_capacity(count * components as usize);
        for _ in 0..count {
            let p = self.u32()?;
            for k in (0..components).rev() {
                pixels.push((p >> (8 * k)) as u8);
            }
        }
        Ok(pixels)
    }

    /// Coin's `SFImage3`: `width height depth components`, then `width × height × depth`
    /// pixels packed as in [`Self::image`].
    fn image3(&mut self) -> R<Image3> {
        self.skip_ws();
        let wat = self.pos;
        let width = self.u32()?;
        let height = self.u32()?;
        let depth = self.u32()?;
        let (cat, ctok) = self.number_token();
        let components = match parse_int(ctok) {
            Some(c @ 0..=4) => c as u32,
            _ => return Err(self.bad_number(cat, ctok, "an image component count from 0 to 4")),
        };
        let count = u128::from(width) * u128::from(height) * u128::from(depth);
        let max = (self.s.len().saturating_sub(self.pos) as u64).div_ceil(2);
        // As for SFImage, the pixels are read whatever the component count.
        if count > u128::from(max) {
            return Err(failure(
                wat,
                ErrorKind::CountTooLarge {
                    what: format!("SFImage3 pixel count {width} × {height} × {depth} ="),
                    count: i64::try_from(count).unwrap_or(i64::MAX),
                    max,
                },
            ));
        }
        let pixels = self.packed_pixels(count as usize, components)?;
        Ok(Image3 {
            width,
            height,
            depth,
            components,
            pixels,
        })
    }

    /// An MF value: `[ v, v, ... ]` (commas optional, trailing comma allowed) or one value.
    #[inline]
    fn mf<T>(&mut self, field: &str, mut one: impl FnMut(&mut Self) -> R<T>) -> R<Vec<T>> {
        if self.peek() != Some(b'[') {
            return Ok(vec![one(self)?]);
        }
        let open = self.pos;
        self.pos += 1;
        let mut v = Vec::new();
        loop {
            match self.peek() {
                Some(b']') => {
                    self.pos += 1;
                    // Doubling growth leaves up to half the capacity unused; give back a
                    // large slack (for big arrays the allocator resizes in place).
                    if v.capacity() - v.len() > 256 {
                        v.shrink_to_fit();
                    }
                    return Ok(v);
                }
                None => {
                    let (line, col) = line_col(self.s, open);
                    return Err(self.expected(format!(
                        "`]` closing the values of field `{field}` opened at {line}:{col}"
                    )));
                }
                _ => {
                    v.push(one(self)?);
                    self.eat(b',');
                }
            }
        }
    }

    /// A value of any type but the node types (those need the document; see
    /// [`Reader::value`]).
    fn plain_value(&mut self, ty: FieldType, field: &str, enums: Enums) -> R<Value> {
        use FieldType::*;
        Ok(match ty {
            SFBool => Value::Bool(self.bool()?),
            SFInt32 | SFLong => Value::Int32(self.i32()?),
            SFShort => Value::Int32(self.short(false)?),
            SFUShort => Value::Int32(self.short(true)?),
            SFUInt32 | SFULong => Value::UInt32(self.u32()?),
            SFFloat => Value::Float(self.f32()?),
            SFTime => Value::Time(self.f64()?),
            SFVec2f => Value::Vec2(self.floats()?),
            SFVec3f => Value::Vec3(self.floats()?),
            SFVec4f => Value::Vec4(self.floats()?),
            SFColor => Value::Color(self.floats()?),
            SFRotation => Value::Rotation(self.floats()?),
            SFPlane => Value::Plane(self.floats()?),
            SFMatrix => Value::Matrix(self.floats()?),
            SFEnum => Value::Enum(self.enum_name(field, enums)?),
            SFBitMask => Value::BitMask(self.bitmask(field, enums)?),
            SFString => Value::String(self.string()?),
            SFName => Value::Name(self.string()?),
            SFImage => Value::Image(self.image()?),
            SFTrigger => Value::Trigger,
            SFColorRGBA => Value::Vec4(self.floats()?),
            SFDouble => Value::Double(self.f64()?),
            SFVec2d => Value::Vec2d(self.array(Self::f64)?),
            SFVec3d => Value::Vec3d(self.array(Self::f64)?),
            SFVec4d => Value::Vec4d(self.array(Self::f64)?),
            SFVec2i32 => Value::Vec2i(self.array(Self::i32)?),
            SFVec3i32 => Value::Vec3i(self.array(Self::i32)?),
            SFVec4i32 => Value::Vec4i(self.array(Self::i32)?),
            SFVec2s => Value::Vec2i(self.array(|l| l.short(false))?),
            SFVec3s => Value::Vec3i(self.array(|l| l.short(false))?),
            SFVec4s => Value::Vec4i(self.array(|l| l.short(false))?),
            SFImage3 => Value::Image3(self.image3()?),
            MFColorRGBA => Value::MVec4(self.mf(field, Self::floats)?),
            MFDouble => Value::MDouble(self.mf(field, Self::f64)?),
            MFVec2d => Value::MVec2d(self.mf(field, |l| l.array(Self::f64))?),
            MFVec3d => Value::MVec3d(self.mf(field, |l| l.array(Self::f64))?),
            MFVec4d => Value::MVec4d(self.mf(field, |l| l.array(Self::f64))?),
            MFVec2i32 => Value::MVec2i(self.mf(field, |l| l.array(Self::i32))?),
            MFVec3i32 => Value::MVec3i(self.mf(field, |l| l.array(Self::i32))?),
            MFVec4i32 => Value::MVec4i(self.mf(field, |l| l.array(Self::i32))?),
            MFVec2s => Value::MVec2i(self.mf(field, |l| l.array(|l| l.short(false)))?),
            MFVec3s => Value::MVec3i(self.mf(field, |l| l.array(|l| l.short(false)))?),
            MFVec4s => Value::MVec4i(self.mf(field, |l| l.array(|l| l.short(false)))?),
            MFBool => Value::MBool(self.mf(field, Self::bool)?),
            MFInt32 | MFLong => Value::MInt32(self.mf(field, Self::i32)?),
            MFShort => Value::MInt32(self.mf(field, |l| l.short(false))?),
            MFUShort => Value::MInt32(self.mf(field, |l| l.short(true))?),
            MFUInt32 | MFULong => Value::MUInt32(self.mf(field, Self::u32)?),
            MFFloat => Value::MFloat(self.mf(field, Self::f32)?),
            MFTime => Value::MTime(self.mf(field, Self::f64)?),
            MFVec2f => Value::MVec2(self.mf(field, Self::floats)?),
            MFVec3f => Value::MVec3(self.mf(field, Self::floats)?),
            MFVec4f => Value::MVec4(self.mf(field, Self::floats)?),
            MFColor => Value::MColor(self.mf(field, Self::floats)?),
            MFRotation => Value::MRotation(self.mf(field, Self::floats)?),
            MFPlane => Value::MPlane(self.mf(field, Self::floats)?),
            MFMatrix => Value::MMatrix(self.mf(field, Self::floats)?),
            MFEnum => Value::MEnum(self.mf(field, |l| l.enum_name(field, enums))?),
            MFBitMask => Value::MBitMask(self.mf(field, |l| l.bitmask(field, enums))?),
            MFString => Value::MString(self.mf(field, Self::string)?),
            MFName => Value::MName(self.mf(field, Self::string)?),
            SFNode | SFPath | SFEngine | MFNode | MFPath | MFEngine => {
                return Err(failure(
                    self.pos,
                    ErrorKind::Unsupported {
                        what: format!("a `{}` value outside a file", ty.name()),
                    },
                ))
            }
        })
    }
}

/// Parses the ASCII text of one field value of type `ty` (used for the schema's defaults).
///
/// `enums` are the field's enum or bitmask names (empty: any name is accepted). Node-valued
/// types accept only `NULL` (SF) and `[ ]` (MF): other node values need a document.
///
/// # Errors
/// A [`ParseError`] when `text` is not a value of that type, or has text after the value.
// The crate's error type is fixed; it is built only on failure, so its size costs nothing here.
#[allow(clippy::result_large_err)]
pub fn parse_value_text(
    ty: FieldType,
    text: &str,
    enums: &[(String, i32)],
) -> Result<Value, ParseError> {
    let bytes = text.as_bytes();
    let mut lx = Lexer {
        s: bytes,
        pos: 0,
        coin_eol: None,
    };
    let result = (|| {
        let v = match ty.single() {
            FieldType::SFNode | FieldType::SFPath | FieldType::SFEngine => {
                if ty.is_multi() && lx.eat(b'[') && lx.eat(b']') {
                    Value::MNode(Vec::new())
                } else if !ty.is_multi() && lx.ident() == Some("NULL") {
                    Value::Node(None)
                } else {
                    return Err(lx.expected("`NULL` or `[ ]` (node values need a file)"));
                }
            }
            _ => lx.plain_value(ty, "value", Enums::Borrowed(enums))?,
        };
        if lx.peek().is_some() {
            return Err(lx.expected("the end of the value"));
        }
        Ok(v)
    })();
    result.map_err(|f| into_parse_error(*f, bytes))
}

/// The enum or bitmask names a field accepts (empty: any identifier).
#[derive(Clone, Copy)]
enum Enums<'e> {
    /// A table that lives for the whole program (the class table's): values borrow its text.
    Static(&'static [(String, i32)]),
    /// Any other table: values copy their text.
    Borrowed(&'e [(String, i32)]),
}

impl Enums<'_> {
    const NONE: Enums<'static> = Enums::Static(&[]);

    fn list(&self) -> &[(String, i32)] {
        match *self {
            Enums::Static(l) => l,
            Enums::Borrowed(l) => l,
        }
    }

    /// The value called `id`, if the table has it.
    fn find(&self, id: &str) -> Option<Name> {
        match *self {
            Enums::Static(l) => l
                .iter()
                .find(|(n, _)| n == id)
                .map(|(n, _)| Name::from_static(n)),
            Enums::Borrowed(l) => l
                .iter()
                .find(|(n, _)| n == id)
                .map(|(n, _)| Name::from(&**n)),
        }
    }
}

/// LightModel `model`'s names in a V1.0 file: 2.1's plus `DEPTH` (upgraded to a fog).
fn v1_light_models() -> &'static [(String, i32)] {
    static TABLE: std::sync::OnceLock<Vec<(String, i32)>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut enums = schema::class("LightModel")
            .and_then(|c| c.field("model"))
            .map(|f| f.enums.clone())
            .unwrap_or_default();
        enums.push(("DEPTH".to_string(), 2));
        enums
    })
}

/// ShapeHints `hints`' names in a V1.0 file.
fn v1_shape_hints() -> &'static [(String, i32)] {
    static TABLE: std::sync::OnceLock<Vec<(String, i32)>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let names = [
            "SOLID",
            "ORDERED",
            "CONVEX",
            "SURFACE",
            "UNORDERED",
            "CONCAVE",
        ];
        names
            .iter()
            .zip(0..)
            .map(|(n, i)| (n.to_string(), 1 << i))
            .collect()
    })
}

// ---------------------------------------------------------------------------------------------
// Nodes

/// A dictionary entry: a node, or a DEF of an unknown class that was skipped.
#[derive(Clone, Copy)]
enum Def {
    Node(NodeId),
    Skipped,
}

/// What a node position produced.
enum Got {
    Null,
    Node(NodeId),
    /// An unknown class skipped with a warning (or a USE of one): nothing to link.
    Skipped,
}

/// Where a node is being read.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// A child (or top-level node): `NULL` is not allowed.
    Child,
    /// An SFNode or MFNode value: `NULL` is allowed.
    Value,
    /// The source of a connection: `USE name.output` splits at the `.`, and the source may be
    /// a node still being read (a field connected from a sibling field is no cycle).
    Connection,
}

/// Where a node's fields come from.
enum Schema<'s> {
    Builtin(&'static NodeClass),
    Extension(&'s [(FieldType, String)]),
}

/// The bits of a node being read that the field loop needs.
struct Body {
    fields: Vec<Field>,
    children: Vec<NodeId>,
}

struct Reader<'a, 'd, 'o> {
    lx: Lexer<'a>,
    doc: &'d mut Document,
    src: &'d SourceInfo<'d>,
    ctx: &'d mut Context<'o>,
    /// This file's DEF names (includes have their own reader and so their own dictionary).
    dict: HashMap<Vec<u8>, Def>,
    /// `open[id]`: node `id` is still being read, so a `USE` of it is a cycle.
    open: Vec<bool>,
    /// A V1.0 file: V1 upgrades apply (spec §2.10).
    v1: bool,
    /// The warning about nodes after a top-level `NULL` was given (once a file: each warning
    /// costs a scan for its line number).
    warned_top_null: bool,
}

/// Reads the body of an ASCII file (after the header line at `body`) into `doc` and returns
/// its top-level nodes.
#[allow(clippy::result_large_err)]
pub(crate) fn read(
    doc: &mut Document,
    bytes: &[u8],
    body: usize,
    src: &SourceInfo,
    ctx: &mut Context,
) -> Result<Vec<NodeId>, ParseError> {
    let v1 = src.header.version == 10;
    let mut r = Reader {
        lx: Lexer {
            s: bytes,
            pos: body.min(bytes.len()),
            coin_eol: None,
        },
        doc,
        src,
        ctx,
        dict: HashMap::new(),
        open: Vec::new(),
        v1,
        warned_top_null: false,
    };
    r.top().map_err(|f| into_parse_error(*f, bytes))
}

impl Reader<'_, '_, '_> {
    fn top(&mut self) -> R<Vec<NodeId>> {
        let mut roots = Vec::new();
        while self.lx.peek().is_some() {
            if self.null_child() {
                // Coin's readAll stops at a top-level NULL (and complains about anything
                // after it); SGI rejects anything after it. Last in the file, both accept it.
                if !self.warned_top_null && self.lx.peek().is_some() {
                    self.warned_top_null = true;
                    let at = self.lx.pos;
                    self.warn(
                        at,
                        "nodes after a top-level `NULL`: Coin stops reading at the NULL and SGI \
                         rejects the file; ivray skips the NULL and reads on"
                            .to_string(),
                    );
                }
                continue;
            }
            if let Got::Node(id) = self.node(Mode::Child)? {
                roots.push(id);
            }
        }
        if let Some(at) = self.lx.coin_eol {
            self.warn(
                at,
                "a string ends with `\\\"` at the end of a line: read as Coin reads it (the \
                 string ends in a backslash); SGI reads an escaped quote and goes on"
                    .to_string(),
            );
        }
        Ok(roots)
    }

    /// Consumes a `NULL` where a child may stand. SGI and Coin end a child list at it (a
    /// `}` must follow, which is the only way they accept it); ivray skips it, which reads
    /// everything they read the same way.
    fn null_child(&mut self) -> bool {
        if self.lx.peek_ident() == Some("NULL") {
            self.lx.pos += 4;
            true
        } else {
            false
        }
    }

    fn warn(&mut self, at: usize, message: String) {
        let (line, col) = line_col(self.lx.s, at);
        let file = self
            .src
            .path
            .map_or_else(|| "<input>".to_string(), |p| p.display().to_string());
        self.doc.warnings.push(Warning {
            message,
            location: format!("{file}:{line}:{col}"),
        });
    }

    fn span(&self, start: usize) -> Span {
        Span::new(self.src.id, start, self.lx.pos)
    }

    /// Adds a node (a placeholder until its body is read) and marks it open.
    fn push(&mut self, node: Node) -> NodeId {
        let id = self.doc.push(node);
        if self.open.len() < self.doc.nodes.len() {
            self.open.resize(self.doc.nodes.len(), false);
        }
        self.open[id.index()] = true;
        id
    }

    /// The node's name for [`Node::def_name`]: in V1.0 files `_` plus digits is not a name
    /// (spec §2.4), though it still works for USE.
    fn def_name(&self, name: &[u8]) -> Option<String> {
        let anonymous = self.v1
            && name.len() > 1
            && name[0] == b'_'
            && name[1..].iter().all(u8::is_ascii_digit);
        (!anonymous).then(|| lossy(name))
    }

    /// Reads a node, `USE name`, or (in [`Mode::Value`]) `NULL`.
    fn node(&mut self, mode: Mode) -> R<Got> {
        self.lx.skip_ws();
        let start = self.lx.pos;
        let Some(word) = self.lx.ident() else {
            return Err(self.lx.expected(match mode {
                Mode::Child => "a node (a class name, `DEF` or `USE`)",
                Mode::Value => "a node value (a class name, `DEF`, `USE` or `NULL`)",
                Mode::Connection => "a connection source (a class name, `DEF` or `USE`)",
            }));
        };
        match word {
            "NULL" if mode == Mode::Value => return Ok(Got::Null),
            "NULL" => {
                return Err(self
                    .lx
                    .expected_at(start, "a node (`NULL` is allowed only as a field value)"))
            }
            "USE" => return self.use_ref(start, mode),
            _ => {}
        }
        let (def, class) = if word == "DEF" {
            let name = self.lx.name(false, "a name after `DEF`")?;
            let shown = lossy(&name);
            match self.lx.ident() {
                Some(c) if !matches!(c, "DEF" | "USE" | "NULL") => (Some(name), c),
                _ => {
                    return Err(self
                        .lx
                        .expected(format!("a class name after `DEF {shown}`")));
                }
            }
        } else {
            (None, word)
        };
        if !self.lx.eat(b'{') {
            return Err(self.lx.expected(format!("`{{` after class name `{class}`")));
        }
        self.ctx.enter().map_err(|k| failure(start, k))?;
        let got = match schema::class(class) {
            Some(cls) if !cls.is_abstract => self.builtin(start, def, cls),
            _ => {
                if self.decl_keyword().is_some() {
                    self.extension(start, def, class)
                } else {
                    self.skip_unknown(start, def, class)
                }
            }
        };
        self.ctx.leave();
        got
    }

    fn use_ref(&mut self, start: usize, mode: Mode) -> R<Got> {
        let name = self
            .lx
            .name(mode == Mode::Connection, "a name after `USE`")?;
        match self.dict.get(&name[..]).copied() {
            None => Err(failure(
                start,
                ErrorKind::UndefinedName { name: lossy(&name) },
            )),
            Some(Def::Skipped) => {
                self.warn(
                    start,
                    format!(
                        "`USE {}` refers to a node that was skipped; it is left out",
                        lossy(&name)
                    ),
                );
                Ok(Got::Skipped)
            }
            Some(Def::Node(id)) => {
                if mode != Mode::Connection && self.open.get(id.index()) == Some(&true) {
                    return Err(failure(start, ErrorKind::SelfUse { name: lossy(&name) }));
                }
                Ok(Got::Node(id))
            }
        }
    }

    /// `fields`, `inputs` or `outputs` followed by `[`, at the current position (not consumed).
    fn decl_keyword(&mut self) -> Option<&'static str> {
        let kw = match self.lx.peek_ident()? {
            "fields" => "fields",
            "inputs" => "inputs",
            "outputs" => "outputs",
            _ => return None,
        };
        let save = self.lx.pos;
        self.lx.pos += kw.len();
        let bracket = self.lx.peek() == Some(b'[');
        self.lx.pos = save;
        bracket.then_some(kw)
    }

    /// Reads `keyword [ Type name, ... ]` (the keyword was seen by [`Self::decl_keyword`]).
    fn declarations(&mut self) -> R<Vec<(FieldType, String)>> {
        self.lx.ident();
        self.lx.eat(b'[');
        let mut decls = Vec::new();
        loop {
            if self.lx.eat(b']') {
                return Ok(decls);
            }
            let ty = match self.lx.peek_ident().and_then(FieldType::from_name) {
                Some(ty) => ty,
                None => {
                    return Err(self
                        .lx
                        .expected("a field type such as `SFFloat` or `MFVec3f`, or `]`"))
                }
            };
            self.lx.ident();
            let Some(name) = self.lx.ident() else {
                return Err(self
                    .lx
                    .expected(format!("a field name after type `{}`", ty.name())));
            };
            decls.push((ty, name.to_string()));
            self.lx.eat(b',');
        }
    }

    /// Skips an unknown class's body by matching braces (quoted strings and comments
    /// respected), with a warning; the node is left out.
    fn skip_unknown(&mut self, start: usize, def: Option<Vec<u8>>, class: &str) -> R<Got> {
        let s = self.lx.s;
        let mut i = self.lx.pos;
        let mut depth = 1usize;
        while depth > 0 {
            match s.get(i) {
                None => {
                    let (line, col) = line_col(s, start);
                    return Err(self.lx.expected_at(
                        s.len(),
                        format!(
                            "`}}` closing the unknown node `{class}` that starts at {line}:{col}"
                        ),
                    ));
                }
                Some(b'"') => {
                    self.lx.pos = i;
                    self.lx.quoted()?;
                    i = self.lx.pos;
                    continue;
                }
                Some(b'#') => {
                    i += s[i..]
                        .iter()
                        .position(|&c| c == b'\n')
                        .unwrap_or(s.len() - i);
                    continue;
                }
                Some(b'{') => depth += 1,
                Some(b'}') => depth -= 1,
                Some(_) => {}
            }
            i += 1;
        }
        self.lx.pos = i;
        if let Some(name) = def {
            self.dict.insert(name, Def::Skipped);
        }
        self.warn(
            start,
            format!(
                "unknown node class `{class}` (not built in, and its body does not start with \
                 `fields [...]`): skipped"
            ),
        );
        Ok(Got::Skipped)
    }

    /// Starts a node record: pushes the placeholder and registers the DEF name before the
    /// body is read (so ids are pre-order and a USE inside the body sees the node).
    fn start_node(
        &mut self,
        start: usize,
        def: Option<Vec<u8>>,
        class: Name,
        ext: Option<Box<Extension>>,
    ) -> NodeId {
        let def_name = def.as_deref().and_then(|n| self.def_name(n));
        let id = self.push(Node {
            class,
            def_name,
            fields: Vec::new(),
            children: Vec::new(),
            extension: ext,
            span: Span::new(self.src.id, start, start),
        });
        if let Some(name) = def {
            self.dict.insert(name, Def::Node(id));
        }
        id
    }

    /// Stores what was read into the placeholder and closes it.
    fn finish_node(&mut self, id: NodeId, start: usize, body: Body, ext: Option<Box<Extension>>) {
        let span = self.span(start);
        if let Some(node) = self.doc.nodes.get_mut(id.index()) {
            node.fields = body.fields;
            node.children = body.children;
            node.span = span;
            if ext.is_some() {
                node.extension = ext;
            }
        }
        if let Some(o) = self.open.get_mut(id.index()) {
            *o = false;
        }
    }

    fn builtin(&mut self, start: usize, def: Option<Vec<u8>>, cls: &'static NodeClass) -> R<Got> {
        let id = self.start_node(start, def, Name::from_static(&cls.name), None);
        // Built-in nodes may describe their fields too: checked, then ignored. A declared
        // field the class lacks is read by its declared type and dropped with a warning.
        let mut extra = Vec::new();
        while self.decl_keyword().is_some() {
            let at = self.lx.pos;
            for (ty, name) in self.declarations()? {
                if cls.field(&name).is_some_and(|f| f.ty == ty) {
                    continue;
                }
                self.warn(
                    at,
                    format!(
                        "`{}` declares field `{} {name}`, which the built-in class does not \
                         have; its value is dropped",
                        cls.name,
                        ty.name()
                    ),
                );
                extra.push((ty, name));
            }
        }
        let mut body = Body {
            fields: Vec::new(),
            children: Vec::new(),
        };
        self.body(start, &cls.name, Schema::Builtin(cls), &extra, &mut body)?;
        if self.v1 {
            self.upgrade_v1(id, &mut body);
        }
        if cls.name == "File" {
            self.include(start, &mut body)?;
        }
        self.finish_node(id, start, body, None);
        Ok(Got::Node(id))
    }

    fn extension(&mut self, start: usize, def: Option<Vec<u8>>, class: &str) -> R<Got> {
        let mut ext = Extension {
            declarations: Vec::new(),
            is_engine: false,
            outputs: Vec::new(),
        };
        let id = self.start_node(start, def, Name::from(class), Some(Box::new(ext.clone())));
        while let Some(kw) = self.decl_keyword() {
            let decls = self.declarations()?;
            match kw {
                "outputs" => ext.outputs.extend(decls),
                "inputs" => {
                    ext.is_engine = true;
                    ext.declarations.extend(decls);
                }
                _ => ext.declarations.extend(decls),
            }
        }
        let mut body = Body {
            fields: Vec::new(),
            children: Vec::new(),
        };
        self.body(
            start,
            class,
            Schema::Extension(&ext.declarations),
            &[],
            &mut body,
        )?;
        self.finish_node(id, start, body, Some(Box::new(ext)));
        Ok(Got::Node(id))
    }

    /// Reads fields and children up to the closing `}`.
    ///
    /// An identifier that is a field name is a field, wherever it appears (class names never
    /// clash with field names, so this is the lenient reading of SGI's fields-first rule).
    /// Otherwise groups and extension nodes read a child; other classes fail with
    /// `UnknownField`, except in V1.0 files, where the field is dropped with a warning.
    fn body(
        &mut self,
        start: usize,
        class: &str,
        schema: Schema,
        extra: &[(FieldType, String)],
        body: &mut Body,
    ) -> R<()> {
        let has_children = match schema {
            Schema::Builtin(cls) => cls.is_group,
            Schema::Extension(_) => true,
        };
        loop {
            let at = {
                self.lx.skip_ws();
                self.lx.pos
            };
            match self.lx.s.get(at) {
                None => {
                    let (line, col) = line_col(self.lx.s, start);
                    return Err(self.lx.expected(format!(
                        "`}}` closing `{class}` that starts at {line}:{col}"
                    )));
                }
                Some(b'}') => {
                    self.lx.pos += 1;
                    return Ok(());
                }
                _ => {}
            }
            // Before the field lookup, so that a V1.0 file does not drop it as a field.
            if has_children && self.null_child() {
                continue;
            }
            if let Some(name) = self.lx.peek_ident() {
                let found = match schema {
                    Schema::Builtin(cls) => cls.field(name).map(|f| (f.ty, Some(f))),
                    Schema::Extension(decls) => decls
                        .iter()
                        .find(|(_, n)| n == name)
                        .map(|(t, _)| (*t, None)),
                };
                if let Some((ty, spec)) = found {
                    self.lx.ident();
                    let enums = self.enums_for(class, name, spec);
                    // Built-in fields borrow their name from the class table.
                    let field_name = spec
                        .map_or_else(|| Name::from(name), |s| Name::from_static(s.name.as_str()));
                    let field = self.field(at, field_name, ty, enums, spec)?;
                    put(&mut body.fields, field);
                    continue;
                }
                if let Some((ty, enums)) = self.v1_field(class, name) {
                    self.lx.ident();
                    let field = self.field(at, Name::from(name), ty, enums, None)?;
                    put(&mut body.fields, field);
                    continue;
                }
                if let Some(&(ty, _)) = extra.iter().find(|(_, n)| n == name) {
                    self.lx.ident();
                    self.field(at, Name::from(name), ty, Enums::NONE, None)?;
                    continue;
                }
                if self.v1 && !(has_children && self.starts_child()) {
                    self.lx.ident();
                    self.warn(
                        at,
                        format!("V1.0 field `{name}` of `{class}` has no 2.1 equivalent; dropped"),
                    );
                    self.skip_value(&schema);
                    continue;
                }
                if !has_children {
                    return Err(failure(
                        at,
                        ErrorKind::UnknownField {
                            class: class.to_string(),
                            field: name.to_string(),
                        },
                    ));
                }
            }
            if !has_children {
                return Err(self
                    .lx
                    .expected(format!("a field name of `{class}` or `}}`")));
            }
            if let Got::Node(child) = self.node(Mode::Child)? {
                body.children.push(child);
            }
        }
    }

    /// The enum names a field accepts: the schema's, plus V1.0's `DEPTH` lighting model.
    fn enums_for(
        &self,
        class: &str,
        field: &str,
        spec: Option<&'static FieldSpec>,
    ) -> Enums<'static> {
        if self.v1 && class == "LightModel" && field == "model" {
            return Enums::Static(v1_light_models());
        }
        spec.map_or(Enums::NONE, |s| Enums::Static(&s.enums))
    }

    /// V1.0 fields that [`Self::upgrade_v1`] turns into 2.1 fields: their type and names.
    fn v1_field(&self, class: &str, field: &str) -> Option<(FieldType, Enums<'static>)> {
        if !self.v1 {
            return None;
        }
        match (class, field) {
            ("ShapeHints", "hints") => {
                Some((FieldType::SFBitMask, Enums::Static(v1_shape_hints())))
            }
            ("PackedColor", "rgba") => Some((FieldType::MFUInt32, Enums::NONE)),
            _ => None,
        }
    }

    /// True when the text here starts a child node: `DEF`, `USE` or `Class {`.
    fn starts_child(&mut self) -> bool {
        let save = self.lx.pos;
        let child = match self.lx.ident() {
            Some("DEF" | "USE") => true,
            Some(_) => self.lx.peek() == Some(b'{'),
            None => false,
        };
        self.lx.pos = save;
        child
    }

    /// Skips the value of a V1.0 field whose type is unknown: a bracketed or parenthesised
    /// group, or tokens up to the next field name (an identifier starting in lower case: enum
    /// values are upper case and class names capitalised), child or `}`.
    fn skip_value(&mut self, schema: &Schema) {
        let mut first = true;
        loop {
            match self.lx.peek() {
                None | Some(b'}') => return,
                Some(open @ (b'[' | b'(')) => {
                    let close = if open == b'[' { b']' } else { b')' };
                    while let Some(b) = self.lx.peek() {
                        if b == b'"' {
                            if self.lx.quoted().is_err() {
                                self.lx.pos = self.lx.s.len();
                            }
                            continue;
                        }
                        self.lx.pos += 1;
                        if b == close {
                            break;
                        }
                    }
                    return;
                }
                Some(b'"') => {
                    if self.lx.quoted().is_err() {
                        self.lx.pos = self.lx.s.len();
                    }
                }
                Some(_) => {
                    if !first {
                        if let Some(id) = self.lx.peek_ident() {
                            let lower = id.starts_with(|c: char| c.is_ascii_lowercase());
                            if lower || schema_has(schema, id) || self.starts_child() {
                                return;
                            }
                        }
                    }
                    let s = self.lx.s;
                    let len = s[self.lx.pos..]
                        .iter()
                        .take_while(|&&b| !is(b, NAME_END) && b != b'#' && b != b'"')
                        .count();
                    self.lx.pos += len.max(1);
                }
            }
            first = false;
        }
    }

    /// Reads one field after its name: `value`, `value ~`, `~`, each optionally followed by
    /// `= source.output`.
    fn field(
        &mut self,
        at: usize,
        name: Name,
        ty: FieldType,
        enums: Enums,
        spec: Option<&FieldSpec>,
    ) -> R<Field> {
        let mut end = self.lx.pos;
        let (value, is_default) = match self.lx.peek() {
            Some(b'~' | b'=') if ty != FieldType::SFTrigger => {
                let default = spec.map_or_else(|| Value::zero(ty), |s| s.default_value().clone());
                (default, true)
            }
            _ => {
                let v = self.value(ty, &name, enums)?;
                end = self.lx.pos;
                (v, false)
            }
        };
        let ignored = self.lx.eat(b'~');
        if ignored {
            end = self.lx.pos;
        }
        let connection = if self.lx.eat(b'=') {
            let c = self.connection(&name)?;
            end = self.lx.pos;
            c
        } else {
            None
        };
        Ok(Field {
            name,
            ty,
            value,
            ignored,
            is_default,
            connection,
            span: Span::new(self.src.id, at, end),
        })
    }

    fn value(&mut self, ty: FieldType, name: &str, enums: Enums) -> R<Value> {
        use FieldType::*;
        match ty {
            SFNode | SFPath | SFEngine => Ok(Value::Node(match self.node(Mode::Value)? {
                Got::Node(id) => Some(id),
                Got::Null | Got::Skipped => None,
            })),
            MFNode | MFPath | MFEngine => {
                let mut nodes = Vec::new();
                if self.lx.peek() != Some(b'[') {
                    match self.node(Mode::Value)? {
                        Got::Node(id) => nodes.push(Some(id)),
                        Got::Null => nodes.push(None),
                        Got::Skipped => {}
                    }
                    return Ok(Value::MNode(nodes));
                }
                let open = self.lx.pos;
                self.lx.pos += 1;
                loop {
                    match self.lx.peek() {
                        Some(b']') => {
                            self.lx.pos += 1;
                            return Ok(Value::MNode(nodes));
                        }
                        None => {
                            let (line, col) = line_col(self.lx.s, open);
                            return Err(self.lx.expected(format!(
                                "`]` closing the values of field `{name}` opened at {line}:{col}"
                            )));
                        }
                        _ => {
                            match self.node(Mode::Value)? {
                                Got::Node(id) => nodes.push(Some(id)),
                                Got::Null => nodes.push(None),
                                Got::Skipped => {}
                            }
                            self.lx.eat(b',');
                        }
                    }
                }
            }
            _ => self.lx.plain_value(ty, name, enums),
        }
    }

    /// Reads `source . output` after a field's `=` (spec §2.8). The connection is recorded,
    /// with a warning, and never evaluated; one whose source was skipped is dropped.
    fn connection(&mut self, field: &str) -> R<Option<Box<Connection>>> {
        self.lx.skip_ws();
        let at = self.lx.pos;
        let got = self.node(Mode::Connection)?;
        if !self.lx.eat(b'.') {
            return Err(self
                .lx
                .expected("`.` and an output name after the connection source"));
        }
        let Some(output) = self.lx.ident() else {
            return Err(self.lx.expected("a field or output name after `.`"));
        };
        self.warn(
            at,
            format!(
                "field connections are parsed, not evaluated: `{field}` keeps its written value \
                 (connected from `.{output}`)"
            ),
        );
        Ok(match got {
            Got::Node(source) => Some(Box::new(Connection {
                source,
                output: output.to_string(),
            })),
            Got::Null | Got::Skipped => {
                self.warn(
                    at,
                    format!("the connection of `{field}` is dropped: its source was skipped"),
                );
                None
            }
        })
    }

    /// Reads the `File` node's include (spec §4.2.6): its top-level nodes become the File
    /// node's children. A File without a written `name` includes nothing.
    fn include(&mut self, start: usize, body: &mut Body) -> R<()> {
        let name = match body.fields.iter().find(|f| f.name == "name") {
            Some(Field {
                value: Value::String(s),
                is_default: false,
                ..
            }) => s.to_string_lossy(),
            _ => return Ok(()),
        };
        match crate::read::include(self.doc, &name, self.src, self.ctx) {
            Ok(Ok(roots)) => {
                body.children = roots;
                Ok(())
            }
            Ok(Err(kind)) => Err(failure(start, kind)),
            Err(e) => Err(Box::new(Failure::Full(e))),
        }
    }

    /// The V1.0 upgrades of spec §2.10 that change fields (ShapeHints `hints`, PackedColor
    /// `rgba`, LightModel `model DEPTH`). Material needs none: an explicit V1 shininess is
    /// kept, and an unset one is the 2.1 default anyway.
    fn upgrade_v1(&mut self, id: NodeId, body: &mut Body) {
        let Some(class) = self.doc.nodes.get(id.index()).map(|n| n.class.clone()) else {
            return;
        };
        let fields = &mut body.fields;
        match class.as_str() {
            "ShapeHints" => {
                let Some(i) = fields.iter().position(|f| f.name == "hints") else {
                    return;
                };
                let hints = fields.remove(i);
                let names = match &hints.value {
                    Value::BitMask(names) if !hints.ignored && !hints.is_default => names,
                    _ => return,
                };
                let has = |n: &str| names.iter().any(|x| x == n);
                let new = [
                    (
                        "vertexOrdering",
                        if has("ORDERED") {
                            "COUNTERCLOCKWISE"
                        } else {
                            "UNKNOWN_ORDERING"
                        },
                    ),
                    (
                        "shapeType",
                        if has("SOLID") {
                            "SOLID"
                        } else {
                            "UNKNOWN_SHAPE_TYPE"
                        },
                    ),
                    (
                        "faceType",
                        if has("CONVEX") {
                            "CONVEX"
                        } else {
                            "UNKNOWN_FACE_TYPE"
                        },
                    ),
                ];
                for (k, (name, value)) in new.into_iter().enumerate() {
                    let f = Field {
                        name: Name::from_static(name),
                        ty: FieldType::SFEnum,
                        value: Value::Enum(Name::from_static(value)),
                        ignored: false,
                        is_default: false,
                        connection: None,
                        span: hints.span,
                    };
                    if let Some(old) = fields.iter_mut().find(|o| o.name == name) {
                        *old = f;
                    } else {
                        fields.insert((i + k).min(fields.len()), f);
                    }
                }
            }
            "PackedColor" => {
                let Some(i) = fields.iter().position(|f| f.name == "rgba") else {
                    return;
                };
                let mut f = fields.remove(i);
                if let Value::MUInt32(v) = &mut f.value {
                    for x in v.iter_mut() {
                        *x = x.swap_bytes();
                    }
                }
                f.name = Name::from_static("orderedRGBA");
                f.connection = None;
                if let Some(old) = fields.iter_mut().find(|o| o.name == "orderedRGBA") {
                    *old = f;
                } else {
                    fields.insert(i.min(fields.len()), f);
                }
            }
            "LightModel" => {
                let Some(model) = fields.iter().find(|f| f.name == "model") else {
                    return;
                };
                if model.ignored || model.value != Value::Enum("DEPTH".into()) {
                    return;
                }
                let span = model.span;
                let field = |name: &'static str, ty, value| Field {
                    name: Name::from_static(name),
                    ty,
                    value,
                    ignored: false,
                    is_default: false,
                    connection: None,
                    span,
                };
                *fields = vec![
                    field(
                        "fogType",
                        FieldType::SFEnum,
                        Value::Enum(Name::from_static("HAZE")),
                    ),
                    field("fogColor", FieldType::SFColor, Value::Color([0.0; 3])),
                ];
                if let Some(node) = self.doc.nodes.get_mut(id.index()) {
                    node.class = Name::from_static("Environment");
                }
            }
            _ => {}
        }
    }
}

/// True when `name` is a field of the node's schema (for [`Reader::skip_value`]).
fn schema_has(schema: &Schema, name: &str) -> bool {
    match schema {
        Schema::Builtin(cls) => cls.field(name).is_some(),
        Schema::Extension(decls) => decls.iter().any(|(_, n)| n == name),
    }
}

/// Adds a field, or replaces an earlier one of the same name (the last value wins and keeps
/// the first position).
fn put(fields: &mut Vec<Field>, field: Field) {
    if let Some(old) = fields.iter_mut().find(|f| f.name == field.name) {
        *old = field;
    } else {
        fields.push(field);
    }
}
