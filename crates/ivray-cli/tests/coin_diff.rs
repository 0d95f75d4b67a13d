//! Differential visibility check against Coin3D's `SoRayPickAction`.
//!
//! For every sample model and a fixed set of viewpoints, `tools/coinpick` (a small C++ program
//! on Coin3D) picks through each pixel centre and writes the eye→hit distance, and
//! `ivray render` renders the same camera's depth AOV (1 sample per pixel, regular sampler, so
//! the sample is the pixel centre, back-face culling off since Coin picks back faces). The two
//! depth images must agree on at least 99.5 % of the pixels where either side hits: same
//! hit/miss, and depth within 1e-4 relative (Coin picks in single precision).
//!
//! The full check is `#[ignore]`d: it needs Coin3D (`libcoin-dev`), an X display for Coin's
//! NURBS tessellation, and a few minutes. Run it with `tools/coin-diff.sh`, which builds
//! coinpick, starts Xvfb and runs
//! `cargo test -p ivray-cli --test coin_diff -- --ignored --nocapture`.
//!
//! Environment (all optional):
//! - `IVRAY_MODELS`: the sample tree (default `/usr/share/inventor/data/models`);
//! - `IVRAY_COINPICK`: the coinpick binary (default `target/coinpick/coinpick`);
//! - `IVRAY_COIN_DIFF_OUT`: where images, the TSV and the Coin cache go
//!   (default `target/coin-diff`);
//! - `IVRAY_COIN_DIFF_FILTER`: comma-separated substrings; only matching models run;
//! - `IVRAY_COIN_DIFF_VIEWS`: comma-separated view names (see [`VIEWS`]) to run;
//! - `IVRAY_COIN_DIFF_JOBS`: parallel models (default: available cores);
//! - `IVRAY_COIN_DIFF_RANDOM=N[:SEED]`: N more views per model, drawn from SEED (default 1):
//!   orbits at any azimuth, elevations within ±75°, 0.3–1.6 times the viewAll distance, field
//!   of view 15–70°, square, portrait or landscape images — viewpoints the fixed list does not
//!   cover, the same for every model and run with the same seed (so Coin's cache holds);
//! - `IVRAY_COIN_DIFF_SGI=1`: run coinpick with `--sgi`, which undoes Coin's two known
//!   departures from SGI Inventor (QuadMesh diagonals, empty IndexedFaceSet polygons); output
//!   then goes to `target/coin-diff-sgi`;
//! - `IVRAY_COIN_DIFF_COIN_RULES=1`: the other way round: ivray renders with
//!   `--short-polygons end`, Coin's reading of IndexedFaceSet polygons with fewer than three
//!   indices; Coin's cache is shared and the table goes to `coin-diff-coin-rules.tsv`.
//!
//! The quick tests at the bottom (PFM reading, the comparison arithmetic) run in the normal
//! suite.

mod common;

use common::{model_name, sample_files, stamp, tool_identity, workspace_root};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Agreement needed on every model and view, in percent of the pixels where either side hits.
const REQUIRED_AGREEMENT_PCT: f64 = 99.5;
/// Relative depth tolerance: Coin intersects in single precision (≈3e-7, up to 7e-5 near a
/// cone's apex).
const DEPTH_REL_TOL: f64 = 1e-4;
/// Relative depth tolerance on pixels where Coin hit a NURBS surface: Coin picks GLU's
/// tessellation, whose density differs from ivray's, so those depths only agree to the
/// tessellation error. See [`compare`]; the strict figure is reported as well.
const NURBS_DEPTH_REL_TOL: f64 = 2e-2;
const DEFAULT_MODELS: &str = "/usr/share/inventor/data/models";

/// Coin's class codes in the `.class.pgm` map written by coinpick (see coinpick.cpp).
const CLASS_NURBS: u8 = 8;
const CLASS_NAMES: [&str; 10] = [
    "miss", "sphere", "cube", "cone", "cylinder", "faceset", "stripset", "quadmesh", "nurbs",
    "other",
];

