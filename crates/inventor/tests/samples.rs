//! Tests on SGI's 100 sample files (Debian `inventor-data`), with SGI `ivcat` (Debian
//! `inventor-clients`) as the oracle (spec §3.12).
//!
//! These tests need both packages. When either is missing they fail loudly: a test that
//! silently passes without its data would prove nothing. CI installs them (`.ci/run`).

use inventor::{Document, NodeId, ReadOptions, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

const MODELS: &str = "/usr/share/inventor/data/models";

/// The sample folder, or a panic that says what to install.
fn models() -> PathBuf {
    let dir = std::env::var_os("IVRAY_MODELS").map_or_else(|| PathBuf::from(MODELS), PathBuf::from);
    if !dir.join("chess/chessboard.iv").is_file() {
        panic!(
            "\n\n*** SGI sample models not found at {} ***\n\
             Install them with: sudo apt-get install -y inventor-data inventor-clients\n\
             (or point IVRAY_MODELS at a copy of the models folder)\n\n",
            dir.display()
        );
    }
    dir
}

/// The `ivcat` program, or a panic that says what to install.
fn ivcat() -> &'static str {
    let found = Command::new("ivcat")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.code().is_some());
    if !found {
        panic!(
            "\n\n*** SGI `ivcat` not found on PATH ***\n\
             Install it with: sudo apt-get install -y inventor-clients inventor-data\n\n"
        );
    }
    "ivcat"
}

/// Every sample file: the 97 `.iv` and 3 `.env` files, paths relative to the models folder,
/// sorted.
fn samples(root: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, rel: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<_> = std::fs::read_dir(root.join(rel))
            .expect("models folder is readable")
            .map(|e| e.expect("directory entry").path())
            .collect();
        entries.sort();
        for p in entries {
            let name = p.file_name().expect("entry has a name").to_owned();
            let rel = rel.join(&name);
            if p.is_dir() {
                walk(root, &rel, out);
            } else if matches!(p.extension().and_then(|e| e.to_str()), Some("iv" | "env")) {
                out.push(rel);
            }
        }
    }
    let mut out = Vec::new();
    walk(root, Path::new(""), &mut out);
    let iv = out
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "iv"))
        .count();
    assert_eq!(
        (iv, out.len() - iv),
        (97, 3),
        "expected 97 .iv and 3 .env samples in {}",
        root.display()
    );
    out
}

/// Read options for a sample: chesschairs' absolute IRIX include resolves, through the
/// fallback, to `../chess/chessboard.iv`, outside its own folder.
fn options(rel: &Path) -> ReadOptions {
    ReadOptions {
        allow_outside_includes: rel == Path::new("scenes/chesschairs.iv"),
        ..ReadOptions::default()
    }
}

/// Runs `f` on every item on a few threads (the work is mostly waiting for `ivcat`), and
/// returns the results in item order.
fn par_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    let threads = std::thread::available_parallelism()
        .map_or(4, |n| n.get())
        .max(4);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = f(item);
                results.lock().expect("no thread panicked holding the lock")[i] = Some(r);
            });
        }
    });
    results
        .into_inner()
        .expect("no thread panicked holding the lock")
        .into_iter()
        .map(|r| r.expect("every item was processed"))
        .collect()
}

fn fail_if_any(what: &str, failures: Vec<String>) {
    if !failures.is_empty() {
        panic!("{what}: {} failed\n{}", failures.len(), failures.join("\n"));
    }
}

#[test]
fn every_sample_reads() {
    let root = models();
    let files = samples(&root);
    let failures: Vec<String> = par_map(&files, |rel| {
        inventor::read_file(&root.join(rel), &options(rel))
            .err()
            .map(|e| format!("{}: {}", rel.display(), e.report()))
    })
    .into_iter()
    .flatten()
    .collect();
    fail_if_any("reading the samples", failures);
}

/// The written fields of `doc` as a reader sees them after `write_ascii`: a field flagged as
/// default and neither ignored nor connected is not written (it says nothing), so it is
/// dropped here too. The binary DEFAULT flag is the only way to get such a field.
fn without_silent_defaults(doc: &Document) -> Document {
    let mut doc = doc.clone();
    for n in &mut doc.nodes {
        n.fields
            .retain(|f| !(f.is_default && !f.ignored && f.connection.is_none()));
    }
    doc
}

/// The first place where two documents differ, for the failure message.
fn first_difference(a: &Document, b: &Document) -> String {
    if a.roots != b.roots {
        return format!("roots {:?} vs {:?}", a.roots, b.roots);
    }
    if a.nodes.len() != b.nodes.len() {
        return format!("{} nodes vs {} nodes", a.nodes.len(), b.nodes.len());
    }
    for (i, (x, y)) in a.nodes.iter().zip(&b.nodes).enumerate() {
        if x != y {
            let show = |n: &inventor::Node| {
                let s = format!("{n:?}");
                s.chars().take(600).collect::<String>()
            };
            return format!("node {i}:\n    {}\n vs {}", show(x), show(y));
        }
    }
    "no difference".into()
}

