//! The traversal: a depth-first walk with a state stack, emitting instances, materials, light
//! sets and the first camera (spec §4.1–§4.11).

use super::bbox;
use super::budget::{self, Estimator, MAX_DEPTH};
use super::camera::camera;
use super::fields::{as_f32, as_mfloat, as_muint, as_mvec3, as_vec3, View};
use super::kinds::{self, resolve, Kind, Resolved};
use super::shapes::{self, Attrs, Finish, Issues, NormalSource};
use super::state::{
    ActiveTexture, Binding, Coords, Diffuse, Ordering, Src, State, Style, TexCoords, DEFAULT_SRC,
};
use super::texture;
use super::{lines, normals, nurbs, text, xform};
use super::{InstanceSource, LowerError, LowerOptions, LowerStats, Lowered};
use glam::{Affine3A, DMat3, DMat4, DVec3, DVec4, Vec3};
use inventor::{Document, NodeId, Value};
use render::{
    Camera, Environment, FogKind, Instance, Light, LightKind, LightSetId, Lighting, Material,
    MaterialId, MeshId, SceneDesc, Shape, Sidedness, TexGen, TextureMap,
};
use std::collections::{BTreeSet, HashMap, HashSet};
use std::rc::Rc;

/// Stack for the traversal thread: [`MAX_DEPTH`] nested visits with room to spare, whatever
/// the caller's own stack.
const STACK_BYTES: usize = 256 << 20;

/// Runs the lowering on a thread with a stack large enough for [`MAX_DEPTH`].
pub(crate) fn run(doc: &Document, opts: &LowerOptions) -> Result<Lowered, LowerError> {
    std::thread::scope(|s| {
        let spawned = std::thread::Builder::new()
            .name("ivray-lower".into())
            .stack_size(STACK_BYTES)
            .spawn_scoped(s, || run_here(doc, opts));
        match spawned {
            Ok(handle) => match handle.join() {
                Ok(r) => r,
                Err(panic) => std::panic::resume_unwind(panic),
            },
            // No thread available: try on the caller's stack.
            Err(_) => run_here(doc, opts),
        }
    })
}

fn run_here(doc: &Document, opts: &LowerOptions) -> Result<Lowered, LowerError> {
    let mut est = Estimator::new(doc);
    let total = est.of_list(&doc.roots, 0)?;
    within_budget("instances", total.instances, opts.max_instances)?;
    within_budget("node visits", total.visits, opts.max_node_visits)?;
    let mut l = Lowerer {
        doc,
        opts,
        est,
        desc: SceneDesc::default(),
        camera: None,
        warnings: Warnings::default(),
        stats: LowerStats::default(),
        meshes: HashMap::new(),
        unique: HashSet::new(),
        materials: HashMap::new(),
        light_sets: HashMap::new(),
        on_path: vec![false; doc.nodes.len()],
        named_path: Vec::new(),
        sources: Vec::new(),
        visits: 0,
        environment_set: false,
        skipped_classes: BTreeSet::new(),
        textures: HashMap::new(),
        texture_files: Vec::new(),
        text: text::TextLowering::default(),
        bbox: bbox::Accumulator::default(),
        object_boxes: HashMap::new(),
    };
    let mut st = State::new();
    // The top-level nodes are the children of an implicit Separator.
    for &root in &doc.roots {
        l.node(root, &mut st, 0)?;
    }
    l.finish()
}

/// Distinct warnings in the order first met, with counts.
#[derive(Default)]
struct Warnings {
    list: Vec<(String, u64)>,
    index: HashMap<String, usize>,
}

impl Warnings {
    fn add(&mut self, msg: String, n: u64) {
        if n == 0 {
            return;
        }
        match self.index.get(&msg) {
            Some(&i) => self.list[i].1 += n,
            None => {
                self.index.insert(msg.clone(), self.list.len());
                self.list.push((msg, n));
            }
        }
    }

    fn into_vec(self) -> Vec<String> {
        self.list
            .into_iter()
            .map(|(m, n)| {
                if n == 1 {
                    m
                } else {
                    format!("{m} ({n} times)")
                }
            })
            .collect()
    }
}

/// Identity of a shape's geometry: the node and every state element the mesh depends on.
/// Elements the shape does not use are left at their defaults, so that e.g. a USE'd mesh with
/// OVERALL colours is shared across different Materials.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
struct GeomKey {
    node: u32,
    coords: Src,
    normals: Src,
    normal_binding: Option<Binding>,
    colors: Src,
    transparency: Src,
    material_binding: Option<Binding>,
    ordering: Ordering,
    convex: bool,
    crease_bits: u32,
    /// Texture coordinates: [`NO_UVS`], [`BOX_UVS`] (the bounding-box rule, or a NURBS
    /// surface's parameters), or the node of the list; with its binding.
    uvs: Src,
    uv_binding: Option<Binding>,
}

/// [`GeomKey::uvs`]: the mesh has no texture coordinates.
const NO_UVS: Src = DEFAULT_SRC;
/// [`GeomKey::uvs`]: default coordinates (SGI's bounding-box rule; NURBS parameters).
const BOX_UVS: Src = DEFAULT_SRC - 1;

impl GeomKey {
    fn analytic(node: NodeId) -> GeomKey {
        GeomKey {
            node: node.0,
            coords: DEFAULT_SRC,
            normals: DEFAULT_SRC,
            normal_binding: None,
            colors: DEFAULT_SRC,
            transparency: DEFAULT_SRC,
            material_binding: None,
            ordering: Ordering::Unknown,
            convex: true,
            crease_bits: 0,
            uvs: NO_UVS,
            uv_binding: None,
        }
    }
}

/// The sources of a shape's attributes, next to the attributes themselves.
struct ShapeAttrs<'a> {
    attrs: Attrs<'a>,
    uvs_src: Src,
    coords_src: Src,
    normals_src: Src,
    diffuse_src: Src,
    transparency_src: Src,
}

/// Which analytic part scheme a primitive uses for per-part colours.
#[derive(Clone, Copy)]
enum Parts {
    None,
    Cube,
    Cone,
    Cylinder,
}

struct Lowerer<'a> {
    doc: &'a Document,
    opts: &'a LowerOptions,
    est: Estimator<'a>,
    desc: SceneDesc,
    camera: Option<Camera>,
    warnings: Warnings,
    stats: LowerStats,
    /// Built meshes (None: nothing drawable came out) and their triangle counts.
    meshes: HashMap<GeomKey, Option<(MeshId, u64)>>,
    unique: HashSet<GeomKey>,
    materials: HashMap<Vec<u32>, MaterialId>,
    light_sets: HashMap<Vec<[u32; 12]>, u32>,
    on_path: Vec<bool>,
    /// The nodes with a DEF name on the current traversal path, outermost first.
    named_path: Vec<NodeId>,
    /// Per emitted instance, where it came from (parallel to `desc.instances`).
    sources: Vec<InstanceSource>,
    visits: u64,
    environment_set: bool,
    skipped_classes: BTreeSet<String>,
    /// Texture2 nodes turned into textures (`None`: the node turns texturing off).
    textures: HashMap<u32, Option<render::TextureId>>,
    /// Textures to be read from files after lowering.
    texture_files: Vec<super::TextureFile>,
    /// Glyphs, text meshes and label triangles so far.
    text: text::TextLowering,
    /// The scene box as SoGetBoundingBoxAction computes it (the viewer frames it).
    bbox: bbox::Accumulator,
    /// Object-space boxes of vertex shapes already met: (node, coordinate source).
    object_boxes: HashMap<(u32, Src), bbox::ObjectBox>,
}

