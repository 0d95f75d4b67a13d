//! The BVH as the traversal sees it, at both levels: a 4- or 8-wide tree collapsed from the
//! binary SAH tree, each node holding its children's boxes in SoA order so that one SIMD slab
//! test covers four of them. Leaves are ranges of items the caller owns: triangle packets for a
//! mesh (`triangle::intersect4`), instances for the scene.

use glam::{Vec3, Vec3A};

use rayon::prelude::*;

use crate::bvh::{Aabb, Bvh, Node, Stack};
use crate::simd::F4;

/// A node with `4·Q` children: 128 bytes for Q = 1 (two cache lines, aligned so that they
/// are the pair the hardware's adjacent-line prefetcher fetches together), 256 for Q = 2.
/// `b[2·axis][q]` holds the lower bounds of children 4q..4q+4 on that axis, `b[2·axis + 1]`
/// the upper ones; unused slots have an empty box (+∞, −∞), which no ray meets.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(128))]
pub(crate) struct WideNode<const Q: usize> {
    pub b: [[[f32; 4]; Q]; 6],
    /// Child references (see `LEAF`).
    pub child: [[u32; 4]; Q],
}

impl<const Q: usize> WideNode<Q> {
    const EMPTY: Self = WideNode {
        b: [
            [[f32::INFINITY; 4]; Q],
            [[f32::NEG_INFINITY; 4]; Q],
            [[f32::INFINITY; 4]; Q],
            [[f32::NEG_INFINITY; 4]; Q],
            [[f32::INFINITY; 4]; Q],
            [[f32::NEG_INFINITY; 4]; Q],
        ],
        child: [[NONE; 4]; Q],
    };
}

/// The 4-wide node (the tests' small trees).
#[cfg(test)]
pub(crate) type Node4 = WideNode<1>;

/// Leaf references have the top bit set, the first item in bits 3..31 and the item count
/// minus one in bits 0..3; inner references are node indices.
pub(crate) const LEAF: u32 = 1 << 31;
/// An unused slot (its box is empty, so it is never followed).
pub(crate) const NONE: u32 = u32::MAX;
/// The root's reference: node 0.
pub(crate) const ROOT: u32 = 0;
/// Items per leaf the encoding allows.
pub(crate) const MAX_ITEMS: usize = 8;
/// Binary trees with fewer nodes than this are collapsed on one thread: below it waking a
/// second one and moving the parts cost about what they save.
const PARALLEL_COLLAPSE_MIN: usize = 1 << 14;

/// A BVH with `4·Q` children per node: nodes, root at 0.
#[derive(Clone, Debug, Default)]
pub(crate) struct WideBvh<const Q: usize> {
    pub nodes: Vec<WideNode<Q>>,
    pub bounds: Aabb,
}

/// The 4-wide BVH.
#[cfg(test)]
pub(crate) type Bvh4 = WideBvh<1>;
/// The 8-wide BVH.
pub(crate) type Bvh8 = WideBvh<2>;

impl<const Q: usize> WideBvh<Q> {
    /// Collapses a binary BVH: each 4-wide node takes the binary node's children and
    /// repeatedly opens the largest inner child until it has four. For each binary leaf
    /// `make_leaf(first_prim, prims)` stores the leaf's items and returns where they are,
    /// `(first_item, items)` with `1 ≤ items ≤ MAX_ITEMS`.
    pub fn from_binary(
        bin: &Bvh,
        mut make_leaf: impl FnMut(usize, usize) -> (usize, usize),
    ) -> Self {
        let mut out = WideBvh {
            nodes: Vec::new(),
            bounds: bin.bounds(),
        };
        if bin.nodes.is_empty() {
            return out;
        }
        out.nodes.reserve(bin.nodes.len() / 3 + 1);
        out.collapse(bin, &mut make_leaf, 0);
        out
    }

    /// [`WideBvh::from_binary`] for a mesh's tree, whose leaves become runs of items that a
    /// leaf pushes onto a list (`make_leaf(first_prim, prims, items)`); returns the tree and
    /// the list. Large trees are collapsed on all cores: the root's children are collapsed
    /// as separate trees in parallel, then placed one after another as the serial collapse
    /// would have placed them, their references moved, so that the result is the same tree
    /// node for node (`parallel_collapse_is_the_serial_one`).
    pub fn from_binary_runs<R: Send>(
        bin: &Bvh,
        make_leaf: impl Fn(usize, usize, &mut Vec<R>) + Sync,
    ) -> (Self, Vec<R>) {
        let mut items = Vec::new();
        let mut out = WideBvh {
            nodes: Vec::new(),
            bounds: bin.bounds(),
        };
        if bin.nodes.is_empty() {
            return (out, items);
        }
        if bin.nodes.len() < PARALLEL_COLLAPSE_MIN {
            let mut leaf = |first, count| Self::push_leaf(&make_leaf, &mut items, first, count);
            out.nodes.reserve(bin.nodes.len() / 3 + 1);
            out.collapse(bin, &mut leaf, 0);
            return (out, items);
        }
        let (kids, len) = Self::open(bin, 0);
        // Each inner child's subtree as its own tree and item list; leaf children's items.
        let parts: Vec<(Vec<WideNode<Q>>, Vec<R>)> = kids[..len]
            .par_iter()
            .map(|&k| {
                let mut sub = WideBvh {
                    nodes: Vec::new(),
                    bounds: Aabb::default(),
                };
                let mut items = Vec::new();
                if let Some((first, count)) = Self::leaf_range(bin, k) {
                    make_leaf(first, count, &mut items);
                } else {
                    let mut leaf =
                        |first, count| Self::push_leaf(&make_leaf, &mut items, first, count);
                    sub.collapse(bin, &mut leaf, k);
                }
                (sub.nodes, items)
            })
            .collect();
        out.nodes = crate::memory::huge_vec(1 + parts.iter().map(|p| p.0.len()).sum::<usize>());
        out.nodes.push(WideNode::EMPTY);
        for (lane, (&k, (nodes, part_items))) in kids[..len].iter().zip(parts).enumerate() {
            let (node_base, item_base) = (out.nodes.len() as u32, items.len() as u32);
            let n = &bin.nodes[k];
            let r = if Self::leaf_range(bin, k).is_some() {
                leaf_child(item_base as usize, part_items.len().clamp(1, MAX_ITEMS))
            } else {
                node_base
            };
            out.set_child(0, lane, n, r);
            // The serial collapse numbers this child's nodes and items after those of the
            // children before it: move its references by as much.
            out.nodes.extend(nodes.into_iter().map(|mut w| {
                for c in w.child.as_flattened_mut() {
                    match *c {
                        NONE => {}
                        leaf if leaf & LEAF != 0 => *c += item_base << 3,
                        _ => *c += node_base,
                    }
                }
                w
            }));
            items.extend(part_items);
        }
        (out, items)
    }

