//! Writer: [`Document`] → canonical `#Inventor V2.1 ascii` text.
//!
//! The output is laid out like SGI `ivcat` (header, blank line, one field per line, children
//! indented by 4) and is meant to be read by SGI's strict parser as well as by ours:
//!
//! - MF values are separated by commas (SGI requires them, §2.6), image pixels are `0x` hex
//!   (SGI reads decimal pixels as garbage, §2.5), integers never carry a leading `+` (SGI
//!   negates them, §2.2), enums and bitmasks are written by name.
//! - Floats are written in the shortest form that reads back as the same `f32` (Rust's
//!   shortest round-trip formatting), so nothing is lost.
//! - Strings are quoted; `"` is escaped as `\"`, every other byte is written as is (§2.2).
//!   The format has no escape for a backslash. A string whose data ends in `\` is written
//!   as Coin writes it, `"C:\temp\"` followed by a line feed, which Coin's reader and ours
//!   take as its end (SGI's reader cannot read it). A string holding `\"` (backslash,
//!   quote) or a `"` followed by a line feed cannot be written exactly.
//!
//! Nodes are written in pre-order: a node, then the nodes in its fields (in field order, a
//! connection source after the field's value), then its children. That is the order in which
//! a reader meets them, so re-reading the output allocates node ids in the same order and
//! `read(write(doc)) == doc`. A node met a second time is written `USE name`; it gets a
//! generated name (`+0`, `+1`, …) when it has no DEF name of its own.
//!
//! `File` nodes are written with their `name` only: their children came from the included
//! file and are read again from it (as `ivcat` does). Fields whose value is flagged as the
//! default and that are neither ignored nor connected are not written (SGI's
//! `SoField::shouldWrite` skips them too); they carry no information.

use crate::document::{Document, Field, Node, NodeId};
use crate::name::Name;
use crate::value::{FieldType, Image, Image3, IvString, Value};
use std::collections::{HashMap, HashSet};

/// Writes `doc` as `#Inventor V2.1 ascii` text.
///
/// The top-level nodes ([`Document::roots`]) are written one after the other; the implicit
/// Separator around them is not. See the module documentation for the layout and the rules.
pub fn write_ascii(doc: &Document) -> Vec<u8> {
    let names = plan_names(doc);
    let mut w = Writer {
        doc,
        names,
        written: vec![false; doc.nodes.len()],
        out: Vec::with_capacity(estimate_size(doc)),
    };
    w.out.extend_from_slice(b"#Inventor V2.1 ascii\n\n");
    for &root in &doc.roots {
        w.node(root, 0);
        w.out.push(b'\n');
    }
    w.out
}

/// A rough output size (bytes) so that big documents do not reallocate many times.
fn estimate_size(doc: &Document) -> usize {
    let values: usize = doc
        .nodes
        .iter()
        .flat_map(|n| n.fields.iter())
        .map(|f| 16 * f.value.len().max(1))
        .sum();
    64 + values + 32 * doc.nodes.len()
}

/// True when a field is written: everything except "default, not ignored, not connected",
/// which says nothing a reader does not already know from the class table.
fn should_write(f: &Field) -> bool {
    !(f.is_default && !f.ignored && f.connection.is_none())
}

/// True when the children of `node` are written. `File` children came from the included file;
/// built-in non-group classes cannot have children in a file at all.
fn writes_children(node: &Node) -> bool {
    if node.class == "File" {
        return false;
    }
    if node.extension.is_some() {
        return true;
    }
    !matches!(crate::schema::class(&node.class), Some(c) if !c.is_group)
}

/// Calls `visit` for every node reference directly inside `node`, in write order.
fn for_each_ref(node: &Node, mut visit: impl FnMut(NodeId)) {
    for f in node.fields.iter().filter(|f| should_write(f)) {
        // A default-flagged value is not written (`field ~`), so its nodes are not met.
        if !f.is_default {
            match &f.value {
                Value::Node(Some(id)) => visit(*id),
                Value::MNode(ids) => ids.iter().flatten().for_each(|&id| visit(id)),
                _ => {}
            }
        }
        if let Some(c) = &f.connection {
            visit(c.source);
        }
    }
    if writes_children(node) {
        node.children.iter().for_each(|&id| visit(id));
    }
}

