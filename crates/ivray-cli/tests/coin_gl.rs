//! ivray's picture against Coin3D's OpenGL picture of the viewer's default view.
//!
//! For every sample model, `tools/coingl` (C++ on Coin3D, see its header) renders what an
//! examiner viewer first shows — viewAll camera, SGI's headlight (0.2, −0.2, −0.98) in camera
//! space, black background — at 256², over a black and over a white background, and prints its
//! camera. `ivray render` (default `phong` model, one sample at the pixel centre, as GL
//! samples) renders the same camera (`--eye/--look-at/--up/--fov`) over the same two
//! backgrounds, and once more with its own default camera to measure the framing.
//!
//! A pixel is *covered* where the picture over black is not black or the one over white is not
//! white: a black shape or a half-transparent one still counts. Per model:
//! - **IoU with one pixel of slack**: a covered pixel matches if the other picture covers it or
//!   one of its 8 neighbours; IoU = 1 − unmatched / (pixels either covers). With no slack this
//!   is the usual |A∩B| / |A∪B|.
//! - **colour**: over the pixels both cover (pictures over black, 0–255 as both write them:
//!   display-referred, no gamma on either side), each pixel's largest channel difference
//!   max(|ΔR|, |ΔG|, |ΔB|); its median (the bar) and 90th percentile. The median of the three
//!   channels' differences pooled is reported too, but it is no bar: on a saturated colour
//!   two channels are 0 on both sides, which makes it 0 whatever the third does.
//! - **brightness**: Σ ivray / Σ Coin over the shared pixels (> 1: ivray brighter).
//! - the same IoU and colour against Coin's *bare* picture (`coingl --bare`: text, lines,
//!   points and textures removed): when ivray agrees with the bare picture and not the full
//!   one, what it lacks is those features.
//! - **framing**: ivray's default camera against Coin's picture (IoU), and the linear scale
//!   √(covered pixels with ivray's default camera / with Coin's camera): > 1 means ivray's
//!   default view frames the model tighter than the viewer.
//!
//! Bars (issue 8): IoU ≥ 0.95 and colour median ≤ 12/255 on ≥ 95 % of the samples.
//!
//! The measurement is `#[ignore]`d: it needs Coin3D, Xvfb and Mesa. Run it with
//! `tools/coin-gl-diff.sh`, which builds coingl and runs it under xvfb-run. It writes
//! `target/coin-gl/coin-gl.tsv`, `table.md` (the same for BENCHMARKS.md), `summary.txt`,
//! `index.html`, `sheet.png` and per model
//! `MODEL.png` (Coin | ivray | silhouette and colour difference | ivray's default view) next to
//! `MODEL/` (the pictures; Coin's are cached there, keyed on coingl's source and the model).
//! It fails when the bars are not met, after writing everything.
//!
//! Environment (all optional): `IVRAY_MODELS` (default /usr/share/inventor/data/models),
//! `IVRAY_COINGL` (default target/coingl/coingl), `IVRAY_BIN` (the ivray to measure; default
//! the one cargo built for this test), `IVRAY_COIN_GL_OUT` (default target/coin-gl),
//! `IVRAY_COIN_GL_FILTER` (comma-separated substrings of model names), `IVRAY_COIN_GL_JOBS`
//! (models in parallel, default the number of cores), `IVRAY_COIN_GL_SGI=1` (undo the one
//! departure of Coin from SGI that shows here: Coin wraps diffuse colours above 1 around in 8
//! bits where SGI clamped them; the output then goes to target/coin-gl-sgi).
//!
//! The small tests at the bottom (PPM reading, coverage, IoU, medians) run in the normal
//! suite.

mod common;

use common::{model_name, sample_files, stamp, tool_identity, workspace_root};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

const SIZE: usize = 256;
/// Silhouette agreement needed per model.
const IOU_BAR: f64 = 0.95;
/// Median per-channel colour difference allowed per model, in 0–255 steps.
const COLOUR_BAR: f64 = 12.0;
/// Share of the models that must pass each bar.
const SHARE_BAR: f64 = 0.95;
const DEFAULT_MODELS: &str = "/usr/share/inventor/data/models";

