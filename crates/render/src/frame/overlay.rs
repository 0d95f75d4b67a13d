//! GL-style lines, points and labels drawn over the cast image ([`crate::Overlay`]).
//!
//! Once per frame, after the camera is known, every segment is clipped against the eye plane,
//! projected to raster space, clipped to the image, lit per vertex (GL's lighting happens at
//! the vertices) and binned into square bins of [`BIN`] pixels. Each camera sample then looks
//! at its bin only: a primitive covers the sample by GL's rasterisation rules (below), its
//! depth is interpolated perspective-correctly, and the nearest covering primitive that passes
//! the depth test against the surface the sample's ray hit replaces (or, when transparent,
//! blends over) the sample's colour. Nothing else sees the overlay: it is in no BVH, so lines
//! cast no shadows and appear in no reflection or refraction.
//!
//! Coverage (per sample, so supersampling antialiases lines as it does edges):
//! - a line of width w (rounded to an integer, at least 1, at most [`MAX_WIDTH`], as GL does
//!   for aliased lines) is GL's parallelogram: for an x-major segment (|Δx| ≥ |Δy|) the samples
//!   with x in [x_min, x_max) whose vertical distance to the segment is in [−w/2, w/2); y-major
//!   alike with the axes swapped;
//! - a point of size s (rounded, 1 ..= [`MAX_WIDTH`]) is GL's aliased square of side s,
//!   centred on the pixel centre nearest its projection for odd s and on the nearest pixel
//!   corner for even s;
//! - a label triangle covers the samples inside it (edges included).
//!
//! Depth test: GL's LEQUAL with the line's depth against the surface's. A line drawn over the
//! face it outlines has the face's depth on its axis but not half a pixel beside it, so the
//! surface's depth is taken where the line's axis is: the sample's hit plane (point and
//! geometric normal) is intersected with the camera ray through the covering point of the
//! line's axis. A line passes when its eye depth is at most that depth plus a relative bias
//! of [`DEPTH_BIAS`] plus the segment's own `depth_slack` (the chord error of an analytic
//! shape's GL tessellation, which ivray casts exactly). Labels are tested at their anchor's
//! depth against the surface at the sample.

use glam::{Vec2, Vec3, Vec4};

use crate::frame::camera::RayGenerator;
use crate::scene::{Overlay, OverlayVertex};
use crate::shading::{ShadeContext, Shading};

/// Side of the square screen bins, in pixels. On geography/coasts.iv (its coastline LineSet,
/// 256² at 4 spp, callgrind) the overlay adds 253 M instructions with 8-pixel bins, 121 M with
/// 4 and 80 M with 2; 4 keeps the (bin, primitive) pairs of long lines at a quarter of 2's.
pub(crate) const BIN: u32 = 4;

/// Widest aliased line and largest aliased point, in pixels: larger widths are clamped, as GL
/// clamps to its implementation's range (SGI's InfiniteReality and today's drivers allow at
/// least this much for aliased points; for lines many stop at 10 or less).
pub const MAX_WIDTH: f32 = 64.0;

/// Relative depth tolerance of the LEQUAL test: a line within 0.01 % of the surface's eye
/// depth in front or behind counts as on it (f32 hit distances are good to ~1e-7).
pub(crate) const DEPTH_BIAS: f32 = 1e-4;

/// Most (bin, primitive) pairs a frame bins; primitives past it are not drawn, which bounds
/// the memory of a frame of many long wide lines (256 MiB).
const MAX_PAIRS: usize = 32 << 20;

/// What a camera sample's ray met first, for the depth test.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SurfaceAt {
    /// World hit point.
    pub p: Vec3,
    /// World geometric normal (unit).
    pub n: Vec3,
}

/// A projected segment. Attributes are stored divided by w (w = eye depth in perspective,
/// 1 in orthographic) so they interpolate linearly in raster space.
#[derive(Clone, Copy, Debug)]
struct Seg {
    a: Vec2,
    b: Vec2,
    /// |Δx| ≥ |Δy|.
    x_major: bool,
    half: f32,
    /// 1/w at each end.
    q: [f32; 2],
    /// Eye depth / w at each end.
    zq: [f32; 2],
    /// rgb and transparency, / w.
    c: [Vec4; 2],
    slack: f32,
}

#[derive(Clone, Copy, Debug)]
struct Pt {
    min: Vec2,
    max: Vec2,
    centre: Vec2,
    z: f32,
    c: Vec4,
    slack: f32,
}

#[derive(Clone, Copy, Debug)]
struct Tri {
    v: [Vec2; 3],
    z: f32,
    c: Vec4,
}

/// Primitive tags in the bins' item words (the top two bits).
const TAG_SEG: u32 = 0;
const TAG_PT: u32 = 1 << 30;
const TAG_TRI: u32 = 2 << 30;
const INDEX: u32 = (1 << 30) - 1;

