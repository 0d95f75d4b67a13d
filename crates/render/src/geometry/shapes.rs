//! Analytic shapes (Sphere, Cuboid, Cone, Cylinder) intersected in their own object space.
//!
//! The caller maps the world ray into object space with `object_from_world`: the origin as a
//! point, the direction as a vector, *not renormalised*, so that the ray parameter `t` is the
//! same in both spaces and the hit can be compared with hits in other instances. This makes
//! every shape correct under any invertible affine transform, anisotropic scale and shear
//! included. The quadrics are solved in double precision (same speed as single on scalar
//! code, and far better near a cone's apex or for grazing rays); `t` is returned as f32.
//!
//! Each test returns the closest hit with `t_min < t ≤ t_max` (inclusive above, so the caller
//! can break exact ties) and its part index (`Hit::prim`). With `cull_back`, hits on the inside
//! surface (where the outward normal faces along the ray) are ignored.

use std::f64::consts::PI;

use glam::{DVec3, Vec3};

use crate::bvh::Aabb;
use crate::scene::{Cone, Cylinder};

/// A validated analytic shape: positive finite sizes, at least one part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Analytic {
    Sphere { radius: f32 },
    Cuboid { half: Vec3 },
    Cone(Cone),
    Cylinder(Cylinder),
}

/// A candidate surface crossing: ray parameter, part, and whether it is on the outside.
#[derive(Clone, Copy)]
struct Cand {
    t: f64,
    prim: u32,
    front: bool,
}

/// Picks the closest acceptable candidate (lower part on exact ties).
#[inline]
fn closest(cands: &[Cand], t_min: f32, t_max: f32, cull_back: bool) -> Option<(f32, u32)> {
    let mut best: Option<(f32, u32)> = None;
    for c in cands {
        if cull_back && !c.front {
            continue;
        }
        let t = c.t as f32;
        if !(t > t_min && t <= t_max) {
            continue;
        }
        match best {
            Some((bt, bp)) if bt < t || (bt == t && bp <= c.prim) => {}
            _ => best = Some((t, c.prim)),
        }
    }
    best
}

/// Roots of `a t² + 2 b t + c = 0`, smaller first, in the numerically stable form
/// (`q = −(b + sign(b)·√Δ)`, roots `q/a` and `c/q`), which avoids the cancellation of
/// `−b ± √Δ` when `|b| ≈ √Δ`. `a = 0` yields the linear root and ±∞; no real root: `None`.
#[inline]
fn quadratic(a: f64, b: f64, c: f64, disc: f64) -> Option<(f64, f64)> {
    if disc.is_nan() || disc < 0.0 {
        return None;
    }
    let q = -(b + disc.sqrt().copysign(b));
    let (t0, t1) = (q / a, c / q);
    Some((t0.min(t1), t0.max(t1)))
}

impl Analytic {
    /// Closest hit of the object-space ray `o + t·d` (see the module docs).
    #[inline]
    pub fn intersect(
        &self,
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
        cull_back: bool,
    ) -> Option<(f32, u32)> {
        let (o, d) = (o.as_dvec3(), d.as_dvec3());
        match *self {
            Analytic::Sphere { radius } => sphere(o, d, radius as f64, t_min, t_max, cull_back),
            Analytic::Cuboid { half } => cuboid(o, d, half.as_dvec3(), t_min, t_max, cull_back),
            Analytic::Cone(c) => cone(o, d, &c, t_min, t_max, cull_back),
            Analytic::Cylinder(c) => cylinder(o, d, &c, t_min, t_max, cull_back),
        }
    }

    /// [`Analytic::surface_point`] of a box of half-extents `half`, inlined into its caller
    /// (the interaction of a world-space box, once a hit): out of line, the call read the
    /// shape and the point its caller had just stored through failed store forwarding.
    #[inline(always)]
    pub fn cuboid_surface_point(half: Vec3, p: Vec3, prim: u32) -> (Vec3, Vec3) {
        let (q, n, _) = cuboid_surface(p.as_dvec3(), half.as_dvec3(), prim);
        (q.as_vec3(), n.as_vec3())
    }

    /// The object-space box.
    pub fn bounds(&self) -> Aabb {
        let h = match *self {
            Analytic::Sphere { radius } => Vec3::splat(radius),
            Analytic::Cuboid { half } => half,
            Analytic::Cone(c) => Vec3::new(c.bottom_radius, 0.5 * c.height, c.bottom_radius),
            Analytic::Cylinder(c) => Vec3::new(c.radius, 0.5 * c.height, c.radius),
        };
        Aabb::new(-h, h)
    }