/// An 8-bit RGB picture, rows from the top.
#[derive(Clone, Debug, PartialEq)]
struct Rgb {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl Rgb {
    fn px(&self, i: usize) -> [u8; 3] {
        let p = &self.data[i * 3..i * 3 + 3];
        [p[0], p[1], p[2]]
    }
}

/// Reads a binary PPM (`P6`, maxval 255, `#` comments allowed in the header).
fn read_ppm(bytes: &[u8]) -> Result<Rgb, String> {
    let mut pos = 0;
    let mut tokens = Vec::new();
    while tokens.len() < 4 {
        while pos < bytes.len() && (bytes[pos].is_ascii_whitespace() || bytes[pos] == b'#') {
            if bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
            } else {
                pos += 1;
            }
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err("truncated PPM header".into());
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // one whitespace byte ends the header
    if tokens[0] != "P6" {
        return Err(format!("not a binary PPM (magic {:?})", tokens[0]));
    }
    let num = |t: &str| {
        t.parse::<usize>()
            .map_err(|e| format!("PPM header {t:?}: {e}"))
    };
    let (width, height, max) = (num(&tokens[1])?, num(&tokens[2])?, num(&tokens[3])?);
    if max != 255 {
        return Err(format!("PPM maxval {max}, expected 255"));
    }
    let n = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(3))
        .ok_or("PPM size overflows")?;
    let body = bytes.get(pos..pos + n).ok_or("PPM body truncated")?;
    Ok(Rgb {
        width,
        height,
        data: body.to_vec(),
    })
}

/// Which pixels a scene covers, from its pictures over black and over white.
fn coverage(black: &Rgb, white: &Rgb) -> Result<Vec<bool>, String> {
    if (black.width, black.height) != (white.width, white.height) {
        return Err("the black and white pictures differ in size".into());
    }
    Ok((0..black.width * black.height)
        .map(|i| black.px(i) != [0, 0, 0] || white.px(i) != [255, 255, 255])
        .collect())
}

/// Whether `mask` covers (x, y) or one of its 8 neighbours.
fn near(mask: &[bool], w: usize, h: usize, x: usize, y: usize) -> bool {
    (y.saturating_sub(1)..(y + 2).min(h))
        .any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| mask[yy * w + xx]))
}

/// Silhouette agreement with one pixel of slack: 1 − unmatched / |A ∪ B|, where a pixel of A
/// is unmatched when B covers neither it nor a neighbour, and the other way round. Two empty
/// masks agree (1).
fn iou_slack(a: &[bool], b: &[bool], w: usize, h: usize) -> f64 {
    let (mut union, mut unmatched) = (0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !(a[i] || b[i]) {
                continue;
            }
            union += 1;
            let bad = (a[i] && !near(b, w, h, x, y)) || (b[i] && !near(a, w, h, x, y));
            unmatched += usize::from(bad);
        }
    }
    if union == 0 {
        1.0
    } else {
        1.0 - unmatched as f64 / union as f64
    }
}

/// The value below which a share `q` of a 0–255 histogram's entries lie (the lower median for
/// q = 0.5); `None` for an empty histogram.
fn quantile(hist: &[u64; 256], q: f64) -> Option<f64> {
    let total: u64 = hist.iter().sum();
    if total == 0 {
        return None;
    }
    // The k-th smallest entry, k = ceil(q·total) counted from 1.
    let k = ((q * total as f64).ceil() as u64).clamp(1, total);
    let mut seen = 0;
    for (v, &n) in hist.iter().enumerate() {
        seen += n;
        if seen >= k {
            return Some(v as f64);
        }
    }
    Some(255.0)
}

/// Colour agreement over the pixels both cover.
#[derive(Clone, Debug, Default, PartialEq)]
struct Colour {
    shared: usize,
    /// Median and 90th percentile of each pixel's largest channel difference.
    median: Option<f64>,
    p90: Option<f64>,
    /// Median of all channels' differences pooled.
    channel_median: Option<f64>,
    /// Σ ivray / Σ coin over the shared pixels' channels.
    brightness: Option<f64>,
    /// Histogram of the per-pixel largest channel differences (pooled over models).
    hist: Vec<u64>,
}

fn colour(coin: &Rgb, cm: &[bool], ivray: &Rgb, im: &[bool]) -> Colour {
    let (mut hist, mut channels) = ([0u64; 256], [0u64; 256]);
    let (mut shared, mut sum_c, mut sum_i) = (0usize, 0u64, 0u64);
    for i in 0..cm.len().min(im.len()) {
        if !(cm[i] && im[i]) {
            continue;
        }
        shared += 1;
        let (c, v) = (coin.px(i), ivray.px(i));
        let mut largest = 0;
        for k in 0..3 {
            let d = c[k].abs_diff(v[k]);
            largest = largest.max(d);
            channels[usize::from(d)] += 1;
            sum_c += u64::from(c[k]);
            sum_i += u64::from(v[k]);
        }
        hist[usize::from(largest)] += 1;
    }
    Colour {
        shared,
        median: quantile(&hist, 0.5),
        p90: quantile(&hist, 0.9),
        channel_median: quantile(&channels, 0.5),
        brightness: (sum_c > 0).then(|| sum_i as f64 / sum_c as f64),
        hist: hist.to_vec(),
    }
}

