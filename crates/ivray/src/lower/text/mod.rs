//! Text: Text3 and AsciiText become meshes (they cast shadows and reflect like any surface),
//! Text2 becomes an overlay [`render::Label`] of pixel-sized triangles at its projected origin.
//!
//! Sizes, as SGI defines them: the Font `size` of Text3 and AsciiText is in object units and
//! ivray makes it the em square (a capital is about 0.65 of it in Liberation Serif); for Text2
//! it is in points, drawn as that many pixels to the em (SGI's bitmap fonts at 72 dpi). Lines
//! go down by `size × spacing`. The glyphs come from the fonts of [`font`]; advances only (no
//! kerning), as SGI's outline fonts were laid out.
//!
//! Text3's parts: FRONT at z = −x₀ of the profile (0 without one) facing +z, BACK at the
//! profile's last depth facing −z, SIDES swept along the profile: ProfileCoordinate2 points
//! (x = depth into −z, y = outward offset of the outline, both in object units) picked by the
//! last LinearProfile's indices; without a profile SGI's default, a straight segment one unit
//! long (x from 0 to 1). Per-part materials (MaterialBinding PER_PART or PER_PART_INDEXED):
//! front the first colour, sides the second, back the third, as SGI's SoText3 does.

pub(crate) mod font;
pub(crate) mod glyph;

use super::fields::View;
use super::state::{Src, DEFAULT_SRC};
use font::{FaceId, FontRequest, FACES};
use glam::{DVec2, Vec3};
use glyph::Glyph;
use inventor::{IvString, Value};
use render::Mesh;
use std::collections::HashMap;
use std::rc::Rc;
use ttf_parser::Face;

/// Text3 parts bits (SGI's SoText3::Part).
pub(crate) const FRONT: u32 = 1;
pub(crate) const SIDES: u32 = 2;
pub(crate) const BACK: u32 = 4;

/// Default font size of Font and FontStyle.
const DEFAULT_SIZE: f32 = 10.0;

/// The profile's points: ProfileCoordinate2, or ProfileCoordinate3 (x, y, w), divided by w.
#[derive(Clone, Copy, Debug)]
pub(crate) enum ProfilePoints<'a> {
    P2(&'a [[f32; 2]]),
    P3(&'a [[f32; 3]]),
}

/// The font and profile state elements (spec §4.1: "font, profile coordinates").
#[derive(Clone, Copy, Debug)]
pub(crate) struct TextState<'a> {
    pub font: FontRequest,
    /// The Font name as written, when it named no family ivray knows (for the warning).
    pub unknown_name: Option<&'a IvString>,
    pub size: f32,
    /// The Font or FontStyle node that set font and size.
    pub font_src: Src,
    pub points: ProfilePoints<'a>,
    pub points_src: Src,
    /// The last LinearProfile's (or NurbsProfile's) indices, and whether it was a NURBS one.
    pub profile: Option<(&'a [i32], bool)>,
    pub profile_src: Src,
}

impl Default for TextState<'_> {
    fn default() -> Self {
        TextState {
            font: FontRequest::default(),
            unknown_name: None,
            size: DEFAULT_SIZE,
            font_src: DEFAULT_SRC,
            points: ProfilePoints::P2(&[[0.0, 0.0]]),
            points_src: DEFAULT_SRC,
            profile: None,
            profile_src: DEFAULT_SRC,
        }
    }
}

