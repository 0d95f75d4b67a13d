//! Rays and the two records of the two-phase intersection: a small [`Hit`] found by traversal,
//! and the full [`Interaction`] built once for the closest hit.

use glam::{Vec2, Vec3, Vec3A};

/// A ray `origin + t·dir`. `dir` need not be unit length: `t` is measured in units of `dir`.
/// Laid out as six f32s, origin then direction (`repr(C)`), which the packets' transposition
/// of eight rays into lanes relies on.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl Ray {
    /// The ray from `origin` along `dir`.
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        Ray { origin, dir }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + t * self.dir
    }
}

/// The cheap result of traversal: which instance, which primitive, where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit (same in world and object space).
    pub t: f32,
    /// Index into [`crate::SceneDesc::instances`].
    pub instance: u32,
    /// Triangle index for meshes; part index for analytic shapes (Cuboid face 0..6 in the
    /// order +z, −z, −x, +x, +y, −y; Cone 0 sides, 1 bottom; Cylinder 0 sides, 1 top,
    /// 2 bottom; Sphere 0).
    pub prim: u32,
    /// Barycentric coordinates of the hit in the triangle (weights of vertex 1 and 2), or
    /// shape-specific surface coordinates for analytic shapes.
    pub u: f32,
    pub v: f32,
}

/// The full surface record of the closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interaction {
    /// World-space hit point.
    pub p: Vec3,
    /// World-space unit geometric normal, oriented as the surface's front (outward for
    /// analytic shapes, counter-clockwise side for triangles).
    pub n_geom: Vec3,
    /// World-space unit shading normal (interpolated, by the inverse transpose), not flipped.
    pub n_shading: Vec3,
    /// Diffuse colour and transparency `[r, g, b, t]` after bindings.
    pub color: [f32; 4],
    pub instance: u32,
    /// Per-axis bound of the rounding error in `p` (the exact surface point lies within
    /// `p ± p_error`), widened by the error with which the intersection tests see a ray that
    /// starts at `p` (the f32 trip into object space; for triangles, the watertight test's
    /// error in t, which grows with the triangle's size): rays leaving the surface are offset
    /// by it ([`Interaction::spawn`]), so they never hit the surface they leave.
    pub p_error: Vec3,
    /// Texture coordinates (s, t) after the texture matrix, for instances whose material has
    /// a texture (zero otherwise; a sphere map's are computed in shading).
    pub uv: Vec2,
    /// World-space gradients ∇s, ∇t along the surface (zero where untextured): what the
    /// footprint of a ray maps through to choose a mip level.
    pub duv: [Vec3; 2],
}

/// γ(n) = n·u / (1 − n·u) with u = 2⁻²⁴, the f32 unit roundoff: the relative error bound of
/// n chained floating-point operations (Higham; pbrt-v4 §6.8).
#[inline]
pub(crate) fn gamma(n: u32) -> f32 {
    let nu = n as f32 * f32::EPSILON * 0.5;
    nu / (1.0 - nu)
}

/// Error bound of `m·p + t` computed in f32 where `p` itself is off by up to `p_err`:
/// γ(3)·(|M|·|p| + |t|) + (1 + γ(3))·|M|·p_err (pbrt-v4 §6.8.6). In 128-bit lanes, each the
/// scalar operation in the scalar order.
#[inline(always)]
pub(crate) fn transformed_error(m: &glam::Affine3A, p: Vec3A, p_err: Vec3A) -> Vec3A {
    let abs = abs_linear(m);
    gamma(3) * (abs * p.abs() + m.translation.abs()) + (1.0 + gamma(3)) * (abs * p_err)
}

/// The error, pulled back to world space by `world_from_object`, with which
/// `object_from_world` (computed in f32) maps the world point `p`: what the object-space tests
/// see of a ray origin at `p`.
#[inline(always)]
pub(crate) fn inverse_mapping_error(
    world_from_object: &glam::Affine3A,
    object_from_world: &glam::Affine3A,
    p: Vec3A,
) -> Vec3A {
    abs_linear(world_from_object) * transformed_error(object_from_world, p, Vec3A::ZERO)
}

/// |M| element by element, of the linear part of `m`.
#[inline]
fn abs_linear(m: &glam::Affine3A) -> glam::Mat3A {
    let c = &m.matrix3;
    glam::Mat3A::from_cols(c.x_axis.abs(), c.y_axis.abs(), c.z_axis.abs())
}

impl Interaction {
    /// Where a ray leaving the surface towards `dir` starts: `p` moved along the geometric
    /// normal, to the side `dir` goes, by the projection of the error box onto the normal
    /// (times a safety factor), then rounded away from `p`, so that it lies off the surface on
    /// that side whatever the rounding in `p` (pbrt-v4's `OffsetRayOrigin`). The distance
    /// scales with the magnitudes involved, so the same holds at scene scales 1e-4 and 1e4.
    ///
    /// Inlined, as [`Interaction::spawn`] and [`Interaction::spawn_to`] are: out of line, each
    /// call read the interaction and the direction its caller had just stored through failed
    /// store forwarding (wider loads than the stores), a stall perf showed on the first
    /// instruction using them; inlined, spheres.iv and glass.iv frames took 0.85–0.89× the
    /// time (BENCHMARKS.md, issue 9).
    #[inline(always)]
    pub fn offset_origin(&self, dir: Vec3) -> Vec3 {
        let n = self.n_geom;
        // Twice the bound, as a margin: the bounds of the tests' own arithmetic (the inverse
        // transform, the watertight test's t) are estimates of a few ulps each.
        let d = 2.0 * n.abs().dot(self.p_error);
        let mut offset = d * n;
        if dir.dot(n) < 0.0 {
            offset = -offset;
        }
        let po = self.p + offset;
        let away = |po: f32, off: f32| {
            if off > 0.0 {
                po.next_up()
            } else if off < 0.0 {
                po.next_down()
            } else {
                po
            }
        };
        Vec3::new(
            away(po.x, offset.x),
            away(po.y, offset.y),
            away(po.z, offset.z),
        )
    }

    /// A ray leaving the surface along `dir` (its origin from [`Interaction::offset_origin`]);
    /// trace it from t = 0.
    #[inline(always)]
    pub fn spawn(&self, dir: Vec3) -> Ray {
        Ray::new(self.offset_origin(dir), dir)
    }

    /// A ray from the surface to the point `target`, reached at t = 1 (shadow rays towards a
    /// point light: test 0 < t < 1 − ε).
    #[inline(always)]
    pub fn spawn_to(&self, target: Vec3) -> Ray {
        let o = self.offset_origin(target - self.p);
        Ray::new(o, target - o)
    }
}
