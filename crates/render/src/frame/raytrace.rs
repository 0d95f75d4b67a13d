//! Recursive ray tracing (Whitted 1980), the `raytrace` shading model.
//!
//! A hit with local colour C_local, transparency τ and mirror reflectance k_r returns
//!
//! ```text
//! C = clamp((1 − τ)·C_local + k_r ∘ C(reflected ray) + τ·C(transmitted ray))
//! ```
//!
//! then fogged over the ray's segment. C_local is Inventor's lighting equation (§4.12) with
//! each light's term scaled by that light's shadow transmittance S_L: the product of τ over
//! every surface a shadow ray from the hit to the light crosses (shadow rays do not refract).
//! Reflection mirrors the ray about the shading normal facing it; refraction follows Snell's
//! law with the material's η inside and 1 outside (the geometric normal against the ray says
//! which side), and on total internal reflection the transmitted share follows the mirror
//! direction. A ray of depth d spawns children only while d + 1 ≤ `max_depth`, and only when
//! its accumulated weight (the product of k_r and τ along the path, largest channel) stays at
//! or above `min_weight`. On total internal reflection one mirror ray carries both shares, with
//! weight k_r + τ (the two rays would be the same ray). Rays leave surfaces from origins
//! offset by the hit point's rounding error bound ([`Interaction::spawn`]), never by a fixed
//! epsilon.
//!
//! Camera rays and their shadow rays are traced in bundles ([`Tracer::block`]): the shadow
//! rays of a block's samples toward one light are coherent, so they share the tree walks as
//! camera rays do. Every answer is the one single rays give, so the recorded ray tree of a
//! pixel ([`trace_pixel`]) is exactly what the frame computed.

use glam::Vec3;

#[cfg(target_arch = "x86_64")]
mod lanes;

use crate::accel::{Beam, Filter, Query, Scene, ShadowCache, LANES};
use crate::frame::camera::RayGenerator;
use crate::frame::film::{RenderError, RenderSettings};
use crate::frame::integrator::{next_t_min, outside_viewport, BEAM_MIN_RAYS};
use crate::frame::sampler::Sampler;
use crate::ray::{Hit, Interaction, Ray};
use crate::scene::Camera;
use crate::shading::texture::RayCone;
use crate::shading::{only_local, saturate, saturate1, LightSample, ShadeContext};

/// Most surfaces a shadow ray is continued through (transparent ones); a ray that still
/// meets surfaces after these is taken as blocked. Far above any sample scene's layering.
pub const MAX_SHADOW_LAYERS: u32 = 64;

/// Rays traced, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounts {
    /// Camera rays (transparency continuations of the compositing models included).
    pub primary: u64,
    /// Shadow-ray segments (one per light and hit, more through transparent surfaces).
    pub shadow: u64,
    pub reflected: u64,
    pub transmitted: u64,
}

impl RayCounts {
    /// All rays.
    pub fn total(&self) -> u64 {
        self.primary + self.shadow + self.reflected + self.transmitted
    }

    pub(crate) fn add(&mut self, o: &RayCounts) {
        self.primary += o.primary;
        self.shadow += o.shadow;
        self.reflected += o.reflected;
        self.transmitted += o.transmitted;
    }
}

/// What a ray of the tree is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayKind {
    Primary,
    Reflected,
    Transmitted,
}

/// One light's shadow test at a hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowRecord {
    /// 0 the headlight, k + 1 the k-th light of the hit instance's light set.
    pub light: u32,
    /// Unit direction toward the light and its distance (+∞ for directional lights).
    pub to_light: Vec3,
    pub distance: f32,
    /// S_L: 1 unshadowed, 0 blocked by an opaque surface.
    pub transmittance: f32,
    /// The instance and t of the nearest surface the shadow ray met, if any.
    pub blocker: Option<(u32, f32)>,
    /// The light is behind the surface as the ray sees it: S_L = 0 without a shadow ray.
    pub behind: bool,
}

/// What a ray of the tree hit.
#[derive(Clone, Debug, PartialEq)]
pub struct HitRecord {
    /// Index into [`SceneDesc::instances`](crate::scene::SceneDesc::instances).
    pub instance: u32,
    pub t: f32,
    pub p: Vec3,
    /// The shading normal facing the ray.
    pub normal: Vec3,
    /// C_local with the shadows applied, clamped.
    pub local: Vec3,
    /// Lights whose term is not zero at the hit, with their shadow transmittance.
    pub shadows: Vec<ShadowRecord>,
    /// k_r, τ and η of the surface.
    pub reflective: Vec3,
    pub transparency: f32,
    pub ior: f32,
    /// The ray enters the solid (it meets the surface's front).
    pub entering: bool,
    /// The transmitted share was totally internally reflected.
    pub total_internal_reflection: bool,
}

