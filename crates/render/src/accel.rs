//! The immutable, queryable scene: a two-level BVH over a [`SceneDesc`].
//!
//! Bottom level: one 8-wide BVH per mesh, over its triangles in object space (4-triangle
//! packets in the leaves), shared by every instance of the mesh (a mesh `USE`d twice is stored
//! once). Top level: an 8-wide BVH over the world boxes of the instances (tight boxes: exact
//! for transformed analytic shapes, the mesh root's children's corners for meshes); analytic
//! shapes are leaves of the top level. A query transforms the
//! ray into each candidate instance's object space (direction not renormalised, so `t` is
//! comparable across instances) and keeps the closest hit; ties on exactly equal `t` go to
//! the lower instance index, then the lower primitive index (Coin's picking rule).

use std::fmt;

use glam::{Affine3A, Mat3A, Vec2, Vec3, Vec3A};
use rayon::prelude::*;

use crate::bvh::{Aabb, BuildParams, Bvh};
use crate::bvh4::{leaf_child, leaf_items, BeamLeaf, BeamRay, BoxRay4, Bvh8, WideNode, NONE, ROOT};
use crate::ray::{gamma, inverse_mapping_error, transformed_error, Hit, Interaction, Ray};
use crate::scene::{Cone, Cylinder, Mesh, SceneDesc, Shape, Sidedness};
use crate::shapes::Analytic;
use crate::texture::{self, TexCoord};
use crate::triangle::{self, Tri4, TriRay4};

// A child module, so that the packet kernels see the scene's private layout.
#[cfg(target_arch = "x86_64")]
#[path = "hybrid.rs"]
mod hybrid;
#[path = "packet.rs"]
mod packet;
pub(crate) use packet::{Query, LANES};

/// A batch's run of eight rays is walked as a packet when at least this many of them pass the
/// scene-box test (fewer walk alone: with two, chesschairs' camera batches ran 7 % slower).
#[cfg(target_arch = "x86_64")]
const PACKET_MIN: u32 = 4;

/// Why [`Scene::build`] refused a scene description.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SceneError {
    /// Nothing to render: no instance, or every instance was skipped.
    Empty {
        /// Instances in the description.
        instances: usize,
        /// Of those, skipped as degenerate (see [`Scene::skipped`]).
        skipped: usize,
    },
    /// An instance names a mesh that is not in [`SceneDesc::meshes`].
    MeshOutOfRange {
        instance: u32,
        mesh: u32,
        meshes: usize,
    },
    /// An instance names a material that is not in [`SceneDesc::materials`].
    MaterialOutOfRange {
        instance: u32,
        material: u32,
        materials: usize,
    },
    /// A per-corner attribute list of a mesh does not have one entry per triangle.
    AttributeCount {
        mesh: u32,
        attribute: &'static str,
        expected: usize,
        actual: usize,
    },
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SceneError::Empty { instances: 0, .. } => write!(f, "the scene has no shapes"),
            SceneError::Empty { instances, skipped } => write!(
                f,
                "the scene has no renderable shapes ({skipped} of {instances} instances skipped \
                 as degenerate)"
            ),
            SceneError::MeshOutOfRange {
                instance,
                mesh,
                meshes,
            } => {
                write!(
                    f,
                    "instance {instance} uses mesh {mesh}, but the scene has {meshes} meshes"
                )
            }
            SceneError::MaterialOutOfRange {
                instance,
                material,
                materials,
            } => write!(
                f,
                "instance {instance} uses material {material}, but the scene has {materials} \
                 materials"
            ),
            SceneError::AttributeCount {
                mesh,
                attribute,
                expected,
                actual,
            } => write!(
                f,
                "mesh {mesh}: {attribute} has {actual} entries, expected one per triangle \
                 ({expected})"
            ),
        }
    }
}

impl std::error::Error for SceneError {}

/// Why an instance was left out of the scene (it is then never hit).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkipReason {
    /// `world_from_object` holds NaN or ±∞.
    NonFiniteTransform,
    /// `world_from_object` has no (finite) inverse.
    SingularTransform,
    /// A size is zero or NaN, or no part is enabled.
    DegenerateShape,
    /// The mesh has no triangle left after dropping degenerate ones.
    EmptyMesh,
}

/// One instance left out by [`Scene::build`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SkippedInstance {
    /// Index into [`SceneDesc::instances`].
    pub instance: u32,
    pub reason: SkipReason,
}

/// Sizes of the built scene, for the CLI's statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneStats {
    /// Instances in the scene (skipped ones not counted).
    pub instances: usize,
    /// Instances left out (see [`Scene::skipped`]).
    pub skipped_instances: usize,
    /// Instances of analytic shapes.
    pub analytic_instances: usize,
    /// Instances of meshes.
    pub mesh_instances: usize,
    /// Meshes built (each once, however many instances use it).
    pub meshes: usize,
    /// Triangles stored, each mesh counted once.
    pub triangles_unique: usize,
    /// Triangles as placed in the world: each mesh counted once per instance.
    pub triangles_instanced: usize,
    /// Triangles dropped while building (zero area, NaN or ±∞ vertices, indices out of
    /// range), each mesh counted once.
    pub degenerate_triangles: usize,
    /// Nodes of the top-level BVH (8-wide, 256 bytes each).
    pub top_nodes: usize,
    /// Nodes of all mesh BVHs together (8-wide, 256 bytes each).
    pub mesh_nodes: usize,
    /// Deepest BVH (top and mesh levels counted separately).
    pub max_depth: u32,
    /// Bytes of the acceleration structures (nodes, leaf triangles, instance records); the
    /// description's own arrays are not counted.
    pub accel_bytes: usize,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Analytic(Analytic),
    /// Index into `Scene::meshes`.
    Mesh(u32),
}

/// A world-space form of an analytic instance, tested without mapping the ray into object
/// space. Found at build time; the same surface up to float rounding.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fast {
    /// Use `object_from_world` and the object-space test.
    General,
    /// A Sphere under a similarity (rotation, possibly a reflection, times a uniform scale,
    /// plus translation): a world sphere.
    Sphere { centre: Vec3, radius: f32 },
    /// A Cuboid under a positive per-axis scale plus translation: a world box, whose faces
    /// keep their object-space part numbers.
    Cuboid { centre: Vec3, half: Vec3 },
}

/// Relative tolerance of the similarity test: the world surface then departs from the exact
/// one by about this fraction of its size, far below a pixel and near f32 rounding.
const SIMILAR_EPS: f32 = 1e-6;

/// Whether any surface of `desc` can have a transparency above 0 (texture alpha included).
fn has_transparency(desc: &SceneDesc) -> bool {
    desc.materials.iter().any(|m| {
        m.transparency > 0.0
            || m.part_colors.iter().any(|c| c[3] > 0.0)
            || m.texture
                .is_some_and(|t| texture::may_be_translucent(desc, &t))
    }) || desc
        .meshes
        .iter()
        .any(|m| !m.corner_colors.is_empty() && m.colors.iter().any(|c| c[3] > 0.0))
}

/// The world-space form of analytic shape `a` under `m`, where there is one.
fn fast_form(a: &Analytic, m: &Affine3A) -> Fast {
    let c = [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis].map(Vec3::from);
    let centre = Vec3::from(m.translation);
    match *a {
        Analytic::Sphere { radius } => {
            // Columns orthogonal and of one length s: MᵀM = s²·I.
            let s2 = (c[0].length_squared() + c[1].length_squared() + c[2].length_squared()) / 3.0;
            let tol = SIMILAR_EPS * s2;
            let ok = c.iter().all(|v| (v.length_squared() - s2).abs() <= tol)
                && c[0].dot(c[1]).abs() <= tol
                && c[0].dot(c[2]).abs() <= tol
                && c[1].dot(c[2]).abs() <= tol;
            let r = radius * s2.sqrt();
            if ok && s2 > 0.0 && r.is_finite() && r > 0.0 {
                Fast::Sphere { centre, radius: r }
            } else {
                Fast::General
            }
        }
        Analytic::Cuboid { half } => {
            let diag = Vec3::new(c[0].x, c[1].y, c[2].z);
            let off = Vec3::new(c[0].y, c[0].z, c[1].x)
                .abs()
                .max(Vec3::new(c[1].z, c[2].x, c[2].y).abs());
            let ok =
                diag.min_element() > 0.0 && off.max_element() <= SIMILAR_EPS * diag.min_element();
            let h = half * diag;
            if ok && h.is_finite() && h.min_element() > 0.0 {
                Fast::Cuboid { centre, half: h }
            } else {
                Fast::General
            }
        }
        _ => Fast::General,
    }
}

/// Which instances a query tests: all, or all but the one a ray leaves when it cannot meet
/// it again ([`Scene::leaves_convex`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Filter {
    skip: u32,
}

impl Filter {
    /// Every instance.
    pub const ALL: Filter = Filter { skip: u32::MAX };

    #[inline(always)]
    fn rejects(&self, p: &Placed) -> bool {
        p.index == self.skip
    }
}

/// An instance as the traversal needs it.
#[derive(Clone, Copy, Debug)]
struct Placed {
    object_from_world: Affine3A,
    fast: Fast,
    kind: Kind,
    cull_back: bool,
    /// A closed convex solid (sphere, box, cone with its bottom, cylinder with both caps):
    /// a ray leaving its surface outward cannot meet it again.
    convex: bool,
    /// Index into [`SceneDesc::instances`].
    index: u32,
}

/// A mesh's 8-wide BVH with its triangle packets (in leaf order).
#[derive(Debug, Default)]
struct MeshAccel {
    bvh: Bvh8,
    packets: Vec<Tri4>,
    triangles: usize,
    dropped: usize,
    depth: u32,
}

/// A scene ready for ray queries: the description plus its two-level BVH. Immutable; share it
/// between threads by reference.
#[derive(Debug)]
pub struct Scene {
    desc: SceneDesc,
    top: Bvh8,
    /// Instances in top-level leaf order.
    placed: Vec<Placed>,
    /// For each description instance, its position in `placed`, or `u32::MAX` if skipped.
    slot: Vec<u32>,
    /// Per instance of the description: the inverse transpose of its linear part, mapping
    /// object-space normals to world space.
    world_normal_from_object: Vec<Mat3A>,
    /// Built meshes (only those some instance uses).
    meshes: Vec<MeshAccel>,
    skipped: Vec<SkippedInstance>,
    stats: SceneStats,
    /// Union of the instances' object boxes' transformed corners.
    bounds: Aabb,
    /// Some surface can have a transparency above 0 ([`Scene::has_transparency`]).
    transparent: bool,
    /// The CPU has AVX: mesh traversal uses the 256-bit node test.
    #[cfg(target_arch = "x86_64")]
    avx: bool,
}

/// The closest hit so far; `(t, instance, prim)` compared lexicographically so that exact
/// ties are resolved the same way whatever order the traversal visits instances in.
#[derive(Clone, Copy)]
struct Best {
    t: f32,
    instance: u32,
    prim: u32,
    u: f32,
    v: f32,
    found: bool,
}

impl Best {
    /// Starts at `(t_max, 0, 0)`, which no hit at exactly `t_max` beats: the range is open.
    fn new(t_max: f32) -> Best {
        Best {
            t: t_max,
            instance: 0,
            prim: 0,
            u: 0.0,
            v: 0.0,
            found: false,
        }
    }

    #[inline(always)]
    fn offer(&mut self, t: f32, instance: u32, prim: u32, u: f32, v: f32) -> bool {
        if t < self.t || (t == self.t && (instance, prim) < (self.instance, self.prim)) {
            *self = Best {
                t,
                instance,
                prim,
                u,
                v,
                found: true,
            };
            true
        } else {
            false
        }
    }
}

/// Checks a transform and returns `object_from_world`.
fn invert(world_from_object: &Affine3A) -> Result<Affine3A, SkipReason> {
    let m = world_from_object;
    if !(m.matrix3.is_finite() && m.translation.is_finite()) {
        return Err(SkipReason::NonFiniteTransform);
    }
    let det = m.matrix3.determinant();
    // Compare the determinant with the product of the column lengths (the largest it can
    // be): a ratio this small means the columns are parallel to f32 precision.
    let scale = m.matrix3.x_axis.length() * m.matrix3.y_axis.length() * m.matrix3.z_axis.length();
    if !det.is_normal() || det.abs() <= scale * 1e-12 {
        return Err(SkipReason::SingularTransform);
    }
    let inv = m.inverse();
    if !(inv.matrix3.is_finite() && inv.translation.is_finite()) {
        return Err(SkipReason::SingularTransform);
    }
    Ok(inv)
}

/// Validates an analytic shape. Negative sizes are taken by magnitude (an Inventor file may
/// say `width -2`); zero or NaN sizes, or no enabled part, make it degenerate.
fn analytic(shape: &Shape) -> Option<Analytic> {
    let ok = |x: f32| x.is_finite() && x != 0.0;
    match *shape {
        Shape::Sphere { radius } => ok(radius).then_some(Analytic::Sphere {
            radius: radius.abs(),
        }),
        Shape::Cuboid { half } => {
            let half = half.abs();
            (half.is_finite() && half.max_element() > 0.0).then_some(Analytic::Cuboid { half })
        }
        Shape::Cone(mut c) => {
            c.bottom_radius = c.bottom_radius.abs();
            c.height = c.height.abs();
            c.parts &= Cone::SIDES | Cone::BOTTOM;
            (ok(c.bottom_radius) && ok(c.height) && c.parts != 0).then_some(Analytic::Cone(c))
        }
        Shape::Cylinder(mut c) => {
            c.radius = c.radius.abs();
            c.height = c.height.abs();
            c.parts &= Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM;
            (ok(c.radius) && ok(c.height) && c.parts != 0).then_some(Analytic::Cylinder(c))
        }
        Shape::Mesh(_) => None,
    }
}

fn check_mesh(id: usize, mesh: &Mesh) -> Result<(), SceneError> {
    let n = mesh.triangles.len();
    for (attribute, len) in [
        ("corner_normals", mesh.corner_normals.len()),
        ("corner_colors", mesh.corner_colors.len()),
        ("corner_uvs", mesh.corner_uvs.len()),
    ] {
        if len != 0 && len != n {
            return Err(SceneError::AttributeCount {
                mesh: id as u32,
                attribute,
                expected: n,
                actual: len,
            });
        }
    }
    Ok(())
}

/// Grows a world box by a few ulps of its coordinates, so that the rounding of the f32
/// formulas that made it never leaves part of the shape outside.
fn pad(b: Aabb) -> Aabb {
    let e = (b.min.abs().max(b.max.abs())) * (8.0 * f32::EPSILON) + Vec3::splat(f32::MIN_POSITIVE);
    Aabb::new(b.min - e, b.max + e)
}

