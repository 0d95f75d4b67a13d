//! Bounding volume hierarchies, build side: axis-aligned boxes and a binned-SAH builder that
//! knows only boxes, producing a flat binary tree of 32-byte nodes with adjacent children.
//! Both levels of the scene's two-level BVH (triangles of one mesh, instances of the scene)
//! are built here and then collapsed into wide trees for traversal (`crate::bvh4`).

use std::mem::MaybeUninit;

use glam::{Affine3A, Vec3, Vec3A};

/// An axis-aligned box. The empty box has `min = +∞`, `max = −∞`, so that unions with it are
/// identities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Aabb::EMPTY
    }
}

impl Aabb {
    /// The box that contains nothing.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };

    /// The box spanned by two corners (not reordered).
    pub fn new(min: Vec3, max: Vec3) -> Aabb {
        Aabb { min, max }
    }

    /// The smallest box containing every point.
    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in points {
            b.grow(p);
        }
        b
    }

    /// True when the box contains no point (also when a bound is NaN).
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }

    /// Enlarges the box to contain `p`.
    #[inline]
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// The smallest box containing both.
    #[inline]
    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Centre point.
    #[inline]
    pub fn centroid(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    /// `max − min`.
    #[inline]
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }

    /// Surface area; 0 for the empty box.
    #[inline]
    pub fn surface_area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    /// True when `p` lies inside or on the box.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// The world box of this object box: the box around its 8 transformed corners.
    pub fn transformed(&self, world_from_object: &Affine3A) -> Aabb {
        if self.is_empty() {
            return Aabb::EMPTY;
        }
        let mut b = Aabb::EMPTY;
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { self.min.x } else { self.max.x },
                if i & 2 == 0 { self.min.y } else { self.max.y },
                if i & 4 == 0 { self.min.z } else { self.max.z },
            );
            b.grow(world_from_object.transform_point3(c));
        }
        b
    }
}

/// One BVH node, 32 bytes. Inner nodes (`count == 0`) have two children stored next to each
/// other at `index` and `index + 1`, so one cache line holds both boxes tested at a visit.
/// Leaves hold `count` primitives starting at `index` in the primitive order of the BVH.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct Node {
    pub lo: [f32; 3],
    pub index: u32,
    pub hi: [f32; 3],
    pub count: u32,
}

impl Node {
    fn from_box(b: &Aabb, index: u32, count: u32) -> Node {
        Node {
            lo: b.min.to_array(),
            index,
            hi: b.max.to_array(),
            count,
        }
    }
}

/// Build parameters: leaf size and SAH costs (relative cost of a node visit and of one
/// primitive block test; primitives are tested `block` at a time, so a leaf of n costs
/// ⌈n / block⌉ tests).
#[derive(Clone, Copy, Debug)]
pub(crate) struct BuildParams {
    pub max_leaf: usize,
    pub block: usize,
    pub traversal_cost: f32,
    pub intersect_cost: f32,
}

impl BuildParams {
    /// Triangles for 4-wide leaves (see `crate::bvh4`): up to two packets of four.
    pub const TRIANGLES: BuildParams = BuildParams {
        max_leaf: 8,
        block: 4,
        traversal_cost: 1.0,
        intersect_cost: 1.0,
    };
    /// Instances: a leaf entry costs a ray transform plus a shape or a whole sub-BVH.
    pub const INSTANCES: BuildParams = BuildParams {
        max_leaf: 2,
        block: 1,
        traversal_cost: 1.0,
        intersect_cost: 4.0,
    };

    /// ⌈n / block⌉ (block is 1 or 4; a shift rather than a division in the SAH sweep).
    #[inline(always)]
    fn blocks(&self, n: usize) -> f32 {
        if self.block == 4 {
            ((n + 3) >> 2) as f32
        } else {
            n.div_ceil(self.block.max(1)) as f32
        }
    }
}

/// A flattened binary BVH over `order.len()` primitives. `order[i]` is the caller's index of
/// the i-th primitive in leaf order; callers store their primitives in that order.
#[derive(Clone, Debug, Default)]
pub(crate) struct Bvh {
    pub nodes: Vec<Node>,
    pub order: Vec<u32>,
    pub depth: u32,
}

/// A traversal stack of `(node, entry distance)` pairs that is not cleared when created
/// (zeroing a few hundred bytes per ray was a measurable share of a query).
pub(crate) struct Stack<const N: usize> {
    items: [MaybeUninit<(u32, f32)>; N],
    len: usize,
}

impl<const N: usize> Stack<N> {
    #[inline(always)]
    pub fn new() -> Self {
        Stack {
            items: [const { MaybeUninit::uninit() }; N],
            len: 0,
        }
    }