/// The viewpoints: a name and coinpick's view specification (see `coinpick --help`).
/// `orbit:AZ:EL` circles the viewAll centre at the viewAll distance; the last ones zoom in,
/// change the aspect ratio (the angle applies to the smaller side, §4.10) and put the eye
/// inside the bounding box (back faces, near geometry).
const VIEWS: &[(&str, &str)] = &[
    ("viewall", "viewall"),
    ("az0_el30", "orbit:0:30"),
    ("az60_el-30", "orbit:60:-30"),
    ("az120_el30", "orbit:120:30"),
    ("az180_el-30", "orbit:180:-30"),
    ("az240_el30", "orbit:240:30"),
    ("az300_el-30", "orbit:300:-30"),
    ("close", "orbit:45:15:128x128:0.6:30"),
    ("portrait", "orbit:30:10:96x128"),
    ("landscape", "orbit:200:-20:160x96"),
    ("inside", "inside:30:-10:128x128:70"),
];

/// `n` orbit views drawn from `seed` (see `IVRAY_COIN_DIFF_RANDOM`), named by their
/// parameters.
fn random_views(n: usize, seed: u64) -> Vec<(String, String)> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        // xorshift64*: plenty for picking viewpoints.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let sizes = ["128x128", "96x128", "160x96", "112x112"];
    (0..n)
        .map(|k| {
            let az = (next() * 360.0).round();
            let el = (next() * 150.0 - 75.0).round();
            let size = sizes[(next() * sizes.len() as f64) as usize % sizes.len()];
            let dist = (30.0 + next() * 130.0).round() / 100.0;
            let fov = (15.0 + next() * 55.0).round();
            (
                format!("rand{k}_az{az}_el{el}"),
                format!("orbit:{az}:{el}:{size}:{dist}:{fov}"),
            )
        })
        .collect()
}

/// A camera as coinpick reports it (`view NAME size W H eye … target … up … fov …`).
#[derive(Clone, Debug, PartialEq)]
struct CoinView {
    name: String,
    width: u32,
    height: u32,
    eye: [f64; 3],
    target: [f64; 3],
    up: [f64; 3],
    fov_deg: f64,
}

/// Parses coinpick's `view` lines.
fn parse_views(stdout: &str) -> Result<Vec<CoinView>, String> {
    let mut out = Vec::new();
    for line in stdout.lines().filter(|l| l.starts_with("view ")) {
        let t: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| -> Result<f64, String> {
            t.get(i)
                .ok_or_else(|| format!("short view line: {line}"))?
                .parse::<f64>()
                .map_err(|e| format!("{e} in view line: {line}"))
        };
        let key = |i: usize, k: &str| -> Result<(), String> {
            if t.get(i) == Some(&k) {
                Ok(())
            } else {
                Err(format!("expected '{k}' at field {i} of: {line}"))
            }
        };
        key(2, "size")?;
        key(5, "eye")?;
        key(9, "target")?;
        key(13, "up")?;
        key(17, "fov")?;
        let v3 = |i: usize| -> Result<[f64; 3], String> { Ok([num(i)?, num(i + 1)?, num(i + 2)?]) };
        out.push(CoinView {
            name: t.get(1).ok_or("no view name")?.to_string(),
            width: num(3)? as u32,
            height: num(4)? as u32,
            eye: v3(6)?,
            target: v3(10)?,
            up: v3(14)?,
            fov_deg: num(18)?,
        });
    }
    Ok(out)
}

/// A single-channel float image, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
struct Image {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Image {
    fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }
}

/// Reads a PFM (`Pf` grey or `PF` colour, whose first channel is taken), either byte order, rows
/// stored bottom to top as the format says.
fn read_pfm(bytes: &[u8]) -> Result<Image, String> {
    // The header is three whitespace-separated tokens lines: magic, "W H", scale.
    let mut pos = 0;
    let mut tokens = Vec::new();
    while tokens.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err("truncated PFM header".into());
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // exactly one whitespace byte ends the header
    let channels = match tokens[0].as_str() {
        "Pf" => 1,
        "PF" => 3,
        m => return Err(format!("not a PFM (magic {m:?})")),
    };
    let width: usize = tokens[1].parse().map_err(|e| format!("PFM width: {e}"))?;
    let height: usize = tokens[2].parse().map_err(|e| format!("PFM height: {e}"))?;
    let scale: f64 = tokens[3].parse().map_err(|e| format!("PFM scale: {e}"))?;
    let little = scale < 0.0;
    let n = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels))
        .ok_or("PFM size overflows")?;
    let body = bytes.get(pos..).unwrap_or(&[]);
    if body.len() < n * 4 {
        return Err(format!(
            "PFM body has {} bytes, needs {}",
            body.len(),
            n * 4
        ));
    }
    let mut data = vec![0f32; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = ((height - 1 - y) * width + x) * channels * 4;
            let b = [body[i], body[i + 1], body[i + 2], body[i + 3]];
            data[y * width + x] = if little {
                f32::from_le_bytes(b)
            } else {
                f32::from_be_bytes(b)
            };
        }
    }
    Ok(Image {
        width,
        height,
        data,
    })
}

