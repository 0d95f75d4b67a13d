//! Ray packets: the rays of a bundle ([`Beam`]) traced eight at a time, SIMD across rays.
//!
//! A beam has already gathered, with interval bounds over all its rays (the frustum test),
//! every instance and every mesh leaf any of them can reach, nearest bound first. A packet of
//! eight of those rays then walks that list once: for each candidate the lanes still
//! interested (the candidate's bound not past their closest hit, their filter admitting it)
//! are tested together — a mesh leaf's box by an eight-lane slab test, its triangles by an
//! eight-lane watertight test, a world-space sphere by an eight-lane rejection test — and only
//! what the lanes need one by one (the double-precision sphere test, edge hits, other shapes)
//! is done per lane. A beam that gathered nothing (rays too divergent: more leaves than the
//! caps, no common direction sign) falls back to single rays, as do CPUs without AVX.
//!
//! Every lane computes exactly the IEEE operations, in the same order, of the single-ray path
//! it stands for (the slab test of `WideBvh::traverse`, `triangle::intersect`, the sphere
//! rejection of `intersect_fast`; AVX adds no fused multiply-add), and offers its hits to its
//! own [`Best`], whose `(t, instance, prim)` order decides exact ties whatever the visiting
//! order. A lane may test more than its single ray would (a leaf its traversal culled higher
//! up), never less, so answers are bit for bit those of single rays.

use super::{Beam, Best, Filter, Scene};
use crate::ray::Hit;

/// Rays in a packet: one 256-bit register of f32 lanes.
pub(crate) const LANES: usize = 8;

/// The queries of one packet: rays `first..first + n` of a beam (`n ≤ LANES`), each with its
/// own open range `(t_min, t_max)` and the instances it may test.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Query {
    pub first: usize,
    pub n: usize,
    pub t_min: [f32; LANES],
    pub t_max: [f32; LANES],
    pub filter: [Filter; LANES],
}

impl Query {
    /// Rays `first..first + n` (at most [`LANES`] of them) over `(t_min, t_max)`, testing
    /// every instance.
    pub fn uniform(first: usize, n: usize, t_min: f32, t_max: f32) -> Query {
        Query {
            first,
            n: n.min(LANES),
            t_min: [t_min; LANES],
            t_max: [t_max; LANES],
            filter: [Filter::ALL; LANES],
        }
    }
}

impl Scene {
    /// The closest hits of a packet's rays ([`Scene::intersect_beam`] for each, with the
    /// query's ranges and filters), into `out[..q.n]`; with `UV` analytic shapes get their
    /// surface coordinates as [`Scene::intersect`] gives them.
    ///
    /// With `AVX`, as for [`Scene::intersect_no_uv_inline`].
    #[inline(always)]
    pub(crate) fn intersect_packet<const AVX: bool, const UV: bool>(
        &self,
        beam: &Beam,
        q: &Query,
        out: &mut [Option<Hit>],
    ) {
        let mut best = [Best::new(0.0); LANES];
        let done = self.packet::<AVX, false>(beam, q, &mut best);
        for (l, (slot, b)) in out.iter_mut().zip(&best).enumerate().take(q.n) {
            *slot = if done & (1 << l) != 0 {
                let ray = beam.rays.get(q.first + l);
                match (b.found, ray) {
                    (true, Some(ray)) => Some(self.finish::<UV>(ray, b)),
                    _ => None,
                }
            } else {
                let hit = self.intersect_beam::<AVX>(
                    beam,
                    q.first + l,
                    q.t_min[l],
                    q.t_max[l],
                    q.filter[l],
                );
                match (UV, hit, beam.rays.get(q.first + l)) {
                    (true, Some(h), Some(ray)) => Some(self.finish::<true>(ray, &Best::of(&h))),
                    _ => hit,
                }
            };
        }
    }