/// Applies a Font, FontStyle, ProfileCoordinate2/3, LinearProfile or NurbsProfile node.
/// Ignored fields (`~`) leave the state as it was.
pub(crate) fn property<'a>(v: &View<'a>, ts: &mut TextState<'a>) {
    let id = v.id.0;
    if v.is_a("Font") {
        if v.class == "FontStyle" {
            let family = v.enum_name("family").unwrap_or("SERIF");
            let style = v.bitmask("style").unwrap_or(0);
            if !v.ignored("family") || !v.ignored("style") {
                ts.font = font::from_style(family, style);
                ts.unknown_name = None;
            }
        } else if let Some(Value::Name(n) | Value::String(n)) = v.prop("name") {
            let name = String::from_utf8_lossy(&n.0);
            let (req, known) = font::from_name(&name);
            ts.font = req;
            ts.unknown_name = (!known).then_some(n);
        }
        if let Some(Value::Float(s)) = v.prop("size") {
            ts.size = *s;
        }
        ts.font_src = id;
    } else if v.class == "ProfileCoordinate2" {
        if let Some(Value::MVec2(p)) = v.prop("point") {
            ts.points = ProfilePoints::P2(p);
            ts.points_src = id;
        }
    } else if v.class == "ProfileCoordinate3" {
        if let Some(Value::MVec3(p)) = v.prop("point") {
            ts.points = ProfilePoints::P3(p);
            ts.points_src = id;
        }
    } else if v.is_a("Profile") {
        if let Some(Value::MInt32(i)) = v.prop("index") {
            ts.profile = Some((i, v.class == "NurbsProfile"));
            ts.profile_src = id;
        }
    }
}

/// Warnings gathered while building text, each with how many times it happened.
#[derive(Default, Debug)]
pub(crate) struct Notes(pub Vec<(String, u64)>);

impl Notes {
    fn add(&mut self, msg: impl Into<String>, n: u64) {
        if n > 0 {
            self.0.push((msg.into(), n));
        }
    }
}

/// A glyph placed on a line, in ems: pen position and horizontal scale (AsciiText `width`).
#[derive(Clone, Debug)]
pub(crate) struct Placed {
    pub glyph: Rc<Glyph>,
    pub x: f64,
    pub y: f64,
    pub xscale: f64,
}

/// Justification of the text nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Justify {
    Left,
    Right,
    Center,
}

/// Glyphs loaded so far in one lowering, and the parsed shipped faces.
#[derive(Default)]
pub(crate) struct GlyphCache {
    faces: Vec<Option<Face<'static>>>,
    glyphs: HashMap<(FaceId, u16), Rc<Glyph>>,
}

impl GlyphCache {
    /// The glyph for `c`, or `None` when the face has none.
    fn glyph(&mut self, id: FaceId, c: char) -> Option<Rc<Glyph>> {
        if self.faces.is_empty() {
            self.faces = (0..FACES as FaceId).map(font::parse).collect();
        }
        let face = self.faces.get(id as usize)?.as_ref()?;
        let gid = face.glyph_index(c).filter(|g| g.0 != 0)?;
        if let Some(g) = self.glyphs.get(&(id, gid.0)) {
            return Some(g.clone());
        }
        let g = Rc::new(glyph::load(face, gid));
        self.glyphs.insert((id, gid.0), g.clone());
        Some(g)
    }
}

/// Characters of an Inventor string: UTF-8 when it is valid UTF-8 (Coin writes that), else
/// Latin-1 bytes (the 8-bit text of SGI's era).
pub(crate) fn chars(s: &IvString) -> Vec<char> {
    match std::str::from_utf8(&s.0) {
        Ok(t) => t.chars().collect(),
        Err(_) => s.0.iter().map(|&b| b as char).collect(),
    }
}

/// What a text node's fields say about layout.
pub(crate) struct Lines<'a> {
    pub strings: &'a [IvString],
    pub spacing: f64,
    pub justify: Justify,
    /// AsciiText's per-line widths in object units (0 or absent: natural width).
    pub widths: &'a [f32],
}

