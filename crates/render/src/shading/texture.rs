//! Textures: images with mip-maps, REPEAT and CLAMP wrapping, trilinear lookups whose level
//! comes from the ray's footprint, the default texture coordinates of the analytic shapes,
//! and OpenGL 1.x's texture environment (MODULATE, DECAL, BLEND) for 1–4 components.
//!
//! Footprints are ray cones (Akenine-Möller et al. 2019, "Texture Level of Detail Strategies
//! for Real-Time Ray Tracing", Ray Tracing Gems ch. 20): a ray carries a width at its origin
//! and a spread angle, so its width at distance d is `width + spread·d`. Where the cone meets
//! the surface its footprint is an ellipse, `w` across the plane of incidence and `w/|cos θ|`
//! along it; mapped into texel space through the world-space gradients of s and t that each
//! textured hit carries ([`crate::Interaction::duv`]), the longer of the two axes is GL's ρ
//! (OpenGL 1.1 §3.8.1) and the level is log2 ρ.

use glam::{Affine2, Vec2, Vec3, Vec4};

use crate::geometry::shapes::Analytic;

/// Index of a [`Texture`] in [`crate::SceneDesc::textures`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TextureId(pub u32);

/// How texture coordinates outside [0, 1] are mapped (Inventor's wrapS/wrapT).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum Wrap {
    /// The image repeats (GL_REPEAT).
    #[default]
    Repeat,
    /// Coordinates are clamped to the edge texels (GL_CLAMP_TO_EDGE; see ARCHITECTURE.md for
    /// why not GL 1.0's GL_CLAMP, which blends in a border colour).
    Clamp,
}

/// The texture function (Inventor's Texture2 `model`, OpenGL's GL_TEXTURE_ENV_MODE).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum TextureModel {
    /// C = C_f·C_t, A = A_f·A_t.
    #[default]
    Modulate,
    /// C = C_f·(1 − A_t) + C_t·A_t, A = A_f.
    Decal,
    /// C = C_f·(1 − C_t) + C_c·C_t, A = A_f·A_t.
    Blend,
}

/// Where a shape's texture coordinates come from.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum TexGen {
    /// The shape's own: a mesh's [`crate::Mesh::uvs`], or the analytic shapes' default
    /// mapping (Inventor's SoSphere, SoCube, SoCone, SoCylinder).
    #[default]
    Shape,
    /// s = S·p, t = T·p with p the object-space point (TextureCoordinatePlane).
    Plane { s: Vec3, t: Vec3 },
    /// OpenGL's sphere map from the eye-space reflection vector
    /// (TextureCoordinateEnvironment).
    SphereMap,
}

/// A texture as a material applies it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureMap {
    pub texture: TextureId,
    pub model: TextureModel,
    /// C_c of [`TextureModel::Blend`].
    pub blend_color: Vec3,
    /// The texture matrix (Texture2Transform nodes accumulated), applied to every coordinate.
    pub matrix: Affine2,
    pub coords: TexGen,
}

impl Default for TextureMap {
    fn default() -> Self {
        TextureMap {
            texture: TextureId(0),
            model: TextureModel::Modulate,
            blend_color: Vec3::ZERO,
            matrix: Affine2::IDENTITY,
            coords: TexGen::Shape,
        }
    }
}

/// Why an image cannot become a texture.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TextureError {
    /// Zero width or height, or a component count outside 1..=4.
    Shape {
        width: u32,
        height: u32,
        components: u32,
    },
    /// More texels than [`Texture::MAX_TEXELS`] or a side above [`Texture::MAX_SIDE`].
    TooLarge { width: u32, height: u32 },
    /// Fewer bytes than `width·height·components`.
    Truncated { expected: u64, actual: u64 },
}

impl std::fmt::Display for TextureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TextureError::Shape {
                width,
                height,
                components,
            } => write!(
                f,
                "a {width}×{height} image of {components} components is not a texture"
            ),
            TextureError::TooLarge { width, height } => write!(
                f,
                "a {width}×{height} image is larger than the {}-texel, {}-per-side limit",
                Texture::MAX_TEXELS,
                Texture::MAX_SIDE
            ),
            TextureError::Truncated { expected, actual } => {
                write!(f, "the image has {actual} of its {expected} bytes")
            }
        }
    }
}

impl std::error::Error for TextureError {}

/// One mip level: RGBA texels (luminance expanded), rows from t = 0 (the bottom) up.
#[derive(Clone, PartialEq)]
struct Level {
    width: u32,
    height: u32,
    texels: Vec<[u8; 4]>,
}

// The size only: a scene's debug print must not list every texel.
impl std::fmt::Debug for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Level({}×{})", self.width, self.height)
    }
}

/// An image with its mip chain.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// 1 luminance, 2 luminance + alpha, 3 RGB, 4 RGBA.
    components: u8,
    pub wrap_s: Wrap,
    pub wrap_t: Wrap,
    /// Level 0 is the image; each next one half the size (rounded down, at least 1).
    levels: Vec<Level>,
    /// Some texel has alpha below 1.
    translucent: bool,
}

impl Texture {
    /// Most texels of an image (64 MiB at level 0).
    pub const MAX_TEXELS: u64 = 1 << 24;
    /// Longest side of an image.
    pub const MAX_SIDE: u32 = 1 << 15;

