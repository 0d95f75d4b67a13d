//! Shading models, with Inventor's fixed-function lighting equation (spec §4.12) as the
//! default, normal orientation by sidedness (§4.9), and fog (§4.4).
//!
//! Everything here works on one [`Interaction`]; compositing transparent layers is the
//! integrator's job, since it needs to trace the continuing ray.

mod lanes;
pub mod texture;

use glam::Vec3;

pub(crate) use lanes::{LaneLightKind, LaneLights, LaneSurface, LANE_LIGHTS};

use crate::frame::camera::{bounding_sphere, RayGenerator};
use crate::ray::{Interaction, Ray};
use crate::scene::{
    Camera, Environment, FogKind, Instance, Light, LightKind, LightSetId, Lighting, Material,
    SceneDesc, Sidedness,
};
use crate::shading::texture::{
    footprint_texels, sphere_map, texture_env, RayCone, TexGen, TextureMap,
};

/// What a pixel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Shading {
    /// Unlit diffuse colour.
    Flat,
    /// (N + 1)/2 of the world shading normal (after §4.9 orientation).
    Normal,
    /// Ka∘A_global + Ke: the ambient and emissive terms only.
    Ambient,
    /// Inventor's full lighting equation (§4.12).
    #[default]
    Phong,
    /// Grey from distance: white at the near side of the scene's bounding sphere, black at
    /// the far side.
    Depth,
    /// Recursive (Whitted) ray tracing: the Phong colour with every light's term shadowed,
    /// plus mirror reflection and refraction (see [`crate::render`] and the integrator).
    Raytrace,
}

impl Shading {
    /// Whether transparent surfaces show what lies behind them (composited, or for
    /// `Raytrace` refracted). The diagnostic views (normal, depth) show the first surface
    /// only, which is what they are for.
    pub fn composites(self) -> bool {
        matches!(
            self,
            Shading::Flat | Shading::Ambient | Shading::Phong | Shading::Raytrace
        )
    }

    /// Whether fog (§4.4) applies: to lit colours, as OpenGL fogs every lit fragment.
    pub fn fogs(self) -> bool {
        matches!(self, Shading::Ambient | Shading::Phong | Shading::Raytrace)
    }
}

/// The shaded colour of one surface and how much of what lies behind shows through.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceColor {
    /// Each channel in [0, 1].
    pub color: Vec3,
    /// Transparency τ in [0, 1]; 0 for the non-compositing models.
    pub transparency: f32,
}

/// Resolved fog parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Fog {
    kind: FogKind,
    color: Vec3,
    visibility: f32,
}

/// Everything shading needs that is fixed for a frame: the scene, the view, the headlight
/// in world space, fog and the depth range.
#[derive(Clone, Debug)]
pub struct ShadeContext<'a> {
    desc: &'a SceneDesc,
    view: RayGenerator,
    model: Shading,
    /// The headlight with its direction (or position) taken to world space.
    headlight: Option<FrameLight>,
    /// [`SceneDesc::light_sets`] with the per-frame parts of each light computed once.
    light_sets: Vec<Vec<FrameLight>>,
    /// Each light set with the headlight as the block's lanes see them (`None` where one of
    /// its lights is no lane light).
    lane_light_sets: Vec<Option<LaneLights>>,
    fog: Option<Fog>,
    /// Distances (along the ray) of the near and far side of the scene's bounding sphere.
    depth_near: f32,
    depth_far: f32,
    /// Used where an instance names no existing material: Inventor's defaults, so a
    /// malformed description renders grey instead of failing mid-frame.
    fallback_material: Material,
}

impl<'a> ShadeContext<'a> {
    /// Prepares shading for one frame: `view` is the camera's ray generator and `bounds` the
    /// scene's world box (min, max).
    pub fn new(
        desc: &'a SceneDesc,
        camera: &Camera,
        view: &RayGenerator,
        bounds: (Vec3, Vec3),
        model: Shading,
    ) -> ShadeContext<'a> {
        let frame = view.world_from_camera();
        let headlight = desc.headlight.map(|light| Light {
            kind: match light.kind {
                LightKind::Directional { direction } => LightKind::Directional {
                    direction: frame * direction,
                },
                LightKind::Point { position } => LightKind::Point {
                    position: view.position() + frame * position,
                },
                LightKind::Spot {
                    position,
                    direction,
                    exponent,
                    cut_off,
                } => LightKind::Spot {
                    position: view.position() + frame * position,
                    direction: frame * direction,
                    exponent,
                    cut_off,
                },
            },
            color: light.color,
        });
        let v_prime = view.backward();
        let headlight = headlight.map(|l| FrameLight::new(l, v_prime));
        let light_sets = desc
            .light_sets
            .iter()
            .map(|set| set.iter().map(|&l| FrameLight::new(l, v_prime)).collect())
            .collect::<Vec<Vec<FrameLight>>>();
        let lane_light_sets = light_sets
            .iter()
            .map(|set| LaneLights::of(headlight.as_ref(), set))
            .collect();

        let (centre, radius) = bounding_sphere(bounds.0, bounds.1);
        // Perspective depth is the distance from the eye; orthographic depth is measured
        // from the image plane along the view axis. Either way the sphere spans ±r.
        let to_centre = if view.is_orthographic() {
            view.view_depth(centre)
        } else {
            (centre - view.position()).length()
        };
        let depth_near = (to_centre - radius).max(0.0);
        let depth_far = (to_centre + radius).max(depth_near + f32::MIN_POSITIVE);