/// Reads coinpick's binary PGM (P5, maxval 255) class map.
fn read_pgm(bytes: &[u8]) -> Result<(usize, usize, Vec<u8>), String> {
    let text_end = bytes.len().min(64);
    let head = String::from_utf8_lossy(&bytes[..text_end]);
    let mut it = head.split_ascii_whitespace();
    if it.next() != Some("P5") {
        return Err("not a P5 PGM".into());
    }
    let w: usize = it
        .next()
        .ok_or("PGM width")?
        .parse()
        .map_err(|e| format!("{e}"))?;
    let h: usize = it
        .next()
        .ok_or("PGM height")?
        .parse()
        .map_err(|e| format!("{e}"))?;
    let header = format!("P5\n{w} {h}\n255\n");
    let body = bytes.get(header.len()..).ok_or("PGM truncated")?;
    if body.len() < w * h {
        return Err("PGM truncated".into());
    }
    Ok((w, h, body[..w * h].to_vec()))
}

/// Per-view comparison counts.
#[derive(Clone, Debug, Default, PartialEq)]
struct Stats {
    /// Pixels where Coin or ivray (or both) hit.
    either: usize,
    coin_hits: usize,
    ivray_hits: usize,
    /// Coin hit, ivray missed.
    coin_only: usize,
    /// ivray hit, Coin missed.
    ivray_only: usize,
    /// Both hit, depth differs by more than [`DEPTH_REL_TOL`] (relative to Coin's).
    depth_bad: usize,
    /// Disagreements excused by the NURBS policy (see [`compare`]).
    nurbs_excused: usize,
    /// Pixels where Coin hit a NURBS surface.
    nurbs_pixels: usize,
    /// Largest relative depth difference among pixels both hit.
    max_rel: f64,
    /// Up to a few examples of disagreeing pixels, for the report.
    examples: Vec<String>,
}

impl Stats {
    fn mismatches_strict(&self) -> usize {
        self.coin_only + self.ivray_only + self.depth_bad
    }
    fn mismatches(&self) -> usize {
        self.mismatches_strict() - self.nurbs_excused
    }
    fn pct(&self, bad: usize) -> f64 {
        if self.either == 0 {
            100.0
        } else {
            100.0 * (self.either - bad) as f64 / self.either as f64
        }
    }
    /// Agreement in percent with NURBS pixels at their loose tolerance (the pass/fail figure).
    fn agreement(&self) -> f64 {
        self.pct(self.mismatches())
    }
    /// Agreement in percent with the 1e-4 tolerance everywhere.
    fn agreement_strict(&self) -> f64 {
        self.pct(self.mismatches_strict())
    }
}

