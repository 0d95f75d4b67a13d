//! What a render produces: the [`Frame`] (colour plus optional AOVs and stats), the settings
//! that ask for it, and the 8-bit encoding of its colour.
//!
//! Buffers are row-major with the top row first: pixel `(x, y)` is at index `y·width + x`.

use std::fmt;
use std::time::Duration;

use glam::Vec3;

use crate::frame::camera::CameraError;
use crate::frame::sampler::{SamplerError, SamplerKind};
use crate::shading::Shading;

/// How the colour buffer's values are to be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColorMode {
    /// Display-referred: shaded values go straight to 8-bit, as Inventor's OpenGL showed
    /// them (no gamma). Float files hold the same values.
    #[default]
    Display,
    /// Linear: 8-bit output gets the sRGB transfer function; float files stay linear.
    Linear,
}

/// Which arbitrary output variables to produce, each from the single ray through the pixel
/// centre.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Aovs {
    /// Distance along the ray to the first hit (from the eye; from the image plane for
    /// orthographic); +∞ for a miss.
    pub depth: bool,
    /// World shading normal as used for shading; 0 for a miss.
    pub normal: bool,
    /// Instance index; −1 for a miss.
    pub id: bool,
    /// Diffuse colour of the first hit; 0 for a miss.
    pub albedo: bool,
}

impl Aovs {
    /// Whether any AOV is wanted.
    pub fn any(&self) -> bool {
        self.depth || self.normal || self.id || self.albedo
    }

    /// Float channels per pixel over all wanted AOVs.
    fn channels(&self) -> u64 {
        u64::from(self.depth)
            + 3 * u64::from(self.normal)
            + u64::from(self.id)
            + 3 * u64::from(self.albedo)
    }
}

/// Everything a render needs besides the scene and camera.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel asked for (Regular rounds up to a perfect square).
    pub spp: u32,
    pub sampler: SamplerKind,
    pub seed: u64,
    /// Worker threads; `None` means one per core.
    pub threads: Option<usize>,
    pub shading: Shading,
    /// Colour of rays that hit nothing (not fogged, as GL's clear colour isn't).
    pub background: Vec3,
    pub color: ColorMode,
    pub aovs: Aovs,
    /// [`Shading::Raytrace`]: the deepest reflected or transmitted ray (camera rays have
    /// depth 0; a hit on a ray of depth d spawns rays only while d + 1 ≤ `max_depth`).
    pub max_depth: u32,
    /// [`Shading::Raytrace`]: a secondary ray whose accumulated weight (largest channel of
    /// the product of k_r and τ along its path) is below this is not traced; 0 traces all.
    pub min_weight: f32,
}

impl RenderSettings {
    /// The default [`RenderSettings::max_depth`].
    pub const DEFAULT_MAX_DEPTH: u32 = 5;
    /// The default [`RenderSettings::min_weight`].
    pub const DEFAULT_MIN_WEIGHT: f32 = 0.001;
    /// The largest [`RenderSettings::max_depth`] (POV-Ray's limit of max_trace_level too):
    /// each level is a frame of the recursion, and the render's threads get stacks for this
    /// many.
    pub const MAX_DEPTH_LIMIT: u32 = 256;

    /// Bytes of stack for a thread that traces recursive rays up to
    /// [`RenderSettings::MAX_DEPTH_LIMIT`] deep (a level takes about 8–10 KiB in release
    /// builds, more in unoptimised ones; untouched stack costs no memory).
    pub(crate) const RECURSION_STACK: usize = 64 << 20;

    /// [`RenderError::DepthTooLarge`] when `max_depth` passes the limit.
    pub(crate) fn check_depth(&self) -> Result<(), RenderError> {
        if self.max_depth > Self::MAX_DEPTH_LIMIT {
            return Err(RenderError::DepthTooLarge {
                depth: self.max_depth,
                max: Self::MAX_DEPTH_LIMIT,
            });
        }
        Ok(())
    }
}