/// One ray of a pixel's ray tree ([`trace_pixel`]), in the order traced (depth first).
#[derive(Clone, Debug, PartialEq)]
pub struct TreeRay {
    pub kind: RayKind,
    /// 0 for camera rays.
    pub depth: u32,
    /// Index of the ray that spawned it in the same tree.
    pub parent: Option<usize>,
    pub origin: Vec3,
    pub dir: Vec3,
    /// Product of k_r and τ along the path (1 for camera rays).
    pub weight: Vec3,
    pub hit: Option<HitRecord>,
    /// The colour it returned (clamped, fogged).
    pub color: Vec3,
}

/// The ray trees of one pixel: one per sample, in sample order (none outside a cropped
/// viewport), and the pixel's colour (the mean of the samples, as the frame has it).
#[derive(Clone, Debug, PartialEq)]
pub struct PixelTrace {
    pub samples: Vec<Vec<TreeRay>>,
    pub color: Vec3,
    pub counts: RayCounts,
}

/// Shadow rays a bundle holds at most in a scene with transparent surfaces (see
/// [`Tracer::shadows`]).
const TRANSPARENT_BUNDLE: usize = 16;

/// One camera ray of a block, waiting for its shadow rays.
#[derive(Clone, Copy, Debug)]
enum Pending {
    /// The ray met nothing: the background.
    Miss,
    /// A hit on an opaque surface that is no mirror and has no texture, whose colour is
    /// therefore its base and light terms, fogged at the hit ([`Tracer::opaque_colour`]'s
    /// case, known before the shadow rays). Most camera hits are this; a third of the
    /// [`Waiting`] record's bytes.
    Lit {
        /// The hit point and the geometric normal (the overlay's depth test).
        p: Vec3,
        n_geom: Vec3,
        /// Emissive + ambient, before the light terms are added.
        base: Vec3,
        /// This hit's light terms in `BlockScratch::lights`.
        lights: (u32, u32),
    },
    /// Any other hit, coloured from its whole interaction ([`Tracer::surface`]).
    Surface(Waiting),
}

/// A camera hit that [`Pending::Lit`] does not describe.
#[derive(Clone, Copy, Debug)]
struct Waiting {
    hit: Hit,
    it: Interaction,
    /// Emissive + ambient, before the light terms are added.
    base: Vec3,
    /// This hit's light terms in `BlockScratch::lights`.
    lights: (u32, u32),
}

/// A light term of a pending hit and its shadow ray.
#[derive(Clone, Copy, Debug)]
struct LightTerm {
    /// Identifies the light (its set and its index in it; the headlight is the same light
    /// in every set): shadow rays are bundled per light.
    key: u32,
    /// The light's unshadowed term ([`LightSample::color`]).
    color: Vec3,
    /// The shadow ray, its t_max and the instances it tests ([`Tracer::shadow_ray`]);
    /// `None` when the light is behind the surface as the ray sees it
    /// ([`lit_from_behind`]): no shadow ray, S = 0.
    shadow: Option<(Ray, f32, Filter)>,
    transmittance: f32,
}

/// A camera hit's local colour before the clamp: its base plus its light terms
/// `lights` of `terms`, each scaled by its shadow ray's transmittance.
#[inline(always)]
fn lit(base: Vec3, lights: (u32, u32), terms: &[LightTerm]) -> Vec3 {
    let mut c = base;
    for l in terms
        .get(lights.0 as usize..lights.1 as usize)
        .unwrap_or_default()
    {
        c += l.transmittance * l.color;
    }
    c
}

/// Buffers of [`Tracer::block`], reused from block to block.
#[derive(Default)]
pub(crate) struct BlockScratch {
    pending: Vec<Pending>,
    lights: Vec<LightTerm>,
    /// (light key << 32 | request index), sorted: the requests grouped by light.
    order: Vec<u64>,
    shadow_beam: Beam,
    /// The camera rays' closest hits, traced in packets.
    hits: Vec<Option<Hit>>,
}

impl BlockScratch {
    /// The first surface camera ray `i` of the last [`Tracer::block`] met (for the overlay's
    /// depth test), `None` for a miss.
    pub(crate) fn first_surface(&self, i: usize) -> Option<crate::frame::overlay::SurfaceAt> {
        let (p, n) = match self.pending.get(i)? {
            Pending::Miss => return None,
            Pending::Lit { p, n_geom, .. } => (*p, *n_geom),
            Pending::Surface(w) => (w.it.p, w.it.n_geom),
        };
        Some(crate::frame::overlay::SurfaceAt { p, n })
    }
}

