//! The frame loop: tiles in parallel, samples per pixel, transparency compositing, AOVs.
//!
//! Determinism: every sample position is a pure function of (seed, pixel, sample index,
//! dimension) (see [`crate::frame::sampler`]), each pixel's samples are summed in index order, and
//! tiles are assembled in a fixed order, so a frame is bit-identical for any thread count.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::accel::{Beam, Filter, Scene};
use crate::frame::camera::RayGenerator;
use crate::frame::film::{blit, check_size, tiles, try_filled, Frame, RenderError, RenderSettings};
use crate::frame::film::{RenderStats, Tile, TileBuffer, TILE};
use crate::frame::overlay::{FrameOverlay, SurfaceAt};
use crate::frame::raytrace::{BlockScratch, RayCounts, Tracer};
use crate::frame::sampler::{Sampler, SamplerKind};
use crate::ray::{Hit, Interaction, Ray};
use crate::scene::{Camera, CropFrame};
use crate::shading::texture::RayCone;
use crate::shading::{ShadeContext, Shading};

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
        let side = block_side(spp, self.tracer.is_some());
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
                        self.view
                            .pixel_rays::<AVX>(x, y, &offsets, beam.rays_to_add());
                        if OVERLAY {
                            for o in &offsets {
                                positions.push(Vec2::new(x as f32 + o.x, y as f32 + o.y));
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
/// pixels for about 16 rays (one pixel at 16 spp and more, 2×2 from 4, 4×4 below), and
/// under the recursive model (`traced`) 2×2 pixels from 16 spp to 63 (64–252 rays).
///
/// Why the recursive model differs: its camera rays walk a bundle's candidates eight to a
/// packet and its shadow rays are bundled per block, so a block of 64 rays pays one gather
/// where four of 16 paid four: on spheres.iv at 16 spp (200², one thread) the gathers fell
/// from 116 to 49 M instructions, the packets rose from 179 to 187 M, and the frame took
/// 0.88× the time (1024², two threads, paired median of five rounds). The viewer's model
/// walks each camera ray alone through its bundle's candidates, which more rays make longer:
/// 2×2 blocks cost teapot, chesschairs and kittyHawk 4–6 % more instructions there.
fn block_side(spp: usize, traced: bool) -> u32 {
    match spp {
        64.. => 1,
        16.. if traced => 2,
        16.. => 1,
        4..=15 => 2,
        _ => 4,
    }
}

/// A rectangle of pixels of the full image: columns `x0..x1`, rows `y0..y1` (half-open, so
/// `Window::full(w, h)` is `0, 0, w, h`), row 0 at the top.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Window {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Window {
    /// The whole `width × height` image.
    pub fn full(width: u32, height: u32) -> Window {
        Window {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// Columns in the window (0 when it is empty or inverted).
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Rows in the window (0 when it is empty or inverted).
    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Pixels in the window.
    pub fn pixels(&self) -> u64 {
        u64::from(self.width()) * u64::from(self.height())
    }

    /// Whether the window holds pixels and lies inside a `width × height` image.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.x0 < self.x1 && self.y0 < self.y1 && self.x1 <= width && self.y1 <= height
    }

    /// Shard `index` of `count` of a `width × height` image: the image's rows of 16-pixel
    /// tiles split into `count` runs as even as whole tile rows allow (earlier shards get the
    /// shorter runs), each the full width. Whole tile rows keep every shard's tiles the
    /// tiles of the full render, and `count` shards of rows need no seams across columns.
    /// `None` when `index ≥ count`, `count` is 0, or there are fewer tile rows than shards.
    pub fn shard(index: u32, count: u32, width: u32, height: u32) -> Option<Window> {
        let rows = height.div_ceil(TILE);
        if index >= count || count > rows || width == 0 {
            return None;
        }
        // u64: rows · count can pass u32 for huge counts.
        let edge = |i: u32| (u64::from(i) * u64::from(rows) / u64::from(count)) as u32;
        let (r0, r1) = (edge(index), edge(index + 1));
        Some(Window {
            x0: 0,
            y0: r0 * TILE,
            x1: width,
            y1: (r1 * TILE).min(height),
        })
    }

    /// Rows of 16-pixel tiles in an image `height` pixels tall: the most shards
    /// [`Window::shard`] splits it into.
    pub fn tile_rows(height: u32) -> u32 {
        height.div_ceil(TILE)
    }

    /// The part of `tile` inside the window, as an empty window when they do not meet.
    fn clip(&self, tile: &Tile) -> Window {
        Window {
            x0: self.x0.max(tile.x0),
            y0: self.y0.max(tile.y0),
            x1: self.x1.min(tile.x0 + tile.w),
            y1: self.y1.min(tile.y0 + tile.h),
        }
    }
}

/// What [`render_region`] renders and how it reports: the window, a flag that stops it, and
/// progress.
pub struct RenderControl<'a> {
    /// The part of the image to render; `None` renders all of it.
    pub window: Option<Window>,
    /// Set (from any thread, e.g. a signal handler) to stop: tiles already started finish,
    /// no new tile starts, and the frame comes back with what was finished.
    pub cancel: &'a AtomicBool,
    /// Called from the workers with the number of window pixels each finished tile held;
    /// the calls add up to the window's pixels when nothing is cancelled.
    pub progress: &'a (dyn Fn(u64) + Sync),
}

/// What [`render_region`] produced: the window's pixels as a [`Frame`] of the window's size,
/// where it lies in the full image, and whether every tile was rendered.
#[derive(Clone, Debug)]
pub struct RegionFrame {
    /// The window's pixels, `frame.width × frame.height` = the window's size, row-major from
    /// the window's top row. Pixels of tiles a cancel left unrendered keep the values the
    /// buffers start with: colour, normal and albedo 0, depth +∞, id −1 (a miss).
    pub frame: Frame,
    /// Where the frame lies in the full image.
    pub window: Window,
    /// The full image's size, as in the settings.
    pub full_width: u32,
    pub full_height: u32,
    /// Tiles rendered, of those that meet the window.
    pub tiles_done: u32,
    pub tiles_total: u32,
}

impl RegionFrame {
    /// Whether every tile of the window was rendered (no cancel, or one after the last tile).
    pub fn is_complete(&self) -> bool {
        self.tiles_done == self.tiles_total
    }
}

/// Renders a frame of `scene` seen through `camera`.
///
/// Tiles of 16×16 pixels are rendered in parallel on a dedicated pool of
/// `settings.threads` workers (all cores when `None`) and assembled in a fixed order; each
/// pixel is the mean of its samples (box filter). AOVs come from the single ray through the
/// pixel centre. `progress` is called from the workers with the number of pixels each
/// finished tile held; the calls add up to width·height. The whole image through
/// [`render_region`].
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
    let never = AtomicBool::new(false);
    let control = RenderControl {
        window: None,
        cancel: &never,
        progress,
    };
    render_region(scene, camera, settings, &control).map(|r| r.frame)
}