    /// A texture from `width × height` pixels of `components` bytes each, rows from the
    /// bottom up (Inventor's SFImage order), with its mip-maps.
    ///
    /// # Errors
    /// [`TextureError`] for an empty or oversized image, a component count outside 1..=4, or
    /// too few bytes. Sizes are checked before anything is allocated.
    pub fn new(
        width: u32,
        height: u32,
        components: u32,
        pixels: &[u8],
        wrap_s: Wrap,
        wrap_t: Wrap,
    ) -> Result<Texture, TextureError> {
        if width == 0 || height == 0 || !(1..=4).contains(&components) {
            return Err(TextureError::Shape {
                width,
                height,
                components,
            });
        }
        let n = width as u64 * height as u64;
        if n > Self::MAX_TEXELS || width > Self::MAX_SIDE || height > Self::MAX_SIDE {
            return Err(TextureError::TooLarge { width, height });
        }
        let expected = n * components as u64;
        if (pixels.len() as u64) < expected {
            return Err(TextureError::Truncated {
                expected,
                actual: pixels.len() as u64,
            });
        }
        let c = components as usize;
        let texels: Vec<[u8; 4]> = pixels
            .chunks_exact(c)
            .take(n as usize)
            .map(|p| match *p {
                [l] => [l, l, l, 255],
                [l, a] => [l, l, l, a],
                [r, g, b] => [r, g, b, 255],
                [r, g, b, a] => [r, g, b, a],
                _ => [0, 0, 0, 255],
            })
            .collect();
        let translucent = texels.iter().any(|t| t[3] < 255);
        let mut levels = vec![Level {
            width,
            height,
            texels,
        }];
        while let Some(last) = levels.last() {
            if last.width == 1 && last.height == 1 {
                break;
            }
            let next = downsample(last);
            levels.push(next);
        }
        Ok(Texture {
            components: components as u8,
            wrap_s,
            wrap_t,
            levels,
            translucent,
        })
    }

    /// Width and height of level 0.
    pub fn size(&self) -> (u32, u32) {
        self.levels.first().map_or((1, 1), |l| (l.width, l.height))
    }

    /// Number of components of the image (1–4).
    pub fn components(&self) -> u32 {
        self.components as u32
    }

    /// Number of mip levels (1 for a 1×1 image).
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Size of level `k`, if there is one.
    pub fn level_size(&self, k: usize) -> Option<(u32, u32)> {
        self.levels.get(k).map(|l| (l.width, l.height))
    }

    /// Whether some texel has alpha below 1 (only 2- and 4-component images can).
    pub fn translucent(&self) -> bool {
        self.translucent
    }

    /// The mip level (fractional) for a footprint of `rho` level-0 texels: log2 ρ, 0 when
    /// magnified, at most the last level.
    pub fn level_for(&self, rho: f32) -> f32 {
        let last = (self.levels.len() - 1) as f32;
        if rho.is_nan() || rho <= 1.0 {
            0.0
        } else {
            rho.log2().min(last)
        }
    }

    /// The filtered texel at `uv` and mip level `lod` (trilinear: bilinear in the two
    /// nearest levels, blended), each channel in [0, 1], alpha in `w`.
    pub fn sample(&self, uv: Vec2, lod: f32) -> Vec4 {
        let lod = if lod.is_finite() { lod.max(0.0) } else { 0.0 };
        let k = lod.floor() as usize;
        let f = lod - k as f32;
        let a = self.bilinear(k, uv);
        if f <= 0.0 || k + 1 >= self.levels.len() {
            return a;
        }
        a.lerp(self.bilinear(k + 1, uv), f)
    }

    /// The bilinear lookup in level `k` (clamped to the last level).
    fn bilinear(&self, k: usize, uv: Vec2) -> Vec4 {
        let Some(level) = self.levels.get(k.min(self.levels.len() - 1)) else {
            return Vec4::ONE;
        };
        let (xs, fx) = taps(uv.x, level.width, self.wrap_s);
        let (ys, fy) = taps(uv.y, level.height, self.wrap_t);
        let at = |x: u32, y: u32| {
            let t = level
                .texels
                .get((y as usize) * level.width as usize + x as usize)
                .copied()
                .unwrap_or([255; 4]);
            Vec4::new(t[0] as f32, t[1] as f32, t[2] as f32, t[3] as f32)
        };
        let bottom = at(xs[0], ys[0]).lerp(at(xs[1], ys[0]), fx);
        let top = at(xs[0], ys[1]).lerp(at(xs[1], ys[1]), fx);
        bottom.lerp(top, fy) * (1.0 / 255.0)
    }
}

/// The two texel columns (or rows) a bilinear lookup at coordinate `s` blends in a level of
/// `n` texels, and the weight of the second: texel centres lie at (i + ½)/n.
fn taps(s: f32, n: u32, wrap: Wrap) -> ([u32; 2], f32) {
    let s = if s.is_finite() { s } else { 0.0 };
    let s = match wrap {
        // Only the fraction matters, and taking it first keeps precision for large s.
        Wrap::Repeat => s - s.floor(),
        Wrap::Clamp => s.clamp(0.0, 1.0),
    };
    let x = s * n as f32 - 0.5;
    let i = x.floor();
    let f = x - i;
    let i = i as i64;
    let n = n as i64;
    let fix = |j: i64| match wrap {
        Wrap::Repeat => j.rem_euclid(n) as u32,
        Wrap::Clamp => j.clamp(0, n - 1) as u32,
    };
    ([fix(i), fix(i + 1)], f)
}

