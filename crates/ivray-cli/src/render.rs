//! `ivray render`: ray cast a scene to an image (and optional AOV images).

use crate::common::{self, parse_vec3, Failure, PrepareArgs, ReadArgs};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use ivray::output::{self, Aov};
use ivray::render::{
    self as core, Aovs, ColorMode, RenderControl, RenderSettings, SamplerKind, Shading, Window,
};
use ivray::CameraOverride;
use std::io::{IsTerminal, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Arguments of `ivray render`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scene file (`.iv`, ASCII, binary or gzip; VRML 1.0); `-` reads stdin.
    pub scene: PathBuf,
    /// Output image: .png (8-bit), .ppm, .exr or .pfm by extension; `-` writes PNG to stdout.
    /// Required unless --pixel is given.
    #[arg(short, long, value_name = "FILE", required_unless_present = "pixel")]
    pub output: Option<PathBuf>,
    /// Image size in pixels.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Samples per pixel (the regular sampler rounds up to a square number).
    #[arg(long, default_value_t = 1)]
    pub spp: u32,
    /// Sample placement within each pixel.
    #[arg(long, value_enum, default_value_t = SamplerArg::Regular)]
    pub sampler: SamplerArg,
    /// Seed of every random number (jittered and random samplers).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: one per core). The image does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Shading model: the full Inventor lighting equation (phong, p), recursive ray tracing
    /// with shadows, mirrors and glass (raytrace, r), or a diagnostic view (flat f, normal n,
    /// ambient a, depth d).
    #[arg(short = 's', long, value_enum, default_value_t = ShadingArg::Phong)]
    pub shading: ShadingArg,
    /// Raytrace: the deepest reflected or transmitted ray (camera rays have depth 0; at most
    /// 256).
    #[arg(long, value_name = "N", default_value_t = RenderSettings::DEFAULT_MAX_DEPTH, value_parser = parse_depth, allow_hyphen_values = true)]
    pub max_depth: u32,
    /// Raytrace: do not trace a secondary ray whose accumulated weight (product of
    /// reflectance and transparency along its path, largest channel) is below W; 0 traces
    /// every ray up to --max-depth.
    #[arg(long, value_name = "W", default_value_t = RenderSettings::DEFAULT_MIN_WEIGHT, value_parser = parse_weight, allow_hyphen_values = true)]
    pub min_weight: f32,
    /// Print the ray tree of pixel X,Y (0,0 the top left) under -s raytrace to stdout: every
    /// ray's kind, origin, direction, the node it hit, t, local colour, shadow transmittance
    /// per light, k_r, τ, η and the colour it returned. Without -o nothing is rendered.
    #[arg(long, value_name = "X,Y", value_parser = parse_pixel)]
    pub pixel: Option<(u32, u32)>,
    /// Extra image from the ray through each pixel centre: depth, normal, id or albedo, to an
    /// .exr or .pfm file (repeatable), e.g. `--aov depth=depth.exr`.
    #[arg(long = "aov", value_name = "KIND=FILE", value_parser = parse_aov)]
    pub aovs: Vec<(Aov, PathBuf)>,
    /// Colour encoding: display-referred (as Inventor's OpenGL showed it) or linear.
    #[arg(long, value_enum, default_value_t = ColorArg::Display)]
    pub color: ColorArg,
    /// Background colour as R,G,B in 0..1.
    #[arg(long, value_parser = parse_vec3, default_value = "0,0,0")]
    pub background: Vec3,
    #[command(flatten)]
    pub prepare: PrepareArgs,
    /// Render only shard I of N (0 ≤ I < N) into an .exr that records where it lies: the
    /// image's rows of 16-pixel tiles split into N runs as even as whole rows allow.
    /// `ivray merge` puts the shards together.
    #[arg(long, value_name = "I/N", value_parser = parse_tile, conflicts_with = "crop")]
    pub tile: Option<(u32, u32)>,
    /// Render only the pixels X0 ≤ x < X1, Y0 ≤ y < Y1 of the full image (0,0 the top left)
    /// into an .exr that records where they lie.
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_crop)]
    pub crop: Option<Window>,
    /// Render an orbit animation of N frames around the view-all target (azimuth
    /// --azimuth + 360°·i/N for frame i); -o and --aov paths need a frame number, `%04d` or
    /// `%d`, e.g. `-o frame_%04d.png`.
    #[arg(long, value_name = "N", value_parser = parse_frames)]
    pub frames: Option<u32>,
    /// With --frames: render only frame I, or frames A to B (inclusive, `A-B`), so that a
    /// scheduler can split the animation by frame.
    #[arg(long, value_name = "I|A-B", value_parser = parse_frame_range, requires = "frames")]
    pub frame: Option<(u32, u32)>,
    /// Progress on stderr: a bar (when stderr is a terminal), JSON lines for schedulers and
    /// tools (`start`, `progress`, `end` objects, one a line), or none.
    #[arg(long, value_enum, default_value_t = ProgressArg::Bar)]
    pub progress: ProgressArg,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print per-phase times, counts and Mrays/s to stderr.
    #[arg(long)]
    pub stats: bool,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Progress reports, as given on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgressArg {
    Bar,
    Json,
    None,
}

