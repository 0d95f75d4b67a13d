//! Binary reader (spec §3). To be written: see issue 2.

use crate::document::{Document, NodeId};
use crate::error::ParseError;
use crate::read::{Context, SourceInfo};

pub(crate) fn read(
    doc: &mut Document,
    bytes: &[u8],
    body: usize,
    src: &SourceInfo,
    ctx: &mut Context,
) -> Result<Vec<NodeId>, ParseError> {
    let _ = (doc, bytes, body, src, ctx);
    todo!("issue 2: binary reader")
}
