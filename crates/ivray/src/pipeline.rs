//! The facade's one-call path: a scene file (and optionally a SceneViewer `.env` file) to a
//! built [`render::Scene`] and the camera to render it with.
//!
//! ```no_run
//! use ivray::{prepare_file, PrepareOptions};
//! let prepared = prepare_file("scene.iv".as_ref(), &PrepareOptions::default(), 1.0).unwrap();
//! let settings = render::RenderSettings { width: 256, height: 256, ..Default::default() };
//! let frame = render::render(&prepared.scene, &prepared.camera, &settings, &|_| {}).unwrap();
//! assert_eq!(frame.color.len(), 256 * 256);
//! ```

use crate::lower::{
    lower, read_env, EnvFile, InstanceSource, LowerError, LowerOptions, LowerStats,
};
use glam::Vec3;
use inventor::{Document, ParseError, ReadOptions};
use render::{Camera, CameraError, Projection, Scene, SceneError, Sidedness};
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Everything that can stop a scene from reaching the renderer, each with its facts.
#[derive(Debug)]
pub enum Error {
    /// The scene or env file could not be read.
    Parse(ParseError),
    /// The scene could not be lowered (too large, no geometry, not an env file...).
    Lower {
        path: Option<PathBuf>,
        error: LowerError,
    },
    /// The acceleration structures could not be built.
    Scene(SceneError),
    /// The camera (from the file or the command line) is singular.
    Camera(CameraError),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Parse(e) => write!(f, "{}", e.report()),
            Error::Lower {
                path: Some(p),
                error,
            } => write!(f, "{}: {error}", p.display()),
            Error::Lower { path: None, error } => write!(f, "{error}"),
            Error::Scene(e) => write!(f, "{e}"),
            Error::Camera(e) => write!(f, "camera: {e}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<ParseError> for Error {
    fn from(e: ParseError) -> Self {
        Error::Parse(e)
    }
}

impl From<SceneError> for Error {
    fn from(e: SceneError) -> Self {
        Error::Scene(e)
    }
}

impl From<CameraError> for Error {
    fn from(e: CameraError) -> Self {
        Error::Camera(e)
    }
}

/// A camera given by the user instead of the file's or the viewer's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CameraOverride {
    /// Orbit around the view-all target: degrees about world +y (from +z towards +x).
    pub azimuth: Option<f32>,
    /// Orbit around the view-all target: degrees above the horizon.
    pub elevation: Option<f32>,
    /// Eye position; with `look_at` (default: the view-all target) and `up` (default +y).
    pub eye: Option<Vec3>,
    pub look_at: Option<Vec3>,
    pub up: Option<Vec3>,
    /// Full vertical field of view in degrees (perspective).
    pub fov_deg: Option<f32>,
}

/// How to read, lower and view a scene.
#[derive(Clone, Debug, Default)]
pub struct PrepareOptions {
    pub read: ReadOptions,
    pub lower: LowerOptions,
    /// A SceneViewer environment file: camera, Environment, lights and headlight (§4.13).
    pub env: Option<PathBuf>,
    pub camera: CameraOverride,
    /// Never cull back faces (what ray picking does), whatever ShapeHints say.
    pub no_cull: bool,
}

/// Wall-clock time of each phase before rendering.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    pub read: Duration,
    pub lower: Duration,
    pub build: Duration,
}

/// A scene ready to render.
pub struct Prepared {
    pub scene: Scene,
    pub camera: Camera,
    /// Where the camera came from: "scene", "env file", "view all", "command line".
    pub camera_source: &'static str,
    /// The lowering's warnings (each once, with a count); [`prepare_file`] adds the reader's
    /// (with [`prepare`], they are in the document).
    pub warnings: Vec<String>,
    pub stats: LowerStats,
    pub timings: Timings,
    /// Where each instance of the scene came from, indexed like the instance numbers the
    /// renderer reports ([`crate::Lowered::instance_sources`]); see [`Prepared::instance_label`].
    pub instance_sources: Vec<InstanceSource>,
    /// The scene box `[min, max]` the view-all frames ([`crate::Lowered::view_box`], or the
    /// BVH's box when the lowering has none).
    pub scene_box: (Vec3, Vec3),
    /// The env file's camera, else the scene's first: what [`Prepared::camera_for`] starts
    /// from when no eye is given.
    pub file_camera: Option<Camera>,
}

