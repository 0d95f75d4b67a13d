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

use glam::{Affine3A, Mat3A, Vec3, Vec3A};
use rayon::prelude::*;

use crate::bvh::wide::{leaf_items, BoxRay4, Bvh8, WideNode, NONE};
use crate::bvh::{Aabb, BuildParams, Bvh};
use crate::geometry::shapes::Analytic;
use crate::geometry::triangle::{Tri4, TriRay4};
use crate::ray::{Hit, Interaction, Ray};
use crate::scene::{Cone, Cylinder, Mesh, SceneDesc, Shape, Sidedness};
use crate::shading::texture;

// A child module, so that the packet kernels see the scene's private layout.
#[cfg(target_arch = "x86_64")]
mod hybrid;
mod packet;
pub(crate) use packet::{Query, LANES};

mod beam;
mod interaction;
pub(crate) use interaction::{WorldForm, WorldShape};
mod mesh;
#[cfg(test)]
mod tests;

pub(crate) use beam::Beam;
use mesh::{
    build_mesh, lazy_tri_ray, mesh_any, mesh_closest, mesh_closest_from, offer_packet,
    packet_blocks,
};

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

    /// Every instance but `instance` ([`Scene::leaves_convex`]'s answer for a ray leaving
    /// a convex instance outward).
    pub(crate) fn all_but(instance: u32) -> Filter {
        Filter { skip: instance }
    }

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
            Some(p) if p.convex && dir.dot(it.n_geom) > 0.0 => Filter::all_but(it.instance),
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

/// Rays the traversal can handle: finite origin, finite non-zero direction. In three
/// vector operations: `x·0` is 0 exactly when `x` is finite (NaN for ±∞ and NaN), so the sum
/// of both vectors times 0 is all zeros only when all six components are finite.
#[inline(always)]
fn valid(ray: &Ray) -> bool {
    let (o, d) = (Vec3A::from(ray.origin), Vec3A::from(ray.dir));
    (o * 0.0 + d * 0.0).cmpeq(Vec3A::ZERO).all() && d.cmpne(Vec3A::ZERO).any()
}