/// Renders the part `control.window` of the `settings.width × settings.height` frame of
/// `scene` seen through `camera`, stopping early when `control.cancel` is set.
///
/// Every pixel comes out bit-identical to the same pixel of the full render: the camera,
/// overlay and samplers are set up for the full image, sample seeds follow the pixel, and
/// each tile that meets the window is the full render's tile, traced whole (its blocks, and
/// so the bundles rays are traced in, are the same) and then cut to the window. A window
/// on whole tile rows ([`Window::shard`]) traces nothing outside itself; another crop
/// traces at most the rest of the tiles along its border.
///
/// # Errors
/// As [`render`], and [`RenderError::WindowOutside`] for an empty window or one that
/// reaches past the image.
pub fn render_region(
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    control: &RenderControl<'_>,
) -> Result<RegionFrame, RenderError> {
    let start = Instant::now();
    let (width, height) = (settings.width, settings.height);
    check_size(width, height, &settings.aovs)?;
    let window = control.window.unwrap_or(Window::full(width, height));
    if !window.fits(width, height) {
        return Err(RenderError::WindowOutside {
            window,
            width,
            height,
        });
    }
    // The window fits a checked image, so its pixel count fits the buffers too.
    let pixels = window.pixels() as usize;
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
        // The overlay is binned over the full image, as the full render bins it.
        overlay: FrameOverlay::new(&scene.desc().overlay, &ctx, &view, width, height),
    };
    // The full render's tiles, those that meet the window, in the full render's order.
    let tile_list: Vec<Tile> = tiles(width, height)
        .into_iter()
        .filter(|t| window.clip(t).pixels() > 0)
        .collect();
    let cancel = control.cancel;
    let buffers: Vec<Option<TileBuffer>> = pool.install(|| {
        tile_list
            .par_iter()
            .map(|tile| {
                // Relaxed: the flag only asks to stop soon; nothing is published through it.
                if cancel.load(Ordering::Relaxed) {
                    return None;
                }
                let buf = job.render_tile(tile);
                (control.progress)(window.clip(tile).pixels());
                Some(buf)
            })
            .collect()
    });

    let mut rays = 0;
    let mut ray_counts = RayCounts::default();
    let mut tiles_done = 0u32;
    for (tile, buf) in tile_list.iter().zip(&buffers) {
        let Some(buf) = buf else { continue };
        tiles_done += 1;
        rays += buf.rays;
        ray_counts.add(&buf.counts);
        blit_window(&mut color, &window, tile, &buf.color);
        if let Some(d) = depth.as_mut() {
            blit_window(d, &window, tile, &buf.depth);
        }
        if let Some(n) = normal.as_mut() {
            blit_window(n, &window, tile, &buf.normal);
        }
        if let Some(i) = id.as_mut() {
            blit_window(i, &window, tile, &buf.id);
        }
        if let Some(a) = albedo.as_mut() {
            blit_window(a, &window, tile, &buf.albedo);
        }
    }
    let tiles_total = u32::try_from(tile_list.len()).unwrap_or(u32::MAX);

    let frame = Frame {
        width: window.width(),
        height: window.height(),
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
            tiles: tiles_total,
            color_mode: settings.color,
        },
    };
    Ok(RegionFrame {
        frame,
        window,
        full_width: width,
        full_height: height,
        tiles_done,
        tiles_total,
    })
}