/// The tight world box of an analytic shape, far smaller than the box around its object
/// box's corners once rotated (a rotated sphere's corner box grows by up to √3). With M the
/// linear part and row i of M written mᵢ: a sphere of radius r spans r·|mᵢ| around its
/// centre; a disk of radius R in the object xz plane spans R·√(mᵢₓ² + mᵢ𝓏²) around its
/// centre; a cylinder is the sweep of its cap disk along the axis, a cone the hull of its base
/// disk and apex; a cuboid's corner box is already exact.
fn analytic_world_box(a: &Analytic, m: &Affine3A) -> Aabb {
    let l = m.matrix3.transpose(); // rows of M as columns
    let rows = [
        Vec3::from(l.x_axis),
        Vec3::from(l.y_axis),
        Vec3::from(l.z_axis),
    ];
    let t = Vec3::from(m.translation);
    let disk = |r: f32| {
        Vec3::from_array(std::array::from_fn(|i| {
            r * (rows[i].x * rows[i].x + rows[i].z * rows[i].z).sqrt()
        }))
    };
    let b = match *a {
        Analytic::Sphere { radius } => {
            let e = Vec3::from_array(std::array::from_fn(|i| radius * rows[i].length()));
            Aabb::new(t - e, t + e)
        }
        Analytic::Cuboid { .. } => a.bounds().transformed(m),
        Analytic::Cylinder(c) => {
            let axis = Vec3::from(m.matrix3.y_axis) * (0.5 * c.height);
            let e = axis.abs() + disk(c.radius);
            Aabb::new(t - e, t + e)
        }
        Analytic::Cone(c) => {
            let axis = Vec3::from(m.matrix3.y_axis) * (0.5 * c.height);
            let (apex, base) = (t + axis, t - axis);
            let e = disk(c.bottom_radius);
            Aabb::new(base - e, base + e).union(&Aabb::new(apex, apex))
        }
    };
    pad(b)
}

/// A mesh instance's world box: the union of the transformed corner boxes of the mesh BVH
/// root's children, tighter than the transformed root box when the instance is rotated.
fn mesh_world_box(bvh: &Bvh8, m: &Affine3A) -> Aabb {
    let Some(root) = bvh.nodes.first() else {
        return bvh.bounds.transformed(m);
    };
    let mut b = Aabb::EMPTY;
    for lane in 0..8 {
        let (q, l) = (lane / 4, lane % 4);
        let child = Aabb::new(
            Vec3::new(root.b[0][q][l], root.b[2][q][l], root.b[4][q][l]),
            Vec3::new(root.b[1][q][l], root.b[3][q][l], root.b[5][q][l]),
        );
        if !child.is_empty() {
            b = b.union(&child.transformed(m));
        }
    }
    pad(b)
}

/// Builds a mesh's BVH, dropping triangles with an index out of range, a non-finite vertex,
/// or zero area (their cross product is exactly zero: they can never be hit).
fn build_mesh(mesh: &Mesh) -> MeshAccel {
    // In parallel, order kept: one thread's pass over a million triangles was a few percent
    // of the build. An indexed map writes the result in place (a `filter_map` collects pieces
    // and copies them together); the rare unusable triangles are marked with a NaN vertex,
    // counted, and removed afterwards only when there are some.
    let bad = std::sync::atomic::AtomicUsize::new(0);
    let mut tris: Vec<([Vec3; 3], u32)> = mesh
        .triangles
        .par_iter()
        .enumerate()
        .with_min_len(1 << 12)
        .map(|(i, idx)| {
            let usable = |[a, b, c]: [Vec3; 3]| {
                if !(a.is_finite() && b.is_finite() && c.is_finite()) {
                    return false;
                }
                let n = (b - a).cross(c - a);
                n != Vec3::ZERO && n.is_finite()
            };
            match idx.map(|k| mesh.positions.get(k as usize).copied()) {
                [Some(a), Some(b), Some(c)] if usable([a, b, c]) => ([a, b, c], i as u32),
                _ => {
                    bad.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    ([Vec3::NAN; 3], i as u32)
                }
            }
        })
        .collect();
    let dropped = bad.into_inner();
    if dropped > 0 {
        // Usable triangles have finite vertices.
        tris.retain(|t| !t.0[0].x.is_nan());
    }
    let bin = Bvh::build_with(
        tris.len(),
        |i| Aabb::from_points(tris[i].0),
        BuildParams::TRIANGLES,
    );
    // Each leaf (≤ max_leaf = 8 triangles) becomes packets of four, the last one padded,
    // gathered through the build's order (no reordered copy of the triangles). The collapse
    // only numbers the packets, as runs of the build order; they are filled afterwards in
    // parallel: the gather reads the triangles in an order unrelated to their own, and done
    // inside the collapse it was most of that step (on teapot.iv's 65 280 triangles about
    // 3 ms of a 17 ms build on two cores, on one thread while the other waited).
    let (bvh, runs) = Bvh8::from_binary_runs(&bin, |first, count, runs: &mut Vec<(u32, u32)>| {
        for at in (first..first + count).step_by(4) {
            runs.push((at as u32, (first + count - at).min(4) as u32));
        }
    });
    let packets: Vec<Tri4> = runs
        .par_iter()
        .with_min_len(1 << 10)
        .map(|&(at, n)| {
            let mut four = [([Vec3::ZERO; 3], 0u32); 4];
            let order = bin
                .order
                .get(at as usize..(at + n) as usize)
                .unwrap_or_default();
            for (slot, &i) in four.iter_mut().zip(order) {
                *slot = tris[i as usize];
            }
            Tri4::new(&four[..order.len()])
        })
        .collect();
    MeshAccel {
        bvh,
        packets,
        triangles: tris.len(),
        dropped,
        depth: bin.depth,
    }
}

impl Scene {
    /// Builds the acceleration structures. Instances with a non-invertible or non-finite
    /// transform, degenerate sizes or only degenerate triangles are skipped and listed in
    /// [`Scene::skipped`]; degenerate triangles are dropped and counted in the stats.
    ///
    /// # Errors
    /// [`SceneError::Empty`] when no instance is left and there is no overlay to draw;
    /// [`SceneError::MeshOutOfRange`],
    /// [`SceneError::MaterialOutOfRange`] and [`SceneError::AttributeCount`] for an
    /// inconsistent description.
    pub fn build(desc: SceneDesc) -> Result<Scene, SceneError> {
        for (i, inst) in desc.instances.iter().enumerate() {
            if let Shape::Mesh(m) = inst.shape {
                if m.0 as usize >= desc.meshes.len() {
                    return Err(SceneError::MeshOutOfRange {
                        instance: i as u32,
                        mesh: m.0,
                        meshes: desc.meshes.len(),
                    });
                }
            }
            if inst.material.0 as usize >= desc.materials.len() {
                return Err(SceneError::MaterialOutOfRange {
                    instance: i as u32,
                    material: inst.material.0,
                    materials: desc.materials.len(),
                });
            }
        }
        for (i, m) in desc.meshes.iter().enumerate() {
            check_mesh(i, m)?;
        }

        // Build each used mesh once, in parallel.
        let mut mesh_slot = vec![u32::MAX; desc.meshes.len()];
        let mut used = Vec::new();
        for inst in &desc.instances {
            if let Shape::Mesh(m) = inst.shape {
                let s = &mut mesh_slot[m.0 as usize];
                if *s == u32::MAX {
                    *s = used.len() as u32;
                    used.push(m.0 as usize);
                }
            }
        }
        let meshes: Vec<MeshAccel> = used
            .par_iter()
            .map(|&m| build_mesh(&desc.meshes[m]))
            .collect();

        let mut stats = SceneStats::default();
        let mut skipped = Vec::new();
        let mut placed = Vec::with_capacity(desc.instances.len());
        let mut boxes = Vec::with_capacity(desc.instances.len());
        let mut bounds = Aabb::EMPTY;
        let mut world_normal_from_object = Vec::with_capacity(desc.instances.len());
        for (i, inst) in desc.instances.iter().enumerate() {
            let skip = |reason| SkippedInstance {
                instance: i as u32,
                reason,
            };
            let inv = invert(&inst.world_from_object);
            world_normal_from_object.push(
                inv.map(|m| m.matrix3.transpose())
                    .unwrap_or(Mat3A::IDENTITY),
            );
            let object_from_world = match inv {
                Ok(m) => m,
                Err(reason) => {
                    skipped.push(skip(reason));
                    continue;
                }
            };
            let (kind, object_box) = match inst.shape {
                Shape::Mesh(m) => {
                    let slot = mesh_slot[m.0 as usize];
                    let mesh = &meshes[slot as usize];
                    if mesh.triangles == 0 {
                        skipped.push(skip(SkipReason::EmptyMesh));
                        continue;
                    }
                    (Kind::Mesh(slot), mesh.bvh.bounds)
                }
                ref shape => match analytic(shape) {
                    Some(a) => (Kind::Analytic(a), a.bounds()),
                    None => {
                        skipped.push(skip(SkipReason::DegenerateShape));
                        continue;
                    }
                },
            };
            let world_box = match kind {
                Kind::Analytic(a) => analytic_world_box(&a, &inst.world_from_object),
                Kind::Mesh(m) => mesh_world_box(&meshes[m as usize].bvh, &inst.world_from_object),
            };
            if world_box.is_empty() || !world_box.min.is_finite() || !world_box.max.is_finite() {
                skipped.push(skip(SkipReason::NonFiniteTransform));
                continue;
            }
            // Inventor's rule for the scene box (viewAll): the object box's corners.
            bounds = bounds.union(&object_box.transformed(&inst.world_from_object));
            match kind {
                Kind::Analytic(_) => stats.analytic_instances += 1,
                Kind::Mesh(m) => {
                    stats.mesh_instances += 1;
                    stats.triangles_instanced += meshes[m as usize].triangles;
                }
            }
            boxes.push(world_box);
            let fast = match kind {
                Kind::Analytic(a) => fast_form(&a, &inst.world_from_object),
                Kind::Mesh(_) => Fast::General,
            };
            placed.push(Placed {
                object_from_world,
                fast,
                kind,
                cull_back: inst.sidedness == Sidedness::CullBack,
                convex: match inst.shape {
                    Shape::Sphere { .. } | Shape::Cuboid { .. } => true,
                    Shape::Cone(c) => {
                        c.parts & (Cone::SIDES | Cone::BOTTOM) == Cone::SIDES | Cone::BOTTOM
                    }
                    Shape::Cylinder(c) => {
                        let all = Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM;
                        c.parts & all == all
                    }
                    Shape::Mesh(_) => false,
                },
                index: i as u32,
            });
        }
        // A scene of lines or points only has an overlay to draw and no surface.
        if placed.is_empty() && desc.overlay.is_empty() {
            return Err(SceneError::Empty {
                instances: desc.instances.len(),
                skipped: skipped.len(),
            });
        }

        let top_bin = Bvh::build(&boxes, BuildParams::INSTANCES);
        let placed: Vec<Placed> = top_bin.order.iter().map(|&i| placed[i as usize]).collect();
        // Leaves hold up to max_leaf = 2 instances, referenced in place.
        let top = Bvh8::from_binary(&top_bin, |first, count| (first, count));
        let mut slot = vec![u32::MAX; desc.instances.len()];
        for (k, p) in placed.iter().enumerate() {
            slot[p.index as usize] = k as u32;
        }

        stats.instances = placed.len();
        stats.skipped_instances = skipped.len();
        stats.meshes = meshes.len();
        stats.triangles_unique = meshes.iter().map(|m| m.triangles).sum();
        stats.degenerate_triangles = meshes.iter().map(|m| m.dropped).sum();
        stats.top_nodes = top.nodes.len();
        stats.mesh_nodes = meshes.iter().map(|m| m.bvh.nodes.len()).sum();
        stats.max_depth = meshes.iter().map(|m| m.depth).fold(top_bin.depth, u32::max);
        stats.accel_bytes = (stats.top_nodes + stats.mesh_nodes)
            * std::mem::size_of::<WideNode<2>>()
            + meshes.iter().map(|m| m.packets.len()).sum::<usize>() * std::mem::size_of::<Tri4>()
            + placed.len() * (std::mem::size_of::<Placed>() + 4)
            + world_normal_from_object.len() * std::mem::size_of::<Mat3A>();

        let transparent = has_transparency(&desc);
        Ok(Scene {
            desc,
            transparent,
            top,
            placed,
            slot,
            world_normal_from_object,
            meshes,
            skipped,
            stats,
            bounds,
            #[cfg(target_arch = "x86_64")]
            avx: crate::simd::wide_simd(),
        })
    }

    /// Whether any surface can have a transparency above 0 (a material's, a part colour's or
    /// a mesh corner colour's): shadow rays then look at what they cross instead of stopping
    /// at the first hit.
    pub fn has_transparency(&self) -> bool {
        self.transparent
    }

    /// Chooses the 8-wide node test: with `true` (the default) 256-bit AVX where the CPU has
    /// it, with `false` always two 128-bit halves. The answers are bit for bit the same; this
    /// exists so that tests and benchmarks can compare the two paths.
    pub fn set_wide_simd(&mut self, enabled: bool) {
        #[cfg(target_arch = "x86_64")]
        {
            self.avx = enabled && crate::simd::wide_simd();
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = enabled;
    }

    /// The description the scene was built from.
    pub fn desc(&self) -> &SceneDesc {
        &self.desc
    }

    /// Instances left out by [`Scene::build`], in description order.
    pub fn skipped(&self) -> &[SkippedInstance] {
        &self.skipped
    }

    /// Sizes of the built structures.
    pub fn stats(&self) -> &SceneStats {
        &self.stats
    }

    /// World box of all instances: the union of their object boxes' transformed corners,
    /// Inventor's rule for viewAll (spec §4.6). The BVH itself uses tighter boxes.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The closest hit with `t_min < t < t_max`, or `None`. `ray.dir` need not be unit: `t`
    /// is in its units. On exactly equal `t` the lower instance index wins, then the lower
    /// primitive. A ray with a NaN, infinite or zero direction hits nothing.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        self.closest::<true>(ray, t_min, t_max, Filter::ALL)
    }

    /// [`Scene::intersect`] without the surface coordinates of analytic shapes: their `u`
    /// and `v` are 0 (triangles keep their barycentrics). For callers that only need
    /// [`Scene::interaction`], which does not read them; the coordinates cost trigonometry
    /// per hit.
    #[inline]
    pub fn intersect_no_uv(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        self.closest::<false>(ray, t_min, t_max, Filter::ALL)
    }