#[test]
fn write_then_read_gives_the_same_document() {
    let root = models();
    let files = samples(&root);
    let failures: Vec<String> = par_map(&files, |rel| {
        let path = root.join(rel);
        let opts = options(rel);
        let doc = match inventor::read_file(&path, &opts) {
            Ok(d) => d,
            Err(e) => return Some(format!("{}: read: {}", rel.display(), e.report())),
        };
        let text = inventor::write_ascii(&doc);
        // Parsed as if it were the original file, so that includes resolve the same way.
        match inventor::parse_named(&text, Some(&path), &opts) {
            Err(e) => Some(format!("{}: re-read: {}", rel.display(), e.report())),
            Ok(again) => {
                let expected = without_silent_defaults(&doc);
                (again != expected)
                    .then(|| format!("{}: {}", rel.display(), first_difference(&expected, &again)))
            }
        }
    })
    .into_iter()
    .flatten()
    .collect();
    fail_if_any("read(write(doc)) == doc", failures);
}

/// Copies the folder `from` to `to`, recursively.
fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create the scratch folder");
    for e in std::fs::read_dir(from).expect("read the models folder") {
        let e = e.expect("directory entry");
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_tree(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).expect("copy a sample");
        }
    }
}

/// A scratch copy of the models folder whose chesschairs include SGI can follow: the 23-byte
/// absolute IRIX prefix `/usr/share/data/models/` is replaced by a 23-byte path to a symlink
/// to the copy (spec Appendix B; same length, so the binary string's length word stays right).
struct Scratch {
    root: PathBuf,
    link: PathBuf,
}

impl Scratch {
    fn new(models: &Path) -> Scratch {
        let pid = std::process::id();
        let root = std::env::temp_dir().join(format!("ivray-samples-{pid}"));
        let _ = std::fs::remove_dir_all(&root);
        copy_tree(models, &root);
        // "/tmp/ivm" + 14 digits + "/" = 23 bytes.
        let link = PathBuf::from(format!("/tmp/ivm{:014}", pid));
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(&root, &link).expect("symlink in /tmp");
        let prefix = format!("{}/", link.display());
        const IRIX: &[u8] = b"/usr/share/data/models/";
        assert_eq!(
            prefix.len(),
            IRIX.len(),
            "the replacement must keep the length"
        );
        let chairs = root.join("scenes/chesschairs.iv");
        let mut bytes = std::fs::read(&chairs).expect("read chesschairs");
        let at = bytes
            .windows(IRIX.len())
            .position(|w| w == IRIX)
            .expect("chesschairs names /usr/share/data/models/");
        bytes[at..at + IRIX.len()].copy_from_slice(prefix.as_bytes());
        std::fs::write(&chairs, bytes).expect("write the patched chesschairs");
        Scratch { root, link }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.link);
            let _ = std::fs::remove_dir_all(&self.root);
        }
    }
}