    /// Pushes an entry. Panics (never UB) if the tree is deeper than the bound `N` was
    /// chosen for, which the builder's depth limit rules out.
    #[inline(always)]
    pub fn push(&mut self, e: (u32, f32)) {
        self.items[self.len] = MaybeUninit::new(e);
        self.len += 1;
    }

    #[inline(always)]
    pub fn pop(&mut self) -> Option<(u32, f32)> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: entries below `len` were written by `push` and not popped since.
        Some(unsafe { self.items[self.len].assume_init() })
    }
}

/// SAH bins per axis.
const BINS: usize = 32;
/// Past this depth the builder splits at the object median, which halves the count, so the
/// tree never gets deeper than `SAH_DEPTH + 32` and a fixed traversal stack suffices.
const SAH_DEPTH: u32 = 64;
/// Traversal stack size: depth bound plus slack.
pub(crate) const STACK: usize = SAH_DEPTH as usize + 40;
/// Subtrees with more primitives than this are built on two rayon tasks.
const PARALLEL_MIN: usize = 4096;

/// Box with SIMD-friendly corners, for the builder's inner loops.
#[derive(Clone, Copy, Debug)]
struct B3 {
    min: Vec3A,
    max: Vec3A,
}

impl B3 {
    const EMPTY: B3 = B3 {
        min: Vec3A::INFINITY,
        max: Vec3A::NEG_INFINITY,
    };