    /// The point moved onto the surface and the outward unit normal at an object-space hit
    /// point on part `prim`, without the surface coordinates (see [`Analytic::surface_uv`]):
    /// shading needs only these, and the coordinates cost trigonometry.
    pub fn surface_point(&self, p: Vec3, prim: u32) -> (Vec3, Vec3) {
        let p = p.as_dvec3();
        let (p, n) = match *self {
            Analytic::Sphere { radius } => {
                let r = radius as f64;
                let n = sphere_normal(p);
                (n * r, n)
            }
            Analytic::Cuboid { half } => {
                let (q, n, _) = cuboid_surface(p, half.as_dvec3(), prim);
                (q, n)
            }
            Analytic::Cylinder(c) => {
                let (r, hh) = (c.radius as f64, 0.5 * c.height as f64);
                match prim {
                    0 => {
                        let (x, z) = radial(p);
                        let y = p.y.clamp(-hh, hh);
                        (DVec3::new(x * r, y, z * r), DVec3::new(x, 0.0, z))
                    }
                    1 => (DVec3::new(p.x, hh, p.z), DVec3::Y),
                    _ => (DVec3::new(p.x, -hh, p.z), DVec3::NEG_Y),
                }
            }
            Analytic::Cone(c) => {
                let (r, h) = (c.bottom_radius as f64, c.height as f64);
                let hh = 0.5 * h;
                if prim == 0 {
                    let y = p.y.clamp(-hh, hh);
                    // Radius at height y: R·(h/2 − y)/h, zero at the apex.
                    let rho_surface = r * (hh - y) / h;
                    let rho = (p.x * p.x + p.z * p.z).sqrt();
                    let (x, z) = radial(p);
                    let n = if rho > 0.0 {
                        DVec3::new(x, r / h, z).normalize()
                    } else {
                        DVec3::Y
                    };
                    (DVec3::new(x * rho_surface, y, z * rho_surface), n)
                } else {
                    (DVec3::new(p.x, -hh, p.z), DVec3::NEG_Y)
                }
            }
        };
        (p.as_vec3(), n.as_vec3())
    }

    /// The surface coordinates `(u, v)` in [0, 1]² at an object-space hit point on part
    /// `prim`.
    ///
    /// Coordinates: Sphere u = longitude (see [`longitude`]), v = latitude from the south
    /// pole; Cuboid faces the two other object coordinates in x, y, z order mapped from
    /// [−half, half] to [0, 1]; Cone and Cylinder sides u = longitude, v = height from the
    /// bottom; caps (x, z) mapped from [−r, r] to [0, 1].
    pub fn surface_uv(&self, p: Vec3, prim: u32) -> [f32; 2] {
        let p = p.as_dvec3();
        let uv = match *self {
            Analytic::Sphere { .. } => {
                let n = sphere_normal(p);
                [longitude(n), 0.5 + n.y.clamp(-1.0, 1.0).asin() / PI]
            }
            Analytic::Cuboid { half } => cuboid_surface(p, half.as_dvec3(), prim).2,
            Analytic::Cylinder(c) => {
                let (r, hh) = (c.radius as f64, 0.5 * c.height as f64);
                match prim {
                    0 => {
                        let (x, z) = radial(p);
                        let y = p.y.clamp(-hh, hh);
                        [longitude(DVec3::new(x, 0.0, z)), (y + hh) / (2.0 * hh)]
                    }
                    _ => cap_uv(p, r),
                }
            }
            Analytic::Cone(c) => {
                let (r, h) = (c.bottom_radius as f64, c.height as f64);
                let hh = 0.5 * h;
                if prim == 0 {
                    let y = p.y.clamp(-hh, hh);
                    let (x, z) = radial(p);
                    [longitude(DVec3::new(x, 0.0, z)), (y + hh) / h]
                } else {
                    cap_uv(p, r)
                }
            }
        };
        [uv[0] as f32, uv[1] as f32]
    }
}

/// The unit direction of `p` from the centre (+y at the centre itself).
#[inline]
fn sphere_normal(p: DVec3) -> DVec3 {
    let len = p.length();
    if len > 0.0 {
        p / len
    } else {
        DVec3::Y
    }
}

/// The unit direction of `p` from the y axis in the xz plane ((0, 1) on the axis).
#[inline]
fn radial(p: DVec3) -> (f64, f64) {
    let rho = (p.x * p.x + p.z * p.z).sqrt();
    if rho > 0.0 {
        (p.x / rho, p.z / rho)
    } else {
        (0.0, 1.0)
    }
}

/// Longitude of a direction around +y in [0, 1): 0 at −z, then −x (0.25), +z (0.5), +x
/// (0.75), counter-clockwise seen from +y.
fn longitude(n: DVec3) -> f64 {
    let a = (-n.x).atan2(-n.z);
    let u = a / (2.0 * PI);
    if u < 0.0 {
        u + 1.0
    } else {
        u
    }
}

fn cap_uv(p: DVec3, r: f64) -> [f64; 2] {
    [0.5 + 0.5 * p.x / r, 0.5 + 0.5 * p.z / r]
}

/// Face axis and sign for Cuboid faces 0..6 = +z, −z, −x, +x, +y, −y.
const FACES: [(usize, f64); 6] = [
    (2, 1.0),
    (2, -1.0),
    (0, -1.0),
    (0, 1.0),
    (1, 1.0),
    (1, -1.0),
];

