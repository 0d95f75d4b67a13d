//! The mesh BVH as the traversal sees it: a 4-wide tree collapsed from the binary SAH tree,
//! each node holding its four children's boxes in SoA order so that one SIMD slab test covers
//! all four, and leaves of 4-triangle packets tested together (`triangle::intersect4`).

use glam::Vec3;

use crate::bvh::{Aabb, Bvh, Node};
use crate::simd::F4;
use crate::triangle::{Tri4, TriRay4};

/// A 4-wide node, 128 bytes (two cache lines). `b[2·axis]` holds the four children's lower
/// bounds on that axis, `b[2·axis + 1]` the upper ones; unused slots have an empty box
/// (+∞, −∞), which no ray meets.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Node4 {
    pub b: [[f32; 4]; 6],
    /// Child references (see [`leaf_ref`]).
    pub child: [u32; 4],
    _pad: [u32; 4],
}

/// Leaf references have the top bit set, the first packet in bits 3..31 and the packet
/// count minus one in bits 0..3; inner references are node indices.
const LEAF: u32 = 1 << 31;
/// An unused slot.
const NONE: u32 = u32::MAX;
/// Packets per leaf the encoding allows.
const MAX_PACKETS: usize = 8;

fn leaf_ref(first_packet: usize, packets: usize) -> u32 {
    debug_assert!((1..=MAX_PACKETS).contains(&packets));
    LEAF | ((first_packet as u32) << 3) | (packets as u32 - 1)
}

/// The mesh BVH: nodes (root at 0) and triangle packets in leaf order.
#[derive(Clone, Debug, Default)]
pub(crate) struct Bvh4 {
    pub nodes: Vec<Node4>,
    pub packets: Vec<Tri4>,
    pub bounds: Aabb,
}

impl Bvh4 {
    /// Collapses a binary BVH over `tris` (in the binary BVH's primitive order already):
    /// each 4-wide node takes the binary node's children and repeatedly opens the largest
    /// inner child until it has four. Leaves become packets of four (the last one padded).
    pub fn from_binary(bin: &Bvh, tris: &[([Vec3; 3], u32)]) -> Bvh4 {
        let mut out = Bvh4 {
            nodes: Vec::new(),
            packets: Vec::new(),
            bounds: bin.bounds(),
        };
        if bin.nodes.is_empty() {
            return out;
        }
        out.nodes.reserve(bin.nodes.len() / 3 + 1);
        out.packets.reserve(tris.len() / 3 + 1);
        out.collapse(bin, tris, 0);
        out
    }

    fn collapse(&mut self, bin: &Bvh, tris: &[([Vec3; 3], u32)], at: usize) -> u32 {
        let mut kids: Vec<usize> = Vec::with_capacity(4);
        let root = &bin.nodes[at];
        if root.count > 0 {
            kids.push(at);
        } else {
            kids.extend([root.index as usize, root.index as usize + 1]);
            while kids.len() < 4 {
                // Open the inner child with the largest surface area.
                let pick = kids
                    .iter()
                    .enumerate()
                    .filter(|(_, &k)| bin.nodes[k].count == 0)
                    .max_by(|a, b| area(&bin.nodes[*a.1]).total_cmp(&area(&bin.nodes[*b.1])))
                    .map(|(i, _)| i);
                let Some(i) = pick else { break };
                let c = bin.nodes[kids[i]].index as usize;
                kids[i] = c;
                kids.push(c + 1);
            }
        }
        let slot = self.nodes.len();
        self.nodes.push(Node4 {
            b: [
                [f32::INFINITY; 4],
                [f32::NEG_INFINITY; 4],
                [f32::INFINITY; 4],
                [f32::NEG_INFINITY; 4],
                [f32::INFINITY; 4],
                [f32::NEG_INFINITY; 4],
            ],
            child: [NONE; 4],
            _pad: [0; 4],
        });
        for (lane, &k) in kids.iter().enumerate() {
            let n = bin.nodes[k];
            let r = if n.count > 0 {
                self.push_leaf(&tris[n.index as usize..(n.index + n.count) as usize])
            } else {
                self.collapse(bin, tris, k)
            };
            let node = &mut self.nodes[slot];
            for axis in 0..3 {
                node.b[2 * axis][lane] = n.lo[axis];
                node.b[2 * axis + 1][lane] = n.hi[axis];
            }
            node.child[lane] = r;
        }
        slot as u32
    }

    fn push_leaf(&mut self, tris: &[([Vec3; 3], u32)]) -> u32 {
        let first = self.packets.len();
        // A leaf larger than the encoding allows is split over several 4-wide nodes would be
        // needed; the builder's max_leaf (8) keeps leaves to 2 packets, far below the limit.
        let tris = &tris[..tris.len().min(4 * MAX_PACKETS)];
        for chunk in tris.chunks(4) {
            self.packets.push(Tri4::new(chunk));
        }
        leaf_ref(first, self.packets.len() - first)
    }