/// Compares Coin's and ivray's depth images pixel by pixel. `class` is Coin's class map.
///
/// NURBS policy: Coin picks GLU's tessellation of a NURBS surface and ivray its own, so on
/// NURBS the two agree only up to the tessellation. A disagreement is excused (and counted
/// in `nurbs_excused`) when it is a depth difference of at most [`NURBS_DEPTH_REL_TOL`] on a
/// pixel where Coin hit a NURBS surface, or any disagreement within one pixel of a NURBS
/// silhouette (a 3×3 neighbourhood holding both NURBS and non-NURBS pixels in Coin's map) or
/// a hit/miss difference next to a NURBS pixel.
fn compare(coin: &Image, ivray: &Image, class: &[u8]) -> Result<Stats, String> {
    if (coin.width, coin.height) != (ivray.width, ivray.height) {
        return Err(format!(
            "size differs: coin {}x{}, ivray {}x{}",
            coin.width, coin.height, ivray.width, ivray.height
        ));
    }
    let (w, h) = (coin.width, coin.height);
    let class_at = |x: usize, y: usize| class.get(y * w + x).copied().unwrap_or(0);
    // (any NURBS, any non-NURBS) in the 3×3 neighbourhood of (x, y).
    let around = |x: usize, y: usize| {
        let (mut nurbs, mut other) = (false, false);
        for yy in y.saturating_sub(1)..(y + 2).min(h) {
            for xx in x.saturating_sub(1)..(x + 2).min(w) {
                if class_at(xx, yy) == CLASS_NURBS {
                    nurbs = true;
                } else {
                    other = true;
                }
            }
        }
        (nurbs, other)
    };
    let mut s = Stats::default();
    for y in 0..h {
        for x in 0..w {
            let c = coin.at(x, y);
            let i = ivray.at(x, y);
            let cls = class_at(x, y);
            // A NaN from ivray counts as a hit with a wrong depth: it must never pass.
            let hc = c.is_finite();
            let hi = !(i.is_infinite() && i > 0.0);
            if !(hc || hi) {
                continue;
            }
            s.either += 1;
            s.coin_hits += usize::from(hc);
            s.ivray_hits += usize::from(hi);
            if cls == CLASS_NURBS {
                s.nurbs_pixels += 1;
            }
            let (near_nurbs, near_other) = around(x, y);
            let note = if hc != hi {
                if hc {
                    s.coin_only += 1;
                } else {
                    s.ivray_only += 1;
                }
                if near_nurbs {
                    s.nurbs_excused += 1;
                    None
                } else if hc {
                    Some(format!(
                        "({x},{y}) coin {c} ivray miss [{}]",
                        class_name(cls)
                    ))
                } else {
                    Some(format!("({x},{y}) coin miss ivray {i}"))
                }
            } else {
                let rel = ((f64::from(i) - f64::from(c)) / f64::from(c)).abs();
                let rel = if rel.is_nan() { f64::INFINITY } else { rel };
                s.max_rel = s.max_rel.max(rel);
                if rel <= DEPTH_REL_TOL {
                    None
                } else {
                    s.depth_bad += 1;
                    let loose = cls == CLASS_NURBS && rel <= NURBS_DEPTH_REL_TOL;
                    if loose || (near_nurbs && near_other) {
                        s.nurbs_excused += 1;
                        None
                    } else {
                        Some(format!(
                            "({x},{y}) coin {c} ivray {i} rel {rel:.2e} [{}]",
                            class_name(cls)
                        ))
                    }
                }
            };
            if let Some(n) = note {
                if s.examples.len() < 6 {
                    s.examples.push(n);
                }
            }
        }
    }
    Ok(s)
}

fn class_name(c: u8) -> &'static str {
    CLASS_NAMES.get(usize::from(c)).copied().unwrap_or("?")
}