/// The next mip level: each texel the average of the level-0 area it covers, with texels cut
/// by its edges weighted by the part inside (a box filter exact for any size, odd and
/// non-power-of-two ones included), separably: rows, then columns.
fn downsample(l: &Level) -> Level {
    let (w, h) = (l.width as usize, l.height as usize);
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    // Source texel `j`'s weight in destination texel `i` along an axis of n → m texels.
    let weights = |n: usize, m: usize| -> Vec<Vec<(usize, f32)>> {
        let ratio = n as f64 / m as f64;
        (0..m)
            .map(|i| {
                let (a, b) = (i as f64 * ratio, (i + 1) as f64 * ratio);
                let mut taps = Vec::new();
                let mut j = a.floor() as usize;
                while (j as f64) < b && j < n {
                    let lo = a.max(j as f64);
                    let hi = b.min((j + 1) as f64);
                    if hi > lo {
                        taps.push((j, ((hi - lo) / ratio) as f32));
                    }
                    j += 1;
                }
                taps
            })
            .collect()
    };
    let wx = weights(w, nw);
    let wy = weights(h, nh);
    let mut rows = vec![Vec4::ZERO; nw * h];
    for y in 0..h {
        for (i, taps) in wx.iter().enumerate() {
            let mut acc = Vec4::ZERO;
            for &(j, wt) in taps {
                if let Some(t) = l.texels.get(y * w + j) {
                    acc += wt * Vec4::new(t[0] as f32, t[1] as f32, t[2] as f32, t[3] as f32);
                }
            }
            rows[y * nw + i] = acc;
        }
    }
    let mut texels = Vec::with_capacity(nw * nh);
    for taps in &wy {
        for x in 0..nw {
            let mut acc = Vec4::ZERO;
            for &(j, wt) in taps {
                acc += wt * rows.get(j * nw + x).copied().unwrap_or(Vec4::ZERO);
            }
            let q = |v: f32| (v + 0.5).clamp(0.0, 255.0) as u8;
            texels.push([q(acc.x), q(acc.y), q(acc.z), q(acc.w)]);
        }
    }
    Level {
        width: nw as u32,
        height: nh as u32,
        texels,
    }
}

/// OpenGL 1.1's texture environment (Table 3.11 of the GL 1.1 specification) for a texture of
/// `components` components: the fragment colour `cf` with alpha `af` and the texel `t`
/// (luminance in `x`, alpha in `w`) give the textured colour and alpha. DECAL is undefined
/// in GL for 1- and 2-component textures; here it takes the luminance as the colour (and
/// its alpha as A_t), as for RGB and RGBA.
pub fn texture_env(
    model: TextureModel,
    blend_color: Vec3,
    components: u32,
    t: Vec4,
    cf: Vec3,
    af: f32,
) -> (Vec3, f32) {
    let ct = if components <= 2 {
        Vec3::splat(t.x)
    } else {
        t.truncate()
    };
    let at = if components == 2 || components == 4 {
        t.w
    } else {
        1.0
    };
    match model {
        TextureModel::Modulate => (cf * ct, af * at),
        TextureModel::Decal => (cf * (1.0 - at) + ct * at, af),
        TextureModel::Blend => (cf * (Vec3::ONE - ct) + blend_color * ct, af * at),
    }
}

/// Whether a material's texture can lower the alpha of what it is applied to: a texture
/// with a texel of alpha below 1, under MODULATE or BLEND.
pub(crate) fn may_be_translucent(desc: &crate::scene::SceneDesc, map: &TextureMap) -> bool {
    map.model != TextureModel::Decal
        && desc
            .textures
            .get(map.texture.0 as usize)
            .is_some_and(Texture::translucent)
}

/// Texture coordinates and their gradients at a surface point.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub(crate) struct TexCoord {
    pub uv: Vec2,
    /// ∇s and ∇t along the surface.
    pub duv: [Vec3; 2],
}

impl TexCoord {
    /// The coordinates through the texture matrix `m` (gradients by its linear part).
    pub fn transformed(self, m: &Affine2) -> TexCoord {
        let a = m.matrix2;
        TexCoord {
            uv: m.transform_point2(self.uv),
            duv: [
                a.x_axis.x * self.duv[0] + a.y_axis.x * self.duv[1],
                a.x_axis.y * self.duv[0] + a.y_axis.y * self.duv[1],
            ],
        }
    }
}

/// ∇ of the longitude s = atan2(−x, −z)/2π at distance ρ² = x² + z² from the axis (floored,
/// so the poles and the apex give a large finite gradient: the coarsest level).
fn longitude_gradient(x: f64, z: f64, scale: f64) -> Vec3 {
    let rho2 = (x * x + z * z).max(1e-12 * scale * scale);
    (glam::DVec3::new(z, 0.0, -x) / (2.0 * std::f64::consts::PI * rho2)).as_vec3()
}

/// Longitude around +y in [0, 1): 0 at −z, 0.25 at −x, 0.5 at +z, 0.75 at +x (the texture
/// wraps counter-clockwise from the back, seen from +y, with its seam at the back).
fn longitude(x: f64, z: f64) -> f64 {
    let u = (-x).atan2(-z) / (2.0 * std::f64::consts::PI);
    if u < 0.0 {
        u + 1.0
    } else {
        u
    }
}

