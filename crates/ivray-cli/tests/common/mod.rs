//! Helpers shared by the command-line tests: running the binary and scratch folders.
#![allow(dead_code)] // each test file uses its own subset

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

pub const BIN: &str = env!("CARGO_BIN_EXE_ivray");

/// Runs `ivray` with `args`.
pub fn ivray(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run ivray")
}

/// Runs `ivray` with `args` and `input` on its stdin.
pub fn ivray_stdin(args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run ivray");
    child
        .stdin
        .take()
        .expect("stdin is piped")
        .write_all(input)
        .expect("write stdin");
    child.wait_with_output().expect("ivray finishes")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A scratch folder for one test, removed when the test passes (kept for a look otherwise).
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A fresh, empty folder named after the test (`prefix` tells the test files apart).
    pub fn new(prefix: &str, name: &str) -> Scratch {
        let dir =
            std::env::temp_dir().join(format!("ivray-{prefix}-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create a scratch folder");
        Scratch(dir)
    }

    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// The names in the folder.
    pub fn entries(&self) -> Vec<String> {
        std::fs::read_dir(&self.0)
            .expect("list the scratch folder")
            .map(|e| {
                e.expect("a folder entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The workspace root (crates/ivray-cli is two levels down).
pub fn workspace_root() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every `.iv` file under `dir`, sorted.
pub fn sample_files(dir: &std::path::Path) -> Vec<PathBuf> {
    fn walk(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "iv") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, &mut out);
    out.sort();
    out
}

/// `chess/king.iv` → `chess_king`.
pub fn model_name(models: &std::path::Path, file: &std::path::Path) -> String {
    let rel = file.strip_prefix(models).unwrap_or(file);
    rel.with_extension("").to_string_lossy().replace('/', "_")
}

/// A file's path, size and modification time, as a cache key.
pub fn stamp(p: &std::path::Path) -> String {
    match std::fs::metadata(p) {
        Ok(m) => {
            let t = m
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::SystemTime::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos());
            format!("{}:{}:{}", p.display(), m.len(), t)
        }
        Err(_) => format!("{}:missing", p.display()),
    }
}

/// What identifies a Coin tool's behaviour for a cache: `NAME-src:` and a hash of its source
/// `src` (relative to the workspace; a rebuild of the same source keeps the cache valid),
/// else the binary's [`stamp`].
pub fn tool_identity(name: &str, src: &str, bin: &std::path::Path) -> String {
    match std::fs::read(workspace_root().join(src)) {
        Ok(bytes) => {
            // FNV-1a: a cache key, not a security boundary.
            let h = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
            format!("{name}-src:{h:016x}")
        }
        Err(_) => stamp(bin),
    }
}