impl<'a> Lines<'a> {
    /// The string, spacing and justification fields of a Text2, Text3 or AsciiText node (and
    /// AsciiText's width).
    pub fn of(v: &View<'a>, notes: &mut Notes) -> Lines<'a> {
        let strings: &[IvString] = match v.value("string") {
            Some(Value::MString(s)) => s,
            _ => &[],
        };
        let mut spacing = v.f32_or("spacing", 1.0) as f64;
        if !spacing.is_finite() {
            notes.add(
                format!("{}: spacing is not a finite number; 1 is used", v.class),
                1,
            );
            spacing = 1.0;
        }
        let justify = match v.enum_name("justification") {
            Some("RIGHT") => Justify::Right,
            Some("CENTER") => Justify::Center,
            _ => Justify::Left,
        };
        Lines {
            strings,
            spacing,
            justify,
            widths: if v.class == "AsciiText" {
                v.mfloat("width")
            } else {
                &[]
            },
        }
    }
}

/// Lays lines out in ems: line i's baseline at y = −i·spacing, pen advancing by each glyph's
/// advance, the line shifted by its justification (LEFT: starts at 0, RIGHT: ends at 0, CENTER:
/// centred on 0). `size` (object units per em) converts AsciiText widths. Glyphs without an
/// outline (spaces) only advance the pen. Stops, returning `Err(needed)`, as soon as the
/// triangles counted by `tris_of` pass `budget`.
pub(crate) fn layout(
    lines: &Lines,
    face: FaceId,
    size: f64,
    cache: &mut GlyphCache,
    notes: &mut Notes,
    budget: u64,
    tris_of: &dyn Fn(&Glyph) -> u64,
) -> Result<Vec<Placed>, u64> {
    let mut placed = Vec::new();
    let (mut missing, mut control, mut unbridged) = (0u64, 0u64, 0u64);
    let mut tris = 0u64;
    for (i, s) in lines.strings.iter().enumerate() {
        let y = -(i as f64) * lines.spacing;
        let first = placed.len();
        let mut pen = 0.0f64;
        for c in chars(s) {
            if c.is_control() {
                control += 1;
                continue;
            }
            let Some(g) = cache.glyph(face, c) else {
                missing += 1;
                continue;
            };
            unbridged += g.unbridged as u64;
            if !g.triangles.is_empty() {
                tris = tris.saturating_add(tris_of(&g));
                if tris > budget {
                    return Err(tris);
                }
                placed.push(Placed {
                    glyph: g.clone(),
                    x: pen,
                    y,
                    xscale: 1.0,
                });
            }
            pen += g.advance;
        }
        let mut width = pen;
        let want = lines.widths.get(i).copied().unwrap_or(0.0) as f64;
        if want > 0.0 && want.is_finite() && pen > 0.0 && size > 0.0 {
            let k = want / (pen * size);
            for p in &mut placed[first..] {
                p.x *= k;
                p.xscale = k;
            }
            width = pen * k;
        }
        let shift = match lines.justify {
            Justify::Left => 0.0,
            Justify::Right => -width,
            Justify::Center => -width / 2.0,
        };
        for p in &mut placed[first..] {
            p.x += shift;
        }
    }
    notes.add(
        format!(
            "characters that {} has no glyph for were skipped",
            font::face_name(face)
        ),
        missing,
    );
    notes.add("control characters in text strings were skipped", control);
    notes.add(
        "a glyph hole that could not be joined to its outline was filled",
        unbridged,
    );
    Ok(placed)
}

/// The face for the current font, with a warning when the name was not recognised or the
/// style is not shipped.
pub(crate) fn face_for(ts: &TextState, notes: &mut Notes) -> FaceId {
    if let Some(n) = ts.unknown_name {
        notes.add(
            format!(
                "font \"{}\" is not shipped; Liberation Serif (a Times look-alike) is used",
                n.to_string_lossy()
            ),
            1,
        );
    }
    let (id, note) = font::choose(ts.font);
    if let Some(n) = note {
        notes.add(n, 1);
    }
    id
}

/// The profile of Text3's sides as (depth, outward offset) points in object units: the
/// current ProfileCoordinate points picked by the last profile's indices, or SGI's default
/// straight segment one unit long. Indices out of range and non-finite points are dropped
/// with a warning; fewer than two points left means the default.
pub(crate) fn profile(ts: &TextState, notes: &mut Notes) -> Vec<DVec2> {
    let default = vec![DVec2::ZERO, DVec2::new(1.0, 0.0)];
    let Some((index, nurbs)) = ts.profile else {
        return default;
    };
    if nurbs {
        notes.add(
            "NurbsProfile is drawn through its control points as a LinearProfile",
            1,
        );
    }
    let point = |i: usize| -> Option<DVec2> {
        let p = match ts.points {
            ProfilePoints::P2(p) => {
                let [x, y] = *p.get(i)?;
                DVec2::new(x as f64, y as f64)
            }
            ProfilePoints::P3(p) => {
                let [x, y, w] = *p.get(i)?;
                DVec2::new(x as f64, y as f64) / w as f64
            }
        };
        p.is_finite().then_some(p)
    };
    let mut bad = 0u64;
    let mut pts: Vec<DVec2> = Vec::with_capacity(index.len());
    for &i in index {
        match usize::try_from(i).ok().and_then(point) {
            Some(p) => {
                if pts.last() != Some(&p) {
                    pts.push(p);
                }
            }
            None => bad += 1,
        }
    }
    notes.add(
        "profile indices out of range or non-finite profile points dropped",
        bad,
    );
    if pts.len() < 2 {
        notes.add(
            "a profile with fewer than two usable points: the default straight side is used",
            1,
        );
        return default;
    }
    pts
}

/// How a Text3 solid is built.
pub(crate) struct Solid {
    /// FRONT | SIDES | BACK.
    pub parts: u32,
    /// (depth, outward offset) points, at least two.
    pub profile: Vec<DVec2>,
    /// Adjacent outline edges bending less than this (radians) share a smooth side normal.
    pub crease_angle: f64,
    /// Per-part diffuse colours `[r, g, b, transparency]` for front, sides, back.
    pub part_colors: Option<[[f32; 4]; 3]>,
}

impl Solid {
    /// Triangles one placed glyph adds.
    pub fn triangles(&self, g: &Glyph) -> u64 {
        let t = g.triangles.len() as u64;
        let mut n = 0u64;
        if self.parts & FRONT != 0 {
            n += t;
        }
        if self.parts & BACK != 0 {
            n += t;
        }
        if self.parts & SIDES != 0 {
            let segs = self.profile.len().saturating_sub(1) as u64;
            n = n.saturating_add((g.points() as u64).saturating_mul(segs).saturating_mul(2));
        }
        n
    }
}

/// Outward unit normal of edge a→b (the filled side is on the left).
fn edge_normal(a: DVec2, b: DVec2) -> DVec2 {
    let e = (b - a).normalize_or_zero();
    DVec2::new(e.y, -e.x)
}

/// The offset of a contour vertex per unit of outward offset: the miter of its two edges'
/// normals, bounded so that a spike does not shoot out.
fn miter(n1: DVec2, n2: DVec2) -> DVec2 {
    (n1 + n2) / (1.0 + n1.dot(n2)).max(0.5)
}

/// Builds the Text3 mesh of placed glyphs in object space (`size` object units per em).
/// Returns `None` when nothing finite is left (a size so large the coordinates overflow).
pub(crate) fn solid_mesh(placed: &[Placed], size: f64, solid: &Solid) -> Option<Mesh> {
    let mut m = Mesh::default();
    let prof = &solid.profile;
    let last = prof[prof.len() - 1];
    m.normals.push(Vec3::Z);
    m.normals.push(Vec3::NEG_Z);
    let colored = solid.part_colors.is_some();
    if let Some(c) = solid.part_colors {
        m.colors.extend(c);
    }
    let cos_crease = solid.crease_angle.clamp(0.0, std::f64::consts::PI).cos();
    for p in placed {
        let g = &p.glyph;
        // Contours in object space, their edge normals and vertex miters.
        let contours: Vec<Vec<DVec2>> = g
            .contours
            .iter()
            .map(|c| {
                c.iter()
                    .map(|q| DVec2::new(p.x + q.x * p.xscale, p.y + q.y) * size)
                    .collect()
            })
            .collect();
        let mut flat: Vec<DVec2> = Vec::with_capacity(g.points());
        let mut miters: Vec<DVec2> = Vec::with_capacity(g.points());
        for c in &contours {
            let n = c.len();
            for k in 0..n {
                let prev = edge_normal(c[(k + n - 1) % n], c[k]);
                let next = edge_normal(c[k], c[(k + 1) % n]);
                flat.push(c[k]);
                miters.push(miter(prev, next));
            }
        }
        let at = |k: usize, pr: DVec2| {
            let q = flat[k] + miters[k] * pr.y;
            Vec3::new(q.x as f32, q.y as f32, -pr.x as f32)
        };
        // One ring of positions per profile point, shared by the side strips on either side
        // of it and by the front (first ring) or back (last ring).
        let np = prof.len();
        let mut ring = vec![0u32; np];
        for (j, pr) in prof.iter().enumerate() {
            let used = solid.parts & SIDES != 0
                || (j == 0 && solid.parts & FRONT != 0)
                || (j == np - 1 && solid.parts & BACK != 0);
            if used {
                ring[j] = m.positions.len() as u32;
                m.positions.extend((0..flat.len()).map(|k| at(k, *pr)));
            }
        }
        for (part, j, normal) in [(FRONT, 0, 0u32), (BACK, np - 1, 1u32)] {
            if solid.parts & part == 0 {
                continue;
            }
            let base = ring[j];
            let uv_base = m.uvs.len() as u32;
            // SGI: the font height is one texture unit, s to the right on the front and to
            // the left on the back, origin at the first line's base point.
            let flip = if part == FRONT { 1.0 } else { -1.0 };
            m.uvs.extend(
                m.positions[base as usize..base as usize + flat.len()]
                    .iter()
                    .map(|p| [flip * p.x / size as f32, p.y / size as f32]),
            );
            for t in &g.triangles {
                let (t, tu) = (t.map(|i| base + i), t.map(|i| uv_base + i));
                let order = |t: [u32; 3]| if part == FRONT { t } else { [t[0], t[2], t[1]] };
                m.triangles.push(order(t));
                m.corner_uvs.push(order(tu));
                m.corner_normals.push([normal; 3]);
                if colored {
                    let c = if part == FRONT { 0 } else { 2 };
                    m.corner_colors.push([c; 3]);
                }
            }
        }
        if solid.parts & SIDES == 0 {
            continue;
        }
        let mut start = 0usize;
        for c in &contours {
            let n = c.len();
            let edge_n: Vec<DVec2> = (0..n).map(|k| edge_normal(c[k], c[(k + 1) % n])).collect();
            // Per vertex: the smoothed normal when both edges bend less than the crease.
            let smooth: Vec<Option<DVec2>> = (0..n)
                .map(|k| {
                    let (a, b) = (edge_n[(k + n - 1) % n], edge_n[k]);
                    (a.dot(b) >= cos_crease).then(|| (a + b).normalize_or(b))
                })
                .collect();
            // t runs along the outline (one unit per font height), s from 0 at the rear edge.
            let mut along = Vec::with_capacity(n + 1);
            let mut run = 0.0f64;
            for k in 0..n {
                along.push((run / size) as f32);
                run += (c[(k + 1) % n] - c[k]).length();
            }
            along.push((run / size) as f32);
            for j in 0..prof.len() - 1 {
                let (p0, p1) = (prof[j], prof[j + 1]);
                let (s0, s1) = (
                    ((last.x - p0.x) / size) as f32,
                    ((last.x - p1.x) / size) as f32,
                );
                let d = (p1 - p0).normalize_or_zero();
                let (ring0, ring1) = (ring[j] + start as u32, ring[j + 1] + start as u32);
                let to3 =
                    |nx: DVec2| Vec3::new((nx.x * d.x) as f32, (nx.y * d.x) as f32, d.y as f32);
                for k in 0..n {
                    let k1 = (k + 1) % n;
                    let nk = smooth[k].unwrap_or(edge_n[k]);
                    let nk1 = smooth[k1].unwrap_or(edge_n[k]);
                    let i0 = m.normals.len() as u32;
                    m.normals.push(to3(nk));
                    m.normals.push(to3(nk1));
                    let (a, b) = (ring0 + k as u32, ring0 + k1 as u32);
                    let (cc, dd) = (ring1 + k1 as u32, ring1 + k as u32);
                    let u = m.uvs.len() as u32;
                    m.uvs.extend([
                        [s0, along[k]],
                        [s0, along[k + 1]],
                        [s1, along[k + 1]],
                        [s1, along[k]],
                    ]);
                    m.triangles.push([a, cc, b]);
                    m.corner_normals.push([i0, i0 + 1, i0 + 1]);
                    m.corner_uvs.push([u, u + 2, u + 1]);
                    m.triangles.push([a, dd, cc]);
                    m.corner_normals.push([i0, i0, i0 + 1]);
                    m.corner_uvs.push([u, u + 3, u + 2]);
                    if colored {
                        m.corner_colors.push([1; 3]);
                        m.corner_colors.push([1; 3]);
                    }
                }
            }
            start += n;
        }
    }
    if m.triangles.is_empty() || !m.positions.iter().all(|p| p.is_finite()) {
        return None;
    }
    Some(m)
}

/// Text2's triangles in pixel offsets from the anchor (`size` pixels per em, +y up).
pub(crate) fn label_triangles(placed: &[Placed], size: f64) -> Vec<[[f32; 2]; 3]> {
    let mut out = Vec::new();
    for p in placed {
        let pts: Vec<[f32; 2]> = p
            .glyph
            .contours
            .iter()
            .flatten()
            .map(|q| {
                let v = DVec2::new(p.x + q.x * p.xscale, p.y + q.y) * size;
                [v.x as f32, v.y as f32]
            })
            .collect();
        for t in &p.glyph.triangles {
            let [a, b, c] = t.map(|i| pts.get(i as usize).copied().unwrap_or([0.0; 2]));
            out.push([a, b, c]);
        }
    }
    out.retain(|t| t.iter().flatten().all(|x| x.is_finite()));
    out
}

/// Mesh cache key of a Text3 or AsciiText: the node and every state element its mesh reads
/// (font and size through the node that set them, profile points and indices, the crease
/// angle, per-part colours).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct Key {
    node: u32,
    font_src: Src,
    points_src: Src,
    profile_src: Src,
    crease_bits: u32,
    colors: Option<[[u32; 4]; 3]>,
}