fn models_dir() -> PathBuf {
    let dir = std::env::var_os("IVRAY_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(DEFAULT_MODELS));
    assert!(
        dir.is_dir(),
        "sample models not found at {}: install inventor-data (or set IVRAY_MODELS)",
        dir.display()
    );
    dir
}

/// Runs coinpick on one model for all views, or reuses its earlier output: Coin's answer
/// depends only on the model, the views, coinpick and its flags, and earth/indigo take
/// 10–15 s a view.
fn coin_pick(
    coinpick: &Path,
    flags: &[&str],
    scene: &Path,
    views: &[(&str, &str)],
    dir: &Path,
) -> Result<Vec<CoinView>, String> {
    let specs: Vec<String> = views.iter().map(|(n, s)| format!("{n}:{s}")).collect();
    let key = format!(
        "{}\n{}\n{}\n{}\n",
        tool_identity("coinpick", "tools/coinpick/coinpick.cpp", coinpick),
        stamp(scene),
        specs.join(" "),
        flags.join(" ")
    );
    let key_file = dir.join("coin.key");
    let out_file = dir.join("coin.stdout");
    if fs::read_to_string(&key_file).ok().as_deref() == Some(key.as_str()) {
        if let Ok(stdout) = fs::read_to_string(&out_file) {
            let parsed = parse_views(&stdout)?;
            if parsed.len() == views.len()
                && parsed
                    .iter()
                    .all(|v| dir.join(format!("{}.coin.depth.pfm", v.name)).is_file())
            {
                return Ok(parsed);
            }
        }
    }
    let _ = fs::remove_file(&key_file);
    let mut cmd = Command::new(coinpick);
    cmd.arg(scene).arg("--out-dir").arg(dir).args(flags);
    for s in &specs {
        // Output files are NAME.depth.pfm; prefix the name so they read NAME.coin.*.
        cmd.arg("--view").arg(s.replacen(':', ".coin:", 1));
    }
    let out = cmd
        .output()
        .map_err(|e| format!("cannot run {}: {e}", coinpick.display()))?;
    if !out.status.success() {
        return Err(format!(
            "coinpick failed ({}) on {}: {}",
            out.status,
            scene.display(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let stdout = String::from_utf8_lossy(&out.stdout).replace(".coin ", " ");
    let parsed = parse_views(&stdout)?;
    if parsed.len() != views.len() {
        return Err(format!(
            "coinpick reported {} views, expected {}",
            parsed.len(),
            views.len()
        ));
    }
    fs::write(&out_file, &stdout).map_err(|e| e.to_string())?;
    fs::write(&key_file, key).map_err(|e| e.to_string())?;
    Ok(parsed)
}

fn fmt3(v: &[f64; 3]) -> String {
    format!("{},{},{}", v[0], v[1], v[2])
}

/// The `ivray render` arguments for one Coin camera (flags of crates/ivray-cli/src/render.rs).
fn ivray_args(scene: &Path, v: &CoinView, png: &Path, depth: &Path) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "render".into(),
        scene.display().to_string(),
        "-o".into(),
        png.display().to_string(),
        "--size".into(),
        format!("{}x{}", v.width, v.height),
        "--spp".into(),
        "1".into(),
        "--sampler".into(),
        "regular".into(),
        "--aov".into(),
        format!("depth={}", depth.display()),
        "--eye".into(),
        fmt3(&v.eye),
        "--look-at".into(),
        fmt3(&v.target),
        "--up".into(),
        fmt3(&v.up),
        "--fov".into(),
        format!("{}", v.fov_deg),
        "--no-cull".into(),
        // coinpick removes text: glyphs come from different fonts on the two sides.
        "--no-text".into(),
        // scenes/chesschairs.iv includes ../chess/chessboard.iv (via its IRIX path); coinpick
        // resolves it the same way.
        "--allow-outside-includes".into(),
        "--quiet".into(),
        // The models run in parallel already.
        "--threads".into(),
        "1".into(),
    ];
    if coin_rules() {
        args.extend(["--short-polygons".into(), "end".into()]);
    }
    args
}

/// Whether ivray is asked to follow Coin's reading of short face-set polygons.
fn coin_rules() -> bool {
    std::env::var("IVRAY_COIN_DIFF_COIN_RULES").is_ok_and(|v| v == "1")
}

struct Row {
    model: String,
    view: String,
    size: (u32, u32),
    result: Result<Stats, String>,
    seconds: f64,
}

fn env_list(name: &str) -> Option<Vec<String>> {
    std::env::var(name)
        .ok()
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.split(',')
                .map(|x| x.trim().to_string())
                .filter(|x| !x.is_empty())
                .collect()
        })
}

fn check_model(
    ivray: &Path,
    coinpick: &Path,
    flags: &[&str],
    models: &Path,
    scene: &Path,
    views: &[(&str, &str)],
    out_root: &Path,
) -> Vec<Row> {
    let model = model_name(models, scene);
    let dir = out_root.join(&model);
    if let Err(e) = fs::create_dir_all(&dir) {
        return vec![Row {
            model,
            view: "*".into(),
            size: (0, 0),
            result: Err(format!("cannot create {}: {e}", dir.display())),
            seconds: 0.0,
        }];
    }
    let coin_views = match coin_pick(coinpick, flags, scene, views, &dir) {
        Ok(v) => v,
        Err(e) => {
            return vec![Row {
                model,
                view: "*".into(),
                size: (0, 0),
                result: Err(e),
                seconds: 0.0,
            }]
        }
    };
    let mut rows = Vec::new();
    for v in &coin_views {
        let start = Instant::now();
        let result = (|| -> Result<Stats, String> {
            let coin_depth = dir.join(format!("{}.coin.depth.pfm", v.name));
            let coin_class = dir.join(format!("{}.coin.class.pgm", v.name));
            let ivray_depth = dir.join(format!("{}.ivray.depth.pfm", v.name));
            let png = dir.join(format!("{}.ivray.png", v.name));
            let _ = fs::remove_file(&ivray_depth);
            let args = ivray_args(scene, v, &png, &ivray_depth);
            let out = Command::new(ivray)
                .args(&args)
                .output()
                .map_err(|e| format!("cannot run ivray: {e}"))?;
            if !out.status.success() {
                let err = String::from_utf8_lossy(&out.stderr);
                return Err(format!(
                    "ivray failed ({}): {}",
                    out.status,
                    err.lines().take(3).collect::<Vec<_>>().join(" | ")
                ));
            }
            let c = read_pfm(&fs::read(&coin_depth).map_err(|e| format!("coin depth: {e}"))?)?;
            let i = read_pfm(&fs::read(&ivray_depth).map_err(|e| format!("ivray depth: {e}"))?)?;
            let (_, _, cls) =
                read_pgm(&fs::read(&coin_class).map_err(|e| format!("coin class: {e}"))?)?;
            compare(&c, &i, &cls)
        })();
        rows.push(Row {
            model: model.clone(),
            view: v.name.clone(),
            size: (v.width, v.height),
            result,
            seconds: start.elapsed().as_secs_f64(),
        });
    }
    rows
}

#[test]
#[ignore = "needs Coin3D (libcoin-dev) and an X display: run tools/coin-diff.sh"]
fn visibility_matches_coin_ray_picking() {
    let models = models_dir();
    let root = workspace_root();
    let coinpick = std::env::var_os("IVRAY_COINPICK")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/coinpick/coinpick"));
    assert!(
        coinpick.is_file(),
        "coinpick not found at {}: run tools/coinpick/build.sh (needs libcoin-dev)",
        coinpick.display()
    );
    assert!(
        std::env::var_os("DISPLAY").is_some(),
        "no DISPLAY: Coin needs an X display to tessellate NURBS; run tools/coin-diff.sh (Xvfb)"
    );
    let ivray = PathBuf::from(env!("CARGO_BIN_EXE_ivray"));
    // IVRAY_COIN_DIFF_SGI=1 undoes Coin's two known departures from SGI Inventor
    // (`coinpick --sgi`: QuadMesh diagonals, empty IndexedFaceSet polygons).
    let sgi = std::env::var("IVRAY_COIN_DIFF_SGI").is_ok_and(|v| v == "1");
    let flags: &[&str] = if sgi { &["--sgi"] } else { &[] };
    let out_root = std::env::var_os("IVRAY_COIN_DIFF_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            root.join(if sgi {
                "target/coin-diff-sgi"
            } else {
                "target/coin-diff"
            })
        });
    fs::create_dir_all(&out_root).expect("create the output directory");

    let filter = env_list("IVRAY_COIN_DIFF_FILTER");
    let mut files = sample_files(&models);
    assert!(!files.is_empty(), "no .iv files under {}", models.display());
    if let Some(f) = &filter {
        files.retain(|p| {
            let n = model_name(&models, p);
            f.iter().any(|s| n.contains(s.as_str()))
        });
        assert!(!files.is_empty(), "IVRAY_COIN_DIFF_FILTER matched no model");
    }
    let view_names = env_list("IVRAY_COIN_DIFF_VIEWS");
    let mut owned: Vec<(String, String)> = VIEWS
        .iter()
        .map(|&(n, v)| (n.to_string(), v.to_string()))
        .collect();
    if let Ok(spec) = std::env::var("IVRAY_COIN_DIFF_RANDOM") {
        let (n, seed) = spec.split_once(':').unwrap_or((spec.as_str(), "1"));
        let n: usize = n.parse().expect("IVRAY_COIN_DIFF_RANDOM=N[:SEED]");
        let seed: u64 = seed.parse().expect("IVRAY_COIN_DIFF_RANDOM=N[:SEED]");
        owned.extend(random_views(n, seed));
    }
    let views: Vec<(&str, &str)> = owned
        .iter()
        .map(|(n, v)| (n.as_str(), v.as_str()))
        .filter(|(n, _)| match &view_names {
            None => true,
            Some(names) => names.iter().any(|x| x == n),
        })
        .collect();
    assert!(!views.is_empty(), "IVRAY_COIN_DIFF_VIEWS matched no view");

    let jobs = std::env::var("IVRAY_COIN_DIFF_JOBS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<Row>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.min(files.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(scene) = files.get(i) else { break };
                let r = check_model(&ivray, &coinpick, flags, &models, scene, &views, &out_root);
                rows.lock().unwrap_or_else(|e| e.into_inner()).extend(r);
            });
        }
    });
    let mut rows = rows.into_inner().unwrap_or_else(|e| e.into_inner());
    rows.sort_by(|a, b| (&a.model, &a.view).cmp(&(&b.model, &b.view)));

    // The TSV has one line per model and view; stdout gets one line per model (its worst view)
    // and the details of every failing view.
    let mut tsv = String::from(
        "model\tview\twidth\theight\teither\tcoin_hits\tivray_hits\tcoin_only\tivray_only\t\
         depth_bad\tnurbs_pixels\tnurbs_excused\tmax_rel\tagree_pct\tagree_strict_pct\tpass\tseconds\terror\n",
    );
    let mut per_model: BTreeMap<&str, Vec<&Row>> = BTreeMap::new();
    let mut failures = Vec::new();
    for r in &rows {
        per_model.entry(&r.model).or_default().push(r);
        match &r.result {
            Ok(s) => {
                let pass = s.agreement() >= REQUIRED_AGREEMENT_PCT;
                let _ = writeln!(
                    tsv,
                    "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.3e}\t{:.3}\t{:.3}\t{}\t{:.2}\t",
                    r.model,
                    r.view,
                    r.size.0,
                    r.size.1,
                    s.either,
                    s.coin_hits,
                    s.ivray_hits,
                    s.coin_only,
                    s.ivray_only,
                    s.depth_bad,
                    s.nurbs_pixels,
                    s.nurbs_excused,
                    s.max_rel,
                    s.agreement(),
                    s.agreement_strict(),
                    pass,
                    r.seconds
                );
                if !pass {
                    failures.push(format!(
                        "{} {}: {:.3}% ({} coin-only, {} ivray-only, {} depth, {} NURBS-excused) e.g. {}",
                        r.model,
                        r.view,
                        s.agreement(),
                        s.coin_only,
                        s.ivray_only,
                        s.depth_bad,
                        s.nurbs_excused,
                        s.examples.join("; ")
                    ));
                }
            }
            Err(e) => {
                let _ = writeln!(
                    tsv,
                    "{}\t{}\t{}\t{}\t\t\t\t\t\t\t\t\t\t\t\tfalse\t{:.2}\t{}",
                    r.model,
                    r.view,
                    r.size.0,
                    r.size.1,
                    r.seconds,
                    e.replace(['\t', '\n'], " ")
                );
                failures.push(format!("{} {}: error: {e}", r.model, r.view));
            }
        }
    }
    let tsv_path = out_root.join(if coin_rules() {
        "coin-diff-coin-rules.tsv"
    } else {
        "coin-diff.tsv"
    });
    fs::write(&tsv_path, &tsv).expect("write the TSV");

    println!();
    println!(
        "{:<28} {:>5} {:>8} {:>7} {:>7} {:>7} {:>7} {:>9} {:>9}  worst view",
        "model", "views", "either", "c-only", "i-only", "depth", "nurbs", "min agree", "strict"
    );
    for (model, rs) in &per_model {
        let ok: Vec<&Stats> = rs.iter().filter_map(|r| r.result.as_ref().ok()).collect();
        let errors = rs.len() - ok.len();
        let sum = |f: fn(&Stats) -> usize| ok.iter().map(|s| f(s)).sum::<usize>();
        let worst = rs
            .iter()
            .map(|r| (r.result.as_ref().map_or(-1.0, Stats::agreement), r))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let strict = ok
            .iter()
            .map(|s| s.agreement_strict())
            .fold(100.0, f64::min);
        let (worst_pct, worst_view) = worst.map_or((100.0, "-"), |(p, r)| (p, r.view.as_str()));
        println!(
            "{:<28} {:>5} {:>8} {:>7} {:>7} {:>7} {:>7} {:>8.3}% {:>8.3}%  {}{}",
            model,
            rs.len(),
            sum(|s| s.either),
            sum(|s| s.coin_only),
            sum(|s| s.ivray_only),
            sum(|s| s.depth_bad),
            sum(|s| s.nurbs_excused),
            worst_pct.max(0.0),
            strict,
            worst_view,
            if errors > 0 {
                format!(" ({errors} errors)")
            } else {
                String::new()
            }
        );
    }
    let total_views = rows.len();
    let passed = total_views - failures.len();
    println!(
        "\n{passed} of {total_views} model views at >= {REQUIRED_AGREEMENT_PCT}% agreement \
         ({} models, {:.0} s); TSV: {}",
        per_model.len(),
        start.elapsed().as_secs_f64(),
        tsv_path.display()
    );
    assert!(
        failures.is_empty(),
        "{} model views below {REQUIRED_AGREEMENT_PCT}% agreement with Coin:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

// ---- quick tests of the machinery (normal suite) ----

fn pfm_bytes(w: usize, h: usize, rows_top_down: &[f32], little: bool) -> Vec<u8> {
    let mut b = format!("Pf\n{w} {h}\n{}\n", if little { "-1.0" } else { "1.0" }).into_bytes();
    for y in (0..h).rev() {
        for x in 0..w {
            let v = rows_top_down[y * w + x];
            b.extend_from_slice(&if little {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            });
        }
    }
    b
}

#[test]
fn pfm_rows_are_read_bottom_to_top_in_either_byte_order() {
    let px = [1.0, 2.0, 3.0, 4.0, 5.0, f32::INFINITY];
    for little in [true, false] {
        let img = read_pfm(&pfm_bytes(3, 2, &px, little)).expect("valid PFM");
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.data, px.to_vec(), "little-endian: {little}");
        assert_eq!(img.at(2, 1), f32::INFINITY);
    }
    assert!(
        read_pfm(b"Pf\n2 2\n-1.0\n\0\0").is_err(),
        "a short body is an error"
    );
    assert!(read_pfm(b"P6\n1 1\n255\n").is_err(), "not a PFM");
}