    /// Pushes a leaf's items through `make_leaf` and says where they are, as the collapse's
    /// `make_leaf` does: `(first_item, items)`.
    fn push_leaf<R>(
        make_leaf: &impl Fn(usize, usize, &mut Vec<R>),
        items: &mut Vec<R>,
        first: usize,
        count: usize,
    ) -> (usize, usize) {
        let start = items.len();
        make_leaf(first, count, items);
        (start, items.len() - start)
    }

    /// The children of binary node `at` as a wide node takes them: its two children, then
    /// repeatedly the largest inner one opened until there are `4·Q`, mergeable ones (the
    /// SAH's leaves split in two, see `bvh::MERGE`) only once no other is left: they fill the
    /// slots the others leave, and a free slot makes their split cost no node visit. Returns
    /// them and how many; a leaf `at` is its own only child.
    ///
    /// Opening the largest child first, mergeable or not, was tried: on the 1M-triangle mesh
    /// it saved 3 % more triangle packet tests, but visited 0.4 % more nodes and took 1 % more
    /// memory, for the same instructions.
    fn open(bin: &Bvh, at: usize) -> ([usize; 8], usize) {
        // A fixed array rather than a Vec: one allocation per wide node was a visible share
        // of the collapse (Q ≤ 2, so 4·Q ≤ 8).
        let mut kids = [0usize; 8];
        let root = &bin.nodes[at];
        if root.is_leaf() {
            kids[0] = at;
            return (kids, 1);
        }
        let mut len = 2;
        // Each child's surface area, computed once (the pick below compares them at every
        // opening), and whether it can be opened: 2 an inner node, 1 a mergeable one, 0 not.
        let mut areas = [0.0f32; 8];
        let mut inner = [0u8; 8];
        let c = root.index as usize;
        kids[..2].copy_from_slice(&[c, c + 1]);
        let look = |k: usize| {
            let n = &bin.nodes[k];
            match (n.is_leaf(), n.is_mergeable()) {
                (true, _) => (0.0, 0),
                (false, true) => (area(n), 1),
                (false, false) => (area(n), 2),
            }
        };
        (areas[0], inner[0]) = look(c);
        (areas[1], inner[1]) = look(c + 1);
        while len < (4 * Q).min(8) {
            // Open the inner child with the largest surface area (the last of equal ones,
            // as `Iterator::max_by` picks), a mergeable one when no other is left.
            let mut pick = None;
            for i in 0..len {
                let ahead = |p: usize| {
                    inner[i]
                        .cmp(&inner[p])
                        .then(areas[i].total_cmp(&areas[p]))
                        .is_ge()
                };
                if inner[i] > 0 && pick.is_none_or(ahead) {
                    pick = Some(i);
                }
            }
            let Some(i) = pick else { break };
            let c = bin.nodes[kids[i]].index as usize;
            kids[i] = c;
            kids[len] = c + 1;
            (areas[i], inner[i]) = look(c);
            (areas[len], inner[len]) = look(c + 1);
            len += 1;
        }
        (kids, len)
    }

    /// The primitives binary node `k` becomes a leaf of when the collapse does not open it:
    /// a leaf's own, or a mergeable node's subtree (one after another from its leftmost
    /// leaf's first); `None` for an inner node, which becomes a wide node.
    fn leaf_range(bin: &Bvh, k: usize) -> Option<(usize, usize)> {
        let n = &bin.nodes[k];
        if n.is_leaf() {
            return Some((n.index as usize, n.count as usize));
        }
        if !n.is_mergeable() {
            return None;
        }
        let mut at = k;
        while let Some(m) = bin.nodes.get(at).filter(|m| !m.is_leaf()) {
            at = m.index as usize;
        }
        let first = bin.nodes.get(at).map_or(0, |m| m.index as usize);
        Some((first, (n.count & !crate::bvh::MERGE) as usize))
    }

    /// Writes child `lane` of wide node `slot`: binary node `n`'s box and reference `r`.
    fn set_child(&mut self, slot: usize, lane: usize, n: &Node, r: u32) {
        let node = &mut self.nodes[slot];
        let (q, l) = (lane / 4, lane % 4);
        for axis in 0..3 {
            node.b[2 * axis][q][l] = n.lo[axis];
            node.b[2 * axis + 1][q][l] = n.hi[axis];
        }
        node.child[q][l] = r;
    }

    fn collapse(
        &mut self,
        bin: &Bvh,
        make_leaf: &mut impl FnMut(usize, usize) -> (usize, usize),
        at: usize,
    ) -> u32 {
        let (kids, len) = Self::open(bin, at);
        let slot = self.nodes.len();
        self.nodes.push(WideNode::EMPTY);
        for (lane, &k) in kids[..len].iter().enumerate() {
            let n = bin.nodes[k];
            let r = if let Some((first, count)) = Self::leaf_range(bin, k) {
                let (first, items) = make_leaf(first, count);
                debug_assert!((1..=MAX_ITEMS).contains(&items));
                leaf_child(first, items.clamp(1, MAX_ITEMS))
            } else {
                self.collapse(bin, make_leaf, k)
            };
            self.set_child(slot, lane, &n, r);
        }
        slot as u32
    }

    /// Visits, front to back, every leaf whose box meets `[t_min, *t_max]` (conservatively).
    /// `leaf(first_item, items, t_max)` tests the leaf's items, may lower `*t_max`, and
    /// returns true to stop (any-hit queries).
    ///
    /// Conservative slab test of a node's children (Ize 2013): the bit mask of the children
    /// the ray meets within `[t_min, t_max]`, and each child's entry distance. NaN-safe: a
    /// lane is NaN only for 0·∞ (origin on a slab plane, direction parallel to it), and
    /// maxps/minps then keep the accumulator, so that slab counts as inside.
    ///
    /// With `AVX` the 8-wide test uses 256-bit registers: only call it that way from a
    /// function compiled with `#[target_feature(enable = "avx")]` after checking the CPU.
    #[inline(always)]
    pub(crate) fn test_children<const AVX: bool>(
        node: &WideNode<Q>,
        ray: &BoxRay4,
        t_min: f32,
        t_max: f32,
    ) -> (u32, [f32; 8]) {
        let mut mask = 0u32;
        let mut d = [0.0f32; 8];
        #[cfg(target_arch = "x86_64")]
        if AVX && Q == 2 {
            use crate::simd::avx::F8;
            let mut near = F8::splat(t_min);
            let mut far = F8::splat(t_max);
            for a in 0..3 {
                let (ni, fi) = ray.slab[a];
                let (o, inv, inv_far) = (
                    F8::splat(ray.org[a]),
                    F8::splat(ray.inv[a]),
                    F8::splat(ray.inv_far[a]),
                );
                let lo = F8::load(node.b[ni].first_chunk::<2>().unwrap_or(&[[0.0; 4]; 2]));
                let hi = F8::load(node.b[fi].first_chunk::<2>().unwrap_or(&[[0.0; 4]; 2]));
                near = lo.sub(o).mul(inv).max_keep(near);
                far = hi.sub(o).mul(inv_far).min_keep(far);
            }
            mask = near.le_bits(far);
            d = near.to_array();
            return (mask, d);
        }
        for q in 0..Q {
            let mut near = F4::splat(t_min);
            let mut far = F4::splat(t_max);
            for a in 0..3 {
                let (ni, fi) = ray.slab[a];
                let lo = F4::load(&node.b[ni][q]);
                let hi = F4::load(&node.b[fi][q]);
                near = ((lo - ray.org4[a]) * ray.inv4[a]).max_keep(near);
                far = ((hi - ray.org4[a]) * ray.inv_far4[a]).min_keep(far);
            }
            mask |= near.le(far).bits() << (4 * q);
            d[4 * q..4 * q + 4].copy_from_slice(&near.to_array());
        }
        (mask, d)
    }

