//! Bounding volume hierarchies, build side: axis-aligned boxes and a binned-SAH builder that
//! knows only boxes, producing a flat binary tree of 32-byte nodes with adjacent children.
//! Both levels of the scene's two-level BVH (triangles of one mesh, instances of the scene)
//! are built here and then collapsed into wide trees for traversal (`crate::bvh::wide`).

#[cfg(target_arch = "x86_64")]
pub(crate) mod packet;
pub(crate) mod wide;

use std::mem::MaybeUninit;

use glam::{Affine3A, BVec4A, IVec4, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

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

/// One BVH node, 32 bytes. Inner nodes have two children stored next to each other at
/// `index` and `index + 1`, so one cache line holds both boxes tested at a visit; their
/// `count` is 0, or [`MERGE`] with the subtree's primitive count. Leaves hold `count`
/// primitives starting at `index` in the primitive order of the BVH.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct Node {
    pub lo: [f32; 3],
    pub index: u32,
    pub hi: [f32; 3],
    pub count: u32,
}

/// `count` flag of a mergeable inner node: the SAH would rather have made its subtree one
/// leaf, and split it only so that a wide node with a free slot can take both halves (see
/// `subtree`). The low bits hold the subtree's primitive count, at most `max_leaf`.
pub(crate) const MERGE: u32 = 1 << 31;