/// The camera coingl printed (`view size W H eye … target … up … fov DEG`).
#[derive(Clone, Debug, PartialEq)]
struct View {
    eye: [f64; 3],
    target: [f64; 3],
    up: [f64; 3],
    fov_deg: f64,
}

fn parse_view(stdout: &str) -> Result<View, String> {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("view "))
        .ok_or("coingl printed no view line")?;
    let t: Vec<&str> = line.split_whitespace().collect();
    let at = |key: &str, n: usize| -> Result<Vec<f64>, String> {
        let k = t
            .iter()
            .position(|x| *x == key)
            .ok_or_else(|| format!("no '{key}' in: {line}"))?;
        (1..=n)
            .map(|j| {
                t.get(k + j)
                    .ok_or_else(|| format!("short view line: {line}"))?
                    .parse::<f64>()
                    .map_err(|e| format!("{e} in: {line}"))
            })
            .collect()
    };
    let v3 = |key: &str| -> Result<[f64; 3], String> {
        let v = at(key, 3)?;
        Ok([v[0], v[1], v[2]])
    };
    Ok(View {
        eye: v3("eye")?,
        target: v3("target")?,
        up: v3("up")?,
        fov_deg: at("fov", 1)?[0],
    })
}

/// Coin's node counts (`nodes text N lines N textures N drawstyles N`), for the notes.
fn parse_counts(stdout: &str) -> (u32, u32, u32) {
    let Some(line) = stdout.lines().find(|l| l.starts_with("nodes ")) else {
        return (0, 0, 0);
    };
    let t: Vec<&str> = line.split_whitespace().collect();
    let get = |k: &str| {
        t.iter()
            .position(|x| *x == k)
            .and_then(|i| t.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (get("text"), get("lines"), get("textures"))
}

const COIN_FILES: [&str; 4] = [
    "coin.black.ppm",
    "coin.white.ppm",
    "coin.bare.black.ppm",
    "coin.bare.white.ppm",
];

/// Whether to undo Coin's departure from SGI (`IVRAY_COIN_GL_SGI=1`): see [`coin_render`].
fn sgi() -> bool {
    std::env::var("IVRAY_COIN_GL_SGI").is_ok_and(|v| v == "1")
}

/// Coin's pictures of one model (cached in `dir`): returns coingl's stdout. With
/// `IVRAY_COIN_GL_SGI=1`, coingl clamps diffuse colours to [0, 1] first, as SGI's Inventor
/// did (Coin wraps them around modulo 256 in 8 bits: toys/legoDog, furniture/table).
fn coin_render(coingl: &Path, scene: &Path, dir: &Path) -> Result<String, String> {
    let mut flags = vec!["--size", "256x256", "--bare", "--name", "coin"];
    if sgi() {
        flags.push("--clamp-diffuse");
    }
    let key = format!(
        "{}\n{}\n{}\n",
        tool_identity("coingl", "tools/coingl/coingl.cpp", coingl),
        stamp(scene),
        flags.join(" ")
    );
    let key_file = dir.join("coin.key");
    let out_file = dir.join("coin.stdout");
    if fs::read_to_string(&key_file).ok().as_deref() == Some(key.as_str())
        && COIN_FILES.iter().all(|f| dir.join(f).is_file())
    {
        if let Ok(s) = fs::read_to_string(&out_file) {
            return Ok(s);
        }
    }
    let _ = fs::remove_file(&key_file);
    let run = || {
        Command::new(coingl)
            .arg(scene)
            .arg("--out-dir")
            .arg(dir)
            .args(&flags)
            .output()
            .map_err(|e| format!("cannot run {}: {e}", coingl.display()))
    };
    let mut out = run()?;
    if !out.status.success() {
        // Once in a run of the samples, Xvfb refused a connection: one more try.
        std::thread::sleep(std::time::Duration::from_millis(500));
        out = run()?;
    }
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!(
            "coingl failed ({}): {}",
            out.status,
            err.lines().last().unwrap_or("")
        ));
    }
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    fs::write(&out_file, &stdout).map_err(|e| e.to_string())?;
    fs::write(&key_file, key).map_err(|e| e.to_string())?;
    Ok(stdout)
}

fn fmt3(v: &[f64; 3]) -> String {
    format!("{},{},{}", v[0], v[1], v[2])
}

