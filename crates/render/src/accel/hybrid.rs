//! Batches of rays traced eight at a time through both BVH levels (`bvh::packet`): one packet
//! walk of the top level, and of each mesh instance's tree in its object space, with each ray
//! of the packet in its own AVX lane, and per-ray walks where the rays part ways.
//!
//! Every lane computes what its single ray computes, operation for operation: the instance
//! transform (`Affine3A` on the lane's ray), the slab constants (`BoxRay4::new`), the node tests
//! (`bvh::packet` tests each lane exactly as `WideBvh::test_children` would), and the triangle
//! test (`triangle::intersect4`), offering hits to the lane's own [`Best`], whose
//! `(t, instance, prim)` order settles exact ties whatever the visiting order. A lane enters a
//! child only where its own node test admits it at its current closest hit, as its single walk
//! does. Analytic instances and rays the packet test declines (mixed direction signs, a zero
//! direction component) are traced one by one.

use glam::Vec3;

use super::MeshAccel;
use super::{
    lazy_tri_ray, mesh_closest, mesh_closest_from, offer_packet, Best, Filter, Kind, Placed, Scene,
};
use crate::bvh::packet::{each, BoxRay8, LANES};
use crate::bvh::wide::BoxRay4;
use crate::geometry::triangle::TriRay4;
use crate::ray::Ray;
use crate::simd::avx::{object_lanes, F8};

/// Lanes back to one vector a lane (for the lanes' own walks and leaf tests). A function, not
/// a closure: one left out of line would be compiled without AVX.
#[inline(always)]
fn per_lane(v: &[F8; 3]) -> [Vec3; LANES] {
    let [x, y, z] = [v[0].to_array(), v[1].to_array(), v[2].to_array()];
    let mut out = [Vec3::ZERO; LANES];
    for l in 0..LANES {
        out[l] = Vec3::new(x[l], y[l], z[l]);
    }
    out
}

/// A packet child reached by this many lanes or fewer is left to those rays' own walks.
const ALONE: u32 = 1;

impl Scene {
    /// The closest hits over `(t_min, best[l].t)` of the lanes `lanes` of `rays`, into
    /// `best`: each lane's answer is [`Scene::intersect_no_uv_inline`]'s for its ray.
    ///
    /// Only call this from a function compiled with `#[target_feature(enable = "avx")]`
    /// after checking the CPU, with valid rays in `lanes`.
    #[inline(always)]
    pub(super) fn intersect_packet8(
        &self,
        rays: &[Ray; LANES],
        lanes: u32,
        t_min: f32,
        best: &mut [Best; LANES],
    ) {
        // The rays in lanes once, for the top level's packet and every instance's.
        let world = F8::transpose_rays(rays);
        if let [only] = self.placed.as_slice() {
            self.placed_packet(only, rays, &world, lanes, t_min, best);
            return;
        }
        let Some(packet) = BoxRay8::from_lanes(world.0, world.1, lanes) else {
            for l in each(lanes) {
                self.top_from(crate::bvh::wide::ROOT, &rays[l], t_min, &mut best[l]);
            }
            return;
        };
        let mut t_max: [f32; LANES] = std::array::from_fn(|l| best[l].t);
        self.top.traverse_packet(
            &packet,
            t_min,
            &mut t_max,
            lanes,
            ALONE,
            best,
            #[inline(always)]
            |best, first, count, lanes, t_max| {
                for p in self.placed.get(first..first + count).unwrap_or_default() {
                    self.placed_packet(p, rays, &world, lanes, t_min, best);
                }
                *t_max = std::array::from_fn(|l| best[l].t);
                0
            },
            #[inline(always)]
            |best, l, start, t_max| {
                self.top_from(start, &rays[l], t_min, &mut best[l]);
                *t_max = best[l].t;
                false
            },
        );
    }