/// Copies the part of a tile's buffer (row-major within `tile`) inside `window` into a
/// window-sized buffer (row-major within the window); `get` bounds every range.
fn blit_window<T: Copy>(dst: &mut [T], window: &Window, tile: &Tile, src: &[T]) {
    let part = window.clip(tile);
    if src.is_empty() || part.pixels() == 0 {
        return;
    }
    if part.width() == tile.w && part.height() == tile.h {
        // The whole tile: its rows, moved to the window's origin.
        let moved = Tile {
            x0: tile.x0 - window.x0,
            y0: tile.y0 - window.y0,
            w: tile.w,
            h: tile.h,
        };
        blit(dst, window.width(), &moved, src);
        return;
    }
    let (tw, ww) = (tile.w as usize, window.width() as usize);
    let n = part.width() as usize;
    for y in part.y0..part.y1 {
        let s = (y - tile.y0) as usize * tw + (part.x0 - tile.x0) as usize;
        let d = (y - window.y0) as usize * ww + (part.x0 - window.x0) as usize;
        if let (Some(from), Some(to)) = (src.get(s..s + n), dst.get_mut(d..d + n)) {
            to.copy_from_slice(from);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::film::{quantize, Aovs, ColorMode};
    use crate::scene::{
        Instance, Light, LightKind, LightSetId, Material, MaterialId, Mesh, MeshId, Projection,
        SceneDesc, Shape, Sidedness, ViewportMapping,
    };
    use crate::shading::Shading;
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

    /// The pixels of `full` (a whole-image frame) inside `w`, row-major.
    fn cut<T: Copy>(full: &[T], width: u32, w: &Window) -> Vec<T> {
        let mut out = Vec::new();
        for y in w.y0..w.y1 {
            for x in w.x0..w.x1 {
                out.push(full[(y * width + x) as usize]);
            }
        }
        out
    }

    #[test]
    fn a_region_is_the_full_render_cut_to_it_bit_for_bit() {
        // 37×41 (edge tiles clipped both ways), jittered and random 4 spp with AOVs: every
        // window's pixels equal the full render's, whatever the window.
        let scene = build(lit_unit_sphere_desc());
        let cam = camera_at_z(4.0, Projection::Perspective { height_angle: 0.6 });
        for sampler in [
            SamplerKind::Regular,
            SamplerKind::Jittered,
            SamplerKind::Random,
        ] {
            let s = RenderSettings {
                spp: 4,
                sampler,
                seed: 7,
                aovs: Aovs {
                    depth: true,
                    normal: true,
                    id: true,
                    albedo: true,
                },
                ..settings(37, 41, Shading::Phong)
            };
            let full = render(&scene, &cam, &s, &no_progress).unwrap();
            let never = AtomicBool::new(false);
            let windows = [
                Window::full(37, 41),
                Window {
                    x0: 5,
                    y0: 3,
                    x1: 30,
                    y1: 40,
                },
                Window {
                    x0: 16,
                    y0: 16,
                    x1: 32,
                    y1: 32,
                },
                Window {
                    x0: 36,
                    y0: 40,
                    x1: 37,
                    y1: 41,
                },
                Window::shard(1, 3, 37, 41).unwrap(),
            ];
            for w in windows {
                let done = AtomicU64::new(0);
                let progress = |n| {
                    done.fetch_add(n, Ordering::Relaxed);
                };
                let control = RenderControl {
                    window: Some(w),
                    cancel: &never,
                    progress: &progress,
                };
                let r = render_region(&scene, &cam, &s, &control).unwrap();
                assert!(r.is_complete(), "{w:?}");
                assert_eq!((r.frame.width, r.frame.height), (w.width(), w.height()));
                assert_eq!(done.load(Ordering::Relaxed), w.pixels(), "{w:?}");
                let bits =
                    |v: &[[f32; 3]]| v.iter().flatten().map(|c| c.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&r.frame.color),
                    bits(&cut(&full.color, 37, &w)),
                    "{sampler:?} {w:?}"
                );
                let depth = |v: &[f32]| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    depth(r.frame.depth.as_ref().unwrap()),
                    depth(&cut(full.depth.as_ref().unwrap(), 37, &w))
                );
                assert_eq!(
                    bits(r.frame.normal.as_ref().unwrap()),
                    bits(&cut(full.normal.as_ref().unwrap(), 37, &w))
                );
                assert_eq!(
                    r.frame.id.as_ref().unwrap(),
                    &cut(full.id.as_ref().unwrap(), 37, &w)
                );
                assert_eq!(
                    bits(r.frame.albedo.as_ref().unwrap()),
                    bits(&cut(full.albedo.as_ref().unwrap(), 37, &w))
                );
            }
        }
    }

    #[test]
    fn shards_split_on_whole_tile_rows_and_cover_the_image_once() {
        for (w, h, n) in [
            (37, 41, 3),
            (512, 512, 4),
            (64, 17, 2),
            (10, 100, 7),
            (5, 16, 1),
        ] {
            let mut seen = vec![0u8; (w * h) as usize];
            for i in 0..n {
                let s = Window::shard(i, n, w, h).unwrap();
                assert!(s.fits(w, h), "{s:?}");
                assert!(s.y0.is_multiple_of(TILE));
                assert!(s.y1.is_multiple_of(TILE) || s.y1 == h);
                for y in s.y0..s.y1 {
                    for x in s.x0..s.x1 {
                        seen[(y * w + x) as usize] += 1;
                    }
                }
            }
            assert!(seen.iter().all(|&c| c == 1), "{w}×{h} in {n}");
        }
        assert_eq!(Window::shard(4, 4, 64, 64), None);
        assert_eq!(Window::shard(0, 0, 64, 64), None);
        // 17 rows are two tile rows: three shards cannot each get one.
        assert_eq!(Window::shard(0, 3, 64, 17), None);
        assert_eq!(Window::tile_rows(17), 2);
    }

    #[test]
    fn a_window_outside_the_image_is_an_error() {
        let scene = build(lit_unit_sphere_desc());
        let cam = camera_at_z(4.0, NARROW);
        let never = AtomicBool::new(false);
        for w in [
            Window {
                x0: 0,
                y0: 0,
                x1: 9,
                y1: 4,
            },
            Window {
                x0: 2,
                y0: 0,
                x1: 2,
                y1: 4,
            },
            Window {
                x0: 3,
                y0: 1,
                x1: 1,
                y1: 4,
            },
        ] {
            let control = RenderControl {
                window: Some(w),
                cancel: &never,
                progress: &no_progress,
            };
            let e =
                render_region(&scene, &cam, &settings(8, 4, Shading::Phong), &control).unwrap_err();
            assert!(matches!(e, RenderError::WindowOutside { .. }), "{e}");
            assert!(e.to_string().contains("8×4"), "{e}");
        }
    }

    #[test]
    fn a_cancelled_render_keeps_finished_tiles_and_leaves_the_rest_at_miss_values() {
        let scene = build(lit_unit_sphere_desc());
        let cam = camera_at_z(4.0, Projection::Perspective { height_angle: 0.6 });
        let s = RenderSettings {
            threads: Some(1),
            aovs: Aovs {
                depth: true,
                ..Aovs::default()
            },
            ..settings(64, 64, Shading::Phong)
        };
        let full = render(&scene, &cam, &s, &no_progress).unwrap();
        // Cancelled before it starts: no tile, every pixel as the buffers start.
        let stop = AtomicBool::new(true);
        let control = RenderControl {
            window: None,
            cancel: &stop,
            progress: &no_progress,
        };
        let r = render_region(&scene, &cam, &s, &control).unwrap();
        assert_eq!((r.tiles_done, r.tiles_total), (0, 16));
        assert!(!r.is_complete());
        assert!(r.frame.color.iter().all(|c| *c == [0.0; 3]));
        assert!(r
            .frame
            .depth
            .as_ref()
            .unwrap()
            .iter()
            .all(|d| *d == f32::INFINITY));
        // Cancelled by the progress of the third tile (one worker: tiles in order): the
        // finished tiles are the full render's, the others untouched.
        let stop = AtomicBool::new(false);
        let done = AtomicU64::new(0);
        let progress = |n| {
            if done.fetch_add(n, Ordering::Relaxed) + n >= 3 * 256 {
                stop.store(true, Ordering::Relaxed);
            }
        };
        let control = RenderControl {
            window: None,
            cancel: &stop,
            progress: &progress,
        };
        let r = render_region(&scene, &cam, &s, &control).unwrap();
        assert!(r.tiles_done >= 3 && r.tiles_done < 16, "{}", r.tiles_done);
        let mut finished = 0;
        for t in tiles(64, 64) {
            let w = Window {
                x0: t.x0,
                y0: t.y0,
                x1: t.x0 + t.w,
                y1: t.y0 + t.h,
            };
            let got = cut(&r.frame.color, 64, &w);
            if got == cut(&full.color, 64, &w) && got.iter().any(|c| *c != [0.0; 3]) {
                finished += 1;
            } else {
                assert!(
                    got.iter().all(|c| *c == [0.0; 3]),
                    "tile {w:?} half written"
                );
            }
        }
        // Corner tiles of the full render may be background (0) too, so at least as many.
        assert!(finished <= r.tiles_done, "{finished} > {}", r.tiles_done);
    }
}
