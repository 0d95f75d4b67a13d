//! The packet walk of the 8-wide BVH: eight rays at once, one per AVX lane, each with its own
//! closest hit so far, their node tests first culled by one frustum test for the whole packet.
//!
//! At a node, one test bounds all eight rays together (interval arithmetic over their origins
//! and reciprocal directions) against all eight children; only the children it admits get the
//! per-lane test, which is, lane for lane, exactly the single-ray slab test of
//! `WideBvh::test_children` (same operations, same order, same current `t_max`), so a lane
//! enters a child exactly when its own ray's test would. Deep in the tree, where the rays of a
//! packet part ways, a child reached by few lanes is handed to those rays' own single walks
//! (`WideBvh::traverse_from`), which carry on from there as if they had come down alone.
//!
//! The frustum test is conservative bit for bit, not only in exact arithmetic: rounded
//! subtraction and multiplication are monotone in each operand, so the bounds computed from the
//! extreme origins and reciprocals bound every lane's computed distances. That needs every
//! reciprocal finite (no direction component 0, whose 0·∞ would be NaN) and all lanes sharing
//! each direction sign (the near plane of each axis is then the same row for all lanes);
//! [`BoxRay8::from_lanes`] declines other packets, whose rays then walk alone.

use std::mem::MaybeUninit;

#[cfg(test)]
use glam::Vec3;

use crate::bvh::wide::{leaf_items, WideBvh, WideNode, LEAF, NONE, STACK_WIDE};
use crate::simd::avx::{F8, M8};

/// Lanes of a packet.
pub(crate) const LANES: usize = 8;

/// Eight rays prepared for the packet walk: each lane's single-ray slab constants, and the
/// packet's frustum bounds.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoxRay8 {
    org: [F8; 3],
    inv: [F8; 3],
    inv_far: [F8; 3],
    /// Per axis, the origin bound subtracted from the near plane (the largest origin where the
    /// direction is positive, the smallest where negative) and from the far plane (the other).
    near_org: [f32; 3],
    far_org: [f32; 3],
    /// Per axis, the smallest and largest reciprocal, plain and with the far scale.
    inv_lo: [f32; 3],
    inv_hi: [f32; 3],
    inv_far_lo: [f32; 3],
    inv_far_hi: [f32; 3],
    /// The rows of `WideNode::b` holding each axis's near and far planes (all lanes alike).
    slab: [(usize, usize); 3],
}

impl BoxRay8 {
    /// The lanes `lanes` (at least one) of the rays `origin[l] + t·dir[l]` as a packet, or
    /// `None` when they differ in a direction sign or one has a direction component 0
    /// (infinite reciprocal). Each lane's constants are those `BoxRay4::new` computes for its
    /// ray (the same IEEE division and product); lanes outside `lanes` may hold anything
    /// (NaN included): they are left out of the bounds and the checks.
    #[cfg(test)]
    pub fn new(origin: &[Vec3; LANES], dir: &[Vec3; LANES], lanes: u32) -> Option<BoxRay8> {
        // Plain loops, not `array::from_fn`: its closures are not inlined into the AVX caller.
        let zero = F8::splat(0.0);
        let (mut org, mut dirs) = ([zero; 3], [zero; 3]);
        for a in 0..3 {
            let (mut o, mut d) = ([0.0f32; LANES], [0.0f32; LANES]);
            for l in 0..LANES {
                o[l] = origin[l][a];
                d[l] = dir[l][a];
            }
            org[a] = F8::from_array(&o);
            dirs[a] = F8::from_array(&d);
        }
        Self::from_lanes(org, dirs, lanes)
    }