fn dvec3(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// A light node under `model`, or `None` when it is off or has no usable direction.
pub(crate) fn light(v: &View, kind: Kind, model: DMat4) -> Option<Light> {
    if !v.bool_or("on", true) {
        return None;
    }
    let color = Vec3::from(v.vec3_or("color", [1.0; 3])) * v.f32_or("intensity", 1.0);
    if !color.is_finite() {
        return None;
    }
    let direction = || {
        let d = model
            .transform_vector3(dvec3(v.vec3_or("direction", [0.0, 0.0, -1.0])))
            .normalize_or_zero();
        (d != DVec3::ZERO && d.is_finite()).then(|| d.as_vec3())
    };
    let position = || {
        let p = model.transform_point3(dvec3(v.vec3_or("location", [0.0, 0.0, 1.0])));
        p.is_finite().then(|| p.as_vec3())
    };
    let kind = match kind {
        Kind::DirectionalLight => LightKind::Directional {
            direction: direction()?,
        },
        Kind::PointLight => LightKind::Point {
            position: position()?,
        },
        Kind::SpotLight => {
            let drop = v.f32_or("dropOffRate", 0.0);
            LightKind::Spot {
                position: position()?,
                direction: direction()?,
                exponent: if drop > 0.0 { drop * 128.0 } else { 0.01 },
                cut_off: v.f32_or("cutOffAngle", std::f32::consts::FRAC_PI_4),
            }
        }
        _ => return None,
    };
    Some(Light { kind, color })
}

/// An Environment node's settings; ignored fields keep their defaults.
pub(crate) fn environment(v: &View) -> Environment {
    let mut e = Environment::default();
    let intensity = v
        .prop("ambientIntensity")
        .map_or(0.2, |_| v.f32_or("ambientIntensity", 0.2));
    let color = v
        .prop("ambientColor")
        .map_or([1.0; 3], |_| v.vec3_or("ambientColor", [1.0; 3]));
    e.ambient = Vec3::from(color) * intensity;
    if v.prop("attenuation").is_some() {
        e.attenuation = Vec3::from(v.vec3_or("attenuation", [0.0, 0.0, 1.0]));
    }
    if let Some(fog) = v.enum_prop("fogType") {
        e.fog = match fog {
            "HAZE" => FogKind::Haze,
            "FOG" => FogKind::Fog,
            "SMOKE" => FogKind::Smoke,
            _ => FogKind::None,
        };
    }
    if v.prop("fogColor").is_some() {
        e.fog_color = Vec3::from(v.vec3_or("fogColor", [1.0; 3]));
    }
    if v.prop("fogVisibility").is_some() {
        e.fog_visibility = v.f32_or("fogVisibility", 0.0);
    }
    e
}

/// Sidedness from ShapeHints (spec §4.9).
fn sidedness(st: &State) -> Sidedness {
    match (st.hints.ordering, st.hints.solid) {
        (Ordering::Unknown, _) => Sidedness::AsIs,
        (_, true) => Sidedness::CullBack,
        (_, false) => Sidedness::TwoSided,
    }
}

/// The instance material: entry 0 of every list (only diffuse and transparency are indexed,
/// spec §4.4); mirror reflectance and index of refraction from the last RayMaterial, else the
/// specular colour (Whitted's convention) and 1.
fn base_material(st: &State, m: &super::state::MaterialState) -> Material {
    let first = |l: &[[f32; 3]], d: f32| {
        Vec3::from(l.first().copied().unwrap_or([d; 3]).map(super::state::unit))
    };
    let d = m.entry(0);
    Material {
        ambient: first(m.ambient, 0.2),
        diffuse: Vec3::new(d[0], d[1], d[2]),
        specular: first(m.specular, 0.0),
        emissive: first(m.emissive, 0.0),
        shininess: m.shininess.first().copied().unwrap_or(0.2).clamp(0.0, 1.0),
        transparency: d[3],
        part_colors: Vec::new(),
        lighting: if st.base_color_lighting {
            Lighting::BaseColor
        } else {
            Lighting::Phong
        },
        reflective: st
            .reflective
            .map_or_else(|| first(m.specular, 0.0), Vec3::from),
        ior: st.ior.unwrap_or(1.0),
        texture: None,
    }
}

fn material_key(m: &Material) -> Vec<u32> {
    let mut k: Vec<u32> = [m.ambient, m.diffuse, m.specular, m.emissive]
        .iter()
        .flat_map(|v| v.to_array())
        .chain([m.shininess, m.transparency])
        .chain(m.reflective.to_array())
        .chain([m.ior])
        .map(f32::to_bits)
        .collect();
    k.push(m.lighting as u32);
    k.extend(m.part_colors.iter().flatten().map(|x| x.to_bits()));
    if let Some(t) = &m.texture {
        k.push(t.texture.0);
        k.push(t.model as u32);
        k.extend(t.blend_color.to_array().map(f32::to_bits));
        k.extend(t.matrix.to_cols_array().map(f32::to_bits));
        match t.coords {
            TexGen::Shape => k.push(0),
            TexGen::SphereMap => k.push(1),
            TexGen::Plane { s, t } => {
                k.push(2);
                k.extend(
                    s.to_array()
                        .into_iter()
                        .chain(t.to_array())
                        .map(f32::to_bits),
                );
            }
        }
    }
    k
}

/// The texture a shape drawn in state `st` applies, as the material carries it.
fn texture_map(st: &State) -> Option<TextureMap> {
    let t = st.texture?;
    Some(TextureMap {
        texture: t.id,
        model: t.model,
        blend_color: t.blend_color,
        matrix: st.tex_matrix,
        coords: match st.tex_coords {
            TexCoords::Plane { s, t } => TexGen::Plane { s, t },
            TexCoords::Environment => TexGen::SphereMap,
            TexCoords::Default | TexCoords::Explicit { .. } => TexGen::Shape,
        },
    })
}

fn light_key(l: &Light) -> [u32; 12] {
    let mut k = [0f32; 12];
    k[..3].copy_from_slice(&l.color.to_array());
    match l.kind {
        LightKind::Directional { direction } => {
            k[3] = 1.0;
            k[4..7].copy_from_slice(&direction.to_array());
        }
        LightKind::Point { position } => {
            k[3] = 2.0;
            k[4..7].copy_from_slice(&position.to_array());
        }
        LightKind::Spot {
            position,
            direction,
            exponent,
            cut_off,
        } => {
            k[3] = 3.0;
            k[4..7].copy_from_slice(&position.to_array());
            k[7..10].copy_from_slice(&direction.to_array());
            k[10] = exponent;
            k[11] = cut_off;
        }
    }
    k.map(f32::to_bits)
}

fn nonempty3(v: Option<&Value>) -> Option<&[[f32; 3]]> {
    Some(as_mvec3(v)).filter(|l| !l.is_empty() && v.is_some())
}

fn nonempty_f(v: Option<&Value>) -> Option<&[f32]> {
    Some(as_mfloat(v)).filter(|l| !l.is_empty() && v.is_some())
}

/// Applies a VertexProperty's non-empty lists to a state (spec §4.5). VertexProperty has no
/// ignore flags.
fn apply_vertex_property<'a>(v: &View<'a>, st: &mut State<'a>) {
    let id = v.id.0;
    if let Some(coords) = vertex_property_coords(v) {
        st.coords = coords;
        st.coords_src = id;
    }
    let normal = v.mvec3("normal");
    if !normal.is_empty() {
        st.normals = normal;
        st.normals_src = id;
        st.normal_binding = v
            .enum_name("normalBinding")
            .and_then(|n| Binding::from_name(n, Binding::PerVertexIndexed))
            .unwrap_or(Binding::PerVertexIndexed);
    }
    if let Some(Value::MVec2(points)) = v.value("texCoord") {
        if !points.is_empty() {
            st.tex_coords = TexCoords::Explicit { points, src: id };
        }
    }
    let rgba = v.muint("orderedRGBA");
    if !rgba.is_empty() {
        st.material.diffuse = Diffuse::Packed(rgba);
        st.material.diffuse_src = id;
        st.material.transparency_src = id;
        st.material_binding = v
            .enum_name("materialBinding")
            .and_then(|n| Binding::from_name(n, Binding::Overall))
            .unwrap_or(Binding::Overall);
    }
}

/// The points a VertexProperty gives its shape, when it gives any.
fn vertex_property_coords<'a>(v: &View<'a>) -> Option<Coords<'a>> {
    let vertex = v.mvec3("vertex");
    (!vertex.is_empty()).then_some(Coords::V3(vertex))
}

impl<'a> Lowerer<'a> {
    fn warn(&mut self, msg: impl Into<String>) {
        self.warnings.add(msg.into(), 1);
    }

    fn node(&mut self, id: NodeId, st: &mut State<'a>, depth: usize) -> Result<(), LowerError> {
        self.visits += 1;
        within_budget("node visits", self.visits, self.opts.max_node_visits)?;
        if depth > MAX_DEPTH {
            return Err(LowerError::TooDeep { limit: MAX_DEPTH });
        }
        let i = id.index();
        if i >= self.on_path.len() {
            self.warn("a reference to a node that does not exist was ignored");
            return Ok(());
        }
        if self.on_path[i] {
            let node = &self.doc.nodes[i];
            return Err(LowerError::Cycle {
                class: node.class.to_string(),
                name: node.name().map(str::to_string),
            });
        }
        self.on_path[i] = true;
        let named = self.doc.nodes[i].name().is_some();
        if named {
            self.named_path.push(id);
        }
        let r = match resolve(self.doc, id) {
            Resolved::Nothing => {
                let class = &self.doc.nodes[i].class;
                self.warn(format!(
                    "unknown node class {class} ignored (it has no alternateRep and no known isA)"
                ));
                Ok(())
            }
            Resolved::AlternateRep(alt) => self.node(alt, st, depth + 1),
            Resolved::Node(v, kind) => {
                if let Some(note) = kinds::coin_note(v.class, kind) {
                    self.warn(note);
                }
                self.visit(v, kind, st, depth + 1)
            }
        };
        if named {
            self.named_path.pop();
        }
        self.on_path[i] = false;
        r
    }

    fn children(
        &mut self,
        ids: &[NodeId],
        st: &mut State<'a>,
        depth: usize,
    ) -> Result<(), LowerError> {
        for &c in ids {
            self.node(c, st, depth)?;
        }
        Ok(())
    }

