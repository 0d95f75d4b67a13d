//! Watertight ray/triangle intersection and the triangle layout stored in mesh BVH leaves.

use glam::Vec3;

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
    org: [f32; 3],
    k: [usize; 3],
    /// Shear constants Sx, Sy, Sz.
    s: [f32; 3],
}

impl TriRay {
    /// Prepares `origin + t·dir`. `dir` must be non-zero and finite.
    #[inline]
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
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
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