    /// [`BoxRay8::new`] of rays already in lanes (`origin[axis]`, `dir[axis]`), as the
    /// callers make them in registers (element stores read back as vectors would stall).
    #[inline(always)]
    pub fn from_lanes(origin: [F8; 3], dir: [F8; 3], lanes: u32) -> Option<BoxRay8> {
        if lanes == 0 {
            return None;
        }
        let m = M8::from_bits(lanes);
        let zero = F8::splat(0.0);
        let (org, mut inv, mut inv_far) = (origin, [zero; 3], [zero; 3]);
        let mut slab = [(0, 1), (2, 3), (4, 5)];
        let (mut near_org, mut far_org) = ([0.0f32; 3], [0.0f32; 3]);
        let (mut inv_lo, mut inv_hi, mut inv_far_lo, mut inv_far_hi) =
            ([0.0f32; 3], [0.0f32; 3], [0.0f32; 3], [0.0f32; 3]);
        // Bounds over the packet's lanes only: the others are +∞ for a minimum, −∞ for a
        // maximum.
        let lo = |v: F8| F8::splat(f32::INFINITY).select(v, m).hmin();
        let hi = |v: F8| F8::splat(f32::NEG_INFINITY).select(v, m).hmax();
        // The signs first (1/d has d's sign, −0 giving −∞): incoherent rays, the usual
        // reason for no packet, are turned away before any division.
        let d8 = dir;
        for d in &d8 {
            let negative = d.sign_mask().bits() & lanes;
            if negative != 0 && negative != lanes {
                return None;
            }
        }
        for a in 0..3 {
            inv[a] = F8::splat(1.0).div(d8[a]);
            let negative = inv[a].sign_mask().bits() & lanes;
            let finite = inv[a].abs().lt(F8::splat(f32::INFINITY)).bits() & lanes;
            if finite != lanes {
                return None;
            }
            inv_far[a] = inv[a].mul(F8::splat(crate::bvh::FAR_SCALE));
            let (o_lo, o_hi) = (lo(org[a]), hi(org[a]));
            if negative == 0 {
                (near_org[a], far_org[a]) = (o_hi, o_lo);
            } else {
                slab[a] = (2 * a + 1, 2 * a);
                (near_org[a], far_org[a]) = (o_lo, o_hi);
            }
            (inv_lo[a], inv_hi[a]) = (lo(inv[a]), hi(inv[a]));
            (inv_far_lo[a], inv_far_hi[a]) = (lo(inv_far[a]), hi(inv_far[a]));
        }
        Some(BoxRay8 {
            org,
            inv,
            inv_far,
            near_org,
            far_org,
            inv_lo,
            inv_hi,
            inv_far_lo,
            inv_far_hi,
            slab,
        })
    }
}

/// A pushed child: its reference, the lanes that entered it and their entry distances.
#[derive(Clone, Copy)]
struct Entry {
    child: u32,
    lanes: u32,
    near: [f32; LANES],
}

/// The lanes set in `bits`, lowest first.
#[inline(always)]
pub(crate) fn each(mut bits: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (bits != 0).then(|| {
            let l = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            l
        })
    })
}

/// The largest `t_max` of the lanes `live` (−∞ for none), without a loop over lanes.
#[inline(always)]
fn widest(t_max: &[f32; LANES], live: u32) -> f32 {
    F8::splat(f32::NEG_INFINITY)
        .select(F8::from_array(t_max), M8::from_bits(live))
        .hmax()
}

/// The children of `node` that some lane of `ray` may enter within `[t_min, far]` (`far` at
/// least every lane's `t_max`): a superset, bit for bit, of what [`lanes_entering`] admits for
/// any lane, by one interval test of all eight children.
#[inline(always)]
pub(crate) fn frustum(node: &WideNode<2>, ray: &BoxRay8, t_min: f32, far: f32) -> u32 {
    let mut near = F8::splat(t_min);
    let mut far = F8::splat(far);
    for a in 0..3 {
        let (ni, fi) = ray.slab[a];
        let lo = F8::load(node.b[ni].first_chunk::<2>().unwrap_or(&[[0.0; 4]; 2]));
        let hi = F8::load(node.b[fi].first_chunk::<2>().unwrap_or(&[[0.0; 4]; 2]));
        // Near: the smallest (P − o)·inv over the lanes' origins and reciprocals, at the
        // extreme origin and either extreme reciprocal (which one depends on the sign of P − o).
        let x = lo.sub(F8::splat(ray.near_org[a]));
        near = x
            .mul(F8::splat(ray.inv_lo[a]))
            .min_keep(x.mul(F8::splat(ray.inv_hi[a])))
            .max_keep(near);
        // Far: the largest, likewise.
        let y = hi.sub(F8::splat(ray.far_org[a]));
        far = y
            .mul(F8::splat(ray.inv_far_lo[a]))
            .max_keep(y.mul(F8::splat(ray.inv_far_hi[a])))
            .min_keep(far);
    }
    near.le_bits(far)
}