/// The default texture coordinates of an analytic shape at object-space surface point `p`
/// on part `prim`, as SGI Inventor's shapes generate them, with their object-space
/// gradients along the surface:
///
/// - Sphere: s the longitude ([`longitude`]), t = 0 at the south pole to 1 at the north.
/// - Cube: each face shows the whole image, upright seen from outside for the four sides;
///   the top is upright when tilted toward a viewer in front (t grows toward −z), the
///   bottom when tilted the other way (t grows toward +z).
/// - Cylinder and Cone sides: s the longitude, t = 0 at the bottom to 1 at the top; caps: a
///   disc cut from the image, s along +x, t along −z on the top and +z on the bottom.
pub(crate) fn shape_coords(a: &Analytic, p: Vec3, prim: u32) -> TexCoord {
    let q = p.as_dvec3();
    let v = |x: f64, y: f64, z: f64| Vec3::new(x as f32, y as f32, z as f32);
    let tc = |s: f64, t: f64, ds: Vec3, dt: Vec3| TexCoord {
        uv: Vec2::new(s as f32, t as f32),
        duv: [ds, dt],
    };
    // A disc cap of radius r: s along +x, t along `tz`·z.
    let cap = |r: f64, tz: f64| {
        tc(
            0.5 + 0.5 * q.x / r,
            0.5 + 0.5 * tz * q.z / r,
            v(0.5 / r, 0.0, 0.0),
            v(0.0, 0.0, 0.5 * tz / r),
        )
    };
    match *a {
        Analytic::Sphere { radius } => {
            let r = radius as f64;
            let n = q / q.length().max(1e-300);
            let t = 0.5 + n.y.clamp(-1.0, 1.0).asin() / std::f64::consts::PI;
            // ∇t: the meridian direction (Y without its normal part), of length 1/(π r).
            let up = (glam::DVec3::Y - n.y * n).normalize_or_zero();
            tc(
                longitude(q.x, q.z),
                t,
                longitude_gradient(q.x, q.z, r),
                (up / (std::f64::consts::PI * r)).as_vec3(),
            )
        }
        Analytic::Cuboid { half } => {
            let h = half.as_dvec3().max(glam::DVec3::splat(1e-30));
            // Coordinate along axis `k`, growing with sign `sg`: 0 at one edge, 1 at the other.
            let along = |k: usize, sg: f64| 0.5 + 0.5 * sg * q[k] / h[k];
            let grad = |k: usize, sg: f64| {
                let mut g = glam::DVec3::ZERO;
                g[k] = 0.5 * sg / h[k];
                g.as_vec3()
            };
            let (sa, ss, ta, ts) = match prim {
                0 => (0, 1.0, 1, 1.0),  // +z front
                1 => (0, -1.0, 1, 1.0), // −z back
                2 => (2, 1.0, 1, 1.0),  // −x left
                3 => (2, -1.0, 1, 1.0), // +x right
                4 => (0, 1.0, 2, -1.0), // +y top
                _ => (0, 1.0, 2, 1.0),  // −y bottom
            };
            tc(along(sa, ss), along(ta, ts), grad(sa, ss), grad(ta, ts))
        }
        Analytic::Cylinder(c) => {
            let (r, h) = (c.radius as f64, c.height as f64);
            match prim {
                0 => tc(
                    longitude(q.x, q.z),
                    (q.y + 0.5 * h) / h,
                    longitude_gradient(q.x, q.z, r),
                    v(0.0, 1.0 / h, 0.0),
                ),
                1 => cap(r, -1.0),
                _ => cap(r, 1.0),
            }
        }
        Analytic::Cone(c) => {
            let (r, h) = (c.bottom_radius as f64, c.height as f64);
            if prim == 0 {
                // t is linear in y; along the slanted side its gradient is Y/h without the
                // part along the normal.
                let (rho, y) = ((q.x * q.x + q.z * q.z).sqrt(), q.y);
                let n = if rho > 0.0 {
                    glam::DVec3::new(q.x / rho, r / h, q.z / rho).normalize()
                } else {
                    glam::DVec3::Y
                };
                let dt = (glam::DVec3::Y - n.y * n) / h;
                tc(
                    longitude(q.x, q.z),
                    (y + 0.5 * h) / h,
                    longitude_gradient(q.x, q.z, r),
                    dt.as_vec3(),
                )
            } else {
                cap(r, 1.0)
            }
        }
    }
}

/// The gradients `g` (object space) as world-space gradients along the surface of world
/// normal `n`: a function f of the object point has ∇_world f = M⁻ᵀ ∇_object f, of which
/// only the part in the tangent plane matters.
fn to_world(g: [Vec3; 2], normal_m: &glam::Mat3A, n: Vec3) -> [Vec3; 2] {
    g.map(|g| {
        let w = *normal_m * g;
        w - w.dot(n) * n
    })
}

/// A plane mapping's coordinates at object point `p` (gradients in object space).
fn plane_coords(s: Vec3, t: Vec3, p: Vec3) -> TexCoord {
    TexCoord {
        uv: Vec2::new(s.dot(p), t.dot(p)),
        duv: [s, t],
    }
}

/// The texture coordinates of a hit on an analytic shape: object point `p_obj` on part
/// `prim`, world normal `n`, `normal_m` the instance's inverse transpose.
// Out of line: the interaction of untextured hits, which are the hot path, stays small
// enough to inline into the tile loop.
#[inline(never)]
pub(crate) fn analytic_coords(
    map: &TextureMap,
    a: &Analytic,
    p_obj: Vec3,
    prim: u32,
    normal_m: &glam::Mat3A,
    n: Vec3,
) -> TexCoord {
    let tc = match map.coords {
        TexGen::Plane { s, t } => plane_coords(s, t, p_obj),
        TexGen::Shape => shape_coords(a, p_obj, prim),
        TexGen::SphereMap => return TexCoord::default(),
    };
    TexCoord {
        uv: tc.uv,
        duv: to_world(tc.duv, normal_m, n),
    }
    .transformed(&map.matrix)
}