        let fog = resolve_fog(&desc.environment, camera.far, depth_far);
        ShadeContext {
            desc,
            view: *view,
            model,
            headlight,
            light_sets,
            lane_light_sets,
            fog,
            depth_near,
            depth_far,
            fallback_material: Material::default(),
        }
    }

    /// The camera's ray generator.
    pub(crate) fn view(&self) -> &RayGenerator {
        &self.view
    }

    /// The shading model.
    pub fn model(&self) -> Shading {
        self.model
    }

    /// The material of an instance, or the default one when the description is malformed.
    pub fn material(&self, instance: u32) -> &Material {
        self.material_of(self.desc.instances.get(instance as usize))
    }

    /// The material of instance `inst` as [`ShadeContext::material`] resolves it.
    #[inline(always)]
    fn material_of(&self, inst: Option<&Instance>) -> &Material {
        inst.and_then(|i| self.desc.materials.get(i.material.0 as usize))
            .unwrap_or(&self.fallback_material)
    }

    /// The world shading normal as used for shading: flipped towards the ray origin for
    /// two-sided instances whose geometric normal faces away (§4.9), else as given.
    pub fn oriented_normal(&self, it: &Interaction, ray: &Ray) -> Vec3 {
        let sidedness = self
            .desc
            .instances
            .get(it.instance as usize)
            .map_or(Sidedness::AsIs, |inst| inst.sidedness);
        orient_normal(it, ray, sidedness)
    }

    /// Grey level for a hit at ray distance `depth` (the `depth` model): 1 at the near side
    /// of the scene's bounding sphere, 0 at the far side, clamped.
    pub fn depth_grey(&self, depth: f32) -> f32 {
        let g = 1.0 - (depth - self.depth_near) / (self.depth_far - self.depth_near);
        g.clamp(0.0, 1.0)
    }

    /// Shades one surface hit at ray parameter `t` (the ray's direction is unit length),
    /// textures at their finest level ([`ShadeContext::shade_with`] with a point cone).
    pub fn shade(&self, it: &Interaction, ray: &Ray, t: f32) -> SurfaceColor {
        self.shade_with(it, ray, t, RayCone::POINT)
    }

    /// Shades one surface hit at ray parameter `t` (the ray's direction is unit length) of a
    /// ray with footprint `cone`, which chooses the texture's mip level.
    pub fn shade_with(&self, it: &Interaction, ray: &Ray, t: f32, cone: RayCone) -> SurfaceColor {
        let kd = Vec3::new(it.color[0], it.color[1], it.color[2]);
        let transparency = if self.model.composites() {
            saturate1(it.color[3])
        } else {
            0.0
        };
        let material = self.material(it.instance);
        let color = match self.model {
            Shading::Flat => saturate(kd),
            Shading::Normal => saturate(0.5 * (self.oriented_normal(it, ray) + Vec3::ONE)),
            Shading::Depth => Vec3::splat(self.depth_grey(t)),
            Shading::Ambient | Shading::Phong | Shading::Raytrace
                if material.lighting == Lighting::BaseColor =>
            {
                saturate(kd)
            }
            Shading::Ambient => saturate(self.lit_base(material)),
            Shading::Phong | Shading::Raytrace => self.phong(it, ray),
        };
        let (color, transparency) = match material.texture {
            Some(map) if !matches!(self.model, Shading::Normal | Shading::Depth) => {
                let (c, tau) = self.textured(&map, it, ray, cone.width_at(t), color, transparency);
                (c, if self.model.composites() { tau } else { 0.0 })
            }
            _ => (color, transparency),
        };
        let color = if self.model.fogs() {
            self.fog_segment(color, it.p, None)
        } else {
            color
        };
        SurfaceColor {
            color,
            transparency,
        }
    }

    /// C = Ke + Ka∘A_global + Σ att·spot·[Kd∘I·max(N·L,0) + (N·L>0 ? Ks∘I·max(N·H,0)^(128s) : 0)],
    /// H = normalize(L + V′) with V′ the camera's backward axis (SGI's non-local viewer),
    /// each channel clamped to [0, 1] (§4.12).
    fn phong(&self, it: &Interaction, ray: &Ray) -> Vec3 {
        let surface = self.surface_of(it.instance);
        let mut c = self.local_base_of(surface.material, it);
        self.light_terms_of(&surface, it, ray, false, |_, light| c += light.color);
        saturate(c)
    }

    /// The texel of `map` at a hit seen along `ray` with footprint width `width` there, applied
    /// to the fragment colour `cf` of transparency `tau` by the texture environment
    /// (OpenGL applies it to the lit, clamped colour, before fog). Returns the colour and the
    /// transparency 1 − A. A texture id the scene lacks leaves the fragment as it is.
    #[inline(never)]
    pub(crate) fn textured(
        &self,
        map: &TextureMap,
        it: &Interaction,
        ray: &Ray,
        width: f32,
        cf: Vec3,
        tau: f32,
    ) -> (Vec3, f32) {
        let Some(tex) = self.desc.textures.get(map.texture.0 as usize) else {
            return (cf, tau);
        };
        let size = tex.size();
        let d = ray.dir.normalize_or_zero();
        let (uv, rho) = match map.coords {
            TexGen::SphereMap => {
                // Eye space: the view ray and the normal facing it, by the camera's rotation.
                let eye = self.view.world_from_camera().transpose();
                let n = self.oriented_normal(it, ray);
                let n = if n.dot(d) > 0.0 { -n } else { n };
                let uv = map
                    .matrix
                    .transform_point2(sphere_map(eye * d, (eye * n).normalize_or_zero()));
                // Near the map's centre s moves by 1/4 per radian of view direction; the
                // surface's curvature is not counted (see ARCHITECTURE.md).
                (
                    uv,
                    0.25 * size.0.max(size.1) as f32 * self.sphere_map_angle(width, it),
                )
            }
            _ => (it.uv, footprint_texels(it.duv, d, it.n_geom, width, size)),
        };
        let texel = tex.sample(uv, tex.level_for(rho));
        let (c, a) = texture_env(
            map.model,
            map.blend_color,
            tex.components(),
            texel,
            cf,
            1.0 - tau,
        );
        (saturate(c), saturate1(1.0 - a))
    }

    /// The angle a footprint of width `width` at a hit subtends from the eye: the cone's
    /// spread, which is what moves a sphere map's coordinate on a flat mirror.
    fn sphere_map_angle(&self, width: f32, it: &Interaction) -> f32 {
        let dist = (it.p - self.view.position()).length();
        if dist > 0.0 && dist.is_finite() {
            width / dist
        } else {
            0.0
        }
    }

    /// The transparency of a hit as a shadow ray sees it: τ of the colour, with a texture's
    /// alpha (finest level) where the material has one.
    pub(crate) fn shadow_transparency(&self, it: &Interaction, ray: &Ray) -> f32 {
        let tau = saturate1(it.color[3]);
        match self.material(it.instance).texture {
            Some(map) => self.textured(&map, it, ray, 0.0, Vec3::ZERO, tau).1,
            None => tau,
        }
    }

    /// The first part of the recursive model's local colour at a hit (§4.12): the
    /// unshadowed emissive + ambient term, to which [`ShadeContext::light_terms`]' shadowed
    /// light terms are added in order before clamping. Unlit (BASE_COLOR) materials: their
    /// diffuse colour, and no light terms.
    pub fn local_base(&self, it: &Interaction) -> Vec3 {
        self.local_base_of(self.material(it.instance), it)
    }

    /// [`ShadeContext::local_base`] with the hit's material already looked up.
    #[inline(always)]
    pub(crate) fn local_base_of(&self, material: &Material, it: &Interaction) -> Vec3 {
        if material.lighting == Lighting::BaseColor {
            return Vec3::new(it.color[0], it.color[1], it.color[2]);
        }
        self.lit_base(material)
    }

    /// Emissive + ambient of a lit material: Ke + Ka∘A_global.
    #[inline(always)]
    fn lit_base(&self, material: &Material) -> Vec3 {
        material.emissive + material.ambient * self.desc.environment.ambient
    }

    /// Calls `each(light, sample)` for every light whose term at the hit is not zero, in the
    /// order the Phong sum adds them (`light` 0 is the headlight, k + 1 the k-th light of
    /// the instance's set). [`ShadeContext::local_base`] plus these terms, each scaled by its
    /// shadow transmittance, summed in this order and clamped, is [`ShadeContext::shade`]'s
    /// Phong colour when nothing is shadowed.
    ///
    /// `secondary`: the ray is not a camera ray, so the viewer direction of the specular term
    /// is the ray's reversed direction instead of the camera's axis.
    #[inline(always)]
    pub fn light_terms(
        &self,
        it: &Interaction,
        ray: &Ray,
        secondary: bool,
        each: impl FnMut(u32, LightSample),
    ) {
        self.light_terms_of(&self.surface_of(it.instance), it, ray, secondary, each);
    }

    /// What shading reads of instance `instance`, looked up once for all of a hit's terms.
    #[inline(always)]
    pub(crate) fn surface_of(&self, instance: u32) -> SurfaceOf<'_> {
        let inst = self.desc.instances.get(instance as usize);
        SurfaceOf {
            material: self.material_of(inst),
            sidedness: inst.map_or(Sidedness::AsIs, |i| i.sidedness),
            light_set: inst.map_or(0, |i| i.lights.0),
            lights: inst
                .and_then(|i| self.light_sets.get(i.lights.0 as usize))
                .map_or(&[], Vec::as_slice),
        }
    }

    /// [`ShadeContext::light_terms`] with the hit's instance already looked up
    /// ([`ShadeContext::surface_of`]).
    #[inline(always)]
    pub(crate) fn light_terms_of(
        &self,
        surface: &SurfaceOf<'_>,
        it: &Interaction,
        ray: &Ray,
        secondary: bool,
        mut each: impl FnMut(u32, LightSample),
    ) {
        let material = surface.material;
        if material.lighting == Lighting::BaseColor {
            return;
        }
        let kd = Vec3::new(it.color[0], it.color[1], it.color[2]);
        let n = orient_normal(it, ray, surface.sidedness);
        let terms = PhongTerms {
            kd,
            ks: material.specular,
            specular: material.specular != Vec3::ZERO,
            exponent: 128.0 * saturate1(material.shininess),
            attenuation: self.desc.environment.attenuation,
            v_prime: if secondary {
                (-ray.dir).normalize_or_zero()
            } else {
                self.view.backward()
            },
            camera_view: !secondary,
        };
        if let Some(light) = &self.headlight {
            if let Some(l) = terms.light(light, it.p, n) {
                each(0, l);
            }
        }
        for (k, light) in surface.lights.iter().enumerate() {
            if let Some(l) = terms.light(light, it.p, n) {
                each(u32::try_from(k + 1).unwrap_or(u32::MAX), l);
            }
        }
    }

    /// C = f·C + (1 − f)·fog colour (§4.4) over a ray segment ending at `p`: camera rays by
    /// the hit's eye-space depth |z_eye| (`secondary` = `None`), other rays by the segment's
    /// length.
    pub fn fog_segment(&self, color: Vec3, p: Vec3, secondary: Option<f32>) -> Vec3 {
        let Some(fog) = self.fog else {
            return color;
        };
        let z = match secondary {
            Some(d) => d,
            None => self.view.view_depth(p).abs(),
        };
        let f = fog_factor(fog.kind, z, fog.visibility);
        f * color + (1.0 - f) * fog.color
    }

    /// The scene description being shaded.
    pub(crate) fn desc(&self) -> &SceneDesc {
        self.desc
    }

    /// Ray distances of the near and far side of the scene's bounding sphere, between which
    /// the `depth` model's grey runs from 1 to 0.
    pub(crate) fn depth_range(&self) -> (f32, f32) {
        (self.depth_near, self.depth_far)
    }

    /// [`ShadeContext::fog_segment`] for a camera-sample fragment at eye depth `z` (the
    /// overlay's lines, points and labels).
    pub(crate) fn fog_at_depth(&self, color: Vec3, z: f32) -> Vec3 {
        match self.fog {
            Some(fog) if self.model.fogs() => {
                let f = fog_factor(fog.kind, z.abs(), fog.visibility);
                f * color + (1.0 - f) * fog.color
            }
            _ => color,
        }
    }

    /// GL's per-vertex colour of an overlay vertex (a line end or a point) at `p` in the
    /// frame's model, before fog: lit by Phong with the camera's viewer direction and no
    /// shadows when it has a normal and its material is lit, else its diffuse colour `kd`
    /// (SGI draws lines and points without normals unlit). Normals are used as given (GL's
    /// one-sided lighting).
    pub(crate) fn vertex_color(
        &self,
        p: Vec3,
        normal: Option<Vec3>,
        kd: Vec3,
        material: Option<&Material>,
        lights: LightSetId,
    ) -> Vec3 {
        let material = material.unwrap_or(&self.fallback_material);
        let n = normal
            .map(Vec3::normalize_or_zero)
            .filter(|n| *n != Vec3::ZERO && n.is_finite());
        let lit = material.lighting == Lighting::Phong;
        match (self.model, n) {
            (_, None) | (Shading::Flat | Shading::Depth, _) => saturate(kd),
            (_, Some(_)) if !lit => saturate(kd),
            (Shading::Normal, Some(n)) => saturate(0.5 * (n + Vec3::ONE)),
            (Shading::Ambient, Some(_)) => saturate(self.lit_base(material)),
            (Shading::Phong | Shading::Raytrace, Some(n)) => {
                let terms = PhongTerms {
                    kd,
                    ks: material.specular,
                    specular: material.specular != Vec3::ZERO,
                    exponent: 128.0 * saturate1(material.shininess),
                    attenuation: self.desc.environment.attenuation,
                    v_prime: self.view.backward(),
                    camera_view: true,
                };
                let mut c = self.lit_base(material);
                let set = self.light_sets.get(lights.0 as usize);
                for light in self.headlight.iter().chain(set.into_iter().flatten()) {
                    if let Some(l) = terms.light(light, p, n) {
                        c += l.color;
                    }
                }
                saturate(c)
            }
        }
    }
}

