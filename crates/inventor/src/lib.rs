//! Reader and writer for Open Inventor scene files.
//!
//! Reads `#Inventor V1.0/V2.0/V2.1 ascii`, `#Inventor V2.0/V2.1 binary` and `#VRML V1.0 ascii`,
//! gzip-compressed or not, into one [`Document`]: nodes with typed fields, children, DEF names,
//! and `USE` as shared references. [`write_ascii`] writes a document back as canonical ASCII 2.1.
//!
//! Files written by SGI Inventor 2.1 and by Coin 4.0 are both read: the class table
//! ([`schema`]) is SGI's with Coin's classes, fields, field types and enum names added, and the
//! readers take Coin's few syntax extensions (a string ending at `\"` before a line feed, an
//! integer for an enum an extension node declares).
//!
//! ```
//! let doc = inventor::parse(b"#Inventor V2.1 ascii\nSeparator { Cube { width 3 } }", &Default::default()).unwrap();
//! let cube = doc.node(doc.node(doc.roots[0]).children[0]);
//! assert_eq!(cube.class, "Cube");
//! assert_eq!(cube.value("width"), Some(&inventor::Value::Float(3.0)));
//! ```
//!
//! The format is described in the project's reference specification (`shared/spec/inventor.md`);
//! section numbers in comments (§3.5) point into it.

pub mod ascii;
pub mod binary;
mod document;
mod error;
mod name;
mod read;
pub mod schema;
mod value;
mod write;

pub use document::{
    Connection, Document, Encoding, Extension, Field, Format, Header, Node, NodeId, Source,
    SourceId, Span, Warning,
};
pub use error::{ErrorKind, Location, ParseError};
pub use name::Name;
pub use read::{parse, parse_named, read_file, ReadOptions};
pub use value::{FieldType, Image, Image3, IvString, Value, IDENTITY};
pub use write::write_ascii;