    fn parts(
        &mut self,
        v: &View<'a>,
        names: &[&str],
        st: &mut State<'a>,
        depth: usize,
    ) -> Result<(), LowerError> {
        for name in names {
            if let Some(part) = v.node(name) {
                self.node(part, st, depth)?;
            }
        }
        Ok(())
    }

    /// False for a scoped subgraph that can change nothing outside itself.
    fn worth(&self, id: NodeId) -> bool {
        self.est.get(id).effect
    }

    fn visit(
        &mut self,
        v: View<'a>,
        kind: Kind,
        st: &mut State<'a>,
        depth: usize,
    ) -> Result<(), LowerError> {
        let children = &v.node.children;
        let scoped = matches!(
            kind,
            Kind::Separator
                | Kind::MultipleCopy
                | Kind::ShapeKit
                | Kind::SeparatorKit
                | Kind::WrapperKit
                | Kind::SceneKit
        );
        if scoped && !self.worth(v.id) {
            return Ok(());
        }
        match kind {
            Kind::Separator => {
                let mut inner = st.clone();
                self.bbox.open();
                let r = self.children(children, &mut inner, depth);
                self.bbox.close();
                r?;
            }
            Kind::TransformSeparator => {
                let saved = st.model;
                let r = self.children(children, st, depth);
                st.model = saved;
                r?;
            }
            Kind::Group | Kind::Other { group: true } => self.children(children, st, depth)?,
            Kind::WwwInline => {
                if children.is_empty() {
                    if let Some(alt) = v.node("alternateRep") {
                        self.node(alt, st, depth)?;
                    }
                } else {
                    self.children(children, st, depth)?;
                }
            }
            Kind::Lod => {
                if let Some(&c) = children.first() {
                    self.node(c, st, depth)?;
                }
            }
            Kind::Switch => self.switch(&v, st, depth)?,
            Kind::Array => self.array(&v, st, depth)?,
            Kind::MultipleCopy => {
                for (k, m) in v.mmatrix("matrix").iter().enumerate() {
                    let mut inner = st.clone();
                    inner.model = st.model * xform::matrix(*m);
                    inner.switch_value = i32::try_from(k).unwrap_or(i32::MAX);
                    self.children(children, &mut inner, depth)?;
                }
            }
            Kind::ShapeKit => {
                let mut inner = st.clone();
                self.bbox.open();
                let r = self.shape_kit(&v, &mut inner, depth);
                self.bbox.close();
                r?;
            }
            Kind::SeparatorKit | Kind::WrapperKit | Kind::SceneKit => {
                let mut inner = st.clone();
                self.bbox.open();
                let r = self.parts(&v, kinds::kit_parts(kind), &mut inner, depth);
                self.bbox.close();
                r?;
            }
            Kind::LightKit | Kind::CameraKit => {
                let saved = st.model;
                let r = self.parts(&v, kinds::kit_parts(kind), st, depth);
                st.model = saved;
                r?;
            }
            Kind::AppearanceKit => self.parts(&v, kinds::APPEARANCE_KIT_PARTS, st, depth)?,
            Kind::NodeKitListPart => {
                let ids = kinds::list_part_children(&v);
                self.children(&ids, st, depth)?;
            }
            Kind::Transform => st.model *= xform::transform(&v),
            Kind::Translation => st.model *= xform::translation(&v),
            Kind::Rotation => st.model *= xform::rotation_node(&v),
            Kind::RotationXyz => st.model *= xform::rotation_xyz(&v),
            Kind::Scale => st.model *= xform::scale(&v),
            Kind::MatrixTransform => st.model *= matrix_node(&v),
            Kind::ResetTransform if resets_transform(&v) => st.model = DMat4::IDENTITY,
            Kind::Units => {
                if let Some(m) = v.enum_prop("units").and_then(xform::unit_metres) {
                    let factor = m / st.unit_m;
                    st.model *= DMat4::from_scale(DVec3::splat(factor));
                    st.unit_m = m;
                }
            }
            Kind::Material
            | Kind::BaseColor
            | Kind::PackedColor
            | Kind::MaterialBinding
            | Kind::NormalBinding
            | Kind::Coordinate3
            | Kind::Coordinate4
            | Kind::Normal
            | Kind::VertexProperty
            | Kind::ShapeHints
            | Kind::LightModel
            | Kind::DrawStyle => property(&v, kind, st),
            Kind::RayMaterial => self.ray_material(&v, st),
            Kind::TextureCoordinate2 => {
                if let Some(Value::MVec2(points)) = v.prop("point") {
                    st.tex_coords = TexCoords::Explicit {
                        points,
                        src: v.id.0,
                    };
                }
            }
            Kind::TextureCoordinateBinding => {
                if let Some(b) = v.enum_prop("value") {
                    st.tex_binding = match b {
                        "PER_VERTEX" => Binding::PerVertex,
                        _ => Binding::PerVertexIndexed,
                    };
                }
            }
            Kind::TextureCoordinatePlane => {
                let (s, t) = texture::plane(&v);
                st.tex_coords = TexCoords::Plane { s, t };
            }
            Kind::TextureCoordinateEnvironment => st.tex_coords = TexCoords::Environment,
            Kind::TextureCoordinateDefault => st.tex_coords = TexCoords::Default,
            Kind::Texture2Transform => st.tex_matrix *= texture::texture2_transform(&v),
            Kind::Environment => {
                if !self.environment_set {
                    self.desc.environment = environment(&v);
                    self.environment_set = true;
                } else if environment(&v) != self.desc.environment {
                    self.warn("only the first Environment node is used; a later, different one was ignored");
                }
            }
            Kind::Texture => st.texture = self.texture2(&v),
            Kind::DirectionalLight | Kind::PointLight | Kind::SpotLight => {
                match light(&v, kind, st.model) {
                    Some(l) => {
                        Rc::make_mut(&mut st.lights).push(l);
                        st.light_set = None;
                    }
                    None => {
                        if v.bool_or("on", true) {
                            self.warn(format!(
                                "{} with a zero or invalid direction, position or colour ignored",
                                v.class
                            ));
                        }
                    }
                }
            }
            Kind::Camera if self.camera.is_none() => {
                let (cam, note) = camera(&v, st.model);
                self.camera = Some(cam);
                if let Some(n) = note {
                    self.warn(n);
                }
            }
            Kind::Font | Kind::ProfileCoordinate | Kind::Profile => {
                text::property(&v, &mut st.text)
            }
            Kind::Text2 if self.opts.text => self.text2(&v, st)?,
            Kind::Text2 => {}
            Kind::NonSurface => {
                self.stats.non_surface_skipped += 1;
                self.bound(&v, kind, st);
                self.skipped_classes.insert(v.class.to_string());
                let what = if v.class.contains("Marker") {
                    "markers are"
                } else {
                    "NURBS curves are"
                };
                self.warn(format!("{} skipped: {what} not drawn", v.class));
            }
            k if k.is_surface() => self.shape(&v, k, st)?,
            _ => {}
        }
        Ok(())
    }

    /// A ShapeKit's parts in their fixed order, then its shape (a Cube when it has none).
    fn shape_kit(
        &mut self,
        v: &View<'a>,
        inner: &mut State<'a>,
        depth: usize,
    ) -> Result<(), LowerError> {
        self.parts(v, kinds::SHAPE_KIT_PARTS, inner, depth)?;
        let mut shape_state = inner.clone();
        if let Some(s) = kinds::kit_shape(v) {
            self.node(s, &mut shape_state, depth)?;
        } else if kinds::kit_default_cube(v) {
            self.stats.shape_visits += 1;
            self.bbox.shape(-DVec3::ONE, DVec3::ONE, shape_state.model);
            if self.drawable(&shape_state) {
                self.analytic(
                    v.id,
                    Shape::Cuboid { half: Vec3::ONE },
                    Parts::Cube,
                    &mut shape_state,
                )?;
            }
        }
        Ok(())
    }

    /// Adds a shape's box to the scene box, whether or not it is drawn.
    fn bound(&mut self, v: &View<'a>, kind: Kind, st: &State<'a>) {
        let analytic = matches!(
            kind,
            Kind::Sphere | Kind::Cube | Kind::Cone | Kind::Cylinder
        );
        let b = if analytic {
            bbox::object_box(v, kind, &st.coords)
        } else {
            // The points the shape uses: its VertexProperty's, else the state's (what
            // `shape_attrs` would give, without copying the whole state for it).
            let vp = v
                .node("vertexProperty")
                .and_then(|vp| match resolve(self.doc, vp) {
                    Resolved::Node(vpv, Kind::VertexProperty) => {
                        vertex_property_coords(&vpv).map(|c| (c, vpv.id.0))
                    }
                    _ => None,
                });
            let (coords, coords_src) = vp.unwrap_or((st.coords, st.coords_src));
            *self
                .object_boxes
                .entry((v.id.0, coords_src))
                .or_insert_with(|| bbox::object_box(v, kind, &coords))
        };
        if let bbox::ObjectBox::Box(min, max) = b {
            self.bbox.shape(min, max, st.model);
        }
    }