/// The texture coordinates of a hit on a mesh triangle: barycentric weights `w`, object
/// point `p_obj`, the triangle's corners in world space `world` (for the gradients of
/// interpolated coordinates), world normal `n`.
#[allow(clippy::too_many_arguments)]
// Out of line: the interaction of untextured hits, which are the hot path, stays small
// enough to inline into the tile loop.
#[inline(never)]
pub(crate) fn mesh_coords(
    map: &TextureMap,
    mesh: &crate::scene::Mesh,
    prim: u32,
    w: [f32; 3],
    p_obj: Vec3,
    world: [Vec3; 3],
    normal_m: &glam::Mat3A,
    n: Vec3,
) -> TexCoord {
    let tc = match map.coords {
        TexGen::Plane { s, t } => {
            let tc = plane_coords(s, t, p_obj);
            TexCoord {
                uv: tc.uv,
                duv: to_world(tc.duv, normal_m, n),
            }
        }
        TexGen::SphereMap => return TexCoord::default(),
        TexGen::Shape => {
            let corners = mesh.corner_uvs.get(prim as usize).and_then(|ci| {
                let [Some(a), Some(b), Some(c)] =
                    ci.map(|k| mesh.uvs.get(k as usize).copied().map(Vec2::from))
                else {
                    return None;
                };
                Some([a, b, c])
            });
            let Some([ta, tb, tc]) = corners else {
                return TexCoord::default();
            };
            let uv = w[0] * ta + w[1] * tb + w[2] * tc;
            // ∇f in the triangle's plane from f's differences along two edges: with
            // e1, e2 the edges and Gram matrix G, ∇f = [e1 e2]·G⁻¹·(Δf1, Δf2).
            let (e1, e2) = (world[1] - world[0], world[2] - world[0]);
            let (g11, g12, g22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
            let det = g11 * g22 - g12 * g12;
            let grad = |d1: f32, d2: f32| {
                if det > 0.0 && det.is_finite() {
                    ((g22 * d1 - g12 * d2) * e1 + (g11 * d2 - g12 * d1) * e2) / det
                } else {
                    Vec3::ZERO
                }
            };
            let (d1, d2) = (tb - ta, tc - ta);
            TexCoord {
                uv,
                duv: [grad(d1.x, d2.x), grad(d1.y, d2.y)],
            }
        }
    };
    tc.transformed(&map.matrix)
}

/// OpenGL's sphere map (GL 1.1 §2.10.4): with u the unit eye-space vector from the eye to
/// the point and n the unit eye-space normal, r = u − 2n(n·u), m = 2√(r_x² + r_y² +
/// (r_z + 1)²), and (s, t) = (r_x/m + ½, r_y/m + ½).
pub fn sphere_map(u: Vec3, n: Vec3) -> Vec2 {
    let r = u - 2.0 * n * n.dot(u);
    let m = 2.0 * (r.x * r.x + r.y * r.y + (r.z + 1.0) * (r.z + 1.0)).sqrt();
    if m > 0.0 && m.is_finite() {
        Vec2::new(r.x / m + 0.5, r.y / m + 0.5)
    } else {
        Vec2::splat(0.5)
    }
}

/// A ray's footprint cone: width at the origin and spread angle (radians), so that at
/// distance d along the ray it is `width + spread·d` wide.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RayCone {
    pub width: f32,
    pub spread: f32,
}

impl RayCone {
    /// A cone of no width: the finest mip level everywhere.
    pub const POINT: RayCone = RayCone {
        width: 0.0,
        spread: 0.0,
    };

    /// The width at distance `d`.
    pub fn width_at(&self, d: f32) -> f32 {
        (self.width + self.spread * d.max(0.0)).max(0.0)
    }

    /// The cameras' cone for `spp` samples a pixel: one sample's share of the pixel (1/√spp
    /// of its side) at the image plane, as an angle for perspective views (`pixel` the pixel
    /// side at distance 1) or as a width for orthographic ones (`pixel` in world units).
    pub fn camera(pixel: f32, orthographic: bool, spp: u32) -> RayCone {
        let share = pixel / (spp.max(1) as f32).sqrt();
        if orthographic {
            RayCone {
                width: share,
                spread: 0.0,
            }
        } else {
            RayCone {
                width: 0.0,
                spread: share,
            }
        }
    }

    /// [`RayCone::camera`] for a view: the pixel side from the viewport's height.
    pub fn for_view(view: &crate::frame::camera::RayGenerator, spp: u32) -> RayCone {
        let (_, half_h) = view.half_extent();
        let rows = view.viewport().height.max(1) as f32;
        RayCone::camera(2.0 * half_h / rows, view.is_orthographic(), spp)
    }

    /// The cone of a ray leaving a hit at distance `d`: as wide as this one there, its
    /// spread widened by `2·κ·w` on reflection from a surface of curvature κ (the normals
    /// across a footprint of width w turn by κ·w, and reflection doubles the angle; the
    /// paper's β), unchanged for transmission (a thin-lens view is not attempted).
    pub fn reflected(&self, d: f32, curvature: f32) -> RayCone {
        let w = self.width_at(d);
        RayCone {
            width: w,
            spread: self.spread + 2.0 * curvature.max(0.0) * w,
        }
    }

    /// The cone of a transmitted ray leaving a hit at distance `d`.
    pub fn transmitted(&self, d: f32) -> RayCone {
        RayCone {
            width: self.width_at(d),
            spread: self.spread,
        }
    }
}