impl Default for RenderSettings {
    /// 640×480, one sample at the pixel centre, Phong, black background, display colour.
    fn default() -> Self {
        RenderSettings {
            width: 640,
            height: 480,
            spp: 1,
            sampler: SamplerKind::Regular,
            seed: 0,
            threads: None,
            shading: Shading::Phong,
            background: Vec3::ZERO,
            color: ColorMode::Display,
            aovs: Aovs::default(),
            max_depth: RenderSettings::DEFAULT_MAX_DEPTH,
            min_weight: RenderSettings::DEFAULT_MIN_WEIGHT,
        }
    }
}

/// Counters and timing of one render.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RenderStats {
    /// Rays passed to the scene's intersector: samples, transparency continuations, shadow,
    /// reflected and transmitted rays, and AOV centre rays.
    pub rays: u64,
    /// The same by kind (AOV centre rays count as primary).
    pub ray_counts: crate::frame::raytrace::RayCounts,
    /// Wall-clock time of the render (ray generation to assembled frame).
    pub render_time: Duration,
    /// Samples per pixel taken, and asked for (they differ when Regular rounds up).
    pub spp: u32,
    pub requested_spp: u32,
    pub sampler: SamplerKind,
    pub threads: usize,
    pub tiles: u32,
    pub color_mode: ColorMode,
}

/// A rendered image with its optional AOVs.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Box-filtered colour, each channel in [0, 1].
    pub color: Vec<[f32; 3]>,
    pub color_mode: ColorMode,
    pub depth: Option<Vec<f32>>,
    pub normal: Option<Vec<[f32; 3]>>,
    pub id: Option<Vec<i32>>,
    pub albedo: Option<Vec<[f32; 3]>>,
    pub stats: RenderStats,
}

impl Frame {
    /// Index of pixel `(x, y)`, or `None` outside the image.
    pub fn index(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height).then(|| y as usize * self.width as usize + x as usize)
    }

    /// The colour of pixel `(x, y)`, or `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[f32; 3]> {
        self.index(x, y).and_then(|i| self.color.get(i).copied())
    }

    /// The colour as 8-bit RGB, row-major from the top: display-referred values straight
    /// (round(255·c)), or sRGB-encoded in [`ColorMode::Linear`].
    pub fn to_rgb8(&self) -> Vec<u8> {
        let encode: fn(f32) -> u8 = match self.color_mode {
            ColorMode::Display => quantize,
            ColorMode::Linear => |c| quantize(srgb_encode(c)),
        };
        self.color.iter().flat_map(|px| px.map(encode)).collect()
    }
}

/// Round a [0, 1] value to 8 bits; out-of-range values clamp and NaN becomes 0.
pub fn quantize(c: f32) -> u8 {
    let c = if c >= 0.0 { c.min(1.0) } else { 0.0 };
    (c * 255.0 + 0.5) as u8
}

/// The sRGB transfer function (IEC 61966-2-1): linear below 0.0031308, else a 1/2.4 power.
pub fn srgb_encode(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        12.92 * c.max(0.0)
    } else {
        1.055 * c.min(1.0).powf(1.0 / 2.4) - 0.055
    }
}

/// The most pixels an image may have (2³⁰, e.g. 32768 × 32768): the colour buffer alone is
/// then 12 GiB, above which allocation would fail or swap.
pub const MAX_PIXELS: u64 = 1 << 30;