    /// [`Scene::intersect`] (`UV`) or [`Scene::intersect_no_uv`]: the ray check and the
    /// choice between the AVX and the portable traversal, in one place.
    #[inline]
    fn closest<const UV: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        if !valid(ray) || !self.may_reach(ray, t_min, t_max) {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: `avx` is only set when `simd::wide_simd` said so.
            return unsafe { self.intersect_avx::<UV>(ray, t_min, t_max, filter) };
        }
        self.intersect_portable::<UV>(ray, t_min, t_max, filter)
    }

    /// [`Scene::intersect`] with the 128-bit node test, kept out of line: inlined into
    /// `closest` its traversal stacks (12 KB of frame) made every AVX query pay for them too.
    #[inline(never)]
    fn intersect_portable<const UV: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        self.intersect_with::<false, UV>(ray, t_min, t_max, filter)
    }

    /// False only when `ray` (valid) surely misses every instance within `[t_min, t_max]`:
    /// one conservative slab test (Ize 2013, as the node tests) against the top level's root
    /// box, the union of the instances' world boxes, before any instance's transform or ray
    /// setup. Most camera rays of a model that does not fill the frame miss it, and this is a
    /// fifth of what the walk's setup and root test cost them. Answers are unchanged: those
    /// boxes are already padded for the rounding of the object-space tests (`pad`), which the
    /// top-level walk of a many-instance scene relies on in the same way.
    #[inline(always)]
    fn may_reach(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        let inv = Vec3A::ONE / Vec3A::from(ray.dir);
        let o = Vec3A::from(ray.origin);
        let neg = inv.cmplt(Vec3A::ZERO);
        let (lo, hi) = (
            Vec3A::from(self.top.bounds.min),
            Vec3A::from(self.top.bounds.max),
        );
        let near = (Vec3A::select(neg, hi, lo) - o) * inv;
        let far = (Vec3A::select(neg, lo, hi) - o) * (inv * crate::bvh::FAR_SCALE);
        // 0·∞ (origin on a plane, direction parallel to it) is NaN, and a comparison with
        // NaN is false: that axis keeps the bound and does not cull.
        let (mut n, mut f) = (t_min, t_max);
        for a in 0..3 {
            n = if near[a] > n { near[a] } else { n };
            f = if far[a] < f { far[a] } else { f };
        }
        n <= f
    }

    /// Whether queries from an AVX-compiled caller may use [`Scene::intersect_no_uv_inline`]
    /// with `AVX = true`: the CPU has AVX and the wide test is enabled.
    #[inline]
    pub(crate) fn uses_avx(&self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            self.avx
        }
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// [`Scene::intersect_no_uv`] inlined into its caller, so that a frame loop compiled with
    /// AVX gets the whole query without a call boundary (whose by-memory `Ray` and `Hit`
    /// cost store-forwarding stalls). Same answers.
    ///
    /// With `AVX` only call it from a function compiled with
    /// `#[target_feature(enable = "avx")]`, and only when [`Scene::uses_avx`] is true.
    #[inline(always)]
    pub(crate) fn intersect_no_uv_inline<const AVX: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        if !valid(ray) {
            return None;
        }
        self.intersect_with::<AVX, false>(ray, t_min, t_max, filter)
    }

    /// [`Scene::intersect`] compiled with AVX, so that the 8-wide node tests of both levels
    /// use 256-bit registers and the whole query inlines into one function.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn intersect_avx<const UV: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        self.intersect_with::<true, UV>(ray, t_min, t_max, filter)
    }

    #[inline(always)]
    fn intersect_with<const AVX: bool, const UV: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        let mut best = Best::new(t_max);
        if let [only] = self.placed.as_slice() {
            // One instance (a single-mesh file): its own BVH culls; the top level would only
            // repeat its root box.
            self.intersect_placed::<AVX>(only, ray, t_min, filter, &mut best);
            return best.found.then(|| self.finish::<UV>(ray, &best));
        }
        let rb = BoxRay4::new(ray.origin, ray.dir);
        let mut tm = t_max;
        self.top.traverse::<_, AVX>(
            &rb,
            t_min,
            &mut tm,
            #[inline(always)]
            |first, count, tm| {
                for p in self.placed.get(first..first + count).unwrap_or_default() {
                    self.intersect_placed::<AVX>(p, ray, t_min, filter, &mut best);
                }
                *tm = best.t;
                false
            },
        );
        best.found.then(|| self.finish::<UV>(ray, &best))
    }

    /// Prepares `beam` for the rays it holds (a block of pixels' samples, see [`Beam::push`]):
    /// every instance any of them can reach, nearest bound first, and for each mesh instance
    /// the leaves of its own BVH they can reach (in object space), also nearest first.
    /// [`Scene::intersect_beam`] then answers those rays without walking either level per
    /// ray. A bundle that would gather more than [`Beam::CAP`] top-level leaves, or rays that
    /// are not finite, leave the beam unused (the queries walk the trees as usual); a mesh
    /// whose leaves overflow [`Beam::CAP_MESH`] is walked per ray.
    ///
    /// With `AVX`, as for [`Scene::intersect_no_uv_inline`].
    #[inline(always)]
    pub(crate) fn prepare_beam<const AVX: bool>(&self, beam: &mut Beam) {
        beam.used = false;
        beam.cands.clear();
        beam.mesh_leaves.clear();
        if beam.rays.is_empty() || !beam.rays.iter().all(valid) {
            return;
        }
        let Some(bundle) = BeamRay::new(&beam.rays) else {
            return;
        };
        let bundle = bundle.with_far(beam.t_far.unwrap_or(f32::INFINITY));
        let mut top = std::mem::take(&mut beam.scratch);
        top.clear();
        let fits = self.top.beam_leaves::<AVX>(&bundle, &mut top, Beam::CAP);
        if fits {
            for leaf in &top {
                for k in leaf.first..leaf.first + leaf.count {
                    beam.cands.push(Cand {
                        near: leaf.near,
                        placed: k,
                        leaves: NO_LEAVES,
                    });
                }
            }
        }
        beam.scratch = top;
        if !fits {
            return;
        }
        sort_by_near(&mut beam.cands, |c| c.near);
        for c in beam.cands.iter_mut() {
            let Some(p) = self.placed.get(c.placed as usize) else {
                continue;
            };
            let Kind::Mesh(m) = p.kind else { continue };
            // The object-space rays exactly as `intersect_placed` computes them.
            let object = beam.rays.iter().map(|r| {
                Ray::new(
                    p.object_from_world.transform_point3(r.origin),
                    p.object_from_world.transform_vector3(r.dir),
                )
            });
            beam.object.clear();
            beam.object.extend(object);
            let Some(b) = BeamRay::new(&beam.object) else {
                continue;
            };
            // t is the same in object space (directions are not renormalised).
            let b = b.with_far(beam.t_far.unwrap_or(f32::INFINITY));
            let start = beam.mesh_leaves.len();
            let mesh = &self.meshes[m as usize];
            if mesh
                .bvh
                .beam_leaves::<AVX>(&b, &mut beam.mesh_leaves, Beam::CAP_MESH)
            {
                sort_by_near(&mut beam.mesh_leaves[start..], |l| l.near);
                c.leaves = (start as u32, beam.mesh_leaves.len() as u32);
            } else {
                beam.mesh_leaves.truncate(start);
            }
        }
        beam.used = true;
    }

    /// [`Scene::intersect_no_uv_inline`] for ray `i` of `beam`, the same answer: the
    /// instances and mesh leaves are all those the tree walks could reach for that ray,
    /// visited until one starts beyond the closest hit so far, and each is tested exactly as
    /// there (hits on exact ties are decided by [`Best::offer`], whatever the order). Before
    /// [`Scene::prepare_beam`] (or when it left the beam unused) the trees are walked.
    ///
    /// With `AVX`, as for [`Scene::intersect_no_uv_inline`].
    #[inline(always)]
    pub(crate) fn intersect_beam<const AVX: bool>(
        &self,
        beam: &Beam,
        i: usize,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        let ray = beam.rays.get(i)?;
        if !beam.used {
            return self.intersect_no_uv_inline::<AVX>(ray, t_min, t_max, filter);
        }
        let mut best = Best::new(t_max);
        self.walk_beam::<AVX, false>(beam, ray, t_min, filter, &mut best);
        best.found.then(|| self.finish::<false>(ray, &best))
    }

    /// [`Scene::occluded`] for ray `i` of `beam`: whether anything is hit with
    /// `t_min < t < t_max`, stopping at the first hit found. The same answer as the tree walk
    /// (the beam holds every instance and mesh leaf the ray could reach); before
    /// [`Scene::prepare_beam`], or when it left the beam unused, the trees are walked.
    ///
    /// With `AVX`, as for [`Scene::intersect_no_uv_inline`].
    #[inline(always)]
    pub(crate) fn occluded_beam<const AVX: bool>(
        &self,
        beam: &Beam,
        i: usize,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> bool {
        let Some(ray) = beam.rays.get(i) else {
            return false;
        };
        if !valid(ray) {
            return false;
        }
        if !beam.used {
            return self.occluded_with::<AVX>(ray, t_min, t_max, filter);
        }
        let mut best = Best::new(t_max);
        self.walk_beam::<AVX, true>(beam, ray, t_min, filter, &mut best);
        best.found
    }

    /// The walk of [`Scene::intersect_beam`], and with `ANY` of [`Scene::occluded_beam`]
    /// (which stops at the first hit): the instances the beam gathered for `ray`, and each
    /// mesh instance's gathered leaves, in order until one starts beyond the closest hit so
    /// far (`best.t`, which is t_max until something is found).
    #[inline(always)]
    fn walk_beam<const AVX: bool, const ANY: bool>(
        &self,
        beam: &Beam,
        ray: &Ray,
        t_min: f32,
        filter: Filter,
        best: &mut Best,
    ) {
        for c in &beam.cands {
            if c.near > best.t {
                break;
            }
            let Some(p) = self.placed.get(c.placed as usize) else {
                continue;
            };
            let (Kind::Mesh(m), Some(leaves)) = (
                p.kind,
                beam.mesh_leaves
                    .get(c.leaves.0 as usize..c.leaves.1 as usize),
            ) else {
                self.intersect_placed::<AVX>(p, ray, t_min, filter, best);
                if ANY && best.found {
                    return;
                }
                continue;
            };
            if filter.rejects(p) {
                continue;
            }
            let mesh = &self.meshes[m as usize];
            let o = p.object_from_world.transform_point3(ray.origin);
            let d = p.object_from_world.transform_vector3(ray.dir);
            let tr = TriRay4::new(o, d);
            for leaf in leaves {
                if leaf.near > best.t {
                    break;
                }
                let (first, count) = (leaf.first as usize, leaf.count as usize);
                for pk in mesh.packets.get(first..first + count).unwrap_or_default() {
                    offer_packet(&tr, pk, t_min, p, best);
                }
                if ANY && best.found {
                    return;
                }
            }
        }
    }

    /// The winner's [`Hit`]; analytic shapes get their surface coordinates only here, and
    /// only with `UV`.
    #[inline(always)]
    fn finish<const UV: bool>(&self, ray: &Ray, best: &Best) -> Hit {
        let mut hit = Hit {
            t: best.t,
            instance: best.instance,
            prim: best.prim,
            u: best.u,
            v: best.v,
        };
        if !UV {
            return hit;
        }
        if let Some(p) = self.placed_of(hit.instance) {
            if let Kind::Analytic(a) = p.kind {
                let o = p.object_from_world.transform_point3(ray.origin);
                let d = p.object_from_world.transform_vector3(ray.dir);
                [hit.u, hit.v] = a.surface_uv(o + hit.t * d, hit.prim);
            }
        }
        hit
    }

    /// The instances a ray leaving `it` along `dir` must test ([`Scene::intersect_from`]):
    /// all but the surface's own when it is a closed convex solid and the ray leaves it
    /// outward (the geometric normal of analytic shapes is outward), else all. Exact, and it
    /// spares the shadow and mirror rays of convex shapes one test each.
    #[inline]
    pub(crate) fn leaves_convex(&self, it: &Interaction, dir: Vec3) -> Filter {
        match self.placed_of(it.instance) {
            Some(p) if p.convex && dir.dot(it.n_geom) > 0.0 => Filter { skip: it.instance },
            _ => Filter::ALL,
        }
    }

    /// True when anything is hit with `t_min < t < t_max` (shadow rays). Stops at the first
    /// hit found.
    #[inline]
    pub fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        self.occluded_from(ray, t_min, t_max, Filter::ALL)
    }

    /// [`Scene::intersect`] for each ray of a batch: `hits[i]` is the closest hit of `rays[i]`
    /// with `t_min < t < t_max`, exactly the answer of tracing it alone (whole hits: t to the
    /// bit, instance, triangle, u, v), in one call compiled for the CPU's widest node test.
    /// With AVX, runs of eight rays walk the trees as packets (see `intersect_many_with`).
    ///
    /// # Panics
    /// When `hits` is shorter than `rays`.
    pub fn intersect_many(&self, rays: &[Ray], t_min: f32, t_max: f32, hits: &mut [Option<Hit>]) {
        assert!(
            hits.len() >= rays.len(),
            "intersect_many: fewer hit slots than rays"
        );
        let hits = &mut hits[..rays.len()];
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: `avx` is only set when the CPU has AVX.
            return unsafe { self.intersect_many_avx(rays, t_min, t_max, hits) };
        }
        self.intersect_many_with::<false>(rays, t_min, t_max, hits);
    }

    /// [`Scene::intersect_many`]'s work, compiled with AVX or not. With AVX each run of eight
    /// rays of which at least `PACKET_MIN` can reach the scene's box walks both levels as one
    /// packet (`hybrid.rs`, ARCHITECTURE.md "Batches walk the trees eight rays at a time");
    /// fewer, and every ray without AVX, walk alone. (Gathered bundles, the frames' beams,
    /// lost to single walks here: a bundle's lane tests every gathered leaf up to its hit.)
    #[inline(always)]
    fn intersect_many_with<const AVX: bool>(
        &self,
        rays: &[Ray],
        t_min: f32,
        t_max: f32,
        hits: &mut [Option<Hit>],
    ) {
        #[cfg(target_arch = "x86_64")]
        if AVX {
            for (rs, hs) in rays.chunks(LANES).zip(hits.chunks_mut(LANES)) {
                let mut lanes = 0u32;
                for (l, r) in rs.iter().enumerate() {
                    // Without branches: which rays pass is data, not a pattern to predict.
                    lanes |= ((valid(r) & self.may_reach(r, t_min, t_max)) as u32) << l;
                }
                if lanes.count_ones() < PACKET_MIN {
                    for (l, (r, h)) in rs.iter().zip(hs.iter_mut()).enumerate() {
                        *h = (lanes & (1 << l) != 0)
                            .then(|| self.intersect_with::<AVX, true>(r, t_min, t_max, Filter::ALL))
                            .flatten();
                    }
                    continue;
                }
                let lane_rays: [Ray; LANES] = std::array::from_fn(|l| {
                    rs.get(l).copied().unwrap_or(Ray::new(Vec3::ZERO, Vec3::Z))
                });
                let mut best = [Best::new(t_max); LANES];
                self.intersect_packet8(&lane_rays, lanes, t_min, &mut best);
                for (l, (r, h)) in rs.iter().zip(hs.iter_mut()).enumerate() {
                    *h = best[l].found.then(|| self.finish::<true>(r, &best[l]));
                }
            }
            return;
        }
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = if valid(r) && self.may_reach(r, t_min, t_max) {
                self.intersect_with::<AVX, true>(r, t_min, t_max, Filter::ALL)
            } else {
                None
            };
        }
    }

    /// [`Scene::occluded_many`]'s work, compiled with AVX or not: one any-hit walk a ray.
    /// Rays from different points toward one light make loose packets, and an any-hit walk
    /// ends early, so packets cost more than they saved: the packet walk of
    /// `intersect_many`, tried here, took 50–66 % more instructions on the samples' shadow
    /// rays. The frames' shadow bundles of analytic scenes (a block's rays toward one light)
    /// still use packets: on spheres.iv they measured ahead in time.
    ///
    /// What neighbouring shadow rays do share is their blocker (the shadow cache of Haines and
    /// Greenberg 1986): the previous ray's blocker, its instance and for a mesh the leaf
    /// holding the blocking triangle, is tried first, and only when it does not block is the
    /// ray walked. The answer is the walk's: the cached leaf counts only when the walk would
    /// reach it ([`WideBvh::admits`]) and the tests the walk would make there find a hit.
    #[inline(always)]
    fn occluded_many_with<const AVX: bool>(
        &self,
        rays: &[Ray],
        t_min: f32,
        t_max: f32,
        blocked: &mut [bool],
    ) {
        let mut cache = ShadowCache::default();
        for (r, b) in rays.iter().zip(blocked.iter_mut()) {
            *b = self.occluded_cached::<AVX>(r, t_min, t_max, Filter::ALL, &mut cache);
        }
    }

    /// [`Scene::occluded_from`] trying the blocker `cache` holds first (see
    /// [`Scene::occluded_many`]), and leaving in it this ray's blocker, if any: for runs of
    /// neighbouring shadow rays toward one light. The answer is the walk's.
    #[inline(always)]
    pub(crate) fn occluded_cached<const AVX: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
        cache: &mut ShadowCache,
    ) -> bool {
        if !valid(ray) {
            return false;
        }
        if let Some(k) = &cache.0 {
            if self.blocks::<AVX>(k, ray, t_min, t_max, filter) {
                #[cfg(test)]
                tests::CACHE_HITS.with(|c| c.set(c.get() + 1));
                return true;
            }
        }
        cache.0 = self.occluded_by::<AVX, true>(ray, t_min, t_max, filter);
        cache.0.is_some()
    }

    /// Whether `blocker` (found by [`Scene::occluded_by`] for an earlier ray) blocks `ray`
    /// the way the walk of `ray` would find it: its top-level and mesh leaf boxes admit the
    /// ray, and the instance's own test (the analytic shape, or the mesh leaf's packets)
    /// hits. Inlined, as the walk is: the out-of-line AVX versions of both tried first made
    /// shadow batches 3–10 % dearer in instructions.
    #[inline(always)]
    fn blocks<const AVX: bool>(
        &self,
        blocker: &Blocker,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> bool {
        let Some(p) = self.placed.get(blocker.placed as usize) else {
            return false;
        };
        if filter.rejects(p) {
            return false;
        }
        // A scene of one instance has no top-level walk.
        if self.placed.len() > 1
            && !self.top.admits::<AVX>(
                blocker.top,
                &BoxRay4::new(ray.origin, ray.dir),
                t_min,
                t_max,
            )
        {
            return false;
        }
        let Kind::Mesh(m) = p.kind else {
            // An analytic shape: its own test, as the walk makes it.
            return self
                .occluded_placed::<AVX, false>(p, ray, t_min, t_max, filter)
                .is_some();
        };
        let mesh = &self.meshes[m as usize];
        let o = p.object_from_world.transform_point3(ray.origin);
        let d = p.object_from_world.transform_vector3(ray.dir);
        let (first, count) = leaf_items(blocker.items);
        let Some(pks) = mesh.packets.get(first as usize..(first + count) as usize) else {
            return false;
        };
        if !mesh
            .bvh
            .admits::<AVX>(blocker.leaf, &BoxRay4::new(o, d), t_min, t_max)
        {
            return false;
        }
        let tr = TriRay4::new(o, d);
        pks.iter()
            .any(|pk| packet_blocks(&tr, pk, t_min, t_max, p.cull_back))
    }

    /// [`Scene::intersect_many`] compiled with AVX.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn intersect_many_avx(
        &self,
        rays: &[Ray],
        t_min: f32,
        t_max: f32,
        hits: &mut [Option<Hit>],
    ) {
        self.intersect_many_with::<true>(rays, t_min, t_max, hits);
    }

    /// [`Scene::occluded_many`] compiled with AVX.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn occluded_many_avx(&self, rays: &[Ray], t_min: f32, t_max: f32, blocked: &mut [bool]) {
        self.occluded_many_with::<true>(rays, t_min, t_max, blocked);
    }

    /// [`Scene::occluded`] for each ray of a batch: `blocked[i]` is true when anything is hit
    /// by `rays[i]` with `t_min < t < t_max` (an any-hit query: the first opaque hit found ends
    /// that ray's walk). For shadow rays toward a point light, give `dir = light − origin` and
    /// `t_max = 1`.
    ///
    /// # Panics
    /// When `blocked` is shorter than `rays`.
    pub fn occluded_many(&self, rays: &[Ray], t_min: f32, t_max: f32, blocked: &mut [bool]) {
        assert!(
            blocked.len() >= rays.len(),
            "occluded_many: fewer answer slots than rays"
        );
        let blocked = &mut blocked[..rays.len()];
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: as in `intersect_many`.
            return unsafe { self.occluded_many_avx(rays, t_min, t_max, blocked) };
        }
        self.occluded_many_with::<false>(rays, t_min, t_max, blocked);
    }

    /// [`Scene::intersect_no_uv`] testing only the instances `filter` admits (from
    /// [`Scene::leaves_convex`]: not a convex instance the ray leaves outward, which it cannot
    /// meet again).
    #[inline]
    pub(crate) fn intersect_from(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Hit> {
        self.closest::<false>(ray, t_min, t_max, filter)
    }

    /// [`Scene::occluded`] testing only the instances `filter` admits, as for
    /// [`Scene::intersect_from`].
    #[inline]
    pub(crate) fn occluded_from(&self, ray: &Ray, t_min: f32, t_max: f32, filter: Filter) -> bool {
        // No `may_reach` here: shadow rays start on a surface, inside the scene's box.
        if !valid(ray) {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: as in `intersect`.
            return unsafe { self.occluded_avx(ray, t_min, t_max, filter) };
        }
        self.occluded_portable(ray, t_min, t_max, filter)
    }

    /// [`Scene::occluded`] with the 128-bit node test, out of line as
    /// [`Scene::intersect_portable`].
    #[inline(never)]
    fn occluded_portable(&self, ray: &Ray, t_min: f32, t_max: f32, filter: Filter) -> bool {
        self.occluded_with::<false>(ray, t_min, t_max, filter)
    }

    /// [`Scene::occluded`] compiled with AVX.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn occluded_avx(&self, ray: &Ray, t_min: f32, t_max: f32, filter: Filter) -> bool {
        self.occluded_with::<true>(ray, t_min, t_max, filter)
    }

    #[inline(always)]
    fn occluded_with<const AVX: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> bool {
        self.occluded_by::<AVX, false>(ray, t_min, t_max, filter)
            .is_some()
    }

    /// The any-hit walk: `Some` when something blocks `ray`. With `TRACK` the answer says
    /// what did and where its leaves hang (for [`Scene::blocks`]); without, its fields are
    /// [`NONE`] and the walk carries no parent references.
    #[inline(always)]
    fn occluded_by<const AVX: bool, const TRACK: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<Blocker> {
        if let [only] = self.placed.as_slice() {
            return self
                .occluded_placed::<AVX, TRACK>(only, ray, t_min, t_max, filter)
                .map(|(leaf, items)| Blocker {
                    top: NONE,
                    placed: 0,
                    leaf,
                    items,
                });
        }
        let rb = BoxRay4::new(ray.origin, ray.dir);
        let mut found = None;
        self.top.traverse_any::<_, AVX, TRACK>(
            &rb,
            t_min,
            t_max,
            #[inline(always)]
            |first, count, top| {
                for (i, p) in self
                    .placed
                    .get(first..first + count)
                    .unwrap_or_default()
                    .iter()
                    .enumerate()
                {
                    if let Some((leaf, items)) =
                        self.occluded_placed::<AVX, TRACK>(p, ray, t_min, t_max, filter)
                    {
                        found = Some(Blocker {
                            top: if TRACK {
                                self.top.leaf_ref(top, first, count)
                            } else {
                                NONE
                            },
                            placed: (first + i) as u32,
                            leaf,
                            items,
                        });
                        return true;
                    }
                }
                false
            },
        );
        found
    }

    /// The same answer as [`Scene::intersect`] without the BVHs: every primitive of every
    /// instance is tested. A reference for tests; far too slow for rendering.
    pub fn intersect_brute_force(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        if !valid(ray) {
            return None;
        }
        let mut best = Best::new(t_max);
        for p in &self.placed {
            let o = p.object_from_world.transform_point3(ray.origin);
            let d = p.object_from_world.transform_vector3(ray.dir);
            match p.kind {
                Kind::Analytic(a) => {
                    if let Some((t, prim)) = a.intersect(o, d, t_min, best.t, p.cull_back) {
                        best.offer(t, p.index, prim, 0.0, 0.0);
                    }
                }
                Kind::Mesh(m) => {
                    let tr = TriRay4::new(o, d);
                    for pk in &self.meshes[m as usize].packets {
                        offer_packet(&tr, pk, t_min, p, &mut best);
                    }
                }
            }
        }
        best.found.then(|| self.finish::<true>(ray, &best))
    }

    fn placed_of(&self, instance: u32) -> Option<&Placed> {
        let s = *self.slot.get(instance as usize)?;
        self.placed.get(s as usize)
    }

    #[inline(always)]
    fn intersect_placed<const AVX: bool>(
        &self,
        p: &Placed,
        ray: &Ray,
        t_min: f32,
        filter: Filter,
        best: &mut Best,
    ) {
        if filter.rejects(p) {
            return;
        }
        if let Some(found) = intersect_fast(p, ray, t_min, best.t) {
            if let Some((t, prim)) = found {
                best.offer(t, p.index, prim, 0.0, 0.0);
            }
            return;
        }
        let o = p.object_from_world.transform_point3(ray.origin);
        let d = p.object_from_world.transform_vector3(ray.dir);
        match p.kind {
            Kind::Analytic(a) => {
                if let Some((t, prim)) = a.intersect(o, d, t_min, best.t, p.cull_back) {
                    best.offer(t, p.index, prim, 0.0, 0.0);
                }
            }
            Kind::Mesh(m) => {
                mesh_closest::<AVX>(&self.meshes[m as usize], o, d, t_min, p, best);
            }
        }
    }

    /// Whether anything of instance `p` blocks `ray`: `Some((leaf, items))` when it does,
    /// for a mesh with `TRACK` the blocking leaf's parent and child references (see
    /// [`Blocker`]), else [`NONE`] for both.
    #[inline(always)]
    fn occluded_placed<const AVX: bool, const TRACK: bool>(
        &self,
        p: &Placed,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        filter: Filter,
    ) -> Option<(u32, u32)> {
        const ANALYTIC: Option<(u32, u32)> = Some((NONE, NONE));
        if filter.rejects(p) {
            return None;
        }
        if let Some(found) = intersect_fast(p, ray, t_min, t_max) {
            return ANALYTIC.filter(|_| matches!(found, Some((t, _)) if t < t_max));
        }
        let o = p.object_from_world.transform_point3(ray.origin);
        let d = p.object_from_world.transform_vector3(ray.dir);
        match p.kind {
            Kind::Analytic(a) => ANALYTIC.filter(|_| {
                matches!(a.intersect(o, d, t_min, t_max, p.cull_back), Some((t, _)) if t < t_max)
            }),
            Kind::Mesh(m) => mesh_any::<AVX, TRACK>(
                &self.meshes[m as usize],
                o,
                d,
                t_min,
                t_max,
                p.cull_back,
            ),
        }
    }

    /// The largest curvature (1/world length) of the surface at a hit, for the spread of the
    /// ray cones it reflects: a sphere's or a cone's or cylinder's side 1/radius (under the
    /// instance's smallest scale), flat parts and meshes 0 (a mesh's interpolated normals
    /// are not looked at).
    pub(crate) fn curvature(&self, hit: &Hit) -> f32 {
        let (Some(p), Some(inst)) = (
            self.placed_of(hit.instance),
            self.desc.instances.get(hit.instance as usize),
        ) else {
            return 0.0;
        };
        let Kind::Analytic(a) = p.kind else {
            return 0.0;
        };
        let m = &inst.world_from_object.matrix3;
        let scale = m
            .x_axis
            .length()
            .min(m.y_axis.length())
            .min(m.z_axis.length());
        let radius = match a {
            Analytic::Sphere { radius } => radius,
            Analytic::Cylinder(c) if hit.prim == 0 => c.radius,
            Analytic::Cone(c) if hit.prim == 0 => c.bottom_radius,
            _ => return 0.0,
        };
        let r = radius * scale;
        if r > 0.0 && r.is_finite() {
            1.0 / r
        } else {
            0.0
        }
    }

    /// The full surface record of a hit returned by [`Scene::intersect`] for `ray`: world
    /// point, unit geometric and shading normals (object-space normals mapped by the inverse
    /// transpose of `world_from_object`, then normalised), and the colour after bindings:
    /// per-corner colours interpolated, or the material's per-part colour for analytic shapes
    /// (cycling when the list is shorter than the parts), or its diffuse and transparency.
    ///
    /// The geometric normal is the surface's front: outward for analytic shapes, the side of
    /// the CCW normal `(v1−v0)×(v2−v0)` for triangles (the side whose dot product with a
    /// front-facing ray is negative in every space). A hit that does not belong to this scene
    /// gets a record facing the ray with the default colour.
    ///
    /// `p_error` bounds the point's rounding error, for rays that leave the surface
    /// ([`Interaction::spawn`]).
    #[inline]
    pub fn interaction(&self, ray: &Ray, hit: &Hit) -> Interaction {
        self.interaction_with::<true>(ray, hit)
    }

    /// [`Scene::interaction`] inlined into its caller: for the frame's loop over a block's
    /// camera hits, where the call and the record it returns through memory cost more than
    /// the analytic shapes' own work.
    #[inline(always)]
    pub(crate) fn interaction_inline(&self, ray: &Ray, hit: &Hit) -> Interaction {
        self.interaction_with::<true>(ray, hit)
    }

    /// [`Scene::interaction`] without the error bound (`p_error` is zero): for shading that
    /// spawns no rays, which should not pay for it.
    // Always inlined: the textured interaction's extra code made the compiler stop inlining
    // it into the tile loop, which cost untextured frames 2 % more instructions.
    #[inline(always)]
    pub(crate) fn interaction_for_shading(&self, ray: &Ray, hit: &Hit) -> Interaction {
        self.interaction_with::<false>(ray, hit)
    }

    /// An object-space normal of instance `instance` in world space, unit length (zero for
    /// a zero normal). Its own inlined function, not a closure of `interaction_with`: the
    /// closures there are called from several places, and one left out of line got no target
    /// features in the AVX frame loop and took its arguments through memory.
    #[inline(always)]
    fn world_normal(&self, instance: u32, n: Vec3) -> Vec3 {
        (self.world_normal_from_object[instance as usize] * n).normalize_or_zero()
    }

    #[inline(always)]
    fn interaction_with<const ERR: bool>(&self, ray: &Ray, hit: &Hit) -> Interaction {
        let fallback = || {
            let n = (-ray.dir).normalize_or(Vec3::Z);
            let m = crate::scene::Material::default();
            let p = ray.at(hit.t);
            Interaction {
                p,
                n_geom: n,
                n_shading: n,
                color: [m.diffuse.x, m.diffuse.y, m.diffuse.z, m.transparency],
                instance: hit.instance,
                // o + t·d: two roundings of each term, and the hit distance's own error.
                p_error: if ERR {
                    gamma(4) * (ray.origin.abs() + (hit.t * ray.dir).abs())
                } else {
                    Vec3::ZERO
                },
                uv: Vec2::ZERO,
                duv: [Vec3::ZERO; 2],
            }
        };
        let (Some(p), Some(inst)) = (
            self.placed_of(hit.instance),
            self.desc.instances.get(hit.instance as usize),
        ) else {
            return fallback();
        };
        // Looked up only by the paths that need it (not world-space spheres and boxes).
        let to_world_n = |n: Vec3| self.world_normal(hit.instance, n);
        let material = self.desc.materials.get(inst.material.0 as usize);
        let base = material.map_or([0.8, 0.8, 0.8, 0.0], |m| {
            [m.diffuse.x, m.diffuse.y, m.diffuse.z, m.transparency]
        });
        match p.kind {
            Kind::Analytic(a) => {
                // Points are projected onto the surface (in f64, rounded once to f32), so
                // their error is that of the projection and of the transform back to world.
                let (p_world, n, p_error) = match p.fast {
                    // A similarity maps the sphere's outward normals to the world sphere's:
                    // no trip through object space.
                    Fast::Sphere { centre, radius } => {
                        let n = (ray.at(hit.t) - centre).normalize_or(Vec3::Y);
                        let rn = radius * n;
                        let e = if ERR {
                            gamma(5) * (centre.abs() + rn.abs())
                        } else {
                            Vec3::ZERO
                        };
                        (centre + rn, n, e)
                    }
                    Fast::Cuboid { centre, half } => {
                        // Positive axis scales keep the faces' axes and signs.
                        let (p_rel, n) =
                            Analytic::cuboid_surface_point(half, ray.at(hit.t) - centre, hit.prim);
                        let e = if ERR {
                            gamma(3) * (centre.abs() + p_rel.abs())
                        } else {
                            Vec3::ZERO
                        };
                        (centre + p_rel, n, e)
                    }
                    Fast::General => {
                        let o = p.object_from_world.transform_point3(ray.origin);
                        let d = p.object_from_world.transform_vector3(ray.dir);
                        let (p_obj, n_obj) = a.surface_point(o + hit.t * d, hit.prim);
                        let m = &inst.world_from_object;
                        let p_world = m.transform_point3(p_obj);
                        let e = if ERR {
                            transformed_error(m, p_obj, gamma(2) * p_obj.abs())
                                + inverse_mapping_error(m, &p.object_from_world, p_world)
                        } else {
                            Vec3::ZERO
                        };
                        (p_world, to_world_n(n_obj), e)
                    }
                };
                let color = match material {
                    Some(m) if !m.part_colors.is_empty() => {
                        m.part_colors[hit.prim as usize % m.part_colors.len()]
                    }
                    _ => base,
                };
                let tex = match material.and_then(|m| m.texture.as_ref()) {
                    None => TexCoord::default(),
                    Some(map) => {
                        let p_obj = p.object_from_world.transform_point3(p_world);
                        let normal_m = &self.world_normal_from_object[hit.instance as usize];
                        texture::analytic_coords(map, &a, p_obj, hit.prim, normal_m, n)
                    }
                };
                Interaction {
                    p: p_world,
                    n_geom: n,
                    n_shading: n,
                    color,
                    instance: hit.instance,
                    p_error,
                    uv: tex.uv,
                    duv: tex.duv,
                }
            }
            Kind::Mesh(_) => {
                let Shape::Mesh(id) = inst.shape else {
                    return fallback();
                };
                let Some(mesh) = self.desc.meshes.get(id.0 as usize) else {
                    return fallback();
                };
                let Some(idx) = mesh.triangles.get(hit.prim as usize) else {
                    return fallback();
                };
                let Some([a, b, c]) = corners(&mesh.positions, *idx) else {
                    return fallback();
                };
                let w = [1.0 - hit.u - hit.v, hit.u, hit.v];
                let p_obj = w[0] * a + w[1] * b + w[2] * c;
                let n_geom = to_world_n((b - a).cross(c - a));
                let n_shading = mesh
                    .corner_normals
                    .get(hit.prim as usize)
                    .and_then(
                        #[inline(always)]
                        |&ci| {
                            let [na, nb, nc] = corners(&mesh.normals, ci)?;
                            let n = to_world_n(w[0] * na + w[1] * nb + w[2] * nc);
                            (n != Vec3::ZERO && n.is_finite()).then_some(n)
                        },
                    )
                    .unwrap_or(n_geom);
                let color = mesh
                    .corner_colors
                    .get(hit.prim as usize)
                    .and_then(
                        #[inline(always)]
                        |&ci| {
                            let [ca, cb, cc] = corners(&mesh.colors, ci)?;
                            let mix = |j: usize| w[0] * ca[j] + w[1] * cb[j] + w[2] * cc[j];
                            Some([mix(0), mix(1), mix(2), mix(3)])
                        },
                    )
                    .unwrap_or(base);
                // Barycentric interpolation: γ(7)·Σ|wᵢ·vᵢ| (pbrt-v4 §6.8.5). And the
                // watertight test's error in t for a ray leaving p, as a distance: its
                // vertex differences and products carry errors of a few ulps of the largest
                // vertex offset from the origin (pbrt-v4's δt, §6.8.4), so the origin must
                // clear the plane by more than that.
                let m = &inst.world_from_object;
                let p_world = m.transform_point3(p_obj);
                let tex = match material.and_then(|mat| mat.texture.as_ref()) {
                    None => TexCoord::default(),
                    Some(map) => {
                        let world = [
                            m.transform_point3(a),
                            m.transform_point3(b),
                            m.transform_point3(c),
                        ];
                        let normal_m = &self.world_normal_from_object[hit.instance as usize];
                        texture::mesh_coords(map, mesh, hit.prim, w, p_obj, world, normal_m, n_geom)
                    }
                };
                Interaction {
                    p: p_world,
                    n_geom,
                    n_shading,
                    color,
                    instance: hit.instance,
                    uv: tex.uv,
                    duv: tex.duv,
                    p_error: if ERR {
                        let reach = (a - p_obj)
                            .abs()
                            .max((b - p_obj).abs())
                            .max((c - p_obj).abs())
                            .max_element();
                        let e_obj = gamma(7)
                            * ((w[0] * a).abs() + (w[1] * b).abs() + (w[2] * c).abs())
                            + Vec3::splat(gamma(12) * reach);
                        transformed_error(m, p_obj, e_obj)
                            + inverse_mapping_error(m, &p.object_from_world, p_world)
                    } else {
                        Vec3::ZERO
                    },
                }
            }
        }
    }
}

