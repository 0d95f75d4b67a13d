//! Watertight ray/triangle intersection and the triangle layout stored in mesh BVH leaves.

use glam::Vec3;

use crate::simd::F4;

/// A triangle as stored in a mesh BVH leaf: its three object-space vertices inline (no index
/// indirection in the hot loop) and its index in [`crate::Mesh::triangles`]. 40 bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub(crate) struct Tri {
    pub v: [[f32; 3]; 3],
    pub prim: u32,
}

/// A ray prepared for the watertight test: the axis permutation and shear that map the ray
/// direction to +z, computed once per ray (and per instance, in object space).
#[derive(Clone, Copy, Debug)]
pub(crate) struct TriRay {
    /// Origin components in permuted order (kx, ky, kz).
    pub org: [f32; 3],
    pub k: [usize; 3],
    /// Shear constants Sx, Sy, Sz.
    pub s: [f32; 3],
}

impl TriRay {
    /// Prepares `origin + t·dir`. `dir` must be non-zero and finite.
    #[inline(always)]
    pub fn new(origin: Vec3, dir: Vec3) -> TriRay {
        let a = dir.abs();
        // kz: the dominant axis of the direction, so the division by dir[kz] is safe.
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        // The next axis, cyclically (a table rather than `% 3`, which is a division).
        const NEXT: [usize; 3] = [1, 2, 0];
        let mut kx = NEXT[kz];
        let mut ky = NEXT[kx];
        // Swapping kx and ky when dir[kz] < 0 keeps the winding, so the sign of the
        // determinant still tells the facing.
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let sz = 1.0 / dir[kz];
        TriRay {
            org: [origin[kx], origin[ky], origin[kz]],
            k: [kx, ky, kz],
            s: [dir[kx] * sz, dir[ky] * sz, sz],
        }
    }
}

/// The result of a successful triangle test: `t`, and barycentric weights `u` (of vertex 1)
/// and `v` (of vertex 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TriHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

/// Watertight ray/triangle test (Woop, Benthin, Wald, "Watertight Ray/Triangle
/// Intersection", JCGT 2013).
///
/// The vertices are translated to the ray origin, permuted so that the ray's dominant axis is
/// z, and sheared so that the ray becomes the +z axis; the test is then a 2D point-in-triangle
/// test of the origin with three edge functions. An edge shared by two triangles gets edge
/// functions that are exact negatives of each other (the same two products, subtracted in the
/// opposite order), so a ray can never pass between them; when an edge function is exactly 0
/// it is recomputed in double precision, where the products of two floats are exact, so its
/// sign is exact. A hit on an edge or vertex counts for both triangles.
///
/// Returns hits with `t_min < t ≤ t_max` (the upper bound is inclusive so that the caller can
/// break exact ties). With `cull_back`, triangles whose CCW normal `(v1−v0)×(v2−v0)` has a
/// positive dot product with the ray direction are ignored.
#[inline(always)]
pub(crate) fn intersect(
    r: &TriRay,
    tri: &Tri,
    t_min: f32,
    t_max: f32,
    cull_back: bool,
) -> Option<TriHit> {
    let [kx, ky, kz] = r.k;
    let [v0, v1, v2] = &tri.v;
    // Vertices relative to the origin, in permuted order.
    let az = v0[kz] - r.org[2];
    let bz = v1[kz] - r.org[2];
    let cz = v2[kz] - r.org[2];
    let ax = (v0[kx] - r.org[0]) - r.s[0] * az;
    let ay = (v0[ky] - r.org[1]) - r.s[1] * az;
    let bx = (v1[kx] - r.org[0]) - r.s[0] * bz;
    let by = (v1[ky] - r.org[1]) - r.s[1] * bz;
    let cx = (v2[kx] - r.org[0]) - r.s[0] * cz;
    let cy = (v2[ky] - r.org[1]) - r.s[1] * cz;

    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        let f = |p: f32, q: f32, s: f32, t: f32| (p as f64 * q as f64 - s as f64 * t as f64) as f32;
        if u == 0.0 {
            u = f(cx, by, cy, bx);
        }
        if v == 0.0 {
            v = f(ax, cy, ay, cx);
        }
        if w == 0.0 {
            w = f(bx, ay, by, ax);
        }
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    // det = −(n·d)/|d_kz| for the CCW normal n: det < 0 is a back face.
    if det == 0.0 || (cull_back && det < 0.0) {
        return None;
    }
    let sz = r.s[2];
    let t_scaled = u * (sz * az) + v * (sz * bz) + w * (sz * cz);
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    if !(t > t_min && t <= t_max) {
        return None;
    }
    Some(TriHit {
        t,
        u: v * inv_det,
        v: w * inv_det,
    })
}

/// Four triangles in SoA order for [`intersect4`]: `v[vertex][axis][lane]`, and their
/// indices in [`crate::Mesh::triangles`]. Unused lanes hold NaN vertices (which no ray hits)
/// and `u32::MAX`. 160 bytes, 40 per triangle.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub(crate) struct Tri4 {
    pub v: [[[f32; 4]; 3]; 3],
    pub prim: [u32; 4],
}