/// Runs `ivray render` with `extra` camera flags over black and white into
/// `dir/STEM.{black,white}.ppm`; returns the two pictures.
fn ivray_pair(
    ivray: &Path,
    scene: &Path,
    camera: &[String],
    dir: &Path,
    stem: &str,
    log: &mut String,
) -> Result<(Rgb, Rgb), String> {
    let mut out = Vec::new();
    for (bg, name) in [("0,0,0", "black"), ("1,1,1", "white")] {
        let file = dir.join(format!("{stem}.{name}.ppm"));
        let _ = fs::remove_file(&file);
        let mut args: Vec<String> = vec![
            "render".into(),
            scene.display().to_string(),
            "-o".into(),
            file.display().to_string(),
            "--size".into(),
            format!("{SIZE}x{SIZE}"),
            "--background".into(),
            bg.into(),
            // scenes/chesschairs.iv includes the board by an IRIX path (coingl resolves it the
            // same way).
            "--allow-outside-includes".into(),
            "--quiet".into(),
            "--threads".into(),
            "1".into(),
        ];
        args.extend(camera.iter().cloned());
        let _ = writeln!(log, "{} {}", ivray.display(), args.join(" "));
        let o = Command::new(ivray)
            .args(&args)
            .output()
            .map_err(|e| format!("cannot run ivray: {e}"))?;
        if !o.status.success() {
            let err = String::from_utf8_lossy(&o.stderr);
            return Err(format!(
                "ivray failed: {}",
                err.lines().take(2).collect::<Vec<_>>().join(" | ")
            ));
        }
        out.push(read_ppm(&fs::read(&file).map_err(|e| format!("{e}"))?)?);
    }
    let white = out.pop().ok_or("no picture")?;
    let black = out.pop().ok_or("no picture")?;
    Ok((black, white))
}

/// One model's figures.
#[derive(Clone, Debug, Default)]
struct Row {
    model: String,
    error: Option<String>,
    coin_px: usize,
    ivray_px: usize,
    iou: f64,
    colour: Colour,
    iou_bare: f64,
    colour_bare: Colour,
    iou_default: f64,
    framing: Option<f64>,
    counts: (u32, u32, u32),
}

impl Row {
    fn pass_iou(&self) -> bool {
        self.error.is_none() && self.iou >= IOU_BAR
    }
    /// No shared pixel is no colour difference (simple/10by10.iv is seen edge-on: both
    /// pictures are empty); the silhouette bar catches pictures that share nothing.
    fn pass_colour(&self) -> bool {
        self.error.is_none() && self.colour.median.is_none_or(|m| m <= COLOUR_BAR)
    }
    /// A guess at why a model misses a bar, from the figures (look at MODEL.png to confirm).
    fn notes(&self) -> String {
        if let Some(e) = &self.error {
            return e.clone();
        }
        let mut n = Vec::new();
        let (text, lines, textures) = self.counts;
        let bare_ok = self.iou_bare >= IOU_BAR && !self.pass_iou();
        if !self.pass_iou() {
            if bare_ok {
                n.push("silhouette matches Coin without text/lines".to_string());
            }
            if self.ivray_px > self.coin_px + self.coin_px / 20 {
                n.push("ivray covers more".into());
            } else if self.coin_px > self.ivray_px + self.ivray_px / 20 {
                n.push("Coin covers more".into());
            }
        }
        if !self.pass_colour() && self.colour_bare.median.is_some_and(|m| m <= COLOUR_BAR) {
            n.push("colour matches Coin without textures/lines/text".into());
        }
        // The median passes when most of the picture agrees; a p90 this far off means a
        // whole part has another colour (a per-vertex colour bound differently, a texture).
        if let (true, Some(p)) = (self.pass_colour(), self.colour.p90) {
            if p >= 4.0 * COLOUR_BAR {
                n.push(format!("p90 {p:.0}: a part differs"));
            }
        }
        if let Some(b) = self.colour.brightness {
            if b > 1.1 {
                n.push(format!("ivray {:.0} % brighter", (b - 1.0) * 100.0));
            } else if b < 0.9 {
                n.push(format!("ivray {:.0} % darker", (1.0 - b) * 100.0));
            }
        }
        if let Some(f) = self.framing {
            if (f - 1.0).abs() > 0.02 {
                n.push(format!("default view ×{f:.2}"));
            }
        }
        if self.colour.shared == 0 {
            n.push("no pixel covered by both".into());
        }
        let mut has = Vec::new();
        if text > 0 {
            has.push(format!("{text} text"));
        }
        if lines > 0 {
            has.push(format!("{lines} line/point sets"));
        }
        if textures > 0 {
            has.push(format!("{textures} textures"));
        }
        if !has.is_empty() {
            n.push(format!("has {}", has.join(", ")));
        }
        n.join("; ")
    }
}