/// Sample placement, as given on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum SamplerArg {
    Regular,
    Jittered,
    Random,
}

/// Shading models, as given on the command line (each with the one-letter name of the
/// course's `ivray -s MODEL`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShadingArg {
    #[value(alias = "f")]
    Flat,
    #[value(alias = "n")]
    Normal,
    #[value(alias = "a")]
    Ambient,
    #[value(alias = "p")]
    Phong,
    #[value(alias = "d")]
    Depth,
    /// Recursive ray tracing: shadows, reflection, refraction.
    #[value(alias = "r")]
    Raytrace,
}

/// Colour encodings, as given on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ColorArg {
    Display,
    Linear,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WIDTHxHEIGHT, found `{s}`"))?;
    let w: u32 = w.trim().parse().map_err(|_| format!("bad width `{w}`"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("bad height `{h}`"))?;
    if w == 0 || h == 0 {
        return Err("width and height must be at least 1".into());
    }
    Ok((w, h))
}

fn parse_depth(s: &str) -> Result<u32, String> {
    let d: u32 = s
        .trim()
        .parse()
        .map_err(|_| format!("expected a whole number ≥ 0, found `{s}`"))?;
    if d > RenderSettings::MAX_DEPTH_LIMIT {
        return Err(format!("at most {} (found {d})", RenderSettings::MAX_DEPTH_LIMIT));
    }
    Ok(d)
}

fn parse_weight(s: &str) -> Result<f32, String> {
    let w: f32 = s.trim().parse().map_err(|_| format!("bad number `{s}`"))?;
    if !(w.is_finite() && w >= 0.0) {
        return Err(format!("the weight must be a finite number ≥ 0, found `{s}`"));
    }
    Ok(w)
}

fn parse_pixel(s: &str) -> Result<(u32, u32), String> {
    let (x, y) = s.split_once(',').ok_or_else(|| format!("expected X,Y, found `{s}`"))?;
    let x: u32 = x.trim().parse().map_err(|_| format!("bad pixel column `{x}`"))?;
    let y: u32 = y.trim().parse().map_err(|_| format!("bad pixel row `{y}`"))?;
    Ok((x, y))
}

fn parse_tile(s: &str) -> Result<(u32, u32), String> {
    let (i, n) = s.split_once('/').ok_or_else(|| format!("expected I/N, found `{s}`"))?;
    let i: u32 = i.trim().parse().map_err(|_| format!("bad shard index `{i}`"))?;
    let n: u32 = n.trim().parse().map_err(|_| format!("bad shard count `{n}`"))?;
    if n == 0 {
        return Err("the shard count N must be at least 1".into());
    }
    if i >= n {
        return Err(format!("shard {i} of {n} does not exist: I runs from 0 to {}", n - 1));
    }
    Ok((i, n))
}