impl Node {
    /// Whether this is a leaf (else an inner node, mergeable or not).
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count != 0 && self.count & MERGE == 0
    }

    /// Whether this is a mergeable inner node: its subtree may be taken as one leaf of
    /// `count & !MERGE` primitives, which lie one after another from its leftmost leaf's.
    #[inline]
    pub fn is_mergeable(&self) -> bool {
        self.count & MERGE != 0
    }

    /// A placeholder, overwritten before the build returns.
    const ZERO: Node = Node {
        lo: [0.0; 3],
        index: 0,
        hi: [0.0; 3],
        count: 0,
    };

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
    /// Triangles for 4-wide leaves (see `crate::bvh::wide`): up to two packets of four.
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
/// the i-th primitive in leaf order; callers store their primitives in that order. The root
/// is node 0, and every node is reachable from it (see `grow` for the layout).
#[derive(Clone, Debug, Default)]
pub(crate) struct Bvh {
    pub nodes: Vec<Node>,
    pub order: Vec<u32>,
    /// Nodes on the longest root-to-leaf path (1 for a lone leaf).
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

/// SAH bins per axis (at most 256: [`PrimRef::bins`] holds a bin a byte).
const BINS: usize = 32;
const _: () = assert!(BINS <= 256 && BINS.is_power_of_two());
/// Past this depth the builder splits at the object median, which halves the count, so the
/// tree never gets deeper than `SAH_DEPTH + 32` and a fixed traversal stack suffices.
const SAH_DEPTH: u32 = 64;
/// Traversal stack size: depth bound plus slack.
pub(crate) const STACK: usize = SAH_DEPTH as usize + 40;
/// Subtrees with more primitives than this are built on two rayon tasks.
const PARALLEL_MIN: usize = 4096;
/// Nodes with more primitives than this are binned (and their primitive references made and
/// bounded) in parallel chunks of `CHUNK`: near the root there are fewer subtrees than
/// cores, and the root alone is a whole pass over the primitives. Down to a few thousand:
/// with 16 384 (and chunks of 8192) the samples' meshes of 11–20 thousand triangles built
/// their top levels on one thread, a quarter to a half of their two-core builds.
const PARALLEL_BIN_MIN: usize = 1 << 12;
/// Nodes with at least this many references are binned into two sets of bins.
const TWO_SETS_MIN: usize = 128;
/// Chunk of a parallel pass over primitive references (64 KiB of references).
const CHUNK: usize = 1 << 11;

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

/// A primitive reference as the builder sorts it: the box and the caller's index in 32
/// bytes. The references themselves are partitioned in place at every node, so binning and
/// partitioning stream one contiguous slice; the previous builder gathered boxes and
/// centroids through an index list, and those cache misses over the whole array at every
/// level were most of the build's time (BENCHMARKS.md, "Peers: Embree").
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct PrimRef {
    lo: [f32; 3],
    id: u32,
    hi: [f32; 3],
    /// The reference's bins at the node being split, one byte an axis (x in the low byte),
    /// written by [`Bins::fill`] and read by the partition that follows, so that the
    /// partition need not map its centroid to bins again.
    bins: u32,
}

impl PrimRef {
    #[inline(always)]
    fn new(b: &Aabb, id: u32) -> PrimRef {
        PrimRef {
            lo: b.min.to_array(),
            id,
            hi: b.max.to_array(),
            bins: 0,
        }
    }
    #[inline(always)]
    fn b3(&self) -> B3 {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_and_ps, _mm_castsi128_ps, _mm_load_ps, _mm_set_epi32};
            // Each corner with its neighbouring word is one aligned 16-byte load; the mask
            // clears that word's lane (w = 0; nothing reads w). The binning and the
            // partition read every reference's box at every level.
            // SAFETY: `PrimRef` is `repr(C, align(32))` with `lo, id` in bytes 0..16 and
            // `hi, bins` in 16..32, so both loads are aligned and inside `self`; SSE2 is part
            // of x86_64.
            unsafe {
                let p = (self as *const PrimRef).cast::<f32>();
                let xyz = _mm_castsi128_ps(_mm_set_epi32(0, -1, -1, -1));
                B3 {
                    min: Vec3A::from(_mm_and_ps(_mm_load_ps(p), xyz)),
                    max: Vec3A::from(_mm_and_ps(_mm_load_ps(p.add(4)), xyz)),
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        B3 {
            min: Vec3A::from_array(self.lo),
            max: Vec3A::from_array(self.hi),
        }
    }
    /// Twice the centroid: the builder only compares and bins centroids, so the halving is
    /// left out everywhere (bins are spans of doubled centroids).
    #[inline(always)]
    fn c2(&self) -> Vec3A {
        let b = self.b3();
        b.min + b.max
    }
}

/// Box and doubled-centroid box of some references.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    b: B3,
    c: B3,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        b: B3::EMPTY,
        c: B3::EMPTY,
    };
    #[inline(always)]
    fn add(&mut self, r: &PrimRef) {
        let b = r.b3();
        self.b = self.b.union(&b);
        self.c.grow(b.min + b.max);
    }
    fn merge(self, o: Bounds) -> Bounds {
        Bounds {
            b: self.b.union(&o.b),
            c: self.c.union(&o.c),
        }
    }
    fn of(refs: &[PrimRef]) -> Bounds {
        let mut s = Bounds::EMPTY;
        for r in refs {
            s.add(r);
        }
        s
    }
    /// [`Bounds::of`], in parallel chunks for large slices.
    fn of_par(refs: &[PrimRef]) -> Bounds {
        if refs.len() < PARALLEL_BIN_MIN {
            return Bounds::of(refs);
        }
        refs.par_chunks(CHUNK)
            .map(Bounds::of)
            .reduce(|| Bounds::EMPTY, Bounds::merge)
    }
}

impl Bvh {
    /// Builds a BVH over the boxes with binned SAH. Primitives with an empty or non-finite
    /// box must be dropped by the caller first (they would poison the bins).
    pub fn build(bounds: &[Aabb], params: BuildParams) -> Bvh {
        Bvh::build_with(bounds.len(), |i| bounds[i], params)
    }

    /// [`Bvh::build`] over `n` primitives whose boxes `bound(i)` gives (called once per
    /// primitive, from several threads), so that callers need not hold a box array.
    pub fn build_with(
        n: usize,
        bound: impl Fn(usize) -> Aabb + Sync + Send,
        params: BuildParams,
    ) -> Bvh {
        if n == 0 {
            return Bvh::default();
        }
        let mut refs: Vec<PrimRef> = crate::memory::huge_vec(n);
        (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| PrimRef::new(&bound(i), i as u32))
            .collect_into_vec(&mut refs);
        let root = Bounds::of_par(&refs);
        let (nodes, depth) = grow(&params, &mut refs, root, 1);
        let order = refs.iter().map(|r| r.id).collect();
        Bvh {
            nodes,
            order,
            depth,
        }
    }

