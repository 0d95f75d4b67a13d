//! What the subcommands share: the read options, the scene-preparing flags of `render` and
//! `view`, loading a scene from a path or stdin, warnings, and the error type that `main`
//! prints.

use glam::Vec3;
use ivray::inventor::{self, Document, ReadOptions};
use ivray::{CameraOverride, PrepareOptions, ShortPolygons};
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

/// How `render` and `view` prepare the scene they read: the camera, the environment file,
/// the headlight, culling and what lowering keeps.
#[derive(clap::Args, Debug, Clone)]
pub struct PrepareArgs {
    /// SceneViewer environment file: camera, Environment, lights and headlight.
    #[arg(short = 'e', long = "env", value_name = "FILE.env")]
    pub env: Option<PathBuf>,
    /// Orbit the camera around the view-all target: degrees about the vertical axis. These
    /// camera flags give `view` the camera its page starts with.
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
}

impl PrepareArgs {
    /// The camera these flags ask for.
    pub fn camera(&self) -> CameraOverride {
        CameraOverride {
            azimuth: self.azimuth,
            elevation: self.elevation,
            eye: self.eye,
            look_at: self.look_at,
            up: self.up,
            fov_deg: self.fov,
        }
    }

    /// The library's options for preparing a scene read with `read`.
    pub fn options(&self, read: &ReadArgs) -> PrepareOptions {
        let mut opts = PrepareOptions {
            read: read.options(),
            env: self.env.clone(),
            camera: self.camera(),
            no_cull: self.no_cull,
            ..PrepareOptions::default()
        };
        if self.no_headlight {
            opts.lower.headlight = None;
        }
        opts.lower.text = !self.no_text;
        opts.lower.short_polygons = match self.short_polygons {
            ShortPolygonsArg::Skip => ShortPolygons::Skip,
            ShortPolygonsArg::End => ShortPolygons::EndFaceSet,
        };
        opts
    }
}

/// Readings of a short face-set polygon, as given on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ShortPolygonsArg {
    Skip,
    End,
}

/// A finite vector `X,Y,Z` from the command line.
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z, found `{s}`"));
    }
    let mut v = [0.0f32; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p
            .trim()
            .parse()
            .map_err(|_| format!("bad number `{p}` in `{s}`"))?;
        if !slot.is_finite() {
            return Err(format!("`{p}` is not a finite number"));
        }
    }
    Ok(Vec3::from(v))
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