    /// One ray's walk of the top level below `start`, as `intersect_with` walks it. A copy of
    /// that walk on purpose: one function shared by both (`ROOT` for `intersect_with`) made
    /// the batch function's code 2–3 % slower on camera batches (callgrind and paired timing).
    #[inline(always)]
    fn top_from(&self, start: u32, ray: &Ray, t_min: f32, best: &mut Best) {
        let mut tm = best.t;
        self.top.traverse_from::<_, true>(
            start,
            &BoxRay4::new(ray.origin, ray.dir),
            t_min,
            &mut tm,
            #[inline(always)]
            |first, count, tm| {
                for p in self.placed.get(first..first + count).unwrap_or_default() {
                    self.intersect_placed::<true>(p, ray, t_min, Filter::ALL, best);
                }
                *tm = best.t;
                false
            },
        );
    }

    /// One instance for the lanes `lanes` of `rays` (`world`: the same rays in lanes): a mesh
    /// by a packet walk of its tree, anything else (and a mesh whose object-space rays make
    /// no packet) ray by ray.
    #[inline(always)]
    fn placed_packet(
        &self,
        p: &Placed,
        rays: &[Ray; LANES],
        world: &([F8; 3], [F8; 3]),
        lanes: u32,
        t_min: f32,
        best: &mut [Best; LANES],
    ) {
        let mesh = match (p.kind, p.fast) {
            (Kind::Mesh(m), super::Fast::General) => self.meshes.get(m as usize),
            _ => None,
        };
        let Some(mesh) = mesh else {
            for l in each(lanes) {
                self.intersect_placed::<true>(p, &rays[l], t_min, Filter::ALL, &mut best[l]);
            }
            return;
        };
        // The object-space rays exactly as `intersect_placed` computes them, made in lanes
        // (the packet's constants) and kept per lane for the single walks and leaf tests.
        let (o8, d8) = object_lanes(&p.object_from_world, &world.0, &world.1);
        let (o, d) = (per_lane(&o8), per_lane(&d8));
        let Some(packet) = BoxRay8::from_lanes(o8, d8, lanes) else {
            for l in each(lanes) {
                mesh_closest::<true>(mesh, o[l], d[l], t_min, p, &mut best[l]);
            }
            return;
        };
        let mut ctx = MeshLanes {
            best,
            tri: [None; LANES],
        };
        let mut t_max: [f32; LANES] = std::array::from_fn(|l| ctx.best[l].t);
        mesh.bvh.traverse_packet(
            &packet,
            t_min,
            &mut t_max,
            lanes,
            ALONE,
            &mut ctx,
            #[inline(always)]
            |ctx, first, count, reached, t_max| {
                leaf_lanes(mesh, p, first, count, reached, t_min, &o, &d, ctx);
                // t_max[l] is best[l].t in every lane throughout: copy all, no lane loop.
                *t_max = std::array::from_fn(|l| ctx.best[l].t);
                0
            },
            #[inline(always)]
            |ctx, l, start, t_max| {
                mesh_closest_from::<true>(
                    mesh,
                    start,
                    &BoxRay4::new(o[l], d[l]),
                    &mut ctx.tri[l],
                    o[l],
                    d[l],
                    t_min,
                    p,
                    &mut ctx.best[l],
                );
                *t_max = ctx.best[l].t;
                false
            },
        );
    }
}

/// What a mesh's packet walk keeps per lane: the closest hits and the triangle test setups
/// (made at a lane's first leaf).
struct MeshLanes<'a> {
    best: &'a mut [Best; LANES],
    tri: [Option<TriRay4>; LANES],
}

/// A leaf's triangles for the lanes `reached`, each lane by its own four-triangle test, as
/// its single walk runs it. (An eight-lane test, one triangle against all lanes, cost more
/// here: on the samples' camera rays few lanes share a leaf of small triangles.)
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn leaf_lanes(
    mesh: &MeshAccel,
    p: &Placed,
    first: usize,
    count: usize,
    reached: u32,
    t_min: f32,
    o: &[Vec3; LANES],
    d: &[Vec3; LANES],
    ctx: &mut MeshLanes,
) {
    let packets = mesh.packets.get(first..first + count).unwrap_or_default();
    for l in each(reached) {
        let tr = lazy_tri_ray(&mut ctx.tri[l], o[l], d[l]);
        for pk in packets {
            offer_packet(tr, pk, t_min, p, &mut ctx.best[l]);
        }
    }
}