/// The recursive model's per-frame constants.
pub(crate) struct Tracer<'a> {
    scene: &'a Scene,
    ctx: &'a ShadeContext<'a>,
    background: Vec3,
    max_depth: u32,
    min_weight: f32,
    /// Some surface may be transparent: shadow rays must look at what they cross instead of
    /// stopping at the first hit.
    transparent: bool,
    /// Shadow rays walk the trees one by one instead of as bundles: the scene is opaque and
    /// has meshes (see [`Tracer::shadows`]).
    single_shadows: bool,
    /// The scene has textures: hits look their texel up, and rays carry footprints.
    textured: bool,
    /// The camera rays' footprint.
    cone: RayCone,
    /// Some instance's camera hits can be shaded in lanes (`lanes.rs`).
    lane_hits: bool,
}

/// Whether the light of `sample` lies on the other side of the surface than the one `ray`
/// sees: then the surface itself stands between them (S_L = 0, no shadow ray). The lighting
/// equation alone does not know it where normals are used as given (unknown vertex
/// ordering, §4.9): there the side facing away is lit like the front, as OpenGL lit it, and
/// the inside of a closed model would glow under lights outside it.
fn lit_from_behind(it: &Interaction, ray: &Ray, sample: &LightSample) -> bool {
    sample.to_light.dot(it.n_geom) * ray.dir.dot(it.n_geom) > 0.0
}

/// A light's bundling key: 0 for the headlight, else its set and index packed (sets and
/// lights beyond 2^16 share keys, which only makes bundles coarser).
fn light_key(set: u32, light: u32) -> u32 {
    if light == 0 {
        0
    } else {
        ((set & 0xffff) << 16 | (light & 0xffff)).max(1)
    }
}

/// The mirror direction of unit `d` about unit `n`.
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * d.dot(n) * n
}

/// The refracted direction of unit `d` through a surface with unit normal `n` facing the ray
/// (d·n < 0), `eta` = η_incident / η_transmitted; `None` on total internal reflection.
/// A ratio of exactly 1 leaves the direction unchanged.
pub fn refract(d: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    if eta == 1.0 {
        return Some(d);
    }
    let cos_i = -d.dot(n);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i).max(0.0);
    if sin2_t > 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((eta * d + (eta * cos_i - cos_t) * n).normalize_or_zero())
}

/// Where a tree records its rays, if it does.
type Tree<'t> = Option<&'t mut Vec<TreeRay>>;

