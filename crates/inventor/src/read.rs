//! Entry points: header detection, gzip, dispatch to the ASCII or binary reader, and `File`
//! includes (spec §4.2.6), which both readers call back into.

use crate::document::{Document, Encoding, Format, Header, NodeId, Source, SourceId};
use crate::error::{ErrorKind, ParseError};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Options for reading a scene.
#[derive(Clone, Debug)]
pub struct ReadOptions {
    /// Read `File` includes (default true). When false, `File` nodes keep no children.
    pub resolve_includes: bool,
    /// Allow `File` includes that resolve outside the folder of the file first read (default
    /// false: such an include is an error that says how to allow it).
    pub allow_outside_includes: bool,
    /// Extra folders searched for `File` includes after the including file's folder.
    pub search_paths: Vec<PathBuf>,
    /// Deepest nesting of nodes accepted (default 256); deeper input is an error, never a stack
    /// overflow.
    pub max_depth: usize,
    /// Largest decompressed size of a gzip file, in bytes (default 1 GiB).
    pub max_decompressed: u64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            resolve_includes: true,
            allow_outside_includes: false,
            search_paths: Vec::new(),
            max_depth: 256,
            max_decompressed: 1 << 30,
        }
    }
}

/// Reads the scene file at `path`, its includes resolved.
///
/// # Errors
/// A [`ParseError`] naming the file and the place when the file cannot be opened or is not a
/// valid scene.
pub fn read_file(path: &Path, opts: &ReadOptions) -> Result<Document, ParseError> {
    let bytes = std::fs::read(path).map_err(|e| {
        let mut err = ParseError::file(ErrorKind::Io {
            message: format!("cannot read the file: {e}"),
        });
        err.path = Some(path.to_path_buf());
        err
    })?;
    parse_named(&bytes, Some(path), opts)
}

/// Parses a scene held in memory. `File` includes resolve against the current directory.
///
/// # Errors
/// A [`ParseError`] when the bytes are not a valid scene.
pub fn parse(bytes: &[u8], opts: &ReadOptions) -> Result<Document, ParseError> {
    parse_named(bytes, None, opts)
}

/// Parses a scene held in memory that came from `path` (used in messages and to resolve
/// `File` includes).
///
/// # Errors
/// A [`ParseError`] when the bytes are not a valid scene.
pub fn parse_named(
    bytes: &[u8],
    path: Option<&Path>,
    opts: &ReadOptions,
) -> Result<Document, ParseError> {
    let mut ctx = Context {
        opts,
        depth: 0,
        top: path,
        chain: Vec::new(),
        root_dir: None,
        cache: HashMap::new(),
        include_count: 0,
        dirs: HashMap::new(),
    };
    let mut doc = Document::default();
    let roots = read_source(&mut doc, bytes, path, &mut ctx)?;
    doc.roots = roots;
    // The binary reader reserves the arena from the file size; give back what was not used
    // (shrinking an allocation in place copies nothing).
    doc.nodes.shrink_to_fit();
    Ok(doc)
}

/// State shared by the readers across one top-level read and its includes.
pub(crate) struct Context<'o> {
    pub opts: &'o ReadOptions,
    /// Current node nesting depth, includes counted.
    pub depth: usize,
    /// The file read first (`None` for bytes from memory).
    top: Option<&'o Path>,
    /// Canonical paths of the files being read, outermost first (for cycle detection).
    chain: Vec<PathBuf>,
    /// The folder includes must stay inside unless allowed, canonical. Like `top`'s entry in
    /// `chain`, it is resolved when the first include is met: a scene without includes then
    /// costs no path system calls beyond reading the file.
    root_dir: Option<PathBuf>,
    /// Includes already read, by canonical path: a file included twice is read once and its
    /// nodes are shared, so include fan-out cannot blow up.
    cache: HashMap<PathBuf, Vec<NodeId>>,
    include_count: usize,
    /// Folders canonicalised so far, by the path they were reached by: resolving every
    /// component's symlinks costs a system call per component, and a scene's includes are
    /// mostly in a few folders.
    dirs: HashMap<PathBuf, PathBuf>,
}