/// GL's ρ (in level-0 texels) for a footprint of width `w` where a ray of unit direction `d`
/// meets a surface of unit normal `n` with texture gradients `duv`, in a `size` texture: the
/// longer of the footprint ellipse's two axes, w/|d·n| along the plane of incidence and w
/// across it, measured in texels.
pub(crate) fn footprint_texels(duv: [Vec3; 2], d: Vec3, n: Vec3, w: f32, size: (u32, u32)) -> f32 {
    if w <= 0.0 {
        return 0.0;
    }
    let cos = d.dot(n).abs().max(1e-3);
    let along = (d - d.dot(n) * n).normalize_or_zero();
    let (a1, a2) = if along == Vec3::ZERO {
        let a = n.any_orthonormal_vector();
        (a, n.cross(a))
    } else {
        (along, n.cross(along))
    };
    let (sw, sh) = (size.0 as f32, size.1 as f32);
    let texels = |a: Vec3| Vec2::new(sw * duv[0].dot(a), sh * duv[1].dot(a)).length();
    (texels(a1) * w / cos).max(texels(a2) * w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-5
    }

    fn close2(a: Vec2, b: [f32; 2]) -> bool {
        close(a.x, b[0]) && close(a.y, b[1])
    }

    /// 2×2 RGB: bottom row red, green; top row blue, white.
    fn two_by_two(wrap: Wrap) -> Texture {
        Texture::new(
            2,
            2,
            3,
            &[255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255],
            wrap,
            wrap,
        )
        .unwrap()
    }

    #[test]
    fn texel_centres_and_bilinear_weights() {
        let t = two_by_two(Wrap::Clamp);
        // Centres at 1/4 and 3/4.
        assert_eq!(
            t.sample(Vec2::new(0.25, 0.25), 0.0),
            Vec4::new(1.0, 0.0, 0.0, 1.0)
        );
        assert_eq!(
            t.sample(Vec2::new(0.75, 0.25), 0.0),
            Vec4::new(0.0, 1.0, 0.0, 1.0)
        );
        assert_eq!(
            t.sample(Vec2::new(0.25, 0.75), 0.0),
            Vec4::new(0.0, 0.0, 1.0, 1.0)
        );
        assert_eq!(t.sample(Vec2::new(0.75, 0.75), 0.0), Vec4::ONE);
        // Halfway between red and green.
        let m = t.sample(Vec2::new(0.5, 0.25), 0.0);
        assert!(close(m.x, 0.5) && close(m.y, 0.5) && close(m.z, 0.0));
        // The centre averages all four: (1+0+0+1)/4, (0+1+0+1)/4, (0+0+1+1)/4.
        let c = t.sample(Vec2::new(0.5, 0.5), 0.0);
        assert!(close(c.x, 0.5) && close(c.y, 0.5) && close(c.z, 0.5));
    }

    #[test]
    fn wrap_repeat_and_clamp() {
        let r = two_by_two(Wrap::Repeat);
        let c = two_by_two(Wrap::Clamp);
        // REPEAT: s = 1.25 is s = 0.25; s = −0.25 is 0.75.
        assert_eq!(
            r.sample(Vec2::new(1.25, 0.25), 0.0),
            Vec4::new(1.0, 0.0, 0.0, 1.0)
        );
        assert_eq!(
            r.sample(Vec2::new(-0.25, 0.25), 0.0),
            Vec4::new(0.0, 1.0, 0.0, 1.0)
        );
        // At s = 0 REPEAT blends the last column with the first (half red, half green) ...
        let e = r.sample(Vec2::new(0.0, 0.25), 0.0);
        assert!(close(e.x, 0.5) && close(e.y, 0.5));
        // ... CLAMP keeps the edge texel, and far outside too.
        assert_eq!(
            c.sample(Vec2::new(0.0, 0.25), 0.0),
            Vec4::new(1.0, 0.0, 0.0, 1.0)
        );
        assert_eq!(
            c.sample(Vec2::new(7.0, 0.25), 0.0),
            Vec4::new(0.0, 1.0, 0.0, 1.0)
        );
        assert_eq!(
            c.sample(Vec2::new(0.25, -3.0), 0.0),
            Vec4::new(1.0, 0.0, 0.0, 1.0)
        );
        // NaN coordinates read a texel, never panic.
        let _ = r.sample(Vec2::new(f32::NAN, f32::INFINITY), f32::NAN);
    }

    #[test]
    fn texture_environment_by_model_and_components() {
        let cf = Vec3::new(0.5, 0.4, 1.0);
        let t = Vec4::new(0.5, 0.25, 0.0, 0.5);
        let cc = Vec3::new(1.0, 0.0, 0.0);
        let m = TextureModel::Modulate;
        // 1 component: luminance 0.5 scales, alpha untouched.
        assert_eq!(texture_env(m, cc, 1, t, cf, 0.8), (cf * 0.5, 0.8));
        // 2: luminance and alpha.
        assert_eq!(texture_env(m, cc, 2, t, cf, 0.8), (cf * 0.5, 0.4));
        // 3: RGB.
        assert_eq!(
            texture_env(m, cc, 3, t, cf, 0.8),
            (Vec3::new(0.25, 0.1, 0.0), 0.8)
        );
        // 4: RGBA.
        assert_eq!(
            texture_env(m, cc, 4, t, cf, 0.8),
            (Vec3::new(0.25, 0.1, 0.0), 0.4)
        );
        // DECAL RGB replaces the colour, keeps A_f; RGBA blends by A_t = 0.5.
        let d = TextureModel::Decal;
        assert_eq!(
            texture_env(d, cc, 3, t, cf, 0.8),
            (Vec3::new(0.5, 0.25, 0.0), 0.8)
        );
        assert_eq!(
            texture_env(d, cc, 4, t, cf, 0.8),
            (Vec3::new(0.5, 0.325, 0.5), 0.8)
        );
        // BLEND: C_f(1 − C_t) + C_c·C_t; luminance 0.5: (0.25 + 0.5, 0.2, 0.5).
        let b = TextureModel::Blend;
        assert_eq!(
            texture_env(b, cc, 1, t, cf, 0.8),
            (Vec3::new(0.75, 0.2, 0.5), 0.8)
        );
        assert_eq!(
            texture_env(b, cc, 2, t, cf, 0.8),
            (Vec3::new(0.75, 0.2, 0.5), 0.4)
        );
        // RGB (0.5, 0.25, 0): (0.25 + 0.5, 0.3 + 0, 1.0).
        assert_eq!(
            texture_env(b, cc, 3, t, cf, 0.8),
            (Vec3::new(0.75, 0.3, 1.0), 0.8)
        );
    }

    #[test]
    fn mip_chain_of_a_non_power_of_two_image() {
        // 3×1 grey ramp 0, 90, 180: level 1 is 1×1 with the average 90 (each source texel
        // weighted by its share of the one destination texel, a third each).
        let t = Texture::new(3, 1, 1, &[0, 90, 180], Wrap::Repeat, Wrap::Repeat).unwrap();
        assert_eq!(t.levels(), 2);
        assert_eq!(t.level_size(1), Some((1, 1)));
        assert!(close(t.sample(Vec2::splat(0.5), 1.0).x, 90.0 / 255.0));
        // 5×5 → 2×2 → 1×1: destination texel 0 covers source 0, 1 and half of 2.
        let mut px = vec![0u8; 25];
        for y in 0..5 {
            px[y * 5 + 2] = 250;
        }
        let t = Texture::new(5, 5, 1, &px, Wrap::Repeat, Wrap::Repeat).unwrap();
        assert_eq!(t.level_size(1), Some((2, 2)));
        assert_eq!(t.level_size(2), Some((1, 1)));
        // Level 1 texel (0, 0): (0 + 0 + 0.5·250)/2.5 = 50.
        assert!(close(t.sample(Vec2::new(0.25, 0.25), 1.0).x, 50.0 / 255.0));
        // Level 2: 250/5 = 50 overall.
        assert!(close(t.sample(Vec2::splat(0.5), 2.0).x, 50.0 / 255.0));
    }

    #[test]
    fn level_chosen_at_two_distances() {
        // A 256² texture on a unit square seen head-on (gradients 1 per world unit), by a
        // camera whose cone spreads 1/256 rad: at distance 1 a footprint is 1/256 wide, one
        // texel: level 0. At distance 8 it is 8 texels: level 3. At 1000, the coarsest.
        let px = vec![128u8; 256 * 256];
        let t = Texture::new(256, 256, 1, &px, Wrap::Repeat, Wrap::Repeat).unwrap();
        let cone = RayCone::camera(1.0 / 256.0, false, 1);
        let duv = [Vec3::X, Vec3::Y];
        let (d, n) = (Vec3::NEG_Z, Vec3::Z);
        let rho = |dist: f32| footprint_texels(duv, d, n, cone.width_at(dist), t.size());
        assert!(close(t.level_for(rho(1.0)), 0.0));
        assert!(close(t.level_for(rho(8.0)), 3.0));
        assert!(close(t.level_for(rho(1000.0)), 8.0));
        // Four samples a pixel halve the footprint: level 2 at distance 8.
        let cone4 = RayCone::camera(1.0 / 256.0, false, 4);
        let rho4 = footprint_texels(duv, d, n, cone4.width_at(8.0), t.size());
        assert!(close(t.level_for(rho4), 2.0));
        // At 60° incidence the footprint is twice as long along the plane of incidence.
        let d60 = Vec3::new(0.0, (60f32).to_radians().sin(), -(60f32).to_radians().cos());
        let rho60 = footprint_texels(duv, d60, n, cone.width_at(8.0), t.size());
        assert!((t.level_for(rho60) - 4.0).abs() < 1e-4);
    }

    #[test]
    fn analytic_default_coordinates_at_known_points() {
        let s = Analytic::Sphere { radius: 2.0 };
        // Back (−z) is s = 0, left (−x) 0.25, front 0.5, right 0.75; equator t = 0.5.
        for (p, want) in [
            (Vec3::new(0.0, 0.0, -2.0), [0.0, 0.5]),
            (Vec3::new(-2.0, 0.0, 0.0), [0.25, 0.5]),
            (Vec3::new(0.0, 0.0, 2.0), [0.5, 0.5]),
            (Vec3::new(2.0, 0.0, 0.0), [0.75, 0.5]),
            (Vec3::new(0.0, 2.0, 0.0), [0.5, 1.0]),
            (Vec3::new(0.0, -2.0, 0.0), [0.5, 0.0]),
        ] {
            // At the poles s is the floor's default direction: only t is checked.
            let tc = shape_coords(&s, p, 0);
            if p.y == 0.0 {
                assert!(close2(tc.uv, want), "{p}: {}", tc.uv);
            } else {
                assert!(close(tc.uv.y, want[1]), "{p}: {}", tc.uv);
            }
        }
        // 45° north on the front meridian: t = 0.75; ∇t has length 1/(π r), ∇s 1/(2π ρ).
        let p = Vec3::new(0.0, 2f32.sqrt(), 2f32.sqrt());
        let tc = shape_coords(&s, p, 0);
        assert!(close2(tc.uv, [0.5, 0.75]));
        assert!(close(
            tc.duv[1].length(),
            1.0 / (std::f32::consts::PI * 2.0)
        ));
        assert!(close(
            tc.duv[0].length(),
            1.0 / (2.0 * std::f32::consts::PI * 2f32.sqrt())
        ));
        // s grows toward +x at the front, t toward +y.
        assert!(tc.duv[0].x > 0.0 && tc.duv[1].y > 0.0);

        // A 2×4×6 cube (half 1, 2, 3): corners of each face at known (s, t).
        let c = Analytic::Cuboid {
            half: Vec3::new(1.0, 2.0, 3.0),
        };
        for (prim, p, want) in [
            (0, Vec3::new(-1.0, -2.0, 3.0), [0.0, 0.0]), // front, lower left
            (0, Vec3::new(1.0, 2.0, 3.0), [1.0, 1.0]),
            (1, Vec3::new(1.0, -2.0, -3.0), [0.0, 0.0]), // back, lower left seen from behind
            (2, Vec3::new(-1.0, -2.0, -3.0), [0.0, 0.0]), // left, lower left seen from −x
            (3, Vec3::new(1.0, -2.0, 3.0), [0.0, 0.0]),  // right, lower left seen from +x
            (4, Vec3::new(-1.0, 2.0, 3.0), [0.0, 0.0]),  // top: front left corner
            (4, Vec3::new(1.0, 2.0, -3.0), [1.0, 1.0]),  // top: back right
            (5, Vec3::new(-1.0, -2.0, -3.0), [0.0, 0.0]), // bottom: back left corner
            (5, Vec3::new(1.0, -2.0, 3.0), [1.0, 1.0]),
            (0, Vec3::new(0.5, 1.0, 3.0), [0.75, 0.75]),
        ] {
            let tc = shape_coords(&c, p, prim);
            assert!(close2(tc.uv, want), "face {prim} at {p}: {}", tc.uv);
        }
        // Gradient of the front face: 1/width along x, 1/height along y.
        let g = shape_coords(&c, Vec3::new(0.0, 0.0, 3.0), 0).duv;
        assert_eq!(g, [Vec3::new(0.5, 0.0, 0.0), Vec3::new(0.0, 0.25, 0.0)]);

        // Cylinder r 1, h 4: sides like the sphere around, t from the bottom.
        let cyl = Analytic::Cylinder(crate::scene::Cylinder {
            radius: 1.0,
            height: 4.0,
            parts: 7,
        });
        assert!(close2(
            shape_coords(&cyl, Vec3::new(0.0, -1.0, 1.0), 0).uv,
            [0.5, 0.25]
        ));
        assert!(close2(
            shape_coords(&cyl, Vec3::new(1.0, 2.0, 0.0), 0).uv,
            [0.75, 1.0]
        ));
        // Top cap: s along +x, t along −z; bottom cap t along +z.
        assert!(close2(
            shape_coords(&cyl, Vec3::new(1.0, 2.0, 0.0), 1).uv,
            [1.0, 0.5]
        ));
        assert!(close2(
            shape_coords(&cyl, Vec3::new(0.0, 2.0, 1.0), 1).uv,
            [0.5, 0.0]
        ));
        assert!(close2(
            shape_coords(&cyl, Vec3::new(0.0, -2.0, 1.0), 2).uv,
            [0.5, 1.0]
        ));

        // Cone R 2, h 2: side at the base front (0, −1, 2) is (0.5, 0); halfway up (0.25 of
        // the way round at −x) t = 0.5; the base disc like the cylinder's bottom.
        let cone = Analytic::Cone(crate::scene::Cone {
            bottom_radius: 2.0,
            height: 2.0,
            parts: 3,
        });
        assert!(close2(
            shape_coords(&cone, Vec3::new(0.0, -1.0, 2.0), 0).uv,
            [0.5, 0.0]
        ));
        assert!(close2(
            shape_coords(&cone, Vec3::new(-1.0, 0.0, 0.0), 0).uv,
            [0.25, 0.5]
        ));
        assert!(close2(
            shape_coords(&cone, Vec3::new(2.0, -1.0, 0.0), 1).uv,
            [1.0, 0.5]
        ));
        assert!(close2(
            shape_coords(&cone, Vec3::new(0.0, -1.0, -2.0), 1).uv,
            [0.5, 0.0]
        ));
        // The side's ∇t is along the slant: its length 1/slant-height·(h/slant)… for R = h
        // the side is at 45°, so |∇t| = (1/h)·sin 45°.
        let g = shape_coords(&cone, Vec3::new(0.0, 0.0, 1.0), 0).duv[1];
        assert!(close(g.length(), 0.5 * std::f32::consts::FRAC_1_SQRT_2));
    }

    #[test]
    fn sphere_map_of_the_view_axis() {
        // Looking straight at a surface facing the eye: r = (0, 0, 1), m = 4, centre (½, ½).
        assert!(close2(sphere_map(Vec3::NEG_Z, Vec3::Z), [0.5, 0.5]));
        // A normal tilted 45° about x reflects the view ray straight up (r = (0, 1, 0)):
        // m = 2√2, t = ½ + 1/(2√2).
        let n = Vec3::new(0.0, 1.0, 1.0).normalize();
        let uv = sphere_map(Vec3::NEG_Z, n);
        assert!(close2(uv, [0.5, 0.5 + 1.0 / (2.0 * 2f32.sqrt())]));
    }

    #[test]
    fn cones_of_camera_and_secondary_rays() {
        // A perspective pixel of 0.01 rad at 4 spp: each sample spreads 0.005.
        let c = RayCone::camera(0.01, false, 4);
        assert!(close(c.width, 0.0) && close(c.spread, 0.005));
        assert!(close(c.width_at(10.0), 0.05));
        // Orthographic: a constant width.
        let o = RayCone::camera(0.5, true, 1);
        assert!(close(o.width_at(0.0), 0.5) && close(o.width_at(100.0), 0.5));
        // Off a flat mirror at distance 10 the cone goes on as it was: 0.05 wide, spreading
        // 0.005, so 0.1 wide 10 further, as if unreflected at distance 20.
        let r = c.reflected(10.0, 0.0);
        assert!(close(r.width, 0.05) && close(r.spread, 0.005));
        assert!(close(r.width_at(10.0), c.width_at(20.0)));
        // Off a sphere of radius 0.5 (κ = 2): the spread grows by 2κw = 0.2.
        let r = c.reflected(10.0, 2.0);
        assert!(close(r.spread, 0.205));
        // Transmitted: the width at the hit, the same spread.
        let t = c.transmitted(10.0);
        assert!(close(t.width, 0.05) && close(t.spread, 0.005));
    }

    #[test]
    fn hostile_sizes_are_refused_before_allocating() {
        // 2^31 × 2^31 would be 2^64 bytes: refused by size, with no allocation.
        let e = Texture::new(1 << 31, 1 << 31, 4, &[], Wrap::Repeat, Wrap::Repeat);
        assert_eq!(
            e,
            Err(TextureError::TooLarge {
                width: 1 << 31,
                height: 1 << 31
            })
        );
        assert!(matches!(
            Texture::new(4, 4, 3, &[0; 47], Wrap::Repeat, Wrap::Repeat),
            Err(TextureError::Truncated {
                expected: 48,
                actual: 47
            })
        ));
        assert!(matches!(
            Texture::new(4, 4, 5, &[0; 80], Wrap::Repeat, Wrap::Repeat),
            Err(TextureError::Shape { .. })
        ));
    }
}