impl<'a> Tracer<'a> {
    pub(crate) fn new(
        scene: &'a Scene,
        ctx: &'a ShadeContext<'a>,
        settings: &RenderSettings,
    ) -> Tracer<'a> {
        let mut tracer = Tracer {
            scene,
            ctx,
            background: settings.background,
            max_depth: settings.max_depth,
            min_weight: if settings.min_weight.is_nan() {
                0.0
            } else {
                settings.min_weight
            },
            transparent: scene.has_transparency(),
            single_shadows: !scene.has_transparency() && scene.stats().mesh_instances > 0,
            textured: !scene.desc().textures.is_empty(),
            cone: RayCone::for_view(ctx.view(), settings.spp),
            lane_hits: false,
        };
        tracer.lane_hits = tracer.any_lane_input();
        tracer
    }

    /// Applies the hit's texture, if its material has one, to the local colour: returns the
    /// textured colour and writes the textured transparency into `it.color[3]`. `dist` is the
    /// hit's distance along the ray, whose footprint is `cone`.
    fn apply_texture(
        &self,
        it: &mut Interaction,
        ray: &Ray,
        dist: f32,
        cone: RayCone,
        local: Vec3,
    ) -> Vec3 {
        if !self.textured {
            return local;
        }
        let Some(map) = self.ctx.material(it.instance).texture else {
            return local;
        };
        let tau = saturate1(it.color[3]);
        let (c, tau) = self
            .ctx
            .textured(&map, it, ray, cone.width_at(dist), local, tau);
        it.color[3] = tau;
        c
    }

    /// The shadow ray toward `light` from the hit, its t range's upper end, and the
    /// instances it tests ([`Scene::leaves_convex`]).
    fn shadow_ray(&self, it: &Interaction, light: &LightSample) -> (Ray, f32, Filter) {
        let (ray, t_max) = match light.position {
            // The light is at t = 1; the range is open there.
            Some(pos) => (it.spawn_to(pos), 1.0),
            None => (it.spawn(light.to_light), f32::INFINITY),
        };
        (ray, t_max, self.scene.leaves_convex(it, ray.dir))
    }

    /// The transmittance along a shadow ray, queried through `any` (whether anything lies in
    /// a t range) and `hit` (the closest hit in one); with `want_blocker`, also the first surface met (instance, t). In a
    /// scene without transparent surfaces one any-hit query decides; otherwise the surfaces
    /// are walked in order, S_L the product of their τ, until an opaque one.
    ///
    /// (Looking for an opaque blocker first with an any-hit query, then walking only the
    /// transparent instances, was tried: on glass.iv it costs 3 % more instructions, since
    /// most shadow rays that are not blocked pay for both.)
    #[inline(always)]
    fn transmittance_with(
        &self,
        ray: &Ray,
        t_max: f32,
        counts: &mut RayCounts,
        want_blocker: bool,
        mut any: impl FnMut(f32, f32) -> bool,
        mut hit: impl FnMut(f32, f32) -> Option<Hit>,
    ) -> (f32, Option<(u32, f32)>) {
        if !self.transparent && !want_blocker {
            counts.shadow += 1;
            return (if any(0.0, t_max) { 0.0 } else { 1.0 }, None);
        }
        let mut s = 1.0f32;
        let mut t_min = 0.0f32;
        let mut first = None;
        for _ in 0..MAX_SHADOW_LAYERS {
            counts.shadow += 1;
            let Some(h) = hit(t_min, t_max) else {
                return (s, first);
            };
            first = first.or(Some((h.instance, h.t)));
            let it = self.scene.interaction_for_shading(ray, &h);
            s *= if self.textured {
                self.ctx.shadow_transparency(&it, ray)
            } else {
                saturate1(it.color[3])
            };
            if s <= 0.0 || !h.t.is_finite() {
                return (0.0, first);
            }
            t_min = next_t_min(h.t, ray.origin);
        }
        (0.0, first)
    }

    /// S_L for a single shadow ray (and the first surface it met, when asked).
    fn transmittance(
        &self,
        ray: &Ray,
        t_max: f32,
        leaving: Filter,
        counts: &mut RayCounts,
        want_blocker: bool,
    ) -> (f32, Option<(u32, f32)>) {
        self.transmittance_with(
            ray,
            t_max,
            counts,
            want_blocker,
            |a, b| self.scene.occluded_from(ray, a, b, leaving),
            |a, b| self.scene.intersect_from(ray, a, b, leaving),
        )
    }

    /// The colour seen along a ray of depth `depth` with single-ray queries throughout:
    /// secondary rays, and camera rays whose tree is recorded.
    #[allow(clippy::too_many_arguments)]
    fn radiance(
        &self,
        ray: &Ray,
        leaving: Filter,
        kind: RayKind,
        depth: u32,
        weight: Vec3,
        counts: &mut RayCounts,
        mut tree: Tree<'_>,
        parent: Option<usize>,
        cone: RayCone,
    ) -> Vec3 {
        match kind {
            RayKind::Primary => counts.primary += 1,
            RayKind::Reflected => counts.reflected += 1,
            RayKind::Transmitted => counts.transmitted += 1,
        }
        let node = tree.as_deref_mut().map(|t| {
            t.push(TreeRay {
                kind,
                depth,
                parent,
                origin: ray.origin,
                dir: ray.dir,
                weight,
                hit: None,
                color: self.background,
            });
            t.len() - 1
        });
        let Some(hit) = self.scene.intersect_from(ray, 0.0, f32::INFINITY, leaving) else {
            return self.background;
        };
        let mut it = self.scene.interaction(ray, &hit);
        let secondary = kind != RayKind::Primary;
        let mut shadows = Vec::new();
        let surface = self.ctx.surface_of(it.instance);
        let mut c = self.ctx.local_base_of(surface.material, &it);
        self.ctx
            .light_terms_of(&surface, &it, ray, secondary, |light, ls| {
                let behind = lit_from_behind(&it, ray, &ls);
                let (s, blocker) = if behind {
                    (0.0, None)
                } else {
                    let (sray, t_max, filter) = self.shadow_ray(&it, &ls);
                    self.transmittance(&sray, t_max, filter, counts, tree.is_some())
                };
                if tree.is_some() {
                    shadows.push(ShadowRecord {
                        light,
                        to_light: ls.to_light,
                        distance: ls.distance,
                        transmittance: s,
                        blocker,
                        behind,
                    });
                }
                c += s * ls.color;
            });
        let dist = hit.t * ray.dir.length();
        let local = self.apply_texture(&mut it, ray, dist, cone, saturate(c));
        if let (Some(t), Some(k)) = (tree.as_deref_mut(), node) {
            if let Some(r) = t.get_mut(k) {
                r.hit = Some(HitRecord {
                    instance: hit.instance,
                    t: hit.t,
                    p: it.p,
                    normal: Vec3::ZERO,
                    local,
                    shadows,
                    reflective: Vec3::ZERO,
                    transparency: 0.0,
                    ior: 1.0,
                    entering: true,
                    total_internal_reflection: false,
                });
            }
        }
        if tree.is_none() {
            if let Some(c) = self.opaque_colour(ray, &hit, &it, local, kind) {
                // Opaque and not a mirror: the local colour is all there is.
                return c;
            }
        }
        self.surface(
            ray, &hit, &it, local, kind, depth, weight, counts, tree, node, cone,
        )
    }

    /// The colour of a hit on an opaque surface that is no mirror, whose colour is the
    /// local one (fogged); `None` for any other ([`Tracer::surface`] then). Inlined where
    /// the block's camera hits are coloured: the call of `surface`, eleven arguments and the
    /// spills of its recursive body, were 51 of its 87 instructions a camera hit on
    /// spheres.iv.
    #[inline(always)]
    fn opaque_colour(
        &self,
        ray: &Ray,
        hit: &Hit,
        it: &Interaction,
        local: Vec3,
        kind: RayKind,
    ) -> Option<Vec3> {
        let material = self.ctx.material(it.instance);
        if !only_local(it.color[3], material.reflective) {
            return None;
        }
        let secondary = (kind != RayKind::Primary).then(|| hit.t * ray.dir.length());
        Some(self.ctx.fog_segment(local, it.p, secondary))
    }

    /// The colour a ray returns from its hit, given the hit's shadowed local colour, for the
    /// hits [`Tracer::opaque_colour`] does not answer (its callers ask it first, unless a
    /// tree is recorded): the reflected and transmitted rays (single-ray queries), the
    /// weighted sum, the clamp and the fog of the segment. Fills in the hit's record and the
    /// returned colour when a tree is recorded (`node` is the ray's entry).
    #[allow(clippy::too_many_arguments)]
    fn surface(
        &self,
        ray: &Ray,
        hit: &Hit,
        it: &Interaction,
        local: Vec3,
        kind: RayKind,
        depth: u32,
        weight: Vec3,
        counts: &mut RayCounts,
        mut tree: Tree<'_>,
        node: Option<usize>,
        cone: RayCone,
    ) -> Vec3 {
        let material = self.ctx.material(it.instance);
        let tau = saturate1(it.color[3]);
        let kr = saturate(material.reflective);
        let secondary = (kind != RayKind::Primary).then(|| hit.t * ray.dir.length());
        let eta = if material.ior.is_finite() && material.ior > 0.0 {
            material.ior
        } else {
            1.0
        };
        let d = ray.dir.normalize_or_zero();
        // The shading normal facing the ray; the geometric one says which side we are on.
        let n = if it.n_shading.dot(d) < 0.0 {
            it.n_shading
        } else {
            -it.n_shading
        };
        let entering = d.dot(it.n_geom) < 0.0;
        let mut c = (1.0 - tau) * local;
        let child_depth = depth + 1;
        // The transmitted direction, or None on total internal reflection, when τ > 0.
        let refracted = (tau > 0.0).then(|| {
            let ratio = if entering { 1.0 / eta } else { eta };
            refract(d, n, ratio).filter(|t| *t != Vec3::ZERO)
        });
        let tir = matches!(refracted, Some(None));
        if child_depth <= self.max_depth {
            // On total internal reflection the transmitted share follows the mirror ray:
            // one ray carries both, k_r∘C + τ·C = (k_r + τ)∘C, so that a glass solid costs
            // a ray a bounce instead of doubling them at every bounce.
            let mirror_share = if tir { kr + Vec3::splat(tau) } else { kr };
            // Children's footprints (only textures look at them): as wide as this ray's at
            // the hit, a reflection spreading by the surface's curvature.
            let dist = hit.t * ray.dir.length();
            let curvature = if self.textured {
                self.scene.curvature(hit)
            } else {
                0.0
            };
            let mut child = |dir: Vec3, kind: RayKind, w: Vec3| {
                let r = it.spawn(dir);
                let leaving = self.scene.leaves_convex(it, r.dir);
                let tree = tree.as_deref_mut();
                let cone = if kind == RayKind::Reflected {
                    cone.reflected(dist, curvature)
                } else {
                    cone.transmitted(dist)
                };
                self.radiance(&r, leaving, kind, child_depth, w, counts, tree, node, cone)
            };
            let w = weight * mirror_share;
            if mirror_share != Vec3::ZERO && w.max_element() >= self.min_weight {
                c += mirror_share * child(reflect(d, n), RayKind::Reflected, w);
            }
            let w = weight * tau;
            if let Some(Some(dir)) = refracted {
                if w.max_element() >= self.min_weight {
                    c += tau * child(dir, RayKind::Transmitted, w);
                }
            }
        }
        let color = self.ctx.fog_segment(saturate(c), it.p, secondary);
        if let (Some(t), Some(k)) = (tree, node) {
            if let Some(r) = t.get_mut(k) {
                r.color = color;
                if let Some(h) = r.hit.as_mut() {
                    h.normal = n;
                    h.reflective = kr;
                    h.transparency = tau;
                    h.ior = eta;
                    h.entering = entering;
                    h.total_internal_reflection = tir;
                }
            }
        }
        color
    }

    /// The colours of a bundle's camera rays (ray `i` of `beam` into `out[i]`), the beam
    /// prepared or not: closest hits through the beam, then every light's shadow rays of the
    /// block as one more bundle per light, then each hit's reflected and transmitted rays one
    /// by one. The same colours as [`Tracer::radiance`] gives each ray alone.
    ///
    /// With `AVX`, as for the scene's inline queries.
    #[inline(always)]
    pub(crate) fn block<const AVX: bool>(
        &self,
        beam: &Beam,
        out: &mut Vec<Vec3>,
        counts: &mut RayCounts,
        scratch: &mut BlockScratch,
    ) {
        let n = beam.rays().len();
        out.clear();
        out.resize(n, self.background);
        scratch.pending.clear();
        scratch.lights.clear();
        self.scene
            .intersect_beam_all::<AVX>(beam, 0.0, f32::INFINITY, &mut scratch.hits);
        let rays = beam.rays();
        let mut start = 0;
        // Runs of eight camera hits are shaded in lanes up to their shadow rays, where some
        // hit a surface the lanes take; the rest one by one.
        #[cfg(target_arch = "x86_64")]
        if AVX && self.lane_hits {
            while let (Some(eight), Some(hits)) = (
                rays.get(start..start + 8)
                    .and_then(|r| <&[Ray; 8]>::try_from(r).ok()),
                scratch
                    .hits
                    .get(start..start + 8)
                    .and_then(|h| <&[Option<Hit>; 8]>::try_from(h).ok()),
            ) {
                counts.primary += 8;
                if !self.camera_hits_in_lanes(
                    eight,
                    hits,
                    &mut scratch.pending,
                    &mut scratch.lights,
                ) {
                    for (ray, hit) in eight.iter().zip(hits) {
                        self.push_camera_hit(ray, *hit, &mut scratch.pending, &mut scratch.lights);
                    }
                }
                start += 8;
            }
        }
        for (i, ray) in rays.iter().enumerate().skip(start) {
            counts.primary += 1;
            let hit = scratch.hits.get(i).copied().flatten();
            self.push_camera_hit(ray, hit, &mut scratch.pending, &mut scratch.lights);
        }
        self.shadows::<AVX>(scratch, counts);
        for ((pending, o), ray) in scratch.pending.iter().zip(out.iter_mut()).zip(rays) {
            let p = match pending {
                Pending::Surface(w) => w,
                Pending::Lit {
                    p, base, lights, ..
                } => {
                    // `opaque_colour` of a primary ray: the local colour fogged at p.
                    let local = saturate(lit(*base, *lights, &scratch.lights));
                    *o = self.ctx.fog_segment(local, *p, None);
                    continue;
                }
                Pending::Miss => continue,
            };
            let mut textured_it;
            let mut it = &p.it;
            let mut local = saturate(lit(p.base, p.lights, &scratch.lights));
            let mut opaque = None;
            if self.textured {
                textured_it = p.it;
                local = self.apply_texture(&mut textured_it, ray, p.hit.t, self.cone, local);
                it = &textured_it;
                // A texture may have made the surface opaque; without one, it is not
                // (else it would be `Lit`).
                opaque = self.opaque_colour(ray, &p.hit, it, local, RayKind::Primary);
            }
            let color = opaque.unwrap_or_else(|| {
                self.surface(
                    ray,
                    &p.hit,
                    it,
                    local,
                    RayKind::Primary,
                    0,
                    Vec3::ONE,
                    counts,
                    None,
                    None,
                    self.cone,
                )
            });
            *o = color;
        }
    }

    /// Pushes the pending record of camera ray `ray` on `pending`: [`Pending::Miss`] for a
    /// miss, else its hit `hit`'s record, with its light terms pushed on `lights` with their
    /// shadow rays (traced later, bundled per light). The record is made where it is pushed:
    /// returned through a call, it was copied twice (teapot.iv +7 % instructions).
    #[inline(always)]
    fn push_camera_hit(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        pending: &mut Vec<Pending>,
        lights: &mut Vec<LightTerm>,
    ) {
        let Some(hit) = hit else {
            pending.push(Pending::Miss);
            return;
        };
        let it = self.scene.interaction_inline(ray, &hit);
        let first = lights.len() as u32;
        let surface = self.ctx.surface_of(it.instance);
        let set = surface.light_set;
        self.ctx
            .light_terms_of(&surface, &it, ray, false, |light, sample| {
                // A light behind the surface gets S = 0 and no shadow ray.
                let shadow =
                    (!lit_from_behind(&it, ray, &sample)).then(|| self.shadow_ray(&it, &sample));
                lights.push(LightTerm {
                    key: light_key(set, light),
                    color: sample.color,
                    transmittance: if shadow.is_some() { 1.0 } else { 0.0 },
                    shadow,
                });
            });
        let base = self.ctx.local_base_of(surface.material, &it);
        let terms = (first, lights.len() as u32);
        let m = surface.material;
        // `opaque_colour`'s test, and no texture to change the colour or τ.
        if m.texture.is_none() && only_local(it.color[3], m.reflective) {
            pending.push(Pending::Lit {
                p: it.p,
                n_geom: it.n_geom,
                base,
                lights: terms,
            });
        } else {
            pending.push(Pending::Surface(Waiting {
                hit,
                it,
                base,
                lights: terms,
            }));
        }
    }

    /// Traces the shadow rays gathered in `scratch.lights`, one bundle per light.
    #[inline(always)]
    fn shadows<const AVX: bool>(&self, scratch: &mut BlockScratch, counts: &mut RayCounts) {
        let BlockScratch {
            lights,
            order,
            shadow_beam,
            ..
        } = scratch;
        // Group the requests by light: sort (light, request) pairs; the request index in
        // the key keeps each group in request order.
        order.clear();
        order.extend(
            lights
                .iter()
                .enumerate()
                .filter(|(_, l)| l.shadow.is_some())
                .map(|(k, l)| (u64::from(l.key) << 32) | k as u64),
        );
        order.sort_unstable();
        let mut start = 0;
        while start < order.len() {
            let key = order[start] >> 32;
            let mut end = start + 1;
            while end < order.len() && order[end] >> 32 == key {
                end += 1;
            }
            // Through transparent surfaces each ray walks its bundle's candidates alone,
            // layer by layer, and more rays gather more of them: such bundles keep to about
            // one pixel's rays at 16 spp (glass.iv, 200², 16 spp: 2×2-pixel bundles took 32 %
            // more instructions in its shadow rays than 1-pixel ones).
            if self.transparent {
                end = end.min(start + TRANSPARENT_BUNDLE);
            }
            let group = order.get(start..end).unwrap_or_default();
            if self.single_shadows {
                // Opaque scenes with meshes: one any-hit walk a ray. A bundle of shadow rays
                // from a block's hit points spreads over the surface, so its interval bounds
                // gather many mesh leaves and every ray tests them: on chesschairs.iv
                // (`-s raytrace`, 400², one thread) the bundles cost 32 % more instructions
                // than single walks. Scenes of analytic shapes only keep the bundles (they
                // saved 1 % on spheres.iv; with transparency, 36 % on glass.iv).
                // The group's rays are neighbours toward one light: each tries the last
                // blocker first (`Scene::occluded_cached`, the walk's answer).
                let mut cache = ShadowCache::default();
                for &k in group {
                    if let Some(l) = lights.get_mut(k as u32 as usize) {
                        if let Some((ray, t_max, filter)) = l.shadow {
                            counts.shadow += 1;
                            let blocked = self
                                .scene
                                .occluded_cached::<AVX>(&ray, 0.0, t_max, filter, &mut cache);
                            l.transmittance = if blocked { 0.0 } else { 1.0 };
                        }
                    }
                }
                start = end;
                continue;
            }
            shadow_beam.clear();
            let mut far = 0.0f32;
            for &k in group {
                if let Some((ray, t_max, _)) = lights.get(k as u32 as usize).and_then(|l| l.shadow)
                {
                    shadow_beam.push(ray);
                    far = far.max(t_max);
                }
            }
            // Toward a point light no query passes t = 1: leaves beyond it are not gathered.
            shadow_beam.set_far(far);
            if group.len() >= BEAM_MIN_RAYS {
                self.scene.prepare_beam::<AVX>(shadow_beam);
            }
            if !self.transparent {
                // Opaque scenes: one any-hit query a ray decides, eight rays to a packet.
                for (c, chunk) in group.chunks(LANES).enumerate() {
                    let mut q = Query::uniform(c * LANES, chunk.len(), 0.0, 0.0);
                    for (l, &k) in chunk.iter().enumerate() {
                        if let Some((_, t_max, filter)) =
                            lights.get(k as u32 as usize).and_then(|l| l.shadow)
                        {
                            q.t_max[l] = t_max;
                            q.filter[l] = filter;
                        }
                    }
                    let mut blocked = [false; LANES];
                    self.scene
                        .occluded_packet::<AVX>(shadow_beam, &q, &mut blocked);
                    for (l, &k) in chunk.iter().enumerate() {
                        if let Some(t) = lights.get_mut(k as u32 as usize) {
                            counts.shadow += 1;
                            t.transmittance = if blocked[l] { 0.0 } else { 1.0 };
                        }
                    }
                }
                start = end;
                continue;
            }
            for (j, &k) in group.iter().enumerate() {
                let Some(l) = lights.get_mut(k as u32 as usize) else {
                    continue;
                };
                let Some((ray, t_max, filter)) = l.shadow else {
                    continue;
                };
                let beam = &*shadow_beam;
                (l.transmittance, _) = self.transmittance_with(
                    &ray,
                    t_max,
                    counts,
                    false,
                    // Inlined, so that they are compiled as this function is: a closure
                    // left out of line gets no target features, and its AVX walk then
                    // called every vector intrinsic as a function.
                    #[inline(always)]
                    |a, b| self.scene.occluded_beam::<AVX>(beam, j, a, b, filter),
                    #[inline(always)]
                    |a, b| self.scene.intersect_beam::<AVX>(beam, j, a, b, filter),
                );
            }
            start = end;
        }
    }
}