/// The side-by-side picture: Coin | ivray | difference | ivray's default view. In the
/// difference, pixels only Coin covers (beyond the slack) are red, only ivray cyan; shared
/// pixels show 4× the largest channel difference in grey.
fn side_by_side(
    coin: &Rgb,
    cm: &[bool],
    ivray: &Rgb,
    im: &[bool],
    default: Option<&Rgb>,
) -> Vec<u8> {
    let (w, h) = (coin.width, coin.height);
    let mut out = vec![0u8; w * 4 * h * 3];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let diff = if cm[i] && im[i] {
                let (c, v) = (coin.px(i), ivray.px(i));
                let d = (0..3).map(|k| c[k].abs_diff(v[k])).max().unwrap_or(0);
                let g = d.saturating_mul(4);
                [g, g, g]
            } else if cm[i] && !near(im, w, h, x, y) {
                [255, 40, 40]
            } else if im[i] && !near(cm, w, h, x, y) {
                [40, 255, 255]
            } else if cm[i] || im[i] {
                [70, 70, 110] // within the slack
            } else {
                [0, 0, 0]
            };
            let panels = [
                coin.px(i),
                ivray.px(i),
                diff,
                default.map_or([0, 0, 0], |d| d.px(i)),
            ];
            for (p, rgb) in panels.iter().enumerate() {
                let o = (y * w * 4 + p * w + x) * 3;
                out[o..o + 3].copy_from_slice(rgb);
            }
        }
    }
    out
}

fn write_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> Result<(), String> {
    let mut f = fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    ivray::output::write_png_rgb8(&mut f, w as u32, h as u32, rgb)
        .map_err(|e| format!("{}: {e}", path.display()))
}

fn check_model(
    ivray: &Path,
    coingl: &Path,
    models: &Path,
    scene: &Path,
    out: &Path,
) -> (Row, Option<(Rgb, Rgb)>) {
    let mut row = Row {
        model: model_name(models, scene),
        ..Row::default()
    };
    let dir = out.join(&row.model);
    let result = (|| -> Result<(Rgb, Rgb), String> {
        fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let stdout = coin_render(coingl, scene, &dir)?;
        row.counts = parse_counts(&stdout);
        let view = parse_view(&stdout)?;
        let read = |f: &str| -> Result<Rgb, String> {
            read_ppm(&fs::read(dir.join(f)).map_err(|e| format!("{f}: {e}"))?)
        };
        let (coin, coin_w) = (read(COIN_FILES[0])?, read(COIN_FILES[1])?);
        let (bare, bare_w) = (read(COIN_FILES[2])?, read(COIN_FILES[3])?);
        let cm = coverage(&coin, &coin_w)?;
        let bm = coverage(&bare, &bare_w)?;
        let mut log = String::new();
        let same_camera = vec![
            "--eye".to_string(),
            fmt3(&view.eye),
            "--look-at".into(),
            fmt3(&view.target),
            "--up".into(),
            fmt3(&view.up),
            "--fov".into(),
            format!("{}", view.fov_deg),
        ];
        let pair = ivray_pair(ivray, scene, &same_camera, &dir, "ivray", &mut log);
        let default = ivray_pair(ivray, scene, &[], &dir, "ivray.default", &mut log);
        let _ = fs::write(dir.join("ivray.commands"), &log);
        let (iv, iv_w) = pair?;
        if (iv.width, iv.height) != (coin.width, coin.height) {
            return Err("ivray's picture is not 256x256".into());
        }
        let im = coverage(&iv, &iv_w)?;
        let (w, h) = (coin.width, coin.height);
        row.coin_px = cm.iter().filter(|&&c| c).count();
        row.ivray_px = im.iter().filter(|&&c| c).count();
        row.iou = iou_slack(&cm, &im, w, h);
        row.colour = colour(&coin, &cm, &iv, &im);
        row.iou_bare = iou_slack(&bm, &im, w, h);
        row.colour_bare = colour(&bare, &bm, &iv, &im);
        let default_black = match default {
            Ok((db, dw)) => {
                let dm = coverage(&db, &dw)?;
                row.iou_default = iou_slack(&cm, &dm, w, h);
                let dpx = dm.iter().filter(|&&c| c).count();
                row.framing = (row.ivray_px > 0).then(|| (dpx as f64 / row.ivray_px as f64).sqrt());
                Some(db)
            }
            Err(_) => None,
        };
        let sheet = side_by_side(&coin, &cm, &iv, &im, default_black.as_ref());
        write_png(&out.join(format!("{}.png", row.model)), w * 4, h, &sheet)?;
        Ok((coin, iv))
    })();
    match result {
        Ok(pictures) => (row, Some(pictures)),
        Err(e) => {
            row.error = Some(e);
            (row, None)
        }
    }
}