    /// Root box (empty for an empty BVH).
    pub fn bounds(&self) -> Aabb {
        match self.nodes.first() {
            Some(n) => Aabb::new(Vec3::from(n.lo), Vec3::from(n.hi)),
            None => Aabb::EMPTY,
        }
    }
}

/// The tree over `refs` (their boxes `root`), its root at `depth`: the nodes, root first,
/// and the depth of the deepest leaf.
///
/// The nodes are laid out depth first, each inner node's two children next to each other
/// before the subtrees under them, with no unused slots. A task built in parallel writes its
/// subtree into a list of its own, appended when it is done (its references moved). The
/// nodes once lived in one array of 2n − 1 slots (the most n leaves need) so that tasks could
/// write disjoint slices of it; about three quarters of it stayed unused, and clearing it
/// (`calloc`, one thread, page faults included) was about a third of the 1M-triangle mesh's
/// build on two cores, the other one waiting.
fn grow(p: &BuildParams, refs: &mut [PrimRef], root: Bounds, depth: u32) -> (Vec<Node>, u32) {
    // About two nodes a leaf of a few primitives: a list this long seldom grows.
    let mut nodes = crate::memory::huge_vec(refs.len().max(1));
    nodes.push(Node::ZERO);
    let (me, depth) = subtree(p, refs, &mut nodes, 0, root, depth, &mut Bins::new());
    nodes[0] = me;
    (nodes, depth)
}

/// Builds the subtree over `refs` (primitives `offset..` of the final order), at `depth`:
/// returns its root node and the depth of its deepest leaf, and appends the root's
/// descendants to `out` (an inner node's `index` is where its children are in `out`).
/// `bounds` are the references' boxes. `bins` is scratch space, handed down the recursion:
/// initialising a fresh 7 KB bin array at every node (most nodes have a handful of
/// primitives) was a tenth of the build.
fn subtree(
    p: &BuildParams,
    refs: &mut [PrimRef],
    out: &mut Vec<Node>,
    offset: usize,
    bounds: Bounds,
    depth: u32,
    bins: &mut Bins,
) -> (Node, u32) {
    let n = refs.len();
    let leaf = Node::from_box(&bounds.b.aabb(), offset as u32, n as u32);
    // A split costs at least a node visit (the children's area-weighted tests are never
    // negative), so when one visit costs as much as testing all n as a leaf, the SAH sweep
    // would pick the leaf: skip binning it (with 4-wide leaves, every node of up to four).
    if n <= 1 || (n <= p.max_leaf && p.traversal_cost >= p.intersect_cost * p.blocks(n)) {
        return (leaf, depth);
    }
    let ext = bounds.c.max - bounds.c.min;
    let forced = depth > SAH_DEPTH || ext.max_element() <= 0.0;
    let sah = if forced {
        None
    } else {
        sah_split(p, refs, &bounds, bins)
    };
    let (split, lb, rb, mergeable) = match sah {
        Some(s) => s,
        None if n <= p.max_leaf => return (leaf, depth),
        None => {
            let (split, lb, rb) = median_split(refs, ext);
            (split, lb, rb, false)
        }
    };
    let pair = out.len();
    out.extend([Node::ZERO; 2]);
    let (l, r) = refs.split_at_mut(split);
    let ((ln, dl), (rn, dr)) = if n >= PARALLEL_MIN {
        // The right subtree may be built on another thread: into a list and scratch of its
        // own, appended below with its inner references moved by where it lands.
        let mut right = Vec::with_capacity(r.len());
        let (a, (rn, dr)) = rayon::join(
            || subtree(p, l, out, offset, lb, depth + 1, bins),
            || {
                subtree(
                    p,
                    r,
                    &mut right,
                    offset + split,
                    rb,
                    depth + 1,
                    &mut Bins::new(),
                )
            },
        );
        let base = out.len() as u32;
        let moved = |mut n: Node| {
            if !n.is_leaf() {
                n.index += base;
            }
            n
        };
        out.extend(right.into_iter().map(moved));
        (a, (moved(rn), dr))
    } else {
        let a = subtree(p, l, out, offset, lb, depth + 1, bins);
        (a, subtree(p, r, out, offset + split, rb, depth + 1, bins))
    };
    if let Some([a, b]) = out.get_mut(pair..pair + 2) {
        (*a, *b) = (ln, rn);
    }
    let count = if mergeable { MERGE | n as u32 } else { 0 };
    (
        Node::from_box(&bounds.b.aabb(), pair as u32, count),
        dl.max(dr),
    )
}

