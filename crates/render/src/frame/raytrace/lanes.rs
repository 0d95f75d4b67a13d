//! Eight camera hits of a block shaded at once with AVX, up to their shadow rays
//! ([`Tracer::block`]): for hits on world-space spheres and axis-aligned boxes
//! (`Fast::Sphere`, `Fast::Cuboid`) with a plain material (diffuse, untextured, lit, no
//! per-part colours) under point lights and lights of a fixed direction (at most
//! [`LANE_LIGHTS`], the headlight included, and one light set for the eight),
//! the interaction, the light terms, the light-behind test and the shadow rays with their
//! offset origins and filters are computed lane by lane; other hits of the eight take the
//! scalar path ([`Tracer::push_camera_hit`]).
//!
//! The records are the scalar path's, bit for bit: each lane runs the scalar code's
//! operations in its order (IEEE division and square root, no fused multiply-adds; the
//! comments name the scalar function each step mirrors), so that frames do not depend on
//! which path a hit took. The tests below compare both paths on whole blocks.

use glam::{Vec2, Vec3};

use super::{light_key, LightTerm, Pending, Tracer, Waiting};
use crate::accel::{Filter, WorldForm, WorldShape};
use crate::geometry::shapes::cuboid_face;
use crate::ray::{gamma, Hit, Interaction, Ray};
use crate::shading::{LaneLightKind, LaneSurface, LANE_LIGHTS};
use crate::simd::avx::{F8, M8};

/// A vector of eight lanes, one register per axis.
type V8 = [F8; 3];

#[inline(always)]
fn splat3(v: Vec3) -> V8 {
    [F8::splat(v.x), F8::splat(v.y), F8::splat(v.z)]
}

#[inline(always)]
fn add3(a: &V8, b: &V8) -> V8 {
    [a[0].add(b[0]), a[1].add(b[1]), a[2].add(b[2])]
}

#[inline(always)]
fn sub3(a: &V8, b: &V8) -> V8 {
    [a[0].sub(b[0]), a[1].sub(b[1]), a[2].sub(b[2])]
}

/// `s * v` per axis (glam's `f32 * Vec3`).
#[inline(always)]
fn scale3(s: F8, v: &V8) -> V8 {
    [s.mul(v[0]), s.mul(v[1]), s.mul(v[2])]
}

/// glam's `Vec3::dot`: (x·x′ + y·y′) + z·z′.
#[inline(always)]
fn dot3(a: &V8, b: &V8) -> F8 {
    a[0].mul(b[0]).add(a[1].mul(b[1])).add(a[2].mul(b[2]))
}

#[inline(always)]
fn abs3(v: &V8) -> V8 {
    [v[0].abs(), v[1].abs(), v[2].abs()]
}

#[inline(always)]
fn select3(a: &V8, b: &V8, m: M8) -> V8 {
    [
        a[0].select(b[0], m),
        a[1].select(b[1], m),
        a[2].select(b[2], m),
    ]
}

#[inline(always)]
fn neg3_where(v: &V8, m: M8) -> V8 {
    [v[0].neg_where(m), v[1].neg_where(m), v[2].neg_where(m)]
}

#[inline(always)]
fn arrays3(v: &V8) -> [[f32; 8]; 3] {
    [v[0].to_array(), v[1].to_array(), v[2].to_array()]
}

#[inline(always)]
fn lane3(a: &[[f32; 8]; 3], k: usize) -> Vec3 {
    Vec3::new(a[0][k], a[1][k], a[2][k])
}

/// One light's terms at the eight hits, as arrays to read lane by lane.
#[derive(Clone, Copy)]
struct LightLanes {
    /// Lanes with a term (N·L > 0 and a nonzero attenuation).
    term: u32,
    /// Lanes whose light is behind the surface ([`super::lit_from_behind`]).
    behind: u32,
    /// Lanes whose shadow ray leaves a convex instance outward ([`Filter::all_but`]).
    skip_own: u32,
    color: [[f32; 8]; 3],
    origin: [[f32; 8]; 3],
    dir: [[f32; 8]; 3],
}

/// What the lanes gather of a hit's instance.
#[derive(Clone, Copy)]
struct LaneInput {
    shape: WorldShape,
    surface: LaneSurface,
}