/// All models' Coin | ivray pairs at half size in a grid, 6 pairs a row, sorted by name.
fn contact_sheet(pairs: &[(String, Rgb, Rgb)]) -> (usize, usize, Vec<u8>) {
    let half = SIZE / 2;
    let (cell_w, cell_h, cols) = (2 * half + 8, half + 8, 6);
    let rows = pairs.len().div_ceil(cols).max(1);
    let (w, h) = (cols * cell_w, rows * cell_h);
    let mut out = vec![40u8; w * h * 3];
    for (k, (_, coin, iv)) in pairs.iter().enumerate() {
        let (cx, cy) = ((k % cols) * cell_w + 4, (k / cols) * cell_h + 4);
        for (p, img) in [coin, iv].iter().enumerate() {
            for y in 0..half {
                for x in 0..half {
                    // A 2×2 box filter.
                    let mut s = [0u32; 3];
                    for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                        let (sx, sy) = (2 * x + dx, 2 * y + dy);
                        if sx < img.width && sy < img.height {
                            let px = img.px(sy * img.width + sx);
                            for c in 0..3 {
                                s[c] += u32::from(px[c]);
                            }
                        }
                    }
                    let o = ((cy + y) * w + cx + p * half + x) * 3;
                    for c in 0..3 {
                        out[o + c] = (s[c] / 4) as u8;
                    }
                }
            }
        }
    }
    (w, h, out)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