/// The axis and sign (±1) of Cuboid face `prim`; numbers past 5 are face 5 (−y).
#[inline(always)]
pub(crate) fn cuboid_face(prim: u32) -> (usize, f64) {
    FACES[(prim as usize).min(5)]
}

const fn face_of(axis: usize, positive: bool) -> u32 {
    match (axis, positive) {
        (2, true) => 0,
        (2, false) => 1,
        (0, false) => 2,
        (0, true) => 3,
        (1, true) => 4,
        _ => 5,
    }
}

/// The faces a ray moving along `axis` (towards +axis if `positive`) enters and leaves its
/// slab through: it enters through the face it moves away from.
const fn slab_faces(axis: usize, positive: bool) -> (u32, u32) {
    (face_of(axis, !positive), face_of(axis, positive))
}

#[inline(always)]
fn cuboid_surface(p: DVec3, half: DVec3, prim: u32) -> (DVec3, DVec3, [f64; 2]) {
    let (axis, sign) = cuboid_face(prim);
    let mut q = p.clamp(-half, half);
    q[axis] = sign * half[axis];
    let mut n = DVec3::ZERO;
    n[axis] = sign;
    // The two in-face axes in x, y, z order.
    let (ua, va) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let coord = |a: usize| {
        if half[a] > 0.0 {
            0.5 + 0.5 * q[a] / half[a]
        } else {
            0.5
        }
    };
    (q, n, [coord(ua), coord(va)])
}

fn sphere(o: DVec3, d: DVec3, r: f64, t_min: f32, t_max: f32, cull: bool) -> Option<(f32, u32)> {
    let a = d.length_squared();
    let b = o.dot(d);
    let c = o.length_squared() - r * r;
    // Δ = b² − ac computed as a·(r² − |o − (b/a)·d|²): the vector to the ray's closest point
    // to the centre is small and exact-ish, while b² − ac cancels catastrophically for
    // distant origins (Haines et al., "Precision Improvements for Ray/Sphere Intersection",
    // Ray Tracing Gems 2019).
    let f = o - (b / a) * d;
    let disc = a * (r * r - f.length_squared());
    let (t0, t1) = quadratic(a, b, c, disc)?;
    sphere_roots(t0, t1, t_min, t_max, cull)
}

/// A sphere's answer from its two roots `t0 ≤ t1`: the near one (the outside) if it lies in
/// `(t_min, t_max]`, else, without culling, the far one (the inside). This is [`closest`] of
/// the two: rounding to f32 keeps them ordered, and on equal `t` the first, of the same
/// part, stays. Shared by [`sphere`] and [`sphere_lanes`], so both choose alike.
#[inline(always)]
fn sphere_roots(t0: f64, t1: f64, t_min: f32, t_max: f32, cull: bool) -> Option<(f32, u32)> {
    let within = |t: f32| t > t_min && t <= t_max;
    let (near, far) = (t0 as f32, t1 as f32);
    if within(near) {
        Some((near, 0))
    } else if !cull && within(far) {
        Some((far, 0))
    } else {
        None
    }
}

/// Eight rays in AVX lanes for the lane tests of one shape ([`sphere_lanes`],
/// [`cuboid_lanes`]): origins relative to the shape's centre and directions, in f32 as the
/// scalar tests get them, each lane's `(t_min, t_max]`, and the lanes to test.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct LaneRays<'a> {
    pub o: [crate::simd::avx::F8; 3],
    pub d: [crate::simd::avx::F8; 3],
    pub t_min: &'a [f32; 8],
    pub t_max: &'a [f32; 8],
    pub lanes: u32,
}

/// [`sphere`] for the lanes of `rays` at once: the lanes hit and their `t`. Lane by lane
/// the same operations in double precision as `sphere`, in the same order, and the same
/// choice of root ([`sphere_roots`]), so each answer is bit for bit the scalar one; four
/// lanes share each vector division and square root, whose latency one lane at a time was
/// most of a sphere test's time.
///
/// Only call this from a function compiled with `#[target_feature(enable = "avx")]` after
/// checking the CPU ([`crate::simd::wide_simd`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn sphere_lanes(rays: &LaneRays, radius: f32, cull: bool) -> (u32, [f32; 8]) {
    use crate::simd::avx::D4;
    let LaneRays {
        o,
        d,
        t_min,
        t_max,
        lanes,
    } = *rays;
    let (r, mut hit, mut t) = (radius as f64, 0u32, [0.0f32; 8]);
    // Not `array::map`: its closure is not inlined into an AVX caller.
    let (ox, oy, oz) = (D4::halves(o[0]), D4::halves(o[1]), D4::halves(o[2]));
    let (dx, dy, dz) = (D4::halves(d[0]), D4::halves(d[1]), D4::halves(d[2]));
    for h in 0..2 {
        if lanes >> (4 * h) & 0xf == 0 {
            continue;
        }
        let (ox, oy, oz, dx, dy, dz) = (ox[h], oy[h], oz[h], dx[h], dy[h], dz[h]);
        let dot = |ax: D4, ay: D4, az: D4, bx: D4, by: D4, bz: D4| {
            ax.mul(bx).add(ay.mul(by)).add(az.mul(bz))
        };
        let rr = D4::splat(r * r);
        let a = dot(dx, dy, dz, dx, dy, dz);
        let b = dot(ox, oy, oz, dx, dy, dz);
        let c = dot(ox, oy, oz, ox, oy, oz).sub(rr);
        let k = b.div(a);
        let (fx, fy, fz) = (ox.sub(k.mul(dx)), oy.sub(k.mul(dy)), oz.sub(k.mul(dz)));
        let disc = a.mul(rr.sub(dot(fx, fy, fz, fx, fy, fz)));
        // `quadratic`: no root where Δ is NaN or negative.
        let real = disc.ge(D4::splat(0.0)).bits();
        let q = b.add(disc.sqrt().copysign(b)).neg();
        let (t0, t1) = (q.div(a), c.div(q));
        let (near, far) = (t0.min_num(t1).to_array(), t0.max_num(t1).to_array());
        for i in 0..4 {
            let l = 4 * h + i;
            if lanes >> l & 1 == 0 || real >> i & 1 == 0 {
                continue;
            }
            if let Some((th, _)) = sphere_roots(near[i], far[i], t_min[l], t_max[l], cull) {
                (hit, t[l]) = (hit | 1 << l, th);
            }
        }
    }
    (hit, t)
}

