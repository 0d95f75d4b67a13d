//! Writer: Document → canonical ASCII V2.1. To be written: see issue 2.

use crate::document::Document;

/// Writes `doc` as `#Inventor V2.1 ascii` text.
pub fn write_ascii(doc: &Document) -> Vec<u8> {
    let _ = doc;
    todo!("issue 2: writer")
}
