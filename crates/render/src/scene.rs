//! The scene description handed to the render core: shapes in object space, instances with
//! their `world_from_object` transforms, materials, lights, environment. Built once, then
//! turned into an immutable [`crate::Scene`] (with its BVHs) by [`crate::Scene::build`].
//!
//! Nothing here knows about Inventor; the `ivray` crate lowers an Inventor graph into this.

use glam::{Affine3A, Quat, Vec3};

use crate::shading::texture::{Texture, TextureMap};

/// Index of a [`Mesh`] in [`SceneDesc::meshes`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MeshId(pub u32);

/// Index of a [`Material`] in [`SceneDesc::materials`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MaterialId(pub u32);

/// Index of a light set in [`SceneDesc::light_sets`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LightSetId(pub u32);

/// Parts of a cone (bit set): [`Cone::SIDES`], [`Cone::BOTTOM`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    pub bottom_radius: f32,
    pub height: f32,
    pub parts: u8,
}

impl Cone {
    pub const SIDES: u8 = 1;
    pub const BOTTOM: u8 = 2;
}

/// Parts of a cylinder (bit set): [`Cylinder::SIDES`], [`Cylinder::TOP`], [`Cylinder::BOTTOM`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    pub radius: f32,
    pub height: f32,
    pub parts: u8,
}

impl Cylinder {
    pub const SIDES: u8 = 1;
    pub const TOP: u8 = 2;
    pub const BOTTOM: u8 = 4;
}

/// The closed set of shapes, each in its own object space.
///
/// Sphere: centred at the origin. Cuboid: centred, `half` the half extents. Cone: axis +y, apex
/// at y = +h/2, base disk (facing −y) at y = −h/2. Cylinder: axis y from −h/2 to +h/2, caps
/// facing ±y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Sphere { radius: f32 },
    Cuboid { half: Vec3 },
    Cone(Cone),
    Cylinder(Cylinder),
    Mesh(MeshId),
}

/// A triangle mesh in object space, shared by every instance that uses it.
///
/// Attributes are bound per triangle corner through index triples, which expresses every
/// Inventor binding (overall, per face, per vertex, indexed) without duplicating positions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    /// Vertex indices, counter-clockwise seen from the front (after any CW flip by the loader).
    pub triangles: Vec<[u32; 3]>,
    /// Shading normals (object space, not necessarily unit length).
    pub normals: Vec<Vec3>,
    /// Per triangle, the index into `normals` of each corner. Empty: use the geometric normal.
    pub corner_normals: Vec<[u32; 3]>,
    /// Diffuse colours with transparency: `[r, g, b, transparency]`.
    pub colors: Vec<[f32; 4]>,
    /// Per triangle, the index into `colors` of each corner. Empty: the material's diffuse.
    pub corner_colors: Vec<[u32; 3]>,
    /// Texture coordinates (s, t), before the texture matrix.
    pub uvs: Vec<[f32; 2]>,
    /// Per triangle, the index into `uvs` of each corner. Empty: (0, 0) everywhere (the
    /// lowering fills them for every mesh drawn with a texture).
    pub corner_uvs: Vec<[u32; 3]>,
}

/// How a surface is lit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Lighting {
    /// Inventor's Phong/OpenGL equation (spec §4.12).
    #[default]
    Phong,
    /// Unlit: the diffuse (base) colour.
    BaseColor,
}