fn parse_crop(s: &str) -> Result<Window, String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [x0, y0, x1, y1] = parts[..] else {
        return Err(format!("expected X0,Y0,X1,Y1, found `{s}`"));
    };
    let num = |p: &str| -> Result<u32, String> {
        p.trim().parse().map_err(|_| format!("bad pixel bound `{p}` in `{s}`"))
    };
    let w = Window {
        x0: num(x0)?,
        y0: num(y0)?,
        x1: num(x1)?,
        y1: num(y1)?,
    };
    if w.x0 >= w.x1 || w.y0 >= w.y1 {
        return Err(format!("the crop `{s}` is empty: it needs X0 < X1 and Y0 < Y1"));
    }
    Ok(w)
}

fn parse_frames(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("expected a number of frames ≥ 1, found `{s}`")),
    }
}

fn parse_frame_range(s: &str) -> Result<(u32, u32), String> {
    let num = |p: &str| -> Result<u32, String> {
        p.trim().parse().map_err(|_| format!("bad frame number `{p}` in `{s}`"))
    };
    let (a, b) = match s.split_once('-') {
        Some((a, b)) => (num(a)?, num(b)?),
        None => {
            let i = num(s)?;
            (i, i)
        }
    };
    if a > b {
        return Err(format!("the frame range `{s}` is empty: it needs A ≤ B"));
    }
    Ok((a, b))
}

fn parse_aov(s: &str) -> Result<(Aov, PathBuf), String> {
    let (kind, file) = s.split_once('=').ok_or_else(|| format!("expected KIND=FILE, found `{s}`"))?;
    let aov = match kind {
        "depth" => Aov::Depth,
        "normal" => Aov::Normal,
        "id" => Aov::Id,
        "albedo" => Aov::Albedo,
        _ => return Err(format!("unknown AOV `{kind}`: expected depth, normal, id or albedo")),
    };
    Ok((aov, PathBuf::from(file)))
}

/// Renders the scene as the arguments say.
///
/// # Errors
/// A [`Failure`] naming what stopped the render: the scene, the camera, the image size or the
/// output file.
pub fn run(args: &Args) -> Result<(), Failure> {
    let (width, height) = args.size;
    // Output paths are checked first, so that a typo does not cost a whole render.
    if let Some(out) = &args.output {
        if args.pixel.is_some() && common::is_dash(out) {
            return Err(Failure(
                "--pixel prints the ray tree to stdout, so the image cannot go there too: give -o a file name".into(),
            ));
        }
        output::check_color_path(out).map_err(|e| Failure(e.to_string()))?;
    }
    for (aov, path) in &args.aovs {
        output::aov_format(*aov, path).map_err(|e| Failure(e.to_string()))?;
    }
    let window = shard_window(args)?;
    let frames = frame_list(args)?;
    if args.frames.is_some() && args.prepare.eye.is_some() {
        return Err(Failure(
            "--frames orbits the camera around the view-all target, so it takes --azimuth and \
             --elevation but not --eye"
                .into(),
        ));
    }
    if let Some(out) = &args.output {
        // A shard records its window, which only EXR can; a frame needs its number in the name.
        let all = std::iter::once(out).chain(args.aovs.iter().map(|(_, p)| p));
        for path in all {
            let exr = output::ImageFormat::from_path(path).ok() == Some(output::ImageFormat::Exr);
            if window.is_some() && !exr {
                return Err(Failure(
                    output::OutputError::WindowNeedsExr { path: path.clone() }.to_string(),
                ));
            }
            if args.frames.is_some() && !common::is_dash(path) {
                frame_path(path, 0, "the output")?;
            }
        }
    }
    let t0 = Instant::now();
    let loaded = common::load(&args.scene, &args.read)?;
    let read_time = t0.elapsed();

    let opts = args.prepare.options(&args.read);
    let scene_path = (!common::is_dash(&args.scene)).then_some(args.scene.as_path());
    let prepared = ivray::prepare(&loaded.doc, scene_path, &opts, width as f32 / height as f32)
        .map_err(|e| Failure(e.to_string()))?;
    for w in &prepared.warnings {
        eprintln!("warning: {w}");
    }

    let settings = RenderSettings {
        width,
        height,
        spp: args.spp,
        sampler: match args.sampler {
            SamplerArg::Regular => SamplerKind::Regular,
            SamplerArg::Jittered => SamplerKind::Jittered,
            SamplerArg::Random => SamplerKind::Random,
        },
        seed: args.seed,
        threads: args.threads,
        shading: match args.shading {
            ShadingArg::Flat => Shading::Flat,
            ShadingArg::Normal => Shading::Normal,
            ShadingArg::Ambient => Shading::Ambient,
            ShadingArg::Phong => Shading::Phong,
            ShadingArg::Depth => Shading::Depth,
            ShadingArg::Raytrace => Shading::Raytrace,
        },
        background: args.background,
        color: match args.color {
            ColorArg::Display => ColorMode::Display,
            ColorArg::Linear => ColorMode::Linear,
        },
        aovs: Aovs {
            depth: args.aovs.iter().any(|(a, _)| *a == Aov::Depth),
            normal: args.aovs.iter().any(|(a, _)| *a == Aov::Normal),
            id: args.aovs.iter().any(|(a, _)| *a == Aov::Id),
            albedo: args.aovs.iter().any(|(a, _)| *a == Aov::Albedo),
        },
        max_depth: args.max_depth,
        min_weight: args.min_weight,
    };

    if let Some((x, y)) = args.pixel {
        if args.shading != ShadingArg::Raytrace {
            eprintln!("note: --pixel prints the ray tree of -s raytrace (the tree is traced with it)");
        }
        let traced = core::trace_pixel(&prepared.scene, &prepared.camera, &settings, x, y)
            .map_err(|e| Failure(e.to_string()))?;
        let text = crate::raytree::format(&traced, &settings, (x, y), &|i| {
            prepared.instance_label(&loaded.doc, i)
        });
        let mut out = std::io::stdout().lock();
        match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
            // `ivray render … --pixel X,Y | head` closes the pipe early: not an error.
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                return Err(Failure(format!("cannot write the ray tree to stdout: {e}")));
            }
            _ => {}
        }
    }
    let Some(output_path) = args.output.as_ref() else {
        return Ok(());
    };
    let job = Job {
        args,
        prepared: &prepared,
        output: output_path,
        window,
        frames: &frames,
        read_time,
    };
    job.run(settings)
}

