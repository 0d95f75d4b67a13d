//! Lowering: an Inventor [`Document`] becomes a flat [`render::SceneDesc`].
//!
//! The graph is traversed depth first with a state stack, the way Coin's and SGI's actions do it
//! (spec §4.1): `Separator` pushes and pops everything, `Group`, `Switch` and `File` leak their
//! state to later siblings, `TransformSeparator` saves only the model matrix. Every shape reached
//! becomes one [`render::Instance`]; a polygonal shape reached again (through `USE`) with the same
//! geometry-affecting state reuses the mesh built the first time.
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let doc = inventor::parse(
//!     b"#Inventor V2.1 ascii\n\
//!       Separator { Material { diffuseColor 1 0 0 } Translation { translation 0 0 -5 } Cube { } }",
//!     &Default::default(),
//! )?;
//! let lowered = ivray::lower(&doc, &ivray::LowerOptions::default())?;
//! assert_eq!(lowered.desc.instances.len(), 1);
//! assert_eq!(lowered.stats.instances, 1);
//! # Ok(())
//! # }
//! ```

mod bbox;
mod budget;
mod camera;
mod env;
mod fields;
mod kinds;
mod lines;
mod normals;
mod nurbs;
mod shapes;
mod state;
mod text;
mod texture;
mod texture_file;
mod traverse;
mod triangulate;
mod xform;

use glam::Vec3;
use inventor::{Document, NodeId};
use render::{Camera, Light, LightKind, SceneDesc};

pub use env::{read_env, EnvFile};
pub use texture_file::{decode_sgi, load_texture_files, read_image, Decoded, TextureFileLimits};

/// Limits and choices for [`lower`].
#[derive(Clone, Debug)]
pub struct LowerOptions {
    /// Most instances the scene may expand to (USE chains and Arrays multiply). Checked before
    /// expanding, from an upper bound computed over the graph.
    pub max_instances: u64,
    /// Most triangles stored in meshes (instanced copies are free). Checked before each mesh is
    /// built.
    pub max_triangles: u64,
    /// Most node visits of the traversal: a wide `USE` fan-out of nodes that draw nothing must
    /// not hang the lowering either.
    pub max_node_visits: u64,
    /// The viewer's headlight (direction in camera space); `None` turns it off. The default is
    /// [`LowerOptions::default_headlight`]; an `.env` file's headlight ([`EnvFile::headlight`])
    /// replaces it.
    pub headlight: Option<Light>,
    /// Segments per knot span (in u and in v) when tessellating a NURBS surface of degree ≥ 2.
    /// 32 keeps the facets of a teapot patch invisible at 1024×1024.
    pub nurbs_segments: u32,
    /// What an IndexedFaceSet polygon with fewer than three indices (`a, -1` or an empty
    /// `-1, -1`) does to the polygons after it.
    pub short_polygons: ShortPolygons,
    /// Draw text (Text2, Text3, AsciiText). `false` leaves text out as if it were not in the
    /// file (no box either): pictures without labels, and comparisons with implementations
    /// whose fonts differ (`tools/coin-diff.sh`).
    pub text: bool,
}

/// The two readings of a face-set polygon with fewer than three indices. They differ only
/// when more polygons follow it; among the sample models only `buildings/Barcelona.iv` has
/// such a polygon (an empty `-1, -1` before its floor and most of its walls).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ShortPolygons {
    /// SGI Inventor's rule (spec §4.6): the polygon is skipped, still counts in the face
    /// counter, and the polygons after it are drawn.
    #[default]
    Skip,
    /// Coin3D's rule (its rendering and its ray picking): the face set ends at the first
    /// polygon with fewer than three indices; nothing after it is drawn.
    EndFaceSet,
}

impl LowerOptions {
    /// The SGI viewer's headlight: white, intensity 1, direction (0.2, −0.2, −0.9798) in camera
    /// space (spec §4.13).
    pub fn default_headlight() -> Light {
        Light {
            kind: LightKind::Directional {
                direction: Vec3::new(0.2, -0.2, -0.979_795_9),
            },
            color: Vec3::ONE,
        }
    }
}