/// The overlay of one frame: projected primitives and their bins.
#[derive(Debug)]
pub(crate) struct FrameOverlay {
    view: RayGenerator,
    depth_grey: Option<(f32, f32)>,
    segs: Vec<Seg>,
    pts: Vec<Pt>,
    tris: Vec<Tri>,
    bins_x: u32,
    bins_y: u32,
    /// Bin b's items are `items[starts[b]..starts[b + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

/// The winning primitive at a sample.
struct Candidate {
    z: f32,
    /// Ties go to the later primitive (GL's LEQUAL draws over in scene order).
    order: u32,
    color: Vec4,
    /// Fog still to apply (labels are fogged once, at their anchor).
    fog: bool,
}

impl FrameOverlay {
    /// Projects and bins `overlay` for a `width × height` frame; `None` when there is nothing
    /// to draw (then the frame costs nothing more).
    pub(crate) fn new(
        overlay: &Overlay,
        ctx: &ShadeContext<'_>,
        view: &RayGenerator,
        width: u32,
        height: u32,
    ) -> Option<FrameOverlay> {
        if overlay.is_empty() || width == 0 || height == 0 {
            return None;
        }
        let proj = Projector::new(view, overlay);
        let desc = ctx.desc();
        let color_of = |v: &OverlayVertex, material, lights| -> Vec4 {
            let kd = Vec3::new(v.color[0], v.color[1], v.color[2]);
            let m = desc.materials.get(material as usize);
            let c = ctx.vertex_color(v.position, v.normal, kd, m, lights);
            let t = if ctx.model().composites() {
                finite01(v.color[3])
            } else {
                0.0
            };
            let c = if c.is_finite() { c } else { Vec3::ZERO };
            c.extend(t)
        };
        let mut out = FrameOverlay {
            view: *view,
            depth_grey: (ctx.model() == Shading::Depth).then(|| ctx.depth_range()),
            segs: Vec::new(),
            pts: Vec::new(),
            tris: Vec::new(),
            bins_x: width.div_ceil(BIN),
            bins_y: height.div_ceil(BIN),
            starts: Vec::new(),
            items: Vec::new(),
        };
        let (w, h) = (width as f32, height as f32);
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for line in &overlay.lines {
            let [e0, e1] = line.ends;
            let c0 = color_of(&e0, line.material.0, line.lights);
            let c1 = color_of(&e1, line.material.0, line.lights);
            let Some(seg) = proj.segment(e0.position, e1.position, c0, c1) else {
                continue;
            };
            let half = 0.5 * gl_width(line.width);
            let Some(seg) = clip_raster(seg, half, w, h) else {
                continue;
            };
            let d = seg.b - seg.a;
            let s = Seg {
                x_major: d.x.abs() >= d.y.abs(),
                half,
                slack: finite_nonneg(line.depth_slack),
                ..seg
            };
            let index = out.segs.len() as u32;
            if index > INDEX || !bin_segment(&s, out.bins_x, out.bins_y, index, &mut pairs) {
                break;
            }
            out.segs.push(s);
        }
        for point in &overlay.points {
            let v = point.vertex;
            let Some((r, z)) = proj.point(v.position) else {
                continue;
            };
            let size = gl_width(point.size);
            // GL's aliased point: odd sizes centre on a pixel centre, even ones on a corner.
            let centre = if size as u32 % 2 == 1 {
                r.floor() + Vec2::splat(0.5)
            } else {
                (r + Vec2::splat(0.5)).floor()
            };
            let half = Vec2::splat(0.5 * size);
            let (min, max) = (centre - half, centre + half);
            if max.x <= 0.0 || max.y <= 0.0 || min.x >= w || min.y >= h {
                continue;
            }
            let p = Pt {
                min,
                max,
                centre,
                z,
                c: color_of(&v, point.material.0, point.lights),
                slack: finite_nonneg(point.depth_slack),
            };
            let index = out.pts.len() as u32;
            if index > INDEX
                || !bin_box(min, max, out.bins_x, out.bins_y, TAG_PT | index, &mut pairs)
            {
                break;
            }
            out.pts.push(p);
        }
        'labels: for label in &overlay.labels {
            let Some((r, z)) = proj.point(label.anchor) else {
                continue;
            };
            let c = label.color;
            let c = if c.is_finite() { c } else { Vec3::ZERO };
            let c = ctx
                .fog_at_depth(c.clamp(Vec3::ZERO, Vec3::ONE), z)
                .extend(0.0);
            for t in &label.triangles {
                // +y up in the label, down in raster space.
                let v = t.map(|[x, y]| r + Vec2::new(x, -y));
                if !v.iter().all(|p| p.is_finite()) {
                    continue;
                }
                let min = v[0].min(v[1]).min(v[2]);
                let max = v[0].max(v[1]).max(v[2]);
                if max.x <= 0.0 || max.y <= 0.0 || min.x >= w || min.y >= h {
                    continue;
                }
                let index = out.tris.len() as u32;
                if index > INDEX
                    || !bin_box(
                        min,
                        max,
                        out.bins_x,
                        out.bins_y,
                        TAG_TRI | index,
                        &mut pairs,
                    )
                {
                    break 'labels;
                }
                out.tris.push(Tri { v, z, c });
            }
        }
        if pairs.is_empty() {
            return None;
        }
        pairs.sort_unstable();
        let bins = (out.bins_x * out.bins_y) as usize;
        out.starts = vec![0; bins + 1];
        for &(b, _) in &pairs {
            if let Some(s) = out.starts.get_mut(b as usize + 1) {
                *s += 1;
            }
        }
        for b in 0..bins {
            out.starts[b + 1] += out.starts[b];
        }
        out.items = pairs.into_iter().map(|(_, item)| item).collect();
        Some(out)
    }

    fn bin_items(&self, sx: f32, sy: f32) -> &[u32] {
        let on_image = sx >= 0.0 && sy >= 0.0;
        if !on_image {
            return &[];
        }
        let (bx, by) = ((sx as u32) / BIN, (sy as u32) / BIN);
        if bx >= self.bins_x || by >= self.bins_y {
            return &[];
        }
        let b = (by * self.bins_x + bx) as usize;
        match (self.starts.get(b), self.starts.get(b + 1)) {
            (Some(&s), Some(&e)) => self.items.get(s as usize..e as usize).unwrap_or_default(),
            _ => &[],
        }
    }

    /// Whether any primitive covers the sample at raster `(sx, sy)`, whatever its depth: only
    /// then does the sample need its surface hit for [`FrameOverlay::composite`].
    pub(crate) fn covers(&self, sx: f32, sy: f32) -> bool {
        let s = Vec2::new(sx, sy);
        self.bin_items(sx, sy)
            .iter()
            .any(|&item| self.coverage(item, s).is_some())
    }