    /// Applies a RayMaterial: each field it writes replaces the state's value, and each field
    /// it does not write falls back (k_r to the specular colour at the shape, η to 1), so a
    /// RayMaterial describes the whole ray material, as a Material describes the whole
    /// material. A field with the ignore flag `~` leaves the state as it was, as for every
    /// property node. Nonsense is repaired with a warning naming the node: k_r is clamped to
    /// [0, 1] (NaN to 0), and η that is not positive and finite becomes 1.
    fn ray_material(&mut self, v: &View<'a>, st: &mut State<'a>) {
        let who = match v.node.name() {
            Some(n) => format!("{} \"{n}\"", v.class),
            None => v.class.to_string(),
        };
        if !v.ignored("reflectiveColor") {
            st.reflective = match v.written("reflectiveColor") {
                None => None,
                Some(f) => match as_vec3(Some(&f.value)) {
                    Some(c) => {
                        let k = c.map(|x| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) });
                        if k != c {
                            let [r, g, b] = c;
                            let [kr, kg, kb] = k;
                            self.warn(format!(
                                "{who}: reflectiveColor {r} {g} {b} is outside [0, 1]; \
                                 {kr} {kg} {kb} is used"
                            ));
                        }
                        Some(k)
                    }
                    None => {
                        self.warn(format!(
                            "{who}: reflectiveColor is not an SFColor; the specular colour is used"
                        ));
                        None
                    }
                },
            };
        }
        if !v.ignored("indexOfRefraction") {
            st.ior = match v.written("indexOfRefraction") {
                None => None,
                Some(f) => match as_f32(Some(&f.value)) {
                    Some(eta) if eta.is_finite() && eta > 0.0 => Some(eta),
                    Some(eta) => {
                        self.warn(format!(
                            "{who}: indexOfRefraction {eta} is not a positive finite number; \
                             1 is used"
                        ));
                        None
                    }
                    None => {
                        self.warn(format!(
                            "{who}: indexOfRefraction is not an SFFloat; 1 is used"
                        ));
                        None
                    }
                },
            };
        }
    }

    /// A Texture2 node as the state's current texture, made once per node: its inline image,
    /// or a placeholder for an image file read after lowering ([`super::load_texture_files`]).
    /// `None` turns texturing off, as SGI's empty image does (no image, or one that cannot be
    /// a texture, with a warning).
    fn texture2(&mut self, v: &View<'a>) -> Option<ActiveTexture> {
        let t = texture::texture2(v);
        let id = match self.textures.get(&v.id.0) {
            Some(&id) => id,
            None => {
                let id = self.make_texture(v, &t);
                self.textures.insert(v.id.0, id);
                id
            }
        };
        Some(ActiveTexture {
            id: id?,
            model: t.model,
            blend_color: t.blend_color,
        })
    }

    fn make_texture(&mut self, v: &View<'a>, t: &texture::Texture2) -> Option<render::TextureId> {
        let next = render::TextureId(u32::try_from(self.desc.textures.len()).ok()?);
        if let Some(name) = &t.filename {
            // White luminance: MODULATE leaves the colour as it is until the file is read.
            let placeholder = render::Texture::new(1, 1, 1, &[255], t.wrap_s, t.wrap_t).ok()?;
            self.desc.textures.push(placeholder);
            self.texture_files.push(super::TextureFile {
                id: next,
                name: name.clone(),
                node: v.id,
            });
            return Some(next);
        }
        let img = t.image?;
        match render::Texture::new(
            img.width,
            img.height,
            img.components,
            &img.pixels,
            t.wrap_s,
            t.wrap_t,
        ) {
            Ok(tex) => {
                self.desc.textures.push(tex);
                Some(next)
            }
            Err(e) => {
                self.warn(format!(
                    "{}: its image is not used ({e}); textured shapes show their material",
                    v.class
                ));
                None
            }
        }
    }

    fn switch(&mut self, v: &View<'a>, st: &mut State<'a>, depth: usize) -> Result<(), LowerError> {
        let children = &v.node.children;
        let n = children.len();
        let w = budget::which_child(v);
        let mut chosen = w;
        if w == -2 {
            chosen = st.switch_value;
            if n > 0 && chosen >= n as i32 {
                chosen %= n as i32;
            }
        } else {
            st.switch_value = w;
        }
        if chosen == -3 {
            self.children(children, st, depth)?;
        } else if chosen >= 0 {
            if let Some(&c) = children.get(chosen as usize) {
                self.node(c, st, depth)?;
            }
        }
        Ok(())
    }

    fn array(&mut self, v: &View<'a>, st: &mut State<'a>, depth: usize) -> Result<(), LowerError> {
        if !self.worth(v.id) {
            return Ok(());
        }
        let n = budget::array_counts(v);
        let sep = [
            dvec3(v.vec3_or("separation1", [1.0, 0.0, 0.0])),
            dvec3(v.vec3_or("separation2", [0.0, 1.0, 0.0])),
            dvec3(v.vec3_or("separation3", [0.0, 0.0, 1.0])),
        ];
        let span: DVec3 = (0..3).map(|k| sep[k] * n[k].saturating_sub(1) as f64).sum();
        let origin = match v.enum_name("origin").unwrap_or("FIRST") {
            "CENTER" => -0.5 * span,
            "LAST" => -span,
            _ => DVec3::ZERO,
        };
        let mut index = 0i32;
        for i3 in 0..n[2] {
            for i2 in 0..n[1] {
                for i1 in 0..n[0] {
                    let offset =
                        origin + sep[0] * i1 as f64 + sep[1] * i2 as f64 + sep[2] * i3 as f64;
                    let mut inner = st.clone();
                    inner.model = st.model * DMat4::from_translation(offset);
                    inner.switch_value = index;
                    index = index.saturating_add(1);
                    self.children(&v.node.children, &mut inner, depth)?;
                }
            }
        }
        Ok(())
    }

    /// Counts a shape under DrawStyle INVISIBLE; true when it is to be drawn (FILLED, or as
    /// lines or points under LINES and POINTS).
    fn drawable(&mut self, st: &State) -> bool {
        if st.style == Style::Invisible {
            self.stats.drawstyle_skipped += 1;
            return false;
        }
        true
    }

    fn shape(&mut self, v: &View<'a>, kind: Kind, st: &mut State<'a>) -> Result<(), LowerError> {
        if !self.opts.text && matches!(kind, Kind::Text3 | Kind::AsciiText) {
            return Ok(());
        }
        self.stats.shape_visits += 1;
        self.bound(v, kind, st);
        if !self.drawable(st) {
            return Ok(());
        }
        match kind {
            Kind::Sphere | Kind::Cube | Kind::Cone | Kind::Cylinder => {
                match self.analytic_shape(v, kind) {
                    Some((shape, parts)) => self.analytic(v.id, shape, parts, st)?,
                    None => self.degenerate(v.class),
                }
            }
            Kind::LineSet | Kind::IndexedLineSet | Kind::PointSet => self.line_set(v, kind, st)?,
            Kind::NurbsSurface | Kind::IndexedNurbsSurface | Kind::Text3 | Kind::AsciiText
                if st.style != Style::Filled =>
            {
                self.stats.drawstyle_skipped += 1;
                self.warn(format!(
                    "{} under DrawStyle LINES or POINTS is not drawn (no wireframe for it yet)",
                    v.class
                ));
            }
            Kind::NurbsSurface | Kind::IndexedNurbsSurface => self.nurbs(v, kind, st)?,
            Kind::Text3 | Kind::AsciiText => self.text3(v, kind, st)?,
            _ if st.style != Style::Filled => self.polygon_wire(v, kind, st)?,
            _ => self.mesh_shape(v, kind, st)?,
        }
        Ok(())
    }

    /// The parts bitmask of a Cone or Cylinder; an ignored field means ALL (spec §2.7).
    /// The analytic shape a Sphere, Cube, Cone or Cylinder node describes, with the part
    /// names of its material binding; `None` when its sizes are zero, negative-only or not
    /// finite, or it has no parts left.
    fn analytic_shape(&self, v: &View, kind: Kind) -> Option<(Shape, Parts)> {
        match kind {
            Kind::Sphere => {
                let radius = v.f32_or("radius", 1.0).abs();
                positive_finite(&[radius]).then_some((Shape::Sphere { radius }, Parts::None))
            }
            Kind::Cube => {
                let half = Vec3::new(
                    v.f32_or("width", 2.0),
                    v.f32_or("height", 2.0),
                    v.f32_or("depth", 2.0),
                )
                .abs()
                    * 0.5;
                (half.is_finite() && half.max_element() > 0.0)
                    .then_some((Shape::Cuboid { half }, Parts::Cube))
            }
            Kind::Cone => {
                let parts = self.parts_mask(v, 3);
                let bottom_radius = v.f32_or("bottomRadius", 1.0).abs();
                let height = v.f32_or("height", 2.0).abs();
                let cone = render::Cone {
                    bottom_radius,
                    height,
                    parts,
                };
                (parts != 0 && positive_finite(&[bottom_radius, height]))
                    .then_some((Shape::Cone(cone), Parts::Cone))
            }
            Kind::Cylinder => {
                let parts = self.parts_mask(v, 7);
                let radius = v.f32_or("radius", 1.0).abs();
                let height = v.f32_or("height", 2.0).abs();
                let cylinder = render::Cylinder {
                    radius,
                    height,
                    parts,
                };
                (parts != 0 && positive_finite(&[radius, height]))
                    .then_some((Shape::Cylinder(cylinder), Parts::Cylinder))
            }
            _ => None,
        }
    }

    fn parts_mask(&self, v: &View, all: u8) -> u8 {
        if v.ignored("parts") {
            return all;
        }
        (v.bitmask("parts").unwrap_or(all as u32) & all as u32) as u8
    }

    fn degenerate(&mut self, class: &str) {
        self.stats.degenerate_skipped += 1;
        self.warn(format!(
            "{class} with zero, negative-only or invalid size skipped"
        ));
    }

    fn analytic(
        &mut self,
        node: NodeId,
        shape: Shape,
        parts: Parts,
        st: &mut State<'a>,
    ) -> Result<(), LowerError> {
        let mut material = base_material(st, &st.material);
        let b = st.material_binding;
        let count = match parts {
            Parts::Cube
                if matches!(
                    b,
                    Binding::PerPart
                        | Binding::PerPartIndexed
                        | Binding::PerFace
                        | Binding::PerFaceIndexed
                ) =>
            {
                6
            }
            Parts::Cone if matches!(b, Binding::PerPart | Binding::PerPartIndexed) => 2,
            Parts::Cylinder if matches!(b, Binding::PerPart | Binding::PerPartIndexed) => 3,
            _ => 0,
        };
        if count > 0 {
            let len = st.material.len();
            if len < count {
                self.warn(format!(
                    "a primitive with per-part materials has {len} of its {count} colours; the last is repeated"
                ));
            }
            material.part_colors = (0..count)
                .map(|k| st.material.entry(k.min(len.max(1) - 1)))
                .collect();
        }
        if st.style != Style::Filled {
            return self.analytic_wire(&shape, material, st);
        }
        self.emit(
            shape,
            GeomKey::analytic(node),
            material,
            sidedness(st),
            0,
            st,
        )
    }

    /// The attributes a vertex-based shape uses: the state, overridden by its VertexProperty.
    fn shape_attrs(&self, v: &View<'a>, st: &State<'a>) -> ShapeAttrs<'a> {
        let mut s = st.clone();
        if let Some(vp) = v.node("vertexProperty") {
            if let Resolved::Node(vpv, Kind::VertexProperty) = resolve(self.doc, vp) {
                apply_vertex_property(&vpv, &mut s);
            }
        }
        // Texture coordinates only for textured shapes, and not under a texture function
        // (computed while rendering).
        let (uvs, uvs_src) = match (s.texture, s.tex_coords) {
            (None, _) | (Some(_), TexCoords::Plane { .. } | TexCoords::Environment) => {
                (shapes::Uvs::None, NO_UVS)
            }
            (Some(_), TexCoords::Explicit { points, src }) if !points.is_empty() => {
                (shapes::Uvs::List(points), src)
            }
            (Some(_), _) => (shapes::Uvs::BoundingBox, BOX_UVS),
        };
        ShapeAttrs {
            uvs_src,
            attrs: Attrs {
                coords: s.coords,
                normals: s.normals,
                normal_binding: s.normal_binding,
                material: s.material,
                material_binding: s.material_binding,
                uvs,
                uv_binding: s.tex_binding,
                uv_index: v.mint("textureCoordIndex"),
            },
            coords_src: s.coords_src,
            normals_src: s.normals_src,
            diffuse_src: s.material.diffuse_src,
            transparency_src: s.material.transparency_src,
        }
    }

    fn mesh_key(&self, v: &View, sa: &ShapeAttrs, st: &State) -> GeomKey {
        let a = &sa.attrs;
        let (colors, transparency, material_binding) = if a.has_colors() {
            (
                sa.diffuse_src,
                sa.transparency_src,
                Some(a.material_binding),
            )
        } else {
            (DEFAULT_SRC, DEFAULT_SRC, None)
        };
        let (normals, normal_binding, crease) = if a.has_normals() {
            (sa.normals_src, Some(a.normal_binding), 0.0)
        } else {
            (DEFAULT_SRC, None, st.hints.crease_angle)
        };
        GeomKey {
            node: v.id.0,
            coords: sa.coords_src,
            normals,
            normal_binding,
            colors,
            transparency,
            material_binding,
            ordering: st.hints.ordering,
            convex: st.hints.convex,
            crease_bits: crease.to_bits(),
            uvs: sa.uvs_src,
            uv_binding: matches!(a.uvs, shapes::Uvs::List(_)).then_some(a.uv_binding),
        }
    }

    fn check_triangles(&self, more: u64) -> Result<(), LowerError> {
        within_budget(
            "triangles",
            self.stats.triangles.saturating_add(more),
            self.opts.max_triangles,
        )
    }

    /// The polygons of a vertex-based surface shape (its soup, for the outlines DrawStyle LINES
    /// draws) and the mesh built from them, after the triangle budget check; warnings are
    /// reported.
    fn polygon_mesh(
        &mut self,
        v: &View<'a>,
        kind: Kind,
        a: &Attrs<'a>,
        st: &State<'a>,
    ) -> Result<(shapes::Soup, render::Mesh), LowerError> {
        let a = *a;
        let coord_index = v.mint("coordIndex");
        let start = v.i32_or("startIndex", 0);
        let num_vertices = v.mint("numVertices");
        let rows = v.i32_or("verticesPerColumn", 1).max(0) as usize;
        let cols = v.i32_or("verticesPerRow", 1).max(0) as usize;
        let estimate = match kind {
            Kind::IndexedFaceSet | Kind::IndexedTriangleStripSet => {
                shapes::estimate_indexed(coord_index)
            }
            Kind::FaceSet | Kind::TriangleStripSet => {
                shapes::estimate_runs(num_vertices, start, a.coords.len())
            }
            _ => {
                let avail = a.coords.len().saturating_sub(start.max(0) as usize) / cols.max(1);
                2 * (rows.min(avail) as u64) * cols as u64
            }
        };
        self.check_triangles(estimate)?;
        let mut issues = Issues::default();
        let clockwise = st.hints.ordering == Ordering::Clockwise;
        let mut normals = if a.has_normals() {
            NormalSource::Given(a.normals)
        } else {
            NormalSource::Generate
        };
        let soup = match kind {
            Kind::IndexedFaceSet => shapes::indexed_face_set(
                &a,
                coord_index,
                v.mint("materialIndex"),
                v.mint("normalIndex"),
                self.opts.short_polygons,
                &mut issues,
            ),
            Kind::IndexedTriangleStripSet => shapes::indexed_triangle_strip_set(
                &a,
                coord_index,
                v.mint("materialIndex"),
                v.mint("normalIndex"),
                &mut issues,
            ),
            Kind::FaceSet => shapes::face_set(&a, start, num_vertices, &mut issues),
            Kind::TriangleStripSet => {
                shapes::triangle_strip_set(&a, start, num_vertices, &mut issues)
            }
            _ => {
                let generate = !a.has_normals();
                let (soup, rows) = shapes::quad_mesh(&a, start, rows, cols, generate, &mut issues);
                if generate {
                    let base = start.max(0) as usize;
                    let coords = a.coords;
                    let p = move |r: usize, c: usize| coords.point(base + r * cols + c);
                    normals = NormalSource::Computed(normals::quad_mesh(&p, rows, cols, clockwise));
                }
                soup
            }
        };
        let fin = Finish {
            coords: a.coords,
            normals,
            colors: a.has_colors().then_some(a.material),
            convex: st.hints.convex,
            ordering: st.hints.ordering,
            crease_angle: st.hints.crease_angle,
            uvs: a.uvs,
        };
        let mesh = shapes::finish(&soup, &fin, &mut issues);
        self.report(v.class, &issues);
        Ok((soup, mesh))
    }

    fn mesh_shape(
        &mut self,
        v: &View<'a>,
        kind: Kind,
        st: &mut State<'a>,
    ) -> Result<(), LowerError> {
        let sa = self.shape_attrs(v, st);
        let key = self.mesh_key(v, &sa, st);
        let a = sa.attrs;
        let entry = match self.meshes.get(&key) {
            Some(e) => *e,
            None => {
                let (_, mesh) = self.polygon_mesh(v, kind, &a, st)?;
                let e = if mesh.triangles.is_empty() {
                    None
                } else {
                    let tris = mesh.triangles.len() as u64;
                    self.stats.triangles += tris;
                    self.desc.meshes.push(mesh);
                    Some((MeshId((self.desc.meshes.len() - 1) as u32), tris))
                };
                self.meshes.insert(key, e);
                e
            }
        };
        match entry {
            Some((id, tris)) => {
                let material = base_material(st, &a.material);
                self.emit(Shape::Mesh(id), key, material, sidedness(st), tris, st)
            }
            None => {
                self.stats.degenerate_skipped += 1;
                self.warn(format!("{} with no drawable polygons skipped", v.class));
                Ok(())
            }
        }
    }

    fn report(&mut self, class: &str, i: &Issues) {
        let w = &mut self.warnings;
        w.add(
            format!("{class}: coordinate index out of range, clamped to the last coordinate"),
            i.coord_range,
        );
        w.add(
            format!("{class}: material index out of range, clamped to the last colour"),
            i.color_range,
        );
        w.add(
            format!("{class}: normal index out of range, clamped to the last normal"),
            i.normal_range,
        );
        w.add(
            format!(
                "{class}: texture coordinate index out of range, clamped to the last coordinate"
            ),
            i.uv_range,
        );
        w.add(
            format!("{class}: materialIndex or normalIndex is shorter than the binding needs; its last entry is repeated"),
            i.index_short,
        );
        w.add(
            format!("{class}: triangles with NaN or infinite coordinates dropped"),
            i.nan,
        );
        w.add(
            format!("{class}: zero-length normals replaced by the geometric normal"),
            i.zero_normals,
        );
        w.add(
            format!("{class}: polygons with more than 4096 vertices fan-triangulated, which is wrong if they are concave"),
            i.big_polygons,
        );
        w.add(
            format!("{class}: no coordinates to draw polygons with"),
            i.no_coords,
        );
        if i.cut_polygons > 0 {
            w.add(
                format!("{class}: face set ended at a polygon with fewer than 3 indices (Coin's rule, --short-polygons end); polygons after it not drawn"),
                i.cut_polygons,
            );
        } else {
            w.add(
                format!("{class}: polygons with fewer than 3 indices skipped and the ones after them drawn (SGI Inventor's rule; Coin ends the face set there: --short-polygons end)"),
                i.short_polygons,
            );
        }
        self.stats.degenerate_skipped += i.nan + i.degenerate;
    }

    fn nurbs(&mut self, v: &View<'a>, kind: Kind, st: &mut State<'a>) -> Result<(), LowerError> {
        let nu = v.i32_or("numUControlPoints", 0).max(0) as usize;
        let nv = v.i32_or("numVControlPoints", 0).max(0) as usize;
        let u = nurbs::Dir {
            knots: v.mfloat("uKnotVector"),
            count: nu,
        };
        let vd = nurbs::Dir {
            knots: v.mfloat("vKnotVector"),
            count: nv,
        };
        let (pu, pv) = match (nurbs::check(&u), nurbs::check(&vd)) {
            (Ok(pu), Ok(pv)) => (pu, pv),
            (Err(e), _) | (_, Err(e)) => {
                self.stats.degenerate_skipped += 1;
                self.warn(format!("{} skipped: {e}", v.class));
                return Ok(());
            }
        };
        let coords = st.coords;
        let coord_index: &[i32] = if kind == Kind::IndexedNurbsSurface {
            v.mint("coordIndex")
        } else {
            &[]
        };
        let need = nu.saturating_mul(nv);
        let have = if kind == Kind::IndexedNurbsSurface {
            coord_index.len()
        } else {
            coords.len()
        };
        if have < need || coords.len() == 0 {
            self.stats.degenerate_skipped += 1;
            self.warn(format!(
                "{} skipped: it needs {need} control points and has {have}",
                v.class
            ));
            return Ok(());
        }
        let mut key = GeomKey::analytic(v.id);
        key.coords = st.coords_src;
        // A textured surface takes its parameters as texture coordinates (SGI's default;
        // a TextureCoordinate2 list as a texture-coordinate surface is not read).
        let nurbs_uvs = st.texture.is_some()
            && matches!(
                st.tex_coords,
                TexCoords::Default | TexCoords::Explicit { .. }
            );
        if nurbs_uvs {
            key.uvs = BOX_UVS;
            if matches!(st.tex_coords, TexCoords::Explicit { .. }) {
                self.warn(format!(
                    "{}: texture coordinates from a TextureCoordinate2 list are not used; the \
                     surface's parameters are",
                    v.class
                ));
            }
        }
        let entry = match self.meshes.get(&key) {
            Some(e) => *e,
            None => {
                let segments = self.opts.nurbs_segments.clamp(1, 1024) as usize;
                self.check_triangles(nurbs::triangle_count(&u, pu, &vd, pv, segments))?;
                let n = coords.len();
                let mut clamped = 0u64;
                let index: Vec<usize> = (0..need)
                    .map(|k| {
                        let raw = if kind == Kind::IndexedNurbsSurface {
                            coord_index[k] as i64
                        } else {
                            k as i64
                        };
                        if raw < 0 || raw as usize >= n {
                            clamped += 1;
                            raw.clamp(0, n as i64 - 1) as usize
                        } else {
                            raw as usize
                        }
                    })
                    .collect();
                self.warnings.add(
                    format!(
                        "{}: coordinate index out of range, clamped to the last coordinate",
                        v.class
                    ),
                    clamped,
                );
                let ctrl = |i: usize, j: usize| coords.homogeneous(index[j * nu + i]);
                let surface = nurbs::Surface {
                    u,
                    v: vd,
                    pu,
                    pv,
                    ctrl: &ctrl,
                };
                let (mesh, nan) = nurbs::tessellate(&surface, segments, nurbs_uvs);
                self.stats.nurbs_surfaces += 1;
                if nan > 0 {
                    self.stats.degenerate_skipped += nan;
                    self.warnings.add(
                        format!("{}: triangles with NaN or infinite points dropped", v.class),
                        nan,
                    );
                }
                let e = if mesh.triangles.is_empty() {
                    None
                } else {
                    let tris = mesh.triangles.len() as u64;
                    self.stats.triangles += tris;
                    self.desc.meshes.push(mesh);
                    Some((MeshId((self.desc.meshes.len() - 1) as u32), tris))
                };
                self.meshes.insert(key, e);
                e
            }
        };
        let Some((id, tris)) = entry else {
            self.stats.degenerate_skipped += 1;
            return Ok(());
        };
        let material = base_material(st, &st.material);
        // The front is the side of ∂S/∂u × ∂S/∂v (OpenGL's GL_AUTO_NORMAL, outward on every
        // teapot body patch); ShapeHints apply as to any shape.
        self.emit(Shape::Mesh(id), key, material, sidedness(st), tris, st)
    }

    fn light_set(&mut self, st: &mut State<'a>) -> LightSetId {
        if let Some(id) = st.light_set {
            return LightSetId(id);
        }
        let key: Vec<[u32; 12]> = st.lights.iter().map(light_key).collect();
        let next = self.desc.light_sets.len() as u32;
        let id = *self.light_sets.entry(key).or_insert(next);
        if id == next {
            self.desc.light_sets.push(st.lights.as_ref().clone());
        }
        st.light_set = Some(id);
        LightSetId(id)
    }

    fn emit(
        &mut self,
        shape: Shape,
        key: GeomKey,
        material: Material,
        sidedness: Sidedness,
        triangles: u64,
        st: &mut State<'a>,
    ) -> Result<(), LowerError> {
        let m = st.model;
        let det = DMat3::from_mat4(m).determinant();
        let affine = Affine3A::from_mat4(m.as_mat4());
        let det32 = affine.matrix3.determinant();
        if !(m.is_finite() && det.is_finite() && det != 0.0 && det32.is_finite() && det32 != 0.0) {
            self.stats.degenerate_skipped += 1;
            self.warn("shapes under a singular (zero-scale) or invalid transform skipped");
            return Ok(());
        }
        if m.row(3) != DVec4::new(0.0, 0.0, 0.0, 1.0) {
            self.warn("the projective part of a MatrixTransform was ignored");
        }
        let mut material = material;
        material.texture = texture_map(st);
        // A mesh built without texture coordinates (3D text) is drawn untextured rather than
        // in the colour of one texel.
        if let (
            Shape::Mesh(id),
            Some(TextureMap {
                coords: TexGen::Shape,
                ..
            }),
        ) = (shape, material.texture)
        {
            if self
                .desc
                .meshes
                .get(id.0 as usize)
                .is_none_or(|m| m.corner_uvs.is_empty())
            {
                material.texture = None;
            }
        }
        let next = self.desc.materials.len() as u32;
        let mkey = material_key(&material);
        let mid = *self.materials.entry(mkey).or_insert(MaterialId(next));
        if mid.0 == next {
            self.desc.materials.push(material);
        }
        let lights = self.light_set(st);
        // The shape node is on top of the path when it has a name itself (a ShapeKit drawing
        // its default Cube is both): the ancestor is the next named node above it.
        let shape_id = NodeId(key.node);
        let named_ancestor = self
            .named_path
            .iter()
            .rev()
            .find(|&&n| n != shape_id)
            .copied();
        self.sources.push(InstanceSource {
            shape: shape_id,
            named_ancestor,
        });
        self.desc.instances.push(Instance {
            shape,
            world_from_object: affine,
            material: mid,
            lights,
            sidedness,
        });
        self.stats.instances += 1;
        self.stats.triangles_rendered += triangles;
        self.unique.insert(key);
        within_budget("instances", self.stats.instances, self.opts.max_instances)
    }

    fn finish(mut self) -> Result<Lowered, LowerError> {
        if self.desc.instances.is_empty() && self.desc.overlay.is_empty() {
            let reason = if !self.skipped_classes.is_empty() {
                let list: Vec<&str> = self.skipped_classes.iter().map(String::as_str).collect();
                format!(
                    "it has only curves or markers ({}), which are not drawn",
                    list.join(", ")
                )
            } else if self.stats.drawstyle_skipped > 0 {
                "all its shapes are under DrawStyle INVISIBLE".to_string()
            } else if self.stats.shape_visits > 0 {
                "all its shapes are degenerate (zero size, no polygons or a singular transform)"
                    .to_string()
            } else {
                "no shape is reached by the traversal".to_string()
            };
            return Err(LowerError::NoGeometry {
                message: format!("the scene has no surfaces to render: {reason}"),
            });
        }
        self.desc.headlight = self.opts.headlight;
        self.stats.unique_meshes = self.desc.meshes.len() as u64;
        self.stats.unique_shapes = self.unique.len() as u64;
        self.stats.light_sets = self.desc.light_sets.len() as u64;
        let distinct: HashSet<[u32; 12]> = self
            .desc
            .light_sets
            .iter()
            .flatten()
            .map(light_key)
            .collect();
        self.stats.lights = distinct.len() as u64;
        Ok(Lowered {
            desc: self.desc,
            camera: self.camera,
            warnings: self.warnings.into_vec(),
            stats: self.stats,
            instance_sources: self.sources,
            texture_files: self.texture_files,
            view_box: self
                .bbox
                .finish()
                .map(|b| (b.min.as_vec3(), b.max.as_vec3())),
        })
    }
}