/// One step of the write order: the first meeting of a node (written in full) or a later one
/// (written as `USE`).
#[derive(Clone, Copy)]
enum Event {
    Def(NodeId),
    Use(NodeId),
}

/// The nodes in write order, each meeting once. Iterative, so that no document depth can
/// overflow the stack here.
fn write_order(doc: &Document) -> Vec<Event> {
    let mut seen = vec![false; doc.nodes.len()];
    let mut events = Vec::new();
    // A stack of pending references, pushed in reverse so that they pop in order.
    let mut stack: Vec<NodeId> = doc.roots.iter().rev().copied().collect();
    let mut refs = Vec::new();
    while let Some(id) = stack.pop() {
        let Some(node) = doc.nodes.get(id.index()) else {
            continue;
        };
        if seen[id.index()] {
            events.push(Event::Use(id));
            continue;
        }
        seen[id.index()] = true;
        events.push(Event::Def(id));
        refs.clear();
        for_each_ref(node, |r| refs.push(r));
        stack.extend(refs.iter().rev());
    }
    events
}

/// The name each node is written with (DEF and USE), or `None` for an unnamed node.
///
/// A node keeps its own DEF name. A node referenced more than once without one gets `+n`.
/// When a later DEF of the same name would shadow a node before its last `USE` (a reader's
/// dictionary keeps only the latest definition, §2.4), the shadowed node is renamed to a fresh
/// `base+n`, which keeps its name for labels (the part before `+`).
fn plan_names(doc: &Document) -> Vec<Option<String>> {
    let events = write_order(doc);
    let mut uses = vec![0u32; doc.nodes.len()];
    for e in &events {
        if let Event::Use(id) = e {
            uses[id.index()] += 1;
        }
    }
    let mut taken: HashSet<String> = doc
        .nodes
        .iter()
        .filter_map(|n| n.def_name.clone())
        .collect();
    let mut counter = 0usize;
    let mut fresh = |base: &str, taken: &mut HashSet<String>| loop {
        let candidate = format!("{base}+{counter}");
        counter += 1;
        if taken.insert(candidate.clone()) {
            return candidate;
        }
    };
    let mut names: Vec<Option<String>> = doc
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| match &n.def_name {
            Some(name) => Some(name.clone()),
            None if uses[i] > 0 => Some(fresh("", &mut taken)),
            None => None,
        })
        .collect();
    // Each pass renames every shadowed node to a name nobody else has, so a second pass finds
    // nothing; the bound is only a guard.
    for _ in 0..4 {
        let mut bound: HashMap<&str, NodeId> = HashMap::new();
        let mut shadowed = Vec::new();
        for e in &events {
            match *e {
                Event::Def(id) => {
                    if let Some(name) = &names[id.index()] {
                        bound.insert(name.as_str(), id);
                    }
                }
                Event::Use(id) => {
                    if let Some(name) = &names[id.index()] {
                        if bound.get(name.as_str()) != Some(&id) {
                            shadowed.push(id);
                        }
                    }
                }
            }
        }
        if shadowed.is_empty() {
            break;
        }
        shadowed.sort();
        shadowed.dedup();
        for id in shadowed {
            let base = names[id.index()]
                .as_deref()
                .and_then(|n| n.split('+').next())
                .unwrap_or("")
                .to_string();
            names[id.index()] = Some(fresh(&base, &mut taken));
        }
    }
    names
}

struct Writer<'d> {
    doc: &'d Document,
    names: Vec<Option<String>>,
    written: Vec<bool>,
    out: Vec<u8>,
}

impl std::fmt::Write for Writer<'_> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.out.extend_from_slice(s.as_bytes());
        Ok(())
    }
}

/// Values per line in an MF list of one-number values (ints, floats, enums).
const SCALARS_PER_LINE: usize = 8;