/// Traces the samples of pixel `(x, y)` as [`crate::render`] does under
/// [`crate::Shading::Raytrace`], recording every ray: the tool for seeing why a pixel has its
/// colour. Shadow rays are not entries of the tree; each hit lists its lights' transmittance.
///
/// # Errors
/// A pixel outside the image, an unusable camera or sample count, a `max_depth` above
/// [`RenderSettings::MAX_DEPTH_LIMIT`], or a thread that cannot start.
pub fn trace_pixel(
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    x: u32,
    y: u32,
) -> Result<PixelTrace, RenderError> {
    let view: RayGenerator = camera.ray_generator(settings.width, settings.height)?;
    if x >= settings.width || y >= settings.height {
        return Err(RenderError::PixelOutside {
            x,
            y,
            width: settings.width,
            height: settings.height,
        });
    }
    let sampler = Sampler::new(settings.sampler, settings.spp, settings.seed)?;
    settings.check_depth()?;
    if let Some(color) = outside_viewport(&view, settings.background, x, y) {
        // Outside a cropped viewport the frame traces no rays either.
        return Ok(PixelTrace {
            samples: Vec::new(),
            color,
            counts: RayCounts::default(),
        });
    }
    // The recursion runs on a thread with the stack the render's workers get.
    std::thread::scope(|scope| {
        std::thread::Builder::new()
            .name("ivray-trace-pixel".into())
            .stack_size(RenderSettings::RECURSION_STACK)
            .spawn_scoped(scope, || {
                trace_samples(scene, camera, settings, &view, &sampler, x, y)
            })
            .map_err(|e| RenderError::ThreadPool(e.to_string()))?
            .join()
            .map_err(|_| RenderError::ThreadPool("the ray-tree thread panicked".into()))
    })
}

