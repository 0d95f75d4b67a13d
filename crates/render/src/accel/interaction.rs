//! The second phase of a query: the surface record (`Interaction`) of a hit, its point,
//! normals, colour and texture coordinates, and its curvature.

use glam::{Vec2, Vec3, Vec3A};

use super::{Fast, Kind, Scene};
use crate::geometry::shapes::Analytic;
use crate::ray::{gamma, inverse_mapping_error, transformed_error, Hit, Interaction, Ray};
use crate::scene::Shape;
use crate::shading::texture::{self, TexCoord};

/// The world form of an analytic instance ([`Scene::world_shape`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum WorldForm {
    Sphere {
        radius: f32,
    },
    /// An axis-aligned box; its faces keep the object-space part numbers.
    Box {
        half: Vec3,
    },
}

/// [`Scene::world_shape`]'s answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct WorldShape {
    pub centre: Vec3,
    pub form: WorldForm,
    pub convex: bool,
}

impl Scene {
    /// The largest curvature (1/world length) of the surface at a hit, for the spread of the
    /// ray cones it reflects: a sphere's or a cone's or cylinder's side 1/radius (under the
    /// instance's smallest scale), flat parts and meshes 0 (a mesh's interpolated normals
    /// are not looked at).
    pub(crate) fn curvature(&self, hit: &Hit) -> f32 {
        let (Some(p), Some(inst)) = (
            self.placed_of(hit.instance),
            self.desc.instances.get(hit.instance as usize),
        ) else {
            return 0.0;
        };
        let Kind::Analytic(a) = p.kind else {
            return 0.0;
        };
        let m = &inst.world_from_object.matrix3;
        let scale = m
            .x_axis
            .length()
            .min(m.y_axis.length())
            .min(m.z_axis.length());
        let radius = match a {
            Analytic::Sphere { radius } => radius,
            Analytic::Cylinder(c) if hit.prim == 0 => c.radius,
            Analytic::Cone(c) if hit.prim == 0 => c.bottom_radius,
            _ => return 0.0,
        };
        let r = radius * scale;
        if r > 0.0 && r.is_finite() {
            1.0 / r
        } else {
            0.0
        }
    }

    /// The full surface record of a hit returned by [`Scene::intersect`] for `ray`: world
    /// point, unit geometric and shading normals (object-space normals mapped by the inverse
    /// transpose of `world_from_object`, then normalised), and the colour after bindings:
    /// per-corner colours interpolated, or the material's per-part colour for analytic shapes
    /// (cycling when the list is shorter than the parts), or its diffuse and transparency.
    ///
    /// The geometric normal is the surface's front: outward for analytic shapes, the side of
    /// the CCW normal `(v1−v0)×(v2−v0)` for triangles (the side whose dot product with a
    /// front-facing ray is negative in every space). A hit that does not belong to this scene
    /// gets a record facing the ray with the default colour.
    ///
    /// `p_error` bounds the point's rounding error, for rays that leave the surface
    /// ([`Interaction::spawn`]).
    #[inline]
    pub fn interaction(&self, ray: &Ray, hit: &Hit) -> Interaction {
        self.interaction_with::<true>(ray, hit)
    }

    /// [`Scene::interaction`] inlined into its caller: for the frame's loop over a block's
    /// camera hits, where the call and the record it returns through memory cost more than
    /// the analytic shapes' own work.
    #[inline(always)]
    pub(crate) fn interaction_inline(&self, ray: &Ray, hit: &Hit) -> Interaction {
        self.interaction_with::<true>(ray, hit)
    }

    /// [`Scene::interaction`] without the error bound (`p_error` is zero): for shading that
    /// spawns no rays, which should not pay for it.
    // Always inlined: the textured interaction's extra code made the compiler stop inlining
    // it into the tile loop, which cost untextured frames 2 % more instructions.
    #[inline(always)]
    pub(crate) fn interaction_for_shading(&self, ray: &Ray, hit: &Hit) -> Interaction {
        self.interaction_with::<false>(ray, hit)
    }

    /// Instance `instance` as a world sphere or box, when its hits' interactions are the
    /// `Fast::Sphere` or `Fast::Cuboid` arm of [`Scene::interaction`] (an analytic shape
    /// found to be one at build time, a box's half-extents all positive and finite): the
    /// centre, the form, and whether the instance is convex ([`Scene::leaves_convex`]). The
    /// colour's material (present, untextured, without per-part colours) is the caller's to
    /// check. For the block's camera hits shaded in lanes.
    #[inline(always)]
    pub(crate) fn world_shape(&self, instance: u32) -> Option<WorldShape> {
        let p = self.placed_of(instance)?;
        let (centre, form) = match (p.kind, p.fast) {
            (Kind::Analytic(_), Fast::Sphere { centre, radius }) => {
                (centre, WorldForm::Sphere { radius })
            }
            // A zero half-extent would make the clamp of the surface point choose between
            // signed zeros, which f64 and f32 lanes need not choose alike.
            (Kind::Analytic(_), Fast::Cuboid { centre, half })
                if half.cmpgt(Vec3::ZERO).all() && half.is_finite() =>
            {
                (centre, WorldForm::Box { half })
            }
            _ => return None,
        };
        Some(WorldShape {
            centre,
            form,
            convex: p.convex,
        })
    }

