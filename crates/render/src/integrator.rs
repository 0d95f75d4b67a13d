//! The frame loop: tiles in parallel, samples per pixel, transparency compositing, AOVs.
//!
//! Determinism: every sample position is a pure function of (seed, pixel, sample index,
//! dimension) (see [`crate::sampler`]), each pixel's samples are summed in index order, and
//! tiles are assembled in a fixed order, so a frame is bit-identical for any thread count.

use std::time::Instant;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::accel::{Beam, Filter, Scene};
use crate::camera::RayGenerator;
use crate::film::{blit, check_size, tiles, try_filled, Frame, RenderError, RenderSettings};
use crate::film::{RenderStats, Tile, TileBuffer};
use crate::overlay::{FrameOverlay, SurfaceAt};
use crate::ray::{Hit, Interaction, Ray};
use crate::raytrace::{BlockScratch, RayCounts, Tracer};
use crate::sampler::{Sampler, SamplerKind};
use crate::scene::{Camera, CropFrame};
use crate::shade::{ShadeContext, Shading};
use crate::texture::RayCone;

/// Most surfaces composited along one ray; what is still visible behind the last one is the
/// background. Sixteen covers every sample scene (two or four layers at most) with margin.
pub const MAX_LAYERS: u32 = 16;

/// Relative offset of a continued ray's t_min past the previous hit. The error of a computed
/// hit distance scales with the magnitudes involved (the distance and the origin's
/// coordinates), so the offset does too; 1e-4 is ~840 f32 ulps, far above intersection
/// error and far below anything visible.
const CONTINUE_EPS: f32 = 1e-4;

/// The t_min for the segment after a hit at `t_hit` on a ray from `origin`.
pub(crate) fn next_t_min(t_hit: f32, origin: Vec3) -> f32 {
    t_hit + CONTINUE_EPS * (t_hit.abs() + origin.abs().max_element())
}

/// Fewest rays in a block for which they are traced as a bundle ([`Scene::prepare_beam`]):
/// below it, gathering the bundle's leaves costs more than it saves (blocks hold about 16,
/// fewer at the image's edges and beside a cropped viewport).
pub(crate) const BEAM_MIN_RAYS: usize = 4;

/// The first surface a ray met, kept so AOVs can reuse a sample through the pixel centre.
#[derive(Clone, Copy)]
struct FirstHit {
    hit: Hit,
    it: Interaction,
}

/// Colour seen along `ray`, compositing transparent surfaces front to back:
/// C = (1−τ)·C_surface + τ·C_behind. Returns the colour, rays traced, and (with
/// `want_first`) the first hit.
#[inline(always)]
fn trace<const AVX: bool>(
    scene: &Scene,
    beam: &Beam,
    i: usize,
    ctx: &ShadeContext<'_>,
    background: Vec3,
    want_first: bool,
    cone: RayCone,
) -> (Vec3, u64, Option<FirstHit>) {
    let Some(ray) = beam.rays().get(i) else {
        return (background, 0, None);
    };
    let mut color = Vec3::ZERO;
    let mut throughput = 1.0f32;
    let mut t_min = 0.0f32;
    let mut first = None;
    let mut rays = 0;
    for _ in 0..MAX_LAYERS {
        rays += 1;
        let Some(hit) = scene.intersect_beam::<AVX>(beam, i, t_min, f32::INFINITY, Filter::ALL)
        else {
            return (color + throughput * background, rays, first);
        };
        let it = scene.interaction_for_shading(ray, &hit);
        // Only when asked: copying the record costs store-forwarding stalls per sample.
        if want_first && first.is_none() {
            first = Some(FirstHit { hit, it });
        }
        let surface = ctx.shade_with(&it, ray, hit.t, cone);
        color += throughput * (1.0 - surface.transparency) * surface.color;
        throughput *= surface.transparency;
        if throughput <= 0.0 || !hit.t.is_finite() {
            return (color, rays, first);
        }
        t_min = next_t_min(hit.t, ray.origin);
    }
    (color + throughput * background, rays, first)
}

/// Per-frame constants shared by all tiles.
struct FrameJob<'a> {
    scene: &'a Scene,
    ctx: &'a ShadeContext<'a>,
    /// The recursive model, when it is the one asked for.
    tracer: Option<Tracer<'a>>,
    view: RayGenerator,
    sampler: Sampler,
    settings: &'a RenderSettings,
    /// Regular with one sample: the sample ray is the centre ray, so AOVs reuse it.
    centre_is_sample: bool,
    /// The camera rays' footprint (texture filtering).
    cone: RayCone,
    /// Lines, points and labels drawn over camera samples; `None` when the scene has none.
    overlay: Option<FrameOverlay>,
}