/// A bundle of rays (a block of pixels' samples) and what they can reach, for
/// [`Scene::prepare_beam`] and [`Scene::intersect_beam`]. Reused from block to block so that
/// no query allocates. Rays are taken by index, so a query cannot name a ray the lists were
/// not gathered for.
#[derive(Debug, Default)]
pub(crate) struct Beam {
    rays: Vec<Ray>,
    /// The instances the rays can reach, sorted by a lower bound of the entry distance.
    cands: Vec<Cand>,
    /// Per mesh candidate, the mesh leaves the rays can reach (lower bound, packets), each
    /// candidate's run sorted by the bound.
    mesh_leaves: Vec<BeamLeaf>,
    /// Scratch: top-level leaves, and the rays in one instance's object space.
    scratch: Vec<BeamLeaf>,
    object: Vec<Ray>,
    /// Whether `cands` was gathered for `rays`.
    used: bool,
    /// The largest t_max any query of the rays will use (`None`: unbounded).
    t_far: Option<f32>,
}

/// An instance a bundle can reach.
#[derive(Clone, Copy, Debug)]
struct Cand {
    near: f32,
    /// Index into `Scene::placed`.
    placed: u32,
    /// Range of `Beam::mesh_leaves` ([`NO_LEAVES`]: walk the instance per ray).
    leaves: (u32, u32),
}