impl Context<'_> {
    /// Enters one level of node nesting.
    ///
    /// # Errors
    /// [`ErrorKind::TooDeep`] past [`ReadOptions::max_depth`]; the caller adds the location.
    pub fn enter(&mut self) -> Result<(), ErrorKind> {
        if self.depth >= self.opts.max_depth {
            return Err(ErrorKind::TooDeep {
                limit: self.opts.max_depth,
            });
        }
        self.depth += 1;
        Ok(())
    }

    /// Leaves one level of node nesting.
    pub fn leave(&mut self) {
        self.depth = self.depth.saturating_sub(1);
    }

    /// The canonical folder includes must stay inside; on first use, also puts the file read
    /// first at the head of the include chain.
    fn root_dir(&mut self) -> PathBuf {
        if let Some(d) = &self.root_dir {
            return d.clone();
        }
        let dir = self
            .top
            .and_then(Path::parent)
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let root = self.canonical_dir(dir).unwrap_or_else(|| dir.to_path_buf());
        if let Some(top) = self.top {
            let canonical = self.canonical(top, false);
            self.chain.insert(0, canonical);
        }
        self.root_dir = Some(root.clone());
        root
    }

    /// The folder `dir` canonicalised (symlinks resolved), cached for this read; `None` when
    /// it does not exist.
    fn canonical_dir(&mut self, dir: &Path) -> Option<PathBuf> {
        if let Some(d) = self.dirs.get(dir) {
            return Some(d.clone());
        }
        let d = dir.canonicalize().ok()?;
        self.dirs.insert(dir.to_path_buf(), d.clone());
        Some(d)
    }

    /// `path` as [`Path::canonicalize`] gives it (the path itself where that fails), with
    /// fewer system calls: a file that is not a symlink is its canonical folder plus its name.
    /// `plain`: the caller knows already that `path` is a regular file, not a symlink.
    fn canonical(&mut self, path: &Path, plain: bool) -> PathBuf {
        let direct = || path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        let (Some(parent), Some(name)) = (path.parent(), path.file_name()) else {
            return direct();
        };
        if !plain
            && !path
                .symlink_metadata()
                .is_ok_and(|m| m.file_type().is_file())
        {
            return direct();
        }
        let parent = if parent.as_os_str().is_empty() {
            Path::new(".")
        } else {
            parent
        };
        match self.canonical_dir(parent) {
            Some(dir) => dir.join(name),
            None => direct(),
        }
    }
}

/// Decompresses gzip input (detected by its magic bytes), bounded by `max` bytes.
fn gunzip(bytes: &[u8], max: u64) -> Result<Vec<u8>, ParseError> {
    let mut out = Vec::new();
    let mut dec = flate2::read::MultiGzDecoder::new(bytes).take(max + 1);
    dec.read_to_end(&mut out).map_err(|e| {
        ParseError::file(ErrorKind::Io {
            message: format!("invalid gzip data: {e}"),
        })
    })?;
    if out.len() as u64 > max {
        return Err(ParseError::file(ErrorKind::CountTooLarge {
            what: "decompressed size".into(),
            count: out.len() as i64,
            max,
        }));
    }
    Ok(out)
}