    /// Visits the leaves `ray` meets with `t_min ≤ t ≤ t_max`, nearest box first (closest-hit
    /// queries). `leaf(first, count, t_max)` tests a leaf, may lower `t_max` (boxes starting
    /// beyond it are then skipped) and returns true to end the walk.
    ///
    /// With `AVX`, as for [`WideBvh::test_children`].
    #[inline(always)]
    pub fn traverse<F, const AVX: bool>(&self, ray: &BoxRay4, t_min: f32, t_max: &mut f32, leaf: F)
    where
        F: FnMut(usize, usize, &mut f32) -> bool,
    {
        self.traverse_from::<F, AVX>(ROOT, ray, t_min, t_max, leaf);
    }

    /// [`WideBvh::traverse`] of the subtree under child reference `start` (a node or a leaf),
    /// as the walk from the root continues below it: where a packet walk leaves a ray alone.
    #[inline(always)]
    pub fn traverse_from<F, const AVX: bool>(
        &self,
        start: u32,
        ray: &BoxRay4,
        t_min: f32,
        t_max: &mut f32,
        mut leaf: F,
    ) where
        F: FnMut(usize, usize, &mut f32) -> bool,
    {
        let nodes = self.nodes.as_slice();
        if nodes.is_empty() {
            return;
        }
        let mut stack = Stack::<STACK_WIDE>::new();
        let mut cur = start;
        loop {
            if cur & LEAF != 0 {
                let (first, count) = leaf_items(cur);
                if leaf(first as usize, count as usize, t_max) {
                    return;
                }
            } else if let Some(node) = nodes.get(cur as usize) {
                let (mut mask, d) = Self::test_children::<AVX>(node, ray, t_min, *t_max);
                let children = node.child.as_flattened();
                let child = |lane: usize| children[lane];
                if mask != 0 {
                    let l0 = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    if mask == 0 {
                        // One child: no ordering, no stack (the common case deep down).
                        cur = child(l0);
                        continue;
                    }
                    let l1 = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let (c0, c1) = ((child(l0), d[l0]), (child(l1), d[l1]));
                    let (near_c, far_c) = if c1.1 < c0.1 { (c1, c0) } else { (c0, c1) };
                    if mask == 0 {
                        prefetch(nodes, far_c.0);
                        stack.push(far_c);
                        cur = near_c.0;
                        continue;
                    }
                    // More: sort by decreasing distance, push all but the nearest.
                    let mut hits = [(0u32, 0.0f32); 8];
                    hits[0] = far_c;
                    hits[1] = near_c;
                    let mut nh = 2;
                    while mask != 0 {
                        let lane = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let mut j = nh;
                        while j > 0 && hits[j - 1].1 < d[lane] {
                            hits[j] = hits[j - 1];
                            j -= 1;
                        }
                        hits[j] = (child(lane), d[lane]);
                        nh += 1;
                    }
                    for &h in &hits[..nh - 1] {
                        prefetch(nodes, h.0);
                        stack.push(h);
                    }
                    cur = hits[nh - 1].0;
                    continue;
                }
            }
            // Pop the next node that can still hold a hit closer than the current best.
            loop {
                let Some((n, t)) = stack.pop() else { return };
                if t <= *t_max {
                    cur = n;
                    break;
                }
            }
        }
    }

    /// Visits the leaves `ray` meets with `t_min ≤ t ≤ t_max`, in no particular order (any-hit
    /// queries: shadow rays), until `leaf(first, count, node)` returns true. Without a
    /// closest hit to approach there is nothing to gain from visiting near boxes first, so
    /// the children a node test admits are pushed as they come: no sort, and no distance on
    /// the stack. With `TRACK`, `node` is the index of the node holding the leaf (carried in
    /// the stack entries' unused distance word; [`WideBvh::leaf_ref`] makes it a parent
    /// reference), else [`NONE`].
    ///
    /// With `AVX`, as for [`WideBvh::test_children`].
    #[inline(always)]
    pub fn traverse_any<F, const AVX: bool, const TRACK: bool>(
        &self,
        ray: &BoxRay4,
        t_min: f32,
        t_max: f32,
        mut leaf: F,
    ) where
        F: FnMut(usize, usize, u32) -> bool,
    {
        let nodes = self.nodes.as_slice();
        if nodes.is_empty() {
            return;
        }
        let mut stack = Stack::<STACK_WIDE>::new();
        let mut cur = ROOT;
        let mut parent = NONE;
        loop {
            if cur & LEAF != 0 {
                let (first, count) = leaf_items(cur);
                if leaf(first as usize, count as usize, parent) {
                    return;
                }
            } else if let Some(node) = nodes.get(cur as usize) {
                let (mut mask, _) = Self::test_children::<AVX>(node, ray, t_min, t_max);
                if mask != 0 {
                    let children = node.child.as_flattened();
                    let up = if TRACK { f32::from_bits(cur) } else { 0.0 };
                    if TRACK {
                        parent = cur;
                    }
                    cur = children[mask.trailing_zeros() as usize];
                    mask &= mask - 1;
                    while mask != 0 {
                        let c = children[mask.trailing_zeros() as usize];
                        prefetch(nodes, c);
                        stack.push((c, up));
                        mask &= mask - 1;
                    }
                    continue;
                }
            }
            let Some((n, up)) = stack.pop() else { return };
            cur = n;
            if TRACK {
                parent = up.to_bits();
            }
        }
    }

    /// The parent reference (node index · 8 + slot) of the leaf of items `first..first +
    /// count` under node `node`, or [`NONE`] if that node holds no such leaf.
    pub fn leaf_ref(&self, node: u32, first: usize, count: usize) -> u32 {
        let want = leaf_child(first, count);
        self.nodes
            .get(node as usize)
            .and_then(|n| n.child.as_flattened().iter().position(|&c| c == want))
            .map_or(NONE, |slot| node << 3 | slot as u32)
    }