impl Prepared {
    /// The camera for another view of the same prepared scene, chosen by the rules `prepare`
    /// used for [`Prepared::camera`] (`over`'s eye, else the file's camera, else the view-all
    /// of [`Prepared::scene_box`]; an orbit turns it about the view-all target) for an image
    /// of aspect ratio `aspect`. Lets one loaded scene render many views (orbits, a viewer,
    /// animation frames) without being read, lowered or built again.
    ///
    /// # Errors
    /// [`Error::Camera`] for a degenerate eye/look-at/up or orbit.
    pub fn camera_for(&self, over: &CameraOverride, aspect: f32) -> Result<Camera, Error> {
        let (min, max) = self.scene_box;
        let (camera, _) = choose_camera(self.file_camera, None, over, min, max, aspect)?;
        Ok(camera)
    }

    /// Names instance `instance` (as a ray hit reports it) by its node in `doc`, the document
    /// this scene was prepared from: `Sphere "ball"` (the shape's DEF name), `Cube in Separator
    /// "table"` (its nearest named ancestor on the path that reached it) or `Cone` (nothing
    /// named). An instance number out of range, or a `doc` the ids do not fit, gives
    /// `instance N (unknown)`.
    pub fn instance_label(&self, doc: &Document, instance: u32) -> String {
        self.instance_sources
            .get(instance as usize)
            .and_then(|s| s.label(doc))
            .unwrap_or_else(|| format!("instance {instance} (unknown)"))
    }
}

/// Reads `path` and prepares it, for an image of aspect ratio `aspect` (width / height; the
/// viewer's view-all depends on it).
///
/// # Errors
/// [`Error`] for a file that cannot be read or lowered, a scene with nothing to draw, or a
/// singular camera.
pub fn prepare_file(path: &Path, opts: &PrepareOptions, aspect: f32) -> Result<Prepared, Error> {
    let start = Instant::now();
    let doc = inventor::read_file(path, &opts.read)?;
    let read = start.elapsed();
    let mut prepared = prepare(&doc, Some(path), opts, aspect)?;
    prepared.timings.read += read;
    prepared.warnings.extend(
        doc.warnings
            .iter()
            .map(|w| format!("{}: {}", w.location, w.message)),
    );
    Ok(prepared)
}

/// Prepares a document already read (`path` names it in messages). The reader's warnings stay
/// in `doc.warnings`.
///
/// # Errors
/// As [`prepare_file`].
pub fn prepare(
    doc: &Document,
    path: Option<&Path>,
    opts: &PrepareOptions,
    aspect: f32,
) -> Result<Prepared, Error> {
    let mut timings = Timings::default();
    let start = Instant::now();
    let env = match &opts.env {
        Some(env_path) => {
            let env_doc = inventor::read_file(env_path, &opts.read)?;
            let env = read_env(&env_doc).map_err(|error| Error::Lower {
                path: Some(env_path.clone()),
                error,
            })?;
            Some(env)
        }
        None => None,
    };
    timings.read = start.elapsed();

    let start = Instant::now();
    let mut lower_opts = opts.lower.clone();
    if let Some(env) = &env {
        lower_opts.headlight = env.headlight;
    }
    let lowered = lower(doc, &lower_opts).map_err(|error| Error::Lower {
        path: path.map(Path::to_path_buf),
        error,
    })?;
    let mut desc = lowered.desc;
    // Texture files are read the way includes are, after the (I/O-free) lowering.
    let texture_warnings =
        crate::lower::load_texture_files(&mut desc, &lowered.texture_files, doc, &opts.read);
    if let Some(EnvFile {
        environment,
        lights,
        ..
    }) = &env
    {
        if let Some(e) = environment {
            desc.environment = *e;
        }
        // The viewer's extra lights sit above the scene, so they reach every shape.
        if !lights.is_empty() {
            if desc.light_sets.is_empty() {
                desc.light_sets.push(Vec::new());
            }
            for set in &mut desc.light_sets {
                set.extend_from_slice(lights);
            }
        }
    }
    if opts.no_cull {
        for inst in &mut desc.instances {
            if inst.sidedness == Sidedness::CullBack {
                inst.sidedness = Sidedness::TwoSided;
            }
        }
    }
    timings.lower = start.elapsed();

    let start = Instant::now();
    let scene = Scene::build(desc)?;
    timings.build = start.elapsed();

    // The viewer frames the box of the bounding-box action; the BVH's box is the fallback.
    let bounds = scene.bounds();
    let (min, max) = lowered
        .view_box
        .filter(|(lo, hi)| lo.is_finite() && hi.is_finite())
        .unwrap_or((bounds.min, bounds.max));
    let file_camera = env.as_ref().and_then(|e| e.camera).or(lowered.camera);
    let (camera, camera_source) = choose_camera(
        env.as_ref().and_then(|e| e.camera),
        lowered.camera,
        &opts.camera,
        min,
        max,
        aspect,
    )?;
    Ok(Prepared {
        scene,
        camera,
        camera_source,
        warnings: lowered
            .warnings
            .into_iter()
            .chain(texture_warnings)
            .collect(),
        stats: lowered.stats,
        timings,
        instance_sources: lowered.instance_sources,
        scene_box: (min, max),
        file_camera,
    })
}