impl Tri4 {
    /// Packs up to four `(vertices, index)` triangles.
    pub fn new(tris: &[([Vec3; 3], u32)]) -> Tri4 {
        let mut p = Tri4 {
            v: [[[f32::NAN; 4]; 3]; 3],
            prim: [u32::MAX; 4],
        };
        for (lane, (v, prim)) in tris.iter().take(4).enumerate() {
            for (k, vk) in v.iter().enumerate() {
                for axis in 0..3 {
                    p.v[k][axis][lane] = vk[axis];
                }
            }
            p.prim[lane] = *prim;
        }
        p
    }

    /// Lane `lane` as a scalar triangle.
    #[inline]
    pub fn lane(&self, lane: usize) -> Tri {
        Tri {
            v: std::array::from_fn(|k| std::array::from_fn(|axis| self.v[k][axis][lane])),
            prim: self.prim[lane],
        }
    }
}

/// A ray prepared for the watertight test of [`Tri4`] packets: [`TriRay`] and its constants
/// broadcast to four lanes. The box test's [`crate::bvh::wide::BoxRay4`] is prepared apart, so a
/// ray that reaches no leaf (most camera rays of a view-all image miss below the root) never
/// pays for this one.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TriRay4 {
    pub scalar: TriRay,
    po: [F4; 3],
    s: [F4; 3],
}

impl TriRay4 {
    /// Prepares `origin + t·dir`; `dir` must be finite and non-zero.
    #[inline(always)]
    pub fn new(origin: Vec3, dir: Vec3) -> TriRay4 {
        let scalar = TriRay::new(origin, dir);
        TriRay4 {
            scalar,
            po: std::array::from_fn(|a| F4::splat(scalar.org[a])),
            s: std::array::from_fn(|a| F4::splat(scalar.s[a])),
        }
    }
}

/// Hits of [`intersect4`]: lane mask and per-lane `t` and barycentrics.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Hit4 {
    pub mask: u32,
    pub t: [f32; 4],
    pub u: [f32; 4],
    pub v: [f32; 4],
}