/// Text (`lower::text`): Text3 and AsciiText as meshes, Text2 as overlay labels.
impl<'a> Lowerer<'a> {
    fn add_notes(&mut self, notes: text::Notes) {
        for (msg, n) in notes.0 {
            self.warnings.add(msg, n);
        }
    }

    /// Triangles still allowed by the budget (meshes and labels together).
    fn triangles_left(&self) -> u64 {
        self.opts.max_triangles.saturating_sub(
            self.stats
                .triangles
                .saturating_add(self.text.label_triangles),
        )
    }

    fn too_many_triangles(&self, more: u64) -> LowerError {
        LowerError::TooLarge {
            what: "triangles",
            needed: self
                .stats
                .triangles
                .saturating_add(self.text.label_triangles)
                .saturating_add(more),
            limit: self.opts.max_triangles,
        }
    }

    /// A Text3 or AsciiText: one mesh per node and text state (font, profile, crease angle,
    /// per-part colours), instanced under the current transform. Text3 takes MaterialBinding
    /// PER_PART / PER_PART_INDEXED as front, sides, back (SGI); AsciiText has no parts.
    fn text3(&mut self, v: &View<'a>, kind: Kind, st: &mut State<'a>) -> Result<(), LowerError> {
        if matches!(st.style, Style::Lines | Style::Points) {
            self.warn("text under DrawStyle LINES or POINTS is drawn filled");
        }
        let ts = st.text;
        let per_part = kind == Kind::Text3
            && matches!(
                st.material_binding,
                Binding::PerPart | Binding::PerPartIndexed
            );
        let part_colors = per_part.then(|| {
            let last = st.material.len().max(1) - 1;
            [0, 1, 2].map(|k| st.material.entry(k.min(last)))
        });
        let crease = st.hints.crease_angle;
        let tkey = text::Key::new(v.id.0, &ts, crease, part_colors);
        let entry = match self.text.meshes.get(&tkey) {
            Some(e) => *e,
            None => {
                let mut notes = text::Notes::default();
                let budget = self.triangles_left();
                let look = text::Look {
                    ascii: kind == Kind::AsciiText,
                    crease,
                    part_colors,
                };
                let r = text::text3(v, &look, &ts, &mut self.text.glyphs, budget, &mut notes);
                self.add_notes(notes);
                let mesh = r.map_err(|needed| self.too_many_triangles(needed))?;
                let e = mesh.map(|m| {
                    let (min, max) = text::bounds(&m);
                    let triangles = m.triangles.len() as u64;
                    self.stats.triangles += triangles;
                    self.desc.meshes.push(m);
                    text::Built {
                        mesh: (self.desc.meshes.len() - 1) as u32,
                        triangles,
                        min,
                        max,
                    }
                });
                self.text.meshes.insert(tkey, e);
                e
            }
        };
        let Some(b) = entry else {
            return Ok(());
        };
        self.bbox
            .shape(b.min.as_dvec3(), b.max.as_dvec3(), st.model);
        // The geometry key only counts distinct shapes: the font and profile sources stand in
        // the coordinate and normal slots.
        let mut key = GeomKey::analytic(v.id);
        key.coords = ts.font_src;
        key.normals = ts.points_src;
        key.colors = ts.profile_src;
        key.crease_bits = crease.to_bits();
        let material = base_material(st, &st.material);
        // Built counter-clockwise from outside; seen from behind (FRONT only) the flipped
        // normal lights it, as two-sided GL lighting did.
        self.emit(
            Shape::Mesh(MeshId(b.mesh)),
            key,
            material,
            Sidedness::TwoSided,
            b.triangles,
            st,
        )
    }

