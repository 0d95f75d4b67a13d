//! What the subcommands share: the read options, loading a scene from a path or stdin, warnings,
//! and the error type that `main` prints.

use ivray::inventor::{self, Document, ReadOptions};
use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Options that control how a scene and its `File` includes are read.
#[derive(clap::Args, Debug, Clone)]
pub struct ReadArgs {
    /// Allow `File` includes that resolve outside the folder of the scene file.
    #[arg(long)]
    pub allow_outside_includes: bool,
    /// A folder searched for `File` includes after the scene's own folder (repeatable).
    #[arg(long = "search-path", value_name = "DIR")]
    pub search_paths: Vec<PathBuf>,
}

impl ReadArgs {
    /// The library's read options for these flags.
    pub fn options(&self) -> ReadOptions {
        ReadOptions {
            allow_outside_includes: self.allow_outside_includes,
            search_paths: self.search_paths.clone(),
            ..ReadOptions::default()
        }
    }
}

/// Why a subcommand failed: the text printed after `error: `.
#[derive(Debug)]
pub struct Failure(pub String);

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<inventor::ParseError> for Failure {
    /// A read error, with its location and the offending line under a caret.
    fn from(e: inventor::ParseError) -> Self {
        Failure(e.report())
    }
}

/// A scene as loaded, with the size of the input as given (before any gunzip).
pub struct Loaded {
    pub doc: Document,
    pub input_size: usize,
}

/// True when `path` names stdin or stdout.
pub fn is_dash(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Reads the scene at `input` (`-` for stdin) and prints its warnings to stderr.
///
/// # Errors
/// A [`Failure`] with the read error's report when the input cannot be read or parsed.
pub fn load(input: &Path, read: &ReadArgs) -> Result<Loaded, Failure> {
    let opts = read.options();
    let (doc, input_size) = if is_dash(input) {
        let mut bytes = Vec::new();
        std::io::stdin()
            .lock()
            .read_to_end(&mut bytes)
            .map_err(|e| Failure(format!("<stdin>: cannot read: {e}")))?;
        // Includes in a scene read from stdin resolve against the current folder.
        (inventor::parse(&bytes, &opts)?, bytes.len())
    } else {
        let bytes = std::fs::read(input)
            .map_err(|e| Failure(format!("{}: cannot read the file: {e}", input.display())))?;
        (
            inventor::parse_named(&bytes, Some(input), &opts)?,
            bytes.len(),
        )
    };
    for w in &doc.warnings {
        eprintln!("warning: {}: {}", w.location, w.message);
    }
    Ok(Loaded { doc, input_size })
}