/// [`cuboid`] for the lanes of `rays` at once: the lanes hit, their `t` and their faces.
/// The slab distances are `cuboid`'s double-precision quotients, four lanes a vector
/// division, and each lane then picks its entry, exit and answer as `cuboid` does
/// ([`through_slabs`]), so the answers are bit for bit the scalar ones.
///
/// Only call this from a function compiled with `#[target_feature(enable = "avx")]` after
/// checking the CPU ([`crate::simd::wide_simd`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn cuboid_lanes(rays: &LaneRays, half: Vec3, cull: bool) -> (u32, [f32; 8], [u32; 8]) {
    use crate::simd::avx::D4;
    let LaneRays {
        o,
        d,
        t_min,
        t_max,
        lanes,
    } = *rays;
    let (mut hit, mut t, mut face) = (0u32, [0.0f32; 8], [0u32; 8]);
    // Not `array::map`: its closure is not inlined into an AVX caller.
    let o = [D4::halves(o[0]), D4::halves(o[1]), D4::halves(o[2])];
    let d = [D4::halves(d[0]), D4::halves(d[1]), D4::halves(d[2])];
    let h = [half.x as f64, half.y as f64, half.z as f64];
    for g in 0..2 {
        if lanes >> (4 * g) & 0xf == 0 {
            continue;
        }
        // Per axis: the entry and exit distances, whether the ray moves towards +axis,
        // whether it runs parallel (d = 0), and whether it then misses the slab.
        let (mut tn, mut tf) = ([[0.0f64; 4]; 3], [[0.0f64; 4]; 3]);
        let (mut pos, mut flat, mut off) = ([0u32; 3], [0u32; 3], 0u32);
        for a in 0..3 {
            let (oa, da, ha) = (o[a][g], d[a][g], D4::splat(h[a]));
            let ta = ha.neg().sub(oa).div(da);
            let tb = ha.sub(oa).div(da);
            let p = da.gt(D4::splat(0.0));
            let z = da.eq(D4::splat(0.0));
            (pos[a], flat[a]) = (p.bits(), z.bits());
            off |= z.bits() & oa.abs().gt(ha).bits();
            // Parallel inside: (−∞, +∞), as `cuboid`'s slab.
            let inf = D4::splat(f64::INFINITY);
            tn[a] = tb.select(ta, p).select(inf.neg(), z).to_array();
            tf[a] = ta.select(tb, p).select(inf, z).to_array();
        }
        for i in 0..4 {
            let l = 4 * g + i;
            if lanes >> l & 1 == 0 || off >> i & 1 != 0 {
                continue;
            }
            let slab = |a: usize| {
                let (enter, leave) = if flat[a] >> i & 1 != 0 {
                    (0, 0)
                } else {
                    slab_faces(a, pos[a] >> i & 1 != 0)
                };
                (tn[a][i], tf[a][i], enter, leave)
            };
            if let Some((th, fh)) =
                through_slabs([slab(0), slab(1), slab(2)], t_min[l], t_max[l], cull)
            {
                (hit, t[l], face[l]) = (hit | 1 << l, th, fh);
            }
        }
    }
    (hit, t, face)
}