impl Key {
    /// The key of node `node` drawn in this state.
    pub fn new(node: u32, ts: &TextState, crease: f32, colors: Option<[[f32; 4]; 3]>) -> Key {
        Key {
            node,
            font_src: ts.font_src,
            points_src: ts.points_src,
            profile_src: ts.profile_src,
            crease_bits: crease.to_bits(),
            colors: colors.map(|c| c.map(|e| e.map(f32::to_bits))),
        }
    }
}

/// A built text mesh: where it is stored, its triangles and its object-space box (the
/// bounding-box action's box of the text, as SGI's SoText3 computes it from the characters'
/// outlines and the profile's depth).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Built {
    pub mesh: u32,
    pub triangles: u64,
    pub min: Vec3,
    pub max: Vec3,
}

/// What text lowering keeps across one traversal.
#[derive(Default)]
pub(crate) struct TextLowering {
    pub glyphs: GlyphCache,
    /// Text3/AsciiText meshes built so far (`None`: nothing drawable came out).
    pub meshes: HashMap<Key, Option<Built>>,
    /// Triangles of Text2 labels so far (they count against the triangle budget too).
    pub label_triangles: u64,
}

/// Outline smoothing of Text3 sides when ShapeHints sets no crease angle: 0.5 rad keeps the
/// flattened curves smooth and the letters' corners (mostly 90°) sharp.
pub(crate) const DEFAULT_TEXT_CREASE: f32 = 0.5;

