//! Mesh instances: building a mesh's BVH over its triangle packets, and the closest-hit and
//! any-hit walks of one instance.

use glam::Vec3;
use rayon::prelude::*;

use super::{Best, MeshAccel, Placed};
use crate::bvh::wide::{leaf_child, BoxRay4, Bvh8, NONE, ROOT};
use crate::bvh::{Aabb, BuildParams, Bvh};
use crate::geometry::triangle::{self, Tri4, TriRay4};
use crate::memory::huge_vec;
use crate::scene::Mesh;

/// Builds a mesh's BVH, dropping triangles with an index out of range, a non-finite vertex,
/// or zero area (their cross product is exactly zero: they can never be hit).
pub(super) fn build_mesh(mesh: &Mesh) -> MeshAccel {
    // The corners are read from the mesh's own arrays wherever they are needed (the boxes,
    // the packets): a copy of every triangle's corners was 40 bytes a triangle of fresh
    // memory, written once and read twice, and the kernel's preparation of fresh pages was
    // a sixth of a one-core build of a million triangles. The usable triangles are found in
    // parallel; the rare unusable ones are counted, and only when there are some are the
    // usable ones listed.
    let usable = |i: usize| corners(mesh, i).is_some_and(can_be_hit);
    let dropped = mesh
        .triangles
        .par_iter()
        .enumerate()
        .with_min_len(1 << 12)
        .filter(|&(i, _)| !usable(i))
        .count();
    let kept: Vec<u32> = if dropped > 0 {
        (0..mesh.triangles.len())
            .filter(|&i| usable(i))
            .map(|i| i as u32)
            .collect()
    } else {
        Vec::new()
    };
    let count = mesh.triangles.len() - dropped;
    // The mesh triangle of reference `r`.
    let triangle = |r: usize| -> usize {
        if dropped > 0 {
            kept.get(r).map_or(usize::MAX, |&i| i as usize)
        } else {
            r
        }
    };
    let bin = Bvh::build_with(
        count,
        |r| corners(mesh, triangle(r)).map_or(Aabb::EMPTY, Aabb::from_points),
        BuildParams::TRIANGLES,
    );
    // Each leaf (≤ max_leaf = 8 triangles) becomes packets of four, the last one padded,
    // gathered through the build's order. The collapse only numbers the packets, as runs of
    // the build order; they are filled afterwards in parallel: the gather reads the
    // triangles in an order unrelated to their own, and done inside the collapse it was most
    // of that step (on teapot.iv's 65 280 triangles about 3 ms of a 17 ms build on two
    // cores, on one thread while the other waited).
    let (bvh, runs) = Bvh8::from_binary_runs(&bin, |first, count, runs: &mut Vec<(u32, u32)>| {
        for at in (first..first + count).step_by(4) {
            runs.push((at as u32, (first + count - at).min(4) as u32));
        }
    });
    // The packets and the tree's nodes (`from_binary_runs`) are the arrays the walks read
    // at random: on 2 MiB pages where the system allows (`crate::memory`).
    let mut packets: Vec<Tri4> = huge_vec(runs.len());
    runs.par_iter()
        .with_min_len(1 << 10)
        .map(|&(at, n)| {
            let mut four = [([Vec3::ZERO; 3], 0u32); 4];
            let order = bin
                .order
                .get(at as usize..(at + n) as usize)
                .unwrap_or_default();
            for (slot, &r) in four.iter_mut().zip(order) {
                let i = triangle(r as usize);
                *slot = (corners(mesh, i).unwrap_or([Vec3::NAN; 3]), i as u32);
            }
            Tri4::new(&four[..order.len()])
        })
        .collect_into_vec(&mut packets);
    MeshAccel {
        bvh,
        packets,
        triangles: count,
        dropped,
        depth: bin.depth,
    }
}

/// The corners of mesh triangle `i`, or `None` when an index is out of range.
#[inline(always)]
fn corners(mesh: &Mesh, i: usize) -> Option<[Vec3; 3]> {
    let [a, b, c] = *mesh.triangles.get(i)?;
    let at = |k: u32| mesh.positions.get(k as usize).copied();
    Some([at(a)?, at(b)?, at(c)?])
}

/// Whether a triangle with these corners can be hit: finite corners and a non-zero area
/// (an exactly zero cross product).
#[inline(always)]
fn can_be_hit([a, b, c]: [Vec3; 3]) -> bool {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return false;
    }
    let n = (b - a).cross(c - a);
    n != Vec3::ZERO && n.is_finite()
}

/// Closest hit in one mesh instance (object-space ray `o + t·d`), offered to `best`. The ray
/// is prepared here, inside the (possibly AVX-compiled) caller, so that parts the chosen node
/// test does not use are never computed.
#[inline(always)]
pub(super) fn mesh_closest<const AVX: bool>(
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
pub(super) fn mesh_closest_from<const AVX: bool>(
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
pub(super) fn lazy_tri_ray(slot: &mut Option<TriRay4>, o: Vec3, d: Vec3) -> &TriRay4 {
    match slot {
        Some(tr) => tr,
        None => slot.insert(TriRay4::new(o, d)),
    }
}

/// Any hit with `t_min < t < t_max` in one mesh instance: `Some((leaf, items))` when there is
/// one, with `TRACK` the blocking leaf's parent and child references (see [`super::Blocker`]), else
/// [`NONE`] for both.
#[inline(always)]
pub(super) fn mesh_any<const AVX: bool, const TRACK: bool>(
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
pub(super) fn packet_blocks(
    tr: &TriRay4,
    pk: &Tri4,
    t_min: f32,
    t_max: f32,
    cull_back: bool,
) -> bool {
    let h = triangle::intersect4(tr, pk, t_min, t_max, cull_back);
    // t ≤ t_max from the test; the any-hit range is open at t_max.
    let below = (0..4)
        .filter(|&l| h.t[l] < t_max)
        .fold(0, |m, l| m | 1 << l);
    h.mask & below != 0
}

/// Tests a packet and offers its hits (lower triangle index first on exact ties, which
/// `Best::offer` decides whatever the lane order).
#[inline(always)]
pub(super) fn offer_packet(tr: &TriRay4, pk: &Tri4, t_min: f32, p: &Placed, best: &mut Best) {
    let h = triangle::intersect4(tr, pk, t_min, best.t, p.cull_back);
    let mut m = h.mask;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        best.offer(h.t[l], p.index, pk.prim[l], h.u[l], h.v[l]);
    }
}