/// A light as one frame sees it: directional lights are the same at every point, so their
/// L and half vector are computed once instead of per hit and light.
#[derive(Clone, Copy, Debug)]
struct FrameLight {
    light: Light,
    /// Directional lights: L = −normalize(direction) and H = normalize(L + V′).
    fixed: Option<(Vec3, Vec3)>,
}

impl FrameLight {
    fn new(light: Light, v_prime: Vec3) -> FrameLight {
        let fixed = match light.kind {
            LightKind::Directional { direction } => {
                let l = -direction.normalize_or_zero();
                Some((l, (l + v_prime).normalize_or_zero()))
            }
            _ => None,
        };
        FrameLight { light, fixed }
    }
}

/// Per-hit factors of the light sum.
struct PhongTerms {
    kd: Vec3,
    ks: Vec3,
    /// `ks` is not black: without it the specular term (and its powf) is skipped, since
    /// 0·x adds nothing for the finite x it takes.
    specular: bool,
    exponent: f32,
    /// (quadratic, linear, constant).
    attenuation: Vec3,
    /// The viewer direction V′: the camera's backward axis (non-local viewer), or the
    /// reversed direction of a secondary ray.
    v_prime: Vec3,
    /// `v_prime` is the camera's axis, so directional lights' precomputed H applies.
    camera_view: bool,
}