    /// Whether [`WideBvh::traverse_any`] of `ray` over `[t_min, t_max]`
    /// reaches the child box that parent reference `parent` (node index · 8 + slot) names.
    ///
    /// One node test suffices: every box above a child contains it (parents are the unions
    /// of their children's boxes), and the slab test is monotone in the planes (rounded
    /// subtraction and multiplication are monotone, and `max_keep`/`min_keep` only skip the
    /// NaN of an origin on a plane with a zero direction component, where the child's own
    /// slab is then either the same NaN or an unreachable ±∞), so a ray whose test admits a
    /// box is admitted by all the boxes above it. A walk visits a leaf exactly when every
    /// box on its path admits the ray, in whatever order it goes.
    #[inline(always)]
    pub fn admits<const AVX: bool>(
        &self,
        parent: u32,
        ray: &BoxRay4,
        t_min: f32,
        t_max: f32,
    ) -> bool {
        match self.nodes.get((parent >> 3) as usize) {
            Some(node) => {
                Self::test_children::<AVX>(node, ray, t_min, t_max).0 >> (parent & 7) & 1 != 0
            }
            None => false,
        }
    }
}

/// Asks the memory system for inner node `c` (a pushed child, tested only after the rest
/// of the walk above it): leaf references are left alone.
#[inline(always)]
fn prefetch<const Q: usize>(nodes: &[WideNode<Q>], c: u32) {
    #[cfg(target_arch = "x86_64")]
    if c & LEAF == 0 {
        if let Some(n) = nodes.get(c as usize) {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let p = (n as *const WideNode<Q>).cast::<i8>();
            for off in (0..size_of::<WideNode<Q>>()).step_by(64) {
                // SAFETY: a prefetch never faults; the address is inside the node.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(off)) };
            }
        }
    }
}

/// The child reference of the leaf of items `first..first + count` (1 to 8): the inverse of
/// [`leaf_items`].
#[inline(always)]
pub(crate) fn leaf_child(first: usize, count: usize) -> u32 {
    LEAF | (first as u32) << 3 | ((count as u32).wrapping_sub(1) & 7)
}

/// The items of the leaf that child reference `c` (with [`LEAF`] set) points to: the first
/// item and how many (1 to 8).
#[inline(always)]
pub(crate) fn leaf_items(c: u32) -> (u32, u32) {
    ((c & !LEAF) >> 3, (c & 7) + 1)
}

/// A bundle of rays (one pixel's samples) as intervals, for a slab test that is
/// conservative for every ray of the bundle at once (interval arithmetic over the origins and
/// the reciprocal directions, Boulos et al. 2006).
///
/// On an axis where every ray's direction has the same sign and a finite reciprocal, the
/// bundle's entry distance into a slab is bounded below by the smallest of the four products
/// of the interval ends, and its exit distance above by the largest. Rounding is monotone, so
/// these bounds hold for the distances [`WideBvh::traverse`] computes for each ray, not only
/// for the exact ones: a box that test reaches for any ray of the bundle, this one reaches
/// too. An axis where the signs differ, or a component is zero, constrains nothing.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BeamRay {
    axes: [BeamAxis; 3],
    /// How many entries of `axes` are used.
    len: usize,
    /// No ray of the bundle is queried beyond this t (shadow rays toward a point light stop
    /// at it): leaves that start further are not gathered.
    t_far: f32,
}

/// Folds eight rays, mapped through `m` if given, into the running lane bounds of
/// [`BeamRay::of_lanes_avx`] (origins' coordinates in entries 0 to 2, directions' in 3 to
/// 5). False when one of them is unusable: without `m`, not valid for the traversal (`x·0`
/// is 0 exactly when `x` is finite, and a direction needs a non-zero component, as
/// `accel::valid` decides); with `m`, a mapped coordinate that is not finite.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn bound_eight(
    eight: &[crate::ray::Ray; 8],
    m: Option<&glam::Affine3A>,
    lo: &mut [crate::simd::avx::F8; 6],
    hi: &mut [crate::simd::avx::F8; 6],
) -> bool {
    use crate::simd::avx::{object_lanes, F8};
    let zero = F8::splat(0.0);
    let (o, d) = F8::transpose_rays(eight);
    let (o, d) = match m {
        Some(m) => object_lanes(m, &o, &d),
        None => (o, d),
    };
    let finite = (o[0].mul(zero).add(d[0].mul(zero)).eq(zero))
        .and(o[1].mul(zero).add(d[1].mul(zero)).eq(zero))
        .and(o[2].mul(zero).add(d[2].mul(zero)).eq(zero));
    let usable = if m.is_some() {
        finite
    } else {
        finite.and(d[0].ne(zero).or(d[1].ne(zero)).or(d[2].ne(zero)))
    };
    for a in 0..3 {
        lo[a] = o[a].min_keep(lo[a]);
        hi[a] = o[a].max_keep(hi[a]);
        lo[a + 3] = d[a].min_keep(lo[a + 3]);
        hi[a + 3] = d[a].max_keep(hi[a + 3]);
    }
    usable.bits() == 0xff
}

/// The componentwise smallest and largest origins and directions of a bundle's rays.
#[derive(Clone, Copy, Debug)]
struct RayBounds {
    o_lo: Vec3A,
    o_hi: Vec3A,
    d_lo: Vec3A,
    d_hi: Vec3A,
}

impl RayBounds {
    const EMPTY: RayBounds = RayBounds {
        o_lo: Vec3A::INFINITY,
        o_hi: Vec3A::NEG_INFINITY,
        d_lo: Vec3A::INFINITY,
        d_hi: Vec3A::NEG_INFINITY,
    };
}

#[derive(Clone, Copy, Debug, Default)]
struct BeamAxis {
    /// Rows of `WideNode::b` with the near and the far planes (as in [`BoxRay4`]).
    near_row: usize,
    far_row: usize,
    org: [f32; 2],
    inv: [f32; 2],
    inv_far: [f32; 2],
}

impl BeamRay {
    /// The bundle of the rays `origin + t·dir` in `rays`, or `None` when no axis constrains
    /// it (then every box would pass and a bundle gains nothing). The reciprocals' ends are
    /// those of the reciprocals [`BoxRay4::new`] computes: IEEE division is correctly rounded,
    /// so `1/d` is monotone, and on an axis whose directions share one sign (the only axes
    /// used) the smallest and largest reciprocals are those of the largest and smallest
    /// direction components; two divisions an axis instead of one a ray.
    pub fn new(rays: &[crate::ray::Ray]) -> Option<BeamRay> {
        let mut b = RayBounds::EMPTY;
        for r in rays {
            let (o, d) = (Vec3A::from(r.origin), Vec3A::from(r.dir));
            b.o_lo = b.o_lo.min(o);
            b.o_hi = b.o_hi.max(o);
            b.d_lo = b.d_lo.min(d);
            b.d_hi = b.d_hi.max(d);
        }
        BeamRay::from_bounds(&b)
    }