/// An Inventor material (OpenGL fixed-function parameters).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub ambient: Vec3,
    pub diffuse: Vec3,
    pub specular: Vec3,
    pub emissive: Vec3,
    /// 0..1; the specular exponent is 128·shininess.
    pub shininess: f32,
    pub transparency: f32,
    /// Per-part diffuse colour and transparency `[r, g, b, t]` for analytic shapes: Cuboid faces
    /// 0..6 = +z, −z, −x, +x, +y, −y; Cone sides, bottom; Cylinder sides, top, bottom. Empty:
    /// `diffuse` and `transparency` everywhere.
    pub part_colors: Vec<[f32; 4]>,
    pub lighting: Lighting,
    /// Mirror reflectance k_r per channel, used by the recursive model only
    /// ([`crate::Shading::Raytrace`]). The `ivray` lowering sets it from a `RayMaterial`'s
    /// reflectiveColor, or else the specular colour (Whitted's convention).
    pub reflective: Vec3,
    /// Index of refraction η inside the solid (1 outside); 1 bends nothing. Recursive model
    /// only.
    pub ior: f32,
    /// The texture applied to the lit colour, if any (see [`crate::shading::texture`]).
    pub texture: Option<TextureMap>,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            ambient: Vec3::splat(0.2),
            diffuse: Vec3::splat(0.8),
            specular: Vec3::ZERO,
            emissive: Vec3::ZERO,
            shininess: 0.2,
            transparency: 0.0,
            part_colors: Vec::new(),
            lighting: Lighting::Phong,
            reflective: Vec3::ZERO,
            ior: 1.0,
            texture: None,
        }
    }
}

/// Which faces are seen and how their normals are oriented (spec §4.9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Sidedness {
    /// Known ordering and unknown shape type: no culling, back faces lit with the flipped normal.
    TwoSided,
    /// Known ordering and SOLID: back faces are not hit (the ray continues).
    CullBack,
    /// Unknown ordering: no culling, normals used as given.
    #[default]
    AsIs,
}

/// One placed shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instance {
    pub shape: Shape,
    /// Object to world; may hold anisotropic scale and shear. Must be invertible.
    pub world_from_object: Affine3A,
    pub material: MaterialId,
    pub lights: LightSetId,
    pub sidedness: Sidedness,
}

/// What kind of light and where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Light travels along `direction` (world space, unit).
    Directional {
        direction: Vec3,
    },
    Point {
        position: Vec3,
    },
    /// `exponent` is OpenGL's spot exponent (dropOffRate·128, or 0.01 when that is ≤ 0);
    /// `cut_off` the half angle in radians.
    Spot {
        position: Vec3,
        direction: Vec3,
        exponent: f32,
        cut_off: f32,
    },
}

/// A light: kind and `color × intensity`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    pub color: Vec3,
}

/// Fog types of Inventor's Environment node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FogKind {
    #[default]
    None,
    Haze,
    Fog,
    Smoke,
}

/// Global lighting parameters (Inventor's Environment node).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Environment {
    /// ambientColor × ambientIntensity.
    pub ambient: Vec3,
    /// Quadratic, linear, constant.
    pub attenuation: Vec3,
    pub fog: FogKind,
    pub fog_color: Vec3,
    /// 0 means the view volume's far distance.
    pub fog_visibility: f32,
}

impl Default for Environment {
    fn default() -> Self {
        Environment {
            ambient: Vec3::splat(0.2),
            attenuation: Vec3::new(0.0, 0.0, 1.0),
            fog: FogKind::None,
            fog_color: Vec3::ONE,
            fog_visibility: 0.0,
        }
    }
}

/// Projection of a camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Full vertical field of view in radians (applies to the smaller image side, §4.10).
    Perspective { height_angle: f32 },
    /// Full view height in world units.
    Orthographic { height: f32 },
}

/// How the image's aspect ratio is reconciled with the camera's (Inventor viewportMapping).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ViewportMapping {
    /// Use the image's aspect ratio (Inventor's default).
    #[default]
    AdjustCamera,
    /// Use the camera's own aspect ratio and stretch.
    LeaveAlone,
    /// Crop the image to the largest centred rectangle of the camera's aspect ratio; the
    /// camera's view fills that rectangle (Inventor's CROP_VIEWPORT_* mappings).
    Crop(CropFrame),
}

/// What is drawn outside a cropped viewport ([`ViewportMapping::Crop`]): SGI's `SoCamera`
/// draws its frame in grey 0.38.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CropFrame {
    /// CROP_VIEWPORT_FILL_FRAME: everything outside the viewport is frame grey.
    Fill,
    /// CROP_VIEWPORT_LINE_FRAME: a one-pixel frame-grey rectangle just outside the viewport,
    /// background beyond it.
    Line,
    /// CROP_VIEWPORT_NO_FRAME: background outside the viewport.
    None,
}