impl Default for LowerOptions {
    fn default() -> Self {
        LowerOptions {
            max_instances: 5_000_000,
            max_triangles: 50_000_000,
            max_node_visits: 100_000_000,
            headlight: Some(LowerOptions::default_headlight()),
            nurbs_segments: 32,
            short_polygons: ShortPolygons::Skip,
            text: true,
        }
    }
}

/// Counts gathered while lowering (shown by `ivray info` and the renderer's stats).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LowerStats {
    /// Surface shape nodes reached by the traversal (a `USE`d shape counts each time), including
    /// those not drawn because of their DrawStyle.
    pub shape_visits: u64,
    /// Instances emitted.
    pub instances: u64,
    /// Distinct (shape node, geometry-affecting state) pairs among the instances: analytic
    /// primitives included, so `legoDog.iv` has 4.
    pub unique_shapes: u64,
    /// Meshes stored in [`SceneDesc::meshes`].
    pub unique_meshes: u64,
    /// Triangles stored in meshes.
    pub triangles: u64,
    /// Triangles drawn, counting each instance of a mesh.
    pub triangles_rendered: u64,
    /// NURBS surfaces tessellated (each once per distinct state).
    pub nurbs_surfaces: u64,
    /// Degenerate items dropped: zero-area triangles, triangles with NaN or infinite
    /// coordinates, shapes with a singular transform or nothing left to draw.
    pub degenerate_skipped: u64,
    /// Shapes not drawn because the DrawStyle was INVISIBLE (or LINES/POINTS for the few
    /// kinds that have no wireframe yet: NURBS surfaces and 3D text).
    pub drawstyle_skipped: u64,
    /// Curve and marker shapes reached (never drawn).
    pub non_surface_skipped: u64,
    /// Line segments and points handed to the overlay (LineSet, IndexedLineSet, PointSet and
    /// shapes under DrawStyle LINES or POINTS).
    pub overlay_primitives: u64,
    /// Light sets in [`SceneDesc::light_sets`].
    pub light_sets: u64,
    /// Scene lights (not the headlight) over all light sets, distinct.
    pub lights: u64,
}

/// The result of [`lower`].
#[derive(Clone, Debug)]
pub struct Lowered {
    /// Meshes, materials, light sets, instances, environment and headlight.
    pub desc: SceneDesc,
    /// The first camera in traversal order (Switches honoured), its model matrix applied.
    /// `None` means the caller should compute a viewer-style view-all (spec §4.13).
    pub camera: Option<Camera>,
    /// Each distinct warning once, in the order first met, with a count when it repeats.
    pub warnings: Vec<String>,
    /// Counts gathered while lowering.
    pub stats: LowerStats,
    /// Where each instance came from: entry `i` describes `desc.instances[i]` (and so the
    /// instance index a ray hit reports). Node ids, not strings: 12 bytes an instance.
    pub instance_sources: Vec<InstanceSource>,
    /// The scene's box as Inventor's SoGetBoundingBoxAction computes it (`[min, max]` in
    /// world space): every shape's own box kept in its space and merged the way SGI and Coin
    /// merge them, drawn or not. This is what the viewer's view-all frames; it is larger
    /// than the box of the triangles when parts are rotated. `None` when no shape has a box.
    pub view_box: Option<(Vec3, Vec3)>,
    /// Textures whose image is a file (Texture2 `filename`): lowering does no I/O, so each
    /// has a placeholder in `desc.textures` until [`load_texture_files`] reads it.
    pub texture_files: Vec<TextureFile>,
}

/// A texture to read from a file ([`Lowered::texture_files`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TextureFile {
    /// Its slot in [`SceneDesc::textures`].
    pub id: render::TextureId,
    /// The `filename` as written.
    pub name: String,
    /// The Texture2 node (its source file is where the name is resolved from).
    pub node: NodeId,
}

/// The scene-graph provenance of one instance, for tools that name what a ray hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct InstanceSource {
    /// The shape node that was drawn (for a ShapeKit drawing its default Cube, the kit).
    pub shape: NodeId,
    /// The nearest node above the shape on the traversal path that has a DEF name, if any.
    /// The path is the one this instance was reached by, so a shape `USE`d under two named
    /// groups names a different group for each of its instances. Writer-made `+n` names do
    /// not count ([`inventor::Node::name`]).
    pub named_ancestor: Option<NodeId>,
}