    /// The depth-test point of `item` at sample `s` when it covers it: the raster point whose
    /// depth the test compares, the primitive's eye depth there, its colour and depth slack.
    fn coverage(&self, item: u32, s: Vec2) -> Option<(Vec2, f32, Vec4, f32)> {
        let i = (item & INDEX) as usize;
        match item & !INDEX {
            TAG_SEG => {
                let g = self.segs.get(i)?;
                let (major, minor) = if g.x_major { (0, 1) } else { (1, 0) };
                let (a0, a1) = (g.a[major], g.b[major]);
                let (lo, hi) = if a0 <= a1 { (a0, a1) } else { (a1, a0) };
                let sm = s[major];
                let inside = sm >= lo && sm < hi;
                if !inside {
                    return None;
                }
                let u = (sm - a0) / (a1 - a0);
                let axis = g.a[minor] + u * (g.b[minor] - g.a[minor]);
                let d = s[minor] - axis;
                let inside = d >= -g.half && d < g.half;
                if !inside {
                    return None;
                }
                let q = g.q[0] + u * (g.q[1] - g.q[0]);
                let zq = g.zq[0] + u * (g.zq[1] - g.zq[0]);
                let c = g.c[0] + u * (g.c[1] - g.c[0]);
                let in_front = q > 0.0;
                if !in_front {
                    return None;
                }
                let mut on_axis = s;
                on_axis[minor] = axis;
                Some((on_axis, zq / q, c / q, g.slack))
            }
            TAG_PT => {
                let p = self.pts.get(i)?;
                let inside = s.x >= p.min.x && s.x < p.max.x && s.y >= p.min.y && s.y < p.max.y;
                inside.then_some((p.centre, p.z, p.c, p.slack))
            }
            _ => {
                let t = self.tris.get(i)?;
                let e = |a: Vec2, b: Vec2| (b - a).perp_dot(s - a);
                let (e0, e1, e2) = (e(t.v[0], t.v[1]), e(t.v[1], t.v[2]), e(t.v[2], t.v[0]));
                let inside =
                    (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0);
                // A zero-area triangle covers nothing.
                let area = (t.v[1] - t.v[0]).perp_dot(t.v[2] - t.v[0]);
                (inside && area != 0.0).then_some((s, t.z, t.c, 0.0))
            }
        }
    }

    /// The colour of the sample at raster `(sx, sy)`, whose ray met `surface` (`None`: the
    /// background) and got `behind`: the nearest covering primitive that passes the depth
    /// test over it, blended by its transparency, or `behind` unchanged.
    pub(crate) fn composite(
        &self,
        ctx: &ShadeContext<'_>,
        sx: f32,
        sy: f32,
        surface: Option<SurfaceAt>,
        behind: Vec3,
    ) -> Vec3 {
        let s = Vec2::new(sx, sy);
        let mut best: Option<Candidate> = None;
        for (order, &item) in self.bin_items(sx, sy).iter().enumerate() {
            let Some((at, z, color, slack)) = self.coverage(item, s) else {
                continue;
            };
            let is_label = item & !INDEX == TAG_TRI;
            if let Some(surf) = surface {
                let limit = if is_label {
                    self.view.view_depth(surf.p)
                } else {
                    self.surface_depth(surf, at)
                };
                let passes = z <= limit + DEPTH_BIAS * limit.abs() + slack;
                if !passes {
                    continue;
                }
            }
            // Bins list items in (tag, index) order, which is the scene order within a kind.
            let order = order as u32;
            if best
                .as_ref()
                .is_none_or(|b| z < b.z || (z == b.z && order > b.order))
            {
                best = Some(Candidate {
                    z,
                    order,
                    color,
                    fog: !is_label,
                });
            }
        }
        let Some(b) = best else {
            return behind;
        };
        let rgb = b.color.truncate();
        let rgb = match self.depth_grey {
            Some((near, far)) => {
                // The depth model: grey by distance along the sample's own ray.
                let dir = self.view.ray(sx, sy).dir;
                let cos = dir.dot(self.view.forward()).max(1e-6);
                let t = if self.view.is_orthographic() {
                    b.z
                } else {
                    b.z / cos
                };
                Vec3::splat((1.0 - (t - near) / (far - near)).clamp(0.0, 1.0))
            }
            None if b.fog => ctx.fog_at_depth(rgb, b.z),
            None => rgb,
        };
        let tau = b.color.w.clamp(0.0, 1.0);
        (1.0 - tau) * rgb + tau * behind
    }

    /// Eye depth of the surface's plane at raster point `at` (the line's axis), or at the
    /// hit itself where the plane is seen edge-on from there.
    fn surface_depth(&self, surf: SurfaceAt, at: Vec2) -> f32 {
        let here = self.view.view_depth(surf.p);
        let ray = self.view.ray(at.x, at.y);
        let denom = surf.n.dot(ray.dir);
        if denom.abs() < 1e-6 {
            return here;
        }
        let t = surf.n.dot(surf.p - ray.origin) / denom;
        let usable = t > 0.0 && t.is_finite();
        if !usable {
            return here;
        }
        self.view.view_depth(ray.origin + t * ray.dir)
    }
}

/// GL's aliased width of a line or size of a point: 0 (and anything not a positive number)
/// is 1 pixel, others round to the nearest integer, at most [`MAX_WIDTH`].
pub fn gl_width(w: f32) -> f32 {
    if w.is_nan() || w < 1.5 {
        1.0
    } else {
        w.round().min(MAX_WIDTH)
    }
}

