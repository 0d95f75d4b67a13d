//! Hostile input never panics: every saved crash/hang input in `tests/fuzz-regressions/` is
//! replayed, and a fast deterministic mutation loop (seeded xorshift) runs small binary and
//! ASCII samples through the reader. The libFuzzer target lives in `fuzz/` (nightly); this
//! is the stable-toolchain part that CI runs.

use inventor::{parse, ReadOptions};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const MODELS: &str = "/usr/share/inventor/data/models";

fn regressions_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions")
}

fn opts() -> ReadOptions {
    ReadOptions {
        resolve_includes: false,
        max_decompressed: 64 << 20,
        ..Default::default()
    }
}

/// Parses `bytes`; `Err(message)` if the reader panicked.
fn survives(bytes: &[u8]) -> Result<(), String> {
    catch_unwind(AssertUnwindSafe(|| {
        let _ = parse(bytes, &opts());
    }))
    .map_err(|p| {
        p.downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "panic".into())
    })
}

#[test]
fn replay_saved_inputs() {
    let dir = regressions_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(files.len() >= 5, "the regression folder lost its inputs");
    let mut failures = Vec::new();
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let start = Instant::now();
        if let Err(msg) = survives(&bytes) {
            failures.push(format!("{}: panicked: {msg}", f.display()));
        }
        let took = start.elapsed();
        if took > Duration::from_secs(5) {
            failures.push(format!("{}: took {took:?} (a hang?)", f.display()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// One to four random edits, biased towards what breaks binary data: words set to
/// boundary values (counts, lengths, flags), truncation, and moved or repeated ranges.
fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    const WORDS: [u32; 12] = [
        0,
        1,
        2,
        3,
        4,
        5,
        7,
        0x4000,
        0x3fff,
        0x7fff_ffff,
        0x8000_0000,
        0xffff_ffff,
    ];
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        if v.is_empty() {
            v.push(rng.next() as u8);
        }
        let len = v.len();
        match rng.below(8) {
            0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(len);
                v[i] = rng.next() as u8;
            }
            2 | 3 => {
                // A word at a 4-byte boundary (binary data is word-aligned after the header).
                let i = rng.below(len / 4) * 4;
                let w = if rng.below(4) == 0 {
                    (rng.next() % 64) as u32
                } else {
                    WORDS[rng.below(WORDS.len())]
                };
                for (k, b) in w.to_be_bytes().iter().enumerate() {
                    if let Some(x) = v.get_mut(i + k) {
                        *x = *b;
                    }
                }
            }
            4 => v.truncate(rng.below(len)),
            5 => {
                let a = rng.below(len);
                let b = (a + rng.below(64)).min(len);
                v.drain(a..b);
            }
            6 => {
                let a = rng.below(len);
                let b = (a + rng.below(256)).min(len);
                let chunk = v[a..b].to_vec();
                let at = rng.below(len);
                v.splice(at..at, chunk);
            }
            _ => {
                // ASCII-flavoured edits: braces, brackets, keywords, and Coin's syntax (a
                // string ended at a backslash-quote before a line feed, NULL children, an
                // integer enum value, a Coin field type).
                const TOKENS: [&[u8]; 12] = [
                    b"{",
                    b"}",
                    b"[",
                    b"]",
                    b"DEF A ",
                    b"USE A ",
                    b"~",
                    b"fields [ SFNode x ]",
                    b"\\\"\n",
                    b" NULL ",
                    b" 7 ",
                    b"fields [ SFVec3d x, SFImage3 y, MFEnum z ]",
                ];
                let t = TOKENS[rng.below(TOKENS.len())];
                let at = rng.below(len);
                v.splice(at..at, t.iter().copied());
            }
        }
    }
    v
}

/// Saves a panicking input so that `replay_saved_inputs` keeps it as a regression.
fn save(bytes: &[u8], origin: &str) -> PathBuf {
    // FNV-1a: a stable name from the content.
    let h = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    let path = regressions_dir().join(format!("mutated-{origin}-{h:016x}.iv"));
    std::fs::write(&path, bytes).ok();
    path
}

#[test]
fn mutated_samples_never_panic() {
    let root = Path::new(MODELS);
    assert!(
        root.is_dir(),
        "\n\n*** {MODELS} is missing: install the Debian package `inventor-data` ***\n"
    );
    // Small samples of each kind: V2.1 and V2.0 binary, ASCII 2.1 and 1.0.
    let samples = [
        "machines/simpleMonitor.iv",
        "household/manillaFolder.iv",
        "scenes/curtain.iv",
        "buildings/windmill.iv",
        "toys/legoDog.iv",
        "simple/texture.iv",
        "simple/three.iv",
        "simple/quadMesh.iv",
        "bird.iv",
    ];
    let start = Instant::now();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut runs = 0;
    let mut failures = Vec::new();
    for name in samples {
        let bytes = std::fs::read(root.join(name)).unwrap();
        let origin = name.replace('/', "_").replace(".iv", "");
        for _ in 0..1000 {
            let m = mutate(&mut rng, &bytes);
            runs += 1;
            if let Err(msg) = survives(&m) {
                let saved = save(&m, &origin);
                failures.push(format!(
                    "{name}: {msg} (input saved as {})",
                    saved.display()
                ));
            }
        }
        // Gzip-wrapped garbage reaches the same readers after inflating.
        let gz = gzip(&mutate(&mut rng, &bytes));
        if let Err(msg) = survives(&gz) {
            failures.push(format!("{name} (gzip): {msg}"));
        }
    }
    let took = start.elapsed();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(runs >= 9000);
    assert!(
        took < Duration::from_secs(20),
        "{runs} mutated inputs took {took:?}"
    );
}

/// The seeds for Coin's syntax (`fuzz/seeds/read`, also the libFuzzer seeds) read, and
/// mutations of them never panic and stay fast.
#[test]
fn mutated_coin_seeds_never_panic() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/read");
    let mut seeds: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    seeds.sort();
    assert!(
        seeds.len() >= 5,
        "the Coin seeds are missing from {}",
        dir.display()
    );
    let start = Instant::now();
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let mut failures = Vec::new();
    for seed in &seeds {
        let bytes = std::fs::read(seed).unwrap();
        if let Err(e) = parse(&bytes, &opts()) {
            failures.push(format!(
                "{}: the seed does not read: {}",
                seed.display(),
                e.report()
            ));
        }
        let origin = seed.file_stem().unwrap().to_string_lossy().into_owned();
        for _ in 0..1000 {
            let m = mutate(&mut rng, &bytes);
            if let Err(msg) = survives(&m) {
                let saved = save(&m, &origin);
                failures.push(format!(
                    "{origin}: {msg} (input saved as {})",
                    saved.display()
                ));
            }
        }
    }
    let took = start.elapsed();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(took < Duration::from_secs(20), "{took:?}");
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    // A stored (uncompressed) deflate stream inside a gzip member: no dependency needed.
    let mut out = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 255];
    let mut chunks = bytes.chunks(0xffff).peekable();
    if chunks.peek().is_none() {
        out.extend_from_slice(&[1, 0, 0, 0xff, 0xff]);
    }
    while let Some(c) = chunks.next() {
        out.push(chunks.peek().is_none() as u8);
        let n = c.len() as u16;
        out.extend_from_slice(&n.to_le_bytes());
        out.extend_from_slice(&(!n).to_le_bytes());
        out.extend_from_slice(c);
    }
    out.extend_from_slice(&crc32(bytes).to_le_bytes());
    out.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
    out
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// The gzip helper itself is right (else the gzip runs above would test nothing).
#[test]
fn gzip_helper_round_trips() {
    let doc = parse(
        &gzip(b"#Inventor V2.1 binary  \n\0\0\0\x04Cube\0\0\0\0\0\0\0\0"),
        &opts(),
    )
    .unwrap();
    assert_eq!(doc.nodes.len(), 1);
    assert!(doc.header().unwrap().gzipped);
}