    /// Whether anything is hit by each of a packet's rays within its range
    /// ([`Scene::occluded_beam`] for each), into `out[..q.n]`: a lane stops at its first hit.
    ///
    /// With `AVX`, as for [`Scene::intersect_no_uv_inline`].
    #[inline(always)]
    pub(crate) fn occluded_packet<const AVX: bool>(
        &self,
        beam: &Beam,
        q: &Query,
        out: &mut [bool],
    ) {
        let mut best = [Best::new(0.0); LANES];
        let done = self.packet::<AVX, true>(beam, q, &mut best);
        for (l, (slot, b)) in out.iter_mut().zip(&best).enumerate().take(q.n) {
            *slot = if done & (1 << l) != 0 {
                b.found
            } else {
                self.occluded_beam::<AVX>(beam, q.first + l, q.t_min[l], q.t_max[l], q.filter[l])
            };
        }
    }

    /// Traces the lanes that a packet can answer and returns them as a bit mask (lane `l`'s
    /// answer is then in `best[l]`); the caller answers the others one by one. Only an
    /// AVX-compiled caller on a prepared beam gets packets, and only for lanes whose range
    /// starts at or after 0 (the beam was gathered for those) and whose ray is in the beam.
    #[inline(always)]
    pub(super) fn packet<const AVX: bool, const ANY: bool>(
        &self,
        beam: &Beam,
        q: &Query,
        best: &mut [Best; LANES],
    ) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if AVX && beam.used {
            let mut lanes = 0u32;
            for (l, b) in best.iter_mut().enumerate().take(q.n) {
                *b = Best::new(q.t_max[l]);
                // t_min ≥ 0 (not NaN) and a ray the beam holds; t_max within what the beam
                // was gathered for.
                let far = beam.t_far.unwrap_or(f32::INFINITY);
                if q.t_min[l] >= 0.0 && q.t_max[l] <= far && q.first + l < beam.rays.len() {
                    lanes |= 1 << l;
                }
            }
            if lanes != 0 {
                avx::walk::<ANY>(self, beam, q, lanes, best);
            }
            return lanes;
        }
        let _ = (beam, q, best);
        0
    }
}

impl Scene {
    /// The closest hits (no surface coordinates) of every ray of `beam` over
    /// `(t_min, t_max)`, testing every instance, packet by packet: `out[i]` is
    /// [`Scene::intersect_beam`]'s answer for ray `i`.
    ///
    /// With `AVX`, as for [`Scene::intersect_no_uv_inline`].
    #[inline(always)]
    pub(crate) fn intersect_beam_all<const AVX: bool>(
        &self,
        beam: &Beam,
        t_min: f32,
        t_max: f32,
        out: &mut Vec<Option<Hit>>,
    ) {
        let n = beam.rays.len();
        out.clear();
        out.resize(n, None);
        for (k, o) in out.chunks_mut(LANES).enumerate() {
            let q = Query::uniform(k * LANES, o.len(), t_min, t_max);
            self.intersect_packet::<AVX, false>(beam, &q, o);
        }
    }
}

impl Best {
    /// The record of a hit already found (to add surface coordinates with `finish`).
    fn of(h: &Hit) -> Best {
        Best {
            t: h.t,
            instance: h.instance,
            prim: h.prim,
            u: h.u,
            v: h.v,
            found: true,
        }
    }
}

/// The AVX packet kernels.
#[cfg(target_arch = "x86_64")]
pub(super) mod avx {
    use glam::Vec3;

    use super::{Query, LANES};
    use crate::accel::{Beam, Best, Fast, Filter, Kind, MeshAccel, Placed, Scene};
    use crate::bvh::packet::each;
    use crate::bvh::wide::BeamLeaf;
    use crate::geometry::shapes::{self, Analytic, LaneRays};
    use crate::geometry::triangle::{self, Tri4, TriRay};
    use crate::ray::Ray;
    use crate::simd::avx::{object_lanes, F8, M8};