/// An empty range: no gathered leaves.
const NO_LEAVES: (u32, u32) = (u32::MAX, u32::MAX);

/// Stable insertion sort by a key: the lists are a few dozen entries, often nearly sorted.
fn sort_by_near<T: Copy>(v: &mut [T], key: impl Fn(&T) -> f32) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && key(&v[j - 1]) > key(&v[j]) {
            v.swap(j - 1, j);
            j -= 1;
        }
    }
}

impl Beam {
    /// Most top-level leaves a bundle gathers; past it single rays are cheaper.
    pub const CAP: usize = 64;
    /// Most leaves gathered in one mesh instance's BVH.
    pub const CAP_MESH: usize = 64;

    /// Removes the rays (the beam is unused until [`Scene::prepare_beam`]).
    pub fn clear(&mut self) {
        self.used = false;
        self.rays.clear();
        self.t_far = None;
    }

    /// No query of this beam will ask beyond `t_far` (the rays' t_max, e.g. 1 for shadow
    /// rays toward a point light), so leaves past it need not be gathered. Queries with a
    /// larger t_max after [`Scene::prepare_beam`] would miss hits: set it only as a promise.
    pub fn set_far(&mut self, t_far: f32) {
        self.t_far = Some(t_far);
    }

    /// Adds a ray (the beam is unused until [`Scene::prepare_beam`]).
    pub fn push(&mut self, ray: Ray) {
        self.used = false;
        self.rays.push(ray);
    }

    /// Replaces the rays.
    #[cfg(test)]
    pub fn fill(&mut self, rays: impl IntoIterator<Item = Ray>) {
        self.clear();
        rays.into_iter().for_each(|r| self.push(r));
    }

    pub fn rays(&self) -> &[Ray] {
        &self.rays
    }

    /// Whether the last [`Scene::prepare_beam`] gathered the instances.
    #[cfg(test)]
    pub fn used(&self) -> bool {
        self.used
    }

    /// How many mesh candidates got their own leaves (for tests).
    #[cfg(test)]
    pub fn meshes_gathered(&self) -> usize {
        self.cands.iter().filter(|c| c.leaves != NO_LEAVES).count()
    }
}

/// The world-space test of an instance with a [`Fast`] form: `None` when it has none,
/// else the hit as [`Analytic::intersect`] gives it. `t` is the same parameter as in
/// object space, since the ray is not renormalised there.
#[inline(always)]
fn intersect_fast(p: &Placed, ray: &Ray, t_min: f32, t_max: f32) -> Option<Option<(f32, u32)>> {
    match p.fast {
        Fast::General => None,
        Fast::Sphere { centre, radius } => {
            let o = ray.origin - centre;
            let d = ray.dir;
            // Most spheres a ray reaches in the BVH it misses: reject those in f32 first.
            // g/a is the vector from the centre to the ray's closest point; its f32 error is
            // below ~1e-6·|o|, so with this margin (ten times that, plus 1e-4 of the radius)
            // only sure misses are rejected and every answer stays the f64 test's.
            let a = d.length_squared();
            let g = a * o - o.dot(d) * d;
            let bound = a * (radius * (1.0 + 1e-4) + 1e-5 * o.abs().element_sum());
            if g.length_squared() > bound * bound {
                return Some(None);
            }
            Some(Analytic::Sphere { radius }.intersect(o, d, t_min, t_max, p.cull_back))
        }
        Fast::Cuboid { centre, half } => {
            let o = ray.origin - centre;
            Some(Analytic::Cuboid { half }.intersect(o, ray.dir, t_min, t_max, p.cull_back))
        }
    }
}

/// The values at a triangle's three corners `ci` (indices into `values`), or `None` if one
/// is out of range. Plain code, not `array::map`, whose closure stayed an out-of-line call
/// in the AVX frame loop.
#[inline(always)]
fn corners<T: Copy>(values: &[T], ci: [u32; 3]) -> Option<[T; 3]> {
    let at = |k: u32| values.get(k as usize).copied();
    Some([at(ci[0])?, at(ci[1])?, at(ci[2])?])
}

/// Closest hit in one mesh instance (object-space ray `o + t·d`), offered to `best`. The ray
/// is prepared here, inside the (possibly AVX-compiled) caller, so that parts the chosen node
/// test does not use are never computed.
#[inline(always)]
fn mesh_closest<const AVX: bool>(
    mesh: &MeshAccel,
    o: Vec3,
    d: Vec3,
    t_min: f32,
    p: &Placed,
    best: &mut Best,
) {
    let boxes = BoxRay4::new(o, d);
    // The triangle test's setup waits for the first leaf.
    let mut tri: Option<TriRay4> = None;
    mesh_closest_from::<AVX>(mesh, ROOT, &boxes, &mut tri, o, d, t_min, p, best);
}

/// [`mesh_closest`] below child reference `start` of the mesh's tree, with the ray's box test
/// setup made and its triangle test setup in `tri` (made at the first leaf if `None`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn mesh_closest_from<const AVX: bool>(
    mesh: &MeshAccel,
    start: u32,
    boxes: &BoxRay4,
    tri: &mut Option<TriRay4>,
    o: Vec3,
    d: Vec3,
    t_min: f32,
    p: &Placed,
    best: &mut Best,
) {
    let mut tm = best.t;
    mesh.bvh.traverse_from::<_, AVX>(
        start,
        boxes,
        t_min,
        &mut tm,
        #[inline(always)]
        |first, count, tm| {
            let tr = lazy_tri_ray(tri, o, d);
            for pk in mesh.packets.get(first..first + count).unwrap_or_default() {
                offer_packet(tr, pk, t_min, p, best);
            }
            *tm = best.t;
            false
        },
    );
}

/// The triangle test's ray setup, made the first time a walk reaches a leaf (most camera rays
/// of a sparse scene miss every leaf). Written out rather than `Option::get_or_insert_with`,
/// which the compiler left as a call in the AVX walk.
#[inline(always)]
fn lazy_tri_ray(slot: &mut Option<TriRay4>, o: Vec3, d: Vec3) -> &TriRay4 {
    match slot {
        Some(tr) => tr,
        None => slot.insert(TriRay4::new(o, d)),
    }
}

/// Any hit with `t_min < t < t_max` in one mesh instance: `Some((leaf, items))` when there is
/// one, with `TRACK` the blocking leaf's parent and child references (see [`Blocker`]), else
/// [`NONE`] for both.
#[inline(always)]
fn mesh_any<const AVX: bool, const TRACK: bool>(
    mesh: &MeshAccel,
    o: Vec3,
    d: Vec3,
    t_min: f32,
    t_max: f32,
    cull_back: bool,
) -> Option<(u32, u32)> {
    let boxes = BoxRay4::new(o, d);
    let mut tri: Option<TriRay4> = None;
    let mut found = None;
    mesh.bvh.traverse_any::<_, AVX, TRACK>(
        &boxes,
        t_min,
        t_max,
        #[inline(always)]
        |first, count, node| {
            let tr = lazy_tri_ray(&mut tri, o, d);
            for pk in mesh.packets.get(first..first + count).unwrap_or_default() {
                if packet_blocks(tr, pk, t_min, t_max, cull_back) {
                    found = Some(if TRACK {
                        (
                            mesh.bvh.leaf_ref(node, first, count),
                            leaf_child(first, count),
                        )
                    } else {
                        (NONE, NONE)
                    });
                    return true;
                }
            }
            false
        },
    );
    found
}