impl InstanceSource {
    /// A short human label: `Sphere "ball"` when the shape has a DEF name, else
    /// `Cube in Separator "table"` with its nearest named ancestor, else just the class
    /// (`Cone`). `None` when the ids do not belong to `doc` (a different document).
    ///
    /// ```
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let doc = inventor::parse(
    ///     b"#Inventor V2.1 ascii\nDEF table Separator { Cube { } DEF ball Sphere { } } Cone { }",
    ///     &Default::default(),
    /// )?;
    /// let lowered = ivray::lower(&doc, &ivray::LowerOptions::default())?;
    /// let labels: Vec<String> = lowered
    ///     .instance_sources
    ///     .iter()
    ///     .filter_map(|s| s.label(&doc))
    ///     .collect();
    /// assert_eq!(labels, ["Cube in Separator \"table\"", "Sphere \"ball\"", "Cone"]);
    /// # Ok(())
    /// # }
    /// ```
    pub fn label(&self, doc: &Document) -> Option<String> {
        let shape = doc.nodes.get(self.shape.index())?;
        if let Some(name) = shape.name() {
            return Some(format!("{} \"{name}\"", shape.class));
        }
        let ancestor = match self.named_ancestor {
            Some(id) => Some(doc.nodes.get(id.index())?),
            None => None,
        };
        Some(match ancestor.and_then(|a| Some((a, a.name()?))) {
            Some((a, name)) => format!("{} in {} \"{name}\"", shape.class, a.class),
            None => shape.class.to_string(),
        })
    }
}

/// Why a scene could not be lowered.
#[derive(Clone, Debug, PartialEq)]
pub enum LowerError {
    /// Expanding the scene would exceed a budget of [`LowerOptions`].
    TooLarge {
        /// What was counted: "instances", "triangles" or "node visits".
        what: &'static str,
        /// How many the scene needs (at least; an upper bound for instances).
        needed: u64,
        /// The limit set in [`LowerOptions`].
        limit: u64,
    },
    /// Nothing drawable was reached. The message says what was skipped.
    NoGeometry {
        /// "the scene has no surfaces to render: …".
        message: String,
    },
    /// A node is reachable from itself (a `USE` inside its own `DEF`).
    Cycle {
        /// The node's class.
        class: String,
        /// Its DEF name, if it has one.
        name: Option<String>,
    },
    /// The graph nests deeper than the traversal allows (long `USE` chains).
    TooDeep {
        /// The deepest path followed.
        limit: usize,
    },
    /// A SceneViewer environment file that is not one (spec §4.13).
    NotAnEnvFile {
        /// What is missing.
        reason: String,
    },
}

impl std::fmt::Display for LowerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LowerError::TooLarge {
                what,
                needed,
                limit,
            } => write!(
                f,
                "the scene is too large: it would need {needed} {what}, more than the limit of \
                 {limit}"
            ),
            LowerError::NoGeometry { message } => write!(f, "{message}"),
            LowerError::Cycle { class, name } => match name {
                Some(n) => write!(
                    f,
                    "the node {class} \"{n}\" contains itself (USE inside its DEF)"
                ),
                None => write!(f, "a {class} node contains itself"),
            },
            LowerError::TooDeep { limit } => {
                write!(f, "the scene graph nests deeper than {limit} levels")
            }
            LowerError::NotAnEnvFile { reason } => {
                write!(f, "not a SceneViewer environment file: {reason}")
            }
        }
    }
}

impl std::error::Error for LowerError {}

/// Lowers an Inventor scene graph into a render scene description.
///
/// Shapes become instances (analytic primitives stay analytic; polygonal shapes and NURBS
/// surfaces become shared meshes), property nodes become materials, lights become light sets,
/// and the first camera reached is returned separately. Texture images given by file name are
/// listed in [`Lowered::texture_files`] for [`load_texture_files`].
///
/// # Errors
/// [`LowerError::TooLarge`] when a budget of `opts` would be exceeded (checked before
/// expanding), [`LowerError::NoGeometry`] when nothing drawable is reached,
/// [`LowerError::Cycle`] and [`LowerError::TooDeep`] for graphs that cannot be traversed.
pub fn lower(doc: &Document, opts: &LowerOptions) -> Result<Lowered, LowerError> {
    traverse::run(doc, opts)
}