    /// [`BeamRay::new`] of `rays` if every one is valid for the traversal (finite origin,
    /// finite non-zero direction, as `accel::valid` decides), else `Err(())`: the check and
    /// the bounds in one pass, eight rays at a time in AVX lanes. The bounds are those
    /// `new` finds but for the sign of a zero end (min and max of +0 and −0 depend on the
    /// order), which no comparison of the bundle's tests tells apart.
    ///
    /// Only call it from code compiled with AVX (see [`crate::simd::avx`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::result_unit_err)]
    pub fn of_valid_avx(rays: &[crate::ray::Ray]) -> Result<Option<BeamRay>, ()> {
        BeamRay::of_lanes_avx(rays, None)
    }

    /// [`BeamRay::new`] of `rays` mapped through `m` (as `Affine3A::transform_point3` and
    /// `transform_vector3` map each one) if every mapped origin and direction is finite,
    /// else `Err(())` (then `new` of the mapped rays decides). The rays themselves must be
    /// valid ([`BeamRay::of_valid_avx`]). Bounds as in `of_valid_avx`.
    ///
    /// Only call it from code compiled with AVX (see [`crate::simd::avx`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::result_unit_err)]
    pub fn of_mapped_avx(
        rays: &[crate::ray::Ray],
        m: &glam::Affine3A,
    ) -> Result<Option<BeamRay>, ()> {
        BeamRay::of_lanes_avx(rays, Some(m))
    }

    /// [`BeamRay::of_valid_avx`] (`m` = `None`: the rays must be valid for the traversal) or
    /// [`BeamRay::of_mapped_avx`] (the mapped rays must be finite).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn of_lanes_avx(
        rays: &[crate::ray::Ray],
        m: Option<&glam::Affine3A>,
    ) -> Result<Option<BeamRay>, ()> {
        use crate::simd::avx::F8;
        let Some(&first) = rays.first() else {
            return Ok(None);
        };
        let mut lo = [F8::splat(f32::INFINITY); 6];
        let mut hi = [F8::splat(f32::NEG_INFINITY); 6];
        let mut chunks = rays.chunks_exact(8);
        for eight in &mut chunks {
            let eight = <&[crate::ray::Ray; 8]>::try_from(eight).map_err(|_| ())?;
            if !bound_eight(eight, m, &mut lo, &mut hi) {
                return Err(());
            }
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            // The last few rays, padded with copies of the first (which change no bound).
            let mut pad = [first; 8];
            pad[..rest.len()].copy_from_slice(rest);
            if !bound_eight(&pad, m, &mut lo, &mut hi) {
                return Err(());
            }
        }
        let b = RayBounds {
            o_lo: Vec3A::new(lo[0].hmin(), lo[1].hmin(), lo[2].hmin()),
            o_hi: Vec3A::new(hi[0].hmax(), hi[1].hmax(), hi[2].hmax()),
            d_lo: Vec3A::new(lo[3].hmin(), lo[4].hmin(), lo[5].hmin()),
            d_hi: Vec3A::new(hi[3].hmax(), hi[4].hmax(), hi[5].hmax()),
        };
        Ok(BeamRay::from_bounds(&b))
    }

    /// The bundle of rays whose origins and directions lie in `b` (see [`BeamRay::new`]).
    #[inline(always)]
    fn from_bounds(b: &RayBounds) -> Option<BeamRay> {
        let RayBounds {
            o_lo,
            o_hi,
            d_lo,
            d_hi,
        } = *b;
        let (i_lo, i_hi) = (Vec3A::ONE / d_hi, Vec3A::ONE / d_lo);
        let mut axes = [BeamAxis::default(); 3];
        let mut len = 0;
        for a in 0..3 {
            // One sign throughout, zero excluded (either zero has an infinite reciprocal),
            // and finite reciprocals (a tiny component's overflows); origins finite. The rays
            // must be finite (`prepare_beam` checks its rays first): min and max can skip a NaN.
            let same_sign =
                (d_lo[a] > 0.0 || d_hi[a] < 0.0) && i_lo[a].is_finite() && i_hi[a].is_finite();
            if !same_sign || !o_lo[a].is_finite() || !o_hi[a].is_finite() {
                continue;
            }
            let (near_row, far_row) = if i_hi[a] < 0.0 {
                (2 * a + 1, 2 * a)
            } else {
                (2 * a, 2 * a + 1)
            };
            axes[len] = BeamAxis {
                near_row,
                far_row,
                org: [o_lo[a], o_hi[a]],
                inv: [i_lo[a], i_hi[a]],
                // Multiplying by the same positive constant keeps the order: these are the
                // ends of the rays' far reciprocals.
                inv_far: [
                    i_lo[a] * crate::bvh::FAR_SCALE,
                    i_hi[a] * crate::bvh::FAR_SCALE,
                ],
            };
            len += 1;
        }
        (len > 0).then_some(BeamRay {
            axes,
            len,
            t_far: f32::INFINITY,
        })
    }

    /// The bundle with its rays queried only up to `t_far` (at least every query's t_max).
    pub fn with_far(self, t_far: f32) -> BeamRay {
        BeamRay { t_far, ..self }
    }
}

/// A leaf gathered by [`WideBvh::beam_leaves`]: a lower bound of the bundle's entry distance
/// and the leaf's items.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BeamLeaf {
    pub near: f32,
    pub first: u32,
    pub count: u32,
}