impl Writer<'_> {
    fn str(&mut self, s: &str) {
        self.out.extend_from_slice(s.as_bytes());
    }

    fn indent(&mut self, n: usize) {
        self.out.resize(self.out.len() + n, b' ');
    }

    /// Writes node `id` (or `USE name` when it was written before), starting at the current
    /// position, with its body indented `level + 4` and its `}` at `level`. Leaves the output
    /// just after the `}` (no newline).
    fn node(&mut self, id: NodeId, level: usize) {
        let Some(node) = self.doc.nodes.get(id.index()) else {
            self.str("NULL");
            return;
        };
        let name = self.names[id.index()].clone();
        if self.written[id.index()] {
            self.str("USE ");
            self.name(name.as_deref().unwrap_or(""));
            return;
        }
        self.written[id.index()] = true;
        if let Some(name) = &name {
            self.str("DEF ");
            self.name(name);
            self.str(" ");
        }
        self.str(&node.class);
        self.str(" {\n");
        let inner = level + 4;
        if let Some(ext) = &node.extension {
            if ext.is_engine {
                self.declarations(inner, "inputs", &ext.declarations);
                self.declarations(inner, "outputs", &ext.outputs);
            } else {
                self.declarations(inner, "fields", &ext.declarations);
            }
        }
        for f in node.fields.iter().filter(|f| should_write(f)) {
            self.indent(inner);
            self.field(f, inner);
            self.newline();
        }
        if writes_children(node) {
            for &child in &node.children {
                self.indent(inner);
                self.node(child, inner);
                self.str("\n");
            }
        }
        self.indent(level);
        self.str("}");
    }

    /// A DEF/USE name: bare when a reader would end it where it ends, quoted otherwise.
    fn name(&mut self, name: &str) {
        let bare = !name.is_empty()
            && name
                .bytes()
                .all(|b| b.is_ascii_graphic() && !b"{}[](),|~=.#\"\\".contains(&b));
        if bare {
            self.str(name);
        } else {
            self.quoted(name.as_bytes());
        }
    }

    fn declarations(&mut self, level: usize, keyword: &str, decls: &[(FieldType, String)]) {
        self.indent(level);
        self.str(keyword);
        self.str(" [");
        for (i, (ty, name)) in decls.iter().enumerate() {
            self.str(if i == 0 { " " } else { ", " });
            self.str(ty.name());
            self.str(" ");
            self.str(name);
        }
        self.str(" ]\n");
    }

    /// One field line (without indentation or newline): `name value [~] [= source.output]`.
    fn field(&mut self, f: &Field, level: usize) {
        self.str(&f.name);
        if !f.is_default {
            self.str(" ");
            // Continuation lines of MF lists line up under the first value.
            self.value(&f.value, level, level + f.name.len() + 1);
        }
        if f.ignored {
            self.str(" ~");
        }
        if let Some(c) = &f.connection {
            self.str(" = ");
            let was_written = self.written.get(c.source.index()).copied().unwrap_or(true);
            self.node(c.source, level);
            // After `USE name` the reader splits the name at `.`; after a node's `}` the dot
            // stands on its own.
            self.str(if was_written { "." } else { " ." });
            self.str(&c.output);
        }
    }

    /// A value. `level` is the indentation of the field line (for nested nodes), `col` the
    /// column where the value starts (for continuation lines).
    fn value(&mut self, v: &Value, level: usize, col: usize) {
        match v {
            Value::Bool(b) => self.str(if *b { "TRUE" } else { "FALSE" }),
            Value::Int32(i) => self.int(*i),
            Value::UInt32(u) => self.uint(*u),
            Value::Float(x) => self.float(*x),
            Value::Time(t) => self.double(*t),
            Value::Vec2(a) => self.floats(a),
            Value::Vec3(a) | Value::Color(a) => self.floats(a),
            Value::Vec4(a) | Value::Plane(a) => self.floats(a),
            Value::Rotation(a) => self.rotation(a),
            Value::Matrix(m) => {
                for (row, chunk) in m.chunks(4).enumerate() {
                    if row > 0 {
                        self.str("\n");
                        self.indent(col);
                    }
                    self.floats(chunk);
                }
            }
            Value::Enum(e) => self.str(e),
            Value::BitMask(names) => self.bitmask(names),
            Value::String(s) | Value::Name(s) => self.quoted(&s.0),
            Value::Image(img) => self.image(img, col),
            Value::Double(x) => self.double(*x),
            Value::Vec2d(a) => self.doubles(a),
            Value::Vec3d(a) => self.doubles(a),
            Value::Vec4d(a) => self.doubles(a),
            Value::Vec2i(a) => self.ints(a),
            Value::Vec3i(a) => self.ints(a),
            Value::Vec4i(a) => self.ints(a),
            Value::Image3(img) => self.image3(img, col),
            Value::Node(None) => self.str("NULL"),
            Value::Node(Some(id)) => self.node(*id, level),
            Value::Trigger => {}
            Value::MBool(v) => self.list(v, col, SCALARS_PER_LINE, |w, b| {
                w.value(&Value::Bool(*b), level, col)
            }),
            Value::MInt32(v) => self.list(v, col, SCALARS_PER_LINE, |w, i| w.int(*i)),
            Value::MUInt32(v) => self.list(v, col, SCALARS_PER_LINE, |w, u| w.uint(*u)),
            Value::MFloat(v) => self.list(v, col, SCALARS_PER_LINE, |w, x| w.float(*x)),
            Value::MTime(v) => self.list(v, col, SCALARS_PER_LINE, |w, t| w.double(*t)),
            Value::MVec2(v) => self.list(v, col, 1, |w, a| w.floats(a)),
            Value::MVec3(v) | Value::MColor(v) => self.list(v, col, 1, |w, a| w.floats(a)),
            Value::MVec4(v) | Value::MPlane(v) => self.list(v, col, 1, |w, a| w.floats(a)),
            Value::MRotation(v) => self.list(v, col, 1, |w, a| w.rotation(a)),
            Value::MMatrix(v) => self.list(v, col, 1, |w, m| w.floats(m)),
            Value::MDouble(v) => self.list(v, col, SCALARS_PER_LINE, |w, x| w.double(*x)),
            Value::MVec2d(v) => self.list(v, col, 1, |w, a| w.doubles(a)),
            Value::MVec3d(v) => self.list(v, col, 1, |w, a| w.doubles(a)),
            Value::MVec4d(v) => self.list(v, col, 1, |w, a| w.doubles(a)),
            Value::MVec2i(v) => self.list(v, col, 1, |w, a| w.ints(a)),
            Value::MVec3i(v) => self.list(v, col, 1, |w, a| w.ints(a)),
            Value::MVec4i(v) => self.list(v, col, 1, |w, a| w.ints(a)),
            Value::MEnum(v) => self.list(v, col, SCALARS_PER_LINE, |w, e| w.str(e)),
            Value::MBitMask(v) => self.list(v, col, 1, |w, b| w.bitmask(b)),
            Value::MString(v) | Value::MName(v) => {
                self.list(v, col, 1, |w, s: &IvString| w.quoted(&s.0))
            }
            Value::MNode(ids) => self.node_list(ids, level),
        }
    }

    /// `[ a, b, c ]` with `per_line` values a line, continuation lines at column `col + 2`;
    /// a single value is written without brackets, as SGI does.
    fn list<T>(
        &mut self,
        items: &[T],
        col: usize,
        per_line: usize,
        mut one: impl FnMut(&mut Self, &T),
    ) {
        match items {
            [] => self.str("[ ]"),
            [only] => one(self, only),
            _ => {
                self.str("[ ");
                for (i, item) in items.iter().enumerate() {
                    if i > 0 {
                        if i % per_line == 0 {
                            self.str(",\n");
                            self.indent(col + 2);
                        } else {
                            self.str(", ");
                        }
                    }
                    one(self, item);
                }
                self.str(" ]");
            }
        }
    }

    /// An MFNode list: always bracketed, one node per line.
    fn node_list(&mut self, ids: &[Option<NodeId>], level: usize) {
        if ids.is_empty() {
            self.str("[ ]");
            return;
        }
        self.str("[\n");
        let inner = level + 4;
        for (i, id) in ids.iter().enumerate() {
            self.indent(inner);
            match id {
                Some(id) => self.node(*id, inner),
                None => self.str("NULL"),
            }
            self.str(if i + 1 < ids.len() { ",\n" } else { "\n" });
        }
        self.indent(level);
        self.str("]");
    }

    fn bitmask(&mut self, names: &[Name]) {
        match names {
            [one] => self.str(one),
            _ => {
                self.str("(");
                for (i, n) in names.iter().enumerate() {
                    self.str(if i == 0 { " " } else { " | " });
                    self.str(n);
                }
                self.str(" )");
            }
        }
    }

    fn image(&mut self, img: &Image, col: usize) {
        use std::fmt::Write;
        let _ = write!(self, "{} {} {}", img.width, img.height, img.components);
        let count = (img.width as usize).saturating_mul(img.height as usize);
        self.pixels(&img.pixels, img.components as usize, count, col);
    }

    /// Coin's `SFImage3`: `width height depth components`, then the pixels as SFImage's.
    fn image3(&mut self, img: &Image3, col: usize) {
        use std::fmt::Write;
        let _ = write!(
            self,
            "{} {} {} {}",
            img.width, img.height, img.depth, img.components
        );
        let count = (img.width as usize)
            .saturating_mul(img.height as usize)
            .saturating_mul(img.depth as usize);
        self.pixels(&img.pixels, img.components as usize, count, col);
    }

    /// `count` pixels of `comps` bytes each, packed into hex integers, lines at column `col`.
    fn pixels(&mut self, pixels: &[u8], comps: usize, count: usize, col: usize) {
        use std::fmt::Write;
        if comps == 0 {
            return;
        }
        for i in 0..count {
            if i % SCALARS_PER_LINE == 0 {
                self.str("\n");
                self.indent(col);
            } else {
                self.str(" ");
            }
            // Components high byte first: 0xRRGGBB, 0xRRGGBBAA, 0xII, 0xIIAA (§2.5). A pixel
            // array shorter than the size says is padded with zeros rather than cut short, so
            // that the text stays readable.
            let mut packed: u64 = 0;
            for k in 0..comps {
                let byte = pixels.get(i * comps + k).copied().unwrap_or(0);
                packed = (packed << 8) | u64::from(byte);
            }
            let _ = write!(self, "{packed:#x}");
        }
    }

    /// A quoted string: `"` escaped, all other bytes as they are. A string that ends in a
    /// backslash is closed by `\"` with a line feed right after it, which Coin's reader
    /// (and ours) take as the end of the string (SGI's cannot read such a string at all).
    fn quoted(&mut self, bytes: &[u8]) {
        self.out.push(b'"');
        for &b in bytes {
            if b == b'"' {
                self.out.push(b'\\');
            }
            self.out.push(b);
        }
        self.out.push(b'"');
        if bytes.ends_with(b"\\") {
            self.out.push(b'\n');
        }
    }

    /// Ends a line, unless a string ending in a backslash has just ended it.
    fn newline(&mut self) {
        if self.out.last() != Some(&b'\n') {
            self.out.push(b'\n');
        }
    }

    fn doubles(&mut self, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            if i > 0 {
                self.str(" ");
            }
            self.double(x);
        }
    }

    fn ints(&mut self, xs: &[i32]) {
        for (i, &x) in xs.iter().enumerate() {
            if i > 0 {
                self.str(" ");
            }
            self.int(x);
        }
    }

    fn int(&mut self, i: i32) {
        use std::fmt::Write;
        let _ = write!(self, "{i}");
    }

    fn uint(&mut self, u: u32) {
        use std::fmt::Write;
        let _ = write!(self, "{u:#x}");
    }

    fn floats(&mut self, xs: &[f32]) {
        for (i, &x) in xs.iter().enumerate() {
            if i > 0 {
                self.str(" ");
            }
            self.float(x);
        }
    }

    /// Axis, then two spaces and the angle, as SGI writes rotations.
    fn rotation(&mut self, a: &[f32; 4]) {
        self.floats(&a[..3]);
        self.str("  ");
        self.float(a[3]);
    }

    fn float(&mut self, x: f32) {
        use std::fmt::Write;
        let a = x.abs();
        if !x.is_finite() {
            self.non_finite(x.is_nan(), x < 0.0);
        } else if a != 0.0 && !(1e-4..1e15).contains(&a) {
            // Exponent form for very small and very large values: shorter, and still the
            // shortest digits that read back as the same f32.
            let _ = write!(self, "{x:e}");
        } else {
            let _ = write!(self, "{x}");
        }
    }

    fn double(&mut self, x: f64) {
        use std::fmt::Write;
        let a = x.abs();
        if !x.is_finite() {
            self.non_finite(x.is_nan(), x < 0.0);
        } else if a != 0.0 && !(1e-4..1e15).contains(&a) {
            let _ = write!(self, "{x:e}");
        } else {
            let _ = write!(self, "{x}");
        }
    }

    /// NaN and infinities as C's `scanf("%lf")` (SGI's reader) accepts them.
    fn non_finite(&mut self, nan: bool, negative: bool) {
        self.str(match (nan, negative) {
            (true, _) => "nan",
            (false, true) => "-inf",
            (false, false) => "inf",
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::{Connection, Extension, Span};

    fn field(name: &str, ty: FieldType, value: Value) -> Field {
        Field {
            name: name.into(),
            ty,
            value,
            ignored: false,
            is_default: false,
            connection: None,
            span: Span::default(),
        }
    }

    fn node(class: &str, fields: Vec<Field>, children: Vec<NodeId>) -> Node {
        Node {
            class: class.into(),
            def_name: None,
            fields,
            children,
            extension: None,
            span: Span::default(),
        }
    }

    fn text(doc: &Document) -> String {
        String::from_utf8(write_ascii(doc)).unwrap()
    }

    #[test]
    fn layout_and_values() {
        let mut doc = Document::default();
        let cube = doc.push(node(
            "Cube",
            vec![field("width", FieldType::SFFloat, Value::Float(1.5))],
            vec![],
        ));
        let mat = doc.push(node(
            "Material",
            vec![field(
                "diffuseColor",
                FieldType::MFColor,
                Value::MColor(vec![[0.5, 0.5, 1.0], [0.1, 0.2, 0.3]]),
            )],
            vec![],
        ));
        let sep = doc.push(node("Separator", vec![], vec![mat, cube]));
        doc.roots.push(sep);
        assert_eq!(
            text(&doc),
            "#Inventor V2.1 ascii\n\nSeparator {\n    Material {\n        diffuseColor [ 0.5 0.5 1,\n                       0.1 0.2 0.3 ]\n    }\n    Cube {\n        width 1.5\n    }\n}\n"
        );
    }

    #[test]
    fn floats_round_trip_exactly() {
        let mut w = Writer {
            doc: &Document::default(),
            names: vec![],
            written: vec![],
            out: vec![],
        };
        let xs = [
            0.1f32,
            1.0 / 3.0,
            -0.0,
            1e-30,
            3.4028235e38,
            f32::MIN_POSITIVE,
            1e-45,
            123456.79,
            16777217.0,
            0.00012345,
        ];
        for &x in &xs {
            w.out.clear();
            w.float(x);
            let s = String::from_utf8(w.out.clone()).unwrap();
            assert!(!s.starts_with('+'), "{s}");
            let back: f32 = s.parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{x} written as {s}");
        }
        w.out.clear();
        w.float(2.0);
        assert_eq!(w.out, b"2");
    }

    #[test]
    fn def_use_and_generated_names() {
        let mut doc = Document::default();
        let cube = doc.push(node("Cube", vec![], vec![]));
        let mut named = node("Sphere", vec![], vec![]);
        named.def_name = Some("Ball".into());
        let ball = doc.push(named);
        let sep = doc.push(node("Separator", vec![], vec![cube, ball, cube, ball]));
        doc.roots.push(sep);
        let t = text(&doc);
        assert!(t.contains("DEF +0 Cube {"), "{t}");
        assert!(t.contains("USE +0\n"), "{t}");
        assert!(t.contains("DEF Ball Sphere {"), "{t}");
        assert!(t.contains("USE Ball\n"), "{t}");
    }

    #[test]
    fn shadowed_def_name_is_renamed() {
        // DEF A Cube, DEF A Sphere, USE (the cube): the second DEF would hide the cube.
        let mut doc = Document::default();
        let mut a = node("Cube", vec![], vec![]);
        a.def_name = Some("A".into());
        let cube = doc.push(a);
        let mut b = node("Sphere", vec![], vec![]);
        b.def_name = Some("A".into());
        let sphere = doc.push(b);
        doc.roots = vec![cube, sphere, cube, sphere];
        let t = text(&doc);
        assert!(t.contains("DEF A+0 Cube {"), "{t}");
        assert!(t.contains("DEF A Sphere {"), "{t}");
        let uses: Vec<&str> = t.lines().filter(|l| l.starts_with("USE")).collect();
        assert_eq!(uses, ["USE A+0", "USE A"]);
    }

    #[test]
    fn ignored_default_enum_bitmask_image_string() {
        let mut doc = Document::default();
        let mut amb = field(
            "ambientColor",
            FieldType::MFColor,
            Value::MColor(vec![[0.2; 3]]),
        );
        amb.ignored = true;
        amb.is_default = true;
        let mut dif = field(
            "diffuseColor",
            FieldType::MFColor,
            Value::MColor(vec![[1.0, 0.0, 0.0]]),
        );
        dif.ignored = true;
        let mut skip = field("shininess", FieldType::MFFloat, Value::MFloat(vec![0.2]));
        skip.is_default = true;
        let m = doc.push(node("Material", vec![amb, dif, skip], vec![]));
        let c = doc.push(node(
            "Cylinder",
            vec![field(
                "parts",
                FieldType::SFBitMask,
                Value::BitMask(vec!["SIDES".into(), "TOP".into()]),
            )],
            vec![],
        ));
        let t2 = doc.push(node(
            "Texture2",
            vec![
                field(
                    "image",
                    FieldType::SFImage,
                    Value::Image(Image {
                        width: 2,
                        height: 1,
                        components: 3,
                        pixels: vec![255, 0, 0, 0, 0x80, 0x0f],
                    }),
                ),
                field(
                    "filename",
                    FieldType::SFString,
                    Value::String("a \"b\"".into()),
                ),
                field("wrapS", FieldType::SFEnum, Value::Enum("CLAMP".into())),
            ],
            vec![],
        ));
        doc.roots = vec![m, c, t2];
        let t = text(&doc);
        assert!(t.contains("    ambientColor ~\n"), "{t}");
        assert!(t.contains("    diffuseColor 1 0 0 ~\n"), "{t}");
        assert!(!t.contains("shininess"), "{t}");
        assert!(t.contains("parts ( SIDES | TOP )"), "{t}");
        assert!(
            t.contains("image 2 1 3\n          0xff0000 0x800f\n"),
            "{t}"
        );
        assert!(t.contains(r#"filename "a \"b\"""#), "{t}");
        assert!(t.contains("wrapS CLAMP"), "{t}");
    }

    #[test]
    fn file_children_and_extensions_and_connections() {
        let mut doc = Document::default();
        let inc = doc.push(node("Cube", vec![], vec![]));
        let file = doc.push(node(
            "File",
            vec![field(
                "name",
                FieldType::SFString,
                Value::String("a.iv".into()),
            )],
            vec![inc],
        ));
        let mut ext = node(
            "MyNode",
            vec![field("radius", FieldType::SFFloat, Value::Float(2.0))],
            vec![],
        );
        ext.extension = Some(Box::new(Extension {
            declarations: vec![(FieldType::SFFloat, "radius".into())],
            is_engine: false,
            outputs: vec![],
        }));
        let ext = doc.push(ext);
        let mut tr = field("translation", FieldType::SFVec3f, Value::Vec3([0.0; 3]));
        tr.connection = Some(Box::new(Connection {
            source: file,
            output: "name".into(),
        }));
        let t = doc.push(node("Transform", vec![tr], vec![]));
        doc.roots = vec![file, ext, t];
        let s = text(&doc);
        assert!(!s.contains("Cube"), "{s}");
        assert!(s.contains("DEF +0 File {\n    name \"a.iv\"\n}"), "{s}");
        assert!(
            s.contains("MyNode {\n    fields [ SFFloat radius ]\n    radius 2\n}"),
            "{s}"
        );
        assert!(s.contains("translation 0 0 0 = USE +0.name"), "{s}");
    }

    #[test]
    fn mfnode_and_sfnode_values() {
        let mut doc = Document::default();
        let vp = doc.push(node("VertexProperty", vec![], vec![]));
        let ifs = doc.push(node(
            "IndexedFaceSet",
            vec![field(
                "vertexProperty",
                FieldType::SFNode,
                Value::Node(Some(vp)),
            )],
            vec![],
        ));
        doc.roots = vec![ifs];
        let s = text(&doc);
        assert!(
            s.contains("IndexedFaceSet {\n    vertexProperty VertexProperty {\n    }\n}"),
            "{s}"
        );
    }

    mod round_trip {
        use super::*;
        use proptest::prelude::*;

        fn finite() -> impl Strategy<Value = f32> {
            any::<f32>().prop_filter("finite", |x| x.is_finite())
        }

        /// Bytes that survive quoting: a backslash before a `"`, and a `"` before a line feed,
        /// cannot be written (§2.2 has no escape for a backslash, and Coin's end-of-line rule
        /// ends a string at `\"` and a line feed), so those strings are left out. A backslash
        /// at the end is written Coin's way and kept in.
        fn string() -> impl Strategy<Value = Vec<u8>> {
            proptest::collection::vec(
                prop_oneof![8 => any::<u8>(), 1 => Just(b'\\'), 1 => Just(b'"'), 1 => Just(b'\n')],
                0..40,
            )
            .prop_filter(
                "no backslash before a quote, no quote before a line feed",
                |b| !b.windows(2).any(|w| w == b"\\\"" || w == b"\"\n"),
            )
        }

        proptest! {
            #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

            /// Any finite floats, ints and strings read back exactly as written.
            #[test]
            fn values_read_back_exactly(
                points in proptest::collection::vec([finite(), finite(), finite()], 0..6),
                index in proptest::collection::vec(any::<i32>(), 0..12),
                width in finite(),
                text in string(),
                rgba in proptest::collection::vec(any::<u32>(), 0..4),
            ) {
                let mut doc = Document::default();
                let c = doc.push(node("Coordinate3", vec![field("point", FieldType::MFVec3f, Value::MVec3(points))], vec![]));
                let f = doc.push(node("IndexedFaceSet", vec![field("coordIndex", FieldType::MFInt32, Value::MInt32(index))], vec![]));
                let cube = doc.push(node("Cube", vec![field("width", FieldType::SFFloat, Value::Float(width))], vec![]));
                let info = doc.push(node("Info", vec![field("string", FieldType::SFString, Value::String(IvString(text)))], vec![]));
                let vp = doc.push(node("VertexProperty", vec![field("orderedRGBA", FieldType::MFUInt32, Value::MUInt32(rgba))], vec![]));
                doc.roots = vec![c, f, cube, info, vp];
                let text = write_ascii(&doc);
                let again = crate::parse(&text, &Default::default())
                    .map_err(|e| TestCaseError::fail(e.report()))?;
                prop_assert_eq!(&again, &doc, "{}", String::from_utf8_lossy(&text));
            }
        }
    }
}