    /// The walk of `Scene::walk_beam` for the lanes `lanes` of a packet at once.
    #[inline(always)]
    pub(super) fn walk<const ANY: bool>(
        s: &Scene,
        beam: &Beam,
        q: &Query,
        lanes: u32,
        best: &mut [Best; LANES],
    ) {
        let world = WorldRays::new(&beam.rays, q.first);
        // Each lane's closest hit so far (−∞ for lanes not traced: no bound is below it).
        let mut tmax = [f32::NEG_INFINITY; LANES];
        for l in each(lanes) {
            tmax[l] = best[l].t;
        }
        let filtered = q.filter.iter().any(|f| *f != Filter::ALL);
        // ANY: lanes that found a hit are finished.
        let mut live = lanes;
        // Each candidate's test reports the lanes whose closest hit it changed: only their
        // bound and liveness need updating (a pass over every tested lane was a visible
        // share of the shadow bundles).
        for c in &beam.cands {
            // The lanes whose closest hit is not before the candidate's bound (ordered: as
            // the scalar walk's `c.near > best.t` test, negated).
            let mut want = F8::splat(c.near).le_bits(F8::from_array(&tmax)) & live;
            // The candidates are sorted by their bound: no later one interests any lane.
            if want == 0 {
                break;
            }
            let Some(p) = s.placed.get(c.placed as usize) else {
                continue;
            };
            if filtered {
                let mut rejected = 0u32;
                for (l, f) in q.filter.iter().enumerate() {
                    rejected |= u32::from(f.rejects(p)) << l;
                }
                want &= !rejected;
                if want == 0 {
                    continue;
                }
            }
            let changed = match (
                p.kind,
                beam.mesh_leaves
                    .get(c.leaves.0 as usize..c.leaves.1 as usize),
            ) {
                (Kind::Mesh(m), Some(leaves)) => match s.meshes.get(m as usize) {
                    Some(mesh) => mesh_lanes::<ANY>(mesh, p, leaves, &world, q, want, best),
                    None => 0,
                },
                _ => match p.fast {
                    Fast::Sphere { centre, radius } => {
                        sphere_lanes(p, centre, radius, &world, q, &tmax, want, best)
                    }
                    Fast::Cuboid { centre, half } => {
                        let rays = world.lanes(centre, q, &tmax, want);
                        let (hit, t, face) = shapes::cuboid_lanes(&rays, half, p.cull_back);
                        offer_lanes(p, hit, &t, &face, best)
                    }
                    // Turned, scaled or sheared boxes and spheres: the lanes' rays in object
                    // space, then the shape's lane test (its scalar test lane by lane).
                    Fast::General => match p.kind {
                        Kind::Analytic(Analytic::Cuboid { half }) => {
                            let rays = world.object(p, q, &tmax, want);
                            let (hit, t, face) = shapes::cuboid_lanes(&rays, half, p.cull_back);
                            offer_lanes(p, hit, &t, &face, best)
                        }
                        Kind::Analytic(Analytic::Sphere { radius }) => {
                            let rays = world.object(p, q, &tmax, want);
                            let (hit, t) = shapes::sphere_lanes(&rays, radius, p.cull_back);
                            offer_lanes(p, hit, &t, &[0; LANES], best)
                        }
                        _ => lane_by_lane(s, p, beam, q, want, best),
                    },
                },
            };
            for l in each(changed) {
                tmax[l] = best[l].t;
            }
            if ANY {
                live &= !changed;
            }
            if ANY && live == 0 {
                return;
            }
        }
    }

    /// Instance `p` tested for the lanes `want` one ray at a time (`intersect_placed`): the
    /// lanes whose closest hit it changed.
    #[inline(always)]
    fn lane_by_lane(
        s: &Scene,
        p: &Placed,
        beam: &Beam,
        q: &Query,
        want: u32,
        best: &mut [Best; LANES],
    ) -> u32 {
        let mut changed = 0u32;
        for l in each(want) {
            let Some(ray) = beam.rays.get(q.first + l) else {
                continue;
            };
            let before = (best[l].t, best[l].instance, best[l].prim);
            s.intersect_placed::<true>(p, ray, q.t_min[l], q.filter[l], &mut best[l]);
            let after = (best[l].t, best[l].instance, best[l].prim);
            changed |= u32::from(after != before) << l;
        }
        changed
    }