    /// A Text2: an overlay label at the projected origin of the current transform, unlit in
    /// the diffuse colour, `size` pixels to the em.
    fn text2(&mut self, v: &View<'a>, st: &mut State<'a>) -> Result<(), LowerError> {
        if st.style == Style::Invisible {
            return Ok(());
        }
        let anchor = st.model.transform_point3(DVec3::ZERO);
        if !anchor.is_finite() {
            self.warn("Text2 under an invalid transform skipped");
            return Ok(());
        }
        // No box: Coin's bounding-box action gives Text2 none without a viewport.
        let mut notes = text::Notes::default();
        let budget = self.triangles_left();
        let r = text::text2(v, &st.text, &mut self.text.glyphs, budget, &mut notes);
        self.add_notes(notes);
        let triangles = r.map_err(|needed| self.too_many_triangles(needed))?;
        if triangles.is_empty() {
            return Ok(());
        }
        self.text.label_triangles += triangles.len() as u64;
        let d = st.material.entry(0);
        self.desc.overlay.labels.push(render::Label {
            anchor: anchor.as_vec3(),
            triangles,
            color: Vec3::new(d[0], d[1], d[2]),
        });
        Ok(())
    }
}

/// `Ok` when `needed` of `what` stays within `limit`.
fn within_budget(what: &'static str, needed: u64, limit: u64) -> Result<(), LowerError> {
    if needed > limit {
        return Err(LowerError::TooLarge {
            what,
            needed,
            limit,
        });
    }
    Ok(())
}