/// Whether a triangle of packet `pk` is hit with `t_min < t < t_max`.
#[inline(always)]
fn packet_blocks(tr: &TriRay4, pk: &Tri4, t_min: f32, t_max: f32, cull_back: bool) -> bool {
    let h = triangle::intersect4(tr, pk, t_min, t_max, cull_back);
    // t ≤ t_max from the test; the any-hit range is open at t_max.
    let below = (0..4)
        .filter(|&l| h.t[l] < t_max)
        .fold(0, |m, l| m | 1 << l);
    h.mask & below != 0
}

/// The blocker of the last shadow ray of a run that was blocked, for
/// [`Scene::occluded_cached`]; empty at first.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct ShadowCache(Option<Blocker>);

/// What blocked a shadow ray, for trying it first on the next ([`Scene::occluded_many`]).
#[derive(Clone, Copy, Debug)]
struct Blocker {
    /// The parent reference (node index · 8 + slot) of the top-level leaf holding the
    /// instance (unused in a scene of one instance, which has no top-level walk).
    top: u32,
    /// The instance: its index in `Scene::placed`.
    placed: u32,
    /// For a mesh, the parent reference of the leaf holding the blocking triangle in the
    /// mesh's tree; [`NONE`] for an analytic shape.
    leaf: u32,
    /// For a mesh, that leaf's child reference (its packets); [`NONE`] for an analytic shape.
    items: u32,
}

/// Tests a packet and offers its hits (lower triangle index first on exact ties, which
/// `Best::offer` decides whatever the lane order).
#[inline(always)]
fn offer_packet(tr: &TriRay4, pk: &Tri4, t_min: f32, p: &Placed, best: &mut Best) {
    let h = triangle::intersect4(tr, pk, t_min, best.t, p.cull_back);
    let mut m = h.mask;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        best.offer(h.t[l], p.index, pk.prim[l], h.u[l], h.v[l]);
    }
}