#[test]
#[ignore = "needs Coin3D (libcoin-dev), Xvfb and Mesa: run tools/coin-gl-diff.sh"]
fn picture_matches_coin_gl() {
    let root = workspace_root();
    let models = std::env::var_os("IVRAY_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(DEFAULT_MODELS));
    assert!(
        models.is_dir(),
        "sample models not found at {}: install inventor-data (or set IVRAY_MODELS)",
        models.display()
    );
    let coingl = std::env::var_os("IVRAY_COINGL")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/coingl/coingl"));
    assert!(
        coingl.is_file(),
        "coingl not found at {}: run tools/coingl/build.sh (needs libcoin-dev)",
        coingl.display()
    );
    assert!(
        std::env::var_os("DISPLAY").is_some(),
        "no DISPLAY: coingl draws through GLX; run tools/coin-gl-diff.sh (Xvfb)"
    );
    let ivray = std::env::var_os("IVRAY_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_ivray")));
    let out = std::env::var_os("IVRAY_COIN_GL_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            root.join(if sgi() {
                "target/coin-gl-sgi"
            } else {
                "target/coin-gl"
            })
        });
    fs::create_dir_all(&out).expect("cannot create the output folder");
    let filter: Vec<String> = std::env::var("IVRAY_COIN_GL_FILTER")
        .unwrap_or_default()
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    let files: Vec<PathBuf> = sample_files(&models)
        .into_iter()
        .filter(|f| {
            let name = model_name(&models, f);
            filter.is_empty() || filter.iter().any(|s| name.contains(s.as_str()))
        })
        .collect();
    assert!(!files.is_empty(), "no sample model matched");
    let jobs = std::env::var("IVRAY_COIN_GL_JOBS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));

    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(f) = files.get(k) else { break };
                let (row, pictures) = check_model(&ivray, &coingl, &models, f, &out);
                eprintln!(
                    "coin-gl: {:<32} IoU {:.4} colour {} {}",
                    row.model,
                    row.iou,
                    opt(row.colour.median, 0),
                    row.notes()
                );
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((row, pictures));
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by(|a, b| a.0.model.cmp(&b.0.model));

    let mut tsv = String::from(
        "model\tcoin_px\tivray_px\tiou\tcolour_median\tcolour_p90\tchannel_median\tbrightness\t\
         iou_bare\tcolour_median_bare\tiou_default_view\tframing_scale\tpass_iou\tpass_colour\t\
         notes\n",
    );
    let mut md = String::from(
        "| model | IoU | colour median | p90 | brightness | IoU bare | IoU default view | \
         framing | notes |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut pooled = [0u64; 256];
    let mut html = String::from(
        "<!doctype html><meta charset=utf-8><title>ivray against Coin's GL picture</title>\
         <style>body{font-family:sans-serif;background:#222;color:#ddd}td{padding:2px 6px}\
         img{image-rendering:pixelated}</style><h1>Coin | ivray | difference | ivray default \
         view</h1><p>difference: red = only Coin covers, cyan = only ivray, grey = 4× colour \
         difference</p><table>",
    );
    for (r, _) in &results {
        let _ = writeln!(
            tsv,
            "{}\t{}\t{}\t{:.4}\t{}\t{}\t{}\t{}\t{:.4}\t{}\t{:.4}\t{}\t{}\t{}\t{}",
            r.model,
            r.coin_px,
            r.ivray_px,
            r.iou,
            opt(r.colour.median, 0),
            opt(r.colour.p90, 0),
            opt(r.colour.channel_median, 0),
            opt(r.colour.brightness, 3),
            r.iou_bare,
            opt(r.colour_bare.median, 0),
            r.iou_default,
            opt(r.framing, 3),
            u8::from(r.pass_iou()),
            u8::from(r.pass_colour()),
            r.notes()
        );
        let mark = |ok: bool| if ok { "" } else { " ✗" };
        let _ = writeln!(
            md,
            "| {} | {:.4}{} | {}{} | {} | {} | {:.4} | {:.4} | {} | {} |",
            r.model,
            r.iou,
            mark(r.pass_iou()),
            opt(r.colour.median, 0),
            mark(r.pass_colour()),
            opt(r.colour.p90, 0),
            opt(r.colour.brightness, 2),
            r.iou_bare,
            r.iou_default,
            opt(r.framing, 2),
            r.notes().replace('|', "/")
        );
        for (k, n) in r.colour.hist.iter().enumerate() {
            pooled[k] += n;
        }
        let _ = write!(
            html,
            "<tr><td>{m}<br>IoU {:.4}<br>colour {}<br>{}</td><td><img src=\"{m}.png\" \
             width=1024 height=256></td></tr>",
            r.iou,
            opt(r.colour.median, 0),
            r.notes(),
            m = r.model
        );
    }
    html.push_str("</table>\n");
    fs::write(out.join("coin-gl.tsv"), &tsv).expect("cannot write coin-gl.tsv");
    fs::write(out.join("index.html"), &html).expect("cannot write index.html");
    fs::write(out.join("table.md"), &md).expect("cannot write table.md");
    let pairs: Vec<(String, Rgb, Rgb)> = results
        .iter()
        .filter_map(|(r, p)| p.clone().map(|(c, i)| (r.model.clone(), c, i)))
        .collect();
    let (sw, sh, sheet) = contact_sheet(&pairs);
    if let Err(e) = write_png(&out.join("sheet.png"), sw, sh, &sheet) {
        eprintln!("coin-gl: {e}");
    }

    let rows: Vec<&Row> = results.iter().map(|(r, _)| r).collect();
    let n = rows.len();
    let count = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(r)).count();
    let pass_iou = count(&|r| r.pass_iou());
    let pass_colour = count(&|r| r.pass_colour());
    let pass_both = count(&|r| r.pass_iou() && r.pass_colour());
    let pass_bare = count(&|r| r.error.is_none() && r.iou_bare >= IOU_BAR);
    let pass_bare_colour =
        count(&|r| r.error.is_none() && r.colour_bare.median.is_some_and(|m| m <= COLOUR_BAR));
    let pass_default = count(&|r| r.error.is_none() && r.iou_default >= IOU_BAR);
    let errors = count(&|r| r.error.is_some());
    let pct = |k: usize| 100.0 * k as f64 / n.max(1) as f64;
    let mut summary = String::new();
    let _ = writeln!(summary, "models: {n} ({errors} failed to render)");
    let _ = writeln!(
        summary,
        "IoU >= {IOU_BAR} (1 px slack), same camera:   {pass_iou}/{n} ({:.1} %)",
        pct(pass_iou)
    );
    let _ = writeln!(
        summary,
        "colour median <= {COLOUR_BAR}/255, same camera: {pass_colour}/{n} ({:.1} %)",
        pct(pass_colour)
    );
    let _ = writeln!(
        summary,
        "both:                                  {pass_both}/{n} ({:.1} %)",
        pct(pass_both)
    );
    let _ = writeln!(
        summary,
        "colour (largest channel difference) over all models' shared pixels: median {}, p90 {}",
        opt(quantile(&pooled, 0.5), 0),
        opt(quantile(&pooled, 0.9), 0)
    );
    let _ = writeln!(
        summary,
        "against Coin without text/lines/textures: IoU {pass_bare}/{n}, colour {pass_bare_colour}/{n}"
    );
    let _ = writeln!(
        summary,
        "ivray's own default view: IoU {pass_default}/{n} ({:.1} %)",
        pct(pass_default)
    );
    fs::write(out.join("summary.txt"), &summary).expect("cannot write summary.txt");
    eprint!("{summary}");
    eprintln!("coin-gl: wrote {}", out.join("coin-gl.tsv").display());
    let need = (SHARE_BAR * n as f64).ceil() as usize;
    assert!(
        pass_iou >= need && pass_colour >= need,
        "below the bars: IoU {pass_iou}/{n}, colour {pass_colour}/{n}, need {need} each"
    );
}

#[cfg(test)]
mod quick {
    use super::*;

    fn img(w: usize, h: usize, px: &[[u8; 3]]) -> Rgb {
        Rgb {
            width: w,
            height: h,
            data: px.iter().flatten().copied().collect(),
        }
    }

