//! ASCII reader (spec §2). To be written: see issue 2.

use crate::document::{Document, NodeId};
use crate::error::ParseError;
use crate::read::{Context, SourceInfo};
use crate::value::{FieldType, Value};

/// Parses the ASCII text of one field value of type `ty` (used for the schema's defaults).
///
/// # Errors
/// A [`ParseError`] when `text` is not a value of that type.
pub fn parse_value_text(
    ty: FieldType,
    text: &str,
    enums: &[(String, i32)],
) -> Result<Value, ParseError> {
    let _ = (ty, text, enums);
    todo!("issue 2: ASCII field values")
}

pub(crate) fn read(
    doc: &mut Document,
    bytes: &[u8],
    body: usize,
    src: &SourceInfo,
    ctx: &mut Context,
) -> Result<Vec<NodeId>, ParseError> {
    let _ = (doc, bytes, body, src, ctx);
    todo!("issue 2: ASCII reader")
}
