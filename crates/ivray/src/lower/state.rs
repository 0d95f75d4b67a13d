//! The traversal state (spec §4.1): what property nodes set and shapes read.
//!
//! Lists are borrowed from the document, never copied: a `Separator` push is a cheap clone.
//! Each list remembers the node that set it ([`Src`]), which is how the mesh cache recognises
//! the same geometry reached again through `USE` (the document is immutable, so the same
//! setting node always means the same values).

use glam::{DMat4, Vec3};
use render::Light;
use std::rc::Rc;

/// The node that set a state element, or [`DEFAULT_SRC`] for the built-in default.
pub(crate) type Src = u32;
pub(crate) const DEFAULT_SRC: Src = u32::MAX;

static ORIGIN: [[f32; 3]; 1] = [[0.0; 3]];
static AMBIENT: [[f32; 3]; 1] = [[0.2; 3]];
static DIFFUSE: [[f32; 3]; 1] = [[0.8; 3]];
static BLACK: [[f32; 3]; 1] = [[0.0; 3]];
static SHININESS: [f32; 1] = [0.2];
static ZERO: [f32; 1] = [0.0];

/// How shapes map materials or normals to their parts (spec §4.7). DEFAULT and NONE are mapped
/// when read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Binding {
    Overall,
    PerPart,
    PerPartIndexed,
    PerFace,
    PerFaceIndexed,
    PerVertex,
    PerVertexIndexed,
}

impl Binding {
    /// Parses a MaterialBinding/NormalBinding enum name; DEFAULT and NONE give `default`.
    pub fn from_name(name: &str, default: Binding) -> Option<Binding> {
        Some(match name {
            "OVERALL" => Binding::Overall,
            "PER_PART" => Binding::PerPart,
            "PER_PART_INDEXED" => Binding::PerPartIndexed,
            "PER_FACE" => Binding::PerFace,
            "PER_FACE_INDEXED" => Binding::PerFaceIndexed,
            "PER_VERTEX" => Binding::PerVertex,
            "PER_VERTEX_INDEXED" => Binding::PerVertexIndexed,
            "DEFAULT" | "NONE" => default,
            _ => return None,
        })
    }
}

/// The current coordinates: Coordinate3 points, or Coordinate4 homogeneous points.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Coords<'a> {
    V3(&'a [[f32; 3]]),
    V4(&'a [[f32; 4]]),
}

impl Coords<'_> {
    pub fn len(&self) -> usize {
        match self {
            Coords::V3(p) => p.len(),
            Coords::V4(p) => p.len(),
        }
    }

    /// Point `i` in 3D (Coordinate4 divided by w; w = 0 gives a non-finite point, which the
    /// mesh builder drops). `i` must be in range.
    pub fn point(&self, i: usize) -> Vec3 {
        match self {
            Coords::V3(p) => Vec3::from(p[i]),
            Coords::V4(p) => {
                let [x, y, z, w] = p[i];
                Vec3::new(x / w, y / w, z / w)
            }
        }
    }

    /// Point `i` as homogeneous (x, y, z, w), for NURBS control points.
    pub fn homogeneous(&self, i: usize) -> [f64; 4] {
        match self {
            Coords::V3(p) => {
                let [x, y, z] = p[i];
                [x as f64, y as f64, z as f64, 1.0]
            }
            Coords::V4(p) => {
                let [x, y, z, w] = p[i];
                [x as f64, y as f64, z as f64, w as f64]
            }
        }
    }
}

/// Diffuse colours: Material/BaseColor RGB, or PackedColor/orderedRGBA 0xRRGGBBAA (which
/// carry their own opacity).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Diffuse<'a> {
    Rgb(&'a [[f32; 3]]),
    Packed(&'a [u32]),
}

/// The material lists of the state. Only diffuse and transparency are indexed by bindings.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MaterialState<'a> {
    pub ambient: &'a [[f32; 3]],
    pub diffuse: Diffuse<'a>,
    pub specular: &'a [[f32; 3]],
    pub emissive: &'a [[f32; 3]],
    pub shininess: &'a [f32],
    pub transparency: &'a [f32],
    pub diffuse_src: Src,
    pub transparency_src: Src,
}

/// A material colour channel or transparency as OpenGL 1.x takes it: clamped to [0, 1] when
/// it is specified, before any lighting (so `diffuseColor 1.7` lights like 1, as SGI's and
/// Coin's viewers show it: toys/legoDog.iv). NaN becomes 0.
pub(crate) fn unit(x: f32) -> f32 {
    if x.is_nan() {
        0.0
    } else {
        x.clamp(0.0, 1.0)
    }
}

/// Unpacks 0xRRGGBBAA into colour and transparency (1 − alpha).
pub(crate) fn unpack(c: u32) -> [f32; 4] {
    let ch = |s: u32| ((c >> s) & 0xff) as f32 / 255.0;
    [ch(24), ch(16), ch(8), 1.0 - ch(0)]
}