/// The lanes of `lanes` that enter child `c` of `node` within `[t_min, t_max]` and their entry
/// distances: for each lane exactly `WideBvh::test_children`'s answer for that child.
#[inline(always)]
pub(crate) fn lanes_entering(
    node: &WideNode<2>,
    c: usize,
    ray: &BoxRay8,
    t_min: f32,
    t_max: F8,
    lanes: u32,
) -> (u32, [f32; LANES]) {
    let (q, k) = (c >> 2, c & 3);
    let mut near = F8::splat(t_min);
    let mut far = t_max;
    for a in 0..3 {
        let (ni, fi) = ray.slab[a];
        let lo = F8::splat(node.b[ni][q][k]);
        let hi = F8::splat(node.b[fi][q][k]);
        near = lo.sub(ray.org[a]).mul(ray.inv[a]).max_keep(near);
        far = hi.sub(ray.org[a]).mul(ray.inv_far[a]).min_keep(far);
    }
    (near.le_bits(far) & lanes, near.to_array())
}

impl WideBvh<2> {
    /// Walks the tree for the lanes `lanes` of `ray` over `[t_min, t_max[l]]`, near children
    /// first. `leaf(ctx, first, count, lanes, t_max)` tests a leaf's items for the lanes that
    /// reached it, may lower their `t_max`, and returns the lanes that are finished (any-hit
    /// queries; 0 otherwise). A child reached by at most `alone` lanes is handed to
    /// `single(ctx, lane, child, &mut t_max[lane])`, that lane's own walk of the subtree,
    /// which returns whether the lane is finished. Both share the caller's state `ctx`.
    ///
    /// Only call this from a function compiled with `#[target_feature(enable = "avx")]`
    /// after checking the CPU.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn traverse_packet<C, L, S>(
        &self,
        ray: &BoxRay8,
        t_min: f32,
        t_max: &mut [f32; LANES],
        lanes: u32,
        alone: u32,
        ctx: &mut C,
        mut leaf: L,
        mut single: S,
    ) where
        L: FnMut(&mut C, usize, usize, u32, &mut [f32; LANES]) -> u32,
        S: FnMut(&mut C, usize, u32, &mut f32) -> bool,
    {
        let nodes = self.nodes.as_slice();
        if nodes.is_empty() || lanes == 0 {
            return;
        }
        let mut stack: [MaybeUninit<Entry>; STACK_WIDE] =
            [const { MaybeUninit::uninit() }; STACK_WIDE];
        let mut depth = 0usize;
        let mut live = lanes;
        let mut far_all = widest(t_max, live);
        let (mut cur, mut cur_lanes) = (crate::bvh::wide::ROOT, lanes);
        'walk: loop {
            'visit: {
                if cur_lanes.count_ones() <= alone {
                    for l in each(cur_lanes) {
                        if single(ctx, l, cur, &mut t_max[l]) {
                            live &= !(1 << l);
                        }
                    }
                    far_all = widest(t_max, live);
                    break 'visit;
                }
                if cur & LEAF != 0 {
                    let (first, count) = leaf_items(cur);
                    live &= !leaf(ctx, first as usize, count as usize, cur_lanes, t_max);
                    far_all = widest(t_max, live);
                    break 'visit;
                }
                let Some(node) = nodes.get(cur as usize) else {
                    break 'visit;
                };
                let mut maybe = frustum(node, ray, t_min, far_all);
                // Each admitted child, lane by lane: the single-ray test of every lane.
                let children = node.child.as_flattened();
                let tm = F8::from_array(t_max);
                let mut hits = [(0u32, 0u32, [0.0f32; LANES], 0.0f32); 8];
                let mut nh = 0usize;
                while maybe != 0 {
                    let c = maybe.trailing_zeros() as usize;
                    maybe &= maybe - 1;
                    let child = children[c];
                    if child == NONE {
                        continue;
                    }
                    let (entered, d) = lanes_entering(node, c, ray, t_min, tm, cur_lanes);
                    if entered == 0 {
                        continue;
                    }
                    let key = d[entered.trailing_zeros() as usize];
                    // Insertion by decreasing distance: the nearest ends up last.
                    let mut j = nh;
                    while j > 0 && hits[j - 1].3 < key {
                        hits[j] = hits[j - 1];
                        j -= 1;
                    }
                    hits[j] = (child, entered, d, key);
                    nh += 1;
                }
                if nh == 0 {
                    break 'visit;
                }
                for &(child, lanes, near, _) in &hits[..nh - 1] {
                    stack[depth] = MaybeUninit::new(Entry { child, lanes, near });
                    depth += 1;
                }
                (cur, cur_lanes) = (hits[nh - 1].0, hits[nh - 1].1);
                continue 'walk;
            }
            // Pop the next child some live lane may still find a closer hit in.
            loop {
                if live == 0 || depth == 0 {
                    return;
                }
                depth -= 1;
                // SAFETY: entries below `depth` were written above and not popped since.
                let e = unsafe { stack[depth].assume_init() };
                let still = e.lanes & live & F8::from_array(&e.near).le_bits(F8::from_array(t_max));
                if still != 0 {
                    (cur, cur_lanes) = (e.child, still);
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::wide::BoxRay4;

    struct Rng(u64);

    impl Rng {
        fn f(&mut self, lo: f32, hi: f32) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            lo + (hi - lo) * ((self.0 >> 40) as f32 / (1u64 << 24) as f32)
        }
        fn v(&mut self, lo: f32, hi: f32) -> Vec3 {
            Vec3::new(self.f(lo, hi), self.f(lo, hi), self.f(lo, hi))
        }
    }

    /// A node of eight random boxes, some flat (a plane of a mesh) and some slots empty.
    fn node(rng: &mut Rng) -> WideNode<2> {
        let mut n = WideNode::<2> {
            b: [[[0.0; 4]; 2]; 6],
            child: [[0; 4]; 2],
        };
        for c in 0..8 {
            let (q, k) = (c / 4, c % 4);
            let (lo, mut hi) = (rng.v(-4.0, 4.0), Vec3::ZERO);
            hi = lo + rng.v(0.0, 3.0) + hi;
            if c == 5 {
                hi.y = lo.y; // flat
            }
            for a in 0..3 {
                n.b[2 * a][q][k] = lo[a];
                n.b[2 * a + 1][q][k] = hi[a];
            }
            n.child[q][k] = c as u32;
            if c == 7 && rng.f(0.0, 1.0) < 0.5 {
                for a in 0..3 {
                    n.b[2 * a][q][k] = f32::INFINITY;
                    n.b[2 * a + 1][q][k] = f32::NEG_INFINITY;
                }
                n.child[q][k] = NONE;
            }
        }
        n
    }

    /// Per lane: the single-ray test's child mask, the packet's, and whether their entry
    /// distances agree bit for bit.
    type LaneAnswers = Vec<(u32, u32, bool)>;

    /// For one packet: the frustum mask, and each lane's [`LaneAnswers`].
    #[target_feature(enable = "avx")]
    unsafe fn answers(
        n: &WideNode<2>,
        o: &[Vec3; LANES],
        d: &[Vec3; LANES],
        t_min: f32,
        t_max: &[f32; LANES],
    ) -> Option<(u32, LaneAnswers)> {
        let ray = BoxRay8::new(o, d, 0xff)?;
        let far = t_max.iter().fold(f32::NEG_INFINITY, |m, &t| m.max(t));
        let frustum = frustum(n, &ray, t_min, far);
        let tm = F8::from_array(t_max);
        let mut per_lane = Vec::new();
        for l in 0..LANES {
            let single = BoxRay4::new(o[l], d[l]);
            let (mask, dist) = WideBvh::<2>::test_children::<true>(n, &single, t_min, t_max[l]);
            let (mut packet, mut same_d) = (0u32, true);
            for (c, dc) in dist.iter().enumerate() {
                let (entered, near) = lanes_entering(n, c, &ray, t_min, tm, 0xff);
                if entered & (1 << l) != 0 {
                    packet |= 1 << c;
                    same_d &= near[l].to_bits() == dc.to_bits();
                }
            }
            per_lane.push((mask, packet, same_d));
        }
        Some((frustum, per_lane))
    }

    #[test]
    fn packet_node_tests_are_the_single_ray_tests_and_the_frustum_bounds_them() {
        assert!(
            crate::simd::wide_simd(),
            "the packet walk needs AVX, which this x86_64 CPU lacks: nothing would be tested"
        );
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut packets, mut entered, mut culled) = (0, 0, 0);
        for i in 0..4000 {
            let n = node(&mut rng);
            // Origins spread from 0 (a camera) to 0.5 (a block of surface points), directions
            // a cone about one that keeps every lane's signs.
            let spread = [0.0, 0.05, 0.5][i % 3];
            // Aimed at the boxes, so that lanes enter some of them.
            let o0 = rng.v(-8.0, 8.0);
            let d0 = (rng.v(-3.0, 3.0) - o0) / 8.0;
            let d0 = d0.signum() * d0.abs().max(Vec3::splat(0.2));
            let o: [Vec3; LANES] = std::array::from_fn(|_| o0 + rng.v(-spread, spread));
            let d: [Vec3; LANES] = std::array::from_fn(|_| d0 + rng.v(-0.1, 0.1));
            let t_max: [f32; LANES] = std::array::from_fn(|l| match (i + l) % 4 {
                0 => f32::INFINITY,
                _ => rng.f(0.5, 20.0),
            });
            let t_min = [0.0, 1.0][i % 2];
            // SAFETY: AVX checked above.
            let Some((frustum, lanes)) = (unsafe { answers(&n, &o, &d, t_min, &t_max) }) else {
                continue;
            };
            packets += 1;
            let mut union = 0;
            for (l, (single, packet, same_d)) in lanes.iter().enumerate() {
                assert_eq!(single, packet, "packet {i} lane {l}: children entered");
                assert!(same_d, "packet {i} lane {l}: entry distances");
                assert_eq!(
                    single & !frustum,
                    0,
                    "packet {i} lane {l}: the frustum culled"
                );
                union |= single;
            }
            entered += union.count_ones();
            culled += (frustum.count_ones() < 8) as u32;
        }
        // The cases were real: packets formed, children entered, the frustum culled some.
        assert!(packets > 3900, "{packets} packets");
        assert!(
            entered > 2000 && culled > 1000,
            "{entered} entered, {culled} culled"
        );
    }

    #[test]
    fn packets_of_mixed_signs_or_zero_components_are_declined() {
        assert!(crate::simd::wide_simd(), "needs AVX");
        let o = [Vec3::ZERO; LANES];
        let mut d = [Vec3::new(1.0, 2.0, -3.0); LANES];
        #[target_feature(enable = "avx")]
        unsafe fn made(o: &[Vec3; LANES], d: &[Vec3; LANES], lanes: u32) -> bool {
            BoxRay8::new(o, d, lanes).is_some()
        }
        // SAFETY (all calls): AVX checked above.
        assert!(unsafe { made(&o, &d, 0xff) });
        d[3].x = -1.0;
        assert!(!unsafe { made(&o, &d, 0xff) });
        // A lane outside the packet does not count.
        assert!(unsafe { made(&o, &d, 0xf7) });
        d[5].y = 0.0;
        assert!(!unsafe { made(&o, &d, 0xf7) });
        d[5].y = -0.0;
        assert!(!unsafe { made(&o, &d, 0xf7) });
        assert!(unsafe { made(&o, &d, 0xd7) });
        assert!(!unsafe { made(&o, &d, 0) });
    }
}