/// The font size, or a warning when it cannot be drawn (zero, negative, NaN, infinite).
fn usable_size(class: &str, size: f32, notes: &mut Notes) -> Option<f64> {
    if size.is_finite() && size > 0.0 {
        Some(size as f64)
    } else {
        notes.add(
            format!("{class} with font size {size} skipped (it must be positive and finite)"),
            1,
        );
        None
    }
}

/// What a Text3 or AsciiText is drawn with beyond its fields and the text state.
pub(crate) struct Look {
    /// AsciiText (front faces only, no profile) rather than Text3.
    pub ascii: bool,
    /// The ShapeHints crease angle (0: [`DEFAULT_TEXT_CREASE`]).
    pub crease: f32,
    /// Front, sides, back colours under a PER_PART binding.
    pub part_colors: Option<[[f32; 4]; 3]>,
}

/// Builds the mesh of a Text3 or AsciiText node in the current text state. `Ok(None)`:
/// nothing to draw (empty strings, bad size; the notes say why when it is not just empty).
/// `Err(needed)`: the mesh would need more than `budget` triangles.
pub(crate) fn text3(
    v: &View,
    look: &Look,
    ts: &TextState,
    cache: &mut GlyphCache,
    budget: u64,
    notes: &mut Notes,
) -> Result<Option<Mesh>, u64> {
    let lines = Lines::of(v, notes);
    let Some(size) = usable_size(v.class, ts.size, notes) else {
        return Ok(None);
    };
    let face = face_for(ts, notes);
    let (ascii, crease, part_colors) = (look.ascii, look.crease, look.part_colors);
    let solid = if ascii {
        Solid {
            parts: FRONT,
            profile: vec![DVec2::ZERO, DVec2::new(1.0, 0.0)],
            crease_angle: 0.0,
            part_colors: None,
        }
    } else {
        let parts = v.bitmask("parts").unwrap_or(FRONT) & (FRONT | SIDES | BACK);
        if parts == 0 {
            return Ok(None);
        }
        let profile = if parts & (SIDES | BACK) != 0 || ts.profile.is_some() {
            profile(ts, notes)
        } else {
            vec![DVec2::ZERO, DVec2::new(1.0, 0.0)]
        };
        Solid {
            parts,
            profile,
            crease_angle: if crease > 0.0 && crease.is_finite() {
                crease
            } else {
                DEFAULT_TEXT_CREASE
            } as f64,
            part_colors,
        }
    };
    let placed = layout(&lines, face, size, cache, notes, budget, &|g| {
        solid.triangles(g)
    })?;
    if placed.is_empty() {
        return Ok(None);
    }
    let mesh = solid_mesh(&placed, size, &solid);
    if mesh.is_none() {
        notes.add(
            format!(
                "{}: coordinates overflow at font size {:e}; skipped",
                v.class, ts.size
            ),
            1,
        );
    }
    Ok(mesh)
}

/// The pixel-offset triangles of a Text2 node (`size` pixels to the em, +y up, origin at the
/// projected anchor). `Err(needed)`: more than `budget` triangles.
pub(crate) fn text2(
    v: &View,
    ts: &TextState,
    cache: &mut GlyphCache,
    budget: u64,
    notes: &mut Notes,
) -> Result<Vec<[[f32; 2]; 3]>, u64> {
    let lines = Lines::of(v, notes);
    let Some(size) = usable_size(v.class, ts.size, notes) else {
        return Ok(Vec::new());
    };
    let face = face_for(ts, notes);
    let placed = layout(&lines, face, size, cache, notes, budget, &|g| {
        g.triangles.len() as u64
    })?;
    Ok(label_triangles(&placed, size))
}

/// The box of a mesh's positions.
pub(crate) fn bounds(m: &Mesh) -> (Vec3, Vec3) {
    m.positions.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

#[cfg(test)]
mod tests;
