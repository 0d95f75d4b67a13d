//! Rays and the two records of the two-phase intersection: a small [`Hit`] found by traversal,
//! and the full [`Interaction`] built once for the closest hit.

use glam::Vec3;

/// A ray `origin + t·dir`. `dir` need not be unit length: `t` is measured in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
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
}