/// [`intersect`] on four triangles at once, with the same operations in the same order, so
/// each lane gives bit for bit the scalar answer. Lanes with an edge function exactly 0 are
/// redone by the scalar test, which has the double-precision fallback.
#[inline(always)]
pub(crate) fn intersect4(r: &TriRay4, p: &Tri4, t_min: f32, t_max: f32, cull_back: bool) -> Hit4 {
    let [kx, ky, kz] = r.scalar.k;
    let ld = |k: usize, axis: usize| F4::load(&p.v[k][axis]);
    let az = ld(0, kz) - r.po[2];
    let bz = ld(1, kz) - r.po[2];
    let cz = ld(2, kz) - r.po[2];
    let ax = (ld(0, kx) - r.po[0]) - r.s[0] * az;
    let ay = (ld(0, ky) - r.po[1]) - r.s[1] * az;
    let bx = (ld(1, kx) - r.po[0]) - r.s[0] * bz;
    let by = (ld(1, ky) - r.po[1]) - r.s[1] * bz;
    let cx = (ld(2, kx) - r.po[0]) - r.s[0] * cz;
    let cy = (ld(2, ky) - r.po[1]) - r.s[1] * cz;
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let zero = F4::splat(0.0);
    let neg = u.lt(zero) | v.lt(zero) | w.lt(zero);
    let pos = u.gt(zero) | v.gt(zero) | w.gt(zero);
    let on_edge = u.eq(zero) | v.eq(zero) | w.eq(zero);
    let det = u + v + w;
    let mut ok = det.ne(zero).and_not(neg & pos);
    if cull_back {
        ok = ok.and_not(det.lt(zero));
    }
    let edge_bits = on_edge.bits();
    // Most packets miss in all four lanes: skip the distance and its division.
    if ok.bits() == 0 && edge_bits == 0 {
        return Hit4 {
            mask: 0,
            t: [0.0; 4],
            u: [0.0; 4],
            v: [0.0; 4],
        };
    }
    let sz = r.s[2];
    let t_scaled = u * (sz * az) + v * (sz * bz) + w * (sz * cz);
    let inv_det = F4::splat(1.0) / det;
    let t = t_scaled * inv_det;
    let ok = ok & t.gt(F4::splat(t_min)) & t.le(F4::splat(t_max));
    let mut out = Hit4 {
        mask: ok.bits() & !edge_bits,
        t: t.to_array(),
        u: (v * inv_det).to_array(),
        v: (w * inv_det).to_array(),
    };
    let mut e = edge_bits;
    while e != 0 {
        let lane = e.trailing_zeros() as usize;
        e &= e - 1;
        if let Some(h) = intersect(&r.scalar, &p.lane(lane), t_min, t_max, cull_back) {
            out.mask |= 1 << lane;
            out.t[lane] = h.t;
            out.u[lane] = h.u;
            out.v[lane] = h.v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Tri {
        Tri {
            v: [a, b, c],
            prim: 0,
        }
    }

    #[test]
    fn hits_centre_of_ccw_triangle_facing_the_ray() {
        // Triangle in z = 0, CCW seen from +z, normal +z; ray from z = 2 down −z through
        // (0.25, 0.25): t = 2, barycentrics (u, v) = (0.25, 0.25).
        let t = tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let r = TriRay::new(Vec3::new(0.25, 0.25, 2.0), Vec3::new(0.0, 0.0, -1.0));
        let h = intersect(&r, &t, 0.0, f32::INFINITY, true).expect("front face");
        assert_eq!(
            h,
            TriHit {
                t: 2.0,
                u: 0.25,
                v: 0.25
            }
        );
        // From below the ray sees the back face: culled only with cull_back.
        let r = TriRay::new(Vec3::new(0.25, 0.25, -2.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(intersect(&r, &t, 0.0, f32::INFINITY, true).is_none());
        let h = intersect(&r, &t, 0.0, f32::INFINITY, false).expect("back face");
        assert_eq!(h.t, 2.0);
    }

    #[test]
    fn t_bounds_exclusive_below_inclusive_above() {
        let t = tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let r = TriRay::new(Vec3::new(0.25, 0.25, 2.0), Vec3::new(0.0, 0.0, -1.0));
        assert!(intersect(&r, &t, 2.0, 10.0, false).is_none());
        assert!(intersect(&r, &t, 0.0, 2.0, false).is_some());
        assert!(intersect(&r, &t, 0.0, 1.999, false).is_none());
    }

    #[test]
    fn shared_edge_and_vertex_hit_both_triangles() {
        // Two triangles sharing the edge (1,0,0)-(0,1,0); a ray through its midpoint hits
        // both (the caller keeps one), and a ray through the shared vertex too.
        let a = tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let b = tri([1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]);
        for p in [Vec3::new(0.5, 0.5, 1.0), Vec3::new(1.0, 0.0, 1.0)] {
            let r = TriRay::new(p, Vec3::new(0.0, 0.0, -1.0));
            assert!(
                intersect(&r, &a, 0.0, f32::INFINITY, false).is_some(),
                "{p}"
            );
            assert!(
                intersect(&r, &b, 0.0, f32::INFINITY, false).is_some(),
                "{p}"
            );
        }
    }

    #[test]
    fn ray_in_the_plane_misses() {
        let t = tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let r = TriRay::new(Vec3::new(-1.0, 0.25, 0.0), Vec3::new(1.0, 0.0, 0.0));
        assert!(intersect(&r, &t, 0.0, f32::INFINITY, false).is_none());
    }

    #[test]
    fn packet_test_equals_scalar_test() {
        // Random-ish triangles and rays, including shared vertices (exact edge hits): every
        // lane must agree bit for bit with the scalar test.
        let mut seed = 12345u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 * 4.0 - 2.0
        };
        for _ in 0..2000 {
            let shared = Vec3::new(rnd(), rnd(), rnd());
            let tris: Vec<([Vec3; 3], u32)> = (0..3)
                .map(|i| {
                    (
                        [
                            shared,
                            Vec3::new(rnd(), rnd(), rnd()),
                            Vec3::new(rnd(), rnd(), rnd()),
                        ],
                        i,
                    )
                })
                .collect();
            let p = Tri4::new(&tris);
            let o = Vec3::new(rnd(), rnd(), rnd()) * 3.0;
            // Aim at the shared vertex half the time.
            let d = if rnd() > 0.0 {
                shared - o
            } else {
                Vec3::new(rnd(), rnd(), rnd())
            };
            if d == Vec3::ZERO {
                continue;
            }
            let r4 = TriRay4::new(o, d);
            for cull in [false, true] {
                let h = intersect4(&r4, &p, 0.0, f32::INFINITY, cull);
                for lane in 0..4 {
                    let s = intersect(&r4.scalar, &p.lane(lane), 0.0, f32::INFINITY, cull);
                    let got = (h.mask >> lane & 1 == 1).then(|| TriHit {
                        t: h.t[lane],
                        u: h.u[lane],
                        v: h.v[lane],
                    });
                    assert_eq!(got, s, "lane {lane}");
                }
            }
        }
    }

    #[test]
    fn negative_dominant_axis_keeps_winding() {
        // Normal +x; ray along −x is front facing, along +x back facing.
        let t = tri([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        let r = TriRay::new(Vec3::new(3.0, 0.2, 0.2), Vec3::new(-1.0, 0.1, 0.1));
        assert!(intersect(&r, &t, 0.0, f32::INFINITY, true).is_some());
        let r = TriRay::new(Vec3::new(-3.0, 0.2, 0.2), Vec3::new(1.0, -0.01, 0.01));
        assert!(intersect(&r, &t, 0.0, f32::INFINITY, true).is_none());
        assert!(intersect(&r, &t, 0.0, f32::INFINITY, false).is_some());
    }
}