/// Why a render could not run.
#[derive(Clone, Debug, PartialEq)]
pub enum RenderError {
    /// Width or height is zero.
    EmptyImage {
        width: u32,
        height: u32,
    },
    /// More than [`MAX_PIXELS`] pixels, or buffers whose size overflows.
    ImageTooLarge {
        width: u32,
        height: u32,
        max_pixels: u64,
    },
    /// The buffers could not be allocated.
    OutOfMemory {
        bytes: u64,
    },
    Camera(CameraError),
    Sampler(SamplerError),
    /// The worker thread pool could not be started.
    ThreadPool(String),
    /// [`RenderSettings::max_depth`] above [`RenderSettings::MAX_DEPTH_LIMIT`].
    DepthTooLarge {
        depth: u32,
        max: u32,
    },
    /// A pixel asked for ([`crate::trace_pixel`]) lies outside the image.
    PixelOutside {
        x: u32,
        y: u32,
        width: u32,
        height: u32,
    },
    /// A window asked for ([`crate::render_region`]) is empty or reaches past the image;
    /// bounds are half-open, `x0..x1` × `y0..y1`.
    WindowOutside {
        window: crate::frame::integrator::Window,
        width: u32,
        height: u32,
    },
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::EmptyImage { width, height } => {
                write!(f, "image size {width}×{height} has no pixels")
            }
            RenderError::ImageTooLarge {
                width,
                height,
                max_pixels,
            } => write!(
                f,
                "image {width}×{height} is too large (at most {max_pixels} pixels)"
            ),
            RenderError::OutOfMemory { bytes } => {
                write!(f, "could not allocate {bytes} bytes of image buffers")
            }
            RenderError::PixelOutside {
                x,
                y,
                width,
                height,
            } => write!(
                f,
                "pixel {x},{y} is outside the {width}×{height} image (x < {width}, y < {height})"
            ),
            RenderError::DepthTooLarge { depth, max } => write!(
                f,
                "ray depth {depth} is too deep: at most {max} reflections or refractions a path"
            ),
            RenderError::WindowOutside {
                window: w,
                width,
                height,
            } => write!(
                f,
                "window {},{},{},{} is not a non-empty part of the {width}×{height} image \
                 (pixel bounds X0,Y0,X1,Y1 with X0 < X1 ≤ {width} and Y0 < Y1 ≤ {height})",
                w.x0, w.y0, w.x1, w.y1
            ),
            RenderError::Camera(e) => write!(f, "camera: {e}"),
            RenderError::Sampler(e) => write!(f, "sampler: {e}"),
            RenderError::ThreadPool(e) => write!(f, "could not start worker threads: {e}"),
        }
    }
}

impl std::error::Error for RenderError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RenderError::Camera(e) => Some(e),
            RenderError::Sampler(e) => Some(e),
            _ => None,
        }
    }
}

impl From<CameraError> for RenderError {
    fn from(e: CameraError) -> Self {
        RenderError::Camera(e)
    }
}

impl From<SamplerError> for RenderError {
    fn from(e: SamplerError) -> Self {
        RenderError::Sampler(e)
    }
}

/// Checks the image size before anything is allocated; returns the pixel count.
///
/// # Errors
/// [`RenderError::EmptyImage`], [`RenderError::ImageTooLarge`].
pub(crate) fn check_size(width: u32, height: u32, aovs: &Aovs) -> Result<usize, RenderError> {
    if width == 0 || height == 0 {
        return Err(RenderError::EmptyImage { width, height });
    }
    let too_large = RenderError::ImageTooLarge {
        width,
        height,
        max_pixels: MAX_PIXELS,
    };
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_PIXELS {
        return Err(too_large);
    }
    // Colour (3 floats) plus AOVs, 4 bytes each; must also fit the address space.
    let bytes = pixels
        .checked_mul(3 + aovs.channels())
        .and_then(|c| c.checked_mul(4))
        .ok_or_else(|| too_large.clone())?;
    if usize::try_from(bytes).is_err() {
        return Err(too_large);
    }
    usize::try_from(pixels).map_err(|_| too_large)
}

/// A buffer of `n` copies of `value`, or [`RenderError::OutOfMemory`] instead of aborting.
pub(crate) fn try_filled<T: Clone>(n: usize, value: T) -> Result<Vec<T>, RenderError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| RenderError::OutOfMemory {
            bytes: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64),
        })?;
    v.resize(n, value);
    Ok(v)
}

/// A rectangle of the image rendered as one unit of work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Tile {
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
}

/// Side of a square tile in pixels: small enough for load balance on small images, large
/// enough that per-tile overhead (buffers, progress calls) is negligible.
pub(crate) const TILE: u32 = 16;

/// The tiles covering a `width × height` image, row-major from the top left; edge tiles are
/// clipped.
pub(crate) fn tiles(width: u32, height: u32) -> Vec<Tile> {
    let mut out = Vec::new();
    let mut y0 = 0;
    while y0 < height {
        let h = TILE.min(height - y0);
        let mut x0 = 0;
        while x0 < width {
            let w = TILE.min(width - x0);
            out.push(Tile { x0, y0, w, h });
            x0 += w;
        }
        y0 += h;
    }
    out
}