/// One light's unshadowed term at a surface point, and where that light is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// att·spot·[Kd∘I·N·L + Ks∘I·(N·H)^e]: what the light adds when nothing shadows it.
    pub color: Vec3,
    /// Unit vector from the point towards the light.
    pub to_light: Vec3,
    /// Distance to the light; +∞ for directional lights.
    pub distance: f32,
    /// The light's position (point and spot lights); `None` for directional lights.
    pub position: Option<Vec3>,
}

impl PhongTerms {
    /// One light's att·spot·[diffuse + specular] at `p` with unit normal `n`, and where the
    /// light is seen from `p`; `None` where the term is zero (outside a spot's cone, or
    /// N·L ≤ 0), so no shadow ray is needed for it.
    #[inline(always)]
    fn light(&self, frame_light: &FrameLight, p: Vec3, n: Vec3) -> Option<LightSample> {
        let light = &frame_light.light;
        let (l, h, att, spot, distance) = match (frame_light.fixed, light.kind) {
            // The precomputed H assumes the camera's viewer direction.
            (Some((l, h)), _) => (l, self.camera_view.then_some(h), 1.0, 1.0, f32::INFINITY),
            (None, LightKind::Directional { direction }) => (
                -direction.normalize_or_zero(),
                None,
                1.0,
                1.0,
                f32::INFINITY,
            ),
            (None, LightKind::Point { position }) => {
                let (l, d) = towards(position, p);
                (l, None, self.attenuate(d), 1.0, d)
            }
            (
                None,
                LightKind::Spot {
                    position,
                    direction,
                    exponent,
                    cut_off,
                },
            ) => {
                let (l, d) = towards(position, p);
                (
                    l,
                    None,
                    self.attenuate(d),
                    spot_factor(l, direction, exponent, cut_off),
                    d,
                )
            }
        };
        if att * spot == 0.0 {
            return None;
        }
        let n_dot_l = n.dot(l);
        if n_dot_l <= 0.0 {
            // No diffuse, and OpenGL gates the specular term on N·L > 0.
            return None;
        }
        let color = if !self.specular {
            att * spot * light.color * (self.kd * n_dot_l)
        } else {
            let h = h.unwrap_or_else(|| (l + self.v_prime).normalize_or_zero());
            // powf(x, 0) is 1 even for x = 0: shininess 0 lights every N·L > 0 point, as GL
            // does.
            let spec = n.dot(h).max(0.0).powf(self.exponent);
            att * spot * light.color * (self.kd * n_dot_l + self.ks * spec)
        };
        Some(LightSample {
            color,
            to_light: l,
            distance,
            position: match light.kind {
                LightKind::Directional { .. } => None,
                LightKind::Point { position } | LightKind::Spot { position, .. } => Some(position),
            },
        })
    }