/// Rays the traversal can handle: finite origin, finite non-zero direction. In three
/// vector operations: `x·0` is 0 exactly when `x` is finite (NaN for ±∞ and NaN), so the sum
/// of both vectors times 0 is all zeros only when all six components are finite.
#[inline(always)]
fn valid(ray: &Ray) -> bool {
    let (o, d) = (Vec3A::from(ray.origin), Vec3A::from(ray.dir));
    (o * 0.0 + d * 0.0).cmpeq(Vec3A::ZERO).all() && d.cmpne(Vec3A::ZERO).any()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Instance, LightSetId, Material, MaterialId};
    use glam::{Mat3, Quat};

    thread_local! {
        /// Shadow rays [`Scene::occluded_cached`] answered from its cache, on this thread.
        pub(super) static CACHE_HITS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    }

    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn f(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
        }
        fn v(&mut self, lo: f32, hi: f32) -> Vec3 {
            Vec3::new(self.f(lo, hi), self.f(lo, hi), self.f(lo, hi))
        }
    }

    /// One instance of `shape` under `m`, with its placed record.
    fn single(shape: Shape, m: Affine3A, sidedness: Sidedness) -> Scene {
        let desc = SceneDesc {
            materials: vec![Material::default()],
            instances: vec![Instance {
                shape,
                world_from_object: m,
                material: MaterialId(0),
                lights: LightSetId(0),
                sidedness,
            }],
            ..SceneDesc::default()
        };
        Scene::build(desc).expect("scene builds")
    }

    type Answer = Option<(f32, u32)>;

    /// The fast world-space answer and the general object-space one for `ray`.
    fn both(s: &Scene, ray: &Ray, t_min: f32) -> (Answer, Answer) {
        let p = &s.placed[0];
        let fast = intersect_fast(p, ray, t_min, f32::INFINITY).expect("has a fast form");
        let Kind::Analytic(a) = p.kind else {
            panic!("analytic instance expected")
        };
        let o = p.object_from_world.transform_point3(ray.origin);
        let d = p.object_from_world.transform_vector3(ray.dir);
        (fast, a.intersect(o, d, t_min, f32::INFINITY, p.cull_back))
    }

    #[track_caller]
    fn same(fast: Answer, general: Answer) {
        match (fast, general) {
            (Some((tf, pf)), Some((tg, pg))) => {
                assert_eq!(pf, pg, "part: {fast:?} vs {general:?}");
                assert!((tf - tg).abs() <= 1e-4 * tg.abs().max(1.0), "{tf} vs {tg}");
            }
            (None, None) => {}
            _ => panic!("fast {fast:?} vs general {general:?}"),
        }
    }

    #[test]
    fn world_sphere_equals_object_space_sphere_under_similarities() {
        let mut rng = Rng(7);
        let sides = [Sidedness::AsIs, Sidedness::CullBack];
        for i in 0..300 {
            let axis = rng.v(-1.0, 1.0).normalize_or(Vec3::Y);
            let rot = Mat3::from_quat(Quat::from_axis_angle(axis, rng.f(-3.0, 3.0)));
            // Every third a reflection: still a similarity.
            let flip = if i % 3 == 0 { -1.0 } else { 1.0 };
            let m = Affine3A::from_mat3_translation(
                rot * Mat3::from_diagonal(Vec3::new(flip, 1.0, 1.0)) * rng.f(0.2, 3.0),
                rng.v(-10.0, 10.0),
            );
            let radius = rng.f(0.2, 2.0);
            let s = single(Shape::Sphere { radius }, m, sides[i % 2]);
            assert!(matches!(s.placed[0].fast, Fast::Sphere { .. }), "{m:?}");
            let centre: Vec3 = m.translation.into();
            for _ in 0..20 {
                let o = rng.v(-20.0, 20.0);
                // Aim well inside or well outside the silhouette: grazing rays may round
                // either way in either path.
                let world_r = match s.placed[0].fast {
                    Fast::Sphere { radius, .. } => radius,
                    _ => unreachable!(),
                };
                let target: Vec3 = centre + rng.v(-0.6, 0.6) * world_r * (1 + i % 2) as f32;
                let ray = Ray::new(o, (target - o).normalize_or(Vec3::X) * rng.f(0.5, 2.0));
                let (fast, general) = both(&s, &ray, 0.0);
                if let (Some(f), Some(g)) = (fast, general) {
                    same(Some(f), Some(g));
                } else if fast.is_some() != general.is_some() {
                    // Only a grazing ray may differ: its closest approach is at the radius.
                    let oc = ray.origin - centre;
                    let d = ray.dir.normalize();
                    let miss = (oc - oc.dot(d) * d).length();
                    assert!(
                        (miss - world_r).abs() < 1e-3 * world_r,
                        "{fast:?} vs {general:?}"
                    );
                }
                // From the inside too: only the far side.
                let inside = Ray::new(centre + rng.v(-0.3, 0.3) * world_r, ray.dir);
                let (fast, general) = both(&s, &inside, 0.0);
                same(fast, general);
            }
        }
    }

    #[test]
    fn world_box_equals_object_space_cuboid_under_scale_and_translation() {
        let mut rng = Rng(11);
        let sides = [Sidedness::AsIs, Sidedness::CullBack];
        for i in 0..300 {
            let m = Affine3A::from_scale_rotation_translation(
                rng.v(0.2, 3.0),
                Quat::IDENTITY,
                rng.v(-10.0, 10.0),
            );
            let half = rng.v(0.1, 1.5);
            let s = single(Shape::Cuboid { half }, m, sides[i % 2]);
            let Fast::Cuboid { centre, half: wh } = s.placed[0].fast else {
                panic!("no fast form for {m:?}")
            };
            for _ in 0..20 {
                let o = rng.v(-20.0, 20.0);
                let target = centre + rng.v(-0.9, 0.9) * wh * (1 + i % 2) as f32;
                let ray = Ray::new(o, (target - o).normalize_or(Vec3::X));
                let (fast, general) = both(&s, &ray, 0.0);
                if fast.is_some() == general.is_some() {
                    same(fast, general);
                }
                let inside = Ray::new(centre + rng.v(-0.8, 0.8) * wh, ray.dir);
                let (fast, general) = both(&s, &inside, 0.0);
                same(fast, general);
            }
        }
    }

    #[test]
    fn sphere_pre_rejection_only_drops_misses() {
        let mut rng = Rng(5);
        for _ in 0..2000 {
            let centre = rng.v(-10.0, 10.0);
            let radius = rng.f(0.05, 2.0);
            let s = single(
                Shape::Sphere { radius },
                Affine3A::from_translation(centre),
                Sidedness::AsIs,
            );
            let d = rng.v(-1.0, 1.0).normalize_or(Vec3::X) * rng.f(0.5, 2.0);
            // A point at the grazing distance (within a few parts in a million) from the
            // centre, perpendicular to d, and an origin far back along the ray.
            let side = d.any_orthonormal_vector();
            let graze = radius * (1.0 + rng.f(-3e-6, 3e-6));
            let o = centre + side * graze - d * rng.f(1.0, 30.0);
            let ray = Ray::new(o, d);
            let fast = intersect_fast(&s.placed[0], &ray, 0.0, f32::INFINITY).expect("fast");
            let exact =
                Analytic::Sphere { radius }.intersect(o - centre, d, 0.0, f32::INFINITY, false);
            assert_eq!(fast, exact, "{ray:?} {centre} {radius}");
        }
    }

    #[test]
    fn fast_interactions_match_the_object_space_record() {
        let mut rng = Rng(3);
        for i in 0..200 {
            let rot = Mat3::from_quat(Quat::from_axis_angle(
                rng.v(-1.0, 1.0).normalize_or(Vec3::Y),
                rng.f(-3.0, 3.0),
            ));
            let (shape, m) = if i % 2 == 0 {
                let m = Affine3A::from_mat3_translation(rot * rng.f(0.2, 3.0), rng.v(-5.0, 5.0));
                (
                    Shape::Sphere {
                        radius: rng.f(0.2, 2.0),
                    },
                    m,
                )
            } else {
                let m = Affine3A::from_scale_rotation_translation(
                    rng.v(0.2, 3.0),
                    Quat::IDENTITY,
                    rng.v(-5.0, 5.0),
                );
                (
                    Shape::Cuboid {
                        half: rng.v(0.1, 1.5),
                    },
                    m,
                )
            };
            let mut s = single(shape, m, Sidedness::AsIs);
            assert_ne!(s.placed[0].fast, Fast::General);
            let centre: Vec3 = m.translation.into();
            let o = centre + rng.v(-20.0, 20.0);
            let ray = Ray::new(o, (centre + rng.v(-0.05, 0.05) - o).normalize());
            let hit = s
                .intersect(&ray, 0.0, f32::INFINITY)
                .expect("aimed at the centre");
            let fast = s.interaction(&ray, &hit);
            s.placed[0].fast = Fast::General;
            let general = s.interaction(&ray, &hit);
            let scale = fast.p.abs().max_element().max(1.0);
            assert!(
                (fast.p - general.p).length() <= 1e-5 * scale,
                "{fast:?} {general:?}"
            );
            // The hit point's f32 rounding (~1e-7 of a distance up to ~35) seen from a surface
            // as small as 0.04 tilts either path's normal by up to ~1e-4.
            assert!(
                (fast.n_geom - general.n_geom).length() <= 3e-4,
                "{fast:?} {general:?}"
            );
            assert_eq!(fast.n_shading, fast.n_geom);
        }
    }

    /// A scene of many small shapes of every kind (fast spheres and boxes, general
    /// transforms, meshes), as a field of them a bundle looks into.
    fn field(seed: u64) -> Scene {
        let mut rng = Rng(seed);
        let mut mesh = Mesh::default();
        for i in 0..60u32 {
            let c = rng.v(-1.0, 1.0);
            mesh.positions
                .extend([c, c + rng.v(-0.4, 0.4), c + rng.v(-0.4, 0.4)]);
            mesh.triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        let sides = [Sidedness::AsIs, Sidedness::TwoSided, Sidedness::CullBack];
        let instances = (0..300)
            .map(|i| {
                let at = rng.v(-8.0, 8.0);
                let (shape, m) = match i % 5 {
                    0 => (
                        Shape::Sphere {
                            radius: rng.f(0.1, 0.8),
                        },
                        Affine3A::from_translation(at),
                    ),
                    1 => (
                        Shape::Cuboid {
                            half: rng.v(0.1, 0.6),
                        },
                        Affine3A::from_translation(at),
                    ),
                    2 => (
                        Shape::Cylinder(Cylinder {
                            radius: rng.f(0.1, 0.6),
                            height: rng.f(0.2, 1.0),
                            parts: 7,
                        }),
                        Affine3A::from_mat3_translation(
                            Mat3::from_cols(rng.v(-1.0, 1.0), rng.v(-1.0, 1.0), rng.v(-1.0, 1.0)),
                            at,
                        ),
                    ),
                    3 => (
                        Shape::Sphere {
                            radius: rng.f(0.1, 0.8),
                        },
                        // Sheared: the general object-space test.
                        Affine3A::from_mat3_translation(
                            Mat3::from_cols(Vec3::X, Vec3::new(0.4, 1.0, 0.2), Vec3::Z),
                            at,
                        ),
                    ),
                    _ => (
                        Shape::Mesh(crate::scene::MeshId(0)),
                        Affine3A::from_scale_rotation_translation(
                            Vec3::splat(rng.f(0.3, 1.2)),
                            Quat::from_rotation_y(rng.f(-3.0, 3.0)),
                            at,
                        ),
                    ),
                };
                Instance {
                    shape,
                    world_from_object: m,
                    material: MaterialId(0),
                    lights: LightSetId(0),
                    sidedness: sides[i % 3],
                }
            })
            .collect();
        let desc = SceneDesc {
            materials: vec![Material::default()],
            meshes: vec![mesh],
            instances,
            ..SceneDesc::default()
        };
        Scene::build(desc).expect("scene builds")
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn prepare_beam_avx(s: &Scene, beam: &mut Beam) {
        s.prepare_beam::<true>(beam)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn intersect_beam_avx(s: &Scene, beam: &Beam, i: usize, t_min: f32) -> Option<Hit> {
        s.intersect_beam::<true>(beam, i, t_min, f32::INFINITY, Filter::ALL)
    }

    #[test]
    fn beam_answers_equal_single_rays() {
        let avx = cfg!(target_arch = "x86_64") && crate::simd::wide_simd();
        let mut rng = Rng(11);
        let (mut used, mut bundles, mut hits, mut rays, mut meshes) = (0, 0, 0, 0, 0);
        let mut beam = Beam::default();
        for seed in 0..3 {
            let s = field(seed);
            for b in 0..400 {
                // Pinhole pixels of several sizes, orthographic pixels (parallel rays from a
                // small square), and directions with a component at or across zero.
                let eye = rng.v(-20.0, 20.0) * Vec3::new(1.0, 0.5, 1.0) + Vec3::Z * 14.0;
                let target = rng.v(-8.0, 8.0);
                let mut axis = target - eye;
                if b % 7 == 0 {
                    axis.x = 0.0;
                }
                let spread = [1e-4, 2e-3, 3e-2, 0.4][b % 4];
                let ortho = b % 3 == 0;
                let side = axis.any_orthonormal_vector();
                let up = axis.normalize().cross(side);
                beam.fill((0..16).map(|_| {
                    let (u, v) = (rng.f(-1.0, 1.0), rng.f(-1.0, 1.0));
                    if ortho {
                        Ray::new(eye + (side * u + up * v) * spread * 10.0, axis)
                    } else {
                        Ray::new(eye, axis + (side * u + up * v) * spread * axis.length())
                    }
                }));
                bundles += 1;
                for use_avx in [false, true] {
                    if use_avx && !avx {
                        continue;
                    }
                    if use_avx {
                        // SAFETY: the CPU has AVX (checked above).
                        #[cfg(target_arch = "x86_64")]
                        unsafe {
                            prepare_beam_avx(&s, &mut beam)
                        };
                    } else {
                        s.prepare_beam::<false>(&mut beam);
                    }
                    used += beam.used() as u32;
                    meshes += beam.meshes_gathered();
                    for i in 0..beam.rays().len() {
                        let ray = beam.rays()[i];
                        for t_min in [0.0, rng.f(0.0, 25.0)] {
                            let want = s.intersect_no_uv(&ray, t_min, f32::INFINITY);
                            let got = if use_avx {
                                // SAFETY: as above.
                                #[cfg(target_arch = "x86_64")]
                                unsafe {
                                    intersect_beam_avx(&s, &beam, i, t_min)
                                }
                                #[cfg(not(target_arch = "x86_64"))]
                                unreachable!()
                            } else {
                                s.intersect_beam::<false>(
                                    &beam,
                                    i,
                                    t_min,
                                    f32::INFINITY,
                                    Filter::ALL,
                                )
                            };
                            assert_eq!(got, want, "seed {seed} bundle {b} ray {i} t_min {t_min}");
                            hits += want.is_some() as u32;
                            rays += 1;
                        }
                    }
                }
            }
        }
        // Not vacuous: most bundles went through the leaves, and many rays hit something.
        let runs = bundles * if avx { 2 } else { 1 };
        assert!(used * 2 > runs, "beam used in {used} of {runs} bundles");
        assert!(
            used < runs,
            "wide bundles should overflow the cap sometimes"
        );
        assert!(hits * 8 > rays, "{hits} hits of {rays} rays");
        assert!(
            meshes > 500,
            "only {meshes} mesh candidates got their own leaves"
        );
        eprintln!("beam used in {used} of {runs} bundles ({meshes} mesh leaf lists); {hits} hits of {rays} rays");
    }

    #[test]
    fn beam_of_one_instance_and_of_bad_rays() {
        let s = single(
            Shape::Sphere { radius: 1.0 },
            Affine3A::IDENTITY,
            Sidedness::AsIs,
        );
        let mut beam = Beam::default();
        beam.fill([Ray::new(Vec3::Z * 5.0, Vec3::new(1e-3, 2e-3, -1.0)); 4]);
        s.prepare_beam::<false>(&mut beam);
        assert!(beam.used());
        let want = s.intersect_no_uv(&beam.rays()[0], 0.0, f32::INFINITY);
        assert!(want.is_some());
        assert_eq!(
            s.intersect_beam::<false>(&beam, 0, 0.0, f32::INFINITY, Filter::ALL),
            want
        );
        // A non-finite ray in a bundle: not gathered, and that ray misses.
        let f = field(1);
        beam.fill([
            Ray::new(Vec3::Z * 30.0, -Vec3::Z),
            Ray::new(Vec3::Z * 30.0, Vec3::new(f32::NAN, 0.0, -1.0)),
        ]);
        f.prepare_beam::<false>(&mut beam);
        assert!(!beam.used());
        assert_eq!(
            f.intersect_beam::<false>(&beam, 1, 0.0, f32::INFINITY, Filter::ALL),
            None
        );
        // An index past the rays is no ray.
        assert_eq!(
            f.intersect_beam::<false>(&beam, 2, 0.0, f32::INFINITY, Filter::ALL),
            None
        );
    }

    /// An n × n grid of quads, two triangles each, its vertex (x, y) at `at(x, y)`.
    fn grid(n: u32, at: impl Fn(f32, f32) -> Vec3) -> Mesh {
        let mut mesh = Mesh::default();
        for y in 0..=n {
            for x in 0..=n {
                mesh.positions.push(at(x as f32, y as f32));
            }
        }
        let v = |x: u32, y: u32| y * (n + 1) + x;
        for y in 0..n {
            for x in 0..n {
                mesh.triangles.push([v(x, y), v(x + 1, y), v(x + 1, y + 1)]);
                mesh.triangles.push([v(x, y), v(x + 1, y + 1), v(x, y + 1)]);
            }
        }
        mesh
    }

    /// Exact ties everywhere: a grid of shared-edge triangles placed twice at the same
    /// transform (equal t, instances decide), once rotated, and spheres and boxes doubled.
    fn ties() -> Scene {
        let mesh = grid(8, |x, y| Vec3::new(x * 0.5 - 2.0, y * 0.5 - 2.0, 0.0));
        let inst = |shape, m, sidedness| Instance {
            shape,
            world_from_object: m,
            material: MaterialId(0),
            lights: LightSetId(0),
            sidedness,
        };
        let grid = Shape::Mesh(crate::scene::MeshId(0));
        let mut instances = vec![
            inst(grid, Affine3A::IDENTITY, Sidedness::AsIs),
            inst(grid, Affine3A::IDENTITY, Sidedness::TwoSided),
            inst(grid, Affine3A::from_rotation_x(0.7), Sidedness::CullBack),
        ];
        for k in 0..6 {
            let c = Vec3::new(k as f32 - 2.5, 0.5, 1.5);
            for _ in 0..2 {
                instances.push(inst(
                    Shape::Sphere { radius: 0.3 },
                    Affine3A::from_translation(c),
                    Sidedness::AsIs,
                ));
                instances.push(inst(
                    Shape::Cuboid {
                        half: Vec3::splat(0.2),
                    },
                    Affine3A::from_translation(c - Vec3::Y),
                    Sidedness::AsIs,
                ));
            }
        }
        let desc = SceneDesc {
            materials: vec![Material::default()],
            meshes: vec![mesh],
            instances,
            ..SceneDesc::default()
        };
        Scene::build(desc).expect("scene builds")
    }

    /// `got` is `want` but for the surface chosen among (near) ties, hit at the same `t` or
    /// within an ulp or two of it: a tree walk can cull the box of such a surface when the
    /// box's computed entry rounds past the hit found first, so which one it reports depends
    /// on the order boxes are visited in, and a packet (like the scalar beam walk before it)
    /// visits them in the beam's order, not the single ray's.
    #[track_caller]
    fn same_but_tie(got: Option<Hit>, want: Option<Hit>, ctx: &str) {
        let (Some(g), Some(w)) = (got, want) else {
            panic!("{got:?} vs {want:?}: {ctx}");
        };
        let ulps = (i64::from(g.t.to_bits()) - i64::from(w.t.to_bits())).abs();
        assert!(ulps <= 2, "{g:?} vs {w:?}: {ctx}");
        assert!(
            ulps > 0 || (g.instance, g.prim) != (w.instance, w.prim),
            "{ctx}"
        );
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn packet_avx(
        s: &Scene,
        beam: &Beam,
        q: &Query,
        hits: &mut [Option<Hit>],
        uv_hits: &mut [Option<Hit>],
        blocked: &mut [bool],
    ) -> u32 {
        s.intersect_packet::<true, false>(beam, q, hits);
        s.intersect_packet::<true, true>(beam, q, uv_hits);
        s.occluded_packet::<true>(beam, q, blocked);
        let mut best = [Best::new(0.0); LANES];
        s.packet::<true, false>(beam, q, &mut best)
    }

    #[test]
    fn packets_equal_single_rays() {
        assert!(
            !cfg!(target_arch = "x86_64") || crate::simd::wide_simd(),
            "the packet kernels need AVX, which this x86_64 CPU lacks: nothing would be tested"
        );
        #[cfg(target_arch = "x86_64")]
        {
            let mut rng = Rng(23);
            let mut beam = Beam::default();
            let (mut lanes, mut packed, mut hits, mut edge_rays) = (0u32, 0u32, 0u32, 0u32);
            let mut tie_splits = 0u32;
            let scenes = [field(0), field(1), ties()];
            for (si, s) in scenes.iter().enumerate() {
                let n_inst = s.desc().instances.len() as u32;
                for b in 0..300 {
                    let tie_scene = si == 2;
                    let eye = if tie_scene {
                        Vec3::new(rng.f(-1.0, 1.0), rng.f(-1.0, 1.0), rng.f(3.0, 6.0))
                    } else {
                        rng.v(-20.0, 20.0) * Vec3::new(1.0, 0.5, 1.0) + Vec3::Z * 14.0
                    };
                    let target = if tie_scene {
                        Vec3::new(rng.f(-1.5, 1.5), rng.f(-1.5, 1.5), 0.0)
                    } else {
                        rng.v(-8.0, 8.0)
                    };
                    let mut axis = target - eye;
                    match b % 6 {
                        0 => axis.x = 0.0,
                        // Near a diagonal: the lanes' dominant axes (permutations) differ.
                        1 => axis = Vec3::new(1.0, 1.0, rng.f(-0.01, 0.01)) * axis.length(),
                        _ => {}
                    }
                    let spread = [1e-4, 2e-3, 3e-2, 0.2][b % 4];
                    let ortho = b % 3 == 0;
                    let side = axis.any_orthonormal_vector();
                    let up = axis.normalize().cross(side);
                    beam.fill((0..16).map(|k| {
                        if tie_scene && k % 2 == 0 {
                            // Through a grid vertex or edge midpoint: edge functions 0.
                            let (gx, gy) = ((rng.next() % 9) as f32, (rng.next() % 17) as f32);
                            let p = Vec3::new(gx * 0.5 - 2.0, gy * 0.25 - 2.0, 0.0);
                            edge_rays += 1;
                            return Ray::new(eye, p - eye);
                        }
                        let (u, v) = (rng.f(-1.0, 1.0), rng.f(-1.0, 1.0));
                        if ortho {
                            Ray::new(eye + (side * u + up * v) * spread * 10.0, axis)
                        } else {
                            Ray::new(eye, axis + (side * u + up * v) * spread * axis.length())
                        }
                    }));
                    let far = if b % 5 == 0 {
                        rng.f(1.0, 30.0)
                    } else {
                        f32::INFINITY
                    };
                    if far.is_finite() {
                        beam.set_far(far);
                    }
                    // SAFETY: the CPU has AVX (asserted above).
                    unsafe { prepare_beam_avx(s, &mut beam) };
                    for first in [0, LANES] {
                        let mut q = Query::uniform(first, LANES, 0.0, far);
                        for l in 0..LANES {
                            if rng.next().is_multiple_of(3) {
                                q.t_min[l] = rng.f(0.0, 20.0);
                            }
                            if rng.next().is_multiple_of(3) {
                                q.t_max[l] = rng.f(0.0, far.min(40.0));
                            }
                            if rng.next().is_multiple_of(4) {
                                q.filter[l] = Filter {
                                    skip: (rng.next() % u64::from(n_inst)) as u32,
                                };
                            }
                        }
                        // One packet in four is short.
                        if b % 4 == 1 {
                            q.n = 1 + (rng.next() % LANES as u64) as usize;
                        }
                        let mut got = [None; LANES];
                        let mut got_uv = [None; LANES];
                        let mut got_any = [false; LANES];
                        // SAFETY: as above.
                        let done = unsafe {
                            packet_avx(s, &beam, &q, &mut got, &mut got_uv, &mut got_any)
                        };
                        packed += done.count_ones();
                        for l in 0..q.n {
                            let ray = beam.rays()[first + l];
                            let (t0, t1, f) = (q.t_min[l], q.t_max[l], q.filter[l]);
                            let want = s.intersect_from(&ray, t0, t1, f);
                            let ctx = format!("scene {si} bundle {b} lane {l} of {first}: {q:?}");
                            // The frames' reference: the scalar walk of the same beam.
                            let scalar = s.intersect_beam::<false>(&beam, first + l, t0, t1, f);
                            assert_eq!(got[l], scalar, "{ctx}");
                            if !tie_scene {
                                assert_eq!(got[l], want, "{ctx}");
                            } else if got[l] != want {
                                tie_splits += 1;
                                same_but_tie(got[l], want, &ctx);
                            }
                            let want_uv = s.closest::<true>(&ray, t0, t1, f);
                            if got[l] == want {
                                assert_eq!(got_uv[l], want_uv, "{ctx}");
                            }
                            assert_eq!(got_any[l], s.occluded_from(&ray, t0, t1, f), "{ctx}");
                            hits += want.is_some() as u32;
                            lanes += 1;
                        }
                    }
                }
            }
            // Not vacuous: most lanes went through packets, many of them hit something.
            assert!(packed * 2 > lanes, "{packed} of {lanes} lanes in packets");
            assert!(hits * 4 > lanes, "{hits} hits of {lanes} lanes");
            assert!(edge_rays > 1000);
            // Exact ties across boxes are what the tie scene is made of, yet most of them
            // are decided alike.
            assert!(
                tie_splits * 20 < hits,
                "{tie_splits} ties split of {hits} hits"
            );
            eprintln!(
                "{packed} of {lanes} lanes in packets, {hits} hits, {tie_splits} ties decided \
                 differently from the single ray's traversal"
            );
        }
    }

    #[test]
    fn any_hit_walk_agrees_with_closest_hit() {
        // The any-hit walk visits children unordered and stops at the first hit: it must
        // still say "blocked" exactly when a closest hit exists in the same open range, on
        // incoherent rays (origins inside and outside the field, every direction, axis-aligned
        // and grazing ones) with and without the wide node test.
        let mut rng = Rng(11);
        let mut s = field(3);
        let (mut blocked, mut rays) = (0, 0);
        for wide in [true, false] {
            s.set_wide_simd(wide);
            for k in 0..20_000 {
                let origin = rng.v(-12.0, 12.0);
                let mut dir = rng.v(-1.0, 1.0);
                // Axis-aligned directions: infinite reciprocals in the slab test.
                match k % 7 {
                    0 => dir = Vec3::new(dir.x, 0.0, 0.0),
                    1 => dir = Vec3::new(0.0, dir.y, dir.z),
                    _ => {}
                }
                let ray = Ray::new(origin, dir);
                let (t_min, t_max) = match k % 3 {
                    0 => (0.0, f32::INFINITY),
                    1 => (rng.f(0.0, 5.0), rng.f(5.0, 30.0)),
                    _ => (0.0, rng.f(0.0, 3.0)),
                };
                let want = s.intersect(&ray, t_min, t_max).is_some();
                assert_eq!(
                    s.occluded(&ray, t_min, t_max),
                    want,
                    "ray {k} wide {wide}: {ray:?}"
                );
                blocked += want as u32;
                rays += 1;
            }
        }
        // Not vacuous: a share of the rays is blocked (about 8 %), most are not.
        assert!(
            blocked * 20 > rays && blocked * 2 < rays,
            "{blocked} of {rays}"
        );
    }

    #[test]
    fn batches_equal_single_rays() {
        let mut rng = Rng(5);
        for (k, s) in [field(2), ties()].iter().enumerate() {
            let mut rays: Vec<Ray> = (0..1000)
                .map(|k| {
                    let eye = Vec3::new(0.5, 0.3, 14.0);
                    let d = Vec3::new(k as f32 % 32.0 - 16.0, (k / 32) as f32 - 16.0, -30.0);
                    Ray::new(eye, d + rng.v(-0.01, 0.01))
                })
                .collect();
            // Bad rays and degenerate directions in the batch: they hit nothing, and their
            // neighbours are still answered.
            rays[3].dir = Vec3::ZERO;
            rays[40].dir.x = f32::NAN;
            rays[41].origin.y = f32::INFINITY;
            rays[77].dir = Vec3::new(0.0, 0.0, -1.0);
            for (t_min, t_max) in [(0.0, f32::INFINITY), (2.0, 15.0), (0.0, 0.5)] {
                let mut hits = vec![None; rays.len() + 3];
                let mut blocked = vec![true; rays.len()];
                s.intersect_many(&rays, t_min, t_max, &mut hits);
                s.occluded_many(&rays, t_min, t_max, &mut blocked);
                for (i, r) in rays.iter().enumerate() {
                    let want = s.intersect(r, t_min, t_max);
                    // Exactly the single ray's answer, ties included (scene {k}).
                    assert_eq!(hits[i], want, "scene {k} ray {i}");
                    assert_eq!(blocked[i], s.occluded(r, t_min, t_max), "ray {i}");
                }
                assert!(hits[rays.len()..].iter().all(Option::is_none));
            }
            assert!(s.intersect(&rays[3], 0.0, f32::INFINITY).is_none());
        }
    }

    /// One bumpy mesh of 20,000 triangles as the only instance (the packet walk of a deep
    /// mesh tree without the top level), with shared edges and vertices that rays of a grid
    /// pass exactly through.
    fn one_mesh() -> Scene {
        let mesh = grid(100, |x, y| {
            let (x, y) = (x / 10.0 - 5.0, y / 10.0 - 5.0);
            Vec3::new(x, y, (x * 1.3).sin() * (y * 0.7).cos())
        });
        let desc = SceneDesc {
            materials: vec![Material::default()],
            meshes: vec![mesh],
            instances: vec![Instance {
                shape: Shape::Mesh(crate::scene::MeshId(0)),
                world_from_object: Affine3A::from_rotation_z(0.3),
                material: MaterialId(0),
                lights: LightSetId(0),
                sidedness: Sidedness::TwoSided,
            }],
            ..SceneDesc::default()
        };
        Scene::build(desc).expect("scene builds")
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn forms_packet(rays: &[Ray]) -> bool {
        let o: [Vec3; LANES] = std::array::from_fn(|l| rays[l].origin);
        let d: [Vec3; LANES] = std::array::from_fn(|l| rays[l].dir);
        crate::bvh_packet::BoxRay8::new(&o, &d, 0xff).is_some()
    }

    #[test]
    fn batch_packets_equal_single_rays() {
        assert!(
            !cfg!(target_arch = "x86_64") || crate::simd::wide_simd(),
            "the packet walk needs AVX, which this x86_64 CPU lacks: nothing would be tested"
        );
        let mut rng = Rng(77);
        let (mut packets, mut hit) = (0usize, 0usize);
        for (k, s) in [one_mesh(), field(3), ties()].iter().enumerate() {
            for e in 0..6 {
                // Camera rays of a 64×64 block, row by row (eight neighbours a packet), from
                // eyes around the scene; every third eye's rays run exactly along the grid.
                let eye = Vec3::new(rng.f(-3.0, 3.0), rng.f(-3.0, 3.0), rng.f(6.0, 14.0));
                let look = -eye + rng.v(-1.0, 1.0);
                let (right, up) = (Vec3::X * 0.02, Vec3::Y * 0.02);
                let rays: Vec<Ray> = (0..64 * 64)
                    .map(|i| {
                        let (x, y) = ((i % 64) as f32 - 32.0, (i / 64) as f32 - 32.0);
                        let d = look + right * x + up * y;
                        Ray::new(
                            eye,
                            if e % 3 == 0 {
                                d
                            } else {
                                d + rng.v(-1e-3, 1e-3)
                            },
                        )
                    })
                    .collect();
                #[cfg(target_arch = "x86_64")]
                for chunk in rays.chunks(LANES) {
                    // SAFETY: AVX checked above.
                    packets += unsafe { forms_packet(chunk) } as usize;
                }
                for (t_min, t_max) in [(0.0, f32::INFINITY), (5.0, 11.0)] {
                    let mut hits = vec![None; rays.len()];
                    s.intersect_many(&rays, t_min, t_max, &mut hits);
                    for (i, r) in rays.iter().enumerate() {
                        let want = s.intersect(r, t_min, t_max);
                        hit += want.is_some() as usize;
                        // Exactly the single ray's answer: t, instance, prim, u, v.
                        assert_eq!(hits[i], want, "scene {k} eye {e} ray {i}");
                    }
                }
            }
        }
        // Most batches were packets, and rays hit: the packet walk was what answered.
        assert!(
            packets > 8000 && hit > 40_000,
            "{packets} packets, {hit} hits"
        );
    }

    /// Every leaf child of `bvh`: its parent reference (node index · 8 + slot).
    fn leaf_refs(bvh: &Bvh8) -> Vec<u32> {
        let mut out = Vec::new();
        for (i, n) in bvh.nodes.iter().enumerate() {
            for (slot, &c) in n.child.as_flattened().iter().enumerate() {
                if c != NONE && c & crate::bvh4::LEAF != 0 {
                    out.push((i as u32) << 3 | slot as u32);
                }
            }
        }
        out
    }

    /// Whether `admits` says of every leaf of `bvh` exactly whether the full any-hit walk of
    /// `(o, d)` over `[t_min, t_max]` reaches it; the number of leaves it reaches.
    fn admits_matches_walk<const AVX: bool>(
        bvh: &Bvh8,
        leaves: &[u32],
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> usize {
        let ray = BoxRay4::new(o, d);
        let mut seen = std::collections::HashSet::new();
        bvh.traverse_any::<_, AVX, true>(&ray, t_min, t_max, |first, count, node| {
            assert!(
                seen.insert(bvh.leaf_ref(node, first, count)),
                "a leaf seen twice"
            );
            false
        });
        assert!(
            !seen.contains(&NONE),
            "a visited leaf not found under its node"
        );
        for &l in leaves {
            let admitted = bvh.admits::<AVX>(l, &ray, t_min, t_max);
            assert_eq!(
                admitted,
                seen.contains(&l),
                "leaf {l:#x}, ray {o} {d} [{t_min}, {t_max}]"
            );
        }
        seen.len()
    }

    #[test]
    fn a_leaf_box_test_decides_whether_the_walk_reaches_the_leaf() {
        // `WideBvh::admits` tests only a leaf's own box: the walk must reach exactly the
        // leaves it admits (boxes nest, the slab test is monotone in the planes), on a mesh
        // tree and on a top-level tree, for rays from inside and outside, axis-aligned ones
        // (infinite reciprocals) included, with both node tests.
        let mut rng = Rng(5);
        let (mesh_scene, top_scene) = (one_mesh(), field(3));
        let trees = [&mesh_scene.meshes[0].bvh, &top_scene.top];
        let mut reached = 0;
        for bvh in trees {
            let leaves = leaf_refs(bvh);
            assert!(leaves.len() > 20, "{} leaves", leaves.len());
            let (lo, hi) = (bvh.bounds.min, bvh.bounds.max);
            for k in 0..3000 {
                let o = lo + (hi - lo) * rng.v(-0.2, 1.2);
                // Mostly toward a point of the tree's box, so that rays meet leaves.
                let mut d = lo + (hi - lo) * rng.v(0.0, 1.0) - o;
                match k % 5 {
                    0 => d = Vec3::new(d.x, 0.0, 0.0),
                    1 => d = Vec3::new(0.0, d.y, d.z),
                    // Origins exactly on a corner plane of the tree's box.
                    2 => d = Vec3::new(0.0, d.y, 0.0) + Vec3::Z * (o.x - lo.x).signum(),
                    _ => {}
                }
                let (t_min, t_max) = match k % 3 {
                    0 => (0.0, f32::INFINITY),
                    1 => (1e-4, 1.0),
                    _ => (rng.f(0.0, 2.0), rng.f(2.0, 40.0)),
                };
                reached += admits_matches_walk::<false>(bvh, &leaves, o, d, t_min, t_max);
                #[cfg(target_arch = "x86_64")]
                if crate::simd::wide_simd() {
                    admits_matches_walk::<true>(bvh, &leaves, o, d, t_min, t_max);
                }
            }
        }
        assert!(reached > 5000, "only {reached} leaves reached");
    }

    /// [`Scene::occluded_cached`] over `[0, 1]`, with the AVX walk when `wide` and the CPU
    /// has AVX.
    fn cached_query(s: &Scene, wide: bool, r: &Ray, f: Filter, cache: &mut ShadowCache) -> bool {
        #[cfg(target_arch = "x86_64")]
        if wide && crate::simd::wide_simd() {
            return s.occluded_cached::<true>(r, 0.0, 1.0, f, cache);
        }
        let _ = wide;
        s.occluded_cached::<false>(r, 0.0, 1.0, f, cache)
    }

    #[test]
    fn cached_blockers_give_the_walks_answers() {
        // Shadow rays from the hits of camera rays, in row order, toward lights around the
        // scene: `occluded_many` (which tries the last blocker first) and the frames' cached
        // query with a filter must answer each exactly as the ray's own walk does, and the
        // cache must have answered many of them.
        let mut rng = Rng(31);
        let (mut blocked, mut shadow) = (0, 0);
        CACHE_HITS.with(|c| c.set(0));
        for (k, mut s) in [one_mesh(), field(3), ties()].into_iter().enumerate() {
            for wide in [true, false] {
                s.set_wide_simd(wide);
                for e in 0..4 {
                    let eye = Vec3::new(rng.f(-3.0, 3.0), rng.f(-3.0, 3.0), rng.f(6.0, 14.0));
                    let look = -eye + rng.v(-1.0, 1.0);
                    let light = rng.v(-10.0, 10.0) + Vec3::Z * 4.0;
                    let mut rays = Vec::new();
                    let mut filters = Vec::new();
                    for i in 0..48 * 48 {
                        let (x, y) = ((i % 48) as f32 - 24.0, (i / 48) as f32 - 24.0);
                        let r = Ray::new(eye, look + Vec3::new(x, y, 0.0) * 0.03);
                        if let Some(h) = s.intersect(&r, 0.0, f32::INFINITY) {
                            let p = r.at(h.t);
                            rays.push(Ray::new(p, light - p));
                            filters.push(if i % 2 == 0 {
                                Filter::ALL
                            } else {
                                Filter { skip: h.instance }
                            });
                        }
                    }
                    let mut many = vec![false; rays.len()];
                    s.occluded_many(&rays, 1e-4, 1.0, &mut many);
                    let mut cache = ShadowCache::default();
                    for (i, r) in rays.iter().enumerate() {
                        let want = s.occluded(r, 1e-4, 1.0);
                        assert_eq!(many[i], want, "scene {k} eye {e} ray {i}");
                        blocked += want as usize;
                        let f = filters[i];
                        let cached = cached_query(&s, wide, r, f, &mut cache);
                        assert_eq!(
                            cached,
                            s.occluded_from(r, 0.0, 1.0, f),
                            "scene {k} eye {e} ray {i}, filtered"
                        );
                    }
                    shadow += rays.len();
                }
            }
        }
        let hits = CACHE_HITS.with(|c| c.get());
        assert!(
            blocked > shadow / 10 && hits > blocked / 4,
            "{shadow} shadow rays, {blocked} blocked, {hits} from the cache"
        );
    }

    #[test]
    fn only_closed_convex_solids_are_skipped_by_rays_leaving_them() {
        // A ray leaving the top of each shape upward may skip it only when the shape is a
        // closed convex solid: an open cone or cylinder can be met again from outside
        // (through its open end), a mesh is not known to be convex.
        let cone = |parts| {
            Shape::Cone(Cone {
                bottom_radius: 1.0,
                height: 2.0,
                parts,
            })
        };
        let cyl = |parts| {
            Shape::Cylinder(Cylinder {
                radius: 1.0,
                height: 2.0,
                parts,
            })
        };
        let all = Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM;
        for (shape, convex) in [
            (Shape::Sphere { radius: 1.0 }, true),
            (Shape::Cuboid { half: Vec3::ONE }, true),
            (cone(Cone::SIDES | Cone::BOTTOM), true),
            (cone(Cone::SIDES), false),
            (cyl(all), true),
            (cyl(Cylinder::SIDES | Cylinder::TOP), false),
        ] {
            let s = single(
                shape,
                Affine3A::from_scale(Vec3::new(2.0, 1.0, 0.5)),
                Sidedness::AsIs,
            );
            let ray = Ray::new(Vec3::new(0.05, 5.0, 0.02), Vec3::NEG_Y);
            let hit = s
                .intersect(&ray, 0.0, f32::INFINITY)
                .expect("hit from above");
            let it = s.interaction(&ray, &hit);
            let out = s.leaves_convex(&it, Vec3::Y);
            assert_eq!(out != Filter::ALL, convex, "{shape:?}");
            // Going back in never skips.
            assert_eq!(s.leaves_convex(&it, Vec3::NEG_Y), Filter::ALL);
            if convex {
                assert!(s
                    .intersect_from(&it.spawn(Vec3::Y), 0.0, f32::INFINITY, out)
                    .is_none());
                assert!(!s.occluded_from(&it.spawn(Vec3::Y), 0.0, f32::INFINITY, out));
            }
        }
    }

    #[test]
    fn only_similarities_and_axis_scales_get_a_fast_form() {
        let shear =
            Affine3A::from_mat3(Mat3::from_cols(Vec3::X, Vec3::new(0.3, 1.0, 0.0), Vec3::Z));
        let squash = Affine3A::from_scale(Vec3::new(1.0, 2.0, 1.0));
        let turn = Affine3A::from_rotation_y(0.5);
        let mirror = Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        let sphere = Shape::Sphere { radius: 1.0 };
        let cube = Shape::Cuboid { half: Vec3::ONE };
        let form = |shape, m| single(shape, m, Sidedness::AsIs).placed[0].fast;
        assert_eq!(form(sphere, shear), Fast::General);
        assert_eq!(form(sphere, squash), Fast::General);
        assert!(matches!(form(sphere, turn), Fast::Sphere { .. }));
        assert!(matches!(form(sphere, mirror), Fast::Sphere { .. }));
        assert_eq!(form(cube, shear), Fast::General);
        assert_eq!(form(cube, turn), Fast::General);
        // A mirrored box would swap its faces' part numbers: left to the general path.
        assert_eq!(form(cube, mirror), Fast::General);
        assert!(matches!(form(cube, squash), Fast::Cuboid { .. }));
    }
}