#[test]
fn comparison_counts_mask_and_depth_disagreements() {
    let inf = f32::INFINITY;
    let img = |d: Vec<f32>| Image {
        width: 8,
        height: 2,
        data: d,
    };
    // Row 0: agree; coin only; ivray only; both miss (not counted); depth off by 2e-4
    // relative (bad); depth off by 5e-5 (fine); two misses.
    // Row 1: ivray NaN (bad); four misses; NURBS pixel ivray misses (excused: next to NURBS);
    // NURBS pixel 1e-3 off (excused: within the NURBS tolerance).
    let coin = img(vec![
        4.0, 4.0, inf, inf, 10.0, 10.0, inf, inf, //
        3.0, inf, inf, inf, inf, inf, 2.0, 2.0,
    ]);
    let ivray = img(vec![
        4.0,
        inf,
        5.0,
        inf,
        10.002,
        10.0005,
        inf,
        inf, //
        f32::NAN,
        inf,
        inf,
        inf,
        inf,
        inf,
        inf,
        2.002,
    ]);
    let n = CLASS_NURBS;
    let class = [5, 5, 0, 0, 1, 1, 0, 0, 5, 0, 0, 0, 0, 0, n, n];
    let s = compare(&coin, &ivray, &class).expect("same size");
    assert_eq!(s.either, 8);
    assert_eq!((s.coin_only, s.ivray_only), (2, 1));
    assert_eq!(s.depth_bad, 3, "10.002, NaN and the NURBS pixel");
    assert_eq!(s.nurbs_excused, 2);
    assert_eq!(s.nurbs_pixels, 2);
    assert_eq!(s.mismatches(), 4);
    assert_eq!(s.agreement(), 50.0);
    assert_eq!(s.agreement_strict(), 25.0);
    let small = Image {
        width: 2,
        height: 2,
        data: vec![inf; 4],
    };
    assert!(
        compare(&coin, &small, &class).is_err(),
        "size mismatch is an error"
    );
    let empty = compare(&small, &small, &[0; 4]).expect("same size");
    assert_eq!(
        empty.agreement(),
        100.0,
        "nothing hit: nothing to disagree on"
    );
}

#[test]
fn coinpick_view_lines_parse() {
    let out = "scene x bbox 0 0 0 1 1 1 replaced 0 drawstyles 0\n\
               view az0 size 96 128 eye 0 1.5 4.25 target 0 0 0 up 0 1 0 fov 45 near 1 far 9\n\
               picked az0 hits 3 of 12288\n";
    let v = parse_views(out).expect("parses");
    assert_eq!(
        v,
        vec![CoinView {
            name: "az0".into(),
            width: 96,
            height: 128,
            eye: [0.0, 1.5, 4.25],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_deg: 45.0,
        }]
    );
    assert!(parse_views("view a size 1 2 eye 0 0\n").is_err());
}
