//! Binary reader (spec §3): `#Inventor V2.1 binary` and `#Inventor V2.0 binary`.
//!
//! The data is a stream of big-endian 4-byte words. Built-in fields are not described in the
//! file, so every field is decoded with the type from [`crate::schema`]; extension nodes carry
//! their own descriptions (spec §3.3, §3.8). The reader is strict: the format has no
//! separators, so anything unexpected means the rest of the file cannot be decoded, and the
//! error names the offending word's offset, what was expected there and what was found.
//!
//! Hostile input: every count is checked against the bytes left *before* anything is
//! allocated for it, nesting goes through `Context::enter`, and no index is taken on file
//! data without a bound check.

use crate::document::{Connection, Document, Extension, Field, Node, NodeId, Span, Warning};
use crate::error::{ErrorKind, ParseError};
use crate::name::Name;
use crate::read::{Context, SourceInfo};
use crate::schema::{self, FieldSpec, NodeClass};
use crate::value::{FieldType, Image, Image3, IvString, Value};
use std::collections::HashMap;

/// ioFlags bit: the record is an engine (spec §3.3).
const IS_ENGINE: u32 = 0x1;
/// ioFlags bit: a child count and children follow the fields.
const IS_GROUP: u32 = 0x2;
/// Field-word bit: field descriptions (type, name) follow the field word.
const NOT_BUILTIN: u32 = 0x4000;
/// Field flags (spec §3.5).
const FIELD_IGNORED: u32 = 0x1;
const FIELD_CONNECTED: u32 = 0x2;
const FIELD_DEFAULT: u32 = 0x4;
/// The smallest node record: a one-byte class name string, padded (8 bytes). Used to bound
/// child and MFNode counts.
const MIN_NODE: usize = 8;
/// The smallest string: its length word.
const MIN_STRING: usize = 4;
/// Vectors whose elements are larger in memory than in the file (strings, nodes) are
/// pre-allocated at most this much; they grow as elements are actually read.
const MAX_PREALLOC: usize = 4096;

/// Errors inside the reader are boxed: the happy path then moves 16-byte results, and
/// recursion frames stay small (deep files must not overflow the stack).
type Res<T> = Result<T, Box<ParseError>>;

fn fail(at: usize, kind: ErrorKind) -> Box<ParseError> {
    Box::new(ParseError::binary(at, kind))
}

/// Reads the binary body of one file (from `body`, the byte after the header's `\n`) into
/// `doc` and returns its top-level nodes.
// The signature is the one `read.rs` dispatches to; inside, errors are boxed (`Res`).
#[allow(clippy::result_large_err)]
pub(crate) fn read(
    doc: &mut Document,
    bytes: &[u8],
    body: usize,
    src: &SourceInfo,
    ctx: &mut Context,
) -> Result<Vec<NodeId>, ParseError> {
    let version = src.header.version;
    if version < 20 {
        return Err(ParseError::binary(
            body,
            ErrorKind::Unsupported {
                what: "V1.0 binary files (they need the V1 class upgraders; no sample uses \
                       them): convert the file to ASCII with SGI `ivcat` first"
                    .into(),
            },
        ));
    }
    if let Some(found) = text_after_header(bytes, body) {
        return Err(ParseError::binary(
            body,
            ErrorKind::Expected {
                expected: "binary data after the binary header (a big-endian string length)".into(),
                found,
            },
        ));
    }
    let mut r = Reader {
        doc,
        bytes,
        pos: body,
        v21: version >= 21,
        src,
        ctx,
        defs: HashMap::new(),
        open: Vec::new(),
        recent: Vec::new(),
    };
    // Node records of the samples average 0.7-1.4 KB (earth's, 56 KB); reserving for one per
    // 512 bytes saves most of the arena's regrowth copies. Pages never written cost nothing,
    // and the arena is trimmed to size once the read is done (`read::parse_named`).
    r.doc.nodes.reserve(r.remaining() / 512);
    let mut roots = Vec::new();
    while r.pos < bytes.len() {
        let at = r.pos;
        match r.node(false).map_err(|e| *e)? {
            Some(id) => roots.push(id),
            None => return Err(*r.expected(at, "a top-level node", "NULL".into())),
        }
    }
    Ok(roots)
}

/// A header that says binary followed by text (a file whose header lies, or an ASCII file
/// with a wrong header): a real binary body starts with a string length, whose first byte
/// is 0 for any sane class name.
fn text_after_header(bytes: &[u8], body: usize) -> Option<String> {
    let head = bytes.get(body..body.checked_add(4)?)?;
    let texty = |b: &u8| b.is_ascii_graphic() || matches!(b, b' ' | b'\t' | b'\r' | b'\n');
    if head[0] == 0 || !head.iter().all(texty) {
        return None;
    }
    let rest = bytes.get(body..).unwrap_or(&[]);
    let line: Vec<u8> = rest.iter().copied().take_while(texty).take(40).collect();
    Some(format!("ASCII text {}", show(&line)))
}

/// True for an Inventor identifier: a letter or `_` first, then letters, digits or `_`.
fn is_ident(s: &[u8]) -> bool {
    match s.first() {
        Some(c) if c.is_ascii_alphabetic() || *c == b'_' => {
            s.iter().all(|c| c.is_ascii_alphanumeric() || *c == b'_')
        }
        _ => false,
    }
}

/// Bytes from the file as they appear in a message: back-quoted, lossy UTF-8, control
/// characters escaped, long strings cut.
fn show(s: &[u8]) -> String {
    if s.is_empty() {
        return "an empty string".into();
    }
    let text = String::from_utf8_lossy(s);
    let mut out: String = text.chars().take(60).flat_map(char::escape_debug).collect();
    if text.chars().count() > 60 {
        out.push_str("...");
    }
    format!("`{out}`")
}