/// Splits at the middle of the list, ordered by centroid along the widest axis.
fn median_split(refs: &mut [PrimRef], ext: Vec3A) -> (usize, Bounds, Bounds) {
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = refs.len() / 2;
    refs.select_nth_unstable_by(mid, |a, b| a.c2()[axis].total_cmp(&b.c2()[axis]));
    let (l, r) = refs.split_at(mid);
    (mid, Bounds::of(l), Bounds::of(r))
}

/// Per-axis bins: primitive counts and boxes. A node uses the first `nb` of each axis.
/// Counts are stored bin-major with the axis in the lane (`count[k][axis]`, lane 3 unused),
/// so that the SAH sweep reads the three axes' counts of a bin as one vector.
struct Bins {
    count: [[u32; 4]; BINS],
    b: [[B3; BINS]; 3],
    /// A second set of bins that large nodes bin every other reference into (merged into
    /// the first afterwards): neighbouring references mostly fall into the same bins, and one
    /// set makes each update wait for the previous one's store.
    count1: [[u32; 4]; BINS],
    b1: [[B3; BINS]; 3],
    /// The SAH sweep's right-side costs (scratch: written before read at every node, kept
    /// here so that no node clears a fresh array).
    right: [Vec4; BINS],
}

impl Bins {
    fn new() -> Self {
        Bins {
            count: [[0; 4]; BINS],
            b: [[B3::EMPTY; BINS]; 3],
            count1: [[0; 4]; BINS],
            b1: [[B3::EMPTY; BINS]; 3],
            right: [Vec4::ZERO; BINS],
        }
    }
    /// Empties the first `nb` bins of each axis, the only ones the node reads.
    #[inline(always)]
    fn reset(&mut self, nb: usize) {
        self.count[..nb].fill([0; 4]);
        for axis in 0..3 {
            self.b[axis][..nb].fill(B3::EMPTY);
        }
    }
    /// Bins the references and records each one's bins in [`PrimRef::bins`]. Only the
    /// first `nb` bins are used; `reset(nb)` must have cleared them.
    fn fill(&mut self, refs: &mut [PrimRef], map: &BinMap, nb: usize) {
        #[inline(always)]
        fn add(
            count: &mut [[u32; 4]; BINS],
            bins: &mut [[B3; BINS]; 3],
            r: &mut PrimRef,
            map: &BinMap,
        ) {
            let b = r.b3();
            let k = map.bin_packed(b.min + b.max);
            r.bins = k;
            for axis in 0..3 {
                // `BinMap` clamps to nb − 1 < BINS, a power of two: the mask changes nothing
                // but lets the compiler drop the bounds checks.
                let k = ((k >> (8 * axis)) & (BINS as u32 - 1)) as usize;
                count[k][axis] += 1;
                bins[axis][k] = bins[axis][k].union(&b);
            }
        }
        if refs.len() < TWO_SETS_MIN {
            for r in refs {
                add(&mut self.count, &mut self.b, r, map);
            }
            return;
        }
        self.count1[..nb].fill([0; 4]);
        for axis in 0..3 {
            self.b1[axis][..nb].fill(B3::EMPTY);
        }
        let mut pairs = refs.chunks_exact_mut(2);
        for pair in &mut pairs {
            let [r0, r1] = pair else {
                unreachable!("chunks of two")
            };
            add(&mut self.count, &mut self.b, r0, map);
            add(&mut self.count1, &mut self.b1, r1, map);
        }
        for r in pairs.into_remainder() {
            add(&mut self.count, &mut self.b, r, map);
        }
        // Sums and min/max are exact in any order: the same bins as one set gives.
        for k in 0..nb {
            for axis in 0..3 {
                self.count[k][axis] += self.count1[k][axis];
                self.b[axis][k] = self.b[axis][k].union(&self.b1[axis][k]);
            }
        }
    }
    fn merge(&mut self, o: &Self, nb: usize) {
        for k in 0..nb {
            for axis in 0..3 {
                self.count[k][axis] += o.count[k][axis];
            }
        }
        for axis in 0..3 {
            for k in 0..nb {
                self.b[axis][k] = self.b[axis][k].union(&o.b[axis][k]);
            }
        }
    }
}