    /// Visits, front to back, every leaf whose box meets `[t_min, *t_max]`. `leaf(packets,
    /// t_max)` tests them, may lower `*t_max`, and returns true to stop.
    #[inline(always)]
    pub fn traverse<F>(&self, ray: &TriRay4, t_min: f32, t_max: &mut f32, mut leaf: F)
    where
        F: FnMut(&[Tri4], &mut f32) -> bool,
    {
        let nodes = self.nodes.as_slice();
        if nodes.is_empty() {
            return;
        }
        // A small fixed stack covers every real tree; deeper ones spill to the heap.
        let mut stack = [(0u32, 0.0f32); STACK4];
        let mut spill: Vec<(u32, f32)> = Vec::new();
        let mut sp = 0usize;
        let mut cur = 0u32;
        let t_min4 = F4::splat(t_min);
        loop {
            if cur & LEAF != 0 {
                let first = ((cur & !LEAF) >> 3) as usize;
                let count = (cur & 7) as usize + 1;
                if let Some(p) = self.packets.get(first..first + count) {
                    if leaf(p, t_max) {
                        return;
                    }
                }
            } else if let Some(node) = nodes.get(cur as usize) {
                // Conservative slab test of the four children (Ize 2013), NaN-safe as in
                // `RayBox::hit`: maxps/minps keep the accumulator when a lane is NaN.
                let mut near = t_min4;
                let mut far = F4::splat(*t_max);
                for a in 0..3 {
                    let (ni, fi) = ray.slab[a];
                    let lo = F4::load(&node.b[ni]);
                    let hi = F4::load(&node.b[fi]);
                    near = ((lo - ray.org4[a]) * ray.inv4[a]).max_keep(near);
                    far = ((hi - ray.org4[a]) * ray.inv_far4[a]).min_keep(far);
                }
                let mut mask = near.le(far).bits();
                if mask != 0 {
                    let d = near.to_array();
                    // Collect hit children, nearest last, and push all but the nearest.
                    let mut hits = [(0u32, 0.0f32); 4];
                    let mut nh = 0;
                    while mask != 0 {
                        let lane = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let mut j = nh;
                        // Insertion by decreasing distance.
                        while j > 0 && hits[j - 1].1 < d[lane] {
                            hits[j] = hits[j - 1];
                            j -= 1;
                        }
                        hits[j] = (node.child[lane], d[lane]);
                        nh += 1;
                    }
                    for &h in &hits[..nh - 1] {
                        if sp < STACK4 {
                            stack[sp] = h;
                            sp += 1;
                        } else {
                            spill.push(h);
                        }
                    }
                    cur = hits[nh - 1].0;
                    continue;
                }
            }
            // Pop the next node that can still hold a hit closer than the current best.
            loop {
                let (n, t) = if let Some(e) = spill.pop() {
                    e
                } else if sp > 0 {
                    sp -= 1;
                    stack[sp]
                } else {
                    return;
                };
                if t <= *t_max {
                    cur = n;
                    break;
                }
            }
        }
    }
}

/// Entries of the fixed traversal stack: at most 3 are pushed per level, and SAH trees over
/// millions of triangles stay below depth 30.
const STACK4: usize = 64;

fn area(n: &Node) -> f32 {
    Aabb::new(Vec3::from(n.lo), Vec3::from(n.hi)).surface_area()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::BuildParams;

    #[test]
    fn node4_is_two_cache_lines() {
        assert_eq!(std::mem::size_of::<Node4>(), 128);
    }

    #[test]
    fn collapse_keeps_every_triangle_once() {
        let tris: Vec<([Vec3; 3], u32)> = (0..1000u32)
            .map(|i| {
                let p = Vec3::new((i % 10) as f32, ((i / 10) % 10) as f32, (i / 100) as f32);
                ([p, p + Vec3::X * 0.5, p + Vec3::Y * 0.5], i)
            })
            .collect();
        let boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t.0)).collect();
        let bin = Bvh::build(&boxes, BuildParams::TRIANGLES);
        let ordered: Vec<_> = bin.order.iter().map(|&i| tris[i as usize]).collect();
        let b4 = Bvh4::from_binary(&bin, &ordered);
        let mut seen = vec![0; tris.len()];
        for p in &b4.packets {
            for &prim in &p.prim {
                if prim != u32::MAX {
                    seen[prim as usize] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
        // Fewer nodes than the binary tree: each 4-wide node replaces about three.
        assert!(
            b4.nodes.len() * 2 < bin.nodes.len(),
            "{} vs {}",
            b4.nodes.len(),
            bin.nodes.len()
        );
    }
}