/// Which frames to render: `(index, count)` of an orbit, or `None` for the one still frame.
fn frame_list(args: &Args) -> Result<Vec<Option<(u32, u32)>>, Failure> {
    let Some(n) = args.frames else {
        return Ok(vec![None]);
    };
    let (a, b) = args.frame.unwrap_or((0, n - 1));
    if b >= n {
        return Err(Failure(format!(
            "--frame {}: the animation has {n} frames, numbered 0 to {}",
            if a == b { a.to_string() } else { format!("{a}-{b}") },
            n - 1
        )));
    }
    Ok((a..=b).map(|i| Some((i, n))).collect())
}

/// The part of the image `--tile` or `--crop` asks for (`None`: all of it).
fn shard_window(args: &Args) -> Result<Option<Window>, Failure> {
    let (width, height) = args.size;
    if let Some((i, n)) = args.tile {
        let w = Window::shard(i, n, width, height).ok_or_else(|| {
            Failure(format!(
                "--tile {i}/{n}: shards are whole rows of 16-pixel tiles, and a \
                 {height}-pixel-tall image has {rows} of them, so N can be at most {rows}",
                rows = Window::tile_rows(height)
            ))
        })?;
        return Ok(Some(w));
    }
    if let Some(w) = args.crop {
        if !w.fits(width, height) {
            return Err(Failure(format!(
                "--crop {},{},{},{} reaches past the {width}×{height} image \
                 (X1 ≤ {width}, Y1 ≤ {height})",
                w.x0, w.y0, w.x1, w.y1
            )));
        }
        return Ok(Some(w));
    }
    Ok(None)
}