/// One tile's results, row-major within the tile.
#[derive(Clone, Debug, Default)]
pub(crate) struct TileBuffer {
    pub color: Vec<[f32; 3]>,
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 3]>,
    pub id: Vec<i32>,
    pub albedo: Vec<[f32; 3]>,
    pub rays: u64,
    pub counts: crate::frame::raytrace::RayCounts,
}

/// Copies a tile's rows into a frame-sized buffer. Tile and buffer sizes come from
/// [`tiles`] and [`check_size`], so the ranges are in bounds; `zip` bounds them anyway.
pub(crate) fn blit<T: Copy>(dst: &mut [T], width: u32, tile: &Tile, src: &[T]) {
    if src.is_empty() {
        return;
    }
    let width = width as usize;
    for (row, src_row) in src.chunks(tile.w as usize).enumerate() {
        let start = (tile.y0 as usize + row) * width + tile.x0 as usize;
        if let Some(dst_row) = dst.get_mut(start..start + tile.w as usize) {
            dst_row.copy_from_slice(src_row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_image_exactly_once() {
        let (w, h) = (37, 20);
        let mut seen = vec![0u8; (w * h) as usize];
        for t in tiles(w, h) {
            assert!(t.w >= 1 && t.w <= TILE && t.h >= 1 && t.h <= TILE);
            for y in t.y0..t.y0 + t.h {
                for x in t.x0..t.x0 + t.w {
                    seen[(y * w + x) as usize] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        // 37 = 16 + 16 + 5 across, 20 = 16 + 4 down → 6 tiles.
        assert_eq!(tiles(w, h).len(), 6);
    }

    #[test]
    fn size_checks_happen_before_allocation() {
        let none = Aovs::default();
        assert_eq!(
            check_size(0, 5, &none),
            Err(RenderError::EmptyImage {
                width: 0,
                height: 5
            })
        );
        assert!(matches!(
            check_size(u32::MAX, u32::MAX, &none),
            Err(RenderError::ImageTooLarge { .. })
        ));
        // 2¹⁵ × 2¹⁵ = 2³⁰ is allowed; one more row is not.
        assert_eq!(check_size(32768, 32768, &none), Ok(1 << 30));
        assert!(check_size(32768, 32769, &none).is_err());
        assert_eq!(check_size(3, 2, &none), Ok(6));
    }

    #[test]
    fn eight_bit_encoding() {
        // Display: 0.84 → round(214.2) = 214; 1.5 clamps to 255; NaN → 0.
        assert_eq!(quantize(0.84), 214);
        assert_eq!(quantize(1.5), 255);
        assert_eq!(quantize(f32::NAN), 0);
        assert_eq!(quantize(-1.0), 0);
        // sRGB: 0.5 → 1.055·0.5^(1/2.4) − 0.055 = 0.735357 → 188; 0.002 → 0.02584 → 7.
        assert_eq!(quantize(srgb_encode(0.5)), 188);
        assert_eq!(quantize(srgb_encode(0.002)), 7);
        assert_eq!(quantize(srgb_encode(1.0)), 255);
        let mut frame = Frame {
            width: 1,
            height: 1,
            color: vec![[0.5, 0.84, 0.0]],
            color_mode: ColorMode::Display,
            depth: None,
            normal: None,
            id: None,
            albedo: None,
            stats: RenderStats::default(),
        };
        assert_eq!(frame.to_rgb8(), vec![128, 214, 0]);
        frame.color_mode = ColorMode::Linear;
        // 0.84 → 1.055·0.84^(1/2.4) − 0.055 = 0.926075 → 236.
        assert_eq!(frame.to_rgb8(), vec![188, 236, 0]);
        assert_eq!(frame.pixel(0, 0), Some([0.5, 0.84, 0.0]));
        assert_eq!(frame.pixel(1, 0), None);
    }

    #[test]
    fn blit_places_rows() {
        let mut dst = vec![0u32; 5 * 3];
        let t = Tile {
            x0: 3,
            y0: 1,
            w: 2,
            h: 2,
        };
        blit(&mut dst, 5, &t, &[1, 2, 3, 4]);
        assert_eq!(dst, vec![0, 0, 0, 0, 0, 0, 0, 0, 1, 2, 0, 0, 0, 3, 4]);
    }
}
