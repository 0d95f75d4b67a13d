//! `ivray info`: what a scene file holds.
//!
//! Counts are over the whole document as read, `File` includes included: every node once
//! (however often it is used), DEF = nodes that carry a DEF name, USE = references to a node
//! beyond its first, shapes = nodes whose class derives from `Shape`.

use crate::common::{self, Failure, ReadArgs};
use ivray::inventor::{self, Document, Encoding, Format, NodeId, Value};
use std::collections::HashMap;
use std::path::PathBuf;

/// Arguments of `ivray info`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scene file; `-` reads stdin.
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Node statistics of a document.
#[derive(Debug, Default, PartialEq)]
pub struct Stats {
    /// Distinct nodes reachable from the top level.
    pub nodes: usize,
    /// Reachable nodes with a DEF name.
    pub defs: usize,
    /// References to reachable nodes beyond the first one of each.
    pub uses: usize,
    /// Reachable nodes of a class derived from `Shape`.
    pub shapes: usize,
    /// Distinct nodes by class, most frequent first (ties by name).
    pub classes: Vec<(String, usize)>,
}

/// Counts the nodes reachable from `doc.roots` through children (of `File` nodes too), node
/// values of fields and connection sources. Iterative, so any depth is fine.
pub fn stats(doc: &Document) -> Stats {
    let mut refs = vec![0usize; doc.nodes.len()];
    let mut stack: Vec<NodeId> = doc.roots.clone();
    let mut stats = Stats::default();
    let mut by_class: HashMap<&str, usize> = HashMap::new();
    while let Some(id) = stack.pop() {
        let Some(node) = doc.nodes.get(id.index()) else {
            continue;
        };
        refs[id.index()] += 1;
        if refs[id.index()] > 1 {
            stats.uses += 1;
            continue;
        }
        stats.nodes += 1;
        stats.defs += usize::from(node.def_name.is_some());
        let is_shape = inventor::schema::class(&node.class).is_some_and(|c| c.is_a("Shape"));
        stats.shapes += usize::from(is_shape);
        *by_class.entry(node.class.as_str()).or_default() += 1;
        for f in &node.fields {
            match &f.value {
                Value::Node(Some(n)) => stack.push(*n),
                Value::MNode(ns) => stack.extend(ns.iter().flatten()),
                _ => {}
            }
            if let Some(c) = &f.connection {
                stack.push(c.source);
            }
        }
        stack.extend(&node.children);
    }
    let mut classes: Vec<(String, usize)> = by_class
        .into_iter()
        .map(|(c, n)| (c.to_string(), n))
        .collect();
    classes.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    stats.classes = classes;
    stats
}

/// Runs `ivray info`.
///
/// # Errors
/// A [`Failure`] when the scene cannot be read.
pub fn run(args: &Args) -> Result<(), Failure> {
    let loaded = common::load(&args.file, &args.read)?;
    let doc = &loaded.doc;
    let s = stats(doc);
    let source = doc.sources.first();
    let header = doc.header();
    let header_text = header.map_or("", |h| h.text.as_str());
    let encoding = match header.map(|h| h.encoding) {
        Some(Encoding::Binary) => "binary",
        _ => "ascii",
    };
    let format = match header.map(|h| h.format) {
        Some(Format::Vrml1) => "vrml1",
        _ => "inventor",
    };
    let version = header.map_or(String::new(), |h| {
        format!("{}.{}", h.version / 10, h.version % 10)
    });
    let gzipped = header.is_some_and(|h| h.gzipped);
    let decoded = source.map_or(0, |s| s.size);
    let includes: Vec<String> = doc
        .sources
        .iter()
        .skip(1)
        .map(|s| {
            s.path
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
        })
        .collect();
    let file = args.file.display().to_string();
    if args.json {
        let json = serde_json::json!({
            "file": file,
            "header": header_text,
            "format": format,
            "encoding": encoding,
            "version": version,
            "gzipped": gzipped,
            "size_bytes": loaded.input_size,
            "decoded_bytes": decoded,
            "nodes": s.nodes,
            "defs": s.defs,
            "uses": s.uses,
            "shapes": s.shapes,
            "includes": includes.len(),
            "include_files": includes,
            "classes": s.classes.iter()
                .map(|(c, n)| serde_json::json!({ "class": c, "count": n }))
                .collect::<Vec<_>>(),
            "warnings": doc.warnings.iter()
                .map(|w| serde_json::json!({ "location": w.location, "message": w.message }))
                .collect::<Vec<_>>(),
        });
        println!("{json:#}");
        return Ok(());
    }
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("{k:<10} {v}\n"));
    line("file:", file);
    line("header:", header_text.to_string());
    line(
        "encoding:",
        format!("{encoding}, version {version}, {format}"),
    );
    line("gzipped:", if gzipped { "yes" } else { "no" }.to_string());
    line(
        "size:",
        format!("{} bytes ({decoded} decoded)", loaded.input_size),
    );
    line("nodes:", s.nodes.to_string());
    line("DEF:", s.defs.to_string());
    line("USE:", format!("{} (references beyond the first)", s.uses));
    line("shapes:", s.shapes.to_string());
    line("includes:", includes.len().to_string());
    for inc in &includes {
        line("", inc.clone());
    }
    line("warnings:", doc.warnings.len().to_string());
    for w in &doc.warnings {
        line("", format!("{}: {}", w.location, w.message));
    }
    out.push_str("classes:\n");
    let width = s.classes.iter().map(|(c, _)| c.len()).max().unwrap_or(0);
    for (class, n) in &s.classes {
        out.push_str(&format!("    {class:<width$} {n:>6}\n"));
    }
    print!("{out}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use inventor::{Field, FieldType, Node, Span};

    fn node(class: &str, children: Vec<NodeId>) -> Node {
        Node {
            class: class.into(),
            def_name: None,
            fields: vec![],
            children,
            extension: None,
            span: Span::default(),
        }
    }

    #[test]
    fn counts_shared_nodes_once() {
        let mut doc = Document::default();
        let mut cube = node("Cube", vec![]);
        cube.def_name = Some("C".into());
        let cube = doc.push(cube);
        let vp = doc.push(node("VertexProperty", vec![]));
        let mut ifs = node("IndexedFaceSet", vec![]);
        ifs.fields.push(Field {
            name: "vertexProperty".into(),
            ty: FieldType::SFNode,
            value: Value::Node(Some(vp)),
            ignored: false,
            is_default: false,
            connection: None,
            span: Span::default(),
        });
        let ifs = doc.push(ifs);
        let sep = doc.push(node("Separator", vec![cube, ifs, cube, cube]));
        doc.roots.push(sep);
        let s = stats(&doc);
        assert_eq!((s.nodes, s.defs, s.uses, s.shapes), (4, 1, 2, 2));
        assert_eq!(s.classes[0].1, 1);
        assert_eq!(s.classes[0].0, "Cube");
    }
}