/// `pattern` with its frame number (`%d` or `%0Nd`, once) replaced by `frame`.
///
/// # Errors
/// A [`Failure`] when the pattern has no frame number, or more than one.
fn frame_path(pattern: &Path, frame: u32, flag: &str) -> Result<PathBuf, Failure> {
    let text = pattern.to_string_lossy();
    let mut found: Option<(usize, usize, usize)> = None; // (start, end, width)
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let mut j = i + 1;
            while j < bytes.len() && bytes[j].is_ascii_digit() {
                j += 1;
            }
            if bytes.get(j) == Some(&b'd') {
                let width = text[i + 1..j].parse::<usize>().unwrap_or(0);
                if found.is_some() {
                    return Err(Failure(format!(
                        "{flag} `{text}` has more than one frame number (%d): give it one"
                    )));
                }
                if width > 9 {
                    return Err(Failure(format!(
                        "{flag} `{text}`: a frame number is at most 9 digits wide"
                    )));
                }
                found = Some((i, j + 1, width));
                i = j;
            }
        }
        i += 1;
    }
    let Some((start, end, width)) = found else {
        return Err(Failure(format!(
            "--frames writes one file a frame, so {flag} `{text}` needs a frame number: %04d \
             (zero-padded to 4 digits) or %d, e.g. frame_%04d.png"
        )));
    };
    Ok(PathBuf::from(format!(
        "{}{frame:0width$}{}",
        &text[..start],
        &text[end..]
    )))
}

/// Where an interrupted render of `path` is written: `NAME.partial.EXT` beside it, so that a
/// file under the name asked for is always a finished image (schedulers and make test for
/// it). Standard output stays standard output.
fn partial_path(path: &Path) -> PathBuf {
    if common::is_dash(path) {
        return path.to_path_buf();
    }
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    match path.extension() {
        Some(ext) => path.with_file_name(format!("{stem}.partial.{}", ext.to_string_lossy())),
        None => path.with_file_name(format!("{stem}.partial")),
    }
}

/// FNV-1a, 64-bit: a stable hash (the standard library's may change between releases), for
/// the fingerprint shards are matched by.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The fingerprint of one image: everything that decides its pixels (settings but threads and
/// which AOVs, the camera, the scene's box and sizes), so shards of one image share it and
/// shards of different renders (another scene, flag, size or frame) do not.
fn render_id(settings: &RenderSettings, camera: &core::Camera, prepared: &ivray::Prepared) -> u64 {
    let key = RenderSettings {
        threads: None,
        aovs: Aovs::default(),
        ..settings.clone()
    };
    let text = format!(
        "ivray shard 1|{key:?}|{camera:?}|{:?}|{:?}",
        prepared.scene_box,
        prepared.scene.stats()
    );
    fnv1a(text.as_bytes())
}

/// Stops a render on SIGINT or SIGTERM: the first sets the flag (the render writes what it
/// has), a second ends the process at once with 128 + the signal's number, as a shell reports
/// a process killed by it.
fn stop_on_signals() -> Result<Arc<AtomicBool>, Failure> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        // Registered first, so it sees the flag as it was before this signal set it.
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&stop))
            .and_then(|_| signal_hook::flag::register(sig, Arc::clone(&stop)))
            .map_err(|e| Failure(format!("cannot install the signal handlers: {e}")))?;
    }
    Ok(stop)
}

/// One JSON object on a line of stderr (one `write` call, so lines of threads don't mix).
fn json_line(value: &serde_json::Value) {
    let mut line = value.to_string();
    line.push('\n');
    // Progress that cannot be written (stderr closed) is not worth stopping a render for.
    let _ = std::io::stderr().lock().write_all(line.as_bytes());
}

/// `--progress json` lines of one frame: `progress` whenever the whole percentage done grows.
struct JsonProgress {
    frame: Option<u32>,
    total: u64,
    start: Instant,
    done: AtomicU64,
    /// The last whole percentage printed.
    printed: Mutex<u64>,
}

impl JsonProgress {
    fn add(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        let percent = (done * 100).checked_div(self.total).unwrap_or(100);
        let Ok(mut printed) = self.printed.lock() else { return };
        if percent > *printed {
            *printed = percent;
            json_line(&serde_json::json!({
                "event": "progress",
                "frame": self.frame,
                "pixels_done": done,
                "pixels": self.total,
                "elapsed_s": self.start.elapsed().as_secs_f64(),
            }));
        }
    }
}

/// A render of one or more frames, and the outputs it writes.
struct Job<'a> {
    args: &'a Args,
    prepared: &'a ivray::Prepared,
    output: &'a Path,
    window: Option<Window>,
    frames: &'a [Option<(u32, u32)>],
    read_time: std::time::Duration,
}