impl FrameJob<'_> {
    fn render_tile(&self, tile: &Tile) -> TileBuffer {
        // Frames without lines, points or labels get a loop with no overlay code in it.
        let overlay = self.overlay.is_some();
        #[cfg(target_arch = "x86_64")]
        if self.scene.uses_avx() {
            // SAFETY: `uses_avx` is only true when the CPU has AVX.
            return unsafe {
                if overlay {
                    self.render_tile_avx::<true>(tile)
                } else {
                    self.render_tile_avx::<false>(tile)
                }
            };
        }
        if overlay {
            self.render_tile_with::<false, true>(tile)
        } else {
            self.render_tile_with::<false, false>(tile)
        }
    }

    /// The tile loop compiled with AVX, so that the scene query (whose node tests use
    /// 256-bit registers) inlines into it. The answers are the same: AVX brings no fused
    /// multiply-add, only wider registers and other encodings.
    ///
    /// # Safety
    /// The CPU must support AVX and [`Scene::uses_avx`] must be true.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn render_tile_avx<const OVERLAY: bool>(&self, tile: &Tile) -> TileBuffer {
        self.render_tile_with::<true, OVERLAY>(tile)
    }

    /// `OVERLAY`: the frame has an overlay ([`FrameJob::overlay`] is `Some`).
    #[inline(always)]
    fn render_tile_with<const AVX: bool, const OVERLAY: bool>(&self, tile: &Tile) -> TileBuffer {
        let n = tile.w as usize * tile.h as usize;
        let aovs = self.settings.aovs;
        // Every pixel is written once below, wherever the blocks put it; AOVs start as misses.
        let mut buf = TileBuffer {
            color: vec![[0.0; 3]; n],
            ..TileBuffer::default()
        };
        if aovs.depth {
            buf.depth = vec![f32::INFINITY; n];
        }
        if aovs.normal {
            buf.normal = vec![[0.0; 3]; n];
        }
        if aovs.id {
            buf.id = vec![-1; n];
        }
        if aovs.albedo {
            buf.albedo = vec![[0.0; 3]; n];
        }
        let spp = self.sampler.spp() as usize;
        let inv_spp = 1.0 / spp as f32;
        let side = block_side(spp);
        let mut offsets = Vec::with_capacity(spp);
        let mut beam = Beam::default();
        let mut pixels = Vec::with_capacity((side * side) as usize);
        let mut traced = Vec::new();
        let mut scratch = BlockScratch::default();
        // Raster positions of the block's samples, kept only when there is an overlay.
        let mut positions: Vec<Vec2> = Vec::new();
        for by in (tile.y0..tile.y0 + tile.h).step_by(side as usize) {
            for bx in (tile.x0..tile.x0 + tile.w).step_by(side as usize) {
                // One block of pixels, its samples traced as one bundle. Pixels outside a
                // cropped viewport get the frame (or the background) and no rays.
                pixels.clear();
                beam.clear();
                positions.clear();
                for y in by..(by + side).min(tile.y0 + tile.h) {
                    for x in bx..(bx + side).min(tile.x0 + tile.w) {
                        let idx = ((y - tile.y0) * tile.w + (x - tile.x0)) as usize;
                        if let Some(c) =
                            outside_viewport(&self.view, self.settings.background, x, y)
                        {
                            if let Some(px) = buf.color.get_mut(idx) {
                                *px = c.to_array();
                            }
                            continue;
                        }
                        pixels.push((x, y, idx, beam.rays().len()));
                        self.sampler.pixel_samples(x, y, &mut offsets);
                        for o in &offsets {
                            let (sx, sy) = (x as f32 + o.x, y as f32 + o.y);
                            beam.push(self.view.ray(sx, sy));
                            if OVERLAY {
                                positions.push(Vec2::new(sx, sy));
                            }
                        }
                    }
                }
                if beam.rays().len() >= BEAM_MIN_RAYS {
                    self.scene.prepare_beam::<AVX>(&mut beam);
                }
                if let Some(tracer) = &self.tracer {
                    tracer.block::<AVX>(&beam, &mut traced, &mut buf.counts, &mut scratch);
                }
                for &(x, y, idx, first_ray) in &pixels {
                    let mut sum = Vec3::ZERO;
                    let mut centre_hit = None;
                    for i in first_ray..first_ray + spp {
                        // Only samples an overlay primitive covers need their first hit for it.
                        let covered = match (OVERLAY, &self.overlay, positions.get(i)) {
                            (true, Some(ov), Some(s)) => ov.covers(s.x, s.y).then_some((ov, *s)),
                            _ => None,
                        };
                        if self.tracer.is_some() {
                            let c = traced.get(i).copied().unwrap_or(self.settings.background);
                            sum += match covered {
                                Some((ov, s)) => {
                                    ov.composite(self.ctx, s.x, s.y, scratch.first_surface(i), c)
                                }
                                None => c,
                            };
                            continue;
                        }
                        let (c, rays, first) = trace::<AVX>(
                            self.scene,
                            &beam,
                            i,
                            self.ctx,
                            self.settings.background,
                            (self.centre_is_sample && aovs.any()) || covered.is_some(),
                            self.cone,
                        );
                        sum += match covered {
                            Some((ov, s)) => {
                                let surface = first.map(|f| SurfaceAt {
                                    p: f.it.p,
                                    n: f.it.n_geom,
                                });
                                ov.composite(self.ctx, s.x, s.y, surface, c)
                            }
                            None => c,
                        };
                        buf.counts.primary += rays;
                        if self.centre_is_sample {
                            centre_hit = beam.rays().get(i).map(|&ray| (ray, first));
                        }
                    }
                    if let Some(c) = buf.color.get_mut(idx) {
                        *c = (sum * inv_spp).to_array();
                    }
                    if aovs.any() {
                        let (ray, first) = match centre_hit {
                            Some(found) => found,
                            None => {
                                let ray = self.view.ray(x as f32 + 0.5, y as f32 + 0.5);
                                buf.counts.primary += 1;
                                let first = self
                                    .scene
                                    .intersect_no_uv(&ray, 0.0, f32::INFINITY)
                                    .map(|hit| FirstHit {
                                        hit,
                                        it: self.scene.interaction_for_shading(&ray, &hit),
                                    });
                                (ray, first)
                            }
                        };
                        self.set_aovs(&mut buf, idx, &ray, first.as_ref());
                    }
                }
            }
        }
        buf.rays = buf.counts.total();
        buf
    }

    /// Writes pixel `idx`'s AOVs from the first hit of its centre ray (a miss leaves the
    /// values the buffers start with).
    fn set_aovs(&self, buf: &mut TileBuffer, idx: usize, ray: &Ray, first: Option<&FirstHit>) {
        let aovs = self.settings.aovs;
        let Some(f) = first else { return };
        if let (true, Some(d)) = (aovs.depth, buf.depth.get_mut(idx)) {
            // Unit directions: t is the distance from the eye (or image plane).
            *d = f.hit.t;
        }
        if let (true, Some(n)) = (aovs.normal, buf.normal.get_mut(idx)) {
            *n = self.ctx.oriented_normal(&f.it, ray).to_array();
        }
        if let (true, Some(id)) = (aovs.id, buf.id.get_mut(idx)) {
            *id = i32::try_from(f.hit.instance).unwrap_or(i32::MAX);
        }
        if let (true, Some(a)) = (aovs.albedo, buf.albedo.get_mut(idx)) {
            *a = [f.it.color[0], f.it.color[1], f.it.color[2]];
        }
    }
}