    /// An object-space normal of instance `instance` in world space, unit length (zero for
    /// a zero normal). Its own inlined function, not a closure of `interaction_with`: the
    /// closures there are called from several places, and one left out of line got no target
    /// features in the AVX frame loop and took its arguments through memory.
    #[inline(always)]
    pub(super) fn world_normal(&self, instance: u32, n: Vec3) -> Vec3 {
        (self.world_normal_from_object[instance as usize] * n).normalize_or_zero()
    }

    #[inline(always)]
    pub(super) fn interaction_with<const ERR: bool>(&self, ray: &Ray, hit: &Hit) -> Interaction {
        let fallback = || {
            let n = (-ray.dir).normalize_or(Vec3::Z);
            let m = crate::scene::Material::default();
            let p = ray.at(hit.t);
            Interaction {
                p,
                n_geom: n,
                n_shading: n,
                color: [m.diffuse.x, m.diffuse.y, m.diffuse.z, m.transparency],
                instance: hit.instance,
                // o + t·d: two roundings of each term, and the hit distance's own error.
                p_error: if ERR {
                    gamma(4) * (ray.origin.abs() + (hit.t * ray.dir).abs())
                } else {
                    Vec3::ZERO
                },
                uv: Vec2::ZERO,
                duv: [Vec3::ZERO; 2],
            }
        };
        let (Some(p), Some(inst)) = (
            self.placed_of(hit.instance),
            self.desc.instances.get(hit.instance as usize),
        ) else {
            return fallback();
        };
        // Looked up only by the paths that need it (not world-space spheres and boxes).
        let to_world_n = |n: Vec3| self.world_normal(hit.instance, n);
        let material = self.desc.materials.get(inst.material.0 as usize);
        let base = material.map_or([0.8, 0.8, 0.8, 0.0], |m| {
            [m.diffuse.x, m.diffuse.y, m.diffuse.z, m.transparency]
        });
        match p.kind {
            Kind::Analytic(a) => {
                // Points are projected onto the surface (in f64, rounded once to f32), so
                // their error is that of the projection and of the transform back to world.
                let (p_world, n, p_error) = match p.fast {
                    // A similarity maps the sphere's outward normals to the world sphere's:
                    // no trip through object space.
                    Fast::Sphere { centre, radius } => {
                        let n = (ray.at(hit.t) - centre).normalize_or(Vec3::Y);
                        let rn = radius * n;
                        let e = if ERR {
                            gamma(5) * (centre.abs() + rn.abs())
                        } else {
                            Vec3::ZERO
                        };
                        (centre + rn, n, e)
                    }
                    Fast::Cuboid { centre, half } => {
                        // Positive axis scales keep the faces' axes and signs.
                        let (p_rel, n) =
                            Analytic::cuboid_surface_point(half, ray.at(hit.t) - centre, hit.prim);
                        let e = if ERR {
                            gamma(3) * (centre.abs() + p_rel.abs())
                        } else {
                            Vec3::ZERO
                        };
                        (centre + p_rel, n, e)
                    }
                    Fast::General => {
                        // In 128-bit lanes, as the mesh arm below.
                        let inv = &p.object_from_world;
                        let o = inv.transform_point3a(ray.origin.into());
                        let d = inv.transform_vector3a(ray.dir.into());
                        let (p_obj, n_obj) = a.surface_point((o + hit.t * d).into(), hit.prim);
                        let m = &inst.world_from_object;
                        let p_obj = Vec3A::from(p_obj);
                        let p_world = m.transform_point3a(p_obj);
                        let e = if ERR {
                            (transformed_error(m, p_obj, gamma(2) * p_obj.abs())
                                + inverse_mapping_error(m, inv, p_world))
                            .into()
                        } else {
                            Vec3::ZERO
                        };
                        (p_world.into(), to_world_n(n_obj), e)
                    }
                };
                let color = match material {
                    Some(m) if !m.part_colors.is_empty() => {
                        m.part_colors[hit.prim as usize % m.part_colors.len()]
                    }
                    _ => base,
                };
                let tex = match material.and_then(|m| m.texture.as_ref()) {
                    None => TexCoord::default(),
                    Some(map) => {
                        let p_obj = p.object_from_world.transform_point3(p_world);
                        let normal_m = &self.world_normal_from_object[hit.instance as usize];
                        texture::analytic_coords(map, &a, p_obj, hit.prim, normal_m, n)
                    }
                };
                Interaction {
                    p: p_world,
                    n_geom: n,
                    n_shading: n,
                    color,
                    instance: hit.instance,
                    p_error,
                    uv: tex.uv,
                    duv: tex.duv,
                }
            }
            Kind::Mesh(_) => {
                let Shape::Mesh(id) = inst.shape else {
                    return fallback();
                };
                let Some(mesh) = self.desc.meshes.get(id.0 as usize) else {
                    return fallback();
                };
                let Some(idx) = mesh.triangles.get(hit.prim as usize) else {
                    return fallback();
                };
                let Some([a, b, c]) = corners(&mesh.positions, *idx) else {
                    return fallback();
                };
                let Some(normal_m) = self.world_normal_from_object.get(hit.instance as usize)
                else {
                    return fallback();
                };
                // In 128-bit lanes: each lane the scalar operation, in the same order (the
                // products, sums, cross product, square root and quotient of `Vec3`'s).
                let (a, b, c) = (Vec3A::from(a), Vec3A::from(b), Vec3A::from(c));
                let to_world_n = |n: Vec3A| (*normal_m * n).normalize_or_zero();
                let w = [1.0 - hit.u - hit.v, hit.u, hit.v];
                let p_obj = w[0] * a + w[1] * b + w[2] * c;
                let n_geom = to_world_n((b - a).cross(c - a));
                let n_shading = mesh
                    .corner_normals
                    .get(hit.prim as usize)
                    .and_then(
                        #[inline(always)]
                        |&ci| {
                            let [na, nb, nc] = corners(&mesh.normals, ci)?;
                            let (na, nb, nc) = (Vec3A::from(na), Vec3A::from(nb), Vec3A::from(nc));
                            let n = to_world_n(w[0] * na + w[1] * nb + w[2] * nc);
                            (n != Vec3A::ZERO && n.is_finite()).then_some(n)
                        },
                    )
                    .unwrap_or(n_geom);
                let color = mesh
                    .corner_colors
                    .get(hit.prim as usize)
                    .and_then(
                        #[inline(always)]
                        |&ci| {
                            let [ca, cb, cc] = corners(&mesh.colors, ci)?;
                            let mix = |j: usize| w[0] * ca[j] + w[1] * cb[j] + w[2] * cc[j];
                            Some([mix(0), mix(1), mix(2), mix(3)])
                        },
                    )
                    .unwrap_or(base);
                // Barycentric interpolation: γ(7)·Σ|wᵢ·vᵢ| (pbrt-v4 §6.8.5). And the
                // watertight test's error in t for a ray leaving p, as a distance: its
                // vertex differences and products carry errors of a few ulps of the largest
                // vertex offset from the origin (pbrt-v4's δt, §6.8.4), so the origin must
                // clear the plane by more than that.
                let m = &inst.world_from_object;
                let p_world = m.transform_point3a(p_obj);
                let tex = match material.and_then(|mat| mat.texture.as_ref()) {
                    None => TexCoord::default(),
                    Some(map) => {
                        let world = [
                            m.transform_point3a(a).into(),
                            m.transform_point3a(b).into(),
                            m.transform_point3a(c).into(),
                        ];
                        texture::mesh_coords(
                            map,
                            mesh,
                            hit.prim,
                            w,
                            p_obj.into(),
                            world,
                            normal_m,
                            n_geom.into(),
                        )
                    }
                };
                Interaction {
                    p: p_world.into(),
                    n_geom: n_geom.into(),
                    n_shading: n_shading.into(),
                    color,
                    instance: hit.instance,
                    uv: tex.uv,
                    duv: tex.duv,
                    p_error: if ERR {
                        let reach = (a - p_obj)
                            .abs()
                            .max((b - p_obj).abs())
                            .max((c - p_obj).abs())
                            .max_element();
                        let e_obj = gamma(7)
                            * ((w[0] * a).abs() + (w[1] * b).abs() + (w[2] * c).abs())
                            + Vec3A::splat(gamma(12) * reach);
                        (transformed_error(m, p_obj, e_obj)
                            + inverse_mapping_error(m, &p.object_from_world, p_world))
                        .into()
                    } else {
                        Vec3::ZERO
                    },
                }
            }
        }
    }
}

/// The values at a triangle's three corners `ci` (indices into `values`), or `None` if one
/// is out of range. Plain code, not `array::map`, whose closure stayed an out-of-line call
/// in the AVX frame loop.
#[inline(always)]
pub(super) fn corners<T: Copy>(values: &[T], ci: [u32; 3]) -> Option<[T; 3]> {
    let at = |k: u32| values.get(k as usize).copied();
    Some([at(ci[0])?, at(ci[1])?, at(ci[2])?])
}