/// Recognises the header line (spec §2.1, §3.2): an exact or prefix match of a known header.
/// Returns the header and the offset where the body starts.
pub(crate) fn parse_header(bytes: &[u8]) -> Result<(Header, usize), ParseError> {
    let line_end = bytes.iter().take(1024).position(|&b| b == b'\n');
    let line = &bytes[..line_end.unwrap_or(bytes.len().min(1024))];
    let text = String::from_utf8_lossy(line).trim_end().to_string();
    const KNOWN: &[(&str, Format, u32, Encoding)] = &[
        (
            "#Inventor V2.1 ascii",
            Format::Inventor,
            21,
            Encoding::Ascii,
        ),
        (
            "#Inventor V2.1 binary",
            Format::Inventor,
            21,
            Encoding::Binary,
        ),
        (
            "#Inventor V2.0 ascii",
            Format::Inventor,
            20,
            Encoding::Ascii,
        ),
        (
            "#Inventor V2.0 binary",
            Format::Inventor,
            20,
            Encoding::Binary,
        ),
        (
            "#Inventor V1.0 ascii",
            Format::Inventor,
            10,
            Encoding::Ascii,
        ),
        (
            "#Inventor V1.0 binary",
            Format::Inventor,
            10,
            Encoding::Binary,
        ),
        ("#VRML V1.0 ascii", Format::Vrml1, 21, Encoding::Ascii),
    ];
    for &(h, format, version, encoding) in KNOWN {
        if line.starts_with(h.as_bytes()) {
            let body = line_end.map_or(bytes.len(), |e| e + 1);
            let header = Header {
                format,
                version,
                encoding,
                gzipped: false,
                text: h.to_string(),
            };
            return Ok((header, body));
        }
    }
    let shown: String = text.chars().take(60).collect();
    Err(ParseError::file(ErrorKind::BadHeader { found: shown }))
}

/// Reads one file's bytes into `doc` and returns its top-level nodes.
pub(crate) fn read_source(
    doc: &mut Document,
    bytes: &[u8],
    path: Option<&Path>,
    ctx: &mut Context,
) -> Result<Vec<NodeId>, ParseError> {
    let with_path = |mut e: ParseError| {
        if e.path.is_none() {
            e.path = path.map(Path::to_path_buf);
        }
        e
    };
    let gz;
    let (bytes, gzipped) = if bytes.starts_with(&[0x1f, 0x8b]) {
        gz = gunzip(bytes, ctx.opts.max_decompressed).map_err(with_path)?;
        (&gz[..], true)
    } else {
        (bytes, false)
    };
    let (mut header, body) = parse_header(bytes).map_err(with_path)?;
    header.gzipped = gzipped;
    let source = SourceId(doc.sources.len() as u32);
    doc.sources.push(Source {
        path: path.map(Path::to_path_buf),
        header: header.clone(),
        size: bytes.len(),
    });
    let src = SourceInfo {
        id: source,
        path,
        header: &header,
    };
    match header.encoding {
        Encoding::Ascii => crate::ascii::read(doc, bytes, body, &src, ctx),
        Encoding::Binary => crate::binary::read(doc, bytes, body, &src, ctx),
    }
    .map_err(with_path)
}

/// What a reader knows about the file it is reading.
pub(crate) struct SourceInfo<'a> {
    pub id: SourceId,
    pub path: Option<&'a Path>,
    pub header: &'a Header,
}