fn be_u32(w: &[u8]) -> u32 {
    // Callers pass exact 4-byte chunks; the fallback keeps this panic-free regardless.
    match w {
        [a, b, c, d] => u32::from_be_bytes([*a, *b, *c, *d]),
        _ => 0,
    }
}

fn be_f32(w: &[u8]) -> f32 {
    f32::from_bits(be_u32(w))
}

fn be_f64(w: &[u8]) -> f64 {
    match w {
        [a, b, c, d, e, f, g, h] => f64::from_be_bytes([*a, *b, *c, *d, *e, *f, *g, *h]),
        _ => 0.0,
    }
}

/// `K` floats from `4 * K` bytes.
fn floats_of<const K: usize>(c: &[u8]) -> [f32; K] {
    let mut a = [0f32; K];
    words_into(&mut a, c, f32::from_bits);
    a
}

/// Decodes big-endian words of `data` into `out`, one per element, through `f`: a flat,
/// branch-free pass that the compiler turns into vector byte swaps. Used as is for a few
/// words; [`words_into_fast`] for arrays.
#[inline(always)]
fn words_into<T>(out: &mut [T], data: &[u8], f: impl Fn(u32) -> T) {
    for (x, w) in out.iter_mut().zip(data.chunks_exact(4)) {
        *x = f(u32::from_be_bytes([w[0], w[1], w[2], w[3]]));
    }
}

/// [`words_into`] for arrays, the hot loop of big files (MF coordinates, normals, indices).
/// The baseline x86-64 target has no byte shuffle, so its byte swap takes a dozen SSE2
/// instructions per 16 bytes; with SSSE3 (every x86-64 CPU since about 2008, checked at run
/// time) it is one `pshufb`, and the loop runs 2-3x faster.
fn words_into_fast<T>(out: &mut [T], data: &[u8], f: impl Fn(u32) -> T) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("ssse3") {
        // SAFETY: the CPU supports SSSE3 (checked just above), which is all that
        // `words_into_ssse3` requires; its body is safe code.
        unsafe { words_into_ssse3(out, data, f) };
        return;
    }
    words_into(out, data, f);
}

/// [`words_into`] compiled with SSSE3 enabled.
///
/// # Safety
/// The CPU must support SSSE3.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "ssse3")]
unsafe fn words_into_ssse3<T>(out: &mut [T], data: &[u8], f: impl Fn(u32) -> T) {
    words_into(out, data, f);
}

/// `data.len() / 4` words decoded into a new vector.
fn words_vec<T: Copy + Default>(data: &[u8], f: impl Fn(u32) -> T) -> Vec<T> {
    let mut v = vec![T::default(); data.len() / 4];
    words_into_fast(&mut v, data, f);
    v
}

