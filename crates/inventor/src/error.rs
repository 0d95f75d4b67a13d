//! The one error type of the reader: what went wrong, in which file, and where.
//!
//! ASCII errors carry line and column (computed from the byte offset when the error is made,
//! which is rare, so the hot path carries only offsets); binary errors carry the byte offset.

use std::fmt;
use std::path::PathBuf;

/// Where in a file an error was found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    /// ASCII text: byte offset, 1-based line and column (column counts bytes).
    Text {
        offset: usize,
        line: usize,
        column: usize,
    },
    /// Binary data: byte offset from the start of the (decompressed) file.
    Binary { offset: usize },
    /// The file as a whole (it could not be opened, or its header is wrong).
    File,
}

/// What went wrong.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The first line is not a known header (spec §2.1).
    BadHeader { found: String },
    /// A token or value other than the one the grammar allows here.
    Expected { expected: String, found: String },
    /// Binary data ends before a value: `needed` bytes at this offset, `available` left.
    Truncated { needed: usize, available: usize },
    /// A declared count that the rest of the file cannot hold, or above a limit.
    CountTooLarge { what: String, count: i64, max: u64 },
    /// Nodes nested deeper than [`crate::ReadOptions::max_depth`].
    TooDeep { limit: usize },
    /// A class that is neither built in nor declared with `fields [...]` (binary cannot skip it).
    UnknownClass { class: String },
    /// A field name that the class does not have.
    UnknownField { class: String, field: String },
    /// An enum or bitmask name that the field does not have.
    UnknownEnum {
        field: String,
        value: String,
        expected: Vec<String>,
    },
    /// `USE name` with no earlier `DEF name` in this file.
    UndefinedName { name: String },
    /// `USE name` inside the node that `DEF name` is still reading: a cycle.
    SelfUse { name: String },
    /// A number that is malformed, out of range for its type, or not finite.
    BadNumber { text: String, expected: String },
    /// A `File` include that cannot be read (not found, or outside the scene's folder).
    Include { name: String, reason: String },
    /// A `File` include that includes itself, directly or not: the chain of files.
    IncludeCycle { chain: Vec<PathBuf> },
    /// A feature of the format this reader does not handle (engines in binary, V1.0 binary...).
    Unsupported { what: String },
    /// The file cannot be read or decompressed.
    Io { message: String },
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ErrorKind::BadHeader { found } => write!(
                f,
                "not an Inventor or VRML 1.0 file: expected a header such as `#Inventor V2.1 ascii`, found `{found}`"
            ),
            ErrorKind::Expected { expected, found } => write!(f, "expected {expected}, found {found}"),
            ErrorKind::Truncated { needed, available } => write!(
                f,
                "file ends too early: expected {needed} more bytes, found {available}"
            ),
            ErrorKind::CountTooLarge { what, count, max } => {
                write!(f, "{what} {count} is larger than the file can hold (at most {max})")
            }
            ErrorKind::TooDeep { limit } => {
                write!(f, "nodes are nested more than {limit} deep")
            }
            ErrorKind::UnknownClass { class } => write!(
                f,
                "unknown node class `{class}` (not built in and declares no `fields [...]`)"
            ),
            ErrorKind::UnknownField { class, field } => {
                write!(f, "`{class}` has no field `{field}`")
            }
            ErrorKind::UnknownEnum { field, value, expected } => write!(
                f,
                "`{value}` is not a value of field `{field}`: expected one of {}",
                expected.join(", ")
            ),
            ErrorKind::UndefinedName { name } => {
                write!(f, "`USE {name}`: no node was defined with `DEF {name}` before it")
            }
            ErrorKind::SelfUse { name } => {
                write!(f, "`USE {name}` inside the node `DEF {name}` itself: a node cannot contain itself")
            }
            ErrorKind::BadNumber { text, expected } => write!(f, "expected {expected}, found `{text}`"),
            ErrorKind::Include { name, reason } => write!(f, "cannot include `{name}`: {reason}"),
            ErrorKind::IncludeCycle { chain } => {
                let names: Vec<String> = chain.iter().map(|p| p.display().to_string()).collect();
                write!(f, "include cycle: {}", names.join(" -> "))
            }
            ErrorKind::Unsupported { what } => write!(f, "not supported: {what}"),
            ErrorKind::Io { message } => write!(f, "{message}"),
        }
    }
}

/// A file that cannot be read, with the place and the reason.
#[derive(Clone, Debug, PartialEq)]
pub struct ParseError {
    /// The file the error is in (an include, when it is in one); `None` for in-memory input.
    pub path: Option<PathBuf>,
    pub location: Location,
    pub kind: ErrorKind,
    /// The text of the offending line (ASCII errors only), for display under the message.
    pub line_text: Option<String>,
    /// Files that included [`ParseError::path`], outermost first.
    pub included_from: Vec<PathBuf>,
}

impl ParseError {
    /// An error at byte `offset` of ASCII text `src`.
    pub fn text(src: &[u8], offset: usize, kind: ErrorKind) -> ParseError {
        let offset = offset.min(src.len());
        let line_start = src[..offset]
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        let line = 1 + src[..offset].iter().filter(|&&b| b == b'\n').count();
        let line_end = src[offset..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(src.len(), |p| offset + p);
        let text = String::from_utf8_lossy(&src[line_start..line_end]);
        ParseError {
            path: None,
            location: Location::Text {
                offset,
                line,
                column: offset - line_start + 1,
            },
            kind,
            line_text: Some(text.trim_end_matches('\r').chars().take(200).collect()),
            included_from: Vec::new(),
        }
    }

    /// An error at byte `offset` of binary data.
    pub fn binary(offset: usize, kind: ErrorKind) -> ParseError {
        ParseError {
            path: None,
            location: Location::Binary { offset },
            kind,
            line_text: None,
            included_from: Vec::new(),
        }
    }

    /// An error about a file as a whole.
    pub fn file(kind: ErrorKind) -> ParseError {
        ParseError {
            path: None,
            location: Location::File,
            kind,
            line_text: None,
            included_from: Vec::new(),
        }
    }

    /// The message with its location, and for ASCII the offending line with a caret under the
    /// column, as the command line shows it.
    pub fn report(&self) -> String {
        let mut s = self.to_string();
        if let (Some(text), Location::Text { column, .. }) = (&self.line_text, &self.location) {
            let caret_at: usize = text
                .char_indices()
                .take_while(|(i, _)| *i < column - 1)
                .map(|(_, c)| if c == '\t' { 1 } else { c.len_utf8().min(1) })
                .sum();
            let indent: String = text
                .chars()
                .take(caret_at)
                .map(|c| if c == '\t' { '\t' } else { ' ' })
                .collect();
            s.push_str(&format!("\n    {text}\n    {indent}^"));
        }
        s
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = self
            .path
            .as_ref()
            .map_or_else(|| "<input>".to_string(), |p| p.display().to_string());
        match &self.location {
            Location::Text { line, column, .. } => {
                write!(f, "{name}:{line}:{column}: {}", self.kind)?
            }
            Location::Binary { offset } => {
                write!(f, "{name}: byte {offset} (0x{offset:x}): {}", self.kind)?
            }
            Location::File => write!(f, "{name}: {}", self.kind)?,
        }
        for p in self.included_from.iter().rev() {
            write!(f, "\n  included from {}", p.display())?;
        }
        Ok(())
    }
}

impl std::error::Error for ParseError {}