fn cuboid(
    o: DVec3,
    d: DVec3,
    half: DVec3,
    t_min: f32,
    t_max: f32,
    cull: bool,
) -> Option<(f32, u32)> {
    // One slab: where the ray enters and leaves it and through which faces, or `None` when
    // it runs parallel to the slab outside it. Parallel inside: (−∞, +∞), which no other
    // slab's bounds lose to.
    let slab = |axis: usize, o: f64, d: f64, h: f64| {
        if d == 0.0 {
            return (o.abs() <= h).then_some((f64::NEG_INFINITY, f64::INFINITY, 0, 0));
        }
        let ta = (-h - o) / d;
        let tb = (h - o) / d;
        // −h − o < h − o (h > 0): moving towards +axis `ta` is the entry. (`ta.min(tb)` and
        // `ta.max(tb)` without their NaN handling: the quotients of a finite ray are not NaN.)
        let (enter, leave) = slab_faces(axis, d > 0.0);
        Some(if d > 0.0 {
            (ta, tb, enter, leave)
        } else {
            (tb, ta, enter, leave)
        })
    };
    let (x, y, z) = (
        slab(0, o.x, d.x, half.x)?,
        slab(1, o.y, d.y, half.y)?,
        slab(2, o.z, d.z, half.z)?,
    );
    through_slabs([x, y, z], t_min, t_max, cull)
}

/// A box's answer from its three slabs, each `(entry t, exit t, entry face, exit face)` (a
/// slab the ray runs parallel to, inside it: (−∞, +∞)): the latest entry and the earliest
/// exit, the lower axis keeping its face on equal t, then [`closest`] of the two. Shared by
/// [`cuboid`] and [`cuboid_lanes`], so both choose alike.
#[inline(always)]
fn through_slabs(
    slabs: [(f64, f64, u32, u32); 3],
    t_min: f32,
    t_max: f32,
    cull: bool,
) -> Option<(f32, u32)> {
    let [x, y, z] = slabs;
    let (mut near, mut near_face) = (x.0, x.2);
    let (mut far, mut far_face) = (x.1, x.3);
    for s in [y, z] {
        if s.0 > near {
            (near, near_face) = (s.0, s.2);
        }
        if s.1 < far {
            (far, far_face) = (s.1, s.3);
        }
    }
    if near > far {
        return None;
    }
    closest(
        &[
            Cand {
                t: near,
                prim: near_face,
                front: true,
            },
            Cand {
                t: far,
                prim: far_face,
                front: false,
            },
        ],
        t_min,
        t_max,
        cull,
    )
}

fn cylinder(
    o: DVec3,
    d: DVec3,
    cyl: &Cylinder,
    t_min: f32,
    t_max: f32,
    cull: bool,
) -> Option<(f32, u32)> {
    let (r, hh) = (cyl.radius as f64, 0.5 * cyl.height as f64);
    let mut cands = [Cand {
        t: f64::NAN,
        prim: 0,
        front: false,
    }; 4];
    let mut n = 0;
    if cyl.parts & Cylinder::SIDES != 0 {
        // x² + z² = r² along the ray.
        let a = d.x * d.x + d.z * d.z;
        let b = o.x * d.x + o.z * d.z;
        let c = o.x * o.x + o.z * o.z - r * r;
        if a > 0.0 {
            if let Some((t0, t1)) = quadratic(a, b, c, b * b - a * c) {
                for t in [t0, t1] {
                    let p = o + t * d;
                    if p.y.abs() <= hh {
                        let front = p.x * d.x + p.z * d.z <= 0.0;
                        cands[n] = Cand { t, prim: 0, front };
                        n += 1;
                    }
                }
            }
        }
    }
    if d.y != 0.0 {
        for (part, y, prim) in [(Cylinder::TOP, hh, 1u32), (Cylinder::BOTTOM, -hh, 2u32)] {
            if cyl.parts & part == 0 {
                continue;
            }
            let t = (y - o.y) / d.y;
            let p = o + t * d;
            if p.x * p.x + p.z * p.z <= r * r {
                // The top faces +y: seen from outside when the ray goes down.
                let front = (d.y < 0.0) == (y > 0.0);
                cands[n] = Cand { t, prim, front };
                n += 1;
            }
        }
    }
    closest(&cands[..n], t_min, t_max, cull)
}

fn cone(o: DVec3, d: DVec3, cone: &Cone, t_min: f32, t_max: f32, cull: bool) -> Option<(f32, u32)> {
    let (r, h) = (cone.bottom_radius as f64, cone.height as f64);
    let hh = 0.5 * h;
    let k2 = (r / h) * (r / h);
    let mut cands = [Cand {
        t: f64::NAN,
        prim: 0,
        front: false,
    }; 3];
    let mut n = 0;
    if cone.parts & Cone::SIDES != 0 {
        // x² + z² = k²·w² with w = h/2 − y the distance below the apex; along the ray
        // w = w0 − t·dy.
        let w0 = hh - o.y;
        let a = d.x * d.x + d.z * d.z - k2 * d.y * d.y;
        let b = o.x * d.x + o.z * d.z + k2 * w0 * d.y;
        let c = o.x * o.x + o.z * o.z - k2 * w0 * w0;
        if let Some((t0, t1)) = quadratic(a, b, c, b * b - a * c) {
            for t in [t0, t1] {
                let p = o + t * d;
                // Only the lower nappe between apex and base is the cone.
                if p.y.abs() <= hh {
                    // Outward gradient of x² + z² − k²w²: (x, k²·w, z).
                    let g = DVec3::new(p.x, k2 * (hh - p.y), p.z);
                    cands[n] = Cand {
                        t,
                        prim: 0,
                        front: g.dot(d) <= 0.0,
                    };
                    n += 1;
                }
            }
        }
    }
    if cone.parts & Cone::BOTTOM != 0 && d.y != 0.0 {
        let t = (-hh - o.y) / d.y;
        let p = o + t * d;
        if p.x * p.x + p.z * p.z <= r * r {
            // The base faces −y: seen from outside when the ray goes up.
            cands[n] = Cand {
                t,
                prim: 1,
                front: d.y > 0.0,
            };
            n += 1;
        }
    }
    closest(&cands[..n], t_min, t_max, cull)
}