fn finite01(x: f32) -> f32 {
    if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

fn finite_nonneg(x: f32) -> f32 {
    if x.is_finite() {
        x.max(0.0)
    } else {
        0.0
    }
}

/// World to raster projection of one frame.
struct Projector {
    position: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    half: Vec2,
    vp0: Vec2,
    vp_size: Vec2,
    orthographic: bool,
    /// Segments are clipped to eye depth ≥ this: the image plane (orthographic), or a hair in
    /// front of the eye (perspective). The ray caster does not clip surfaces at the camera's
    /// near distance either.
    z_min: f32,
}

impl Projector {
    fn new(view: &RayGenerator, overlay: &Overlay) -> Projector {
        let frame = view.world_from_camera();
        let vp = view.viewport();
        let (hw, hh) = view.half_extent();
        let orthographic = view.is_orthographic();
        // A hair relative to the farthest vertex, so that the clipped end projects to finite
        // raster coordinates.
        let far = overlay
            .lines
            .iter()
            .flat_map(|l| l.ends.iter())
            .map(|v| view.view_depth(v.position))
            .filter(|z| z.is_finite())
            .fold(0.0f32, f32::max);
        Projector {
            position: view.position(),
            right: frame.x_axis,
            up: frame.y_axis,
            forward: view.forward(),
            half: Vec2::new(hw, hh),
            vp0: Vec2::new(vp.x0 as f32, vp.y0 as f32),
            vp_size: Vec2::new(vp.width as f32, vp.height as f32),
            orthographic,
            z_min: if orthographic {
                0.0
            } else {
                (1e-6 * far).max(1e-30)
            },
        }
    }

    /// Camera space (x right, y up, z = eye depth).
    fn camera(&self, p: Vec3) -> Vec3 {
        let d = p - self.position;
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// Raster position of a camera-space point with z > 0 (or any z, orthographic): the
    /// inverse of [`RayGenerator::ray`].
    fn raster(&self, c: Vec3) -> Vec2 {
        let n = if self.orthographic {
            Vec2::new(c.x, c.y)
        } else {
            Vec2::new(c.x / c.z, c.y / c.z)
        } / self.half;
        self.vp0 + Vec2::new(n.x + 1.0, 1.0 - n.y) * 0.5 * self.vp_size
    }

    /// A point's raster position and eye depth, when it is in front of the clip plane.
    fn point(&self, p: Vec3) -> Option<(Vec2, f32)> {
        let c = self.camera(p);
        let visible = c.is_finite() && c.z >= self.z_min && (self.orthographic || c.z > 0.0);
        if !visible {
            return None;
        }
        let r = self.raster(c);
        r.is_finite().then_some((r, c.z))
    }

    /// A segment clipped to the clip plane and projected, with its end colours.
    fn segment(&self, p0: Vec3, p1: Vec3, c0: Vec4, c1: Vec4) -> Option<Seg> {
        let (mut a, mut b) = (self.camera(p0), self.camera(p1));
        let (mut ca, mut cb) = (c0, c1);
        if !(a.is_finite() && b.is_finite()) {
            return None;
        }
        let zm = self.z_min;
        if a.z < zm && b.z < zm {
            return None;
        }
        // Clip in camera space, where attributes are linear along the segment.
        if a.z < zm || b.z < zm {
            let u = (zm - a.z) / (b.z - a.z);
            let (p, c) = (a.lerp(b, u), ca.lerp(cb, u));
            let p = Vec3::new(p.x, p.y, zm);
            if a.z < zm {
                (a, ca) = (p, c);
            } else {
                (b, cb) = (p, c);
            }
        }
        if !self.orthographic && (a.z <= 0.0 || b.z <= 0.0) {
            return None;
        }
        let (ra, rb) = (self.raster(a), self.raster(b));
        if !(ra.is_finite() && rb.is_finite()) {
            return None;
        }
        let (qa, qb) = if self.orthographic {
            (1.0, 1.0)
        } else {
            (1.0 / a.z, 1.0 / b.z)
        };
        Some(Seg {
            a: ra,
            b: rb,
            x_major: true,
            half: 0.5,
            q: [qa, qb],
            zq: [a.z * qa, b.z * qb],
            c: [ca * qa, cb * qb],
            slack: 0.0,
        })
    }
}

/// Clips a projected segment to the image grown by its half width (Liang–Barsky on the raster
/// parameter, along which the stored attributes are linear).
fn clip_raster(s: Seg, half: f32, w: f32, h: f32) -> Option<Seg> {
    let m = half + 1.0;
    let (lo, hi) = (Vec2::splat(-m), Vec2::new(w + m, h + m));
    let d = s.b - s.a;
    let (mut u0, mut u1) = (0.0f32, 1.0f32);
    for k in 0..2 {
        if d[k] == 0.0 {
            if s.a[k] < lo[k] || s.a[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((lo[k] - s.a[k]) / d[k], (hi[k] - s.a[k]) / d[k]);
        let (t0, t1) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
        u0 = u0.max(t0);
        u1 = u1.min(t1);
    }
    let overlaps = u0 <= u1;
    if !overlaps {
        return None;
    }
    let at = |u: f32| {
        (
            s.a + u * d,
            s.q[0] + u * (s.q[1] - s.q[0]),
            s.zq[0] + u * (s.zq[1] - s.zq[0]),
            s.c[0] + u * (s.c[1] - s.c[0]),
        )
    };
    let (a, qa, za, ca) = if u0 > 0.0 {
        at(u0)
    } else {
        (s.a, s.q[0], s.zq[0], s.c[0])
    };
    let (b, qb, zb, cb) = if u1 < 1.0 {
        at(u1)
    } else {
        (s.b, s.q[1], s.zq[1], s.c[1])
    };
    Some(Seg {
        a,
        b,
        q: [qa, qb],
        zq: [za, zb],
        c: [ca, cb],
        ..s
    })
}

/// Adds the bins a segment's parallelogram can touch: per bin column (row, y-major) the span
/// of the axis over it, grown by the half width. False when the frame's pair budget is spent.
fn bin_segment(s: &Seg, bins_x: u32, bins_y: u32, index: u32, pairs: &mut Vec<(u32, u32)>) -> bool {
    let (major, minor, n_major, n_minor) = if s.x_major {
        (0, 1, bins_x, bins_y)
    } else {
        (1, 0, bins_y, bins_x)
    };
    let (a0, a1) = (s.a[major], s.b[major]);
    let (lo, hi) = if a0 <= a1 { (a0, a1) } else { (a1, a0) };
    let bin = BIN as f32;
    let first = (lo / bin).floor().max(0.0) as u32;
    let last = ((hi / bin).floor().max(0.0) as u32).min(n_major.saturating_sub(1));
    for m in first..=last {
        // The axis's minor coordinate over this bin column's part of the segment.
        let x0 = (m as f32 * bin).max(lo);
        let x1 = ((m + 1) as f32 * bin).min(hi);
        if x0 > x1 {
            continue;
        }
        let at = |x: f32| {
            if a1 == a0 {
                s.a[minor]
            } else {
                s.a[minor] + (x - a0) / (a1 - a0) * (s.b[minor] - s.a[minor])
            }
        };
        let (y0, y1) = (at(x0), at(x1));
        let (ylo, yhi) = (y0.min(y1) - s.half - 1.0, y0.max(y1) + s.half + 1.0);
        let r0 = (ylo / bin).floor().max(0.0) as u32;
        let r1 = ((yhi / bin).floor().max(0.0) as u32).min(n_minor.saturating_sub(1));
        if yhi < 0.0 {
            continue;
        }
        for r in r0..=r1 {
            let b = if s.x_major {
                r * bins_x + m
            } else {
                m * bins_x + r
            };
            if pairs.len() >= MAX_PAIRS {
                return false;
            }
            pairs.push((b, TAG_SEG | index));
        }
    }
    true
}

/// Adds the bins of a raster box. False when the frame's pair budget is spent.
fn bin_box(
    min: Vec2,
    max: Vec2,
    bins_x: u32,
    bins_y: u32,
    item: u32,
    pairs: &mut Vec<(u32, u32)>,
) -> bool {
    let bin = BIN as f32;
    let x0 = (min.x / bin).floor().max(0.0) as u32;
    let y0 = (min.y / bin).floor().max(0.0) as u32;
    let x1 = ((max.x / bin).floor().max(0.0) as u32).min(bins_x.saturating_sub(1));
    let y1 = ((max.y / bin).floor().max(0.0) as u32).min(bins_y.saturating_sub(1));
    for y in y0..=y1 {
        for x in x0..=x1 {
            if pairs.len() >= MAX_PAIRS {
                return false;
            }
            pairs.push((y * bins_x + x, item));
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::Scene;
    use crate::frame::film::{Frame, RenderSettings};
    use crate::frame::integrator::render;
    use crate::frame::sampler::SamplerKind;
    use crate::scene::{
        Camera, Instance, Label, Light, LightKind, LightSetId, LineSegment, Material, MaterialId,
        OverlayPoint, Projection, SceneDesc, Shape, Sidedness,
    };
    use glam::{Affine3A, Quat};

    // Every test looks from the origin down −z with a 90° height angle on a 100×100 image:
    // camera point (x, y, −d) is at raster (50 + 50·x/d, 50 − 50·y/d), eye depth d.
    const SIZE: u32 = 100;

    fn camera() -> Camera {
        Camera {
            position: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            projection: Projection::Perspective {
                height_angle: std::f32::consts::FRAC_PI_2,
            },
            ..Camera::inventor_default()
        }
    }

    /// World point of raster (px, py) at eye depth d.
    fn at(px: f32, py: f32, d: f32) -> Vec3 {
        Vec3::new((px - 50.0) / 50.0 * d, (50.0 - py) / 50.0 * d, -d)
    }

    fn vertex(p: Vec3, rgb: Vec3) -> OverlayVertex {
        OverlayVertex {
            position: p,
            normal: None,
            color: [rgb.x, rgb.y, rgb.z, 0.0],
        }
    }

    fn line(a: Vec3, b: Vec3, width: f32) -> LineSegment {
        LineSegment {
            ends: [vertex(a, Vec3::ONE), vertex(b, Vec3::ONE)],
            width,
            material: MaterialId(0),
            lights: LightSetId(0),
            depth_slack: 0.0,
        }
    }

    fn desc(lines: Vec<LineSegment>, instances: Vec<Instance>) -> SceneDesc {
        let mut d = SceneDesc {
            materials: vec![Material::default()],
            light_sets: vec![vec![]],
            instances,
            ..SceneDesc::default()
        };
        d.overlay.lines = lines;
        d
    }

    fn frame_with(d: SceneDesc, settings: RenderSettings) -> Frame {
        let scene = Scene::build(d).expect("test scene builds");
        render(&scene, &camera(), &settings, &|_| {}).expect("renders")
    }

    fn frame(d: SceneDesc) -> Frame {
        frame_with(
            d,
            RenderSettings {
                width: SIZE,
                height: SIZE,
                ..RenderSettings::default()
            },
        )
    }

    /// Pixels of column `x` (or row `y`) whose colour is `c`.
    fn count_column(f: &Frame, x: u32, c: [f32; 3]) -> Vec<u32> {
        (0..SIZE).filter(|&y| f.pixel(x, y) == Some(c)).collect()
    }

    fn count_all(f: &Frame, c: [f32; 3]) -> usize {
        f.color.iter().filter(|&&p| p == c).count()
    }

    const WHITE: [f32; 3] = [1.0; 3];

    /// A grey cube of half size `half` centred at `centre`.
    fn cube(centre: Vec3, half: f32, rot_y: f32) -> Instance {
        Instance {
            shape: Shape::Cuboid {
                half: Vec3::splat(half),
            },
            world_from_object: Affine3A::from_rotation_translation(
                Quat::from_rotation_y(rot_y),
                centre,
            ),
            material: MaterialId(0),
            lights: LightSetId(0),
            sidedness: Sidedness::AsIs,
        }
    }

    #[test]
    fn line_width_is_in_pixels_at_any_distance() {
        // A horizontal line at raster y = 40.3, width 3: rows whose centre y + 0.5 lies in
        // [38.8, 41.8) are 39, 40, 41, at eye depth 2 and at eye depth 8 alike.
        for d in [2.0, 8.0] {
            let f = frame(desc(
                vec![line(at(10.0, 40.3, d), at(90.0, 40.3, d), 3.0)],
                vec![],
            ));
            assert_eq!(count_column(&f, 50, WHITE), vec![39, 40, 41], "depth {d}");
            // x-major ends: columns with centres in [10, 90) are 10..=89.
            assert_eq!(count_all(&f, WHITE), 3 * 80, "depth {d}");
        }
        // Width 0 is one pixel; 2.4 rounds to 2 (rows with centres in [39.3, 41.3): 39, 40).
        for (w, rows) in [(0.0, vec![40]), (2.4, vec![39, 40]), (1.0, vec![40])] {
            let f = frame(desc(
                vec![line(at(10.0, 40.3, 3.0), at(90.0, 40.3, 3.0), w)],
                vec![],
            ));
            assert_eq!(count_column(&f, 50, WHITE), rows, "width {w}");
        }
        // A y-major diagonal line of width 1 covers exactly one pixel per row.
        let f = frame(desc(
            vec![line(at(20.2, 10.0, 3.0), at(50.2, 70.0, 3.0), 1.0)],
            vec![],
        ));
        assert_eq!(count_all(&f, WHITE), 60);
        for y in 10..70 {
            let n = (0..SIZE).filter(|&x| f.pixel(x, y) == Some(WHITE)).count();
            assert_eq!(n, 1, "row {y}");
        }
    }

    #[test]
    fn orthographic_and_cropped_views_place_lines_by_their_viewport() {
        // Orthographic, height 2 on 100×100: world (x, y) is at raster (50 + 50x, 50 − 50y),
        // whatever the depth; a width-3 line at raster y 40.3 covers rows 39..=41.
        let ortho = Camera {
            projection: Projection::Orthographic { height: 2.0 },
            ..camera()
        };
        let y = (50.0 - 40.3) / 50.0;
        for z in [-2.0, -30.0] {
            let d = desc(
                vec![line(Vec3::new(-0.8, y, z), Vec3::new(0.8, y, z), 3.0)],
                vec![],
            );
            let scene = Scene::build(d).expect("builds");
            let s = RenderSettings {
                width: SIZE,
                height: SIZE,
                ..RenderSettings::default()
            };
            let f = render(&scene, &ortho, &s, &|_| {}).expect("renders");
            assert_eq!(count_column(&f, 50, WHITE), vec![39, 40, 41], "z {z}");
        }
        // CROP_VIEWPORT_NO_FRAME with aspect 2 on 100×100: the view fills rows 25..75, so the
        // perspective mapping is y = 25 + 50·(1 − y_n)/2 with y_n = y/(d·tan 45°): a line at
        // eye depth 2 and y = 0.2·2 lands at raster 25 + 25·0.8 = 45 and covers the pixel
        // centres in [44.5, 45.5): row 44.
        let crop = Camera {
            mapping: crate::scene::ViewportMapping::Crop(crate::scene::CropFrame::None),
            aspect_ratio: 2.0,
            ..camera()
        };
        let d = desc(
            vec![line(
                Vec3::new(-0.5, 0.4, -2.0),
                Vec3::new(0.5, 0.4, -2.0),
                1.0,
            )],
            vec![],
        );
        let scene = Scene::build(d).expect("builds");
        let s = RenderSettings {
            width: SIZE,
            height: SIZE,
            ..RenderSettings::default()
        };
        let f = render(&scene, &crop, &s, &|_| {}).expect("renders");
        assert_eq!(count_column(&f, 50, WHITE), vec![44]);
    }

    #[test]
    fn huge_and_nonsense_widths_are_clamped() {
        // 1e30 is clamped to 64 rows: [40.3 − 32, 40.3 + 32) holds centres 8.5 ..= 71.5.
        let f = frame(desc(
            vec![line(at(10.0, 40.3, 3.0), at(90.0, 40.3, 3.0), 1e30)],
            vec![],
        ));
        assert_eq!(count_column(&f, 50, WHITE), (8..72).collect::<Vec<_>>());
        for w in [f32::NAN, -5.0, f32::NEG_INFINITY] {
            let f = frame(desc(
                vec![line(at(10.0, 40.3, 3.0), at(90.0, 40.3, 3.0), w)],
                vec![],
            ));
            assert_eq!(count_column(&f, 50, WHITE), vec![40], "width {w}");
        }
        assert_eq!(gl_width(f32::INFINITY), MAX_WIDTH);
    }

    #[test]
    fn bad_segments_draw_nothing_and_do_not_panic() {
        let nan = Vec3::splat(f32::NAN);
        let inf = Vec3::new(f32::INFINITY, 0.0, -1.0);
        let p = at(50.0, 50.0, 3.0);
        let f = frame(desc(
            vec![
                line(nan, p, 2.0),
                line(p, inf, 2.0),
                line(p, p, 5.0),
                // Wholly behind the eye.
                line(Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 2.0), 2.0),
            ],
            vec![],
        ));
        assert_eq!(count_all(&f, WHITE), 0);
    }

    #[test]
    fn a_line_through_the_eye_plane_draws_its_front_part() {
        // From raster (50.25, 40) at depth 3 to a point behind the eye: the front part runs
        // from there up past the top edge (y-major, rows with centres in [−∞, 40): 0 ..= 39),
        // one pixel wide per row.
        let a = at(50.25, 40.0, 3.0);
        let f = frame(desc(vec![line(a, Vec3::new(0.0, 1.0, 1.0), 1.0)], vec![]));
        let column = count_column(&f, 50, WHITE);
        assert_eq!(column, (0..40).collect::<Vec<_>>());
    }

    #[test]
    fn a_point_is_a_square_of_its_size() {
        let point = |size: f32| OverlayPoint {
            vertex: vertex(at(30.2, 60.7, 4.0), Vec3::ONE),
            size,
            material: MaterialId(0),
            lights: LightSetId(0),
            depth_slack: 0.0,
        };
        // Size 4 (even): centred on the corner nearest (30.2, 60.7), (30, 61): the square
        // [28, 32) × [59, 63) holds pixels x 28..=31, y 59..=62.
        // Size 3 (odd): centred on the pixel centre (30.5, 60.5): [29, 32) × [59, 62).
        // Size 0: one pixel, (30, 60).
        for (size, xs, ys) in [
            (4.0, 28..32, 59..63),
            (3.0, 29..32, 59..62),
            (0.0, 30..31, 60..61),
        ] {
            let mut d = desc(vec![], vec![]);
            d.overlay.points = vec![point(size)];
            let f = frame(d);
            let want: Vec<(u32, u32)> = ys
                .clone()
                .flat_map(|y| xs.clone().map(move |x| (x, y)))
                .collect();
            let got: Vec<(u32, u32)> = (0..SIZE)
                .flat_map(|y| (0..SIZE).map(move |x| (x, y)))
                .filter(|&(x, y)| f.pixel(x, y) == Some(WHITE))
                .collect();
            assert_eq!(got, want, "size {size}");
        }
    }

    #[test]
    fn surfaces_in_front_hide_lines_and_lines_in_front_show() {
        // A cube of half size 1 at depth 5 (front face at eye depth 4) covers raster
        // 50 ± 50/4 = [37.5, 62.5] on both axes (edges included: pixels 37 to 62). The line
        // runs at raster y = 50.3 across.
        let grey = |f: &Frame| f.pixel(50, 45).expect("pixel");
        for (d, hidden) in [(7.0, true), (3.5, false)] {
            let f = frame(desc(
                vec![line(at(10.0, 50.3, d), at(90.0, 50.3, d), 1.0)],
                vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, 0.0)],
            ));
            let row: Vec<u32> = (0..SIZE)
                .filter(|&x| f.pixel(x, 50) == Some(WHITE))
                .collect();
            if hidden {
                let want: Vec<u32> = (10..37).chain(63..90).collect();
                assert_eq!(row, want, "depth {d}");
                assert_ne!(f.pixel(50, 50), Some(WHITE));
            } else {
                assert_eq!(row, (10..90).collect::<Vec<_>>(), "depth {d}");
            }
            // The cube is drawn where no line is, and the line occludes nothing it does
            // not cover.
            assert_ne!(grey(&f), [0.0; 3]);
            assert_eq!(f.pixel(50, 49), f.pixel(50, 51));
        }
    }

    #[test]
    fn a_wireframe_over_its_own_faces_shows() {
        // A cube turned 30° about y, at depth 5: lines on its two visible faces, 3 pixels
        // wide, lying exactly in the face planes (object z = 1 and object x = −1, the faces
        // turned towards the eye; object x = +1 faces away and its line would be hidden). Each
        // column crossing them shows all 3 rows: half a pixel off the axis the face is
        // nearer or farther than the line by the face's slope, and the test takes the
        // face's depth on the line's axis.
        let rot = 30f32.to_radians();
        let m = Affine3A::from_rotation_translation(
            Quat::from_rotation_y(rot),
            Vec3::new(0.0, 0.0, -5.0),
        );
        let on_face_z = [
            m.transform_point3(Vec3::new(-0.9, 0.3, 1.0)),
            m.transform_point3(Vec3::new(0.9, 0.3, 1.0)),
        ];
        let on_face_x = [
            m.transform_point3(Vec3::new(-1.0, -0.2, 0.9)),
            m.transform_point3(Vec3::new(-1.0, -0.2, -0.9)),
        ];
        let f = frame(desc(
            vec![
                line(on_face_z[0], on_face_z[1], 3.0),
                line(on_face_x[0], on_face_x[1], 3.0),
            ],
            vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, rot)],
        ));
        let white = count_all(&f, WHITE);
        let scene_only = frame(desc(
            vec![],
            vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, rot)],
        ));
        assert_eq!(count_all(&scene_only, WHITE), 0);
        // Every column between the projected ends shows 3 line pixels for each line.
        let proj = |p: Vec3| 50.0 + 50.0 * p.x / -p.z;
        let mut want = 0;
        for seg in [on_face_z, on_face_x] {
            let (x0, x1) = (
                proj(seg[0]).min(proj(seg[1])),
                proj(seg[0]).max(proj(seg[1])),
            );
            want += (0..SIZE)
                .filter(|&x| (x as f32 + 0.5) >= x0 && (x as f32 + 0.5) < x1)
                .count()
                * 3;
        }
        assert_eq!(white, want);
        // The same lines pushed 2 % deeper than the faces are hidden.
        let push = |p: Vec3| p * 1.02;
        let f = frame(desc(
            vec![line(push(on_face_z[0]), push(on_face_z[1]), 3.0)],
            vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, rot)],
        ));
        assert_eq!(count_all(&f, WHITE), 0);
    }

    #[test]
    fn lit_and_unlit_line_colours() {
        // Unlit: the diffuse colour (0.5, 0.25, 1). Lit with normal +z by a white directional
        // light along −z (N·L = 1), default material (ambient 0.2, no specular), global
        // ambient 0.2: 0.2·0.2 + kd → (0.54, 0.29, 1.04 → 1).
        let kd = Vec3::new(0.5, 0.25, 1.0);
        for (normal, want) in [(None, kd), (Some(Vec3::Z), Vec3::new(0.54, 0.29, 1.0))] {
            let mut seg = line(at(10.0, 40.3, 3.0), at(90.0, 40.3, 3.0), 1.0);
            for e in &mut seg.ends {
                e.color = [kd.x, kd.y, kd.z, 0.0];
                e.normal = normal;
            }
            let mut d = desc(vec![seg], vec![]);
            d.light_sets = vec![vec![Light {
                kind: LightKind::Directional {
                    direction: Vec3::NEG_Z,
                },
                color: Vec3::ONE,
            }]];
            let f = frame(d);
            let c = Vec3::from(f.pixel(50, 40).expect("pixel"));
            assert!((c - want).abs().max_element() < 1e-6, "{normal:?}: {c}");
        }
    }

    #[test]
    fn colours_interpolate_perspective_correctly() {
        // Red at (−1, 0, −2) (raster x 25) to blue at (3, 0, −6) (raster x 75), at raster
        // y 50.3. Pixel 50's centre, x = 50.5, is u = 0.51 along the raster segment; with
        // 1/w = 1/2 and 1/6 at the ends the world parameter is
        // t = (0.51/6) / (0.49/2 + 0.51/6) = 0.085 / 0.33.
        let mut seg = line(
            Vec3::new(-1.0, -0.006 * 2.0, -2.0),
            Vec3::new(3.0, -0.006 * 6.0, -6.0),
            1.0,
        );
        seg.ends[0].color = [1.0, 0.0, 0.0, 0.0];
        seg.ends[1].color = [0.0, 0.0, 1.0, 0.0];
        let f = frame(desc(vec![seg], vec![]));
        let t = 0.085f32 / 0.33;
        let c = Vec3::from(f.pixel(50, 50).expect("pixel"));
        assert!(
            (c - Vec3::new(1.0 - t, 0.0, t)).abs().max_element() < 1e-4,
            "{c}"
        );
    }

    #[test]
    fn transparent_lines_blend_over_what_is_behind() {
        let mut seg = line(at(10.0, 40.3, 3.0), at(90.0, 40.3, 3.0), 1.0);
        for e in &mut seg.ends {
            e.color = [1.0, 1.0, 1.0, 0.25];
        }
        let f = frame_with(
            desc(vec![seg], vec![]),
            RenderSettings {
                width: SIZE,
                height: SIZE,
                background: Vec3::new(0.0, 0.0, 1.0),
                ..RenderSettings::default()
            },
        );
        let c = Vec3::from(f.pixel(50, 40).expect("pixel"));
        assert!(
            (c - Vec3::new(0.75, 0.75, 1.0)).abs().max_element() < 1e-6,
            "{c}"
        );
    }

    #[test]
    fn every_model_and_sampler_draws_lines_and_raytrace_matches_phong() {
        let d = || {
            desc(
                vec![line(at(10.0, 50.3, 3.5), at(90.0, 50.3, 3.5), 1.0)],
                vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, 0.0)],
            )
        };
        let base = RenderSettings {
            width: SIZE,
            height: SIZE,
            ..RenderSettings::default()
        };
        let phong = frame_with(d(), base.clone());
        let rt = frame_with(
            d(),
            RenderSettings {
                shading: Shading::Raytrace,
                ..base.clone()
            },
        );
        assert_eq!(phong.color, rt.color);
        for shading in [
            Shading::Flat,
            Shading::Normal,
            Shading::Ambient,
            Shading::Depth,
        ] {
            let f = frame_with(
                d(),
                RenderSettings {
                    shading,
                    ..base.clone()
                },
            );
            let c = f.pixel(20, 50).expect("pixel");
            assert_ne!(c, [0.0; 3], "{shading:?}");
        }
        // 16 jittered samples: a 1-pixel line at y 50.3 spans rows 49.8 ..= 50.8, covering
        // parts of rows 49 and 50 whose coverage adds up to about one pixel.
        for sampler in [
            SamplerKind::Jittered,
            SamplerKind::Random,
            SamplerKind::Regular,
        ] {
            let f = frame_with(
                desc(
                    vec![line(at(10.0, 50.3, 3.0), at(90.0, 50.3, 3.0), 1.0)],
                    vec![],
                ),
                RenderSettings {
                    spp: 16,
                    sampler,
                    ..base.clone()
                },
            );
            let sum: f32 = (40..60).map(|y| f.pixel(50, y).expect("pixel")[0]).sum();
            assert!((sum - 1.0).abs() < 0.2, "{sampler:?}: {sum}");
        }
    }

    #[test]
    fn a_traced_pixel_has_the_frames_colour_under_a_line() {
        let d = || {
            desc(
                vec![line(at(10.0, 50.3, 3.5), at(90.0, 50.3, 3.5), 3.0)],
                vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, 0.3)],
            )
        };
        let s = RenderSettings {
            width: SIZE,
            height: SIZE,
            spp: 4,
            sampler: SamplerKind::Jittered,
            shading: Shading::Raytrace,
            ..RenderSettings::default()
        };
        let scene = Scene::build(d()).expect("builds");
        let f = render(&scene, &camera(), &s, &|_| {}).expect("renders");
        for (x, y) in [(20, 50), (50, 50), (50, 49), (50, 30)] {
            let t =
                crate::frame::raytrace::trace_pixel(&scene, &camera(), &s, x, y).expect("traces");
            assert_eq!(Some(t.color.to_array()), f.pixel(x, y), "pixel ({x}, {y})");
        }
    }

    #[test]
    fn lines_add_nothing_to_the_aovs() {
        let aovs = crate::frame::film::Aovs {
            depth: true,
            normal: true,
            id: true,
            albedo: true,
        };
        let s = RenderSettings {
            width: SIZE,
            height: SIZE,
            aovs,
            ..RenderSettings::default()
        };
        let with = frame_with(
            desc(
                vec![line(at(10.0, 50.3, 3.5), at(90.0, 50.3, 3.5), 1.0)],
                vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, 0.0)],
            ),
            s.clone(),
        );
        let without = frame_with(
            desc(vec![], vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, 0.0)]),
            s,
        );
        assert_eq!(with.depth, without.depth);
        assert_eq!(with.normal, without.normal);
        assert_eq!(with.id, without.id);
        assert_ne!(with.color, without.color);
    }

    #[test]
    fn labels_are_anchored_unlit_and_depth_tested_at_the_anchor() {
        // A right triangle of 10 pixels at the anchor's projection (50, 50): offsets
        // (0, 0), (10, 0), (0, 10) with +y up cover raster x ∈ [50, 60], y ∈ [40, 50].
        let label = |d: f32| Label {
            anchor: at(50.0, 50.0, d),
            triangles: vec![[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]],
            color: Vec3::new(0.0, 1.0, 0.0),
        };
        let green = [0.0, 1.0, 0.0];
        let mut d = desc(vec![], vec![]);
        d.overlay.labels = vec![label(3.0)];
        let f = frame(d);
        // Pixel centres (x + 0.5, y + 0.5) with x ≥ 50, y < 50 and (x − 50) + (50 − y) ≤ 10.
        let want = (40..50)
            .flat_map(|y| (50..60).map(move |x| (x, y)))
            .filter(|&(x, y)| (x as f32 + 0.5 - 50.0) + (50.0 - (y as f32 + 0.5)) <= 10.0)
            .count();
        assert_eq!(count_all(&f, green), want);
        // Behind the cube (front face at depth 4) it is hidden, in front it shows.
        for (depth, shows) in [(7.0, false), (3.0, true)] {
            let mut d = desc(vec![], vec![cube(Vec3::new(0.0, 0.0, -5.0), 1.0, 0.0)]);
            d.overlay.labels = vec![label(depth)];
            let f = frame(d);
            assert_eq!(count_all(&f, green) == want, shows, "depth {depth}");
        }
        // Nonsense offsets and anchors draw nothing and do not panic.
        let mut d = desc(vec![], vec![]);
        d.overlay.labels = vec![
            Label {
                anchor: Vec3::splat(f32::NAN),
                ..label(3.0)
            },
            Label {
                triangles: vec![[[f32::NAN, 0.0], [1e30, 0.0], [0.0, -1e30]]],
                ..label(3.0)
            },
        ];
        let f = frame(d);
        assert!(f.color.iter().all(|c| c.iter().all(|v| v.is_finite())));
    }
}