impl<const Q: usize> WideBvh<Q> {
    /// Every leaf that [`WideBvh::traverse`] could visit for some ray of the bundle (with any
    /// `t_min ≥ 0` and `t_max` up to the bundle's far end), appended to `out` as
    /// [`BeamLeaf`]s in no particular order. Returns
    /// false, with an unspecified part of them appended, when there would be more than `cap`
    /// (the caller then falls back to single rays).
    ///
    /// With `AVX`, only call it from code compiled with AVX (as for `traverse`).
    #[inline(always)]
    pub fn beam_leaves<const AVX: bool>(
        &self,
        beam: &BeamRay,
        out: &mut Vec<BeamLeaf>,
        cap: usize,
    ) -> bool {
        let nodes = self.nodes.as_slice();
        if nodes.is_empty() {
            return true;
        }
        let axes = beam.axes.get(..beam.len).unwrap_or_default();
        let limit = out.len() + cap;
        let mut stack = Stack::<STACK_WIDE>::new();
        let mut cur = 0u32;
        loop {
            if cur & LEAF != 0 {
                return false; // a root leaf: not produced by `from_binary` for > 1 item
            }
            if let Some(node) = nodes.get(cur as usize) {
                let mut mask = 0u32;
                let mut d = [0.0f32; 8];
                #[cfg(target_arch = "x86_64")]
                if AVX && Q == 2 {
                    use crate::simd::avx::F8;
                    let mut near = F8::splat(0.0);
                    let mut far = F8::splat(beam.t_far);
                    for ax in axes {
                        let row = |r: usize| {
                            F8::load(node.b[r].first_chunk::<2>().unwrap_or(&[[0.0; 4]; 2]))
                        };
                        let (lo, hi) = (row(ax.near_row), row(ax.far_row));
                        let (o0, o1) = (F8::splat(ax.org[0]), F8::splat(ax.org[1]));
                        let (i0, i1) = (F8::splat(ax.inv[0]), F8::splat(ax.inv[1]));
                        let (f0, f1) = (F8::splat(ax.inv_far[0]), F8::splat(ax.inv_far[1]));
                        let (a, b) = (lo.sub(o1), lo.sub(o0));
                        let n = a
                            .mul(i0)
                            .min_keep(a.mul(i1))
                            .min_keep(b.mul(i0).min_keep(b.mul(i1)));
                        near = n.max_keep(near);
                        let (a, b) = (hi.sub(o0), hi.sub(o1));
                        let f = a
                            .mul(f0)
                            .max_keep(a.mul(f1))
                            .max_keep(b.mul(f0).max_keep(b.mul(f1)));
                        far = f.min_keep(far);
                    }
                    mask = near.le_bits(far);
                    d = near.to_array();
                }
                for q in 0..if AVX && cfg!(target_arch = "x86_64") && Q == 2 {
                    0
                } else {
                    Q
                } {
                    let mut near = F4::splat(0.0);
                    let mut far = F4::splat(beam.t_far);
                    for ax in axes {
                        let lo = F4::load(&node.b[ax.near_row][q]);
                        let hi = F4::load(&node.b[ax.far_row][q]);
                        let (o0, o1) = (F4::splat(ax.org[0]), F4::splat(ax.org[1]));
                        let (i0, i1) = (F4::splat(ax.inv[0]), F4::splat(ax.inv[1]));
                        let (f0, f1) = (F4::splat(ax.inv_far[0]), F4::splat(ax.inv_far[1]));
                        let (a, b) = (lo - o1, lo - o0);
                        let n = (a * i0)
                            .min_keep(a * i1)
                            .min_keep((b * i0).min_keep(b * i1));
                        near = n.max_keep(near);
                        let (a, b) = (hi - o0, hi - o1);
                        let f = (a * f0)
                            .max_keep(a * f1)
                            .max_keep((b * f0).max_keep(b * f1));
                        far = f.min_keep(far);
                    }
                    mask |= near.le(far).bits() << (4 * q);
                    d[4 * q..4 * q + 4].copy_from_slice(&near.to_array());
                }
                let children = node.child.as_flattened();
                while mask != 0 {
                    let lane = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let c = children[lane];
                    if c & LEAF != 0 {
                        if out.len() >= limit {
                            return false;
                        }
                        let (first, count) = leaf_items(c);
                        out.push(BeamLeaf {
                            near: d[lane],
                            first,
                            count,
                        });
                    } else {
                        stack.push((c, 0.0));
                    }
                }
            }
            let Some((n, _)) = stack.pop() else {
                return true;
            };
            cur = n;
        }
    }
}

/// A ray prepared for the 4-wide slab test, broadcast to four lanes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoxRay4 {
    pub(crate) org: [f32; 3],
    pub(crate) inv: [f32; 3],
    pub(crate) inv_far: [f32; 3],
    org4: [F4; 3],
    inv4: [F4; 3],
    /// `inv4 · (1 + 2γ(3))`: far distances computed with it are the conservative ones of
    /// Ize 2013 without a multiply per node.
    inv_far4: [F4; 3],
    /// Per axis, the rows of `Node4::b` holding the near and the far planes.
    pub(crate) slab: [(usize, usize); 3],
}

impl BoxRay4 {
    /// Prepares `origin + t·dir` (any length; zero components allowed).
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3) -> BoxRay4 {
        // One 4-wide division for the three reciprocals.
        let inv = Vec3::from(glam::Vec3A::ONE / glam::Vec3A::from(dir));
        let inv_far = inv * crate::bvh::FAR_SCALE;
        BoxRay4 {
            org: origin.to_array(),
            inv: inv.to_array(),
            inv_far: inv_far.to_array(),
            org4: std::array::from_fn(|a| F4::splat(origin[a])),
            inv4: std::array::from_fn(|a| F4::splat(inv[a])),
            inv_far4: std::array::from_fn(|a| F4::splat(inv[a] * crate::bvh::FAR_SCALE)),
            slab: std::array::from_fn(|a| {
                if inv[a].is_sign_negative() {
                    (2 * a + 1, 2 * a)
                } else {
                    (2 * a, 2 * a + 1)
                }
            }),
        }
    }
}

/// Stack bound: at most 7 entries are pushed per level, and a wide tree is no deeper than
/// the binary one it was collapsed from.
pub(crate) const STACK_WIDE: usize = 7 * crate::bvh::STACK;