impl Tracer<'_> {
    /// The lane inputs of instance `instance`, `None` when its hits take the scalar path.
    #[inline(always)]
    fn lane_input(&self, instance: u32) -> Option<LaneInput> {
        let shape = self.scene.world_shape(instance)?;
        let surface = self.ctx.lane_surface(instance)?;
        Some(LaneInput { shape, surface })
    }

    /// Whether any instance's hits can take the lanes.
    pub(super) fn any_lane_input(&self) -> bool {
        (0..self.scene.desc().instances.len())
            .any(|i| u32::try_from(i).is_ok_and(|i| self.lane_input(i).is_some()))
    }

    /// Pushes the pending records of eight camera rays `rays` with closest hits `hits` on
    /// `pending` ([`Pending::Miss`] for a miss), and their light terms on `lights`, in ray
    /// order and the same records as [`Tracer::push_camera_hit`] makes one ray at a time.
    /// Pushes nothing and returns false when none of the hits takes the lanes: the caller's
    /// scalar loop then makes the records.
    #[inline(always)]
    pub(super) fn camera_hits_in_lanes(
        &self,
        rays: &[Ray; 8],
        hits: &[Option<Hit>; 8],
        pending: &mut Vec<Pending>,
        lights: &mut Vec<LightTerm>,
    ) -> bool {
        // Gather: neighbouring rays mostly hit the same instance, looked up once into
        // `table`; `slot[k]` is lane k's entry, `NONE` for lanes on the scalar path.
        const NONE: u8 = u8::MAX;
        let mut table: [Option<LaneInput>; 8] = [None; 8];
        let mut entries = 0usize;
        let mut slot = [NONE; 8];
        let mut last: Option<(u32, u8)> = None;
        let mut set = None;
        let mut lanes = 0u32;
        let mut t = [0.0f32; 8];
        let mut centre = [[0.0f32; 8]; 3];
        let mut radius = [1.0f32; 8];
        let mut half = [[1.0f32; 8]; 3];
        // Box lanes, their face's axis (one mask each) and the face's sign.
        let mut boxes = 0u32;
        let mut face_axis = [0u32; 3];
        let mut face_negative = 0u32;
        let mut two_sided = 0u32;
        let mut convex = 0u32;
        let mut kd = [[0.0f32; 8]; 3];
        for k in 0..8 {
            let Some(hit) = hits[k] else {
                continue;
            };
            let entry = match last {
                Some((instance, entry)) if instance == hit.instance => entry,
                _ => {
                    let entry = match self.lane_input(hit.instance) {
                        Some(input)
                            if set.unwrap_or(input.surface.light_set)
                                == input.surface.light_set =>
                        {
                            // One light set for the eight: lanes under another take the
                            // scalar path.
                            set = Some(input.surface.light_set);
                            table[entries] = Some(input);
                            entries += 1;
                            (entries - 1) as u8
                        }
                        _ => NONE,
                    };
                    last = Some((hit.instance, entry));
                    entry
                }
            };
            let Some(Some(input)) = table.get(entry as usize) else {
                continue;
            };
            slot[k] = entry;
            lanes |= 1 << k;
            t[k] = hit.t;
            let c = input.shape.centre;
            centre[0][k] = c.x;
            centre[1][k] = c.y;
            centre[2][k] = c.z;
            match input.shape.form {
                WorldForm::Sphere { radius: r } => radius[k] = r,
                WorldForm::Box { half: h } => {
                    half[0][k] = h.x;
                    half[1][k] = h.y;
                    half[2][k] = h.z;
                    boxes |= 1 << k;
                    let (axis, sign) = cuboid_face(hit.prim);
                    if let Some(m) = face_axis.get_mut(axis) {
                        *m |= 1 << k;
                    }
                    face_negative |= u32::from(sign < 0.0) << k;
                }
            }
            two_sided |= u32::from(input.surface.two_sided) << k;
            convex |= u32::from(input.shape.convex) << k;
            kd[0][k] = input.surface.color[0];
            kd[1][k] = input.surface.color[1];
            kd[2][k] = input.surface.color[2];
        }
        let lane_lights = match set {
            Some(set) if lanes != 0 => self.ctx.lane_lights(set),
            _ => None,
        };
        let (Some(set), Some(lane_lights)) = (set, lane_lights) else {
            return false;
        };

        let (o, d) = F8::transpose_rays(rays);
        let t = F8::from_array(&t);
        let c = [
            F8::from_array(&centre[0]),
            F8::from_array(&centre[1]),
            F8::from_array(&centre[2]),
        ];
        let radius = F8::from_array(&radius);
        let kd = [
            F8::from_array(&kd[0]),
            F8::from_array(&kd[1]),
            F8::from_array(&kd[2]),
        ];
        let zero = F8::splat(0.0);
        // `interaction_with`, `Fast::Sphere`: n = normalize_or(o + t·d − c, +y), the point
        // projected onto the sphere, and its error bound.
        let on_ray = add3(&o, &scale3(t, &d));
        let v = sub3(&on_ray, &c);
        let rcp = F8::splat(1.0).div(dot3(&v, &v).sqrt());
        let finite_positive = rcp.gt(zero).and(rcp.lt(F8::splat(f32::INFINITY)));
        let n = select3(
            &splat3(Vec3::Y),
            &[v[0].mul(rcp), v[1].mul(rcp), v[2].mul(rcp)],
            finite_positive,
        );
        let rn = scale3(radius, &n);
        let sphere_p = add3(&c, &rn);
        let sphere_error = scale3(F8::splat(gamma(5)), &add3(&abs3(&c), &abs3(&rn)));
        // `Fast::Cuboid`: the point relative to the centre clamped into the box (f64's
        // clamp of f32 values picks one of them: the same in f32 lanes, NaN to −half as
        // f64::max does), moved onto its face, and the face's normal.
        let half = [
            F8::from_array(&half[0]),
            F8::from_array(&half[1]),
            F8::from_array(&half[2]),
        ];
        let negative = M8::from_bits(face_negative);
        let mut q = [zero; 3];
        let mut box_n = [zero; 3];
        for a in 0..3 {
            let clamped = v[a].max_keep(half[a].neg()).min_keep(half[a]);
            let on_face = M8::from_bits(face_axis[a]);
            q[a] = clamped.select(half[a].neg_where(negative), on_face);
            box_n[a] = zero.select(F8::splat(1.0).neg_where(negative), on_face);
        }
        let box_p = add3(&c, &q);
        let box_error = scale3(F8::splat(gamma(3)), &add3(&abs3(&c), &abs3(&q)));
        let is_box = M8::from_bits(boxes);
        let n = select3(&n, &box_n, is_box);
        let p = select3(&sphere_p, &box_p, is_box);
        let p_error = select3(&sphere_error, &box_error, is_box);
        // `orient_normal`: two-sided surfaces seen from the back are lit with −N.
        let d_dot_n = dot3(&d, &n);
        let flip = M8::from_bits(two_sided).and(d_dot_n.gt(zero));
        let n_lit = neg3_where(&n, flip);
        // `Interaction::offset_origin`'s distance, the same for every light.
        let offset = F8::splat(2.0).mul(dot3(&abs3(&n), &p_error));
        let convex = M8::from_bits(convex);
        let att = self.ctx.attenuation();

        // Options, not zeroed records: zeroing four records of 300 floats for each eight
        // hits cost spheres.iv's frame 2.3 % more instructions.
        let mut per_light: [Option<LightLanes>; LANE_LIGHTS] = [None; LANE_LIGHTS];
        for (slot, light) in per_light.iter_mut().zip(lane_lights.as_slice()) {
            let lc = light.color;
            // `PhongTerms::light`: L and the attenuation (and the direction from the
            // point the shadow ray's origin is offset along).
            let (l, att, to) = match light.kind {
                LaneLightKind::Point { position } => {
                    // `towards`: L = (pos − p)/|pos − p|, or 0 at distance 0.
                    let to = sub3(&splat3(position), &p);
                    let len = dot3(&to, &to).sqrt();
                    let away = len.gt(zero);
                    let l = select3(
                        &splat3(Vec3::ZERO),
                        &[to[0].div(len), to[1].div(len), to[2].div(len)],
                        away,
                    );
                    let dist = zero.select(len, away);
                    // `PhongTerms::attenuate`: 1/max(c + l·d + q·d·d, 1e-6).
                    let den = F8::splat(att.z)
                        .add(F8::splat(att.y).mul(dist))
                        .add(F8::splat(att.x).mul(dist).mul(dist));
                    let a = F8::splat(1.0).div(den.max_keep(F8::splat(1e-6)));
                    (l, a, to)
                }
                LaneLightKind::Fixed { l } => {
                    let l = splat3(l);
                    (l, F8::splat(1.0), l)
                }
            };
            let n_dot_l = dot3(&n_lit, &l);
            let term = att.eq(zero).or(n_dot_l.le(zero)).not();
            // att·spot·I ∘ (Kd·N·L), spot = 1.
            let color = [
                att.mul(F8::splat(lc.x)).mul(kd[0].mul(n_dot_l)),
                att.mul(F8::splat(lc.y)).mul(kd[1].mul(n_dot_l)),
                att.mul(F8::splat(lc.z)).mul(kd[2].mul(n_dot_l)),
            ];
            let behind = dot3(&l, &n).mul(d_dot_n).gt(zero);
            // `Interaction::offset_origin` along the shadow ray's direction, then
            // `spawn_to` (a point light, at t = 1) or `spawn` (along L).
            let off = scale3(offset, &n);
            let off = neg3_where(&off, dot3(&to, &n).lt(zero));
            let po = add3(&p, &off);
            let origin = [
                po[0].next_away(off[0]),
                po[1].next_away(off[1]),
                po[2].next_away(off[2]),
            ];
            let dir = match light.kind {
                LaneLightKind::Point { position } => sub3(&splat3(position), &origin),
                LaneLightKind::Fixed { .. } => l,
            };
            // `Scene::leaves_convex`.
            let skip_own = convex.and(dot3(&dir, &n).gt(zero));
            *slot = Some(LightLanes {
                term: term.bits(),
                behind: behind.bits(),
                skip_own: skip_own.bits(),
                color: arrays3(&color),
                origin: arrays3(&origin),
                dir: arrays3(&dir),
            });
        }
        // The interactions, as arrays to read lane by lane.
        let (p, n, p_error) = (arrays3(&p), arrays3(&n), arrays3(&p_error));
        for k in 0..8 {
            let (Some(hit), Some(Some(input))) = (hits[k], table.get(slot[k] as usize)) else {
                self.push_camera_hit(&rays[k], hits[k], pending, lights);
                continue;
            };
            let first = lights.len() as u32;
            for (light, lanes) in lane_lights.as_slice().iter().zip(&per_light) {
                let Some(lanes) = lanes else {
                    continue;
                };
                if lanes.term & (1 << k) == 0 {
                    continue;
                }
                let behind = lanes.behind & (1 << k) != 0;
                let t_max = match light.kind {
                    LaneLightKind::Point { .. } => 1.0,
                    LaneLightKind::Fixed { .. } => f32::INFINITY,
                };
                let filter = if lanes.skip_own & (1 << k) != 0 {
                    Filter::all_but(hit.instance)
                } else {
                    Filter::ALL
                };
                lights.push(LightTerm {
                    key: light_key(set, light.index),
                    color: lane3(&lanes.color, k),
                    transmittance: if behind { 0.0 } else { 1.0 },
                    shadow: if behind {
                        None
                    } else {
                        Some((
                            Ray::new(lane3(&lanes.origin, k), lane3(&lanes.dir, k)),
                            t_max,
                            filter,
                        ))
                    },
                });
            }
            let n = lane3(&n, k);
            let (base, terms) = (input.surface.base, (first, lights.len() as u32));
            if input.surface.opaque {
                pending.push(Pending::Lit {
                    p: lane3(&p, k),
                    n_geom: n,
                    base,
                    lights: terms,
                });
                continue;
            }
            pending.push(Pending::Surface(Waiting {
                hit,
                it: Interaction {
                    p: lane3(&p, k),
                    n_geom: n,
                    n_shading: n,
                    color: input.surface.color,
                    instance: hit.instance,
                    p_error: lane3(&p_error, k),
                    uv: Vec2::ZERO,
                    duv: [Vec3::ZERO; 2],
                },
                base,
                lights: terms,
            }));
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use glam::{Affine3A, Quat, Vec3};

    use super::super::{LightTerm, Pending, Tracer};
    use crate::accel::{Scene, WorldForm};
    use crate::fixtures::SplitMix64;
    use crate::frame::film::RenderSettings;
    use crate::ray::{Hit, Ray};
    use crate::scene::{
        Camera, Cylinder, Instance, Light, LightKind, LightSetId, Material, MaterialId, SceneDesc,
        Shape, Sidedness,
    };
    use crate::shading::{ShadeContext, Shading};

    fn sphere(
        centre: Vec3,
        radius: f32,
        material: u32,
        lights: u32,
        sidedness: Sidedness,
    ) -> Instance {
        Instance {
            shape: Shape::Sphere { radius },
            world_from_object: Affine3A::from_translation(centre),
            material: MaterialId(material),
            lights: LightSetId(lights),
            sidedness,
        }
    }

    /// Spheres of every kind the lanes take and some they leave to the scalar path: a
    /// specular one, a textured-less per-part colour one, one under a spot light, one under
    /// another light set, a rotated and scaled (non-similar) one and a cylinder; point lights
    /// (one at a sphere's surface, at distance 0 from its own hits' neighbourhood), a
    /// directional light, and attenuation.
    fn desc(headlight: bool) -> SceneDesc {
        let plain = Material {
            diffuse: Vec3::new(0.7, 0.2, 0.4),
            emissive: Vec3::new(0.01, 0.02, 0.0),
            ..Material::default()
        };
        let specular = Material {
            specular: Vec3::splat(0.5),
            shininess: 0.3,
            ..plain.clone()
        };
        let parts = Material {
            part_colors: vec![[0.1, 0.9, 0.3, 0.0]],
            ..plain.clone()
        };
        let reflective = Material {
            reflective: Vec3::splat(0.4),
            transparency: 0.25,
            ..plain.clone()
        };
        let point = |p: Vec3| Light {
            kind: LightKind::Point { position: p },
            color: Vec3::new(1.0, 0.9, 0.8),
        };
        let directional = Light {
            kind: LightKind::Directional {
                direction: Vec3::new(-0.3, -1.0, -0.2),
            },
            color: Vec3::splat(0.5),
        };
        let spot = Light {
            kind: LightKind::Spot {
                position: Vec3::new(0.0, 5.0, 0.0),
                direction: Vec3::NEG_Y,
                exponent: 2.0,
                cut_off: 0.8,
            },
            color: Vec3::ONE,
        };
        let mut instances = vec![
            sphere(Vec3::ZERO, 1.0, 0, 0, Sidedness::AsIs),
            sphere(Vec3::new(2.5, 0.0, 0.0), 0.75, 3, 0, Sidedness::TwoSided),
            sphere(Vec3::new(-2.5, 0.5, 0.0), 0.9, 1, 0, Sidedness::AsIs),
            sphere(Vec3::new(0.0, 2.2, 0.0), 0.6, 2, 0, Sidedness::AsIs),
            sphere(Vec3::new(0.0, -2.2, 0.3), 0.8, 0, 1, Sidedness::AsIs),
            sphere(Vec3::new(2.4, 2.3, -0.5), 0.7, 0, 2, Sidedness::TwoSided),
            // Near the point light of set 0: hits close to it.
            sphere(Vec3::new(-2.0, -2.0, 2.0), 0.5, 3, 0, Sidedness::AsIs),
        ];
        instances.push(Instance {
            world_from_object: Affine3A::from_scale_rotation_translation(
                Vec3::new(0.5, 1.5, 0.8),
                Quat::from_rotation_z(0.4),
                Vec3::new(-2.4, 2.4, 0.0),
            ),
            ..sphere(Vec3::ZERO, 1.0, 0, 0, Sidedness::AsIs)
        });
        instances.push(Instance {
            shape: Shape::Cylinder(Cylinder {
                radius: 0.5,
                height: 1.0,
                parts: Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM,
            }),
            ..sphere(Vec3::new(-2.4, -2.4, -1.0), 1.0, 0, 0, Sidedness::AsIs)
        });
        // Boxes: axis-aligned under a positive scale (the lanes' `Fast::Cuboid`), one of
        // them two-sided with the camera inside, and a rotated one (scalar).
        let cuboid = |m: Affine3A, half: Vec3, sidedness: Sidedness| Instance {
            shape: Shape::Cuboid { half },
            world_from_object: m,
            ..sphere(Vec3::ZERO, 1.0, 0, 0, sidedness)
        };
        instances.push(cuboid(
            Affine3A::from_scale_rotation_translation(
                Vec3::new(2.0, 0.5, 1.0),
                Quat::IDENTITY,
                Vec3::new(0.0, -3.4, -1.0),
            ),
            Vec3::new(3.0, 0.2, 2.0),
            Sidedness::AsIs,
        ));
        instances.push(cuboid(
            Affine3A::from_translation(Vec3::new(-2.0, 0.3, -2.5)),
            Vec3::splat(0.3),
            Sidedness::TwoSided,
        ));
        instances.push(cuboid(
            Affine3A::from_rotation_translation(
                Quat::from_rotation_y(0.7),
                Vec3::new(3.0, -2.5, 0.0),
            ),
            Vec3::splat(0.6),
            Sidedness::AsIs,
        ));
        let mut desc = SceneDesc {
            materials: vec![plain, specular, parts, reflective],
            light_sets: vec![
                vec![point(Vec3::new(-2.0, -2.0, 2.5)), directional],
                vec![point(Vec3::new(1.0, -5.0, 3.0))],
                vec![spot],
            ],
            instances,
            headlight: headlight.then_some(Light {
                kind: LightKind::Directional {
                    direction: Vec3::NEG_Z,
                },
                color: Vec3::splat(0.3),
            }),
            ..SceneDesc::default()
        };
        desc.environment.attenuation = Vec3::new(0.02, 0.1, 0.9);
        desc
    }

    /// Groups of eight rays: from outside towards the shapes, and from inside the two-sided
    /// sphere, the plain one and the two-sided box (hits seen from the back), with misses
    /// among them.
    fn rays(scene: &Scene) -> Vec<([Ray; 8], [Option<Hit>; 8])> {
        let mut rng = SplitMix64(17);
        let mut groups = Vec::new();
        for g in 0..1000 {
            let origin = match g % 5 {
                0 | 1 => Vec3::new(0.3, 0.2, 9.0),
                2 => Vec3::new(2.5, 0.1, 0.2),
                3 => Vec3::new(0.1, -0.2, 0.1),
                _ => Vec3::new(-2.1, 0.25, -2.4),
            };
            let aim = rng.vec3(-3.5, 3.5);
            let rays: [Ray; 8] = std::array::from_fn(|_| {
                let target = aim + rng.vec3(-0.6, 0.6);
                Ray::new(origin, target - origin)
            });
            let hits = rays.map(|r| scene.intersect(&r, 0.0, f32::INFINITY));
            groups.push((rays, hits));
        }
        groups
    }

    #[target_feature(enable = "avx")]
    unsafe fn lanes_of(
        tracer: &Tracer<'_>,
        rays: &[Ray; 8],
        hits: &[Option<Hit>; 8],
    ) -> (Vec<Pending>, Vec<LightTerm>) {
        let (mut pending, mut lights) = (Vec::new(), Vec::new());
        if !tracer.camera_hits_in_lanes(rays, hits, &mut pending, &mut lights) {
            for (r, h) in rays.iter().zip(hits) {
                tracer.push_camera_hit(r, *h, &mut pending, &mut lights);
            }
        }
        (pending, lights)
    }

    #[test]
    fn lanes_make_the_scalar_records_bit_for_bit() {
        if !crate::simd::wide_simd() {
            eprintln!("no AVX on this CPU: the lanes are not used, not checked");
            return;
        }
        for headlight in [false, true] {
            let scene = Scene::build(desc(headlight)).expect("scene builds");
            let camera = Camera {
                position: Vec3::new(0.3, 0.2, 9.0),
                ..Camera::inventor_default()
            };
            let view = camera.ray_generator(64, 64).expect("camera");
            let b = scene.bounds();
            let ctx = ShadeContext::new(
                scene.desc(),
                &camera,
                &view,
                (b.min, b.max),
                Shading::Raytrace,
            );
            let settings = RenderSettings {
                shading: Shading::Raytrace,
                ..RenderSettings::default()
            };
            let tracer = Tracer::new(&scene, &ctx, &settings);
            let (mut in_lanes, mut scalar_only, mut flipped, mut boxes) = (0, 0, 0, 0);
            for (rays, hits) in rays(&scene) {
                // SAFETY: the CPU has AVX (checked above).
                let (pending, lights) = unsafe { lanes_of(&tracer, &rays, &hits) };
                let (mut want, mut want_lights) = (Vec::new(), Vec::new());
                for (r, h) in rays.iter().zip(&hits) {
                    tracer.push_camera_hit(r, *h, &mut want, &mut want_lights);
                }
                assert_eq!(format!("{pending:?}"), format!("{want:?}"));
                assert_eq!(format!("{lights:?}"), format!("{want_lights:?}"));
                for (r, h) in rays.iter().zip(&hits).filter_map(|(r, h)| Some((r, (*h)?))) {
                    if let Some(input) = tracer.lane_input(h.instance) {
                        in_lanes += 1;
                        boxes += usize::from(matches!(input.shape.form, WorldForm::Box { .. }));
                        let it = scene.interaction(r, &h);
                        flipped += usize::from(r.dir.dot(it.n_geom) > 0.0);
                    } else {
                        scalar_only += 1;
                    }
                }
            }
            // The comparison covers both paths, and hits seen from inside.
            assert!(
                in_lanes > flipped + 500 && boxes > 500 && scalar_only > 500 && flipped > 1000,
                "{in_lanes} lane hits ({boxes} on boxes), {scalar_only} scalar, {flipped} from the back"
            );
        }
    }
}