/// `ivcat FILE` run in FILE's folder (so relative includes resolve): its stdout, or why not.
fn run_ivcat(dir: &Path, name: &str) -> Result<Vec<u8>, String> {
    let out = Command::new(ivcat())
        .arg(name)
        .current_dir(dir)
        .output()
        .map_err(|e| format!("cannot run ivcat: {e}"))?;
    if !out.status.success() || out.stdout.is_empty() {
        return Err(format!(
            "ivcat {name} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(out.stdout)
}

/// The first differing line of two texts, for the failure message.
fn first_line_difference(a: &[u8], b: &[u8]) -> String {
    let a = String::from_utf8_lossy(a);
    let b = String::from_utf8_lossy(b);
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            let cut = |s: &str| s.chars().take(160).collect::<String>();
            return format!(
                "line {}: ivcat(original) {:?} vs ivcat(ours) {:?}",
                i + 1,
                cut(x),
                cut(y)
            );
        }
    }
    format!("{} lines vs {} lines", a.lines().count(), b.lines().count())
}

#[test]
fn ivcat_of_our_ascii_equals_ivcat_of_the_original() {
    let models = models();
    ivcat();
    let files = samples(&models);
    let scratch = Scratch::new(&models);
    let failures: Vec<String> = par_map(&files, |rel| {
        let path = scratch.root.join(rel);
        let dir = path
            .parent()
            .expect("a sample is in a folder")
            .to_path_buf();
        let name = rel
            .file_name()
            .expect("a name")
            .to_string_lossy()
            .into_owned();
        // The patched chesschairs names an absolute path outside its folder.
        let opts = ReadOptions {
            allow_outside_includes: true,
            ..ReadOptions::default()
        };
        let doc = match inventor::read_file(&path, &opts) {
            Ok(d) => d,
            Err(e) => return Some(format!("{}: read: {}", rel.display(), e.report())),
        };
        let ours_name = format!("__ivray_out_{name}");
        std::fs::write(dir.join(&ours_name), inventor::write_ascii(&doc)).expect("write our ASCII");
        let expected = match run_ivcat(&dir, &name) {
            Ok(t) => t,
            Err(e) => return Some(format!("{}: original: {e}", rel.display())),
        };
        match run_ivcat(&dir, &ours_name) {
            Err(e) => Some(format!(
                "{}: ours ({}): {e}",
                rel.display(),
                dir.join(&ours_name).display()
            )),
            Ok(got) if got != expected => Some(format!(
                "{}: {} (our ASCII kept at {})",
                rel.display(),
                first_line_difference(&expected, &got),
                dir.join(&ours_name).display()
            )),
            Ok(_) => None,
        }
    })
    .into_iter()
    .flatten()
    .collect();
    fail_if_any("ivcat(write_ascii(read(f))) == ivcat(f)", failures);
}

/// Node, DEF and USE counts as `sample-files.tsv` counts them: over the node records of the
/// file itself as SGI writes it (`ivcat`), which is:
///
/// - nodes: distinct nodes reachable from the top level through children and node-valued
///   fields (a VertexProperty inside `vertexProperty` counts), each once however often it is
///   used. A `File` node counts as one node; the included file's nodes are not counted (ivcat
///   writes only the `File` node, and the table does not follow includes: chessboard has 177
///   nodes, its 6 piece files not included; chesschairs 857, chessboard's not included).
/// - DEFs: those nodes that are written with `DEF`: the ones that carry a DEF name in the file
///   and the ones referenced more than once (a writer must name those). In SGI-written files
///   every shared node already carries a `+n` name, and so does every Rotor, Pendulum, Shuttle
///   and Blinker: SGI always DEFs those, because their internal realTime connection counts as a
///   second reference (windmill's Rotor is `DEF +0` and never used: 3 DEFs, not 2).
/// - USEs: references to a node beyond its first.
#[derive(Debug, PartialEq)]
struct Counts {
    nodes: usize,
    defs: usize,
    uses: usize,
}

fn counts(doc: &Document) -> Counts {
    let mut refs: HashMap<NodeId, usize> = HashMap::new();
    let mut order = Vec::new();
    let mut stack: Vec<NodeId> = doc.roots.iter().rev().copied().collect();
    while let Some(id) = stack.pop() {
        let seen = refs.entry(id).or_default();
        *seen += 1;
        if *seen > 1 {
            continue;
        }
        order.push(id);
        let node = doc.node(id);
        let mut next = Vec::new();
        for f in &node.fields {
            match &f.value {
                Value::Node(Some(n)) => next.push(*n),
                Value::MNode(ns) => next.extend(ns.iter().flatten()),
                _ => {}
            }
            if let Some(c) = &f.connection {
                next.push(c.source);
            }
        }
        if node.class != "File" {
            next.extend(&node.children);
        }
        stack.extend(next.iter().rev());
    }
    let defs = order
        .iter()
        .filter(|id| doc.node(**id).def_name.is_some() || refs[*id] > 1)
        .count();
    Counts {
        nodes: order.len(),
        defs,
        uses: refs.values().map(|r| r - 1).sum(),
    }
}

#[test]
fn counts_agree_with_the_sample_table() {
    let root = models();
    let files = samples(&root);
    let table = include_str!("data/sample-files.tsv");
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().expect("a header row").split('\t').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("column {name} in sample-files.tsv"))
    };
    let (c_file, c_format, c_version, c_size) = (
        col("file"),
        col("format"),
        col("version"),
        col("size_bytes"),
    );
    let (c_nodes, c_defs, c_uses) = (col("nodes"), col("DEFs"), col("USEs"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split('\t').collect()).collect();
    assert_eq!(rows.len(), files.len(), "one table row per sample file");
    let failures: Vec<String> = par_map(&rows, |row| {
        let rel = Path::new(row[c_file]);
        let doc = match inventor::read_file(&root.join(rel), &options(rel)) {
            Ok(d) => d,
            Err(e) => return Some(format!("{}: read: {}", rel.display(), e.report())),
        };
        let number = |c: usize| row[c].parse::<usize>().expect("a count in the table");
        let expected = Counts {
            nodes: number(c_nodes),
            defs: number(c_defs),
            uses: number(c_uses),
        };
        let got = counts(&doc);
        let header = doc.header().expect("a header");
        let format = match header.encoding {
            inventor::Encoding::Ascii => "ascii",
            inventor::Encoding::Binary => "binary",
        };
        let version = format!("{}.{}", header.version / 10, header.version % 10);
        let size = doc.sources[0].size;
        let mut problems = Vec::new();
        if got != expected {
            problems.push(format!("counts {got:?}, table {expected:?}"));
        }
        if format != row[c_format] || version != row[c_version] {
            problems.push(format!(
                "{format} {version}, table {} {}",
                row[c_format], row[c_version]
            ));
        }
        if size != number(c_size) {
            problems.push(format!("size {size}, table {}", row[c_size]));
        }
        (!problems.is_empty()).then(|| format!("{}: {}", rel.display(), problems.join("; ")))
    })
    .into_iter()
    .flatten()
    .collect();
    fail_if_any("counts against sample-files.tsv", failures);
}