/// Resolves and reads the include `name` of a `File` node met in `src` (spec §4.2.6).
///
/// Returns the included file's top-level nodes. A file that cannot be found is a warning and
/// gives no nodes (as Coin does); a cycle, an include outside the scene folder without
/// [`ReadOptions::allow_outside_includes`], or an include that fails to parse is an error.
/// The caller adds the `File` node's location to an `Err(ErrorKind)`.
pub(crate) fn include(
    doc: &mut Document,
    name: &str,
    src: &SourceInfo,
    ctx: &mut Context,
) -> Result<Result<Vec<NodeId>, ErrorKind>, ParseError> {
    if !ctx.opts.resolve_includes {
        return Ok(Ok(Vec::new()));
    }
    let root_dir = ctx.root_dir();
    let Some((found, plain)) = resolve(name, src.path, ctx) else {
        let shown = src
            .path
            .map_or("<input>".to_string(), |p| p.display().to_string());
        doc.warnings.push(crate::Warning {
            message: format!("File include `{name}` not found; it is left empty"),
            location: shown,
        });
        return Ok(Ok(Vec::new()));
    };
    let canonical = ctx.canonical(&found, plain);
    if ctx.chain.contains(&canonical) {
        let mut chain = ctx.chain.clone();
        chain.push(canonical);
        return Ok(Err(ErrorKind::IncludeCycle { chain }));
    }
    if !ctx.opts.allow_outside_includes && !canonical.starts_with(&root_dir) {
        return Ok(Err(ErrorKind::Include {
            name: name.to_string(),
            reason: format!(
                "it resolves to {}, outside the scene's folder {}; allow this with \
                 ReadOptions::allow_outside_includes (ivray: --allow-outside-includes)",
                found.display(),
                root_dir.display()
            ),
        }));
    }
    if let Some(roots) = ctx.cache.get(&canonical) {
        return Ok(Ok(roots.clone()));
    }
    ctx.include_count += 1;
    if ctx.include_count > 10_000 {
        return Ok(Err(ErrorKind::CountTooLarge {
            what: "number of included files".into(),
            count: ctx.include_count as i64,
            max: 10_000,
        }));
    }
    let bytes = match std::fs::read(&found) {
        Ok(b) => b,
        Err(e) => {
            return Ok(Err(ErrorKind::Include {
                name: name.to_string(),
                reason: format!("{}: {e}", found.display()),
            }))
        }
    };
    ctx.chain.push(canonical.clone());
    let result = read_source(doc, &bytes, Some(&found), ctx);
    ctx.chain.pop();
    match result {
        Ok(roots) => {
            ctx.cache.insert(canonical, roots.clone());
            Ok(Ok(roots))
        }
        Err(mut e) => {
            if let Some(p) = src.path {
                e.included_from.insert(0, p.to_path_buf());
            }
            Err(e)
        }
    }
}

/// Whether `p` is a file: `Some(true)` for a regular file that is not a symlink (what
/// [`Context::canonical`] needs to know, so one `lstat` answers both), `Some(false)` for a
/// symlink to a file.
fn file_kind(p: &Path) -> Option<bool> {
    let m = p.symlink_metadata().ok()?;
    if m.file_type().is_file() {
        Some(true)
    } else if m.file_type().is_symlink() && p.is_file() {
        Some(false)
    } else {
        None
    }
}

/// Finds an include: absolute as is; relative to the including file's folder, then the
/// current folder and the search paths; failing that, the name's trailing components relative
/// to the including folder and its ancestors (which finds chesschairs' absolute IRIX path).
/// Returns the path and whether it is a regular file rather than a symlink.
fn resolve(name: &str, including: Option<&Path>, ctx: &Context) -> Option<(PathBuf, bool)> {
    let name_path = Path::new(name);
    let dir = including
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let dir = if dir.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        dir
    };
    let mut candidates: Vec<PathBuf> = Vec::new();
    if name_path.is_absolute() {
        candidates.push(name_path.to_path_buf());
    } else {
        candidates.push(dir.join(name_path));
        candidates.push(PathBuf::from(".").join(name_path));
    }
    for s in &ctx.opts.search_paths {
        candidates.push(s.join(name_path.strip_prefix("/").unwrap_or(name_path)));
    }
    if let Some(found) = candidates
        .into_iter()
        .find_map(|c| file_kind(&c).map(|plain| (c, plain)))
    {
        return Some(found);
    }
    let comps: Vec<_> = name_path
        .components()
        .filter(|c| matches!(c, std::path::Component::Normal(_)))
        .collect();
    let mut base = Some(dir.canonicalize().unwrap_or(dir));
    while let Some(b) = base {
        for k in (1..=comps.len()).rev() {
            let tail: PathBuf = comps[comps.len() - k..].iter().collect();
            let c = b.join(&tail);
            if let Some(plain) = file_kind(&c) {
                return Some((c, plain));
            }
        }
        base = b.parent().map(Path::to_path_buf);
    }
    None
}