/// The colour of pixel `(x, y)` when it lies outside a cropped viewport of `view` (the frame,
/// or the background), `None` inside the view: such pixels trace no rays.
pub(crate) fn outside_viewport(
    view: &RayGenerator,
    background: Vec3,
    x: u32,
    y: u32,
) -> Option<Vec3> {
    let frame = view.frame()?;
    let viewport = view.viewport();
    if viewport.contains(x, y) {
        return None;
    }
    let grey = Vec3::splat(CropFrame::GREY);
    Some(match frame {
        CropFrame::Fill => grey,
        CropFrame::Line if viewport.on_ring(x, y) => grey,
        _ => background,
    })
}

/// The side of the square blocks of pixels whose samples are traced as one bundle: enough
/// pixels for about 16 rays (one pixel at 16 spp and more, 2×2 from 4, 4×4 below).
fn block_side(spp: usize) -> u32 {
    match spp {
        16.. => 1,
        4..=15 => 2,
        _ => 4,
    }
}

/// Renders a frame of `scene` seen through `camera`.
///
/// Tiles of 16×16 pixels are rendered in parallel on a dedicated pool of
/// `settings.threads` workers (all cores when `None`) and assembled in a fixed order; each
/// pixel is the mean of its samples (box filter). AOVs come from the single ray through the
/// pixel centre. `progress` is called from the workers with the number of pixels each
/// finished tile held; the calls add up to width·height.
///
/// # Errors
/// An empty or too large image (checked before anything is allocated), an unusable camera
/// or sample count, or a thread pool that can't start.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Frame, RenderError> {
    let start = Instant::now();
    let (width, height) = (settings.width, settings.height);
    let pixels = check_size(width, height, &settings.aovs)?;
    let view = camera.ray_generator(width, height)?;
    let sampler = Sampler::new(settings.sampler, settings.spp, settings.seed)?;
    settings.check_depth()?;
    let mut pool = rayon::ThreadPoolBuilder::new().num_threads(settings.threads.unwrap_or(0));
    if settings.shading == Shading::Raytrace {
        pool = pool.stack_size(RenderSettings::RECURSION_STACK);
    }
    let pool = pool
        .build()
        .map_err(|e| RenderError::ThreadPool(e.to_string()))?;

    let aovs = settings.aovs;
    let mut color = try_filled(pixels, [0.0f32; 3])?;
    let mut depth = aovs
        .depth
        .then(|| try_filled(pixels, f32::INFINITY))
        .transpose()?;
    let mut normal = aovs
        .normal
        .then(|| try_filled(pixels, [0.0f32; 3]))
        .transpose()?;
    let mut id = aovs.id.then(|| try_filled(pixels, -1i32)).transpose()?;
    let mut albedo = aovs
        .albedo
        .then(|| try_filled(pixels, [0.0f32; 3]))
        .transpose()?;

    let ctx = ShadeContext::new(
        scene.desc(),
        camera,
        &view,
        (scene.bounds().min, scene.bounds().max),
        settings.shading,
    );
    let recursive = settings.shading == Shading::Raytrace;
    let job = FrameJob {
        scene,
        ctx: &ctx,
        tracer: recursive.then(|| Tracer::new(scene, &ctx, settings)),
        view,
        sampler,
        settings,
        // The recursive model keeps no first hits: its AOVs trace their own centre ray.
        cone: RayCone::for_view(&view, sampler.spp()),
        centre_is_sample: !recursive
            && sampler.kind() == SamplerKind::Regular
            && sampler.spp() == 1,
        overlay: FrameOverlay::new(&scene.desc().overlay, &ctx, &view, width, height),
    };
    let tile_list = tiles(width, height);
    let buffers: Vec<TileBuffer> = pool.install(|| {
        tile_list
            .par_iter()
            .map(|tile| {
                let buf = job.render_tile(tile);
                progress(u64::from(tile.w) * u64::from(tile.h));
                buf
            })
            .collect()
    });

    let mut rays = 0;
    let mut ray_counts = RayCounts::default();
    for (tile, buf) in tile_list.iter().zip(&buffers) {
        rays += buf.rays;
        ray_counts.add(&buf.counts);
        blit(&mut color, width, tile, &buf.color);
        if let Some(d) = depth.as_mut() {
            blit(d, width, tile, &buf.depth);
        }
        if let Some(n) = normal.as_mut() {
            blit(n, width, tile, &buf.normal);
        }
        if let Some(i) = id.as_mut() {
            blit(i, width, tile, &buf.id);
        }
        if let Some(a) = albedo.as_mut() {
            blit(a, width, tile, &buf.albedo);
        }
    }

    Ok(Frame {
        width,
        height,
        color,
        color_mode: settings.color,
        depth,
        normal,
        id,
        albedo,
        stats: RenderStats {
            rays,
            ray_counts,
            render_time: start.elapsed(),
            spp: sampler.spp(),
            requested_spp: sampler.requested(),
            sampler: sampler.kind(),
            threads: pool.current_num_threads(),
            tiles: u32::try_from(tile_list.len()).unwrap_or(u32::MAX),
            color_mode: settings.color,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{quantize, Aovs, ColorMode};
    use crate::scene::{
        Instance, Light, LightKind, LightSetId, Material, MaterialId, Mesh, MeshId, Projection,
        SceneDesc, Shape, Sidedness, ViewportMapping,
    };
    use crate::shade::Shading;
    use glam::{Affine3A, Quat};
    use std::sync::atomic::{AtomicU64, Ordering};

    fn sphere(centre: Vec3, radius: f32, material: u32) -> Instance {
        Instance {
            shape: Shape::Sphere { radius },
            world_from_object: Affine3A::from_translation(centre),
            material: MaterialId(material),
            lights: LightSetId(0),
            sidedness: Sidedness::AsIs,
        }
    }

    fn build(desc: SceneDesc) -> Scene {
        Scene::build(desc).expect("test scene builds")
    }

    fn camera_at_z(z: f32, projection: Projection) -> Camera {
        Camera {
            position: Vec3::new(0.0, 0.0, z),
            orientation: Quat::IDENTITY,
            projection,
            ..Camera::inventor_default()
        }
    }

    fn settings(width: u32, height: u32, shading: Shading) -> RenderSettings {
        RenderSettings {
            width,
            height,
            shading,
            ..RenderSettings::default()
        }
    }

    const NARROW: Projection = Projection::Perspective { height_angle: 0.3 };
    const WIDE: Projection = Projection::Perspective { height_angle: 2.0 };

    fn down_z() -> Light {
        Light {
            kind: LightKind::Directional {
                direction: Vec3::NEG_Z,
            },
            color: Vec3::ONE,
        }
    }

    fn lit_unit_sphere_desc() -> SceneDesc {
        SceneDesc {
            materials: vec![Material::default()],
            light_sets: vec![vec![down_z()]],
            instances: vec![sphere(Vec3::ZERO, 1.0, 0)],
            ..SceneDesc::default()
        }
    }

    fn no_progress(_: u64) {}

    fn rgb8(f: &Frame, x: u32, y: u32) -> [u8; 3] {
        f.pixel(x, y).expect("pixel in the image").map(quantize)
    }

    fn close(c: [f32; 3], want: Vec3) -> bool {
        (Vec3::from(c) - want).abs().max_element() < 1e-6
    }

    #[test]
    fn phong_sphere_centre_pixel_and_background() {
        // Centre pixel (1,1) of 3×3 looks straight down −z at N = +z: Kd 0.8, directional 1
        // at normal incidence, ambient 0.2·0.2 → 0.84 → 214. heightAngle 0.3: half extent
        // tan 0.15 = 0.1511, so the corner pixel centre is at (−0.1007, 0.1007) on the image
        // plane, 0.1415 rad off axis: it passes the origin at 5·sin 0.1415 = 0.705 < 1 and
        // hits the sphere obliquely (N·L < 1, darker).
        let scene = build(lit_unit_sphere_desc());
        let s = RenderSettings {
            background: Vec3::Z,
            ..settings(3, 3, Shading::Phong)
        };
        let f = render(&scene, &camera_at_z(5.0, NARROW), &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 1, 1), [214; 3]);
        let corner = f.pixel(0, 0).unwrap();
        assert!(corner[0] > 0.04 && corner[0] < 0.84, "{corner:?}");
        // heightAngle 2 rad: the corner ray is 1.1 rad off axis and misses → background.
        let f = render(&scene, &camera_at_z(5.0, WIDE), &s, &no_progress).unwrap();
        assert_eq!(f.pixel(0, 0), Some([0.0, 0.0, 1.0]));
        assert_eq!(f.stats.rays, 9);
        assert_eq!((f.stats.spp, f.stats.tiles), (1, 1));
    }

    #[test]
    fn each_light_type_on_a_sphere() {
        // Hit at (0,0,1), N = +z, Kd 0.8, Ka 0.2 · A 0.2 = 0.04.
        // Point light at (0,0,3): d = 2, attenuation (q,l,c) = (0, 0.5, 0) → 1/(0.5·2) = 1:
        //   0.8 + 0.04 = 0.84 → 214. With (0.25, 0, 0): 1/(0.25·4) = 1 too; with (0, 0, 4):
        //   0.8/4 + 0.04 = 0.24 → 61.
        // Spot at (0,0,3) along −z, cut-off 0.1: the centre is on the axis → 0.84 → 214; a
        //   pixel 0.14 rad off the eye's axis is ~0.35 rad off the spot's → dark (0.04 → 10).
        let cam = camera_at_z(5.0, NARROW);
        let point = |attenuation: Vec3| {
            let mut desc = lit_unit_sphere_desc();
            desc.light_sets[0] = vec![Light {
                kind: LightKind::Point {
                    position: Vec3::new(0.0, 0.0, 3.0),
                },
                color: Vec3::ONE,
            }];
            desc.environment.attenuation = attenuation;
            build(desc)
        };
        let s = settings(3, 3, Shading::Phong);
        let f = render(&point(Vec3::new(0.0, 0.5, 0.0)), &cam, &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 1, 1), [214; 3]);
        let f = render(&point(Vec3::new(0.25, 0.0, 0.0)), &cam, &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 1, 1), [214; 3]);
        let f = render(&point(Vec3::new(0.0, 0.0, 4.0)), &cam, &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 1, 1), [61; 3]);

        let mut desc = lit_unit_sphere_desc();
        desc.light_sets[0] = vec![Light {
            kind: LightKind::Spot {
                position: Vec3::new(0.0, 0.0, 3.0),
                direction: Vec3::NEG_Z,
                exponent: 0.01,
                cut_off: 0.1,
            },
            color: Vec3::ONE,
        }];
        let f = render(&build(desc), &cam, &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 1, 1), [214; 3]);
        assert_eq!(rgb8(&f, 0, 0), [10; 3]);
    }

    #[test]
    fn box_filter_averages_the_samples() {
        // Ortho, height 2, 1×1: regular spp 4 samples the image plane at (±0.5, ±0.5). A
        // sphere r 0.25 at (0.5, 0.5) catches only the top-right sample: flat white over a
        // black background → 1/4.
        let scene = build(SceneDesc {
            materials: vec![Material {
                diffuse: Vec3::ONE,
                ..Material::default()
            }],
            instances: vec![sphere(Vec3::new(0.5, 0.5, 0.0), 0.25, 0)],
            light_sets: vec![vec![]],
            ..SceneDesc::default()
        });
        let cam = camera_at_z(5.0, Projection::Orthographic { height: 2.0 });
        let s = RenderSettings {
            spp: 4,
            ..settings(1, 1, Shading::Flat)
        };
        let f = render(&scene, &cam, &s, &no_progress).unwrap();
        assert_eq!(f.pixel(0, 0), Some([0.25; 3]));
    }

    #[test]
    fn transparency_composites_front_to_back() {
        // Flat view through a blue sphere (τ 0.5) onto an opaque red one behind:
        // front wall 0.5·blue, back wall 0.5·0.5·blue, red 0.25 → (0.25, 0, 0.75).
        let blue = Material {
            diffuse: Vec3::Z,
            transparency: 0.5,
            ..Material::default()
        };
        let red = Material {
            diffuse: Vec3::X,
            ..Material::default()
        };
        let mut desc = SceneDesc {
            materials: vec![blue, red],
            light_sets: vec![vec![]],
            instances: vec![
                sphere(Vec3::ZERO, 1.0, 0),
                sphere(Vec3::new(0.0, 0.0, -10.0), 3.0, 1),
            ],
            ..SceneDesc::default()
        };
        let cam = camera_at_z(5.0, NARROW);
        let s = RenderSettings {
            background: Vec3::Y,
            ..settings(1, 1, Shading::Flat)
        };
        let f = render(&build(desc.clone()), &cam, &s, &no_progress).unwrap();
        let c = f.pixel(0, 0).unwrap();
        assert!(close(c, Vec3::new(0.25, 0.0, 0.75)), "{c:?}");
        assert_eq!(f.stats.rays, 3);
        // Without the red sphere the green background shows through: (0, 0.25, 0.75).
        desc.instances.pop();
        let f = render(&build(desc), &cam, &s, &no_progress).unwrap();
        let c = f.pixel(0, 0).unwrap();
        assert!(close(c, Vec3::new(0.0, 0.25, 0.75)), "{c:?}");
    }

    #[test]
    fn transparency_layers_are_bounded() {
        // 20 concentric clear spheres (τ 1, 40 walls): the ray stops after MAX_LAYERS
        // segments and shows the background.
        let scene = build(SceneDesc {
            materials: vec![Material {
                transparency: 1.0,
                ..Material::default()
            }],
            light_sets: vec![vec![]],
            instances: (1..=20)
                .map(|i| sphere(Vec3::ZERO, i as f32 * 0.1, 0))
                .collect(),
            ..SceneDesc::default()
        });
        let s = RenderSettings {
            background: Vec3::splat(0.5),
            ..settings(1, 1, Shading::Phong)
        };
        let f = render(&scene, &camera_at_z(5.0, NARROW), &s, &no_progress).unwrap();
        assert_eq!(f.stats.rays, u64::from(MAX_LAYERS));
        assert_eq!(f.pixel(0, 0), Some([0.5; 3]));
    }

    #[test]
    fn continued_rays_do_not_rehit_the_same_surface() {
        // A clear sphere far from the origin (large coordinates): each wall must be seen
        // once, so exactly 3 segments (front wall, back wall, miss).
        let scene = build(SceneDesc {
            materials: vec![Material {
                transparency: 1.0,
                ..Material::default()
            }],
            light_sets: vec![vec![]],
            instances: vec![sphere(Vec3::new(0.0, 0.0, -5.0e4), 100.0, 0)],
            ..SceneDesc::default()
        });
        let cam = camera_at_z(1.0e3, NARROW);
        let f = render(&scene, &cam, &settings(1, 1, Shading::Flat), &no_progress).unwrap();
        assert_eq!(f.stats.rays, 3);
    }

    #[test]
    fn two_sided_lights_the_inside_of_a_sphere() {
        // Camera at the centre of a r 10 sphere looking down −z with the headlight: the far
        // wall at (0,0,−10) has outward normal −z, facing away. TwoSided flips it to +z:
        // 0.8 + 0.04 = 0.84 → 214. AsIs leaves it dark: ambient 0.04 → 10.
        let mut desc = SceneDesc {
            materials: vec![Material::default()],
            light_sets: vec![vec![]],
            instances: vec![Instance {
                sidedness: Sidedness::TwoSided,
                ..sphere(Vec3::ZERO, 10.0, 0)
            }],
            headlight: Some(down_z()),
            ..SceneDesc::default()
        };
        let cam = camera_at_z(0.0, NARROW);
        let s = RenderSettings {
            aovs: Aovs {
                normal: true,
                ..Aovs::default()
            },
            ..settings(1, 1, Shading::Phong)
        };
        let f = render(&build(desc.clone()), &cam, &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 0, 0), [214; 3]);
        assert!(close(f.normal.as_ref().unwrap()[0], Vec3::Z));
        desc.instances[0].sidedness = Sidedness::AsIs;
        let f = render(&build(desc), &cam, &s, &no_progress).unwrap();
        assert_eq!(rgb8(&f, 0, 0), [10; 3]);
        assert!(close(f.normal.as_ref().unwrap()[0], Vec3::NEG_Z));
    }

    #[test]
    fn back_faces_of_a_mesh_by_sidedness() {
        // A quad in z = 0 wound so its front (CCW) normal is −z, seen from z = 5: a back face.
        // Headlight along −z (L = +z). CullBack: not hit → background 0.5 → 128.
        // TwoSided: normal flipped to +z → 0.8 + 0.04 = 0.84 → 214. AsIs: N·L = −1 → 0.04 → 10.
        let quad = Mesh {
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Mesh::default()
        };
        let desc = |sidedness| SceneDesc {
            meshes: vec![quad.clone()],
            materials: vec![Material::default()],
            light_sets: vec![vec![]],
            instances: vec![Instance {
                shape: Shape::Mesh(MeshId(0)),
                world_from_object: Affine3A::IDENTITY,
                material: MaterialId(0),
                lights: LightSetId(0),
                sidedness,
            }],
            headlight: Some(down_z()),
            ..SceneDesc::default()
        };
        let s = RenderSettings {
            background: Vec3::splat(0.5),
            ..settings(1, 1, Shading::Phong)
        };
        let cam = camera_at_z(5.0, NARROW);
        for (sidedness, want) in [
            (Sidedness::CullBack, 128),
            (Sidedness::TwoSided, 214),
            (Sidedness::AsIs, 10),
        ] {
            let f = render(&build(desc(sidedness)), &cam, &s, &no_progress).unwrap();
            assert_eq!(rgb8(&f, 0, 0), [want; 3], "{sidedness:?}");
        }
    }

    #[test]
    fn shading_models_through_render() {
        // Centre pixel on the unit sphere from z = 5 (hit (0,0,1), N = +z, t = 4).
        // Ambient: Ka 0.2 · 0.2 = 0.04 → 10. Flat: Kd 0.8 → 204. Normal: (0.5, 0.5, 1) →
        // (128, 128, 255). Depth: the sphere's box ±1 has bounding radius √3, so grey =
        // 1 − (4 − (5 − √3)) / (2√3) = 1 − (√3 − 1)/(2√3) = 0.788675 → 201.
        let scene = build(lit_unit_sphere_desc());
        let cam = camera_at_z(5.0, NARROW);
        for (shading, want) in [
            (Shading::Ambient, [10, 10, 10]),
            (Shading::Flat, [204, 204, 204]),
            (Shading::Normal, [128, 128, 255]),
            (Shading::Depth, [201, 201, 201]),
        ] {
            let f = render(&scene, &cam, &settings(3, 3, shading), &no_progress).unwrap();
            assert_eq!(rgb8(&f, 1, 1), want, "{shading:?}");
        }
    }

    #[test]
    fn aovs_from_the_centre_ray() {
        // 3×3 perspective: centre depth 5 − 1 = 4, normal +z, id 0, albedo 0.8; a wide view
        // makes the corners miss: depth +∞, id −1.
        let scene = build(lit_unit_sphere_desc());
        let all = Aovs {
            depth: true,
            normal: true,
            id: true,
            albedo: true,
        };
        for (spp, sampler) in [(1, SamplerKind::Regular), (4, SamplerKind::Jittered)] {
            let s = RenderSettings {
                aovs: all,
                spp,
                sampler,
                ..settings(3, 3, Shading::Phong)
            };
            let f = render(&scene, &camera_at_z(5.0, WIDE), &s, &no_progress).unwrap();
            let depth = f.depth.as_ref().unwrap();
            assert!((depth[4] - 4.0).abs() < 1e-5);
            assert_eq!(depth[0], f32::INFINITY);
            assert!(close(f.normal.as_ref().unwrap()[4], Vec3::Z));
            assert_eq!(f.id.as_ref().unwrap()[4], 0);
            assert_eq!(f.id.as_ref().unwrap()[0], -1);
            assert!(close(f.albedo.as_ref().unwrap()[4], Vec3::splat(0.8)));
            assert_eq!(f.albedo.as_ref().unwrap()[8], [0.0; 3]);
            // Regular spp 1 reuses the sample ray; otherwise one extra ray per pixel.
            let extra = if spp == 1 { 0 } else { 9 };
            assert_eq!(f.stats.rays, 9 * u64::from(spp) + extra);
        }
        // Orthographic depth is measured from the image plane. 3×1 image, LEAVE_ALONE with
        // aspect 1/3 and height 3.6: half_h = 1.8, half_w = 0.6. Pixel 1 (centre 1.5) is on
        // the axis: depth 5 − 1 = 4. Pixel 2 (centre 2.5): x = (2·2.5/3 − 1)·0.6 = 0.4, the
        // sphere's surface at z = √(1 − 0.16) = √0.84 → depth 5 − √0.84 = 4.083485.
        let s = RenderSettings {
            aovs: all,
            ..settings(3, 1, Shading::Phong)
        };
        let cam = Camera {
            mapping: ViewportMapping::LeaveAlone,
            aspect_ratio: 1.0 / 3.0,
            ..camera_at_z(5.0, Projection::Orthographic { height: 3.6 })
        };
        let f = render(&scene, &cam, &s, &no_progress).unwrap();
        let depth = f.depth.as_ref().unwrap();
        assert!((depth[1] - 4.0).abs() < 1e-5, "{depth:?}");
        assert!(
            (depth[2] - (5.0 - 0.84f32.sqrt())).abs() < 1e-4,
            "{depth:?}"
        );
    }

    #[test]
    fn threads_1_and_4_give_bit_identical_frames() {
        // Several tiles (37×23 → 3×2 tiles), jittered 4 spp, AOVs, a transparent sphere.
        let mut desc = lit_unit_sphere_desc();
        desc.materials.push(Material {
            diffuse: Vec3::new(0.2, 0.7, 0.3),
            transparency: 0.4,
            specular: Vec3::splat(0.5),
            ..Material::default()
        });
        desc.instances
            .push(sphere(Vec3::new(0.6, 0.3, 1.0), 0.5, 1));
        let scene = build(desc);
        let cam = camera_at_z(6.0, Projection::Perspective { height_angle: 0.6 });
        let frame = |threads| {
            let s = RenderSettings {
                spp: 4,
                sampler: SamplerKind::Jittered,
                seed: 99,
                threads: Some(threads),
                aovs: Aovs {
                    depth: true,
                    normal: true,
                    id: true,
                    albedo: true,
                },
                ..settings(37, 23, Shading::Phong)
            };
            render(&scene, &cam, &s, &no_progress).unwrap()
        };
        let (a, b) = (frame(1), frame(4));
        assert_eq!(a.stats.threads, 1);
        assert_eq!(b.stats.threads, 4);
        let bits = |f: &Frame| {
            f.color
                .iter()
                .flatten()
                .map(|c| c.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.depth, b.depth);
        assert_eq!(a.normal, b.normal);
        assert_eq!(a.id, b.id);
        assert_eq!(a.albedo, b.albedo);
        assert_eq!(a.stats.rays, b.stats.rays);
        // Not a constant image: both spheres and the background appear.
        let ids = a.id.as_ref().unwrap();
        assert!(ids.contains(&-1) && ids.contains(&0) && ids.contains(&1));
    }

    #[test]
    fn progress_counts_every_pixel_and_errors_come_first() {
        let scene = build(lit_unit_sphere_desc());
        let cam = camera_at_z(5.0, NARROW);
        let done = AtomicU64::new(0);
        let count = |n: u64| {
            done.fetch_add(n, Ordering::Relaxed);
        };
        let f = render(&scene, &cam, &settings(40, 17, Shading::Normal), &count).unwrap();
        assert_eq!(done.load(Ordering::Relaxed), 40 * 17);
        assert_eq!(f.stats.tiles, 6);
        let huge = settings(100_000, 100_000, Shading::Phong);
        assert!(matches!(
            render(&scene, &cam, &huge, &no_progress),
            Err(RenderError::ImageTooLarge { .. })
        ));
        let bad_cam = Camera {
            orientation: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            ..cam
        };
        assert!(matches!(
            render(
                &scene,
                &bad_cam,
                &settings(4, 4, Shading::Phong),
                &no_progress
            ),
            Err(RenderError::Camera(_))
        ));
        let zero_spp = RenderSettings {
            spp: 0,
            ..settings(4, 4, Shading::Phong)
        };
        assert!(matches!(
            render(&scene, &cam, &zero_spp, &no_progress),
            Err(RenderError::Sampler(_))
        ));
        // The colour mode is a tag for the writers; the values are the same.
        let lin = RenderSettings {
            color: ColorMode::Linear,
            ..settings(3, 3, Shading::Phong)
        };
        let f2 = render(&scene, &cam, &lin, &no_progress).unwrap();
        assert_eq!(f2.color_mode, ColorMode::Linear);
        let f1 = render(&scene, &cam, &settings(3, 3, Shading::Phong), &no_progress).unwrap();
        assert_eq!(f1.color, f2.color);
    }
}
