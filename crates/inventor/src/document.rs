//! The scene graph as read from a file: an arena of nodes addressed by [`NodeId`].
//!
//! `USE` does not copy: a node referenced twice appears once in [`Document::nodes`] and its id
//! appears twice among its parents' children (the graph is a DAG). Only fields that were written
//! in the file are stored, in the order written; [`crate::schema`] gives the defaults of the rest.

use crate::name::Name;
use crate::value::{FieldType, Value};

/// Index of a node in [`Document::nodes`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u32);

impl NodeId {
    /// The index into [`Document::nodes`].
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Index of a file in [`Document::sources`] (0 is the file that was read; includes follow).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct SourceId(pub u32);

/// Where something came from: a byte range in one source file.
///
/// Spans are provenance, not content: two spans always compare equal, so that documents read
/// from different encodings or positions compare by what they describe.
#[derive(Clone, Copy, Debug, Default)]
pub struct Span {
    pub source: SourceId,
    pub start: u32,
    pub end: u32,
}

impl PartialEq for Span {
    fn eq(&self, _: &Span) -> bool {
        true
    }
}

impl Span {
    /// A span in `source` from byte `start` to byte `end`.
    pub fn new(source: SourceId, start: usize, end: usize) -> Span {
        Span {
            source,
            start: start.min(u32::MAX as usize) as u32,
            end: end.min(u32::MAX as usize) as u32,
        }
    }
}

/// File encodings a document can be read from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Encoding {
    Ascii,
    Binary,
}

/// Which header the file started with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// `#Inventor V1.0`, `V2.0` or `V2.1`.
    Inventor,
    /// `#VRML V1.0 ascii`, read as Inventor 2.1 (spec §2.10).
    Vrml1,
}

/// The parsed header line of a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    pub format: Format,
    /// 10 for V1.0, 20 for V2.0, 21 for V2.1 (VRML 1.0 reads as 21).
    pub version: u32,
    pub encoding: Encoding,
    /// True when the bytes were gzip-compressed.
    pub gzipped: bool,
    /// The header line as written, without its newline or padding.
    pub text: String,
}

/// One file that contributed nodes: the file read and every `File` include.
#[derive(Clone, Debug)]
pub struct Source {
    /// Path as opened (`None` for bytes that came from memory or stdin).
    pub path: Option<std::path::PathBuf>,
    pub header: Header,
    /// Decoded size in bytes (after gunzip).
    pub size: usize,
}

/// A field connection `field = node.output` (spec §2.8). Parsed and reported, not evaluated.
#[derive(Clone, Debug, PartialEq)]
pub struct Connection {
    /// The node or engine the value comes from.
    pub source: NodeId,
    /// Its field or output name.
    pub output: String,
}

/// A field as written in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// The field name; built-in fields borrow it from the class table.
    pub name: Name,
    pub ty: FieldType,
    /// The value. For an ASCII `field ~` without a value this is the field's default (and
    /// [`Field::is_default`] is set), exactly as the binary format stores it.
    pub value: Value,
    /// The ignore flag `~` (binary flag 0x1): property nodes must not apply this field.
    pub ignored: bool,
    /// The binary DEFAULT flag (0x4), or an ASCII `~` with no value: the value equals the default.
    pub is_default: bool,
    /// Boxed: connections are rare, and a smaller `Field` is cheaper to build and move.
    pub connection: Option<Box<Connection>>,
    pub span: Span,
}

/// Declarations of a node whose class is not built in (`fields [ SFFloat radius, ... ]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Extension {
    /// Declared fields, in order: type and name.
    pub declarations: Vec<(FieldType, String)>,
    /// Declared with `inputs [...]` (an engine) rather than `fields [...]`.
    pub is_engine: bool,
    /// Engine outputs declared with `outputs [...]`.
    pub outputs: Vec<(FieldType, String)>,
}

/// A node: class, optional DEF name, written fields and children.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// Class name without the `So` prefix (`"Separator"`), after any V1.0 upgrade; built-in
    /// classes borrow it from the class table.
    pub class: Name,
    /// The DEF name as written (the full string, `A+0` included).
    pub def_name: Option<String>,
    /// Fields in the order written. A field written twice is kept once, with the last value.
    pub fields: Vec<Field>,
    /// Children of group nodes, the hidden children of extension nodes, and for a `File` node
    /// the top-level nodes of the included file.
    pub children: Vec<NodeId>,
    /// Set for classes that are not built in. Boxed: few nodes have one, and a smaller `Node`
    /// is cheaper to build and move.
    pub extension: Option<Box<Extension>>,
    pub span: Span,
}

impl Node {
    /// The written field called `name`, if any.
    pub fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// The value of the written field called `name`, if any (ignored fields included).
    pub fn value(&self, name: &str) -> Option<&Value> {
        self.field(name).map(|f| &f.value)
    }

    /// The DEF name without its `+n` suffix (spec §2.4); `None` when that leaves nothing.
    pub fn name(&self) -> Option<&str> {
        let full = self.def_name.as_deref()?;
        let base = full.split('+').next().unwrap_or("");
        (!base.is_empty()).then_some(base)
    }
}

/// A problem that did not stop reading (an unknown class skipped, a V1.0 field dropped, ...).
#[derive(Clone, Debug, PartialEq)]
pub struct Warning {
    pub message: String,
    /// Human-readable location, e.g. `scene.iv:12:5` or `scene.iv: byte 0x1a4`.
    pub location: String,
}

/// A whole file, its includes resolved: an arena of nodes and the top-level list.
///
/// The top-level nodes are the children of an implicit Separator (spec §2.3).
#[derive(Clone, Debug, Default)]
pub struct Document {
    pub nodes: Vec<Node>,
    pub roots: Vec<NodeId>,
    /// The file read first, then each include in the order it was met.
    pub sources: Vec<Source>,
    pub warnings: Vec<Warning>,
}

/// Documents are equal when their graphs are: the same nodes in the same order with the same
/// fields and children. Headers, spans, sources and warnings are not compared, so a binary
/// file and its ASCII conversion compare equal.
impl PartialEq for Document {
    fn eq(&self, other: &Document) -> bool {
        self.nodes == other.nodes && self.roots == other.roots
    }
}

impl Document {
    /// The node with id `id`.
    ///
    /// # Panics
    /// If `id` does not belong to this document.
    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id.index()]
    }

    /// The header of the file that was read (not of its includes).
    pub fn header(&self) -> Option<&Header> {
        self.sources.first().map(|s| &s.header)
    }

    /// Adds a node and returns its id.
    pub fn push(&mut self, node: Node) -> NodeId {
        let id = NodeId(self.nodes.len() as u32);
        self.nodes.push(node);
        id
    }
}