    /// 1/(c + l·d + q·d²); a non-positive denominator (all coefficients 0) is floored so
    /// the light saturates instead of producing ∞·0 = NaN.
    fn attenuate(&self, d: f32) -> f32 {
        let [q, l, c] = self.attenuation.to_array();
        1.0 / (c + l * d + q * d * d).max(1e-6)
    }
}

/// What shading reads of a hit's instance ([`ShadeContext::surface_of`]).
#[derive(Clone, Copy)]
pub(crate) struct SurfaceOf<'s> {
    /// The instance's material (the default one for a malformed description).
    pub material: &'s Material,
    sidedness: Sidedness,
    /// The instance's light set: its index, and its lights.
    pub light_set: u32,
    lights: &'s [FrameLight],
}

/// Unit vector from `p` towards `light_pos`, and the distance.
fn towards(light_pos: Vec3, p: Vec3) -> (Vec3, f32) {
    let to = light_pos - p;
    let d = to.length();
    if d > 0.0 {
        (to / d, d)
    } else {
        (Vec3::ZERO, 0.0)
    }
}

/// OpenGL's spot factor: 0 outside the cone γ > cut-off, else cos γ ^ exponent, where
/// cos γ = (−L)·D. A cut-off of π or more is GL's 180° special value: no cone at all.
pub fn spot_factor(l: Vec3, direction: Vec3, exponent: f32, cut_off: f32) -> f32 {
    if cut_off >= std::f32::consts::PI {
        return 1.0;
    }
    let d = direction.normalize_or_zero();
    let cos_gamma = (-l).dot(d);
    if cos_gamma < cut_off.cos() || d == Vec3::ZERO {
        return 0.0;
    }
    cos_gamma.max(0.0).powf(exponent.max(0.0))
}

/// Orients the shading normal per §4.9: for [`Sidedness::TwoSided`], flip it when the
/// geometric normal faces away from the ray origin (ray direction · n_geom > 0).
pub fn orient_normal(it: &Interaction, ray: &Ray, sidedness: Sidedness) -> Vec3 {
    match sidedness {
        Sidedness::TwoSided if ray.dir.dot(it.n_geom) > 0.0 => -it.n_shading,
        _ => it.n_shading,
    }
}

/// The fog blend factor f (1 = no fog) at eye depth `z` (§4.4): HAZE linear from 0 to the
/// visibility, FOG exp(−(4/vis)·z), SMOKE exp(−((2/vis)·z)²).
pub fn fog_factor(kind: FogKind, z: f32, visibility: f32) -> f32 {
    let f = match kind {
        FogKind::None => 1.0,
        FogKind::Haze => (visibility - z) / visibility,
        FogKind::Fog => (-(4.0 / visibility) * z).exp(),
        FogKind::Smoke => {
            let s = (2.0 / visibility) * z;
            (-(s * s)).exp()
        }
    };
    saturate1(f)
}

/// Fog with the visibility resolved: 0 means the far distance of the view volume (near +
/// its depth); when the camera has no usable far plane, the far side of the scene.
fn resolve_fog(env: &Environment, camera_far: f32, scene_far: f32) -> Option<Fog> {
    if env.fog == FogKind::None {
        return None;
    }
    let visibility = if env.fog_visibility > 0.0 && env.fog_visibility.is_finite() {
        env.fog_visibility
    } else if camera_far > 0.0 && camera_far.is_finite() {
        camera_far
    } else {
        scene_far
    };
    Some(Fog {
        kind: env.fog,
        color: env.fog_color,
        visibility,
    })
}

/// Whether a surface of transparency `transparency` and mirror reflectance `reflective`
/// shows its local colour alone: opaque and no mirror (after the clamps the recursive model
/// applies), so that no reflected or transmitted ray adds to it.
#[inline(always)]
pub(crate) fn only_local(transparency: f32, reflective: Vec3) -> bool {
    saturate1(transparency) == 0.0 && saturate(reflective) == Vec3::ZERO
}