#[cfg(test)]
mod tests {
    use super::*;

    const INF: f32 = f32::INFINITY;

    #[test]
    fn quadratic_roots_are_ordered_and_stable() {
        // t² − 2·1e4·t + 1 = 0 (b = −1e4, Δ = 1e8 − 1): roots 1e4 ± √Δ. The small one is
        // 1/(1e4 + √Δ) ≈ 5.0000000125e-5; the naive 1e4 − √Δ keeps only ~8 digits of it.
        let disc: f64 = 1e8 - 1.0;
        let (t0, t1) = quadratic(1.0, -1e4, 1.0, disc).unwrap();
        let small = 1.0 / (1e4 + disc.sqrt());
        assert!(((t0 - small) / small).abs() < 1e-15, "{t0} vs {small}");
        assert!(((t1 - (1e4 + disc.sqrt())) / t1).abs() < 1e-15, "{t1}");
    }

    #[test]
    fn sphere_from_outside_and_inside() {
        let s = Analytic::Sphere { radius: 2.0 };
        // From z = 5 along −z: enters at z = 2 (t = 3).
        let o = Vec3::new(0.0, 0.0, 5.0);
        assert_eq!(s.intersect(o, -Vec3::Z, 0.0, INF, false), Some((3.0, 0)));
        // From the centre: only the far side, t = r = 2.
        assert_eq!(
            s.intersect(Vec3::ZERO, Vec3::X, 0.0, INF, false),
            Some((2.0, 0))
        );
        // CullBack ignores the inside surface.
        assert_eq!(s.intersect(Vec3::ZERO, Vec3::X, 0.0, INF, true), None);
    }