/// The surface areas of three boxes, one a lane (lane 3 is 0), with exactly the operations
/// of [`B3::area`] lane by lane, so that the vector sweep picks the planes the scalar one did.
#[inline(always)]
fn area3(b: &[B3; 3]) -> Vec4 {
    let e = [
        (b[0].max - b[0].min).max(Vec3A::ZERO),
        (b[1].max - b[1].min).max(Vec3A::ZERO),
        (b[2].max - b[2].min).max(Vec3A::ZERO),
    ];
    let x = Vec4::new(e[0].x, e[1].x, e[2].x, 0.0);
    let y = Vec4::new(e[0].y, e[1].y, e[2].y, 0.0);
    let z = Vec4::new(e[0].z, e[1].z, e[2].z, 0.0);
    2.0 * (x * y + y * z + z * x)
}

/// Doubled centroid → bin, per axis: `nb` equal spans of the node's doubled-centroid box.
struct BinMap {
    min: Vec3A,
    scale: Vec3A,
    top: Vec3A,
}

impl BinMap {
    /// The bin of a doubled centroid on each axis (truncated, clamped to `0..nb`), packed a
    /// byte an axis (x in the low byte) as [`PrimRef::bins`] holds it: one vector
    /// conversion, then two saturating packs (bins are below 256).
    #[inline(always)]
    fn bin_packed(&self, c2: Vec3A) -> u32 {
        let v = ((c2 - self.min) * self.scale)
            .min(self.top)
            .max(Vec3A::ZERO);
        let plain = || {
            let k = crate::simd::trunc3(v);
            k[0] | (k[1] << 8) | (k[2] << 16)
        };
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{
                __m128, _mm_cvtsi128_si32, _mm_cvttps_epi32, _mm_packs_epi32, _mm_packus_epi16,
            };
            // SAFETY: SSE2 is part of x86_64; the intrinsics only touch registers.
            let packed = unsafe {
                let i = _mm_cvttps_epi32(__m128::from(v));
                let w = _mm_packs_epi32(i, i);
                _mm_cvtsi128_si32(_mm_packus_epi16(w, w)) as u32
            } & 0x00ff_ffff;
            debug_assert_eq!(packed, plain());
            packed
        }
        #[cfg(not(target_arch = "x86_64"))]
        plain()
    }
}