fn area(n: &Node) -> f32 {
    Aabb::new(Vec3::from(n.lo), Vec3::from(n.hi)).surface_area()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::BuildParams;
    use crate::testing::uniforms;

    fn node(lo: [f32; 3], hi: [f32; 3]) -> Bvh4 {
        // One child in lane 0, a leaf of one item.
        let mut n = Node4::EMPTY;
        for a in 0..3 {
            n.b[2 * a][0][0] = lo[a];
            n.b[2 * a + 1][0][0] = hi[a];
        }
        n.child[0][0] = LEAF;
        Bvh4 {
            nodes: vec![n],
            bounds: Aabb::new(Vec3::from(lo), Vec3::from(hi)),
        }
    }

    /// Whether the ray segment reaches the leaf.
    fn reached(b: &Bvh4, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> bool {
        let mut tm = t_max;
        let mut got = false;
        b.traverse::<_, false>(&BoxRay4::new(o, d), t_min, &mut tm, |_, _, _| {
            got = true;
            false
        });
        got
    }

    #[test]
    fn slab_hits_and_misses() {
        let b = node([-1.0; 3], [1.0; 3]);
        // From z = 5 towards −z: enters the box at z = 1, t = 4.
        let (o, d) = (Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, -1.0));
        assert!(reached(&b, o, d, 0.0, f32::INFINITY));
        // The segment ends before the box, or starts after it (exit at t = 6).
        assert!(!reached(&b, o, d, 0.0, 3.99));
        assert!(!reached(&b, o, d, 6.01, f32::INFINITY));
        // Touching counts: the segment ends exactly at the entry.
        assert!(reached(&b, o, d, 0.0, 4.0));
        // A parallel ray outside the x slab.
        assert!(!reached(
            &b,
            Vec3::new(2.0, 0.0, 5.0),
            d,
            0.0,
            f32::INFINITY
        ));
    }

    #[test]
    fn slab_origin_on_plane_with_zero_direction_counts_as_inside() {
        // Origin exactly on x = −1 and on x = +1, direction with dx = 0 (and −0): 0·∞ = NaN
        // must not reject the box.
        let b = node([-1.0; 3], [1.0; 3]);
        for x in [-1.0, 1.0] {
            for dx in [0.0, -0.0] {
                let (o, d) = (Vec3::new(x, 0.0, 5.0), Vec3::new(dx, 0.0, -1.0));
                assert!(reached(&b, o, d, 0.0, f32::INFINITY), "x {x} dx {dx}");
            }
        }
    }

    /// The lane pass of `of_valid_avx` against `BeamRay::new` and `accel::valid`'s rule.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn lane_bundles_match() {
        let fields = |b: &BeamRay| {
            let axes: Vec<_> = b.axes[..b.len]
                .iter()
                .map(|a| (a.near_row, a.far_row, a.org, a.inv, a.inv_far))
                .collect();
            (axes, b.t_far)
        };
        let mut next = uniforms(0x9e37_79b9_7f4a_7c15);
        for n in 1..=27 {
            for case in 0..20 {
                let signs = Vec3::new(1.0, if case % 3 == 0 { 1.0 } else { -1.0 }, -1.0);
                let mut rays: Vec<crate::ray::Ray> = (0..n)
                    .map(|_| {
                        let o = Vec3::new(next(), next(), next()) * 20.0 - 10.0;
                        let d = (Vec3::new(next(), next(), next()) + 1e-3) * signs;
                        crate::ray::Ray::new(o, d)
                    })
                    .collect();
                if case % 4 == 1 {
                    // One ray with a zero component: its axis constrains nothing.
                    rays[(case * 7) % n].dir.x = 0.0;
                }
                let lanes = BeamRay::of_valid_avx(&rays).expect("valid rays");
                match (lanes, BeamRay::new(&rays)) {
                    (Some(a), Some(b)) => {
                        assert_eq!(fields(&a), fields(&b), "{n} rays, case {case}")
                    }
                    (a, b) => assert_eq!(a.is_none(), b.is_none(), "{n} rays, case {case}"),
                }
                // The same rays in an instance's object space (a sheared, scaled, turned
                // and moved one), against `new` of the rays mapped one by one.
                let m = glam::Affine3A::from_cols(
                    Vec3A::new(0.5, 0.1, -0.2),
                    Vec3A::new(0.3, -2.0, 0.05),
                    Vec3A::new(0.0, 0.4, 1.5),
                    Vec3A::new(3.0, -1.0, 0.25 * case as f32),
                );
                let mapped: Vec<crate::ray::Ray> = rays
                    .iter()
                    .map(|r| {
                        crate::ray::Ray::new(
                            m.transform_point3(r.origin),
                            m.transform_vector3(r.dir),
                        )
                    })
                    .collect();
                let lanes = BeamRay::of_mapped_avx(&rays, &m).expect("finite mapped rays");
                match (lanes, BeamRay::new(&mapped)) {
                    (Some(a), Some(b)) => assert_eq!(fields(&a), fields(&b), "{n} mapped, {case}"),
                    (a, b) => assert_eq!(a.is_none(), b.is_none(), "{n} mapped, case {case}"),
                }
                // A map that overflows one ray's origin: the lanes leave it to `new`.
                let mut far = rays.clone();
                far[(case + 3) % n].origin.x = 3e38;
                let huge = glam::Affine3A::from_scale(Vec3::splat(4.0));
                assert!(
                    BeamRay::of_mapped_avx(&far, &huge).is_err(),
                    "{n} rays, case {case}"
                );
                // Any one unusable ray, wherever it sits (a full group of eight or the
                // padded rest), makes the whole bundle unusable.
                let k = (case * 5 + n) % n;
                for bad in [
                    crate::ray::Ray::new(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Z),
                    crate::ray::Ray::new(Vec3::new(0.0, f32::INFINITY, 0.0), Vec3::Z),
                    crate::ray::Ray::new(Vec3::ZERO, Vec3::new(0.0, 0.0, f32::NEG_INFINITY)),
                    crate::ray::Ray::new(Vec3::ONE, Vec3::ZERO),
                ] {
                    let mut with = rays.clone();
                    with[k] = bad;
                    assert!(
                        BeamRay::of_valid_avx(&with).is_err(),
                        "{n} rays, bad at {k}"
                    );
                }
            }
        }
        assert!(matches!(BeamRay::of_valid_avx(&[]), Ok(None)));
    }

    #[test]
    fn lane_bundles_are_the_scalar_bundles() {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::wide_simd() {
            // SAFETY: the CPU has AVX.
            unsafe { lane_bundles_match() }
        }
    }

    #[test]
    fn beam_reciprocal_ends_are_those_of_the_rays() {
        // Directions of one sign per axis (and on one axis both signs, or a zero, which
        // leave it unused): the bundle's reciprocal ends are exactly the smallest and
        // largest of the rays' own reciprocals, as `BoxRay4::new` computes them.
        let mut next = uniforms(0x2545_f491_4f6c_dd1du64);
        for case in 0..200 {
            let signs = Vec3::new(1.0, -1.0, if case % 2 == 0 { 1.0 } else { -1.0 });
            let rays: Vec<crate::ray::Ray> = (0..16)
                .map(|k| {
                    let mut d = (Vec3::new(next(), next(), next()) * 7.0 + 1e-3) * signs;
                    if case % 5 == 0 && k == 3 {
                        d.y = if case % 10 == 0 { 0.0 } else { 2.0 };
                    }
                    crate::ray::Ray::new(Vec3::new(next(), next(), next()), d)
                })
                .collect();
            let beam = BeamRay::new(&rays).expect("x and z always constrain");
            let used: Vec<usize> = beam.axes[..beam.len]
                .iter()
                .map(|a| a.near_row / 2)
                .collect();
            assert_eq!(used.contains(&1), case % 5 != 0, "case {case}");
            for ax in &beam.axes[..beam.len] {
                let a = ax.near_row / 2;
                let inv = rays.iter().map(|r| BoxRay4::new(r.origin, r.dir).inv[a]);
                let lo = inv.clone().fold(f32::INFINITY, f32::min);
                let hi = inv.fold(f32::NEG_INFINITY, f32::max);
                assert_eq!(ax.inv, [lo, hi], "case {case} axis {a}");
                assert_eq!(
                    ax.inv_far,
                    [lo * crate::bvh::FAR_SCALE, hi * crate::bvh::FAR_SCALE]
                );
                assert_eq!((ax.near_row % 2 == 1), hi < 0.0);
            }
        }
    }

    #[test]
    fn node4_is_two_cache_lines() {
        assert_eq!(std::mem::size_of::<Node4>(), 128);
        assert_eq!(std::mem::size_of::<WideNode<2>>(), 256);
    }

    #[test]
    fn collapse_keeps_every_primitive_once() {
        let tris: Vec<([Vec3; 3], u32)> = (0..1000u32)
            .map(|i| {
                let p = Vec3::new((i % 10) as f32, ((i / 10) % 10) as f32, (i / 100) as f32);
                ([p, p + Vec3::X * 0.5, p + Vec3::Y * 0.5], i)
            })
            .collect();
        let boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t.0)).collect();
        let bin = Bvh::build(&boxes, BuildParams::TRIANGLES);
        let mut ranges = Vec::new();
        let b4 = Bvh4::from_binary(&bin, |first, count| {
            ranges.push((first, count));
            (first, count)
        });
        // Every primitive in exactly one leaf, and every leaf reachable from the nodes.
        let mut seen = vec![0; tris.len()];
        for &(first, count) in &ranges {
            assert!((1..=MAX_ITEMS).contains(&count));
            for k in first..first + count {
                seen[bin.order[k] as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
        let leaf_refs = b4
            .nodes
            .iter()
            .flat_map(|n| n.child.into_iter().flatten())
            .filter(|&c| c != NONE && c & LEAF != 0)
            .count();
        assert_eq!(leaf_refs, ranges.len());
        // Fewer nodes than the binary tree: each 4-wide node replaces about three.
        assert!(
            b4.nodes.len() * 2 < bin.nodes.len(),
            "{} vs {}",
            b4.nodes.len(),
            bin.nodes.len()
        );
    }

    #[test]
    fn mergeable_nodes_fill_free_slots_and_stay_leaves_elsewhere() {
        // Six nearly coincident boxes: one leaf of two packets costs less than a split, so
        // the binary root is a mergeable node, and the wide root, with slots to spare, takes
        // both halves as leaves of one packet each.
        let six: Vec<Aabb> = (0..6)
            .map(|k| Aabb::new(Vec3::splat(k as f32 * 0.01), Vec3::splat(10.0)))
            .collect();
        let bin = Bvh::build(&six, BuildParams::TRIANGLES);
        assert!(bin.nodes[0].is_mergeable());
        assert_eq!(Bvh8::leaf_range(&bin, 0), Some((0, 6)));
        let (kids, len) = Bvh8::open(&bin, 0);
        assert_eq!(len, 2);
        let halves: Vec<_> = kids[..2].iter().map(|&k| bin.nodes[k]).collect();
        assert!(
            halves.iter().all(|n| n.is_leaf() && n.count <= 4),
            "{halves:?}"
        );

        // Clusters of nearly coincident boxes, scattered: the walk over every wide node
        // finds mergeable nodes both opened (where slots were free) and kept whole (where
        // none was), a wide node with a free slot never keeps an openable child, and every
        // leaf holds at most a leaf's primitives.
        let mut next = uniforms(0x9e37_79b9_7f4a_7c15u64);
        let mut boxes = Vec::new();
        for _ in 0..400 {
            let c = Vec3::new(next(), next(), next()) * 100.0;
            for _ in 0..5 + (next() * 4.0) as usize {
                let p = c + Vec3::new(next(), next(), next()) * 0.01;
                boxes.push(Aabb::new(p, p + Vec3::ONE));
            }
        }
        let bin = Bvh::build(&boxes, BuildParams::TRIANGLES);
        let mut kept = 0;
        let mut is_kid = vec![false; bin.nodes.len()];
        let mut todo = vec![0usize];
        while let Some(at) = todo.pop() {
            let (kids, len) = Bvh8::open(&bin, at);
            for &k in &kids[..len] {
                match Bvh8::leaf_range(&bin, k) {
                    Some((_, count)) => {
                        assert!((1..=8).contains(&count), "leaf of {count}");
                        assert!(len == 8 || bin.nodes[k].is_leaf(), "free slot left at {at}");
                        kept += bin.nodes[k].is_mergeable() as u32;
                    }
                    None => todo.push(k),
                }
            }
            for &k in &kids[..len] {
                is_kid[k] = true;
            }
        }
        let mergeable = bin.nodes.iter().filter(|n| n.is_mergeable());
        let opened = mergeable.filter(|n| is_kid[n.index as usize]).count();
        assert!(kept > 0 && opened > 0, "{kept} kept whole, {opened} opened");
    }

    #[test]
    fn parallel_collapse_is_the_serial_one() {
        // Scattered boxes of varied sizes, enough for the parallel path, and a small set
        // that takes the serial one; leaves become runs of up to three items, as meshes'
        // become runs of four triangles.
        let mut next = uniforms(0x2545_f491_4f6c_dd1du64);
        // The last set adds two boxes far from the rest, which the root's wide node takes
        // as a leaf of its own: a leaf among the parts the parallel collapse places.
        for (n, outliers) in [(300usize, 0usize), (60_000, 0), (60_000, 2)] {
            let mut boxes: Vec<Aabb> = (0..n)
                .map(|_| {
                    let p = Vec3::new(next(), next(), next()) * 100.0;
                    Aabb::new(p, p + Vec3::new(next(), next(), next()) * 3.0)
                })
                .collect();
            for k in 0..outliers {
                let p = Vec3::splat(1e5 + k as f32);
                boxes.push(Aabb::new(p, p + Vec3::ONE));
            }
            let bin = Bvh::build(&boxes, BuildParams::TRIANGLES);
            assert_eq!(
                bin.nodes.len() >= PARALLEL_COLLAPSE_MIN,
                n > 1000,
                "{}",
                bin.nodes.len()
            );
            let runs_of = |first: usize, count: usize, out: &mut Vec<(usize, usize)>| {
                for at in (first..first + count).step_by(3) {
                    out.push((at, (first + count - at).min(3)));
                }
            };
            let mut serial_runs = Vec::new();
            let serial = Bvh8::from_binary(&bin, |first, count| {
                let start = serial_runs.len();
                runs_of(first, count, &mut serial_runs);
                (start, serial_runs.len() - start)
            });
            let (parallel, runs) = Bvh8::from_binary_runs(&bin, runs_of);
            assert_eq!(runs, serial_runs);
            assert_eq!(parallel.nodes.len(), serial.nodes.len());
            for (a, b) in parallel.nodes.iter().zip(&serial.nodes) {
                assert_eq!(a.child, b.child);
                assert_eq!(
                    a.b.map(|r| r.map(|q| q.map(f32::to_bits))),
                    b.b.map(|r| r.map(|q| q.map(f32::to_bits)))
                );
            }
            assert_eq!(parallel.bounds, serial.bounds);
            let root_leaves = parallel.nodes[0].child.as_flattened().iter();
            let root_leaves = root_leaves.filter(|&&c| c != NONE && c & LEAF != 0).count();
            assert_eq!(
                root_leaves > 0,
                outliers > 0,
                "{root_leaves} leaves at the root"
            );
        }
    }
}