    #[test]
    fn ppm_header_with_comment_and_body() {
        let mut bytes = b"P6\n# made by hand\n2 1\n255\n".to_vec();
        bytes.extend_from_slice(&[1, 2, 3, 4, 5, 6]);
        let p = read_ppm(&bytes).expect("valid PPM");
        assert_eq!((p.width, p.height), (2, 1));
        assert_eq!(p.px(1), [4, 5, 6]);
        assert!(read_ppm(b"P6\n2 1\n255\n\x01\x02").is_err(), "short body");
        assert!(read_ppm(b"P3\n1 1\n255\n0 0 0").is_err(), "ASCII PPM");
    }

    #[test]
    fn coverage_from_black_and_white_backgrounds() {
        // Pixel 0: background. 1: an opaque black shape (black on both). 2: half-transparent
        // grey (differs from both backgrounds). 3: white shape seen over black only.
        let black = img(4, 1, &[[0, 0, 0], [0, 0, 0], [60, 60, 60], [255, 255, 255]]);
        let white = img(
            4,
            1,
            &[[255; 3], [0, 0, 0], [190, 190, 190], [255, 255, 255]],
        );
        assert_eq!(
            coverage(&black, &white).expect("same size"),
            vec![false, true, true, true]
        );
    }

    #[test]
    fn iou_with_one_pixel_of_slack() {
        let (w, h) = (8, 8);
        let square = |x0: usize, y0: usize, s: usize| {
            let mut m = vec![false; w * h];
            for y in y0..y0 + s {
                for x in x0..x0 + s {
                    m[y * w + x] = true;
                }
            }
            m
        };
        let a = square(1, 1, 4);
        assert_eq!(iou_slack(&a, &a, w, h), 1.0);
        // Shifted by one pixel: every pixel has a covered neighbour on the other side.
        assert_eq!(iou_slack(&a, &square(2, 1, 4), w, h), 1.0);
        // Shifted by two: columns 1 (only A) and 6 (only B) are unmatched; union 4×6 = 24.
        let two = iou_slack(&a, &square(3, 1, 4), w, h);
        assert!((two - (1.0 - 8.0 / 24.0)).abs() < 1e-12, "{two}");
        // One empty mask: nothing matches.
        assert_eq!(iou_slack(&a, &vec![false; w * h], w, h), 0.0);
        assert_eq!(iou_slack(&[false; 4], &[false; 4], 2, 2), 1.0);
    }

    #[test]
    fn colour_median_over_shared_pixels_only() {
        // Shared pixels 0–2 have largest channel differences {0, 10, 40}: median 10 (the 2nd
        // smallest), p90 40 (the 3rd). The nine channel differences are seven 0s, 10 and 40:
        // pooled median 0. Pixel 3 is covered by Coin only and must not count.
        let grey = [100, 100, 100];
        let coin = img(4, 1, &[grey, grey, grey, grey]);
        let iv = img(4, 1, &[grey, [110, 100, 100], [100, 100, 140], [250, 0, 0]]);
        let c = colour(&coin, &[true; 4], &iv, &[true, true, true, false]);
        assert_eq!(c.shared, 3);
        assert_eq!(c.median, Some(10.0));
        assert_eq!(c.p90, Some(40.0));
        assert_eq!(c.channel_median, Some(0.0));
        let b = c.brightness.expect("coin not black");
        assert!((b - 950.0 / 900.0).abs() < 1e-12, "{b}");
        let none = colour(&coin, &[false; 4], &iv, &[true; 4]);
        assert_eq!((none.median, none.brightness), (None, None));
    }

    #[test]
    fn quantiles_of_a_histogram() {
        let mut h = [0u64; 256];
        h[3] = 5;
        h[9] = 5;
        assert_eq!(quantile(&h, 0.5), Some(3.0));
        assert_eq!(quantile(&h, 0.51), Some(9.0));
        assert_eq!(quantile(&h, 1.0), Some(9.0));
        assert_eq!(quantile(&[0u64; 256], 0.5), None);
    }

    #[test]
    fn view_line_parsed() {
        let out = "bbox 0 0 0 1 1 1\nview size 256 256 eye 0.5 0.5 3.2 target 0.5 0.5 0 \
                   up 0 1 0 fov 45.0000013\nnodes text 2 lines 1 textures 0 drawstyles 0\n";
        let v = parse_view(out).expect("a view line");
        assert_eq!(v.eye, [0.5, 0.5, 3.2]);
        assert_eq!(v.target, [0.5, 0.5, 0.0]);
        assert_eq!(v.up, [0.0, 1.0, 0.0]);
        assert!((v.fov_deg - 45.0).abs() < 1e-5);
        assert_eq!(parse_counts(out), (2, 1, 0));
        assert!(parse_view("view size 1 1 eye 0 0\n").is_err());
    }
}