/// A MatrixTransform's matrix (identity when ignored).
fn matrix_node(v: &View) -> DMat4 {
    match (v.prop("matrix"), v.value("matrix")) {
        (Some(_), Some(Value::Matrix(m))) => xform::matrix(*m),
        _ => DMat4::IDENTITY,
    }
}

/// True for a ResetTransform whose whatToReset includes TRANSFORM.
fn resets_transform(v: &View) -> bool {
    v.prop("whatToReset").is_some() && v.bitmask("whatToReset").unwrap_or(1) & 1 != 0
}

/// Applies a property node to the state (spec §4.4, §4.5, §4.9). Each field takes effect only
/// if it is not ignored; material lists also only if non-empty.
fn property<'a>(v: &View<'a>, kind: Kind, st: &mut State<'a>) {
    let id = v.id.0;
    match kind {
        Kind::Material => {
            let m = &mut st.material;
            if let Some(c) = nonempty3(v.prop("ambientColor")) {
                m.ambient = c;
            }
            if let Some(c) = nonempty3(v.prop("diffuseColor")) {
                m.diffuse = Diffuse::Rgb(c);
                m.diffuse_src = id;
            }
            if let Some(c) = nonempty3(v.prop("specularColor")) {
                m.specular = c;
            }
            if let Some(c) = nonempty3(v.prop("emissiveColor")) {
                m.emissive = c;
            }
            if let Some(s) = nonempty_f(v.prop("shininess")) {
                m.shininess = s;
            }
            if let Some(t) = nonempty_f(v.prop("transparency")) {
                m.transparency = t;
                m.transparency_src = id;
            }
        }
        Kind::BaseColor => {
            if let Some(c) = nonempty3(v.prop("rgb")) {
                st.material.diffuse = Diffuse::Rgb(c);
                st.material.diffuse_src = id;
            }
        }
        Kind::PackedColor => {
            let c = as_muint(v.prop("orderedRGBA"));
            if !c.is_empty() {
                st.material.diffuse = Diffuse::Packed(c);
                st.material.diffuse_src = id;
                st.material.transparency_src = id;
            }
        }
        Kind::MaterialBinding => {
            if let Some(b) = v
                .enum_prop("value")
                .and_then(|n| Binding::from_name(n, Binding::Overall))
            {
                st.material_binding = b;
            }
        }
        Kind::NormalBinding => {
            if let Some(b) = v
                .enum_prop("value")
                .and_then(|n| Binding::from_name(n, Binding::PerVertexIndexed))
            {
                st.normal_binding = b;
            }
        }
        Kind::Coordinate3 if v.prop("point").is_some() => {
            st.coords = Coords::V3(v.mvec3("point"));
            st.coords_src = id;
        }
        Kind::Coordinate4 if v.prop("point").is_some() => {
            st.coords = Coords::V4(v.mvec4("point"));
            st.coords_src = id;
        }
        Kind::Normal if v.prop("vector").is_some() => {
            st.normals = v.mvec3("vector");
            st.normals_src = id;
        }
        Kind::VertexProperty => apply_vertex_property(v, st),
        Kind::ShapeHints => {
            if let Some(o) = v.enum_prop("vertexOrdering") {
                st.hints.ordering = match o {
                    "CLOCKWISE" => Ordering::Clockwise,
                    "COUNTERCLOCKWISE" => Ordering::CounterClockwise,
                    _ => Ordering::Unknown,
                };
            }
            if let Some(s) = v.enum_prop("shapeType") {
                st.hints.solid = s == "SOLID";
            }
            if let Some(f) = v.enum_prop("faceType") {
                st.hints.convex = f != "UNKNOWN_FACE_TYPE";
            }
            if v.prop("creaseAngle").is_some() {
                let a = v.f32_or("creaseAngle", 0.0);
                st.hints.crease_angle = if a.is_finite() { a } else { 0.0 };
            }
        }
        Kind::LightModel => {
            if let Some(m) = v.enum_prop("model") {
                st.base_color_lighting = m == "BASE_COLOR";
            }
        }
        Kind::DrawStyle => {
            if let Some(s) = v.enum_prop("style") {
                st.style = match s {
                    "LINES" => Style::Lines,
                    "POINTS" => Style::Points,
                    "INVISIBLE" => Style::Invisible,
                    _ => Style::Filled,
                };
            }
            // Each field not ignored sets its element, written or default (SoDrawStyle).
            if let Some(w) = as_f32(v.prop("lineWidth")) {
                st.line_width = w;
            }
            if let Some(s) = as_f32(v.prop("pointSize")) {
                st.point_size = s;
            }
        }
        _ => {}
    }
}