    /// A packet's world-space rays, one register per coordinate.
    struct WorldRays {
        o: [F8; 3],
        d: [F8; 3],
    }

    impl WorldRays {
        /// The lanes `lanes` for a shape's lane test ([`LaneRays`]): origins relative to
        /// `centre` (`ray.origin − centre` in f32, as `intersect_fast`), the queries' `t_min`
        /// and the lanes' closest hits so far `t_max`.
        #[inline(always)]
        fn lanes<'a>(
            &self,
            centre: Vec3,
            q: &'a Query,
            t_max: &'a [f32; LANES],
            lanes: u32,
        ) -> LaneRays<'a> {
            LaneRays {
                o: [
                    self.o[0].sub(F8::splat(centre.x)),
                    self.o[1].sub(F8::splat(centre.y)),
                    self.o[2].sub(F8::splat(centre.z)),
                ],
                d: self.d,
                t_min: &q.t_min,
                t_max,
                lanes,
            }
        }

        /// The lanes `lanes` in instance `p`'s object space, as `intersect_placed` carries
        /// one ray there ([`object_lanes`]), for a shape's lane test.
        #[inline(always)]
        fn object<'a>(
            &self,
            p: &Placed,
            q: &'a Query,
            t_max: &'a [f32; LANES],
            lanes: u32,
        ) -> LaneRays<'a> {
            let (o, d) = object_lanes(&p.object_from_world, &self.o, &self.d);
            LaneRays {
                o,
                d,
                t_min: &q.t_min,
                t_max,
                lanes,
            }
        }

        /// The rays `first..first + LANES` of `all`, straight from the beam where it has
        /// them all; lanes past its end get a dummy ray (origin 0, direction +z), which no
        /// query of the packet uses.
        #[inline(always)]
        fn new(all: &[Ray], first: usize) -> WorldRays {
            let (o, d) = match all
                .get(first..first + LANES)
                .and_then(|r| <&[Ray; LANES]>::try_from(r).ok())
            {
                Some(eight) => F8::transpose_rays(eight),
                None => {
                    // A short packet: its rays padded (a plain loop: no closure in AVX code).
                    let mut padded = [Ray::new(Vec3::ZERO, Vec3::Z); LANES];
                    for (slot, r) in padded.iter_mut().zip(all.get(first..).unwrap_or_default()) {
                        *slot = *r;
                    }
                    F8::transpose_rays(&padded)
                }
            };
            WorldRays { o, d }
        }
    }

    /// A world-space sphere for the lanes `want`, whose closest hits so far are `tmax`:
    /// `intersect_fast`'s f32 rejection on eight lanes (the same operations in the same
    /// order), then the double-precision test for the lanes it did not reject, on four lanes
    /// a vector ([`crate::geometry::shapes::sphere_lanes`]). Returns the lanes whose closest hit it
    /// changed.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn sphere_lanes(
        p: &Placed,
        centre: Vec3,
        radius: f32,
        world: &WorldRays,
        q: &Query,
        tmax: &[f32; LANES],
        want: u32,
        best: &mut [Best; LANES],
    ) -> u32 {
        let mut rays = world.lanes(centre, q, tmax, want);
        let [ox, oy, oz] = rays.o;
        let [dx, dy, dz] = world.d;
        // a = d·d; g = a·o − (o·d)·d; bound = a·(r(1 + 1e-4) + 1e-5·Σ|o|), as glam's Vec3
        // evaluates them (dot products and sums left to right).
        let a = dx.mul(dx).add(dy.mul(dy)).add(dz.mul(dz));
        let od = ox.mul(dx).add(oy.mul(dy)).add(oz.mul(dz));
        let gx = a.mul(ox).sub(od.mul(dx));
        let gy = a.mul(oy).sub(od.mul(dy));
        let gz = a.mul(oz).sub(od.mul(dz));
        let g2 = gx.mul(gx).add(gy.mul(gy)).add(gz.mul(gz));
        let sum = ox.abs().add(oy.abs()).add(oz.abs());
        let bound = a.mul(F8::splat(radius * (1.0 + 1e-4)).add(F8::splat(1e-5).mul(sum)));
        rays.lanes &= !g2.gt(bound.mul(bound)).bits();
        if rays.lanes == 0 {
            return 0;
        }
        let (hit, t) = shapes::sphere_lanes(&rays, radius, p.cull_back);
        offer_lanes(p, hit, &t, &[0; LANES], best)
    }

    /// Offers lane `l`'s hit `(t[l], part[l])` on instance `p` to `best[l]` for the lanes
    /// `hit`; returns the lanes whose closest hit changed.
    #[inline(always)]
    fn offer_lanes(
        p: &Placed,
        hit: u32,
        t: &[f32; LANES],
        part: &[u32; LANES],
        best: &mut [Best; LANES],
    ) -> u32 {
        let mut changed = 0u32;
        for l in each(hit) {
            changed |= u32::from(best[l].offer(t[l], p.index, part[l], 0.0, 0.0)) << l;
        }
        changed
    }

    /// The lanes' rays in one mesh instance's object space, prepared for the watertight test
    /// exactly as `TriRay::new` prepares a single ray: the same operations lane by lane.
    struct MeshRays {
        /// The object-space origins and directions (`intersect_placed`'s transform), from
        /// which a lane's `TriRay` is made where a test falls back to the scalar one.
        o: [F8; 3],
        d: [F8; 3],
        /// Per lane: the watertight test's permuted origin and shear.
        po: [F8; 3],
        sh: [F8; 3],
        /// Per permuted axis, the lanes whose source axis is y, and z (blend masks).
        is_y: [M8; 3],
        is_z: [M8; 3],
        /// Every lane of `want` uses the same permutation, `k`.
        uniform: Option<[usize; 3]>,
    }

    impl MeshRays {
        /// In registers throughout: per-lane scalar setups stored into arrays and read back
        /// as vectors stalled on store forwarding (5.7 % of a teapot.iv frame's samples).
        #[inline(always)]
        fn new(p: &Placed, world: &WorldRays, want: u32) -> MeshRays {
            // The vector work in inlined functions, not closures, and arrays built by hand:
            // a closure left out of line would be compiled without AVX (ARCHITECTURE.md, the
            // AVX frame loop).
            let (o, d) = object_lanes(&p.object_from_world, &world.o, &world.d);
            // `TriRay::new`: kz the dominant axis (x on ties with y or z, then y), kx and ky
            // the next ones cyclically, swapped where d[kz] < 0.
            let a = [d[0].abs(), d[1].abs(), d[2].abs()];
            let kz_x = a[1].le(a[0]).and(a[2].le(a[0]));
            let kz_y = a[2].le(a[1]).and_not(kz_x);
            let kz_z = kz_y.or(kz_x).not();
            let dkz = d[0].select(d[1], kz_y).select(d[2], kz_z);
            let neg = dkz.lt(F8::splat(0.0));
            let pos = neg.not();
            // k[0] = kx and k[1] = ky are 1 (y) or 2 (z) in these lanes.
            let is_y = [
                kz_x.and(pos).or(kz_z.and(neg)),
                kz_z.and(pos).or(kz_x.and(neg)),
                kz_y,
            ];
            let is_z = [
                kz_y.and(pos).or(kz_x.and(neg)),
                kz_x.and(pos).or(kz_y.and(neg)),
                kz_z,
            ];
            #[inline(always)]
            fn pick(v: &[F8; 3], is_y: M8, is_z: M8) -> F8 {
                v[0].select(v[1], is_y).select(v[2], is_z)
            }
            let sz = F8::splat(1.0).div(dkz);
            // The permutation every lane of `want` shares, if they do: the first lane's.
            let (bx, by, bn) = (kz_x.bits() & want, kz_y.bits() & want, neg.bits() & want);
            let shared = |b: u32| b == 0 || b == want;
            let uniform = if want != 0 && shared(bx) && shared(by) && shared(bn) {
                const NEXT: [usize; 3] = [1, 2, 0];
                let kz = if bx != 0 {
                    0
                } else if by != 0 {
                    1
                } else {
                    2
                };
                let (kx, ky) = (NEXT[kz], NEXT[NEXT[kz]]);
                Some(if bn != 0 { [ky, kx, kz] } else { [kx, ky, kz] })
            } else {
                None
            };
            MeshRays {
                po: [
                    pick(&o, is_y[0], is_z[0]),
                    pick(&o, is_y[1], is_z[1]),
                    pick(&o, is_y[2], is_z[2]),
                ],
                sh: [
                    pick(&d, is_y[0], is_z[0]).mul(sz),
                    pick(&d, is_y[1], is_z[1]).mul(sz),
                    sz,
                ],
                o,
                d,
                is_y,
                is_z,
                uniform,
            }
        }

        /// Lane `l`'s ray for the scalar test, as `TriRay::new` of `intersect_placed`'s
        /// object-space ray. Inlined (with no closure) so that it is compiled with AVX too.
        #[inline(always)]
        fn tri_ray(&self, l: usize) -> TriRay {
            let (o, d) = (&self.o, &self.d);
            let [ox, oy, oz] = [o[0].to_array(), o[1].to_array(), o[2].to_array()];
            let [dx, dy, dz] = [d[0].to_array(), d[1].to_array(), d[2].to_array()];
            TriRay::new(
                Vec3::new(ox[l], oy[l], oz[l]),
                Vec3::new(dx[l], dy[l], dz[l]),
            )
        }
    }

    /// A mesh instance's gathered leaves for the lanes `want`, nearest first, each leaf's
    /// triangles by eight-lane watertight tests for the lanes whose closest hit so far is not
    /// before the leaf's bound, exactly the leaves `Scene::walk_beam` tests for each lane;
    /// returns the lanes whose closest hit they changed.
    ///
    /// Every lane tests the leaves its scalar walk tests, with no box test of its own: with
    /// one a lane could skip a leaf holding a surface tied with its hit (a box's computed
    /// entry can round past the hit's t), and which of the tied surfaces it reports would
    /// then depend on the order.
    #[inline(always)]
    fn mesh_lanes<const ANY: bool>(
        mesh: &MeshAccel,
        p: &Placed,
        leaves: &[BeamLeaf],
        world: &WorldRays,
        q: &Query,
        want: u32,
        best: &mut [Best; LANES],
    ) -> u32 {
        let mr = MeshRays::new(p, world, want);
        let t_min = F8::from_array(&q.t_min);
        let mut tmax: [f32; LANES] = std::array::from_fn(|l| best[l].t);
        let mut changed = 0u32;
        let mut live = want;
        for leaf in leaves {
            let mut lanes = 0u32;
            for l in each(live) {
                if leaf.near <= tmax[l] {
                    lanes |= 1 << l;
                }
            }
            if lanes == 0 {
                break;
            }
            let (first, count) = (leaf.first as usize, leaf.count as usize);
            for pk in mesh.packets.get(first..first + count).unwrap_or_default() {
                for j in 0..4 {
                    if pk.prim[j] == u32::MAX {
                        continue; // padding: NaN vertices, never hit
                    }
                    match mr.uniform {
                        Some(k) => {
                            let (tm, ch) = (&mut tmax, &mut changed);
                            tri_lanes::<true>(pk, j, &mr, k, lanes, t_min, q, p, best, tm, ch)
                        }
                        None => {
                            let (k, tm, ch) = ([0, 1, 2], &mut tmax, &mut changed);
                            tri_lanes::<false>(pk, j, &mr, k, lanes, t_min, q, p, best, tm, ch)
                        }
                    }
                }
                if ANY {
                    for l in each(lanes) {
                        if best[l].found {
                            live &= !(1 << l);
                            lanes &= !(1 << l);
                        }
                    }
                    if live == 0 {
                        return changed;
                    }
                }
            }
        }
        changed
    }

    /// Triangle `j` of `pk` against the lanes `lanes`: `triangle::intersect4`'s operations
    /// with the rays in the lanes instead of the triangles. With `UNIFORM` every lane's
    /// permutation is `k`; otherwise each lane's vertex components are picked by blends
    /// (selections, exact). Lanes with an edge function exactly 0 are redone by the scalar
    /// test, which has the double-precision fallback. Lanes whose closest hit it changes are
    /// added to `changed`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn tri_lanes<const UNIFORM: bool>(
        pk: &Tri4,
        j: usize,
        mr: &MeshRays,
        k: [usize; 3],
        lanes: u32,
        t_min: F8,
        q: &Query,
        p: &Placed,
        best: &mut [Best; LANES],
        tmax: &mut [f32; LANES],
        changed: &mut u32,
    ) {
        let comp = |vtx: usize, axis: usize| -> F8 {
            let v = &pk.v[vtx];
            if UNIFORM {
                F8::splat(v[k[axis]][j])
            } else {
                F8::splat(v[0][j])
                    .select(F8::splat(v[1][j]), mr.is_y[axis])
                    .select(F8::splat(v[2][j]), mr.is_z[axis])
            }
        };
        let [po0, po1, po2] = mr.po;
        let [s0, s1, s2] = mr.sh;
        let az = comp(0, 2).sub(po2);
        let bz = comp(1, 2).sub(po2);
        let cz = comp(2, 2).sub(po2);
        let ax = comp(0, 0).sub(po0).sub(s0.mul(az));
        let ay = comp(0, 1).sub(po1).sub(s1.mul(az));
        let bx = comp(1, 0).sub(po0).sub(s0.mul(bz));
        let by = comp(1, 1).sub(po1).sub(s1.mul(bz));
        let cx = comp(2, 0).sub(po0).sub(s0.mul(cz));
        let cy = comp(2, 1).sub(po1).sub(s1.mul(cz));
        let u = cx.mul(by).sub(cy.mul(bx));
        let v = ax.mul(cy).sub(ay.mul(cx));
        let w = bx.mul(ay).sub(by.mul(ax));
        let zero = F8::splat(0.0);
        let neg = u.lt(zero).or(v.lt(zero)).or(w.lt(zero));
        let pos = u.gt(zero).or(v.gt(zero)).or(w.gt(zero));
        let on_edge = u.eq(zero).or(v.eq(zero)).or(w.eq(zero));
        let det = u.add(v).add(w);
        let mut ok = det.ne(zero).and_not(neg.and(pos));
        if p.cull_back {
            ok = ok.and_not(det.lt(zero));
        }
        let edge = on_edge.bits() & lanes;
        let ok = ok.bits() & lanes & !edge;
        if ok == 0 && edge == 0 {
            return;
        }
        let prim = pk.prim[j];
        if ok != 0 {
            let t_scaled = u
                .mul(s2.mul(az))
                .add(v.mul(s2.mul(bz)))
                .add(w.mul(s2.mul(cz)));
            let inv_det = F8::splat(1.0).div(det);
            let t = t_scaled.mul(inv_det);
            let hit = ok & t.gt(t_min).bits() & t.le(F8::from_array(tmax)).bits();
            if hit != 0 {
                let (t, bu, bv) = (
                    t.to_array(),
                    v.mul(inv_det).to_array(),
                    w.mul(inv_det).to_array(),
                );
                for l in each(hit) {
                    if best[l].offer(t[l], p.index, prim, bu[l], bv[l]) {
                        tmax[l] = best[l].t;
                        *changed |= 1 << l;
                    }
                }
            }
        }
        for l in each(edge) {
            let tri = pk.lane(j);
            if let Some(h) =
                triangle::intersect(&mr.tri_ray(l), &tri, q.t_min[l], best[l].t, p.cull_back)
            {
                if best[l].offer(h.t, p.index, prim, h.u, h.v) {
                    tmax[l] = best[l].t;
                    *changed |= 1 << l;
                }
            }
        }
    }
}