impl Job<'_> {
    fn run(&self, settings: RenderSettings) -> Result<(), Failure> {
        let args = self.args;
        let (width, height) = args.size;
        let stop = stop_on_signals()?;
        let aspect = width as f32 / height as f32;
        let json = args.progress == ProgressArg::Json;
        for (k, &frame) in self.frames.iter().enumerate() {
            if stop.load(Ordering::Relaxed) {
                let left = self.frames.len() - k;
                return Err(Failure(format!(
                    "interrupted: {k} frames written, {left} not rendered"
                )));
            }
            let camera = match frame {
                Some((i, n)) => {
                    let over = CameraOverride {
                        // f64: 360·i/N exactly rounded once, the same in every process.
                        azimuth: Some(
                            args.prepare.azimuth.unwrap_or(0.0)
                                + (360.0 * f64::from(i) / f64::from(n)) as f32,
                        ),
                        elevation: args.prepare.elevation,
                        eye: None,
                        look_at: None,
                        up: None,
                        fov_deg: args.prepare.fov,
                    };
                    self.prepared
                        .camera_for(&over, aspect)
                        .map_err(|e| Failure(e.to_string()))?
                }
                None => self.prepared.camera,
            };
            let (out, aovs) = self.paths(frame.map(|f| f.0))?;
            let window = self.window.unwrap_or(Window::full(width, height));
            let pixels = window.pixels();
            let frame_no = frame.map(|f| f.0);
            if json {
                json_line(&serde_json::json!({
                    "event": "start",
                    "frame": frame_no,
                    "frames": frame.map(|f| f.1),
                    "width": width,
                    "height": height,
                    "window": [window.x0, window.y0, window.x1, window.y1],
                    "pixels": pixels,
                    "output": out.to_string_lossy(),
                }));
            }
            let show_bar = !args.quiet
                && args.progress == ProgressArg::Bar
                && std::io::stderr().is_terminal();
            let bar = if !show_bar {
                ProgressBar::hidden()
            } else {
                let bar = ProgressBar::new(pixels);
                bar.set_style(
                    ProgressStyle::with_template(
                        "{spinner} [{elapsed_precise}] {wide_bar} {percent}% eta {eta} {msg}",
                    )
                        .unwrap_or_else(|_| ProgressStyle::default_bar()),
                );
                if let Some((i, n)) = frame {
                    bar.set_message(format!("frame {i} of {n}"));
                }
                bar
            };
            let reporter = JsonProgress {
                frame: frame_no,
                total: pixels,
                start: Instant::now(),
                done: AtomicU64::new(0),
                printed: Mutex::new(0),
            };
            let progress = |n: u64| {
                bar.inc(n);
                if json {
                    reporter.add(n);
                }
            };
            let control = RenderControl {
                window: self.window,
                cancel: &stop,
                progress: &progress,
            };
            let region = core::render_region(&self.prepared.scene, &camera, &settings, &control)
                .map_err(|e| Failure(e.to_string()))?;
            bar.finish_and_clear();
            let frame_img = &region.frame;
            if k == 0 && frame_img.stats.spp != frame_img.stats.requested_spp {
                eprintln!(
                    "note: --spp {} rounded up to {} for the regular sampler (a k×k grid)",
                    frame_img.stats.requested_spp, frame_img.stats.spp
                );
            }
            let complete = region.is_complete();
            let placement = output::Placement {
                window: region.window,
                full_width: region.full_width,
                full_height: region.full_height,
                render_id: self.window.map(|_| render_id(&settings, &camera, self.prepared)),
                partial: (!complete).then_some((region.tiles_done, region.tiles_total)),
            };
            let final_path = |p: &Path| if complete { p.to_path_buf() } else { partial_path(p) };
            let t_write = Instant::now();
            let out_path = final_path(&out);
            let mut written = vec![out_path.clone()];
            output::save_color_at(frame_img, &placement, &out_path, &mut std::io::stdout().lock())
                .map_err(|e| Failure(e.to_string()))?;
            for (aov, path) in &aovs {
                let path = final_path(path);
                output::save_aov_at(frame_img, *aov, &placement, &path)
                    .map_err(|e| Failure(e.to_string()))?;
                written.push(path);
            }
            let write_time = t_write.elapsed();
            let done = region.tiles_done;
            let done_pixels = if complete { pixels } else { reporter.done.load(Ordering::Relaxed) };
            if json {
                json_line(&serde_json::json!({
                    "event": "end",
                    "frame": frame_no,
                    "status": if complete { "done" } else { "interrupted" },
                    "pixels_done": done_pixels,
                    "pixels": pixels,
                    "tiles_done": done,
                    "tiles": region.tiles_total,
                    "elapsed_s": reporter.start.elapsed().as_secs_f64(),
                    "outputs": written.iter().map(|p| p.to_string_lossy()).collect::<Vec<_>>(),
                }));
            }
            if args.stats {
                self.print_stats(frame_img, write_time);
            }
            if !complete {
                let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
                return Err(Failure(format!(
                    "interrupted: {done} of {} tiles were rendered and written, partial (the \
                     others black, depth +inf, id -1), to {}",
                    region.tiles_total,
                    names.join(", ")
                )));
            }
        }
        Ok(())
    }

    /// The colour and AOV paths of frame `frame` (the paths as given for a still).
    fn paths(&self, frame: Option<u32>) -> Result<(PathBuf, Vec<(Aov, PathBuf)>), Failure> {
        let name = |p: &Path, flag: &str| match frame {
            Some(i) if !common::is_dash(p) => frame_path(p, i, flag),
            _ => Ok(p.to_path_buf()),
        };
        let out = name(self.output, "-o")?;
        let aovs = self
            .args
            .aovs
            .iter()
            .map(|(aov, p)| Ok((*aov, name(p, "--aov")?)))
            .collect::<Result<Vec<_>, Failure>>()?;
        Ok((out, aovs))
    }

    fn print_stats(&self, frame: &core::Frame, write_time: std::time::Duration) {
        let prepared = self.prepared;
        let (width, height) = (frame.width, frame.height);
        let read_time = self.read_time;
        let s = prepared.scene.stats();
        let st = &frame.stats;
        let secs = st.render_time.as_secs_f64();
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        eprintln!("phase      time");
        eprintln!("read     {:8.1} ms", ms(read_time + prepared.timings.read));
        eprintln!("lower    {:8.1} ms", ms(prepared.timings.lower));
        eprintln!("bvh      {:8.1} ms", ms(prepared.timings.build));
        eprintln!("render   {:8.1} ms", secs * 1e3);
        eprintln!("write    {:8.1} ms", ms(write_time));
        eprintln!(
            "instances {} ({} analytic, {} mesh), meshes {}, triangles {} unique / {} placed, {} degenerate skipped",
            s.instances, s.analytic_instances, s.mesh_instances, s.meshes, s.triangles_unique, s.triangles_instanced, s.degenerate_triangles
        );
        let (lo, hi) = prepared.scene_box;
        eprintln!(
            "scene box ({}, {}, {}) to ({}, {}, {}), size {} × {} × {} (what view-all frames)",
            lo.x,
            lo.y,
            lo.z,
            hi.x,
            hi.y,
            hi.z,
            hi.x - lo.x,
            hi.y - lo.y,
            hi.z - lo.z
        );
        eprintln!(
            "camera: {}; {}×{} px, {} spp ({:?}), {} threads; colour {}",
            prepared.camera_source,
            width,
            height,
            st.spp,
            st.sampler,
            st.threads,
            output::color_mode_name(st.color_mode)
        );
        let rate = |n: u64| if secs > 0.0 { n as f64 / secs / 1e6 } else { 0.0 };
        eprintln!("rays {} in {:.3} s: {:.2} Mrays/s", st.rays, secs, rate(st.rays));
        let c = &st.ray_counts;
        if c.shadow + c.reflected + c.transmitted > 0 {
            eprintln!(
                "  primary {} ({:.2} M/s), shadow {} ({:.2} M/s), reflected {} ({:.2} M/s), transmitted {} ({:.2} M/s) (rates over the whole render time)",
                c.primary,
                rate(c.primary),
                c.shadow,
                rate(c.shadow),
                c.reflected,
                rate(c.reflected),
                c.transmitted,
                rate(c.transmitted)
            );
        }
    }
}