/// True when every size is finite and above zero: an analytic shape with a zero, infinite or
/// NaN size has no surface and is skipped as degenerate.
fn positive_finite(sizes: &[f32]) -> bool {
    sizes.iter().all(|x| x.is_finite() && *x > 0.0)
}

/// Lines and points (`lower::lines`): line and point sets, and shapes under DrawStyle LINES
/// or POINTS, become overlay segments and points in world space ([`render::Overlay`]).
impl<'a> Lowerer<'a> {
    /// LineSet, IndexedLineSet and PointSet; a line set under DrawStyle POINTS draws its
    /// vertices, as GL's point mode does.
    fn line_set(&mut self, v: &View<'a>, kind: Kind, st: &mut State<'a>) -> Result<(), LowerError> {
        let sa = self.shape_attrs(v, st);
        let a = sa.attrs;
        let coord_index = v.mint("coordIndex");
        let start = v.i32_or("startIndex", 0);
        let num_vertices = v.mint("numVertices");
        let estimate = match kind {
            Kind::IndexedLineSet => coord_index.len() as u64,
            Kind::LineSet => shapes::estimate_runs(num_vertices, start, a.coords.len()),
            _ => a.coords.len() as u64,
        };
        self.check_overlay(estimate)?;
        let mut issues = Issues::default();
        let wire = if kind == Kind::PointSet {
            lines::point_set(&a, start, v.i32_or("numPoints", -1), &mut issues)
        } else {
            let indexed = kind == Kind::IndexedLineSet;
            let fields = lines::LineFields {
                indexed,
                coord_index,
                material_index: v.mint("materialIndex"),
                normal_index: v.mint("normalIndex"),
                start,
                num_vertices,
            };
            let w = lines::line_set(&a, &fields, &mut issues);
            if st.style == Style::Points {
                w.into_points()
            } else {
                w
            }
        };
        self.report(v.class, &issues);
        let material = base_material(st, &a.material);
        self.add_wire(wire, material, st)
    }

    /// A polygonal shape under DrawStyle LINES (its polygons' outlines) or POINTS (their
    /// vertices), with the normals and colours it would be shaded with filled.
    fn polygon_wire(
        &mut self,
        v: &View<'a>,
        kind: Kind,
        st: &mut State<'a>,
    ) -> Result<(), LowerError> {
        let sa = self.shape_attrs(v, st);
        let a = sa.attrs;
        let (soup, mesh) = self.polygon_mesh(v, kind, &a, st)?;
        let base = a.material.entry(0);
        let wire = if st.style == Style::Points {
            lines::mesh_points(&mesh, base)
        } else {
            lines::mesh_edges(&soup, a.coords, &mesh, kind == Kind::QuadMesh, base)
        };
        let material = base_material(st, &a.material);
        self.add_wire(wire, material, st)
    }

    /// Sphere, Cube, Cone or Cylinder under DrawStyle LINES or POINTS: SGI's GL tessellation
    /// at the default complexity ([`lines::analytic`]), per-part colours as filled.
    fn analytic_wire(
        &mut self,
        shape: &Shape,
        material: Material,
        st: &mut State<'a>,
    ) -> Result<(), LowerError> {
        let d = material.diffuse;
        let base = [d.x, d.y, d.z, material.transparency];
        let parts = material.part_colors.clone();
        let part = move |k: usize| parts.get(k).copied().unwrap_or(base);
        let wire = lines::analytic(shape, st.style == Style::Points, &part);
        self.add_wire(wire, material, st)
    }

    fn check_overlay(&self, more: u64) -> Result<(), LowerError> {
        within_budget(
            "line segments and points",
            self.stats.overlay_primitives.saturating_add(more),
            self.opts.max_triangles,
        )
    }

    /// Places a wire under the current transform and adds it to the overlay with the state's
    /// lineWidth / pointSize, the material's non-diffuse terms and the active lights.
    fn add_wire(
        &mut self,
        wire: lines::Wire,
        material: Material,
        st: &mut State<'a>,
    ) -> Result<(), LowerError> {
        if wire.segments.is_empty() && wire.points.is_empty() {
            return Ok(());
        }
        self.check_overlay((wire.segments.len() + wire.points.len()) as u64)?;
        let m = st.model;
        let linear = DMat3::from_mat4(m);
        let det = linear.determinant();
        if !(m.is_finite() && det.is_finite() && det != 0.0) {
            self.stats.degenerate_skipped += 1;
            self.warn("shapes under a singular (zero-scale) or invalid transform skipped");
            return Ok(());
        }
        let normal_m = linear.inverse().transpose();
        // The slack is an object-space distance; the longest transformed axis scales it
        // (exactly so for rotations with uniform scale, the usual case).
        let stretch = [linear.x_axis, linear.y_axis, linear.z_axis]
            .iter()
            .map(|c| c.length())
            .fold(0.0, f64::max);
        let place = |w: &lines::WireVertex| render::OverlayVertex {
            position: m.transform_point3(w.p.as_dvec3()).as_vec3(),
            normal: w.n.map(|n| normal_m.mul_vec3(n.as_dvec3()).as_vec3()),
            color: w.color,
        };
        let next = self.desc.materials.len() as u32;
        let mid = *self
            .materials
            .entry(material_key(&material))
            .or_insert(MaterialId(next));
        if mid.0 == next {
            self.desc.materials.push(material);
        }
        let lights = self.light_set(st);
        let (width, size) = (st.line_width, st.point_size);
        for (what, w) in [("lineWidth", width), ("pointSize", size)] {
            if w > render::MAX_WIDTH {
                self.warn(format!(
                    "DrawStyle {what} {w} is above the {} pixels GL allows here; {} is used",
                    render::MAX_WIDTH,
                    render::MAX_WIDTH
                ));
            }
        }
        let n = (wire.segments.len() + wire.points.len()) as u64;
        for (ends, slack) in &wire.segments {
            self.desc.overlay.lines.push(render::LineSegment {
                ends: [place(&ends[0]), place(&ends[1])],
                width,
                material: mid,
                lights,
                depth_slack: (*slack as f64 * stretch) as f32,
            });
        }
        for p in &wire.points {
            self.desc.overlay.points.push(render::OverlayPoint {
                vertex: place(p),
                size,
                material: mid,
                lights,
                depth_slack: 0.0,
            });
        }
        self.stats.overlay_primitives += n;
        Ok(())
    }
}