/// The camera to use: the command line's, else the env file's, else the scene's first camera,
/// else the viewer's view-all of the scene box. An orbit turns the chosen camera about the
/// view-all target.
fn choose_camera(
    env_camera: Option<Camera>,
    scene_camera: Option<Camera>,
    over: &CameraOverride,
    min: Vec3,
    max: Vec3,
    aspect: f32,
) -> Result<(Camera, &'static str), Error> {
    let (target, _) = render::bounding_sphere(min, max);
    let fov = over.fov_deg.map(|d| d.to_radians());
    if let Some(eye) = over.eye {
        let projection = Projection::Perspective {
            height_angle: fov.unwrap_or(std::f32::consts::FRAC_PI_4),
        };
        let cam = Camera::look_at(
            eye,
            over.look_at.unwrap_or(target),
            over.up.unwrap_or(Vec3::Y),
            projection,
        )?;
        return Ok((cam.auto_clip(min, max), "command line"));
    }
    let (mut cam, mut source) = match (env_camera, scene_camera) {
        (Some(c), _) => (c, "env file"),
        (None, Some(c)) => (c, "scene"),
        (None, None) => {
            let projection = Projection::Perspective {
                height_angle: fov.unwrap_or(std::f32::consts::FRAC_PI_4),
            };
            (Camera::view_all(min, max, projection, aspect), "view all")
        }
    };
    if let (Some(f), Projection::Perspective { .. }) = (fov, cam.projection) {
        cam.projection = Projection::Perspective { height_angle: f };
        source = "command line";
    }
    if over.azimuth.is_some() || over.elevation.is_some() {
        // Orbit at the view-all distance so that the whole scene stays in view.
        let base = Camera::view_all(min, max, cam.projection, aspect);
        cam = base.orbit(
            target,
            over.azimuth.unwrap_or(0.0),
            over.elevation.unwrap_or(0.0),
        )?;
        source = "command line";
    }
    Ok((cam, source))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prepared(src: &str) -> (Document, Prepared) {
        let text = format!("#Inventor V2.1 ascii\n{src}");
        let doc = inventor::parse(text.as_bytes(), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("test scene does not parse: {e}"));
        let p = prepare(&doc, None, &PrepareOptions::default(), 1.0)
            .unwrap_or_else(|e| panic!("prepare failed: {e}"));
        (doc, p)
    }

    #[test]
    fn instance_labels_name_the_shape_or_its_nearest_named_ancestor() {
        let (doc, p) = prepared(
            "DEF table Separator {
               Separator { Cube { } }
               DEF ball Sphere { }
               DEF leg Group { DEF inner Separator { Cylinder { } } }
             }
             Cone { }
             DEF shared Separator { Translation { translation 3 0 0 } } # no shape: no instance
             DEF left Separator { USE shared DEF piece Separator { Sphere { radius 0.5 } } }
             DEF right Group { USE piece }
             DEF +0 Separator { Cube { } }
             DEF kit ShapeKit { }
             Thing { fields [ SFNode alternateRep ] alternateRep Cone { } }",
        );
        let labels: Vec<String> = (0..p.instance_sources.len() as u32)
            .map(|i| p.instance_label(&doc, i))
            .collect();
        assert_eq!(
            labels,
            [
                "Cube in Separator \"table\"",
                "Sphere \"ball\"",
                "Cylinder in Separator \"inner\"",
                "Cone",
                "Sphere in Separator \"piece\"",
                "Sphere in Separator \"piece\"",
                // A writer-made `+0` is not a name.
                "Cube",
                "ShapeKit \"kit\"",
                "Cone",
            ]
        );
        assert_eq!(p.instance_sources.len(), p.stats.instances as usize);
        // Through a USE the ancestor is the path's: `piece` is reached under `left` and
        // under `right`, and both instances name `piece` (the nearest); the shape is the same
        // node.
        assert_eq!(p.instance_sources[4].shape, p.instance_sources[5].shape);
        assert_eq!(p.instance_label(&doc, 9), "instance 9 (unknown)");
        assert_eq!(
            p.instance_label(&doc, u32::MAX),
            "instance 4294967295 (unknown)"
        );
        // A document the ids do not belong to never panics.
        assert_eq!(
            p.instance_label(&Document::default(), 0),
            "instance 0 (unknown)"
        );
    }

    #[test]
    fn camera_for_gives_the_camera_prepare_would_choose() {
        let text = "#Inventor V2.1 ascii\nSeparator { Cube { } Translation { translation 4 0 0 } Sphere { } }";
        let doc = inventor::parse(text.as_bytes(), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("test scene does not parse: {e}"));
        let views = [
            CameraOverride::default(),
            CameraOverride {
                azimuth: Some(30.0),
                elevation: Some(-20.0),
                ..CameraOverride::default()
            },
            CameraOverride {
                eye: Some(Vec3::new(1.0, 2.0, 9.0)),
                fov_deg: Some(30.0),
                ..CameraOverride::default()
            },
        ];
        let base = prepare(&doc, None, &PrepareOptions::default(), 1.5)
            .unwrap_or_else(|e| panic!("prepare failed: {e}"));
        for over in views {
            let opts = PrepareOptions {
                camera: over,
                ..PrepareOptions::default()
            };
            let direct = prepare(&doc, None, &opts, 1.5)
                .unwrap_or_else(|e| panic!("prepare failed: {e}"))
                .camera;
            let again = base
                .camera_for(&over, 1.5)
                .unwrap_or_else(|e| panic!("camera_for failed: {e}"));
            assert_eq!(format!("{direct:?}"), format!("{again:?}"), "{over:?}");
        }
        // A view differs from another: the orbit is not ignored.
        let turned = base
            .camera_for(&views[1], 1.5)
            .unwrap_or_else(|e| panic!("camera_for failed: {e}"));
        assert_ne!(format!("{:?}", base.camera), format!("{turned:?}"));
        // The file's own camera is kept when no eye is given.
        let with_cam =
            "#Inventor V2.1 ascii\nSeparator { PerspectiveCamera { position 0 0 20 } Cube { } }";
        let doc = inventor::parse(with_cam.as_bytes(), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("test scene does not parse: {e}"));
        let p = prepare(&doc, None, &PrepareOptions::default(), 1.0)
            .unwrap_or_else(|e| panic!("prepare failed: {e}"));
        let again = p
            .camera_for(&CameraOverride::default(), 1.0)
            .unwrap_or_else(|e| panic!("camera_for failed: {e}"));
        assert_eq!(format!("{:?}", p.camera), format!("{again:?}"));
    }

    #[test]
    fn the_named_ancestor_follows_the_path_of_each_use() {
        let (doc, p) = prepared(
            "DEF pawn Separator { Sphere { } }
             DEF white Separator { Separator { USE pawn } }
             DEF black Group { Separator { Cone { } } }
             Separator { Cube { } }
             DEF box Separator { DEF lid Cube { } }",
        );
        let ancestor = |i: usize| {
            p.instance_sources[i]
                .named_ancestor
                .and_then(|id| doc.node(id).name())
        };
        assert_eq!(ancestor(0), Some("pawn"));
        assert_eq!(ancestor(1), Some("pawn"));
        assert_eq!(ancestor(2), Some("black"));
        assert_eq!(ancestor(3), None);
        assert_eq!(p.instance_label(&doc, 2), "Cone in Group \"black\"");
        assert_eq!(doc.node(p.instance_sources[3].shape).class, "Cube");
        // A named shape's ancestor is the named node above it, not the shape itself.
        assert_eq!(ancestor(4), Some("box"));
        assert_eq!(p.instance_label(&doc, 4), "Cube \"lid\"");
    }
}