impl MaterialState<'_> {
    /// Number of entries a binding may index (the diffuse list decides, spec §4.4).
    pub fn len(&self) -> usize {
        match self.diffuse {
            Diffuse::Rgb(c) => c.len(),
            Diffuse::Packed(c) => c.len(),
        }
    }

    /// Diffuse colour and transparency of entry `i` (in range of [`MaterialState::len`], or 0
    /// on an empty list). Transparency is per entry only when its list is at least as long as
    /// the diffuse list; otherwise entry 0 applies to all (SGI `packColors`). Channels are
    /// clamped to [0, 1] ([`unit`]).
    pub fn entry(&self, i: usize) -> [f32; 4] {
        match self.diffuse {
            Diffuse::Packed(c) => c
                .get(i)
                .or(c.first())
                .map_or([0.8, 0.8, 0.8, 0.0], |&c| unpack(c)),
            Diffuse::Rgb(c) => {
                let rgb = c.get(i).or(c.first()).copied().unwrap_or([0.8; 3]);
                let t = if self.transparency.len() >= c.len() {
                    self.transparency.get(i)
                } else {
                    None
                }
                .or(self.transparency.first())
                .copied()
                .unwrap_or(0.0);
                [rgb[0], rgb[1], rgb[2], t].map(unit)
            }
        }
    }
}

/// The texture coordinate element (SGI's SoTextureCoordinateElement): the last of
/// TextureCoordinate2, TextureCoordinatePlane, TextureCoordinateEnvironment and
/// TextureCoordinateDefault wins.
#[derive(Clone, Copy, Debug)]
pub(crate) enum TexCoords<'a> {
    /// The shapes' own defaults (the bounding-box rule for vertex shapes).
    Default,
    /// A TextureCoordinate2 list (or a VertexProperty's texCoord).
    Explicit { points: &'a [[f32; 2]], src: Src },
    /// TextureCoordinatePlane: s = S·p, t = T·p in object space.
    Plane { s: Vec3, t: Vec3 },
    /// TextureCoordinateEnvironment: GL's sphere map.
    Environment,
}

/// The texture a Texture2 node made current; `None` in the state is no texture (none yet,
/// or a Texture2 with no image, which turns texturing off).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ActiveTexture {
    pub id: render::TextureId,
    pub model: render::TextureModel,
    pub blend_color: Vec3,
}

/// Vertex ordering of ShapeHints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Ordering {
    Unknown,
    Clockwise,
    CounterClockwise,
}

/// ShapeHints state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Hints {
    pub ordering: Ordering,
    pub solid: bool,
    pub convex: bool,
    pub crease_angle: f32,
}

/// DrawStyle's style.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Style {
    Filled,
    Lines,
    Points,
    Invisible,
}

/// The whole traversal state; cloned on every push.
#[derive(Clone, Debug)]
pub(crate) struct State<'a> {
    /// world_from_local in column-vector form.
    pub model: DMat4,
    /// Current length unit in metres (Units node).
    pub unit_m: f64,
    pub coords: Coords<'a>,
    pub coords_src: Src,
    /// Empty: generate normals.
    pub normals: &'a [[f32; 3]],
    pub normals_src: Src,
    pub normal_binding: Binding,
    pub material: MaterialState<'a>,
    pub material_binding: Binding,
    /// The last RayMaterial's reflectiveColor (k_r), already clamped to [0, 1]; `None` (no
    /// RayMaterial, or one that did not write it) means the specular colour, as Whitted did.
    pub reflective: Option<[f32; 3]>,
    /// The last RayMaterial's indexOfRefraction (η), positive and finite; `None` means 1.
    pub ior: Option<f32>,
    pub base_color_lighting: bool,
    pub style: Style,
    pub texture: Option<ActiveTexture>,
    pub tex_coords: TexCoords<'a>,
    /// TextureCoordinateBinding: PER_VERTEX or PER_VERTEX_INDEXED (the default).
    pub tex_binding: Binding,
    /// The texture matrix (Texture2Transform nodes accumulated, the later applied first).
    pub tex_matrix: glam::Affine2,
    /// DrawStyle lineWidth and pointSize in pixels (0: GL's default of 1 pixel).
    pub line_width: f32,
    pub point_size: f32,
    pub hints: Hints,
    /// Active scene lights in world space.
    pub lights: Rc<Vec<Light>>,
    /// The light set id of `lights`, once looked up (reset when a light is added).
    pub light_set: Option<u32>,
    /// The switch state element (spec §4.2.3).
    pub switch_value: i32,
    /// Font and Text3 profile (`lower::text`).
    pub text: super::text::TextState<'a>,
}

impl State<'_> {
    pub fn new() -> Self {
        State {
            model: DMat4::IDENTITY,
            unit_m: 1.0,
            coords: Coords::V3(&ORIGIN),
            coords_src: DEFAULT_SRC,
            normals: &[],
            normals_src: DEFAULT_SRC,
            normal_binding: Binding::PerVertexIndexed,
            material: MaterialState {
                ambient: &AMBIENT,
                diffuse: Diffuse::Rgb(&DIFFUSE),
                specular: &BLACK,
                emissive: &BLACK,
                shininess: &SHININESS,
                transparency: &ZERO,
                diffuse_src: DEFAULT_SRC,
                transparency_src: DEFAULT_SRC,
            },
            material_binding: Binding::Overall,
            reflective: None,
            ior: None,
            base_color_lighting: false,
            texture: None,
            tex_coords: TexCoords::Default,
            tex_binding: Binding::PerVertexIndexed,
            tex_matrix: glam::Affine2::IDENTITY,
            style: Style::Filled,
            line_width: 0.0,
            point_size: 0.0,
            hints: Hints {
                ordering: Ordering::Unknown,
                solid: false,
                convex: true,
                crease_angle: 0.0,
            },
            lights: Rc::new(Vec::new()),
            light_set: None,
            switch_value: -1,
            text: Default::default(),
        }
    }
}