/// Binned SAH over all three axes: centroids fall into up to `BINS` equal bins per axis
/// (about one a primitive for small nodes, where the sweep would otherwise cost more than the
/// binning), every plane between bins is costed, and the cheapest is compared with a leaf.
/// Returns the split position after partitioning `refs`, with both sides' bounds, and
/// whether a leaf would have been cheaper; `None` when no plane separates the primitives, or
/// when a leaf is cheaper and holds no more than one block (splitting it saves no test).
///
/// A cheaper leaf of more than one block is still split, and its node marked mergeable
/// ([`MERGE`]): the costs compare a leaf with a binary node, but in the wide tree both halves
/// may land in slots of the parent's node that would otherwise stay empty, and then the split
/// costs no node visit and saves block tests. The collapse takes such a node whole, as the
/// leaf the SAH chose, where no slot is free (`WideBvh::open`).
fn sah_split(
    p: &BuildParams,
    refs: &mut [PrimRef],
    bounds: &Bounds,
    bins: &mut Bins,
) -> Option<(usize, Bounds, Bounds, bool)> {
    let n = refs.len();
    let cb = &bounds.c;
    let ext = cb.max - cb.min;
    let nb = n.clamp(4, BINS);
    let map = BinMap {
        min: cb.min,
        scale: Vec3A::select(
            ext.cmpgt(Vec3A::ZERO),
            Vec3A::splat(nb as f32) / ext,
            Vec3A::ZERO,
        ),
        top: Vec3A::splat((nb - 1) as f32),
    };
    bins.reset(nb);
    if n >= PARALLEL_BIN_MIN {
        let chunks: Vec<Bins> = refs
            .par_chunks_mut(CHUNK)
            .map(|c| {
                let mut b = Bins::new();
                b.fill(c, &map, nb);
                b
            })
            .collect();
        for c in &chunks {
            bins.merge(c, nb);
        }
    } else {
        bins.fill(refs, &map, nb);
    }
    // The three axes side by side, one a lane: the same sums and comparisons as one sweep
    // per axis, in one pass instead of three (the sweep costs about as much as the binning
    // at small nodes, where there are about as many bins as primitives).
    let blocks = |c: IVec4| -> Vec4 {
        if p.block == 4 {
            // Counts stay below 2³¹ (references are counted in u32), as i32 lanes.
            ((c + IVec4::splat(3)) >> 2_i32).as_vec4()
        } else {
            Vec4::new(
                p.blocks(c.x as usize),
                p.blocks(c.y as usize),
                p.blocks(c.z as usize),
                0.0,
            )
        }
    };
    let count = |k: usize| IVec4::from_array(bins.count[k].map(|c| c as i32));
    // Sweep from the right: cost of everything right of plane k (between bins k−1, k).
    let right_cost = &mut bins.right;
    let mut acc = [B3::EMPTY; 3];
    let mut cnt = IVec4::ZERO;
    for k in (1..nb).rev() {
        for (axis, a) in acc.iter_mut().enumerate() {
            *a = a.union(&bins.b[axis][k]);
        }
        cnt += count(k);
        right_cost[k] = area3(&acc) * blocks(cnt);
    }
    // Axes with no centroid extent have all centroids in bin 0 and no plane.
    let usable = Vec4::from((ext, 0.0)).cmple(Vec4::ZERO) ^ BVec4A::TRUE;
    let n4 = IVec4::splat(n as i32);
    let mut best_cost = Vec4::INFINITY;
    let mut best_k = Vec4::ZERO;
    let mut acc = [B3::EMPTY; 3];
    let mut cnt = IVec4::ZERO;
    for (k, &right) in right_cost.iter().enumerate().take(nb).skip(1) {
        for (axis, a) in acc.iter_mut().enumerate() {
            *a = a.union(&bins.b[axis][k - 1]);
        }
        cnt += count(k - 1);
        let cost = area3(&acc) * blocks(cnt) + right;
        // 0 < cnt < n, compared as floats: conversion keeps the sign, so it is exact.
        let ok = cnt.as_vec4().cmpgt(Vec4::ZERO) & (n4 - cnt).as_vec4().cmpgt(Vec4::ZERO) & usable;
        let better = ok & cost.cmplt(best_cost);
        best_cost = Vec4::select(better, cost, best_cost);
        best_k = Vec4::select(better, Vec4::splat(k as f32), best_k);
    }
    // The first axis with the cheapest plane (on ties the lower axis, then the lower plane,
    // as the per-axis sweeps in axis order chose).
    let mut best = (f32::INFINITY, 0usize, 0usize);
    for axis in 0..3 {
        if best_cost[axis] < best.0 {
            best = (best_cost[axis], axis, best_k[axis] as usize);
        }
    }
    let area = bounds.b.area();
    let leaf_cost = p.intersect_cost * p.blocks(n);
    let split_cost = p.traversal_cost + p.intersect_cost * best.0 / area;
    let leaf_ok = n <= p.max_leaf;
    let leaf_cheaper = leaf_ok && (split_cost.is_nan() || split_cost >= leaf_cost);
    if !best.0.is_finite() || (leaf_cheaper && n <= p.block) {
        return None;
    }
    let (_, axis, k) = best;
    // The bins `fill` recorded are `map.bin_packed` of the centroid, as a recomputation
    // would give.
    let shift = 8 * axis as u32;
    let (split, l, r) = partition(refs, |r| ((r.bins >> shift) & 0xff) < k as u32);
    (split > 0 && split < n).then_some((split, l, r, leaf_cheaper))
}