/// Where the type of a field comes from: the class table or an extension's description.
#[derive(Clone, Copy)]
enum Class<'t> {
    Builtin(&'static NodeClass),
    Extension(&'t [(FieldType, String)]),
}

/// The state of one binary read: a cursor over the bytes plus this file's DEF dictionary.
struct Reader<'r, 'o> {
    doc: &'r mut Document,
    bytes: &'r [u8],
    pos: usize,
    /// V2.1 (ioFlags and field word) rather than V2.0.
    v21: bool,
    src: &'r SourceInfo<'r>,
    ctx: &'r mut Context<'o>,
    /// DEF name (bytes, as written) to node; local to this file (spec §2.4).
    defs: HashMap<Vec<u8>, NodeId>,
    /// DEF'd nodes whose records are still being read: `USE` of one is a cycle.
    open: Vec<NodeId>,
    /// Built-in classes met so far (a few; files use few classes), searched before the
    /// class table: a short scan of cache-hot names beats hashing into the big table.
    recent: Vec<&'static NodeClass>,
}

/// How many classes [`Reader::recent`] holds.
const RECENT_CLASSES: usize = 16;

/// The fields of a node being read.
struct Fields {
    list: Vec<Field>,
    /// Which table fields were stored already: a field written twice keeps its first place
    /// and its last value. A bitmask avoids comparing names for every field.
    seen: u128,
    /// Where to start looking for the next field name: writers put fields in table order, so
    /// the next name is usually the entry after the last one found.
    next: usize,
}

impl Fields {
    /// Settles the field just pushed, entry `index` of its table: if the node has that
    /// field already, it replaces the earlier one.
    fn settle(&mut self, index: usize) {
        let Some((f, earlier)) = self.list.split_last_mut() else {
            return;
        };
        let bit = 1u128.checked_shl(index as u32).unwrap_or(0);
        let dup = bit == 0 || self.seen & bit != 0;
        self.seen |= bit;
        if !dup {
            return;
        }
        if let Some(g) = earlier.iter_mut().find(|g| g.name == f.name) {
            std::mem::swap(g, f);
            self.list.pop();
        }
    }
}

impl<'r> Reader<'r, '_> {
    // ---- errors --------------------------------------------------------------------------

    fn expected(&self, at: usize, expected: impl Into<String>, found: String) -> Box<ParseError> {
        fail(
            at,
            ErrorKind::Expected {
                expected: expected.into(),
                found,
            },
        )
    }

    fn location(&self, at: usize) -> String {
        let name = self
            .src
            .path
            .map_or_else(|| "<input>".to_string(), |p| p.display().to_string());
        format!("{name}: byte 0x{at:x}")
    }

    // ---- cursor ----------------------------------------------------------------------------

    fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }

    /// The next `n` bytes.
    fn take(&mut self, n: usize) -> Res<&'r [u8]> {
        let bytes = self.bytes;
        match self
            .pos
            .checked_add(n)
            .and_then(|end| bytes.get(self.pos..end))
        {
            Some(s) => {
                self.pos += n;
                Ok(s)
            }
            None => Err(fail(
                self.pos,
                ErrorKind::Truncated {
                    needed: n,
                    available: self.remaining(),
                },
            )),
        }
    }

    fn u32(&mut self) -> Res<u32> {
        self.take(4).map(be_u32)
    }

    fn i32(&mut self) -> Res<i32> {
        self.u32().map(|w| w as i32)
    }

    fn f32(&mut self) -> Res<f32> {
        self.take(4).map(be_f32)
    }

    fn f64(&mut self) -> Res<f64> {
        self.take(8).map(be_f64)
    }

    /// A count word whose `count * elem` bytes must still be in the file.
    fn count(&mut self, elem: usize, what: impl FnOnce() -> String) -> Res<usize> {
        let at = self.pos;
        let n = self.i32()?;
        if n < 0 {
            return Err(self.expected(
                at,
                format!("{} (a non-negative int32)", what()),
                n.to_string(),
            ));
        }
        let max = self.remaining() / elem.max(1);
        if n as usize > max {
            return Err(fail(
                at,
                ErrorKind::CountTooLarge {
                    what: what(),
                    count: n as i64,
                    max: max as u64,
                },
            ));
        }
        Ok(n as usize)
    }

    /// A string: length word, bytes, zero padding to a multiple of 4 (spec §3.1).
    fn string(&mut self) -> Res<&'r [u8]> {
        let at = self.pos;
        let n = self.i32()?;
        if n < 0 {
            return Err(self.expected(at, "a string (a non-negative byte count)", n.to_string()));
        }
        let n = n as usize;
        let available = self.remaining();
        if n > available {
            return Err(fail(
                at,
                ErrorKind::CountTooLarge {
                    what: "string length".into(),
                    count: n as i64,
                    max: available as u64,
                },
            ));
        }
        let padded = (n + 3) & !3;
        if padded > available {
            return Err(fail(
                at,
                ErrorKind::Truncated {
                    needed: padded,
                    available,
                },
            ));
        }
        let s = self.take(padded)?;
        Ok(s.get(..n).unwrap_or(s))
    }

    /// A string that must be an identifier (class, field or output name).
    fn ident(&mut self, what: impl FnOnce() -> String) -> Res<&'r str> {
        let at = self.pos;
        let s = self.string()?;
        match std::str::from_utf8(s) {
            Ok(t) if is_ident(s) => Ok(t),
            _ => Err(self.expected(at, what(), show(s))),
        }
    }

    // ---- nodes -----------------------------------------------------------------------------

    /// A node record (spec §3.3): `NULL` (`None`, only where `null_ok`), `USE name`, or a
    /// node with an optional `DEF name`.
    fn node(&mut self, null_ok: bool) -> Res<Option<NodeId>> {
        let start = self.pos;
        let name = self.string()?;
        match name {
            b"NULL" if null_ok => return Ok(None),
            b"NULL" => {
                return Err(self.expected(
                    start,
                    "a node (NULL is allowed only as an SFNode or MFNode value)",
                    "NULL".into(),
                ))
            }
            b"USE" => {
                let at = self.pos;
                let r = self.string()?;
                return self.lookup(at, r).map(Some);
            }
            _ => {}
        }
        let (def, class_at, class_bytes) = if name == b"DEF" {
            let def_at = self.pos;
            let def = self.string()?;
            if def.is_empty() {
                return Err(self.expected(def_at, "a DEF name", show(def)));
            }
            let class_at = self.pos;
            (Some(def), class_at, self.string()?)
        } else {
            (None, start, name)
        };
        // Built-in classes (abstract ones too) are looked up by their bytes: their names are
        // identifiers, so the check and the copy are needed only for names the table lacks.
        let table_class = self.class_of(class_bytes);
        let class: &'r str = match table_class {
            Some(c) => c.name.as_str(),
            None => match std::str::from_utf8(class_bytes) {
                Ok(t) if is_ident(class_bytes) => t,
                _ => {
                    return Err(self.expected(
                        class_at,
                        if def.is_some() {
                            "a node class name after the DEF name"
                        } else {
                            "a node class name, DEF, USE or NULL"
                        },
                        show(class_bytes),
                    ))
                }
            },
        };
        self.ctx.enter().map_err(|kind| fail(start, kind))?;
        let result = self.node_body(start, def, class_at, class, table_class);
        self.ctx.leave();
        result.map(Some)
    }

    /// A node record that may not be `NULL` (a child, a connection source).
    fn node_required(&mut self, what: &str) -> Res<NodeId> {
        let at = self.pos;
        match self.node(false)? {
            Some(id) => Ok(id),
            None => Err(self.expected(at, what, "NULL".into())),
        }
    }

    /// The built-in class (abstract ones included) called `name`, if any.
    fn class_of(&mut self, name: &[u8]) -> Option<&'static NodeClass> {
        if let Some(&c) = self.recent.iter().find(|c| c.name.as_bytes() == name) {
            return Some(c);
        }
        let c = schema::class_bytes(name)?;
        if self.recent.len() < RECENT_CLASSES {
            self.recent.push(c);
        }
        Some(c)
    }

    fn lookup(&self, at: usize, name: &[u8]) -> Res<NodeId> {
        let shown = String::from_utf8_lossy(name).into_owned();
        match self.defs.get(name) {
            Some(id) if self.open.contains(id) => Err(fail(at, ErrorKind::SelfUse { name: shown })),
            Some(&id) => Ok(id),
            None => Err(fail(at, ErrorKind::UndefinedName { name: shown })),
        }
    }

    /// Everything after the class name: ioFlags, field word, descriptions, fields, children.
    #[inline(never)]
    fn node_body(
        &mut self,
        start: usize,
        def: Option<&'r [u8]>,
        class_at: usize,
        class: &'r str,
        table_class: Option<&'static NodeClass>,
    ) -> Res<NodeId> {
        let io_at = self.pos;
        let io_flags = if self.v21 {
            self.u32()? & 0xffff
        } else {
            // V2.0 has no ioFlags: children follow whenever the class is a group (§3.8).
            IS_GROUP
        };
        if io_flags & IS_ENGINE != 0 {
            return Err(fail(
                io_at,
                ErrorKind::Unsupported {
                    what: format!("engines in binary files (`{class}` is written as an engine)"),
                },
            ));
        }
        // Abstract classes cannot be instantiated; SGI reads them as unknown nodes.
        let builtin = table_class.filter(|c| !c.is_abstract);

        if !self.v21 && builtin.is_none() {
            // V2.0 extension: the keyword "fields" (or "inputs" for an engine) first.
            let at = self.pos;
            let keyword = self.string()?;
            match keyword {
                b"fields" => {}
                b"inputs" => {
                    return Err(fail(
                        at,
                        ErrorKind::Unsupported {
                            what: format!("engines in binary files (`{class}` declares inputs)"),
                        },
                    ))
                }
                _ => {
                    return Err(fail(
                        class_at,
                        ErrorKind::UnknownClass {
                            class: class.into(),
                        },
                    ))
                }
            }
        }

        // Pre-order: the node gets its id before anything inside it (spec task: ids follow
        // file order, as in the ASCII reader).
        let id = self.doc.push(Node {
            class: match table_class {
                Some(c) => Name::from_static(c.name.as_str()),
                None => Name::from(class),
            },
            def_name: def.map(|d| String::from_utf8_lossy(d).into_owned()),
            fields: Vec::new(),
            children: Vec::new(),
            extension: None,
            span: Span::new(self.src.id, start, start),
        });
        if let Some(d) = def {
            // Registered before the contents, so that a later DEF of the same name replaces
            // it and a USE inside is caught as a cycle (spec §2.4).
            self.defs.insert(d.to_vec(), id);
            self.open.push(id);
        }

        // Field count and descriptions.
        let mut declarations: Vec<(FieldType, String)> = Vec::new();
        let num_fields;
        if self.v21 {
            let at = self.pos;
            let word = self.u32()? & 0xffff;
            num_fields = (word & 0x3fff) as usize;
            if word & NOT_BUILTIN != 0 {
                if num_fields > self.remaining() / (2 * MIN_STRING) {
                    return Err(fail(
                        at,
                        ErrorKind::CountTooLarge {
                            what: format!("number of field descriptions of `{class}`"),
                            count: num_fields as i64,
                            max: (self.remaining() / (2 * MIN_STRING)) as u64,
                        },
                    ));
                }
                declarations = self.descriptions(num_fields, class)?;
            } else if builtin.is_none() {
                return Err(fail(
                    class_at,
                    ErrorKind::UnknownClass {
                        class: class.into(),
                    },
                ));
            }
            let max = self.remaining() / (MIN_STRING + 4);
            if num_fields > max {
                return Err(fail(
                    at,
                    ErrorKind::CountTooLarge {
                        what: format!("number of fields written for `{class}`"),
                        count: num_fields as i64,
                        max: max as u64,
                    },
                ));
            }
        } else {
            if builtin.is_none() {
                let n = self.count(2 * MIN_STRING, || {
                    format!("number of field descriptions of `{class}`")
                })?;
                declarations = self.descriptions(n, class)?;
            }
            // Zero-field classes have no field-count word in V2.0 (§3.8).
            let has_fields = match builtin {
                Some(c) => !c.fields.is_empty(),
                None => !declarations.is_empty(),
            };
            num_fields = if has_fields {
                self.count(MIN_STRING + 4, || {
                    format!("number of fields written for `{class}`")
                })?
            } else {
                0
            };
        }

        let table = match builtin {
            Some(c) => Class::Builtin(c),
            None => Class::Extension(&declarations),
        };
        let mut fields = Fields {
            list: Vec::with_capacity(num_fields),
            seen: 0,
            next: 0,
        };
        for _ in 0..num_fields {
            self.field(class, table, &mut fields)?;
        }
        let fields = fields.list;

        let mut children = Vec::new();
        let is_group = match builtin {
            Some(c) => c.is_group,
            None => true, // unknown nodes keep their (hidden) children
        };
        if is_group && io_flags & IS_GROUP != 0 {
            let n = self.count(MIN_NODE, || format!("number of children of `{class}`"))?;
            children.reserve(n.min(MAX_PREALLOC));
            for _ in 0..n {
                children.push(self.node_required("a child node")?);
            }
        }

        if builtin.is_some() && class == "File" {
            let name = fields
                .iter()
                .find(|f| f.name == "name")
                .and_then(|f| match &f.value {
                    Value::String(s) => Some(s.to_string_lossy()),
                    _ => None,
                });
            if let Some(name) = name {
                match crate::read::include(self.doc, &name, self.src, self.ctx)? {
                    Ok(roots) => children = roots,
                    Err(kind) => return Err(fail(start, kind)),
                }
            }
        }

        let extension = builtin.is_none().then(|| {
            Box::new(Extension {
                declarations,
                is_engine: false,
                outputs: Vec::new(),
            })
        });
        let end = self.pos;
        if let Some(node) = self.doc.nodes.get_mut(id.index()) {
            node.fields = fields;
            node.children = children;
            node.extension = extension;
            node.span.end = Span::new(self.src.id, start, end).end;
        }
        if def.is_some() {
            self.open.pop();
        }
        Ok(id)
    }

    /// `n` field descriptions: (type name, field name) string pairs.
    #[inline(never)]
    fn descriptions(&mut self, n: usize, class: &str) -> Res<Vec<(FieldType, String)>> {
        let mut out = Vec::with_capacity(n.min(MAX_PREALLOC));
        for _ in 0..n {
            let at = self.pos;
            let ty_name = self.string()?;
            let ty = std::str::from_utf8(ty_name)
                .ok()
                .and_then(FieldType::from_name)
                .ok_or_else(|| {
                    self.expected(
                        at,
                        format!("a field type name (SFFloat, MFVec3f, ...) in the field descriptions of `{class}`"),
                        show(ty_name),
                    )
                })?;
            let name =
                self.ident(|| format!("a field name in the field descriptions of `{class}`"))?;
            out.push((ty, name.to_string()));
        }
        Ok(out)
    }

    /// One field record (spec §3.5), stored into `out`. A field flagged DEFAULT and not
    /// ignored is not stored: SGI's ASCII writer omits those, so they count as not written.
    #[inline(never)]
    fn field(&mut self, class: &str, table: Class, out: &mut Fields) -> Res<()> {
        let at = self.pos;
        let bytes = self.string()?;
        // Looked up by bytes: a name found in the table or the declarations is an identifier
        // already, and a built-in one is borrowed from the table rather than copied. The
        // search starts after the last field found and wraps around.
        let found = match table {
            Class::Builtin(c) => {
                let n = c.fields.len();
                let start = out.next.min(n);
                (start..n)
                    .chain(0..start)
                    .find(|&i| c.fields.get(i).is_some_and(|f| f.name.as_bytes() == bytes))
                    .and_then(|i| {
                        let f = c.fields.get(i)?;
                        let name = f.name.as_str();
                        Some((i, f.ty, Some(f), name, Name::from_static(name)))
                    })
            }
            Class::Extension(decls) => decls
                .iter()
                .enumerate()
                .find(|(_, (_, n))| n.as_bytes() == bytes)
                .map(|(i, (ty, n))| (i, *ty, None, n.as_str(), Name::from(n.as_str()))),
        };
        let Some((index, ty, spec, name_text, field_name)) = found else {
            return Err(self.unknown_field_bytes(at, class, table, bytes));
        };
        out.next = index + 1;
        // The field goes into the list first and its value is decoded in place: a value
        // returned through the stack is copied in pieces that straddle the callee's stores,
        // and those copies were a fifth of this function's time.
        let slot = out.list.len();
        out.list.push(Field {
            name: field_name,
            ty,
            value: Value::Trigger,
            ignored: false,
            is_default: false,
            connection: None,
            span: Span::new(self.src.id, at, at),
        });
        let name = name_text;
        match out.list.get_mut(slot) {
            Some(f) => self.value_into(ty, spec, name, &mut f.value)?,
            None => return Ok(()),
        }
        let flags_at = self.pos;
        let flags = self.u32()?;
        if flags & !(FIELD_IGNORED | FIELD_CONNECTED | FIELD_DEFAULT) != 0 {
            return Err(self.expected(
                flags_at,
                format!(
                    "the flags of field `{name}` of `{class}` (0 to 7: IGNORED 1, CONNECTED 2, DEFAULT 4)"
                ),
                format!("0x{flags:08x}"),
            ));
        }
        let connection = if flags & FIELD_CONNECTED != 0 {
            let source = self.node_required("the source node of a field connection")?;
            let output = self.ident(|| "the output or field name of a connection".into())?;
            self.doc.warnings.push(Warning {
                message: format!(
                    "field `{name}` of `{class}` is connected to `.{output}`: connections are \
                     parsed, not evaluated"
                ),
                location: self.location(at),
            });
            Some(Box::new(Connection {
                source,
                output: output.to_string(),
            }))
        } else {
            None
        };
        let ignored = flags & FIELD_IGNORED != 0;
        let is_default = flags & FIELD_DEFAULT != 0;
        if is_default && !ignored && connection.is_none() {
            out.list.truncate(slot);
            return Ok(());
        }
        if let Some(f) = out.list.get_mut(slot) {
            f.ignored = ignored;
            f.is_default = is_default;
            f.connection = connection;
            f.span.end = Span::new(self.src.id, at, self.pos).end;
        }
        out.settle(index);
        Ok(())
    }

    /// The error for a field name that `table` lacks: not an identifier, or not a field.
    #[cold]
    #[inline(never)]
    fn unknown_field_bytes(
        &self,
        at: usize,
        class: &str,
        table: Class,
        found: &[u8],
    ) -> Box<ParseError> {
        let found = match std::str::from_utf8(found) {
            Ok(t) if is_ident(found) => t,
            _ => return self.expected(at, format!("a field name of `{class}`"), show(found)),
        };
        let names: Vec<&str> = match table {
            Class::Builtin(c) => c.fields.iter().map(|f| f.name.as_str()).collect(),
            Class::Extension(decls) => decls.iter().map(|(_, n)| n.as_str()).collect(),
        };
        self.unknown_field(at, class, &names, found)
    }

    #[inline(never)]
    fn unknown_field(
        &self,
        at: usize,
        class: &str,
        names: &[&str],
        found: &str,
    ) -> Box<ParseError> {
        let list = if names.is_empty() {
            "it has none".to_string()
        } else {
            names.join(", ")
        };
        self.expected(
            at,
            format!("a field of `{class}` ({list})"),
            format!("`{found}`"),
        )
    }

    // ---- values ----------------------------------------------------------------------------

    /// [`Self::value`] stored into `dst`.
    #[inline(never)]
    fn value_into(
        &mut self,
        ty: FieldType,
        spec: Option<&'static FieldSpec>,
        field: &str,
        dst: &mut Value,
    ) -> Res<()> {
        *dst = self.value(ty, spec, field)?;
        Ok(())
    }

    /// One value of type `ty` (spec §3.6). `spec` gives the enum names of built-in fields.
    #[inline(always)]
    fn value(
        &mut self,
        ty: FieldType,
        spec: Option<&'static FieldSpec>,
        field: &str,
    ) -> Res<Value> {
        use FieldType::*;
        let what = || format!("number of values of {} field `{field}`", ty.name());
        Ok(match ty {
            SFFloat => Value::Float(self.f32()?),
            SFVec2f => Value::Vec2(self.floats()?),
            SFVec3f => Value::Vec3(self.floats()?),
            SFVec4f => Value::Vec4(self.floats()?),
            SFColor => Value::Color(self.floats()?),
            SFRotation => Value::Rotation(self.floats()?),
            SFPlane => Value::Plane(self.floats()?),
            SFMatrix => Value::Matrix(self.floats()?),
            SFInt32 | SFLong => Value::Int32(self.i32()?),
            // Shorts are written as int32; narrowed as SGI's reader does.
            SFShort => Value::Int32(self.i32()? as i16 as i32),
            SFUShort => Value::Int32(self.i32()? as u16 as i32),
            SFUInt32 | SFULong => Value::UInt32(self.u32()?),
            SFBool => Value::Bool(self.bool(field)?),
            SFTime => Value::Time(self.f64()?),
            SFEnum => Value::Enum(self.enum_name(spec, field)?),
            SFBitMask => Value::BitMask(self.bitmask(spec, field)?),
            SFString => Value::String(IvString(self.string()?.to_vec())),
            SFName => Value::Name(IvString(self.string()?.to_vec())),
            SFNode | SFEngine => Value::Node(self.node(true)?),
            SFPath => Value::Node(self.path(field)?),
            SFImage => Value::Image(self.image(field)?),
            SFTrigger => Value::Trigger,
            // Coin's types, laid out as Coin 4.0 writes them (checked on its output): doubles
            // as 8 bytes, shorts widened to 4 like SFShort, SFImage3's bytes padded to 4.
            SFColorRGBA => Value::Vec4(self.floats()?),
            SFDouble => Value::Double(self.f64()?),
            SFVec2d => Value::Vec2d(self.doubles()?),
            SFVec3d => Value::Vec3d(self.doubles()?),
            SFVec4d => Value::Vec4d(self.doubles()?),
            SFVec2i32 => Value::Vec2i(self.ints(false)?),
            SFVec3i32 => Value::Vec3i(self.ints(false)?),
            SFVec4i32 => Value::Vec4i(self.ints(false)?),
            SFVec2s => Value::Vec2i(self.ints(true)?),
            SFVec3s => Value::Vec3i(self.ints(true)?),
            SFVec4s => Value::Vec4i(self.ints(true)?),
            SFImage3 => Value::Image3(self.image3(field)?),
            MFColorRGBA => Value::MVec4(self.mf_floats(what)?),
            MFDouble => {
                let n = self.count(8, what)?;
                Value::MDouble(self.take(n * 8)?.chunks_exact(8).map(be_f64).collect())
            }
            MFVec2d => Value::MVec2d(self.mf(8 * 2, what, |r| r.doubles())?),
            MFVec3d => Value::MVec3d(self.mf(8 * 3, what, |r| r.doubles())?),
            MFVec4d => Value::MVec4d(self.mf(8 * 4, what, |r| r.doubles())?),
            MFVec2i32 => Value::MVec2i(self.mf(4 * 2, what, |r| r.ints(false))?),
            MFVec3i32 => Value::MVec3i(self.mf(4 * 3, what, |r| r.ints(false))?),
            MFVec4i32 => Value::MVec4i(self.mf(4 * 4, what, |r| r.ints(false))?),
            MFVec2s => Value::MVec2i(self.mf(4 * 2, what, |r| r.ints(true))?),
            MFVec3s => Value::MVec3i(self.mf(4 * 3, what, |r| r.ints(true))?),
            MFVec4s => Value::MVec4i(self.mf(4 * 4, what, |r| r.ints(true))?),
            MFFloat => {
                let n = self.count(4, what)?;
                Value::MFloat(words_vec(self.take(n * 4)?, f32::from_bits))
            }
            MFVec2f => Value::MVec2(self.mf_floats(what)?),
            MFVec3f => Value::MVec3(self.mf_floats(what)?),
            MFVec4f => Value::MVec4(self.mf_floats(what)?),
            MFColor => Value::MColor(self.mf_floats(what)?),
            MFRotation => Value::MRotation(self.mf_floats(what)?),
            MFPlane => Value::MPlane(self.mf_floats(what)?),
            MFMatrix => Value::MMatrix(self.mf_floats(what)?),
            MFInt32 | MFLong | MFShort | MFUShort => {
                let n = self.count(4, what)?;
                let data = self.take(n * 4)?;
                Value::MInt32(match ty {
                    MFShort => words_vec(data, |w| w as i16 as i32),
                    MFUShort => words_vec(data, |w| w as u16 as i32),
                    _ => words_vec(data, |w| w as i32),
                })
            }
            MFUInt32 | MFULong => {
                let n = self.count(4, what)?;
                Value::MUInt32(words_vec(self.take(n * 4)?, |w| w))
            }
            MFBool => {
                let n = self.count(4, what)?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.bool(field)?);
                }
                Value::MBool(v)
            }
            MFTime => {
                let n = self.count(8, what)?;
                Value::MTime(self.take(n * 8)?.chunks_exact(8).map(be_f64).collect())
            }
            MFEnum => {
                let n = self.count(MIN_STRING, what)?;
                let mut v = Vec::with_capacity(n.min(MAX_PREALLOC));
                for _ in 0..n {
                    v.push(self.enum_name(spec, field)?);
                }
                Value::MEnum(v)
            }
            MFBitMask => {
                let n = self.count(MIN_STRING, what)?;
                let mut v = Vec::with_capacity(n.min(MAX_PREALLOC));
                for _ in 0..n {
                    v.push(self.bitmask(spec, field)?);
                }
                Value::MBitMask(v)
            }
            MFString | MFName => {
                let n = self.count(MIN_STRING, what)?;
                let mut v = Vec::with_capacity(n.min(MAX_PREALLOC));
                for _ in 0..n {
                    v.push(IvString(self.string()?.to_vec()));
                }
                if ty == MFString {
                    Value::MString(v)
                } else {
                    Value::MName(v)
                }
            }
            MFNode | MFEngine => {
                let n = self.count(MIN_NODE, what)?;
                let mut v = Vec::with_capacity(n.min(MAX_PREALLOC));
                for _ in 0..n {
                    v.push(self.node(true)?);
                }
                Value::MNode(v)
            }
            MFPath => {
                let n = self.count(MIN_STRING, what)?;
                let mut v = Vec::with_capacity(n.min(MAX_PREALLOC));
                for _ in 0..n {
                    v.push(self.path(field)?);
                }
                Value::MNode(v)
            }
        })
    }

    /// `K` doubles.
    fn doubles<const K: usize>(&mut self) -> Res<[f64; K]> {
        let mut a = [0.0; K];
        for x in &mut a {
            *x = self.f64()?;
        }
        Ok(a)
    }

    /// `K` int32 words, narrowed to shorts when `short` (Coin's `SFVec2s`...).
    fn ints<const K: usize>(&mut self, short: bool) -> Res<[i32; K]> {
        let mut a = [0; K];
        for x in &mut a {
            let w = self.i32()?;
            *x = if short { i32::from(w as i16) } else { w };
        }
        Ok(a)
    }

    /// An MF array of fixed-size values of `elem` bytes each, read one by one by `one`: the
    /// count is checked against the bytes left before anything is allocated.
    fn mf<T>(
        &mut self,
        elem: usize,
        what: impl FnOnce() -> String,
        mut one: impl FnMut(&mut Self) -> Res<T>,
    ) -> Res<Vec<T>> {
        let n = self.count(elem, what)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(one(self)?);
        }
        Ok(v)
    }

    /// `K` floats.
    fn floats<const K: usize>(&mut self) -> Res<[f32; K]> {
        self.take(4 * K).map(floats_of::<K>)
    }

    /// An MF array of `K`-float values: count, then packed words, decoded in one flat pass.
    fn mf_floats<const K: usize>(&mut self, what: impl FnOnce() -> String) -> Res<Vec<[f32; K]>> {
        let n = self.count(4 * K, what)?;
        let data = self.take(n * 4 * K)?;
        let mut v = vec![[0f32; K]; n];
        words_into_fast(v.as_flattened_mut(), data, f32::from_bits);
        Ok(v)
    }

    fn bool(&mut self, field: &str) -> Res<bool> {
        let at = self.pos;
        match self.i32()? {
            0 => Ok(false),
            1 => Ok(true),
            n => Err(fail(
                at,
                ErrorKind::BadNumber {
                    text: n.to_string(),
                    expected: format!("a boolean (0 or 1) for field `{field}`"),
                },
            )),
        }
    }

    /// An enum value: its name as a string, checked against the field's names when known.
    fn enum_name(&mut self, spec: Option<&'static FieldSpec>, field: &str) -> Res<Name> {
        let at = self.pos;
        let s = self.string()?;
        self.enum_text(at, spec, field, s, || {
            format!("an enum value name for field `{field}`")
        })
    }

    /// The name of an enum or bitmask value `s`: the table's text when the field has enum
    /// names (an error when `s` is not one of them), else `s` itself if it is an identifier.
    fn enum_text(
        &self,
        at: usize,
        spec: Option<&'static FieldSpec>,
        field: &str,
        s: &[u8],
        what: impl FnOnce() -> String,
    ) -> Res<Name> {
        if let Some(t) = spec.and_then(|sp| sp.enum_text(s)) {
            return Ok(Name::from_static(t));
        }
        let name = match std::str::from_utf8(s) {
            Ok(t) if is_ident(s) => t,
            _ => return Err(self.expected(at, what(), show(s))),
        };
        match spec {
            Some(sp) if !sp.enums.is_empty() => Err(fail(
                at,
                ErrorKind::UnknownEnum {
                    field: field.into(),
                    value: name.into(),
                    expected: sp.enums.iter().map(|(n, _)| n.clone()).collect(),
                },
            )),
            _ => Ok(Name::from(name)),
        }
    }

    /// A bitmask: names until an empty string (spec §3.6).
    #[inline(never)]
    fn bitmask(&mut self, spec: Option<&'static FieldSpec>, field: &str) -> Res<Vec<Name>> {
        let mut names = Vec::new();
        loop {
            // Each round consumes at least one word, so this ends at the end of the data.
            let at = self.pos;
            let s = self.string()?;
            if s.is_empty() {
                return Ok(names);
            }
            names.push(self.enum_text(at, spec, field, s, || {
                format!("a bitmask value name for field `{field}` (or an empty string to end it)")
            })?);
        }
    }

    /// An SFPath value: only `NULL` is read (paths are not needed to render).
    fn path(&mut self, field: &str) -> Res<Option<NodeId>> {
        let at = self.pos;
        match self.string()? {
            b"NULL" => Ok(None),
            _ => Err(fail(
                at,
                ErrorKind::Unsupported {
                    what: format!("path values in binary files (field `{field}`)"),
                },
            )),
        }
    }

    /// An SFImage (spec §3.9): width, height, components, then the pixels: in V2.1 raw
    /// bytes, unpadded as SGI writes them (Coin's padded layout is recognised too); in V2.0
    /// one word per pixel.
    #[inline(never)]
    fn image(&mut self, field: &str) -> Res<Image> {
        let at = self.pos;
        let w = self.i32()?;
        let h = self.i32()?;
        let c = self.i32()?;
        if w < 0 || h < 0 || !(0..=4).contains(&c) {
            return Err(self.expected(
                at,
                format!("the size of image `{field}` (width and height >= 0, 0 to 4 components)"),
                format!("{w} {h} {c}"),
            ));
        }
        let pixels = w as u64 * h as u64;
        let n_bytes = pixels * c as u64;
        let too_large = |what: &str, count: u64, max: usize| {
            fail(
                at,
                ErrorKind::CountTooLarge {
                    what: format!("{what} of image `{field}` ({w} x {h} x {c})"),
                    count: i64::try_from(count).unwrap_or(i64::MAX),
                    max: max as u64,
                },
            )
        };
        let data = if n_bytes == 0 {
            Vec::new()
        } else if self.v21 {
            let available = self.remaining();
            if n_bytes > available as u64 {
                return Err(too_large("byte count", n_bytes, available));
            }
            let n = n_bytes as usize;
            let data = self.take(n)?.to_vec();
            if n & 3 != 0 {
                self.pick_image_end(n);
            }
            data
        } else {
            let max = self.remaining() / 4;
            if pixels > max as u64 {
                return Err(too_large("pixel count", pixels, max));
            }
            let k = c as usize;
            let words = self.take(pixels as usize * 4)?;
            let mut data = Vec::with_capacity(n_bytes as usize);
            for word in words.chunks_exact(4) {
                // 0xRRGGBB: the low `k` bytes, most significant first.
                data.extend_from_slice(word.get(4 - k..).unwrap_or(&[]));
            }
            data
        };
        Ok(Image {
            width: w as u32,
            height: h as u32,
            components: c as u32,
            pixels: data,
        })
    }

    /// Coin's `SFImage3`: width, height, depth and component count words, then the pixel
    /// bytes, padded to a multiple of 4 (the type is Coin's, so its layout is Coin's).
    fn image3(&mut self, field: &str) -> Res<Image3> {
        let at = self.pos;
        let w = self.i32()?;
        let h = self.i32()?;
        let d = self.i32()?;
        let c = self.i32()?;
        if w < 0 || h < 0 || d < 0 || !(0..=4).contains(&c) {
            return Err(self.expected(
                at,
                format!(
                    "the size of image `{field}` (width, height and depth >= 0, 0 to 4 components)"
                ),
                format!("{w} {h} {d} {c}"),
            ));
        }
        let n_bytes = u128::from(w as u32)
            * u128::from(h as u32)
            * u128::from(d as u32)
            * u128::from(c as u32);
        let available = self.remaining();
        if n_bytes > available as u128 {
            return Err(fail(
                at,
                ErrorKind::CountTooLarge {
                    what: format!("byte count of image `{field}` ({w} x {h} x {d} x {c})"),
                    count: i64::try_from(n_bytes).unwrap_or(i64::MAX),
                    max: available as u64,
                },
            ));
        }
        let n = n_bytes as usize;
        let pixels = self.take(n)?.to_vec();
        let pad = ((n + 3) & !3) - n;
        self.pos += pad.min(self.remaining());
        Ok(Image3 {
            width: w as u32,
            height: h as u32,
            depth: d as u32,
            components: c as u32,
            pixels,
        })
    }

    /// After `n` image bytes (`n % 4 != 0`), chooses between SGI's unpadded layout (the
    /// cursor is there now) and Coin's padded one, by which is followed by a plausible
    /// flags word and record (spec §3.9). A candidate whose flags word is followed by an
    /// identifier string (a field, class, DEF/USE/NULL) beats one followed only by some
    /// other possible word (a child count, an enclosing field's flags); SGI's wins ties.
    fn pick_image_end(&mut self, n: usize) {
        let sgi = self.pos;
        let coin = sgi + ((n + 3) & !3) - n;
        if self.plausibility(coin) > self.plausibility(sgi) {
            self.pos = coin;
            self.doc.warnings.push(Warning {
                message: "image bytes are padded to a multiple of 4 (Coin's layout, not SGI's)"
                    .into(),
                location: self.location(sgi),
            });
        }
    }

    /// 0: no flags word at `p`; 1: a flags word followed by some possible word; 2: a flags
    /// word followed by an identifier string or the end of the data.
    fn plausibility(&self, p: usize) -> u8 {
        let word = |q: usize| self.bytes.get(q..q.checked_add(4)?).map(be_u32);
        match word(p) {
            Some(flags) if flags <= 7 => {}
            _ => return 0,
        }
        let q = p + 4;
        if q == self.bytes.len() {
            return 2;
        }
        let Some(next) = word(q) else {
            return 0;
        };
        let n = next as usize;
        let ident_follows =
            (1..1000).contains(&n) && self.bytes.get(q + 4..q + 4 + n).is_some_and(is_ident);
        if ident_follows {
            2
        } else if (next as i32) >= 0 && n <= (self.bytes.len() - q - 4) / MIN_NODE || next <= 7 {
            1
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{words_into, words_into_fast};

    /// The run-time dispatched decoder gives exactly what the plain loop gives, at every
    /// length around the vector widths and for every conversion the reader uses.
    #[test]
    fn fast_word_decoding_matches_the_plain_loop() {
        let data: Vec<u8> = (0..1031u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for n in [0, 1, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 32, 33, 64, 255, 257] {
            let bytes = &data[..4 * n];
            let (mut a, mut b) = (vec![0u32; n], vec![1u32; n]);
            words_into(&mut a, bytes, |w| w);
            words_into_fast(&mut b, bytes, |w| w);
            assert_eq!(a, b, "u32, {n} words");
            let (mut a, mut b) = (vec![0i32; n], vec![1i32; n]);
            words_into(&mut a, bytes, |w| w as i16 as i32);
            words_into_fast(&mut b, bytes, |w| w as i16 as i32);
            assert_eq!(a, b, "i16, {n} words");
            let (mut a, mut b) = (vec![0f32; n], vec![1f32; n]);
            words_into(&mut a, bytes, f32::from_bits);
            words_into_fast(&mut b, bytes, f32::from_bits);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "f32, {n} words");
        }
        assert_eq!(
            {
                let mut v = [0u32; 2];
                words_into_fast(&mut v, &[1, 2, 3, 4, 5, 6, 7, 8], |w| w);
                v
            },
            [0x0102_0304, 0x0506_0708]
        );
    }
}
