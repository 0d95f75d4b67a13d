//! `ivray render`: ray cast a scene to an image (and optional AOV images).

use crate::common::{self, Failure, ReadArgs};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use ivray::output::{self, Aov};
use ivray::render::{self as core, Aovs, ColorMode, RenderSettings, SamplerKind, Shading};
use ivray::{CameraOverride, PrepareOptions, ShortPolygons};
use std::io::{IsTerminal, Write as _};
use std::path::PathBuf;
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
    /// SceneViewer environment file: camera, Environment, lights and headlight.
    #[arg(short = 'e', long = "env", value_name = "FILE.env")]
    pub env: Option<PathBuf>,
    /// Orbit the camera around the view-all target: degrees about the vertical axis.
    #[arg(long, allow_hyphen_values = true)]
    pub azimuth: Option<f32>,
    /// Orbit the camera around the view-all target: degrees above the horizon.
    #[arg(long, allow_hyphen_values = true)]
    pub elevation: Option<f32>,
    /// Eye position X,Y,Z (looks at --look-at, or the scene's centre).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<Vec3>,
    /// Point to look at, X,Y,Z (with --eye).
    #[arg(long = "look-at", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub look_at: Option<Vec3>,
    /// Up direction X,Y,Z (with --eye; default 0,1,0).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub up: Option<Vec3>,
    /// Full vertical field of view in degrees (perspective cameras).
    #[arg(long)]
    pub fov: Option<f32>,
    /// Turn the viewer's headlight off.
    #[arg(long)]
    pub no_headlight: bool,
    /// Never cull back faces, whatever ShapeHints say (as ray picking does).
    #[arg(long)]
    pub no_cull: bool,
    /// An IndexedFaceSet polygon with fewer than 3 indices (e.g. an empty `-1, -1`): `skip` it
    /// and draw the polygons after it (SGI Inventor), or `end` the face set there (Coin3D).
    #[arg(long, value_enum, default_value_t = ShortPolygonsArg::Skip)]
    pub short_polygons: ShortPolygonsArg,
    /// Leave out text (Text2, Text3, AsciiText), as if it were not in the file.
    #[arg(long)]
    pub no_text: bool,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print per-phase times, counts and Mrays/s to stderr.
    #[arg(long)]
    pub stats: bool,
    #[command(flatten)]
    pub read: ReadArgs,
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

/// Readings of a short face-set polygon, as given on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ShortPolygonsArg {
    Skip,
    End,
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

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z, found `{s}`"));
    }
    let mut v = [0.0f32; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p.trim().parse().map_err(|_| format!("bad number `{p}` in `{s}`"))?;
        if !slot.is_finite() {
            return Err(format!("`{p}` is not a finite number"));
        }
    }
    Ok(Vec3::from(v))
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
    let t0 = Instant::now();
    let loaded = common::load(&args.scene, &args.read)?;
    let read_time = t0.elapsed();

    let mut opts = PrepareOptions {
        read: args.read.options(),
        env: args.env.clone(),
        camera: CameraOverride {
            azimuth: args.azimuth,
            elevation: args.elevation,
            eye: args.eye,
            look_at: args.look_at,
            up: args.up,
            fov_deg: args.fov,
        },
        no_cull: args.no_cull,
        ..PrepareOptions::default()
    };
    if args.no_headlight {
        opts.lower.headlight = None;
    }
    opts.lower.text = !args.no_text;
    opts.lower.short_polygons = match args.short_polygons {
        ShortPolygonsArg::Skip => ShortPolygons::Skip,
        ShortPolygonsArg::End => ShortPolygons::EndFaceSet,
    };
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

    let bar = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new(u64::from(width) * u64::from(height));
        bar.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {wide_bar} {percent}% eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar
    };
    let frame = core::render(&prepared.scene, &prepared.camera, &settings, &|n| bar.inc(n))
        .map_err(|e| Failure(e.to_string()))?;
    bar.finish_and_clear();
    if frame.stats.spp != frame.stats.requested_spp {
        eprintln!(
            "note: --spp {} rounded up to {} for the regular sampler (a k×k grid)",
            frame.stats.requested_spp, frame.stats.spp
        );
    }

    let t_write = Instant::now();
    output::save_color(&frame, output_path, &mut std::io::stdout().lock()).map_err(|e| Failure(e.to_string()))?;
    for (aov, path) in &args.aovs {
        output::save_aov(&frame, *aov, path).map_err(|e| Failure(e.to_string()))?;
    }
    let write_time = t_write.elapsed();

    if args.stats {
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
    Ok(())
}