/// [`trace_pixel`]'s work, on its own thread.
#[allow(clippy::too_many_arguments)]
fn trace_samples(
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    view: &RayGenerator,
    sampler: &Sampler,
    x: u32,
    y: u32,
) -> PixelTrace {
    let ctx = ShadeContext::new(
        scene.desc(),
        camera,
        view,
        (scene.bounds().min, scene.bounds().max),
        crate::shading::Shading::Raytrace,
    );
    let tracer = Tracer::new(scene, &ctx, settings);
    // Lines and labels over the pixel, as the frame draws them (the tree shows the surfaces).
    let overlay = crate::frame::overlay::FrameOverlay::new(
        &scene.desc().overlay,
        &ctx,
        view,
        settings.width,
        settings.height,
    );
    let mut offsets = Vec::new();
    sampler.pixel_samples(x, y, &mut offsets);
    let mut counts = RayCounts::default();
    let mut samples = Vec::with_capacity(offsets.len());
    let mut sum = Vec3::ZERO;
    for o in &offsets {
        let ray = view.ray(x as f32 + o.x, y as f32 + o.y);
        let mut tree = Vec::new();
        let c = tracer.radiance(
            &ray,
            Filter::ALL,
            RayKind::Primary,
            0,
            Vec3::ONE,
            &mut counts,
            Some(&mut tree),
            None,
            tracer.cone,
        );
        let (sx, sy) = (x as f32 + o.x, y as f32 + o.y);
        let c = match &overlay {
            Some(ov) if ov.covers(sx, sy) => {
                let surface = scene.intersect(&ray, 0.0, f32::INFINITY).map(|hit| {
                    let it = scene.interaction(&ray, &hit);
                    crate::frame::overlay::SurfaceAt {
                        p: it.p,
                        n: it.n_geom,
                    }
                });
                ov.composite(&ctx, sx, sy, surface, c)
            }
            _ => c,
        };
        sum += c;
        samples.push(tree);
    }
    let color = sum * (1.0 / offsets.len().max(1) as f32);
    PixelTrace {
        samples,
        color,
        counts,
    }
}