impl CropFrame {
    /// The frame colour of SGI's `SoCamera::drawFrame` (unlit RGB 0.38, 0.38, 0.38).
    pub const GREY: f32 = 0.38;
}

/// A camera in world space: looks along its local −z with +y up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub orientation: Quat,
    pub projection: Projection,
    pub mapping: ViewportMapping,
    /// Used only with [`ViewportMapping::LeaveAlone`] and [`ViewportMapping::Crop`].
    pub aspect_ratio: f32,
    pub near: f32,
    pub far: f32,
}

/// Everything the render core needs, before acceleration structures are built.
#[derive(Clone, Debug, Default)]
pub struct SceneDesc {
    pub meshes: Vec<Mesh>,
    pub materials: Vec<Material>,
    /// Lights in world space; each instance names the set active where it was met.
    pub light_sets: Vec<Vec<Light>>,
    pub instances: Vec<Instance>,
    pub environment: Environment,
    /// The viewer's headlight, its direction in camera space; lights every instance.
    pub headlight: Option<Light>,
    /// Screen-space primitives drawn over the cast image on camera samples only: lines, points
    /// and labels (see [`Overlay`]).
    pub overlay: Overlay,
    /// Images that materials name by [`crate::TextureId`].
    pub textures: Vec<Texture>,
}

/// Screen-space primitives: GL-style lines and points of pixel width, and text labels. They are
/// depth-tested against the surface a camera sample sees and drawn on camera samples only (they
/// are in no BVH, so they cast no shadows and appear in no reflection).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlay {
    /// Line segments in world space.
    pub lines: Vec<LineSegment>,
    /// Points in world space.
    pub points: Vec<OverlayPoint>,
    /// Anchored screen-space triangles (Text2).
    pub labels: Vec<Label>,
}

impl Overlay {
    /// Nothing to draw.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty() && self.points.is_empty() && self.labels.is_empty()
    }
}

/// One end of a line segment or a point, with what GL's per-vertex lighting needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayVertex {
    /// World space.
    pub position: Vec3,
    /// World-space normal (not necessarily unit length); `None`: unlit, drawn in its diffuse
    /// colour (SGI turns lighting off for lines and points without normals).
    pub normal: Option<Vec3>,
    /// Diffuse colour and transparency `[r, g, b, t]` at this vertex.
    pub color: [f32; 4],
}

/// A GL line segment: `width` in pixels (≥ 1 after clamping), colour interpolated between the
/// ends (per-vertex lighting, as GL's smooth shading).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineSegment {
    pub ends: [OverlayVertex; 2],
    /// Width in pixels.
    pub width: f32,
    /// Ambient, specular, emissive and shininess (the diffuse is per vertex).
    pub material: MaterialId,
    pub lights: LightSetId,
    /// World-space distance by which the segment may lie behind the surface it was tessellated
    /// from and still count as on it (the chord sagitta of an analytic shape's GL tessellation,
    /// which ivray casts exactly); 0 for edges of meshes.
    pub depth_slack: f32,
}

/// A GL point: a `size` × `size` pixel square centred on the vertex's projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayPoint {
    pub vertex: OverlayVertex,
    /// Side of the square in pixels.
    pub size: f32,
    pub material: MaterialId,
    pub lights: LightSetId,
    /// As [`LineSegment::depth_slack`].
    pub depth_slack: f32,
}

/// Screen-aligned triangles anchored at a world point (Text2): drawn unlit in `color`,
/// depth-tested at the anchor's depth, on camera samples only.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Label {
    /// World space.
    pub anchor: Vec3,
    /// Pixel offsets from the anchor's projection, +x right, +y up.
    pub triangles: Vec<[[f32; 2]; 3]>,
    pub color: Vec3,
}