/// Partitions in place, left side first (Hoare's scheme: each reference is read once and at
/// most one swap moves two), and gathers both sides' bounds on the way, which spares a pass.
fn partition(refs: &mut [PrimRef], left: impl Fn(&PrimRef) -> bool) -> (usize, Bounds, Bounds) {
    let mut lb = Bounds::EMPTY;
    let mut rb = Bounds::EMPTY;
    let (mut i, mut j) = (0usize, refs.len());
    loop {
        while i < j && left(&refs[i]) {
            lb.add(&refs[i]);
            i += 1;
        }
        while i < j && !left(&refs[j - 1]) {
            rb.add(&refs[j - 1]);
            j -= 1;
        }
        if i >= j {
            break;
        }
        // refs[i] belongs right and refs[j − 1] left.
        refs.swap(i, j - 1);
        lb.add(&refs[i]);
        rb.add(&refs[j - 1]);
        i += 1;
        j -= 1;
    }
    (i, lb, rb)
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

    /// Walks the tree from the root and checks it: every primitive in exactly one leaf,
    /// every child box inside its parent's, leaf boxes around their primitives, leaves no
    /// larger than allowed, `depth` as counted, every node reachable. Returns the SAH cost (node visits
    /// plus leaf blocks, weighted by area relative to the root).
    fn check(bvh: &Bvh, boxes: &[Aabb], params: BuildParams) -> f32 {
        let inside = |inner: &Aabb, outer: &Node| {
            inner.min.cmpge(Vec3::from(outer.lo)).all()
                && inner.max.cmple(Vec3::from(outer.hi)).all()
        };
        let node_box = |n: &Node| Aabb::new(Vec3::from(n.lo), Vec3::from(n.hi));
        let mut seen = vec![0u32; boxes.len()];
        let root_area = node_box(&bvh.nodes[0]).surface_area();
        let (mut live, mut depth, mut cost) = (0usize, 0u32, 0.0f32);
        let mut merged = Vec::new();
        let mut todo = vec![(0usize, 1u32)];
        while let Some((at, d)) = todo.pop() {
            let n = bvh.nodes[at];
            live += 1;
            depth = depth.max(d);
            let rel = node_box(&n).surface_area() / root_area;
            if n.is_mergeable() {
                // A leaf the SAH chose: no more primitives than a leaf may hold, and all
                // of the subtree's, one after another from its leftmost leaf's.
                let mut first = at;
                while !bvh.nodes[first].is_leaf() {
                    first = bvh.nodes[first].index as usize;
                }
                let (lo, count) = (bvh.nodes[first].index, n.count & !MERGE);
                assert!(
                    count as usize <= params.max_leaf,
                    "mergeable {at} of {count}"
                );
                merged.push((at, lo, count));
            }
            if n.is_leaf() {
                assert!(n.count as usize <= params.max_leaf.max(1) || d > SAH_DEPTH);
                cost += rel * params.blocks(n.count as usize);
                for i in n.index..n.index + n.count {
                    let prim = bvh.order[i as usize] as usize;
                    seen[prim] += 1;
                    assert!(
                        inside(&boxes[prim], &n),
                        "leaf {at} does not hold primitive {prim}"
                    );
                }
            } else {
                cost += rel;
                for c in [n.index as usize, n.index as usize + 1] {
                    assert!(c > at && c < bvh.nodes.len(), "child {c} of {at}");
                    assert!(
                        inside(&node_box(&bvh.nodes[c]), &n),
                        "child {c} outside {at}"
                    );
                    todo.push((c, d + 1));
                }
            }
        }
        assert!(
            seen.iter().all(|&s| s == 1),
            "a primitive is missing or repeated"
        );
        // A mergeable node's leaves hold exactly the range its leaf would.
        for (at, lo, count) in merged {
            let (mut total, mut todo) = (0, vec![at]);
            while let Some(k) = todo.pop() {
                let n = bvh.nodes[k];
                if n.is_leaf() {
                    assert!(
                        n.index >= lo && n.index + n.count <= lo + count,
                        "{k} of {at}"
                    );
                    total += n.count;
                } else {
                    todo.extend([n.index as usize, n.index as usize + 1]);
                }
            }
            assert_eq!(total, count, "mergeable {at}");
        }
        // Compact: every slot is a node of the tree.
        assert_eq!(live, bvh.nodes.len());
        assert_eq!(depth, bvh.depth);
        assert!(bvh.depth < STACK as u32);
        cost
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
        check(&bvh, &boxes, BuildParams::TRIANGLES);
        let one = Bvh::build(&boxes[..1], BuildParams::TRIANGLES);
        assert_eq!((one.depth, one.nodes.len(), one.nodes[0].count), (1, 1, 1));
        assert!(Bvh::build(&[], BuildParams::TRIANGLES).nodes.is_empty());
    }

    /// Enough primitives for the parallel paths (binning in chunks, subtrees on tasks), and
    /// a tree whose SAH cost is what a SAH build gives: far below an object-median tree's.
    #[test]
    fn large_build_is_valid_and_sah_cheap() {
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        // Small triangles' boxes on a thin shell, as on a scanned surface, and a tenth of
        // them long thin boxes across it (where a median split is poor).
        let boxes: Vec<Aabb> = (0..(3 * PARALLEL_BIN_MIN))
            .map(|i| {
                let (u, v) = (rnd() * std::f32::consts::TAU, rnd() * 2.0 - 1.0);
                let r = (1.0 - v * v).sqrt();
                let p = Vec3::new(r * u.cos(), r * u.sin(), v) * 10.0;
                let size = if i % 10 == 0 {
                    Vec3::new(rnd() * 8.0, rnd() * 0.05, rnd() * 0.05)
                } else {
                    Vec3::new(rnd(), rnd(), rnd()) * 0.05
                };
                Aabb::new(p, p + size)
            })
            .collect();
        let params = BuildParams::TRIANGLES;
        let bvh = Bvh::build(&boxes, params);
        let sah = check(&bvh, &boxes, params);
        // The same boxes split at object medians only (depth forced past SAH_DEPTH).
        let mut refs: Vec<PrimRef> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| PrimRef::new(b, i as u32))
            .collect();
        let root = Bounds::of(&refs);
        let (nodes, depth) = grow(&params, &mut refs, root, SAH_DEPTH + 1);
        let median = Bvh {
            nodes,
            order: refs.iter().map(|r| r.id).collect(),
            depth: depth - SAH_DEPTH,
        };
        let median_cost = check(
            &median,
            &boxes,
            BuildParams {
                max_leaf: usize::MAX,
                ..params
            },
        );
        assert!(
            sah < 0.8 * median_cost,
            "SAH cost {sah} against median {median_cost}"
        );
    }

    #[test]
    fn identical_boxes_split_by_median() {
        let boxes = vec![Aabb::new(Vec3::ZERO, Vec3::ONE); 1000];
        let bvh = Bvh::build(&boxes, BuildParams::TRIANGLES);
        assert!(bvh.depth <= 12, "depth {}", bvh.depth);
    }
}