    /// Eight lanes of [`sphere_lanes`] against [`sphere`] lane by lane.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn sphere_lanes_of(
        o: &[Vec3; 8],
        d: &[Vec3; 8],
        r: f32,
        t_min: &[f32; 8],
        t_max: &[f32; 8],
        cull: bool,
        lanes: u32,
    ) -> (u32, [f32; 8]) {
        use crate::simd::avx::F8;
        let axis = |v: &[Vec3; 8], a: usize| F8::from_array(&std::array::from_fn(|l| v[l][a]));
        let (o8, d8) = (
            [axis(o, 0), axis(o, 1), axis(o, 2)],
            [axis(d, 0), axis(d, 1), axis(d, 2)],
        );
        let rays = LaneRays {
            o: o8,
            d: d8,
            t_min,
            t_max,
            lanes,
        };
        sphere_lanes(&rays, r, cull)
    }

    /// Bit for bit the scalar test's answers, on rays from outside, inside and on the
    /// sphere, grazing it (Δ ≈ 0), missing it, with hits behind, within and beyond the t
    /// range, culled or not, and lanes left out.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn sphere_lanes_are_the_scalar_sphere_test() {
        assert!(crate::simd::wide_simd(), "this test needs AVX");
        let mut next = crate::testing::uniforms(0x9e37_79b9_7f4a_7c15u64);
        let (mut hits, mut inside, mut far_hits) = (0, 0, 0);
        for round in 0..4000 {
            let r = 0.1 + 3.0 * next();
            let (mut o, mut d) = ([Vec3::ZERO; 8], [Vec3::ZERO; 8]);
            let (mut t_min, mut t_max) = ([0.0f32; 8], [0.0f32; 8]);
            for l in 0..8 {
                let u = Vec3::new(next(), next(), next()) * 2.0 - Vec3::ONE;
                o[l] = match round % 5 {
                    0 => u * 4.0 * r,                       // anywhere
                    1 => u.normalize_or(Vec3::X) * r * 0.5, // inside
                    2 => u.normalize_or(Vec3::X) * r,       // on the surface (rounded)
                    3 => Vec3::new(0.0, 0.0, -3.0 * r),     // towards the rim
                    _ => Vec3::new(r, 0.0, 0.0),            // exactly on it: a root at t = 0
                };
                let aim = Vec3::new(r * (2.0 * next() - 1.0), r * (2.0 * next() - 1.0), 0.0);
                d[l] = match round % 5 {
                    3 => (Vec3::new(aim.x.signum() * r, aim.y, 0.0) - o[l]) * (0.5 + next()),
                    _ => (aim - o[l] + u * 0.1) * (0.5 + 2.0 * next()),
                };
                t_min[l] = [0.0, 0.3, 1.0][l % 3];
                t_max[l] = [f32::INFINITY, 2.0, 0.9][(l / 3) % 3];
            }
            let lanes = (round as u32 * 0x9d) & 0xff | 1;
            for cull in [false, true] {
                let (hit, t) = unsafe { sphere_lanes_of(&o, &d, r, &t_min, &t_max, cull, lanes) };
                for l in 0..8 {
                    let want = (lanes >> l & 1 != 0)
                        .then(|| {
                            sphere(
                                o[l].as_dvec3(),
                                d[l].as_dvec3(),
                                r as f64,
                                t_min[l],
                                t_max[l],
                                cull,
                            )
                        })
                        .flatten();
                    let got = (hit >> l & 1 != 0).then(|| (t[l], 0));
                    assert_eq!(
                        got.map(|(t, p)| (t.to_bits(), p)),
                        want.map(|(t, p)| (t.to_bits(), p))
                    );
                    if want.is_some() {
                        hits += 1;
                        inside += usize::from(o[l].length() < r);
                        let near = sphere(
                            o[l].as_dvec3(),
                            d[l].as_dvec3(),
                            r as f64,
                            f32::MIN,
                            f32::INFINITY,
                            false,
                        );
                        far_hits += usize::from(near.map(|h| h.0) != want.map(|h| h.0));
                    }
                }
            }
        }
        assert!(
            hits > 5000 && inside > 500 && far_hits > 500,
            "{hits} {inside} {far_hits}"
        );
    }

    /// [`cuboid_lanes`] against [`cuboid`] lane by lane, faces included, on the grid of
    /// the tie test (rays through edges and corners, axis-parallel rays, origins on the
    /// faces' planes) in packets of eight, with varied t ranges and lanes left out.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn cuboid_lanes_are_the_scalar_box_test() {
        #[target_feature(enable = "avx")]
        unsafe fn lanes_of(
            o: &[Vec3; 8],
            d: &[Vec3; 8],
            half: Vec3,
            t: (&[f32; 8], &[f32; 8]),
            cull: bool,
            lanes: u32,
        ) -> (u32, [f32; 8], [u32; 8]) {
            use crate::simd::avx::F8;
            let axis = |v: &[Vec3; 8], a: usize| F8::from_array(&std::array::from_fn(|l| v[l][a]));
            let o8 = [axis(o, 0), axis(o, 1), axis(o, 2)];
            let d8 = [axis(d, 0), axis(d, 1), axis(d, 2)];
            let rays = LaneRays {
                o: o8,
                d: d8,
                t_min: t.0,
                t_max: t.1,
                lanes,
            };
            cuboid_lanes(&rays, half, cull)
        }
        assert!(crate::simd::wide_simd(), "this test needs AVX");
        let steps = [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0];
        let dirs = [-1.0, -0.5, -0.0, 0.0, 0.5, 1.0];
        let rays: Vec<(Vec3, Vec3)> = grid(&steps)
            .iter()
            .flat_map(|&(ox, oy, oz)| {
                grid(&dirs).into_iter().map(move |(dx, dy, dz)| {
                    let v = |x: f64, y: f64, z: f64| Vec3::new(x as f32, y as f32, z as f32);
                    (v(ox, oy, oz), v(dx, dy, dz))
                })
            })
            .collect();
        let (mut hits, mut n) = (0, 0);
        for half in [Vec3::ONE, Vec3::new(1.0, 2.0, 0.5)] {
            for (k, chunk) in rays.chunks(8).enumerate() {
                let mut o = [Vec3::ZERO; 8];
                let mut d = [Vec3::Z; 8];
                for (l, &(ro, rd)) in chunk.iter().enumerate() {
                    (o[l], d[l]) = (ro, rd);
                }
                let t_min: [f32; 8] = std::array::from_fn(|l| [0.0, 0.5, 2.0][(k + l) % 3]);
                let t_max: [f32; 8] = std::array::from_fn(|l| [f32::INFINITY, 3.0, 1.0][l % 3]);
                let lanes = (0xffu32 >> (8 - chunk.len())) & !(1 << (k % 9));
                for cull in [false, true] {
                    let (hit, t, face) =
                        unsafe { lanes_of(&o, &d, half, (&t_min, &t_max), cull, lanes) };
                    for l in 0..chunk.len() {
                        let want = (lanes >> l & 1 != 0)
                            .then(|| {
                                cuboid(
                                    o[l].as_dvec3(),
                                    d[l].as_dvec3(),
                                    half.as_dvec3(),
                                    t_min[l],
                                    t_max[l],
                                    cull,
                                )
                            })
                            .flatten();
                        let got = (hit >> l & 1 != 0).then(|| (t[l], face[l]));
                        assert_eq!(
                            got, want,
                            "ray {:?} {:?} half {half:?} cull {cull}",
                            o[l], d[l]
                        );
                        hits += usize::from(want.is_some());
                        n += 1;
                    }
                }
            }
        }
        assert!(hits > n / 20, "{hits} of {n}");
    }

    /// The slab test as first written: one axis at a time, `min`/`max` of the two plane
    /// distances, faces from `face_of` ([`cuboid`] is its unrolled, branch-light form).
    fn cuboid_by_axes(
        o: DVec3,
        d: DVec3,
        half: DVec3,
        t_min: f32,
        t_max: f32,
        cull: bool,
    ) -> Option<(f32, u32)> {
        let mut near = (f64::NEG_INFINITY, 0u32);
        let mut far = (f64::INFINITY, 0u32);
        for axis in 0..3 {
            if d[axis] == 0.0 {
                if o[axis].abs() > half[axis] {
                    return None;
                }
                continue;
            }
            let ta = (-half[axis] - o[axis]) / d[axis];
            let tb = (half[axis] - o[axis]) / d[axis];
            let positive = d[axis] > 0.0;
            if ta.min(tb) > near.0 {
                near = (ta.min(tb), face_of(axis, !positive));
            }
            if ta.max(tb) < far.0 {
                far = (ta.max(tb), face_of(axis, positive));
            }
        }
        if near.0 > far.0 {
            return None;
        }
        let cand = |(t, prim), front| Cand { t, prim, front };
        closest(&[cand(near, true), cand(far, false)], t_min, t_max, cull)
    }

    /// Every ray of a grid of origins (inside, outside, on the faces' planes) and directions
    /// (axis-parallel, diagonal: through edges and corners, where two or three slabs tie):
    /// the same answers as the per-axis test, faces of ties included.
    #[test]
    fn cuboid_breaks_ties_between_slabs_as_the_per_axis_test() {
        let steps = [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0];
        let dirs = [-1.0, -0.5, -0.0, 0.0, 0.5, 1.0];
        let mut ties = 0;
        for half in [DVec3::ONE, DVec3::new(1.0, 2.0, 0.5)] {
            for &(ox, oy, oz) in &grid(&steps) {
                for &(dx, dy, dz) in &grid(&dirs) {
                    let (o, d) = (DVec3::new(ox, oy, oz), DVec3::new(dx, dy, dz));
                    for cull in [false, true] {
                        let got = cuboid(o, d, half, 0.0, f32::INFINITY, cull);
                        assert_eq!(got, cuboid_by_axes(o, d, half, 0.0, f32::INFINITY, cull));
                        let enter = |a: usize| (-half[a] * d[a].signum() - o[a]) / d[a];
                        if got.is_some() && d.cmpne(DVec3::ZERO).all() && enter(0) == enter(1) {
                            ties += 1;
                        }
                    }
                }
            }
        }
        assert!(
            ties > 100,
            "the grid should hold rays through edges: {ties}"
        );
    }

    fn grid(v: &[f64]) -> Vec<(f64, f64, f64)> {
        let mut out = Vec::new();
        for &x in v {
            for &y in v {
                for &z in v {
                    out.push((x, y, z));
                }
            }
        }
        out
    }

    proptest::proptest! {
        /// Same answers, bit for bit, on rays with axis-parallel directions (zero
        /// components), origins on the faces' planes, through edges and corners, from inside.
        #[test]
        fn cuboid_is_the_per_axis_slab_test(
            o in proptest::array::uniform3(proptest::prop_oneof![
                -3.0f32..3.0, proptest::sample::select(vec![-3.0f32, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0])
            ]),
            d in proptest::array::uniform3(proptest::prop_oneof![
                -1.0f32..1.0, proptest::sample::select(vec![-1.0f32, -0.5, -0.0, 0.0, 0.5, 1.0])
            ]),
            t_min in proptest::sample::select(vec![0.0f32, 0.5, 2.0]),
            t_max in proptest::sample::select(vec![1.0f32, 3.0, f32::INFINITY]),
            cull in proptest::bool::ANY,
            cube in proptest::bool::ANY,
        ) {
            // A cube makes ties between axes (rays through edges and corners) common.
            let half = if cube { DVec3::ONE } else { DVec3::new(1.0, 2.0, 0.5) };
            let (o, d) = (Vec3::from(o).as_dvec3(), Vec3::from(d).as_dvec3());
            proptest::prop_assert_eq!(
                cuboid(o, d, half, t_min, t_max, cull),
                cuboid_by_axes(o, d, half, t_min, t_max, cull)
            );
        }
    }

    #[test]
    fn cuboid_faces() {
        let b = Analytic::Cuboid {
            half: Vec3::new(1.0, 2.0, 3.0),
        };
        // Along −z from z = 10: +z face (0) at z = 3, t = 7.
        assert_eq!(
            b.intersect(Vec3::new(0.0, 0.0, 10.0), -Vec3::Z, 0.0, INF, false),
            Some((7.0, 0))
        );
        // Along +y from the centre: exits through +y (4) at t = 2.
        assert_eq!(
            b.intersect(Vec3::ZERO, Vec3::Y, 0.0, INF, false),
            Some((2.0, 4))
        );
        // Along +x from x = −5: enters −x (2) at t = 4.
        assert_eq!(
            b.intersect(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 0.0, INF, false),
            Some((4.0, 2))
        );
    }
}