/// Clamp each channel to [0, 1]; NaN becomes 0 (f32::max returns the non-NaN operand).
pub(crate) fn saturate(v: Vec3) -> Vec3 {
    v.max(Vec3::ZERO).min(Vec3::ONE)
}

/// Clamp to [0, 1]; NaN becomes 0.
pub(crate) fn saturate1(x: f32) -> f32 {
    if x >= 0.0 {
        x.min(1.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Instance, LightSetId, MaterialId, Projection, Shape};
    use glam::{Affine3A, Quat};

    /// A 1×1 view from (0, 0, 5) down −z, and a unit sphere at the origin.
    fn setup() -> (Camera, RayGenerator) {
        let camera = Camera {
            position: Vec3::new(0.0, 0.0, 5.0),
            orientation: Quat::IDENTITY,
            projection: Projection::Perspective { height_angle: 0.5 },
            ..Camera::inventor_default()
        };
        let view = camera.ray_generator(1, 1).unwrap();
        (camera, view)
    }

    fn one_sphere(material: Material, lights: Vec<Light>) -> SceneDesc {
        SceneDesc {
            materials: vec![material],
            light_sets: vec![lights],
            instances: vec![Instance {
                shape: Shape::Sphere { radius: 1.0 },
                world_from_object: Affine3A::IDENTITY,
                material: MaterialId(0),
                lights: LightSetId(0),
                sidedness: Sidedness::AsIs,
            }],
            ..SceneDesc::default()
        }
    }

    /// The interaction of the centre ray with the unit sphere: hit at (0,0,1), N = +z.
    fn front_hit(color: [f32; 4]) -> (Interaction, Ray, f32) {
        let it = Interaction {
            p: Vec3::Z,
            n_geom: Vec3::Z,
            n_shading: Vec3::Z,
            color,
            instance: 0,
            p_error: Vec3::ZERO,
            uv: glam::Vec2::ZERO,
            duv: [Vec3::ZERO; 2],
        };
        (it, Ray::new(Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z), 4.0)
    }

    fn shade(desc: &SceneDesc, model: Shading, it: &Interaction, ray: &Ray, t: f32) -> Vec3 {
        let (camera, view) = setup();
        let ctx = ShadeContext::new(desc, &camera, &view, (-Vec3::ONE, Vec3::ONE), model);
        ctx.shade(it, ray, t).color
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() < 1e-5
    }

    const DOWN_Z: LightKind = LightKind::Directional {
        direction: Vec3::NEG_Z,
    };

    #[test]
    fn phong_directional_at_normal_incidence() {
        // Kd 0.8, light 1 along −z onto N = +z: N·L = 1 → 0.8; ambient 0.2·0.2 = 0.04;
        // Ks 0 → C = 0.84.
        let desc = one_sphere(
            Material::default(),
            vec![Light {
                kind: DOWN_Z,
                color: Vec3::ONE,
            }],
        );
        let (it, ray, t) = front_hit([0.8, 0.8, 0.8, 0.0]);
        assert!(close(
            shade(&desc, Shading::Phong, &it, &ray, t),
            Vec3::splat(0.84)
        ));
    }

    #[test]
    fn phong_oblique_light_specular_and_emissive() {
        // Light from 60° off the normal in the xz plane: L = (sin 60, 0, cos 60), N·L = 0.5.
        // Kd (1, 0.5, 0): diffuse = (0.5, 0.25, 0). V′ = +z, H = normalize(L + z) at 30°:
        // N·H = cos 30 = 0.8660254; shininess 0.5 → exponent 64 → 0.8660254^64 = 1.0045e-4.
        // Ks 1 → + 1.0045e-4 per channel. Ka 0, Ke (0, 0, 0.25).
        let l = Vec3::new(60f32.to_radians().sin(), 0.0, 0.5);
        let material = Material {
            ambient: Vec3::ZERO,
            specular: Vec3::ONE,
            emissive: Vec3::new(0.0, 0.0, 0.25),
            shininess: 0.5,
            ..Material::default()
        };
        let desc = one_sphere(
            material,
            vec![Light {
                kind: LightKind::Directional { direction: -l },
                color: Vec3::ONE,
            }],
        );
        let (it, ray, t) = front_hit([1.0, 0.5, 0.0, 0.0]);
        let spec = 0.866_025_4f32.powf(64.0);
        let want = Vec3::new(0.5 + spec, 0.25 + spec, 0.25 + spec);
        assert!(close(shade(&desc, Shading::Phong, &it, &ray, t), want));
    }

    #[test]
    fn shininess_zero_gives_specular_wherever_lit_and_none_behind() {
        // s = 0 → exponent 0 → spec term = Ks even at grazing N·H; Kd 0, Ka 0, Ks 0.3.
        let material = Material {
            ambient: Vec3::ZERO,
            diffuse: Vec3::ZERO,
            specular: Vec3::splat(0.3),
            shininess: 0.0,
            ..Material::default()
        };
        let lit = one_sphere(
            material.clone(),
            vec![Light {
                kind: LightKind::Directional {
                    direction: Vec3::new(-1.0, 0.0, -0.01).normalize(),
                },
                color: Vec3::ONE,
            }],
        );
        let (it, ray, t) = front_hit([0.0, 0.0, 0.0, 0.0]);
        assert!(close(
            shade(&lit, Shading::Phong, &it, &ray, t),
            Vec3::splat(0.3)
        ));
        // The light from behind (N·L < 0): no specular either.
        let behind = one_sphere(
            material,
            vec![Light {
                kind: LightKind::Directional { direction: Vec3::Z },
                color: Vec3::ONE,
            }],
        );
        assert_eq!(shade(&behind, Shading::Phong, &it, &ray, t), Vec3::ZERO);
    }

    #[test]
    fn point_light_attenuation() {
        // Point light at (0,0,3), hit at (0,0,1): d = 2, N·L = 1. Attenuation (q,l,c) =
        // (0.25, 0.5, 1) → 1/(1 + 0.5·2 + 0.25·4) = 1/3. Kd 0.9, Ka 0 → 0.3.
        let mut desc = one_sphere(
            Material {
                ambient: Vec3::ZERO,
                ..Material::default()
            },
            vec![Light {
                kind: LightKind::Point {
                    position: Vec3::new(0.0, 0.0, 3.0),
                },
                color: Vec3::ONE,
            }],
        );
        desc.environment.attenuation = Vec3::new(0.25, 0.5, 1.0);
        let (it, ray, t) = front_hit([0.9, 0.9, 0.9, 0.0]);
        assert!(close(
            shade(&desc, Shading::Phong, &it, &ray, t),
            Vec3::splat(0.3)
        ));
        // All-zero attenuation saturates instead of NaN.
        desc.environment.attenuation = Vec3::ZERO;
        assert!(close(shade(&desc, Shading::Phong, &it, &ray, t), Vec3::ONE));
    }

    #[test]
    fn spot_cut_off_and_exponent() {
        // Spot at (0,0,3) aimed at (0,0,−1): the hit at (0,0,1) is on the axis, cos γ = 1,
        // spot = 1 → Kd 0.5 · 1 = 0.5 (Ka 0).
        let spot = |direction: Vec3, exponent, cut_off| {
            one_sphere(
                Material {
                    ambient: Vec3::ZERO,
                    ..Material::default()
                },
                vec![Light {
                    kind: LightKind::Spot {
                        position: Vec3::new(0.0, 0.0, 3.0),
                        direction,
                        exponent,
                        cut_off,
                    },
                    color: Vec3::ONE,
                }],
            )
        };
        let (it, ray, t) = front_hit([0.5, 0.5, 0.5, 0.0]);
        let on_axis = spot(Vec3::NEG_Z, 10.0, 0.3);
        assert!(close(
            shade(&on_axis, Shading::Phong, &it, &ray, t),
            Vec3::splat(0.5)
        ));
        // Tilted 0.2 rad off the point, cut-off 0.3: inside; spot = cos(0.2)^10 = 0.8178.
        let tilt = Vec3::new(0.2f32.sin(), 0.0, -0.2f32.cos());
        let inside = spot(tilt, 10.0, 0.3);
        let want = 0.5 * 0.2f32.cos().powf(10.0);
        assert!(close(
            shade(&inside, Shading::Phong, &it, &ray, t),
            Vec3::splat(want)
        ));
        // Same tilt, cut-off 0.15 < 0.2: outside → only ambient (0) remains.
        let outside = spot(tilt, 10.0, 0.15);
        assert_eq!(shade(&outside, Shading::Phong, &it, &ray, t), Vec3::ZERO);
        // Unit tests of the factor itself, exponent 0.01 (dropOffRate 0): ≈ 1 inside.
        assert!((spot_factor(Vec3::Z, Vec3::NEG_Z, 0.01, 0.5) - 1.0).abs() < 1e-6);
        assert_eq!(spot_factor(-Vec3::X, Vec3::NEG_Z, 0.01, 0.5), 0.0);
        assert_eq!(
            spot_factor(-Vec3::X, Vec3::NEG_Z, 5.0, std::f32::consts::PI),
            1.0
        );
    }

    #[test]
    fn headlight_is_rotated_by_the_camera() {
        // Headlight (0,0,−1) in camera space; the camera looks down −z, so it hits N = +z
        // head on: 0.8 + 0.04 = 0.84.
        let mut desc = one_sphere(Material::default(), vec![]);
        desc.headlight = Some(Light {
            kind: DOWN_Z,
            color: Vec3::ONE,
        });
        let (it, ray, t) = front_hit([0.8, 0.8, 0.8, 0.0]);
        assert!(close(
            shade(&desc, Shading::Phong, &it, &ray, t),
            Vec3::splat(0.84)
        ));
        // A camera turned 90° about y looks down −x; its headlight travels along −x and
        // grazes N = +z: N·L = 0 → only ambient 0.04.
        let camera = Camera {
            position: Vec3::new(5.0, 0.0, 0.0),
            orientation: Quat::from_rotation_y(std::f32::consts::FRAC_PI_2),
            ..Camera::inventor_default()
        };
        let view = camera.ray_generator(1, 1).unwrap();
        let ctx = ShadeContext::new(
            &desc,
            &camera,
            &view,
            (-Vec3::ONE, Vec3::ONE),
            Shading::Phong,
        );
        let c = ctx.shade(&it, &ray, t).color;
        assert!(close(c, Vec3::splat(0.04)), "{c}");
    }

    #[test]
    fn ambient_flat_normal_base_color_models() {
        let material = Material {
            ambient: Vec3::new(0.5, 1.0, 0.0),
            emissive: Vec3::new(0.1, 0.0, 0.0),
            ..Material::default()
        };
        let desc = one_sphere(
            material.clone(),
            vec![Light {
                kind: DOWN_Z,
                color: Vec3::ONE,
            }],
        );
        let (it, ray, t) = front_hit([0.3, 0.6, 0.9, 0.0]);
        // Ambient: Ke + Ka∘0.2 = (0.1 + 0.1, 0.2, 0).
        assert!(close(
            shade(&desc, Shading::Ambient, &it, &ray, t),
            Vec3::new(0.2, 0.2, 0.0)
        ));
        assert!(close(
            shade(&desc, Shading::Flat, &it, &ray, t),
            Vec3::new(0.3, 0.6, 0.9)
        ));
        // Normal +z → (0.5, 0.5, 1).
        assert!(close(
            shade(&desc, Shading::Normal, &it, &ray, t),
            Vec3::new(0.5, 0.5, 1.0)
        ));
        // BASE_COLOR: C = Kd, no light, no ambient.
        let base = one_sphere(
            Material {
                lighting: Lighting::BaseColor,
                ..material
            },
            vec![],
        );
        assert!(close(
            shade(&base, Shading::Phong, &it, &ray, t),
            Vec3::new(0.3, 0.6, 0.9)
        ));
    }

    #[test]
    fn depth_model_spans_the_bounding_sphere() {
        // Box ±1 → sphere r = √3 around the origin; eye at distance 5: near 5 − √3, far 5 + √3.
        let desc = one_sphere(Material::default(), vec![]);
        let (it, ray, _) = front_hit([0.8, 0.8, 0.8, 0.0]);
        let s3 = 3f32.sqrt();
        let g = |t| shade(&desc, Shading::Depth, &it, &ray, t).x;
        assert!((g(5.0 - s3) - 1.0).abs() < 1e-5);
        assert!(g(5.0 + s3).abs() < 1e-5);
        assert!((g(5.0) - 0.5).abs() < 1e-5);
        assert_eq!(g(100.0), 0.0);
    }

    #[test]
    fn two_sided_flips_towards_the_viewer_and_as_is_does_not() {
        // Seen from inside the sphere: ray along −z hits the far wall at (0,0,−1), whose
        // outward normal (0,0,−1) faces away from the ray origin.
        let it = Interaction {
            p: Vec3::NEG_Z,
            n_geom: Vec3::NEG_Z,
            n_shading: Vec3::NEG_Z,
            color: [0.8, 0.8, 0.8, 0.0],
            instance: 0,
            p_error: Vec3::ZERO,
            uv: glam::Vec2::ZERO,
            duv: [Vec3::ZERO; 2],
        };
        let ray = Ray::new(Vec3::ZERO, Vec3::NEG_Z);
        assert_eq!(orient_normal(&it, &ray, Sidedness::TwoSided), Vec3::Z);
        assert_eq!(orient_normal(&it, &ray, Sidedness::AsIs), Vec3::NEG_Z);
        // A front face is not flipped.
        let (front, fray, _) = front_hit([0.0; 4]);
        assert_eq!(orient_normal(&front, &fray, Sidedness::TwoSided), Vec3::Z);
    }

    #[test]
    fn fog_factors() {
        // HAZE: linear, z = 25 of 100 → 0.75. FOG: exp(−4·0.25) = 0.3678794.
        // SMOKE: exp(−(2·0.25)²) = exp(−0.25) = 0.7788008.
        assert!((fog_factor(FogKind::Haze, 25.0, 100.0) - 0.75).abs() < 1e-6);
        assert!((fog_factor(FogKind::Fog, 25.0, 100.0) - 0.367_879_4).abs() < 1e-6);
        assert!((fog_factor(FogKind::Smoke, 25.0, 100.0) - 0.778_800_8).abs() < 1e-6);
        assert_eq!(fog_factor(FogKind::Haze, 200.0, 100.0), 0.0);
        // Applied: haze with visibility 8, hit at eye depth 4 → f = 0.5; colour 0.84 with
        // fog colour (0, 0, 1): (0.42, 0.42, 0.92).
        let mut desc = one_sphere(
            Material::default(),
            vec![Light {
                kind: DOWN_Z,
                color: Vec3::ONE,
            }],
        );
        desc.environment.fog = FogKind::Haze;
        desc.environment.fog_color = Vec3::Z;
        desc.environment.fog_visibility = 8.0;
        let (it, ray, t) = front_hit([0.8, 0.8, 0.8, 0.0]);
        assert!(close(
            shade(&desc, Shading::Phong, &it, &ray, t),
            Vec3::new(0.42, 0.42, 0.92)
        ));
        // Visibility 0 → the camera's far distance (10 for the default camera): f = 0.6.
        desc.environment.fog_visibility = 0.0;
        let c = shade(&desc, Shading::Phong, &it, &ray, t);
        assert!(close(c, Vec3::new(0.504, 0.504, 0.904)), "{c}");
        // Not fogged in the flat view.
        assert!(close(
            shade(&desc, Shading::Flat, &it, &ray, t),
            Vec3::splat(0.8)
        ));
    }

    #[test]
    fn malformed_indices_fall_back_instead_of_panicking() {
        let mut desc = one_sphere(Material::default(), vec![]);
        desc.instances[0].material = MaterialId(99);
        desc.instances[0].lights = LightSetId(99);
        let (mut it, ray, t) = front_hit([0.8, 0.8, 0.8, 0.0]);
        assert!(close(
            shade(&desc, Shading::Phong, &it, &ray, t),
            Vec3::splat(0.04)
        ));
        it.instance = 1234;
        assert!(close(
            shade(&desc, Shading::Ambient, &it, &ray, t),
            Vec3::splat(0.04)
        ));
        // NaN colours are clamped to 0, not propagated.
        it.color = [f32::NAN, 0.5, 2.0, 0.0];
        assert_eq!(
            shade(&desc, Shading::Flat, &it, &ray, t),
            Vec3::new(0.0, 0.5, 1.0)
        );
    }
}
