//! Bundles of rays: a block of pixels' samples gathered once against both levels of the
//! scene (`Scene::prepare_beam`), then answered ray by ray or packet by packet from the
//! gathered candidates.

use super::mesh::offer_packet;
use super::{valid, Best, Filter, Kind, Scene};
use crate::bvh::wide::{BeamLeaf, BeamRay};
use crate::geometry::triangle::TriRay4;
use crate::ray::{Hit, Ray};

impl Scene {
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
        let Some(bundle) = world_bundle::<AVX>(&beam.rays) else {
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
            let Some(b) = object_bundle::<AVX>(&beam.rays, &p.object_from_world, &mut beam.object)
            else {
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
    pub(super) fn walk_beam<const AVX: bool, const ANY: bool>(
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
}

/// A bundle of rays (a block of pixels' samples) and what they can reach, for
/// [`Scene::prepare_beam`] and [`Scene::intersect_beam`]. Reused from block to block so that
/// no query allocates. Rays are taken by index, so a query cannot name a ray the lists were
/// not gathered for.
#[derive(Debug, Default)]
pub(crate) struct Beam {
    pub(super) rays: Vec<Ray>,
    /// The instances the rays can reach, sorted by a lower bound of the entry distance.
    pub(super) cands: Vec<Cand>,
    /// Per mesh candidate, the mesh leaves the rays can reach (lower bound, packets), each
    /// candidate's run sorted by the bound.
    pub(super) mesh_leaves: Vec<BeamLeaf>,
    /// Scratch: top-level leaves, and the rays in one instance's object space.
    pub(super) scratch: Vec<BeamLeaf>,
    pub(super) object: Vec<Ray>,
    /// Whether `cands` was gathered for `rays`.
    pub(super) used: bool,
    /// The largest t_max any query of the rays will use (`None`: unbounded).
    pub(super) t_far: Option<f32>,
}

/// An instance a bundle can reach.
#[derive(Clone, Copy, Debug)]
pub(super) struct Cand {
    pub(super) near: f32,
    /// Index into `Scene::placed`.
    pub(super) placed: u32,
    /// Range of `Beam::mesh_leaves` ([`NO_LEAVES`]: walk the instance per ray).
    pub(super) leaves: (u32, u32),
}

/// An empty range: no gathered leaves.
pub(super) const NO_LEAVES: (u32, u32) = (u32::MAX, u32::MAX);

/// The bundle of a beam's world rays, or `None` when it is empty, when some ray is not
/// valid for the traversal, or when no axis constrains it.
#[inline(always)]
fn world_bundle<const AVX: bool>(rays: &[Ray]) -> Option<BeamRay> {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        return BeamRay::of_valid_avx(rays).ok().flatten();
    }
    if rays.is_empty() || !rays.iter().all(valid) {
        return None;
    }
    BeamRay::new(rays)
}

/// The bundle of a beam's (valid) rays in an instance's object space, `m` its
/// `object_from_world`: the object-space rays exactly as `intersect_placed` computes them,
/// in AVX lanes where every one is finite, else in `scratch`.
#[inline(always)]
fn object_bundle<const AVX: bool>(
    rays: &[Ray],
    m: &glam::Affine3A,
    scratch: &mut Vec<Ray>,
) -> Option<BeamRay> {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        if let Ok(b) = BeamRay::of_mapped_avx(rays, m) {
            return b;
        }
    }
    scratch.clear();
    scratch.extend(
        rays.iter()
            .map(|r| Ray::new(m.transform_point3(r.origin), m.transform_vector3(r.dir))),
    );
    BeamRay::new(scratch)
}

/// Stable insertion sort by a key: the lists are a few dozen entries, often nearly sorted.
pub(super) fn sort_by_near<T: Copy>(v: &mut [T], key: impl Fn(&T) -> f32) {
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

    /// The ray list, to append rays to (as [`Beam::push`] adds one; the beam is unused until
    /// [`Scene::prepare_beam`]). No closure to hand rays through: one left out of line in
    /// the AVX frame loop would be compiled without AVX.
    #[inline(always)]
    pub fn rays_to_add(&mut self) -> &mut Vec<Ray> {
        self.used = false;
        &mut self.rays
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