    #[inline(always)]
    fn union(&self, o: &B3) -> B3 {
        B3 {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    #[inline(always)]
    fn grow(&mut self, p: Vec3A) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    #[inline(always)]
    fn area(&self) -> f32 {
        let e = (self.max - self.min).max(Vec3A::ZERO);
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
    fn aabb(&self) -> Aabb {
        Aabb::new(self.min.into(), self.max.into())
    }
}

struct Ctx<'a> {
    boxes: &'a [B3],
    centroids: &'a [Vec3A],
    params: BuildParams,
}

/// A node of the build, before flattening. A subtree over m primitives owns the 2m − 1
/// slots after its root: the left subtree starts at `slot + 1`, the right one at
/// `slot + 2·m_left` (`right`). That lets parallel tasks write disjoint slices of one array.
#[derive(Clone, Copy, Debug)]
struct Temp {
    b: B3,
    /// Inner: slot of the right child. Leaf: first primitive.
    index: u32,
    /// 0 for inner nodes.
    count: u32,
}

impl Bvh {
    /// Builds a BVH over the boxes with binned SAH. Primitives with an empty or non-finite
    /// box must be dropped by the caller first (they would poison the bins).
    pub fn build(bounds: &[Aabb], params: BuildParams) -> Bvh {
        if bounds.is_empty() {
            return Bvh::default();
        }
        let n = bounds.len();
        let boxes: Vec<B3> = bounds
            .iter()
            .map(|b| B3 {
                min: b.min.into(),
                max: b.max.into(),
            })
            .collect();
        let centroids: Vec<Vec3A> = boxes.iter().map(|b| 0.5 * (b.min + b.max)).collect();
        let mut order: Vec<u32> = (0..n as u32).collect();
        let ctx = Ctx {
            boxes: &boxes,
            centroids: &centroids,
            params,
        };
        let mut bb = B3::EMPTY;
        let mut cb = B3::EMPTY;
        for (b, c) in boxes.iter().zip(&centroids) {
            bb = bb.union(b);
            cb.grow(*c);
        }
        let mut temp = vec![
            Temp {
                b: B3::EMPTY,
                index: 0,
                count: 0
            };
            2 * n - 1
        ];
        build_node(&ctx, &mut order, &mut temp, 0, 0, bb, cb, 0);
        let mut bvh = Bvh {
            nodes: Vec::with_capacity(2 * n),
            order,
            depth: 0,
        };
        bvh.nodes.push(Node::from_box(&Aabb::EMPTY, 0, 0));
        bvh.flatten(&temp, 0, 0, 1);
        bvh
    }

    /// Copies the build's tree into `nodes` depth first, children next to each other.
    fn flatten(&mut self, temp: &[Temp], from: usize, slot: usize, depth: u32) {
        self.depth = self.depth.max(depth);
        let t = temp[from];
        if t.count > 0 {
            self.nodes[slot] = Node::from_box(&t.b.aabb(), t.index, t.count);
            return;
        }
        let c = self.nodes.len();
        self.nodes[slot] = Node::from_box(&t.b.aabb(), c as u32, 0);
        self.nodes.push(Node::from_box(&Aabb::EMPTY, 0, 0));
        self.nodes.push(Node::from_box(&Aabb::EMPTY, 0, 0));
        self.flatten(temp, from + 1, c, depth + 1);
        self.flatten(temp, t.index as usize, c + 1, depth + 1);
    }

    /// Root box (empty for an empty BVH).
    pub fn bounds(&self) -> Aabb {
        match self.nodes.first() {
            Some(n) => Aabb::new(Vec3::from(n.lo), Vec3::from(n.hi)),
            None => Aabb::EMPTY,
        }
    }
}

/// Builds the subtree over `idx` (primitives `offset..`) into `out[0..2·len − 1]`, which is
/// the build array from slot `base` on; slot 0 of `out` is the subtree's root. `bb` and `cb` are the boxes of the primitives and of their centroids.
#[allow(clippy::too_many_arguments)]
fn build_node(
    ctx: &Ctx,
    idx: &mut [u32],
    out: &mut [Temp],
    base: usize,
    offset: usize,
    bb: B3,
    cb: B3,
    depth: u32,
) {
    let n = idx.len();
    let leaf = Temp {
        b: bb,
        index: offset as u32,
        count: n as u32,
    };
    if n <= 1 {
        out[0] = leaf;
        return;
    }
    let ext = cb.max - cb.min;
    let forced = depth >= SAH_DEPTH || ext.max_element() <= 0.0;
    let sah = if forced {
        None
    } else {
        sah_split(ctx, idx, &bb, &cb)
    };
    let split = match sah {
        Some(s) => s,
        None if n <= ctx.params.max_leaf => {
            out[0] = leaf;
            return;
        }
        None => median_split(ctx, idx, ext),
    };
    let (l, r) = idx.split_at_mut(split);
    let (lb, lc) = bounds_of(ctx, l);
    let (rb, rc) = bounds_of(ctx, r);
    let (root, rest) = out.split_at_mut(1);
    let (lo, ro) = rest.split_at_mut(2 * split - 1);
    root[0] = Temp {
        b: bb,
        index: (base + 2 * split) as u32,
        count: 0,
    };
    if n >= PARALLEL_MIN {
        rayon::join(
            || build_node(ctx, l, lo, base + 1, offset, lb, lc, depth + 1),
            || {
                build_node(
                    ctx,
                    r,
                    ro,
                    base + 2 * split,
                    offset + split,
                    rb,
                    rc,
                    depth + 1,
                )
            },
        );
    } else {
        build_node(ctx, l, lo, base + 1, offset, lb, lc, depth + 1);
        build_node(
            ctx,
            r,
            ro,
            base + 2 * split,
            offset + split,
            rb,
            rc,
            depth + 1,
        );
    }
}

fn bounds_of(ctx: &Ctx, idx: &[u32]) -> (B3, B3) {
    let mut bb = B3::EMPTY;
    let mut cb = B3::EMPTY;
    for &i in idx {
        bb = bb.union(&ctx.boxes[i as usize]);
        cb.grow(ctx.centroids[i as usize]);
    }
    (bb, cb)
}

/// Splits at the middle of the list, ordered by centroid along the widest axis.
fn median_split(ctx: &Ctx, idx: &mut [u32], ext: Vec3A) -> usize {
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = idx.len() / 2;
    idx.select_nth_unstable_by(mid, |&a, &b| {
        let ca = ctx.centroids[a as usize][axis];
        let cb = ctx.centroids[b as usize][axis];
        ca.total_cmp(&cb)
    });
    mid
}

/// Binned SAH over all three axes: centroids fall into up to `BINS` equal bins per axis
/// (fewer for small nodes, where the sweep would otherwise cost more than the binning), every
/// plane between bins is costed, and the cheapest is compared with a leaf. Returns the
/// split position after partitioning `idx`, or `None` when a leaf is cheaper or no plane
/// separates the primitives.
fn sah_split(ctx: &Ctx, idx: &mut [u32], bb: &B3, cb: &B3) -> Option<usize> {
    // Small nodes get small bin arrays: clearing 3 × 32 boxes per node was a visible share
    // of the build, most nodes being small.
    if idx.len() <= 16 {
        sah_split_bins::<16>(ctx, idx, bb, cb)
    } else {
        sah_split_bins::<BINS>(ctx, idx, bb, cb)
    }
}

fn sah_split_bins<const NB: usize>(ctx: &Ctx, idx: &mut [u32], bb: &B3, cb: &B3) -> Option<usize> {
    let n = idx.len();
    let ext = cb.max - cb.min;
    // About one bin per primitive for small nodes, at least 4.
    let nb = n.clamp(4, NB);
    let mut bin_count = [[0u32; NB]; 3];
    let mut bin_box = [[B3::EMPTY; NB]; 3];
    let scale = Vec3A::select(
        ext.cmpgt(Vec3A::ZERO),
        Vec3A::splat(nb as f32) / ext,
        Vec3A::ZERO,
    );
    let top = Vec3A::splat((nb - 1) as f32);
    let bin3 = |c: Vec3A| crate::simd::trunc3(((c - cb.min) * scale).min(top).max(Vec3A::ZERO));
    for &i in idx.iter() {
        let k = bin3(ctx.centroids[i as usize]);
        let b = &ctx.boxes[i as usize];
        for axis in 0..3 {
            let k = k[axis] as usize;
            bin_count[axis][k] += 1;
            bin_box[axis][k] = bin_box[axis][k].union(b);
        }
    }
    let p = &ctx.params;
    let mut best = (f32::INFINITY, 0usize, 0usize);
    for axis in 0..3 {
        if ext[axis] <= 0.0 {
            continue;
        }
        // Sweep from the right: cost of everything right of plane k (between bins k−1, k).
        let mut right_cost = [0.0f32; NB];
        let mut acc = B3::EMPTY;
        let mut cnt = 0usize;
        for k in (1..nb).rev() {
            acc = acc.union(&bin_box[axis][k]);
            cnt += bin_count[axis][k] as usize;
            right_cost[k] = acc.area() * p.blocks(cnt);
        }
        let mut acc = B3::EMPTY;
        let mut cnt = 0usize;
        for k in 1..nb {
            acc = acc.union(&bin_box[axis][k - 1]);
            cnt += bin_count[axis][k - 1] as usize;
            let cost = acc.area() * p.blocks(cnt) + right_cost[k];
            if cnt > 0 && cnt < n && cost < best.0 {
                best = (cost, axis, k);
            }
        }
    }
    let area = bb.area();
    let leaf_cost = p.intersect_cost * p.blocks(n);
    let split_cost = p.traversal_cost + p.intersect_cost * best.0 / area;
    let leaf_ok = n <= p.max_leaf;
    if !best.0.is_finite() || (leaf_ok && (split_cost.is_nan() || split_cost >= leaf_cost)) {
        return None;
    }
    let (_, axis, k) = best;
    // In-place partition by the same bin function, so the two sides match the costed ones.
    let mut lo = 0usize;
    let mut hi = n;
    while lo < hi {
        if (bin3(ctx.centroids[idx[lo] as usize])[axis] as usize) < k {
            lo += 1;
        } else {
            hi -= 1;
            idx.swap(lo, hi);
        }
    }
    (lo > 0 && lo < n).then_some(lo)
}

/// `γ(n) = nε / (1 − nε)` with ε = 2⁻²⁴, the bound on the relative error of n roundings.
const fn gamma(n: f32) -> f32 {
    let e = f32::EPSILON * 0.5;
    n * e / (1.0 - n * e)
}

/// Far distances are scaled by `1 + 2γ(3)` so that the box test never misses a box the exact
/// ray meets (Ize, "Robust BVH Ray Traversal", JCGT 2013).
pub(crate) const FAR_SCALE: f32 = 1.0 + 2.0 * gamma(3.0);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_is_32_bytes() {
        assert_eq!(std::mem::size_of::<Node>(), 32);
        assert_eq!(std::mem::align_of::<Node>(), 32);
    }

    #[test]
    fn build_covers_every_primitive_once() {
        let boxes: Vec<Aabb> = (0..1000)
            .map(|i| {
                let p = Vec3::new((i % 10) as f32, ((i / 10) % 10) as f32, (i / 100) as f32);
                Aabb::new(p, p + Vec3::splat(0.5))
            })
            .collect();
        let bvh = Bvh::build(&boxes, BuildParams::TRIANGLES);
        let mut seen = vec![0u32; boxes.len()];
        for n in &bvh.nodes {
            if n.count > 0 {
                for i in n.index..n.index + n.count {
                    seen[bvh.order[i as usize] as usize] += 1;
                    let b = &boxes[bvh.order[i as usize] as usize];
                    assert!(
                        Aabb::new(Vec3::from(n.lo), Vec3::from(n.hi)).union(b).min
                            == Vec3::from(n.lo)
                    );
                }
                assert!(n.count as usize <= BuildParams::TRIANGLES.max_leaf);
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
        assert!(bvh.depth < STACK as u32);
    }

    #[test]
    fn identical_boxes_split_by_median() {
        let boxes = vec![Aabb::new(Vec3::ZERO, Vec3::ONE); 1000];
        let bvh = Bvh::build(&boxes, BuildParams::TRIANGLES);
        assert!(bvh.depth <= 12, "depth {}", bvh.depth);
    }
}
